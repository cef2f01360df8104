//! `opg bench --only ros`: the ROS 2 node's latency (issue 17, item 6; docs/ros.md,
//! "Latency"). A detections message in → the `cmd_vel` that answers it out, over loopback DDS,
//! measured on the wall clock from just before the driver publishes the detections to when its
//! subscription hands over the `TwistStamped` carrying the same stamp.
//!
//! - **The node** is `opg ros run GRAPH --sim-time --loopback-only` as its own process (this
//!   executable), so that its CPU time (`/proc/PID/stat`: user + system, every thread) is its
//!   own. The graph is built from the bundled fixture apartment as `opg build` builds it.
//! - **The driver** is this process's own participant: the simulated robot of `opg ros sim`
//!   (lock-step on simulated time, so that every step's `dt` is the real 0.1 s however fast the
//!   loop runs): each step it publishes `/clock`, `odom` and `detections`, waits for the
//!   answer and applies it. When a goal ends (arrived, gave up) it sends the next goal node,
//!   so that the node drives for the whole run.
//! - **The core alone**: beside the DDS node the driver steps its own [`NodeCore`] on the
//!   same messages and times `on_detections` (after the answer came, outside the timed window).
//!
//! **Network rule** (shared/docs/ros.md): DDS runs only inside a loopback-only network
//! namespace. [`run_isolated`] checks `/proc/self/net/dev`; outside one it runs itself again
//! under `unshare -rn` (and never starts a participant out here). Inside, the participants are
//! restricted to 127.0.0.1 as well.

use crate::ros_sim::{odom_msg, terminal};
use opg_core::geometry::Pose2;
use opg_eval::bench::RosLatencyBench;
use opg_ros::NodeCore;
use opg_ros::dds::{self, DdsError};
use opg_ros::msg::{
    Clock, NavStatus, Odometry, PanoramicDetections, Pose, Time, TwistStamped, UInt32,
};
use opg_servo::Twist;
use opg_sim::nav::{NavError, NavWorld, SimNav, mix_seed};
use opg_sim::robot::{RobotConfig, SimRobot};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// docs/evaluation.md's target on p99 (ms, 2 cores).
pub const TARGET_P99_MS: f64 = 5.0;

/// The DDS domain of the bench (its own; inside its own namespace anyway).
pub const BENCH_DOMAIN: u16 = 41;

/// Set in the environment of the bench run again under `unshare -rn`: it must find itself in a
/// loopback-only namespace, and never runs itself again.
const NAMESPACE_ENV: &str = "OPG_BENCH_LOOPBACK_NS";

/// Settings of the latency bench.
#[derive(Clone, Debug)]
pub struct RosBenchOptions {
    /// Messages measured (after the warm-up).
    pub messages: u64,
    /// Messages sent first and not measured.
    pub warmup: u64,
    /// DDS domain.
    pub domain: u16,
    /// How long to wait for each command (wall clock).
    pub reply_timeout: Duration,
    /// How long to wait for the node to appear.
    pub discovery_timeout: Duration,
    /// The `opg` executable that runs the node (`opg ros run`).
    pub node_exe: PathBuf,
    /// Sensor noise, odometry errors and the goals' draw.
    pub seed: u64,
}

impl RosBenchOptions {
    /// `messages` measured after a warm-up of 200 (a tenth of `messages` when that is less), the
    /// node run by `node_exe`.
    pub fn new(messages: u64, node_exe: PathBuf) -> RosBenchOptions {
        RosBenchOptions {
            messages,
            warmup: 200.min(messages / 10),
            domain: BENCH_DOMAIN,
            reply_timeout: Duration::from_millis(500),
            discovery_timeout: Duration::from_secs(30),
            node_exe,
            seed: 0,
        }
    }
}

/// Why the latency bench could not run.
#[derive(Debug, thiserror::Error)]
pub enum RosBenchError {
    /// DDS failed.
    #[error(transparent)]
    Dds(#[from] DdsError),
    /// The fixture's graph could not be made or the world sensed.
    #[error("ros bench: {0}")]
    Workload(String),
    /// The node process failed.
    #[error("ros bench: the node (`opg ros run`): {0}")]
    Node(String),
    /// The bench run again in a loopback-only namespace failed.
    #[error("ros bench: {0}")]
    Isolated(String),
    /// Not in a loopback-only network namespace, and `unshare -rn` could not make one.
    #[error(
        "ros bench: DDS runs only in a loopback-only network namespace, and `unshare -rn` failed ({0}); run it as `unshare -rn sh -c 'ip link set lo up; exec opg bench --only ros'`"
    )]
    NoNamespace(String),
}

impl From<NavError> for RosBenchError {
    fn from(e: NavError) -> Self {
        RosBenchError::Workload(e.to_string())
    }
}

fn workload<E: std::fmt::Display>(what: &'static str) -> impl FnOnce(E) -> RosBenchError {
    move |e| RosBenchError::Workload(format!("{what}: {e}"))
}

/// The latency figures, measured in a loopback-only network namespace: here when this process
/// is in one, else by this executable run again as `opg bench --only ros --json` under
/// `unshare -rn` (its `ros` figures are returned).
///
/// # Errors
/// No namespace can be made, or the bench fails.
pub fn run_isolated(opts: &RosBenchOptions) -> Result<RosLatencyBench, RosBenchError> {
    if opg_ros::dds::in_loopback_namespace() {
        return run(opts);
    }
    if std::env::var_os(NAMESPACE_ENV).is_some() {
        return Err(RosBenchError::NoNamespace(
            "run again under it, the process still sees other interfaces than lo".into(),
        ));
    }
    let probe = Command::new("unshare")
        .args(["-rn", "true"])
        .stderr(Stdio::null())
        .status();
    match probe {
        Ok(s) if s.success() => {}
        Ok(s) => {
            return Err(RosBenchError::NoNamespace(format!(
                "`unshare -rn true`: {s}"
            )));
        }
        Err(e) => return Err(RosBenchError::NoNamespace(format!("`unshare`: {e}"))),
    }
    let out = Command::new("unshare")
        .args(["-rn", "sh", "-c", "ip link set lo up && exec \"$0\" \"$@\""])
        .arg(&opts.node_exe)
        .args(["bench", "--only", "ros", "--json", "--ros-messages"])
        .arg(opts.messages.to_string())
        .env(NAMESPACE_ENV, "1")
        .stdin(Stdio::null())
        .stderr(Stdio::inherit())
        .output()
        .map_err(|e| RosBenchError::NoNamespace(e.to_string()))?;
    if !out.status.success() {
        return Err(RosBenchError::Isolated(format!(
            "`opg bench --only ros` under `unshare -rn` ended with {} (its error is above)",
            out.status
        )));
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout)
        .map_err(|e| RosBenchError::Isolated(format!("its output is not the bench's JSON: {e}")))?;
    if let Some(why) = v.get("ros_skipped").and_then(|w| w.as_str()) {
        return Err(RosBenchError::NoNamespace(why.to_string()));
    }
    serde_json::from_value(v["ros"].clone())
        .map_err(|e| RosBenchError::Isolated(format!("its output has no `ros` figures: {e}")))
}

/// The fixture apartment recorded (seed 0) and built into a graph as `opg build` does, in
/// `dir`: the simulator's setup for it.
fn prepare(dir: &Path) -> Result<SimNav, RosBenchError> {
    use opg_core::recording::WriteOptions;
    use opg_sim::record::{RecordConfig, record_scene};
    let scene = opg_sim::fixtures::apartment().map_err(workload("the fixture scene"))?;
    let scene_path = dir.join("apartment.scene.json");
    scene
        .save(&scene_path)
        .map_err(workload("saving the scene"))?;
    let rec = dir.join("apartment.mcap");
    record_scene(
        &scene,
        &RecordConfig::default(),
        &rec,
        &WriteOptions::default(),
        &|_, _| {},
    )
    .map_err(workload("recording the fixture"))?;
    let (fused, _) = opg_core::pipeline::map_or_load(&rec, None, &mut |_| {})
        .map_err(workload("mapping the fixture"))?;
    let graph = opg_core::graph::build::build_graph(
        &fused.result,
        &fused.source,
        &fused.mapper_config_json,
        &opg_core::graph::build::BuildConfig::default(),
        &|_| {},
    )
    .map_err(workload("building the graph"))?;
    let graph_path = dir.join("apartment.opg");
    graph
        .save(&graph_path)
        .map_err(workload("saving the graph"))?;
    SimNav::load(&scene_path, &graph_path, Some(&rec)).map_err(workload("loading the setup"))
}

/// CPU time (user + system, every thread, s) of process `pid` from `/proc/PID/stat`.
fn cpu_s(pid: &str, ticks_per_s: f64) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (in parentheses, which may hold spaces): state is field 3,
    // utime 14 and stime 15.
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / ticks_per_s)
}

/// The 1-minute load average (`/proc/loadavg`).
fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
}

/// Clock ticks per second of `/proc/PID/stat` (`getconf CLK_TCK`; Linux's USER_HZ is 100).
fn clock_ticks() -> f64 {
    Command::new("getconf")
        .arg("CLK_TCK")
        .output()
        .ok()
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .and_then(|s| s.trim().parse().ok())
        .filter(|t: &f64| *t > 0.0)
        .unwrap_or(100.0)
}

/// The node process, ended (SIGTERM, then killed) when dropped.
struct NodeProcess {
    child: Child,
}

impl NodeProcess {
    fn pid(&self) -> String {
        self.child.id().to_string()
    }

    /// Whether it has exited, with its stderr.
    fn exited(&mut self) -> Option<String> {
        match self.child.try_wait() {
            Ok(Some(status)) => {
                let mut err = String::new();
                if let Some(mut e) = self.child.stderr.take() {
                    let _ = std::io::Read::read_to_string(&mut e, &mut err);
                }
                Some(format!("exited with {status}: {}", err.trim()))
            }
            _ => None,
        }
    }

    /// SIGTERM (the node publishes a last stop and its summary), then its summary.
    fn stop(mut self) -> Option<serde_json::Value> {
        let _ = Command::new("kill")
            .args(["-TERM", &self.pid()])
            .stderr(Stdio::null())
            .status();
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                let mut out = String::new();
                if let Some(mut o) = self.child.stdout.take() {
                    let _ = std::io::Read::read_to_string(&mut o, &mut out);
                }
                return serde_json::from_str(&out).ok();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }
}

impl Drop for NodeProcess {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// The `q` quantile (0..=1) of sorted `v` (nearest rank).
fn quantile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let rank = (q * v.len() as f64).ceil() as usize;
    v[rank.clamp(1, v.len()) - 1]
}

/// How one step's detections were answered.
enum Answer {
    /// The command came after this long.
    Cmd(Duration, Twist),
    /// The goal ended: the node does not answer once it has arrived or given up.
    GoalEnded,
    /// Nothing within the reply timeout.
    Lost,
}

/// Runs the bench here (this process must be in a loopback-only namespace: see
/// [`run_isolated`]).
///
/// # Errors
/// Not in a loopback-only namespace, the workload cannot be made, the node does not start
/// or answer.
pub fn run(opts: &RosBenchOptions) -> Result<RosLatencyBench, RosBenchError> {
    if !opg_ros::dds::in_loopback_namespace() {
        return Err(RosBenchError::NoNamespace(
            "this process is not in one (use run_isolated)".into(),
        ));
    }
    let dir = tempfile::tempdir().map_err(workload("temporary folder"))?;
    let sim = prepare(dir.path())?;
    let graph = sim.graph.clone();
    let nodes = graph.path.nodes.len() as u32;
    if nodes < 2 {
        return Err(RosBenchError::Workload(format!(
            "the fixture's graph has {nodes} nodes: nothing to drive between"
        )));
    }
    let params = opg_ros::NodeParams {
        use_sim_time: true,
        stamped_cmd_vel: true,
        domain_id: Some(opts.domain),
        ..opg_ros::NodeParams::default()
    };
    params.validate().map_err(workload("node parameters"))?;
    // The same core the node runs, stepped here on the same messages (its time alone).
    let mut shadow = NodeCore::new(graph.clone(), params.clone()).map_err(workload("the core"))?;

    let mut node_proc = NodeProcess {
        child: Command::new(&opts.node_exe)
            .args(["ros", "run"])
            .arg(&sim.graph_path)
            .args(["--sim-time", "--loopback-only", "--json", "--domain-id"])
            .arg(opts.domain.to_string())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                RosBenchError::Node(format!("starting {}: {e}", opts.node_exe.display()))
            })?,
    };
    let pid = node_proc.pid();
    let ticks = clock_ticks();

    let world = NavWorld::new(&sim.scene, &sim.sensors, sim.world_seed)?;
    // The robot starts at node 0's true position.
    let p = graph.path.nodes[0].position_xy_m;
    let w = match &sim.alignment {
        Some(al) => al.to_world(&Pose2::new(p[0], p[1], 0.0)),
        None => Pose2::new(p[0], p[1], 0.0),
    };
    let [x, y] = world.free_near([w.x_m, w.y_m]);
    let mut robot = SimRobot::new(
        Pose2::new(x, y, 0.0),
        RobotConfig::default(),
        mix_seed(opts.seed, 2),
    )
    .map_err(NavError::from)?;
    let mut sense_rng = ChaCha8Rng::seed_from_u64(mix_seed(opts.seed, 1));
    let mut goal_rng = ChaCha8Rng::seed_from_u64(mix_seed(opts.seed, 9));
    let dt_ns = (robot.dt_s() * 1e9).round() as i64;

    // Loopback only, inside the loopback-only namespace as well (belt and braces).
    let ctx = dds::context(opts.domain, true)?;
    let mut node = dds::node(&ctx, "/", "opg_latency_driver", &[])?;
    let q = dds::reliable(10);
    let t = &params.topics;
    let clock_pub = dds::publisher::<Clock>(&mut node, "/clock", q.clone())?;
    let det_pub = dds::publisher::<PanoramicDetections>(&mut node, &t.detections, q.clone())?;
    let odom_pub = dds::publisher::<Odometry>(&mut node, &t.odom, q.clone())?;
    let goal_pub = dds::publisher::<UInt32>(&mut node, &t.goal_node, q.clone())?;
    let cmd_sub = dds::subscription::<TwistStamped>(&mut node, &t.cmd_vel, q.clone())?;
    let status_sub = dds::subscription::<NavStatus>(&mut node, &t.status, q.clone())?;
    let ex = smol::LocalExecutor::new();
    dds::spawn_spinner(&mut node, &ex)?;

    let mut latencies_ms: Vec<f64> = Vec::with_capacity(opts.messages as usize);
    let mut core_us: Vec<f64> = Vec::with_capacity(opts.messages as usize);
    let (mut lost, mut ended, mut goals, mut window_steps) = (0u64, 0u64, 0u64, 0u64);
    let mut window: Option<(Instant, f64, f64)> = None;
    let (mut load_start, mut detections) = (None, 0u64);
    let self_pid = std::process::id().to_string();

    let result: Result<(), RosBenchError> = smol::block_on(ex.run(async {
        use futures::{FutureExt, StreamExt};
        let mut cmds = std::pin::pin!(cmd_sub.async_stream());
        let mut statuses = std::pin::pin!(status_sub.async_stream());
        // Simulated time starts at 1 s (0 reads as "no clock yet").
        let mut now_ns: i64 = 1_000_000_000;
        let clock = |now_ns| {
            let _ = clock_pub.publish(Clock {
                clock: Time::from_nanos(now_ns),
            });
        };
        // Discovery: the node's status heard, and it reads every topic we send and we read
        // its commands.
        let deadline = Instant::now() + opts.discovery_timeout;
        let mut heard = false;
        loop {
            if let Some(why) = node_proc.exited() {
                return Err(RosBenchError::Node(why));
            }
            if Instant::now() > deadline {
                return Err(RosBenchError::Node(format!(
                    "not discovered within {:?}",
                    opts.discovery_timeout
                )));
            }
            clock(now_ns);
            let tick = FutureExt::fuse(smol::Timer::after(Duration::from_millis(50)));
            futures::select! {
                s = statuses.select_next_some() => heard |= s.is_ok(),
                _ = {tick} => {},
            }
            if heard
                && clock_pub.get_subscription_count(&node) > 0
                && det_pub.get_subscription_count(&node) > 0
                && odom_pub.get_subscription_count(&node) > 0
                && goal_pub.get_subscription_count(&node) > 0
                && cmd_sub.get_publisher_count(&node) > 0
            {
                break;
            }
        }
        let mut state = String::new();
        let mut status_goal = String::new();
        let mut goal: Option<u32> = None;
        let mut command = Twist::ZERO;
        let mut sent = 0u64;
        let mut goal_tries = 0u32;
        while (latencies_ms.len() as u64) + lost < opts.messages {
            while let Ok(Some((s, _))) = status_sub.take() {
                state = s.state;
                status_goal = s.goal;
            }
            let current = goal.map(|g| format!("node {g}"));
            if goal.is_none() || (terminal(&state) && current.as_deref() == Some(&*status_goal)) {
                // The next goal: another node, drawn; sent until the node reports it taken.
                goal_tries += 1;
                if goal_tries > 1000 {
                    return Err(RosBenchError::Node(format!(
                        "1000 goals in a row ended at once (last state {state})"
                    )));
                }
                let mut g = goal_rng.random_range(0..nodes);
                if Some(g) == goal {
                    g = (g + 1) % nodes;
                }
                goal = Some(g);
                goals += 1;
                let text = format!("node {g}");
                let _ = shadow.on_goal_node(g, now_ns);
                let deadline = Instant::now() + opts.discovery_timeout;
                let mut resend = Instant::now();
                let _ = goal_pub.publish(UInt32 { data: g });
                loop {
                    let tick = FutureExt::fuse(smol::Timer::after(opts.reply_timeout));
                    futures::select! {
                        s = statuses.select_next_some() => if let Ok((s, _)) = s {
                            state = s.state;
                            status_goal = s.goal;
                        },
                        _ = {tick} => {},
                    }
                    if status_goal == text {
                        break;
                    }
                    if Instant::now() > deadline {
                        return Err(RosBenchError::Node(format!(
                            "goal {text} not taken within {:?}",
                            opts.discovery_timeout
                        )));
                    }
                    if resend.elapsed() > Duration::from_secs(1) {
                        let _ = goal_pub.publish(UInt32 { data: g });
                        resend = Instant::now();
                    }
                }
                if terminal(&state) {
                    // Refused at once (say, no route from here): draw another.
                    continue;
                }
            }
            if sent == opts.warmup && window.is_none() {
                let node_cpu = cpu_s(&pid, ticks).unwrap_or(f64::NAN);
                let self_cpu = cpu_s(&self_pid, ticks).unwrap_or(f64::NAN);
                window = Some((Instant::now(), node_cpu, self_cpu));
                load_start = load_average();
            }
            clock(now_ns);
            let odom = odom_msg(robot.odometry(), now_ns);
            let _ = odom_pub.publish(odom.clone());
            let obs = world.sense(robot.truth(), &mut sense_rng);
            let o = robot.odometry();
            let det = PanoramicDetections {
                frame_index: sent as u32,
                world_from_base: Pose::planar(o.x_m, o.y_m, o.yaw_rad),
                ..PanoramicDetections::from_observation(&obs, now_ns)
            };
            let msg = det.clone();
            let t0 = Instant::now();
            let _ = det_pub.publish(msg);
            let mut ended_at: Option<Instant> = None;
            let answer = loop {
                // After the goal ended, a short grace for the command of this very step
                // (published just before the status that says so).
                let wait = match ended_at {
                    Some(e) => Duration::from_millis(20).saturating_sub(e.elapsed()),
                    None => opts.reply_timeout.saturating_sub(t0.elapsed()),
                };
                let tick = FutureExt::fuse(smol::Timer::after(wait));
                futures::select! {
                    c = cmds.select_next_some() => if let Ok((c, _)) = c
                        && c.header.stamp.to_nanos() == Some(now_ns)
                    {
                        break Answer::Cmd(t0.elapsed(), Twist {
                            linear_x_m_s: c.twist.linear.x,
                            linear_y_m_s: c.twist.linear.y,
                            angular_z_rad_s: c.twist.angular.z,
                        });
                    },
                    s = statuses.select_next_some() => if let Ok((s, _)) = s {
                        state = s.state;
                        status_goal = s.goal;
                        if terminal(&state)
                            && current.as_deref() == Some(&*status_goal)
                            && ended_at.is_none()
                        {
                            ended_at = Some(Instant::now());
                        }
                    },
                    _ = {tick} => break if ended_at.is_some() {
                        Answer::GoalEnded
                    } else {
                        Answer::Lost
                    },
                }
            };
            let measured = sent >= opts.warmup;
            match answer {
                Answer::Cmd(d, tw) => {
                    command = tw;
                    goal_tries = 0;
                    if measured {
                        latencies_ms.push(d.as_secs_f64() * 1e3);
                    }
                }
                Answer::GoalEnded => ended += 1,
                Answer::Lost => {
                    // A node that has died would make every message wait out the timeout.
                    if let Some(why) = node_proc.exited() {
                        return Err(RosBenchError::Node(why));
                    }
                    // Counted in the window only, as the latencies are.
                    if measured {
                        lost += 1;
                    }
                }
            }
            if measured {
                window_steps += 1;
                detections += det.detections.len() as u64;
            }
            // The core alone on the same messages, as the node takes them (the clock first).
            let _ = shadow.on_tick(now_ns, 0);
            let _ = shadow.on_odom(&odom, now_ns);
            let active = shadow.is_active();
            let c0 = Instant::now();
            let _ = std::hint::black_box(shadow.on_detections(&det, now_ns));
            let c = c0.elapsed();
            if measured && active {
                core_us.push(c.as_secs_f64() * 1e6);
            }
            if let Some(g) = goal
                && shadow.has_ended()
            {
                // Keep the core driving to the node's goal (it may end a step apart).
                let _ = shadow.on_goal_node(g, now_ns);
            }
            robot.step(&command, Some(world.grid()));
            now_ns += dt_ns;
            sent += 1;
        }
        Ok(())
    }));
    let end_node_cpu = cpu_s(&pid, ticks).unwrap_or(f64::NAN);
    let end_self_cpu = cpu_s(&self_pid, ticks).unwrap_or(f64::NAN);
    let end = Instant::now();
    result?;
    let summary = node_proc.stop();
    let (t_start, node_cpu0, self_cpu0) =
        window.ok_or_else(|| RosBenchError::Workload("no message was measured".into()))?;
    latencies_ms.sort_by(f64::total_cmp);
    core_us.sort_by(f64::total_cmp);
    let steps = window_steps.max(1) as f64;
    let p99 = quantile(&latencies_ms, 0.99);
    Ok(RosLatencyBench {
        messages: latencies_ms.len() as u64 + lost,
        warmup: opts.warmup,
        answered: latencies_ms.len() as u64,
        lost,
        unanswered_goal_ended: ended,
        goals,
        p50_ms: quantile(&latencies_ms, 0.5),
        p99_ms: p99,
        max_ms: latencies_ms.last().copied().unwrap_or(f64::NAN),
        mean_ms: latencies_ms.iter().sum::<f64>() / latencies_ms.len().max(1) as f64,
        target_p99_ms: TARGET_P99_MS,
        meets_target: p99 <= TARGET_P99_MS && lost == 0,
        node_cpu_us_per_step: (end_node_cpu - node_cpu0) / steps * 1e6,
        driver_cpu_us_per_step: (end_self_cpu - self_cpu0) / steps * 1e6,
        core_step_us: quantile(&core_us, 0.5),
        core_step_p99_us: quantile(&core_us, 0.99),
        core_steps: core_us.len() as u64,
        reply_timeout_ms: opts.reply_timeout.as_secs_f64() * 1e3,
        node_dropped: summary
            .as_ref()
            .and_then(|s| s["dropped"].as_u64())
            .unwrap_or(0),
        wall_s: (end - t_start).as_secs_f64(),
        detections_per_message: detections as f64 / steps,
        load_average: load_start.zip(load_average()).map(|(a, b)| [a, b]),
        cores: std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
        setup: "separate node process, sim time lock-step, 127.0.0.1 in a loopback-only \
                network namespace"
            .into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.5), 50.0);
        assert_eq!(quantile(&v, 0.99), 99.0);
        assert_eq!(quantile(&v, 1.0), 100.0);
        assert!(quantile(&[], 0.5).is_nan());
    }
}
