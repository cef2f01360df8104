//! Structure points: a coarse grid of depth-camera rays against the walls and the floor, for the
//! occupancy grid of design.md §4.2 (walls in a height band are occupied, floor is free).
//!
//! Walls are solid boxes: the centre-line segment widened by half the thickness to each side,
//! from the floor to `floor + wall_height`, so wall points lie on the wall's faces where a real
//! depth camera would see them. Objects do not stop these rays (they have their own segments).

use super::{SensorError, check_positive, check_range, check_sigma, gaussian};
use crate::world::{Scene, Wall};
use nalgebra::{Isometry3, Vector3};
use opg_core::geometry::point_segment_distance;
use opg_core::recording::CameraIntrinsics;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Settings of the structure-point model; `Default` is the standard condition.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StructureConfig {
    /// Rays across the image width.
    pub columns: u32,
    /// Rays across the image height.
    pub rows: u32,
    /// Hits deeper than this along the optical axis are dropped (m).
    pub max_depth_m: f64,
    /// Depth noise: each point is scaled along its ray by `1 + N(0, σ)` (σ = 1 %).
    pub depth_sigma_fraction: f64,
    /// Depth noise growing with the square of the depth: σ adds `k·z²` (m, `k` in 1/m; realistic
    /// condition 0.0025, Kinect-like). Both terms share one draw: σ(z) = σ_f·z + k·z².
    #[serde(skip_serializing_if = "super::is_zero")]
    pub depth_sigma_quadratic_per_m: f64,
}

impl Default for StructureConfig {
    fn default() -> Self {
        Self {
            columns: 40,
            rows: 30,
            max_depth_m: 6.0,
            depth_sigma_fraction: 0.01,
            depth_sigma_quadratic_per_m: 0.0,
        }
    }
}

impl StructureConfig {
    pub(super) fn validate(&self) -> Result<(), SensorError> {
        for (f, v) in [
            ("structure.columns", self.columns),
            ("structure.rows", self.rows),
        ] {
            if !(1..=4096).contains(&v) {
                return Err(super::invalid(f, format!("is {v}; must be in 1..=4096")));
            }
        }
        check_positive("structure.max_depth_m", self.max_depth_m)?;
        check_sigma("structure.depth_sigma_fraction", self.depth_sigma_fraction)?;
        check_range(
            "structure.depth_sigma_quadratic_per_m",
            self.depth_sigma_quadratic_per_m,
            0.0,
            1.0,
        )?;
        check_range("structure.max_depth_m", self.max_depth_m, 0.0, 1e4)
    }
}

/// Structure points seen by the camera, in the optical frame (x right, y down, z forward).
///
/// Casts `columns × rows` rays through the centres of a regular pixel grid, takes the nearest
/// hit with a wall box or with the floor plane (only where the floor lies inside a room),
/// keeps it when its depth (optical z) is at most `max_depth_m`, and scales it along the ray by
/// `1 + N(0, depth_sigma_fraction + depth_sigma_quadratic_per_m·z)`.
///
/// # Returns
/// Points in row-major grid order (rays without a hit are skipped).
///
/// # Complexity
/// O(columns · rows · (walls + room corners)).
pub fn structure_points(
    scene: &Scene,
    world_from_camera: &Isometry3<f64>,
    intrinsics: &CameraIntrinsics,
    cfg: &StructureConfig,
    rng: &mut ChaCha8Rng,
) -> Vec<[f32; 3]> {
    let k = intrinsics;
    let origin = world_from_camera.translation.vector;
    let ray_of = |col: u32, row: u32| {
        let u = (f64::from(col) + 0.5) * f64::from(k.width) / f64::from(cfg.columns);
        let v = (f64::from(row) + 0.5) * f64::from(k.height) / f64::from(cfg.rows);
        // Ray with unit optical z: the hit parameter is the depth.
        Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0)
    };
    // Broad phase: a hit at depth t ≤ max_depth lies t·|ray| ≤ max_depth·max|ray| from the
    // camera, and every point of a wall's box lies within half its thickness of its centre line,
    // so a wall whose centre line is farther than that (plus half the thickness) from the camera
    // cannot be hit. The rays' norm is largest at the grid's corners. The narrow phase below is
    // unchanged, so the points are exactly those of testing every wall.
    let max_norm = [
        (0, 0),
        (cfg.columns - 1, 0),
        (0, cfg.rows - 1),
        (cfg.columns - 1, cfg.rows - 1),
    ]
    .into_iter()
    .map(|(c, r)| ray_of(c, r).norm())
    .fold(0.0, f64::max);
    let reach = cfg.max_depth_m * max_norm * (1.0 + 1e-9) + 1e-9;
    let walls: Vec<&Wall> = scene
        .walls
        .iter()
        .filter(|w| {
            point_segment_distance([origin.x, origin.y], w.start, w.end)
                <= reach + w.thickness_m / 2.0
        })
        .collect();
    let mut out = Vec::new();
    for row in 0..cfg.rows {
        for col in 0..cfg.columns {
            let ray_c = ray_of(col, row);
            let ray_w = world_from_camera.rotation * ray_c;
            let Some(depth) = nearest_hit(scene, &walls, origin, ray_w, cfg.max_depth_m) else {
                continue;
            };
            // With k = 0 the sum is σ_f exactly: the standard condition's bytes do not move.
            let sigma = cfg.depth_sigma_fraction + cfg.depth_sigma_quadratic_per_m * depth;
            let s = depth * (1.0 + sigma * gaussian(rng));
            out.push([
                (ray_c.x * s) as f32,
                (ray_c.y * s) as f32,
                (ray_c.z * s) as f32,
            ]);
        }
    }
    out
}

/// A panoramic horizontal scan of the walls from `pose` (world frame): `rays` rays at base-frame
/// bearings `(i + ½) · 2π / rays` wrapped to (−π, π], cast at mid wall height, each the range (m) to
/// the nearest wall box, `None` beyond `max_depth_m`, with the depth noise of `cfg` applied to
/// the range (`r · (1 + (σ_f + k·r)·N(0, 1))`, one draw per hit). What a 2D scanner, or the
/// depth camera turned about, gives the structure channel of node retrieval (opg-retrieve's
/// `structure`); objects do not stop the rays, as with [`structure_points`].
///
/// # Returns
/// `(bearing_rad, range_m)` per ray, in ray order.
///
/// # Complexity
/// O(rays · walls).
pub fn structure_scan(
    scene: &Scene,
    pose: opg_core::geometry::Pose2,
    rays: usize,
    cfg: &StructureConfig,
    rng: &mut ChaCha8Rng,
) -> Vec<(f64, Option<f64>)> {
    let origin = Vector3::new(
        pose.x_m,
        pose.y_m,
        scene.floor_height_m + 0.5 * scene.wall_height_m,
    );
    let walls: Vec<&Wall> = scene
        .walls
        .iter()
        .filter(|w| {
            point_segment_distance([origin.x, origin.y], w.start, w.end)
                <= cfg.max_depth_m * (1.0 + 1e-9) + 1e-9 + w.thickness_m / 2.0
        })
        .collect();
    let z0 = scene.floor_height_m;
    let z1 = z0 + scene.wall_height_m;
    (0..rays)
        .map(|i| {
            let bearing = opg_core::geometry::wrap_angle(
                (i as f64 + 0.5) * std::f64::consts::TAU / rays as f64,
            );
            let (s, c) = (pose.yaw_rad + bearing).sin_cos();
            let dir = Vector3::new(c, s, 0.0);
            let hit = walls
                .iter()
                .filter_map(|w| ray_wall(w, z0, z1, origin, dir))
                .filter(|t| *t > 0.0 && *t <= cfg.max_depth_m)
                .fold(f64::INFINITY, f64::min);
            let range = hit.is_finite().then(|| {
                let sigma = cfg.depth_sigma_fraction + cfg.depth_sigma_quadratic_per_m * hit;
                hit * (1.0 + sigma * gaussian(rng))
            });
            (bearing, range)
        })
        .collect()
}

/// The smallest ray parameter in `(0, max_t]` at which `origin + t·dir` hits a wall or the
/// floor inside a room (`walls`: the scene's walls that can be hit).
fn nearest_hit(
    scene: &Scene,
    walls: &[&Wall],
    origin: Vector3<f64>,
    dir: Vector3<f64>,
    max_t: f64,
) -> Option<f64> {
    let z0 = scene.floor_height_m;
    let z1 = z0 + scene.wall_height_m;
    let mut best = walls
        .iter()
        .filter_map(|w| ray_wall(w, z0, z1, origin, dir))
        .filter(|t| *t > 0.0 && *t <= max_t)
        .fold(f64::INFINITY, f64::min);
    if dir.z < 0.0 {
        let t = (z0 - origin.z) / dir.z;
        if t > 0.0 && t < best && t <= max_t {
            let p = origin + dir * t;
            if scene.room_at([p.x, p.y]).is_some() {
                best = t;
            }
        }
    }
    best.is_finite().then_some(best)
}

/// Entry parameter of the ray into a wall's box (slab test in the wall's own axes: along the
/// centre line, across it, and z), `None` when it misses or starts inside.
fn ray_wall(w: &Wall, z0: f64, z1: f64, origin: Vector3<f64>, dir: Vector3<f64>) -> Option<f64> {
    let (dx, dy) = (w.end[0] - w.start[0], w.end[1] - w.start[1]);
    let len = (dx * dx + dy * dy).sqrt();
    if len <= 0.0 {
        return None;
    }
    let along = Vector3::new(dx / len, dy / len, 0.0);
    let across = Vector3::new(-along.y, along.x, 0.0);
    let mid = Vector3::new(
        (w.start[0] + w.end[0]) / 2.0,
        (w.start[1] + w.end[1]) / 2.0,
        (z0 + z1) / 2.0,
    );
    let rel = origin - mid;
    let slabs = [
        (along, len / 2.0),
        (across, w.thickness_m / 2.0),
        (Vector3::z(), (z1 - z0) / 2.0),
    ];
    let (mut t_in, mut t_out) = (f64::NEG_INFINITY, f64::INFINITY);
    for (axis, half) in slabs {
        let o = rel.dot(&axis);
        let d = dir.dot(&axis);
        if d.abs() < 1e-12 {
            if o.abs() > half {
                return None;
            }
            continue;
        }
        let (a, b) = ((-half - o) / d, (half - o) / d);
        t_in = t_in.max(a.min(b));
        t_out = t_out.min(a.max(b));
    }
    (t_in <= t_out && t_in > 0.0).then_some(t_in)
}
