//! # opg-sim
//!
//! Worlds (procedural apartments and imported ProcTHOR houses, in the scene format of
//! `docs/scene-format.md`), sensor models with a stated, seeded noise model
//! (`docs/evaluation.md`, "Sensor-noise model"), exploration trajectories with odometry drift,
//! recordings, pictures, and — as later issues land — the simulated robot and the evaluation
//! harness that reproduces the paper's experiments.
#![deny(missing_docs)]

pub mod bench;
pub mod demo;
pub mod eval;
pub mod fixtures;
pub mod nav;
pub mod objnav;
pub mod record;
pub mod render;
pub mod robot;
pub mod sensors;
pub mod trajectory;
pub mod vocab;
pub mod world;
