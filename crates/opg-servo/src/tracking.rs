//! Structure tracking (beyond the paper; design.md §4.5): the robot's wall scan aligned to the
//! map's occupancy grid around the executor's dead-reckoned pose, once per step, corrects that
//! pose ([`crate::RouteExecutor::correct_pose`]).
//!
//! Why: range-aided execution keeps its pose in the map frame from position fixes on route
//! nodes ([`crate::position`]), and those need three ranged keypoints of a node in sight. In an
//! object-free corridor, or where the realistic condition drops ranges, the pose is carried by
//! odometry alone and keeps the error of its last fix — on the realistic set a few decimetres,
//! enough to pass a relay 0.3 m from it or stop short of the goal. The walls are in sight
//! wherever objects are not, and an alignment of the scan to the map's walls places the robot
//! to a few centimetres across them (along a featureless corridor it leaves the estimate where
//! it was: the alignment's offset prior keeps the estimate where the walls cannot tell).
//!
//! The alignment is [`opg_retrieve::scan_match::align`], the one structure verification of
//! node retrieval uses, searched in a narrower window: the estimate is already near (it is
//! corrected every step), so the window only has to cover what a step and a stale fix can
//! be off by.

use crate::ServoError;
use crate::check_range;
use opg_retrieve::ScanMatchConfig;
use opg_retrieve::scan_match::{self, Aligned, FitField};
use opg_retrieve::structure::StructureScan;
use serde::{Deserialize, Serialize};

/// Width σ (m) of the fit kernel the tracking field is tabulated with (that of node retrieval's
/// structure verification, [`ScanMatchConfig::default`]: the map's walls are one to three
/// 5 cm cells thick and the realistic scan's depth noise is 4 cm at 4 m).
pub const TRACKING_SIGMA_M: f64 = 0.1;

/// How the navigator tracks its pose on the walls.
///
/// Measured as a whole at these defaults (E5, `opg eval --only E5,E2`, realistic set and
/// condition, seed 0, structure localisation off): NSR / PLR 0.775 / 1.064 without tracking,
/// 0.883 / 1.036 with it; standard set 0.981 → 0.975. One value at a time around them (E5
/// only, structure localisation on; pass-through NSR / PLR, then stopping at every node; the
/// defaults give 0.902 / 1.040, 0.927): `weight` 0.25 0.897 / 1.048, 0.936; `min_fit` 0.5
/// 0.904 / 1.048, 0.934, and 0.7 0.900 / 1.037, 0.942; `search_m` 0.5 with `step_m` 0.125
/// 0.902 / 1.035, 0.938. All within half a point of each other: the defaults stand on the
/// reasons below, not on the sweep.
///
/// Defaults, and why:
/// - `search_m = 0.3`, `step_m = 0.1`: the estimate is corrected every step, so it is off by
///   what its last position fix was off by (E5, realistic set and condition: the estimate of
///   relays passed more than 0.3 m from their node was itself about 0.3 m off) plus a step's
///   odometry error (millimetres); the lattice step is one kernel width.
/// - `rotation_max_rad = 7.5°`, `rotation_step_rad = 2.5°`: the heading of a fix scatters by a
///   degree or two; at 4 m, 2.5° moves a return 0.17 m, about the kernel's reach.
/// - `max_points = 60`: every 6th ray of a 1° scan, as node retrieval's verification.
/// - `min_fit = 0.6`: the fit below which an alignment is not trusted: above node retrieval's
///   0.5 because the search window is narrower, so a wrong pose has less room to fit by chance,
///   and a correction taken every step must be right nearly every time.
/// - `weight = 0.5`: the share of a trusted alignment in the estimate: one scan's returns
///   scatter by centimetres, so half a step's correction at 10 Hz still converges within a few
///   steps while one bad alignment moves the estimate only half way.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StructureTracking {
    /// Half-width of the translation search around the estimate (m).
    pub search_m: f64,
    /// Step of the coarse translation lattice (m).
    pub step_m: f64,
    /// Largest rotation from the estimate's heading searched (rad).
    pub rotation_max_rad: f64,
    /// Step of the coarse rotation search (rad).
    pub rotation_step_rad: f64,
    /// Most scan returns used.
    pub max_points: usize,
    /// Fit (mean kernel over the returns, in [0, 1]) below which an alignment is not used.
    pub min_fit: f64,
    /// Share of a used alignment in the estimate, in (0, 1].
    pub weight: f64,
    /// Returns nearer than this are not used (m; the robot's own footprint).
    pub min_range_m: f64,
    /// Returns farther than this are not used (m; the structure sensor's reach).
    pub max_range_m: f64,
}

impl Default for StructureTracking {
    fn default() -> Self {
        StructureTracking {
            search_m: 0.3,
            step_m: 0.1,
            rotation_max_rad: 7.5f64.to_radians(),
            rotation_step_rad: 2.5f64.to_radians(),
            max_points: 60,
            min_fit: 0.6,
            weight: 0.5,
            min_range_m: 0.3,
            max_range_m: 6.0,
        }
    }
}

impl StructureTracking {
    /// Checks every value against its range (the error names the field): the window and step
    /// finite and > 0 with `step_m ≤ search_m` and at most 20 steps each side,
    /// `rotation_max_rad` in [0, π/4] and at most 20 steps each side, `max_points` in
    /// [3, 1000], `min_fit` in [0, 1], `weight` in (0, 1], `0 < min_range_m < max_range_m`
    /// ≤ 100 m.
    pub fn validate(&self) -> Result<(), ServoError> {
        let pos = "must be finite and > 0";
        check_range(
            "structure_tracking.search_m",
            self.search_m,
            1e-6,
            10.0,
            pos,
        )?;
        check_range(
            "structure_tracking.step_m",
            self.step_m,
            self.search_m / 20.0,
            self.search_m,
            "must be in [search_m / 20, search_m]",
        )?;
        check_range(
            "structure_tracking.rotation_max_rad",
            self.rotation_max_rad,
            0.0,
            std::f64::consts::FRAC_PI_4,
            "must be in [0, π/4]",
        )?;
        check_range(
            "structure_tracking.rotation_step_rad",
            self.rotation_step_rad,
            (self.rotation_max_rad / 20.0).max(1e-6),
            std::f64::consts::FRAC_PI_4,
            "must be in [rotation_max_rad / 20, π/4] and > 0",
        )?;
        check_range(
            "structure_tracking.max_points",
            self.max_points as f64,
            scan_match::MIN_POINTS as f64,
            1000.0,
            "must be in [3, 1000]",
        )?;
        check_range(
            "structure_tracking.min_fit",
            self.min_fit,
            0.0,
            1.0,
            "must be in [0, 1]",
        )?;
        check_range(
            "structure_tracking.weight",
            self.weight,
            1e-9,
            1.0,
            "must be in (0, 1]",
        )?;
        check_range(
            "structure_tracking.min_range_m",
            self.min_range_m,
            1e-9,
            100.0,
            pos,
        )?;
        check_range(
            "structure_tracking.max_range_m",
            self.max_range_m,
            self.min_range_m,
            100.0,
            "must be in [min_range_m, 100]",
        )?;
        Ok(())
    }

    /// The alignment search these settings run (fit kernel [`TRACKING_SIGMA_M`], the offset
    /// prior of node retrieval's verification).
    fn scan_match(&self) -> ScanMatchConfig {
        ScanMatchConfig {
            sigma_m: TRACKING_SIGMA_M,
            search_m: self.search_m,
            step_m: self.step_m,
            rotation_max_rad: self.rotation_max_rad,
            rotation_step_rad: self.rotation_step_rad,
            max_points: self.max_points,
            min_fit: self.min_fit,
            prior: ScanMatchConfig::default().prior,
        }
    }

    /// The pose (map frame: position m, heading rad) that aligns `scan` (base frame) to
    /// `field`'s walls near the estimate `xy_m`, `yaw_rad`, when its fit reaches `min_fit`;
    /// `None` with fewer than [`scan_match::MIN_POINTS`] usable returns or a poor fit.
    ///
    /// # Complexity
    /// O(points · (lattice² · rotations + ascent steps)): with the defaults 7² · 7 poses of
    /// 60 points, at most ~21 000 lookups (fewer with the early exit).
    pub fn align(
        &self,
        field: &FitField,
        scan: &StructureScan,
        xy_m: [f64; 2],
        yaw_rad: f64,
    ) -> Option<Aligned> {
        let points =
            scan_match::scan_points(scan, self.min_range_m, self.max_range_m, self.max_points);
        if points.len() < scan_match::MIN_POINTS {
            return None;
        }
        scan_match::align(field, &points, xy_m, yaw_rad, &self.scan_match())
            .filter(|a| a.fit >= self.min_fit)
    }
}

/// The tracking field of a map's occupancy grid (kernel width [`TRACKING_SIGMA_M`]).
///
/// # Complexity
/// O(cells).
pub fn tracking_field(grid: &opg_core::scene_graph::OccupancyGrid) -> FitField {
    FitField::new(
        grid,
        &ScanMatchConfig {
            sigma_m: TRACKING_SIGMA_M,
            ..ScanMatchConfig::default()
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use opg_core::scene_graph::{Cell, GridSpec, OccupancyGrid};
    use opg_retrieve::structure::{StructureConfig, grid_scan};

    /// A 5 m × 3 m room with a 1 m × 2 m alcove (no symmetry), walls one 5 cm cell thick
    /// around the free cells.
    fn room() -> OccupancyGrid {
        let spec = GridSpec {
            origin_xy_m: [-0.5, -0.5],
            resolution_m: 0.05,
            width: 130,
            height: 120,
        };
        let inside = |x: f64, y: f64| {
            (0.0..=5.0).contains(&x) && (0.0..=3.0).contains(&y)
                || (0.0..=1.0).contains(&x) && (0.0..=5.0).contains(&y)
        };
        let mut g = OccupancyGrid::unknown(spec);
        for iy in 0..spec.height {
            for ix in 0..spec.width {
                let [x, y] = spec.center_m(ix, iy);
                let edge = [(-0.06, 0.0), (0.06, 0.0), (0.0, -0.06), (0.0, 0.06)]
                    .iter()
                    .any(|(a, b)| !inside(x + a, y + b));
                g.cells[spec.index(ix, iy)] = match (inside(x, y), edge) {
                    (true, true) => Cell::Occupied,
                    (true, false) => Cell::Free,
                    (false, _) => Cell::Unknown,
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
    fn corrects_an_estimate_that_is_off_by_a_fix_error() {
        let g = room();
        let field = tracking_field(&g);
        let t = StructureTracking::default();
        let (robot, yaw) = ([2.2, 1.4], 0.4);
        let scan = scan_from(&g, robot, yaw);
        // The estimate 0.25 m and 5° off, as a stale position fix leaves it.
        let a = t
            .align(&field, &scan, [2.4, 1.25], yaw - 5f64.to_radians())
            .expect("the walls fit");
        let err = (a.position_xy_m[0] - robot[0]).hypot(a.position_xy_m[1] - robot[1]);
        assert!(err < 0.05, "{a:?}");
        assert!((a.heading_rad - yaw).abs() < 1f64.to_radians(), "{a:?}");
        assert!(a.fit >= t.min_fit, "{a:?}");
    }

    #[test]
    fn a_scan_that_does_not_fit_the_walls_near_the_estimate_changes_nothing() {
        let g = room();
        let field = tracking_field(&g);
        let t = StructureTracking::default();
        // The scan of the alcove, the estimate in the main room: no pose within the window
        // puts the returns on walls.
        let scan = scan_from(&g, [0.5, 4.2], 0.0);
        assert_eq!(t.align(&field, &scan, [3.5, 1.5], 0.0), None);
        // Too few returns to pin a pose.
        let mut few = scan_from(&g, [2.2, 1.4], 0.0);
        few.rays.truncate(2);
        assert_eq!(t.align(&field, &few, [2.2, 1.4], 0.0), None);
        // Rays that are not finite are left out, not trusted.
        let mut bad = scan_from(&g, [2.2, 1.4], 0.0);
        for r in &mut bad.rays {
            r.range_m = Some(f64::NAN);
        }
        assert_eq!(t.align(&field, &bad, [2.2, 1.4], 0.0), None);
    }

    #[test]
    fn settings_out_of_range_name_their_field() {
        for (t, field) in [
            (
                StructureTracking {
                    search_m: f64::NAN,
                    ..StructureTracking::default()
                },
                "structure_tracking.search_m",
            ),
            (
                StructureTracking {
                    step_m: 0.001,
                    ..StructureTracking::default()
                },
                "structure_tracking.step_m",
            ),
            (
                StructureTracking {
                    rotation_step_rad: 0.0,
                    ..StructureTracking::default()
                },
                "structure_tracking.rotation_step_rad",
            ),
            (
                StructureTracking {
                    max_points: 2,
                    ..StructureTracking::default()
                },
                "structure_tracking.max_points",
            ),
            (
                StructureTracking {
                    weight: 0.0,
                    ..StructureTracking::default()
                },
                "structure_tracking.weight",
            ),
            (
                StructureTracking {
                    max_range_m: 0.1,
                    ..StructureTracking::default()
                },
                "structure_tracking.max_range_m",
            ),
        ] {
            match t.validate() {
                Err(ServoError::Config { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{field}: {other:?}"),
            }
        }
        StructureTracking::default().validate().unwrap();
    }
}
