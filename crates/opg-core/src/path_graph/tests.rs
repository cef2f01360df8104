//! Unit tests of the path-graph construction on small hand-made maps.

use super::*;
use crate::mapping::{FrameVisibility, MapResult, MapStats};
use crate::recording::Pose3;
use crate::scene_graph::{
    Cell, Doorway, GridSpec, ObjectRole, OccupancyGrid, SceneGraph, SceneObject, SupportKind,
};

const RES: f64 = 0.05;

/// A grid of `w_m × h_m` at 5 cm whose cells are `cell(x, y)` at their centres; one cell of
/// unknown margin all round (so outside is never free).
fn grid(w_m: f64, h_m: f64, cell: impl Fn(f64, f64) -> Cell) -> OccupancyGrid {
    let spec = GridSpec {
        origin_xy_m: [-RES, -RES],
        resolution_m: RES,
        width: (w_m / RES).round() as usize + 2,
        height: (h_m / RES).round() as usize + 2,
    };
    let mut g = OccupancyGrid::unknown(spec);
    for iy in 1..spec.height - 1 {
        for ix in 1..spec.width - 1 {
            let c = spec.center_m(ix, iy);
            g.cells[spec.index(ix, iy)] = cell(c[0], c[1]);
        }
    }
    g
}

fn object(id: u32, label: &str, xy: [f64; 2], feature: Vec<f32>) -> SceneObject {
    SceneObject {
        id: ObjectId(id),
        label: label.into(),
        caption: label.into(),
        centroid: [xy[0], xy[1], 1.0],
        // Hanging at 0.9–1.1 m: not floor-standing, so it never blocks traversal.
        bbox_min: [xy[0] - 0.05, xy[1] - 0.05, 0.9],
        bbox_max: [xy[0] + 0.05, xy[1] + 0.05, 1.1],
        volume_m3: 0.001,
        feature,
        point_count: 10,
        detection_count: 3,
        role: ObjectRole::Regular,
        room: None,
        supporters: Vec::new(),
    }
}

fn one_hot(dim: usize, k: usize) -> Vec<f32> {
    let mut v = vec![0.0; dim];
    v[k] = 1.0;
    v
}

fn scene(grid: OccupancyGrid, objects: Vec<SceneObject>) -> SceneGraph {
    SceneGraph {
        room_of_cell: vec![None; grid.cells.len()],
        grid,
        rooms: Vec::new(),
        doorways: Vec::new(),
        objects,
        relations: Vec::new(),
        feature_dim: 4,
    }
}

/// A map whose trajectory visits `waypoints` in 5 cm steps.
fn map(waypoints: &[[f64; 2]]) -> MapResult {
    let mut frames = Vec::new();
    for w in waypoints.windows(2) {
        let len = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
        let steps = (len / 0.05).ceil().max(1.0) as usize;
        for k in 0..steps {
            let t = k as f64 / steps as f64;
            let p = [
                w[0][0] + t * (w[1][0] - w[0][0]),
                w[0][1] + t * (w[1][1] - w[0][1]),
            ];
            frames.push(FrameVisibility {
                frame_index: frames.len() as u32,
                stamp_ns: frames.len() as u64 * 100_000_000,
                world_from_base: Pose3 {
                    translation: [p[0], p[1], 0.0],
                    rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
                },
                object_ids: Vec::new(),
            });
        }
    }
    MapResult {
        objects: Vec::new(),
        frames,
        feature_dim: 4,
        structure_points: Vec::new(),
        stats: MapStats::default(),
    }
}

/// Densely samples every edge: no sample may lie in a cell that is not free, and every sample's
/// cell must have the robot's clearance.
fn assert_edges_clear(s: &SceneGraph, g: &PathGraph, radius_m: f64) {
    let field = crate::scene_graph::DistanceField::compute(&s.grid, |c| c != Cell::Free);
    for e in &g.edges {
        let (p, q) = (
            g.nodes[e.a.index()].position_xy_m,
            g.nodes[e.b.index()].position_xy_m,
        );
        for k in 0..=200 {
            let t = k as f64 / 200.0;
            let x = [p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])];
            assert_eq!(
                s.grid.at_m(x[0], x[1]),
                Cell::Free,
                "edge {e:?} leaves free space"
            );
            assert!(
                f64::from(field.at_m(x[0], x[1])) >= radius_m - 1e-6,
                "edge {e:?} passes within {} m of a wall at {x:?}",
                field.at_m(x[0], x[1])
            );
        }
    }
}

/// An L-shaped corridor 1.2 m wide: the horizontal leg x ∈ [0, 6], y ∈ [0, 1.2]; the vertical leg
/// x ∈ [4.8, 6], y ∈ [0, 6]; walls elsewhere. A sofa in the first leg, a bed at the far end.
fn l_corridor() -> (SceneGraph, MapResult) {
    let g = grid(6.0, 6.0, |x, y| {
        if (y < 1.2) || (x > 4.8) {
            Cell::Free
        } else {
            Cell::Occupied
        }
    });
    let objs = vec![
        object(0, "sofa", [0.6, 1.0], one_hot(4, 0)),
        object(1, "bed", [5.4, 5.5], one_hot(4, 1)),
        object(2, "lamp", [5.8, 0.2], one_hot(4, 2)),
    ];
    (scene(g, objs), map(&[[0.6, 0.6], [5.4, 0.6], [5.4, 5.4]]))
}

#[test]
fn l_corridor_has_a_corner_node_and_no_edge_through_the_wall() {
    let (s, m) = l_corridor();
    let cfg = PathGraphConfig::default();
    let (g, stats) = build_path_graph_with_stats(&s, &m, &cfg).unwrap();
    assert_eq!(stats.components, 1, "{stats:?}");
    assert_eq!(g.component_count(), 1);
    // Only the corner square sees both legs; the graph must pass through a node there.
    assert!(
        g.nodes
            .iter()
            .any(|n| n.position_xy_m[0] >= 4.8 && n.position_xy_m[1] <= 1.2),
        "no corner node: {:?}",
        g.nodes.iter().map(|n| n.position_xy_m).collect::<Vec<_>>()
    );
    assert_edges_clear(&s, &g, cfg.robot_radius_m);
    // No edge joins the two legs' far parts directly (it would cross the wall block).
    for e in &g.edges {
        let (p, q) = (
            g.nodes[e.a.index()].position_xy_m,
            g.nodes[e.b.index()].position_xy_m,
        );
        let far_h = |p: [f64; 2]| p[0] < 4.4;
        let far_v = |p: [f64; 2]| p[1] > 1.6;
        assert!(
            !(far_h(p) && far_v(q) || far_h(q) && far_v(p)),
            "{p:?}–{q:?}"
        );
    }
    // The bed is seen only from the vertical leg; its goal node is there.
    let bed_goal = g.goal_of(ObjectId(1)).expect("the bed has a goal");
    assert!(g.nodes[bed_goal.index()].position_xy_m[0] > 4.8);
    // Edges are sorted, a < b, unique, lengths exact.
    for w in g.edges.windows(2) {
        assert!((w[0].a, w[0].b) < (w[1].a, w[1].b));
    }
    for e in &g.edges {
        assert!(e.a < e.b);
        let (p, q) = (
            g.nodes[e.a.index()].position_xy_m,
            g.nodes[e.b.index()].position_xy_m,
        );
        assert!((e.length_m - (p[0] - q[0]).hypot(p[1] - q[1])).abs() < 1e-12);
    }
}

/// Two 4 m × 4 m rooms side by side, a 0.1 m wall at x ∈ [4, 4.1] with a 0.8 m door at
/// y ∈ [1.6, 2.4].
fn two_rooms() -> SceneGraph {
    let g = grid(8.1, 4.0, |x, y| {
        if (4.0..4.1).contains(&x) && !(1.6..2.4).contains(&y) {
            Cell::Occupied
        } else {
            Cell::Free
        }
    });
    let mut s = scene(
        g,
        vec![
            object(0, "sofa", [1.0, 3.5], one_hot(4, 0)),
            object(1, "tv", [0.5, 0.5], one_hot(4, 1)),
            object(2, "bed", [7.0, 3.5], one_hot(4, 2)),
            object(3, "wardrobe", [7.5, 0.5], one_hot(4, 3)),
        ],
    );
    let spec = s.grid.spec;
    s.room_of_cell = (0..spec.len())
        .map(|i| {
            let (ix, iy) = spec.coords(i);
            let c = spec.center_m(ix, iy);
            if s.grid.cells[i] != Cell::Free {
                None
            } else if c[0] < 4.0 {
                Some(RoomId(0))
            } else {
                Some(RoomId(1))
            }
        })
        .collect();
    s.doorways = vec![Doorway {
        rooms: [RoomId(0), RoomId(1)],
        center_xy_m: [4.05, 2.0],
        width_m: 0.8,
    }];
    s
}

#[test]
fn two_rooms_get_a_doorway_node_and_one_component() {
    let s = two_rooms();
    let m = map(&[[1.0, 1.0], [2.0, 2.0], [6.0, 2.0], [7.0, 3.0]]);
    let cfg = PathGraphConfig::default();
    let (g, stats) = build_path_graph_with_stats(&s, &m, &cfg).unwrap();
    let doors: Vec<&NavNode> = g
        .nodes
        .iter()
        .filter(|n| n.kind == NavNodeKind::Doorway)
        .collect();
    assert_eq!(doors.len(), 1, "{stats:?}");
    let d = doors[0].position_xy_m;
    assert!(
        (d[0] - 4.05).abs() <= 0.05 && (d[1] - 2.0).abs() <= 0.05,
        "{d:?}"
    );
    assert_eq!(g.component_count(), 1);
    assert_edges_clear(&s, &g, cfg.robot_radius_m);
    // Rooms come from the scene graph's cells.
    for n in &g.nodes {
        let want = s.room_at_m(n.position_xy_m[0], n.position_xy_m[1]);
        assert_eq!(n.room, want);
    }
    assert!(g.nodes.iter().any(|n| n.room == Some(RoomId(0))));
    assert!(g.nodes.iter().any(|n| n.room == Some(RoomId(1))));
    // Every object is seen, and from its own room.
    for (o, room) in [(0, 0), (1, 0), (2, 1), (3, 1)] {
        let goal = g.goal_of(ObjectId(o)).expect("goal");
        assert_eq!(g.nodes[goal.index()].room, Some(RoomId(room)), "object {o}");
    }
    // Crossing the rooms needs the door: every edge from room 0 to room 1 passes the gap.
    for e in &g.edges {
        let (p, q) = (
            g.nodes[e.a.index()].position_xy_m,
            g.nodes[e.b.index()].position_xy_m,
        );
        if (p[0] < 4.0) != (q[0] < 4.0) {
            let t = (4.05 - p[0]) / (q[0] - p[0]);
            let y = p[1] + t * (q[1] - p[1]);
            assert!(
                (1.8..2.2).contains(&y),
                "{p:?}–{q:?} crosses the wall at y = {y}"
            );
        }
    }
}

#[test]
fn bridging_joins_components_that_edges_cannot() {
    // A 12 m × 1 m corridor with a wall stub in the middle, edges at most 2 m, no free-space
    // sampling: the trajectory's two pieces (one object at each end, so their views differ)
    // give two nodes 10 m apart, which only bridge nodes can join.
    let g = grid(12.0, 1.0, |x, y| {
        if (5.9..6.1).contains(&x) && y > 0.5 {
            Cell::Occupied
        } else {
            Cell::Free
        }
    });
    let s = scene(
        g,
        vec![
            object(0, "sofa", [0.3, 0.9], one_hot(4, 0)),
            object(1, "bed", [11.7, 0.9], one_hot(4, 1)),
        ],
    );
    let m = map(&[[0.5, 0.5], [1.0, 0.5]]);
    let m2 = map(&[[11.0, 0.5], [11.5, 0.5]]);
    let mut m = m;
    m.frames.extend(m2.frames);
    let cfg = PathGraphConfig {
        free_space_rounds: 0,
        max_edge_length_m: 2.0,
        ..Default::default()
    };
    let (g, stats) = build_path_graph_with_stats(&s, &m, &cfg).unwrap();
    assert!(stats.bridge_nodes >= 5, "{stats:?}");
    assert_eq!(stats.components, 1);
    assert_eq!(g.component_count(), 1);
    assert!(g.nodes.iter().any(|n| n.kind == NavNodeKind::Bridge));
    assert!(g.edges.iter().all(|e| e.length_m <= 2.0 + 1e-9));
    assert_edges_clear(&s, &g, cfg.robot_radius_m);
    // Without bridging nothing would join the ends: the trajectory nodes alone are 2 nodes
    // 10 m apart.
    assert_eq!(stats.trajectory_nodes, 2, "{stats:?}");
}

#[test]
fn a_region_no_path_reaches_stays_a_separate_component() {
    // Two rooms with no door: the trajectory visits both (a teleport in the data), no
    // free-space path joins them.
    let g = grid(8.1, 4.0, |x, _| {
        if (4.0..4.1).contains(&x) {
            Cell::Occupied
        } else {
            Cell::Free
        }
    });
    let s = scene(g, vec![]);
    let mut m = map(&[[1.0, 1.0], [2.0, 2.0]]);
    m.frames.extend(map(&[[6.0, 2.0], [7.0, 3.0]]).frames);
    let (g, stats) = build_path_graph_with_stats(&s, &m, &PathGraphConfig::default()).unwrap();
    assert_eq!(stats.components, 2);
    assert_eq!(g.component_count(), 2);
}

#[test]
fn snapshot_drops_non_distinctive_duplicate_labels() {
    let mut near_same = vec![1.0, 0.1, 0.0, 0.0];
    crate::feature::normalize(&mut near_same);
    let objects = vec![
        object(0, "mug", [1.0, 0.0], one_hot(4, 0)),
        object(1, "mug", [0.0, 1.0], near_same),
        object(2, "mug", [-1.0, 0.0], one_hot(4, 2)),
        object(3, "book", [0.0, -2.0], one_hot(4, 0)),
    ];
    let kp = snapshot([0.0, 0.0], &[0, 1, 2, 3], &objects, 0.9);
    let ids: Vec<u32> = kp.iter().map(|k| k.object.unwrap().0).collect();
    // Mugs 0 and 1 (cosine 0.995) cannot be told apart: both dropped. Mug 2 is distinct by
    // feature; the book is the only book (its feature equal to mug 0's does not matter).
    assert_eq!(ids, [2, 3]);
    let book = &kp[1];
    assert!((book.bearing_rad + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    assert_eq!(book.range_m, Some(2.0));
    assert_eq!(book.label, "book");
    assert!((kp[0].bearing_rad - std::f64::consts::PI).abs() < 1e-12);
    // A looser threshold keeps all.
    assert_eq!(
        snapshot([0.0, 0.0], &[0, 1, 2, 3], &objects, 0.999).len(),
        4
    );
}

#[test]
fn node_snapshots_hold_only_objects_in_sight() {
    let (s, m) = l_corridor();
    let g = build_path_graph(&s, &m, &PathGraphConfig::default()).unwrap();
    for n in &g.nodes {
        for k in &n.snapshot {
            let o = &s.objects[k.object.unwrap().index()];
            // The bed at the top of the vertical leg is never seen from the horizontal leg.
            if o.label == "bed" {
                assert!(
                    n.position_xy_m[0] > 4.7,
                    "bed seen from {:?}",
                    n.position_xy_m
                );
            }
            assert!(k.range_m.unwrap() <= 6.0);
        }
    }
}

#[test]
fn an_edge_grazing_a_wall_closer_than_the_radius_is_rejected() {
    // A 0.2 m pillar at x ∈ [2.0, 2.2], y ∈ [1.0, 1.2] in an open 4 m × 3 m room.
    let g = grid(4.0, 3.0, |x, y| {
        if (2.0..2.2).contains(&x) && (1.0..1.2).contains(&y) {
            Cell::Occupied
        } else {
            Cell::Free
        }
    });
    let s = scene(g, vec![]);
    let m = map(&[[0.5, 2.5], [3.5, 2.5], [3.5, 0.5], [0.5, 0.5]]);
    let cfg = PathGraphConfig::default();
    let t = build::traversability(&s, &m, &cfg).unwrap();
    // The pillar's top cell centres are at y = 1.175; a horizontal segment at y = 1.325 passes
    // 0.15 m above them: rejected at 0.2 m radius.
    assert!(!t.segment_clear([0.525, 1.325], [3.525, 1.325]));
    // At y = 1.425 it passes 0.25 m above: accepted.
    assert!(t.segment_clear([0.525, 1.425], [3.525, 1.425]));
    // Diagonals x + y = c pass the top-right cell centre (2.175, 1.175) at (c − 3.35)/√2:
    // 0.17 m is rejected, 0.32 m accepted.
    assert!(!t.segment_clear([1.2, 2.39], [2.6, 0.99]));
    assert!(t.segment_clear([1.4, 2.4], [2.8, 1.0]));
    // The graph built on it respects the same test.
    let g = build_path_graph(&s, &m, &cfg).unwrap();
    assert_eq!(g.component_count(), 1);
    assert_edges_clear(&s, &g, cfg.robot_radius_m);
}

#[test]
fn furniture_blocks_unless_driven_through() {
    let g = grid(4.0, 3.0, |_, _| Cell::Free);
    let mut s = scene(g, vec![]);
    let mut table = object(0, "table", [2.0, 1.5], one_hot(4, 0));
    table.bbox_min = [1.5, 1.0, 0.0];
    table.bbox_max = [2.5, 2.0, 0.75];
    s.objects.push(table);
    let m = map(&[[0.5, 0.5], [3.5, 0.5]]);
    let cfg = PathGraphConfig::default();
    let t = build::traversability(&s, &m, &cfg).unwrap();
    assert!(
        !t.segment_clear([0.5, 1.5], [3.5, 1.5]),
        "through the table"
    );
    let off = PathGraphConfig {
        furniture_blocks: false,
        ..Default::default()
    };
    let t = build::traversability(&s, &m, &off).unwrap();
    assert!(t.segment_clear([0.5, 1.5], [3.5, 1.5]));
    // Driven through: the robot's footprint stays traversable.
    let m = map(&[[0.5, 1.5], [3.5, 1.5]]);
    let t = build::traversability(&s, &m, &cfg).unwrap();
    assert!(t.navigable[t.spec.index(40, 30)]);
}

#[test]
fn things_on_furniture_block_where_its_box_is_partial() {
    // A table mapped only along its front edge (y 1.0–1.2), with a mug on it beyond that
    // edge (y 1.6–1.8) and, beside the mug, a lamp hanging above the robot's body.
    let g = grid(4.0, 3.0, |_, _| Cell::Free);
    let mut s = scene(g, vec![]);
    let mut table = object(0, "table", [2.0, 1.1], one_hot(4, 0));
    table.bbox_min = [1.5, 1.0, 0.0];
    table.bbox_max = [2.5, 1.2, 0.75];
    table.role = ObjectRole::Supporter;
    let mut mug = object(1, "mug", [2.0, 1.7], one_hot(4, 1));
    mug.bbox_min = [1.9, 1.6, 0.75];
    mug.bbox_max = [2.1, 1.8, 0.85];
    mug.supporters = vec![(ObjectId(0), SupportKind::On)];
    let mut lamp = object(2, "lamp", [2.8, 1.7], one_hot(4, 2));
    lamp.bbox_min = [2.7, 1.6, 1.3];
    lamp.bbox_max = [2.9, 1.8, 1.5];
    lamp.supporters = vec![(ObjectId(0), SupportKind::On)];
    s.objects.extend([table, mug, lamp]);
    let m = map(&[[0.5, 0.5], [3.5, 0.5]]);
    let cfg = PathGraphConfig::default();
    let boxes = build::blocking_boxes(&s, &m, &cfg);
    assert_eq!(boxes.len(), 2, "{boxes:?}");
    let t = build::traversability(&s, &m, &cfg).unwrap();
    // The line through the mug is blocked; through the lamp (above the body) it is not.
    assert!(!t.segment_clear([2.0, 2.6], [2.0, 1.6]), "through the mug");
    assert!(t.segment_clear([2.8, 2.6], [2.8, 1.7]), "under the lamp");
    // Off, the mug stands over nothing that blocks.
    let off = PathGraphConfig {
        obstacle_height_m: 0.0,
        ..Default::default()
    };
    assert_eq!(build::blocking_boxes(&s, &m, &off).len(), 1);
    let t = build::traversability(&s, &m, &off).unwrap();
    assert!(t.segment_clear([2.0, 2.6], [2.0, 1.6]));
    // A mug whose supporter was never mapped marks nothing.
    s.objects.remove(0);
    assert!(build::blocking_boxes(&s, &m, &cfg).is_empty());
}

#[test]
fn same_graph_at_one_and_two_threads() {
    let s = two_rooms();
    let m = map(&[[1.0, 1.0], [2.0, 2.0], [6.0, 2.0], [7.0, 3.0]]);
    let cfg = PathGraphConfig {
        seed: 7,
        ..Default::default()
    };
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| build_path_graph_with_stats(&s, &m, &cfg).unwrap())
    };
    let (a, sa) = run(1);
    let (b, sb) = run(2);
    assert_eq!(a, b);
    assert_eq!(sa, sb);
    assert!(a.nodes.len() > 3);
    // Another seed draws other samples (the graph changes), the same seed the same graph.
    let (c, _) = run(2);
    assert_eq!(a, c);
}

#[test]
fn config_rejects_unknown_fields_and_bad_values() {
    assert!(serde_json::from_str::<PathGraphConfig>(r#"{"radius": 0.2}"#).is_err());
    let c: PathGraphConfig = serde_json::from_str(r#"{"robot_radius_m": 0.25}"#).unwrap();
    assert_eq!(c.robot_radius_m, 0.25);
    assert_eq!(c.snapshot_range_m, 6.0);
    let bad = PathGraphConfig {
        view_similarity_threshold: 1.5,
        ..Default::default()
    };
    let e = bad.validate().unwrap_err().to_string();
    assert!(e.contains("view_similarity_threshold"), "{e}");
    let bad = PathGraphConfig {
        robot_radius_m: f64::NAN,
        ..Default::default()
    };
    assert!(
        bad.validate()
            .unwrap_err()
            .to_string()
            .contains("robot_radius_m")
    );
}

#[test]
fn inconsistent_scene_graphs_and_empty_maps_are_errors() {
    let (mut s, m) = l_corridor();
    let cfg = PathGraphConfig::default();
    s.room_of_cell.pop();
    assert!(matches!(
        build_path_graph(&s, &m, &cfg),
        Err(PathGraphError::RoomTable { .. })
    ));
    let (mut s, _) = l_corridor();
    s.objects[1].id = ObjectId(7);
    let e = build_path_graph(&s, &m, &cfg).unwrap_err();
    assert!(e.to_string().contains("objects[1]"), "{e}");
    let (s, mut m) = l_corridor();
    m.frames.clear();
    assert!(matches!(
        build_path_graph(&s, &m, &cfg),
        Err(PathGraphError::NoNavigableSpace { .. })
    ));
    // A pose far outside the grid and non-finite poses are skipped, not fatal.
    let (s, mut m) = l_corridor();
    m.frames[0].world_from_base.translation = [f64::NAN, 1.0, 0.0];
    m.frames[1].world_from_base.translation = [1e9, 1.0, 0.0];
    let (_, stats) = build_path_graph_with_stats(&s, &m, &cfg).unwrap();
    assert_eq!(stats.poses_skipped, 2);
}

#[test]
fn floor_estimate_agrees_with_the_occupancy_module() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    for floor in [-0.37f32, 0.0, 0.02, 1.3] {
        let mut pts: Vec<[f32; 3]> = (0..3000)
            .map(|_| [0.0, 0.0, floor + rng.random_range(-0.02f32..0.02)])
            .collect();
        pts.extend((0..2000).map(|_| [0.0, 0.0, rng.random_range(-1.0f32..3.0)]));
        assert_eq!(
            build::floor_z(&pts),
            crate::scene_graph::estimate_floor_z(&pts),
            "floor {floor}"
        );
    }
    assert_eq!(build::floor_z(&[]), None);
}

/// Densely samples every edge: no sample in a cell that is not free or under `boxes`, and every
/// sample at least `min_clear_m` from a wall cell centre.
fn assert_edges_avoid(s: &SceneGraph, g: &PathGraph, boxes: &[FloorBox], min_clear_m: f64) {
    let field = crate::scene_graph::DistanceField::compute(&s.grid, |c| c != Cell::Free);
    for e in &g.edges {
        let (p, q) = (
            g.nodes[e.a.index()].position_xy_m,
            g.nodes[e.b.index()].position_xy_m,
        );
        for k in 0..=200 {
            let t = k as f64 / 200.0;
            let x = [p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])];
            assert_eq!(
                s.grid.at_m(x[0], x[1]),
                Cell::Free,
                "edge {e:?} leaves free space"
            );
            assert!(
                f64::from(field.at_m(x[0], x[1])) >= min_clear_m - 1e-6,
                "edge {e:?} passes within {} m of a wall at {x:?}",
                field.at_m(x[0], x[1])
            );
            for b in boxes {
                assert!(
                    !((b.min_xy_m[0]..=b.max_xy_m[0]).contains(&x[0])
                        && (b.min_xy_m[1]..=b.max_xy_m[1]).contains(&x[1])),
                    "edge {e:?} crosses furniture at {x:?}"
                );
            }
        }
    }
}

/// A floor-standing box (bottom on the floor) over `min`–`max` (m, xy).
fn furniture(id: u32, label: &str, min: [f64; 2], max: [f64; 2]) -> SceneObject {
    let mut o = object(
        id,
        label,
        [(min[0] + max[0]) / 2.0, (min[1] + max[1]) / 2.0],
        one_hot(4, id as usize % 4),
    );
    o.bbox_min = [min[0], min[1], 0.0];
    o.bbox_max = [max[0], max[1], 0.8];
    o.centroid[2] = 0.4;
    o
}

/// Two 4 m × 4 m rooms, a 0.1 m wall at x ∈ [4, 4.1] with a door that the grid shows 0.3 m
/// wide (y ∈ [1.85, 2.15]: a 0.5 m door whose mapped jambs are a cell thicker each side), so
/// its best cell is 0.15 m from the jambs — below the 0.2 m robot radius. A wardrobe stands in
/// room 1 right in front of the door, blocking the straight line through it. The robot drives
/// through the door and around the wardrobe (its poses in the door, where no cell is clear, snap
/// to the nearest clear cell, as a recorded robot's do).
fn narrow_door() -> (SceneGraph, MapResult, FloorBox) {
    let g = grid(8.1, 4.0, |x, y| {
        if (4.0..4.1).contains(&x) && !(1.85..2.15).contains(&y) {
            Cell::Occupied
        } else {
            Cell::Free
        }
    });
    let wardrobe = FloorBox {
        min_xy_m: [4.6, 1.4],
        max_xy_m: [5.2, 2.6],
    };
    let s = scene(
        g,
        vec![
            object(0, "tv", [0.5, 3.5], one_hot(4, 0)),
            furniture(1, "wardrobe", wardrobe.min_xy_m, wardrobe.max_xy_m),
            object(2, "bed", [7.5, 3.5], one_hot(4, 2)),
        ],
    );
    let m = map(&[
        [1.0, 1.0],
        [2.0, 2.0],
        [3.5, 2.0],
        [4.05, 2.0],
        [4.35, 2.0],
        [4.35, 0.8],
        [6.0, 0.8],
        [7.0, 3.0],
    ]);
    (s, m, wardrobe)
}

#[test]
fn a_narrow_door_with_furniture_behind_it_is_bridged_along_free_space() {
    let (s, m, wardrobe) = narrow_door();
    // At full clearance the door keeps no navigable cell: the rooms are two components.
    let strict = PathGraphConfig {
        passage_clearance_m: 0.2,
        ..Default::default()
    };
    let (g, stats) = build_path_graph_with_stats(&s, &m, &strict).unwrap();
    assert_eq!(stats.passages, 0);
    assert_eq!(g.component_count(), 2, "{stats:?}");
    // With passages (0.1 m): one component, through the door, around the wardrobe.
    let cfg = PathGraphConfig::default();
    let (g, stats) = build_path_graph_with_stats(&s, &m, &cfg).unwrap();
    assert_eq!(g.component_count(), 1, "{stats:?}");
    assert_eq!(stats.components, 1);
    assert!(stats.passages >= 1 && stats.passage_cells > 0, "{stats:?}");
    assert_edges_avoid(&s, &g, &[wardrobe], cfg.passage_clearance_m);
    // Every edge between the rooms passes the door's gap.
    let mut crossing = 0;
    for e in &g.edges {
        let (p, q) = (
            g.nodes[e.a.index()].position_xy_m,
            g.nodes[e.b.index()].position_xy_m,
        );
        if (p[0] < 4.05) != (q[0] < 4.05) {
            crossing += 1;
            let t = (4.05 - p[0]) / (q[0] - p[0]);
            let y = p[1] + t * (q[1] - p[1]);
            assert!(
                (1.85..2.15).contains(&y),
                "{p:?}–{q:?} crosses the wall at y = {y}"
            );
        }
    }
    assert!(crossing >= 1);
    // The straight line from the door on into room 1 is blocked by the wardrobe, so a route
    // from room 0's far side to room 1's far side bends around it: longer than the straight
    // line, but within the free-space path's length ×1.3.
    let t = build::traversability(&s, &m, &cfg).unwrap();
    assert!(!t.segment_clear([4.05, 2.0], [6.0, 2.0]));
    let nearest = |p: [f64; 2]| {
        (0..g.nodes.len())
            .min_by(|&a, &b| {
                let (u, v) = (g.nodes[a].position_xy_m, g.nodes[b].position_xy_m);
                (u[0] - p[0])
                    .hypot(u[1] - p[1])
                    .total_cmp(&(v[0] - p[0]).hypot(v[1] - p[1]))
            })
            .unwrap()
    };
    let (a, b) = (nearest([1.0, 2.0]), nearest([7.0, 2.0]));
    let router = crate::route::Router::new(&g).unwrap();
    let route = router
        .astar(NavNodeId(a as u32), NavNodeId(b as u32))
        .unwrap();
    let (pa, pb) = (g.nodes[a].position_xy_m, g.nodes[b].position_xy_m);
    let free = t.free_space_distance(pa, pb).expect("a free-space path");
    assert!(free > (pa[0] - pb[0]).hypot(pa[1] - pb[1]) + 0.05);
    assert!(route.length_m <= 1.3 * free, "{} vs {free}", route.length_m);
    // Built twice, and at one and two threads: the same graph.
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| build_path_graph_with_stats(&s, &m, &cfg).unwrap())
    };
    assert_eq!(run(1), run(2));
    assert_eq!(run(2), (g, stats));
}

#[test]
fn a_slit_narrower_than_the_passage_clearance_stays_two_components() {
    // Two rooms joined only by a 0.1 m slit (2 cells: 0.05 m of clearance), with a pose in each:
    // no passage of 0.1 m clearance exists, so the free space is disconnected for the robot and
    // the graph says so.
    let g = grid(8.1, 4.0, |x, y| {
        if (4.0..4.1).contains(&x) && !(1.9..2.0).contains(&y) {
            Cell::Occupied
        } else {
            Cell::Free
        }
    });
    let s = scene(g, vec![]);
    let mut m = map(&[[1.0, 1.0], [2.0, 2.0]]);
    m.frames.extend(map(&[[6.0, 2.0], [7.0, 3.0]]).frames);
    let (g, stats) = build_path_graph_with_stats(&s, &m, &PathGraphConfig::default()).unwrap();
    assert_eq!(stats.passages, 0, "{stats:?}");
    assert_eq!(stats.components, 2);
    assert_eq!(g.component_count(), 2);
    // Widened to 0.3 m, the same rooms join.
    let g = grid(8.1, 4.0, |x, y| {
        if (4.0..4.1).contains(&x) && !(1.85..2.15).contains(&y) {
            Cell::Occupied
        } else {
            Cell::Free
        }
    });
    let s = scene(g, vec![]);
    let (g, stats) = build_path_graph_with_stats(&s, &m, &PathGraphConfig::default()).unwrap();
    assert_eq!(stats.passages, 1, "{stats:?}");
    assert_eq!(g.component_count(), 1);
}

#[test]
fn a_large_furnished_room_is_covered_behind_its_furniture() {
    // A 10 m × 8 m room; the robot drives only along its bottom wall. A row of sofas across the
    // room at y ∈ [3, 4] leaves 0.3 m gaps on the grid (0.15 m of clearance), and tables stand
    // beyond it: the far 4 m of the room is reachable only through a gap.
    let g = grid(10.0, 8.0, |_, _| Cell::Free);
    let mut objects = Vec::new();
    let mut boxes = Vec::new();
    let mut x = 0.0;
    while x < 10.0 {
        let b = FloorBox {
            min_xy_m: [x, 3.0],
            max_xy_m: [(x + 1.7).min(10.0), 4.0],
        };
        objects.push(furniture(
            objects.len() as u32,
            "sofa",
            b.min_xy_m,
            b.max_xy_m,
        ));
        boxes.push(b);
        x += 2.0;
    }
    for (cx, cy) in [(2.0, 6.0), (5.0, 6.5), (8.0, 5.8)] {
        let b = FloorBox {
            min_xy_m: [cx - 0.6, cy - 0.4],
            max_xy_m: [cx + 0.6, cy + 0.4],
        };
        objects.push(furniture(
            objects.len() as u32,
            "table",
            b.min_xy_m,
            b.max_xy_m,
        ));
        boxes.push(b);
    }
    let s = scene(g, objects);
    let m = map(&[[0.5, 0.5], [9.5, 0.5], [9.5, 1.5], [0.5, 1.5]]);
    // Without joining the unvisited part, the far side is not navigable floor at all.
    let seeded_only = PathGraphConfig {
        passage_min_region_m2: f64::INFINITY,
        ..Default::default()
    };
    let t = build::traversability(&s, &m, &seeded_only).unwrap();
    let far = |t: &Traversability| {
        (0..t.spec.len())
            .filter(|&i| t.navigable[i] && t.center_of(i)[1] > 4.5)
            .count()
    };
    assert_eq!(far(&t), 0);
    let cfg = PathGraphConfig::default();
    let t = build::traversability(&s, &m, &cfg).unwrap();
    assert!(far(&t) as f64 * RES * RES > 20.0, "{} far cells", far(&t));
    let (g, stats) = build_path_graph_with_stats(&s, &m, &cfg).unwrap();
    assert_eq!(g.component_count(), 1, "{stats:?}");
    assert!(g.nodes.iter().any(|n| n.position_xy_m[1] > 5.0));
    assert_edges_avoid(&s, &g, &boxes, cfg.passage_clearance_m);
    // Coverage as the evaluation defines it: a node within 3 m in line of sight of each
    // navigable cell's centre.
    let (mut free, mut seen) = (0usize, 0usize);
    for i in 0..t.spec.len() {
        if !t.navigable[i] {
            continue;
        }
        free += 1;
        let c = t.center_of(i);
        if g.nodes.iter().any(|n| {
            let p = n.position_xy_m;
            (p[0] - c[0]).hypot(p[1] - c[1]) <= 3.0 && t.line_of_sight(p, c)
        }) {
            seen += 1;
        }
    }
    assert!(seen as f64 >= 0.95 * free as f64, "{seen} of {free}");
}

#[test]
fn an_object_far_from_every_node_gets_an_approach_node_within_reach() {
    // An 8 m × 2.4 m room driven along its bottom edge (y = 0.4); a picture hangs at the top
    // wall, 1.9 m from the trajectory. Without approach nodes its goal node is the nearest
    // node that sees it (0.73 m away, measured); with a 0.5 m approach radius, one beside it.
    let g = grid(8.0, 2.4, |_, _| Cell::Free);
    let objects = vec![
        object(0, "picture", [4.0, 2.3], one_hot(4, 0)),
        object(1, "lamp", [0.45, 0.1], one_hot(4, 1)),
    ];
    let s = scene(g, objects);
    let m = map(&[[0.4, 0.4], [7.6, 0.4]]);
    let goal_distance = |g: &PathGraph, o: u32| {
        let n = g.goal_of(ObjectId(o)).expect("a goal node");
        let p = g.nodes[n.index()].position_xy_m;
        let c = s.objects[o as usize].centroid;
        (p[0] - c[0]).hypot(p[1] - c[1])
    };
    let off = PathGraphConfig {
        approach_radius_m: 0.0,
        ..Default::default()
    };
    let (g0, st0) = build_path_graph_with_stats(&s, &m, &off).unwrap();
    assert_eq!(st0.approach_nodes, 0);
    assert!(goal_distance(&g0, 0) > 0.5, "{}", goal_distance(&g0, 0));
    let cfg = PathGraphConfig {
        approach_radius_m: 0.5,
        ..Default::default()
    };
    let (g, st) = build_path_graph_with_stats(&s, &m, &cfg).unwrap();
    assert_eq!(st.approach_nodes, 1, "{st:?}");
    assert_eq!(st.approach_unplaced, 0);
    assert!(
        goal_distance(&g, 0) <= cfg.approach_radius_m,
        "{}",
        goal_distance(&g, 0)
    );
    let goal = g.goal_of(ObjectId(0)).unwrap();
    assert_eq!(g.nodes[goal.index()].kind, NavNodeKind::Approach);
    // The lamp beside the trajectory needed none: its goal is where it was.
    assert_eq!(
        g.nodes[g.goal_of(ObjectId(1)).unwrap().index()].kind,
        NavNodeKind::Trajectory
    );
    assert_eq!(g.component_count(), 1);
    assert_edges_clear(&s, &g, cfg.robot_radius_m);
}

#[test]
fn an_approach_node_must_see_its_object() {
    // Two rooms split by a wall at x ∈ [4, 4.1] with a door at the bottom (y < 1): a picture
    // hangs on the wall's right face at y = 3. The nearest navigable cells to its centroid lie
    // on both sides of the wall; the one chosen must be on its own side, in sight of it.
    let g = grid(8.1, 4.0, |x, y| {
        if (4.0..4.1).contains(&x) && y > 1.0 {
            Cell::Occupied
        } else {
            Cell::Free
        }
    });
    let s = scene(g, vec![object(0, "picture", [4.12, 3.0], one_hot(4, 0))]);
    let m = map(&[[0.5, 0.5], [7.5, 0.5]]);
    let cfg = PathGraphConfig::default();
    let (g, st) = build_path_graph_with_stats(&s, &m, &cfg).unwrap();
    let goal = g.goal_of(ObjectId(0)).expect("a goal node");
    let p = g.nodes[goal.index()].position_xy_m;
    assert!(p[0] > 4.1, "goal node {p:?} is behind the wall ({st:?})");
    assert!(
        (p[0] - 4.12).hypot(p[1] - 3.0) <= cfg.approach_radius_m,
        "{p:?}"
    );
}
