//! # opg-sim
//!
//! Worlds (procedural apartments and imported ProcTHOR houses, in the scene format of
//! `docs/scene-format.md`), sensor models with a stated, seeded noise model
//! (`docs/evaluation.md`, "Sensor-noise model"), exploration trajectories with odometry drift,
//! recordings of worlds (MCAP, and rendered RGB-D frames in the TUM layout: [`record_rgbd`]), the simulated robot and its closed loops (route navigation, the final
//! approach), and the alignment of a map's frame with the world's ([`frames`]).
//!
//! The evaluation harness, `opg bench` and `opg demo` live in `opg-eval`, pictures in `opg-viz`.
#![deny(missing_docs)]

pub mod fixtures;
pub mod frames;
pub mod nav;
pub mod objnav;
pub mod record;
pub mod record_rgbd;
pub mod robot;
pub mod sensors;
pub mod trajectory;
pub mod truth;
pub mod world;
