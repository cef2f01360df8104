//! Outlier removal: the largest DBSCAN cluster, grid-accelerated (design.md §4.1).

use super::voxel::{KeyMap, add_delta, key_of, offset_delta};

/// Indices (ascending) of the points of the largest DBSCAN cluster of `points`
/// (`eps_m`, `min_points` counting the point itself). Empty when no point is a core point.
///
/// Exact DBSCAN on a grid of cells of side `eps/√3`, so that any two points of one cell are
/// within `eps` (Gunawan's grid DBSCAN): a cell holding ≥ `min_points` points is all core
/// without counting; core cells are joined when some pair of their core points is within `eps`;
/// a border point joins the cluster of the first core point within `eps` (deterministic order).
/// Ties between equally large clusters go to the one whose first cell has the smaller key.
///
/// Complexity: O(n log n + n · k) with k the points within the 5×5×5 cells around a point
/// (core counting stops at `min_points`).
pub fn largest_cluster(points: &[[f32; 3]], eps_m: f32, min_points: usize) -> Vec<usize> {
    let n = points.len();
    if n == 0 || min_points > n {
        return Vec::new();
    }
    let side = f64::from(eps_m) / 3f64.sqrt();
    let inv = 1.0 / side;
    let eps2 = eps_m * eps_m;
    // Sort point indices by cell key; a point whose cell is out of range is noise.
    let mut keyed: Vec<(u64, u32)> = points
        .iter()
        .enumerate()
        .filter_map(|(i, p)| key_of(*p, inv).map(|k| (k, i as u32)))
        .collect();
    keyed.sort_unstable();
    let order: Vec<u32> = keyed.iter().map(|(_, i)| *i).collect();
    // Cells: (key, start, end) into `order`.
    let mut cells: Vec<(u64, usize, usize)> = Vec::new();
    let mut cell_of_point = vec![u32::MAX; n];
    let mut i = 0;
    while i < keyed.len() {
        let k = keyed[i].0;
        let s = i;
        while i < keyed.len() && keyed[i].0 == k {
            cell_of_point[keyed[i].1 as usize] = cells.len() as u32;
            i += 1;
        }
        cells.push((k, s, i));
    }
    let mut cell_index: KeyMap<u32> = KeyMap::default();
    cell_index.reserve(cells.len());
    for (c, (k, _, _)) in cells.iter().enumerate() {
        cell_index.insert(*k, c as u32);
    }
    // Cells whose nearest points can be within eps: |d| ≤ 2 per axis, and the gap
    // side · ‖max(|d| − 1, 0)‖ below eps.
    let mut offsets: Vec<(i64, i64)> = Vec::new(); // (squared gap in cells, delta)
    for dx in -2i64..=2 {
        for dy in -2i64..=2 {
            for dz in -2i64..=2 {
                let g = |d: i64| (d.abs() - 1).max(0);
                let gap2 = g(dx) * g(dx) + g(dy) * g(dy) + g(dz) * g(dz);
                if (gap2 as f64) * side * side < f64::from(eps2) {
                    offsets.push((gap2 * 100 + dx * dx + dy * dy + dz * dz, offset_delta(dx, dy, dz)));
                }
            }
        }
    }
    offsets.sort_unstable();
    let offsets: Vec<i64> = offsets.into_iter().map(|(_, d)| d).collect();
    let (ci, offs, cl) = (&cell_index, &offsets, &cells);
    let neighbours_of_cell = move |c: usize| {
        let key = cl[c].0;
        offs.iter()
            .filter_map(move |d| ci.get(&add_delta(key, *d)).map(|&j| j as usize))
    };
    let within = |a: u32, b: u32| {
        let (p, q) = (points[a as usize], points[b as usize]);
        let (dx, dy, dz) = (p[0] - q[0], p[1] - q[1], p[2] - q[2]);
        dx * dx + dy * dy + dz * dz <= eps2
    };

    // Core points.
    let mut core = vec![false; n];
    for (c, &(_, s, e)) in cells.iter().enumerate() {
        if e - s >= min_points {
            for &p in &order[s..e] {
                core[p as usize] = true;
            }
            continue;
        }
        for &p in &order[s..e] {
            let mut count = 0usize;
            'cells: for nc in neighbours_of_cell(c) {
                let (_, s2, e2) = cells[nc];
                for &q in &order[s2..e2] {
                    if within(p, q) {
                        count += 1;
                        if count >= min_points {
                            break 'cells;
                        }
                    }
                }
            }
            core[p as usize] = count >= min_points;
        }
    }

    // Union-find over cells holding core points.
    let mut parent: Vec<u32> = (0..cells.len() as u32).collect();
    fn find(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            parent[x as usize] = parent[parent[x as usize] as usize];
            x = parent[x as usize];
        }
        x
    }
    let has_core: Vec<bool> = cells
        .iter()
        .map(|&(_, s, e)| order[s..e].iter().any(|&p| core[p as usize]))
        .collect();
    for c in 0..cells.len() {
        if !has_core[c] {
            continue;
        }
        for nc in neighbours_of_cell(c) {
            if nc <= c || !has_core[nc] {
                continue;
            }
            let (ra, rb) = (find(&mut parent, c as u32), find(&mut parent, nc as u32));
            if ra == rb {
                continue;
            }
            let (_, s, e) = cells[c];
            let (_, s2, e2) = cells[nc];
            let linked = order[s..e].iter().filter(|&&p| core[p as usize]).any(|&p| {
                order[s2..e2]
                    .iter()
                    .any(|&q| core[q as usize] && within(p, q))
            });
            if linked {
                // The smaller root survives, so the label is independent of visiting order.
                let (lo, hi) = (ra.min(rb), ra.max(rb));
                parent[hi as usize] = lo;
            }
        }
    }

    // Labels: core points by their cell's root; border points by the first core point in reach.
    let mut label = vec![u32::MAX; n];
    for p in 0..n {
        let c = cell_of_point[p];
        if c == u32::MAX {
            continue;
        }
        if core[p] {
            label[p] = find(&mut parent, c);
            continue;
        }
        'find: for nc in neighbours_of_cell(c as usize) {
            let (_, s2, e2) = cells[nc];
            for &q in &order[s2..e2] {
                if core[q as usize] && within(p as u32, q) {
                    label[p] = find(&mut parent, nc as u32);
                    break 'find;
                }
            }
        }
    }
    let mut size = vec![0usize; cells.len()];
    for &l in &label {
        if l != u32::MAX {
            size[l as usize] += 1;
        }
    }
    // Largest; ties → smaller root (roots are cell indices in key order).
    let Some((best, &best_size)) = size
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(&a.0)))
    else {
        return Vec::new();
    };
    if best_size == 0 {
        return Vec::new();
    }
    (0..n).filter(|&p| label[p] == best as u32).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn too_sparse_is_all_noise() {
        let pts: Vec<[f32; 3]> = (0..20).map(|i| [i as f32 * 0.3, 0.0, 0.0]).collect();
        assert!(largest_cluster(&pts, 0.1, 10).is_empty());
    }
}
