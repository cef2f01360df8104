//! Object navigation in the simulator (E2, `opg demo`): after the route to a queried object's
//! goal node ([`crate::nav::drive_to_goal`], [`crate::nav::drive_navigator`]), the final approach
//! (beyond the paper) drives the robot at the object it sees until it is close, blocked, or loses
//! sight of it. The decisions are [`opg_servo::FinalApproach`]'s, the state machine a robot's node
//! runs, too; this module senses, steps the [`SimRobot`] and feeds its blocked flag back.

use crate::nav::{NavError, NavWorld, ODOMETRY_STREAM, SENSE_STREAM, mix_seed};
use crate::robot::{Kinematics, RobotConfig, SimRobot};
use opg_core::geometry::Pose2;
use opg_core::scene_graph::SceneObject;
use opg_servo::{ApproachAction, ApproachConfig, ApproachTarget, Drive, FinalApproach, Twist};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

// The approach's decision logic lives in opg-servo (a robot's node runs the same); its ends and
// constants stay reachable here.
pub use opg_servo::approach::{
    APPROACH_TIMEOUT_S, ApproachEnd, DEFLECT_STEPS, DEFLECTIONS_RAD, NO_PROGRESS_S, PROGRESS_M,
    UNSEEN_STEPS,
};

/// What an approach did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ApproachRun {
    /// How it ended.
    pub end: ApproachEnd,
    /// Distance driven (m).
    pub driven_length_m: f64,
    /// Simulated time (s).
    pub time_s: f64,
    /// The true poses, start first.
    #[serde(skip)]
    pub path: Vec<Pose2>,
}

/// The approach target of a graph object: its label and fused feature.
pub fn target_of(object: &SceneObject) -> ApproachTarget {
    ApproachTarget {
        label: object.label.clone(),
        feature: object.feature.clone(),
    }
}

/// Drives from `start` (true pose, world) at `target` as it is seen (module docs).
///
/// # Arguments
/// `cfg.drive` is set from `robot.kinematics`; `seed` draws the sensor noise and the odometry
/// errors.
///
/// # Errors
/// A bad approach or robot configuration.
///
/// # Complexity
/// O(steps · sensing); steps ≤ [`APPROACH_TIMEOUT_S`] × the control rate.
pub fn approach_object(
    world: &NavWorld<'_>,
    start: Pose2,
    target: &ApproachTarget,
    cfg: &ApproachConfig,
    robot: &RobotConfig,
    seed: u64,
) -> Result<ApproachRun, NavError> {
    let mut cfg = *cfg;
    cfg.drive = match robot.kinematics {
        Kinematics::Holonomic => Drive::Holonomic,
        Kinematics::Unicycle => Drive::Unicycle,
    };
    cfg.validate()?;
    let mut sim = SimRobot::new(start, robot.clone(), mix_seed(seed, ODOMETRY_STREAM))?;
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(seed, SENSE_STREAM));
    let dt = sim.dt_s();
    let mut fa = FinalApproach::new(target.clone(), &cfg, dt)?;
    // The blocked feedback of the last move, as a bumper reports it; a wait's is not asked.
    let mut prev_blocked = false;
    let end = loop {
        let obs = world.sense(sim.truth(), &mut rng);
        match fa.step(&obs, prev_blocked) {
            ApproachAction::Move(cmd) => prev_blocked = sim.step(&cmd, Some(world.grid())).blocked,
            // Waiting for the object to show up again: the clock runs, the robot stands.
            ApproachAction::Wait => {
                sim.step(&Twist::ZERO, Some(world.grid()));
                prev_blocked = false;
            }
            ApproachAction::End(end) => break end,
        }
    };
    let steps = sim.path().len().saturating_sub(1);
    Ok(ApproachRun {
        end,
        driven_length_m: sim.driven_length_m(),
        time_s: steps as f64 * dt,
        path: sim.path().to_vec(),
    })
}
