//! # opg-servo
//!
//! Semantic visual servoing between navigation nodes (paper §III-D.3, design.md §4.5):
//! keypoint matching by label and feature, the angular-sector servo law, termination, the
//! unicycle mapping and the route-execution state machine. Every function here is pure: a
//! function of (observation, snapshot, configuration, dt) — no clock, no I/O.
//!
//! The law and the executor arrive with the servoing issue; this crate is the place the
//! workspace reserves for them.
#![deny(missing_docs)]
