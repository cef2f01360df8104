//! E1 object query (issue 8) on the fixture apartment: simulated, mapped and built as `opg eval`
//! does, then asked ground-truth queries of the three types.

use opg_eval::e1_query::{QUERIES_PER_TYPE, evaluate_query};
use opg_eval::graphs::graph_of_run;
use opg_eval::run_scene;
use opg_sim::fixtures;

#[test]
fn query_success_on_the_fixture_apartment() {
    let scene = fixtures::apartment().expect("fixture loads");
    let run = run_scene("fixture:apartment", &scene, 0).expect("simulated and mapped");
    let graph = graph_of_run(&run, 0).expect("graph builds");
    let a = evaluate_query(std::slice::from_ref(&run), std::slice::from_ref(&graph), 0)
        .expect("E1 runs");
    let b = evaluate_query(std::slice::from_ref(&run), std::slice::from_ref(&graph), 0)
        .expect("E1 runs");
    let s = &a.per_scene["fixture:apartment"];
    eprintln!("{s:?}");
    // Every type has its queries (the fixture has unique categories, relations and rooms).
    assert!(
        s.queries_by_type.iter().all(|&n| n >= QUERIES_PER_TYPE),
        "{s:?}"
    );
    assert_eq!(a.queries, s.queries_by_type.iter().sum::<usize>());
    // Measured 0.968 / 0.967 / 0.933 (seed 0).
    assert!(
        s.object >= 0.85 && s.relation >= 0.85 && s.room_relation >= 0.85,
        "{s:?}"
    );
    assert!((s.avg - (s.object + s.relation + s.room_relation) / 3.0).abs() < 1e-12);
    // Failures are listed with what came first, and the run is deterministic.
    assert!(
        s.failures.iter().all(|f| f.contains('→')),
        "{:?}",
        s.failures
    );
    assert_eq!(s.failures, b.per_scene["fixture:apartment"].failures);
    assert_eq!(a.avg, b.avg);
    // The paper's object-only protocol (issue 18, item 3): one query per truth object, so the
    // fixture's repeated categories are asked once per instance and only the intended one
    // counts. Measured instance 0.629, category 0.887, 62 queries, 30 of a repeated category.
    let p = &a.paper_object_only.per_scene["fixture:apartment"];
    assert_eq!(p.queries, scene.objects.len());
    assert!(p.repeated_category >= 10, "{p:?}");
    let (instance, category) = (p.instance_success.unwrap(), p.category_success.unwrap());
    assert!(instance <= category, "{p:?}");
    // Repeated categories cannot all be answered with the intended instance: lower than
    // today's object-only SR, which asks only for unique categories.
    assert!(instance < s.object - 0.1, "{p:?} vs {}", s.object);
    assert!(category >= 0.7, "{p:?}");
    assert_eq!(
        a.paper_object_only.unmapped_targets, p.unmapped_targets,
        "one scene"
    );
    assert_eq!(a.paper_object_only.per_scene, b.paper_object_only.per_scene);
}
