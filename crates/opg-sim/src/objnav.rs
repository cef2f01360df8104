//! Object navigation in the simulator (E2, `opg demo`): after the route to a queried object's
//! goal node ([`crate::nav::drive_to_goal`], [`crate::nav::drive_navigator`]), the final approach
//! ([`opg_servo::approach_step`], beyond the paper) drives the robot at the object it sees until
//! it is close, blocked, or loses sight of it.

use crate::nav::{NavError, NavWorld, mix_seed};
use crate::robot::{Kinematics, RobotConfig, SimRobot};
use opg_core::geometry::Pose2;
use opg_core::scene_graph::SceneObject;
use opg_servo::{ApproachConfig, ApproachStep, ApproachTarget, Drive, approach_step};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// The approach stops after this long without reaching the object (s).
pub const APPROACH_TIMEOUT_S: f64 = 30.0;
/// After a blocked step the command is turned by the next of these (rad) to slide along the
/// obstacle; when every one is blocked in a row the approach ends [`ApproachEnd::Blocked`].
pub const DEFLECTIONS_RAD: [f64; 4] = [
    std::f64::consts::FRAC_PI_3,
    -std::f64::consts::FRAC_PI_3,
    std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_2,
];
/// Steps a deflection that moves is kept (1 s at 10 Hz).
pub const DEFLECT_STEPS: usize = 10;
/// The approach ends [`ApproachEnd::Blocked`] when the object's range has not shrunk by
/// [`PROGRESS_M`] for this long (s): sliding has not found a way nearer.
pub const NO_PROGRESS_S: f64 = 4.0;
/// Range progress that counts (m), above the range noise's step-to-step jitter at 1 m.
pub const PROGRESS_M: f64 = 0.05;
/// Consecutive control steps without the object in view that end the approach (1 s at 10 Hz).
pub const UNSEEN_STEPS: usize = 10;

/// How an approach ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ApproachEnd {
    /// Within the stop range of the object.
    Arrived,
    /// The way nearer is blocked (every deflection blocked, or no progress for
    /// [`NO_PROGRESS_S`]): stopped at the obstacle.
    Blocked,
    /// The object was out of sight for [`UNSEEN_STEPS`]: stopped where it was.
    NotSeen,
    /// [`APPROACH_TIMEOUT_S`] passed.
    Timeout,
}

impl ApproachEnd {
    /// Whether the robot stopped of its own accord (everything but a timeout).
    pub fn stopped(self) -> bool {
        self != ApproachEnd::Timeout
    }
}

/// `twist`'s translation turned by `angle_rad` (base frame); the turn rate is kept.
fn rotate(twist: &opg_servo::Twist, angle_rad: f64) -> opg_servo::Twist {
    let (s, c) = angle_rad.sin_cos();
    opg_servo::Twist {
        linear_x_m_s: c * twist.linear_x_m_s - s * twist.linear_y_m_s,
        linear_y_m_s: s * twist.linear_x_m_s + c * twist.linear_y_m_s,
        angular_z_rad_s: twist.angular_z_rad_s,
    }
}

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
    let mut sim = SimRobot::new(start, robot.clone(), mix_seed(seed, 2))?;
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(seed, 1));
    let dt = sim.dt_s();
    let max_steps = (APPROACH_TIMEOUT_S / dt).ceil() as usize;
    let (mut blocked, mut unseen) = (0usize, 0usize);
    // Sliding along an obstacle: after a blocked step the command is turned by the next of
    // DEFLECTIONS_RAD and kept so for DEFLECT_STEPS while it moves (a bumper's reaction: the
    // robot learns only that the step was blocked).
    let mut deflection: Option<(usize, usize)> = None;
    // Progress: the least range seen, and the step it was last bettered by PROGRESS_M.
    let (mut best_range, mut best_step) = (f64::INFINITY, 0usize);
    let mut end = ApproachEnd::Timeout;
    for step in 0..max_steps {
        let obs = world.sense(sim.truth(), &mut rng);
        match approach_step(&obs, target, &cfg) {
            ApproachStep::Arrived { .. } => {
                end = ApproachEnd::Arrived;
                break;
            }
            ApproachStep::NotSeen => {
                unseen += 1;
                if unseen >= UNSEEN_STEPS {
                    end = ApproachEnd::NotSeen;
                    break;
                }
            }
            ApproachStep::Move { twist, range_m, .. } => {
                unseen = 0;
                if let Some(r) = range_m
                    && r < best_range - PROGRESS_M
                {
                    (best_range, best_step) = (r, step);
                }
                if (step - best_step) as f64 * dt > NO_PROGRESS_S {
                    end = ApproachEnd::Blocked;
                    break;
                }
                let cmd = match deflection {
                    Some((k, _)) => rotate(&twist, DEFLECTIONS_RAD[k]),
                    None => twist,
                };
                if sim.step(&cmd, Some(world.grid())).blocked {
                    blocked += 1;
                    if blocked > DEFLECTIONS_RAD.len() {
                        end = ApproachEnd::Blocked;
                        break;
                    }
                    deflection = Some((blocked - 1, DEFLECT_STEPS));
                } else {
                    blocked = 0;
                    deflection = match deflection {
                        Some((k, n)) if n > 1 => Some((k, n - 1)),
                        _ => None,
                    };
                }
                continue;
            }
        }
        // Waiting for the object to show up again: the clock runs, the robot stands.
        sim.step(&opg_servo::Twist::ZERO, Some(world.grid()));
    }
    let steps = sim.path().len().saturating_sub(1);
    Ok(ApproachRun {
        end,
        driven_length_m: sim.driven_length_m(),
        time_s: steps as f64 * dt,
        path: sim.path().to_vec(),
    })
}
