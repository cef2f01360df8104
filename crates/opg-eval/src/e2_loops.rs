//! E2's episodes driven through another control loop than the in-process one, and compared
//! with the in-process drives of the same episodes (issue 17, item 3: `opg eval --over-dds
//! K`, whose loop is the `opg ros run` node and the `opg ros sim` robot on loopback DDS).
//!
//! The evaluation knows nothing of DDS (design.md §2: `opg-eval` sits on the simulator and the
//! library crates): the command line hands in an [`EpisodeDriver`]. Each episode goes to it as
//! an [`EpisodeSpec`] — the scene, its graph and recording, the query, the start pose and the
//! episode's seed, so that the other loop senses with the same noise streams (stream 1 the
//! sensors, stream 2 the odometry) as [`super::e2_objnav::run_object_nav`] does.
//!
//! **Success** over the other loop is E2's rule on what it reports: the node says `arrived`,
//! its final approach (when it ran) did not time out, and the robot stopped within
//! [`SUCCESS_RADIUS_M`] of the target's true centre.
//!
//! Episodes are taken evenly spaced from the full system's, in report order (scene, target,
//! start), so that every target is represented when `count` is at least the number of targets.

use super::e2_objnav::{Episode, ObjectNavRuns, SUCCESS_RADIUS_M, Variant};
use super::{EvalError, SceneRun};
use opg_core::geometry::Pose2;
use opg_core::graph::ObjectPathGraph;
use opg_core::recording::Frame;
use opg_servo::ServoMode;
use opg_sim::sensors::SensorConfig;
use opg_sim::world::Scene;
use serde::Serialize;
use std::time::Instant;

/// One E2 episode for another control loop.
#[derive(Clone, Copy, Debug)]
pub struct EpisodeSpec<'a> {
    /// Its index among the episodes driven (0, 1, …): a driver may derive a DDS domain from it.
    pub index: usize,
    /// The scene's name in the report.
    pub scene_name: &'a str,
    /// The ground truth.
    pub scene: &'a Scene,
    /// The scene's object–path graph.
    pub graph: &'a ObjectPathGraph,
    /// The recording it was built from (its truth poses align the map with the world).
    pub frames: &'a [Frame],
    /// The seed the recording's instance features were drawn with.
    pub world_seed: u64,
    /// The sensors.
    pub sensors: &'a SensorConfig,
    /// The phrase.
    pub query: &'a str,
    /// The target (ground-truth object id).
    pub target: u32,
    /// The start (world frame).
    pub start: Pose2,
    /// The episode's seed.
    pub seed: u64,
    /// The servo law.
    pub servo: ServoMode,
    /// Whether the final approach runs after the goal node.
    pub final_approach: bool,
}

/// What another loop reports of one episode.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DrivenEpisode {
    /// The node's final state (`arrived`, `gave_up`, `stopped`, …).
    pub state: String,
    /// The node's final reason.
    pub reason: String,
    /// How the final approach ended, when one ended (`arrived`, `blocked`, `not_seen`,
    /// `timeout`).
    pub approach_end: Option<String>,
    /// Where the robot stopped (true, world frame, m).
    pub final_xy_m: [f64; 2],
    /// Distance driven (true, m).
    pub driven_m: f64,
    /// Simulated time (s).
    pub time_s: f64,
}

/// A control loop that drives E2 episodes.
pub trait EpisodeDriver: Send + Sync + std::fmt::Debug {
    /// What it is, for the report.
    fn describe(&self) -> String;
    /// Drives one episode.
    ///
    /// # Errors
    /// The loop could not be run (not a failed episode: that is a result).
    fn drive(&self, episode: &EpisodeSpec<'_>) -> Result<DrivenEpisode, String>;
}

/// One episode both ways.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LoopEpisode {
    /// The scene.
    pub scene: String,
    /// The target.
    pub target: u32,
    /// The phrase.
    pub query: String,
    /// The start (world: x, y, yaw).
    pub start: [f64; 3],
    /// Success in process.
    pub success_in_process: bool,
    /// Where the in-process drive stopped, from the target's true centre (m).
    pub final_distance_in_process_m: f64,
    /// Success through the other loop.
    pub success: bool,
    /// Where it stopped there, from the target's true centre (m).
    pub final_distance_m: f64,
    /// What the other loop reported.
    pub driven: DrivenEpisode,
}

/// E2 through another loop beside E2 in process, on the same episodes (`report.json` key
/// `E2.over_dds`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LoopComparison {
    /// The loop.
    pub driver: String,
    /// Episodes driven both ways.
    pub episodes: usize,
    /// Success rate through the other loop.
    pub success: f64,
    /// Success rate in process, the same episodes.
    pub success_in_process: f64,
    /// `100 · (success − success_in_process)`: percentage points.
    pub difference_points: f64,
    /// Episodes whose success is the same both ways.
    pub agree: usize,
    /// Wall time of the other loop's drives (s).
    pub wall_s: f64,
    /// Per episode, in the order driven.
    pub per_episode: Vec<LoopEpisode>,
}

/// `count` evenly spaced indices of `n` (all of them when `count ≥ n`).
fn spaced(n: usize, count: usize) -> Vec<usize> {
    if count >= n {
        return (0..n).collect();
    }
    (0..count).map(|i| i * n / count).collect()
}

fn centre_xy(scene: &Scene, id: u32) -> Option<[f64; 2]> {
    scene
        .objects
        .iter()
        .find(|o| o.id == id)
        .map(|o| [o.center[0], o.center[1]])
}

/// Drives `count` of the full system's E2 episodes of `nav` through `driver` and compares
/// them with their in-process outcomes.
///
/// # Errors
/// `count` is 0, there are no episodes, or the driver fails.
#[allow(clippy::too_many_arguments)]
pub fn compare(
    runs: &[SceneRun],
    graphs: &[ObjectPathGraph],
    nav: &ObjectNavRuns,
    driver: &dyn EpisodeDriver,
    count: usize,
    seed: u64,
    servo: ServoMode,
    final_approach: bool,
) -> Result<LoopComparison, EvalError> {
    let err = |scene: &str, message: String| EvalError::Simulation {
        scene: scene.to_owned(),
        message,
    };
    let full = nav.episodes.get(&Variant::Full);
    let all: Vec<(usize, &Episode)> = runs
        .iter()
        .enumerate()
        .flat_map(|(si, r)| {
            full.and_then(|m| m.get(&r.name))
                .into_iter()
                .flatten()
                .map(move |e| (si, e))
        })
        .collect();
    if count == 0 || all.is_empty() {
        return Err(err(
            "",
            format!(
                "E2 over another loop: {} episodes asked of {} (needs E2 episodes and a count ≥ 1)",
                count,
                all.len()
            ),
        ));
    }
    let t0 = Instant::now();
    let mut per_episode = Vec::new();
    for (index, i) in spaced(all.len(), count).into_iter().enumerate() {
        let (si, e) = all[i];
        let run = &runs[si];
        let spec = EpisodeSpec {
            index,
            scene_name: &run.name,
            scene: &run.scene,
            graph: &graphs[si],
            frames: &run.frames,
            world_seed: seed,
            sensors: &run.sensors,
            query: &e.query,
            target: e.target,
            start: Pose2::new(e.start_xy_m[0], e.start_xy_m[1], e.start_yaw_rad),
            seed: e.seed,
            servo,
            final_approach,
        };
        let driven = driver.drive(&spec).map_err(|m| {
            err(
                &run.name,
                format!("E2 episode {index} over the other loop: {m}"),
            )
        })?;
        let c = centre_xy(&run.scene, e.target).ok_or_else(|| {
            err(
                &run.name,
                format!("E2: target {} is not a scene object", e.target),
            )
        })?;
        let d = (driven.final_xy_m[0] - c[0]).hypot(driven.final_xy_m[1] - c[1]);
        let success = driven.state == "arrived"
            && driven.approach_end.as_deref() != Some("timeout")
            && d <= SUCCESS_RADIUS_M;
        per_episode.push(LoopEpisode {
            scene: run.name.clone(),
            target: e.target,
            query: e.query.clone(),
            start: [e.start_xy_m[0], e.start_xy_m[1], e.start_yaw_rad],
            success_in_process: e.success,
            final_distance_in_process_m: e.final_distance_m,
            success,
            final_distance_m: d,
            driven,
        });
    }
    let n = per_episode.len();
    let rate = |f: &dyn Fn(&LoopEpisode) -> bool| {
        per_episode.iter().filter(|e| f(e)).count() as f64 / n as f64
    };
    let success = rate(&|e| e.success);
    let success_in_process = rate(&|e| e.success_in_process);
    Ok(LoopComparison {
        driver: driver.describe(),
        episodes: n,
        success,
        success_in_process,
        difference_points: 100.0 * (success - success_in_process),
        agree: per_episode
            .iter()
            .filter(|e| e.success == e.success_in_process)
            .count(),
        wall_s: t0.elapsed().as_secs_f64(),
        per_episode,
    })
}

/// The comparison as text.
pub fn text(c: &LoopComparison) -> String {
    let mut s = format!(
        "\nE2 over {}: {} episodes (evenly spaced among E2's)\n  success {:.3} (in process, the same episodes: {:.3}; difference {:+.1} points); same outcome in {} of {}; {:.1} s wall\n",
        c.driver,
        c.episodes,
        c.success,
        c.success_in_process,
        c.difference_points,
        c.agree,
        c.episodes,
        c.wall_s
    );
    for e in c
        .per_episode
        .iter()
        .filter(|e| e.success != e.success_in_process)
    {
        s.push_str(&format!(
            "  differs: {} target {} from ({:.2}, {:.2}): in process {} ({:.2} m), here {} ({:.2} m, {}{})\n",
            e.scene,
            e.target,
            e.start[0],
            e.start[1],
            if e.success_in_process { "success" } else { "failure" },
            e.final_distance_in_process_m,
            if e.success { "success" } else { "failure" },
            e.final_distance_m,
            e.driven.state,
            if e.driven.reason.is_empty() {
                String::new()
            } else {
                format!(": {}", e.driven.reason)
            }
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::spaced;

    #[test]
    fn spaced_indices_cover_the_range_evenly() {
        assert_eq!(spaced(50, 10), vec![0, 5, 10, 15, 20, 25, 30, 35, 40, 45]);
        assert_eq!(spaced(3, 10), vec![0, 1, 2]);
        assert_eq!(spaced(7, 3), vec![0, 2, 4]);
    }
}
