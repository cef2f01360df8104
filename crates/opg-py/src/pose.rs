//! Rigid transforms given as 4 × 4 matrices (`world_from_camera`), checked once at the edge
//! (style.md 4), plain Rust: the numeric core behind `opg.transform_points` and the poses
//! `opg.Mapper.add_frame` takes.
#![forbid(unsafe_code)]

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use opg_core::recording::Pose3;

/// Allowed `max |RᵀR − I|` entry of a pose's rotation block, and `|det R − 1|`. 1e-4: a pose
/// stored in float32 and read back is orthonormal to ~1e-7; a scaled or sheared matrix is off
/// by far more.
pub const ORTHONORMAL_TOLERANCE: f64 = 1e-4;

/// Why a 4 × 4 matrix is not a rigid transform.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PoseError {
    /// An entry is NaN or infinite.
    #[error("{name}: entry [{row}, {col}] = {value} is not finite")]
    NotFinite {
        /// The pose's name.
        name: String,
        /// Row.
        row: usize,
        /// Column.
        col: usize,
        /// The value.
        value: f64,
    },
    /// The bottom row is not `0 0 0 1`.
    #[error("{name}: bottom row is {row:?}, must be [0, 0, 0, 1]")]
    BottomRow {
        /// The pose's name.
        name: String,
        /// The row found.
        row: [f64; 4],
    },
    /// The rotation block is not orthonormal.
    #[error(
        "{name}: rotation block is not orthonormal: max |RᵀR − I| = {deviation:.3e} \
         (tolerance {tolerance:e}); a scaled or sheared matrix is not a pose"
    )]
    NotOrthonormal {
        /// The pose's name.
        name: String,
        /// `max |RᵀR − I|`.
        deviation: f64,
        /// The tolerance.
        tolerance: f64,
    },
    /// The rotation block is a reflection (or degenerate).
    #[error(
        "{name}: rotation block has determinant {det:.6}, must be +1 (a reflection is not a pose)"
    )]
    NotProper {
        /// The pose's name.
        name: String,
        /// `det R`.
        det: f64,
    },
}

/// A checked rigid transform `target_from_source`: `p_target = R p_source + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidTransform {
    rotation: Matrix3<f64>,
    translation: Vector3<f64>,
}

impl RigidTransform {
    /// Checks a homogeneous matrix (rows): finite, bottom row `0 0 0 1`, rotation block
    /// orthonormal within [`ORTHONORMAL_TOLERANCE`] with determinant +1. `name` is used in
    /// errors (`world_from_camera`).
    ///
    /// # Errors
    /// The first rule broken, naming `name`.
    pub fn from_matrix(m: &[[f64; 4]; 4], name: &str) -> Result<RigidTransform, PoseError> {
        for (row, r) in m.iter().enumerate() {
            for (col, &value) in r.iter().enumerate() {
                if !value.is_finite() {
                    return Err(PoseError::NotFinite {
                        name: name.into(),
                        row,
                        col,
                        value,
                    });
                }
            }
        }
        if m[3] != [0.0, 0.0, 0.0, 1.0] {
            return Err(PoseError::BottomRow {
                name: name.into(),
                row: m[3],
            });
        }
        let rotation = Matrix3::from_fn(|r, c| m[r][c]);
        let deviation = (rotation.transpose() * rotation - Matrix3::identity()).amax();
        if deviation > ORTHONORMAL_TOLERANCE {
            return Err(PoseError::NotOrthonormal {
                name: name.into(),
                deviation,
                tolerance: ORTHONORMAL_TOLERANCE,
            });
        }
        let det = rotation.determinant();
        if (det - 1.0).abs() > ORTHONORMAL_TOLERANCE {
            return Err(PoseError::NotProper {
                name: name.into(),
                det,
            });
        }
        Ok(RigidTransform {
            rotation,
            translation: Vector3::new(m[0][3], m[1][3], m[2][3]),
        })
    }

    /// The pose as the mapper takes it (translation and unit quaternion `[x, y, z, w]`).
    pub fn to_pose3(&self) -> Pose3 {
        let q =
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.rotation));
        let t = self.translation;
        Pose3 {
            translation: [t.x, t.y, t.z],
            rotation_xyzw: [q.i, q.j, q.k, q.w],
        }
    }

    /// `R p + t` (computed in f64).
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        let q = self.rotation * Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
            + self.translation;
        [q.x as f32, q.y as f32, q.z as f32]
    }

    /// `R p + t` in f64.
    pub fn apply_f64(&self, p: [f64; 3]) -> [f64; 3] {
        let q = self.rotation * Vector3::new(p[0], p[1], p[2]) + self.translation;
        [q.x, q.y, q.z]
    }

    /// `R v` (a direction) in f64.
    pub fn rotate_f64(&self, v: [f64; 3]) -> [f64; 3] {
        let q = self.rotation * Vector3::new(v[0], v[1], v[2]);
        [q.x, q.y, q.z]
    }

    /// Every point transformed, in order.
    pub fn apply_all(&self, points: &[[f32; 3]]) -> Vec<[f32; 3]> {
        points.iter().map(|p| self.apply(*p)).collect()
    }
}

/// The base pose `world_from_base` implied by a camera pose when none is given: the camera's
/// position levelled to the floor (`z = 0`), yawed along its viewing direction (the optical z
/// axis) projected onto the xy-plane (yaw 0 when the camera looks straight up or down). The
/// navigation graph reads base poses (trajectory nodes, headings), and a camera on a robot or
/// held by a walking person looks roughly where it goes.
pub fn level_base_from_camera(world_from_camera: &Pose3) -> Pose3 {
    let iso = world_from_camera.to_isometry();
    let forward = iso.rotation * Vector3::z();
    let yaw = if forward.x.hypot(forward.y) > 1e-9 {
        forward.y.atan2(forward.x)
    } else {
        0.0
    };
    let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    let t = iso.translation.vector;
    Pose3 {
        translation: [t.x, t.y, 0.0],
        rotation_xyzw: [q.i, q.j, q.k, q.w],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rot_z(a: f64) -> [[f64; 4]; 4] {
        let (s, c) = a.sin_cos();
        [
            [c, -s, 0.0, 1.0],
            [s, c, 0.0, 2.0],
            [0.0, 0.0, 1.0, 3.0],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    #[test]
    fn a_rotation_is_accepted_and_applied() {
        let t = RigidTransform::from_matrix(&rot_z(std::f64::consts::FRAC_PI_2), "p").unwrap();
        let q = t.apply([1.0, 0.0, 0.0]);
        assert!((q[0] - 1.0).abs() < 1e-6 && (q[1] - 3.0).abs() < 1e-6 && q[2] == 3.0);
        let p = t.to_pose3();
        let back = p.to_isometry() * nalgebra::Point3::new(1.0, 0.0, 0.0);
        assert!((back.coords - Vector3::new(1.0, 3.0, 3.0)).amax() < 1e-12);
    }

    #[test]
    fn each_rule_is_named() {
        let mut m = rot_z(0.3);
        m[1][2] = f64::NAN;
        let e = RigidTransform::from_matrix(&m, "world_from_camera").unwrap_err();
        assert!(
            e.to_string().contains("world_from_camera: entry [1, 2]"),
            "{e}"
        );
        let mut m = rot_z(0.3);
        m[3][0] = 1.0;
        assert!(matches!(
            RigidTransform::from_matrix(&m, "p"),
            Err(PoseError::BottomRow { .. })
        ));
        let mut m = rot_z(0.3);
        m[0][0] *= 1.01;
        assert!(matches!(
            RigidTransform::from_matrix(&m, "p"),
            Err(PoseError::NotOrthonormal { .. })
        ));
        let mut m = rot_z(0.3);
        m[2][2] = -1.0;
        assert!(matches!(
            RigidTransform::from_matrix(&m, "p"),
            Err(PoseError::NotProper { .. })
        ));
    }

    #[test]
    fn the_level_base_looks_where_the_camera_looks() {
        // Optical z along world +y (camera x = world -x... any roll): yaw +90°.
        let m = [
            [-1.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, 1.0, 2.0],
            [0.0, 1.0, 0.0, 1.5],
            [0.0, 0.0, 0.0, 1.0],
        ];
        let cam = RigidTransform::from_matrix(&m, "p").unwrap().to_pose3();
        let base = level_base_from_camera(&cam);
        assert_eq!(base.translation, [1.0, 2.0, 0.0]);
        let yaw = base.to_isometry().rotation.euler_angles().2;
        assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12, "{yaw}");
    }
}
