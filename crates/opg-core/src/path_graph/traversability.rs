//! Where the robot's centre may be: the grid's free cells minus floor-standing furniture, shrunk
//! by the robot's radius, restricted to what is connected to the trajectory (design.md §4.3
//! step 4: "collision-free with the robot radius as clearance"). Also the grid searches the
//! construction and the evaluation share: nearest navigable cell, segment and sight tests,
//! shortest free-space paths.

use super::raster::for_each_cell_on_segment;
use crate::ordered::OrdF64;
use crate::scene_graph::{Cell, GridSpec, SceneGraph, squared_edt};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// The 8 neighbour offsets, orthogonal first.
const NEIGHBOURS: [(i64, i64); 8] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (1, -1),
    (-1, 1),
    (-1, -1),
];

/// The traversability layers of one grid.
///
/// Definitions (all on the scene graph's own grid):
/// - **traversable**: the cell is `Free` (or a non-occupied cell of a room) and not under the
///   box of a floor-standing object or of a thing it carries (unless the robot's footprint
///   covered it on the trajectory).
/// - **clearance**: the Euclidean distance from the cell's centre to the nearest
///   non-traversable cell's centre (exact EDT; cells outside the grid count as non-traversable
///   through the grid's unknown margin).
/// - **clear**: traversable with clearance ≥ the robot radius.
/// - **navigable**: clear and 8-connected (no corner cutting) through clear cells to a
///   trajectory pose, or joined to such cells through a narrow passage ([`Passages`]: cells of
///   clearance ≥ `Passages::clearance_m` on the cheapest path between two regions, and the
///   regions they join). These are the free cells of the evaluation's `coverage`.
#[derive(Clone, Debug)]
pub struct Traversability {
    /// The grid.
    pub spec: GridSpec,
    /// Per cell, whether the robot's centre may be there.
    pub navigable: Vec<bool>,
    /// Per cell, the clearance (m).
    pub clearance_m: Vec<f32>,
    /// Per cell, whether sight is blocked (an `Occupied` cell: a wall).
    pub sight_blocked: Vec<bool>,
    /// The robot radius used (m).
    pub robot_radius_m: f64,
    /// Per cell, whether it is navigable only as part of a narrow passage ([`Passages`]): its
    /// clearance is below the robot radius (but at least [`Passages::clearance_m`]).
    pub passage: Vec<bool>,
    /// Passages opened (each joins one more region to the navigable floor).
    pub passage_count: usize,
    clear: Vec<bool>,
    /// Per cell, bit k set when the move `NEIGHBOURS[k]` to a navigable cell is allowed (see
    /// [`neighbours`]); 0 for cells that are not navigable.
    moves: Vec<u8>,
}

/// How the navigable regions may be joined through places narrower than the robot's clearance
/// (design.md §4.3 step 5, "bridging of disconnected components"; paper §III-C, "additional
/// nodes are inserted between neighbouring components").
///
/// The occupancy grid's walls come out thicker than the building's: the mapped structure
/// points of a wall face spread over a cell or two, so a 0.7–1.0 m door of the realistic
/// floor plans is a 0.5–0.6 m gap on the grid (`opg_sim::world::realistic`, measured on seeds 1
/// and 2), and with a 0.2 m robot radius some of them keep no cell of full clearance. Regions
/// of clear cells are therefore joined, where no clear path joins them, by the cheapest path
/// through cells of clearance ≥ `clearance_m` (Dijkstra; a step through a cell below the robot
/// radius costs up to `1 + NARROW_PENALTY` times its length, so the path crosses the narrow part
/// where it is widest and by its shortest way). The cells of that path become navigable
/// ([`Traversability::passage`] marks those below the radius).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Passages {
    /// The least clearance a passage cell may have (m); at or above the robot radius no passage
    /// is opened.
    pub clearance_m: f64,
    /// Regions of clear cells that no trajectory pose seeds are joined too when at least this
    /// large (m²); `INFINITY`: only the regions the robot drove in are joined.
    pub min_region_m2: f64,
}

impl Passages {
    /// No passages: the navigable floor is the clear cells connected to the trajectory.
    pub fn none() -> Passages {
        Passages {
            clearance_m: f64::INFINITY,
            min_region_m2: f64::INFINITY,
        }
    }
}

/// A step through a passage cell of clearance `c` below the robot radius `r` costs
/// `1 + NARROW_PENALTY · (r − c) / r` times its length: with 4, a cell at half the radius costs
/// 3 ×, so a detour of a few cells to the widest part of a gap is cheaper than its narrow edge.
const NARROW_PENALTY: f64 = 4.0;

/// An axis-aligned xy box (m, world) that blocks traversal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FloorBox {
    /// Minimum corner (m).
    pub min_xy_m: [f64; 2],
    /// Maximum corner (m).
    pub max_xy_m: [f64; 2],
}

impl Traversability {
    /// Builds the layers.
    ///
    /// # Arguments
    /// - `scene`: its grid (`Free` / `Occupied` / `Unknown`).
    /// - `blocking_boxes`: footprints of floor-standing objects and of what they carry
    ///   ([`super::build::blocking_boxes`]).
    /// - `trajectory_xy_m`: the robot's positions: their footprint (`robot_radius_m`) is never
    ///   blocked by a box (the robot drove there), and they seed the navigable region.
    /// - `robot_radius_m`: the clearance.
    /// - `trajectory_snap_m`: a pose whose cell is not clear seeds from the nearest clear cell
    ///   within this distance.
    ///
    /// # Complexity
    /// O(cells + box cells + poses · footprint cells).
    pub fn new(
        scene: &SceneGraph,
        blocking_boxes: &[FloorBox],
        trajectory_xy_m: &[[f64; 2]],
        robot_radius_m: f64,
        trajectory_snap_m: f64,
    ) -> Traversability {
        Self::with_passages(
            scene,
            blocking_boxes,
            trajectory_xy_m,
            robot_radius_m,
            trajectory_snap_m,
            &Passages::none(),
        )
    }

    /// [`Self::new`], then the navigable regions joined through narrow passages ([`Passages`]).
    ///
    /// # Complexity
    /// O(cells) for the layers, plus O(cells log cells) per passage.
    pub fn with_passages(
        scene: &SceneGraph,
        blocking_boxes: &[FloorBox],
        trajectory_xy_m: &[[f64; 2]],
        robot_radius_m: f64,
        trajectory_snap_m: f64,
        passages: &Passages,
    ) -> Traversability {
        let spec = scene.grid.spec;
        let n = spec.len();
        // Observed free cells, and every non-occupied cell of a room: observed floor is patchy
        // (a sparse recording, floor hidden under furniture), and the scene graph's rooms are
        // the building's interior with those holes filled (`scene_graph::rooms::interior_mask`).
        let mut traversable: Vec<bool> = scene
            .grid
            .cells
            .iter()
            .zip(&scene.room_of_cell)
            .map(|(&c, room)| c == Cell::Free || (c != Cell::Occupied && room.is_some()))
            .collect();
        let mut driven = vec![false; n];
        let reach = (robot_radius_m / spec.resolution_m).ceil() as i64;
        for t in trajectory_xy_m {
            let Some((cx, cy)) = spec.cell_of(t[0], t[1]) else {
                continue;
            };
            for dy in -reach..=reach {
                for dx in -reach..=reach {
                    if let Some(i) = index_of(&spec, cx as i64 + dx, cy as i64 + dy) {
                        let (ix, iy) = spec.coords(i);
                        let c = spec.center_m(ix, iy);
                        if norm_xy(c[0] - t[0], c[1] - t[1]) <= robot_radius_m {
                            driven[i] = true;
                        }
                    }
                }
            }
        }
        for b in blocking_boxes {
            let lo = spec.cell_of(b.min_xy_m[0], b.min_xy_m[1]);
            let hi = spec.cell_of(b.max_xy_m[0], b.max_xy_m[1]);
            // Clamp boxes that stick out of the grid to it.
            let clamp = |v: f64, o: f64, len: usize| {
                (((v - o) / spec.resolution_m).floor()).clamp(0.0, len as f64 - 1.0) as usize
            };
            let (x0, y0, x1, y1) = match (lo, hi) {
                (Some(l), Some(h)) => (l.0, l.1, h.0, h.1),
                _ => {
                    if !(b.min_xy_m.iter().chain(&b.max_xy_m).all(|v| v.is_finite())) || n == 0 {
                        continue;
                    }
                    (
                        clamp(b.min_xy_m[0], spec.origin_xy_m[0], spec.width),
                        clamp(b.min_xy_m[1], spec.origin_xy_m[1], spec.height),
                        clamp(b.max_xy_m[0], spec.origin_xy_m[0], spec.width),
                        clamp(b.max_xy_m[1], spec.origin_xy_m[1], spec.height),
                    )
                }
            };
            for iy in y0..=y1 {
                for ix in x0..=x1 {
                    let i = spec.index(ix, iy);
                    if !driven[i] {
                        traversable[i] = false;
                    }
                }
            }
        }
        let blocked: Vec<bool> = traversable.iter().map(|&t| !t).collect();
        let sq = squared_edt(&blocked, spec.width, spec.height);
        let clearance_m: Vec<f32> = sq
            .iter()
            .map(|&d| (d.sqrt() * spec.resolution_m) as f32)
            .collect();
        // Compare in cells² (exact integers) so that the radius test does not depend on f32
        // round-off: clearance ≥ r ⇔ d² ≥ (r / res)².
        let r_cells2 = (robot_radius_m / spec.resolution_m).powi(2) - 1e-9;
        let clear: Vec<bool> = (0..n)
            .map(|i| traversable[i] && sq[i] >= r_cells2)
            .collect();
        let sight_blocked = scene
            .grid
            .cells
            .iter()
            .map(|&c| c == Cell::Occupied)
            .collect();
        let mut t = Traversability {
            spec,
            navigable: vec![false; n],
            clearance_m,
            sight_blocked,
            robot_radius_m,
            passage: vec![false; n],
            passage_count: 0,
            clear,
            moves: Vec::new(),
        };
        // Seeds: every pose's cell, or its nearest clear cell.
        let mut seeds = Vec::new();
        for p in trajectory_xy_m {
            if let Some(i) = t.nearest_in(&t.clear, *p, trajectory_snap_m) {
                seeds.push(i);
            }
        }
        seeds.sort_unstable();
        seeds.dedup();
        let mut stack = Vec::new();
        for s in seeds {
            if t.navigable[s] {
                continue;
            }
            t.navigable[s] = true;
            stack.push(s);
            while let Some(i) = stack.pop() {
                for j in neighbours(&spec, i, &t.clear) {
                    if !t.navigable[j] {
                        t.navigable[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        if passages.clearance_m < robot_radius_m {
            let p2 = (passages.clearance_m / spec.resolution_m).powi(2) - 1e-9;
            let relaxed: Vec<bool> = (0..n).map(|i| traversable[i] && sq[i] >= p2).collect();
            t.join_through_passages(&relaxed, passages);
        }
        t.moves = (0..n)
            .map(|i| {
                if !t.navigable[i] {
                    return 0;
                }
                let mut m = 0u8;
                for j in neighbours(&spec, i, &t.navigable) {
                    let (x, y) = spec.coords(i);
                    let (u, v) = spec.coords(j);
                    let d = (u as i64 - x as i64, v as i64 - y as i64);
                    if let Some(k) = NEIGHBOURS.iter().position(|&o| o == d) {
                        m |= 1 << k;
                    }
                }
                m
            })
            .collect();
        t
    }

    /// Joins the regions of clear cells through passages of `relaxed` cells (traversable with
    /// at least [`Passages::clearance_m`]); see [`Passages`]. Starting from the largest region
    /// of the navigable floor, the cheapest path to a cell of another region (one the
    /// trajectory seeds, or one of at least `min_region_m2`) is opened and that region joins;
    /// a floor group from which no passage leads on is left as it is (free space that is truly
    /// disconnected stays so).
    ///
    /// # Complexity
    /// O(cells log cells) per passage opened, O(cells) per group that leads nowhere.
    fn join_through_passages(&mut self, relaxed: &[bool], p: &Passages) {
        let spec = self.spec;
        let n = spec.len();
        // Regions of clear cells (8-connected, no corner cutting), labelled in cell order.
        let mut comp = vec![u32::MAX; n];
        let mut sizes: Vec<usize> = Vec::new();
        let mut stack = Vec::new();
        for s in 0..n {
            if !self.clear[s] || comp[s] != u32::MAX {
                continue;
            }
            let id = sizes.len() as u32;
            comp[s] = id;
            stack.push(s);
            let mut size = 0;
            while let Some(i) = stack.pop() {
                size += 1;
                for j in neighbours(&spec, i, &self.clear) {
                    if comp[j] == u32::MAX {
                        comp[j] = id;
                        stack.push(j);
                    }
                }
            }
            sizes.push(size);
        }
        let k = sizes.len();
        if k < 2 {
            return;
        }
        let mut seeded = vec![false; k];
        for i in 0..n {
            if self.navigable[i] {
                seeded[comp[i] as usize] = true;
            }
        }
        let min_cells = p.min_region_m2 / (spec.resolution_m * spec.resolution_m);
        let eligible: Vec<bool> = (0..k)
            .map(|c| seeded[c] || sizes[c] as f64 >= min_cells)
            .collect();
        // Union-find over regions; a root keeps its own index.
        let mut parent: Vec<usize> = (0..k).collect();
        fn find(p: &mut [usize], mut x: usize) -> usize {
            while p[x] != x {
                p[x] = p[p[x]];
                x = p[x];
            }
            x
        }
        let mut failed = vec![false; k];
        let r = self.robot_radius_m;
        loop {
            // The largest group in the navigable floor that has not failed (ties: lowest root).
            let mut gsize = vec![0usize; k];
            let mut floor = vec![false; k];
            for c in 0..k {
                let root = find(&mut parent, c);
                gsize[root] += sizes[c];
                floor[root] |= seeded[c];
            }
            let Some(main) = (0..k)
                .filter(|&c| parent[c] == c && floor[c] && !failed[c])
                .max_by(|&a, &b| gsize[a].cmp(&gsize[b]).then(b.cmp(&a)))
            else {
                break;
            };
            // Dijkstra from the group's navigable cells over `relaxed` cells.
            let mut dist = vec![f64::INFINITY; n];
            let mut prev = vec![u32::MAX; n];
            let mut heap = BinaryHeap::new();
            for i in 0..n {
                if self.navigable[i]
                    && comp[i] != u32::MAX
                    && find(&mut parent, comp[i] as usize) == main
                {
                    dist[i] = 0.0;
                    heap.push(Reverse((OrdF64(0.0), i)));
                }
            }
            let mut target = None;
            while let Some(Reverse((OrdF64(d), i))) = heap.pop() {
                if d > dist[i] {
                    continue;
                }
                if comp[i] != u32::MAX {
                    let c = comp[i] as usize;
                    if eligible[c] && find(&mut parent, c) != main {
                        target = Some(i);
                        break;
                    }
                }
                let (x, y) = spec.coords(i);
                for j in neighbours(&spec, i, relaxed) {
                    let (u, v) = spec.coords(j);
                    let step = if u != x && v != y {
                        std::f64::consts::SQRT_2
                    } else {
                        1.0
                    };
                    let narrow = if self.clear[j] {
                        0.0
                    } else {
                        ((r - f64::from(self.clearance_m[j])) / r).clamp(0.0, 1.0)
                    };
                    let nd = d + step * (1.0 + NARROW_PENALTY * narrow);
                    if nd < dist[j] {
                        dist[j] = nd;
                        prev[j] = i as u32;
                        heap.push(Reverse((OrdF64(nd), j)));
                    }
                }
            }
            let Some(t) = target else {
                failed[main] = true;
                continue;
            };
            // Open the path: its cells, and both side cells of each diagonal step (in `relaxed`
            // by the no-corner-cutting rule), so that consecutive cells stay joinable.
            let mut path = vec![t];
            while let Some(&c) = path.last() {
                if prev[c] == u32::MAX {
                    break;
                }
                path.push(prev[c] as usize);
            }
            let mut open = path.clone();
            for w in path.windows(2) {
                let ((x0, y0), (x1, y1)) = (spec.coords(w[0]), spec.coords(w[1]));
                if x0 != x1 && y0 != y1 {
                    open.push(spec.index(x1, y0));
                    open.push(spec.index(x0, y1));
                }
            }
            let mut joined: Vec<usize> = Vec::new();
            for &c in &open {
                if comp[c] == u32::MAX {
                    if !self.navigable[c] {
                        self.navigable[c] = true;
                        self.passage[c] = true;
                    }
                } else {
                    joined.push(comp[c] as usize);
                }
            }
            joined.sort_unstable();
            joined.dedup();
            for c in joined {
                let root = find(&mut parent, c);
                if root != main {
                    parent[root] = main;
                }
            }
            // Every region of the group is navigable floor now.
            for (nav, &c) in self.navigable.iter_mut().zip(&comp) {
                if !*nav && c != u32::MAX && find(&mut parent, c as usize) == main {
                    *nav = true;
                }
            }
            self.passage_count += 1;
        }
    }

    /// Whether cell `i` is clear (traversable with the robot's clearance), connected or not.
    pub fn is_clear(&self, i: usize) -> bool {
        self.clear.get(i).copied().unwrap_or(false)
    }

    /// Number of navigable cells.
    pub fn navigable_count(&self) -> usize {
        self.navigable.iter().filter(|&&b| b).count()
    }

    /// World xy of cell `i`'s centre (m).
    pub fn center_of(&self, i: usize) -> [f64; 2] {
        let (ix, iy) = self.spec.coords(i);
        self.spec.center_m(ix, iy)
    }

    /// The navigable cell whose centre is nearest `p` within `max_m` (ties: lower index).
    ///
    /// # Complexity
    /// O((max_m / resolution)²).
    pub fn nearest_navigable(&self, p: [f64; 2], max_m: f64) -> Option<usize> {
        self.nearest_in(&self.navigable, p, max_m)
    }

    fn nearest_in(&self, mask: &[bool], p: [f64; 2], max_m: f64) -> Option<usize> {
        let spec = &self.spec;
        if !(p[0].is_finite() && p[1].is_finite()) {
            return None;
        }
        let r = spec.resolution_m;
        let cx = ((p[0] - spec.origin_xy_m[0]) / r).floor();
        let cy = ((p[1] - spec.origin_xy_m[1]) / r).floor();
        let k = (max_m / r).ceil() + 1.0;
        // Entirely outside the grid by more than the search radius: nothing to find.
        if cx + k < 0.0
            || cy + k < 0.0
            || cx - k >= spec.width as f64
            || cy - k >= spec.height as f64
        {
            return None;
        }
        let (cx, cy, k) = (cx as i64, cy as i64, k as i64);
        let mut best: Option<(f64, usize)> = None;
        for iy in (cy - k).max(0)..=(cy + k).min(spec.height as i64 - 1) {
            for ix in (cx - k).max(0)..=(cx + k).min(spec.width as i64 - 1) {
                let i = spec.index(ix as usize, iy as usize);
                if !mask[i] {
                    continue;
                }
                let c = spec.center_m(ix as usize, iy as usize);
                let d = norm_xy(c[0] - p[0], c[1] - p[1]);
                if d <= max_m && best.is_none_or(|(bd, bi)| d < bd || (d == bd && i < bi)) {
                    best = Some((d, i));
                }
            }
        }
        best.map(|b| b.1)
    }

    /// Whether the robot's centre can follow the straight segment `a → b`: every cell the
    /// segment passes through (exact supercover raster) is navigable, i.e. free with clearance
    /// ≥ the robot radius and connected to the trajectory.
    ///
    /// # Complexity
    /// O(|b − a| / resolution): one lookup per cell crossed.
    pub fn segment_clear(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        for_each_cell_on_segment(&self.spec, a, b, |x, y| {
            index_of(&self.spec, x, y).is_some_and(|i| self.navigable[i])
        })
    }

    /// Whether `b` is in sight of `a`: no wall (`Occupied`) cell and no cell outside the grid
    /// on the segment.
    ///
    /// # Complexity
    /// O(|b − a| / resolution).
    pub fn line_of_sight(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        for_each_cell_on_segment(&self.spec, a, b, |x, y| {
            index_of(&self.spec, x, y).is_some_and(|i| !self.sight_blocked[i])
        })
    }

    /// Marks (in `covered`) every cell within `radius_m` of `p` whose centre a ray from `p` reaches
    /// before a wall: `rays` rays cast evenly around `p`, each walked by the exact raster. A cell
    /// is marked when some ray crosses it in sight of `p`.
    ///
    /// # Complexity
    /// O(rays · radius / resolution).
    pub fn mark_in_sight(&self, p: [f64; 2], radius_m: f64, rays: usize, covered: &mut [bool]) {
        let spec = &self.spec;
        for k in 0..rays {
            let a = k as f64 * std::f64::consts::TAU / rays as f64;
            let end = [p[0] + radius_m * a.cos(), p[1] + radius_m * a.sin()];
            for_each_cell_on_segment(spec, p, end, |x, y| {
                let Some(i) = index_of(spec, x, y) else {
                    return false;
                };
                if self.sight_blocked[i] {
                    return false;
                }
                let c = self.center_of(i);
                if norm_xy(c[0] - p[0], c[1] - p[1]) <= radius_m {
                    covered[i] = true;
                }
                true
            });
        }
    }

    /// The shortest 8-connected path (no corner cutting) through navigable cells from any cell of
    /// `sources` to the first cell where `is_target` holds (Dijkstra; steps cost 1 or √2 cells).
    ///
    /// # Returns
    /// The cells from a source to the target and the path length (m), or `None` when no target is
    /// reachable.
    ///
    /// # Complexity
    /// O(cells log cells).
    pub fn shortest_path_to(
        &self,
        sources: &[usize],
        mut is_target: impl FnMut(usize) -> bool,
    ) -> Option<(Vec<usize>, f64)> {
        let n = self.spec.len();
        let mut dist = vec![f64::INFINITY; n];
        let mut prev = vec![usize::MAX; n];
        let mut heap = BinaryHeap::new();
        for &s in sources {
            if s < n && self.navigable[s] && dist[s] > 0.0 {
                dist[s] = 0.0;
                heap.push(Reverse((OrdF64(0.0), s)));
            }
        }
        while let Some(Reverse((OrdF64(d), i))) = heap.pop() {
            if d > dist[i] {
                continue;
            }
            if is_target(i) {
                let mut path = vec![i];
                let mut c = i;
                while prev[c] != usize::MAX {
                    c = prev[c];
                    path.push(c);
                }
                path.reverse();
                return Some((path, d * self.spec.resolution_m));
            }
            let (x, y) = self.spec.coords(i);
            for j in neighbours(&self.spec, i, &self.navigable) {
                let (u, v) = self.spec.coords(j);
                let step = if u != x && v != y {
                    std::f64::consts::SQRT_2
                } else {
                    1.0
                };
                let nd = d + step;
                if nd < dist[j] {
                    dist[j] = nd;
                    prev[j] = i;
                    heap.push(Reverse((OrdF64(nd), j)));
                }
            }
        }
        None
    }

    /// The free-space shortest path length between two navigable points (m), as close to the
    /// Euclidean shortest path as a grid allows: A* over 16-connected moves (the 8 neighbours and
    /// the 8 knight moves, each move's segment checked by [`Self::segment_clear`]), then the path
    /// shortened by string pulling (a vertex is dropped while the segment that skips it stays
    /// clear). A 16-connected path is at most 2.7 % longer than the straight line it
    /// approximates, and string pulling removes most of that, so this is a tight upper bound on
    /// the true shortest path.
    ///
    /// # Returns
    /// The length (m), or `None` when `b` is not reachable from `a`.
    ///
    /// # Complexity
    /// O(cells log cells) per query.
    pub fn free_space_distance(&self, a: [f64; 2], b: [f64; 2]) -> Option<f64> {
        let ia = self
            .spec
            .cell_of(a[0], a[1])
            .map(|(x, y)| self.spec.index(x, y))?;
        let ib = self
            .spec
            .cell_of(b[0], b[1])
            .map(|(x, y)| self.spec.index(x, y))?;
        if !(self.navigable[ia] && self.navigable[ib]) {
            return None;
        }
        if self.segment_clear(a, b) {
            return Some(norm_xy(a[0] - b[0], a[1] - b[1]));
        }
        const MOVES: [(i64, i64); 16] = [
            (1, 0),
            (-1, 0),
            (0, 1),
            (0, -1),
            (1, 1),
            (1, -1),
            (-1, 1),
            (-1, -1),
            (2, 1),
            (1, 2),
            (-1, 2),
            (-2, 1),
            (-2, -1),
            (-1, -2),
            (1, -2),
            (2, -1),
        ];
        let n = self.spec.len();
        let r = self.spec.resolution_m;
        let goal = self.center_of(ib);
        let h = |i: usize| {
            let c = self.center_of(i);
            norm_xy(c[0] - goal[0], c[1] - goal[1]) / r
        };
        let mut g = vec![f64::INFINITY; n];
        let mut prev = vec![usize::MAX; n];
        let mut heap = BinaryHeap::new();
        g[ia] = 0.0;
        heap.push(Reverse((OrdF64(h(ia)), ia)));
        let mut found = false;
        while let Some(Reverse((OrdF64(f), i))) = heap.pop() {
            if i == ib {
                found = true;
                break;
            }
            if f > g[i] + h(i) + 1e-9 {
                continue;
            }
            let (x, y) = self.spec.coords(i);
            let ci = self.center_of(i);
            for &(dx, dy) in &MOVES {
                let Some(j) = index_of(&self.spec, x as i64 + dx, y as i64 + dy) else {
                    continue;
                };
                if !self.navigable[j] {
                    continue;
                }
                if !self.segment_clear(ci, self.center_of(j)) {
                    continue;
                }
                let nd = g[i] + ((dx * dx + dy * dy) as f64).sqrt();
                if nd < g[j] {
                    g[j] = nd;
                    prev[j] = i;
                    heap.push(Reverse((OrdF64(nd + h(j)), j)));
                }
            }
        }
        if !found {
            return None;
        }
        let mut cells = vec![ib];
        let mut c = ib;
        while prev[c] != usize::MAX {
            c = prev[c];
            cells.push(c);
        }
        cells.reverse();
        // The path's points: the exact ends, the cell centres between.
        let mut pts: Vec<[f64; 2]> = Vec::with_capacity(cells.len() + 1);
        pts.push(a);
        pts.extend(
            cells[1..cells.len().saturating_sub(1)]
                .iter()
                .map(|&i| self.center_of(i)),
        );
        pts.push(b);
        Some(self.pulled_length(&pts))
    }

    /// The length of `pts` after string pulling ([`Self::pull`], no jump limit).
    fn pulled_length(&self, pts: &[[f64; 2]]) -> f64 {
        let keep = self.pull(pts, f64::INFINITY);
        keep.windows(2)
            .map(|w| norm_xy(pts[w[0]][0] - pts[w[1]][0], pts[w[0]][1] - pts[w[1]][1]))
            .sum()
    }

    /// Greedy string pulling of a path: from each kept vertex, the next kept one is the farthest
    /// later vertex in clear straight view ([`Self::segment_clear`]) and at most `max_jump_m`
    /// away; the forward scan tolerates a few blocked vertices in a row (clearance is not
    /// monotone along a path) before it stops. Consecutive vertices of `pts` must be in clear
    /// view of each other (as the cell centres of a path from [`Self::shortest_path_to`] are).
    ///
    /// # Returns
    /// Indices into `pts` of the kept vertices, first and last included.
    ///
    /// # Complexity
    /// O(|pts| · jump / resolution).
    pub fn pull(&self, pts: &[[f64; 2]], max_jump_m: f64) -> Vec<usize> {
        const MISSES: usize = 12;
        let mut keep = Vec::new();
        if pts.is_empty() {
            return keep;
        }
        let last = pts.len() - 1;
        let mut a = 0;
        keep.push(0);
        while a < last {
            let pa = pts[a];
            let mut j = a + 1;
            let mut misses = 0;
            for (k, pk) in pts.iter().enumerate().skip(a + 1) {
                if norm_xy(pk[0] - pa[0], pk[1] - pa[1]) > max_jump_m {
                    break;
                }
                if self.segment_clear(pa, *pk) {
                    j = k;
                    misses = 0;
                } else {
                    misses += 1;
                    if misses > MISSES {
                        break;
                    }
                }
            }
            keep.push(j);
            a = j;
        }
        keep
    }

    /// Free-space distances from cell `source` over navigable cells, 8-connected without corner
    /// cutting (steps of 1 and 1.4 cells), up to `max_m`.
    ///
    /// # Returns
    /// Per cell the distance (m; `INFINITY` where not reached) and the predecessor on a shortest
    /// path (`u32::MAX` for the source and cells not reached).
    ///
    /// # Complexity
    /// O(k) for the k cells within `max_m`.
    pub fn distances_from(&self, source: usize, max_m: f64) -> (Vec<f64>, Vec<u32>) {
        // Dial's algorithm on integer chamfer costs 5 (orthogonal) and 7 (diagonal): a bucket
        // queue of 8 rings (a step never lands in the ring being drained), so each reached cell
        // costs O(1). 7/5 = 1.4 for √2 overestimates nothing and underestimates diagonals by 1 %.
        let n = self.spec.len();
        let mut d = vec![u32::MAX; n];
        let mut prev = vec![u32::MAX; n];
        if source < n && self.navigable[source] {
            let w = self.spec.width as isize;
            let offsets: [isize; 8] = NEIGHBOURS.map(|(dx, dy)| dx as isize + dy as isize * w);
            let limit = (max_m / self.spec.resolution_m * 5.0).min(f64::from(u32::MAX - 8)) as u32;
            let mut rings: [Vec<u32>; 8] = Default::default();
            d[source] = 0;
            rings[0].push(source as u32);
            let mut pending = 1usize;
            let mut cur = 0u32;
            while pending > 0 {
                let ring = std::mem::take(&mut rings[(cur % 8) as usize]);
                pending -= ring.len();
                for &i in &ring {
                    let i = i as usize;
                    if d[i] != cur {
                        continue;
                    }
                    let m = self.moves[i];
                    for (k, off) in offsets.iter().enumerate() {
                        if m & (1 << k) == 0 {
                            continue;
                        }
                        let j = (i as isize + off) as usize;
                        let nd = cur + if k < 4 { 5 } else { 7 };
                        if nd <= limit && nd < d[j] {
                            d[j] = nd;
                            prev[j] = i as u32;
                            rings[(nd % 8) as usize].push(j as u32);
                            pending += 1;
                        }
                    }
                }
                rings[(cur % 8) as usize] = ring;
                rings[(cur % 8) as usize].clear();
                cur += 1;
            }
        }
        let r = self.spec.resolution_m / 5.0;
        let dist = d
            .into_iter()
            .map(|v| {
                if v == u32::MAX {
                    f64::INFINITY
                } else {
                    f64::from(v) * r
                }
            })
            .collect();
        (dist, prev)
    }
}

/// The 8-neighbours of `i` in `mask`, without cutting corners (a diagonal step needs both
/// orthogonal cells beside it in `mask`), so that the straight segment between the centres of
/// two neighbours always passes the raster test of [`Traversability::segment_clear`].
fn neighbours(spec: &GridSpec, i: usize, mask: &[bool]) -> impl Iterator<Item = usize> {
    let (x, y) = spec.coords(i);
    let (x, y) = (x as i64, y as i64);
    let ok = |dx: i64, dy: i64| index_of(spec, x + dx, y + dy).filter(|&j| mask[j]);
    let mut out = [usize::MAX; 8];
    for (k, &(dx, dy)) in NEIGHBOURS.iter().enumerate() {
        if let Some(j) = ok(dx, dy)
            && (dx == 0 || dy == 0 || (ok(dx, 0).is_some() && ok(0, dy).is_some()))
        {
            out[k] = j;
        }
    }
    out.into_iter().filter(|&j| j != usize::MAX)
}

/// `√(dx² + dy²)`: the plain formula, which is several times faster than `f64::hypot` (that
/// guards against overflow the metre-scale values here never reach) in the hot loops.
#[inline]
pub(crate) fn norm_xy(dx: f64, dy: f64) -> f64 {
    (dx * dx + dy * dy).sqrt()
}

/// The row-major index of `(ix, iy)` when inside the grid.
pub(crate) fn index_of(spec: &GridSpec, ix: i64, iy: i64) -> Option<usize> {
    if ix < 0 || iy < 0 || ix >= spec.width as i64 || iy >= spec.height as i64 {
        None
    } else {
        Some(spec.index(ix as usize, iy as usize))
    }
}
