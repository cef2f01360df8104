//! Writing a recording of a world: exploration trajectory → sensor models → frames → MCAP.
//!
//! The world is sensed from the **true** pose; the frame stores the **odometry** pose (what the
//! robot believes) as `world_from_base_odom` / `world_from_camera`, and the true pose separately
//! as simulator ground truth; which objects produced each segment and detection goes to the
//! truth channel ([`crate::truth`]). Each frame draws its noise from its own RNG, seeded from
//! (seed, frame index), so frames are simulated in parallel (rayon) and the bytes do not depend
//! on the thread count.

use crate::sensors::{
    self, FeatureModel, Occluders, SensorConfig, SensorError, camera_segments, detect,
    structure_points,
};
use crate::trajectory::{ExplorationConfig, Trajectory, TrajectoryError, explore};
use crate::truth::{FrameTruth, write_sim_recording};
use crate::world::Scene;
use opg_core::geometry::Pose2;
use opg_core::recording::{
    Frame, Pose3, RecordingError, RecordingMeta, RecordingSummary, WriteOptions,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Everything that decides a recording.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecordConfig {
    /// Seed of all noise (sensors and odometry).
    pub seed: u64,
    /// Sensor models.
    pub sensors: SensorConfig,
    /// The exploration.
    pub exploration: ExplorationConfig,
    /// Keep every N-th pose of the exploration (1 = all); a short recording that still covers
    /// every room.
    pub frame_stride: usize,
    /// Keep only the first N frames (after the stride).
    pub max_frames: Option<usize>,
    /// Frames simulated together in one parallel batch (memory ∝ batch).
    pub batch_frames: usize,
}

impl Default for RecordConfig {
    fn default() -> Self {
        RecordConfig {
            seed: 0,
            sensors: SensorConfig::default(),
            exploration: ExplorationConfig::default(),
            frame_stride: 1,
            max_frames: None,
            batch_frames: 64,
        }
    }
}

/// Why a recording failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// A sensor setting or the scene's categories are unusable.
    #[error(transparent)]
    Sensor(#[from] SensorError),
    /// No exploration could be planned.
    #[error(transparent)]
    Trajectory(#[from] TrajectoryError),
    /// Writing the file failed.
    #[error(transparent)]
    Recording(#[from] RecordingError),
}

/// What a recording run produced.
#[derive(Clone, Debug, Serialize)]
pub struct RecordOutcome {
    /// What was written, per channel.
    #[serde(flatten)]
    pub summary: RecordingSummary,
    /// Length of the true path (m).
    pub path_length_m: f64,
    /// Rooms entered, of all rooms.
    pub rooms_visited: usize,
    /// Rooms in the scene.
    pub rooms: usize,
}

/// The world as the sensors see it, built once per scene and seed.
pub struct SensedWorld<'a> {
    scene: &'a Scene,
    occluders: Occluders,
    features: FeatureModel,
    cfg: &'a SensorConfig,
    seed: u64,
}

impl<'a> SensedWorld<'a> {
    /// Validates the sensor configuration and draws the instance features.
    pub fn new(scene: &'a Scene, cfg: &'a SensorConfig, seed: u64) -> Result<Self, SensorError> {
        cfg.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(mix(seed, u64::MAX));
        let features = FeatureModel::build(
            scene,
            opg_core::query::bundled::minilm(),
            &cfg.features,
            &mut rng,
        )?;
        let occluders = Occluders::from_scene(scene, &cfg.occlusion);
        Ok(SensedWorld {
            scene,
            occluders,
            features,
            cfg,
            seed,
        })
    }

    /// The feature model (instance features, near categories).
    pub fn features(&self) -> &FeatureModel {
        &self.features
    }

    /// The occluders (walls, closed doors, tall furniture) line of sight is tested against.
    pub fn occluders(&self) -> &Occluders {
        &self.occluders
    }

    /// The scene.
    pub fn scene(&self) -> &'a Scene {
        self.scene
    }

    /// The sensor configuration.
    pub fn sensor_config(&self) -> &'a SensorConfig {
        self.cfg
    }

    /// Simulates frame `index`: sensed from `truth`, stamped with the odometry pose `odom`;
    /// with the frame's ground truth (which objects produced its segments and detections).
    pub fn frame(
        &self,
        index: u32,
        stamp_ns: u64,
        truth: Pose2,
        odom: Pose2,
    ) -> (Frame, FrameTruth) {
        let mut rng = ChaCha8Rng::seed_from_u64(mix(self.seed, u64::from(index)));
        let cfg = self.cfg;
        let true_world_from_camera = sensors::world_from_camera(&truth, &cfg.mount);
        let odom_world_from_camera = sensors::world_from_camera(&odom, &cfg.mount);
        let segments = camera_segments(
            self.scene,
            &self.occluders,
            &self.features,
            &true_world_from_camera,
            &cfg.intrinsics,
            &cfg.camera,
            &mut rng,
        );
        let structure = structure_points(
            self.scene,
            &true_world_from_camera,
            &cfg.intrinsics,
            &cfg.structure,
            &mut rng,
        );
        let detections = detect(
            self.scene,
            &self.occluders,
            &self.features,
            truth,
            &cfg.detection,
            &mut rng,
        );
        let (segments, detections, frame_truth) = FrameTruth::split(segments, detections);
        let frame = Frame {
            index,
            stamp_ns,
            world_from_base_odom: Pose3::from_isometry(&odom.world_from_base()),
            world_from_base_truth: Some(Pose3::from_isometry(&truth.world_from_base())),
            world_from_camera: Pose3::from_isometry(&odom_world_from_camera),
            intrinsics: cfg.intrinsics,
            segments,
            structure_points_in_camera: structure,
            detections,
            detection_fov_rad: cfg.detection.fov_rad as f32,
        };
        (frame, frame_truth)
    }
}

/// SplitMix64 of (seed, stream): independent per-frame seeds.
pub(crate) fn mix(seed: u64, stream: u64) -> u64 {
    let mut z = seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Plans the exploration of a scene (the trajectory a recording follows): every
/// `frame_stride`-th pose, then the first `max_frames`. `rooms_visited` lists the rooms the kept
/// poses stand in, in order of first entry.
pub fn plan(scene: &Scene, cfg: &RecordConfig) -> Result<Trajectory, TrajectoryError> {
    let mut t = explore(scene, &cfg.exploration, cfg.seed)?;
    let stride = cfg.frame_stride.max(1);
    let keep = cfg.max_frames.unwrap_or(usize::MAX);
    t.truth = t.truth.into_iter().step_by(stride).take(keep).collect();
    t.odom = t.odom.into_iter().step_by(stride).take(keep).collect();
    t.rooms_visited.clear();
    for p in &t.truth {
        if let Some(r) = scene.room_at([p.x_m, p.y_m])
            && !t.rooms_visited.contains(&r.id)
        {
            t.rooms_visited.push(r.id);
        }
    }
    Ok(t)
}

/// Simulates the frames `range` of a trajectory (in parallel; order and bytes independent of the
/// thread count), each with its ground truth.
pub fn simulate_frames(
    world: &SensedWorld<'_>,
    traj: &Trajectory,
    range: std::ops::Range<usize>,
    period_ns: u64,
) -> Vec<(Frame, FrameTruth)> {
    range
        .into_par_iter()
        .map(|i| world.frame(i as u32, i as u64 * period_ns, traj.truth[i], traj.odom[i]))
        .collect()
}

/// Records a scene to an MCAP file (atomically: on error nothing is left at `path`), with the
/// simulator's ground truth on its own channel ([`crate::truth`]).
///
/// # Arguments
/// * `progress` — called with (frames done, frames in all) after each batch.
pub fn record_scene(
    scene: &Scene,
    cfg: &RecordConfig,
    path: &Path,
    write: &WriteOptions,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<RecordOutcome, RecordError> {
    let world = SensedWorld::new(scene, &cfg.sensors, cfg.seed)?;
    let traj = plan(scene, cfg)?;
    let meta = RecordingMeta {
        scene: scene.name.clone(),
        seed: cfg.seed,
        feature_dim: world.features.dim() as u32,
        sensor_config_json: serde_json::to_string(&cfg.sensors).expect("sensor config serialises"),
        generator: format!("opg {}", env!("CARGO_PKG_VERSION")),
    };
    let n = traj.truth.len();
    let batch = cfg.batch_frames.max(1);
    // Stamps keep the exploration's time line: a strided recording has gaps, not a faster robot.
    let period = cfg.exploration.frame_period_ns * cfg.frame_stride.max(1) as u64;
    let frames = (0..n).step_by(batch).flat_map(|start| {
        let end = (start + batch).min(n);
        let out = simulate_frames(&world, &traj, start..end, period);
        progress(end as u64, n as u64);
        out
    });
    let summary = write_sim_recording(path, &meta, frames, write)?;
    Ok(RecordOutcome {
        summary,
        path_length_m: traj.length_m(),
        rooms_visited: traj.rooms_visited.len(),
        rooms: scene.rooms.len(),
    })
}
