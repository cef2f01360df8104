//! The renderer against analytic depths, occlusion and back-projection.

use super::*;
use crate::sensors::{CameraMount, world_from_camera};
use crate::world::{Door, Object, Room, Wall};
use nalgebra::{Point3, Vector3};
use opg_core::geometry::Pose2;

/// A level camera (no pitch) 1.2 m above the floor at `(x, y)` facing `yaw_rad`.
fn level_camera(x: f64, y: f64, yaw_rad: f64) -> Isometry3<f64> {
    let mount = CameraMount {
        height_m: 1.2,
        forward_m: 0.0,
        pitch_down_rad: 0.0,
    };
    world_from_camera(&Pose2::new(x, y, yaw_rad), &mount)
}

/// A small image with the principal point on a pixel centre: pixel (32, 24) is the optical
/// axis.
fn small_intrinsics() -> CameraIntrinsics {
    CameraIntrinsics {
        width: 64,
        height: 48,
        fx: 40.0,
        fy: 40.0,
        cx: 32.0,
        cy: 24.0,
    }
}

fn object(id: u32, category: &str, center: [f64; 3], size: [f64; 3], room: u32) -> Object {
    Object {
        id,
        category: category.into(),
        caption: format!("a {category}"),
        center,
        size,
        yaw_rad: 0.0,
        room,
        support: None,
    }
}

fn wall(id: u32, start: [f64; 2], end: [f64; 2]) -> Wall {
    Wall {
        id,
        start,
        end,
        thickness_m: 0.1,
    }
}

/// Two 4 m × 4 m rooms (x ∈ [0, 4] and [4, 8], y ∈ [0, 4]) behind 0.1 m walls on their
/// boundaries, joined by a door gap at y ∈ [3, 4] in the wall x = 4.
fn two_rooms() -> Scene {
    let mut s = Scene::new("two-rooms", "test");
    s.rooms = vec![
        Room {
            id: 0,
            room_type: "living room".into(),
            polygon: vec![[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]],
        },
        Room {
            id: 1,
            room_type: "kitchen".into(),
            polygon: vec![[4.0, 0.0], [8.0, 0.0], [8.0, 4.0], [4.0, 4.0]],
        },
    ];
    s.walls = vec![
        wall(0, [0.0, 0.0], [8.0, 0.0]),
        wall(1, [8.0, 0.0], [8.0, 4.0]),
        wall(2, [8.0, 4.0], [0.0, 4.0]),
        wall(3, [0.0, 4.0], [0.0, 0.0]),
        wall(4, [4.0, 0.0], [4.0, 3.0]),
    ];
    s.doors = vec![Door {
        id: 0,
        position: [4.0, 3.5],
        width_m: 1.0,
        rooms: vec![0, 1],
    }];
    s.validate().unwrap();
    s
}

fn render(scene: &Scene, pose: &Isometry3<f64>, k: &CameraIntrinsics) -> RgbdFrame {
    RgbdScene::new(scene, &RgbdConfig::default())
        .unwrap()
        .render(pose, k)
        .unwrap()
}

fn pixels_of(frame: &RgbdFrame, object_id: u32) -> usize {
    let label = object_label(object_id).unwrap();
    frame.labels.iter().filter(|l| **l == label).count()
}

#[test]
fn a_wall_two_metres_ahead_reads_z_depth_two_everywhere() {
    // Facing +x from x = 1.95: the inner face of the wall x = 4 (thickness 0.1) is 2 m ahead.
    let s = two_rooms();
    let k = small_intrinsics();
    let f = render(&s, &level_camera(1.95, 1.5, 0.0), &k);
    let centre = f.depth_at(32, 24).unwrap();
    assert!((centre - 2.0).abs() < 1e-5, "on the axis: {centre}");
    assert_eq!(f.label_at(32, 24), Some(BACKGROUND_LABEL));
    // 10 px off the axis the ray is 1/cos longer, but the z-depth is still 2.
    let off = f.depth_at(42, 24).unwrap();
    let ray_length = 2.0 * (1.0 + (10.0f32 / 40.0).powi(2)).sqrt();
    assert!((off - 2.0).abs() < 1e-5, "z-depth, not ray length: {off}");
    assert!((ray_length - off).abs() > 0.05);
    // The back-projected point lies on the wall face x = 3.95.
    let pose = level_camera(1.95, 1.5, 0.0);
    let p = pose * Point3::from(f.point_in_camera(42, 20, &k).unwrap());
    assert!((p.x - 3.95).abs() < 1e-4, "{p}");
}

#[test]
fn the_floor_on_the_optical_axis_is_at_height_over_sine_of_pitch() {
    let s = two_rooms();
    let k = small_intrinsics();
    let pitch = 30f64.to_radians();
    let mount = CameraMount {
        height_m: 1.2,
        forward_m: 0.0,
        pitch_down_rad: pitch,
    };
    let pose = world_from_camera(&Pose2::new(0.5, 2.0, 0.0), &mount);
    let f = render(&s, &pose, &k);
    let z = f64::from(f.depth_at(32, 24).unwrap());
    assert!((z - 1.2 / pitch.sin()).abs() < 1e-4, "{z}");
    let p = pose * Point3::from(f.point_in_camera(32, 24, &k).unwrap());
    assert!(p.z.abs() < 1e-4, "on the floor: {p}");
}

#[test]
fn an_object_behind_another_is_hidden() {
    let mut s = two_rooms();
    // A small box 2.35 m ahead, a larger one 0.9 m ahead on the same line of sight.
    s.objects = vec![
        object(0, "vase", [3.0, 1.5, 1.2], [0.3, 0.3, 0.3], 0),
        object(1, "cabinet", [1.5, 1.5, 1.2], [0.2, 0.5, 0.5], 0),
    ];
    let k = small_intrinsics();
    let pose = level_camera(0.5, 1.5, 0.0);
    let f = render(&s, &pose, &k);
    assert_eq!(pixels_of(&f, 0), 0, "the vase is behind the cabinet");
    assert!(pixels_of(&f, 1) > 100);
    assert_eq!(f.label_at(32, 24), object_label(1));
    // The cabinet's near face is at x = 1.4, 0.9 m ahead.
    assert!((f.depth_at(32, 24).unwrap() - 0.9).abs() < 1e-5);
    // Without the cabinet the vase is seen.
    s.objects.pop();
    let f = render(&s, &pose, &k);
    assert!(pixels_of(&f, 0) > 10);
    assert!((f.depth_at(32, 24).unwrap() - 2.35).abs() < 1e-5);
}

#[test]
fn a_wall_hides_an_object_in_the_next_room() {
    let mut s = two_rooms();
    s.objects = vec![object(0, "sofa", [6.0, 1.5, 0.5], [0.8, 1.6, 1.0], 1)];
    let k = small_intrinsics();
    let pose = level_camera(1.0, 1.5, 0.0);
    let f = render(&s, &pose, &k);
    assert_eq!(pixels_of(&f, 0), 0, "behind the wall x = 4");
    // Without the dividing wall it is in plain sight.
    s.walls.retain(|w| w.id != 4);
    let f = render(&s, &pose, &k);
    assert!(pixels_of(&f, 0) > 50);
}

#[test]
fn nothing_beyond_the_maximum_depth() {
    let s = two_rooms();
    let k = small_intrinsics();
    let cfg = RgbdConfig {
        max_depth_m: 2.5,
        ceiling: false,
    };
    let f = (RgbdScene::new(&s, &cfg).unwrap())
        .render(&level_camera(0.95, 1.5, 0.0), &k)
        .unwrap();
    // The wall (3 m ahead) is out of range; only the floor in the bottom rows remains (it is
    // nearer than 2.5 m below v = 24 + 40·1.2/2.5 = 43.2).
    assert_eq!(f.depth_at(32, 24), None);
    assert_eq!(f.rgb[3 * (24 * 64 + 32)..][..3], [0, 0, 0]);
    assert!(f.depth_m.iter().all(|d| *d < 2.5));
    assert!((0..64).all(|u| f.depth_at(u, 47).is_some()));
    assert!((0..43).all(|v| f.depth_at(32, v).is_none()));
    // No ceiling: the middle of the top row sees nothing (with one, it is 2.17 m away; its
    // ends see the side walls).
    assert!((20..44).all(|u| f.depth_at(u, 0).is_none()));
    let with_ceiling = RgbdConfig {
        ceiling: true,
        ..cfg
    };
    let f = (RgbdScene::new(&s, &with_ceiling).unwrap())
        .render(&level_camera(0.95, 1.5, 0.0), &k)
        .unwrap();
    assert!((f.depth_at(32, 0).unwrap() - 1.3 / 0.6).abs() < 1e-4);
}

#[test]
fn back_projected_object_pixels_land_in_their_boxes() {
    let scene = crate::fixtures::apartment().unwrap();
    let cfg = crate::sensors::SensorConfig::default();
    let k = crate::record_rgbd::scaled_intrinsics(&cfg.intrinsics, 160, 120);
    let renderer = RgbdScene::new(&scene, &RgbdConfig::default()).unwrap();
    let traj = crate::record::plan(&scene, &Default::default()).unwrap();
    let mut seen = std::collections::BTreeSet::new();
    let mut checked = 0usize;
    for pose in traj.truth.iter().step_by(97).take(12) {
        let world_from_camera = world_from_camera(pose, &cfg.mount);
        let f = renderer.render(&world_from_camera, &k).unwrap();
        for v in 0..k.height {
            for u in 0..k.width {
                let Some(id) = f.label_at(u, v).and_then(label_object) else {
                    continue;
                };
                let o = scene.object(id).unwrap();
                let p = world_from_camera * Point3::from(f.point_in_camera(u, v, &k).unwrap());
                // Into the object's box frame.
                let (s, c) = o.yaw_rad.sin_cos();
                let d = p.coords - Vector3::from(o.center);
                let local = [c * d.x + s * d.y, -s * d.x + c * d.y, d.z];
                for axis in 0..3 {
                    assert!(
                        local[axis].abs() <= o.size[axis] / 2.0 + 0.03,
                        "object {id} ({}) pixel ({u}, {v}): {local:?} outside {:?}",
                        o.category,
                        o.size
                    );
                }
                seen.insert(id);
                checked += 1;
            }
        }
    }
    assert!(seen.len() >= 5, "objects seen: {seen:?}");
    assert!(checked > 1000, "{checked} pixels");
}

#[test]
fn the_same_frame_at_one_and_two_threads() {
    let scene = crate::fixtures::apartment().unwrap();
    let cfg = crate::sensors::SensorConfig::default();
    let k = crate::record_rgbd::scaled_intrinsics(&cfg.intrinsics, 160, 120);
    let renderer = RgbdScene::new(&scene, &RgbdConfig::default()).unwrap();
    let traj = crate::record::plan(&scene, &Default::default()).unwrap();
    let pose = world_from_camera(&traj.truth[40], &cfg.mount);
    let at = |threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| renderer.render(&pose, &k).unwrap())
    };
    let (one, two) = (at(1), at(2));
    assert_eq!(one, two);
    assert!(one.labels.iter().any(|l| *l != BACKGROUND_LABEL));
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let s = two_rooms();
    let r = RgbdScene::new(&s, &RgbdConfig::default()).unwrap();
    let pose = level_camera(1.0, 1.0, 0.0);
    let mut k = small_intrinsics();
    k.width = 0;
    let e = r.render(&pose, &k).unwrap_err().to_string();
    assert!(e.contains("intrinsics"), "{e}");
    let mut k = small_intrinsics();
    k.fy = f64::NAN;
    let e = r.render(&pose, &k).unwrap_err().to_string();
    assert!(e.contains("intrinsics.fy"), "{e}");
    let mut bad = pose;
    bad.translation.vector.x = f64::INFINITY;
    assert!(matches!(
        r.render(&bad, &small_intrinsics()),
        Err(RgbdError::NonFinitePose)
    ));
    let cfg = RgbdConfig {
        max_depth_m: -1.0,
        ceiling: true,
    };
    let e = RgbdScene::new(&s, &cfg).unwrap_err().to_string();
    assert!(e.contains("rgbd.max_depth_m"), "{e}");
    // A scene built in memory with a NaN box is refused before it reaches the BVH.
    let mut bad = two_rooms();
    bad.objects = vec![object(0, "vase", [1.0, 1.0, f64::NAN], [0.2, 0.2, 0.2], 0)];
    let e = RgbdScene::new(&bad, &RgbdConfig::default()).unwrap_err();
    assert!(matches!(e, RgbdError::Scene(_)), "{e}");
    assert!(e.to_string().contains("objects[0].center"), "{e}");
}

#[test]
fn labels_are_ids_plus_one() {
    assert_eq!(object_label(0), Some(1));
    assert_eq!(object_label(u32::MAX), None);
    assert_eq!(label_object(BACKGROUND_LABEL), None);
    assert_eq!(label_object(8), Some(7));
}
