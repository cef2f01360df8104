"""opg.build / opg.Graph: the graph built from Python equals `opg build`'s, hooks as Python
callables, queries, files."""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
import pytest

import opg  # the installed wheel: a missing one is a failure, not a skip

REPO = Path(__file__).resolve().parents[2]
FIXTURE = REPO / "fixtures" / "apartment.mcap"


@pytest.fixture(scope="module")
def fixture_map(read_frames: Callable[[Path], Iterator[dict[str, Any]]]) -> Any:
    """The fixture recording mapped from Python with the default configuration."""
    mapper = opg.Mapper()
    for f in read_frames(FIXTURE):
        mapper.add_frame(
            f["world_from_camera"],
            [opg.Segment(s["points"], s["feature"], s["label"], s["caption"], s["confidence"]) for s in f["segments"]],
            stamp_ns=f["stamp_ns"],
            world_from_base=f["world_from_base"],
            structure_points=f["structure_points"],
        )
    return mapper.finish(source="apartment-1")


def test_the_graph_built_from_python_is_byte_identical_to_opg_build(
    tmp_path: Path, opg_bin: Path, fixture_map: Any
) -> None:
    fused, graph = tmp_path / "cli.fused", tmp_path / "cli.opg"
    for args in (["map", str(FIXTURE), "-o", str(fused)], ["build", str(fused), "-o", str(graph)]):
        proc = subprocess.run([str(opg_bin), *args], capture_output=True, text=True, check=False)
        assert proc.returncode == 0, proc.stderr
    assert fused.read_bytes() == fixture_map.to_bytes()
    g = opg.build(fixture_map)
    assert g.to_bytes() == graph.read_bytes()
    assert opg.load_graph(graph).to_bytes() == g.to_bytes()


def test_a_query_finds_the_vase_on_the_tv_stand(fixture_map: Any) -> None:
    g = opg.build(fixture_map)
    assert g.nav_node_count > 5 and "living room" in g.room_labels
    hits = g.query("the vase on the tv stand", top=2)
    assert len(hits) == 2 and [h["rank"] for h in hits] == [1, 2]
    best = hits[0]
    assert best["label"] == "vase" and isinstance(best["goal_node"], int)
    assert best["score"] >= hits[1]["score"]
    assert g.query("a spaceship") == [] or all(h["score"] < best["score"] for h in g.query("a spaceship"))


def test_a_room_labeler_names_every_room_in_id_order(fixture_map: Any) -> None:
    seen: list[list[str]] = []

    def labeler(labels: list[str]) -> tuple[str, float]:
        seen.append(labels)
        return f"room {len(seen) - 1}", 0.5

    g = opg.build(fixture_map, room_labeler=labeler)
    assert g.room_labels == [f"room {i}" for i in range(len(seen))] and len(seen) > 1
    assert all(isinstance(x, str) for labels in seen for x in labels)
    assert opg.build(fixture_map, room_labeler=lambda labels: "room").room_labels == ["room"] * len(seen)


def test_a_failing_hook_is_a_hook_error_caused_by_the_original(fixture_map: Any) -> None:
    calls: list[int] = []

    def offline(labels: list[str]) -> str:
        calls.append(1)
        raise ValueError("the language model is not reachable")

    with pytest.raises(opg.HookError) as e:
        opg.build(fixture_map, room_labeler=offline)
    assert "room labeler failed on room 0" in str(e.value) and "not reachable" in str(e.value)
    assert isinstance(e.value.__cause__, ValueError) and len(calls) == 1
    with pytest.raises(opg.HookError) as e:
        opg.build(fixture_map, room_labeler=lambda labels: 3)
    assert isinstance(e.value.__cause__, TypeError) and "not a str" in str(e.value)


def test_graph_files_and_configs(tmp_path: Path, fixture_map: Any) -> None:
    g = opg.build(fixture_map, {"path_graph": {}})
    g.save(tmp_path / "g.opg")
    assert opg.Graph.load(tmp_path / "g.opg").to_bytes() == g.to_bytes() == opg.build(fixture_map).to_bytes()
    data = bytearray(g.to_bytes())
    data[len(data) // 3] ^= 0x55
    (tmp_path / "bad.opg").write_bytes(bytes(data))
    with pytest.raises(opg.FileFormatError, match="bad.opg"):
        opg.load_graph(tmp_path / "bad.opg")
    with pytest.raises(opg.FileFormatError):
        opg.Graph.from_bytes(bytes(data))
    with pytest.raises(opg.ConfigError, match="unknown field `rooms`"):
        opg.build(fixture_map, {"rooms": 3})
    with pytest.raises(opg.InputError):
        g.query("")


def test_a_text_encoder_hook_encodes_labels_and_the_query(fixture_map: Any) -> None:
    import numpy as np

    g = opg.build(fixture_map)
    feats = fixture_map.features
    labels = fixture_map.labels
    asked: list[str] = []

    def encoder(text: str) -> Any:
        asked.append(text)
        # The mean fused feature of the objects with this label: a stand-in for CLIP's text tower.
        rows = [f for f, lab in zip(feats, labels) if lab == text]
        return np.mean(rows, axis=0) if rows else None

    hits = g.query("the vase", top=3, encoder=encoder)
    assert hits and hits[0]["label"] == "vase" and "vase" in asked
    with pytest.raises(opg.HookError) as e:
        g.query("the vase", encoder=lambda text: np.ones(3, np.float32))
    assert "(3,)" in str(e.value) and isinstance(e.value.__cause__, opg.InputError)
    with pytest.raises(opg.HookError) as e:
        g.query("the vase", encoder=lambda text: 1 / 0)
    assert isinstance(e.value.__cause__, ZeroDivisionError)


def test_a_caption_hook_labels_every_object(read_frames: Callable[[Path], Iterator[dict[str, Any]]]) -> None:
    seen: list[dict[str, Any]] = []

    def hook(votes: dict[str, Any]) -> tuple[str, str] | None:
        seen.append(votes)
        if votes["id"] == 0:
            return None
        top = votes["label_votes"][0][0]
        return top.upper(), f"a {top} seen {votes['detection_count']} times"

    def mapper() -> Any:
        m = opg.Mapper()
        for f in read_frames(FIXTURE):
            m.add_frame(
                f["world_from_camera"],
                [opg.Segment(s["points"], s["feature"], s["label"], s["caption"], s["confidence"]) for s in f["segments"]],
                stamp_ns=f["stamp_ns"],
                world_from_base=f["world_from_base"],
            )
        return m

    plain = mapper().finish()
    hooked = mapper().finish(caption_hook=hook)
    assert [v["id"] for v in seen] == list(range(len(plain)))
    assert hooked.labels[0] == plain.labels[0] and hooked.labels[1] == plain.labels[1].upper()
    assert hooked.captions[1].endswith("times") and len(seen[1]["centroid"]) == 3
    with pytest.raises(opg.HookError) as e:
        mapper().finish(caption_hook=lambda votes: "no tuple")
    assert "caption hook failed on" in str(e.value) and isinstance(e.value.__cause__, TypeError)


def test_the_mapper_caption_hook_sees_boxes_observations_and_crops(
    read_frames: Callable[[Path], Iterator[dict[str, Any]]],
) -> None:
    frames = list(read_frames(FIXTURE))[:400]
    m = opg.Mapper()
    for f in frames:
        segs = [
            opg.Segment(s["points"], s["feature"], s["label"], s["caption"], s["confidence"],
                        crop=f"crops/{f['index']}_{i}.png")
            for i, s in enumerate(f["segments"])
        ]
        m.add_frame(f["world_from_camera"], segs, stamp_ns=f["stamp_ns"], world_from_base=f["world_from_base"])
    seen: list[dict[str, Any]] = []
    fused = m.finish(caption_hook=lambda v: seen.append(v))
    assert len(seen) == len(fused) > 0
    for v, lo, hi in zip(seen, fused.boxes[:, 0], fused.boxes[:, 1]):
        assert v["bbox_min"] == pytest.approx(lo.tolist()) and v["bbox_max"] == pytest.approx(hi.tolist())
        # One observation per fused segment, in feeding order, each with the crop given.
        assert len(v["observations"]) == v["detection_count"]
        assert v["observations"] == sorted(v["observations"])
        assert v["crops"] == [f"crops/{fi}_{si}.png" for fi, si in v["observations"]]
        for fi, si in v["observations"]:
            assert frames[fi]["segments"][si]["label"] in {lab for lab, _ in v["label_votes"]} | {None}
    assert opg.Segment(np.zeros((1, 3), np.float32), np.ones(3, np.float32)).crop is None


def test_build_takes_a_relation_labeler_and_a_caption_hook(fixture_map: Any) -> None:
    plain = opg.build(fixture_map)
    pairs: list[tuple[int, int]] = []

    def relations(subject: dict[str, Any], obj: dict[str, Any], top_z: float) -> Any:
        pairs.append((subject["id"], obj["id"]))
        assert len(subject["bbox_min"]) == 3 and isinstance(top_z, float)
        return ("next_to", 0.5)

    g = opg.build(fixture_map, relation_labeler=relations)
    assert pairs and g.to_bytes() != plain.to_bytes()
    rel = [e for e in g.to_node_link()["edges"] if e["type"] == "relation"]
    plain_rel = [e for e in plain.to_node_link()["edges"] if e["type"] == "relation"]
    assert rel and {e["label"] for e in rel} == {"next_to"} and {e["confidence"] for e in rel} == {0.5}
    assert {e["label"] for e in plain_rel} != {"next_to"}
    with pytest.raises(opg.HookError) as e:
        opg.build(fixture_map, relation_labeler=lambda s, o, z: "beside")
    assert isinstance(e.value.__cause__, TypeError)

    calls: list[dict[str, Any]] = []

    def caption(obj: dict[str, Any]) -> Any:
        calls.append(obj)
        return None if obj["id"] else ("statue", "a marble statue")

    h = opg.build(fixture_map, caption_hook=caption)
    assert [c["id"] for c in calls] == list(range(len(fixture_map)))
    assert all(c["frames"] == sorted(c["frames"]) and c["frames"] for c in calls)
    assert h.object_labels[0] == "statue" and h.object_labels[1:] == plain.object_labels[1:]
    assert opg.build(fixture_map, caption_hook=lambda o: None).to_bytes() == plain.to_bytes()
    with pytest.raises(opg.HookError) as e:
        opg.build(fixture_map, caption_hook=lambda o: 1 / 0)
    assert isinstance(e.value.__cause__, ZeroDivisionError) and "object 0" in str(e.value)
