//! The Navigator (paper §III-D, design.md §4.5): node initialisation (§III-D.2) with the
//! verified [`GraphLocalizer`], routing over `G_P` ([`Router`], §III-D.3), route execution by
//! semantic visual servoing ([`RouteExecutor`]), and the recovery policy beyond the paper —
//! re-localise and re-plan when matches are lost or an edge times out, around the edges that
//! timed out, a bounded number of times — behind one pure step:
//!
//! ```text
//! step(observation, odometry delta, dt) → twist + state + route + events
//! ```
//!
//! The navigator reads no clock, does no I/O and knows no simulator: time advances only
//! through the `dt_s` passed to [`Navigator::step`], and the same calls give the same outputs.
//! A robot stack (or the simulator in `opg-sim`, or a ROS node) senses, calls `step`, sends
//! the twist, and reads the events.
//!
//! ## Use
//! 1. Prepare the graph once ([`PreparedGraph::new`]: router, localiser, servoable snapshots)
//!    and share it ([`Arc`]) between navigators; or let [`Navigator::new`] do it.
//! 2. Say where the robot is: [`Navigator::start_at`] a node (the robot stands at it), or
//!    [`Navigator::start_unknown`] (the default): the first step localises its observation.
//! 3. Give a goal: [`Navigator::set_goal`] with a node or an object (its goal node), or
//!    [`Navigator::set_goal_text`] through the query layer; or a whole route with
//!    [`Navigator::follow_route`].
//! 4. Call [`Navigator::step`] at the control rate until [`Navigator::is_done`]; or
//!    [`Navigator::step_with_scan`] with a panoramic wall scan of the same moment, which
//!    corrects the range-aided pose estimate on the map's walls and helps (re-)localisation
//!    where objects are few (beyond the paper).
//!
//! ## Frames and units
//! Observations are in the robot's base frame (REP-103; bearings counter-clockwise, rad;
//! ranges m). The odometry delta is `[dx, dy, dyaw]`: the translation (m) in the base frame at
//! the mid-motion heading and the heading change (rad) since the previous step. Twists are in
//! the base frame (m/s, rad/s). Node positions and snapshot bearings are in the graph's (map)
//! frame; the servo law needs only bearing differences, so no heading is needed in it.
//!
//! ## Servo modes
//! [`ServoMode::RangeAided`] (the default) executes with [`RangeAid`]: the map's snapshots
//! carry ranges and a ranging sensor observes them, so each step can fix the node's position
//! (beyond the paper). [`ServoMode::BearingOnly`] is the paper's law alone (§III-D.3: bearings
//! only, no range aid), kept selectable so that its figures can be reproduced.

use crate::ServoError;
use crate::executor::{
    ExecutorConfig, ExecutorEvent, ExecutorState, RouteExecutor, RouteTarget, StopReason,
    TargetKind,
};
use crate::law::{MIN_MATCHES, ServoConfig, Twist, usable_keypoints};
use crate::matching::{MatchConfig, Snapshot};
use crate::position::RangeAid;
use crate::tracking::{StructureTracking, tracking_field};
use opg_core::graph::ObjectPathGraph;
use opg_core::observation::Observation;
use opg_core::query::{
    QueryError, QueryIndex, QueryMatch, QueryOptions, QueryParser, SceneSource, TextEncoder,
};
use opg_core::route::{Goal, RouteError, Router};
use opg_core::{NavNodeId, ObjectId};
use opg_retrieve::scan_match::FitField;
use opg_retrieve::structure::StructureScan;
use opg_retrieve::{GraphLocalizer, NodeMatch, RetrieveError, ScanMatchConfig};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::sync::Arc;

/// A re-localisation candidate farther than this (m, map frame) from the executor's
/// dead-reckoned pose is passed over (range-aided execution; [`Navigator`]'s re-localisation).
/// In the realistic condition the visual localiser's first answer after lost matches or an
/// edge timeout was often in another part of the house: on `realistic:seed=8` (E5,
/// range-aided) re-localisations placed the robot 8–15 m from where it was while its pose
/// estimate was within 0.1–0.6 m (crates/opg-eval/examples/e5_debug.rs), and the route
/// planned from there was lost again. 2 m leaves room for the estimate's drift and for the
/// localiser's node being the one beside the robot's.
pub const RELOCALISE_AGREE_M: f64 = 2.0;

/// The fit (mean kernel of the scan's returns on the map's walls, in [0, 1]) below which the
/// navigator's structure localisation does not trust a wall alignment to place the robot
/// ([`NavigatorConfig::structure_localisation`]; node retrieval's own default is 0.5,
/// [`ScanMatchConfig::min_fit`]). A drive's start is anywhere in the house, farther from its
/// nodes than E3's queries, and a wrong placement there derails the whole drive: on
/// `realistic:seed=2` every one of the 22 E2 drives that did not arrive had started from a
/// placement by the walls 2.9–14.2 m off (crates/opg-eval/examples/e2_debug.rs). Measured with
/// `opg eval --only E2` (seed 0; SPL with the final approach / at the goal node): realistic
/// set and condition 0.390 / 0.295 at 0.5, 0.394 / 0.299 at 0.7, 0.396 / 0.300 at 0.8;
/// standard set 0.604 / 0.496 at 0.5, 0.605 / 0.498 at 0.8; E5 unchanged on both.
pub const LOCALISE_MIN_FIT: f64 = 0.8;

/// Largest [`NavigatorConfig::localize_top_k`].
pub const MAX_TOP_K: usize = 100;

/// What is wrong with a graph, a configuration or a goal.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NavigatorError {
    /// The executor or servo configuration is bad.
    #[error("navigator: {0}")]
    Servo(#[from] ServoError),
    /// A navigator setting is out of its range.
    #[error("navigator config: `{field}` = {value}: {message}")]
    Config {
        /// The field.
        field: &'static str,
        /// The value given.
        value: String,
        /// What is allowed.
        message: &'static str,
    },
    /// The graph cannot be routed over.
    #[error("navigator: route: {0}")]
    Route(#[from] RouteError),
    /// The localiser could not be built.
    #[error("navigator: localiser: {0}")]
    Localizer(#[from] RetrieveError),
    /// A node that is not in the graph.
    #[error("navigator: node {node} is not in the graph ({nodes} nodes, ids 0..{nodes})")]
    UnknownNode {
        /// The id given.
        node: NavNodeId,
        /// Nodes in the graph.
        nodes: usize,
    },
    /// An object that is not in the graph.
    #[error("navigator: object {object} is not in the graph ({objects} objects)")]
    UnknownObject {
        /// The id given.
        object: ObjectId,
        /// Objects in the graph.
        objects: usize,
    },
    /// An object that no node sees.
    #[error("navigator: object {object} has no goal node: no navigation node sees it")]
    NoGoalNode {
        /// The object.
        object: ObjectId,
    },
    /// The goal's snapshot cannot be servoed to.
    #[error(
        "navigator: goal node {node} has {usable} usable snapshot keypoints (distinctive, at \
         least {min_range_m} m away); the servo law needs {MIN_MATCHES}"
    )]
    GoalNotServoable {
        /// The goal.
        node: NavNodeId,
        /// Its usable keypoints.
        usable: usize,
        /// The servo's `min_goal_range_m`.
        min_range_m: f64,
    },
    /// A route with no nodes.
    #[error("navigator: the route has no nodes")]
    EmptyRoute,
    /// A text goal that matches no object.
    #[error("navigator: {query:?}: {message}{nearest}")]
    NoMatch {
        /// The query.
        query: String,
        /// Why nothing matched.
        message: String,
        /// "; nearest: …" with the nearest objects and their similarity, or empty.
        nearest: String,
    },
    /// The query layer failed.
    #[error("navigator: query: {0}")]
    Query(#[from] QueryError),
    /// The query index is over another scene graph than the navigator's.
    #[error(
        "navigator: the query index holds {index_objects} objects, the graph {graph_objects}: \
         it was built over another scene graph"
    )]
    ForeignQueryIndex {
        /// Objects in the index's scene graph.
        index_objects: usize,
        /// Objects in the navigator's graph.
        graph_objects: usize,
    },
    /// The configuration's snapshot matching differs from the one the prepared graph's
    /// snapshots were built with.
    #[error(
        "navigator: `executor.servo.{field}` differs from the one the prepared graph was built \
         with; prepare the graph with this configuration's servo settings"
    )]
    PreparedForOtherServo {
        /// The field that differs.
        field: &'static str,
    },
}

/// Which servo law drives the edges.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ServoMode {
    /// Range-aided execution ([`RangeAid`], beyond the paper): position fixes from the matched
    /// keypoints' ranges decide passing and arrival and head the robot for the node. The
    /// default ([`NavigatorConfig::default`]).
    #[default]
    RangeAided,
    /// The paper's bearing-only law (§III-D.3), no range aid.
    BearingOnly,
}

impl ServoMode {
    /// Both, range-aided first.
    pub const ALL: [ServoMode; 2] = [ServoMode::RangeAided, ServoMode::BearingOnly];

    /// Its name on command lines and in reports: `range-aided`, `bearing-only`.
    pub fn name(self) -> &'static str {
        match self {
            ServoMode::RangeAided => "range-aided",
            ServoMode::BearingOnly => "bearing-only",
        }
    }
}

impl std::fmt::Display for ServoMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ServoMode {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ServoMode::ALL
            .into_iter()
            .find(|m| m.name() == s || s.replace('_', "-") == m.name())
            .ok_or_else(|| format!("unknown servo mode {s:?}; use range-aided or bearing-only"))
    }
}

/// Settings of a [`Navigator`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NavigatorConfig {
    /// The route executor: the servo law, the command kind (`drive`: unicycle or holonomic),
    /// relay behaviour, timeouts, and `range_aid` (`None`: the paper's bearing-only law; see
    /// [`NavigatorConfig::servo_mode`]).
    pub executor: ExecutorConfig,
    /// Re-localisations (after lost matches or an edge timeout), or failed start
    /// localisations, allowed before the navigator gives up. Default 4: a route that still
    /// loses its way after four fresh fixes and routes is not converging (E5: no route needed
    /// more than one), and each costs up to a re-acquisition turn (≈ 10 s).
    pub max_relocalisations: u32,
    /// Localiser candidates considered at each (re-)localisation, best first: the first one
    /// with a route to the goal is taken. Default 3: the right node is among the first three
    /// in 99.7 % of E3's queries, and a candidate in another connected component (no route)
    /// then gives way to the next instead of ending the run.
    pub localize_top_k: usize,
    /// Structure tracking ([`crate::tracking`], beyond the paper): each step that brings a
    /// wall scan ([`Navigator::step_with_scan`]) aligns it to the map around the executor's
    /// dead-reckoned pose and corrects that pose. `None` turns it off (the measurement
    /// "without structure"); no effect without range-aided dead reckoning or without scans.
    /// Measured (seed 0, structure localisation off, so tracking alone): E5 NSR / PLR,
    /// realistic set and condition, 0.775 / 1.064 without it → 0.883 / 1.036 with it; E2 SPL
    /// 0.311 → 0.326 (at the goal node 0.240 → 0.251); standard set E5 0.981 → 0.975, E2
    /// 0.608 → 0.611 (0.496 → 0.502).
    pub structure_tracking: Option<StructureTracking>,
    /// Whether (re-)localisation falls back on the step's wall scan (node retrieval's
    /// structure channel and structure verification,
    /// [`GraphLocalizer::localize_with_structure`]; beyond the paper) when the objects'
    /// verification does not place the robot. Objects first: where they place it they are
    /// right more often than the walls of look-alike rectangular rooms. Default on (for the
    /// range-aided method, [`NavigatorConfig::set_servo_mode`]). Measured with E2
    /// (`opg eval --only E2`, seed 0, structure tracking on; SPL with the final approach / at
    /// the goal node): realistic set and condition 0.326 / 0.251 without it, 0.380 / 0.285 with
    /// the walls always ranking, 0.390 / 0.295 objects first; standard set 0.611 / 0.502
    /// without, 0.569 / 0.465 always, 0.604 / 0.496 objects first. Off, or on a step without a
    /// scan, the objects alone localise, as `opg localize` does.
    pub structure_localisation: bool,
}

impl Default for NavigatorConfig {
    fn default() -> Self {
        NavigatorConfig {
            // Range-aided: the map's snapshots carry ranges and the robots we drive observe
            // them; the bearing-only law alone does poorly on map snapshots (README, E5).
            executor: ExecutorConfig {
                range_aid: Some(RangeAid::default()),
                ..ExecutorConfig::default()
            },
            max_relocalisations: 4,
            localize_top_k: 3,
            structure_tracking: Some(StructureTracking::default()),
            structure_localisation: true,
        }
    }
}

impl NavigatorConfig {
    /// Which servo law the executor runs: range-aided when `executor.range_aid` is set.
    pub fn servo_mode(&self) -> ServoMode {
        if self.executor.range_aid.is_some() {
            ServoMode::RangeAided
        } else {
            ServoMode::BearingOnly
        }
    }

    /// Selects the method: bearing-only is the paper's — `executor.range_aid` cleared and
    /// `structure_localisation` off (the paper localises by objects alone); range-aided is
    /// ours — `range_aid` set to [`RangeAid::default`] unless it is set already, and
    /// `structure_localisation` on. (Structure tracking needs range-aided dead reckoning: it
    /// has no effect on the bearing-only law.) Set a field again after this call to measure
    /// one law with the other's localisation.
    pub fn set_servo_mode(&mut self, mode: ServoMode) {
        self.executor.range_aid = match mode {
            ServoMode::BearingOnly => None,
            ServoMode::RangeAided => Some(self.executor.range_aid.unwrap_or_default()),
        };
        self.structure_localisation = mode == ServoMode::RangeAided;
    }

    /// This configuration with `mode` ([`NavigatorConfig::set_servo_mode`]).
    pub fn with_servo_mode(mut self, mode: ServoMode) -> NavigatorConfig {
        self.set_servo_mode(mode);
        self
    }

    /// Checks every value against its range; the error names the field.
    pub fn validate(&self) -> Result<(), NavigatorError> {
        self.executor.validate()?;
        if !(1..=MAX_TOP_K).contains(&self.localize_top_k) {
            return Err(NavigatorError::Config {
                field: "localize_top_k",
                value: self.localize_top_k.to_string(),
                message: "must be in 1..=100",
            });
        }
        if let Some(t) = &self.structure_tracking {
            t.validate()?;
        }
        Ok(())
    }
}

/// A graph prepared for navigating: its router, its verified localiser
/// ([`GraphLocalizer::with_defaults_and_structure`], the one E3 uses, with structure
/// verification trusting fits from [`LOCALISE_MIN_FIT`]; without a scan it answers by the
/// objects alone, as `opg localize` does) and each node's
/// snapshot when it can be servoed to. Built once and shared ([`Arc`]) by any number of
/// navigators with the same snapshot matching.
#[derive(Clone, Debug)]
pub struct PreparedGraph {
    graph: Arc<ObjectPathGraph>,
    router: Router,
    localizer: GraphLocalizer,
    /// Per node: its snapshot (`None` for a node mapped with no keypoints); it can be servoed
    /// to when it has at least [`MIN_MATCHES`] usable keypoints.
    snapshots: Vec<Option<Snapshot>>,
    /// Per node: usable keypoints.
    usable: Vec<usize>,
    /// Per object: the node a route to it ends at ([`PreparedGraph::object_goal`]).
    goals: Vec<Option<NavNodeId>>,
    /// The map's walls for structure tracking ([`crate::tracking::tracking_field`]).
    walls: FitField,
    /// What the snapshots were built with.
    matching: MatchConfig,
    min_goal_range_m: f64,
}

impl PreparedGraph {
    /// Prepares `graph` for navigators whose executor uses `servo`'s snapshot matching and
    /// `min_goal_range_m`.
    ///
    /// # Errors
    /// A bad `servo`, an edge that cannot be routed over, or a snapshot the localiser rejects
    /// (named by node).
    ///
    /// # Complexity
    /// O(nodes · K · D · d) for K keypoints per snapshot (the descriptors), plus O(nodes · K²)
    /// (distinctiveness), O(nodes · grid_rays · max_range / resolution) (the structure
    /// channel's wall profiles) and O(cells) (the walls' fit field for structure tracking).
    pub fn new(
        graph: Arc<ObjectPathGraph>,
        servo: &ServoConfig,
    ) -> Result<PreparedGraph, NavigatorError> {
        servo.validate()?;
        let router = Router::new(&graph.path)?;
        let mut localizer =
            GraphLocalizer::with_defaults_and_structure(&graph, graph.scene.feature_dim as usize)?;
        localizer.set_scan_match(Some(ScanMatchConfig {
            min_fit: LOCALISE_MIN_FIT,
            ..ScanMatchConfig::default()
        }))?;
        let mut snapshots = Vec::with_capacity(graph.path.nodes.len());
        let mut usable = Vec::with_capacity(graph.path.nodes.len());
        for node in &graph.path.nodes {
            let snap = Snapshot::new(node.snapshot.clone(), &servo.matching).ok();
            let n = snap.as_ref().map_or(0, |s| usable_keypoints(s, servo));
            usable.push(n);
            snapshots.push(snap);
        }
        let goals = servoable_goals(&graph, &usable);
        let walls = tracking_field(&graph.scene.grid);
        Ok(PreparedGraph {
            walls,
            graph,
            router,
            localizer,
            snapshots,
            usable,
            goals,
            matching: servo.matching,
            min_goal_range_m: servo.min_goal_range_m,
        })
    }

    /// The graph.
    pub fn graph(&self) -> &ObjectPathGraph {
        &self.graph
    }

    /// The shared graph.
    pub fn shared_graph(&self) -> &Arc<ObjectPathGraph> {
        &self.graph
    }

    /// The router.
    pub fn router(&self) -> &Router {
        &self.router
    }

    /// The verified localiser.
    pub fn localizer(&self) -> &GraphLocalizer {
        &self.localizer
    }

    /// Nodes in the graph.
    pub fn node_count(&self) -> usize {
        self.snapshots.len()
    }

    /// The snapshot of `node` when it can be servoed to.
    pub fn snapshot(&self, node: NavNodeId) -> Option<&Snapshot> {
        self.snapshots
            .get(node.index())?
            .as_ref()
            .filter(|_| self.usable_keypoints(node) >= MIN_MATCHES)
    }

    /// Usable keypoints of `node`'s snapshot ([`usable_keypoints`]).
    pub fn usable_keypoints(&self, node: NavNodeId) -> usize {
        self.usable.get(node.index()).copied().unwrap_or(0)
    }

    /// The position of `node` in the graph's (map) frame (m).
    pub fn map_position(&self, node: NavNodeId) -> Option<[f64; 2]> {
        self.graph
            .path
            .nodes
            .get(node.index())
            .map(|n| n.position_xy_m)
    }

    /// The length of a node sequence along straight edges (map frame, m).
    pub fn path_length_m(&self, nodes: &[NavNodeId]) -> f64 {
        nodes
            .windows(2)
            .filter_map(|w| Some((self.map_position(w[0])?, self.map_position(w[1])?)))
            .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
            .sum()
    }

    /// `node` when it is in the graph.
    pub fn check_node(&self, node: NavNodeId) -> Result<NavNodeId, NavigatorError> {
        if node.index() < self.node_count() {
            Ok(node)
        } else {
            Err(NavigatorError::UnknownNode {
                node,
                nodes: self.node_count(),
            })
        }
    }

    /// The node a goal resolves to: the node itself, or the object's goal node
    /// ([`PreparedGraph::object_goal`]).
    pub fn goal_node(&self, goal: Goal) -> Result<NavNodeId, NavigatorError> {
        match goal {
            Goal::Node(n) => self.check_node(n),
            Goal::Object(object) => {
                let objects = self.graph.scene.objects.len();
                if object.index() >= objects {
                    return Err(NavigatorError::UnknownObject { object, objects });
                }
                self.object_goal(object)
                    .ok_or(NavigatorError::NoGoalNode { object })
            }
        }
    }

    /// The node a route to `object` ends at: the graph's goal node for it (the closest node
    /// that sees it, paper §III-C) when that can be servoed to; else the closest node whose
    /// snapshot holds the object and that can be (a node with fewer than [`MIN_MATCHES`]
    /// usable keypoints cannot end a route: on the realistic set, realistic condition, 11–41 %
    /// of a floor plan's objects had such a goal node, and E2 never started for them); else
    /// the graph's goal node (a route to it is then refused by name). `None` for an object no
    /// node sees, or one out of range.
    pub fn object_goal(&self, object: ObjectId) -> Option<NavNodeId> {
        self.goals.get(object.index()).copied().flatten()
    }

    /// `node` when its snapshot can be servoed to (a goal must be).
    fn check_servoable(&self, node: NavNodeId) -> Result<NavNodeId, NavigatorError> {
        self.check_node(node)?;
        match self.snapshot(node) {
            Some(_) => Ok(node),
            None => Err(NavigatorError::GoalNotServoable {
                node,
                usable: self.usable_keypoints(node),
                min_range_m: self.min_goal_range_m,
            }),
        }
    }

    /// The executor targets of `nodes` (at least one; the first is where the robot stands and
    /// is not a target unless it is the only node): every later node that can be servoed to,
    /// relays then the last one final. A relay without a usable snapshot is a blind relay when
    /// `blind_relays` (range-aided execution: passed on the pose estimate,
    /// [`RouteExecutor::is_blind`]), else it is returned apart, skipped. `None` when the last
    /// node cannot be servoed to.
    fn targets_of(&self, nodes: &[NavNodeId], blind_relays: bool) -> Option<Targets> {
        let (&goal, rest) = nodes.split_last()?;
        let rest = rest.get(1..).unwrap_or(&[]);
        let mut t = Targets::default();
        let empty = Snapshot::empty();
        for &n in rest {
            // A blind relay keeps the keypoints it has ([`Snapshot::empty`] for none).
            let blind = || self.snapshots.get(n.index())?.as_ref().or(Some(&empty));
            let snapshot = match self.snapshot(n) {
                Some(s) => Some(s),
                None if blind_relays => blind(),
                None => None,
            };
            let target = snapshot.map(|s| self.target(n, s, TargetKind::Relay));
            match target {
                Some(target) => {
                    t.targets.push(target);
                    t.ids.push(n);
                }
                None => t.skipped.push(n),
            }
        }
        let s = self.snapshot(goal)?;
        t.targets.push(self.target(goal, s, TargetKind::Final));
        t.ids.push(goal);
        Some(t)
    }

    fn target(&self, node: NavNodeId, snapshot: &Snapshot, kind: TargetKind) -> RouteTarget {
        RouteTarget {
            snapshot: snapshot.clone(),
            kind,
            position_xy_m: self.map_position(node),
        }
    }
}

/// Per object of `graph`: [`PreparedGraph::object_goal`], given each node's usable keypoints.
///
/// # Complexity
/// O(objects + nodes · K) for K keypoints per snapshot.
fn servoable_goals(graph: &ObjectPathGraph, usable: &[usize]) -> Vec<Option<NavNodeId>> {
    let objects = &graph.scene.objects;
    let servoable = |n: NavNodeId| usable.get(n.index()).is_some_and(|&u| u >= MIN_MATCHES);
    // Closest servoable node holding each object: (distance m, node), ties to the lower id.
    let mut best: Vec<Option<(f64, NavNodeId)>> = vec![None; objects.len()];
    for node in graph.path.nodes.iter().filter(|n| servoable(n.id)) {
        for k in &node.snapshot {
            let Some(o) = k.object else { continue };
            let Some(obj) = objects.get(o.index()) else {
                continue;
            };
            let d = (obj.centroid[0] - node.position_xy_m[0])
                .hypot(obj.centroid[1] - node.position_xy_m[1]);
            let slot = &mut best[o.index()];
            if slot.is_none_or(|(bd, bn)| d < bd || (d == bd && node.id < bn)) {
                *slot = Some((d, node.id));
            }
        }
    }
    (0..objects.len())
        .map(|i| {
            let goal = graph.path.goal_of(ObjectId(i as u32))?;
            if servoable(goal) {
                return Some(goal);
            }
            Some(best[i].map_or(goal, |(_, n)| n))
        })
        .collect()
}

/// The executor targets of a plan.
#[derive(Clone, Debug, Default)]
struct Targets {
    targets: Vec<RouteTarget>,
    ids: Vec<NavNodeId>,
    skipped: Vec<NavNodeId>,
}

/// Why the navigator gave up.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "reason")]
pub enum GiveUpReason {
    /// The route took too long, or an edge timed out and no new fix or route was found.
    Timeout {
        /// The executor's reason.
        detail: StopReason,
    },
    /// More re-localisations than [`NavigatorConfig::max_relocalisations`].
    RelocalisationLimit {
        /// Re-localisations made.
        relocalisations: u32,
    },
    /// No route from the node the robot is at (or was localised at) to the goal.
    NoRoute {
        /// The start node.
        from: NavNodeId,
        /// The goal.
        to: NavNodeId,
    },
    /// The start observation could not be localised, more than
    /// [`NavigatorConfig::max_relocalisations`] times.
    NotLocalised {
        /// Attempts made.
        attempts: u32,
    },
}

/// Something that happened in a step, in order.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "event")]
pub enum NavEvent {
    /// The start observation was localised (unknown start; paper §III-D.2).
    Localised {
        /// The node found, with its score and the verification's placement.
        fix: NodeMatch,
    },
    /// The first route (the start node first: where the robot stands for
    /// [`Navigator::start_at`], the localised node, servoed to first, otherwise).
    Planned {
        /// Node ids, start first.
        route: Vec<NavNodeId>,
        /// Relays driven past without servoing (too few usable snapshot keypoints).
        skipped: Vec<NavNodeId>,
    },
    /// A relay node was passed; the next target is servoed to.
    PassedRelay {
        /// The relay.
        node: NavNodeId,
    },
    /// The goal node was reached (terminal).
    Arrived {
        /// The goal.
        node: NavNodeId,
    },
    /// Too few matches with the target's snapshot: rotating in place to re-acquire it.
    LostSight {
        /// The target.
        node: NavNodeId,
    },
    /// The target's keypoints are matched again.
    Reacquired {
        /// The target.
        node: NavNodeId,
    },
    /// Re-acquisition failed: the transition to `node` is abandoned and the robot
    /// re-localises.
    Lost {
        /// The target abandoned.
        node: NavNodeId,
        /// Its role in the route.
        kind: TargetKind,
    },
    /// The transition to `node` timed out (an edge timeout or stall re-localises; a route
    /// timeout ends the run).
    TimedOut {
        /// The target.
        node: NavNodeId,
        /// Its role in the route.
        kind: TargetKind,
        /// The executor's reason.
        reason: StopReason,
    },
    /// A re-localisation found a node from which the goal is routed.
    Relocalised {
        /// The node found.
        fix: NodeMatch,
        /// Re-localisations so far.
        relocalisations: u32,
    },
    /// A new route was handed to the executor: from the node re-localised at (servoed to
    /// first), or, without a fix, the rest of the current route from the target lost.
    Replanned {
        /// Node ids; the first is servoed to.
        route: Vec<NavNodeId>,
        /// Relays driven past without servoing.
        skipped: Vec<NavNodeId>,
    },
    /// The navigator gave up (terminal).
    GaveUp {
        /// Why.
        reason: GiveUpReason,
    },
}

/// Where the navigator stands.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "state")]
pub enum NavState {
    /// No goal.
    Idle,
    /// A goal and no route yet: the next step localises the robot (unknown start) and plans.
    Localising,
    /// Servoing to the current target.
    Servoing,
    /// Rotating to re-acquire the current target's keypoints.
    Reacquiring,
    /// At the goal (terminal).
    Arrived,
    /// Gave up (terminal).
    GaveUp {
        /// Why.
        reason: GiveUpReason,
    },
}

/// The result of one [`Navigator::step`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NavStep {
    /// The command (base frame; unicycle `(v, ω)` or holonomic `(v_x, v_y)` as
    /// `executor.drive` says). Zero in terminal states and while localising.
    pub twist: Twist,
    /// The state after the step.
    pub state: NavState,
    /// The node the robot last stood at: where it started, was localised, or the last node
    /// passed or reached.
    pub current_node: Option<NavNodeId>,
    /// The nodes servoed to, in order (relays without a usable snapshot left out; the goal
    /// last); empty before the first plan.
    pub route: Vec<NavNodeId>,
    /// The index in `route` of the node being servoed to.
    pub target_index: usize,
    /// The servo law's RMS sector error to the target, when it had enough matches (rad).
    pub error_rms_rad: Option<f64>,
    /// What happened, in order.
    pub events: Vec<NavEvent>,
}

impl NavStep {
    /// The node being servoed to.
    pub fn target(&self) -> Option<NavNodeId> {
        self.route.get(self.target_index).copied()
    }
}

/// Where the robot starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Start {
    /// Unknown: localise the first observation.
    Unknown,
    /// At a node.
    At(NavNodeId),
}

/// A route under execution.
#[derive(Clone, Debug)]
struct Run {
    executor: RouteExecutor,
    /// The executor's targets' node ids.
    targets: Vec<NavNodeId>,
}

/// Localise → route → servo → re-localise / re-plan, one pure step at a time (module docs).
#[derive(Clone, Debug)]
pub struct Navigator {
    graph: Arc<PreparedGraph>,
    cfg: NavigatorConfig,
    start: Start,
    goal: Option<NavNodeId>,
    /// A route to follow instead of the router's first one ([`Navigator::follow_route`]).
    given_route: Option<Vec<NavNodeId>>,
    run: Option<Run>,
    /// The node the current edge starts from.
    current: Option<NavNodeId>,
    /// Edges given up on for a timeout (lower id first): re-plans route around them.
    avoid: BTreeSet<(NavNodeId, NavNodeId)>,
    relocalisations: u32,
    localisation_attempts: u32,
    gave_up: Option<GiveUpReason>,
    arrived: bool,
    elapsed_s: f64,
    /// Steps whose wall scan corrected the pose ([`Navigator::structure_fixes`]).
    structure_fixes: u64,
}

impl Navigator {
    /// A navigator on `graph`, prepared here ([`PreparedGraph::new`] with `cfg`'s servo).
    ///
    /// # Errors
    /// As [`PreparedGraph::new`] and [`Navigator::with_prepared`].
    pub fn new(
        graph: Arc<ObjectPathGraph>,
        cfg: NavigatorConfig,
    ) -> Result<Navigator, NavigatorError> {
        cfg.validate()?;
        let prepared = PreparedGraph::new(graph, &cfg.executor.servo)?;
        Navigator::with_prepared(Arc::new(prepared), cfg)
    }

    /// A navigator on a prepared, shared graph (cheap: no descriptors are built).
    ///
    /// # Errors
    /// An invalid `cfg` (the error names the field), or one whose snapshot matching differs
    /// from the one `graph` was prepared with.
    pub fn with_prepared(
        graph: Arc<PreparedGraph>,
        cfg: NavigatorConfig,
    ) -> Result<Navigator, NavigatorError> {
        cfg.validate()?;
        let servo = &cfg.executor.servo;
        if servo.matching != graph.matching {
            return Err(NavigatorError::PreparedForOtherServo { field: "matching" });
        }
        if servo.min_goal_range_m != graph.min_goal_range_m {
            return Err(NavigatorError::PreparedForOtherServo {
                field: "min_goal_range_m",
            });
        }
        Ok(Navigator {
            graph,
            cfg,
            start: Start::Unknown,
            goal: None,
            given_route: None,
            run: None,
            current: None,
            avoid: BTreeSet::new(),
            relocalisations: 0,
            localisation_attempts: 0,
            gave_up: None,
            arrived: false,
            elapsed_s: 0.0,
            structure_fixes: 0,
        })
    }

    /// The prepared graph.
    pub fn graph(&self) -> &Arc<PreparedGraph> {
        &self.graph
    }

    /// The configuration.
    pub fn config(&self) -> &NavigatorConfig {
        &self.cfg
    }

    /// Forgets the run under way (its route, executor, avoided edges and counts).
    fn reset_run(&mut self) {
        self.run = None;
        self.current = None;
        self.avoid.clear();
        self.relocalisations = 0;
        self.localisation_attempts = 0;
        self.gave_up = None;
        self.arrived = false;
        self.elapsed_s = 0.0;
    }

    /// The robot stands at `node` (its true place is the node's): routes start there and its
    /// snapshot anchors range-aided dead reckoning. Resets any run under way.
    ///
    /// # Errors
    /// An unknown node.
    pub fn start_at(&mut self, node: NavNodeId) -> Result<(), NavigatorError> {
        self.graph.check_node(node)?;
        self.reset_run();
        self.start = Start::At(node);
        self.given_route = None;
        Ok(())
    }

    /// The robot's node is unknown (the default): the first step localises its observation
    /// with the verified localiser and plans from the node found, which is servoed to first.
    /// Resets any run under way.
    pub fn start_unknown(&mut self) {
        self.reset_run();
        self.start = Start::Unknown;
        self.given_route = None;
    }

    /// Sets the goal: a node, or an object's goal node. A run under way (or ended) is
    /// dropped and the next step localises afresh; before the first step the start set with
    /// [`Navigator::start_at`] stands.
    ///
    /// # Returns
    /// The goal node.
    ///
    /// # Errors
    /// An unknown node or object, an object no node sees, or a goal node whose snapshot has
    /// too few usable keypoints to servo to.
    pub fn set_goal(&mut self, goal: Goal) -> Result<NavNodeId, NavigatorError> {
        let node = self.graph.goal_node(goal)?;
        self.graph.check_servoable(node)?;
        if self.run.is_some() || self.is_done() {
            self.start_unknown();
        }
        self.given_route = None;
        self.goal = Some(node);
        Ok(node)
    }

    /// Sets the goal from a text query (paper §IV-A) answered by `index` (over this graph's
    /// scene graph, with any encoder) and `parser`: the best match's goal node
    /// ([`Navigator::set_goal`] with [`Goal::Object`]).
    ///
    /// # Returns
    /// The match: the object, its score and why it matched.
    ///
    /// # Errors
    /// No object matches (the error lists the nearest), the query layer fails, the index is
    /// over another graph, or as [`Navigator::set_goal`].
    pub fn set_goal_text<G, E, P>(
        &mut self,
        text: &str,
        index: &QueryIndex<G, E>,
        parser: &P,
        opts: &QueryOptions,
    ) -> Result<QueryMatch, NavigatorError>
    where
        G: SceneSource,
        E: std::ops::Deref<Target: TextEncoder>,
        P: QueryParser + ?Sized,
    {
        let (index_objects, graph_objects) = (
            index.scene().objects.len(),
            self.graph.graph.scene.objects.len(),
        );
        if index_objects != graph_objects {
            return Err(NavigatorError::ForeignQueryIndex {
                index_objects,
                graph_objects,
            });
        }
        let answer = index.query_text(parser, text, opts)?;
        let Some(best) = answer.best() else {
            let (message, nearest) = match &answer.no_match {
                Some(n) => (n.message.clone(), n.nearest_text()),
                None => ("no object matches".to_string(), String::new()),
            };
            return Err(NavigatorError::NoMatch {
                query: text.to_string(),
                message,
                nearest,
            });
        };
        self.set_goal(Goal::Object(best.object))?;
        Ok(best.clone())
    }

    /// Follows `route` (node ids; consecutive nodes should be joined by edges, e.g. a
    /// [`Router`] route) from its first node, where the robot stands, to its last, the goal;
    /// a single node is servoed to. Re-plans after lost matches or timeouts route to the goal
    /// with the router. Resets any run under way.
    ///
    /// # Errors
    /// An empty route, an unknown node, or a last node that cannot be servoed to.
    pub fn follow_route(&mut self, route: &[NavNodeId]) -> Result<(), NavigatorError> {
        let (&first, _) = route.split_first().ok_or(NavigatorError::EmptyRoute)?;
        for &n in route {
            self.graph.check_node(n)?;
        }
        let goal = route.last().copied().unwrap_or(first);
        self.graph.check_servoable(goal)?;
        self.start_at(first)?;
        self.goal = Some(goal);
        self.given_route = Some(route.to_vec());
        Ok(())
    }

    /// The goal node.
    pub fn goal(&self) -> Option<NavNodeId> {
        self.goal
    }

    /// The node the robot last stood at (see [`NavStep::current_node`]).
    pub fn current_node(&self) -> Option<NavNodeId> {
        self.current
    }

    /// The nodes servoed to, in order ([`NavStep::route`]).
    pub fn targets(&self) -> &[NavNodeId] {
        self.run.as_ref().map_or(&[], |r| &r.targets)
    }

    /// The index in [`Navigator::targets`] of the node being servoed to.
    pub fn target_index(&self) -> usize {
        self.run.as_ref().map_or(0, |r| {
            r.executor
                .target_index()
                .min(r.targets.len().saturating_sub(1))
        })
    }

    /// The route executor of the run under way (none before the first plan).
    pub fn executor(&self) -> Option<&RouteExecutor> {
        self.run.as_ref().map(|r| &r.executor)
    }

    /// Re-localisations so far in this run.
    pub fn relocalisations(&self) -> u32 {
        self.relocalisations
    }

    /// Whether a wall scan can change what [`Navigator::step_with_scan`] does under this
    /// configuration: structure tracking with range-aided dead reckoning, or structure
    /// localisation. A caller whose scans cost something (the simulator casts them) can skip
    /// them otherwise — the bearing-only law, the paper's method, uses neither.
    pub fn uses_scans(&self) -> bool {
        (self.cfg.structure_tracking.is_some() && self.cfg.executor.dead_reckons())
            || self.cfg.structure_localisation
    }

    /// Steps so far whose wall scan corrected the executor's pose
    /// ([`Navigator::step_with_scan`]).
    pub fn structure_fixes(&self) -> u64 {
        self.structure_fixes
    }

    /// Time stepped through since the run began (s).
    pub fn elapsed_s(&self) -> f64 {
        self.elapsed_s
    }

    /// The edges avoided by re-plans (lower id first).
    pub fn avoided_edges(&self) -> &BTreeSet<(NavNodeId, NavNodeId)> {
        &self.avoid
    }

    /// Whether the run has ended (arrived or gave up).
    pub fn is_done(&self) -> bool {
        self.arrived || self.gave_up.is_some()
    }

    /// The state.
    pub fn state(&self) -> NavState {
        if self.arrived {
            return NavState::Arrived;
        }
        if let Some(reason) = self.gave_up {
            return NavState::GaveUp { reason };
        }
        match (&self.goal, &self.run) {
            (None, _) => NavState::Idle,
            (Some(_), None) => NavState::Localising,
            (Some(_), Some(r)) => match r.executor.state() {
                ExecutorState::Reacquiring { .. } => NavState::Reacquiring,
                _ => NavState::Servoing,
            },
        }
    }

    /// One control step.
    ///
    /// # Arguments
    /// `obs` — the current view (base frame); `odom_delta` — `[dx, dy, dyaw]`, the robot's
    /// measured motion since the previous step (m in the base frame at the mid-motion heading,
    /// rad), or `None` to take the previous command as the motion; `dt_s` — the time since the
    /// previous step (s; a negative or non-finite value counts as 0).
    ///
    /// # Returns
    /// The command, the state, the route and what happened. Without a goal, and once done,
    /// the command is zero and nothing happens.
    ///
    /// # Complexity
    /// One executor step (one or two servo steps); a localisation (descriptor search and
    /// verification of [`opg_retrieve::VERIFY_CANDIDATES`] candidates) and a route search
    /// (A*) when the run starts or re-localises.
    pub fn step(&mut self, obs: &Observation, odom_delta: Option<[f64; 3]>, dt_s: f64) -> NavStep {
        self.step_with_scan(obs, None, odom_delta, dt_s)
    }

    /// One control step with, when given, a panoramic wall scan of the same moment (base
    /// frame: bearings rad, ranges m; what a 2D scanner or a turned depth camera gives): as
    /// [`Navigator::step`], and the scan then corrects the executor's dead-reckoned pose
    /// ([`NavigatorConfig::structure_tracking`]; beyond the paper). Rays that are not finite
    /// are left out; a scan with too few returns, or one that does not fit the map's walls
    /// near the estimate, changes nothing.
    ///
    /// # Complexity
    /// As [`Navigator::step`], plus one alignment ([`StructureTracking::align`]).
    pub fn step_with_scan(
        &mut self,
        obs: &Observation,
        scan: Option<&StructureScan>,
        odom_delta: Option<[f64; 3]>,
        dt_s: f64,
    ) -> NavStep {
        let dt = if dt_s.is_finite() { dt_s.max(0.0) } else { 0.0 };
        let mut events = Vec::new();
        let Some(goal) = self.goal.filter(|_| !self.is_done()) else {
            return self.output(Twist::ZERO, None, events);
        };
        self.elapsed_s += dt;
        if self.run.is_none() && !self.begin(obs, scan, goal, &mut events) {
            return self.output(Twist::ZERO, None, events);
        }
        let Some(run) = self.run.as_mut() else {
            return self.output(Twist::ZERO, None, events);
        };
        let out = run.executor.step_with_motion(obs, dt, odom_delta);
        // The executor's pose is now that of this step's view and scan (it advanced by the
        // motion first), so the scan's correction applies to it as it stands.
        if let (Some(scan), Some(tracking)) = (scan, self.cfg.structure_tracking)
            && self.cfg.executor.dead_reckons()
            && let Some((xy, yaw, _)) = run.executor.pose_estimate()
            && let Some(a) = tracking.align(&self.graph.walls, scan, xy, yaw)
            && run
                .executor
                .correct_pose(a.position_xy_m, a.heading_rad, tracking.weight)
        {
            self.structure_fixes += 1;
        }
        let mut twist = out.twist;
        for ev in out.events {
            if self.is_done() {
                break;
            }
            self.handle(ev, obs, scan, goal, &mut events);
        }
        if self.is_done() {
            twist = Twist::ZERO;
        }
        self.output(twist, out.error_rms_rad, events)
    }

    /// Starts the run: localises (unknown start) and plans. Returns whether a route was
    /// handed to a new executor.
    fn begin(
        &mut self,
        obs: &Observation,
        scan: Option<&StructureScan>,
        goal: NavNodeId,
        events: &mut Vec<NavEvent>,
    ) -> bool {
        let (from, at_start) = match self.start {
            Start::At(n) => (n, true),
            Start::Unknown => {
                let candidates = self.candidates(obs, scan);
                if candidates.is_empty() {
                    // Held still; the next observation is tried, within the limit.
                    self.localisation_attempts += 1;
                    self.within_limit(
                        self.localisation_attempts,
                        |attempts| GiveUpReason::NotLocalised { attempts },
                        events,
                    );
                    return false;
                }
                let Some((fix, route)) = self.route_from(&candidates, goal) else {
                    let from = candidates[0].node;
                    self.give_up(GiveUpReason::NoRoute { from, to: goal }, events);
                    return false;
                };
                self.current = Some(fix.node);
                events.push(NavEvent::Localised { fix });
                let launched = self.launch(fix.node, route, false, events);
                if launched {
                    self.seed_pose(&fix);
                }
                return launched;
            }
        };
        self.current = Some(from);
        let route = match &self.given_route {
            Some(r) => r.clone(),
            None => match self.graph.router.route_avoiding(from, goal, &self.avoid) {
                Ok(r) => r.nodes,
                Err(_) => {
                    self.give_up(GiveUpReason::NoRoute { from, to: goal }, events);
                    return false;
                }
            },
        };
        self.launch(from, route, at_start, events)
    }

    /// Creates the executor for `route` (from `from`; the robot stands at it when `at_start`,
    /// else it is servoed to first).
    fn launch(
        &mut self,
        from: NavNodeId,
        route: Vec<NavNodeId>,
        at_start: bool,
        events: &mut Vec<NavEvent>,
    ) -> bool {
        let goal = route.last().copied().unwrap_or(from);
        let Some(t) = self
            .graph
            .targets_of(&plan_nodes(&route, at_start), self.blind_relays())
        else {
            self.give_up(GiveUpReason::NoRoute { from, to: goal }, events);
            return false;
        };
        // The configuration was validated and the targets end in the final one: this cannot
        // fail, but an error still ends the run rather than the process.
        let Ok(mut executor) = RouteExecutor::new(t.targets, self.cfg.executor) else {
            self.give_up(GiveUpReason::NoRoute { from, to: goal }, events);
            return false;
        };
        if at_start {
            executor.set_origin(
                self.graph
                    .snapshot(from)
                    .map(|s| self.graph.target(from, s, TargetKind::Relay)),
            );
        }
        self.run = Some(Run {
            executor,
            targets: t.ids,
        });
        events.push(NavEvent::Planned {
            route,
            skipped: t.skipped,
        });
        true
    }

    /// Whether routes get blind relays ([`RouteExecutor::is_blind`]): under range-aided
    /// execution with dead reckoning. The bearing-only law (the paper's) skips the nodes it
    /// cannot servo to.
    fn blind_relays(&self) -> bool {
        self.cfg.executor.dead_reckons()
    }

    /// The localiser's candidates for `obs`, best first (none when it cannot answer): by its
    /// objects when their verification places the robot, else, with
    /// [`NavigatorConfig::structure_localisation`] and a scan, by the objects and the walls.
    fn candidates(&self, obs: &Observation, scan: Option<&StructureScan>) -> Vec<NodeMatch> {
        let k = self.cfg.localize_top_k;
        let by_objects = self.graph.localizer.localize(obs, k).unwrap_or_default();
        let Some(scan) = scan.filter(|_| self.cfg.structure_localisation) else {
            return by_objects;
        };
        if by_objects.first().is_some_and(|m| m.offset_xy_m.is_some()) {
            return by_objects;
        }
        match self
            .graph
            .localizer
            .localize_with_structure(obs, Some(scan), k)
        {
            Ok(with_walls) if !with_walls.is_empty() => with_walls,
            _ => by_objects,
        }
    }

    /// Re-localisation candidates that agree with the executor's dead-reckoned pose
    /// (range-aided execution, beyond the paper), when it has one no older than its
    /// `range_aid.dead_reckoning_m`: those within [`RELOCALISE_AGREE_M`] of it, best first,
    /// then the `localize_top_k` servoable nodes nearest the estimate (score 0), nearest first.
    /// Without an estimate, `candidates` as they are; and none when the localiser found none
    /// (a blank view — a covered camera, a place the map never saw — confirms no estimate, and
    /// the failed re-localisation counts toward `max_relocalisations`).
    fn agreeing(&self, candidates: Vec<NodeMatch>) -> Vec<NodeMatch> {
        if candidates.is_empty() {
            return candidates;
        }
        let Some(run) = &self.run else {
            return candidates;
        };
        let Some(aid) = self.cfg.executor.range_aid else {
            return candidates;
        };
        let Some((xy, yaw, since)) = run.executor.pose_estimate() else {
            return candidates;
        };
        if since > aid.dead_reckoning_m {
            return candidates;
        }
        let dist = |n: NavNodeId| {
            self.graph
                .map_position(n)
                .map_or(f64::INFINITY, |p| (p[0] - xy[0]).hypot(p[1] - xy[1]))
        };
        let mut out: Vec<NodeMatch> = candidates
            .iter()
            .filter(|m| dist(m.node) <= RELOCALISE_AGREE_M)
            .copied()
            .collect();
        // Then the servoable nodes nearest the estimate, nearest first (ties by id).
        let mut by_distance: Vec<(f64, NavNodeId)> = self
            .graph
            .graph
            .path
            .nodes
            .iter()
            .map(|n| n.id)
            .filter(|&n| self.graph.snapshot(n).is_some())
            .map(|n| (dist(n), n))
            .filter(|(d, _)| d.is_finite())
            .collect();
        by_distance.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        for (_, node) in by_distance.into_iter().take(self.cfg.localize_top_k) {
            if !out.iter().any(|m| m.node == node) {
                out.push(NodeMatch {
                    node,
                    score: 0.0,
                    heading_rad: yaw,
                    offset_xy_m: None,
                    inliers: 0,
                });
            }
        }
        if out.is_empty() { candidates } else { out }
    }

    /// The first candidate with a route to `goal` around the avoided edges, and the route.
    fn route_from(
        &self,
        candidates: &[NodeMatch],
        goal: NavNodeId,
    ) -> Option<(NodeMatch, Vec<NavNodeId>)> {
        candidates.iter().find_map(|m| {
            let r = self
                .graph
                .router
                .route_avoiding(m.node, goal, &self.avoid)
                .ok()?;
            Some((*m, r.nodes))
        })
    }

    fn give_up(&mut self, reason: GiveUpReason, events: &mut Vec<NavEvent>) {
        self.gave_up = Some(reason);
        events.push(NavEvent::GaveUp { reason });
    }

    /// Acts on one executor event of a step on `obs`.
    fn handle(
        &mut self,
        ev: ExecutorEvent,
        obs: &Observation,
        scan: Option<&StructureScan>,
        goal: NavNodeId,
        events: &mut Vec<NavEvent>,
    ) {
        let Some(run) = self.run.as_ref() else {
            return;
        };
        let len = run.targets.len();
        let node_at = |i: usize| run.targets[i.min(len - 1)];
        let kind_at = |i: usize| {
            if i + 1 >= len {
                TargetKind::Final
            } else {
                TargetKind::Relay
            }
        };
        match ev {
            ExecutorEvent::ReachedRelay { target_index } => {
                let node = node_at(target_index);
                self.current = Some(node);
                events.push(NavEvent::PassedRelay { node });
            }
            ExecutorEvent::Arrived => {
                let node = node_at(len - 1);
                self.current = Some(node);
                self.arrived = true;
                events.push(NavEvent::Arrived { node });
            }
            ExecutorEvent::LostMatches { target_index } => events.push(NavEvent::LostSight {
                node: node_at(target_index),
            }),
            ExecutorEvent::Reacquired { target_index } => events.push(NavEvent::Reacquired {
                node: node_at(target_index),
            }),
            ExecutorEvent::NeedRelocalise { target_index } => {
                let (node, kind) = (node_at(target_index), kind_at(target_index));
                let rest = run.targets[target_index.min(len - 1)..].to_vec();
                events.push(NavEvent::Lost { node, kind });
                if !self.count_relocalisation(events) {
                    return;
                }
                // Re-localise on this view and re-plan to the goal; without an answer (or a
                // route), try the rest of the current route again.
                if !self.relocalise(obs, scan, goal, events) {
                    self.replan(rest, events);
                }
            }
            ExecutorEvent::Stopped(reason) => {
                let i = run.executor.target_index();
                let (node, kind) = (node_at(i), kind_at(i));
                events.push(NavEvent::TimedOut { node, kind, reason });
                // An edge that timed out (the robot stuck against furniture, or servoing to a
                // node it cannot see well) is given up like a lost one: re-localise and
                // re-plan around it, within the same limit. The route's timeout ends the run.
                let StopReason::EdgeTimeout { .. } = reason else {
                    self.give_up(GiveUpReason::Timeout { detail: reason }, events);
                    return;
                };
                if !self.count_relocalisation(events) {
                    return;
                }
                if let Some(from) = self.current.filter(|&f| f != node) {
                    self.avoid.insert((from.min(node), from.max(node)));
                }
                if !self.relocalise(obs, scan, goal, events) {
                    self.give_up(GiveUpReason::Timeout { detail: reason }, events);
                }
            }
        }
    }

    /// Counts a re-localisation; gives up (and returns false) past the limit.
    fn count_relocalisation(&mut self, events: &mut Vec<NavEvent>) -> bool {
        self.relocalisations += 1;
        self.within_limit(
            self.relocalisations,
            |relocalisations| GiveUpReason::RelocalisationLimit { relocalisations },
            events,
        )
    }

    /// Whether `count` is within [`NavigatorConfig::max_relocalisations`]; past it, gives up
    /// with `reason(count)`.
    fn within_limit(
        &mut self,
        count: u32,
        reason: fn(u32) -> GiveUpReason,
        events: &mut Vec<NavEvent>,
    ) -> bool {
        if count > self.cfg.max_relocalisations {
            self.give_up(reason(count), events);
            return false;
        }
        true
    }

    /// Localises `obs` and re-plans from the node found (servoed to first: the robot is near
    /// it, not at it). Returns whether it did.
    fn relocalise(
        &mut self,
        obs: &Observation,
        scan: Option<&StructureScan>,
        goal: NavNodeId,
        events: &mut Vec<NavEvent>,
    ) -> bool {
        let candidates = self.candidates(obs, scan);
        let candidates = self.agreeing(candidates);
        let Some((fix, route)) = self.route_from(&candidates, goal) else {
            return false;
        };
        self.current = Some(fix.node);
        events.push(NavEvent::Relocalised {
            fix,
            relocalisations: self.relocalisations,
        });
        let replanned = self.replan(route, events);
        if replanned {
            self.seed_pose(&fix);
        }
        replanned
    }

    /// Hands a verified localisation's placement of the robot (node position + offset, and
    /// heading; map frame) to the executor as its pose estimate when it has none
    /// ([`RouteExecutor::seed_pose`]; range-aided execution, beyond the paper). A
    /// descriptor-only match (no offset) places nothing.
    fn seed_pose(&mut self, fix: &NodeMatch) {
        let (Some(offset), Some(node_xy)) = (fix.offset_xy_m, self.graph.map_position(fix.node))
        else {
            return;
        };
        if let Some(run) = self.run.as_mut() {
            run.executor.seed_pose(
                [node_xy[0] + offset[0], node_xy[1] + offset[1]],
                fix.heading_rad,
            );
        }
    }

    /// Hands `route` to the executor; its first node is servoed to first (a node
    /// re-localised at, or the target lost).
    fn replan(&mut self, route: Vec<NavNodeId>, events: &mut Vec<NavEvent>) -> bool {
        let Some(t) = self
            .graph
            .targets_of(&plan_nodes(&route, false), self.blind_relays())
        else {
            return false;
        };
        let Some(run) = self.run.as_mut() else {
            return false;
        };
        if run.executor.replan(t.targets).is_err() {
            return false;
        }
        run.targets = t.ids;
        events.push(NavEvent::Replanned {
            route,
            skipped: t.skipped,
        });
        true
    }

    fn output(&self, twist: Twist, error_rms_rad: Option<f64>, events: Vec<NavEvent>) -> NavStep {
        NavStep {
            twist,
            state: self.state(),
            current_node: self.current,
            route: self.targets().to_vec(),
            target_index: self.target_index(),
            error_rms_rad,
            events,
        }
    }
}

/// The nodes handed to [`PreparedGraph::targets_of`] for `route`: as is when the robot stands
/// at its first node (a one-node route doubled, so that its node is servoed to), else with the
/// first node doubled (it is a target: the robot is near it, not at it).
fn plan_nodes(route: &[NavNodeId], at_start: bool) -> Vec<NavNodeId> {
    match route.first() {
        Some(&first) if !at_start || route.len() == 1 => std::iter::once(first)
            .chain(route.iter().copied())
            .collect(),
        _ => route.to_vec(),
    }
}
