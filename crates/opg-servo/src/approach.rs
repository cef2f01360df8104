//! Final approach to a queried object (beyond the paper). The paper navigates to "the retrieved
//! graph node" (§IV-B) — the closest navigation node that sees the object — and stops there; in
//! a sparse graph that node is often more than a metre from the object (evaluation.md's E2
//! success radius). The approach closes that gap with the same sensing the servo uses: it finds
//! the object in the live observation by label and feature (the fused object's feature, as the
//! snapshot matching does) and drives straight at it until it is within
//! [`ApproachConfig::stop_range_m`].
//!
//! A pure function of (observation, target, configuration), like [`crate::servo_step`]; the
//! caller decides what to do when the object is not in view or the way is blocked.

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
}
