//! # opg-core
//!
//! The data model and file formats of **opg** (object–path graphs, see `docs/design.md`), and —
//! as later issues land — segment fusion (`mapping`, paper §III-A), the object scene graph
//! (§III-B), the path graph (§III-C) and routing (§III-D.3).
//!
//! This crate does no I/O beyond its file formats, reads no clock and holds no global state.
//!
//! Conventions (design.md §3): world frame right-handed, z up, metres and radians; bearings are
//! counter-clockwise from the base x axis, wrapped to (−π, π]; ids are dense `u32` newtypes;
//! features are L2-normalised `f32` vectors of one dimension per graph.
#![deny(missing_docs)]

pub mod container;
pub mod embedding;
pub mod feature;
pub mod fsutil;
pub mod fused;
pub mod geometry;
pub mod graph;
pub mod hooks;
pub mod ids;
pub mod mapping;
pub mod observation;
pub mod path_graph;
pub mod query;
pub mod recording;
pub mod route;
pub mod scene_graph;

pub use ids::{NavNodeId, ObjectId, RoomId};
