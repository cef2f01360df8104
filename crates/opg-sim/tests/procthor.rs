//! Import of the five bundled ProcTHOR houses (`fixtures/procthor/houses/`): validity, counts,
//! frames (yaw sign, footprints inside rooms), doors, support relations, round trip and bad input.

use opg_core::geometry::{
    point_in_polygon, point_polygon_boundary_distance, segment_intersection_t,
};
use opg_sim::world::procthor::{
    AssetDatabase, ImportError, ImportReport, bundled_assets, category_for_object_type,
    import_procthor,
};
use opg_sim::world::{Object, Relation, Scene};
use serde_json::Value;
use std::path::PathBuf;

const HOUSES: [&str; 5] = [
    "house_3703",
    "procthor_143",
    "procthor_746",
    "procthor_train_1",
    "train_4",
];

fn house_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/procthor/houses")
        .join(format!("{name}.json"))
}

fn house_bytes(name: &str) -> Vec<u8> {
    std::fs::read(house_path(name)).expect("bundled house is readable")
}

fn import(name: &str) -> (Scene, ImportReport) {
    let db = bundled_assets().expect("bundled asset database loads");
    import_procthor(&house_bytes(name), db, name).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn flat_objects(v: &Value) -> Vec<&Value> {
    fn go<'a>(objs: &'a Value, out: &mut Vec<&'a Value>) {
        for o in objs.as_array().into_iter().flatten() {
            out.push(o);
            go(&o["children"], out);
        }
    }
    let mut out = Vec::new();
    go(&v["objects"], &mut out);
    out
}

/// Distance from a point to the nearest edge of any room polygon.
fn boundary_distance(scene: &Scene, p: [f64; 2]) -> f64 {
    scene
        .rooms
        .iter()
        .map(|r| point_polygon_boundary_distance(p, &r.polygon))
        .fold(f64::INFINITY, f64::min)
}

/// Midpoints of the four sides of the footprint in the object frame: +x, −x, +y, −y.
fn side_midpoints(o: &Object, yaw_rad: f64) -> [[f64; 2]; 4] {
    let (s, c) = yaw_rad.sin_cos();
    let (hx, hy) = (o.size[0] / 2.0, o.size[1] / 2.0);
    [[hx, 0.0], [-hx, 0.0], [0.0, hy], [0.0, -hy]]
        .map(|[u, v]| [o.center[0] + c * u - s * v, o.center[1] + s * u + c * v])
}

#[test]
fn all_five_houses_import_validate_and_have_plausible_counts() {
    // Shared open (empty) boundaries per house, checked by reading the files.
    let expected_open = [0, 1, 0, 2, 1];
    for (name, open) in HOUSES.iter().zip(expected_open) {
        let (scene, report) = import(name);
        scene.validate().unwrap();
        let raw: Value = serde_json::from_slice(&house_bytes(name)).unwrap();
        let rooms = raw["rooms"].as_array().unwrap().len();
        let doors = raw["doors"].as_array().unwrap();
        let interior = doors
            .iter()
            .filter(|d| {
                d["room0"] != d["room1"] && !d["wall0"].as_str().unwrap().contains("exterior")
            })
            .count();
        let flat = flat_objects(&raw).len();
        assert_eq!(scene.rooms.len(), rooms, "{name}");
        assert_eq!(report.rooms, rooms, "{name}");
        assert_eq!(report.exterior_doors.len(), 1, "{name}: one front door");
        assert_eq!(report.open_boundary_doors, open, "{name}");
        assert_eq!(scene.doors.len(), interior + open, "{name}");
        assert_eq!(report.doors, scene.doors.len());
        assert_eq!(
            scene.objects.len() + report.skipped_objects.len(),
            flat,
            "{name}"
        );
        assert_eq!(report.objects, scene.objects.len());
        assert!(
            report.skipped_objects.is_empty(),
            "{name}: {:?}",
            report.skipped_objects
        );
        assert_eq!(report.walls, scene.walls.len());
        assert!(
            scene.walls.len() >= rooms * 3,
            "{name}: {} walls",
            scene.walls.len()
        );
        for (i, r) in scene.rooms.iter().enumerate() {
            assert_eq!(r.id as usize, i);
        }
        for (i, o) in scene.objects.iter().enumerate() {
            assert_eq!(o.id as usize, i);
        }
        assert!(scene.wall_height_m > 2.0 && scene.wall_height_m < 5.0);
        eprintln!("{name}: {report:?}");
    }
}

#[test]
fn import_is_deterministic_and_round_trips() {
    for name in HOUSES {
        let (a, _) = import(name);
        let (b, _) = import(name);
        assert_eq!(a.to_json(), b.to_json(), "{name}");
        let back = Scene::from_json(&a.to_json()).unwrap();
        assert_eq!(back, a, "{name}");
    }
}

#[test]
fn room_types_are_lower_case_words() {
    let (scene, _) = import("procthor_train_1");
    let types: Vec<&str> = scene.rooms.iter().map(|r| r.room_type.as_str()).collect();
    assert_eq!(types[0], "kitchen");
    assert_eq!(types[1], "living room");
    assert!(
        types
            .iter()
            .all(|t| ["kitchen", "living room", "bedroom", "bathroom"].contains(t))
    );
}

#[test]
fn every_object_type_maps_to_a_minilm_phrase() {
    let db = bundled_assets().unwrap();
    let table = opg_core::query::bundled::minilm();
    let mut types = std::collections::BTreeSet::new();
    for name in HOUSES {
        let raw: Value = serde_json::from_slice(&house_bytes(name)).unwrap();
        for o in flat_objects(&raw) {
            let info = db.get(o["assetId"].as_str().unwrap()).unwrap();
            types.insert(info.object_type.clone());
        }
    }
    assert!(types.len() > 50, "{} object types", types.len());
    let missing: Vec<String> = types
        .iter()
        .map(|t| (t, category_for_object_type(t)))
        .filter(|(_, c)| table.get(c).is_none())
        .map(|(t, c)| format!("{t} → {c}"))
        .collect();
    assert!(missing.is_empty(), "not in the MiniLM table: {missing:?}");
    // And the importer uses exactly those categories.
    let (scene, _) = import("house_3703");
    assert!(
        scene
            .objects
            .iter()
            .all(|o| table.get(&o.category).is_some())
    );
}

/// The yaw sign: an asset's back is its local −z (our local −y). Paintings hang with the back on
/// the wall, so the −y side must be the one nearest a room boundary; with the opposite sign the
/// 90°/270° paintings would face the wall.
#[test]
fn yaw_puts_backs_against_walls() {
    let mut paintings = 0;
    let (mut back, mut flipped_back, mut near) = (0, 0, 0);
    for name in HOUSES {
        let (scene, _) = import(name);
        for o in &scene.objects {
            let nearest = |yaw: f64| {
                let d = side_midpoints(o, yaw).map(|p| boundary_distance(&scene, p));
                let k = (0..4).min_by(|&a, &b| d[a].total_cmp(&d[b])).unwrap();
                (k, d[k])
            };
            let (k, d) = nearest(o.yaw_rad);
            if o.category == "painting" {
                paintings += 1;
                assert_eq!(k, 3, "{name}: painting {} back is not on the wall", o.id);
                assert!(d < 0.05, "{name}: painting {} is {d} m off the wall", o.id);
            }
            if o.support.is_none() && d < 0.1 && o.category != "painting" {
                near += 1;
                back += usize::from(k == 3);
                flipped_back += usize::from(nearest(-o.yaw_rad).0 == 3);
            }
        }
    }
    eprintln!(
        "{paintings} paintings; wall-side objects: {back} of {near} back to the wall, {flipped_back} with the sign flipped"
    );
    assert!(paintings >= 40, "{paintings} paintings");
    // Wall-side furniture: mostly back to the wall (tables and plants have no back).
    assert!(back * 10 >= near * 7, "{back} of {near} backs to the wall");
    assert!(
        flipped_back < back,
        "flipped sign: {flipped_back}, ours: {back}"
    );
}

/// Footprints of large furniture lie inside their room and cross no wall (size axes and yaw).
#[test]
fn furniture_footprints_lie_in_their_rooms() {
    let big = [
        "bed",
        "sofa",
        "countertop",
        "dresser",
        "fridge",
        "tv stand",
        "dining table",
        "armchair",
        "desk",
        "shelving unit",
        "toilet",
    ];
    let mut checked = 0;
    for name in HOUSES {
        let (scene, _) = import(name);
        for o in scene
            .objects
            .iter()
            .filter(|o| big.contains(&o.category.as_str()))
        {
            let room = scene.room(o.room).unwrap();
            let fp = o.footprint();
            for p in fp {
                assert!(
                    point_in_polygon(p, &room.polygon)
                        || point_polygon_boundary_distance(p, &room.polygon) < 0.05,
                    "{name}: {} {} corner {p:?} outside room {}",
                    o.category,
                    o.id,
                    o.room
                );
            }
            // Shrink by 3 cm so that a box touching a wall does not count as crossing it.
            let (c, shrink) = ([o.center[0], o.center[1]], 0.03);
            let inner = fp.map(|p| {
                let d = [p[0] - c[0], p[1] - c[1]];
                let l = (d[0] * d[0] + d[1] * d[1]).sqrt();
                [p[0] - d[0] / l * shrink, p[1] - d[1] / l * shrink]
            });
            for w in &scene.walls {
                for i in 0..4 {
                    assert!(
                        segment_intersection_t(inner[i], inner[(i + 1) % 4], w.start, w.end)
                            .is_none(),
                        "{name}: {} {} crosses wall {}",
                        o.category,
                        o.id,
                        w.id
                    );
                }
            }
            checked += 1;
        }
    }
    assert!(checked >= 40, "{checked} pieces checked");
}

#[test]
fn doors_are_gaps_in_walls_on_shared_boundaries() {
    for name in HOUSES {
        let (scene, _) = import(name);
        for d in &scene.doors {
            // The opening is free: no wall passes within 2 cm of its centre or its ends.
            let near_wall = |p: [f64; 2]| {
                scene
                    .walls
                    .iter()
                    .any(|w| opg_core::geometry::point_segment_distance(p, w.start, w.end) < 0.02)
            };
            assert!(
                !near_wall(d.position),
                "{name}: door {} is walled over",
                d.id
            );
            // On the boundary of both rooms.
            for r in &d.rooms {
                let poly = &scene.room(*r).unwrap().polygon;
                let dist = point_polygon_boundary_distance(d.position, poly);
                assert!(
                    dist < 0.02,
                    "{name}: door {} is {dist} m from room {r}",
                    d.id
                );
            }
            assert!(
                d.width_m > 0.7 && d.width_m < 10.0,
                "{name}: door {} width {}",
                d.id,
                d.width_m
            );
        }
        // The walls still enclose: with doors as the only gaps, total wall length is most of the
        // boundary length.
        let wall_len: f64 = scene
            .walls
            .iter()
            .map(|w| ((w.end[0] - w.start[0]).powi(2) + (w.end[1] - w.start[1]).powi(2)).sqrt())
            .sum();
        assert!(wall_len > 10.0, "{name}: {wall_len} m of wall");
    }
}

#[test]
fn door_gap_follows_wall0_start() {
    // procthor_746 door|6|7 (0.0.1): wall0 runs from (8.678, 6.508) to (8.678, 13.017) in
    // ProcTHOR, boundingBox x 4.186..6.096 → gap centre (8.678, 6.508 + 5.141).
    let (scene, _) = import("procthor_746");
    let d = scene
        .doors
        .iter()
        .find(|d| (d.position[0] - 8.678).abs() < 1e-3)
        .expect("door on x = 8.678");
    assert!(
        (d.position[1] - (6.508 + 5.1408)).abs() < 1e-3,
        "{:?}",
        d.position
    );
    assert!((d.width_m - 1.9103).abs() < 1e-3);
    // house_3703 door|2|3 (1.0.0): wall0 from (1.884, 5.652) to (1.884, 1.884), hole x
    // 1.660..3.626 → centre z = 5.652 − 2.643.
    let (scene, _) = import("house_3703");
    assert_eq!(scene.doors.len(), 1);
    let d = &scene.doors[0];
    assert!((d.position[0] - 1.884).abs() < 1e-3);
    assert!(
        (d.position[1] - (5.652 - 2.6430)).abs() < 1e-3,
        "{:?}",
        d.position
    );
}

#[test]
fn children_have_parents_and_on_children_sit_on_top() {
    let seats = [
        "sofa", "bed", "armchair", "chair", "stool", "ottoman", "dog bed",
    ];
    let mut counts = std::collections::BTreeMap::new();
    for name in HOUSES {
        let (scene, _) = import(name);
        let raw: Value = serde_json::from_slice(&house_bytes(name)).unwrap();
        let children = flat_objects(&raw).len() - raw["objects"].as_array().unwrap().len();
        let supported = scene.objects.iter().filter(|o| o.support.is_some()).count();
        assert_eq!(supported, children, "{name}");
        for o in &scene.objects {
            let Some(s) = o.support else { continue };
            assert!(s.parent < o.id, "{name}: parent listed before the child");
            let p = scene.object(s.parent).unwrap();
            *counts.entry(s.relation).or_insert(0) += 1;
            if s.relation == Relation::NextTo {
                eprintln!(
                    "{name}: {} {} next to {} {}",
                    o.category, o.id, p.category, p.id
                );
            }
            let bottom = o.center[2] - o.size[2] / 2.0;
            if s.relation == Relation::On && !seats.contains(&p.category.as_str()) {
                assert!(
                    (bottom - p.top_z()).abs() < 0.07,
                    "{name}: {} {} is {} m off the top of {} {}",
                    o.category,
                    o.id,
                    bottom - p.top_z(),
                    p.category,
                    p.id
                );
            }
            if s.relation == Relation::Inside {
                assert!(bottom < p.top_z() && bottom >= p.center[2] - p.size[2] / 2.0 - 0.05);
            }
        }
    }
    eprintln!("relations: {counts:?}");
    let on = counts.get(&Relation::On).copied().unwrap_or(0);
    let inside = counts.get(&Relation::Inside).copied().unwrap_or(0);
    let next_to = counts.get(&Relation::NextTo).copied().unwrap_or(0);
    assert!(on > 100 && inside > 10, "{counts:?}");
    assert!(next_to * 10 < on + inside, "{counts:?}");
}

#[test]
fn colour_captions_only_where_a_colour_is_given() {
    let (scene, _) = import("procthor_143");
    let raw: Value = serde_json::from_slice(&house_bytes("procthor_143")).unwrap();
    let coloured = flat_objects(&raw)
        .iter()
        .filter(|o| o["color"].is_object())
        .count();
    let captions_with_colour = scene
        .objects
        .iter()
        .filter(|o| o.caption.split(' ').count() > o.category.split(' ').count() + 1)
        .count();
    assert_eq!(captions_with_colour, coloured);
    assert!(coloured > 0);
    assert!(
        scene
            .objects
            .iter()
            .all(|o| o.caption.ends_with(&o.category))
    );
}

// ---------------------------------------------------------------------------------------------
// Bad input.

fn expect_err(bytes: &[u8]) -> ImportError {
    import_procthor(bytes, bundled_assets().unwrap(), "bad").expect_err("must fail")
}

#[test]
fn truncated_and_garbage_input_is_an_error_not_a_panic() {
    let bytes = house_bytes("house_3703");
    for cut in (0..bytes.len()).step_by(97) {
        let _ = import_procthor(&bytes[..cut], bundled_assets().unwrap(), "cut");
    }
    assert!(matches!(
        expect_err(&bytes[..bytes.len() / 2]),
        ImportError::HouseJson { .. }
    ));
    assert!(matches!(
        expect_err(b"not json"),
        ImportError::HouseJson { .. }
    ));
    assert!(matches!(expect_err(b"[]"), ImportError::HouseJson { .. }));
}

fn edited(name: &str, edit: impl FnOnce(&mut Value)) -> Vec<u8> {
    let mut v: Value = serde_json::from_slice(&house_bytes(name)).unwrap();
    edit(&mut v);
    serde_json::to_vec(&v).unwrap()
}

#[test]
fn wrong_types_name_the_field() {
    let e = expect_err(&edited("procthor_746", |v| {
        v["objects"][2]["position"]["x"] = Value::String("far".into());
    }));
    let msg = e.to_string();
    assert!(msg.contains("objects[2].position.x"), "{msg}");
    let e = expect_err(&edited("house_3703", |v| {
        v["rooms"][1]["floorPolygon"] = Value::from(3);
    }));
    assert!(e.to_string().contains("rooms[1].floorPolygon"), "{e}");
}

#[test]
fn unknown_schema_no_rooms_unknown_asset() {
    let e = expect_err(&edited("house_3703", |v| {
        v["metadata"]["schema"] = "9.9.9".into()
    }));
    assert!(
        matches!(&e, ImportError::UnknownSchema { found: Some(s) } if s == "9.9.9"),
        "{e}"
    );
    let e = expect_err(&edited("house_3703", |v| {
        v.as_object_mut().unwrap().remove("metadata");
    }));
    assert!(matches!(e, ImportError::UnknownSchema { found: None }));
    let e = expect_err(&edited("house_3703", |v| v["rooms"] = Value::Array(vec![])));
    assert!(matches!(e, ImportError::NoRooms), "{e}");
    let e = expect_err(&edited("train_4", |v| {
        v["objects"][0]["children"][0]["assetId"] = "No_Such_Asset".into();
    }));
    let msg = e.to_string();
    assert!(
        msg.contains("No_Such_Asset") && msg.contains("objects[0].children[0].assetId"),
        "{msg}"
    );
    let e = expect_err(&edited("train_4", |v| {
        v["doors"][0]["wall0"] = "wall|nowhere".into();
    }));
    assert!(e.to_string().contains("doors[0].wall0"), "{e}");
}

#[test]
fn object_outside_every_room_is_skipped_with_its_children() {
    let bytes = edited("train_4", |v| {
        v["objects"][0]["position"]["x"] = Value::from(100.0);
    });
    let raw: Value = serde_json::from_slice(&bytes).unwrap();
    let kids = raw["objects"][0]["children"].as_array().unwrap().len();
    let (scene, report) = import_procthor(&bytes, bundled_assets().unwrap(), "t").unwrap();
    assert_eq!(
        report.skipped_objects.len(),
        1 + kids,
        "{:?}",
        report.skipped_objects
    );
    assert!(report.skipped_objects[0].contains("in no room"));
    assert_eq!(scene.objects.len() + 1 + kids, flat_objects(&raw).len());
}

#[test]
fn asset_database_errors() {
    let e = AssetDatabase::from_json(br#"{"Apple": [{"assetId": "A", "objectType": "Apple"}]}"#)
        .unwrap_err();
    assert!(e.to_string().contains("Apple[0]"), "{e}");
    let e = AssetDatabase::from_json(
        br#"{"Apple": [{"assetId": "A", "objectType": "Apple", "boundingBox": {"x": 0, "y": 1, "z": 1}}]}"#,
    )
    .unwrap_err();
    assert!(matches!(e, ImportError::InvalidAsset { .. }), "{e}");
    let db = AssetDatabase::from_json(
        br#"{"Apple": [{"assetId": "A", "objectType": "Apple", "boundingBox": {"x": 0.1, "y": 0.2, "z": 0.3}, "split": "train"}]}"#,
    )
    .unwrap();
    assert_eq!(db.len(), 1);
    assert_eq!(db.get("A").unwrap().size_unity_m, [0.1, 0.2, 0.3]);
    assert!(bundled_assets().unwrap().len() > 1000);
}

#[test]
fn bundled_houses_are_what_the_importer_makes() {
    // `crates/opg-sim/data/<house>.scene.json` is `opg world import-procthor` of the house in
    // `fixtures/procthor/houses/` (scripts/regen-fixtures): a changed importer must regenerate it.
    for (name, bundled) in opg_sim::fixtures::PROCTHOR_HOUSES_JSON {
        let (scene, _) = import(name);
        assert!(
            scene.to_json() == bundled,
            "crates/opg-sim/data/{name}.scene.json is stale: run scripts/regen-fixtures"
        );
    }
}

#[test]
fn bundled_houses_load_with_rooms_doors_and_supports() {
    let houses = opg_sim::fixtures::procthor_houses().unwrap();
    let names: Vec<&str> = houses.iter().map(|(n, _)| *n).collect();
    assert_eq!(
        names,
        HOUSES.map(|h| format!("procthor:{h}")),
        "all five, in a fixed order"
    );
    for (name, scene) in &houses {
        scene.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(
            scene.rooms.len() >= 2,
            "{name}: {} rooms",
            scene.rooms.len()
        );
        assert!(!scene.doors.is_empty(), "{name}: no doors");
        for d in &scene.doors {
            assert_eq!(d.rooms.len(), 2, "{name}: door {}", d.id);
            assert_ne!(d.rooms[0], d.rooms[1], "{name}: door {}", d.id);
            for r in &d.rooms {
                assert!(scene.room(*r).is_some(), "{name}: door {} room {r}", d.id);
            }
        }
        let supported: Vec<&Object> = scene
            .objects
            .iter()
            .filter(|o| o.support.is_some())
            .collect();
        assert!(!supported.is_empty(), "{name}: no object rests on another");
        assert!(
            scene.objects.iter().any(|o| o.support.is_none()),
            "{name}: no supporters"
        );
        for o in supported {
            let parent = o.support.unwrap().parent;
            let p = scene
                .object(parent)
                .unwrap_or_else(|| panic!("{name}: object {} has no parent {parent}", o.id));
            assert_eq!(p.room, o.room, "{name}: object {} and its parent", o.id);
        }
        // Every room can be reached from every other through doors.
        let mut seen = vec![false; scene.rooms.len()];
        let mut stack = vec![0u32];
        while let Some(r) = stack.pop() {
            if std::mem::replace(&mut seen[r as usize], true) {
                continue;
            }
            for d in scene.doors.iter().filter(|d| d.rooms.contains(&r)) {
                stack.extend(d.rooms.iter().filter(|x| **x != r));
            }
        }
        assert!(seen.iter().all(|s| *s), "{name}: rooms not joined by doors");
    }
}

#[test]
fn bundled_houses_can_be_explored_and_recorded() {
    use opg_sim::record::{RecordConfig, record_scene};
    let dir = tempfile::tempdir().unwrap();
    let started = std::time::Instant::now();
    for (name, scene) in opg_sim::fixtures::procthor_houses().unwrap() {
        let cfg = RecordConfig {
            frame_stride: 30,
            ..Default::default()
        };
        let path = dir.path().join(format!("{}.mcap", name.replace(':', "_")));
        let t = std::time::Instant::now();
        let out = record_scene(
            &scene,
            &cfg,
            &path,
            &opg_core::recording::WriteOptions::default(),
            &|_, _| {},
        )
        .unwrap_or_else(|e| panic!("{name}: {e}"));
        eprintln!(
            "{name}: {} frames, {:.1} m, {}/{} rooms in {:?}",
            out.summary.frames,
            out.path_length_m,
            out.rooms_visited,
            out.rooms,
            t.elapsed()
        );
        // At least a turn in each room: 36 poses a turn, every 30th kept.
        assert!(
            out.summary.frames >= 2 * out.rooms as u64,
            "{name}: {} frames",
            out.summary.frames
        );
        assert!(out.summary.detections > 0, "{name}: nothing detected");
        assert_eq!(
            out.rooms_visited, out.rooms,
            "{name}: a room was not entered"
        );
        assert!(std::fs::metadata(&path).unwrap().len() > 10_000, "{name}");
    }
    eprintln!("five houses recorded in {:?}", started.elapsed());
}
