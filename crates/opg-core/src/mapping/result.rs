//! What the mapper produces: fused objects, per-frame visibility, statistics.

use crate::ObjectId;
use crate::recording::Pose3;
use serde::{Deserialize, Serialize};

/// One fused object: the union of the segments associated with it (world frame, metres).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FusedObject {
    /// Dense id, 0.. in output order (stable across save and load).
    pub id: ObjectId,
    /// Centroid of the downsampled points `[x, y, z]` (m, world frame).
    pub centroid: [f64; 3],
    /// Axis-aligned box minimum corner (m, world frame).
    pub bbox_min: [f64; 3],
    /// Axis-aligned box maximum corner (m, world frame).
    pub bbox_max: [f64; 3],
    /// Volume of the axis-aligned box (m³) — the paper's `d_i` (§III-D.1).
    pub volume_m3: f64,
    /// The fused feature `f = Σ w_i f_i / ‖·‖`, `w_i = n(S_i) / Σ n(S_j)` (paper eq. 1),
    /// L2-normalised.
    pub feature: Vec<f32>,
    /// Label by confidence-weighted vote over detections (or the caption hook's).
    pub label: String,
    /// Caption by confidence-weighted vote (or the caption hook's).
    pub caption: String,
    /// Σ n(S_i): points of all associated segments after their downsampling (the fusion
    /// weights' denominator).
    pub point_count: u64,
    /// Number of segments associated (detections).
    pub detection_count: u32,
    /// The object's downsampled points (world frame, capped per object).
    pub points: Vec<[f32; 3]>,
}

/// Which objects the mapper observed in one frame (used by the path graph, design.md §4.3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameVisibility {
    /// The recording's frame index.
    pub frame_index: u32,
    /// The frame's stamp (ns).
    pub stamp_ns: u64,
    /// The pose the mapper used, `world_from_base` (odometry).
    pub world_from_base: Pose3,
    /// Ids of the final objects seen in this frame, ascending.
    pub object_ids: Vec<ObjectId>,
}

/// Counts of what the mapper did.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MapStats {
    /// Frames fed.
    pub frames: u64,
    /// Segments fed.
    pub segments_in: u64,
    /// Segments rejected (too few points after cleaning).
    pub segments_rejected: u64,
    /// Non-finite points dropped.
    pub nonfinite_points_dropped: u64,
    /// Points dropped because they lie beyond the voxel grid's range (±26 km at 2.5 cm).
    pub points_out_of_range_dropped: u64,
    /// Segments merged into an existing object.
    pub merges: u64,
    /// Objects joined by the post-merge passes.
    pub post_merges: u64,
    /// Objects dropped for too few detections.
    pub dropped_few_detections: u64,
    /// Objects in the result.
    pub objects: u64,
}

/// The mapper's result.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapResult {
    /// The fused objects, ids dense from 0.
    pub objects: Vec<FusedObject>,
    /// Per frame, the objects observed (final ids).
    pub frames: Vec<FrameVisibility>,
    /// Feature dimension.
    pub feature_dim: u32,
    /// The structure points (walls, floor) of all frames, one per occupied voxel of
    /// [`crate::mapping::MapperConfig::structure_voxel_m`]: voxel centres (m, world frame from
    /// odometry), sorted by voxel key. Input of the scene graph's occupancy grid (§III-B).
    pub structure_points: Vec<[f32; 3]>,
    /// Counts.
    pub stats: MapStats,
}

/// The centroid (mean), box corners and box volume of an object's points (m, world), as
/// [`FusedObject`] keeps them: `(centroid, bbox_min, bbox_max, volume_m3)`. No points give a
/// zero centroid, an empty (inverted) box and volume 0.
pub(super) fn point_summary(pts: &[[f32; 3]]) -> ([f64; 3], [f64; 3], [f64; 3], f64) {
    let mut sum = [0.0f64; 3];
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in pts {
        for a in 0..3 {
            let v = f64::from(p[a]);
            sum[a] += v;
            lo[a] = lo[a].min(v);
            hi[a] = hi[a].max(v);
        }
    }
    let n = pts.len().max(1) as f64;
    let volume = (0..3).map(|a| (hi[a] - lo[a]).max(0.0)).product();
    ([sum[0] / n, sum[1] / n, sum[2] / n], lo, hi, volume)
}
