//! The object scene graph's data (paper §III-B: `G_O = (V_room ∪ V_obj, E_O)`), as plain
//! vectors indexed by dense ids: what the graph file stores and what the petgraph view
//! ([`super`]) is built from.

use super::grid::{GridSpec, OccupancyGrid};
use crate::{ObjectId, RoomId};
use serde::{Deserialize, Serialize};

/// A room: a region of free cells (design.md §4.2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Room {
    /// Dense id, 0.. (its position in [`SceneGraph::rooms`]).
    pub id: RoomId,
    /// The room type ("kitchen", "bedroom", …) from the room labeler in use;
    /// empty when it gave none.
    pub label: String,
    /// The labeler's score for `label` in [0, 1].
    pub label_score: f32,
    /// Centroid of the room's cells (m, world xy).
    pub centroid_xy_m: [f64; 2],
    /// Floor area (m²): cells × resolution².
    pub area_m2: f64,
}

/// A doorway: the narrow shared boundary of two rooms; one per room pair (design.md §4.2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Doorway {
    /// The two rooms, lower id first.
    pub rooms: [RoomId; 2],
    /// Centre of the shared boundary (m, world xy).
    pub center_xy_m: [f64; 2],
    /// Width of the opening (m).
    pub width_m: f64,
}

/// Whether an object carries others (paper §III-B: supporters vs regular objects, by volume).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectRole {
    /// Furniture that carries objects (table, shelf, bed, counter…).
    Supporter,
    /// Everything else.
    Regular,
}

/// How a regular object rests on a supporter.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SupportKind {
    /// On the supporter's top surface.
    On,
    /// Inside it (shelf, cabinet).
    Inside,
    /// Beside it (on the floor, or between two supporters).
    NextTo,
    /// No supporter was close: attached to the nearest one in the room (an orphan).
    Nearest,
}

/// One object node `{p_i, f_i, c_i, d_i}` (paper §III-B) with its place in the hierarchy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneObject {
    /// Dense id, equal to the fused object's id.
    pub id: ObjectId,
    /// Label (fused vote or caption hook).
    pub label: String,
    /// Caption.
    pub caption: String,
    /// `p_i`: centroid (m, world).
    pub centroid: [f64; 3],
    /// Axis-aligned box minimum corner (m, world).
    pub bbox_min: [f64; 3],
    /// Axis-aligned box maximum corner (m, world).
    pub bbox_max: [f64; 3],
    /// `d_i`: box volume (m³).
    pub volume_m3: f64,
    /// `f_i`: fused feature, L2-normalised, of the graph's dimension.
    pub feature: Vec<f32>,
    /// Points fused (Σ n(S_i)).
    pub point_count: u64,
    /// Detections fused.
    pub detection_count: u32,
    /// Supporter or regular.
    pub role: ObjectRole,
    /// The room containing it; `None` when it lies in no room's cells.
    pub room: Option<RoomId>,
    /// For a regular object, its supporters (one or several: between two tables), nearest
    /// first; empty for supporters and for regular objects attached to the room only.
    pub supporters: Vec<(ObjectId, SupportKind)>,
}

/// A relation label (paper §III-B, design.md §4.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RelationLabel {
    /// Subject on top of object.
    OnTopOf,
    /// Subject inside object.
    Inside,
    /// Subject under object.
    Under,
    /// Subject next to object.
    NextTo,
}

impl RelationLabel {
    /// The English phrase ("on top of", "inside", "under", "next to").
    pub fn phrase(self) -> &'static str {
        match self {
            RelationLabel::OnTopOf => "on top of",
            RelationLabel::Inside => "inside",
            RelationLabel::Under => "under",
            RelationLabel::NextTo => "next to",
        }
    }
}

/// A labelled relation edge between two objects: "`subject` is `label` `object`".
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Relation {
    /// The object the phrase is about.
    pub subject: ObjectId,
    /// The reference object.
    pub object: ObjectId,
    /// The label.
    pub label: RelationLabel,
    /// The labeler's confidence in [0, 1].
    pub confidence: f32,
}

/// The object scene graph's data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneGraph {
    /// The occupancy grid it was built on (world xy).
    pub grid: OccupancyGrid,
    /// Per grid cell (row-major, as `grid.cells`), the room it belongs to.
    pub room_of_cell: Vec<Option<RoomId>>,
    /// Rooms, ids dense from 0.
    pub rooms: Vec<Room>,
    /// Doorways (room–room `door` edges), sorted by their room pair.
    pub doorways: Vec<Doorway>,
    /// Objects, ids dense from 0 (the fused objects' ids).
    pub objects: Vec<SceneObject>,
    /// Relations, sorted by (subject, object, label).
    pub relations: Vec<Relation>,
    /// The feature dimension of every object feature.
    pub feature_dim: u32,
}

impl SceneGraph {
    /// The grid's placement.
    pub fn spec(&self) -> &GridSpec {
        &self.grid.spec
    }

    /// The room containing world point `(x, y)`, if any.
    pub fn room_at_m(&self, x_m: f64, y_m: f64) -> Option<RoomId> {
        let (ix, iy) = self.grid.spec.cell_of(x_m, y_m)?;
        self.room_of_cell
            .get(self.grid.spec.index(ix, iy))
            .copied()
            .flatten()
    }
}
