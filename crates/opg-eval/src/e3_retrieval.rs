//! E3, node retrieval (evaluation.md E3; the paper's node-retrieval experiment, §III-D.2).
//!
//! Per scene, on the graph `opg build` makes from the scene's recording:
//! - **query**: a node drawn uniformly, a position within 0.5 m of it (uniform over the disc,
//!   map frame), a uniformly random heading; carried into the true world
//!   ([`opg_sim::frames::FrameAlignment`]) and redrawn while the robot could not stand there (a
//!   cell of the truth free grid at 0.2 m clearance) or no node is in line of sight of it.
//! - **observation**: the panoramic detections the sensor model makes from the true pose in the
//!   standard condition (σ_bearing 1.5°, 10 % misses, 3 % label confusion, false detections),
//!   each query with its own seed.
//! - **truth**: the nearest node in line of sight of the query position on the map's occupancy
//!   grid ([`opg_core::route::nearest_node`], the node a robot standing there should be told).
//! - **retrieval**: [`opg_retrieve::GraphLocalizer`] (default descriptors) over the graph's node
//!   snapshots, top 5, re-ranked by geometric verification (`opg_retrieve::verify`; what
//!   `opg localize` does). R@k = queries whose truth is among the first k. An observation with no
//!   detection at all counts as a miss at every k. The same observations ranked by descriptor
//!   alone (the paper's `v* = argmax cos`) are reported beside, as `descriptor_only`.
//! - **structure channel** (`opg_retrieve::structure`): with each observation the robot makes a
//!   panoramic scan of the walls from the same pose ([`opg_sim::sensors::structure_scan`],
//!   [`SCAN_RAYS`] rays, the condition's structure depth noise, its own seed), and the headline
//!   figures use the joint objects + walls descriptor, every node indexed by the walls around
//!   it on the map's occupancy grid. The same observations without the scan (objects alone,
//!   what E3 reported before the channel) are reported beside as `without_structure` and
//!   `descriptor_only_without_structure`, and `by_truth_objects` splits R@1/R@5 by how many
//!   objects the truth node's snapshot holds (`0`, `1-3`, `4+`), pooled over scenes.
//! - **heading error**: `|wrap(ψ̂ − ψ)|` of the best shift's heading ψ̂ against the query's
//!   map-frame heading ψ, over the queries whose first node is the truth.
//!
//! A sweep over bearing noise and miss rate (the other noise sources at their standard values)
//! runs the same protocol with fewer queries per scene.
//!
//! A scene with no query (its graph has no node, or no standable position in sight of a node
//! could be drawn) reports `null` recalls with the reason in its `null_reasons` and is left out
//! of the means; `covers` says how many scenes each mean covers. A heading error is `null` where
//! no first match is correct.

use super::{EvalError, SceneRun};
use crate::figure::{Covered, NullReasons, f3, mean_of, note, ratio};
use crate::graphs::name_seed;
use opg_core::geometry::{Pose2, wrap_angle};
use opg_core::graph::ObjectPathGraph;
use opg_core::route::nearest_node;
use opg_retrieve::{GraphLocalizer, StructureRay, StructureScan};
use opg_sim::frames::FrameAlignment;
use opg_sim::record::SensedWorld;
use opg_sim::robot::sense;
use opg_sim::sensors::{DetectionConfig, StructureConfig, structure_scan};
use opg_sim::trajectory::FreeGrid;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::f64::consts::PI;

/// Rays of the query's panoramic structure scan (1°: a 2D scanner's resolution).
pub const SCAN_RAYS: usize = 360;
/// Queries per scene in the standard condition.
pub const QUERIES_PER_SCENE: usize = 200;
/// Queries per scene at each sweep point.
pub const SWEEP_QUERIES_PER_SCENE: usize = 60;
/// Largest distance of a query from its node (m), evaluation.md.
pub const MAX_OFFSET_M: f64 = 0.5;
/// The robot's clearance for a query position to count as standable (m).
const ROBOT_RADIUS_M: f64 = 0.2;
/// Draws per query before the scene is declared unusable.
const MAX_DRAWS: usize = 50;
/// Bearing noise values of the sweep (degrees), at the standard miss rate.
pub const SWEEP_BEARING_SIGMA_DEG: &[f64] = &[0.0, 1.5, 5.0, 10.0];
/// Miss rates of the sweep, at the standard bearing noise.
pub const SWEEP_MISS_PROBABILITY: &[f64] = &[0.0, 0.1, 0.3, 0.5];

/// Recall at 1, 3 and 5 (`null` without a query).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Recalls {
    /// Recall@1.
    pub r1: Option<f64>,
    /// Recall@3.
    pub r3: Option<f64>,
    /// Recall@5.
    pub r5: Option<f64>,
}

impl Recalls {
    /// The report keys of [`Recalls::values`].
    const KEYS: [&'static str; 3] = ["r1", "r3", "r5"];

    /// R@1, R@3 and R@5.
    fn values(&self) -> [Option<f64>; 3] {
        [self.r1, self.r3, self.r5]
    }
}

/// One of a scene's [`Recalls`].
type RecallsOf = fn(&RetrievalScore) -> &Recalls;

/// The comparisons reported beside E3's recalls, by their report key (`<key>.r1` …): each a
/// [`Recalls`] of [`RetrievalScore`] and of [`RetrievalReport`].
const COMPARISONS: [(&str, RecallsOf); 4] = [
    ("descriptor_only", |s| &s.descriptor_only),
    ("without_structure", |s| &s.without_structure),
    ("without_scan_match", |s| &s.without_scan_match),
    ("descriptor_only_without_structure", |s| {
        &s.descriptor_only_without_structure
    }),
];

/// E3 figures of one scene; `null` where the scene has no data for one (`null_reasons`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RetrievalScore {
    /// Recall@1.
    pub r1: Option<f64>,
    /// Recall@3.
    pub r3: Option<f64>,
    /// Recall@5.
    pub r5: Option<f64>,
    /// Queries.
    pub queries: usize,
    /// Median heading error of the correct first matches (degrees).
    pub heading_error_deg_median: Option<f64>,
    /// Mean heading error of the correct first matches (degrees).
    pub heading_error_deg_mean: Option<f64>,
    /// Mean detections per observation.
    pub mean_detections: Option<f64>,
    /// Nodes in the graph.
    pub nodes: usize,
    /// Nodes with a snapshot (retrievable).
    pub nodes_indexed: usize,
    /// The same queries ranked by descriptor alone (no verification).
    pub descriptor_only: Recalls,
    /// The same queries without the structure channel (objects alone, verified).
    pub without_structure: Recalls,
    /// The same queries with the structure channel but without structure verification
    /// (`opg_retrieve::scan_match`): the joint descriptor ranks, object verification places.
    pub without_scan_match: Recalls,
    /// The same queries by the object descriptor alone (no structure, no verification).
    pub descriptor_only_without_structure: Recalls,
    /// Nodes retrievable without the structure channel (those with objects in sight).
    pub nodes_indexed_without_structure: usize,
    /// Why each `null` figure is `null` (figure → reason).
    #[serde(skip_serializing_if = "NullReasons::is_empty")]
    pub null_reasons: NullReasons,
}

/// One point of the noise sweep (pooled over scenes).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SweepPoint {
    /// Bearing noise σ (degrees).
    pub bearing_sigma_deg: f64,
    /// Probability that a visible object is not detected.
    pub miss_probability: f64,
    /// Recall@1 (`null` without a query).
    pub r1: Option<f64>,
    /// Recall@3.
    pub r3: Option<f64>,
    /// Recall@5.
    pub r5: Option<f64>,
    /// Queries.
    pub queries: usize,
    /// The same queries ranked by descriptor alone.
    pub descriptor_only: Recalls,
    /// The same queries without the structure channel (objects alone, verified).
    pub without_structure: Recalls,
}

/// R@1 and R@5 of the queries whose truth node's snapshot holds a given number of objects,
/// pooled over scenes, with and without the structure channel.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ObjectCountRecalls {
    /// Queries in the bucket.
    pub queries: usize,
    /// Recall@1 with the structure channel (verified).
    pub r1: Option<f64>,
    /// Recall@5 with the structure channel.
    pub r5: Option<f64>,
    /// Recall@1 with the structure channel but without structure verification.
    pub r1_without_scan_match: Option<f64>,
    /// Recall@1 without it.
    pub r1_without_structure: Option<f64>,
    /// Recall@5 without it.
    pub r5_without_structure: Option<f64>,
}

/// E3 (`report.json` key `E3`): means over the scenes with queries, per scene, and the sweep.
#[derive(Clone, Debug, Serialize)]
pub struct RetrievalReport {
    /// Recall@1, mean over scenes.
    pub r1: Option<f64>,
    /// Recall@3, mean over scenes.
    pub r3: Option<f64>,
    /// Recall@5, mean over scenes.
    pub r5: Option<f64>,
    /// Queries, all scenes.
    pub queries: usize,
    /// Median heading error of the correct first matches, all scenes (degrees).
    pub heading_error_deg_median: Option<f64>,
    /// The same queries ranked by descriptor alone, mean over scenes.
    pub descriptor_only: Recalls,
    /// The same queries without the structure channel (objects alone, verified), mean over
    /// scenes.
    pub without_structure: Recalls,
    /// The same queries without structure verification (joint descriptor, object
    /// verification), mean over scenes.
    pub without_scan_match: Recalls,
    /// The same queries by the object descriptor alone, mean over scenes.
    pub descriptor_only_without_structure: Recalls,
    /// R@1/R@5 by the truth node's object count (`0`, `1-3`, `4+`), pooled over scenes.
    pub by_truth_objects: BTreeMap<String, ObjectCountRecalls>,
    /// How many scenes each mean covers (`r1`, `r3`, `r5`, `descriptor_only.r1`, …).
    pub covers: BTreeMap<String, Covered>,
    /// Per scene.
    pub per_scene: BTreeMap<String, RetrievalScore>,
    /// Bearing-noise and miss-rate sweep.
    pub sweep: Vec<SweepPoint>,
    /// The structure channel's weight `w` swept on the sweep's queries at the report's
    /// condition (verified R@1/R@5, pooled over scenes): the measurement behind
    /// `opg_retrieve::StructureConfig::weight`'s default.
    pub structure_weight_sweep: Vec<WeightPoint>,
}

/// One point of the structure-weight sweep.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WeightPoint {
    /// The structure channel's share `w` of the joint score.
    pub weight: f64,
    /// Recall@1 (verified), pooled.
    pub r1: Option<f64>,
    /// Recall@5 (verified), pooled.
    pub r5: Option<f64>,
    /// Queries.
    pub queries: usize,
}

/// Structure weights of [`WeightPoint`]s.
pub const SWEEP_STRUCTURE_WEIGHTS: &[f64] = &[0.25, 0.5, 0.75];

/// One query's outcome.
#[derive(Clone, Copy, Debug)]
struct Outcome {
    /// Rank of the truth among the results (0 = first), if within the top 5.
    rank: Option<usize>,
    /// The same by descriptor alone.
    rank_descriptor: Option<usize>,
    /// The same without the structure channel.
    rank_without: Option<usize>,
    /// The same without structure verification.
    rank_without_scan: Option<usize>,
    /// The same by the object descriptor alone.
    rank_descriptor_without: Option<usize>,
    /// Objects in the truth node's snapshot.
    truth_objects: usize,
    /// Heading error of the first result when it is the truth (rad).
    heading_error_rad: Option<f64>,
    detections: usize,
}

/// A drawn query: the true world pose, its map-frame heading, the truth node.
#[derive(Clone, Copy, Debug)]
struct Query {
    world: Pose2,
    map_yaw_rad: f64,
    truth: opg_core::NavNodeId,
}

/// A stable 64-bit mix (splitmix64 of `a` xor a rotated `b`).
fn mix(a: u64, b: u64) -> u64 {
    let mut z = a ^ b.rotate_left(29) ^ 0x9e37_79b9_7f4a_7c15;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Draws `n` queries on `graph` (see the module docs). No query at all, with the reason, when
/// the graph has no node or the first query finds no position after [`MAX_DRAWS`] draws (the
/// scene's figures are then `null`); a later query that finds none is an error.
fn draw_queries(
    run: &SceneRun,
    graph: &ObjectPathGraph,
    alignment: &FrameAlignment,
    free: &FreeGrid,
    n: usize,
    seed: u64,
) -> Result<(Vec<Query>, Option<String>), EvalError> {
    let nodes = &graph.path.nodes;
    let fail = |message: String| EvalError::Simulation {
        scene: run.name.clone(),
        message,
    };
    if nodes.is_empty() {
        return Ok((Vec::new(), Some("the graph has no nodes".into())));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let standable = |p: [f64; 2]| free.cell_of(p).is_some_and(|(c, r)| free.is_free(c, r));
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let mut drawn = None;
        for _ in 0..MAX_DRAWS {
            let node = &nodes[rng.random_range(0..nodes.len())];
            let r = MAX_OFFSET_M * rng.random::<f64>().sqrt();
            let phi = rng.random_range(-PI..PI);
            let yaw = rng.random_range(-PI..PI);
            let p = [
                node.position_xy_m[0] + r * phi.cos(),
                node.position_xy_m[1] + r * phi.sin(),
            ];
            let world = alignment.to_world(&Pose2::new(p[0], p[1], yaw));
            if !standable([world.x_m, world.y_m]) {
                continue;
            }
            let Ok(choice) = nearest_node(&graph.path, &graph.scene.grid, p) else {
                continue;
            };
            if choice.line_of_sight {
                drawn = Some(Query {
                    world,
                    map_yaw_rad: yaw,
                    truth: choice.node,
                });
                break;
            }
        }
        match drawn {
            Some(q) => out.push(q),
            None if i == 0 => {
                return Ok((
                    out,
                    Some(format!(
                        "no standable position in sight of a node after {MAX_DRAWS} draws"
                    )),
                ));
            }
            None => {
                return Err(fail(format!(
                    "E3: query {i}: no standable position in sight of a node after {MAX_DRAWS} draws"
                )));
            }
        }
    }
    Ok((out, None))
}

/// The localisers a query is ranked by: with the structure channel and without, each
/// verified and by descriptor alone, and the structure channel without structure verification.
struct Localizers {
    joint: GraphLocalizer,
    joint_without_scan: GraphLocalizer,
    joint_descriptor: GraphLocalizer,
    objects: GraphLocalizer,
    objects_descriptor: GraphLocalizer,
}

/// Runs `queries` with detection settings `det`: sensing and retrieval in parallel, each query
/// seeded by its index (the outcome does not depend on the thread count). The structure scan
/// has its own stream, so the detections are those E3 drew before the structure channel.
fn run_queries(
    world: &SensedWorld<'_>,
    graph: &ObjectPathGraph,
    localizers: &Localizers,
    structure: &StructureConfig,
    queries: &[Query],
    det: &DetectionConfig,
    seed: u64,
) -> Vec<Outcome> {
    queries
        .par_iter()
        .enumerate()
        .map(|(i, q)| {
            let (obs, scan) = sense_query(world, structure, q, det, mix(seed, i as u64));
            let detections = obs.keypoints.len();
            let rank_of = |l: &GraphLocalizer| {
                l.localize_with_structure(&obs, Some(&scan), 5)
                    .ok()
                    .map(|found| {
                        (
                            found.iter().position(|m| m.node == q.truth),
                            found.first().map(|m| m.heading_rad),
                        )
                    })
            };
            let found = rank_of(&localizers.joint);
            let rank = found.and_then(|f| f.0);
            let rank1 = |l| rank_of(l).and_then(|f| f.0);
            Outcome {
                rank,
                rank_descriptor: rank1(&localizers.joint_descriptor),
                rank_without: rank1(&localizers.objects),
                rank_without_scan: rank1(&localizers.joint_without_scan),
                rank_descriptor_without: rank1(&localizers.objects_descriptor),
                truth_objects: graph
                    .path
                    .nodes
                    .iter()
                    .find(|n| n.id == q.truth)
                    .map_or(0, |n| n.snapshot.len()),
                heading_error_rad: (rank == Some(0))
                    .then(|| found.and_then(|f| f.1))
                    .flatten()
                    .map(|h| wrap_angle(h - q.map_yaw_rad).abs()),
                detections,
            }
        })
        .collect()
}

/// Query `q`'s observation and structure scan, seeded by `seed` (the scan on its own stream).
fn sense_query(
    world: &SensedWorld<'_>,
    structure: &StructureConfig,
    q: &Query,
    det: &DetectionConfig,
    seed: u64,
) -> (opg_core::observation::Observation, StructureScan) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let obs = sense(
        world.scene(),
        world.occluders(),
        world.features(),
        q.world,
        det,
        &mut rng,
    );
    let mut scan_rng = ChaCha8Rng::seed_from_u64(mix(seed, SCAN_SALT));
    let scan = StructureScan {
        rays: structure_scan(world.scene(), q.world, SCAN_RAYS, structure, &mut scan_rng)
            .into_iter()
            .map(|(bearing_rad, range_m)| StructureRay {
                bearing_rad,
                range_m,
            })
            .collect(),
    };
    (obs, scan)
}

/// Salt of the structure scan's random stream (apart from the detections').
const SCAN_SALT: u64 = 0x5354_5255_4354;

fn recall(outcomes: &[Outcome], k: usize) -> Option<f64> {
    recall_by(outcomes, k, |o| o.rank)
}

/// Queries whose truth ranks below `k` / queries; `None` without a query.
fn recall_by(outcomes: &[Outcome], k: usize, rank: fn(&Outcome) -> Option<usize>) -> Option<f64> {
    ratio(
        outcomes
            .iter()
            .filter(|o| rank(o).is_some_and(|r| r < k))
            .count(),
        outcomes.len(),
    )
}

fn recalls_of(outcomes: &[Outcome], rank: fn(&Outcome) -> Option<usize>) -> Recalls {
    let r = |k| recall_by(outcomes, k, rank);
    Recalls {
        r1: r(1),
        r3: r(3),
        r5: r(5),
    }
}

fn recalls_descriptor(outcomes: &[Outcome]) -> Recalls {
    recalls_of(outcomes, |o| o.rank_descriptor)
}

/// [`ObjectCountRecalls`] per bucket of the truth node's object count.
fn by_truth_objects(outcomes: &[Outcome]) -> BTreeMap<String, ObjectCountRecalls> {
    type Within = fn(usize) -> bool;
    let buckets: [(&str, Within); 3] = [
        ("0", |n| n == 0),
        ("1-3", |n| (1..=3).contains(&n)),
        ("4+", |n| n >= 4),
    ];
    buckets
        .iter()
        .map(|(name, within)| {
            let o: Vec<Outcome> = outcomes
                .iter()
                .filter(|o| within(o.truth_objects))
                .copied()
                .collect();
            (
                (*name).to_owned(),
                ObjectCountRecalls {
                    queries: o.len(),
                    r1: recall(&o, 1),
                    r5: recall(&o, 5),
                    r1_without_scan_match: recall_by(&o, 1, |x| x.rank_without_scan),
                    r1_without_structure: recall_by(&o, 1, |x| x.rank_without),
                    r5_without_structure: recall_by(&o, 5, |x| x.rank_without),
                },
            )
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    Some(if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    })
}

fn heading_errors_deg(outcomes: &[Outcome]) -> Vec<f64> {
    outcomes
        .iter()
        .filter_map(|o| o.heading_error_rad.map(f64::to_degrees))
        .collect()
}

/// One scene's prepared pieces: the sensed world, the localisers and the drawn queries.
struct Prepared<'a> {
    world: SensedWorld<'a>,
    localizers: Localizers,
    structure: StructureConfig,
    queries: Vec<Query>,
    /// Why the scene has no query, when it has none.
    no_query: Option<String>,
    sweep_queries: Vec<Query>,
    /// Verified localisers with the structure channel at each of [`SWEEP_STRUCTURE_WEIGHTS`].
    weighted: Vec<GraphLocalizer>,
    seed: u64,
}

fn prepare<'a>(
    run: &'a SceneRun,
    graph: &ObjectPathGraph,
    sensors: &'a opg_sim::sensors::SensorConfig,
    seed: u64,
) -> Result<Prepared<'a>, EvalError> {
    let sim = |message: String| EvalError::Simulation {
        scene: run.name.clone(),
        message,
    };
    // The recording's sensor world: the same seed gives the same instance features the
    // recording (and so the map) was made with.
    let world = SensedWorld::new(&run.scene, sensors, seed).map_err(|e| sim(e.to_string()))?;
    let alignment = FrameAlignment::new(&run.frames)
        .ok_or_else(|| sim("E3: the recording has no truth poses".into()))?;
    let free = FreeGrid::from_scene(&run.scene, ROBOT_RADIUS_M, 0.05);
    let dim = graph.scene.feature_dim as usize;
    let joint = GraphLocalizer::with_defaults_and_structure(graph, dim)
        .map_err(|e| sim(format!("E3: {e}")))?;
    let descriptor = |l: &GraphLocalizer| {
        let mut d = l.clone();
        d.set_verification(None);
        d
    };
    let objects = joint.clone().without_structure();
    let mut joint_without_scan = joint.clone();
    joint_without_scan
        .set_scan_match(None)
        .map_err(|e| sim(format!("E3: {e}")))?;
    let localizers = Localizers {
        joint_without_scan,
        joint_descriptor: descriptor(&joint),
        objects_descriptor: descriptor(&objects),
        joint,
        objects,
    };
    let scene_seed = mix(seed, name_seed(&run.name));
    let (queries, no_query) =
        draw_queries(run, graph, &alignment, &free, QUERIES_PER_SCENE, scene_seed)?;
    let (sweep_queries, _) = draw_queries(
        run,
        graph,
        &alignment,
        &free,
        SWEEP_QUERIES_PER_SCENE,
        mix(scene_seed, 1),
    )?;
    let weighted = SWEEP_STRUCTURE_WEIGHTS
        .iter()
        .map(|&weight| {
            GraphLocalizer::with_defaults(&graph.path, dim)
                .and_then(|l| {
                    l.with_structure(
                        &graph.path,
                        &graph.scene.grid,
                        opg_retrieve::StructureConfig {
                            weight,
                            ..opg_retrieve::StructureConfig::default()
                        },
                    )
                })
                .map_err(|e| sim(format!("E3: {e}")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Prepared {
        weighted,
        world,
        localizers,
        structure: sensors.structure,
        queries,
        no_query,
        sweep_queries,
        seed: scene_seed,
    })
}

/// E3 over every run (with its graph, `graphs[i]` of `runs[i]`), seeded by `seed`.
pub fn evaluate_retrieval(
    runs: &[SceneRun],
    graphs: &[ObjectPathGraph],
    seed: u64,
) -> Result<RetrievalReport, EvalError> {
    // The detector of the runs' condition (they share one); the sweep varies it.
    let base = runs.first().map_or_else(
        || opg_sim::sensors::SensorConfig::default().detection,
        |r| r.sensors.detection.clone(),
    );
    let prepared: Vec<Prepared<'_>> = runs
        .iter()
        .zip(graphs)
        .map(|(run, graph)| prepare(run, graph, &run.sensors, seed))
        .collect::<Result<_, _>>()?;
    let mut per_scene = BTreeMap::new();
    let mut all_errors = Vec::new();
    let mut queries = 0;
    let mut all_outcomes = Vec::new();
    for (run, (p, graph)) in runs.iter().zip(prepared.iter().zip(graphs)) {
        let out = run_queries(
            &p.world,
            graph,
            &p.localizers,
            &p.structure,
            &p.queries,
            &base,
            p.seed,
        );
        all_outcomes.extend(out.iter().copied());
        let errors = heading_errors_deg(&out);
        queries += out.len();
        all_errors.extend(errors.iter().copied());
        let mut null_reasons = NullReasons::new();
        let no_query = p.no_query.as_deref().unwrap_or("no query");
        let mut noted =
            |name: &str, v: Option<f64>, why: &str| note(&mut null_reasons, name, v, why);
        let (r1, r3, r5) = (
            noted("r1", recall(&out, 1), no_query),
            noted("r3", recall(&out, 3), no_query),
            noted("r5", recall(&out, 5), no_query),
        );
        let descriptor_only = recalls_descriptor(&out);
        let without_structure = recalls_of(&out, |o| o.rank_without);
        let without_scan_match = recalls_of(&out, |o| o.rank_without_scan);
        let descriptor_only_without_structure = recalls_of(&out, |o| o.rank_descriptor_without);
        let detections: Vec<f64> = out.iter().map(|o| o.detections as f64).collect();
        let mean_detections = noted("mean_detections", mean_of(&detections), no_query);
        let no_heading = if out.is_empty() {
            no_query
        } else {
            "no first match is the truth"
        };
        let heading_error_deg_mean = noted("heading_error_deg_mean", mean_of(&errors), no_heading);
        let heading_error_deg_median =
            noted("heading_error_deg_median", median(errors), no_heading);
        let mut score = RetrievalScore {
            r1,
            r3,
            r5,
            queries: out.len(),
            heading_error_deg_median,
            heading_error_deg_mean,
            mean_detections,
            nodes: graph.path.nodes.len(),
            nodes_indexed: p.localizers.joint.len(),
            descriptor_only,
            without_structure,
            without_scan_match,
            descriptor_only_without_structure,
            nodes_indexed_without_structure: p.localizers.objects.len(),
            null_reasons,
        };
        for (name, of) in COMPARISONS {
            for (k, v) in Recalls::KEYS.iter().zip(of(&score).values()) {
                note(&mut score.null_reasons, &format!("{name}.{k}"), v, no_query);
            }
        }
        per_scene.insert(run.name.clone(), score);
    }
    let mut points: Vec<(f64, f64)> = SWEEP_BEARING_SIGMA_DEG
        .iter()
        .map(|&s| (s, base.miss_probability))
        .collect();
    for &m in SWEEP_MISS_PROBABILITY {
        let p = (base.bearing_sigma_rad.to_degrees(), m);
        if !points
            .iter()
            .any(|q| (q.0 - p.0).abs() < 1e-9 && (q.1 - p.1).abs() < 1e-9)
        {
            points.push(p);
        }
    }
    let sweep = points
        .into_iter()
        .map(|(sigma_deg, miss)| {
            let det = DetectionConfig {
                bearing_sigma_rad: sigma_deg.to_radians(),
                miss_probability: miss,
                ..base.clone()
            };
            let out: Vec<Outcome> = prepared
                .iter()
                .zip(graphs)
                .flat_map(|(p, graph)| {
                    run_queries(
                        &p.world,
                        graph,
                        &p.localizers,
                        &p.structure,
                        &p.sweep_queries,
                        &det,
                        mix(p.seed, 2),
                    )
                })
                .collect();
            SweepPoint {
                bearing_sigma_deg: sigma_deg,
                miss_probability: miss,
                r1: recall(&out, 1),
                r3: recall(&out, 3),
                r5: recall(&out, 5),
                queries: out.len(),
                descriptor_only: recalls_descriptor(&out),
                without_structure: recalls_of(&out, |o| o.rank_without),
            }
        })
        .collect();
    let structure_weight_sweep = SWEEP_STRUCTURE_WEIGHTS
        .iter()
        .enumerate()
        .map(|(w, &weight)| {
            let ranks: Vec<Option<usize>> = prepared
                .iter()
                .flat_map(|p| {
                    p.sweep_queries
                        .par_iter()
                        .enumerate()
                        .map(|(i, q)| {
                            let (obs, scan) = sense_query(
                                &p.world,
                                &p.structure,
                                q,
                                &base,
                                mix(mix(p.seed, 2), i as u64),
                            );
                            p.weighted[w]
                                .localize_with_structure(&obs, Some(&scan), 5)
                                .ok()
                                .and_then(|f| f.iter().position(|m| m.node == q.truth))
                        })
                        .collect::<Vec<_>>()
                })
                .collect();
            let r = |k| {
                ratio(
                    ranks.iter().filter(|x| x.is_some_and(|r| r < k)).count(),
                    ranks.len(),
                )
            };
            WeightPoint {
                weight,
                r1: r(1),
                r5: r(5),
                queries: ranks.len(),
            }
        })
        .collect();
    type Figure = fn(&RetrievalScore) -> Option<f64>;
    let main: [(&str, Figure); 3] = [("r1", |s| s.r1), ("r3", |s| s.r3), ("r5", |s| s.r5)];
    let mut covers: BTreeMap<String, Covered> = main
        .iter()
        .map(|(k, f)| ((*k).to_owned(), Covered::over(per_scene.values().map(f))))
        .collect();
    for (name, of) in COMPARISONS {
        for (i, k) in Recalls::KEYS.iter().enumerate() {
            let values = per_scene.values().map(|s| of(s).values()[i]);
            covers.insert(format!("{name}.{k}"), Covered::over(values));
        }
    }
    let mean = |k: &str| covers[k].mean;
    let mean_recalls = |name: &str| {
        let [r1, r3, r5] = Recalls::KEYS.map(|k| mean(&format!("{name}.{k}")));
        Recalls { r1, r3, r5 }
    };
    Ok(RetrievalReport {
        r1: mean("r1"),
        r3: mean("r3"),
        r5: mean("r5"),
        queries,
        heading_error_deg_median: median(all_errors),
        descriptor_only: mean_recalls("descriptor_only"),
        without_structure: mean_recalls("without_structure"),
        without_scan_match: mean_recalls("without_scan_match"),
        descriptor_only_without_structure: mean_recalls("descriptor_only_without_structure"),
        by_truth_objects: by_truth_objects(&all_outcomes),
        covers,
        per_scene,
        sweep,
        structure_weight_sweep,
    })
}

/// A figure with `d` decimals, or `—` when it is `null`.
fn fd(v: Option<f64>, d: usize) -> String {
    v.map_or_else(|| "—".to_owned(), |x| format!("{x:.d$}"))
}

/// The E3 tables of the text report.
pub fn retrieval_text(r: &RetrievalReport) -> String {
    let mut s = format!(
        "\nE3 node retrieval (query within {MAX_OFFSET_M} m of a node, random heading, the report's sensor condition;\n truth: nearest node in line of sight; heading error of correct first matches)\n"
    );
    s.push_str(&format!(
        "{:<24} {:>6} {:>6} {:>6} {:>7} {:>6} {:>7} {:>8} {:>8} {:>18}\n",
        "scene",
        "R@1",
        "R@3",
        "R@5",
        "queries",
        "nodes",
        "indexed",
        "det/obs",
        "head°med",
        "descriptor R@1/3/5"
    ));
    let d = |x: &Recalls| format!("{}/{}/{}", f3(x.r1), f3(x.r3), f3(x.r5));
    for (name, x) in &r.per_scene {
        s.push_str(&format!(
            "{name:<24} {:>6} {:>6} {:>6} {:>7} {:>6} {:>7} {:>8} {:>8} {:>18}\n",
            f3(x.r1),
            f3(x.r3),
            f3(x.r5),
            x.queries,
            x.nodes,
            x.nodes_indexed,
            fd(x.mean_detections, 1),
            fd(x.heading_error_deg_median, 2),
            d(&x.descriptor_only)
        ));
        for (figure, why) in &x.null_reasons {
            s.push_str(&format!("{:<24} {figure} is null: {why}\n", ""));
        }
    }
    s.push_str(&format!(
        "{:<24} {:>6} {:>6} {:>6} {:>7} {:>6} {:>7} {:>8} {:>8} {:>18}\n",
        "mean",
        f3(r.r1),
        f3(r.r3),
        f3(r.r5),
        r.queries,
        "",
        "",
        "",
        fd(r.heading_error_deg_median, 2),
        d(&r.descriptor_only)
    ));
    for (figure, c) in &r.covers {
        if c.scenes != c.of {
            s.push_str(&format!(
                "{:<24} the {figure} mean covers {}\n",
                "",
                c.coverage_note()
            ));
        }
    }
    s.push_str(&format!(
        "\nE3 sweep ({SWEEP_QUERIES_PER_SCENE} queries per scene; other noise of the report's condition)\n"
    ));
    s.push_str(&format!(
        "{:>12} {:>6} {:>6} {:>6} {:>6} {:>7} {:>18}\n",
        "σ_bearing°", "miss", "R@1", "R@3", "R@5", "queries", "descriptor R@1/3/5"
    ));
    for p in &r.sweep {
        s.push_str(&format!(
            "{:>12.1} {:>6.2} {:>6} {:>6} {:>6} {:>7} {:>18}\n",
            p.bearing_sigma_deg,
            p.miss_probability,
            f3(p.r1),
            f3(p.r3),
            f3(p.r5),
            p.queries,
            d(&p.descriptor_only)
        ));
    }
    s.push_str(&format!(
        "\nE3 structure weight ({SWEEP_QUERIES_PER_SCENE} queries per scene, the report's condition)\n{:>8} {:>6} {:>6} {:>7}\n",
        "weight", "R@1", "R@5", "queries"
    ));
    for p in &r.structure_weight_sweep {
        s.push_str(&format!(
            "{:>8.2} {:>6} {:>6} {:>7}\n",
            p.weight,
            f3(p.r1),
            f3(p.r5),
            p.queries
        ));
    }
    s.push_str(&format!(
        "\nE3 without the structure channel (objects alone): R@1/3/5 {}, descriptor R@1/3/5 {}\n",
        d(&r.without_structure),
        d(&r.descriptor_only_without_structure)
    ));
    s.push_str(&format!(
        "E3 without structure verification (joint descriptor, object verification): R@1/3/5 {}\n",
        d(&r.without_scan_match)
    ));
    for (bucket, b) in &r.by_truth_objects {
        s.push_str(&format!(
            "  truth node with {bucket:>3} objects: {:>5} queries, R@1 {} (without structure verification {}, without structure {}), R@5 {} ({})\n",
            b.queries,
            f3(b.r1),
            f3(b.r1_without_scan_match),
            f3(b.r1_without_structure),
            f3(b.r5),
            f3(b.r5_without_structure)
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recall_counts_ranks_below_k() {
        let o = |rank| Outcome {
            rank,
            rank_descriptor: None,
            rank_without: None,
            rank_without_scan: None,
            rank_descriptor_without: None,
            truth_objects: 0,
            heading_error_rad: None,
            detections: 3,
        };
        let v = [o(Some(0)), o(Some(2)), o(None), o(Some(4))];
        assert_eq!(recall(&v, 1), Some(0.25));
        assert_eq!(recall(&v, 3), Some(0.5));
        assert_eq!(recall(&v, 5), Some(0.75));
        // No query: no recall (not 0).
        assert_eq!(recall(&[], 1), None);
    }

    #[test]
    fn median_of_even_and_odd() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(vec![]), None);
    }

    #[test]
    fn name_seeds_differ() {
        assert_ne!(
            name_seed("fixture:apartment"),
            name_seed("generated:seed=101")
        );
    }
}
