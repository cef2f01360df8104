//! Sensor models against their stated noise model (`docs/evaluation.md`, "Sensor-noise model").

use nalgebra::{Isometry3, Point2, Point3, Vector3};
use opg_core::feature::cosine;
use opg_core::geometry::{Pose2, wrap_angle};
use opg_core::query::bundled::minilm;
use opg_core::recording::Detection;
use opg_sim::sensors::{
    CameraConfig, DetectionConfig, FeatureConfig, FeatureModel, Occluders, OcclusionConfig,
    SensorConfig, SensorError, StructureConfig, camera_segments, detect, structure_points,
    structure_scan, world_from_camera,
};
use opg_sim::truth::{SimDetection, SimSegment};
use opg_sim::world::{Object, Relation, Room, Scene, Support, Wall};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{FRAC_PI_2, PI};

const TABLE: u32 = 0;
const MUG: u32 = 1;
const CHAIR: u32 = 2;
const SOFA: u32 = 3;
const SHELF: u32 = 4;

fn object(
    id: u32,
    category: &str,
    center: [f64; 3],
    size: [f64; 3],
    yaw: f64,
    room: u32,
) -> Object {
    Object {
        id,
        category: category.into(),
        caption: format!("a {category}"),
        center,
        size,
        yaw_rad: yaw,
        room,
        support: None,
    }
}

/// Two 4 m × 4 m rooms side by side (x ∈ [0, 4] and [4, 8]), joined by a 1 m door gap in the
/// wall x = 4 at y ∈ [1.5, 2.5].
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
    let seg = [
        ([0.0, 0.0], [8.0, 0.0]),
        ([8.0, 0.0], [8.0, 4.0]),
        ([8.0, 4.0], [0.0, 4.0]),
        ([0.0, 4.0], [0.0, 0.0]),
        ([4.0, 0.0], [4.0, 1.5]),
        ([4.0, 2.5], [4.0, 4.0]),
    ];
    s.walls = seg
        .iter()
        .enumerate()
        .map(|(i, (a, b))| Wall {
            id: i as u32,
            start: *a,
            end: *b,
            thickness_m: 0.1,
        })
        .collect();
    s.doors = vec![opg_sim::world::Door {
        id: 0,
        position: [4.0, 2.0],
        width_m: 1.0,
        rooms: vec![0, 1],
    }];
    let mut mug = object(MUG, "mug", [6.0, 3.2, 0.80], [0.1, 0.1, 0.1], 0.0, 1);
    mug.support = Some(Support {
        parent: TABLE,
        relation: Relation::On,
    });
    s.objects = vec![
        object(
            TABLE,
            "dining table",
            [6.0, 3.2, 0.375],
            [1.2, 0.8, 0.75],
            0.3,
            1,
        ),
        mug,
        object(CHAIR, "chair", [6.0, 2.0, 0.45], [0.5, 0.5, 0.9], 0.0, 1),
        object(SOFA, "sofa", [1.5, 3.4, 0.4], [2.0, 0.9, 0.8], 0.0, 0),
        object(SHELF, "bookshelf", [0.4, 1.0, 0.9], [0.4, 1.0, 1.8], 0.0, 0),
    ];
    s.validate().unwrap();
    s
}

struct Fixture {
    scene: Scene,
    occ: Occluders,
    feats: FeatureModel,
}

fn fixture() -> Fixture {
    let scene = two_rooms();
    let occ = Occluders::from_scene(&scene, &OcclusionConfig::default());
    let feats = FeatureModel::build(
        &scene,
        minilm(),
        &FeatureConfig::default(),
        &mut ChaCha8Rng::seed_from_u64(7),
    )
    .unwrap();
    Fixture { scene, occ, feats }
}

/// A detector without misses, confusion or false detections.
fn clean_detection() -> DetectionConfig {
    DetectionConfig {
        miss_probability: 0.0,
        label_confusion_probability: 0.0,
        false_per_frame: 0.0,
        ..DetectionConfig::default()
    }
}

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

fn find(dets: &[SimDetection], id: u32) -> Option<&Detection> {
    dets.iter()
        .find(|d| d.object_id == Some(id))
        .map(|d| &d.detection)
}

fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let v = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, v.sqrt())
}

#[test]
fn bearing_and_range_noise_match_sigma() {
    let f = fixture();
    let cfg = clean_detection();
    let pose = Pose2::new(2.5, 2.0, 0.3);
    let obj = f.scene.object(CHAIR).unwrap();
    let (b_true, r_true) = pose.bearing_range_to(Point2::new(obj.center[0], obj.center[1]));
    let (mut be, mut re) = (Vec::new(), Vec::new());
    for seed in 0..10_000 {
        let dets = detect(&f.scene, &f.occ, &f.feats, pose, &cfg, &mut rng(seed));
        let d = find(&dets, CHAIR).expect("no misses configured");
        be.push(wrap_angle(f64::from(d.bearing_rad) - b_true));
        re.push(f64::from(d.range_m.unwrap()) - r_true);
    }
    let (bm, bs) = mean_std(&be);
    let sigma = cfg.bearing_sigma_rad;
    assert!(
        (bs - sigma).abs() < 0.2 * sigma,
        "bearing σ {bs} vs {sigma}"
    );
    assert!(bm.abs() < 0.1 * sigma, "bearing bias {bm}");
    let (rm, rs) = mean_std(&re);
    let rsig = cfg.range_sigma_fraction * r_true;
    assert!((rs - rsig).abs() < 0.2 * rsig, "range σ {rs} vs {rsig}");
    assert!(rm.abs() < 0.1 * rsig, "range bias {rm}");
}

#[test]
fn range_is_optional() {
    let f = fixture();
    let cfg = DetectionConfig {
        report_range: false,
        ..DetectionConfig::default()
    };
    for seed in 0..200 {
        let dets = detect(
            &f.scene,
            &f.occ,
            &f.feats,
            Pose2::new(2.5, 2.0, 0.0),
            &cfg,
            &mut rng(seed),
        );
        assert!(dets.iter().all(|d| d.detection.range_m.is_none()));
    }
}

#[test]
fn miss_rate_matches() {
    let f = fixture();
    let cfg = DetectionConfig {
        false_per_frame: 0.0,
        ..DetectionConfig::default()
    };
    let pose = Pose2::new(2.5, 2.0, 0.0);
    let trials = 10_000;
    let missed = (0..trials)
        .filter(|s| {
            find(
                &detect(&f.scene, &f.occ, &f.feats, pose, &cfg, &mut rng(*s)),
                CHAIR,
            )
            .is_none()
        })
        .count();
    let rate = missed as f64 / trials as f64;
    assert!(
        (rate - cfg.miss_probability).abs() < 0.02,
        "miss rate {rate}"
    );

    // The camera's miss rate is configured separately.
    let cam = CameraConfig {
        miss_probability: 0.3,
        over_segmentation_probability: 0.0,
        under_segmentation_probability: 0.0,
        ..CameraConfig::default()
    };
    let k = SensorConfig::default().intrinsics;
    let w = world_from_camera(&pose, &SensorConfig::default().mount);
    let missed = (0..trials)
        .filter(|s| {
            let segs = camera_segments(&f.scene, &f.occ, &f.feats, &w, &k, &cam, &mut rng(*s));
            !segs.iter().any(|g| g.object_ids == [CHAIR])
        })
        .count();
    let rate = missed as f64 / trials as f64;
    assert!((rate - 0.3).abs() < 0.02, "camera miss rate {rate}");
}

#[test]
fn walls_block_and_door_gaps_pass() {
    let f = fixture();
    let cfg = DetectionConfig::default();
    let sc = SensorConfig::default();
    let cam = CameraConfig {
        miss_probability: 0.0,
        ..CameraConfig::default()
    };
    let mut r = rng(99);
    for seed in 0..500 {
        // Anywhere in the upper part of room 0: the line to the table crosses x = 4 above the
        // door gap.
        let x = r.random_range(0.5..3.5);
        let y = r.random_range(3.0..3.9);
        let pose = Pose2::new(x, y, r.random_range(-PI..PI));
        let dets = detect(&f.scene, &f.occ, &f.feats, pose, &cfg, &mut rng(seed));
        assert!(
            find(&dets, TABLE).is_none() && find(&dets, MUG).is_none(),
            "{pose:?}"
        );
        let facing = Pose2::new(x, y, (3.2 - y).atan2(6.0 - x));
        let w = world_from_camera(&facing, &sc.mount);
        let segs = camera_segments(
            &f.scene,
            &f.occ,
            &f.feats,
            &w,
            &sc.intrinsics,
            &cam,
            &mut rng(seed),
        );
        assert!(
            segs.iter().all(|s| !s.object_ids.contains(&TABLE)),
            "camera saw the table through the wall from {facing:?}"
        );
    }
    // The same table through the door gap: from (3, 2) the line crosses x = 4 at y = 2.4.
    let pose = Pose2::new(3.0, 2.0, 0.0);
    assert!(f.occ.line_of_sight([3.0, 2.0], [6.0, 3.2]));
    let seen = (0..1000)
        .filter(|s| {
            find(
                &detect(&f.scene, &f.occ, &f.feats, pose, &cfg, &mut rng(*s)),
                TABLE,
            )
            .is_some()
        })
        .count();
    assert!(
        seen > 850,
        "table seen in {seen}/1000 frames through the door"
    );
    let w = world_from_camera(&Pose2::new(3.0, 2.0, (1.2f64).atan2(3.0)), &sc.mount);
    let segs = camera_segments(
        &f.scene,
        &f.occ,
        &f.feats,
        &w,
        &sc.intrinsics,
        &cam,
        &mut rng(1),
    );
    assert!(segs.iter().any(|s| s.object_ids.contains(&TABLE)));
}

#[test]
fn line_of_sight_is_a_real_ray_test() {
    let f = fixture();
    assert!(
        f.occ.line_of_sight([1.0, 2.0], [7.0, 2.0]),
        "through the door"
    );
    assert!(
        !f.occ.line_of_sight([1.0, 1.0], [7.0, 1.0]),
        "through the wall below the door"
    );
    assert!(
        !f.occ.line_of_sight([1.0, 3.0], [7.0, 3.0]),
        "through the wall above the door"
    );
    assert!(
        !f.occ.line_of_sight([3.0, 0.2], [5.0, 2.2]),
        "diagonal through the wall"
    );
    assert!(
        f.occ.line_of_sight([3.5, 1.6], [4.5, 2.4]),
        "diagonal through the gap"
    );
    assert!(
        f.occ.line_of_sight([1.0, 1.0], [3.0, 3.0]),
        "inside one room"
    );
    // Tall supporters block only when configured, and never block the view of themselves.
    let occ = Occluders::from_scene(
        &f.scene,
        &OcclusionConfig {
            occlude_by_supporters: true,
            ..OcclusionConfig::default()
        },
    );
    assert!(f.occ.line_of_sight([0.1, 0.2], [0.1, 1.8]));
    assert!(
        !occ.line_of_sight([0.3, 0.2], [0.3, 1.8]),
        "bookshelf in the way"
    );
    assert!(occ.line_of_sight_to_object([2.0, 1.0], [0.4, 1.0], SHELF));
    assert!(!occ.line_of_sight([2.0, 1.0], [0.4, 1.0]));
    // The 0.75 m table is below the default 1.2 m threshold.
    assert!(occ.line_of_sight([5.0, 3.2], [7.0, 3.2]));
}

#[test]
fn field_of_view_is_respected() {
    let f = fixture();
    let cfg = DetectionConfig {
        fov_rad: FRAC_PI_2,
        miss_probability: 0.0,
        false_per_frame: 2.0,
        ..DetectionConfig::default()
    };
    let mut r = rng(5);
    let (mut true_dets, mut false_dets) = (0, 0);
    for seed in 0..2000 {
        let pose = Pose2::new(
            r.random_range(0.3..7.7),
            r.random_range(0.3..3.7),
            r.random_range(-PI..PI),
        );
        let dets = detect(&f.scene, &f.occ, &f.feats, pose, &cfg, &mut rng(seed));
        for o in &f.scene.objects {
            let (b, range) = pose.bearing_range_to(Point2::new(o.center[0], o.center[1]));
            let visible = b.abs() <= FRAC_PI_2 / 2.0
                && range <= cfg.max_range_m
                && f.occ.line_of_sight_to_object(
                    [pose.x_m, pose.y_m],
                    [o.center[0], o.center[1]],
                    o.id,
                );
            assert_eq!(
                find(&dets, o.id).is_some(),
                visible,
                "{pose:?} object {}",
                o.id
            );
        }
        for d in &dets {
            match d.object_id {
                Some(_) => true_dets += 1,
                None => {
                    false_dets += 1;
                    assert!(f64::from(d.detection.bearing_rad).abs() <= FRAC_PI_2 / 2.0 + 1e-6);
                }
            }
        }
        // Sorted by bearing.
        assert!(
            dets.windows(2)
                .all(|w| w[0].detection.bearing_rad <= w[1].detection.bearing_rad)
        );
    }
    assert!(
        true_dets > 500 && false_dets > 3000,
        "{true_dets} {false_dets}"
    );
}

#[test]
fn false_detection_rate_matches_poisson_mean() {
    let f = fixture();
    let cfg = DetectionConfig::default();
    let frames = 10_000;
    let mut counts = Vec::new();
    for seed in 0..frames {
        let dets = detect(
            &f.scene,
            &f.occ,
            &f.feats,
            Pose2::new(2.0, 2.0, 0.0),
            &cfg,
            &mut rng(seed),
        );
        let fd: Vec<_> = dets.iter().filter(|d| d.object_id.is_none()).collect();
        for d in &fd {
            assert!(d.detection.confidence < cfg.false_confidence_max as f32);
            assert!(f.feats.candidate_categories().contains(&d.detection.label));
            let r = d.detection.range_m.unwrap();
            assert!((0.5..=6.0).contains(&r));
            let e = f.feats.category_embedding(&d.detection.label).unwrap();
            // A hallucinated object of its label: ≈ 0.95·0.875 to the label's embedding.
            assert!(cosine(&d.detection.feature, e) > 0.7);
        }
        counts.push(fd.len() as f64);
    }
    let (m, s) = mean_std(&counts);
    assert!((m - 0.3).abs() < 0.03, "false detections per frame {m}");
    assert!((s * s - 0.3).abs() < 0.05, "Poisson variance {}", s * s);
}

#[test]
fn instance_and_view_cosines_are_as_configured() {
    let f = fixture();
    let mut inst_cos = Vec::new();
    for o in &f.scene.objects {
        let base = f.feats.category_embedding(&o.category).unwrap();
        let inst = f.feats.instance_feature(o.id).unwrap();
        let c = f64::from(cosine(inst, base));
        assert!(
            (0.85 - 1e-5..=0.90 + 1e-5).contains(&c),
            "object {}: {c}",
            o.id
        );
        assert!((c - f.feats.instance_cosine(o.id).unwrap()).abs() < 1e-5);
        inst_cos.push(c);
        let mut r = rng(u64::from(o.id));
        for _ in 0..50 {
            let v = f.feats.view_feature(o.id, &mut r).unwrap();
            assert!((f64::from(cosine(&v, inst)) - 0.95).abs() < 1e-5);
            let n: f32 = v.iter().map(|x| x * x).sum();
            assert!((n - 1.0).abs() < 1e-5);
        }
    }
    assert!(
        inst_cos.windows(2).any(|w| (w[0] - w[1]).abs() > 1e-4),
        "c drawn per instance"
    );
    // Detection features are view features of the detected object.
    let dets = detect(
        &f.scene,
        &f.occ,
        &f.feats,
        Pose2::new(2.5, 2.0, 0.0),
        &clean_detection(),
        &mut rng(3),
    );
    let d = find(&dets, CHAIR).unwrap();
    let c = cosine(&d.feature, f.feats.instance_feature(CHAIR).unwrap());
    assert!((c - 0.95).abs() < 1e-5, "{c}");
    // Configured differently.
    let cfg = FeatureConfig {
        instance_cosine_min: 0.7,
        instance_cosine_max: 0.7,
        view_cosine: 0.8,
        ..FeatureConfig::default()
    };
    let m = FeatureModel::build(&f.scene, minilm(), &cfg, &mut rng(1)).unwrap();
    let c = cosine(
        m.instance_feature(SOFA).unwrap(),
        m.category_embedding("sofa").unwrap(),
    );
    assert!((c - 0.7).abs() < 1e-5);
    let v = m.view_feature(SOFA, &mut rng(2)).unwrap();
    assert!((cosine(&v, m.instance_feature(SOFA).unwrap()) - 0.8).abs() < 1e-5);
}

#[test]
fn labels_are_confused_only_to_the_near_category() {
    let f = fixture();
    let pose = Pose2::new(2.5, 2.0, 0.0);
    for o in &f.scene.objects {
        let near = f.feats.near_category(&o.category).unwrap();
        assert_ne!(near, o.category);
    }
    assert_eq!(f.feats.near_category("sofa"), Some("armchair"));
    let cfg = DetectionConfig {
        label_confusion_probability: 0.5,
        ..clean_detection()
    };
    let mut confused = 0;
    for seed in 0..2000 {
        for d in detect(&f.scene, &f.occ, &f.feats, pose, &cfg, &mut rng(seed)) {
            let cat = &f.scene.object(d.object_id.unwrap()).unwrap().category;
            if d.detection.label != *cat {
                assert_eq!(Some(d.detection.label.as_str()), f.feats.near_category(cat));
                confused += 1;
            }
        }
    }
    assert!(confused > 1000, "{confused}");
    // The standard rate.
    let cfg = DetectionConfig {
        miss_probability: 0.0,
        false_per_frame: 0.0,
        ..DetectionConfig::default()
    };
    let (mut n, mut wrong) = (0, 0);
    for seed in 0..10_000 {
        let dets = detect(&f.scene, &f.occ, &f.feats, pose, &cfg, &mut rng(seed));
        let d = find(&dets, CHAIR).unwrap();
        n += 1;
        wrong += usize::from(d.label != "chair");
    }
    let rate = wrong as f64 / n as f64;
    assert!((rate - 0.03).abs() < 0.01, "confusion rate {rate}");
}

/// Distance (m) from a world point to the surface of an object's box.
fn box_surface_distance(o: &Object, p: Vector3<f64>) -> f64 {
    let (s, c) = o.yaw_rad.sin_cos();
    let d = p - Vector3::from(o.center);
    let q = [c * d.x + s * d.y, -s * d.x + c * d.y, d.z];
    let h = [o.size[0] / 2.0, o.size[1] / 2.0, o.size[2] / 2.0];
    let out: f64 = (0..3)
        .map(|i| (q[i].abs() - h[i]).max(0.0).powi(2))
        .sum::<f64>()
        .sqrt();
    if out > 0.0 {
        out
    } else {
        (0..3)
            .map(|i| h[i] - q[i].abs())
            .fold(f64::INFINITY, f64::min)
    }
}

fn check_points_on_boxes(
    scene: &Scene,
    w: &Isometry3<f64>,
    segs: &[SimSegment],
    sigma: f64,
) -> usize {
    let mut n = 0;
    for s in segs {
        assert!(s.segment.points_in_camera.len() >= 16);
        for p in &s.segment.points_in_camera {
            let pc = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            let pw = (w * Point3::from(pc)).coords;
            let dist = s
                .object_ids
                .iter()
                .map(|id| box_surface_distance(scene.object(*id).unwrap(), pw))
                .fold(f64::INFINITY, f64::min);
            let tol = 5.0 * sigma * pc.norm() + 1e-4;
            assert!(
                dist <= tol,
                "point {p:?} is {dist} m off its box (tolerance {tol})"
            );
            n += 1;
        }
    }
    n
}

#[test]
fn segment_points_lie_on_their_boxes() {
    let f = fixture();
    let sc = SensorConfig::default();
    let poses = [
        Pose2::new(2.5, 2.0, 0.0),
        Pose2::new(3.0, 2.0, 0.4),
        Pose2::new(5.0, 1.0, 1.2),
        Pose2::new(7.5, 1.0, 2.4),
        Pose2::new(3.5, 1.0, 2.6),
        Pose2::new(2.0, 1.5, PI),
    ];
    for sigma in [0.0, 0.01] {
        let cam = CameraConfig {
            depth_sigma_fraction: sigma,
            miss_probability: 0.0,
            ..CameraConfig::default()
        };
        let mut total = 0;
        for (i, pose) in poses.iter().enumerate() {
            let w = world_from_camera(pose, &sc.mount);
            let segs = camera_segments(
                &f.scene,
                &f.occ,
                &f.feats,
                &w,
                &sc.intrinsics,
                &cam,
                &mut rng(i as u64),
            );
            total += check_points_on_boxes(&f.scene, &w, &segs, sigma);
            for s in &segs {
                assert!(s.segment.points_in_camera.len() <= cam.max_points_per_segment);
                assert!(s.segment.mask_area_px > 0);
                let [u, v] = s.segment.mask_centroid_px;
                assert!((0.0..640.0).contains(&u) && (0.0..480.0).contains(&v));
            }
        }
        assert!(total > 1000, "only {total} points checked");
    }
}

#[test]
fn segment_size_and_depth_noise() {
    let f = fixture();
    let sc = SensorConfig::default();
    let cam = CameraConfig {
        miss_probability: 0.0,
        over_segmentation_probability: 0.0,
        under_segmentation_probability: 0.0,
        ..CameraConfig::default()
    };
    // The chair (0.5 × 0.5 × 0.9 m) straight ahead at 1–4 m.
    let mut counts = Vec::new();
    for dist in [1.0, 2.0, 3.0, 4.0] {
        let pose = Pose2::new(6.0 - dist, 2.0, 0.0);
        let w = world_from_camera(&pose, &sc.mount);
        let segs = camera_segments(
            &f.scene,
            &f.occ,
            &f.feats,
            &w,
            &sc.intrinsics,
            &cam,
            &mut rng(0),
        );
        let s = segs.iter().find(|s| s.object_ids == [CHAIR]).unwrap();
        counts.push((
            dist,
            s.segment.points_in_camera.len(),
            s.segment.mask_area_px,
        ));
    }
    println!("chair at (distance m, points, mask px): {counts:?}");
    // A 10 cm mug stays visible as far as the camera reaches.
    let mut mug = Vec::new();
    for dist in [1.0, 2.0, 3.0] {
        // From the lower left of room 1, looking at the mug (0.6, 0.8 is a unit direction).
        let pose = Pose2::new(6.0 - 0.6 * dist, 3.2 - 0.8 * dist, 0.8f64.atan2(0.6));
        let w = world_from_camera(&pose, &sc.mount);
        let segs = camera_segments(
            &f.scene,
            &f.occ,
            &f.feats,
            &w,
            &sc.intrinsics,
            &cam,
            &mut rng(0),
        );
        let s = segs.iter().find(|s| s.object_ids == [MUG]);
        mug.push((
            dist,
            s.map_or(0, |s| s.segment.points_in_camera.len()),
            s.map_or(0, |s| s.segment.mask_area_px),
        ));
    }
    println!("mug at (distance m, points, mask px): {mug:?}");
    assert!(mug.iter().all(|m| m.1 >= 16), "{mug:?}");
    assert_eq!(counts[0].1, 500, "capped at 1 m");
    assert!(counts.iter().all(|c| c.1 >= 50), "{counts:?}");
    assert!((150..=500).contains(&counts[1].1), "{counts:?}");
    assert!(
        counts.windows(2).all(|w| w[0].2 > w[1].2),
        "mask area falls with distance"
    );
    // Depth noise: the relative deviation of each point from the noise-free surface along its
    // ray has σ ≈ 1 %. The chair's front face is the plane x = 5.75 in the world.
    let pose = Pose2::new(4.0, 2.0, 0.0);
    let w = world_from_camera(&pose, &sc.mount);
    let mut rel = Vec::new();
    for seed in 0..20 {
        let segs = camera_segments(
            &f.scene,
            &f.occ,
            &f.feats,
            &w,
            &sc.intrinsics,
            &cam,
            &mut rng(seed),
        );
        let s = segs.iter().find(|s| s.object_ids == [CHAIR]).unwrap();
        for p in &s.segment.points_in_camera {
            let pc = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            let dir_w = w.rotation * pc;
            let origin = w.translation.vector;
            // Scale along the ray to the front-face plane; keep only points on that face.
            let t = (5.75 - origin.x) / dir_w.x;
            let on_face = origin + dir_w * t;
            if (on_face.y - 2.0).abs() < 0.24 && on_face.z > 0.01 && on_face.z < 0.89 {
                rel.push(1.0 / t - 1.0);
            }
        }
    }
    let (m, s) = mean_std(&rel);
    assert!(
        rel.len() > 1000 && (s - 0.01).abs() < 0.002 && m.abs() < 0.001,
        "{} {m} {s}",
        rel.len()
    );
}

#[test]
fn over_and_under_segmentation() {
    let f = fixture();
    let sc = SensorConfig::default();
    let pose = Pose2::new(4.6, 2.4, 0.5);
    let w = world_from_camera(&pose, &sc.mount);
    let base = CameraConfig {
        miss_probability: 0.0,
        over_segmentation_probability: 0.0,
        under_segmentation_probability: 0.0,
        ..CameraConfig::default()
    };
    let plain = camera_segments(
        &f.scene,
        &f.occ,
        &f.feats,
        &w,
        &sc.intrinsics,
        &base,
        &mut rng(0),
    );
    let ids: Vec<_> = plain.iter().map(|s| s.object_ids.clone()).collect();
    assert!(
        ids.contains(&vec![TABLE]) && ids.contains(&vec![MUG]),
        "{ids:?}"
    );

    let under = CameraConfig {
        under_segmentation_probability: 1.0,
        ..base.clone()
    };
    let segs = camera_segments(
        &f.scene,
        &f.occ,
        &f.feats,
        &w,
        &sc.intrinsics,
        &under,
        &mut rng(0),
    );
    let merged = segs
        .iter()
        .find(|s| s.object_ids == [TABLE, MUG])
        .expect("merged");
    assert_eq!(
        merged.segment.label, "dining table",
        "the larger segment's label"
    );
    assert!(segs.iter().all(|s| s.object_ids != [MUG]));
    check_points_on_boxes(&f.scene, &w, &segs, 0.01);

    let over = CameraConfig {
        over_segmentation_probability: 1.0,
        ..base.clone()
    };
    let segs = camera_segments(
        &f.scene,
        &f.occ,
        &f.feats,
        &w,
        &sc.intrinsics,
        &over,
        &mut rng(0),
    );
    let table: Vec<_> = segs.iter().filter(|s| s.object_ids == [TABLE]).collect();
    assert_eq!(table.len(), 2, "split in two");
    assert_ne!(
        table[0].segment.feature, table[1].segment.feature,
        "each half its own view feature"
    );
    let whole = plain.iter().find(|s| s.object_ids == [TABLE]).unwrap();
    let n: usize = table.iter().map(|s| s.segment.points_in_camera.len()).sum();
    assert!(n <= whole.segment.points_in_camera.len() + 500);
    check_points_on_boxes(&f.scene, &w, &segs, 0.01);
}

#[test]
fn structure_points_hit_walls_and_floor() {
    let f = fixture();
    let sc = SensorConfig::default();
    let cfg = StructureConfig {
        depth_sigma_fraction: 0.0,
        ..StructureConfig::default()
    };
    // Facing the left wall (x = 0, inner face x = 0.05) from 2 m.
    let pose = Pose2::new(2.0, 2.0, PI);
    let w = world_from_camera(&pose, &sc.mount);
    let pts = structure_points(&f.scene, &w, &sc.intrinsics, &cfg, &mut rng(0));
    assert!(pts.len() > 1000, "{}", pts.len());
    let (mut wall, mut floor) = (0, 0);
    for p in &pts {
        let pw = w * Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
        assert!(p[2] > 0.0 && p[2] <= 6.0);
        if (pw.x - 0.05).abs() < 1e-4 {
            assert!((0.0..=2.5).contains(&pw.z));
            wall += 1;
        } else if pw.z.abs() < 1e-4 {
            floor += 1;
        } else {
            // Only the side walls at y = 0.05 / 3.95 remain.
            assert!(
                (pw.y - 0.05).abs() < 1e-4 || (pw.y - 3.95).abs() < 1e-4,
                "{pw}"
            );
        }
    }
    assert!(wall > 400 && floor > 200, "wall {wall} floor {floor}");
    // A ray through the centre pixel meets the wall at the expected depth.
    let centre = pts
        .iter()
        .min_by(|a, b| (a[0].abs() + a[1].abs()).total_cmp(&(b[0].abs() + b[1].abs())))
        .unwrap();
    let expect = (2.0 - 0.05) / sc.mount.pitch_down_rad.cos();
    assert!(
        (f64::from(centre[2]) - expect).abs() < 0.1,
        "{centre:?} vs {expect}"
    );
    // Depth noise scales along the ray.
    let noisy = structure_points(
        &f.scene,
        &w,
        &sc.intrinsics,
        &StructureConfig::default(),
        &mut rng(0),
    );
    assert_eq!(noisy.len(), pts.len());
    let rel: Vec<f64> = noisy
        .iter()
        .zip(&pts)
        .map(|(a, b)| f64::from(a[2] / b[2]) - 1.0)
        .collect();
    let (_, s) = mean_std(&rel);
    assert!((s - 0.01).abs() < 0.002, "{s}");
    // Looking through the door the floor continues into the next room, and beyond max depth
    // nothing is reported.
    let far = StructureConfig {
        max_depth_m: 1.0,
        ..cfg
    };
    let pts = structure_points(&f.scene, &w, &sc.intrinsics, &far, &mut rng(0));
    assert!(pts.iter().all(|p| p[2] <= 1.0));
}

#[test]
fn structure_scan_ranges_the_walls_around_the_robot() {
    let f = fixture();
    let exact = StructureConfig {
        depth_sigma_fraction: 0.0,
        ..StructureConfig::default()
    };
    // At (2, 2) facing world −x: the left wall's inner face (x = 0.05) is ahead, the side walls'
    // (y = 0.05, 3.95) to either side, 1.95 m away each.
    let pose = Pose2::new(2.0, 2.0, PI);
    let scan = structure_scan(&f.scene, pose, 360, &exact, &mut rng(0));
    assert_eq!(scan.len(), 360);
    let at = |deg: f64| {
        scan.iter()
            .min_by(|a, b| {
                wrap_angle(a.0 - deg.to_radians())
                    .abs()
                    .total_cmp(&wrap_angle(b.0 - deg.to_radians()).abs())
            })
            .unwrap()
    };
    for deg in [0.0, 90.0, -90.0] {
        let (b, r) = *at(deg);
        let want = 1.95 / wrap_angle(b - deg.to_radians()).cos();
        assert!((r.unwrap() - want).abs() < 1e-6, "{deg}°: {r:?} vs {want}");
    }
    assert!(scan.iter().flat_map(|s| s.1).all(|r| r > 0.0 && r <= 6.0));
    // Depth noise scales the range (σ 1 % by default), and the same seed gives the same scan.
    let noisy = structure_scan(
        &f.scene,
        pose,
        360,
        &StructureConfig::default(),
        &mut rng(3),
    );
    let rel: Vec<f64> = noisy
        .iter()
        .zip(&scan)
        .filter_map(|(a, b)| Some(a.1? / b.1? - 1.0))
        .collect();
    let (_, s) = mean_std(&rel);
    assert!((s - 0.01).abs() < 0.003, "{s}");
    assert_eq!(
        noisy,
        structure_scan(
            &f.scene,
            pose,
            360,
            &StructureConfig::default(),
            &mut rng(3)
        )
    );
    // Nothing beyond the reach.
    let near = StructureConfig {
        max_depth_m: 1.0,
        ..exact
    };
    assert!(
        structure_scan(&f.scene, pose, 90, &near, &mut rng(0))
            .iter()
            .all(|s| s.1.is_none())
    );
}

#[test]
fn same_seed_same_output() {
    let f = fixture();
    let sc = SensorConfig::default();
    let pose = Pose2::new(3.0, 2.0, 0.2);
    let w = world_from_camera(&pose, &sc.mount);
    let run = |seed: u64| {
        let mut r = rng(seed);
        (
            detect(&f.scene, &f.occ, &f.feats, pose, &sc.detection, &mut r),
            camera_segments(
                &f.scene,
                &f.occ,
                &f.feats,
                &w,
                &sc.intrinsics,
                &sc.camera,
                &mut r,
            ),
            structure_points(&f.scene, &w, &sc.intrinsics, &sc.structure, &mut r),
        )
    };
    assert_eq!(run(11), run(11));
    assert_ne!(run(11), run(12));
    // The feature model too.
    let build = |seed| {
        FeatureModel::build(
            &f.scene,
            minilm(),
            &FeatureConfig::default(),
            &mut rng(seed),
        )
        .unwrap()
    };
    let (a, b) = (build(3), build(3));
    for o in &f.scene.objects {
        assert_eq!(a.instance_feature(o.id), b.instance_feature(o.id));
    }
    assert_ne!(a.instance_feature(0), build(4).instance_feature(0));
}

#[test]
fn unknown_category_is_named() {
    let mut scene = two_rooms();
    scene.objects[2].category = "xyzzy".into();
    let e =
        FeatureModel::build(&scene, minilm(), &FeatureConfig::default(), &mut rng(0)).unwrap_err();
    assert!(matches!(
        e,
        SensorError::UnknownCategory { object_id: 2, .. }
    ));
    assert!(e.to_string().contains("\"xyzzy\""), "{e}");
    // A category missing from the table but made of known words averages them.
    scene.objects[2].category = "red chair".into();
    let m = FeatureModel::build(&scene, minilm(), &FeatureConfig::default(), &mut rng(0)).unwrap();
    let e = m.category_embedding("red chair").unwrap();
    assert!(cosine(e, minilm().get("chair").unwrap()) > 0.5);
}
