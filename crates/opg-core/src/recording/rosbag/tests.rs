use super::*;
use crate::recording::{CameraIntrinsics, Detection, Segment};
use nalgebra::UnitQuaternion;

const NS: u64 = 1_000_000_000;

/// The camera 0.2 m ahead of the base, 1 m up, optical frame (z forward = base x).
fn base_from_camera() -> Isometry3<f64> {
    let rot = UnitQuaternion::from_matrix(&nalgebra::Matrix3::new(
        0.0, 0.0, 1.0, //
        -1.0, 0.0, 0.0, //
        0.0, -1.0, 0.0,
    ));
    Isometry3::from_parts(Translation3::new(0.2, 0.0, 1.0), rot)
}

fn frame(index: u32, stamp_ns: u64, x: f64, yaw: f64) -> Frame {
    let base = Isometry3::new(
        nalgebra::Vector3::new(x, 0.5 * x, 0.0),
        nalgebra::Vector3::z() * yaw,
    );
    let feature = vec![0.6f32, 0.8, 0.0];
    Frame {
        index,
        stamp_ns,
        world_from_base_odom: Pose3::from_isometry(&base),
        world_from_base_truth: None,
        world_from_camera: Pose3::from_isometry(&(base * base_from_camera())),
        intrinsics: CameraIntrinsics {
            width: 64,
            height: 48,
            fx: 50.0,
            fy: 50.0,
            cx: 32.0,
            cy: 24.0,
        },
        segments: vec![Segment {
            points_in_camera: vec![[0.1, 0.2, 2.0], [0.15, 0.2, 2.1]],
            feature: feature.clone(),
            label: "chair".into(),
            caption: String::new(),
            confidence: 0.9,
            mask_centroid_px: [30.0, 20.0],
            mask_area_px: 40,
        }],
        structure_points_in_camera: vec![[0.0, 1.0, 3.0]],
        detections: vec![Detection {
            bearing_rad: 0.3,
            range_m: Some(2.0),
            label: "chair".into(),
            feature,
            confidence: 0.8,
        }],
        detection_fov_rad: 1.5,
    }
}

fn frames() -> Vec<Frame> {
    (0..5)
        .map(|i| {
            frame(
                i,
                u64::from(i) * NS / 10,
                f64::from(i) * 0.3,
                f64::from(i) * 0.2,
            )
        })
        .collect()
}

fn close(a: &Pose3, b: &Pose3) -> bool {
    let d = a.to_isometry().inverse() * b.to_isometry();
    d.translation.vector.norm() < 1e-12 && d.rotation.angle() < 1e-12
}

#[test]
fn an_exported_recording_reads_back_into_its_frames() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("run.mcap");
    let original = frames();
    write_rosbag(&bag, &original).unwrap();
    assert!(!is_opg_recording(&bag).unwrap());
    let got = read_rosbag(&bag, &BagInput::default()).unwrap();
    assert_eq!(got.frames.len(), original.len());
    assert_eq!(got.sources.segments_topic, BAG_TOPIC_SEGMENTS);
    assert_eq!(got.sources.odom_topic, BAG_TOPIC_ODOM);
    assert_eq!(got.sources.base_frame, "base_link");
    assert_eq!(got.sources.camera_frame, "camera_optical");
    assert_eq!(got.sources.base_from_camera_source, BAG_TOPIC_TF_STATIC);
    assert_eq!(got.sources.frames_with_structure, 5);
    assert_eq!(got.sources.frames_with_detections, 5);
    assert_eq!(got.meta.feature_dim, 3);
    for (g, o) in got.frames.iter().zip(&original) {
        assert!(close(&g.world_from_camera, &o.world_from_camera), "{g:?}");
        let mut g = g.clone();
        g.world_from_camera = o.world_from_camera;
        assert_eq!(&g, o);
    }
}

#[test]
fn bag_info_counts_topics_and_measures_the_odometry_path() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("run.mcap");
    let f = frames();
    write_rosbag(&bag, &f).unwrap();
    let info = bag_info(&bag).unwrap();
    assert_eq!(info.profile, "ros2");
    assert!(!info.opg_recording);
    assert_eq!(info.messages, 1 + 4 * 5);
    let count = |t: &str| {
        info.channels
            .iter()
            .find(|c| c.topic == t)
            .unwrap()
            .messages
    };
    assert_eq!(count("/tf_static"), 1);
    assert_eq!(count("/odom"), 5);
    assert_eq!(info.odometry.len(), 1);
    let o = &info.odometry[0];
    // Straight steps of (0.3, 0.15) m.
    let expected = 4.0 * (0.3f64.powi(2) + 0.15f64.powi(2)).sqrt();
    assert!((o.path_length_m - expected).abs() < 1e-12, "{o:?}");
    assert_eq!(
        (o.frame_id.as_str(), o.child_frame_id.as_str()),
        ("odom", "base_link")
    );
    assert!(info.to_text().contains("path length"));
}

/// A channel of a test bag: topic, schema, messages (log time, bytes).
type TestChannel<'a> = (&'a str, &'a str, Vec<(u64, Vec<u8>)>);

/// A bag with the given channels.
fn custom_bag(path: &Path, channels: &[TestChannel<'_>]) {
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(std::io::BufWriter::new(
            std::fs::File::create(path).unwrap(),
        ))
        .unwrap();
    let mut seq = 0;
    for (topic, schema, msgs) in channels {
        let sid = w.add_schema(schema, "ros2msg", b"").unwrap();
        let cid = w.add_channel(sid, topic, "cdr", &BTreeMap::new()).unwrap();
        for (t, data) in msgs {
            seq += 1;
            let h = mcap::records::MessageHeader {
                channel_id: cid,
                sequence: seq,
                log_time: *t,
                publish_time: *t,
            };
            w.write_to_known_channel(&h, data).unwrap();
        }
    }
    w.finish().unwrap();
}

fn odom_msg(stamp: u64, x: f64, yaw: f64) -> (u64, Vec<u8>) {
    let iso = Isometry3::new(
        nalgebra::Vector3::new(x, 0.0, 0.0),
        nalgebra::Vector3::z() * yaw,
    );
    (
        stamp,
        encode_odometry(stamp, &Pose3::from_isometry(&iso)).unwrap(),
    )
}

fn seg_msg(f: &Frame) -> (u64, Vec<u8>) {
    (f.stamp_ns, codec::encode_segment_frame(f).unwrap())
}

#[test]
fn poses_between_odometry_samples_are_interpolated_and_extrinsics_can_be_given() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("b.mcap");
    let f = frame(0, NS / 2, 0.0, 0.0);
    let g = frame(1, 2 * NS + NS / 10, 0.0, 0.0);
    custom_bag(
        &bag,
        &[
            (
                "/wheel/odom",
                ODOMETRY,
                vec![
                    odom_msg(0, 0.0, 0.0),
                    odom_msg(NS, 1.0, 1.0),
                    odom_msg(2 * NS, 2.0, 1.0),
                ],
            ),
            (
                "/cam/segments",
                SEGMENT_FRAME,
                vec![seg_msg(&f), seg_msg(&g)],
            ),
        ],
    );
    // No /tf_static: the extrinsics must be given.
    let e = read_rosbag(&bag, &BagInput::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("--base-from-camera") && e.contains("no /tf_static"),
        "{e}"
    );
    let opts = BagInput {
        base_from_camera: Some(Pose3::from_isometry(&base_from_camera())),
        max_odom_gap_s: 1.0,
        ..BagInput::default()
    };
    let got = read_rosbag(&bag, &opts).unwrap();
    assert_eq!(got.sources.odom_topic, "/wheel/odom");
    assert_eq!(got.sources.base_from_camera_source, "option");
    assert_eq!(
        (got.sources.frames_interpolated, got.sources.frames_nearest),
        (1, 1)
    );
    let p = got.frames[0].world_from_base_odom.to_isometry();
    assert!((p.translation.x - 0.5).abs() < 1e-12);
    assert!((p.rotation.angle() - 0.5).abs() < 1e-12);
    // 0.1 s after the last sample: the nearest.
    let q = got.frames[1].world_from_base_odom.to_isometry();
    assert!((q.translation.x - 2.0).abs() < 1e-12);
    assert!(got.frames[1].structure_points_in_camera.is_empty());
    // Too far from any sample.
    let opts = BagInput {
        max_odom_gap_s: 0.05,
        ..opts
    };
    let e = read_rosbag(&bag, &opts).unwrap_err().to_string();
    assert!(
        e.contains("/cam/segments")
            && e.contains("logged at 500000000 ns")
            && e.contains("no odometry on /wheel/odom"),
        "{e}"
    );
}

#[test]
fn static_transforms_chain_to_the_camera() {
    let t = |parent: &str, child: &str, x: f64| StaticTransform {
        parent: parent.into(),
        child: child.into(),
        parent_from_child: Pose3::from_isometry(&Isometry3::translation(x, 0.0, 0.0)),
    };
    let chain = [
        t("base_link", "shell", 1.0),
        t("shell", "cam_link", 0.5),
        t("cam_link", "cam_optical", 0.25),
        t("base_link", "wheel", 3.0),
    ];
    let p = lookup_static(&chain, "base_link", "cam_optical").unwrap();
    assert!((p.translation[0] - 1.75).abs() < 1e-12);
    let p = lookup_static(&chain, "wheel", "cam_optical").unwrap();
    assert!((p.translation[0] + 1.25).abs() < 1e-12);
    assert!(lookup_static(&chain, "base_link", "elsewhere").is_none());
    let looped = [t("a", "b", 1.0), t("b", "a", 1.0)];
    assert!(lookup_static(&looped, "a", "c").is_none());
}

#[test]
fn malformed_bags_give_errors_that_name_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let f = frame(0, NS, 0.0, 0.0);
    let read = |name: &str, channels: &[TestChannel<'_>]| {
        let bag = dir.path().join(name);
        custom_bag(&bag, channels);
        read_rosbag(&bag, &BagInput::default())
            .unwrap_err()
            .to_string()
    };
    // No odometry.
    let e = read("a.mcap", &[("/segments", SEGMENT_FRAME, vec![seg_msg(&f)])]);
    assert!(
        e.contains("no `nav_msgs/msg/Odometry` channel") && e.contains("/segments"),
        "{e}"
    );
    // No segments, detections only.
    let e = read(
        "b.mcap",
        &[
            ("/odom", ODOMETRY, vec![odom_msg(NS, 0.0, 0.0)]),
            (
                "/detections",
                PANORAMIC_DETECTIONS,
                vec![(NS, codec::encode_detections(&f).unwrap())],
            ),
        ],
    );
    assert!(
        e.contains("no `opg_msgs/msg/SegmentFrame` channel") && e.contains("bearings only"),
        "{e}"
    );
    // A truncated odometry message.
    let mut bad = odom_msg(NS, 0.0, 0.0);
    bad.1.truncate(60);
    let e = read(
        "c.mcap",
        &[
            ("/odom", ODOMETRY, vec![(7, bad.1)]),
            ("/segments", SEGMENT_FRAME, vec![seg_msg(&f)]),
        ],
    );
    assert!(e.contains("topic /odom, message logged at 7 ns"), "{e}");
    // A non-unit quaternion.
    let mut p = Pose3::IDENTITY;
    p.rotation_xyzw[3] = 2.0;
    let e = read(
        "d.mcap",
        &[
            (
                "/odom",
                ODOMETRY,
                vec![(9, encode_odometry(NS, &p).unwrap())],
            ),
            ("/segments", SEGMENT_FRAME, vec![seg_msg(&f)]),
        ],
    );
    assert!(e.contains("/odom") && e.contains("norm 2"), "{e}");
    // Two odometry channels, neither conventional.
    let e = read(
        "e.mcap",
        &[
            ("/a/odom", ODOMETRY, vec![odom_msg(NS, 0.0, 0.0)]),
            ("/b/odom", ODOMETRY, vec![odom_msg(NS, 0.0, 0.0)]),
            ("/segments", SEGMENT_FRAME, vec![seg_msg(&f)]),
        ],
    );
    assert!(
        e.contains("--odom-topic") && e.contains("/a/odom, /b/odom"),
        "{e}"
    );
    // A topic option that names a channel of another schema, or none.
    let bag = dir.path().join("e.mcap");
    let opts = BagInput {
        odom_topic: Some("/segments".into()),
        ..BagInput::default()
    };
    let e = read_rosbag(&bag, &opts).unwrap_err().to_string();
    assert!(
        e.contains("/segments") && e.contains("nav_msgs/msg/Odometry"),
        "{e}"
    );
    let opts = BagInput {
        odom_topic: Some("/nope".into()),
        ..BagInput::default()
    };
    let e = read_rosbag(&bag, &opts).unwrap_err().to_string();
    assert!(e.contains("no topic `/nope`"), "{e}");
    // Not MCAP at all.
    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"not an mcap file").unwrap();
    assert!(read_rosbag(&junk, &BagInput::default()).is_err());
    assert!(bag_info(&junk).is_err());
}

#[test]
fn an_opg_recording_is_told_apart() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec.mcap");
    let meta = RecordingMeta {
        scene: "t".into(),
        seed: 0,
        feature_dim: 3,
        sensor_config_json: "{}".into(),
        generator: "test".into(),
    };
    crate::recording::write_recording_file(&rec, &meta, frames(), &Default::default()).unwrap();
    assert!(is_opg_recording(&rec).unwrap());
    let e = read_rosbag(&rec, &BagInput::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("opg recording"), "{e}");
    let info = bag_info(&rec).unwrap();
    assert!(info.opg_recording);
    assert!(info.odometry.is_empty());
}

#[test]
fn a_cloud_of_another_sensor_is_not_structure_unless_named() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("lidar.mcap");
    let f = frame(0, NS, 0.0, 0.0);
    // The same cloud, in a frame whose name has the camera frame's length.
    let mut cloud = codec::encode_structure(&f).unwrap();
    let at = cloud
        .windows(14)
        .position(|w| w == b"camera_optical")
        .unwrap();
    cloud[at..at + 14].copy_from_slice(b"lidar_frame_xx");
    custom_bag(
        &bag,
        &[
            ("/odom", ODOMETRY, vec![odom_msg(NS, 0.0, 0.0)]),
            ("/segments", SEGMENT_FRAME, vec![seg_msg(&f)]),
            ("/points", POINT_CLOUD2, vec![(NS, cloud)]),
        ],
    );
    let opts = BagInput {
        base_from_camera: Some(Pose3::IDENTITY),
        ..BagInput::default()
    };
    let got = read_rosbag(&bag, &opts).unwrap();
    assert_eq!(got.sources.structure_topic.as_deref(), Some("/points"));
    assert_eq!(got.sources.frames_with_structure, 0);
    assert!(got.frames[0].structure_points_in_camera.is_empty());
    let named = BagInput {
        structure_topic: Some("/points".into()),
        ..opts
    };
    let e = read_rosbag(&bag, &named).unwrap_err().to_string();
    assert!(
        e.contains("topic /points") && e.contains("`lidar_frame_xx`"),
        "{e}"
    );
}
