//! Settings of the scene-graph build ([`super::build_scene_graph`]) and its errors.

use super::occupancy::{OccupancyConfig, OccupancyError};
use crate::hooks::HookError;
use serde::{Deserialize, Serialize};

/// Room segmentation (design.md §4.2: seeds from the distance field, region growing).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RoomConfig {
    /// Unknown cells within this distance of observed free cells count as free, unless the
    /// closing would grow into the unknown outside (m). Default 0.5: the floor under furniture
    /// (a bed is 1.6–2 m wide, seen from both sides) and in the camera's blind spots is unknown
    /// in a patchy way, while nothing outside the building is ever observed free.
    pub unknown_fill_m: f64,
    /// A basin whose distance-field peak is below this is never a room of its own: it joins its
    /// neighbour at its first saddle (m). Default 0.35: the narrowest room people live in (a
    /// 0.8 m wide hallway) still peaks above it; gaps behind furniture do not.
    pub min_seed_distance_m: f64,
    /// Two basins merge at a saddle of distance `s` when `s ≥ merge_ratio · min(peak_a,
    /// peak_b)`: a doorway is much narrower than both rooms it joins, while the arms of an
    /// L-shaped room meet at a saddle about as wide as the narrower arm. Default 0.85: a
    /// 2.5 m open-plan opening into a 3.2 m wide room is a ratio of 0.78 and splits (0.75
    /// merged it); the false splits this leaves (corridor bumps) are merged again by the
    /// local narrowing test below. Rooms P/R (realistic set, standard / realistic condition,
    /// other defaults): 0.75 → 0.993/0.934, 0.979/0.940; 0.8 → 0.986/0.947, 0.973/0.954;
    /// 0.85 → 0.986/0.947, 0.980/0.954; 0.9 → 0.986/0.940, 0.980/0.954; the standard set
    /// 1.000/1.000 at all four.
    pub merge_ratio: f64,
    /// Neighbouring regions merge when their widest shared boundary is no narrowing of the
    /// space around it: saddle `s ≥ local_merge_ratio · min(p_a, p_b)`, with `p_a`, `p_b` the
    /// largest distance of each region near the saddle (within the reach below); > 1 turns
    /// the ratio part off. Default 0.85: a door is a ratio of ≤ 0.7 to both rooms it joins
    /// (a 0.7–1.0 m door, mapped 0.3–0.9 m wide, between rooms ≥ 1.3 m wide), while a wide
    /// space with a bump of more than the depth below still merges. On the evaluation worlds
    /// the depth test decides: 0.85, 0.9 and 2 (off) give the same figures; 0.8 → rooms P/R
    /// 0.979/0.947 (realistic set, realistic condition) against 0.980/0.954.
    pub local_merge_ratio: f64,
    /// A narrowing shallower than this is none: the pair merges when `min(p_a, p_b) − s` is
    /// below it (m). Default 0.12: the mapped walls of a corridor wander by a cell or two
    /// (noise, drift), which makes it a chain of basins 0.05–0.1 m apart in depth, while a
    /// door is ≥ 0.2 m shallower than the rooms it joins. Rooms P/R (realistic set, standard
    /// / realistic condition): 0 → 0.924/0.960, 0.832/0.921 (corridors split in 3–4
    /// pieces); 0.1 → 0.980/0.954, 0.929/0.947; 0.12 → 0.986/0.947, 0.980/0.954; 0.14 →
    /// 0.993/0.940, 0.979/0.934; 0.15 → 1.000/0.934, 0.979/0.927 (true rooms merge).
    pub min_narrowing_depth_m: f64,
    /// The reach of the local narrowing test, as a multiple of the saddle distance. Default
    /// 3.0: an opening's rooms are compared as a whole (a 3 m opening reaches 4.5 m), a
    /// corridor bump with the corridor nearby. Rooms P/R (realistic set, realistic
    /// condition): 2 → 0.986/0.947, 3 → 0.980/0.954, 4 → 0.973/0.954.
    pub narrowing_reach: f64,
    /// The smallest reach of the local narrowing test (m). Default 1.0: a door's rooms are
    /// compared on both sides a robot length beyond it. Rooms P/R (realistic set, realistic
    /// condition): 0.5 → 0.979/0.947, 1.0 → 0.980/0.954, 1.5 → 0.973/0.954.
    pub narrowing_min_reach_m: f64,
    /// Regions smaller than this join the neighbour they share the longest boundary with, or
    /// are dropped when they have none (m²). Default 1.0: smaller than any room (a toilet is
    /// ≈ 1.2 m²), larger than the free patches seen through a door or behind furniture.
    pub min_room_area_m2: f64,
    /// A shared boundary whose opening is narrower than this is no doorway (m). Default 0.3:
    /// the mapped walls narrow a 0.7–0.75 m door to 0.3–0.5 m (depth noise, drift), and it
    /// is still the door the robot drove through; the doorway keeps its measured width.
    /// Doorway recall (realistic set, standard / realistic condition; standard set,
    /// standard / realistic condition), other defaults: 0.5 → 0.786 / 0.708; 0.952 / 0.881;
    /// 0.4 → 0.877 / 0.864; 1.000 / 0.952; 0.3 → 0.942 / 0.935; 1.000 / 1.000; 0.2 → 0.942
    /// / 0.948; 1.000 / 1.000. Leaks through unobserved wall pieces stay rarer than that:
    /// 149 doorways are predicted for 154 truth doors (realistic set, realistic condition).
    pub min_door_width_m: f64,
}

impl Default for RoomConfig {
    fn default() -> Self {
        RoomConfig {
            unknown_fill_m: 0.5,
            min_seed_distance_m: 0.35,
            merge_ratio: 0.85,
            local_merge_ratio: 0.85,
            min_narrowing_depth_m: 0.12,
            narrowing_reach: 3.0,
            narrowing_min_reach_m: 1.0,
            min_room_area_m2: 1.0,
            min_door_width_m: 0.3,
        }
    }
}

/// Supporters, regular objects and their support (paper §III-B).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObjectConfig {
    /// Objects whose box volume is at least this are supporters (m³). Default 0.15, measured
    /// on the fused boxes of the 7 evaluation scenes (axis-aligned boxes of noisy points are
    /// 1.5–3× the true volume): 2 of ~190 supporters fall below it (a sofa and a chair seen
    /// from one side) and 15 of ~330 regular objects above it (house plants, baskets,
    /// garbage cans); 0.1 gives 1 and 30, 0.2 gives 5 and 10, and a supporter taken for a
    /// regular object loses everything it carries.
    pub supporter_min_volume_m3: f64,
    /// Vertical tolerance for "on top of": the object's bottom may be this far from the
    /// supporter's top (m). Default 0.12: fused boxes come from noisy points (1 % depth noise)
    /// and thin objects (a plate) barely rise above the surface.
    pub on_tolerance_m: f64,
    /// Horizontal margin added to a supporter's footprint for "on" and "inside" (m). Default
    /// 0.08: a fused box only spans the faces the camera saw.
    pub footprint_margin_m: f64,
    /// A regular object beside a supporter within this horizontal gap is next to it (m).
    /// Default 0.35: the generated and imported worlds put floor objects up to 0.3 m away.
    pub next_to_m: f64,
    /// A second supporter whose gap is within this of the nearest one's also supports the
    /// object ("between two tables") (m). Default 0.1.
    pub between_slack_m: f64,
}

impl Default for ObjectConfig {
    fn default() -> Self {
        ObjectConfig {
            supporter_min_volume_m3: 0.15,
            on_tolerance_m: 0.12,
            footprint_margin_m: 0.08,
            next_to_m: 0.35,
            between_slack_m: 0.1,
        }
    }
}

/// Relation candidates (paper §III-B: "candidate edges between spatially adjacent objects").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RelationConfig {
    /// Two objects are a candidate pair when their boxes are at most this far apart (m).
    /// Default 0.3: touching and neighbouring objects, not across the room.
    pub candidate_gap_m: f64,
}

impl Default for RelationConfig {
    fn default() -> Self {
        RelationConfig {
            candidate_gap_m: 0.3,
        }
    }
}

/// Every setting of the scene-graph build.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct SceneGraphConfig {
    /// The occupancy grid.
    pub occupancy: OccupancyConfig,
    /// Room segmentation and doorways.
    pub rooms: RoomConfig,
    /// Supporters and regular objects.
    pub objects: ObjectConfig,
    /// Relation candidates.
    pub relations: RelationConfig,
}

/// Why a scene graph cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneGraphError {
    /// The occupancy grid could not be built.
    #[error(transparent)]
    Occupancy(#[from] OccupancyError),
    /// A setting out of range.
    #[error("scene-graph config: {field} = {value} {reason}")]
    Config {
        /// The field, as `rooms.merge_ratio`.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is wrong.
        reason: &'static str,
    },
    /// An object of the map is unusable.
    #[error("map object {index} (id {id}): {reason}")]
    Object {
        /// Its position in `MapResult::objects`.
        index: usize,
        /// Its id.
        id: u32,
        /// What is wrong.
        reason: String,
    },
    /// The room labeler or the relation labeler failed (it names itself and the room or
    /// pair); nothing was built.
    #[error(transparent)]
    Hook(#[from] HookError),
}

impl SceneGraphConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), SceneGraphError> {
        self.occupancy.validate()?;
        let bad = |field, value, reason| {
            Err(SceneGraphError::Config {
                field,
                value,
                reason,
            })
        };
        for (field, v) in [
            ("rooms.unknown_fill_m", self.rooms.unknown_fill_m),
            ("rooms.min_seed_distance_m", self.rooms.min_seed_distance_m),
            ("rooms.min_room_area_m2", self.rooms.min_room_area_m2),
            ("rooms.min_door_width_m", self.rooms.min_door_width_m),
            (
                "objects.supporter_min_volume_m3",
                self.objects.supporter_min_volume_m3,
            ),
            ("objects.on_tolerance_m", self.objects.on_tolerance_m),
            (
                "objects.footprint_margin_m",
                self.objects.footprint_margin_m,
            ),
            ("objects.next_to_m", self.objects.next_to_m),
            ("objects.between_slack_m", self.objects.between_slack_m),
            ("relations.candidate_gap_m", self.relations.candidate_gap_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, v, "must be finite and ≥ 0");
            }
        }
        let r = self.rooms.merge_ratio;
        if !(r.is_finite() && r > 0.0 && r <= 1.0) {
            return bad("rooms.merge_ratio", r, "must be in (0, 1]");
        }
        let r = self.rooms.local_merge_ratio;
        if !(r.is_finite() && r > 0.0 && r <= 2.0) {
            return bad("rooms.local_merge_ratio", r, "must be in (0, 2] (> 1: off)");
        }
        // Bounded: the local test scans a disc of this radius per room pair.
        for (field, v) in [
            ("rooms.narrowing_reach", self.rooms.narrowing_reach),
            (
                "rooms.min_narrowing_depth_m",
                self.rooms.min_narrowing_depth_m,
            ),
            (
                "rooms.narrowing_min_reach_m",
                self.rooms.narrowing_min_reach_m,
            ),
        ] {
            if !(v.is_finite() && (0.0..=10.0).contains(&v)) {
                return bad(field, v, "must be in [0, 10]");
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_unknown_fields_are_refused() {
        SceneGraphConfig::default().validate().unwrap();
        let e = serde_json::from_str::<SceneGraphConfig>(r#"{"rooms": {"merge": 1}}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("merge"), "{e}");
        let c: SceneGraphConfig =
            serde_json::from_str(r#"{"rooms": {"merge_ratio": 0.5}}"#).unwrap();
        assert_eq!(c.rooms.merge_ratio, 0.5);
        assert_eq!(c.objects, ObjectConfig::default());
        let bad = SceneGraphConfig {
            rooms: RoomConfig {
                merge_ratio: 1.5,
                ..Default::default()
            },
            ..Default::default()
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("merge_ratio")
        );
    }
}
