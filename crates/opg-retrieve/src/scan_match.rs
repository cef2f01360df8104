//! Structure verification: the robot's wall scan aligned to the map's occupancy grid around a
//! retrieved node, with a search over rotation and translation (an extension of paper §III-D.2's
//! retrieval, design.md §4.4; the structure counterpart of [`crate::verify`]).
//!
//! Why: where few objects are in sight, object verification has too few pairs to place the
//! robot (it needs three ranged detections in common), and the descriptor alone confuses a node
//! with its neighbours half a metre away, whose wall profiles differ by a few percent. The walls
//! themselves fix the robot's position to a few centimetres once the scan is aligned to the map:
//! the node then follows as the one nearest the aligned position, as for object verification.
//!
//! **Score.** The scan's returns become points in the base frame, `p_i = r_i (cos b_i, sin b_i)`
//! (at most [`ScanMatchConfig::max_points`], every k-th ray). A pose `(x, y, θ)` in the map frame
//! puts them at `(x, y) + R(θ) p_i`; its fit is the mean over the points of
//! `exp(−d_i² / 2σ²)`, `d_i` the distance from the point to the nearest `Occupied` cell centre of
//! the grid ([`opg_core::scene_graph::DistanceField`]; a point off the grid scores 0), minus a
//! small prior `λ · |t|² / s²` on the offset `t` from the node (`s` the search half-width), which
//! decides between poses the walls do not tell apart (along a corridor) in favour of the node.
//! The kernel per cell is tabulated once per graph, so a point costs one lookup.
//!
//! **Search.** Per candidate node (position `q`, descriptor heading `ψ`): every pose of the
//! coarse lattice `q + (i, j)·step`, `|i|, |j| ≤ ⌊s/step⌋`, `θ = ψ + k·δθ`, `|k·δθ| ≤ θ_max`; then
//! coordinate ascent from the best one (steps halved down to an eighth when nothing improves).
//! Everything is sequential in a fixed order: the result is deterministic.

use opg_core::scene_graph::{Cell, DistanceField, GridSpec, OccupancyGrid};
use serde::{Deserialize, Serialize};

use crate::RetrieveError;
use crate::structure::StructureScan;

/// The fewest scan returns an alignment is tried with: a pose has three degrees of freedom
/// (`x`, `y`, `θ`), so fewer points cannot pin it down (the lower bound of
/// [`ScanMatchConfig::max_points`] too).
pub const MIN_POINTS: usize = 3;

/// Slack (in units of a lattice step) added before the floor of `search_m / step_m` and
/// `rotation_max_rad / rotation_step_rad`, so that a window that is a whole number of steps in
/// decimal keeps its outermost step should the quotient round just below the whole number
/// (the defaults' 0.75 / 0.15 and 20° / 2.5° come out exact, 5 and 8).
const LATTICE_SLACK: f64 = 1e-9;

/// Margin on the early-exit bound of [`FitField::fit`]: a pose is dropped only when its kernel
/// sum falls short of the bound by more than this, so rounding in the partial sums can never
/// drop a pose that the full sum would keep.
const BOUND_MARGIN: f64 = 1e-9;

/// How structure verification searches and when it trusts an alignment (query time: not stored
/// with a graph).
///
/// Measured as a whole at these defaults (E3, `opg eval --only E3`, seed 0, 200 queries per
/// scene, verified R@1 without structure verification → with it, same binary and queries;
/// docs/eval.md): realistic set, realistic condition 0.679 → 0.862; realistic set, standard
/// condition 0.827 → 0.904; standard set 0.911 → 0.946. The single values were chosen from the
/// geometry below, not swept one by one (a sweep is future work):
/// - `sigma_m = 0.1`: the fit kernel's width: the map's walls are one to three 5 cm cells thick
///   and the realistic scan's depth noise is 4 cm at 4 m, so a well-aligned return lies within
///   about 0.1 m of an occupied cell centre; a wider kernel would blur the 0.5 m between nodes.
/// - `search_m = 0.75`, `step_m = 0.15`: a query is within 0.5 m of its node and the candidate
///   may be a neighbour of it (nodes ~0.5 m apart), so the window must reach past 0.5 m; the
///   lattice step is 1.5σ, so the ascent starts within the kernel's reach of the best pose.
/// - `rotation_max_rad = 20°`, `rotation_step_rad = 2.5°`: the descriptor's heading comes from
///   10° bins, and a candidate that is not the right node (a neighbour, a look-alike) has the
///   heading of its own best shift, up to a bin or two off; at 4 m, 2.5° moves a return 0.17 m,
///   about the kernel's reach. (E3's median heading error of correct first matches on the
///   realistic set, realistic condition: 1.47° before, 0.63° with structure verification.)
/// - `max_points = 60`: every 6th ray of a 1° scan (6°): returns on every wall of a room to
///   constrain the pose, at 60 lookups per pose.
/// - `min_fit = 0.5`: the fit below which an alignment is not trusted (object verification or
///   the descriptor order then decide): at least half the returns must lie on the map's walls,
///   leaving the other half to walls the map missed, open doors and furniture in front of walls.
/// - `prior = 0.02`: the offset prior's weight, small against the fit (a mean of kernel values in
///   [0, 1]) so that it only breaks near-ties, such as poses along a corridor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScanMatchConfig {
    /// Width σ of the fit kernel (m).
    pub sigma_m: f64,
    /// Half-width of the translation search around a candidate node (m).
    pub search_m: f64,
    /// Step of the coarse translation lattice (m).
    pub step_m: f64,
    /// Largest rotation from the descriptor's heading searched (rad).
    pub rotation_max_rad: f64,
    /// Step of the coarse rotation search (rad).
    pub rotation_step_rad: f64,
    /// Most scan returns used.
    pub max_points: usize,
    /// Fit below which an alignment is not trusted.
    pub min_fit: f64,
    /// Weight `λ` of the offset prior.
    pub prior: f64,
}

impl Default for ScanMatchConfig {
    fn default() -> Self {
        Self {
            sigma_m: 0.1,
            search_m: 0.75,
            step_m: 0.15,
            rotation_max_rad: 20f64.to_radians(),
            rotation_step_rad: 2.5f64.to_radians(),
            max_points: 60,
            min_fit: 0.5,
            prior: 0.02,
        }
    }
}

impl ScanMatchConfig {
    /// Checks every length and angle finite and > 0 (`rotation_max_rad` ≥ 0, ≤ π),
    /// `step_m ≤ search_m`, `max_points` in [3, 100 000], `min_fit` in [0, 1], `prior ≥ 0`.
    pub fn validate(&self) -> Result<(), RetrieveError> {
        let bad = crate::error::config_error;
        for (field, v) in [
            ("scan_match.sigma_m", self.sigma_m),
            ("scan_match.search_m", self.search_m),
            ("scan_match.step_m", self.step_m),
            ("scan_match.rotation_step_rad", self.rotation_step_rad),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, v.to_string(), "must be finite and > 0");
            }
        }
        if self.step_m > self.search_m {
            return bad(
                "scan_match.step_m",
                self.step_m.to_string(),
                "must be ≤ search_m",
            );
        }
        if !(self.rotation_max_rad.is_finite()
            && (0.0..=std::f64::consts::PI).contains(&self.rotation_max_rad))
        {
            return bad(
                "scan_match.rotation_max_rad",
                self.rotation_max_rad.to_string(),
                "must be in [0, π]",
            );
        }
        if !(MIN_POINTS..=100_000).contains(&self.max_points) {
            return bad(
                "scan_match.max_points",
                self.max_points.to_string(),
                "must be in [3, 100000]",
            );
        }
        if !(0.0..=1.0).contains(&self.min_fit) {
            return bad(
                "scan_match.min_fit",
                self.min_fit.to_string(),
                "must be in [0, 1]",
            );
        }
        if !(self.prior.is_finite() && self.prior >= 0.0) {
            return bad(
                "scan_match.prior",
                self.prior.to_string(),
                "must be finite and ≥ 0",
            );
        }
        Ok(())
    }
}

/// The fit kernel of a map: `exp(−d² / 2σ²)` per cell, `d` the distance to the nearest
/// `Occupied` cell centre (0 everywhere when the grid has no wall).
#[derive(Clone, Debug)]
pub struct FitField {
    spec: GridSpec,
    kernel: Vec<f32>,
}

impl FitField {
    /// Tabulates the kernel of `grid` for `cfg.sigma_m`.
    ///
    /// # Complexity
    /// O(cells).
    pub fn new(grid: &OccupancyGrid, cfg: &ScanMatchConfig) -> FitField {
        let field = DistanceField::compute(grid, |c| c == Cell::Occupied);
        let k = 1.0 / (2.0 * cfg.sigma_m * cfg.sigma_m);
        FitField {
            spec: grid.spec,
            kernel: field
                .distance_m
                .iter()
                .map(|&d| {
                    if d.is_finite() {
                        (-(f64::from(d).powi(2)) * k).exp() as f32
                    } else {
                        0.0
                    }
                })
                .collect(),
        }
    }

    /// The kernel at world point `(x, y)`; 0 off the grid.
    fn at(&self, x: f64, y: f64) -> f32 {
        let s = &self.spec;
        let fx = ((x - s.origin_xy_m[0]) / s.resolution_m).floor();
        let fy = ((y - s.origin_xy_m[1]) / s.resolution_m).floor();
        if fx >= 0.0 && fy >= 0.0 && fx < s.width as f64 && fy < s.height as f64 {
            self.kernel[fy as usize * s.width + fx as usize]
        } else {
            0.0
        }
    }

    /// Mean kernel of `points` (base frame) at pose `(x, y, θ)` given as `(x, y, cos θ, sin θ)`;
    /// `None` as soon as the kernel sum cannot exceed `bound` any more (each remaining point
    /// adds at most 1; a margin of [`BOUND_MARGIN`] keeps every pose that could exceed it, so
    /// the search's result is that of the full sums, only faster).
    fn fit(&self, points: &[[f64; 2]], x: f64, y: f64, c: f64, s: f64, bound: f64) -> Option<f64> {
        let n = points.len();
        let mut sum = 0.0f64;
        for (i, p) in points.iter().enumerate() {
            sum += f64::from(self.at(x + c * p[0] - s * p[1], y + s * p[0] + c * p[1]));
            if sum + ((n - 1 - i) as f64) < bound - BOUND_MARGIN {
                return None;
            }
        }
        Some(sum / n as f64)
    }
}

/// The base-frame points of `scan`'s returns used for matching: those with a range in
/// `[min_range_m, max_range_m]`, every k-th (k the smallest that keeps at most `max_points`).
pub fn scan_points(
    scan: &StructureScan,
    min_range_m: f64,
    max_range_m: f64,
    max_points: usize,
) -> Vec<[f64; 2]> {
    let returns: Vec<[f64; 2]> = scan
        .rays
        .iter()
        .filter_map(|r| {
            let m = r.range_m?;
            (r.bearing_rad.is_finite() && m.is_finite() && m >= min_range_m && m <= max_range_m)
                .then(|| [m * r.bearing_rad.cos(), m * r.bearing_rad.sin()])
        })
        .collect();
    let k = returns.len().div_ceil(max_points.max(1)).max(1);
    returns.into_iter().step_by(k).collect()
}

/// An alignment found by [`align`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aligned {
    /// The robot's position (m, map frame).
    pub position_xy_m: [f64; 2],
    /// The robot's heading (rad, map frame, unwrapped: the descriptor's plus the correction).
    pub heading_rad: f64,
    /// The fit (mean kernel, without the prior), in [0, 1].
    pub fit: f64,
    /// The fit minus the offset prior: what candidates are compared by.
    pub score: f64,
}

/// Aligns `points` (base frame, [`scan_points`]) to the map around the node at `node_xy_m`,
/// starting from heading `heading_rad` (see the module docs). `None` without points.
///
/// # Complexity
/// O(points · (lattice² · rotations + ascent steps)): with the defaults 11² · 17 poses of 60
/// points, ~0.12 M lookups per candidate.
pub fn align(
    field: &FitField,
    points: &[[f64; 2]],
    node_xy_m: [f64; 2],
    heading_rad: f64,
    cfg: &ScanMatchConfig,
) -> Option<Aligned> {
    if points.is_empty() {
        return None;
    }
    let s2 = cfg.search_m * cfg.search_m;
    let n = points.len() as f64;
    // (fit, score) of a pose, its rotation given as `(sin θ, cos θ)` (computed once per θ by
    // the callers: the lattice shares one per rotation, the ascent one per neighbour
    // rotation), or None when its score cannot exceed `best`.
    let score = |dx: f64, dy: f64, (s, c): (f64, f64), best: f64| {
        let pen = cfg.prior * (dx * dx + dy * dy) / s2;
        let fit = field.fit(
            points,
            node_xy_m[0] + dx,
            node_xy_m[1] + dy,
            c,
            s,
            (best + pen) * n,
        )?;
        Some((fit, fit - pen))
    };
    let nt = (cfg.search_m / cfg.step_m + LATTICE_SLACK).floor() as i64;
    let nr = (cfg.rotation_max_rad / cfg.rotation_step_rad + LATTICE_SLACK).floor() as i64;
    // (score, fit, dx, dy, θ); strict improvement keeps the first in lattice order.
    let mut best = (f64::NEG_INFINITY, 0.0, 0.0, 0.0, heading_rad);
    for k in -nr..=nr {
        let th = heading_rad + k as f64 * cfg.rotation_step_rad;
        let rot = th.sin_cos();
        for i in -nt..=nt {
            for j in -nt..=nt {
                let (dx, dy) = (i as f64 * cfg.step_m, j as f64 * cfg.step_m);
                if let Some((fit, sc)) = score(dx, dy, rot, best.0)
                    && sc > best.0
                {
                    best = (sc, fit, dx, dy, th);
                }
            }
        }
    }
    // Coordinate ascent: the best of the six neighbours while it improves, then halve the steps.
    let (mut st, mut sr) = (0.5 * cfg.step_m, 0.5 * cfg.rotation_step_rad);
    for _ in 0..3 {
        loop {
            let (_, _, dx, dy, th) = best;
            let mut next = best;
            // θ is never −0 (a sum with a non-zero step or +0), so `th + 0.0` is `th`.
            let rot = th.sin_cos();
            let (up, down) = (th + sr, th - sr);
            for (ex, ey, th2, rot2) in [
                (st, 0.0, th, rot),
                (-st, 0.0, th, rot),
                (0.0, st, th, rot),
                (0.0, -st, th, rot),
                (0.0, 0.0, up, up.sin_cos()),
                (0.0, 0.0, down, down.sin_cos()),
            ] {
                if let Some((fit, sc)) = score(dx + ex, dy + ey, rot2, next.0)
                    && sc > next.0
                {
                    next = (sc, fit, dx + ex, dy + ey, th2);
                }
            }
            if next.0 > best.0 {
                best = next;
            } else {
                break;
            }
        }
        st *= 0.5;
        sr *= 0.5;
    }
    let (score, fit, dx, dy, th) = best;
    Some(Aligned {
        position_xy_m: [node_xy_m[0] + dx, node_xy_m[1] + dy],
        heading_rad: th,
        fit,
        score,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::structure::{StructureConfig, grid_scan};
    use opg_core::scene_graph::GridSpec;

    /// An L-shaped room of walls on a 0.05 m grid (no symmetry): `[0, 6] × [0, 3]` plus
    /// `[0, 2] × [3, 5]`.
    fn l_room() -> OccupancyGrid {
        let res = 0.05;
        let spec = GridSpec {
            origin_xy_m: [-0.5, -0.5],
            resolution_m: res,
            width: 140,
            height: 120,
        };
        let inside = |x: f64, y: f64| {
            (0.0..=6.0).contains(&x) && (0.0..=3.0).contains(&y)
                || (0.0..=2.0).contains(&x) && (0.0..=5.0).contains(&y)
        };
        let mut g = OccupancyGrid::unknown(spec);
        for iy in 0..spec.height {
            for ix in 0..spec.width {
                let [x, y] = spec.center_m(ix, iy);
                let i = spec.index(ix, iy);
                let near_outside = [(-0.06, 0.0), (0.06, 0.0), (0.0, -0.06), (0.0, 0.06)]
                    .iter()
                    .any(|(a, b)| !inside(x + a, y + b));
                g.cells[i] = if inside(x, y) && near_outside {
                    Cell::Occupied
                } else if inside(x, y) {
                    Cell::Free
                } else {
                    Cell::Unknown
                };
            }
        }
        g
    }

    /// The scan from `robot` facing `yaw`, in the base frame.
    fn scan_from(g: &OccupancyGrid, robot: [f64; 2], yaw: f64) -> StructureScan {
        let mut s = grid_scan(g, robot, &StructureConfig::default());
        for r in &mut s.rays {
            r.bearing_rad -= yaw;
        }
        s
    }

    #[test]
    fn aligns_the_scan_where_the_robot_is() {
        let g = l_room();
        let cfg = ScanMatchConfig::default();
        let field = FitField::new(&g, &cfg);
        let (robot, yaw) = ([1.3, 1.9], 0.7);
        let pts = scan_points(&scan_from(&g, robot, yaw), 0.3, 6.0, cfg.max_points);
        assert!(
            pts.len() <= cfg.max_points && pts.len() >= 50,
            "{}",
            pts.len()
        );
        // From a node 0.45 m away, with the heading 12° off.
        let a = align(&field, &pts, [1.6, 1.55], yaw + 12f64.to_radians(), &cfg).unwrap();
        let err = (a.position_xy_m[0] - robot[0]).hypot(a.position_xy_m[1] - robot[1]);
        assert!(err < 0.06, "{a:?}");
        assert!((a.heading_rad - yaw).abs() < 2f64.to_radians(), "{a:?}");
        assert!(a.fit > 0.8, "{a:?}");
        // From a node across the room, the walls do not fit.
        let far = align(&field, &pts, [4.5, 1.0], yaw, &cfg).unwrap();
        assert!(far.fit < cfg.min_fit, "{far:?}");
        assert!(far.score < a.score);
        // No return: nothing to align.
        assert_eq!(align(&field, &[], [1.0, 1.0], 0.0, &cfg), None);
    }

    #[test]
    fn points_are_subsampled_and_config_errors_name_the_field() {
        let g = l_room();
        let pts = scan_points(&scan_from(&g, [1.0, 1.0], 0.0), 0.3, 6.0, 90);
        assert_eq!(pts.len(), 90);
        assert!(ScanMatchConfig::default().validate().is_ok());
        let c = ScanMatchConfig {
            step_m: 1.0,
            ..ScanMatchConfig::default()
        };
        assert!(c.validate().unwrap_err().to_string().contains("step_m"));
        let c = ScanMatchConfig {
            min_fit: 1.5,
            ..ScanMatchConfig::default()
        };
        assert!(c.validate().unwrap_err().to_string().contains("min_fit"));
    }
}
