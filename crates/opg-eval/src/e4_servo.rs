//! E4, edge navigation (evaluation.md; the paper's navigation-error figure): the translation
//! error `‖p_r − p_n‖` at the end of one servoed edge versus the snapshot size
//! {4, 6, 8, 12, 16, all} and the field of view {90°, 180°, 360°}, standard noise.
//!
//! Protocol (per scene, seeded from (seed, scene index, goal index)):
//! - goals: graph nodes whose snapshots have at least [`E4Config::min_usable_keypoints`]
//!   keypoints the law uses (distinctive, ≥ `min_goal_range_m` from the node), drawn without
//!   repetition, at most [`E4Config::goals_per_scene`];
//! - start: 0.5–1.5 m from the goal's true position in a random direction, in free space with
//!   a free straight segment to the goal. Heading: random for 360°; for a limited field of view
//!   the robot faces the goal within ±20° (decided here: a camera robot is pointed along the
//!   edge it drives; from a random heading a 90° view often holds none of the snapshot's
//!   keypoints, and E4 measures the law, not the search);
//! - snapshot of size `s`: a seeded subset of `s` of the node's usable keypoints (the same
//!   subset for every field of view); "all" is the node's whole snapshot;
//! - the observation is the standard detection model with the cell's field of view; the
//!   unicycle robot servoes until the executor arrives or its edge timeout
//!   ([`E4Config::timeout_s`]); the error is taken at the end either way.
//!
//! The same (goal, start) pairs run in every cell, so cells differ only by size and view.
//!
//! Both servo laws run on those same pairs, with the same per-run seeds: the top-level figures
//! are the range-aided executor (`NavConfig::default()`, beyond the paper: position fixes from
//! the keypoints' ranges decide arrival), and `bearing_only` holds the same figures for the
//! paper's bearing-only law (§III-D.3, no range aid). The goals and starts depend only on the
//! servo configuration both laws share (`executor.servo`), not on the law.
//!
//! A cell with no run (no scene had a usable goal) reports `null` figures with a reason in its
//! law's `null_reasons` (key `"<fov>/<size>"`); a scene with no usable goal is named with the
//! reason in `scenes_without_goals`, and `covers` says how many scenes the pooled figures cover.

use super::{EvalError, SceneRun};
use crate::figure::{Covered, NullReasons, f3, ratio};
use opg_core::geometry::Pose2;
use opg_core::graph::ObjectPathGraph;
use opg_core::observation::Keypoint;
use opg_servo::{ServoMode, Snapshot};
use opg_sim::frames::FrameAlignment;
use opg_sim::nav::{NavConfig, NavGraph, NavWorld, mix_seed, servo_to};
use opg_viz::Rgb;
use opg_viz::nav::{Series, line_plot_svg};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::f64::consts::{PI, TAU};
use std::path::Path;

/// Snapshot sizes of the sweep (`None` = the whole snapshot, "all").
pub const SNAPSHOT_SIZES: [Option<usize>; 6] =
    [Some(4), Some(6), Some(8), Some(12), Some(16), None];

/// Fields of view of the sweep (degrees).
pub const FOVS_DEG: [u32; 3] = [90, 180, 360];

/// File name of the plot in the report folder.
pub const PLOT_FILE: &str = "e4_error.png";

/// The report key of a size.
pub fn size_key(size: Option<usize>) -> String {
    size.map_or_else(|| "all".to_string(), |s| s.to_string())
}

/// Settings of E4.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct E4Config {
    /// Goals per scene (at most).
    pub goals_per_scene: usize,
    /// Usable keypoints a goal's snapshot needs (the largest size of the sweep).
    pub min_usable_keypoints: usize,
    /// Start distance range from the goal (m).
    pub start_distance_m: (f64, f64),
    /// Heading spread around the goal direction for a limited field of view (rad, ±).
    pub limited_fov_heading_spread_rad: f64,
    /// Edge timeout (s).
    pub timeout_s: f64,
    /// Robot and executor (range-aided by default; the bearing-only law runs with the same
    /// configuration and no range aid, [`E4Config::nav_of`]).
    pub nav: NavConfig,
}

impl Default for E4Config {
    fn default() -> Self {
        E4Config {
            goals_per_scene: 6,
            min_usable_keypoints: 16,
            start_distance_m: (0.5, 1.5),
            limited_fov_heading_spread_rad: 20f64.to_radians(),
            timeout_s: 40.0,
            nav: NavConfig::default(),
        }
    }
}

impl E4Config {
    /// The robot and executor of `law`: [`E4Config::nav`] with its servo mode set.
    pub fn nav_of(&self, law: ServoMode) -> NavConfig {
        let mut nav = self.nav.clone();
        nav.navigator.set_servo_mode(law);
        nav.navigator.executor.edge_timeout_s = self.timeout_s;
        nav
    }
}

/// One cell (field of view × size). Its figures are `null` when it has no run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct E4Cell {
    /// Median final error (m).
    pub median_error_m: Option<f64>,
    /// Mean final error (m).
    pub mean_error_m: Option<f64>,
    /// Runs ending within 0.3 m.
    pub within_0_3_m: Option<f64>,
    /// Runs where the executor arrived (converged).
    pub converged: Option<f64>,
    /// Runs.
    pub runs: usize,
}

/// One servo law's figures over every cell.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct E4Law {
    /// Median final error per field of view (degrees) and snapshot size (m).
    pub median_error_m: BTreeMap<String, BTreeMap<String, Option<f64>>>,
    /// Every figure of every cell, same keys.
    pub cells: BTreeMap<String, BTreeMap<String, E4Cell>>,
    /// Why a cell's figures are `null` (`"<fov>/<size>"` → reason).
    #[serde(skip_serializing_if = "NullReasons::is_empty")]
    pub null_reasons: NullReasons,
}

/// E4 (evaluation.md key `E4.median_error_m."<fov deg>"."<size>"`): the range-aided figures at
/// the top level, the paper's bearing-only law's under `bearing_only`, on the same pairs.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct E4Report {
    /// The range-aided executor (ours, the default `NavConfig`).
    #[serde(flatten)]
    pub range_aided: E4Law,
    /// The paper's bearing-only law, same (goal, start) pairs and seeds.
    pub bearing_only: E4Law,
    /// (goal, start) pairs, all scenes (each runs every cell under both laws).
    pub episodes: usize,
    /// Goals per scene.
    pub goals_per_scene: BTreeMap<String, usize>,
    /// Scenes with no usable goal, and why (they add no run to any cell).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub scenes_without_goals: BTreeMap<String, String>,
    /// The scenes the pooled figures cover (those with a goal); `mean`/`min`/`max` are the
    /// covered scenes' goal counts.
    pub covers: Covered,
    /// Median start distance (m); `null` without a pair.
    pub median_start_m: Option<f64>,
}

impl E4Report {
    /// The figures of `law`.
    pub fn law(&self, law: ServoMode) -> &E4Law {
        match law {
            ServoMode::RangeAided => &self.range_aided,
            ServoMode::BearingOnly => &self.bearing_only,
        }
    }
}

/// The report name of a law.
pub fn law_name(law: ServoMode) -> &'static str {
    match law {
        ServoMode::RangeAided => "range-aided (ours)",
        ServoMode::BearingOnly => "bearing-only (paper's law)",
    }
}

/// One (goal, start) pair.
struct Episode {
    scene: usize,
    seed: u64,
    goal_xy_m: [f64; 2],
    start_xy_m: [f64; 2],
    /// Direction from the start to the goal (rad, world).
    goal_dir_rad: f64,
    /// Per size of [`SNAPSHOT_SIZES`]: the snapshot.
    snapshots: Vec<Snapshot>,
}

fn episodes_of(
    scene: usize,
    world: &NavWorld<'_>,
    nav: &NavGraph,
    cfg: &E4Config,
    seed: u64,
) -> (Vec<Episode>, Option<String>) {
    let servo = &cfg.nav.navigator.executor.servo;
    let mut goals: Vec<_> = nav
        .graph()
        .path
        .nodes
        .iter()
        .filter(|n| nav.usable_keypoints(n.id) >= cfg.min_usable_keypoints)
        .map(|n| n.id)
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(seed, 0xE4_0000 + scene as u64));
    // Seeded Fisher–Yates: goals without repetition.
    for i in (1..goals.len()).rev() {
        goals.swap(i, rng.random_range(0..=i));
    }
    let mut out = Vec::new();
    for (k, &goal) in goals.iter().enumerate() {
        if out.len() >= cfg.goals_per_scene {
            break;
        }
        let (Some(full), Some(goal_xy)) = (nav.snapshot(goal), nav.true_position(goal)) else {
            continue;
        };
        let ep_seed = mix_seed(mix_seed(seed, 0xE4 + scene as u64), k as u64);
        let mut r = ChaCha8Rng::seed_from_u64(ep_seed);
        let origin = world.free_near(goal_xy);
        let start = (0..200).find_map(|_| {
            let a = r.random_range(-PI..PI);
            let d = r.random_range(cfg.start_distance_m.0..=cfg.start_distance_m.1);
            let p = [goal_xy[0] + d * a.cos(), goal_xy[1] + d * a.sin()];
            (world.is_free(p) && world.grid().segment_free(origin, p)).then_some(p)
        });
        let Some(start_xy) = start else { continue };
        let usable: Vec<Keypoint> = full
            .keypoints()
            .iter()
            .enumerate()
            .filter(|(i, k)| {
                full.is_distinctive(*i) && k.range_m.is_none_or(|x| x >= servo.min_goal_range_m)
            })
            .map(|(_, k)| k.clone())
            .collect();
        let mut snapshots = Vec::new();
        for size in SNAPSHOT_SIZES {
            let snap = match size {
                None => Some(full.clone()),
                Some(s) => {
                    let mut pool = usable.clone();
                    for i in (1..pool.len()).rev() {
                        pool.swap(i, r.random_range(0..=i));
                    }
                    pool.truncate(s);
                    Snapshot::new(pool, &servo.matching).ok()
                }
            };
            match snap {
                Some(s) => snapshots.push(s),
                None => break,
            }
        }
        if snapshots.len() != SNAPSHOT_SIZES.len() {
            continue;
        }
        out.push(Episode {
            scene,
            seed: ep_seed,
            goal_xy_m: goal_xy,
            start_xy_m: start_xy,
            goal_dir_rad: (goal_xy[1] - start_xy[1]).atan2(goal_xy[0] - start_xy[0]),
            snapshots,
        });
    }
    let why = if nav.graph().path.nodes.is_empty() {
        Some("the graph has no nodes".to_owned())
    } else if goals.is_empty() {
        Some(format!(
            "no node's snapshot has {} usable keypoints",
            cfg.min_usable_keypoints
        ))
    } else if out.is_empty() {
        Some(format!(
            "none of its {} candidate goals had a free start {}–{} m away or a snapshot of every size",
            goals.len(),
            cfg.start_distance_m.0,
            cfg.start_distance_m.1
        ))
    } else {
        None
    };
    (out, why)
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    })
}

/// One law's runs per cell: `[f][z]`, (final error, converged) per run.
type CellRuns = Vec<Vec<Vec<(f64, bool)>>>;

/// The figures of one law from its runs ([`CellRuns`]).
fn law_of(by_cell: &CellRuns) -> E4Law {
    let mut median_error_m = BTreeMap::new();
    let mut cells = BTreeMap::new();
    let mut null_reasons = NullReasons::new();
    for (f, fov) in FOVS_DEG.iter().enumerate() {
        let mut m = BTreeMap::new();
        let mut c = BTreeMap::new();
        for (z, size) in SNAPSHOT_SIZES.iter().enumerate() {
            let v = &by_cell[f][z];
            let errs: Vec<f64> = v.iter().map(|x| x.0).collect();
            let n = v.len();
            let cell = E4Cell {
                median_error_m: median(errs.clone()),
                mean_error_m: crate::figure::mean_of(&errs),
                within_0_3_m: ratio(errs.iter().filter(|&&e| e <= 0.3).count(), n),
                converged: ratio(v.iter().filter(|x| x.1).count(), n),
                runs: n,
            };
            if n == 0 {
                null_reasons.insert(
                    format!("{fov}/{}", size_key(*size)),
                    "no run: no scene has a usable goal".to_owned(),
                );
            }
            m.insert(size_key(*size), cell.median_error_m);
            c.insert(size_key(*size), cell);
        }
        median_error_m.insert(fov.to_string(), m);
        cells.insert(fov.to_string(), c);
    }
    E4Law {
        median_error_m,
        cells,
        null_reasons,
    }
}

/// Runs E4 on every scene's run and graph (`graphs[i]` of `runs[i]`), under both servo laws.
///
/// # Complexity
/// O(episodes · 18 cells · 2 laws · steps · sensing), in parallel over (episode, law, cell),
/// reduced in a fixed order.
pub fn evaluate_e4(
    runs: &[SceneRun],
    graphs: &[ObjectPathGraph],
    cfg: &E4Config,
    seed: u64,
) -> Result<E4Report, EvalError> {
    let sim = |name: &str, e: &dyn std::fmt::Display| EvalError::Simulation {
        scene: name.into(),
        message: format!("E4: {e}"),
    };
    let alignments: Vec<Option<FrameAlignment>> = runs
        .iter()
        .map(|r| FrameAlignment::new(&r.frames))
        .collect();
    // One world per scene and field of view (the detection model's FOV differs).
    let mut worlds: Vec<Vec<NavWorld<'_>>> = Vec::new();
    let mut episodes = Vec::new();
    let mut goals_per_scene = BTreeMap::new();
    let mut scenes_without_goals = BTreeMap::new();
    for (s, ((run, graph), alignment)) in runs.iter().zip(graphs).zip(&alignments).enumerate() {
        let base = NavWorld::new(&run.scene, &run.sensors, seed).map_err(|e| sim(&run.name, &e))?;
        // Goals and snapshots use only `executor.servo`, which both laws share.
        let nav = NavGraph::new(graph, alignment.as_ref(), &cfg.nav.navigator.executor.servo)
            .map_err(|e| sim(&run.name, &e))?;
        let (eps, why) = episodes_of(s, &base, &nav, cfg, seed);
        goals_per_scene.insert(run.name.clone(), eps.len());
        if let Some(why) = why {
            scenes_without_goals.insert(run.name.clone(), why);
        }
        episodes.extend(eps);
        worlds.push(
            FOVS_DEG
                .iter()
                .map(|&f| {
                    let mut w = base.clone();
                    w.detection.fov_rad = f64::from(f).to_radians().min(TAU);
                    w
                })
                .collect(),
        );
    }
    let laws = ServoMode::ALL;
    let nav_cfgs: Vec<NavConfig> = laws.iter().map(|&l| cfg.nav_of(l)).collect();
    let jobs: Vec<(usize, usize, usize, usize)> = (0..episodes.len())
        .flat_map(|e| {
            (0..laws.len()).flat_map(move |l| {
                (0..FOVS_DEG.len())
                    .flat_map(move |f| (0..SNAPSHOT_SIZES.len()).map(move |z| (e, l, f, z)))
            })
        })
        .collect();
    let results: Vec<Result<(f64, bool, f64), EvalError>> = jobs
        .par_iter()
        .map(|&(e, l, f, z)| {
            let ep = &episodes[e];
            // The start heading and the run's seed do not depend on the law.
            let mut r = ChaCha8Rng::seed_from_u64(mix_seed(ep.seed, 0x4EAD));
            let yaw = if FOVS_DEG[f] >= 360 {
                r.random_range(-PI..PI)
            } else {
                let s = cfg.limited_fov_heading_spread_rad;
                ep.goal_dir_rad + r.random_range(-s..=s)
            };
            let start = Pose2::new(ep.start_xy_m[0], ep.start_xy_m[1], yaw);
            let run = servo_to(
                &worlds[ep.scene][f],
                ep.snapshots[z].clone(),
                ep.goal_xy_m,
                start,
                &nav_cfgs[l],
                mix_seed(ep.seed, (f * 16 + z) as u64),
            )
            .map_err(|err| sim(&runs[ep.scene].name, &err))?;
            Ok((run.final_error_m, run.converged, run.start_error_m))
        })
        .collect();
    let mut by_cell: Vec<CellRuns> =
        vec![vec![vec![Vec::new(); SNAPSHOT_SIZES.len()]; FOVS_DEG.len()]; laws.len()];
    let mut starts = Vec::new();
    for (&(_, l, f, z), r) in jobs.iter().zip(results) {
        let (err, conv, start) = r?;
        by_cell[l][f][z].push((err, conv));
        if l == 0 && f == 0 && z == 0 {
            starts.push(start);
        }
    }
    let covers = Covered::over(
        goals_per_scene
            .values()
            .map(|&n| (n > 0).then_some(n as f64)),
    );
    Ok(E4Report {
        range_aided: law_of(&by_cell[0]),
        bearing_only: law_of(&by_cell[1]),
        episodes: episodes.len(),
        goals_per_scene,
        scenes_without_goals,
        covers,
        median_start_m: median(starts),
    })
}

/// The E4 table of the text report: both laws side by side per field of view.
pub fn e4_text(r: &E4Report) -> String {
    let mut s = format!(
        "\nE4 edge navigation: median final error (m) vs snapshot size × field of view ({} goal/start\n pairs, starts 0.5–1.5 m away (median {} m), the report's sensor condition; in brackets: share within 0.3 m;\n both laws on the same pairs; the paper gives this as a plot, fig. navigation_error, no numbers to set beside)\n",
        r.episodes,
        r.median_start_m
            .map_or_else(|| "—".to_owned(), |m| format!("{m:.2}"))
    );
    s.push_str(&format!("{:<8} {:<27}", "FOV", "law"));
    for size in SNAPSHOT_SIZES {
        s.push_str(&format!(" {:>13}", size_key(size)));
    }
    s.push('\n');
    for fov in FOVS_DEG {
        for law in ServoMode::ALL {
            let l = r.law(law);
            s.push_str(&format!("{:<8} {:<27}", format!("{fov}°"), law_name(law)));
            for size in SNAPSHOT_SIZES {
                match l
                    .cells
                    .get(&fov.to_string())
                    .and_then(|c| c.get(&size_key(size)))
                {
                    Some(c) if c.runs > 0 => s.push_str(&format!(
                        " {:>6} ({:>4})",
                        f3(c.median_error_m),
                        c.within_0_3_m.map_or("—".to_owned(), |w| format!("{w:.2}"))
                    )),
                    _ => s.push_str(&format!(" {:>13}", "—")),
                }
            }
            s.push('\n');
        }
    }
    for (name, why) in &r.scenes_without_goals {
        s.push_str(&format!("  {name}: no goal ({why})\n"));
    }
    if r.covers.scenes != r.covers.of {
        s.push_str(&format!(
            "  the figures pool the pairs of {}\n",
            r.covers.coverage_note()
        ));
    }
    s
}

/// The plot's series: one line per field of view and law (range-aided in full colours,
/// bearing-only in the pale ones of the same hue).
pub fn plot_series(r: &E4Report) -> Vec<Series> {
    let cats: Vec<String> = SNAPSHOT_SIZES.iter().map(|s| size_key(*s)).collect();
    let colors = [
        [Rgb(214, 39, 40), Rgb(255, 152, 150)],
        [Rgb(255, 127, 14), Rgb(255, 187, 120)],
        [Rgb(31, 119, 180), Rgb(174, 199, 232)],
    ];
    let mut series = Vec::new();
    for (fov, color) in FOVS_DEG.iter().zip(colors) {
        for (k, law) in ServoMode::ALL.into_iter().enumerate() {
            series.push(Series {
                label: format!("FOV {fov}°, {}", law_name(law)),
                color: color[k],
                values: cats
                    .iter()
                    .map(|c| {
                        r.law(law)
                            .median_error_m
                            .get(&fov.to_string())
                            .and_then(|m| m.get(c))
                            .copied()
                            .flatten()
                            .unwrap_or(f64::NAN)
                    })
                    .collect(),
            });
        }
    }
    series
}

/// The plot's SVG: median error vs snapshot size, one line per field of view and law.
pub fn plot_svg(r: &E4Report) -> String {
    let cats: Vec<String> = SNAPSHOT_SIZES.iter().map(|s| size_key(*s)).collect();
    line_plot_svg(
        &format!(
            "E4: median translation error, {} goal/start pairs, both servo laws",
            r.episodes
        ),
        "snapshot size (keypoints)",
        "median error (m)",
        &cats,
        &plot_series(r),
    )
}

/// Writes the plot to `dir`/[`PLOT_FILE`].
pub fn write_plot(r: &E4Report, dir: &Path) -> Result<(), EvalError> {
    let path = dir.join(PLOT_FILE);
    let io = |source| EvalError::Io {
        path: path.display().to_string(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(io)?;
    opg_viz::write_picture(&plot_svg(r), &path).map_err(|e| EvalError::Io {
        path: path.display().to_string(),
        source: std::io::Error::other(e.to_string()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn runs(n: usize, err: f64) -> CellRuns {
        vec![vec![vec![(err, true); n]; SNAPSHOT_SIZES.len()]; FOVS_DEG.len()]
    }

    #[test]
    fn both_laws_share_the_goal_configuration() {
        let cfg = E4Config::default();
        let (a, b) = (
            cfg.nav_of(ServoMode::RangeAided),
            cfg.nav_of(ServoMode::BearingOnly),
        );
        assert!(a.navigator.executor.range_aid.is_some());
        assert!(b.navigator.executor.range_aid.is_none());
        // Goals, starts and snapshots read only this, so they are the same for both laws.
        assert_eq!(a.navigator.executor.servo, b.navigator.executor.servo);
        assert_eq!(a.navigator.executor.edge_timeout_s, cfg.timeout_s);
        assert_eq!(cfg.nav.navigator.executor.servo, a.navigator.executor.servo);
    }

    #[test]
    fn a_cell_without_runs_is_null_with_a_reason_and_prints_a_dash() {
        let empty = law_of(&runs(0, 0.0));
        let c = &empty.cells["90"]["4"];
        assert_eq!(c.runs, 0);
        assert_eq!(
            (
                c.median_error_m,
                c.mean_error_m,
                c.within_0_3_m,
                c.converged
            ),
            (None, None, None, None)
        );
        assert_eq!(empty.null_reasons.len(), 18);
        assert!(empty.null_reasons["360/all"].contains("no run"));
        let full = law_of(&runs(3, 0.2));
        assert!(full.null_reasons.is_empty());
        assert_eq!(full.cells["180"]["8"].within_0_3_m, Some(1.0));
        let r = E4Report {
            range_aided: empty.clone(),
            bearing_only: empty,
            episodes: 0,
            goals_per_scene: BTreeMap::from([("s".to_owned(), 0)]),
            scenes_without_goals: BTreeMap::from([("s".to_owned(), "no nodes".to_owned())]),
            covers: Covered::over([None]),
            median_start_m: None,
        };
        let json = serde_json::to_value(&r).unwrap();
        assert!(json["median_error_m"]["90"]["4"].is_null());
        assert!(json["bearing_only"]["median_error_m"]["90"]["4"].is_null());
        assert_eq!(
            json["null_reasons"]["90/4"],
            "no run: no scene has a usable goal"
        );
        assert_eq!(json["scenes_without_goals"]["s"], "no nodes");
        assert_eq!(json["covers"]["scenes"], 0);
        let text = e4_text(&r);
        assert!(text.contains("s: no goal (no nodes)"), "{text}");
        assert!(text.contains("0 of 1 scenes"), "{text}");
        assert!(!text.contains("NaN"), "{text}");
    }
}
