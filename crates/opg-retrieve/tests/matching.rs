//! Invariants of the matcher: the prefilter bounds the exact best-shift score, the prefiltered
//! query equals brute force whenever it keeps every node, results do not depend on the thread
//! count, and the best shift recovers a known heading.

use opg_core::observation::Keypoint;
use opg_retrieve::{Descriptor, DescriptorConfig, DescriptorIndex, IndexConfig, Projection};
use proptest::prelude::*;
use std::f64::consts::{PI, TAU};

const D: usize = 8;

fn keypoint(bearing_rad: f64, feature: Vec<f32>) -> Keypoint {
    Keypoint {
        bearing_rad,
        range_m: None,
        label: "thing".into(),
        feature,
        confidence: 1.0,
        object: None,
    }
}

fn arb_keypoints() -> impl Strategy<Value = Vec<Keypoint>> {
    prop::collection::vec(
        (
            -PI..PI,
            prop::collection::vec(-1.0f32..1.0, D),
            0.05f32..1.0,
        )
            .prop_map(|(b, f, c)| {
                let mut k = keypoint(b, f);
                k.confidence = c;
                k
            }),
        1..10,
    )
}

fn arb_config() -> impl Strategy<Value = (DescriptorConfig, usize)> {
    (
        prop::sample::select(vec![8usize, 12, 36]),
        1usize..=D,
        any::<bool>(),
        any::<u64>(),
    )
        .prop_flat_map(|(bins, dim, soft, seed)| {
            let cfg = DescriptorConfig {
                bins,
                dim,
                soft_binning: soft,
                projection_seed: seed,
                ..DescriptorConfig::default()
            };
            (Just(cfg), 1..=bins / 2 + 1)
        })
}

/// Descriptors of random keypoint sets; those that are degenerate (a feature that projects to
/// zero everywhere) are skipped.
fn build_all(cfg: &DescriptorConfig, sets: &[Vec<Keypoint>]) -> Vec<Descriptor> {
    let p = Projection::new(D, cfg).unwrap();
    sets.iter()
        .filter_map(|ks| Descriptor::build(ks, cfg, &p).ok())
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn prefilter_is_an_upper_bound_and_full_prefilter_is_exact(
        (cfg, freqs) in arb_config(),
        nodes in prop::collection::vec(arb_keypoints(), 1..40),
        query in arb_keypoints(),
        small_m in 1usize..8,
    ) {
        let ds = build_all(&cfg, &nodes);
        let q = build_all(&cfg, &[query]);
        prop_assume!(!ds.is_empty() && q.len() == 1);
        let q = &q[0];
        let full = IndexConfig { candidates: ds.len(), prefilter_frequencies: freqs };
        let index = DescriptorIndex::from_descriptors(&ds, full.clone()).unwrap();
        let bounds = index.prefilter_scores(q).unwrap();
        for (i, d) in ds.iter().enumerate() {
            let (exact, _) = q.best_shift_against(d).unwrap();
            prop_assert!(bounds[i] >= exact - 1e-5, "node {i}: bound {} < exact {exact}", bounds[i]);
        }
        let k = ds.len().min(5);
        let exact = index.query_exact(q, k).unwrap();
        prop_assert_eq!(&index.query(q, k).unwrap(), &exact);
        // Sorted by score, ties by node.
        for w in exact.windows(2) {
            prop_assert!(w[0].score > w[1].score || (w[0].score == w[1].score && w[0].node < w[1].node));
        }
        // An index grown by push is the same index.
        let mut pushed = DescriptorIndex::new(cfg.bins, cfg.dim, full).unwrap();
        for d in &ds {
            pushed.push(d).unwrap();
        }
        prop_assert_eq!(pushed.prefilter_scores(q).unwrap(), bounds);
        // Few candidates: the prefilter may lose the top-1, but what it returns is exact for
        // the nodes it returns.
        let small = DescriptorIndex::from_descriptors(
            &ds, IndexConfig { candidates: small_m, prefilter_frequencies: freqs }).unwrap();
        for m in small.query(q, 1).unwrap() {
            let e = exact.iter().chain(index.query_exact(q, ds.len()).unwrap().iter())
                .find(|x| x.node == m.node).copied().unwrap();
            prop_assert_eq!(m, e);
        }
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let scene = opg_retrieve::bench::SyntheticScene::new(3);
    let cfg = DescriptorConfig::default();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let (index, p) = opg_retrieve::bench::synthetic_index(
                    &scene,
                    5000,
                    &cfg,
                    IndexConfig::default(),
                )
                .unwrap();
                let qs =
                    opg_retrieve::bench::synthetic_queries(&scene, 5000, 10, &cfg, &p, 9).unwrap();
                qs.iter()
                    .map(|(_, _, q)| {
                        (
                            index.query(q, 10).unwrap(),
                            index.prefilter_scores(q).unwrap(),
                        )
                    })
                    .collect::<Vec<_>>()
            })
    };
    let one = run(1);
    assert_eq!(one, run(2));
    assert_eq!(one, run(3));
}

/// A node seen from a rotated base: the best shift gives the yaw within half a bin, and the
/// parabolic refinement does better than the integer shift on average.
#[test]
fn best_shift_recovers_a_known_yaw() {
    use rand::{RngExt, SeedableRng};
    let cfg = DescriptorConfig {
        dim: D,
        ..DescriptorConfig::default()
    };
    let bin = TAU / cfg.bins as f64;
    let p = Projection::new(D, &cfg).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let (mut sum_refined, mut sum_integer, mut trials) = (0.0, 0.0, 0);
    for _ in 0..200 {
        let world: Vec<(f64, Vec<f32>)> = (0..12)
            .map(|_| {
                let f: Vec<f32> = (0..D).map(|_| rng.random_range(-1.0f32..1.0)).collect();
                (rng.random_range(-PI..PI), f)
            })
            .collect();
        let yaw = rng.random_range(-PI..PI);
        let node: Vec<Keypoint> = world.iter().map(|(b, f)| keypoint(*b, f.clone())).collect();
        let base: Vec<Keypoint> = world
            .iter()
            .map(|(b, f)| keypoint(opg_core::geometry::wrap_angle(b - yaw), f.clone()))
            .collect();
        let n = Descriptor::build(&node, &cfg, &p).unwrap();
        let q = Descriptor::build(&base, &cfg, &p).unwrap();
        let (score, heading) = q.best_shift_against(&n).unwrap();
        let err = opg_core::geometry::wrap_angle(heading - yaw).abs();
        assert!(
            err <= bin / 2.0,
            "yaw {yaw}: heading {heading}, error {err} > half a bin"
        );
        // Half a bin off, a soft-binned spike meets two half-weight bins: cosine ≥ ~0.7.
        assert!(score > 0.65, "score {score}");
        let integer = (yaw / bin).round() * bin;
        sum_integer += opg_core::geometry::wrap_angle(integer - yaw).abs();
        sum_refined += err;
        trials += 1;
    }
    let (refined, integer) = (sum_refined / trials as f64, sum_integer / trials as f64);
    eprintln!(
        "mean heading error: refined {:.2}°, integer shift {:.2}° (bin {:.1}°)",
        refined.to_degrees(),
        integer.to_degrees(),
        bin.to_degrees()
    );
    assert!(
        refined < 0.6 * integer,
        "refined {refined} vs integer {integer}"
    );
}
