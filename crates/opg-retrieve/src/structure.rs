//! The structure channel of node retrieval (an extension of paper §III-D.2, design.md §4.4):
//! what the robot sees besides objects — the walls around it — as a second channel of the
//! panoramic descriptor, so that places with few or no objects in sight can still be told
//! apart.
//!
//! **Signature.** A [`StructureScan`] is a set of horizontal rays, each a bearing (rad, in the
//! scan's frame: base for a live scan, world for a node) and the range to the nearest structure
//! point along it (m), or none within [`StructureConfig::max_range_m`]. Its signature has the
//! descriptor's `N` bins (bin `b` centred on bearing `b · 2π/N`, the same convention, so one
//! circular shift turns both channels): per bin, the mean of `ln r` over the rays whose nearest
//! bin centre it is (`r` clamped to `[min_range_m, max_range_m]`; no return counts as
//! `max_range_m`), then centred on the mean over the filled bins, clipped to
//! `±clip_log` (a wall missing from the map, an open door: one bin's error is bounded), and
//! L2-normalised. The dot product of two signatures at a shift is the correlation of their
//! log-range profiles, a scale-free comparison robust to a bin or two gone wrong.
//!
//! **Node side.** A node's scan is cast on the map's occupancy grid (the walls of the structure
//! points the mapper keeps, design.md §4.2) from the node's position ([`grid_scan`]): it needs
//! nothing stored in the graph, and is rebuilt deterministically at load time like the object
//! descriptors.
//!
//! **Joint descriptor.** Per bin, the object descriptor's `d` values times `√(1 − w)` and the
//! structure signature's value times `√w` (`w` = [`StructureConfig::weight`]) make one
//! `N × (d + 1)` descriptor, so the index's shift search and DFT-magnitude prefilter
//! ([`crate::kernels`]) apply unchanged: the score at shift `k` is
//! `(1 − w)·cos_objects(k) + w·corr_structure(k)`, the best shift is one shift for both
//! channels, and the prefilter bound still holds (it bounds any dot product over shifts). A
//! side without objects (or without a structure signature) has that channel zero: a node with no
//! object in sight is still indexed by its walls.
//!
//! **Verification.** The signature tells rooms apart, not a node from its neighbour 0.5 m
//! away; the scan itself, aligned to the map around each candidate ([`crate::scan_match`]),
//! places the robot between them.

use crate::RetrieveError;
use opg_core::scene_graph::{Cell, OccupancyGrid};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// One ray of a structure scan.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StructureRay {
    /// Bearing (rad) in the scan's frame (base for a live scan, world for a node), any value
    /// (wrapped when binned).
    pub bearing_rad: f64,
    /// Range to the nearest structure point along the ray (m); `None` when nothing was hit
    /// within the sensor's reach.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range_m: Option<f64>,
}

/// A panoramic scan of the structure (walls) around a viewpoint.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StructureScan {
    /// The rays.
    pub rays: Vec<StructureRay>,
}

/// How the structure channel is built and weighted (query time: not stored with a graph, the
/// node scans follow from the graph's occupancy grid).
///
/// Defaults, and why:
/// - `weight = 0.5`: the structure channel's share `w` of the joint score. E3's weight sweep
///   (`opg eval --only E3`, 60 queries per scene, verified R@1, docs/eval.md): standard set
///   0.912 / 0.914 / 0.900 at w = 0.25 / 0.5 / 0.75; realistic set, standard condition
///   0.819 / 0.823 / 0.786; realistic condition 0.653 / 0.695 / 0.674. A larger share lets walls
///   override objects where both are informative, a smaller one leaves few-object places to
///   chance.
/// - `max_range_m = 6.0`: the structure sensor's reach (the simulator's `structure.max_depth_m`,
///   a depth camera's useful range); node rays on the grid stop there too, so both sides clamp
///   alike.
/// - `min_range_m = 0.3`: below the robot's footprint no wall can be; the log of a smaller range
///   would only amplify noise.
/// - `clip_log = 1.0`: a bin's centred log-range is clipped to ±1 (a factor e ≈ 2.7 from the
///   mean): an open door or a wall missing from the map changes one bin by a bounded amount.
/// - `grid_rays = 360`: rays cast per node on the grid (1°, ten per 10° bin), the resolution of
///   a 2D scan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StructureConfig {
    /// Share `w` of the structure channel in the joint score, in (0, 1).
    pub weight: f64,
    /// Ranges beyond this count as no return (m).
    pub max_range_m: f64,
    /// Ranges below this are clamped to it (m).
    pub min_range_m: f64,
    /// Clip of a bin's centred log-range (natural log units).
    pub clip_log: f64,
    /// Rays cast per node on the occupancy grid.
    pub grid_rays: usize,
}

impl Default for StructureConfig {
    fn default() -> Self {
        Self {
            weight: 0.5,
            max_range_m: 6.0,
            min_range_m: 0.3,
            clip_log: 1.0,
            grid_rays: 360,
        }
    }
}

impl StructureConfig {
    /// Checks `weight` in (0, 1), `0 < min_range_m < max_range_m` (finite), `clip_log > 0`,
    /// `grid_rays` in [4, 100 000].
    pub fn validate(&self) -> Result<(), RetrieveError> {
        let bad = crate::error::config_error;
        if !(self.weight > 0.0 && self.weight < 1.0) {
            return bad(
                "structure.weight",
                self.weight.to_string(),
                "must be in (0, 1) (turn the channel off instead of 0)",
            );
        }
        if !(self.min_range_m.is_finite()
            && self.max_range_m.is_finite()
            && self.min_range_m > 0.0
            && self.min_range_m < self.max_range_m)
        {
            return bad(
                "structure.min_range_m/max_range_m",
                format!("{}/{}", self.min_range_m, self.max_range_m),
                "must be finite with 0 < min_range_m < max_range_m",
            );
        }
        if !(self.clip_log.is_finite() && self.clip_log > 0.0) {
            return bad(
                "structure.clip_log",
                self.clip_log.to_string(),
                "must be finite and > 0",
            );
        }
        if !(4..=100_000).contains(&self.grid_rays) {
            return bad(
                "structure.grid_rays",
                self.grid_rays.to_string(),
                "must be in [4, 100000]",
            );
        }
        Ok(())
    }
}

/// Checks a scan: every bearing finite, every range finite and ≥ 0. Errors name the ray.
pub fn validate_scan(scan: &StructureScan) -> Result<(), RetrieveError> {
    for (i, r) in scan.rays.iter().enumerate() {
        if !r.bearing_rad.is_finite() {
            return Err(RetrieveError::Scan {
                ray: i,
                problem: format!("bearing_rad = {} is not finite", r.bearing_rad),
            });
        }
        if let Some(m) = r.range_m
            && !(m.is_finite() && m >= 0.0)
        {
            return Err(RetrieveError::Scan {
                ray: i,
                problem: format!("range_m = {m} is not finite and ≥ 0"),
            });
        }
    }
    Ok(())
}

/// The structure signature of `scan` on `bins` bins (see the module docs): unit L2 norm, or
/// `None` when the scan has no ray or its profile is flat (every bin at the same range, e.g.
/// nothing within reach), which carries no layout.
///
/// Complexity: O(rays + bins).
pub fn signature(scan: &StructureScan, bins: usize, cfg: &StructureConfig) -> Option<Vec<f32>> {
    let mut sum = vec![0.0f64; bins];
    let mut count = vec![0u32; bins];
    let (lo, hi) = (cfg.min_range_m, cfg.max_range_m);
    for r in &scan.rays {
        if !r.bearing_rad.is_finite() {
            continue;
        }
        let range = match r.range_m {
            Some(m) if m.is_finite() && m <= hi => m.max(lo),
            _ => hi,
        };
        let b =
            ((r.bearing_rad / (TAU / bins as f64) + 0.5).floor() as i64).rem_euclid(bins as i64);
        sum[b as usize] += range.ln();
        count[b as usize] += 1;
    }
    let filled: Vec<usize> = (0..bins).filter(|&b| count[b] > 0).collect();
    if filled.is_empty() {
        return None;
    }
    let mean_bin = |b: usize| sum[b] / f64::from(count[b]);
    let mean = filled.iter().map(|&b| mean_bin(b)).sum::<f64>() / filled.len() as f64;
    let mut v = vec![0.0f64; bins];
    for &b in &filled {
        v[b] = (mean_bin(b) - mean).clamp(-cfg.clip_log, cfg.clip_log);
    }
    let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    // A flat profile (all bins equal within rounding) has no direction.
    if norm.is_nan() || norm < 1e-6 {
        return None;
    }
    Some(v.iter().map(|x| (x / norm) as f32).collect())
}

/// The scan of the structure around `position_xy_m` (world frame) on the map's occupancy grid:
/// `cfg.grid_rays` rays at bearings `(i + ½) · 2π / grid_rays` (world frame; the half ray keeps
/// them off the bin edges when the rays divide the bins), each marched in steps of
/// half a cell until an `Occupied` cell (a wall); no return when it leaves the grid or passes
/// `max_range_m`. `Unknown` cells do not stop a ray (the map saw no wall there).
///
/// Complexity: O(grid_rays · max_range / resolution).
pub fn grid_scan(
    grid: &OccupancyGrid,
    position_xy_m: [f64; 2],
    cfg: &StructureConfig,
) -> StructureScan {
    let res = grid.spec.resolution_m;
    let step = if res.is_finite() && res > 0.0 {
        0.5 * res
    } else {
        return StructureScan::default();
    };
    let steps = (cfg.max_range_m / step).ceil() as usize;
    let rays = (0..cfg.grid_rays)
        .map(|i| {
            let bearing_rad = (i as f64 + 0.5) * TAU / cfg.grid_rays as f64;
            let (s, c) = bearing_rad.sin_cos();
            let mut range_m = None;
            for j in 1..=steps {
                let t = j as f64 * step;
                if t > cfg.max_range_m {
                    break;
                }
                let p = [position_xy_m[0] + t * c, position_xy_m[1] + t * s];
                match grid.spec.cell_of(p[0], p[1]) {
                    None => break,
                    Some((ix, iy)) if grid.get(ix, iy) == Cell::Occupied => {
                        range_m = Some(t);
                        break;
                    }
                    Some(_) => {}
                }
            }
            StructureRay {
                bearing_rad,
                range_m,
            }
        })
        .collect();
    StructureScan { rays }
}

/// The joint descriptor values (`bins × (dim + 1)`, bin-major) of an object descriptor
/// (`bins × dim`, or `None`: no objects) and a structure signature (`bins`, or `None`), with
/// weights `√(1 − w)` and `√w`. `None` when both are absent.
pub(crate) fn joint(
    objects: Option<&[f32]>,
    structure: Option<&[f32]>,
    bins: usize,
    dim: usize,
    weight: f64,
) -> Option<Vec<f32>> {
    if objects.is_none() && structure.is_none() {
        return None;
    }
    let (a, b) = ((1.0 - weight).sqrt() as f32, weight.sqrt() as f32);
    let mut out = vec![0.0f32; bins * (dim + 1)];
    for bin in 0..bins {
        let row = &mut out[bin * (dim + 1)..(bin + 1) * (dim + 1)];
        if let Some(o) = objects {
            for (x, y) in row[..dim].iter_mut().zip(&o[bin * dim..(bin + 1) * dim]) {
                *x = a * y;
            }
        }
        if let Some(s) = structure {
            row[dim] = b * s[bin];
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use opg_core::scene_graph::GridSpec;

    /// A rectangular room `[0, w] × [0, h]` of walls on a 0.05 m grid, free inside.
    fn room(w: f64, h: f64) -> OccupancyGrid {
        let res = 0.05;
        let spec = GridSpec {
            origin_xy_m: [-0.5, -0.5],
            resolution_m: res,
            width: ((w + 1.0) / res) as usize,
            height: ((h + 1.0) / res) as usize,
        };
        let mut g = OccupancyGrid::unknown(spec);
        for iy in 0..spec.height {
            for ix in 0..spec.width {
                let [x, y] = spec.center_m(ix, iy);
                let wall = (x.abs() < 0.05 || (x - w).abs() < 0.05)
                    && (-0.05..=h + 0.05).contains(&y)
                    || (y.abs() < 0.05 || (y - h).abs() < 0.05) && (-0.05..=w + 0.05).contains(&x);
                let i = spec.index(ix, iy);
                g.cells[i] = if wall {
                    Cell::Occupied
                } else if (0.0..w).contains(&x) && (0.0..h).contains(&y) {
                    Cell::Free
                } else {
                    Cell::Unknown
                };
            }
        }
        g
    }

    #[test]
    fn grid_scan_finds_the_walls() {
        let g = room(4.0, 3.0);
        let cfg = StructureConfig::default();
        let s = grid_scan(&g, [1.0, 1.0], &cfg);
        assert_eq!(s.rays.len(), 360);
        // East wall at x = 4 (3 m), north at y = 3 (2 m), west 1 m, south 1 m (± a cell).
        for (i, want) in [(0, 3.0), (90, 2.0), (180, 1.0), (271, 1.0)] {
            let r = s.rays[i].range_m.unwrap();
            assert!((r - want).abs() < 0.1, "ray {i}: {r}");
        }
        // Outside the room's reach nothing is hit.
        let far = StructureConfig {
            max_range_m: 0.5,
            ..cfg.clone()
        };
        assert!(
            grid_scan(&g, [2.0, 1.5], &far)
                .rays
                .iter()
                .all(|r| r.range_m.is_none())
        );
        // No ray, or a flat profile: no signature.
        assert_eq!(signature(&StructureScan::default(), 36, &cfg), None);
        assert_eq!(signature(&grid_scan(&g, [2.0, 1.5], &far), 36, &cfg), None);
    }

    #[test]
    fn signature_is_unit_and_turns_with_the_scan() {
        let g = room(5.0, 2.5);
        let cfg = StructureConfig::default();
        let s = grid_scan(&g, [1.2, 0.8], &cfg);
        let a = signature(&s, 36, &cfg).unwrap();
        let n: f32 = a.iter().map(|x| x * x).sum();
        assert!((n - 1.0).abs() < 1e-5);
        // The same scan turned by 3 bins (30°): the signature is shifted by 3 bins.
        let turned = StructureScan {
            rays: s
                .rays
                .iter()
                .map(|r| StructureRay {
                    bearing_rad: r.bearing_rad - 30f64.to_radians(),
                    ..*r
                })
                .collect(),
        };
        let b = signature(&turned, 36, &cfg).unwrap();
        for i in 0..36 {
            assert!((b[i] - a[(i + 3) % 36]).abs() < 1e-5, "bin {i}");
        }
    }

    #[test]
    fn config_and_scan_errors_name_the_field() {
        let c = StructureConfig {
            weight: 1.0,
            ..StructureConfig::default()
        };
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("structure.weight")
        );
        assert!(StructureConfig::default().validate().is_ok());
        let s = StructureScan {
            rays: vec![
                StructureRay {
                    bearing_rad: 0.0,
                    range_m: Some(1.0),
                },
                StructureRay {
                    bearing_rad: 0.1,
                    range_m: Some(f64::NAN),
                },
            ],
        };
        let e = validate_scan(&s).unwrap_err().to_string();
        assert!(e.contains("ray 1") && e.contains("range_m"), "{e}");
    }
}
