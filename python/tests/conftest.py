"""Shared helpers of the Python tests."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable, Iterator

import pytest

REPO = Path(__file__).resolve().parents[2]


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "slow: a test that starts DDS participants or other processes (seconds)"
    )


@pytest.fixture
def opg_bin() -> Path:
    """The `opg` binary (`OPG_BIN`); the test is skipped without it."""
    path = os.environ.get("OPG_BIN")
    if not path:
        pytest.skip("OPG_BIN is not set: point it at the `opg` binary (e.g. target/release/opg)")
    return Path(path)


def recording_frames(path: Path) -> Iterator[dict[str, Any]]:
    """The frames of an opg recording, decoded with `mcap` and `mcap-ros2-support` only
    (docs/recording-format.md): per frame the odometry base pose and the camera pose as
    `(translation, quaternion_xyzw)`, the stamp (ns), the segments and the structure points."""
    import numpy as np
    from mcap_ros2.reader import read_ros2_messages

    def pose(p: Any) -> tuple[list[float], list[float]]:
        o = p.orientation
        return [p.position.x, p.position.y, p.position.z], [o.x, o.y, o.z, o.w]

    parts: dict[int, dict[str, Any]] = {}
    topics = ["/opg/pose/odom", "/opg/segments", "/opg/structure"]
    for m in read_ros2_messages(str(path), topics=topics):
        msg, part = m.ros_msg, parts.setdefault(m.sequence_count, {})
        topic = m.channel.topic
        if topic == "/opg/pose/odom":
            part["stamp_ns"] = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            part["world_from_base"] = pose(msg.pose)
        elif topic == "/opg/segments":
            part["world_from_camera"] = pose(msg.world_from_camera)
            part["segments"] = [
                {
                    "points": np.asarray(s.points_in_camera, np.float32).reshape(-1, 3),
                    "feature": np.asarray(s.feature, np.float32),
                    "label": s.label or None,
                    "caption": s.caption or None,
                    "confidence": float(s.confidence),
                }
                for s in msg.segments
            ]
        else:
            part["structure_points"] = np.frombuffer(bytes(msg.data), "<f4").reshape(-1, 3)
    for index in sorted(parts):
        yield {"index": index, **parts[index]}


@pytest.fixture(scope="session")
def read_frames() -> Callable[[Path], Iterator[dict[str, Any]]]:
    """`recording_frames`, for tests."""
    pytest.importorskip("mcap_ros2.reader", reason="Python package `mcap-ros2-support` is not installed")
    return recording_frames
