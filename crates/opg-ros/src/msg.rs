//! The ROS 2 messages the node exchanges, as serde structs whose fields follow the `.msg`
//! definitions field by field, in order (ros2-client serialises them to CDR in field order;
//! `tests/msg_agreement.rs` checks every struct against its `.msg` file).
//!
//! - Standard interfaces (`std_msgs`, `geometry_msgs`, `nav_msgs`, `visualization_msgs`,
//!   `rosgraph_msgs`, ROS 2 Jazzy): copies of their `.msg` files are in `crates/opg-ros/msg/`
//!   (Apache-2.0, see `msg/NOTICE`), for the agreement test and the rosbag2 schemas.
//! - `opg_msgs`: the project's own package, a ROS package (`package.xml`, `CMakeLists.txt`,
//!   `msg/`) in `crates/opg-core/msg/opg_msgs/` that a ROS 2 workspace builds for rclcpp and
//!   rclpy peers; opg-core's recordings use the same messages.
//!
//! Frames and units are ROS's (REP-103: metres, radians, x forward, y left; REP-105 frames
//! `map`, `odom`, `base_link`).

use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

/// A message type: its ROS name and a sample value with every sequence non-empty (the
/// agreement test walks the sample's fields).
pub trait RosMessage: Serialize + for<'de> Deserialize<'de> + Clone + Send + 'static {
    /// The ROS type name, `pkg/msg/Name`.
    const TYPE_NAME: &'static str;
    /// A value whose sequences each hold one element.
    fn sample() -> Self;
}

macro_rules! ros_message {
    ($ty:ty, $name:literal, $sample:expr) => {
        impl RosMessage for $ty {
            const TYPE_NAME: &'static str = $name;
            fn sample() -> Self {
                $sample
            }
        }
    };
}

/// The package and name of a `pkg/msg/Name` type name.
pub fn split_type_name(type_name: &str) -> Option<(&str, &str)> {
    let mut it = type_name.split('/');
    match (it.next(), it.next(), it.next(), it.next()) {
        (Some(p), Some("msg"), Some(n), None) => Some((p, n)),
        _ => None,
    }
}

/// `builtin_interfaces/Time`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds in [0, 1e9).
    pub nanosec: u32,
}

impl Time {
    /// The time `ns` nanoseconds after the epoch (clamped to what `sec: i32` holds).
    pub fn from_nanos(ns: i64) -> Time {
        let sec = ns.div_euclid(1_000_000_000);
        let nanosec = ns.rem_euclid(1_000_000_000) as u32;
        match i32::try_from(sec) {
            Ok(sec) => Time { sec, nanosec },
            Err(_) if sec < 0 => Time {
                sec: i32::MIN,
                nanosec: 0,
            },
            Err(_) => Time {
                sec: i32::MAX,
                nanosec: 999_999_999,
            },
        }
    }

    /// Nanoseconds after the epoch; `None` when `nanosec` is not below 1e9.
    pub fn to_nanos(self) -> Option<i64> {
        (self.nanosec < 1_000_000_000)
            .then(|| i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec))
    }
}
ros_message!(Time, "builtin_interfaces/msg/Time", Time::default());

/// `builtin_interfaces/Duration`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Duration {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds in [0, 1e9).
    pub nanosec: u32,
}
ros_message!(
    Duration,
    "builtin_interfaces/msg/Duration",
    Duration::default()
);

/// `std_msgs/Header`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Acquisition time.
    pub stamp: Time,
    /// The frame the data is in.
    pub frame_id: String,
}
ros_message!(Header, "std_msgs/msg/Header", Header::default());

impl Header {
    /// A header at `stamp_ns` in `frame`.
    pub fn at(stamp_ns: i64, frame: &str) -> Header {
        Header {
            stamp: Time::from_nanos(stamp_ns),
            frame_id: frame.to_string(),
        }
    }
}

/// `std_msgs/String`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StringMsg {
    /// The text.
    pub data: String,
}
ros_message!(StringMsg, "std_msgs/msg/String", StringMsg::default());

/// `std_msgs/UInt32`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct UInt32 {
    /// The value.
    pub data: u32,
}
ros_message!(UInt32, "std_msgs/msg/UInt32", UInt32::default());

/// `std_msgs/Empty` (its CDR form has the one placeholder byte that rosidl adds).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Empty {
    /// rosidl's placeholder member of an empty structure.
    pub structure_needs_at_least_one_member: u8,
}
ros_message!(Empty, "std_msgs/msg/Empty", Empty::default());

/// `std_msgs/ColorRGBA`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRGBA {
    /// Red in [0, 1].
    pub r: f32,
    /// Green in [0, 1].
    pub g: f32,
    /// Blue in [0, 1].
    pub b: f32,
    /// Opacity in [0, 1].
    pub a: f32,
}
ros_message!(ColorRGBA, "std_msgs/msg/ColorRGBA", ColorRGBA::default());

/// `geometry_msgs/Vector3`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}
ros_message!(Vector3, "geometry_msgs/msg/Vector3", Vector3::default());

/// `geometry_msgs/Point`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// z (m).
    pub z: f64,
}
ros_message!(Point, "geometry_msgs/msg/Point", Point::default());

/// `geometry_msgs/Quaternion`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion::from_yaw(0.0)
    }
}
ros_message!(
    Quaternion,
    "geometry_msgs/msg/Quaternion",
    Quaternion::default()
);

impl Quaternion {
    /// The rotation by `yaw_rad` about z.
    pub fn from_yaw(yaw_rad: f64) -> Quaternion {
        let (s, c) = (yaw_rad / 2.0).sin_cos();
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }

    /// The heading about z (rad, in (−π, π]) of the rotation (normalised first); `None` for a
    /// non-finite or zero quaternion.
    pub fn yaw(&self) -> Option<f64> {
        let n = (self.x * self.x + self.y * self.y + self.z * self.z + self.w * self.w).sqrt();
        if !n.is_finite() || n < 1e-9 {
            return None;
        }
        let (x, y, z, w) = (self.x / n, self.y / n, self.z / n, self.w / n);
        Some((2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z)))
    }
}

/// `geometry_msgs/Pose`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position (m).
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}
ros_message!(Pose, "geometry_msgs/msg/Pose", Pose::default());

impl Pose {
    /// A planar pose: at (x, y, 0) heading `yaw_rad`.
    pub fn planar(x_m: f64, y_m: f64, yaw_rad: f64) -> Pose {
        Pose {
            position: Point {
                x: x_m,
                y: y_m,
                z: 0.0,
            },
            orientation: Quaternion::from_yaw(yaw_rad),
        }
    }
}

/// `geometry_msgs/PoseStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}
ros_message!(
    PoseStamped,
    "geometry_msgs/msg/PoseStamped",
    PoseStamped::default()
);

/// `geometry_msgs/Twist`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity (m/s).
    pub linear: Vector3,
    /// Angular velocity (rad/s).
    pub angular: Vector3,
}
ros_message!(Twist, "geometry_msgs/msg/Twist", Twist::default());

impl Twist {
    /// A planar twist: `(v_x, v_y, ω_z)`.
    pub fn planar(vx: f64, vy: f64, wz: f64) -> Twist {
        Twist {
            linear: Vector3 {
                x: vx,
                y: vy,
                z: 0.0,
            },
            angular: Vector3 {
                x: 0.0,
                y: 0.0,
                z: wz,
            },
        }
    }

    /// Whether every component is 0.
    pub fn is_zero(&self) -> bool {
        [
            self.linear.x,
            self.linear.y,
            self.linear.z,
            self.angular.x,
            self.angular.y,
            self.angular.z,
        ]
        .iter()
        .all(|v| *v == 0.0)
    }
}

/// `geometry_msgs/TwistStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The twist.
    pub twist: Twist,
}
ros_message!(
    TwistStamped,
    "geometry_msgs/msg/TwistStamped",
    TwistStamped::default()
);

/// `geometry_msgs/PoseWithCovariance`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Row-major 6×6 covariance (x, y, z, rotations about x, y, z).
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        PoseWithCovariance {
            pose: Pose::default(),
            covariance: [0.0; 36],
        }
    }
}
ros_message!(
    PoseWithCovariance,
    "geometry_msgs/msg/PoseWithCovariance",
    PoseWithCovariance::default()
);

/// `geometry_msgs/TwistWithCovariance`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Row-major 6×6 covariance.
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        TwistWithCovariance {
            twist: Twist::default(),
            covariance: [0.0; 36],
        }
    }
}
ros_message!(
    TwistWithCovariance,
    "geometry_msgs/msg/TwistWithCovariance",
    TwistWithCovariance::default()
);

/// `nav_msgs/Odometry`: the base pose in `header.frame_id` (REP-105 `odom`), the twist in
/// `child_frame_id` (`base_link`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Stamp and the pose's frame.
    pub header: Header,
    /// The twist's frame.
    pub child_frame_id: String,
    /// The base pose.
    pub pose: PoseWithCovariance,
    /// The base twist.
    pub twist: TwistWithCovariance,
}
ros_message!(Odometry, "nav_msgs/msg/Odometry", Odometry::default());

/// `nav_msgs/Path`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Path {
    /// Stamp and frame.
    pub header: Header,
    /// The poses, in order.
    pub poses: Vec<PoseStamped>,
}
ros_message!(
    Path,
    "nav_msgs/msg/Path",
    Path {
        header: Header::default(),
        poses: vec![PoseStamped::default()],
    }
);

/// `rosgraph_msgs/Clock`: simulated time (`use_sim_time`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Clock {
    /// The time.
    pub clock: Time,
}
ros_message!(Clock, "rosgraph_msgs/msg/Clock", Clock::default());

/// `visualization_msgs/UVCoordinate`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct UVCoordinate {
    /// u.
    pub u: f32,
    /// v.
    pub v: f32,
}
ros_message!(
    UVCoordinate,
    "visualization_msgs/msg/UVCoordinate",
    UVCoordinate::default()
);

/// `visualization_msgs/MeshFile`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshFile {
    /// The file name.
    pub filename: String,
    /// Its bytes.
    pub data: Vec<u8>,
}
ros_message!(
    MeshFile,
    "visualization_msgs/msg/MeshFile",
    MeshFile {
        filename: String::new(),
        data: vec![0],
    }
);

/// `sensor_msgs/CompressedImage`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    /// Stamp and frame.
    pub header: Header,
    /// `jpeg`, `png`, …
    pub format: String,
    /// The image bytes.
    pub data: Vec<u8>,
}
ros_message!(
    CompressedImage,
    "sensor_msgs/msg/CompressedImage",
    CompressedImage {
        data: vec![0],
        ..CompressedImage::default()
    }
);

/// `visualization_msgs/Marker` (Jazzy's fields).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    /// Stamp and frame.
    pub header: Header,
    /// Namespace.
    pub ns: String,
    /// Id within the namespace.
    pub id: i32,
    /// [`Marker::CUBE`], [`Marker::SPHERE`], …
    #[serde(rename = "type")]
    pub type_: i32,
    /// [`Marker::ADD`], [`Marker::DELETEALL`], …
    pub action: i32,
    /// Pose.
    pub pose: Pose,
    /// Size (m).
    pub scale: Vector3,
    /// Colour.
    pub color: ColorRGBA,
    /// How long it lasts (0: forever).
    pub lifetime: Duration,
    /// Whether it moves with its frame.
    pub frame_locked: bool,
    /// Points (line lists, strips).
    pub points: Vec<Point>,
    /// Per-point colours.
    pub colors: Vec<ColorRGBA>,
    /// Texture resource.
    pub texture_resource: String,
    /// Texture.
    pub texture: CompressedImage,
    /// Texture coordinates.
    pub uv_coordinates: Vec<UVCoordinate>,
    /// Text (`TEXT_VIEW_FACING`).
    pub text: String,
    /// Mesh resource.
    pub mesh_resource: String,
    /// Mesh file.
    pub mesh_file: MeshFile,
    /// Whether the mesh's materials are used.
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    /// `type`: an arrow.
    pub const ARROW: i32 = 0;
    /// `type`: a box.
    pub const CUBE: i32 = 1;
    /// `type`: a sphere.
    pub const SPHERE: i32 = 2;
    /// `type`: a cylinder.
    pub const CYLINDER: i32 = 3;
    /// `type`: a polyline through `points`.
    pub const LINE_STRIP: i32 = 4;
    /// `type`: segments between pairs of `points`.
    pub const LINE_LIST: i32 = 5;
    /// `type`: a sphere at each of `points`.
    pub const SPHERE_LIST: i32 = 7;
    /// `type`: text facing the viewer.
    pub const TEXT_VIEW_FACING: i32 = 9;
    /// `action`: add or modify.
    pub const ADD: i32 = 0;
    /// `action`: delete every marker.
    pub const DELETEALL: i32 = 3;
}
ros_message!(
    Marker,
    "visualization_msgs/msg/Marker",
    Marker {
        points: vec![Point::default()],
        colors: vec![ColorRGBA::default()],
        texture: CompressedImage::sample(),
        uv_coordinates: vec![UVCoordinate::default()],
        mesh_file: MeshFile::sample(),
        ..Marker::default()
    }
);

/// `visualization_msgs/MarkerArray`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    /// The markers.
    pub markers: Vec<Marker>,
}
ros_message!(
    MarkerArray,
    "visualization_msgs/msg/MarkerArray",
    MarkerArray {
        markers: vec![Marker::sample()],
    }
);

/// `opg_msgs/Detection`: one panoramic object detection (base frame).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// Bearing (rad, counter-clockwise from base x, in (−π, π]).
    pub bearing_rad: f32,
    /// Whether `range_m` is meaningful.
    pub has_range: bool,
    /// Range (m).
    pub range_m: f32,
    /// The detector's label.
    pub label: String,
    /// The feature, L2-normalised, of the graph's feature dimension.
    pub feature: Vec<f32>,
    /// Confidence in [0, 1].
    pub confidence: f32,
}
ros_message!(
    Detection,
    "opg_msgs/msg/Detection",
    Detection {
        feature: vec![0.0],
        ..Detection::default()
    }
);

/// `opg_msgs/PanoramicDetections`: what the robot sees around it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PanoramicDetections {
    /// Acquisition time; frame `base_link`.
    pub header: Header,
    /// The frame index (a recording's; the node ignores it).
    pub frame_index: u32,
    /// The base pose from odometry (a recording's; the node reads `odom` instead).
    pub world_from_base: Pose,
    /// The detector's field of view (rad; 2π for a full panorama).
    pub fov_rad: f32,
    /// The detections.
    pub detections: Vec<Detection>,
}
impl PanoramicDetections {
    /// An observation (base frame) as detections stamped `stamp_ns` in `base_link`: what a
    /// detector (or the simulator) publishes. Bearings and ranges go to `float32`.
    pub fn from_observation(obs: &opg_core::observation::Observation, stamp_ns: i64) -> Self {
        PanoramicDetections {
            header: Header::at(stamp_ns, "base_link"),
            fov_rad: obs.fov_rad as f32,
            detections: obs
                .keypoints
                .iter()
                .map(|k| Detection {
                    bearing_rad: k.bearing_rad as f32,
                    has_range: k.range_m.is_some(),
                    range_m: k.range_m.unwrap_or(0.0) as f32,
                    label: k.label.clone(),
                    feature: k.feature.clone(),
                    confidence: k.confidence,
                })
                .collect(),
            ..PanoramicDetections::default()
        }
    }
}

ros_message!(
    PanoramicDetections,
    "opg_msgs/msg/PanoramicDetections",
    PanoramicDetections {
        detections: vec![Detection::sample()],
        ..PanoramicDetections::default()
    }
);

/// `opg_msgs/NavStatus`: the node's state (`crates/opg-core/msg/opg_msgs/msg/NavStatus.msg`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NavStatus {
    /// Stamp (the node's clock) and frame (`map`).
    pub header: Header,
    /// `idle`, `localising`, `servoing`, `reacquiring`, `approaching`, `arrived`, `gave_up`,
    /// `stopped`.
    pub state: String,
    /// The goal as given: the phrase, or `node N`; empty without one.
    pub goal: String,
    /// Whether `goal_node` is meaningful.
    pub has_goal_node: bool,
    /// The goal node.
    pub goal_node: u32,
    /// Whether `matched_object` is meaningful.
    pub has_matched_object: bool,
    /// The graph object the phrase matched.
    pub matched_object: u32,
    /// Its label.
    pub matched_label: String,
    /// Why it matched (room, supporter, relation), or why nothing matched.
    pub match_explanation: String,
    /// Why the robot is held still or gave up; empty while it drives.
    pub reason: String,
    /// The node the robot last stood at (`node N`; empty when unknown).
    pub current_node: String,
    /// The route's node ids, the goal last.
    pub route: Vec<u32>,
    /// What happened since the previous status, oldest first, one JSON object each.
    pub events: Vec<String>,
    /// Messages received on the node's subscriptions.
    pub messages_received: u64,
    /// Messages dropped as bad (malformed, non-finite, out of range, out-of-order stamps).
    pub messages_dropped: u64,
    /// The last drop: topic and why.
    pub last_drop: String,
    /// Times the watchdog zeroed the command for stale detections or odometry.
    pub stale_stops: u64,
}
ros_message!(
    NavStatus,
    "opg_msgs/msg/NavStatus",
    NavStatus {
        route: vec![0],
        events: vec![String::new()],
        ..NavStatus::default()
    }
);
