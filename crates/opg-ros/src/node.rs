//! The ROS 2 node: [`NodeCore`] on DDS through ros2-client (`opg ros run GRAPH`). One
//! single-threaded executor runs ros2-client's spinner (discovery, parameter services), the
//! subscriptions and the watchdog timer; every message goes through the core in arrival order
//! and what it returns is published at once (and recorded with `--record`).

use crate::bag::BagWriter;
use crate::core::{NodeCore, Output};
use crate::dds::{self, DdsError};
use crate::msg::{
    Clock, Empty, Header, MarkerArray, NavStatus, Odometry, PanoramicDetections, RosMessage,
    StringMsg, Twist, TwistStamped, UInt32,
};
use crate::params::NodeParams;
use futures::StreamExt;
use ros2_client::{ParameterValue, Publisher};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How to run the node.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Restrict the participant to 127.0.0.1 (outside a loopback-only namespace).
    pub loopback_only: bool,
    /// Write every topic in and out to this rosbag2 MCAP.
    pub record: Option<PathBuf>,
    /// Stop after this long (wall clock).
    pub duration: Option<Duration>,
    /// With `use_sim_time`: stop after this much simulated time, counted from the first
    /// `/clock` sample (a restart mid-route at a simulated instant, for the fault tests).
    pub sim_duration: Option<Duration>,
    /// Stop when this turns true (a signal handler's flag).
    pub stop: Option<Arc<AtomicBool>>,
    /// Stop once the goal has ended (arrived, gave up, stopped).
    pub exit_when_done: bool,
}

/// What a run did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct RunSummary {
    /// Messages received.
    pub received: u64,
    /// Messages dropped as bad.
    pub dropped: u64,
    /// Commands published.
    pub commands: u64,
    /// The final state.
    pub state: String,
    /// Messages recorded.
    pub recorded: u64,
    /// The bag written.
    pub record: Option<PathBuf>,
}

/// Why the node stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// DDS could not be set up.
    #[error(transparent)]
    Dds(#[from] DdsError),
    /// The recording failed.
    #[error("recording: {0}")]
    Bag(#[from] crate::bag::BagError),
}

fn param_value(v: &serde_json::Value) -> ParameterValue {
    match v {
        serde_json::Value::Bool(b) => ParameterValue::Boolean(*b),
        serde_json::Value::Number(n) => match n.as_i64() {
            Some(i) => ParameterValue::Integer(i),
            None => ParameterValue::Double(n.as_f64().unwrap_or(0.0)),
        },
        serde_json::Value::String(s) => ParameterValue::String(s.clone()),
        serde_json::Value::Null => ParameterValue::NotSet,
        other => ParameterValue::String(other.to_string()),
    }
}

struct Outputs {
    cmd: Option<Publisher<Twist>>,
    cmd_stamped: Option<Publisher<TwistStamped>>,
    route: Publisher<crate::msg::Path>,
    markers: Publisher<MarkerArray>,
    current: Publisher<StringMsg>,
    status: Publisher<NavStatus>,
    base_frame: String,
    /// Absolute topic names for the bag: the outputs (cmd_vel, route, markers, current
    /// node, status), then the inputs (detections, odom, goal_text, goal_node, cancel).
    names: [String; 10],
    bag: Option<BagWriter>,
    commands: u64,
    state: String,
    bag_error: Option<crate::bag::BagError>,
}

impl Outputs {
    /// Records `m` on output topic `which` (an index into `names`), when recording.
    fn record<M: RosMessage>(&mut self, which: usize, stamp_ns: i64, m: &M) {
        if let Some(b) = self.bag.as_mut()
            && self.bag_error.is_none()
            && let Err(e) = b.write(&self.names[which], dds::wall_ns(), stamp_ns, m)
        {
            self.bag_error = Some(e);
        }
    }

    fn publish(&mut self, outs: Vec<Output>) {
        for o in outs {
            // A full send window or a vanished peer must not stop the node: the next message
            // is published anyway (reliable QoS retransmits what it can). Each message is
            // recorded before it is handed over, so nothing is copied for the bag.
            let now = dds::wall_ns();
            match o {
                Output::Cmd { twist, stamp_ns } => {
                    self.commands += 1;
                    if self.cmd_stamped.is_some() {
                        let m = TwistStamped {
                            header: Header::at(stamp_ns, &self.base_frame),
                            twist,
                        };
                        self.record(0, stamp_ns, &m);
                        if let Some(p) = &self.cmd_stamped {
                            let _ = p.publish(m);
                        }
                    } else {
                        self.record(0, stamp_ns, &twist);
                        if let Some(p) = &self.cmd {
                            let _ = p.publish(twist);
                        }
                    }
                }
                Output::Route(m) => {
                    self.record(1, now, &m);
                    let _ = self.route.publish(m);
                }
                Output::Markers(m) => {
                    self.record(2, now, &m);
                    let _ = self.markers.publish(m);
                }
                Output::CurrentNode(s) => {
                    let m = StringMsg { data: s };
                    self.record(3, now, &m);
                    let _ = self.current.publish(m);
                }
                Output::Status(m) => {
                    self.record(4, now, &*m);
                    self.state.clone_from(&m.state);
                    let _ = self.status.publish(*m);
                }
            }
        }
    }
}

/// Runs the node until a stop condition of `opts` (or forever).
///
/// # Errors
/// DDS cannot be set up, or the recording cannot be written.
pub fn run(mut core: NodeCore, opts: &RunOptions) -> Result<RunSummary, NodeError> {
    let params: NodeParams = core.params().clone();
    let domain = dds::domain_id(params.domain_id);
    let ctx = dds::context(domain, opts.loopback_only)?;
    let declared: Vec<(String, ParameterValue)> = params
        .flat()
        .iter()
        .filter(|(k, _)| k != "use_sim_time")
        .map(|(k, v)| (k.clone(), param_value(v)))
        .collect();
    let mut node = dds::node(&ctx, &params.namespace, &params.node_name, &declared)?;
    let t = &params.topics;
    let q = dds::reliable(10);
    let det_sub = dds::subscription::<PanoramicDetections>(&mut node, &t.detections, q.clone())?;
    let odom_sub = dds::subscription::<Odometry>(&mut node, &t.odom, q.clone())?;
    let text_sub = dds::subscription::<StringMsg>(&mut node, &t.goal_text, q.clone())?;
    let goal_node_sub = dds::subscription::<UInt32>(&mut node, &t.goal_node, q.clone())?;
    let cancel_sub = dds::subscription::<Empty>(&mut node, &t.cancel, q.clone())?;
    let clock_sub = if params.use_sim_time {
        Some(dds::subscription::<Clock>(&mut node, "/clock", q.clone())?)
    } else {
        None
    };
    let (cmd, cmd_stamped) = if params.stamped_cmd_vel {
        (
            None,
            Some(dds::publisher::<TwistStamped>(
                &mut node,
                &t.cmd_vel,
                q.clone(),
            )?),
        )
    } else {
        (
            Some(dds::publisher::<Twist>(&mut node, &t.cmd_vel, q.clone())?),
            None,
        )
    };
    let ns = &params.namespace;
    let mut outs = Outputs {
        cmd,
        cmd_stamped,
        route: dds::publisher(&mut node, &t.route, dds::latched())?,
        markers: dds::publisher(&mut node, &t.graph_markers, dds::latched())?,
        current: dds::publisher(&mut node, &t.current_node, dds::latched())?,
        status: dds::publisher(&mut node, &t.status, q.clone())?,
        base_frame: params.base_frame.clone(),
        names: [
            dds::resolve(ns, &t.cmd_vel),
            dds::resolve(ns, &t.route),
            dds::resolve(ns, &t.graph_markers),
            dds::resolve(ns, &t.current_node),
            dds::resolve(ns, &t.status),
            dds::resolve(ns, &t.detections),
            dds::resolve(ns, &t.odom),
            dds::resolve(ns, &t.goal_text),
            dds::resolve(ns, &t.goal_node),
            dds::resolve(ns, &t.cancel),
        ],
        bag: match &opts.record {
            Some(p) => Some(BagWriter::create(p)?),
            None => None,
        },
        commands: 0,
        state: String::new(),
        bag_error: None,
    };
    let ex = smol::LocalExecutor::new();
    dds::spawn_spinner(&mut node, &ex)?;
    let sim = params.use_sim_time;
    let mut sim_now: i64 = 0;
    let now = |sim_now: i64| if sim { sim_now } else { dds::wall_ns() };
    let period = Duration::from_secs_f64(1.0 / params.watchdog_hz);
    let margin_ns = if sim { 0 } else { period.as_nanos() as i64 };
    let started = Instant::now();
    let mut first_clock: Option<i64> = None;
    // On simulated time the node judges a message by the newest `/clock` sent before it. The
    // executor may hand over a detection before the clock message that preceded it on the
    // wire (they are different topics), so the clock samples already received are taken
    // first, each ticking the watchdog as the clock stream would.
    let catch_up = |sim_now: &mut i64, core: &mut NodeCore| -> Vec<Output> {
        let mut out = Vec::new();
        if let Some(s) = &clock_sub {
            while let Ok(Some((c, _))) = s.take() {
                if let Some(t) = c.clock.to_nanos()
                    && t > *sim_now
                {
                    *sim_now = t;
                    out.extend(core.on_tick(t, 0));
                }
            }
        }
        out
    };
    let run = async {
        outs.publish(core.start(now(sim_now)));
        let mut det = std::pin::pin!(det_sub.async_stream());
        let mut odom = std::pin::pin!(odom_sub.async_stream());
        let mut text = std::pin::pin!(text_sub.async_stream());
        let mut goal_node = std::pin::pin!(goal_node_sub.async_stream());
        let mut cancel = std::pin::pin!(cancel_sub.async_stream());
        let mut clock = std::pin::pin!(
            match &clock_sub {
                Some(s) => s.async_stream().left_stream(),
                None => futures::stream::pending().right_stream(),
            }
            .fuse()
        );
        let mut timer = StreamExt::fuse(smol::Timer::interval(period));
        loop {
            let out = futures::select! {
                m = det.select_next_some() => match m {
                    Ok((m, _)) => {
                        let mut out = catch_up(&mut sim_now, &mut core);
                        // Odometry sent before these detections may still wait (another
                        // topic; `select!` picks among ready streams at random): take it
                        // first, so that the step dead-reckons with it.
                        while let Ok(Some((o, _))) = odom_sub.take() {
                            let n = now(sim_now);
                            outs.record(6, o.header.stamp.to_nanos().unwrap_or(n), &o);
                            out.extend(core.on_odom(&o, n));
                        }
                        let n = now(sim_now);
                        let rec = m.header.stamp.to_nanos().unwrap_or(n);
                        outs.record(5, rec, &m);
                        out.extend(core.on_detections(&m, n));
                        out
                    }
                    Err(e) => core.on_malformed(&params.topics.detections, &format!("{e:?}")),
                },
                m = odom.select_next_some() => match m {
                    Ok((m, _)) => {
                        let mut out = catch_up(&mut sim_now, &mut core);
                        let n = now(sim_now);
                        let rec = m.header.stamp.to_nanos().unwrap_or(n);
                        outs.record(6, rec, &m);
                        out.extend(core.on_odom(&m, n));
                        out
                    }
                    Err(e) => core.on_malformed(&params.topics.odom, &format!("{e:?}")),
                },
                m = text.select_next_some() => match m {
                    Ok((m, _)) => {
                        let n = now(sim_now);
                        outs.record(7, n, &m);
                        core.on_goal_text(&m.data, n)
                    }
                    Err(e) => core.on_malformed(&params.topics.goal_text, &format!("{e:?}")),
                },
                m = goal_node.select_next_some() => match m {
                    Ok((m, _)) => {
                        let n = now(sim_now);
                        outs.record(8, n, &m);
                        core.on_goal_node(m.data, n)
                    }
                    Err(e) => core.on_malformed(&params.topics.goal_node, &format!("{e:?}")),
                },
                m = cancel.select_next_some() => match m {
                    Ok((m, _)) => {
                        let n = now(sim_now);
                        outs.record(9, n, &m);
                        core.on_cancel(n)
                    }
                    Err(e) => core.on_malformed(&params.topics.cancel, &format!("{e:?}")),
                },
                m = clock.select_next_some() => match m {
                    Ok((c, _)) => {
                        if let Some(t) = c.clock.to_nanos() && t > sim_now {
                            sim_now = t;
                        }
                        core.on_tick(sim_now, 0)
                    }
                    Err(e) => core.on_malformed("/clock", &format!("{e:?}")),
                },
                _ = timer.next() => {
                    let stop = opts.stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed))
                        || opts.duration.is_some_and(|d| started.elapsed() >= d)
                        || (opts.exit_when_done && core.has_ended());
                    if stop {
                        break;
                    }
                    if sim { Vec::new() } else { core.on_tick(now(sim_now), margin_ns) }
                }
            };
            outs.publish(out);
            if sim && sim_now > 0 {
                let t0 = *first_clock.get_or_insert(sim_now);
                if opts
                    .sim_duration
                    .is_some_and(|d| sim_now - t0 >= d.as_nanos() as i64)
                {
                    break;
                }
            }
        }
        // Leave the robot still.
        let n = now(sim_now);
        let last = core.shutdown(n);
        outs.publish(last);
        // The last command and status are reliable: give DDS a moment to deliver (and
        // repeat) them before the participant goes, or a peer may never hear the end.
        smol::Timer::after(Duration::from_millis(200)).await;
    };
    smol::block_on(ex.run(run));
    let mut summary = RunSummary {
        received: core.received(),
        dropped: core.dropped(),
        commands: outs.commands,
        state: outs.state.clone(),
        ..RunSummary::default()
    };
    if let Some(e) = outs.bag_error.take() {
        return Err(e.into());
    }
    if let Some(b) = outs.bag.take() {
        summary.recorded = b.messages();
        summary.record = Some(b.finish()?);
    }
    Ok(summary)
}
