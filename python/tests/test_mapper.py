"""opg.Mapper / opg.Map: mapping from numpy, the fused file, and agreement with `opg map`."""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
import pytest

import opg  # the installed wheel: a missing one is a failure, not a skip

REPO = Path(__file__).resolve().parents[2]
FIXTURE = REPO / "fixtures" / "apartment.mcap"


def recording_scene(path: Path) -> str:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        for m in make_reader(f).iter_metadata():
            if m.name == "opg.recording":
                return str(m.metadata["scene"])
    raise AssertionError("no opg.recording metadata")


def map_frames(frames: Iterator[dict[str, Any]], config: dict[str, Any] | None, source: str) -> Any:
    mapper = opg.Mapper(config)
    for f in frames:
        segments = [
            opg.Segment(s["points"], s["feature"], s["label"], s["caption"], s["confidence"])
            for s in f["segments"]
        ]
        mapper.add_frame(
            f["world_from_camera"],
            segments,
            stamp_ns=f["stamp_ns"],
            world_from_base=f["world_from_base"],
            structure_points=f["structure_points"],
        )
    return mapper.finish(source=source)


@pytest.mark.slow
def test_the_fixture_mapped_from_python_is_byte_identical_to_opg_map(
    tmp_path: Path, opg_bin: Path, read_frames: Callable[[Path], Iterator[dict[str, Any]]]
) -> None:
    # A configuration other than the default, through both doors: a file for the command, a
    # dict for Python.
    config = {"voxel_size_m": 0.03, "min_detections": 2, "post_merge_every_frames": 10}
    (tmp_path / "mapper.json").write_text(__import__("json").dumps(config))
    cli = tmp_path / "cli.fused"
    proc = subprocess.run(
        [str(opg_bin), "map", str(FIXTURE), "-o", str(cli), "--config", str(tmp_path / "mapper.json")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    m = map_frames(read_frames(FIXTURE), config, recording_scene(FIXTURE))
    assert len(m) > 10
    assert m.mapper_config["voxel_size_m"] == 0.03
    out = tmp_path / "py.fused"
    m.save(out)
    assert out.read_bytes() == cli.read_bytes()
    # And the command's file reads back into the same map.
    assert opg.load_map(cli).to_bytes() == m.to_bytes()


def blob(rng: np.random.Generator, centre: np.ndarray, n: int = 400) -> np.ndarray:
    """Points on a 0.4 m square patch facing the camera around `centre` (camera frame)."""
    uv = rng.uniform(-0.2, 0.2, (n, 2))
    return (centre + np.c_[uv, rng.normal(0, 0.002, n)]).astype(np.float32)


def synthetic_frames(seed: int = 0, frames: int = 6) -> list[tuple[np.ndarray, list[np.ndarray], np.ndarray]]:
    """Frames of a camera at the origin looking at three patches; features per patch."""
    rng = np.random.default_rng(seed)
    centres = np.array([[-1.0, 0.0, 3.0], [0.0, 0.0, 3.0], [1.0, 0.0, 3.0]])
    feats = np.eye(3, 8, dtype=np.float32) + 0.01
    out = []
    for _ in range(frames):
        pose = np.eye(4)
        pts = [blob(rng, c) for c in centres]
        f = feats + rng.normal(0, 0.01, feats.shape).astype(np.float32)
        out.append((pose, pts, f))
    return out


def test_both_segment_forms_give_the_same_map_and_it_is_deterministic() -> None:
    frames = synthetic_frames()

    def run(form: str) -> Any:
        mapper = opg.Mapper()
        for i, (pose, pts, feats) in enumerate(frames):
            if form == "segments":
                segments: Any = [opg.Segment(p, f) for p, f in zip(pts, feats)]
            elif form == "float64":
                segments = ([p.astype(np.float64) for p in pts], feats.astype(np.float64))
            else:
                segments = (pts, feats)
            mapper.add_frame(pose, segments, stamp=0.1 * i)
        assert mapper.frames == len(frames)
        return mapper.finish(source="synthetic")

    a, b, c = run("segments"), run("tuple"), run("float64")
    assert a.to_bytes() == b.to_bytes() == c.to_bytes() == run("segments").to_bytes()
    assert len(a) == 3 and a.source == "synthetic" and a.feature_dim == 8
    order = np.argsort(a.centroids[:, 0])
    np.testing.assert_allclose(a.centroids[order], [[-1, 0, 3], [0, 0, 3], [1, 0, 3]], atol=0.05)
    assert a.boxes.shape == (3, 2, 3) and (a.boxes[:, 0] <= a.boxes[:, 1]).all()
    assert a.features.shape == (3, 8) and a.features.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(a.features, axis=1), 1, rtol=1e-5)
    assert (a.detection_counts == 6).all() and (a.point_counts > 0).all()
    assert a.labels == ["", "", ""] and a.captions == ["", "", ""]
    assert [f[0] for f in a.frames] == list(range(6)) and a.frames[1][1] == 100_000_000
    assert a.stats["frames"] == 6 and a.stats["segments_in"] == 18
    assert a.object_points(0).shape[1] == 3


def test_a_segment_keeps_a_contiguous_float32_array_without_a_copy() -> None:
    p = np.zeros((5, 3), np.float32)
    f = np.ones(4, np.float32)
    s = opg.Segment(p, f, label="mug", confidence=0.5)
    assert s.points is p and s.feature is f
    assert (s.label, s.caption, s.confidence) == ("mug", None, 0.5)
    t = opg.Segment(p.T.copy().T, f.astype(np.float64))
    assert t.points is not p and t.points.flags.c_contiguous and t.feature.dtype == np.float32


def test_labels_captions_and_world_poses_reach_the_map(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    world_from_camera = np.array(
        [[1.0, 0, 0, 2], [0, 0, 1, 5], [0, -1, 0, 1.5], [0, 0, 0, 1]]
    )  # optical z along world +y, y down along world -z
    mapper = opg.Mapper({"min_detections": 1})
    feature = np.eye(1, 16, dtype=np.float32)[0]
    for i in range(3):
        mapper.add_frame(
            world_from_camera,
            [opg.Segment(blob(rng, np.array([0.0, 0.0, 2.0])), feature, label="vase", caption="a red vase")],
            stamp_ns=i,
        )
    m = mapper.finish()
    assert m.labels == ["vase"] and m.captions == ["a red vase"]
    # Camera (0, 0, 2) → world (2, 7, 1.5).
    np.testing.assert_allclose(m.centroids[0], [2, 7, 1.5], atol=0.02)
    m.save(tmp_path / "m.fused")
    back = opg.Map.load(tmp_path / "m.fused")
    assert back.to_bytes() == m.to_bytes() == opg.Map.from_bytes(m.to_bytes()).to_bytes()
    assert back.mapper_config["min_detections"] == 1


def test_the_config_dict_overrides_defaults() -> None:
    m = opg.Mapper({"voxel_size_m": 0.05, "overlap_norm": "max"})
    assert m.config["voxel_size_m"] == 0.05 and m.config["overlap_norm"] == "max"
    assert m.config["min_detections"] == opg.Mapper().config["min_detections"]


DETERMINISM_SCRIPT = """
import hashlib, sys
import numpy as np
import opg
rng = np.random.default_rng(7)
h = hashlib.sha256()
depth = (rng.random((120, 160), dtype=np.float32) * 4).astype(np.float32)
masks = rng.random((12, 120, 160)) > 0.6
for p in opg.backproject(depth, masks, (150, 150, 80, 60)):
    h.update(p.tobytes())
mapper = opg.Mapper({"min_detections": 1})
centres = rng.uniform(-2, 2, (30, 3)) + [0, 0, 5]
feats = rng.normal(size=(30, 16)).astype(np.float32)
for i in range(20):
    pick = rng.choice(30, 10, replace=False)
    pts = [(c + rng.normal(0, 0.1, (300, 3))).astype(np.float32) for c in centres[pick]]
    mapper.add_frame(np.eye(4), (pts, feats[pick] + rng.normal(0, 0.05, (10, 16)).astype(np.float32)), stamp_ns=i)
h.update(mapper.finish().to_bytes())
print(h.hexdigest())
"""


def test_output_does_not_depend_on_the_thread_count() -> None:
    import os
    import sys

    digests = set()
    for threads in ("1", "2", "3"):
        env = {**os.environ, "RAYON_NUM_THREADS": threads}
        proc = subprocess.run(
            [sys.executable, "-c", DETERMINISM_SCRIPT], capture_output=True, text=True, env=env, check=False
        )
        assert proc.returncode == 0, proc.stderr
        digests.add(proc.stdout.strip())
    assert len(digests) == 1, digests
