//! # opg-eval
//!
//! `opg eval`: the evaluation harness that reproduces the paper's experiments
//! (docs/evaluation.md, `docs/eval.md`): mapping, scene-graph and path-graph scores and E1–E6,
//! written as `report.json` / `report.md`; also `opg bench` ([`bench`](mod@bench)) and `opg demo`
//! ([`demo`]). It sits on top of every other crate: worlds, sensors and the simulated robot
//! come from `opg-sim`, pictures from `opg-viz`.
//!
//! Scenes: by default the fixture apartment, 5 generated apartments (seeds 101–105) and the
//! imported ProcTHOR house; each is explored and sensed in the standard condition with the
//! report's seed.

#![deny(missing_docs)]

pub mod bench;
pub mod demo;
pub mod e1_query;
pub mod e2_loops;
pub mod e2_objnav;
pub mod e3_retrieval;
pub mod e4_servo;
pub mod e5_nav;
pub mod e6_ablation;
pub mod figure;
pub mod graphs;
pub mod mapping_score;
pub mod path_graph_score;
pub mod report_md;
pub mod scene_graph_score;

use mapping_score::{MappingScore, score_mapping};
use opg_core::recording::Frame;
use opg_sim::record::{RecordConfig, SensedWorld, plan, simulate_frames};
use opg_sim::sensors::SensorConfig;
use opg_sim::truth::FrameTruth;
use opg_sim::world::Scene;
use opg_sim::world::generate::{GenerateConfig, generate_apartment};
use path_graph_score::PathGraphScore;
use scene_graph_score::{SceneGraphCounts, SceneGraphScore, score_scene_graph};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Every experiment key of `report.json`, in report order, with the part of the design that
/// implements it.
pub const EXPERIMENTS: &[(&str, &str)] = &[
    ("mapping", "open-vocabulary 3D object mapping (design §4.1)"),
    ("scene_graph", "object scene graph (design §4.2)"),
    (
        "path_graph",
        "traversability navigation graph (design §4.3)",
    ),
    ("E1", "object query (design §4.6)"),
    ("E2", "object navigation (design §4.5–4.6)"),
    ("E3", "node retrieval (design §4.4)"),
    ("E4", "edge navigation (design §4.5)"),
    ("E5", "route navigation (design §4.5)"),
    ("E6", "ablations"),
];

/// The experiments this build implements.
pub const IMPLEMENTED: &[&str] = &[
    "mapping",
    "scene_graph",
    "path_graph",
    "E1",
    "E2",
    "E3",
    "E4",
    "E5",
    "E6",
];

/// The experiments that run on each scene's object–path graph.
pub const NEEDS_GRAPH: &[&str] = &["E1", "E2", "E3", "E4", "E5", "E6"];

/// What to evaluate.
#[derive(Clone, Debug, Default)]
pub struct EvalOptions {
    /// Subset of [`EXPERIMENTS`] keys (empty = all).
    pub only: Vec<String>,
    /// Scene files (empty = the scenes of [`EvalOptions::set`]).
    pub scenes: Vec<PathBuf>,
    /// The evaluation set when no scene file is given ([`scene_set`]: `standard`, `realistic`,
    /// `all`); empty means `standard`.
    pub set: String,
    /// Folder for `report.json` and `report.md`.
    pub out: Option<PathBuf>,
    /// Seed.
    pub seed: u64,
    /// The sensor condition (`standard`, `realistic`: [`SensorConfig::for_condition`]); empty
    /// means `standard`.
    pub condition: String,
    /// The servo law E2 drives with (and its `--over-dds` run); E4, E5 and E6 measure both laws
    /// (the range-aided executor at the top level of their reports, the paper's bearing-only
    /// law under `bearing_only`).
    pub servo: opg_servo::ServoMode,
    /// E2's episodes driven again through another control loop (the command line's DDS one),
    /// this many of them: [`e2_loops`]. Runs E2.
    pub e2_driver: Option<(std::sync::Arc<dyn e2_loops::EpisodeDriver>, usize)>,
    /// The text encoder E1 encodes with instead of the bundled phrase table (the command
    /// line's `--text-model DIR`); `None`: the table.
    pub text_encoder: Option<NamedEncoder>,
}

/// A text encoder with the name the reports give it.
#[derive(Clone)]
pub struct NamedEncoder {
    /// The encoder.
    pub encoder: std::sync::Arc<dyn opg_core::query::TextEncoder>,
    /// Its one-line description (`report.json`'s `E1.text_encoder`).
    pub name: String,
}

impl std::fmt::Debug for NamedEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NamedEncoder")
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

/// An experiment that cannot run yet.
#[derive(Clone, Debug, Serialize)]
pub struct Pending {
    /// Its key.
    pub key: String,
    /// What it needs.
    pub needs: String,
}

/// Fused-object quality (evaluation.md keys `mapping.*`): means over scenes, and per scene.
#[derive(Clone, Debug, Serialize)]
pub struct MappingReport {
    /// Mean precision over scenes.
    pub precision: Option<f64>,
    /// Mean recall over scenes.
    pub recall: Option<f64>,
    /// Mean precision against the world-frame truth (no drift compensation).
    pub precision_world: Option<f64>,
    /// Mean recall against the world-frame truth (no drift compensation).
    pub recall_world: Option<f64>,
    /// Mean fraction of matched truth objects with a fragment.
    pub over_segmented: Option<f64>,
    /// Mean fraction of fused objects covering two or more truth objects.
    pub under_segmented: Option<f64>,
    /// How many scenes each mean covers (figure → scenes with it, and scenes in all).
    pub covers: BTreeMap<String, figure::Covered>,
    /// Segments mapped, all scenes.
    pub segments: u64,
    /// Per scene.
    pub per_scene: BTreeMap<String, MappingScore>,
}

/// Object-scene-graph quality (evaluation.md keys `scene_graph.*`; protocol in
/// [`scene_graph_score`]): counts pooled over scenes, and per scene.
#[derive(Clone, Debug, Serialize)]
pub struct SceneGraphReport {
    /// Matched predicted rooms / predicted rooms (cell IoU ≥ 0.5).
    pub room_precision: Option<f64>,
    /// Matched truth rooms / observed truth rooms.
    pub room_recall: Option<f64>,
    /// Truth doors with a predicted doorway within 0.5 m / truth doors.
    pub doorway_recall: Option<f64>,
    /// Matched rooms with the right type / matched rooms.
    pub room_label_accuracy: Option<f64>,
    /// Support pairs with the right supporter / support pairs.
    pub supporter_accuracy: Option<f64>,
    /// Support pairs with the right relation label / support pairs.
    pub relation_accuracy: Option<f64>,
    /// Matched objects with the right role (supporter or regular) / matched objects.
    pub role_accuracy: Option<f64>,
    /// Why each pooled `null` figure is `null` (no scene has its denominator).
    #[serde(skip_serializing_if = "figure::NullReasons::is_empty")]
    pub null_reasons: figure::NullReasons,
    /// The pooled counts.
    pub counts: SceneGraphCounts,
    /// Per scene.
    pub per_scene: BTreeMap<String, SceneGraphScore>,
}

/// Navigation-graph quality (evaluation.md keys `path_graph.*`, definitions in
/// [`path_graph_score`]): means over the scenes that have each figure, the worst scene, and
/// per scene.
#[derive(Clone, Debug, Serialize)]
pub struct PathGraphReport {
    /// Mean over scenes of largest component / nodes.
    pub connected_fraction: Option<f64>,
    /// Mean over scenes of free cells in sight of a node within 3 m / free cells.
    pub coverage: Option<f64>,
    /// Mean over scenes of the mean graph / free-space shortest-path ratio.
    pub path_ratio: Option<f64>,
    /// The lowest scene's connected fraction.
    pub connected_fraction_min: Option<f64>,
    /// The lowest scene's coverage.
    pub coverage_min: Option<f64>,
    /// The highest scene's path ratio.
    pub path_ratio_max: Option<f64>,
    /// How many scenes each mean covers (figure → scenes with it, and scenes in all).
    pub covers: BTreeMap<String, figure::Covered>,
    /// Per scene.
    pub per_scene: BTreeMap<String, PathGraphScore>,
}

/// The report (`report.json`).
#[derive(Clone, Debug, Serialize)]
pub struct EvalReport {
    /// Seed.
    pub seed: u64,
    /// The scene set (`standard`, `realistic`, `all`; `files` for `--scenes`).
    pub set: String,
    /// Sensor condition.
    pub condition: String,
    /// The servo law E2 drove with (E4, E5 and E6 report both).
    pub servo: opg_servo::ServoMode,
    /// Scenes.
    pub scenes: Vec<String>,
    /// Experiments that ran.
    pub ran: Vec<String>,
    /// Experiments asked for that are not implemented yet.
    pub pending: Vec<Pending>,
    /// Mapping quality, when it ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mapping: Option<MappingReport>,
    /// Scene-graph quality, when it ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scene_graph: Option<SceneGraphReport>,
    /// Navigation-graph quality, when it ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path_graph: Option<PathGraphReport>,
    /// E1, object query, when it ran.
    #[serde(rename = "E1", skip_serializing_if = "Option::is_none")]
    pub e1: Option<e1_query::QueryReport>,
    /// E2, object navigation, when it ran.
    #[serde(rename = "E2", skip_serializing_if = "Option::is_none")]
    pub e2: Option<e2_objnav::E2Report>,
    /// E3, node retrieval, when it ran.
    #[serde(rename = "E3", skip_serializing_if = "Option::is_none")]
    pub e3: Option<e3_retrieval::RetrievalReport>,
    /// Edge navigation (translation error vs snapshot size and FOV), when it ran.
    #[serde(rename = "E4", skip_serializing_if = "Option::is_none")]
    pub e4: Option<e4_servo::E4Report>,
    /// Route navigation (NSR, PLR), when it ran.
    #[serde(rename = "E5", skip_serializing_if = "Option::is_none")]
    pub e5: Option<e5_nav::E5Report>,
    /// Ablations (NSR, SPL per variant), when they ran.
    #[serde(rename = "E6", skip_serializing_if = "Option::is_none")]
    pub e6: Option<e6_ablation::E6Report>,
}

impl EvalReport {
    /// Plain text (also the body of `report.md`).
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "opg eval — seed {}, set {}, condition {}, servo {}, scenes: {}\n",
            self.seed,
            self.set,
            self.condition,
            self.servo,
            self.scenes.join(", ")
        );
        if self.ran.is_empty() {
            s.push_str("Nothing evaluated: none of the experiments asked for is implemented in this build.\n");
        }
        if let Some(m) = &self.mapping {
            s.push_str("\nMapping (fused objects vs ground truth: category + centroid within 0.5 m, one-to-one;\n");
            s.push_str(" truth carried into the odometry frame; prec_w/rec_w: world frame, no drift compensation)\n");
            s.push_str(&format!(
                "{:<24} {:>9} {:>7} {:>7} {:>7} {:>6} {:>6} {:>6} {:>6}\n",
                "scene",
                "precision",
                "recall",
                "prec_w",
                "rec_w",
                "over",
                "under",
                "fused",
                "truth"
            ));
            let row = |name: &str,
                       p: Option<f64>,
                       r: Option<f64>,
                       pw: Option<f64>,
                       rw: Option<f64>,
                       o: Option<f64>,
                       u: Option<f64>| {
                use figure::f3;
                format!(
                    "{name:<24} {:>9} {:>7} {:>7} {:>7} {:>6} {:>6}",
                    f3(p),
                    f3(r),
                    f3(pw),
                    f3(rw),
                    f3(o),
                    f3(u)
                )
            };
            for (name, r) in &m.per_scene {
                s.push_str(&row(
                    name,
                    r.precision,
                    r.recall,
                    r.precision_world,
                    r.recall_world,
                    r.over_segmented,
                    r.under_segmented,
                ));
                s.push_str(&format!(" {:>6} {:>6}\n", r.predicted, r.truth));
            }
            s.push_str(&row(
                "mean",
                m.precision,
                m.recall,
                m.precision_world,
                m.recall_world,
                m.over_segmented,
                m.under_segmented,
            ));
            s.push('\n');
        }
        if let Some(g) = &self.scene_graph {
            s.push_str(&scene_graph_text(g));
        }
        if let Some(g) = &self.path_graph {
            s.push_str("\nPath graph (free cells: navigable with 0.2 m clearance on the map's grid; coverage: a node\n");
            s.push_str(" in line of sight within 3 m; path ratio: graph / free-space shortest path, random node pairs)\n");
            s.push_str(&format!(
                "{:<24} {:>6} {:>6} {:>5} {:>9} {:>8} {:>6} {:>8}\n",
                "scene", "nodes", "edges", "comp", "connected", "coverage", "ratio", "ratio_mx"
            ));
            use figure::f3;
            for (name, r) in &g.per_scene {
                s.push_str(&format!(
                    "{name:<24} {:>6} {:>6} {:>5} {:>9} {:>8} {:>6} {:>8}\n",
                    r.nodes,
                    r.edges,
                    r.components,
                    f3(r.connected_fraction),
                    f3(r.coverage),
                    f3(r.path_ratio),
                    f3(r.path_ratio_max)
                ));
                for (figure, why) in &r.null_reasons {
                    s.push_str(&format!("{:<24} {figure} is null: {why}\n", ""));
                }
            }
            s.push_str(&format!(
                "{:<24} {:>6} {:>6} {:>5} {:>9} {:>8} {:>6}\n",
                "mean",
                "",
                "",
                "",
                f3(g.connected_fraction),
                f3(g.coverage),
                f3(g.path_ratio)
            ));
            s.push_str(&format!(
                "{:<24} {:>6} {:>6} {:>5} {:>9} {:>8} {:>6}\n",
                "worst",
                "",
                "",
                "",
                f3(g.connected_fraction_min),
                f3(g.coverage_min),
                f3(g.path_ratio_max)
            ));
            for (figure, c) in &g.covers {
                if c.scenes != c.of {
                    s.push_str(&format!(
                        "{:<24} the {figure} mean covers {}\n",
                        "",
                        c.coverage_note()
                    ));
                }
            }
            s.push('\n');
        }
        if let Some(r) = &self.e1 {
            s.push_str(&e1_query::query_text(r));
        }
        if let Some(r) = &self.e2 {
            s.push_str(&e2_objnav::e2_text(r));
        }
        if let Some(r) = &self.e3 {
            s.push_str(&e3_retrieval::retrieval_text(r));
        }
        if let Some(e) = &self.e4 {
            s.push_str(&e4_servo::e4_text(e));
        }
        if let Some(e) = &self.e5 {
            s.push_str(&e5_nav::e5_text(e));
        }
        if let Some(e) = &self.e6 {
            s.push_str(&e6_ablation::e6_text(e));
        }
        for p in &self.pending {
            s.push_str(&format!("  {:<12} pending — needs {}\n", p.key, p.needs));
        }
        s
    }

    /// `report.md`: tables shaped like the paper's, then the text report
    /// ([`report_md::markdown`]).
    pub fn to_markdown(&self) -> String {
        report_md::markdown(self)
    }
}

/// Why the evaluation could not run.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// `--only` names no experiment.
    #[error("eval: unknown experiment {0:?}; known: {known}", known = EXPERIMENTS.iter().map(|e| e.0).collect::<Vec<_>>().join(", "))]
    UnknownExperiment(String),
    /// A scene file is bad.
    #[error(transparent)]
    Scene(#[from] opg_sim::world::SceneError),
    /// A scene could not be made, explored or sensed.
    #[error("eval: scene {scene}: {message}")]
    Simulation {
        /// The scene.
        scene: String,
        /// What failed.
        message: String,
    },
    /// The report could not be written.
    #[error("eval: writing {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
}

/// A scene file's name in the report, `file:` and its file name (`file:apartment.scene.json`).
///
/// The name seeds the scene's draws (targets, starts: [`graphs::name_seed`]), so it must not
/// hold the directory: the same file gives the same report from any checkout or working
/// directory.
pub fn scene_file_name(path: &std::path::Path) -> String {
    let file = path.file_name().map_or_else(
        || path.display().to_string(),
        |f| f.to_string_lossy().into_owned(),
    );
    format!("file:{file}")
}

/// The evaluation sets (evaluation.md "Worlds"):
/// - `standard`: [`default_scenes`] — the fixture, 5 generated apartments, ProcTHOR house 746;
/// - `realistic`: the 8 realistic floor plans of [`opg_sim::world::realistic::realistic_set`]
///   and all five bundled ProcTHOR houses ([`opg_sim::fixtures::procthor_houses`]). Four of the
///   houses also went into the bundled room priors (`PRIOR_PROCTHOR_HOUSES`), so room labels
///   on them are not held out;
/// - `all`: both, each scene once.
///
/// # Errors
/// An unknown set name (the message lists the known ones), or a scene that cannot be made.
pub fn scene_set(name: &str) -> Result<Vec<(String, Scene)>, EvalError> {
    let sim = |scene: &str, e: &dyn std::fmt::Display| EvalError::Simulation {
        scene: scene.into(),
        message: e.to_string(),
    };
    let realistic = || -> Result<Vec<(String, Scene)>, EvalError> {
        let mut v = opg_sim::world::realistic::realistic_set().map_err(|e| sim("realistic", &e))?;
        for (n, s) in opg_sim::fixtures::procthor_houses()? {
            v.push((n.to_owned(), s));
        }
        Ok(v)
    };
    match name {
        "" | "standard" => default_scenes(),
        "realistic" => realistic(),
        "all" => {
            let mut v = default_scenes()?;
            for (n, s) in realistic()? {
                if !v.iter().any(|(m, _)| *m == n) {
                    v.push((n, s));
                }
            }
            Ok(v)
        }
        other => Err(EvalError::Simulation {
            scene: String::new(),
            message: format!("--set {other:?}: not an evaluation set (standard, realistic, all)"),
        }),
    }
}

/// The default scenes: the fixture, 5 generated apartments and the imported ProcTHOR house.
pub fn default_scenes() -> Result<Vec<(String, Scene)>, EvalError> {
    let sim = |scene: &str, e: &dyn std::fmt::Display| EvalError::Simulation {
        scene: scene.into(),
        message: e.to_string(),
    };
    let mut v = vec![(
        "fixture:apartment".to_string(),
        opg_sim::fixtures::apartment()?,
    )];
    for seed in 101..=105 {
        let name = format!("generated:seed={seed}");
        let s = generate_apartment(seed, &GenerateConfig::default()).map_err(|e| sim(&name, &e))?;
        v.push((name, s));
    }
    v.push((
        "procthor:procthor_746".into(),
        opg_sim::fixtures::procthor_746()?,
    ));
    Ok(v)
}

/// Explores and senses a scene in the standard condition: the frames a recording would hold,
/// and their ground truth (same order).
pub fn simulate_scene(
    name: &str,
    scene: &Scene,
    seed: u64,
) -> Result<(Vec<Frame>, Vec<FrameTruth>), EvalError> {
    simulate_scene_with(name, scene, seed, &SensorConfig::default())
}

/// [`simulate_scene`] with the sensors of a condition ([`SensorConfig::for_condition`]).
pub fn simulate_scene_with(
    name: &str,
    scene: &Scene,
    seed: u64,
    sensors: &SensorConfig,
) -> Result<(Vec<Frame>, Vec<FrameTruth>), EvalError> {
    let cfg = RecordConfig {
        seed,
        sensors: sensors.clone(),
        ..Default::default()
    };
    let sim = |e: &dyn std::fmt::Display| EvalError::Simulation {
        scene: name.into(),
        message: e.to_string(),
    };
    let world = SensedWorld::new(scene, &cfg.sensors, seed).map_err(|e| sim(&e))?;
    let traj = plan(scene, &cfg).map_err(|e| sim(&e))?;
    Ok(simulate_frames(
        &world,
        &traj,
        0..traj.truth.len(),
        cfg.exploration.frame_period_ns,
    )
    .into_iter()
    .unzip())
}

/// One scene explored, sensed and mapped in a sensor condition: what every experiment starts
/// from (so each scene is simulated and mapped once per `opg eval`).
#[derive(Clone, Debug)]
pub struct SceneRun {
    /// The scene's name in the report.
    pub name: String,
    /// The ground truth.
    pub scene: Scene,
    /// The recorded frames (odometry poses, with truth poses).
    pub frames: Vec<Frame>,
    /// Per frame (same order): which scene objects produced its segments and detections.
    pub truth: Vec<FrameTruth>,
    /// The mapper configuration used.
    pub mapper_config: opg_core::mapping::MapperConfig,
    /// The mapper's output on `frames`.
    pub map: opg_core::mapping::MapResult,
    /// The sensors of the run's condition: the experiments sense with them too.
    pub sensors: SensorConfig,
}

/// Simulates and maps one scene with the default mapper configuration, in the standard
/// condition.
pub fn run_scene(name: &str, scene: &Scene, seed: u64) -> Result<SceneRun, EvalError> {
    run_scene_with(name, scene, seed, &SensorConfig::default())
}

/// [`run_scene`] in the condition of `sensors`.
pub fn run_scene_with(
    name: &str,
    scene: &Scene,
    seed: u64,
    sensors: &SensorConfig,
) -> Result<SceneRun, EvalError> {
    let (frames, truth) = simulate_scene_with(name, scene, seed, sensors)?;
    let mapper_config = opg_core::mapping::MapperConfig::default();
    let map = opg_core::mapping::map_frames(frames.iter(), &mapper_config, None).map_err(|e| {
        EvalError::Simulation {
            scene: name.into(),
            message: e.to_string(),
        }
    })?;
    Ok(SceneRun {
        name: name.into(),
        scene: scene.clone(),
        frames,
        truth,
        mapper_config,
        map,
        sensors: sensors.clone(),
    })
}

/// Scores every scene's fused objects.
pub fn evaluate_mapping(runs: &[SceneRun]) -> Result<MappingReport, EvalError> {
    let mut per_scene = BTreeMap::new();
    let mut segments = 0;
    for run in runs {
        let (name, scene, frames, result) = (&run.name, &run.scene, &run.frames, &run.map);
        segments += result.stats.segments_in;
        let score = score_mapping(
            scene,
            frames,
            &run.truth,
            &result.objects,
            run.mapper_config.min_detections as usize,
            0.5,
        );
        per_scene.insert(name.clone(), score);
    }
    type Figure = fn(&MappingScore) -> Option<f64>;
    let figures: [(&str, Figure); 6] = [
        ("precision", |s| s.precision),
        ("recall", |s| s.recall),
        ("precision_world", |s| s.precision_world),
        ("recall_world", |s| s.recall_world),
        ("over_segmented", |s| s.over_segmented),
        ("under_segmented", |s| s.under_segmented),
    ];
    let covers: BTreeMap<String, figure::Covered> = figures
        .iter()
        .map(|(k, f)| {
            (
                (*k).to_owned(),
                figure::Covered::over(per_scene.values().map(f)),
            )
        })
        .collect();
    let mean = |k: &str| covers[k].mean;
    Ok(MappingReport {
        precision: mean("precision"),
        recall: mean("recall"),
        precision_world: mean("precision_world"),
        recall_world: mean("recall_world"),
        over_segmented: mean("over_segmented"),
        under_segmented: mean("under_segmented"),
        covers,
        segments,
        per_scene,
    })
}

/// Builds every scene's object scene graph with the default configuration and scores it.
pub fn evaluate_scene_graph(runs: &[SceneRun]) -> Result<SceneGraphReport, EvalError> {
    let cfg = opg_core::scene_graph::SceneGraphConfig::default();
    let mut per_scene = BTreeMap::new();
    let mut counts = SceneGraphCounts::default();
    for run in runs {
        let graph = opg_core::scene_graph::build_scene_graph(&run.map, &cfg).map_err(|e| {
            EvalError::Simulation {
                scene: run.name.clone(),
                message: e.to_string(),
            }
        })?;
        let score = score_scene_graph(&run.scene, &run.frames, &run.truth, &graph);
        counts.add(&score.counts);
        per_scene.insert(run.name.clone(), score);
    }
    let s = counts.scores();
    Ok(SceneGraphReport {
        room_precision: s[0],
        room_recall: s[1],
        doorway_recall: s[2],
        room_label_accuracy: s[3],
        supporter_accuracy: s[4],
        relation_accuracy: s[5],
        role_accuracy: s[6],
        null_reasons: counts.null_reasons(),
        counts,
        per_scene,
    })
}

/// Builds and scores every scene's path graph with the default configuration (seeded by the
/// report's seed), on the scene graph of [`path_graph_score::scene_graph_of`].
pub fn evaluate_path_graph(runs: &[SceneRun], seed: u64) -> Result<PathGraphReport, EvalError> {
    let cfg = opg_core::path_graph::PathGraphConfig {
        seed,
        ..Default::default()
    };
    let mut per_scene = BTreeMap::new();
    for run in runs {
        let (_, score) = path_graph_score::evaluate_scene(run, &cfg, seed).map_err(|message| {
            EvalError::Simulation {
                scene: run.name.clone(),
                message: format!("path graph: {message}"),
            }
        })?;
        per_scene.insert(run.name.clone(), score);
    }
    let over =
        |f: fn(&PathGraphScore) -> Option<f64>| figure::Covered::over(per_scene.values().map(f));
    let (connected, coverage, ratio) = (
        over(|s| s.connected_fraction),
        over(|s| s.coverage),
        over(|s| s.path_ratio),
    );
    Ok(PathGraphReport {
        connected_fraction: connected.mean,
        coverage: coverage.mean,
        path_ratio: ratio.mean,
        connected_fraction_min: connected.min,
        coverage_min: coverage.min,
        path_ratio_max: ratio.max,
        covers: BTreeMap::from([
            ("connected_fraction".to_owned(), connected),
            ("coverage".to_owned(), coverage),
            ("path_ratio".to_owned(), ratio),
        ]),
        per_scene,
    })
}

/// The scene-graph table of the text report.
fn scene_graph_text(g: &SceneGraphReport) -> String {
    let mut s = String::from(
        "\nScene graph (rooms: cell IoU ≥ 0.5; doorways within 0.5 m; supporters and relations on\n truth support pairs with both objects matched; truth carried into the odometry frame)\n",
    );
    s.push_str(&format!(
        "{:<24} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6} {:>11} {:>9}\n",
        "scene", "room_p", "room_r", "door_r", "label", "supp", "rel", "role", "rooms p/t", "doors"
    ));
    let row = |name: &str, v: [Option<f64>; 7], c: &SceneGraphCounts| {
        let v = v.map(figure::f3);
        format!(
            "{name:<24} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6} {:>11} {:>9}\n",
            v[0],
            v[1],
            v[2],
            v[3],
            v[4],
            v[5],
            v[6],
            format!("{}/{}", c.rooms_predicted, c.rooms_truth),
            format!("{}/{}", c.doors_found, c.doors_truth),
        )
    };
    for (name, r) in &g.per_scene {
        s.push_str(&row(name, r.counts.scores(), &r.counts));
    }
    s.push_str(&row("pooled", g.counts.scores(), &g.counts));
    s
}

/// Runs the selected experiments.
pub fn run(opts: &EvalOptions) -> Result<EvalReport, EvalError> {
    for k in &opts.only {
        if !EXPERIMENTS.iter().any(|e| e.0.eq_ignore_ascii_case(k)) {
            return Err(EvalError::UnknownExperiment(k.clone()));
        }
    }
    let condition = if opts.condition.is_empty() {
        "standard".to_owned()
    } else {
        opts.condition.clone()
    };
    let sensors = SensorConfig::for_condition(&condition).map_err(|e| EvalError::Simulation {
        scene: String::new(),
        message: format!("--condition: {e}"),
    })?;
    let wanted =
        |key: &str| opts.only.is_empty() || opts.only.iter().any(|k| k.eq_ignore_ascii_case(key));
    let set = if !opts.scenes.is_empty() {
        "files".to_owned()
    } else if opts.set.is_empty() {
        "standard".to_owned()
    } else {
        opts.set.clone()
    };
    let scenes: Vec<(String, Scene)> = if opts.scenes.is_empty() {
        scene_set(&set)?
    } else {
        let mut v: Vec<(String, Scene)> = Vec::new();
        for p in &opts.scenes {
            let s = Scene::load(p)?;
            let name = scene_file_name(p);
            if v.iter().any(|(n, _)| *n == name) {
                return Err(EvalError::Simulation {
                    scene: name.clone(),
                    message: format!(
                        "two scene files are named {name:?} ({}): a scene's draws are seeded by its name, so rename one",
                        p.display()
                    ),
                });
            }
            v.push((name, s));
        }
        v
    };
    let mut report = EvalReport {
        seed: opts.seed,
        set,
        condition: condition.clone(),
        servo: opts.servo,
        scenes: scenes.iter().map(|s| s.0.clone()).collect(),
        ran: Vec::new(),
        pending: EXPERIMENTS
            .iter()
            .filter(|e| wanted(e.0) && !IMPLEMENTED.contains(&e.0))
            .map(|e| Pending {
                key: e.0.into(),
                needs: e.1.into(),
            })
            .collect(),
        mapping: None,
        scene_graph: None,
        path_graph: None,
        e1: None,
        e3: None,
        e4: None,
        e5: None,
        e2: None,
        e6: None,
    };
    let needs_runs = IMPLEMENTED.iter().any(|k| wanted(k));
    let mut runs = Vec::new();
    if needs_runs {
        for (name, scene) in &scenes {
            runs.push(run_scene_with(name, scene, opts.seed, &sensors)?);
        }
    }
    // The navigation experiments share each run's object–path graph (built once, as `opg build`).
    let needs_graphs = NEEDS_GRAPH
        .iter()
        .any(|k| wanted(k) && IMPLEMENTED.contains(k));
    let mut graphs = Vec::new();
    if needs_graphs {
        for run in &runs {
            graphs.push(graphs::graph_of_run(run, opts.seed)?);
        }
    }
    if wanted("E1") {
        report.e1 = Some(match &opts.text_encoder {
            None => e1_query::evaluate_query(&runs, &graphs, opts.seed)?,
            Some(e) => {
                e1_query::evaluate_query_with(&runs, &graphs, opts.seed, &*e.encoder, &e.name)?
            }
        });
        report.ran.push("E1".into());
    }
    if wanted("E2") || wanted("E6") {
        // E6 re-runs E2's episodes: one set of drives serves both.
        let variants: &[e2_objnav::Variant] = if wanted("E6") {
            &e2_objnav::Variant::ALL
        } else {
            &[e2_objnav::Variant::Full]
        };
        let mut cfg = e2_objnav::E2Config::default();
        cfg.nav.navigator.set_servo_mode(opts.servo);
        let nav = e2_objnav::run_object_nav(&runs, &graphs, &cfg, opts.seed, variants)?;
        if let Some(dir) = &opts.out {
            e2_objnav::write_maps(&nav, &graphs, &runs, dir)?;
        }
        if wanted("E2") {
            let mut e2 = e2_objnav::e2_report(&nav);
            if let Some((driver, count)) = &opts.e2_driver {
                e2.over_dds = Some(e2_loops::compare(
                    &runs,
                    &graphs,
                    &nav,
                    driver.as_ref(),
                    *count,
                    opts.seed,
                    opts.servo,
                    cfg.approach.is_some(),
                )?);
            }
            report.e2 = Some(e2);
            report.ran.push("E2".into());
        }
        if wanted("E6") {
            // E6 measures both laws: E2's drives are one of them, the other law's are made here.
            let other_law = match opts.servo {
                opg_servo::ServoMode::RangeAided => opg_servo::ServoMode::BearingOnly,
                opg_servo::ServoMode::BearingOnly => opg_servo::ServoMode::RangeAided,
            };
            let mut other_cfg = cfg.clone();
            other_cfg.nav.navigator.set_servo_mode(other_law);
            let other = e2_objnav::run_object_nav(&runs, &graphs, &other_cfg, opts.seed, variants)?;
            let (range_aided, bearing_only) = match opts.servo {
                opg_servo::ServoMode::RangeAided => (&nav, &other),
                opg_servo::ServoMode::BearingOnly => (&other, &nav),
            };
            report.e6 = Some(e6_ablation::e6_report(range_aided, bearing_only));
            report.ran.push("E6".into());
        }
    }
    if wanted("E3") {
        report.e3 = Some(e3_retrieval::evaluate_retrieval(&runs, &graphs, opts.seed)?);
        report.ran.push("E3".into());
    }
    if wanted("mapping") {
        report.mapping = Some(evaluate_mapping(&runs)?);
        report.ran.push("mapping".into());
    }
    if wanted("scene_graph") {
        report.scene_graph = Some(evaluate_scene_graph(&runs)?);
        report.ran.push("scene_graph".into());
    }
    if wanted("path_graph") {
        report.path_graph = Some(evaluate_path_graph(&runs, opts.seed)?);
        report.ran.push("path_graph".into());
    }
    if wanted("E4") {
        let e4 = e4_servo::evaluate_e4(&runs, &graphs, &e4_servo::E4Config::default(), opts.seed)?;
        if let Some(dir) = &opts.out {
            e4_servo::write_plot(&e4, dir)?;
        }
        report.e4 = Some(e4);
        report.ran.push("E4".into());
    }
    if wanted("E5") {
        // Both laws, whatever `--servo` says (evaluation.md: E5 gains `bearing_only`).
        let cfg = e5_nav::E5Config::default();
        report.e5 = Some(e5_nav::evaluate_e5(&runs, &graphs, &cfg, opts.seed)?);
        report.ran.push("E5".into());
    }
    // Report order, whatever order they ran in.
    report
        .ran
        .sort_by_key(|k| EXPERIMENTS.iter().position(|e| e.0 == k.as_str()));
    if let Some(dir) = &opts.out {
        let io = |p: &std::path::Path, source| EvalError::Io {
            path: p.display().to_string(),
            source,
        };
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        let json = dir.join("report.json");
        let mut bytes = serde_json::to_vec_pretty(&report).expect("report serialises");
        bytes.push(b'\n');
        opg_core::atomic::write_atomic(&json, &bytes).map_err(|e| io(&json, e))?;
        let md = dir.join("report.md");
        opg_core::atomic::write_atomic(&md, report.to_markdown().as_bytes())
            .map_err(|e| io(&md, e))?;
    }
    Ok(report)
}
