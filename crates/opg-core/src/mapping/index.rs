//! Candidate search: a uniform grid of object bounding boxes keyed by cell.
//!
//! Why a grid rather than an R-tree (`rstar`): objects grow with every merge, so the index is
//! updated far more often than in a static scene, and a grid update is "remove from a few cells,
//! add to a few cells" (no rebalancing); indoor objects are of bounded size (≤ a few metres), so
//! a 1 m cell keeps the cells per box small; and it needs no dependency.

use super::voxel::{Aabb, KeyMap, pack};

/// Object boxes registered in every cell they (grown by the margin) touch.
#[derive(Clone, Debug)]
pub(crate) struct AabbGrid {
    inv_cell: f64,
    margin_m: f32,
    cells: KeyMap<Vec<u32>>,
    /// Per object: its registered cell range, `None` when not registered.
    ranges: Vec<Option<[[i64; 3]; 2]>>,
}

impl AabbGrid {
    pub fn new(cell_m: f64, margin_m: f32) -> AabbGrid {
        AabbGrid {
            inv_cell: 1.0 / cell_m,
            margin_m,
            cells: KeyMap::default(),
            ranges: Vec::new(),
        }
    }

    fn range(&self, b: &Aabb) -> [[i64; 3]; 2] {
        let lo = |a: usize| ((f64::from(b.min[a] - self.margin_m)) * self.inv_cell).floor() as i64;
        let hi = |a: usize| ((f64::from(b.max[a] + self.margin_m)) * self.inv_cell).floor() as i64;
        [[lo(0), lo(1), lo(2)], [hi(0), hi(1), hi(2)]]
    }

    fn for_cells(r: &[[i64; 3]; 2], mut f: impl FnMut(u64)) {
        for x in r[0][0]..=r[1][0] {
            for y in r[0][1]..=r[1][1] {
                for z in r[0][2]..=r[1][2] {
                    if let Some(k) = pack(x, y, z) {
                        f(k);
                    }
                }
            }
        }
    }

    /// Registers or moves object `id` to box `b`.
    pub fn set(&mut self, id: u32, b: &Aabb) {
        let new = self.range(b);
        let i = id as usize;
        if self.ranges.len() <= i {
            self.ranges.resize(i + 1, None);
        }
        if self.ranges[i] == Some(new) {
            return;
        }
        self.remove(id);
        Self::for_cells(&new, |k| self.cells.entry(k).or_default().push(id));
        self.ranges[i] = Some(new);
    }

    /// Unregisters object `id`.
    pub fn remove(&mut self, id: u32) {
        let Some(Some(old)) = self.ranges.get(id as usize).copied() else {
            return;
        };
        Self::for_cells(&old, |k| {
            if let Some(v) = self.cells.get_mut(&k) {
                v.retain(|&o| o != id);
            }
        });
        self.ranges[id as usize] = None;
    }

    /// Ids (ascending, unique) of the objects registered in the cells `b` touches: a superset of
    /// those whose grown box intersects `b`.
    pub fn query(&self, b: &Aabb, out: &mut Vec<u32>) {
        out.clear();
        let r = self.range(b);
        Self::for_cells(&r, |k| {
            if let Some(v) = self.cells.get(&k) {
                out.extend_from_slice(v);
            }
        });
        out.sort_unstable();
        out.dedup();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_overlapping_boxes_and_forgets_moved_ones() {
        let mut g = AabbGrid::new(1.0, 0.025);
        let a = Aabb {
            min: [0.0, 0.0, 0.0],
            max: [0.5, 0.5, 0.5],
        };
        let far = Aabb {
            min: [5.0, 5.0, 0.0],
            max: [5.5, 5.5, 0.5],
        };
        g.set(0, &a);
        g.set(1, &far);
        let mut out = Vec::new();
        g.query(&a, &mut out);
        assert_eq!(out, vec![0]);
        g.set(1, &a);
        g.query(&far, &mut out);
        assert!(out.is_empty());
        g.query(&a, &mut out);
        assert_eq!(out, vec![0, 1]);
        g.remove(0);
        g.query(&a, &mut out);
        assert_eq!(out, vec![1]);
    }
}
