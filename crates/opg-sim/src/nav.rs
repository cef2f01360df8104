//! Closed-loop route navigation in the simulator (issue 7; evaluation.md E4, E5; paper
//! §III-D.3, design.md §4.5): a [`SimRobot`] senses the world through the standard sensor model
//! at its control rate, a [`RouteExecutor`] servoes it from node snapshot to node snapshot of an
//! object–path graph, and lost matches end in re-localisation ([`Localizer`]) and a new route
//! ([`Router`]).
//!
//! Frames: the graph lives in the map (odometry) frame of the recording it was built from,
//! which drifts from the world frame; a [`FrameAlignment`] carries node positions into the world
//! so that "at a node" means where the map's node is in the world. Snapshot bearings stay in
//! the map frame: the servo law uses bearing *differences* only (opg-servo's module docs), so
//! the robot needs no heading in either frame.

use crate::frames::FrameAlignment;
use crate::robot::{Kinematics, RobotConfig, RobotError, SimRobot, sense};
use crate::sensors::{DetectionConfig, FeatureModel, Occluders, SensorConfig, SensorError};
use crate::trajectory::FreeGrid;
use crate::world::Scene;
use opg_core::NavNodeId;
use opg_core::geometry::Pose2;
use opg_core::graph::ObjectPathGraph;
use opg_core::route::{RouteError, Router};
use opg_retrieve::{DescriptorConfig, IndexConfig, Localizer, RetrieveError};
use opg_servo::{
    Drive, ExecutorConfig, ExecutorEvent, MIN_MATCHES, RouteExecutor, RouteTarget, ServoConfig,
    ServoError, Snapshot, StopReason, TargetKind,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::collections::BTreeSet;

/// Radius of the simulated base (m): the clearance of the free-space grid it collides with,
/// the path graph's default traversability clearance.
pub const ROBOT_RADIUS_M: f64 = 0.2;

/// Resolution of the collision grid (m).
pub const COLLISION_GRID_M: f64 = 0.05;

/// A transition counts as a success when it ends this close to its node's true position (m;
/// evaluation.md E5).
pub const NODE_SUCCESS_RADIUS_M: f64 = 0.3;

/// Why a navigation run could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum NavError {
    /// The sensor configuration or the feature model is bad.
    #[error("nav: sensors: {0}")]
    Sensors(#[from] SensorError),
    /// The robot configuration or start is bad.
    #[error("nav: robot: {0}")]
    Robot(#[from] RobotError),
    /// The executor configuration or a route is bad.
    #[error("nav: servo: {0}")]
    Servo(#[from] ServoError),
    /// Routing failed.
    #[error("nav: route: {0}")]
    Route(#[from] RouteError),
    /// The localiser could not be built.
    #[error("nav: localiser: {0}")]
    Localizer(#[from] RetrieveError),
    /// The route asked for is empty.
    #[error("nav: the route has no nodes")]
    EmptyRoute,
    /// A route node is not in the graph.
    #[error("nav: node {node} is not in the graph ({nodes} nodes, ids 0..{nodes})")]
    UnknownNode {
        /// The id given.
        node: NavNodeId,
        /// Nodes in the graph.
        nodes: usize,
    },
    /// The goal's snapshot cannot be servoed to.
    #[error(
        "nav: goal node {node} has {usable} usable snapshot keypoints (distinctive, at least \
         {min_range_m} m away); the servo law needs {MIN_MATCHES}"
    )]
    GoalNotServoable {
        /// The goal.
        node: NavNodeId,
        /// Its usable keypoints.
        usable: usize,
        /// The servo's `min_goal_range_m`.
        min_range_m: f64,
    },
}

/// The world as the robot senses it: the scene, what blocks sight, the instance features (the
/// ones the recording's map was built from) and the free space it collides with.
#[derive(Clone, Debug)]
pub struct NavWorld<'a> {
    scene: &'a Scene,
    occluders: Occluders,
    features: FeatureModel,
    grid: FreeGrid,
    /// The detection model the robot senses with (standard noise by default; E4 narrows its
    /// field of view).
    pub detection: DetectionConfig,
}

impl<'a> NavWorld<'a> {
    /// The world of `scene` sensed with `sensors`; `world_seed` draws the instance features as
    /// [`crate::record::SensedWorld::new`] does, so it must be the seed of the recording the
    /// graph was built from for the robot's features to match the map's.
    ///
    /// # Complexity
    /// O(objects · d + cells).
    pub fn new(
        scene: &'a Scene,
        sensors: &SensorConfig,
        world_seed: u64,
    ) -> Result<NavWorld<'a>, NavError> {
        let sensed = crate::record::SensedWorld::new(scene, sensors, world_seed)?;
        Ok(NavWorld {
            scene,
            occluders: Occluders::from_scene(scene, &sensors.occlusion),
            features: sensed.features().clone(),
            grid: FreeGrid::from_scene(scene, ROBOT_RADIUS_M, COLLISION_GRID_M),
            detection: sensors.detection.clone(),
        })
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        self.scene
    }

    /// The collision grid.
    pub fn grid(&self) -> &FreeGrid {
        &self.grid
    }

    /// Whether `p` (world, m) is a free cell of the collision grid.
    pub fn is_free(&self, p: [f64; 2]) -> bool {
        self.grid
            .cell_of(p)
            .is_some_and(|(c, r)| self.grid.is_free(c, r))
    }

    /// `p` itself when free, else the centre of the nearest free cell (a node whose true
    /// position lies in the grid's clearance margin is started from beside it).
    pub fn free_near(&self, p: [f64; 2]) -> [f64; 2] {
        if self.is_free(p) {
            return p;
        }
        self.grid
            .nearest_free(p)
            .map_or(p, |(c, r)| self.grid.center(c, r))
    }

    /// What the robot sees from `pose` (base frame), with this world's detection model.
    pub fn sense(&self, pose: Pose2, rng: &mut ChaCha8Rng) -> opg_core::observation::Observation {
        sense(
            self.scene,
            &self.occluders,
            &self.features,
            pose,
            &self.detection,
            rng,
        )
    }
}

/// Keypoints of `snapshot` the servo law uses: distinctive ones not nearer the node than
/// `cfg.min_goal_range_m` (opg-servo drops those).
pub fn usable_keypoints(snapshot: &Snapshot, cfg: &ServoConfig) -> usize {
    snapshot
        .keypoints()
        .iter()
        .enumerate()
        .filter(|(i, k)| {
            snapshot.is_distinctive(*i) && k.range_m.is_none_or(|r| r >= cfg.min_goal_range_m)
        })
        .count()
}

/// A graph prepared for driving: router, localiser, each node's snapshot (when it can be
/// servoed to) and its true position.
#[derive(Clone, Debug)]
pub struct NavGraph<'g> {
    graph: &'g ObjectPathGraph,
    router: Router,
    localizer: Option<Localizer>,
    /// Localiser index → node.
    localizer_nodes: Vec<NavNodeId>,
    /// Per node: its snapshot when it has at least [`MIN_MATCHES`] usable keypoints.
    snapshots: Vec<Option<Snapshot>>,
    /// Per node: usable keypoints.
    usable: Vec<usize>,
    /// Per node: its position in the world frame.
    true_xy_m: Vec<[f64; 2]>,
    aligned: bool,
}

impl<'g> NavGraph<'g> {
    /// Prepares `graph`; `alignment` carries its map frame into the world (`None`: map = world
    /// is assumed).
    ///
    /// # Complexity
    /// O(nodes · snapshot · d) (the localiser's descriptors).
    pub fn new(
        graph: &'g ObjectPathGraph,
        alignment: Option<&FrameAlignment>,
        servo: &ServoConfig,
    ) -> Result<NavGraph<'g>, NavError> {
        let router = Router::new(&graph.path)?;
        let dim = graph.scene.feature_dim as usize;
        let mut localizer = None;
        let mut localizer_nodes = Vec::new();
        let mut snapshots = Vec::with_capacity(graph.path.nodes.len());
        let mut usable = Vec::with_capacity(graph.path.nodes.len());
        let mut true_xy_m = Vec::with_capacity(graph.path.nodes.len());
        for node in &graph.path.nodes {
            let p = node.position_xy_m;
            true_xy_m.push(match alignment {
                Some(a) => {
                    let w = a.to_world(&Pose2::new(p[0], p[1], 0.0));
                    [w.x_m, w.y_m]
                }
                None => p,
            });
            let snap = Snapshot::new(node.snapshot.clone(), &servo.matching).ok();
            let n = snap.as_ref().map_or(0, |s| usable_keypoints(s, servo));
            usable.push(n);
            snapshots.push(snap.filter(|_| n >= MIN_MATCHES));
            if node.snapshot.is_empty() || dim == 0 {
                continue;
            }
            if localizer.is_none() {
                localizer = Some(Localizer::new(
                    dim,
                    DescriptorConfig::default(),
                    IndexConfig::default(),
                )?);
            }
            if let Some(loc) = localizer.as_mut()
                && loc.add_node(&node.snapshot).is_ok()
            {
                localizer_nodes.push(node.id);
            }
        }
        Ok(NavGraph {
            graph,
            router,
            localizer,
            localizer_nodes,
            snapshots,
            usable,
            true_xy_m,
            aligned: alignment.is_some(),
        })
    }

    /// The graph.
    pub fn graph(&self) -> &ObjectPathGraph {
        self.graph
    }

    /// The router.
    pub fn router(&self) -> &Router {
        &self.router
    }

    /// Whether node positions were carried into the world through a frame alignment.
    pub fn aligned(&self) -> bool {
        self.aligned
    }

    /// The world position of `node` (m).
    pub fn true_position(&self, node: NavNodeId) -> Option<[f64; 2]> {
        self.true_xy_m.get(node.index()).copied()
    }

    /// The position of `node` in the graph's (map) frame (m), the frame of its snapshot's
    /// bearings.
    pub fn map_position(&self, node: NavNodeId) -> Option<[f64; 2]> {
        self.graph
            .path
            .nodes
            .get(node.index())
            .map(|n| n.position_xy_m)
    }

    /// The snapshot of `node` when it can be servoed to.
    pub fn snapshot(&self, node: NavNodeId) -> Option<&Snapshot> {
        self.snapshots.get(node.index())?.as_ref()
    }

    /// Usable keypoints of `node`'s snapshot ([`usable_keypoints`]).
    pub fn usable_keypoints(&self, node: NavNodeId) -> usize {
        self.usable.get(node.index()).copied().unwrap_or(0)
    }

    /// The length of a node sequence along the graph's straight edges (map frame, m).
    pub fn path_length_m(&self, nodes: &[NavNodeId]) -> f64 {
        let pos = |n: &NavNodeId| {
            self.graph
                .path
                .nodes
                .get(n.index())
                .map(|n| n.position_xy_m)
        };
        nodes
            .windows(2)
            .filter_map(|w| Some((pos(&w[0])?, pos(&w[1])?)))
            .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
            .sum()
    }

    /// The best node for an observation (paper §III-D.2), when the localiser answers.
    pub fn localize(&self, obs: &opg_core::observation::Observation) -> Option<NavNodeId> {
        let m = self.localizer.as_ref()?.localize(obs, 1).ok()?;
        self.localizer_nodes.get(m.first()?.node).copied()
    }
}

/// Settings of a navigation run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NavConfig {
    /// The robot (kinematics, rate, limits, odometry).
    pub robot: RobotConfig,
    /// The route executor (its `drive` is set from the robot's kinematics).
    pub executor: ExecutorConfig,
    /// Re-localisations allowed before the run gives up.
    pub max_relocalisations: u32,
}

impl Default for NavConfig {
    fn default() -> Self {
        NavConfig {
            robot: RobotConfig::default(),
            // Range-aided (opg-servo's `position`): the map's snapshots carry ranges and the
            // simulated robot observes them; see E5 in the README for the bearing-only figures.
            executor: ExecutorConfig {
                range_aid: Some(opg_servo::RangeAid::default()),
                ..ExecutorConfig::default()
            },
            max_relocalisations: 4,
        }
    }
}

/// How a transition ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TransitionEnd {
    /// The executor reached the node (passed a relay, stopped at it, or arrived).
    Reached,
    /// Matches were lost; the robot re-localised and re-planned from here.
    Abandoned,
    /// A timeout or the re-localisation limit ended the run first.
    NotReached,
}

/// One servoed edge: from the previous node (or the start) to `node`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Transition {
    /// The node servoed to.
    pub node: NavNodeId,
    /// Relay or final.
    pub kind: TargetKind,
    /// How it ended.
    pub end: TransitionEnd,
    /// Distance from the robot's true position to the node's true position when the
    /// transition ended (m); `None` for a transition never started.
    pub end_error_m: Option<f64>,
    /// Time spent on it (s).
    pub time_s: f64,
}

impl Transition {
    /// Whether it was reached within [`NODE_SUCCESS_RADIUS_M`] of the node's true position.
    pub fn success(&self) -> bool {
        self.end == TransitionEnd::Reached
            && self.end_error_m.is_some_and(|e| e <= NODE_SUCCESS_RADIUS_M)
    }
}

/// Why a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "reason")]
pub enum NavStop {
    /// The final node was reached.
    Arrived,
    /// An edge or the route took too long.
    Timeout {
        /// The executor's reason.
        detail: StopReason,
    },
    /// More re-localisations than [`NavConfig::max_relocalisations`].
    RelocalisationLimit {
        /// Re-localisations made.
        relocalisations: u32,
    },
}

/// What a run did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NavOutcome {
    /// The route asked for.
    pub route: Vec<NavNodeId>,
    /// Whether the final node was reached.
    pub reached: bool,
    /// Why the run ended.
    pub stop: NavStop,
    /// Every transition attempted, in order (after a re-plan, the new route's), then those of
    /// the route left when the run stopped.
    pub transitions: Vec<Transition>,
    /// Relay nodes driven past without servoing: their snapshots have fewer than
    /// [`MIN_MATCHES`] usable keypoints.
    pub skipped_relays: Vec<NavNodeId>,
    /// Distance from the end pose to the goal's true position (m).
    pub final_error_m: f64,
    /// Distance driven (true, m).
    pub driven_length_m: f64,
    /// The asked route's length on the graph (m).
    pub graph_path_length_m: f64,
    /// Simulated time (s).
    pub time_s: f64,
    /// Control steps.
    pub steps: usize,
    /// Re-localisations (each followed by a re-plan).
    pub relocalisations: u32,
    /// Steps whose commanded translation was blocked by an obstacle.
    pub blocked_steps: usize,
    /// The true poses, start first.
    #[serde(skip)]
    pub path: Vec<Pose2>,
}

impl NavOutcome {
    /// Driven length / graph path length (`None` for a zero-length route).
    pub fn path_length_ratio(&self) -> Option<f64> {
        (self.graph_path_length_m > 0.0).then(|| self.driven_length_m / self.graph_path_length_m)
    }
}

/// SplitMix64 of a seed and a stream: independent generators from one seed.
pub fn mix_seed(seed: u64, stream: u64) -> u64 {
    let mut z = seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The executor targets of a route (`nodes`, start first, at least two): every node after the
/// first that can be servoed to (relays, the last final); relays without a usable snapshot go
/// to `skipped`.
fn targets_of(
    nav: &NavGraph<'_>,
    nodes: &[NavNodeId],
    skipped: &mut Vec<NavNodeId>,
) -> Result<(Vec<RouteTarget>, Vec<NavNodeId>), NavError> {
    let Some((&goal, rest)) = nodes.split_last() else {
        return Err(NavError::EmptyRoute);
    };
    // The first node is where the robot starts (or was localised): not a target of its own.
    let rest = rest.get(1..).unwrap_or(&[]);
    let mut targets = Vec::new();
    let mut ids = Vec::new();
    for &n in rest {
        match nav.snapshot(n) {
            Some(s) => {
                targets.push(RouteTarget {
                    snapshot: s.clone(),
                    kind: TargetKind::Relay,
                    position_xy_m: nav.map_position(n),
                });
                ids.push(n);
            }
            None => skipped.push(n),
        }
    }
    let snapshot = nav
        .snapshot(goal)
        .ok_or(NavError::GoalNotServoable {
            node: goal,
            usable: nav.usable_keypoints(goal),
            min_range_m: ExecutorConfig::default().servo.min_goal_range_m,
        })?
        .clone();
    targets.push(RouteTarget {
        snapshot,
        kind: TargetKind::Final,
        position_xy_m: nav.map_position(goal),
    });
    ids.push(goal);
    Ok((targets, ids))
}

fn kind_of(index: usize, len: usize) -> TargetKind {
    if index + 1 == len {
        TargetKind::Final
    } else {
        TargetKind::Relay
    }
}

/// Drives `route` in the simulator (module docs).
///
/// # Arguments
/// `world` — what the robot senses and collides with; `nav` — the prepared graph; `route` —
/// node ids, start first (consecutive nodes joined by edges, e.g. a [`Router`] route; a single
/// node servoes to it from its own position); `cfg` — robot and executor settings; `seed` —
/// draws the start heading, the sensor noise and the odometry errors.
///
/// The robot starts at the first node's true position (the nearest free cell if that is in an
/// obstacle's clearance) with a random heading; each later node's snapshot is the goal of one
/// transition (relays for intermediate nodes, final for the last). On
/// [`ExecutorEvent::NeedRelocalise`], and on an edge timeout, the current observation is
/// localised, the route re-planned from the node found (which becomes the first target) to the
/// goal, and the executor given the new route; at most `cfg.max_relocalisations` times in all.
/// An edge that timed out is avoided by later re-plans where another route exists. The
/// executor dead-reckons with the robot's odometry increments and the nodes' map positions.
///
/// # Returns
/// The outcome, or an error when the route or the settings are bad or the goal's snapshot has
/// too few usable keypoints.
///
/// # Complexity
/// O(steps · (objects · occluders + snapshot · observation)); steps ≤ the executor's route
/// timeout × the control rate.
pub fn drive_route(
    world: &NavWorld<'_>,
    nav: &NavGraph<'_>,
    route: &[NavNodeId],
    cfg: &NavConfig,
    seed: u64,
) -> Result<NavOutcome, NavError> {
    drive_route_impl(world, nav, route, None, cfg, seed)
}

/// Drives `route` from a given true pose (E2: the robot starts anywhere, localises, and servoes
/// to the node it found first): as [`drive_route`], except that the robot starts at `start`
/// (world frame) and the route's first node is a target of its own (a relay, or the final node
/// of a one-node route) instead of the place the robot stands.
///
/// # Complexity
/// As [`drive_route`].
pub fn drive_route_from(
    world: &NavWorld<'_>,
    nav: &NavGraph<'_>,
    route: &[NavNodeId],
    start: Pose2,
    cfg: &NavConfig,
    seed: u64,
) -> Result<NavOutcome, NavError> {
    drive_route_impl(world, nav, route, Some(start), cfg, seed)
}

fn drive_route_impl(
    world: &NavWorld<'_>,
    nav: &NavGraph<'_>,
    route: &[NavNodeId],
    start_pose: Option<Pose2>,
    cfg: &NavConfig,
    seed: u64,
) -> Result<NavOutcome, NavError> {
    let nodes = nav.graph.path.nodes.len();
    for &n in route {
        if n.index() >= nodes {
            return Err(NavError::UnknownNode { node: n, nodes });
        }
    }
    let (&start_node, _) = route.split_first().ok_or(NavError::EmptyRoute)?;
    let goal = *route.last().ok_or(NavError::EmptyRoute)?;
    let mut skipped = Vec::new();
    // A one-node route servoes to its node; a route from a given pose servoes to its first
    // node too (the leading copy stands for where the robot is).
    let planned: Vec<NavNodeId> = if route.len() == 1 || start_pose.is_some() {
        std::iter::once(start_node)
            .chain(route.iter().copied())
            .collect()
    } else {
        route.to_vec()
    };
    let (targets, mut target_ids) = targets_of(nav, &planned, &mut skipped)?;
    let mut exec_cfg = cfg.executor;
    exec_cfg.drive = match cfg.robot.kinematics {
        Kinematics::Holonomic => Drive::Holonomic,
        Kinematics::Unicycle => Drive::Unicycle,
    };
    let mut executor = RouteExecutor::new(targets, exec_cfg)?;
    if start_pose.is_none() {
        // The robot starts at the route's first node: its snapshot anchors dead reckoning.
        executor.set_origin(nav.snapshot(start_node).map(|s| RouteTarget {
            snapshot: s.clone(),
            kind: TargetKind::Relay,
            position_xy_m: nav.map_position(start_node),
        }));
    }

    let start = match start_pose {
        Some(p) => p,
        None => {
            let mut heading_rng = ChaCha8Rng::seed_from_u64(mix_seed(seed, 3));
            let yaw = heading_rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
            let xy = world.free_near(nav.true_position(start_node).unwrap_or([0.0, 0.0]));
            Pose2::new(xy[0], xy[1], yaw)
        }
    };
    let mut robot = SimRobot::new(start, cfg.robot.clone(), mix_seed(seed, 2))?;
    let mut sense_rng = ChaCha8Rng::seed_from_u64(mix_seed(seed, 1));
    let dt = robot.dt_s();

    let error_to = |pose: Pose2, node: NavNodeId| {
        nav.true_position(node)
            .map_or(f64::INFINITY, |p| (pose.x_m - p[0]).hypot(pose.y_m - p[1]))
    };
    let mut transitions: Vec<Transition> = Vec::new();
    // The node the current edge starts from (the last one reached, localised or started at),
    // and the edges given up on for a timeout: re-plans route around them.
    let mut from_node = start_node;
    let mut avoid: BTreeSet<(NavNodeId, NavNodeId)> = BTreeSet::new();
    let mut transition_start_s = 0.0;
    let mut relocalisations = 0u32;
    let mut blocked_steps = 0usize;
    let mut steps = 0usize;
    let mut stop = None;
    // Ends transition `index` of the current route at `pose`.
    let end = |transitions: &mut Vec<Transition>,
               ids: &[NavNodeId],
               index: usize,
               how: TransitionEnd,
               pose: Pose2,
               time_s: f64| {
        let node = ids[index];
        transitions.push(Transition {
            node,
            kind: kind_of(index, ids.len()),
            end: how,
            end_error_m: Some(error_to(pose, node)),
            time_s,
        });
    };
    // A guard above the executor's own route timeout, should a configuration disable it.
    let max_steps = ((exec_cfg.route_timeout_s / dt).ceil() as usize).saturating_add(10);
    // The odometry increment of the last robot step (what the executor dead-reckons with).
    let mut motion = [0.0; 3];
    while stop.is_none() && steps < max_steps {
        let pose = robot.truth();
        let obs = world.sense(pose, &mut sense_rng);
        let out = executor.step_with_motion(&obs, dt, Some(motion));
        let now = executor.elapsed_s();
        for ev in &out.events {
            let spent = now - transition_start_s;
            match *ev {
                ExecutorEvent::ReachedRelay { target_index } => {
                    from_node = target_ids[target_index];
                    end(
                        &mut transitions,
                        &target_ids,
                        target_index,
                        TransitionEnd::Reached,
                        pose,
                        spent,
                    );
                }
                ExecutorEvent::Arrived => {
                    let last = target_ids.len() - 1;
                    end(
                        &mut transitions,
                        &target_ids,
                        last,
                        TransitionEnd::Reached,
                        pose,
                        spent,
                    );
                    stop = Some(NavStop::Arrived);
                }
                ExecutorEvent::Stopped(reason) => {
                    let i = executor.target_index().min(target_ids.len() - 1);
                    end(
                        &mut transitions,
                        &target_ids,
                        i,
                        TransitionEnd::NotReached,
                        pose,
                        spent,
                    );
                    // An edge that timed out (the robot stuck against furniture, or servoing
                    // to a node it cannot see well) is given up like a lost one: re-localise
                    // and re-plan, within the same limit. The route's own timeout ends the run.
                    let StopReason::EdgeTimeout { .. } = reason else {
                        stop = Some(NavStop::Timeout { detail: reason });
                        continue;
                    };
                    relocalisations += 1;
                    if relocalisations > cfg.max_relocalisations {
                        stop = Some(NavStop::Timeout { detail: reason });
                        continue;
                    }
                    let blocked = target_ids[i];
                    if blocked != from_node {
                        avoid.insert((from_node.min(blocked), from_node.max(blocked)));
                    }
                    let replanned = nav.localize(&obs).and_then(|found| {
                        let mut nodes = nav.router.route_avoiding(found, goal, &avoid).ok()?.nodes;
                        nodes.insert(0, found);
                        from_node = found;
                        targets_of(nav, &nodes, &mut skipped).ok()
                    });
                    let Some((t, ids)) = replanned else {
                        stop = Some(NavStop::Timeout { detail: reason });
                        continue;
                    };
                    executor.replan(t)?;
                    target_ids = ids;
                }
                ExecutorEvent::NeedRelocalise { target_index } => {
                    end(
                        &mut transitions,
                        &target_ids,
                        target_index,
                        TransitionEnd::Abandoned,
                        pose,
                        spent,
                    );
                    relocalisations += 1;
                    if relocalisations > cfg.max_relocalisations {
                        stop = Some(NavStop::RelocalisationLimit { relocalisations });
                        continue;
                    }
                    // Re-localise on this view and re-plan to the goal; without an answer (or
                    // a route), try the rest of the current route again.
                    let replanned = nav.localize(&obs).and_then(|found| {
                        let mut nodes = nav.router.route_avoiding(found, goal, &avoid).ok()?.nodes;
                        // The node found is servoed to first: the robot is near it, not at it.
                        nodes.insert(0, found);
                        from_node = found;
                        targets_of(nav, &nodes, &mut skipped).ok()
                    });
                    let (t, ids) = match replanned {
                        Some(v) => v,
                        None => {
                            let mut nodes = vec![target_ids[target_index]];
                            nodes.extend_from_slice(&target_ids[target_index..]);
                            targets_of(nav, &nodes, &mut skipped)?
                        }
                    };
                    executor.replan(t)?;
                    target_ids = ids;
                }
                ExecutorEvent::LostMatches { .. } | ExecutorEvent::Reacquired { .. } => continue,
            }
            transition_start_s = now;
        }
        if stop.is_some() {
            break;
        }
        let odom_before = robot.odometry();
        let blocked = robot.step(&out.twist, Some(world.grid())).blocked;
        motion = odometry_increment(odom_before, robot.odometry());
        if blocked {
            blocked_steps += 1;
        }
        steps += 1;
    }
    let stop = match stop {
        Some(s) => s,
        None => {
            // The step guard: the current transition ends unreached here.
            let i = executor.target_index().min(target_ids.len() - 1);
            let spent = executor.elapsed_s() - transition_start_s;
            end(
                &mut transitions,
                &target_ids,
                i,
                TransitionEnd::NotReached,
                robot.truth(),
                spent,
            );
            NavStop::Timeout {
                detail: StopReason::RouteTimeout {
                    elapsed_s: executor.elapsed_s(),
                },
            }
        }
    };
    // The transitions of the route left when the run stopped short: never started.
    if stop != NavStop::Arrived {
        let len = target_ids.len();
        for (i, &node) in target_ids
            .iter()
            .enumerate()
            .skip(executor.target_index() + 1)
        {
            transitions.push(Transition {
                node,
                kind: kind_of(i, len),
                end: TransitionEnd::NotReached,
                end_error_m: None,
                time_s: 0.0,
            });
        }
    }
    Ok(NavOutcome {
        route: route.to_vec(),
        reached: stop == NavStop::Arrived,
        stop,
        transitions,
        skipped_relays: skipped,
        final_error_m: error_to(robot.truth(), goal),
        driven_length_m: robot.driven_length_m(),
        graph_path_length_m: nav.path_length_m(route),
        time_s: executor.elapsed_s(),
        steps,
        relocalisations,
        blocked_steps,
        path: robot.path().to_vec(),
    })
}

/// The motion from odometry pose `a` to `b` as [`RouteExecutor::step_with_motion`] takes it:
/// the translation in the base frame at the mid-motion heading, and the heading change.
fn odometry_increment(a: Pose2, b: Pose2) -> [f64; 3] {
    let dyaw = opg_core::geometry::wrap_angle(b.yaw_rad - a.yaw_rad);
    let (s, c) = (a.yaw_rad + dyaw / 2.0).sin_cos();
    let (dx, dy) = (b.x_m - a.x_m, b.y_m - a.y_m);
    [c * dx + s * dy, -s * dx + c * dy, dyaw]
}

/// What one servo run to a single snapshot did (E4).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ServoRun {
    /// Whether the executor arrived (converged and confirmed).
    pub converged: bool,
    /// Distance from the end pose to the goal's true position (m).
    pub final_error_m: f64,
    /// Distance from the start to the goal's true position (m).
    pub start_error_m: f64,
    /// Simulated time (s).
    pub time_s: f64,
    /// Distance driven (m).
    pub driven_length_m: f64,
}

/// Servoes from `start` (world pose) to one snapshot whose place is `goal_xy_m` (world, m),
/// until arrival or the executor's edge timeout.
///
/// # Arguments
/// `seed` — the sensor noise and odometry errors (the start pose is the caller's).
///
/// # Complexity
/// As [`drive_route`] for one edge.
pub fn servo_to(
    world: &NavWorld<'_>,
    snapshot: Snapshot,
    goal_xy_m: [f64; 2],
    start: Pose2,
    cfg: &NavConfig,
    seed: u64,
) -> Result<ServoRun, NavError> {
    let mut exec_cfg = cfg.executor;
    exec_cfg.drive = match cfg.robot.kinematics {
        Kinematics::Holonomic => Drive::Holonomic,
        Kinematics::Unicycle => Drive::Unicycle,
    };
    let mut executor = RouteExecutor::new(
        vec![RouteTarget {
            snapshot,
            kind: TargetKind::Final,
            position_xy_m: None,
        }],
        exec_cfg,
    )?;
    let mut robot = SimRobot::new(start, cfg.robot.clone(), mix_seed(seed, 2))?;
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(seed, 1));
    let dt = robot.dt_s();
    let max_steps = ((exec_cfg.edge_timeout_s.min(exec_cfg.route_timeout_s) / dt).ceil() as usize)
        .saturating_add(10);
    let mut steps = 0;
    while !executor.is_done() && steps < max_steps {
        let obs = world.sense(robot.truth(), &mut rng);
        let out = executor.step(&obs, dt);
        if out
            .events
            .iter()
            .any(|e| matches!(e, ExecutorEvent::NeedRelocalise { .. }))
        {
            // One snapshot, nothing to re-plan to: the run ends where it is.
            break;
        }
        robot.step(&out.twist, Some(world.grid()));
        steps += 1;
    }
    let dist = |p: Pose2| (p.x_m - goal_xy_m[0]).hypot(p.y_m - goal_xy_m[1]);
    Ok(ServoRun {
        converged: executor.state() == opg_servo::ExecutorState::Arrived,
        final_error_m: dist(robot.truth()),
        start_error_m: dist(start),
        time_s: executor.elapsed_s(),
        driven_length_m: robot.driven_length_m(),
    })
}
