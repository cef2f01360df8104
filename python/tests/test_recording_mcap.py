"""Independent reader check of opg recordings (docs/recording-format.md).

The `opg` binary writes a recording; Python's `mcap` reads its container and
`mcap-ros2-support` decodes every message from the embedded `ros2msg` schemas, without any opg
code. Verified with pytest==9.2.0, mcap==1.6.0, mcap-ros2-support==0.6.0.

- `OPG_BIN`: path of the `opg` binary (the test is skipped without it).
- `OPG_RECORDING`: optional path of an existing recording to decode with the same checks.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
from collections import Counter
from pathlib import Path
from typing import Any

import pytest

mcap_reader = pytest.importorskip("mcap.reader", reason="Python package `mcap` is not installed")
mcap_ros2_reader = pytest.importorskip(
    "mcap_ros2.reader", reason="Python package `mcap-ros2-support` is not installed"
)

REPO = Path(__file__).resolve().parents[2]

TOPICS = {
    "/opg/pose/odom": "geometry_msgs/msg/PoseStamped",
    "/opg/pose/truth": "geometry_msgs/msg/PoseStamped",
    "/opg/segments": "opg_msgs/msg/SegmentFrame",
    "/opg/structure": "sensor_msgs/msg/PointCloud2",
    "/opg/detections": "opg_msgs/msg/PanoramicDetections",
    # The simulator's ground truth, an extra channel (absent from real recordings).
    "/opg/sim/truth": "opg_sim_msgs/msg/FrameTruth",
}
REQUIRED_TOPICS = set(TOPICS) - {"/opg/pose/truth", "/opg/sim/truth"}
METADATA_KEYS = {"format_version", "scene", "seed", "feature_dim", "sensor_config", "generator"}


def decode_recording(path: Path) -> dict[str, Any]:
    """Reads `path` with `mcap` and `mcap_ros2` only, checks the format's invariants, and returns
    `{"meta": {...}, "counts": {topic: n}, "frames": sorted frame indices}`."""
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f)
        header = reader.get_header()
        assert header.profile == "ros2"
        metas = [m for m in reader.iter_metadata() if m.name == "opg.recording"]
        assert len(metas) == 1, "expected exactly one opg.recording metadata record"
        meta = dict(metas[0].metadata)
        assert METADATA_KEYS <= set(meta), f"missing metadata keys: {METADATA_KEYS - set(meta)}"
        assert meta["format_version"] == "2"
        assert meta["generator"]
        int(meta["seed"])
        json.loads(meta["sensor_config"])
        counts: Counter[str] = Counter()
        sequences: dict[str, set[int]] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            counts[channel.topic] += 1
            if channel.topic in TOPICS:
                assert schema is not None and schema.name == TOPICS[channel.topic]
                assert schema.encoding == "ros2msg"
                assert channel.message_encoding == "cdr"
                seqs = sequences.setdefault(channel.topic, set())
                assert message.sequence not in seqs, f"{channel.topic}: sequence repeats"
                seqs.add(message.sequence)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        by_id = {cid: ch.topic for cid, ch in summary.channels.items()}
        stats = {by_id[cid]: n for cid, n in summary.statistics.channel_message_counts.items()}
        assert stats == dict(counts)

    assert REQUIRED_TOPICS <= set(counts), f"missing topics: {REQUIRED_TOPICS - set(counts)}"
    frames = sequences["/opg/pose/odom"]
    for topic in REQUIRED_TOPICS:
        assert sequences[topic] == frames, f"{topic} covers other frames than /opg/pose/odom"

    feature_dim = int(meta["feature_dim"])
    decoded: Counter[str] = Counter()
    # Per frame: (segments, detections) of the format's messages and of the truth message.
    shapes: dict[str, dict[int, tuple[int, int]]] = {"format": {}, "truth": {}}
    for m in mcap_ros2_reader.read_ros2_messages(str(path), topics=list(TOPICS)):
        topic, msg = m.channel.topic, m.ros_msg
        decoded[topic] += 1
        if topic == "/opg/sim/truth":
            assert msg.frame_index == m.sequence_count
            for s in msg.segments:
                assert list(s.object_ids) == sorted(set(s.object_ids))
            assert all(d >= -1 for d in msg.detection_object_ids)
            shapes["truth"][msg.frame_index] = (len(msg.segments), len(msg.detection_object_ids))
            continue
        if topic == "/opg/segments":
            n_det = shapes["format"].get(msg.frame_index, (0, 0))[1]
            shapes["format"][msg.frame_index] = (len(msg.segments), n_det)
        if topic == "/opg/detections":
            n_seg = shapes["format"].get(msg.frame_index, (0, 0))[0]
            shapes["format"][msg.frame_index] = (n_seg, len(msg.detections))
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        assert stamp_ns == m.log_time_ns, f"{topic} {m.sequence_count}: stamp != log time"
        if topic.startswith("/opg/pose/"):
            q = msg.pose.orientation
            assert math.isclose(math.hypot(q.x, q.y, q.z, q.w), 1.0, rel_tol=1e-6)
            assert msg.header.frame_id == ("odom" if topic.endswith("odom") else "world")
        elif topic == "/opg/segments":
            assert msg.frame_index == m.sequence_count
            assert msg.intrinsics.width > 0 and msg.intrinsics.fx > 0
            for s in msg.segments:
                assert len(s.feature) == feature_dim
                assert len(s.points_in_camera) % 3 == 0
                assert len(s.mask_centroid_px) == 2
                assert 0.0 <= s.confidence <= 1.0
        elif topic == "/opg/structure":
            names = [(f.name, f.offset, f.datatype, f.count) for f in msg.fields]
            assert names == [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1)]
            assert msg.point_step == 12 and not msg.is_bigendian
            assert len(msg.data) == msg.width * msg.height * 12 == msg.row_step * msg.height
        elif topic == "/opg/detections":
            assert msg.frame_index == m.sequence_count
            assert msg.fov_rad > 0
            for d in msg.detections:
                assert len(d.feature) == feature_dim
                assert -math.pi - 1e-6 <= d.bearing_rad <= math.pi + 1e-6
                if not d.has_range:
                    assert d.range_m == 0.0
    assert dict(decoded) == {t: n for t, n in counts.items() if t in TOPICS}
    # The truth, where present, has one entry per segment and per detection of its frame.
    for index, shape in shapes["truth"].items():
        assert shape == shapes["format"][index], f"frame {index}: truth {shape}"
    return {"meta": meta, "counts": dict(counts), "frames": sorted(frames)}


def test_opg_world_record_is_readable_by_independent_tools(tmp_path: Path) -> None:
    opg_bin = os.environ.get("OPG_BIN")
    if not opg_bin:
        pytest.skip("OPG_BIN is not set: point it at the `opg` binary (e.g. target/debug/opg)")
    out = tmp_path / "run.mcap"
    proc = subprocess.run(
        [
            opg_bin,
            "world",
            "record",
            str(REPO / "crates" / "opg-sim" / "data" / "apartment.scene.json"),
            "-o",
            str(out),
            "--frames",
            "30",
            "--json",
        ],
        capture_output=True,
        text=True,
        check=False,
        cwd=REPO,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    n = summary["frames"]
    assert n == 30
    result = decode_recording(out)
    assert result["counts"] == summary["messages_per_channel"]
    for topic, count in summary["messages_per_channel"].items():
        assert count == n, f"{topic} has {count} messages, expected one per frame ({n})"
    assert result["frames"] == list(range(n))
    assert result["counts"]["/opg/sim/truth"] == n, "a simulated recording has its truth"


def test_given_recording_decodes() -> None:
    path = os.environ.get("OPG_RECORDING")
    if not path:
        pytest.skip("OPG_RECORDING is not set: point it at a recording to decode")
    result = decode_recording(Path(path))
    assert result["frames"], "the recording has no frames"
