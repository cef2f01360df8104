//! Structure points (walls, floor) accumulated in the world frame for the scene graph's occupancy
//! grid (design.md §4.2). Mapping does not use them; the mapper keeps them so that a fused file
//! holds everything `opg build` needs.

use std::collections::HashSet;

use nalgebra::{Matrix3, Vector3};

/// A set of occupied voxels (world frame, odometry), one entry per voxel however often it is
/// seen: memory is bounded by the surface mapped, not by the recording's length.
#[derive(Clone, Debug)]
pub(crate) struct StructureMap {
    voxel_m: f64,
    inv_voxel: f64,
    voxels: HashSet<[i32; 3]>,
}

/// What adding one frame's structure points dropped.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct StructureDropped {
    /// NaN or infinite coordinates.
    pub nonfinite: u64,
    /// Finite, but beyond the voxel keys' range.
    pub out_of_range: u64,
}

impl StructureMap {
    /// An empty map with cubic voxels of `voxel_m` (checked > 0 by the config).
    pub(crate) fn new(voxel_m: f64) -> StructureMap {
        StructureMap {
            voxel_m,
            inv_voxel: 1.0 / voxel_m,
            voxels: HashSet::new(),
        }
    }

    /// Adds points in the camera optical frame, `point_in_world = R · p + t`.
    pub(crate) fn add(
        &mut self,
        rotation: &Matrix3<f64>,
        translation: &Vector3<f64>,
        points_in_camera: &[[f32; 3]],
    ) -> StructureDropped {
        let mut dropped = StructureDropped::default();
        let limit = f64::from(i32::MAX) - 1.0;
        for p in points_in_camera {
            if !p.iter().all(|v| v.is_finite()) {
                dropped.nonfinite += 1;
                continue;
            }
            let p = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            let w = rotation * p + translation;
            let k = w.map(|v| (v * self.inv_voxel).floor());
            if k.iter().any(|v| v.abs() > limit) {
                dropped.out_of_range += 1;
                continue;
            }
            self.voxels.insert([k.x as i32, k.y as i32, k.z as i32]);
        }
        dropped
    }

    /// The voxel centres (m, world frame), sorted by voxel key (x, then y, then z), so the
    /// output does not depend on hashing.
    pub(crate) fn points(&self) -> Vec<[f32; 3]> {
        let mut keys: Vec<[i32; 3]> = self.voxels.iter().copied().collect();
        keys.sort_unstable();
        keys.into_iter()
            .map(|k| k.map(|v| ((f64::from(v) + 0.5) * self.voxel_m) as f32))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
