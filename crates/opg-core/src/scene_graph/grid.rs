//! The 2D occupancy grid and its exact Euclidean distance field (design.md §4.2, paper §III-B):
//! the base layer that rooms, doorways (scene graph) and collision checks (path graph, §III-C)
//! are computed on.
//!
//! Frames and units: the grid lies in the world xy-plane (m); cell `(ix, iy)` covers
//! `[origin_x + ix·r, origin_x + (ix+1)·r) × [origin_y + iy·r, origin_y + (iy+1)·r)` for the
//! resolution `r`; cells are stored row-major, `index = iy · width + ix`.

use serde::{Deserialize, Serialize};

/// What is known about one cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum Cell {
    /// Never observed.
    Unknown = 0,
    /// Observed floor or driven over.
    Free = 1,
    /// A structure point (wall) in the height band.
    Occupied = 2,
}

/// Where a grid lies in the world and how large it is.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GridSpec {
    /// World xy of the minimum corner of cell (0, 0) (m).
    pub origin_xy_m: [f64; 2],
    /// Cell edge (m).
    pub resolution_m: f64,
    /// Cells along x.
    pub width: usize,
    /// Cells along y.
    pub height: usize,
}

impl GridSpec {
    /// Number of cells.
    pub fn len(&self) -> usize {
        self.width * self.height
    }

    /// Whether the grid has no cells.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The cell holding world point `(x, y)`, if inside the grid.
    pub fn cell_of(&self, x_m: f64, y_m: f64) -> Option<(usize, usize)> {
        let fx = ((x_m - self.origin_xy_m[0]) / self.resolution_m).floor();
        let fy = ((y_m - self.origin_xy_m[1]) / self.resolution_m).floor();
        if fx.is_finite()
            && fy.is_finite()
            && fx >= 0.0
            && fy >= 0.0
            && fx < self.width as f64
            && fy < self.height as f64
        {
            Some((fx as usize, fy as usize))
        } else {
            None
        }
    }

    /// World xy of the centre of cell `(ix, iy)` (m).
    pub fn center_m(&self, ix: usize, iy: usize) -> [f64; 2] {
        [
            self.origin_xy_m[0] + (ix as f64 + 0.5) * self.resolution_m,
            self.origin_xy_m[1] + (iy as f64 + 0.5) * self.resolution_m,
        ]
    }

    /// Row-major index of cell `(ix, iy)`.
    pub fn index(&self, ix: usize, iy: usize) -> usize {
        iy * self.width + ix
    }

    /// The cell of a row-major index.
    pub fn coords(&self, index: usize) -> (usize, usize) {
        (index % self.width, index / self.width)
    }
}

/// A 2D occupancy grid (world xy-plane).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OccupancyGrid {
    /// Placement and size.
    pub spec: GridSpec,
    /// Row-major cells, `spec.len()` of them.
    pub cells: Vec<Cell>,
}

impl OccupancyGrid {
    /// A grid of `spec` with every cell `Unknown`.
    pub fn unknown(spec: GridSpec) -> OccupancyGrid {
        OccupancyGrid {
            cells: vec![Cell::Unknown; spec.len()],
            spec,
        }
    }

    /// The cell at `(ix, iy)`.
    pub fn get(&self, ix: usize, iy: usize) -> Cell {
        self.cells[self.spec.index(ix, iy)]
    }

    /// The cell holding world point `(x, y)`; `Unknown` outside the grid.
    pub fn at_m(&self, x_m: f64, y_m: f64) -> Cell {
        self.spec
            .cell_of(x_m, y_m)
            .map_or(Cell::Unknown, |(ix, iy)| self.get(ix, iy))
    }

    /// How many cells are `c`.
    pub fn count(&self, c: Cell) -> usize {
        self.cells.iter().filter(|&&x| x == c).count()
    }
}

/// The Euclidean distance from every cell centre to the nearest obstacle cell centre (m).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DistanceField {
    /// Placement and size (that of the grid it was computed on).
    pub spec: GridSpec,
    /// Row-major distances (m); `f32::INFINITY` where the grid has no obstacle at all.
    pub distance_m: Vec<f32>,
}

impl DistanceField {
    /// Distance at cell `(ix, iy)` (m).
    pub fn get(&self, ix: usize, iy: usize) -> f32 {
        self.distance_m[self.spec.index(ix, iy)]
    }

    /// Distance at the cell holding world point `(x, y)` (m); 0 outside the grid (outside is
    /// treated as an obstacle, so nothing plans through it).
    pub fn at_m(&self, x_m: f64, y_m: f64) -> f32 {
        self.spec
            .cell_of(x_m, y_m)
            .map_or(0.0, |(ix, iy)| self.get(ix, iy))
    }

    /// Computes the field of `grid`, where a cell is an obstacle when `obstacle(cell)` holds
    /// (e.g. `|c| c != Cell::Free` for a conservative planner, `|c| c == Cell::Occupied` for
    /// room segmentation).
    ///
    /// # Complexity
    /// O(cells) time (two passes of [`squared_edt_1d`]), O(cells) memory.
    pub fn compute(grid: &OccupancyGrid, obstacle: impl Fn(Cell) -> bool) -> DistanceField {
        let mask: Vec<bool> = grid.cells.iter().map(|&c| obstacle(c)).collect();
        let sq = squared_edt(&mask, grid.spec.width, grid.spec.height);
        let r = grid.spec.resolution_m;
        DistanceField {
            spec: grid.spec,
            distance_m: sq
                .into_iter()
                .map(|d| {
                    if d.is_finite() {
                        (d.sqrt() * r) as f32
                    } else {
                        f32::INFINITY
                    }
                })
                .collect(),
        }
    }
}

/// The exact squared Euclidean distance transform of a row-major `width × height` mask, in
/// cells²: for every cell, the squared distance to the nearest `true` cell (`f64::INFINITY` if
/// there is none).
///
/// Felzenszwalb & Huttenlocher, "Distance Transforms of Sampled Functions" (2012): the 2D
/// transform is the 1D transform of the columns followed by that of the rows.
///
/// # Complexity
/// O(width · height) time and O(width · height) memory.
///
/// # Example
/// ```
/// use opg_core::scene_graph::grid::squared_edt;
/// let mask = [false, false, true, false];
/// assert_eq!(squared_edt(&mask, 4, 1), vec![4.0, 1.0, 0.0, 1.0]);
/// ```
pub fn squared_edt(mask: &[bool], width: usize, height: usize) -> Vec<f64> {
    assert_eq!(mask.len(), width * height, "mask must be width × height");
    let mut d: Vec<f64> = mask
        .iter()
        .map(|&m| if m { 0.0 } else { f64::INFINITY })
        .collect();
    let n = width.max(height);
    let mut f = vec![0.0; n];
    let mut out = vec![0.0; n];
    let mut v = vec![0usize; n];
    let mut z = vec![0.0; n + 1];
    for x in 0..width {
        for y in 0..height {
            f[y] = d[y * width + x];
        }
        squared_edt_1d(&f[..height], &mut out[..height], &mut v, &mut z);
        for y in 0..height {
            d[y * width + x] = out[y];
        }
    }
    for y in 0..height {
        let row = &mut d[y * width..(y + 1) * width];
        f[..width].copy_from_slice(row);
        squared_edt_1d(&f[..width], &mut out[..width], &mut v, &mut z);
        row.copy_from_slice(&out[..width]);
    }
    d
}

/// The 1D squared distance transform `out[q] = min_p (q − p)² + f[p]` by the lower envelope of
/// parabolas (Felzenszwalb & Huttenlocher, algorithm DT(f)). `f` may hold `INFINITY` (no
/// obstacle); `v` and `z` are scratch of at least `f.len()` and `f.len() + 1`.
///
/// # Complexity
/// O(f.len()).
pub fn squared_edt_1d(f: &[f64], out: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    // Parabolas rooted at infinite values do not exist; skip them.
    let mut k: usize = 0;
    let mut any = false;
    for q in 0..n {
        if !f[q].is_finite() {
            continue;
        }
        if !any {
            v[0] = q;
            z[0] = f64::NEG_INFINITY;
            z[1] = f64::INFINITY;
            any = true;
            continue;
        }
        loop {
            let p = v[k];
            let s = ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q - p) as f64);
            // z[0] = −∞, so this pops at most down to k = 0.
            if s <= z[k] {
                k -= 1;
                continue;
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f64::INFINITY;
            break;
        }
    }
    if !any {
        out.iter_mut().for_each(|o| *o = f64::INFINITY);
        return;
    }
    let mut k = 0;
    for (q, o) in out.iter_mut().enumerate().take(n) {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        let dq = q as f64 - p as f64;
        *o = dq * dq + f[p];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn brute(mask: &[bool], w: usize, h: usize) -> Vec<f64> {
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as i64, (i / w) as i64);
                (0..w * h)
                    .filter(|&j| mask[j])
                    .map(|j| {
                        let (a, b) = ((j % w) as i64, (j / w) as i64);
                        ((x - a).pow(2) + (y - b).pow(2)) as f64
                    })
                    .fold(f64::INFINITY, f64::min)
            })
            .collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]
        #[test]
        fn edt_equals_brute_force_on_random_grids(
            w in 1usize..24,
            h in 1usize..24,
            density in 0.0f64..0.5,
            seed in any::<u64>(),
        ) {
            use rand::{RngExt, SeedableRng};
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let mask: Vec<bool> = (0..w * h).map(|_| rng.random_bool(density)).collect();
            prop_assert_eq!(squared_edt(&mask, w, h), brute(&mask, w, h));
        }
    }

    #[test]
    fn no_obstacle_is_infinite_and_one_is_exact() {
        assert!(
            squared_edt(&[false; 6], 3, 2)
                .iter()
                .all(|d| d.is_infinite())
        );
        let mut mask = vec![false; 25];
        mask[12] = true;
        let d = squared_edt(&mask, 5, 5);
        assert_eq!(d[0], 8.0);
        assert_eq!(d[4], 8.0);
        assert_eq!(d[7], 1.0);
    }

    #[test]
    fn field_in_metres_and_lookup_outside_is_an_obstacle() {
        let spec = GridSpec {
            origin_xy_m: [-1.0, 2.0],
            resolution_m: 0.5,
            width: 4,
            height: 3,
        };
        let mut g = OccupancyGrid::unknown(spec);
        g.cells.iter_mut().for_each(|c| *c = Cell::Free);
        let i = spec.index(0, 0);
        g.cells[i] = Cell::Occupied;
        let f = DistanceField::compute(&g, |c| c == Cell::Occupied);
        assert_eq!(f.get(3, 0), 1.5);
        assert!((f.get(3, 2) - (1.5f32.powi(2) + 1.0).sqrt()).abs() < 1e-6);
        assert_eq!(spec.cell_of(-0.9, 2.1), Some((0, 0)));
        assert_eq!(spec.cell_of(1.0, 2.1), None);
        assert_eq!(f.at_m(5.0, 5.0), 0.0);
        assert_eq!(spec.center_m(1, 2), [-0.25, 3.25]);
    }
}
