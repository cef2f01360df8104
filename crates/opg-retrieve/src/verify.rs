//! Geometric verification of a retrieved node: where, relative to the node, the observation was
//! taken, from the objects both see (an extension of the paper's §III-D.2 retrieval, which
//! stops at the best descriptor).
//!
//! Why: nodes a metre apart see the same objects at nearly the same bearings, so their
//! descriptors are nearly equal and the best descriptor is often the neighbour of the right
//! node (E3 with descriptors alone: R@1 0.70, R@3 0.92; verified, R@1 0.91). Ranges tell them
//! apart: with the heading of the best shift, the detections and the node's snapshot keypoints
//! of the same objects give the robot's offset from the node, and so the node nearest to the
//! robot. This is classic geometric verification
//! of place-recognition candidates, on a handful of keypoints per candidate (microseconds), with
//! no metric map: only the node's own snapshot.

use opg_core::observation::Keypoint;

/// How verification pairs detections with snapshot keypoints, and when it trusts the result.
#[derive(Clone, Debug, PartialEq)]
pub struct VerifyConfig {
    /// Gates of the successive pairing rounds (m): a detection pairs with the same-label
    /// snapshot keypoint nearest to where the current offset puts it, if within the gate plus
    /// [`VerifyConfig::gate_per_range`] × its range. Default `[1.2, 0.6, 0.35]`: the first
    /// round starts at zero offset and must reach a robot up to ~1 m off the node; the last one
    /// keeps pairs consistent to the range noise (σ 5 % of 3–4 m) plus the map's centroid error.
    pub gates_m: Vec<f64>,
    /// Extra gate per metre of range (range noise grows with range). Default 0.05.
    pub gate_per_range: f64,
    /// Pairs needed to trust an offset. Default 3: two pairs of a symmetric layout can agree on
    /// a wrong offset; three rarely do.
    pub min_inliers: usize,
}

impl Default for VerifyConfig {
    fn default() -> Self {
        Self {
            gates_m: vec![1.2, 0.6, 0.35],
            gate_per_range: 0.05,
            min_inliers: 3,
        }
    }
}

/// The offset found by [`verify`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Verified {
    /// The robot's position minus the node's, in the snapshot's (world) frame (m).
    pub offset_xy_m: [f64; 2],
    /// The correction to the heading that the pairs imply (rad): the robot's heading is the
    /// descriptor's plus this.
    pub heading_correction_rad: f64,
    /// Detections paired in the last round.
    pub inliers: usize,
    /// RMS distance of the paired detections from their keypoints after the offset (m).
    pub rms_m: f64,
}

/// Verifies that `observation` (base-frame bearings with ranges) was taken near the node whose
/// `snapshot` (world bearings, ranges) is given, for the robot heading `heading_rad` (the best
/// shift of the descriptor match).
///
/// Each ranged detection becomes a point in the snapshot's frame relative to the robot,
/// `o_i = r_i (cos(b_i + ψ), sin(b_i + ψ))`, each ranged snapshot keypoint a point relative to
/// the node, `s_j`. Starting from the identity, every round pairs each detection with the
/// same-label keypoint nearest to `R(θ) o_i + t` within the round's gate (shrinking from round
/// to round, so a wrong pair of the first round is dropped later), and fits the rigid transform
/// `(θ, t)` to the pairs by least squares (2D Procrustes). The offset is `t` (where the robot's
/// origin lands); θ corrects the descriptor's heading, whose 10° bins leave a few degrees of
/// error that would otherwise move the offset by `range × error`.
///
/// # Returns
/// `None` when fewer than `cfg.min_inliers` detections pair in some round (or there are no
/// ranges); otherwise the offset, the pairs of the last round and their RMS residual.
///
/// # Complexity
/// O(rounds · n · m) for n detections and m snapshot keypoints (both ~10).
pub fn verify(
    observation: &[Keypoint],
    heading_rad: f64,
    snapshot: &[Keypoint],
    cfg: &VerifyConfig,
) -> Option<Verified> {
    let to_xy = |bearing: f64, range: f64| [range * bearing.cos(), range * bearing.sin()];
    let obs: Vec<(&str, [f64; 2], f64)> = observation
        .iter()
        .filter_map(|k| {
            let r = k.range_m?;
            Some((k.label.as_str(), to_xy(k.bearing_rad + heading_rad, r), r))
        })
        .collect();
    let snap: Vec<(&str, [f64; 2])> = snapshot
        .iter()
        .filter_map(|k| Some((k.label.as_str(), to_xy(k.bearing_rad, k.range_m?))))
        .collect();
    // Current transform: snapshot point ≈ R(θ) o + t, starting at the descriptor's heading
    // (θ = 0 on top of ψ) and zero offset.
    let mut theta = 0.0f64;
    let mut t = [0.0f64; 2];
    let mut last = None;
    for &gate in &cfg.gates_m {
        let (sn, cs) = theta.sin_cos();
        let mut pairs: Vec<([f64; 2], [f64; 2])> = Vec::with_capacity(obs.len());
        for (label, o, r) in &obs {
            let p = [cs * o[0] - sn * o[1] + t[0], sn * o[0] + cs * o[1] + t[1]];
            let g = gate + cfg.gate_per_range * r;
            let best = snap
                .iter()
                .filter(|(l, _)| l == label)
                .map(|(_, s)| (s, (s[0] - p[0]).hypot(s[1] - p[1])))
                .filter(|(_, d)| *d <= g)
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((s, _)) = best {
                pairs.push((*o, *s));
            }
        }
        if pairs.len() < cfg.min_inliers.max(1) {
            return None;
        }
        // 2D Procrustes (rigid, least squares): rotation from the centred cross-covariance,
        // translation between the centroids.
        let n = pairs.len() as f64;
        let mo = pairs
            .iter()
            .fold([0.0; 2], |a, (o, _)| [a[0] + o[0] / n, a[1] + o[1] / n]);
        let ms = pairs
            .iter()
            .fold([0.0; 2], |a, (_, s)| [a[0] + s[0] / n, a[1] + s[1] / n]);
        let (mut dot, mut cross) = (0.0, 0.0);
        for (o, s) in &pairs {
            let (ox, oy, sx, sy) = (o[0] - mo[0], o[1] - mo[1], s[0] - ms[0], s[1] - ms[1]);
            dot += ox * sx + oy * sy;
            cross += ox * sy - oy * sx;
        }
        theta = cross.atan2(dot);
        let (sn, cs) = theta.sin_cos();
        t = [
            ms[0] - (cs * mo[0] - sn * mo[1]),
            ms[1] - (sn * mo[0] + cs * mo[1]),
        ];
        let sq: f64 = pairs
            .iter()
            .map(|(o, s)| {
                let p = [cs * o[0] - sn * o[1] + t[0], sn * o[0] + cs * o[1] + t[1]];
                (s[0] - p[0]).powi(2) + (s[1] - p[1]).powi(2)
            })
            .sum();
        last = Some((pairs.len(), (sq / n).sqrt()));
    }
    let (inliers, rms_m) = last?;
    Some(Verified {
        offset_xy_m: t,
        heading_correction_rad: theta,
        inliers,
        rms_m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kp(label: &str, bearing_rad: f64, range_m: f64) -> Keypoint {
        Keypoint {
            bearing_rad,
            range_m: Some(range_m),
            label: label.into(),
            feature: vec![1.0],
            confidence: 1.0,
            object: None,
        }
    }

    /// Objects at world positions; the snapshot from `node`, the observation from `robot`
    /// facing `yaw`.
    fn views(
        objects: &[(&str, [f64; 2])],
        node: [f64; 2],
        robot: [f64; 2],
        yaw: f64,
    ) -> (Vec<Keypoint>, Vec<Keypoint>) {
        let view = |at: [f64; 2], yaw: f64| {
            objects
                .iter()
                .map(|(l, p)| {
                    let (dx, dy) = (p[0] - at[0], p[1] - at[1]);
                    kp(l, dy.atan2(dx) - yaw, dx.hypot(dy))
                })
                .collect::<Vec<_>>()
        };
        (view(node, 0.0), view(robot, yaw))
    }

    const ROOM: &[(&str, [f64; 2])] = &[
        ("sofa", [3.0, 1.0]),
        ("table", [1.0, 3.0]),
        ("lamp", [-2.0, 2.0]),
        ("tv", [-1.0, -3.0]),
        ("chair", [2.5, -2.0]),
    ];

    #[test]
    fn recovers_the_offset_from_the_node() {
        let (snap, obs) = views(ROOM, [0.0, 0.0], [0.4, -0.3], 1.1);
        let v = verify(&obs, 1.1, &snap, &VerifyConfig::default()).unwrap();
        assert!((v.offset_xy_m[0] - 0.4).abs() < 1e-9, "{v:?}");
        assert!((v.offset_xy_m[1] + 0.3).abs() < 1e-9, "{v:?}");
        assert!(v.heading_correction_rad.abs() < 1e-9, "{v:?}");
        assert_eq!(v.inliers, 5);
        assert!(v.rms_m < 1e-9);
        // A descriptor heading 4° off is corrected, and the offset is still exact.
        let v = verify(
            &obs,
            1.1 - 4f64.to_radians(),
            &snap,
            &VerifyConfig::default(),
        )
        .unwrap();
        assert!(
            (v.heading_correction_rad - 4f64.to_radians()).abs() < 1e-9,
            "{v:?}"
        );
        assert!((v.offset_xy_m[0] - 0.4).abs() < 1e-9, "{v:?}");
        assert!((v.offset_xy_m[1] + 0.3).abs() < 1e-9, "{v:?}");
    }

    #[test]
    fn a_wrong_pair_is_gated_out() {
        let (snap, mut obs) = views(ROOM, [0.0, 0.0], [-0.5, 0.2], -0.4);
        // A false "lamp" detection 0.6 m from where the lamp is.
        obs.push(kp("lamp", 2.0, 2.6));
        let v = verify(&obs, -0.4, &snap, &VerifyConfig::default()).unwrap();
        assert!((v.offset_xy_m[0] + 0.5).abs() < 0.05, "{v:?}");
        assert!((v.offset_xy_m[1] - 0.2).abs() < 0.05, "{v:?}");
    }

    #[test]
    fn a_wrong_heading_or_too_few_objects_is_not_verified() {
        let (snap, obs) = views(ROOM, [0.0, 0.0], [0.2, 0.1], 0.5);
        // Off by 90°: the objects land nowhere near their keypoints.
        assert_eq!(
            verify(
                &obs,
                0.5 + std::f64::consts::FRAC_PI_2,
                &snap,
                &VerifyConfig::default()
            ),
            None
        );
        assert_eq!(
            verify(&obs[..2], 0.5, &snap, &VerifyConfig::default()),
            None
        );
        // No ranges: nothing to verify with.
        let bare: Vec<Keypoint> = obs
            .iter()
            .map(|k| Keypoint {
                range_m: None,
                ..k.clone()
            })
            .collect();
        assert_eq!(verify(&bare, 0.5, &snap, &VerifyConfig::default()), None);
    }
}
