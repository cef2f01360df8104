//! The angular-sector servo law of paper §III-D.3, equation by equation.
//!
//! With matches ordered by goal bearing, consecutive matches `i, i+1` (cyclically) bound a
//! *sector*. For each sector:
//!
//! - `α_i = θ_{i+1} − θ_i`, wrapped to [0, 2π), in the current (`c`) and goal (`g`) view;
//! - `e_i = α_i^c − α_i^g` (the paper's residual `e_i = (θ_{i+1}^c − θ_i^c) − (θ_{i+1}^g − θ_i^g)`),
//!   wrapped to (−π, π] (an angle difference is defined modulo 2π; see the code);
//! - `v_i = −(u_i + u_{i+1}) · e_i · cos(α_i^c / 2)` with `u_i` the unit vector toward keypoint
//!   `i` in the base frame (the paper's local velocity equation).
//!
//! Since `u_i + u_{i+1} = 2 cos(α_i^c/2) b_i` with `b_i` the unit bisector of the sector,
//! `v_i = −2 cos²(α_i^c/2) e_i b_i`: the `cos(α/2)` factor flips the sign of the edge sum
//! exactly when `α^c > π` (where `u_i + u_{i+1}` points out of the sector), so that `v_i` always
//! moves along the sector's bisector, the direction in which `α_i` grows — away from the
//! keypoints when the sector is too wide (`e_i > 0`, the robot is too close), toward them when
//! it is too narrow.
//!
//! The command is `u = K Σ w_i v_i / Σ w_i` (the paper's `u = K w e`, with the sum normalised by
//! the total weight — see [`ServoConfig::gain_m_s_per_rad`]), saturated at
//! [`ServoConfig::max_speed_m_s`]. The step terminates when the error is below
//! [`ServoConfig::epsilon_rad`] (the paper's `‖e‖ < ε`, measured as the RMS over sectors — see
//! [`ServoStep::error_rms_rad`]). The unicycle mapping is the paper's
//! `v = √(v_x² + v_y²)`, `ω = k · atan2(v_y, v_x)`.
//!
//! **Limited field of view.** With `fov < 2π` the robot sees only `|bearing| ≤ fov/2`; the
//! sector whose current arc runs through the hidden back (`bearing = π`) spans the unseen part
//! and says nothing about the seen arrangement, so it is dropped (with a panorama every sector
//! counts, the wrap-around one included).

use crate::matching::{Snapshot, match_keypoints};
use crate::{MatchConfig, ServoError, check_range};
use opg_core::geometry::wrap_angle;
use opg_core::observation::Observation;
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};

/// Fewer matches than this give [`ServoOutcome::InsufficientMatches`]: two sectors need three
/// keypoints, and two independent angles are what fixes a position in the plane.
pub const MIN_MATCHES: usize = 3;

/// Keypoints of `snapshot` the servo law uses: distinctive ones not nearer the node than
/// `cfg.min_goal_range_m` (the law drops those).
pub fn usable_keypoints(snapshot: &Snapshot, cfg: &ServoConfig) -> usize {
    snapshot
        .keypoints()
        .iter()
        .enumerate()
        .filter(|(i, k)| {
            snapshot.is_distinctive(*i) && k.range_m.is_none_or(|r| r >= cfg.min_goal_range_m)
        })
        .count()
}

/// Settings of the servo law; `Default` is what the simulated experiments use.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServoConfig {
    /// Correspondence thresholds.
    pub matching: MatchConfig,
    /// `K` (m/s per rad). The weighted sector velocities are *averaged* (divided by `Σ w_i`)
    /// before the gain, so one `K` serves snapshots of 4 or 40 keypoints alike (E4 sweeps the
    /// snapshot size); the paper's gain matrix absorbs that count.
    pub gain_m_s_per_rad: f64,
    /// Similarity weighting of the sectors (paper: `w_i` "derived from semantic similarity");
    /// `false` weighs every sector 1 (the E6 ablation "servo without weighting").
    pub weighting: bool,
    /// Lowest weight of a match: a match exactly at the threshold still counts this much.
    pub min_weight: f64,
    /// Snapshot keypoints nearer the node than this (when their range is known) are not used
    /// (m; 0 uses all). Their bearings swing by tens of degrees over a few decimetres of
    /// displacement, so from a start a metre away they mostly scramble the sector order and
    /// shrink the basin of convergence; the farther keypoints fix the position well enough
    /// (σ = 1.5° at 2.5 m is 7 cm). Not in the paper, whose snapshots come from node positions
    /// in open space; ours may sit next to furniture.
    pub min_goal_range_m: f64,
    /// Saturation of `|u|` (m/s).
    pub max_speed_m_s: f64,
    /// Termination threshold `ε` on the RMS sector error (rad). The standard bearing noise
    /// (σ = 1.5°) alone gives an RMS of about √2·σ ≈ 0.037 rad at the goal, so ε sits above it.
    pub epsilon_rad: f64,
    /// `k` of the unicycle mapping `ω = k · atan2(v_y, v_x)` (1/s).
    pub turn_gain_per_s: f64,
    /// Saturation of `|ω|` (rad/s).
    pub max_turn_rate_rad_s: f64,
    /// Unicycle: scale `v` by `max(0, cos(atan2(v_y, v_x)))`, so the robot turns on the spot
    /// toward a command behind it instead of driving forward away from the goal; `false` is the
    /// paper's `v = |u|` as written.
    pub speed_by_alignment: bool,
}

impl Default for ServoConfig {
    fn default() -> Self {
        Self {
            matching: MatchConfig::default(),
            gain_m_s_per_rad: 2.0,
            weighting: true,
            min_weight: 0.05,
            min_goal_range_m: 0.8,
            max_speed_m_s: 0.5,
            epsilon_rad: 0.05,
            turn_gain_per_s: 1.5,
            max_turn_rate_rad_s: 1.5,
            speed_by_alignment: true,
        }
    }
}

impl ServoConfig {
    /// Checks every value against its range; the error names the field.
    pub fn validate(&self) -> Result<(), ServoError> {
        self.matching.validate()?;
        let pos = "must be finite and > 0";
        check_range("gain_m_s_per_rad", self.gain_m_s_per_rad, 1e-12, 1e6, pos)?;
        check_range(
            "min_weight",
            self.min_weight,
            1e-6,
            1.0,
            "must be in (0, 1]",
        )?;
        check_range("max_speed_m_s", self.max_speed_m_s, 1e-12, 1e3, pos)?;
        check_range(
            "epsilon_rad",
            self.epsilon_rad,
            0.0,
            PI,
            "must be in [0, π]",
        )?;
        check_range("turn_gain_per_s", self.turn_gain_per_s, 1e-12, 1e6, pos)?;
        check_range(
            "max_turn_rate_rad_s",
            self.max_turn_rate_rad_s,
            1e-12,
            1e3,
            pos,
        )
    }
}

/// A velocity command in the base frame (REP-103: x forward, y left, z up; `angular_z_rad_s`
/// counter-clockwise seen from above), as in `geometry_msgs/Twist`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Forward speed (m/s).
    pub linear_x_m_s: f64,
    /// Leftward speed (m/s); 0 for a unicycle.
    pub linear_y_m_s: f64,
    /// Turn rate (rad/s), counter-clockwise positive.
    pub angular_z_rad_s: f64,
}

impl Twist {
    /// No motion.
    pub const ZERO: Twist = Twist {
        linear_x_m_s: 0.0,
        linear_y_m_s: 0.0,
        angular_z_rad_s: 0.0,
    };
}

/// What one servo step computed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ServoStep {
    /// Holonomic command `(v_x, v_y)` in the base frame, `ω = 0` (the heading is free).
    pub holonomic: Twist,
    /// Unicycle command `(v, ω)`: `linear_x_m_s = v`, `angular_z_rad_s = ω`, `linear_y = 0`.
    pub unicycle: Twist,
    /// RMS of the sector errors `e_i` (rad): the paper's `‖e‖` divided by `√(sectors)`, so that
    /// `ε` means the same for 3 or 30 keypoints (the L2 norm of pure bearing noise grows as
    /// `√n`, which would make a fixed `ε` unreachable for large snapshots).
    pub error_rms_rad: f64,
    /// The paper's `‖e‖`, the L2 norm of the sector errors (rad).
    pub error_norm_rad: f64,
    /// The paper's alignment objective `ℰ = Σ w_i |e_i|` (rad; weights 1 without weighting).
    pub objective_rad: f64,
    /// Matches used.
    pub matches: usize,
    /// Sectors used (the wrap-around sector is dropped with a limited field of view).
    pub sectors: usize,
}

/// The result of one servo step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ServoOutcome {
    /// Not there yet: drive with the step's commands.
    Moving(ServoStep),
    /// `‖e‖ < ε`: the goal is reached; the step's commands are zero.
    Converged(ServoStep),
    /// Too few correspondences for a command (fewer than [`MIN_MATCHES`] matches, or fewer
    /// than two usable sectors).
    InsufficientMatches {
        /// Matches found.
        matches: usize,
        /// Sectors usable.
        sectors: usize,
    },
}

impl ServoOutcome {
    /// The step, unless matches were insufficient.
    pub fn step(&self) -> Option<&ServoStep> {
        match self {
            ServoOutcome::Moving(s) | ServoOutcome::Converged(s) => Some(s),
            ServoOutcome::InsufficientMatches { .. } => None,
        }
    }

    /// The RMS sector error, unless matches were insufficient.
    pub fn error_rms_rad(&self) -> Option<f64> {
        self.step().map(|s| s.error_rms_rad)
    }
}

/// One correspondence as the law sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BearingPair {
    /// Bearing of the keypoint in the current view (rad, base frame).
    pub current_rad: f64,
    /// Bearing of the keypoint in the goal snapshot (rad, any fixed frame).
    pub goal_rad: f64,
    /// The match's weight in (0, 1] (1 without weighting).
    pub weight: f64,
}

/// One servo step: match, then [`servo_from_bearings`].
///
/// # Arguments
/// `obs` — the current view (base frame, its `fov_rad` decides the limited-FOV rule);
/// `goal` — the target node's snapshot; `cfg` — the law's settings (assumed valid, see
/// [`ServoConfig::validate`]). Malformed observed keypoints are skipped (see
/// [`match_keypoints`]).
///
/// # Returns
/// [`ServoOutcome::Moving`] with commands, [`ServoOutcome::Converged`] with zero commands, or
/// [`ServoOutcome::InsufficientMatches`].
///
/// # Complexity
/// O(n log n + Σ_label (p·q + p²)·d) for n keypoints (matching dominates).
pub fn servo_step(obs: &Observation, goal: &Snapshot, cfg: &ServoConfig) -> ServoOutcome {
    let matches = match_keypoints(&obs.keypoints, goal, &cfg.matching);
    let tau = f64::from(cfg.matching.match_cosine);
    let near = |m: &crate::Match| {
        goal.keypoints()[m.snapshot_index]
            .range_m
            .is_some_and(|r| r < cfg.min_goal_range_m)
    };
    let pairs: Vec<BearingPair> = matches
        .iter()
        .filter(|m| !near(m))
        .map(|m| BearingPair {
            current_rad: obs.keypoints[m.observation_index].bearing_rad,
            goal_rad: goal.keypoints()[m.snapshot_index].bearing_rad,
            weight: if cfg.weighting {
                // Paper: w_i "derived from semantic similarity". The similarity's margin over
                // the match threshold, scaled to (0, 1]: a match that barely passes counts
                // little, an exact one fully.
                ((f64::from(m.similarity) - tau) / (1.0 - tau)).clamp(cfg.min_weight, 1.0)
            } else {
                1.0
            },
        })
        .collect();
    servo_from_bearings(pairs, obs.fov_rad, cfg)
}

/// The servo law over correspondences (module docs; paper §III-D.3).
///
/// # Arguments
/// `pairs` — current and goal bearings of each match with its weight (any order; they are
/// sorted by goal bearing here); `fov_rad` — the current view's field of view, centred on base
/// x; `cfg` — gains, limits and ε (its `weighting` is not consulted here: the weights are taken
/// as given).
///
/// # Returns
/// As [`servo_step`].
///
/// # Complexity
/// O(n log n) for n pairs.
pub fn servo_from_bearings(
    mut pairs: Vec<BearingPair>,
    fov_rad: f64,
    cfg: &ServoConfig,
) -> ServoOutcome {
    pairs.retain(|p| p.current_rad.is_finite() && p.goal_rad.is_finite() && p.weight > 0.0);
    let matches = pairs.len();
    if matches < MIN_MATCHES {
        return ServoOutcome::InsufficientMatches {
            matches,
            sectors: 0,
        };
    }
    // Paper: "matched keypoints … ordered" — sectors join neighbours in the goal view.
    // Ties (two keypoints at one goal bearing) keep the current-bearing order.
    pairs.sort_by(|a, b| {
        a.goal_rad
            .total_cmp(&b.goal_rad)
            .then(a.current_rad.total_cmp(&b.current_rad))
    });
    let panoramic = fov_rad >= TAU - 1e-9;
    let (mut sum_x, mut sum_y, mut sum_w) = (0.0, 0.0, 0.0);
    let (mut sum_e2, mut objective, mut sectors) = (0.0, 0.0, 0usize);
    for i in 0..matches {
        let (a, b) = (&pairs[i], &pairs[(i + 1) % matches]);
        // α_i = θ_{i+1} − θ_i, wrapped to [0, 2π), in both views.
        let alpha_c = (b.current_rad - a.current_rad).rem_euclid(TAU);
        let alpha_g = (b.goal_rad - a.goal_rad).rem_euclid(TAU);
        // Limited FOV: the sector whose arc (from θ_i counter-clockwise by α_i) holds the
        // hidden back direction spans the unseen part; drop it.
        if !panoramic && (PI - a.current_rad).rem_euclid(TAU) < alpha_c {
            continue;
        }
        // e_i = α_i^c − α_i^g, wrapped to (−π, π]: the difference of two angles is only
        // defined modulo 2π, and two keypoints at nearly one goal bearing swap order under
        // the slightest displacement or bearing noise (α^c jumps from ≈0 to ≈2π); unwrapped,
        // that jump would read as a 2π error although the arrangement barely changed.
        let e = wrap_angle(alpha_c - alpha_g);
        // v_i = −(u_i + u_{i+1}) e_i cos(α_i^c / 2), u the unit vectors toward the keypoints
        // in the base frame.
        let (sa, ca) = a.current_rad.sin_cos();
        let (sb, cb) = b.current_rad.sin_cos();
        let m = -e * (alpha_c / 2.0).cos();
        // w_i: a sector is as reliable as its weaker end.
        let w = a.weight.min(b.weight);
        sum_x += w * m * (ca + cb);
        sum_y += w * m * (sa + sb);
        sum_w += w;
        sum_e2 += e * e;
        // ℰ = Σ w_i ‖e_i‖.
        objective += w * e.abs();
        sectors += 1;
    }
    if sectors < 2 || sum_w <= 0.0 {
        return ServoOutcome::InsufficientMatches { matches, sectors };
    }
    let error_norm_rad = sum_e2.sqrt();
    let error_rms_rad = (sum_e2 / sectors as f64).sqrt();
    let mut step = ServoStep {
        holonomic: Twist::ZERO,
        unicycle: Twist::ZERO,
        error_rms_rad,
        error_norm_rad,
        objective_rad: objective,
        matches,
        sectors,
    };
    // Termination: ‖e‖ < ε.
    if error_rms_rad < cfg.epsilon_rad {
        return ServoOutcome::Converged(step);
    }
    // u = K Σ w_i v_i (normalised by Σ w_i), then saturation.
    let (mut ux, mut uy) = (
        cfg.gain_m_s_per_rad * sum_x / sum_w,
        cfg.gain_m_s_per_rad * sum_y / sum_w,
    );
    let speed = ux.hypot(uy);
    if speed > cfg.max_speed_m_s {
        let s = cfg.max_speed_m_s / speed;
        ux *= s;
        uy *= s;
    }
    step.holonomic = Twist {
        linear_x_m_s: ux,
        linear_y_m_s: uy,
        angular_z_rad_s: 0.0,
    };
    // Unicycle: v = √(v_x² + v_y²), ω = k·atan2(v_y, v_x) (positive = turn left, toward +y).
    let heading_error = uy.atan2(ux);
    let mut v = ux.hypot(uy);
    if cfg.speed_by_alignment {
        v *= heading_error.cos().max(0.0);
    }
    step.unicycle = Twist {
        linear_x_m_s: v,
        linear_y_m_s: 0.0,
        angular_z_rad_s: (cfg.turn_gain_per_s * heading_error)
            .clamp(-cfg.max_turn_rate_rad_s, cfg.max_turn_rate_rad_s),
    };
    ServoOutcome::Moving(step)
}

#[cfg(test)]
mod tests {
    use super::*;
    use opg_core::observation::Keypoint;
    use proptest::prelude::*;

    /// The paper's three-keypoint figure: a goal at the origin, keypoints around it.
    const KEYS: [[f64; 2]; 3] = [[2.5, 0.6], [-1.2, 2.2], [-0.8, -2.4]];

    fn bearing(from: [f64; 2], yaw: f64, to: [f64; 2]) -> f64 {
        wrap_angle((to[1] - from[1]).atan2(to[0] - from[0]) - yaw)
    }

    fn pairs_at(pos: [f64; 2], yaw: f64, keys: &[[f64; 2]], weights: &[f64]) -> Vec<BearingPair> {
        keys.iter()
            .zip(weights)
            .map(|(k, &w)| BearingPair {
                current_rad: bearing(pos, yaw, *k),
                goal_rad: bearing([0.0, 0.0], 0.0, *k),
                weight: w,
            })
            .collect()
    }

    fn no_eps() -> ServoConfig {
        ServoConfig {
            epsilon_rad: 0.0,
            ..ServoConfig::default()
        }
    }

    /// Drives a holonomic robot (heading `yaw`, fixed) with the law, noise-free.
    /// Returns (initial error, final error, final position).
    fn drive(start: [f64; 2], yaw: f64, steps: usize, dt: f64) -> (f64, f64, [f64; 2]) {
        let cfg = no_eps();
        let mut p = start;
        let mut first = None;
        let mut last = f64::NAN;
        for _ in 0..steps {
            let out = servo_from_bearings(pairs_at(p, yaw, &KEYS, &[1.0; 3]), TAU, &cfg);
            let s = *out.step().expect("three panoramic matches");
            first.get_or_insert(s.error_norm_rad);
            last = s.error_norm_rad;
            let (vx, vy) = (s.holonomic.linear_x_m_s, s.holonomic.linear_y_m_s);
            let (sy, cy) = yaw.sin_cos();
            p = [
                p[0] + dt * (cy * vx - sy * vy),
                p[1] + dt * (sy * vx + cy * vy),
            ];
        }
        (first.unwrap_or(f64::NAN), last, p)
    }

    #[test]
    fn three_keypoints_converge_from_around_the_goal() {
        for k in 0..8 {
            let dir = f64::from(k) * TAU / 8.0;
            for r in [0.3, 0.8] {
                let start = [r * dir.cos(), r * dir.sin()];
                // Heading is arbitrary: the law must not care.
                let yaw = 0.7 * f64::from(k) - 2.0;
                // One small step already lowers ‖e‖ …
                let (e0, e1, _) = drive(start, yaw, 2, 0.02);
                assert!(e1 < e0, "start {start:?}: ‖e‖ {e0} → {e1}");
                // … and a run of them brings the robot to the goal.
                let (e0, e_end, p) = drive(start, yaw, 300, 0.1);
                let d = p[0].hypot(p[1]);
                assert!(e_end < 0.02 * e0, "start {start:?}: ‖e‖ {e0} → {e_end}");
                assert!(
                    d < 0.02,
                    "start {start:?}: ended {d} m from the goal at {p:?}"
                );
            }
        }
    }

    #[test]
    fn at_the_goal_the_error_is_zero_and_it_converges() {
        let out = servo_from_bearings(pairs_at([0.0, 0.0], 1.0, &KEYS, &[1.0; 3]), TAU, &{
            ServoConfig::default()
        });
        let ServoOutcome::Converged(s) = out else {
            panic!("{out:?}")
        };
        assert!(s.error_norm_rad < 1e-9);
        assert_eq!(s.holonomic, Twist::ZERO);
        assert_eq!(s.unicycle, Twist::ZERO);
        assert_eq!((s.matches, s.sectors), (3, 3));
    }

    /// One sector's contribution v_i for keypoints at `ki`, `kj` seen from `c`.
    fn sector_v(c: [f64; 2], ki: [f64; 2], kj: [f64; 2], alpha_goal: f64) -> ([f64; 2], f64) {
        let (ti, tj) = (bearing(c, 0.0, ki), bearing(c, 0.0, kj));
        let alpha_c = (tj - ti).rem_euclid(TAU);
        let e = alpha_c - alpha_goal;
        let m = -e * (alpha_c / 2.0).cos();
        (
            [m * (ti.cos() + tj.cos()), m * (ti.sin() + tj.sin())],
            alpha_c,
        )
    }

    #[test]
    fn cos_half_alpha_flips_the_sign_beyond_pi() {
        let (ki, kj) = ([1.0, -1.0], [1.0, 1.0]);
        for (c, want_reflex) in [([-1.0, 0.0], false), ([1.5, 0.0], true)] {
            // α^c < π seen from the left of the pair, > π from beyond it (i → j counter-
            // clockwise then sweeps the back).
            let (_, alpha_c) = sector_v(c, ki, kj, 0.0);
            assert_eq!(alpha_c > PI, want_reflex, "α^c = {alpha_c}");
            // Ask for a sector a bit narrower than now: e > 0.
            let goal = alpha_c - 0.2;
            let (v, _) = sector_v(c, ki, kj, goal);
            let (ti, tj) = (bearing(c, 0.0, ki), bearing(c, 0.0, kj));
            let edge_sum = [ti.cos() + tj.cos(), ti.sin() + tj.sin()];
            let along = v[0] * edge_sum[0] + v[1] * edge_sum[1];
            // Without the cos factor v would always oppose the edge sum (e > 0); with it the
            // direction reverses for the reflex sector.
            assert_eq!(along > 0.0, want_reflex, "v·(u_i+u_j) = {along}");
            // Either way a small step along v narrows the sector toward the goal value.
            let n = v[0].hypot(v[1]);
            let c2 = [c[0] + 0.01 * v[0] / n, c[1] + 0.01 * v[1] / n];
            let (_, alpha_2) = sector_v(c2, ki, kj, goal);
            assert!(
                (alpha_2 - goal).abs() < (alpha_c - goal).abs(),
                "{c:?}: |e| {} → {}",
                alpha_c - goal,
                alpha_2 - goal
            );
        }
    }

    #[test]
    fn limited_fov_drops_the_wrap_around_sector() {
        // Three keypoints ahead, inside a 90° field of view, the robot off the goal.
        let keys = [[3.0, -1.0], [3.0, 0.2], [2.5, 1.5]];
        let pos = [-0.4, 0.3];
        let pairs = pairs_at(pos, 0.0, &keys, &[1.0; 3]);
        assert!(pairs.iter().all(|p| p.current_rad.abs() < PI / 4.0));
        let cfg = no_eps();
        let narrow = servo_from_bearings(pairs.clone(), PI / 2.0, &cfg);
        let pano = servo_from_bearings(pairs.clone(), TAU, &cfg);
        let (n, p) = (narrow.step().unwrap(), pano.step().unwrap());
        assert_eq!((n.sectors, p.sectors), (2, 3));
        // The narrow command is the two inner sectors' alone.
        let mut want = [0.0; 2];
        for (i, j) in [(0, 1), (1, 2)] {
            let (v, _) = sector_v(pos, keys[i], keys[j], {
                let g = |k: [f64; 2]| k[1].atan2(k[0]);
                (g(keys[j]) - g(keys[i])).rem_euclid(TAU)
            });
            want[0] += v[0] * cfg.gain_m_s_per_rad / 2.0;
            want[1] += v[1] * cfg.gain_m_s_per_rad / 2.0;
        }
        let s = cfg.max_speed_m_s / want[0].hypot(want[1]).max(cfg.max_speed_m_s);
        assert!(
            (n.holonomic.linear_x_m_s - want[0] * s).abs() < 1e-9,
            "{n:?} vs {want:?}"
        );
        assert!((n.holonomic.linear_y_m_s - want[1] * s).abs() < 1e-9);
        assert_ne!(n.holonomic, p.holonomic);
        // Three seen keypoints give two sectors: enough. Two give one: not.
        let two = servo_from_bearings(pairs[..2].to_vec(), PI / 2.0, &cfg);
        assert!(matches!(
            two,
            ServoOutcome::InsufficientMatches { matches: 2, .. }
        ));
    }

    #[test]
    fn fewer_than_three_matches_give_no_command() {
        let cfg = ServoConfig::default();
        for n in 0..3 {
            let out =
                servo_from_bearings(pairs_at([0.5, 0.0], 0.0, &KEYS[..n], &[1.0; 3]), TAU, &cfg);
            assert_eq!(
                out,
                ServoOutcome::InsufficientMatches {
                    matches: n,
                    sectors: 0
                }
            );
            assert_eq!(out.step(), None);
        }
    }

    fn kp(label: &str, bearing_rad: f64, feature: [f32; 4]) -> Keypoint {
        Keypoint {
            bearing_rad,
            range_m: None,
            label: label.into(),
            feature: feature.to_vec(),
            confidence: 1.0,
            object: None,
        }
    }

    #[test]
    fn servo_step_matches_then_steers_and_weighting_matters() {
        let keys = [[2.5, 0.6], [-1.2, 2.2], [-0.8, -2.4], [1.5, -2.0]];
        let labels = ["sofa", "lamp", "bed", "desk"];
        let basis = |i: usize| {
            let mut f = [0.0f32; 4];
            f[i] = 1.0;
            f
        };
        let goal = Snapshot::new(
            (0..4)
                .map(|i| kp(labels[i], bearing([0.0, 0.0], 0.0, keys[i]), basis(i)))
                .collect(),
            &MatchConfig::default(),
        )
        .unwrap();
        let pos = [0.6, -0.4];
        let obs_with = |sims: [f32; 4]| Observation {
            fov_rad: TAU,
            keypoints: (0..4)
                .map(|i| {
                    let mut f = [0.0f32; 4];
                    f[i] = sims[i];
                    f[(i + 1) % 4] = (1.0 - sims[i] * sims[i]).sqrt();
                    kp(labels[i], bearing(pos, 0.3, keys[i]), f)
                })
                .collect(),
        };
        let on = ServoConfig::default();
        let off = ServoConfig {
            weighting: false,
            ..on
        };
        // Equal similarities: weights cancel in the normalised sum.
        let eq = obs_with([0.95; 4]);
        let gap = |a: &ServoOutcome, b: &ServoOutcome| {
            let (a, b) = (a.step().unwrap().holonomic, b.step().unwrap().holonomic);
            (a.linear_x_m_s - b.linear_x_m_s).hypot(a.linear_y_m_s - b.linear_y_m_s)
        };
        assert!(gap(&servo_step(&eq, &goal, &on), &servo_step(&eq, &goal, &off)) < 1e-12);
        let ServoOutcome::Moving(s) = servo_step(&eq, &goal, &on) else {
            panic!()
        };
        assert_eq!((s.matches, s.sectors), (4, 4));
        // The command points back toward the goal (in the base frame, heading 0.3).
        let (sy, cy) = 0.3f64.sin_cos();
        let v = s.holonomic;
        let world = [
            cy * v.linear_x_m_s - sy * v.linear_y_m_s,
            sy * v.linear_x_m_s + cy * v.linear_y_m_s,
        ];
        assert!(world[0] * -pos[0] + world[1] * -pos[1] > 0.0, "{world:?}");
        // Unequal similarities: the weighted command differs from the unweighted one.
        let uneq = obs_with([0.99, 0.99, 0.87, 0.99]);
        let (a, b) = (
            servo_step(&uneq, &goal, &on),
            servo_step(&uneq, &goal, &off),
        );
        let d = gap(&a, &b);
        assert!(d > 1e-3, "weighting changed the command by only {d}");
        assert!(a.step().unwrap().objective_rad < b.step().unwrap().objective_rad);
        // A keypoint that does not match (wrong label) is not used.
        let mut one_off = eq.clone();
        one_off.keypoints[0].label = "chair".into();
        assert_eq!(servo_step(&one_off, &goal, &on).step().unwrap().matches, 3);
    }

    #[test]
    fn unicycle_mapping() {
        let cfg = ServoConfig {
            epsilon_rad: 0.0,
            speed_by_alignment: false,
            ..ServoConfig::default()
        };
        // Goal to the robot's left (heading 0, goal at +y): turn left (ω > 0).
        let out = servo_from_bearings(pairs_at([0.0, -0.5], 0.0, &KEYS, &[1.0; 3]), TAU, &cfg);
        let s = out.step().unwrap();
        let h = s.holonomic;
        assert!(h.linear_y_m_s > 0.0);
        let u = s.unicycle;
        assert!((u.linear_x_m_s - h.linear_x_m_s.hypot(h.linear_y_m_s)).abs() < 1e-12);
        let want_w = (cfg.turn_gain_per_s * h.linear_y_m_s.atan2(h.linear_x_m_s))
            .clamp(-cfg.max_turn_rate_rad_s, cfg.max_turn_rate_rad_s);
        assert!((u.angular_z_rad_s - want_w).abs() < 1e-12 && want_w > 0.0);
        assert_eq!(u.linear_y_m_s, 0.0);
        // Goal behind: the aligned mapping turns on the spot.
        let aligned = ServoConfig {
            speed_by_alignment: true,
            ..cfg
        };
        let out = servo_from_bearings(pairs_at([0.5, 0.0], 0.0, &KEYS, &[1.0; 3]), TAU, &aligned);
        let u = out.step().unwrap().unicycle;
        assert_eq!(u.linear_x_m_s, 0.0);
        assert!(u.angular_z_rad_s.abs() > 0.0);
    }

    proptest! {
        #[test]
        fn commands_are_bounded_and_heading_free(
            x in -1.5f64..1.5, y in -1.5f64..1.5, yaw in -3.1f64..3.1, goal_rot in -3.1f64..3.1
        ) {
            let cfg = no_eps();
            let base = servo_from_bearings(pairs_at([x, y], 0.0, &KEYS, &[1.0; 3]), TAU, &cfg);
            let mut turned = pairs_at([x, y], yaw, &KEYS, &[1.0; 3]);
            for p in &mut turned {
                p.goal_rad = wrap_angle(p.goal_rad + goal_rot);
            }
            let rot = servo_from_bearings(turned, TAU, &cfg);
            let (Some(a), Some(b)) = (base.step(), rot.step()) else {
                return Err(TestCaseError::fail("three panoramic matches give a step"));
            };
            prop_assert!(a.holonomic.linear_x_m_s.hypot(a.holonomic.linear_y_m_s)
                <= cfg.max_speed_m_s + 1e-12);
            prop_assert!(a.unicycle.angular_z_rad_s.abs() <= cfg.max_turn_rate_rad_s);
            // Same error whatever the heading and the snapshot's frame …
            prop_assert!((a.error_norm_rad - b.error_norm_rad).abs() < 1e-9);
            // … and the same command in the world: the base-frame command turned by −yaw.
            let (s, c) = yaw.sin_cos();
            let (bx, by) = (b.holonomic.linear_x_m_s, b.holonomic.linear_y_m_s);
            prop_assert!((c * bx - s * by - a.holonomic.linear_x_m_s).abs() < 1e-9);
            prop_assert!((s * bx + c * by - a.holonomic.linear_y_m_s).abs() < 1e-9);
        }
    }
}
