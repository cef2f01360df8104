//! Voxel keys, a fixed (deterministic) hasher, voxel downsampling and the per-object voxel cloud
//! that answers "has this point a neighbour within δ?" in O(1) expected time.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// A multiply–xorshift hasher for `u64` voxel keys: fast, and fixed (no random seed), so that
/// nothing about a run depends on the process's hash seed.
#[derive(Default, Clone, Copy)]
pub(crate) struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 = mix(self.0 ^ u64::from(*b));
        }
    }
    fn write_u64(&mut self, k: u64) {
        // One multiply (rustc-hash 2's finisher): the rotation brings the product's
        // well-mixed high bits down to the low bits hashbrown picks buckets with. Changing
        // the hasher changes no result: no map keyed with it is iterated into output.
        self.0 = (self.0 ^ k)
            .wrapping_mul(0xf135_7aea_2e62_a9c5)
            .rotate_left(26);
    }
    fn write_u32(&mut self, k: u32) {
        self.0 = mix(self.0 ^ u64::from(k));
    }
}

/// A hash map keyed by voxel keys (or ids) with [`KeyHasher`].
pub(crate) type KeyMap<V> = HashMap<u64, V, BuildHasherDefault<KeyHasher>>;

/// splitmix64's finaliser: a bijective 64-bit mix (also the deterministic subsampling order).
pub(crate) fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Bits per axis in a packed key; indices must lie in `(-LIMIT, LIMIT)`.
pub(crate) const BITS: u32 = 21;
pub(crate) const OFFSET: i64 = 1 << (BITS - 1);
/// Largest |index| accepted; a margin below the field's range keeps `key ± neighbour offset`
/// inside its field (no carry into the next axis).
const LIMIT: i64 = OFFSET - 8;

/// Packs integer voxel indices into one key, `None` when out of range (±2^20 voxels, ±26 km at
/// 2.5 cm).
pub(crate) fn pack(ix: i64, iy: i64, iz: i64) -> Option<u64> {
    if ix.abs() >= LIMIT || iy.abs() >= LIMIT || iz.abs() >= LIMIT {
        return None;
    }
    Some(
        (((ix + OFFSET) as u64) << (2 * BITS))
            | (((iy + OFFSET) as u64) << BITS)
            | ((iz + OFFSET) as u64),
    )
}

/// `x.floor() as i64` without the libm call (`floor` is not inlined without SSE4.1): the same
/// value for every `x`, saturating casts and NaN → 0 included.
#[inline]
pub(crate) fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x {
        t.saturating_sub(1)
    } else {
        t
    }
}

/// The key of the voxel of side `inv_size⁻¹` holding `p`.
#[inline]
pub(crate) fn key_of(p: [f32; 3], inv_size: f64) -> Option<u64> {
    pack(
        floor_i64(f64::from(p[0]) * inv_size),
        floor_i64(f64::from(p[1]) * inv_size),
        floor_i64(f64::from(p[2]) * inv_size),
    )
}

/// The key delta of a neighbour offset (valid for keys built by [`pack`], whose indices keep a
/// margin of 8 from the field's edge).
pub(crate) fn offset_delta(dx: i64, dy: i64, dz: i64) -> i64 {
    (dx << (2 * BITS)) + (dy << BITS) + dz
}

/// Adds a key delta from [`offset_delta`].
pub(crate) fn add_delta(key: u64, delta: i64) -> u64 {
    key.wrapping_add_signed(delta)
}

/// Voxel downsampling: one point per occupied voxel (the mean of its points), in ascending key
/// order. Points whose voxel index is out of range are dropped and counted in the second value.
///
/// Complexity: O(n log n) (a sort of the keys; no hashing).
pub fn voxel_downsample(points: &[[f32; 3]], voxel_size_m: f64) -> (Vec<[f32; 3]>, u64) {
    let inv = 1.0 / voxel_size_m;
    let mut keyed: Vec<(u64, u32)> = Vec::with_capacity(points.len());
    let mut out_of_range = 0u64;
    for (i, p) in points.iter().enumerate() {
        match key_of(*p, inv) {
            Some(k) => keyed.push((k, i as u32)),
            None => out_of_range += 1,
        }
    }
    keyed.sort_unstable();
    let mut out = Vec::with_capacity(keyed.len());
    let mut i = 0;
    while i < keyed.len() {
        let k = keyed[i].0;
        let mut sum = [0.0f64; 3];
        let mut n = 0u32;
        while i < keyed.len() && keyed[i].0 == k {
            let p = points[keyed[i].1 as usize];
            for a in 0..3 {
                sum[a] += f64::from(p[a]);
            }
            n += 1;
            i += 1;
        }
        let nf = f64::from(n);
        out.push([
            (sum[0] / nf) as f32,
            (sum[1] / nf) as f32,
            (sum[2] / nf) as f32,
        ]);
    }
    (out, out_of_range)
}

/// Axis-aligned box `[min, max]` (m, world).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Aabb {
    pub min: [f32; 3],
    pub max: [f32; 3],
}

impl Aabb {
    pub const EMPTY: Aabb = Aabb {
        min: [f32::INFINITY; 3],
        max: [f32::NEG_INFINITY; 3],
    };

    pub fn of(points: &[[f32; 3]]) -> Aabb {
        let mut b = Aabb::EMPTY;
        for p in points {
            b.grow(*p);
        }
        b
    }

    pub fn grow(&mut self, p: [f32; 3]) {
        for a in 0..3 {
            self.min[a] = self.min[a].min(p[a]);
            self.max[a] = self.max[a].max(p[a]);
        }
    }

    /// Whether the boxes, each grown by `margin`, intersect.
    pub fn intersects(&self, o: &Aabb, margin: f32) -> bool {
        (0..3).all(|a| self.min[a] - margin <= o.max[a] && o.min[a] - margin <= self.max[a])
    }

    /// Whether `p` lies within `margin` of the box.
    pub fn contains_within(&self, p: [f32; 3], margin: f32) -> bool {
        (0..3).all(|a| p[a] >= self.min[a] - margin && p[a] <= self.max[a] + margin)
    }
}

/// An object's points: one per voxel (the running mean of what fell in it), hashed by voxel key,
/// capped by bottom-k subsampling on `mix(key)` (deterministic, spatially uniform, and a dropped
/// voxel stays dropped, so a capped object stops growing in cost).
#[derive(Clone, Debug)]
pub(crate) struct VoxelCloud {
    index: KeyMap<u32>,
    pub points: Vec<[f32; 3]>,
    counts: Vec<u32>,
    keys: Vec<u64>,
    /// Voxels with `mix(key) > keep_max` are not stored (u64::MAX until the cap is first hit).
    keep_max: u64,
    /// Contains every stored point (may be slightly loose after running-mean updates).
    pub aabb: Aabb,
}

impl VoxelCloud {
    /// A cloud from points already downsampled at the same voxel size (one per voxel).
    pub fn new() -> VoxelCloud {
        VoxelCloud {
            index: KeyMap::default(),
            points: Vec::new(),
            counts: Vec::new(),
            keys: Vec::new(),
            keep_max: u64::MAX,
            aabb: Aabb::EMPTY,
        }
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Inserts (re-downsamples) points, then applies the cap.
    pub fn insert_all(&mut self, points: &[[f32; 3]], inv_voxel: f64, cap: usize) {
        for p in points {
            let Some(k) = key_of(*p, inv_voxel) else {
                continue;
            };
            if mix(k) > self.keep_max {
                continue;
            }
            match self.index.get(&k) {
                Some(&i) => {
                    let i = i as usize;
                    self.counts[i] += 1;
                    let w = 1.0 / self.counts[i] as f32;
                    let q = &mut self.points[i];
                    for a in 0..3 {
                        q[a] += (p[a] - q[a]) * w;
                    }
                }
                None => {
                    self.index.insert(k, self.points.len() as u32);
                    self.points.push(*p);
                    self.counts.push(1);
                    self.keys.push(k);
                    self.aabb.grow(*p);
                }
            }
        }
        if self.points.len() > cap {
            self.apply_cap(cap);
        }
    }

    /// Keeps the 90 % of `cap` voxels of smallest `mix(key)` (ties impossible: `mix` is a
    /// bijection); the 10 % headroom keeps an object at the cap from re-running this on every
    /// merge.
    fn apply_cap(&mut self, cap: usize) {
        let keep = (cap - cap / 10).max(1);
        let mut hashes: Vec<u64> = self.keys.iter().map(|k| mix(*k)).collect();
        let (_, nth, _) = hashes.select_nth_unstable(keep - 1);
        self.keep_max = *nth;
        let old_points = std::mem::take(&mut self.points);
        let old_counts = std::mem::take(&mut self.counts);
        let old_keys = std::mem::take(&mut self.keys);
        self.index.clear();
        for ((p, c), k) in old_points.into_iter().zip(old_counts).zip(old_keys) {
            if mix(k) <= self.keep_max {
                self.index.insert(k, self.points.len() as u32);
                self.points.push(p);
                self.counts.push(c);
                self.keys.push(k);
            }
        }
        self.aabb = Aabb::of(&self.points);
    }

    /// Number of `query` points with a stored point within `delta` (paper §III-A's
    /// `a(S_m, S_n)`), looking only at the voxels that can hold one (`offsets`). Stops early,
    /// returning a value `< needed`, once `needed` can no longer be reached.
    pub fn count_with_neighbour(
        &self,
        query: &[[f32; 3]],
        inv_voxel: f64,
        delta_m: f32,
        offsets: &[i64],
        needed: usize,
    ) -> usize {
        let d2 = delta_m * delta_m;
        let mut count = 0usize;
        let n = query.len();
        for (i, p) in query.iter().enumerate() {
            if count + (n - i) < needed {
                return count;
            }
            if !self.aabb.contains_within(*p, delta_m) {
                continue;
            }
            let Some(k) = key_of(*p, inv_voxel) else {
                continue;
            };
            // offsets[0] is the point's own voxel: the usual hit, tried first.
            let hit = offsets.iter().any(|d| {
                self.index.get(&add_delta(k, *d)).is_some_and(|&j| {
                    let q = self.points[j as usize];
                    let (dx, dy, dz) = (p[0] - q[0], p[1] - q[1], p[2] - q[2]);
                    dx * dx + dy * dy + dz * dz <= d2
                })
            });
            if hit {
                count += 1;
            }
        }
        count
    }
}

/// Key deltas of the voxels within `reach` voxels of a voxel, its own first (then by distance,
/// so that hits are found early).
pub(crate) fn neighbour_offsets(reach: i64) -> Vec<i64> {
    let mut v: Vec<(i64, i64, i64, i64)> = Vec::new();
    for dx in -reach..=reach {
        for dy in -reach..=reach {
            for dz in -reach..=reach {
                v.push((dx * dx + dy * dy + dz * dz, dx, dy, dz));
            }
        }
    }
    v.sort_unstable();
    v.into_iter()
        .map(|(_, dx, dy, dz)| offset_delta(dx, dy, dz))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn downsampling_keeps_one_point_per_voxel() {
        // 1000 points in 8 voxels of 0.1 m → 8 points, each the mean of its voxel.
        let mut pts = Vec::new();
        for i in 0..1000 {
            let t = i as f32 / 1000.0;
            let v = (i % 8) as u32;
            pts.push([
                0.1 * (v & 1) as f32 + 0.01 + 0.08 * t,
                0.1 * ((v >> 1) & 1) as f32 + 0.05,
                0.1 * ((v >> 2) & 1) as f32 + 0.05,
            ]);
        }
        let (out, oor) = voxel_downsample(&pts, 0.1);
        assert_eq!(oor, 0);
        assert_eq!(out.len(), 8);
        let mut keys: Vec<u64> = out.iter().map(|p| key_of(*p, 10.0).unwrap()).collect();
        keys.dedup();
        assert_eq!(keys.len(), 8, "two outputs share a voxel");
        // Voxel 0 holds i = 0, 8, 16, …: mean x = 0.01 + 0.08 · mean(t).
        let mean_t: f32 = (0..125).map(|j| (j * 8) as f32 / 1000.0).sum::<f32>() / 125.0;
        assert!((out[0][0] - (0.01 + 0.08 * mean_t)).abs() < 1e-5);
    }

    #[test]
    fn floor_i64_matches_floor() {
        for x in [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.999_999,
            -2.000_001,
            1e18,
            -1e18,
            1e30,
            -1e30,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            4_503_599_627_370_495.5,
        ] {
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
        }
    }

    #[test]
    fn far_points_are_counted_not_wrapped() {
        let (out, oor) = voxel_downsample(&[[1.0e6, 0.0, 0.0], [0.0, 0.0, 0.0]], 0.025);
        assert_eq!((out.len(), oor), (1, 1));
    }

    #[test]
    fn neighbour_offsets_reach_across_axes() {
        let offs = neighbour_offsets(1);
        assert_eq!(offs.len(), 27);
        assert_eq!(offs[0], 0);
        let k = pack(-3, 5, 7).unwrap();
        assert!(offs.contains(&(pack(-4, 6, 6).unwrap() as i64 - k as i64)));
    }

    #[test]
    fn cap_keeps_exactly_cap_points() {
        let pts: Vec<[f32; 3]> = (0..200)
            .map(|i| [i as f32 * 0.03 + 0.001, 0.001, 0.001])
            .collect();
        let mut c = VoxelCloud::new();
        c.insert_all(&pts, 40.0, 50);
        assert_eq!(c.len(), 45);
        // Re-inserting the same points does not grow it past the cap.
        c.insert_all(&pts, 40.0, 50);
        assert_eq!(c.len(), 45);
    }
}
