//! Line of sight in the floor plan (`docs/evaluation.md`: "occlusion: walls always; large
//! supporters optionally"). A sight line is the 2D segment between two points; it is blocked
//! when it properly crosses an occluding segment: a wall's centre line (a wall's thickness
//! cannot matter — a line through a wall crosses its centre line), or an edge of a tall
//! supporter's footprint. Door openings are gaps between wall segments, so lines pass them.
//!
//! The realistic condition (`docs/evaluation.md`, "Realistic condition": "walls **and objects**")
//! adds 3D sight lines: every wall is a solid box from the floor to the wall height and every
//! object its oriented box, all under one parry3d [`Bvh`]; a sight line to a point of an object
//! is clear when no box but the object's own (and its support ancestors', as in 2D) is hit
//! before the point. The panoramic detector asks which fraction of a fixed set of points of the
//! object it sees ([`Occluders::visible_fraction`]); the camera asks it of every point it samples
//! ([`Occluders::point_visible`]), so a partly hidden object gives a partial segment.

use super::rgbd::glam;
use super::{SensorError, check_probability, check_range};
use crate::world::{Object, Scene};
use nalgebra::Vector3;
use opg_core::geometry::segment_intersection_t;
use parry3d::bounding_volume::Aabb;
use parry3d::math::Pose;
use parry3d::partitioning::{Bvh, BvhBuildStrategy};
use parry3d::query::RayCast;
use parry3d::shape::Cuboid;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// What blocks a line of sight besides walls.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OcclusionConfig {
    /// Whether tall supporters (objects standing on the floor) block sight lines.
    pub occlude_by_supporters: bool,
    /// Supporters whose top is at least this high above the floor block (m); lower ones (tables,
    /// beds) are looked over by a camera at 1.2 m.
    pub supporter_min_height_m: f64,
    /// Whether objects hide each other (and walls hide objects) by 3D ray casts against their
    /// boxes (realistic condition). When set, the detector and the camera use the 3D test in
    /// place of the 2D sight line to the object's centre.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub occlude_by_objects: bool,
    /// With `occlude_by_objects`: a panoramic detection needs at least this fraction of the
    /// object's probe points ([`Occluders::visible_fraction`]) in sight (0–1).
    #[serde(skip_serializing_if = "is_default_visible_fraction")]
    pub min_visible_fraction: f64,
}

/// The default of `min_visible_fraction`: half the object in sight.
const DEFAULT_MIN_VISIBLE_FRACTION: f64 = 0.5;

/// Fields added for the realistic condition are left out of the JSON at their defaults, so the
/// standard condition's recordings (which embed the sensor config) keep their bytes.
fn is_default_visible_fraction(v: &f64) -> bool {
    *v == DEFAULT_MIN_VISIBLE_FRACTION
}

impl Default for OcclusionConfig {
    fn default() -> Self {
        Self {
            occlude_by_supporters: false,
            supporter_min_height_m: 1.2,
            occlude_by_objects: false,
            min_visible_fraction: DEFAULT_MIN_VISIBLE_FRACTION,
        }
    }
}

impl OcclusionConfig {
    pub(super) fn validate(&self) -> Result<(), SensorError> {
        check_range(
            "occlusion.supporter_min_height_m",
            self.supporter_min_height_m,
            0.0,
            1e3,
        )?;
        check_probability("occlusion.min_visible_fraction", self.min_visible_fraction)
    }
}

/// One occluding 2D segment and the object it belongs to (`None` for a wall).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Blocker {
    a: [f64; 2],
    b: [f64; 2],
    owner: Option<u32>,
}

/// One solid box of the 3D occluders: a wall (`owner: None`) or an object.
#[derive(Clone, Debug)]
struct Solid {
    cuboid: Cuboid,
    pose: Pose,
    owner: Option<u32>,
}

/// The 3D occluders: wall and object boxes under one BVH.
#[derive(Clone)]
struct Solids {
    solids: Vec<Solid>,
    bvh: Bvh,
}

impl std::fmt::Debug for Solids {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Solids")
            .field("solids", &self.solids.len())
            .finish()
    }
}

/// A sight line stops this short of its target point (m), so that a point on a face does not
/// count as hidden by a box touching that face (a chair against a table).
const SIGHT_MARGIN_M: f64 = 0.01;

/// The probe points of an object, as fractions of its half extents along its box axes: the
/// 3 × 3 × 3 grid at 0 and ±0.8.
const PROBE_FRACTIONS: [f64; 3] = [-0.8, 0.0, 0.8];

/// The occluding segments of a scene, built once per scene.
#[derive(Clone, Debug)]
pub struct Occluders {
    blockers: Vec<Blocker>,
    /// Object id → support parent id, to let a sight line to an object pass its own supporters.
    parent: BTreeMap<u32, u32>,
    /// The 3D boxes, when objects occlude.
    solids: Option<Solids>,
    /// `OcclusionConfig::min_visible_fraction`.
    min_visible_fraction: f64,
}

impl Occluders {
    /// Collects the wall centre lines and, when configured, the footprint edges of tall
    /// supporters.
    ///
    /// # Complexity
    /// O(walls + objects).
    pub fn from_scene(scene: &Scene, cfg: &OcclusionConfig) -> Self {
        let mut blockers: Vec<Blocker> = scene
            .walls
            .iter()
            .map(|w| Blocker {
                a: w.start,
                b: w.end,
                owner: None,
            })
            .collect();
        if cfg.occlude_by_supporters {
            let mut tall: Vec<_> = scene
                .objects
                .iter()
                .filter(|o| {
                    o.support.is_none()
                        && o.top_z() - scene.floor_height_m >= cfg.supporter_min_height_m
                })
                .collect();
            tall.sort_by_key(|o| o.id);
            for o in tall {
                let fp = o.footprint();
                for i in 0..4 {
                    blockers.push(Blocker {
                        a: fp[i],
                        b: fp[(i + 1) % 4],
                        owner: Some(o.id),
                    });
                }
            }
        }
        let parent = scene
            .objects
            .iter()
            .filter_map(|o| o.support.map(|s| (o.id, s.parent)))
            .collect();
        let solids = cfg.occlude_by_objects.then(|| solids(scene));
        Self {
            blockers,
            parent,
            solids,
            min_visible_fraction: cfg.min_visible_fraction,
        }
    }

    /// The fraction of an object's probe points the panoramic detector must see
    /// (`OcclusionConfig::min_visible_fraction`).
    pub fn min_visible_fraction(&self) -> f64 {
        self.min_visible_fraction
    }

    /// Whether objects occlude (3D ray casts, `OcclusionConfig::occlude_by_objects`).
    pub fn occlude_by_objects(&self) -> bool {
        self.solids.is_some()
    }

    /// Whether the point `to` (world frame, m) of object `object_id` is in sight from `from`:
    /// no wall box and no other object's box — the object's own and its support ancestors'
    /// excepted — meets the segment before `to` (short of it by 1 cm).
    ///
    /// Without object occlusion it is the 2D test of
    /// [`line_of_sight_to_object`](Self::line_of_sight_to_object) on the floor plan.
    ///
    /// # Complexity
    /// O(log n) for n boxes (a BVH ray cast), plus the support depth.
    pub fn point_visible(&self, from: [f64; 3], to: [f64; 3], object_id: u32) -> bool {
        if self.solids.is_none() {
            return self.line_of_sight_to_object([from[0], from[1]], [to[0], to[1]], object_id);
        }
        self.point_visible_except(from, to, &self.own(object_id))
    }

    /// [`point_visible`](Self::point_visible) with the boxes of `own` (an object and its
    /// support ancestors) excepted; needs object occlusion.
    pub(crate) fn point_visible_except(&self, from: [f64; 3], to: [f64; 3], own: &[u32]) -> bool {
        let Some(solids) = &self.solids else {
            return true;
        };
        let (a, b) = (Vector3::from(from), Vector3::from(to));
        let len = (b - a).norm();
        if len <= SIGHT_MARGIN_M {
            return true;
        }
        let dir = (b - a) / len;
        let ray = glam::ray(&a, &dir);
        let max_t = (len - SIGHT_MARGIN_M) as f32;
        solids
            .bvh
            .cast_ray(&ray, max_t, |leaf, best| {
                let s = &solids.solids[leaf as usize];
                if s.owner.is_some_and(|o| own.contains(&o)) {
                    return None;
                }
                s.cuboid.cast_ray(&s.pose, &ray, best, true)
            })
            .is_none()
    }

    /// The fraction of an object's 27 probe points (the 3 × 3 × 3 grid at 0 and ±0.8 of its half
    /// extents along its box axes) that are in sight from `from` ([`point_visible`](Self::point_visible)).
    ///
    /// # Returns
    /// A fraction in [0, 1]: 1 for an object in full view, about ½ for one half behind a box.
    ///
    /// # Complexity
    /// 27 ray casts, O(log n) each.
    pub fn visible_fraction(&self, from: [f64; 3], object: &Object) -> f64 {
        let points = probe_points(object);
        let own = self.own(object.id);
        let seen = points
            .iter()
            .filter(|p| self.probe_visible(from, **p, object.id, &own))
            .count();
        seen as f64 / points.len() as f64
    }

    /// Whether one probe point of `object` is in sight (`own`: its own and ancestors' boxes).
    fn probe_visible(&self, from: [f64; 3], p: [f64; 3], object_id: u32, own: &[u32]) -> bool {
        if self.solids.is_some() {
            self.point_visible_except(from, p, own)
        } else {
            self.point_visible(from, p, object_id)
        }
    }

    /// Whether at least `min_fraction` of the object's probe points are in sight from `from`:
    /// the same answer as `visible_fraction(from, object) >= min_fraction`, with the casts
    /// stopped as soon as the answer is known (about half of them for an object in full view
    /// or fully hidden at ½).
    ///
    /// # Complexity
    /// At most 27 ray casts, O(log n) each.
    pub fn sees_at_least(&self, from: [f64; 3], object: &Object, min_fraction: f64) -> bool {
        let points = probe_points(object);
        let all = points.len();
        // The fewest points in sight that make the fraction reach `min_fraction`, computed as
        // `visible_fraction` computes it (`seen as f64 / all as f64`).
        let Some(need) = (0..=all).find(|&k| k as f64 / all as f64 >= min_fraction) else {
            return false;
        };
        let own = self.own(object.id);
        let mut seen = 0usize;
        for (tried, p) in points.iter().enumerate() {
            if seen >= need {
                return true;
            }
            if seen + (all - tried) < need {
                return false;
            }
            seen += usize::from(self.probe_visible(from, *p, object.id, &own));
        }
        seen >= need
    }

    /// The object and its support ancestors.
    pub(crate) fn own(&self, object_id: u32) -> Vec<u32> {
        let mut own = vec![object_id];
        let mut cur = object_id;
        while let Some(&p) = self.parent.get(&cur) {
            if own.contains(&p) {
                break; // a cycle (validated scenes have none): stop rather than loop
            }
            own.push(p);
            cur = p;
        }
        own
    }

    /// How many occluding segments there are.
    pub fn len(&self) -> usize {
        self.blockers.len()
    }

    /// Whether nothing occludes.
    pub fn is_empty(&self) -> bool {
        self.blockers.is_empty()
    }

    /// Whether the 2D segment `from`–`to` crosses no occluder.
    ///
    /// # Complexity
    /// O(occluders).
    pub fn line_of_sight(&self, from: [f64; 2], to: [f64; 2]) -> bool {
        self.clear(from, to, |_| false)
    }

    /// Whether `from` sees the object `object_id` at `to` (its centre): like
    /// [`line_of_sight`](Self::line_of_sight), but the object's own footprint and those of its
    /// support ancestors do not block (a mug on a shelf is seen on the shelf, not through it).
    ///
    /// # Complexity
    /// O(occluders + support depth).
    pub fn line_of_sight_to_object(&self, from: [f64; 2], to: [f64; 2], object_id: u32) -> bool {
        let own = self.own(object_id);
        self.clear(from, to, |owner| own.contains(&owner))
    }

    fn clear(&self, from: [f64; 2], to: [f64; 2], exempt: impl Fn(u32) -> bool) -> bool {
        !self.blockers.iter().any(|b| {
            !b.owner.is_some_and(&exempt) && segment_intersection_t(from, to, b.a, b.b).is_some()
        })
    }
}

/// Wall boxes (centre line widened by half the thickness to each side, floor to wall height)
/// and object boxes, in ascending object-id order after the walls.
fn solids(scene: &Scene) -> Solids {
    let z0 = scene.floor_height_m;
    let z1 = z0 + scene.wall_height_m;
    let mut solids = Vec::new();
    let mut push = |center: [f64; 3], size: [f64; 3], yaw: f64, owner| {
        // parry rejects nothing here, but a degenerate box would only never be hit.
        let half = Vector3::from(size.map(|x| (x / 2.0).max(1e-6)));
        solids.push(Solid {
            cuboid: Cuboid::new(glam::vector(&half)),
            pose: glam::yaw_pose(center, yaw),
            owner,
        });
    };
    for w in &scene.walls {
        let (dx, dy) = (w.end[0] - w.start[0], w.end[1] - w.start[1]);
        let centre = [
            (w.start[0] + w.end[0]) / 2.0,
            (w.start[1] + w.end[1]) / 2.0,
            (z0 + z1) / 2.0,
        ];
        push(
            centre,
            [dx.hypot(dy), w.thickness_m, z1 - z0],
            dy.atan2(dx),
            None,
        );
    }
    let mut objects: Vec<&Object> = scene.objects.iter().collect();
    objects.sort_by_key(|o| o.id);
    for o in objects {
        push(o.center, o.size, o.yaw_rad, Some(o.id));
    }
    let aabbs: Vec<Aabb> = solids.iter().map(|s| s.cuboid.aabb(&s.pose)).collect();
    let bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &aabbs);
    Solids { solids, bvh }
}

/// An object's 27 probe points (world frame, m): the 3 × 3 × 3 grid at 0 and ±0.8 of its half
/// extents along its box axes, in a fixed order.
fn probe_points(object: &Object) -> [[f64; 3]; 27] {
    let (s, c) = object.yaw_rad.sin_cos();
    let axes = [
        Vector3::new(c, s, 0.0),
        Vector3::new(-s, c, 0.0),
        Vector3::z(),
    ];
    let half = object.size.map(|x| x / 2.0);
    let centre = Vector3::from(object.center);
    let mut out = [[0.0; 3]; 27];
    let mut i = 0;
    for fx in PROBE_FRACTIONS {
        for fy in PROBE_FRACTIONS {
            for fz in PROBE_FRACTIONS {
                let p = centre
                    + axes[0] * (fx * half[0])
                    + axes[1] * (fy * half[1])
                    + axes[2] * (fz * half[2]);
                out[i] = p.into();
                i += 1;
            }
        }
    }
    out
}
