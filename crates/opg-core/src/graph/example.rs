//! Graphs made by hand or from a seed, not by the graph builders: a small two-room example for
//! tests, docs and the command line's own tests, and synthetic large graphs for the benchmarks
//! (`route.nodes_100k_ms`, `load.objects_1500_ms`).

use super::{GraphMeta, ObjectPathGraph};
use crate::observation::Keypoint;
use crate::path_graph::{NavEdge, NavNode, NavNodeKind, PathGraph};
use crate::scene_graph::{
    Cell, Doorway, GridSpec, ObjectRole, OccupancyGrid, Relation, RelationLabel, Room, SceneGraph,
    SceneObject, SupportKind,
};
use crate::{NavNodeId, ObjectId, RoomId};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A unit feature of `dim` values drawn from `rng`.
fn random_feature(rng: &mut ChaCha8Rng, dim: usize) -> Vec<f32> {
    let mut f: Vec<f32> = (0..dim).map(|_| rng.random_range(-1.0f32..1.0)).collect();
    crate::feature::normalize(&mut f);
    f
}

/// A deterministic unit feature for a label (an FNV-1a seed), so that equal labels share it.
fn label_feature(label: &str, dim: usize) -> Vec<f32> {
    let seed = label.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    });
    random_feature(&mut ChaCha8Rng::seed_from_u64(seed), dim)
}

/// Rooms' centroids and areas from `room_of_cell`.
fn rooms_from_cells(
    spec: &GridSpec,
    room_of_cell: &[Option<RoomId>],
    labels: &[&str],
) -> Vec<Room> {
    let mut sums = vec![(0.0f64, 0.0f64, 0usize); labels.len()];
    for (i, r) in room_of_cell.iter().enumerate() {
        if let Some(r) = r {
            let (ix, iy) = spec.coords(i);
            let c = spec.center_m(ix, iy);
            let s = &mut sums[r.index()];
            s.0 += c[0];
            s.1 += c[1];
            s.2 += 1;
        }
    }
    labels
        .iter()
        .zip(sums)
        .enumerate()
        .map(|(i, (label, (x, y, n)))| Room {
            id: RoomId(i as u32),
            label: (*label).to_string(),
            label_score: 0.8,
            centroid_xy_m: [x / n.max(1) as f64, y / n.max(1) as f64],
            area_m2: n as f64 * spec.resolution_m * spec.resolution_m,
        })
        .collect()
}

// A record constructor: the arguments are the record's fields.
#[allow(clippy::too_many_arguments)]
fn object(
    id: u32,
    label: &str,
    caption: &str,
    center: [f64; 3],
    half: [f64; 3],
    role: ObjectRole,
    supporters: Vec<(ObjectId, SupportKind)>,
    dim: usize,
) -> SceneObject {
    SceneObject {
        id: ObjectId(id),
        label: label.into(),
        caption: caption.into(),
        centroid: center,
        bbox_min: [0, 1, 2].map(|a| center[a] - half[a]),
        bbox_max: [0, 1, 2].map(|a| center[a] + half[a]),
        volume_m3: 8.0 * half[0] * half[1] * half[2],
        feature: label_feature(&format!("{label} {id}"), dim),
        point_count: 500 + u64::from(id) * 10,
        detection_count: 3 + id,
        role,
        room: None,
        supporters,
    }
}

/// The panoramic snapshot of `objects` from `position` (world bearings), and the goal node of
/// each object: the closest node that sees it.
fn snapshots_and_goals(
    nodes: &mut [NavNode],
    objects: &[SceneObject],
    sees: impl Fn(&NavNode, &SceneObject) -> bool,
) -> Vec<Option<NavNodeId>> {
    let mut goals: Vec<Option<(f64, NavNodeId)>> = vec![None; objects.len()];
    for n in nodes.iter_mut() {
        let mut snapshot = Vec::new();
        for o in objects {
            if !sees(n, o) {
                continue;
            }
            let dx = o.centroid[0] - n.position_xy_m[0];
            let dy = o.centroid[1] - n.position_xy_m[1];
            let range_m = dx.hypot(dy);
            snapshot.push(Keypoint {
                bearing_rad: crate::geometry::wrap_angle(dy.atan2(dx)),
                range_m: Some(range_m),
                label: o.label.clone(),
                feature: o.feature.clone(),
                confidence: 1.0,
                object: Some(o.id),
            });
            let g = &mut goals[o.id.index()];
            if g.is_none_or(|(d, _)| range_m < d) {
                *g = Some((range_m, n.id));
            }
        }
        n.snapshot = snapshot;
    }
    goals.into_iter().map(|g| g.map(|(_, n)| n)).collect()
}

/// What a robot at `offset_xy_m` from `node` of `graph`, facing `yaw_rad` (world frame), sees
/// of the objects in the node's snapshot: base-frame bearings and ranges recomputed from its
/// position, no object ids (a live observation does not know them), panoramic. A noise-free
/// observation for tests and the command line's examples; `None` for an unknown node.
pub fn observation_near(
    graph: &ObjectPathGraph,
    node: NavNodeId,
    offset_xy_m: [f64; 2],
    yaw_rad: f64,
) -> Option<crate::observation::Observation> {
    let n = graph.path.nodes.get(node.index())?;
    let p = [
        n.position_xy_m[0] + offset_xy_m[0],
        n.position_xy_m[1] + offset_xy_m[1],
    ];
    let keypoints = n
        .snapshot
        .iter()
        .filter_map(|k| {
            let o = graph.scene.objects.get(k.object?.index())?;
            let (dx, dy) = (o.centroid[0] - p[0], o.centroid[1] - p[1]);
            Some(Keypoint {
                bearing_rad: crate::geometry::wrap_angle(dy.atan2(dx) - yaw_rad),
                range_m: Some(dx.hypot(dy)),
                object: None,
                ..k.clone()
            })
        })
        .collect();
    Some(crate::observation::Observation {
        fov_rad: std::f64::consts::TAU,
        keypoints,
    })
}

/// The node [`example_observation`] is taken near.
pub const EXAMPLE_OBSERVATION_NODE: NavNodeId = NavNodeId(2);
/// The robot's world heading in [`example_observation`] (rad).
pub const EXAMPLE_OBSERVATION_YAW_RAD: f64 = 1.0;

/// `fixtures/example.observation.json`: [`observation_near`] node
/// [`EXAMPLE_OBSERVATION_NODE`] of [`example_graph`], 0.2 m east and 0.1 m south of it, facing
/// [`EXAMPLE_OBSERVATION_YAW_RAD`].
pub fn example_observation() -> crate::observation::Observation {
    observation_near(
        &example_graph(),
        EXAMPLE_OBSERVATION_NODE,
        [0.2, -0.1],
        EXAMPLE_OBSERVATION_YAW_RAD,
    )
    .expect("the example graph has the node")
}

fn edge(nodes: &[NavNode], a: u32, b: u32) -> NavEdge {
    let (pa, pb) = (
        nodes[a as usize].position_xy_m,
        nodes[b as usize].position_xy_m,
    );
    NavEdge {
        a: NavNodeId(a.min(b)),
        b: NavNodeId(a.max(b)),
        length_m: (pa[0] - pb[0]).hypot(pa[1] - pb[1]),
    }
}

/// A small hand-built object–path graph: a kitchen (x 0–4 m) and a living room (x 4–9 m) of a
/// 9 × 5 m flat, joined by a 1 m doorway at (4, 2.5); 8 objects (4 supporters: table, fridge,
/// sofa, shelf; 4 regular objects on, next to and inside them), 4 relations, 7 nav nodes of
/// every kind joined by 8 edges, 8-d features. Valid ([`ObjectPathGraph::validate`]) and
/// connected.
pub fn example_graph() -> ObjectPathGraph {
    const DIM: usize = 8;
    let spec = GridSpec {
        origin_xy_m: [-0.2, -0.2],
        resolution_m: 0.1,
        width: 94,
        height: 54,
    };
    let mut cells = vec![Cell::Unknown; spec.len()];
    let mut room_of_cell = vec![None; spec.len()];
    for (i, (cell, room)) in cells.iter_mut().zip(&mut room_of_cell).enumerate() {
        let (ix, iy) = spec.coords(i);
        let [x, y] = spec.center_m(ix, iy);
        let near = |a: f64, b: f64| (a - b).abs() < 0.1;
        let inside = (-0.1..=9.1).contains(&x) && (-0.1..=5.1).contains(&y);
        let wall = inside
            && (near(x, 0.0)
                || near(x, 9.0)
                || near(y, 0.0)
                || near(y, 5.0)
                || (near(x, 4.0) && !(2.0..=3.0).contains(&y)));
        if wall {
            *cell = Cell::Occupied;
        } else if inside {
            *cell = Cell::Free;
            *room = Some(RoomId(if x < 4.0 { 0 } else { 1 }));
        }
    }
    let rooms = rooms_from_cells(&spec, &room_of_cell, &["kitchen", "living room"]);
    let doorways = vec![Doorway {
        rooms: [RoomId(0), RoomId(1)],
        center_xy_m: [4.0, 2.5],
        width_m: 1.0,
    }];
    use ObjectRole::{Regular, Supporter};
    let on = |s: u32, k| vec![(ObjectId(s), k)];
    let mut objects = vec![
        object(
            0,
            "table",
            "a wooden dining table",
            [2.0, 3.5, 0.4],
            [0.6, 0.5, 0.4],
            Supporter,
            vec![],
            DIM,
        ),
        object(
            1,
            "mug",
            "a red ceramic mug",
            [2.1, 3.6, 0.85],
            [0.05, 0.05, 0.05],
            Regular,
            on(0, SupportKind::On),
            DIM,
        ),
        object(
            2,
            "fridge",
            "a tall white fridge",
            [0.5, 0.6, 0.9],
            [0.35, 0.35, 0.9],
            Supporter,
            vec![],
            DIM,
        ),
        object(
            3,
            "sofa",
            "a grey fabric sofa",
            [6.5, 4.3, 0.4],
            [1.0, 0.4, 0.4],
            Supporter,
            vec![],
            DIM,
        ),
        object(
            4,
            "book",
            "a blue paperback book",
            [6.2, 4.3, 0.82],
            [0.1, 0.15, 0.02],
            Regular,
            on(3, SupportKind::On),
            DIM,
        ),
        object(
            5,
            "lamp",
            "a brass floor lamp",
            [7.8, 4.5, 0.8],
            [0.15, 0.15, 0.8],
            Regular,
            on(3, SupportKind::NextTo),
            DIM,
        ),
        object(
            6,
            "shelf",
            "a white bookshelf",
            [8.5, 1.0, 1.0],
            [0.25, 0.6, 1.0],
            Supporter,
            vec![],
            DIM,
        ),
        object(
            7,
            "book",
            "a green hardcover book",
            [8.5, 1.1, 1.2],
            [0.1, 0.12, 0.15],
            Regular,
            on(6, SupportKind::Inside),
            DIM,
        ),
    ];
    let mut scene = SceneGraph {
        grid: OccupancyGrid { spec, cells },
        room_of_cell,
        rooms,
        doorways,
        objects: Vec::new(),
        relations: vec![
            relation(1, 0, RelationLabel::OnTopOf, 0.95),
            relation(4, 3, RelationLabel::OnTopOf, 0.9),
            relation(5, 3, RelationLabel::NextTo, 0.7),
            relation(7, 6, RelationLabel::Inside, 0.85),
        ],
        feature_dim: DIM as u32,
    };
    for o in &mut objects {
        o.room = scene.room_at_m(o.centroid[0], o.centroid[1]);
    }
    scene.objects = objects;

    let at = [
        (NavNodeKind::Trajectory, [1.5, 1.5]),
        (NavNodeKind::Trajectory, [3.0, 2.2]),
        (NavNodeKind::Doorway, [4.0, 2.5]),
        (NavNodeKind::Trajectory, [5.5, 2.5]),
        (NavNodeKind::Trajectory, [7.5, 3.4]),
        (NavNodeKind::FreeSpace, [7.4, 1.2]),
        (NavNodeKind::Bridge, [5.8, 1.0]),
    ];
    let mut nodes: Vec<NavNode> = at
        .iter()
        .enumerate()
        .map(|(i, &(kind, p))| NavNode {
            id: NavNodeId(i as u32),
            kind,
            position_xy_m: p,
            room: scene.room_at_m(p[0], p[1]),
            snapshot: Vec::new(),
        })
        .collect();
    // Everything in a node's room is in view (the doorway node sees both rooms).
    let object_goals = snapshots_and_goals(&mut nodes, &scene.objects, |n, o| {
        n.kind == NavNodeKind::Doorway || n.room == o.room
    });
    let edges = [
        (0, 1),
        (1, 2),
        (2, 3),
        (2, 6),
        (3, 4),
        (3, 6),
        (4, 5),
        (5, 6),
    ]
    .iter()
    .map(|&(a, b)| edge(&nodes, a, b))
    .collect();
    ObjectPathGraph {
        meta: GraphMeta {
            source: "example".into(),
            mapper_config_json: "{}".into(),
            build_config_json: r#"{"note":"hand-built example graph"}"#.into(),
        },
        scene,
        path: PathGraph {
            nodes,
            edges,
            object_goals,
        },
    }
}

fn relation(subject: u32, object: u32, label: RelationLabel, confidence: f32) -> Relation {
    Relation {
        subject: ObjectId(subject),
        object: ObjectId(object),
        label,
        confidence,
    }
}

/// A synthetic planar navigation graph of `side × side` nodes: a 1 m lattice with every node
/// jittered by up to ±0.3 m, each joined to its right, upper and two diagonal neighbours
/// (edge lengths Euclidean). No snapshots, no object goals. Node `0` is the lower-left corner
/// and node `side² − 1` the upper-right one. Deterministic in `seed`.
///
/// # Complexity
/// O(side²).
pub fn synthetic_path_graph(side: usize, seed: u64) -> PathGraph {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let nodes: Vec<NavNode> = (0..side * side)
        .map(|i| {
            let (ix, iy) = (i % side, i / side);
            NavNode {
                id: NavNodeId(i as u32),
                kind: NavNodeKind::FreeSpace,
                position_xy_m: [
                    ix as f64 + rng.random_range(-0.3..0.3),
                    iy as f64 + rng.random_range(-0.3..0.3),
                ],
                room: None,
                snapshot: Vec::new(),
            }
        })
        .collect();
    let mut edges = Vec::with_capacity(side * side * 4);
    for i in 0..side * side {
        let (ix, iy) = (i % side, i / side);
        // Neighbours with a larger index, in increasing index order (keeps edges sorted).
        let mut nb = Vec::with_capacity(4);
        if ix + 1 < side {
            nb.push(i + 1);
        }
        if iy + 1 < side {
            if ix > 0 {
                nb.push(i + side - 1);
            }
            nb.push(i + side);
            if ix + 1 < side {
                nb.push(i + side + 1);
            }
        }
        for j in nb {
            edges.push(edge(&nodes, i as u32, j as u32));
        }
    }
    PathGraph {
        nodes,
        edges,
        object_goals: Vec::new(),
    }
}

/// A synthetic object–path graph of the size of a large building: `n_objects` objects of
/// `feature_dim`-d features (a fifth of them supporters) over a square floor at 5 cm grid
/// resolution split into 5 × 5 m rooms, and a jittered lattice of nav nodes every 2 m, each
/// with a snapshot of its (up to) 8 nearest objects. Valid and deterministic in `seed`. For
/// the graph-load benchmark and large round-trip tests.
pub fn synthetic_graph(n_objects: usize, feature_dim: usize, seed: u64) -> ObjectPathGraph {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // About 8 m² per object: 1500 objects → a 110 m square → 55 × 55 nodes… keep it realistic:
    // a floor of side √(n · 0.5) · 2 m (1500 objects: 55 m, 784 nodes).
    let side_m = ((n_objects.max(1) as f64 * 0.5).sqrt() * 2.0)
        .ceil()
        .max(4.0);
    let spec = GridSpec {
        origin_xy_m: [0.0, 0.0],
        resolution_m: 0.05,
        width: (side_m / 0.05) as usize,
        height: (side_m / 0.05) as usize,
    };
    let rooms_per_side = (side_m / 5.0).ceil() as usize;
    let room_at = |x: f64, y: f64| {
        let rx = ((x / 5.0) as usize).min(rooms_per_side - 1);
        let ry = ((y / 5.0) as usize).min(rooms_per_side - 1);
        RoomId((ry * rooms_per_side + rx) as u32)
    };
    let mut cells = vec![Cell::Free; spec.len()];
    let mut room_of_cell = vec![None; spec.len()];
    for (i, (cell, room)) in cells.iter_mut().zip(&mut room_of_cell).enumerate() {
        let (ix, iy) = spec.coords(i);
        let [x, y] = spec.center_m(ix, iy);
        let on_line = |v: f64| v % 5.0 < 0.05;
        let gap = |v: f64| (2.0..3.0).contains(&(v % 5.0));
        if on_line(x) && !gap(y) || on_line(y) && !gap(x) {
            *cell = Cell::Occupied;
        } else {
            *room = Some(room_at(x, y));
        }
    }
    let labels: Vec<String> = (0..rooms_per_side * rooms_per_side)
        .map(|i| ["kitchen", "bedroom", "office", "bathroom", "living room"][i % 5].to_string())
        .collect();
    let label_refs: Vec<&str> = labels.iter().map(String::as_str).collect();
    let rooms = rooms_from_cells(&spec, &room_of_cell, &label_refs);
    let mut doorways = Vec::new();
    for ry in 0..rooms_per_side {
        for rx in 0..rooms_per_side {
            let r = ry * rooms_per_side + rx;
            if rx + 1 < rooms_per_side {
                doorways.push((r, r + 1, [(rx + 1) as f64 * 5.0, ry as f64 * 5.0 + 2.5]));
            }
            if ry + 1 < rooms_per_side {
                doorways.push((
                    r,
                    r + rooms_per_side,
                    [rx as f64 * 5.0 + 2.5, (ry + 1) as f64 * 5.0],
                ));
            }
        }
    }
    doorways.sort_by_key(|d| (d.0, d.1));
    let doorways = doorways
        .into_iter()
        .map(|(a, b, c)| Doorway {
            rooms: [RoomId(a as u32), RoomId(b as u32)],
            center_xy_m: c,
            width_m: 1.0,
        })
        .collect();

    const CATEGORIES: [&str; 8] = [
        "chair", "mug", "book", "lamp", "plant", "laptop", "bottle", "vase",
    ];
    const SUPPORTERS: [&str; 4] = ["table", "shelf", "bed", "counter"];
    let n_supporters = n_objects.div_ceil(5);
    let mut objects = Vec::with_capacity(n_objects);
    for i in 0..n_objects {
        let supporter = i < n_supporters;
        let c = if supporter {
            [
                rng.random_range(0.5..side_m - 0.5),
                rng.random_range(0.5..side_m - 0.5),
                0.4,
            ]
        } else {
            let s: &SceneObject = &objects[rng.random_range(0..n_supporters)];
            [
                s.centroid[0] + rng.random_range(-0.3..0.3),
                s.centroid[1] + rng.random_range(-0.3..0.3),
                0.85,
            ]
        };
        let half = if supporter {
            [0.5, 0.4, 0.4]
        } else {
            [0.06, 0.06, 0.06]
        };
        let label = if supporter {
            SUPPORTERS[i % 4]
        } else {
            CATEGORIES[i % 8]
        };
        let mut o = object(
            i as u32,
            label,
            &format!("a {label}"),
            c,
            half,
            if supporter {
                ObjectRole::Supporter
            } else {
                ObjectRole::Regular
            },
            Vec::new(),
            0,
        );
        o.feature = random_feature(&mut rng, feature_dim);
        o.room = Some(room_at(
            c[0].clamp(0.0, side_m - 1e-6),
            c[1].clamp(0.0, side_m - 1e-6),
        ));
        if !supporter {
            // The nearest supporter.
            let (s, _) = objects[..n_supporters]
                .iter()
                .map(|s: &SceneObject| (s.id, (s.centroid[0] - c[0]).hypot(s.centroid[1] - c[1])))
                .fold(
                    (ObjectId(0), f64::INFINITY),
                    |a, b| if b.1 < a.1 { b } else { a },
                );
            o.supporters = vec![(s, SupportKind::On)];
        }
        objects.push(o);
    }
    let mut relations: Vec<Relation> = objects
        .iter()
        .filter_map(|o| {
            o.supporters
                .first()
                .map(|&(s, _)| relation(o.id.0, s.0, RelationLabel::OnTopOf, 0.9))
        })
        .collect();
    relations.sort_by_key(|r| (r.subject, r.object, r.label));

    let per_side = (side_m / 2.0) as usize;
    let mut nodes: Vec<NavNode> = (0..per_side * per_side)
        .map(|i| {
            let p = [
                (i % per_side) as f64 * 2.0 + 1.0 + rng.random_range(-0.3..0.3),
                (i / per_side) as f64 * 2.0 + 1.0 + rng.random_range(-0.3..0.3),
            ];
            NavNode {
                id: NavNodeId(i as u32),
                kind: NavNodeKind::Trajectory,
                position_xy_m: p,
                room: Some(room_at(p[0], p[1])),
                snapshot: Vec::new(),
            }
        })
        .collect();
    // Each node sees its 8 nearest objects.
    let nearest: Vec<Vec<ObjectId>> = nodes
        .iter()
        .map(|n| {
            let mut d: Vec<(f64, ObjectId)> = objects
                .iter()
                .map(|o| {
                    (
                        (o.centroid[0] - n.position_xy_m[0])
                            .hypot(o.centroid[1] - n.position_xy_m[1]),
                        o.id,
                    )
                })
                .collect();
            d.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            d.into_iter().take(8).map(|(_, id)| id).collect()
        })
        .collect();
    let object_goals = snapshots_and_goals(&mut nodes, &objects, |n, o| {
        nearest[n.id.index()].contains(&o.id)
    });
    let mut edges = Vec::new();
    for i in 0..per_side * per_side {
        let (ix, iy) = (i % per_side, i / per_side);
        if ix + 1 < per_side {
            edges.push(edge(&nodes, i as u32, (i + 1) as u32));
        }
        if iy + 1 < per_side {
            edges.push(edge(&nodes, i as u32, (i + per_side) as u32));
        }
    }
    edges.sort_by_key(|e| (e.a, e.b));
    ObjectPathGraph {
        meta: GraphMeta {
            source: format!("synthetic seed {seed}"),
            mapper_config_json: "{}".into(),
            build_config_json: "{}".into(),
        },
        scene: SceneGraph {
            grid: OccupancyGrid { spec, cells },
            room_of_cell,
            rooms,
            doorways,
            objects,
            relations,
            feature_dim: feature_dim as u32,
        },
        path: PathGraph {
            nodes,
            edges,
            object_goals,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn examples_are_valid() {
        example_graph().validate().unwrap();
        synthetic_graph(60, 16, 3).validate().unwrap();
        let g = synthetic_graph(0, 4, 1);
        g.validate().unwrap();
        let p = synthetic_path_graph(5, 1);
        assert_eq!(p.nodes.len(), 25);
        // 4 rows × 4 right + 4 × 5 up + 2 × 16 diagonals.
        assert_eq!(p.edges.len(), 20 + 20 + 32);
        assert!(
            p.edges
                .windows(2)
                .all(|w| (w[0].a, w[0].b) < (w[1].a, w[1].b))
        );
    }

    #[test]
    fn example_has_every_kind_and_a_goal_per_object() {
        let g = example_graph();
        let kinds: std::collections::BTreeSet<_> = g.path.nodes.iter().map(|n| n.kind).collect();
        assert_eq!(kinds.len(), 4);
        assert!(g.path.object_goals.iter().all(Option::is_some));
        assert_eq!(g.scene.objects[1].room, Some(RoomId(0)));
        assert_eq!(g.scene.objects[3].room, Some(RoomId(1)));
        let area: f64 = g.scene.rooms.iter().map(|r| r.area_m2).sum();
        assert!((area - 8.8 * 4.8).abs() < 1.0, "{area}");
    }
}
