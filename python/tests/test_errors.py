"""Errors: one exception tree rooted at opg.OpgError, messages naming what is wrong, and no
Rust panic reaching Python whatever the input."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import opg  # the installed wheel: a missing one is a failure, not a skip
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

K = (100.0, 100.0, 4.0, 3.0)
DEPTH = np.full((6, 8), 1000, np.uint16)
FEATURE = np.eye(1, 8, dtype=np.float32)[0]


def points(n: int = 50) -> np.ndarray:
    return np.random.default_rng(0).normal(0, 0.1, (n, 3)).astype(np.float32) + [0, 0, 2]


def test_the_exception_tree() -> None:
    for cls in (opg.FileFormatError, opg.ConfigError, opg.InputError, opg.HookError):
        assert issubclass(cls, opg.OpgError) and cls.__module__ == "opg"
    assert issubclass(opg.OpgError, Exception) and not issubclass(opg.OpgError, OSError)


@pytest.mark.parametrize(
    ("call", "words"),
    [
        (lambda: opg.backproject(DEPTH[None], np.ones((1, 6, 8), bool), K), ["depth", "(1, 6, 8)", "(H, W)"]),
        (lambda: opg.backproject(DEPTH.astype(np.float64), np.ones((1, 6, 8), bool), K), ["depth", "float64"]),
        (lambda: opg.backproject(DEPTH, np.ones((1, 5, 8), bool), K), ["masks", "(1, 5, 8)", "(K, 6, 8)"]),
        (lambda: opg.backproject(DEPTH, np.ones((1, 6, 8), np.float32), K), ["masks", "float32"]),
        (lambda: opg.backproject(DEPTH, np.ones((6, 9), np.int32), K), ["masks", "(6, 9)", "(6, 8)"]),
        (lambda: opg.backproject(DEPTH, np.ones((1, 6, 8), bool), (1, 2, 3)), ["intrinsics", "(3,)"]),
        (lambda: opg.backproject(DEPTH, np.ones((1, 6, 8), bool), (0, 1, 2, 3)), ["fx", "> 0"]),
        (lambda: opg.backproject(DEPTH, np.ones((1, 6, 8), bool), np.eye(3) * 2), ["intrinsics", "0 0 1"]),
        (lambda: opg.backproject(DEPTH, np.ones((1, 6, 8), bool), K, depth_scale=-1), ["depth_scale"]),
        (lambda: opg.backproject(DEPTH, np.ones((1, 6, 8), bool), K, stride=0), ["stride"]),
        (lambda: opg.backproject(DEPTH, np.ones((1, 6, 8), bool), K, depth_trunc=float("nan")), ["depth_trunc"]),
        (lambda: opg.backproject_labels(DEPTH, np.ones((1, 6, 8), bool), K), ["labels", "boolean"]),
        (lambda: opg.transform_points(points(), np.eye(3)), ["pose", "(3, 3)", "(4, 4)"]),
        (lambda: opg.transform_points(points()[:, :2], np.eye(4)), ["points", "(50, 2)", "(N, 3)"]),
        (lambda: opg.Segment(points()[:, :2], FEATURE), ["Segment.points", "(50, 2)"]),
        (lambda: opg.Segment(points(), np.ones((2, 4))), ["Segment.feature", "(2, 4)", "(D,)"]),
        (lambda: opg.Segment(points().astype(np.complex64), FEATURE), ["Segment.points", "complex64"]),
        (lambda: opg.Segment(np.array([["a", "b", "c"]]), FEATURE), ["Segment.points", "<U1"]),
    ],
)
def test_wrong_shapes_and_dtypes_are_input_errors_naming_them(call: Any, words: list[str]) -> None:
    with pytest.raises(opg.InputError) as e:
        call()
    for w in words:
        assert w in str(e.value), (w, str(e.value))


def pose_with(**entries: float) -> np.ndarray:
    p = np.eye(4)
    for key, v in entries.items():
        r, c = int(key[1]), int(key[2])
        p[r, c] = v
    return p


@pytest.mark.parametrize(
    ("pose", "words"),
    [
        (pose_with(m12=float("nan")), ["world_from_camera", "[1, 2]", "not finite"]),
        (pose_with(m03=float("inf")), ["world_from_camera", "[0, 3]", "not finite"]),
        (pose_with(m00=1.5), ["world_from_camera", "not orthonormal"]),
        (pose_with(m22=-1.0), ["world_from_camera", "determinant"]),
        (pose_with(m30=0.5), ["world_from_camera", "bottom row"]),
        (np.eye(3), ["world_from_camera", "(3, 3)"]),
        (([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 2.0]), ["frame 0", "world_from_camera", "orthonormal"]),
        (([float("nan"), 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]), ["frame 0", "world_from_camera", "not finite"]),
    ],
)
def test_bad_poses_are_input_errors_and_leave_the_mapper_unchanged(pose: Any, words: list[str]) -> None:
    m = opg.Mapper()
    with pytest.raises(opg.InputError) as e:
        m.add_frame(pose, [opg.Segment(points(), FEATURE)])
    for w in words:
        assert w in str(e.value), (w, str(e.value))
    assert m.frames == 0
    m.add_frame(np.eye(4), [opg.Segment(points(), FEATURE)])
    assert m.frames == 1


def test_segment_errors_name_frame_and_segment() -> None:
    m = opg.Mapper()
    m.add_frame(np.eye(4), [opg.Segment(points(), FEATURE)])
    with pytest.raises(opg.InputError, match=r"frame 1, segment 1: feature has dimension 4, expected 8"):
        m.add_frame(np.eye(4), [opg.Segment(points(), FEATURE), opg.Segment(points(), np.ones(4))])
    with pytest.raises(opg.InputError, match=r"frame 1, segment 0: feature is not finite"):
        m.add_frame(np.eye(4), [opg.Segment(points(), np.zeros(8))])
    with pytest.raises(opg.InputError, match=r"frame 1, segment 0: confidence NaN"):
        m.add_frame(np.eye(4), [opg.Segment(points(), FEATURE, confidence=float("nan"))])
    with pytest.raises(opg.InputError, match=r"2 point arrays but features has 1 rows"):
        m.add_frame(np.eye(4), ([points(), points()], FEATURE[None]))
    with pytest.raises(opg.InputError, match=r"segments\[1\]: int is not an opg.Segment"):
        m.add_frame(np.eye(4), [opg.Segment(points(), FEATURE), 3])
    with pytest.raises(opg.InputError, match="segments: expected a list"):
        m.add_frame(np.eye(4), 5)
    with pytest.raises(opg.InputError, match="must be a list of arrays"):
        m.add_frame(np.eye(4), (5, FEATURE[None]))
    with pytest.raises(opg.InputError, match="stamp"):
        m.add_frame(np.eye(4), [], stamp=1.0, stamp_ns=5)
    with pytest.raises(opg.InputError, match="structure_points"):
        m.add_frame(np.eye(4), [], structure_points=np.zeros((4, 2), np.float32))
    # Empty frames are fine.
    m.add_frame(np.eye(4), [])
    m.add_frame(np.eye(4), ([], np.zeros((0, 8), np.float32)))
    assert m.frames == 3
    m.finish()
    with pytest.raises(opg.InputError, match="finished already"):
        m.add_frame(np.eye(4), [])
    with pytest.raises(opg.InputError, match="finished already"):
        m.finish()


@pytest.mark.parametrize(
    ("config", "words"),
    [
        ({"voxel_size": 0.1}, ["unknown field `voxel_size`", "voxel_size_m"]),
        ({"voxel_size_m": "big"}, ["voxel_size_m", "string"]),
        ({"voxel_size_m": -1.0}, ["voxel_size_m", "-1", "> 0"]),
        ({"cosine_threshold": 2.0}, ["cosine_threshold", "[-1, 1]"]),
        ({"overlap_norm": "min"}, ["overlap_norm", "min"]),
        ({"voxel_size_m": object()}, ["not JSON"]),
    ],
)
def test_bad_configs_are_config_errors_naming_the_field(config: dict[str, Any], words: list[str]) -> None:
    with pytest.raises(opg.ConfigError) as e:
        opg.Mapper(config)
    for w in words:
        assert w in str(e.value), (w, str(e.value))


def a_map() -> Any:
    m = opg.Mapper({"min_detections": 1})
    for _ in range(2):
        m.add_frame(np.eye(4), [opg.Segment(points(200), FEATURE, label="cup")])
    return m.finish(source="test")


def test_a_corrupt_fused_file_is_a_file_format_error_naming_it(tmp_path: Path) -> None:
    good = a_map().to_bytes()
    bad = tmp_path / "bad.fused"
    flipped = bytearray(good)
    flipped[len(good) // 2] ^= 0xFF
    for data in (bytes(flipped), good[: len(good) - 7], b"OPGFUSED" + b"\0" * 30, b"not a fused file"):
        bad.write_bytes(data)
        with pytest.raises(opg.FileFormatError, match="bad.fused"):
            opg.load_map(bad)
        with pytest.raises(opg.FileFormatError):
            opg.Map.from_bytes(data)
    with pytest.raises(FileNotFoundError) as e:
        opg.load_map(tmp_path / "absent.fused")
    assert "absent.fused" in str(e.value) and e.value.errno == 2
    with pytest.raises(OSError):
        a_map().save(tmp_path / "no-such-dir" / "m.fused")
    with pytest.raises(IndexError):
        a_map().object_points(5)


@settings(max_examples=200, deadline=None)
@given(data=st.binary(max_size=400), cut=st.integers(0, 2000), flip=st.integers(0, 255))
def test_no_bytes_make_the_reader_panic(data: bytes, cut: int, flip: int) -> None:
    good = bytearray(a_map().to_bytes()) if cut % 2 else bytearray(data)
    if good:
        good[cut % len(good)] ^= flip
    try:
        opg.Map.from_bytes(bytes(good[: max(cut, 24)] if cut % 3 == 0 else good))
    except opg.FileFormatError:
        pass


@settings(max_examples=150, deadline=None)
@given(
    h=st.integers(0, 5),
    w=st.integers(0, 5),
    k=st.integers(0, 3),
    mh=st.integers(0, 5),
    depth_dtype=st.sampled_from([np.uint16, np.float32, np.float64, np.int32]),
    mask_dtype=st.sampled_from([bool, np.int64, np.uint8, np.float32]),
    ndim=st.integers(1, 4),
    stride=st.integers(0, 3),
    intr=st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=9),
)
def test_no_arguments_make_backproject_panic(
    h: int, w: int, k: int, mh: int, depth_dtype: Any, mask_dtype: Any, ndim: int, stride: int, intr: list[float]
) -> None:
    depth = np.ones((h, w), depth_dtype)
    shape = [(mh,), (mh, w), (k, mh, w), (k, mh, w, 1)][ndim - 1]
    masks = np.ones(shape, mask_dtype)
    try:
        out = opg.backproject(depth, masks, intr, stride=stride)
        assert isinstance(out, list)
    except opg.InputError:
        pass
