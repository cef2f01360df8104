//! `opg ros sim SCENE GRAPH`: the simulated robot as its own DDS participant (issue 17, item
//! 3). It publishes what `opg-sim` senses (`detections`, `opg_msgs/PanoramicDetections`) and
//! its odometry (`odom`, `nav_msgs/Odometry`), applies what arrives on `cmd_vel`, and drives
//! simulated time on `/clock`, so that an `opg ros run` node (or any ROS 2 navigator) closes
//! the loop over DDS.
//!
//! **Lock-step**: each control period (10 Hz) the robot publishes `/clock`, odometry and
//! detections stamped with the simulated time, then waits (up to `reply_timeout`, wall clock)
//! for the command that answers them — a `TwistStamped` whose stamp is the detections' (the
//! node's convention with `stamped_cmd_vel: true`, `use_sim_time: true`) — and applies the
//! newest command heard (a base holds its last command, as ros2_controllers' diff drive does
//! until its own timeout). Without faults a run is as deterministic as the in-process loop.
//!
//! **Faults** (issue 17, item 7): detections dropped, delayed, duplicated or swapped with the
//! next, each with its own seeded draw.
//!
//! This is the one place the simulator meets DDS: `opg-ros` never depends on `opg-sim`
//! (design.md §2), and `opg-sim` knows nothing of DDS.

use opg_core::geometry::Pose2;
use opg_ros::dds::{self, DdsError};
use opg_ros::msg::{
    Clock, Header, NavStatus, Odometry, PanoramicDetections, Pose, PoseWithCovariance, StringMsg,
    Time, TwistStamped, TwistWithCovariance,
};
use opg_servo::Twist;
use opg_sim::nav::{NavError, NavWorld, SimNav, mix_seed};
use opg_sim::robot::{RobotConfig, SimRobot};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Faults injected on the detections (issue 17, item 7).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Faults {
    /// Probability that a detections message is not sent.
    pub drop: f64,
    /// Detections are sent this late (simulated s): the message of `t − delay` at `t`.
    pub delay_s: f64,
    /// Probability that a message is sent twice.
    pub duplicate: f64,
    /// Probability that a message is held back and sent after the next one.
    pub reorder: f64,
}

/// Settings of a simulated robot on DDS.
#[derive(Clone, Debug)]
pub struct RosSimOptions {
    /// DDS domain.
    pub domain: u16,
    /// Restrict the participant to 127.0.0.1.
    pub loopback_only: bool,
    /// The start pose (world frame).
    pub start: Pose2,
    /// Sensor noise and odometry errors.
    pub seed: u64,
    /// A phrase to send on `goal_text` once the node is heard.
    pub goal_text: Option<String>,
    /// The scene object the phrase means (for the E2 success check).
    pub target: Option<u32>,
    /// Simulated time limit (s).
    pub max_time_s: f64,
    /// How long to wait for each command (wall clock).
    pub reply_timeout: Duration,
    /// How long to wait for the node to appear (wall clock).
    pub discovery_timeout: Duration,
    /// Faults on the detections.
    pub faults: Faults,
    /// Topic names (the node's defaults).
    pub topics: opg_ros::params::Topics,
}

impl Default for RosSimOptions {
    fn default() -> Self {
        RosSimOptions {
            domain: 0,
            loopback_only: false,
            start: Pose2::new(0.0, 0.0, 0.0),
            seed: 0,
            goal_text: None,
            target: None,
            max_time_s: 180.0,
            reply_timeout: Duration::from_secs(2),
            discovery_timeout: Duration::from_secs(20),
            faults: Faults::default(),
            topics: opg_ros::params::Topics::default(),
        }
    }
}

/// What a simulated run did.
#[derive(Clone, Debug, Serialize)]
pub struct RosSimReport {
    /// Control steps.
    pub steps: u64,
    /// Simulated time (s).
    pub time_s: f64,
    /// Commands received.
    pub commands: u64,
    /// Steps whose command did not arrive within the reply timeout.
    pub missed_replies: u64,
    /// Detections messages not sent (dropped by the fault injection).
    pub dropped: u64,
    /// The node's last state.
    pub state: String,
    /// The node's last reason.
    pub reason: String,
    /// The graph object the node matched.
    pub matched_object: Option<u32>,
    /// The robot's final true pose (world: x, y, yaw).
    pub final_pose: [f64; 3],
    /// Distance driven (true, m).
    pub driven_length_m: f64,
    /// Distance from the final pose to the target's true centre (floor plane, m).
    pub target_distance_m: Option<f64>,
    /// Whether it is within the E2 success radius (1.0 m).
    pub success: Option<bool>,
    /// Largest command speed received (m/s).
    pub max_speed_m_s: f64,
}

/// Why a simulated run could not go on.
#[derive(Debug, thiserror::Error)]
pub enum RosSimError {
    /// DDS failed.
    #[error(transparent)]
    Dds(#[from] DdsError),
    /// The world could not be sensed or the robot built.
    #[error("{0}")]
    Nav(#[from] NavError),
    /// The node did not appear.
    #[error(
        "no opg node answered within {0:?} (is `opg ros run` running on the same domain, with use_sim_time: true and stamped_cmd_vel: true?)"
    )]
    NoNode(Duration),
}

/// Odometry at `p` (odom frame) stamped `stamp_ns` (also the latency bench's).
pub(crate) fn odom_msg(p: Pose2, stamp_ns: i64) -> Odometry {
    Odometry {
        header: Header::at(stamp_ns, "odom"),
        child_frame_id: "base_link".into(),
        pose: PoseWithCovariance {
            pose: Pose::planar(p.x_m, p.y_m, p.yaw_rad),
            covariance: [0.0; 36],
        },
        twist: TwistWithCovariance::default(),
    }
}

/// Whether the node's `state` ends a goal.
pub(crate) fn terminal(state: &str) -> bool {
    matches!(state, "arrived" | "gave_up" | "stopped")
}

/// Runs the simulated robot of `sim` on DDS until the node's goal ends or `max_time_s`.
///
/// # Errors
/// DDS cannot be set up, the world cannot be sensed, or no node answers.
pub fn run(sim: &SimNav, opts: &RosSimOptions) -> Result<RosSimReport, RosSimError> {
    let world = NavWorld::new(&sim.scene, &sim.sensors, sim.world_seed)?;
    let robot_cfg = RobotConfig::default();
    let mut robot =
        SimRobot::new(opts.start, robot_cfg, mix_seed(opts.seed, 2)).map_err(NavError::from)?;
    let mut sense_rng = ChaCha8Rng::seed_from_u64(mix_seed(opts.seed, 1));
    let mut fault_rng = ChaCha8Rng::seed_from_u64(mix_seed(opts.seed, 7));
    let dt = robot.dt_s();
    let dt_ns = (dt * 1e9).round() as i64;

    let ctx = dds::context(opts.domain, opts.loopback_only)?;
    let mut node = dds::node(&ctx, "/", "opg_sim_robot", &[])?;
    let q = dds::reliable(10);
    let t = &opts.topics;
    let clock_pub = dds::publisher::<Clock>(&mut node, "/clock", q.clone())?;
    let det_pub = dds::publisher::<PanoramicDetections>(&mut node, &t.detections, q.clone())?;
    let odom_pub = dds::publisher::<Odometry>(&mut node, &t.odom, q.clone())?;
    let goal_pub = dds::publisher::<StringMsg>(&mut node, &t.goal_text, q.clone())?;
    let cmd_sub = dds::subscription::<TwistStamped>(&mut node, &t.cmd_vel, q.clone())?;
    let status_sub = dds::subscription::<NavStatus>(&mut node, &t.status, q.clone())?;
    let ex = smol::LocalExecutor::new();
    dds::spawn_spinner(&mut node, &ex)?;

    let mut report = RosSimReport {
        steps: 0,
        time_s: 0.0,
        commands: 0,
        missed_replies: 0,
        dropped: 0,
        state: String::new(),
        reason: String::new(),
        matched_object: None,
        final_pose: [0.0; 3],
        driven_length_m: 0.0,
        target_distance_m: None,
        success: None,
        max_speed_m_s: 0.0,
    };
    let result: Result<(), RosSimError> = smol::block_on(ex.run(async {
        use futures::StreamExt;
        let mut cmds = std::pin::pin!(cmd_sub.async_stream());
        let mut statuses = std::pin::pin!(status_sub.async_stream());
        // Simulated time starts at 1 s (0 reads as "no clock yet").
        let mut now_ns: i64 = 1_000_000_000;
        let _ = clock_pub.publish(Clock {
            clock: Time::from_nanos(now_ns),
        });
        // Discovery: wait for the node's status and for it to read our detections and goals.
        let deadline = Instant::now() + opts.discovery_timeout;
        let mut heard = false;
        while Instant::now() < deadline {
            let _ = clock_pub.publish(Clock {
                clock: Time::from_nanos(now_ns),
            });
            let tick = smol::Timer::after(Duration::from_millis(100));
            futures::select! {
                s = statuses.select_next_some() => if let Ok((s, _)) = s {
                    report.state = s.state;
                    heard = true;
                },
                _ = futures::FutureExt::fuse(tick) => {},
            }
            if heard
                && det_pub.get_subscription_count(&node) > 0
                && odom_pub.get_subscription_count(&node) > 0
                && (opts.goal_text.is_none() || goal_pub.get_subscription_count(&node) > 0)
            {
                break;
            }
        }
        if !heard {
            return Err(RosSimError::NoNode(opts.discovery_timeout));
        }
        if let Some(text) = &opts.goal_text {
            let _ = goal_pub.publish(StringMsg { data: text.clone() });
            // Wait until the node has taken the goal.
            let deadline = Instant::now() + opts.discovery_timeout;
            loop {
                let tick = smol::Timer::after(opts.reply_timeout);
                futures::select! {
                    s = statuses.select_next_some() => if let Ok((s, _)) = s {
                        let taken = s.goal.contains(text.as_str());
                        report.state = s.state.clone();
                        report.reason = s.reason.clone();
                        if taken {
                            report.matched_object = s.has_matched_object.then_some(s.matched_object);
                            break;
                        }
                    },
                    _ = futures::FutureExt::fuse(tick) => {},
                }
                if Instant::now() > deadline {
                    return Err(RosSimError::NoNode(opts.discovery_timeout));
                }
            }
        }
        let mut command = Twist::ZERO;
        let mut delayed: VecDeque<(i64, PanoramicDetections)> = VecDeque::new();
        let mut held: Option<PanoramicDetections> = None;
        let max_steps = (opts.max_time_s / dt).ceil() as u64;
        let mut frame = 0u32;
        while report.steps < max_steps && !terminal(&report.state) {
            let _ = clock_pub.publish(Clock {
                clock: Time::from_nanos(now_ns),
            });
            let _ = odom_pub.publish(odom_msg(robot.odometry(), now_ns));
            let obs = world.sense(robot.truth(), &mut sense_rng);
            let odom = robot.odometry();
            let msg = PanoramicDetections {
                frame_index: frame,
                world_from_base: Pose::planar(odom.x_m, odom.y_m, odom.yaw_rad),
                ..PanoramicDetections::from_observation(&obs, now_ns)
            };
            frame = frame.wrapping_add(1);
            // The faults, each drawn every step so that the streams do not depend on each other.
            let (u_drop, u_dup, u_re) = (
                fault_rng.random::<f64>(),
                fault_rng.random::<f64>(),
                fault_rng.random::<f64>(),
            );
            delayed.push_back((now_ns, msg));
            let delay_ns = (opts.faults.delay_s * 1e9).round() as i64;
            let mut to_send = Vec::new();
            while let Some((s, _)) = delayed.front() {
                if now_ns - s >= delay_ns {
                    if let Some((_, m)) = delayed.pop_front() {
                        to_send.push(m);
                    }
                } else {
                    break;
                }
            }
            let mut expect: Option<i64> = None;
            for m in to_send {
                if u_drop < opts.faults.drop {
                    report.dropped += 1;
                    continue;
                }
                if u_re < opts.faults.reorder && held.is_none() {
                    held = Some(m);
                    continue;
                }
                let stamp = m.header.stamp.to_nanos().unwrap_or(now_ns);
                let _ = det_pub.publish(m.clone());
                if u_dup < opts.faults.duplicate {
                    let _ = det_pub.publish(m.clone());
                }
                if let Some(h) = held.take() {
                    let _ = det_pub.publish(h);
                }
                expect = Some(expect.map_or(stamp, |e: i64| e.max(stamp)));
            }
            // The answer to what was sent (or, when nothing was, whatever arrives meanwhile).
            let deadline = Instant::now()
                + if expect.is_some() {
                    opts.reply_timeout
                } else {
                    Duration::from_millis(2)
                };
            loop {
                let left = deadline.saturating_duration_since(Instant::now());
                let tick = smol::Timer::after(left);
                let mut answered = false;
                futures::select! {
                    c = cmds.select_next_some() => if let Ok((c, _)) = c {
                        report.commands += 1;
                        let tw = Twist {
                            linear_x_m_s: c.twist.linear.x,
                            linear_y_m_s: c.twist.linear.y,
                            angular_z_rad_s: c.twist.angular.z,
                        };
                        command = tw;
                        report.max_speed_m_s = report.max_speed_m_s.max(tw.linear_x_m_s.hypot(tw.linear_y_m_s));
                        let stamp = c.header.stamp.to_nanos().unwrap_or(0);
                        answered = expect.is_some_and(|e| stamp >= e);
                    },
                    s = statuses.select_next_some() => if let Ok((s, _)) = s {
                        report.state = s.state.clone();
                        report.reason = s.reason.clone();
                        if s.has_matched_object {
                            report.matched_object = Some(s.matched_object);
                        }
                    },
                    _ = futures::FutureExt::fuse(tick) => {
                        if expect.is_some() {
                            report.missed_replies += 1;
                        }
                        break;
                    },
                }
                if answered || terminal(&report.state) {
                    break;
                }
            }
            robot.step(&command, Some(world.grid()));
            now_ns += dt_ns;
            report.steps += 1;
        }
        // Drain the last status.
        let tick = smol::Timer::after(Duration::from_millis(200));
        futures::select! {
            s = statuses.select_next_some() => if let Ok((s, _)) = s {
                report.state = s.state;
                report.reason = s.reason;
            },
            _ = futures::FutureExt::fuse(tick) => {},
        }
        report.time_s = secs(now_ns - 1_000_000_000);
        Ok(())
    }));
    result?;
    let p = robot.truth();
    report.final_pose = [p.x_m, p.y_m, p.yaw_rad];
    report.driven_length_m = robot.driven_length_m();
    if let Some(id) = opts.target
        && let Some(o) = sim.scene.objects.iter().find(|o| o.id == id)
    {
        let d = (p.x_m - o.center[0]).hypot(p.y_m - o.center[1]);
        report.target_distance_m = Some(d);
        report.success = Some(d <= 1.0);
    }
    Ok(report)
}

fn secs(ns: i64) -> f64 {
    ns as f64 * 1e-9
}
