//! serde values to and from Python objects (through JSON: dicts, lists, numbers, strings).

use super::errors::{Error, config};
use pyo3::prelude::*;

/// A value serialised by serde, as Python objects (`json.loads` of its JSON).
pub(crate) fn to_python<'py>(
    py: Python<'py>,
    value: &impl serde::Serialize,
) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(value)
        .map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))?;
    py.import("json")?.call_method1("loads", (text,))
}

/// A configuration dict as `T` (through serde: missing keys keep their defaults, unknown keys
/// are refused, errors name the field), or `T`'s defaults for None.
pub(crate) fn config_from<T: serde::de::DeserializeOwned + Default>(
    obj: Option<&Bound<'_, PyAny>>,
    what: &str,
) -> Result<T, Error> {
    let Some(c) = obj else {
        return Ok(T::default());
    };
    let json: String = c
        .py()
        .import("json")?
        .call_method1("dumps", (c,))
        .map_err(|e| config(format!("{what} is not JSON data: {e}")))?
        .extract()?;
    opg_core::pipeline::parse_config::<T>(json.as_bytes())
        .map_err(|(field, message)| config(format!("{what}: {field}: {message}")))
}
