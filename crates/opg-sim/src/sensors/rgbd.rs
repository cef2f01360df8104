//! Rendered RGB-D frames: a depth image, an instance-label image and a flat-shaded colour
//! image of a [`Scene`] from a pinhole camera, by ray casting with parry3d.
//!
//! Geometry: every wall is a solid box (its centre line widened by half the thickness to each
//! side, from the floor to `floor + wall_height`; door openings are the gaps between wall
//! segments), the floor plane and (optionally) the ceiling plane inside each room's polygon, and
//! every object's oriented box. One parry3d [`Bvh`] over all of them answers each pixel's ray, so
//! objects hide each other and walls hide what is behind them.
//!
//! Conventions (design.md §3): the camera's optical frame is x right, y down, z forward; pixel
//! `(u, v)` = (column, row) with pixel centres at integer coordinates, so the ray of pixel
//! `(u, v)` runs through `((u − cx)/fx, (v − cy)/fy, 1)` in the optical frame. **Depth is the
//! z-depth** (the optical-axis coordinate of the hit, as TUM and every RGB-D camera store it),
//! not the ray length, so back-projection is `x = (u − cx)·z/fx`, `y = (v − cy)·z/fy`.
//!
//! Pixels are independent and rows are rendered in parallel (rayon); the images are the same
//! bytes at any thread count. A rendered frame is noise-free; [`DepthNoise`] adds a camera's
//! depth noise to it afterwards (seeded per frame and row, so also the same at any thread count).

pub(super) mod glam;

use super::{CameraConfig, SensorError, check_intrinsics, check_range, gaussian};
use crate::world::Scene;
use nalgebra::{Isometry3, Vector3};
use opg_core::geometry::point_in_polygon;
use opg_core::recording::CameraIntrinsics;
use parry3d::bounding_volume::Aabb;
use parry3d::math::Pose;
use parry3d::partitioning::{Bvh, BvhBuildStrategy};
use parry3d::query::{Ray, RayCast};
use parry3d::shape::Cuboid;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The label of pixels that see a wall, the floor, the ceiling or nothing.
pub const BACKGROUND_LABEL: u32 = 0;

/// The instance label of a scene object: its id + 1 (0 is [`BACKGROUND_LABEL`]); `None` for the
/// one id (`u32::MAX`) that has no label.
pub fn object_label(object_id: u32) -> Option<u32> {
    object_id.checked_add(1)
}

/// The scene object an instance label stands for; `None` for [`BACKGROUND_LABEL`].
pub fn label_object(label: u32) -> Option<u32> {
    label.checked_sub(1)
}

/// Settings of the renderer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RgbdConfig {
    /// Surfaces deeper than this along the optical axis are not seen: depth 0, label 0, black
    /// (m).
    pub max_depth_m: f64,
    /// Also render the ceiling (at `floor + wall_height`, inside the rooms).
    pub ceiling: bool,
}

impl Default for RgbdConfig {
    fn default() -> Self {
        RgbdConfig {
            max_depth_m: 10.0,
            ceiling: true,
        }
    }
}

impl RgbdConfig {
    /// Checks `max_depth_m` (in (0, 10 000] m).
    pub fn validate(&self) -> Result<(), SensorError> {
        check_range("rgbd.max_depth_m", self.max_depth_m, 1e-3, 1e4)
    }
}

/// Why a frame could not be rendered.
#[derive(Debug, thiserror::Error)]
pub enum RgbdError {
    /// The intrinsics or the renderer's settings are out of range.
    #[error(transparent)]
    Config(#[from] SensorError),
    /// The scene breaks a rule of the scene format (a non-finite or empty box, …).
    #[error(transparent)]
    Scene(#[from] crate::world::SceneError),
    /// The camera pose has a NaN or infinite entry.
    #[error("world_from_camera has a non-finite entry; give a finite camera pose")]
    NonFinitePose,
    /// An object id has no instance label.
    #[error(
        "object id {object_id} has no instance label (labels are id + 1 in 32 bits); renumber \
         the scene's objects"
    )]
    UnlabelledObject {
        /// The object.
        object_id: u32,
    },
}

/// What a pixel's ray hit first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Surface {
    /// The floor inside a room.
    Floor,
    /// The ceiling inside a room.
    Ceiling,
    /// A wall (its id).
    Wall(u32),
    /// A scene object (its id).
    Object(u32),
}

impl Surface {
    /// The instance label: [`object_label`] of an object, [`BACKGROUND_LABEL`] otherwise.
    fn label(self) -> u32 {
        match self {
            // Checked when the scene was built.
            Surface::Object(id) => object_label(id).unwrap_or(BACKGROUND_LABEL),
            _ => BACKGROUND_LABEL,
        }
    }
}

/// One of the boxes and planes the rays are cast against.
#[derive(Clone, Debug)]
enum Geometry {
    /// A solid oriented box.
    Box { cuboid: Cuboid, pose: Pose },
    /// The horizontal plane `z = z_m` where it lies inside `polygon` (a room).
    Plane { z_m: f64, polygon: Vec<[f64; 2]> },
}

#[derive(Clone, Debug)]
struct Primitive {
    geometry: Geometry,
    surface: Surface,
    /// Unshaded colour (sRGB, 0–1).
    colour: [f32; 3],
}

impl Primitive {
    /// The first hit parameter in `(0, max_t)`; `t` is in units of the ray direction.
    fn cast(&self, ray: &Ray, max_t: f32) -> Option<f32> {
        match &self.geometry {
            // Not solid: a camera inside a box sees its inside faces rather than a zero depth.
            Geometry::Box { cuboid, pose } => cuboid.cast_ray(pose, ray, max_t, false),
            Geometry::Plane { z_m, polygon } => {
                let (o, d) = (glam::nalgebra(ray.origin), glam::nalgebra(ray.dir));
                if d.z == 0.0 {
                    return None;
                }
                let t = (z_m - o.z) / d.z;
                let p = o + d * t;
                (t > 0.0 && t < f64::from(max_t) && point_in_polygon([p.x, p.y], polygon))
                    .then_some(t as f32)
            }
        }
    }

    /// The unit surface normal at a hit at `t` (world frame): for a box, the axis of the face
    /// the hit point is nearest to relative to its half extent (cheaper than a second ray cast).
    fn normal(&self, ray: &Ray, t: f32) -> Vector3<f64> {
        match &self.geometry {
            Geometry::Box { cuboid, pose } => {
                let local = pose.inverse_transform_point(ray.point_at(t)) / cuboid.half_extents;
                let axis = local.abs().max_position();
                let mut n = parry3d::math::Vector::ZERO;
                n[axis] = local[axis].signum();
                glam::nalgebra(pose.rotation * n)
            }
            Geometry::Plane { .. } => Vector3::z(),
        }
    }
}

/// A scene prepared for rendering: its walls, floors, ceilings and objects under one BVH.
///
/// Build it once per scene and render any number of frames from it.
#[derive(Clone)]
pub struct RgbdScene {
    primitives: Vec<Primitive>,
    bvh: Bvh,
    cfg: RgbdConfig,
}

impl std::fmt::Debug for RgbdScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RgbdScene")
            .field("primitives", &self.primitives.len())
            .field("cfg", &self.cfg)
            .finish()
    }
}

/// Half the thickness given to a floor or ceiling plane's bounding box (m).
const PLANE_SLAB_M: f32 = 1e-3;

impl RgbdScene {
    /// Prepares `scene` for rendering.
    ///
    /// # Returns
    /// An error when `cfg` is out of range, the scene is not valid ([`Scene::validate`]: no
    /// non-finite or empty box reaches the BVH) or an object id has no label
    /// ([`object_label`]).
    ///
    /// # Complexity
    /// O(n log n) for n walls, rooms and objects.
    pub fn new(scene: &Scene, cfg: &RgbdConfig) -> Result<RgbdScene, RgbdError> {
        cfg.validate()?;
        scene.validate()?;
        let z0 = scene.floor_height_m;
        let z1 = z0 + scene.wall_height_m;
        let mut primitives = Vec::new();
        for w in &scene.walls {
            let (dx, dy) = (w.end[0] - w.start[0], w.end[1] - w.start[1]);
            let len = dx.hypot(dy);
            let centre = [
                (w.start[0] + w.end[0]) / 2.0,
                (w.start[1] + w.end[1]) / 2.0,
                (z0 + z1) / 2.0,
            ];
            primitives.push(Primitive {
                geometry: cuboid(centre, [len, w.thickness_m, z1 - z0], dy.atan2(dx)),
                surface: Surface::Wall(w.id),
                colour: WALL_COLOUR,
            });
        }
        for r in &scene.rooms {
            let planes = [(z0, Surface::Floor, FLOOR_COLOUR)];
            let ceiling = [(z1, Surface::Ceiling, CEILING_COLOUR)];
            let ceiling = if cfg.ceiling { &ceiling[..] } else { &[] };
            for &(z_m, surface, colour) in planes.iter().chain(ceiling) {
                primitives.push(Primitive {
                    geometry: Geometry::Plane {
                        z_m,
                        polygon: r.polygon.clone(),
                    },
                    surface,
                    colour,
                });
            }
        }
        for o in &scene.objects {
            if object_label(o.id).is_none() {
                return Err(RgbdError::UnlabelledObject { object_id: o.id });
            }
            primitives.push(Primitive {
                geometry: cuboid(o.center, o.size, o.yaw_rad),
                surface: Surface::Object(o.id),
                colour: category_colour(&o.category),
            });
        }
        let aabbs: Vec<Aabb> = primitives.iter().map(aabb).collect();
        let bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &aabbs);
        Ok(RgbdScene {
            primitives,
            bvh,
            cfg: *cfg,
        })
    }

    /// The renderer's settings.
    pub fn config(&self) -> &RgbdConfig {
        &self.cfg
    }

    /// The first surface along a world-frame ray and the hit parameter (in units of `dir`),
    /// if one lies in `(0, max_t)`.
    pub fn cast(
        &self,
        origin: &Vector3<f64>,
        dir: &Vector3<f64>,
        max_t: f64,
    ) -> Option<(Surface, f64)> {
        let ray = glam::ray(origin, dir);
        self.cast_ray(&ray, max_t as f32)
            .map(|(i, t)| (self.primitives[i].surface, f64::from(t)))
    }

    fn cast_ray(&self, ray: &Ray, max_t: f32) -> Option<(usize, f32)> {
        self.bvh
            .cast_ray(ray, max_t, |leaf, best| {
                self.primitives[leaf as usize].cast(ray, best)
            })
            .map(|(leaf, t)| (leaf as usize, t))
    }

    /// Renders the frame a camera at `world_from_camera` (optical frame: x right, y down,
    /// z forward) with pinhole `intrinsics` sees.
    ///
    /// Pixel `(u, v)` casts the ray through `((u − cx)/fx, (v − cy)/fy, 1)`: with the optical z
    /// of the direction 1, the hit parameter *is* the z-depth. Surfaces at a depth of
    /// `max_depth_m` or more are not seen.
    ///
    /// # Returns
    /// Depth (m), labels and colour, row-major; an error for bad intrinsics or a non-finite
    /// pose.
    ///
    /// # Complexity
    /// O(width · height · log n) for n primitives; rows in parallel.
    ///
    /// # Example
    /// ```
    /// use opg_sim::sensors::rgbd::{RgbdConfig, RgbdScene};
    /// use opg_sim::sensors::{SensorConfig, world_from_camera};
    /// let scene = opg_sim::fixtures::apartment().unwrap();
    /// let cfg = SensorConfig::default();
    /// let renderer = RgbdScene::new(&scene, &RgbdConfig::default()).unwrap();
    /// let pose = opg_sim::record::plan(&scene, &Default::default()).unwrap().truth[0];
    /// let mut k = cfg.intrinsics;
    /// (k.width, k.height, k.fx, k.fy, k.cx, k.cy) = (64, 48, 32.0, 32.0, 32.0, 24.0);
    /// let frame = renderer.render(&world_from_camera(&pose, &cfg.mount), &k).unwrap();
    /// assert_eq!(frame.depth_m.len(), 64 * 48);
    /// ```
    pub fn render(
        &self,
        world_from_camera: &Isometry3<f64>,
        intrinsics: &CameraIntrinsics,
    ) -> Result<RgbdFrame, RgbdError> {
        check_intrinsics(intrinsics)?;
        if !(world_from_camera.translation.vector.iter())
            .chain(world_from_camera.rotation.coords.iter())
            .all(|v| v.is_finite())
        {
            return Err(RgbdError::NonFinitePose);
        }
        let k = intrinsics;
        let (w, h) = (k.width as usize, k.height as usize);
        let mut frame = RgbdFrame {
            width: k.width,
            height: k.height,
            depth_m: vec![0.0; w * h],
            labels: vec![BACKGROUND_LABEL; w * h],
            rgb: vec![0; 3 * w * h],
        };
        let origin = world_from_camera.translation.vector;
        let max_t = self.cfg.max_depth_m as f32;
        let rows = (frame.depth_m.par_chunks_mut(w))
            .zip(frame.labels.par_chunks_mut(w))
            .zip(frame.rgb.par_chunks_mut(3 * w))
            .enumerate();
        rows.for_each(|(v, ((depth, labels), rgb))| {
            for u in 0..w {
                let ray_c = Vector3::new((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy, 1.0);
                let dir = world_from_camera.rotation * ray_c;
                let ray = glam::ray(&origin, &dir);
                let Some((i, t)) = self.cast_ray(&ray, max_t) else {
                    continue;
                };
                let p = &self.primitives[i];
                depth[u] = t;
                labels[u] = p.surface.label();
                rgb[3 * u..3 * u + 3].copy_from_slice(&shade(p.colour, &p.normal(&ray, t), &dir));
            }
        });
        Ok(frame)
    }
}

/// A rendered frame: three row-major images of `width × height` pixels, pixel `(u, v)` at index
/// `v·width + u`.
#[derive(Clone, Debug, PartialEq)]
pub struct RgbdFrame {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// z-depth in the optical frame (m); 0 where nothing is seen.
    pub depth_m: Vec<f32>,
    /// Instance labels: [`object_label`] of the object seen, [`BACKGROUND_LABEL`] for walls,
    /// floor, ceiling and nothing.
    pub labels: Vec<u32>,
    /// Colour, 8-bit sRGB, 3 bytes a pixel (black where nothing is seen).
    pub rgb: Vec<u8>,
}

impl RgbdFrame {
    /// The index of pixel `(u, v)`, if it is in the image.
    fn index(&self, u: u32, v: u32) -> Option<usize> {
        (u < self.width && v < self.height).then(|| v as usize * self.width as usize + u as usize)
    }

    /// The depth (m) at pixel `(u, v)`; `None` outside the image or where nothing is seen.
    pub fn depth_at(&self, u: u32, v: u32) -> Option<f32> {
        self.index(u, v)
            .map(|i| self.depth_m[i])
            .filter(|d| *d > 0.0)
    }

    /// The label at pixel `(u, v)`; `None` outside the image.
    pub fn label_at(&self, u: u32, v: u32) -> Option<u32> {
        self.index(u, v).map(|i| self.labels[i])
    }

    /// The point pixel `(u, v)` sees, in the optical frame (m): `x = (u − cx)·z/fx`,
    /// `y = (v − cy)·z/fy`, `z` the depth; `None` where nothing is seen.
    pub fn point_in_camera(&self, u: u32, v: u32, k: &CameraIntrinsics) -> Option<Vector3<f64>> {
        let z = f64::from(self.depth_at(u, v)?);
        Some(Vector3::new(
            (f64::from(u) - k.cx) * z / k.fx,
            (f64::from(v) - k.cy) * z / k.fy,
            z,
        ))
    }

    /// How many pixels carry each label, ascending by label.
    pub fn label_counts(&self) -> std::collections::BTreeMap<u32, usize> {
        let mut counts = std::collections::BTreeMap::new();
        for l in &self.labels {
            *counts.entry(*l).or_insert(0) += 1;
        }
        counts
    }
}

/// Depth noise of a rendered frame, the camera segments' model: a pixel at depth z reads
/// `z·(1 + (σ_f + k·z)·N(0, 1))`, i.e. σ(z) = σ_f·z + k·z² (m).
///
/// Only the depth image is touched: labels and colour stay those of the noise-free render.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DepthNoise {
    /// σ_f, the part of σ proportional to the depth (`camera.depth_sigma_fraction`).
    pub sigma_fraction: f64,
    /// k (1/m), the part of σ growing with the square of the depth
    /// (`camera.depth_sigma_quadratic_per_m`).
    pub sigma_quadratic_per_m: f64,
}

impl DepthNoise {
    /// The rendered-depth noise of a camera: its depth σ terms when `rgbd_depth_noise` is set
    /// (the realistic condition), `None` otherwise (the standard condition: noise-free depth).
    pub fn of(camera: &CameraConfig) -> Option<DepthNoise> {
        camera.rgbd_depth_noise.then_some(DepthNoise {
            sigma_fraction: camera.depth_sigma_fraction,
            sigma_quadratic_per_m: camera.depth_sigma_quadratic_per_m,
        })
    }

    /// σ of the depth reading at a true depth of `z_m` (m): `σ_f·z + k·z²`.
    pub fn sigma_m(&self, z_m: f64) -> f64 {
        (self.sigma_fraction + self.sigma_quadratic_per_m * z_m) * z_m
    }

    /// Adds the noise to `frame`'s depth image, in place.
    ///
    /// Every pixel of row `v` draws one standard normal from a ChaCha8 generator seeded with
    /// `frame_seed` on stream `v` (whether or not it sees anything), so the result depends only
    /// on the frame's seed and its noise-free depths, not on the order rows are processed in
    /// (rows run in parallel). A pixel that sees nothing (0) stays 0; a noisy depth at or beyond
    /// `max_depth_m` becomes 0 (not seen, as a surface there would be); one below
    /// `min_depth_m` is raised to it (a seen pixel stays seen).
    ///
    /// # Complexity
    /// O(width · height); rows in parallel.
    pub fn apply(
        &self,
        frame: &mut RgbdFrame,
        frame_seed: u64,
        min_depth_m: f64,
        max_depth_m: f64,
    ) {
        let w = (frame.width as usize).max(1);
        (frame.depth_m.par_chunks_mut(w).enumerate()).for_each(|(v, row)| {
            let mut rng = ChaCha8Rng::seed_from_u64(frame_seed);
            rng.set_stream(v as u64);
            for z in row {
                let n = gaussian(&mut rng);
                if *z <= 0.0 {
                    continue;
                }
                let z0 = f64::from(*z);
                let noisy =
                    z0 * (1.0 + (self.sigma_fraction + self.sigma_quadratic_per_m * z0) * n);
                *z = if noisy >= max_depth_m {
                    0.0
                } else {
                    noisy.max(min_depth_m) as f32
                };
            }
        });
    }
}

/// A solid box with full `size` (m) centred at `center`, turned by `yaw_rad` about world z.
fn cuboid(center: [f64; 3], size: [f64; 3], yaw_rad: f64) -> Geometry {
    let half = Vector3::new(size[0], size[1], size[2]) / 2.0;
    Geometry::Box {
        cuboid: Cuboid::new(glam::vector(&half)),
        pose: glam::yaw_pose(center, yaw_rad),
    }
}

/// The bounding box of a primitive (world frame).
fn aabb(p: &Primitive) -> Aabb {
    match &p.geometry {
        Geometry::Box { cuboid, pose } => cuboid.aabb(pose),
        Geometry::Plane { z_m, polygon } => {
            let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            for c in polygon {
                lo = [lo[0].min(c[0]), lo[1].min(c[1])];
                hi = [hi[0].max(c[0]), hi[1].max(c[1])];
            }
            let slab = Vector3::new(0.0, 0.0, f64::from(PLANE_SLAB_M));
            Aabb::new(
                glam::vector(&(Vector3::new(lo[0], lo[1], *z_m) - slab)),
                glam::vector(&(Vector3::new(hi[0], hi[1], *z_m) + slab)),
            )
        }
    }
}

const WALL_COLOUR: [f32; 3] = [0.80, 0.78, 0.73];
const FLOOR_COLOUR: [f32; 3] = [0.55, 0.42, 0.30];
const CEILING_COLOUR: [f32; 3] = [0.93, 0.93, 0.91];

/// A fixed colour per category: the hue from an FNV-1a hash of the name, fairly saturated.
fn category_colour(category: &str) -> [f32; 3] {
    let mut h: u32 = 0x811c_9dc5;
    for b in category.bytes() {
        h = (h ^ u32::from(b)).wrapping_mul(0x0100_0193);
    }
    let hue = (h % 360) as f32 / 60.0;
    let (s, v) = (0.65, 0.9);
    let c = v * s;
    let x = c * (1.0 - (hue % 2.0 - 1.0).abs());
    let (r, g, b) = match hue as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r + m, g + m, b + m]
}

/// Headlight shading: the colour scaled by `0.35 + 0.65·|cos θ|`, θ between the surface normal
/// and the ray.
fn shade(colour: [f32; 3], normal: &Vector3<f64>, dir: &Vector3<f64>) -> [u8; 3] {
    let cos = (normal.dot(dir) / dir.norm()).abs() as f32;
    let s = 0.35 + 0.65 * cos.min(1.0);
    colour.map(|c| (c * s * 255.0).round().clamp(0.0, 255.0) as u8)
}

#[cfg(test)]
mod tests;
