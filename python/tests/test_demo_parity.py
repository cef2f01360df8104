"""The wheel answers the demo as the CLI does (issue 16, item 12): ``opg demo`` writes its
recording, fused map and graph; the same recording read with ``opg.read_recording`` and mapped
with ``opg.Mapper`` gives the same fused bytes, ``opg.build`` the same graph bytes, and
``Graph.query`` of the demo's query the same answer as ``opg query --json`` and the demo's own
summary."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import opg

DEMO_QUERY = "the vase on the tv stand in the living room"


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    import os

    exe = os.environ.get("OPG_BIN")
    if not exe:
        pytest.fail("OPG_BIN is not set: point it at the `opg` binary (scripts/test sets it)")
    out = tmp_path_factory.mktemp("demo")
    run = subprocess.run([exe, "demo", "--out", str(out), "--json"], check=True, capture_output=True, text=True)
    return out, json.loads(run.stdout)


def cli_query(out: Path, text: str) -> Any:
    import os

    exe = os.environ["OPG_BIN"]
    run = subprocess.run(
        [exe, "query", str(out / "run.opg"), text, "--json"], check=True, capture_output=True, text=True
    )
    return json.loads(run.stdout)


def test_the_demo_recording_maps_and_builds_to_the_demos_bytes(demo: tuple[Path, dict[str, Any]]) -> None:
    out, summary = demo
    rec = opg.read_recording(out / "run.mcap")
    assert rec.meta["feature_dim"] == 384
    mapper = opg.Mapper()
    frames = 0
    for f in rec:
        mapper.add_frame(
            f["world_from_camera"],
            f["segments"],
            stamp_ns=f["stamp_ns"],
            world_from_base=f["world_from_base"],
            structure_points=f["structure_points"],
        )
        frames += 1
    assert frames == summary["frames"]
    fused = mapper.finish(source=rec.meta["scene"])
    assert len(fused) == summary["fused_objects"]
    assert fused.to_bytes() == (out / "run.fused").read_bytes()
    graph = opg.build(fused, {"path_graph": {"seed": 0}})
    assert graph.to_bytes() == (out / "run.opg").read_bytes()


def test_the_wheel_answers_the_demo_query_like_the_cli(demo: tuple[Path, dict[str, Any]]) -> None:
    out, summary = demo
    assert summary["query"] == DEMO_QUERY
    graph = opg.Graph.load(out / "run.opg")
    hits = graph.query(DEMO_QUERY, top=5)
    cli = cli_query(out, DEMO_QUERY)
    cli_matches = cli["matches"]
    assert len(hits) == len(cli_matches) > 0
    for py_hit, cli_hit in zip(hits, cli_matches):
        assert py_hit["object"] == cli_hit["object"]
        assert py_hit["label"] == cli_hit["label"]
        assert py_hit["score"] == pytest.approx(cli_hit["score"], abs=1e-6)
        assert py_hit["explanation"] == cli_hit["explanation"]
    best = hits[0]
    assert best["label"] == "vase"
    assert summary["answer"].startswith(f"vase {best['object']} ")
    assert best["score"] == pytest.approx(summary["answer_score"], abs=1e-6)
    # The goal node the wheel names is the end of the demo's route.
    assert best["goal_node"] == summary["route"][-1]
    # A second query on the same graph reuses its index and answers the same.
    assert graph.query(DEMO_QUERY, top=5) == hits


def test_read_recording_frames_hold_arrays_of_the_format(demo: tuple[Path, dict[str, Any]]) -> None:
    out, _ = demo
    first = next(iter(opg.read_recording(out / "run.mcap")))
    assert first["index"] == 0
    assert first["intrinsics"]["width"] > 0
    assert first["structure_points"].dtype == np.float32 and first["structure_points"].shape[1] == 3
    seg = first["segments"][0]
    assert isinstance(seg, opg.Segment)
    assert seg.points.dtype == np.float32 and seg.feature.shape == (384,)
    assert all(len(d["feature"]) == 384 for d in first["detections"])


def test_read_recording_names_a_file_that_is_not_a_recording(tmp_path: Path) -> None:
    bad = tmp_path / "not.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"\0" * 40)
    with pytest.raises(opg.FileFormatError, match="not.mcap"):
        list(opg.read_recording(bad))
    with pytest.raises(FileNotFoundError):
        opg.read_recording(tmp_path / "missing.mcap")


def test_add_frames_maps_a_recording_like_add_frame_and_names_a_bad_frame(
    demo: tuple[Path, dict[str, Any]],
) -> None:
    out, _ = demo
    batch = opg.Mapper()
    assert batch.add_frames(opg.read_recording(out / "run.mcap")) == batch.frames
    assert batch.finish(source="apartment-1").to_bytes() == (out / "run.fused").read_bytes()
    # A bad frame: the ones before it are fed, it and the rest are not.
    frames = list(opg.read_recording(out / "run.mcap"))[:300]
    frames[200] = {**frames[200], "world_from_camera": np.full((4, 4), np.nan)}
    m = opg.Mapper()
    with pytest.raises(opg.InputError, match=r"frames\[200\]"):
        m.add_frames(frames)
    assert m.frames == 200
    frames[200] = {"segments": []}
    m = opg.Mapper()
    with pytest.raises(opg.InputError, match=r'frames\[200\]: no "world_from_camera"'):
        m.add_frames(frames)
    with pytest.raises(opg.InputError, match="not a dict"):
        opg.Mapper().add_frames([1])
    with pytest.raises(opg.InputError, match="not iterable"):
        opg.Mapper().add_frames(3)
