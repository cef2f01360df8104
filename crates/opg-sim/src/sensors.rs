//! Sensor models with the stated, seeded noise model of `docs/evaluation.md` ("Sensor-noise
//! model", the *standard* condition is every config's `Default`; the *realistic* condition is
//! [`SensorConfig::realistic`], `docs/perception.md`):
//!
//! - [`FeatureModel`]: category text embeddings, per-instance and per-observation features at
//!   configured cosines (so that a CLIP-like joint text/feature space holds), and the
//!   semantically near category each label is confused with;
//! - [`Occluders`]: 2D line-of-sight against wall centre lines (and optionally tall supporters),
//!   or (realistic) 3D ray casts against wall and object boxes, so objects hide each other;
//! - [`detect`]: panoramic object detections from the base (bearing, range, label, feature);
//! - [`camera_segments`]: RGB-D-like segments (points on the visible box faces, pinhole camera);
//! - [`structure_points`]: a coarse grid of depth rays against walls and floor;
//! - [`world_from_camera`]: the camera mounted on the base;
//! - [`rgbd`]: rendered RGB-D frames (depth, instance labels, colour) by ray casting.
//!
//! Every random draw comes from a caller-supplied `rand_chacha::ChaCha8Rng`; no
//! function keeps state across calls, so the recorder can derive one generator per frame (from
//! seed and frame index) and generate frames in parallel.

mod camera;
mod detect;
mod features;
mod occlusion;
pub mod rgbd;
mod structure;

pub use camera::{CAPTION_COLOURS, CAPTION_MATERIALS, CameraConfig, camera_segments};
pub use detect::{DetectionConfig, detect};
pub use features::{
    ClipLikeFeatures, FeatureConfig, FeatureModel, HOUSEHOLD_CATEGORIES, category_embedding,
    feature_at_cosine,
};
pub use occlusion::{Occluders, OcclusionConfig};
pub use structure::{StructureConfig, structure_points, structure_scan};

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion};
use opg_core::geometry::Pose2;
use opg_core::recording::CameraIntrinsics;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// Why a sensor model could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SensorError {
    /// An object's category has no phrase in the embedding table and none of its words has one.
    #[error(
        "object {object_id}: category {category:?} is not in the embedding table and none of its \
         words is; use a category the table has (or add the phrase to the table)"
    )]
    UnknownCategory {
        /// The object whose category is unknown.
        object_id: u32,
        /// The category as written in the scene.
        category: String,
    },
    /// A perception condition's name is not one this build knows.
    #[error(
        "unknown perception condition {name:?}; use one of {}",
        CONDITIONS.join(", ")
    )]
    UnknownCondition {
        /// The name as given.
        name: String,
    },
    /// A configuration value is out of its range.
    #[error("sensor config: `{field}`: {message}")]
    InvalidConfig {
        /// The field, as `camera.miss_probability`.
        field: String,
        /// What is wrong and what is allowed.
        message: String,
    },
}

/// How the camera sits on the robot base (REP-103 base: x forward, y left, z up).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraMount {
    /// Height of the optical centre above the base origin (m).
    pub height_m: f64,
    /// Offset of the optical centre along base x (m).
    pub forward_m: f64,
    /// Downward pitch of the optical axis from base x (rad, positive = looking down).
    pub pitch_down_rad: f64,
}

impl Default for CameraMount {
    fn default() -> Self {
        Self {
            height_m: 1.2,
            forward_m: 0.0,
            pitch_down_rad: 10f64.to_radians(),
        }
    }
}

/// All sensor models' settings; `Default` is the standard condition of `docs/evaluation.md`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorConfig {
    /// Panoramic detections.
    pub detection: DetectionConfig,
    /// RGB-D segments.
    pub camera: CameraConfig,
    /// Structure points (walls, floor).
    pub structure: StructureConfig,
    /// Instance and observation features.
    pub features: FeatureConfig,
    /// What blocks a line of sight.
    pub occlusion: OcclusionConfig,
    /// The camera on the base (`base_from_camera`).
    pub mount: CameraMount,
    /// The camera's intrinsics (default 640×480, 90° horizontal field of view).
    pub intrinsics: CameraIntrinsics,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            detection: DetectionConfig::default(),
            camera: CameraConfig::default(),
            structure: StructureConfig::default(),
            features: FeatureConfig::default(),
            occlusion: OcclusionConfig::default(),
            mount: CameraMount::default(),
            intrinsics: intrinsics_from_hfov(640, 480, 90f64.to_radians()),
        }
    }
}

/// The perception conditions [`SensorConfig::for_condition`] knows, by name.
pub const CONDITIONS: &[&str] = &["standard", "realistic"];

impl SensorConfig {
    /// The realistic condition of `docs/evaluation.md` ("Realistic condition"; figures and
    /// sources in `docs/perception.md`): objects occlude each other (3D ray casts, partial
    /// segments, detections need half their probe points in sight), CLIP-like image features,
    /// label confusion 12 % over the 3 nearest categories and 5 % unlabelled, captions generic
    /// 30 % and wrong in colour or material 15 % of the time, no range on 30 % of panoramic
    /// detections, depth noise σ = 0.0025·z² m (on the segments, the structure points and the
    /// rendered RGB-D depth, `camera.rgbd_depth_noise`). Everything else is the standard
    /// condition's.
    pub fn realistic() -> Self {
        let s = Self::default();
        Self {
            detection: DetectionConfig {
                label_confusion_probability: 0.12,
                unlabelled_probability: 0.05,
                range_missing_probability: 0.30,
                ..s.detection
            },
            camera: CameraConfig {
                label_confusion_probability: 0.12,
                unlabelled_probability: 0.05,
                depth_sigma_fraction: 0.0,
                depth_sigma_quadratic_per_m: 0.0025,
                caption_generic_probability: 0.30,
                caption_wrong_attribute_probability: 0.15,
                rgbd_depth_noise: true,
                ..s.camera
            },
            structure: StructureConfig {
                depth_sigma_fraction: 0.0,
                depth_sigma_quadratic_per_m: 0.0025,
                ..s.structure
            },
            features: FeatureConfig {
                confusion_neighbours: 3,
                clip_like: Some(ClipLikeFeatures::default()),
                ..s.features
            },
            occlusion: OcclusionConfig {
                occlude_by_objects: true,
                min_visible_fraction: 0.5,
                ..s.occlusion
            },
            ..s
        }
    }

    /// The sensor configuration of a perception condition by name: `"standard"`
    /// ([`Default`]) or `"realistic"` ([`SensorConfig::realistic`]).
    ///
    /// # Returns
    /// [`SensorError::UnknownCondition`] for any other name (the message lists the known ones).
    ///
    /// # Example
    /// ```
    /// use opg_sim::sensors::SensorConfig;
    /// assert_eq!(SensorConfig::for_condition("standard").unwrap(), SensorConfig::default());
    /// assert!(SensorConfig::for_condition("foggy").is_err());
    /// ```
    pub fn for_condition(name: &str) -> Result<Self, SensorError> {
        match name {
            "standard" => Ok(Self::default()),
            "realistic" => Ok(Self::realistic()),
            _ => Err(SensorError::UnknownCondition {
                name: name.to_string(),
            }),
        }
    }

    /// Checks every value against its range (probabilities in [0, 1], σ ≥ 0, …).
    ///
    /// # Returns
    /// The first field that is out of range, named as `camera.miss_probability`.
    pub fn validate(&self) -> Result<(), SensorError> {
        self.detection.validate()?;
        self.camera.validate()?;
        self.structure.validate()?;
        self.features.validate()?;
        self.occlusion.validate()?;
        let m = &self.mount;
        check_finite("mount.height_m", m.height_m)?;
        check_finite("mount.forward_m", m.forward_m)?;
        check_range("mount.pitch_down_rad", m.pitch_down_rad, -1.5, 1.5)?;
        check_intrinsics(&self.intrinsics)
    }
}

/// Checks pinhole intrinsics: an image of 1–16384 px each way, `fx`, `fy` finite and > 0,
/// `cx`, `cy` finite.
///
/// # Returns
/// The first value that is out of range, named as `intrinsics.fx`.
pub fn check_intrinsics(k: &CameraIntrinsics) -> Result<(), SensorError> {
    if k.width == 0 || k.height == 0 || k.width > 16_384 || k.height > 16_384 {
        return Err(invalid(
            "intrinsics",
            format!("{}×{} px is not a usable image size", k.width, k.height),
        ));
    }
    for (f, v) in [("fx", k.fx), ("fy", k.fy)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(invalid(
                format!("intrinsics.{f}"),
                format!("is {v}; must be > 0"),
            ));
        }
    }
    check_finite("intrinsics.cx", k.cx)?;
    check_finite("intrinsics.cy", k.cy)
}

/// Pinhole intrinsics with square pixels and the principal point at the image centre.
///
/// # Arguments
/// `width`, `height` in px; `hfov_rad` the horizontal field of view (0 < hfov < π).
///
/// # Returns
/// `fx = fy = (width/2) / tan(hfov/2)`, `cx = width/2`, `cy = height/2` (pixel coordinates are
/// continuous, pixel `(0, 0)` covers `[0, 1)²`).
///
/// # Example
/// ```
/// let k = opg_sim::sensors::intrinsics_from_hfov(640, 480, std::f64::consts::FRAC_PI_2);
/// assert!((k.fx - 320.0).abs() < 1e-9);
/// ```
pub fn intrinsics_from_hfov(width: u32, height: u32, hfov_rad: f64) -> CameraIntrinsics {
    let f = f64::from(width) / 2.0 / (hfov_rad / 2.0).tan();
    CameraIntrinsics {
        width,
        height,
        fx: f,
        fy: f,
        cx: f64::from(width) / 2.0,
        cy: f64::from(height) / 2.0,
    }
}

/// The camera's optical frame (x right, y down, z forward) in the base frame.
///
/// At zero pitch optical z = base x, optical x = −base y, optical y = −base z; a positive
/// `pitch_down_rad` turns the optical axis toward the floor (a rotation about base y).
///
/// # Complexity
/// O(1).
pub fn base_from_camera(mount: &CameraMount) -> Isometry3<f64> {
    // Columns: the optical axes expressed in the base frame at zero pitch.
    let level = Matrix3::new(
        0.0, 0.0, 1.0, //
        -1.0, 0.0, 0.0, //
        0.0, -1.0, 0.0,
    );
    let pitch = Rotation3::from_axis_angle(&nalgebra::Vector3::y_axis(), mount.pitch_down_rad);
    let rot = pitch * Rotation3::from_matrix_unchecked(level);
    Isometry3::from_parts(
        Translation3::new(mount.forward_m, 0.0, mount.height_m),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// The camera pose in the world for a base pose: `world_from_base · base_from_camera`.
///
/// # Arguments
/// `pose` — the base on the floor (z = 0); `mount` — where the camera sits on it.
///
/// # Complexity
/// O(1).
pub fn world_from_camera(pose: &Pose2, mount: &CameraMount) -> Isometry3<f64> {
    pose.world_from_base() * base_from_camera(mount)
}

/// How confident a detector is in a true detection: linear from `near` at range 0 to `far` at
/// the maximum range, plus Gaussian jitter, clamped to [0, 1].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConfidenceModel {
    /// Mean confidence at range 0.
    pub near: f64,
    /// Mean confidence at the maximum range.
    pub far: f64,
    /// Standard deviation of the jitter.
    pub sigma: f64,
}

impl Default for ConfidenceModel {
    fn default() -> Self {
        Self {
            near: 0.95,
            far: 0.5,
            sigma: 0.05,
        }
    }
}

impl ConfidenceModel {
    fn validate(&self, field: &str) -> Result<(), SensorError> {
        check_probability(&format!("{field}.near"), self.near)?;
        check_probability(&format!("{field}.far"), self.far)?;
        check_sigma(&format!("{field}.sigma"), self.sigma)
    }

    /// A confidence for a true detection at `range_m` of a sensor reaching `max_range_m`.
    fn sample(&self, range_m: f64, max_range_m: f64, rng: &mut ChaCha8Rng) -> f32 {
        let t = if max_range_m > 0.0 {
            (range_m / max_range_m).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let mean = self.near + (self.far - self.near) * t;
        (mean + self.sigma * gaussian(rng)).clamp(0.0, 1.0) as f32
    }
}

/// Whether a value is 0: a field added for the realistic condition is left out of the JSON at
/// its standard value, so the standard condition's recordings (which embed the sensor config)
/// keep their bytes.
fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// Whether a flag is off: a flag added for the realistic condition is left out of the JSON at
/// its standard value (`false`), as [`is_zero`] does for numbers.
fn is_false(v: &bool) -> bool {
    !*v
}

/// One standard-normal draw.
fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

/// Whether a draw with probability `p` succeeds; draws nothing when `p` is 0 or 1, so that
/// switching an effect off does not shift the rest of the stream more than needed.
fn chance(rng: &mut ChaCha8Rng, p: f64) -> bool {
    if p <= 0.0 {
        false
    } else if p >= 1.0 {
        true
    } else {
        rng.random_bool(p)
    }
}

fn invalid(field: impl Into<String>, message: impl Into<String>) -> SensorError {
    SensorError::InvalidConfig {
        field: field.into(),
        message: message.into(),
    }
}

fn check_finite(field: &str, v: f64) -> Result<(), SensorError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(field, format!("is {v}; must be finite")))
    }
}

fn check_range(field: &str, v: f64, lo: f64, hi: f64) -> Result<(), SensorError> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(invalid(field, format!("is {v}; must be in [{lo}, {hi}]")))
    }
}

fn check_probability(field: &str, v: f64) -> Result<(), SensorError> {
    check_range(field, v, 0.0, 1.0)
}

fn check_sigma(field: &str, v: f64) -> Result<(), SensorError> {
    check_range(field, v, 0.0, 1e6)
}

fn check_positive(field: &str, v: f64) -> Result<(), SensorError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, format!("is {v}; must be > 0")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    fn close(a: Vector3<f64>, b: Vector3<f64>) -> bool {
        (a - b).norm() < 1e-9
    }

    #[test]
    fn optical_frame_at_zero_pitch() {
        let mount = CameraMount {
            height_m: 1.2,
            forward_m: 0.0,
            pitch_down_rad: 0.0,
        };
        let t = base_from_camera(&mount);
        assert!(close(t * Vector3::z(), Vector3::x()), "optical z = base x");
        assert!(
            close(t * Vector3::x(), -Vector3::y()),
            "optical x = −base y"
        );
        assert!(
            close(t * Vector3::y(), -Vector3::z()),
            "optical y = −base z"
        );
        assert!(close(t.translation.vector, Vector3::new(0.0, 0.0, 1.2)));
    }

    #[test]
    fn pitch_looks_down_and_yaw_turns() {
        let mount = CameraMount::default();
        let pose = Pose2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2);
        let w = world_from_camera(&pose, &mount);
        let z = w * Vector3::z();
        let p = mount.pitch_down_rad;
        // Facing world +y, tilted down by the pitch.
        assert!(close(z, Vector3::new(0.0, p.cos(), -p.sin())), "{z}");
        // Optical x points to the robot's right: world +x when facing +y.
        let x = w * Vector3::x();
        assert!(close(x, Vector3::x()), "{x}");
        let o = w * Point3::origin();
        assert!(close(o.coords, Vector3::new(1.0, 2.0, 1.2)));
    }

    #[test]
    fn default_intrinsics_are_90_degrees() {
        let k = SensorConfig::default().intrinsics;
        assert_eq!((k.width, k.height), (640, 480));
        let hfov = 2.0 * (k.cx / k.fx).atan();
        assert!((hfov - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        SensorConfig::default().validate().unwrap();
    }

    #[test]
    fn validate_names_the_field() {
        let mut c = SensorConfig::default();
        c.camera.miss_probability = 1.5;
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("camera.miss_probability"), "{e}");
    }

    #[test]
    fn config_round_trips_through_json() {
        let c = SensorConfig::default();
        let s = serde_json::to_string(&c).unwrap();
        let back: SensorConfig = serde_json::from_str(&s).unwrap();
        assert_eq!(c, back);
        // Partial documents fill in the standard values.
        let partial: SensorConfig =
            serde_json::from_str(r#"{"detection": {"fov_rad": 1.5707963267948966}}"#).unwrap();
        assert_eq!(partial.camera, CameraConfig::default());
    }
}
