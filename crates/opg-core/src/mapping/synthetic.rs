//! A unit-free synthetic segment stream for tests and benchmarks of the mapper: boxes in a flat,
//! a camera going round, each frame seeing the nearest boxes as one segment each (points on the
//! faces that face the camera, depth noise), features = per-object base + noise at a set cosine.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::recording::{CameraIntrinsics, Frame, Pose3, Segment};

/// What to generate.
#[derive(Clone, Debug, PartialEq)]
pub struct SyntheticConfig {
    /// RNG seed.
    pub seed: u64,
    /// Boxes in the flat.
    pub objects: usize,
    /// Flat size `[x, y]` (m).
    pub flat_m: [f64; 2],
    /// Frames.
    pub frames: usize,
    /// Segments per frame (the nearest boxes).
    pub segments_per_frame: usize,
    /// Points per segment (before downsampling).
    pub points_per_segment: usize,
    /// Feature dimension.
    pub feature_dim: usize,
    /// Relative depth noise (σ of the range factor).
    pub depth_noise: f64,
    /// Expected cosine between a detection's feature and its object's base feature.
    pub feature_cos: f64,
    /// Labels cycle through this many categories.
    pub categories: usize,
}

impl Default for SyntheticConfig {
    fn default() -> Self {
        SyntheticConfig {
            seed: 7,
            objects: 100,
            flat_m: [10.0, 8.0],
            frames: 2000,
            segments_per_frame: 30,
            points_per_segment: 500,
            feature_dim: 384,
            depth_noise: 0.01,
            feature_cos: 0.95,
            categories: 20,
        }
    }
}

/// One generated box (ground truth).
#[derive(Clone, Debug, PartialEq)]
pub struct SyntheticObject {
    /// Box centre (m, world).
    pub center: [f64; 3],
    /// Half extents (m).
    pub half: [f64; 3],
    /// Label.
    pub label: String,
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    // Box–Muller; u1 in (0, 1] keeps ln finite.
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn unit(v: &mut [f64]) {
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    v.iter_mut().for_each(|x| *x /= n);
}

/// Generates the stream: the frames and the boxes they show.
pub fn synthetic_stream(cfg: &SyntheticConfig) -> (Vec<Frame>, Vec<SyntheticObject>) {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let d = cfg.feature_dim;
    let objects: Vec<SyntheticObject> = (0..cfg.objects)
        .map(|i| {
            let half = [
                rng.random_range(0.1..0.5),
                rng.random_range(0.1..0.5),
                rng.random_range(0.1..0.5),
            ];
            SyntheticObject {
                center: [
                    rng.random_range(half[0]..cfg.flat_m[0] - half[0]),
                    rng.random_range(half[1]..cfg.flat_m[1] - half[1]),
                    half[2],
                ],
                half,
                label: format!("category_{}", i % cfg.categories.max(1)),
            }
        })
        .collect();
    let bases: Vec<Vec<f64>> = (0..cfg.objects)
        .map(|_| {
            let mut v: Vec<f64> = (0..d).map(|_| gauss(&mut rng)).collect();
            unit(&mut v);
            v
        })
        .collect();
    // cos = 1 / √(1 + r²) for a noise of norm r nearly orthogonal to the base.
    let r = (1.0 / (cfg.feature_cos * cfg.feature_cos) - 1.0).sqrt();
    let mut frames = Vec::with_capacity(cfg.frames);
    for k in 0..cfg.frames {
        let theta = std::f64::consts::TAU * k as f64 / 200.0;
        let cam = Vector3::new(
            cfg.flat_m[0] / 2.0 + 0.35 * cfg.flat_m[0] * theta.cos(),
            cfg.flat_m[1] / 2.0 + 0.35 * cfg.flat_m[1] * theta.sin(),
            1.2,
        );
        let yaw: f64 = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let (s, c) = yaw.sin_cos();
        // Optical frame: z forward, x right, y down (columns of world_from_camera).
        let r_wc = Matrix3::from_columns(&[
            Vector3::new(s, -c, 0.0),
            Vector3::new(0.0, 0.0, -1.0),
            Vector3::new(c, s, 0.0),
        ]);
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r_wc));
        let pose = Pose3 {
            translation: [cam.x, cam.y, cam.z],
            rotation_xyzw: [q.i, q.j, q.k, q.w],
        };
        let mut order: Vec<(f64, usize)> = objects
            .iter()
            .enumerate()
            .map(|(i, o)| {
                let dx = o.center[0] - cam.x;
                let dy = o.center[1] - cam.y;
                (dx * dx + dy * dy, i)
            })
            .collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut segments = Vec::with_capacity(cfg.segments_per_frame);
        for &(_, oi) in order.iter().take(cfg.segments_per_frame) {
            let o = &objects[oi];
            // Faces facing the camera: (axis, sign, area).
            let mut faces = Vec::new();
            for a in 0..3 {
                for sign in [-1.0, 1.0] {
                    let mut fc = o.center;
                    fc[a] += sign * o.half[a];
                    if sign * (cam[a] - fc[a]) > 0.0 {
                        let (b1, b2) = ((a + 1) % 3, (a + 2) % 3);
                        faces.push((a, sign, 4.0 * o.half[b1] * o.half[b2]));
                    }
                }
            }
            let total: f64 = faces.iter().map(|f| f.2).sum();
            let mut pts = Vec::with_capacity(cfg.points_per_segment);
            for _ in 0..cfg.points_per_segment {
                let mut pick = rng.random::<f64>() * total;
                let mut face = faces[faces.len() - 1];
                for f in &faces {
                    if pick < f.2 {
                        face = *f;
                        break;
                    }
                    pick -= f.2;
                }
                let (a, sign, _) = face;
                let mut w = o.center;
                w[a] += sign * o.half[a];
                for b in [(a + 1) % 3, (a + 2) % 3] {
                    w[b] += rng.random_range(-o.half[b]..o.half[b]);
                }
                let pc = r_wc.transpose() * (Vector3::from(w) - cam);
                let pc = pc * (1.0 + cfg.depth_noise * gauss(&mut rng));
                pts.push([pc.x as f32, pc.y as f32, pc.z as f32]);
            }
            let mut f: Vec<f64> = bases[oi]
                .iter()
                .map(|b| b + r * gauss(&mut rng) / (d as f64).sqrt())
                .collect();
            unit(&mut f);
            segments.push(Segment {
                points_in_camera: pts,
                feature: f.iter().map(|x| *x as f32).collect(),
                label: o.label.clone(),
                caption: format!("a {}", o.label),
                confidence: rng.random_range(0.5..1.0),
                mask_centroid_px: [0.0, 0.0],
                mask_area_px: 0,
            });
        }
        frames.push(Frame {
            index: k as u32,
            stamp_ns: k as u64 * 100_000_000,
            world_from_base_odom: pose,
            world_from_base_truth: None,
            world_from_camera: pose,
            intrinsics: CameraIntrinsics {
                width: 640,
                height: 480,
                fx: 500.0,
                fy: 500.0,
                cx: 320.0,
                cy: 240.0,
            },
            segments,
            structure_points_in_camera: Vec::new(),
            detections: Vec::new(),
            detection_fov_rad: std::f32::consts::TAU,
        });
    }
    (frames, objects)
}
