//! Outlier removal: the largest cluster of a grid DBSCAN (design.md §4.1: "largest DBSCAN-like
//! cluster, eps 0.1 m, min 10").
//!
//! Why cells rather than exact eps-balls: a segment has ~500 points and the mapper must clean
//! tens of thousands of segments per second (evaluation.md); an exact DBSCAN over surfaces sampled
//! at 2.5 cm costs tens of distance tests per point, the cell version a few table reads per
//! occupied cell (9 z-run sums for a density, 9 masks to extend a component), while separating
//! what outlier removal is for (flying pixels, and background bleed more than a few centimetres
//! behind the object) the same way.

use std::collections::HashMap;
use std::hash::BuildHasherDefault;

use super::voxel::{Aabb, KeyHasher, floor_i64, floor_small};

/// Dense cell tables up to this many cells (the cloud's cell box, padded by one cell); a larger
/// box (a cloud with far outliers) uses a hash map of cells.
const DENSE_CELLS: u64 = 1 << 20;

/// Points whose cell index exceeds this in any axis are never clustered.
const MAX_CELL: i64 = 1_000_000_000;

/// The 27 cell offsets in lexicographic `(dx, dy, dz)` order: index 13 is the cell itself, the
/// 13 after it are the "forward" half of the 26 neighbours (each adjacent pair once).
const OFFSETS: [[i32; 3]; 27] = {
    let mut v = [[0i32; 3]; 27];
    let mut i = 0;
    while i < 27 {
        v[i] = [
            (i / 9) as i32 - 1,
            ((i / 3) % 3) as i32 - 1,
            (i % 3) as i32 - 1,
        ];
        i += 1;
    }
    v
};
const SELF: usize = 13;

/// The cell side as a fraction of eps: `√π / 3`, so that a cell's 3 × 3 block covers as much of
/// a surface through it, `(3h)² = π·eps²`, as the eps-disc of DBSCAN does — a surface is dense at
/// the same sampling density.
pub(crate) const CELL_PER_EPS: f64 = 0.590_817_950_4;

/// Flag of a dense cell's number in the dense cell table.
const DENSE: u32 = 1 << 31;
/// The cell number under the flag (cells ≤ points < 2³¹, see [`ClusterScratch::largest_cluster`]).
const CELL: u32 = DENSE - 1;

/// What [`ClusterScratch::largest_cluster_in_box`] wrote.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Kept {
    /// The largest cluster holds every point (nothing written).
    All,
    /// The indices of the largest cluster's points (none: no dense cell).
    Listed,
}

/// Reusable buffers of [`ClusterScratch::largest_cluster`] (the dense cell table is kept all
/// zero between calls, so a call touches only the cells it uses).
#[derive(Clone, Debug, Default)]
pub(crate) struct ClusterScratch {
    /// Per point: its cell number (1-based), 0 when the point is never clustered.
    point_cell: Vec<u32>,
    /// Per point: cell indices (valid where `point_cell` is not 0).
    point_xyz: Vec<[i32; 3]>,
    /// Per cell (index 0 is a dummy empty cell): cell indices, dense-table index, point count.
    cell_xyz: Vec<[i32; 3]>,
    cell_lin: Vec<usize>,
    count: Vec<u32>,
    /// Per cell: the 27 cell numbers around it in [`OFFSETS`] order (0 = empty).
    around: Vec<u32>,
    dense: Vec<bool>,
    /// Per cell: after a pass, the root of each dense cell (the flood fill's seed, or the
    /// union-find's parents in the hash-map pass).
    root: Vec<u32>,
    /// `(border cell, root of an adjacent component)`, once per pair.
    border: Vec<(u32, u32)>,
    /// Table indices of the flood fill ([`ClusterScratch::dense_components`]).
    stack: Vec<usize>,
    size: Vec<u32>,
    keep: Vec<bool>,
    /// Dense tables over the padded cell box: point count, and cell number (| [`DENSE`]).
    table_count: Vec<u32>,
    table_cell: Vec<u32>,
    /// Per table entry, over its z-run (itself and its two z-neighbours): the points
    /// ([`ClusterScratch::dense_density`]), then the cells still to join a component
    /// ([`ClusterScratch::dense_components`]); all zero between calls.
    table_zrun: Vec<u32>,
    hashed: HashMap<(i32, i32, i32), u32, BuildHasherDefault<KeyHasher>>,
}

/// Indices (ascending) of the points of the largest cluster of a grid DBSCAN of `points`
/// (`eps_m`, `min_points`); empty when no cell is dense. See `ClusterScratch::largest_cluster`
/// for the definition.
///
/// Complexity: O(n + 27 c), c the occupied cells (≤ n).
pub fn largest_cluster(points: &[[f32; 3]], eps_m: f32, min_points: usize) -> Vec<usize> {
    let mut scratch = ClusterScratch::default();
    let mut out = Vec::new();
    scratch.largest_cluster(points, eps_m, min_points, &mut out);
    out.into_iter().map(|i| i as usize).collect()
}

impl ClusterScratch {
    /// Writes to `out` the indices (ascending) of the points of the largest cluster of a grid
    /// DBSCAN of `points`; `out` is left empty when no cell is dense.
    ///
    /// Definition — DBSCAN on cells of side `h = eps·√π/3 ≈ 0.59 eps` instead of balls of radius
    /// eps:
    /// - A point's cell is `floor(p / h)` per axis (in f64). A point with a NaN coordinate or a
    ///   cell index beyond ±10⁹ (coordinates beyond ±5.9·10⁸ eps) is never in a cluster. Two
    ///   cells are *adjacent* when their indices differ by at most 1 in every axis (a cell is
    ///   adjacent to itself).
    /// - The *density* of a cell is the number of points in the cells adjacent to it (its
    ///   3 × 3 × 3 block): a superset of the points within h of any of its points and a subset of
    ///   those within 2√3·h ≈ 2.05 eps. The block's footprint on a surface through it,
    ///   `(3h)² = π·eps²`, is the eps-disc's area, so a surface is dense at the sampling density
    ///   DBSCAN needs. A cell is *dense* (its points are core points) when its density is
    ///   ≥ `min_points`.
    /// - Adjacent dense cells are joined (connected components). Worst case, two directly joined
    ///   points are 2√3·h ≈ 2.05 eps apart (0.205 m at eps 0.1 m); a gap narrower than h between
    ///   points of two dense cells never separates them, one wider than 2√3·h always does.
    /// - A *cluster* is the points of one component's cells plus those of every non-dense cell
    ///   adjacent to one of them (border points; a border cell adjacent to two components belongs
    ///   to both clusters).
    /// - The largest cluster by point count is returned; ties go to the cluster whose
    ///   lowest-index point in a dense cell is smaller.
    ///
    /// How: cells are numbered in order of their first point, in a dense table over the cloud's
    /// cell box (a hash map when the box exceeds 2²⁰ cells). The table: densities from 9 z-run
    /// sums per cell, components by a flood fill seeded in cell order over z-run masks, borders
    /// from the 27 entries around each non-dense cell. The hash map: the 27 cell numbers around
    /// each cell, read once, serve all three (components by union-find over the forward half).
    /// Either way a component's root is its lowest cell number, i.e. the cell of its
    /// lowest-index point.
    ///
    /// Complexity: O(n + 27 c), c the occupied cells (≤ n); no allocation once the buffers have
    /// grown.
    pub(crate) fn largest_cluster(
        &mut self,
        points: &[[f32; 3]],
        eps_m: f32,
        min_points: usize,
        out: &mut Vec<u32>,
    ) {
        if self.largest_cluster_in_box(points, &Aabb::of(points), eps_m, min_points, out)
            == Kept::All
        {
            out.extend(0..points.len() as u32);
        }
    }

    /// [`ClusterScratch::largest_cluster`] given the box of `points`' non-NaN coordinates
    /// (per axis, [`Aabb::of`]; a caller that produced the points has it already), except
    /// that a cluster of every point is answered [`Kept::All`] with `out` left empty (a caller
    /// can then take the points as they are: about half of all segments).
    pub(crate) fn largest_cluster_in_box(
        &mut self,
        points: &[[f32; 3]],
        points_box: &Aabb,
        eps_m: f32,
        min_points: usize,
        out: &mut Vec<u32>,
    ) -> Kept {
        out.clear();
        if points.is_empty() || min_points > points.len() {
            return Kept::Listed;
        }
        let inv = 1.0 / (f64::from(eps_m) * CELL_PER_EPS);
        self.reset();
        let min_pts = u64::try_from(min_points).unwrap_or(u64::MAX);
        // The usual case in one pass over the points: the cell box from the points' box
        // (`floor(v · inv)` is monotone in v, so the corners' cells bound every point's), a
        // dense table over it, each point's cell found and counted as it is computed.
        // (The dense tables flag cell numbers in their top bit: a cloud of 2³¹ points or more
        // takes the general pass's hash map.)
        let table_ok = points.len() <= CELL as usize;
        if let Some((lo, dims)) = cell_box(points_box, inv).filter(|_| table_ok) {
            self.dense_fill(points, inv, lo, dims);
            self.dense_table_pass(dims, min_pts);
        } else if !self.general_pass(points, inv, min_pts) {
            return Kept::Listed;
        }
        let m = self.count.len();
        // Cluster sizes: dense cells, then border cells once per adjacent component.
        self.size.clear();
        self.size.resize(m, 0);
        for c in 1..m {
            if self.dense[c] {
                self.size[self.root[c] as usize] += self.count[c];
            }
        }
        for &(c, r) in &self.border {
            self.size[r as usize] += self.count[c as usize];
        }
        // Largest; ties → the lower root (the cluster with the lower-index first core point).
        let mut best: Option<(u32, u32)> = None; // (size, root)
        for c in 1..m {
            if self.dense[c]
                && self.root[c] == c as u32
                && best.is_none_or(|(s, _)| self.size[c] > s)
            {
                best = Some((self.size[c], c as u32));
            }
        }
        let Some((size, best)) = best else {
            return Kept::Listed;
        };
        // A cluster counts each of its points once (a border cell once per component).
        if size as usize == points.len() {
            return Kept::All;
        }
        self.keep.clear();
        self.keep
            .extend((0..m).map(|c| self.dense[c] && self.root[c] == best));
        for &(c, r) in &self.border {
            if r == best {
                self.keep[c as usize] = true;
            }
        }
        out.extend(
            self.point_cell
                .iter()
                .enumerate()
                .filter(|(_, c)| **c != 0 && self.keep[**c as usize])
                .map(|(i, _)| i as u32),
        );
        Kept::Listed
    }

    /// Empties the per-call buffers (index 0 of the per-cell ones is the dummy empty cell).
    fn reset(&mut self) {
        self.point_cell.clear();
        self.point_xyz.clear();
        self.cell_xyz.clear();
        self.cell_lin.clear();
        self.count.clear();
        self.cell_xyz.push([0; 3]);
        self.cell_lin.push(0);
        self.count.push(0);
        self.dense.clear();
        self.dense.push(false);
        self.root.clear();
        self.root.push(0);
        self.border.clear();
    }

    /// Any cloud (far or NaN coordinates, a cell box too large for a table): cells computed per
    /// point first, then a dense table or the hash map of cells. Returns false when no point
    /// can be clustered.
    fn general_pass(&mut self, points: &[[f32; 3]], inv: f64, min_pts: u64) -> bool {
        let mut lo = [i64::MAX; 3];
        let mut hi = [i64::MIN; 3];
        for p in points {
            let s = p.map(|v| f64::from(v) * inv);
            let c = s.map(floor_i64);
            // NaN floors to 0 in `floor_i64`: excluded explicitly, like an out-of-range point.
            if s.iter().all(|v| !v.is_nan()) && c.iter().all(|v| v.abs() < MAX_CELL) {
                for a in 0..3 {
                    lo[a] = lo[a].min(c[a]);
                    hi[a] = hi[a].max(c[a]);
                }
                self.point_cell.push(1);
                self.point_xyz.push(c.map(|v| v as i32));
            } else {
                self.point_cell.push(0);
                self.point_xyz.push([0; 3]);
            }
        }
        if lo[0] > hi[0] {
            return false;
        }
        // Padded by one cell on each side, so that the cells around any occupied cell are in it.
        let dims = [0, 1, 2].map(|a| (hi[a] - lo[a] + 3) as u64);
        let volume = dims[0].saturating_mul(dims[1]).saturating_mul(dims[2]);
        if volume <= DENSE_CELLS && points.len() <= CELL as usize {
            let (sx, sy) = self.table_strides(dims);
            let (tc, tl) = (&mut self.table_count, &mut self.table_cell);
            for (pc, xyz) in self.point_cell.iter_mut().zip(&self.point_xyz) {
                if *pc == 0 {
                    continue;
                }
                let l = (i64::from(xyz[0]) - lo[0] + 1) as usize * sx
                    + (i64::from(xyz[1]) - lo[1] + 1) as usize * sy
                    + (i64::from(xyz[2]) - lo[2] + 1) as usize;
                if tc[l] == 0 {
                    tl[l] = self.cell_lin.len() as u32;
                    self.cell_lin.push(l);
                }
                tc[l] += 1;
                *pc = tl[l];
            }
            self.dense_table_pass(dims, min_pts);
        } else {
            self.hashed_pass(min_pts);
        }
        true
    }

    /// Grows the dense tables to the padded cell box of `dims` cells per axis; its strides.
    fn table_strides(&mut self, dims: [u64; 3]) -> (usize, usize) {
        let volume = (dims[0] * dims[1] * dims[2]) as usize;
        if self.table_count.len() < volume {
            self.table_count.resize(volume, 0);
            self.table_cell.resize(volume, 0);
            self.table_zrun.resize(volume, 0);
        }
        ((dims[1] * dims[2]) as usize, dims[2] as usize)
    }

    /// The cells of `points` counted in the dense tables over the padded box from `lo − 1`
    /// ([`cell_box`]); a point with a NaN coordinate gets no cell.
    fn dense_fill(&mut self, points: &[[f32; 3]], inv: f64, lo: [i64; 3], dims: [u64; 3]) {
        let (sx, sy) = self.table_strides(dims);
        let (tc, tl): (&mut [u32], &mut [u32]) = (&mut self.table_count, &mut self.table_cell);
        // The entry of cell c is c · strides + off (`lo − 1` is entry 0).
        let (sxi, syi) = (sx as i64, sy as i64);
        let off = (1 - lo[0]) * sxi + (1 - lo[1]) * syi + (1 - lo[2]);
        // Written in place (0 where a point has no cell): no push per point.
        self.point_cell.resize(points.len(), 0);
        let cell_lin = &mut self.cell_lin;
        for (pc, p) in self.point_cell.iter_mut().zip(points) {
            let s = p.map(|v| f64::from(v) * inv);
            if s.iter().any(|v| v.is_nan()) {
                continue;
            }
            // Inside the box of `cell_box`, |v| < MAX_CELL + 1: in floor_small's range.
            let c = s.map(floor_small);
            let l = (c[0] * sxi + c[1] * syi + c[2] + off) as usize;
            if tc[l] == 0 {
                tl[l] = cell_lin.len() as u32;
                cell_lin.push(l);
            }
            tc[l] += 1;
            *pc = tl[l];
        }
    }

    /// Density, components and border cells through the dense tables filled over a padded cell
    /// box of `dims` cells per axis: the 3 × 3 × 3 block of a cell is 9 runs of 3 consecutive
    /// entries.
    fn dense_table_pass(&mut self, dims: [u64; 3], min_pts: u64) {
        let strides = ((dims[1] * dims[2]) as usize, dims[2] as usize);
        self.dense_density(strides, min_pts);
        self.dense_components(strides);
        self.dense_borders(strides);
        // Back to all zero for the next call.
        let (tc, tl) = (&mut self.table_count, &mut self.table_cell);
        for &l in &self.cell_lin[1..] {
            tc[l] = 0;
            tl[l] = 0;
        }
    }

    /// Per cell: its point count, its density (the points of its 3 × 3 × 3 block) and whether it
    /// is dense (flagged in the cell table too). The block is 9 z-runs of 3 entries: each
    /// occupied cell first adds its count to the z-run sums of itself and its two z-neighbours,
    /// so that a density is 9 reads, not 27 (the same integers).
    fn dense_density(&mut self, (sx, sy): (usize, usize), min_pts: u64) {
        let m = self.cell_lin.len();
        // Index 0 (the dummy cell) was pushed by `reset`.
        self.count.resize(m, 0);
        self.dense.resize(m, false);
        self.root.clear();
        self.root.extend(0..m as u32);
        let (tc, tl, tz): (&[u32], &mut [u32], &mut [u32]) = (
            &self.table_count,
            &mut self.table_cell,
            &mut self.table_zrun,
        );
        let cell_lin = &self.cell_lin[1..];
        for &l in cell_lin {
            let n = tc[l];
            let run: &mut [u32; 3] = (&mut tz[l - 1..l + 2]).try_into().expect("a run of 3");
            for v in run.iter_mut() {
                *v += n;
            }
        }
        let cells = cell_lin
            .iter()
            .zip(&mut self.count[1..])
            .zip(&mut self.dense[1..]);
        for ((&l, count), dense) in cells {
            // The z-runs of (x − 1, y − 1, z) … (x + 1, y + 1, z), plane by plane; u32: a block
            // holds at most every point (< 2³¹, see `CELL`).
            let mut plane = l - sx - sy;
            let mut density = 0u32;
            for _ in 0..3 {
                density += tz[plane] + tz[plane + sy] + tz[plane + 2 * sy];
                plane += sx;
            }
            *count = tc[l];
            *dense = u64::from(density) >= min_pts;
            if *dense {
                tl[l] |= DENSE;
            }
        }
        // Back to all zero for the next call.
        for &l in cell_lin {
            tz[l - 1..l + 2].fill(0);
        }
    }

    /// Components of dense cells by flood fill, seeded in cell order, so that each component's
    /// root is its lowest cell number (the cell of its lowest-index point). The fill reads
    /// z-runs, as the density does: bit `k` of `open[m]` says that the cell at entry `m − 1 + k`
    /// is dense and in no component yet, so a cell's 26 neighbours are 9 reads and only the
    /// cells still to join are looked at (each is joined, and its bits cleared, once). When the
    /// fill ends every bit is clear again: the table is all zero for the next call.
    fn dense_components(&mut self, (sx, sy): (usize, usize)) {
        // Plain slices: nothing below reloads a vector's pointer or length per table read.
        let tl: &[u32] = &self.table_cell;
        let open: &mut [u32] = &mut self.table_zrun;
        let root: &mut [u32] = &mut self.root;
        let (dense, cell_lin) = (&self.dense[..], &self.cell_lin[..]);
        let close = |open: &mut [u32], l: usize| {
            open[l - 1] &= !4;
            open[l] &= !2;
            open[l + 1] &= !1;
        };
        for (&l, &d) in cell_lin.iter().zip(dense).skip(1) {
            if d {
                open[l - 1] |= 4;
                open[l] |= 2;
                open[l + 1] |= 1;
            }
        }
        let stack = &mut self.stack;
        for (c, (&l, &d)) in cell_lin.iter().zip(dense).enumerate().skip(1) {
            if !d || open[l] & 2 == 0 {
                continue;
            }
            close(open, l);
            stack.clear();
            stack.push(l);
            while let Some(x) = stack.pop() {
                // The z-runs of (x − 1, y − 1, z) … (x + 1, y + 1, z), plane by plane (offsets
                // computed, not read from an array: fewer registers spilled).
                let mut plane = x - sx - sy;
                for _ in 0..3 {
                    for run in [plane, plane + sy, plane + 2 * sy] {
                        let mut bits = open[run];
                        while bits != 0 {
                            let y = run + bits.trailing_zeros() as usize - 1;
                            bits &= bits - 1;
                            close(open, y);
                            root[(tl[y] & CELL) as usize] = c as u32;
                            stack.push(y);
                        }
                    }
                    plane += sx;
                }
            }
        }
    }

    /// Border cells: non-dense cells next to dense ones, once per adjacent component.
    fn dense_borders(&mut self, (sx, sy): (usize, usize)) {
        let (tl, root): (&[u32], &[u32]) = (&self.table_cell, &self.root);
        let border = &mut self.border;
        for (c, (&l, &d)) in self.cell_lin.iter().zip(&self.dense).enumerate().skip(1) {
            if d {
                continue;
            }
            let first = border.len();
            // The block's 9 runs of 3 entries, plane by plane.
            let mut plane = l - sx - sy - 1;
            for _ in 0..3 {
                for start in [plane, plane + sy, plane + 2 * sy] {
                    let run: &[u32; 3] = tl[start..start + 3].try_into().expect("a run of 3");
                    for &v in run {
                        if v & DENSE != 0 {
                            let q = root[(v & CELL) as usize];
                            if !border[first..].iter().any(|&(_, b)| b == q) {
                                border.push((c as u32, q));
                            }
                        }
                    }
                }
                plane += sx;
            }
        }
    }

    /// The same as [`ClusterScratch::dense_table_pass`] with a hash map of cells (a cloud whose
    /// cell box is too large for a table).
    fn hashed_pass(&mut self, min_pts: u64) {
        self.hashed.clear();
        for (pc, xyz) in self.point_cell.iter_mut().zip(&self.point_xyz) {
            if *pc == 0 {
                continue;
            }
            let next = self.count.len() as u32;
            let c = *self.hashed.entry((xyz[0], xyz[1], xyz[2])).or_insert(next);
            if c == next {
                self.cell_xyz.push(*xyz);
                self.count.push(0);
            }
            self.count[c as usize] += 1;
            *pc = c;
        }
        let m = self.count.len();
        self.around.clear();
        for c in &self.cell_xyz[1..] {
            let hashed = &self.hashed;
            self.around.extend(OFFSETS.iter().map(|o| {
                hashed
                    .get(&(c[0] + o[0], c[1] + o[1], c[2] + o[2]))
                    .copied()
                    .unwrap_or(0)
            }));
        }
        self.hashed.clear();
        let around = |c: usize| (c - 1) * 27..c * 27;
        for c in 1..m {
            let density: u64 = self.around[around(c)]
                .iter()
                .map(|&d| u64::from(self.count[d as usize]))
                .sum();
            self.dense.push(density >= min_pts);
            self.root.push(c as u32);
        }
        for c in 1..m {
            if !self.dense[c] {
                continue;
            }
            let mut rc = find(&mut self.root, c as u32);
            for k in SELF + 1..27 {
                let d = self.around[(c - 1) * 27 + k];
                if d != 0 && self.dense[d as usize] {
                    rc = link(&mut self.root, rc, d);
                }
            }
        }
        for c in 1..m {
            if self.dense[c] {
                let r = find(&mut self.root, c as u32);
                self.root[c] = r;
            }
        }
        for c in 1..m {
            if self.dense[c] {
                continue;
            }
            let first = self.border.len();
            for k in around(c) {
                let d = self.around[k] as usize;
                if d != 0 && self.dense[d] {
                    let root = self.root[d];
                    if !self.border[first..].iter().any(|&(_, q)| q == root) {
                        self.border.push((c as u32, root));
                    }
                }
            }
        }
    }
}

/// The cell index range of `points` at `inv` cells per metre, padded by one cell on each side
/// (`lo − 1`'s index and the cells per axis), when it fits the dense table and every point with
/// no NaN coordinate has cell indices below [`MAX_CELL`]; `None` otherwise (or when no point
/// has three non-NaN coordinates).
fn cell_box(points_box: &Aabb, inv: f64) -> Option<([i64; 3], [u64; 3])> {
    let (bmin, bmax) = (points_box.min, points_box.max);
    let mut lo = [0i64; 3];
    let mut dims = [0u64; 3];
    for a in 0..3 {
        let (l, h) = (f64::from(bmin[a]) * inv, f64::from(bmax[a]) * inv);
        // Infinite (an empty axis or an infinite coordinate) or far: the general pass.
        if !(l.abs() < MAX_CELL as f64 && h.abs() < MAX_CELL as f64) {
            return None;
        }
        let (l, h) = (floor_i64(l), floor_i64(h));
        lo[a] = l;
        dims[a] = (h - l + 3) as u64;
    }
    let volume = dims[0].saturating_mul(dims[1]).saturating_mul(dims[2]);
    (volume <= DENSE_CELLS).then_some((lo, dims))
}

/// The root of `x` (path halving).
fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        parent[x as usize] = parent[parent[x as usize] as usize];
        x = parent[x as usize];
    }
    x
}

/// Joins the set of root `ra` with that of `b`; the lower root survives and is returned. A `b`
/// already pointing at `ra` needs no find.
fn link(parent: &mut [u32], ra: u32, b: u32) -> u32 {
    if parent[b as usize] == ra {
        return ra;
    }
    let rb = find(parent, b);
    let r = ra.min(rb);
    parent[ra.max(rb) as usize] = r;
    parent[b as usize] = r;
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The documented definition, point by point in O(n²) (no cell table, no union-find): the
    /// reference for the grid version.
    fn reference(points: &[[f32; 3]], eps: f32, min_points: usize) -> Vec<usize> {
        let n = points.len();
        let h = f64::from(eps) * CELL_PER_EPS;
        let cell: Vec<Option<[i64; 3]>> = points
            .iter()
            .map(|p| {
                // `floor(p / h)` computed as `floor(p · (1 / h))`, as the grid does.
                let s = p.map(|v| f64::from(v) * (1.0 / h));
                (s.iter().all(|v| !v.is_nan() && v.floor().abs() < 1e9))
                    .then(|| s.map(|v| v.floor() as i64))
            })
            .collect();
        let adjacent = |a: usize, b: usize| match (cell[a], cell[b]) {
            (Some(x), Some(y)) => (0..3).all(|k| (x[k] - y[k]).abs() <= 1),
            _ => false,
        };
        let core: Vec<bool> = (0..n)
            .map(|p| cell[p].is_some() && (0..n).filter(|&q| adjacent(p, q)).count() >= min_points)
            .collect();
        // Components of core points by flood fill; the label is the lowest member index.
        let mut label = vec![usize::MAX; n];
        for s in 0..n {
            if !core[s] || label[s] != usize::MAX {
                continue;
            }
            let mut stack = vec![s];
            label[s] = s;
            while let Some(p) = stack.pop() {
                for q in 0..n {
                    if core[q] && label[q] == usize::MAX && adjacent(p, q) {
                        label[q] = s;
                        stack.push(q);
                    }
                }
            }
        }
        let members = |l: usize| -> Vec<usize> {
            (0..n)
                .filter(|&p| {
                    if core[p] {
                        label[p] == l
                    } else {
                        cell[p].is_some()
                            && (0..n).any(|q| core[q] && label[q] == l && adjacent(p, q))
                    }
                })
                .collect()
        };
        let mut best: Option<Vec<usize>> = None;
        for l in (0..n).filter(|&l| core[l] && label[l] == l) {
            let m = members(l);
            if best.as_ref().is_none_or(|b| m.len() > b.len()) {
                best = Some(m);
            }
        }
        best.unwrap_or_default()
    }

    fn cloud() -> impl Strategy<Value = Vec<[f32; 3]>> {
        // Clumps and a sprinkle of noise in a 1 m box, on a 2.5 cm lattice at times (points on
        // cell boundaries), occasionally far away (the hashed table).
        let pt = prop_oneof![
            8 => [0.0f32..1.0, 0.0f32..1.0, 0.0f32..0.3],
            2 => (0i32..40, 0i32..40).prop_map(|(x, y)| [x as f32 * 0.025, y as f32 * 0.025, 0.5]),
            1 => [-1.0e3f32..1.0e3, -1.0e3f32..1.0e3, -1.0f32..1.0],
        ];
        proptest::collection::vec(pt, 0..400)
    }

    fn dense_cloud() -> impl Strategy<Value = Vec<[f32; 3]>> {
        // Dense clumps, thin strips whose cells link only diagonally or through one cell, and
        // scattered noise (border cells next to two components).
        let pt = prop_oneof![
            6 => [0.0f32..0.12, 0.0f32..0.12, 0.0f32..0.12],
            3 => (0i32..60, 0i32..2).prop_map(|(x, y)| [0.3 + x as f32 * 0.045, y as f32 * 0.07, 0.0]),
            1 => [-0.5f32..3.0, -0.5f32..0.5, -0.5f32..0.5],
        ];
        proptest::collection::vec(pt, 0..300)
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 300, failure_persistence: None, ..ProptestConfig::default() })]
        #[test]
        fn grid_dbscan_equals_the_reference(pts in cloud(), min_points in 1usize..14, eps in prop_oneof![Just(0.1f32), 0.03f32..0.3]) {
            prop_assert_eq!(largest_cluster(&pts, eps, min_points), reference(&pts, eps, min_points));
        }

        #[test]
        fn grid_dbscan_equals_the_reference_on_dense_clouds(pts in dense_cloud(), min_points in 1usize..30) {
            prop_assert_eq!(largest_cluster(&pts, 0.1, min_points), reference(&pts, 0.1, min_points));
        }

        #[test]
        fn scratch_reuse_changes_nothing(a in dense_cloud(), b in cloud(), min_points in 1usize..20) {
            // One scratch through clouds of different extents (dense and hashed tables).
            let mut s = ClusterScratch::default();
            let mut out = Vec::new();
            for pts in [&a, &b, &a, &b] {
                s.largest_cluster(pts, 0.1, min_points, &mut out);
                let got: Vec<usize> = out.iter().map(|&i| i as usize).collect();
                prop_assert_eq!(got, reference(pts, 0.1, min_points));
            }
        }
    }

    #[test]
    fn huge_coordinates_are_never_clustered() {
        let mut pts = vec![[1.0e12f32, 0.0, 0.0]; 10];
        pts.extend(vec![[f32::NAN, 0.0, 0.0]; 10]);
        pts.extend(plane([0.0, 0.0, 0.0], 4, 0.02));
        assert_eq!(largest_cluster(&pts, 0.1, 10), (20..36).collect::<Vec<_>>());
    }

    fn plane(origin: [f32; 3], n: usize, step: f32) -> Vec<[f32; 3]> {
        let mut v = Vec::new();
        for i in 0..n {
            for j in 0..n {
                v.push([
                    origin[0] + i as f32 * step,
                    origin[1] + j as f32 * step,
                    origin[2],
                ]);
            }
        }
        v
    }

    #[test]
    fn drops_a_far_cluster_and_isolated_points() {
        let mut pts = plane([0.0, 0.0, 1.0], 12, 0.025); // 144 points, the object
        let far = plane([2.0, 2.0, 3.0], 5, 0.025); // 25 points, background bleed
        pts.extend(&far);
        pts.push([0.5, -1.0, 1.0]); // a flying pixel
        let kept = largest_cluster(&pts, 0.1, 10);
        assert_eq!(kept, (0..144).collect::<Vec<_>>());
    }

    #[test]
    fn bleed_behind_the_object_is_dropped_beyond_sqrt3_eps() {
        // The object at z = 1.0; a patch of background 0.25 m behind it (> 2√3·h): dropped.
        let mut pts = plane([0.0, 0.0, 1.0], 12, 0.025);
        pts.extend(plane([0.0, 0.0, 1.25], 3, 0.025));
        assert_eq!(largest_cluster(&pts, 0.1, 10), (0..144).collect::<Vec<_>>());
        // 4 cm behind (< h ≈ 5.9 cm): part of the object.
        let mut near = plane([0.0, 0.0, 1.0], 12, 0.025);
        near.extend(plane([0.0, 0.0, 1.04], 3, 0.025));
        assert_eq!(largest_cluster(&near, 0.1, 10).len(), 153);
    }

    #[test]
    fn clusters_link_through_chains_of_core_points() {
        // A 2 m long strip 3 points wide: one cluster although its ends are far apart.
        let mut pts = Vec::new();
        for i in 0..80 {
            for j in 0..3 {
                pts.push([i as f32 * 0.025, j as f32 * 0.025, 0.0]);
            }
        }
        assert_eq!(largest_cluster(&pts, 0.1, 10).len(), 240);
    }

    #[test]
    fn border_points_belong_to_both_clusters_but_do_not_link_them() {
        // Along x, cells of h: A = 9 points in cell −2 and 1 in cell −1; one point in cell 0
        // (density 3: a border cell of both sides); B = 1 point in cell 1 and 12 in cell 2. Cells
        // −1 and 1 are dense but not adjacent: A and B stay two clusters, cell 0 is in both.
        let h = (0.1 * CELL_PER_EPS) as f32;
        let at = |cell: i32, n: usize| -> Vec<[f32; 3]> {
            (0..n)
                .map(|i| {
                    [
                        h * (cell as f32 + 0.2) + 0.0005 * i as f32,
                        0.3 * h,
                        0.3 * h,
                    ]
                })
                .collect()
        };
        let build = |a: usize| {
            let mut v = at(-2, a);
            v.extend(at(-1, 1));
            v.extend(at(0, 1));
            v.extend(at(1, 1));
            v.extend(at(2, 12));
            v
        };
        // |A| = 10 + 1, |B| = 13 + 1: B with the border point.
        let b_wins = build(9);
        assert_eq!(
            largest_cluster(&b_wins, 0.1, 10),
            (10..24).collect::<Vec<_>>()
        );
        // |A| = 16 + 1 > 14: A with the same border point.
        let a_wins = build(15);
        assert_eq!(
            largest_cluster(&a_wins, 0.1, 10),
            (0..=16).collect::<Vec<_>>()
        );
    }

    #[test]
    fn too_sparse_is_all_noise() {
        let pts: Vec<[f32; 3]> = (0..20).map(|i| [i as f32 * 0.3, 0.0, 0.0]).collect();
        assert!(largest_cluster(&pts, 0.1, 10).is_empty());
    }
}
