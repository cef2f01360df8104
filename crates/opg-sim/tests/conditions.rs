//! The perception conditions of `docs/evaluation.md` ("standard" and "realistic"), measured:
//! every figure of `docs/perception.md` is asserted here over many draws.

use opg_core::feature::cosine;
use opg_core::geometry::Pose2;
use opg_core::query::bundled::minilm;
use opg_core::recording::WriteOptions;
use opg_sim::record::{RecordConfig, record_scene};
use opg_sim::sensors::{
    CAPTION_COLOURS, CAPTION_MATERIALS, CameraConfig, FeatureModel, HOUSEHOLD_CATEGORIES,
    Occluders, OcclusionConfig, SensorConfig, SensorError, camera_segments, detect,
    world_from_camera,
};
use opg_sim::world::{Object, Room, Scene};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// FNV-1a over bytes: a stable digest to pin the standard condition's recording.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// The digest of the standard recording of [`record_fixture`], taken at the commit before the
/// realistic condition was added: the standard condition must keep these bytes.
const STANDARD_DIGEST: u64 = 0x562f_5f2f_5735_221d;

/// Records the fixture apartment (every 4th pose, 60 frames) and returns its bytes and the time.
fn record_fixture(sensors: SensorConfig) -> (Vec<u8>, f64) {
    let scene = opg_sim::fixtures::apartment().unwrap();
    let cfg = RecordConfig {
        seed: 3,
        sensors,
        frame_stride: 4,
        max_frames: Some(60),
        ..RecordConfig::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("r.mcap");
    let t = Instant::now();
    record_scene(&scene, &cfg, &path, &WriteOptions::default(), &|_, _| {}).unwrap();
    let s = t.elapsed().as_secs_f64();
    (std::fs::read(&path).unwrap(), s)
}

#[test]
fn standard_recording_is_unchanged() {
    let (bytes, s) = record_fixture(SensorConfig::default());
    let (again, _) = record_fixture(SensorConfig::default());
    assert_eq!(bytes, again);
    eprintln!(
        "standard: {} bytes, digest {:#018x}, {s:.2} s",
        bytes.len(),
        fnv1a(&bytes)
    );
    assert_eq!(
        fnv1a(&bytes),
        STANDARD_DIGEST,
        "the standard condition moved"
    );
}

#[test]
fn realistic_recording_is_deterministic_at_any_thread_count() {
    let (bytes, s) = record_fixture(SensorConfig::realistic());
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let (again, s1) = one.install(|| record_fixture(SensorConfig::realistic()));
    assert_eq!(bytes, again);
    let (standard, s_std) = record_fixture(SensorConfig::default());
    assert_ne!(bytes, standard);
    eprintln!(
        "realistic: {} bytes, {s:.2} s ({s1:.2} s on one thread); standard {} bytes, {s_std:.2} s",
        bytes.len(),
        standard.len()
    );
}

#[test]
fn realistic_frames_of_the_procthor_house() {
    let scene = opg_sim::fixtures::procthor_746().unwrap();
    let sensors = SensorConfig::realistic();
    let world = opg_sim::record::SensedWorld::new(&scene, &sensors, 1).unwrap();
    let cfg = RecordConfig {
        sensors: sensors.clone(),
        frame_stride: 10,
        max_frames: Some(20),
        ..RecordConfig::default()
    };
    let traj = opg_sim::record::plan(&scene, &cfg).unwrap();
    let frames = opg_sim::record::simulate_frames(&world, &traj, 0..traj.truth.len(), 1);
    let segments: usize = frames.iter().map(|(f, _)| f.segments.len()).sum();
    let detections: usize = frames.iter().map(|(f, _)| f.detections.len()).sum();
    assert!(segments > 0 && detections > 0, "{segments} {detections}");
    let again = opg_sim::record::simulate_frames(&world, &traj, 0..traj.truth.len(), 1);
    assert_eq!(frames, again);
}

#[test]
fn conditions_by_name() {
    assert_eq!(
        SensorConfig::for_condition("standard").unwrap(),
        SensorConfig::default()
    );
    let r = SensorConfig::for_condition("realistic").unwrap();
    assert_eq!(r, SensorConfig::realistic());
    r.validate().unwrap();
    let e = SensorConfig::for_condition("Realistic").unwrap_err();
    assert!(matches!(e, SensorError::UnknownCondition { .. }));
    let msg = e.to_string();
    assert!(
        msg.contains("\"Realistic\"") && msg.contains("standard, realistic"),
        "{msg}"
    );
    // The realistic config round-trips; the standard JSON names none of the new fields.
    let json = serde_json::to_string(&r).unwrap();
    assert_eq!(serde_json::from_str::<SensorConfig>(&json).unwrap(), r);
    let std_json = serde_json::to_string(&SensorConfig::default()).unwrap();
    for key in [
        "clip_like",
        "confusion_neighbours",
        "unlabelled_probability",
        "range_missing_probability",
        "depth_sigma_quadratic_per_m",
        "caption_",
        "occlude_by_objects",
        "rgbd_depth_noise",
    ] {
        assert!(json.contains(key), "{key}");
        assert!(!std_json.contains(key), "{key}");
    }
}

#[test]
fn realistic_values_are_validated() {
    let mut c = SensorConfig::realistic();
    c.occlusion.min_visible_fraction = 1.5;
    let e = c.validate().unwrap_err().to_string();
    assert!(e.contains("occlusion.min_visible_fraction"), "{e}");
    let mut c = SensorConfig::realistic();
    c.features.clip_like.as_mut().unwrap().view_noise = 0.45;
    let e = c.validate().unwrap_err().to_string();
    assert!(e.contains("features.clip_like.view_noise"), "{e}");
    let mut c = SensorConfig::realistic();
    c.camera.depth_sigma_quadratic_per_m = -0.1;
    assert!(c.validate().is_err());
    let mut c = SensorConfig::realistic();
    c.features.confusion_neighbours = 0;
    assert!(c.validate().is_err());
}

fn object(id: u32, category: &str, center: [f64; 3], size: [f64; 3]) -> Object {
    Object {
        id,
        category: category.into(),
        caption: format!("a red wooden {category}"),
        center,
        size,
        yaw_rad: 0.0,
        room: 0,
        support: None,
    }
}

/// One open 12 m × 12 m room, no walls.
fn open_room(objects: Vec<Object>) -> Scene {
    let mut s = Scene::new("open", "test");
    s.rooms = vec![Room {
        id: 0,
        room_type: "living room".into(),
        polygon: vec![[0.0, 0.0], [12.0, 0.0], [12.0, 12.0], [0.0, 12.0]],
    }];
    s.objects = objects;
    s
}

const TARGET: u32 = 0;
const HIDDEN: u32 = 1;
const WARDROBE: u32 = 2;

/// A robot at (1, 5) facing +x; a 2 m tall wardrobe at x = 3 (y ∈ [4.2, 5.8]) hides a chair
/// right behind it and about half of a sofa beside that (y ∈ [7.0, 8.0] at x = 6).
fn occlusion_scene(with_wardrobe: bool) -> Scene {
    let mut objects = vec![
        object(TARGET, "sofa", [6.0, 7.5, 0.4], [0.8, 1.0, 0.8]),
        object(HIDDEN, "chair", [5.0, 5.0, 0.45], [0.5, 0.5, 0.9]),
    ];
    if with_wardrobe {
        objects.push(object(
            WARDROBE,
            "wardrobe",
            [3.0, 5.0, 1.0],
            [0.6, 1.6, 2.0],
        ));
    }
    open_room(objects)
}

fn features(scene: &Scene, cfg: &SensorConfig, seed: u64) -> FeatureModel {
    FeatureModel::build(
        scene,
        minilm(),
        &cfg.features,
        &mut ChaCha8Rng::seed_from_u64(seed),
    )
    .unwrap()
}

/// The realistic condition without misses, false detections, splits or merges.
fn clean_realistic() -> SensorConfig {
    let mut c = SensorConfig::realistic();
    c.detection.miss_probability = 0.0;
    c.detection.false_per_frame = 0.0;
    c.camera.miss_probability = 0.0;
    c.camera.over_segmentation_probability = 0.0;
    c.camera.under_segmentation_probability = 0.0;
    c
}

#[test]
fn objects_hide_objects_from_the_detector() {
    let cfg = clean_realistic();
    let pose = Pose2::new(1.0, 5.0, 0.0);
    let eye = [1.0, 5.0, cfg.detection.eye_height_m];
    let with = occlusion_scene(true);
    let occ = Occluders::from_scene(&with, &cfg.occlusion);
    assert!(occ.occlude_by_objects());
    let hidden = with.object(HIDDEN).unwrap();
    let target = with.object(TARGET).unwrap();
    assert_eq!(occ.visible_fraction(eye, hidden), 0.0);
    let half = occ.visible_fraction(eye, target);
    eprintln!("visible fraction of the half-hidden sofa: {half:.3}");
    assert!((0.5..=0.8).contains(&half), "{half}");
    let without = occlusion_scene(false);
    let open = Occluders::from_scene(&without, &cfg.occlusion);
    assert_eq!(open.visible_fraction(eye, hidden), 1.0);
    assert_eq!(open.visible_fraction(eye, target), 1.0);
    // The detector's early-stopping test gives the same answer as the fraction, at every
    // threshold and from eyes all around the wardrobe.
    for k in 0..=28 {
        let min = f64::from(k) / 27.0;
        for ex in 0..6 {
            for ey in 0..6 {
                let e = [0.5 + f64::from(ex), 2.5 + f64::from(ey), eye[2]];
                for o in [hidden, target] {
                    assert_eq!(
                        occ.sees_at_least(e, o, min),
                        occ.visible_fraction(e, o) >= min,
                        "object {} from {e:?} at {min}",
                        o.id
                    );
                }
            }
        }
    }
    // The standard condition's 2D sight line does not see objects as occluders.
    let flat = Occluders::from_scene(&with, &OcclusionConfig::default());
    assert!(!flat.occlude_by_objects());
    assert!(flat.line_of_sight_to_object([1.0, 5.0], [5.0, 5.0], HIDDEN));

    let f = features(&with, &cfg, 1);
    let mut seen = [0usize; 3];
    for seed in 0..50 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for d in detect(&with, &occ, &f, pose, &cfg.detection, &mut rng) {
            seen[d.object_id.unwrap() as usize] += 1;
        }
    }
    assert_eq!(
        seen[HIDDEN as usize], 0,
        "a chair behind a wardrobe is not detected"
    );
    assert_eq!(
        seen[TARGET as usize], 50,
        "more than half in sight is enough"
    );
    assert_eq!(seen[WARDROBE as usize], 50);
    // Needing all of it in sight, the half-hidden sofa is lost too.
    let strict = OcclusionConfig {
        min_visible_fraction: 0.9,
        ..cfg.occlusion
    };
    let occ = Occluders::from_scene(&with, &strict);
    let dets = detect(
        &with,
        &occ,
        &f,
        pose,
        &cfg.detection,
        &mut ChaCha8Rng::seed_from_u64(0),
    );
    assert!(dets.iter().all(|d| d.object_id == Some(WARDROBE)));
}

#[test]
fn a_half_hidden_object_gives_a_partial_segment() {
    let cfg = clean_realistic();
    let pose = Pose2::new(1.0, 5.0, 0.0);
    let w = world_from_camera(&pose, &cfg.mount);
    let seg = |scene: &Scene| {
        let occ = Occluders::from_scene(scene, &cfg.occlusion);
        let f = features(scene, &cfg, 1);
        camera_segments(
            scene,
            &occ,
            &f,
            &w,
            &cfg.intrinsics,
            &cfg.camera,
            &mut ChaCha8Rng::seed_from_u64(5),
        )
    };
    let with = seg(&occlusion_scene(true));
    let without = seg(&occlusion_scene(false));
    let find = |segs: &[opg_sim::truth::SimSegment], id| {
        segs.iter()
            .find(|s| s.object_ids == [id])
            .map(|s| s.segment.clone())
    };
    assert!(find(&with, HIDDEN).is_none(), "the chair is fully hidden");
    assert!(find(&without, HIDDEN).is_some());
    let (part, full) = (
        find(&with, TARGET).unwrap(),
        find(&without, TARGET).unwrap(),
    );
    let (np, nf) = (part.points_in_camera.len(), full.points_in_camera.len());
    let ratio = np as f64 / nf as f64;
    eprintln!(
        "half-hidden sofa: {np} of {nf} points ({ratio:.2}), area {} of {} px, centroid u {:.1} vs {:.1}",
        part.mask_area_px, full.mask_area_px, part.mask_centroid_px[0], full.mask_centroid_px[0]
    );
    assert!((0.2..=0.8).contains(&ratio), "{ratio}");
    assert!(part.mask_area_px < full.mask_area_px);
    // The visible part is the sofa's +y end, which is left in the image (optical x = −y).
    assert!(part.mask_centroid_px[0] < full.mask_centroid_px[0] - 5.0);
    // The kept points are a subset of the full segment's (same draws, the hidden ones dropped).
    assert!(
        part.points_in_camera
            .iter()
            .all(|p| full.points_in_camera.contains(p))
    );
}

/// Three instances of every household category in a ring, for the feature figures.
fn category_zoo() -> Scene {
    let mut objects = Vec::new();
    for (i, c) in HOUSEHOLD_CATEGORIES.iter().enumerate() {
        for k in 0..3 {
            let id = (3 * i + k) as u32;
            objects.push(object(id, c, [1.0 + id as f64 * 0.01, 1.0, 0.5], [0.3; 3]));
        }
    }
    open_room(objects)
}

fn mean_sd(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    (
        m,
        (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt(),
    )
}

fn within(xs: &[f64], lo: f64, hi: f64) -> f64 {
    xs.iter().filter(|x| (lo..=hi).contains(*x)).count() as f64 / xs.len() as f64
}

#[test]
fn clip_like_feature_cosines() {
    let cfg = SensorConfig::realistic();
    let scene = category_zoo();
    let f = features(&scene, &cfg, 9);
    let cands = f.candidate_categories().to_vec();
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let (mut own, mut margin, mut near_margin, mut v2v, mut same_cat, mut other_cat) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    let mut runner_up_is_near = 0usize;
    let mut views: Vec<(String, Vec<f32>)> = Vec::new();
    for o in &scene.objects {
        let t_c = f.category_embedding(&o.category).unwrap();
        let near = f.near_category(&o.category).unwrap();
        let (a, b) = (
            f.view_feature(o.id, &mut rng).unwrap(),
            f.view_feature(o.id, &mut rng).unwrap(),
        );
        for v in [&a, &b] {
            let c_own = f64::from(cosine(v, t_c));
            // The nearest other category by cosine to the image feature (synonyms of the own
            // category do not count: they name it).
            let (best, c_best) = cands
                .iter()
                .filter(|k| *k != &o.category)
                .filter(|k| {
                    f64::from(cosine(t_c, f.category_embedding(k).unwrap()))
                        < cfg.features.synonym_cosine
                })
                .map(|k| (k, f64::from(cosine(v, f.category_embedding(k).unwrap()))))
                .max_by(|x, y| x.1.total_cmp(&y.1))
                .unwrap();
            runner_up_is_near += usize::from(best == near);
            own.push(c_own);
            margin.push(c_own - c_best);
            near_margin.push(c_own - f64::from(cosine(v, f.category_embedding(near).unwrap())));
        }
        v2v.push(f64::from(cosine(&a, &b)));
        views.push((o.category.clone(), a));
    }
    for (i, (ci, vi)) in views.iter().enumerate() {
        for (cj, vj) in &views[i + 1..] {
            let c = f64::from(cosine(vi, vj));
            if ci == cj {
                same_cat.push(c)
            } else {
                other_cat.push(c)
            }
        }
    }
    let n = own.len();
    let ((mo, so), (mm, sm), (mn, sn), (mv, sv)) = (
        mean_sd(&own),
        mean_sd(&margin),
        mean_sd(&near_margin),
        mean_sd(&v2v),
    );
    let ((ms, ss), (mx, sx)) = (mean_sd(&same_cat), mean_sd(&other_cat));
    eprintln!(
        "{} instances, {n} views, {} categories:\n\
         cos(own text) {mo:.3} ± {so:.3} (range {:.3}–{:.3})\n\
         own − nearest other text {mm:.3} ± {sm:.3} ({:.0} % in [0.01, 0.05]; runner-up is the near category in {runner_up_is_near} of {n})\n\
         own − near category text {mn:.3} ± {sn:.3}\n\
         view to view {mv:.3} ± {sv:.3} ({} pairs, {:.0} % in [0.8, 0.9])\n\
         instance to instance, same category {ms:.3} ± {ss:.3}; other categories {mx:.3} ± {sx:.3}",
        scene.objects.len(),
        cands.len(),
        own.iter().cloned().fold(f64::INFINITY, f64::min),
        own.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        100.0 * within(&margin, 0.01, 0.05),
        v2v.len(),
        100.0 * within(&v2v, 0.8, 0.9),
    );
    assert!(within(&own, 0.25, 0.32) == 1.0);
    assert!((0.27..=0.30).contains(&mo), "{mo}");
    assert!(within(&near_margin, 0.01, 0.05) == 1.0);
    assert!((0.01..=0.05).contains(&mm), "{mm}");
    assert!(within(&margin, 0.0, 0.05) >= 0.9, "{margin:?}");
    assert!((0.83..=0.87).contains(&mv), "{mv}");
    assert!(within(&v2v, 0.8, 0.9) >= 0.95);
    // The modality gap: image features of different categories stay close to each other.
    assert!(mx > 0.5 && ms > mx && mv > ms, "{mx} {ms} {mv}");
}

/// Twenty objects of twenty categories in a ring of radius 3 m around (6, 6), all in sight.
fn ring() -> Scene {
    let cats = [
        "chair",
        "sofa",
        "mug",
        "bed",
        "lamp",
        "television",
        "bottle",
        "plate",
        "book",
        "clock",
        "vase",
        "toilet",
        "sink",
        "desk",
        "laptop",
        "pillow",
        "oven",
        "kettle",
        "cabinet",
        "rug",
    ];
    let objects = cats
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let a = i as f64 / cats.len() as f64 * std::f64::consts::TAU;
            object(
                i as u32,
                c,
                [6.0 + 3.0 * a.cos(), 6.0 + 3.0 * a.sin(), 0.3],
                [0.3, 0.3, 0.6],
            )
        })
        .collect();
    open_room(objects)
}

#[test]
fn detector_labels_ranges_and_misses_at_their_rates() {
    let cfg = SensorConfig::realistic();
    let scene = ring();
    let occ = Occluders::from_scene(&scene, &cfg.occlusion);
    let f = features(&scene, &cfg, 2);
    let pose = Pose2::new(6.0, 6.0, 0.0);
    let (mut n, mut unlabelled, mut labelled, mut confused, mut no_range) = (0, 0, 0, 0, 0);
    let frames = 600;
    for seed in 0..frames {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for d in detect(&scene, &occ, &f, pose, &cfg.detection, &mut rng) {
            no_range += usize::from(d.detection.range_m.is_none());
            let Some(id) = d.object_id else { continue };
            n += 1;
            let cat = &scene.object(id).unwrap().category;
            let label = &d.detection.label;
            if label.is_empty() {
                unlabelled += 1;
                continue;
            }
            labelled += 1;
            if label != cat {
                confused += 1;
                assert!(f.near_categories(cat).contains(label), "{cat} → {label}");
            }
        }
    }
    let detected = n as f64 / (frames as f64 * 20.0);
    let p_unl = unlabelled as f64 / n as f64;
    let p_conf = confused as f64 / labelled as f64;
    eprintln!(
        "{n} true detections in {frames} frames ({:.1} % detected); unlabelled {unlabelled} \
         ({:.1} %); confused {confused} of {labelled} labelled ({:.1} %); no range {no_range}",
        100.0 * detected,
        100.0 * p_unl,
        100.0 * p_conf,
    );
    assert!((0.88..=0.92).contains(&detected), "{detected}");
    assert!((0.04..=0.06).contains(&p_unl), "{p_unl}");
    assert!((0.10..=0.14).contains(&p_conf), "{p_conf}");
    // No range: over true and false detections alike.
    let mut total = 0;
    let mut missing = 0;
    for seed in 0..frames {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let dets = detect(&scene, &occ, &f, pose, &cfg.detection, &mut rng);
        total += dets.len();
        missing += dets
            .iter()
            .filter(|d| d.detection.range_m.is_none())
            .count();
    }
    let p_nr = missing as f64 / total as f64;
    eprintln!("no range: {missing} of {total} ({:.1} %)", 100.0 * p_nr);
    assert!((0.28..=0.32).contains(&p_nr), "{p_nr}");
    // Standard: every detection has a range and a label.
    let std_cfg = SensorConfig::default();
    let occ = Occluders::from_scene(&scene, &std_cfg.occlusion);
    let f = features(&scene, &std_cfg, 2);
    let dets = detect(
        &scene,
        &occ,
        &f,
        pose,
        &std_cfg.detection,
        &mut ChaCha8Rng::seed_from_u64(0),
    );
    assert!(
        dets.iter()
            .all(|d| d.detection.range_m.is_some() && !d.detection.label.is_empty())
    );
}

#[test]
fn segment_labels_and_captions_at_their_rates() {
    let cfg = clean_realistic();
    let scene = ring();
    let occ = Occluders::from_scene(&scene, &cfg.occlusion);
    let f = features(&scene, &cfg, 2);
    let (mut n, mut unlabelled, mut confused, mut generic, mut wrong) = (0, 0, 0, 0, 0);
    for seed in 0..200u64 {
        // Turn the robot around the ring's centre so every object is seen.
        let pose = Pose2::new(6.0, 6.0, seed as f64 * 0.7);
        let w = world_from_camera(&pose, &cfg.mount);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for s in camera_segments(&scene, &occ, &f, &w, &cfg.intrinsics, &cfg.camera, &mut rng) {
            let o = scene.object(s.object_ids[0]).unwrap();
            n += 1;
            let seg = &s.segment;
            if seg.label.is_empty() {
                unlabelled += 1;
            } else if seg.label != o.category {
                confused += 1;
            }
            let c = &o.category;
            if seg.caption == format!("a {c}") || seg.caption == format!("an {c}") {
                generic += 1;
            } else if seg.caption != o.caption {
                wrong += 1;
                let changed: Vec<_> = seg
                    .caption
                    .split(' ')
                    .zip(o.caption.split(' '))
                    .filter(|(a, b)| a != b)
                    .collect();
                assert_eq!(changed.len(), 1, "{} vs {}", seg.caption, o.caption);
                let (a, _) = changed[0];
                assert!(CAPTION_COLOURS.contains(&a) || CAPTION_MATERIALS.contains(&a));
            }
        }
    }
    let r = |k: usize| k as f64 / n as f64;
    eprintln!(
        "{n} segments: unlabelled {unlabelled} ({:.1} %), confused {confused} ({:.1} % of \
         labelled), generic caption {generic} ({:.1} %), wrong colour/material {wrong} ({:.1} %)",
        100.0 * r(unlabelled),
        100.0 * confused as f64 / (n - unlabelled) as f64,
        100.0 * r(generic),
        100.0 * r(wrong)
    );
    assert!(n > 1000);
    assert!((0.035..=0.065).contains(&r(unlabelled)));
    assert!((0.09..=0.15).contains(&(confused as f64 / (n - unlabelled) as f64)));
    assert!((0.27..=0.33).contains(&r(generic)));
    // 15 % of the 70 % that are not generic.
    assert!((0.08..=0.13).contains(&r(wrong)));
}

#[test]
fn depth_noise_grows_with_the_square_of_depth() {
    // Noise-free and realistic segments draw the same numbers: the points pair up.
    let real = clean_realistic().camera;
    let exact = CameraConfig {
        depth_sigma_quadratic_per_m: 0.0,
        ..real.clone()
    };
    let k = real.depth_sigma_quadratic_per_m;
    let sc = SensorConfig::default();
    // Flat boxes facing the camera at 1, 2, 4 and 5.5 m.
    let objects = [1.0, 2.0, 4.0, 5.5]
        .iter()
        .enumerate()
        .map(|(i, x)| {
            object(
                i as u32,
                "painting",
                [1.0 + x, 6.0 + 0.3 * i as f64, 1.0],
                [0.05, 0.25, 0.25],
            )
        })
        .collect();
    let scene = open_room(objects);
    let occ = Occluders::from_scene(&scene, &OcclusionConfig::default());
    let f = features(&scene, &sc, 1);
    let pose = Pose2::new(1.0, 6.0, 0.0);
    let mut w = world_from_camera(&pose, &sc.mount);
    // Level camera at the boxes' height.
    w.translation.vector.z = 1.0;
    w.rotation = opg_sim::sensors::base_from_camera(&opg_sim::sensors::CameraMount {
        pitch_down_rad: 0.0,
        ..sc.mount
    })
    .rotation;
    let mut bins: Vec<Vec<(f64, f64)>> = vec![Vec::new(); 4];
    for seed in 0..40u64 {
        let run = |c: &CameraConfig| {
            camera_segments(
                &scene,
                &occ,
                &f,
                &w,
                &sc.intrinsics,
                c,
                &mut ChaCha8Rng::seed_from_u64(seed),
            )
        };
        let (a, b) = (run(&exact), run(&real));
        assert_eq!(a.len(), b.len());
        for (sa, sb) in a.iter().zip(&b) {
            let bin = sa.object_ids[0] as usize;
            for (p, q) in sa
                .segment
                .points_in_camera
                .iter()
                .zip(&sb.segment.points_in_camera)
            {
                let z = f64::from(p[2]);
                bins[bin].push((z, f64::from(q[2]) - z));
            }
        }
    }
    let mut figures = Vec::new();
    for (i, bin) in bins.iter().enumerate() {
        let z = bin.iter().map(|(z, _)| z).sum::<f64>() / bin.len() as f64;
        let (_, sd) = mean_sd(&bin.iter().map(|(_, e)| *e).collect::<Vec<_>>());
        let (_, normalised) =
            mean_sd(&bin.iter().map(|(z, e)| e / (k * z * z)).collect::<Vec<_>>());
        eprintln!(
            "depth {z:.2} m: σ {:.2} mm over {} points (k·z² = {:.2} mm; normalised σ {normalised:.3})",
            sd * 1e3,
            bin.len(),
            k * z * z * 1e3
        );
        assert!((normalised - 1.0).abs() < 0.1, "bin {i}: {normalised}");
        figures.push((z, sd));
    }
    // σ(5.5 m) / σ(1 m) ≈ 5.5² (not 5.5, as a fraction of depth would give).
    let growth = figures[3].1 / figures[0].1;
    let expect = (figures[3].0 / figures[0].0).powi(2);
    assert!((growth / expect - 1.0).abs() < 0.15, "{growth} vs {expect}");
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(16))]

    /// The CLIP-like construction is exact for every seed: unit features, the own text cosine
    /// and the margin to the near category inside their configured ranges (f32 rounding aside).
    #[test]
    fn clip_like_features_are_exact(seed in 0u64..1_000_000) {
        let cfg = SensorConfig::realistic();
        let k = cfg.features.clip_like.clone().unwrap();
        let scene = ring();
        let f = features(&scene, &cfg, seed);
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
        for o in &scene.objects {
            let v = f.view_feature(o.id, &mut rng).unwrap();
            let norm: f64 = v.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>().sqrt();
            proptest::prop_assert!((norm - 1.0).abs() < 1e-5);
            let t_c = f.category_embedding(&o.category).unwrap();
            let t_n = f.category_embedding(f.near_category(&o.category).unwrap()).unwrap();
            let own = f64::from(cosine(&v, t_c));
            let margin = own - f64::from(cosine(&v, t_n));
            proptest::prop_assert!(
                (k.text_cosine_min - 1e-5..=k.text_cosine_max + 1e-5).contains(&own),
                "{own}"
            );
            proptest::prop_assert!(
                (k.margin_min - 1e-5..=k.margin_max + 1e-5).contains(&margin),
                "{margin}"
            );
        }
    }
}
