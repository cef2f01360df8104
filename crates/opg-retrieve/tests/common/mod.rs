//! A small realistic scene for the accuracy tests: objects of repeated categories scattered in a
//! 16 × 12 m area, nodes at least 1.5 m apart, snapshots of the objects within 6 m, and noisy
//! panoramic queries from near the nodes (evaluation.md's standard noise: bearing σ = 1.5°, 10 %
//! missed detections, observation features at cosine ≈ 0.95 to the instance's, instances at
//! ≈ 0.87 to their category's).
#![allow(dead_code)]

use opg_core::observation::{Keypoint, Observation};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::f64::consts::{PI, TAU};

pub const FEATURE_DIM: usize = 384;
pub const RANGE_M: f64 = 6.0;

pub struct Object {
    pub x: f64,
    pub y: f64,
    pub label: String,
    pub feature: Vec<f32>,
}

pub struct Scene {
    pub objects: Vec<Object>,
    pub nodes: Vec<(f64, f64)>,
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

/// `f` plus isotropic noise so that the cosine to `f` is about `cos`, normalised.
pub fn perturb(rng: &mut ChaCha8Rng, f: &[f32], cos: f64) -> Vec<f32> {
    // For a unit vector in dimension D plus N(0, σ²) per component, cos ≈ 1 / sqrt(1 + D σ²).
    let sigma = ((1.0 / (cos * cos) - 1.0) / f.len() as f64).sqrt();
    let mut v: Vec<f32> = f.iter().map(|x| x + (sigma * normal(rng)) as f32).collect();
    opg_core::feature::normalize(&mut v);
    v
}

impl Scene {
    /// Categories with random unit features.
    pub fn generate(seed: u64, objects: usize, categories: usize, nodes: usize) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
        let cats: Vec<Vec<f32>> = (0..categories)
            .map(|_| {
                let mut v: Vec<f32> = (0..FEATURE_DIM).map(|_| normal(&mut rng) as f32).collect();
                opg_core::feature::normalize(&mut v);
                v
            })
            .collect();
        Self::generate_with(seed, objects, &cats, nodes)
    }

    /// Categories with the given features (e.g. real text embeddings, which are correlated).
    pub fn generate_with(seed: u64, objects: usize, cats: &[Vec<f32>], nodes: usize) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let categories = cats.len();
        let objects = (0..objects)
            .map(|_| {
                let c = rng.random_range(0..categories);
                Object {
                    x: rng.random_range(0.0..16.0),
                    y: rng.random_range(0.0..12.0),
                    label: format!("category{c}"),
                    feature: perturb(&mut rng, &cats[c], 0.87),
                }
            })
            .collect();
        let mut ns: Vec<(f64, f64)> = Vec::new();
        while ns.len() < nodes {
            let p = (rng.random_range(0.5..15.5), rng.random_range(0.5..11.5));
            if ns.iter().all(|q| (q.0 - p.0).hypot(q.1 - p.1) >= 1.5) {
                ns.push(p);
            }
        }
        Self { objects, nodes: ns }
    }

    /// Node `i`'s snapshot: objects within 6 m, world bearings, exact.
    pub fn snapshot(&self, i: usize) -> Vec<Keypoint> {
        let (x, y) = self.nodes[i];
        self.objects
            .iter()
            .filter_map(|o| {
                let r = (o.x - x).hypot(o.y - y);
                (r <= RANGE_M).then(|| Keypoint {
                    bearing_rad: (o.y - y).atan2(o.x - x),
                    range_m: Some(r),
                    label: o.label.clone(),
                    feature: o.feature.clone(),
                    confidence: 1.0,
                    object: None,
                })
            })
            .collect()
    }

    /// A noisy panoramic observation from `(x, y)` with world heading `yaw` (base bearings).
    pub fn observe(&self, rng: &mut ChaCha8Rng, x: f64, y: f64, yaw: f64) -> Observation {
        let mut keypoints = Vec::new();
        for o in &self.objects {
            let r = (o.x - x).hypot(o.y - y);
            if r > RANGE_M || rng.random_bool(0.1) {
                continue;
            }
            let world = (o.y - y).atan2(o.x - x);
            let noise = 1.5f64.to_radians() * normal(rng);
            keypoints.push(Keypoint {
                bearing_rad: opg_core::geometry::wrap_angle(world - yaw + noise),
                range_m: Some(r * (1.0 + 0.05 * normal(rng))),
                label: o.label.clone(),
                feature: perturb(rng, &o.feature, 0.95),
                confidence: rng.random_range(0.5..1.0),
                object: None,
            });
        }
        Observation {
            fov_rad: TAU,
            keypoints,
        }
    }

    /// A query near a random node: `(observation, true yaw, nearest node)`, or `None` when
    /// nothing was seen.
    pub fn query(&self, rng: &mut ChaCha8Rng) -> Option<(Observation, f64, usize)> {
        let i = rng.random_range(0..self.nodes.len());
        let (r, a) = (0.5 * rng.random::<f64>().sqrt(), rng.random_range(-PI..PI));
        let (x, y) = (self.nodes[i].0 + r * a.cos(), self.nodes[i].1 + r * a.sin());
        let yaw = rng.random_range(-PI..PI);
        let obs = self.observe(rng, x, y, yaw);
        let nearest = (0..self.nodes.len())
            .min_by(|&p, &q| {
                let d = |k: usize| (self.nodes[k].0 - x).hypot(self.nodes[k].1 - y);
                d(p).total_cmp(&d(q))
            })
            .unwrap_or(i);
        (!obs.keypoints.is_empty()).then_some((obs, yaw, nearest))
    }
}
