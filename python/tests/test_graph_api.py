"""opg.Graph's contents (rooms, objects, nodes, edges, as dicts and numpy arrays), routes,
localisation and the networkx export, each checked against the `opg` binary's JSON on the
committed fixtures/example.opg (`OPG_BIN`)."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import opg  # the installed wheel: a missing one is a failure, not a skip

REPO = Path(__file__).resolve().parents[2]
GRAPH = REPO / "fixtures" / "example.opg"
OBSERVATION = REPO / "fixtures" / "example.observation.json"


def run_json(opg_bin: Path, *args: str) -> Any:
    proc = subprocess.run([str(opg_bin), *args], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.fixture(scope="module")
def graph() -> Any:
    return opg.load_graph(GRAPH)


@pytest.fixture
def exported(opg_bin: Path) -> dict[str, Any]:
    proc = subprocess.run(
        [str(opg_bin), "export", str(GRAPH), "--format", "json"], capture_output=True, text=True, check=True
    )
    data: dict[str, Any] = json.loads(proc.stdout)
    return data


def of_type(doc: dict[str, Any], kind: str) -> list[dict[str, Any]]:
    return [n for n in doc["nodes"] if n["type"] == kind]


def test_contents_equal_opg_export(graph: Any, exported: dict[str, Any], opg_bin: Path) -> None:
    summary = run_json(opg_bin, "inspect", str(GRAPH), "--json")
    rooms, objects, nodes, edges = graph.rooms, graph.objects, graph.nodes, graph.edges
    assert len(rooms) == summary["rooms"] and len(objects) == summary["objects"]
    assert len(nodes) == summary["nav_nodes"] and len(edges) == summary["edges"]
    assert [r["id"] for r in rooms] == list(range(len(rooms)))
    assert [r["label"] for r in rooms] == graph.room_labels == [r["label"] for r in of_type(exported, "room")]
    assert [o["label"] for o in objects] == graph.object_labels
    for o, e in zip(objects, of_type(exported, "object")):
        assert (o["label"], o["role"], o["centroid"], o["bbox_min"], o["bbox_max"]) == (
            e["label"], e["role"], e["centroid"], e["bbox_min"], e["bbox_max"]
        )
    nav = of_type(exported, "nav")
    assert [(n["kind"], n["position_xy_m"]) for n in nodes] == [(n["kind"], n["position_xy_m"]) for n in nav]
    kinds: dict[str, int] = {}
    for n in nodes:
        kinds[n["kind"]] = kinds.get(n["kind"], 0) + 1
    assert kinds == {k: v for k, v in summary["nav_nodes_by_kind"].items() if v}
    nav_edges = sorted(
        (int(e["source"].split(":")[1]), int(e["target"].split(":")[1]), e["length_m"])
        for e in exported["edges"]
        if e["type"] == "nav"
    )
    assert [(e["a"], e["b"], e["length_m"]) for e in edges] == [(min(a, b), max(a, b), l) for a, b, l in nav_edges]


def test_arrays_match_the_lists(graph: Any) -> None:
    nodes, edges, objects, rooms = graph.nodes, graph.edges, graph.objects, graph.rooms
    pos = graph.node_positions
    assert pos.shape == (len(nodes), 2) and pos.dtype == np.float64
    assert pos.tolist() == [n["position_xy_m"] for n in nodes]
    idx = graph.edge_index
    assert idx.shape == (len(edges), 2) and idx.dtype == np.uint32
    assert idx.tolist() == [[e["a"], e["b"]] for e in edges]
    assert graph.edge_lengths.tolist() == [e["length_m"] for e in edges]
    assert graph.object_centroids.shape == (len(objects), 3)
    assert graph.object_centroids.tolist() == [o["centroid"] for o in objects]
    boxes = graph.object_boxes
    assert boxes.shape == (len(objects), 2, 3)
    assert boxes[:, 0].tolist() == [o["bbox_min"] for o in objects]
    assert boxes[:, 1].tolist() == [o["bbox_max"] for o in objects]
    assert graph.room_centroids.tolist() == [r["centroid_xy_m"] for r in rooms]
    feats = graph.object_features
    assert feats.dtype == np.float32 and feats.shape[0] == len(objects)
    assert np.allclose(np.linalg.norm(feats, axis=1), 1.0, atol=1e-4)
    # Edge lengths are the distances between their ends' positions.
    d = np.linalg.norm(pos[idx[:, 0]] - pos[idx[:, 1]], axis=1)
    assert np.allclose(d, graph.edge_lengths, atol=1e-6)


def test_routes_equal_opg_route(graph: Any, opg_bin: Path) -> None:
    n = len(graph.nodes)
    pairs = [(0, n - 1), (n - 1, 0), (1, 1)]
    for a, b in pairs:
        for algo in ("astar", "dijkstra"):
            want = run_json(opg_bin, "route", str(GRAPH), "--from", str(a), "--to", str(b), "--algorithm", algo, "--json")
            got = graph.route(a, b, algorithm=algo)
            assert got == want
            assert got["route"]["nodes"][0] == a and got["route"]["nodes"][-1] == b
    a, b = 0, n - 1
    length = graph.route(a, b)["route"]["length_m"]
    route = graph.route(a, b)["route"]["nodes"]
    by_pair = {(e["a"], e["b"]): e["length_m"] for e in graph.edges}
    assert math.isclose(sum(by_pair[min(u, v), max(u, v)] for u, v in zip(route, route[1:])), length)
    goals = [o for o in graph.objects if o["goal_node"] is not None]
    assert goals
    for o in goals[:3]:
        want = run_json(opg_bin, "route", str(GRAPH), "--from", "0", "--to-object", str(o["id"]), "--json")
        got = graph.route_to_object(0, o["id"])
        assert got == want and got["object"] == o["id"] and got["to"] == o["goal_node"]


def test_routes_from_a_position_and_to_a_text_equal_opg_route(graph: Any, opg_bin: Path) -> None:
    n = len(graph.nodes)
    x, y = graph.node_positions[n // 2].tolist()
    at = f"{x + 0.3},{y - 0.2}"
    want = run_json(opg_bin, "route", str(GRAPH), "--at", at, "--to", str(n - 1), "--json")
    got = graph.route((x + 0.3, y - 0.2), n - 1)
    assert got == want and "from_position" in got
    assert graph.route(np.array([x + 0.3, y - 0.2]), n - 1) == got
    text = "the mug"
    want = run_json(opg_bin, "route", str(GRAPH), "--from", "0", "--to", text, "--json")
    got = graph.route(0, text)
    assert got == want
    best = graph.query(text, top=1)[0]
    assert got["query"]["object"] == best["object"] and got["to"] == best["goal_node"]
    with pytest.raises(opg.InputError, match="spaceship"):
        graph.route(0, "the spaceship on the moon")
    with pytest.raises(opg.InputError, match="position"):
        graph.route((x, float("nan")), 0)
    with pytest.raises(opg.InputError, match="start"):
        graph.route("kitchen", 0)
    with pytest.raises(opg.InputError, match="goal"):
        graph.route(0, 1.5)


def test_bad_ids_raise_input_error_naming_them(graph: Any) -> None:
    n, m = len(graph.nodes), len(graph.objects)
    with pytest.raises(opg.InputError, match=f"nav node {n + 7} does not exist"):
        graph.route(0, n + 7)
    with pytest.raises(opg.InputError, match=f"nav node {n + 3} does not exist"):
        graph.route(n + 3, 0)
    with pytest.raises(opg.InputError, match=f"object {m + 5} does not exist"):
        graph.route_to_object(0, m + 5)
    with pytest.raises(opg.InputError, match="algorithm"):
        graph.route(0, 1, algorithm="bfs")
    with pytest.raises(opg.InputError, match="nav node -1 does not exist"):
        graph.route(-1, 0)
    with pytest.raises(opg.InputError, match=f"nav node {2**40} does not exist"):
        graph.route(0, 2**40)
    with pytest.raises(opg.InputError, match="object -3 does not exist"):
        graph.route_to_object(0, -3)


def test_no_route_between_components_is_an_input_error(graph: Any) -> None:
    doc = graph.to_node_link()
    assert opg.Graph.from_node_link(doc).to_bytes() == graph.to_bytes()
    assert opg.Graph.from_node_link(json.dumps(doc)).to_bytes() == graph.to_bytes()
    # Without the edges at node 0, it is a component of its own.
    doc["edges"] = [
        e for e in doc["edges"] if not (e["type"] == "nav" and "nav:0" in (e["source"], e["target"]))
    ]
    cut = opg.Graph.from_node_link(doc)
    assert len(cut.edges) < len(graph.edges)
    with pytest.raises(opg.InputError, match="no route from nav node 0 to nav node 1: .*different connected components"):
        cut.route(0, 1)
    assert cut.route(0, 0)["route"] == {"nodes": [0], "length_m": 0.0}


def test_localize_equals_opg_localize(graph: Any, opg_bin: Path) -> None:
    want = run_json(opg_bin, "localize", str(GRAPH), "--observation", str(OBSERVATION), "--top", "3", "--json")
    obs = json.loads(OBSERVATION.read_text(encoding="utf-8"))
    got = graph.localize(obs, top=3)
    assert got == want["matches"] and len(got) == 3
    assert [m["rank"] for m in got] == [1, 2, 3]
    assert graph.localize(OBSERVATION.read_text(encoding="utf-8"), top=3) == got
    assert len(graph.localize(obs, top=1)) == 1
    with pytest.raises(opg.InputError, match="top"):
        graph.localize(obs, top=0)


def test_bad_observations_raise_input_error(graph: Any) -> None:
    obs = json.loads(OBSERVATION.read_text(encoding="utf-8"))
    with pytest.raises(opg.InputError, match="keypoints"):
        graph.localize({"fov_rad": 6.28, "keypoints": []})
    bad = json.loads(json.dumps(obs))
    bad["keypoints"][0]["feature"] = [1.0, 0.0]
    with pytest.raises(opg.InputError, match="observation"):
        graph.localize(bad)
    with pytest.raises(opg.InputError, match="colour"):
        graph.localize({**obs, "colour": 1})
    with pytest.raises(opg.InputError, match="observation"):
        graph.localize({"keypoints": [{"bearing_rad": "north"}]})


def test_to_networkx_is_the_export(graph: Any, exported: dict[str, Any]) -> None:
    nx = pytest.importorskip("networkx")
    assert graph.to_node_link() == exported
    g = graph.to_networkx()
    want = nx.node_link_graph(exported, edges="edges")
    assert g.is_multigraph() and not g.is_directed()
    assert g.number_of_nodes() == want.number_of_nodes() == len(graph.rooms) + len(graph.objects) + len(graph.nodes)
    assert g.number_of_edges() == want.number_of_edges()
    assert dict(g.nodes(data=True)) == dict(want.nodes(data=True))
    assert sum(1 for _, _, d in g.edges(data=True) if d["type"] == "nav") == len(graph.edges)


def servoable_goal(nav: Any, graph: Any, avoid: int) -> int:
    for n in reversed(range(len(graph.nodes))):
        if n == avoid:
            continue
        try:
            return int(nav.set_goal_node(n))
        except opg.InputError:
            continue
    pytest.skip("no servoable goal node in the example graph")


def test_the_navigator_localises_plans_and_commands(graph: Any) -> None:
    obs = json.loads(OBSERVATION.read_text(encoding="utf-8"))
    best = graph.localize(obs, top=1)[0]["node"]
    nav = opg.Navigator(graph)
    assert nav.goal is None and nav.state == {"state": "idle"} and not nav.done
    idle = nav.step(obs)
    assert idle["twist"] == {"linear_x_m_s": 0.0, "linear_y_m_s": 0.0, "angular_z_rad_s": 0.0}
    assert idle["events"] == []
    goal = servoable_goal(nav, graph, best)
    assert nav.goal == goal
    out = nav.step(obs, odom_delta=None, dt=0.1)
    assert set(out) == {"twist", "state", "current_node", "route", "target_index", "error_rms_rad", "events"}
    kinds = [e["event"] for e in out["events"]]
    assert kinds[:2] == ["localised", "planned"], out["events"]
    assert out["events"][0]["fix"]["node"] == best
    assert out["route"] and out["route"][-1] == goal and out["route"] == nav.route
    assert out["state"]["state"] in {"servoing", "reacquiring", "arrived"}
    assert all(math.isfinite(v) for v in out["twist"].values())
    again = nav.step(obs, (0.0, 0.0, 0.0), 0.1)
    assert "localised" not in [e["event"] for e in again["events"]]
    # Holonomic commands through the configuration.
    holo = opg.Navigator(graph, {"executor": {"drive": "Holonomic"}})
    assert holo.config["executor"]["drive"] == "Holonomic"
    holo.start_at(best)
    assert holo.set_goal_node(goal) == goal
    first = holo.step(obs)
    assert first["current_node"] == best and first["route"][-1] == goal
    (planned,) = [e for e in first["events"] if e["event"] == "planned"]
    if not planned["skipped"]:
        assert planned["route"] == graph.route(best, goal)["route"]["nodes"]
    assert "localised" not in [e["event"] for e in first["events"]]


def test_navigator_errors_name_the_bad_input(graph: Any) -> None:
    n, m = len(graph.nodes), len(graph.objects)
    nav = opg.Navigator(graph)
    with pytest.raises(opg.InputError, match=str(n + 4)):
        nav.start_at(n + 4)
    with pytest.raises(opg.InputError, match=str(n + 2)):
        nav.set_goal_node(n + 2)
    with pytest.raises(opg.InputError, match=f"object {m + 1}"):
        nav.set_goal_object(m + 1)
    with pytest.raises(opg.InputError, match="nav node -2 does not exist"):
        nav.start_at(-2)
    with pytest.raises(opg.InputError, match="object -1 does not exist"):
        nav.set_goal_object(-1)
    with pytest.raises(opg.ConfigError, match="wheels"):
        opg.Navigator(graph, {"wheels": 3})
    with pytest.raises(opg.InputError, match="dt"):
        nav.step({"keypoints": []}, dt=float("nan"))
    with pytest.raises(opg.InputError, match="odom_delta"):
        nav.step({"keypoints": []}, odom_delta=(0.0, float("inf"), 0.0))
    with pytest.raises(opg.InputError, match="observation"):
        nav.step({"keypoints": [{"bearing_rad": 0.0}]})


def test_the_navigator_takes_a_wall_scan_and_names_a_bad_ray(graph: Any) -> None:
    obs = json.loads(OBSERVATION.read_text(encoding="utf-8"))
    best = graph.localize(obs, top=1)[0]["node"]
    runs = []
    for scan in (None, [(0.1 * i, None) for i in range(60)]):
        nav = opg.Navigator(graph)
        servoable_goal(nav, graph, best)
        runs.append([nav.step(obs, (0.0, 0.0, 0.0), 0.1, scan=scan) for _ in range(3)])
    # A scan without a single return fits no wall and places nothing: the objects decide alone.
    assert runs[0] == runs[1]
    assert [e["event"] for e in runs[1][0]["events"]][:2] == ["localised", "planned"]
    nav = opg.Navigator(graph)
    with pytest.raises(opg.InputError, match="scan: ray 1: bearing_rad NaN"):
        nav.step(obs, scan=[(0.0, 1.0), (float("nan"), 1.0)])
    with pytest.raises(opg.InputError, match="scan: ray 0: range_m -1"):
        nav.step(obs, scan=[(0.0, -1.0)])
    with pytest.raises(opg.InputError, match="range_m inf"):
        nav.step(obs, scan=[(0.0, 2.0), (0.5, float("inf"))])


def test_the_navigator_arrives_when_it_sees_the_goal_nodes_snapshot(graph: Any) -> None:
    # Standing at the goal node facing +x (base frame = world frame), the robot sees exactly
    # that node's snapshot (the node-link export carries it).
    snapshots = {
        int(n["id"].split(":")[1]): n["snapshot"] for n in graph.to_node_link()["nodes"] if n["type"] == "nav"
    }
    nav = opg.Navigator(graph)
    goal = servoable_goal(nav, graph, 0)
    start = graph.route(0, goal)["route"]["nodes"][-2]  # a neighbour: the goal is the next target
    nav.start_at(start)
    nav.set_goal_node(goal)
    events: list[dict[str, Any]] = []
    for _ in range(50):
        out = nav.step({"keypoints": snapshots[goal]}, dt=0.1)
        events += out["events"]
        if nav.done:
            break
    assert out["state"] == {"state": "arrived"} and nav.done, events
    assert {"event": "arrived", "node": goal} in events
    assert out["twist"] == {"linear_x_m_s": 0.0, "linear_y_m_s": 0.0, "angular_z_rad_s": 0.0}
    assert nav.step({"keypoints": []})["events"] == []
