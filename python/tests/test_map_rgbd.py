"""`python -m opg map-rgbd`: the whole chain from images on the simulator's rendered RGB-D frames
(`opg world record --rgbd`, TUM layout with instance-label images): frames → segments →
back-projection → mapping → graph, scored against the scene's objects; the same bytes twice;
and the command's errors.

Truth for the scores: the scene objects that appear in at least one label image of the
recorded frames (an object the camera never saw cannot be mapped; the exploration's frames do
not see every object of the apartment), with the scene file's box centre as its centroid. A
mapped object matches a truth object when its label is the category and the centroids are
within 0.5 m, one-to-one, greedily by distance (as `opg eval`'s mapping score).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import opg

REPO = Path(__file__).resolve().parents[2]
SCENE = REPO / "crates" / "opg-sim" / "data" / "apartment.scene.json"
# The fixture apartment's exploration, every 12th frame (1.2 s apart), 320 × 240.
RECORD_ARGS = ["--stride", "12", "--rgbd-size", "320x240"]
RADIUS_M = 0.5


def _opg_bin() -> str:
    path = os.environ.get("OPG_BIN")
    if not path:
        pytest.skip("OPG_BIN is not set: point it at the `opg` binary (e.g. target/release/opg)")
    return path


@pytest.fixture(scope="module")
def rgbd(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The fixture apartment's exploration rendered as RGB-D frames (TUM layout)."""
    out = tmp_path_factory.mktemp("rgbd") / "apartment-rgbd"
    proc = subprocess.run(
        [_opg_bin(), "world", "record", str(SCENE), "--rgbd", str(out), *RECORD_ARGS],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return out


def map_rgbd(*args: str, threads: str | None = None) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    if threads is not None:
        env["RAYON_NUM_THREADS"] = threads
    return subprocess.run(
        [sys.executable, "-m", "opg", "map-rgbd", *args],
        capture_output=True,
        text=True,
        check=False,
        env=env,
    )


def visible_truth(rgbd: Path) -> dict[int, dict[str, Any]]:
    """Scene objects seen in at least one label image: id → {category, centre, pixels}."""
    from PIL import Image

    table = json.loads((rgbd / "labels.json").read_text())["labels"]
    object_of = {e["label"]: e["object_id"] for e in table}
    scene = {o["id"]: o for o in json.loads(SCENE.read_text())["objects"]}
    pixels: dict[int, int] = {}
    for line in (rgbd / "label.txt").read_text().splitlines():
        if line.startswith("#") or not line.strip():
            continue
        img = np.asarray(Image.open(rgbd / line.split()[1]))
        ids, n = np.unique(img[img > 0], return_counts=True)
        for i, c in zip(ids.tolist(), n.tolist()):
            pixels[object_of[i]] = pixels.get(object_of[i], 0) + c
    return {
        i: {"category": scene[i]["category"], "centre": np.asarray(scene[i]["center"]), "pixels": p}
        for i, p in sorted(pixels.items())
    }


def match(
    mapped: list[tuple[str, np.ndarray]],
    truth: dict[int, dict[str, Any]],
    use_category: bool = True,
) -> int:
    """One-to-one matches within RADIUS_M (same category when `use_category`), greedy by
    distance, ties by indices."""
    pairs = []
    for m, (label, c) in enumerate(mapped):
        for t, o in truth.items():
            if use_category and label != o["category"]:
                continue
            d = float(np.linalg.norm(c - o["centre"]))
            if d <= RADIUS_M:
                pairs.append((d, m, t))
    pairs.sort()
    used_m: set[int] = set()
    used_t: set[int] = set()
    for _, m, t in pairs:
        if m not in used_m and t not in used_t:
            used_m.add(m)
            used_t.add(t)
    return len(used_m)


def scores(graph: opg.Graph, truth: dict[int, dict[str, Any]], use_category: bool = True) -> tuple[float, float]:
    mapped = [(o["label"], np.asarray(o["centroid"])) for o in graph.objects]
    n = match(mapped, truth, use_category)
    return n / max(len(mapped), 1), n / max(len(truth), 1)


def test_label_images_map_into_the_scenes_objects(rgbd: Path, tmp_path: Path) -> None:
    out = tmp_path / "apartment.opg"
    proc = map_rgbd(str(rgbd), "--format", "tum", "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "map-rgbd: frames" in proc.stderr and "(labels, category)" in proc.stderr, proc.stderr
    graph = opg.Graph.load(out)
    truth = visible_truth(rgbd)
    precision, recall = scores(graph, truth)
    print(f"labels segmenter: {len(graph.objects)} objects, {len(truth)} visible truth objects, "
          f"precision {precision:.3f}, recall {recall:.3f}")
    assert precision >= 0.85 and recall >= 0.85, (precision, recall)
    # Rooms and a navigation graph came from the label-0 structure points and the trajectory.
    assert len(graph.rooms) >= 2 and graph.nav_node_count >= 5
    # The bundled phrase vectors make text queries work on the result.
    hits = graph.query("the fridge", top=1)
    assert hits and hits[0]["label"] == "fridge", hits


def test_the_same_frames_give_the_same_bytes(rgbd: Path, tmp_path: Path) -> None:
    """Twice, at one and at two threads."""
    a, b = tmp_path / "a.opg", tmp_path / "b.opg"
    for out, threads in ((a, "1"), (b, "2")):
        proc = map_rgbd(str(rgbd), "-o", str(out), "--quiet", "--frame-step", "3", threads=threads)
        assert proc.returncode == 0, proc.stderr
        assert proc.stderr == ""
    assert a.read_bytes() == b.read_bytes()


def test_depth_edges_without_labels_find_objects_where_they_are(rgbd: Path, tmp_path: Path) -> None:
    """The model-free depth segmenter and colour-histogram features: class-agnostic segments, so
    scored by place only (centroid within 0.5 m of a visible object's centre, one-to-one)."""
    out = tmp_path / "edges.opg"
    proc = map_rgbd(str(rgbd), "-o", str(out), "--segmenter", "depth-edges")
    assert proc.returncode == 0, proc.stderr
    assert "(depth-edges, histogram)" in proc.stderr, proc.stderr
    graph = opg.Graph.load(out)
    truth = visible_truth(rgbd)
    precision, recall = scores(graph, truth, use_category=False)
    print(f"depth-edges segmenter: {len(graph.objects)} objects, precision {precision:.3f}, "
          f"recall {recall:.3f} (by place only)")
    assert precision >= 0.5 and recall >= 0.55, (precision, recall)


def test_map_rgbd_from_python_returns_the_graph_and_map(rgbd: Path) -> None:
    r = opg.map_rgbd(rgbd, max_frames=6, frame_step=4)
    assert r.frames == 6 and r.segmenter == "labels" and r.encoder == "category"
    assert len(r.map) == len(r.graph.objects) > 0
    assert r.map.feature_dim == 384


def test_errors_name_what_is_wrong(rgbd: Path, tmp_path: Path) -> None:
    # Usage errors: exit 2 (argparse).
    proc = map_rgbd(str(rgbd))
    assert proc.returncode == 2 and "-o" in proc.stderr
    proc = map_rgbd(str(rgbd), "-o", "x.opg", "--format", "kinect")
    assert proc.returncode == 2 and "invalid choice" in proc.stderr
    # Input errors: exit 1, one line, no traceback.
    proc = map_rgbd(str(tmp_path / "nowhere"), "-o", str(tmp_path / "x.opg"))
    assert proc.returncode == 1, proc.stderr
    assert "not a folder" in proc.stderr and "Traceback" not in proc.stderr
    proc = map_rgbd(str(rgbd), "--format", "scannet", "-o", str(tmp_path / "x.opg"))
    assert proc.returncode == 1 and "not a ScanNet (exported) sequence" in proc.stderr
    broken = tmp_path / "broken"
    broken.mkdir()
    for name in ("rgb.txt", "depth.txt"):
        (broken / name).write_text((rgbd / name).read_text())
    (broken / "groundtruth.txt").write_text("0.0 1 2 3\n")
    proc = map_rgbd(str(broken), "-o", str(tmp_path / "x.opg"))
    assert proc.returncode == 1, proc.stderr
    assert f"{broken / 'groundtruth.txt'}:1" in proc.stderr and "Traceback" not in proc.stderr
    # A segmenter the data cannot feed.
    nolabels = tmp_path / "nolabels"
    nolabels.mkdir()
    for name in ("rgb.txt", "depth.txt", "groundtruth.txt", "intrinsics.json"):
        (nolabels / name).write_text((rgbd / name).read_text())
    (nolabels / "rgb").symlink_to(rgbd / "rgb")
    (nolabels / "depth").symlink_to(rgbd / "depth")
    proc = map_rgbd(str(nolabels), "-o", str(tmp_path / "x.opg"), "--segmenter", "labels")
    assert proc.returncode == 1 and "needs instance-label images" in proc.stderr
    proc = map_rgbd(str(nolabels), "-o", str(tmp_path / "x.opg"), "--encoder", "category")
    assert proc.returncode == 1 and "encoder 'category' needs label images" in proc.stderr
    # CLIP needs its checkpoint (random weights would give features without meaning).
    proc = map_rgbd(str(rgbd), "-o", str(tmp_path / "x.opg"), "--encoder", "clip")
    assert proc.returncode == 1 and "needs clip_pretrained (--clip-pretrained)" in proc.stderr
    proc = map_rgbd(
        str(rgbd), "-o", str(tmp_path / "x.opg"), "--encoder", "clip", "--clip-pretrained", str(tmp_path / "no.pt")
    )
    assert proc.returncode == 1 and "no checkpoint file" in proc.stderr, proc.stderr
    assert not (tmp_path / "x.opg").exists()


def test_encoder_hook_is_a_callable_of_rgb_and_masks(rgbd: Path) -> None:
    calls = []

    def encoder(rgb: np.ndarray, masks: np.ndarray) -> np.ndarray:
        calls.append((rgb.shape, masks.shape))
        return opg.pipeline.histogram_encoder(rgb, masks)

    r = opg.map_rgbd(rgbd, max_frames=3, frame_step=8, encoder=encoder)
    assert r.encoder == "encoder" and len(calls) == 3
    assert calls[0][0] == (240, 320, 3) and calls[0][1][1:] == (240, 320)

    def wrong(rgb: np.ndarray, masks: np.ndarray) -> np.ndarray:
        return np.ones((1, 8), np.float32)

    with pytest.raises(opg.InputError, match=r"encoder wrong: returned shape \(1, 8\)"):
        opg.map_rgbd(rgbd, max_frames=2, encoder=wrong)


def test_segment_depth_separates_a_box_from_the_floor() -> None:
    depth = np.full((60, 80), 5000, np.uint16)  # the floor 1 m below a camera looking down
    depth[20:40, 30:50] = 3000  # a box 0.4 m tall
    down = np.array([[1.0, 0, 0, 0], [0, -1.0, 0, 0], [0, 0, -1.0, 1.0], [0, 0, 0, 1.0]])
    labels, structure = opg.segment_depth(depth, (40.0, 40.0, 39.5, 29.5), down, 1 / 5000)
    assert labels.dtype == np.int32 and labels.shape == (60, 80)
    assert set(np.unique(labels).tolist()) == {0, 1}
    assert (labels[22:38, 32:48] == 1).all() and structure[5, 5] and not structure[30, 40]
    with pytest.raises(opg.ConfigError, match="creases"):
        opg.segment_depth(depth, (40.0, 40.0, 39.5, 29.5), down, 1 / 5000, {"creases": 1})
    with pytest.raises(opg.InputError, match="world_from_camera"):
        opg.segment_depth(depth, (40.0, 40.0, 39.5, 29.5), np.eye(3), 1 / 5000)


def test_phrase_embedding_is_the_query_encoders_vector() -> None:
    v = opg.phrase_embedding("coffee table")
    assert v.shape == (384,) and v.dtype == np.float32
    assert abs(float(np.linalg.norm(v)) - 1.0) < 1e-5
    assert float(v @ opg.phrase_embedding("Coffee_Table")) > 0.9999
    with pytest.raises(opg.InputError, match="no words"):
        opg.phrase_embedding("  ")


def test_scannet_and_replica_layouts_run_through_depth_edges(rgbd: Path, tmp_path: Path) -> None:
    """The same rendered frames rewritten in ScanNet's export layout (millimetre depth) and
    NICE-SLAM's Replica layout (6553.5 units per metre) map with the model-free path."""
    from PIL import Image

    seq = opg.datasets.tum(rgbd)
    frames = [seq[i] for i in range(0, len(seq), 6)][:20]
    scannet = tmp_path / "scene0000_00"
    for sub in ("color", "depth", "pose", "intrinsic"):
        (scannet / sub).mkdir(parents=True)
    k4 = np.eye(4)
    k4[:3, :3] = seq.K
    (scannet / "intrinsic" / "intrinsic_depth.txt").write_text(
        "\n".join(" ".join(f"{v:.6f}" for v in row) for row in k4)
    )
    replica = tmp_path / "room0"
    (replica / "results").mkdir(parents=True)
    traj = []
    for i, f in enumerate(frames):
        metres = f.depth.astype(np.float64) * seq.depth_scale
        Image.fromarray(f.rgb).save(scannet / "color" / f"{i}.png")
        Image.fromarray(np.round(metres * 1000).astype(np.uint16)).save(scannet / "depth" / f"{i}.png")
        (scannet / "pose" / f"{i}.txt").write_text(
            "\n".join(" ".join(f"{v:.9f}" for v in row) for row in f.world_from_camera)
        )
        Image.fromarray(f.rgb).save(replica / "results" / f"frame{i:06d}.png")
        Image.fromarray(np.round(metres * 6553.5).astype(np.uint16)).save(
            replica / "results" / f"depth{i:06d}.png"
        )
        traj.append(" ".join(f"{v:.9f}" for v in f.world_from_camera.ravel()))
    (replica / "traj.txt").write_text("\n".join(traj) + "\n")
    fx, fy, cx, cy = seq.K[0, 0], seq.K[1, 1], seq.K[0, 2], seq.K[1, 2]
    for fmt, folder, extra in (
        ("scannet", scannet, []),
        # Replica's reader defaults to NICE-SLAM's 1200 × 680 camera: give this one's.
        ("replica", replica, ["--intrinsics", f"{fx},{fy},{cx},{cy}"]),
    ):
        out = tmp_path / f"{fmt}.opg"
        proc = map_rgbd(str(folder), "--format", fmt, "-o", str(out), *extra)
        assert proc.returncode == 0, proc.stderr
        assert "(depth-edges, histogram)" in proc.stderr
        assert len(opg.Graph.load(out).objects) >= 3  # 20 frames, 7.2 s apart: 4 objects
