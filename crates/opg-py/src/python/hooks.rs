//! Python callables as opg's hooks (`opg_core::hooks`). Each is called with the GIL taken
//! back for the call (the pipeline runs with it released), one call at a time in the
//! pipeline's fixed order; an exception it raises becomes the hook's failure, carried as the
//! failure's source, and reaches Python as `opg.HookError` with the exception as `__cause__`.

use super::arrays::{REAL, check_shape, contiguous, read, slice};
use numpy::PyUntypedArrayMethods;
use opg_core::hooks::{HookError, TextEncoder};
use opg_core::mapping::{CaptionHook, HookCaption, ObjectVotes};
use opg_core::scene_graph::{RelationLabel, RelationLabeler, RoomLabel, RoomLabeler, SceneObject};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::collections::BTreeMap;

/// Runs `f` holding the GIL; a Python exception becomes the hook's failure.
fn call<T>(f: impl FnOnce(Python<'_>) -> PyResult<T>) -> Result<T, HookError> {
    Python::attach(|py| f(py).map_err(|e| HookError::with_source(e.to_string(), e)))
}

/// `repr(obj)`, for messages.
fn repr(obj: &Bound<'_, PyAny>) -> String {
    obj.repr().map(|s| s.to_string()).unwrap_or_default()
}

/// Names rooms: `f(labels: list[str]) -> str | (str, float)`, called with the labels of a
/// room's objects (supporters and regular objects, by id).
pub(crate) struct PyRoomLabeler(pub(crate) Py<PyAny>);

impl RoomLabeler for PyRoomLabeler {
    fn label_room(&self, objects: &[&SceneObject]) -> Result<RoomLabel, HookError> {
        call(|py| {
            let labels: Vec<&str> = objects.iter().map(|o| o.label.as_str()).collect();
            let r = self.0.bind(py).call1((labels,))?;
            if let Ok(label) = r.extract::<String>() {
                return Ok(RoomLabel { label, score: 1.0 });
            }
            let (label, score) = r.extract::<(String, f32)>().map_err(|_| {
                PyTypeError::new_err(format!(
                    "room_labeler returned {}, not a str or (str, float)",
                    repr(&r)
                ))
            })?;
            Ok(RoomLabel { label, score })
        })
    }
}

/// Labels and captions final objects: `f(votes: dict) -> None | (label, caption)`, with
/// `votes` = `{"id", "label_votes": [(label, weight)], "caption_votes": [(caption, weight)],
/// "detection_count", "centroid", "bbox_min", "bbox_max", "observations": [(frame, segment)],
/// "crops": [crop]}` (votes strongest first; `crops`: the `crop` of each observed segment that
/// was given one, in observation order); None keeps the vote.
pub(crate) struct PyCaptionHook {
    /// The callable.
    pub(crate) f: Py<PyAny>,
    /// `Segment.crop` by `(frame index, segment index)`, for the segments that had one.
    pub(crate) crops: BTreeMap<(u32, u32), Py<PyAny>>,
}

impl CaptionHook for PyCaptionHook {
    fn caption(&self, votes: &ObjectVotes) -> Result<Option<HookCaption>, HookError> {
        call(|py| {
            let d = PyDict::new(py);
            d.set_item("id", votes.id.0)?;
            d.set_item("label_votes", votes.label_votes.clone())?;
            d.set_item("caption_votes", votes.caption_votes.clone())?;
            d.set_item("detection_count", votes.detection_count)?;
            d.set_item("centroid", votes.centroid)?;
            d.set_item("bbox_min", votes.bbox_min)?;
            d.set_item("bbox_max", votes.bbox_max)?;
            d.set_item("observations", votes.observations.clone())?;
            let crops: Vec<Py<PyAny>> = votes
                .observations
                .iter()
                .filter_map(|k| self.crops.get(k).map(|c| c.clone_ref(py)))
                .collect();
            d.set_item("crops", crops)?;
            let r = self.f.bind(py).call1((d,))?;
            if r.is_none() {
                return Ok(None);
            }
            let (label, caption) = r.extract::<(String, String)>().map_err(|_| {
                PyTypeError::new_err(format!(
                    "caption_hook returned {}, not None or (label, caption)",
                    repr(&r)
                ))
            })?;
            Ok(Some(HookCaption { label, caption }))
        })
    }
}

/// An object's identity and geometry as the hooks see it: `id`, `label`, `caption`,
/// `centroid`, `bbox_min`, `bbox_max` (m, world).
pub(crate) fn object_dict<'py>(
    py: Python<'py>,
    id: u32,
    label: &str,
    caption: &str,
    centroid: [f64; 3],
    bbox: ([f64; 3], [f64; 3]),
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("id", id)?;
    d.set_item("label", label)?;
    d.set_item("caption", caption)?;
    d.set_item("centroid", centroid)?;
    d.set_item("bbox_min", bbox.0)?;
    d.set_item("bbox_max", bbox.1)?;
    Ok(d)
}

/// A scene object as a relation labeler sees it.
fn scene_object<'py>(py: Python<'py>, o: &SceneObject) -> PyResult<Bound<'py, PyDict>> {
    object_dict(
        py,
        o.id.0,
        &o.label,
        &o.caption,
        o.centroid,
        (o.bbox_min, o.bbox_max),
    )
}

/// Labels the relation of a candidate object pair (paper §III-B): `f(subject: dict, object:
/// dict, object_top_z_m: float) -> None | str | (str, float)`, each object a dict of `id`,
/// `label`, `caption`, `centroid`, `bbox_min`, `bbox_max` (m, world); the relation one of
/// `"on_top_of"`, `"inside"`, `"under"`, `"next_to"` (confidence 1 when none is given); None
/// for no relation.
pub(crate) struct PyRelationLabeler(pub(crate) Py<PyAny>);

impl RelationLabeler for PyRelationLabeler {
    fn label(
        &self,
        subject: &SceneObject,
        object: &SceneObject,
        object_top_z_m: f64,
    ) -> Result<Option<(RelationLabel, f32)>, HookError> {
        call(|py| {
            let r = self.0.bind(py).call1((
                scene_object(py, subject)?,
                scene_object(py, object)?,
                object_top_z_m,
            ))?;
            if r.is_none() {
                return Ok(None);
            }
            let bad = || {
                PyTypeError::new_err(format!(
                    "relation_labeler returned {}, not None, a relation (\"on_top_of\", \"inside\", \
                     \"under\", \"next_to\") or (relation, confidence in [0, 1])",
                    repr(&r)
                ))
            };
            let (name, confidence) = match r.extract::<String>() {
                Ok(n) => (n, 1.0f32),
                Err(_) => r.extract::<(String, f32)>().map_err(|_| bad())?,
            };
            // The relation's names in the graph file and the node-link export (serde's).
            let label: RelationLabel =
                serde_json::from_value(serde_json::Value::String(name)).map_err(|_| bad())?;
            if !(0.0..=1.0).contains(&confidence) {
                return Err(bad());
            }
            Ok(Some((label, confidence)))
        })
    }
}

/// Encodes text: `f(text: str) -> array (D,) | None` (e.g. CLIP's text tower, of the map's
/// feature dimension D); None when it has no vector for the text.
pub(crate) struct PyTextEncoder {
    /// The callable.
    pub(crate) f: Py<PyAny>,
    /// The dimension it must return (the graph's feature dimension).
    pub(crate) dim: usize,
}

impl TextEncoder for PyTextEncoder {
    fn dim(&self) -> usize {
        self.dim
    }

    fn encode(&self, text: &str) -> Result<Option<Vec<f32>>, HookError> {
        call(|py| {
            let r = self.f.bind(py).call1((text,))?;
            if r.is_none() {
                return Ok(None);
            }
            let what = format!("encoder({text:?})");
            let v = contiguous::<f32>(&r, &what, REAL)
                .and_then(|a| {
                    check_shape(
                        a.shape(),
                        &[Some(self.dim)],
                        &what,
                        &format!("({},), the map's feature dimension", self.dim),
                    )?;
                    Ok(slice(&read(&a, &what)?, &what)?.to_vec())
                })
                .map_err(PyErr::from)?;
            Ok(Some(v))
        })
    }
}
