//! Outlier removal: the largest DBSCAN cluster, grid-accelerated (design.md §4.1).

use super::voxel::KeyMap;

/// Indices (ascending) of the points of the largest DBSCAN cluster of `points`
/// (`eps_m`, `min_points` counting the point itself). Empty when no point is a core point.
///
/// Exact DBSCAN on a grid of cells of side `eps` (neighbours of a point are in its 27 cells,
/// whose occupied members are found once per cell through a dense table): core points are
/// joined by union-find when within `eps`; a border point joins the cluster of the lowest-index
/// core point within `eps`. Ties between equally large clusters go to the one with the smaller
/// lowest point index.
///
/// Complexity: O(n log n + n · k) with k the points in the 27 cells around a point.
pub fn largest_cluster(points: &[[f32; 3]], eps_m: f32, min_points: usize) -> Vec<usize> {
    let n = points.len();
    if n == 0 || min_points > n {
        return Vec::new();
    }
    let inv = 1.0 / f64::from(eps_m);
    let eps2 = eps_m * eps_m;
    // Cells of side eps: every neighbour within eps is in the 27 cells around a point.
    let idx: Vec<Option<[i64; 3]>> = points
        .iter()
        .map(|p| {
            let c = p.map(|v| (f64::from(v) * inv).floor());
            c.iter().all(|v| v.abs() < 1e9).then(|| c.map(|v| v as i64))
        })
        .collect();
    let mut lo = [i64::MAX; 3];
    let mut hi = [i64::MIN; 3];
    for c in idx.iter().flatten() {
        for a in 0..3 {
            lo[a] = lo[a].min(c[a]);
            hi[a] = hi[a].max(c[a]);
        }
    }
    if lo[0] > hi[0] {
        return Vec::new();
    }
    // Dense cell numbering over the cloud's cell range, padded by one so that neighbours of any
    // occupied cell are in range. Clouds of one segment span a few metres at most; a cloud too
    // large for a dense table is handled by a hash of the same numbering.
    let dims = [0, 1, 2].map(|a| (hi[a] - lo[a] + 3) as u64);
    let total = dims[0].saturating_mul(dims[1]).saturating_mul(dims[2]);
    let lin = |c: [i64; 3]| -> u64 {
        (((c[0] - lo[0] + 1) as u64) * dims[1] + (c[1] - lo[1] + 1) as u64) * dims[2]
            + (c[2] - lo[2] + 1) as u64
    };
    let mut keyed: Vec<(u64, u32)> = idx
        .iter()
        .enumerate()
        .filter_map(|(i, c)| c.map(|c| (lin(c), i as u32)))
        .collect();
    keyed.sort_unstable();
    let order: Vec<u32> = keyed.iter().map(|(_, i)| *i).collect();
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
    let deltas: Vec<i64> = {
        let mut v = Vec::with_capacity(27);
        for dx in -1i64..=1 {
            for dy in -1i64..=1 {
                for dz in -1i64..=1 {
                    v.push((dx * dims[1] as i64 + dy) * dims[2] as i64 + dz);
                }
            }
        }
        v
    };
    let mut nbr_start = Vec::with_capacity(cells.len() + 1);
    let mut nbr: Vec<u32> = Vec::new();
    if total <= 1 << 18 {
        let mut table = vec![u32::MAX; total as usize];
        for (c, (k, _, _)) in cells.iter().enumerate() {
            table[*k as usize] = c as u32;
        }
        for &(key, _, _) in &cells {
            nbr_start.push(nbr.len());
            for d in &deltas {
                let j = table[key.wrapping_add_signed(*d) as usize];
                if j != u32::MAX {
                    nbr.push(j);
                }
            }
        }
    } else {
        let mut table: KeyMap<u32> = KeyMap::default();
        for (c, (k, _, _)) in cells.iter().enumerate() {
            table.insert(*k, c as u32);
        }
        for &(key, _, _) in &cells {
            nbr_start.push(nbr.len());
            nbr.extend(
                deltas
                    .iter()
                    .filter_map(|d| table.get(&key.wrapping_add_signed(*d)).copied()),
            );
        }
    }
    nbr_start.push(nbr.len());
    let neighbours = |c: u32| {
        nbr[nbr_start[c as usize]..nbr_start[c as usize + 1]]
            .iter()
            .flat_map(|&j| {
                let (_, s, e) = cells[j as usize];
                order[s..e].iter().copied()
            })
    };
    let within = |a: u32, b: u32| {
        let (p, q) = (points[a as usize], points[b as usize]);
        let (dx, dy, dz) = (p[0] - q[0], p[1] - q[1], p[2] - q[2]);
        dx * dx + dy * dy + dz * dz <= eps2
    };

    // Core points (the point itself counts), counting stops at min_points.
    let mut core = vec![false; n];
    for p in 0..n as u32 {
        let c = cell_of_point[p as usize];
        if c == u32::MAX {
            continue;
        }
        let mut count = 0usize;
        for q in neighbours(c) {
            if within(p, q) {
                count += 1;
                if count >= min_points {
                    break;
                }
            }
        }
        core[p as usize] = count >= min_points;
    }

    // Union-find over core points; the smaller index is the root, so labels do not depend on
    // the visiting order.
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn find(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            parent[x as usize] = parent[parent[x as usize] as usize];
            x = parent[x as usize];
        }
        x
    }
    for p in 0..n as u32 {
        if !core[p as usize] {
            continue;
        }
        for q in neighbours(cell_of_point[p as usize]) {
            if q <= p || !core[q as usize] {
                continue;
            }
            let (ra, rb) = (find(&mut parent, p), find(&mut parent, q));
            if ra != rb && within(p, q) {
                parent[ra.max(rb) as usize] = ra.min(rb);
            }
        }
    }
    // Border points join the cluster of the first core point within eps (ascending index).
    let mut label = vec![u32::MAX; n];
    for p in 0..n as u32 {
        if core[p as usize] {
            label[p as usize] = find(&mut parent, p);
            continue;
        }
        let c = cell_of_point[p as usize];
        if c == u32::MAX {
            continue;
        }
        let mut best = u32::MAX;
        for q in neighbours(c) {
            if core[q as usize] && q < best && within(p, q) {
                best = q;
            }
        }
        if best != u32::MAX {
            label[p as usize] = find(&mut parent, best);
        }
    }
    let mut size = vec![0usize; n];
    for &l in &label {
        if l != u32::MAX {
            size[l as usize] += 1;
        }
    }
    // Largest; ties → the smaller root index.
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
