//! DDS plumbing shared by the node and the simulated robot (`opg ros sim`): the participant
//! (restricted to loopback on request; shared/docs/ros.md's network rule), QoS profiles and
//! typed topics, publishers and subscriptions of [`RosMessage`] types.

use crate::msg::{RosMessage, split_type_name};
/// The ros2-client types these functions make, for callers that hold them.
pub use ros2_client::{Context, Node, Publisher, Subscription};
use ros2_client::{
    MessageTypeName, Name, NodeName, NodeOptions, QosProfile,
    qos::{Durability, History, WhenFull},
};
use std::net::{IpAddr, Ipv4Addr};

/// Why DDS could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum DdsError {
    /// The participant, a node, topic, publisher or subscription could not be made.
    #[error("DDS: {context}: {message}")]
    Create {
        /// What was being made.
        context: String,
        /// Why it failed.
        message: String,
    },
}

fn create_err(context: impl Into<String>) -> impl FnOnce(String) -> DdsError {
    let context = context.into();
    move |message| DdsError::Create { context, message }
}

/// The DDS domain: `domain` if given, else `ROS_DOMAIN_ID` (ros2-client does not read it),
/// else 0.
pub fn domain_id(domain: Option<u16>) -> u16 {
    domain
        .or_else(|| std::env::var("ROS_DOMAIN_ID").ok()?.trim().parse().ok())
        .unwrap_or(0)
}

/// A ROS 2 context on `domain`. With `loopback_only` the participant uses 127.0.0.1 alone
/// (for use outside a loopback-only network namespace); RustDDS ≥ 0.15 also announces
/// discovery to 127.0.0.1 by unicast, so two participants on one host find each other
/// without multicast.
///
/// # Errors
/// The participant cannot be created (ports taken, no interface).
pub fn context(domain: u16, loopback_only: bool) -> Result<Context, DdsError> {
    let mut b = rustdds::DomainParticipantBuilder::new(domain);
    if loopback_only {
        b = b.with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)]);
    }
    let participant = b
        .build()
        .map_err(|e| create_err(format!("participant on domain {domain}"))(e.to_string()))?;
    Context::from_domain_participant(participant)
        .map_err(|e| create_err("context")(format!("{e:?}")))
}

/// A node `namespace`/`name` on `ctx` with `params` declared as ROS parameters.
///
/// # Errors
/// A bad name.
pub fn node(
    ctx: &Context,
    namespace: &str,
    name: &str,
    params: &[(String, ros2_client::ParameterValue)],
) -> Result<Node, DdsError> {
    let node_name = NodeName::new(namespace, name)
        .map_err(|e| create_err(format!("node name {namespace:?}/{name:?}"))(format!("{e:?}")))?;
    let mut opts = NodeOptions::new().enable_rosout(false);
    for (k, v) in params {
        opts = opts.declare_parameter(k, v.clone());
    }
    ctx.new_node(node_name, opts)
        .map_err(|e| create_err(format!("node {name}"))(format!("{e:?}")))
}

/// Reliable, volatile, keep last `depth` (rclcpp's default profile).
pub fn reliable(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

/// Reliable, transient local, keep last 1 (a latched topic: late joiners get the latest).
pub fn latched() -> QosProfile {
    reliable(1).durability(Durability::TransientLocal)
}

/// The absolute name of topic `name` in `namespace` (ROS 2's rule: a relative name is
/// prefixed with the node's namespace; an absolute one is kept).
///
/// The node resolves names itself because ros2-client 0.12.1 puts the namespace *and* a slash
/// before a relative name: in the root namespace `/`, `cmd_vel` becomes the DDS topic
/// `rt//cmd_vel`, which rclcpp, rclpy and every other ROS 2 peer call `rt/cmd_vel`, so they
/// never match. An absolute name maps to `rt/cmd_vel` as it should.
pub fn resolve(namespace: &str, name: &str) -> String {
    if name.starts_with('/') {
        name.to_string()
    } else {
        format!("{}/{name}", namespace.trim_end_matches('/'))
    }
}

fn topic<M: RosMessage>(
    node: &mut Node,
    name: &str,
    qos: &QosProfile,
) -> Result<rustdds::Topic, DdsError> {
    let (pkg, ty) = split_type_name(M::TYPE_NAME).unwrap_or(("", M::TYPE_NAME));
    let name = &resolve(node.namespace(), name);
    let topic_name = Name::parse(name)
        .map_err(|e| create_err(format!("topic name {name:?}"))(format!("{e:?}")))?;
    node.create_topic(&topic_name, MessageTypeName::new(pkg, ty), qos)
        .map_err(|e| create_err(format!("topic {name}"))(format!("{e:?}")))
}

/// A publisher of `M` on `name` with `qos`.
///
/// # Errors
/// A bad name, or DDS refuses.
pub fn publisher<M: RosMessage>(
    node: &mut Node,
    name: &str,
    qos: QosProfile,
) -> Result<Publisher<M>, DdsError> {
    let t = topic::<M>(node, name, &qos)?;
    node.create_publisher(&t, Some(qos))
        .map_err(|e| create_err(format!("publisher on {name}"))(format!("{e:?}")))
}

/// A subscription to `M` on `name` with `qos`.
///
/// # Errors
/// A bad name, or DDS refuses.
pub fn subscription<M: RosMessage>(
    node: &mut Node,
    name: &str,
    qos: QosProfile,
) -> Result<Subscription<M>, DdsError> {
    let t = topic::<M>(node, name, &qos)?;
    node.create_subscription(&t, Some(qos))
        .map_err(|e| create_err(format!("subscription to {name}"))(format!("{e:?}")))
}

/// Starts `node`'s spinner (discovery, parameter services) as a task on `ex`: ros2-client
/// has no callbacks, so it must run beside the node's own work (shared/docs/ros.md).
///
/// # Errors
/// The node has a spinner already.
pub fn spawn_spinner(node: &mut Node, ex: &smol::LocalExecutor<'_>) -> Result<(), DdsError> {
    let spinner = node
        .spinner()
        .map_err(|e| create_err("spinner")(format!("{e:?}")))?;
    ex.spawn(spinner.spin()).detach();
    Ok(())
}

/// The system clock (ns since the Unix epoch).
pub fn wall_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
}

/// Whether this process's network namespace has only loopback (`/proc/self/net/dev` lists
/// only `lo`): DDS may run here.
pub fn in_loopback_namespace() -> bool {
    std::fs::read_to_string("/proc/self/net/dev").is_ok_and(|s| only_loopback(&s))
}

/// Whether a `/proc/net/dev` listing names no interface but `lo`.
fn only_loopback(net_dev: &str) -> bool {
    let mut names = net_dev
        .lines()
        .filter_map(|l| l.split_once(':').map(|(name, _)| name.trim()))
        .peekable();
    names.peek().is_some() && names.all(|n| n == "lo")
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_namespace_with_only_lo_is_told_from_one_with_more() {
        let head = "Inter-|   Receive\n face |bytes    packets\n";
        assert!(super::only_loopback(&format!(
            "{head}    lo:       0       0    0    0\n"
        )));
        assert!(!super::only_loopback(&format!(
            "{head}    lo: 0 0\n  eth0: 10 2\n"
        )));
        assert!(
            !super::only_loopback(head),
            "no interface at all is not loopback"
        );
    }

    use super::*;

    /// The DDS topic ros2-client makes of `name` for a node in `namespace`.
    fn dds_topic(namespace: &str, name: &str) -> String {
        let node = NodeName::new(namespace, "n").unwrap();
        Name::parse(&resolve(namespace, name))
            .unwrap()
            .to_dds_name("rt", &node, "")
    }

    #[test]
    fn topic_names_map_as_ros_2_maps_them() {
        // rclcpp/rclpy: relative names in the root namespace get one slash (not `rt//cmd_vel`).
        assert_eq!(dds_topic("/", "cmd_vel"), "rt/cmd_vel");
        assert_eq!(dds_topic("/", "opg/graph_markers"), "rt/opg/graph_markers");
        assert_eq!(dds_topic("/", "/clock"), "rt/clock");
        assert_eq!(dds_topic("/robot1", "cmd_vel"), "rt/robot1/cmd_vel");
        assert_eq!(dds_topic("/robot1", "opg/status"), "rt/robot1/opg/status");
        assert_eq!(dds_topic("/robot1", "/clock"), "rt/clock");
    }
}
