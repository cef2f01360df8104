//! `opg.backproject`, `opg.backproject_labels`, `opg.transform_points`.

use super::arrays::{
    REAL, check_shape, contiguous, dtype_name, matrix, points_out, read, slice, untyped,
};
use super::errors::{Error, input};
use crate::pose::RigidTransform;
use crate::rgbd::{
    DepthImage, DepthValue, Intrinsics, Label, Points, Sampling, backproject_labels as lift_labels,
    backproject_masks,
};
use crate::segment::{DepthSegmentConfig, DepthSegments, segment_depth as segment};
use numpy::{
    Element, PyArray1, PyArray2, PyArrayDescrMethods, PyArrayMethods, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::PyList;

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(backproject, m)?)?;
    m.add_function(wrap_pyfunction!(backproject_labels, m)?)?;
    m.add_function(wrap_pyfunction!(transform_points, m)?)?;
    m.add_function(wrap_pyfunction!(segment_depth, m)?)?;
    Ok(())
}

/// `(fx, fy, cx, cy)` or a 3 × 3 camera matrix.
fn intrinsics(obj: &Bound<'_, PyAny>) -> Result<Intrinsics, Error> {
    let a = contiguous::<f64>(obj, "intrinsics", REAL)?;
    let r = read(&a, "intrinsics")?;
    let v = slice(&r, "intrinsics")?;
    match a.shape() {
        [4] => Ok(Intrinsics::new(v[0], v[1], v[2], v[3])?),
        [3, 3] => Ok(Intrinsics::from_matrix(&std::array::from_fn(|i| {
            std::array::from_fn(|j| v[i * 3 + j])
        }))?),
        s => Err(input(format!(
            "intrinsics: shape {} is neither (4,) (fx, fy, cx, cy) nor (3, 3) (a camera matrix)",
            super::arrays::shape_text(s)
        ))),
    }
}

/// The sampling parameters; `depth_scale` defaults by the depth's dtype.
fn sampling(
    depth_scale: Option<f64>,
    default_scale: f64,
    depth_trunc: Option<f64>,
    stride: usize,
) -> Result<Sampling, Error> {
    Ok(Sampling::new(
        depth_scale.unwrap_or(default_scale),
        depth_trunc.unwrap_or(f64::INFINITY),
        stride,
    )?)
}

/// The points of each mask, and the labels when the masks were a label image.
type Lifted = (Vec<Points>, Option<Vec<i64>>);

/// What the masks argument holds, read in place.
enum MaskArg<'py> {
    /// `(K, H, W)` bool.
    Stack(Bound<'py, PyUntypedArray>),
    /// `(H, W)` integers.
    Labels(Bound<'py, PyUntypedArray>),
}

fn mask_arg<'py>(obj: &Bound<'py, PyAny>) -> Result<MaskArg<'py>, Error> {
    let a = untyped(obj, "masks")?;
    let kind = a.dtype().kind();
    match (a.ndim(), kind) {
        (3, b'b') => Ok(MaskArg::Stack(a)),
        (2, b'i' | b'u') => Ok(MaskArg::Labels(a)),
        (n, _) => Err(input(format!(
            "masks: a {n}-d array of dtype {} is neither (K, H, W) bool masks nor an (H, W) \
             integer label image",
            dtype_name(&a)
        ))),
    }
}

/// Lifts with depth of type `T`; `labels` answers `None` for boolean masks.
fn lift<T: DepthValue + Element>(
    py: Python<'_>,
    depth: &Bound<'_, PyAny>,
    masks: &MaskArg<'_>,
    k: &Intrinsics,
    s: Sampling,
) -> Result<Lifted, Error> {
    let d = contiguous::<T>(depth, "depth", &[])?;
    let (h, w) = (d.shape()[0], d.shape()[1]);
    let dr = read(&d, "depth")?;
    let image = DepthImage::new(slice(&dr, "depth")?, h, w)?;
    match masks {
        MaskArg::Stack(m) => {
            let shape = m.shape().to_vec();
            check_shape(
                &shape,
                &[None, Some(h), Some(w)],
                "masks",
                &format!("(K, {h}, {w}), the depth image's size"),
            )?;
            let m = contiguous::<bool>(m.as_any(), "masks", &[])?;
            let mr = read(&m, "masks")?;
            let values = slice(&mr, "masks")?;
            let pts = py.detach(|| backproject_masks(&image, values, shape[0], k, s))?;
            Ok((pts, None))
        }
        MaskArg::Labels(m) => {
            check_shape(
                m.shape(),
                &[Some(h), Some(w)],
                "masks",
                &format!("({h}, {w}), the depth image's size"),
            )?;
            macro_rules! by_dtype {
                ($($t:ty),*) => {
                    $(if m.dtype().is_equiv_to(&numpy::dtype::<$t>(py)) {
                        return labelled::<T, $t>(py, &image, m, k, s);
                    })*
                };
            }
            by_dtype!(u8, u16, u32, u64, i8, i16, i32, i64);
            Err(input(format!(
                "masks: label dtype {} is not supported",
                dtype_name(m)
            )))
        }
    }
}

fn labelled<T: DepthValue, L: Label + Element + Into<i128>>(
    py: Python<'_>,
    image: &DepthImage<'_, T>,
    labels: &Bound<'_, PyUntypedArray>,
    k: &Intrinsics,
    s: Sampling,
) -> Result<Lifted, Error> {
    let l = contiguous::<L>(labels.as_any(), "masks", &[])?;
    let lr = read(&l, "masks")?;
    let values = slice(&lr, "masks")?;
    let (ls, pts) = py.detach(|| lift_labels(image, values, k, s))?;
    let ls = ls
        .into_iter()
        .map(|l| {
            let wide: i128 = l.into();
            i64::try_from(wide)
                .map_err(|_| input(format!("masks: label {wide} does not fit int64")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok((pts, Some(ls)))
}

/// The dtypes a depth image may have.
#[derive(Clone, Copy)]
enum DepthKind {
    /// Raw sensor units, scaled by `depth_scale` (default 0.001: millimetres).
    U16,
    /// Metres, or units scaled by `depth_scale` (default 1.0).
    F32,
}

impl DepthKind {
    /// `depth_scale`'s default for this dtype.
    fn default_scale(self) -> f64 {
        match self {
            DepthKind::U16 => 0.001,
            DepthKind::F32 => 1.0,
        }
    }
}

/// The depth argument checked: an `(H, W)` array of `uint16` or `float32`.
fn depth_arg<'py>(
    py: Python<'py>,
    depth: &Bound<'py, PyAny>,
) -> Result<(Bound<'py, PyUntypedArray>, DepthKind), Error> {
    let d = untyped(depth, "depth")?;
    if d.ndim() != 2 {
        return Err(input(format!(
            "depth: shape {} is not (H, W)",
            super::arrays::shape_text(d.shape())
        )));
    }
    let kind = if d.dtype().is_equiv_to(&numpy::dtype::<u16>(py)) {
        DepthKind::U16
    } else if d.dtype().is_equiv_to(&numpy::dtype::<f32>(py)) {
        DepthKind::F32
    } else {
        return Err(input(format!(
            "depth: dtype {} is not supported: uint16 (raw units scaled by depth_scale) or \
             float32 (e.g. depth.astype(numpy.float32))",
            dtype_name(&d)
        )));
    };
    Ok((d, kind))
}

fn run(
    py: Python<'_>,
    depth: &Bound<'_, PyAny>,
    masks: &Bound<'_, PyAny>,
    intrinsics_arg: &Bound<'_, PyAny>,
    depth_scale: Option<f64>,
    depth_trunc: Option<f64>,
    stride: usize,
) -> Result<Lifted, Error> {
    let k = intrinsics(intrinsics_arg)?;
    let (d, kind) = depth_arg(py, depth)?;
    let masks = mask_arg(masks)?;
    let s = sampling(depth_scale, kind.default_scale(), depth_trunc, stride)?;
    match kind {
        DepthKind::U16 => lift::<u16>(py, d.as_any(), &masks, &k, s),
        DepthKind::F32 => lift::<f32>(py, d.as_any(), &masks, &k, s),
    }
}

fn point_list<'py>(py: Python<'py>, pts: Vec<Points>) -> PyResult<Bound<'py, PyList>> {
    let arrays = pts
        .into_iter()
        .map(|p| points_out(py, p))
        .collect::<PyResult<Vec<_>>>()?;
    PyList::new(py, arrays)
}

/// Lifts masks of a depth image to 3D points in the camera optical frame (x right, y down,
/// z forward, metres).
///
/// Args:
///     depth: ``(H, W)`` ``uint16`` (raw units) or ``float32``.
///     masks: ``(K, H, W)`` ``bool`` masks, or an ``(H, W)`` integer label image (one mask per
///         distinct nonzero label, in ascending label order; 0 is background; see
///         ``backproject_labels`` to get the labels).
///     intrinsics: ``(fx, fy, cx, cy)`` or a 3 × 3 camera matrix (pixels; pixel centres at
///         integer coordinates).
///     depth_scale: metres per raw depth unit, ``z = raw * depth_scale`` (TUM: 1/5000;
///         millimetres: 0.001). Note Open3D's ``depth_scale`` is the inverse. Default 0.001 for
///         ``uint16`` depth, 1.0 for ``float32``.
///     depth_trunc: points farther than this (metres) are dropped; default: none.
///     stride: sample every ``stride``-th row and column (pixels with ``u % stride == 0`` and
///         ``v % stride == 0``).
///
/// Returns:
///     One ``(N_k, 3)`` ``float32`` array per mask, points in raster order; pixels with zero,
///     non-finite or truncated depth give no point.
///
/// Raises:
///     InputError: a wrong shape or dtype, bad intrinsics or parameters.
#[pyfunction]
#[pyo3(signature = (depth, masks, intrinsics, depth_scale=None, depth_trunc=None, stride=1))]
fn backproject<'py>(
    py: Python<'py>,
    depth: &Bound<'py, PyAny>,
    masks: &Bound<'py, PyAny>,
    intrinsics: &Bound<'py, PyAny>,
    depth_scale: Option<f64>,
    depth_trunc: Option<f64>,
    stride: usize,
) -> PyResult<Bound<'py, PyList>> {
    let (pts, _) = run(
        py,
        depth,
        masks,
        intrinsics,
        depth_scale,
        depth_trunc,
        stride,
    )?;
    point_list(py, pts)
}

/// ``backproject`` of an ``(H, W)`` integer label image, with the labels.
///
/// Returns:
///     ``(points, labels)``: one ``(N_k, 3)`` ``float32`` array per distinct nonzero label and
///     the labels (``int64``, ascending). Label 0 is background; every label present anywhere
///     in the image is listed, with an empty array when none of its pixels is sampled or has
///     depth.
///
/// Raises:
///     InputError: as ``backproject``, and masks that are not a label image.
#[pyfunction]
#[pyo3(signature = (depth, labels, intrinsics, depth_scale=None, depth_trunc=None, stride=1))]
fn backproject_labels<'py>(
    py: Python<'py>,
    depth: &Bound<'py, PyAny>,
    labels: &Bound<'py, PyAny>,
    intrinsics: &Bound<'py, PyAny>,
    depth_scale: Option<f64>,
    depth_trunc: Option<f64>,
    stride: usize,
) -> PyResult<(Bound<'py, PyList>, Bound<'py, PyArray1<i64>>)> {
    let (pts, ls) = run(
        py,
        depth,
        labels,
        intrinsics,
        depth_scale,
        depth_trunc,
        stride,
    )?;
    let Some(ls) = ls else {
        return Err(
            input("labels: expected an (H, W) integer label image, got boolean masks").into(),
        );
    };
    Ok((point_list(py, pts)?, PyArray1::from_vec(py, ls)))
}

/// Transforms points by a rigid 4 × 4 pose: ``p' = R p + t``, e.g. camera → world with
/// ``world_from_camera``.
///
/// Args:
///     points: ``(N, 3)`` points (converted to ``float32`` if needed).
///     pose: 4 × 4 homogeneous matrix; checked: finite, bottom row ``0 0 0 1``, rotation
///         orthonormal within 1e-4 with determinant +1.
///
/// Returns:
///     ``(N, 3)`` ``float32`` (computed in float64).
///
/// Raises:
///     InputError: a wrong shape, or a matrix that is not a rigid transform.
#[pyfunction]
fn transform_points<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    pose: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let run = || -> Result<_, Error> {
        let t = RigidTransform::from_matrix(&matrix::<4, 4>(pose, "pose")?, "pose")?;
        let p = super::arrays::points(points, "points")?;
        let r = read(&p, "points")?;
        let values = slice(&r, "points")?;
        let (xyz, _) = values.as_chunks::<3>();
        let out = py.detach(|| t.apply_all(xyz));
        Ok(points_out(py, out)?)
    };
    Ok(run()?)
}

/// Segments a depth image into objects and structure without a model (deterministic): regions
/// between depth jumps and surface creases, minus those that look like floor, walls or ceiling
/// (crate docs of ``opg_py::segment`` for the method and its limits; world z must be up).
///
/// Args:
///     depth: ``(H, W)`` ``uint16`` (raw units) or ``float32``.
///     intrinsics: ``(fx, fy, cx, cy)`` or a 3 × 3 camera matrix (pixels).
///     world_from_camera: the camera pose, 4 × 4 (checked rigid), for heights and the vertical.
///     depth_scale: metres per raw unit (TUM 1/5000); default 0.001 for ``uint16``, 1.0 for
///         ``float32``.
///     config: thresholds as a dict: ``depth_jump_rel`` (0.03), ``depth_jump_abs_m`` (0.02),
///         ``crease_deg`` (15), ``min_pixels`` (40), ``max_area_fraction`` (0.25),
///         ``structure_height_m`` (2.0), ``structure_span_m`` (3.0), ``floor_tolerance_m``
///         (0.05), ``horizontal_deg`` (20), ``wall_floor_gap_m`` (0.15),
///         ``wall_min_height_m`` (1.0), ``min_normal_fraction`` (0.2).
///
/// Returns:
///     ``(labels, structure)``: ``(H, W)`` ``int32`` object numbers (0 = no object; 1..K in
///     raster order of each object's first pixel) and the ``(H, W)`` ``bool`` structure mask.
///
/// Raises:
///     InputError: a wrong shape or dtype, bad intrinsics, pose or depth scale.
///     ConfigError: an unknown key or a value out of range.
#[pyfunction]
#[pyo3(signature = (depth, intrinsics, world_from_camera, depth_scale=None, config=None))]
fn segment_depth<'py>(
    py: Python<'py>,
    depth: &Bound<'py, PyAny>,
    intrinsics: &Bound<'py, PyAny>,
    world_from_camera: &Bound<'py, PyAny>,
    depth_scale: Option<f64>,
    config: Option<&Bound<'py, PyAny>>,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let run = || -> Result<_, Error> {
        let cfg: DepthSegmentConfig = super::convert::config_from(config, "segment_depth config")?;
        cfg.validate()
            .map_err(|e| super::errors::config(format!("segment_depth config: {e}")))?;
        let k = self::intrinsics(intrinsics)?;
        let pose = RigidTransform::from_matrix(
            &matrix::<4, 4>(world_from_camera, "world_from_camera")?,
            "world_from_camera",
        )?;
        let (d, kind) = depth_arg(py, depth)?;
        let (h, w) = (d.shape()[0], d.shape()[1]);
        #[allow(clippy::too_many_arguments)]
        fn seg<T: DepthValue + Element>(
            py: Python<'_>,
            d: &Bound<'_, PyAny>,
            h: usize,
            w: usize,
            k: &Intrinsics,
            scale: f64,
            pose: &RigidTransform,
            cfg: &DepthSegmentConfig,
        ) -> Result<DepthSegments, Error> {
            let a = contiguous::<T>(d, "depth", &[])?;
            let r = read(&a, "depth")?;
            let image = DepthImage::new(slice(&r, "depth")?, h, w)?;
            Ok(py.detach(|| segment(&image, k, scale, pose, cfg))?)
        }
        let scale = depth_scale.unwrap_or(kind.default_scale());
        let s = match kind {
            DepthKind::U16 => seg::<u16>(py, d.as_any(), h, w, &k, scale, &pose, &cfg)?,
            DepthKind::F32 => seg::<f32>(py, d.as_any(), h, w, &k, scale, &pose, &cfg)?,
        };
        let labels: Vec<i32> = s.labels.iter().map(|&l| l as i32).collect();
        let labels = PyArray1::from_vec(py, labels).reshape([h, w])?.into_any();
        let structure = PyArray1::from_vec(py, s.structure)
            .reshape([h, w])?
            .into_any();
        Ok((labels, structure))
    };
    Ok(run()?)
}
