//! Configuration of descriptors (stored with a graph: nodes and live observations must be built
//! with the same one) and of the index (query-time only).

use crate::RetrieveError;
use serde::{Deserialize, Serialize};

/// How descriptors are built (paper §III-D.2, design.md §4.4). A graph file stores this next to
/// its node descriptors so that a live observation is built the same way.
///
/// Defaults, and why:
/// - `bins = 36` (10° bins). Bearing noise (σ = 1.5°) is well inside a bin, and a 0.5 m offset
///   from the node moves an object 3 m away by up to ~10°, so finer bins would make a query from
///   a little off the node look unlike its node; coarser bins lose the layout.
/// - `dim = 16`: 36 × 16 f32 = 2.25 KiB per node (the budget is 8 KiB with the prefilter), and
///   16 random directions keep the categories of a household scene apart well enough that recall
///   is limited by geometry, not by the projection (measured in `tests/accuracy.rs`).
/// - `soft_binning = true`: a keypoint is split linearly between its two nearest bin centres, so
///   bearing noise at a bin edge moves weight a little instead of flipping a whole bin, and a
///   shift by a fraction of a bin changes the score smoothly (which the sub-bin heading fit needs).
/// - `confidence_weighting = true`: low-confidence detections (often false ones) count less;
///   snapshots of mapped objects have confidence 1 and are unaffected.
/// - `range_half_weight_m = None`: range weighting is off because live observations may lack
///   ranges that snapshots have, and weighting only one side would make them differ.
/// - `projection_seed = 0x6f70_6721`: any fixed value; it is recorded so a graph can store it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DescriptorConfig {
    /// Angular bins `N` over the full circle; bin `b` is centred on bearing `b · 2π/N`.
    pub bins: usize,
    /// Projected feature dimension `d` (features of dimension `D` are projected to `d`).
    pub dim: usize,
    /// Seed of the random projection (ChaCha8).
    pub projection_seed: u64,
    /// Split each keypoint linearly between its two nearest bins (else: nearest bin only).
    pub soft_binning: bool,
    /// Multiply each keypoint's weight by its confidence.
    pub confidence_weighting: bool,
    /// When set, a keypoint with a range `r` gets weight `1 / (1 + r / half)` (nearer objects are
    /// more specific to the place); a keypoint without a range gets the weight of one at `half`
    /// (0.5).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub range_half_weight_m: Option<f64>,
}

impl Default for DescriptorConfig {
    fn default() -> Self {
        Self {
            bins: 36,
            dim: 16,
            projection_seed: 0x6f70_6721,
            soft_binning: true,
            confidence_weighting: true,
            range_half_weight_m: None,
        }
    }
}

/// Largest `bins` accepted (0.5° bins; beyond that bearing noise dominates anyway).
pub const MAX_BINS: usize = 720;
/// Largest `dim` accepted.
pub const MAX_DIM: usize = 1024;

impl DescriptorConfig {
    /// The default configuration for features of `feature_dim` values: the default `dim`, or
    /// `feature_dim` itself when the features are shorter (a projection cannot add dimensions).
    pub fn for_feature_dim(feature_dim: usize) -> Self {
        let d = Self::default();
        Self {
            dim: d.dim.min(feature_dim.max(1)),
            ..d
        }
    }

    /// Checks the ranges: `bins` in [4, 720], `dim` in [1, 1024], `range_half_weight_m` finite
    /// and > 0 when set.
    pub fn validate(&self) -> Result<(), RetrieveError> {
        if !(4..=MAX_BINS).contains(&self.bins) {
            return Err(RetrieveError::Config {
                field: "bins",
                value: self.bins.to_string(),
                problem: "must be in [4, 720]",
            });
        }
        if !(1..=MAX_DIM).contains(&self.dim) {
            return Err(RetrieveError::Config {
                field: "dim",
                value: self.dim.to_string(),
                problem: "must be in [1, 1024]",
            });
        }
        if let Some(h) = self.range_half_weight_m
            && !(h.is_finite() && h > 0.0)
        {
            return Err(RetrieveError::Config {
                field: "range_half_weight_m",
                value: h.to_string(),
                problem: "must be finite and > 0 (or absent to turn range weighting off)",
            });
        }
        Ok(())
    }

    /// Bytes of one descriptor (`bins · dim` f32).
    pub fn descriptor_bytes(&self) -> usize {
        self.bins * self.dim * std::mem::size_of::<f32>()
    }
}

/// How the index answers queries (not stored with a graph).
///
/// Defaults, and why:
/// - `candidates = 64` (M): the prefilter's upper bound ranks the exact top-1 first in ~94 % of
///   queries and within the first 16 in ≥ 99.7 % (50-node scenes, `tests/accuracy.rs`; on the
///   10k-node synthetic bench within the first 16 in all queries), and 64 exact shift searches
///   of a 36 × 16 descriptor cost ~1.3 M multiply-adds (a fraction of a millisecond), so M = 64
///   leaves a wide margin for large graphs with many look-alike nodes.
/// - `prefilter_frequencies = 8`: the DFT magnitudes of the lowest 8 frequencies per projected
///   dimension (8 × 16 + 1 = 129 f32 per node) carry most of a descriptor's energy (soft binning
///   smooths it); the rest enters the bound through one residual norm, so the prefilter score is
///   still an upper bound on the best-shift cosine. Scanning 100k nodes reads ~52 MB. Fewer
///   frequencies loosen the bound: with 3 the exact top-1 is ranked first in only ~80–88 % of
///   queries (vs ~92–96 % with 8).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IndexConfig {
    /// Candidates M kept by the prefilter before the exact shift search.
    pub candidates: usize,
    /// DFT frequencies kept per projected dimension (1 ..= bins/2 + 1).
    pub prefilter_frequencies: usize,
}

impl Default for IndexConfig {
    fn default() -> Self {
        Self {
            candidates: 64,
            prefilter_frequencies: 8,
        }
    }
}

impl IndexConfig {
    /// Checks `candidates ≥ 1` and `prefilter_frequencies` in [1, bins/2 + 1].
    pub fn validate(&self, bins: usize) -> Result<(), RetrieveError> {
        if self.candidates == 0 {
            return Err(RetrieveError::Config {
                field: "candidates",
                value: "0".into(),
                problem: "must be ≥ 1",
            });
        }
        if !(1..=bins / 2 + 1).contains(&self.prefilter_frequencies) {
            return Err(RetrieveError::Config {
                field: "prefilter_frequencies",
                value: self.prefilter_frequencies.to_string(),
                problem: "must be in [1, bins/2 + 1]",
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validate_names_the_field() {
        let mut c = DescriptorConfig::default();
        assert_eq!(c.validate(), Ok(()));
        c.bins = 2;
        assert!(c.validate().unwrap_err().to_string().contains("bins = 2"));
        c.bins = 36;
        c.range_half_weight_m = Some(-1.0);
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("range_half_weight_m")
        );
        let i = IndexConfig {
            prefilter_frequencies: 20,
            ..IndexConfig::default()
        };
        assert!(i.validate(36).is_err());
        assert!(i.validate(38).is_ok());
    }

    #[test]
    fn json_round_trip_and_unknown_fields() {
        let c = DescriptorConfig {
            range_half_weight_m: Some(3.0),
            ..DescriptorConfig::default()
        };
        let s = serde_json::to_string(&c).unwrap();
        assert_eq!(serde_json::from_str::<DescriptorConfig>(&s).unwrap(), c);
        assert_eq!(
            serde_json::from_str::<DescriptorConfig>("{}").unwrap(),
            DescriptorConfig::default()
        );
        assert!(serde_json::from_str::<DescriptorConfig>(r#"{"bin": 36}"#).is_err());
    }
}
