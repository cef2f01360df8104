"""The opg ROS 2 node (`opg ros run`) against real ROS 2 peers (issue 17, item 4).

Each test starts, in one loopback-only network namespace (`unshare -rn`, loopback up:
shared/docs/ros.md's network rule, no DDS traffic leaves the machine), the node on the
apartment fixture's graph and a peer process (`ros_peers/peer.py`):

- rclpy 7.1.6 over rmw_fastrtps_cpp (PyPI `ros-jazzy-rclpy[fastrtps]`) for the standard topics.
  rclpy needs rosidl-generated, compiled typesupport for every message type, and there is none
  for opg_msgs here, so that peer sends `detections` and reads `opg/status` through the
  `cyclonedds` package in the same process, with the opg_msgs types made at test time from the
  `.msg` files (`ros_peers/msgdefs.py`);
- the `cyclonedds` package alone, every type (standard ones too) made from the `.msg` files the
  repository carries.

The peer moves a robot with the node's commands and streams its odometry and detections (the
landmarks of the graph's node-0 snapshot, seen from where the robot is), sends the phrase,
reads the markers, the status and `cmd_vel`, and cancels. The tests check what it saw: the
markers are the graph's, the phrase matched the object `opg query` names, the node drove the
robot towards the route within its limits, and cancel stopped it.
"""

from __future__ import annotations

import json
import math
import os
import shlex
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[2]
PEERS = Path(__file__).resolve().parent / "ros_peers"
sys.path.insert(0, str(PEERS))
from msgdefs import MsgTypes, parse_msg  # noqa: E402

PHRASE = "the mug on the coffee table in the living room"
# Limits below the defaults, so that the test sees the node apply its parameters.
PARAMS = {"max_linear_m_s": 0.3, "max_angular_rad_s": 1.0, "stale_timeout_s": 0.5}
# A run's wall-clock limit: a hang fails the test instead of blocking it.
TIMEOUT_S = 60


def _unshare_available() -> bool:
    try:
        return subprocess.run(["unshare", "-rn", "true"], capture_output=True, timeout=10).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


needs_namespace = pytest.mark.skipif(
    not _unshare_available(),
    reason="`unshare -rn` is not available (util-linux unshare and unprivileged user namespaces): "
    "the DDS peers must run in a loopback-only network namespace",
)


def _opg(opg_bin: Path, *args: str) -> str:
    out = subprocess.run([str(opg_bin), *args], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, f"opg {' '.join(args)} failed:\n{out.stderr}"
    return out.stdout


@pytest.fixture(scope="module")
def apartment(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The fixture's graph (`opg build`), its node-link export (`opg export`: counts, and the
    node-0 snapshot as detections) and the phrase's answer (`opg query`)."""
    path = os.environ.get("OPG_BIN")
    if not path:
        pytest.skip("OPG_BIN is not set: point it at the `opg` binary (e.g. target/release/opg)")
    opg_bin = Path(path)
    d = tmp_path_factory.mktemp("peers")
    g = d / "apartment.opg"
    _opg(opg_bin, "build", str(REPO / "fixtures/apartment.mcap"), "-o", str(g))
    export = d / "apartment.json"
    _opg(opg_bin, "export", str(g), "--format", "json", "-o", str(export))
    graph = json.loads(export.read_text())
    answer = json.loads(_opg(opg_bin, "query", str(g), PHRASE, "--json"))
    dets = d / "detections.json"
    dets.write_text(json.dumps(snapshot_detections(graph, 0)))
    params = d / "params.json"
    params.write_text(json.dumps(PARAMS))
    return {
        "bin": opg_bin,
        "graph": g,
        "export": graph,
        "answer": answer,
        "detections": dets,
        "params": params,
        "dir": d,
    }


def snapshot_detections(graph: dict[str, Any], node: int) -> dict[str, Any]:
    """Navigation node `node`'s snapshot in the exported graph as one panoramic frame of
    detections: what the robot sees standing at the node facing the map's x axis (snapshot
    bearings are in the world frame, so they are base bearings at yaw 0)."""
    (nav,) = [n for n in graph["nodes"] if n["type"] == "nav" and n["nav_id"] == node]
    assert nav["snapshot"], f"node {node} has an empty snapshot"
    return {
        "node_xy": nav["position_xy_m"],
        "fov_rad": 2 * math.pi,
        "detections": [
            {
                "bearing_rad": k["bearing_rad"],
                "range_m": k.get("range_m"),
                "label": k["label"],
                "feature": k["feature"],
                "confidence": k.get("confidence", 1.0),
            }
            for k in nav["snapshot"]
        ],
    }


def run_peer(apartment: dict[str, Any], stack: str, domain: int) -> tuple[dict[str, Any], dict[str, Any], float]:
    """The node and the peer in one loopback-only namespace; returns what the peer saw, the
    node's summary and the wall time (s)."""
    d = apartment["dir"] / stack
    d.mkdir(exist_ok=True)
    seen, node_out, node_err = d / "seen.json", d / "node.json", d / "node.err"
    node = shlex.join(
        [
            str(apartment["bin"]), "ros", "run", str(apartment["graph"]),
            "--params", str(apartment["params"]), "--domain-id", str(domain),
            "--duration", str(TIMEOUT_S), "--json",
        ]
    )
    peer = shlex.join(
        [
            sys.executable, str(PEERS / "peer.py"), "--stack", stack, "--domain", str(domain),
            "--goal", PHRASE, "--detections", str(apartment["detections"]), "--out", str(seen),
        ]
    )
    # The node is stopped when the peer is done (SIGTERM, not SIGINT: a non-interactive sh
    # starts background jobs with SIGINT ignored); the run fails if either failed.
    q = shlex.quote
    script = (
        f"ip link set lo up && {{ {node} > {q(str(node_out))} 2> {q(str(node_err))} & node=$!; "
        f"{peer}; rc=$?; kill -TERM $node; wait $node; nrc=$?; "
        f'[ $rc -ne 0 ] && exit $rc; [ $nrc -ne 0 ] && echo "node exited with $nrc"; exit $nrc; }}'
    )
    env = {**os.environ, "ROS_LOG_DIR": str(d / "ros_log"), "PYTHONUNBUFFERED": "1"}
    t0 = time.monotonic()
    proc = subprocess.Popen(
        ["unshare", "-rn", "sh", "-c", script],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, start_new_session=True,
    )
    try:
        out, _ = proc.communicate(timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        pytest.fail(f"{stack} peer and node did not finish in {TIMEOUT_S} s:\n{out}\n{_read(node_err)}")
    wall = time.monotonic() - t0
    assert proc.returncode == 0, f"{stack} peer failed (rc {proc.returncode}):\n{out}\n{_read(node_err)}"
    return json.loads(seen.read_text()), json.loads(node_out.read_text()), wall


def _read(p: Path) -> str:
    return p.read_text() if p.exists() else ""


def check_run(apartment: dict[str, Any], seen: dict[str, Any], node: dict[str, Any]) -> None:
    """What a peer saw, against the graph, `opg query` and the node's parameters."""
    assert "error" not in seen, f"{seen.get('error')}: matched {seen.get('matched')}"
    graph = apartment["export"]
    kinds = Counter(n["type"] for n in graph["nodes"])
    nav_edges = sum(e["type"] == "nav" for e in graph["edges"])

    # The graph markers (transient local: published before the peer joined).
    first = seen["markers"][0]["markers"]
    by_ns = Counter(m["ns"] for m in first)
    assert first[0]["action"] == 3, "the array must start with DELETEALL"
    assert by_ns["rooms"] == kinds["room"] > 0
    assert by_ns["objects"] == by_ns["object_labels"] == kinds["object"] > 0
    (nodes,) = [m for m in first if m["ns"] == "nodes"]
    (edges,) = [m for m in first if m["ns"] == "edges"]
    assert nodes["points"] == kinds["nav"] > 0
    assert edges["points"] == 2 * nav_edges > 0
    assert {m["frame_id"] for m in first} == {"map"}
    labels = {m["text"] for m in first if m["ns"] == "object_labels"}
    assert any(t.startswith("mug #") for t in labels), labels

    # The goal: the object `opg query` ranks first, and its goal node.
    best = apartment["answer"]["matches"][0]
    goal_node = apartment["answer"]["goal_nodes"][0]
    quoted = json.dumps(PHRASE)
    matched = [s for s in seen["statuses"] if s["goal"] == quoted and s["has_matched_object"]]
    assert matched, f"no status with the goal matched: {seen['statuses'][-3:]}"
    s0 = matched[0]
    assert s0["matched_object"] == best["object"], (s0, best)
    assert s0["matched_label"] == best["label"] == "mug", (s0, best)
    assert s0["has_goal_node"] and s0["goal_node"] == goal_node, (s0, goal_node)
    assert s0["frame_id"] == "map"
    routes = [s["route"] for s in matched if s["route"]]
    assert routes and routes[0][-1] == goal_node, routes[:1]
    assert any(s["state"] in ("servoing", "reacquiring") for s in matched), [s["state"] for s in matched]

    # Driving: the node turns the robot towards the route and drives it, within its limits
    # (unicycle: no v_y), and the robot the peer moves with those commands nears the route's
    # next node.
    t_goal, t_cancel = seen["goal_sent_at"][0], seen["cancel_sent_at"]
    driving = [c for c in seen["cmds"] if t_goal <= c["t"] <= t_cancel]
    assert sum(1 for c in driving if c["wz"]) >= 5, driving
    assert sum(1 for c in driving if c["vx"] > 0.05) >= 5, driving
    for c in seen["cmds"]:
        assert math.hypot(c["vx"], c["vy"]) <= PARAMS["max_linear_m_s"] + 1e-9, c
        assert abs(c["wz"]) <= PARAMS["max_angular_rad_s"] + 1e-9, c
        assert c["vy"] == c["vz"] == c["wx"] == c["wy"] == 0.0, c
    (next_node,) = [n for n in graph["nodes"] if n["type"] == "nav" and n["nav_id"] == routes[0][1]]
    poses = [p for p in seen["poses"] if p[0] <= t_cancel]

    def to_next(p: list[float]) -> float:
        return math.dist(p[1:3], next_node["position_xy_m"])

    assert to_next(poses[-1]) < to_next(poses[0]) - 0.1, (poses[0], poses[-1], next_node["position_xy_m"])

    # Cancel: a zero command, then nothing moving; the status says why.
    after = [c for c in seen["cmds"] if c["t"] > t_cancel]
    assert after, "no command after cancel"
    assert after[-1]["vx"] == after[-1]["wz"] == 0.0, after[-1]
    late = [c for c in after if (c["vx"] or c["wz"]) and c["t"] > t_cancel + 0.3]
    assert not late, late
    still = [p[1:] for p in seen["poses"] if p[0] > t_cancel + 0.3]
    assert len(still) >= 3 and all(p == still[0] for p in still), still
    stopped = [s for s in seen["statuses"] if s["t"] > t_cancel and s["state"] == "stopped"]
    assert stopped and stopped[-1]["reason"] == "cancelled", seen["statuses"][-1]

    # Every message the peer sent decoded and was accepted.
    assert seen["statuses"][-1]["messages_dropped"] == 0, seen["statuses"][-1]["last_drop"]
    assert node["dropped"] == 0, node
    assert node["received"] >= 2 * seen["frames_published"] + 2, (node, seen["frames_published"])


@pytest.mark.slow
@needs_namespace
def test_rclpy_peer_drives_and_cancels(apartment: dict[str, Any]) -> None:
    """rclpy (Fast DDS) for the standard topics, Cyclone DDS for opg_msgs (module docs)."""
    seen, node, wall = run_peer(apartment, "rclpy", domain=61)
    print(f"rclpy peer: {wall:.1f} s wall, discovery at {seen.get('discovered_at')} s")
    check_run(apartment, seen, node)


@pytest.mark.slow
@needs_namespace
def test_cyclonedds_peer_drives_and_cancels(apartment: dict[str, Any]) -> None:
    """Every topic through the `cyclonedds` package, types from the repository's `.msg` files."""
    seen, node, wall = run_peer(apartment, "cyclonedds", domain=62)
    print(f"cyclonedds peer: {wall:.1f} s wall, discovery at {seen.get('discovered_at')} s")
    check_run(apartment, seen, node)


# A generated message's typesupport import pulls rosidl_parser, whose lark-parser 0.12 imports
# `sre_parse` and `sre_constants` (deprecated since Python 3.11): not ours to fix, and only a warning.
@pytest.mark.filterwarnings("ignore:module 'sre_(parse|constants)' is deprecated:DeprecationWarning")
def test_msg_types_agree_with_rclpy() -> None:
    """The `.msg`-made types put on the wire what rclpy's generated ones do (each way)."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message, serialize_message
    from visualization_msgs.msg import Marker, MarkerArray

    types = MsgTypes(REPO / "crates/opg-ros/msg", REPO / "crates/opg-core/msg")
    assert types.dds_type_name("opg_msgs/NavStatus") == "opg_msgs::msg::dds_::NavStatus_"
    assert types["opg_msgs/PanoramicDetections"].__idl_typename__ == "opg_msgs::msg::dds_::PanoramicDetections_"
    for name in types.names():  # every file parses, builds and round-trips
        m = types.new(name)
        assert types[name].deserialize(m.serialize()) == m, name
    assert types.new("geometry_msgs/Quaternion").w == 1.0  # the .msg default value

    o = Odometry()
    o.header.frame_id, o.child_frame_id = "odom", "base_link"
    o.header.stamp.sec, o.header.stamp.nanosec = 7, 250
    o.pose.pose.position.x, o.pose.covariance[35] = 1.5, 0.25
    o.twist.twist.angular.z = -0.5
    mine = types["nav_msgs/Odometry"].deserialize(serialize_message(o))
    assert (mine.header.frame_id, mine.header.stamp.nanosec, mine.pose.covariance[35]) == ("odom", 250, 0.25)
    assert deserialize_message(mine.serialize(), Odometry) == o

    k = Marker(ns="objects", id=3, type=Marker.CUBE, text="mug #3")
    k.points = [k.pose.position] * 2
    k.texture.data = [1, 2, 3]
    arr = MarkerArray(markers=[k, Marker()])
    mine = types["visualization_msgs/MarkerArray"].deserialize(serialize_message(arr))
    assert [(m.ns, m.id, m.type, m.text) for m in mine.markers] == [("objects", 3, 1, "mug #3"), ("", 0, 0, "")]
    assert deserialize_message(mine.serialize(), MarkerArray) == arr


def test_msg_parser_reads_every_form() -> None:
    fields = parse_msg(
        "# comment\nint32 A=1\nstring B = 'x'\nuint8 x 3\nfloat32[] f  # trailing\n"
        "string<=5 s\nfloat64[36] c\nDetection[<=4] d\nHeader h\ngeometry_msgs/Pose p\n",
        "opg_msgs",
    )
    assert [(f.name, f.base, f.array, f.string_bound, f.default) for f in fields] == [
        ("x", "uint8", None, None, "3"),
        ("f", "float32", -1, None, None),
        ("s", "string", None, 5, None),
        ("c", "float64", ("fixed", 36), None, None),
        ("d", "opg_msgs/Detection", ("bounded", 4), None, None),
        ("h", "std_msgs/Header", None, None, None),
        ("p", "geometry_msgs/Pose", None, None, None),
    ]
    with pytest.raises(ValueError, match="not a .msg field"):
        parse_msg("int32 BadName\n", "p")
