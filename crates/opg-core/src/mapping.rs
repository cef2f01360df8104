//! Open-vocabulary 3D object mapping (paper §III-A, design.md §4.1): per-frame segments are
//! lifted to the world frame, cleaned, associated with the objects mapped so far by geometric
//! overlap **and** semantic similarity, and fused into objects with a point-count-weighted
//! feature.
//!
//! - [`Mapper`] — the online API (feed one frame at a time) and [`map_frames`] — the batch API.
//! - [`FusedObject`], [`FrameVisibility`], [`MapResult`] — what comes out.
//! - [`MapperConfig`] — every threshold, with its default and the reason for it.

mod types;

pub use types::{FrameVisibility, FusedObject, MapResult, MapStats};
