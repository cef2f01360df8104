//! Path-graph quality on the evaluation scenes (issue 5): one connected component, ≥ 95 % of
//! free cells in sight of a node within 3 m, mean graph / free-space path ratio ≤ 1.15.

use opg_core::path_graph::{NavNodeKind, PathGraphConfig, build_path_graph};
use opg_eval::path_graph_score::{evaluate_scene, scene_graph_of, score_path_graph};
use opg_eval::{default_scenes, run_scene};

#[test]
fn path_graph_meets_its_targets_on_every_evaluation_scene() {
    let scenes = default_scenes().unwrap();
    let mut failures = Vec::new();
    for (name, scene) in &scenes {
        let run = run_scene(name, scene, 0).unwrap();
        let cfg = PathGraphConfig::default();
        let (graph, s) = evaluate_scene(&run, &cfg, 0).unwrap();
        eprintln!(
            "{name}: nodes {} {:?} edges {} comp {} connected {:?} coverage {:?} ratio {:?} (max {:?}, {} pairs) goals {:?} snapshot {:?} samples {}",
            s.nodes,
            s.nodes_by_kind,
            s.edges,
            s.components,
            s.connected_fraction,
            s.coverage,
            s.path_ratio,
            s.path_ratio_max,
            s.pairs,
            s.objects_with_goal,
            s.mean_snapshot,
            s.build.free_space_samples,
        );
        // Every figure exists on these scenes (a null one would name its reason).
        assert!(s.null_reasons.is_empty(), "{name}: {:?}", s.null_reasons);
        let (connected, coverage, ratio) = (
            s.connected_fraction.unwrap(),
            s.coverage.unwrap(),
            s.path_ratio.unwrap(),
        );
        if connected < 1.0 || coverage < 0.95 || ratio > 1.15 {
            failures.push(format!("{name}: {s:?}"));
        }
        assert!(s.pairs >= 100, "{name}: too few pairs measured");
        // One doorway node per doorway of the scene graph.
        let sg = scene_graph_of(&run).unwrap();
        let doors = graph
            .nodes
            .iter()
            .filter(|n| n.kind == NavNodeKind::Doorway)
            .count();
        assert_eq!(s.build.doorways_unplaced, 0, "{name}");
        assert_eq!(doors, sg.doorways.len(), "{name}");
        // Nearly every fused object is seen from some node, so it has a goal.
        assert!(
            s.objects_with_goal.unwrap() >= 0.95,
            "{name}: {:?}",
            s.objects_with_goal
        );
        if name == "fixture:apartment" {
            // Same graph at one and two threads, on a real map.
            let at = |threads: usize| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap()
                    .install(|| build_path_graph(&sg, &run.map, &cfg).unwrap())
            };
            let one = at(1);
            assert_eq!(one, at(2), "{name}: graph differs between 1 and 2 threads");
            assert_eq!(one, graph);
            // Issue 18, item 4: the same graph without its edges has no path ratio (null, with
            // the reason), not 0.000, and a mean over it and the real graph leaves it out.
            let trav = opg_core::path_graph::build::traversability(&sg, &run.map, &cfg).unwrap();
            let mut bare = graph.clone();
            bare.edges.clear();
            let b = score_path_graph(&trav, &bare, &s.build, 0);
            assert_eq!((b.path_ratio, b.path_ratio_max, b.pairs), (None, None, 0));
            assert_eq!(b.null_reasons["path_ratio"], "the graph has no edges");
            assert!(b.connected_fraction.unwrap() < 0.1, "{b:?}");
            assert_eq!(b.coverage, s.coverage, "coverage needs no edges");
            let mean = opg_eval::figure::Covered::over([s.path_ratio, b.path_ratio]);
            assert_eq!((mean.mean, mean.scenes, mean.of), (s.path_ratio, 1, 2));
        }
    }
    assert!(
        failures.is_empty(),
        "targets missed:\n{}",
        failures.join("\n")
    );
}
