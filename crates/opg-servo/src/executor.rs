//! Route execution (paper §III-D.3, "Topological Navigation"; design.md §4.5): the route's nodes
//! are servoed to one after the other.
//!
//! The paper stops at every node ("occasional stopping behavior at relay nodes", the cause it
//! gives for its PLR of 1.23). Going beyond it, a [`RelayMode::PassThrough`] executor switches
//! to the next target as soon as the error to a relay node falls below a looser
//! [`ExecutorConfig::relay_epsilon_rad`], in the same step and without a zero command; only the
//! final node is servoed down to the law's `ε`. [`RelayMode::StopAtEveryNode`] is the paper's
//! behaviour, kept for comparison (E5).
//!
//! Range-aided execution ([`ExecutorConfig::range_aid`], beyond the paper) also keeps the
//! robot's pose in the map frame: a position fix on any route node whose map position is known
//! ([`RouteTarget::position_xy_m`]) is blended into it and odometry
//! ([`RouteExecutor::step_with_motion`]) carries it on, so a target whose keypoints are out of
//! sight (behind the wall beside a door) is headed for through the estimate, and passing and
//! arrival go by the steadier estimated distance. A robot that stops getting nearer
//! ([`ExecutorConfig::stall_timeout_s`]) backs off and sidesteps, then times the edge out.
//! A relay with too few usable keypoints to servo to (a node in an object-free corridor) is a
//! *blind relay* there: headed for and passed on the estimate alone, while it is no older than
//! [`RangeAid::dead_reckoning_m`] ([`RouteExecutor::is_blind`]).
//!
//! When a step has too few matches (and nothing to dead-reckon with) the executor rotates in
//! place to re-acquire the snapshot's keypoints (a limited field of view, or an occluded moment); after
//! [`ExecutorConfig::reacquire_timeout_s`] without them it emits
//! [`ExecutorEvent::NeedRelocalise`] and waits, commanding zero, until the caller re-localises
//! (node initialisation, §III-D.2), plans again and hands over a new route
//! ([`RouteExecutor::replan`]). Per-edge and whole-route timeouts end execution with a
//! [`StopReason`].
//!
//! The executor is a pure state machine: time only advances through the `dt_s` passed to
//! [`RouteExecutor::step`].

use crate::law::{MIN_MATCHES, ServoConfig, ServoOutcome, Twist, servo_step, usable_keypoints};
use crate::matching::Snapshot;
use crate::position::{RangeAid, RangeFix, range_fix};
use crate::{ServoError, check_range};
use opg_core::geometry::wrap_angle;
use opg_core::observation::Observation;
use serde::{Deserialize, Serialize};

/// Progress (m) that restarts the stall clock ([`ExecutorConfig::stall_timeout_s`]).
pub const STALL_PROGRESS_M: f64 = 0.05;

/// Distance to the node (m) within which no stall is counted (the final approach slows down).
const STALL_FREE_RADIUS_M: f64 = 0.3;

/// Weight of a new fix in the pose estimate ([`RouteExecutor`]'s dead reckoning).
const POSE_BLEND: f64 = 0.4;

/// A fix this far from the estimate (m, rad) replaces it instead of being blended in.
const POSE_RESET_M: f64 = 0.5;
const POSE_RESET_RAD: f64 = 0.3;

/// The estimated target and the frame's fix must agree this well (m) for the estimate to
/// stand in for the fix.
const SMOOTH_AGREE_M: f64 = 0.25;

/// Motion since the last fix (m) within which the estimated pose decides relay passing.
const POSE_FRESH_M: f64 = 0.5;

/// Distance driven since the last fix (m) within which the dead-reckoned pose stands in for a
/// missing fix of the current target in passing and arrival (range-aided execution). Without
/// it, a step with the target's keypoints matched but too few of them ranged (the realistic
/// condition drops 30 % of the ranges) fell back to the bearing-only relay rule
/// (`‖e‖ < relay_epsilon_rad`), which is met metres from the node: on `realistic:seed=8` and
/// `procthor:procthor_746` (realistic condition) 34 of 35 and 45 of 48 relays passed > 0.3 m
/// from their node had no fix of it, passed at 0.34–4.2 m (crates/opg-eval/examples/e5_debug.rs).
/// Odometry drifts by about 1 % of the distance, so over 3 m the estimate keeps the error of
/// its last fix (median 0.16 m there) within a few centimetres more.
pub const DEAD_RECKONING_DECIDES_M: f64 = 3.0;

/// Speed of the last command (m/s) below which it gives no direction of travel (the robot
/// stood or only turned), so no node counts as behind it ([`RouteExecutor`]'s abreast rule):
/// a numerical zero, as the abreast test is a sign test of the command's direction.
const DRIVING_MIN_M_S: f64 = 1e-6;

/// Time without progress (s) after which a robot within the relay pass radius counts as at
/// the node.
const NEAR_STALL_S: f64 = 2.0;

/// How far an escape backs off (m; [`ExecutorConfig::stall_escapes`]).
pub const ESCAPE_BACK_M: f64 = 0.15;

/// How far an escape's first sidestep goes (m; the second goes twice as far).
pub const ESCAPE_SIDE_M: f64 = 0.35;

/// Speed of an escape's moves (m/s) and its turn rate (rad/s).
const ESCAPE_SPEED_M_S: f64 = 0.25;
const ESCAPE_TURN_RAD_S: f64 = 1.0;

/// Longest time for one phase of an escape (s): a blocked phase gives way to the next.
const ESCAPE_PHASE_S: f64 = 3.0;

/// One escape from a stall (see [`ExecutorConfig::stall_escapes`]).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Escape {
    phase: EscapePhase,
    /// What is left of the phase: metres to drive or radians to turn (signed).
    remaining: f64,
    /// Time in the phase (s).
    phase_s: f64,
    /// The turn toward the side (rad, signed).
    turn_rad: f64,
    /// The sidestep (m).
    side_m: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum EscapePhase {
    Back,
    Turn,
    Side,
}

/// Whether a node is passed through or is the goal.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum TargetKind {
    /// An intermediate node of the route.
    Relay,
    /// The route's last node.
    Final,
}

/// One node of the route: its snapshot and its role.
#[derive(Clone, Debug, PartialEq)]
pub struct RouteTarget {
    /// The node's snapshot.
    pub snapshot: Snapshot,
    /// Relay or final.
    pub kind: TargetKind,
    /// The node's position (m) in the frame of the snapshots' bearings (the map frame of a
    /// path graph), when known: range-aided dead reckoning ([`RangeAid::dead_reckoning_m`])
    /// heads for it while the node's own keypoints are out of sight. All targets of a route
    /// that carry one must share that frame.
    pub position_xy_m: Option<[f64; 2]>,
}

/// Which command the executor emits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Drive {
    /// `(v_x, v_y)`, no turning while servoing.
    Holonomic,
    /// `(v, ω)`.
    Unicycle,
}

/// What happens at relay nodes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum RelayMode {
    /// Switch to the next target without stopping once the error is below
    /// [`ExecutorConfig::relay_epsilon_rad`].
    PassThrough,
    /// The paper's behaviour: converge to `ε` and stop at every node.
    StopAtEveryNode,
}

/// Settings of the route executor.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExecutorConfig {
    /// The servo law.
    pub servo: ServoConfig,
    /// Which command to emit.
    pub drive: Drive,
    /// Relay behaviour.
    pub relay_mode: RelayMode,
    /// Consecutive converged steps (`‖e‖ < ε`) before a node counts as reached where the law's
    /// `ε` applies (the final node; every node when stopping at each). One frame can dip below
    /// `ε` by chance — a missed near keypoint merges two sectors — so arrival waits for a
    /// confirmation; the robot holds still (zero command) meanwhile. At least 1.
    pub settle_steps: u32,
    /// RMS sector error (rad) below which a relay counts as reached in
    /// [`RelayMode::PassThrough`]; looser than the law's `ε`.
    pub relay_epsilon_rad: f64,
    /// Turn rate while re-acquiring (rad/s, counter-clockwise).
    pub reacquire_turn_rate_rad_s: f64,
    /// How long to rotate without enough matches before asking to re-localise (s).
    pub reacquire_timeout_s: f64,
    /// Longest time on one edge (s).
    pub edge_timeout_s: f64,
    /// Longest time for the whole route, re-plans included (s).
    pub route_timeout_s: f64,
    /// An edge also times out ([`StopReason::EdgeTimeout`]) when the measured distance to the
    /// target (a range fix, or the dead-reckoned estimate) has not come down by
    /// [`STALL_PROGRESS_M`] for this long (s): the robot is pressed against something the
    /// straight line to the node runs into, and the caller had better re-plan than wait out
    /// `edge_timeout_s`. Not counted within 0.3 m of the node nor while re-acquiring. Before
    /// timing out, the executor tries [`ExecutorConfig::stall_escapes`] escapes.
    pub stall_timeout_s: f64,
    /// Escapes from a stall before the edge times out: back off [`ESCAPE_BACK_M`], turn
    /// square to the direction of the node (left first, then right) and drive
    /// [`ESCAPE_SIDE_M`] times the attempt's number that way, then servo again: a base
    /// pressed against a corner of furniture or a door jamb beside the straight line to the
    /// node gets past it. 0 disables.
    pub stall_escapes: u32,
    /// Range-aided execution (beyond the paper; [`crate::position`]): when set and a step's
    /// matches give a position fix, relays are passed and nodes reached by the fixed distance
    /// (not by `‖e‖`, which can be small metres away), and beyond `law_radius_m` the robot
    /// heads straight for the fixed node. Without a fix (no ranges, too few matches) the
    /// bearing-only rules apply. `None` (the default): the paper's bearing-only execution.
    pub range_aid: Option<RangeAid>,
}

impl Default for ExecutorConfig {
    fn default() -> Self {
        Self {
            servo: ServoConfig::default(),
            drive: Drive::Unicycle,
            relay_mode: RelayMode::PassThrough,
            settle_steps: 3,
            relay_epsilon_rad: 0.15,
            reacquire_turn_rate_rad_s: 0.6,
            reacquire_timeout_s: 2.0 * std::f64::consts::PI / 0.6,
            edge_timeout_s: 60.0,
            route_timeout_s: 600.0,
            stall_timeout_s: 3.0,
            stall_escapes: 2,
            range_aid: None,
        }
    }
}

impl ExecutorConfig {
    /// Whether execution keeps a dead-reckoned pose: range-aided with
    /// [`RangeAid::dead_reckoning_m`] > 0 (what blind relays need).
    pub fn dead_reckons(&self) -> bool {
        self.range_aid.is_some_and(|a| a.dead_reckoning_m > 0.0)
    }

    /// Checks every value against its range; the error names the field.
    pub fn validate(&self) -> Result<(), ServoError> {
        self.servo.validate()?;
        let pos = "must be finite and > 0";
        check_range(
            "settle_steps",
            f64::from(self.settle_steps),
            1.0,
            1e9,
            "must be at least 1",
        )?;
        check_range(
            "relay_epsilon_rad",
            self.relay_epsilon_rad,
            0.0,
            std::f64::consts::PI,
            "must be in [0, π]",
        )?;
        check_range(
            "reacquire_turn_rate_rad_s",
            self.reacquire_turn_rate_rad_s,
            -1e3,
            1e3,
            "must be finite",
        )?;
        check_range(
            "reacquire_timeout_s",
            self.reacquire_timeout_s,
            0.0,
            1e9,
            "must be finite and ≥ 0",
        )?;
        check_range("edge_timeout_s", self.edge_timeout_s, 1e-9, 1e9, pos)?;
        check_range("route_timeout_s", self.route_timeout_s, 1e-9, 1e9, pos)?;
        check_range("stall_timeout_s", self.stall_timeout_s, 1e-9, 1e9, pos)?;
        self.range_aid.as_ref().map_or(Ok(()), RangeAid::validate)
    }
}

/// Why execution stopped short of the goal.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum StopReason {
    /// One edge took longer than [`ExecutorConfig::edge_timeout_s`].
    EdgeTimeout {
        /// The target being servoed to.
        target_index: usize,
        /// Time spent on it (s).
        elapsed_s: f64,
    },
    /// The route took longer than [`ExecutorConfig::route_timeout_s`].
    RouteTimeout {
        /// Time since the executor started (s).
        elapsed_s: f64,
    },
}

/// Where the executor stands.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ExecutorState {
    /// Servoing to the current target.
    Servoing,
    /// Too few matches: rotating in place.
    Reacquiring {
        /// Time without enough matches so far (s).
        lost_s: f64,
    },
    /// Re-acquisition failed: waiting for [`RouteExecutor::replan`].
    AwaitingReplan,
    /// At the final node (terminal).
    Arrived,
    /// Stopped by a timeout (terminal).
    Stopped(StopReason),
}

/// Something that happened in a step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ExecutorEvent {
    /// A relay node was reached; the executor now servoes to `target_index + 1`.
    ReachedRelay {
        /// The relay reached.
        target_index: usize,
    },
    /// Too few matches to `target_index`: re-acquisition starts.
    LostMatches {
        /// The current target.
        target_index: usize,
    },
    /// Enough matches again.
    Reacquired {
        /// The current target.
        target_index: usize,
    },
    /// Re-acquisition timed out: re-localise and call [`RouteExecutor::replan`].
    NeedRelocalise {
        /// The target that was lost.
        target_index: usize,
    },
    /// The final node was reached.
    Arrived,
    /// A timeout ended execution.
    Stopped(StopReason),
}

/// The result of one executor step.
#[derive(Clone, Debug, PartialEq)]
pub struct ExecutorStep {
    /// The command to send.
    pub twist: Twist,
    /// What happened, in order.
    pub events: Vec<ExecutorEvent>,
    /// The state after the step.
    pub state: ExecutorState,
    /// The target being servoed to after the step.
    pub target_index: usize,
    /// The law's RMS sector error to the target that produced the command, when it had enough
    /// matches.
    pub error_rms_rad: Option<f64>,
}

/// The route-execution state machine (module docs).
#[derive(Clone, Debug)]
pub struct RouteExecutor {
    cfg: ExecutorConfig,
    route: Vec<RouteTarget>,
    index: usize,
    state: ExecutorState,
    route_elapsed_s: f64,
    edge_elapsed_s: f64,
    /// Consecutive converged steps toward the current target.
    settled: u32,
    /// Smallest fixed distance to the current target so far (range aid; m).
    closest_m: f64,
    /// The robot's pose in the snapshots' (map) frame from the last position fix on a target
    /// with a known position, carried on by the motion since (range-aided dead reckoning).
    map_pose: Option<MapPose>,
    /// The command of the previous step (motion when the caller reports none).
    last_twist: Twist,
    /// The distance to the current target that progress is measured from (m).
    progress_anchor_m: f64,
    /// Time without progress toward the current target (s).
    stalled_s: f64,
    /// The last measured distance to the current target (m).
    progress_d_m: f64,
    /// Direction of the current target in the base frame at the last measure (rad).
    target_bearing_rad: f64,
    /// The escape under way.
    escape: Option<Escape>,
    /// Escapes tried on the current edge.
    escapes: u32,
    /// The node the route starts from ([`RouteExecutor::set_origin`]).
    origin: Option<RouteTarget>,
    /// Per target: whether it is a blind relay ([`RouteExecutor::is_blind`]).
    blind: Vec<bool>,
}

/// A pose in the snapshots' frame: position (m) and the angle of the base's x axis (rad).
#[derive(Clone, Copy, Debug, PartialEq)]
struct MapPose {
    xy_m: [f64; 2],
    yaw_rad: f64,
    /// Distance moved since the fix it came from (m).
    since_fix_m: f64,
}

impl MapPose {
    /// The pose that puts the node at `node_xy_m` (snapshot frame) where `fix` sees it.
    fn from_fix(fix: &RangeFix, node_xy_m: [f64; 2]) -> MapPose {
        // The fix rotates snapshot directions into the base frame by `rotation_rad`, so the
        // base's x axis points at −rotation_rad in the snapshot frame; the node lies at
        // `node_base_xy_m` from the robot, rotated back into the snapshot frame.
        let yaw_rad = -fix.rotation_rad;
        let [bx, by] = fix.node_base_xy_m;
        let (s, c) = yaw_rad.sin_cos();
        MapPose {
            xy_m: [
                node_xy_m[0] - (c * bx - s * by),
                node_xy_m[1] - (s * bx + c * by),
            ],
            yaw_rad,
            since_fix_m: 0.0,
        }
    }

    /// Moves by `(dx, dy)` (m, base frame at mid-motion heading) and turns by `dyaw` (rad).
    fn advance(&mut self, [dx, dy, dyaw]: [f64; 3]) {
        let (s, c) = (self.yaw_rad + dyaw / 2.0).sin_cos();
        self.xy_m[0] += c * dx - s * dy;
        self.xy_m[1] += s * dx + c * dy;
        self.yaw_rad += dyaw;
        self.since_fix_m += dx.hypot(dy);
    }

    /// `xy_m` (snapshot frame) in the base frame.
    fn base_of(&self, xy_m: [f64; 2]) -> [f64; 2] {
        let (dx, dy) = (xy_m[0] - self.xy_m[0], xy_m[1] - self.xy_m[1]);
        let (s, c) = self.yaw_rad.sin_cos();
        [c * dx + s * dy, -s * dx + c * dy]
    }
}

/// Per target of `route`: whether it is a blind relay under `cfg` ([`RouteExecutor::is_blind`]).
fn blind_targets(route: &[RouteTarget], cfg: &ExecutorConfig) -> Vec<bool> {
    let reckons = cfg.dead_reckons();
    route
        .iter()
        .map(|t| {
            reckons
                && t.kind == TargetKind::Relay
                && t.position_xy_m.is_some()
                && usable_keypoints(&t.snapshot, &cfg.servo) < MIN_MATCHES
        })
        .collect()
}

fn check_route(route: &[RouteTarget]) -> Result<(), ServoError> {
    if route.is_empty() {
        return Err(ServoError::EmptyRoute);
    }
    let last = route.len() - 1;
    for (index, t) in route.iter().enumerate() {
        match (t.kind, index == last) {
            (TargetKind::Relay, true) => {
                return Err(ServoError::RouteKinds {
                    index,
                    kind: "a relay",
                });
            }
            (TargetKind::Final, false) => {
                return Err(ServoError::RouteKinds {
                    index,
                    kind: "final",
                });
            }
            _ => {}
        }
    }
    Ok(())
}

impl RouteExecutor {
    /// An executor at the start of `route`.
    ///
    /// # Returns
    /// An error for an invalid `cfg`, an empty route, or one whose kinds are not
    /// relay, …, relay, final.
    pub fn new(route: Vec<RouteTarget>, cfg: ExecutorConfig) -> Result<Self, ServoError> {
        cfg.validate()?;
        check_route(&route)?;
        Ok(Self {
            blind: blind_targets(&route, &cfg),
            cfg,
            route,
            index: 0,
            state: ExecutorState::Servoing,
            route_elapsed_s: 0.0,
            edge_elapsed_s: 0.0,
            settled: 0,
            closest_m: f64::INFINITY,
            map_pose: None,
            last_twist: Twist::ZERO,
            progress_anchor_m: f64::INFINITY,
            stalled_s: 0.0,
            progress_d_m: f64::INFINITY,
            target_bearing_rad: 0.0,
            escape: None,
            escapes: 0,
            origin: None,
        })
    }

    /// Replaces the route (after re-localising), from its first target; the route's clock keeps
    /// running, the edge clock restarts. It resumes servoing from any state but
    /// [`ExecutorState::Arrived`] and a route timeout, which stay terminal (the route is then
    /// still replaced); after an edge timeout it resumes (the caller re-localised).
    pub fn replan(&mut self, route: Vec<RouteTarget>) -> Result<(), ServoError> {
        check_route(&route)?;
        self.blind = blind_targets(&route, &self.cfg);
        self.route = route;
        self.index = 0;
        self.edge_elapsed_s = 0.0;
        self.settled = 0;
        self.closest_m = f64::INFINITY;
        self.progress_anchor_m = f64::INFINITY;
        self.stalled_s = 0.0;
        self.escape = None;
        self.escapes = 0;
        // A new route resumes a run that is not over: one that stopped on an edge timeout (the
        // caller re-localised and re-planned) as well as one still going; an arrival or a
        // route timeout stays final.
        if !matches!(
            self.state,
            ExecutorState::Arrived | ExecutorState::Stopped(StopReason::RouteTimeout { .. })
        ) {
            self.state = ExecutorState::Servoing;
        }
        Ok(())
    }

    /// Whether target `index` is a blind relay: a relay with fewer than [`MIN_MATCHES`]
    /// usable keypoints (the law cannot servo to it; [`Snapshot::empty`] for none) whose map
    /// position is known, under range-aided execution with dead reckoning. It is headed for
    /// and passed on the dead-reckoned pose while that is no older than
    /// [`RangeAid::dead_reckoning_m`] (the 3 m of [`DEAD_RECKONING_DECIDES_M`] apply to
    /// targets with keypoints of their own), and the fixes that keep the pose come from the
    /// nearest targets with keypoints behind and ahead. The paper's navigator has no such
    /// node: it servos only to nodes it can see (`false` for an index out of range).
    pub fn is_blind(&self, index: usize) -> bool {
        self.blind.get(index).copied().unwrap_or(false)
    }

    /// The state.
    pub fn state(&self) -> ExecutorState {
        self.state
    }

    /// The index of the current target in the route.
    pub fn target_index(&self) -> usize {
        self.index
    }

    /// The dead-reckoned pose of range-aided execution in the snapshots' (map) frame, when
    /// there is one: `(xy_m, yaw_rad, m driven since the last fix)`. For diagnostics and
    /// display; the executor steers by it (module docs).
    pub fn pose_estimate(&self) -> Option<([f64; 2], f64, f64)> {
        self.map_pose.map(|p| (p.xy_m, p.yaw_rad, p.since_fix_m))
    }

    /// Time since the executor started (s).
    pub fn elapsed_s(&self) -> f64 {
        self.route_elapsed_s
    }

    /// Whether execution has ended (arrived or stopped).
    pub fn is_done(&self) -> bool {
        matches!(
            self.state,
            ExecutorState::Arrived | ExecutorState::Stopped(_)
        )
    }

    /// One control step; the motion since the previous step is taken to be its command
    /// (see [`RouteExecutor::step_with_motion`] for measured motion).
    ///
    /// # Arguments
    /// `obs` — the current view; `dt_s` — the time since the previous step (a negative or
    /// non-finite value counts as 0).
    ///
    /// # Returns
    /// The command, the events and the new state. Terminal states command zero.
    ///
    /// # Complexity
    /// One or two [`servo_step`]s and a few [`range_fix`]es.
    pub fn step(&mut self, obs: &Observation, dt_s: f64) -> ExecutorStep {
        self.step_with_motion(obs, dt_s, None)
    }

    /// One control step, given the robot's measured motion since the previous step (odometry;
    /// it carries the dead-reckoned pose of range-aided execution).
    ///
    /// # Arguments
    /// `obs` — the current view; `dt_s` — the time since the previous step (a negative or
    /// non-finite value counts as 0); `motion` — `[dx, dy, dyaw]`: the translation (m) in the
    /// base frame at the mid-motion heading and the heading change (rad) since the previous
    /// step; `None` integrates the previous command over `dt_s`.
    ///
    /// # Returns
    /// As [`RouteExecutor::step`].
    ///
    /// # Complexity
    /// As [`RouteExecutor::step`].
    pub fn step_with_motion(
        &mut self,
        obs: &Observation,
        dt_s: f64,
        motion: Option<[f64; 3]>,
    ) -> ExecutorStep {
        let dt = if dt_s.is_finite() { dt_s.max(0.0) } else { 0.0 };
        let mut events = Vec::new();
        if self.is_done() {
            return self.result(Twist::ZERO, events, None);
        }
        let moved = motion
            .filter(|m| m.iter().all(|v| v.is_finite()))
            .unwrap_or([
                self.last_twist.linear_x_m_s * dt,
                self.last_twist.linear_y_m_s * dt,
                self.last_twist.angular_z_rad_s * dt,
            ]);
        if let Some(p) = self.map_pose.as_mut() {
            p.advance(moved);
        }
        self.route_elapsed_s += dt;
        self.edge_elapsed_s += dt;
        let timeout = if self.route_elapsed_s > self.cfg.route_timeout_s {
            Some(StopReason::RouteTimeout {
                elapsed_s: self.route_elapsed_s,
            })
        } else if self.edge_elapsed_s > self.cfg.edge_timeout_s
            && self.state != ExecutorState::AwaitingReplan
        {
            Some(StopReason::EdgeTimeout {
                target_index: self.index,
                elapsed_s: self.edge_elapsed_s,
            })
        } else {
            None
        };
        if let Some(reason) = timeout {
            self.state = ExecutorState::Stopped(reason);
            events.push(ExecutorEvent::Stopped(reason));
            return self.result(Twist::ZERO, events, None);
        }
        if self.state == ExecutorState::AwaitingReplan {
            return self.result(Twist::ZERO, events, None);
        }
        if self.escape.is_some() {
            let twist = self.escape_step(moved, dt);
            return self.result(twist, events, None);
        }
        let outcome = servo_step(obs, &self.route[self.index].snapshot, &self.cfg.servo);
        let (twist, err) = self.act(outcome, obs, dt, &mut events, true);
        let stalled = self.stalled_s > self.cfg.stall_timeout_s
            && self.progress_d_m >= STALL_FREE_RADIUS_M
            && !self.is_done();
        if stalled && self.escapes < self.cfg.stall_escapes {
            // Left first, then right and twice as far.
            let left = self.escapes.is_multiple_of(2);
            self.escapes += 1;
            let square = if left {
                std::f64::consts::FRAC_PI_2
            } else {
                -std::f64::consts::FRAC_PI_2
            };
            self.escape = Some(Escape {
                phase: EscapePhase::Back,
                remaining: ESCAPE_BACK_M,
                phase_s: 0.0,
                turn_rad: wrap_angle(self.target_bearing_rad + square),
                side_m: ESCAPE_SIDE_M * f64::from(self.escapes),
            });
            self.stalled_s = 0.0;
            self.progress_anchor_m = f64::INFINITY;
            let twist = self.escape_step([0.0; 3], 0.0);
            return self.result(twist, events, err);
        }
        if stalled {
            let reason = StopReason::EdgeTimeout {
                target_index: self.index,
                elapsed_s: self.edge_elapsed_s,
            };
            self.state = ExecutorState::Stopped(reason);
            events.push(ExecutorEvent::Stopped(reason));
            return self.result(Twist::ZERO, events, None);
        }
        self.result(twist, events, err)
    }

    /// One step of the escape under way, after the robot moved by `moved` (see
    /// [`RouteExecutor::step_with_motion`]).
    fn escape_step(&mut self, moved: [f64; 3], dt: f64) -> Twist {
        let Some(mut e) = self.escape else {
            return Twist::ZERO;
        };
        e.phase_s += dt;
        match e.phase {
            EscapePhase::Back | EscapePhase::Side => e.remaining -= moved[0].hypot(moved[1]),
            EscapePhase::Turn => e.remaining -= moved[2],
        }
        let done = match e.phase {
            EscapePhase::Back | EscapePhase::Side => e.remaining <= 0.0,
            // Turned far enough once the rest is within one step or has changed sign.
            EscapePhase::Turn => {
                e.remaining.abs() <= ESCAPE_TURN_RAD_S * dt.max(0.05)
                    || e.remaining.signum() != e.turn_rad.signum()
            }
        } || e.phase_s > ESCAPE_PHASE_S;
        if done {
            e.phase_s = 0.0;
            match e.phase {
                EscapePhase::Back => {
                    e.phase = EscapePhase::Turn;
                    e.remaining = e.turn_rad;
                }
                EscapePhase::Turn => {
                    e.phase = EscapePhase::Side;
                    e.remaining = e.side_m;
                }
                EscapePhase::Side => {
                    self.escape = None;
                    return Twist::ZERO;
                }
            }
        }
        self.escape = Some(e);
        match e.phase {
            EscapePhase::Back => Twist {
                linear_x_m_s: -ESCAPE_SPEED_M_S,
                ..Twist::ZERO
            },
            EscapePhase::Turn => Twist {
                angular_z_rad_s: ESCAPE_TURN_RAD_S * e.remaining.signum(),
                ..Twist::ZERO
            },
            EscapePhase::Side => Twist {
                linear_x_m_s: ESCAPE_SPEED_M_S,
                ..Twist::ZERO
            },
        }
    }

    /// Counts time without progress toward the current target at measured distance `d` (m).
    fn track_progress(&mut self, d: f64, dt: f64) {
        if !d.is_finite() {
            self.stalled_s = 0.0;
            return;
        }
        self.progress_d_m = d;
        if d < self.progress_anchor_m - STALL_PROGRESS_M || !self.progress_anchor_m.is_finite() {
            self.progress_anchor_m = d;
            self.stalled_s = 0.0;
        } else {
            self.stalled_s += dt;
        }
    }

    /// Re-anchors the dead-reckoned pose on a fix of the current target, else on one of the
    /// targets just passed (still in sight while the next one is not).
    fn update_map_pose(&mut self, obs: &Observation, current: Option<&RangeFix>, aid: &RangeAid) {
        if aid.dead_reckoning_m <= 0.0 {
            return;
        }
        if let (Some(f), Some(p)) = (current, self.route[self.index].position_xy_m) {
            self.absorb(MapPose::from_fix(f, p));
            return;
        }
        if current.is_some() {
            return;
        }
        // A blind target has no fix of its own: the next target with keypoints ahead (the
        // robot drives toward it) is tried first.
        let ahead = self
            .is_blind(self.index)
            .then(|| (self.index + 1..self.route.len()).find(|&i| !self.blind[i]))
            .flatten();
        let behind = (0..self.index).rev().filter(|&i| !self.blind[i]).take(2);
        let anchors = ahead
            .into_iter()
            .chain(behind)
            .map(|i| &self.route[i])
            .chain(self.origin.as_ref());
        let mut measured = None;
        for t in anchors {
            let Some(p) = t.position_xy_m else { continue };
            if let Some(f) = range_fix(obs, &t.snapshot, &self.cfg.servo.matching, aid) {
                measured = Some(MapPose::from_fix(&f, p));
                break;
            }
        }
        if let Some(m) = measured {
            self.absorb(m);
        }
    }

    /// Blends a pose measured by a fix into the estimate (a complementary filter: one frame's
    /// fix scatters by several centimetres, odometry over a step by far less); a measurement
    /// far from the estimate replaces it.
    fn absorb(&mut self, measured: MapPose) {
        let Some(p) = self.map_pose.as_mut() else {
            self.map_pose = Some(measured);
            return;
        };
        let (dx, dy) = (measured.xy_m[0] - p.xy_m[0], measured.xy_m[1] - p.xy_m[1]);
        let dyaw = wrap_angle(measured.yaw_rad - p.yaw_rad);
        if dx.hypot(dy) > POSE_RESET_M || dyaw.abs() > POSE_RESET_RAD {
            *p = measured;
            return;
        }
        p.xy_m[0] += POSE_BLEND * dx;
        p.xy_m[1] += POSE_BLEND * dy;
        p.yaw_rad = wrap_angle(p.yaw_rad + POSE_BLEND * dyaw);
        p.since_fix_m = 0.0;
    }

    /// Places the robot in the snapshots' (map) frame from outside the executor — the verified
    /// localiser's placement at a (re-)localisation: `xy_m` (m) and the base's heading `yaw_rad`
    /// (rad) — when range-aided execution has no estimate to dead-reckon on (none yet, or
    /// older than [`RangeAid::dead_reckoning_m`]). A view with too few ranged matches to fix
    /// any route node gives none otherwise, and the robot could only turn in place until it
    /// asked to re-localise again. It counts as a fix just taken; the next fix of a route node
    /// is blended in or replaces it as any fix does. Ignored without dead reckoning (no range
    /// aid, or `dead_reckoning_m` = 0: fixes never keep a pose there either), with a fresh
    /// estimate, and for a non-finite pose.
    pub fn seed_pose(&mut self, xy_m: [f64; 2], yaw_rad: f64) {
        let Some(aid) = self.cfg.range_aid.filter(|_| self.cfg.dead_reckons()) else {
            return;
        };
        if !(xy_m.iter().all(|v| v.is_finite()) && yaw_rad.is_finite()) {
            return;
        }
        if self
            .map_pose
            .is_some_and(|p| p.since_fix_m <= aid.dead_reckoning_m)
        {
            return;
        }
        self.map_pose = Some(MapPose {
            xy_m,
            yaw_rad: wrap_angle(yaw_rad),
            since_fix_m: 0.0,
        });
    }

    /// Corrects the dead-reckoned pose by a measurement from outside the executor taken at
    /// this step's pose — the wall scan aligned to the map around the estimate (the
    /// navigator's structure tracking, beyond the paper): `xy_m` (m, map frame) and the
    /// base's heading `yaw_rad` (rad) are blended in with weight `weight` ∈ (0, 1], and the
    /// estimate counts as freshly fixed. Ignored without a current estimate (one no older than
    /// [`RangeAid::dead_reckoning_m`]: a correction searched around a stale estimate could
    /// lock onto the wrong room), without dead reckoning, for a non-finite pose or a weight
    /// outside (0, 1]. Returns whether the correction was taken.
    pub fn correct_pose(&mut self, xy_m: [f64; 2], yaw_rad: f64, weight: f64) -> bool {
        let Some(aid) = self.cfg.range_aid.filter(|_| self.cfg.dead_reckons()) else {
            return false;
        };
        let usable = xy_m.iter().all(|v| v.is_finite())
            && yaw_rad.is_finite()
            && weight > 0.0
            && weight <= 1.0;
        if !usable {
            return false;
        }
        let Some(p) = self
            .map_pose
            .as_mut()
            .filter(|p| p.since_fix_m <= aid.dead_reckoning_m)
        else {
            return false;
        };
        p.xy_m[0] += weight * (xy_m[0] - p.xy_m[0]);
        p.xy_m[1] += weight * (xy_m[1] - p.xy_m[1]);
        p.yaw_rad = wrap_angle(p.yaw_rad + weight * wrap_angle(yaw_rad - p.yaw_rad));
        p.since_fix_m = 0.0;
        true
    }

    /// The node the route starts from (the robot stands at or near it): its fixes anchor the
    /// dead-reckoned pose until the first target is in sight. `None` (the default) for none.
    pub fn set_origin(&mut self, origin: Option<RouteTarget>) {
        self.origin = origin;
    }

    /// `fix` of the current target, or the target through the estimated pose while that is
    /// fresh ([`POSE_FRESH_M`]).
    fn smoothed(&self, fix: RangeFix) -> RangeFix {
        let Some(pose) = self.map_pose.filter(|p| p.since_fix_m <= POSE_FRESH_M) else {
            return fix;
        };
        let Some(target) = self.route[self.index].position_xy_m else {
            return fix;
        };
        let node_base_xy_m = pose.base_of(target);
        let (dx, dy) = (
            node_base_xy_m[0] - fix.node_base_xy_m[0],
            node_base_xy_m[1] - fix.node_base_xy_m[1],
        );
        // An estimate this far from the frame's own fix rests on something else (a fix on
        // another node with a poor rotation, a wrong correspondence): the fix decides.
        if dx.hypot(dy) > SMOOTH_AGREE_M {
            return fix;
        }
        RangeFix {
            node_base_xy_m,
            distance_m: node_base_xy_m[0].hypot(node_base_xy_m[1]),
            rotation_rad: -pose.yaw_rad,
            ..fix
        }
    }

    /// The current target where the dead-reckoned pose puts it, as a fix (none beyond the
    /// dead-reckoning distance).
    fn dead_reckoned(&self, aid: &RangeAid) -> Option<RangeFix> {
        let pose = self.map_pose?;
        let target = self.route[self.index].position_xy_m?;
        if pose.since_fix_m > aid.dead_reckoning_m {
            return None;
        }
        let node_base_xy_m = pose.base_of(target);
        Some(RangeFix {
            node_base_xy_m,
            distance_m: node_base_xy_m[0].hypot(node_base_xy_m[1]),
            rotation_rad: -pose.yaw_rad,
            residual_m: 0.0,
            matches: 0,
        })
    }

    fn result(
        &mut self,
        twist: Twist,
        events: Vec<ExecutorEvent>,
        error_rms_rad: Option<f64>,
    ) -> ExecutorStep {
        self.last_twist = twist;
        ExecutorStep {
            twist,
            events,
            state: self.state,
            target_index: self.index,
            error_rms_rad,
        }
    }

    /// Reacts to the law's outcome toward the current target.
    fn act(
        &mut self,
        outcome: ServoOutcome,
        obs: &Observation,
        dt: f64,
        events: &mut Vec<ExecutorEvent>,
        may_switch: bool,
    ) -> (Twist, Option<f64>) {
        let target = &self.route[self.index];
        let aid = self.cfg.range_aid;
        let fix = aid.and_then(|a| range_fix(obs, &target.snapshot, &self.cfg.servo.matching, &a));
        let step = outcome.step().copied();
        if let Some(a) = aid {
            self.update_map_pose(obs, fix.as_ref(), &a);
        }
        // With a pose estimate the frame's fix has just been blended into, the node's place
        // through the estimate is the steadier measure (for steering, passing and arrival): a
        // single frame's fix scatters, and the smallest of scattered distances is biased low.
        let fix = fix.map(|f| self.smoothed(f));
        // No fix of the target (too few ranged matches, or none at all): the dead-reckoned
        // estimate, while fresh, is the measure instead ([`DEAD_RECKONING_DECIDES_M`]; for a
        // blind relay, while it lasts); the bearing-only rules are left for a robot with no
        // estimate at all. A target the estimate puts within reach (a relay's pass radius, the
        // goal's arrival radius) is reached on it however old it is: the robot is there as
        // far as it can tell, and waiting there for the node's own fix timed the edge out (a
        // node mapped with three keypoints of which the robot, standing on it, ranges two).
        // The dead-reckoned target is computed only without a fix: both its uses below are.
        let reckoned = fix
            .is_none()
            .then(|| aid.and_then(|a| Some((self.dead_reckoned(&a)?, a))))
            .flatten();
        let decides_m = match aid {
            Some(a) if self.is_blind(self.index) => a.dead_reckoning_m,
            _ => DEAD_RECKONING_DECIDES_M,
        };
        let relay = self.route[self.index].kind == TargetKind::Relay;
        let fix = fix.or_else(|| {
            let (f, a) = reckoned?;
            let fresh = self.map_pose.is_some_and(|p| p.since_fix_m <= decides_m);
            let reach_m = if relay {
                a.relay_pass_radius_m
            } else {
                a.arrival_radius_m
            };
            (fresh || f.distance_m < reach_m).then_some(f)
        });
        if step.is_none() && fix.is_none() {
            // Out of sight: head for where the dead-reckoned pose puts the node (never
            // reached that way: arrival waits for the node's own keypoints).
            let Some((f, a)) = reckoned else {
                return (self.lost(dt, events), None);
            };
            if matches!(self.state, ExecutorState::Reacquiring { .. }) {
                events.push(ExecutorEvent::Reacquired {
                    target_index: self.index,
                });
            }
            self.state = ExecutorState::Servoing;
            self.settled = 0;
            self.track_progress(f.distance_m, dt);
            self.target_bearing_rad = f.node_base_xy_m[1].atan2(f.node_base_xy_m[0]);
            return (self.head_for(&f, &a, false), None);
        }
        let target = &self.route[self.index];
        if matches!(self.state, ExecutorState::Reacquiring { .. }) {
            events.push(ExecutorEvent::Reacquired {
                target_index: self.index,
            });
        }
        self.state = ExecutorState::Servoing;
        let law_converged = matches!(outcome, ServoOutcome::Converged(_));
        // With a fix, the fixed distance decides (the law's ε can be met far from the node);
        // the law's convergence still counts within the relay radius.
        let converged = match (fix, aid) {
            // Also as close as it gets: within the pass radius and no nearer for a while (a
            // node in an obstacle's clearance margin cannot be stood on).
            (Some(f), Some(a)) => {
                f.distance_m < a.arrival_radius_m
                    || (law_converged && f.distance_m < a.relay_radius_m)
                    || (f.distance_m < a.relay_pass_radius_m && self.stalled_s > NEAR_STALL_S)
            }
            _ => law_converged,
        };
        self.settled = if converged { self.settled + 1 } else { 0 };
        let settled = self.settled >= self.cfg.settle_steps;
        let kind = target.kind;
        let err = step.map(|s| s.error_rms_rad);
        let command = |this: &Self| -> Twist {
            match (fix, aid, step) {
                (Some(f), Some(a), s) if s.is_none() || f.distance_m > a.law_radius_m => {
                    // A relay passed through is not slowed down for.
                    let through =
                        kind == TargetKind::Relay && this.cfg.relay_mode == RelayMode::PassThrough;
                    this.head_for(&f, &a, through)
                }
                (_, _, Some(s)) => match this.cfg.drive {
                    Drive::Holonomic => s.holonomic,
                    Drive::Unicycle => s.unicycle,
                },
                _ => Twist::ZERO,
            }
        };
        let closest = self.closest_m;
        if let Some(f) = fix {
            self.closest_m = self.closest_m.min(f.distance_m);
            self.track_progress(f.distance_m, dt);
            self.target_bearing_rad = f.node_base_xy_m[1].atan2(f.node_base_xy_m[0]);
        }
        let relay_reached = match (fix, aid) {
            // Within the radius, or past the node: it came within the pass radius and the
            // distance grows again (a robot at speed passes beside a node rather than on it).
            (Some(f), Some(a)) => {
                let d = f.distance_m;
                converged
                    || d < a.relay_radius_m
                    || (closest < a.relay_pass_radius_m && d > closest + a.relay_pass_margin_m)
                    || (d < a.relay_pass_radius_m && self.node_behind(&f))
            }
            _ => converged || step.is_some_and(|s| s.error_rms_rad < self.cfg.relay_epsilon_rad),
        };
        match (kind, self.cfg.relay_mode) {
            (TargetKind::Final, _) if settled => {
                self.state = ExecutorState::Arrived;
                events.push(ExecutorEvent::Arrived);
                (Twist::ZERO, err)
            }
            (TargetKind::Relay, RelayMode::StopAtEveryNode) if settled => {
                // The paper's behaviour: stop here, go on from the next step.
                self.advance(events);
                (Twist::ZERO, err)
            }
            // Converged but not yet confirmed: hold still.
            (TargetKind::Final, _) | (TargetKind::Relay, RelayMode::StopAtEveryNode)
                if converged =>
            {
                (Twist::ZERO, err)
            }
            (TargetKind::Final, _) | (TargetKind::Relay, RelayMode::StopAtEveryNode) => {
                (command(self), err)
            }
            (TargetKind::Relay, RelayMode::PassThrough) if may_switch && relay_reached => {
                // Switch and steer toward the next node with the same view: no stop.
                self.advance(events);
                let next = servo_step(obs, &self.route[self.index].snapshot, &self.cfg.servo);
                self.act(next, obs, 0.0, events, false)
            }
            (TargetKind::Relay, RelayMode::PassThrough) => (command(self), err),
        }
    }

    /// Whether the fixed node lies behind the direction the last command drove in (the robot
    /// is abreast of it or past it): a relay within the pass radius is then passed at its
    /// closest instead of once the distance has grown by the pass margin (which the transition
    /// ends farther from the node).
    fn node_behind(&self, fix: &RangeFix) -> bool {
        let (vx, vy) = (self.last_twist.linear_x_m_s, self.last_twist.linear_y_m_s);
        vx.hypot(vy) > DRIVING_MIN_M_S
            && vx * fix.node_base_xy_m[0] + vy * fix.node_base_xy_m[1] <= 0.0
    }

    /// Range-aided command: straight for the fixed node, slowing within `1 / gain` metres
    /// unless `full_speed`.
    fn head_for(&self, fix: &RangeFix, aid: &RangeAid, full_speed: bool) -> Twist {
        let [x, y] = fix.node_base_xy_m;
        let d = fix.distance_m;
        if d <= 0.0 || !d.is_finite() {
            return Twist::ZERO;
        }
        let servo = &self.cfg.servo;
        let speed = if full_speed {
            servo.max_speed_m_s
        } else {
            (aid.gain_per_s * d).min(servo.max_speed_m_s)
        };
        match self.cfg.drive {
            Drive::Holonomic => Twist {
                linear_x_m_s: speed * x / d,
                linear_y_m_s: speed * y / d,
                angular_z_rad_s: 0.0,
            },
            Drive::Unicycle => {
                let angle = y.atan2(x);
                Twist {
                    linear_x_m_s: speed * angle.cos().max(0.0),
                    linear_y_m_s: 0.0,
                    angular_z_rad_s: (servo.turn_gain_per_s * angle)
                        .clamp(-servo.max_turn_rate_rad_s, servo.max_turn_rate_rad_s),
                }
            }
        }
    }

    fn advance(&mut self, events: &mut Vec<ExecutorEvent>) {
        events.push(ExecutorEvent::ReachedRelay {
            target_index: self.index,
        });
        self.index += 1;
        self.edge_elapsed_s = 0.0;
        self.settled = 0;
        self.closest_m = f64::INFINITY;
        self.progress_anchor_m = f64::INFINITY;
        self.stalled_s = 0.0;
        self.escape = None;
        self.escapes = 0;
    }

    /// Too few matches: rotate, or give up and ask for re-localisation.
    fn lost(&mut self, dt: f64, events: &mut Vec<ExecutorEvent>) -> Twist {
        let lost_s = match self.state {
            ExecutorState::Reacquiring { lost_s } => lost_s + dt,
            _ => {
                events.push(ExecutorEvent::LostMatches {
                    target_index: self.index,
                });
                dt
            }
        };
        if lost_s >= self.cfg.reacquire_timeout_s {
            self.state = ExecutorState::AwaitingReplan;
            events.push(ExecutorEvent::NeedRelocalise {
                target_index: self.index,
            });
            Twist::ZERO
        } else {
            self.state = ExecutorState::Reacquiring { lost_s };
            Twist {
                angular_z_rad_s: self.cfg.reacquire_turn_rate_rad_s,
                ..Twist::ZERO
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::MatchConfig;
    use opg_core::geometry::wrap_angle;
    use opg_core::observation::Keypoint;
    use std::f64::consts::TAU;

    const LABELS: [&str; 4] = ["sofa", "lamp", "bed", "desk"];
    const KEYS: [[f64; 2]; 4] = [[2.5, 0.6], [-1.2, 2.2], [-0.8, -2.4], [1.5, -2.0]];

    fn feature(i: usize) -> Vec<f32> {
        let mut f = vec![0.0; 4];
        f[i] = 1.0;
        f
    }

    fn view(pos: [f64; 2], n: usize) -> Vec<Keypoint> {
        (0..n)
            .map(|i| Keypoint {
                bearing_rad: wrap_angle((KEYS[i][1] - pos[1]).atan2(KEYS[i][0] - pos[0])),
                range_m: None,
                label: LABELS[i].into(),
                feature: feature(i),
                confidence: 1.0,
                object: None,
            })
            .collect()
    }

    fn target(node: [f64; 2], kind: TargetKind) -> RouteTarget {
        RouteTarget {
            snapshot: Snapshot::new(view(node, 4), &MatchConfig::default()).unwrap(),
            kind,
            position_xy_m: Some(node),
        }
    }

    fn obs(pos: [f64; 2], n: usize) -> Observation {
        Observation {
            fov_rad: TAU,
            keypoints: view(pos, n),
        }
    }

    const A: [f64; 2] = [0.0, 0.0];
    const B: [f64; 2] = [0.6, 0.0];

    fn two_leg(mode: RelayMode) -> RouteExecutor {
        let cfg = ExecutorConfig {
            relay_mode: mode,
            drive: Drive::Holonomic,
            ..ExecutorConfig::default()
        };
        RouteExecutor::new(
            vec![target(A, TargetKind::Relay), target(B, TargetKind::Final)],
            cfg,
        )
        .unwrap()
    }

    #[test]
    fn servoing_then_pass_through_relay_then_arrival() {
        let mut ex = two_leg(RelayMode::PassThrough);
        // Far from the relay: servo toward it.
        let s = ex.step(&obs([-0.8, 0.5], 4), 0.1);
        assert_eq!((s.state, s.target_index), (ExecutorState::Servoing, 0));
        assert!(s.events.is_empty());
        assert_ne!(s.twist, Twist::ZERO);
        // Near the relay (error below the relay ε but above the law's ε): switch, and the
        // command of the same step already heads for B (+x) — no stop.
        let near = [-0.2, 0.12];
        let cfg = ExecutorConfig::default();
        let e = crate::servo_step(
            &obs(near, 4),
            &target(A, TargetKind::Final).snapshot,
            &cfg.servo,
        )
        .error_rms_rad()
        .unwrap();
        assert!(
            cfg.servo.epsilon_rad < e && e < cfg.relay_epsilon_rad,
            "{e}"
        );
        let s = ex.step(&obs(near, 4), 0.1);
        assert_eq!(
            s.events,
            vec![ExecutorEvent::ReachedRelay { target_index: 0 }]
        );
        assert_eq!(s.target_index, 1);
        assert!(s.twist.linear_x_m_s > 0.1, "{:?}", s.twist);
        // At B: converged; held still until confirmed, then arrived (terminal).
        for _ in 1..ExecutorConfig::default().settle_steps {
            let s = ex.step(&obs(B, 4), 0.1);
            assert_eq!((s.state, s.twist), (ExecutorState::Servoing, Twist::ZERO));
            assert!(s.events.is_empty());
        }
        let s = ex.step(&obs(B, 4), 0.1);
        assert_eq!(s.events, vec![ExecutorEvent::Arrived]);
        assert_eq!((s.state, s.twist), (ExecutorState::Arrived, Twist::ZERO));
        let s = ex.step(&obs([-3.0, 0.0], 4), 0.1);
        assert_eq!((s.state, s.twist), (ExecutorState::Arrived, Twist::ZERO));
        assert!(s.events.is_empty());
    }

    #[test]
    fn stop_at_every_node_needs_convergence_and_stops() {
        let mut ex = two_leg(RelayMode::StopAtEveryNode);
        // Within the relay ε but not the law's: keep servoing to the relay.
        let near = [-0.2, 0.12];
        let s = ex.step(&obs(near, 4), 0.1);
        assert!(s.error_rms_rad.unwrap() > ExecutorConfig::default().servo.epsilon_rad);
        assert_eq!((s.target_index, s.events.len()), (0, 0));
        // Converged at the relay (confirmed): stop, then go on to B.
        for _ in 1..ExecutorConfig::default().settle_steps {
            assert_eq!(ex.step(&obs(A, 4), 0.1).target_index, 0);
        }
        let s = ex.step(&obs(A, 4), 0.1);
        assert_eq!(
            s.events,
            vec![ExecutorEvent::ReachedRelay { target_index: 0 }]
        );
        assert_eq!((s.twist, s.target_index), (Twist::ZERO, 1));
        let s = ex.step(&obs(A, 4), 0.1);
        assert!(s.twist.linear_x_m_s > 0.1);
    }

    #[test]
    fn lost_matches_rotate_then_reacquire_or_ask_to_relocalise() {
        let mut ex = two_leg(RelayMode::PassThrough);
        let cfg = ExecutorConfig::default();
        // Two keypoints only: rotate in place.
        let s = ex.step(&obs([-0.5, 0.0], 2), 0.1);
        assert_eq!(
            s.events,
            vec![ExecutorEvent::LostMatches { target_index: 0 }]
        );
        assert!(matches!(s.state, ExecutorState::Reacquiring { lost_s } if lost_s == 0.1));
        assert_eq!(
            s.twist,
            Twist {
                angular_z_rad_s: cfg.reacquire_turn_rate_rad_s,
                ..Twist::ZERO
            }
        );
        // Seen again: back to servoing.
        let s = ex.step(&obs([-0.5, 0.0], 4), 0.1);
        assert_eq!(
            s.events,
            vec![ExecutorEvent::Reacquired { target_index: 0 }]
        );
        assert_eq!(s.state, ExecutorState::Servoing);
        // Lost for longer than the re-acquisition time: ask to re-localise, then wait.
        let mut t = 0.0;
        let mut asked = false;
        while t < cfg.reacquire_timeout_s + 0.5 {
            let s = ex.step(&obs([-0.5, 0.0], 1), 0.1);
            t += 0.1;
            if s.events
                .contains(&ExecutorEvent::NeedRelocalise { target_index: 0 })
            {
                asked = true;
                assert_eq!(
                    (s.state, s.twist),
                    (ExecutorState::AwaitingReplan, Twist::ZERO)
                );
                assert!(t >= cfg.reacquire_timeout_s - 1e-9, "asked after {t} s");
                break;
            }
        }
        assert!(asked);
        // Waiting: zero commands even with a perfect view.
        let s = ex.step(&obs(A, 4), 0.1);
        assert_eq!(
            (s.state, s.twist),
            (ExecutorState::AwaitingReplan, Twist::ZERO)
        );
        // A new route resumes servoing.
        ex.replan(vec![target(B, TargetKind::Final)]).unwrap();
        assert_eq!(
            (ex.state(), ex.target_index()),
            (ExecutorState::Servoing, 0)
        );
        let s = ex.step(&obs(A, 4), 0.1);
        assert!(s.twist.linear_x_m_s > 0.0);
    }

    #[test]
    fn one_converged_frame_does_not_arrive() {
        let mut ex = RouteExecutor::new(
            vec![target(B, TargetKind::Final)],
            ExecutorConfig::default(),
        )
        .unwrap();
        let settle = ExecutorConfig::default().settle_steps;
        assert!(settle >= 2);
        // Converged, then off again: the confirmation count restarts.
        for _ in 1..settle {
            ex.step(&obs(B, 4), 0.1);
        }
        ex.step(&obs([-0.5, 0.4], 4), 0.1);
        for _ in 1..settle {
            assert_eq!(ex.step(&obs(B, 4), 0.1).state, ExecutorState::Servoing);
        }
        assert_eq!(ex.step(&obs(B, 4), 0.1).state, ExecutorState::Arrived);
    }

    #[test]
    fn timeouts_end_with_a_reason() {
        let cfg = ExecutorConfig {
            edge_timeout_s: 1.0,
            ..ExecutorConfig::default()
        };
        let mut ex = RouteExecutor::new(vec![target(B, TargetKind::Final)], cfg).unwrap();
        let far = obs([-1.0, 0.5], 4);
        for _ in 0..10 {
            assert!(ex.step(&far, 0.1).events.is_empty());
        }
        let s = ex.step(&far, 0.1);
        let ExecutorState::Stopped(StopReason::EdgeTimeout {
            target_index: 0,
            elapsed_s,
        }) = s.state
        else {
            panic!("{s:?}")
        };
        assert!((elapsed_s - 1.1).abs() < 1e-9);
        assert_eq!(s.twist, Twist::ZERO);
        assert!(ex.is_done());
        // After an edge timeout a new route (the caller re-localised) resumes servoing.
        ex.replan(vec![target(B, TargetKind::Final)]).unwrap();
        assert_eq!(ex.state(), ExecutorState::Servoing);
        assert!(!ex.is_done());

        let cfg = ExecutorConfig {
            route_timeout_s: 0.25,
            ..ExecutorConfig::default()
        };
        let mut ex = RouteExecutor::new(vec![target(B, TargetKind::Final)], cfg).unwrap();
        ex.step(&far, 0.2);
        let s = ex.step(&far, 0.2);
        assert!(matches!(
            s.events[..],
            [ExecutorEvent::Stopped(StopReason::RouteTimeout { .. })]
        ));
        // A route timeout is final: re-planning does not resume.
        ex.replan(vec![target(B, TargetKind::Final)]).unwrap();
        assert!(matches!(
            ex.state(),
            ExecutorState::Stopped(StopReason::RouteTimeout { .. })
        ));
    }

    /// Keypoints of `labels` at world `objects` seen from `pos` (heading 0) with ranges.
    fn ranged(pos: [f64; 2], objects: &[[f64; 2]], labels: &[&str]) -> Vec<Keypoint> {
        objects
            .iter()
            .zip(labels)
            .enumerate()
            .map(|(i, (o, l))| Keypoint {
                bearing_rad: wrap_angle((o[1] - pos[1]).atan2(o[0] - pos[0])),
                range_m: Some((o[0] - pos[0]).hypot(o[1] - pos[1])),
                label: (*l).into(),
                feature: feature(i),
                confidence: 1.0,
                object: None,
            })
            .collect()
    }

    /// A target at `node` (world frame = map frame) whose snapshot sees `objects` with ranges.
    fn ranged_target(node: [f64; 2], objects: &[[f64; 2]], kind: TargetKind) -> RouteTarget {
        RouteTarget {
            snapshot: Snapshot::new(ranged(node, objects, &LABELS), &MatchConfig::default())
                .unwrap(),
            kind,
            position_xy_m: Some(node),
        }
    }

    /// The panoramic view of `objects` from `pos` (heading 0), with ranges.
    fn ranged_view(pos: [f64; 2], objects: &[[f64; 2]]) -> Observation {
        Observation {
            fov_rad: TAU,
            keypoints: ranged(pos, objects, &LABELS),
        }
    }

    fn ranged_cfg() -> ExecutorConfig {
        ExecutorConfig {
            drive: Drive::Holonomic,
            range_aid: Some(RangeAid::default()),
            ..ExecutorConfig::default()
        }
    }

    #[test]
    fn dead_reckoning_heads_for_a_target_out_of_sight() {
        // Relay A's objects are around it; final B (4 m along +x, behind a wall) sees other
        // objects the robot cannot see from A.
        let near = [[1.0, 1.0], [-1.0, 1.2], [0.2, -1.5], [-1.3, -0.8]];
        let far = [[5.0, 1.0], [3.0, 1.2], [4.2, -1.5], [5.5, -0.8]];
        let b = [4.0, 0.0];
        let route = |position: bool| {
            vec![
                RouteTarget {
                    snapshot: Snapshot::new(ranged(A, &near, &LABELS), &MatchConfig::default())
                        .unwrap(),
                    kind: TargetKind::Relay,
                    position_xy_m: position.then_some(A),
                },
                RouteTarget {
                    snapshot: Snapshot::new(
                        ranged(b, &far, &["tv", "chair", "table", "plant"]),
                        &MatchConfig::default(),
                    )
                    .unwrap(),
                    kind: TargetKind::Final,
                    position_xy_m: position.then_some(b),
                },
            ]
        };
        let at_a = Observation {
            fov_rad: TAU,
            keypoints: ranged([0.05, 0.0], &near, &LABELS),
        };
        let mut ex = RouteExecutor::new(route(true), ranged_cfg()).unwrap();
        let s = ex.step(&at_a, 0.1);
        assert_eq!(
            s.events,
            vec![ExecutorEvent::ReachedRelay { target_index: 0 }]
        );
        // B unseen: no re-acquisition turn, but a command toward +x.
        assert_eq!(s.state, ExecutorState::Servoing);
        assert!(s.twist.linear_x_m_s > 0.3, "{:?}", s.twist);
        assert!(s.twist.linear_y_m_s.abs() < 0.02, "{:?}", s.twist);
        // Without node positions there is nothing to reckon with: rotate to re-acquire.
        let mut ex = RouteExecutor::new(route(false), ranged_cfg()).unwrap();
        let s = ex.step(&at_a, 0.1);
        assert_eq!(
            s.events,
            vec![
                ExecutorEvent::ReachedRelay { target_index: 0 },
                ExecutorEvent::LostMatches { target_index: 1 }
            ]
        );
        assert_eq!(s.twist.linear_x_m_s, 0.0);
    }

    #[test]
    fn without_a_fix_the_estimate_not_the_bearing_error_passes_a_relay() {
        // Far objects: the bearing error is small well before the relay.
        let objects = [[9.0, 2.0], [-8.0, 3.0], [1.0, -9.0], [-2.0, -8.5]];
        let (o, a, b) = ([-0.8, 0.0], [0.0, 0.0], [3.0, 0.0]);
        let t = |p: [f64; 2], kind| ranged_target(p, &objects, kind);
        // The view without ranges (the realistic condition drops some): no fix.
        let unranged = |p: [f64; 2]| Observation {
            fov_rad: TAU,
            keypoints: ranged(p, &objects, &LABELS)
                .into_iter()
                .map(|k| Keypoint { range_m: None, ..k })
                .collect(),
        };
        let cfg = ranged_cfg();
        let mut ex =
            RouteExecutor::new(vec![t(a, TargetKind::Relay), t(b, TargetKind::Final)], cfg)
                .unwrap();
        ex.set_origin(Some(t(o, TargetKind::Relay)));
        // At the origin, with ranges: a fix, 0.8 m from the relay.
        let s = ex.step_with_motion(&ranged_view(o, &objects), 0.1, Some([0.0; 3]));
        assert_eq!((s.target_index, s.events.len()), (0, 0));
        // 0.4 m short of the relay the bearing error is below the relay ε (the bearing-only
        // rule would pass it here), but the dead-reckoned distance is not.
        let p = [-0.4, 0.0];
        let e = servo_step(&unranged(p), &t(a, TargetKind::Final).snapshot, &cfg.servo)
            .error_rms_rad()
            .unwrap();
        assert!(e < cfg.relay_epsilon_rad, "{e}");
        let s = ex.step_with_motion(&unranged(p), 0.1, Some([0.4, 0.0, 0.0]));
        assert_eq!((s.target_index, s.events.len()), (0, 0), "{s:?}");
        // At the relay by dead reckoning: passed.
        let s = ex.step_with_motion(&unranged(a), 0.1, Some([0.4, 0.0, 0.0]));
        assert_eq!(
            s.events,
            vec![ExecutorEvent::ReachedRelay { target_index: 0 }]
        );
    }

    #[test]
    fn a_relay_abreast_within_the_pass_radius_is_passed_there() {
        let objects = [[1.0, 1.0], [-1.0, 1.2], [0.2, -1.5], [-1.3, -0.8]];
        let t = |p: [f64; 2], kind| ranged_target(p, &objects, kind);
        let cfg = ExecutorConfig {
            drive: Drive::Unicycle,
            ..ranged_cfg()
        };
        let mut ex = RouteExecutor::new(
            vec![t(A, TargetKind::Relay), t([3.0, 0.0], TargetKind::Final)],
            cfg,
        )
        .unwrap();
        let view = |p: [f64; 2]| ranged_view(p, &objects);
        // Heading +x, 0.36 m from the relay and 0.2 m to its side: forward.
        let s = ex.step_with_motion(&view([-0.3, 0.2]), 0.1, Some([0.0; 3]));
        assert!(s.twist.linear_x_m_s > 0.0, "{s:?}");
        assert_eq!(s.target_index, 0);
        // Abreast of it, 0.2 m off (outside the relay radius, nearer than ever): passed here,
        // not once the distance has grown by the pass margin.
        let s = ex.step_with_motion(&view([0.02, 0.2]), 0.1, Some([0.32, 0.0, 0.0]));
        assert_eq!(
            s.events,
            vec![ExecutorEvent::ReachedRelay { target_index: 0 }]
        );
    }

    #[test]
    fn a_blind_relay_is_headed_for_and_passed_on_the_estimate() {
        // O and B see the objects; relay A, 6 m down an object-free corridor, has none.
        let objects = [[-1.0, 1.0], [-1.5, -1.2], [-2.0, 0.8], [-0.5, -1.5]];
        let far = [[13.0, 1.0], [12.5, -1.2], [14.0, 0.8], [13.5, -1.5]];
        let (o, a, b) = ([0.0, 0.0], [6.0, 0.0], [12.0, 0.0]);
        let seen = |p: [f64; 2], objs: &[[f64; 2]], labels: &[&str], kind| RouteTarget {
            snapshot: Snapshot::new(ranged(p, objs, labels), &MatchConfig::default()).unwrap(),
            kind,
            position_xy_m: Some(p),
        };
        let blind = RouteTarget {
            snapshot: Snapshot::empty(),
            kind: TargetKind::Relay,
            position_xy_m: Some(a),
        };
        let far_labels = ["tv", "chair", "table", "plant"];
        let route = vec![blind.clone(), seen(b, &far, &far_labels, TargetKind::Final)];
        let mut ex = RouteExecutor::new(route.clone(), ranged_cfg()).unwrap();
        assert!(ex.is_blind(0) && !ex.is_blind(1) && !ex.is_blind(2));
        ex.set_origin(Some(seen(o, &objects, &LABELS, TargetKind::Relay)));
        let view = |p: [f64; 2]| ranged_view(p, &objects);
        // At the origin: the fix on it places the robot; A is ahead along +x at full speed
        // (a relay passed through is not slowed down for).
        let s = ex.step_with_motion(&view(o), 0.1, Some([0.0; 3]));
        assert_eq!((s.target_index, s.state), (0, ExecutorState::Servoing));
        assert!(s.twist.linear_x_m_s > 0.4, "{s:?}");
        // Drive 5.9 m with nothing in sight (beyond the 3 m of DEAD_RECKONING_DECIDES_M):
        // still headed for, then passed within its radius on the estimate alone.
        let nothing = Observation {
            fov_rad: TAU,
            keypoints: vec![],
        };
        let mut passed = None;
        for k in 0..59 {
            let s = ex.step_with_motion(&nothing, 0.1, Some([0.1, 0.0, 0.0]));
            if s.events == vec![ExecutorEvent::ReachedRelay { target_index: 0 }] {
                passed = Some(k);
                break;
            }
            assert_eq!(s.events, vec![], "step {k}");
            assert!(s.twist.linear_x_m_s > 0.4, "step {k}: {s:?}");
        }
        // Passed within the relay radius (0.15 m) of A: at 5.9 m driven, not before 5.8.
        let k = passed.expect("the blind relay was passed");
        assert!(k >= 57, "passed after {} m", (k + 1) as f64 * 0.1);
        // Under the paper's bearing-only law the same target is not blind: it cannot be
        // servoed to, so the robot turns to re-acquire it.
        let bearing_only = ExecutorConfig {
            range_aid: None,
            ..ranged_cfg()
        };
        let mut ex = RouteExecutor::new(route, bearing_only).unwrap();
        assert!(!ex.is_blind(0));
        let s = ex.step(&view(o), 0.1);
        assert_eq!(
            s.events,
            vec![ExecutorEvent::LostMatches { target_index: 0 }]
        );
        assert_eq!(s.twist.linear_x_m_s, 0.0);
    }

    #[test]
    fn a_target_the_estimate_puts_within_reach_is_reached_however_old_the_estimate() {
        // The relay's objects are ranged from the origin; at the relay, 8 m on, only two of
        // its four keypoints are matched (too few to fix it or to servo to it).
        let objects = [[7.0, 1.0], [9.0, 1.2], [8.2, -1.5], [6.7, -0.8]];
        let (o, a, b) = ([0.0, 0.0], [8.0, 0.0], [8.0, 3.0]);
        let t = |p: [f64; 2], kind| ranged_target(p, &objects, kind);
        let mut ex = RouteExecutor::new(
            vec![t(a, TargetKind::Relay), t(b, TargetKind::Final)],
            ranged_cfg(),
        )
        .unwrap();
        ex.set_origin(Some(t(o, TargetKind::Relay)));
        let full = |p: [f64; 2]| ranged_view(p, &objects);
        let two = |p: [f64; 2]| Observation {
            fov_rad: TAU,
            keypoints: ranged(p, &objects, &LABELS).into_iter().take(2).collect(),
        };
        let s = ex.step_with_motion(&full(o), 0.1, Some([0.0; 3]));
        assert_eq!(s.target_index, 0);
        // 7.9 m with two keypoints in view: no fix, so the estimate is 7.9 m old at the end.
        let mut passed = false;
        for k in 0..79 {
            let p = [0.1 * (k + 1) as f64, 0.0];
            let s = ex.step_with_motion(&two(p), 0.1, Some([0.1, 0.0, 0.0]));
            if s.events
                .contains(&ExecutorEvent::ReachedRelay { target_index: 0 })
            {
                passed = true;
                // Not before the estimate put it within the pass radius (0.25 m).
                assert!(p[0] > 7.75, "passed at {p:?}");
                break;
            }
        }
        assert!(passed, "the relay was not passed: {:?}", ex.state());
    }

    #[test]
    fn a_seeded_pose_heads_for_an_unseen_target_and_a_fresh_estimate_is_kept() {
        // The goal's objects are out of sight (behind a wall): with no estimate the robot can
        // only turn; seeded at (0, 0) heading +y, it heads for the goal 3 m along +x, which is
        // to its right.
        let far = [[5.0, 1.0], [3.0, 1.2], [4.2, -1.5], [5.5, -0.8]];
        let goal = ranged_target([3.0, 0.0], &far, TargetKind::Final);
        let nothing = Observation {
            fov_rad: TAU,
            keypoints: vec![],
        };
        let mut ex = RouteExecutor::new(vec![goal.clone()], ranged_cfg()).unwrap();
        let s = ex.step_with_motion(&nothing, 0.1, Some([0.0; 3]));
        assert_eq!(
            s.events,
            vec![ExecutorEvent::LostMatches { target_index: 0 }]
        );
        let mut ex = RouteExecutor::new(vec![goal.clone()], ranged_cfg()).unwrap();
        ex.seed_pose([0.0, 0.0], std::f64::consts::FRAC_PI_2);
        assert_eq!(
            ex.pose_estimate(),
            Some(([0.0, 0.0], std::f64::consts::FRAC_PI_2, 0.0))
        );
        let s = ex.step_with_motion(&nothing, 0.1, Some([0.0; 3]));
        assert_eq!((s.events.len(), s.state), (0, ExecutorState::Servoing));
        assert!(s.twist.linear_y_m_s < -0.3, "{s:?}");
        assert!(s.twist.linear_x_m_s.abs() < 0.02, "{s:?}");
        // A fresh estimate is not replaced by a seed; a bad seed is ignored.
        ex.seed_pose([9.0, 9.0], 0.0);
        ex.seed_pose([f64::NAN, 0.0], 0.0);
        assert_eq!(ex.pose_estimate().map(|p| p.0), Some([0.0, 0.0]));
        // The paper's bearing-only executor keeps no pose: a seed is ignored.
        let bearing_only = ExecutorConfig {
            range_aid: None,
            ..ranged_cfg()
        };
        let mut ex = RouteExecutor::new(vec![goal.clone()], bearing_only).unwrap();
        ex.seed_pose([0.0, 0.0], 0.0);
        assert_eq!(ex.pose_estimate(), None);
        // Nor does a range-aided one with dead reckoning off.
        let no_reckoning = ExecutorConfig {
            range_aid: Some(RangeAid {
                dead_reckoning_m: 0.0,
                ..RangeAid::default()
            }),
            ..ranged_cfg()
        };
        let mut ex = RouteExecutor::new(vec![goal], no_reckoning).unwrap();
        ex.seed_pose([0.0, 0.0], 0.0);
        assert_eq!(ex.pose_estimate(), None);
    }

    #[test]
    fn a_correction_is_blended_into_a_current_estimate_only() {
        let far = [[5.0, 1.0], [3.0, 1.2], [4.2, -1.5], [5.5, -0.8]];
        let goal = ranged_target([3.0, 0.0], &far, TargetKind::Final);
        let nothing = Observation {
            fov_rad: TAU,
            keypoints: vec![],
        };
        let mut ex = RouteExecutor::new(vec![goal.clone()], ranged_cfg()).unwrap();
        // No estimate to correct: a correction cannot place the robot.
        assert!(!ex.correct_pose([1.0, 0.0], 0.0, 0.5));
        assert_eq!(ex.pose_estimate(), None);
        ex.seed_pose([0.0, 0.0], 0.0);
        // 2 m driven on odometry alone.
        for _ in 0..20 {
            ex.step_with_motion(&nothing, 0.1, Some([0.1, 0.0, 0.0]));
        }
        let (xy, _, since) = ex.pose_estimate().unwrap();
        assert!((xy[0] - 2.0).abs() < 1e-9 && since > 1.99, "{xy:?} {since}");
        // Half way to the measurement, and freshly fixed.
        assert!(ex.correct_pose([2.0, 0.2], 0.1, 0.5));
        let (xy, yaw, since) = ex.pose_estimate().unwrap();
        assert!(
            (xy[1] - 0.1).abs() < 1e-9 && (yaw - 0.05).abs() < 1e-9,
            "{xy:?} {yaw}"
        );
        assert_eq!(since, 0.0);
        // Bad measurements and weights are refused and change nothing.
        for (p, yaw, w) in [
            ([f64::NAN, 0.0], 0.0, 0.5),
            ([2.0, 0.0], f64::INFINITY, 0.5),
            ([2.0, 0.0], 0.0, 0.0),
            ([2.0, 0.0], 0.0, 1.5),
        ] {
            assert!(!ex.correct_pose(p, yaw, w));
        }
        assert_eq!(ex.pose_estimate().unwrap().0, xy);
        // An estimate older than dead reckoning allows is not corrected (a correction searched
        // around it could lock onto the wrong place).
        let short = ExecutorConfig {
            range_aid: Some(RangeAid {
                dead_reckoning_m: 1.0,
                ..RangeAid::default()
            }),
            ..ranged_cfg()
        };
        let mut ex = RouteExecutor::new(vec![goal], short).unwrap();
        ex.seed_pose([0.0, 0.0], 0.0);
        for _ in 0..15 {
            ex.step_with_motion(&nothing, 0.1, Some([0.1, 0.0, 0.0]));
        }
        assert!(!ex.correct_pose([1.5, 0.0], 0.0, 0.5));
    }

    #[test]
    fn a_stall_escapes_then_times_out() {
        let objects = [[1.0, 1.0], [-1.0, 1.2], [0.2, -1.5], [-1.3, -0.8]];
        let node = [1.0, 0.0];
        let target = ranged_target(node, &objects, TargetKind::Final);
        let cfg = ranged_cfg();
        let mut ex = RouteExecutor::new(vec![target], cfg).unwrap();
        // The robot is pressed against something: it sees the same view whatever it commands
        // (and reports that it did not move).
        let stuck = ranged_view(A, &objects);
        let (mut t, mut first_back, mut backs, mut stop) = (0.0, None, 0, None);
        let mut was_back = false;
        while t < cfg.edge_timeout_s && stop.is_none() {
            let s = ex.step_with_motion(&stuck, 0.1, Some([0.0; 3]));
            t += 0.1;
            let back = s.twist.linear_x_m_s < 0.0;
            if back && !was_back {
                backs += 1;
                first_back.get_or_insert(t);
            }
            was_back = back;
            if let Some(ExecutorEvent::Stopped(r)) = s.events.last() {
                stop = Some(*r);
            }
        }
        let first_back = first_back.expect("an escape backs off");
        assert!(first_back > cfg.stall_timeout_s, "{first_back}");
        assert_eq!(backs, cfg.stall_escapes);
        // Timed out for the stall, well before the edge's own timeout.
        let Some(StopReason::EdgeTimeout { elapsed_s, .. }) = stop else {
            panic!("{stop:?}")
        };
        assert!(elapsed_s < cfg.edge_timeout_s - 10.0, "{elapsed_s}");
    }

    #[test]
    fn routes_are_checked() {
        let cfg = ExecutorConfig::default();
        assert_eq!(
            RouteExecutor::new(vec![], cfg).unwrap_err(),
            ServoError::EmptyRoute
        );
        let e = RouteExecutor::new(vec![target(A, TargetKind::Relay)], cfg).unwrap_err();
        assert_eq!(
            e,
            ServoError::RouteKinds {
                index: 0,
                kind: "a relay"
            }
        );
        let e = RouteExecutor::new(
            vec![target(A, TargetKind::Final), target(B, TargetKind::Final)],
            cfg,
        )
        .unwrap_err();
        assert!(e.to_string().contains("route target 0 is final"), "{e}");
        let bad = ExecutorConfig {
            edge_timeout_s: f64::NAN,
            ..cfg
        };
        let e = RouteExecutor::new(vec![target(A, TargetKind::Final)], bad).unwrap_err();
        assert!(e.to_string().contains("edge_timeout_s"), "{e}");
    }
}
