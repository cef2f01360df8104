//! The exact raster of a segment on a grid: every cell the segment passes through.
//!
//! Why a grid raster and not a geometric collision test (parry): the free space is a grid, and
//! the distance field already encodes the clearance of every cell, so checking a segment with
//! the robot's radius is one lookup per cell it crosses — no obstacle geometry to build, and the
//! test agrees exactly with the grid the planner and the evaluation use.

use crate::scene_graph::GridSpec;

/// Visits every cell `(ix, iy)` that the segment `a → b` (m, world xy) passes through, in order
/// from `a` to `b` (a *supercover*: where the segment crosses a cell corner exactly, both cells
/// beside the corner are visited too, so the raster is conservative). Cells may lie outside the
/// grid (negative or beyond its size); `visit` decides what they mean.
///
/// # Arguments
/// - `spec`: the grid.
/// - `a`, `b`: the ends (m, world xy).
/// - `visit`: called per cell; returning `false` stops the walk.
///
/// # Returns
/// `true` when every cell was visited and accepted, `false` when `visit` stopped the walk or an
/// end is not finite.
///
/// # Complexity
/// O(cells crossed) = O(|b − a|₁ / resolution) (Amanatides & Woo, "A Fast Voxel Traversal
/// Algorithm for Ray Tracing", 1987).
///
/// # Example
/// ```
/// use opg_core::path_graph::raster::for_each_cell_on_segment;
/// use opg_core::scene_graph::GridSpec;
/// let spec = GridSpec { origin_xy_m: [0.0, 0.0], resolution_m: 1.0, width: 4, height: 4 };
/// let mut cells = Vec::new();
/// for_each_cell_on_segment(&spec, [0.5, 0.5], [2.5, 1.5], |x, y| { cells.push((x, y)); true });
/// assert_eq!(cells, [(0, 0), (1, 0), (1, 1), (2, 1)]);
/// ```
pub fn for_each_cell_on_segment(
    spec: &GridSpec,
    a: [f64; 2],
    b: [f64; 2],
    mut visit: impl FnMut(i64, i64) -> bool,
) -> bool {
    let r = spec.resolution_m;
    let (x0, y0) = (
        (a[0] - spec.origin_xy_m[0]) / r,
        (a[1] - spec.origin_xy_m[1]) / r,
    );
    let (x1, y1) = (
        (b[0] - spec.origin_xy_m[0]) / r,
        (b[1] - spec.origin_xy_m[1]) / r,
    );
    // A bound on work for untrusted coordinates: 2²⁴ cells is 800 km at 5 cm.
    let lim = (1u64 << 24) as f64;
    if ![x0, y0, x1, y1]
        .iter()
        .all(|v| v.is_finite() && v.abs() < lim)
    {
        return false;
    }
    let (mut ix, mut iy) = (x0.floor() as i64, y0.floor() as i64);
    let (ex, ey) = (x1.floor() as i64, y1.floor() as i64);
    let (dx, dy) = (x1 - x0, y1 - y0);
    let step_x: i64 = if dx > 0.0 { 1 } else { -1 };
    let step_y: i64 = if dy > 0.0 { 1 } else { -1 };
    // Parameter t in [0, 1] along the segment at which the next x (y) cell boundary is crossed.
    let t_delta_x = if dx != 0.0 {
        1.0 / dx.abs()
    } else {
        f64::INFINITY
    };
    let t_delta_y = if dy != 0.0 {
        1.0 / dy.abs()
    } else {
        f64::INFINITY
    };
    let mut t_max_x = if dx > 0.0 {
        ((ix + 1) as f64 - x0) / dx
    } else if dx < 0.0 {
        (ix as f64 - x0) / dx
    } else {
        f64::INFINITY
    };
    let mut t_max_y = if dy > 0.0 {
        ((iy + 1) as f64 - y0) / dy
    } else if dy < 0.0 {
        (iy as f64 - y0) / dy
    } else {
        f64::INFINITY
    };
    if !visit(ix, iy) {
        return false;
    }
    // Each step moves one cell closer to the end in x or y; the bound guards against round-off.
    let max_steps = (ex - ix).abs() + (ey - iy).abs() + 2;
    let mut steps = 0;
    // A corner crossing within this parameter tolerance visits both side cells.
    const CORNER_EPS: f64 = 1e-9;
    while (ix, iy) != (ex, ey) && steps < max_steps {
        steps += 1;
        let next = t_max_x.min(t_max_y);
        if next > 1.0 {
            // Round-off: the end cell was computed one cell off the walk; the walk has covered
            // the whole segment.
            break;
        }
        if (t_max_x - t_max_y).abs() <= CORNER_EPS {
            if !visit(ix + step_x, iy) || !visit(ix, iy + step_y) {
                return false;
            }
            ix += step_x;
            iy += step_y;
            t_max_x += t_delta_x;
            t_max_y += t_delta_y;
            steps += 1;
        } else if t_max_x < t_max_y {
            ix += step_x;
            t_max_x += t_delta_x;
        } else {
            iy += step_y;
            t_max_y += t_delta_y;
        }
        if !visit(ix, iy) {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn spec() -> GridSpec {
        GridSpec {
            origin_xy_m: [0.0, 0.0],
            resolution_m: 0.5,
            width: 20,
            height: 20,
        }
    }

    fn raster(a: [f64; 2], b: [f64; 2]) -> Vec<(i64, i64)> {
        let mut v = Vec::new();
        for_each_cell_on_segment(&spec(), a, b, |x, y| {
            v.push((x, y));
            true
        });
        v
    }

    #[test]
    fn diagonal_through_corners_visits_both_side_cells() {
        let v = raster([0.25, 0.25], [1.25, 1.25]);
        assert_eq!(v, [(0, 0), (1, 0), (0, 1), (1, 1), (2, 1), (1, 2), (2, 2)]);
    }

    #[test]
    fn same_cell_and_axis_aligned() {
        assert_eq!(raster([0.1, 0.1], [0.2, 0.4]), [(0, 0)]);
        assert_eq!(
            raster([0.1, 0.1], [1.6, 0.1]),
            [(0, 0), (1, 0), (2, 0), (3, 0)]
        );
        assert_eq!(
            raster([0.1, 1.6], [0.1, 0.1]),
            [(0, 3), (0, 2), (0, 1), (0, 0)]
        );
        assert!(!for_each_cell_on_segment(
            &spec(),
            [f64::NAN, 0.0],
            [1.0, 1.0],
            |_, _| true
        ));
    }

    // Brute force: a cell is crossed when the segment meets its closed square in more than a
    // single corner point, tested by dense sampling; every such cell must be in the raster.
    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]
        #[test]
        fn raster_contains_every_cell_the_segment_samples_and_is_connected(
            ax in 0.0f64..10.0, ay in 0.0f64..10.0, bx in 0.0f64..10.0, by in 0.0f64..10.0,
        ) {
            let v = raster([ax, ay], [bx, by]);
            let set: std::collections::BTreeSet<(i64, i64)> = v.iter().copied().collect();
            for k in 0..=2000 {
                let t = k as f64 / 2000.0;
                let (x, y) = (ax + t * (bx - ax), ay + t * (by - ay));
                let c = ((x / 0.5).floor() as i64, (y / 0.5).floor() as i64);
                prop_assert!(set.contains(&c), "{:?} missing from {:?}", c, v);
            }
            prop_assert_eq!(v[0], ((ax / 0.5).floor() as i64, (ay / 0.5).floor() as i64));
            prop_assert_eq!(*v.last().unwrap(), ((bx / 0.5).floor() as i64, (by / 0.5).floor() as i64));
            // Consecutive cells are 4- or 8-adjacent (the corner case adds its side cells).
            for w in v.windows(2) {
                prop_assert!((w[0].0 - w[1].0).abs() <= 1 && (w[0].1 - w[1].1).abs() <= 1);
            }
        }
    }
}
