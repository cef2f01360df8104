//! Synthetic workloads for the localisation benchmarks (`benches/localize.rs`, `opg bench`:
//! `localize.{nodes_10k_ms, nodes_100k_ms, bytes_per_node}`; targets in evaluation.md:
//! ≤ 2 ms / ≤ 20 ms per query, ≤ 8 KiB per node).
//!
//! **Exception to the crate's no-clock rule:** [`localize_figures`] reads `std::time::Instant`,
//! because it *is* the timing; nothing else in the crate does, and no library result depends on
//! it. The workloads themselves are deterministic (seeded ChaCha8).
//!
//! The synthetic scene: 40 categories with random unit features (dimension 32); each node sees
//! 8–16 objects of random categories at random bearings. A query is a node's snapshot seen from
//! a random heading with bearing noise σ = 1.5°, 10 % missed detections and features at
//! cosine ≈ 0.95. Content barely matters for timing (the scan is the same for any data); it
//! gives a sanity recall figure.

use crate::{Descriptor, DescriptorConfig, DescriptorIndex, IndexConfig, Projection};
use opg_core::observation::Keypoint;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::Serialize;
use std::f64::consts::PI;

/// Feature dimension of the synthetic scene.
pub const SYNTHETIC_FEATURE_DIM: usize = 32;
const CATEGORIES: usize = 40;

/// A synthetic scene: category features, and node snapshots drawn from a seed.
#[derive(Clone, Debug)]
pub struct SyntheticScene {
    seed: u64,
    categories: Vec<Vec<f32>>,
}

fn unit(v: &mut [f32]) {
    opg_core::feature::normalize(v);
}

fn noisy(rng: &mut ChaCha8Rng, f: &[f32], sigma: f64) -> Vec<f32> {
    // Per-component σ on a unit vector of dimension D: cosine ≈ 1 / sqrt(1 + D σ²).
    let mut v: Vec<f32> = f
        .iter()
        .map(|x| x + (sigma * rng.sample::<f64, _>(StandardNormal)) as f32)
        .collect();
    unit(&mut v);
    v
}

impl SyntheticScene {
    /// The scene of `seed`.
    pub fn new(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let categories = (0..CATEGORIES)
            .map(|_| {
                let mut v: Vec<f32> = (0..SYNTHETIC_FEATURE_DIM)
                    .map(|_| rng.sample::<f64, _>(StandardNormal) as f32)
                    .collect();
                unit(&mut v);
                v
            })
            .collect();
        Self { seed, categories }
    }

    /// The snapshot of node `node` (world bearings), the same on every call.
    pub fn snapshot(&self, node: usize) -> Vec<Keypoint> {
        let mut rng = ChaCha8Rng::seed_from_u64(
            self.seed ^ (node as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
        );
        let n = rng.random_range(8..=16usize);
        (0..n)
            .map(|_| {
                let c = rng.random_range(0..CATEGORIES);
                // Instance feature at cosine ≈ 0.87 to its category.
                let feature = noisy(&mut rng, &self.categories[c], 0.1);
                Keypoint {
                    bearing_rad: rng.random_range(-PI..PI),
                    range_m: Some(rng.random_range(0.5..6.0)),
                    label: format!("c{c}"),
                    feature,
                    confidence: 1.0,
                    object: None,
                }
            })
            .collect()
    }

    /// A live observation of node `node`'s snapshot (base bearings) from world yaw `yaw_rad`,
    /// with the standard noise; `rng` draws the noise.
    pub fn observe(&self, node: usize, yaw_rad: f64, rng: &mut ChaCha8Rng) -> Vec<Keypoint> {
        let mut seen: Vec<Keypoint> = Vec::new();
        for mut k in self.snapshot(node) {
            if rng.random_bool(0.1) {
                continue;
            }
            let noise = 1.5f64.to_radians() * rng.sample::<f64, _>(StandardNormal);
            k.bearing_rad = opg_core::geometry::wrap_angle(k.bearing_rad - yaw_rad + noise);
            k.feature = noisy(rng, &k.feature, 0.06);
            k.confidence = rng.random_range(0.6..1.0);
            seen.push(k);
        }
        if seen.is_empty() {
            seen = self.snapshot(node);
        }
        seen
    }
}

/// An index of `nodes` synthetic nodes (built in parallel; deterministic) and the projection.
pub fn synthetic_index(
    scene: &SyntheticScene,
    nodes: usize,
    cfg: &DescriptorConfig,
    index_cfg: IndexConfig,
) -> Result<(DescriptorIndex, Projection), crate::RetrieveError> {
    let projection = Projection::new(SYNTHETIC_FEATURE_DIM, cfg)?;
    let descriptors = (0..nodes)
        .into_par_iter()
        .map(|i| Descriptor::build(&scene.snapshot(i), cfg, &projection))
        .collect::<Result<Vec<_>, _>>()?;
    Ok((
        DescriptorIndex::from_descriptors(&descriptors, index_cfg)?,
        projection,
    ))
}

/// `queries` synthetic queries `(true node, true yaw, descriptor)` against `nodes` nodes.
pub fn synthetic_queries(
    scene: &SyntheticScene,
    nodes: usize,
    queries: usize,
    cfg: &DescriptorConfig,
    projection: &Projection,
    seed: u64,
) -> Result<Vec<(usize, f64, Descriptor)>, crate::RetrieveError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..queries)
        .map(|_| {
            let node = rng.random_range(0..nodes);
            let yaw = rng.random_range(-PI..PI);
            let d = Descriptor::build(&scene.observe(node, yaw, &mut rng), cfg, projection)?;
            Ok((node, yaw, d))
        })
        .collect()
}

/// The `localize` figures of `opg bench`.
#[derive(Clone, Debug, Serialize)]
pub struct LocalizeFigures {
    /// Median milliseconds per query (prefilter + exact search, top 5) over 10 000 nodes.
    pub nodes_10k_ms: f64,
    /// Median milliseconds per query over 100 000 nodes.
    pub nodes_100k_ms: f64,
    /// Bytes held per node (descriptor + prefilter vector).
    pub bytes_per_node: usize,
    /// Recall@1 of the synthetic queries over 100 000 nodes (a sanity figure, not E3).
    pub synthetic_r1_100k: f64,
    /// Median heading error (degrees) of the correct top-1 matches over 100 000 nodes.
    pub synthetic_heading_err_deg_100k: f64,
    /// rayon worker threads.
    pub threads: usize,
}

/// Times queries on synthetic indexes of 10 000 and 100 000 nodes with the default
/// configurations (see the module docs; reads the clock).
pub fn localize_figures(seed: u64) -> LocalizeFigures {
    let cfg = DescriptorConfig::default();
    let scene = SyntheticScene::new(seed);
    let time = |nodes: usize, queries: usize| -> (f64, usize, f64, f64) {
        let (index, projection) = synthetic_index(&scene, nodes, &cfg, IndexConfig::default())
            .expect("the default configuration is valid for the synthetic scene");
        let qs = synthetic_queries(&scene, nodes, queries, &cfg, &projection, seed ^ 1)
            .expect("synthetic queries are valid");
        // One warm-up query (page faults, caches), then each query timed alone; the median is
        // reported because the 2-core machines are shared and a mean takes every stall.
        let _ = index.query(&qs[0].2, 5);
        let mut times_ms = Vec::with_capacity(queries);
        let mut results = Vec::with_capacity(queries);
        for (_, _, q) in &qs {
            let t0 = std::time::Instant::now();
            let r = index.query(q, 5).expect("same shape");
            times_ms.push(t0.elapsed().as_secs_f64() * 1e3);
            results.push(r);
        }
        times_ms.sort_by(f64::total_cmp);
        let ms = times_ms[times_ms.len() / 2];
        let mut hits = 0usize;
        let mut errs = Vec::new();
        for ((node, yaw, _), r) in qs.iter().zip(&results) {
            if r.first().map(|m| m.node) == Some(*node) {
                hits += 1;
                let e = opg_core::geometry::wrap_angle(r[0].heading_rad - yaw).abs();
                errs.push(e.to_degrees());
            }
        }
        errs.sort_by(f64::total_cmp);
        let median = errs.get(errs.len() / 2).copied().unwrap_or(f64::NAN);
        (
            ms,
            index.bytes_per_node(),
            hits as f64 / queries as f64,
            median,
        )
    };
    let (nodes_10k_ms, _, _, _) = time(10_000, 200);
    let (nodes_100k_ms, bytes_per_node, r1, herr) = time(100_000, 50);
    LocalizeFigures {
        nodes_10k_ms,
        nodes_100k_ms,
        bytes_per_node,
        synthetic_r1_100k: r1,
        synthetic_heading_err_deg_100k: herr,
        threads: rayon::current_num_threads(),
    }
}
