//! Object–object relations (paper §III-B: candidate edges between spatially adjacent objects
//! by 3D proximity, labelled by a hook — an LLM in the paper, geometry by default).

use super::model::{Relation, RelationLabel, SceneObject, SupportKind};
use super::objects::{box_gap_m, centroid_over, footprint_gap_m};
use crate::hooks::{HookError, HookKind};

/// Labels one candidate pair (a hook, see [`crate::hooks`]). The builder offers each pair
/// once, the smaller object (by box volume; ties: lower id) as `subject`: "`subject` is
/// `label` `object`".
pub trait RelationLabeler: Send + Sync {
    /// The relation and a confidence in [0, 1], or `None` for no relation, or the labeler's
    /// failure, which stops the build ([`super::SceneGraphError::Hook`]).
    /// `object_top_z_m` is the height of the object's top surface from its points
    /// ([`super::objects::top_surface_z_m`]), which may lie below its box top.
    fn label(
        &self,
        subject: &SceneObject,
        object: &SceneObject,
        object_top_z_m: f64,
    ) -> Result<Option<(RelationLabel, f32)>, HookError>;
}

/// The default labeler: box geometry only, deterministic.
///
/// - `on top of` / `inside`: as [`super::objects::support_of`] decides `On` / `Inside`;
///   confidence falls from 1 with the vertical gap to the top surface, resp. is the share of
///   the subject's box inside the object's (at least 0.5).
/// - `under`: the subject's top is below the object's bottom and the centroid is over its
///   footprint (a box under a wall shelf); confidence 0.6.
/// - `next to`: otherwise, when the footprints are at most `next_to_m` apart and the height
///   ranges overlap or both stand on the same floor; confidence falls from 1 with the gap.
#[derive(Clone, Debug, PartialEq)]
pub struct GeometricRelationLabeler {
    /// See [`super::ObjectConfig::on_tolerance_m`].
    pub on_tolerance_m: f64,
    /// See [`super::ObjectConfig::footprint_margin_m`].
    pub footprint_margin_m: f64,
    /// See [`super::ObjectConfig::next_to_m`].
    pub next_to_m: f64,
}

impl Default for GeometricRelationLabeler {
    fn default() -> Self {
        GeometricRelationLabeler::from_config(&super::ObjectConfig::default())
    }
}

fn inside_share(a: &SceneObject, b: &SceneObject, margin_m: f64) -> f64 {
    let mut inter = 1.0;
    let mut vol = 1.0;
    for k in 0..3 {
        let m = if k < 2 { margin_m } else { 0.0 };
        let lo = a.bbox_min[k].max(b.bbox_min[k] - m);
        let hi = a.bbox_max[k].min(b.bbox_max[k] + m);
        inter *= (hi - lo).max(0.0);
        vol *= (a.bbox_max[k] - a.bbox_min[k]).max(1e-6);
    }
    inter / vol
}

impl RelationLabeler for GeometricRelationLabeler {
    /// Never fails.
    fn label(
        &self,
        s: &SceneObject,
        o: &SceneObject,
        o_top_z_m: f64,
    ) -> Result<Option<(RelationLabel, f32)>, HookError> {
        Ok(self.geometric(s, o, o_top_z_m))
    }
}

impl GeometricRelationLabeler {
    /// The labeler with the tolerances of `cfg` (what the scene-graph build uses by default).
    pub fn from_config(cfg: &super::ObjectConfig) -> GeometricRelationLabeler {
        GeometricRelationLabeler {
            on_tolerance_m: cfg.on_tolerance_m,
            footprint_margin_m: cfg.footprint_margin_m,
            next_to_m: cfg.next_to_m,
        }
    }

    /// The relation of `s` to `o` by box geometry (see the type's docs).
    fn geometric(
        &self,
        s: &SceneObject,
        o: &SceneObject,
        o_top_z_m: f64,
    ) -> Option<(RelationLabel, f32)> {
        let tol = self.on_tolerance_m;
        let cfg = super::ObjectConfig {
            on_tolerance_m: tol,
            footprint_margin_m: self.footprint_margin_m,
            next_to_m: self.next_to_m,
            ..Default::default()
        };
        match super::objects::support_of(s, o, o_top_z_m, &cfg) {
            Some((SupportKind::On, gap)) => {
                let c = 1.0 - 0.5 * gap / tol.max(1e-6);
                return Some((RelationLabel::OnTopOf, c as f32));
            }
            Some((SupportKind::Inside, _)) => {
                let share = inside_share(s, o, self.footprint_margin_m).clamp(0.5, 1.0);
                return Some((RelationLabel::Inside, share as f32));
            }
            _ => {}
        }
        if centroid_over(s, o, self.footprint_margin_m) && s.bbox_max[2] <= o.bbox_min[2] + tol {
            return Some((RelationLabel::Under, 0.6));
        }
        let gap = footprint_gap_m(s, o);
        let z_overlap = s.bbox_min[2] <= o.bbox_max[2] && o.bbox_min[2] <= s.bbox_max[2];
        let same_floor = (s.bbox_min[2] - o.bbox_min[2]).abs() <= tol;
        if gap <= self.next_to_m && (z_overlap || same_floor) {
            let c = 1.0 - 0.5 * gap / self.next_to_m.max(1e-6);
            return Some((RelationLabel::NextTo, c as f32));
        }
        None
    }
}

/// Candidate pairs: objects whose boxes are at most `gap_m` apart (paper §III-B: "3D
/// proximity"), as `(smaller, larger)` index pairs by volume (ties: lower id first), sorted.
///
/// # Complexity
/// O(n log n + n · k) with a sweep over the boxes sorted by their x minimum (k = boxes
/// overlapping in x).
pub fn candidate_pairs(objects: &[SceneObject], gap_m: f64) -> Vec<(usize, usize)> {
    let mut by_x: Vec<usize> = (0..objects.len()).collect();
    by_x.sort_by(|&a, &b| {
        objects[a].bbox_min[0]
            .total_cmp(&objects[b].bbox_min[0])
            .then(a.cmp(&b))
    });
    let mut pairs = Vec::new();
    for (k, &a) in by_x.iter().enumerate() {
        for &b in &by_x[k + 1..] {
            if objects[b].bbox_min[0] > objects[a].bbox_max[0] + gap_m {
                break;
            }
            if box_gap_m(&objects[a], &objects[b]) <= gap_m {
                let smaller_first = |x: usize, y: usize| {
                    let (ox, oy) = (&objects[x], &objects[y]);
                    ox.volume_m3
                        .total_cmp(&oy.volume_m3)
                        .then(ox.id.cmp(&oy.id))
                        .is_le()
                };
                pairs.push(if smaller_first(a, b) { (a, b) } else { (b, a) });
            }
        }
    }
    pairs.sort_unstable();
    pairs
}

/// Labels every candidate pair with `labeler`, in the order of [`candidate_pairs`];
/// relations sorted by (subject, object, label). `top_z_m[i]` is object `i`'s top surface
/// ([`super::objects::top_surface_z_m`]).
///
/// # Errors
/// The labeler's first failure in that order, stamped with the pair ("objects 4 and 7",
/// subject first); no relation is returned then.
pub fn label_relations(
    objects: &[SceneObject],
    top_z_m: &[f64],
    gap_m: f64,
    labeler: &dyn RelationLabeler,
) -> Result<Vec<Relation>, HookError> {
    let mut out = Vec::new();
    for (s, o) in candidate_pairs(objects, gap_m) {
        let top = top_z_m.get(o).copied().unwrap_or(objects[o].bbox_max[2]);
        let (subject, object) = (&objects[s], &objects[o]);
        let labelled = labeler.label(subject, object, top).map_err(|e| {
            e.in_call(
                HookKind::RelationLabeler,
                format!("objects {} and {}", subject.id, object.id),
            )
        })?;
        if let Some((label, confidence)) = labelled {
            out.push(Relation {
                subject: subject.id,
                object: object.id,
                label,
                confidence: if confidence.is_finite() {
                    confidence.clamp(0.0, 1.0)
                } else {
                    0.0
                },
            });
        }
    }
    out.sort_by_key(|r| (r.subject, r.object, r.label));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ObjectId;
    use crate::scene_graph::objects::tests::obj;

    #[test]
    fn geometric_labels() {
        let v = vec![
            obj(0, "shelf", [0.0, 0.0, 0.0], [0.9, 0.35, 1.8]),
            obj(1, "book", [0.2, 0.05, 0.8], [0.36, 0.29, 0.84]),
            obj(2, "vase", [0.3, 0.1, 1.8], [0.45, 0.25, 2.1]),
            obj(3, "basket", [1.0, 0.0, 0.0], [1.4, 0.3, 0.3]),
            obj(4, "lamp", [5.0, 5.0, 0.0], [5.2, 5.2, 0.5]),
        ];
        let tops: Vec<f64> = v.iter().map(|o| o.bbox_max[2]).collect();
        let r = label_relations(&v, &tops, 0.3, &GeometricRelationLabeler::default()).unwrap();
        let find = |s: u32, o: u32| {
            r.iter()
                .find(|x| x.subject == ObjectId(s) && x.object == ObjectId(o))
                .map(|x| x.label)
        };
        assert_eq!(find(1, 0), Some(RelationLabel::Inside));
        assert_eq!(find(2, 0), Some(RelationLabel::OnTopOf));
        assert_eq!(find(3, 0), Some(RelationLabel::NextTo));
        assert!(
            r.iter()
                .all(|x| x.subject != ObjectId(4) && x.object != ObjectId(4))
        );
        assert!(r.iter().all(|x| (0.0..=1.0).contains(&x.confidence)));
        // Under a wall shelf hanging at 1.2 m.
        let v = vec![
            obj(0, "wall shelf", [0.0, 0.0, 1.2], [1.0, 0.3, 1.5]),
            obj(1, "box", [0.3, 0.0, 0.0], [0.6, 0.25, 0.3]),
        ];
        let tops: Vec<f64> = v.iter().map(|o| o.bbox_max[2]).collect();
        let r = label_relations(&v, &tops, 1.0, &GeometricRelationLabeler::default()).unwrap();
        assert_eq!(r.len(), 1);
        assert_eq!(r[0].label, RelationLabel::Under);
        assert_eq!(r[0].subject, ObjectId(1));
    }
}
