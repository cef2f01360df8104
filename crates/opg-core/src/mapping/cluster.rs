//! Outlier removal: the largest DBSCAN cluster, grid-accelerated (design.md §4.1).

use super::voxel::{KeyMap, floor_i64};

/// Dense row tables up to this many `(x, y)` rows; larger clouds (far outliers) use a hash.
const DENSE_ROWS: u64 = 1 << 16;

/// Indices (ascending) of the points of the largest DBSCAN cluster of `points`
/// (`eps_m`, `min_points` counting the point itself). Empty when no point is a core point.
///
/// Exact DBSCAN: a point is core when at least `min_points` points (itself included) lie within
/// `eps` (`dx² + dy² + dz² ≤ eps²` in f32); core points within `eps` of each other are in one
/// cluster (connected components); a border point joins the cluster of the lowest-index core
/// point within `eps`. Ties between equally large clusters (border points counted) go to the
/// one whose lowest core point index is smaller. Points whose coordinates exceed ±1e9 `eps` are
/// never in a cluster.
///
/// How: points are sorted by their cell of side `eps` (linear index x-major, z-minor), so the
/// neighbours of a point lie in 9 contiguous runs of the sorted array (the cells `z − 1..=z + 1`
/// of the 9 `(x, y)` rows around it), found once per cell; distances are then counted over those
/// runs from coordinate arrays in sorted order (branch-free, vectorisable). A cell whose 27-cell
/// neighbourhood holds fewer than `min_points` points has no core point (no distance tests).
/// Union-find links core pairs, testing each unordered pair once.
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
    let mut cell_xyz: Vec<([i64; 3], u32)> = Vec::with_capacity(n);
    let mut lo = [i64::MAX; 3];
    let mut hi = [i64::MIN; 3];
    for (i, p) in points.iter().enumerate() {
        let scaled = p.map(|v| f64::from(v) * inv);
        let c = scaled.map(floor_i64);
        // NaN floors to 0 in `floor_i64`: excluded explicitly, like an out-of-range point.
        if scaled.iter().all(|v| !v.is_nan()) && c.iter().all(|v| v.abs() < 1_000_000_000) {
            for a in 0..3 {
                lo[a] = lo[a].min(c[a]);
                hi[a] = hi[a].max(c[a]);
            }
            cell_xyz.push((c, i as u32));
        }
    }
    if cell_xyz.is_empty() {
        return Vec::new();
    }
    // Dense numbering over the cloud's cell range, padded by one so that neighbours of any
    // occupied cell are in range; saturating: a huge range falls back to hashed rows below.
    let dims = [0, 1, 2].map(|a| (hi[a] - lo[a] + 3) as u64);
    let rows_total = dims[0].saturating_mul(dims[1]);
    let dz = dims[2];
    let row_of = |c: &[i64; 3]| ((c[0] - lo[0] + 1) as u64) * dims[1] + (c[1] - lo[1] + 1) as u64;
    // Key = row · dz + z: keys of one row are contiguous, rows in x-major order.
    let mut keyed: Vec<(u64, u32)> = cell_xyz
        .iter()
        .map(|(c, i)| (row_of(c).wrapping_mul(dz) + (c[2] - lo[2] + 1) as u64, *i))
        .collect();
    drop(cell_xyz);
    keyed.sort_unstable();
    let m = keyed.len();
    let keys: Vec<u64> = keyed.iter().map(|k| k.0).collect();
    let orig: Vec<u32> = keyed.iter().map(|k| k.1).collect();
    let xs: Vec<f32> = orig.iter().map(|&i| points[i as usize][0]).collect();
    let ys: Vec<f32> = orig.iter().map(|&i| points[i as usize][1]).collect();
    let zs: Vec<f32> = orig.iter().map(|&i| points[i as usize][2]).collect();
    drop(keyed);

    // Rows: (row id, first sorted position, end).
    let mut rows: Vec<(u64, u32, u32)> = Vec::new();
    let mut cells: Vec<(u32, u32)> = Vec::new(); // (start, end) per occupied cell
    let mut i = 0;
    while i < m {
        let k = keys[i];
        let s = i;
        while i < m && keys[i] == k {
            i += 1;
        }
        cells.push((s as u32, i as u32));
        let r = k / dz;
        match rows.last_mut() {
            Some(last) if last.0 == r => last.2 = i as u32,
            _ => rows.push((r, s as u32, i as u32)),
        }
    }
    enum RowTable {
        Dense(Vec<u32>),
        Hashed(KeyMap<u32>),
    }
    let table = if rows_total <= DENSE_ROWS {
        let mut t = vec![u32::MAX; rows_total as usize];
        for (j, r) in rows.iter().enumerate() {
            t[r.0 as usize] = j as u32;
        }
        RowTable::Dense(t)
    } else {
        RowTable::Hashed(
            rows.iter()
                .enumerate()
                .map(|(j, r)| (r.0, j as u32))
                .collect(),
        )
    };
    let row_index = |r: u64| -> Option<usize> {
        match &table {
            RowTable::Dense(t) => t
                .get(r as usize)
                .copied()
                .filter(|&j| j != u32::MAX)
                .map(|j| j as usize),
            RowTable::Hashed(h) => h.get(&r).map(|&j| j as usize),
        }
    };
    let row_deltas: [i64; 9] = {
        let mut v = [0i64; 9];
        let mut t = 0;
        for dx in -1i64..=1 {
            for dy in -1i64..=1 {
                v[t] = dx * dims[1] as i64 + dy;
                t += 1;
            }
        }
        v
    };
    // Per cell: the runs of sorted positions holding its 27-cell neighbourhood (≤ 9, empty ones
    // dropped), in ascending position order (rows ascend with the delta).
    let mut runs: Vec<(u32, u32)> = Vec::with_capacity(cells.len() * 9);
    let mut run_start: Vec<u32> = Vec::with_capacity(cells.len() + 1);
    let mut hood: Vec<u32> = Vec::with_capacity(cells.len());
    for &(s, _) in &cells {
        run_start.push(runs.len() as u32);
        let k = keys[s as usize];
        let (r, z) = (k / dz, k % dz);
        let mut total = 0u32;
        for d in row_deltas {
            let Some(j) = row_index(r.wrapping_add_signed(d)) else {
                continue;
            };
            let (_, rs, re) = rows[j];
            let row_keys = &keys[rs as usize..re as usize];
            let base = r.wrapping_add_signed(d) * dz;
            let a = row_keys.partition_point(|&q| q < base + z - 1);
            let b = row_keys.partition_point(|&q| q <= base + z + 1);
            if a < b {
                runs.push((rs + a as u32, rs + b as u32));
                total += (b - a) as u32;
            }
        }
        hood.push(total);
    }
    run_start.push(runs.len() as u32);
    let cell_runs = |c: usize| &runs[run_start[c] as usize..run_start[c + 1] as usize];
    // Points within eps of (px, py, pz) among sorted positions s..e; the same f32 expression as
    // `(p - q)²` summed x, y, z (no reassociation: results are bit-identical to a scalar test).
    let count_within = |px: f32, py: f32, pz: f32, s: usize, e: usize| -> u32 {
        let (xs, ys, zs) = (&xs[s..e], &ys[s..e], &zs[s..e]);
        let mut c = 0u32;
        for j in 0..xs.len().min(ys.len()).min(zs.len()) {
            let (dx, dy, dz) = (px - xs[j], py - ys[j], pz - zs[j]);
            c += u32::from(dx * dx + dy * dy + dz * dz <= eps2);
        }
        c
    };
    let within = |a: usize, b: usize| {
        let (dx, dy, dz) = (xs[a] - xs[b], ys[a] - ys[b], zs[a] - zs[b]);
        dx * dx + dy * dy + dz * dz <= eps2
    };

    // Core points (the point itself counts), counting stops once min_points is reached.
    let min_pts = u32::try_from(min_points).unwrap_or(u32::MAX);
    let mut core = vec![false; m];
    let mut cell_of = vec![0u32; m];
    for (c, &(s, e)) in cells.iter().enumerate() {
        for p in s..e {
            cell_of[p as usize] = c as u32;
        }
        if hood[c] < min_pts {
            continue;
        }
        for p in s as usize..e as usize {
            let (px, py, pz) = (xs[p], ys[p], zs[p]);
            let mut count = 0u32;
            for &(rs, re) in cell_runs(c) {
                count += count_within(px, py, pz, rs as usize, re as usize);
                if count >= min_pts {
                    break;
                }
            }
            core[p] = count >= min_pts;
        }
    }

    // Union-find over core points (sorted positions); each unordered pair is tested once (q > p).
    // Non-core points get infinite coordinates in a copy, so the distance test rejects them
    // without a branch; hits of a block of 16 are collected in a bit mask (vectorisable), and a
    // hit already pointing at p's root needs no find.
    let core_coord = |v: &[f32]| -> Vec<f32> {
        v.iter()
            .zip(&core)
            .map(|(x, &c)| if c { *x } else { f32::INFINITY })
            .collect()
    };
    let (cx, cy, cz) = (core_coord(&xs), core_coord(&ys), core_coord(&zs));
    let mut parent: Vec<u32> = (0..m as u32).collect();
    fn find(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            parent[x as usize] = parent[parent[x as usize] as usize];
            x = parent[x as usize];
        }
        x
    }
    for p in 0..m {
        if !core[p] {
            continue;
        }
        let (px, py, pz) = (xs[p], ys[p], zs[p]);
        let mut rp = find(&mut parent, p as u32);
        for &(rs, re) in cell_runs(cell_of[p] as usize) {
            let mut j = (rs as usize).max(p + 1);
            let re = re as usize;
            while j < re {
                let end = (j + 16).min(re);
                let mut hits = 0u32;
                // Sliced first: no bounds check in the loop, which then vectorises.
                let (bx, by, bz) = (&cx[j..end], &cy[j..end], &cz[j..end]);
                for t in 0..bx.len().min(by.len()).min(bz.len()) {
                    let (dx, dy, dz) = (px - bx[t], py - by[t], pz - bz[t]);
                    hits |= u32::from(dx * dx + dy * dy + dz * dz <= eps2) << t;
                }
                while hits != 0 {
                    let q = j + hits.trailing_zeros() as usize;
                    hits &= hits - 1;
                    if parent[q] == rp {
                        continue;
                    }
                    let rq = find(&mut parent, q as u32);
                    if rq != rp {
                        let (a, b) = (rp.min(rq), rp.max(rq));
                        parent[b as usize] = a;
                        rp = a;
                    }
                    parent[q] = rp;
                }
                j = end;
            }
        }
    }
    // Labels (roots); a border point takes the root of the lowest-index core point within eps.
    let mut label = vec![u32::MAX; m];
    for p in 0..m {
        if core[p] {
            label[p] = find(&mut parent, p as u32);
            continue;
        }
        let mut best: Option<(u32, usize)> = None;
        for &(rs, re) in cell_runs(cell_of[p] as usize) {
            for q in rs as usize..re as usize {
                if core[q] && best.is_none_or(|(o, _)| orig[q] < o) && within(p, q) {
                    best = Some((orig[q], q));
                }
            }
        }
        if let Some((_, q)) = best {
            label[p] = find(&mut parent, q as u32);
        }
    }
    // Per root: size (border included) and lowest original index of a core member.
    let mut size = vec![0u32; m];
    let mut min_core = vec![u32::MAX; m];
    for p in 0..m {
        let l = label[p];
        if l == u32::MAX {
            continue;
        }
        size[l as usize] += 1;
        if core[p] {
            min_core[l as usize] = min_core[l as usize].min(orig[p]);
        }
    }
    // Largest; ties → the smaller lowest core index.
    let Some(best) = (0..m)
        .filter(|&r| size[r] > 0)
        .max_by(|&a, &b| size[a].cmp(&size[b]).then(min_core[b].cmp(&min_core[a])))
    else {
        return Vec::new();
    };
    let mut out: Vec<usize> = (0..m)
        .filter(|&p| label[p] == best as u32)
        .map(|p| orig[p] as usize)
        .collect();
    out.sort_unstable();
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Textbook O(n²) DBSCAN with the documented rules, the reference for the grid version.
    fn reference(points: &[[f32; 3]], eps: f32, min_points: usize) -> Vec<usize> {
        let n = points.len();
        let eps2 = eps * eps;
        let ok = |p: &[f32; 3]| {
            p.iter()
                .all(|v| (f64::from(*v) / f64::from(eps)).abs() < 1e9)
        };
        let within = |a: usize, b: usize| {
            let (p, q) = (points[a], points[b]);
            let (dx, dy, dz) = (p[0] - q[0], p[1] - q[1], p[2] - q[2]);
            ok(&p) && ok(&q) && dx * dx + dy * dy + dz * dz <= eps2
        };
        let core: Vec<bool> = (0..n)
            .map(|p| (0..n).filter(|&q| within(p, q)).count() >= min_points)
            .collect();
        // Components of the core graph by flood fill; the label is the lowest member index.
        let mut label = vec![usize::MAX; n];
        for s in 0..n {
            if !core[s] || label[s] != usize::MAX {
                continue;
            }
            let mut stack = vec![s];
            label[s] = s;
            while let Some(p) = stack.pop() {
                for q in 0..n {
                    if core[q] && label[q] == usize::MAX && within(p, q) {
                        label[q] = s;
                        stack.push(q);
                    }
                }
            }
        }
        for p in 0..n {
            if !core[p]
                && let Some(q) = (0..n).find(|&q| core[q] && within(p, q))
            {
                label[p] = label[q];
            }
        }
        let mut best: Option<(usize, usize)> = None; // (size, label)
        for l in (0..n).filter(|&l| core[l] && label[l] == l) {
            let size = label.iter().filter(|&&x| x == l).count();
            if best.is_none_or(|(s, _)| size > s) {
                best = Some((size, l));
            }
        }
        best.map_or_else(Vec::new, |(_, l)| {
            (0..n).filter(|&p| label[p] == l).collect()
        })
    }

    fn cloud() -> impl Strategy<Value = Vec<[f32; 3]>> {
        // Clumps and a sprinkle of noise in a 1 m box, on a 2.5 cm-ish lattice at times (ties
        // of distance exactly eps), occasionally far away.
        let pt = prop_oneof![
            8 => [0.0f32..1.0, 0.0f32..1.0, 0.0f32..0.3],
            2 => (0i32..40, 0i32..40).prop_map(|(x, y)| [x as f32 * 0.025, y as f32 * 0.025, 0.5]),
            1 => [-1.0e3f32..1.0e3, -1.0e3f32..1.0e3, -1.0f32..1.0],
        ];
        proptest::collection::vec(pt, 0..400)
    }

    fn dense_cloud() -> impl Strategy<Value = Vec<[f32; 3]>> {
        // Dense clumps (cells of eps / 2 holding ≥ min_points points: the all-core shortcut),
        // thin strips that link only through cells two apart, and scattered noise.
        let pt = prop_oneof![
            6 => [0.0f32..0.12, 0.0f32..0.12, 0.0f32..0.12],
            3 => (0i32..60, 0i32..2).prop_map(|(x, y)| [0.3 + x as f32 * 0.045, y as f32 * 0.07, 0.0]),
            1 => [-0.5f32..3.0, -0.5f32..0.5, -0.5f32..0.5],
        ];
        proptest::collection::vec(pt, 0..300)
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 200, failure_persistence: None, ..ProptestConfig::default() })]
        #[test]
        fn grid_dbscan_equals_the_reference(pts in cloud(), min_points in 1usize..14, eps in prop_oneof![Just(0.1f32), 0.03f32..0.3]) {
            prop_assert_eq!(largest_cluster(&pts, eps, min_points), reference(&pts, eps, min_points));
        }

        #[test]
        fn grid_dbscan_equals_the_reference_on_dense_clouds(pts in dense_cloud(), min_points in 1usize..30) {
            prop_assert_eq!(largest_cluster(&pts, 0.1, min_points), reference(&pts, 0.1, min_points));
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
