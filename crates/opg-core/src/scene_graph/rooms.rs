//! Rooms and doorways from the occupancy grid (paper §III-B, design.md §4.2): the free space
//! is closed over unobserved floor, its Euclidean distance field is flooded from the highest
//! distances down (a watershed), basins merge unless the saddle between them is much
//! narrower than both (a doorway), and the narrow boundaries left between rooms are the
//! doorways.
//!
//! Unknown cells: observed floor is patchy (under furniture, in the camera's blind spots), but
//! nothing outside the building is ever observed free. The interior is therefore
//! 1. every `Free` cell;
//! 2. every unknown cell enclosed by free space and walls (a hole not connected to the grid's
//!    border through unknown cells) — the floor under a bed seen from both sides;
//! 3. every unknown cell within `unknown_fill_m` of free space that stays more than
//!    `unknown_fill_m` from the outside unknown (a morphological closing whose erosion only
//!    works against the outside, so that walls do not shrink it).
//!
//! `Occupied` cells are never interior.

use super::config::RoomConfig;
use super::grid::{Cell, OccupancyGrid, squared_edt};
use crate::RoomId;

/// The interior mask of `grid` (see the module docs).
///
/// # Arguments
/// - `grid`: the occupancy grid.
/// - `fill_m`: the closing radius ([`RoomConfig::unknown_fill_m`]).
///
/// # Returns
/// One flag per cell (row-major): whether the cell is free space inside the building.
///
/// # Complexity
/// O(cells): two distance transforms and one flood fill.
pub fn interior_mask(grid: &OccupancyGrid, fill_m: f64) -> Vec<bool> {
    let (w, h) = (grid.spec.width, grid.spec.height);
    let r = grid.spec.resolution_m;
    let fill_sq = (fill_m / r).powi(2);
    let free: Vec<bool> = grid.cells.iter().map(|&c| c == Cell::Free).collect();
    let d_free = squared_edt(&free, w, h);
    let dilated: Vec<bool> = (0..w * h)
        .map(|i| grid.cells[i] != Cell::Occupied && (free[i] || d_free[i] <= fill_sq))
        .collect();
    // The outside: unknown cells connected to the border through unknown cells.
    let mut outside = vec![false; w * h];
    let mut stack = Vec::new();
    let open = |i: usize| grid.cells[i] == Cell::Unknown;
    for ix in 0..w {
        for iy in [0, h.saturating_sub(1)] {
            stack.push(iy * w + ix);
        }
    }
    for iy in 0..h {
        for ix in [0, w.saturating_sub(1)] {
            stack.push(iy * w + ix);
        }
    }
    while let Some(i) = stack.pop() {
        if outside[i] || !open(i) {
            continue;
        }
        outside[i] = true;
        let (x, y) = (i % w, i / w);
        if x > 0 {
            stack.push(i - 1);
        }
        if x + 1 < w {
            stack.push(i + 1);
        }
        if y > 0 {
            stack.push(i - w);
        }
        if y + 1 < h {
            stack.push(i + w);
        }
    }
    // The erosion works against the outside proper: unknown cells connected to the border
    // that the dilation did not reach, and the border itself (for a grid with a thin margin).
    let undilated_outside: Vec<bool> = (0..w * h).map(|i| outside[i] && !dilated[i]).collect();
    let d_out = squared_edt(&undilated_outside, w, h);
    (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as f64, (i / w) as f64);
            let to_border = x.min(y).min((w - 1) as f64 - x).min((h - 1) as f64 - y) + 1.0;
            free[i]
                || (grid.cells[i] == Cell::Unknown
                    && (!outside[i]
                        || (dilated[i] && d_out[i] > fill_sq && to_border * to_border > fill_sq)))
        })
        .collect()
}

/// The result of [`segment_rooms`].
#[derive(Clone, Debug, PartialEq)]
pub struct RoomSegmentation {
    /// Interior flag per cell ([`interior_mask`]).
    pub interior: Vec<bool>,
    /// Distance from each cell to the nearest non-interior cell (m); 0 outside the interior.
    pub distance_m: Vec<f32>,
    /// Room of each cell; `None` outside the interior and in dropped specks.
    pub room_of_cell: Vec<Option<RoomId>>,
    /// Number of rooms (ids `0..rooms`), numbered by their first cell in row-major order.
    pub rooms: usize,
}

/// A doorway found by [`find_doorways`].
#[derive(Clone, Debug, PartialEq)]
pub struct DoorwayCell {
    /// The rooms, lower id first.
    pub rooms: [RoomId; 2],
    /// Centre (m, world xy): midway between the two cells of the shared boundary where the
    /// opening is widest.
    pub center_xy_m: [f64; 2],
    /// Width of the opening there: twice the distance to the nearest wall (m).
    pub width_m: f64,
    /// Cells of this piece of the shared boundary (both sides).
    pub boundary_cells: usize,
}

fn find(parent: &mut [u32], mut a: u32) -> u32 {
    while parent[a as usize] != a {
        let p = parent[a as usize];
        parent[a as usize] = parent[p as usize];
        a = p;
    }
    a
}

fn neighbours4(i: usize, w: usize, h: usize) -> impl Iterator<Item = usize> {
    let (x, y) = (i % w, i / w);
    [
        (x > 0).then(|| i - 1),
        (x + 1 < w).then(|| i + 1),
        (y > 0).then(|| i - w),
        (y + 1 < h).then(|| i + w),
    ]
    .into_iter()
    .flatten()
}

/// Segments the interior of `grid` into rooms (paper §III-B: "disjoint room regions using the
/// projected structural layout and an Euclidean Distance Field").
///
/// Cells are flooded in decreasing distance (ties: lower index first). A cell with no flooded
/// neighbour starts a basin at its distance (its peak); a cell touching several basins is a
/// saddle at its distance `s`, where a basin merges into the one with the highest peak when
/// `s ≥ merge_ratio · its peak` (an L-shaped room's arms meet at a saddle about as wide as the
/// narrower arm) or its peak is below `min_seed_distance_m` (a tiny seed); otherwise the
/// basins stay apart and the saddle is a doorway. Regions under `min_room_area_m2` then join
/// the neighbour they share the longest boundary with (ties: lower id), or are dropped.
///
/// # Arguments
/// - `grid`: the occupancy grid.
/// - `cfg`: thresholds.
///
/// # Returns
/// The interior, its distance field and a room per interior cell.
///
/// # Complexity
/// O(cells log cells) (the sort), near-linear union–find otherwise.
pub fn segment_rooms(grid: &OccupancyGrid, cfg: &RoomConfig) -> RoomSegmentation {
    let (w, h) = (grid.spec.width, grid.spec.height);
    let r = grid.spec.resolution_m;
    let n = w * h;
    let interior = interior_mask(grid, cfg.unknown_fill_m);
    let obstacle: Vec<bool> = interior.iter().map(|&i| !i).collect();
    let distance_m: Vec<f32> = squared_edt(&obstacle, w, h)
        .into_iter()
        .map(|d| {
            if d.is_finite() {
                (d.sqrt() * r) as f32
            } else {
                f32::INFINITY
            }
        })
        .collect();
    let mut order: Vec<u32> = (0..n as u32).filter(|&i| interior[i as usize]).collect();
    order.sort_by(|&a, &b| {
        distance_m[b as usize]
            .total_cmp(&distance_m[a as usize])
            .then(a.cmp(&b))
    });
    const NONE: u32 = u32::MAX;
    let mut label = vec![NONE; n];
    let mut parent: Vec<u32> = Vec::new();
    let mut peak: Vec<f32> = Vec::new();
    let min_seed = cfg.min_seed_distance_m as f32;
    let ratio = cfg.merge_ratio as f32;
    let mut roots: Vec<u32> = Vec::with_capacity(4);
    for &c in &order {
        let c = c as usize;
        let d = distance_m[c];
        roots.clear();
        for nb in neighbours4(c, w, h) {
            if label[nb] != NONE {
                let root = find(&mut parent, label[nb]);
                if !roots.contains(&root) {
                    roots.push(root);
                }
            }
        }
        if roots.is_empty() {
            let id = parent.len() as u32;
            parent.push(id);
            peak.push(d);
            label[c] = id;
            continue;
        }
        // The basin with the highest peak (ties: lower id) absorbs or borders the others.
        let best = *roots
            .iter()
            .max_by(|&&a, &&b| {
                peak[a as usize]
                    .total_cmp(&peak[b as usize])
                    .then(b.cmp(&a))
            })
            .unwrap_or(&roots[0]);
        for &other in roots.iter().filter(|&&o| o != best) {
            let low = peak[other as usize].min(peak[best as usize]);
            if low < min_seed || d >= ratio * low {
                parent[other as usize] = best;
            }
        }
        label[c] = best;
    }
    let mut region: Vec<u32> = (0..n)
        .map(|i| {
            if label[i] == NONE {
                NONE
            } else {
                find(&mut parent, label[i])
            }
        })
        .collect();
    merge_small_regions(&mut region, w, h, cfg.min_room_area_m2 / (r * r));
    merge_without_narrowing(&mut region, &distance_m, w, h, r, cfg);
    // Dense ids in order of first cell.
    let mut dense = std::collections::BTreeMap::new();
    let mut room_of_cell = vec![None; n];
    for i in 0..n {
        if region[i] != NONE {
            let next = dense.len() as u32;
            let id = *dense.entry(region[i]).or_insert(next);
            room_of_cell[i] = Some(RoomId(id));
        }
    }
    RoomSegmentation {
        interior,
        distance_m,
        room_of_cell,
        rooms: dense.len(),
    }
}

/// Joins regions with fewer than `min_cells` cells to the neighbour with the longest shared
/// boundary (ties: lower label), smallest first (ties: lower label); isolated small regions
/// are dropped (set to `u32::MAX`).
///
/// # Complexity
/// O(cells + regions · neighbours · log regions).
fn merge_small_regions(region: &mut [u32], w: usize, h: usize, min_cells: f64) {
    use std::collections::{BTreeMap, BTreeSet};
    const NONE: u32 = u32::MAX;
    let mut area: BTreeMap<u32, usize> = BTreeMap::new();
    let mut shared: BTreeMap<u32, BTreeMap<u32, usize>> = BTreeMap::new();
    for i in 0..region.len() {
        let a = region[i];
        if a == NONE {
            continue;
        }
        *area.entry(a).or_default() += 1;
        let (x, y) = (i % w, i / w);
        for j in [(x + 1 < w).then(|| i + 1), (y + 1 < h).then(|| i + w)]
            .into_iter()
            .flatten()
        {
            let b = region[j];
            if b != NONE && b != a {
                *shared.entry(a).or_default().entry(b).or_default() += 1;
                *shared.entry(b).or_default().entry(a).or_default() += 1;
            }
        }
    }
    // Where each label went (NONE = dropped); followed to the end at relabelling.
    let mut into_of: BTreeMap<u32, u32> = BTreeMap::new();
    let mut small: BTreeSet<(usize, u32)> = area
        .iter()
        .filter(|&(_, &n)| (n as f64) < min_cells)
        .map(|(&k, &n)| (n, k))
        .collect();
    while let Some((n, k)) = small.pop_first() {
        let nbrs = shared.remove(&k).unwrap_or_default();
        let into = nbrs
            .iter()
            .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0)))
            .map_or(NONE, |(&j, _)| j);
        area.remove(&k);
        into_of.insert(k, into);
        for (&j, &count) in &nbrs {
            if let Some(m) = shared.get_mut(&j) {
                m.remove(&k);
                if into != NONE && j != into {
                    *m.entry(into).or_default() += count;
                }
            }
            if into != NONE && j != into {
                *shared.entry(into).or_default().entry(j).or_default() += count;
            }
        }
        if into != NONE {
            let old = area[&into];
            let new = old + n;
            area.insert(into, new);
            if small.remove(&(old, into)) && (new as f64) < min_cells {
                small.insert((new, into));
            }
        }
    }
    if into_of.is_empty() {
        return;
    }
    for r in region.iter_mut() {
        while *r != NONE {
            match into_of.get(r) {
                Some(&next) => *r = next,
                None => break,
            }
        }
    }
}

/// One connected piece of the shared boundary of two regions.
#[derive(Clone, Copy, Debug)]
struct BoundaryPiece {
    /// The regions, lower label first.
    pair: (u32, u32),
    /// The largest distance on the piece (m): the saddle.
    saddle_m: f32,
    /// The two cells (one per side) where the distance is largest.
    at: (usize, usize),
    /// Boundary cells of the piece (both sides).
    cells: usize,
}

/// The shared-boundary pieces of the regions in `region` (`u32::MAX` = none): per region pair,
/// boundary cells within [`PIECE_GAP`] cells of each other (Chebyshev) form one piece.
/// Sorted by pair, then by the piece's first cell (row-major).
///
/// # Complexity
/// O(cells + boundary cells · log cells).
fn boundary_pieces(region: &[u32], distance_m: &[f32], w: usize, h: usize) -> Vec<BoundaryPiece> {
    use std::collections::BTreeMap;
    const NONE: u32 = u32::MAX;
    let mut pairs: BTreeMap<(u32, u32), Vec<(usize, usize)>> = BTreeMap::new();
    for i in 0..w * h {
        let ra = region[i];
        if ra == NONE {
            continue;
        }
        let (x, y) = (i % w, i / w);
        for j in [(x + 1 < w).then(|| i + 1), (y + 1 < h).then(|| i + w)]
            .into_iter()
            .flatten()
        {
            let rb = region[j];
            if rb == NONE || ra == rb {
                continue;
            }
            pairs
                .entry((ra.min(rb), ra.max(rb)))
                .or_default()
                .push((i, j));
        }
    }
    let g = PIECE_GAP as i64;
    let mut out = Vec::new();
    for (pair, edges) in pairs {
        let mut parent: Vec<u32> = (0..edges.len() as u32).collect();
        let mut by_cell: BTreeMap<usize, u32> = BTreeMap::new();
        for (k, &(i, _)) in edges.iter().enumerate() {
            by_cell.entry(i).or_insert(k as u32);
        }
        for (k, &(i, _)) in edges.iter().enumerate() {
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            for dy in -g..=g {
                for dx in -g..=g {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                        continue;
                    }
                    if let Some(&m) = by_cell.get(&(ny as usize * w + nx as usize)) {
                        let (ra, rb) = (find(&mut parent, k as u32), find(&mut parent, m));
                        if ra != rb {
                            parent[ra.max(rb) as usize] = ra.min(rb);
                        }
                    }
                }
            }
        }
        // Keyed by the root (the piece's first edge, row-major): deterministic order.
        let mut pieces: BTreeMap<u32, BoundaryPiece> = BTreeMap::new();
        for (k, &(i, j)) in edges.iter().enumerate() {
            let root = find(&mut parent, k as u32);
            let d = distance_m[i].min(distance_m[j]);
            let p = pieces.entry(root).or_insert(BoundaryPiece {
                pair,
                saddle_m: f32::NEG_INFINITY,
                at: (i, j),
                cells: 0,
            });
            p.cells += 2;
            // Strictly greater: the first widest cell in row-major order wins ties.
            if d > p.saddle_m {
                p.saddle_m = d;
                p.at = (i, j);
            }
        }
        out.extend(pieces.into_values());
    }
    out
}

/// Boundary cells of one region pair closer than this (cells, Chebyshev) are one piece.
const PIECE_GAP: usize = 2;

/// Merges neighbouring regions whose widest shared boundary is no narrowing of the space
/// around it (design.md §4.2: a doorway is a narrow boundary between two rooms). For the
/// widest piece of each pair, saddle `s` at cell `c`: with `p_a`, `p_b` the largest distance
/// of each region within `max(narrowing_min_reach_m, narrowing_reach · s)` of `c`, the pair
/// merges when `s ≥ local_merge_ratio · min(p_a, p_b)` or `min(p_a, p_b) − s <
/// min_narrowing_depth_m`. A corridor is equally narrow all
/// along, so the bumps of its mapped walls, which seed basins of their own, are no
/// narrowing nearby; a door is, and an open-plan opening is compared with the rooms on
/// both sides (the reach grows with its width). Repeated until nothing merges (at most 16
/// rounds); all merges of a round at once, into the lower label.
///
/// # Complexity
/// O(rounds · (cells + pairs · reach²)).
fn merge_without_narrowing(
    region: &mut [u32],
    distance_m: &[f32],
    w: usize,
    h: usize,
    r: f64,
    cfg: &RoomConfig,
) {
    use std::collections::BTreeMap;
    const NONE: u32 = u32::MAX;
    for _ in 0..16 {
        let pieces = boundary_pieces(region, distance_m, w, h);
        let mut widest: BTreeMap<(u32, u32), BoundaryPiece> = BTreeMap::new();
        for p in pieces {
            let e = widest.entry(p.pair).or_insert(p);
            if p.saddle_m > e.saddle_m {
                *e = p;
            }
        }
        let mut parent: BTreeMap<u32, u32> = BTreeMap::new();
        let root = |parent: &mut BTreeMap<u32, u32>, mut a: u32| {
            while let Some(&p) = parent.get(&a) {
                if p == a {
                    break;
                }
                a = p;
            }
            a
        };
        let mut merged = false;
        for (&(a, b), p) in &widest {
            let s = f64::from(p.saddle_m);
            let reach_m = cfg.narrowing_min_reach_m.max(cfg.narrowing_reach * s);
            let reach = (reach_m / r).ceil() as i64;
            let (cx, cy) = ((p.at.0 % w) as i64, (p.at.0 / w) as i64);
            let (mut pa, mut pb) = (0.0f32, 0.0f32);
            for dy in -reach..=reach {
                for dx in -reach..=reach {
                    if dx * dx + dy * dy > reach * reach {
                        continue;
                    }
                    let (nx, ny) = (cx + dx, cy + dy);
                    if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                        continue;
                    }
                    let k = ny as usize * w + nx as usize;
                    if region[k] == a {
                        pa = pa.max(distance_m[k]);
                    } else if region[k] == b {
                        pb = pb.max(distance_m[k]);
                    }
                }
            }
            let low = f64::from(pa.min(pb));
            if s >= cfg.local_merge_ratio * low || low - s < cfg.min_narrowing_depth_m {
                let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
                if ra != rb {
                    parent.insert(ra.max(rb), ra.min(rb));
                    merged = true;
                }
            }
        }
        if !merged {
            return;
        }
        for l in region.iter_mut() {
            if *l != NONE {
                *l = root(&mut parent, *l);
            }
        }
    }
}

/// The doorways between the rooms of `seg` (design.md §4.2: rooms joined by a door edge, at
/// the centre of their shared boundary; open-plan openings count as doorways too).
///
/// The shared boundary of a room pair is split into its connected pieces (cells within
/// `PIECE_GAP` cells of each other): two rooms joined by two doors, or an open-plan area
/// joined to a corridor at both ends, get one doorway per passage.
///
/// # Arguments
/// - `grid`: the grid `seg` was computed on (for cell positions).
/// - `seg`: the rooms.
/// - `min_width_m`: narrower openings are no doorway ([`RoomConfig::min_door_width_m`]).
///
/// # Returns
/// Doorways sorted by room pair, then by the piece's first cell (row-major). The centre is
/// where the piece is widest — the saddle of the distance field, the middle of a door gap —
/// and the width twice the distance to the nearest wall there.
///
/// # Complexity
/// O(cells + boundary cells · log pairs).
pub fn find_doorways(
    grid: &OccupancyGrid,
    seg: &RoomSegmentation,
    min_width_m: f64,
) -> Vec<DoorwayCell> {
    let (w, h) = (grid.spec.width, grid.spec.height);
    let labels: Vec<u32> = seg
        .room_of_cell
        .iter()
        .map(|r| r.map_or(u32::MAX, |r| r.0))
        .collect();
    boundary_pieces(&labels, &seg.distance_m, w, h)
        .into_iter()
        .filter_map(|p| {
            let width_m = 2.0 * f64::from(p.saddle_m);
            if width_m < min_width_m {
                return None;
            }
            let (ci, cj) = (grid.spec.coords(p.at.0), grid.spec.coords(p.at.1));
            let (pi, pj) = (
                grid.spec.center_m(ci.0, ci.1),
                grid.spec.center_m(cj.0, cj.1),
            );
            Some(DoorwayCell {
                rooms: [RoomId(p.pair.0), RoomId(p.pair.1)],
                center_xy_m: [(pi[0] + pj[0]) / 2.0, (pi[1] + pj[1]) / 2.0],
                width_m,
                boundary_cells: p.cells,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene_graph::grid::GridSpec;

    /// A grid from ASCII art, top row first: `#` wall, `.` free, ` ` unknown; 0.1 m cells.
    pub(crate) fn grid_from_art(art: &[&str]) -> OccupancyGrid {
        let height = art.len();
        let width = art.iter().map(|r| r.len()).max().unwrap_or(0);
        let spec = GridSpec {
            origin_xy_m: [0.0, 0.0],
            resolution_m: 0.1,
            width,
            height,
        };
        let mut g = OccupancyGrid::unknown(spec);
        for (row, line) in art.iter().enumerate() {
            let iy = height - 1 - row;
            for (ix, ch) in line.chars().enumerate() {
                g.cells[spec.index(ix, iy)] = match ch {
                    '#' => Cell::Occupied,
                    '.' => Cell::Free,
                    _ => Cell::Unknown,
                };
            }
        }
        g
    }

    /// Rectangle rooms: walls around `[x0, x1) × [y0, y1)` cells of a `w × h` canvas.
    fn canvas(w: usize, h: usize) -> Vec<Vec<u8>> {
        vec![vec![b' '; w]; h]
    }

    fn rect(c: &mut [Vec<u8>], x0: usize, y0: usize, x1: usize, y1: usize) {
        for (y, row) in c.iter_mut().enumerate().take(y1 + 1).skip(y0) {
            for (x, v) in row.iter_mut().enumerate().take(x1 + 1).skip(x0) {
                *v = if x == x0 || x == x1 || y == y0 || y == y1 {
                    b'#'
                } else {
                    b'.'
                };
            }
        }
    }

    fn to_grid(c: &[Vec<u8>]) -> OccupancyGrid {
        let rows: Vec<String> = c
            .iter()
            .map(|r| String::from_utf8(r.clone()).unwrap())
            .collect();
        let refs: Vec<&str> = rows.iter().map(|s| s.as_str()).collect();
        grid_from_art(&refs)
    }

    #[test]
    fn two_rooms_and_a_door() {
        // Two 4 m × 3 m rooms sharing a wall at x = 4 m with a 0.9 m door in it.
        let mut c = canvas(86, 36);
        rect(&mut c, 2, 2, 42, 32);
        rect(&mut c, 42, 2, 82, 32);
        for row in c.iter_mut().take(22).skip(13) {
            row[42] = b'.';
        }
        let g = to_grid(&c);
        let seg = segment_rooms(&g, &RoomConfig::default());
        assert_eq!(seg.rooms, 2);
        let left = seg.room_of_cell[g.spec.index(20, 17)].unwrap();
        let right = seg.room_of_cell[g.spec.index(60, 17)].unwrap();
        assert_ne!(left, right);
        let doors = find_doorways(&g, &seg, 0.5);
        assert_eq!(doors.len(), 1, "{doors:?}");
        let d = &doors[0];
        assert!((d.center_xy_m[0] - 4.25).abs() < 0.2, "{d:?}");
        // Rows 13..22 from the top → y from 1.4 m to 2.3 m; centre ≈ 1.85 m.
        assert!((d.center_xy_m[1] - 1.85).abs() < 0.2, "{d:?}");
        assert!((d.width_m - 0.9).abs() < 0.25, "{d:?}");
    }

    #[test]
    fn l_shaped_room_stays_one_room() {
        // An L: a 6 m × 2 m arm and a 2 m × 4 m arm.
        let mut c = canvas(70, 70);
        for (y, row) in c.iter_mut().enumerate().take(66).skip(4) {
            for (x, v) in row.iter_mut().enumerate().take(66).skip(4) {
                let inside_l = y >= 46 || x <= 25;
                if inside_l {
                    let border = x == 4
                        || x == 65
                        || y == 65
                        || (y == 4 && x <= 25)
                        || (x == 25 && y < 46)
                        || (y == 46 && x >= 25);
                    *v = if border { b'#' } else { b'.' };
                }
            }
        }
        let g = to_grid(&c);
        let seg = segment_rooms(&g, &RoomConfig::default());
        assert_eq!(seg.rooms, 1);
        assert!(find_doorways(&g, &seg, 0.5).is_empty());
    }

    /// Two rooms side by side, 5 m and 3.2 m wide, 4.5 m deep, sharing the wall at x = 5.2 m
    /// (cells 2..52 and 52..84) with an opening of `opening` cells centred on the wall.
    fn open_plan(opening: usize) -> OccupancyGrid {
        let mut c = canvas(88, 49);
        rect(&mut c, 2, 2, 52, 47);
        rect(&mut c, 52, 2, 84, 47);
        let lo = (2 + 47) / 2 - opening / 2;
        for row in c.iter_mut().skip(lo).take(opening) {
            row[52] = b'.';
        }
        to_grid(&c)
    }

    #[test]
    fn an_open_plan_opening_splits_two_rooms_with_one_doorway() {
        // A 2.5 m opening (design.md §4.2: 1.5–3 m, no door) between a 5 m and a 3.2 m room.
        let g = open_plan(25);
        let seg = segment_rooms(&g, &RoomConfig::default());
        assert_eq!(seg.rooms, 2);
        let left = seg.room_of_cell[g.spec.index(25, 24)];
        let right = seg.room_of_cell[g.spec.index(68, 24)];
        assert!(left.is_some() && right.is_some() && left != right);
        let doors = find_doorways(&g, &seg, 0.5);
        assert_eq!(doors.len(), 1, "{doors:?}");
        let d = &doors[0];
        assert!((d.center_xy_m[0] - 5.25).abs() < 0.3, "{d:?}");
        assert!((d.center_xy_m[1] - 2.45).abs() < 0.3, "{d:?}");
        assert!((d.width_m - 2.5).abs() < 0.3, "{d:?}");
        // The same rooms with the wall gone are one room.
        let g = open_plan(43);
        assert_eq!(segment_rooms(&g, &RoomConfig::default()).rooms, 1);
    }

    #[test]
    fn a_plain_rectangular_room_does_not_split() {
        for (x1, y1) in [(62, 42), (82, 32), (42, 42)] {
            let mut c = canvas(x1 + 3, y1 + 3);
            rect(&mut c, 2, 2, x1, y1);
            let g = to_grid(&c);
            let seg = segment_rooms(&g, &RoomConfig::default());
            assert_eq!(seg.rooms, 1, "{x1} × {y1}");
            assert!(find_doorways(&g, &seg, 0.5).is_empty());
        }
    }

    #[test]
    fn a_long_corridor_with_bumpy_walls_stays_one_room() {
        // 14 m × 1.4 m; the mapped walls stick out by one or two cells every 1.1 m, which
        // makes the corridor a chain of shallow basins.
        let mut c = canvas(146, 20);
        rect(&mut c, 2, 2, 142, 17);
        for k in 0..12 {
            let x = 8 + k * 11;
            let depth = 1 + k % 2;
            for d in 1..=depth {
                c[2 + d][x] = b'#';
                c[2 + d][x + 1] = b'#';
            }
            c[17 - 1][x + 5] = b'#';
        }
        let g = to_grid(&c);
        let seg = segment_rooms(&g, &RoomConfig::default());
        assert_eq!(seg.rooms, 1);
        assert!(find_doorways(&g, &seg, 0.5).is_empty());
    }

    #[test]
    fn segmentation_and_doorways_are_deterministic() {
        let g = open_plan(25);
        let cfg = RoomConfig::default();
        let (a, b) = (segment_rooms(&g, &cfg), segment_rooms(&g, &cfg));
        assert_eq!(a, b);
        assert_eq!(find_doorways(&g, &a, 0.5), find_doorways(&g, &b, 0.5));
    }

    #[test]
    fn two_doors_between_the_same_rooms_are_two_doorways() {
        // Two 4 m × 3 m rooms sharing a wall with two 0.9 m doors 2 m apart.
        let mut c = canvas(86, 36);
        rect(&mut c, 2, 2, 42, 32);
        rect(&mut c, 42, 2, 82, 32);
        for row in c.iter_mut().skip(6).take(9) {
            row[42] = b'.';
        }
        for row in c.iter_mut().skip(21).take(9) {
            row[42] = b'.';
        }
        let g = to_grid(&c);
        let seg = segment_rooms(&g, &RoomConfig::default());
        assert_eq!(seg.rooms, 2);
        let doors = find_doorways(&g, &seg, 0.5);
        assert_eq!(doors.len(), 2, "{doors:?}");
        assert_eq!(doors[0].rooms, doors[1].rooms);
        let mut ys: Vec<f64> = doors.iter().map(|d| d.center_xy_m[1]).collect();
        ys.sort_by(f64::total_cmp);
        // Rows 21..30 and 6..15 from the top (row 35 is y = 0): y ≈ 1.05 m and 2.55 m.
        assert!(
            (ys[0] - 1.05).abs() < 0.2 && (ys[1] - 2.55).abs() < 0.2,
            "{ys:?}"
        );
    }

    #[test]
    fn holes_under_furniture_are_filled_and_the_outside_is_not() {
        let mut c = canvas(50, 40);
        rect(&mut c, 5, 5, 45, 35);
        // A 1.6 m × 1 m unobserved patch (a bed) in the middle.
        for row in c.iter_mut().take(25).skip(15) {
            for v in row.iter_mut().take(33).skip(17) {
                *v = b' ';
            }
        }
        let g = to_grid(&c);
        let m = interior_mask(&g, 0.5);
        assert!(m[g.spec.index(25, 20)], "the hole is interior");
        assert!(!m[g.spec.index(1, 1)], "the outside is not");
        assert!(!m[g.spec.index(5, 20)], "a wall is not");
        // Without walls, free space grows by nothing into the outside.
        let g = grid_from_art(&["          ", "   ....   ", "   ....   ", "          "]);
        let m = interior_mask(&g, 0.2);
        assert_eq!(m.iter().filter(|&&b| b).count(), 8);
    }

    #[test]
    fn specks_are_dropped_or_joined() {
        let mut c = canvas(60, 40);
        rect(&mut c, 2, 2, 40, 30);
        // A 0.3 m × 0.3 m enclosed speck outside the room.
        rect(&mut c, 50, 10, 54, 14);
        let g = to_grid(&c);
        let seg = segment_rooms(&g, &RoomConfig::default());
        assert_eq!(seg.rooms, 1);
        assert_eq!(seg.room_of_cell[g.spec.index(52, 27)], None);
    }
}
