//! Small planar geometry helpers shared by every crate (frames and units: design.md §3).

use nalgebra::{Isometry3, Point2, Translation3, UnitQuaternion, Vector2};
use std::f64::consts::{PI, TAU};

/// Wraps an angle in radians to (−π, π].
pub fn wrap_angle(angle_rad: f64) -> f64 {
    let mut a = angle_rad.rem_euclid(TAU); // [0, 2π)
    if a > PI {
        a -= TAU;
    }
    a
}

/// A planar pose of the robot base in the world frame: position (m) and heading (rad, CCW from
/// the world x axis). The 3D pose is `world_from_base` with z = 0 (REP-103 base frame).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pose2 {
    /// x in the world frame, metres.
    pub x_m: f64,
    /// y in the world frame, metres.
    pub y_m: f64,
    /// Heading, radians, wrapped to (−π, π].
    pub yaw_rad: f64,
}

impl Pose2 {
    /// A pose; the heading is wrapped.
    pub fn new(x_m: f64, y_m: f64, yaw_rad: f64) -> Self {
        Self {
            x_m,
            y_m,
            yaw_rad: wrap_angle(yaw_rad),
        }
    }

    /// The position as a point.
    pub fn position(&self) -> Point2<f64> {
        Point2::new(self.x_m, self.y_m)
    }

    /// Bearing (rad, in the base frame, (−π, π]) and range (m) of a world point.
    pub fn bearing_range_to(&self, point_in_world: Point2<f64>) -> (f64, f64) {
        let d: Vector2<f64> = point_in_world - self.position();
        (wrap_angle(d.y.atan2(d.x) - self.yaw_rad), d.norm())
    }

    /// The 3D pose `world_from_base` (z = 0).
    pub fn world_from_base(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(self.x_m, self.y_m, 0.0),
            UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), self.yaw_rad),
        )
    }
}

/// The motion from odometry pose `a` to `b` (both in the odometry frame) as the route executor
/// dead-reckons with it (`opg_servo::RouteExecutor::step_with_motion`): `[dx, dy, dyaw]`, the
/// translation (m) in the base frame at the mid-motion heading and the heading change (rad,
/// wrapped).
pub fn odometry_increment(a: Pose2, b: Pose2) -> [f64; 3] {
    let dyaw = wrap_angle(b.yaw_rad - a.yaw_rad);
    let (s, c) = (a.yaw_rad + dyaw / 2.0).sin_cos();
    let (dx, dy) = (b.x_m - a.x_m, b.y_m - a.y_m);
    [c * dx + s * dy, -s * dx + c * dy, dyaw]
}

/// The four floor-footprint corners `[x, y]` (m, counter-clockwise) of a box with centre
/// `center_xy`, full extents `size_xy` along its own axes and yaw `yaw_rad` about world z.
pub fn box_footprint(center_xy: [f64; 2], size_xy: [f64; 2], yaw_rad: f64) -> [[f64; 2]; 4] {
    let (s, c) = yaw_rad.sin_cos();
    let (hx, hy) = (size_xy[0] / 2.0, size_xy[1] / 2.0);
    [[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]]
        .map(|[u, v]| [center_xy[0] + c * u - s * v, center_xy[1] + s * u + c * v])
}

/// Whether `p` lies inside the simple polygon `polygon` (even–odd rule; boundary points may go
/// either way).
pub fn point_in_polygon(p: [f64; 2], polygon: &[[f64; 2]]) -> bool {
    let mut inside = false;
    let n = polygon.len();
    if n < 3 {
        return false;
    }
    let mut j = n - 1;
    for i in 0..n {
        let (xi, yi) = (polygon[i][0], polygon[i][1]);
        let (xj, yj) = (polygon[j][0], polygon[j][1]);
        if (yi > p[1]) != (yj > p[1]) && p[0] < (xj - xi) * (p[1] - yi) / (yj - yi) + xi {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// Distance from `p` to the segment `a`–`b` (metres).
pub fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (cx, cy) = (a[0] + t * dx, a[1] + t * dy);
    ((p[0] - cx).powi(2) + (p[1] - cy).powi(2)).sqrt()
}

/// Distance from `p` to the boundary of `polygon` (metres).
pub fn point_polygon_boundary_distance(p: [f64; 2], polygon: &[[f64; 2]]) -> f64 {
    let n = polygon.len();
    (0..n)
        .map(|i| point_segment_distance(p, polygon[i], polygon[(i + 1) % n]))
        .fold(f64::INFINITY, f64::min)
}

/// Signed area of a polygon (m², positive when counter-clockwise).
pub fn polygon_signed_area(polygon: &[[f64; 2]]) -> f64 {
    let n = polygon.len();
    (0..n)
        .map(|i| {
            let (a, b) = (polygon[i], polygon[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        * 0.5
}

/// Parameter `t ∈ [0, 1]` along the ray `origin + t·(target − origin)` where it first crosses
/// the segment `a`–`b`, if it does (a proper 2D segment–segment intersection).
pub fn segment_intersection_t(
    origin: [f64; 2],
    target: [f64; 2],
    a: [f64; 2],
    b: [f64; 2],
) -> Option<f64> {
    let r = [target[0] - origin[0], target[1] - origin[1]];
    let s = [b[0] - a[0], b[1] - a[1]];
    let denom = r[0] * s[1] - r[1] * s[0];
    if denom.abs() < 1e-12 {
        return None; // parallel (collinear overlap counts as no crossing)
    }
    let qp = [a[0] - origin[0], a[1] - origin[1]];
    let t = (qp[0] * s[1] - qp[1] * s[0]) / denom;
    let u = (qp[0] * r[1] - qp[1] * r[0]) / denom;
    ((0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&u)).then_some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_range() {
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(0.1 + 4.0 * TAU) - 0.1).abs() < 1e-9);
    }

    #[test]
    fn bearing_is_in_base_frame() {
        let pose = Pose2::new(1.0, 1.0, PI / 2.0);
        let (b, r) = pose.bearing_range_to(Point2::new(1.0, 3.0));
        assert!(b.abs() < 1e-12 && (r - 2.0).abs() < 1e-12);
        let (b, _) = pose.bearing_range_to(Point2::new(0.0, 1.0));
        assert!(
            (b - PI / 2.0).abs() < 1e-12,
            "left of the robot is +90°, got {b}"
        );
    }

    #[test]
    fn polygon_tests() {
        let sq = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];
        assert!(point_in_polygon([1.0, 1.0], &sq));
        assert!(!point_in_polygon([3.0, 1.0], &sq));
        assert!((polygon_signed_area(&sq) - 4.0).abs() < 1e-12);
        assert!((point_polygon_boundary_distance([1.0, 0.5], &sq) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn segments_cross() {
        let t = segment_intersection_t([0.0, 0.0], [2.0, 0.0], [1.0, -1.0], [1.0, 1.0]);
        assert!((t.unwrap() - 0.5).abs() < 1e-12);
        assert!(segment_intersection_t([0.0, 0.0], [0.5, 0.0], [1.0, -1.0], [1.0, 1.0]).is_none());
    }
}
