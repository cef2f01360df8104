//! Final approach to a queried object (beyond the paper). The paper navigates to "the retrieved
//! graph node" (§IV-B) — the closest navigation node that sees the object — and stops there; in
//! a sparse graph that node is often more than a metre from the object (evaluation.md's E2
//! success radius). The approach closes that gap with the same sensing the servo uses: it finds
//! the object in the live observation by label and feature (the fused object's feature, as the
//! snapshot matching does) and drives straight at it until it is within
//! [`ApproachConfig::stop_range_m`].
//!
//! Two layers, both pure (no clock, no I/O):
//!
//! - [`approach_step`], a function of (observation, target, configuration) like
//!   [`crate::servo_step`]: the command toward the object, or that it is reached or not seen;
//! - [`FinalApproach`], the state machine around it, one observation per control period: how
//!   long the object may be out of view ([`UNSEEN_STEPS`]), sliding along an obstacle after a
//!   blocked move ([`DEFLECTIONS_RAD`], [`DEFLECT_STEPS`]), the no-progress rule
//!   ([`NO_PROGRESS_S`], [`PROGRESS_M`]) and the timeout ([`APPROACH_TIMEOUT_S`]), ending in an
//!   [`ApproachEnd`]. The simulator's loop (`opg_sim::objnav::approach_object`) and a robot's
//!   node drive the same machine, so they take the same decisions.

use crate::ServoError;
use crate::executor::Drive;
use crate::law::Twist;
use opg_core::feature::cosine;
use opg_core::observation::Observation;
use serde::{Deserialize, Serialize};

/// Settings of the approach.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ApproachConfig {
    /// Stop when the object's range is at most this (m). Default 0.6: inside evaluation.md's
    /// 1.0 m success radius with room for the 5 % range noise and the object's half size.
    pub stop_range_m: f64,
    /// A detection is the object when its label is the object's and its feature's cosine to the
    /// object's is at least this. Default 0.85, the snapshot matching's `match_cosine`: a view
    /// of an instance scores about 0.95, another instance of the category about 0.7.
    pub min_cosine: f32,
    /// Speed per metre of range beyond the stop range (1/s).
    pub gain_per_s: f64,
    /// Speed limit (m/s). Default 0.3, below the servo's 0.5: the approach runs close to
    /// furniture.
    pub max_speed_m_s: f64,
    /// Turn-rate limit (rad/s; unicycle).
    pub max_turn_rate_rad_s: f64,
    /// The base's kinematics.
    pub drive: Drive,
}

impl Default for ApproachConfig {
    fn default() -> Self {
        ApproachConfig {
            stop_range_m: 0.6,
            min_cosine: 0.85,
            gain_per_s: 1.0,
            max_speed_m_s: 0.3,
            max_turn_rate_rad_s: 1.5,
            drive: Drive::Holonomic,
        }
    }
}

impl ApproachConfig {
    /// Checks every field's range.
    ///
    /// # Errors
    /// [`ServoError::Config`] naming the field.
    pub fn validate(&self) -> Result<(), ServoError> {
        let check = |field: &'static str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(ServoError::Config {
                    field,
                    value: v,
                    message: "outside its allowed range (see ApproachConfig)",
                })
            }
        };
        check("approach.stop_range_m", self.stop_range_m, 0.0, 10.0)?;
        check("approach.min_cosine", f64::from(self.min_cosine), -1.0, 1.0)?;
        check("approach.gain_per_s", self.gain_per_s, 1e-6, 100.0)?;
        check("approach.max_speed_m_s", self.max_speed_m_s, 1e-6, 10.0)?;
        check(
            "approach.max_turn_rate_rad_s",
            self.max_turn_rate_rad_s,
            1e-6,
            100.0,
        )
    }
}

/// The object approached: its label and fused feature (the graph object's).
#[derive(Clone, Debug, PartialEq)]
pub struct ApproachTarget {
    /// Label.
    pub label: String,
    /// Feature (any scale; compared by cosine).
    pub feature: Vec<f32>,
}

/// What one approach step decided.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ApproachStep {
    /// Drive so (base frame).
    Move {
        /// The command.
        twist: Twist,
        /// The object's bearing (rad, base frame).
        bearing_rad: f64,
        /// Its range, when reported (m).
        range_m: Option<f64>,
    },
    /// The object is within the stop range.
    Arrived {
        /// Its range (m).
        range_m: f64,
    },
    /// No detection is the object.
    NotSeen,
}

/// One control step of the approach.
///
/// # Arguments
/// `obs` — the live observation (base frame); `target` — the object; `cfg` — the settings.
///
/// # Returns
/// The detection with the highest cosine among those with the object's label and a cosine of at
/// least `min_cosine` (ties: the nearer) is the object. Within `stop_range_m` → `Arrived`;
/// otherwise a command toward it with speed `min(max, gain · (range − stop))` (half the limit
/// when no range is reported). Holonomic: the speed along the bearing, no turning. Unicycle:
/// turn toward the bearing (`ω = 2 · bearing`, saturated) and move forward with the speed
/// scaled by `max(0, cos bearing)`.
///
/// # Complexity
/// O(keypoints · d).
pub fn approach_step(
    obs: &Observation,
    target: &ApproachTarget,
    cfg: &ApproachConfig,
) -> ApproachStep {
    let mut best: Option<(f32, f64, usize)> = None;
    for (i, k) in obs.keypoints.iter().enumerate() {
        if !k.label.eq_ignore_ascii_case(&target.label) {
            continue;
        }
        let c = cosine(&k.feature, &target.feature);
        if !c.is_finite() || c < cfg.min_cosine {
            continue;
        }
        let range = k.range_m.unwrap_or(f64::INFINITY);
        let better = match best {
            None => true,
            Some((bc, br, _)) => c > bc || (c == bc && range < br),
        };
        if better {
            best = Some((c, range, i));
        }
    }
    let Some((_, _, i)) = best else {
        return ApproachStep::NotSeen;
    };
    let k = &obs.keypoints[i];
    if let Some(r) = k.range_m
        && r <= cfg.stop_range_m
    {
        return ApproachStep::Arrived { range_m: r };
    }
    let speed = match k.range_m {
        Some(r) => (cfg.gain_per_s * (r - cfg.stop_range_m)).min(cfg.max_speed_m_s),
        None => cfg.max_speed_m_s / 2.0,
    };
    let b = k.bearing_rad;
    let twist = match cfg.drive {
        Drive::Holonomic => Twist {
            linear_x_m_s: speed * b.cos(),
            linear_y_m_s: speed * b.sin(),
            angular_z_rad_s: 0.0,
        },
        Drive::Unicycle => Twist {
            linear_x_m_s: speed * b.cos().max(0.0),
            linear_y_m_s: 0.0,
            angular_z_rad_s: (2.0 * b).clamp(-cfg.max_turn_rate_rad_s, cfg.max_turn_rate_rad_s),
        },
    };
    ApproachStep::Move {
        twist,
        bearing_rad: b,
        range_m: k.range_m,
    }
}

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

/// `twist`'s translation turned by `angle_rad` (base frame, counter-clockwise); the turn rate
/// is kept.
pub fn rotate(twist: &Twist, angle_rad: f64) -> Twist {
    let (s, c) = angle_rad.sin_cos();
    Twist {
        linear_x_m_s: c * twist.linear_x_m_s - s * twist.linear_y_m_s,
        linear_y_m_s: s * twist.linear_x_m_s + c * twist.linear_y_m_s,
        angular_z_rad_s: twist.angular_z_rad_s,
    }
}

/// What [`FinalApproach::step`] tells the base to do for the next control period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ApproachAction {
    /// Drive so (base frame) for one period; report on the next call whether it was blocked.
    Move(Twist),
    /// The object is out of view: stand still for one period (the approach's clock runs).
    Wait,
    /// The approach is over; stop. Every later call answers the same.
    End(ApproachEnd),
}

/// The final approach as a state machine, one observation per control period (beyond the
/// paper; the module docs): [`approach_step`] toward the object, with the rules around it —
///
/// - **not seen**: [`UNSEEN_STEPS`] observations in a row without the object end it
///   [`ApproachEnd::NotSeen`]; before that the base waits ([`ApproachAction::Wait`]);
/// - **blocked** (a bumper's reaction: the robot learns only that a step was blocked): after a
///   blocked move the command is turned by the next of [`DEFLECTIONS_RAD`] and kept so for
///   [`DEFLECT_STEPS`] moves while they move; the approach ends [`ApproachEnd::Blocked`] when
///   every deflection was blocked in a row;
/// - **no progress**: it ends [`ApproachEnd::Blocked`] when the object's range has not shrunk by
///   [`PROGRESS_M`] for more than [`NO_PROGRESS_S`];
/// - **timeout**: it ends [`ApproachEnd::Timeout`] after `ceil(`[`APPROACH_TIMEOUT_S`]` / dt)`
///   moves and waits.
///
/// Pure: no clock, no I/O. Time is the step index × `dt_s` (counted, never summed), so a robot
/// driving it at its control rate and the simulator (`opg_sim::objnav::approach_object`) take
/// the same decisions for the same observations.
#[derive(Clone, Debug)]
pub struct FinalApproach {
    target: ApproachTarget,
    cfg: ApproachConfig,
    dt_s: f64,
    max_steps: usize,
    /// Moves and waits returned so far: the index of the next period.
    steps: usize,
    /// Observations in a row without the object.
    unseen: usize,
    /// Moves in a row that were blocked.
    blocked: usize,
    /// The deflection in force: its index in [`DEFLECTIONS_RAD`] and the moves it is kept for.
    deflection: Option<(usize, usize)>,
    /// The least range seen, bettered by [`PROGRESS_M`] last at step `best_step`.
    best_range_m: f64,
    best_step: usize,
    /// Whether the last action returned was a move (its blocked feedback is due).
    moved: bool,
    end: Option<ApproachEnd>,
}

impl FinalApproach {
    /// An approach to `target` with `cfg` (its `drive` the base's kinematics) at a control
    /// period of `dt_s`.
    ///
    /// # Errors
    /// [`ServoError::Config`] for a bad `cfg` ([`ApproachConfig::validate`]) or a `dt_s` that
    /// is not positive.
    pub fn new(
        target: ApproachTarget,
        cfg: &ApproachConfig,
        dt_s: f64,
    ) -> Result<Self, ServoError> {
        cfg.validate()?;
        // Positive; an infinite period (a vanishing control rate) times out at once.
        if dt_s.is_nan() || dt_s <= 0.0 {
            return Err(ServoError::Config {
                field: "approach.dt_s",
                value: dt_s,
                message: "the control period must be positive",
            });
        }
        Ok(FinalApproach {
            target,
            cfg: *cfg,
            dt_s,
            max_steps: (APPROACH_TIMEOUT_S / dt_s).ceil() as usize,
            steps: 0,
            unseen: 0,
            blocked: 0,
            deflection: None,
            best_range_m: f64::INFINITY,
            best_step: 0,
            moved: false,
            end: None,
        })
    }

    /// One control period: what to do next, given the live observation `obs` (base frame).
    ///
    /// # Arguments
    /// `last_move_blocked` — whether the command returned by the previous call, when it was a
    /// [`ApproachAction::Move`], was blocked by an obstacle (a bumper; a robot without one can
    /// infer it from odometry or pass `false`). Ignored after a wait and on the first call.
    ///
    /// # Returns
    /// The blocked feedback is applied first (it may end the approach
    /// [`ApproachEnd::Blocked`]), then the timeout, then the observation: within the stop range
    /// → [`ApproachEnd::Arrived`]; object not in view → [`ApproachAction::Wait`] or, the
    /// [`UNSEEN_STEPS`]-th time in a row, [`ApproachEnd::NotSeen`]; otherwise
    /// [`ApproachAction::Move`] with [`approach_step`]'s command, turned by the deflection in
    /// force, unless there was no progress for [`NO_PROGRESS_S`] ([`ApproachEnd::Blocked`]).
    /// Once ended, every call returns the same [`ApproachAction::End`].
    ///
    /// # Complexity
    /// O(keypoints · d), as [`approach_step`].
    pub fn step(&mut self, obs: &Observation, last_move_blocked: bool) -> ApproachAction {
        if let Some(end) = self.end {
            return ApproachAction::End(end);
        }
        if std::mem::take(&mut self.moved) {
            if last_move_blocked {
                self.blocked += 1;
                if self.blocked > DEFLECTIONS_RAD.len() {
                    return self.finish(ApproachEnd::Blocked);
                }
                self.deflection = Some((self.blocked - 1, DEFLECT_STEPS));
            } else {
                self.blocked = 0;
                self.deflection = match self.deflection {
                    Some((k, n)) if n > 1 => Some((k, n - 1)),
                    _ => None,
                };
            }
        }
        if self.steps >= self.max_steps {
            return self.finish(ApproachEnd::Timeout);
        }
        let step = self.steps;
        match approach_step(obs, &self.target, &self.cfg) {
            ApproachStep::Arrived { .. } => self.finish(ApproachEnd::Arrived),
            ApproachStep::NotSeen => {
                self.unseen += 1;
                if self.unseen >= UNSEEN_STEPS {
                    return self.finish(ApproachEnd::NotSeen);
                }
                self.steps += 1;
                ApproachAction::Wait
            }
            ApproachStep::Move { twist, range_m, .. } => {
                self.unseen = 0;
                if let Some(r) = range_m
                    && r < self.best_range_m - PROGRESS_M
                {
                    (self.best_range_m, self.best_step) = (r, step);
                }
                if (step - self.best_step) as f64 * self.dt_s > NO_PROGRESS_S {
                    return self.finish(ApproachEnd::Blocked);
                }
                let cmd = match self.deflection {
                    Some((k, _)) => rotate(&twist, DEFLECTIONS_RAD[k]),
                    None => twist,
                };
                self.steps += 1;
                self.moved = true;
                ApproachAction::Move(cmd)
            }
        }
    }

    fn finish(&mut self, end: ApproachEnd) -> ApproachAction {
        self.end = Some(end);
        ApproachAction::End(end)
    }

    /// Moves and waits returned so far (control periods the approach has run).
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The approach's time so far: [`Self::steps`] × the control period (s).
    pub fn elapsed_s(&self) -> f64 {
        self.steps as f64 * self.dt_s
    }

    /// How it ended, once it has.
    pub fn end(&self) -> Option<ApproachEnd> {
        self.end
    }

    /// The object approached.
    pub fn target(&self) -> &ApproachTarget {
        &self.target
    }

    /// The control period (s).
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opg_core::observation::Keypoint;

    fn kp(label: &str, bearing: f64, range: Option<f64>, feature: Vec<f32>) -> Keypoint {
        Keypoint {
            bearing_rad: bearing,
            range_m: range,
            label: label.into(),
            feature,
            confidence: 1.0,
            object: None,
        }
    }

    fn obs(keypoints: Vec<Keypoint>) -> Observation {
        Observation {
            fov_rad: std::f64::consts::TAU,
            keypoints,
        }
    }

    fn target() -> ApproachTarget {
        ApproachTarget {
            label: "mug".into(),
            feature: vec![1.0, 0.0, 0.0],
        }
    }

    #[test]
    fn drives_toward_the_matching_instance_not_the_other_one() {
        // Another mug (a different instance: cosine 0.6) straight ahead, ours to the left.
        let o = obs(vec![
            kp("mug", 0.0, Some(2.0), vec![0.6, 0.8, 0.0]),
            kp("mug", 1.0, Some(3.0), vec![0.97, 0.2, 0.1]),
            kp("book", -1.0, Some(1.0), vec![1.0, 0.0, 0.0]),
        ]);
        let ApproachStep::Move {
            twist, bearing_rad, ..
        } = approach_step(&o, &target(), &ApproachConfig::default())
        else {
            panic!("expected a move");
        };
        assert_eq!(bearing_rad, 1.0);
        let heading = twist.linear_y_m_s.atan2(twist.linear_x_m_s);
        assert!((heading - 1.0).abs() < 1e-9);
        let speed = twist.linear_x_m_s.hypot(twist.linear_y_m_s);
        assert!(
            (speed - 0.3).abs() < 1e-9,
            "saturated at the limit: {speed}"
        );
    }

    #[test]
    fn slows_near_and_stops_within_the_stop_range() {
        let cfg = ApproachConfig::default();
        let near = obs(vec![kp("mug", 0.0, Some(0.7), vec![1.0, 0.0, 0.0])]);
        let ApproachStep::Move { twist, .. } = approach_step(&near, &target(), &cfg) else {
            panic!("expected a move");
        };
        assert!((twist.linear_x_m_s - 0.1).abs() < 1e-9);
        let there = obs(vec![kp("mug", 0.3, Some(0.55), vec![1.0, 0.0, 0.0])]);
        assert_eq!(
            approach_step(&there, &target(), &cfg),
            ApproachStep::Arrived { range_m: 0.55 }
        );
    }

    #[test]
    fn not_seen_without_a_similar_detection_of_the_label() {
        let o = obs(vec![
            kp("mug", 0.0, Some(2.0), vec![0.0, 1.0, 0.0]),
            kp("cup", 0.0, Some(2.0), vec![1.0, 0.0, 0.0]),
        ]);
        assert_eq!(
            approach_step(&o, &target(), &ApproachConfig::default()),
            ApproachStep::NotSeen
        );
    }

    #[test]
    fn unicycle_turns_first_when_the_object_is_behind() {
        let cfg = ApproachConfig {
            drive: Drive::Unicycle,
            ..ApproachConfig::default()
        };
        let o = obs(vec![kp("mug", 3.0, Some(2.0), vec![1.0, 0.0, 0.0])]);
        let ApproachStep::Move { twist, .. } = approach_step(&o, &target(), &cfg) else {
            panic!("expected a move");
        };
        assert_eq!(twist.linear_x_m_s, 0.0);
        assert_eq!(twist.angular_z_rad_s, 1.5);
    }

    #[test]
    fn bad_settings_are_named() {
        let cfg = ApproachConfig {
            max_speed_m_s: f64::NAN,
            ..ApproachConfig::default()
        };
        let e = cfg.validate().unwrap_err().to_string();
        assert!(e.contains("max_speed_m_s"), "{e}");
    }
    fn mug_at(bearing: f64, range: f64) -> Observation {
        obs(vec![kp("mug", bearing, Some(range), vec![1.0, 0.0, 0.0])])
    }

    fn approach(dt_s: f64) -> FinalApproach {
        FinalApproach::new(target(), &ApproachConfig::default(), dt_s).unwrap()
    }

    fn twist_of(a: ApproachAction) -> Twist {
        match a {
            ApproachAction::Move(t) => t,
            other => panic!("expected a move, got {other:?}"),
        }
    }

    #[test]
    fn final_approach_arrives_within_the_stop_range_and_stays_ended() {
        let mut fa = approach(0.1);
        assert!(matches!(
            fa.step(&mug_at(0.0, 2.0), false),
            ApproachAction::Move(_)
        ));
        assert!(matches!(
            fa.step(&mug_at(0.0, 1.0), false),
            ApproachAction::Move(_)
        ));
        let arrived = ApproachAction::End(ApproachEnd::Arrived);
        assert_eq!(fa.step(&mug_at(0.2, 0.55), false), arrived);
        assert_eq!(fa.end(), Some(ApproachEnd::Arrived));
        assert_eq!(fa.steps(), 2);
        // Ended: whatever comes next.
        assert_eq!(fa.step(&mug_at(0.0, 5.0), true), arrived);
        assert_eq!(fa.step(&obs(vec![]), false), arrived);
        assert_eq!(fa.steps(), 2);
    }

    #[test]
    fn final_approach_waits_then_ends_not_seen_after_unseen_steps() {
        let mut fa = approach(0.1);
        let empty = obs(vec![]);
        for _ in 1..UNSEEN_STEPS {
            assert_eq!(fa.step(&empty, false), ApproachAction::Wait);
        }
        // Seeing it again restarts the count.
        assert!(matches!(
            fa.step(&mug_at(0.0, 3.0), false),
            ApproachAction::Move(_)
        ));
        for _ in 1..UNSEEN_STEPS {
            assert_eq!(fa.step(&empty, false), ApproachAction::Wait);
        }
        assert_eq!(
            fa.step(&empty, false),
            ApproachAction::End(ApproachEnd::NotSeen)
        );
        assert_eq!(fa.steps(), 2 * (UNSEEN_STEPS - 1) + 1);
        assert!((fa.elapsed_s() - fa.steps() as f64 * 0.1).abs() < 1e-12);
    }

    #[test]
    fn final_approach_deflects_a_blocked_move_by_the_next_deflection() {
        let mut fa = approach(0.1);
        let seen = mug_at(0.4, 3.0);
        let straight = twist_of(fa.step(&seen, false));
        let ApproachStep::Move { twist, .. } =
            approach_step(&seen, &target(), &ApproachConfig::default())
        else {
            panic!("expected a move");
        };
        assert_eq!(straight, twist);
        let heading = |t: &Twist| t.linear_y_m_s.atan2(t.linear_x_m_s);
        let speed = |t: &Twist| t.linear_x_m_s.hypot(t.linear_y_m_s);
        // Blocked twice: the first, then the second deflection.
        for (k, &angle) in DEFLECTIONS_RAD.iter().enumerate().take(2) {
            let cmd = twist_of(fa.step(&seen, true));
            let turned = heading(&cmd) - heading(&twist);
            assert!((turned - angle).abs() < 1e-9, "{k}: {turned}");
            assert!((speed(&cmd) - speed(&twist)).abs() < 1e-12);
            assert_eq!(cmd.angular_z_rad_s, twist.angular_z_rad_s);
            assert_eq!(cmd, rotate(&twist, angle));
        }
        // The second deflection moves: it is kept for DEFLECT_STEPS moves in all, then the
        // straight command returns.
        for _ in 1..DEFLECT_STEPS {
            assert_eq!(
                twist_of(fa.step(&seen, false)),
                rotate(&twist, DEFLECTIONS_RAD[1])
            );
        }
        assert_eq!(twist_of(fa.step(&seen, false)), twist);
        // A move that moved reset the count: the next blocked one turns by the first again.
        assert_eq!(
            twist_of(fa.step(&seen, true)),
            rotate(&twist, DEFLECTIONS_RAD[0])
        );
    }

    #[test]
    fn final_approach_ends_blocked_when_every_deflection_was_blocked_in_a_row() {
        let mut fa = approach(0.1);
        let seen = mug_at(0.0, 3.0);
        assert!(matches!(fa.step(&seen, false), ApproachAction::Move(_)));
        for _ in 0..DEFLECTIONS_RAD.len() {
            assert!(matches!(fa.step(&seen, true), ApproachAction::Move(_)));
        }
        assert_eq!(fa.steps(), 1 + DEFLECTIONS_RAD.len());
        // The last deflection was blocked, too: over, even though the object is in view.
        assert_eq!(
            fa.step(&seen, true),
            ApproachAction::End(ApproachEnd::Blocked)
        );
        assert_eq!(fa.steps(), 1 + DEFLECTIONS_RAD.len());
    }

    #[test]
    fn final_approach_takes_the_blocked_flag_only_for_a_move() {
        let mut fa = approach(0.1);
        let (seen, empty) = (mug_at(0.0, 3.0), obs(vec![]));
        let straight = twist_of(fa.step(&seen, false));
        assert_eq!(fa.step(&empty, false), ApproachAction::Wait);
        // This flag is about the wait: ignored, the command stays straight.
        assert_eq!(twist_of(fa.step(&seen, true)), straight);
        // This one is about that move: it was blocked. The wait in between keeps the deflection
        // (and the blocked count) for the next move, whatever the flag after the wait says.
        assert_eq!(fa.step(&empty, true), ApproachAction::Wait);
        assert_eq!(
            twist_of(fa.step(&seen, false)),
            rotate(&straight, DEFLECTIONS_RAD[0])
        );
        assert_eq!(
            twist_of(fa.step(&seen, true)),
            rotate(&straight, DEFLECTIONS_RAD[1])
        );
    }

    #[test]
    fn final_approach_times_out_after_the_timeout_in_steps() {
        for dt in [0.1, 0.25, 0.7] {
            let mut fa = approach(dt);
            let max_steps = (APPROACH_TIMEOUT_S / dt).ceil() as usize;
            // Always progressing, never arriving.
            for i in 0..max_steps {
                let a = fa.step(&mug_at(0.0, 1000.0 - 0.06 * i as f64), false);
                assert!(
                    matches!(a, ApproachAction::Move(_)),
                    "dt {dt}, step {i}: {a:?}"
                );
            }
            assert_eq!(
                fa.step(&mug_at(0.0, 900.0), false),
                ApproachAction::End(ApproachEnd::Timeout),
                "dt {dt}"
            );
            assert_eq!(fa.steps(), max_steps);
        }
        assert_eq!((APPROACH_TIMEOUT_S / 0.7).ceil() as usize, 43);
    }

    #[test]
    fn final_approach_takes_the_last_blocked_flag_before_the_timeout() {
        // A period of 6 s: the timeout is 5 periods, the moves of all of them blocked but the
        // first; the fifth move's block is the last deflection's, so the end is Blocked (as the
        // simulator's loop had it: the blocked step ended it before the clock ran out).
        let dt = 6.0;
        assert_eq!((APPROACH_TIMEOUT_S / dt).ceil() as usize, 5);
        let mut fa = approach(dt);
        let at = |k: usize| mug_at(0.0, 3.0 - 0.1 * k as f64);
        assert!(matches!(fa.step(&at(0), false), ApproachAction::Move(_)));
        for k in 1..5 {
            assert!(
                matches!(fa.step(&at(k), true), ApproachAction::Move(_)),
                "{k}"
            );
        }
        assert_eq!(
            fa.step(&at(5), true),
            ApproachAction::End(ApproachEnd::Blocked)
        );
        // The same with the last move free: the clock has run out.
        let mut fa = approach(dt);
        assert!(matches!(fa.step(&at(0), false), ApproachAction::Move(_)));
        for k in 1..5 {
            assert!(
                matches!(fa.step(&at(k), true), ApproachAction::Move(_)),
                "{k}"
            );
        }
        assert_eq!(
            fa.step(&at(5), false),
            ApproachAction::End(ApproachEnd::Timeout)
        );
    }

    #[test]
    fn final_approach_ends_blocked_without_progress() {
        let dt = 0.1;
        // The first step index whose time since the best range exceeds NO_PROGRESS_S.
        let last = (0..).find(|&k| k as f64 * dt > NO_PROGRESS_S).unwrap();
        assert_eq!(last, 41);
        let mut fa = approach(dt);
        // Jitter below PROGRESS_M is no progress.
        for k in 0..last {
            let r = 2.0 - 0.04 * (k % 2) as f64;
            assert!(
                matches!(fa.step(&mug_at(0.0, r), false), ApproachAction::Move(_)),
                "{k}"
            );
        }
        assert_eq!(
            fa.step(&mug_at(0.0, 1.96), false),
            ApproachAction::End(ApproachEnd::Blocked)
        );
        // Progress restarts the clock.
        let mut fa = approach(dt);
        for _ in 0..last {
            assert!(matches!(
                fa.step(&mug_at(0.0, 2.0), false),
                ApproachAction::Move(_)
            ));
        }
        assert!(matches!(
            fa.step(&mug_at(0.0, 1.9), false),
            ApproachAction::Move(_)
        ));
        for _ in 0..last - 1 {
            assert!(matches!(
                fa.step(&mug_at(0.0, 1.9), false),
                ApproachAction::Move(_)
            ));
        }
        assert_eq!(
            fa.step(&mug_at(0.0, 1.9), false),
            ApproachAction::End(ApproachEnd::Blocked)
        );
    }

    #[test]
    fn final_approach_rejects_bad_settings_and_periods() {
        for dt in [0.0, -0.1, f64::NAN] {
            let e = FinalApproach::new(target(), &ApproachConfig::default(), dt).unwrap_err();
            assert!(e.to_string().contains("dt_s"), "{e}");
        }
        let cfg = ApproachConfig {
            gain_per_s: 0.0,
            ..ApproachConfig::default()
        };
        let e = FinalApproach::new(target(), &cfg, 0.1).unwrap_err();
        assert!(e.to_string().contains("gain_per_s"), "{e}");
    }
}
