//! The node's parameters (docs/ros.md): topic names, frames, the safety limits and the
//! watchdog. Read from a ROS 2 parameter file (YAML, `NODE: {ros__parameters: {...}}` or a
//! plain mapping; JSON is YAML too) and declared as ROS parameters so that `ros2 param` sees
//! them.

use serde::{Deserialize, Serialize};
use std::path::Path;

/// Topic names (relative names resolve in the node's namespace).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Topics {
    /// In: `opg_msgs/PanoramicDetections`.
    pub detections: String,
    /// In: `nav_msgs/Odometry`.
    pub odom: String,
    /// In: `std_msgs/String`, a phrase.
    pub goal_text: String,
    /// In: `std_msgs/UInt32`, a node id.
    pub goal_node: String,
    /// In: `std_msgs/Empty`.
    pub cancel: String,
    /// Out: `geometry_msgs/Twist` or `TwistStamped`.
    pub cmd_vel: String,
    /// Out: `nav_msgs/Path`, the route's nodes in the `map` frame.
    pub route: String,
    /// Out: `visualization_msgs/MarkerArray`, transient local.
    pub graph_markers: String,
    /// Out: `std_msgs/String`, `node N`.
    pub current_node: String,
    /// Out: `opg_msgs/NavStatus`.
    pub status: String,
}

impl Default for Topics {
    fn default() -> Self {
        Topics {
            detections: "detections".into(),
            odom: "odom".into(),
            goal_text: "goal_text".into(),
            goal_node: "goal_node".into(),
            cancel: "cancel".into(),
            cmd_vel: "cmd_vel".into(),
            route: "opg/route".into(),
            graph_markers: "opg/graph_markers".into(),
            current_node: "opg/current_node".into(),
            status: "opg/status".into(),
        }
    }
}

/// Every parameter of the node.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NodeParams {
    /// Topic names.
    pub topics: Topics,
    /// Publish `TwistStamped` instead of `Twist` on `cmd_vel` (ros2_controllers' diff drive on
    /// Jazzy wants stamped).
    pub stamped_cmd_vel: bool,
    /// Take the time from `/clock` (`rosgraph_msgs/Clock`) instead of the system clock; the
    /// watchdog then runs on each clock message.
    pub use_sim_time: bool,
    /// The graph's frame (REP-105 `map`).
    pub map_frame: String,
    /// The robot's frame (`base_link`): `cmd_vel`'s and the detections'.
    pub base_frame: String,
    /// The command is zero no later than this after the newest detections or odometry stamp
    /// (s): the watchdog's deadline.
    pub stale_timeout_s: f64,
    /// Drive only with odometry (false: without odometry the previous command is taken as
    /// the motion, and only detections can go stale).
    pub require_odom: bool,
    /// The watchdog's rate on the system clock (Hz).
    pub watchdog_hz: f64,
    /// Speed limit (m/s; the norm of `(v_x, v_y)`).
    pub max_linear_m_s: f64,
    /// Turn-rate limit (rad/s).
    pub max_angular_rad_s: f64,
    /// Linear acceleration limit (m/s²; 0: none). Stops are never limited.
    pub max_linear_accel_m_s2: f64,
    /// Angular acceleration limit (rad/s²; 0: none). Stops are never limited.
    pub max_angular_accel_rad_s2: f64,
    /// The base's kinematics: `unicycle` (`(v, ω)`) or `holonomic` (`(v_x, v_y)`).
    pub drive: DriveKind,
    /// Servo law: `range_aided` (beyond the paper; default) or `bearing_only` (the paper's).
    pub servo: ServoKind,
    /// After arriving at a phrase's goal node, drive at the object while it is in view
    /// (beyond the paper; false: stop at the goal node, the paper's behaviour).
    pub final_approach: bool,
    /// The detections' nominal period (s): the final approach counts its timeouts in steps of
    /// it.
    pub detection_period_s: f64,
    /// Detections with more entries than this are dropped as bad.
    pub max_detections: usize,
    /// A stamp further than this ahead of the node's clock is dropped as bad (s).
    pub max_future_s: f64,
    /// Status at least this often (Hz; 0: only on changes).
    pub status_rate_hz: f64,
    /// The DDS domain (default: `ROS_DOMAIN_ID`, else 0).
    pub domain_id: Option<u16>,
    /// The node's name.
    pub node_name: String,
    /// The node's namespace.
    pub namespace: String,
}

/// The base's kinematics.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DriveKind {
    /// Differential drive: `(v, ω)`.
    Unicycle,
    /// Omnidirectional: `(v_x, v_y, ω)`.
    Holonomic,
}

/// The servo law.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ServoKind {
    /// Ranges fix the node's position each step (beyond the paper).
    RangeAided,
    /// Bearings only (the paper's §III-D.3).
    BearingOnly,
}

impl Default for NodeParams {
    fn default() -> Self {
        NodeParams {
            topics: Topics::default(),
            stamped_cmd_vel: false,
            use_sim_time: false,
            map_frame: "map".into(),
            base_frame: "base_link".into(),
            stale_timeout_s: 0.2,
            require_odom: true,
            watchdog_hz: 100.0,
            max_linear_m_s: 0.5,
            max_angular_rad_s: 1.5,
            max_linear_accel_m_s2: 0.0,
            max_angular_accel_rad_s2: 0.0,
            drive: DriveKind::Unicycle,
            servo: ServoKind::RangeAided,
            final_approach: true,
            detection_period_s: 0.1,
            max_detections: 4096,
            max_future_s: 0.5,
            status_rate_hz: 2.0,
            domain_id: None,
            node_name: "opg_navigator".into(),
            namespace: "/".into(),
        }
    }
}

/// A bad parameter file or value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamsError {
    /// The file could not be read.
    #[error("{path}: {message}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
    /// A value out of its range.
    #[error("parameter `{name}` = {value}: {message}")]
    Value {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: String,
        /// The allowed range.
        message: &'static str,
    },
}

impl NodeParams {
    /// Parses a parameter file's text: `{NODE: {ros__parameters: {...}}}` (the first node's,
    /// or `node_name`'s), or the parameters as a plain mapping.
    ///
    /// # Errors
    /// Bad YAML, an unknown parameter (named), a value of the wrong type or range.
    pub fn from_yaml(text: &str, origin: &str) -> Result<NodeParams, ParamsError> {
        let read = |message: String| ParamsError::Read {
            path: origin.to_string(),
            message,
        };
        let value: serde_norway::Value =
            serde_norway::from_str(text).map_err(|e| read(e.to_string()))?;
        let inner = match &value {
            serde_norway::Value::Mapping(m) => m
                .values()
                .find_map(|v| v.get("ros__parameters").cloned())
                .unwrap_or(value.clone()),
            serde_norway::Value::Null => serde_norway::Value::Mapping(Default::default()),
            _ => return Err(read("expected a mapping of parameters".into())),
        };
        let params: NodeParams =
            serde_norway::from_value(inner).map_err(|e| read(e.to_string()))?;
        params.validate()?;
        Ok(params)
    }

    /// Reads a parameter file ([`NodeParams::from_yaml`]).
    ///
    /// # Errors
    /// An unreadable file, or as [`NodeParams::from_yaml`].
    pub fn load(path: &Path) -> Result<NodeParams, ParamsError> {
        let text = std::fs::read_to_string(path).map_err(|e| ParamsError::Read {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        NodeParams::from_yaml(&text, &path.display().to_string())
    }

    /// Checks every value's range.
    ///
    /// # Errors
    /// The first bad value, named.
    pub fn validate(&self) -> Result<(), ParamsError> {
        let check = |name: &'static str, v: f64, ok: bool, message: &'static str| {
            if v.is_finite() && ok {
                Ok(())
            } else {
                Err(ParamsError::Value {
                    name,
                    value: v.to_string(),
                    message,
                })
            }
        };
        check(
            "stale_timeout_s",
            self.stale_timeout_s,
            self.stale_timeout_s > 0.0,
            "must be > 0",
        )?;
        check(
            "watchdog_hz",
            self.watchdog_hz,
            self.watchdog_hz > 0.0 && self.watchdog_hz <= 1000.0,
            "must be in (0, 1000]",
        )?;
        for (name, v) in [
            ("max_linear_m_s", self.max_linear_m_s),
            ("max_angular_rad_s", self.max_angular_rad_s),
            ("detection_period_s", self.detection_period_s),
        ] {
            check(name, v, v > 0.0, "must be > 0")?;
        }
        for (name, v) in [
            ("max_linear_accel_m_s2", self.max_linear_accel_m_s2),
            ("max_angular_accel_rad_s2", self.max_angular_accel_rad_s2),
            ("max_future_s", self.max_future_s),
            ("status_rate_hz", self.status_rate_hz),
        ] {
            check(name, v, v >= 0.0, "must be ≥ 0")?;
        }
        if self.max_detections == 0 {
            return Err(ParamsError::Value {
                name: "max_detections",
                value: "0".into(),
                message: "must be ≥ 1",
            });
        }
        Ok(())
    }

    /// The flat `name = value` list of every parameter (nested topics as `topics.NAME`), for
    /// declaring them as ROS parameters.
    pub fn flat(&self) -> Vec<(String, serde_json::Value)> {
        let mut out = Vec::new();
        if let Ok(serde_json::Value::Object(m)) = serde_json::to_value(self) {
            for (k, v) in m {
                match v {
                    serde_json::Value::Object(inner) => {
                        for (k2, v2) in inner {
                            out.push((format!("{k}.{k2}"), v2));
                        }
                    }
                    v => out.push((k, v)),
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ros_parameter_file_and_plain_mapping() {
        let p = NodeParams::from_yaml(
            "opg_navigator:\n  ros__parameters:\n    stamped_cmd_vel: true\n    topics:\n      cmd_vel: /base/cmd_vel\n",
            "t.yaml",
        )
        .unwrap();
        assert!(p.stamped_cmd_vel);
        assert_eq!(p.topics.cmd_vel, "/base/cmd_vel");
        assert_eq!(p.topics.odom, "odom");
        let q = NodeParams::from_yaml("{\"stale_timeout_s\": 0.5}", "t.json").unwrap();
        assert_eq!(q.stale_timeout_s, 0.5);
        assert_eq!(
            NodeParams::from_yaml("", "e").unwrap(),
            NodeParams::default()
        );
    }

    #[test]
    fn unknown_and_bad_values_are_named() {
        let e = NodeParams::from_yaml("stale_timeot_s: 1", "t.yaml").unwrap_err();
        assert!(e.to_string().contains("stale_timeot_s"), "{e}");
        let e = NodeParams::from_yaml("stale_timeout_s: -1", "t.yaml").unwrap_err();
        assert!(e.to_string().contains("stale_timeout_s"), "{e}");
        let e = NodeParams::from_yaml("drive: tank", "t.yaml").unwrap_err();
        assert!(e.to_string().contains("tank"), "{e}");
    }
}
