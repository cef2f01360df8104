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
    /// Cells of the shared boundary (both sides).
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

/// The doorways between the rooms of `seg` (design.md §4.2: one per room pair, at the centre
/// of their shared boundary).
///
/// # Arguments
/// - `grid`: the grid `seg` was computed on (for cell positions).
/// - `seg`: the rooms.
/// - `min_width_m`: narrower openings are no doorway ([`RoomConfig::min_door_width_m`]).
///
/// # Returns
/// Doorways sorted by room pair. The centre is where the shared boundary is widest — the
/// saddle of the distance field, the middle of a door gap — and the width twice the distance
/// to the nearest wall there.
///
/// # Complexity
/// O(cells + pairs log pairs).
pub fn find_doorways(
    grid: &OccupancyGrid,
    seg: &RoomSegmentation,
    min_width_m: f64,
) -> Vec<DoorwayCell> {
    use std::collections::BTreeMap;
    let (w, h) = (grid.spec.width, grid.spec.height);
    /// The widest boundary place of a room pair: (distance, cell a, cell b).
    type Widest = (f32, usize, usize);
    // Per pair: the widest place, boundary cell count.
    let mut pairs: BTreeMap<(u32, u32), (Widest, usize)> = BTreeMap::new();
    for i in 0..w * h {
        let Some(ra) = seg.room_of_cell[i] else {
            continue;
        };
        let (x, y) = (i % w, i / w);
        for j in [(x + 1 < w).then(|| i + 1), (y + 1 < h).then(|| i + w)]
            .into_iter()
            .flatten()
        {
            let Some(rb) = seg.room_of_cell[j] else {
                continue;
            };
            if ra == rb {
                continue;
            }
            let key = (ra.0.min(rb.0), ra.0.max(rb.0));
            let d = seg.distance_m[i].min(seg.distance_m[j]);
            let e = pairs.entry(key).or_insert(((f32::NEG_INFINITY, i, j), 0));
            e.1 += 2;
            // Strictly greater: the first widest cell in row-major order wins ties.
            if d > e.0.0 {
                e.0 = (d, i, j);
            }
        }
    }
    pairs
        .into_iter()
        .filter_map(|((a, b), ((d, i, j), count))| {
            let width_m = 2.0 * f64::from(d);
            if width_m < min_width_m {
                return None;
            }
            let (ci, cj) = (grid.spec.coords(i), grid.spec.coords(j));
            let (pi, pj) = (
                grid.spec.center_m(ci.0, ci.1),
                grid.spec.center_m(cj.0, cj.1),
            );
            Some(DoorwayCell {
                rooms: [RoomId(a), RoomId(b)],
                center_xy_m: [(pi[0] + pj[0]) / 2.0, (pi[1] + pj[1]) / 2.0],
                width_m,
                boundary_cells: count,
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
