//! E5, route navigation (evaluation.md; paper §IV, "Topological Navigation"): per scene, seeded
//! routes between random node pairs of the run's object–path graph, driven in the simulator
//! ([`opg_sim::nav::drive_route`]) with the standard sensor noise, once passing relay nodes
//! ([`RelayMode::PassThrough`]) and once stopping at every node (the paper's behaviour,
//! [`RelayMode::StopAtEveryNode`]), on the same routes with the same seeds.
//!
//! - NSR (node success rate) = transitions that end within
//!   [`NODE_SUCCESS_RADIUS_M`](opg_sim::nav::NODE_SUCCESS_RADIUS_M) of their node's true position
//!   / transitions. A transition is one servoed edge; it ends when the executor passes or
//!   reaches the node. Transitions abandoned for a re-localisation, and those of a route cut
//!   short by a timeout, count as failures.
//! - PLR (path length ratio) = driven length / the route's length on the graph, averaged over
//!   the routes that reached their goal (a route that stopped short has no comparable length;
//!   their share is reported as `reached`).
//!
//! Routes: start and goal drawn among the nodes whose snapshots can be servoed to, joined in the
//! graph, until the scene has at least [`E5Config::min_transitions`] transitions. Each route is
//! seeded from (seed, scene index, route index), so results do not depend on the thread count.

use super::{EvalError, SceneRun};
use opg_core::NavNodeId;
use opg_core::graph::ObjectPathGraph;
use opg_servo::RelayMode;
use opg_sim::frames::FrameAlignment;
use opg_sim::nav::{
    NavConfig, NavGraph, NavOutcome, NavWorld, TransitionEnd, drive_route, mix_seed,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;

/// Settings of E5.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct E5Config {
    /// Routes are added until a scene has this many transitions.
    pub min_transitions: usize,
    /// At most this many routes per scene.
    pub max_routes: usize,
    /// Robot and executor (the relay mode is set per run).
    pub nav: NavConfig,
}

impl Default for E5Config {
    fn default() -> Self {
        E5Config {
            min_transitions: 50,
            max_routes: 200,
            nav: NavConfig::default(),
        }
    }
}

/// One relay mode's figures.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct E5Mode {
    /// Node success rate.
    pub nsr: f64,
    /// Path length ratio (mean over reached routes).
    pub plr: f64,
    /// Transitions.
    pub transitions: usize,
    /// Transitions within 0.3 m.
    pub successes: usize,
    /// Failures: reached (passed or converged) but farther than 0.3 m from the node.
    pub reached_far: usize,
    /// Failures: matches lost, re-localised and re-planned.
    pub abandoned: usize,
    /// Failures: cut short by a timeout or the re-localisation limit (or never started).
    pub not_reached: usize,
    /// Routes driven.
    pub routes: usize,
    /// Routes that reached their goal.
    pub reached: usize,
    /// Re-localisations, all routes.
    pub relocalisations: u32,
    /// Median end error of the transitions that ended (m).
    pub median_end_error_m: f64,
    /// Simulated driving time, all routes (s).
    pub time_s: f64,
}

/// One scene's E5.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct E5Scene {
    /// Passing relay nodes (the default executor).
    #[serde(flatten)]
    pub pass_through: E5Mode,
    /// Stopping at every node (the paper's behaviour).
    pub stop_at_every_node: E5Mode,
    /// Relay nodes skipped for too few usable snapshot keypoints (pass-through runs).
    pub skipped_relays: usize,
    /// Whether node positions were carried into the world by the recording's frames.
    pub aligned: bool,
}

/// The stop-at-every-node figures of the report (mean over scenes).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct E5Baseline {
    /// Mean NSR.
    pub nsr: f64,
    /// Mean PLR.
    pub plr: f64,
    /// Transitions, all scenes.
    pub transitions: usize,
}

/// E5 (evaluation.md keys `E5.{nsr, plr, transitions, stop_at_every_node}`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct E5Report {
    /// Mean over scenes of the pass-through NSR.
    pub nsr: f64,
    /// Mean over scenes of the pass-through PLR.
    pub plr: f64,
    /// Transitions, all scenes.
    pub transitions: usize,
    /// The paper's behaviour on the same routes.
    pub stop_at_every_node: E5Baseline,
    /// Per scene.
    pub per_scene: BTreeMap<String, E5Scene>,
}

/// Seeded routes on `nav`'s graph until `cfg.min_transitions` transitions (scene `scene_index`).
pub fn routes_of(
    nav: &NavGraph,
    cfg: &E5Config,
    seed: u64,
    scene_index: u64,
) -> Vec<Vec<NavNodeId>> {
    let nodes: Vec<NavNodeId> = nav
        .graph()
        .path
        .nodes
        .iter()
        .map(|n| n.id)
        .filter(|&n| nav.snapshot(n).is_some())
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(seed, 0xE5_0000 + scene_index));
    let mut routes = Vec::new();
    let mut transitions = 0;
    let mut attempts = 0;
    while transitions < cfg.min_transitions
        && routes.len() < cfg.max_routes
        && nodes.len() >= 2
        && attempts < 100 * cfg.max_routes
    {
        attempts += 1;
        let a = nodes[rng.random_range(0..nodes.len())];
        let b = nodes[rng.random_range(0..nodes.len())];
        if a == b {
            continue;
        }
        let Ok(route) = nav.router().astar(a, b) else {
            continue;
        };
        transitions += route.nodes[1..]
            .iter()
            .filter(|&&n| nav.snapshot(n).is_some())
            .count();
        routes.push(route.nodes);
    }
    routes
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// The figures of one mode's outcomes.
pub fn score_mode(outcomes: &[NavOutcome]) -> E5Mode {
    let transitions: usize = outcomes.iter().map(|o| o.transitions.len()).sum();
    let successes: usize = outcomes
        .iter()
        .map(|o| o.transitions.iter().filter(|t| t.success()).count())
        .sum();
    let count = |f: &dyn Fn(&opg_sim::nav::Transition) -> bool| {
        outcomes
            .iter()
            .flat_map(|o| &o.transitions)
            .filter(|t| f(t))
            .count()
    };
    let ratios: Vec<f64> = outcomes
        .iter()
        .filter(|o| o.reached)
        .filter_map(NavOutcome::path_length_ratio)
        .collect();
    let ends: Vec<f64> = outcomes
        .iter()
        .flat_map(|o| &o.transitions)
        .filter(|t| t.end != TransitionEnd::NotReached)
        .filter_map(|t| t.end_error_m)
        .collect();
    E5Mode {
        nsr: if transitions == 0 {
            f64::NAN
        } else {
            successes as f64 / transitions as f64
        },
        plr: if ratios.is_empty() {
            f64::NAN
        } else {
            ratios.iter().sum::<f64>() / ratios.len() as f64
        },
        transitions,
        successes,
        reached_far: count(&|t| t.end == TransitionEnd::Reached && !t.success()),
        abandoned: count(&|t| t.end == TransitionEnd::Abandoned),
        not_reached: count(&|t| t.end == TransitionEnd::NotReached),
        routes: outcomes.len(),
        reached: outcomes.iter().filter(|o| o.reached).count(),
        relocalisations: outcomes.iter().map(|o| o.relocalisations).sum(),
        median_end_error_m: median(ends),
        time_s: outcomes.iter().map(|o| o.time_s).sum(),
    }
}

/// Runs E5 on every scene's run and graph (`graphs[i]` of `runs[i]`).
///
/// # Complexity
/// O(routes · steps · sensing); routes and modes run in parallel, reduced in a fixed order.
pub fn evaluate_e5(
    runs: &[SceneRun],
    graphs: &[ObjectPathGraph],
    cfg: &E5Config,
    seed: u64,
) -> Result<E5Report, EvalError> {
    let sim = |name: &str, e: &dyn std::fmt::Display| EvalError::Simulation {
        scene: name.into(),
        message: format!("E5: {e}"),
    };
    let alignments: Vec<Option<FrameAlignment>> = runs
        .iter()
        .map(|r| FrameAlignment::new(&r.frames))
        .collect();
    let mut worlds = Vec::new();
    let mut navs = Vec::new();
    for ((run, graph), alignment) in runs.iter().zip(graphs).zip(&alignments) {
        // The recording's instance features: `simulate_scene` draws them with the report seed.
        worlds.push(NavWorld::new(&run.scene, &run.sensors, seed).map_err(|e| sim(&run.name, &e))?);
        navs.push(
            NavGraph::new(graph, alignment.as_ref(), &cfg.nav.navigator.executor.servo)
                .map_err(|e| sim(&run.name, &e))?,
        );
    }
    let routes: Vec<Vec<Vec<NavNodeId>>> = navs
        .iter()
        .enumerate()
        .map(|(i, nav)| routes_of(nav, cfg, seed, i as u64))
        .collect();
    let jobs: Vec<(usize, usize, RelayMode)> = routes
        .iter()
        .enumerate()
        .flat_map(|(s, r)| {
            (0..r.len()).flat_map(move |k| {
                [RelayMode::PassThrough, RelayMode::StopAtEveryNode].map(|m| (s, k, m))
            })
        })
        .collect();
    let outcomes: Vec<Result<NavOutcome, EvalError>> = jobs
        .par_iter()
        .map(|&(s, k, mode)| {
            let mut nav_cfg = cfg.nav.clone();
            nav_cfg.navigator.executor.relay_mode = mode;
            let episode_seed = mix_seed(mix_seed(seed, 0xE5 + s as u64), k as u64);
            drive_route(&worlds[s], &navs[s], &routes[s][k], &nav_cfg, episode_seed)
                .map_err(|e| sim(&runs[s].name, &e))
        })
        .collect();
    let mut by_scene: Vec<[Vec<NavOutcome>; 2]> =
        (0..runs.len()).map(|_| [vec![], vec![]]).collect();
    for (&(s, _, mode), o) in jobs.iter().zip(outcomes) {
        by_scene[s][usize::from(mode == RelayMode::StopAtEveryNode)].push(o?);
    }
    let mut per_scene = BTreeMap::new();
    for ((run, [pass, stop]), nav) in runs.iter().zip(by_scene).zip(&navs) {
        per_scene.insert(
            run.name.clone(),
            E5Scene {
                pass_through: score_mode(&pass),
                stop_at_every_node: score_mode(&stop),
                skipped_relays: pass.iter().map(|o| o.skipped_relays.len()).sum(),
                aligned: nav.aligned(),
            },
        );
    }
    let mean = |f: &dyn Fn(&E5Scene) -> f64| {
        let v: Vec<f64> = per_scene
            .values()
            .map(f)
            .filter(|x| x.is_finite())
            .collect();
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    Ok(E5Report {
        nsr: mean(&|s| s.pass_through.nsr),
        plr: mean(&|s| s.pass_through.plr),
        transitions: per_scene.values().map(|s| s.pass_through.transitions).sum(),
        stop_at_every_node: E5Baseline {
            nsr: mean(&|s| s.stop_at_every_node.nsr),
            plr: mean(&|s| s.stop_at_every_node.plr),
            transitions: per_scene
                .values()
                .map(|s| s.stop_at_every_node.transitions)
                .sum(),
        },
        per_scene,
    })
}

/// The E5 table of the text report.
pub fn e5_text(r: &E5Report) -> String {
    let mut s = String::from(
        "\nE5 route navigation (the report's sensor condition; NSR: transitions ending within 0.3 m of the node's\n true position; PLR: driven / graph path length over reached routes; pass-through relays\n vs stopping at every node, same routes and seeds; failures of pass-through: reached > 0.3 m /\n lost and re-planned / cut short)\n",
    );
    s.push_str(&format!(
        "{:<24} {:>6} {:>6} {:>6} {:>8} {:>7} {:>12} {:>7} {:>7}\n",
        "scene", "trans", "NSR", "PLR", "reached", "reloc", "far/lost/cut", "NSR_st", "PLR_st"
    ));
    for (name, e) in &r.per_scene {
        let p = &e.pass_through;
        let q = &e.stop_at_every_node;
        s.push_str(&format!(
            "{name:<24} {:>6} {:>6.3} {:>6.3} {:>8} {:>7} {:>12} {:>7.3} {:>7.3}\n",
            p.transitions,
            p.nsr,
            p.plr,
            format!("{}/{}", p.reached, p.routes),
            p.relocalisations,
            format!("{}/{}/{}", p.reached_far, p.abandoned, p.not_reached),
            q.nsr,
            q.plr
        ));
    }
    s.push_str(&format!(
        "{:<24} {:>6} {:>6.3} {:>6.3} {:>8} {:>7} {:>12} {:>7.3} {:>7.3}\n",
        "mean",
        r.transitions,
        r.nsr,
        r.plr,
        "",
        "",
        "",
        r.stop_at_every_node.nsr,
        r.stop_at_every_node.plr
    ));
    s.push_str("  targets NSR ≥ 0.97, PLR ≤ 1.10 (paper: 0.91 / 1.23)\n");
    s
}
