"""opg.backproject / backproject_labels / transform_points against the conventions of
design.md §3 (pixel centres at integer coordinates, z = raw * depth_scale in metres)."""

from __future__ import annotations

import numpy as np
import pytest

import opg  # the installed wheel: a missing one is a failure, not a skip
hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra import numpy as hnp  # noqa: E402


def reproject(points: np.ndarray, k: tuple[float, float, float, float]) -> np.ndarray:
    fx, fy, cx, cy = k
    p = points.astype(np.float64)
    return np.stack([fx * p[:, 0] / p[:, 2] + cx, fy * p[:, 1] / p[:, 2] + cy], axis=1)


intrinsics = st.tuples(
    st.floats(50, 1000), st.floats(50, 1000), st.floats(-20, 60), st.floats(-20, 60)
)


@settings(max_examples=60, deadline=None)
@given(
    k=intrinsics,
    depth=hnp.arrays(np.uint16, (24, 32), elements=st.integers(0, 60000)),
    stride=st.integers(1, 4),
    scale=st.sampled_from([1 / 5000, 0.001]),
)
def test_points_reproject_to_their_pixels(
    k: tuple[float, float, float, float], depth: np.ndarray, stride: int, scale: float
) -> None:
    mask = np.ones((1, *depth.shape), bool)
    (pts,) = opg.backproject(depth, mask, k, depth_scale=scale, stride=stride)
    assert pts.dtype == np.float32 and pts.shape[1] == 3
    vs, us = np.nonzero(depth[::stride, ::stride])
    # Raster order: row by row, left to right.
    pixels = np.stack([us * stride, vs * stride], axis=1).astype(np.float64)
    assert len(pts) == len(pixels)
    np.testing.assert_allclose(reproject(pts, k), pixels, atol=2e-3)
    z = depth[vs * stride, us * stride].astype(np.float64) * scale
    np.testing.assert_allclose(pts[:, 2], z, rtol=1e-6)


@settings(max_examples=40, deadline=None)
@given(
    depth=hnp.arrays(
        np.float32,
        (10, 12),
        elements=st.one_of(
            st.floats(0.125, 8.0, width=32), st.sampled_from([0.0, np.nan, np.inf, -1.0])
        ),
    ),
    trunc=st.floats(0.5, 10.0),
)
def test_invalid_and_far_depths_are_dropped(depth: np.ndarray, trunc: float) -> None:
    (pts,) = opg.backproject(depth, np.ones((1, 10, 12), bool), (100, 100, 6, 5), depth_trunc=trunc)
    keep = np.isfinite(depth) & (depth > 0) & (depth.astype(np.float64) <= trunc)
    np.testing.assert_array_equal(pts[:, 2], depth[keep])


def test_a_label_image_is_its_masks_in_ascending_label_order() -> None:
    rng = np.random.default_rng(3)
    depth = rng.integers(0, 4000, (30, 40)).astype(np.uint16)
    labels = rng.choice(np.array([0, 7, 2, 40, -3], np.int32), (30, 40))
    pts, ls = opg.backproject_labels(depth, labels, (300, 300, 20, 15), stride=2)
    assert ls.dtype == np.int64 and ls.tolist() == [-3, 2, 7, 40]
    masks = np.stack([labels == lab for lab in ls])
    by_mask = opg.backproject(depth, masks, (300, 300, 20, 15), stride=2)
    by_label = opg.backproject(depth, labels.astype(np.int64), (300, 300, 20, 15), stride=2)
    for a, b, c in zip(pts, by_mask, by_label):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)


def test_a_camera_matrix_equals_the_four_values_and_empty_masks_give_empty_arrays() -> None:
    depth = np.full((6, 8), 1500, np.uint16)
    masks = np.zeros((3, 6, 8), bool)
    masks[1, 2:4, 3:6] = True
    k = np.array([[200.0, 0, 4], [0, 210.0, 3], [0, 0, 1]])
    a = opg.backproject(depth, masks, k)
    b = opg.backproject(depth, masks, (200.0, 210.0, 4.0, 3.0))
    assert [p.shape for p in a] == [(0, 3), (6, 3), (0, 3)]
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    # uint16 default: millimetres.
    assert a[1][0, 2] == pytest.approx(1.5)
    assert opg.backproject(depth, np.zeros((0, 6, 8), bool), k) == []


def test_output_is_deterministic() -> None:
    rng = np.random.default_rng(0)
    depth = rng.random((120, 160), dtype=np.float32) * 5
    masks = rng.random((20, 120, 160)) > 0.5
    a = opg.backproject(depth, masks, (150, 150, 80, 60))
    b = opg.backproject(depth, np.ascontiguousarray(masks), (150, 150, 80, 60))
    assert all(np.array_equal(x, y) for x, y in zip(a, b))


def random_pose(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    t = np.eye(4)
    t[:3, :3] = q
    t[:3, 3] = rng.normal(size=3) * 5
    return t


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 50))
def test_transforms_round_trip(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    pose = random_pose(rng)
    pts = (rng.normal(size=(n, 3)) * 3).astype(np.float32)
    world = opg.transform_points(pts, pose)
    expected = pts.astype(np.float64) @ pose[:3, :3].T + pose[:3, 3]
    np.testing.assert_allclose(world, expected, atol=1e-5)
    back = opg.transform_points(world, np.linalg.inv(pose))
    np.testing.assert_allclose(back, pts, atol=1e-4)
