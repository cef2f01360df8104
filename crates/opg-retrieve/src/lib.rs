//! # opg-retrieve
//!
//! Node localisation on the object–path graph (paper §III-D.2, design.md §4.4): semantic
//! panoramic descriptors with `N` angular bins, rotation-invariant matching over circular
//! shifts with a shift-invariant prefilter, and top-K node retrieval with the heading offset of
//! the best shift.
//!
//! - [`DescriptorConfig`] and [`Projection`]: how features (dimension `D`) are projected to `d`
//!   and binned; a graph stores the configuration, and the projection follows from it.
//! - [`Descriptor::build`]: one function for node snapshots (world bearings) and live
//!   observations (base bearings).
//! - [`DescriptorIndex`]: many nodes; [`DescriptorIndex::query`] (prefilter, then exact shift
//!   search) and [`DescriptorIndex::query_exact`] (brute force) return [`Match`]es.
//! - [`Localizer`]: the three together, from keypoints and observations to matches.
//! - [`GraphLocalizer`]: a localiser over a navigation graph's node snapshots, answering in
//!   node ids (what `opg localize` and the E3 experiment use), re-ranked by geometric
//!   verification ([`verify`](mod@verify)).
//! - [`structure`](mod@structure): the structure channel (wall ranges per angular bin, from
//!   the map's occupancy grid for nodes and a panoramic scan for the robot), joined to the
//!   object descriptor so that places with few objects can be told apart
//!   ([`GraphLocalizer::with_structure`], [`GraphLocalizer::localize_with_structure`]).
//! - [`scan_match`](mod@scan_match): structure verification, the robot's wall scan aligned to
//!   the map's occupancy grid around each retrieved candidate, which places the robot between
//!   look-alike neighbouring nodes ([`GraphLocalizer::set_scan_match`]).
//! - [`LocalizeReport`]: what `opg localize` prints (JSON or a table).
//! - [`kernels`]: the shift score, the heading convention and the prefilter bound.
//! - `bench` (hidden): synthetic workloads and timed figures for `opg bench`.
//!
//! **Heading convention.** Bin `b` is centred on bearing `b · 2π/N` in the descriptor's frame.
//! The score of shift `k` is `⟨q, shift_k(s)⟩` with `shift_k(s)[b] = s[(b + k) mod N]`. When the
//! node's descriptor is in world bearings and the query's in base bearings, the best shift gives
//! the robot's yaw `world_yaw = k · 2π/N` (so `world_bearing = base_bearing + world_yaw`),
//! refined between bins by a parabola through the neighbouring shift scores
//! ([`Match::heading_rad`]).
//!
//! The crate reads no clock and does no I/O (except `bench` (hidden), which times queries).
#![deny(missing_docs)]

// Synthetic workloads timed by `opg bench`: not part of the public API.
#[doc(hidden)]
pub mod bench;
mod config;
mod descriptor;
mod error;
mod graph;
mod index;
pub mod kernels;
mod localizer;
mod projection;
mod report;
pub mod scan_match;
pub mod structure;
pub mod verify;

pub use config::{DescriptorConfig, IndexConfig, MAX_BINS, MAX_DIM};
pub use descriptor::Descriptor;
pub use error::RetrieveError;
pub use graph::{GraphLocalizer, NodeMatch, VERIFY_CANDIDATES};
pub use index::{DescriptorIndex, Match};
pub use localizer::Localizer;
pub use projection::Projection;
pub use report::{LocalizeReport, LocalizedNode};
pub use scan_match::ScanMatchConfig;
pub use structure::{StructureConfig, StructureRay, StructureScan};
