//! Panoramic object detections from the base (the observations of paper §III-D: bearing, range,
//! label and feature of each visible object), with the standard noise of `docs/evaluation.md`.

use super::{
    ConfidenceModel, FeatureModel, Occluders, SensorError, chance, check_positive,
    check_probability, check_range, check_sigma, gaussian, is_zero,
};
use crate::truth::SimDetection;
use crate::world::{Object, Scene};
use nalgebra::Point2;
use opg_core::geometry::{Pose2, wrap_angle};
use opg_core::recording::Detection;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Poisson};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// Settings of the panoramic detector; `Default` is the standard condition.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectionConfig {
    /// Field of view (rad), centred on base x: 2π (panorama, default), π, π/2, ….
    pub fov_rad: f64,
    /// Objects farther than this are not detected (m).
    pub max_range_m: f64,
    /// Probability that a visible object is not detected.
    pub miss_probability: f64,
    /// Probability that a detection's label is the object's near category.
    pub label_confusion_probability: f64,
    /// Standard deviation of the bearing noise (rad; standard 1.5°).
    pub bearing_sigma_rad: f64,
    /// Whether detections report a range.
    pub report_range: bool,
    /// Standard deviation of the reported range as a fraction of the range (standard 5 %).
    pub range_sigma_fraction: f64,
    /// Mean number of false detections per frame (Poisson).
    pub false_per_frame: f64,
    /// Nearest range of a false detection (m); the farthest is `max_range_m`.
    pub false_min_range_m: f64,
    /// False detections' confidence is uniform in `[0, false_confidence_max)`.
    pub false_confidence_max: f64,
    /// Confidence of true detections against range.
    pub confidence: ConfidenceModel,
    /// Probability that a detection carries no label (an empty string; realistic condition).
    #[serde(skip_serializing_if = "is_zero")]
    pub unlabelled_probability: f64,
    /// Probability that a detection of a ranging detector reports no range anyway (realistic
    /// condition: a monocular detector's range estimate fails or is withheld).
    #[serde(skip_serializing_if = "is_zero")]
    pub range_missing_probability: f64,
    /// Height of the panoramic detector above the floor (m); only 3D object occlusion
    /// (`OcclusionConfig::occlude_by_objects`) casts its sight lines from there.
    #[serde(skip_serializing_if = "is_default_eye_height")]
    pub eye_height_m: f64,
}

/// The panoramic detector's standard height: the camera's (m).
const DEFAULT_EYE_HEIGHT_M: f64 = 1.2;

fn is_default_eye_height(v: &f64) -> bool {
    *v == DEFAULT_EYE_HEIGHT_M
}

impl Default for DetectionConfig {
    fn default() -> Self {
        Self {
            fov_rad: TAU,
            max_range_m: 6.0,
            miss_probability: 0.10,
            label_confusion_probability: 0.03,
            bearing_sigma_rad: 1.5f64.to_radians(),
            report_range: true,
            range_sigma_fraction: 0.05,
            false_per_frame: 0.3,
            false_min_range_m: 0.5,
            false_confidence_max: 0.4,
            confidence: ConfidenceModel::default(),
            unlabelled_probability: 0.0,
            range_missing_probability: 0.0,
            eye_height_m: DEFAULT_EYE_HEIGHT_M,
        }
    }
}

impl DetectionConfig {
    pub(super) fn validate(&self) -> Result<(), SensorError> {
        check_range("detection.fov_rad", self.fov_rad, 1e-6, TAU)?;
        check_positive("detection.max_range_m", self.max_range_m)?;
        check_probability("detection.miss_probability", self.miss_probability)?;
        check_probability(
            "detection.label_confusion_probability",
            self.label_confusion_probability,
        )?;
        check_sigma("detection.bearing_sigma_rad", self.bearing_sigma_rad)?;
        check_sigma("detection.range_sigma_fraction", self.range_sigma_fraction)?;
        check_range("detection.false_per_frame", self.false_per_frame, 0.0, 1e4)?;
        check_range(
            "detection.false_min_range_m",
            self.false_min_range_m,
            0.0,
            self.max_range_m,
        )?;
        check_probability("detection.false_confidence_max", self.false_confidence_max)?;
        check_probability(
            "detection.unlabelled_probability",
            self.unlabelled_probability,
        )?;
        check_probability(
            "detection.range_missing_probability",
            self.range_missing_probability,
        )?;
        check_range("detection.eye_height_m", self.eye_height_m, 0.0, 100.0)?;
        self.confidence.validate("detection.confidence")
    }

    /// Whether a bearing (base frame, wrapped) lies inside the field of view.
    pub fn in_fov(&self, bearing_rad: f64) -> bool {
        self.fov_rad >= TAU || wrap_angle(bearing_rad).abs() <= self.fov_rad / 2.0
    }
}

/// The detections of one frame from the base at `pose`.
///
/// An object is detected when its centre lies inside the field of view and range, the sight
/// line from the base to the centre is clear ([`Occluders::line_of_sight_to_object`]; with
/// object occlusion, at least `min_visible_fraction` of its probe points are in sight from
/// `eye_height_m`, [`Occluders::visible_fraction`]), and the
/// miss draw spares it. Then the label may be confused to a near category (or dropped, with
/// `unlabelled_probability`), the bearing gets
/// Gaussian noise (wrapped to (−π, π]), the range (if reported and not missing) `range·(1 + σ·N)`,
/// and the feature is a fresh view feature. False detections (Poisson count) are added with uniform
/// bearing in the field of view, uniform range, a random candidate label with a matching
/// hallucinated feature, low confidence and no truth object.
///
/// # Arguments
/// `features` must be built from `scene` (objects it does not know are skipped); `rng` — the
/// frame's generator; objects are visited in ascending id order.
///
/// # Returns
/// Detections sorted by reported bearing (ties: truth id, false ones last).
///
/// # Complexity
/// O(n·(w + d)) for n objects, w occluders, feature dimension d.
pub fn detect(
    scene: &Scene,
    occluders: &Occluders,
    features: &FeatureModel,
    pose: Pose2,
    cfg: &DetectionConfig,
    rng: &mut ChaCha8Rng,
) -> Vec<SimDetection> {
    let mut objects: Vec<&Object> = scene.objects.iter().collect();
    objects.sort_by_key(|o| o.id);
    let mut out: Vec<SimDetection> = objects
        .into_iter()
        .filter_map(|o| {
            let eye = [pose.x_m, pose.y_m, scene.floor_height_m + cfg.eye_height_m];
            detect_object(o, occluders, features, pose, eye, cfg, rng)
        })
        .collect();
    out.extend(false_detections(features, cfg, rng));
    out.sort_by(|a, b| {
        a.detection
            .bearing_rad
            .total_cmp(&b.detection.bearing_rad)
            .then(a.object_id.is_none().cmp(&b.object_id.is_none()))
            .then(a.object_id.cmp(&b.object_id))
    });
    out
}

/// The detection of one object, if it is visible and not missed.
fn detect_object(
    o: &Object,
    occluders: &Occluders,
    features: &FeatureModel,
    pose: Pose2,
    eye: [f64; 3],
    cfg: &DetectionConfig,
    rng: &mut ChaCha8Rng,
) -> Option<SimDetection> {
    let centre = [o.center[0], o.center[1]];
    let (bearing, range) = pose.bearing_range_to(Point2::new(centre[0], centre[1]));
    let category = features.object_category(o.id)?;
    if range > cfg.max_range_m
        || !cfg.in_fov(bearing)
        || !in_sight(occluders, [pose.x_m, pose.y_m], eye, o)
        || chance(rng, cfg.miss_probability)
    {
        return None;
    }
    let mut label = features.observed_label(category, cfg.label_confusion_probability, rng);
    if chance(rng, cfg.unlabelled_probability) {
        label.clear();
    }
    let bearing_rad = wrap_angle(bearing + cfg.bearing_sigma_rad * gaussian(rng));
    let range_m = (cfg.report_range && !chance(rng, cfg.range_missing_probability))
        .then(|| (range * (1.0 + cfg.range_sigma_fraction * gaussian(rng))).max(0.0) as f32);
    let feature = features.view_feature(o.id, rng)?;
    let confidence = cfg.confidence.sample(range, cfg.max_range_m, rng);
    Some(SimDetection {
        detection: Detection {
            bearing_rad: bearing_rad as f32,
            range_m,
            label,
            feature,
            confidence,
        },
        object_id: Some(o.id),
    })
}

/// Whether the detector at `base` (floor plan) / `eye` (3D) sees object `o`: the 2D sight line
/// to its centre, or with object occlusion enough of its probe points.
fn in_sight(occluders: &Occluders, base: [f64; 2], eye: [f64; 3], o: &Object) -> bool {
    if occluders.occlude_by_objects() {
        occluders.sees_at_least(eye, o, occluders.min_visible_fraction())
    } else {
        occluders.line_of_sight_to_object(base, [o.center[0], o.center[1]], o.id)
    }
}

/// A Poisson number of false detections.
fn false_detections(
    features: &FeatureModel,
    cfg: &DetectionConfig,
    rng: &mut ChaCha8Rng,
) -> Vec<SimDetection> {
    let cands = features.candidate_categories();
    if cfg.false_per_frame <= 0.0 || cands.is_empty() {
        return Vec::new();
    }
    let Ok(poisson) = Poisson::new(cfg.false_per_frame) else {
        return Vec::new();
    };
    let n = poisson.sample(rng) as usize;
    (0..n)
        .filter_map(|_| {
            let half = cfg.fov_rad.min(TAU) / 2.0;
            let bearing = wrap_angle(rng.random_range(-half..=half));
            let range = rng.random_range(cfg.false_min_range_m..=cfg.max_range_m);
            let mut label = cands[rng.random_range(0..cands.len())].clone();
            let feature = features.hallucinated_feature(&label, rng)?;
            let confidence = (rng.random::<f64>() * cfg.false_confidence_max) as f32;
            let range_m = (cfg.report_range && !chance(rng, cfg.range_missing_probability))
                .then_some(range as f32);
            if chance(rng, cfg.unlabelled_probability) {
                label.clear();
            }
            Some(SimDetection {
                detection: Detection {
                    bearing_rad: bearing as f32,
                    range_m,
                    label,
                    feature,
                    confidence,
                },
                object_id: None,
            })
        })
        .collect()
}
