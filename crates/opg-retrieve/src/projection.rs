//! The seeded random projection of features to the descriptor dimension (design.md §4.4: "keep
//! descriptors compact"). Graph nodes and live observations must use the same one; it is fully
//! determined by the feature dimension, `dim` and `projection_seed`, so a graph only stores those.

use crate::{DescriptorConfig, RetrieveError};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// A `dim × feature_dim` matrix with orthonormal rows: Gaussian rows (ChaCha8 seeded with the
/// configuration's seed) orthonormalised by modified Gram–Schmidt in f64.
///
/// Orthonormal rather than raw Gaussian rows so that no direction of the feature space is
/// counted twice and the projection of a unit feature never exceeds norm 1.
#[derive(Clone, Debug, PartialEq)]
pub struct Projection {
    feature_dim: usize,
    dim: usize,
    seed: u64,
    /// Row-major, `dim` rows of `feature_dim`.
    rows: Vec<f32>,
}

impl Projection {
    /// Builds the projection for features of `feature_dim` values under `cfg`.
    ///
    /// Errors: `cfg` invalid, or `cfg.dim > feature_dim` (orthonormal rows need `d ≤ D`).
    ///
    /// Complexity: O(d² · D).
    pub fn new(feature_dim: usize, cfg: &DescriptorConfig) -> Result<Self, RetrieveError> {
        cfg.validate()?;
        if feature_dim == 0 || cfg.dim > feature_dim {
            return Err(RetrieveError::Config {
                field: "dim",
                value: format!("{} (feature dimension {feature_dim})", cfg.dim),
                problem: "must be ≤ the feature dimension, which must be ≥ 1",
            });
        }
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.projection_seed);
        let mut rows64: Vec<Vec<f64>> = Vec::with_capacity(cfg.dim);
        while rows64.len() < cfg.dim {
            let mut v: Vec<f64> = (0..feature_dim)
                .map(|_| rng.sample::<f64, _>(StandardNormal))
                .collect();
            for r in &rows64 {
                let p: f64 = v.iter().zip(r).map(|(a, b)| a * b).sum();
                for (a, b) in v.iter_mut().zip(r) {
                    *a -= p * b;
                }
            }
            let n = v.iter().map(|a| a * a).sum::<f64>().sqrt();
            // A draw (almost) inside the span of the rows so far: draw again (probability ~0).
            if n > 1e-6 {
                v.iter_mut().for_each(|a| *a /= n);
                rows64.push(v);
            }
        }
        Ok(Self {
            feature_dim,
            dim: cfg.dim,
            seed: cfg.projection_seed,
            rows: rows64.iter().flatten().map(|a| *a as f32).collect(),
        })
    }

    /// The input (feature) dimension `D`.
    pub fn feature_dim(&self) -> usize {
        self.feature_dim
    }

    /// The output (projected) dimension `d`.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The seed it was drawn from.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Writes `P · feature` into `out` (`dim` values).
    ///
    /// Panics when the lengths differ from `feature_dim` / `dim` (callers validate first).
    pub fn project_into(&self, feature: &[f32], out: &mut [f32]) {
        assert_eq!(feature.len(), self.feature_dim, "feature length");
        assert_eq!(out.len(), self.dim, "output length");
        for (o, row) in out.iter_mut().zip(self.rows.chunks_exact(self.feature_dim)) {
            *o = crate::kernels::dot(row, feature);
        }
    }

    /// Checks that this projection was made from `cfg`.
    pub fn check(&self, cfg: &DescriptorConfig) -> Result<(), RetrieveError> {
        if self.dim != cfg.dim || self.seed != cfg.projection_seed {
            return Err(RetrieveError::ProjectionMismatch {
                projection_dim: self.dim,
                projection_seed: self.seed,
                config_dim: cfg.dim,
                config_seed: cfg.projection_seed,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_orthonormal_and_seeded() {
        let cfg = DescriptorConfig::default();
        let p = Projection::new(64, &cfg).unwrap();
        for i in 0..p.dim {
            for j in 0..p.dim {
                let a = &p.rows[i * 64..(i + 1) * 64];
                let b = &p.rows[j * 64..(j + 1) * 64];
                let d = crate::kernels::dot(a, b);
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((d - want).abs() < 1e-5, "row {i}·row {j} = {d}");
            }
        }
        assert_eq!(Projection::new(64, &cfg).unwrap(), p);
        let other = Projection::new(
            64,
            &DescriptorConfig {
                projection_seed: 1,
                ..cfg.clone()
            },
        )
        .unwrap();
        assert_ne!(other.rows, p.rows);
        assert!(other.check(&cfg).is_err());
        assert!(Projection::new(8, &cfg).is_err());
    }
}
