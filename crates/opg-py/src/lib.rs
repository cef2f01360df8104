//! # opg-py
//!
//! The Python bindings of opg: the native module `opg._opg` of the wheel `opg` (built by
//! maturin from the repository root's `pyproject.toml`; the Python package is in `python/opg`).
//! numpy arrays in and out, read in place where they are C-contiguous and of the right dtype;
//! the GIL released during long work; one exception tree (`opg.OpgError` and its families,
//! from [`opg::ErrorKind`]).
//!
//! Three modules are plain Rust, tested by `cargo test` without Python:
//! - [`rgbd`] — masks of a depth image lifted to points (design.md §3), behind `opg.backproject`.
//! - [`segment`] — a deterministic, model-free segmenter of depth images (depth jumps, creases,
//!   structure removal), behind `opg.segment_depth`.
//! - [`pose`] — 4 × 4 poses checked once into rigid transforms, behind `opg.transform_points`
//!   and `opg.Mapper.add_frame`.
//!
//! The bindings themselves are behind the feature `python` (maturin turns on
//! `extension-module`, which implies it): without it nothing links against Python, so the
//! workspace's `cargo test` needs no Python library.
//!
//! Dependencies: the library crates and the root package `opg` without its default feature
//! `cli`, for its one error type ([`opg::Error`], classified by [`opg::ErrorKind`]), so that
//! every crate error reaches Python through one conversion; never the simulator or the
//! evaluation (design.md §2).
#![deny(missing_docs)]

pub mod pose;
pub mod rgbd;
pub mod segment;

#[cfg(feature = "python")]
mod python;
