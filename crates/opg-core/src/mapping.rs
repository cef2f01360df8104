//! Open-vocabulary 3D object mapping (paper §III-A, design.md §4.1): per-frame segments are
//! lifted to the world frame, cleaned, associated with the objects mapped so far by geometric
//! overlap **and** semantic similarity, and fused into objects with a point-count-weighted
//! feature.
//!
//! - [`Mapper`] — the online API (feed one frame at a time) and [`map_frames`] — the batch API.
//! - [`FrameInput`], [`Segments`], [`SegmentView`] — what goes in, borrowed: recorded
//!   segments, or views over buffers held elsewhere (numpy arrays, a ROS message), read in
//!   place.
//! - [`FusedObject`], [`FrameVisibility`], [`MapResult`] — what comes out.
//! - [`MapperConfig`] — every threshold, with its default and the reason for it.
//! - [`CaptionHook`] — labels and captions from outside (VLM + LLM in Python).
//! - [`MapResult::from_objects`] ([`GivenObject`]) — a map of objects fused elsewhere (another
//!   mapper's output, e.g. ConceptGraphs'), checked and shaped as the mapper's own.
//!
//! Per segment (in parallel): transform to world with the odometry pose, drop non-finite points
//! (counted), voxel-downsample, keep the largest cluster of a grid DBSCAN ([`largest_cluster`]:
//! cells of side eps·√π/3, dense when their 3 × 3 × 3 block holds enough points, adjacent dense
//! cells joined), reject if < 16 points left.
//! Cleaning does not depend on the map: [`Mapper::add_frames`] (and [`map_frames`], which feeds
//! it every frame) cleans batches of frames (128 segments, or 64 frames) in parallel, the next batch
//! while the current one is associated and fused — a pipeline, so that the association's
//! sequential part does not leave a core idle.
//! Association (in parallel against the objects mapped before the frame, then applied in segment
//! order): candidates are the objects whose box overlaps the segment's (a uniform grid of boxes),
//! `O(m, n) = a(S_m, S_n) / n(S_counted)` with `a` = points of the counted set (the segment; in
//! the post-merge pass the smaller object) that have a point of the other within δ — by
//! default ([`OverlapNorm::Counted`], ConceptGraphs' reading); the paper's literal
//! `max(n(S_m), n(S_n))` is [`OverlapNorm::Max`] (see [`MapperConfig::overlap_norm`] for why
//! the default differs); the neighbour test reads a per-object voxel table (dense over the
//! object's voxel box, hashed for a huge object) at the voxels within δ, the point's own first;
//! `C(m, n) = cos(f_m, f_n)`;
//! merge into the candidate with the largest `O + C` (ties: lower id) among those with **both**
//! over their thresholds. Every `post_merge_every_frames` frames and at the end, a post-merge pass
//! joins objects that became mergeable: by the same two tests, or as fragments of one object (a
//! large object seen one face at a time) when their fused features agree closely **and** their
//! boxes overlap or their points touch within δ_f; then objects with fewer than
//! `min_detections` detections are dropped. The output is identical at any thread count: parallel stages only
//! compute per-segment values, every accumulation is sequential in segment order.
//!
//! ```
//! use opg_core::mapping::{map_frames, synthetic::{synthetic_stream, SyntheticConfig}, MapperConfig};
//! let (frames, boxes) = synthetic_stream(&SyntheticConfig { frames: 40, objects: 20,
//!     segments_per_frame: 5, points_per_segment: 300, feature_dim: 16, ..Default::default() });
//! let map = map_frames(&frames, &MapperConfig::default(), None)?;
//! assert!(map.objects.len() <= boxes.len());
//! # Ok::<(), opg_core::mapping::MapError>(())
//! ```

// Loops over the x, y, z axes index several arrays at once; `for a in 0..3` reads clearest.
#![allow(clippy::needless_range_loop)]

mod cluster;
mod config;
mod given;
mod index;
mod input;
mod mapper;
mod structure;
// The benchmarks' synthetic segment stream: not part of the public API.
mod result;
#[doc(hidden)]
pub mod synthetic;
mod voxel;

pub use cluster::largest_cluster;
pub use config::{MapError, MapperConfig, OverlapNorm};
pub use given::{GivenObject, GivenObjectsError};
pub use input::{FlatPointsError, SegmentView, Segments};
pub use mapper::{
    CaptionHook, FrameInput, HookCaption, Mapper, ObjectVotes, map_frames, overlap_ratio,
};
pub use result::{FrameVisibility, FusedObject, MapResult, MapStats};
pub use voxel::voxel_downsample;
