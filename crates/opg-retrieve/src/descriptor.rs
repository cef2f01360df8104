//! The semantic panoramic descriptor (paper §III-D.2, design.md §4.4): `N` angular bins, each the
//! weighted sum of the projected features of the keypoints seen in it, the whole L2-normalised.

use crate::{DescriptorConfig, Projection, RetrieveError};
use opg_core::observation::{Keypoint, ObservationError, validate_keypoints};
use std::f64::consts::TAU;

/// A descriptor: `bins × dim` f32, bin-major, unit L2 norm. Bin `b` is centred on bearing
/// `b · 2π/bins` of the frame the keypoints were given in (world for a node snapshot, base for a
/// live observation); see [`crate::kernels::shift_scores`] for how the two are compared.
#[derive(Clone, Debug, PartialEq)]
pub struct Descriptor {
    bins: usize,
    dim: usize,
    values: Vec<f32>,
}

/// How far from unit norm a stored descriptor may be (f32 rounding of a normalised vector is
/// ~1e-7; anything larger means corruption or another normalisation).
const NORM_TOLERANCE: f64 = 1e-3;

impl Descriptor {
    /// Builds the descriptor of a set of keypoints. The same function serves graph nodes
    /// (snapshot, world bearings) and live observations (base bearings).
    ///
    /// Each keypoint's feature is projected (`projection`), normalised (so every object casts one
    /// vote whatever its projected norm), weighted (confidence, optional range), and added to
    /// its nearest bin, or split linearly between its two nearest bin centres with
    /// `cfg.soft_binning`. The result is L2-normalised so that a dot product is the cosine of the
    /// paper's `cos(s_query, s_i)`.
    ///
    /// Arguments: `keypoints` (bearings in (−π, π], features of `projection.feature_dim()`),
    /// `cfg`, and the projection made from `cfg`.
    ///
    /// Returns: the descriptor, or an error when there are no keypoints, a keypoint is invalid
    /// (wrong feature dimension, non-finite value; named by index), the projection is not
    /// `cfg`'s, or no keypoint has weight.
    ///
    /// Complexity: O(K · D · d) for K keypoints.
    pub fn build(
        keypoints: &[Keypoint],
        cfg: &DescriptorConfig,
        projection: &Projection,
    ) -> Result<Self, RetrieveError> {
        cfg.validate()?;
        projection.check(cfg)?;
        if keypoints.is_empty() {
            return Err(ObservationError::Empty.into());
        }
        validate_keypoints(keypoints, projection.feature_dim())?;
        let (bins, dim) = (cfg.bins, cfg.dim);
        let mut acc = vec![0.0f64; bins * dim];
        let mut projected = vec![0.0f32; dim];
        for k in keypoints {
            let mut w = 1.0f64;
            if cfg.confidence_weighting {
                w *= f64::from(k.confidence);
            }
            if let Some(half) = cfg.range_half_weight_m {
                w *= match k.range_m {
                    Some(r) => 1.0 / (1.0 + r / half),
                    None => 0.5,
                };
            }
            projection.project_into(&k.feature, &mut projected);
            let norm = projected
                .iter()
                .map(|x| f64::from(*x) * f64::from(*x))
                .sum::<f64>()
                .sqrt();
            if w <= 0.0 || norm == 0.0 || !norm.is_finite() {
                continue;
            }
            let u = (k.bearing_rad / (TAU / bins as f64)).rem_euclid(bins as f64);
            let mut add = |bin: usize, share: f64| {
                let row = &mut acc[(bin % bins) * dim..(bin % bins + 1) * dim];
                for (a, p) in row.iter_mut().zip(&projected) {
                    *a += share * w * f64::from(*p) / norm;
                }
            };
            if cfg.soft_binning {
                let lo = u.floor();
                let frac = u - lo;
                add(lo as usize, 1.0 - frac);
                add(lo as usize + 1, frac);
            } else {
                add(u.round() as usize, 1.0);
            }
        }
        let total = acc.iter().map(|x| x * x).sum::<f64>().sqrt();
        if total == 0.0 || !total.is_finite() {
            return Err(RetrieveError::Degenerate {
                keypoints: keypoints.len(),
            });
        }
        Ok(Self {
            bins,
            dim,
            values: acc.iter().map(|x| (x / total) as f32).collect(),
        })
    }

    /// Rebuilds a descriptor from stored values (a graph file), checking the shape
    /// (`bins · dim` values, `bins ≥ 4`, `dim ≥ 1`), that every value is finite and that the norm
    /// is 1 (within 1e-3).
    pub fn from_raw(bins: usize, dim: usize, values: Vec<f32>) -> Result<Self, RetrieveError> {
        let err = |problem: String| RetrieveError::Raw {
            bins,
            dim,
            len: values.len(),
            problem,
        };
        if !(4..=crate::config::MAX_BINS).contains(&bins)
            || !(1..=crate::config::MAX_DIM).contains(&dim)
        {
            return Err(err("bins must be in [4, 720] and dim in [1, 1024]".into()));
        }
        if bins.checked_mul(dim) != Some(values.len()) {
            return Err(err(format!("expected bins × dim = {} values", bins * dim)));
        }
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(err(format!("value {i} is {} (not finite)", values[i])));
        }
        let norm = values
            .iter()
            .map(|x| f64::from(*x) * f64::from(*x))
            .sum::<f64>()
            .sqrt();
        if (norm - 1.0).abs() > NORM_TOLERANCE {
            return Err(err(format!(
                "L2 norm is {norm}, a descriptor has norm 1 (corrupt or not built by \
                 Descriptor::build)"
            )));
        }
        Ok(Self { bins, dim, values })
    }

    /// A descriptor of any norm from values already checked by the crate (the joint descriptor
    /// of the structure channel, whose norm is below 1 when a channel is absent).
    pub(crate) fn from_raw_unnormalised(bins: usize, dim: usize, values: Vec<f32>) -> Self {
        debug_assert_eq!(values.len(), bins * dim);
        Self { bins, dim, values }
    }

    /// Angular bins `N`.
    pub fn bins(&self) -> usize {
        self.bins
    }

    /// Projected dimension `d`.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The raw values, bin-major (`values[b · dim + j]`), for storing in a graph file.
    pub fn as_raw(&self) -> &[f32] {
        &self.values
    }

    /// The raw values, by value.
    pub fn into_raw(self) -> Vec<f32> {
        self.values
    }

    /// The best circular shift against `node`: `(score, heading_rad)` where `heading_rad` is
    /// the yaw of this (query, base-frame) descriptor's frame in `node`'s (world) frame; see
    /// [`crate::kernels::shift_scores`]. Errors when the shapes differ.
    ///
    /// Complexity: O(N² · d).
    pub fn best_shift_against(&self, node: &Descriptor) -> Result<(f32, f64), RetrieveError> {
        if (self.bins, self.dim) != (node.bins, node.dim) {
            return Err(RetrieveError::Shape {
                bins: self.bins,
                dim: self.dim,
                index_bins: node.bins,
                index_dim: node.dim,
            });
        }
        let mut scores = vec![0.0; self.bins];
        crate::kernels::shift_scores(&self.values, &node.values, self.bins, self.dim, &mut scores);
        let (_, s, h) = crate::kernels::best_shift(&scores);
        Ok((s, h))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kp(bearing_rad: f64, feature: Vec<f32>) -> Keypoint {
        Keypoint {
            bearing_rad,
            range_m: Some(2.0),
            label: "chair".into(),
            feature,
            confidence: 1.0,
            object: None,
        }
    }

    fn setup() -> (DescriptorConfig, Projection) {
        let cfg = DescriptorConfig {
            bins: 12,
            dim: 4,
            ..DescriptorConfig::default()
        };
        let p = Projection::new(8, &cfg).unwrap();
        (cfg, p)
    }

    #[test]
    fn unit_norm_and_soft_split() {
        let (cfg, p) = setup();
        let f = vec![1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        // A quarter of the way from bin 1 to bin 2 (bins are 30°).
        let d = Descriptor::build(&[kp(37.5f64.to_radians(), f.clone())], &cfg, &p).unwrap();
        let energy = |b: usize| -> f32 { d.as_raw()[b * 4..b * 4 + 4].iter().map(|x| x * x).sum() };
        assert!((energy(1).sqrt() / energy(2).sqrt() - 3.0).abs() < 1e-4);
        let total: f32 = (0..12).map(energy).sum();
        assert!((total - 1.0).abs() < 1e-5);
        // Hard binning: all in bin 1.
        let hard = DescriptorConfig {
            soft_binning: false,
            ..cfg.clone()
        };
        let d = Descriptor::build(&[kp(37.5f64.to_radians(), f)], &hard, &p).unwrap();
        let e1: f32 = d.as_raw()[4..8].iter().map(|x| x * x).sum();
        assert!((e1 - 1.0).abs() < 1e-5);
    }

    #[test]
    fn bearing_pi_and_minus_pi_agree() {
        let (cfg, p) = setup();
        let f = vec![0.0, 1.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0];
        let a = Descriptor::build(&[kp(std::f64::consts::PI, f.clone())], &cfg, &p).unwrap();
        let b = Descriptor::build(&[kp(-std::f64::consts::PI, f)], &cfg, &p).unwrap();
        for (x, y) in a.as_raw().iter().zip(b.as_raw()) {
            assert!((x - y).abs() < 1e-6);
        }
    }

    #[test]
    fn bad_input_is_a_clear_error() {
        let (cfg, p) = setup();
        let e = Descriptor::build(&[], &cfg, &p).unwrap_err();
        assert_eq!(e, RetrieveError::Observation(ObservationError::Empty));
        assert!(e.to_string().contains("no keypoints"), "{e}");
        let e = Descriptor::build(&[kp(0.0, vec![1.0; 8]), kp(0.0, vec![1.0; 5])], &cfg, &p)
            .unwrap_err();
        assert!(e.to_string().contains("keypoint 1"), "{e}");
        assert!(e.to_string().contains("5 values"), "{e}");
        let mut zero = kp(0.0, vec![1.0; 8]);
        zero.confidence = 0.0;
        assert_eq!(
            Descriptor::build(&[zero], &cfg, &p),
            Err(RetrieveError::Degenerate { keypoints: 1 })
        );
        let other = DescriptorConfig {
            projection_seed: 9,
            ..cfg
        };
        assert!(matches!(
            Descriptor::build(&[kp(0.0, vec![1.0; 8])], &other, &p),
            Err(RetrieveError::ProjectionMismatch { .. })
        ));
    }

    #[test]
    fn raw_round_trip_and_checks() {
        let (cfg, p) = setup();
        let d = Descriptor::build(&[kp(0.3, vec![0.5; 8])], &cfg, &p).unwrap();
        let back = Descriptor::from_raw(12, 4, d.as_raw().to_vec()).unwrap();
        assert_eq!(back, d);
        assert!(Descriptor::from_raw(12, 4, vec![0.0; 47]).is_err());
        let e = Descriptor::from_raw(12, 4, vec![0.0; 48]).unwrap_err();
        assert!(e.to_string().contains("norm"), "{e}");
        let mut v = d.clone().into_raw();
        v[3] = f32::NAN;
        assert!(
            Descriptor::from_raw(12, 4, v)
                .unwrap_err()
                .to_string()
                .contains("value 3")
        );
        assert!(Descriptor::from_raw(usize::MAX, 2, vec![]).is_err());
    }
}
