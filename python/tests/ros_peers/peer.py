"""A real ROS 2 peer of the opg node (`opg ros run`), for `python/tests/test_ros_peers.py`.

Run inside the test's loopback-only network namespace, beside the node:

    python peer.py --stack rclpy|cyclonedds --domain D --goal PHRASE \
        --detections DETS.json --out SEEN.json

It waits for the node's graph markers (transient local) and for the node's subscriptions, then
streams odometry and detections at 10 Hz stamped with the system clock, from a robot that
starts at a graph node, sees the landmarks of that node's snapshot (`DETS.json`) and moves as
the node's commands say (`World`), sends the goal phrase, records the
commands, markers and status it reads, sends `cancel`, keeps streaming a while and writes what
it saw to `SEEN.json`. The test judges it; the peer only exits non-zero when it cannot run.

Stacks:
- `rclpy`: rclpy 7.1.6 over rmw_fastrtps_cpp with the installed message packages for every
  standard topic (goal_text, odom, cancel, cmd_vel, opg/graph_markers). rclpy can only use a
  message type whose typesupport was generated and compiled by rosidl (its `_TYPE_SUPPORT`
  C extension; even `raw=True` subscriptions and serialized publishing need it), and opg_msgs
  has none here. So the opg_msgs topics (`detections` in, `opg/status` out) go through the
  `cyclonedds` package in the same process, with the types made at run time from the
  repository's `.msg` files (`msgdefs.py`).
- `cyclonedds`: every topic through the `cyclonedds` package, standard types made from the
  `.msg` copies in `crates/opg-ros/msg/`, opg_msgs from `crates/opg-core/msg/`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from msgdefs import MsgTypes  # noqa: E402

REPO = Path(__file__).resolve().parents[3]

# shared/docs/ros.md: without multicast Cyclone needs a unicast peer list to discover fast.
CYCLONE_CONFIG = """<CycloneDDS><Domain Id="any">
  <General><Interfaces><NetworkInterface name="lo"/></Interfaces>
    <AllowMulticast>false</AllowMulticast></General>
  <Discovery><ParticipantIndex>auto</ParticipantIndex>
    <MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>
    <Peers><Peer address="127.0.0.1"/></Peers></Discovery>
</Domain></CycloneDDS>"""


def now_ns() -> int:
    return time.time_ns()


def stamp(types: MsgTypes, ns: int) -> Any:
    return types.new("builtin_interfaces/Time", sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class Cyclone:
    """Cyclone DDS readers and writers of `.msg`-defined types, with the node's QoS
    (docs/ros.md: reliable, keep last 10; the latched topics transient local, keep last 1)."""

    def __init__(self, domain: int) -> None:
        from cyclonedds.core import Policy, Qos
        from cyclonedds.domain import Domain, DomainParticipant
        from cyclonedds.util import duration

        self.types = MsgTypes(REPO / "crates/opg-ros/msg", REPO / "crates/opg-core/msg")
        self._domain = Domain(domain, CYCLONE_CONFIG)
        self.participant = DomainParticipant(domain)
        # Plain CDR (XCDR1), what ROS 2 peers and ros2-client use.
        common = [
            Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
            Policy.DataRepresentation(use_cdrv0_representation=True),
        ]
        self.qos = Qos(*common, Policy.Durability.Volatile, Policy.History.KeepLast(10))
        self.latched = Qos(*common, Policy.Durability.TransientLocal, Policy.History.KeepLast(1))

    def _topic(self, name: str, type_name: str) -> Any:
        from cyclonedds.topic import Topic

        return Topic(self.participant, f"rt/{name}", self.types[type_name])

    def writer(self, name: str, type_name: str) -> Any:
        from cyclonedds.pub import DataWriter

        return DataWriter(self.participant, self._topic(name, type_name), qos=self.qos)

    def reader(self, name: str, type_name: str, latched: bool = False) -> Any:
        from cyclonedds.sub import DataReader

        qos = self.latched if latched else self.qos
        return DataReader(self.participant, self._topic(name, type_name), qos=qos)


def status_dict(m: Any) -> dict[str, Any]:
    return {
        "state": m.state,
        "goal": m.goal,
        "has_goal_node": bool(m.has_goal_node),
        "goal_node": int(m.goal_node),
        "has_matched_object": bool(m.has_matched_object),
        "matched_object": int(m.matched_object),
        "matched_label": m.matched_label,
        "match_explanation": m.match_explanation,
        "reason": m.reason,
        "current_node": m.current_node,
        "route": [int(r) for r in m.route],
        "events": list(m.events),
        "messages_received": int(m.messages_received),
        "messages_dropped": int(m.messages_dropped),
        "last_drop": m.last_drop,
        "stale_stops": int(m.stale_stops),
        "frame_id": m.header.frame_id,
    }


def markers_list(m: Any) -> list[dict[str, Any]]:
    return [
        {
            "ns": k.ns,
            "id": int(k.id),
            "type": int(k.type),
            "action": int(k.action),
            "frame_id": k.header.frame_id,
            "points": len(k.points),
            "text": k.text,
        }
        for k in m.markers
    ]


def twist_dict(m: Any) -> dict[str, float]:
    return {
        "vx": m.linear.x,
        "vy": m.linear.y,
        "vz": m.linear.z,
        "wx": m.angular.x,
        "wy": m.angular.y,
        "wz": m.angular.z,
    }


class CycloneBus:
    """Every topic through Cyclone DDS."""

    def __init__(self, domain: int) -> None:
        self.dds = Cyclone(domain)
        T = self.dds.types
        self.T = T
        self.goal_w = self.dds.writer("goal_text", "std_msgs/String")
        self.cancel_w = self.dds.writer("cancel", "std_msgs/Empty")
        self.odom_w = self.dds.writer("odom", "nav_msgs/Odometry")
        self.det_w = self.dds.writer("detections", "opg_msgs/PanoramicDetections")
        self.cmd_r = self.dds.reader("cmd_vel", "geometry_msgs/Twist")
        self.markers_r = self.dds.reader("opg/graph_markers", "visualization_msgs/MarkerArray", True)
        self.status_r = self.dds.reader("opg/status", "opg_msgs/NavStatus")

    def matched(self) -> dict[str, int]:
        return {
            "goal_text": len(self.goal_w.get_matched_subscriptions()),
            "cancel": len(self.cancel_w.get_matched_subscriptions()),
            "odom": len(self.odom_w.get_matched_subscriptions()),
            "detections": len(self.det_w.get_matched_subscriptions()),
        }

    def send_goal(self, text: str) -> None:
        self.goal_w.write(self.T.new("std_msgs/String", data=text))

    def send_cancel(self) -> None:
        self.cancel_w.write(self.T.new("std_msgs/Empty"))

    def send_odom(self, ns: int, pose: tuple[float, float, float]) -> None:
        T = self.T
        m = T.new(
            "nav_msgs/Odometry",
            header=T.new("std_msgs/Header", stamp=stamp(T, ns), frame_id="odom"),
            child_frame_id="base_link",
        )
        m.pose.pose.position.x, m.pose.pose.position.y = pose[0], pose[1]
        m.pose.pose.orientation.z, m.pose.pose.orientation.w = math.sin(pose[2] / 2), math.cos(pose[2] / 2)
        self.odom_w.write(m)

    def send_detections(self, ns: int, frame: int, dets: dict[str, Any]) -> None:
        self.det_w.write(detections_msg(self.T, ns, frame, dets))

    def poll(self) -> tuple[list[Any], list[Any], list[Any]]:
        return (
            [twist_dict(m) for m in self.cmd_r.take(N=100)],
            [markers_list(m) for m in self.markers_r.take(N=10)],
            [status_dict(m) for m in self.status_r.take(N=100)],
        )

    def close(self) -> None:
        pass


class World:
    """The robot in the map frame, moved by the commands it gets (unicycle: v_x and ω applied
    for the time between two sensor frames), and what it sees from there: the landmarks of a
    node's snapshot (`DETS.json`: the node's position and its keypoints, world bearings and
    ranges), each at a fixed map position (one without a range stays at a fixed world
    bearing). Odometry is the pose relative to the start, with no drift."""

    def __init__(self, dets: dict[str, Any]) -> None:
        self.x, self.y = dets["node_xy"]
        self.start = (self.x, self.y)
        self.yaw = 0.0
        self.fov_rad = float(dets["fov_rad"])
        self.landmarks = []
        for d in dets["detections"]:
            r, b = d.get("range_m"), float(d["bearing_rad"])
            at = None if r is None else (self.x + r * math.cos(b), self.y + r * math.sin(b))
            self.landmarks.append((d, b, at))

    def step(self, vx: float, wz: float, dt: float) -> None:
        self.x += vx * math.cos(self.yaw) * dt
        self.y += vx * math.sin(self.yaw) * dt
        self.yaw = math.atan2(math.sin(self.yaw + wz * dt), math.cos(self.yaw + wz * dt))

    def odom(self) -> tuple[float, float, float]:
        return (self.x - self.start[0], self.y - self.start[1], self.yaw)

    def seen(self) -> dict[str, Any]:
        out = []
        for d, world_bearing, at in self.landmarks:
            if at is None:
                bearing, rng = world_bearing - self.yaw, None
            else:
                dx, dy = at[0] - self.x, at[1] - self.y
                bearing, rng = math.atan2(dy, dx) - self.yaw, math.hypot(dx, dy)
            bearing = math.atan2(math.sin(bearing), math.cos(bearing))
            out.append({**d, "bearing_rad": bearing, "range_m": rng})
        return {"fov_rad": self.fov_rad, "detections": out}


def detections_msg(T: MsgTypes, ns: int, frame: int, dets: dict[str, Any]) -> Any:
    return T.new(
        "opg_msgs/PanoramicDetections",
        header=T.new("std_msgs/Header", stamp=stamp(T, ns), frame_id="base_link"),
        frame_index=frame,
        fov_rad=float(dets["fov_rad"]),
        detections=[
            T.new(
                "opg_msgs/Detection",
                bearing_rad=float(d["bearing_rad"]),
                has_range=d.get("range_m") is not None,
                range_m=float(d.get("range_m") or 0.0),
                label=d["label"],
                feature=[float(x) for x in d["feature"]],
                confidence=float(d.get("confidence", 1.0)),
            )
            for d in dets["detections"]
        ],
    )


class RclpyBus:
    """rclpy for the standard topics; Cyclone DDS (types from the `.msg` files) for the
    opg_msgs ones, which rclpy cannot type here (module docs)."""

    def __init__(self, domain: int) -> None:
        import rclpy
        import rclpy.executors
        from geometry_msgs.msg import Twist
        from nav_msgs.msg import Odometry
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Empty, String
        from visualization_msgs.msg import MarkerArray

        # A loopback-only namespace has no multicast route, and Fast DDS announces itself by
        # multicast only unless told the range is this host: then it sends its discovery to
        # 127.0.0.1 by unicast as well (Jazzy's ROS_AUTOMATIC_DISCOVERY_RANGE). Without it,
        # it is found only when a peer announces to it first (slow, and never by Cyclone).
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self.rclpy = rclpy
        self.String, self.Empty, self.Odometry = String, Empty, Odometry
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("opg_peer_rclpy", context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        q = QoSProfile(
            depth=10,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
            history=HistoryPolicy.KEEP_LAST,
        )
        latched = QoSProfile(
            depth=1,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
            history=HistoryPolicy.KEEP_LAST,
        )
        self.goal_p = self.node.create_publisher(String, "goal_text", q)
        self.cancel_p = self.node.create_publisher(Empty, "cancel", q)
        self.odom_p = self.node.create_publisher(Odometry, "odom", q)
        self._cmds: list[Any] = []
        self._markers: list[Any] = []
        self.node.create_subscription(Twist, "cmd_vel", lambda m: self._cmds.append(twist_dict(m)), q)
        self.node.create_subscription(
            MarkerArray, "opg/graph_markers", lambda m: self._markers.append(markers_list(m)), latched
        )
        self.dds = Cyclone(domain)
        self.T = self.dds.types
        self.det_w = self.dds.writer("detections", "opg_msgs/PanoramicDetections")
        self.status_r = self.dds.reader("opg/status", "opg_msgs/NavStatus")

    def matched(self) -> dict[str, int]:
        return {
            "goal_text": self.goal_p.get_subscription_count(),
            "cancel": self.cancel_p.get_subscription_count(),
            "odom": self.odom_p.get_subscription_count(),
            "detections": len(self.det_w.get_matched_subscriptions()),
        }

    def send_goal(self, text: str) -> None:
        self.goal_p.publish(self.String(data=text))

    def send_cancel(self) -> None:
        self.cancel_p.publish(self.Empty())

    def send_odom(self, ns: int, pose: tuple[float, float, float]) -> None:
        m = self.Odometry()
        m.header.stamp.sec, m.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
        m.header.frame_id, m.child_frame_id = "odom", "base_link"
        m.pose.pose.position.x, m.pose.pose.position.y = pose[0], pose[1]
        m.pose.pose.orientation.z, m.pose.pose.orientation.w = math.sin(pose[2] / 2), math.cos(pose[2] / 2)
        self.odom_p.publish(m)

    def send_detections(self, ns: int, frame: int, dets: dict[str, Any]) -> None:
        self.det_w.write(detections_msg(self.T, ns, frame, dets))

    def poll(self) -> tuple[list[Any], list[Any], list[Any]]:
        self.executor.spin_once(timeout_sec=0.0)
        cmds, self._cmds = self._cmds, []
        markers, self._markers = self._markers, []
        return cmds, markers, [status_dict(m) for m in self.status_r.take(N=100)]

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--stack", choices=["rclpy", "cyclonedds"], required=True)
    ap.add_argument("--domain", type=int, required=True)
    ap.add_argument("--goal", required=True)
    ap.add_argument("--detections", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--discovery-timeout", type=float, default=10.0)
    ap.add_argument("--drive-s", type=float, default=2.0)
    ap.add_argument("--after-cancel-s", type=float, default=1.0)
    a = ap.parse_args()
    dets = json.loads(a.detections.read_text())
    t0 = time.monotonic()
    seen: dict[str, Any] = {"stack": a.stack, "cmds": [], "markers": [], "statuses": [], "goal_sent_at": []}

    def t() -> float:
        return round(time.monotonic() - t0, 4)

    bus: Any = RclpyBus(a.domain) if a.stack == "rclpy" else CycloneBus(a.domain)
    seen["setup_s"] = t()
    world = World(dets)
    seen["poses"] = []
    frame = 0
    next_sensor = time.monotonic()
    last_step: float | None = None

    def pump(stream: bool) -> None:
        """Read everything waiting; publish odometry and detections when due (10 Hz)."""
        nonlocal frame, next_sensor, last_step
        cmds, markers, statuses = bus.poll()
        now = t()
        seen["cmds"] += [{"t": now, **c} for c in cmds]
        seen["markers"] += [{"t": now, "markers": m} for m in markers]
        seen["statuses"] += [{"t": now, **s} for s in statuses]
        if stream and time.monotonic() >= next_sensor:
            # The newest command drives the robot since the previous frame.
            mono = time.monotonic()
            if last_step is not None and seen["cmds"]:
                c = seen["cmds"][-1]
                world.step(c["vx"], c["wz"], mono - last_step)
            last_step = mono
            ns = now_ns()
            bus.send_odom(ns, world.odom())
            bus.send_detections(ns, frame, world.seen())
            seen["poses"].append([now, world.x, world.y, world.yaw])
            frame += 1
            next_sensor += 0.1
        time.sleep(0.005)

    def until(cond: Any, timeout: float, stream: bool) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            pump(stream)
            if cond():
                return True
        return False

    try:
        # 1. Discovery: the latched markers arrive and the node reads our topics.
        need = ("goal_text", "cancel", "odom", "detections")
        ok = until(
            lambda: seen["markers"] and all(bus.matched()[k] > 0 for k in need),
            a.discovery_timeout,
            stream=False,
        )
        seen["matched"] = bus.matched()
        seen["discovered_at"] = t()
        if not ok:
            seen["error"] = "discovery timed out"
            return 0
        # 2. Sensors flowing, then the goal (resent if the node shows no goal in 3 s).
        until(lambda: False, 0.5, stream=True)
        quoted = json.dumps(a.goal)
        for _ in range(3):
            bus.send_goal(a.goal)
            seen["goal_sent_at"].append(t())
            if until(lambda: any(s["goal"] == quoted for s in seen["statuses"]), 3.0, stream=True):
                break
        # 3. Driving: the node turns the robot towards the route and drives it forward; wait
        # for a forward command (8 s at most), then let it drive for drive_s.
        until(lambda: any(c["vx"] > 0 for c in seen["cmds"]), 8.0, stream=True)
        until(lambda: False, a.drive_s, stream=True)
        # 4. Cancel: the node must answer with a zero command and hold still.
        bus.send_cancel()
        seen["cancel_sent_at"] = t()
        until(lambda: False, a.after_cancel_s, stream=True)
        seen["frames_published"] = frame
    finally:
        seen["end_s"] = t()
        a.out.write_text(json.dumps(seen))
        bus.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
