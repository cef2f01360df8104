//! # opg-py
//!
//! The Python bindings of opg: the native module `opg._opg` of the wheel `opg` (built by
//! maturin from the repository root's `pyproject.toml`; the Python package is in `python/opg`).
//! numpy arrays in and out, read in place where they are C-contiguous and of the right dtype;
//! the GIL released during long work; one exception tree (`opg.OpgError` and its families,
//! from [`opg::ErrorKind`]).
//!
//! Two modules are plain Rust, tested by `cargo test` without Python:
//! - [`rgbd`] — masks of a depth image lifted to points (design.md §3), behind `opg.backproject`.
//! - [`pose`] — 4 × 4 poses checked once into rigid transforms, behind `opg.transform_points`
//!   and `opg.Mapper.add_frame`.
//!
//! The bindings themselves are behind the feature `python` (maturin turns on
//! `extension-module`, which implies it): without it nothing links against Python, so the
//! workspace's `cargo test` needs no Python library.
//!
//! Dependencies: the bindings use the root package `opg` for its one error type
//! ([`opg::Error`], classified by [`opg::ErrorKind`]), so that every crate error reaches Python
//! through one conversion. The root package depends on opg-sim and opg-eval, which design.md §2
//! keeps out of the bindings; the linker drops what the bindings do not call, but the build
//! compiles them. Moving `Error` into a crate below the simulator would remove that.
#![deny(missing_docs)]

pub mod pose;
pub mod rgbd;

#[cfg(feature = "python")]
mod python;
