//! The scene description `*.scene.json` (format: `docs/scene-format.md`): a world for the
//! simulator with rooms, walls, doors and objects in oriented boxes. Loading validates the whole
//! file and names the field that is wrong.

use opg_core::geometry::{point_in_polygon, point_polygon_boundary_distance, polygon_signed_area};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The value of the `format` field.
pub const SCENE_FORMAT: &str = "opg.scene";
/// The version this build writes and reads.
pub const SCENE_VERSION: u32 = 1;
/// Largest scene file read (bytes): a bound on allocation for untrusted input.
pub const MAX_SCENE_BYTES: u64 = 256 * 1024 * 1024;
/// Tolerance (m) for an object centre or door near a room's boundary.
pub const BOUNDARY_TOLERANCE_M: f64 = 0.10;

/// A world: rooms, walls, doors and objects, in the world frame (z up, metres, radians).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Always [`SCENE_FORMAT`].
    pub format: String,
    /// The format version; this build reads [`SCENE_VERSION`].
    pub version: u32,
    /// A short name (file stem, house id).
    pub name: String,
    /// Where the world came from (`generated seed=3 rooms=6`, `procthor procthor_746.json`).
    pub source: String,
    /// Height of the floor (world z, m).
    pub floor_height_m: f64,
    /// Height of every wall above the floor (m).
    pub wall_height_m: f64,
    /// Rooms, ids dense from 0 in file order is usual but not required.
    pub rooms: Vec<Room>,
    /// Solid wall segments; door openings are gaps between segments.
    pub walls: Vec<Wall>,
    /// Doors between two rooms.
    pub doors: Vec<Door>,
    /// Furniture (supporters) and the objects on, inside or next to them.
    pub objects: Vec<Object>,
}

/// A room: a simple polygon in the xy-plane and its type.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Room {
    /// Unique among rooms.
    pub id: u32,
    /// Room type, lower case (`kitchen`, `living room`, …).
    #[serde(rename = "type")]
    pub room_type: String,
    /// Corners `[x, y]` (m) in order, either orientation, not closed (first ≠ last).
    pub polygon: Vec<[f64; 2]>,
}

/// A straight wall of some thickness, from floor to `wall_height_m`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wall {
    /// Unique among walls.
    pub id: u32,
    /// One end of the centre line `[x, y]` (m).
    pub start: [f64; 2],
    /// The other end `[x, y]` (m).
    pub end: [f64; 2],
    /// Thickness (m), > 0.
    pub thickness_m: f64,
}

/// A door (an opening you can drive through) joining two rooms.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Door {
    /// Unique among doors.
    pub id: u32,
    /// Centre of the opening `[x, y]` (m).
    pub position: [f64; 2],
    /// Clear width of the opening (m), > 0.
    pub width_m: f64,
    /// The two rooms it joins (distinct ids of existing rooms).
    pub rooms: Vec<u32>,
}

/// How an object rests relative to its support parent.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Relation {
    /// On the parent's top surface.
    On,
    /// Inside the parent (shelf, cabinet, fridge).
    Inside,
    /// On the floor beside the parent.
    NextTo,
}

impl Relation {
    /// The word used in files and captions.
    pub fn as_str(self) -> &'static str {
        match self {
            Relation::On => "on",
            Relation::Inside => "inside",
            Relation::NextTo => "next_to",
        }
    }
}

/// The support parent of an object and how it rests on it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Support {
    /// Id of the parent object.
    pub parent: u32,
    /// The relation to the parent.
    pub relation: Relation,
}

/// An object in an oriented box (yaw about world z only).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Object {
    /// Unique among objects.
    pub id: u32,
    /// Category, lower case, as in the text-embedding table (`mug`, `dining table`).
    pub category: String,
    /// Free text with attributes (`a red ceramic mug`).
    pub caption: String,
    /// Box centre `[x, y, z]` in the world frame (m).
    pub center: [f64; 3],
    /// Full box size `[x, y, z]` in the object frame (m), each > 0.
    pub size: [f64; 3],
    /// Rotation about world z (rad).
    pub yaw_rad: f64,
    /// The room it stands in.
    pub room: u32,
    /// Its support parent; `null` for objects standing on the floor (supporters).
    pub support: Option<Support>,
}

impl Object {
    /// The four floor-footprint corners `[x, y]` of the box (counter-clockwise).
    pub fn footprint(&self) -> [[f64; 2]; 4] {
        opg_core::geometry::box_footprint(
            [self.center[0], self.center[1]],
            [self.size[0], self.size[1]],
            self.yaw_rad,
        )
    }

    /// Box volume (m³).
    pub fn volume_m3(&self) -> f64 {
        self.size[0] * self.size[1] * self.size[2]
    }

    /// Height of the top face (world z, m).
    pub fn top_z(&self) -> f64 {
        self.center[2] + self.size[2] / 2.0
    }
}

/// Why a scene was rejected.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not a scene document: bad JSON, a missing or unknown field, a wrong type.
    #[error("{path}: field `{field}`: {message}")]
    Parse {
        /// The file.
        path: String,
        /// Where in the document, as `objects[3].center`.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// The document parsed but breaks a rule of the format.
    #[error("{path}: field `{field}`: {message}")]
    Invalid {
        /// The file (or `<memory>`).
        path: String,
        /// Where in the document, as `doors[2].rooms`.
        field: String,
        /// What is wrong and how to fix it.
        message: String,
    },
}

impl SceneError {
    /// The field the error names (`objects[3].center`), if any.
    pub fn field(&self) -> Option<&str> {
        match self {
            SceneError::Io { .. } => None,
            SceneError::Parse { field, .. } | SceneError::Invalid { field, .. } => Some(field),
        }
    }
}

fn invalid(field: impl Into<String>, message: impl Into<String>) -> SceneError {
    SceneError::Invalid {
        path: "<memory>".into(),
        field: field.into(),
        message: message.into(),
    }
}

impl Scene {
    /// An empty scene of this version, to be filled by a generator or importer.
    pub fn new(name: impl Into<String>, source: impl Into<String>) -> Self {
        Scene {
            format: SCENE_FORMAT.into(),
            version: SCENE_VERSION,
            name: name.into(),
            source: source.into(),
            floor_height_m: 0.0,
            wall_height_m: 2.5,
            rooms: Vec::new(),
            walls: Vec::new(),
            doors: Vec::new(),
            objects: Vec::new(),
        }
    }

    /// Reads and validates a scene file.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let name = path.display().to_string();
        let io = |source| SceneError::Io {
            path: name.clone(),
            source,
        };
        let meta = std::fs::metadata(path).map_err(io)?;
        if meta.len() > MAX_SCENE_BYTES {
            return Err(SceneError::Parse {
                path: name,
                field: "(file)".into(),
                message: format!(
                    "{} bytes is over the {MAX_SCENE_BYTES}-byte limit",
                    meta.len()
                ),
            });
        }
        let bytes = std::fs::read(path).map_err(io)?;
        Scene::from_json(&bytes).map_err(|e| e.with_path(&name))
    }

    /// Parses and validates a scene document.
    pub fn from_json(bytes: &[u8]) -> Result<Scene, SceneError> {
        // Check the header first so that a future version says so instead of failing on a field
        // this build does not know.
        #[derive(Deserialize)]
        struct Header {
            format: Option<serde_json::Value>,
            version: Option<serde_json::Value>,
        }
        if let Ok(h) = serde_json::from_slice::<Header>(bytes) {
            match h.format.as_ref().and_then(|v| v.as_str()) {
                Some(SCENE_FORMAT) | None => {}
                Some(other) => {
                    return Err(invalid(
                        "format",
                        format!("is {other:?}; a scene file says {SCENE_FORMAT:?}"),
                    ));
                }
            }
            if let Some(v) = h.version.as_ref().and_then(|v| v.as_u64())
                && v != u64::from(SCENE_VERSION)
            {
                return Err(invalid(
                    "version",
                    format!("unknown version {v}; this build reads version {SCENE_VERSION}"),
                ));
            }
        }
        let de = &mut serde_json::Deserializer::from_slice(bytes);
        let scene: Scene = serde_path_to_error::deserialize(de).map_err(|e| SceneError::Parse {
            path: "<memory>".into(),
            field: e.path().to_string(),
            message: e.inner().to_string(),
        })?;
        scene.validate()?;
        Ok(scene)
    }

    /// The document as JSON with a final newline (deterministic): header fields one per line,
    /// then one line per room, wall, door and object, so that files diff well.
    pub fn to_json(&self) -> Vec<u8> {
        fn line<T: Serialize>(v: &T) -> String {
            serde_json::to_string(v).expect("scene values always serialise")
        }
        fn list<T: Serialize>(out: &mut String, key: &str, items: &[T], last: bool) {
            out.push_str(&format!("  {}: [", line(&key)));
            for (i, it) in items.iter().enumerate() {
                out.push_str(if i == 0 { "\n    " } else { ",\n    " });
                out.push_str(&line(it));
            }
            out.push_str(if items.is_empty() { "]" } else { "\n  ]" });
            out.push_str(if last { "\n" } else { ",\n" });
        }
        let mut out = String::from("{\n");
        out.push_str(&format!("  \"format\": {},\n", line(&self.format)));
        out.push_str(&format!("  \"version\": {},\n", self.version));
        out.push_str(&format!("  \"name\": {},\n", line(&self.name)));
        out.push_str(&format!("  \"source\": {},\n", line(&self.source)));
        out.push_str(&format!(
            "  \"floor_height_m\": {},\n",
            line(&self.floor_height_m)
        ));
        out.push_str(&format!(
            "  \"wall_height_m\": {},\n",
            line(&self.wall_height_m)
        ));
        list(&mut out, "rooms", &self.rooms, false);
        list(&mut out, "walls", &self.walls, false);
        list(&mut out, "doors", &self.doors, false);
        list(&mut out, "objects", &self.objects, true);
        out.push_str("}\n");
        out.into_bytes()
    }

    /// Validates, then writes the file atomically.
    pub fn save(&self, path: &Path) -> Result<(), SceneError> {
        let name = path.display().to_string();
        self.validate().map_err(|e| e.with_path(&name))?;
        opg_core::atomic::write_atomic(path, &self.to_json())
            .map_err(|source| SceneError::Io { path: name, source })
    }

    /// Checks every rule of the format; the error names the first field that breaks one.
    pub fn validate(&self) -> Result<(), SceneError> {
        if self.format != SCENE_FORMAT {
            return Err(invalid("format", format!("must be {SCENE_FORMAT:?}")));
        }
        if self.version != SCENE_VERSION {
            return Err(invalid(
                "version",
                format!(
                    "unknown version {}; this build reads {SCENE_VERSION}",
                    self.version
                ),
            ));
        }
        finite("floor_height_m", &[self.floor_height_m])?;
        finite("wall_height_m", &[self.wall_height_m])?;
        if self.wall_height_m <= 0.0 {
            return Err(invalid("wall_height_m", "must be > 0"));
        }

        let mut room_index = BTreeMap::new();
        for (i, r) in self.rooms.iter().enumerate() {
            let f = format!("rooms[{i}]");
            if let Some(j) = room_index.insert(r.id, i) {
                return Err(invalid(
                    format!("{f}.id"),
                    format!("duplicate room id {} (also rooms[{j}])", r.id),
                ));
            }
            if r.room_type.trim().is_empty() {
                return Err(invalid(format!("{f}.type"), "is empty"));
            }
            if r.polygon.len() < 3 {
                return Err(invalid(
                    format!("{f}.polygon"),
                    format!("has {} corners; a room needs at least 3", r.polygon.len()),
                ));
            }
            for (k, p) in r.polygon.iter().enumerate() {
                finite(&format!("{f}.polygon[{k}]"), p)?;
            }
            if polygon_signed_area(&r.polygon).abs() < 1e-3 {
                return Err(invalid(format!("{f}.polygon"), "has no area"));
            }
        }
        if self.rooms.is_empty() {
            return Err(invalid(
                "rooms",
                "is empty; a scene needs at least one room",
            ));
        }

        let mut wall_ids = BTreeMap::new();
        for (i, w) in self.walls.iter().enumerate() {
            let f = format!("walls[{i}]");
            if let Some(j) = wall_ids.insert(w.id, i) {
                return Err(invalid(
                    format!("{f}.id"),
                    format!("duplicate wall id {} (also walls[{j}])", w.id),
                ));
            }
            finite(&format!("{f}.start"), &w.start)?;
            finite(&format!("{f}.end"), &w.end)?;
            finite(&format!("{f}.thickness_m"), &[w.thickness_m])?;
            if w.thickness_m <= 0.0 {
                return Err(invalid(format!("{f}.thickness_m"), "must be > 0"));
            }
            if w.start == w.end {
                return Err(invalid(f, "has zero length (start = end)"));
            }
        }

        let mut door_ids = BTreeMap::new();
        for (i, d) in self.doors.iter().enumerate() {
            let f = format!("doors[{i}]");
            if let Some(j) = door_ids.insert(d.id, i) {
                return Err(invalid(
                    format!("{f}.id"),
                    format!("duplicate door id {} (also doors[{j}])", d.id),
                ));
            }
            finite(&format!("{f}.position"), &d.position)?;
            finite(&format!("{f}.width_m"), &[d.width_m])?;
            if d.width_m <= 0.0 {
                return Err(invalid(format!("{f}.width_m"), "must be > 0"));
            }
            match d.rooms.as_slice() {
                [] => {
                    return Err(invalid(
                        format!("{f}.rooms"),
                        format!("door {} joins no rooms; give the two rooms it joins", d.id),
                    ));
                }
                [_] => {
                    return Err(invalid(
                        format!("{f}.rooms"),
                        format!("door {} joins one room; a door joins two", d.id),
                    ));
                }
                [a, b] if a == b => {
                    return Err(invalid(
                        format!("{f}.rooms"),
                        format!("door {} joins room {a} to itself", d.id),
                    ));
                }
                [_, _] => {}
                more => {
                    return Err(invalid(
                        format!("{f}.rooms"),
                        format!("door {} lists {} rooms; a door joins two", d.id, more.len()),
                    ));
                }
            }
            for (k, rid) in d.rooms.iter().enumerate() {
                let Some(&ri) = room_index.get(rid) else {
                    return Err(invalid(
                        format!("{f}.rooms[{k}]"),
                        format!("no room has id {rid}"),
                    ));
                };
                let poly = &self.rooms[ri].polygon;
                let reach = d.width_m.max(0.5);
                if !point_in_polygon(d.position, poly)
                    && point_polygon_boundary_distance(d.position, poly) > reach
                {
                    return Err(invalid(
                        format!("{f}.position"),
                        format!(
                            "door {} is not on the boundary of room {rid} (more than {reach} m away)",
                            d.id
                        ),
                    ));
                }
            }
        }

        let mut object_index = BTreeMap::new();
        for (i, o) in self.objects.iter().enumerate() {
            let f = format!("objects[{i}]");
            if let Some(j) = object_index.insert(o.id, i) {
                return Err(invalid(
                    format!("{f}.id"),
                    format!("duplicate object id {} (also objects[{j}])", o.id),
                ));
            }
            if o.category.trim().is_empty() {
                return Err(invalid(format!("{f}.category"), "is empty"));
            }
            finite(&format!("{f}.center"), &o.center)?;
            finite(&format!("{f}.size"), &o.size)?;
            finite(&format!("{f}.yaw_rad"), &[o.yaw_rad])?;
            if o.size.iter().any(|s| *s <= 0.0) {
                return Err(invalid(format!("{f}.size"), "every side must be > 0"));
            }
            let Some(&ri) = room_index.get(&o.room) else {
                return Err(invalid(
                    format!("{f}.room"),
                    format!("no room has id {}", o.room),
                ));
            };
            let xy = [o.center[0], o.center[1]];
            let near = |poly: &[[f64; 2]]| {
                point_in_polygon(xy, poly)
                    || point_polygon_boundary_distance(xy, poly) <= BOUNDARY_TOLERANCE_M
            };
            if !self.rooms.iter().any(|r| near(&r.polygon)) {
                return Err(invalid(
                    format!("{f}.center"),
                    format!(
                        "object {} ({}) at ({:.2}, {:.2}) is outside every room",
                        o.id, o.category, xy[0], xy[1]
                    ),
                ));
            }
            if !near(&self.rooms[ri].polygon) {
                return Err(invalid(
                    format!("{f}.room"),
                    format!(
                        "object {} ({}) is not inside room {}",
                        o.id, o.category, o.room
                    ),
                ));
            }
        }
        for (i, o) in self.objects.iter().enumerate() {
            let Some(s) = o.support else { continue };
            let f = format!("objects[{i}].support.parent");
            if s.parent == o.id {
                return Err(invalid(f, format!("object {} supports itself", o.id)));
            }
            if !object_index.contains_key(&s.parent) {
                return Err(invalid(f, format!("no object has id {}", s.parent)));
            }
            // Follow the chain of parents: it must end on the floor (no cycle).
            let mut cur = s.parent;
            for _ in 0..=self.objects.len() {
                match self.objects[object_index[&cur]].support {
                    Some(p) if p.parent == o.id => {
                        return Err(invalid(f, format!("object {} is in a support cycle", o.id)));
                    }
                    Some(p) => cur = p.parent,
                    None => break,
                }
            }
        }
        Ok(())
    }

    /// The object with this id.
    pub fn object(&self, id: u32) -> Option<&Object> {
        self.objects.iter().find(|o| o.id == id)
    }

    /// The room with this id.
    pub fn room(&self, id: u32) -> Option<&Room> {
        self.rooms.iter().find(|r| r.id == id)
    }

    /// The room whose polygon contains the point, if any (first in file order).
    pub fn room_at(&self, xy: [f64; 2]) -> Option<&Room> {
        self.rooms.iter().find(|r| point_in_polygon(xy, &r.polygon))
    }

    /// Axis-aligned bounds of all rooms `[min_x, min_y, max_x, max_y]` (m).
    pub fn bounds(&self) -> [f64; 4] {
        let mut b = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for p in self.rooms.iter().flat_map(|r| &r.polygon) {
            b = [
                b[0].min(p[0]),
                b[1].min(p[1]),
                b[2].max(p[0]),
                b[3].max(p[1]),
            ];
        }
        b
    }
}

impl SceneError {
    /// The same error, naming `file` instead of the path it had.
    pub(crate) fn with_path(self, file: &str) -> SceneError {
        match self {
            SceneError::Parse { field, message, .. } => SceneError::Parse {
                path: file.into(),
                field,
                message,
            },
            SceneError::Invalid { field, message, .. } => SceneError::Invalid {
                path: file.into(),
                field,
                message,
            },
            io => io,
        }
    }
}

fn finite(field: &str, values: &[f64]) -> Result<(), SceneError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(k) if values.len() > 1 => Err(invalid(
            format!("{field}[{k}]"),
            format!("is {} (must be finite)", values[k]),
        )),
        Some(k) => Err(invalid(field, format!("is {} (must be finite)", values[k]))),
    }
}

/// What `opg world generate` and `opg world import-procthor` report about a scene.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct SceneCounts {
    /// The scene's name.
    pub name: String,
    /// Rooms.
    pub rooms: usize,
    /// Wall segments.
    pub walls: usize,
    /// Doors.
    pub doors: usize,
    /// Objects.
    pub objects: usize,
    /// Objects without a support parent (furniture).
    pub supporters: usize,
    /// Objects with one.
    pub regular_objects: usize,
    /// Distinct categories.
    pub categories: usize,
}

impl SceneCounts {
    /// One line: the counts and where the scene was written.
    pub fn to_text(&self, written_to: &std::path::Path) -> String {
        format!(
            "{}: {} rooms, {} doors, {} walls, {} objects ({} supporters, {} regular, {} categories) → {}",
            self.name,
            self.rooms,
            self.doors,
            self.walls,
            self.objects,
            self.supporters,
            self.regular_objects,
            self.categories,
            written_to.display()
        )
    }
}

impl From<Relation> for opg_viz::Relation {
    fn from(r: Relation) -> Self {
        match r {
            Relation::On => opg_viz::Relation::On,
            Relation::Inside => opg_viz::Relation::Inside,
            Relation::NextTo => opg_viz::Relation::NextTo,
        }
    }
}

impl Scene {
    /// How many rooms, walls, doors and objects (by role and category) the scene has.
    pub fn counts(&self) -> SceneCounts {
        let supporters = self.objects.iter().filter(|o| o.support.is_none()).count();
        let categories: std::collections::BTreeSet<&str> =
            self.objects.iter().map(|o| o.category.as_str()).collect();
        SceneCounts {
            name: self.name.clone(),
            rooms: self.rooms.len(),
            walls: self.walls.len(),
            doors: self.doors.len(),
            objects: self.objects.len(),
            supporters,
            regular_objects: self.objects.len() - supporters,
            categories: categories.len(),
        }
    }

    /// What `opg world show` draws of this scene ([`opg_viz::scene_svg`]).
    pub fn picture(&self) -> opg_viz::ScenePicture {
        opg_viz::ScenePicture {
            name: self.name.clone(),
            source: self.source.clone(),
            rooms: (self.rooms.iter())
                .map(|r| opg_viz::PictureRoom {
                    id: r.id,
                    room_type: r.room_type.clone(),
                    polygon: r.polygon.clone(),
                })
                .collect(),
            walls: (self.walls.iter())
                .map(|w| opg_viz::PictureWall {
                    start: w.start,
                    end: w.end,
                    thickness_m: w.thickness_m,
                })
                .collect(),
            doors: (self.doors.iter())
                .map(|d| opg_viz::PictureDoor {
                    position: d.position,
                    width_m: d.width_m,
                    rooms: d.rooms.clone(),
                })
                .collect(),
            objects: (self.objects.iter())
                .map(|o| opg_viz::PictureObject {
                    id: o.id,
                    category: o.category.clone(),
                    center: o.center,
                    size: o.size,
                    yaw_rad: o.yaw_rad,
                    support: o.support.map(|s| opg_viz::Support {
                        parent: s.parent,
                        relation: s.relation.into(),
                    }),
                })
                .collect(),
        }
    }
}
