//! What a place sees: the objects in line of sight within range (the view sets of the view
//! similarity, paper §III-C) and the node snapshots built from them (design.md §4.3 step 6).

use super::traversability::{Traversability, norm_xy};
use crate::feature::cosine;
use crate::geometry::wrap_angle;
use crate::observation::Keypoint;
use crate::scene_graph::SceneObject;
use std::collections::BTreeMap;

/// The objects of a scene bucketed on a coarse grid for range queries.
#[derive(Clone, Debug)]
pub struct ObjectIndex {
    cell_m: f64,
    buckets: BTreeMap<(i64, i64), Vec<usize>>,
    /// Per object (by position in the scene's list): centroid xy, box min xy, box max xy (m).
    shapes: Vec<([f64; 2], [f64; 2], [f64; 2])>,
}

impl ObjectIndex {
    /// Buckets `objects` (non-finite ones are left out) on cells of `cell_m`.
    pub fn new(objects: &[SceneObject], cell_m: f64) -> ObjectIndex {
        let mut buckets: BTreeMap<(i64, i64), Vec<usize>> = BTreeMap::new();
        let mut shapes = Vec::with_capacity(objects.len());
        for (i, o) in objects.iter().enumerate() {
            let c = [o.centroid[0], o.centroid[1]];
            let lo = [o.bbox_min[0].min(c[0]), o.bbox_min[1].min(c[1])];
            let hi = [o.bbox_max[0].max(c[0]), o.bbox_max[1].max(c[1])];
            shapes.push((c, lo, hi));
            if c.iter()
                .chain(&lo)
                .chain(&hi)
                .all(|v| v.is_finite() && v.abs() < 1e7)
            {
                buckets
                    .entry((
                        (c[0] / cell_m).floor() as i64,
                        (c[1] / cell_m).floor() as i64,
                    ))
                    .or_default()
                    .push(i);
            }
        }
        ObjectIndex {
            cell_m,
            buckets,
            shapes,
        }
    }

    /// The objects (positions in the scene's list, ascending) whose centroid lies within
    /// `range_m` of `p` (horizontal distance) and that `p` sees: the segment from `p` to the
    /// nearest point of the object's box, ended `tolerance_m` short, crosses no wall.
    ///
    /// # Complexity
    /// O(objects near `p` · range / resolution).
    pub fn visible_from(
        &self,
        trav: &Traversability,
        p: [f64; 2],
        range_m: f64,
        tolerance_m: f64,
    ) -> Vec<usize> {
        let mut out = Vec::new();
        if !(p[0].is_finite() && p[1].is_finite()) {
            return out;
        }
        let k = (range_m / self.cell_m).ceil() as i64;
        let (bx, by) = (
            (p[0] / self.cell_m).floor() as i64,
            (p[1] / self.cell_m).floor() as i64,
        );
        for gy in by - k..=by + k {
            for gx in bx - k..=bx + k {
                let Some(ids) = self.buckets.get(&(gx, gy)) else {
                    continue;
                };
                for &i in ids {
                    let (c, lo, hi) = self.shapes[i];
                    if norm_xy(c[0] - p[0], c[1] - p[1]) > range_m {
                        continue;
                    }
                    let q = [p[0].clamp(lo[0], hi[0]), p[1].clamp(lo[1], hi[1])];
                    let d = norm_xy(q[0] - p[0], q[1] - p[1]);
                    if d <= tolerance_m {
                        out.push(i);
                        continue;
                    }
                    let s = (d - tolerance_m) / d;
                    let end = [p[0] + s * (q[0] - p[0]), p[1] + s * (q[1] - p[1])];
                    if trav.line_of_sight(p, end) {
                        out.push(i);
                    }
                }
            }
        }
        out.sort_unstable();
        out
    }
}

/// The view similarity of two viewpoints (paper §III-C): shared visible objects over objects
/// visible from either, `|A ∩ B| / |A ∪ B|`; 1 when both see nothing. `a` and `b` ascending.
///
/// # Complexity
/// O(|a| + |b|).
///
/// # Example
/// ```
/// use opg_core::path_graph::view_similarity;
/// assert_eq!(view_similarity(&[1, 2, 3], &[2, 3, 4]), 0.5);
/// assert_eq!(view_similarity(&[], &[]), 1.0);
/// ```
pub fn view_similarity(a: &[usize], b: &[usize]) -> f64 {
    if a.is_empty() && b.is_empty() {
        return 1.0;
    }
    let (mut i, mut j, mut shared) = (0, 0, 0usize);
    while i < a.len() && j < b.len() {
        match a[i].cmp(&b[j]) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                shared += 1;
                i += 1;
                j += 1;
            }
        }
    }
    shared as f64 / (a.len() + b.len() - shared) as f64
}

/// The snapshot of a node at `p` (design.md §4.3 step 6): one keypoint per visible object
/// (world bearing and horizontal range to its centroid, label, feature, object id), keeping only
/// the **distinctive** ones: a keypoint whose label is unique in the view, or whose feature's
/// cosine to every other same-label keypoint's is below `distinct_cosine`. Two keypoints that
/// fail the test against each other are both dropped (neither can be told from the other).
///
/// # Arguments
/// - `visible`: positions in `objects` (ascending), e.g. from [`ObjectIndex::visible_from`].
///
/// # Returns
/// Keypoints in the order of `visible`.
///
/// # Complexity
/// O(|visible|² · feature dim) in the worst case (all one label), O(|visible| log) typically.
pub fn snapshot(
    p: [f64; 2],
    visible: &[usize],
    objects: &[SceneObject],
    distinct_cosine: f64,
) -> Vec<Keypoint> {
    let mut by_label: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for &i in visible {
        by_label
            .entry(objects[i].label.as_str())
            .or_default()
            .push(i);
    }
    let distinctive = |i: usize| {
        let same = &by_label[objects[i].label.as_str()];
        same.iter().all(|&j| {
            let (a, b) = (&objects[i].feature, &objects[j].feature);
            // Features of different lengths (a malformed graph) cannot be compared: distinct.
            j == i || a.len() != b.len() || f64::from(cosine(a, b)) < distinct_cosine
        })
    };
    visible
        .iter()
        .copied()
        .filter(|&i| distinctive(i))
        .map(|i| {
            let o = &objects[i];
            let (dx, dy) = (o.centroid[0] - p[0], o.centroid[1] - p[1]);
            Keypoint {
                bearing_rad: wrap_angle(dy.atan2(dx)),
                range_m: Some(dx.hypot(dy)),
                label: o.label.clone(),
                feature: o.feature.clone(),
                confidence: 1.0,
                object: Some(o.id),
            }
        })
        .collect()
}
