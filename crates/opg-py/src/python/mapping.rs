//! `opg.Segment`, `opg.Mapper`, `opg.Map`, `opg.load_map`: the mapper (paper §III-A) fed from
//! numpy, and its fused map (the `.fused` file `opg map` writes).

use super::arrays::{
    REAL, check_shape, contiguous, matrix, points, points_out, read, shape_text, slice, vector,
};
use super::convert::{config_from, to_python};
use super::errors::{Error, OrRaise, input};
use super::hooks::PyCaptionHook;
use crate::pose::{RigidTransform, level_base_from_camera};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use opg_core::fused::FusedFile;
use opg_core::mapping::{
    CaptionHook, FrameInput, GivenObject, MapResult, MapperConfig, SegmentView, Segments,
};
use opg_core::recording::Pose3;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList, PyTuple};
use std::collections::BTreeMap;
use std::path::PathBuf;

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Segment>()?;
    m.add_class::<Mapper>()?;
    m.add_class::<Map>()?;
    m.add_function(wrap_pyfunction!(load_map, m)?)?;
    Ok(())
}

/// One segment of a frame: a mask's points in the camera optical frame and its feature.
///
/// Args:
///     points: ``(N, 3)`` points (metres, camera optical frame: x right, y down, z forward),
///         e.g. one array of ``backproject``. Kept as given when C-contiguous ``float32``
///         (no copy), converted once otherwise.
///     feature: ``(D,)`` feature (e.g. CLIP), finite and not zero; normalised by the mapper.
///     label: the detector's label, or None for a class-agnostic segmenter.
///     caption: a caption of the crop, or None.
///     confidence: detection confidence in [0, 1] (weight of the label and caption votes).
///     crop: anything that stands for the segment's image crop (a path, an array, an id), kept
///         and handed to ``Mapper.finish``'s ``caption_hook`` among its object's ``crops``.
///
/// Raises:
///     InputError: an array of the wrong shape or dtype.
#[pyclass(module = "opg", frozen)]
pub(crate) struct Segment {
    points: Py<PyArray2<f32>>,
    feature: Py<PyArray1<f32>>,
    label: Option<String>,
    caption: Option<String>,
    confidence: f32,
    crop: Option<Py<PyAny>>,
}

impl Segment {
    /// A segment of arrays already in shape (from the Rust recording reader).
    pub(super) fn from_parts(
        points: Py<PyArray2<f32>>,
        feature: Py<PyArray1<f32>>,
        label: Option<String>,
        caption: Option<String>,
        confidence: f32,
    ) -> Segment {
        Segment {
            points,
            feature,
            label,
            caption,
            confidence,
            crop: None,
        }
    }
}

#[pymethods]
impl Segment {
    #[new]
    #[pyo3(signature = (points, feature, label=None, caption=None, confidence=1.0, crop=None))]
    fn new(
        points: &Bound<'_, PyAny>,
        feature: &Bound<'_, PyAny>,
        label: Option<String>,
        caption: Option<String>,
        confidence: f32,
        crop: Option<Py<PyAny>>,
    ) -> PyResult<Segment> {
        Ok(Segment {
            points: super::arrays::points(points, "Segment.points")?.unbind(),
            feature: vector(feature, "Segment.feature")?.unbind(),
            label,
            caption,
            confidence,
            crop: crop.filter(|c| !c.is_none(points.py())),
        })
    }

    /// What stands for the segment's image crop, or None.
    #[getter]
    fn crop(&self, py: Python<'_>) -> Option<Py<PyAny>> {
        self.crop.as_ref().map(|c| c.clone_ref(py))
    }

    /// The ``(N, 3)`` ``float32`` points (the array given, when it needed no conversion).
    #[getter]
    fn points(&self, py: Python<'_>) -> Py<PyArray2<f32>> {
        self.points.clone_ref(py)
    }

    /// The ``(D,)`` ``float32`` feature.
    #[getter]
    fn feature(&self, py: Python<'_>) -> Py<PyArray1<f32>> {
        self.feature.clone_ref(py)
    }

    /// The label, or None.
    #[getter]
    fn label(&self) -> Option<String> {
        self.label.clone()
    }

    /// The caption, or None.
    #[getter]
    fn caption(&self) -> Option<String> {
        self.caption.clone()
    }

    /// The confidence.
    #[getter]
    fn confidence(&self) -> f32 {
        self.confidence
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "Segment(points={}, feature={}, label={:?}, caption={:?}, confidence={})",
            shape_text(self.points.bind(py).shape()),
            shape_text(self.feature.bind(py).shape()),
            self.label,
            self.caption,
            self.confidence
        )
    }
}

/// A pose argument: a 4 × 4 matrix (checked: rigid), or `(translation (3,), quaternion
/// [x, y, z, w] (4,))` as a recording stores it (passed to the mapper as given, which checks it).
fn pose(obj: &Bound<'_, PyAny>, what: &str) -> Result<Pose3, Error> {
    if let Ok(t) = obj.cast::<PyTuple>()
        && t.len() == 2
    {
        let tr = contiguous::<f64>(&t.get_item(0)?, what, REAL)?;
        let q = contiguous::<f64>(&t.get_item(1)?, what, REAL)?;
        check_shape(
            tr.shape(),
            &[Some(3)],
            &format!("{what} translation"),
            "(3,)",
        )?;
        check_shape(
            q.shape(),
            &[Some(4)],
            &format!("{what} quaternion"),
            "(4,) [x, y, z, w]",
        )?;
        let (tr, q) = (read(&tr, what)?, read(&q, what)?);
        let (tr, q) = (slice(&tr, what)?, slice(&q, what)?);
        return Ok(Pose3 {
            translation: [tr[0], tr[1], tr[2]],
            rotation_xyzw: [q[0], q[1], q[2], q[3]],
        });
    }
    Ok(RigidTransform::from_matrix(&matrix::<4, 4>(obj, what)?, what)?.to_pose3())
}

/// One segment's arrays, borrowed read-only for the call.
struct Held<'py> {
    points: PyReadonlyArray2<'py, f32>,
    /// The feature array and the row in it (a `(D,)` array is row 0 of itself).
    feature: (usize, usize),
    label: Option<String>,
    caption: Option<String>,
    confidence: f32,
    crop: Option<Py<PyAny>>,
}

/// The segments argument: a list of `Segment`, or `(points list, features (K, D))`.
fn segments<'py>(
    obj: &Bound<'py, PyAny>,
    features: &mut Vec<PyReadonlyArray2<'py, f32>>,
) -> Result<Vec<Held<'py>>, Error> {
    let py = obj.py();
    if let Ok(t) = obj.cast::<PyTuple>()
        && t.len() == 2
        && !t.get_item(0)?.is_instance_of::<Segment>()
    {
        let pts = t.get_item(0)?;
        let f = contiguous::<f32>(&t.get_item(1)?, "features", REAL)?;
        check_shape(f.shape(), &[None, None], "features", "(K, D)")?;
        let f = f.cast_into::<PyArray2<f32>>()?;
        let k = f.shape()[0];
        let list: Vec<Bound<'py, PyAny>> = pts
            .try_iter()
            .map_err(|_| {
                input("segments: the points of (points, features) must be a list of arrays")
            })?
            .collect::<PyResult<_>>()?;
        if list.len() != k {
            return Err(input(format!(
                "segments: {} point arrays but features has {k} rows (one per segment)",
                list.len()
            )));
        }
        features.push(read(&f, "features")?);
        return list
            .iter()
            .enumerate()
            .map(|(i, p)| {
                Ok(Held {
                    points: {
                        let what = format!("segments[{i}] points");
                        read(&points(p, &what)?, &what)?
                    },
                    feature: (features.len() - 1, i),
                    label: None,
                    caption: None,
                    confidence: 1.0,
                    crop: None,
                })
            })
            .collect();
    }
    let mut out = Vec::new();
    let items = obj.try_iter().map_err(|_| {
        input("segments: expected a list of opg.Segment, or (points list, features (K, D))")
    })?;
    for (i, s) in items.enumerate() {
        let s = s?;
        let s = s.cast::<Segment>().map_err(|_| {
            input(format!(
                "segments[{i}]: {} is not an opg.Segment (give a list of opg.Segment, or \
                 (points list, features (K, D)))",
                s.get_type()
                    .name()
                    .map(|n| n.to_string())
                    .unwrap_or_default()
            ))
        })?;
        let s = s.get();
        let p = s.points.bind(py);
        let f = s.feature.bind(py);
        features.push(read(&f.reshape([1, f.len()])?, "Segment.feature")?);
        out.push(Held {
            points: read(p, "Segment.points")?,
            feature: (features.len() - 1, 0),
            label: s.label.clone(),
            caption: s.caption.clone(),
            confidence: s.confidence,
            crop: s.crop.as_ref().map(|c| c.clone_ref(py)),
        });
    }
    Ok(out)
}

fn finished() -> Error {
    input("this Mapper was finished already: make a new one")
}

/// The online mapper (paper §III-A): segments of each frame are lifted to the world, cleaned,
/// associated with the objects mapped so far by geometric overlap and feature similarity, and
/// fused.
///
/// Args:
///     config: mapper settings as a dict of ``MapperConfig`` fields (as in ``opg map --config
///         mapper.json``); missing keys keep their defaults, unknown keys are an error.
///
/// Raises:
///     ConfigError: an unknown key, a wrong type or a value out of range (named).
#[pyclass(module = "opg")]
pub(crate) struct Mapper {
    inner: Option<opg_core::mapping::Mapper>,
    next_frame: u32,
    /// `Segment.crop` of the segments fed, by `(frame index, segment index)`.
    crops: BTreeMap<(u32, u32), Py<PyAny>>,
}

#[pymethods]
impl Mapper {
    #[new]
    #[pyo3(signature = (config=None))]
    fn new(config: Option<&Bound<'_, PyAny>>) -> PyResult<Mapper> {
        let cfg: MapperConfig = config_from(config, "mapper config")?;
        Ok(Mapper {
            inner: Some(opg_core::mapping::Mapper::new(cfg).or_raise()?),
            crops: BTreeMap::new(),
            next_frame: 0,
        })
    }

    /// The configuration in use, as a dict (every field).
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let m = self.inner.as_ref().ok_or_else(finished)?;
        to_python(py, m.config())
    }

    /// Frames fed so far (the next frame's index).
    #[getter]
    fn frames(&self) -> u32 {
        self.next_frame
    }

    /// Feeds one frame.
    ///
    /// Args:
    ///     world_from_camera: the camera pose, a 4 × 4 matrix (checked: finite, bottom row
    ///         0 0 0 1, rotation orthonormal within 1e-4, determinant +1), or
    ///         ``(translation, quaternion_xyzw)`` as a recording stores it.
    ///     segments: a list of ``Segment``, or ``(points, features)`` with ``points`` a list of
    ///         ``(N_k, 3)`` arrays (e.g. from ``backproject``) and ``features`` ``(K, D)``.
    ///         C-contiguous ``float32`` arrays are read in place, with the GIL released:
    ///         do not write to them from another thread during the call.
    ///     stamp: time stamp in seconds (rounded to nanoseconds), or
    ///     stamp_ns: in nanoseconds (not both); default 0.
    ///     world_from_base: the robot base pose (as ``world_from_camera``); default: the camera
    ///         pose levelled to the floor (z = 0), yawed along the viewing direction.
    ///     structure_points: ``(S, 3)`` points of walls and floor in the camera optical frame
    ///         (for the scene graph's occupancy), default none.
    ///
    /// Raises:
    ///     InputError: a wrong shape or dtype, a bad pose, a feature of the wrong dimension or
    ///         not finite (named by frame and segment); the mapper is then unchanged.
    #[pyo3(signature = (world_from_camera, segments, *, stamp=None, stamp_ns=None, world_from_base=None, structure_points=None))]
    #[allow(clippy::too_many_arguments)]
    fn add_frame(
        &mut self,
        py: Python<'_>,
        world_from_camera: &Bound<'_, PyAny>,
        segments: &Bound<'_, PyAny>,
        stamp: Option<f64>,
        stamp_ns: Option<u64>,
        world_from_base: Option<&Bound<'_, PyAny>>,
        structure_points: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        if self.inner.is_none() {
            return Err(finished().into());
        }
        let frame = Prepared::new(
            self.next_frame,
            world_from_camera,
            segments,
            stamp,
            stamp_ns,
            world_from_base,
            structure_points,
        )?;
        Ok(self.feed(py, std::slice::from_ref(&frame))?)
    }

    /// Feeds many frames, in order: the same map as ``add_frame`` on each in turn, faster —
    /// frames are fed in batches of 128 (as ``opg map`` does), so the mapper cleans a batch's
    /// segments in parallel and overlaps it with fusing the previous one.
    ///
    /// Args:
    ///     frames: an iterable of dicts with ``add_frame``'s argument names
    ///         (``world_from_camera``, ``segments``; optional ``stamp`` or ``stamp_ns``,
    ///         ``world_from_base``, ``structure_points``; other keys are ignored) — e.g.
    ///         ``read_recording(path)`` itself, which maps as ``opg map`` does, byte for byte.
    ///
    /// Returns:
    ///     The number of frames fed.
    ///
    /// Raises:
    ///     InputError: as ``add_frame``, the frame named by its position (``frames[i]``); the
    ///     frames before it have been fed, it and the rest have not.
    fn add_frames(&mut self, py: Python<'_>, frames: &Bound<'_, PyAny>) -> PyResult<usize> {
        if self.inner.is_none() {
            return Err(finished().into());
        }
        let start = self.next_frame;
        let mut batch: Vec<Prepared<'_>> = Vec::with_capacity(BATCH_FRAMES);
        let items = frames
            .try_iter()
            .map_err(|_| input("frames: not iterable (give an iterable of frame dicts)"))?;
        for (i, item) in items.enumerate() {
            let item = item?;
            let index = self.next_frame + batch.len() as u32;
            match self.prepare(index, i, &item) {
                Ok(p) => batch.push(p),
                Err(e) => {
                    self.feed(py, &batch)?;
                    return Err(e.into());
                }
            }
            if batch.len() == BATCH_FRAMES {
                self.feed(py, &batch)?;
                batch.clear();
            }
        }
        self.feed(py, &batch)?;
        Ok((self.next_frame - start) as usize)
    }

    /// Runs the final post-merge, drops objects seen too rarely, votes labels and captions,
    /// and returns the map. The mapper cannot be fed afterwards.
    ///
    /// Args:
    ///     source: what was mapped (kept in the map; ``opg map`` writes the recording's scene
    ///         name).
    ///     caption_hook: a callable ``f(votes: dict) -> None | tuple[str, str]`` giving a final
    ///         object's ``(label, caption)`` (e.g. a VLM over its crops refined by an LLM), or
    ///         None to keep the confidence-weighted vote; ``votes`` has ``id``,
    ///         ``label_votes`` and ``caption_votes`` (``[(text, weight)]``, strongest first),
    ///         ``detection_count``, ``centroid``, ``bbox_min`` and ``bbox_max`` (m, world),
    ///         ``observations`` (``[(frame index, segment index)]`` of the segments fused into
    ///         it, in feeding order: where its image crops are) and ``crops`` (the ``crop`` of
    ///         each of those segments that was given one). Called once per object, in id order.
    ///
    /// Raises:
    ///     HookError: the hook raised or returned something else (the original exception is
    ///         its ``__cause__``); the mapper is spent and no map is returned.
    #[pyo3(signature = (source="", *, caption_hook=None))]
    fn finish(
        &mut self,
        py: Python<'_>,
        source: &str,
        caption_hook: Option<Py<PyAny>>,
    ) -> PyResult<Map> {
        let m = self.inner.take().ok_or_else(finished)?;
        let cfg = m.config().clone();
        let crops = std::mem::take(&mut self.crops);
        let hook = caption_hook.map(|f| PyCaptionHook { f, crops });
        let result = py
            .detach(|| m.finish(hook.as_ref().map(|h| h as &dyn CaptionHook)))
            .or_raise()?;
        Map::new(source, &cfg, result)
    }

    fn __repr__(&self) -> String {
        match &self.inner {
            Some(m) => format!(
                "Mapper(frames={}, live_objects={})",
                self.next_frame,
                m.live_objects()
            ),
            None => format!("Mapper(frames={}, finished)", self.next_frame),
        }
    }
}

/// One frame's arguments, checked and borrowed read-only, ready for the mapper.
struct Prepared<'py> {
    index: u32,
    stamp_ns: u64,
    camera: Pose3,
    base: Pose3,
    features: Vec<PyReadonlyArray2<'py, f32>>,
    held: Vec<Held<'py>>,
    structure: Option<PyReadonlyArray2<'py, f32>>,
}

impl<'py> Prepared<'py> {
    #[allow(clippy::too_many_arguments)]
    fn new(
        index: u32,
        world_from_camera: &Bound<'py, PyAny>,
        segments_arg: &Bound<'py, PyAny>,
        stamp: Option<f64>,
        stamp_ns: Option<u64>,
        world_from_base: Option<&Bound<'py, PyAny>>,
        structure_points: Option<&Bound<'py, PyAny>>,
    ) -> Result<Prepared<'py>, Error> {
        let stamp_ns = match (stamp, stamp_ns) {
            (Some(_), Some(_)) => return Err(input("give stamp (s) or stamp_ns, not both")),
            (None, ns) => ns.unwrap_or(0),
            (Some(s), None) => {
                let ns = (s * 1e9).round();
                if !(ns.is_finite() && (0.0..=u64::MAX as f64).contains(&ns)) {
                    return Err(input(format!(
                        "frame {index}: stamp {s} s is not a time ≥ 0"
                    )));
                }
                ns as u64
            }
        };
        let camera = pose(world_from_camera, "world_from_camera")?;
        let base = match world_from_base {
            Some(b) => pose(b, "world_from_base")?,
            None => level_base_from_camera(&camera),
        };
        let mut features = Vec::new();
        let held = segments(segments_arg, &mut features)?;
        let structure = structure_points
            .map(|s| points(s, "structure_points").and_then(|a| read(&a, "structure_points")))
            .transpose()?;
        Ok(Prepared {
            index,
            stamp_ns,
            camera,
            base,
            features,
            held,
            structure,
        })
    }

    /// The segments as the mapper reads them (slices of the borrowed arrays, no copy).
    fn views(&self) -> Result<Vec<SegmentView<'_>>, Error> {
        let mut feature_rows = Vec::with_capacity(self.features.len());
        for f in &self.features {
            let d = f.shape()[1];
            feature_rows.push((slice(f, "features")?, d));
        }
        self.held
            .iter()
            .enumerate()
            .map(|(i, h)| {
                let (values, d) = feature_rows[h.feature.0];
                let feature = &values[h.feature.1 * d..(h.feature.1 + 1) * d];
                let v = SegmentView::from_flat(slice(&h.points, "points")?, feature)
                    .map_err(|e| input(format!("segments[{i}]: {e}")))?;
                Ok(SegmentView {
                    label: h.label.as_deref(),
                    caption: h.caption.as_deref(),
                    confidence: h.confidence,
                    ..v
                })
            })
            .collect()
    }

    fn structure(&self) -> Result<&[[f32; 3]], Error> {
        Ok(match &self.structure {
            Some(s) => slice(s, "structure_points")?.as_chunks::<3>().0,
            None => &[],
        })
    }

    fn input<'a>(&'a self, views: &'a [SegmentView<'a>]) -> Result<FrameInput<'a>, Error> {
        Ok(FrameInput {
            index: self.index,
            stamp_ns: self.stamp_ns,
            world_from_camera: &self.camera,
            world_from_base: &self.base,
            segments: Segments::Views(views),
            structure_points_in_camera: self.structure()?,
        })
    }
}

/// The frames of one `add_frames` batch fed at once (`opg map`'s batch,
/// `opg_core::pipeline::MAP_BATCH_FRAMES`).
const BATCH_FRAMES: usize = opg_core::pipeline::MAP_BATCH_FRAMES;

impl Mapper {
    /// Feeds prepared frames in one call of the mapper (validated first: on an error the
    /// frames before the failing one are fed, it and the rest are not).
    fn feed(&mut self, py: Python<'_>, frames: &[Prepared<'_>]) -> Result<(), Error> {
        let views = frames
            .iter()
            .map(Prepared::views)
            .collect::<Result<Vec<_>, _>>()?;
        let inputs = frames
            .iter()
            .zip(&views)
            .map(|(f, v)| f.input(v))
            .collect::<Result<Vec<_>, _>>()?;
        let m = self.inner.as_mut().ok_or_else(finished)?;
        let result = py.detach(|| m.add_frames(&inputs));
        // The frames fed before a refused one count.
        self.next_frame = m.frames_fed();
        for f in frames.iter().take_while(|f| f.index < self.next_frame) {
            for (si, h) in f.held.iter().enumerate() {
                if let Some(c) = &h.crop {
                    self.crops.insert((f.index, si as u32), c.clone_ref(py));
                }
            }
        }
        result.or_raise()
    }

    /// One frame of `add_frames`: a dict with `add_frame`'s argument names.
    fn prepare<'py>(
        &self,
        index: u32,
        i: usize,
        frame: &Bound<'py, PyAny>,
    ) -> Result<Prepared<'py>, Error> {
        let d = frame.cast::<PyDict>().map_err(|_| {
            input(format!(
                "frames[{i}]: not a dict (give dicts with add_frame's argument names, as \
                 read_recording yields)"
            ))
        })?;
        let get = |k: &str| d.get_item(k);
        let need = |k: &str| -> Result<Bound<'py, PyAny>, Error> {
            get(k)?.ok_or_else(|| input(format!("frames[{i}]: no {k:?}")))
        };
        let opt = |k: &str| -> Result<Option<Bound<'py, PyAny>>, Error> {
            Ok(get(k)?.filter(|v| !v.is_none()))
        };
        let stamp = opt("stamp")?.map(|v| v.extract::<f64>()).transpose()?;
        let stamp_ns = opt("stamp_ns")?.map(|v| v.extract::<u64>()).transpose()?;
        Prepared::new(
            index,
            &need("world_from_camera")?,
            &need("segments")?,
            stamp,
            stamp_ns,
            opt("world_from_base")?.as_ref(),
            opt("structure_points")?.as_ref(),
        )
        .map_err(|e| e.context(&format!("frames[{i}]")))
    }
}

/// A fused map: the mapper's objects (world frame, metres), as ``opg map`` writes them to a
/// ``.fused`` file. Array properties are new arrays on each access.
#[pyclass(module = "opg", frozen)]
pub(crate) struct Map {
    file: FusedFile,
}

impl Map {
    fn per_object<'py, const N: usize>(
        &self,
        py: Python<'py>,
        f: impl Fn(&opg_core::mapping::FusedObject) -> [f64; N],
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let o = &self.file.result.objects;
        let flat: Vec<f64> = o.iter().flat_map(&f).collect();
        PyArray1::from_vec(py, flat).reshape([o.len(), N])
    }
}

impl Map {
    /// The map of `result`, made with `cfg` from `source`.
    fn new(source: &str, cfg: &MapperConfig, result: MapResult) -> PyResult<Map> {
        Ok(Map {
            file: FusedFile {
                source: source.to_string(),
                mapper_config_json: serde_json::to_string(cfg)
                    .map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))?,
                result,
            },
        })
    }

    /// The fused file.
    pub(crate) fn file(&self) -> &FusedFile {
        &self.file
    }
}

#[pymethods]
impl Map {
    /// A map of objects fused elsewhere (another mapper's output, e.g. a ConceptGraphs map:
    /// ``opg.import_conceptgraphs``), checked and shaped as the mapper's own, so that ``build``
    /// makes a graph of it.
    ///
    /// Each object's points are voxel-downsampled (``voxel_size_m`` of ``config``, one point
    /// per voxel) and, past ``max_object_points``, thinned to every k-th voxel; its centroid,
    /// box and volume come from those points; its feature is L2-normalised. ``build`` needs
    /// structure points (the occupancy grid) and a trajectory position on free floor (where the
    /// navigation graph's free space grows from).
    ///
    /// Args:
    ///     points: one ``(N_k, 3)`` array per object (m, world frame), at least one point each,
    ///         all finite.
    ///     features: ``(K, D)`` features (e.g. CLIP), one row per object, finite, not zero.
    ///     labels: K labels (class names), or None for empty labels.
    ///     captions: K captions, or None for empty captions.
    ///     detection_counts: K detection counts (≥ 1), or None for 1 each.
    ///     structure_points: ``(S, 3)`` points of walls and floor (m, world frame), or None.
    ///     trajectory: ``(T, 3)`` robot base positions (m, world frame), one frame each (that
    ///         saw no object); the navigation graph's free space grows from them, so ``build``
    ///         needs at least one on free floor. None for none.
    ///     source: what the map came from (kept in the map).
    ///     config: mapper settings as a dict (``Mapper``'s; only ``voxel_size_m``,
    ///         ``max_object_points`` and ``structure_voxel_m`` apply).
    ///
    /// Raises:
    ///     InputError: a wrong shape or count, or an object that breaks a rule (named by its
    ///         position: no points, a non-finite point, a zero feature, a detection count of 0).
    ///     ConfigError: a bad configuration.
    #[staticmethod]
    #[pyo3(signature = (points, features, labels=None, captions=None, detection_counts=None, structure_points=None, trajectory=None, source="", config=None))]
    #[allow(clippy::too_many_arguments)]
    fn from_objects(
        py: Python<'_>,
        points: &Bound<'_, PyAny>,
        features: &Bound<'_, PyAny>,
        labels: Option<Vec<String>>,
        captions: Option<Vec<String>>,
        detection_counts: Option<Vec<u32>>,
        structure_points: Option<&Bound<'_, PyAny>>,
        trajectory: Option<&Bound<'_, PyAny>>,
        source: &str,
        config: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Map> {
        let run = || -> Result<Map, Error> {
            let cfg: MapperConfig = config_from(config, "mapper config")?;
            let f = contiguous::<f32>(features, "features", REAL)?;
            check_shape(f.shape(), &[None, None], "features", "(K, D)")?;
            let (k, d) = (f.shape()[0], f.shape()[1]);
            let f = f.cast_into::<PyArray2<f32>>()?;
            let fr = read(&f, "features")?;
            let fv = slice(&fr, "features")?;
            let list: Vec<Bound<'_, PyAny>> = points
                .try_iter()
                .map_err(|_| input("points: expected a list of (N, 3) arrays, one per object"))?
                .collect::<PyResult<_>>()?;
            if list.len() != k {
                return Err(input(format!(
                    "points: {} arrays but features has {k} rows (one per object)",
                    list.len()
                )));
            }
            let count = |what: &str, n: Option<usize>| match n {
                Some(n) if n != k => Err(input(format!(
                    "{what}: {n} given but features has {k} rows (one per object)"
                ))),
                _ => Ok(()),
            };
            count("labels", labels.as_ref().map(Vec::len))?;
            count("captions", captions.as_ref().map(Vec::len))?;
            count("detection_counts", detection_counts.as_ref().map(Vec::len))?;
            let held = list
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    let what = format!("points[{i}]");
                    read(&super::arrays::points(p, &what)?, &what)
                })
                .collect::<Result<Vec<_>, Error>>()?;
            let xyz = held
                .iter()
                .map(|h| Ok(slice(h, "points")?.as_chunks::<3>().0))
                .collect::<Result<Vec<_>, Error>>()?;
            let structure = structure_points
                .map(|s| {
                    super::arrays::points(s, "structure_points")
                        .and_then(|a| read(&a, "structure_points"))
                })
                .transpose()?;
            let structure_xyz: &[[f32; 3]] = match &structure {
                Some(s) => slice(s, "structure_points")?.as_chunks::<3>().0,
                None => &[],
            };
            let trajectory_m: Vec<[f64; 3]> = match trajectory {
                None => Vec::new(),
                Some(t) => {
                    let a = contiguous::<f64>(t, "trajectory", REAL)?;
                    check_shape(a.shape(), &[None, Some(3)], "trajectory", "(T, 3)")?;
                    let r = read(&a, "trajectory")?;
                    slice(&r, "trajectory")?.as_chunks::<3>().0.to_vec()
                }
            };
            let objects: Vec<GivenObject<'_>> = (0..k)
                .map(|i| GivenObject {
                    points: xyz[i],
                    feature: &fv[i * d..(i + 1) * d],
                    label: labels.as_ref().map_or("", |l| l[i].as_str()),
                    caption: captions.as_ref().map_or("", |c| c[i].as_str()),
                    detection_count: detection_counts.as_ref().map_or(1, |c| c[i]),
                })
                .collect();
            let result = py
                .detach(|| MapResult::from_objects(&objects, structure_xyz, &trajectory_m, &cfg))
                .or_raise()?;
            Ok(Map::new(source, &cfg, result)?)
        };
        Ok(run()?)
    }

    /// Reads a ``.fused`` file (as ``opg map`` writes it).
    ///
    /// Raises:
    ///     FileFormatError: the file is not a valid fused file (named).
    ///     OSError: it cannot be read.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Map> {
        Ok(Map {
            file: py.detach(|| FusedFile::load(&path)).or_raise()?,
        })
    }

    /// Reads a fused file's bytes.
    ///
    /// Raises:
    ///     FileFormatError: the bytes are not a valid fused file.
    #[staticmethod]
    fn from_bytes(data: &[u8]) -> PyResult<Map> {
        Ok(Map {
            file: FusedFile::from_bytes(data).or_raise()?,
        })
    }

    /// Writes the map as a ``.fused`` file, atomically (the format ``opg map`` writes; ``opg
    /// build`` reads it).
    ///
    /// Raises:
    ///     OSError: the file cannot be written.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        Ok(py.detach(|| self.file.save(&path)).or_raise()?)
    }

    /// The fused file's bytes (what ``save`` writes).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let bytes = self.file.to_bytes().or_raise()?;
        Ok(PyBytes::new(py, &bytes))
    }

    fn __len__(&self) -> usize {
        self.file.result.objects.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "Map(objects={}, feature_dim={}, frames={}, source={:?})",
            self.file.result.objects.len(),
            self.file.result.feature_dim,
            self.file.result.frames.len(),
            self.file.source
        )
    }

    /// What was mapped (the recording's scene name for ``opg map``).
    #[getter]
    fn source(&self) -> String {
        self.file.source.clone()
    }

    /// The mapper configuration used, as a dict.
    #[getter]
    fn mapper_config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        py.import("json")?
            .call_method1("loads", (self.file.mapper_config_json.as_str(),))
    }

    /// The feature dimension.
    #[getter]
    fn feature_dim(&self) -> u32 {
        self.file.result.feature_dim
    }

    /// ``(M, 3)`` ``float64`` object centroids.
    #[getter]
    fn centroids<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.per_object(py, |o| o.centroid)
    }

    /// ``(M, 2, 3)`` ``float64`` axis-aligned boxes, ``[min corner, max corner]``.
    #[getter]
    fn boxes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let m = self.file.result.objects.len();
        let flat = self.per_object(py, |o| {
            let (a, b) = (o.bbox_min, o.bbox_max);
            [a[0], a[1], a[2], b[0], b[1], b[2]]
        })?;
        Ok(flat.reshape([m, 2, 3])?.into_any())
    }

    /// ``(M,)`` ``uint64`` points fused into each object (after downsampling; the fusion
    /// weights' denominator).
    #[getter]
    fn point_counts<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u64>> {
        PyArray1::from_iter(py, self.file.result.objects.iter().map(|o| o.point_count))
    }

    /// ``(M,)`` ``uint32`` detections (segments) fused into each object.
    #[getter]
    fn detection_counts<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        PyArray1::from_iter(
            py,
            self.file.result.objects.iter().map(|o| o.detection_count),
        )
    }

    /// ``(M, D)`` ``float32`` fused features (L2-normalised).
    #[getter]
    fn features<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let o = &self.file.result.objects;
        let flat: Vec<f32> = o.iter().flat_map(|o| o.feature.iter().copied()).collect();
        PyArray1::from_vec(py, flat).reshape([o.len(), self.file.result.feature_dim as usize])
    }

    /// Object labels (by confidence-weighted vote), in id order.
    #[getter]
    fn labels(&self) -> Vec<String> {
        self.file
            .result
            .objects
            .iter()
            .map(|o| o.label.clone())
            .collect()
    }

    /// Object captions, in id order.
    #[getter]
    fn captions(&self) -> Vec<String> {
        self.file
            .result
            .objects
            .iter()
            .map(|o| o.caption.clone())
            .collect()
    }

    /// ``(S, 3)`` ``float32`` structure points (walls, floor), one per occupied voxel.
    #[getter]
    fn structure_points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        points_out(py, self.file.result.structure_points.clone())
    }

    /// The mapper's counts (frames, segments in, rejected, merges, …) as a dict.
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.file.result.stats)
    }

    /// Per frame fed: ``(frame_index, stamp_ns, ids of the objects seen)``.
    #[getter]
    fn frames<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let rows = self
            .file
            .result
            .frames
            .iter()
            .map(|f| {
                (
                    f.frame_index,
                    f.stamp_ns,
                    f.object_ids.iter().map(|i| i.0).collect::<Vec<_>>(),
                )
            })
            .collect::<Vec<_>>();
        PyList::new(py, rows)
    }

    /// Object ``i``'s ``(n, 3)`` ``float32`` points (world frame, downsampled, capped).
    ///
    /// Raises:
    ///     IndexError: ``i`` is not an object.
    fn object_points<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let o = self.file.result.objects.get(i).ok_or_else(|| {
            pyo3::exceptions::PyIndexError::new_err(format!(
                "object {i} out of range ({} objects)",
                self.file.result.objects.len()
            ))
        })?;
        points_out(py, o.points.clone())
    }
}

/// Reads a ``.fused`` map file (``Map.load``).
///
/// Raises:
///     FileFormatError: the file is not a valid fused file (named).
///     OSError: it cannot be read.
#[pyfunction]
fn load_map(py: Python<'_>, path: PathBuf) -> PyResult<Map> {
    Map::load(py, path)
}
