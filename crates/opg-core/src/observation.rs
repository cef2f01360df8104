//! Panoramic semantic keypoints: what the robot sees from one place, and what a navigation node
//! remembers (its snapshot). Shared by node localisation (`opg-retrieve`, paper §III-D.2) and the
//! servo law (`opg-servo`, §III-D.3), and read from observation files (`docs/observation-format.md`).
//!
//! A keypoint is one object seen from a viewpoint: its bearing (rad, counter-clockwise from the
//! frame's x axis, wrapped to (−π, π]), optional range (m), label and feature. An [`Observation`]
//! is in the robot's **base** frame (REP-103: x forward, y left); a node snapshot uses the same
//! type with bearings in the **world** frame.

use crate::ObjectId;
use serde::{Deserialize, Serialize};

/// One object seen from a viewpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Keypoint {
    /// Bearing (rad), counter-clockwise from the frame's x axis, in (−π, π].
    pub bearing_rad: f64,
    /// Range (m), when the sensor reports one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range_m: Option<f64>,
    /// The detector's (or the fused object's) label.
    pub label: String,
    /// The feature, L2-normalised, of the graph's feature dimension.
    pub feature: Vec<f32>,
    /// Detection confidence in [0, 1] (1 for a snapshot of mapped objects).
    #[serde(default = "one")]
    pub confidence: f32,
    /// The graph object this keypoint is (snapshots; `None` for live detections).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object: Option<ObjectId>,
}

fn one() -> f32 {
    1.0
}

fn full_circle() -> f64 {
    std::f64::consts::TAU
}

/// A panoramic observation in the robot's base frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Observation {
    /// The sensor's horizontal field of view (rad), centred on the base x axis; 2π = panoramic.
    #[serde(default = "full_circle")]
    pub fov_rad: f64,
    /// The keypoints seen.
    pub keypoints: Vec<Keypoint>,
}

/// What is wrong with an observation or a snapshot. Each names the keypoint.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ObservationError {
    /// Nothing was seen.
    #[error("the observation has no keypoints; localisation and servoing need at least one")]
    Empty,
    /// A feature of the wrong dimension.
    #[error(
        "keypoint {index} ({label:?}): feature has {len} values, the graph's dimension is {expected}"
    )]
    FeatureDim {
        /// Position in the keypoint list.
        index: usize,
        /// Its label.
        label: String,
        /// Its feature's length.
        len: usize,
        /// The dimension expected.
        expected: usize,
    },
    /// A NaN or infinity, or a value out of its range.
    #[error("keypoint {index} ({label:?}): {field} = {value} is {problem}")]
    BadValue {
        /// Position in the keypoint list.
        index: usize,
        /// Its label.
        label: String,
        /// Which field.
        field: &'static str,
        /// The value.
        value: f64,
        /// What is wrong ("not finite", "negative", "outside (−π, π]", …).
        problem: &'static str,
    },
    /// The field of view is not in (0, 2π].
    #[error("fov_rad = {0} must be in (0, 2π]")]
    Fov(f64),
}

/// Checks keypoints: bearings finite and in [−π − 1e-9, π + 1e-9], ranges finite and ≥ 0,
/// confidences in [0, 1], features of `feature_dim` finite values.
pub fn validate_keypoints(
    keypoints: &[Keypoint],
    feature_dim: usize,
) -> Result<(), ObservationError> {
    use std::f64::consts::PI;
    for (index, k) in keypoints.iter().enumerate() {
        let bad = |field, value: f64, problem| ObservationError::BadValue {
            index,
            label: k.label.clone(),
            field,
            value,
            problem,
        };
        if !k.bearing_rad.is_finite() {
            return Err(bad("bearing_rad", k.bearing_rad, "not finite"));
        }
        if k.bearing_rad.abs() > PI + 1e-9 {
            return Err(bad("bearing_rad", k.bearing_rad, "outside (−π, π]"));
        }
        if let Some(r) = k.range_m {
            if !r.is_finite() {
                return Err(bad("range_m", r, "not finite"));
            }
            if r < 0.0 {
                return Err(bad("range_m", r, "negative"));
            }
        }
        let c = f64::from(k.confidence);
        if !(0.0..=1.0).contains(&c) {
            return Err(bad("confidence", c, "outside [0, 1]"));
        }
        if k.feature.len() != feature_dim {
            return Err(ObservationError::FeatureDim {
                index,
                label: k.label.clone(),
                len: k.feature.len(),
                expected: feature_dim,
            });
        }
        if let Some(v) = k.feature.iter().find(|v| !v.is_finite()) {
            return Err(bad("feature", f64::from(*v), "not finite"));
        }
    }
    Ok(())
}

/// Panoramic detections (a recording's, a simulator's or a robot's detector's) as the
/// localiser's and servo's observation (base frame): bearing, range, label, feature and
/// confidence carried over; no object id (a live detection does not know which graph object it
/// is, `Observation`'s convention).
///
/// # Complexity
/// O(n·d).
pub fn observation_from_detections(
    detections: &[crate::recording::Detection],
    fov_rad: f64,
) -> Observation {
    Observation {
        fov_rad,
        keypoints: detections
            .iter()
            .map(|d| Keypoint {
                // f32 → f64 can land a hair outside (−π, π]; wrap again.
                bearing_rad: crate::geometry::wrap_angle(f64::from(d.bearing_rad)),
                range_m: d.range_m.map(f64::from),
                label: d.label.clone(),
                feature: d.feature.clone(),
                confidence: d.confidence.clamp(0.0, 1.0),
                object: None,
            })
            .collect(),
    }
}

impl Observation {
    /// Checks the observation against the graph's feature dimension: at least one keypoint,
    /// the field of view in (0, 2π], and [`validate_keypoints`].
    pub fn validate(&self, feature_dim: usize) -> Result<(), ObservationError> {
        if !(self.fov_rad > 0.0 && self.fov_rad <= std::f64::consts::TAU + 1e-9) {
            return Err(ObservationError::Fov(self.fov_rad));
        }
        if self.keypoints.is_empty() {
            return Err(ObservationError::Empty);
        }
        validate_keypoints(&self.keypoints, feature_dim)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kp(bearing_rad: f64, dim: usize) -> Keypoint {
        Keypoint {
            bearing_rad,
            range_m: Some(2.0),
            label: "mug".into(),
            feature: vec![0.5; dim],
            confidence: 0.9,
            object: None,
        }
    }

    #[test]
    fn validate_names_the_keypoint_and_field() {
        let mut o = Observation {
            fov_rad: std::f64::consts::TAU,
            keypoints: vec![kp(0.1, 4), kp(4.0, 4)],
        };
        let e = o.validate(4).unwrap_err();
        assert!(e.to_string().contains("keypoint 1"), "{e}");
        assert!(e.to_string().contains("bearing_rad"), "{e}");
        o.keypoints[1] = kp(0.2, 3);
        assert!(matches!(
            o.validate(4),
            Err(ObservationError::FeatureDim {
                index: 1,
                len: 3,
                expected: 4,
                ..
            })
        ));
        o.keypoints.truncate(1);
        assert_eq!(o.validate(4), Ok(()));
        o.keypoints.clear();
        assert_eq!(o.validate(4), Err(ObservationError::Empty));
    }

    #[test]
    fn json_defaults_and_unknown_fields() {
        let o: Observation = serde_json::from_str(
            r#"{"keypoints": [{"bearing_rad": 0.5, "label": "sofa", "feature": [1.0, 0.0]}]}"#,
        )
        .unwrap();
        assert_eq!(o.fov_rad, std::f64::consts::TAU);
        assert_eq!(o.keypoints[0].confidence, 1.0);
        assert_eq!(o.keypoints[0].range_m, None);
        assert!(
            serde_json::from_str::<Observation>(r#"{"keypoints": [], "heading": 1.0}"#).is_err()
        );
    }
}
