//! The object scene graph against ground truth (issue 4 targets) and the bundled room priors.

use opg_core::scene_graph::labels::BUNDLED_ROOM_PRIORS;
use opg_eval::{EvalOptions, run};
use opg_sim::world::generate::{GenerateConfig, generate_apartment};
use std::path::Path;

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

#[test]
fn committed_room_priors_are_up_to_date() {
    let derived = opg_eval::scene_graph_score::derive_room_priors().unwrap();
    assert!(
        derived.to_json() == BUNDLED_ROOM_PRIORS,
        "crates/opg-core/data/room-priors.json is stale: run `cargo run --example derive_room_priors -p opg-eval`"
    );
    // No evaluation scene went into it.
    assert!(!derived.source.contains("procthor"), "{}", derived.source);
    assert!(!derived.source.contains("101-"), "{}", derived.source);
    assert!(
        opg_eval::scene_graph_score::PRIOR_REALISTIC_SEEDS.start() > &8,
        "the realistic evaluation seeds 1-8 are held apart"
    );
}

/// The fixture apartment and one generated apartment through `opg eval --only scene_graph`'s
/// library path (all 7 default scenes take too long in the test profile; `opg eval` reports
/// them).
#[test]
fn eval_scene_graph_meets_the_targets_on_the_fixture_and_a_generated_apartment() {
    let dir = tempfile::tempdir().unwrap();
    let generated = dir.path().join("seed101.scene.json");
    generate_apartment(101, &GenerateConfig::default())
        .unwrap()
        .save(&generated)
        .unwrap();
    let report = run(&EvalOptions {
        only: vec!["scene_graph".into()],
        scenes: vec![
            root().join("crates/opg-sim/data/apartment.scene.json"),
            generated,
        ],
        out: None,
        seed: 0,
        ..EvalOptions::default()
    })
    .unwrap();
    assert_eq!(report.ran, ["scene_graph"]);
    assert!(report.mapping.is_none());
    let g = report.scene_graph.as_ref().expect("scene_graph ran");
    assert_eq!(g.per_scene.len(), 2);
    // Every pooled figure exists here (a null one would come with its reason).
    assert!(g.null_reasons.is_empty(), "{:?}", g.null_reasons);
    let at_least = |name: &str, v: Option<f64>, min: f64| {
        assert!(v.is_some_and(|x| x >= min), "{name} {v:?} (needs ≥ {min})");
    };
    at_least("room precision", g.room_precision, 0.85);
    at_least("room recall", g.room_recall, 0.85);
    at_least("doorway recall", g.doorway_recall, 0.90);
    at_least("supporter accuracy", g.supporter_accuracy, 0.90);
    assert!(g.counts.support_pairs >= 30, "{:?}", g.counts);
    for (name, s) in &g.per_scene {
        assert!(s.counts.rooms_truth >= 5, "{name}: {:?}", s.counts);
        assert!(
            s.odom_fit_rms_m < 0.5,
            "{name}: drift fit {}",
            s.odom_fit_rms_m
        );
    }
    let text = report.to_text();
    assert!(
        text.contains("Scene graph") && text.contains("pooled"),
        "{text}"
    );
}
