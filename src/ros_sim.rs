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
//! next, each with its own seeded draw; the robot's participant replaced mid-route
//! (`restart_participant_at_s`); and, with `resend_goal`, a node that shuts down mid-goal
//! replaced by a new one that is sent the goal again (the robot stands still meanwhile:
//! simulated time waits in lock-step, and the base holds the old node's last command, zero).
//!
//! This is the one place the simulator meets DDS: `opg-ros` never depends on `opg-sim`
//! (design.md §2), and `opg-sim` knows nothing of DDS.

use opg_core::geometry::Pose2;
use opg_ros::dds::{self, Context, DdsError, Node, Publisher, Subscription};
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
    /// Fault: at this simulated time (s) the robot's DDS participant goes away and a new one
    /// takes its place (a driver restart); the robot itself keeps its state and stands still.
    pub restart_participant_at_s: Option<f64>,
    /// When the node shuts down before the goal ends (status reason
    /// [`opg_ros::core::SHUTDOWN_REASON`]), wait for a new node and send it the goal again (an
    /// operator re-sending it); without this the run ends there, stopped.
    pub resend_goal: bool,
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
            restart_participant_at_s: None,
            resend_goal: false,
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
    /// Times the robot's participant was replaced (`restart_participant_at_s`).
    pub participant_restarts: u32,
    /// Times the node shut down mid-goal and a new node took the goal up (`resend_goal`).
    pub node_restarts: u32,
    /// Distance driven (true, m) from a node's shutdown until a new node took the goal: a
    /// robot that never drives on stale data keeps it 0.
    pub driven_without_node_m: f64,
    /// How the node's final approach ended (`arrived`, `blocked`, `not_seen`, `timeout`), from
    /// its status events; `None` when none ended.
    pub approach_end: Option<String>,
}

/// Takes what a status says into the report.
fn absorb(report: &mut RosSimReport, s: &NavStatus) {
    report.state.clone_from(&s.state);
    report.reason.clone_from(&s.reason);
    if s.has_matched_object {
        report.matched_object = Some(s.matched_object);
    }
    for e in &s.events {
        if let Ok(v) = serde_json::from_str::<serde_json::Value>(e)
            && v["event"] == "approach_ended"
        {
            report.approach_end = v["end"].as_str().map(str::to_owned);
        }
    }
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

/// The robot's DDS side; a new one replaces it on a participant restart.
struct Link {
    node: Node,
    clock_pub: Publisher<Clock>,
    det_pub: Publisher<PanoramicDetections>,
    odom_pub: Publisher<Odometry>,
    goal_pub: Publisher<StringMsg>,
    cmd_sub: Subscription<TwistStamped>,
    status_sub: Subscription<NavStatus>,
    // Last: the participant goes after its entities.
    _ctx: Context,
}

fn connect(opts: &RosSimOptions) -> Result<Link, RosSimError> {
    let ctx = dds::context(opts.domain, opts.loopback_only)?;
    let mut node = dds::node(&ctx, "/", "opg_sim_robot", &[])?;
    let q = dds::reliable(10);
    let t = &opts.topics;
    Ok(Link {
        clock_pub: dds::publisher::<Clock>(&mut node, "/clock", q.clone())?,
        det_pub: dds::publisher::<PanoramicDetections>(&mut node, &t.detections, q.clone())?,
        odom_pub: dds::publisher::<Odometry>(&mut node, &t.odom, q.clone())?,
        goal_pub: dds::publisher::<StringMsg>(&mut node, &t.goal_text, q.clone())?,
        cmd_sub: dds::subscription::<TwistStamped>(&mut node, &t.cmd_vel, q.clone())?,
        status_sub: dds::subscription::<NavStatus>(&mut node, &t.status, q)?,
        node,
        _ctx: ctx,
    })
}

/// What the robot keeps across participants: the world, the robot, the seeded draws, time.
struct RobotSide<'a> {
    world: NavWorld<'a>,
    robot: SimRobot,
    sense_rng: ChaCha8Rng,
    fault_rng: ChaCha8Rng,
    dt_ns: i64,
    now_ns: i64,
    frame: u32,
    command: Twist,
    delayed: VecDeque<(i64, PanoramicDetections)>,
    held: Option<PanoramicDetections>,
    max_steps: u64,
    restart_step: Option<u64>,
    /// A phrase still to be sent (at the start, and to a new node with `resend_goal`).
    goal_due: bool,
    /// Waiting for a new node (the last one shut down mid-goal).
    node_gone_at_m: Option<f64>,
}

/// How one participant's session ended.
enum Ended {
    Done,
    Restart,
}

/// Runs the simulated robot of `sim` on DDS until the node's goal ends or `max_time_s`.
///
/// # Errors
/// DDS cannot be set up, the world cannot be sensed, or no node answers.
pub fn run(sim: &SimNav, opts: &RosSimOptions) -> Result<RosSimReport, RosSimError> {
    let world = NavWorld::new(&sim.scene, &sim.sensors, sim.world_seed)?;
    let robot_cfg = RobotConfig::default();
    let robot =
        SimRobot::new(opts.start, robot_cfg, mix_seed(opts.seed, 2)).map_err(NavError::from)?;
    let dt = robot.dt_s();
    let mut side = RobotSide {
        world,
        robot,
        sense_rng: ChaCha8Rng::seed_from_u64(mix_seed(opts.seed, 1)),
        fault_rng: ChaCha8Rng::seed_from_u64(mix_seed(opts.seed, 7)),
        dt_ns: (dt * 1e9).round() as i64,
        // Simulated time starts at 1 s (0 reads as "no clock yet").
        now_ns: 1_000_000_000,
        frame: 0,
        command: Twist::ZERO,
        delayed: VecDeque::new(),
        held: None,
        max_steps: (opts.max_time_s / dt).ceil() as u64,
        restart_step: opts
            .restart_participant_at_s
            .map(|s| (s / dt).round().max(1.0) as u64),
        goal_due: opts.goal_text.is_some(),
        node_gone_at_m: None,
    };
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
        participant_restarts: 0,
        node_restarts: 0,
        driven_without_node_m: 0.0,
        approach_end: None,
    };
    loop {
        let mut link = connect(opts)?;
        let ex = smol::LocalExecutor::new();
        dds::spawn_spinner(&mut link.node, &ex)?;
        let first = report.participant_restarts == 0;
        let ended = smol::block_on(ex.run(session(&link, &mut side, &mut report, opts, first)))?;
        match ended {
            Ended::Done => break,
            Ended::Restart => {
                // The old participant goes (its entities, its spinner, then itself) before the
                // new one comes; a restarted driver starts still.
                drop(ex);
                drop(link);
                side.command = Twist::ZERO;
                side.restart_step = None;
                report.participant_restarts += 1;
                std::thread::sleep(Duration::from_millis(500));
            }
        }
    }
    report.time_s = secs(side.now_ns - 1_000_000_000);
    let p = side.robot.truth();
    report.final_pose = [p.x_m, p.y_m, p.yaw_rad];
    report.driven_length_m = side.robot.driven_length_m();
    if let Some(id) = opts.target
        && let Some(o) = sim.scene.objects.iter().find(|o| o.id == id)
    {
        let d = (p.x_m - o.center[0]).hypot(p.y_m - o.center[1]);
        report.target_distance_m = Some(d);
        report.success = Some(d <= 1.0);
    }
    Ok(report)
}

/// One participant's life: find the node, send the goal when due, step in lock-step until the
/// goal ends, the time limit, or a participant restart.
async fn session(
    link: &Link,
    side: &mut RobotSide<'_>,
    report: &mut RosSimReport,
    opts: &RosSimOptions,
    first: bool,
) -> Result<Ended, RosSimError> {
    use futures::StreamExt;
    let mut cmds = std::pin::pin!(link.cmd_sub.async_stream());
    let mut statuses = std::pin::pin!(link.status_sub.async_stream());
    let clock = |now_ns: i64| {
        let _ = link.clock_pub.publish(Clock {
            clock: Time::from_nanos(now_ns),
        });
    };
    'node: loop {
        // Discovery. A first or new node is waited for by its status (a new one: "idle", the
        // old one's last word was "stopped"); after a participant restart the node, on the
        // same simulated instant, has nothing due to say, so its readers are waited for.
        let fresh_node = side.node_gone_at_m.is_some();
        let deadline = Instant::now() + opts.discovery_timeout;
        let mut heard = !(first || fresh_node);
        loop {
            clock(side.now_ns);
            let tick = smol::Timer::after(Duration::from_millis(100));
            futures::select! {
                s = statuses.select_next_some() => if let Ok((s, _)) = s
                    && (!fresh_node || s.state == "idle")
                {
                    report.state = s.state;
                    heard = true;
                },
                _ = futures::FutureExt::fuse(tick) => {},
            }
            let n = &link.node;
            if heard
                && link.det_pub.get_subscription_count(n) > 0
                && link.odom_pub.get_subscription_count(n) > 0
                && link.clock_pub.get_subscription_count(n) > 0
                && (!side.goal_due || link.goal_pub.get_subscription_count(n) > 0)
            {
                break;
            }
            if Instant::now() > deadline {
                return Err(RosSimError::NoNode(opts.discovery_timeout));
            }
        }
        if !first && !fresh_node {
            // The node's writers find the new readers a moment after its readers are found.
            smol::Timer::after(Duration::from_millis(200)).await;
        }
        if side.goal_due
            && let Some(text) = &opts.goal_text
        {
            // Sent until the node has taken it (a new node's reader may not have matched yet).
            let deadline = Instant::now() + opts.discovery_timeout;
            let _ = link.goal_pub.publish(StringMsg { data: text.clone() });
            loop {
                let tick = smol::Timer::after(opts.reply_timeout.min(Duration::from_millis(500)));
                futures::select! {
                    s = statuses.select_next_some() => if let Ok((s, _)) = s {
                        let taken = s.goal.contains(text.as_str()) && s.state != "idle";
                        report.state = s.state.clone();
                        report.reason = s.reason.clone();
                        if taken {
                            report.matched_object = s.has_matched_object.then_some(s.matched_object);
                            break;
                        }
                    },
                    _ = futures::FutureExt::fuse(tick) => {
                        clock(side.now_ns);
                        let _ = link.goal_pub.publish(StringMsg { data: text.clone() });
                    },
                }
                if Instant::now() > deadline {
                    return Err(RosSimError::NoNode(opts.discovery_timeout));
                }
            }
            side.goal_due = false;
        }
        if let Some(at) = side.node_gone_at_m.take() {
            report.node_restarts += 1;
            report.driven_without_node_m += side.robot.driven_length_m() - at;
        }
        while report.steps < side.max_steps && !terminal(&report.state) {
            if side.restart_step.is_some_and(|s| report.steps >= s) {
                return Ok(Ended::Restart);
            }
            clock(side.now_ns);
            let now_ns = side.now_ns;
            let _ = link
                .odom_pub
                .publish(odom_msg(side.robot.odometry(), now_ns));
            let obs = side.world.sense(side.robot.truth(), &mut side.sense_rng);
            let odom = side.robot.odometry();
            let msg = PanoramicDetections {
                frame_index: side.frame,
                world_from_base: Pose::planar(odom.x_m, odom.y_m, odom.yaw_rad),
                ..PanoramicDetections::from_observation(&obs, now_ns)
            };
            side.frame = side.frame.wrapping_add(1);
            // The faults, each drawn every step so that the streams do not depend on each other.
            let (u_drop, u_dup, u_re) = (
                side.fault_rng.random::<f64>(),
                side.fault_rng.random::<f64>(),
                side.fault_rng.random::<f64>(),
            );
            side.delayed.push_back((now_ns, msg));
            let delay_ns = (opts.faults.delay_s * 1e9).round() as i64;
            let mut to_send = Vec::new();
            while let Some((s, _)) = side.delayed.front() {
                if now_ns - s >= delay_ns {
                    if let Some((_, m)) = side.delayed.pop_front() {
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
                if u_re < opts.faults.reorder && side.held.is_none() {
                    side.held = Some(m);
                    continue;
                }
                let stamp = m.header.stamp.to_nanos().unwrap_or(now_ns);
                let _ = link.det_pub.publish(m.clone());
                if u_dup < opts.faults.duplicate {
                    let _ = link.det_pub.publish(m.clone());
                }
                if let Some(h) = side.held.take() {
                    let _ = link.det_pub.publish(h);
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
            let mut node_gone = false;
            let mut node_left = false;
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
                        side.command = tw;
                        report.max_speed_m_s = report.max_speed_m_s.max(tw.linear_x_m_s.hypot(tw.linear_y_m_s));
                        let stamp = c.header.stamp.to_nanos().unwrap_or(0);
                        answered = expect.is_some_and(|e| stamp >= e);
                    },
                    s = statuses.select_next_some() => if let Ok((s, _)) = s {
                        absorb(report, &s);
                        node_gone = opts.resend_goal
                            && s.state == "stopped"
                            && s.reason == opg_ros::core::SHUTDOWN_REASON;
                    },
                    _ = futures::FutureExt::fuse(tick) => {
                        if expect.is_some() {
                            report.missed_replies += 1;
                            // No reader of the detections left: the node is gone (its end
                            // may not have reached us).
                            node_left = link.det_pub.get_subscription_count(&link.node) == 0;
                        }
                        break;
                    },
                }
                if answered || node_gone || terminal(&report.state) {
                    break;
                }
            }
            if node_left {
                if opts.resend_goal {
                    node_gone = true;
                } else {
                    if !terminal(&report.state) {
                        report.state = "node_lost".into();
                    }
                    report.reason = "the node left: no reader of the detections".into();
                    break;
                }
            }
            if node_gone {
                // The node's last command (zero, sent before its last status, on another
                // topic) may come a moment after the status.
                let tick = smol::Timer::after(Duration::from_millis(200));
                futures::select! {
                    c = cmds.select_next_some() => if let Ok((c, _)) = c {
                        report.commands += 1;
                        side.command = Twist {
                            linear_x_m_s: c.twist.linear.x,
                            linear_y_m_s: c.twist.linear.y,
                            angular_z_rad_s: c.twist.angular.z,
                        };
                    },
                    _ = futures::FutureExt::fuse(tick) => {},
                }
                side.node_gone_at_m = Some(side.robot.driven_length_m());
            }
            side.robot.step(&side.command, Some(side.world.grid()));
            side.now_ns += side.dt_ns;
            report.steps += 1;
            if node_gone {
                // The node left mid-goal: wait for the next one and give it the goal again.
                report.state.clear();
                side.goal_due = true;
                continue 'node;
            }
        }
        break;
    }
    // Drain the last status.
    let tick = smol::Timer::after(Duration::from_millis(200));
    futures::select! {
        s = statuses.select_next_some() => if let Ok((s, _)) = s {
            absorb(report, &s);
        },
        _ = futures::FutureExt::fuse(tick) => {},
    }
    Ok(Ended::Done)
}

fn secs(ns: i64) -> f64 {
    ns as f64 * 1e-9
}

/// E2 episodes over DDS (`opg eval --over-dds K`; issue 17, item 3): for each, an `opg ros
/// run` node (a thread of this process with its own participant, on simulated time) and the
/// simulated robot (another participant) on a domain of their own, lock-step as `opg ros sim`
/// runs. The caller keeps DDS on loopback (a loopback-only namespace, or `loopback_only`).
#[derive(Debug)]
pub struct DdsEpisodeDriver {
    /// Restrict both participants to 127.0.0.1.
    pub loopback_only: bool,
    /// Episode `i` runs on domain `first_domain + i % 100`.
    pub first_domain: u16,
    /// A line on stderr per episode.
    pub progress: bool,
}

impl opg_eval::e2_loops::EpisodeDriver for DdsEpisodeDriver {
    fn describe(&self) -> String {
        "DDS (the opg ros run node and the opg ros sim robot, one participant each, loopback)"
            .into()
    }

    fn drive(
        &self,
        ep: &opg_eval::e2_loops::EpisodeSpec<'_>,
    ) -> Result<opg_eval::e2_loops::DrivenEpisode, String> {
        use std::sync::Arc;
        use std::sync::atomic::{AtomicBool, Ordering};
        let domain = self.first_domain + (ep.index % 100) as u16;
        let graph = Arc::new(ep.graph.clone());
        let sim = SimNav {
            scene_path: ep.scene_name.into(),
            scene: ep.scene.clone(),
            graph_path: std::path::PathBuf::new(),
            graph: graph.clone(),
            recording: None,
            alignment: opg_sim::frames::FrameAlignment::new(ep.frames),
            world_seed: ep.world_seed,
            sensors: ep.sensors.clone(),
            notes: Vec::new(),
        };
        let params = opg_ros::NodeParams {
            use_sim_time: true,
            stamped_cmd_vel: true,
            domain_id: Some(domain),
            servo: match ep.servo {
                opg_servo::ServoMode::RangeAided => opg_ros::params::ServoKind::RangeAided,
                opg_servo::ServoMode::BearingOnly => opg_ros::params::ServoKind::BearingOnly,
            },
            final_approach: ep.final_approach,
            ..opg_ros::NodeParams::default()
        };
        let core = opg_ros::NodeCore::new(graph, params).map_err(|e| e.to_string())?;
        let stop = Arc::new(AtomicBool::new(false));
        let node_opts = opg_ros::RunOptions {
            loopback_only: self.loopback_only,
            exit_when_done: true,
            duration: Some(Duration::from_secs(600)),
            stop: Some(stop.clone()),
            ..opg_ros::RunOptions::default()
        };
        let node = std::thread::spawn(move || opg_ros::run(core, &node_opts));
        let opts = RosSimOptions {
            domain,
            loopback_only: self.loopback_only,
            start: ep.start,
            seed: ep.seed,
            goal_text: Some(ep.query.to_owned()),
            target: Some(ep.target),
            // A guard only: the navigator's route timeout and the approach's end first.
            max_time_s: 600.0,
            ..RosSimOptions::default()
        };
        let t0 = Instant::now();
        let report = run(&sim, &opts);
        stop.store(true, Ordering::Relaxed);
        if self.progress
            && let Ok(r) = &report
        {
            eprintln!(
                "E2 over DDS, episode {}: {} target {} — {} after {:.1} s simulated ({:.1} s wall, {} replies missed)",
                ep.index,
                ep.scene_name,
                ep.target,
                r.state,
                r.time_s,
                t0.elapsed().as_secs_f64(),
                r.missed_replies
            );
        }
        let node = node.join();
        let report = report.map_err(|e| e.to_string())?;
        node.map_err(|_| "the node's thread panicked".to_owned())?
            .map_err(|e| format!("the node: {e}"))?;
        Ok(opg_eval::e2_loops::DrivenEpisode {
            state: report.state,
            reason: report.reason,
            approach_end: report.approach_end,
            final_xy_m: [report.final_pose[0], report.final_pose[1]],
            driven_m: report.driven_length_m,
            time_s: report.time_s,
        })
    }
}
