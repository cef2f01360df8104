"""Independent check of `opg export --format json` (docs/graph-format.md §6) with networkx.

The `opg` binary exports a graph file as node-link JSON; `networkx.node_link_graph` loads it
without any opg code, and the graph it builds must match what `opg inspect` and `opg route`
report. Verified with networkx==3.6.1 (`node_link_graph(data, edges="edges")`; the `edges`
keyword exists since networkx 3.4, where it replaced `link`).

- `OPG_BIN`: path of the `opg` binary (the test is skipped without it).
- `OPG_GRAPH`: optional graph file to check (default: the committed fixtures/example.opg).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
from pathlib import Path
from typing import Any

import pytest

nx = pytest.importorskip("networkx", reason="Python package `networkx` is not installed")

REPO = Path(__file__).resolve().parents[2]
NODE_TYPES = {"room", "object", "nav"}
EDGE_TYPES = {"door", "relation", "nav", "contains", "supported_by", "goal"}
RELATIONS = {"on_top_of", "inside", "under", "next_to"}


def opg_bin() -> str:
    path = os.environ.get("OPG_BIN")
    if not path:
        pytest.skip("set OPG_BIN to the opg binary")
    return path


def run(*args: str) -> str:
    out = subprocess.run([opg_bin(), *args], check=True, capture_output=True, text=True)
    return out.stdout


@pytest.fixture(scope="module")
def graph_file() -> Path:
    return Path(os.environ.get("OPG_GRAPH", REPO / "fixtures" / "example.opg"))


@pytest.fixture(scope="module")
def exported(graph_file: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("export") / "graph.json"
    run("export", str(graph_file), "--format", "json", "-o", str(out))
    with out.open(encoding="utf-8") as f:
        data: dict[str, Any] = json.load(f)
    return data


@pytest.fixture(scope="module")
def summary(graph_file: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads(run("inspect", str(graph_file), "--json"))
    return data


def test_node_link_graph_loads_with_the_right_counts(
    exported: dict[str, Any], summary: dict[str, Any]
) -> None:
    g = nx.node_link_graph(exported, edges="edges")
    assert g.is_multigraph() and not g.is_directed()
    assert g.number_of_nodes() == summary["rooms"] + summary["objects"] + summary["nav_nodes"]
    assert g.number_of_edges() == len(exported["edges"])
    by_type: dict[str, int] = {}
    for _, _, d in g.edges(data=True):
        by_type[d["type"]] = by_type.get(d["type"], 0) + 1
    assert set(by_type) <= EDGE_TYPES
    assert by_type.get("door", 0) == summary["doorways"]
    assert by_type.get("relation", 0) == summary["relations"]
    assert by_type.get("nav", 0) == summary["edges"]
    assert g.graph["format"] == "opg.graph"
    assert g.graph["version"] == summary["file_version"]


def test_node_attributes(exported: dict[str, Any], summary: dict[str, Any]) -> None:
    g = nx.node_link_graph(exported, edges="edges")
    dim = summary["feature_dim"]
    assert g.graph["feature_dim"] == dim
    grid = g.graph["grid"]
    assert len(grid["cells"]) == grid["width"] * grid["height"] == len(grid["room_of_cell"])
    types = {d["type"] for _, d in g.nodes(data=True)}
    assert types <= NODE_TYPES
    objects = [d for _, d in g.nodes(data=True) if d["type"] == "object"]
    assert len(objects) == summary["objects"]
    for o in objects:
        assert len(o["feature"]) == dim
        assert all(math.isfinite(v) for v in o["feature"])
        assert o["role"] in {"supporter", "regular"}
        assert all(lo <= hi for lo, hi in zip(o["bbox_min"], o["bbox_max"]))
    supporters = sum(1 for o in objects if o["role"] == "supporter")
    assert supporters == summary["supporters"]
    navs = {n: d for n, d in g.nodes(data=True) if d["type"] == "nav"}
    kinds: dict[str, int] = {}
    for d in navs.values():
        kinds[d["kind"]] = kinds.get(d["kind"], 0) + 1
        for k in d["snapshot"]:
            assert -math.pi - 1e-9 <= k["bearing_rad"] <= math.pi + 1e-9
            assert len(k["feature"]) == dim
    assert kinds == {k: v for k, v in summary["nav_nodes_by_kind"].items() if v}
    rooms = {d["label"] for _, d in g.nodes(data=True) if d["type"] == "room"}
    assert rooms == set(summary["rooms_by_label"])


def test_edge_attributes_and_routes_agree_with_opg(
    exported: dict[str, Any], summary: dict[str, Any], graph_file: Path
) -> None:
    g = nx.node_link_graph(exported, edges="edges")
    nav = nx.Graph()
    for n, d in g.nodes(data=True):
        if d["type"] == "nav":
            nav.add_node(n, **d)
    for u, v, d in g.edges(data=True):
        if d["type"] == "relation":
            assert d["label"] in RELATIONS and 0.0 <= d["confidence"] <= 1.0
            assert g.nodes[u]["type"] == g.nodes[v]["type"] == "object"
        if d["type"] == "nav":
            assert d["length_m"] >= 0.0
            nav.add_edge(u, v, length_m=d["length_m"])
    assert nx.number_connected_components(nav) == summary["components"]
    # The shortest route from the first node to the last one of its component matches.
    def nav_id(n: str) -> int:
        return int(n.split(":")[1])

    src = min(nav.nodes, key=nav_id)
    dst = max(nx.node_connected_component(nav, src), key=nav_id)
    length = nx.dijkstra_path_length(nav, src, dst, weight="length_m")
    route = json.loads(
        run("route", str(graph_file), "--from", src[4:], "--to", dst[4:], "--json")
    )
    assert math.isclose(route["route"]["length_m"], length, rel_tol=1e-9, abs_tol=1e-12)


def test_graphml_loads_with_the_same_nodes(
    graph_file: Path, summary: dict[str, Any], tmp_path: Path
) -> None:
    out = tmp_path / "graph.graphml"
    run("export", str(graph_file), "--format", "graphml", "-o", str(out))
    g = nx.read_graphml(out)
    assert g.number_of_nodes() == summary["rooms"] + summary["objects"] + summary["nav_nodes"]
    assert not g.is_directed()
