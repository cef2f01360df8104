//! The scene format: round trip and every rejection names its field.

use opg_sim::world::generate::{GenerateConfig, generate_apartment};
use opg_sim::world::{Scene, SceneError};

fn sample() -> Scene {
    generate_apartment(11, &GenerateConfig::default()).unwrap()
}

/// Edits the JSON of a valid scene and returns the error of loading it.
fn reject(edit: impl FnOnce(&mut serde_json::Value)) -> SceneError {
    let mut v: serde_json::Value = serde_json::from_slice(&sample().to_json()).unwrap();
    edit(&mut v);
    let bytes = serde_json::to_vec(&v).unwrap();
    Scene::from_json(&bytes).expect_err("the edited scene must be rejected")
}

#[test]
fn round_trip_through_file_is_exact() {
    let s = sample();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a.scene.json");
    s.save(&p).unwrap();
    let back = Scene::load(&p).unwrap();
    assert_eq!(back, s);
    assert_eq!(
        back.to_json(),
        std::fs::read(&p).unwrap(),
        "saving again gives the same bytes"
    );
}

#[test]
fn missing_field_is_named() {
    let e = reject(|v| {
        v["objects"][3].as_object_mut().unwrap().remove("center");
    });
    assert!(
        e.to_string().contains("objects[3]") && e.to_string().contains("center"),
        "{e}"
    );
}

#[test]
fn nan_is_rejected_with_its_field() {
    // JSON has no NaN; Python's json.dump writes the bare word, which must fail on that field.
    let text = String::from_utf8(sample().to_json()).unwrap();
    let needle = "\"yaw_rad\":";
    let at = text.find(needle).unwrap() + needle.len();
    let end = at + text[at..].find([',', '}']).unwrap();
    let bad = format!("{}NaN{}", &text[..at], &text[end..]);
    let e = Scene::from_json(bad.as_bytes()).unwrap_err();
    assert_eq!(e.field(), Some("objects[0].yaw_rad"), "{e}");

    // And a non-finite value built in code is caught by validate().
    let mut s = sample();
    s.walls[2].thickness_m = f64::NAN;
    let e = s.validate().unwrap_err();
    assert_eq!(e.field(), Some("walls[2].thickness_m"), "{e}");
}

#[test]
fn unknown_version_is_rejected() {
    let e = reject(|v| v["version"] = 2.into());
    assert_eq!(e.field(), Some("version"));
    assert!(e.to_string().contains("unknown version 2"), "{e}");
}

#[test]
fn wrong_format_is_rejected() {
    let e = reject(|v| v["format"] = "opg.graph".into());
    assert_eq!(e.field(), Some("format"), "{e}");
}

#[test]
fn duplicate_ids_are_rejected() {
    let e = reject(|v| v["objects"][5]["id"] = v["objects"][2]["id"].clone());
    assert_eq!(e.field(), Some("objects[5].id"), "{e}");
    assert!(e.to_string().contains("duplicate object id"), "{e}");
    let e = reject(|v| v["rooms"][1]["id"] = v["rooms"][0]["id"].clone());
    assert_eq!(e.field(), Some("rooms[1].id"), "{e}");
}

#[test]
fn door_joining_no_rooms_is_rejected() {
    let e = reject(|v| v["doors"][0]["rooms"] = serde_json::json!([]));
    assert_eq!(e.field(), Some("doors[0].rooms"), "{e}");
    assert!(e.to_string().contains("joins no rooms"), "{e}");
    let e = reject(|v| v["doors"][0]["rooms"][1] = 999.into());
    assert_eq!(e.field(), Some("doors[0].rooms[1]"), "{e}");
    let e = reject(|v| v["doors"][0]["position"] = serde_json::json!([500.0, 500.0]));
    assert_eq!(e.field(), Some("doors[0].position"), "{e}");
}

#[test]
fn object_outside_every_room_is_rejected() {
    let e = reject(|v| v["objects"][4]["center"] = serde_json::json!([-50.0, -50.0, 0.5]));
    assert_eq!(e.field(), Some("objects[4].center"), "{e}");
    assert!(e.to_string().contains("outside every room"), "{e}");
}

#[test]
fn support_cycles_and_dangling_parents_are_rejected() {
    let e = reject(|v| {
        v["objects"][0]["support"] = serde_json::json!({"parent": 9999, "relation": "on"})
    });
    assert_eq!(e.field(), Some("objects[0].support.parent"), "{e}");
    let e = reject(|v| {
        let id = v["objects"][0]["id"].clone();
        v["objects"][0]["support"] = serde_json::json!({"parent": id, "relation": "on"});
    });
    assert!(e.to_string().contains("supports itself"), "{e}");
    let e = reject(|v| {
        v["objects"][0]["support"] = serde_json::json!({"parent": 1, "relation": "beside"})
    });
    assert_eq!(e.field(), Some("objects[0].support.relation"), "{e}");
}

#[test]
fn unknown_fields_and_garbage_are_rejected() {
    let e = reject(|v| v["rooms"][0]["colour"] = "red".into());
    assert!(e.to_string().contains("colour"), "{e}");
    assert!(Scene::from_json(b"{\"format\": \"opg.scene\", \"vers").is_err());
    assert!(Scene::from_json(b"").is_err());
    assert!(Scene::from_json(&[0xff, 0xfe, 0x00]).is_err());
}

#[test]
fn load_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.scene.json");
    std::fs::write(&p, b"{}").unwrap();
    let e = Scene::load(&p).unwrap_err();
    assert!(e.to_string().contains("bad.scene.json"), "{e}");
    let e = Scene::load(&dir.path().join("missing.json")).unwrap_err();
    assert!(matches!(e, SceneError::Io { .. }), "{e}");
}
