//! Procedural apartments (evaluation.md, "Worlds"): a seeded binary space partition of a
//! rectangle into rooms of the usual types, doors along a random spanning tree of the room
//! adjacency (plus a few loops), 2–6 supporters per room and regular objects on, inside or next to
//! them. Categories repeat across rooms and supporters (two books, three chairs, two sinks), so
//! that room and supporter context matter for queries, as in the paper's scenes.
//!
//! Same seed and configuration → the same scene, byte for byte (the generator is sequential and
//! every coordinate is rounded to the millimetre).
//!
//! Every door stays passable: no object's floor footprint (its oriented box) reaches into the
//! door's free rectangle, [`DOOR_CLEAR_SIDE_M`] beyond each jamb along the wall and
//! [`DOOR_CLEAR_DEPTH_M`] deep on each side of the wall's centre line. A placement that would
//! is drawn again.

use super::scene::{Door, Object, Relation, Room, Scene, Support, Wall};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Settings of the generator; `Default` gives the apartments of the evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GenerateConfig {
    /// Number of rooms; `None` draws 4–10 from the seed.
    pub rooms: Option<u32>,
    /// Mean room floor area (m²) used to size the outline.
    pub mean_room_area_m2: f64,
    /// Smallest room side (m).
    pub min_room_side_m: f64,
    /// Clear width of every door (m).
    pub door_width_m: f64,
    /// Wall thickness (m).
    pub wall_thickness_m: f64,
    /// Wall height (m).
    pub wall_height_m: f64,
    /// Probability of an extra door (a loop) on each shared wall not in the spanning tree.
    pub extra_door_probability: f64,
}

impl Default for GenerateConfig {
    fn default() -> Self {
        GenerateConfig {
            rooms: None,
            mean_room_area_m2: 16.0,
            min_room_side_m: 2.8,
            door_width_m: 0.9,
            wall_thickness_m: 0.1,
            wall_height_m: 2.5,
            extra_door_probability: 0.15,
        }
    }
}

/// Largest room count the generator accepts (a 60-room office floor fits).
pub const MAX_ROOMS: u32 = 128;

/// Free margin (m) kept beyond each jamb of a door, along its wall: one robot radius (0.2 m), so
/// that a robot lines up with the opening from beside it.
pub const DOOR_CLEAR_SIDE_M: f64 = 0.2;

/// Free depth (m) kept on each side of a door, from the centre line of its wall: 0.7 m from the
/// face of a 0.1 m wall, room for a robot of radius 0.2 m to stand square in front of the
/// opening and turn through it (the free rectangle of a 0.9 m door is 1.3 m × 1.5 m).
pub const DOOR_CLEAR_DEPTH_M: f64 = 0.75;

/// The free rectangle of a door in the world frame: centre, unit direction along the wall, half
/// extents along the wall and across it (m).
#[derive(Clone, Copy, Debug)]
struct DoorZone {
    center: [f64; 2],
    along: [f64; 2],
    half_along_m: f64,
    half_depth_m: f64,
}

impl DoorZone {
    fn corners(&self) -> [[f64; 2]; 4] {
        let (u, n) = (self.along, [-self.along[1], self.along[0]]);
        let (a, b) = (self.half_along_m, self.half_depth_m);
        [(-a, -b), (a, -b), (a, b), (-a, b)].map(|(s, t)| {
            [
                self.center[0] + s * u[0] + t * n[0],
                self.center[1] + s * u[1] + t * n[1],
            ]
        })
    }
}

/// Whether the floor footprint of a box as it will be written (centre `[x, y]`, size `[x, y]`,
/// yaw, each rounded to the millimetre like every written coordinate) overlaps any door's free
/// rectangle (separating axes; touching is allowed).
fn blocks_door(zones: &[DoorZone], center: [f64; 2], size: [f64; 2], yaw_rad: f64) -> bool {
    let footprint =
        &opg_core::geometry::box_footprint(center.map(round3), size.map(round3), round3(yaw_rad));
    let project = |q: &[[f64; 2]; 4], axis: [f64; 2]| {
        q.iter()
            .map(|v| v[0] * axis[0] + v[1] * axis[1])
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                (lo.min(x), hi.max(x))
            })
    };
    // Two adjacent edges of a rectangle give both of its normals.
    let edge_normals = |q: [[f64; 2]; 4]| {
        [(q[0], q[1]), (q[1], q[2])].map(|(p0, p1)| {
            let (ex, ey) = (p1[0] - p0[0], p1[1] - p0[1]);
            let len = (ex * ex + ey * ey).sqrt().max(1e-12);
            [-ey / len, ex / len]
        })
    };
    zones.iter().any(|z| {
        let zq = z.corners();
        edge_normals(zq)
            .into_iter()
            .chain(edge_normals(*footprint))
            .all(|axis| {
                let ((alo, ahi), (blo, bhi)) = (project(&zq, axis), project(footprint, axis));
                alo < bhi && blo < ahi
            })
    })
}

/// Why a world could not be generated.
#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    /// A setting is out of range.
    #[error("generate: {0}")]
    Config(String),
}

/// Generates an apartment from a seed.
///
/// # Arguments
/// * `seed` — the only source of randomness.
/// * `cfg` — sizes and counts; `cfg.rooms` in `1..=MAX_ROOMS`.
///
/// # Returns
/// A valid [`Scene`] (it passes [`Scene::validate`]) named `apartment-<seed>`.
///
/// # Complexity
/// O(R² + O) for R rooms and O objects (the adjacency test is pairwise).
pub fn generate_apartment(seed: u64, cfg: &GenerateConfig) -> Result<Scene, GenerateError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n_rooms = match cfg.rooms {
        Some(n) if (1..=MAX_ROOMS).contains(&n) => n as usize,
        Some(n) => {
            return Err(GenerateError::Config(format!(
                "--rooms {n} is outside 1..={MAX_ROOMS}"
            )));
        }
        None => rng.random_range(4..=10),
    };
    if !(cfg.min_room_side_m > 1.5
        && cfg.door_width_m > 0.5
        && cfg.door_width_m < cfg.min_room_side_m - 0.8)
    {
        return Err(GenerateError::Config(
            "min_room_side_m must exceed 1.5 m and door_width_m must fit a room side with 0.4 m to spare each side".into(),
        ));
    }
    if !(cfg.wall_thickness_m > 0.0 && cfg.wall_height_m > 0.0 && cfg.mean_room_area_m2 >= 4.0) {
        return Err(GenerateError::Config(
            "wall sizes must be > 0 and mean_room_area_m2 ≥ 4".into(),
        ));
    }

    // The partition can get stuck when every room is too small to split; then a larger outline
    // is tried, so that the room count asked for is the room count made.
    let mut area_scale = 1.0;
    let leaves = loop {
        let leaves = partition(&mut rng, n_rooms, cfg, area_scale);
        if leaves.len() == n_rooms || area_scale > 3.0 {
            break leaves;
        }
        area_scale *= 1.2;
    };
    let types = assign_room_types(&leaves);
    // The partition stops early when no room can be split further; say what was made.
    let mut scene = Scene::new(
        format!("apartment-{seed}"),
        format!("generated seed={seed} rooms={}", leaves.len()),
    );
    scene.wall_height_m = cfg.wall_height_m;
    for (i, (r, t)) in leaves.iter().zip(&types).enumerate() {
        scene.rooms.push(Room {
            id: i as u32,
            room_type: (*t).to_string(),
            polygon: vec![[r.x0, r.y0], [r.x1, r.y0], [r.x1, r.y1], [r.x0, r.y1]],
        });
    }
    let (doors, zones) = place_doors(&mut rng, &leaves, &types, cfg);
    scene.walls = build_walls(&leaves, &doors, cfg);
    scene.doors = doors;
    for (i, (r, t)) in leaves.iter().zip(&types).enumerate() {
        furnish_room(&mut rng, &mut scene, i as u32, r, t, cfg, &zones);
    }
    Ok(scene)
}

fn round3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// An axis-aligned rectangle (m) in the world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Rect {
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
}

impl Rect {
    fn w(&self) -> f64 {
        self.x1 - self.x0
    }
    fn h(&self) -> f64 {
        self.y1 - self.y0
    }
    fn area(&self) -> f64 {
        self.w() * self.h()
    }
}

/// Binary space partition of the outline into `n` rooms: always split the largest splittable
/// leaf across its longer side at 35–65 %, on a 5 cm grid.
fn partition(rng: &mut ChaCha8Rng, n: usize, cfg: &GenerateConfig, area_scale: f64) -> Vec<Rect> {
    let area = n as f64 * cfg.mean_room_area_m2 * area_scale;
    let aspect = rng.random_range(1.1..1.6);
    let w = ((area * aspect).sqrt() / 0.05).round() * 0.05;
    let h = ((area / aspect).sqrt() / 0.05).round() * 0.05;
    let mut leaves = vec![Rect {
        x0: 0.0,
        y0: 0.0,
        x1: round3(w.max(cfg.min_room_side_m)),
        y1: round3(h.max(cfg.min_room_side_m)),
    }];
    while leaves.len() < n {
        let mut order: Vec<usize> = (0..leaves.len()).collect();
        order.sort_by(|&a, &b| {
            leaves[b]
                .area()
                .total_cmp(&leaves[a].area())
                .then(a.cmp(&b))
        });
        let mut split = None;
        for &i in &order {
            let r = leaves[i];
            let along_x = r.w() >= r.h();
            let len = if along_x { r.w() } else { r.h() };
            if len < 2.0 * cfg.min_room_side_m {
                continue;
            }
            let lo = (0.35 * len).max(cfg.min_room_side_m);
            let hi = (0.65 * len).min(len - cfg.min_room_side_m);
            let t = if hi > lo {
                rng.random_range(lo..hi)
            } else {
                len / 2.0
            };
            let t = (t / 0.05).round() * 0.05;
            split = Some((i, along_x, t));
            break;
        }
        let Some((i, along_x, t)) = split else { break };
        let r = leaves[i];
        let (a, b) = if along_x {
            let x = round3(r.x0 + t);
            (Rect { x1: x, ..r }, Rect { x0: x, ..r })
        } else {
            let y = round3(r.y0 + t);
            (Rect { y1: y, ..r }, Rect { y0: y, ..r })
        };
        leaves[i] = a;
        leaves.push(b);
    }
    leaves
}

/// Room types by size: the largest rooms get the types that need space.
fn assign_room_types(leaves: &[Rect]) -> Vec<&'static str> {
    const BASE: [&str; 4] = ["living room", "kitchen", "bedroom", "bathroom"];
    const EXTRA: [&str; 8] = [
        "bedroom",
        "office",
        "dining room",
        "bathroom",
        "bedroom",
        "laundry room",
        "office",
        "bedroom",
    ];
    let n = leaves.len();
    let mut types: Vec<&str> = BASE
        .iter()
        .chain(EXTRA.iter().cycle())
        .take(n)
        .copied()
        .collect();
    let rank = |t: &str| match t {
        "living room" => 0,
        "dining room" => 1,
        "kitchen" => 2,
        "bedroom" => 3,
        "office" => 4,
        "laundry room" => 5,
        _ => 6, // bathroom
    };
    types.sort_by_key(|t| rank(t));
    let mut by_area: Vec<usize> = (0..n).collect();
    by_area.sort_by(|&a, &b| {
        leaves[b]
            .area()
            .total_cmp(&leaves[a].area())
            .then(a.cmp(&b))
    });
    let mut out = vec![""; n];
    for (t, &i) in types.into_iter().zip(&by_area) {
        out[i] = t;
    }
    out
}

/// A shared boundary between two rooms: on the line `x = c` (vertical) or `y = c`, over
/// `[lo, hi]`.
#[derive(Clone, Copy, Debug)]
struct Shared {
    a: usize,
    b: usize,
    vertical: bool,
    c: f64,
    lo: f64,
    hi: f64,
}

fn shared_boundaries(leaves: &[Rect], min_len: f64) -> Vec<Shared> {
    let mut out = Vec::new();
    let eq = |p: f64, q: f64| (p - q).abs() < 1e-6;
    for a in 0..leaves.len() {
        for b in a + 1..leaves.len() {
            let (ra, rb) = (leaves[a], leaves[b]);
            let v = if eq(ra.x1, rb.x0) || eq(rb.x1, ra.x0) {
                let c = if eq(ra.x1, rb.x0) { ra.x1 } else { ra.x0 };
                Some((true, c, ra.y0.max(rb.y0), ra.y1.min(rb.y1)))
            } else if eq(ra.y1, rb.y0) || eq(rb.y1, ra.y0) {
                let c = if eq(ra.y1, rb.y0) { ra.y1 } else { ra.y0 };
                Some((false, c, ra.x0.max(rb.x0), ra.x1.min(rb.x1)))
            } else {
                None
            };
            if let Some((vertical, c, lo, hi)) = v
                && hi - lo >= min_len
            {
                out.push(Shared {
                    a,
                    b,
                    vertical,
                    c,
                    lo,
                    hi,
                });
            }
        }
    }
    out
}

/// Doors: a spanning tree of the adjacency (Kruskal over a seeded order that prefers the living
/// room as the hub, as in real flats) plus extra doors with `extra_door_probability`. Bathrooms
/// get a single door. Returns the doors and their free rectangles, in the same order.
fn place_doors(
    rng: &mut ChaCha8Rng,
    leaves: &[Rect],
    types: &[&str],
    cfg: &GenerateConfig,
) -> (Vec<Door>, Vec<DoorZone>) {
    let margin = 0.4;
    let mut shared = shared_boundaries(leaves, cfg.door_width_m + 2.0 * margin);
    let hub = |i: usize| types[i] == "living room";
    let mut keyed: Vec<(f64, Shared)> = shared
        .drain(..)
        .map(|s| {
            let bonus = if hub(s.a) || hub(s.b) { -0.5 } else { 0.0 };
            (rng.random::<f64>() + bonus, s)
        })
        .collect();
    keyed.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut parent: Vec<usize> = (0..leaves.len()).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    let mut doors = Vec::new();
    let mut zones = Vec::new();
    let mut degree = vec![0usize; leaves.len()];
    let mut chosen = Vec::new();
    // Bathrooms and laundry rooms are leaves of the door tree when possible: take their edges last.
    let small = |i: usize| matches!(types[i], "bathroom" | "laundry room");
    keyed.sort_by_key(|(_, s)| u8::from(small(s.a) || small(s.b)));
    for (_, s) in &keyed {
        let (ra, rb) = (find(&mut parent, s.a), find(&mut parent, s.b));
        if ra != rb && !((small(s.a) && degree[s.a] > 0) || (small(s.b) && degree[s.b] > 0)) {
            parent[ra] = rb;
            degree[s.a] += 1;
            degree[s.b] += 1;
            chosen.push(*s);
        }
    }
    // A second pass without the bathroom rule guarantees connectivity.
    for (_, s) in &keyed {
        let (ra, rb) = (find(&mut parent, s.a), find(&mut parent, s.b));
        if ra != rb {
            parent[ra] = rb;
            degree[s.a] += 1;
            degree[s.b] += 1;
            chosen.push(*s);
        }
    }
    for (_, s) in &keyed {
        let already = chosen.iter().any(|c| c.a == s.a && c.b == s.b);
        if !already && !small(s.a) && !small(s.b) && rng.random_bool(cfg.extra_door_probability) {
            chosen.push(*s);
        }
    }
    for s in chosen {
        let lo = s.lo + margin + cfg.door_width_m / 2.0;
        let hi = s.hi - margin - cfg.door_width_m / 2.0;
        let t = if hi > lo {
            rng.random_range(lo..hi)
        } else {
            (s.lo + s.hi) / 2.0
        };
        let t = round3((t / 0.05).round() * 0.05);
        let position = if s.vertical { [s.c, t] } else { [t, s.c] };
        doors.push(Door {
            id: doors.len() as u32,
            position,
            width_m: cfg.door_width_m,
            rooms: vec![s.a as u32, s.b as u32],
        });
        zones.push(DoorZone {
            center: position,
            along: if s.vertical { [0.0, 1.0] } else { [1.0, 0.0] },
            half_along_m: cfg.door_width_m / 2.0 + DOOR_CLEAR_SIDE_M,
            half_depth_m: DOOR_CLEAR_DEPTH_M,
        });
    }
    (doors, zones)
}

/// Walls: every room's four sides, merged where two rooms share them, with the door openings cut
/// out. Built on the union of all room edges split at every door.
fn build_walls(leaves: &[Rect], doors: &[Door], cfg: &GenerateConfig) -> Vec<Wall> {
    // Collect axis-aligned edges as (vertical, c, lo, hi), then merge overlapping collinear ones.
    let mut edges: Vec<(bool, f64, f64, f64)> = Vec::new();
    for r in leaves {
        edges.push((false, r.y0, r.x0, r.x1));
        edges.push((false, r.y1, r.x0, r.x1));
        edges.push((true, r.x0, r.y0, r.y1));
        edges.push((true, r.x1, r.y0, r.y1));
    }
    edges.sort_by(|a, b| {
        a.0.cmp(&b.0)
            .then(a.1.total_cmp(&b.1))
            .then(a.2.total_cmp(&b.2))
    });
    let mut merged: Vec<(bool, f64, f64, f64)> = Vec::new();
    for e in edges {
        if let Some(last) = merged.last_mut()
            && last.0 == e.0
            && (last.1 - e.1).abs() < 1e-6
            && e.2 <= last.3 + 1e-6
        {
            last.3 = last.3.max(e.3);
            continue;
        }
        merged.push(e);
    }
    let mut walls = Vec::new();
    for (vertical, c, lo, hi) in merged {
        // Door gaps on this line, sorted.
        let mut gaps: Vec<(f64, f64)> = doors
            .iter()
            .filter_map(|d| {
                let (dc, dt) = if vertical {
                    (d.position[0], d.position[1])
                } else {
                    (d.position[1], d.position[0])
                };
                ((dc - c).abs() < 1e-6 && dt > lo && dt < hi)
                    .then(|| (dt - d.width_m / 2.0, dt + d.width_m / 2.0))
            })
            .collect();
        gaps.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut start = lo;
        let mut push = |a: f64, b: f64| {
            if b - a > 1e-3 {
                let (s, e) = if vertical {
                    ([c, a], [c, b])
                } else {
                    ([a, c], [b, c])
                };
                walls.push(Wall {
                    id: walls.len() as u32,
                    start: s.map(round3),
                    end: e.map(round3),
                    thickness_m: cfg.wall_thickness_m,
                });
            }
        };
        for (g0, g1) in gaps {
            push(start, g0);
            start = g1;
        }
        push(start, hi);
    }
    walls
}

/// Where a supporter goes in its room.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Place {
    /// Back against a wall.
    Wall,
    /// Free standing near the middle.
    Center,
    /// Anywhere that fits.
    Any,
}

/// A supporter type: category, size `[along wall, depth, height]` (m), placement, what rests on
/// it, in it and next to it.
struct SupporterKind {
    category: &'static str,
    size: [f64; 3],
    place: Place,
    on: &'static [&'static str],
    inside: &'static [&'static str],
    next_to: &'static [&'static str],
    materials: &'static [&'static str],
}

const WOOD: &[&str] = &["wooden", "metal", "marble", "plastic"];
const SOFT: &[&str] = &["leather", "fabric"];
const HARD: &[&str] = &["wooden", "metal", "plastic"];
const WHITE: &[&str] = &["metal", "plastic"];

macro_rules! sk {
    ($category:expr, $size:expr, $place:expr, $on:expr, $inside:expr, $next_to:expr, $materials:expr $(,)?) => {
        SupporterKind {
            category: $category,
            size: $size,
            place: $place,
            on: $on,
            inside: $inside,
            next_to: $next_to,
            materials: $materials,
        }
    };
}

/// Supporters per room type; the first entry always appears (the room's defining furniture).
fn supporter_kinds(room_type: &str) -> &'static [SupporterKind] {
    use Place::*;
    match room_type {
        "living room" => &[
            sk!("sofa", [2.0, 0.9, 0.85], Wall, &["pillow", "remote control", "book", "laptop"], &[], &["house plant", "garbage can"], SOFT),
            sk!("coffee table", [1.1, 0.6, 0.45], Center, &["remote control", "book", "mug", "vase", "newspaper", "candle", "bowl"], &[], &[], WOOD),
            sk!("tv stand", [1.6, 0.45, 0.55], Wall, &["television", "vase", "remote control", "box"], &[], &[], HARD),
            sk!("armchair", [0.85, 0.85, 0.9], Any, &["pillow", "book"], &[], &["house plant"], SOFT),
            sk!("shelving unit", [0.9, 0.4, 1.8], Wall, &["vase", "box"], &["book", "statue", "candle", "box"], &[], HARD),
            sk!("side table", [0.5, 0.5, 0.6], Any, &["desk lamp", "book", "vase", "remote control", "candle"], &[], &[], WOOD),
        ],
        "kitchen" => &[
            sk!("countertop", [2.2, 0.6, 0.9], Wall, &["coffee machine", "toaster", "kettle", "microwave", "mug", "bowl", "plate", "bottle", "sink", "knife", "bread", "apple"], &[], &["garbage can"], &["marble", "stone", "wooden"]),
            sk!("fridge", [0.75, 0.7, 1.8], Wall, &["bowl", "box"], &["apple", "egg", "bottle", "lettuce", "tomato", "bread"], &[], WHITE),
            sk!("dining table", [1.4, 0.9, 0.75], Center, &["plate", "bowl", "cup", "mug", "fork", "spoon", "wine bottle", "vase", "apple"], &[], &[], WOOD),
            sk!("stove", [0.6, 0.6, 0.9], Wall, &["pan", "pot", "kettle"], &[], &[], WHITE),
            sk!("kitchen cabinet", [1.0, 0.5, 0.9], Wall, &["kettle", "bowl", "bottle"], &["plate", "bowl", "cup"], &[], HARD),
            sk!("chair", [0.45, 0.45, 0.9], Any, &[], &[], &[], HARD),
        ],
        "bedroom" => &[
            sk!("bed", [1.6, 2.0, 0.55], Wall, &["pillow", "book", "cell phone", "teddy bear", "laptop"], &[], &[], SOFT),
            sk!("nightstand", [0.5, 0.45, 0.6], Wall, &["alarm clock", "desk lamp", "book", "cell phone", "mug"], &[], &[], WOOD),
            sk!("dresser", [1.2, 0.5, 0.9], Wall, &["vase", "box", "alarm clock", "statue"], &[], &[], WOOD),
            sk!("wardrobe", [1.0, 0.6, 2.0], Wall, &["box"], &["box", "cloth"], &[], WOOD),
            sk!("desk", [1.2, 0.6, 0.75], Wall, &["laptop", "desk lamp", "book", "pen", "mug"], &[], &["garbage can"], WOOD),
            sk!("chair", [0.45, 0.45, 0.9], Any, &["pillow"], &[], &[], HARD),
        ],
        "bathroom" => &[
            sk!("toilet", [0.45, 0.7, 0.75], Wall, &["toilet paper"], &[], &["plunger", "garbage can", "scrub brush"], &["ceramic"]),
            sk!("bathtub", [1.7, 0.75, 0.55], Wall, &["soap bottle", "towel"], &[], &[], &["ceramic", "marble"]),
            sk!("cabinet", [0.8, 0.45, 0.85], Wall, &["soap bottle", "tissue box", "toothbrush", "towel", "sink"], &["toilet paper", "spray bottle"], &[], HARD),
            sk!("shelf", [0.8, 0.3, 1.5], Wall, &["towel"], &["towel", "soap bottle", "toilet paper"], &[], HARD),
        ],
        "office" => &[
            sk!("desk", [1.4, 0.7, 0.75], Wall, &["laptop", "monitor", "keyboard", "mouse", "desk lamp", "book", "pen", "mug"], &[], &["garbage can"], WOOD),
            sk!("office chair", [0.6, 0.6, 1.0], Any, &[], &[], &[], &["leather", "fabric", "plastic"]),
            sk!("bookshelf", [0.9, 0.35, 1.9], Wall, &["house plant", "box"], &["book", "box", "statue"], &[], WOOD),
            sk!("file cabinet", [0.5, 0.6, 1.0], Wall, &["book", "box", "house plant"], &["newspaper"], &[], WHITE),
            sk!("side table", [0.5, 0.5, 0.6], Any, &["desk lamp", "book", "mug"], &[], &[], WOOD),
        ],
        "dining room" => &[
            sk!("dining table", [1.8, 1.0, 0.75], Center, &["plate", "bowl", "cup", "fork", "knife", "spoon", "wine bottle", "vase", "candle"], &[], &[], WOOD),
            sk!("chair", [0.45, 0.45, 0.9], Any, &[], &[], &[], HARD),
            sk!("chair", [0.45, 0.45, 0.9], Any, &[], &[], &[], HARD),
            sk!("cabinet", [1.2, 0.5, 0.9], Wall, &["vase", "bowl", "wine bottle"], &["plate", "cup", "bowl"], &[], WOOD),
            sk!("shelving unit", [0.9, 0.4, 1.8], Wall, &["house plant"], &["book", "vase", "box"], &[], HARD),
        ],
        _ /* laundry room */ => &[
            sk!("washing machine", [0.6, 0.6, 0.85], Wall, &["towel", "basket"], &[], &["basket"], WHITE),
            sk!("clothes dryer", [0.6, 0.6, 0.85], Wall, &["towel", "cloth"], &[], &[], WHITE),
            sk!("shelf", [0.9, 0.35, 1.6], Wall, &["spray bottle", "box"], &["towel", "spray bottle", "box"], &[], HARD),
            sk!("cabinet", [0.8, 0.45, 0.85], Wall, &["basket", "spray bottle"], &["box"], &[], HARD),
        ],
    }
}

/// Typical size `[x, y, z]` (m) of a regular object and its plausible materials.
pub(crate) fn regular_kind(category: &str) -> ([f64; 3], &'static [&'static str]) {
    match category {
        "remote control" => ([0.05, 0.18, 0.03], &["plastic"]),
        "book" => ([0.16, 0.24, 0.04], &[]),
        "mug" | "cup" => (
            [0.09, 0.09, 0.1],
            &["ceramic", "glass material", "plastic", "metal"],
        ),
        "vase" => ([0.15, 0.15, 0.3], &["ceramic", "glass material"]),
        "laptop" => ([0.33, 0.23, 0.03], &["metal", "plastic"]),
        "newspaper" => ([0.3, 0.4, 0.01], &[]),
        "candle" => ([0.07, 0.07, 0.12], &[]),
        "bowl" => (
            [0.16, 0.16, 0.08],
            &["ceramic", "glass material", "wooden", "plastic"],
        ),
        "pillow" => ([0.5, 0.35, 0.15], &["fabric", "leather"]),
        "house plant" => ([0.35, 0.35, 0.6], &["ceramic", "plastic"]),
        "garbage can" => ([0.3, 0.3, 0.45], &["metal", "plastic"]),
        "television" => ([1.0, 0.1, 0.6], &["plastic", "metal"]),
        "box" => ([0.3, 0.25, 0.2], &["plastic", "wooden"]),
        "statue" => ([0.12, 0.12, 0.3], &["stone", "metal", "ceramic", "marble"]),
        "coffee machine" => ([0.25, 0.35, 0.35], &["metal", "plastic"]),
        "toaster" => ([0.28, 0.18, 0.2], &["metal", "plastic"]),
        "kettle" => ([0.2, 0.16, 0.25], &["metal", "plastic", "glass material"]),
        "microwave" => ([0.5, 0.35, 0.3], &["metal", "plastic"]),
        "plate" => ([0.25, 0.25, 0.02], &["ceramic", "plastic"]),
        "bottle" | "wine bottle" => ([0.08, 0.08, 0.3], &["glass material", "plastic"]),
        "sink" => ([0.55, 0.45, 0.2], &["metal", "ceramic"]),
        "knife" | "fork" | "spoon" => ([0.03, 0.2, 0.02], &["metal", "plastic", "wooden"]),
        "bread" => ([0.25, 0.12, 0.1], &[]),
        "apple" | "tomato" => ([0.08, 0.08, 0.08], &[]),
        "egg" => ([0.05, 0.05, 0.06], &[]),
        "lettuce" => ([0.18, 0.18, 0.15], &[]),
        "pan" => ([0.3, 0.45, 0.06], &["metal"]),
        "pot" => ([0.25, 0.25, 0.18], &["metal", "ceramic"]),
        "cell phone" => ([0.08, 0.15, 0.01], &["plastic", "metal"]),
        "teddy bear" => ([0.25, 0.2, 0.35], &["fabric"]),
        "alarm clock" => ([0.15, 0.08, 0.12], &["plastic", "metal"]),
        "desk lamp" => ([0.2, 0.2, 0.45], &["metal", "plastic"]),
        "pen" => ([0.015, 0.15, 0.015], &["plastic", "metal"]),
        "monitor" => ([0.6, 0.2, 0.45], &["plastic", "metal"]),
        "keyboard" => ([0.45, 0.15, 0.03], &["plastic"]),
        "mouse" => ([0.07, 0.11, 0.04], &["plastic"]),
        "cloth" | "towel" => ([0.4, 0.3, 0.06], &["fabric"]),
        "soap bottle" | "spray bottle" => ([0.08, 0.08, 0.22], &["plastic"]),
        "tissue box" => ([0.24, 0.12, 0.1], &[]),
        "toothbrush" => ([0.02, 0.19, 0.02], &["plastic"]),
        "toilet paper" => ([0.11, 0.11, 0.1], &[]),
        "plunger" | "scrub brush" => ([0.15, 0.15, 0.45], &["plastic", "wooden"]),
        "basket" => ([0.45, 0.35, 0.3], &["plastic", "fabric", "wooden"]),
        _ => ([0.15, 0.15, 0.15], &[]),
    }
}

const COLOURS: &[&str] = &[
    "red", "blue", "green", "yellow", "white", "black", "brown", "gray", "pink", "purple",
];

/// "a red ceramic mug": a colour, sometimes a material, then the category.
pub(crate) fn caption(rng: &mut ChaCha8Rng, category: &str, materials: &[&str]) -> String {
    let colour = COLOURS[rng.random_range(0..COLOURS.len())];
    let material = if !materials.is_empty() && rng.random_bool(0.7) {
        let m = materials[rng.random_range(0..materials.len())];
        format!("{} ", m.trim_end_matches(" material"))
    } else {
        String::new()
    };
    format!("a {colour} {material}{category}")
}

/// Floor-footprint rectangle `[x0, y0, x1, y1]` of an axis-aligned box (yaw multiple of 90°).
fn footprint_aabb(o: &Object) -> [f64; 4] {
    let f = o.footprint();
    let xs = f.iter().map(|p| p[0]);
    let ys = f.iter().map(|p| p[1]);
    [
        xs.clone().fold(f64::INFINITY, f64::min),
        ys.clone().fold(f64::INFINITY, f64::min),
        xs.fold(f64::NEG_INFINITY, f64::max),
        ys.fold(f64::NEG_INFINITY, f64::max),
    ]
}

fn overlaps(a: [f64; 4], b: [f64; 4], gap: f64) -> bool {
    a[0] < b[2] + gap && b[0] < a[2] + gap && a[1] < b[3] + gap && b[1] < a[3] + gap
}

/// Appends an object with the next dense id, every coordinate rounded to the millimetre.
fn push_object(scene: &mut Scene, o: Object) -> u32 {
    let id = scene.objects.len() as u32;
    scene.objects.push(Object {
        id,
        center: o.center.map(round3),
        size: o.size.map(round3),
        yaw_rad: round3(o.yaw_rad),
        ..o
    });
    id
}

/// Places 2–6 supporters in a room and 0–4 regular objects around each, none of them in a
/// door's free rectangle (`zones`, of every door of the scene).
fn furnish_room(
    rng: &mut ChaCha8Rng,
    scene: &mut Scene,
    room: u32,
    r: &Rect,
    room_type: &str,
    cfg: &GenerateConfig,
    zones: &[DoorZone],
) {
    let kinds = supporter_kinds(room_type);
    let inset = cfg.wall_thickness_m / 2.0 + 0.02;
    let inner = Rect {
        x0: r.x0 + inset,
        y0: r.y0 + inset,
        x1: r.x1 - inset,
        y1: r.y1 - inset,
    };
    let max_count = kinds.len().min(6).min(2 + (r.area() / 6.0) as usize);
    let count = rng.random_range(2..=max_count.max(2));
    // The defining furniture first, then a seeded choice of the rest (with repeats allowed for
    // chairs, which a room may have several of).
    let mut chosen: Vec<usize> = vec![0];
    let mut rest: Vec<usize> = (1..kinds.len()).collect();
    while chosen.len() < count && !rest.is_empty() {
        let k = rng.random_range(0..rest.len());
        chosen.push(rest.remove(k));
    }
    let door_keepout: Vec<[f64; 2]> = scene
        .doors
        .iter()
        .filter(|d| d.rooms.contains(&room))
        .map(|d| d.position)
        .collect();
    let mut placed: Vec<[f64; 4]> = Vec::new();
    let mut n_supporters = 0;
    // When a piece does not fit, the unchosen kinds stand in, so every room gets `count`.
    for k in chosen.into_iter().chain(rest) {
        if n_supporters == count {
            break;
        }
        let kind = &kinds[k];
        let jitter = |rng: &mut ChaCha8Rng, v: f64| v * rng.random_range(0.9..1.1);
        let size = [
            jitter(rng, kind.size[0]),
            jitter(rng, kind.size[1]),
            jitter(rng, kind.size[2]),
        ];
        let mut spot = None;
        for _ in 0..60 {
            let (cx, cy, yaw) = match kind.place {
                Place::Wall => {
                    // Side 0: bottom (y0) wall, object faces +y; 1: right, 2: top, 3: left.
                    let side = rng.random_range(0..4);
                    let (along, depth) = (size[0], size[1]);
                    match side {
                        0 => (
                            rng.random_range(
                                inner.x0 + along / 2.0
                                    ..(inner.x1 - along / 2.0).max(inner.x0 + along / 2.0 + 1e-6),
                            ),
                            inner.y0 + depth / 2.0,
                            0.0,
                        ),
                        1 => (
                            inner.x1 - depth / 2.0,
                            rng.random_range(
                                inner.y0 + along / 2.0
                                    ..(inner.y1 - along / 2.0).max(inner.y0 + along / 2.0 + 1e-6),
                            ),
                            std::f64::consts::FRAC_PI_2,
                        ),
                        2 => (
                            rng.random_range(
                                inner.x0 + along / 2.0
                                    ..(inner.x1 - along / 2.0).max(inner.x0 + along / 2.0 + 1e-6),
                            ),
                            inner.y1 - depth / 2.0,
                            std::f64::consts::PI,
                        ),
                        _ => (
                            inner.x0 + depth / 2.0,
                            rng.random_range(
                                inner.y0 + along / 2.0
                                    ..(inner.y1 - along / 2.0).max(inner.y0 + along / 2.0 + 1e-6),
                            ),
                            -std::f64::consts::FRAC_PI_2,
                        ),
                    }
                }
                Place::Center => {
                    let (mx, my) = ((inner.x0 + inner.x1) / 2.0, (inner.y0 + inner.y1) / 2.0);
                    let yaw = if rng.random_bool(0.5) {
                        0.0
                    } else {
                        std::f64::consts::FRAC_PI_2
                    };
                    (
                        mx + rng.random_range(-0.6..0.6),
                        my + rng.random_range(-0.6..0.6),
                        yaw,
                    )
                }
                Place::Any => {
                    let m = size[0].max(size[1]) / 2.0 + 0.05;
                    let yaw = f64::from(rng.random_range(0..4u8)) * std::f64::consts::FRAC_PI_2;
                    if inner.w() <= 2.0 * m || inner.h() <= 2.0 * m {
                        continue;
                    }
                    (
                        rng.random_range(inner.x0 + m..inner.x1 - m),
                        rng.random_range(inner.y0 + m..inner.y1 - m),
                        yaw,
                    )
                }
            };
            let candidate = Object {
                id: 0,
                category: String::new(),
                caption: String::new(),
                center: [cx, cy, size[2] / 2.0],
                size,
                yaw_rad: yaw,
                room,
                support: None,
            };
            let fp = footprint_aabb(&candidate);
            let inside = fp[0] >= inner.x0 - 1e-6
                && fp[1] >= inner.y0 - 1e-6
                && fp[2] <= inner.x1 + 1e-6
                && fp[3] <= inner.y1 + 1e-6;
            // Keep 0.6 m free around furniture so a robot (radius ≈ 0.2 m) can pass, and 1.1 m
            // around doors.
            let clear = !placed.iter().any(|p| overlaps(*p, fp, 0.6));
            let door_clear = door_keepout.iter().all(|d| {
                let dx = (d[0] - d[0].clamp(fp[0], fp[2])).abs();
                let dy = (d[1] - d[1].clamp(fp[1], fp[3])).abs();
                (dx * dx + dy * dy).sqrt() > 1.1
            });
            // The old test above is a circle around the centres of this room's doors; the free
            // rectangle of every door (oriented footprint) is the guarantee. Both are kept so
            // that a world whose furniture kept clear of its doors stays byte for byte the same.
            let xy = |v: [f64; 3]| [v[0], v[1]];
            if inside
                && clear
                && door_clear
                && !blocks_door(zones, xy(candidate.center), xy(candidate.size), yaw)
            {
                spot = Some(candidate);
                break;
            }
        }
        let Some(sup) = spot else { continue };
        n_supporters += 1;
        placed.push(footprint_aabb(&sup));
        let caption = caption(rng, kind.category, kind.materials);
        let sid = push_object(
            scene,
            Object {
                category: kind.category.to_string(),
                caption,
                ..sup
            },
        );
        place_regulars(rng, scene, sid, kind, &inner, &mut placed, zones);
    }
}

/// Regular objects on, inside and next to one supporter (0–4 of them, most often 1–3), none of
/// them in a door's free rectangle (`zones`).
fn place_regulars(
    rng: &mut ChaCha8Rng,
    scene: &mut Scene,
    sid: u32,
    kind: &SupporterKind,
    inner: &Rect,
    placed: &mut Vec<[f64; 4]>,
    zones: &[DoorZone],
) {
    let sup = scene.objects[sid as usize].clone();
    let n = [0usize, 1, 1, 2, 2, 2, 3, 3, 4][rng.random_range(0..9)];
    let mut on_top: Vec<[f64; 4]> = Vec::new();
    let mut inside_level: Vec<[f64; 4]> = Vec::new();
    for _ in 0..n {
        let mut options: Vec<(Relation, &str)> = Vec::new();
        options.extend(kind.on.iter().map(|c| (Relation::On, *c)));
        options.extend(kind.inside.iter().map(|c| (Relation::Inside, *c)));
        options.extend(kind.next_to.iter().map(|c| (Relation::NextTo, *c)));
        if options.is_empty() {
            return;
        }
        let (relation, category) = options[rng.random_range(0..options.len())];
        let (base, materials) = regular_kind(category);
        let size = base.map(|v| v * rng.random_range(0.85..1.15));
        let (s, c) = sup.yaw_rad.sin_cos();
        let local_to_world =
            |u: f64, v: f64| [sup.center[0] + c * u - s * v, sup.center[1] + s * u + c * v];
        let half_sup = [sup.size[0] / 2.0, sup.size[1] / 2.0];
        let r_obj = size[0].max(size[1]) / 2.0;
        let mut found = None;
        for _ in 0..30 {
            let mut spot = None;
            match relation {
                Relation::On | Relation::Inside => {
                    let mx = half_sup[0] - r_obj - 0.02;
                    let my = half_sup[1] - r_obj - 0.02;
                    if mx <= 0.0 || my <= 0.0 {
                        break;
                    }
                    let (u, v) = (rng.random_range(-mx..mx), rng.random_range(-my..my));
                    let xy = local_to_world(u, v);
                    let z = if relation == Relation::On {
                        sup.top_z() + size[2] / 2.0
                    } else {
                        let bottom = sup.center[2] - sup.size[2] / 2.0 + 0.05;
                        let top = sup.top_z() - 0.05 - size[2];
                        if top <= bottom {
                            break;
                        }
                        // Shelves every 0.4 m: rest the object on one of them.
                        let levels = (((top - bottom) / 0.4).floor() as usize).max(1);
                        bottom + 0.4 * rng.random_range(0..levels) as f64 + size[2] / 2.0
                    };
                    let fp = [xy[0] - r_obj, xy[1] - r_obj, xy[0] + r_obj, xy[1] + r_obj];
                    let list = if relation == Relation::On {
                        &on_top
                    } else {
                        &inside_level
                    };
                    if !list.iter().any(|p| overlaps(*p, fp, 0.01)) {
                        spot = Some(([xy[0], xy[1], z], fp));
                    }
                }
                Relation::NextTo => {
                    let side = rng.random_range(0..4);
                    let gap = rng.random_range(0.1..0.3);
                    let (u, v) = match side {
                        0 => (
                            half_sup[0] + gap + r_obj,
                            rng.random_range(-half_sup[1]..half_sup[1]),
                        ),
                        1 => (
                            -(half_sup[0] + gap + r_obj),
                            rng.random_range(-half_sup[1]..half_sup[1]),
                        ),
                        2 => (
                            rng.random_range(-half_sup[0]..half_sup[0]),
                            half_sup[1] + gap + r_obj,
                        ),
                        _ => (
                            rng.random_range(-half_sup[0]..half_sup[0]),
                            -(half_sup[1] + gap + r_obj),
                        ),
                    };
                    let xy = local_to_world(u, v);
                    let fp = [xy[0] - r_obj, xy[1] - r_obj, xy[0] + r_obj, xy[1] + r_obj];
                    let inside_room = fp[0] >= inner.x0
                        && fp[1] >= inner.y0
                        && fp[2] <= inner.x1
                        && fp[3] <= inner.y1;
                    let own = footprint_aabb(&sup);
                    let free = placed
                        .iter()
                        .filter(|p| **p != own)
                        .all(|p| !overlaps(*p, fp, 0.05));
                    if inside_room && free {
                        spot = Some(([xy[0], xy[1], size[2] / 2.0], fp));
                    }
                }
            }
            // The yaw is drawn once a spot fits, then the oriented footprint must keep clear of
            // the doors; else the next try (the draws are those of a world without the rule
            // wherever no object came near a door).
            if let Some((center, fp)) = spot {
                let yaw = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
                if !blocks_door(zones, [center[0], center[1]], [size[0], size[1]], yaw) {
                    found = Some((center, fp, yaw));
                    break;
                }
            }
        }
        let Some((center, fp, yaw)) = found else {
            continue;
        };
        match relation {
            Relation::On => on_top.push(fp),
            Relation::Inside => inside_level.push(fp),
            Relation::NextTo => placed.push(fp),
        }
        let caption = caption(rng, category, materials);
        let support = Some(Support {
            parent: sid,
            relation,
        });
        let object = Object {
            id: 0,
            category: category.to_string(),
            caption,
            center,
            size,
            yaw_rad: yaw,
            room: sup.room,
            support,
        };
        push_object(scene, object);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generated_apartments_are_valid_and_varied() {
        for seed in 0..20 {
            let s = generate_apartment(seed, &GenerateConfig::default()).unwrap();
            s.validate().unwrap_or_else(|e| panic!("seed {seed}: {e}"));
            assert!(
                (4..=10).contains(&s.rooms.len()),
                "seed {seed}: {} rooms",
                s.rooms.len()
            );
            assert_eq!(
                s.source,
                format!("generated seed={seed} rooms={}", s.rooms.len())
            );
            assert!(
                s.doors.len() >= s.rooms.len() - 1,
                "seed {seed}: rooms not all joined"
            );
            for r in &s.rooms {
                let sup = s
                    .objects
                    .iter()
                    .filter(|o| o.room == r.id && o.support.is_none())
                    .count();
                assert!(
                    (2..=6).contains(&sup),
                    "seed {seed} room {} ({}) has {sup} supporters",
                    r.id,
                    r.room_type
                );
            }
        }
    }

    #[test]
    fn rooms_are_connected_through_doors() {
        for seed in 0..20 {
            let s = generate_apartment(seed, &GenerateConfig::default()).unwrap();
            let mut seen = vec![false; s.rooms.len()];
            let mut stack = vec![0usize];
            while let Some(r) = stack.pop() {
                if std::mem::replace(&mut seen[r], true) {
                    continue;
                }
                for d in &s.doors {
                    if d.rooms[0] as usize == r {
                        stack.push(d.rooms[1] as usize);
                    } else if d.rooms[1] as usize == r {
                        stack.push(d.rooms[0] as usize);
                    }
                }
            }
            assert!(
                seen.iter().all(|v| *v),
                "seed {seed}: a room is unreachable"
            );
        }
    }

    #[test]
    fn categories_repeat_and_are_in_the_vocabulary() {
        let table = opg_core::query::bundled::minilm();
        let mut repeated = 0;
        for seed in 0..5 {
            let s = generate_apartment(seed, &GenerateConfig::default()).unwrap();
            let mut counts = std::collections::BTreeMap::new();
            for o in &s.objects {
                assert!(
                    table.get(&o.category).is_some(),
                    "{} not in the table",
                    o.category
                );
                *counts.entry(o.category.as_str()).or_insert(0) += 1;
            }
            for r in &s.rooms {
                assert!(
                    table.get(&r.room_type).is_some(),
                    "{} not in the table",
                    r.room_type
                );
            }
            repeated += counts.values().filter(|c| **c >= 2).count();
        }
        assert!(
            repeated >= 10,
            "categories should repeat across rooms/supporters; {repeated} repeats"
        );
    }

    #[test]
    fn regular_objects_rest_where_they_say() {
        let s = generate_apartment(7, &GenerateConfig::default()).unwrap();
        for o in s.objects.iter().filter(|o| o.support.is_some()) {
            let sp = o.support.unwrap();
            let p = s.object(sp.parent).unwrap();
            let bottom = o.center[2] - o.size[2] / 2.0;
            match sp.relation {
                Relation::On => assert!(
                    (bottom - p.top_z()).abs() < 0.01,
                    "{} not on {}",
                    o.category,
                    p.category
                ),
                Relation::Inside => assert!(
                    bottom >= p.center[2] - p.size[2] / 2.0 && o.top_z() <= p.top_z() + 1e-6
                ),
                Relation::NextTo => assert!(bottom.abs() < 0.01),
            }
        }
    }

    #[test]
    fn same_seed_same_bytes_other_seed_other_world() {
        let a = generate_apartment(3, &GenerateConfig::default())
            .unwrap()
            .to_json();
        let b = generate_apartment(3, &GenerateConfig::default())
            .unwrap()
            .to_json();
        let c = generate_apartment(4, &GenerateConfig::default())
            .unwrap()
            .to_json();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn office_floor_with_many_rooms() {
        for n in [1, 2, 3, 12, 60] {
            let s = generate_apartment(
                1,
                &GenerateConfig {
                    rooms: Some(n),
                    ..Default::default()
                },
            )
            .unwrap();
            s.validate().unwrap();
            assert_eq!(s.rooms.len(), n as usize);
        }
    }

    #[test]
    fn rejects_bad_room_count() {
        assert!(
            generate_apartment(
                1,
                &GenerateConfig {
                    rooms: Some(0),
                    ..Default::default()
                }
            )
            .is_err()
        );
    }
}
