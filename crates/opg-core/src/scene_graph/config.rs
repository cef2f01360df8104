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
    /// L-shaped room meet at a saddle about as wide as the narrower arm. Default 0.75.
    pub merge_ratio: f64,
    /// Regions smaller than this join the neighbour they share the longest boundary with, or
    /// are dropped when they have none (m²). Default 1.0: smaller than any room (a toilet is
    /// ≈ 1.2 m²), larger than the free patches seen through a door or behind furniture.
    pub min_room_area_m2: f64,
    /// A shared boundary whose opening is narrower than this is no doorway (m). Default 0.5:
    /// the robot (0.4 m wide) cannot pass less, and leaks through unobserved wall pieces are
    /// narrower.
    pub min_door_width_m: f64,
}

impl Default for RoomConfig {
    fn default() -> Self {
        RoomConfig {
            unknown_fill_m: 0.5,
            min_seed_distance_m: 0.35,
            merge_ratio: 0.75,
            min_room_area_m2: 1.0,
            min_door_width_m: 0.5,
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
