//! The node's logic without DDS: messages in, messages out, time passed in (design.md §4.5,
//! docs/ros.md). [`NodeCore`] wraps the [`Navigator`] (paper §III-D: localise, route, servo;
//! re-localise and re-plan beyond it) and the final approach (beyond the paper) with what a
//! robot needs around them:
//!
//! - **validation**: every message is checked (finite values, ranges, the graph's feature
//!   dimension, array sizes, stamps in order and not in the future); a bad one is dropped and
//!   counted in the status, never panics;
//! - **the watchdog**: the command is zero no later than `stale_timeout_s` after the newest
//!   detections (and odometry, with `require_odom`) stamp, and the navigator is not stepped
//!   on stale data;
//! - **stops**: cancel, a goal that matches nothing, a lost localisation the navigator gives
//!   up on — each publishes a zero command at once and says why in the status;
//! - **limits**: speed, turn rate and (optionally) acceleration; stops are never limited.
//!
//! Time is the node's clock in nanoseconds (the system clock, or `/clock` with
//! `use_sim_time`), given to each call: the same calls give the same outputs.

use crate::msg::{
    self, Header, MarkerArray, NavStatus, Odometry, PanoramicDetections, PoseStamped,
};
use crate::params::{DriveKind, NodeParams, ServoKind};
use opg_core::geometry::{Pose2, odometry_increment, wrap_angle};
use opg_core::graph::ObjectPathGraph;
use opg_core::observation::{Keypoint, Observation, validate_keypoints};
use opg_core::query::{
    EnglishParser, QueryMatch, QueryOptions, SharedQueryIndex, TextEncoder, VocabularyEncoder,
};
use opg_core::route::Goal;
use opg_core::{NavNodeId, ObjectId};
use opg_servo::{
    ApproachAction, ApproachConfig, ApproachTarget, Drive, FinalApproach, NavState, Navigator,
    NavigatorConfig, NavigatorError, PreparedGraph, ServoMode, Twist,
};
use std::sync::Arc;

/// A message the node publishes.
#[derive(Clone, Debug, PartialEq)]
pub enum Output {
    /// On `cmd_vel`: the command (base frame) and its stamp (ns): the stamp of the detections
    /// it answers, or the node's clock for a stop.
    Cmd {
        /// The command.
        twist: msg::Twist,
        /// Its stamp (ns).
        stamp_ns: i64,
    },
    /// On `opg/route`.
    Route(msg::Path),
    /// On `opg/graph_markers`.
    Markers(MarkerArray),
    /// On `opg/current_node`.
    CurrentNode(String),
    /// On `opg/status`.
    Status(Box<NavStatus>),
}

/// Why the node could not start.
#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    /// The graph cannot be navigated with these settings.
    #[error("{0}")]
    Navigator(#[from] NavigatorError),
    /// The query index could not be built.
    #[error("query index: {0}")]
    Query(#[from] opg_core::query::QueryError),
    /// A bad parameter.
    #[error("{0}")]
    Params(#[from] crate::params::ParamsError),
}

/// What the node is doing.
#[derive(Clone, Debug)]
enum Mode {
    /// No goal.
    Idle,
    /// The navigator runs.
    Navigating,
    /// The final approach to the matched object runs (beyond the paper).
    Approaching {
        approach: Box<FinalApproach>,
        /// The last approach command, to tell from odometry whether it was blocked.
        last_move: Option<Twist>,
    },
    /// Ended: `arrived` or `gave_up`.
    Done(&'static str),
    /// Held still: cancelled, no match, a bad goal.
    Stopped,
}

/// The goal as given and what it resolved to.
#[derive(Clone, Debug, Default)]
struct GoalInfo {
    text: String,
    node: Option<NavNodeId>,
    matched: Option<QueryMatch>,
    explanation: String,
}

/// The status reason of a node that stopped because it shut down (Ctrl-C, SIGTERM, the end
/// of `--duration`): its goal did not end; a new node may take it up.
pub const SHUTDOWN_REASON: &str = "the node shut down";

/// The node's logic (module docs).
pub struct NodeCore {
    params: NodeParams,
    graph: Arc<ObjectPathGraph>,
    navigator: Navigator,
    index: SharedQueryIndex,
    parser: EnglishParser,
    approach_cfg: ApproachConfig,
    feature_dim: usize,
    mode: Mode,
    goal: GoalInfo,
    reason: String,
    /// Newest accepted detections stamp (ns).
    last_det_ns: Option<i64>,
    /// Newest accepted odometry: stamp (ns) and base pose (odom frame).
    last_odom: Option<(i64, Pose2)>,
    /// The odometry pose at the previous step.
    step_odom: Option<Pose2>,
    /// The previous step's stamp (ns).
    last_step_ns: Option<i64>,
    /// The last command published and its stamp.
    last_cmd: Twist,
    last_cmd_ns: Option<i64>,
    /// Held still by the watchdog (stale data) since the last fresh step.
    held_stale: bool,
    route: Vec<NavNodeId>,
    current: Option<NavNodeId>,
    events: Vec<String>,
    received: u64,
    dropped: u64,
    last_drop: String,
    stale_stops: u64,
    last_status_ns: Option<i64>,
    status_dirty: bool,
}

/// The navigator settings for `params` (its servo law and drive).
pub fn navigator_config(params: &NodeParams) -> NavigatorConfig {
    let mut cfg = NavigatorConfig::default().with_servo_mode(match params.servo {
        ServoKind::RangeAided => ServoMode::RangeAided,
        ServoKind::BearingOnly => ServoMode::BearingOnly,
    });
    cfg.executor.drive = drive_of(params.drive);
    cfg
}

fn drive_of(d: DriveKind) -> Drive {
    match d {
        DriveKind::Unicycle => Drive::Unicycle,
        DriveKind::Holonomic => Drive::Holonomic,
    }
}

fn to_msg_twist(t: &Twist) -> msg::Twist {
    msg::Twist::planar(t.linear_x_m_s, t.linear_y_m_s, t.angular_z_rad_s)
}

fn nav_state_name(s: &NavState) -> &'static str {
    match s {
        NavState::Idle => "idle",
        NavState::Localising => "localising",
        NavState::Servoing => "servoing",
        NavState::Reacquiring => "reacquiring",
        NavState::Arrived => "arrived",
        NavState::GaveUp { .. } => "gave_up",
    }
}

fn secs(ns: i64) -> f64 {
    ns as f64 * 1e-9
}

impl NodeCore {
    /// A node on `graph` with `params`.
    ///
    /// # Errors
    /// Bad parameters, or a graph the navigator cannot use.
    pub fn new(graph: Arc<ObjectPathGraph>, params: NodeParams) -> Result<NodeCore, CoreError> {
        params.validate()?;
        let cfg = navigator_config(&params);
        let prepared = Arc::new(PreparedGraph::new(graph.clone(), &cfg.executor.servo)?);
        let navigator = Navigator::with_prepared(prepared, cfg)?;
        let encoder: Arc<dyn TextEncoder> = Arc::new(VocabularyEncoder::new(
            opg_core::query::bundled::minilm().clone(),
        ));
        let index = SharedQueryIndex::new(graph.clone(), encoder)?;
        let parser = EnglishParser::with_room_words(graph.scene.rooms.iter().map(|r| &r.label));
        let approach_cfg = ApproachConfig {
            drive: drive_of(params.drive),
            ..ApproachConfig::default()
        };
        // The graph's feature dimension: its objects' (or its snapshots'); detections must match.
        let feature_dim = graph
            .scene
            .objects
            .first()
            .map(|o| o.feature.len())
            .or_else(|| {
                graph
                    .path
                    .nodes
                    .iter()
                    .find_map(|n| n.snapshot.first().map(|k| k.feature.len()))
            })
            .unwrap_or(0);
        Ok(NodeCore {
            params,
            graph,
            navigator,
            index,
            parser,
            approach_cfg,
            feature_dim,
            mode: Mode::Idle,
            goal: GoalInfo::default(),
            reason: String::new(),
            last_det_ns: None,
            last_odom: None,
            step_odom: None,
            last_step_ns: None,
            last_cmd: Twist::ZERO,
            last_cmd_ns: None,
            held_stale: false,
            route: Vec::new(),
            current: None,
            events: Vec::new(),
            received: 0,
            dropped: 0,
            last_drop: String::new(),
            stale_stops: 0,
            last_status_ns: None,
            status_dirty: true,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &NodeParams {
        &self.params
    }

    /// The graph.
    pub fn graph(&self) -> &Arc<ObjectPathGraph> {
        &self.graph
    }

    /// Messages dropped as bad so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Messages received so far (bad ones included).
    pub fn received(&self) -> u64 {
        self.received
    }

    /// A message that could not be decoded at all (malformed CDR): dropped and counted.
    pub fn on_malformed(&mut self, topic: &str, why: &str) -> Vec<Output> {
        self.received += 1;
        self.drop_message(topic, format!("malformed: {why}"))
    }

    /// Whether a goal was given and its run has ended (arrived, gave up, stopped).
    pub fn has_ended(&self) -> bool {
        matches!(self.mode, Mode::Done(_) | Mode::Stopped)
    }

    /// The node is shutting down: a zero command when the robot may be moving, and a last
    /// status.
    pub fn shutdown(&mut self, now_ns: i64) -> Vec<Output> {
        let mut out = Vec::new();
        if self.last_cmd != Twist::ZERO || self.is_active() {
            out.push(self.zero(now_ns));
        }
        if self.is_active() {
            self.mode = Mode::Stopped;
            self.reason = SHUTDOWN_REASON.into();
        }
        out.push(Output::Status(Box::new(self.status(now_ns))));
        out
    }

    /// Whether a goal is being driven to (navigating or approaching).
    pub fn is_active(&self) -> bool {
        matches!(self.mode, Mode::Navigating | Mode::Approaching { .. })
    }

    /// The state's name, as in the status.
    pub fn state_name(&self) -> &'static str {
        match &self.mode {
            Mode::Idle => "idle",
            Mode::Navigating => nav_state_name(&self.navigator.state()),
            Mode::Approaching { .. } => "approaching",
            Mode::Done(s) => s,
            Mode::Stopped => "stopped",
        }
    }

    fn drop_message(&mut self, topic: &str, why: String) -> Vec<Output> {
        self.dropped += 1;
        self.last_drop = format!("{topic}: {why}");
        self.event(serde_json::json!({"event": "dropped", "topic": topic, "why": why}));
        Vec::new()
    }

    fn event(&mut self, v: serde_json::Value) {
        // Bounded: a flood of bad messages must not grow the status without limit.
        if self.events.len() < 64 {
            self.events.push(v.to_string());
        }
        self.status_dirty = true;
    }

    /// The startup messages: the graph's markers (transient local) and a status.
    pub fn start(&mut self, now_ns: i64) -> Vec<Output> {
        vec![
            Output::Markers(crate::markers::graph_markers(
                &self.graph,
                &self.route,
                &self.params.map_frame,
                now_ns,
            )),
            Output::Status(Box::new(self.status(now_ns))),
        ]
    }

    /// A goal phrase (`goal_text`).
    pub fn on_goal_text(&mut self, text: &str, now_ns: i64) -> Vec<Output> {
        self.received += 1;
        let text = text.trim();
        if text.is_empty() || text.len() > 1000 {
            return self.drop_message(
                &self.params.topics.goal_text.clone(),
                format!(
                    "a goal phrase must have 1 to 1000 bytes, got {}",
                    text.len()
                ),
            );
        }
        self.begin_goal(format!("{text:?}"));
        let result =
            self.navigator
                .set_goal_text(text, &self.index, &self.parser, &QueryOptions::default());
        match result {
            Ok(m) => {
                self.goal.node = self.navigator.goal();
                self.goal.explanation = serde_json::to_string(&m.explanation).unwrap_or_default();
                self.event(serde_json::json!({
                    "event": "goal", "text": text, "object": m.object.0, "label": m.label,
                    "goal_node": self.goal.node.map(|n| n.0),
                }));
                self.goal.matched = Some(m);
                self.mode = Mode::Navigating;
                self.after_goal(now_ns)
            }
            Err(e) => {
                if let NavigatorError::NoMatch {
                    message, nearest, ..
                } = &e
                {
                    self.goal.explanation = format!("{message}; nearest: {nearest}");
                }
                self.stop_with(format!("goal {text:?}: {e}"), now_ns)
            }
        }
    }

    /// A goal node (`goal_node`).
    pub fn on_goal_node(&mut self, id: u32, now_ns: i64) -> Vec<Output> {
        self.received += 1;
        let nodes = self.graph.path.nodes.len();
        if id as usize >= nodes {
            self.begin_goal(format!("node {id}"));
            return self.stop_with(
                format!("goal node {id}: no such node (the graph has {nodes}, ids 0..{nodes})"),
                now_ns,
            );
        }
        self.begin_goal(format!("node {id}"));
        match self.navigator.set_goal(Goal::Node(NavNodeId(id))) {
            Ok(n) => {
                self.goal.node = Some(n);
                self.event(serde_json::json!({"event": "goal", "node": id}));
                self.mode = Mode::Navigating;
                self.after_goal(now_ns)
            }
            Err(e) => self.stop_with(format!("goal node {id}: {e}"), now_ns),
        }
    }

    /// `cancel`: stop now and forget the goal's run.
    pub fn on_cancel(&mut self, now_ns: i64) -> Vec<Output> {
        self.received += 1;
        if matches!(self.mode, Mode::Idle) {
            return vec![Output::Status(Box::new(self.status(now_ns)))];
        }
        self.navigator.start_unknown();
        self.stop_with("cancelled".into(), now_ns)
    }

    fn begin_goal(&mut self, text: String) {
        self.goal = GoalInfo {
            text,
            ..GoalInfo::default()
        };
        self.reason.clear();
        self.route.clear();
    }

    fn after_goal(&mut self, now_ns: i64) -> Vec<Output> {
        // The first step's motion is measured from here, and its dt is the nominal period
        // (as the simulator's loop steps).
        self.step_odom = self.last_odom.map(|(_, p)| p);
        self.last_step_ns = None;
        self.held_stale = false;
        vec![Output::Status(Box::new(self.status(now_ns)))]
    }

    fn stop_with(&mut self, reason: String, now_ns: i64) -> Vec<Output> {
        self.mode = Mode::Stopped;
        self.event(serde_json::json!({"event": "stopped", "reason": reason}));
        self.reason = reason;
        let mut out = vec![self.zero(now_ns)];
        out.push(Output::Status(Box::new(self.status(now_ns))));
        out
    }

    fn zero(&mut self, stamp_ns: i64) -> Output {
        self.last_cmd = Twist::ZERO;
        self.last_cmd_ns = Some(stamp_ns);
        Output::Cmd {
            twist: msg::Twist::default(),
            stamp_ns,
        }
    }

    /// Odometry (`odom`).
    pub fn on_odom(&mut self, m: &Odometry, now_ns: i64) -> Vec<Output> {
        self.received += 1;
        let topic = self.params.topics.odom.clone();
        let Some(stamp) = m.header.stamp.to_nanos() else {
            return self.drop_message(&topic, "header.stamp.nanosec ≥ 1e9".into());
        };
        let p = &m.pose.pose.position;
        let Some(yaw) = m.pose.pose.orientation.yaw() else {
            return self.drop_message(
                &topic,
                "orientation is not a finite, non-zero quaternion".into(),
            );
        };
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return self.drop_message(
                &topic,
                format!("position ({}, {}, {}) is not finite", p.x, p.y, p.z),
            );
        }
        if let Some(why) = self.stamp_problem(stamp, self.last_odom.map(|(s, _)| s), now_ns) {
            return self.drop_message(&topic, why);
        }
        self.last_odom = Some((stamp, Pose2::new(p.x, p.y, yaw)));
        Vec::new()
    }

    fn stamp_problem(&self, stamp: i64, last: Option<i64>, now_ns: i64) -> Option<String> {
        if let Some(l) = last
            && stamp <= l
        {
            return Some(format!(
                "stamp {:.3} s is not after the newest accepted ({:.3} s): out of order or duplicate",
                secs(stamp),
                secs(l)
            ));
        }
        let ahead = secs(stamp - now_ns);
        if ahead > self.params.max_future_s {
            return Some(format!(
                "stamp is {ahead:.3} s ahead of the node's clock (max_future_s = {})",
                self.params.max_future_s
            ));
        }
        None
    }

    /// The detections as an observation, or why they are bad.
    fn observation(&self, m: &PanoramicDetections) -> Result<Observation, String> {
        if m.detections.len() > self.params.max_detections {
            return Err(format!(
                "{} detections, more than max_detections = {}",
                m.detections.len(),
                self.params.max_detections
            ));
        }
        let fov = f64::from(m.fov_rad);
        if !(fov.is_finite() && fov > 0.0 && fov <= std::f64::consts::TAU + 1e-6) {
            return Err(format!("fov_rad = {} must be in (0, 2π]", m.fov_rad));
        }
        let keypoints: Vec<Keypoint> = m
            .detections
            .iter()
            .map(|d| Keypoint {
                bearing_rad: if d.bearing_rad.is_finite() {
                    wrap_angle(f64::from(d.bearing_rad))
                } else {
                    f64::from(d.bearing_rad)
                },
                range_m: d.has_range.then_some(f64::from(d.range_m)),
                label: d.label.clone(),
                feature: d.feature.clone(),
                confidence: d.confidence,
                object: None,
            })
            .collect();
        validate_keypoints(&keypoints, self.feature_dim).map_err(|e| e.to_string())?;
        Ok(Observation {
            fov_rad: fov.min(std::f64::consts::TAU),
            keypoints,
        })
    }

    /// Detections (`detections`): validate, check staleness, step, limit, command.
    pub fn on_detections(&mut self, m: &PanoramicDetections, now_ns: i64) -> Vec<Output> {
        self.received += 1;
        let topic = self.params.topics.detections.clone();
        let Some(stamp) = m.header.stamp.to_nanos() else {
            return self.drop_message(&topic, "header.stamp.nanosec ≥ 1e9".into());
        };
        let obs = match self.observation(m) {
            Ok(o) => o,
            Err(why) => return self.drop_message(&topic, why),
        };
        if let Some(why) = self.stamp_problem(stamp, self.last_det_ns, now_ns) {
            return self.drop_message(&topic, why);
        }
        self.last_det_ns = Some(stamp);
        if !self.is_active() {
            return self.maybe_status(now_ns);
        }
        // Stale data: hold still, do not step.
        if let Some(why) = self.stale_reason(now_ns, 0) {
            let mut out = Vec::new();
            if !self.held_stale {
                self.held_stale = true;
                self.stale_stops += 1;
                self.event(serde_json::json!({"event": "stale", "why": why}));
                self.reason = why;
            }
            out.push(self.zero(stamp));
            out.extend(self.maybe_status(now_ns));
            return out;
        }
        if self.held_stale {
            self.held_stale = false;
            self.reason.clear();
            self.event(serde_json::json!({"event": "fresh"}));
        }
        let odom_pose = self.last_odom.map(|(_, p)| p);
        let delta = match (self.step_odom, odom_pose) {
            (Some(a), Some(b)) => Some(odometry_increment(a, b)),
            _ if self.params.require_odom => Some([0.0; 3]),
            _ => None,
        };
        let dt = match self.last_step_ns {
            Some(l) => secs(stamp - l),
            None => self.params.detection_period_s,
        };
        self.step_odom = odom_pose;
        self.last_step_ns = Some(stamp);
        let mut out = Vec::new();
        let twist = if matches!(self.mode, Mode::Navigating) {
            self.navigate(&obs, delta, dt, now_ns, &mut out)
        } else {
            self.approach(&obs, delta, dt)
        };
        let twist = self.limit(twist, stamp);
        self.last_cmd = twist;
        self.last_cmd_ns = Some(stamp);
        out.insert(
            0,
            Output::Cmd {
                twist: to_msg_twist(&twist),
                stamp_ns: stamp,
            },
        );
        out.extend(self.maybe_status(now_ns));
        out
    }

    fn navigate(
        &mut self,
        obs: &Observation,
        delta: Option<[f64; 3]>,
        dt: f64,
        now_ns: i64,
        out: &mut Vec<Output>,
    ) -> Twist {
        let step = self.navigator.step(obs, delta, dt);
        for ev in &step.events {
            if let Ok(v) = serde_json::to_value(ev) {
                self.event(v);
            }
        }
        if step.route != self.route {
            self.route = step.route.clone();
            out.push(Output::Route(self.route_msg(now_ns)));
            out.push(Output::Markers(crate::markers::graph_markers(
                &self.graph,
                &self.route,
                &self.params.map_frame,
                now_ns,
            )));
            self.status_dirty = true;
        }
        if step.current_node != self.current {
            self.current = step.current_node;
            if let Some(n) = self.current {
                out.push(Output::CurrentNode(format!("node {}", n.0)));
            }
            self.status_dirty = true;
        }
        match step.state {
            NavState::Arrived => {
                let target = self
                    .goal
                    .matched
                    .as_ref()
                    .and_then(|m| self.graph.scene.objects.get(m.object.index()))
                    .filter(|_| self.params.final_approach)
                    .map(|o| ApproachTarget {
                        label: o.label.clone(),
                        feature: o.feature.clone(),
                    });
                self.mode = match target.and_then(|t| {
                    FinalApproach::new(t, &self.approach_cfg, self.params.detection_period_s).ok()
                }) {
                    Some(a) => Mode::Approaching {
                        approach: Box::new(a),
                        last_move: None,
                    },
                    None => Mode::Done("arrived"),
                };
                Twist::ZERO
            }
            NavState::GaveUp { reason } => {
                self.reason = format!(
                    "gave up: {}",
                    serde_json::to_string(&reason).unwrap_or_default()
                );
                self.mode = Mode::Done("gave_up");
                Twist::ZERO
            }
            _ => step.twist,
        }
    }

    /// One final-approach step; `delta` tells whether the last approach command was blocked
    /// (odometry moved under half of what it asked for).
    fn approach(&mut self, obs: &Observation, delta: Option<[f64; 3]>, dt: f64) -> Twist {
        let Mode::Approaching {
            approach,
            last_move,
        } = &mut self.mode
        else {
            return Twist::ZERO;
        };
        let blocked = match (last_move.as_ref(), delta) {
            (Some(m), Some(d)) => {
                let asked = m.linear_x_m_s.hypot(m.linear_y_m_s) * dt;
                asked > 1e-3 && d[0].hypot(d[1]) < 0.5 * asked
            }
            _ => false,
        };
        match approach.step(obs, blocked) {
            ApproachAction::Move(t) => {
                *last_move = Some(t);
                t
            }
            ApproachAction::Wait => {
                *last_move = None;
                Twist::ZERO
            }
            ApproachAction::End(end) => {
                let end = serde_json::to_value(end).unwrap_or_default();
                self.mode = Mode::Done("arrived");
                self.event(serde_json::json!({"event": "approach_ended", "end": end}));
                Twist::ZERO
            }
        }
    }

    /// The speed and turn-rate limits, then the acceleration limits against the last command
    /// (a stop is never limited).
    fn limit(&self, t: Twist, stamp_ns: i64) -> Twist {
        let p = &self.params;
        let finite = |v: f64| if v.is_finite() { v } else { 0.0 };
        let (mut vx, mut vy) = (finite(t.linear_x_m_s), finite(t.linear_y_m_s));
        if p.drive == DriveKind::Unicycle {
            vy = 0.0;
        }
        let speed = vx.hypot(vy);
        if speed > p.max_linear_m_s {
            vx *= p.max_linear_m_s / speed;
            vy *= p.max_linear_m_s / speed;
        }
        let mut w = finite(t.angular_z_rad_s).clamp(-p.max_angular_rad_s, p.max_angular_rad_s);
        if vx == 0.0 && vy == 0.0 && w == 0.0 {
            return Twist::ZERO;
        }
        let dt = self
            .last_cmd_ns
            .map_or(p.detection_period_s, |l| secs(stamp_ns - l));
        let dt = if dt > 0.0 { dt } else { p.detection_period_s };
        if p.max_linear_accel_m_s2 > 0.0 {
            let (dx, dy) = (
                vx - self.last_cmd.linear_x_m_s,
                vy - self.last_cmd.linear_y_m_s,
            );
            let dv = dx.hypot(dy);
            let max = p.max_linear_accel_m_s2 * dt;
            if dv > max {
                vx = self.last_cmd.linear_x_m_s + dx * max / dv;
                vy = self.last_cmd.linear_y_m_s + dy * max / dv;
            }
        }
        if p.max_angular_accel_rad_s2 > 0.0 {
            let max = p.max_angular_accel_rad_s2 * dt;
            let dw = w - self.last_cmd.angular_z_rad_s;
            w = self.last_cmd.angular_z_rad_s + dw.clamp(-max, max);
        }
        Twist {
            linear_x_m_s: vx,
            linear_y_m_s: vy,
            angular_z_rad_s: w,
        }
    }

    /// Why the data is stale at `now_ns` with `margin_ns` to spare, if it is.
    fn stale_reason(&self, now_ns: i64, margin_ns: i64) -> Option<String> {
        let limit = (self.params.stale_timeout_s * 1e9) as i64 - margin_ns;
        let age = |s: i64| now_ns - s;
        match self.last_det_ns {
            None => return Some("no detections yet".into()),
            Some(s) if age(s) > limit => {
                return Some(format!(
                    "stale detections: newest is {:.3} s old (stale_timeout_s = {})",
                    secs(age(s)),
                    self.params.stale_timeout_s
                ));
            }
            _ => {}
        }
        if self.params.require_odom {
            match self.last_odom {
                None => return Some("no odometry yet (require_odom)".into()),
                Some((s, _)) if age(s) > limit => {
                    return Some(format!(
                        "stale odometry: newest is {:.3} s old (stale_timeout_s = {})",
                        secs(age(s)),
                        self.params.stale_timeout_s
                    ));
                }
                _ => {}
            }
        }
        None
    }

    /// The watchdog and the periodic status, at the node's clock `now_ns`; `margin_ns` is the
    /// time to the next tick (the system clock's watchdog period; 0 on `/clock` ticks), so
    /// that the zero goes out before the deadline.
    pub fn on_tick(&mut self, now_ns: i64, margin_ns: i64) -> Vec<Output> {
        let mut out = Vec::new();
        let moving = self.last_cmd != Twist::ZERO;
        if self.is_active()
            && moving
            && let Some(why) = self.stale_reason(now_ns, margin_ns)
        {
            self.held_stale = true;
            self.stale_stops += 1;
            self.event(serde_json::json!({"event": "stale", "why": why}));
            self.reason = why;
            out.push(self.zero(now_ns));
        }
        let period = if self.params.status_rate_hz > 0.0 {
            (1e9 / self.params.status_rate_hz) as i64
        } else {
            i64::MAX
        };
        let due = self
            .last_status_ns
            .is_none_or(|l| now_ns.saturating_sub(l) >= period);
        if self.status_dirty || due {
            out.push(Output::Status(Box::new(self.status(now_ns))));
        }
        out
    }

    fn maybe_status(&mut self, now_ns: i64) -> Vec<Output> {
        if self.status_dirty {
            vec![Output::Status(Box::new(self.status(now_ns)))]
        } else {
            Vec::new()
        }
    }

    fn route_msg(&self, now_ns: i64) -> msg::Path {
        let frame = &self.params.map_frame;
        msg::Path {
            header: Header::at(now_ns, frame),
            poses: self
                .route
                .iter()
                .filter_map(|n| self.graph.path.nodes.get(n.index()))
                .map(|n| PoseStamped {
                    header: Header::at(now_ns, frame),
                    pose: msg::Pose::planar(n.position_xy_m[0], n.position_xy_m[1], 0.0),
                })
                .collect(),
        }
    }

    /// The status now (and the events since the previous one are handed over).
    pub fn status(&mut self, now_ns: i64) -> NavStatus {
        self.last_status_ns = Some(now_ns);
        self.status_dirty = false;
        let m = self.goal.matched.as_ref();
        NavStatus {
            header: Header::at(now_ns, &self.params.map_frame),
            state: self.state_name().to_string(),
            goal: self.goal.text.clone(),
            has_goal_node: self.goal.node.is_some(),
            goal_node: self.goal.node.map_or(0, |n| n.0),
            has_matched_object: m.is_some(),
            matched_object: m.map_or(0, |m| m.object.0),
            matched_label: m.map(|m| m.label.clone()).unwrap_or_default(),
            match_explanation: self.goal.explanation.clone(),
            reason: self.reason.clone(),
            current_node: self
                .current
                .map(|n| format!("node {}", n.0))
                .unwrap_or_default(),
            route: self.route.iter().map(|n| n.0).collect(),
            events: std::mem::take(&mut self.events),
            messages_received: self.received,
            messages_dropped: self.dropped,
            last_drop: self.last_drop.clone(),
            stale_stops: self.stale_stops,
        }
    }

    /// The object a phrase matched, if any.
    pub fn matched_object(&self) -> Option<ObjectId> {
        self.goal.matched.as_ref().map(|m| m.object)
    }
}
