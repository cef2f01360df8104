//! Integration tests of the mapper (design.md §4.1).

use opg_core::ObjectId;
use opg_core::hooks::HookError;
use opg_core::mapping::synthetic::{SyntheticConfig, synthetic_stream};
use opg_core::mapping::{
    CaptionHook, HookCaption, MapError, Mapper, MapperConfig, ObjectVotes, OverlapNorm, map_frames,
    overlap_ratio,
};
use opg_core::recording::{CameraIntrinsics, Frame, Pose3, Segment};

/// Points on a `w × h` rectangle in the plane z = `z`, spacing `step` (world = camera frame).
fn plate(x0: f32, y0: f32, z: f32, w: f32, h: f32, step: f32) -> Vec<[f32; 3]> {
    let mut v = Vec::new();
    let (nx, ny) = ((w / step).round() as usize, (h / step).round() as usize);
    for i in 0..nx {
        for j in 0..ny {
            // Voxel centres, so that no point sits on a voxel boundary.
            v.push([
                x0 + (i as f32 + 0.5) * step,
                y0 + (j as f32 + 0.5) * step,
                z,
            ]);
        }
    }
    v
}

fn feat(dim: usize, hot: usize) -> Vec<f32> {
    let mut f = vec![0.0; dim];
    f[hot] = 1.0;
    f
}

fn seg(points: Vec<[f32; 3]>, feature: Vec<f32>, label: &str, confidence: f32) -> Segment {
    Segment {
        points_in_camera: points,
        feature,
        label: label.into(),
        caption: format!("a {label}"),
        confidence,
        mask_centroid_px: [0.0, 0.0],
        mask_area_px: 0,
    }
}

fn frame(index: u32, segments: Vec<Segment>) -> Frame {
    Frame {
        index,
        stamp_ns: u64::from(index) * 1000,
        world_from_base_odom: Pose3::IDENTITY,
        world_from_base_truth: None,
        world_from_camera: Pose3::IDENTITY,
        intrinsics: CameraIntrinsics {
            width: 4,
            height: 3,
            fx: 2.0,
            fy: 2.0,
            cx: 2.0,
            cy: 1.5,
        },
        segments,
        structure_points_in_camera: vec![],
        detections: vec![],
        detection_fov_rad: std::f32::consts::TAU,
    }
}

fn cfg() -> MapperConfig {
    MapperConfig {
        min_detections: 1,
        ..MapperConfig::default()
    }
}

#[test]
fn overlap_of_identical_disjoint_and_half() {
    let a = plate(0.0, 0.0, 1.0, 0.5, 0.5, 0.025);
    let far = plate(3.0, 0.0, 1.0, 0.5, 0.5, 0.025);
    let half = plate(0.25, 0.0, 1.0, 0.5, 0.5, 0.025);
    for norm in [OverlapNorm::Max, OverlapNorm::Counted] {
        let same = overlap_ratio(&a, &a, 0.025, 0.025, norm);
        assert!((same - 1.0).abs() < 1e-9, "{norm:?}: {same}");
        assert_eq!(overlap_ratio(&a, &far, 0.025, 0.025, norm), 0.0);
        let h = overlap_ratio(&a, &half, 0.025, 0.025, norm);
        // Half the columns overlap, plus the one column at the seam within δ.
        assert!((h - 0.5).abs() < 0.06, "{norm:?}: {h}");
    }
}

#[test]
fn same_object_from_two_views_merges() {
    let f = feat(8, 0);
    let view1 = plate(0.0, 0.0, 1.0, 0.6, 0.4, 0.025);
    let view2 = plate(0.2, 0.0, 1.0, 0.6, 0.4, 0.025); // 2/3 shared
    let m = map_frames(
        &[
            frame(0, vec![seg(view1, f.clone(), "table", 0.9)]),
            frame(1, vec![seg(view2, f, "table", 0.9)]),
        ],
        &cfg(),
        None,
    )
    .unwrap();
    assert_eq!(m.objects.len(), 1);
    assert_eq!(m.objects[0].detection_count, 2);
    assert_eq!(m.stats.merges, 1);
    // Union of the two views: 0.8 m × 0.4 m at 2.5 cm.
    assert_eq!(m.objects[0].points.len(), 32 * 16);
}

#[test]
fn same_category_side_by_side_stays_two() {
    let f = feat(8, 0);
    let a = plate(0.0, 0.0, 1.0, 0.3, 0.3, 0.025);
    let b = plate(0.6, 0.0, 1.0, 0.3, 0.3, 0.025); // 0.3 m gap, same feature and label
    let frames: Vec<Frame> = (0..4)
        .map(|i| {
            frame(
                i,
                vec![
                    seg(a.clone(), f.clone(), "mug", 0.9),
                    seg(b.clone(), f.clone(), "mug", 0.9),
                ],
            )
        })
        .collect();
    let m = map_frames(&frames, &cfg(), None).unwrap();
    assert_eq!(m.objects.len(), 2);
    assert!(m.objects.iter().all(|o| o.detection_count == 4));
}

#[test]
fn low_cosine_blocks_merge_at_full_overlap() {
    let p = plate(0.0, 0.0, 1.0, 0.4, 0.4, 0.025);
    let mut f2 = feat(8, 0);
    f2[1] = 1.2; // cos = 1 / √(1 + 1.44) ≈ 0.64 < 0.75
    let m = map_frames(
        &[
            frame(0, vec![seg(p.clone(), feat(8, 0), "book", 0.9)]),
            frame(1, vec![seg(p, f2, "pillow", 0.9)]),
        ],
        &cfg(),
        None,
    )
    .unwrap();
    assert_eq!(m.objects.len(), 2);
    assert_eq!(m.stats.merges, 0);
}

#[test]
fn feature_fusion_weights_by_point_count() {
    // 400 points with feature e0, then 100 overlapping points with 0.8 e0 + 0.6 e1.
    let big = plate(0.0, 0.0, 1.0, 0.5, 0.5, 0.025); // 20 × 20
    let small = plate(0.0, 0.0, 1.0, 0.25, 0.25, 0.025); // 10 × 10
    let f2 = vec![0.8, 0.6, 0.0, 0.0];
    let m = map_frames(
        &[
            frame(0, vec![seg(big, feat(4, 0), "rug", 0.9)]),
            frame(1, vec![seg(small, f2, "rug", 0.9)]),
        ],
        &cfg(),
        None,
    )
    .unwrap();
    assert_eq!(m.objects.len(), 1);
    let o = &m.objects[0];
    assert_eq!(o.point_count, 500);
    // Σ n_i f_i = 400 e0 + 100 (0.8 e0 + 0.6 e1), normalised.
    let (x, y): (f64, f64) = (400.0 + 100.0 * 0.8, 100.0 * 0.6);
    let n = (x * x + y * y).sqrt();
    assert!((f64::from(o.feature[0]) - x / n).abs() < 1e-6);
    assert!((f64::from(o.feature[1]) - y / n).abs() < 1e-6);
}

#[test]
fn min_detections_drops_a_one_off_and_visibility_remaps() {
    let f = feat(8, 0);
    let g = feat(8, 3);
    let table = plate(0.0, 0.0, 1.0, 0.5, 0.5, 0.025);
    let ghost = plate(2.0, 2.0, 1.0, 0.3, 0.3, 0.025);
    let right_half = plate(0.3, 0.0, 1.0, 0.5, 0.5, 0.025);
    let left = plate(0.0, 0.0, 1.0, 0.25, 0.5, 0.025);
    let config = MapperConfig {
        min_detections: 2,
        post_merge_every_frames: 0,
        ..MapperConfig::default()
    };
    let frames = vec![
        // Frame 0: two disjoint pieces of one table → two objects (same frame, no merge).
        frame(
            0,
            vec![
                seg(left, f.clone(), "table", 0.9),
                seg(
                    plate(0.5, 0.0, 1.0, 0.3, 0.5, 0.025),
                    f.clone(),
                    "table",
                    0.9,
                ),
            ],
        ),
        // Frame 1: a view spanning both pieces merges into one of them; the post-merge pass at
        // the end then joins the other, and frame 0's visibility must name the survivor only.
        frame(1, vec![seg(table, f.clone(), "table", 0.9)]),
        frame(2, vec![seg(right_half, f.clone(), "table", 0.9)]),
        // A one-off false segment.
        frame(3, vec![seg(ghost, g, "ghost", 0.9)]),
    ];
    let m = map_frames(&frames, &config, None).unwrap();
    assert_eq!(m.objects.len(), 1, "{:?}", m.stats);
    assert_eq!(m.stats.dropped_few_detections, 1);
    assert!(m.stats.post_merges >= 1);
    assert_eq!(m.objects[0].detection_count, 4);
    for f in &m.frames[..3] {
        assert_eq!(f.object_ids, vec![ObjectId(0)], "frame {}", f.frame_index);
    }
    assert!(m.frames[3].object_ids.is_empty());
}

#[test]
fn labels_by_confidence_vote_and_hook() {
    let p = plate(0.0, 0.0, 1.0, 0.4, 0.4, 0.025);
    let f = feat(8, 0);
    let frames = vec![
        frame(0, vec![seg(p.clone(), f.clone(), "cup", 0.4)]),
        frame(1, vec![seg(p.clone(), f.clone(), "cup", 0.4)]),
        frame(2, vec![seg(p, f, "mug", 0.9)]),
    ];
    let m = map_frames(&frames, &cfg(), None).unwrap();
    assert_eq!(m.objects[0].label, "mug"); // 0.9 > 0.8
    struct Hook;
    impl CaptionHook for Hook {
        fn caption(&self, v: &ObjectVotes) -> Result<Option<HookCaption>, HookError> {
            Ok((v.label_votes[0].0 == "mug").then(|| HookCaption {
                label: "coffee mug".into(),
                caption: format!("a mug seen {} times", v.detection_count),
            }))
        }
    }
    let m = map_frames(&frames, &cfg(), Some(&Hook)).unwrap();
    assert_eq!(m.objects[0].label, "coffee mug");
    assert_eq!(m.objects[0].caption, "a mug seen 3 times");
}

#[test]
fn bad_input_names_frame_and_segment() {
    let p = plate(0.0, 0.0, 1.0, 0.4, 0.4, 0.025);
    let mut m = Mapper::new(cfg()).unwrap();
    m.add_frame(&frame(7, vec![seg(p.clone(), feat(8, 0), "a", 0.5)]))
        .unwrap();
    let e = m
        .add_frame(&frame(
            8,
            vec![
                seg(p.clone(), feat(8, 0), "a", 0.5),
                seg(p.clone(), feat(6, 0), "a", 0.5),
            ],
        ))
        .unwrap_err();
    assert!(matches!(
        e,
        MapError::FeatureDim {
            frame: 8,
            segment: 1,
            got: 6,
            expected: 8,
            ..
        }
    ));
    assert!(e.to_string().contains("frame 8, segment 1"), "{e}");
    let mut bad = frame(9, vec![seg(p.clone(), feat(8, 0), "a", 0.5)]);
    bad.world_from_camera.rotation_xyzw = [0.0, 0.0, 0.0, 2.0];
    let e = m.add_frame(&bad).unwrap_err();
    assert!(
        matches!(e, MapError::NotOrthonormal { frame: 9, .. }),
        "{e}"
    );
    bad.world_from_camera.rotation_xyzw = [0.0, 0.0, 0.0, 1.0];
    bad.world_from_camera.translation[1] = f64::NAN;
    let e = m.add_frame(&bad).unwrap_err();
    assert!(matches!(e, MapError::NonFinitePose { frame: 9, .. }), "{e}");
    // Non-finite points are dropped and counted, not an error.
    let mut pts = p;
    pts.push([f32::NAN, 0.0, 1.0]);
    pts.push([0.0, f32::INFINITY, 1.0]);
    m.add_frame(&frame(10, vec![seg(pts, feat(8, 0), "a", 0.5)]))
        .unwrap();
    assert_eq!(m.stats().nonfinite_points_dropped, 2);
    // The failed frames changed nothing.
    assert_eq!(m.stats().frames, 2);
}

#[test]
fn output_identical_at_one_and_two_threads() {
    let (frames, _) = synthetic_stream(&SyntheticConfig {
        frames: 120,
        objects: 30,
        segments_per_frame: 12,
        points_per_segment: 300,
        feature_dim: 32,
        ..SyntheticConfig::default()
    });
    let config = MapperConfig {
        post_merge_every_frames: 10,
        ..MapperConfig::default()
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let m = pool.install(|| map_frames(&frames, &config, None).unwrap());
        serde_json::to_string(&m).unwrap()
    };
    let one = run(1);
    assert_eq!(one, run(2));
    assert_eq!(one, run(3));
}

#[test]
fn synthetic_boxes_are_recovered() {
    let (frames, boxes) = synthetic_stream(&SyntheticConfig {
        frames: 200,
        objects: 40,
        segments_per_frame: 15,
        points_per_segment: 400,
        feature_dim: 64,
        ..SyntheticConfig::default()
    });
    let m = map_frames(&frames, &MapperConfig::default(), None).unwrap();
    // Every fused object lies near a box of its label (no fragments far from truth), and most
    // boxes are found exactly once.
    let mut found = vec![0usize; boxes.len()];
    for o in &m.objects {
        let best = boxes
            .iter()
            .enumerate()
            .filter(|(_, b)| b.label == o.label)
            .map(|(i, b)| {
                let d: f64 = (0..3).map(|a| (o.centroid[a] - b.center[a]).powi(2)).sum();
                (d.sqrt(), i)
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap();
        assert!(best.0 < 0.5, "object {} is {} m from its box", o.id, best.0);
        found[best.1] += 1;
    }
    let once = found.iter().filter(|&&n| n == 1).count();
    assert!(once as f64 >= 0.8 * boxes.len() as f64, "{found:?}");
}

/// Points on a `h × d` rectangle in the plane x = `x` (y from `y0`, z from `z0`), spacing `step`.
fn wall(x: f32, y0: f32, z0: f32, h: f32, d: f32, step: f32) -> Vec<[f32; 3]> {
    plate(y0, z0, x, h, d, step)
        .into_iter()
        .map(|[y, z, x]| [x, y, z])
        .collect()
}

/// A sofa seen one face at a time: the back (x ≈ 0, 2 m × 0.8 m) and the seat (z ≈ 0.41,
/// 0.75 m deep, starting 5 cm in front of the back), three views each, features `back_f` and
/// `seat_f`. The faces share only the seam, so no segment passes the O test against the other
/// face.
fn sofa_faces(back_f: &[f32], seat_f: &[f32]) -> Vec<Frame> {
    let back = wall(0.0125, 0.0, 0.0, 2.0, 0.8, 0.025);
    let seat = plate(0.05, 0.0, 0.4125, 0.75, 2.0, 0.025);
    (0..6)
        .map(|i| {
            let s = if i % 2 == 0 {
                seg(back.clone(), back_f.to_vec(), "sofa", 0.9)
            } else {
                seg(seat.clone(), seat_f.to_vec(), "sofa", 0.9)
            };
            frame(i, vec![s])
        })
        .collect()
}

fn unit(v: &[f32]) -> Vec<f32> {
    let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    v.iter().map(|x| x / n).collect()
}

#[test]
fn fragments_of_one_large_object_are_joined_by_post_merge() {
    // cos(back, seat) = 0.96 / 1.04 ≈ 0.92: passes C (0.75) and the fragment test (0.9).
    let back_f = unit(&[1.0, 0.2, 0.0, 0.0]);
    let seat_f = unit(&[1.0, -0.2, 0.0, 0.0]);
    let frames = sofa_faces(&back_f, &seat_f);
    let apart = map_frames(
        &frames,
        &MapperConfig {
            fragment_join: false,
            ..MapperConfig::default()
        },
        None,
    )
    .unwrap();
    assert_eq!(
        apart.objects.len(),
        2,
        "the O test alone keeps the faces apart"
    );
    let m = map_frames(&frames, &MapperConfig::default(), None).unwrap();
    assert_eq!(m.objects.len(), 1, "{:?}", m.stats);
    assert_eq!(m.stats.post_merges, 1);
    let o = &m.objects[0];
    assert_eq!(o.detection_count, 6);
    // The joined box spans back and seat; the centroid lies between the faces.
    assert!(o.bbox_min[0] < 0.02 && o.bbox_max[0] > 0.78, "{o:?}");
    assert!(
        o.centroid[0] > 0.1 && o.centroid[0] < 0.5,
        "{:?}",
        o.centroid
    );
    // Every frame now names the one object.
    assert!(m.frames.iter().all(|f| f.object_ids == vec![ObjectId(0)]));
}

#[test]
fn fragment_join_needs_the_semantic_test_too() {
    // cos = 0.8: passes C (0.75), fails the fragment join's 0.9, so the faces stay apart.
    let back_f = unit(&[1.0, 0.5, 0.0, 0.0]);
    let seat_f = unit(&[1.0, -0.5, 0.0, 0.0]);
    let m = map_frames(
        &sofa_faces(&back_f, &seat_f),
        &MapperConfig::default(),
        None,
    )
    .unwrap();
    assert_eq!(m.objects.len(), 2);
    assert_eq!(m.stats.post_merges, 0);
}

#[test]
fn same_category_objects_0_4_m_apart_stay_apart_under_fragment_join() {
    // Two identical chairs (seat + back), same label and feature (cos 1), 0.4 m apart.
    let f = feat(8, 3);
    let chair = |x0: f32| {
        let mut p = plate(x0, 0.0, 0.4625, 0.45, 0.45, 0.025);
        p.extend(wall(x0 + 0.0125, 0.0, 0.4875, 0.45, 0.4, 0.025));
        p
    };
    let (a, b) = (chair(0.0), chair(0.85));
    let frames: Vec<Frame> = (0..4)
        .map(|i| {
            frame(
                i,
                vec![
                    seg(a.clone(), f.clone(), "chair", 0.9),
                    seg(b.clone(), f.clone(), "chair", 0.9),
                ],
            )
        })
        .collect();
    let m = map_frames(&frames, &MapperConfig::default(), None).unwrap();
    assert_eq!(m.objects.len(), 2, "{:?}", m.stats);
    assert_eq!(m.stats.post_merges, 0);
    assert!(m.objects.iter().all(|o| o.detection_count == 4));
}

#[test]
fn fragment_config_is_checked() {
    for (c, field) in [
        (
            MapperConfig {
                fragment_radius_m: 1.0,
                ..MapperConfig::default()
            },
            "fragment_radius_m",
        ),
        (
            MapperConfig {
                fragment_contact: 1.5,
                ..MapperConfig::default()
            },
            "fragment_contact",
        ),
        (
            MapperConfig {
                fragment_margin_m: 0.0,
                ..MapperConfig::default()
            },
            "fragment_margin_m",
        ),
    ] {
        match Mapper::new(c) {
            Err(MapError::Config { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: {:?}", other.err()),
        }
    }
}
