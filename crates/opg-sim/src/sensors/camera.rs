//! RGB-D-like segments from a pinhole camera (the SAM + depth input of paper §III-A): each
//! visible object yields points sampled on its box faces that face the camera, a mask centroid
//! and area, a feature, a label and a caption; with over- and under-segmentation sometimes
//! (`docs/evaluation.md`: "depth noise σ = 1 % of depth; over- and under-segmentation
//! sometimes").

use super::{
    ConfidenceModel, FeatureModel, Occluders, SensorError, chance, check_positive,
    check_probability, check_range, check_sigma, gaussian, is_false, is_zero,
};
use crate::truth::SimSegment;
use crate::world::{Object, Scene};
use nalgebra::{Isometry3, Point3, Vector3};
use opg_core::recording::{CameraIntrinsics, Segment};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Settings of the segment model; `Default` is the standard condition.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Objects whose centre is nearer than this along the optical axis are not segmented (m).
    pub min_depth_m: f64,
    /// Objects whose centre is deeper than this are not segmented (m).
    pub max_depth_m: f64,
    /// Probability that a visible object yields no segment.
    pub miss_probability: f64,
    /// Probability that a segment's label is the object's near category.
    pub label_confusion_probability: f64,
    /// Depth noise: each point is scaled along its camera ray by `1 + N(0, σ)` (σ = 1 %).
    pub depth_sigma_fraction: f64,
    /// One point per `stride × stride` pixels of projected area (px).
    pub point_stride_px: f64,
    /// A visible object gets at least this many samples (or one per pixel of its mask, if
    /// fewer), so that small objects are not lost to the stride.
    pub min_sampled_points: usize,
    /// Most points one object's segment gets (a merged segment is thinned to it).
    pub max_points_per_segment: usize,
    /// Segments with fewer points are not emitted (the mapper rejects them too).
    pub min_points_per_segment: usize,
    /// Probability that an object's points are split into two segments.
    pub over_segmentation_probability: f64,
    /// Probability that a regular object's segment is merged with its support parent's.
    pub under_segmentation_probability: f64,
    /// Confidence of segments against depth.
    pub confidence: ConfidenceModel,
    /// Depth noise growing with the square of the depth: σ adds `k·z²` (m, `k` in 1/m;
    /// realistic 0.0025, Kinect-like, `docs/perception.md`). It shares the draw of
    /// `depth_sigma_fraction`: a point at depth z is scaled by `1 + (σ_f + k·z)·N(0, 1)`.
    #[serde(skip_serializing_if = "is_zero")]
    pub depth_sigma_quadratic_per_m: f64,
    /// Probability that a segment carries no label (an empty string; realistic condition).
    #[serde(skip_serializing_if = "is_zero")]
    pub unlabelled_probability: f64,
    /// Probability that a captioner gives only the generic caption `"a <category>"`.
    #[serde(skip_serializing_if = "is_zero")]
    pub caption_generic_probability: f64,
    /// Probability that a (not generic) caption names a wrong colour or material.
    #[serde(skip_serializing_if = "is_zero")]
    pub caption_wrong_attribute_probability: f64,
    /// Whether rendered RGB-D frames (`opg world record --rgbd`, [`crate::record_rgbd`]) get
    /// this camera's depth noise too: each depth pixel z scaled by
    /// `1 + (depth_sigma_fraction + depth_sigma_quadratic_per_m·z)·N(0, 1)`
    /// ([`super::rgbd::DepthNoise`]). Off in the standard condition (its rendered depth is
    /// ground truth, as before), on in the realistic one.
    #[serde(skip_serializing_if = "is_false")]
    pub rgbd_depth_noise: bool,
}

/// Colour words a captioner may name (the world generator's).
pub const CAPTION_COLOURS: &[&str] = &[
    "red", "blue", "green", "yellow", "white", "black", "brown", "gray", "pink", "purple",
];

/// Material words a captioner may name.
pub const CAPTION_MATERIALS: &[&str] = &[
    "wooden", "metal", "marble", "plastic", "leather", "fabric", "glass", "ceramic", "stone",
];

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            min_depth_m: 0.1,
            max_depth_m: 6.0,
            miss_probability: 0.10,
            label_confusion_probability: 0.03,
            depth_sigma_fraction: 0.01,
            point_stride_px: 4.0,
            min_sampled_points: 64,
            max_points_per_segment: 500,
            min_points_per_segment: 16,
            over_segmentation_probability: 0.05,
            under_segmentation_probability: 0.03,
            confidence: ConfidenceModel::default(),
            depth_sigma_quadratic_per_m: 0.0,
            unlabelled_probability: 0.0,
            caption_generic_probability: 0.0,
            caption_wrong_attribute_probability: 0.0,
            rgbd_depth_noise: false,
        }
    }
}

impl CameraConfig {
    pub(super) fn validate(&self) -> Result<(), SensorError> {
        check_range(
            "camera.min_depth_m",
            self.min_depth_m,
            1e-6,
            self.max_depth_m,
        )?;
        check_positive("camera.max_depth_m", self.max_depth_m)?;
        check_probability("camera.miss_probability", self.miss_probability)?;
        check_probability(
            "camera.label_confusion_probability",
            self.label_confusion_probability,
        )?;
        check_sigma("camera.depth_sigma_fraction", self.depth_sigma_fraction)?;
        check_range("camera.point_stride_px", self.point_stride_px, 0.1, 1e4)?;
        if !(1..=1_000_000).contains(&self.max_points_per_segment) {
            return Err(super::invalid(
                "camera.max_points_per_segment",
                format!("is {}; must be in 1..=1000000", self.max_points_per_segment),
            ));
        }
        check_probability(
            "camera.over_segmentation_probability",
            self.over_segmentation_probability,
        )?;
        check_probability(
            "camera.under_segmentation_probability",
            self.under_segmentation_probability,
        )?;
        check_range(
            "camera.depth_sigma_quadratic_per_m",
            self.depth_sigma_quadratic_per_m,
            0.0,
            1.0,
        )?;
        check_probability("camera.unlabelled_probability", self.unlabelled_probability)?;
        check_probability(
            "camera.caption_generic_probability",
            self.caption_generic_probability,
        )?;
        check_probability(
            "camera.caption_wrong_attribute_probability",
            self.caption_wrong_attribute_probability,
        )?;
        self.confidence.validate("camera.confidence")
    }
}

/// A segment under construction (f64, with the pixel of every point).
#[derive(Clone, Debug)]
struct Raw {
    object_ids: Vec<u32>,
    points: Vec<[f64; 3]>,
    pixels: Vec<[f64; 2]>,
    area_px: f64,
    label: String,
    caption: String,
    feature: Vec<f32>,
    confidence: f32,
    /// The object's longest box axis in the camera frame (for over-segmentation).
    long_axis: Vector3<f64>,
}

/// One face of an oriented box: centre, outward unit normal and the two half-extent vectors.
#[derive(Clone, Copy, Debug)]
struct Face {
    centre: Vector3<f64>,
    normal: Vector3<f64>,
    half_u: Vector3<f64>,
    half_v: Vector3<f64>,
}

/// The segments one camera sees.
///
/// An object is segmented when its centre is in front of the camera within
/// `[min_depth_m, max_depth_m]`, the floor-plan sight line from the camera to its centre is clear,
/// the miss draw spares it, and at least `min_points_per_segment` of its sampled points project
/// into the image. Points are sampled uniformly on the faces that face the camera, one per
/// `point_stride_px²` of estimated projected area (at least `min_sampled_points`, at most one
/// per pixel), those outside the image dropped, thinned to
/// at most `max_points_per_segment`; each is
/// then scaled along its ray by `1 + N(0, depth_sigma_fraction)` (which keeps its pixel).
/// Afterwards, in ascending id order, a regular object may be merged with its parent's segment
/// (under-segmentation: label, feature, caption of the one with more points, both truth ids),
/// and a remaining single-object segment may be split in two by the plane through its centroid
/// across the object's longest axis (over-segmentation: each half its own view feature).
///
/// # Arguments
/// `world_from_camera` — optical frame (x right, y down, z forward); `features` built from
/// `scene`; `rng` — the frame's generator.
///
/// # Returns
/// Segments with their truth, ordered by their smallest truth id, halves of a split in order;
/// points in the camera frame.
///
/// # Complexity
/// O(n·(w + d) + P) for n objects, w occluders, feature dimension d, P points.
pub fn camera_segments(
    scene: &Scene,
    occluders: &Occluders,
    features: &FeatureModel,
    world_from_camera: &Isometry3<f64>,
    intrinsics: &CameraIntrinsics,
    cfg: &CameraConfig,
    rng: &mut ChaCha8Rng,
) -> Vec<SimSegment> {
    let mut objects: Vec<&Object> = scene.objects.iter().collect();
    objects.sort_by_key(|o| o.id);
    let mut raws: BTreeMap<u32, Raw> = BTreeMap::new();
    for o in &objects {
        if let Some(r) = object_segment(
            o,
            occluders,
            features,
            world_from_camera,
            intrinsics,
            cfg,
            rng,
        ) {
            raws.insert(o.id, r);
        }
    }
    let merged = under_segment(&objects, &mut raws, cfg, rng);
    let mut out = Vec::new();
    for (id, raw) in raws {
        if merged.contains(&id) {
            out.push(raw);
        } else if chance(rng, cfg.over_segmentation_probability) {
            out.extend(over_segment(raw, features, rng));
        } else {
            out.push(raw);
        }
    }
    out.into_iter()
        .filter(|r| r.points.len() >= cfg.min_points_per_segment)
        .map(|r| finish(r, intrinsics))
        .collect()
}

/// The segment of one object, if it is visible, not missed and has enough points in the image.
fn object_segment(
    o: &Object,
    occluders: &Occluders,
    features: &FeatureModel,
    world_from_camera: &Isometry3<f64>,
    k: &CameraIntrinsics,
    cfg: &CameraConfig,
    rng: &mut ChaCha8Rng,
) -> Option<Raw> {
    let category = features.object_category(o.id)?;
    let camera_from_world = world_from_camera.inverse();
    let cam = world_from_camera.translation.vector;
    let centre_c = camera_from_world * Point3::from(o.center);
    // With object occlusion every sampled point is tested in 3D instead (a partial segment).
    let centre_in_sight = || {
        occluders.occlude_by_objects()
            || occluders.line_of_sight_to_object([cam.x, cam.y], [o.center[0], o.center[1]], o.id)
    };
    if centre_c.z < cfg.min_depth_m
        || centre_c.z > cfg.max_depth_m
        || !centre_in_sight()
        || chance(rng, cfg.miss_probability)
    {
        return None;
    }
    let (points, pixels, area_px) =
        sample_visible_faces(o, occluders, world_from_camera, k, cfg, rng);
    if points.len() < cfg.min_points_per_segment {
        return None;
    }
    let mut label = features.observed_label(category, cfg.label_confusion_probability, rng);
    if chance(rng, cfg.unlabelled_probability) {
        label.clear();
    }
    let feature = features.view_feature(o.id, rng)?;
    let confidence = cfg.confidence.sample(centre_c.z, cfg.max_depth_m, rng);
    let caption = caption(o, cfg, rng);
    Some(Raw {
        object_ids: vec![o.id],
        points,
        pixels,
        area_px,
        label,
        caption,
        feature,
        confidence,
        long_axis: camera_from_world * longest_axis(o),
    })
}

/// What a captioner says of an object: with `caption_generic_probability` the generic
/// `"a <category>"`, else with `caption_wrong_attribute_probability` the scene's caption with one
/// colour or material word swapped for another (or a wrong colour added when it names none),
/// else the scene's caption. Draws nothing when both probabilities are 0.
fn caption(o: &Object, cfg: &CameraConfig, rng: &mut ChaCha8Rng) -> String {
    if chance(rng, cfg.caption_generic_probability) {
        return with_article(&o.category);
    }
    if chance(rng, cfg.caption_wrong_attribute_probability) {
        return wrong_attribute(&o.caption, rng);
    }
    o.caption.clone()
}

/// "a chair", "an armchair".
fn with_article(noun: &str) -> String {
    let vowel = noun.starts_with(['a', 'e', 'i', 'o', 'u']);
    format!("{} {noun}", if vowel { "an" } else { "a" })
}

/// The caption with one of its colour or material words (uniformly) replaced by another word of
/// the same list, or a wrong colour inserted after the article when it has none.
fn wrong_attribute(caption: &str, rng: &mut ChaCha8Rng) -> String {
    let mut words: Vec<String> = caption.split(' ').map(str::to_string).collect();
    let attrs: Vec<(usize, &[&str])> = words
        .iter()
        .enumerate()
        .filter_map(|(i, w)| {
            [CAPTION_COLOURS, CAPTION_MATERIALS]
                .into_iter()
                .find(|list| list.contains(&w.as_str()))
                .map(|list| (i, list))
        })
        .collect();
    if attrs.is_empty() {
        let colour = CAPTION_COLOURS[rng.random_range(0..CAPTION_COLOURS.len())];
        let at = usize::from(matches!(
            words.first().map(String::as_str),
            Some("a" | "an")
        ));
        if at == 1 {
            words[0] = "a".into(); // every colour starts with a consonant
        }
        words.insert(at, colour.to_string());
    } else {
        let (i, list) = attrs[rng.random_range(0..attrs.len())];
        let others: Vec<&str> = list.iter().copied().filter(|w| *w != words[i]).collect();
        words[i] = others[rng.random_range(0..others.len())].to_string();
    }
    words.join(" ")
}

/// The six faces of an object's box in the world frame.
fn box_faces(o: &Object) -> [Face; 6] {
    let (s, c) = o.yaw_rad.sin_cos();
    let axes = [
        Vector3::new(c, s, 0.0),
        Vector3::new(-s, c, 0.0),
        Vector3::z(),
    ];
    let half = [o.size[0] / 2.0, o.size[1] / 2.0, o.size[2] / 2.0];
    let centre = Vector3::from(o.center);
    let face = |i: usize, sign: f64| {
        let (j, k) = ((i + 1) % 3, (i + 2) % 3);
        Face {
            centre: centre + axes[i] * (sign * half[i]),
            normal: axes[i] * sign,
            half_u: axes[j] * half[j],
            half_v: axes[k] * half[k],
        }
    };
    [
        face(0, 1.0),
        face(0, -1.0),
        face(1, 1.0),
        face(1, -1.0),
        face(2, 1.0),
        face(2, -1.0),
    ]
}

/// The world direction of an object's longest box side.
fn longest_axis(o: &Object) -> Vector3<f64> {
    let (s, c) = o.yaw_rad.sin_cos();
    let i = (0..3)
        .max_by(|a, b| o.size[*a].total_cmp(&o.size[*b]))
        .unwrap_or(0);
    [
        Vector3::new(c, s, 0.0),
        Vector3::new(-s, c, 0.0),
        Vector3::z(),
    ][i]
}

/// Points on the camera-facing faces of a box, with their pixels and the mask's estimated area.
///
/// A face's projected area is estimated as `A·cos θ·fx·fy / d²` (its solid angle in pixels);
/// the mask area counts each face by the fraction of its samples that land in the image. With
/// object occlusion the kept points whose sight line is blocked
/// ([`Occluders::point_visible`]) are dropped and the area shrinks by the same fraction: a
/// partly hidden object gives a partial segment.
///
/// # Returns
/// Noisy points in the camera frame, their pixels, the mask area (px).
fn sample_visible_faces(
    o: &Object,
    occluders: &Occluders,
    world_from_camera: &Isometry3<f64>,
    k: &CameraIntrinsics,
    cfg: &CameraConfig,
    rng: &mut ChaCha8Rng,
) -> (Vec<[f64; 3]>, Vec<[f64; 2]>, f64) {
    let camera_from_world = world_from_camera.inverse();
    let cam = world_from_camera.translation.vector;
    let mut faces: Vec<(Face, f64)> = Vec::new();
    for f in box_faces(o) {
        let to_cam = cam - f.centre;
        let d = to_cam.norm();
        let facing = f.normal.dot(&to_cam);
        if facing <= 0.0 || d <= 0.0 {
            continue; // back face: its outward normal points away from the camera
        }
        let area_m2 = 4.0 * f.half_u.norm() * f.half_v.norm();
        let area_px = area_m2 * (facing / d) * k.fx * k.fy / (d * d);
        faces.push((f, area_px));
    }
    let per_px = 1.0 / (cfg.point_stride_px * cfg.point_stride_px);
    let wanted: f64 = faces.iter().map(|(_, a)| a * per_px).sum();
    // Draw up to DRAW_FACTOR × the cap so that a close object partly outside the image still
    // fills its cap with points that land inside; the kept points are thinned to the cap below.
    let draw_cap = (DRAW_FACTOR * cfg.max_points_per_segment) as f64;
    // Small objects are sampled more densely (down to one point per pixel), as a depth camera
    // gives every mask pixel a depth: otherwise a mug would vanish beyond 2 m at stride 4.
    let total_px: f64 = faces.iter().map(|(_, a)| a).sum();
    let target = wanted.max((cfg.min_sampled_points as f64).min(total_px));
    let scale = target.min(draw_cap) / wanted.max(f64::MIN_POSITIVE);
    let (mut points, mut pixels, mut area) = (Vec::new(), Vec::new(), 0.0);
    let mut points_world: Vec<[f64; 3]> = Vec::new();
    for (f, area_px) in faces {
        let n = (area_px * per_px * scale).floor() as usize;
        let mut kept = 0usize;
        for _ in 0..n {
            let (a, b): (f64, f64) = (rng.random_range(-1.0..=1.0), rng.random_range(-1.0..=1.0));
            let p_world = Point3::from(f.centre + f.half_u * a + f.half_v * b);
            let p = camera_from_world * p_world;
            let Some(px) = project(&p.coords, k, cfg.min_depth_m) else {
                continue;
            };
            // With k = 0 the sum is σ_f exactly: the standard condition's bytes do not move.
            let sigma = cfg.depth_sigma_fraction + cfg.depth_sigma_quadratic_per_m * p.z;
            let s = 1.0 + sigma * gaussian(rng);
            points.push([p.x * s, p.y * s, p.z * s]);
            pixels.push(px);
            points_world.push(p_world.into());
            kept += 1;
        }
        if n > 0 {
            area += area_px * kept as f64 / n as f64;
        }
    }
    let keep = evenly_spaced(points.len(), cfg.max_points_per_segment);
    if keep.len() < points.len() {
        points = keep.iter().map(|&i| points[i]).collect();
        pixels = keep.iter().map(|&i| pixels[i]).collect();
        points_world = keep.iter().map(|&i| points_world[i]).collect();
    }
    if occluders.occlude_by_objects() && !points.is_empty() {
        let eye = [cam.x, cam.y, cam.z];
        let own = occluders.own(o.id);
        let seen: Vec<bool> = points_world
            .iter()
            .map(|p| occluders.point_visible_except(eye, *p, &own))
            .collect();
        let n = points.len() as f64;
        let mut i = 0;
        points.retain(|_| {
            i += 1;
            seen[i - 1]
        });
        let mut i = 0;
        pixels.retain(|_| {
            i += 1;
            seen[i - 1]
        });
        area *= points.len() as f64 / n;
    }
    (points, pixels, area)
}

/// How many times the point cap an object may draw before dropping points outside the image.
const DRAW_FACTOR: usize = 4;

/// At most `cap` evenly spaced indices into `0..n` (all of them when `n ≤ cap`); keeps each
/// face's share of the points because every face's samples are contiguous.
fn evenly_spaced(n: usize, cap: usize) -> Vec<usize> {
    if n <= cap {
        (0..n).collect()
    } else {
        (0..cap).map(|i| i * n / cap).collect()
    }
}

/// The pixel of a camera-frame point, if it is at least `min_depth_m` in front and inside the
/// image.
fn project(p: &Vector3<f64>, k: &CameraIntrinsics, min_depth_m: f64) -> Option<[f64; 2]> {
    if p.z < min_depth_m {
        return None;
    }
    let u = k.fx * p.x / p.z + k.cx;
    let v = k.fy * p.y / p.z + k.cy;
    ((0.0..f64::from(k.width)).contains(&u) && (0.0..f64::from(k.height)).contains(&v))
        .then_some([u, v])
}

/// Under-segmentation: each regular object (ascending id) whose support parent also has an
/// unmerged segment is, with the configured probability, merged into one segment with it.
///
/// # Returns
/// The ids (keys of `raws`) of the merged segments; the child's entry is removed.
fn under_segment(
    objects: &[&Object],
    raws: &mut BTreeMap<u32, Raw>,
    cfg: &CameraConfig,
    rng: &mut ChaCha8Rng,
) -> Vec<u32> {
    let mut merged: Vec<u32> = Vec::new();
    for o in objects {
        let Some(parent) = o.support.map(|s| s.parent) else {
            continue;
        };
        if merged.contains(&o.id)
            || merged.contains(&parent)
            || !raws.contains_key(&o.id)
            || !raws.contains_key(&parent)
            || !chance(rng, cfg.under_segmentation_probability)
        {
            continue;
        }
        let (Some(child), Some(par)) = (raws.remove(&o.id), raws.remove(&parent)) else {
            continue;
        };
        let mut m = merge(par, child);
        thin(&mut m, cfg.max_points_per_segment);
        raws.insert(parent, m);
        merged.push(parent);
    }
    merged
}

/// One segment from two: the attributes of the one with more points (ties: `a`).
fn merge(a: Raw, b: Raw) -> Raw {
    let (mut big, small) = if b.points.len() > a.points.len() {
        (b, a)
    } else {
        (a, b)
    };
    big.object_ids.extend(small.object_ids);
    big.object_ids.sort_unstable();
    big.points.extend(small.points);
    big.pixels.extend(small.pixels);
    big.area_px += small.area_px;
    big
}

/// Keeps at most `cap` evenly spaced points (deterministic thinning).
fn thin(r: &mut Raw, cap: usize) {
    let n = r.points.len();
    if n <= cap {
        return;
    }
    let keep = evenly_spaced(n, cap);
    r.points = keep.iter().map(|&i| r.points[i]).collect();
    r.pixels = keep.iter().map(|&i| r.pixels[i]).collect();
}

/// Over-segmentation: the points on either side of the plane through their centroid normal to
/// the object's longest axis, each half with its own view feature and its share of the area.
fn over_segment(raw: Raw, features: &FeatureModel, rng: &mut ChaCha8Rng) -> Vec<Raw> {
    let n = raw.points.len() as f64;
    let centroid = raw
        .points
        .iter()
        .fold(Vector3::zeros(), |s, p| s + Vector3::from(*p))
        / n.max(1.0);
    let mut halves = [raw.clone(), raw.clone()];
    for h in &mut halves {
        h.points.clear();
        h.pixels.clear();
    }
    for (p, px) in raw.points.iter().zip(&raw.pixels) {
        let side = usize::from((Vector3::from(*p) - centroid).dot(&raw.long_axis) >= 0.0);
        halves[side].points.push(*p);
        halves[side].pixels.push(*px);
    }
    let id = raw.object_ids[0];
    for h in &mut halves {
        h.area_px = raw.area_px * h.points.len() as f64 / n.max(1.0);
        if let Some(f) = features.view_feature(id, rng) {
            h.feature = f;
        }
    }
    halves.into_iter().collect()
}

/// The output segment: f32 points, mask centroid = mean pixel, area clamped to the image.
fn finish(r: Raw, k: &CameraIntrinsics) -> SimSegment {
    let n = r.pixels.len().max(1) as f64;
    let (su, sv) = r
        .pixels
        .iter()
        .fold((0.0, 0.0), |(a, b), p| (a + p[0], b + p[1]));
    let image_px = f64::from(k.width) * f64::from(k.height);
    let segment = Segment {
        points_in_camera: r
            .points
            .iter()
            .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
            .collect(),
        feature: r.feature,
        label: r.label,
        caption: r.caption,
        confidence: r.confidence,
        mask_centroid_px: [(su / n) as f32, (sv / n) as f32],
        mask_area_px: r.area_px.round().clamp(0.0, image_px) as u32,
    };
    SimSegment {
        segment,
        object_ids: r.object_ids,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn generic_captions_take_the_right_article() {
        assert_eq!(with_article("chair"), "a chair");
        assert_eq!(with_article("armchair"), "an armchair");
        assert_eq!(with_article("oven"), "an oven");
    }

    #[test]
    fn a_wrong_attribute_changes_one_colour_or_material_word() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for _ in 0..200 {
            let c = wrong_attribute("a brown fabric sofa", &mut rng);
            let changed: Vec<(&str, &str)> = c
                .split(' ')
                .zip("a brown fabric sofa".split(' '))
                .filter(|(a, b)| a != b)
                .collect();
            assert_eq!(changed.len(), 1, "{c}");
            let (new, old) = changed[0];
            let list = if old == "brown" {
                CAPTION_COLOURS
            } else {
                CAPTION_MATERIALS
            };
            assert!(list.contains(&new), "{c}");
        }
        // No attribute to swap: a wrong colour is added, and "an" becomes "a".
        let c = wrong_attribute("an armchair", &mut rng);
        let words: Vec<&str> = c.split(' ').collect();
        assert_eq!((words[0], words[2]), ("a", "armchair"), "{c}");
        assert!(CAPTION_COLOURS.contains(&words[1]), "{c}");
    }

    #[test]
    fn standard_captions_draw_nothing() {
        let o = Object {
            id: 0,
            category: "sofa".into(),
            caption: "a brown fabric sofa".into(),
            center: [0.0; 3],
            size: [1.0; 3],
            yaw_rad: 0.0,
            room: 0,
            support: None,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let before = rng.clone();
        assert_eq!(caption(&o, &CameraConfig::default(), &mut rng), o.caption);
        assert_eq!(rng, before, "the standard condition's stream must not move");
    }
}
