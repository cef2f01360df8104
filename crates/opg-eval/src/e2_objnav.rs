//! E2, object navigation (evaluation.md E2; the paper's §IV-B object-goal experiment), and the
//! episodes E6's ablations re-run ([`super::e6_ablation`]).
//!
//! Per scene, on the graph `opg build` makes from the scene's recording:
//! - **targets**: [`E2Config::targets_per_scene`] ground-truth objects, drawn with the seed among
//!   those that stand on (or in, or next to) a supporter, that the map found (matched as in E1)
//!   and whose "category, relation, supporter, room" phrase is unique in the ground truth, so
//!   that the query names one object. The query is E1's room + relation phrase ("find the mug
//!   on the coffee table in the kitchen", synonyms drawn as in E1), one per target.
//! - **starts**: [`E2Config::starts_per_target`] free positions of the world, drawn uniformly
//!   among those from which the target can be reached and that are at least
//!   [`E2Config::min_start_distance_m`] of free-space path from succeeding, with a random
//!   heading.
//! - **an episode** is what a user of `opg` gets: the query is answered by [`QueryIndex`] (the
//!   variant's [`QueryOptions`]); the navigator ([`opg_servo::Navigator`], through
//!   [`drive_to_goal`]) localises the robot's first panoramic observation at the start on the
//!   graph (the verified `GraphLocalizer`), plans from the node found to the answer's goal node
//!   (`PathGraph::object_goals`: the closest node that sees it) and servoes there, the node
//!   found first, under the standard noise. At the goal node the final approach
//!   ([`opg_sim::objnav`], beyond the paper) drives at the object answered while it is in view.
//! - **success** `S`: the executor arrived at the goal node and the approach stopped of its own
//!   accord (close to the object, blocked, or out of sight — not cut off by a timeout), within
//!   [`SUCCESS_RADIUS_M`] of the target's true centre (in the floor plane). The same drives
//!   also give the paper's behaviour, stopping at the goal node (`success_at_node`,
//!   `spl_at_node`).
//! - **SPL** = mean over episodes of `S · l / max(p, l)`, `l` the free-space shortest path
//!   from the start to a free cell within the success radius (8-connected, on the robot's
//!   collision grid: 0.05 m cells, 0.2 m clearance), `p` the driven length.
//! - **NSR** over the episodes' node transitions (as E5: ending within 0.3 m of the node) is
//!   reported too: E6 gives both figures per variant.
//!
//! Every random draw is seeded from (seed, scene, target, start), and episodes are reduced in a
//! fixed order, so the figures do not depend on the thread count.

use super::e1_query::{match_truth, phrase};
use super::{EvalError, SceneRun};
use crate::graphs::name_seed;
use opg_core::geometry::Pose2;
use opg_core::graph::ObjectPathGraph;
use opg_core::query::{EnglishParser, QueryIndex, QueryOptions, VocabularyEncoder};
use opg_core::route::Goal;
use opg_core::scene_graph::SceneGraph;
use opg_core::{NavNodeId, ObjectId};
use opg_servo::{ApproachConfig, NavigatorError};
use opg_sim::frames::FrameAlignment;
use opg_sim::nav::{
    NavConfig, NavError, NavGraph, NavOutcome, NavStop, NavWorld, drive_to_goal, mix_seed,
};
use opg_sim::objnav::{ApproachEnd, ApproachRun, approach_object, target_of};
use opg_sim::trajectory::FreeGrid;
use opg_sim::world::Scene;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;
use std::cmp::Reverse;
use std::collections::{BTreeMap, BTreeSet, BinaryHeap};

/// An episode succeeds when the robot stops this close to the target's true centre (m, in the
/// floor plane; evaluation.md E2).
pub const SUCCESS_RADIUS_M: f64 = 1.0;

/// Settings of E2 (and of E6, which re-runs its episodes).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct E2Config {
    /// Target objects per scene (evaluation.md: 5).
    pub targets_per_scene: usize,
    /// Start points per target (evaluation.md: 10).
    pub starts_per_target: usize,
    /// Starts are at least this much free-space path from succeeding (m).
    pub min_start_distance_m: f64,
    /// Robot and executor.
    pub nav: NavConfig,
    /// The final approach after the goal node (beyond the paper; `None`: stop at the goal
    /// node, the paper's behaviour, which the report gives in the same run anyway).
    pub approach: Option<ApproachConfig>,
}

impl Default for E2Config {
    fn default() -> Self {
        E2Config {
            targets_per_scene: 5,
            starts_per_target: 10,
            min_start_distance_m: 1.0,
            nav: NavConfig::default(),
            approach: Some(ApproachConfig::default()),
        }
    }
}

/// A version of the system: the full one (E2) or one of E6's ablations.
///
/// Two kinds of ablation (issue 18, item 3): a *query switch* keeps the graph and makes the
/// retrieval ignore a level ([`QueryOptions`]); a *graph* ablation removes the part from the
/// object scene graph ([`ablated_scene`]) and queries it with the full retrieval, as a system
/// built without that part would. The navigation graph is the same in both.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// Everything on.
    Full,
    /// The query's room is ignored ([`QueryOptions::use_room`] off).
    WithoutRoom,
    /// The query's supporter is ignored ([`QueryOptions::use_supporter`] off).
    WithoutSupporter,
    /// The relation's kind is ignored ([`QueryOptions::use_relation`] off).
    WithoutRelation,
    /// The graph without its room level: no rooms, no doorways, no object in a room.
    GraphWithoutRooms,
    /// The graph without supporter links: no object is linked to the furniture it stands on.
    GraphWithoutSupporters,
    /// The graph without relation edges (on, inside, under, next to between objects).
    GraphWithoutRelations,
    /// The servo law weighs every match alike (`ServoConfig::weighting` off).
    WithoutWeighting,
}

impl Variant {
    /// All, in report order.
    pub const ALL: [Variant; 8] = [
        Variant::Full,
        Variant::WithoutRoom,
        Variant::WithoutSupporter,
        Variant::WithoutRelation,
        Variant::GraphWithoutRooms,
        Variant::GraphWithoutSupporters,
        Variant::GraphWithoutRelations,
        Variant::WithoutWeighting,
    ];

    /// Its `report.json` key (evaluation.md E6).
    pub fn key(self) -> &'static str {
        match self {
            Variant::Full => "full",
            Variant::WithoutRoom => "without_room",
            Variant::WithoutSupporter => "without_supporter",
            Variant::WithoutRelation => "without_relation",
            Variant::GraphWithoutRooms => "graph_without_rooms",
            Variant::GraphWithoutSupporters => "graph_without_supporters",
            Variant::GraphWithoutRelations => "graph_without_relations",
            Variant::WithoutWeighting => "without_weighting",
        }
    }

    /// The query options it answers with.
    pub fn query_options(self) -> QueryOptions {
        let mut o = QueryOptions::default();
        match self {
            Variant::WithoutRoom => o.use_room = false,
            Variant::WithoutSupporter => o.use_supporter = false,
            Variant::WithoutRelation => o.use_relation = false,
            _ => {}
        }
        o
    }

    /// Whether the variant removes a part of the scene graph (and which).
    pub fn graph_ablation(self) -> Option<GraphAblation> {
        match self {
            Variant::GraphWithoutRooms => Some(GraphAblation::Rooms),
            Variant::GraphWithoutSupporters => Some(GraphAblation::Supporters),
            Variant::GraphWithoutRelations => Some(GraphAblation::Relations),
            _ => None,
        }
    }

    /// Whether the servo law weighs matches by similarity.
    pub fn weighting(self) -> bool {
        self != Variant::WithoutWeighting
    }
}

/// A part of the object scene graph that an E6 ablation removes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GraphAblation {
    /// The room level (§III-B's room segmentation): rooms, their cells, doorways, and every
    /// object's room.
    Rooms,
    /// The supporter level: every object's links to the furniture that supports it.
    Supporters,
    /// The semantic relations between objects.
    Relations,
}

/// `scene` without the part `what` (E6's graph ablations); objects keep their ids, so an
/// answer on the ablated graph names the same object (and goal node) as on the full one.
pub fn ablated_scene(scene: &SceneGraph, what: GraphAblation) -> SceneGraph {
    let mut s = scene.clone();
    match what {
        GraphAblation::Rooms => {
            s.rooms.clear();
            s.doorways.clear();
            s.room_of_cell.iter_mut().for_each(|c| *c = None);
            s.objects.iter_mut().for_each(|o| o.room = None);
        }
        GraphAblation::Supporters => s.objects.iter_mut().for_each(|o| o.supporters.clear()),
        GraphAblation::Relations => s.relations.clear(),
    }
    s
}

/// How an episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EpisodeEnd {
    /// The executor arrived at the goal node.
    Arrived,
    /// The drive ended without arriving (a timeout or the re-localisation limit).
    NotArrived,
    /// The query matched no object.
    NoMatch,
    /// The object answered has no goal node.
    NoGoal,
    /// The start observation could not be localised.
    NotLocalised,
    /// No route from the node found to the goal.
    NoRoute,
    /// The goal node's snapshot cannot be servoed to.
    GoalNotServoable,
}

/// One episode of one variant.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Episode {
    /// The target (ground-truth object id).
    pub target: u32,
    /// The query asked.
    pub query: String,
    /// Start (world, m).
    pub start_xy_m: [f64; 2],
    /// Start heading (world, rad).
    pub start_yaw_rad: f64,
    /// The episode's seed (sensor noise: stream 1; odometry errors: stream 2).
    pub seed: u64,
    /// Free-space shortest path from the start to success (m).
    pub shortest_m: f64,
    /// The graph object answered, if any.
    pub answer: Option<u32>,
    /// Whether it is the target's graph object.
    pub answer_correct: bool,
    /// The node the start was localised at.
    pub start_node: Option<NavNodeId>,
    /// The answer's goal node.
    pub goal_node: Option<NavNodeId>,
    /// How it ended.
    pub end: EpisodeEnd,
    /// How the final approach ended, when it ran.
    pub approach: Option<ApproachEnd>,
    /// Success (module docs).
    pub success: bool,
    /// Success had the robot stopped at the goal node (the paper's behaviour: the route's end,
    /// before the approach).
    pub success_at_node: bool,
    /// SPL had the robot stopped at the goal node.
    pub spl_at_node: f64,
    /// `S · l / max(p, l)`.
    pub spl: f64,
    /// Driven length `p` (m).
    pub driven_m: f64,
    /// Distance from where the robot stopped to the target's true centre (m, floor plane).
    pub final_distance_m: f64,
    /// Node transitions driven.
    pub transitions: usize,
    /// Of which ending within 0.3 m of their node.
    pub transition_successes: usize,
}

/// The figures of one variant on one scene (or pooled).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ObjectNavScore {
    /// Mean SPL.
    pub spl: f64,
    /// Success rate.
    pub success: f64,
    /// Mean SPL had the robot stopped at the goal node (the paper's behaviour).
    pub spl_at_node: f64,
    /// Success rate had the robot stopped at the goal node.
    pub success_at_node: f64,
    /// Episodes.
    pub episodes: usize,
    /// Mean SPL per target, targets in drawn order (the paper's Obj-1 … Obj-5 columns).
    pub spl_by_target: Vec<f64>,
    /// Node success rate over the episodes' transitions.
    pub nsr: f64,
    /// Transitions.
    pub transitions: usize,
    /// Episodes whose query answered another object.
    pub wrong_object: usize,
    /// Episodes that arrived at the goal node but stopped farther than the success radius from
    /// the target (after the approach, when it ran).
    pub arrived_far: usize,
    /// Episodes that did not arrive (timeouts, re-localisation limit).
    pub not_arrived: usize,
    /// Episodes that never drove (no match, no goal, not localised, no route, goal not
    /// servoable).
    pub not_started: usize,
    /// How the final approaches ended (`arrived`, `blocked`, `not_seen`, `timeout`), with the
    /// failures among them.
    pub approach_ends: BTreeMap<String, [usize; 2]>,
    /// Every failed episode at the first stage that failed ([`failure_stage`]): stage →
    /// episodes; the counts sum to the failures.
    pub failure_stages: BTreeMap<String, usize>,
    /// Why a `null` figure is `null` (`spl`, `success`, `nsr`, ...).
    #[serde(skip_serializing_if = "crate::figure::NullReasons::is_empty")]
    pub null_reasons: crate::figure::NullReasons,
}

/// The stages of an episode, in order (issue 18, item 3): the query matched nothing, it
/// answered another object, the start was not localised, there was no route (or no goal node
/// to route to, or one that cannot be servoed to), the robot was lost on an edge (timeout or
/// the re-localisation limit), or it arrived and stopped too far from the target.
pub const FAILURE_STAGES: [&str; 6] = [
    "no_match",
    "wrong_object",
    "not_localised",
    "no_route",
    "lost_on_edge",
    "stopped_too_far",
];

/// The first stage a failed episode failed at ([`FAILURE_STAGES`]); `None` for a success.
pub fn failure_stage(e: &Episode) -> Option<&'static str> {
    if e.success {
        return None;
    }
    Some(match e.end {
        EpisodeEnd::NoMatch => "no_match",
        _ if !e.answer_correct => "wrong_object",
        EpisodeEnd::NotLocalised => "not_localised",
        EpisodeEnd::NoRoute | EpisodeEnd::NoGoal | EpisodeEnd::GoalNotServoable => "no_route",
        EpisodeEnd::NotArrived => "lost_on_edge",
        EpisodeEnd::Arrived => "stopped_too_far",
    })
}

/// A driven path (true poses in the map frame, m) and whether its episode succeeded.
pub type DrivenPath = (Vec<[f64; 2]>, bool);

/// The outcomes of the episodes, per variant and scene.
#[derive(Clone, Debug, Default)]
pub struct ObjectNavRuns {
    /// Variant → scene name → episodes (targets in drawn order, starts in drawn order).
    pub episodes: BTreeMap<Variant, BTreeMap<String, Vec<Episode>>>,
    /// Scene name → the true paths of the full system's episodes, in the map frame, with
    /// success, for the pictures.
    pub paths: BTreeMap<String, Vec<DrivenPath>>,
    /// Scene name → targets drawn (truth id, true centre in the map frame).
    pub targets: BTreeMap<String, Vec<(u32, [f64; 2])>>,
    /// Scene name → distance from each target's true centre to its goal node (m), the goal of
    /// the target's own graph object.
    pub goal_distance_m: BTreeMap<String, Vec<f64>>,
}

/// E2 (`report.json` key `E2`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct E2Report {
    /// Mean SPL over scenes.
    pub spl: f64,
    /// Mean success rate over scenes.
    pub success: f64,
    /// Mean SPL over scenes had the robot stopped at the goal node (the paper's behaviour;
    /// the same drives, before the final approach).
    pub spl_at_node: f64,
    /// Mean success rate over scenes had the robot stopped at the goal node.
    pub success_at_node: f64,
    /// Episodes, all scenes.
    pub episodes: usize,
    /// Targets whose own goal node is within the success radius (a robot stopping exactly at
    /// the goal node succeeds), all scenes.
    pub goals_within_radius: f64,
    /// Failed episodes per stage ([`failure_stage`]), all scenes.
    pub failure_stages: BTreeMap<String, usize>,
    /// How many scenes the SPL and success means cover: a scene without episodes (no target
    /// could be drawn) has neither and is left out (`null` in its row).
    pub covers: crate::figure::Covered,
    /// Per scene.
    pub per_scene: BTreeMap<String, ObjectNavScore>,
    /// Some of these episodes driven again over DDS (`opg eval --over-dds K`), beside their
    /// in-process outcomes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub over_dds: Option<super::e2_loops::LoopComparison>,
}

/// Per-target seeds and draws of one scene.
struct SceneSetup<'a> {
    world: NavWorld<'a>,
    nav: NavGraph,
    /// (truth id, graph object, query, distance field).
    targets: Vec<(u32, u32, String, Vec<f64>)>,
    grid: FreeGrid,
}

/// The free-space path length from every free cell of `grid` to the nearest free cell within
/// `radius_m` of `goal_xy_m` (multi-source Dijkstra, 8-connected; `INFINITY` where
/// unreachable).
///
/// # Complexity
/// O(cells · log cells).
pub fn distance_field(grid: &FreeGrid, goal_xy_m: [f64; 2], radius_m: f64) -> Vec<f64> {
    let (w, h) = (grid.width, grid.height);
    let mut dist = vec![f64::INFINITY; w * h];
    let mut heap = BinaryHeap::new();
    // Distances as integer micrometres keep the heap ordered and the result exact.
    let key = |d: f64| (d * 1e6).round() as u64;
    for r in 0..h {
        for c in 0..w {
            let p = grid.center(c, r);
            if grid.is_free(c, r) && (p[0] - goal_xy_m[0]).hypot(p[1] - goal_xy_m[1]) <= radius_m {
                dist[r * w + c] = 0.0;
                heap.push(Reverse((0u64, r * w + c)));
            }
        }
    }
    let step = grid.resolution_m;
    let diag = step * std::f64::consts::SQRT_2;
    while let Some(Reverse((k, i))) = heap.pop() {
        let d = dist[i];
        if key(d) != k {
            continue;
        }
        let (c, r) = ((i % w) as i64, (i / w) as i64);
        for (dc, dr) in [
            (-1i64, -1i64),
            (0, -1),
            (1, -1),
            (-1, 0),
            (1, 0),
            (-1, 1),
            (0, 1),
            (1, 1),
        ] {
            let (nc, nr) = (c + dc, r + dr);
            if nc < 0 || nr < 0 || nc >= w as i64 || nr >= h as i64 {
                continue;
            }
            let (nc, nr) = (nc as usize, nr as usize);
            if !grid.is_free(nc, nr) {
                continue;
            }
            // No corner cutting: a diagonal step needs both side cells free.
            if dc != 0 && dr != 0 && !(grid.is_free(nc, r as usize) && grid.is_free(c as usize, nr))
            {
                continue;
            }
            let nd = d + if dc != 0 && dr != 0 { diag } else { step };
            let j = nr * w + nc;
            if nd < dist[j] {
                dist[j] = nd;
                heap.push(Reverse((key(nd), j)));
            }
        }
    }
    dist
}

/// The targets of a scene: eligible truth objects (module docs), shuffled with `rng`.
fn eligible_targets(scene: &Scene, matched: &BTreeMap<u32, u32>, rng: &mut ChaCha8Rng) -> Vec<u32> {
    let by_id: BTreeMap<u32, &opg_sim::world::Object> =
        scene.objects.iter().map(|o| (o.id, o)).collect();
    let key = |o: &opg_sim::world::Object| {
        let s = o.support.as_ref()?;
        let p = by_id.get(&s.parent)?;
        Some(format!(
            "{}|{}|{}|{}",
            o.category,
            s.relation.as_str(),
            p.category,
            o.room
        ))
    };
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    for o in &scene.objects {
        if let Some(k) = key(o) {
            *counts.entry(k).or_default() += 1;
        }
    }
    let mut v: Vec<u32> = scene
        .objects
        .iter()
        .filter(|o| matched.contains_key(&o.id))
        .filter(|o| key(o).is_some_and(|k| counts[&k] == 1))
        .map(|o| o.id)
        .collect();
    // Fisher–Yates with the scene's generator.
    for i in (1..v.len()).rev() {
        let j = rng.random_range(0..=i);
        v.swap(i, j);
    }
    v
}

fn query_of(scene: &Scene, target: u32, rng: &mut ChaCha8Rng) -> Option<String> {
    let o = scene.objects.iter().find(|o| o.id == target)?;
    let s = o.support.as_ref()?;
    let parent = scene.objects.iter().find(|p| p.id == s.parent)?;
    let room = scene
        .rooms
        .iter()
        .find(|r| r.id == o.room)
        .map_or(String::new(), |r| r.room_type.replace('_', " "));
    Some(phrase(
        rng,
        2,
        &o.category,
        Some((s.relation, parent.category.as_str())),
        &room,
    ))
}

fn centre_xy(scene: &Scene, target: u32) -> [f64; 2] {
    scene
        .objects
        .iter()
        .find(|o| o.id == target)
        .map_or([f64::NAN; 2], |o| [o.center[0], o.center[1]])
}

fn setup<'a>(
    run: &'a SceneRun,
    graph: &'a ObjectPathGraph,
    alignment: Option<&FrameAlignment>,
    cfg: &E2Config,
    seed: u64,
) -> Result<SceneSetup<'a>, EvalError> {
    let sim = |e: &dyn std::fmt::Display| EvalError::Simulation {
        scene: run.name.clone(),
        message: format!("E2: {e}"),
    };
    let sensors = run.sensors.clone();
    // The recording's instance features: `simulate_scene` draws them with the report seed.
    let world = NavWorld::new(&run.scene, &sensors, seed).map_err(|e| sim(&e))?;
    let nav =
        NavGraph::new(graph, alignment, &cfg.nav.navigator.executor.servo).map_err(|e| sim(&e))?;
    let grid = world.grid().clone();
    let matched = match_truth(run, graph);
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(seed ^ name_seed(&run.name), 0xE2));
    let mut targets = Vec::new();
    for t in eligible_targets(&run.scene, &matched, &mut rng) {
        if targets.len() == cfg.targets_per_scene {
            break;
        }
        let field = distance_field(&grid, centre_xy(&run.scene, t), SUCCESS_RADIUS_M);
        if !field
            .iter()
            .any(|d| d.is_finite() && *d >= cfg.min_start_distance_m)
        {
            continue;
        }
        let Some(q) = query_of(&run.scene, t, &mut rng) else {
            continue;
        };
        targets.push((t, matched[&t], q, field));
    }
    Ok(SceneSetup {
        world,
        nav,
        targets,
        grid,
    })
}

/// One drawn start: pose (world), shortest path, the episode's seed.
#[derive(Clone, Copy, Debug)]
struct Start {
    pose: Pose2,
    shortest_m: f64,
    seed: u64,
}

fn starts_of(s: &SceneSetup<'_>, target: usize, cfg: &E2Config, seed: u64) -> Vec<Start> {
    let field = &s.targets[target].3;
    let cells: Vec<usize> = (0..field.len())
        .filter(|&i| field[i].is_finite() && field[i] >= cfg.min_start_distance_m)
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(seed, 0xE2_0000 + target as u64));
    (0..cfg.starts_per_target)
        .map(|k| {
            let i = cells[rng.random_range(0..cells.len())];
            let p = s.grid.center(i % s.grid.width, i / s.grid.width);
            let yaw = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
            let pose = Pose2::new(p[0], p[1], yaw);
            Start {
                pose,
                shortest_m: field[i],
                seed: mix_seed(seed, ((target as u64) << 16) + k as u64),
            }
        })
        .collect()
}

/// A drive to be made: scene, target, start, graph object answered, weighting.
type DriveKey = (usize, usize, usize, u32, bool);

/// What one drive did: the route, then the approach when the route arrived.
struct Drove {
    route: NavOutcome,
    approach: Option<ApproachRun>,
}

/// Runs the episodes of `variants` on every scene's run and graph (`graphs[i]` of `runs[i]`).
/// Drives that two variants share (same start, goal node and servo) are made once.
///
/// # Complexity
/// O(scenes · cells · log cells + drives · steps · sensing); drives run in parallel, reduced in
/// a fixed order.
pub fn run_object_nav(
    runs: &[SceneRun],
    graphs: &[ObjectPathGraph],
    cfg: &E2Config,
    seed: u64,
    variants: &[Variant],
) -> Result<ObjectNavRuns, EvalError> {
    let encoder = VocabularyEncoder::new(opg_core::query::bundled::minilm().clone());
    let alignments: Vec<Option<FrameAlignment>> = runs
        .iter()
        .map(|r| FrameAlignment::new(&r.frames))
        .collect();
    let mut setups = Vec::new();
    for ((run, graph), al) in runs.iter().zip(graphs).zip(&alignments) {
        setups.push(setup(run, graph, al.as_ref(), cfg, seed)?);
    }
    // Starts and their localisation, per scene and target.
    let starts: Vec<Vec<Vec<Start>>> = setups
        .iter()
        .zip(runs)
        .map(|(s, run)| {
            let scene_seed = mix_seed(seed ^ name_seed(&run.name), 0xE2_57A7);
            (0..s.targets.len())
                .into_par_iter()
                .map(|t| starts_of(s, t, cfg, scene_seed))
                .collect()
        })
        .collect();
    // Answers per (variant, scene, target): the graph object chosen.
    let mut answers: BTreeMap<(Variant, usize, usize), Option<u32>> = BTreeMap::new();
    for (si, (s, (run, graph))) in setups.iter().zip(runs.iter().zip(graphs)).enumerate() {
        let parser = EnglishParser::with_room_words(graph.scene.rooms.iter().map(|r| &r.label));
        let index_err = |e: opg_core::query::QueryError| EvalError::Simulation {
            scene: run.name.clone(),
            message: format!("E2: {e}"),
        };
        let index = QueryIndex::new(&graph.scene, &encoder).map_err(index_err)?;
        for &v in variants {
            let ablated = match v.graph_ablation() {
                Some(what) => Some(
                    QueryIndex::new(
                        std::sync::Arc::new(ablated_scene(&graph.scene, what)),
                        &encoder,
                    )
                    .map_err(index_err)?,
                ),
                None => None,
            };
            for (ti, t) in s.targets.iter().enumerate() {
                let opts = v.query_options();
                let a = match &ablated {
                    Some(ix) => ix.query_text(&parser, &t.2, &opts),
                    None => index.query_text(&parser, &t.2, &opts),
                }
                .ok()
                .and_then(|a| a.best().map(|m| m.object.0));
                answers.insert((v, si, ti), a);
            }
        }
    }
    // The navigator's goal node: the closest node that sees the object and can be servoed to
    // (`PreparedGraph::object_goal`).
    let goal_of = |si: usize, obj: u32| setups[si].nav.prepared().object_goal(ObjectId(obj));
    let mut keys: BTreeSet<DriveKey> = BTreeSet::new();
    for (&(v, si, ti), a) in &answers {
        let Some(obj) = a.filter(|&o| goal_of(si, o).is_some()) else {
            continue;
        };
        for k in 0..starts[si][ti].len() {
            keys.insert((si, ti, k, obj, v.weighting()));
        }
    }
    let keys: Vec<DriveKey> = keys.into_iter().collect();
    let drives: Vec<Result<Option<Drove>, EvalError>> = keys
        .par_iter()
        .map(|&(si, ti, k, obj, weighting)| {
            let s = &setups[si];
            let st = starts[si][ti][k];
            let err = |e: NavError| EvalError::Simulation {
                scene: runs[si].name.clone(),
                message: format!("E2: {e}"),
            };
            let Some(goal) = goal_of(si, obj) else {
                return Ok(None);
            };
            let mut nav_cfg = cfg.nav.clone();
            nav_cfg.navigator.executor.servo.weighting = weighting;
            let goal = Goal::Node(goal);
            let route = match drive_to_goal(&s.world, &s.nav, goal, st.pose, &nav_cfg, st.seed) {
                Ok(o) => o,
                Err(NavError::Navigator(NavigatorError::GoalNotServoable { .. })) => {
                    return Ok(None);
                }
                Err(e) => return Err(err(e)),
            };
            let approach = match (&cfg.approach, route.reached, route.path.last()) {
                (Some(acfg), true, Some(&end)) => {
                    let object = graphs[si]
                        .scene
                        .objects
                        .get(obj as usize)
                        .map(target_of)
                        .ok_or_else(|| EvalError::Simulation {
                            scene: runs[si].name.clone(),
                            message: format!("E2: the answer {obj} is not a graph object"),
                        })?;
                    Some(
                        approach_object(
                            &s.world,
                            end,
                            &object,
                            acfg,
                            &nav_cfg.robot,
                            mix_seed(st.seed, 0xA9),
                        )
                        .map_err(err)?,
                    )
                }
                _ => None,
            };
            Ok(Some(Drove { route, approach }))
        })
        .collect();
    let mut outcome: BTreeMap<DriveKey, Option<Drove>> = BTreeMap::new();
    for (k, d) in keys.into_iter().zip(drives) {
        outcome.insert(k, d?);
    }
    let mut out = ObjectNavRuns::default();
    for (si, (s, run)) in setups.iter().zip(runs).enumerate() {
        let to_map = |p: [f64; 2]| match &alignments[si] {
            Some(a) => {
                let m = a.to_odom(&Pose2::new(p[0], p[1], 0.0));
                [m.x_m, m.y_m]
            }
            None => p,
        };
        out.targets.insert(
            run.name.clone(),
            s.targets
                .iter()
                .map(|t| (t.0, to_map(centre_xy(&run.scene, t.0))))
                .collect(),
        );
        out.goal_distance_m.insert(
            run.name.clone(),
            s.targets
                .iter()
                .map(|t| {
                    let c = centre_xy(&run.scene, t.0);
                    goal_of(si, t.1)
                        .and_then(|g| s.nav.true_position(g))
                        .map_or(f64::INFINITY, |p| (p[0] - c[0]).hypot(p[1] - c[1]))
                })
                .collect(),
        );
        for &v in variants {
            let mut eps = Vec::new();
            for (ti, t) in s.targets.iter().enumerate() {
                let c = centre_xy(&run.scene, t.0);
                let answer = answers[&(v, si, ti)];
                let goal = answer.and_then(|o| goal_of(si, o));
                for (k, st) in starts[si][ti].iter().enumerate() {
                    let drove = match answer.filter(|_| goal.is_some()) {
                        Some(o) => outcome[&(si, ti, k, o, v.weighting())].as_ref(),
                        None => None,
                    };
                    let end = match (answer, goal, drove.map(|d| &d.route)) {
                        (None, ..) => EpisodeEnd::NoMatch,
                        (_, None, _) => EpisodeEnd::NoGoal,
                        (.., None) => EpisodeEnd::GoalNotServoable,
                        (.., Some(o)) => match o.stop {
                            NavStop::Arrived => EpisodeEnd::Arrived,
                            NavStop::NotLocalised { .. } => EpisodeEnd::NotLocalised,
                            NavStop::NoRoute { .. } => EpisodeEnd::NoRoute,
                            NavStop::Timeout { .. } | NavStop::RelocalisationLimit { .. } => {
                                EpisodeEnd::NotArrived
                            }
                        },
                    };
                    // Only episodes that drove have a drive to report.
                    let driven = drove
                        .map(|d| &d.route)
                        .filter(|_| matches!(end, EpisodeEnd::Arrived | EpisodeEnd::NotArrived));
                    let approach = drove.and_then(|d| d.approach.as_ref());
                    let dist = |p: Option<&Pose2>| {
                        let p = p.map_or([st.pose.x_m, st.pose.y_m], |p| [p.x_m, p.y_m]);
                        (p[0] - c[0]).hypot(p[1] - c[1])
                    };
                    let at_node_m = dist(driven.and_then(|o| o.path.last()));
                    let final_distance_m = match approach {
                        Some(a) => dist(a.path.last()),
                        None => at_node_m,
                    };
                    let l = st.shortest_m;
                    let node_m = driven.map_or(0.0, |o| o.driven_length_m);
                    let driven_m = node_m + approach.map_or(0.0, |a| a.driven_length_m);
                    let arrived = end == EpisodeEnd::Arrived;
                    let success_at_node = arrived && at_node_m <= SUCCESS_RADIUS_M;
                    let success = arrived
                        && approach.is_none_or(|a| a.end.stopped())
                        && final_distance_m <= SUCCESS_RADIUS_M;
                    let spl_of = |ok: bool, p: f64| if ok { l / p.max(l) } else { 0.0 };
                    let spl = spl_of(success, driven_m);
                    let spl_at_node = spl_of(success_at_node, node_m);
                    let (transitions, transition_successes) = driven.map_or((0, 0), |o| {
                        (
                            o.transitions.len(),
                            o.transitions.iter().filter(|t| t.success()).count(),
                        )
                    });
                    if v == Variant::Full
                        && let Some(o) = driven
                    {
                        let mut path: Vec<[f64; 2]> =
                            o.path.iter().map(|p| to_map([p.x_m, p.y_m])).collect();
                        if let Some(a) = approach {
                            path.extend(a.path.iter().map(|p| to_map([p.x_m, p.y_m])));
                        }
                        out.paths
                            .entry(run.name.clone())
                            .or_default()
                            .push((path, success));
                    }
                    eps.push(Episode {
                        target: t.0,
                        query: t.2.clone(),
                        start_xy_m: [st.pose.x_m, st.pose.y_m],
                        start_yaw_rad: st.pose.yaw_rad,
                        seed: st.seed,
                        shortest_m: l,
                        answer,
                        answer_correct: answer == Some(t.1),
                        start_node: drove.and_then(|d| match d.route.stop {
                            NavStop::NoRoute { from, .. } => Some(from),
                            _ => d.route.route.first().copied(),
                        }),
                        goal_node: goal,
                        end,
                        approach: approach.map(|a| a.end),
                        success,
                        success_at_node,
                        spl_at_node,
                        spl,
                        driven_m,
                        final_distance_m,
                        transitions,
                        transition_successes,
                    });
                }
            }
            out.episodes
                .entry(v)
                .or_default()
                .insert(run.name.clone(), eps);
        }
    }
    Ok(out)
}

/// The figures of a list of episodes.
pub fn score(episodes: &[Episode]) -> ObjectNavScore {
    let n = episodes.len();
    let transitions: usize = episodes.iter().map(|e| e.transitions).sum();
    let ok: usize = episodes.iter().map(|e| e.transition_successes).sum();
    let frac = |k: usize, of: usize| {
        if of == 0 {
            f64::NAN
        } else {
            k as f64 / of as f64
        }
    };
    ObjectNavScore {
        spl: if n == 0 {
            f64::NAN
        } else {
            episodes.iter().map(|e| e.spl).sum::<f64>() / n as f64
        },
        success: frac(episodes.iter().filter(|e| e.success).count(), n),
        spl_at_node: if n == 0 {
            f64::NAN
        } else {
            episodes.iter().map(|e| e.spl_at_node).sum::<f64>() / n as f64
        },
        success_at_node: frac(episodes.iter().filter(|e| e.success_at_node).count(), n),
        episodes: n,
        spl_by_target: {
            let mut order: Vec<u32> = Vec::new();
            let mut sums: BTreeMap<u32, (f64, usize)> = BTreeMap::new();
            for e in episodes {
                if !order.contains(&e.target) {
                    order.push(e.target);
                }
                let s = sums.entry(e.target).or_default();
                s.0 += e.spl;
                s.1 += 1;
            }
            order.iter().map(|t| sums[t].0 / sums[t].1 as f64).collect()
        },
        nsr: frac(ok, transitions),
        transitions,
        wrong_object: episodes
            .iter()
            .filter(|e| e.answer.is_some() && !e.answer_correct)
            .count(),
        arrived_far: episodes
            .iter()
            .filter(|e| e.end == EpisodeEnd::Arrived && !e.success)
            .count(),
        not_arrived: episodes
            .iter()
            .filter(|e| e.end == EpisodeEnd::NotArrived)
            .count(),
        not_started: episodes
            .iter()
            .filter(|e| !matches!(e.end, EpisodeEnd::Arrived | EpisodeEnd::NotArrived))
            .count(),
        approach_ends: episodes.iter().fold(BTreeMap::new(), |mut m, e| {
            if let Some(a) = e.approach {
                let key = serde_json::to_value(a)
                    .ok()
                    .and_then(|v| v.as_str().map(String::from))
                    .unwrap_or_default();
                let c: &mut [usize; 2] = m.entry(key).or_default();
                c[0] += 1;
                c[1] += usize::from(!e.success);
            }
            m
        }),
        failure_stages: stage_counts(episodes.iter()),
        null_reasons: {
            let mut r = crate::figure::NullReasons::new();
            if n == 0 {
                for k in ["spl", "success", "spl_at_node", "success_at_node"] {
                    r.insert(
                        k.to_owned(),
                        "no episode: no target with a unique phrase was drawn in this scene".into(),
                    );
                }
            }
            if transitions == 0 {
                r.insert(
                    "nsr".to_owned(),
                    "no transition: no episode drove a graph edge".into(),
                );
            }
            r
        },
    }
}

/// Failed episodes per stage, every stage present (0 when none failed there).
fn stage_counts<'a>(episodes: impl Iterator<Item = &'a Episode>) -> BTreeMap<String, usize> {
    let mut m: BTreeMap<String, usize> = FAILURE_STAGES
        .iter()
        .map(|s| ((*s).to_owned(), 0))
        .collect();
    for e in episodes {
        if let Some(stage) = failure_stage(e) {
            *m.entry(stage.to_owned()).or_default() += 1;
        }
    }
    m
}

/// Mean of `f` over scenes with a finite figure (`NaN` when none).
pub(crate) fn mean_over<'a>(
    scores: impl Iterator<Item = &'a ObjectNavScore>,
    f: impl Fn(&ObjectNavScore) -> f64,
) -> f64 {
    let v: Vec<f64> = scores.map(f).filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// E2's report from the full system's episodes.
pub fn e2_report(runs: &ObjectNavRuns) -> E2Report {
    let per_scene: BTreeMap<String, ObjectNavScore> = runs
        .episodes
        .get(&Variant::Full)
        .map(|m| m.iter().map(|(k, v)| (k.clone(), score(v))).collect())
        .unwrap_or_default();
    let goals: Vec<f64> = runs.goal_distance_m.values().flatten().copied().collect();
    E2Report {
        spl: mean_over(per_scene.values(), |s| s.spl),
        success: mean_over(per_scene.values(), |s| s.success),
        spl_at_node: mean_over(per_scene.values(), |s| s.spl_at_node),
        success_at_node: mean_over(per_scene.values(), |s| s.success_at_node),
        episodes: per_scene.values().map(|s| s.episodes).sum(),
        goals_within_radius: if goals.is_empty() {
            f64::NAN
        } else {
            goals.iter().filter(|d| **d <= SUCCESS_RADIUS_M).count() as f64 / goals.len() as f64
        },
        covers: crate::figure::Covered::over(
            per_scene.values().map(|s| crate::figure::finite(s.spl)),
        ),
        failure_stages: stage_counts(
            runs.episodes
                .get(&Variant::Full)
                .into_iter()
                .flat_map(|m| m.values().flatten()),
        ),
        per_scene,
        over_dds: None,
    }
}

/// The file of a scene's E2 picture: `e2_<scene>.png`, the scene's name with every character
/// that is not a letter or digit replaced by `_`.
pub fn map_file(scene: &str) -> String {
    let slug: String = scene
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    format!("e2_{slug}.png")
}

/// Writes one picture per scene into `dir` ([`map_file`]): the graph with the full system's
/// driven paths (green: success, red: failure; true poses in the map frame) and the targets.
///
/// # Errors
/// A picture that cannot be written, named by its path.
pub fn write_maps(
    nav: &ObjectNavRuns,
    graphs: &[ObjectPathGraph],
    runs: &[SceneRun],
    dir: &std::path::Path,
) -> Result<(), EvalError> {
    use opg_viz::graph::{GraphRenderOptions, graph_canvas};
    use opg_viz::{LegendEntry, Rgb, Style, Swatch};
    const OK: Rgb = Rgb(44, 160, 44);
    const FAIL: Rgb = Rgb(214, 39, 40);
    const TARGET: Rgb = Rgb(255, 127, 14);
    std::fs::create_dir_all(dir).map_err(|source| EvalError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    for (run, graph) in runs.iter().zip(graphs) {
        let opts = GraphRenderOptions {
            labels: false,
            title: Some(format!("E2 object navigation — {}", run.name)),
            ..GraphRenderOptions::default()
        };
        let (mut canvas, mut legend) = graph_canvas(graph, &opts);
        for (path, success) in nav.paths.get(&run.name).into_iter().flatten() {
            let color = if *success { OK } else { FAIL };
            canvas.polyline(path, &Style::stroke(color, 1.6).with_opacity(0.7));
        }
        for (_, c) in nav.targets.get(&run.name).into_iter().flatten() {
            canvas.circle(*c, 7.0, &Style::fill(TARGET).with_stroke(Rgb(0, 0, 0), 1.5));
        }
        for (color, label) in [(OK, "driven path, success"), (FAIL, "driven path, failure")] {
            legend.push(LegendEntry {
                swatch: Swatch::Line {
                    color,
                    width_px: 3.0,
                },
                label: label.into(),
            });
        }
        legend.push(LegendEntry {
            swatch: Swatch::Area {
                fill: TARGET,
                stroke: Rgb(0, 0, 0),
            },
            label: "target object (true centre)".into(),
        });
        canvas.set_legend(legend);
        let path = dir.join(map_file(&run.name));
        opg_viz::write_picture(&canvas.finish(), &path).map_err(|e| EvalError::Io {
            path: path.display().to_string(),
            source: std::io::Error::other(e.to_string()),
        })?;
    }
    Ok(())
}

/// The E2 table of the text report.
pub fn e2_text(r: &E2Report) -> String {
    let mut s = String::from(
        "\nE2 object navigation (5 targets × 10 starts per scene; query → localise → route → servo →\n final approach; success: stopped within 1.0 m of the target's true centre; SPL = mean\n S·l/max(p,l); at node: had it stopped at the goal node, the paper's behaviour; failures:\n wrong object answered / stopped > 1.0 m / not arrived / never started)\n",
    );
    s.push_str(&format!(
        "{:<24} {:>8} {:>7} {:>6} {:>9} {:>8} {:>6} {:>15}\n",
        "scene", "episodes", "success", "SPL", "succ@node", "SPL@node", "NSR", "wrong/far/na/ns"
    ));
    // A scene without episodes or transitions has no figure: `null` in report.json, `—` here.
    let g = |v: f64| crate::figure::f3(crate::figure::finite(v));
    for (name, e) in &r.per_scene {
        s.push_str(&format!(
            "{name:<24} {:>8} {:>7} {:>6} {:>9} {:>8} {:>6} {:>15}\n",
            e.episodes,
            g(e.success),
            g(e.spl),
            g(e.success_at_node),
            g(e.spl_at_node),
            g(e.nsr),
            format!(
                "{}/{}/{}/{}",
                e.wrong_object, e.arrived_far, e.not_arrived, e.not_started
            ),
        ));
    }
    s.push_str(&format!(
        "{:<24} {:>8} {:>7} {:>6} {:>9} {:>8}\n",
        "mean",
        r.episodes,
        g(r.success),
        g(r.spl),
        g(r.success_at_node),
        g(r.spl_at_node)
    ));
    s.push_str(&format!(
        "  targets whose goal node is within 1.0 m of them: {:.3}\n  paper: SPL 0.408 avg (HOV-SG 0.37)\n",
        r.goals_within_radius
    ));
    if r.covers.scenes != r.covers.of {
        s.push_str(&format!(
            "  the means cover {} (a scene without episodes has no SPL)\n",
            r.covers.coverage_note()
        ));
    }
    let failed: usize = r.failure_stages.values().sum();
    s.push_str(&format!(
        "  failed episodes by first failing stage ({failed} in all): {}\n",
        FAILURE_STAGES
            .iter()
            .map(|k| format!("{k} {}", r.failure_stages.get(*k).copied().unwrap_or(0)))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    if let Some(c) = &r.over_dds {
        s.push_str(&super::e2_loops::text(c));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn open_grid(w: usize, h: usize) -> FreeGrid {
        FreeGrid {
            origin_x_m: 0.0,
            origin_y_m: 0.0,
            resolution_m: 0.1,
            width: w,
            height: h,
            free: vec![true; w * h],
        }
    }

    #[test]
    fn distance_field_is_zero_inside_the_radius_and_grows_outside() {
        let g = open_grid(50, 10);
        let d = distance_field(&g, [0.5, 0.5], 0.3);
        assert_eq!(d[5 * 50 + 5], 0.0);
        // The cell 20 columns on: its centre is 2.05 m from the goal, 1.75 m beyond the radius;
        // the field measures from the disc's cells (the last one's centre 0.25 m out), so it
        // says 1.8 m: within one cell (0.1 m) of the truth, and never below it.
        let far = d[5 * 50 + 25];
        assert!(far >= 1.75 && far - 1.75 <= 0.1 + 1e-9, "{far}");
    }

    #[test]
    fn distance_field_goes_around_walls_and_leaves_unreachable_cells_infinite() {
        let mut g = open_grid(30, 30);
        // A wall at column 15, open only at the top row; the right of it is reached around it.
        for r in 0..29 {
            g.free[r * 30 + 15] = false;
        }
        let d = distance_field(&g, [0.5, 0.5], 0.2);
        let straight = 2.0; // (0.5,0.5) → (2.5,0.5) if there were no wall
        assert!(d[5 * 30 + 25] > straight + 3.0, "{}", d[5 * 30 + 25]);
        // Close the gap: unreachable.
        g.free[29 * 30 + 15] = false;
        let d = distance_field(&g, [0.5, 0.5], 0.2);
        assert!(d[5 * 30 + 25].is_infinite());
    }

    #[test]
    fn spl_score_counts_failures_as_zero_and_breaks_them_down() {
        let ep = |success: bool, end: EpisodeEnd, spl: f64| Episode {
            target: 1,
            query: "q".into(),
            start_xy_m: [0.0; 2],
            start_yaw_rad: 0.0,
            seed: 0,
            shortest_m: 2.0,
            answer: Some(1),
            answer_correct: end != EpisodeEnd::NoGoal,
            start_node: None,
            goal_node: None,
            end,
            approach: None,
            success,
            success_at_node: false,
            spl_at_node: 0.0,
            spl,
            driven_m: 3.0,
            final_distance_m: 0.5,
            transitions: 4,
            transition_successes: 3,
        };
        let s = score(&[
            ep(true, EpisodeEnd::Arrived, 2.0 / 3.0),
            ep(false, EpisodeEnd::Arrived, 0.0),
            ep(false, EpisodeEnd::NotArrived, 0.0),
            ep(false, EpisodeEnd::NotLocalised, 0.0),
        ]);
        assert_eq!(s.episodes, 4);
        assert!((s.spl - 2.0 / 12.0).abs() < 1e-12);
        assert_eq!(s.success, 0.25);
        assert_eq!((s.arrived_far, s.not_arrived, s.not_started), (1, 1, 1));
        assert_eq!(s.nsr, 0.75);
        assert!(s.null_reasons.is_empty(), "{:?}", s.null_reasons);
        // No episode: the figures are null with their reasons, not 0 (issue 18, item 4).
        let none = score(&[]);
        assert!(none.spl.is_nan() && none.nsr.is_nan());
        assert!(none.null_reasons["spl"].contains("no episode"));
        assert!(none.null_reasons["nsr"].contains("no transition"));
        let json = serde_json::to_value(&none).unwrap();
        assert!(json["spl"].is_null() && json["null_reasons"]["success"].is_string());
        // Each failure at its first failing stage; the stages sum to the failures.
        let stage = |k: &str| s.failure_stages[k];
        assert_eq!(
            (
                stage("stopped_too_far"),
                stage("lost_on_edge"),
                stage("not_localised")
            ),
            (1, 1, 1)
        );
        assert_eq!(s.failure_stages.values().sum::<usize>(), 3);
        let mut wrong = ep(false, EpisodeEnd::Arrived, 0.0);
        wrong.answer_correct = false;
        assert_eq!(failure_stage(&wrong), Some("wrong_object"));
        let mut none = ep(false, EpisodeEnd::NoMatch, 0.0);
        none.answer = None;
        none.answer_correct = false;
        assert_eq!(failure_stage(&none), Some("no_match"));
        assert_eq!(
            failure_stage(&ep(false, EpisodeEnd::NoRoute, 0.0)),
            Some("no_route")
        );
        assert_eq!(failure_stage(&ep(true, EpisodeEnd::Arrived, 1.0)), None);
    }

    #[test]
    fn variants_switch_the_right_levels() {
        assert!(!Variant::WithoutRoom.query_options().use_room);
        assert!(!Variant::WithoutSupporter.query_options().use_supporter);
        assert!(!Variant::WithoutRelation.query_options().use_relation);
        assert!(!Variant::WithoutWeighting.weighting());
        assert_eq!(
            Variant::WithoutWeighting.query_options(),
            QueryOptions::default()
        );
        assert!(Variant::Full.weighting());
    }
}
