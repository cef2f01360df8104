//! Generated apartments keep every door passable: no object's floor footprint (its oriented box,
//! yaw included) reaches into the free rectangle in front of and behind each door opening.
//!
//! The check is geometric and reads only the written scene: the door's centre and width, the
//! direction of the wall it is cut into (found from the wall segments that end at its jambs), and
//! each object's centre, size and yaw. It does not call the generator's own clearance code.
//! The robot's planning grid must then be free through the middle of every door.

use opg_sim::trajectory::{ExplorationConfig, FreeGrid, explore};
use opg_sim::world::Scene;
use opg_sim::world::generate::{GenerateConfig, generate_apartment};

/// Free margin beyond each jamb, along the wall (m): one robot radius (0.2 m).
const SIDE_MARGIN_M: f64 = 0.2;
/// Free depth on each side of the wall, from its centre line (m): 0.7 m from the face of a
/// 0.1 m wall, room for a robot of radius 0.2 m to stand square to the door and turn.
const DEPTH_M: f64 = 0.75;

type Quad = [[f64; 2]; 4];

/// Unit direction of the wall a door is cut into: a wall segment with an end at one of the
/// door's jambs (`width/2` from its centre) and on the line through its centre.
fn wall_direction(scene: &Scene, door: usize) -> Option<[f64; 2]> {
    let d = &scene.doors[door];
    let p = d.position;
    scene.walls.iter().find_map(|w| {
        let (dx, dy) = (w.end[0] - w.start[0], w.end[1] - w.start[1]);
        let len = (dx * dx + dy * dy).sqrt();
        if len < 1e-9 {
            return None;
        }
        let u = [dx / len, dy / len];
        // Distance of the door centre from the wall's line.
        let off_line = ((p[0] - w.start[0]) * u[1] - (p[1] - w.start[1]) * u[0]).abs();
        let jamb = [w.start, w.end].iter().any(|e| {
            let r = ((e[0] - p[0]).powi(2) + (e[1] - p[1]).powi(2)).sqrt();
            (r - d.width_m / 2.0).abs() < 0.01
        });
        (off_line < 0.01 && jamb).then_some(u)
    })
}

/// The free rectangle of a door: `width + 2·SIDE_MARGIN_M` along the wall, `DEPTH_M` either side.
fn clearance_zone(p: [f64; 2], u: [f64; 2], width_m: f64) -> Quad {
    let n = [-u[1], u[0]];
    let a = width_m / 2.0 + SIDE_MARGIN_M;
    let b = DEPTH_M;
    [(-a, -b), (a, -b), (a, b), (-a, b)]
        .map(|(s, t)| [p[0] + s * u[0] + t * n[0], p[1] + s * u[1] + t * n[1]])
}

/// The floor footprint of a box with centre, size `[x, y]` and yaw (rad) about z.
fn oriented_footprint(center: [f64; 2], size: [f64; 2], yaw_rad: f64) -> Quad {
    let (s, c) = yaw_rad.sin_cos();
    let (hx, hy) = (size[0] / 2.0, size[1] / 2.0);
    [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
        .map(|(x, y)| [center[0] + c * x - s * y, center[1] + s * x + c * y])
}

/// Overlap depth (m) of two convex quadrilaterals on their least-overlapping edge normal
/// (separating axis theorem); ≤ 0 when they are apart or only touch.
fn overlap_m(a: &Quad, b: &Quad) -> f64 {
    let mut least = f64::INFINITY;
    for q in [a, b] {
        for k in 0..4 {
            let (p0, p1) = (q[k], q[(k + 1) % 4]);
            let (ex, ey) = (p1[0] - p0[0], p1[1] - p0[1]);
            let len = (ex * ex + ey * ey).sqrt();
            let axis = [-ey / len, ex / len];
            let proj = |r: &Quad| {
                r.iter()
                    .map(|v| v[0] * axis[0] + v[1] * axis[1])
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                        (lo.min(x), hi.max(x))
                    })
            };
            let ((alo, ahi), (blo, bhi)) = (proj(a), proj(b));
            least = least.min(ahi.min(bhi) - alo.max(blo));
        }
    }
    least
}

/// Every (door, object, overlap) where an object reaches into a door's free rectangle.
fn violations(scene: &Scene) -> Vec<String> {
    let mut out = Vec::new();
    for (i, d) in scene.doors.iter().enumerate() {
        let Some(u) = wall_direction(scene, i) else {
            out.push(format!("door {}: no wall ends at its jambs", d.id));
            continue;
        };
        let zone = clearance_zone(d.position, u, d.width_m);
        for o in &scene.objects {
            let fp = oriented_footprint(
                [o.center[0], o.center[1]],
                [o.size[0], o.size[1]],
                o.yaw_rad,
            );
            // 1 mm: coordinates are written rounded to the millimetre.
            let depth = overlap_m(&zone, &fp);
            if depth > 1e-3 {
                out.push(format!(
                    "door {} at {:?}: object {} ({}) reaches {:.3} m into its free rectangle",
                    d.id, d.position, o.id, o.category, depth
                ));
            }
        }
    }
    out
}

#[test]
fn the_check_finds_an_object_in_a_doorway() {
    // An object moved onto a door must be reported, so that the sweep below could fail.
    let mut s = generate_apartment(1, &GenerateConfig::default()).unwrap();
    assert!(violations(&s).is_empty(), "{:?}", violations(&s));
    let d = s.doors[0].clone();
    let u = wall_direction(&s, 0).expect("door 0 is cut into a wall");
    let n = [-u[1], u[0]];
    // A 0.3 m box rotated 45°, its centre 0.92 m in front of the wall: only its corner
    // (0.21 m from the centre) reaches 0.04 m into the 0.75 m-deep rectangle.
    s.objects[0].center = [
        d.position[0] + 0.92 * n[0],
        d.position[1] + 0.92 * n[1],
        0.2,
    ];
    s.objects[0].size = [0.3, 0.3, 0.4];
    s.objects[0].yaw_rad = std::f64::consts::FRAC_PI_4;
    let v = violations(&s);
    assert_eq!(v.len(), 1, "{v:?}");
    // Unrotated, the same box keeps 0.77 m from the wall's centre line: clear.
    s.objects[0].yaw_rad = 0.0;
    assert!(violations(&s).is_empty(), "{:?}", violations(&s));
}

#[test]
fn furniture_keeps_every_door_clear_on_200_seeds() {
    let started = std::time::Instant::now();
    let mut bad = Vec::new();
    for seed in 0..200 {
        let s = generate_apartment(seed, &GenerateConfig::default()).unwrap();
        assert!(!s.doors.is_empty(), "seed {seed}: no doors");
        bad.extend(
            violations(&s)
                .into_iter()
                .map(|v| format!("seed {seed}: {v}")),
        );
    }
    eprintln!("200 seeds checked in {:?}", started.elapsed());
    assert!(
        bad.is_empty(),
        "{} violations:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

#[test]
fn furniture_keeps_every_door_clear_on_the_60_room_floor() {
    let cfg = GenerateConfig {
        rooms: Some(60),
        ..Default::default()
    };
    let s = generate_apartment(4, &cfg).unwrap();
    let v = violations(&s);
    assert!(v.is_empty(), "seed 4, 60 rooms:\n{}", v.join("\n"));
}

#[test]
fn the_bundled_apartment_is_still_what_seed_1_generates() {
    // Seed 1's furniture kept clear of its doors before the rule: its bytes must not move.
    let made = generate_apartment(
        opg_sim::fixtures::APARTMENT_SEED,
        &GenerateConfig::default(),
    )
    .unwrap()
    .to_json();
    assert!(
        made == opg_sim::fixtures::APARTMENT_JSON,
        "seed 1 no longer generates crates/opg-sim/data/apartment.scene.json"
    );
}

/// Doors whose centre cell is not free on the planning grid of a robot of radius 0.2 m.
fn closed_doors(scene: &Scene) -> Vec<u32> {
    let grid = FreeGrid::from_scene(scene, 0.2, 0.05);
    scene
        .doors
        .iter()
        .filter(|d| {
            grid.cell_of(d.position)
                .is_none_or(|(c, r)| !grid.is_free(c, r))
        })
        .map(|d| d.id)
        .collect()
}

#[test]
fn every_door_is_open_on_the_planning_grid() {
    // A cell centre on a room edge used to fall out of both rooms' rasters: the door's row was
    // lost (seeds 8, 63, 65, 81, 87, 97, 159, 165, 177 and seed 4 with 60 rooms).
    let mut bad = Vec::new();
    for seed in 0..200 {
        let s = generate_apartment(seed, &GenerateConfig::default()).unwrap();
        let closed = closed_doors(&s);
        if !closed.is_empty() {
            bad.push(format!("seed {seed}: doors {closed:?}"));
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

#[test]
fn the_60_room_floor_is_explored_through_every_room() {
    let cfg = GenerateConfig {
        rooms: Some(60),
        ..Default::default()
    };
    let s = generate_apartment(4, &cfg).unwrap();
    assert_eq!(closed_doors(&s), Vec::<u32>::new());
    let started = std::time::Instant::now();
    let t = explore(&s, &ExplorationConfig::default(), 0).unwrap();
    eprintln!(
        "seed 4, 60 rooms: {}/{} rooms entered, {} viewpoints unreachable, {:.1} m in {:?}",
        t.rooms_visited.len(),
        s.rooms.len(),
        t.unreachable.len(),
        t.length_m(),
        started.elapsed()
    );
    assert_eq!(t.rooms_visited.len(), s.rooms.len(), "rooms entered");
}
