//! Exploration trajectories that visit every room through its doors, with odometry drift
//! (evaluation.md, "Sensor-noise model": drift 1 % of distance travelled).
//!
//! The robot plans on a ground-truth free-space grid (rooms minus walls and floor-standing
//! furniture, inflated by the robot radius), visits the rooms depth-first over the door graph,
//! turns a full circle at a few viewpoints per room so that the camera sees everything, and
//! passes every door through its centre. Poses are `world_from_base` (REP-103) as [`Pose2`].

use crate::world::Scene;
use opg_core::geometry::{Pose2, point_in_polygon, point_segment_distance, wrap_angle};
use opg_core::ordered::OrdF64;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Settings of the exploration; `Default` = the standard condition.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExplorationConfig {
    /// Distance between consecutive poses while driving (m); at 10 Hz, 0.05 m is 0.5 m/s.
    pub step_m: f64,
    /// Heading change per pose while turning (rad).
    pub turn_step_rad: f64,
    /// Robot radius used as clearance (m).
    pub robot_radius_m: f64,
    /// Planning grid resolution (m).
    pub grid_resolution_m: f64,
    /// A full turn at each viewpoint.
    pub spin_at_viewpoints: bool,
    /// Room area (m²) per extra viewpoint beyond the first (a 20 m² room gets two).
    pub area_per_viewpoint_m2: f64,
    /// Odometry noise.
    pub odometry: OdometryConfig,
    /// Frame period (ns) for time stamps (10 Hz default).
    pub frame_period_ns: u64,
}

impl Default for ExplorationConfig {
    fn default() -> Self {
        ExplorationConfig {
            step_m: 0.05,
            turn_step_rad: 10f64.to_radians(),
            robot_radius_m: 0.2,
            grid_resolution_m: 0.05,
            spin_at_viewpoints: true,
            area_per_viewpoint_m2: 14.0,
            odometry: OdometryConfig::default(),
            frame_period_ns: 100_000_000,
        }
    }
}

/// Odometry error model, tuned so that the position error grows to about `drift_fraction` of
/// the distance travelled: a per-run scale error of travelled distance (σ = `drift_fraction`)
/// plus random walks on translation and heading (σ ∝ √distance, the usual wheel-odometry
/// model), and heading noise while turning in place.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OdometryConfig {
    /// σ of the per-run scale error of travelled distance (0.01 = 1 %).
    pub drift_fraction: f64,
    /// Translation random walk (m per √m driven).
    pub translation_walk_m_per_sqrt_m: f64,
    /// Heading random walk while driving (rad per √m driven).
    pub yaw_walk_rad_per_sqrt_m: f64,
    /// Heading random walk while turning (rad per √rad turned).
    pub yaw_walk_rad_per_sqrt_rad: f64,
}

impl Default for OdometryConfig {
    fn default() -> Self {
        OdometryConfig {
            drift_fraction: 0.01,
            translation_walk_m_per_sqrt_m: 0.01,
            yaw_walk_rad_per_sqrt_m: 0.006,
            yaw_walk_rad_per_sqrt_rad: 0.002,
        }
    }
}

impl OdometryConfig {
    /// Perfect odometry (for tests and ground-truth runs).
    pub fn perfect() -> Self {
        OdometryConfig {
            drift_fraction: 0.0,
            translation_walk_m_per_sqrt_m: 0.0,
            yaw_walk_rad_per_sqrt_m: 0.0,
            yaw_walk_rad_per_sqrt_rad: 0.0,
        }
    }
}

/// A trajectory: true poses and what odometry reported, one pair per frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// True `world_from_base` poses.
    pub truth: Vec<Pose2>,
    /// Odometry `world_from_base` poses (start at the true start, then drift).
    pub odom: Vec<Pose2>,
    /// Rooms (ids) in the order they were first entered.
    pub rooms_visited: Vec<u32>,
    /// Viewpoints that could not be reached and were skipped (`[x, y]`).
    pub unreachable: Vec<[f64; 2]>,
}

impl Trajectory {
    /// Length of the true path (m).
    pub fn length_m(&self) -> f64 {
        self.truth
            .windows(2)
            .map(|w| ((w[1].x_m - w[0].x_m).powi(2) + (w[1].y_m - w[0].y_m).powi(2)).sqrt())
            .sum()
    }
}

/// Why no trajectory could be made.
#[derive(Debug, thiserror::Error)]
pub enum TrajectoryError {
    /// No free cell to start from.
    #[error("trajectory: the scene has no free space for a robot of radius {0} m")]
    NoFreeSpace(f64),
    /// A setting is out of range.
    #[error("trajectory: {0}")]
    Config(String),
}

/// A boolean free-space grid over the scene bounds (row-major, `y` rows).
#[derive(Clone, Debug)]
pub struct FreeGrid {
    /// World x of the centre of column 0 (m).
    pub origin_x_m: f64,
    /// World y of the centre of row 0 (m).
    pub origin_y_m: f64,
    /// Cell size (m).
    pub resolution_m: f64,
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// `free[row * width + col]`.
    pub free: Vec<bool>,
}

impl FreeGrid {
    /// Rasterises the scene: a cell is free when its centre lies in a room, at least
    /// `radius_m + thickness/2` from every wall's centre line and at least `radius_m` from the
    /// footprint of every object that stands on the floor.
    ///
    /// # Complexity
    /// O(cells + Σ obstacle areas / resolution²).
    pub fn from_scene(scene: &Scene, radius_m: f64, resolution_m: f64) -> Self {
        let b = scene.bounds();
        let pad = 2.0 * resolution_m;
        let width = (((b[2] - b[0]) + 2.0 * pad) / resolution_m).ceil() as usize + 1;
        let height = (((b[3] - b[1]) + 2.0 * pad) / resolution_m).ceil() as usize + 1;
        let mut g = FreeGrid {
            origin_x_m: b[0] - pad,
            origin_y_m: b[1] - pad,
            resolution_m,
            width,
            height,
            free: vec![false; width * height],
        };
        for room in &scene.rooms {
            let (x0, y0, x1, y1) = bbox(&room.polygon);
            // One cell more on every side: a cell centre on a room's edge (generated rooms lie on
            // the 5 cm grid) can compute just inside the polygon but just outside the box's cell
            // range, and then no room claimed it: the row through a door was lost and the door
            // closed (seed 4 with 60 rooms, and 9 of seeds 0-199).
            let pad = resolution_m;
            for (c, r) in g.cells_in(x0 - pad, y0 - pad, x1 + pad, y1 + pad) {
                let p = g.center(c, r);
                if point_in_polygon(p, &room.polygon) {
                    g.free[r * width + c] = true;
                }
            }
        }
        for w in &scene.walls {
            let m = radius_m + w.thickness_m / 2.0;
            let (x0, y0) = (w.start[0].min(w.end[0]) - m, w.start[1].min(w.end[1]) - m);
            let (x1, y1) = (w.start[0].max(w.end[0]) + m, w.start[1].max(w.end[1]) + m);
            for (c, r) in g.cells_in(x0, y0, x1, y1) {
                if point_segment_distance(g.center(c, r), w.start, w.end) < m {
                    g.free[r * width + c] = false;
                }
            }
        }
        for o in scene
            .objects
            .iter()
            .filter(|o| o.center[2] - o.size[2] / 2.0 < 0.3)
        {
            let fp = o.footprint();
            let (x0, y0, x1, y1) = bbox(&fp);
            for (c, r) in g.cells_in(x0 - radius_m, y0 - radius_m, x1 + radius_m, y1 + radius_m) {
                let p = g.center(c, r);
                let inside = point_in_polygon(p, &fp);
                let near =
                    (0..4).any(|k| point_segment_distance(p, fp[k], fp[(k + 1) % 4]) < radius_m);
                if inside || near {
                    g.free[r * width + c] = false;
                }
            }
        }
        g
    }

    /// World centre `[x, y]` of a cell.
    pub fn center(&self, col: usize, row: usize) -> [f64; 2] {
        [
            self.origin_x_m + col as f64 * self.resolution_m,
            self.origin_y_m + row as f64 * self.resolution_m,
        ]
    }

    /// The cell containing a world point, if on the grid.
    pub fn cell_of(&self, p: [f64; 2]) -> Option<(usize, usize)> {
        let c = ((p[0] - self.origin_x_m) / self.resolution_m).round();
        let r = ((p[1] - self.origin_y_m) / self.resolution_m).round();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.width && (r as usize) < self.height)
            .then_some((c as usize, r as usize))
    }

    /// Whether the cell is free.
    pub fn is_free(&self, col: usize, row: usize) -> bool {
        self.free[row * self.width + col]
    }

    fn cells_in(
        &self,
        x0: f64,
        y0: f64,
        x1: f64,
        y1: f64,
    ) -> impl Iterator<Item = (usize, usize)> + use<> {
        let clamp_c = |x: f64| {
            (((x - self.origin_x_m) / self.resolution_m).floor().max(0.0) as usize)
                .min(self.width - 1)
        };
        let clamp_r = |y: f64| {
            (((y - self.origin_y_m) / self.resolution_m).floor().max(0.0) as usize)
                .min(self.height - 1)
        };
        let (c0, c1, r0, r1) = (clamp_c(x0), clamp_c(x1) + 1, clamp_r(y0), clamp_r(y1) + 1);
        let (c1, r1) = (c1.min(self.width), r1.min(self.height));
        (r0..r1).flat_map(move |r| (c0..c1).map(move |c| (c, r)))
    }

    /// The free cell nearest to a world point (breadth-first over rings), if any.
    pub fn nearest_free(&self, p: [f64; 2]) -> Option<(usize, usize)> {
        let (c0, r0) = self.cell_of(p).unwrap_or((0, 0));
        let max_ring = self.width.max(self.height);
        for ring in 0..max_ring {
            let mut best: Option<(f64, (usize, usize))> = None;
            let lo_c = c0.saturating_sub(ring);
            let lo_r = r0.saturating_sub(ring);
            let hi_c = (c0 + ring).min(self.width - 1);
            let hi_r = (r0 + ring).min(self.height - 1);
            for r in lo_r..=hi_r {
                for c in lo_c..=hi_c {
                    if (r.abs_diff(r0) != ring && c.abs_diff(c0) != ring) || !self.is_free(c, r) {
                        continue;
                    }
                    let q = self.center(c, r);
                    let d = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2);
                    if best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, (c, r)));
                    }
                }
            }
            if let Some((_, cell)) = best {
                return Some(cell);
            }
        }
        None
    }

    /// Shortest 8-connected path of free cells (A*, octile heuristic; ties broken by insertion
    /// order, so the result is deterministic). `None` when unreachable.
    pub fn shortest_path(
        &self,
        from: (usize, usize),
        to: (usize, usize),
    ) -> Option<Vec<(usize, usize)>> {
        if !self.is_free(from.0, from.1) || !self.is_free(to.0, to.1) {
            return None;
        }
        let idx = |c: usize, r: usize| r * self.width + c;
        let h = |c: usize, r: usize| {
            let (dx, dy) = (c.abs_diff(to.0) as f64, r.abs_diff(to.1) as f64);
            dx.max(dy) + (std::f64::consts::SQRT_2 - 1.0) * dx.min(dy)
        };
        let mut g = vec![f64::INFINITY; self.free.len()];
        let mut prev = vec![usize::MAX; self.free.len()];
        let mut heap = BinaryHeap::new();
        let mut counter = 0u64;
        g[idx(from.0, from.1)] = 0.0;
        heap.push(Reverse((OrdF64(h(from.0, from.1)), counter, from)));
        while let Some(Reverse((_, _, (c, r)))) = heap.pop() {
            if (c, r) == to {
                let mut path = vec![to];
                let mut cur = idx(c, r);
                while prev[cur] != usize::MAX {
                    cur = prev[cur];
                    path.push((cur % self.width, cur / self.width));
                }
                path.reverse();
                return Some(path);
            }
            let gc = g[idx(c, r)];
            for (dc, dr) in [
                (-1i64, 0i64),
                (1, 0),
                (0, -1),
                (0, 1),
                (-1, -1),
                (1, -1),
                (-1, 1),
                (1, 1),
            ] {
                let (nc, nr) = (c as i64 + dc, r as i64 + dr);
                if nc < 0 || nr < 0 || nc >= self.width as i64 || nr >= self.height as i64 {
                    continue;
                }
                let (nc, nr) = (nc as usize, nr as usize);
                // No corner cutting: a diagonal step needs both orthogonal neighbours free.
                if !self.is_free(nc, nr)
                    || (dc != 0 && dr != 0 && (!self.is_free(nc, r) || !self.is_free(c, nr)))
                {
                    continue;
                }
                let step = if dc != 0 && dr != 0 {
                    std::f64::consts::SQRT_2
                } else {
                    1.0
                };
                let ng = gc + step;
                if ng < g[idx(nc, nr)] {
                    g[idx(nc, nr)] = ng;
                    prev[idx(nc, nr)] = idx(c, r);
                    counter += 1;
                    heap.push(Reverse((OrdF64(ng + h(nc, nr)), counter, (nc, nr))));
                }
            }
        }
        None
    }

    /// Whether the straight segment between two world points stays on free cells (sampled at a
    /// quarter of the resolution).
    pub fn segment_free(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let n = ((len / (self.resolution_m * 0.25)).ceil() as usize).max(1);
        (0..=n).all(|i| {
            let t = i as f64 / n as f64;
            let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
            self.cell_of(p).is_some_and(|(c, r)| self.is_free(c, r))
        })
    }
}

fn bbox(poly: &[[f64; 2]]) -> (f64, f64, f64, f64) {
    poly.iter().fold(
        (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ),
        |b, p| (b.0.min(p[0]), b.1.min(p[1]), b.2.max(p[0]), b.3.max(p[1])),
    )
}

/// Viewpoints of a room: free points spread along the room's longer axis (one per
/// `area_per_viewpoint_m2`, at least one), each moved to the nearest free cell inside the room.
fn room_viewpoints(
    scene: &Scene,
    grid: &FreeGrid,
    room: usize,
    cfg: &ExplorationConfig,
) -> Vec<[f64; 2]> {
    let poly = &scene.rooms[room].polygon;
    let (x0, y0, x1, y1) = bbox(poly);
    let area = opg_core::geometry::polygon_signed_area(poly).abs();
    let n = ((area / cfg.area_per_viewpoint_m2).floor() as usize).clamp(1, 4);
    let mut out = Vec::new();
    for k in 0..n {
        let t = (k as f64 + 0.5) / n as f64;
        let p = if x1 - x0 >= y1 - y0 {
            [x0 + t * (x1 - x0), (y0 + y1) / 2.0]
        } else {
            [(x0 + x1) / 2.0, y0 + t * (y1 - y0)]
        };
        // Nearest free cell that is inside this room (search the room's cells).
        let mut best: Option<(f64, [f64; 2])> = None;
        if let (Some(a), Some(b)) = (grid.cell_of([x0, y0]), grid.cell_of([x1, y1])) {
            for r in a.1..=b.1 {
                for c in a.0..=b.0 {
                    let q = grid.center(c, r);
                    if grid.is_free(c, r) && point_in_polygon(q, poly) {
                        let d = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2);
                        if best.is_none_or(|(bd, _)| d < bd) {
                            best = Some((d, q));
                        }
                    }
                }
            }
        }
        if let Some((_, q)) = best {
            out.push(q);
        }
    }
    out
}

/// Plans an exploration of every room reachable from the first room.
///
/// # Arguments
/// * `scene` — the world (ground truth is used for planning; the robot is simulated).
/// * `cfg` — step sizes, clearance, odometry noise.
/// * `seed` — randomness of the odometry noise only (the path itself is deterministic).
///
/// # Returns
/// A [`Trajectory`]: true and odometry poses, one per frame.
///
/// # Complexity
/// One A* per leg on the free grid: O(L · C log C) for L legs and C cells.
pub fn explore(
    scene: &Scene,
    cfg: &ExplorationConfig,
    seed: u64,
) -> Result<Trajectory, TrajectoryError> {
    if !(cfg.step_m > 0.0
        && cfg.turn_step_rad > 0.0
        && cfg.grid_resolution_m > 0.0
        && cfg.robot_radius_m >= 0.0)
    {
        return Err(TrajectoryError::Config(
            "step_m, turn_step_rad and grid_resolution_m must be > 0".into(),
        ));
    }
    let grid = FreeGrid::from_scene(scene, cfg.robot_radius_m, cfg.grid_resolution_m);

    // Depth-first tour over the door graph: a list of (target point, spin here?, room entered).
    let n = scene.rooms.len();
    let mut targets: Vec<([f64; 2], bool)> = Vec::new();
    let mut visited = vec![false; n];
    let mut rooms_visited = Vec::new();
    fn door_sides(scene: &Scene, d: &crate::world::Door, from_room: usize) -> ([f64; 2], [f64; 2]) {
        // Two points 0.5 m either side of the door, across the wall; the first in `from_room`.
        let p = d.position;
        let near_wall = scene.walls.iter().min_by(|a, b| {
            point_segment_distance(p, a.start, a.end)
                .total_cmp(&point_segment_distance(p, b.start, b.end))
        });
        let (dx, dy) = match near_wall {
            Some(w) => {
                let (ux, uy) = (w.end[0] - w.start[0], w.end[1] - w.start[1]);
                let l = (ux * ux + uy * uy).sqrt().max(1e-9);
                (-uy / l, ux / l)
            }
            None => (1.0, 0.0),
        };
        let a = [p[0] + 0.5 * dx, p[1] + 0.5 * dy];
        let b = [p[0] - 0.5 * dx, p[1] - 0.5 * dy];
        if point_in_polygon(a, &scene.rooms[from_room].polygon) {
            (a, b)
        } else {
            (b, a)
        }
    }
    fn visit(
        scene: &Scene,
        grid: &FreeGrid,
        cfg: &ExplorationConfig,
        room: usize,
        visited: &mut [bool],
        rooms_visited: &mut Vec<u32>,
        targets: &mut Vec<([f64; 2], bool)>,
    ) {
        visited[room] = true;
        rooms_visited.push(scene.rooms[room].id);
        for vp in room_viewpoints(scene, grid, room, cfg) {
            targets.push((vp, cfg.spin_at_viewpoints));
        }
        let rid = scene.rooms[room].id;
        for d in &scene.doors {
            let other = if d.rooms[0] == rid {
                d.rooms[1]
            } else if d.rooms[1] == rid {
                d.rooms[0]
            } else {
                continue;
            };
            let Some(o) = scene.rooms.iter().position(|r| r.id == other) else {
                continue;
            };
            if visited[o] {
                continue;
            }
            let (here, there) = door_sides(scene, d, room);
            targets.push((here, false));
            targets.push((there, false));
            visit(scene, grid, cfg, o, visited, rooms_visited, targets);
            targets.push((there, false));
            targets.push((here, false));
        }
    }
    let start_room = 0;
    visit(
        scene,
        &grid,
        cfg,
        start_room,
        &mut visited,
        &mut rooms_visited,
        &mut targets,
    );

    // Drive the tour: A* between consecutive targets, string-pulled, sampled at step_m, with
    // turns in place where the heading changes.
    let first = targets
        .first()
        .map(|t| t.0)
        .ok_or(TrajectoryError::NoFreeSpace(cfg.robot_radius_m))?;
    let start = grid
        .nearest_free(first)
        .ok_or(TrajectoryError::NoFreeSpace(cfg.robot_radius_m))?;
    let mut pose = {
        let p = grid.center(start.0, start.1);
        Pose2::new(p[0], p[1], 0.0)
    };
    let mut truth = vec![pose];
    let mut unreachable = Vec::new();
    for (target, spin) in &targets {
        let Some(goal) = grid.nearest_free(*target) else {
            unreachable.push(*target);
            continue;
        };
        let Some(from) = grid.cell_of([pose.x_m, pose.y_m]) else {
            continue;
        };
        let Some(cells) = grid.shortest_path(from, goal) else {
            unreachable.push(*target);
            continue;
        };
        let pts: Vec<[f64; 2]> = cells.iter().map(|&(c, r)| grid.center(c, r)).collect();
        for w in string_pull(&grid, &pts).windows(2) {
            drive_segment(&mut truth, &mut pose, w[1], cfg);
        }
        if *spin {
            let steps = (std::f64::consts::TAU / cfg.turn_step_rad).ceil() as usize;
            for _ in 0..steps {
                pose = Pose2::new(
                    pose.x_m,
                    pose.y_m,
                    pose.yaw_rad + std::f64::consts::TAU / steps as f64,
                );
                truth.push(pose);
            }
        }
    }
    let odom = integrate_odometry(&truth, &cfg.odometry, seed);
    Ok(Trajectory {
        truth,
        odom,
        rooms_visited,
        unreachable,
    })
}

/// Keeps only the corners of a grid path that a straight free segment cannot skip.
fn string_pull(grid: &FreeGrid, pts: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut out = Vec::new();
    if pts.is_empty() {
        return out;
    }
    let mut i = 0;
    out.push(pts[0]);
    while i + 1 < pts.len() {
        let mut j = pts.len() - 1;
        while j > i + 1 && !grid.segment_free(pts[i], pts[j]) {
            j -= 1;
        }
        out.push(pts[j]);
        i = j;
    }
    out
}

/// Turns toward `to`, then drives there in steps of `step_m`, appending poses.
fn drive_segment(truth: &mut Vec<Pose2>, pose: &mut Pose2, to: [f64; 2], cfg: &ExplorationConfig) {
    let (dx, dy) = (to[0] - pose.x_m, to[1] - pose.y_m);
    let len = (dx * dx + dy * dy).sqrt();
    if len < 1e-9 {
        return;
    }
    let heading = dy.atan2(dx);
    let turn = wrap_angle(heading - pose.yaw_rad);
    // Turn in place in equal steps no larger than turn_step_rad; the last one faces `to`.
    let turns = (turn.abs() / cfg.turn_step_rad).ceil() as usize;
    let yaw0 = pose.yaw_rad;
    for k in 1..=turns {
        *pose = Pose2::new(pose.x_m, pose.y_m, yaw0 + turn * k as f64 / turns as f64);
        truth.push(*pose);
    }
    let steps = (len / cfg.step_m).ceil() as usize;
    let (sx, sy) = (pose.x_m, pose.y_m);
    for k in 1..=steps {
        let t = k as f64 / steps as f64;
        *pose = Pose2::new(sx + t * dx, sy + t * dy, heading);
        truth.push(*pose);
    }
}

/// Odometry: integrates the true body-frame increments with the error model of
/// [`OdometryConfig`]. The first odometry pose equals the first true pose.
pub fn integrate_odometry(truth: &[Pose2], cfg: &OdometryConfig, seed: u64) -> Vec<Pose2> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0D0_E7A7_u64);
    let std_normal = Normal::new(0.0, 1.0).expect("unit normal");
    let scale = 1.0 + cfg.drift_fraction * std_normal.sample(&mut rng);
    let mut out = Vec::with_capacity(truth.len());
    let Some(&first) = truth.first() else {
        return out;
    };
    let mut est = first;
    out.push(est);
    for w in truth.windows(2) {
        let (a, b) = (w[0], w[1]);
        // Increment in a's body frame (REP-103: x forward, y left).
        let (dxw, dyw) = (b.x_m - a.x_m, b.y_m - a.y_m);
        let (s, c) = a.yaw_rad.sin_cos();
        let (dx, dy) = (c * dxw + s * dyw, -s * dxw + c * dyw);
        let dyaw = wrap_angle(b.yaw_rad - a.yaw_rad);
        let ds = (dx * dx + dy * dy).sqrt();
        // Random walks: variances add with distance (and angle) travelled.
        let n = cfg.translation_walk_m_per_sqrt_m * ds.sqrt();
        let dx_o = dx * scale + n * std_normal.sample(&mut rng);
        let dy_o = dy * scale + n * std_normal.sample(&mut rng);
        let yaw_sigma = (cfg.yaw_walk_rad_per_sqrt_m.powi(2) * ds
            + cfg.yaw_walk_rad_per_sqrt_rad.powi(2) * dyaw.abs())
        .sqrt();
        let dyaw_o = dyaw + yaw_sigma * std_normal.sample(&mut rng);
        let (s, c) = est.yaw_rad.sin_cos();
        est = Pose2::new(
            est.x_m + c * dx_o - s * dy_o,
            est.y_m + s * dx_o + c * dy_o,
            est.yaw_rad + dyaw_o,
        );
        out.push(est);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::generate::{GenerateConfig, generate_apartment};

    #[test]
    fn visits_every_room_without_touching_obstacles() {
        for seed in [0, 1, 2] {
            let scene = generate_apartment(seed, &GenerateConfig::default()).unwrap();
            let cfg = ExplorationConfig::default();
            let t = explore(&scene, &cfg, seed).unwrap();
            assert_eq!(t.rooms_visited.len(), scene.rooms.len(), "seed {seed}");
            // Every pose lies in some room, and every room holds at least one pose.
            for r in &scene.rooms {
                assert!(
                    t.truth
                        .iter()
                        .any(|p| point_in_polygon([p.x_m, p.y_m], &r.polygon)),
                    "seed {seed}: room {} never entered",
                    r.id
                );
            }
            // Keep clear of walls (the robot radius minus a grid cell of slack).
            for p in &t.truth {
                for w in &scene.walls {
                    let d = point_segment_distance([p.x_m, p.y_m], w.start, w.end);
                    assert!(
                        d > cfg.robot_radius_m - cfg.grid_resolution_m,
                        "seed {seed}: pose {p:?} is {d:.3} m from wall {}",
                        w.id
                    );
                }
            }
            // Consecutive poses never jump.
            for w in t.truth.windows(2) {
                let d = ((w[1].x_m - w[0].x_m).powi(2) + (w[1].y_m - w[0].y_m).powi(2)).sqrt();
                assert!(d <= cfg.step_m + 1e-9, "jump of {d} m");
            }
            assert!(
                t.unreachable.is_empty(),
                "seed {seed}: unreachable {:?}",
                t.unreachable
            );
        }
    }

    #[test]
    fn odometry_drifts_about_one_percent() {
        // The position error relative to the distance travelled so far, averaged over the poses
        // past 10 m and over seeds, is about the configured 1 % (the paths loop back, so the
        // scale error alone would cancel at the end).
        let scene = generate_apartment(5, &GenerateConfig::default()).unwrap();
        let mut ratios = Vec::new();
        for seed in 0..10 {
            let t = explore(&scene, &ExplorationConfig::default(), seed).unwrap();
            let mut travelled = 0.0;
            for i in 1..t.truth.len() {
                let (a, b) = (t.truth[i - 1], t.truth[i]);
                travelled += ((b.x_m - a.x_m).powi(2) + (b.y_m - a.y_m).powi(2)).sqrt();
                if travelled > 10.0 {
                    let o = t.odom[i];
                    let e = ((b.x_m - o.x_m).powi(2) + (b.y_m - o.y_m).powi(2)).sqrt();
                    ratios.push(e / travelled);
                }
            }
        }
        let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
        eprintln!("mean odometry drift {mean:.4} of distance travelled");
        assert!(
            (0.005..0.02).contains(&mean),
            "mean drift {mean:.4} of distance travelled"
        );
    }

    #[test]
    fn perfect_odometry_is_the_truth() {
        let scene = generate_apartment(5, &GenerateConfig::default()).unwrap();
        let cfg = ExplorationConfig {
            odometry: OdometryConfig::perfect(),
            ..Default::default()
        };
        let t = explore(&scene, &cfg, 1).unwrap();
        for (a, b) in t.truth.iter().zip(&t.odom) {
            assert!(
                (a.x_m - b.x_m).abs() < 1e-6
                    && (a.y_m - b.y_m).abs() < 1e-6
                    && wrap_angle(a.yaw_rad - b.yaw_rad).abs() < 1e-6
            );
        }
    }

    #[test]
    fn a_star_finds_the_straight_path_and_stops_at_walls() {
        let scene = generate_apartment(0, &GenerateConfig::default()).unwrap();
        let g = FreeGrid::from_scene(&scene, 0.2, 0.05);
        // Two free cells on one straight free line: the 8-connected path is that line.
        let a = g.nearest_free([1.0, 1.0]).unwrap();
        let b = (a.0 + 20, a.1);
        assert!(
            (0..=20).all(|k| g.is_free(a.0 + k, a.1)),
            "fixture: a free 1 m run"
        );
        let p = g.shortest_path(a, b).unwrap();
        assert_eq!(p.len(), 21, "{p:?}");
        assert_eq!((p[0], p[20]), (a, b));
        // A wall cell is not a start; a cell outside every room cannot be reached.
        let outside = g.cell_of([-0.05, -0.05]).unwrap();
        assert!(!g.is_free(outside.0, outside.1));
        assert!(g.shortest_path(a, outside).is_none());
    }
}
