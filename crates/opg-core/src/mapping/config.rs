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
    /// eps of the grid DBSCAN that removes outliers (m; see
    /// [`crate::mapping::largest_cluster`] for the exact definition): points are binned in cells
    /// of side `h = eps·√π/3` (5.9 cm at the default), a cell is dense when its 3 × 3 × 3 block
    /// holds ≥ [`MapperConfig::outlier_min_points`] points, adjacent dense cells are joined,
    /// non-dense cells next to a cluster are kept with it, and the largest cluster is kept.
    /// Directly joined points are at most 2√3·h ≈ 2.05 eps apart (0.2 m); a gap wider than that
    /// always separates, one narrower than h never does. Default 0.1: depth-edge bleed and
    /// flying pixels are separated from the object's surface by more than 10 cm, while the
    /// surface itself is connected at 2.5 cm spacing. Measured against the exact DBSCAN it
    /// replaced (`opg eval --only mapping`, 7 scenes): mean precision 0.950 → 0.945, recall
    /// 0.952 → 0.947, minimum precision 0.918 both; on the synthetic stream it keeps as many
    /// points (407 of 442 per segment on average) at a quarter of the cost.
    pub outlier_eps_m: f64,
    /// The grid DBSCAN's min points: a cell is dense when its 3 × 3 × 3 block holds at least
    /// this many points (the cell's own included). Default 10: a surface at 2.5 cm spacing has
    /// ~50 points in the block's footprint (π·eps², the eps-disc's area), isolated noise none.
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
    /// Join fragments of one object in the post-merge pass (design.md §4.1: "a periodic
    /// post-merge pass joins objects that became mergeable"). Two objects are joined when they pass
    /// the O and C tests of a segment, or when they pass the fragment tests: the semantic one
    /// ([`MapperConfig::fragment_cosine_threshold`]) **and** a geometric one (the box overlap
    /// [`MapperConfig::fragment_box_overlap`] or the contact [`MapperConfig::fragment_contact`]),
    /// so the paper's rule (merge only when a geometric and a semantic test both pass) holds.
    /// Default on: large objects (beds, sofas, countertops, dining tables) are seen one face at a
    /// time, faces of one object share few points within δ, and each face became an object of
    /// its own whose centroid lies > 0.5 m from the object's centre. Measured (`opg eval --only
    /// mapping`, standard condition, 7 scenes, with the other defaults): mean precision 0.766 →
    /// 0.939, minimum 0.65 → 0.896, recall 0.957 → 0.952.
    pub fragment_join: bool,
    /// Fragment join, semantic test: `C(m, n) ≥` this between the two objects' fused features.
    /// Default 0.9: above the cosine of two instances of one category (≈ 0.75–0.81 between fused
    /// objects in the simulator, evaluation.md: instance ≈ 0.85–0.90 from its category) and below
    /// that of two fragments of one instance (0.94–0.996). 0.85 and 0.95 measure the same
    /// (mean precision 0.950 / 0.946).
    pub fragment_cosine_threshold: f64,
    /// Fragment join, geometric test 1: the two boxes, each grown by
    /// [`MapperConfig::fragment_margin_m`], intersect in at least this fraction of the smaller
    /// grown box's volume. Default 0.3: two faces of one box-shaped object (an L of a sofa's back
    /// and arm, two halves of a bed top) give 0.35–0.55, while objects beside each other give 0
    /// (measured: 0.5 → mean precision 0.934, 0.3 → 0.939).
    pub fragment_box_overlap: f64,
    /// Margin by which boxes are grown for the box overlap (m). Default 0.1: the gap a missing
    /// strip of surface (occlusion, a mask edge) leaves between two faces; 0.05 measures the same.
    pub fragment_margin_m: f64,
    /// Fragment join, geometric test 2: δ_f, the neighbour radius of the contact (m). Default
    /// 0.1 (4 voxels): fragments touch along an edge with a gap of a few centimetres, while
    /// distinct neighbours of one category stand apart (two chairs 0.4 m apart never pass);
    /// 0.075 lowers the minimum precision from 0.918 to 0.905.
    pub fragment_radius_m: f64,
    /// Fragment join, geometric test 2: the fraction of the smaller object's points with a
    /// neighbour of the larger within δ_f. Default 0.05: fragments share an edge, i.e. a few per
    /// cent of their points (measured: 0.05 → mean precision 0.934, 0.1 → 0.926, 0.2 → 0.912;
    /// box overlap off).
    pub fragment_contact: f64,
    /// Objects with fewer detections are dropped at the end. Default 3: a false segment is
    /// seldom repeated, while every real object the exploration passes is seen several times;
    /// the objects left with 2 detections were slivers of a larger object (a sofa's top edge, a
    /// toilet's side, a piece of a countertop). Measured with the fragment join: 2 → mean
    /// precision 0.939 (minimum 0.896, ProcTHOR house), 3 → 0.950 (minimum 0.918), recall
    /// unchanged (0.952, minimum 0.929); 4 measures as 3.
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
    /// Voxel of the accumulated structure points (m), see
    /// [`crate::mapping::MapResult::structure_points`]. Default 0.05: the occupancy grid's
    /// default cell (design.md §4.2), so no wall detail the grid can show is lost, while a 100 m²
    /// apartment keeps ~10⁵ voxels whatever the recording's length.
    pub structure_voxel_m: f64,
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
            fragment_join: true,
            fragment_cosine_threshold: 0.9,
            fragment_box_overlap: 0.3,
            fragment_margin_m: 0.1,
            fragment_radius_m: 0.1,
            fragment_contact: 0.05,
            min_detections: 3,
            feature_dim: None,
            index_cell_m: 1.0,
            rotation_tolerance: 1e-3,
            structure_voxel_m: 0.05,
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
        positive("fragment_margin_m", self.fragment_margin_m)?;
        positive("fragment_radius_m", self.fragment_radius_m)?;
        positive("structure_voxel_m", self.structure_voxel_m)?;
        if self.overlap_radius() > 8.0 * self.voxel_size_m {
            return Err(MapError::Config {
                field: "overlap_radius_m",
                value: self.overlap_radius().to_string(),
                reason: "must be at most 8 voxel sizes",
            });
        }
        if self.fragment_radius_m > 16.0 * self.voxel_size_m {
            return Err(MapError::Config {
                field: "fragment_radius_m",
                value: self.fragment_radius_m.to_string(),
                reason: "must be at most 16 voxel sizes",
            });
        }
        for (field, v) in [
            ("overlap_threshold", self.overlap_threshold),
            ("cosine_threshold", self.cosine_threshold),
            ("fragment_cosine_threshold", self.fragment_cosine_threshold),
            ("fragment_box_overlap", self.fragment_box_overlap),
            ("fragment_contact", self.fragment_contact),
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
    /// The caption hook failed (the error names the object); no map was returned.
    #[error(transparent)]
    Hook(#[from] crate::hooks::HookError),
}
