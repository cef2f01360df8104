//! The graph file (`*.opg`): round trips (binary and node-link JSON), corruption of every kind,
//! wrong files, versions, size limits, atomic writes and validation.

use opg_core::container::{self, ContainerError, HEADER_LEN, Kind, TRAILER_LEN};
use opg_core::graph::example::synthetic_graph;
use opg_core::graph::{
    FORMAT_VERSION, GraphError, GraphMeta, InvalidGraph, ObjectPathGraph, example_graph, node_link,
};
use opg_core::observation::Keypoint;
use opg_core::path_graph::{NavEdge, NavNode, NavNodeKind, PathGraph};
use opg_core::scene_graph::{
    Cell, Doorway, GridSpec, ObjectRole, OccupancyGrid, Relation, RelationLabel, Room, SceneGraph,
    SceneObject, SupportKind,
};
use opg_core::{NavNodeId, ObjectId, RoomId};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};

fn repo_file(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

/// The example graph on a 6 × 4 grid (a few kilobytes: cheap to corrupt byte by byte).
fn small() -> ObjectPathGraph {
    let mut g = example_graph();
    let spec = GridSpec {
        origin_xy_m: [0.0, 0.0],
        resolution_m: 1.5,
        width: 6,
        height: 4,
    };
    g.scene.grid = OccupancyGrid {
        spec,
        cells: (0..24)
            .map(|i| [Cell::Unknown, Cell::Free, Cell::Occupied][i % 3])
            .collect(),
    };
    g.scene.room_of_cell = (0..24)
        .map(|i| (i % 3 == 1).then_some(RoomId(u32::from(i % 6 >= 3))))
        .collect();
    g.validate().unwrap();
    g
}

/// A random valid graph: every optional field both ways, empty and non-ASCII strings, any
/// count from 0.
fn random_graph(seed: u64) -> ObjectPathGraph {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dim = rng.random_range(0..6usize);
    let width = rng.random_range(0..7usize);
    let height = rng.random_range(0..5usize);
    let n_rooms = rng.random_range(0..4usize);
    let n_objects = rng.random_range(0..7usize);
    let n_nodes = rng.random_range(0..7usize);
    let words = [
        "",
        "mug",
        "Küchenstuhl 🪑",
        "a \"quoted\" <b>",
        "living room",
    ];
    let word = |rng: &mut ChaCha8Rng| words[rng.random_range(0..words.len())].to_string();
    let f64v = |rng: &mut ChaCha8Rng| rng.random_range(-50.0..50.0f64);
    let feature = |rng: &mut ChaCha8Rng| -> Vec<f32> {
        (0..dim).map(|_| rng.random_range(-1.0..1.0f32)).collect()
    };
    let room = |rng: &mut ChaCha8Rng| {
        (n_rooms > 0 && rng.random_bool(0.7)).then(|| RoomId(rng.random_range(0..n_rooms) as u32))
    };
    let spec = GridSpec {
        origin_xy_m: [f64v(&mut rng), f64v(&mut rng)],
        resolution_m: rng.random_range(0.01..1.0),
        width,
        height,
    };
    let cells = (0..width * height)
        .map(|_| [Cell::Unknown, Cell::Free, Cell::Occupied][rng.random_range(0..3)])
        .collect();
    let room_of_cell = (0..width * height).map(|_| room(&mut rng)).collect();
    let rooms = (0..n_rooms)
        .map(|i| Room {
            id: RoomId(i as u32),
            label: word(&mut rng),
            label_score: rng.random_range(0.0..=1.0),
            centroid_xy_m: [f64v(&mut rng), f64v(&mut rng)],
            area_m2: rng.random_range(0.0..100.0),
        })
        .collect();
    let mut doorways = Vec::new();
    for a in 0..n_rooms {
        for b in a + 1..n_rooms {
            if rng.random_bool(0.5) {
                doorways.push(Doorway {
                    rooms: [RoomId(a as u32), RoomId(b as u32)],
                    center_xy_m: [f64v(&mut rng), f64v(&mut rng)],
                    width_m: rng.random_range(0.5..2.0),
                });
            }
        }
    }
    let roles: Vec<ObjectRole> = (0..n_objects)
        .map(|_| {
            if rng.random_bool(0.4) {
                ObjectRole::Supporter
            } else {
                ObjectRole::Regular
            }
        })
        .collect();
    let supporter_ids: Vec<u32> = (0..n_objects as u32)
        .filter(|&i| roles[i as usize] == ObjectRole::Supporter)
        .collect();
    let kinds = [
        SupportKind::On,
        SupportKind::Inside,
        SupportKind::NextTo,
        SupportKind::Nearest,
    ];
    let objects = (0..n_objects)
        .map(|i| {
            let c = [f64v(&mut rng), f64v(&mut rng), rng.random_range(0.0..2.0)];
            let h = [
                rng.random_range(0.0..1.0),
                rng.random_range(0.0..1.0),
                rng.random_range(0.0..1.0),
            ];
            let mut supporters = Vec::new();
            if roles[i] == ObjectRole::Regular {
                for &s in &supporter_ids {
                    if rng.random_bool(0.4) {
                        supporters.push((ObjectId(s), kinds[rng.random_range(0..4)]));
                    }
                }
            }
            SceneObject {
                id: ObjectId(i as u32),
                label: word(&mut rng),
                caption: word(&mut rng),
                centroid: c,
                bbox_min: [c[0] - h[0], c[1] - h[1], c[2] - h[2]],
                bbox_max: [c[0] + h[0], c[1] + h[1], c[2] + h[2]],
                volume_m3: 8.0 * h[0] * h[1] * h[2],
                feature: feature(&mut rng),
                point_count: rng.random(),
                detection_count: rng.random(),
                role: roles[i],
                room: room(&mut rng),
                supporters,
            }
        })
        .collect();
    let labels = [
        RelationLabel::OnTopOf,
        RelationLabel::Inside,
        RelationLabel::Under,
        RelationLabel::NextTo,
    ];
    let mut relations = Vec::new();
    for s in 0..n_objects {
        for o in 0..n_objects {
            for &label in &labels {
                if s != o && rng.random_bool(0.08) {
                    relations.push(Relation {
                        subject: ObjectId(s as u32),
                        object: ObjectId(o as u32),
                        label,
                        confidence: rng.random_range(0.0..=1.0),
                    });
                }
            }
        }
    }
    let node_kinds = NavNodeKind::ALL;
    let nodes = (0..n_nodes)
        .map(|i| NavNode {
            id: NavNodeId(i as u32),
            kind: node_kinds[rng.random_range(0..node_kinds.len())],
            position_xy_m: [f64v(&mut rng), f64v(&mut rng)],
            room: room(&mut rng),
            snapshot: (0..rng.random_range(0..4))
                .map(|_| Keypoint {
                    bearing_rad: rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
                    range_m: rng.random_bool(0.6).then(|| rng.random_range(0.0..6.0)),
                    label: word(&mut rng),
                    feature: feature(&mut rng),
                    confidence: rng.random_range(0.0..=1.0),
                    object: (n_objects > 0 && rng.random_bool(0.8))
                        .then(|| ObjectId(rng.random_range(0..n_objects) as u32)),
                })
                .collect(),
        })
        .collect();
    let mut edges = Vec::new();
    for a in 0..n_nodes {
        for b in a + 1..n_nodes {
            if rng.random_bool(0.4) {
                edges.push(NavEdge {
                    a: NavNodeId(a as u32),
                    b: NavNodeId(b as u32),
                    length_m: rng.random_range(0.0..10.0),
                });
            }
        }
    }
    let object_goals = (0..n_objects)
        .map(|_| {
            (n_nodes > 0 && rng.random_bool(0.7))
                .then(|| NavNodeId(rng.random_range(0..n_nodes) as u32))
        })
        .collect();
    let g = ObjectPathGraph {
        meta: GraphMeta {
            source: word(&mut rng),
            mapper_config_json: r#"{"voxel_m":0.025}"#.into(),
            build_config_json: "{}".into(),
        },
        scene: SceneGraph {
            grid: OccupancyGrid { spec, cells },
            room_of_cell,
            rooms,
            doorways,
            objects,
            relations,
            feature_dim: dim as u32,
        },
        path: PathGraph {
            nodes,
            edges,
            object_goals,
        },
    };
    g.validate().unwrap();
    g
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn random_graphs_load_back_equal(seed in any::<u64>()) {
        let g = random_graph(seed);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g.opg");
        g.save(&path).unwrap();
        prop_assert_eq!(&ObjectPathGraph::load(&path).unwrap(), &g);
        // Deterministic: the same graph gives the same bytes.
        prop_assert_eq!(std::fs::read(&path).unwrap(), g.to_bytes().unwrap());
        // The JSON export is lossless too.
        let json = node_link::to_node_link_string(&g);
        prop_assert_eq!(&node_link::from_node_link_str(&json).unwrap(), &g);
    }
}

#[test]
fn example_and_synthetic_graphs_round_trip() {
    for g in [example_graph(), synthetic_graph(200, 32, 5)] {
        let bytes = g.to_bytes().unwrap();
        assert_eq!(ObjectPathGraph::from_bytes(&bytes).unwrap(), g);
        let json = node_link::to_node_link_string(&g);
        assert_eq!(node_link::from_node_link_str(&json).unwrap(), g);
    }
}

#[test]
fn extreme_values_round_trip_bit_exactly() {
    let mut g = small();
    let o = &mut g.scene.objects[0];
    o.feature[0] = f32::from_bits(1); // subnormal
    o.feature[1] = -0.0;
    o.centroid = [1e300, -1e-300, 0.1 + 0.2];
    o.point_count = u64::MAX;
    o.label = "Küchenstuhl 🪑".into();
    o.caption = String::new();
    g.path.nodes[0].snapshot[0].range_m = Some(0.0);
    g.path.nodes[0].snapshot[0].bearing_rad = std::f64::consts::PI;
    g.path.nodes[1].snapshot[0].range_m = None;
    let back = ObjectPathGraph::from_bytes(&g.to_bytes().unwrap()).unwrap();
    assert_eq!(back, g);
    assert_eq!(
        back.scene.objects[0].feature[1].to_bits(),
        (-0.0f32).to_bits()
    );
    let json = node_link::from_node_link_str(&node_link::to_node_link_string(&g)).unwrap();
    assert_eq!(json, g);
    assert_eq!(
        json.scene.objects[0].feature[1].to_bits(),
        (-0.0f32).to_bits()
    );
}

#[test]
fn empty_graph_round_trips() {
    let g = ObjectPathGraph {
        meta: GraphMeta {
            source: String::new(),
            mapper_config_json: "{}".into(),
            build_config_json: "{}".into(),
        },
        scene: SceneGraph {
            grid: OccupancyGrid::unknown(GridSpec {
                origin_xy_m: [0.0, 0.0],
                resolution_m: 0.05,
                width: 0,
                height: 0,
            }),
            room_of_cell: Vec::new(),
            rooms: Vec::new(),
            doorways: Vec::new(),
            objects: Vec::new(),
            relations: Vec::new(),
            feature_dim: 512,
        },
        path: PathGraph {
            nodes: Vec::new(),
            edges: Vec::new(),
            object_goals: Vec::new(),
        },
    };
    assert_eq!(
        ObjectPathGraph::from_bytes(&g.to_bytes().unwrap()).unwrap(),
        g
    );
}

// ---------------------------------------------------------------- corruption

#[test]
fn every_truncation_is_an_error() {
    let bytes = small().to_bytes().unwrap();
    for len in 0..bytes.len() {
        let e = ObjectPathGraph::from_bytes(&bytes[..len])
            .expect_err(&format!("a file cut to {len} bytes was accepted"));
        if len >= HEADER_LEN {
            assert!(
                e.to_string()
                    .contains(&format!("expected {} bytes, found {len}", bytes.len())),
                "cut to {len}: {e}"
            );
        } else {
            assert!(matches!(e, GraphError::Container(_)), "{len}: {e}");
        }
    }
}

#[test]
fn every_flipped_byte_is_an_error() {
    let bytes = small().to_bytes().unwrap();
    let payload_end = bytes.len() - TRAILER_LEN;
    for at in 0..bytes.len() {
        for mask in [0x01u8, 0x80] {
            let mut bad = bytes.clone();
            bad[at] ^= mask;
            let e = ObjectPathGraph::from_bytes(&bad).expect_err(&format!(
                "flipping bit {mask:#x} of byte {at} went unnoticed"
            ));
            let GraphError::Container(e) = e else {
                panic!("byte {at}: not a container error: {e}");
            };
            match at {
                0..8 => assert!(matches!(e, ContainerError::BadMagic { .. }), "{at}: {e}"),
                16..24 => assert!(
                    matches!(
                        e,
                        ContainerError::Truncated { .. } | ContainerError::TrailingBytes { .. }
                    ),
                    "{at}: {e}"
                ),
                _ => assert!(
                    matches!(e, ContainerError::ChecksumMismatch { .. }),
                    "{at} (payload ends at {payload_end}): {e}"
                ),
            }
        }
    }
}

#[test]
fn corrupt_payload_with_a_fixed_checksum_is_an_error_not_a_panic() {
    // A writer bug (or a deliberate edit) behind a valid checksum: the decoder must still stop
    // cleanly. Every payload byte is set to a few values and re-framed.
    let g = small();
    let payload = g.to_payload().unwrap();
    let mut accepted = 0;
    for at in 0..payload.len() {
        for v in [0x00u8, 0xFF, 0x7F] {
            let mut p = payload.clone();
            if p[at] == v {
                continue;
            }
            p[at] = v;
            let bytes = container::encode_container(Kind::Graph, FORMAT_VERSION, &p);
            if let Ok(back) = ObjectPathGraph::from_bytes(&bytes) {
                // Some bytes are free data (a coordinate, a count): then the graph must
                // differ and still be valid.
                assert_ne!(back, g, "byte {at} = {v:#x} changed nothing");
                back.validate().unwrap();
                accepted += 1;
            }
        }
    }
    assert!(accepted > 0);
}

#[test]
fn huge_counts_do_not_allocate() {
    let g = small();
    let p = g.to_payload().unwrap();
    // The counts block follows the meta strings, feature_dim, the grid header and the grid.
    let meta = 12 + g.meta.source.len() + 2 + g.meta.build_config_json.len();
    let counts = meta + 4 + 32 + 24 * 5;
    for (k, what) in [
        (0, "room records"),
        (2, "object records"),
        (4, "nav node records"),
        (5, "edge records"),
    ] {
        let mut bad = p.clone();
        bad[counts + 4 * k..counts + 4 * k + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = ObjectPathGraph::from_payload(&bad).unwrap_err();
        assert!(e.to_string().contains(what), "{what}: {e}");
    }
    // A grid of 2^32 − 1 × 2^32 − 1 cells is refused before anything is read.
    let mut bad = p.clone();
    let grid = meta + 4;
    bad[grid + 24..grid + 32].copy_from_slice(&[0xFF; 8]);
    let e = ObjectPathGraph::from_payload(&bad).unwrap_err();
    assert!(e.to_string().contains("over the limit"), "{e}");
    // feature_dim 2^32 − 1.
    let mut bad = p;
    bad[meta..meta + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    let e = ObjectPathGraph::from_payload(&bad).unwrap_err();
    assert!(e.to_string().contains("object features"), "{e}");
}

// ---------------------------------------------------------------- wrong files and versions

#[test]
fn other_files_are_not_graph_files() {
    let e =
        ObjectPathGraph::load(&repo_file("crates/opg-sim/data/apartment.scene.json")).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("apartment.scene.json"), "{msg}");
    assert!(msg.contains("not an opg graph file"), "{msg}");
    assert!(msg.contains("scene description"), "{msg}");
    let e = ObjectPathGraph::load(&repo_file("fixtures/apartment.mcap")).unwrap_err();
    assert!(e.to_string().contains("an MCAP file"), "{e}");
    let fused = container::encode_container(Kind::Fused, 2, b"");
    let e = ObjectPathGraph::from_bytes(&fused).unwrap_err();
    assert!(
        e.to_string()
            .contains("looks like an opg fused segment file"),
        "{e}"
    );
    let e = ObjectPathGraph::from_bytes(b"").unwrap_err();
    assert!(e.to_string().contains("an empty file"), "{e}");
}

#[test]
fn a_future_version_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("future.opg");
    let payload = small().to_payload().unwrap();
    container::write_container(&path, Kind::Graph, FORMAT_VERSION + 1, &payload).unwrap();
    let e = ObjectPathGraph::load(&path).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("future.opg"), "{msg}");
    assert!(
        msg.contains(&format!(
            "opg graph file (.opg) written by a newer opg: version {}, this build reads {FORMAT_VERSION}; upgrade opg",
            FORMAT_VERSION + 1
        )),
        "{msg}"
    );
    let e = ObjectPathGraph::from_bytes(&container::encode_container(Kind::Graph, 0, &payload))
        .unwrap_err();
    assert!(e.to_string().contains("older than this build reads"), "{e}");
}

// ---------------------------------------------------------------- limits and atomicity

#[test]
fn an_oversized_file_is_refused_before_reading() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("huge.opg");
    let f = std::fs::File::create(&path).unwrap();
    f.set_len(64 << 30).unwrap();
    drop(f);
    let t = std::time::Instant::now();
    let e = ObjectPathGraph::load(&path).unwrap_err();
    assert!(t.elapsed().as_secs_f64() < 1.0);
    let msg = e.to_string();
    assert!(msg.contains("huge.opg"), "{msg}");
    assert!(msg.contains("over the 4294967296-byte limit"), "{msg}");
    assert!(matches!(
        e,
        GraphError::Container(ContainerError::TooLarge { size_bytes, .. }) if size_bytes == 64 << 30
    ));
    let path = dir.path().join("ok.opg");
    let g = small();
    g.save(&path).unwrap();
    let size = std::fs::metadata(&path).unwrap().len();
    assert!(matches!(
        ObjectPathGraph::load_with_limit(&path, size - 1).unwrap_err(),
        GraphError::Container(ContainerError::TooLarge { .. })
    ));
    let (back, version) = ObjectPathGraph::load_with_limit(&path, size).unwrap();
    assert_eq!((back, version), (g, FORMAT_VERSION));
}

#[test]
fn a_failing_save_leaves_the_existing_file_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("map.opg");
    let good = small();
    good.save(&path).unwrap();
    let before = std::fs::read(&path).unwrap();

    // A graph the format refuses: nothing is written.
    let mut bad = example_graph();
    bad.path.edges[3].length_m = f64::NAN;
    let e = bad.save(&path).unwrap_err();
    assert!(
        e.to_string()
            .contains("edge 3: length_m = NaN is not finite"),
        "{e}"
    );
    assert_eq!(std::fs::read(&path).unwrap(), before);

    // A write that fails at the rename (the target is a directory): the error names the path
    // and no temporary file is left behind.
    let target = dir.path().join("a-directory.opg");
    std::fs::create_dir(&target).unwrap();
    let e = good.save(&target).unwrap_err();
    assert!(
        matches!(e, GraphError::Container(ContainerError::Io { .. })),
        "{e}"
    );
    assert!(e.to_string().contains("a-directory.opg"), "{e}");
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
    assert_eq!(ObjectPathGraph::load(&path).unwrap(), good);
}

// ---------------------------------------------------------------- validation

fn invalid(edit: impl FnOnce(&mut ObjectPathGraph)) -> InvalidGraph {
    let mut g = small();
    edit(&mut g);
    match g.validate() {
        Err(e) => {
            match g.to_bytes() {
                // Compared as text: a NaN in the error is not equal to itself.
                Err(GraphError::Invalid(e2)) => assert_eq!(e2.to_string(), e.to_string()),
                other => panic!("to_bytes accepted an invalid graph: {other:?}"),
            }
            e
        }
        Ok(()) => panic!("accepted"),
    }
}

#[test]
fn validation_failures_are_named() {
    let cases: Vec<(InvalidGraph, &str)> = vec![
        (
            invalid(|g| g.meta.build_config_json = "{oops".into()),
            "meta.build_config_json is not valid JSON",
        ),
        (
            invalid(|g| g.scene.grid.spec.resolution_m = 0.0),
            "grid: resolution_m = 0 must be above 0",
        ),
        (
            invalid(|g| {
                g.scene.grid.cells.pop();
            }),
            "grid.cells has 23 entries, expected 24",
        ),
        (
            invalid(|g| g.scene.room_of_cell[4] = Some(RoomId(9))),
            "room_of_cell[4]: room 9 does not exist (the graph has 2)",
        ),
        (
            invalid(|g| g.scene.rooms[1].id = RoomId(0)),
            "room at position 1 has id 0",
        ),
        (
            invalid(|g| g.scene.rooms[0].label_score = 1.5),
            "room 0: label_score = 1.5 is outside [0, 1]",
        ),
        (
            invalid(|g| g.scene.doorways[0].rooms = [RoomId(1), RoomId(0)]),
            "doorway at position 0",
        ),
        (
            invalid(|g| {
                // A third room, and a doorway to it listed before the (0, 1) one.
                let mut r = g.scene.rooms[1].clone();
                r.id = RoomId(2);
                g.scene.rooms.push(r);
                let mut d = g.scene.doorways[0].clone();
                d.rooms = [RoomId(0), RoomId(2)];
                g.scene.doorways.insert(0, d);
            }),
            "doorway at position 1 is rooms (0, 1), not after rooms (0, 2): doorways are sorted by room pair",
        ),
        (
            invalid(|g| {
                g.scene.objects[3].feature.pop();
            }),
            "object 3: feature has 7 values, the graph's feature_dim is 8",
        ),
        (
            invalid(|g| g.scene.objects[2].feature[1] = f32::NAN),
            "object 2: feature = NaN is not finite",
        ),
        (
            invalid(|g| g.scene.objects[1].bbox_min[2] = 9.0),
            "object 1: bbox_min[2] = 9",
        ),
        (
            invalid(|g| g.scene.objects[1].room = Some(RoomId(5))),
            "object 1 room: room 5 does not exist",
        ),
        (
            invalid(|g| g.scene.objects[1].supporters = vec![(ObjectId(4), SupportKind::On)]),
            "object 1: supporter 4 is a regular object, not a supporter",
        ),
        (
            invalid(|g| g.scene.objects[0].supporters = vec![(ObjectId(2), SupportKind::On)]),
            "object 0: supporter 2 is listed, but a supporter has no supporters",
        ),
        (
            invalid(|g| {
                g.scene.objects[1]
                    .supporters
                    .push((ObjectId(0), SupportKind::NextTo))
            }),
            "object 1: supporter 0 is listed twice",
        ),
        (
            invalid(|g| g.scene.objects[1].supporters = vec![(ObjectId(40), SupportKind::On)]),
            "object 1 supporters[0]: object 40 does not exist (the graph has 8)",
        ),
        (
            invalid(|g| g.scene.relations.swap(0, 1)),
            "relations are strictly sorted by (subject, object, label)",
        ),
        (
            invalid(|g| g.scene.relations[0].object = ObjectId(1)),
            "relation at position 0 relates object 1 to itself",
        ),
        (
            invalid(|g| g.path.nodes[4].id = NavNodeId(5)),
            "nav node at position 4 has id 5",
        ),
        (
            invalid(|g| g.path.nodes[2].position_xy_m[1] = f64::INFINITY),
            "nav node 2: position_xy_m[1] = inf is not finite",
        ),
        (
            invalid(|g| g.path.nodes[0].snapshot[1].bearing_rad = 7.0),
            "nav node 0 snapshot: keypoint 1",
        ),
        (
            invalid(|g| g.path.nodes[0].snapshot[0].object = Some(ObjectId(99))),
            "nav node 0 snapshot[0]: object 99 does not exist",
        ),
        (
            invalid(|g| {
                let e = &mut g.path.edges[2];
                std::mem::swap(&mut e.a, &mut e.b);
            }),
            "edge at position 2 is (3, 2); an edge must have a < b",
        ),
        (
            invalid(|g| g.path.edges.swap(1, 2)),
            "edges are strictly sorted by (a, b), no duplicates",
        ),
        (
            invalid(|g| g.path.edges[7].b = NavNodeId(70)),
            "edge 7: nav node 70 does not exist (the graph has 7)",
        ),
        (
            invalid(|g| g.path.edges[0].length_m = -1.0),
            "edge 0: length_m = -1 is negative",
        ),
        (
            invalid(|g| {
                g.path.object_goals.pop();
            }),
            "object_goals has 7 entries, expected 8",
        ),
        (
            invalid(|g| g.path.object_goals[3] = Some(NavNodeId(7))),
            "object_goals[3]: nav node 7 does not exist (the graph has 7)",
        ),
    ];
    for (e, expected) in cases {
        assert!(e.to_string().contains(expected), "{e} ≠ {expected}");
    }
}

#[test]
fn two_doorways_between_the_same_rooms_are_valid_and_round_trip() {
    // One doorway per passage: two doors between the same rooms are two doorways.
    let mut g = small();
    let mut d = g.scene.doorways[0].clone();
    d.center_xy_m[0] += 1.0;
    g.scene.doorways.push(d);
    g.validate().unwrap();
    let bytes = g.to_bytes().unwrap();
    assert_eq!(ObjectPathGraph::from_bytes(&bytes).unwrap(), g);
}

#[test]
fn load_validates_what_it_decodes() {
    // An invalid graph behind a valid container (as a buggy or foreign writer might make):
    // load names the file and the problem.
    let g = small();
    let mut payload = g.to_payload().unwrap();
    let edges_at = payload.len() - 4 * g.scene.objects.len() - 16 * g.path.edges.len();
    // Edge 0 becomes (0, 0).
    payload[edges_at + 4..edges_at + 8].copy_from_slice(&0u32.to_le_bytes());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad-edge.opg");
    container::write_container(&path, Kind::Graph, FORMAT_VERSION, &payload).unwrap();
    let e = ObjectPathGraph::load(&path).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("bad-edge.opg"), "{msg}");
    assert!(msg.contains("edge at position 0 is (0, 0)"), "{msg}");
    assert!(matches!(
        e.root(),
        GraphError::Invalid(InvalidGraph::EdgeEnds { position: 0, .. })
    ));
}

// ---------------------------------------------------------------- measurement

/// `cargo test --release -p opg-core --test graph_file -- --ignored --nocapture measure`
#[test]
#[ignore = "timing; run with --release"]
fn measure_save_and_load() {
    let dir = tempfile::tempdir().unwrap();
    let g = synthetic_graph(1500, 512, 1);
    let path = dir.path().join("m.opg");
    g.save(&path).unwrap();
    let reps = 20;
    let t = std::time::Instant::now();
    for _ in 0..reps {
        let back = ObjectPathGraph::load(&path).unwrap();
        assert_eq!(back.scene.objects.len(), 1500);
    }
    let load_ms = t.elapsed().as_secs_f64() * 1e3 / reps as f64;
    println!(
        "1500 objects × 512-d, {} nodes, {:.2} MB: load {load_ms:.2} ms",
        g.path.nodes.len(),
        std::fs::metadata(&path).unwrap().len() as f64 / 1e6
    );
}
