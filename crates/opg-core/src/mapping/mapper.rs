//! The mapper: segment cleaning, association, fusion, post-merge and the final vote.

use std::collections::BTreeMap;

use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

use super::cluster::{ClusterScratch, Kept};
use super::config::{MapError, MapperConfig, OverlapNorm};
use super::index::AabbGrid;
use super::input::{SegmentView, Segments};
use super::result::{FrameVisibility, FusedObject, MapResult, MapStats, point_summary};
use super::structure::{StructureKeys, StructureMap};
use super::voxel::{
    Aabb, AsPoint, DownsampleScratch, Offsets, VoxelCloud, floor_i64, key_of, neighbour_offsets,
};
use crate::ObjectId;
use crate::hooks::{HookError, HookKind};
use crate::recording::{Frame, Pose3};

/// One frame as the mapper takes it (borrowed): the odometry poses, the segments and the
/// structure points (not associated; accumulated into [`MapResult::structure_points`] for the
/// scene graph's occupancy grid).
#[derive(Clone, Copy, Debug)]
pub struct FrameInput<'a> {
    /// The recording's frame index (named in errors and in the visibility log).
    pub index: u32,
    /// Time stamp (ns).
    pub stamp_ns: u64,
    /// Camera pose from odometry, `world_from_camera`.
    pub world_from_camera: &'a Pose3,
    /// Base pose from odometry, `world_from_base` (copied to the visibility log).
    pub world_from_base: &'a Pose3,
    /// The segments, points in the camera optical frame, read in place.
    pub segments: Segments<'a>,
    /// Structure points (walls, floor) in the camera optical frame.
    pub structure_points_in_camera: &'a [[f32; 3]],
}

impl<'a> From<&'a Frame> for FrameInput<'a> {
    fn from(f: &'a Frame) -> Self {
        FrameInput {
            index: f.index,
            stamp_ns: f.stamp_ns,
            world_from_camera: &f.world_from_camera,
            world_from_base: &f.world_from_base_odom,
            segments: Segments::Recorded(&f.segments),
            structure_points_in_camera: &f.structure_points_in_camera,
        }
    }
}

/// What a [`CaptionHook`] sees of one final object: its votes, strongest first.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectVotes {
    /// The object's final id.
    pub id: ObjectId,
    /// `(label, Σ confidence)` over the object's detections, strongest first (ties by label).
    pub label_votes: Vec<(String, f64)>,
    /// `(caption, Σ confidence)`, strongest first (ties by caption).
    pub caption_votes: Vec<(String, f64)>,
    /// Detections fused.
    pub detection_count: u32,
    /// Centroid (m, world).
    pub centroid: [f64; 3],
    /// Axis-aligned box of its points, lower corner (m, world).
    pub bbox_min: [f64; 3],
    /// Upper corner (m, world).
    pub bbox_max: [f64; 3],
    /// The segments fused into it, `(frame index, segment index in that frame)`, in feeding
    /// order: where the caller can find its image crops (a VLM captioner's input).
    pub observations: Vec<(u32, u32)>,
}

/// A label and caption supplied by a hook.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct HookCaption {
    /// The label.
    pub label: String,
    /// The caption.
    pub caption: String,
}

/// Supplies an object's label and caption (paper §III-A: a VLM over multi-view crops refined by
/// an LLM, supplied from Python; a hook, see [`crate::hooks`]). Called once per final object,
/// in id order.
pub trait CaptionHook: Send + Sync {
    /// The label and caption of the object, or `None` to keep the confidence-weighted vote, or
    /// the hook's failure, which stops [`Mapper::finish`] ([`MapError::Hook`]).
    fn caption(&self, votes: &ObjectVotes) -> Result<Option<HookCaption>, HookError>;
}

/// A segment after cleaning (world frame).
struct Cleaned {
    points: Vec<[f32; 3]>,
    /// Packed voxel key of each point (at the mapper's voxel size).
    keys: Vec<u64>,
    aabb: Aabb,
    /// A box of voxel indices holding every key's voxel (the box of `aabb` padded by one voxel:
    /// a voxel's mean, rounded to f32, may sit on its far face); `None` when there are no
    /// points.
    voxel_box: Option<([i64; 3], [i64; 3])>,
    nonfinite: u64,
    out_of_range: u64,
}

/// An object being built.
#[derive(Clone, Debug)]
struct Obj {
    cloud: VoxelCloud,
    /// Σ n_i f_i (paper eq. 1, unnormalised).
    feature_sum: Vec<f64>,
    /// Σ n_i.
    point_count: u64,
    /// `feature_sum / ‖feature_sum‖`, for cosine by dot product.
    feature_unit: Vec<f32>,
    detections: u32,
    label_votes: BTreeMap<String, f64>,
    caption_votes: BTreeMap<String, f64>,
    /// `(frame index, segment index)` of each segment fused, in feeding order.
    observations: Vec<(u32, u32)>,
    alive: bool,
    /// Changed since the last post-merge pass.
    dirty: bool,
}

impl Obj {
    fn refresh_feature(&mut self) {
        let n = self.feature_sum.iter().map(|x| x * x).sum::<f64>().sqrt();
        let inv = if n > 0.0 { 1.0 / n } else { 0.0 };
        self.feature_unit.clear();
        self.feature_unit
            .extend(self.feature_sum.iter().map(|x| (x * inv) as f32));
    }
}

fn dot(a: &[f32], b: &[f32]) -> f64 {
    // Chunked f32 accumulation (vectorises), summed in a fixed order: deterministic.
    let mut acc = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut s: f64 = acc.iter().map(|v| f64::from(*v)).sum();
    for (x, y) in ra.iter().zip(rb) {
        s += f64::from(*x) * f64::from(*y);
    }
    s
}

/// The online mapper (paper §III-A, design.md §4.1). Feed frames with [`Mapper::add_frame`] (or
/// [`Mapper::add`]), then [`Mapper::finish`].
pub struct Mapper {
    config: MapperConfig,
    delta_m: f32,
    offsets: Offsets,
    /// Voxel offsets within δ_f (the fragment join's contact radius).
    fragment_offsets: Offsets,
    feature_dim: Option<usize>,
    objects: Vec<Obj>,
    /// Union-find parent over object ids (a merged object points at its survivor).
    parent: Vec<u32>,
    grid: AabbGrid,
    /// Per frame fed: (index, stamp, world_from_base, internal ids observed).
    visibility: Vec<(u32, u64, Pose3, Vec<u32>)>,
    structure: StructureMap,
    stats: MapStats,
    scratch: ScratchPool,
}

impl Mapper {
    /// A mapper with `config` (checked).
    pub fn new(config: MapperConfig) -> Result<Mapper, MapError> {
        config.validate()?;
        let delta = config.overlap_radius();
        let reach = (delta / config.voxel_size_m).ceil().max(1.0) as i64;
        Ok(Mapper {
            delta_m: delta as f32,
            offsets: neighbour_offsets(reach),
            fragment_offsets: neighbour_offsets(
                (config.fragment_radius_m / config.voxel_size_m)
                    .ceil()
                    .max(1.0) as i64,
            ),
            feature_dim: config.feature_dim.map(|d| d as usize),
            objects: Vec::new(),
            parent: Vec::new(),
            grid: AabbGrid::new(config.index_cell_m, delta as f32),
            visibility: Vec::new(),
            structure: StructureMap::new(config.structure_voxel_m),
            stats: MapStats::default(),
            scratch: ScratchPool::new(),
            config,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &MapperConfig {
        &self.config
    }

    /// Counts so far.
    pub fn stats(&self) -> &MapStats {
        &self.stats
    }

    /// Frames fed so far (the index the next frame must have, when fed from 0 on).
    pub fn frames_fed(&self) -> u32 {
        self.visibility.len() as u32
    }

    /// Objects currently alive (before the final post-merge and min-detections drop).
    pub fn live_objects(&self) -> usize {
        self.objects.iter().filter(|o| o.alive).count()
    }

    /// Feeds one recorded frame (see [`Mapper::add`]).
    pub fn add_frame(&mut self, frame: &Frame) -> Result<(), MapError> {
        self.add(FrameInput::from(frame))
    }

    /// Feeds one frame: validates it (on error the mapper is unchanged), cleans its segments in
    /// parallel, associates each with the objects mapped before this frame (in parallel), applies
    /// merges sequentially in segment order, and every `post_merge_every_frames` frames runs the
    /// post-merge pass.
    pub fn add(&mut self, frame: FrameInput<'_>) -> Result<(), MapError> {
        self.add_frames(std::slice::from_ref(&frame))
    }

    /// Feeds several frames, in order: the same result as [`Mapper::add`] on each in turn (on an
    /// error, the frames before the failing one have been fed and it and the rest have not),
    /// faster — the per-segment cleaning, which does not depend on the map, runs in parallel over
    /// batches of frames, and the cleaning of the next batch runs while the current one is
    /// associated and fused (a pipeline: the association's sequential part no longer leaves a
    /// core idle).
    pub fn add_frames(&mut self, frames: &[FrameInput<'_>]) -> Result<(), MapError> {
        let mut poses = Vec::with_capacity(frames.len());
        let mut error = None;
        for f in frames {
            match self.validate(f) {
                Ok(p) => poses.push(p),
                Err(e) => {
                    error = Some(e);
                    break;
                }
            }
        }
        let valid = &frames[..poses.len()];
        // Batches of whole frames, each with at least PIPELINE_SEGMENTS segments (the last
        // may have fewer).
        let mut batches: Vec<std::ops::Range<usize>> = Vec::new();
        let (mut start, mut segments) = (0, 0);
        for (i, f) in valid.iter().enumerate() {
            segments += f.segments.len();
            if segments >= PIPELINE_SEGMENTS || i + 1 - start >= PIPELINE_FRAMES {
                batches.push(start..i + 1);
                (start, segments) = (i + 1, 0);
            }
        }
        if start < valid.len() {
            batches.push(start..valid.len());
        }
        // The cleaning borrows only what does not change while frames are fused.
        let scratch = std::mem::take(&mut self.scratch);
        let cfg = self.config.clone();
        let structure = StructureMap::new(cfg.structure_voxel_m);
        let clean = |range: &std::ops::Range<usize>| {
            clean_frames(
                &valid[range.clone()],
                &poses[range.clone()],
                &cfg,
                &structure,
                &scratch,
            )
        };
        // The whole pipeline on one rayon worker: called from outside the pool (the usual
        // case), each `join` would otherwise be sent to the pool and waited for, per batch.
        rayon::scope(|_| {
            let mut ready = batches.first().map(clean);
            for (bi, range) in batches.iter().enumerate() {
                let Some(batch) = ready.take() else { break };
                let (next, ()) = rayon::join(
                    || batches.get(bi + 1).map(clean),
                    || {
                        for (f, (cleaned, features, keys)) in valid[range.clone()].iter().zip(batch)
                        {
                            self.apply_frame(f, cleaned, features, &keys);
                        }
                    },
                );
                ready = next;
            }
        });
        self.scratch = scratch;
        error.map_or(Ok(()), Err)
    }

    /// Associates and fuses one validated, cleaned frame (segment `i` of `frame` is
    /// `cleaned[i]`, with unit feature `features[i]`).
    fn apply_frame(
        &mut self,
        frame: &FrameInput<'_>,
        cleaned: Vec<Cleaned>,
        features: Vec<Vec<f32>>,
        structure_keys: &StructureKeys,
    ) {
        let matches: Vec<Option<u32>> = cleaned
            .par_iter()
            .zip(features.par_iter())
            .map(|(c, f)| self.best_match(c, f))
            .collect();
        let mut seen = Vec::new();
        for (si, (c, m)) in cleaned.into_iter().zip(matches).enumerate() {
            self.stats.segments_in += 1;
            self.stats.nonfinite_points_dropped += c.nonfinite;
            self.stats.points_out_of_range_dropped += c.out_of_range;
            if c.points.len() < self.config.min_segment_points {
                self.stats.segments_rejected += 1;
                continue;
            }
            let n = c.points.len() as u64;
            let id = match m {
                Some(id) => {
                    self.stats.merges += 1;
                    id
                }
                None => {
                    let id = self.objects.len() as u32;
                    let dim = features[si].len();
                    self.objects.push(Obj {
                        cloud: VoxelCloud::new(),
                        feature_sum: vec![0.0; dim],
                        point_count: 0,
                        feature_unit: Vec::with_capacity(dim),
                        detections: 0,
                        label_votes: BTreeMap::new(),
                        caption_votes: BTreeMap::new(),
                        observations: Vec::new(),
                        alive: true,
                        dirty: true,
                    });
                    self.parent.push(id);
                    id
                }
            };
            let o = &mut self.objects[id as usize];
            o.cloud.insert_all_within(
                &c.points,
                &c.keys,
                c.voxel_box,
                self.config.max_object_points,
            );
            // Paper eq. 1: f = Σ w_i f_i, w_i = n(S_i) / Σ n(S_j).
            for (acc, x) in o.feature_sum.iter_mut().zip(&features[si]) {
                *acc += n as f64 * f64::from(*x);
            }
            o.point_count += n;
            o.refresh_feature();
            o.detections += 1;
            o.observations.push((frame.index, si as u32));
            if let Some(seg) = frame.segments.get(si) {
                let w = f64::from(seg.confidence.clamp(0.0, 1.0));
                for (text, votes) in [
                    (seg.label, &mut o.label_votes),
                    (seg.caption, &mut o.caption_votes),
                ] {
                    if let Some(t) = text.filter(|t| !t.is_empty()) {
                        *votes.entry(t.to_string()).or_insert(0.0) += w;
                    }
                }
            }
            o.dirty = true;
            let aabb = o.cloud.aabb;
            self.grid.set(id, &aabb);
            seen.push(id);
        }
        self.visibility
            .push((frame.index, frame.stamp_ns, *frame.world_from_base, seen));
        self.structure.insert(structure_keys);
        let dropped = structure_keys.dropped;
        self.stats.nonfinite_points_dropped += dropped.nonfinite;
        self.stats.points_out_of_range_dropped += dropped.out_of_range;
        self.stats.frames += 1;
        let k = u64::from(self.config.post_merge_every_frames);
        if k > 0 && self.stats.frames.is_multiple_of(k) {
            self.post_merge();
        }
    }

    /// Checks poses and features; returns the camera rotation and translation.
    fn validate(&mut self, f: &FrameInput<'_>) -> Result<(Matrix3<f64>, Vector3<f64>), MapError> {
        let tol = self.config.rotation_tolerance;
        for (name, p) in [
            ("world_from_camera", f.world_from_camera),
            ("world_from_base", f.world_from_base),
        ] {
            if !p
                .translation
                .iter()
                .chain(&p.rotation_xyzw)
                .all(|v| v.is_finite())
            {
                return Err(MapError::NonFinitePose {
                    frame: f.index,
                    pose: name,
                    translation: p.translation,
                    rotation_xyzw: p.rotation_xyzw,
                });
            }
            let norm_sq: f64 = p.rotation_xyzw.iter().map(|v| v * v).sum();
            if (norm_sq - 1.0).abs() > tol {
                return Err(MapError::NotOrthonormal {
                    frame: f.index,
                    pose: name,
                    norm_sq,
                    tolerance: tol,
                });
            }
        }
        let mut dim = self.feature_dim;
        let fixed_by = if self.config.feature_dim.is_some() {
            "MapperConfig::feature_dim"
        } else if self.feature_dim.is_some() {
            "the first segment of an earlier frame"
        } else {
            "this frame's first segment"
        };
        for (si, s) in f.segments.iter().enumerate() {
            let expected = *dim.get_or_insert(s.feature.len());
            if s.feature.len() != expected {
                return Err(MapError::FeatureDim {
                    frame: f.index,
                    segment: si,
                    got: s.feature.len(),
                    expected,
                    fixed_by,
                });
            }
            let norm_sq: f64 = s
                .feature
                .iter()
                .map(|x| f64::from(*x) * f64::from(*x))
                .sum();
            if !norm_sq.is_finite() || norm_sq == 0.0 {
                return Err(MapError::BadFeature {
                    frame: f.index,
                    segment: si,
                });
            }
            if !s.confidence.is_finite() {
                return Err(MapError::BadConfidence {
                    frame: f.index,
                    segment: si,
                    confidence: s.confidence,
                });
            }
        }
        if dim == Some(0) {
            return Err(MapError::FeatureDim {
                frame: f.index,
                segment: 0,
                got: 0,
                expected: 1,
                fixed_by: "the requirement of a non-empty feature",
            });
        }
        self.feature_dim = dim;
        let iso = f.world_from_camera.to_isometry();
        Ok((
            *iso.rotation.to_rotation_matrix().matrix(),
            iso.translation.vector,
        ))
    }

    /// The existing object a cleaned segment merges into: candidates from the grid whose box
    /// overlaps the segment's; both `O ≥ overlap_threshold` and `C ≥ cosine_threshold`
    /// (paper §III-A); the best by `O + C`, ties by lower id. The cosine is tested first; when a
    /// single candidate passes it, the overlap count stops once `O` reaches its threshold.
    fn best_match(&self, c: &Cleaned, feature: &[f32]) -> Option<u32> {
        if c.points.len() < self.config.min_segment_points {
            return None;
        }
        let mut cands = Vec::new();
        self.grid.query(&c.aabb, &mut cands);
        // The semantic test first (a dot product); the geometric one counts points.
        cands.retain(|&id| {
            let o = &self.objects[id as usize];
            o.alive
                && o.cloud.aabb.intersects(&c.aabb, self.delta_m)
                && dot(feature, &o.feature_unit) >= self.config.cosine_threshold
        });
        // A single candidate is the best one whenever it passes: its O need not be known
        // exactly, only that it reaches the threshold (the count stops there).
        if let [id] = cands[..] {
            let o = &self.objects[id as usize];
            return self.overlap(&c.points, &c.keys, o, true).map(|_| id);
        }
        let mut best: Option<(f64, u32)> = None;
        for id in cands {
            let o = &self.objects[id as usize];
            let Some(ov) = self.overlap(&c.points, &c.keys, o, false) else {
                continue;
            };
            let score = ov + dot(feature, &o.feature_unit);
            if best.is_none_or(|(s, _)| score > s) {
                best = Some((score, id));
            }
        }
        best.map(|(_, id)| id)
    }

    /// `(O, C)` of points+feature against object `o` when both pass their thresholds.
    /// `a` counts the query's points with a neighbour of `o` within δ.
    fn similarity(
        &self,
        points: &[impl AsPoint],
        keys: &[u64],
        feature: &[f32],
        o: &Obj,
    ) -> Option<(f64, f64)> {
        let cs = dot(feature, &o.feature_unit);
        if cs < self.config.cosine_threshold {
            return None;
        }
        self.overlap(points, keys, o, false).map(|ov| (ov, cs))
    }

    /// `O` of points against object `o` when it passes `overlap_threshold`; with `just_pass`,
    /// the count stops as soon as the threshold is reached and the value returned is the
    /// threshold's (a lower bound).
    fn overlap(
        &self,
        points: &[impl AsPoint],
        keys: &[u64],
        o: &Obj,
        just_pass: bool,
    ) -> Option<f64> {
        let n_max = match self.config.overlap_norm {
            OverlapNorm::Max => points.len().max(o.cloud.len()),
            OverlapNorm::Counted => points.len(),
        };
        let needed = ((self.config.overlap_threshold * n_max as f64).ceil() as usize).max(1);
        if points.len() < needed {
            return None;
        }
        let enough = if just_pass { needed } else { usize::MAX };
        let a =
            o.cloud
                .count_with_neighbour(points, keys, self.delta_m, &self.offsets, needed, enough);
        if a < needed {
            return None;
        }
        Some(a as f64 / n_max as f64)
    }

    /// The fragment join (post-merge only): `(B, C)` when `C = cos(f_small, f_large)` passes
    /// `fragment_cosine_threshold` and `B`, the intersection of the two boxes grown by
    /// `fragment_margin_m` over the smaller grown box's volume, passes `fragment_box_overlap`.
    fn fragment_similarity(&self, small: &Obj, large: &Obj) -> Option<(f64, f64)> {
        let cfg = &self.config;
        if !cfg.fragment_join {
            return None;
        }
        let cs = dot(&small.feature_unit, &large.feature_unit);
        if cs < cfg.fragment_cosine_threshold {
            return None;
        }
        let m = cfg.fragment_margin_m as f32;
        let (a, b) = (grown(&small.cloud.aabb, m), grown(&large.cloud.aabb, m));
        let (mut inter, mut va, mut vb) = (1.0f64, 1.0f64, 1.0f64);
        for k in 0..3 {
            let lo = a.min[k].max(b.min[k]);
            let hi = a.max[k].min(b.max[k]);
            inter *= f64::from((hi - lo).max(0.0));
            va *= f64::from(a.max[k] - a.min[k]);
            vb *= f64::from(b.max[k] - b.min[k]);
        }
        let ratio = inter / va.min(vb).max(f64::MIN_POSITIVE);
        if ratio >= cfg.fragment_box_overlap {
            return Some((ratio, cs));
        }
        let n = small.cloud.len();
        let needed = ((cfg.fragment_contact * n as f64).ceil() as usize).max(1);
        if n < needed {
            return None;
        }
        let a = large.cloud.count_with_neighbour(
            small.cloud.voxels(),
            &small.cloud.keys,
            cfg.fragment_radius_m as f32,
            &self.fragment_offsets,
            needed,
            usize::MAX,
        );
        (a >= needed).then_some((a as f64 / n as f64, cs))
    }

    fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let p = self.parent[self.parent[x as usize] as usize];
            self.parent[x as usize] = p;
            x = p;
        }
        x
    }

    /// Post-merge pass: joins objects that became mergeable — the same O and C tests as a
    /// segment (`a` counts the smaller object's points), or the fragment join's semantic test
    /// **and** one of its geometric tests (box overlap, contact; see [`MapperConfig`]). Objects
    /// in id order each absorb their best candidate (largest geometric + semantic score, ties by
    /// lower id) until none is left; only pairs with a member changed since the last pass are
    /// tested.
    pub fn post_merge(&mut self) {
        let mut cands = Vec::new();
        // Boxes within this of each other can pass one of the two tests.
        let reach_m = if self.config.fragment_join {
            self.delta_m
                .max(2.0 * self.config.fragment_margin_m as f32)
                .max(self.config.fragment_radius_m as f32)
        } else {
            self.delta_m
        };
        for i in 0..self.objects.len() {
            if !self.objects[i].alive {
                continue;
            }
            loop {
                let oi = &self.objects[i];
                self.grid.query(&grown(&oi.cloud.aabb, reach_m), &mut cands);
                let mut best: Option<(f64, u32)> = None;
                for &j in &cands {
                    let oj = &self.objects[j as usize];
                    if j as usize == i
                        || !oj.alive
                        || !(oi.dirty || oj.dirty)
                        || !oi.cloud.aabb.intersects(&oj.cloud.aabb, reach_m)
                    {
                        continue;
                    }
                    let (small, large) = if oi.cloud.len() <= oj.cloud.len() {
                        (oi, oj)
                    } else {
                        (oj, oi)
                    };
                    let Some((ov, cs)) = self
                        .similarity(
                            small.cloud.voxels(),
                            &small.cloud.keys,
                            &small.feature_unit,
                            large,
                        )
                        .or_else(|| self.fragment_similarity(small, large))
                    else {
                        continue;
                    };
                    let score = ov + cs;
                    if best.is_none_or(|(s, _)| score > s) {
                        best = Some((score, j));
                    }
                }
                let Some((_, j)) = best else { break };
                self.absorb(i as u32, j);
                self.stats.post_merges += 1;
            }
        }
        for o in &mut self.objects {
            o.dirty = false;
        }
    }

    /// Merges object `j` into object `i`.
    fn absorb(&mut self, i: u32, j: u32) {
        let oj = std::mem::replace(
            &mut self.objects[j as usize],
            Obj {
                cloud: VoxelCloud::new(),
                feature_sum: Vec::new(),
                point_count: 0,
                feature_unit: Vec::new(),
                detections: 0,
                label_votes: BTreeMap::new(),
                caption_votes: BTreeMap::new(),
                observations: Vec::new(),
                alive: false,
                dirty: false,
            },
        );
        self.grid.remove(j);
        self.parent[j as usize] = i;
        let cap = self.config.max_object_points;
        let oi = &mut self.objects[i as usize];
        oi.cloud.insert_all(oj.cloud.voxels(), &oj.cloud.keys, cap);
        for (a, b) in oi.feature_sum.iter_mut().zip(&oj.feature_sum) {
            *a += b;
        }
        oi.point_count += oj.point_count;
        oi.refresh_feature();
        oi.detections += oj.detections;
        for (k, v) in oj.label_votes {
            *oi.label_votes.entry(k).or_insert(0.0) += v;
        }
        for (k, v) in oj.caption_votes {
            *oi.caption_votes.entry(k).or_insert(0.0) += v;
        }
        // Feeding order: frames ascend, segments within a frame ascend.
        oi.observations.extend(oj.observations);
        oi.observations.sort_unstable();
        oi.dirty = true;
        let aabb = oi.cloud.aabb;
        self.grid.set(i, &aabb);
    }

    /// Runs the final post-merge pass, drops objects with fewer than `min_detections`
    /// detections, votes labels and captions (or asks the hook), and renumbers the objects
    /// densely in creation order.
    ///
    /// # Errors
    /// [`MapError::Hook`]: the hook's first failure in object id order, naming the object; no
    /// map is returned then. Without a hook it never fails.
    pub fn finish(self, hook: Option<&dyn CaptionHook>) -> Result<MapResult, MapError> {
        let mut me = self;
        me.post_merge();
        let mut out_id = vec![u32::MAX; me.objects.len()];
        let mut objects = Vec::new();
        for (i, o) in me.objects.iter().enumerate() {
            if !o.alive {
                continue;
            }
            if o.detections < me.config.min_detections {
                me.stats.dropped_few_detections += 1;
                continue;
            }
            let id = ObjectId(objects.len() as u32);
            out_id[i] = id.0;
            objects.push(to_fused(id, o, hook)?);
        }
        me.stats.objects = objects.len() as u64;
        let mut frames = Vec::with_capacity(me.visibility.len());
        let visibility = std::mem::take(&mut me.visibility);
        for (index, stamp_ns, pose, seen) in visibility {
            let mut ids: Vec<ObjectId> = seen
                .into_iter()
                .map(|s| me.find(s))
                .filter_map(|r| {
                    let o = out_id[r as usize];
                    (o != u32::MAX).then_some(ObjectId(o))
                })
                .collect();
            ids.sort_unstable();
            ids.dedup();
            frames.push(FrameVisibility {
                frame_index: index,
                stamp_ns,
                world_from_base: pose,
                object_ids: ids,
            });
        }
        Ok(MapResult {
            objects,
            frames,
            feature_dim: me.feature_dim.unwrap_or(0) as u32,
            structure_points: me.structure.points(),
            stats: me.stats,
        })
    }
}

/// `b` grown by `m` on every side.
fn grown(b: &Aabb, m: f32) -> Aabb {
    Aabb {
        min: b.min.map(|v| v - m),
        max: b.max.map(|v| v + m),
    }
}

/// Votes strongest first, ties by the string.
fn ranked(votes: &BTreeMap<String, f64>) -> Vec<(String, f64)> {
    let mut v: Vec<(String, f64)> = votes.iter().map(|(k, w)| (k.clone(), *w)).collect();
    v.sort_by(|a, b| b.1.total_cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
    v
}

fn to_fused(
    id: ObjectId,
    o: &Obj,
    hook: Option<&dyn CaptionHook>,
) -> Result<FusedObject, HookError> {
    let pts: Vec<[f32; 3]> = o.cloud.points().collect();
    let (centroid, lo, hi, volume_m3) = point_summary(&pts);
    let label_votes = ranked(&o.label_votes);
    let caption_votes = ranked(&o.caption_votes);
    let mut label = label_votes.first().map(|v| v.0.clone()).unwrap_or_default();
    let mut caption = caption_votes
        .first()
        .map(|v| v.0.clone())
        .unwrap_or_default();
    if let Some(h) = hook {
        let votes = ObjectVotes {
            id,
            label_votes,
            caption_votes,
            detection_count: o.detections,
            centroid,
            bbox_min: lo,
            bbox_max: hi,
            observations: o.observations.clone(),
        };
        let hooked = h
            .caption(&votes)
            .map_err(|e| e.in_call(HookKind::CaptionHook, format!("object {id}")))?;
        if let Some(c) = hooked {
            label = c.label;
            caption = c.caption;
        }
    }
    Ok(FusedObject {
        id,
        centroid,
        bbox_min: lo,
        bbox_max: hi,
        volume_m3,
        feature: o.feature_unit.clone(),
        label,
        caption,
        point_count: o.point_count,
        detection_count: o.detections,
        points: pts,
    })
}

/// Reusable buffers of [`clean_segment`] (one per worker thread, see [`ScratchPool`]).
#[derive(Default)]
struct CleanScratch {
    down: Vec<[f32; 3]>,
    down_keys: Vec<u64>,
    keep: Vec<u32>,
    downsample: DownsampleScratch,
    cluster: ClusterScratch,
}

/// One [`CleanScratch`] per rayon worker (and one for other threads), so that cleaning does not
/// allocate its big buffers per segment. The buffers never influence a result.
#[derive(Default)]
struct ScratchPool(Vec<std::sync::Mutex<CleanScratch>>);

impl ScratchPool {
    fn new() -> ScratchPool {
        ScratchPool(
            (0..=rayon::current_num_threads())
                .map(|_| std::sync::Mutex::new(CleanScratch::default()))
                .collect(),
        )
    }

    /// Runs `f` with this thread's scratch (a fresh one if it is busy: a thread of another
    /// pool sharing the index).
    fn with<R>(&self, f: impl FnOnce(&mut CleanScratch) -> R) -> R {
        let Some(last) = self.0.len().checked_sub(1) else {
            return f(&mut CleanScratch::default());
        };
        let i = rayon::current_thread_index().map_or(last, |i| i.min(last));
        match self.0[i].try_lock() {
            Ok(mut s) => f(&mut s),
            Err(_) => f(&mut CleanScratch::default()),
        }
    }
}

/// Per segment (design.md §4.1): to world, drop non-finite points, voxel-downsample, keep the
/// largest grid-DBSCAN cluster ([`ClusterScratch::largest_cluster`]).
fn clean_segment(
    s: &SegmentView<'_>,
    rotation: &Matrix3<f64>,
    translation: &Vector3<f64>,
    cfg: &MapperConfig,
    scratch: &mut CleanScratch,
) -> Cleaned {
    let (r, t) = (rotation, translation);
    let inv = 1.0 / cfg.voxel_size_m;
    // To world and straight into the voxel table (no buffer of world points in between); the
    // downsample drops (and counts) non-finite points.
    let world = s.points_in_camera.iter().map(|p| {
        let (x, y, z) = (f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
        [
            (r[(0, 0)] * x + r[(0, 1)] * y + r[(0, 2)] * z + t[0]) as f32,
            (r[(1, 0)] * x + r[(1, 1)] * y + r[(1, 2)] * z + t[1]) as f32,
            (r[(2, 0)] * x + r[(2, 1)] * y + r[(2, 2)] * z + t[2]) as f32,
        ]
    });
    let (dropped, down_box) =
        scratch
            .downsample
            .downsample_iter(world, inv, &mut scratch.down, &mut scratch.down_keys);
    let kept = scratch.cluster.largest_cluster_in_box(
        &scratch.down,
        &down_box,
        cfg.outlier_eps_m as f32,
        cfg.outlier_min_points,
        &mut scratch.keep,
    );
    let (down, down_keys) = (&scratch.down[..], &scratch.down_keys[..]);
    let (points, keys, aabb) = if kept == Kept::All {
        // Every point kept: the downsample's points, keys and box as they are.
        (down.to_vec(), down_keys.to_vec(), down_box)
    } else {
        // The kept points and their keys (collected from exact-size iterators: no capacity
        // test per point), and their box (the points are finite).
        let points: Vec<[f32; 3]> = scratch.keep.iter().map(|&i| down[i as usize]).collect();
        let keys: Vec<u64> = scratch
            .keep
            .iter()
            .map(|&i| down_keys[i as usize])
            .collect();
        let mut aabb = Aabb::EMPTY;
        for p in &points {
            aabb.grow_finite(*p);
        }
        (points, keys, aabb)
    };
    let voxel_box = (!points.is_empty()).then(|| {
        let lo = aabb
            .min
            .map(|v| floor_i64(f64::from(v) * inv).saturating_sub(1));
        let hi = aabb
            .max
            .map(|v| floor_i64(f64::from(v) * inv).saturating_add(1));
        (lo, hi)
    });
    Cleaned {
        aabb,
        points,
        keys,
        voxel_box,
        nonfinite: dropped.nonfinite,
        out_of_range: dropped.out_of_range,
    }
}

/// One frame cleaned: its segments ([`clean_segment`]), their unit features, its structure
/// keys.
type CleanedFrame = (Vec<Cleaned>, Vec<Vec<f32>>, StructureKeys);

/// Cleans the segments of validated frames (`poses[i]` is frame `i`'s camera rotation and
/// translation) and keys their structure points, in parallel; pure (the scratch buffers never
/// influence a result).
fn clean_frames(
    frames: &[FrameInput<'_>],
    poses: &[(Matrix3<f64>, Vector3<f64>)],
    cfg: &MapperConfig,
    structure: &StructureMap,
    scratch: &ScratchPool,
) -> Vec<CleanedFrame> {
    let jobs: Vec<(usize, SegmentView<'_>)> = frames
        .iter()
        .enumerate()
        .flat_map(|(fi, f)| f.segments.iter().map(move |s| (fi, s)))
        .collect();
    let (prepared, keys): (Vec<(Cleaned, Vec<f32>)>, Vec<StructureKeys>) = rayon::join(
        || {
            jobs.par_iter()
                .map(|(fi, s)| {
                    let (r, t) = &poses[*fi];
                    let mut f = s.feature.to_vec();
                    crate::feature::normalize(&mut f);
                    (scratch.with(|sc| clean_segment(s, r, t, cfg, sc)), f)
                })
                .collect()
        },
        || {
            frames
                .par_iter()
                .zip(poses)
                .map(|(f, (r, t))| structure.keys(r, t, f.structure_points_in_camera))
                .collect()
        },
    );
    let mut prepared = prepared.into_iter();
    frames
        .iter()
        .zip(keys)
        .map(|(f, k)| {
            let (cleaned, features): (Vec<Cleaned>, Vec<Vec<f32>>) =
                prepared.by_ref().take(f.segments.len()).unzip();
            (cleaned, features, k)
        })
        .collect()
}

/// `O(m, n)` of two point sets already in one frame (m), as the mapper computes it: `b` is
/// re-downsampled into a voxel hash at `voxel_size_m`, `a(S_a, S_b)` counts the points of `a`
/// with a point of `b` within `delta_m`, divided per `norm` (for `Counted`: by `n(a)`).
pub fn overlap_ratio(
    a: &[[f32; 3]],
    b: &[[f32; 3]],
    voxel_size_m: f64,
    delta_m: f64,
    norm: OverlapNorm,
) -> f64 {
    let inv = 1.0 / voxel_size_m;
    // Points beyond the voxel grid's range are neither stored nor counted.
    let keyed = |s: &[[f32; 3]]| -> (Vec<[f32; 3]>, Vec<u64>) {
        s.iter()
            .filter_map(|p| key_of(*p, inv).map(|k| (*p, k)))
            .unzip()
    };
    let ((bp, bk), (ap, ak)) = (keyed(b), keyed(a));
    let mut cloud = VoxelCloud::new();
    cloud.insert_all(&bp, &bk, usize::MAX);
    let reach = (delta_m / voxel_size_m).ceil().max(1.0) as i64;
    let hits = cloud.count_with_neighbour(
        &ap,
        &ak,
        delta_m as f32,
        &neighbour_offsets(reach),
        0,
        usize::MAX,
    );
    let d = match norm {
        OverlapNorm::Max => a.len().max(cloud.len()),
        OverlapNorm::Counted => a.len(),
    };
    if d == 0 { 0.0 } else { hits as f64 / d as f64 }
}

/// Segments per batch of the cleaning pipeline ([`Mapper::add_frames`]): enough to keep two
/// cores busy while the previous batch is fused, little memory (the cleaned points of a few
/// frames).
const PIPELINE_SEGMENTS: usize = 128;

/// Frames per batch at most (a recording of frames with few or no segments).
const PIPELINE_FRAMES: usize = 64;

/// Maps a whole recording (the batch API): [`Mapper::new`], [`Mapper::add_frames`] on all
/// frames (the same result as [`Mapper::add_frame`] on each), [`Mapper::finish`].
pub fn map_frames<'a>(
    frames: impl IntoIterator<Item = &'a Frame>,
    config: &MapperConfig,
    hook: Option<&dyn CaptionHook>,
) -> Result<MapResult, MapError> {
    let mut m = Mapper::new(config.clone())?;
    let inputs: Vec<FrameInput<'a>> = frames.into_iter().map(FrameInput::from).collect();
    m.add_frames(&inputs)?;
    m.finish(hook)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::synthetic::{SyntheticConfig, synthetic_stream};

    fn stream() -> Vec<Frame> {
        synthetic_stream(&SyntheticConfig {
            frames: 60,
            objects: 15,
            segments_per_frame: 6,
            points_per_segment: 200,
            feature_dim: 16,
            ..SyntheticConfig::default()
        })
        .0
    }

    #[test]
    fn add_frames_equals_add_frame_in_turn() {
        let frames = stream();
        let cfg = MapperConfig::default();
        let mut one = Mapper::new(cfg.clone()).unwrap();
        for f in &frames {
            one.add_frame(f).unwrap();
        }
        let mut batched = Mapper::new(cfg.clone()).unwrap();
        for chunk in frames.chunks(7) {
            let inputs: Vec<FrameInput<'_>> = chunk.iter().map(FrameInput::from).collect();
            batched.add_frames(&inputs).unwrap();
        }
        let (a, b) = (one.finish(None).unwrap(), batched.finish(None).unwrap());
        assert!(a.objects.len() > 3, "{}", a.objects.len());
        assert_eq!(a, b);
        assert_eq!(a, map_frames(&frames, &cfg, None).unwrap());
    }

    #[test]
    fn views_over_flat_buffers_map_as_recorded_segments() {
        let frames = stream();
        let cfg = MapperConfig::default();
        // Each segment's points as one flat buffer (a numpy array's), label, caption and
        // confidence as recorded.
        let flat: Vec<Vec<Vec<f32>>> = frames
            .iter()
            .map(|f| {
                f.segments
                    .iter()
                    .map(|s| s.points_in_camera.iter().flatten().copied().collect())
                    .collect()
            })
            .collect();
        let views: Vec<Vec<SegmentView<'_>>> = frames
            .iter()
            .zip(&flat)
            .map(|(f, bufs)| {
                f.segments
                    .iter()
                    .zip(bufs)
                    .map(|(s, xyz)| SegmentView {
                        label: Some(s.label.as_str()),
                        caption: Some(s.caption.as_str()),
                        confidence: s.confidence,
                        ..SegmentView::from_flat(xyz, &s.feature).unwrap()
                    })
                    .collect()
            })
            .collect();
        let inputs: Vec<FrameInput<'_>> = frames
            .iter()
            .zip(&views)
            .map(|(f, v)| FrameInput {
                segments: Segments::Views(v),
                ..FrameInput::from(f)
            })
            .collect();
        let mut m = Mapper::new(cfg.clone()).unwrap();
        m.add_frames(&inputs).unwrap();
        let from_views = m.finish(None).unwrap();
        assert!(from_views.objects.len() > 3);
        assert_eq!(from_views, map_frames(&frames, &cfg, None).unwrap());
    }

    #[test]
    fn add_frames_stops_at_the_first_bad_frame() {
        let mut frames = stream();
        frames[4].world_from_camera.rotation_xyzw = [0.0, 0.0, 0.0, 2.0];
        let cfg = MapperConfig::default();
        let mut batched = Mapper::new(cfg.clone()).unwrap();
        let inputs: Vec<FrameInput<'_>> = frames[..8].iter().map(FrameInput::from).collect();
        let err = batched.add_frames(&inputs).unwrap_err();
        assert!(
            matches!(err, MapError::NotOrthonormal { frame: 4, .. }),
            "{err}"
        );
        assert_eq!(batched.stats().frames, 4);
        let mut one = Mapper::new(cfg).unwrap();
        for f in &frames[..4] {
            one.add_frame(f).unwrap();
        }
        assert_eq!(batched.finish(None).unwrap(), one.finish(None).unwrap());
    }
}
