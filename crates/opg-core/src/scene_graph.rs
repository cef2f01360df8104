//! The object scene graph (paper §III-B, design.md §4.2): the occupancy grid and its distance
//! field, rooms and doorways, supporters and regular objects, and their relations.
//!
//! - [`grid`] — the 2D occupancy grid and the exact Euclidean distance field.
//! - [`occupancy`] — building the grid from structure points and the trajectory.
//! - [`types`] — the graph's data: rooms, doorways, objects with their supporters, relations.

pub mod grid;
pub mod occupancy;
pub mod types;

pub use grid::{Cell, DistanceField, GridSpec, OccupancyGrid, squared_edt};
pub use occupancy::{OccupancyConfig, OccupancyError, build_occupancy, estimate_floor_z};
pub use types::{
    Doorway, ObjectRole, Relation, RelationLabel, Room, SceneGraph, SceneObject, SupportKind,
};
