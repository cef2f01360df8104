//! A deterministic, model-free segmenter from depth alone (behind `opg.segment_depth` and
//! `python -m opg map-rgbd --segmenter depth-edges`): objects are the connected regions of a
//! depth image between depth discontinuities and surface creases, minus the regions that look
//! like structure (floor, walls, ceiling). Plain Rust, nothing here knows about Python.
//!
//! 1. Each valid pixel is lifted to the camera optical frame (design.md §3) and its surface
//!    normal estimated from its four neighbours (central differences).
//! 2. Two 4-neighbours are **separated** when their depths differ by more than
//!    `depth_jump_rel · min(z) + depth_jump_abs_m` (an occluding edge), or when both have a
//!    normal and the normals differ by more than `crease_deg` (a fold: the floor meeting a
//!    wall or a cabinet's side, a box's edge).
//! 3. Connected components of valid pixels over the links that are not separated (4-connected,
//!    union–find): the image's smooth surfaces.
//! 4. With the camera pose, each surface's world points decide whether it is **structure**
//!    when it spans more than `structure_height_m` vertically (a wall from floor to ceiling) or
//!    more than `structure_span_m` horizontally (floor, a long wall), when it holds more than
//!    `max_area_fraction` of the image, when it faces up (mean normal within `horizontal_deg`
//!    of vertical) within `floor_tolerance_m` above the frame's floor (the 2nd percentile of
//!    its valid heights), when it faces down above the camera (a ceiling), or when it is
//!    vertical, reaches the image's top row and comes within `wall_floor_gap_m` of the floor
//!    or spans `wall_min_height_m` or reaches the bottom row too (a wall running out of view).
//! 5. The pixels left are joined again, now across creases (only depth jumps separate): the
//!    faces of one box become one object. Components of at least `min_pixels` pixels, at least
//!    `min_normal_fraction` of them with a normal, are the objects, numbered 1, 2, … in raster
//!    order of their first pixel.
//!
//! The output is a pure function of the inputs (no randomness, no thread-dependent order).
//! Limits: world z must be up (design.md §3); objects that touch without a depth jump (a cup on
//! its table, a book lying flat on a desk, two boxes side by side) come out as one; a small
//! piece of wall that passes none of the structure tests joins the object it touches; a large
//! object seen close up may be taken for structure.
#![forbid(unsafe_code)]

use crate::pose::RigidTransform;
use crate::rgbd::{DepthImage, DepthValue, Intrinsics, RgbdError};
use petgraph::unionfind::UnionFind;

/// Settings of [`segment_depth`], each with its reason (from a dict in Python: missing keys
/// keep their defaults, unknown keys are refused).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DepthSegmentConfig {
    /// Relative depth jump that separates neighbours. Default 0.03: the floor seen at 8 m
    /// from 1.2 m up changes by ~3 % per pixel at 320 px and 90°, an occluding edge by more.
    pub depth_jump_rel: f64,
    /// Absolute part of the jump (m). Default 0.02: sensor quantisation (TUM: 0.2 mm per unit)
    /// and noise at close range.
    pub depth_jump_abs_m: f64,
    /// Normal difference that separates neighbours into different surfaces (degrees); ≥ 180
    /// turns creases off. Default 15: box edges and object–support contacts are 90°, but the
    /// normals next to a crease are blended over a pixel or two (central differences), so a
    /// loose threshold lets a surface leak through a contact line into the next; depth noise
    /// of real sensors needs a looser one (or smoothing) at the price of such leaks.
    pub crease_deg: f64,
    /// Components with fewer pixels are dropped. Default 40 (at 320 × 240: 0.05 %).
    pub min_pixels: usize,
    /// Components holding more than this fraction of the image are structure. Default 0.25.
    pub max_area_fraction: f64,
    /// Components spanning more than this vertically (m) are structure (walls). Default 2.0:
    /// above most furniture, below a floor-to-ceiling wall (2.4–2.7 m).
    pub structure_height_m: f64,
    /// Components spanning more than this horizontally (m) are structure. Default 3.0: larger
    /// than a bed or a sofa.
    pub structure_span_m: f64,
    /// An upward-facing component at most this far above the frame's floor height (m) is
    /// structure (floor). Default 0.05.
    pub floor_tolerance_m: f64,
    /// A component whose mean normal is within this of vertical (degrees) is horizontal, within
    /// this of horizontal vertical. Default 20.
    pub horizontal_deg: f64,
    /// A vertical component that reaches the image's top row and comes within this of the
    /// frame's floor (m) is structure (a wall). Default 0.15. Negative turns the test off.
    pub wall_floor_gap_m: f64,
    /// A vertical component that reaches the image's top row and spans at least this
    /// vertically (m) is structure too (a wall above furniture that hides its foot).
    /// Default 1.0.
    pub wall_min_height_m: f64,
    /// Objects need at least this fraction of pixels with a normal. Default 0.2: the far
    /// floor and ceiling, seen at a grazing angle, break into one-row strips between depth
    /// jumps whose pixels have no normal, while a small object's pixels are mostly edge
    /// (measured on the fixture apartment's frames: 0 → precision 0.585, recall 0.655; 0.2 →
    /// 0.597, 0.638; 0.5 → 0.607, 0.586).
    pub min_normal_fraction: f64,
}

impl Default for DepthSegmentConfig {
    fn default() -> Self {
        DepthSegmentConfig {
            depth_jump_rel: 0.03,
            depth_jump_abs_m: 0.02,
            crease_deg: 15.0,
            min_pixels: 40,
            max_area_fraction: 0.25,
            structure_height_m: 2.0,
            structure_span_m: 3.0,
            floor_tolerance_m: 0.05,
            horizontal_deg: 20.0,
            wall_floor_gap_m: 0.15,
            wall_min_height_m: 1.0,
            min_normal_fraction: 0.2,
        }
    }
}

impl DepthSegmentConfig {
    /// Checks every field.
    ///
    /// # Errors
    /// [`RgbdError::Parameter`] naming the first field out of range.
    pub fn validate(&self) -> Result<(), RgbdError> {
        let bad = |name: &'static str, value: f64, reason: &'static str| {
            Err(RgbdError::Parameter {
                name,
                value: value.to_string(),
                reason,
            })
        };
        for (name, v) in [
            ("depth_jump_rel", self.depth_jump_rel),
            ("depth_jump_abs_m", self.depth_jump_abs_m),
            ("crease_deg", self.crease_deg),
            ("structure_height_m", self.structure_height_m),
            ("structure_span_m", self.structure_span_m),
            ("floor_tolerance_m", self.floor_tolerance_m),
            ("horizontal_deg", self.horizontal_deg),
            ("wall_min_height_m", self.wall_min_height_m),
            ("min_normal_fraction", self.min_normal_fraction),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(name, v, "must be finite and ≥ 0");
            }
        }
        if !self.wall_floor_gap_m.is_finite() {
            return bad(
                "wall_floor_gap_m",
                self.wall_floor_gap_m,
                "must be finite (negative: off)",
            );
        }
        if !(self.max_area_fraction.is_finite()
            && self.max_area_fraction > 0.0
            && self.max_area_fraction <= 1.0)
        {
            return bad(
                "max_area_fraction",
                self.max_area_fraction,
                "must be in (0, 1]",
            );
        }
        Ok(())
    }
}

/// The segmentation of one depth image.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DepthSegments {
    /// Per pixel (row-major): 0 = no object (structure, dropped, edge or no depth), else the
    /// object's number, 1..=`objects`, in raster order of the objects' first pixels.
    pub labels: Vec<u32>,
    /// Per pixel: whether it belongs to a structure component (floor, wall, ceiling).
    pub structure: Vec<bool>,
    /// The number of objects.
    pub objects: u32,
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn unit_cross(a: [f64; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let c = [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ];
    let n = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
    (n > 0.0 && n.is_finite()).then(|| c.map(|v| v / n))
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// A percentile (0–1) of `v` by sorting (total order), `None` when empty.
fn percentile(mut v: Vec<f64>, q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    Some(v[i])
}

/// Segments a depth image into objects and structure (see the module docs for the method).
///
/// # Arguments
/// - `depth`: the depth image (raw units, `z = raw · depth_scale`; 0 or non-finite = none).
/// - `k`: the camera's intrinsics.
/// - `depth_scale`: metres per raw unit (TUM 1/5000), finite and > 0.
/// - `world_from_camera`: the camera's pose (world z up), for heights and the vertical.
/// - `cfg`: the thresholds.
///
/// # Returns
/// The per-pixel object numbers and structure mask ([`DepthSegments`]).
///
/// # Errors
/// [`RgbdError::Parameter`] for a bad `depth_scale` or configuration.
///
/// # Complexity
/// `O(h · w · α(h · w))` (union–find), plus a sort of the heights for the floor estimate.
#[allow(clippy::needless_range_loop)]
pub fn segment_depth<T: DepthValue>(
    depth: &DepthImage<'_, T>,
    k: &Intrinsics,
    depth_scale: f64,
    world_from_camera: &RigidTransform,
    cfg: &DepthSegmentConfig,
) -> Result<DepthSegments, RgbdError> {
    cfg.validate()?;
    if !(depth_scale.is_finite() && depth_scale > 0.0) {
        return Err(RgbdError::Parameter {
            name: "depth_scale",
            value: depth_scale.to_string(),
            reason: "must be finite and > 0 (metres per raw depth unit, e.g. 1/5000 for TUM)",
        });
    }
    let (h, w) = (depth.height(), depth.width());
    let n = h * w;
    // 1. Points (camera frame) and normals.
    let mut pts: Vec<Option<[f64; 3]>> = Vec::with_capacity(n);
    for v in 0..h {
        for u in 0..w {
            let z = depth.raw_at(v * w + u) * depth_scale;
            pts.push((z.is_finite() && z > 0.0).then(|| {
                [
                    (u as f64 - k.cx) * z / k.fx,
                    (v as f64 - k.cy) * z / k.fy,
                    z,
                ]
            }));
        }
    }
    let jump = |a: [f64; 3], b: [f64; 3]| {
        (a[2] - b[2]).abs() > cfg.depth_jump_rel * a[2].min(b[2]) + cfg.depth_jump_abs_m
    };
    let mut normals: Vec<Option<[f64; 3]>> = vec![None; n];
    for v in 1..h.saturating_sub(1) {
        for u in 1..w.saturating_sub(1) {
            let i = v * w + u;
            let (Some(c), Some(l), Some(r), Some(t), Some(b)) =
                (pts[i], pts[i - 1], pts[i + 1], pts[i - w], pts[i + w])
            else {
                continue;
            };
            if [l, r, t, b].iter().any(|&q| jump(c, q)) {
                continue;
            }
            // Oriented towards the camera (−z of the optical frame).
            normals[i] = unit_cross(sub(r, l), sub(b, t))
                .map(|nm| if dot(nm, c) > 0.0 { nm.map(|x| -x) } else { nm });
        }
    }
    let cos_crease = cfg.crease_deg.min(180.0).to_radians().cos();
    let linked = |a: usize, b: usize| -> bool {
        let (Some(pa), Some(pb)) = (pts[a], pts[b]) else {
            return false;
        };
        if jump(pa, pb) {
            return false;
        }
        // A pixel without a normal (at the image's border, next to a depth jump) joins no
        // surface here: a border row would otherwise chain every surface it touches.
        match (normals[a], normals[b]) {
            (Some(na), Some(nb)) => cfg.crease_deg >= 180.0 || dot(na, nb) >= cos_crease,
            _ => false,
        }
    };
    // 3. Components.
    let mut parent = UnionFind::<u32>::new(n);
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            if pts[i].is_none() {
                continue;
            }
            if u + 1 < w && linked(i, i + 1) {
                parent.union(i as u32, (i + 1) as u32);
            }
            if v + 1 < h && linked(i, i + w) {
                parent.union(i as u32, (i + w) as u32);
            }
        }
    }
    // 4. Per component: pixel count, height range, horizontal box, normal sum.
    #[derive(Clone, Copy)]
    struct Stats {
        pixels: usize,
        lo: [f64; 3],
        hi: [f64; 3],
        z_sum: f64,
        top_row: bool,
        bottom_row: bool,
        normal: [f64; 3],
    }
    let empty = Stats {
        pixels: 0,
        lo: [f64::INFINITY; 3],
        hi: [f64::NEG_INFINITY; 3],
        z_sum: 0.0,
        top_row: false,
        bottom_row: false,
        normal: [0.0; 3],
    };
    let mut root_of = vec![u32::MAX; n];
    let mut comp_index: Vec<u32> = vec![u32::MAX; n];
    let mut stats: Vec<Stats> = Vec::new();
    let mut heights = Vec::new();
    let r = world_from_camera;
    for i in 0..n {
        let Some(p) = pts[i] else { continue };
        let root = parent.find_mut(i as u32) as usize;
        root_of[i] = root as u32;
        if comp_index[root] == u32::MAX {
            comp_index[root] = stats.len() as u32;
            stats.push(empty);
        }
        let s = &mut stats[comp_index[root] as usize];
        let q = r.apply_f64(p);
        s.pixels += 1;
        for a in 0..3 {
            s.lo[a] = s.lo[a].min(q[a]);
            s.hi[a] = s.hi[a].max(q[a]);
        }
        s.z_sum += q[2];
        s.top_row |= i < w;
        s.bottom_row |= i >= n - w;
        heights.push(q[2]);
        if let Some(nm) = normals[i] {
            let nw = r.rotate_f64(nm);
            for a in 0..3 {
                s.normal[a] += nw[a];
            }
        }
    }
    let floor = percentile(heights, 0.02);
    let camera_z = r.apply_f64([0.0; 3])[2];
    let cos_horizontal = cfg.horizontal_deg.min(90.0).to_radians().cos();
    // 1 = structure.
    let kind: Vec<u8> = stats
        .iter()
        .map(|s| {
            let mean_z = s.z_sum / s.pixels as f64;
            let nn = dot(s.normal, s.normal).sqrt();
            let up = nn > 0.0 && s.normal[2] / nn >= cos_horizontal;
            let down = nn > 0.0 && s.normal[2] / nn <= -cos_horizontal;
            let floor_like = up && floor.is_some_and(|f| mean_z - f <= cfg.floor_tolerance_m);
            let ceiling_like = down && mean_z > camera_z;
            // A vertical surface from the floor up past the top of the view: a wall (a
            // wardrobe or a fridge seen close up looks the same, and is lost).
            let vertical =
                nn > 0.0 && (s.normal[2] / nn).abs() <= cfg.horizontal_deg.to_radians().sin();
            let wall_like = vertical
                && s.top_row
                && (s.bottom_row
                    || floor.is_some_and(|f| s.lo[2] - f <= cfg.wall_floor_gap_m)
                    || s.hi[2] - s.lo[2] >= cfg.wall_min_height_m);
            let span = (s.hi[0] - s.lo[0]).max(s.hi[1] - s.lo[1]);
            let structure = s.hi[2] - s.lo[2] > cfg.structure_height_m
                || span > cfg.structure_span_m
                || s.pixels as f64 > cfg.max_area_fraction * n as f64
                || floor_like
                || ceiling_like
                || wall_like;
            u8::from(structure)
        })
        .collect();
    let surface_structure = |i: usize| {
        root_of[i] != u32::MAX
            && normals[i].is_some()
            && kind[comp_index[root_of[i] as usize] as usize] == 1
    };
    // A pixel without a normal is structure when a neighbour on its side of every depth jump
    // is (the border rows and jump edges of walls and floor).
    let mut structure = vec![false; n];
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            let Some(p) = pts[i] else { continue };
            structure[i] = if normals[i].is_some() {
                surface_structure(i)
            } else {
                [
                    (u > 0).then(|| i - 1),
                    (u + 1 < w).then_some(i + 1),
                    (v > 0).then(|| i - w),
                    (v + 1 < h).then_some(i + w),
                ]
                .into_iter()
                .flatten()
                .any(|j| surface_structure(j) && pts[j].is_some_and(|q| !jump(p, q)))
            };
        }
    }
    // 5. Objects: the rest joined across creases (the faces of one box, a cup and its
    // table: only depth jumps separate), numbered in raster order, small ones dropped.
    let mut parent = UnionFind::<u32>::new(n);
    let free = |i: usize| pts[i].is_some() && !structure[i];
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            if !free(i) {
                continue;
            }
            let p = pts[i].unwrap_or_default();
            for j in [(u + 1 < w).then_some(i + 1), (v + 1 < h).then_some(i + w)]
                .into_iter()
                .flatten()
            {
                if free(j) && !jump(p, pts[j].unwrap_or_default()) {
                    parent.union(i as u32, j as u32);
                }
            }
        }
    }
    let mut size = vec![0usize; n];
    let mut with_normal = vec![0usize; n];
    for i in 0..n {
        if free(i) {
            let r = parent.find_mut(i as u32) as usize;
            size[r] += 1;
            with_normal[r] += usize::from(normals[i].is_some());
        }
    }
    let mut number = vec![0u32; n];
    let mut objects = 0u32;
    let mut labels = vec![0u32; n];
    for i in 0..n {
        if !free(i) {
            continue;
        }
        let root = parent.find_mut(i as u32) as usize;
        if size[root] < cfg.min_pixels
            || (with_normal[root] as f64) < cfg.min_normal_fraction * size[root] as f64
        {
            continue;
        }
        if number[root] == 0 {
            objects += 1;
            number[root] = objects;
        }
        labels[i] = number[root];
    }
    Ok(DepthSegments {
        labels,
        structure,
        objects,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = 120;
    const H: usize = 90;

    fn k() -> Intrinsics {
        Intrinsics::new(60.0, 60.0, 59.5, 44.5).unwrap()
    }

    /// A camera 1 m above the floor looking straight down (optical z = world −z), so depth is
    /// 1 m on the floor and less on boxes standing on it.
    fn looking_down() -> RigidTransform {
        RigidTransform::from_matrix(
            &[
                [1.0, 0.0, 0.0, 0.0],
                [0.0, -1.0, 0.0, 0.0],
                [0.0, 0.0, -1.0, 1.0],
                [0.0, 0.0, 0.0, 1.0],
            ],
            "world_from_camera",
        )
        .unwrap()
    }

    /// Depth (TUM units) of the floor with boxes of `(u0, v0, u1, v1, height_m)`.
    fn scene(boxes: &[(usize, usize, usize, usize, f64)]) -> Vec<u16> {
        let mut d = vec![5000u16; W * H];
        for &(u0, v0, u1, v1, height) in boxes {
            for v in v0..v1 {
                for u in u0..u1 {
                    d[v * W + u] = ((1.0 - height) * 5000.0) as u16;
                }
            }
        }
        d
    }

    fn run(d: &[u16], cfg: &DepthSegmentConfig) -> DepthSegments {
        let img = DepthImage::new(d, H, W).unwrap();
        segment_depth(&img, &k(), 1.0 / 5000.0, &looking_down(), cfg).unwrap()
    }

    #[test]
    fn boxes_on_the_floor_are_objects_and_the_floor_is_structure() {
        let d = scene(&[(10, 10, 30, 30, 0.3), (60, 40, 90, 70, 0.5)]);
        let s = run(&d, &DepthSegmentConfig::default());
        assert_eq!(s.objects, 2);
        assert_eq!(s.labels[20 * W + 20], 1);
        assert_eq!(s.labels[50 * W + 70], 2);
        assert!(s.structure[80 * W + 10], "the floor");
        assert!(!s.structure[20 * W + 20]);
        // Every pixel of a box's inside belongs to it.
        for v in 11..29 {
            for u in 11..29 {
                assert_eq!(s.labels[v * W + u], 1, "({u}, {v})");
            }
        }
        // Deterministic.
        assert_eq!(s, run(&d, &DepthSegmentConfig::default()));
    }

    #[test]
    fn small_regions_are_dropped_and_holes_are_nothing() {
        let mut d = scene(&[(10, 10, 14, 14, 0.3)]);
        d[60 * W + 60] = 0;
        let s = run(&d, &DepthSegmentConfig::default());
        assert_eq!(s.objects, 0, "16 px < min_pixels");
        assert_eq!(s.labels[12 * W + 12], 0);
        assert!(!s.structure[12 * W + 12], "dropped, not structure");
        assert!(!s.structure[60 * W + 60], "no depth");
        let s = run(
            &d,
            &DepthSegmentConfig {
                min_pixels: 10,
                ..DepthSegmentConfig::default()
            },
        );
        assert_eq!(s.objects, 1);
    }

    #[test]
    fn bad_parameters_are_refused() {
        let d = scene(&[]);
        let img = DepthImage::new(&d, H, W).unwrap();
        let e = segment_depth(&img, &k(), 0.0, &looking_down(), &Default::default());
        assert!(e.unwrap_err().to_string().starts_with("depth_scale = 0"));
        let cfg = DepthSegmentConfig {
            max_area_fraction: 0.0,
            ..DepthSegmentConfig::default()
        };
        let e = segment_depth(&img, &k(), 0.0002, &looking_down(), &cfg);
        assert!(e.unwrap_err().to_string().starts_with("max_area_fraction"));
        let empty: [u16; 0] = [];
        let img = DepthImage::new(&empty, 0, 0).unwrap();
        let s = segment_depth(&img, &k(), 0.0002, &looking_down(), &Default::default()).unwrap();
        assert_eq!(s.objects, 0);
    }
}
