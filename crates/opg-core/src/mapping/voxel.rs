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
    Some(pack_in_range([ix, iy, iz]))
}

/// [`pack`] of indices already known to lie in `(-LIMIT, LIMIT)`.
#[inline]
fn pack_in_range([ix, iy, iz]: [i64; 3]) -> u64 {
    (((ix + OFFSET) as u64) << (2 * BITS))
        | (((iy + OFFSET) as u64) << BITS)
        | ((iz + OFFSET) as u64)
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

/// 1.5 · 2⁵²: adding it to an `x` with |x| < 2⁵¹ lands in [2⁵², 2⁵³), where the spacing of
/// doubles is 1, so the sum is `x` rounded to an integer (ties to even) plus this, exactly.
const ROUND_SHIFT: f64 = 6_755_399_441_055_744.0;

/// `x.floor() as i64` for |x| < 2⁵¹ (exact there; any other `x`, NaN included, gives an
/// unspecified value — callers test the range first): a rounding by [`ROUND_SHIFT`], read from
/// the sum's bits, then one down where it rounded up: about 4 instructions a call in the
/// mapper (cachegrind), a quarter of what [`floor_i64`]'s saturating casts cost there; the
/// downsample and the cluster's cell table floor three coordinates per point.
#[inline]
pub(crate) fn floor_small(x: f64) -> i64 {
    let r = x + ROUND_SHIFT;
    let rounded = r.to_bits() as i64 - ROUND_SHIFT.to_bits() as i64;
    rounded - i64::from(r - ROUND_SHIFT > x)
}

/// The key of the voxel of side `inv_size⁻¹` holding `p`; `None` when an index is out of
/// [`pack`]'s range or a coordinate is NaN.
#[inline]
pub(crate) fn key_of(p: [f32; 3], inv_size: f64) -> Option<u64> {
    let s = p.map(|v| f64::from(v) * inv_size);
    // floor(v) ∈ (−LIMIT, LIMIT) ⇔ v ∈ [1 − LIMIT, LIMIT): what `pack` accepts (false for NaN).
    let (lo, hi) = ((1 - LIMIT) as f64, LIMIT as f64);
    if !s.iter().all(|&v| v >= lo && v < hi) {
        return None;
    }
    Some(pack_in_range(s.map(floor_small)))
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
/// order. Points with a non-finite coordinate or a voxel index out of range are dropped and
/// counted in the second value.
///
/// Complexity: O(n log n) (hashing, then a sort of the occupied voxels).
pub fn voxel_downsample(points: &[[f32; 3]], voxel_size_m: f64) -> (Vec<[f32; 3]>, u64) {
    let mut scratch = DownsampleScratch::default();
    let (mut out, mut keys) = (Vec::new(), Vec::new());
    let oor = scratch.downsample(points, 1.0 / voxel_size_m, &mut out, &mut keys);
    let mut keyed: Vec<(u64, [f32; 3])> = keys.into_iter().zip(out).collect();
    // Keys are unique: the order is total.
    keyed.sort_unstable_by_key(|k| k.0);
    (keyed.into_iter().map(|k| k.1).collect(), oor)
}

/// Reusable buffers of [`DownsampleScratch::downsample`]: an open-addressing table of voxel keys
/// (kept all empty between calls) and per-voxel sums.
#[derive(Clone, Debug, Default)]
pub(crate) struct DownsampleScratch {
    /// The open-addressing table.
    slots: Vec<Slot>,
    /// Per occupied voxel, in order of its first point (a call's first entries; room for one
    /// per point).
    voxels: Vec<VoxelSum>,
}

/// Points [`DownsampleScratch::downsample_iter`] dropped.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Dropped {
    /// With a NaN or infinite coordinate.
    pub nonfinite: u64,
    /// Finite, with a voxel index beyond [`pack`]'s range.
    pub out_of_range: u64,
}

/// A slot of [`DownsampleScratch`]'s table: `key + 1` (0 = empty) and the voxel's number.
#[derive(Clone, Copy, Debug, Default)]
struct Slot {
    key1: u64,
    voxel: u32,
}

/// An occupied voxel: the f64 sum of its points (in input order), their count, its slot.
#[derive(Clone, Copy, Debug, Default)]
struct VoxelSum {
    sum: [f64; 3],
    count: u32,
    slot: u32,
}

impl DownsampleScratch {
    /// Voxel downsampling at voxel side `inv_voxel⁻¹` into `out` (cleared first): one point per
    /// occupied voxel, the mean of its points (f64 sums in input order), **in order of each
    /// voxel's first point**; the packed key ([`pack`]) of each output point's voxel in `keys`.
    /// Returns the points dropped as not finite or out of range.
    ///
    /// Complexity: O(n) expected (linear probing in a table of ≥ 2n slots); no allocation once the
    /// buffers have grown.
    pub(crate) fn downsample(
        &mut self,
        points: &[[f32; 3]],
        inv_voxel: f64,
        out: &mut Vec<[f32; 3]>,
        keys: &mut Vec<u64>,
    ) -> u64 {
        let (d, _) = self.downsample_iter(points.iter().copied(), inv_voxel, out, keys);
        d.nonfinite + d.out_of_range
    }

    /// [`DownsampleScratch::downsample`] of the points an exact-size iterator yields
    /// (a caller producing points, a transform, needs no buffer in between). Returns the points
    /// dropped (not finite, or finite and out of range) and the box of `out` (finite: every
    /// voxel's mean of an in-range point is finite).
    pub(crate) fn downsample_iter(
        &mut self,
        points: impl ExactSizeIterator<Item = [f32; 3]>,
        inv_voxel: f64,
        out: &mut Vec<[f32; 3]>,
        keys: &mut Vec<u64>,
    ) -> (Dropped, Aabb) {
        out.clear();
        keys.clear();
        let max_points = points.len();
        let bits = (2 * max_points)
            .max(64)
            .next_power_of_two()
            .trailing_zeros();
        let size = 1usize << bits;
        if self.slots.len() < size {
            self.slots.resize(size, Slot::default());
        }
        let mask = size - 1;
        if self.voxels.len() < max_points {
            self.voxels.resize(max_points, VoxelSum::default());
        }
        let mut dropped = Dropped::default();
        // Plain slices and a local count: nothing reloaded or pushed per point (at most
        // `max_points` voxels, so `voxels` has room for all; an iterator longer than its `len`
        // would panic on `voxels[used]`, never write past it).
        let (slots, voxels) = (&mut self.slots[..size], &mut self.voxels[..max_points]);
        let mut used = 0usize;
        'points: for p in points {
            // No key for a non-finite point either: the finite test only on that rare path.
            let Some(k) = key_of(p, inv_voxel) else {
                if p.iter().all(|v| v.is_finite()) {
                    dropped.out_of_range += 1;
                } else {
                    dropped.nonfinite += 1;
                }
                continue;
            };
            let mut s = (k.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> (64 - bits)) as usize;
            let v = loop {
                let slot = &mut slots[s];
                if slot.key1 == k + 1 {
                    break slot.voxel as usize;
                }
                if slot.key1 == 0 {
                    *slot = Slot {
                        key1: k + 1,
                        voxel: used as u32,
                    };
                    // Most points start a voxel: its sum written once (`0.0 + x`, the sum's
                    // first step, so that −0.0 becomes +0.0 as it always has), not zeroed and
                    // read back.
                    voxels[used] = VoxelSum {
                        sum: p.map(|x| 0.0 + f64::from(x)),
                        count: 1,
                        slot: s as u32,
                    };
                    used += 1;
                    continue 'points;
                }
                s = (s + 1) & mask;
            };
            let acc = &mut voxels[v];
            for a in 0..3 {
                acc.sum[a] += f64::from(p[a]);
            }
            acc.count += 1;
        }
        let voxels = &voxels[..used];
        let mut aabb = Aabb::EMPTY;
        out.extend(voxels.iter().map(|v| {
            let (s, nf) = (v.sum, f64::from(v.count));
            let q = [(s[0] / nf) as f32, (s[1] / nf) as f32, (s[2] / nf) as f32];
            aabb.grow_finite(q);
            q
        }));
        // The keys, in voxel order, and the table back to all empty.
        keys.extend(voxels.iter().map(|v| {
            let slot = &mut slots[v.slot as usize];
            let k = slot.key1 - 1;
            slot.key1 = 0;
            k
        }));
        (dropped, aabb)
    }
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

    /// [`Aabb::grow`] by a point known to be finite (plain comparisons: no NaN handling).
    #[inline]
    pub fn grow_finite(&mut self, p: [f32; 3]) {
        for a in 0..3 {
            // Selects, not branches (minss/maxss).
            self.min[a] = if p[a] < self.min[a] {
                p[a]
            } else {
                self.min[a]
            };
            self.max[a] = if p[a] > self.max[a] {
                p[a]
            } else {
                self.max[a]
            };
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

/// The voxel indices of a key from [`pack`].
#[inline]
pub(crate) fn unpack(k: u64) -> [i64; 3] {
    let field = |shift: u32| ((k >> shift) & ((1 << BITS) - 1)) as i64 - OFFSET;
    [field(2 * BITS), field(BITS), field(0)]
}

/// The entry of voxel key `k` in a dense table from voxel `lo` with `dims` voxels per axis
/// (which must hold it).
#[inline]
fn dense_index(k: u64, lo: &[i64; 3], dims: &[i64; 3]) -> usize {
    let v = unpack(k);
    let (x, y, z) = (v[0] - lo[0], v[1] - lo[1], v[2] - lo[2]);
    ((x * dims[1] + y) * dims[2] + z) as usize
}

/// Dense voxel tables up to this many voxels (the object's padded voxel box: 8 MiB of `u32`); an
/// object whose box grows beyond it is indexed by a hash map instead.
const DENSE_VOXELS: u64 = 1 << 21;

/// Where an object's voxels are: a dense table over its voxel box (grown with a margin as the
/// object grows), or a hash map of voxel keys for an object too large for a table.
#[derive(Clone, Debug)]
enum VoxelIndex {
    /// `slots[(x · dims[1] + y) · dims[2] + z]` = point index + 1 (0 = empty) for the voxel
    /// `lo + (x, y, z)`.
    Dense {
        lo: [i64; 3],
        dims: [i64; 3],
        slots: Vec<u32>,
    },
    Hashed(KeyMap<u32>),
}

/// An object's points: one per voxel (the running mean of what fell in it), indexed by voxel,
/// capped by bottom-k subsampling on `mix(key)` (deterministic, spatially uniform, and a dropped
/// voxel stays dropped, so a capped object stops growing in cost).
///
/// Why a dense table: an object is a few thousand voxels in a box of a few ten thousand, and a
/// table read is several times cheaper than a hash lookup — the association and the insertion
/// do one per segment point and neighbour voxel.
#[derive(Clone, Debug)]
pub(crate) struct VoxelCloud {
    index: VoxelIndex,
    /// The stored points, each with its voxel's point count.
    voxels: Vec<Voxel>,
    /// Packed voxel key of each point.
    pub keys: Vec<u64>,
    /// Voxels with `mix(key) > keep_max` are not stored (u64::MAX until the cap is first hit).
    keep_max: u64,
    /// Contains every stored point (may be slightly loose after running-mean updates).
    pub aabb: Aabb,
}

/// A stored point: the running mean of its voxel's points, and their number — one 16-byte
/// entry, so that a running-mean update reads and writes one cache line, not two (the objects'
/// points and tables are the mapper's largest working set: in cachegrind with a 2 MiB cache,
/// the insertion missed it 4.2 M times for 3.6 M points with two vectors, 3.2 M with one).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Voxel {
    pub p: [f32; 3],
    pub n: u32,
}

/// A point, or something holding one (query points of [`VoxelCloud::count_with_neighbour`] and
/// [`VoxelCloud::insert_all`]: a segment's points or another cloud's voxels).
pub(crate) trait AsPoint {
    fn point(&self) -> [f32; 3];
}

impl AsPoint for [f32; 3] {
    #[inline]
    fn point(&self) -> [f32; 3] {
        *self
    }
}

impl AsPoint for Voxel {
    #[inline]
    fn point(&self) -> [f32; 3] {
        self.p
    }
}

/// Neighbour voxels of a voxel (see [`neighbour_offsets`]): as index offsets and as packed-key
/// deltas, in the same order.
#[derive(Clone, Debug)]
pub(crate) struct Offsets {
    pub xyz: Vec<[i64; 3]>,
    pub delta: Vec<i64>,
}

impl VoxelCloud {
    /// An empty cloud.
    pub fn new() -> VoxelCloud {
        VoxelCloud {
            index: VoxelIndex::Dense {
                lo: [0; 3],
                dims: [0; 3],
                slots: Vec::new(),
            },
            voxels: Vec::new(),
            keys: Vec::new(),
            keep_max: u64::MAX,
            aabb: Aabb::EMPTY,
        }
    }

    pub fn len(&self) -> usize {
        self.voxels.len()
    }

    /// The stored points with their counts, in insertion order.
    pub fn voxels(&self) -> &[Voxel] {
        &self.voxels
    }

    /// The stored points, in insertion order.
    pub fn points(&self) -> impl ExactSizeIterator<Item = [f32; 3]> + '_ {
        self.voxels.iter().map(|v| v.p)
    }

    /// Whether the index holds every voxel of the box `[lo, hi]` (voxel indices): the hash map
    /// always, the dense table when the box lies in it.
    fn covers(&self, lo: [i64; 3], hi: [i64; 3]) -> bool {
        match &self.index {
            VoxelIndex::Dense { lo: t_lo, dims, .. } => {
                (0..3).all(|a| lo[a] >= t_lo[a] && hi[a] < t_lo[a] + dims[a])
            }
            VoxelIndex::Hashed(_) => true,
        }
    }

    /// Makes the dense table cover the voxels of `keys` (re-laid out with a margin), or switches
    /// to the hash map when that table would be too large.
    fn cover(&mut self, keys: &[u64]) {
        let (lo, dims) = match &self.index {
            VoxelIndex::Dense { lo, dims, .. } => (*lo, *dims),
            VoxelIndex::Hashed(_) => return,
        };
        let (mut need_lo, mut need_hi) = ([i64::MAX; 3], [i64::MIN; 3]);
        // Voxels the cap would reject need no slot.
        let capped = self.keep_max != u64::MAX;
        for &k in keys.iter().filter(|&&k| !capped || mix(k) <= self.keep_max) {
            let v = unpack(k);
            for a in 0..3 {
                need_lo[a] = need_lo[a].min(v[a]);
                need_hi[a] = need_hi[a].max(v[a]);
            }
        }
        if need_lo[0] > need_hi[0] {
            return;
        }
        if self.covers(need_lo, need_hi) {
            return;
        }
        if dims[0] > 0 {
            for a in 0..3 {
                need_lo[a] = need_lo[a].min(lo[a]);
                need_hi[a] = need_hi[a].max(lo[a] + dims[a] - 1);
            }
        }
        // A margin of 4 voxels + 1/8 of the extent on each side: a growing object re-lays its
        // table out a few times, not per segment.
        let mut new_lo = [0i64; 3];
        let mut new_dims = [0i64; 3];
        for a in 0..3 {
            let margin = 4 + (need_hi[a] - need_lo[a]) / 8;
            new_lo[a] = need_lo[a] - margin;
            new_dims[a] = need_hi[a] - need_lo[a] + 1 + 2 * margin;
        }
        let volume = (new_dims[0] as u64)
            .saturating_mul(new_dims[1] as u64)
            .saturating_mul(new_dims[2] as u64);
        self.index = if volume <= DENSE_VOXELS {
            // Zeros written, not `vec![0; n]`: a large zeroed allocation is fresh pages that
            // map the kernel's shared zero page until first written, and then every page's
            // first write (after the association has read it) is a copy-on-write fault with a
            // TLB shootdown across the mapper's threads — measured at several percent of the
            // mapping time on 2 cores.
            #[expect(
                clippy::slow_vector_initialization,
                reason = "the zeros must be written (see above)"
            )]
            let slots = {
                let mut v = Vec::with_capacity(volume as usize);
                v.resize(volume as usize, 0);
                v
            };
            VoxelIndex::Dense {
                lo: new_lo,
                dims: new_dims,
                slots,
            }
        } else {
            VoxelIndex::Hashed(KeyMap::default())
        };
        for i in 0..self.keys.len() {
            let k = self.keys[i];
            self.set(k, i as u32);
        }
    }

    /// Records point `i` for voxel key `k` (which the table covers).
    fn set(&mut self, k: u64, i: u32) {
        match &mut self.index {
            VoxelIndex::Dense { lo, dims, slots } => {
                slots[dense_index(k, lo, dims)] = i + 1;
            }
            VoxelIndex::Hashed(h) => {
                h.insert(k, i);
            }
        }
    }

    /// Empties the dense table's entry of voxel key `k` (which the table covers).
    fn set_empty(&mut self, k: u64) {
        if let VoxelIndex::Dense { lo, dims, slots } = &mut self.index {
            slots[dense_index(k, lo, dims)] = 0;
        }
    }

    /// Inserts (re-downsamples) points with their packed voxel keys, then applies the cap.
    pub fn insert_all(&mut self, points: &[impl AsPoint], keys: &[u64], cap: usize) {
        self.insert_all_within(points, keys, None, cap);
    }

    /// [`VoxelCloud::insert_all`] given, optionally, a box `[lo, hi]` of voxel indices holding
    /// every key's voxel: when the table covers it already, the keys need no pass to find their
    /// box (the usual case: an object seen again). The result does not depend on the box.
    pub fn insert_all_within(
        &mut self,
        points: &[impl AsPoint],
        keys: &[u64],
        voxel_box: Option<([i64; 3], [i64; 3])>,
        cap: usize,
    ) {
        if !voxel_box.is_some_and(|(lo, hi)| self.covers(lo, hi)) {
            self.cover(keys);
        }
        // Before the cap is first hit every voxel passes it: no `mix` per point.
        let keep_max = self.keep_max;
        let capped = keep_max != u64::MAX;
        let (voxels, stored, aabb) = (&mut self.voxels, &mut self.keys, &mut self.aabb);
        // The running mean of voxel `i`, or a new voxel; `slot` is its index entry. (A function
        // inlined by force: as a closure it was a call per point.)
        #[inline(always)]
        fn add_to(
            (voxels, stored, aabb): (&mut Vec<Voxel>, &mut Vec<u64>, &mut Aabb),
            p: [f32; 3],
            k: u64,
            slot: &mut u32,
        ) {
            if *slot != 0 {
                let v = &mut voxels[(*slot - 1) as usize];
                v.n += 1;
                let w = 1.0 / v.n as f32;
                for a in 0..3 {
                    v.p[a] += (p[a] - v.p[a]) * w;
                }
            } else {
                voxels.push(Voxel { p, n: 1 });
                stored.push(k);
                *slot = voxels.len() as u32;
                aabb.grow_finite(p);
            }
        }
        let mut add = |p: [f32; 3], k: u64, slot: &mut u32| {
            add_to((&mut *voxels, &mut *stored, &mut *aabb), p, k, slot)
        };
        // One match on the index for all points (not one per point).
        match &mut self.index {
            VoxelIndex::Dense { lo, dims, slots } => {
                let (lo, dims) = (*lo, *dims);
                for (p, &k) in points.iter().zip(keys) {
                    if capped && mix(k) > keep_max {
                        continue;
                    }
                    // `cover` (or the caller's box) made the table hold every voxel that passes
                    // the cap.
                    debug_assert!(
                        (0..3).all(|a| (0..dims[a]).contains(&(unpack(k)[a] - lo[a]))),
                        "voxel {:?} outside the table (a voxel box that misses a key)",
                        unpack(k)
                    );
                    add(p.point(), k, &mut slots[dense_index(k, &lo, &dims)]);
                }
            }
            VoxelIndex::Hashed(h) => {
                for (p, &k) in points.iter().zip(keys) {
                    if capped && mix(k) > keep_max {
                        continue;
                    }
                    let mut slot = h.get(&k).map_or(0, |&i| i + 1);
                    let new = slot == 0;
                    add(p.point(), k, &mut slot);
                    if new {
                        h.insert(k, slot - 1);
                    }
                }
            }
        }
        if self.voxels.len() > cap {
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
        // Compacted in place, in order; each stored voxel's entry renumbered or emptied, which
        // leaves the dense table as clearing it and re-inserting would, without writing all
        // of it (it is mostly empty).
        if let VoxelIndex::Hashed(h) = &mut self.index {
            h.clear();
        }
        let mut kept = 0;
        for i in 0..self.voxels.len() {
            let k = self.keys[i];
            if mix(k) <= self.keep_max {
                self.set(k, kept as u32);
                self.voxels[kept] = self.voxels[i];
                self.keys[kept] = k;
                kept += 1;
            } else {
                self.set_empty(k);
            }
        }
        self.voxels.truncate(kept);
        self.keys.truncate(kept);
        let mut aabb = Aabb::EMPTY;
        for v in &self.voxels {
            aabb.grow(v.p);
        }
        self.aabb = aabb;
    }

    /// Number of `query` points (with packed voxel keys `query_keys`) with a stored point within
    /// `delta` (paper §III-A's `a(S_m, S_n)`), looking only at the voxels that can hold one
    /// (`offsets`, within `delta`). Stops early, returning a value `< needed`, once `needed`
    /// can no longer be reached, or returning `enough` once it is reached.
    pub fn count_with_neighbour(
        &self,
        query: &[impl AsPoint],
        query_keys: &[u64],
        delta_m: f32,
        offsets: &Offsets,
        needed: usize,
        enough: usize,
    ) -> usize {
        let d2 = delta_m * delta_m;
        let near = |p: &[f32; 3], j: u32| {
            let q = self.voxels[j as usize].p;
            let (dx, dy, dz) = (p[0] - q[0], p[1] - q[1], p[2] - q[2]);
            dx * dx + dy * dy + dz * dz <= d2
        };
        // The loop over the query points, given whether a point (in the box) has a hit; each
        // index calls it with its own test, so the index is matched once per call, not per
        // point. Stops when `needed` is out of reach or `enough` is reached.
        #[inline(always)]
        fn count_hits(
            query: &[impl AsPoint],
            query_keys: &[u64],
            in_box: impl Fn(&[f32; 3]) -> bool,
            (needed, enough): (usize, usize),
            hit: impl Fn(&[f32; 3], u64) -> bool,
        ) -> usize {
            let (n, mut count) = (query.len(), 0usize);
            for (i, (p, &k)) in query.iter().zip(query_keys).enumerate() {
                if count + (n - i) < needed || count >= enough {
                    return count;
                }
                let p = &p.point();
                if in_box(p) {
                    count += usize::from(hit(p, k));
                }
            }
            count
        }
        let in_box = |p: &[f32; 3]| self.aabb.contains_within(*p, delta_m);
        let stops = (needed, enough);
        // offsets[0] is the point's own voxel: the usual hit, tried first.
        match &self.index {
            VoxelIndex::Dense { lo, dims, slots } => {
                let (lo, dims) = (*lo, *dims);
                count_hits(query, query_keys, in_box, stops, |p, k| {
                    let v = unpack(k);
                    offsets.xyz.iter().any(|o| {
                        let (x, y, z) = (
                            v[0] + o[0] - lo[0],
                            v[1] + o[1] - lo[1],
                            v[2] + o[2] - lo[2],
                        );
                        // One unsigned compare per axis covers both ends.
                        (x as u64) < dims[0] as u64
                            && (y as u64) < dims[1] as u64
                            && (z as u64) < dims[2] as u64
                            && {
                                let s = slots[((x * dims[1] + y) * dims[2] + z) as usize];
                                s != 0 && near(p, s - 1)
                            }
                    })
                })
            }
            VoxelIndex::Hashed(h) => count_hits(query, query_keys, in_box, stops, |p, k| {
                offsets
                    .delta
                    .iter()
                    .any(|d| h.get(&add_delta(k, *d)).is_some_and(|&j| near(p, j)))
            }),
        }
    }
}

/// The voxels within `reach` voxels of a voxel (a cube), its own first, then by distance (so
/// that hits are found early).
pub(crate) fn neighbour_offsets(reach: i64) -> Offsets {
    let mut v: Vec<(i64, i64, i64, i64)> = Vec::new();
    for dx in -reach..=reach {
        for dy in -reach..=reach {
            for dz in -reach..=reach {
                v.push((dx * dx + dy * dy + dz * dz, dx, dy, dz));
            }
        }
    }
    v.sort_unstable();
    Offsets {
        xyz: v.iter().map(|&(_, dx, dy, dz)| [dx, dy, dz]).collect(),
        delta: v
            .iter()
            .map(|&(_, dx, dy, dz)| offset_delta(dx, dy, dz))
            .collect(),
    }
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
    fn floor_small_matches_floor_below_2_pow_51() {
        let edge = 2f64.powi(51);
        let mut xs = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.5,
            2.5,
            -1.5,
            -2.5,
            1e-300,
            -1e-300,
            -1e-12,
            2.999_999_999_999_999_6,
            -2.000_000_000_000_000_4,
            edge - 1.0,
            edge - 0.5,
            -edge,
            -edge + 0.5,
        ];
        // Doubles next to integers, on both sides, over a wide range of magnitudes.
        let mut rng = 0x1234_5678_9abc_def0u64;
        for _ in 0..20_000 {
            rng = mix(rng);
            let k = (rng >> 40) as i64 - (1 << 23);
            let scale = 2f64.powi((rng & 31) as i32);
            let v = k as f64 * scale;
            xs.extend([v, v.next_up(), v.next_down(), v * 0.025 * 40.0]);
        }
        for x in xs.into_iter().filter(|x| x.abs() < edge) {
            assert_eq!(floor_small(x), x.floor() as i64, "{x:e}");
        }
    }

    #[test]
    fn key_of_rejects_nan_and_the_indices_pack_rejects() {
        let inv = 40.0;
        for p in [
            [f32::NAN, 0.0, 0.0],
            [0.0, f32::INFINITY, 0.0],
            [0.0, 0.0, f32::NEG_INFINITY],
            [1.0e6, 0.0, 0.0],
        ] {
            assert_eq!(key_of(p, inv), None, "{p:?}");
        }
        // At the edge of the range, key_of agrees with floor + pack.
        let lim = LIMIT as f64;
        for v in [
            lim - 1.0,
            lim - 0.5,
            lim,
            1.0 - lim,
            0.5 - lim,
            -lim,
            -12.3,
            7.9,
        ] {
            let x = (v / inv) as f32;
            let s = f64::from(x) * inv;
            let want = pack(s.floor() as i64, 0, 0);
            assert_eq!(key_of([x, 0.0, 0.0], inv), want, "{v}");
        }
    }

    /// The downsample tells non-finite points from finite ones out of range (the mapper's two
    /// counts), and keeps the rest.
    #[test]
    fn downsample_counts_nonfinite_and_out_of_range_apart() {
        let points = [
            [0.01, 0.01, 0.01],
            [f32::NAN, 0.0, 0.0],
            [0.0, f32::INFINITY, 0.0],
            [1.0e6, 0.0, 0.0],
            [0.012, 0.011, 0.013],
            [0.0, 0.0, f32::NEG_INFINITY],
            [0.2, 0.0, 0.0],
        ];
        let mut scratch = DownsampleScratch::default();
        let (mut out, mut keys) = (Vec::new(), Vec::new());
        let (dropped, aabb) =
            scratch.downsample_iter(points.iter().copied(), 40.0, &mut out, &mut keys);
        assert_eq!(
            dropped,
            Dropped {
                nonfinite: 3,
                out_of_range: 1
            }
        );
        assert_eq!(out.len(), 2);
        assert_eq!(keys.len(), 2);
        assert_eq!(aabb.max[0], 0.2);
    }

    #[test]
    fn far_points_are_counted_not_wrapped() {
        let (out, oor) = voxel_downsample(&[[1.0e6, 0.0, 0.0], [0.0, 0.0, 0.0]], 0.025);
        assert_eq!((out.len(), oor), (1, 1));
    }

    #[test]
    fn neighbour_offsets_reach_across_axes() {
        let offs = neighbour_offsets(1);
        assert_eq!(offs.delta.len(), 27);
        assert_eq!((offs.delta[0], offs.xyz[0]), (0, [0, 0, 0]));
        let k = pack(-3, 5, 7).unwrap();
        let d = pack(-4, 6, 6).unwrap() as i64 - k as i64;
        let at = offs.delta.iter().position(|&x| x == d).unwrap();
        assert_eq!(offs.xyz[at], [-1, 1, -1]);
        assert_eq!(unpack(k), [-3, 5, 7]);
    }

    /// The dense table and the hash map (an object whose box is too large for a table) store
    /// one point per voxel and count neighbours as a brute-force search over the stored points.
    #[test]
    fn dense_and_hashed_indexes_agree_with_brute_force() {
        // A jittered 0.3 m block of points (a fixed LCG).
        let mut state = 12_345u64;
        let mut unit = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let block: Vec<[f32; 3]> = (0..600)
            .map(|_| [0.3 * unit(), 0.3 * unit(), 0.3 * unit()])
            .collect();
        let inv = 40.0;
        let keyed = |ps: &[[f32; 3]]| -> Vec<u64> {
            ps.iter()
                .map(|p| key_of(*p, inv).expect("in range"))
                .collect()
        };
        let query: Vec<[f32; 3]> = block
            .iter()
            .map(|p| [p[0] + 0.02, p[1], p[2] - 0.01])
            .collect();
        let query_keys = keyed(&query);
        let delta = 0.025f32;
        let offsets = neighbour_offsets(1);
        for far in [false, true] {
            let mut stored = block.clone();
            if far {
                // 500 m away: the box no longer fits a table.
                stored.push([500.0, 0.1, 0.1]);
            }
            let keys = keyed(&stored);
            let mut cloud = VoxelCloud::new();
            // In two halves: the second finds voxels of the first.
            let half = stored.len() / 2;
            cloud.insert_all(&stored[..half], &keys[..half], usize::MAX);
            cloud.insert_all(&stored[half..], &keys[half..], usize::MAX);
            assert_eq!(matches!(cloud.index, VoxelIndex::Hashed(_)), far);
            let distinct: std::collections::BTreeSet<u64> = keys.iter().copied().collect();
            assert_eq!(cloud.len(), distinct.len());
            assert!(
                cloud.len() < stored.len(),
                "some voxels hold several points"
            );
            let brute = query
                .iter()
                .filter(|q| {
                    cloud.points().any(|p| {
                        let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
                        d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= delta * delta
                    })
                })
                .count();
            assert!(brute > 100 && brute < query.len(), "{brute}");
            let counted =
                cloud.count_with_neighbour(&query, &query_keys, delta, &offsets, 0, usize::MAX);
            assert_eq!(counted, brute, "far = {far}");
        }
    }

    /// Inserting with a voxel box (the mapper's fast path when the table covers it) stores the
    /// same points as without one.
    #[test]
    fn insert_all_within_a_covering_box_equals_insert_all() {
        let inv = 40.0;
        let first: Vec<[f32; 3]> = (0..200)
            .map(|i| [(i % 20) as f32 * 0.013, (i / 20) as f32 * 0.017, 0.05])
            .collect();
        let again: Vec<[f32; 3]> = first.iter().map(|p| [p[0] + 0.004, p[1], p[2]]).collect();
        let keys = |ps: &[[f32; 3]]| -> Vec<u64> {
            ps.iter()
                .map(|p| key_of(*p, inv).expect("in range"))
                .collect()
        };
        let (k1, k2) = (keys(&first), keys(&again));
        let voxel_box = |ks: &[u64]| {
            let (mut lo, mut hi) = ([i64::MAX; 3], [i64::MIN; 3]);
            for v in ks.iter().map(|&k| unpack(k)) {
                for a in 0..3 {
                    lo[a] = lo[a].min(v[a]);
                    hi[a] = hi[a].max(v[a]);
                }
            }
            (lo, hi)
        };
        let mut plain = VoxelCloud::new();
        plain.insert_all(&first, &k1, usize::MAX);
        plain.insert_all(&again, &k2, usize::MAX);
        let mut boxed = VoxelCloud::new();
        boxed.insert_all_within(&first, &k1, Some(voxel_box(&k1)), usize::MAX);
        // The table laid out for `first` covers `again` (its margin): the keys' pass is skipped.
        assert!(boxed.covers(voxel_box(&k2).0, voxel_box(&k2).1));
        boxed.insert_all_within(&again, &k2, Some(voxel_box(&k2)), usize::MAX);
        assert_eq!(boxed.voxels, plain.voxels);
        assert_eq!(boxed.keys, plain.keys);
    }

    #[test]
    fn cap_keeps_exactly_cap_points() {
        let pts: Vec<[f32; 3]> = (0..200)
            .map(|i| [i as f32 * 0.03 + 0.001, 0.001, 0.001])
            .collect();
        let keys: Vec<u64> = pts.iter().map(|p| key_of(*p, 40.0).unwrap()).collect();
        let mut c = VoxelCloud::new();
        c.insert_all(&pts, &keys, 50);
        assert_eq!(c.len(), 45);
        // Re-inserting the same points does not grow it past the cap.
        c.insert_all(&pts, &keys, 50);
        assert_eq!(c.len(), 45);
        // The table holds exactly the kept voxels (the dropped ones' entries emptied, the kept
        // ones' renumbered).
        let VoxelIndex::Dense { lo, dims, slots } = &c.index else {
            panic!("a small cloud has a dense table");
        };
        assert_eq!(slots.iter().filter(|&&s| s != 0).count(), c.len());
        for (i, k) in c.keys.iter().enumerate() {
            assert_eq!(slots[dense_index(*k, lo, dims)], i as u32 + 1);
        }
    }
}
