//! E3 node retrieval (issue 6) on the fixture apartment: simulated, mapped and built as
//! `opg eval` does, then queried from perturbed node positions with standard noise.

use opg_eval::e3_retrieval::evaluate_retrieval;
use opg_eval::graphs::graph_of_run;
use opg_eval::run_scene;
use opg_sim::fixtures;

#[test]
fn retrieval_on_the_fixture_apartment() {
    let scene = fixtures::apartment().expect("fixture loads");
    let run = run_scene("fixture:apartment", &scene, 0).expect("simulated and mapped");
    let graph = graph_of_run(&run, 0).expect("graph builds");
    // A second scene whose graph has no node: no query, so null figures, left out of the means.
    let mut empty = graph.clone();
    empty.path.nodes.clear();
    empty.path.edges.clear();
    let mut empty_run = run.clone();
    empty_run.name = "fixture:no-nodes".into();
    let r =
        evaluate_retrieval(&[run.clone(), empty_run], &[graph.clone(), empty], 0).expect("E3 runs");
    let e = &r.per_scene["fixture:no-nodes"];
    assert_eq!(e.queries, 0);
    assert_eq!((e.r1, e.r3, e.r5), (None, None, None));
    assert_eq!(e.null_reasons["r1"], "the graph has no nodes");
    assert!(e.heading_error_deg_median.is_none() && e.descriptor_only.r1.is_none());
    assert_eq!((r.covers["r1"].scenes, r.covers["r1"].of), (1, 2));
    let json = serde_json::to_value(&r).unwrap();
    assert!(json["per_scene"]["fixture:no-nodes"]["r1"].is_null());
    assert_eq!(
        json["per_scene"]["fixture:no-nodes"]["null_reasons"]["r5"],
        "the graph has no nodes"
    );
    assert!(
        json["per_scene"]["fixture:apartment"]
            .get("null_reasons")
            .is_none()
    );
    let text = opg_eval::e3_retrieval::retrieval_text(&r);
    assert!(text.contains("the r1 mean covers 1 of 2 scenes"), "{text}");
    assert!(!text.contains("NaN"), "{text}");
    let s = &r.per_scene["fixture:apartment"];
    eprintln!("{s:?}");
    // The empty scene does not pull the mean: it is the fixture's.
    assert_eq!(r.r1, s.r1);
    assert_eq!(r.descriptor_only.r5, s.descriptor_only.r5);
    assert_eq!(r.queries, s.queries);
    let (r1, r3, r5) = (s.r1.unwrap(), s.r3.unwrap(), s.r5.unwrap());
    let d1 = s.descriptor_only.r1.unwrap();
    assert_eq!(s.queries, opg_eval::e3_retrieval::QUERIES_PER_SCENE);
    assert!(r1 <= r3 && r3 <= r5, "{s:?}");
    // Measured 0.885 / 0.985 with verification, 0.640 by descriptor alone (seed 0).
    assert!(r1 >= 0.8, "R@1 {r1}");
    assert!(r5 >= 0.95, "R@5 {r5}");
    assert!(d1 + 0.1 < r1, "verification should help: {d1} vs {r1}");
    // The structure channel indexes every node; the objects-alone figures are reported beside,
    // and the walls lift the descriptor's recall.
    assert_eq!(s.nodes_indexed, s.nodes, "{s:?}");
    assert!(s.nodes_indexed >= s.nodes_indexed_without_structure);
    let (w1, wd1) = (
        s.without_structure.r1.unwrap(),
        s.descriptor_only_without_structure.r1.unwrap(),
    );
    assert!(r1 + 0.02 >= w1, "with {r1} vs without {w1}");
    assert!(
        d1 > wd1,
        "descriptor with walls {d1} vs objects alone {wd1}"
    );
    assert_eq!(
        r.by_truth_objects
            .values()
            .map(|b| b.queries)
            .sum::<usize>(),
        r.queries
    );
    assert_eq!(r.structure_weight_sweep.len(), 3);
    // Structure verification (the scan aligned to the map) is reported beside, and does not
    // lose to the structure channel without it (fixture, seed 0: 0.945 with it).
    let ws1 = s.without_scan_match.r1.unwrap();
    assert!(
        r1 >= ws1,
        "with structure verification {r1} vs without {ws1}"
    );
    assert!(json["per_scene"]["fixture:apartment"]["without_scan_match"]["r5"].is_number());
    assert!(text.contains("without structure verification"), "{text}");
    // The heading of correct matches is within a few degrees.
    assert!(s.heading_error_deg_median.unwrap() < 3.0, "{s:?}");
    // More bearing noise costs the descriptor recall.
    let at = |sigma: f64| {
        r.sweep
            .iter()
            .find(|p| (p.bearing_sigma_deg - sigma).abs() < 1e-9)
            .expect("sweep point")
    };
    assert!(
        at(10.0).descriptor_only.r1.unwrap() < at(0.0).descriptor_only.r1.unwrap(),
        "{:?} vs {:?}",
        at(10.0),
        at(0.0)
    );
}
