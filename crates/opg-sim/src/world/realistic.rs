//! Realistic floor plans (evaluation.md, "Worlds", "Realistic worlds"): a corridor spine with
//! rooms on both sides, a hallway branching off it, a staircase landing at one end, a garage at
//! an outer side, an open-plan living / dining / kitchen block whose parts are joined by 1.5–3 m
//! openings without a door, L-shaped rooms (a walk-in closet cut out of a bedroom corner, a
//! stepped wall between two rooms) and a diagonal corner wall. Object density runs from one
//! object (a corridor, a closet) to cluttered rooms, free-standing furniture blocks straight lines
//! inside rooms, and every door and opening keeps 0.8 m deep free rectangles on both sides.
//!
//! Openings are `doors[]` entries like the doors (a gap between wall segments joining two
//! rooms), as ProcTHOR's open boundaries already are (docs/scene-format.md, "Doors and
//! openings"); they are 1.5–3 m wide where doors are 0.7–1.0 m.
//!
//! Same seed and configuration → the same scene, byte for byte (sequential, millimetre rounding).
//!
//! These worlds were the test of issue 19: on them (measured 2026-12-23) the object–path graph
//! split at the narrowest doors (the mapped walls narrow a 0.70–0.75 m door by 0.1–0.2 m) and
//! the room labeller, knowing seven room types, could not name a corridor, staircase or garage.
//! The path graph now opens narrow passages (`opg_core::path_graph`, docs/path-graph.md) and
//! the labeller answers from an open list with priors counted over seeds 1001–1100 of this
//! generator (never the evaluation seeds 1–8; docs/scene-graph.md).
//!
//! The supporter and regular-object tables are copied from [`super::generate`] (private there,
//! and that file is being changed elsewhere) and extended with the new room types.

use super::generate::{GenerateError, caption};
use super::scene::{Door, Object, Relation, Room, Scene, Support, Wall};
use crate::trajectory::FreeGrid;
use opg_core::geometry::{point_in_polygon, point_segment_distance, polygon_signed_area};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};

/// Settings of the realistic generator; `Default` gives the worlds of the evaluation set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RealisticConfig {
    /// Wall thickness (m).
    pub wall_thickness_m: f64,
    /// Wall height (m).
    pub wall_height_m: f64,
    /// Robot radius (m) that must reach every room past the furniture.
    pub robot_radius_m: f64,
}

impl Default for RealisticConfig {
    fn default() -> Self {
        RealisticConfig {
            wall_thickness_m: 0.1,
            wall_height_m: 2.5,
            robot_radius_m: 0.2,
        }
    }
}

/// Door widths (m) of generated realistic worlds.
pub const DOOR_WIDTH_M: (f64, f64) = (0.7, 1.0);
/// Widths (m) of the openings (no door) between the parts of an open-plan area.
pub const OPENING_WIDTH_M: (f64, f64) = (1.5, 3.0);
/// Depth (m) of the free rectangle kept on each side of a door or opening.
pub const DOOR_CLEARANCE_M: f64 = 0.8;
/// Seeds of the evaluation set `realistic` ([`realistic_set`]).
pub const REALISTIC_SEEDS: [u64; 8] = [1, 2, 3, 4, 5, 6, 7, 8];

/// The evaluation set: one scene per seed of [`REALISTIC_SEEDS`], named `realistic:seed=S`.
pub fn realistic_set() -> Result<Vec<(String, Scene)>, GenerateError> {
    REALISTIC_SEEDS
        .iter()
        .map(|&s| {
            Ok((
                format!("realistic:seed={s}"),
                generate_realistic(s, &RealisticConfig::default())?,
            ))
        })
        .collect()
}

/// Generates a realistic floor plan from a seed.
///
/// # Arguments
/// * `seed` — the only source of randomness.
/// * `cfg` — wall sizes and the robot radius that must reach every room.
///
/// # Returns
/// A valid [`Scene`] named `realistic-<seed>` with at least 14 rooms (15–18 over the
/// evaluation seeds).
///
/// # Complexity
/// O(R·W + K·C) for R rooms, W walls, K furniture removals (rarely any) and C grid cells of
/// the reachability check.
///
/// # Example
/// ```
/// use opg_sim::world::realistic::{RealisticConfig, generate_realistic};
/// let s = generate_realistic(1, &RealisticConfig::default()).unwrap();
/// assert!(s.rooms.iter().any(|r| r.room_type == "corridor"));
/// ```
pub fn generate_realistic(seed: u64, cfg: &RealisticConfig) -> Result<Scene, GenerateError> {
    if !(cfg.wall_thickness_m > 0.0 && cfg.wall_thickness_m <= 0.3 && cfg.wall_height_m > 0.0) {
        return Err(GenerateError::Config(
            "wall_thickness_m must be in (0, 0.3] m and wall_height_m > 0".into(),
        ));
    }
    if !(0.0..=0.3).contains(&cfg.robot_radius_m) {
        return Err(GenerateError::Config(
            "robot_radius_m must be in [0, 0.3] m: a 0.7 m door must let the robot through".into(),
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let plan = floor_plan(&mut rng);
    let mut scene = Scene::new(
        format!("realistic-{seed}"),
        format!("generated style=realistic seed={seed}"),
    );
    scene.wall_height_m = cfg.wall_height_m;
    for (i, r) in plan.rooms.iter().enumerate() {
        scene.rooms.push(Room {
            id: i as u32,
            room_type: r.room_type.to_string(),
            polygon: r.polygon.clone(),
        });
    }
    scene.doors = plan.doors.iter().map(|d| d.door.clone()).collect();
    scene.walls = build_walls(&scene.rooms, &scene.doors, cfg.wall_thickness_m);
    let keepouts: Vec<[[f64; 2]; 4]> = plan.doors.iter().map(door_keepout).collect();
    let mut groups: Vec<Vec<Group>> = Vec::new();
    for (i, r) in plan.rooms.iter().enumerate() {
        groups.push(furnish(&mut rng, &scene, i as u32, r, &keepouts, cfg));
    }
    // Furniture placement keeps gaps a robot fits through, but a chain of pieces can still
    // close a pocket: such a room is furnished again from a derived seed, and after a few tries
    // loses its last-placed pieces until the robot reaches it.
    let mut tries = vec![0u64; groups.len()];
    for _ in 0..128 {
        assemble(&mut scene, &groups);
        let bad = poorly_reached_rooms(&scene, cfg.robot_radius_m);
        let Some(&room) = bad.first() else { break };
        let i = room as usize;
        tries[i] += 1;
        if tries[i] <= 8 {
            let mut again = ChaCha8Rng::seed_from_u64(seed ^ (room as u64) << 32 ^ tries[i]);
            groups[i] = furnish(&mut again, &scene, room, &plan.rooms[i], &keepouts, cfg);
        } else if groups[i].pop().is_none() {
            break;
        }
    }
    assemble(&mut scene, &groups);
    Ok(scene)
}

fn round3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// On a 5 cm grid.
fn snap(v: f64) -> f64 {
    round3((v / 0.05).round() * 0.05)
}

fn range(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    snap(rng.random_range(lo..hi))
}

/// A room of the plan (polygon counter-clockwise).
struct PlanRoom {
    room_type: &'static str,
    polygon: Vec<[f64; 2]>,
}

/// A door or opening of the plan with the direction of the wall it is cut into.
struct PlanDoor {
    door: Door,
    wall_dir: [f64; 2],
}

struct Plan {
    rooms: Vec<PlanRoom>,
    doors: Vec<PlanDoor>,
}

fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<[f64; 2]> {
    vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
}

impl Plan {
    fn room(&mut self, room_type: &'static str, mut polygon: Vec<[f64; 2]>) -> usize {
        for p in &mut polygon {
            *p = p.map(round3);
        }
        if polygon_signed_area(&polygon) < 0.0 {
            polygon.reverse();
        }
        self.rooms.push(PlanRoom { room_type, polygon });
        self.rooms.len() - 1
    }

    /// A door (or opening) between rooms `a` and `b` on their shared segment `p0`–`p1`, of a
    /// width drawn from `widths` that leaves `margin` of wall at both ends. `false` when the
    /// segment is too short.
    #[allow(clippy::too_many_arguments)]
    fn door(
        &mut self,
        rng: &mut ChaCha8Rng,
        a: usize,
        b: usize,
        p0: [f64; 2],
        p1: [f64; 2],
        widths: (f64, f64),
        margin: f64,
    ) -> bool {
        let len = ((p1[0] - p0[0]).powi(2) + (p1[1] - p0[1]).powi(2)).sqrt();
        let w = range(rng, widths.0, widths.1).min(((len - 2.0 * margin) / 0.05).floor() * 0.05);
        let w = round3(w);
        if w < widths.0 - 1e-9 {
            return false;
        }
        let (lo, hi) = (margin + w / 2.0, len - margin - w / 2.0);
        let t = if hi - lo > 0.05 {
            snap(rng.random_range(lo..hi)).clamp(lo, hi)
        } else {
            (lo + hi) / 2.0
        };
        let dir = [(p1[0] - p0[0]) / len, (p1[1] - p0[1]) / len];
        let position = [p0[0] + dir[0] * t, p0[1] + dir[1] * t].map(round3);
        let id = self.doors.len() as u32;
        self.doors.push(PlanDoor {
            door: Door {
                id,
                position,
                width_m: w,
                rooms: vec![a as u32, b as u32],
            },
            wall_dir: dir,
        });
        true
    }

    /// A door on the first shared segment that fits one.
    fn door_on_any(
        &mut self,
        rng: &mut ChaCha8Rng,
        a: usize,
        b: usize,
        segments: &[([f64; 2], [f64; 2])],
    ) -> bool {
        segments
            .iter()
            .any(|&(p0, p1)| self.door(rng, a, b, p0, p1, DOOR_WIDTH_M, 0.3))
    }
}

/// Kinds of bay (a slice of a row, from the corridor to the outer wall).
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Bay {
    /// One room.
    Single(&'static str),
    /// A bedroom with a walk-in closet cut out of its far corner (both L-shaped / small).
    BedroomCloset,
    /// A near room by the corridor and a far room behind it, split by a straight or stepped
    /// wall; the far room is entered from the hallway beside it or through the near room.
    Split(&'static str, &'static str),
}

/// The floor plan: rows of bays below and above a corridor running along x.
///
/// ```text
///            upper row:  lobby | living ~ dining ~ kitchen | bays …      (~ = opening)
/// staircase  corridor ─────────────────────────────────────────────
///            lower row:  bay | hallway (toilet at its end) | bay | bays … | garage
/// ```
fn floor_plan(rng: &mut ChaCha8Rng) -> Plan {
    let mut plan = Plan {
        rooms: Vec::new(),
        doors: Vec::new(),
    };
    let cw = range(rng, 1.2, 1.6);
    let d1 = range(rng, 6.2, 7.0);
    let d2 = range(rng, 4.4, 5.4);
    let (yc0, yc1) = (d1, round3(d1 + cw));
    let ytop = round3(yc1 + d2);

    // Lower row widths: bay 0, the hallway, bay 2, 1–2 more bays, the garage.
    let hall_w = range(rng, 1.3, 1.5);
    let mut lower: Vec<(f64, Bay)> = Vec::new();
    let near_types = ["bathroom", "laundry room", "home office", "storage room"];
    let far_types = ["bedroom", "home office", "bedroom"];
    let pick = |rng: &mut ChaCha8Rng, v: &[&'static str]| v[rng.random_range(0..v.len())];
    let b0 = Bay::Split(pick(rng, &near_types), pick(rng, &far_types));
    lower.push((range(rng, 3.0, 3.8), b0));
    lower.push((hall_w, Bay::Single("hallway")));
    let b2 = Bay::Split(pick(rng, &near_types), pick(rng, &far_types));
    lower.push((range(rng, 3.0, 3.8), b2));
    lower.push((range(rng, 3.0, 3.8), Bay::BedroomCloset));
    if rng.random_bool(0.5) {
        let t = pick(
            rng,
            &["laundry room", "bathroom", "home office", "storage room"],
        );
        lower.push((range(rng, 2.4, 3.2), Bay::Single(t)));
    }
    lower.push((range(rng, 3.0, 3.6), Bay::Single("garage")));
    let length: f64 = round3(lower.iter().map(|b| b.0).sum());

    let corridor = plan.room("corridor", rect(0.0, yc0, length, yc1));

    // Staircase landing at the corridor's west end, also reached from the lobby (a loop).
    let ws = range(rng, 2.2, 2.8);
    let st_lo = round3(yc0 - 1.4);
    let st_hi = round3(yc1 + 1.9);
    let stairs = plan.room("staircase", rect(-ws, st_lo, 0.0, st_hi));
    plan.door(
        rng,
        corridor,
        stairs,
        [0.0, yc0],
        [0.0, yc1],
        DOOR_WIDTH_M,
        0.15,
    );

    // Lower row.
    let mut x = 0.0;
    let mut hallway: Option<(usize, f64, f64, f64)> = None; // room, x0, x1, y of its end room
    let mut pending_far: Vec<(usize, f64, f64, f64)> = Vec::new(); // far rooms that need a door
    let n_lower = lower.len();
    for (k, &(w, bay)) in lower.iter().enumerate() {
        let (x0, x1) = (round3(x), round3(x + w));
        x += w;
        match bay {
            Bay::Single("hallway") => {
                let yh = range(rng, 1.7, 2.0);
                let h = plan.room("hallway", rect(x0, yh, x1, yc0));
                let t = plan.room("toilet", rect(x0, 0.0, x1, yh));
                plan.door(rng, h, corridor, [x0, yc0], [x1, yc0], DOOR_WIDTH_M, 0.15);
                plan.door(rng, t, h, [x0, yh], [x1, yh], DOOR_WIDTH_M, 0.2);
                hallway = Some((h, x0, x1, yh));
                // The far room of the bay before the hallway waits for it.
                for (far, fx0, fx1, ys) in pending_far.drain(..) {
                    let (hx, _) = if (fx1 - x0).abs() < 1e-6 {
                        (x0, fx0)
                    } else {
                        (x1, fx1)
                    };
                    if !plan.door(rng, far, h, [hx, yh], [hx, ys], DOOR_WIDTH_M, 0.3) {
                        unreachable_far(&mut plan, rng, far);
                    }
                }
            }
            Bay::Single(t) => {
                let r = plan.room(t, rect(x0, 0.0, x1, yc0));
                plan.door(rng, r, corridor, [x0, yc0], [x1, yc0], DOOR_WIDTH_M, 0.3);
            }
            Bay::BedroomCloset => {
                let west = rng.random_bool(0.5);
                let (bed, _) = bedroom_closet(&mut plan, rng, x0, x1, yc0, 0.0, west);
                plan.door(rng, bed, corridor, [x0, yc0], [x1, yc0], DOOR_WIDTH_M, 0.3);
            }
            Bay::Split(near_t, far_t) => {
                let dn = range(rng, 2.2, 2.8);
                let ys = round3(yc0 - dn);
                // Bay 0 gets the diagonal corner wall at the building's south-west corner;
                // others a stepped wall now and then.
                let step = k != 0 && rng.random_bool(0.6);
                let (near, far, ys_left, ys_right) = if step {
                    let xm = snap((x0 + x1) / 2.0 + rng.random_range(-0.3..0.3));
                    let dy = range(rng, 0.6, 0.9);
                    let (yl, yr) = if rng.random_bool(0.5) {
                        (ys, ys - dy)
                    } else {
                        (ys - dy, ys)
                    };
                    let near = plan.room(
                        near_t,
                        vec![[x0, yl], [xm, yl], [xm, yr], [x1, yr], [x1, yc0], [x0, yc0]],
                    );
                    let far = plan.room(
                        far_t,
                        vec![[x0, 0.0], [x1, 0.0], [x1, yr], [xm, yr], [xm, yl], [x0, yl]],
                    );
                    (near, far, yl, yr)
                } else {
                    let near = plan.room(near_t, rect(x0, ys, x1, yc0));
                    let mut fp = rect(x0, 0.0, x1, ys);
                    if k == 0 {
                        fp = chamfer(fp, 0, range(rng, 1.0, 1.6));
                    }
                    let far = plan.room(far_t, fp);
                    (near, far, ys, ys)
                };
                plan.door(rng, near, corridor, [x0, yc0], [x1, yc0], DOOR_WIDTH_M, 0.3);
                match hallway {
                    Some((h, _, hx1, yh)) if (hx1 - x0).abs() < 1e-6 => {
                        if !plan.door(rng, far, h, [x0, yh], [x0, ys_left], DOOR_WIDTH_M, 0.3) {
                            unreachable_far(&mut plan, rng, far);
                        }
                    }
                    _ if k + 1 < n_lower && lower[k + 1].1 == Bay::Single("hallway") => {
                        pending_far.push((far, x0, x1, ys_right));
                    }
                    _ => {
                        // Through the near room: on the longer straight part of the split.
                        let segs = split_segments(&plan, near, far);
                        if !plan.door_on_any(rng, near, far, &segs) {
                            unreachable_far(&mut plan, rng, far);
                        }
                    }
                }
            }
        }
    }

    // Upper row: lobby, the open-plan block, then bays to the corridor's length.
    let mut x = 0.0;
    let lobby_w = range(rng, 2.4, 3.0);
    let lobby = plan.room("lobby", rect(0.0, yc1, lobby_w, ytop));
    plan.door(
        rng,
        lobby,
        corridor,
        [0.0, yc1],
        [lobby_w, yc1],
        DOOR_WIDTH_M,
        0.3,
    );
    plan.door(
        rng,
        lobby,
        stairs,
        [0.0, yc1],
        [0.0, st_hi],
        DOOR_WIDTH_M,
        0.15,
    );
    x += lobby_w;
    let three = rng.random_bool(0.75);
    let mut parts: Vec<(&'static str, f64)> = vec![("living room", range(rng, 4.0, 5.5))];
    if three {
        parts.push(("dining room", range(rng, 3.0, 3.6)));
    }
    parts.push(("kitchen", range(rng, 2.8, 3.4)));
    // The rest of the row: bays of 2.6–4.0 m; a short rest widens the kitchen. A lower row
    // shorter than the three parts loses the dining room (two parts always fit: ≤ 11.9 m).
    let used = |parts: &[(&str, f64)]| x + parts.iter().map(|p| p.1).sum::<f64>();
    if used(&parts) > length {
        parts.remove(1);
    }
    let mut rest = round3(length - used(&parts));
    let mut upper_bays: Vec<(f64, Bay)> = Vec::new();
    let pool = [
        Bay::BedroomCloset,
        Bay::Single("bathroom"),
        Bay::Single("home office"),
        Bay::Single("bedroom"),
        Bay::Single("laundry room"),
    ];
    while rest >= 2.6 {
        let w = if rest <= 4.0 {
            rest
        } else {
            range(rng, 2.6, 4.0).min(rest - 2.6).max(2.6)
        };
        let w = round3(w);
        upper_bays.push((w, pool[rng.random_range(0..pool.len())]));
        rest = round3(rest - w);
    }
    if let Some(last) = parts.last_mut() {
        last.1 = round3(last.1 + rest);
    }
    let mut prev: Option<usize> = None;
    let mut open_ids = Vec::new();
    for (t, w) in parts {
        let (x0, x1) = (round3(x), round3(x + w));
        x += w;
        let r = plan.room(t, rect(x0, yc1, x1, ytop));
        if let Some(p) = prev {
            plan.door(rng, p, r, [x0, yc1], [x0, ytop], OPENING_WIDTH_M, 0.5);
        }
        open_ids.push((r, x0, x1));
        prev = Some(r);
    }
    // The living room and the kitchen open onto the corridor: a loop through the block.
    for &(r, x0, x1) in [open_ids[0], open_ids[open_ids.len() - 1]].iter() {
        plan.door(rng, r, corridor, [x0, yc1], [x1, yc1], DOOR_WIDTH_M, 0.3);
    }
    let n_upper = upper_bays.len();
    for (k, &(w, bay)) in upper_bays.iter().enumerate() {
        let (x0, x1) = (round3(x), round3(x + w));
        x += w;
        let last = k + 1 == n_upper;
        match bay {
            Bay::BedroomCloset => {
                // The closet away from the chamfered corner.
                let (bed, _) = bedroom_closet(&mut plan, rng, x0, x1, yc1, ytop, last);
                plan.door(rng, bed, corridor, [x0, yc1], [x1, yc1], DOOR_WIDTH_M, 0.3);
                if last {
                    // The closet is on the west: the diagonal must stay clear of it.
                    let i = plan.rooms.len() - 2;
                    let room_left = x1 - plan.rooms[i + 1].polygon[1][0] - 0.3;
                    let c = range(rng, 1.0, 1.4).min(snap(room_left));
                    if c >= 0.6 {
                        chamfer_room(&mut plan, i, [x1, ytop], c);
                    }
                }
            }
            Bay::Single(t) | Bay::Split(t, _) => {
                let mut poly = rect(x0, yc1, x1, ytop);
                if last {
                    poly = chamfer(poly, 2, range(rng, 1.0, 1.6));
                }
                let r = plan.room(t, poly);
                plan.door(rng, r, corridor, [x0, yc1], [x1, yc1], DOOR_WIDTH_M, 0.3);
            }
        }
    }
    plan
}

/// Cuts corner `k` (0..4 of a [`rect`]) with a diagonal wall of legs `c` (m).
fn chamfer(poly: Vec<[f64; 2]>, k: usize, c: f64) -> Vec<[f64; 2]> {
    let n = poly.len();
    let (prev, p, next) = (poly[(k + n - 1) % n], poly[k], poly[(k + 1) % n]);
    let towards = |q: [f64; 2]| {
        let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
        let l = (dx * dx + dy * dy).sqrt();
        [round3(p[0] + dx / l * c), round3(p[1] + dy / l * c)]
    };
    let mut out = Vec::new();
    for (i, q) in poly.iter().enumerate() {
        if i == k {
            out.push(towards(prev));
            out.push(towards(next));
        } else {
            out.push(*q);
        }
    }
    out
}

/// Chamfers the corner of room `i` at `corner` (if it has one there).
fn chamfer_room(plan: &mut Plan, i: usize, corner: [f64; 2], c: f64) {
    let poly = &plan.rooms[i].polygon;
    if let Some(k) = poly
        .iter()
        .position(|p| (p[0] - corner[0]).abs() < 1e-6 && (p[1] - corner[1]).abs() < 1e-6)
    {
        plan.rooms[i].polygon = chamfer(poly.clone(), k, c);
    }
}

/// A bedroom over `[x0, x1]` from the corridor line `y_corr` to the outer wall `y_out`, with a
/// walk-in closet cut out of the far corner on the west (`west`) or east side. Returns
/// (bedroom, closet); the closet's door is on its side facing the bedroom.
fn bedroom_closet(
    plan: &mut Plan,
    rng: &mut ChaCha8Rng,
    x0: f64,
    x1: f64,
    y_corr: f64,
    y_out: f64,
    west: bool,
) -> (usize, usize) {
    let cwid = range(rng, 1.3, 1.6);
    let cdep = range(rng, 1.6, 1.9);
    let s = if y_out > y_corr { -1.0 } else { 1.0 }; // from the outer wall towards the corridor
    let yc = round3(y_out + s * cdep);
    let (cx0, cx1) = if west {
        (x0, round3(x0 + cwid))
    } else {
        (round3(x1 - cwid), x1)
    };
    let bed_poly = if west {
        vec![
            [x0, y_corr],
            [x1, y_corr],
            [x1, y_out],
            [cx1, y_out],
            [cx1, yc],
            [x0, yc],
        ]
    } else {
        vec![
            [x0, y_corr],
            [x1, y_corr],
            [x1, yc],
            [cx0, yc],
            [cx0, y_out],
            [x0, y_out],
        ]
    };
    let bed = plan.room("bedroom", bed_poly);
    let closet = plan.room("closet", rect(cx0, yc.min(y_out), cx1, yc.max(y_out)));
    plan.door(rng, closet, bed, [cx0, yc], [cx1, yc], (0.7, 0.8), 0.2);
    (bed, closet)
}

/// The shared axis-aligned segments of two plan rooms (edges of `a` that lie on edges of `b`).
fn split_segments(plan: &Plan, a: usize, b: usize) -> Vec<([f64; 2], [f64; 2])> {
    let pa = &plan.rooms[a].polygon;
    let pb = &plan.rooms[b].polygon;
    let mut out = Vec::new();
    for i in 0..pa.len() {
        let (p, q) = (pa[i], pa[(i + 1) % pa.len()]);
        for j in 0..pb.len() {
            let (r, s) = (pb[j], pb[(j + 1) % pb.len()]);
            let horizontal = (p[1] - q[1]).abs() < 1e-6 && (r[1] - s[1]).abs() < 1e-6;
            let vertical = (p[0] - q[0]).abs() < 1e-6 && (r[0] - s[0]).abs() < 1e-6;
            if horizontal && (p[1] - r[1]).abs() < 1e-6 {
                let (lo, hi) = (
                    p[0].min(q[0]).max(r[0].min(s[0])),
                    p[0].max(q[0]).min(r[0].max(s[0])),
                );
                if hi > lo + 1e-6 {
                    out.push(([lo, p[1]], [hi, p[1]]));
                }
            } else if vertical && (p[0] - r[0]).abs() < 1e-6 {
                let (lo, hi) = (
                    p[1].min(q[1]).max(r[1].min(s[1])),
                    p[1].max(q[1]).min(r[1].max(s[1])),
                );
                if hi > lo + 1e-6 {
                    out.push(([p[0], lo], [p[0], hi]));
                }
            }
        }
    }
    // Longest first: the door goes where there is most wall.
    out.sort_by(|x, y| seg_len(*y).total_cmp(&seg_len(*x)));
    out
}

fn seg_len(s: ([f64; 2], [f64; 2])) -> f64 {
    ((s.1[0] - s.0[0]).powi(2) + (s.1[1] - s.0[1]).powi(2)).sqrt()
}

/// Last resort for a far room whose planned door did not fit: a door to any room it shares a
/// long enough wall with (the plan's sizes make this rare).
fn unreachable_far(plan: &mut Plan, rng: &mut ChaCha8Rng, far: usize) {
    for other in 0..plan.rooms.len() {
        if other == far {
            continue;
        }
        let segs = split_segments(plan, far, other);
        if plan.door_on_any(rng, far, other, &segs) {
            return;
        }
    }
}

/// The free rectangle (both sides) of a door: its width plus 0.1 m each end, and
/// [`DOOR_CLEARANCE_M`] deep on each side of the wall.
fn door_keepout(d: &PlanDoor) -> [[f64; 2]; 4] {
    let p = d.door.position;
    let u = d.wall_dir;
    let n = [-u[1], u[0]];
    let a = d.door.width_m / 2.0 + 0.1;
    let b = DOOR_CLEARANCE_M;
    [
        [p[0] - u[0] * a - n[0] * b, p[1] - u[1] * a - n[1] * b],
        [p[0] + u[0] * a - n[0] * b, p[1] + u[1] * a - n[1] * b],
        [p[0] + u[0] * a + n[0] * b, p[1] + u[1] * a + n[1] * b],
        [p[0] - u[0] * a + n[0] * b, p[1] - u[1] * a + n[1] * b],
    ]
}

/// Walls: the union of every room edge, collinear edges merged, with the door and opening gaps
/// cut out. Works for any straight edge (axis-aligned or diagonal).
fn build_walls(rooms: &[Room], doors: &[Door], thickness_m: f64) -> Vec<Wall> {
    // Line key: unit direction (canonical sign) and offset, in integer micro-units.
    type Key = (i64, i64, i64);
    /// A line's direction, normal and the intervals `[lo, hi]` along it that room edges cover.
    type Line = ([f64; 2], [f64; 2], Vec<(f64, f64)>);
    let mut lines: BTreeMap<Key, Line> = BTreeMap::new();
    for r in rooms {
        let n = r.polygon.len();
        for i in 0..n {
            let (a, b) = (r.polygon[i], r.polygon[(i + 1) % n]);
            let l = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
            if l < 1e-6 {
                continue;
            }
            let mut d = [(b[0] - a[0]) / l, (b[1] - a[1]) / l];
            if d[0] < -1e-9 || (d[0].abs() <= 1e-9 && d[1] < 0.0) {
                d = [-d[0], -d[1]];
            }
            let nrm = [-d[1], d[0]];
            let off = nrm[0] * a[0] + nrm[1] * a[1];
            let key = (
                (d[0] * 1e6).round() as i64,
                (d[1] * 1e6).round() as i64,
                (off * 1e3).round() as i64,
            );
            let (ta, tb) = (d[0] * a[0] + d[1] * a[1], d[0] * b[0] + d[1] * b[1]);
            let e = lines.entry(key).or_insert((d, nrm, Vec::new()));
            e.2.push((ta.min(tb), ta.max(tb)));
        }
    }
    let mut walls = Vec::new();
    for ((_, _, off_mm), (d, nrm, mut iv)) in lines {
        let off = off_mm as f64 / 1e3;
        iv.sort_by(|x, y| x.0.total_cmp(&y.0));
        let mut merged: Vec<(f64, f64)> = Vec::new();
        for (lo, hi) in iv {
            match merged.last_mut() {
                Some(m) if lo <= m.1 + 1e-6 => m.1 = m.1.max(hi),
                _ => merged.push((lo, hi)),
            }
        }
        let point = |t: f64| [nrm[0] * off + d[0] * t, nrm[1] * off + d[1] * t].map(round3);
        for (lo, hi) in merged {
            let mut gaps: Vec<(f64, f64)> = doors
                .iter()
                .filter_map(|dr| {
                    let p = dr.position;
                    let dist = (nrm[0] * p[0] + nrm[1] * p[1] - off).abs();
                    let t = d[0] * p[0] + d[1] * p[1];
                    (dist < 2e-3 && t > lo && t < hi)
                        .then(|| (t - dr.width_m / 2.0, t + dr.width_m / 2.0))
                })
                .collect();
            gaps.sort_by(|x, y| x.0.total_cmp(&y.0));
            let mut start = lo;
            let mut push = |a: f64, b: f64| {
                if b - a > 1e-3 {
                    walls.push(Wall {
                        id: walls.len() as u32,
                        start: point(a),
                        end: point(b),
                        thickness_m,
                    });
                }
            };
            for (g0, g1) in gaps {
                push(start, g0);
                start = g1;
            }
            push(start, hi);
        }
    }
    walls
}

/// A supporter and the regular objects resting on, in or next to it (ids assigned when the
/// scene is assembled; `support.parent` of a regular is the index 0 = the supporter).
struct Group {
    supporter: Object,
    regulars: Vec<Object>,
}

/// How full a room is.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Density {
    /// One supporter, nothing on it (a corridor with one object).
    Bare,
    /// One supporter and a few things on it (a bedroom with three objects).
    Sparse,
    /// 2–4 supporters.
    Normal,
    /// As many supporters as fit, 2–5 objects on each.
    Cluttered,
}

fn density(rng: &mut ChaCha8Rng, room_type: &str) -> Density {
    let x: f64 = rng.random();
    match room_type {
        "corridor" | "hallway" | "staircase" | "closet" | "toilet" => {
            if x < 0.6 {
                Density::Bare
            } else {
                Density::Sparse
            }
        }
        "living room" | "kitchen" | "garage" | "storage room" | "home office" => {
            if x < 0.45 {
                Density::Cluttered
            } else if x < 0.9 {
                Density::Normal
            } else {
                Density::Sparse
            }
        }
        _ => {
            if x < 0.25 {
                Density::Sparse
            } else if x < 0.8 {
                Density::Normal
            } else {
                Density::Cluttered
            }
        }
    }
}

/// Whether convex polygons `a` and `b` overlap (separating-axis test).
fn convex_overlap(a: &[[f64; 2]], b: &[[f64; 2]]) -> bool {
    for poly in [a, b] {
        for i in 0..poly.len() {
            let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
            let axis = [-(q[1] - p[1]), q[0] - p[0]];
            let proj = |s: &[[f64; 2]]| {
                s.iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                        let d = axis[0] * v[0] + axis[1] * v[1];
                        (lo.min(d), hi.max(d))
                    })
            };
            let (a0, a1) = proj(a);
            let (b0, b1) = proj(b);
            if a1 <= b0 || b1 <= a0 {
                return false;
            }
        }
    }
    true
}

fn orient(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
}

fn segments_cross(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    let (o1, o2) = (orient(a, b, c), orient(a, b, d));
    let (o3, o4) = (orient(c, d, a), orient(c, d, b));
    o1 * o2 <= 0.0 && o3 * o4 <= 0.0
}

/// Distance (m) from segment `a`–`b` to a convex polygon (0 when they touch or overlap).
fn segment_polygon_distance(a: [f64; 2], b: [f64; 2], poly: &[[f64; 2]]) -> f64 {
    if point_in_polygon(a, poly) || point_in_polygon(b, poly) {
        return 0.0;
    }
    let mut best = f64::INFINITY;
    for i in 0..poly.len() {
        let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
        if segments_cross(a, b, p, q) {
            return 0.0;
        }
        best = best
            .min(point_segment_distance(p, a, b))
            .min(point_segment_distance(a, p, q))
            .min(point_segment_distance(b, p, q));
    }
    best
}

/// Footprint grown by `g` (m) on every side.
fn grown(o: &Object, g: f64) -> [[f64; 2]; 4] {
    opg_core::geometry::box_footprint(
        [o.center[0], o.center[1]],
        [o.size[0] + 2.0 * g, o.size[1] + 2.0 * g],
        o.yaw_rad,
    )
}

/// Where floor objects may stand in one room.
struct Site<'a> {
    polygon: &'a [[f64; 2]],
    walls: &'a [Wall],
    keepouts: &'a [[[f64; 2]; 4]],
}

impl Site<'_> {
    /// Whether a floor object fits: inside the room, clear of the walls by `wall_gap`, out of
    /// every door's free rectangle and `gap` away from every placed floor object but `except`.
    fn fits(&self, o: &Object, wall_gap: f64, placed: &[&Object], gap: f64) -> bool {
        let fp = o.footprint();
        if !fp.iter().all(|p| point_in_polygon(*p, self.polygon)) {
            return false;
        }
        if self
            .walls
            .iter()
            .any(|w| segment_polygon_distance(w.start, w.end, &fp) < w.thickness_m / 2.0 + wall_gap)
        {
            return false;
        }
        if self.keepouts.iter().any(|k| convex_overlap(k, &fp)) {
            return false;
        }
        let big = grown(o, gap);
        !placed.iter().any(|p| convex_overlap(&big, &p.footprint()))
    }
}

fn blank(category: &str, center: [f64; 3], size: [f64; 3], yaw_rad: f64, room: u32) -> Object {
    Object {
        id: 0,
        category: category.to_string(),
        caption: String::new(),
        center,
        size,
        yaw_rad,
        room,
        support: None,
    }
}

/// Supporters and their regular objects for one room.
fn furnish(
    rng: &mut ChaCha8Rng,
    scene: &Scene,
    room: u32,
    plan_room: &PlanRoom,
    keepouts: &[[[f64; 2]; 4]],
    cfg: &RealisticConfig,
) -> Vec<Group> {
    let kinds = supporter_kinds(plan_room.room_type);
    let poly = &plan_room.polygon;
    let area = polygon_signed_area(poly).abs();
    let level = density(rng, plan_room.room_type);
    let count = match level {
        Density::Bare | Density::Sparse => 1,
        Density::Normal => rng.random_range(2..=4usize).min(1 + (area / 4.0) as usize),
        Density::Cluttered => kinds.len().max(4).min(2 + (area / 3.0) as usize),
    }
    .max(1);
    let site = Site {
        polygon: poly,
        walls: &scene.walls,
        keepouts,
    };
    // Free-standing pieces keep this far from walls so that they never close a passage with
    // one; between pieces the gap lets a robot of `robot_radius_m` through.
    let free_wall_gap = 2.0 * cfg.robot_radius_m + 0.1;
    let piece_gap = 2.0 * cfg.robot_radius_m + 0.15;
    let mut order: Vec<usize> = vec![0];
    let mut rest: Vec<usize> = (1..kinds.len()).collect();
    while !rest.is_empty() {
        order.push(rest.remove(rng.random_range(0..rest.len())));
    }
    // Chairs and boxes may repeat in cluttered rooms.
    if level == Density::Cluttered {
        order.extend(1..kinds.len());
    }
    let mut groups: Vec<Group> = Vec::new();
    for k in order {
        if groups.len() == count {
            break;
        }
        let kind = &kinds[k];
        let size = kind.size.map(|v| round3(v * rng.random_range(0.9..1.1)));
        let mut spot = None;
        for _ in 0..80 {
            let cand = match kind.place {
                Place::Wall => {
                    let n = poly.len();
                    let i = rng.random_range(0..n);
                    let (a, b) = (poly[i], poly[(i + 1) % n]);
                    let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
                    let half = size[0] / 2.0 + 0.05;
                    if len < 2.0 * half {
                        continue;
                    }
                    let t = rng.random_range(half..len - half + 1e-9);
                    let u = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
                    let nrm = [-u[1], u[0]]; // inward: polygons are counter-clockwise
                    let off = cfg.wall_thickness_m / 2.0 + 0.03 + size[1] / 2.0;
                    let c = [
                        a[0] + u[0] * t + nrm[0] * off,
                        a[1] + u[1] * t + nrm[1] * off,
                    ];
                    blank(
                        kind.category,
                        [c[0], c[1], size[2] / 2.0],
                        size,
                        u[1].atan2(u[0]),
                        room,
                    )
                }
                Place::Center | Place::Any => {
                    let (x0, y0, x1, y1) = poly.iter().fold(
                        (
                            f64::INFINITY,
                            f64::INFINITY,
                            f64::NEG_INFINITY,
                            f64::NEG_INFINITY,
                        ),
                        |b, p| (b.0.min(p[0]), b.1.min(p[1]), b.2.max(p[0]), b.3.max(p[1])),
                    );
                    let (cx, cy) = if kind.place == Place::Center {
                        let (mx, my) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
                        let (jx, jy) = ((x1 - x0) / 4.0, (y1 - y0) / 4.0);
                        (
                            mx + rng.random_range(-jx..=jx),
                            my + rng.random_range(-jy..=jy),
                        )
                    } else {
                        (rng.random_range(x0..x1), rng.random_range(y0..y1))
                    };
                    // Mostly square to the walls, sometimes askew.
                    let yaw = if rng.random_bool(0.8) {
                        f64::from(rng.random_range(0..4u8)) * std::f64::consts::FRAC_PI_2
                    } else {
                        rng.random_range(-std::f64::consts::PI..std::f64::consts::PI)
                    };
                    blank(kind.category, [cx, cy, size[2] / 2.0], size, yaw, room)
                }
            };
            let wall_gap = if kind.place == Place::Wall {
                0.02
            } else {
                free_wall_gap
            };
            let placed: Vec<&Object> = groups
                .iter()
                .map(|g| &g.supporter)
                .chain(groups.iter().flat_map(|g| {
                    g.regulars
                        .iter()
                        .filter(|r| r.support.is_some_and(|s| s.relation == Relation::NextTo))
                }))
                .collect();
            if site.fits(&cand, wall_gap, &placed, piece_gap) {
                spot = Some(cand);
                break;
            }
        }
        let Some(mut sup) = spot else { continue };
        sup.caption = caption(rng, kind.category, kind.materials);
        let n_regular = match level {
            Density::Bare => 0,
            Density::Sparse => rng.random_range(1..=2usize),
            Density::Normal => [0usize, 1, 1, 2, 2, 3][rng.random_range(0..6)],
            Density::Cluttered => rng.random_range(2..=5usize),
        };
        let regulars = place_regulars(rng, &site, &sup, kind, n_regular, &groups, cfg);
        groups.push(Group {
            supporter: sup,
            regulars,
        });
    }
    groups
}

/// Regular objects on, inside and next to one supporter.
fn place_regulars(
    rng: &mut ChaCha8Rng,
    site: &Site<'_>,
    sup: &Object,
    kind: &SupporterKind,
    n: usize,
    groups: &[Group],
    cfg: &RealisticConfig,
) -> Vec<Object> {
    let mut out: Vec<Object> = Vec::new();
    let mut options: Vec<(Relation, &str)> = Vec::new();
    options.extend(kind.on.iter().map(|c| (Relation::On, *c)));
    options.extend(kind.inside.iter().map(|c| (Relation::Inside, *c)));
    options.extend(kind.next_to.iter().map(|c| (Relation::NextTo, *c)));
    if options.is_empty() {
        return out;
    }
    let (s, c) = sup.yaw_rad.sin_cos();
    let to_world = |u: f64, v: f64| [sup.center[0] + c * u - s * v, sup.center[1] + s * u + c * v];
    let half = [sup.size[0] / 2.0, sup.size[1] / 2.0];
    for _ in 0..n {
        let (relation, category) = options[rng.random_range(0..options.len())];
        let (base, materials) = regular_kind(category);
        let size = base.map(|v| round3(v * rng.random_range(0.85..1.15)));
        let r_obj = size[0].max(size[1]) / 2.0;
        let mut spot = None;
        for _ in 0..30 {
            let yaw = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
            match relation {
                Relation::On | Relation::Inside => {
                    let (mx, my) = (half[0] - r_obj - 0.02, half[1] - r_obj - 0.02);
                    if mx <= 0.0 || my <= 0.0 {
                        break;
                    }
                    let xy = to_world(rng.random_range(-mx..mx), rng.random_range(-my..my));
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
                    let cand = blank(category, [xy[0], xy[1], z], size, yaw, sup.room);
                    let clash = out.iter().any(|o| {
                        o.support.is_some_and(|s| s.relation == relation)
                            && (o.center[2] - z).abs() < 0.05
                            && convex_overlap(&grown(o, 0.01), &cand.footprint())
                    });
                    if !clash {
                        spot = Some(cand);
                        break;
                    }
                }
                Relation::NextTo => {
                    let gap = rng.random_range(0.1..0.3);
                    let (u, v) = match rng.random_range(0..4) {
                        0 => (half[0] + gap + r_obj, rng.random_range(-half[1]..half[1])),
                        1 => (
                            -(half[0] + gap + r_obj),
                            rng.random_range(-half[1]..half[1]),
                        ),
                        2 => (rng.random_range(-half[0]..half[0]), half[1] + gap + r_obj),
                        _ => (
                            rng.random_range(-half[0]..half[0]),
                            -(half[1] + gap + r_obj),
                        ),
                    };
                    let xy = to_world(u, v);
                    let cand = blank(category, [xy[0], xy[1], size[2] / 2.0], size, yaw, sup.room);
                    let placed: Vec<&Object> = groups
                        .iter()
                        .map(|g| &g.supporter)
                        .chain(groups.iter().flat_map(|g| g.regulars.iter()))
                        .chain(out.iter())
                        .filter(|o| o.center[2] - o.size[2] / 2.0 < 0.3)
                        .collect();
                    let gap = 2.0 * cfg.robot_radius_m + 0.15;
                    if site.fits(&cand, 0.02, &placed, gap) {
                        spot = Some(cand);
                        break;
                    }
                }
            }
        }
        let Some(mut o) = spot else { continue };
        o.caption = caption(rng, category, materials);
        o.support = Some(Support {
            parent: 0,
            relation,
        });
        out.push(o);
    }
    out
}

/// Writes the groups into `scene.objects` with dense ids, millimetre-rounded.
fn assemble(scene: &mut Scene, groups: &[Vec<Group>]) {
    scene.objects.clear();
    for g in groups.iter().flatten() {
        let sid = scene.objects.len() as u32;
        for o in std::iter::once(&g.supporter).chain(&g.regulars) {
            let id = scene.objects.len() as u32;
            scene.objects.push(Object {
                id,
                center: o.center.map(round3),
                size: o.size.map(round3),
                yaw_rad: round3(o.yaw_rad),
                support: o.support.map(|s| Support {
                    parent: sid,
                    relation: s.relation,
                }),
                ..o.clone()
            });
        }
    }
}

/// Rooms (ids) a robot of `radius_m` cannot reach from room 0, or where it reaches less than
/// 85 % of the free floor (a pocket closed by furniture), on a 5 cm grid.
pub(crate) fn poorly_reached_rooms(scene: &Scene, radius_m: f64) -> Vec<u32> {
    let grid = FreeGrid::from_scene(scene, radius_m, 0.05);
    let reached = flood(&grid, scene);
    let mut bad = Vec::new();
    for r in &scene.rooms {
        let (mut free, mut got) = (0usize, 0usize);
        let b = r.polygon.iter().fold(
            [
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ],
            |b, p| {
                [
                    b[0].min(p[0]),
                    b[1].min(p[1]),
                    b[2].max(p[0]),
                    b[3].max(p[1]),
                ]
            },
        );
        let (Some(lo), Some(hi)) = (grid.cell_of([b[0], b[1]]), grid.cell_of([b[2], b[3]])) else {
            bad.push(r.id);
            continue;
        };
        for row in lo.1..=hi.1 {
            for col in lo.0..=hi.0 {
                if grid.is_free(col, row) && point_in_polygon(grid.center(col, row), &r.polygon) {
                    free += 1;
                    got += usize::from(reached[row * grid.width + col]);
                }
            }
        }
        if got == 0 || (got as f64) < 0.85 * free as f64 {
            bad.push(r.id);
        }
    }
    bad
}

/// 8-connected flood fill of the free grid from the free cell nearest room 0's first viewpoint.
fn flood(grid: &FreeGrid, scene: &Scene) -> Vec<bool> {
    let mut seen = vec![false; grid.free.len()];
    let poly = &scene.rooms[0].polygon;
    let start = (0..grid.free.len()).find(|&i| {
        grid.free[i] && point_in_polygon(grid.center(i % grid.width, i / grid.width), poly)
    });
    let Some(start) = start else { return seen };
    let mut queue = VecDeque::from([start]);
    seen[start] = true;
    while let Some(i) = queue.pop_front() {
        let (c, r) = ((i % grid.width) as i64, (i / grid.width) as i64);
        for (dc, dr) in [
            (1, 0),
            (-1, 0),
            (0, 1),
            (0, -1),
            (1, 1),
            (1, -1),
            (-1, 1),
            (-1, -1),
        ] {
            let (nc, nr) = (c + dc, r + dr);
            if nc < 0 || nr < 0 || nc >= grid.width as i64 || nr >= grid.height as i64 {
                continue;
            }
            let j = nr as usize * grid.width + nc as usize;
            if grid.free[j] && !seen[j] {
                seen[j] = true;
                queue.push_back(j);
            }
        }
    }
    seen
}

// ---- Tables copied from generate.rs (private there), extended with new room types. ----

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

/// Typical size `[x, y, z]` (m) of a regular object and its plausible materials: the
/// apartment generator's table ([`super::generate`]) and the objects only these plans hold
/// (garage, closet and hallway things).
fn regular_kind(category: &str) -> ([f64; 3], &'static [&'static str]) {
    match category {
        "backpack" => ([0.3, 0.2, 0.45], &["fabric", "leather"]),
        "umbrella" => ([0.1, 0.1, 0.9], &["fabric"]),
        "suitcase" => ([0.45, 0.25, 0.6], &["plastic", "leather"]),
        "basketball" => ([0.24, 0.24, 0.24], &[]),
        "tennis racket" => ([0.3, 0.05, 0.68], &[]),
        "baseball bat" => ([0.07, 0.07, 0.85], &["wooden", "metal"]),
        "skateboard" => ([0.2, 0.8, 0.1], &["wooden", "plastic"]),
        _ => super::generate::regular_kind(category),
    }
}

/// Supporters per room type; the first entry always appears (the room's defining furniture).
#[rustfmt::skip]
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
        "home office" => &[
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
        "laundry room" => &[
            sk!("washing machine", [0.6, 0.6, 0.85], Wall, &["towel", "basket"], &[], &["basket"], WHITE),
            sk!("clothes dryer", [0.6, 0.6, 0.85], Wall, &["towel", "cloth"], &[], &[], WHITE),
            sk!("shelf", [0.9, 0.35, 1.6], Wall, &["spray bottle", "box"], &["towel", "spray bottle", "box"], &[], HARD),
            sk!("cabinet", [0.8, 0.45, 0.85], Wall, &["basket", "spray bottle"], &["box"], &[], HARD),
        ],
        "corridor" | "hallway" => &[
            sk!("shelf", [0.8, 0.3, 1.2], Wall, &["vase", "box", "house plant"], &[], &[], HARD),
            sk!("bench", [1.0, 0.4, 0.45], Wall, &["backpack", "umbrella"], &[], &[], HARD),
            sk!("house plant", [0.4, 0.4, 0.9], Wall, &[], &[], &[], &["ceramic", "plastic"]),
        ],
        "staircase" => &[
            sk!("stairs", [1.0, 2.6, 1.25], Wall, &[], &[], &[], &["wooden", "stone", "metal"]),
            sk!("house plant", [0.4, 0.4, 0.9], Wall, &[], &[], &[], &["ceramic", "plastic"]),
        ],
        "lobby" => &[
            sk!("bench", [1.2, 0.45, 0.45], Wall, &["backpack", "umbrella", "book"], &[], &[], HARD),
            sk!("shelving unit", [0.9, 0.4, 1.8], Wall, &["vase", "box", "house plant"], &["box", "book"], &[], HARD),
            sk!("side table", [0.5, 0.5, 0.6], Center, &["vase", "book", "desk lamp"], &[], &[], WOOD),
            sk!("house plant", [0.45, 0.45, 1.0], Any, &[], &[], &[], &["ceramic", "plastic"]),
            sk!("mirror", [0.8, 0.1, 1.6], Wall, &[], &[], &[], &["glass material"]),
        ],
        "closet" => &[
            sk!("shelf", [1.0, 0.35, 1.8], Wall, &["box", "suitcase"], &["box", "cloth", "towel"], &[], HARD),
            sk!("suitcase", [0.45, 0.3, 0.7], Wall, &[], &[], &[], &["plastic", "leather", "fabric"]),
        ],
        "toilet" => &[
            sk!("toilet", [0.45, 0.7, 0.75], Wall, &["toilet paper"], &[], &["garbage can", "plunger"], &["ceramic"]),
            sk!("sink", [0.5, 0.4, 0.85], Wall, &["soap bottle"], &[], &[], &["ceramic"]),
        ],
        "garage" => &[
            sk!("shelving unit", [1.2, 0.5, 1.9], Wall, &["box", "basketball", "spray bottle"], &["box", "tennis racket", "baseball bat", "basketball", "skateboard"], &[], &["metal", "wooden"]),
            sk!("bicycle", [1.7, 0.6, 1.0], Center, &[], &[], &["backpack"], &["metal"]),
            sk!("cabinet", [1.0, 0.5, 0.9], Wall, &["box", "spray bottle", "bottle"], &["box"], &[], &["metal", "wooden"]),
            sk!("garbage can", [0.5, 0.5, 0.9], Wall, &[], &[], &[], &["plastic", "metal"]),
            sk!("box", [0.6, 0.5, 0.5], Any, &["box"], &[], &[], &["wooden", "plastic"]),
            sk!("vacuum cleaner", [0.35, 0.35, 1.1], Wall, &[], &[], &[], &["plastic"]),
        ],
        _ /* storage room */ => &[
            sk!("shelving unit", [1.0, 0.45, 1.9], Wall, &["box", "vase"], &["box", "suitcase", "book"], &[], &["metal", "wooden"]),
            sk!("cabinet", [0.9, 0.5, 0.9], Wall, &["box", "basket"], &["box"], &[], HARD),
            sk!("box", [0.6, 0.5, 0.5], Any, &["box"], &[], &[], &["wooden", "plastic"]),
            sk!("vacuum cleaner", [0.35, 0.35, 1.1], Wall, &[], &[], &[], &["plastic"]),
        ],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeSet;
    use std::sync::OnceLock;

    fn set() -> &'static [(String, Scene)] {
        static SET: OnceLock<Vec<(String, Scene)>> = OnceLock::new();
        SET.get_or_init(|| {
            let t = std::time::Instant::now();
            let s = realistic_set().unwrap();
            eprintln!("realistic_set: {} scenes in {:?}", s.len(), t.elapsed());
            for (name, sc) in &s {
                let c = sc.counts();
                eprintln!(
                    "{name}: {} rooms, {} doors ({} openings), {} walls, {} objects",
                    c.rooms,
                    c.doors,
                    sc.doors
                        .iter()
                        .filter(|d| d.width_m >= OPENING_WIDTH_M.0)
                        .count(),
                    c.walls,
                    c.objects
                );
            }
            s
        })
    }

    fn area(r: &Room) -> f64 {
        polygon_signed_area(&r.polygon).abs()
    }

    /// The unit direction of the room edge a door lies on.
    fn door_wall_dir(s: &Scene, d: &Door) -> [f64; 2] {
        let r = s.room(d.rooms[0]).unwrap();
        let n = r.polygon.len();
        (0..n)
            .map(|i| (r.polygon[i], r.polygon[(i + 1) % n]))
            .find(|(a, b)| point_segment_distance(d.position, *a, *b) < 1e-3)
            .map(|(a, b)| {
                let l = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
                [(b[0] - a[0]) / l, (b[1] - a[1]) / l]
            })
            .unwrap_or_else(|| panic!("door {} is on no edge of room {}", d.id, r.id))
    }

    #[test]
    fn same_seed_same_bytes_other_seed_other_world() {
        let cfg = RealisticConfig::default();
        let a = generate_realistic(3, &cfg).unwrap().to_json();
        let b = generate_realistic(3, &cfg).unwrap().to_json();
        let c = generate_realistic(4, &cfg).unwrap().to_json();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn the_set_validates_and_round_trips() {
        assert!(set().len() >= 8);
        for (name, s) in set() {
            assert_eq!(
                *name,
                format!("realistic:seed={}", &s.name["realistic-".len()..])
            );
            s.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
            let back = Scene::from_json(&s.to_json()).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(&back, s, "{name}");
        }
    }

    #[test]
    fn rooms_doors_and_objects_are_varied_like_real_homes() {
        let table = opg_core::query::bundled::minilm();
        let mut types = BTreeSet::new();
        let (mut non_rect, mut two_doors, mut loops, mut openings) = (0, 0, 0, 0);
        let mut counts = Vec::new();
        for (name, s) in set() {
            for r in &s.rooms {
                types.insert(r.room_type.clone());
                assert!(
                    table.get(&r.room_type).is_some(),
                    "{name}: {} not in the table",
                    r.room_type
                );
                let a = area(r);
                assert!(
                    (2.0..=40.0).contains(&a),
                    "{name}: room {} ({}) has {a:.2} m²",
                    r.id,
                    r.room_type
                );
                let n = r.polygon.len();
                let askew = (0..n).any(|i| {
                    let (p, q) = (r.polygon[i], r.polygon[(i + 1) % n]);
                    (p[0] - q[0]).abs() > 1e-6 && (p[1] - q[1]).abs() > 1e-6
                });
                non_rect += usize::from(n > 4 || askew);
                let doors = s.doors.iter().filter(|d| d.rooms.contains(&r.id)).count();
                two_doors += usize::from(doors >= 2);
                let objects = s.objects.iter().filter(|o| o.room == r.id).count();
                if objects == 0 {
                    eprintln!(
                        "{name}: room {} ({}, {a:.1} m², {n} corners) is empty",
                        r.id, r.room_type
                    );
                }
                counts.push(objects);
            }
            for o in &s.objects {
                assert!(
                    table.get(&o.category).is_some(),
                    "{name}: {} not in the table",
                    o.category
                );
                assert!(
                    o.caption.ends_with(&o.category) && o.caption.starts_with("a "),
                    "{}",
                    o.caption
                );
            }
            for d in &s.doors {
                let w = d.width_m;
                let door = (DOOR_WIDTH_M.0..=DOOR_WIDTH_M.1).contains(&w);
                let opening = (OPENING_WIDTH_M.0..=OPENING_WIDTH_M.1).contains(&w);
                assert!(door || opening, "{name}: door {} is {w} m wide", d.id);
                openings += usize::from(opening);
            }
            // A connected graph with more distinct edges than a tree has a loop.
            let pairs: BTreeSet<(u32, u32)> = (s.doors.iter())
                .map(|d| (d.rooms[0].min(d.rooms[1]), d.rooms[0].max(d.rooms[1])))
                .collect();
            loops += pairs.len() + 1 - s.rooms.len();
            let corridor = s.rooms.iter().find(|r| r.room_type == "corridor").unwrap();
            let next: BTreeSet<u32> = (s.doors.iter())
                .filter(|d| d.rooms.contains(&corridor.id))
                .flat_map(|d| d.rooms.iter().copied())
                .filter(|r| *r != corridor.id)
                .collect();
            assert!(
                next.len() >= 4,
                "{name}: corridor joins {} rooms",
                next.len()
            );
        }
        eprintln!("room types ({}): {types:?}", types.len());
        eprintln!(
            "{non_rect} non-rectangular rooms, {two_doors} rooms with ≥ 2 doors, {loops} loops, {openings} openings"
        );
        assert!(types.len() >= 14, "{} room types: {types:?}", types.len());
        assert!(
            non_rect >= set().len() * 2,
            "{non_rect} non-rectangular rooms"
        );
        assert!(two_doors >= 1 && loops >= 1 && openings >= set().len());
        let (lo, hi) = (counts.iter().min().unwrap(), counts.iter().max().unwrap());
        eprintln!("objects per room: {lo}..={hi}");
        assert_eq!(*lo, 1, "the emptiest room has {lo} objects");
        assert!(*hi >= 8, "the fullest room has {hi} objects");
    }

    #[test]
    fn every_door_and_opening_is_a_gap_in_the_walls() {
        for (name, s) in set() {
            for d in &s.doors {
                let near = (s.walls.iter())
                    .map(|w| point_segment_distance(d.position, w.start, w.end))
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    (near - d.width_m / 2.0).abs() < 1e-3,
                    "{name}: door {} ({} m): nearest wall {near:.3} m away",
                    d.id,
                    d.width_m
                );
            }
        }
    }

    #[test]
    fn no_object_stands_in_front_of_a_door_or_opening() {
        for (name, s) in set() {
            for d in &s.doors {
                let u = door_wall_dir(s, d);
                let n = [-u[1], u[0]];
                let p = d.position;
                let a = d.width_m / 2.0;
                for side in [-1.0, 1.0] {
                    let far = [p[0] + side * n[0] * 0.6, p[1] + side * n[1] * 0.6];
                    let free = [
                        [p[0] - u[0] * a, p[1] - u[1] * a],
                        [p[0] + u[0] * a, p[1] + u[1] * a],
                        [far[0] + u[0] * a, far[1] + u[1] * a],
                        [far[0] - u[0] * a, far[1] - u[1] * a],
                    ];
                    for o in &s.objects {
                        assert!(
                            !convex_overlap(&free, &o.footprint()),
                            "{name}: object {} ({}) in front of door {}",
                            o.id,
                            o.category,
                            d.id
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn a_robot_reaches_every_room_from_every_other() {
        // Walls and floor-standing boxes inflated by 0.2 m (the trajectory planner's grid); one
        // flood fill from room 0 reaching every room means every room reaches every other.
        for (name, s) in set() {
            let grid = FreeGrid::from_scene(s, 0.2, 0.05);
            let reached = flood(&grid, s);
            for r in &s.rooms {
                let any = (0..grid.free.len()).any(|i| {
                    reached[i]
                        && point_in_polygon(grid.center(i % grid.width, i / grid.width), &r.polygon)
                });
                assert!(
                    any,
                    "{name}: room {} ({}) is unreachable",
                    r.id, r.room_type
                );
            }
        }
    }

    #[test]
    fn exploration_visits_every_room_and_reaches_every_target() {
        // The simulator's exploration (depth-first over doors and openings, A* between
        // viewpoints) on these plans: every room entered, no viewpoint or door side unreachable.
        let cfg = crate::trajectory::ExplorationConfig::default();
        for (name, s) in set() {
            let t = crate::trajectory::explore(s, &cfg, 0).unwrap();
            let entered: BTreeSet<u32> = (t.truth.iter())
                .filter_map(|p| s.room_at([p.x_m, p.y_m]).map(|r| r.id))
                .collect();
            eprintln!(
                "{name}: {} poses, {:.0} m, {}/{} rooms entered, {} unreachable targets",
                t.truth.len(),
                t.length_m(),
                entered.len(),
                s.rooms.len(),
                t.unreachable.len()
            );
            assert_eq!(
                t.rooms_visited.len(),
                s.rooms.len(),
                "{name}: door graph tour"
            );
            assert_eq!(entered.len(), s.rooms.len(), "{name}: rooms entered");
            assert!(
                t.unreachable.is_empty(),
                "{name}: unreachable {:?}",
                t.unreachable
            );
        }
    }

    #[test]
    fn rejects_bad_settings() {
        let bad = RealisticConfig {
            robot_radius_m: 0.5,
            ..Default::default()
        };
        assert!(generate_realistic(1, &bad).is_err());
    }
}
