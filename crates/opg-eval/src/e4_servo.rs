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

use super::{EvalError, SceneRun};
use opg_core::geometry::Pose2;
use opg_core::graph::ObjectPathGraph;
use opg_core::observation::Keypoint;
use opg_servo::Snapshot;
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
    /// Robot and executor.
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
            // E4 measures the paper's bearing-only law: no range aid.
            nav: NavConfig {
                navigator: opg_servo::NavigatorConfig::default()
                    .with_servo_mode(opg_servo::ServoMode::BearingOnly),
                ..NavConfig::default()
            },
        }
    }
}

/// One cell (field of view × size).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct E4Cell {
    /// Median final error (m).
    pub median_error_m: f64,
    /// Mean final error (m).
    pub mean_error_m: f64,
    /// Runs ending within 0.3 m.
    pub within_0_3_m: f64,
    /// Runs where the executor arrived (converged).
    pub converged: f64,
    /// Runs.
    pub runs: usize,
}

/// E4 (evaluation.md key `E4.median_error_m."<fov deg>"."<size>"`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct E4Report {
    /// Median final error per field of view (degrees) and snapshot size (m).
    pub median_error_m: BTreeMap<String, BTreeMap<String, f64>>,
    /// Every figure of every cell, same keys.
    pub cells: BTreeMap<String, BTreeMap<String, E4Cell>>,
    /// (goal, start) pairs, all scenes.
    pub episodes: usize,
    /// Goals per scene.
    pub goals_per_scene: BTreeMap<String, usize>,
    /// Median start distance (m).
    pub median_start_m: f64,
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
) -> Vec<Episode> {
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
    out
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

/// Runs E4 on every scene's run and graph (`graphs[i]` of `runs[i]`).
///
/// # Complexity
/// O(episodes · 18 cells · steps · sensing), in parallel over (episode, cell), reduced in a
/// fixed order.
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
    for (s, ((run, graph), alignment)) in runs.iter().zip(graphs).zip(&alignments).enumerate() {
        let base = NavWorld::new(&run.scene, &run.sensors, seed).map_err(|e| sim(&run.name, &e))?;
        let nav = NavGraph::new(graph, alignment.as_ref(), &cfg.nav.navigator.executor.servo)
            .map_err(|e| sim(&run.name, &e))?;
        let eps = episodes_of(s, &base, &nav, cfg, seed);
        goals_per_scene.insert(run.name.clone(), eps.len());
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
    let mut nav_cfg = cfg.nav.clone();
    nav_cfg.navigator.executor.edge_timeout_s = cfg.timeout_s;
    let jobs: Vec<(usize, usize, usize)> = (0..episodes.len())
        .flat_map(|e| {
            (0..FOVS_DEG.len()).flat_map(move |f| (0..SNAPSHOT_SIZES.len()).map(move |z| (e, f, z)))
        })
        .collect();
    let results: Vec<Result<(f64, bool, f64), EvalError>> = jobs
        .par_iter()
        .map(|&(e, f, z)| {
            let ep = &episodes[e];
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
                &nav_cfg,
                mix_seed(ep.seed, (f * 16 + z) as u64),
            )
            .map_err(|err| sim(&runs[ep.scene].name, &err))?;
            Ok((run.final_error_m, run.converged, run.start_error_m))
        })
        .collect();
    let mut by_cell: Vec<Vec<Vec<(f64, bool)>>> =
        vec![vec![Vec::new(); SNAPSHOT_SIZES.len()]; FOVS_DEG.len()];
    let mut starts = Vec::new();
    for (&(_, f, z), r) in jobs.iter().zip(results) {
        let (err, conv, start) = r?;
        by_cell[f][z].push((err, conv));
        if f == 0 && z == 0 {
            starts.push(start);
        }
    }
    let mut median_error_m = BTreeMap::new();
    let mut cells = BTreeMap::new();
    for (f, fov) in FOVS_DEG.iter().enumerate() {
        let mut m = BTreeMap::new();
        let mut c = BTreeMap::new();
        for (z, size) in SNAPSHOT_SIZES.iter().enumerate() {
            let v = &by_cell[f][z];
            let n = v.len().max(1) as f64;
            let errs: Vec<f64> = v.iter().map(|x| x.0).collect();
            let cell = E4Cell {
                median_error_m: median(errs.clone()),
                mean_error_m: errs.iter().sum::<f64>() / n,
                within_0_3_m: errs.iter().filter(|&&e| e <= 0.3).count() as f64 / n,
                converged: v.iter().filter(|x| x.1).count() as f64 / n,
                runs: v.len(),
            };
            m.insert(size_key(*size), cell.median_error_m);
            c.insert(size_key(*size), cell);
        }
        median_error_m.insert(fov.to_string(), m);
        cells.insert(fov.to_string(), c);
    }
    Ok(E4Report {
        median_error_m,
        cells,
        episodes: episodes.len(),
        goals_per_scene,
        median_start_m: median(starts),
    })
}

/// The E4 table of the text report.
pub fn e4_text(r: &E4Report) -> String {
    let mut s = format!(
        "\nE4 edge navigation: median final error (m) vs snapshot size × field of view ({} goal/start\n pairs, starts 0.5–1.5 m away (median {:.2} m), the report's sensor condition; in brackets: share within 0.3 m)\n",
        r.episodes, r.median_start_m
    );
    s.push_str(&format!("{:<8}", "FOV"));
    for size in SNAPSHOT_SIZES {
        s.push_str(&format!(" {:>13}", size_key(size)));
    }
    s.push('\n');
    for fov in FOVS_DEG {
        s.push_str(&format!("{:<8}", format!("{fov}°")));
        for size in SNAPSHOT_SIZES {
            match r
                .cells
                .get(&fov.to_string())
                .and_then(|c| c.get(&size_key(size)))
            {
                Some(c) => s.push_str(&format!(
                    " {:>6.3} ({:>4.2})",
                    c.median_error_m, c.within_0_3_m
                )),
                None => s.push_str(&format!(" {:>13}", "—")),
            }
        }
        s.push('\n');
    }
    s
}

/// The plot's SVG: median error vs snapshot size, one line per field of view.
pub fn plot_svg(r: &E4Report) -> String {
    let cats: Vec<String> = SNAPSHOT_SIZES.iter().map(|s| size_key(*s)).collect();
    let colors = [Rgb(214, 39, 40), Rgb(255, 127, 14), Rgb(31, 119, 180)];
    let series: Vec<Series> = FOVS_DEG
        .iter()
        .zip(colors)
        .map(|(fov, color)| Series {
            label: format!("FOV {fov}°"),
            color,
            values: cats
                .iter()
                .map(|c| {
                    r.median_error_m
                        .get(&fov.to_string())
                        .and_then(|m| m.get(c))
                        .copied()
                        .unwrap_or(f64::NAN)
                })
                .collect(),
        })
        .collect();
    line_plot_svg(
        &format!(
            "E4: median translation error, {} goal/start pairs",
            r.episodes
        ),
        "snapshot size (keypoints)",
        "median error (m)",
        &cats,
        &series,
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
