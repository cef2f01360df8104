//! The planar correspondence between the map (odometry) frame a graph lives in and the
//! simulator's true world frame (what the navigation experiments E3–E6, `opg sim nav` and the
//! demo need to put the robot "at a node").
//!
//! The mapper builds its map in the odometry frame, which drifts (σ ≈ 1 % of the distance
//! driven, evaluation.md). An experiment that puts the robot "at a node" must put it where the
//! map's node is in the world: the map frame near a place is carried to the world through
//! `truth · odom⁻¹` of the recorded frame whose odometry position is nearest to it (the
//! frames that saw the place are the ones that put it into the map), so the local drift is
//! compensated exactly where it matters.

use opg_core::geometry::{Pose2, wrap_angle};
use opg_core::recording::{Frame, Pose3};

/// Planar pose of a 3D base pose (x, y, yaw about world z).
fn planar(p: &Pose3) -> Pose2 {
    let iso = p.to_isometry();
    let (_, _, yaw) = iso.rotation.euler_angles();
    Pose2::new(iso.translation.x, iso.translation.y, yaw)
}

/// `a ∘ b` of planar poses.
fn compose(a: &Pose2, b: &Pose2) -> Pose2 {
    let (s, c) = a.yaw_rad.sin_cos();
    Pose2::new(
        a.x_m + c * b.x_m - s * b.y_m,
        a.y_m + s * b.x_m + c * b.y_m,
        wrap_angle(a.yaw_rad + b.yaw_rad),
    )
}

/// `a⁻¹` of a planar pose.
fn inverse(a: &Pose2) -> Pose2 {
    let (s, c) = a.yaw_rad.sin_cos();
    Pose2::new(
        -(c * a.x_m + s * a.y_m),
        -(-s * a.x_m + c * a.y_m),
        wrap_angle(-a.yaw_rad),
    )
}

/// The map (odometry) ↔ world correspondence of one recording: per frame, its odometry
/// position and `world_from_odom = truth · odom⁻¹`.
#[derive(Clone, Debug)]
pub struct FrameAlignment {
    /// (odometry position, world_from_odom) per frame with a truth pose.
    frames: Vec<([f64; 2], Pose2)>,
    /// The frames by grid cell of their odometry position, for the nearest-frame search.
    grid: FrameGrid,
}

/// A uniform grid over the frames' odometry positions: cell → frame indices (ascending).
#[derive(Clone, Debug, Default)]
struct FrameGrid {
    origin: [f64; 2],
    width: usize,
    height: usize,
    cells: Vec<Vec<u32>>,
}

/// Side of a [`FrameGrid`] cell (m).
const FRAME_CELL_M: f64 = 0.5;

impl FrameGrid {
    fn new(frames: &[([f64; 2], Pose2)]) -> Self {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for (p, _) in frames {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        if frames.is_empty() || !lo.iter().chain(&hi).all(|x| x.is_finite()) {
            return Self::default();
        }
        // At most 4096 cells a side: a far-flung frame makes cells coarser, never the grid huge.
        let side = |k: usize| (((hi[k] - lo[k]) / FRAME_CELL_M) as usize + 1).min(4096);
        let (width, height) = (side(0), side(1));
        let mut g = FrameGrid {
            origin: lo,
            width,
            height,
            cells: vec![Vec::new(); width * height],
        };
        for (i, (p, _)) in frames.iter().enumerate() {
            let (cx, cy) = g.cell(*p);
            g.cells[cy * width + cx].push(i as u32);
        }
        g
    }

    /// The cell holding `p`, clamped into the grid.
    fn cell(&self, p: [f64; 2]) -> (usize, usize) {
        let c = |v: f64, o: f64, n: usize| {
            let i = ((v - o) / FRAME_CELL_M).floor();
            if i.is_nan() || i < 0.0 {
                0
            } else {
                (i as usize).min(n - 1)
            }
        };
        (
            c(p[0], self.origin[0], self.width),
            c(p[1], self.origin[1], self.height),
        )
    }
}

impl FrameAlignment {
    /// From a recording's frames; `None` when no frame carries a truth pose.
    pub fn new(frames: &[Frame]) -> Option<FrameAlignment> {
        let v: Vec<([f64; 2], Pose2)> = frames
            .iter()
            .filter_map(|f| {
                let truth = planar(f.world_from_base_truth.as_ref()?);
                let odom = planar(&f.world_from_base_odom);
                Some(([odom.x_m, odom.y_m], compose(&truth, &inverse(&odom))))
            })
            .collect();
        (!v.is_empty()).then(|| FrameAlignment {
            grid: FrameGrid::new(&v),
            frames: v,
        })
    }

    /// `world_from_odom` near the map-frame position `p_odom_xy`: that of the frame whose
    /// odometry position is nearest (ties → the earlier frame).
    ///
    /// # Complexity
    /// O(frames).
    pub fn world_from_odom_near(&self, p_odom_xy: [f64; 2]) -> Pose2 {
        let d2 = |q: [f64; 2]| (q[0] - p_odom_xy[0]).powi(2) + (q[1] - p_odom_xy[1]).powi(2);
        let g = &self.grid;
        if g.cells.is_empty() || !(p_odom_xy[0].is_finite() && p_odom_xy[1].is_finite()) {
            return self.nearest_by_scan(p_odom_xy);
        }
        // Rings of cells around the query's cell; a frame in ring r+1 or beyond is at least
        // r·cell from a query inside the grid, so the search stops once the best is nearer
        // than that. Ties go to the earlier frame, as in a scan. A query outside the grid is
        // scanned (rare: a position off every frame's cell).
        let inside = (0..2).all(|k| {
            let n = if k == 0 { g.width } else { g.height };
            p_odom_xy[k] >= g.origin[k] && p_odom_xy[k] < g.origin[k] + n as f64 * FRAME_CELL_M
        });
        if !inside {
            return self.nearest_by_scan(p_odom_xy);
        }
        let (cx, cy) = g.cell(p_odom_xy);
        let mut best: Option<(f64, u32)> = None;
        let max_r = g.width.max(g.height);
        for r in 0..=max_r {
            if let Some((d, _)) = best {
                let reach = (r as f64 - 1.0).max(0.0) * FRAME_CELL_M;
                if d < reach * reach {
                    break;
                }
            }
            let (x0, x1) = (cx.saturating_sub(r), (cx + r).min(g.width - 1));
            let (y0, y1) = (cy.saturating_sub(r), (cy + r).min(g.height - 1));
            for y in y0..=y1 {
                for x in x0..=x1 {
                    // Only the ring's border cells (the inside was searched before).
                    if x.abs_diff(cx) != r && y.abs_diff(cy) != r {
                        continue;
                    }
                    for &i in &g.cells[y * g.width + x] {
                        let d = d2(self.frames[i as usize].0);
                        if best.is_none_or(|(bd, bi)| d < bd || (d == bd && i < bi)) {
                            best = Some((d, i));
                        }
                    }
                }
            }
        }
        match best {
            Some((_, i)) => self.frames[i as usize].1,
            None => self.nearest_by_scan(p_odom_xy),
        }
    }

    /// The nearest frame's `world_from_odom` by scanning every frame (ties → the earlier).
    fn nearest_by_scan(&self, p_odom_xy: [f64; 2]) -> Pose2 {
        let d2 = |q: [f64; 2]| (q[0] - p_odom_xy[0]).powi(2) + (q[1] - p_odom_xy[1]).powi(2);
        let mut best = &self.frames[0];
        for f in &self.frames[1..] {
            if d2(f.0) < d2(best.0) {
                best = f;
            }
        }
        best.1
    }

    /// A map-frame pose carried into the world frame.
    pub fn to_world(&self, pose_odom: &Pose2) -> Pose2 {
        compose(
            &self.world_from_odom_near([pose_odom.x_m, pose_odom.y_m]),
            pose_odom,
        )
    }

    /// A world-frame pose carried into the map frame (the correction of the map-frame place
    /// nearest to it: one fixed-point step from the world position, exact when the correction
    /// is locally constant).
    pub fn to_odom(&self, pose_world: &Pose2) -> Pose2 {
        let guess = compose(
            &inverse(&self.world_from_odom_near([pose_world.x_m, pose_world.y_m])),
            pose_world,
        );
        compose(
            &inverse(&self.world_from_odom_near([guess.x_m, guess.y_m])),
            pose_world,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compose_and_inverse_cancel() {
        let a = Pose2::new(1.0, -2.0, 0.7);
        let b = Pose2::new(-0.3, 0.4, -2.9);
        let c = compose(&inverse(&a), &compose(&a, &b));
        assert!((c.x_m - b.x_m).abs() < 1e-12 && (c.y_m - b.y_m).abs() < 1e-12);
        assert!(wrap_angle(c.yaw_rad - b.yaw_rad).abs() < 1e-12);
    }

    #[test]
    fn the_grid_search_finds_the_frame_a_scan_finds() {
        // A wandering trajectory with repeated positions (ties) and queries inside, at the edge
        // of and far outside the frames' extent.
        let frames: Vec<([f64; 2], Pose2)> = (0..400)
            .map(|i| {
                let t = f64::from(i) * 0.05;
                let p = [(t * 1.3).sin() * 4.0 + t * 0.2, (t * 0.7).cos() * 3.0];
                let p = if i % 50 == 7 { [1.0, 1.0] } else { p };
                (p, Pose2::new(f64::from(i), 0.0, 0.0))
            })
            .collect();
        let a = FrameAlignment {
            grid: FrameGrid::new(&frames),
            frames,
        };
        for qx in -30..=40 {
            for qy in -20..=20 {
                let q = [f64::from(qx) * 0.37, f64::from(qy) * 0.41];
                assert_eq!(a.world_from_odom_near(q), a.nearest_by_scan(q), "{q:?}");
            }
        }
        assert_eq!(
            a.world_from_odom_near([1.0, 1.0]).x_m,
            7.0,
            "ties go to the earlier frame"
        );
    }

    #[test]
    fn a_constant_drift_is_undone_both_ways() {
        // Truth = odom rotated by 0.1 rad and shifted by (0.5, -0.2).
        let drift = Pose2::new(0.5, -0.2, 0.1);
        let frames: Vec<([f64; 2], Pose2)> = (0..10).map(|i| ([i as f64, 0.0], drift)).collect();
        let a = FrameAlignment {
            grid: FrameGrid::new(&frames),
            frames,
        };
        let p = Pose2::new(3.2, 0.4, 1.0);
        let w = a.to_world(&p);
        let expect = compose(&drift, &p);
        assert!((w.x_m - expect.x_m).abs() < 1e-12 && (w.y_m - expect.y_m).abs() < 1e-12);
        let back = a.to_odom(&w);
        assert!((back.x_m - p.x_m).abs() < 1e-9 && (back.y_m - p.y_m).abs() < 1e-9);
        assert!(wrap_angle(back.yaw_rad - p.yaw_rad).abs() < 1e-9);
    }
}
