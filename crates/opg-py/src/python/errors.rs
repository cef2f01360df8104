//! The exception tree, created in one place, and the one conversion of an error into a Python
//! exception.
//!
//! `opg.OpgError` (a subclass of `Exception`) is the root; each [`opg::ErrorKind`] has its
//! class: `FileFormatError`, `ConfigError`, `InputError`, `HookError`. An I/O failure (the
//! operating system refused a read or a write) is raised as Python's own `OSError` subclass for
//! the failure (`FileNotFoundError`, `PermissionError`, …, with `errno`), as `open()` would, so
//! `except OSError` catches it; its message names the file.

use opg::ErrorKind;
use pyo3::create_exception;
use pyo3::exceptions::{
    PyException, PyFileExistsError, PyFileNotFoundError, PyIsADirectoryError, PyNotADirectoryError,
    PyOSError, PyPermissionError,
};
use pyo3::prelude::*;

create_exception!(
    opg,
    OpgError,
    PyException,
    "The root of opg's exceptions (I/O failures are raised as OSError)."
);
create_exception!(
    opg,
    FileFormatError,
    OpgError,
    "A file (fused map, graph, recording) is not what its format says: wrong magic, bad checksum, truncated, a record that breaks the format's rules. The message names the file."
);
create_exception!(
    opg,
    ConfigError,
    OpgError,
    "A configuration value is out of range, or a configuration does not parse (an unknown key, a wrong type). The message names the field."
);
create_exception!(
    opg,
    InputError,
    OpgError,
    "Data handed in is unusable: an array of the wrong shape or dtype, a non-finite or non-rigid pose, a feature of the wrong dimension. The message names the argument, frame or segment."
);
create_exception!(
    opg,
    HookError,
    OpgError,
    "A hook (a Python callable handed to opg) failed; the original exception is its __cause__."
);

/// Adds the exception classes to the module.
pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("OpgError", py.get_type::<OpgError>())?;
    m.add("FileFormatError", py.get_type::<FileFormatError>())?;
    m.add("ConfigError", py.get_type::<ConfigError>())?;
    m.add("InputError", py.get_type::<InputError>())?;
    m.add("HookError", py.get_type::<HookError>())?;
    Ok(())
}

/// An error on its way to Python: an opg error (classified by its kind) or a Python exception
/// raised while reading the arguments.
pub(crate) enum Error {
    /// From the library.
    Opg(opg::Error),
    /// Already a Python exception.
    Py(PyErr),
}

impl From<opg::Error> for Error {
    fn from(e: opg::Error) -> Error {
        Error::Opg(e)
    }
}

impl From<PyErr> for Error {
    fn from(e: PyErr) -> Error {
        Error::Py(e)
    }
}

impl From<pyo3::CastIntoError<'_>> for Error {
    fn from(e: pyo3::CastIntoError<'_>) -> Error {
        Error::Py(e.into())
    }
}

impl From<crate::rgbd::RgbdError> for Error {
    fn from(e: crate::rgbd::RgbdError) -> Error {
        Error::Opg(opg::Error::new(ErrorKind::Input, e))
    }
}

impl From<crate::pose::PoseError> for Error {
    fn from(e: crate::pose::PoseError) -> Error {
        Error::Opg(opg::Error::new(ErrorKind::Input, e))
    }
}

impl Error {
    /// The error with `place` (e.g. `frames[3]`) before its message; an input error stays one,
    /// a Python exception (a wrong type met while reading an argument) is kept as it is.
    pub(crate) fn context(self, place: &str) -> Error {
        match self {
            Error::Opg(e) if e.kind() == ErrorKind::Input => {
                input(format!("{place}: {}", message(&e)))
            }
            other => other,
        }
    }
}

/// An `InputError` with `message` (naming the argument and what is wrong with it).
pub(crate) fn input(message: impl Into<String>) -> Error {
    Error::Opg(opg::Error::new(ErrorKind::Input, message.into()))
}

/// A `ConfigError` with `message`.
pub(crate) fn config(message: impl Into<String>) -> Error {
    Error::Opg(opg::Error::new(ErrorKind::Config, message.into()))
}

/// `?` for library results: the crate error becomes an [`opg::Error`], then an exception.
pub(crate) trait OrRaise<T> {
    /// The value, or the error on its way to Python.
    fn or_raise(self) -> Result<T, Error>;
}

impl<T, E: Into<opg::Error>> OrRaise<T> for Result<T, E> {
    fn or_raise(self) -> Result<T, Error> {
        self.map_err(|e| Error::Opg(e.into()))
    }
}

/// The message and its causes, each cause once (a crate error's message often contains its
/// cause's already).
pub(crate) fn message(e: &opg::Error) -> String {
    let mut text = e.to_string();
    let mut source = std::error::Error::source(e);
    while let Some(s) = source {
        let t = s.to_string();
        if !text.contains(&t) {
            text = format!("{text}: {t}");
        }
        source = s.source();
    }
    text
}

/// The OS error inside `e`'s chain, if any.
fn io_error(e: &opg::Error) -> Option<&std::io::Error> {
    if let Some(io) = e.downcast_ref::<std::io::Error>() {
        return Some(io);
    }
    let mut source = std::error::Error::source(e);
    while let Some(s) = source {
        if let Some(io) = s.downcast_ref::<std::io::Error>() {
            return Some(io);
        }
        source = s.source();
    }
    None
}

fn os_error(e: &opg::Error, text: String) -> PyErr {
    use std::io::ErrorKind as K;
    let Some(io) = io_error(e) else {
        return PyOSError::new_err(text);
    };
    let args = (io.raw_os_error().unwrap_or(0), text);
    match io.kind() {
        K::NotFound => PyFileNotFoundError::new_err(args),
        K::PermissionDenied => PyPermissionError::new_err(args),
        K::AlreadyExists => PyFileExistsError::new_err(args),
        K::IsADirectory => PyIsADirectoryError::new_err(args),
        K::NotADirectory => PyNotADirectoryError::new_err(args),
        _ => PyOSError::new_err(args),
    }
}

impl From<Error> for PyErr {
    fn from(e: Error) -> PyErr {
        let e = match e {
            Error::Py(p) => return p,
            Error::Opg(e) => e,
        };
        let text = message(&e);
        match e.kind() {
            ErrorKind::FileFormat => FileFormatError::new_err(text),
            ErrorKind::Config => ConfigError::new_err(text),
            ErrorKind::Input => InputError::new_err(text),
            ErrorKind::Hook => {
                let err = HookError::new_err(text);
                // The hook's own exception (a Python callable's), as the cause.
                if let Some(cause) = e
                    .hook()
                    .and_then(|h| std::error::Error::source(h))
                    .and_then(|s| s.downcast_ref::<PyErr>())
                {
                    Python::attach(|py| err.set_cause(py, Some(cause.clone_ref(py))));
                }
                err
            }
            ErrorKind::Io => os_error(&e, text),
        }
    }
}
