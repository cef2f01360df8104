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
        (!v.is_empty()).then_some(FrameAlignment { frames: v })
    }

    /// `world_from_odom` near the map-frame position `p_odom_xy`: that of the frame whose
    /// odometry position is nearest (ties → the earlier frame).
    ///
    /// # Complexity
    /// O(frames).
    pub fn world_from_odom_near(&self, p_odom_xy: [f64; 2]) -> Pose2 {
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
    fn a_constant_drift_is_undone_both_ways() {
        // Truth = odom rotated by 0.1 rad and shifted by (0.5, -0.2).
        let drift = Pose2::new(0.5, -0.2, 0.1);
        let frames: Vec<([f64; 2], Pose2)> = (0..10).map(|i| ([i as f64, 0.0], drift)).collect();
        let a = FrameAlignment { frames };
        let p = Pose2::new(3.2, 0.4, 1.0);
        let w = a.to_world(&p);
        let expect = compose(&drift, &p);
        assert!((w.x_m - expect.x_m).abs() < 1e-12 && (w.y_m - expect.y_m).abs() < 1e-12);
        let back = a.to_odom(&w);
        assert!((back.x_m - p.x_m).abs() < 1e-9 && (back.y_m - p.y_m).abs() < 1e-9);
        assert!(wrap_angle(back.yaw_rad - p.yaw_rad).abs() < 1e-9);
    }
}
