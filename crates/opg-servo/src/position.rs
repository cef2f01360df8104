//! Range-aided position fixes (beyond the paper; used by the route executor when
//! [`ExecutorConfig::range_aid`](crate::ExecutorConfig::range_aid) is set).
//!
//! The angular-sector law ([`crate::law`]) uses bearings only. Its error `‖e‖` is a poor
//! measure of the distance to the node when the matched keypoints are few or bunched in one
//! direction (a node by a wall sees most objects on one side): the sectors are then small and
//! so are their errors, metres away from the node. A map snapshot also carries ranges (the
//! fused objects' distances from the node) and a depth-sensing robot observes them (σ ≈ 5 %), so
//! the node's position in the base frame follows from the matched keypoints by a 2D rigid fit
//! (weighted Procrustes): snapshot points `p_i = r_i^g (cos θ_i^g, sin θ_i^g)` in the node's
//! frame, observed points `q_i = r_i^c (cos θ_i^c, sin θ_i^c)` in the base frame, `q ≈ R p + t`;
//! `t` is the node's origin in the base frame. Matches whose residual is far off (a wrong
//! correspondence, a badly fused object) are dropped one at a time.

use crate::matching::{Snapshot, match_keypoints};
use crate::{MatchConfig, ServoError, check_range};
use opg_core::observation::Observation;
use serde::{Deserialize, Serialize};

/// Settings of range-aided execution.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RangeAid {
    /// Ranged matches a fix needs (at least 2).
    pub min_matches: usize,
    /// A fix whose RMS residual exceeds this is rejected; single matches above it are dropped
    /// first (m).
    pub max_residual_m: f64,
    /// A relay is passed when the fixed distance to it is below this (m).
    pub relay_radius_m: f64,
    /// A relay is also passed once the fixed distance came below this (m) and has grown by
    /// more than [`RangeAid::relay_pass_margin_m`] since: the robot is going past it.
    pub relay_pass_radius_m: f64,
    /// See [`RangeAid::relay_pass_radius_m`] (m).
    pub relay_pass_margin_m: f64,
    /// The final node (every node when stopping at each) is reached when the fixed distance is
    /// below this (m).
    pub arrival_radius_m: f64,
    /// Within this distance (m) the paper's law drives; farther out the robot heads straight
    /// for the fixed node. Default 0 (the fix drives throughout): with map snapshots the law
    /// near the node dithers and drifts (fixture E5, stop at every node: NSR 0.20 with 0.5 m
    /// against 1.00 with 0).
    pub law_radius_m: f64,
    /// Speed per metre of fixed distance when heading for the node (1/s), capped by the law's
    /// `max_speed_m_s`.
    pub gain_per_s: f64,
    /// Dead reckoning between fixes (m; 0 disables): a fix on any node of the route whose map
    /// position is known gives the robot's pose in the map frame, which odometry carries on;
    /// when the current target has no fix (its objects are behind a wall until the robot is
    /// through the door) the robot heads for the target's map position through that pose for
    /// up to this distance driven since the last fix, instead of rotating in place; a
    /// re-localisation within it keeps to nodes near the estimate
    /// ([`RELOCALISE_AGREE_M`](crate::RELOCALISE_AGREE_M)). Default 12 (was 6): in the
    /// realistic condition long object-poor edges run past 6 m without a fix; on
    /// `realistic:seed=2` (E5, range-aided) the estimate was still within 0.12–0.62 m of the
    /// truth when 6 m ran out, and the robot then turned in place until it asked to
    /// re-localise, and the localiser placed it 7–10 m off
    /// (crates/opg-eval/examples/e5_debug.rs). Odometry drifts by about 1 % of the distance.
    /// It is also how long a blind relay (a route node with too few keypoints to servo to,
    /// [`RouteExecutor::is_blind`](crate::RouteExecutor::is_blind)) can be passed on the
    /// estimate.
    pub dead_reckoning_m: f64,
}

impl Default for RangeAid {
    fn default() -> Self {
        RangeAid {
            min_matches: 3,
            max_residual_m: 0.35,
            relay_radius_m: 0.15,
            relay_pass_radius_m: 0.25,
            relay_pass_margin_m: 0.04,
            arrival_radius_m: 0.1,
            law_radius_m: 0.0,
            gain_per_s: 1.0,
            dead_reckoning_m: 12.0,
        }
    }
}

impl RangeAid {
    /// Checks every value; the error names the field.
    pub fn validate(&self) -> Result<(), ServoError> {
        let pos = "must be finite and > 0";
        check_range(
            "range_aid.min_matches",
            self.min_matches as f64,
            2.0,
            1e9,
            "must be at least 2",
        )?;
        check_range(
            "range_aid.max_residual_m",
            self.max_residual_m,
            1e-9,
            1e6,
            pos,
        )?;
        check_range(
            "range_aid.relay_radius_m",
            self.relay_radius_m,
            1e-9,
            1e6,
            pos,
        )?;
        check_range(
            "range_aid.relay_pass_radius_m",
            self.relay_pass_radius_m,
            0.0,
            1e6,
            "must be finite and ≥ 0",
        )?;
        check_range(
            "range_aid.relay_pass_margin_m",
            self.relay_pass_margin_m,
            0.0,
            1e6,
            "must be finite and ≥ 0",
        )?;
        check_range(
            "range_aid.arrival_radius_m",
            self.arrival_radius_m,
            1e-9,
            1e6,
            pos,
        )?;
        check_range(
            "range_aid.law_radius_m",
            self.law_radius_m,
            0.0,
            1e6,
            "must be finite and ≥ 0",
        )?;
        check_range("range_aid.gain_per_s", self.gain_per_s, 1e-9, 1e6, pos)?;
        check_range(
            "range_aid.dead_reckoning_m",
            self.dead_reckoning_m,
            0.0,
            1e6,
            "must be finite and ≥ 0",
        )
    }
}

/// A position fix of the node in the base frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RangeFix {
    /// The node's position in the base frame (m).
    pub node_base_xy_m: [f64; 2],
    /// Its distance (m).
    pub distance_m: f64,
    /// The rotation from the snapshot's bearing frame to the base frame (rad): a direction at
    /// angle `a` in the snapshot's frame is at `a + rotation_rad` in the base frame.
    pub rotation_rad: f64,
    /// RMS residual of the fit (m).
    pub residual_m: f64,
    /// Matches used.
    pub matches: usize,
}

/// Weighted 2D Procrustes `q ≈ R p + t`; returns (t, R's angle, residuals).
fn fit(p: &[[f64; 2]], q: &[[f64; 2]], w: &[f64]) -> ([f64; 2], f64, Vec<f64>) {
    let sw: f64 = w.iter().sum::<f64>().max(1e-12);
    let mean = |v: &[[f64; 2]]| {
        let mut m = [0.0; 2];
        for (x, wi) in v.iter().zip(w) {
            m[0] += wi * x[0];
            m[1] += wi * x[1];
        }
        [m[0] / sw, m[1] / sw]
    };
    let (pm, qm) = (mean(p), mean(q));
    let (mut dot, mut cross) = (0.0, 0.0);
    for ((a, b), wi) in p.iter().zip(q).zip(w) {
        let (ax, ay) = (a[0] - pm[0], a[1] - pm[1]);
        let (bx, by) = (b[0] - qm[0], b[1] - qm[1]);
        dot += wi * (ax * bx + ay * by);
        cross += wi * (ax * by - ay * bx);
    }
    let angle = cross.atan2(dot);
    let (s, c) = angle.sin_cos();
    let t = [
        qm[0] - (c * pm[0] - s * pm[1]),
        qm[1] - (s * pm[0] + c * pm[1]),
    ];
    let res = p
        .iter()
        .zip(q)
        .map(|(a, b)| {
            let x = c * a[0] - s * a[1] + t[0];
            let y = s * a[0] + c * a[1] + t[1];
            (x - b[0]).hypot(y - b[1])
        })
        .collect();
    (t, angle, res)
}

/// The node's position in the base frame from the matched keypoints that carry ranges on both
/// sides (module docs).
///
/// # Arguments
/// `obs` — the current view; `goal` — the node's snapshot; `matching` — the correspondence
/// thresholds; `aid` — minimum matches and residual bound.
///
/// # Returns
/// `None` with fewer than `aid.min_matches` ranged matches (after dropping outliers) or when
/// the fit's RMS residual exceeds `aid.max_residual_m`.
///
/// # Complexity
/// Matching, then O(n²) for n ranged matches (outliers dropped one at a time).
pub fn range_fix(
    obs: &Observation,
    goal: &Snapshot,
    matching: &MatchConfig,
    aid: &RangeAid,
) -> Option<RangeFix> {
    let tau = f64::from(matching.match_cosine);
    let point = |bearing: f64, range: f64| [range * bearing.cos(), range * bearing.sin()];
    let mut p = Vec::new();
    let mut q = Vec::new();
    let mut w = Vec::new();
    for m in match_keypoints(&obs.keypoints, goal, matching) {
        let (o, g) = (
            &obs.keypoints[m.observation_index],
            &goal.keypoints()[m.snapshot_index],
        );
        let (Some(rc), Some(rg)) = (o.range_m, g.range_m) else {
            continue;
        };
        if !(rc.is_finite() && rg.is_finite() && rc >= 0.0 && rg >= 0.0) {
            continue;
        }
        p.push(point(g.bearing_rad, rg));
        q.push(point(o.bearing_rad, rc));
        w.push(((f64::from(m.similarity) - tau) / (1.0 - tau)).clamp(0.05, 1.0));
    }
    let min = aid.min_matches.max(2);
    loop {
        if p.len() < min {
            return None;
        }
        let (t, rotation_rad, res) = fit(&p, &q, &w);
        let rms = (res.iter().map(|r| r * r).sum::<f64>() / res.len() as f64).sqrt();
        let (worst, worst_r) = res
            .iter()
            .copied()
            .enumerate()
            .fold((0, -1.0), |b, (i, r)| if r > b.1 { (i, r) } else { b });
        if worst_r > aid.max_residual_m && p.len() > min {
            p.swap_remove(worst);
            q.swap_remove(worst);
            w.swap_remove(worst);
            continue;
        }
        if rms > aid.max_residual_m {
            return None;
        }
        return Some(RangeFix {
            node_base_xy_m: t,
            distance_m: t[0].hypot(t[1]),
            rotation_rad,
            residual_m: rms,
            matches: p.len(),
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opg_core::geometry::wrap_angle;
    use opg_core::observation::Keypoint;

    const KEYS: [[f64; 2]; 5] = [
        [2.5, 0.6],
        [-1.2, 2.2],
        [-0.8, -2.4],
        [1.5, -2.0],
        [0.3, 3.0],
    ];
    const LABELS: [&str; 5] = ["sofa", "lamp", "bed", "desk", "tv"];

    /// Keypoints seen from `pos` with heading `yaw` (world objects KEYS).
    fn view(pos: [f64; 2], yaw: f64, range_scale: f64) -> Vec<Keypoint> {
        KEYS.iter()
            .zip(LABELS)
            .enumerate()
            .map(|(i, (k, l))| {
                let (dx, dy) = (k[0] - pos[0], k[1] - pos[1]);
                let mut f = vec![0.0; 5];
                f[i] = 1.0;
                Keypoint {
                    bearing_rad: wrap_angle(dy.atan2(dx) - yaw),
                    range_m: Some(dx.hypot(dy) * range_scale),
                    label: l.into(),
                    feature: f,
                    confidence: 1.0,
                    object: None,
                }
            })
            .collect()
    }

    #[test]
    fn fix_recovers_the_node_in_the_base_frame() {
        let snap = Snapshot::new(view([0.0, 0.0], 0.3, 1.0), &MatchConfig::default()).unwrap();
        // Robot at (1, -0.5) facing +y (yaw π/2): the node (origin) is at world (−1, 0.5) from
        // it, i.e. base (0.5, 1.0).
        let obs = Observation {
            fov_rad: std::f64::consts::TAU,
            keypoints: view([1.0, -0.5], std::f64::consts::FRAC_PI_2, 1.0),
        };
        let f = range_fix(&obs, &snap, &MatchConfig::default(), &RangeAid::default()).unwrap();
        assert!((f.node_base_xy_m[0] - 0.5).abs() < 1e-9, "{f:?}");
        assert!((f.node_base_xy_m[1] - 1.0).abs() < 1e-9, "{f:?}");
        assert!((f.distance_m - 1.25f64.sqrt()).abs() < 1e-9);
        // Snapshot bearings at yaw 0.3, base at yaw π/2: world directions turn by 0.3 − π/2.
        let want = wrap_angle(0.3 - std::f64::consts::FRAC_PI_2);
        assert!((f.rotation_rad - want).abs() < 1e-9, "{f:?}");
        assert_eq!(f.matches, 5);
    }

    #[test]
    fn an_outlier_is_dropped_and_too_few_matches_give_none() {
        let snap = Snapshot::new(view([0.0, 0.0], 0.0, 1.0), &MatchConfig::default()).unwrap();
        let mut kp = view([0.4, 0.2], 1.0, 1.0);
        kp[2].range_m = kp[2].range_m.map(|r| r + 1.5);
        let obs = Observation {
            fov_rad: std::f64::consts::TAU,
            keypoints: kp.clone(),
        };
        let f = range_fix(&obs, &snap, &MatchConfig::default(), &RangeAid::default()).unwrap();
        assert_eq!(f.matches, 4);
        assert!((f.distance_m - 0.2f64.hypot(0.4)).abs() < 1e-6, "{f:?}");
        // Two ranged matches are fewer than the three asked for.
        let obs = Observation {
            fov_rad: std::f64::consts::TAU,
            keypoints: kp[..2].to_vec(),
        };
        assert!(range_fix(&obs, &snap, &MatchConfig::default(), &RangeAid::default()).is_none());
        // Without ranges: nothing to fit.
        let mut kp = view([0.4, 0.2], 1.0, 1.0);
        for k in &mut kp {
            k.range_m = None;
        }
        let obs = Observation {
            fov_rad: std::f64::consts::TAU,
            keypoints: kp,
        };
        assert!(range_fix(&obs, &snap, &MatchConfig::default(), &RangeAid::default()).is_none());
    }

    #[test]
    fn config_is_checked() {
        assert!(RangeAid::default().validate().is_ok());
        let bad = RangeAid {
            relay_radius_m: f64::NAN,
            ..RangeAid::default()
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("relay_radius_m")
        );
    }
}
