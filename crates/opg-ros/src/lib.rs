//! `opg-ros`: a ROS 2 node that drives a robot to a phrase over an object–path graph
//! (design.md §2, §7; docs/ros.md), on ros2-client (pure Rust over RustDDS).
//!
//! - [`core::NodeCore`]: the node's logic without DDS — detections and odometry in, a
//!   command out, through the [`opg_servo::Navigator`] (paper §III-D) and the final approach,
//!   with validation, the stale-data watchdog, stops and limits. Time is passed in.
//! - [`node::run`]: the core on DDS (`opg ros run GRAPH`).
//! - [`msg`]: the messages as serde structs that follow their `.msg` files field by field;
//!   [`idl`]: those files, their `ros2msg` schemas, and the field views a test compares.
//! - [`markers`]: the graph as a `visualization_msgs/MarkerArray`.
//! - [`bag`]: rosbag2 MCAP.
//! - [`dds`]: participants (loopback-only on request), QoS, typed publishers and
//!   subscriptions.
//!
//! Network rule (shared/docs/ros.md): every test or demo that starts a DDS participant runs in
//! its own loopback-only network namespace (`unshare -rn`).

pub mod bag;
pub mod core;
pub mod dds;
pub mod idl;
pub mod markers;
pub mod msg;
pub mod node;
pub mod params;

pub use crate::core::{NodeCore, Output};
pub use node::{RunOptions, RunSummary, run};
pub use params::NodeParams;
