//! `opg.read_recording`: the frames of an opg recording (the MCAP file `opg world record`
//! writes, docs/recording-format.md) streamed into Python, one frame at a time, by the Rust
//! reader (`opg_core::recording::RecordingReader`) — the frames `opg map` maps, in the form
//! `Mapper.add_frame` takes.

use super::arrays::points_out;
use super::convert::to_python;
use super::errors::{Error, OrRaise};
use super::mapping::Segment;
use numpy::PyArray1;
use opg_core::recording::{Frame, Pose3, RecordingMeta, RecordingReader};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::fs::File;
use std::io::BufReader;
use std::path::PathBuf;
use std::sync::Mutex;

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Recording>()?;
    m.add_function(wrap_pyfunction!(read_recording, m)?)?;
    Ok(())
}

/// Opens an opg recording (``opg world record``'s MCAP file) to iterate its frames.
///
/// Each frame is a dict, ready for ``Mapper.add_frame(f["world_from_camera"], f["segments"],
/// stamp_ns=f["stamp_ns"], world_from_base=f["world_from_base"],
/// structure_points=f["structure_points"])`` — which maps the recording as ``opg map`` does,
/// byte for byte:
///
/// - ``index`` (int), ``stamp_ns`` (int, ns since the start);
/// - ``world_from_base`` (odometry) and ``world_from_camera``: ``(translation, quaternion_xyzw)``
///   (metres; world frame z up; camera optical frame x right, y down, z forward);
/// - ``world_from_base_truth``: the reference pose, or None;
/// - ``intrinsics``: dict ``width``, ``height``, ``fx``, ``fy``, ``cx``, ``cy`` (px);
/// - ``segments``: a list of ``Segment`` (points in the camera frame, feature, label, caption
///   or None when empty, confidence);
/// - ``structure_points``: ``(S, 3)`` ``float32`` (camera frame);
/// - ``detections``: a list of dicts ``bearing_rad``, ``range_m`` (or None), ``label``,
///   ``feature`` (``(D,)`` ``float32``), ``confidence``; ``detection_fov_rad``.
///
/// Args:
///     path: the ``.mcap`` file.
///
/// Returns:
///     A ``Recording``: an iterator of frames with ``meta`` (the file's ``opg.recording``
///     metadata as a dict). One frame is held at a time.
///
/// Raises:
///     FileFormatError: not an opg recording, or a damaged one (named by file, and by frame
///     while iterating). OSError: it cannot be read.
#[pyfunction]
pub(super) fn read_recording(py: Python<'_>, path: PathBuf) -> PyResult<Recording> {
    let reader = py.detach(|| RecordingReader::open(&path)).or_raise()?;
    Ok(Recording {
        meta: reader.meta().clone(),
        reader: Mutex::new(Some(reader)),
        path,
    })
}

/// The frames of a recording, in order (``read_recording``): iterate it once.
#[pyclass(module = "opg")]
pub(crate) struct Recording {
    /// None once the last frame (or an error) has been handed out. In a mutex: the MCAP
    /// reader is `Send` but not `Sync`, and a Python object may be shared between threads.
    reader: Mutex<Option<RecordingReader<BufReader<File>>>>,
    meta: RecordingMeta,
    path: PathBuf,
}

fn pose<'py>(py: Python<'py>, p: &Pose3) -> PyResult<Bound<'py, PyAny>> {
    Ok((p.translation.to_vec(), p.rotation_xyzw.to_vec())
        .into_pyobject(py)?
        .into_any())
}

fn frame_dict<'py>(py: Python<'py>, f: Frame) -> Result<Bound<'py, PyDict>, Error> {
    let d = PyDict::new(py);
    d.set_item("index", f.index)?;
    d.set_item("stamp_ns", f.stamp_ns)?;
    d.set_item("world_from_base", pose(py, &f.world_from_base_odom)?)?;
    d.set_item(
        "world_from_base_truth",
        f.world_from_base_truth
            .as_ref()
            .map(|p| pose(py, p))
            .transpose()?,
    )?;
    d.set_item("world_from_camera", pose(py, &f.world_from_camera)?)?;
    d.set_item("intrinsics", to_python(py, &f.intrinsics)?)?;
    let segments = PyList::empty(py);
    for s in f.segments {
        let nonempty = |t: String| (!t.is_empty()).then_some(t);
        segments.append(Segment::from_parts(
            points_out(py, s.points_in_camera)?.unbind(),
            PyArray1::from_vec(py, s.feature).unbind(),
            nonempty(s.label),
            nonempty(s.caption),
            s.confidence,
        ))?;
    }
    d.set_item("segments", segments)?;
    d.set_item(
        "structure_points",
        points_out(py, f.structure_points_in_camera)?,
    )?;
    let detections = PyList::empty(py);
    for det in f.detections {
        let e = PyDict::new(py);
        e.set_item("bearing_rad", det.bearing_rad)?;
        e.set_item("range_m", det.range_m)?;
        e.set_item("label", det.label)?;
        e.set_item("feature", PyArray1::from_vec(py, det.feature))?;
        e.set_item("confidence", det.confidence)?;
        detections.append(e)?;
    }
    d.set_item("detections", detections)?;
    d.set_item("detection_fov_rad", f.detection_fov_rad)?;
    Ok(d)
}

#[pymethods]
impl Recording {
    /// The recording's ``opg.recording`` metadata as a dict: ``scene``, ``seed``,
    /// ``feature_dim``, ``sensor_config_json``, ``generator``.
    #[getter]
    fn meta<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.meta)
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__<'py>(&mut self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(reader) = self.reader().as_mut() else {
            return Ok(None);
        };
        match py.detach(|| reader.next()) {
            None => {
                *self.reader() = None;
                Ok(None)
            }
            Some(Err(e)) => {
                *self.reader() = None;
                Err(Error::Opg(e.into()).into())
            }
            Some(Ok(f)) => Ok(Some(frame_dict(py, f)?)),
        }
    }

    fn __repr__(&mut self) -> String {
        let ended = self.reader().is_none();
        format!(
            "Recording({:?}{})",
            self.path,
            if ended { ", ended" } else { "" }
        )
    }
}

impl Recording {
    /// The reader (a poisoned lock only means an earlier call panicked: the state is kept).
    fn reader(&mut self) -> &mut Option<RecordingReader<BufReader<File>>> {
        self.reader.get_mut().unwrap_or_else(|e| e.into_inner())
    }
}
