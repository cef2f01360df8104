//! Line of sight in the floor plan (`docs/evaluation.md`: "occlusion: walls always; large
//! supporters optionally"). A sight line is the 2D segment between two points; it is blocked
//! when it properly crosses an occluding segment: a wall's centre line (a wall's thickness
//! cannot matter — a line through a wall crosses its centre line), or an edge of a tall
//! supporter's footprint. Door openings are gaps between wall segments, so lines pass them.

use super::{SensorError, check_range};
use crate::world::Scene;
use opg_core::geometry::segment_intersection_t;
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
}

impl Default for OcclusionConfig {
    fn default() -> Self {
        Self {
            occlude_by_supporters: false,
            supporter_min_height_m: 1.2,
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
        )
    }
}

/// One occluding 2D segment and the object it belongs to (`None` for a wall).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Blocker {
    a: [f64; 2],
    b: [f64; 2],
    owner: Option<u32>,
}

/// The occluding segments of a scene, built once per scene.
#[derive(Clone, Debug)]
pub struct Occluders {
    blockers: Vec<Blocker>,
    /// Object id → support parent id, to let a sight line to an object pass its own supporters.
    parent: BTreeMap<u32, u32>,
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
        Self { blockers, parent }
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
        let mut own = vec![object_id];
        let mut cur = object_id;
        while let Some(&p) = self.parent.get(&cur) {
            if own.contains(&p) {
                break; // a cycle (validated scenes have none): stop rather than loop
            }
            own.push(p);
            cur = p;
        }
        self.clear(from, to, |owner| own.contains(&owner))
    }

    fn clear(&self, from: [f64; 2], to: [f64; 2], exempt: impl Fn(u32) -> bool) -> bool {
        !self.blockers.iter().any(|b| {
            !b.owner.is_some_and(&exempt) && segment_intersection_t(from, to, b.a, b.b).is_some()
        })
    }
}
