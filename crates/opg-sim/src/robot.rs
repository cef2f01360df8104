//! The simulated robot of the navigation experiments (issue 7; evaluation.md E4, E5): holonomic
//! or unicycle kinematics at a fixed control rate (10 Hz), speed and turn-rate limits, the true
//! pose beside an odometry pose that drifts like [`crate::trajectory::integrate_odometry`], and
//! the bridge from the sensor model ([`crate::sensors::detect`]) to the servo's
//! [`Observation`]s and a node's snapshot keypoints.
//!
//! Frames (REP-103): commands are [`Twist`]s in the base frame (x forward, y left, `ω`
//! counter-clockwise); poses are `world_from_base` [`Pose2`]s.

use crate::sensors::{DetectionConfig, FeatureModel, Occluders, detect};
use crate::trajectory::{FreeGrid, OdometryConfig};
use crate::world::Scene;
use nalgebra::Point2;
use opg_core::ObjectId;
use opg_core::geometry::Pose2;
use opg_core::observation::{Keypoint, Observation, observation_from_detections};
use opg_servo::Twist;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// How the base moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Kinematics {
    /// Any planar velocity `(v_x, v_y, ω)`.
    Holonomic,
    /// Forward speed and turn rate `(v, ω)`; a command's `linear_y_m_s` is ignored.
    Unicycle,
}

/// The robot's settings; `Default` is a 10 Hz unicycle at 0.5 m/s and 1.5 rad/s with the
/// standard odometry drift (1 % of distance).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotConfig {
    /// Kinematic model.
    pub kinematics: Kinematics,
    /// Control rate (Hz); one [`SimRobot::step`] lasts `1 / control_hz` s.
    pub control_hz: f64,
    /// Largest speed (m/s; the norm of `(v_x, v_y)` for a holonomic base).
    pub max_speed_m_s: f64,
    /// Largest turn rate (rad/s).
    pub max_turn_rate_rad_s: f64,
    /// Odometry error model.
    pub odometry: OdometryConfig,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            kinematics: Kinematics::Unicycle,
            control_hz: 10.0,
            max_speed_m_s: 0.5,
            max_turn_rate_rad_s: 1.5,
            odometry: OdometryConfig::default(),
        }
    }
}

/// Why a robot could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RobotError {
    /// A configuration value is out of its range.
    #[error("robot config: `{field}` = {value}: must be finite and > 0")]
    InvalidConfig {
        /// The field.
        field: &'static str,
        /// The value given.
        value: f64,
    },
    /// The start pose is not finite.
    #[error("robot start pose ({x_m}, {y_m}, {yaw_rad}) is not finite")]
    BadStart {
        /// x (m).
        x_m: f64,
        /// y (m).
        y_m: f64,
        /// Heading (rad).
        yaw_rad: f64,
    },
}

impl RobotConfig {
    /// Checks the rate and limits (finite, > 0) and the odometry σs (finite, ≥ 0).
    pub fn validate(&self) -> Result<(), RobotError> {
        let o = &self.odometry;
        for (field, value, strict) in [
            ("control_hz", self.control_hz, true),
            ("max_speed_m_s", self.max_speed_m_s, true),
            ("max_turn_rate_rad_s", self.max_turn_rate_rad_s, true),
            ("odometry.drift_fraction", o.drift_fraction, false),
            (
                "odometry.translation_walk_m_per_sqrt_m",
                o.translation_walk_m_per_sqrt_m,
                false,
            ),
            (
                "odometry.yaw_walk_rad_per_sqrt_m",
                o.yaw_walk_rad_per_sqrt_m,
                false,
            ),
            (
                "odometry.yaw_walk_rad_per_sqrt_rad",
                o.yaw_walk_rad_per_sqrt_rad,
                false,
            ),
        ] {
            let ok = value.is_finite() && if strict { value > 0.0 } else { value >= 0.0 };
            if !ok {
                return Err(RobotError::InvalidConfig { field, value });
            }
        }
        Ok(())
    }
}

/// What one step did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepReport {
    /// The motion actually made, as a base-frame twist: the command after the limits, the
    /// kinematic model and contact (a blocked step's translation is what was left of it).
    pub applied: Twist,
    /// Whether the commanded translation would have left free space.
    pub blocked: bool,
}

/// A simulated robot: true pose, odometry pose and the driven path.
#[derive(Clone, Debug)]
pub struct SimRobot {
    cfg: RobotConfig,
    truth: Pose2,
    odometry: Pose2,
    odometry_scale: f64,
    rng: ChaCha8Rng,
    driven_m: f64,
    path: Vec<Pose2>,
}

impl SimRobot {
    /// A robot at `start`, odometry starting at the true pose.
    ///
    /// # Arguments
    /// `seed` — draws the odometry errors (the per-run scale first, as
    /// [`crate::trajectory::integrate_odometry`] does).
    pub fn new(start: Pose2, cfg: RobotConfig, seed: u64) -> Result<Self, RobotError> {
        cfg.validate()?;
        if !(start.x_m.is_finite() && start.y_m.is_finite() && start.yaw_rad.is_finite()) {
            return Err(RobotError::BadStart {
                x_m: start.x_m,
                y_m: start.y_m,
                yaw_rad: start.yaw_rad,
            });
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0D0_E7A7_u64);
        let odometry_scale = 1.0 + cfg.odometry.drift_fraction * normal(&mut rng);
        Ok(Self {
            cfg,
            truth: start,
            odometry: start,
            odometry_scale,
            rng,
            driven_m: 0.0,
            path: vec![start],
        })
    }

    /// The control period (s).
    pub fn dt_s(&self) -> f64 {
        1.0 / self.cfg.control_hz
    }

    /// The settings.
    pub fn config(&self) -> &RobotConfig {
        &self.cfg
    }

    /// The true `world_from_base` pose.
    pub fn truth(&self) -> Pose2 {
        self.truth
    }

    /// The odometry's `world_from_base` pose.
    pub fn odometry(&self) -> Pose2 {
        self.odometry
    }

    /// Distance driven so far (true, m).
    pub fn driven_length_m(&self) -> f64 {
        self.driven_m
    }

    /// Every true pose so far, the start first.
    pub fn path(&self) -> &[Pose2] {
        &self.path
    }

    /// Applies one command for one control period.
    ///
    /// The command is limited (speed norm to `max_speed_m_s`, `|ω|` to `max_turn_rate_rad_s`;
    /// a unicycle drops `linear_y_m_s`; non-finite components count as 0) and integrated with
    /// the heading at mid-step. With `free`, a translation whose end leaves the free cells is
    /// cut back to its world-x or world-y part if that stays free (sliding contact), or refused
    /// (the robot only turns): contact, not a planner.
    ///
    /// # Complexity
    /// O(1).
    pub fn step(&mut self, cmd: &Twist, free: Option<&FreeGrid>) -> StepReport {
        let finite = |v: f64| if v.is_finite() { v } else { 0.0 };
        let mut vx = finite(cmd.linear_x_m_s);
        let mut vy = match self.cfg.kinematics {
            Kinematics::Holonomic => finite(cmd.linear_y_m_s),
            Kinematics::Unicycle => 0.0,
        };
        let speed = vx.hypot(vy);
        if speed > self.cfg.max_speed_m_s {
            vx *= self.cfg.max_speed_m_s / speed;
            vy *= self.cfg.max_speed_m_s / speed;
        }
        let w = finite(cmd.angular_z_rad_s)
            .clamp(-self.cfg.max_turn_rate_rad_s, self.cfg.max_turn_rate_rad_s);
        let dt = self.dt_s();
        let (dx_b, dy_b, dyaw) = (vx * dt, vy * dt, w * dt);
        let mid = self.truth.yaw_rad + dyaw / 2.0;
        let (s, c) = mid.sin_cos();
        let next = [
            self.truth.x_m + c * dx_b - s * dy_b,
            self.truth.y_m + s * dx_b + c * dy_b,
        ];
        let before = self.truth;
        let (dx_w, dy_w) = (next[0] - before.x_m, next[1] - before.y_m);
        let is_free = |p: [f64; 2]| {
            free.is_none_or(|g| g.cell_of(p).is_some_and(|(col, row)| g.is_free(col, row)))
        };
        // Sliding contact: a blocked step keeps the part along a world axis that stays free
        // (the larger first), as a base pressed against a wall slides along it.
        let mut candidates = [(dx_w, 0.0), (0.0, dy_w)];
        if dy_w.abs() > dx_w.abs() {
            candidates.swap(0, 1);
        }
        let (dx_w, dy_w, blocked) = if is_free(next) {
            (dx_w, dy_w, false)
        } else {
            candidates
                .into_iter()
                .find(|&(x, y)| (x, y) != (0.0, 0.0) && is_free([before.x_m + x, before.y_m + y]))
                .map_or((0.0, 0.0, true), |(x, y)| (x, y, true))
        };
        // The increment in the base frame at mid-step heading (what odometry measures).
        let (dx_b, dy_b) = (c * dx_w + s * dy_w, -s * dx_w + c * dy_w);
        self.truth = Pose2::new(before.x_m + dx_w, before.y_m + dy_w, before.yaw_rad + dyaw);
        let ds = dx_w.hypot(dy_w);
        self.driven_m += ds;
        self.path.push(self.truth);
        self.integrate_odometry(dx_b, dy_b, dyaw, ds);
        StepReport {
            applied: Twist {
                linear_x_m_s: dx_b / dt,
                linear_y_m_s: dy_b / dt,
                angular_z_rad_s: w,
            },
            blocked,
        }
    }

    /// The odometry model of [`crate::trajectory::integrate_odometry`], one increment at a time:
    /// scale error on distance, random walks on translation and heading.
    fn integrate_odometry(&mut self, dx: f64, dy: f64, dyaw: f64, ds: f64) {
        let o = &self.cfg.odometry;
        let n = o.translation_walk_m_per_sqrt_m * ds.sqrt();
        let dx_o = dx * self.odometry_scale + n * normal(&mut self.rng);
        let dy_o = dy * self.odometry_scale + n * normal(&mut self.rng);
        let yaw_sigma = (o.yaw_walk_rad_per_sqrt_m.powi(2) * ds
            + o.yaw_walk_rad_per_sqrt_rad.powi(2) * dyaw.abs())
        .sqrt();
        let dyaw_o = dyaw + yaw_sigma * normal(&mut self.rng);
        let e = self.odometry;
        let (s, c) = (e.yaw_rad + dyaw_o / 2.0).sin_cos();
        self.odometry = Pose2::new(
            e.x_m + c * dx_o - s * dy_o,
            e.y_m + s * dx_o + c * dy_o,
            e.yaw_rad + dyaw_o,
        );
    }
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// What the robot sees from `pose`: [`detect`] with the standard noise of `cfg`, as an
/// [`Observation`] with `cfg.fov_rad`.
///
/// # Complexity
/// As [`detect`].
pub fn sense(
    scene: &Scene,
    occluders: &Occluders,
    features: &FeatureModel,
    pose: Pose2,
    cfg: &DetectionConfig,
    rng: &mut ChaCha8Rng,
) -> Observation {
    let detections: Vec<_> = detect(scene, occluders, features, pose, cfg, rng)
        .into_iter()
        .map(|d| d.detection)
        .collect();
    observation_from_detections(&detections, cfg.fov_rad)
}

/// Ground-truth snapshot keypoints of the place `position`: every object whose centre is
/// within `max_range_m` and in line of sight, with its **world** bearing, true range, category
/// label, instance feature (what a well-fused map object carries) and id; confidence 1.
///
/// # Returns
/// Keypoints in ascending object id; objects the feature model does not know are skipped.
///
/// # Complexity
/// O(n·w) for n objects, w occluders.
pub fn snapshot_keypoints(
    scene: &Scene,
    occluders: &Occluders,
    features: &FeatureModel,
    position: [f64; 2],
    max_range_m: f64,
) -> Vec<Keypoint> {
    let at = Pose2::new(position[0], position[1], 0.0);
    let mut objects: Vec<_> = scene.objects.iter().collect();
    objects.sort_by_key(|o| o.id);
    objects
        .into_iter()
        .filter_map(|o| {
            let centre = [o.center[0], o.center[1]];
            let (bearing_rad, range_m) = at.bearing_range_to(Point2::new(centre[0], centre[1]));
            if range_m > max_range_m || !occluders.line_of_sight_to_object(position, centre, o.id) {
                return None;
            }
            Some(Keypoint {
                bearing_rad,
                range_m: Some(range_m),
                label: features.object_category(o.id)?.to_string(),
                feature: features.instance_feature(o.id)?.to_vec(),
                confidence: 1.0,
                object: Some(ObjectId(o.id)),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn perfect(kinematics: Kinematics) -> RobotConfig {
        RobotConfig {
            kinematics,
            odometry: OdometryConfig::perfect(),
            ..RobotConfig::default()
        }
    }

    #[test]
    fn holonomic_moves_sideways_within_limits() {
        let mut r = SimRobot::new(
            Pose2::new(1.0, 2.0, FRAC_PI_2),
            perfect(Kinematics::Holonomic),
            0,
        )
        .unwrap();
        // 2 m/s to the left (base +y) while facing world +y: world −x, capped at 0.5 m/s.
        let rep = r.step(
            &Twist {
                linear_x_m_s: 0.0,
                linear_y_m_s: 2.0,
                angular_z_rad_s: 0.0,
            },
            None,
        );
        assert!((rep.applied.linear_y_m_s - 0.5).abs() < 1e-12);
        let p = r.truth();
        assert!(
            (p.x_m - 0.95).abs() < 1e-12 && (p.y_m - 2.0).abs() < 1e-12,
            "{p:?}"
        );
        assert!((r.driven_length_m() - 0.05).abs() < 1e-12);
        assert_eq!(r.odometry(), r.truth());
        assert_eq!(r.path().len(), 2);
    }

    #[test]
    fn unicycle_ignores_sideways_and_limits_the_turn() {
        let mut r =
            SimRobot::new(Pose2::new(0.0, 0.0, 0.0), perfect(Kinematics::Unicycle), 0).unwrap();
        let rep = r.step(
            &Twist {
                linear_x_m_s: 0.2,
                linear_y_m_s: 0.4,
                angular_z_rad_s: 10.0,
            },
            None,
        );
        assert_eq!(rep.applied.linear_y_m_s, 0.0);
        assert!((rep.applied.angular_z_rad_s - 1.5).abs() < 1e-12);
        let p = r.truth();
        assert!((p.yaw_rad - 0.15).abs() < 1e-12);
        // Forward along the mid-step heading.
        assert!((p.x_m - 0.02 * 0.075f64.cos()).abs() < 1e-12);
        assert!((p.y_m - 0.02 * 0.075f64.sin()).abs() < 1e-12);
    }

    #[test]
    fn odometry_drifts_about_one_percent() {
        let mut worst: f64 = 0.0;
        for seed in 0..20 {
            let mut r =
                SimRobot::new(Pose2::new(0.0, 0.0, 0.0), RobotConfig::default(), seed).unwrap();
            for _ in 0..200 {
                r.step(
                    &Twist {
                        linear_x_m_s: 0.5,
                        ..Twist::ZERO
                    },
                    None,
                );
            }
            let (t, o) = (r.truth(), r.odometry());
            assert!((r.driven_length_m() - 10.0).abs() < 1e-9);
            let err = (t.x_m - o.x_m).hypot(t.y_m - o.y_m);
            assert!(err > 0.0, "seed {seed}: odometry without error");
            worst = worst.max(err);
        }
        // 10 m driven: errors of the order of 1 % (0.1 m), never wild.
        assert!(worst < 0.5, "worst odometry error {worst} m after 10 m");
    }

    #[test]
    fn bad_inputs_are_errors_not_panics() {
        let bad = RobotConfig {
            control_hz: 0.0,
            ..RobotConfig::default()
        };
        let e = SimRobot::new(Pose2::new(0.0, 0.0, 0.0), bad, 0).unwrap_err();
        assert!(e.to_string().contains("control_hz"), "{e}");
        let start = Pose2 {
            x_m: f64::NAN,
            y_m: 0.0,
            yaw_rad: 0.0,
        };
        assert!(SimRobot::new(start, RobotConfig::default(), 0).is_err());
        let mut r = SimRobot::new(Pose2::new(0.0, 0.0, 0.0), RobotConfig::default(), 0).unwrap();
        r.step(
            &Twist {
                linear_x_m_s: f64::NAN,
                linear_y_m_s: f64::INFINITY,
                angular_z_rad_s: f64::NAN,
            },
            None,
        );
        assert_eq!(r.truth(), Pose2::new(0.0, 0.0, 0.0));
    }
}
