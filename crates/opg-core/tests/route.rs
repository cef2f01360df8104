//! Routing: A* equals Dijkstra equals an all-pairs brute force on random graphs, routes are
//! walks over real edges, and routes between components are refused with an error that says so.

use opg_core::NavNodeId;
use opg_core::graph::example::synthetic_path_graph;
use opg_core::path_graph::{NavEdge, NavNode, NavNodeKind, PathGraph};
use opg_core::route::{Algorithm, Route, RouteError, Router};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random planar-ish graph: nodes in a 20 m square, edges between near pairs, lengths the
/// straight distance times a factor in `[min_stretch, 1.6)` (below 1 the Euclidean heuristic
/// would overestimate unless the router scales it down).
fn random_path_graph(seed: u64, n: usize, min_stretch: f64) -> PathGraph {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let nodes: Vec<NavNode> = (0..n)
        .map(|i| NavNode {
            id: NavNodeId(i as u32),
            kind: NavNodeKind::FreeSpace,
            position_xy_m: [rng.random_range(0.0..20.0), rng.random_range(0.0..20.0)],
            room: None,
            snapshot: Vec::new(),
        })
        .collect();
    let mut edges = Vec::new();
    for a in 0..n {
        for b in a + 1..n {
            let (pa, pb) = (nodes[a].position_xy_m, nodes[b].position_xy_m);
            let d = (pa[0] - pb[0]).hypot(pa[1] - pb[1]);
            if d < 6.0 && rng.random_bool(0.5) {
                edges.push(NavEdge {
                    a: NavNodeId(a as u32),
                    b: NavNodeId(b as u32),
                    length_m: d * rng.random_range(min_stretch..1.6),
                });
            }
        }
    }
    PathGraph {
        nodes,
        edges,
        object_goals: Vec::new(),
    }
}

/// All-pairs shortest lengths by Floyd–Warshall (`f64::INFINITY` where unreachable).
fn all_pairs(g: &PathGraph) -> Vec<Vec<f64>> {
    let n = g.nodes.len();
    let mut d = vec![vec![f64::INFINITY; n]; n];
    for (i, row) in d.iter_mut().enumerate() {
        row[i] = 0.0;
    }
    for e in &g.edges {
        let (a, b) = (e.a.index(), e.b.index());
        d[a][b] = d[a][b].min(e.length_m);
        d[b][a] = d[a][b];
    }
    for k in 0..n {
        for i in 0..n {
            for j in 0..n {
                let via = d[i][k] + d[k][j];
                if via < d[i][j] {
                    d[i][j] = via;
                }
            }
        }
    }
    d
}

/// The route is a walk from `from` to `to` over edges of `g` whose lengths add up.
fn check_walk(g: &PathGraph, r: &Route, from: usize, to: usize) {
    assert_eq!(r.nodes.first().map(|n| n.index()), Some(from));
    assert_eq!(r.nodes.last().map(|n| n.index()), Some(to));
    let mut sum = 0.0;
    for w in r.nodes.windows(2) {
        let (a, b) = (w[0].min(w[1]), w[0].max(w[1]));
        let e = g
            .edges
            .iter()
            .filter(|e| e.a == a && e.b == b)
            .map(|e| e.length_m)
            .fold(f64::INFINITY, f64::min);
        assert!(e.is_finite(), "{a}–{b} is not an edge");
        sum += e;
    }
    assert!(
        (sum - r.length_m).abs() <= 1e-9 * sum.max(1.0),
        "{sum} vs {}",
        r.length_m
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn astar_equals_dijkstra_equals_brute_force(
        seed in any::<u64>(),
        n in 1usize..40,
        min_stretch in prop_oneof![Just(1.0), Just(0.5)],
    ) {
        let g = random_path_graph(seed, n, min_stretch);
        let router = Router::new(&g).unwrap();
        let truth = all_pairs(&g);
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xA5A5);
        for _ in 0..12 {
            let (from, to) = (rng.random_range(0..n), rng.random_range(0..n));
            let (f, t) = (NavNodeId(from as u32), NavNodeId(to as u32));
            let a = router.route(f, t, Algorithm::AStar);
            let d = router.route(f, t, Algorithm::Dijkstra);
            if truth[from][to].is_finite() {
                let (a, d) = (a.unwrap(), d.unwrap());
                let tol = 1e-9 * truth[from][to].max(1.0);
                prop_assert!((a.length_m - truth[from][to]).abs() <= tol, "A* {} vs {}", a.length_m, truth[from][to]);
                prop_assert!((d.length_m - truth[from][to]).abs() <= tol, "Dijkstra {} vs {}", d.length_m, truth[from][to]);
                check_walk(&g, &a, from, to);
                check_walk(&g, &d, from, to);
            } else {
                for r in [a, d] {
                    let is_disconnected = matches!(r, Err(RouteError::Disconnected { .. }));
                    prop_assert!(is_disconnected, "{:?}", r);
                }
            }
        }
    }
}

#[test]
fn far_corners_of_a_large_lattice() {
    let side = 60;
    let g = synthetic_path_graph(side, 9);
    let router = Router::new(&g).unwrap();
    let to = NavNodeId((side * side - 1) as u32);
    let a = router.astar(NavNodeId(0), to).unwrap();
    let d = router.dijkstra(NavNodeId(0), to).unwrap();
    assert!((a.length_m - d.length_m).abs() < 1e-9);
    check_walk(&g, &a, 0, side * side - 1);
    // About the diagonal of a 59 m square, never shorter.
    let diagonal = 59.0 * std::f64::consts::SQRT_2;
    assert!(
        a.length_m > diagonal - 1.0 && a.length_m < diagonal * 1.1,
        "{}",
        a.length_m
    );
}

#[test]
fn disconnected_error_names_both_nodes_and_components() {
    let mut g = random_path_graph(1, 10, 1.0);
    // Two far clusters, no edge between them.
    g.edges.clear();
    for (a, b) in [(0, 1), (1, 2), (5, 6)] {
        g.edges.push(NavEdge {
            a: NavNodeId(a),
            b: NavNodeId(b),
            length_m: 1.0,
        });
    }
    let router = Router::new(&g).unwrap();
    // {0,1,2}, {3}, {4}, {5,6}, {7}, {8}, {9}.
    assert_eq!(router.components().count(), 7);
    let e = router.astar(NavNodeId(2), NavNodeId(6)).unwrap_err();
    assert_eq!(
        e.to_string(),
        "no route from nav node 2 to nav node 6: they are in different connected components (0 and 3 of 7); the graph is disconnected"
    );
    assert!(router.dijkstra(NavNodeId(0), NavNodeId(2)).is_ok());
}

#[test]
fn bad_edges_are_refused_when_the_router_is_built() {
    let mut g = random_path_graph(2, 5, 1.0);
    g.edges = vec![NavEdge {
        a: NavNodeId(1),
        b: NavNodeId(8),
        length_m: 1.0,
    }];
    let e = Router::new(&g).unwrap_err();
    assert!(e.to_string().contains("an end is not a node"), "{e}");
    g.edges[0].b = NavNodeId(2);
    g.edges[0].length_m = f64::NAN;
    let e = Router::new(&g).unwrap_err();
    assert!(e.to_string().contains("not finite"), "{e}");
    let empty = PathGraph {
        nodes: Vec::new(),
        edges: Vec::new(),
        object_goals: Vec::new(),
    };
    let r = Router::new(&empty).unwrap();
    assert_eq!(
        r.astar(NavNodeId(0), NavNodeId(0)),
        Err(RouteError::EmptyGraph)
    );
}
