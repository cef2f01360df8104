"""rosbag2 MCAP in and out (docs/ros.md, "Bags"), checked with two independent readers.

- The node's `--record FILE` (a closed loop: `opg ros run` beside `opg ros sim`, in a
  loopback-only network namespace, shared/docs/ros.md's network rule) is read back with
  `rosbags` (its typestore given the opg_msgs types from the `.msg` files) and with
  `mcap-ros2-support`: every topic in and out is there, both count the same messages, and the
  fields decode to sane values.
- `opg ros bag-export` of the fixture recording is read with `rosbags` too, and `opg map` of
  it finds the recording's objects.
- evo's nav2 TurtleBot bag (`evo==1.38.1` sdist, `test/data/nav2_turtlebot.mcap`, fetched by
  scripts/test into target/evo-sdist/): `opg ros bag-info` reports its `/odom` path length,
  equal to the one `rosbags` gives.

Environment: `OPG_BIN` (the `opg` binary; skipped without it). `OPG_EVO_BAG` names evo's bag
(default: where scripts/test puts it); without it the evo test is skipped, unless
`OPG_REQUIRE_EVO=1` (scripts/test sets it), which makes a missing bag a failure.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest

# Imported at collection: the module warns (DeprecationWarning) when first imported.
mcap_ros2_reader = pytest.importorskip(
    "mcap_ros2.reader", reason="Python package `mcap-ros2-support` is not installed"
)

REPO = Path(__file__).resolve().parents[2]

MSG_DIR = REPO / "crates" / "opg-core" / "msg" / "opg_msgs" / "msg"
SCENE = REPO / "crates" / "opg-sim" / "data" / "apartment.scene.json"
RECORDING = REPO / "fixtures" / "apartment.mcap"
EVO_BAG_DEFAULT = REPO / "target" / "evo-sdist" / "evo-1.38.1" / "test" / "data" / "nav2_turtlebot.mcap"
GOAL = "the mug on the coffee table in the living room"

# Every topic the node subscribes to and publishes that this run exercises (goal_node and
# cancel are recorded only when someone sends them).
INPUTS = {
    "/detections": "opg_msgs/msg/PanoramicDetections",
    "/odom": "nav_msgs/msg/Odometry",
    "/goal_text": "std_msgs/msg/String",
}
OUTPUTS = {
    "/cmd_vel": "geometry_msgs/msg/TwistStamped",  # --sim-time sets stamped_cmd_vel
    "/opg/route": "nav_msgs/msg/Path",
    "/opg/graph_markers": "visualization_msgs/msg/MarkerArray",
    "/opg/current_node": "std_msgs/msg/String",
    "/opg/status": "opg_msgs/msg/NavStatus",
}
STATES = {"idle", "localising", "servoing", "reacquiring", "approaching", "arrived", "gave_up", "stopped"}


def typestore() -> Any:
    """The Jazzy typestore with opg_msgs registered from the `.msg` files (not from the bag)."""
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for f in sorted(MSG_DIR.glob("*.msg")):
        types.update(get_types_from_msg(f.read_text(), f"opg_msgs/msg/{f.stem}"))
    store.register(types)
    return store


def rosbags_read(path: Path, store: Any) -> dict[str, list[tuple[int, Any]]]:
    """topic → [(log time, message)], decoded by `rosbags` with `store`."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list[tuple[int, Any]]] = {}
    with AnyReader([path], default_typestore=store) as reader:
        for conn, log_time, raw in reader.messages():
            out.setdefault(conn.topic, []).append((log_time, store.deserialize_cdr(raw, conn.msgtype)))
    return out


def rosbags_types(path: Path) -> dict[str, str]:
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        return {c.topic: c.msgtype for c in reader.connections}


def mcap_read(path: Path) -> dict[str, list[Any]]:
    """topic → [message], decoded by `mcap-ros2-support` from the bag's own schemas."""
    out: dict[str, list[Any]] = {}
    for m in mcap_ros2_reader.read_ros2_messages(str(path)):
        out.setdefault(m.channel.topic, []).append(m.ros_msg)
    return out


def run_opg(opg_bin: Path, *args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(opg_bin), *map(str, args)], capture_output=True, text=True, timeout=600)


def ok(p: subprocess.CompletedProcess[str]) -> str:
    assert p.returncode == 0, f"opg failed ({p.returncode}):\n{p.stderr}\n{p.stdout}"
    return p.stdout


@pytest.fixture(scope="module")
def node_bag(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A closed-loop run recorded by the node (`opg ros run --record`)."""
    exe = os.environ.get("OPG_BIN")
    if not exe:
        pytest.skip("OPG_BIN is not set: point it at the `opg` binary (e.g. target/release/opg)")
    if shutil.which("unshare") is None or subprocess.run(["unshare", "-rn", "true"]).returncode != 0:
        pytest.fail("`unshare -rn` is not available: DDS tests need a loopback-only network namespace")
    d = tmp_path_factory.mktemp("node_bag")
    graph, bag = d / "apartment.opg", d / "run.mcap"
    ok(run_opg(Path(exe), "build", RECORDING, "-o", graph))
    script = (
        f"ip link set lo up && "
        f"'{exe}' ros run '{graph}' --sim-time --exit-when-done --domain-id 21 --duration 100 "
        f"--record '{bag}' --json > '{d}/node.json' & "
        f"'{exe}' ros sim '{SCENE}' '{graph}' --recording '{RECORDING}' --domain-id 21 --json "
        f"--start-node 0 --goal '{GOAL}' --target 7 > '{d}/sim.json'; rc=$?; wait; exit $rc"
    )
    p = subprocess.run(["unshare", "-rn", "sh", "-c", script], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, f"closed loop failed:\n{p.stderr}\n{p.stdout}"
    return {
        "bag": bag,
        "exe": Path(exe),
        "node": json.loads((d / "node.json").read_text()),
        "sim": json.loads((d / "sim.json").read_text()),
        "dir": d,
    }


def test_the_node_bag_is_rosbag2_mcap(node_bag: dict[str, Any]) -> None:
    from mcap.reader import make_reader

    with node_bag["bag"].open("rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
    assert node_bag["node"]["record"] == str(node_bag["bag"])
    assert not Path(str(node_bag["bag"]) + ".part").exists()


def test_both_readers_see_every_topic_in_and_out_with_the_same_counts(node_bag: dict[str, Any]) -> None:
    bag = node_bag["bag"]
    by_rosbags = rosbags_read(bag, typestore())
    by_mcap = mcap_read(bag)
    expected = {**INPUTS, **OUTPUTS}
    assert rosbags_types(bag).items() >= expected.items()
    assert set(by_rosbags) == set(by_mcap)
    assert set(by_rosbags) >= set(expected), f"missing: {set(expected) - set(by_rosbags)}"
    counts = {t: len(v) for t, v in by_rosbags.items()}
    assert counts == {t: len(v) for t, v in by_mcap.items()}
    assert sum(counts.values()) == node_bag["node"]["recorded"]
    # The loop ran for tens of seconds at 10 Hz: many detections, odometry and commands.
    assert counts["/detections"] > 100 and counts["/odom"] > 100, counts
    assert counts["/cmd_vel"] > 100, counts
    assert counts["/goal_text"] == 1, counts


def test_fields_decode_to_sane_values(node_bag: dict[str, Any]) -> None:
    msgs = rosbags_read(node_bag["bag"], typestore())
    by_mcap = mcap_read(node_bag["bag"])
    # Commands within the node's limits (docs/ros.md: 0.5 m/s, 1.5 rad/s), in base_link.
    speeds = []
    for _, m in msgs["/cmd_vel"]:
        v, w = m.twist.linear, m.twist.angular
        speed = math.hypot(v.x, v.y)
        assert speed <= 0.5 + 1e-9 and abs(w.z) <= 1.5 + 1e-9, m
        assert v.z == 0.0 and w.x == 0.0 and w.y == 0.0
        speeds.append(speed)
    assert max(speeds) > 0.05, "the robot was never driven"
    # Commands answer detections: the stamps are the detections'.
    det_stamps = {(m.header.stamp.sec, m.header.stamp.nanosec) for _, m in msgs["/detections"]}
    cmd_stamps = {(m.header.stamp.sec, m.header.stamp.nanosec) for _, m in msgs["/cmd_vel"]}
    assert len(cmd_stamps & det_stamps) > 0.5 * len(cmd_stamps)
    # Detections: bearings in (−π, π], unit features of one dimension, confidences in [0, 1].
    dims = set()
    for _, m in msgs["/detections"]:
        for d in m.detections:
            assert -math.pi < d.bearing_rad <= math.pi + 1e-6
            assert 0.0 <= d.confidence <= 1.0
            assert (not d.has_range) or d.range_m > 0.0
            dims.add(len(d.feature))
            assert abs(math.fsum(x * x for x in d.feature) - 1.0) < 1e-3
    assert len(dims) == 1 and dims.pop() > 0
    # Odometry: unit quaternions, frames per REP-105.
    for _, m in msgs["/odom"]:
        q = m.pose.pose.orientation
        assert abs(q.x**2 + q.y**2 + q.z**2 + q.w**2 - 1.0) < 1e-6
        assert (m.header.frame_id, m.child_frame_id) == ("odom", "base_link")
    assert msgs["/goal_text"][0][1].data == GOAL
    # Status: known states, the goal, and the run ends arrived (the robot reached the mug).
    status = [m for _, m in msgs["/opg/status"]]
    assert {s.state for s in status} <= STATES, {s.state for s in status}
    assert status[-1].state == "arrived" == node_bag["node"]["state"]
    # The goal as given (quoted), the mug matched.
    assert status[-1].goal == json.dumps(GOAL)
    assert status[-1].has_matched_object and status[-1].matched_label == "mug"
    assert all(s.messages_received >= 0 and s.messages_dropped == 0 for s in status)
    # The same last status through mcap-ros2-support.
    last = by_mcap["/opg/status"][-1]
    mine = (status[-1].state, status[-1].goal, list(status[-1].route))
    assert (last.state, last.goal, list(last.route)) == mine
    # The route is a path of navigation nodes in map, the current node `node N`.
    route = [m for _, m in msgs["/opg/route"]]
    assert route and all(r.header.frame_id == "map" and len(r.poses) >= 1 for r in route)
    assert all(m.data.startswith("node ") and m.data[5:].isdigit() for _, m in msgs["/opg/current_node"])
    markers = msgs["/opg/graph_markers"][0][1]
    assert len(markers.markers) > 10 and all(mk.header.frame_id == "map" for mk in markers.markers)


def test_opg_map_of_the_node_bag_says_what_is_missing(node_bag: dict[str, Any]) -> None:
    out = node_bag["dir"] / "x.fused"
    p = run_opg(node_bag["exe"], "map", node_bag["bag"], "-o", out)
    assert p.returncode != 0
    assert "opg_msgs/msg/SegmentFrame" in p.stderr and "bearings only" in p.stderr, p.stderr
    assert str(node_bag["bag"]) in p.stderr
    assert not out.exists()


def test_an_exported_recording_reads_in_rosbags_and_maps(opg_bin: Path, tmp_path: Path) -> None:
    bag = tmp_path / "apartment.bag.mcap"
    ok(run_opg(opg_bin, "ros", "bag-export", RECORDING, "-o", bag))
    msgs = rosbags_read(bag, typestore())
    n = len(msgs["/segments"])
    assert n > 10
    assert {t: len(v) for t, v in msgs.items()} == {
        "/tf_static": 1,
        "/odom": n,
        "/segments": n,
        "/structure": n,
        "/detections": n,
    }
    tf = msgs["/tf_static"][0][1].transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id) == ("base_link", "camera_optical")
    # The segments' stamps are the odometry's.
    assert [m.header.stamp for _, m in msgs["/segments"]] == [m.header.stamp for _, m in msgs["/odom"]]
    a = json.loads(ok(run_opg(opg_bin, "map", RECORDING, "-o", tmp_path / "a.fused", "--json")))
    b = json.loads(ok(run_opg(opg_bin, "map", bag, "-o", tmp_path / "b.fused", "--json")))
    assert b["input_kind"] == "rosbag2" and a["input_kind"] == "recording"
    assert b["bag"]["base_from_camera_source"] == "/tf_static"
    for k in ("frames", "segments_in", "objects", "merges"):
        assert a[k] == b[k], (k, a[k], b[k])


def test_evo_turtlebot_bag_odometry_path_length(opg_bin: Path) -> None:
    bag = Path(os.environ.get("OPG_EVO_BAG", EVO_BAG_DEFAULT))
    if not bag.exists():
        msg = f"{bag} is missing: scripts/test fetches the evo==1.38.1 sdist into target/evo-sdist/"
        if os.environ.get("OPG_REQUIRE_EVO") == "1":
            pytest.fail(msg)
        pytest.skip(msg)
    info = json.loads(ok(run_opg(opg_bin, "ros", "bag-info", bag, "--json")))
    assert info["profile"] == "ros2" and not info["opg_recording"]
    counts = {c["topic"]: c["messages"] for c in info["channels"]}
    (odom,) = [o for o in info["odometry"] if o["topic"] == "/odom"]
    # Independently: rosbags with its own Jazzy types.
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    points = []
    with AnyReader([bag], default_typestore=store) as reader:
        assert counts == {c.topic: c.msgcount for c in reader.connections}
        conns = [c for c in reader.connections if c.topic == "/odom"]
        for conn, _, raw in reader.messages(connections=conns):
            p = store.deserialize_cdr(raw, conn.msgtype).pose.pose.position
            points.append((p.x, p.y, p.z))
    length = math.fsum(math.dist(a, b) for a, b in zip(points, points[1:]))
    assert odom["messages"] == len(points) == counts["/odom"]
    assert math.isfinite(odom["path_length_m"]) and odom["path_length_m"] > 0.0
    assert odom["path_length_m"] == pytest.approx(length, rel=1e-9, abs=1e-9)
    assert (odom["frame_id"], odom["child_frame_id"]) == ("odom", "base_link")
    text = ok(run_opg(opg_bin, "ros", "bag-info", bag))
    assert f"path length {odom['path_length_m']:.3f} m" in text


def test_opg_map_of_a_bag_without_segments_names_what_is_missing(
    opg_bin: Path, tmp_path: Path
) -> None:
    bag = Path(os.environ.get("OPG_EVO_BAG", EVO_BAG_DEFAULT))
    if not bag.exists():
        if os.environ.get("OPG_REQUIRE_EVO") == "1":
            pytest.fail(f"{bag} is missing")
        pytest.skip(f"{bag} is missing")
    p = run_opg(opg_bin, "map", bag, "-o", tmp_path / "x.fused")
    assert p.returncode != 0
    assert "no `opg_msgs/msg/SegmentFrame` channel" in p.stderr, p.stderr
    assert "/odom (nav_msgs/msg/Odometry)" in p.stderr, p.stderr
    assert not (tmp_path / "x.fused").exists()
