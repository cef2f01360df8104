"""opg.import_conceptgraphs: ConceptGraphs maps written here in their repository's saving schemas
(`MapObjectList.to_serializable` objects in a `results` dict or a plain list, gzipped pickle)
become opg maps, build into graphs and answer queries; schema errors name the field and the
object; the restricted unpickler calls nothing a file names; and opg.Map.from_objects itself."""

from __future__ import annotations

import gzip
import os
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import opg

# (class name, caption, centre, size): a small living room.
OBJECTS = [
    ("sofa", "a grey fabric sofa", (1.0, 3.0, 0.4), (2.0, 0.9, 0.8)),
    ("coffee table", "a low wooden table", (1.5, 1.8, 0.2), (1.0, 0.6, 0.4)),
    ("mug", "a white ceramic mug", (1.5, 1.8, 0.45), (0.08, 0.08, 0.1)),
    ("tv stand", "a black tv stand", (4.0, 1.5, 0.3), (0.5, 1.6, 0.6)),
    ("vase", "a blue glass vase", (4.0, 1.5, 0.75), (0.15, 0.15, 0.3)),
]


def box_points(centre: tuple[float, ...], size: tuple[float, ...], n: int = 12) -> np.ndarray:
    """Points on a box's surface (float64, as Open3D keeps them)."""
    g = np.linspace(-0.5, 0.5, n)
    faces = []
    for axis in range(3):
        for side in (-0.5, 0.5):
            a, b = np.meshgrid(g, g, indexing="ij")
            f = np.zeros((n * n, 3))
            others = [i for i in range(3) if i != axis]
            f[:, axis] = side
            f[:, others[0]], f[:, others[1]] = a.ravel(), b.ravel()
            faces.append(f)
    return np.concatenate(faces) * np.asarray(size) + np.asarray(centre)


def cg_object(i: int, list_class_name: bool = True) -> dict[str, Any]:
    """One object as ConceptGraphs' `MapObjectList.to_serializable` writes it (main's
    `cfslam_pipeline_batch.py`: per-detection lists; ali-dev: one class name, captions)."""
    name, caption, centre, size = OBJECTS[i]
    pts = box_points(centre, size)
    n_det = 3 + i
    return {
        "image_idx": list(range(n_det)),
        "mask_idx": [0] * n_det,
        "color_path": [f"frame{j:06d}.jpg" for j in range(n_det)],
        "class_name": [name] * n_det if list_class_name else name,
        "class_id": [i] * n_det,
        "captions": [caption] * n_det,
        "num_detections": n_det,
        "mask": [np.zeros((4, 4), bool)] * n_det,
        "xyxy": [np.array([0.0, 0.0, 4.0, 4.0])] * n_det,
        "conf": [np.float32(0.9)] * n_det,
        "n_points": [len(pts)] * n_det,
        "inst_color": np.array([0.2, 0.4, 0.6]),
        "is_background": False,
        "clip_ft": opg.phrase_embedding(name),
        "text_ft": opg.phrase_embedding(name),
        "pcd_np": pts,
        "bbox_np": np.array([[0.0, 0.0, 0.0]] * 8) + np.asarray(centre),
        "pcd_color_np": np.full((len(pts), 3), 0.5),
    }


def floor_and_walls() -> dict[str, Any]:
    """ConceptGraphs' background object of the floor (and one of the walls): a 5 m × 4 m room."""
    xs, ys = np.meshgrid(np.arange(0.0, 5.0, 0.05), np.arange(0.0, 4.0, 0.05), indexing="ij")
    floor = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    walls = []
    for z in np.arange(0.0, 2.5, 0.1):
        for x in np.arange(0.0, 5.0, 0.05):
            walls += [[x, -0.05, z], [x, 4.0, z]]
        for y in np.arange(0.0, 4.0, 0.05):
            walls += [[-0.05, y, z], [5.0, y, z]]
    return {"floor": floor, "wall": np.asarray(walls)}


def write(path: Path, doc: Any) -> Path:
    with gzip.open(path, "wb") as f:
        pickle.dump(doc, f)
    return path


def test_a_results_dict_becomes_a_graph_that_answers_queries(tmp_path: Path) -> None:
    bg = floor_and_walls()
    results = {
        "objects": [cg_object(i) for i in range(len(OBJECTS))],
        "bg_objects": [
            {"class_name": [k], "pcd_np": v, "clip_ft": np.ones(384), "num_detections": 1}
            for k, v in bg.items()
        ],
        "cfg": {"dataset_root": "/data/Replica", "scene_id": "room0"},
        "class_names": [o[0] for o in OBJECTS],
        "class_colors": {str(i): [0.1, 0.2, 0.3] for i in range(len(OBJECTS))},
    }
    path = write(tmp_path / "full_pcd_ram_withbg_allclasses.pkl.gz", results)
    m = opg.import_conceptgraphs(path)
    assert len(m) == 5 and m.feature_dim == 384 and m.source == path.name
    assert m.labels == [o[0] for o in OBJECTS]
    assert m.captions[2] == "a white ceramic mug"
    assert m.detection_counts.tolist() == [3, 4, 5, 6, 7]
    assert np.allclose(m.centroids[2], OBJECTS[2][2], atol=0.02)
    assert len(m.structure_points) > 1000  # the background objects
    graph = opg.build(m)
    assert len(graph.rooms) == 1
    hit = graph.query("the vase on the tv stand", top=1)[0]
    assert hit["label"] == "vase" and hit["object"] == 4, hit
    assert graph.query("mug", top=1)[0]["object"] == 2
    # Deterministic: the same file, the same graph bytes.
    assert opg.build(opg.import_conceptgraphs(path)).to_bytes() == graph.to_bytes()


def test_a_plain_list_without_background_gets_a_derived_floor(tmp_path: Path) -> None:
    objects = [cg_object(i, list_class_name=False) for i in range(len(OBJECTS))]
    objects[0]["caption_dict"] = {
        "id": 0,
        "captions": ["a sofa"],
        "response": {"summary": "a comfortable grey sofa", "possible_tags": ["sofa"],
                     "object_tag": "couch"},
    }
    # ali-dev's schema: background objects in the same list.
    wall = {"class_name": "wall", "is_background": True, "pcd_np": floor_and_walls()["wall"],
            "clip_ft": np.ones(384)}
    path = write(tmp_path / "scene_map_cfslam_pruned.pkl.gz", objects)
    m = opg.import_conceptgraphs(path)
    assert m.labels[0] == "sofa" and m.captions[0] == "a comfortable grey sofa"
    assert len(m.structure_points) > 0  # the derived floor
    graph = opg.build(m)
    assert graph.query("the mug on the coffee table", top=1)[0]["object"] == 2
    m2 = opg.import_conceptgraphs(write(tmp_path / "b.pkl.gz", [*objects, wall]))
    assert len(m2) == 5
    with pytest.raises(opg.InputError, match="structure points"):
        opg.build(opg.import_conceptgraphs(path, derive_floor=False))


def test_wrong_schemas_name_the_field_and_the_object(tmp_path: Path) -> None:
    objects = [cg_object(i) for i in range(3)]
    del objects[1]["pcd_np"]
    with pytest.raises(opg.FileFormatError, match=r"objects\[1\]: field 'pcd_np' .* is missing"):
        opg.import_conceptgraphs(write(tmp_path / "a.pkl.gz", {"objects": objects}))
    objects = [cg_object(i) for i in range(3)]
    objects[2]["clip_ft"] = np.ones(512)
    with pytest.raises(opg.FileFormatError, match=r"objects\[2\]: field 'clip_ft' has 512 values"):
        opg.import_conceptgraphs(write(tmp_path / "b.pkl.gz", objects))
    objects = [cg_object(i) for i in range(2)]
    objects[0]["pcd_np"] = objects[0]["pcd_np"][:, :2]
    with pytest.raises(opg.FileFormatError, match=r"objects\[0\]: field 'pcd_np' has shape"):
        opg.import_conceptgraphs(write(tmp_path / "c.pkl.gz", objects))
    objects = [cg_object(i) for i in range(2)]
    objects[1]["pcd_np"][3, 1] = np.nan
    with pytest.raises(opg.FileFormatError, match=r"objects\[1\]: field 'pcd_np' has non-finite"):
        opg.import_conceptgraphs(write(tmp_path / "d.pkl.gz", objects))
    with pytest.raises(opg.FileFormatError, match="a dict without 'objects'"):
        opg.import_conceptgraphs(write(tmp_path / "e.pkl.gz", {"things": []}))
    with pytest.raises(opg.FileFormatError, match="the top level is a str"):
        opg.import_conceptgraphs(write(tmp_path / "f.pkl.gz", "hello"))
    (tmp_path / "g.pkl.gz").write_bytes(b"\x1f\x8bnot gzip at all")
    with pytest.raises(opg.FileFormatError, match="g.pkl.gz"):
        opg.import_conceptgraphs(tmp_path / "g.pkl.gz")
    with pytest.raises(FileNotFoundError):
        opg.import_conceptgraphs(tmp_path / "missing.pkl.gz")


class _Evil:
    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self) -> Any:
        return (os.system, (f"touch {self.path}",))


def test_the_unpickler_calls_nothing_the_file_names(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    objects = [cg_object(i) for i in range(2)]
    objects[0]["id"] = _Evil(str(marker))  # an unknown field: skipped, never called
    m = opg.import_conceptgraphs(write(tmp_path / "a.pkl.gz", objects))
    assert len(m) == 2 and not marker.exists()
    objects[1]["clip_ft"] = _Evil(str(marker))  # a required field: an error naming it
    with pytest.raises(opg.FileFormatError, match=r"objects\[1\]: field 'clip_ft' is a pickled"):
        opg.import_conceptgraphs(write(tmp_path / "b.pkl.gz", objects))
    assert not marker.exists()


def test_map_from_objects_validates_its_input() -> None:
    pts = [box_points(c, s) for _, _, c, s in OBJECTS[:2]]
    feats = np.stack([opg.phrase_embedding(n) for n, *_ in OBJECTS[:2]])
    m = opg.Map.from_objects(pts, feats, labels=["sofa", "coffee table"], source="mine")
    assert len(m) == 2 and m.labels == ["sofa", "coffee table"] and m.captions == ["", ""]
    assert m.detection_counts.tolist() == [1, 1] and m.frames == []
    assert opg.Map.from_bytes(m.to_bytes()).to_bytes() == m.to_bytes()
    with pytest.raises(opg.InputError, match="points: 1 arrays but features has 2 rows"):
        opg.Map.from_objects(pts[:1], feats)
    with pytest.raises(opg.InputError, match="labels: 3 given"):
        opg.Map.from_objects(pts, feats, labels=["a", "b", "c"])
    with pytest.raises(opg.InputError, match="object 1: no points"):
        opg.Map.from_objects([pts[0], np.zeros((0, 3))], feats)
    with pytest.raises(opg.InputError, match="object 0: feature is all zeros"):
        opg.Map.from_objects(pts, np.zeros((2, 4)))
    with pytest.raises(opg.InputError, match="object 1: detection_count is 0"):
        opg.Map.from_objects(pts, feats, detection_counts=[1, 0])
    with pytest.raises(opg.InputError, match=r"points\[0\]: shape \(4,\) is not \(N, 3\)"):
        opg.Map.from_objects([np.zeros(4), pts[1]], feats)
    with pytest.raises(opg.ConfigError, match="voxel_size_m"):
        opg.Map.from_objects(pts, feats, config={"voxel_size_m": -1})
