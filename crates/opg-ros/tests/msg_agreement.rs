//! The serde structs follow their `.msg` files field by field (names, order, types, arrays),
//! their CDR round-trips, and their rosbag2 schemas carry every dependency.

use opg_ros::bag::{cdr_bytes, from_cdr_bytes};
use opg_ros::idl;
use opg_ros::msg::*;

fn check<M: RosMessage + PartialEq + std::fmt::Debug>() {
    let from_struct = idl::serde_fields(&M::sample());
    let from_msg = idl::flat_fields(M::TYPE_NAME).unwrap();
    assert_eq!(from_struct, from_msg, "{}", M::TYPE_NAME);
    let bytes = cdr_bytes(&M::sample()).unwrap();
    assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
    assert_eq!(
        from_cdr_bytes::<M>(&bytes).unwrap(),
        M::sample(),
        "{}",
        M::TYPE_NAME
    );
    let schema = idl::ros2msg_schema(M::TYPE_NAME).unwrap();
    for dep in idl::dependencies(M::TYPE_NAME).unwrap() {
        let short = dep.replacen("/msg/", "/", 1);
        assert_eq!(
            schema.matches(&format!("MSG: {short}\n")).count(),
            1,
            "{dep} in {}",
            M::TYPE_NAME
        );
    }
}

#[test]
fn every_message_agrees_with_its_msg_file() {
    check::<Time>();
    check::<Duration>();
    check::<Header>();
    check::<StringMsg>();
    check::<UInt32>();
    check::<Empty>();
    check::<ColorRGBA>();
    check::<Vector3>();
    check::<Point>();
    check::<Quaternion>();
    check::<Pose>();
    check::<PoseStamped>();
    check::<Twist>();
    check::<TwistStamped>();
    check::<PoseWithCovariance>();
    check::<TwistWithCovariance>();
    check::<Odometry>();
    check::<Path>();
    check::<Clock>();
    check::<UVCoordinate>();
    check::<MeshFile>();
    check::<CompressedImage>();
    check::<Marker>();
    check::<MarkerArray>();
    check::<Detection>();
    check::<PanoramicDetections>();
    check::<NavStatus>();
}

#[test]
fn the_check_sees_a_renamed_or_retyped_field() {
    #[derive(serde::Serialize)]
    struct WrongTwist {
        linear: Vector3,
        angular_z: f64,
    }
    let wrong = idl::serde_fields(&WrongTwist {
        linear: Vector3::default(),
        angular_z: 0.0,
    });
    assert_ne!(wrong, idl::flat_fields("geometry_msgs/msg/Twist").unwrap());
    #[derive(serde::Serialize)]
    struct F32Header {
        stamp: (f32, u32),
        frame_id: String,
    }
    let f = idl::serde_fields(&F32Header {
        stamp: (0.0, 0),
        frame_id: String::new(),
    });
    assert_ne!(f, idl::flat_fields("std_msgs/msg/Header").unwrap());
}

#[test]
fn the_ros_package_lists_every_message() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../opg-core/msg/opg_msgs");
    let cmake = std::fs::read_to_string(dir.join("CMakeLists.txt")).unwrap();
    let xml = std::fs::read_to_string(dir.join("package.xml")).unwrap();
    assert!(xml.contains("<name>opg_msgs</name>"));
    for (name, text) in opg_core::recording::OPG_MSGS {
        assert!(
            cmake.contains(&format!("\"msg/{name}.msg\"")),
            "{name} missing from CMakeLists.txt"
        );
        assert_eq!(
            std::fs::read_to_string(dir.join(format!("msg/{name}.msg"))).unwrap(),
            text
        );
    }
    let files = std::fs::read_dir(dir.join("msg")).unwrap().count();
    assert_eq!(files, opg_core::recording::OPG_MSGS.len());
}

#[test]
fn malformed_cdr_is_an_error_not_a_panic() {
    assert!(from_cdr_bytes::<Odometry>(&[0, 1]).is_err());
    assert!(from_cdr_bytes::<Odometry>(&[0, 0, 0, 0, 1, 2]).is_err());
    let mut b = cdr_bytes(&PanoramicDetections::sample()).unwrap();
    b.truncate(b.len() - 3);
    assert!(from_cdr_bytes::<PanoramicDetections>(&b).is_err());
    // A huge sequence length with nothing behind it.
    let mut h = vec![0, 1, 0, 0];
    h.extend_from_slice(&[0xff; 64]);
    assert!(from_cdr_bytes::<MarkerArray>(&h).is_err());
}

#[test]
fn a_recorded_bag_is_rosbag2_mcap_and_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let mut w = opg_ros::bag::BagWriter::create(&path).unwrap();
    let twist = Twist::planar(0.25, 0.0, -0.5);
    let status = NavStatus {
        state: "servoing".into(),
        route: vec![3, 1, 4],
        ..NavStatus::default()
    };
    w.write("/cmd_vel", 10, 9, &twist).unwrap();
    w.write("/opg/status", 11, 11, &status).unwrap();
    w.write("/cmd_vel", 12, 12, &twist).unwrap();
    assert!(!path.exists(), "the bag is visible before it is finished");
    assert_eq!(w.messages(), 3);
    w.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert!(!dir.path().join("run.mcap.part").exists());
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut topics: Vec<_> = summary
        .channels
        .values()
        .map(|c| {
            let s = c.schema.as_ref().unwrap();
            assert_eq!(s.encoding, "ros2msg");
            assert_eq!(
                s.data.as_ref(),
                idl::ros2msg_schema(&s.name).unwrap().as_bytes()
            );
            assert_eq!(c.message_encoding, "cdr");
            (c.topic.clone(), s.name.clone())
        })
        .collect();
    topics.sort();
    assert_eq!(
        topics,
        [
            (
                "/cmd_vel".to_string(),
                "geometry_msgs/msg/Twist".to_string()
            ),
            (
                "/opg/status".to_string(),
                "opg_msgs/msg/NavStatus".to_string()
            ),
        ]
    );
    let first = mcap::read::LinearReader::new(&bytes)
        .unwrap()
        .next()
        .unwrap()
        .unwrap();
    let mcap::records::Record::Header(h) = first else {
        panic!("the first record is not the header: {first:?}");
    };
    assert_eq!(h.profile, "ros2");
    let msgs: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    assert_eq!(msgs.len(), 3);
    assert_eq!(msgs[0].log_time, 10);
    assert_eq!(msgs[0].publish_time, 9);
    assert_eq!(from_cdr_bytes::<Twist>(&msgs[0].data).unwrap(), twist);
    assert_eq!(from_cdr_bytes::<NavStatus>(&msgs[1].data).unwrap(), status);
}
