//! Structure points (walls, floor) accumulated in the world frame for the scene graph's occupancy
//! grid (design.md §4.2). Mapping does not use them; the mapper keeps them so that a fused file
//! holds everything `opg build` needs.

use std::collections::{BTreeSet, HashSet};
use std::hash::BuildHasherDefault;

use nalgebra::{Matrix3, Vector3};

use super::voxel::{KeyHasher, floor_i64, pack};

/// A set of occupied voxels (world frame, odometry), one entry per voxel however often it is
/// seen: memory is bounded by the surface mapped, not by the recording's length.
///
/// Voxel indices within the packed keys' range (±2^20 voxels, ±52 km at 5 cm) live in a hash
/// set of packed `u64` keys with the one-multiply [`KeyHasher`] (a frame adds ~10³ points, so
/// this is on the mapper's per-frame path); the rest (far, but still within `i32`) in an
/// ordered set. Neither is iterated into output unsorted.
#[derive(Clone, Debug)]
pub(crate) struct StructureMap {
    voxel_m: f64,
    inv_voxel: f64,
    voxels: HashSet<u64, BuildHasherDefault<KeyHasher>>,
    far: BTreeSet<[i32; 3]>,
}

/// What adding one frame's structure points dropped.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct StructureDropped {
    /// NaN or infinite coordinates.
    pub nonfinite: u64,
    /// Finite, but beyond the voxel keys' range.
    pub out_of_range: u64,
}

/// One frame's structure points as voxel keys ([`StructureMap::keys`]): pure, so frames can be
/// keyed in parallel and inserted later in any order (a set).
#[derive(Clone, Debug, Default)]
pub(crate) struct StructureKeys {
    /// Packed keys (a run of equal keys collapsed to one).
    packed: Vec<u64>,
    /// Voxels outside the packed range.
    far: Vec<[i32; 3]>,
    /// What was dropped.
    pub dropped: StructureDropped,
}

impl StructureMap {
    /// An empty map with cubic voxels of `voxel_m` (checked > 0 by the config).
    pub(crate) fn new(voxel_m: f64) -> StructureMap {
        StructureMap {
            voxel_m,
            inv_voxel: 1.0 / voxel_m,
            voxels: HashSet::default(),
            far: BTreeSet::new(),
        }
    }

    /// The voxels of points in the camera optical frame, `point_in_world = R · p + t`.
    ///
    /// Complexity: O(n), no allocation beyond the output.
    pub(crate) fn keys(
        &self,
        rotation: &Matrix3<f64>,
        translation: &Vector3<f64>,
        points_in_camera: &[[f32; 3]],
    ) -> StructureKeys {
        let mut out = StructureKeys {
            packed: Vec::with_capacity(points_in_camera.len()),
            ..StructureKeys::default()
        };
        let limit = i64::from(i32::MAX) - 1;
        for p in points_in_camera {
            if !p.iter().all(|v| v.is_finite()) {
                out.dropped.nonfinite += 1;
                continue;
            }
            let p = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            let w = rotation * p + translation;
            // `floor_i64` equals `floor` then a cast; w is finite (finite p, unit R, finite t).
            let k = [w.x, w.y, w.z].map(|v| floor_i64(v * self.inv_voxel));
            if k.iter().any(|v| v.abs() > limit) {
                out.dropped.out_of_range += 1;
                continue;
            }
            match pack(k[0], k[1], k[2]) {
                // Neighbouring pixels often share a voxel: a repeat of the last key is skipped.
                Some(key) => {
                    if out.packed.last() != Some(&key) {
                        out.packed.push(key);
                    }
                }
                None => out.far.push([k[0] as i32, k[1] as i32, k[2] as i32]),
            }
        }
        out
    }

    /// Adds keys from [`StructureMap::keys`] (of a map with the same voxel size).
    pub(crate) fn insert(&mut self, keys: &StructureKeys) {
        self.voxels.extend(keys.packed.iter().copied());
        self.far.extend(keys.far.iter().copied());
    }

    /// Adds points in the camera optical frame, `point_in_world = R · p + t`.
    #[cfg(test)]
    pub(crate) fn add(
        &mut self,
        rotation: &Matrix3<f64>,
        translation: &Vector3<f64>,
        points_in_camera: &[[f32; 3]],
    ) -> StructureDropped {
        let k = self.keys(rotation, translation, points_in_camera);
        self.insert(&k);
        k.dropped
    }

    /// The voxel centres (m, world frame), sorted by voxel key (x, then y, then z), so the
    /// output does not depend on hashing.
    pub(crate) fn points(&self) -> Vec<[f32; 3]> {
        let mut keys: Vec<[i32; 3]> = self
            .voxels
            .iter()
            .map(|&k| unpack(k))
            .chain(self.far.iter().copied())
            .collect();
        keys.sort_unstable();
        keys.into_iter()
            .map(|k| k.map(|v| ((f64::from(v) + 0.5) * self.voxel_m) as f32))
            .collect()
    }
}

/// The voxel indices of a key from [`pack`].
fn unpack(k: u64) -> [i32; 3] {
    let field = |shift: u32| ((k >> shift) & ((1 << super::voxel::BITS) - 1)) as i64;
    let off = super::voxel::OFFSET;
    [
        (field(2 * super::voxel::BITS) - off) as i32,
        (field(super::voxel::BITS) - off) as i32,
        (field(0) - off) as i32,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn far_voxels_and_packed_voxels_sort_together() {
        let mut s = StructureMap::new(1.0);
        let (r, t) = (Matrix3::identity(), Vector3::zeros());
        // 3e6 voxels is beyond the packed range (±2^20) but within i32.
        let d = s.add(
            &r,
            &t,
            &[
                [3.0e6, 0.5, 0.5],
                [-2.5, 7.5, -1.5],
                [-3.0e6, 0.0, 0.0],
                [-2.5, 7.5, -1.5],
            ],
        );
        assert_eq!(d, StructureDropped::default());
        let pts = s.points();
        assert_eq!(pts.len(), 3, "{pts:?}");
        assert_eq!(pts[0], [-3.0e6 + 0.5, 0.5, 0.5]);
        assert_eq!(pts[1], [-2.5, 7.5, -1.5]);
        assert_eq!(pts[2], [3.0e6 + 0.5, 0.5, 0.5]);
        assert_eq!(unpack(pack(-5, 0, 1_000_000).unwrap()), [-5, 0, 1_000_000]);
    }

    #[test]
    fn one_entry_per_voxel_in_world_frame_sorted() {
        let mut s = StructureMap::new(0.05);
        // Camera at (1.01, 2.01, 0.01) (inside voxels, away from their faces) looking along world +x (optical z → world x).
        let r = Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
        let t = Vector3::new(1.01, 2.01, 0.01);
        let d = s.add(
            &r,
            &t,
            &[
                [0.0, 0.0, 2.0],
                [0.001, 0.001, 2.001],
                [f32::NAN, 0.0, 1.0],
                [0.0, 0.0, 1e30],
            ],
        );
        assert_eq!(
            d,
            StructureDropped {
                nonfinite: 1,
                out_of_range: 1
            }
        );
        s.add(&r, &t, &[[0.0, -1.0, 0.5]]);
        let pts = s.points();
        assert_eq!(pts.len(), 2, "{pts:?}");
        // (1.51, 2.01, 1.01) then (3.01, 2.01, 0.01), sorted by x key.
        assert!(
            (pts[0][0] - 1.525).abs() < 1e-6 && (pts[0][2] - 1.025).abs() < 1e-6,
            "{pts:?}"
        );
        assert!(
            (pts[1][0] - 3.025).abs() < 1e-6 && (pts[1][1] - 2.025).abs() < 1e-6,
            "{pts:?}"
        );
    }
}
