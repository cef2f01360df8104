//! The native module `opg._opg`: classes and functions, registered in one place.

mod arrays;
mod convert;
mod errors;
mod graph;
mod hooks;
mod mapping;
mod navigator;
mod recording;
mod rgbd;

use pyo3::prelude::*;

/// The native module of the `opg` package (re-exported by `opg/__init__.py`), `opg._opg`.
#[pymodule]
#[pyo3(name = "_opg")]
fn native_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    errors::register(m)?;
    rgbd::register(m)?;
    mapping::register(m)?;
    graph::register(m)?;
    navigator::register(m)?;
    recording::register(m)?;
    Ok(())
}
