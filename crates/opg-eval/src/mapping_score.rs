//! Scoring fused objects against the ground truth of a simulated world (evaluation.md, "Also
//! measured": fused-object precision and recall).
//!
//! - **Truth**: the scene objects that appear in at least `min_segments` camera segments of the
//!   recording (by its ground truth, [`opg_sim::truth`]) — an object the camera never saw
//!   cannot be mapped.
//! - **Frame**: the mapper builds its map in the odometry frame, which drifts (σ ≈ 1 % of the
//!   distance travelled in the standard condition). Each truth object is therefore compared at
//!   the place a perfect mapper would put it given the odometry: its centre carried through
//!   `odom · truth⁻¹` of every frame that saw it, averaged. The raw world-frame score is reported
//!   beside it (`precision_world`, `recall_world`), so the effect of drift stays visible.
//! - **Match**: a fused object matches a truth object when its label equals the category and the
//!   centroids are within `radius_m` (0.5 m); one-to-one, greedily by distance (ties by ids).
//! - **over_segmented**: fraction of matched truth objects that also have an unmatched fused
//!   object of the same category within `radius_m` (a fragment).
//! - **under_segmented**: fraction of fused objects whose points come from two or more truth
//!   objects: each point is given to the smallest truth box (grown by 3 cm) containing it, and
//!   the object is under-segmented when the second-largest share is at least 20 %.

use crate::figure::{NullReasons, note, ratio};
use opg_core::mapping::FusedObject;
use opg_core::recording::Frame;
use opg_sim::truth::FrameTruth;
use opg_sim::world::Scene;
use serde::Serialize;
use std::collections::BTreeMap;

/// Mapping quality of one scene.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MappingScore {
    /// matched / fused objects.
    pub precision: Option<f64>,
    /// matched / truth objects.
    pub recall: Option<f64>,
    /// Precision against the truth in the world frame (no drift compensation).
    pub precision_world: Option<f64>,
    /// Recall against the truth in the world frame (no drift compensation).
    pub recall_world: Option<f64>,
    /// Fraction of matched truth objects with a fragment.
    pub over_segmented: Option<f64>,
    /// Fraction of fused objects covering two or more truth objects.
    pub under_segmented: Option<f64>,
    /// Matches.
    pub matched: usize,
    /// Fused objects.
    pub predicted: usize,
    /// Truth objects (seen in at least `min_segments` segments).
    pub truth: usize,
    /// Categories of truth objects left unmatched (for diagnosis), with counts.
    pub missed: BTreeMap<String, usize>,
    /// Labels of fused objects left unmatched, with counts.
    pub spurious: BTreeMap<String, usize>,
    /// Why each `null` figure is `null` (no fused object, no truth object, no match).
    #[serde(skip_serializing_if = "NullReasons::is_empty")]
    pub null_reasons: NullReasons,
}

/// Counts, per scene object id, the segments that saw it (from the frames' ground truth).
pub fn segment_counts(truth: &[FrameTruth]) -> BTreeMap<u32, usize> {
    let mut counts = BTreeMap::new();
    for t in truth {
        for ids in &t.segment_object_ids {
            for id in ids {
                *counts.entry(*id).or_insert(0) += 1;
            }
        }
    }
    counts
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Where each seen scene object lies in the odometry (map) frame: its centre carried through
/// `odom · truth⁻¹` of every frame whose segments include it (`truth`: the frames' ground
/// truth, same order), averaged.
pub fn centres_in_odom_frame(
    scene: &Scene,
    frames: &[Frame],
    truth: &[FrameTruth],
) -> BTreeMap<u32, [f64; 3]> {
    let centre: BTreeMap<u32, [f64; 3]> = scene.objects.iter().map(|o| (o.id, o.center)).collect();
    let mut sums: BTreeMap<u32, ([f64; 3], usize)> = BTreeMap::new();
    for (f, t) in frames.iter().zip(truth) {
        let Some(true_pose) = f.world_from_base_truth else {
            continue;
        };
        let odom_from_world =
            f.world_from_base_odom.to_isometry() * true_pose.to_isometry().inverse();
        for ids in &t.segment_object_ids {
            for id in ids {
                let Some(c) = centre.get(id) else { continue };
                let p = odom_from_world * nalgebra::Point3::new(c[0], c[1], c[2]);
                let e = sums.entry(*id).or_insert(([0.0; 3], 0));
                e.0 = [e.0[0] + p.x, e.0[1] + p.y, e.0[2] + p.z];
                e.1 += 1;
            }
        }
    }
    sums.into_iter()
        .map(|(id, (s, n))| (id, s.map(|v| v / n as f64)))
        .collect()
}

/// One-to-one greedy matching by distance; returns (fused → truth, truth → fused).
fn match_objects(
    fused: &[FusedObject],
    truth: &[(&opg_sim::world::Object, [f64; 3])],
    radius_m: f64,
) -> (Vec<Option<usize>>, Vec<Option<usize>>) {
    let mut pairs = Vec::new();
    for (fi, f) in fused.iter().enumerate() {
        for (ti, (t, at)) in truth.iter().enumerate() {
            let d = dist(f.centroid, *at);
            if d <= radius_m && f.label == t.category {
                pairs.push((d, fi, ti));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut f_match = vec![None; fused.len()];
    let mut t_match = vec![None; truth.len()];
    for (_, fi, ti) in pairs {
        if f_match[fi].is_none() && t_match[ti].is_none() {
            f_match[fi] = Some(ti);
            t_match[ti] = Some(fi);
        }
    }
    (f_match, t_match)
}

/// Scores `fused` against `scene`.
///
/// # Complexity
/// O(F · T log(F · T)) for F fused and T truth objects.
pub fn score_mapping(
    scene: &Scene,
    frames: &[Frame],
    truth: &[FrameTruth],
    fused: &[FusedObject],
    min_segments: usize,
    radius_m: f64,
) -> MappingScore {
    let seen = segment_counts(truth);
    let in_odom = centres_in_odom_frame(scene, frames, truth);
    let truth_objects: Vec<_> = scene
        .objects
        .iter()
        .filter(|o| seen.get(&o.id).copied().unwrap_or(0) >= min_segments)
        .collect();
    let truth: Vec<_> = truth_objects
        .iter()
        .map(|o| (*o, in_odom.get(&o.id).copied().unwrap_or(o.center)))
        .collect();
    let truth_world: Vec<_> = truth_objects.iter().map(|o| (*o, o.center)).collect();
    let (f_match, t_match) = match_objects(fused, &truth, radius_m);
    let (_, t_match_world) = match_objects(fused, &truth_world, radius_m);
    let matched = t_match.iter().filter(|m| m.is_some()).count();
    let matched_world = t_match_world.iter().filter(|m| m.is_some()).count();
    // Fragments: an unmatched fused object near a matched truth object of its category.
    let fragmented = truth
        .iter()
        .enumerate()
        .filter(|(ti, (t, at))| {
            t_match[*ti].is_some()
                && fused.iter().enumerate().any(|(fi, f)| {
                    f_match[fi].is_none()
                        && f.label == t.category
                        && dist(f.centroid, *at) <= radius_m
                })
        })
        .count();
    let under = fused
        .iter()
        .filter(|f| draws_from_several(f, &truth_objects))
        .count();
    let mut missed = BTreeMap::new();
    for (ti, (t, _)) in truth.iter().enumerate() {
        if t_match[ti].is_none() {
            *missed.entry(t.category.clone()).or_insert(0) += 1;
        }
    }
    let mut spurious = BTreeMap::new();
    for (fi, f) in fused.iter().enumerate() {
        if f_match[fi].is_none() {
            *spurious.entry(f.label.clone()).or_insert(0) += 1;
        }
    }
    let mut r = NullReasons::new();
    let (no_fused, no_truth) = (
        "the map has no fused object",
        "no truth object was seen often enough",
    );
    MappingScore {
        precision: note(&mut r, "precision", ratio(matched, fused.len()), no_fused),
        recall: note(&mut r, "recall", ratio(matched, truth.len()), no_truth),
        precision_world: note(
            &mut r,
            "precision_world",
            ratio(matched_world, fused.len()),
            no_fused,
        ),
        recall_world: note(
            &mut r,
            "recall_world",
            ratio(matched_world, truth.len()),
            no_truth,
        ),
        over_segmented: note(
            &mut r,
            "over_segmented",
            ratio(fragmented, matched),
            "no fused object matched a truth object",
        ),
        under_segmented: note(
            &mut r,
            "under_segmented",
            ratio(under, fused.len()),
            no_fused,
        ),
        null_reasons: r,
        matched,
        predicted: fused.len(),
        truth: truth.len(),
        missed,
        spurious,
    }
}

/// Whether at least 20 % of a fused object's points belong to a second truth object.
fn draws_from_several(f: &FusedObject, truth: &[&opg_sim::world::Object]) -> bool {
    let grow = 0.03;
    let step = (f.points.len() / 500).max(1);
    let mut tally: BTreeMap<u32, usize> = BTreeMap::new();
    let mut total = 0usize;
    for p in f.points.iter().step_by(step) {
        total += 1;
        let owner = truth
            .iter()
            .filter(|t| {
                let (s, c) = t.yaw_rad.sin_cos();
                let (dx, dy, dz) = (
                    f64::from(p[0]) - t.center[0],
                    f64::from(p[1]) - t.center[1],
                    f64::from(p[2]) - t.center[2],
                );
                let (u, v) = (c * dx + s * dy, -s * dx + c * dy);
                u.abs() <= t.size[0] / 2.0 + grow
                    && v.abs() <= t.size[1] / 2.0 + grow
                    && dz.abs() <= t.size[2] / 2.0 + grow
            })
            .min_by(|a, b| {
                a.volume_m3()
                    .total_cmp(&b.volume_m3())
                    .then(a.id.cmp(&b.id))
            });
        if let Some(t) = owner {
            *tally.entry(t.id).or_insert(0) += 1;
        }
    }
    let mut shares: Vec<usize> = tally.into_values().collect();
    shares.sort_unstable_by(|a, b| b.cmp(a));
    shares.len() >= 2 && shares[1] as f64 >= 0.2 * total as f64
}
