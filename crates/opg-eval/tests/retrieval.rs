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
    let r = evaluate_retrieval(std::slice::from_ref(&run), std::slice::from_ref(&graph), 0)
        .expect("E3 runs");
    let s = &r.per_scene["fixture:apartment"];
    eprintln!("{s:?}");
    assert_eq!(s.queries, opg_eval::e3_retrieval::QUERIES_PER_SCENE);
    assert!(s.r1 <= s.r3 && s.r3 <= s.r5, "{s:?}");
    // Measured 0.885 / 0.985 with verification, 0.640 by descriptor alone (seed 0).
    assert!(s.r1 >= 0.8, "R@1 {}", s.r1);
    assert!(s.r5 >= 0.95, "R@5 {}", s.r5);
    assert!(
        s.descriptor_only.r1 + 0.1 < s.r1,
        "verification should help: {} vs {}",
        s.descriptor_only.r1,
        s.r1
    );
    // The heading of correct matches is within a few degrees.
    assert!(s.heading_error_deg_median < 3.0, "{s:?}");
    // More bearing noise costs the descriptor recall.
    let at = |sigma: f64| {
        r.sweep
            .iter()
            .find(|p| (p.bearing_sigma_deg - sigma).abs() < 1e-9)
            .expect("sweep point")
    };
    assert!(
        at(10.0).descriptor_only.r1 < at(0.0).descriptor_only.r1,
        "{:?} vs {:?}",
        at(10.0),
        at(0.0)
    );
}
