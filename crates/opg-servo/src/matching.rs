//! Keypoint correspondences between the current observation and a node's snapshot (paper
//! §III-D.3, "Topological Navigation": "only distinctive keypoints are retained … correspondences
//! … are established by matching object labels followed by cosine similarity verification").
//!
//! A keypoint is **distinctive** within its view when its label is unique there, or when its
//! feature's cosine to every other keypoint of the same label is below
//! [`MatchConfig::distinct_cosine`]. Only distinctive keypoints of both views are matched, and a
//! pair is a match when the labels are equal, the cosine is at least
//! [`MatchConfig::match_cosine`], and each is the other's best candidate (mutual best). Ties go
//! to the lower index, so the result depends on nothing but the input.

use crate::{ServoError, check_range};
use opg_core::observation::{Keypoint, validate_keypoints};
use serde::{Deserialize, Serialize};
use std::cmp::Ordering;

/// Thresholds of the matcher.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MatchConfig {
    /// Minimum cosine between an observed and a snapshot feature to match. The standard sensor
    /// model puts a view at cos 0.95 to its instance and another instance of the same category
    /// at about 0.7, so 0.85 separates them with margin on both sides.
    pub match_cosine: f32,
    /// Two keypoints of the same label whose features are at least this similar are both
    /// ambiguous (not distinctive) and never matched.
    pub distinct_cosine: f32,
}

impl Default for MatchConfig {
    fn default() -> Self {
        Self {
            match_cosine: 0.85,
            distinct_cosine: 0.9,
        }
    }
}

impl MatchConfig {
    /// Checks both cosines: `match_cosine` in [−1, 1), `distinct_cosine` in [−1, 1].
    pub fn validate(&self) -> Result<(), ServoError> {
        check_range(
            "matching.match_cosine",
            f64::from(self.match_cosine),
            -1.0,
            1.0 - 1e-6,
            "must be in [-1, 1) (the similarity weights divide by 1 - match_cosine)",
        )?;
        check_range(
            "matching.distinct_cosine",
            f64::from(self.distinct_cosine),
            -1.0,
            1.0,
            "must be in [-1, 1]",
        )
    }
}

/// One correspondence.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Match {
    /// Index of the keypoint in the observation.
    pub observation_index: usize,
    /// Index of the keypoint in the snapshot.
    pub snapshot_index: usize,
    /// Cosine of the two features.
    pub similarity: f32,
}

/// A navigation node's snapshot, ready to be servoed to: its keypoints (bearings in any fixed
/// frame, the path graph uses the world frame — see the crate docs, "Frames"), which of them are
/// distinctive (decided once, with the [`MatchConfig`] given to [`Snapshot::new`]), and the
/// features' norms and label order precomputed so that a servo step does not redo them.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    keypoints: Vec<Keypoint>,
    feature_dim: usize,
    distinctive: Vec<bool>,
    inv_norms: Vec<f32>,
    /// Indices of the distinctive keypoints, sorted by (label, index).
    by_label: Vec<usize>,
}

impl Snapshot {
    /// Validates the keypoints and precomputes what matching needs.
    ///
    /// # Arguments
    /// `keypoints` — the node's keypoints (bearings in (−π, π], features of one dimension,
    /// taken from the first keypoint); `cfg` — its `distinct_cosine` decides distinctiveness.
    ///
    /// # Returns
    /// [`ServoError::EmptySnapshot`] for no keypoints, [`ServoError::Snapshot`] naming the first
    /// malformed keypoint, [`ServoError::Config`] for a bad `cfg`.
    ///
    /// # Complexity
    /// O(n·d + Σ_label k²·d) for n keypoints of dimension d, k per label.
    pub fn new(keypoints: Vec<Keypoint>, cfg: &MatchConfig) -> Result<Self, ServoError> {
        cfg.validate()?;
        let feature_dim = keypoints
            .first()
            .map(|k| k.feature.len())
            .ok_or(ServoError::EmptySnapshot)?;
        validate_keypoints(&keypoints, feature_dim)?;
        let inv_norms: Vec<f32> = keypoints.iter().map(|k| inv_norm(&k.feature)).collect();
        let distinctive = distinctive_with_norms(&keypoints, &inv_norms, cfg.distinct_cosine);
        let mut by_label: Vec<usize> = (0..keypoints.len()).filter(|&i| distinctive[i]).collect();
        by_label.sort_by(|&a, &b| keypoints[a].label.cmp(&keypoints[b].label).then(a.cmp(&b)));
        Ok(Self {
            keypoints,
            feature_dim,
            distinctive,
            inv_norms,
            by_label,
        })
    }

    /// A snapshot with no keypoints: it matches nothing. The target of a route node that
    /// was mapped with no keypoints at all, passed on the range-aided pose estimate alone
    /// (a blind relay, [`crate::executor`]); [`Snapshot::new`] refuses an empty list.
    pub fn empty() -> Self {
        Self {
            keypoints: Vec::new(),
            feature_dim: 0,
            distinctive: Vec::new(),
            inv_norms: Vec::new(),
            by_label: Vec::new(),
        }
    }

    /// The keypoints, as given.
    pub fn keypoints(&self) -> &[Keypoint] {
        &self.keypoints
    }

    /// The feature dimension.
    pub fn feature_dim(&self) -> usize {
        self.feature_dim
    }

    /// Whether keypoint `index` is distinctive (`false` for an index out of range).
    pub fn is_distinctive(&self, index: usize) -> bool {
        self.distinctive.get(index).copied().unwrap_or(false)
    }

    /// How many keypoints are distinctive.
    pub fn distinctive_count(&self) -> usize {
        self.by_label.len()
    }
}

/// Which keypoints of one view are distinctive (paper §III-D.3: "a keypoint is preserved if its
/// label is unique within the observation, or, for repeated labels, its feature embedding
/// differs sufficiently from the other detections according to a cosine similarity threshold").
///
/// # Arguments
/// `keypoints` — one view; `distinct_cosine` — same-label keypoints at or above this cosine are
/// ambiguous. Features of different lengths count as different.
///
/// # Returns
/// One flag per keypoint, in order.
///
/// # Complexity
/// O(n log n + Σ_label k²·d).
///
/// # Example
/// ```
/// use opg_core::observation::Keypoint;
/// let kp = |label: &str, f: [f32; 2]| Keypoint {
///     bearing_rad: 0.0, range_m: None, label: label.into(), feature: f.to_vec(),
///     confidence: 1.0, object: None,
/// };
/// let view = [kp("mug", [1.0, 0.0]), kp("mug", [0.99, 0.14]), kp("sofa", [0.0, 1.0])];
/// assert_eq!(opg_servo::distinctive(&view, 0.9), vec![false, false, true]);
/// ```
pub fn distinctive(keypoints: &[Keypoint], distinct_cosine: f32) -> Vec<bool> {
    let inv: Vec<f32> = keypoints.iter().map(|k| inv_norm(&k.feature)).collect();
    distinctive_with_norms(keypoints, &inv, distinct_cosine)
}

fn distinctive_with_norms(keypoints: &[Keypoint], inv: &[f32], distinct_cosine: f32) -> Vec<bool> {
    let mut order: Vec<usize> = (0..keypoints.len()).collect();
    order.sort_by(|&a, &b| keypoints[a].label.cmp(&keypoints[b].label).then(a.cmp(&b)));
    let mut out = vec![true; keypoints.len()];
    for group in order.chunk_by(|&a, &b| keypoints[a].label == keypoints[b].label) {
        mark_ambiguous(group, keypoints, inv, distinct_cosine, &mut out);
    }
    out
}

/// Within one label group, clears the flag of every pair at or above `distinct_cosine`.
fn mark_ambiguous(
    group: &[usize],
    keypoints: &[Keypoint],
    inv: &[f32],
    distinct_cosine: f32,
    flags: &mut [bool],
) {
    for (n, &a) in group.iter().enumerate() {
        for &b in &group[n + 1..] {
            let (fa, fb) = (&keypoints[a].feature, &keypoints[b].feature);
            if fa.len() == fb.len() && dot(fa, fb) * inv[a] * inv[b] >= distinct_cosine {
                flags[a] = false;
                flags[b] = false;
            }
        }
    }
}

/// Matches the observation's keypoints to the snapshot's (see the module docs).
///
/// Observed keypoints that could not be compared — a feature of another dimension than the
/// snapshot's, a non-finite or out-of-range bearing — are skipped, never a panic: the caller
/// validates observations at the edge (`Observation::validate`), this keeps the law total.
///
/// # Arguments
/// `observation` — the current view's keypoints (base frame); `snapshot` — the target node;
/// `cfg` — thresholds (its `distinct_cosine` applies to the observation; the snapshot's
/// distinctiveness was decided when it was built).
///
/// # Returns
/// The matches, sorted by snapshot index; at most one per keypoint on either side.
///
/// # Complexity
/// O(n log n + Σ_label (p·q + p²)·d) for n observed keypoints, p observed and q snapshot
/// keypoints per label, dimension d.
pub fn match_keypoints(
    observation: &[Keypoint],
    snapshot: &Snapshot,
    cfg: &MatchConfig,
) -> Vec<Match> {
    let dim = snapshot.feature_dim;
    let usable = |k: &Keypoint| {
        k.feature.len() == dim
            && k.bearing_rad.is_finite()
            && k.bearing_rad.abs() <= std::f64::consts::PI + 1e-9
    };
    let mut obs_order: Vec<usize> = (0..observation.len())
        .filter(|&i| usable(&observation[i]))
        .collect();
    obs_order.sort_by(|&a, &b| {
        observation[a]
            .label
            .cmp(&observation[b].label)
            .then(a.cmp(&b))
    });
    let mut matches = Vec::new();
    let mut sims: Vec<f32> = Vec::new();
    let mut obs_inv: Vec<f32> = Vec::new();
    let mut obs_flags: Vec<bool> = Vec::new();
    let snap_groups = snapshot
        .by_label
        .chunk_by(|&a, &b| snapshot.keypoints[a].label == snapshot.keypoints[b].label);
    let mut obs_groups = obs_order
        .chunk_by(|&a, &b| observation[a].label == observation[b].label)
        .peekable();
    // Merge-join of the two label-sorted lists: only equal labels are ever compared.
    for sg in snap_groups {
        let label = &snapshot.keypoints[sg[0]].label;
        while obs_groups
            .peek()
            .is_some_and(|og| observation[og[0]].label < *label)
        {
            obs_groups.next();
        }
        let Some(og) = obs_groups.next_if(|og| observation[og[0]].label == *label) else {
            continue;
        };
        obs_inv.clear();
        obs_inv.extend(og.iter().map(|&i| inv_norm(&observation[i].feature)));
        // Observation-side distinctiveness, within the group.
        obs_flags.clear();
        obs_flags.resize(og.len(), true);
        for a in 0..og.len() {
            for b in a + 1..og.len() {
                let c = dot(&observation[og[a]].feature, &observation[og[b]].feature)
                    * obs_inv[a]
                    * obs_inv[b];
                if c >= cfg.distinct_cosine {
                    obs_flags[a] = false;
                    obs_flags[b] = false;
                }
            }
        }
        // Similarity table, NaN for pairs that are no candidate.
        sims.clear();
        for (a, &oi) in og.iter().enumerate() {
            for &si in sg {
                let c = if obs_flags[a] {
                    dot(&observation[oi].feature, &snapshot.keypoints[si].feature)
                        * obs_inv[a]
                        * snapshot.inv_norms[si]
                } else {
                    f32::NAN
                };
                sims.push(if c >= cfg.match_cosine { c } else { f32::NAN });
            }
        }
        let q = sg.len();
        let best_in = |values: &mut dyn Iterator<Item = (usize, f32)>| -> Option<usize> {
            // Highest similarity; the lower index wins ties (indices arrive ascending).
            let mut best: Option<(usize, f32)> = None;
            for (i, s) in values {
                if s.is_nan() {
                    continue;
                }
                if best.is_none_or(|(_, bs)| s.total_cmp(&bs) == Ordering::Greater) {
                    best = Some((i, s));
                }
            }
            best.map(|(i, _)| i)
        };
        for a in 0..og.len() {
            let Some(b) = best_in(&mut (0..q).map(|b| (b, sims[a * q + b]))) else {
                continue;
            };
            let back = best_in(&mut (0..og.len()).map(|a2| (a2, sims[a2 * q + b])));
            if back == Some(a) {
                matches.push(Match {
                    observation_index: og[a],
                    snapshot_index: sg[b],
                    similarity: sims[a * q + b],
                });
            }
        }
    }
    matches.sort_by_key(|m| m.snapshot_index);
    matches
}

/// `1/‖f‖`, 0 for a zero or non-finite norm (such a feature then matches nothing).
fn inv_norm(f: &[f32]) -> f32 {
    let n = dot(f, f).sqrt();
    if n.is_finite() && n > 0.0 {
        1.0 / n
    } else {
        0.0
    }
}

/// Dot product in eight independent lanes over fixed-size chunks (no bounds checks), so that
/// the compiler vectorises it.
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len().min(b.len());
    let (ca, ra) = a[..n].as_chunks::<8>();
    let (cb, rb) = b[..n].as_chunks::<8>();
    let mut acc = [0.0f32; 8];
    for (x, y) in ca.iter().zip(cb) {
        for l in 0..8 {
            acc[l] += x[l] * y[l];
        }
    }
    let tail: f32 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    acc.iter().sum::<f32>() + tail
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kp(label: &str, feature: &[f32]) -> Keypoint {
        Keypoint {
            bearing_rad: 0.0,
            range_m: None,
            label: label.into(),
            feature: feature.to_vec(),
            confidence: 1.0,
            object: None,
        }
    }

    fn snap(kps: Vec<Keypoint>) -> Snapshot {
        Snapshot::new(kps, &MatchConfig::default()).unwrap()
    }

    #[test]
    fn label_then_cosine() {
        let s = snap(vec![
            kp("mug", &[1.0, 0.0, 0.0]),
            kp("sofa", &[0.0, 1.0, 0.0]),
            kp("lamp", &[0.0, 0.0, 1.0]),
        ]);
        let obs = [
            kp("sofa", &[0.0, 1.0, 0.0]), // matches snapshot 1
            kp("cup", &[1.0, 0.0, 0.0]),  // same feature as the mug, other label
            kp("lamp", &[0.0, 0.6, 0.8]), // right label, cosine 0.8 < 0.85
        ];
        let m = match_keypoints(&obs, &s, &MatchConfig::default());
        assert_eq!(m.len(), 1, "{m:?}");
        assert_eq!((m[0].observation_index, m[0].snapshot_index), (0, 1));
        assert!((m[0].similarity - 1.0).abs() < 1e-6);
    }

    #[test]
    fn mutual_best_and_deterministic_ties() {
        // Two distinct chairs in the snapshot, three observed chairs.
        let s = snap(vec![kp("chair", &[1.0, 0.0]), kp("chair", &[0.0, 1.0])]);
        let c = |deg: f32| {
            let r = deg.to_radians();
            [r.cos(), r.sin()]
        };
        let obs = [
            kp("chair", &c(10.0)), // best for snapshot 0 (cos 0.985), distinct from obs 1
            kp("chair", &c(80.0)), // best for snapshot 1
            kp("chair", &c(45.0)), // 0.707 to both: below the threshold
        ];
        let m = match_keypoints(&obs, &s, &MatchConfig::default());
        let pairs: Vec<_> = m
            .iter()
            .map(|m| (m.observation_index, m.snapshot_index))
            .collect();
        assert_eq!(pairs, vec![(0, 0), (1, 1)]);

        // One snapshot keypoint, two observed ones as good as each other but distinct from
        // each other (cos 0.866 < 0.9): the lower index wins, the other stays unmatched.
        let s = snap(vec![kp("vase", &[1.0, 0.0])]);
        let obs = [kp("vase", &c(-15.0)), kp("vase", &c(15.0))];
        let m = match_keypoints(&obs, &s, &MatchConfig::default());
        assert_eq!(m.len(), 1);
        assert_eq!(m[0].observation_index, 0);
    }

    #[test]
    fn ambiguous_keypoints_are_not_matched() {
        // Two near-identical books in the snapshot: neither is distinctive.
        let s = snap(vec![
            kp("book", &[1.0, 0.0]),
            kp("book", &[0.995, 0.0998]),
            kp("bed", &[0.0, 1.0]),
        ]);
        assert!(!s.is_distinctive(0) && !s.is_distinctive(1) && s.is_distinctive(2));
        assert_eq!(s.distinctive_count(), 1);
        let obs = [kp("book", &[1.0, 0.0]), kp("bed", &[0.0, 1.0])];
        let m = match_keypoints(&obs, &s, &MatchConfig::default());
        assert_eq!(m.len(), 1);
        assert_eq!(m[0].snapshot_index, 2);

        // Two near-identical observed mugs: ambiguous on the observation side.
        let s = snap(vec![kp("mug", &[1.0, 0.0])]);
        let obs = [kp("mug", &[1.0, 0.0]), kp("mug", &[0.99, 0.14])];
        assert!(match_keypoints(&obs, &s, &MatchConfig::default()).is_empty());
    }

    #[test]
    fn malformed_observed_keypoints_are_skipped() {
        let s = snap(vec![kp("mug", &[1.0, 0.0]), kp("bed", &[0.0, 1.0])]);
        let mut bad_bearing = kp("bed", &[0.0, 1.0]);
        bad_bearing.bearing_rad = f64::NAN;
        let obs = [
            kp("mug", &[1.0, 0.0, 0.0]),
            bad_bearing,
            kp("mug", &[0.0, 0.0]),
        ];
        assert!(match_keypoints(&obs, &s, &MatchConfig::default()).is_empty());
    }

    #[test]
    fn snapshot_errors_name_the_problem() {
        let cfg = MatchConfig::default();
        assert_eq!(Snapshot::new(vec![], &cfg), Err(ServoError::EmptySnapshot));
        let e = Snapshot::new(vec![kp("a", &[1.0]), kp("b", &[1.0, 0.0])], &cfg).unwrap_err();
        assert!(e.to_string().contains("keypoint 1"), "{e}");
        let bad = MatchConfig {
            match_cosine: 1.0,
            ..cfg
        };
        let e = Snapshot::new(vec![kp("a", &[1.0])], &bad).unwrap_err();
        assert!(e.to_string().contains("matching.match_cosine"), "{e}");
    }

    #[test]
    fn dot_handles_tails() {
        let a: Vec<f32> = (0..19).map(|i| i as f32).collect();
        let want: f32 = a.iter().map(|x| x * x).sum();
        assert_eq!(dot(&a, &a), want);
    }
}
