//! RGB-D back-projection (design.md §3), plain Rust: masks of a depth image lifted to points in
//! the camera optical frame (x right, y down, z forward, metres), the numeric core behind
//! `opg.backproject`. Nothing here knows about Python.
//!
//! Pixel `(u, v)` = (column, row) with pixel centres at integer coordinates (OpenCV);
//! `z = raw · depth_scale`, `x = (u − cx)·z/fx`, `y = (v − cy)·z/fy`. **`depth_scale` is metres
//! per raw unit** (TUM: 1/5000; 16-bit millimetres: 0.001) — the inverse of Open3D's
//! `depth_scale`. Pixels whose depth is zero, not finite, or beyond `depth_trunc_m` give no
//! point.
//!
//! Output is deterministic: masks are lifted in parallel (rayon) but each mask's points are in
//! raster order (row by row, left to right), and masks in input (or ascending label) order.
#![forbid(unsafe_code)]

use rayon::prelude::*;
use std::collections::BTreeMap;

/// Why a back-projection was refused. Each names the argument and what it must be.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RgbdError {
    /// The intrinsics are not a pinhole camera.
    #[error("intrinsics: {0}")]
    Intrinsics(String),
    /// A scalar parameter is out of range.
    #[error("{name} = {value} {reason}")]
    Parameter {
        /// The parameter (`depth_scale`, `depth_trunc`, `stride`).
        name: &'static str,
        /// Its value.
        value: String,
        /// What it must be.
        reason: &'static str,
    },
    /// Buffers whose sizes do not agree with the image's.
    #[error("{what} has {len} values, expected {expected} ({detail})")]
    Size {
        /// Which buffer.
        what: &'static str,
        /// Its length.
        len: usize,
        /// The length expected.
        expected: usize,
        /// The shape it was expected to have.
        detail: String,
    },
}

/// One segment's points in the camera optical frame (m).
pub type Points = Vec<[f32; 3]>;

/// Pinhole intrinsics (pixels): focal lengths and principal point, no skew, no distortion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    /// Focal length along u (px), > 0.
    pub fx: f64,
    /// Focal length along v (px), > 0.
    pub fy: f64,
    /// Principal point u (px).
    pub cx: f64,
    /// Principal point v (px).
    pub cy: f64,
}

impl Intrinsics {
    /// Checked intrinsics: every value finite, `fx`, `fy` > 0.
    ///
    /// # Errors
    /// [`RgbdError::Intrinsics`] naming the bad value.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64) -> Result<Intrinsics, RgbdError> {
        for (name, v) in [("fx", fx), ("fy", fy), ("cx", cx), ("cy", cy)] {
            if !v.is_finite() {
                return Err(RgbdError::Intrinsics(format!("{name} = {v} is not finite")));
            }
        }
        for (name, v) in [("fx", fx), ("fy", fy)] {
            if v <= 0.0 {
                return Err(RgbdError::Intrinsics(format!("{name} = {v} must be > 0")));
            }
        }
        Ok(Intrinsics { fx, fy, cx, cy })
    }

    /// From a camera matrix `K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]` (rows).
    ///
    /// # Errors
    /// [`RgbdError::Intrinsics`] when `K` has skew, a last row other than `0 0 1`, or bad
    /// values ([`Intrinsics::new`]).
    pub fn from_matrix(k: &[[f64; 3]; 3]) -> Result<Intrinsics, RgbdError> {
        if k[0][1] != 0.0 || k[1][0] != 0.0 || k[2] != [0.0, 0.0, 1.0] {
            return Err(RgbdError::Intrinsics(format!(
                "the 3×3 matrix {k:?} is not [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] \
                 (skew and a last row other than 0 0 1 are not supported)"
            )));
        }
        Intrinsics::new(k[0][0], k[1][1], k[0][2], k[1][2])
    }

    /// The pixel `(u, v)` of a point in the camera optical frame, `None` behind the camera.
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        (p[2] > 0.0).then(|| {
            [
                self.fx * p[0] / p[2] + self.cx,
                self.fy * p[1] / p[2] + self.cy,
            ]
        })
    }
}

/// A raw depth value: 16-bit integers (scaled) or floats.
pub trait DepthValue: Copy + Send + Sync {
    /// The raw value as f64.
    fn raw(self) -> f64;
}

impl DepthValue for u16 {
    fn raw(self) -> f64 {
        f64::from(self)
    }
}

impl DepthValue for f32 {
    fn raw(self) -> f64 {
        f64::from(self)
    }
}

/// A label of a label image; the default value (0) is background.
pub trait Label: Copy + Ord + Default + Send + Sync {}
impl<T: Copy + Ord + Default + Send + Sync> Label for T {}

/// A depth image, row-major, borrowed.
#[derive(Clone, Copy, Debug)]
pub struct DepthImage<'a, T> {
    data: &'a [T],
    width: usize,
    height: usize,
}

impl<'a, T: DepthValue> DepthImage<'a, T> {
    /// `height × width` values, row-major.
    ///
    /// # Errors
    /// [`RgbdError::Size`] when `data` does not hold `height · width` values.
    pub fn new(data: &'a [T], height: usize, width: usize) -> Result<Self, RgbdError> {
        let expected = height.checked_mul(width).ok_or_else(|| RgbdError::Size {
            what: "depth",
            len: data.len(),
            expected: usize::MAX,
            detail: format!("({height}, {width}) overflows"),
        })?;
        if data.len() != expected {
            return Err(RgbdError::Size {
                what: "depth",
                len: data.len(),
                expected,
                detail: format!("({height}, {width})"),
            });
        }
        Ok(DepthImage {
            data,
            width,
            height,
        })
    }

    /// The raw value of pixel `i` (row-major index), as f64.
    pub fn raw_at(&self, i: usize) -> f64 {
        self.data[i].raw()
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Columns.
    pub fn width(&self) -> usize {
        self.width
    }
}

/// How depth is read and which pixels are sampled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sampling {
    /// Metres per raw unit (TUM 1/5000, millimetres 0.001, metres 1): finite and > 0.
    pub depth_scale: f64,
    /// Points farther than this (m) are dropped; `f64::INFINITY` keeps all. > 0.
    pub depth_trunc_m: f64,
    /// Every `stride`-th row and column is sampled (pixels with `u % stride == 0` and
    /// `v % stride == 0`); ≥ 1.
    pub stride: usize,
}

impl Sampling {
    /// Checked sampling parameters.
    ///
    /// # Errors
    /// [`RgbdError::Parameter`] naming the parameter out of range.
    pub fn new(depth_scale: f64, depth_trunc_m: f64, stride: usize) -> Result<Self, RgbdError> {
        if !(depth_scale.is_finite() && depth_scale > 0.0) {
            return Err(RgbdError::Parameter {
                name: "depth_scale",
                value: depth_scale.to_string(),
                reason: "must be finite and > 0 (metres per raw depth unit, e.g. 1/5000 for TUM)",
            });
        }
        if depth_trunc_m.is_nan() || depth_trunc_m <= 0.0 {
            return Err(RgbdError::Parameter {
                name: "depth_trunc",
                value: depth_trunc_m.to_string(),
                reason: "must be > 0 (metres; infinity keeps every depth)",
            });
        }
        if stride == 0 {
            return Err(RgbdError::Parameter {
                name: "stride",
                value: "0".into(),
                reason: "must be ≥ 1",
            });
        }
        Ok(Sampling {
            depth_scale,
            depth_trunc_m,
            stride,
        })
    }
}

/// The run of mask pixels tested for "none set" at once (see `Lifter::lift_mask`).
const SKIP_RUN: usize = 64;

/// Per-image lifting tables: `(u − cx)/fx` per sampled column and `(v − cy)/fy` per row.
struct Lifter<'a, T> {
    depth: DepthImage<'a, T>,
    sampling: Sampling,
    x_per_z: Vec<f64>,
    y_per_z: Vec<f64>,
}

impl<'a, T: DepthValue> Lifter<'a, T> {
    fn new(depth: DepthImage<'a, T>, k: &Intrinsics, sampling: Sampling) -> Self {
        let s = sampling.stride;
        Lifter {
            x_per_z: (0..depth.width)
                .step_by(s)
                .map(|u| (u as f64 - k.cx) / k.fx)
                .collect(),
            y_per_z: (0..depth.height)
                .step_by(s)
                .map(|v| (v as f64 - k.cy) / k.fy)
                .collect(),
            depth,
            sampling,
        }
    }

    /// The point of sampled pixel `(iu, iv)` (indices into the sampled columns and rows), if
    /// its depth is valid.
    fn lift(&self, iu: usize, iv: usize) -> Option<[f32; 3]> {
        let (u, v) = (iu * self.sampling.stride, iv * self.sampling.stride);
        let z = self.depth.data[v * self.depth.width + u].raw() * self.sampling.depth_scale;
        (z.is_finite() && z > 0.0 && z <= self.sampling.depth_trunc_m).then(|| {
            [
                (self.x_per_z[iu] * z) as f32,
                (self.y_per_z[iv] * z) as f32,
                z as f32,
            ]
        })
    }

    /// The points of the sampled pixels set in `mask` (one value per pixel), in raster order.
    /// At stride 1 runs of [`SKIP_RUN`] unset pixels are passed over by one comparison each
    /// (a slice of `bool`s compares like bytes), so a mask covering a small part of the image
    /// costs about `h · w / SKIP_RUN` comparisons plus its own pixels.
    fn lift_mask(&self, mask: &[bool]) -> Vec<[f32; 3]> {
        if self.sampling.stride != 1 {
            return self.lift_where(|i| mask[i]);
        }
        const NONE: [bool; SKIP_RUN] = [false; SKIP_RUN];
        let w = self.depth.width;
        let mut out = Vec::new();
        for (iv, row) in mask.chunks_exact(w).enumerate() {
            let mut runs = row.chunks(SKIP_RUN);
            let mut start = 0;
            for run in runs.by_ref() {
                if run != &NONE[..run.len()] {
                    for (k, &set) in run.iter().enumerate() {
                        if set && let Some(p) = self.lift(start + k, iv) {
                            out.push(p);
                        }
                    }
                }
                start += run.len();
            }
        }
        out
    }

    /// The points of the sampled pixels where `keep(pixel index)` holds, in raster order.
    fn lift_where(&self, keep: impl Fn(usize) -> bool) -> Vec<[f32; 3]> {
        let mut out = Vec::new();
        for iv in 0..self.y_per_z.len() {
            let row = iv * self.sampling.stride * self.depth.width;
            for iu in 0..self.x_per_z.len() {
                if keep(row + iu * self.sampling.stride)
                    && let Some(p) = self.lift(iu, iv)
                {
                    out.push(p);
                }
            }
        }
        out
    }
}

/// Lifts each of `count` boolean masks (`count × height × width` values, row-major: mask `k`
/// is `masks[k·h·w .. (k+1)·h·w]`) to its points in the camera optical frame.
///
/// # Arguments
/// - `depth` — the depth image, raw values (scaled by `sampling.depth_scale`).
/// - `masks`, `count` — the masks, of the depth image's size.
/// - `k`, `sampling` — intrinsics and sampling.
///
/// # Returns
/// One point list per mask, in mask order, each in raster order; an empty mask (or one whose
/// pixels all lack depth) gives an empty list.
///
/// # Complexity
/// `O(count · h · w / stride²)`, masks in parallel.
///
/// # Errors
/// [`RgbdError::Size`] when `masks` is not `count` masks of the depth image's size.
///
/// # Example
/// ```
/// use opg_py::rgbd::{backproject_masks, DepthImage, Intrinsics, Sampling};
/// let depth = DepthImage::new(&[1000u16, 2000, 0, 4000], 2, 2)?;
/// let k = Intrinsics::new(1.0, 1.0, 0.0, 0.0)?;
/// let masks = [true, true, true, false];
/// let pts = backproject_masks(&depth, &masks, 1, &k, Sampling::new(0.001, f64::INFINITY, 1)?)?;
/// assert_eq!(pts, vec![vec![[0.0, 0.0, 1.0], [2.0, 0.0, 2.0]]]);
/// # Ok::<(), opg_py::rgbd::RgbdError>(())
/// ```
pub fn backproject_masks<T: DepthValue>(
    depth: &DepthImage<'_, T>,
    masks: &[bool],
    count: usize,
    k: &Intrinsics,
    sampling: Sampling,
) -> Result<Vec<Points>, RgbdError> {
    let pixels = depth.data.len();
    if count.checked_mul(pixels) != Some(masks.len()) {
        return Err(RgbdError::Size {
            what: "masks",
            len: masks.len(),
            expected: count.saturating_mul(pixels),
            detail: format!("({count}, {}, {})", depth.height, depth.width),
        });
    }
    let lifter = Lifter::new(*depth, k, sampling);
    if pixels == 0 {
        return Ok(vec![Vec::new(); count]);
    }
    Ok(masks
        .par_chunks_exact(pixels)
        .map(|mask| lifter.lift_mask(mask))
        .collect())
}

/// Lifts every distinct non-background label of a label image (`height × width`, row-major,
/// of the depth image's size) to its points. The default value (0) is background and gives no
/// segment; every other value (negative ones too) is one segment.
///
/// # Returns
/// The labels present anywhere in the image, ascending, and one point list per label, in the
/// same order, each in raster order (a label seen only off the stride's grid, or only where
/// depth is missing, has an empty list).
///
/// # Complexity
/// `O(h · w · log L)` for `L` labels, rows in parallel, merged in row order.
///
/// # Errors
/// [`RgbdError::Size`] when `labels` is not of the depth image's size.
pub fn backproject_labels<T: DepthValue, L: Label>(
    depth: &DepthImage<'_, T>,
    labels: &[L],
    k: &Intrinsics,
    sampling: Sampling,
) -> Result<(Vec<L>, Vec<Points>), RgbdError> {
    if labels.len() != depth.data.len() {
        return Err(RgbdError::Size {
            what: "labels",
            len: labels.len(),
            expected: depth.data.len(),
            detail: format!("({}, {})", depth.height, depth.width),
        });
    }
    let lifter = Lifter::new(*depth, k, sampling);
    let (w, s) = (depth.width, sampling.stride);
    // One map per band of rows (every row, for the label set; points on sampled rows only),
    // merged in band order: each label's points stay in raster order whatever the thread
    // count. A row is read in runs of one label, one map look-up a run.
    const BAND_ROWS: usize = 16;
    let bands = depth.height.div_ceil(BAND_ROWS);
    let rows: Vec<BTreeMap<L, Vec<[f32; 3]>>> = (0..bands)
        .into_par_iter()
        .map(|b| {
            let mut found: BTreeMap<L, Vec<[f32; 3]>> = BTreeMap::new();
            for v in b * BAND_ROWS..((b + 1) * BAND_ROWS).min(depth.height) {
                let row = &labels[v * w..(v + 1) * w];
                let sampled_row = v % s == 0;
                let mut u = 0;
                while u < w {
                    let l = row[u];
                    let end = u + row[u..].iter().position(|&x| x != l).unwrap_or(w - u);
                    if l != L::default() {
                        let points = found.entry(l).or_default();
                        if sampled_row {
                            // The sampled columns of the run [u, end).
                            for iu in u.div_ceil(s)..end.div_ceil(s) {
                                if let Some(p) = lifter.lift(iu, v / s) {
                                    points.push(p);
                                }
                            }
                        }
                    }
                    u = end;
                }
            }
            found
        })
        .collect();
    // Each label's list sized once, then filled band by band (one copy of every point).
    let mut sizes: BTreeMap<L, usize> = BTreeMap::new();
    for band in &rows {
        for (l, points) in band {
            *sizes.entry(*l).or_default() += points.len();
        }
    }
    let mut merged: BTreeMap<L, Vec<[f32; 3]>> = sizes
        .into_iter()
        .map(|(l, n)| (l, Vec::with_capacity(n)))
        .collect();
    for band in rows {
        for (l, points) in band {
            if let Some(m) = merged.get_mut(&l) {
                m.extend_from_slice(&points);
            }
        }
    }
    Ok(merged.into_iter().unzip())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn all() -> Sampling {
        Sampling::new(1.0, f64::INFINITY, 1).unwrap()
    }

    #[test]
    fn invalid_depths_give_no_point_and_order_is_raster() {
        let d = [1.0f32, 0.0, f32::NAN, 2.0, f32::INFINITY, 3.0];
        let depth = DepthImage::new(&d, 2, 3).unwrap();
        let k = Intrinsics::new(2.0, 4.0, 1.0, 0.5).unwrap();
        let pts = backproject_masks(&depth, &[true; 6], 1, &k, all()).unwrap();
        // (u, v) = (0, 0) z 1; (0, 1) z 2; (2, 1) z 3.
        assert_eq!(
            pts[0],
            vec![[-0.5, -0.125, 1.0], [-1.0, 0.25, 2.0], [1.5, 0.375, 3.0]]
        );
        let trunc = Sampling::new(1.0, 2.0, 1).unwrap();
        assert_eq!(
            backproject_masks(&depth, &[true; 6], 1, &k, trunc).unwrap()[0].len(),
            2
        );
    }

    #[test]
    fn labels_ascending_background_skipped_and_stride() {
        let d = [1u16; 16];
        let depth = DepthImage::new(&d, 4, 4).unwrap();
        let k = Intrinsics::new(1.0, 1.0, 0.0, 0.0).unwrap();
        #[rustfmt::skip]
        let labels: [i32; 16] = [
            5, 5, 0, 0,
            5, 5, 0, -2,
            0, 0, 9, 9,
            0, 0, 9, 9,
        ];
        let (ls, pts) = backproject_labels(&depth, &labels, &k, all()).unwrap();
        assert_eq!(ls, vec![-2, 5, 9]);
        assert_eq!(pts.iter().map(Vec::len).collect::<Vec<_>>(), vec![1, 4, 4]);
        let strided = Sampling::new(1.0, f64::INFINITY, 2).unwrap();
        let (ls, pts) = backproject_labels(&depth, &labels, &k, strided).unwrap();
        assert_eq!(ls, vec![-2, 5, 9]);
        assert_eq!(
            pts,
            vec![vec![], vec![[0.0, 0.0, 1.0]], vec![[2.0, 2.0, 1.0]]]
        );
        // The same as the masks of each label.
        let masks: Vec<bool> = ls
            .iter()
            .flat_map(|l| labels.iter().map(move |x| x == l))
            .collect();
        assert_eq!(
            backproject_masks(&depth, &masks, 3, &k, strided).unwrap(),
            pts
        );
    }

    #[test]
    fn bad_arguments_are_named() {
        let d = [1u16; 4];
        let depth = DepthImage::new(&d, 2, 2).unwrap();
        let k = Intrinsics::new(1.0, 1.0, 0.0, 0.0).unwrap();
        let e = backproject_masks(&depth, &[true; 6], 2, &k, all()).unwrap_err();
        assert!(e.to_string().contains("(2, 2, 2)"), "{e}");
        assert!(DepthImage::new(&d, 3, 2).is_err());
        assert!(Intrinsics::new(0.0, 1.0, 0.0, 0.0).is_err());
        assert!(Intrinsics::new(1.0, f64::NAN, 0.0, 0.0).is_err());
        let skew = [[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        assert!(Intrinsics::from_matrix(&skew).is_err());
        for (scale, trunc, stride) in [
            (0.0, 1.0, 1),
            (f64::NAN, 1.0, 1),
            (1.0, 0.0, 1),
            (1.0, 1.0, 0),
        ] {
            assert!(Sampling::new(scale, trunc, stride).is_err());
        }
        assert_eq!(
            backproject_masks(&depth, &[], 0, &k, all()).unwrap(),
            Vec::<Vec<[f32; 3]>>::new()
        );
    }

    proptest! {
        #[test]
        fn sparse_masks_skipping_empty_runs_match_the_pixel_loop(
            raw in proptest::collection::vec(0u16..3000, 7 * 150),
            draw in proptest::collection::vec(0u8..40, 7 * 150),
        ) {
            // 150 columns: two full runs of 64 and a partial one per row; ~2.5 % of pixels set.
            let depth = DepthImage::new(&raw, 7, 150).unwrap();
            let k = Intrinsics::new(100.0, 100.0, 75.0, 3.0).unwrap();
            let sampling = Sampling::new(1.0 / 5000.0, f64::INFINITY, 1).unwrap();
            let mask: Vec<bool> = draw.iter().map(|&d| d == 0).collect();
            let lifter = Lifter::new(depth, &k, sampling);
            let fast = lifter.lift_mask(&mask);
            prop_assert_eq!(&fast, &lifter.lift_where(|i| mask[i]));
            let set_with_depth = mask.iter().zip(&raw).filter(|(m, r)| **m && **r > 0).count();
            prop_assert_eq!(fast.len(), set_with_depth);
        }

        #[test]
        fn label_runs_match_the_masks_of_each_label(
            raw in proptest::collection::vec(0u16..3000, 37 * 21),
            // Runs: a label and a length each, laid out in raster order (runs cross rows).
            runs in proptest::collection::vec((-2i32..4, 1usize..30), 1..80),
            stride in 1usize..4,
        ) {
            // 37 rows: more than two bands of 16 rows.
            let labels: Vec<i32> = runs
                .iter()
                .flat_map(|&(l, n)| std::iter::repeat_n(l, n))
                .chain(std::iter::repeat(0))
                .take(raw.len())
                .collect();
            let depth = DepthImage::new(&raw, 37, 21).unwrap();
            let k = Intrinsics::new(30.0, 30.0, 10.0, 18.0).unwrap();
            let sampling = Sampling::new(1.0 / 5000.0, 0.5, stride).unwrap();
            let (ls, pts) = backproject_labels(&depth, &labels, &k, sampling).unwrap();
            let mut present: Vec<i32> = labels.iter().copied().filter(|&l| l != 0).collect();
            present.sort_unstable();
            present.dedup();
            prop_assert_eq!(&ls, &present);
            let masks: Vec<bool> = ls
                .iter()
                .flat_map(|l| labels.iter().map(move |x| x == l))
                .collect();
            prop_assert_eq!(pts, backproject_masks(&depth, &masks, ls.len(), &k, sampling).unwrap());
        }

        #[test]
        fn points_reproject_to_their_pixels(
            fx in 50.0f64..900.0, fy in 50.0f64..900.0, cx in -10.0f64..40.0, cy in -10.0f64..40.0,
            raw in proptest::collection::vec(0u16..20000, 30 * 20),
            stride in 1usize..4,
        ) {
            let depth = DepthImage::new(&raw, 20, 30).unwrap();
            let k = Intrinsics::new(fx, fy, cx, cy).unwrap();
            let sampling = Sampling::new(1.0 / 5000.0, f64::INFINITY, stride).unwrap();
            let pts = backproject_masks(&depth, &vec![true; raw.len()], 1, &k, sampling).unwrap();
            let mut expected = Vec::new();
            for v in (0..20).step_by(stride) {
                for u in (0..30).step_by(stride) {
                    if raw[v * 30 + u] > 0 {
                        expected.push((u, v, f64::from(raw[v * 30 + u]) / 5000.0));
                    }
                }
            }
            prop_assert_eq!(pts[0].len(), expected.len());
            for (p, (u, v, z)) in pts[0].iter().zip(expected) {
                let [pu, pv] = k.project(p.map(f64::from)).unwrap();
                prop_assert!((pu - u as f64).abs() < 1e-3 && (pv - v as f64).abs() < 1e-3);
                prop_assert!((f64::from(p[2]) - z).abs() < 1e-6);
            }
        }
    }
}
