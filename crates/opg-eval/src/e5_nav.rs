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
//!   short by a timeout, count as failures. Under the range-aided executor a relay with too
//!   few keypoints to servo to is a blind relay ([`opg_servo::RouteExecutor::is_blind`]),
//!   passed on the dead-reckoned pose, and its transition counts like any other; the
//!   bearing-only law skips such relays (`skipped_relays`), and the edge to the next node is
//!   then one transition.
//! - PLR (path length ratio) = driven length / the route's length on the graph, averaged over
//!   the routes that reached their goal: the navigator arrived *and* the robot ended within
//!   [`NODE_SUCCESS_RADIUS_M`](opg_sim::nav::NODE_SUCCESS_RADIUS_M) of the goal's true position
//!   ([`reached_goal`]; a route that stopped short, or "arrived" metres away, has no comparable
//!   length; their share is reported as `reached`). Counting every arrival the navigator
//!   claimed gave PLR < 1 for the bearing-only law (`realistic:seed=8` 0.314: its one arrival
//!   converged 0.74 m short of the goal after 0.22 m of a 0.69 m route).
//!
//! Routes: start and goal drawn among the nodes whose snapshots can be servoed to, joined in the
//! graph, until the scene has at least [`E5Config::min_transitions`] transitions. Each route is
//! seeded from (seed, scene index, route index), so results do not depend on the thread count.

use super::{EvalError, SceneRun};
use opg_core::NavNodeId;
use opg_core::graph::ObjectPathGraph;
use opg_servo::{RelayMode, ServoMode};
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
    /// Routes that reached their goal ([`reached_goal`]: arrived, within 0.3 m of it).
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
    /// Relay nodes skipped for too few usable snapshot keypoints (pass-through runs; 0 under
    /// the range-aided executor, which passes them blind).
    pub skipped_relays: usize,
    /// Whether node positions were carried into the world by the recording's frames.
    pub aligned: bool,
    /// Why a `null` figure is `null` (`nsr`, `plr`, `stop_at_every_node.nsr`, ...).
    #[serde(skip_serializing_if = "crate::figure::NullReasons::is_empty")]
    pub null_reasons: crate::figure::NullReasons,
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

/// One servo law's E5: means over the scenes that have each figure, and per scene.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct E5Law {
    /// Mean over scenes of the pass-through NSR (`null` when no scene has a transition).
    pub nsr: f64,
    /// Mean over scenes of the pass-through PLR (`null` when no route reached its goal).
    pub plr: f64,
    /// Transitions, all scenes.
    pub transitions: usize,
    /// The paper's behaviour on the same routes.
    pub stop_at_every_node: E5Baseline,
    /// How many scenes each mean covers (`nsr`, `plr`, `stop_at_every_node.nsr`,
    /// `stop_at_every_node.plr`).
    pub covers: BTreeMap<String, crate::figure::Covered>,
    /// Per scene.
    pub per_scene: BTreeMap<String, E5Scene>,
}

/// E5 (evaluation.md keys `E5.{nsr, plr, transitions, stop_at_every_node, bearing_only}`): the
/// range-aided executor (ours, the top-level figures) and the paper's bearing-only law
/// (`bearing_only`), on the same routes with the same seeds.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct E5Report {
    /// The range-aided executor ([`opg_servo::ServoMode::RangeAided`]).
    #[serde(flatten)]
    pub range_aided: E5Law,
    /// The paper's bearing-only law ([`opg_servo::ServoMode::BearingOnly`]).
    pub bearing_only: E5Law,
}

impl E5Report {
    /// The laws with their figures, in report order.
    pub fn laws(&self) -> [(opg_servo::ServoMode, &E5Law); 2] {
        [
            (opg_servo::ServoMode::RangeAided, &self.range_aided),
            (opg_servo::ServoMode::BearingOnly, &self.bearing_only),
        ]
    }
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

/// The seed E5 drives route `route` of scene `scene` (its index in the run) with. The law
/// and the relay mode are not in it: both laws, each way of passing relays, meet the same
/// noise streams.
pub fn episode_seed(seed: u64, scene: usize, route: usize) -> u64 {
    mix_seed(mix_seed(seed, 0xE5 + scene as u64), route as u64)
}

/// Whether a route reached its goal: the navigator arrived and the robot ended within
/// [`NODE_SUCCESS_RADIUS_M`](opg_sim::nav::NODE_SUCCESS_RADIUS_M) of the goal's true position
/// (module docs).
pub fn reached_goal(o: &NavOutcome) -> bool {
    o.reached && o.final_error_m <= opg_sim::nav::NODE_SUCCESS_RADIUS_M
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
        .filter(|o| reached_goal(o))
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
        reached: outcomes.iter().filter(|o| reached_goal(o)).count(),
        relocalisations: outcomes.iter().map(|o| o.relocalisations).sum(),
        median_end_error_m: median(ends),
        time_s: outcomes.iter().map(|o| o.time_s).sum(),
    }
}

/// The two laws of the report, in order: the range-aided executor, the paper's bearing-only law.
pub const LAWS: [ServoMode; 2] = [ServoMode::RangeAided, ServoMode::BearingOnly];

fn scene_score(pass: &[NavOutcome], stop: &[NavOutcome], nav: &NavGraph) -> E5Scene {
    let pass_through = score_mode(pass);
    let stop_at_every_node = score_mode(stop);
    let mut null_reasons = crate::figure::NullReasons::new();
    let no_transition =
        "no transition: the scene has no route between two servoable nodes joined in the graph";
    let no_reached = "no route reached its goal, so no driven length compares with a graph length";
    for (key, m) in [
        ("", &pass_through),
        ("stop_at_every_node.", &stop_at_every_node),
    ] {
        if !m.nsr.is_finite() {
            null_reasons.insert(format!("{key}nsr"), no_transition.into());
        }
        if !m.plr.is_finite() {
            let why = if m.transitions == 0 {
                no_transition
            } else {
                no_reached
            };
            null_reasons.insert(format!("{key}plr"), why.into());
        }
    }
    E5Scene {
        skipped_relays: pass.iter().map(|o| o.skipped_relays.len()).sum(),
        aligned: nav.aligned(),
        pass_through,
        stop_at_every_node,
        null_reasons,
    }
}

fn law_score(per_scene: BTreeMap<String, E5Scene>) -> E5Law {
    use crate::figure::{Covered, finite};
    let cover =
        |f: &dyn Fn(&E5Scene) -> f64| Covered::over(per_scene.values().map(|s| finite(f(s))));
    let covers: BTreeMap<String, Covered> = [
        ("nsr", cover(&|s| s.pass_through.nsr)),
        ("plr", cover(&|s| s.pass_through.plr)),
        (
            "stop_at_every_node.nsr",
            cover(&|s| s.stop_at_every_node.nsr),
        ),
        (
            "stop_at_every_node.plr",
            cover(&|s| s.stop_at_every_node.plr),
        ),
    ]
    .into_iter()
    .map(|(k, c)| (k.to_owned(), c))
    .collect();
    let mean = |k: &str| covers[k].mean.unwrap_or(f64::NAN);
    E5Law {
        nsr: mean("nsr"),
        plr: mean("plr"),
        transitions: per_scene.values().map(|s| s.pass_through.transitions).sum(),
        stop_at_every_node: E5Baseline {
            nsr: mean("stop_at_every_node.nsr"),
            plr: mean("stop_at_every_node.plr"),
            transitions: per_scene
                .values()
                .map(|s| s.stop_at_every_node.transitions)
                .sum(),
        },
        covers,
        per_scene,
    }
}

/// Runs E5 on every scene's run and graph (`graphs[i]` of `runs[i]`), under both laws of
/// [`LAWS`] (`cfg.nav`'s own servo mode is replaced by each in turn): the same routes, the
/// same seeds.
///
/// # Complexity
/// O(laws · routes · steps · sensing); routes, modes and laws run in parallel, reduced in a
/// fixed order.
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
    let jobs: Vec<(usize, usize, usize, RelayMode)> = (0..LAWS.len())
        .flat_map(|l| {
            routes.iter().enumerate().flat_map(move |(s, r)| {
                (0..r.len()).flat_map(move |k| {
                    [RelayMode::PassThrough, RelayMode::StopAtEveryNode].map(|m| (l, s, k, m))
                })
            })
        })
        .collect();
    let outcomes: Vec<Result<NavOutcome, EvalError>> = jobs
        .par_iter()
        .map(|&(l, s, k, mode)| {
            let mut nav_cfg = cfg.nav.clone();
            nav_cfg.navigator.set_servo_mode(LAWS[l]);
            nav_cfg.navigator.executor.relay_mode = mode;
            drive_route(
                &worlds[s],
                &navs[s],
                &routes[s][k],
                &nav_cfg,
                episode_seed(seed, s, k),
            )
            .map_err(|e| sim(&runs[s].name, &e))
        })
        .collect();
    let mut by_law: Vec<Vec<[Vec<NavOutcome>; 2]>> = (0..LAWS.len())
        .map(|_| (0..runs.len()).map(|_| [vec![], vec![]]).collect())
        .collect();
    for (&(l, s, _, mode), o) in jobs.iter().zip(outcomes) {
        by_law[l][s][usize::from(mode == RelayMode::StopAtEveryNode)].push(o?);
    }
    let mut laws = by_law.into_iter().map(|by_scene| {
        let per_scene: BTreeMap<String, E5Scene> = runs
            .iter()
            .zip(by_scene)
            .zip(&navs)
            .map(|((run, [pass, stop]), nav)| (run.name.clone(), scene_score(&pass, &stop, nav)))
            .collect();
        law_score(per_scene)
    });
    let range_aided = laws.next().expect("two laws");
    let bearing_only = laws.next().expect("two laws");
    Ok(E5Report {
        range_aided,
        bearing_only,
    })
}

/// The E5 table of the text report: both laws.
pub fn e5_text(r: &E5Report) -> String {
    use crate::figure::{f3, finite};
    let g = |v: f64| f3(finite(v));
    let mut s = String::from(
        "\nE5 route navigation (the report's sensor condition; NSR: transitions ending within 0.3 m of the node's\n true position; PLR: driven / graph path length over reached routes; pass-through relays\n vs stopping at every node, same routes and seeds; failures of pass-through: reached > 0.3 m /\n lost and re-planned / cut short; both laws on the same routes and seeds)\n",
    );
    for (law, e) in r.laws() {
        let name = match law {
            ServoMode::RangeAided => "range-aided executor (ours)",
            ServoMode::BearingOnly => "bearing-only law (the paper's)",
        };
        s.push_str(&format!("{name}\n"));
        s.push_str(&format!(
            "{:<24} {:>6} {:>6} {:>6} {:>8} {:>7} {:>12} {:>7} {:>7}\n",
            "scene", "trans", "NSR", "PLR", "reached", "reloc", "far/lost/cut", "NSR_st", "PLR_st"
        ));
        for (name, e) in &e.per_scene {
            let p = &e.pass_through;
            let q = &e.stop_at_every_node;
            s.push_str(&format!(
                "{name:<24} {:>6} {:>6} {:>6} {:>8} {:>7} {:>12} {:>7} {:>7}\n",
                p.transitions,
                g(p.nsr),
                g(p.plr),
                format!("{}/{}", p.reached, p.routes),
                p.relocalisations,
                format!("{}/{}/{}", p.reached_far, p.abandoned, p.not_reached),
                g(q.nsr),
                g(q.plr)
            ));
        }
        let note = e.covers["nsr"].coverage_note();
        s.push_str(&format!(
            "{:<24} {:>6} {:>6} {:>6} {:>8} {:>7} {:>12} {:>7} {:>7}{}\n",
            "mean",
            e.transitions,
            g(e.nsr),
            g(e.plr),
            "",
            "",
            "",
            g(e.stop_at_every_node.nsr),
            g(e.stop_at_every_node.plr),
            if note.is_empty() {
                String::new()
            } else {
                format!("  (NSR over {note})")
            }
        ));
    }
    s.push_str("  targets NSR ≥ 0.97, PLR ≤ 1.10 (paper: 0.91 / 1.23, bearing-only, stopping at every node)\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use opg_sim::nav::NavStop;

    fn outcome(reached: bool, final_error_m: f64, driven_length_m: f64) -> NavOutcome {
        NavOutcome {
            route: vec![NavNodeId(0), NavNodeId(1)],
            reached,
            stop: NavStop::Arrived,
            transitions: vec![],
            skipped_relays: vec![],
            final_error_m,
            driven_length_m,
            graph_path_length_m: 1.0,
            time_s: 1.0,
            steps: 10,
            relocalisations: 0,
            structure_fixes: 0,
            blocked_steps: 0,
            path: vec![],
        }
    }

    #[test]
    fn an_arrival_far_from_the_goal_does_not_count_as_reached() {
        // Arrived 0.74 m short after 0.3 m (the bearing-only law's false convergence), and a
        // true arrival after 1.2 m: only the latter reached its goal and has a PLR.
        let m = score_mode(&[outcome(true, 0.74, 0.3), outcome(true, 0.1, 1.2)]);
        assert_eq!((m.routes, m.reached), (2, 1));
        assert!((m.plr - 1.2).abs() < 1e-12, "{}", m.plr);
        let m = score_mode(&[outcome(true, 0.74, 0.3)]);
        assert_eq!(m.reached, 0);
        assert!(m.plr.is_nan());
    }
}
