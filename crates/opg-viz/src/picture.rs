//! What a scene picture draws ([`super::scene`]): the geometry of a world in world metres
//! (frame: right-handed, z up), independent of where the world came from. The simulator's scene
//! description converts into it (`opg_sim::world::Scene::picture`), so this crate needs
//! nothing but `opg-core`.

/// A world to draw.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ScenePicture {
    /// The scene's name (the picture's title by default).
    pub name: String,
    /// Where the scene came from (shown in the subtitle when not empty).
    pub source: String,
    /// Rooms.
    pub rooms: Vec<PictureRoom>,
    /// Wall segments.
    pub walls: Vec<PictureWall>,
    /// Doors.
    pub doors: Vec<PictureDoor>,
    /// Objects: supporters (furniture, drawn as footprints) and the objects they hold.
    pub objects: Vec<PictureObject>,
}

impl ScenePicture {
    /// The room with this id.
    pub fn room(&self, id: u32) -> Option<&PictureRoom> {
        self.rooms.iter().find(|r| r.id == id)
    }
}

/// A room: its type (the fill colour follows from it) and outline.
#[derive(Clone, Debug, PartialEq)]
pub struct PictureRoom {
    /// Id (doors name rooms by it).
    pub id: u32,
    /// Type, e.g. `kitchen`.
    pub room_type: String,
    /// Outline, counter-clockwise or not (m).
    pub polygon: Vec<[f64; 2]>,
}

/// A wall segment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PictureWall {
    /// One end (m).
    pub start: [f64; 2],
    /// The other end (m).
    pub end: [f64; 2],
    /// Thickness (m).
    pub thickness_m: f64,
}

/// A door.
#[derive(Clone, Debug, PartialEq)]
pub struct PictureDoor {
    /// Centre (m).
    pub position: [f64; 2],
    /// Opening width (m).
    pub width_m: f64,
    /// The rooms it joins, by id.
    pub rooms: Vec<u32>,
}

/// How an object rests relative to its support parent (the dot colour).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Relation {
    /// On the parent's top surface.
    On,
    /// Inside the parent.
    Inside,
    /// On the floor beside the parent.
    NextTo,
}

/// An object's support parent and relation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Support {
    /// Id of the parent object.
    pub parent: u32,
    /// How it rests there.
    pub relation: Relation,
}

/// An object in an oriented box (yaw about world z).
#[derive(Clone, Debug, PartialEq)]
pub struct PictureObject {
    /// Id (support parents name objects by it).
    pub id: u32,
    /// Category, the object's label in the picture.
    pub category: String,
    /// Box centre (m).
    pub center: [f64; 3],
    /// Box size (m).
    pub size: [f64; 3],
    /// Yaw about world z (rad).
    pub yaw_rad: f64,
    /// The support parent; `None` for furniture standing on the floor.
    pub support: Option<Support>,
}

impl PictureObject {
    /// The four floor-footprint corners `[x, y]` of the box (counter-clockwise).
    pub fn footprint(&self) -> [[f64; 2]; 4] {
        opg_core::geometry::box_footprint(
            [self.center[0], self.center[1]],
            [self.size[0], self.size[1]],
            self.yaw_rad,
        )
    }
}
