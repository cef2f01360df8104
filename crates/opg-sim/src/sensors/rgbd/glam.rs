//! The one place where the simulator's f64 nalgebra / `[f64; N]` values become parry3d's f32
//! glam types (parry3d 0.31 is built on glam through `glamx`) and back. Everything else in
//! [`super`] speaks nalgebra or plain arrays.

use nalgebra::Vector3;
use parry3d::math::{Pose, Rotation, Vector};

/// A world-frame vector (m) as parry3d's f32 vector.
pub(in crate::sensors) fn vector(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

/// parry3d's f32 vector as an f64 nalgebra vector.
pub(in crate::sensors) fn nalgebra(v: Vector) -> Vector3<f64> {
    Vector3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z))
}

/// A box pose: centre `[x, y, z]` (m) in the world frame, turned by `yaw_rad` about world z.
pub(in crate::sensors) fn yaw_pose(center: [f64; 3], yaw_rad: f64) -> Pose {
    Pose::from_parts(
        vector(&Vector3::from(center)),
        Rotation::from_rotation_z(yaw_rad as f32),
    )
}

/// A ray from `origin` along `dir`, both in the world frame; parry3d's time of impact is in
/// units of `dir` (not normalised here, on purpose: see [`super::RgbdScene::render`]).
pub(in crate::sensors) fn ray(origin: &Vector3<f64>, dir: &Vector3<f64>) -> parry3d::query::Ray {
    parry3d::query::Ray::new(vector(origin), vector(dir))
}
