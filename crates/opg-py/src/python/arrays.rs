//! numpy at the edge: arrays read in place when C-contiguous and of the wanted dtype,
//! converted once otherwise; shapes and dtypes checked with messages that name the argument.

use super::errors::{Error, input};
use numpy::{
    Element, PyArray1, PyArray2, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;

/// dtype kinds of real numbers (numpy's `dtype.kind`): float, signed, unsigned.
pub(crate) const REAL: &[u8] = b"fiu";

/// `obj` as a numpy array (`numpy.asarray` when it is not one already).
pub(crate) fn untyped<'py>(
    obj: &Bound<'py, PyAny>,
    what: &str,
) -> Result<Bound<'py, PyUntypedArray>, Error> {
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        return Ok(a.clone());
    }
    let np = obj.py().import("numpy")?;
    let a = np
        .call_method1("asarray", (obj,))
        .map_err(|e| input(format!("{what}: not an array ({e})")))?;
    a.cast_into::<PyUntypedArray>()
        .map_err(|_| input(format!("{what}: not an array")))
}

/// `dtype` as numpy prints it (`float64`, `<U3`).
pub(crate) fn dtype_name(a: &Bound<'_, PyUntypedArray>) -> String {
    a.dtype()
        .str()
        .map(|s| s.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// The shape as Python prints it: `(3, 4)`, `(5,)`.
pub(crate) fn shape_text(shape: &[usize]) -> String {
    match shape {
        [one] => format!("({one},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// `obj` as a C-contiguous array of `T`: the array itself when it is one (no copy), else one
/// conversion (`numpy.ascontiguousarray`) from a dtype whose kind is in `kinds`.
pub(crate) fn contiguous<'py, T: Element>(
    obj: &Bound<'py, PyAny>,
    what: &str,
    kinds: &[u8],
) -> Result<Bound<'py, PyArrayDyn<T>>, Error> {
    if let Ok(a) = obj.cast::<PyArrayDyn<T>>()
        && a.is_c_contiguous()
    {
        return Ok(a.clone());
    }
    let py = obj.py();
    let a = untyped(obj, what)?;
    if !kinds.contains(&a.dtype().kind()) {
        return Err(input(format!(
            "{what}: dtype {} is not supported (expected {})",
            dtype_name(&a),
            numpy::dtype::<T>(py).str()?
        )));
    }
    let np = py.import("numpy")?;
    let c = np.call_method1("ascontiguousarray", (a, numpy::dtype::<T>(py)))?;
    Ok(c.cast_into::<PyArrayDyn<T>>()?)
}

/// Checks `a`'s shape against `want` (`None`: any length on that axis).
pub(crate) fn check_shape(
    shape: &[usize],
    want: &[Option<usize>],
    what: &str,
    expected: &str,
) -> Result<(), Error> {
    let ok = shape.len() == want.len()
        && shape
            .iter()
            .zip(want)
            .all(|(s, w)| w.is_none_or(|w| *s == w));
    if ok {
        Ok(())
    } else {
        Err(input(format!(
            "{what}: shape {} is not {expected}",
            shape_text(shape)
        )))
    }
}

/// `obj` as a C-contiguous float32 `(N, 3)` array of points.
pub(crate) fn points<'py>(
    obj: &Bound<'py, PyAny>,
    what: &str,
) -> Result<Bound<'py, PyArray2<f32>>, Error> {
    let a = contiguous::<f32>(obj, what, REAL)?;
    check_shape(a.shape(), &[None, Some(3)], what, "(N, 3)")?;
    Ok(a.cast_into::<PyArray2<f32>>()?)
}

/// `obj` as a C-contiguous float32 `(D,)` feature.
pub(crate) fn vector<'py>(
    obj: &Bound<'py, PyAny>,
    what: &str,
) -> Result<Bound<'py, PyArray1<f32>>, Error> {
    let a = contiguous::<f32>(obj, what, REAL)?;
    check_shape(a.shape(), &[None], what, "(D,)")?;
    Ok(a.cast_into::<PyArray1<f32>>()?)
}

/// `obj` as `R × C` float64 values (rows).
pub(crate) fn matrix<const R: usize, const C: usize>(
    obj: &Bound<'_, PyAny>,
    what: &str,
) -> Result<[[f64; C]; R], Error> {
    let a = contiguous::<f64>(obj, what, REAL)?;
    check_shape(a.shape(), &[Some(R), Some(C)], what, &format!("({R}, {C})"))?;
    let r = read(&a, what)?;
    let values = slice(&r, what)?;
    Ok(std::array::from_fn(|i| {
        std::array::from_fn(|j| values[i * C + j])
    }))
}

/// Points as a new `(N, 3)` float32 array (the vector's buffer moves into numpy, no copy).
pub(crate) fn points_out<'py>(
    py: Python<'py>,
    points: Vec<[f32; 3]>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let n = points.len();
    PyArray1::from_vec(py, points.into_flattened()).reshape([n, 3])
}

/// `a` borrowed read-only (refused, not a panic, while Rust code elsewhere writes to it).
pub(crate) fn read<'py, T: Element, D: numpy::ndarray::Dimension>(
    a: &Bound<'py, numpy::PyArray<T, D>>,
    what: &str,
) -> Result<numpy::PyReadonlyArray<'py, T, D>, Error> {
    a.try_readonly()
        .map_err(|e| input(format!("{what}: cannot be read: {e}")))
}

/// A readonly view's values as a slice (C-contiguous by construction).
pub(crate) fn slice<'a, T: Element, D: numpy::ndarray::Dimension>(
    r: &'a numpy::PyReadonlyArray<'_, T, D>,
    what: &str,
) -> Result<&'a [T], Error> {
    r.as_slice().map_err(|e| input(format!("{what}: {e}")))
}
