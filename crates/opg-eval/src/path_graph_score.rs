//! Scoring the traversability navigation graph (evaluation.md keys `path_graph.*`, issue 5).
//!
//! Every figure is measured on the map's own grid (the scene graph's occupancy grid, in the
//! odometry frame), with the construction's traversability layers
//! ([`opg_core::path_graph::Traversability`]):
//! - **free cell**: a *navigable* cell — `Free` on the grid, not under a floor-standing
//!   object's box (except where the robot drove), at least the robot radius (0.2 m) from every
//!   other cell, and 8-connected through such cells to the trajectory. Cells the robot's centre
//!   cannot reach are not counted.
//! - **connected_fraction**: nodes in the largest connected component / nodes.
//! - **coverage**: free cells with a node within 3 m in line of sight (exact raster from the
//!   node to the cell's centre crossing no `Occupied` cell) / free cells.
//! - **path_ratio**: mean over seeded random node pairs (at least 1 m apart, same component) of
//!   the graph's shortest path (Dijkstra over edge lengths) / the free-space shortest path
//!   ([`opg_core::path_graph::Traversability::free_space_distance`]: 16-connected A* with the
//!   robot's clearance, string-pulled — a tight upper bound on the true shortest path, so the
//!   ratio errs low by at most the 16-connected grid's 2.7 %).

use super::SceneRun;
use crate::figure::{NullReasons, mean_of, note, ratio};
use opg_core::ordered::OrdF64;
use opg_core::path_graph::{PathGraph, PathGraphConfig, PathGraphStats, Traversability};
use opg_core::scene_graph::SceneGraph;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;
use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap};

/// The coverage radius of the evaluation (m): issue 5's target definition.
pub const COVERAGE_RADIUS_M: f64 = 3.0;
/// Node pairs drawn for the path ratio.
pub const PATH_PAIRS: usize = 200;
/// Pairs closer than this are not drawn (m): the ratio of two short paths is dominated by the
/// grid's quantisation.
pub const MIN_PAIR_DISTANCE_M: f64 = 1.0;

/// Path-graph quality of one scene.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PathGraphScore {
    /// Nodes.
    pub nodes: usize,
    /// Nodes per kind.
    pub nodes_by_kind: BTreeMap<String, usize>,
    /// Edges.
    pub edges: usize,
    /// Connected components.
    pub components: usize,
    /// Largest component / nodes; `null` without nodes.
    pub connected_fraction: Option<f64>,
    /// Free cells in sight of a node within 3 m / free cells; `null` without free cells.
    pub coverage: Option<f64>,
    /// Mean graph / free-space shortest path over the pairs; `null` without a pair (no edge,
    /// or no two connected nodes 1 m apart).
    pub path_ratio: Option<f64>,
    /// Largest ratio among the pairs; `null` without a pair.
    pub path_ratio_max: Option<f64>,
    /// Pairs measured.
    pub pairs: usize,
    /// Free (navigable) cells.
    pub free_cells: usize,
    /// Objects with a goal node / objects; `null` without objects.
    pub objects_with_goal: Option<f64>,
    /// Mean snapshot size (keypoints per node); `null` without nodes.
    pub mean_snapshot: Option<f64>,
    /// Why each `null` figure is `null`.
    #[serde(skip_serializing_if = "NullReasons::is_empty")]
    pub null_reasons: NullReasons,
    /// What the construction reported.
    pub build: PathGraphStats,
}

/// The scene graph the path graph is built on: [`opg_core::scene_graph::build_scene_graph`]
/// with the default configuration (as `opg build` does).
pub fn scene_graph_of(run: &SceneRun) -> Result<SceneGraph, String> {
    opg_core::scene_graph::build_scene_graph(
        &run.map,
        &opg_core::scene_graph::SceneGraphConfig::default(),
    )
    .map_err(|e| format!("scene graph: {e}"))
}

/// Graph shortest-path lengths from `source` to every node (Dijkstra over edge lengths).
fn graph_distances(g: &PathGraph, source: usize) -> Vec<f64> {
    let n = g.nodes.len();
    let mut adj: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for e in &g.edges {
        adj[e.a.index()].push((e.b.index(), e.length_m));
        adj[e.b.index()].push((e.a.index(), e.length_m));
    }
    let mut dist = vec![f64::INFINITY; n];
    let mut heap = BinaryHeap::new();
    dist[source] = 0.0;
    heap.push(Reverse((OrdF64(0.0), source)));
    while let Some(Reverse((OrdF64(d), i))) = heap.pop() {
        if d > dist[i] {
            continue;
        }
        for &(j, w) in &adj[i] {
            if d + w < dist[j] {
                dist[j] = d + w;
                heap.push(Reverse((OrdF64(d + w), j)));
            }
        }
    }
    dist
}

/// Coverage: free cells with a node within `radius_m` in exact line of sight / free cells.
///
/// # Complexity
/// O(free cells · nodes within radius · radius / resolution).
/// `None` when the grid has no free cell.
pub fn coverage(trav: &Traversability, graph: &PathGraph, radius_m: f64) -> Option<f64> {
    let cell = radius_m;
    let key = |p: [f64; 2]| ((p[0] / cell).floor() as i64, (p[1] / cell).floor() as i64);
    let mut buckets: BTreeMap<(i64, i64), Vec<[f64; 2]>> = BTreeMap::new();
    for n in &graph.nodes {
        buckets
            .entry(key(n.position_xy_m))
            .or_default()
            .push(n.position_xy_m);
    }
    let free: Vec<usize> = (0..trav.spec.len())
        .filter(|&i| trav.navigable[i])
        .collect();
    if free.is_empty() {
        return None;
    }
    let seen = free
        .par_iter()
        .filter(|&&i| {
            let c = trav.center_of(i);
            let (bx, by) = key(c);
            let mut near: Vec<(f64, [f64; 2])> = Vec::new();
            for gy in by - 1..=by + 1 {
                for gx in bx - 1..=bx + 1 {
                    for p in buckets.get(&(gx, gy)).into_iter().flatten() {
                        let d = (p[0] - c[0]).hypot(p[1] - c[1]);
                        if d <= radius_m {
                            near.push((d, *p));
                        }
                    }
                }
            }
            near.sort_by(|a, b| a.0.total_cmp(&b.0));
            near.iter().any(|(_, p)| trav.line_of_sight(*p, c))
        })
        .count();
    ratio(seen, free.len())
}

/// Scores one scene's graph.
pub fn score_path_graph(
    trav: &Traversability,
    graph: &PathGraph,
    stats: &PathGraphStats,
    seed: u64,
) -> PathGraphScore {
    let n = graph.nodes.len();
    let labels = graph.component_labels();
    let components = labels.iter().copied().max().map_or(0, |m| m + 1);
    let mut sizes = vec![0usize; components];
    for &l in &labels {
        sizes[l] += 1;
    }
    let largest = sizes.iter().copied().max().unwrap_or(0);
    let mut nodes_by_kind = BTreeMap::new();
    for node in &graph.nodes {
        let k = node.kind.name();
        *nodes_by_kind.entry(k.to_string()).or_insert(0) += 1;
    }
    // Pairs: seeded, distinct, ≥ 1 m apart, in one component; at most 50 tries per pair.
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9a7c_6b1d);
    let mut pairs: Vec<(usize, usize)> = Vec::new();
    if n >= 2 {
        let mut tries = 0;
        while pairs.len() < PATH_PAIRS && tries < PATH_PAIRS * 50 {
            tries += 1;
            let (i, j) = (rng.random_range(0..n), rng.random_range(0..n));
            let (p, q) = (graph.nodes[i].position_xy_m, graph.nodes[j].position_xy_m);
            if i != j
                && labels[i] == labels[j]
                && (p[0] - q[0]).hypot(p[1] - q[1]) >= MIN_PAIR_DISTANCE_M
            {
                pairs.push((i, j));
            }
        }
    }
    let mut by_source: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for &(i, j) in &pairs {
        by_source.entry(i).or_default().push(j);
    }
    let sources: Vec<(usize, Vec<usize>)> = by_source.into_iter().collect();
    let ratios: Vec<f64> = sources
        .par_iter()
        .flat_map_iter(|(i, js)| {
            let d = graph_distances(graph, *i);
            let p = graph.nodes[*i].position_xy_m;
            js.iter()
                .filter_map(|&j| {
                    let free = trav.free_space_distance(p, graph.nodes[j].position_xy_m)?;
                    (free > 0.0 && d[j].is_finite()).then(|| d[j] / free)
                })
                .collect::<Vec<_>>()
        })
        .collect();
    let mut null_reasons = NullReasons::new();
    let no_pair = if graph.edges.is_empty() {
        "the graph has no edges"
    } else {
        "no two connected nodes 1 m apart with a free-space path"
    };
    let path_ratio = note(&mut null_reasons, "path_ratio", mean_of(&ratios), no_pair);
    let path_ratio_max = note(
        &mut null_reasons,
        "path_ratio_max",
        ratios.iter().copied().reduce(f64::max),
        no_pair,
    );
    let with_goal = graph.object_goals.iter().filter(|g| g.is_some()).count();
    let snapshot_sum = graph.nodes.iter().map(|v| v.snapshot.len()).sum::<usize>();
    PathGraphScore {
        nodes: n,
        nodes_by_kind,
        edges: graph.edges.len(),
        components,
        connected_fraction: note(
            &mut null_reasons,
            "connected_fraction",
            ratio(largest, n),
            "the graph has no nodes",
        ),
        coverage: note(
            &mut null_reasons,
            "coverage",
            coverage(trav, graph, COVERAGE_RADIUS_M),
            "the map has no navigable cell",
        ),
        path_ratio,
        path_ratio_max,
        pairs: ratios.len(),
        free_cells: trav.navigable_count(),
        objects_with_goal: note(
            &mut null_reasons,
            "objects_with_goal",
            ratio(with_goal, graph.object_goals.len()),
            "the map has no objects",
        ),
        mean_snapshot: note(
            &mut null_reasons,
            "mean_snapshot",
            ratio(snapshot_sum, n),
            "the graph has no nodes",
        ),
        null_reasons,
        build: stats.clone(),
    }
}

/// Builds and scores one scene's path graph with `cfg`.
pub fn evaluate_scene(
    run: &SceneRun,
    cfg: &PathGraphConfig,
    seed: u64,
) -> Result<(PathGraph, PathGraphScore), String> {
    let scene = scene_graph_of(run)?;
    let (graph, stats) = opg_core::path_graph::build_path_graph_with_stats(&scene, &run.map, cfg)
        .map_err(|e| e.to_string())?;
    let trav = opg_core::path_graph::build::traversability(&scene, &run.map, cfg)
        .map_err(|e| e.to_string())?;
    let score = score_path_graph(&trav, &graph, &stats, seed);
    Ok((graph, score))
}
