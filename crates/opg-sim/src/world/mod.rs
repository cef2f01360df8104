//! Worlds for the simulator: the scene format, procedural apartments, realistic floor plans and
//! imported houses.

pub mod generate;
pub mod procthor;
pub mod realistic;
pub mod scene;

pub use scene::{Door, Object, Relation, Room, Scene, SceneCounts, SceneError, Support, Wall};
