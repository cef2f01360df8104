//! Channels, schema names and the `ros2msg` schema texts of a recording (docs/recording-format.md).
//!
//! The `.msg` files live in `crates/opg-core/msg/`; a schema is the main definition followed by
//! every definition it depends on, each after the separator line that ROS 2 tools
//! (`mcap-ros2-support`, rosbag2) expect.

/// The topic of the odometry base pose (`geometry_msgs/msg/PoseStamped`, frame `odom`).
pub const TOPIC_POSE_ODOM: &str = "/opg/pose/odom";
/// The topic of the true base pose (`geometry_msgs/msg/PoseStamped`, frame `world`; simulator
/// ground truth, absent from real recordings).
pub const TOPIC_POSE_TRUTH: &str = "/opg/pose/truth";
/// The topic of the camera segments (`opg_msgs/msg/SegmentFrame`).
pub const TOPIC_SEGMENTS: &str = "/opg/segments";
/// The topic of the structure points (`sensor_msgs/msg/PointCloud2`, frame `camera_optical`).
pub const TOPIC_STRUCTURE: &str = "/opg/structure";
/// The topic of the panoramic detections (`opg_msgs/msg/PanoramicDetections`).
pub const TOPIC_DETECTIONS: &str = "/opg/detections";

/// The name of the MCAP metadata record that describes the recording.
pub const METADATA_NAME: &str = "opg.recording";
/// The recording format version written into the metadata (`format_version`).
pub const FORMAT_VERSION: &str = "2";

/// The MCAP profile of the file (ROS 2 messages).
pub(crate) const PROFILE: &str = "ros2";
/// The schema encoding.
pub(crate) const SCHEMA_ENCODING: &str = "ros2msg";
/// The message encoding.
pub(crate) const MESSAGE_ENCODING: &str = "cdr";

/// `header.frame_id` of each channel.
pub(crate) const FRAME_ODOM: &str = "odom";
pub(crate) const FRAME_WORLD: &str = "world";
pub(crate) const FRAME_CAMERA: &str = "camera_optical";
pub(crate) const FRAME_BASE: &str = "base_link";

pub(crate) const POSE_STAMPED: &str = "geometry_msgs/msg/PoseStamped";
pub(crate) const SEGMENT_FRAME: &str = "opg_msgs/msg/SegmentFrame";
pub(crate) const POINT_CLOUD2: &str = "sensor_msgs/msg/PointCloud2";
pub(crate) const PANORAMIC_DETECTIONS: &str = "opg_msgs/msg/PanoramicDetections";

macro_rules! msg {
    ($pkg:literal, $name:literal) => {
        (
            concat!($pkg, "/", $name),
            include_str!(concat!("../../msg/", $pkg, "/msg/", $name, ".msg")),
        )
    };
}

type Def = (&'static str, &'static str);

const TIME: Def = msg!("builtin_interfaces", "Time");
const HEADER: Def = msg!("std_msgs", "Header");
const POINT: Def = msg!("geometry_msgs", "Point");
const QUATERNION: Def = msg!("geometry_msgs", "Quaternion");
const POSE: Def = msg!("geometry_msgs", "Pose");
const POSE_STAMPED_DEF: Def = msg!("geometry_msgs", "PoseStamped");
const POINT_FIELD: Def = msg!("sensor_msgs", "PointField");
const POINT_CLOUD2_DEF: Def = msg!("sensor_msgs", "PointCloud2");
const INTRINSICS: Def = msg!("opg_msgs", "CameraIntrinsics");
const SEGMENT: Def = msg!("opg_msgs", "Segment");
const SEGMENT_FRAME_DEF: Def = msg!("opg_msgs", "SegmentFrame");
const DETECTION: Def = msg!("opg_msgs", "Detection");
const PANORAMIC_DETECTIONS_DEF: Def = msg!("opg_msgs", "PanoramicDetections");

const NAV_STATUS: Def = msg!("opg_msgs", "NavStatus");

// The standard messages of a rosbag2 input (`super::rosbag`): odometry and static transforms.
pub(crate) const ODOMETRY: &str = "nav_msgs/msg/Odometry";
pub(crate) const TF_MESSAGE: &str = "tf2_msgs/msg/TFMessage";
const ODOMETRY_DEF: Def = msg!("nav_msgs", "Odometry");
const POSE_WITH_COVARIANCE: Def = msg!("geometry_msgs", "PoseWithCovariance");
const TWIST_WITH_COVARIANCE: Def = msg!("geometry_msgs", "TwistWithCovariance");
const TWIST: Def = msg!("geometry_msgs", "Twist");
const VECTOR3: Def = msg!("geometry_msgs", "Vector3");
const TF_MESSAGE_DEF: Def = msg!("tf2_msgs", "TFMessage");
const TRANSFORM_STAMPED: Def = msg!("geometry_msgs", "TransformStamped");
const TRANSFORM: Def = msg!("geometry_msgs", "Transform");

/// Every message of the `opg_msgs` package (`crates/opg-core/msg/opg_msgs/`, a ROS 2 package:
/// `package.xml`, `CMakeLists.txt`, `msg/`): `(name, .msg text)`. The recordings use all but
/// `NavStatus`, which the ROS node (`opg-ros`) publishes.
pub const OPG_MSGS: [(&str, &str); 6] = [
    ("CameraIntrinsics", INTRINSICS.1),
    ("Detection", DETECTION.1),
    ("NavStatus", NAV_STATUS.1),
    ("PanoramicDetections", PANORAMIC_DETECTIONS_DEF.1),
    ("Segment", SEGMENT.1),
    ("SegmentFrame", SEGMENT_FRAME_DEF.1),
];

/// The separator between definitions in a `ros2msg` schema.
const SEPARATOR: &str =
    "================================================================================\n";

/// A `ros2msg` schema: the `main` definition `(name, text)`, then each dependency after the
/// separator line and `MSG: pkg/Name` that rosbag2 and `mcap-ros2-support` expect (names in the
/// `pkg/Name` form, without `msg/`). For the schema text of an [`super::ExtraChannel`].
pub fn ros2msg_schema(main: (&str, &str), deps: &[(&str, &str)]) -> String {
    compose(main, deps)
}

fn compose(main: (&str, &str), deps: &[(&str, &str)]) -> String {
    let mut s = String::from(main.1);
    for (name, text) in deps {
        if !s.ends_with('\n') {
            s.push('\n');
        }
        s.push_str(SEPARATOR);
        s.push_str("MSG: ");
        s.push_str(name);
        s.push('\n');
        s.push_str(text);
    }
    s
}

/// The `ros2msg` schema text of `schema_name` (one of the four schemas a recording uses, or
/// the odometry and transform messages a rosbag2 export writes).
pub(crate) fn schema_text(schema_name: &str) -> Option<String> {
    let pose = [HEADER, TIME, POSE, POINT, QUATERNION];
    Some(match schema_name {
        POSE_STAMPED => compose(POSE_STAMPED_DEF, &pose),
        SEGMENT_FRAME => compose(
            SEGMENT_FRAME_DEF,
            &[&pose[..], &[INTRINSICS, SEGMENT]].concat(),
        ),
        POINT_CLOUD2 => compose(POINT_CLOUD2_DEF, &[HEADER, TIME, POINT_FIELD]),
        PANORAMIC_DETECTIONS => compose(
            PANORAMIC_DETECTIONS_DEF,
            &[&pose[..], &[DETECTION]].concat(),
        ),
        ODOMETRY => compose(
            ODOMETRY_DEF,
            &[
                HEADER,
                TIME,
                POSE_WITH_COVARIANCE,
                POSE,
                POINT,
                QUATERNION,
                TWIST_WITH_COVARIANCE,
                TWIST,
                VECTOR3,
            ],
        ),
        TF_MESSAGE => compose(
            TF_MESSAGE_DEF,
            &[
                TRANSFORM_STAMPED,
                HEADER,
                TIME,
                TRANSFORM,
                VECTOR3,
                QUATERNION,
            ],
        ),
        _ => return None,
    })
}

/// The schema name each known topic must carry.
pub(crate) fn schema_of_topic(topic: &str) -> Option<&'static str> {
    match topic {
        TOPIC_POSE_ODOM | TOPIC_POSE_TRUTH => Some(POSE_STAMPED),
        TOPIC_SEGMENTS => Some(SEGMENT_FRAME),
        TOPIC_STRUCTURE => Some(POINT_CLOUD2),
        TOPIC_DETECTIONS => Some(PANORAMIC_DETECTIONS),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schemas_contain_every_dependency_once() {
        let s = schema_text(SEGMENT_FRAME).unwrap();
        for dep in [
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/Pose",
            "geometry_msgs/Point",
            "geometry_msgs/Quaternion",
            "opg_msgs/CameraIntrinsics",
            "opg_msgs/Segment",
        ] {
            assert_eq!(s.matches(&format!("MSG: {dep}\n")).count(), 1, "{dep}");
        }
        assert!(s.starts_with("# All segments"));
        assert!(schema_text("nope/msg/Nope").is_none());
    }
}
