//! The mapper's configuration and errors.

use serde::{Deserialize, Serialize};

/// The denominator of the overlap ratio `O(m, n) = a(S_m, S_n) / …`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OverlapNorm {
    /// `max(n(S_m), n(S_n))`, the paper's formula (§III-A) read literally: a partial view of
    /// an object that has accumulated many views scores at most `n(view) / n(object)`.
    Max,
    /// `n` of the set whose points are counted (the new segment, or the smaller object in the
    /// post-merge pass): ConceptGraphs' implementation of the same ratio (the fraction of the new
    /// detection's points that have a neighbour in the object).
    Counted,
}

/// Every threshold of the mapper (design.md §4.1), with its default and the reason for it.
///
/// Thresholds were chosen by measuring on simulated recordings (generated apartments, seeds
/// 101–105, the apartment fixture and the ProcTHOR house, `examples/map_quality.rs`); the
/// numbers are in the field docs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MapperConfig {
    /// Voxel size for downsampling segments and objects (m). Default 0.025: ConceptGraphs'
    /// value; fine enough that a 10 cm object keeps ≥ 16 points from one view, coarse enough that
    /// a 5000-point cap holds ~3 m² of surface.
    pub voxel_size_m: f64,
    /// δ, the neighbour radius of the overlap `a(S_m, S_n)` (m); `None` = the voxel size.
    /// Default 0.05 (two voxels): the simulated camera samples one point per 4×4 px (≈ 4–8 cm
    /// apart at 2–4 m), so at δ = 2.5 cm two views of one surface rarely find each other and
    /// large objects fragment (measured on apartment 101: precision 0.63 at 0.025, 0.68 at 0.05,
    /// recall 0.91 → 0.93); larger δ starts joining neighbours of the same category.
    pub overlap_radius_m: Option<f64>,
    /// DBSCAN eps for outlier removal (m). Default 0.1: depth-edge bleed and flying pixels are
    /// separated from the object's surface by more than 10 cm, while the surface itself is
    /// connected at 2.5 cm spacing.
    pub outlier_eps_m: f64,
    /// DBSCAN min points (the point itself included). Default 10: a surface at 2.5 cm spacing
    /// has ~50 points within 10 cm, isolated noise has none.
    pub outlier_min_points: usize,
    /// Segments with fewer points after cleaning are rejected. Default 16: below that the
    /// overlap ratio is too coarse (steps of > 6 %) to decide a merge.
    pub min_segment_points: usize,
    /// Cap on an object's stored points (deterministic bottom-k subsampling by voxel hash; on
    /// overflow it is cut to 90 % of the cap).
    /// Default 5000: bounds memory and per-merge cost; ~3 m² of surface at 2.5 cm.
    pub max_object_points: usize,
    /// The overlap's denominator (see [`OverlapNorm`] and the module docs for the measurement).
    pub overlap_norm: OverlapNorm,
    /// Merge when `O(m, n) ≥` this (paper §III-A). See the crate docs for the measurement.
    pub overlap_threshold: f64,
    /// Merge when `C(m, n) ≥` this (paper §III-A).
    pub cosine_threshold: f64,
    /// Run the post-merge pass every this many frames (and at the end); 0 = only at the end.
    /// Default 25: objects rarely become mergeable faster than the camera sweeps a room.
    pub post_merge_every_frames: u32,
    /// Objects with fewer detections are dropped at the end. Default 2: a false segment is
    /// seldom repeated, while every real object the exploration passes is seen several times.
    pub min_detections: u32,
    /// The feature dimension; `None` = fixed by the first segment fed.
    pub feature_dim: Option<u32>,
    /// Cell of the candidate grid (m). Default 1.0: objects span few cells, and a cell holds
    /// few objects.
    pub index_cell_m: f64,
    /// Allowed `|‖q‖² − 1|` of the pose quaternion (a quaternion of norm s gives a rotation
    /// matrix scaled by s², i.e. not orthonormal). Default 1e-3 (float round-off is ~1e-15;
    /// anything larger is a malformed pose).
    pub rotation_tolerance: f64,
}

impl Default for MapperConfig {
    fn default() -> Self {
        MapperConfig {
            voxel_size_m: 0.025,
            overlap_radius_m: Some(0.05),
            outlier_eps_m: 0.1,
            outlier_min_points: 10,
            min_segment_points: 16,
            max_object_points: 5000,
            overlap_norm: OverlapNorm::Counted,
            overlap_threshold: 0.25,
            cosine_threshold: 0.75,
            post_merge_every_frames: 25,
            min_detections: 2,
            feature_dim: None,
            index_cell_m: 1.0,
            rotation_tolerance: 1e-3,
        }
    }
}

impl MapperConfig {
    /// δ, the overlap neighbour radius (m).
    pub fn overlap_radius(&self) -> f64 {
        self.overlap_radius_m.unwrap_or(self.voxel_size_m)
    }

    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), MapError> {
        let positive = |field: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(MapError::Config {
                    field,
                    value: v.to_string(),
                    reason: "must be finite and > 0",
                })
            }
        };
        positive("voxel_size_m", self.voxel_size_m)?;
        positive("overlap_radius_m", self.overlap_radius())?;
        positive("outlier_eps_m", self.outlier_eps_m)?;
        positive("index_cell_m", self.index_cell_m)?;
        positive("rotation_tolerance", self.rotation_tolerance)?;
        if self.overlap_radius() > 8.0 * self.voxel_size_m {
            return Err(MapError::Config {
                field: "overlap_radius_m",
                value: self.overlap_radius().to_string(),
                reason: "must be at most 8 voxel sizes",
            });
        }
        for (field, v) in [
            ("overlap_threshold", self.overlap_threshold),
            ("cosine_threshold", self.cosine_threshold),
        ] {
            if !(v.is_finite() && (-1.0..=1.0).contains(&v)) {
                return Err(MapError::Config {
                    field,
                    value: v.to_string(),
                    reason: "must be in [-1, 1]",
                });
            }
        }
        if self.max_object_points == 0 {
            return Err(MapError::Config {
                field: "max_object_points",
                value: "0".into(),
                reason: "must be > 0",
            });
        }
        if self.feature_dim == Some(0) {
            return Err(MapError::Config {
                field: "feature_dim",
                value: "0".into(),
                reason: "must be > 0",
            });
        }
        Ok(())
    }
}

/// What was wrong with the mapper's input or configuration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    /// A configuration field is out of range.
    #[error("mapper config: {field} = {value} {reason}")]
    Config {
        /// The field.
        field: &'static str,
        /// Its value.
        value: String,
        /// What it must be.
        reason: &'static str,
    },
    /// A pose has a non-finite translation or rotation.
    #[error(
        "frame {frame}: {pose} is not finite (translation {translation:?}, rotation_xyzw {rotation_xyzw:?})"
    )]
    NonFinitePose {
        /// The frame's index.
        frame: u32,
        /// Which pose (`world_from_camera` or `world_from_base`).
        pose: &'static str,
        /// Its translation.
        translation: [f64; 3],
        /// Its rotation.
        rotation_xyzw: [f64; 4],
    },
    /// A pose's rotation is not orthonormal (its quaternion is not of unit norm).
    #[error(
        "frame {frame}: {pose} rotation is not orthonormal: quaternion squared norm {norm_sq} \
         (must be 1 ± {tolerance}); write a unit quaternion [x, y, z, w]"
    )]
    NotOrthonormal {
        /// The frame's index.
        frame: u32,
        /// Which pose.
        pose: &'static str,
        /// `‖q‖²`.
        norm_sq: f64,
        /// The tolerance allowed.
        tolerance: f64,
    },
    /// A feature of the wrong dimension.
    #[error(
        "frame {frame}, segment {segment}: feature has dimension {got}, expected {expected} \
         (fixed by {fixed_by})"
    )]
    FeatureDim {
        /// The frame's index.
        frame: u32,
        /// The segment's index in the frame.
        segment: usize,
        /// The feature's length.
        got: usize,
        /// The dimension expected.
        expected: usize,
        /// What fixed it (`MapperConfig::feature_dim` or the first segment).
        fixed_by: &'static str,
    },
    /// A feature with a non-finite entry or zero norm.
    #[error("frame {frame}, segment {segment}: feature is not finite or has zero norm")]
    BadFeature {
        /// The frame's index.
        frame: u32,
        /// The segment's index in the frame.
        segment: usize,
    },
    /// A confidence that is not a finite number.
    #[error("frame {frame}, segment {segment}: confidence {confidence} is not finite")]
    BadConfidence {
        /// The frame's index.
        frame: u32,
        /// The segment's index in the frame.
        segment: usize,
        /// The value.
        confidence: f32,
    },
}
