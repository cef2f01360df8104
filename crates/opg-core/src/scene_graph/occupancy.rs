//! Building the occupancy grid from the mapper's structure points and the trajectory
//! (design.md §4.2): walls in a height band are occupied; observed floor and the robot's
//! footprint are free; everything else is unknown.

use super::grid::{Cell, GridSpec, OccupancyGrid};
use serde::{Deserialize, Serialize};

/// Settings of [`build_occupancy`], every default with its reason.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OccupancyConfig {
    /// Cell edge (m). Default 0.05: design.md §4.2; a door gap (≥ 0.7 m) spans ≥ 14 cells and a
    /// wall (≥ 0.1 m) at least two, while a 100 m² apartment has ~4·10⁴ cells.
    pub resolution_m: f64,
    /// Floor height (m, world z); `None` = estimated as the most populated 5 cm height bin of
    /// the structure points (the floor is the one large horizontal surface they sample).
    pub floor_z_m: Option<f64>,
    /// Points within ± this of the floor are observed floor (m). Default 0.1: depth noise is
    /// 1 % of ≤ 6 m, and the floor estimate is good to half a bin.
    pub floor_tolerance_m: f64,
    /// Lower edge of the wall band above the floor (m). Default 0.2: design.md §4.2; skirting,
    /// rugs and floor clutter stay out.
    pub wall_band_min_m: f64,
    /// Upper edge of the wall band above the floor (m). Default 1.8: design.md §4.2; the
    /// robot never needs the space above, and ceilings and lamps stay out.
    pub wall_band_max_m: f64,
    /// Radius of the robot's footprint marked free around every trajectory pose (m).
    /// Default 0.2: the simulated robot's radius (the space it drove through was free).
    pub footprint_radius_m: f64,
    /// Unknown margin around the data (m). Default 0.5, so that rooms at the edge still have
    /// an outside and the distance field sees the outer walls as walls.
    pub margin_m: f64,
    /// Refuse grids with more cells (a bound on memory for untrusted input). Default 2²⁶
    /// (≈ 400 m × 400 m at 5 cm).
    pub max_cells: usize,
}

impl Default for OccupancyConfig {
    fn default() -> Self {
        OccupancyConfig {
            resolution_m: 0.05,
            floor_z_m: None,
            floor_tolerance_m: 0.1,
            wall_band_min_m: 0.2,
            wall_band_max_m: 1.8,
            footprint_radius_m: 0.2,
            margin_m: 0.5,
            max_cells: 1 << 26,
        }
    }
}

/// Why an occupancy grid cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OccupancyError {
    /// A setting out of range.
    #[error("occupancy config: {field} = {value} {reason}")]
    Config {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is wrong.
        reason: &'static str,
    },
    /// Nothing to build a grid from.
    #[error("no structure points and no trajectory: nothing to build an occupancy grid from")]
    Empty,
    /// The data spans too large an area.
    #[error(
        "the structure points and trajectory span {width} × {height} cells at {resolution_m} m, over the limit of {max_cells} cells (is a point far outside the building?)"
    )]
    TooLarge {
        /// Cells along x.
        width: usize,
        /// Cells along y.
        height: usize,
        /// The resolution (m).
        resolution_m: f64,
        /// The limit.
        max_cells: usize,
    },
}

impl OccupancyConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), OccupancyError> {
        let bad = |field, value, reason| {
            Err(OccupancyError::Config {
                field,
                value,
                reason,
            })
        };
        for (field, v) in [
            ("resolution_m", self.resolution_m),
            ("floor_tolerance_m", self.floor_tolerance_m),
            ("wall_band_max_m", self.wall_band_max_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, v, "must be finite and > 0");
            }
        }
        for (field, v) in [
            ("footprint_radius_m", self.footprint_radius_m),
            ("margin_m", self.margin_m),
            ("wall_band_min_m", self.wall_band_min_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, v, "must be finite and ≥ 0");
            }
        }
        if self.wall_band_min_m >= self.wall_band_max_m {
            return bad(
                "wall_band_min_m",
                self.wall_band_min_m,
                "must be below wall_band_max_m",
            );
        }
        if let Some(z) = self.floor_z_m
            && !z.is_finite()
        {
            return bad("floor_z_m", z, "must be finite");
        }
        Ok(())
    }
}

/// The floor height: the most populated 5 cm bin of `z` (ties: the lower bin), its centre.
/// `None` without finite points.
pub fn estimate_floor_z(points: &[[f32; 3]]) -> Option<f64> {
    let mut bins = std::collections::BTreeMap::<i64, usize>::new();
    for p in points {
        let z = f64::from(p[2]);
        if z.is_finite() && z.abs() < 1e6 {
            *bins.entry((z / 0.05).floor() as i64).or_default() += 1;
        }
    }
    let mut best: Option<(i64, usize)> = None;
    for (&b, &n) in &bins {
        if best.is_none_or(|(_, m)| n > m) {
            best = Some((b, n));
        }
    }
    best.map(|(b, _)| (b as f64 + 0.5) * 0.05)
}

/// Builds the occupancy grid (paper §III-B, design.md §4.2).
///
/// # Arguments
/// - `structure_points`: wall and floor points (m, world frame), e.g.
///   [`crate::mapping::MapResult::structure_points`]; non-finite ones are skipped.
/// - `trajectory_xy_m`: the robot's base positions (m, world xy); their footprint is free.
///
/// # Returns
/// A grid covering all finite inputs plus the margin: a cell is `Occupied` when a point in the
/// wall band falls in it, else `Free` when floor points or the footprint cover it, else
/// `Unknown`.
///
/// # Complexity
/// O(points + trajectory · footprint cells + cells).
pub fn build_occupancy(
    structure_points: &[[f32; 3]],
    trajectory_xy_m: &[[f64; 2]],
    cfg: &OccupancyConfig,
) -> Result<OccupancyGrid, OccupancyError> {
    cfg.validate()?;
    let finite = |v: f64| v.is_finite() && v.abs() < 1e7;
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    let mut grow = |x: f64, y: f64, r: f64| {
        lo[0] = lo[0].min(x - r);
        lo[1] = lo[1].min(y - r);
        hi[0] = hi[0].max(x + r);
        hi[1] = hi[1].max(y + r);
    };
    for p in structure_points {
        let (x, y) = (f64::from(p[0]), f64::from(p[1]));
        if finite(x) && finite(y) && finite(f64::from(p[2])) {
            grow(x, y, 0.0);
        }
    }
    for t in trajectory_xy_m {
        if finite(t[0]) && finite(t[1]) {
            grow(t[0], t[1], cfg.footprint_radius_m);
        }
    }
    if !lo[0].is_finite() {
        return Err(OccupancyError::Empty);
    }
    let r = cfg.resolution_m;
    let origin = [
        ((lo[0] - cfg.margin_m) / r).floor() * r,
        ((lo[1] - cfg.margin_m) / r).floor() * r,
    ];
    let width = ((hi[0] + cfg.margin_m - origin[0]) / r).floor() as usize + 1;
    let height = ((hi[1] + cfg.margin_m - origin[1]) / r).floor() as usize + 1;
    if width.saturating_mul(height) > cfg.max_cells {
        return Err(OccupancyError::TooLarge {
            width,
            height,
            resolution_m: r,
            max_cells: cfg.max_cells,
        });
    }
    let spec = GridSpec {
        origin_xy_m: origin,
        resolution_m: r,
        width,
        height,
    };
    let mut grid = OccupancyGrid::unknown(spec);
    let floor = cfg
        .floor_z_m
        .or_else(|| estimate_floor_z(structure_points))
        .unwrap_or(0.0);
    let mut walls = Vec::new();
    for p in structure_points {
        let (x, y, z) = (f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
        if !(finite(x) && finite(y) && finite(z)) {
            continue;
        }
        let Some((ix, iy)) = spec.cell_of(x, y) else {
            continue;
        };
        let h = z - floor;
        if (h - 0.0).abs() <= cfg.floor_tolerance_m {
            grid.cells[spec.index(ix, iy)] = Cell::Free;
        } else if h >= cfg.wall_band_min_m && h <= cfg.wall_band_max_m {
            walls.push(spec.index(ix, iy));
        }
    }
    let reach = (cfg.footprint_radius_m / r).ceil() as i64;
    for t in trajectory_xy_m {
        let Some((cx, cy)) = spec.cell_of(t[0], t[1]) else {
            continue;
        };
        for dy in -reach..=reach {
            for dx in -reach..=reach {
                let (ix, iy) = (cx as i64 + dx, cy as i64 + dy);
                if ix < 0 || iy < 0 || ix >= width as i64 || iy >= height as i64 {
                    continue;
                }
                let c = spec.center_m(ix as usize, iy as usize);
                if (c[0] - t[0]).hypot(c[1] - t[1]) <= cfg.footprint_radius_m {
                    grid.cells[spec.index(ix as usize, iy as usize)] = Cell::Free;
                }
            }
        }
    }
    // Walls last: a wall point wins over floor seen through a door edge or a footprint that
    // grazes a wall.
    for i in walls {
        grid.cells[i] = Cell::Occupied;
    }
    Ok(grid)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn walls_floor_and_footprint() {
        let mut pts = Vec::new();
        // Floor at z = 0.02 over x in [0, 2), y in [0, 1); a wall at x = 2 up to 2.4 m.
        for i in 0..40 {
            for j in 0..20 {
                pts.push([i as f32 * 0.05 + 0.025, j as f32 * 0.05 + 0.025, 0.02]);
            }
        }
        for j in 0..20 {
            for k in 0..48 {
                pts.push([2.025, j as f32 * 0.05 + 0.025, k as f32 * 0.05]);
            }
        }
        assert!((estimate_floor_z(&pts).unwrap() - 0.025).abs() < 1e-9);
        let g = build_occupancy(&pts, &[[1.0, 2.0]], &OccupancyConfig::default()).unwrap();
        assert_eq!(g.at_m(1.0, 0.5), Cell::Free);
        assert_eq!(g.at_m(2.03, 0.5), Cell::Occupied);
        assert_eq!(g.at_m(1.0, 2.1), Cell::Free, "footprint");
        assert_eq!(g.at_m(1.0, 1.5), Cell::Unknown);
        assert_eq!(g.at_m(1.0, 2.3), Cell::Unknown, "outside the footprint");
        // Margin: 0.5 m of unknown around everything.
        assert_eq!(g.at_m(-0.45, 0.5), Cell::Unknown);
        assert!(g.spec.origin_xy_m[0] <= -0.5 + 1e-9);
    }

    #[test]
    fn bad_input_is_named() {
        assert_eq!(
            build_occupancy(&[], &[], &OccupancyConfig::default()),
            Err(OccupancyError::Empty)
        );
        let e = build_occupancy(
            &[[0.0, 0.0, 0.0], [1e6, 1e6, 0.0]],
            &[],
            &OccupancyConfig::default(),
        )
        .unwrap_err();
        assert!(matches!(e, OccupancyError::TooLarge { .. }), "{e}");
        let cfg = OccupancyConfig {
            resolution_m: f64::NAN,
            ..Default::default()
        };
        assert!(
            build_occupancy(&[[0.0; 3]], &[], &cfg)
                .unwrap_err()
                .to_string()
                .contains("resolution_m")
        );
        let cfg = OccupancyConfig {
            wall_band_min_m: 2.0,
            ..Default::default()
        };
        assert!(cfg.validate().is_err());
    }
}
