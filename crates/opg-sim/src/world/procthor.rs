//! Import of ProcTHOR houses (AI2-THOR's procedural house JSON, schemas `1.0.0` and `0.0.1`) into
//! the scene format ([`Scene`]).
//!
//! # Frames
//!
//! ProcTHOR / Unity is left-handed with y up and the floor at y = 0; our world frame is
//! right-handed with z up (`design.md` §3). A point maps as
//! `(x, y, z) = (x_u, z_u, y_u)`: swapping two axes flips handedness, so the result is
//! right-handed, and Unity's up axis becomes our z.
//!
//! **Yaw.** Unity's `rotation.y = θ` (degrees) is a rotation about its up axis; a Unity rotation
//! matrix about y applied to an object-local vector `(u_x, u_z)` on the floor gives
//! `x_u = cos θ·u_x + sin θ·u_z`, `z_u = −sin θ·u_x + cos θ·u_z` (so +z, Unity's "forward",
//! turns towards +x for θ = 90°: clockwise seen from above, as in Unity's editor). With the
//! object's local axes mapped the same way as the world's (local x_u → our x, local z_u → our y,
//! which is why an asset's size `[bb.x, bb.y, bb.z]` becomes `[bb.x, bb.z, bb.y]`), our world
//! coordinates are `x = cos θ·a + sin θ·b`, `y = −sin θ·a + cos θ·b` for the local `(a, b)`:
//! that is a counter-clockwise rotation by `−θ`. Hence **`yaw_rad = −θ·π/180`** (wrapped to
//! (−π, π]). The tests check it on the five bundled houses: all 48 paintings have their back,
//! the asset's local −z (our local −y), on a wall, and so do 67 of the 92 floor objects that
//! stand against a wall (tables and plants have no back); with `+θ` the 90°/270° paintings would
//! face the wall and only 34 of the 92 would have their back to it.
//!
//! Objects tilted about x or z (a baseball bat lying on the floor) keep the yaw of `rotation.y`;
//! their box is the tightest box aligned with that yaw around the asset box turned by the tilt
//! (Unity's Euler order applies z, then x, then y).
//!
//! # Mapping
//!
//! - **Rooms**: ids dense from 0 in file order (`rooms[i]` → room `i`); the ProcTHOR id
//!   (`room|4`) is not kept — the order of [`Scene::rooms`] is the order of the house's `rooms`.
//!   `roomType` CamelCase becomes lower-case words (`LivingRoom` → `living room`).
//! - **Walls**: each wall polygon's bottom edge (its first two floor-level corners in polygon
//!   order: `polygon[0]` → `polygon[1]` for room walls, the ends Unity builds the wall from;
//!   exterior walls list their top edge first) is one boundary segment. A boundary appears once per room and once
//!   more as `wall|exterior|…`; copies that match within [`WALL_MATCH_TOLERANCE_M`] either way
//!   round are one boundary. Walls get the thickness [`DEFAULT_WALL_THICKNESS_M`] (ProcTHOR
//!   walls are zero-thickness planes) centred on the boundary, and the height of the tallest wall.
//! - **Doors** between two rooms cut a gap in every wall segment on their line: the opening is
//!   `holePolygon` (1.0.0) or `boundingBox` (0.0.1) `min.x..max.x`, measured along `wall0` from
//!   its `polygon[0]` (Unity's `createAndJoinWall`). Scene door = gap centre, width = gap length.
//!   The front door (`room0 == room1`, or a `wall|exterior|…` wall) is not a scene door — our
//!   doors join two rooms — so its wall stays closed; it is listed in
//!   [`ImportReport::exterior_doors`]. Windows leave the wall solid.
//! - **Open boundaries** (`empty: true` on every copy) get no wall; where two rooms share one, a
//!   door as wide as the boundary joins them (houses `procthor_143`, `procthor_train_1` and
//!   `train_4` have such open-plan boundaries).
//! - **Objects**: `objects[]` and their nested `children[]`, depth first in file order; ids dense
//!   in that order over the objects kept. Category from the asset's `objectType`
//!   ([`category_for_object_type`]); size from the asset database; centre = `position` (the
//!   bounding-box centre) mapped to our frame. Room: the room polygon containing the centre
//!   (first in file order), else the nearest room within the scene format's
//!   [`BOUNDARY_TOLERANCE_M`] (a wider reach would produce scenes that fail validation), else the
//!   object and its children are skipped and listed in [`ImportReport::skipped_objects`].
//!   Caption `a <colour> <category>` where the house gives the object a tint (`color`, both
//!   schemas) or a material colour (1.0.0 `{name, color}`), named by [`colour_word`]; otherwise
//!   `a <category>` (`an` before a vowel). Paintings and wall-mounted televisions are kept:
//!   they are things one can look for, in a room, with a box. Doors and windows are not objects
//!   in ProcTHOR.
//! - **Support**: top-level objects have none; a child's parent is the object it is nested in,
//!   with the relation from [`relation_to_parent`].

use crate::world::scene::{BOUNDARY_TOLERANCE_M, Door, Object, Relation, Room, Scene, SceneError};
use crate::world::scene::{Support, Wall};
use opg_core::geometry::{point_in_polygon, point_polygon_boundary_distance, wrap_angle};
use serde::Deserialize;
use std::collections::{BTreeMap, BTreeSet};
use std::sync::OnceLock;

/// Thickness given to every imported wall (m): ProcTHOR walls are zero-thickness planes, and
/// 0.1 m is a common interior partition.
pub const DEFAULT_WALL_THICKNESS_M: f64 = 0.1;
/// Two wall copies are the same boundary when their ends match within this distance (m).
pub const WALL_MATCH_TOLERANCE_M: f64 = 0.01;
/// Wall pieces shorter than this (m) that a door cut leaves are dropped.
pub const MIN_WALL_PIECE_M: f64 = 0.01;
/// A child is `on` its parent when its bottom is at least the parent's top minus this (m).
pub const ON_TOLERANCE_M: f64 = 0.03;
/// A child is `inside` (or on the seat of) its parent when its box lies within the parent box
/// grown by this on every side (m).
pub const INSIDE_TOLERANCE_M: f64 = 0.05;
/// Largest house document read (bytes): a bound on allocation for untrusted input.
pub const MAX_HOUSE_BYTES: usize = 64 * 1024 * 1024;
/// House schemas this importer understands (`metadata.schema`).
pub const SUPPORTED_SCHEMAS: [&str; 2] = ["1.0.0", "0.0.1"];
/// Wall height used when a house has no walls (m).
const FALLBACK_WALL_HEIGHT_M: f64 = 2.5;

/// The raw bundled asset database (`crates/opg-sim/data/procthor/asset-database.json`, Apache-2.0, see the
/// NOTICE there).
pub const BUNDLED_ASSETS_JSON: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/data/procthor/asset-database.json"
));

/// Why a house could not be imported.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// The house document is not JSON of the expected shape.
    #[error("house JSON: field `{field}`: {message}")]
    HouseJson {
        /// Where in the document (`objects[3].position.x`).
        field: String,
        /// What is wrong.
        message: String,
    },
    /// The asset database is not JSON of the expected shape.
    #[error("asset database: field `{field}`: {message}")]
    AssetJson {
        /// Where in the document (`Apple[2].boundingBox`).
        field: String,
        /// What is wrong.
        message: String,
    },
    /// An asset of the database has an unusable entry.
    #[error("asset database: asset {asset_id:?}: {message}")]
    InvalidAsset {
        /// The asset.
        asset_id: String,
        /// What is wrong.
        message: String,
    },
    /// The bundled asset database failed to load (a build defect).
    #[error("bundled asset database: {0}")]
    BundledAssets(String),
    /// The house is larger than [`MAX_HOUSE_BYTES`].
    #[error("house JSON: {bytes} bytes is over the {MAX_HOUSE_BYTES}-byte limit")]
    TooLarge {
        /// Size of the document.
        bytes: usize,
    },
    /// `metadata.schema` is missing or not one of [`SUPPORTED_SCHEMAS`].
    #[error(
        "house JSON: field `metadata.schema`: {}; this importer reads schemas {SUPPORTED_SCHEMAS:?}",
        match found { Some(s) => format!("unknown schema {s:?}"), None => "is missing".to_string() }
    )]
    UnknownSchema {
        /// The schema the file names, if any.
        found: Option<String>,
    },
    /// The house has no rooms.
    #[error("house JSON: field `rooms`: is empty; a house needs at least one room")]
    NoRooms,
    /// An object uses an asset the database does not list.
    #[error(
        "house JSON: field `{field}`: object {object:?} uses asset {asset_id:?}, which the asset \
         database does not list (pass a newer database with --assets)"
    )]
    UnknownAsset {
        /// The asset id.
        asset_id: String,
        /// The ProcTHOR object id.
        object: String,
        /// Where in the document (`objects[3].children[0].assetId`).
        field: String,
    },
    /// The house parsed but a record is unusable (bad geometry, a door on an unknown wall, …).
    #[error("house JSON: field `{field}`: {message}")]
    InvalidHouse {
        /// Where in the document (`walls[4].polygon`).
        field: String,
        /// What is wrong.
        message: String,
    },
    /// The imported scene broke a rule of the scene format (an importer defect or a house the
    /// format cannot express).
    #[error("imported scene is invalid: {0}")]
    InvalidScene(#[from] SceneError),
}

fn invalid(field: impl Into<String>, message: impl Into<String>) -> ImportError {
    ImportError::InvalidHouse {
        field: field.into(),
        message: message.into(),
    }
}

/// One asset: its ProcTHOR object type and bounding-box size.
#[derive(Clone, Debug, PartialEq)]
pub struct AssetInfo {
    /// ProcTHOR object type (`CounterTop`, `HousePlant`).
    pub object_type: String,
    /// Full bounding-box size `[x, y, z]` in the asset's **Unity** frame (y up), metres.
    pub size_unity_m: [f64; 3],
}

/// The part of ProcTHOR's `asset-database.json` the importer needs: assetId → (objectType,
/// bounding-box size).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AssetDatabase {
    assets: BTreeMap<String, AssetInfo>,
}

#[derive(Deserialize)]
struct RawAsset {
    #[serde(rename = "assetId")]
    asset_id: String,
    #[serde(rename = "objectType")]
    object_type: String,
    #[serde(rename = "boundingBox")]
    bounding_box: RawXyz,
}

#[derive(Clone, Copy, Deserialize)]
struct RawXyz {
    x: f64,
    #[serde(default)]
    y: f64,
    z: f64,
}

impl AssetDatabase {
    /// Parses `asset-database.json` (object type → list of assets); every other field is ignored.
    ///
    /// Errors name the field (bad JSON), or the asset whose bounding box is not finite and
    /// positive, or an asset id listed twice.
    pub fn from_json(bytes: &[u8]) -> Result<AssetDatabase, ImportError> {
        let de = &mut serde_json::Deserializer::from_slice(bytes);
        let raw: BTreeMap<String, Vec<RawAsset>> =
            serde_path_to_error::deserialize(de).map_err(|e| ImportError::AssetJson {
                field: e.path().to_string(),
                message: e.inner().to_string(),
            })?;
        let mut assets = BTreeMap::new();
        for a in raw.into_values().flatten() {
            let s = [a.bounding_box.x, a.bounding_box.y, a.bounding_box.z];
            if s.iter().any(|v| !v.is_finite() || *v <= 0.0) {
                return Err(ImportError::InvalidAsset {
                    asset_id: a.asset_id,
                    message: format!("boundingBox {s:?} must be finite and > 0 on every side"),
                });
            }
            let info = AssetInfo {
                object_type: a.object_type,
                size_unity_m: s,
            };
            if assets.insert(a.asset_id.clone(), info).is_some() {
                return Err(ImportError::InvalidAsset {
                    asset_id: a.asset_id,
                    message: "is listed twice".into(),
                });
            }
        }
        Ok(AssetDatabase { assets })
    }

    /// The asset with this id.
    pub fn get(&self, asset_id: &str) -> Option<&AssetInfo> {
        self.assets.get(asset_id)
    }

    /// Number of assets.
    pub fn len(&self) -> usize {
        self.assets.len()
    }

    /// Whether the database lists no asset.
    pub fn is_empty(&self) -> bool {
        self.assets.is_empty()
    }
}

/// The bundled asset database ([`BUNDLED_ASSETS_JSON`]), parsed once.
pub fn bundled_assets() -> Result<&'static AssetDatabase, ImportError> {
    static DB: OnceLock<Result<AssetDatabase, String>> = OnceLock::new();
    DB.get_or_init(|| AssetDatabase::from_json(BUNDLED_ASSETS_JSON).map_err(|e| e.to_string()))
        .as_ref()
        .map_err(|m| ImportError::BundledAssets(m.clone()))
}

/// What an import did, beside the scene: counts, objects left out, front doors, warnings.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct ImportReport {
    /// Rooms imported (= rooms of the house).
    pub rooms: usize,
    /// Wall segments written (after deduplication and door cuts).
    pub walls: usize,
    /// Scene doors: interior doors plus the doors added for shared open boundaries.
    pub doors: usize,
    /// Of [`doors`](Self::doors), how many stand for an open (`empty`) boundary.
    pub open_boundary_doors: usize,
    /// Objects imported.
    pub objects: usize,
    /// Objects left out, each `"<ProcTHOR id>: <why>"`.
    pub skipped_objects: Vec<String>,
    /// ProcTHOR ids of doors to the outside (not scene doors; their walls stay closed).
    pub exterior_doors: Vec<String>,
    /// Anything else worth knowing (ambiguous boundaries, clamped openings).
    pub warnings: Vec<String>,
}

// ---------------------------------------------------------------------------------------------
// The house document (only the fields the importer reads; everything else is ignored).

#[derive(Deserialize)]
struct RawHouse {
    rooms: Vec<RawRoom>,
    #[serde(default)]
    walls: Vec<RawWall>,
    #[serde(default)]
    doors: Vec<RawDoor>,
    #[serde(default)]
    objects: Vec<RawObject>,
}

#[derive(Deserialize)]
struct RawRoom {
    id: String,
    #[serde(rename = "roomType")]
    room_type: String,
    #[serde(rename = "floorPolygon")]
    floor_polygon: Vec<RawXyz>,
}

#[derive(Deserialize)]
struct RawWall {
    id: String,
    polygon: Vec<RawXyz>,
    #[serde(rename = "roomId", default)]
    room_id: Option<String>,
    #[serde(default)]
    empty: bool,
}

#[derive(Deserialize)]
struct RawMinMax {
    min: RawXyz,
    max: RawXyz,
}

#[derive(Deserialize)]
struct RawDoor {
    id: String,
    room0: String,
    room1: String,
    wall0: String,
    #[serde(default)]
    wall1: Option<String>,
    #[serde(rename = "holePolygon", default)]
    hole_polygon: Option<Vec<RawXyz>>,
    #[serde(rename = "boundingBox", default)]
    bounding_box: Option<RawMinMax>,
}

#[derive(Clone, Copy, Deserialize)]
struct RawRgb {
    r: f64,
    g: f64,
    b: f64,
}

#[derive(Deserialize)]
struct RawMaterial {
    #[serde(default)]
    color: Option<RawRgb>,
}

#[derive(Deserialize)]
struct RawObject {
    id: String,
    #[serde(rename = "assetId")]
    asset_id: String,
    position: RawXyz,
    #[serde(default)]
    rotation: Option<RawXyz>,
    #[serde(default)]
    children: Option<Vec<RawObject>>,
    /// The tint ProcTHOR applied to the object (both schemas).
    #[serde(default)]
    color: Option<RawRgb>,
    /// `{name, color}` in 1.0.0, a string (or null) in 0.0.1: only the colour is read.
    #[serde(default)]
    material: Option<serde_json::Value>,
}

fn rooms_field(i: usize) -> String {
    format!("rooms[{i}]")
}

// ---------------------------------------------------------------------------------------------
// Names.

/// Splits a CamelCase identifier into lower-case words: `LivingRoom` → `living room`,
/// `TVStand` → `tv stand`, `CD` → `cd`.
pub fn camel_to_words(s: &str) -> String {
    let chars: Vec<char> = s.chars().collect();
    let mut out = String::with_capacity(s.len() + 4);
    for (i, &c) in chars.iter().enumerate() {
        if c == '_' || c == ' ' {
            if !out.ends_with(' ') && !out.is_empty() {
                out.push(' ');
            }
            continue;
        }
        if i > 0 && c.is_uppercase() {
            let prev = chars[i - 1];
            let next_lower = chars.get(i + 1).is_some_and(|n| n.is_lowercase());
            // A word starts at an upper-case letter after a lower-case letter or digit
            // (`LivingRoom`), or at the last capital of an acronym before a lower-case run
            // (`TVStand` → `TV` + `Stand`).
            if (prev.is_lowercase() || prev.is_ascii_digit() || (prev.is_uppercase() && next_lower))
                && !out.ends_with(' ')
            {
                out.push(' ');
            }
        }
        out.extend(c.to_lowercase());
    }
    out.trim().to_string()
}

/// Object types whose spelled-out words are not the usual phrase (as in the MiniLM table).
const CATEGORY_EXCEPTIONS: [(&str, &str); 7] = [
    ("ArmChair", "armchair"),
    ("BasketBall", "basketball"),
    ("CounterTop", "countertop"),
    ("Curtains", "curtain"),
    ("Desktop", "desktop computer"),
    ("SinkBasin", "sink"),
    ("BathtubBasin", "bathtub"),
];

/// The category phrase for a ProcTHOR `objectType`: the CamelCase words in lower case
/// (`HousePlant` → `house plant`, `TVStand` → `tv stand`), except for a few types spelled as one
/// word (`CounterTop` → `countertop`, `ArmChair` → `armchair`).
pub fn category_for_object_type(object_type: &str) -> String {
    CATEGORY_EXCEPTIONS
        .iter()
        .find(|(t, _)| *t == object_type)
        .map(|(_, p)| p.to_string())
        .unwrap_or_else(|| camel_to_words(object_type))
}

/// The room type for a ProcTHOR `roomType` (`LivingRoom` → `living room`).
pub fn room_type_for(room_type: &str) -> String {
    camel_to_words(room_type)
}

/// A basic colour word for an RGB colour (components in [0, 1]), from its hue, saturation and
/// value; the words are those of the MiniLM table.
pub fn colour_word(r: f64, g: f64, b: f64) -> Option<&'static str> {
    if ![r, g, b].iter().all(|v| v.is_finite()) {
        return None;
    }
    let (r, g, b) = (r.clamp(0.0, 1.0), g.clamp(0.0, 1.0), b.clamp(0.0, 1.0));
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let v = max;
    let s = if max > 0.0 { (max - min) / max } else { 0.0 };
    if v < 0.15 {
        return Some("black");
    }
    if s < 0.2 {
        return Some(if v > 0.85 { "white" } else { "gray" });
    }
    let d = max - min;
    let mut h = if max == r {
        60.0 * ((g - b) / d)
    } else if max == g {
        60.0 * ((b - r) / d + 2.0)
    } else {
        60.0 * ((r - g) / d + 4.0)
    };
    if h < 0.0 {
        h += 360.0;
    }
    let word = match h {
        h if !(15.0..345.0).contains(&h) => {
            if v < 0.5 {
                "brown"
            } else {
                "red"
            }
        }
        h if h < 45.0 => {
            if v < 0.6 {
                "brown"
            } else {
                "orange"
            }
        }
        h if h < 70.0 => "yellow",
        h if h < 170.0 => "green",
        h if h < 260.0 => "blue",
        h if h < 290.0 => "purple",
        _ => "pink",
    };
    Some(word)
}

fn article(word: &str) -> &'static str {
    match word.chars().next() {
        Some('a' | 'e' | 'i' | 'o' | 'u') => "an",
        _ => "a",
    }
}

fn caption(category: &str, colour: Option<&str>) -> String {
    match colour {
        Some(c) => format!("{} {c} {category}", article(c)),
        None => format!("{} {category}", article(category)),
    }
}

// ---------------------------------------------------------------------------------------------
// Geometry helpers.

/// A Unity point on the floor `(x_u, z_u)` in our frame `[x, y]`.
fn floor_xy(p: &RawXyz) -> [f64; 2] {
    [p.x, p.z]
}

fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    let d = sub(a, b);
    dot(d, d).sqrt()
}

fn lerp(a: [f64; 2], b: [f64; 2], t: f64) -> [f64; 2] {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t]
}

/// Distance from `p` to the infinite line through `a`, `b` (a ≠ b).
fn line_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let d = sub(b, a);
    let n = sub(p, a);
    (d[0] * n[1] - d[1] * n[0]).abs() / dot(d, d).sqrt()
}

/// Half extents, in the Unity frame yawed with the object, of an asset box of full size `size_u`
/// tilted by `rotation.z` and then `rotation.x` (Unity's Euler order is z, x, y; the yaw comes
/// last, so the box stays aligned with it).
fn tilted_half_extents(size_u: [f64; 3], rot_x_deg: f64, rot_z_deg: f64) -> [f64; 3] {
    let h = [size_u[0] / 2.0, size_u[1] / 2.0, size_u[2] / 2.0];
    let tilted = |deg: f64| {
        let r = wrap_angle(deg.to_radians());
        r.abs() > 1e-4
    };
    if !tilted(rot_x_deg) && !tilted(rot_z_deg) {
        return h;
    }
    let (sx, cx) = rot_x_deg.to_radians().sin_cos();
    let (sz, cz) = rot_z_deg.to_radians().sin_cos();
    let rx = [[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]];
    let rz = [[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]];
    let mut m = [[0.0f64; 3]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|k| rx[i][k] * rz[k][j]).sum();
        }
    }
    // Extent of a rotated box along axis i: Σ_j |m_ij| h_j.
    let e = |i: usize| (0..3).map(|j| m[i][j].abs() * h[j]).sum::<f64>();
    [e(0), e(1), e(2)]
}

/// A point in `obj`'s frame (relative to its centre, un-yawed), our axes.
fn to_object_frame(obj: &Object, p: [f64; 2]) -> [f64; 2] {
    let (s, c) = obj.yaw_rad.sin_cos();
    let d = sub(p, [obj.center[0], obj.center[1]]);
    [c * d[0] + s * d[1], -s * d[0] + c * d[1]]
}

/// Parent types whose box encloses a surface one sits or lies on rather than a cavity: a child
/// within such a box rests **on** it (a book on the sofa seat, a phone on the mattress).
pub const SEAT_CATEGORIES: [&str; 8] = [
    "sofa",
    "bed",
    "armchair",
    "chair",
    "stool",
    "ottoman",
    "dog bed",
    "footstool",
];

/// The relation of `child` to its support `parent`.
///
/// - `on`: the child's bottom is at or above the parent's top minus [`ON_TOLERANCE_M`] and its
///   centre is over the parent's footprint (grown by [`INSIDE_TOLERANCE_M`]);
/// - for seats and beds ([`SEAT_CATEGORIES`]: their box includes the back or headboard above
///   the surface one uses), `on` also when the child's centre is over the footprint and its
///   bottom within the parent's height range;
/// - for every other parent, `inside` when the child's box lies within the parent's box grown
///   by [`INSIDE_TOLERANCE_M`] (fridge, shelves, drawers, bins, sink basins);
/// - otherwise `next_to` (e.g. a bat on the floor under a table, a bottle on a sink's rim that
///   sticks out of the sink's box).
pub fn relation_to_parent(child: &Object, parent: &Object) -> Relation {
    let tol = INSIDE_TOLERANCE_M;
    let (phx, phy) = (parent.size[0] / 2.0 + tol, parent.size[1] / 2.0 + tol);
    let within_xy = |p: [f64; 2]| {
        let q = to_object_frame(parent, p);
        q[0].abs() <= phx && q[1].abs() <= phy
    };
    let child_bottom = child.center[2] - child.size[2] / 2.0;
    if child_bottom >= parent.top_z() - ON_TOLERANCE_M
        && within_xy([child.center[0], child.center[1]])
    {
        return Relation::On;
    }
    let parent_bottom = parent.center[2] - parent.size[2] / 2.0;
    if SEAT_CATEGORIES.contains(&parent.category.as_str()) {
        // The seat or mattress lies inside the box: whatever stands over the footprint with its
        // bottom within the box rests on it (an open laptop may stick out above a headboard-
        // high box top).
        let bottom_within =
            child_bottom >= parent_bottom - tol && child_bottom <= parent.top_z() + tol;
        if bottom_within && within_xy([child.center[0], child.center[1]]) {
            return Relation::On;
        }
        return Relation::NextTo;
    }
    let z_within = child_bottom >= parent_bottom - tol && child.top_z() <= parent.top_z() + tol;
    if z_within && child.footprint().iter().all(|&p| within_xy(p)) {
        Relation::Inside
    } else {
        Relation::NextTo
    }
}

// ---------------------------------------------------------------------------------------------
// The import.

/// One deduplicated boundary segment and what the house says about it.
struct Boundary {
    a: [f64; 2],
    b: [f64; 2],
    solid_copies: usize,
    empty_copies: usize,
    rooms: BTreeSet<u32>,
    /// Wall parameter intervals `[t0, t1]` (metres from `a`) cut out by doors.
    cuts: Vec<[f64; 2]>,
}

/// Imports a ProcTHOR house.
///
/// # Arguments
/// - `house_json`: the house document (schema `1.0.0` or `0.0.1`);
/// - `assets`: the asset database ([`bundled_assets`] or one passed with `--assets`);
/// - `name`: the scene name (usually the file stem).
///
/// # Returns
/// The scene (already validated) and an [`ImportReport`]. The mapping is described in the module
/// documentation.
///
/// # Errors
/// Bad JSON (with the field path), an unknown schema, no rooms, an unknown asset id, unusable
/// geometry ([`ImportError`]); never panics on bad input.
pub fn import_procthor(
    house_json: &[u8],
    assets: &AssetDatabase,
    name: &str,
) -> Result<(Scene, ImportReport), ImportError> {
    if house_json.len() > MAX_HOUSE_BYTES {
        return Err(ImportError::TooLarge {
            bytes: house_json.len(),
        });
    }
    let schema = read_schema(house_json)?;
    let de = &mut serde_json::Deserializer::from_slice(house_json);
    let house: RawHouse =
        serde_path_to_error::deserialize(de).map_err(|e| ImportError::HouseJson {
            field: e.path().to_string(),
            message: e.inner().to_string(),
        })?;
    if house.rooms.is_empty() {
        return Err(ImportError::NoRooms);
    }

    let mut report = ImportReport::default();
    let mut scene = Scene::new(name, format!("procthor {name} (schema {schema})"));

    // Rooms: dense ids in file order.
    let mut room_ids: BTreeMap<&str, u32> = BTreeMap::new();
    for (i, r) in house.rooms.iter().enumerate() {
        let f = rooms_field(i);
        let id = u32::try_from(i).map_err(|_| invalid("rooms", "has too many rooms"))?;
        if room_ids.insert(r.id.as_str(), id).is_some() {
            return Err(invalid(
                format!("{f}.id"),
                format!("duplicate room id {:?}", r.id),
            ));
        }
        let mut polygon: Vec<[f64; 2]> = r.floor_polygon.iter().map(floor_xy).collect();
        if polygon.len() > 1 && polygon.first() == polygon.last() {
            polygon.pop();
        }
        if polygon.iter().flatten().any(|v| !v.is_finite()) {
            return Err(invalid(
                format!("{f}.floorPolygon"),
                "has a non-finite corner",
            ));
        }
        if polygon.len() < 3 {
            return Err(invalid(
                format!("{f}.floorPolygon"),
                format!("has {} corners; a room needs at least 3", polygon.len()),
            ));
        }
        let room_type = room_type_for(&r.room_type);
        if room_type.is_empty() {
            return Err(invalid(format!("{f}.roomType"), "is empty"));
        }
        scene.rooms.push(Room {
            id,
            room_type,
            polygon,
        });
    }
    report.rooms = scene.rooms.len();

    // Walls: one boundary per segment, copies merged.
    let mut boundaries: Vec<Boundary> = Vec::new();
    let mut wall_boundary: BTreeMap<&str, (usize, [f64; 2], [f64; 2])> = BTreeMap::new();
    let mut wall_height_m: f64 = 0.0;
    for (i, w) in house.walls.iter().enumerate() {
        let f = format!("walls[{i}].polygon");
        if w.polygon
            .iter()
            .any(|p| ![p.x, p.y, p.z].iter().all(|v| v.is_finite()))
        {
            return Err(invalid(f, "has a non-finite corner"));
        }
        let bottom = w.polygon.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
        let top = w
            .polygon
            .iter()
            .map(|p| p.y)
            .fold(f64::NEG_INFINITY, f64::max);
        // The bottom edge, in polygon order: room walls list it first (`polygon[0]` is the start
        // that door openings are measured from), exterior walls list the top edge first.
        let mut on_floor = w.polygon.iter().filter(|p| (p.y - bottom).abs() <= 1e-6);
        let (Some(p0), Some(p1)) = (on_floor.next(), on_floor.next()) else {
            return Err(invalid(f, "has fewer than 2 corners on its bottom edge"));
        };
        let (a, b) = (floor_xy(p0), floor_xy(p1));
        if dist(a, b) < MIN_WALL_PIECE_M {
            report
                .warnings
                .push(format!("wall {:?} has no length; ignored", w.id));
            continue;
        }
        wall_height_m = wall_height_m.max(top - bottom);
        let exterior =
            w.room_id.as_deref() == Some("exterior") || w.id.starts_with("wall|exterior|");
        let room = if exterior {
            None
        } else {
            match w.room_id.as_deref().and_then(|r| room_ids.get(r)) {
                Some(&r) => Some(r),
                None => {
                    return Err(invalid(
                        format!("walls[{i}].roomId"),
                        format!("wall {:?} names no room of the house", w.id),
                    ));
                }
            }
        };
        let tol = WALL_MATCH_TOLERANCE_M;
        let k = boundaries.iter().position(|s| {
            (dist(s.a, a) <= tol && dist(s.b, b) <= tol)
                || (dist(s.a, b) <= tol && dist(s.b, a) <= tol)
        });
        let k = match k {
            Some(k) => k,
            None => {
                boundaries.push(Boundary {
                    a,
                    b,
                    solid_copies: 0,
                    empty_copies: 0,
                    rooms: BTreeSet::new(),
                    cuts: Vec::new(),
                });
                boundaries.len() - 1
            }
        };
        let s = &mut boundaries[k];
        if w.empty {
            s.empty_copies += 1;
        } else {
            s.solid_copies += 1;
        }
        s.rooms.extend(room);
        wall_boundary.insert(w.id.as_str(), (k, a, b));
    }
    scene.wall_height_m = if wall_height_m > 0.0 {
        wall_height_m
    } else {
        FALLBACK_WALL_HEIGHT_M
    };

    // Doors.
    for (i, d) in house.doors.iter().enumerate() {
        let f = format!("doors[{i}]");
        let r0 = room_ids.get(d.room0.as_str()).copied();
        let r1 = room_ids.get(d.room1.as_str()).copied();
        let on_exterior = |w: &str| w.starts_with("wall|exterior|");
        let exterior = on_exterior(&d.wall0)
            || d.wall1.as_deref().is_some_and(on_exterior)
            || r0.is_none()
            || r1.is_none()
            || r0 == r1;
        if exterior {
            report.exterior_doors.push(d.id.clone());
            continue;
        }
        let (Some(r0), Some(r1)) = (r0, r1) else {
            continue;
        };
        let Some(&(k, p0, p1)) = wall_boundary.get(d.wall0.as_str()) else {
            return Err(invalid(
                format!("{f}.wall0"),
                format!(
                    "door {:?} is on wall {:?}, which the house does not list",
                    d.id, d.wall0
                ),
            ));
        };
        let (min_x, max_x) = opening_range(d, &schema, &f)?;
        let len = dist(p0, p1);
        let (t0, t1) = (min_x.max(0.0), max_x.min(len));
        if t0 != min_x || t1 != max_x {
            report.warnings.push(format!(
                "door {:?}: opening {min_x:.3}..{max_x:.3} m clamped to its {len:.3} m wall",
                d.id
            ));
        }
        if t1 - t0 <= MIN_WALL_PIECE_M {
            return Err(invalid(
                f.clone(),
                format!("door {:?} has an opening of no width on its wall", d.id),
            ));
        }
        let g0 = lerp(p0, p1, t0 / len);
        let g1 = lerp(p0, p1, t1 / len);
        if !(boundaries[k].rooms.contains(&r0) && boundaries[k].rooms.contains(&r1)) {
            report.warnings.push(format!(
                "door {:?}: wall {:?} is not listed for both of its rooms",
                d.id, d.wall0
            ));
        }
        // Cut every boundary on the door's line that the opening overlaps (the wall copies of
        // both rooms are one boundary; the loop also covers a boundary split differently).
        for s in boundaries.iter_mut() {
            let tol = WALL_MATCH_TOLERANCE_M;
            if line_distance(s.a, p0, p1) > tol || line_distance(s.b, p0, p1) > tol {
                continue;
            }
            let l = dist(s.a, s.b);
            let dir = [(s.b[0] - s.a[0]) / l, (s.b[1] - s.a[1]) / l];
            let (u0, u1) = (dot(sub(g0, s.a), dir), dot(sub(g1, s.a), dir));
            let (u0, u1) = (u0.min(u1).max(0.0), u0.max(u1).min(l));
            if u1 > u0 {
                s.cuts.push([u0, u1]);
            }
        }
        let id = u32::try_from(scene.doors.len()).map_err(|_| invalid("doors", "too many"))?;
        scene.doors.push(Door {
            id,
            position: lerp(g0, g1, 0.5),
            width_m: t1 - t0,
            rooms: vec![r0, r1],
        });
    }

    // Open boundaries, then the solid walls with their door gaps.
    for s in &boundaries {
        let open = s.solid_copies == 0;
        if s.empty_copies > 0 && !open {
            report.warnings.push(format!(
                "boundary ({:.2}, {:.2})–({:.2}, {:.2}) is open on one side and solid on the \
                 other; kept as a wall",
                s.a[0], s.a[1], s.b[0], s.b[1]
            ));
        }
        if open {
            let rooms: Vec<u32> = s.rooms.iter().copied().collect();
            if rooms.len() == 2 {
                let id =
                    u32::try_from(scene.doors.len()).map_err(|_| invalid("doors", "too many"))?;
                scene.doors.push(Door {
                    id,
                    position: lerp(s.a, s.b, 0.5),
                    width_m: dist(s.a, s.b),
                    rooms,
                });
                report.open_boundary_doors += 1;
            } else {
                report.warnings.push(format!(
                    "open boundary ({:.2}, {:.2})–({:.2}, {:.2}) joins {} room(s), not 2; no door \
                     added",
                    s.a[0],
                    s.a[1],
                    s.b[0],
                    s.b[1],
                    rooms.len()
                ));
            }
            continue;
        }
        let l = dist(s.a, s.b);
        let mut cuts = s.cuts.clone();
        cuts.sort_by(|x, y| x[0].total_cmp(&y[0]));
        let mut start = 0.0;
        let mut pieces = Vec::new();
        for c in cuts {
            if c[0] > start {
                pieces.push([start, c[0]]);
            }
            start = f64::max(start, c[1]);
        }
        pieces.push([start, l]);
        for [u0, u1] in pieces {
            if u1 - u0 < MIN_WALL_PIECE_M {
                continue;
            }
            let id = u32::try_from(scene.walls.len()).map_err(|_| invalid("walls", "too many"))?;
            scene.walls.push(Wall {
                id,
                start: lerp(s.a, s.b, u0 / l),
                end: lerp(s.a, s.b, u1 / l),
                thickness_m: DEFAULT_WALL_THICKNESS_M,
            });
        }
    }
    report.walls = scene.walls.len();
    report.doors = scene.doors.len();

    import_objects(&house.objects, assets, &mut scene, &mut report)?;
    report.objects = scene.objects.len();
    scene.validate()?;
    Ok((scene, report))
}

/// `metadata.schema`, checked against [`SUPPORTED_SCHEMAS`] before the full parse so that an
/// unknown schema says so instead of failing on a field.
fn read_schema(house_json: &[u8]) -> Result<String, ImportError> {
    #[derive(Deserialize)]
    struct Meta {
        schema: Option<serde_json::Value>,
    }
    #[derive(Deserialize)]
    struct Header {
        metadata: Option<Meta>,
    }
    let de = &mut serde_json::Deserializer::from_slice(house_json);
    let header: Header =
        serde_path_to_error::deserialize(de).map_err(|e| ImportError::HouseJson {
            field: e.path().to_string(),
            message: e.inner().to_string(),
        })?;
    let found = header.metadata.and_then(|m| m.schema);
    match found {
        Some(serde_json::Value::String(s)) if SUPPORTED_SCHEMAS.contains(&s.as_str()) => Ok(s),
        Some(serde_json::Value::String(s)) => Err(ImportError::UnknownSchema { found: Some(s) }),
        Some(other) => Err(ImportError::UnknownSchema {
            found: Some(other.to_string()),
        }),
        None => Err(ImportError::UnknownSchema { found: None }),
    }
}

/// The door opening `min.x..max.x` along `wall0` (m from its start): `holePolygon` in 1.0.0,
/// `boundingBox` in 0.0.1 (either is accepted in both, the schema's own first).
fn opening_range(d: &RawDoor, schema: &str, f: &str) -> Result<(f64, f64), ImportError> {
    let hole = d.hole_polygon.as_ref().map(|h| {
        let xs = h.iter().map(|p| p.x);
        (
            xs.clone().fold(f64::INFINITY, f64::min),
            xs.fold(f64::NEG_INFINITY, f64::max),
        )
    });
    let bbox = d.bounding_box.as_ref().map(|b| (b.min.x, b.max.x));
    let range = if schema == "0.0.1" {
        bbox.or(hole)
    } else {
        hole.or(bbox)
    };
    let Some((lo, hi)) = range else {
        return Err(invalid(
            f,
            format!("door {:?} has neither holePolygon nor boundingBox", d.id),
        ));
    };
    if !lo.is_finite() || !hi.is_finite() || hi <= lo {
        return Err(invalid(
            format!("{f}.holePolygon"),
            format!(
                "door {:?} has an empty or non-finite opening {lo}..{hi}",
                d.id
            ),
        ));
    }
    Ok((lo, hi))
}

/// An object of the flattened tree: the record, its path in the document, its parent's index.
struct Flat<'a> {
    obj: &'a RawObject,
    field: String,
    parent: Option<usize>,
}

fn flatten<'a>(
    objs: &'a [RawObject],
    prefix: &str,
    parent: Option<usize>,
    out: &mut Vec<Flat<'a>>,
) {
    for (i, o) in objs.iter().enumerate() {
        let field = format!("{prefix}[{i}]");
        let me = out.len();
        out.push(Flat {
            obj: o,
            field: field.clone(),
            parent,
        });
        if let Some(children) = &o.children {
            // serde_json's recursion limit (128) bounds the depth, so this recursion is bounded.
            flatten(children, &format!("{field}.children"), Some(me), out);
        }
    }
}

fn object_colour(o: &RawObject) -> Option<&'static str> {
    let material_colour = o
        .material
        .as_ref()
        .and_then(|m| serde_json::from_value::<RawMaterial>(m.clone()).ok())
        .and_then(|m| m.color);
    o.color
        .or(material_colour)
        .and_then(|c| colour_word(c.r, c.g, c.b))
}

fn import_objects(
    objects: &[RawObject],
    assets: &AssetDatabase,
    scene: &mut Scene,
    report: &mut ImportReport,
) -> Result<(), ImportError> {
    let mut flat = Vec::new();
    flatten(objects, "objects", None, &mut flat);
    // Index in `flat` → index in `scene.objects` (None: skipped).
    let mut kept: Vec<Option<usize>> = Vec::with_capacity(flat.len());
    for item in &flat {
        let o = item.obj;
        let Some(asset) = assets.get(&o.asset_id) else {
            return Err(ImportError::UnknownAsset {
                asset_id: o.asset_id.clone(),
                object: o.id.clone(),
                field: format!("{}.assetId", item.field),
            });
        };
        let p = &o.position;
        let rot = o.rotation.unwrap_or(RawXyz {
            x: 0.0,
            y: 0.0,
            z: 0.0,
        });
        if ![p.x, p.y, p.z, rot.x, rot.y, rot.z]
            .iter()
            .all(|v| v.is_finite())
        {
            return Err(invalid(
                item.field.clone(),
                format!("object {:?} has a non-finite position or rotation", o.id),
            ));
        }
        let parent_index = match item.parent {
            None => None,
            Some(pi) => match kept.get(pi).copied().flatten() {
                Some(k) => Some(k),
                None => {
                    report
                        .skipped_objects
                        .push(format!("{}: its parent was skipped", o.id));
                    kept.push(None);
                    continue;
                }
            },
        };
        let center = [p.x, p.z, p.y];
        let xy = [center[0], center[1]];
        let room = scene
            .rooms
            .iter()
            .find(|r| point_in_polygon(xy, &r.polygon))
            .or_else(|| {
                // Nearest room whose boundary is within the scene format's tolerance.
                scene
                    .rooms
                    .iter()
                    .map(|r| (point_polygon_boundary_distance(xy, &r.polygon), r))
                    .filter(|(d, _)| *d <= BOUNDARY_TOLERANCE_M)
                    .min_by(|a, b| a.0.total_cmp(&b.0))
                    .map(|(_, r)| r)
            })
            .map(|r| r.id);
        let Some(room) = room else {
            report.skipped_objects.push(format!(
                "{}: centre ({:.2}, {:.2}) is in no room",
                o.id, xy[0], xy[1]
            ));
            kept.push(None);
            continue;
        };
        let e = tilted_half_extents(asset.size_unity_m, rot.x, rot.z);
        let category = category_for_object_type(&asset.object_type);
        let id = u32::try_from(scene.objects.len()).map_err(|_| invalid("objects", "too many"))?;
        let mut object = Object {
            id,
            caption: caption(&category, object_colour(o)),
            category,
            center,
            size: [2.0 * e[0], 2.0 * e[2], 2.0 * e[1]],
            // See the module documentation for the sign.
            yaw_rad: wrap_angle(-rot.y.to_radians()),
            room,
            support: None,
        };
        if let Some(k) = parent_index {
            let parent = &scene.objects[k];
            object.support = Some(Support {
                parent: parent.id,
                relation: relation_to_parent(&object, parent),
            });
        }
        kept.push(Some(scene.objects.len()));
        scene.objects.push(object);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camel_case_words() {
        assert_eq!(camel_to_words("LivingRoom"), "living room");
        assert_eq!(camel_to_words("TVStand"), "tv stand");
        assert_eq!(camel_to_words("CD"), "cd");
        assert_eq!(camel_to_words("GarbageCan"), "garbage can");
        assert_eq!(camel_to_words("Bed"), "bed");
        assert_eq!(category_for_object_type("CounterTop"), "countertop");
        assert_eq!(category_for_object_type("ArmChair"), "armchair");
        assert_eq!(category_for_object_type("HousePlant"), "house plant");
        assert_eq!(category_for_object_type("RemoteControl"), "remote control");
        assert_eq!(category_for_object_type("CellPhone"), "cell phone");
        assert_eq!(category_for_object_type("DiningTable"), "dining table");
    }

    #[test]
    fn colour_words() {
        assert_eq!(colour_word(1.0, 0.0, 0.0), Some("red"));
        assert_eq!(colour_word(0.0, 0.0, 1.0), Some("blue"));
        assert_eq!(colour_word(0.1, 0.8, 0.1), Some("green"));
        assert_eq!(colour_word(0.95, 0.95, 0.95), Some("white"));
        assert_eq!(colour_word(0.02, 0.02, 0.02), Some("black"));
        assert_eq!(colour_word(0.5, 0.5, 0.5), Some("gray"));
        assert_eq!(colour_word(0.45, 0.25, 0.1), Some("brown"));
        assert_eq!(colour_word(f64::NAN, 0.0, 0.0), None);
        assert_eq!(caption("apple", None), "an apple");
        assert_eq!(caption("mug", Some("red")), "a red mug");
    }

    #[test]
    fn tilt_extents() {
        // No tilt: the half sizes exactly.
        assert_eq!(
            tilted_half_extents([2.0, 4.0, 6.0], 0.0, 360.0),
            [1.0, 2.0, 3.0]
        );
        // 90° about x swaps y and z (a bat lying down).
        let e = tilted_half_extents([0.1, 1.0, 0.1], 270.0, 0.0);
        assert!((e[0] - 0.05).abs() < 1e-9 && (e[1] - 0.05).abs() < 1e-9);
        assert!((e[2] - 0.5).abs() < 1e-9, "{e:?}");
    }

    fn obj(category: &str, center: [f64; 3], size: [f64; 3], yaw_rad: f64) -> Object {
        Object {
            id: 0,
            category: category.into(),
            caption: String::new(),
            center,
            size,
            yaw_rad,
            room: 0,
            support: None,
        }
    }

    #[test]
    fn relations() {
        let table = obj("dining table", [0.0, 0.0, 0.4], [2.0, 1.0, 0.8], 0.3);
        let mug = obj("mug", [0.3, 0.1, 0.85], [0.1, 0.1, 0.1], 0.0);
        assert_eq!(relation_to_parent(&mug, &table), Relation::On);
        let fridge = obj("fridge", [0.0, 0.0, 0.9], [0.8, 0.7, 1.8], 0.0);
        let egg = obj("egg", [0.1, 0.0, 1.0], [0.05, 0.05, 0.06], 0.0);
        assert_eq!(relation_to_parent(&egg, &fridge), Relation::Inside);
        let sofa = obj("sofa", [0.0, 0.0, 0.45], [2.0, 0.9, 0.9], 0.0);
        let book = obj("book", [0.2, 0.1, 0.45], [0.2, 0.3, 0.05], 0.0);
        assert_eq!(relation_to_parent(&book, &sofa), Relation::On);
        let far = obj("mug", [3.0, 0.0, 0.05], [0.1, 0.1, 0.1], 0.0);
        assert_eq!(relation_to_parent(&far, &table), Relation::NextTo);
    }
}
