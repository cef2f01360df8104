//! A map from objects fused elsewhere (design.md §1: "an existing map becomes a graph"): each
//! object handed in whole — its points, feature, label, caption and detection count — as another
//! mapper (ConceptGraphs, a hand-made scene) produced it, checked and shaped into the
//! [`MapResult`] the scene graph (§III-B) and the path graph (§III-C) read.

use super::config::{MapError, MapperConfig};
use super::result::{FrameVisibility, FusedObject, MapResult, MapStats, point_summary};
use super::structure::StructureMap;
use super::voxel::voxel_downsample;
use crate::ObjectId;
use crate::recording::Pose3;
use nalgebra::{Matrix3, Vector3};

/// One object handed in whole (world frame, metres), borrowed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GivenObject<'a> {
    /// The object's points (m, world frame): at least one, all finite.
    pub points: &'a [[f32; 3]],
    /// Its feature (e.g. CLIP), of the map's one dimension, finite and not zero;
    /// L2-normalised on the way in.
    pub feature: &'a [f32],
    /// Its label (class name); may be empty.
    pub label: &'a str,
    /// Its caption; may be empty.
    pub caption: &'a str,
    /// How many detections were fused into it (≥ 1).
    pub detection_count: u32,
}

/// What is wrong with a [`GivenObject`] list. Each names the object by its position.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GivenObjectsError {
    /// No object at all: a map needs one.
    #[error("no objects: a map needs at least one")]
    Empty,
    /// An object without points.
    #[error("object {index}: no points (an object needs at least one)")]
    NoPoints {
        /// Position in the list.
        index: usize,
    },
    /// A NaN or infinite coordinate.
    #[error("object {index}: point {point} is not finite ({value:?})")]
    NonFinitePoint {
        /// Position in the list.
        index: usize,
        /// The point's position in the object's points.
        point: usize,
        /// The point.
        value: [f32; 3],
    },
    /// A point beyond the voxel grid's range (±26 km at 2.5 cm).
    #[error("object {index}: point {point} ({value:?}) is out of range (beyond ±26 km?)")]
    OutOfRange {
        /// Position in the list.
        index: usize,
        /// The point's position in the object's points.
        point: usize,
        /// The point.
        value: [f32; 3],
    },
    /// A feature of another dimension than the first object's.
    #[error(
        "object {index}: feature has {len} values, object 0's has {dim} (one dimension per map)"
    )]
    FeatureDim {
        /// Position in the list.
        index: usize,
        /// Its length.
        len: usize,
        /// The map's dimension (object 0's).
        dim: usize,
    },
    /// An empty, zero or non-finite feature.
    #[error("object {index}: feature {reason}")]
    BadFeature {
        /// Position in the list.
        index: usize,
        /// What is wrong (`"is empty"`, `"is all zeros"`, `"value 3 is not finite"`).
        reason: String,
    },
    /// A detection count of zero.
    #[error("object {index}: detection_count is 0 (an object was detected at least once)")]
    NoDetections {
        /// Position in the list.
        index: usize,
    },
    /// A trajectory position with a NaN or infinity.
    #[error("trajectory position {index} is not finite ({value:?})")]
    NonFiniteTrajectory {
        /// Position in the trajectory.
        index: usize,
        /// The position.
        value: [f64; 3],
    },
    /// A structure point with a NaN or infinity.
    #[error("structure point {index} is not finite ({value:?})")]
    NonFiniteStructure {
        /// Position in the structure points.
        index: usize,
        /// The point.
        value: [f32; 3],
    },
    /// The configuration is out of range.
    #[error(transparent)]
    Config(#[from] MapError),
}

impl MapResult {
    /// The map of objects fused elsewhere, as the mapper would have left them: each object's
    /// points voxel-downsampled at `config.voxel_size_m` (one point per voxel, the mean of its
    /// points, as [`MapResult::objects`] keeps them) and, past `config.max_object_points`, thinned
    /// to every k-th voxel in key order; centroid, axis-aligned box and volume from those points;
    /// the feature L2-normalised; ids in input order. Structure points (walls, floor: world
    /// frame) are kept one per `config.structure_voxel_m` voxel, as the mapper keeps them.
    /// Each trajectory position becomes a frame (index and stamp in order, 0.1 s apart, the base
    /// at the position with the world's orientation) that saw no object: the path graph's
    /// navigable region grows from these poses, so a map needs at least one on free floor to
    /// get a navigation graph.
    ///
    /// # Arguments
    /// - `objects`: the objects, in id order (at least one).
    /// - `structure_points`: points of walls and floor (m, world frame), possibly none.
    /// - `trajectory_m`: where the robot was (base positions, m, world frame), possibly none.
    /// - `config`: the mapper settings whose voxel sizes and point cap apply (validated).
    ///
    /// # Returns
    /// The map; its `stats` count the objects only (`objects`), nothing was mapped here.
    ///
    /// # Errors
    /// [`GivenObjectsError`], naming the object (by position) and what is wrong: no objects,
    /// an object without points or with a non-finite one, features of different dimensions or
    /// zero or not finite, a detection count of 0, a non-finite structure point, or a
    /// configuration out of range.
    ///
    /// # Complexity
    /// `O(n log n)` in the points (a sort of occupied voxels per object).
    ///
    /// # Example
    /// ```
    /// use opg_core::mapping::{GivenObject, MapResult, MapperConfig};
    /// let table = [[0.0f32, 0.0, 0.7], [1.0, 0.5, 0.7], [1.0, 0.0, 0.0]];
    /// let objects = [GivenObject { points: &table, feature: &[3.0, 4.0], label: "table",
    ///     caption: "a table", detection_count: 5 }];
    /// let map = MapResult::from_objects(&objects, &[], &[], &MapperConfig::default())?;
    /// assert_eq!(map.objects[0].feature, vec![0.6, 0.8]);
    /// assert_eq!(map.objects[0].bbox_max[0], 1.0);
    /// # Ok::<(), opg_core::mapping::GivenObjectsError>(())
    /// ```
    pub fn from_objects(
        objects: &[GivenObject<'_>],
        structure_points: &[[f32; 3]],
        trajectory_m: &[[f64; 3]],
        config: &MapperConfig,
    ) -> Result<MapResult, GivenObjectsError> {
        config.validate()?;
        if objects.is_empty() {
            return Err(GivenObjectsError::Empty);
        }
        let dim = objects[0].feature.len();
        let mut out = Vec::with_capacity(objects.len());
        for (index, o) in objects.iter().enumerate() {
            out.push(given_object(index, o, dim, config)?);
        }
        if let Some((index, p)) = structure_points
            .iter()
            .enumerate()
            .find(|(_, p)| !p.iter().all(|v| v.is_finite()))
        {
            return Err(GivenObjectsError::NonFiniteStructure { index, value: *p });
        }
        if let Some((index, p)) = trajectory_m
            .iter()
            .enumerate()
            .find(|(_, p)| !p.iter().all(|v| v.is_finite()))
        {
            return Err(GivenObjectsError::NonFiniteTrajectory { index, value: *p });
        }
        let frames = trajectory_m
            .iter()
            .enumerate()
            .map(|(i, p)| FrameVisibility {
                frame_index: i as u32,
                stamp_ns: i as u64 * 100_000_000,
                world_from_base: Pose3 {
                    translation: *p,
                    ..Pose3::IDENTITY
                },
                object_ids: Vec::new(),
            })
            .collect();
        let mut structure = StructureMap::new(config.structure_voxel_m);
        let keys = structure.keys(&Matrix3::identity(), &Vector3::zeros(), structure_points);
        structure.insert(&keys);
        let stats = MapStats {
            objects: out.len() as u64,
            frames: trajectory_m.len() as u64,
            points_out_of_range_dropped: keys.dropped.out_of_range,
            ..MapStats::default()
        };
        Ok(MapResult {
            objects: out,
            frames,
            feature_dim: dim as u32,
            structure_points: structure.points(),
            stats,
        })
    }
}

fn given_object(
    index: usize,
    o: &GivenObject<'_>,
    dim: usize,
    config: &MapperConfig,
) -> Result<FusedObject, GivenObjectsError> {
    if o.points.is_empty() {
        return Err(GivenObjectsError::NoPoints { index });
    }
    if let Some((point, p)) = o
        .points
        .iter()
        .enumerate()
        .find(|(_, p)| !p.iter().all(|v| v.is_finite()))
    {
        return Err(GivenObjectsError::NonFinitePoint {
            index,
            point,
            value: *p,
        });
    }
    if o.feature.len() != dim {
        return Err(GivenObjectsError::FeatureDim {
            index,
            len: o.feature.len(),
            dim,
        });
    }
    let bad = |reason: String| GivenObjectsError::BadFeature { index, reason };
    if o.feature.is_empty() {
        return Err(bad("is empty".into()));
    }
    if let Some(i) = o.feature.iter().position(|v| !v.is_finite()) {
        return Err(bad(format!("value {i} is not finite")));
    }
    let norm = o
        .feature
        .iter()
        .map(|&v| f64::from(v) * f64::from(v))
        .sum::<f64>()
        .sqrt();
    if norm == 0.0 || !norm.is_finite() {
        return Err(bad("is all zeros".into()));
    }
    if o.detection_count == 0 {
        return Err(GivenObjectsError::NoDetections { index });
    }
    let (mut pts, out_of_range) = voxel_downsample(o.points, config.voxel_size_m);
    if out_of_range > 0 || pts.is_empty() {
        // Points are finite (checked): the only ones dropped are out of the voxel keys' range.
        let r = config.voxel_size_m * f64::from(1u32 << 20);
        let point = o
            .points
            .iter()
            .position(|p| p.iter().any(|&v| f64::from(v).abs() >= r))
            .unwrap_or(0);
        return Err(GivenObjectsError::OutOfRange {
            index,
            point,
            value: o.points[point],
        });
    }
    let point_count = pts.len() as u64;
    if pts.len() > config.max_object_points {
        let step = pts.len().div_ceil(config.max_object_points);
        pts = pts.into_iter().step_by(step).collect();
    }
    let (centroid, lo, hi, volume_m3) = point_summary(&pts);
    Ok(FusedObject {
        id: ObjectId(index as u32),
        centroid,
        bbox_min: lo,
        bbox_max: hi,
        volume_m3,
        feature: o
            .feature
            .iter()
            .map(|&v| (f64::from(v) / norm) as f32)
            .collect(),
        label: o.label.to_string(),
        caption: o.caption.to_string(),
        point_count,
        detection_count: o.detection_count,
        points: pts,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fused::FusedFile;

    fn cube(at: [f32; 3], side: f32, n: usize) -> Vec<[f32; 3]> {
        let mut v = Vec::new();
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let s = side / (n - 1) as f32;
                    v.push([
                        at[0] + i as f32 * s,
                        at[1] + j as f32 * s,
                        at[2] + k as f32 * s,
                    ]);
                }
            }
        }
        v
    }

    fn object<'a>(points: &'a [[f32; 3]], feature: &'a [f32]) -> GivenObject<'a> {
        GivenObject {
            points,
            feature,
            label: "box",
            caption: "a box",
            detection_count: 2,
        }
    }

    #[test]
    fn objects_become_a_valid_map() {
        let a = cube([0.0, 0.0, 0.0], 0.5, 11);
        let b = cube([2.0, 1.0, 0.5], 0.2, 5);
        let fa = [1.0, 1.0, 0.0];
        let fb = [0.0, 0.0, 2.0];
        let floor: Vec<[f32; 3]> = (0..40)
            // Voxel centres of the 5 cm structure grid: one point per voxel.
            .flat_map(|i| {
                (0..40).map(move |j| [(i as f32 + 0.5) * 0.05, (j as f32 + 0.5) * 0.05, 0.025])
            })
            .collect();
        let map = MapResult::from_objects(
            &[object(&a, &fa), object(&b, &fb)],
            &floor,
            &[[1.0, 1.0, 0.0]],
            &MapperConfig::default(),
        )
        .unwrap();
        assert_eq!(map.frames.len(), 1);
        assert_eq!(map.frames[0].world_from_base.translation, [1.0, 1.0, 0.0]);
        assert_eq!(map.objects.len(), 2);
        assert_eq!(map.feature_dim, 3);
        assert_eq!(map.objects[1].id, ObjectId(1));
        let o = &map.objects[0];
        assert!((o.feature[0] - std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-6);
        for a in 0..3 {
            assert!((o.centroid[a] - 0.25).abs() < 0.02, "{:?}", o.centroid);
            assert!(o.bbox_min[a] <= o.bbox_max[a]);
        }
        assert!((o.volume_m3 - 0.125).abs() < 0.03, "{}", o.volume_m3);
        assert_eq!(map.objects[1].feature, vec![0.0, 0.0, 1.0]);
        assert_eq!(map.structure_points.len(), 1600);
        assert_eq!(map.stats.objects, 2);
        // The fused file takes it as it is, and reads it back equal.
        let file = FusedFile {
            source: "given".into(),
            mapper_config_json: "{}".into(),
            result: map,
        };
        let bytes = file.to_bytes().unwrap();
        assert_eq!(FusedFile::from_bytes(&bytes).unwrap(), file);
    }

    #[test]
    fn points_are_capped_deterministically() {
        let a = cube([0.0, 0.0, 0.0], 1.0, 21);
        let f = [1.0];
        let cfg = MapperConfig {
            max_object_points: 100,
            ..MapperConfig::default()
        };
        let one = MapResult::from_objects(&[object(&a, &f)], &[], &[], &cfg).unwrap();
        let two = MapResult::from_objects(&[object(&a, &f)], &[], &[], &cfg).unwrap();
        assert_eq!(one, two);
        assert!(one.objects[0].points.len() <= 100);
        assert_eq!(one.objects[0].point_count, 21 * 21 * 21);
    }

    #[test]
    fn bad_input_is_named() {
        let cfg = MapperConfig::default();
        let p = [[0.0f32, 0.0, 0.0]];
        let f = [1.0f32, 0.0];
        let err = |objects: &[GivenObject<'_>]| {
            MapResult::from_objects(objects, &[], &[], &cfg)
                .unwrap_err()
                .to_string()
        };
        assert_eq!(err(&[]), "no objects: a map needs at least one");
        assert!(err(&[object(&p, &f), object(&[], &f)]).starts_with("object 1: no points"));
        let nan = [[0.0f32, f32::NAN, 0.0]];
        assert!(err(&[object(&nan, &f)]).starts_with("object 0: point 0 is not finite"));
        assert!(
            err(&[object(&p, &f), object(&p, &[1.0])])
                .starts_with("object 1: feature has 1 values, object 0's has 2")
        );
        assert_eq!(
            err(&[object(&p, &[0.0, 0.0])]),
            "object 0: feature is all zeros"
        );
        assert_eq!(
            err(&[object(&p, &[f32::INFINITY, 0.0])]),
            "object 0: feature value 0 is not finite"
        );
        assert!(err(&[object(&[], &[])]).contains("no points"));
        let none = GivenObject {
            detection_count: 0,
            ..object(&p, &f)
        };
        assert!(err(&[none]).contains("detection_count is 0"));
        let far = [[1e9f32, 0.0, 0.0]];
        assert!(err(&[object(&far, &f)]).contains("out of range"));
        let e = MapResult::from_objects(&[object(&p, &f)], &[[f32::NAN, 0.0, 0.0]], &[], &cfg)
            .unwrap_err();
        assert!(e.to_string().starts_with("structure point 0 is not finite"));
        let e = MapResult::from_objects(&[object(&p, &f)], &[], &[[0.0, f64::NAN, 0.0]], &cfg)
            .unwrap_err();
        assert!(
            e.to_string()
                .starts_with("trajectory position 0 is not finite")
        );
        let bad_cfg = MapperConfig {
            voxel_size_m: 0.0,
            ..MapperConfig::default()
        };
        assert!(MapResult::from_objects(&[object(&p, &f)], &[], &[], &bad_cfg).is_err());
    }
}
