//! # opg-core
//!
//! The data model and file formats of **opg** (object–path graphs, see `docs/architecture.md`),
//! segment fusion ([`mapping`], paper §III-A), the object scene graph ([`scene_graph`], §III-B),
//! the path graph ([`path_graph`], §III-C), routing ([`route`], §III-D.3) and the object query
//! ([`query`], §IV-A).
//!
//! Cargo features (both on by default): `recording`, the MCAP recording format
//! ([`recording`]'s reader and writer; without it the crate is pure Rust), and
//! `bundled-phrases`, the bundled all-MiniLM-L6-v2 phrase table (`query::bundled`). Off by
//! default: `text-model`, a real BERT sentence encoder run by candle from a local model folder
//! (`query::model`, pure Rust).
//!
//! This crate does no I/O beyond its file formats, reads no clock and holds no global state.
//!
//! Conventions (design.md §3): world frame right-handed, z up, metres and radians; bearings are
//! counter-clockwise from the base x axis, wrapped to (−π, π]; ids are dense `u32` newtypes;
//! features are L2-normalised `f32` vectors of one dimension per graph.
#![deny(missing_docs)]

pub mod atomic;
pub mod container;
pub mod embedding;
pub mod feature;
pub mod fused;
pub mod geometry;
pub mod graph;
pub mod hooks;
pub mod ids;
pub mod mapping;
pub mod observation;
pub mod ordered;
pub mod path_graph;
pub mod pipeline;
pub mod query;
pub mod recording;
pub mod route;
pub mod scene_graph;

pub use ids::{NavNodeId, ObjectId, RoomId};
