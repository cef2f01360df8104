//! Retrieval accuracy on a small realistic scene (see `common`): 50 nodes among 40 objects of 12
//! repeated categories, 300 noisy panoramic queries from ≤ 0.5 m off a node with a random
//! heading. Truth = nearest node.

mod common;

use common::{FEATURE_DIM, Scene};
use opg_retrieve::{DescriptorConfig, IndexConfig, Localizer};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

struct Figures {
    r1: f64,
    r3: f64,
    median_heading_err_deg: f64,
    agree_by_m: Vec<(usize, f64)>,
}

/// Twelve household categories of the bundled MiniLM table (real, correlated 384-d text
/// embeddings: harder than random vectors once projected to 16 dimensions).
fn minilm_categories() -> Vec<Vec<f32>> {
    let table = opg_core::query::bundled::minilm();
    [
        "chair",
        "armchair",
        "bed",
        "book",
        "bottle",
        "bowl",
        "cup",
        "mug",
        "desk",
        "dresser",
        "fridge",
        "house plant",
    ]
    .iter()
    .map(|p| table.get(p).unwrap().to_vec())
    .collect()
}

fn run(scene: &Scene, seed: u64, cfg: DescriptorConfig) -> Figures {
    let mut loc = Localizer::new(FEATURE_DIM, cfg, IndexConfig::default()).unwrap();
    for i in 0..scene.nodes.len() {
        assert_eq!(loc.add_node(&scene.snapshot(i)).unwrap(), i);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xabc);
    let (mut n, mut hit1, mut hit3) = (0usize, 0usize, 0usize);
    let mut errs = Vec::new();
    let ms = [1usize, 2, 4, 8, 16];
    let mut agree = vec![0usize; ms.len()];
    for _ in 0..300 {
        let Some((obs, yaw, truth)) = scene.query(&mut rng) else {
            continue;
        };
        n += 1;
        let top = loc.localize(&obs, 5).unwrap();
        if top[0].node == truth {
            hit1 += 1;
            let e = opg_core::geometry::wrap_angle(top[0].heading_rad - yaw).abs();
            errs.push(e.to_degrees());
        }
        if top.iter().take(3).any(|m| m.node == truth) {
            hit3 += 1;
        }
        let q = loc.describe(&obs.keypoints).unwrap();
        let exact = loc.index().query_exact(&q, 1).unwrap()[0].node;
        assert_eq!(top[0].node, exact, "M = 64 ≥ 50 nodes must be exact");
        let mut small = loc.clone();
        for (a, &m) in agree.iter_mut().zip(&ms) {
            small.index_mut().set_candidates(m).unwrap();
            if small.index().query(&q, 1).unwrap()[0].node == exact {
                *a += 1;
            }
        }
    }
    errs.sort_by(f64::total_cmp);
    Figures {
        r1: hit1 as f64 / n as f64,
        r3: hit3 as f64 / n as f64,
        median_heading_err_deg: errs[errs.len() / 2],
        agree_by_m: ms
            .iter()
            .zip(&agree)
            .map(|(&m, &a)| (m, a as f64 / n as f64))
            .collect(),
    }
}

#[test]
fn recall_and_heading_on_a_realistic_scene() {
    let minilm = minilm_categories();
    for (seed, features) in [
        (1u64, "random"),
        (2, "random"),
        (3, "random"),
        (4, "minilm"),
        (5, "minilm"),
    ] {
        let scene = if features == "random" {
            Scene::generate(seed, 40, 12, 50)
        } else {
            Scene::generate_with(seed, 40, &minilm, 50)
        };
        let f = run(&scene, seed, DescriptorConfig::default());
        eprintln!(
            "seed {seed} ({features} features): R@1 {:.3} R@3 {:.3} median heading error {:.2}°; prefilter top-1 \
             agreement by M {:?}",
            f.r1, f.r3, f.median_heading_err_deg, f.agree_by_m
        );
        assert!(f.r1 >= 0.8, "seed {seed}: R@1 {}", f.r1);
        assert!(f.r3 >= 0.95, "seed {seed}: R@3 {}", f.r3);
        // With M = 16 of 50 nodes the prefilter must not lose the exact top-1 (measured: it
        // never did; with M = 1 it keeps it in ~94 % of queries).
        assert!(f.agree_by_m[4].1 >= 0.99, "seed {seed}: {:?}", f.agree_by_m);
        assert!(
            f.median_heading_err_deg < 5.0,
            "seed {seed}: median heading error {}°",
            f.median_heading_err_deg
        );
    }
}
