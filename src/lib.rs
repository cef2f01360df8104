//! # opg
//!
//! Object–path graphs for open-vocabulary topological navigation (the paper in
//! `docs/design.md`'s reference). This package is a thin facade over the workspace crates and
//! the `opg` command-line program; its one piece of its own is [`Error`], the error every
//! crate's error converts into (with an [`ErrorKind`] per family).
//!
//! - [`core`]: data model, file formats, mapping, scene graph, path graph, routing.
//! - [`retrieve`]: node localisation with panoramic descriptors.
//! - [`servo`]: the semantic visual-servoing law and route execution.
//! - [`viz`]: pictures of scenes and graphs (SVG, PNG).
//! - `sim`: worlds, sensor models, recordings of worlds, the simulated robot (feature `cli`).
//! - `eval`: the evaluation harness (the paper's experiments), `opg bench`, `opg demo`
//!   (feature `cli`).
//!
//! The default feature `cli` brings the command line and the crates only it needs (`opg-sim`,
//! `opg-eval`, clap, indicatif); without it (`default-features = false`, as the Python
//! bindings use it) the facade is the library crates and [`Error`].
#![deny(missing_docs)]

mod error;

pub use error::{Classify, Error, ErrorKind, Result};

pub use opg_core as core;
#[cfg(feature = "cli")]
pub use opg_eval as eval;
pub use opg_retrieve as retrieve;
pub use opg_servo as servo;
#[cfg(feature = "cli")]
pub use opg_sim as sim;
pub use opg_viz as viz;

#[cfg(feature = "cli")]
pub mod ros_bench;
#[cfg(feature = "cli")]
pub mod ros_sim;
