//! Closed-loop route navigation in the simulator (issue 7, issue 15; evaluation.md E2, E4, E5;
//! paper §III-D, design.md §4.5): a [`SimRobot`] senses the world through the standard sensor
//! model at its control rate and an [`opg_servo::Navigator`] — the same one a real robot runs:
//! the verified localiser, the router, the route executor and the re-localise / re-plan policy
//! — turns each observation and odometry delta into a command. The loop here is only
//! sense → `navigator.step` → `robot.step`, with the bookkeeping of what happened
//! ([`NavOutcome`]) against the simulator's truth.
//!
//! Frames: the graph lives in the map (odometry) frame of the recording it was built from,
//! which drifts from the world frame; a [`FrameAlignment`] carries node positions into the world
//! so that "at a node" means where the map's node is in the world. Snapshot bearings stay in
//! the map frame: the servo law uses bearing *differences* only (opg-servo's module docs), so
//! the robot needs no heading in either frame.

mod setup;

pub use setup::{SimNav, SimNavError, SimNavRun};

use crate::frames::FrameAlignment;
use crate::robot::{Kinematics, RobotConfig, RobotError, SimRobot, sense};
use crate::sensors::{
    DetectionConfig, FeatureModel, Occluders, SensorConfig, SensorError, StructureConfig,
    structure_scan,
};
use crate::trajectory::FreeGrid;
use crate::world::Scene;
use opg_core::NavNodeId;
use opg_core::geometry::{Pose2, odometry_increment};
use opg_core::graph::ObjectPathGraph;
use opg_core::route::{Goal, Router};
use opg_retrieve::GraphLocalizer;
use opg_retrieve::structure::{StructureRay, StructureScan};
use opg_servo::{
    Drive, ExecutorConfig, ExecutorEvent, GiveUpReason, NavEvent, Navigator, NavigatorConfig,
    NavigatorError, PreparedGraph, RouteExecutor, RouteTarget, ServoConfig, ServoError, Snapshot,
    StopReason, TargetKind,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::sync::Arc;

pub use opg_servo::usable_keypoints;

/// Rays of the navigating robot's wall scan ([`NavWorld::scan`]): every 3°, twice the
/// returns structure tracking uses ([`opg_servo::StructureTracking::max_points`] = 60), so
/// that some are left where rays find no wall within reach. Node retrieval's E3 scans 360
/// (1°); the tracker thins any scan to 60 returns, and 120 rays cost a third as much to cast.
pub const NAV_SCAN_RAYS: usize = 120;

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
    /// The executor configuration is bad (E4's single-snapshot runs).
    #[error("nav: servo: {0}")]
    Servo(#[from] ServoError),
    /// The navigator's graph, configuration, route or goal is bad.
    #[error("{0}")]
    Navigator(#[from] NavigatorError),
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
    /// The wall scanner's reach and depth noise ([`NavWorld::scan`]; the sensors' structure
    /// settings).
    pub structure: StructureConfig,
    /// Rays of a wall scan ([`NavWorld::scan`]; default [`NAV_SCAN_RAYS`]); 0 senses none,
    /// and the navigator then steers without structure tracking.
    pub scan_rays: usize,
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
            structure: sensors.structure,
            scan_rays: NAV_SCAN_RAYS,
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

    /// The panoramic wall scan from `pose` (base frame; [`structure_scan`] with this world's
    /// structure noise and [`NavWorld::scan_rays`] rays), or `None` without rays.
    pub fn scan(&self, pose: Pose2, rng: &mut ChaCha8Rng) -> Option<StructureScan> {
        (self.scan_rays > 0).then(|| StructureScan {
            rays: structure_scan(self.scene, pose, self.scan_rays, &self.structure, rng)
                .into_iter()
                .map(|(bearing_rad, range_m)| StructureRay {
                    bearing_rad,
                    range_m,
                })
                .collect(),
        })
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

/// A graph prepared for driving in the simulator: the [`PreparedGraph`] every navigator on it
/// shares (router, verified localiser, servoable snapshots) and each node's true position.
#[derive(Clone, Debug)]
pub struct NavGraph {
    prepared: Arc<PreparedGraph>,
    /// Per node: its position in the world frame.
    true_xy_m: Vec<[f64; 2]>,
    aligned: bool,
}

impl NavGraph {
    /// Prepares (a copy of) `graph` for navigators with `servo`'s snapshot matching;
    /// `alignment` carries its map frame into the world (`None`: map = world is assumed).
    ///
    /// # Complexity
    /// O(nodes · snapshot · d) (the localiser's descriptors).
    pub fn new(
        graph: &ObjectPathGraph,
        alignment: Option<&FrameAlignment>,
        servo: &ServoConfig,
    ) -> Result<NavGraph, NavError> {
        NavGraph::from_shared(Arc::new(graph.clone()), alignment, servo)
    }

    /// As [`NavGraph::new`], on a shared graph (no copy).
    pub fn from_shared(
        graph: Arc<ObjectPathGraph>,
        alignment: Option<&FrameAlignment>,
        servo: &ServoConfig,
    ) -> Result<NavGraph, NavError> {
        let true_xy_m = graph
            .path
            .nodes
            .iter()
            .map(|node| {
                let p = node.position_xy_m;
                match alignment {
                    Some(a) => {
                        let w = a.to_world(&Pose2::new(p[0], p[1], 0.0));
                        [w.x_m, w.y_m]
                    }
                    None => p,
                }
            })
            .collect();
        Ok(NavGraph {
            prepared: Arc::new(PreparedGraph::new(graph, servo)?),
            true_xy_m,
            aligned: alignment.is_some(),
        })
    }

    /// The prepared graph navigators share.
    pub fn prepared(&self) -> &Arc<PreparedGraph> {
        &self.prepared
    }

    /// The graph.
    pub fn graph(&self) -> &ObjectPathGraph {
        self.prepared.graph()
    }

    /// The router.
    pub fn router(&self) -> &Router {
        self.prepared.router()
    }

    /// The verified localiser every navigator on this graph uses.
    pub fn localizer(&self) -> &GraphLocalizer {
        self.prepared.localizer()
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
        self.prepared.map_position(node)
    }

    /// The snapshot of `node` when it can be servoed to.
    pub fn snapshot(&self, node: NavNodeId) -> Option<&Snapshot> {
        self.prepared.snapshot(node)
    }

    /// Usable keypoints of `node`'s snapshot ([`usable_keypoints`]).
    pub fn usable_keypoints(&self, node: NavNodeId) -> usize {
        self.prepared.usable_keypoints(node)
    }

    /// The length of a node sequence along the graph's straight edges (map frame, m).
    pub fn path_length_m(&self, nodes: &[NavNodeId]) -> f64 {
        self.prepared.path_length_m(nodes)
    }

    /// A navigator on this graph with `cfg`'s navigator settings, its command kind set from
    /// the robot's kinematics.
    ///
    /// # Errors
    /// An invalid configuration, or one with other snapshot matching than the graph was
    /// prepared with.
    pub fn navigator(&self, cfg: &NavConfig) -> Result<Navigator, NavError> {
        let mut ncfg = cfg.navigator;
        ncfg.executor = executor_config(cfg);
        Ok(Navigator::with_prepared(self.prepared.clone(), ncfg)?)
    }
}

/// Settings of a navigation run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct NavConfig {
    /// The robot (kinematics, rate, limits, odometry).
    pub robot: RobotConfig,
    /// The navigator (its executor's `drive` is set from the robot's kinematics). Default:
    /// range-aided ([`NavigatorConfig::default`]); see E5 in the README for the bearing-only
    /// figures.
    pub navigator: NavigatorConfig,
}

/// `cfg`'s executor settings with the command kind of the robot's kinematics.
fn executor_config(cfg: &NavConfig) -> ExecutorConfig {
    let mut exec = cfg.navigator.executor;
    exec.drive = match cfg.robot.kinematics {
        Kinematics::Holonomic => Drive::Holonomic,
        Kinematics::Unicycle => Drive::Unicycle,
    };
    exec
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
    /// More re-localisations than [`NavigatorConfig::max_relocalisations`].
    RelocalisationLimit {
        /// Re-localisations made.
        relocalisations: u32,
    },
    /// The start observation could not be localised (a robot started anywhere).
    NotLocalised {
        /// Attempts made.
        attempts: u32,
    },
    /// No route from the start node to the goal.
    NoRoute {
        /// The start node.
        from: NavNodeId,
        /// The goal.
        to: NavNodeId,
    },
}

impl From<GiveUpReason> for NavStop {
    fn from(r: GiveUpReason) -> NavStop {
        match r {
            GiveUpReason::Timeout { detail } => NavStop::Timeout { detail },
            GiveUpReason::RelocalisationLimit { relocalisations } => {
                NavStop::RelocalisationLimit { relocalisations }
            }
            GiveUpReason::NotLocalised { attempts } => NavStop::NotLocalised { attempts },
            GiveUpReason::NoRoute { from, to } => NavStop::NoRoute { from, to },
        }
    }
}

/// What a run did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NavOutcome {
    /// The route asked for, or the first one planned from the node the start was localised
    /// at (empty when none was).
    pub route: Vec<NavNodeId>,
    /// Whether the final node was reached.
    pub reached: bool,
    /// Why the run ended.
    pub stop: NavStop,
    /// Every transition attempted, in order (after a re-plan, the new route's), then those of
    /// the route left when the run stopped.
    pub transitions: Vec<Transition>,
    /// Relay nodes driven past without servoing: their snapshots have fewer than
    /// [`opg_servo::MIN_MATCHES`] usable keypoints.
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
    /// Steps whose wall scan corrected the navigator's pose estimate (structure tracking;
    /// 0 without scans, [`NavWorld::scan_rays`] = 0).
    pub structure_fixes: u64,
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

/// The stream ([`mix_seed`]) of an episode seed that draws the sensor noise.
pub const SENSE_STREAM: u64 = 1;
/// The stream of an episode seed that draws the simulated robot's odometry errors.
pub const ODOMETRY_STREAM: u64 = 2;
/// The stream of an episode seed that draws [`drive_route`]'s start heading.
pub const HEADING_STREAM: u64 = 3;
/// The stream of an episode seed that draws the wall scan's depth noise ([`NavWorld::scan`]).
pub const SCAN_STREAM: u64 = 4;

/// SplitMix64 of a seed and a stream: independent generators from one seed.
pub fn mix_seed(seed: u64, stream: u64) -> u64 {
    let mut z = seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn kind_of(index: usize, len: usize) -> TargetKind {
    if index + 1 == len {
        TargetKind::Final
    } else {
        TargetKind::Relay
    }
}

/// Drives `route` in the simulator (module docs): the navigator follows it
/// ([`Navigator::follow_route`]) from its first node, where the robot starts.
///
/// # Arguments
/// `world` — what the robot senses and collides with; `nav` — the prepared graph; `route` —
/// node ids, start first (consecutive nodes joined by edges, e.g. a [`Router`] route; a single
/// node servoes to it from its own position); `cfg` — robot and navigator settings; `seed` —
/// draws the start heading, the sensor noise and the odometry errors.
///
/// The robot starts at the first node's true position (the nearest free cell if that is in an
/// obstacle's clearance) with a random heading; each later node's snapshot is the goal of one
/// transition (relays for intermediate nodes, final for the last). Lost matches and edge
/// timeouts re-localise and re-plan as the navigator decides.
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
    nav: &NavGraph,
    route: &[NavNodeId],
    cfg: &NavConfig,
    seed: u64,
) -> Result<NavOutcome, NavError> {
    let mut navigator = nav.navigator(cfg)?;
    navigator.follow_route(route)?;
    let start = route_start(world, nav, route, seed);
    drive_navigator(world, nav, navigator, start, &cfg.robot, seed)
}

/// Where [`drive_route`] starts the robot on `route` (true pose, world frame): the first
/// node's true position, or the nearest free cell if that is in an obstacle's clearance, with a
/// heading drawn from `seed`'s [`HEADING_STREAM`].
pub fn route_start(world: &NavWorld<'_>, nav: &NavGraph, route: &[NavNodeId], seed: u64) -> Pose2 {
    let start_node = route.first().copied().unwrap_or(NavNodeId(0));
    let mut heading_rng = ChaCha8Rng::seed_from_u64(mix_seed(seed, HEADING_STREAM));
    let yaw = heading_rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let xy = world.free_near(nav.true_position(start_node).unwrap_or([0.0, 0.0]));
    Pose2::new(xy[0], xy[1], yaw)
}

/// Drives to `goal` from the true pose `start` (world frame), the robot's node unknown (E2,
/// the demo: the robot starts anywhere): the navigator localises the first observation with
/// the verified localiser, plans from the node found and servoes to it first.
///
/// # Errors
/// An unknown goal, one whose snapshot cannot be servoed to, or bad settings. A start that
/// cannot be localised, or without a route, is an outcome ([`NavStop::NotLocalised`],
/// [`NavStop::NoRoute`]).
///
/// # Complexity
/// As [`drive_route`].
pub fn drive_to_goal(
    world: &NavWorld<'_>,
    nav: &NavGraph,
    goal: Goal,
    start: Pose2,
    cfg: &NavConfig,
    seed: u64,
) -> Result<NavOutcome, NavError> {
    let mut navigator = nav.navigator(cfg)?;
    navigator.set_goal(goal)?;
    drive_navigator(world, nav, navigator, start, &cfg.robot, seed)
}

/// The simulation loop: a robot (`robot` settings) at the true pose `start` senses `world`,
/// `navigator` (with its start and goal set) steps on each observation and the odometry
/// increment of the last robot step, the robot executes the twist; until the navigator is
/// done, or a guard above its route timeout. What happened is read from the navigator's
/// events and compared with the simulator's truth.
///
/// # Arguments
/// `seed` — the sensor noise (stream 1) and the odometry errors (stream 2).
///
/// # Errors
/// Bad robot settings or start.
///
/// # Complexity
/// As [`drive_route`].
pub fn drive_navigator(
    world: &NavWorld<'_>,
    nav: &NavGraph,
    mut navigator: Navigator,
    start: Pose2,
    robot_cfg: &RobotConfig,
    seed: u64,
) -> Result<NavOutcome, NavError> {
    let goal = navigator.goal();
    let mut robot = SimRobot::new(start, robot_cfg.clone(), mix_seed(seed, ODOMETRY_STREAM))?;
    let mut sense_rng = ChaCha8Rng::seed_from_u64(mix_seed(seed, SENSE_STREAM));
    let mut scan_rng = ChaCha8Rng::seed_from_u64(mix_seed(seed, SCAN_STREAM));
    let dt = robot.dt_s();
    let error_to = |pose: Pose2, node: NavNodeId| {
        nav.true_position(node)
            .map_or(f64::INFINITY, |p| (pose.x_m - p[0]).hypot(pose.y_m - p[1]))
    };
    let mut route = Vec::new();
    let mut skipped = Vec::new();
    let mut transitions: Vec<Transition> = Vec::new();
    let mut transition_start_s = 0.0;
    let mut blocked_steps = 0usize;
    let mut steps = 0usize;
    let mut stop = None;
    // A guard above the executor's own route timeout (should a configuration disable it),
    // with room for the failed start localisations the navigator allows.
    let ncfg = navigator.config();
    let max_steps = ((ncfg.executor.route_timeout_s / dt).ceil() as usize)
        .saturating_add(ncfg.max_relocalisations as usize)
        .saturating_add(11);
    // The odometry increment of the last robot step (what the executor dead-reckons with).
    let mut motion = [0.0; 3];
    while stop.is_none() && steps < max_steps {
        let pose = robot.truth();
        let obs = world.sense(pose, &mut sense_rng);
        // Cast only for a navigator that uses them (the scan stream is the scan's alone, so
        // skipping it changes no other draw).
        let scan = navigator
            .uses_scans()
            .then(|| world.scan(pose, &mut scan_rng))
            .flatten();
        let out = navigator.step_with_scan(&obs, scan.as_ref(), Some(motion), dt);
        let now = navigator.elapsed_s();
        for ev in out.events {
            // Ends a transition to `node` at this pose.
            let mut end = |node: NavNodeId, kind: TargetKind, how: TransitionEnd| {
                transitions.push(Transition {
                    node,
                    kind,
                    end: how,
                    end_error_m: Some(error_to(pose, node)),
                    time_s: now - transition_start_s,
                });
                transition_start_s = now;
            };
            match ev {
                NavEvent::Planned {
                    route: r,
                    skipped: s,
                } => {
                    route = r;
                    skipped.extend(s);
                }
                NavEvent::Replanned { skipped: s, .. } => skipped.extend(s),
                NavEvent::PassedRelay { node } => {
                    end(node, TargetKind::Relay, TransitionEnd::Reached);
                }
                NavEvent::Arrived { node } => {
                    end(node, TargetKind::Final, TransitionEnd::Reached);
                    stop = Some(NavStop::Arrived);
                }
                // Matches lost: re-localised and re-planned from here.
                NavEvent::Lost { node, kind } => end(node, kind, TransitionEnd::Abandoned),
                NavEvent::TimedOut { node, kind, .. } => {
                    end(node, kind, TransitionEnd::NotReached);
                }
                NavEvent::GaveUp { reason } => stop = Some(NavStop::from(reason)),
                NavEvent::Localised { .. }
                | NavEvent::LostSight { .. }
                | NavEvent::Reacquired { .. }
                | NavEvent::Relocalised { .. } => {}
            }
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
    let targets = navigator.targets();
    let index = navigator.target_index();
    let stop = match stop {
        Some(s) => s,
        None => {
            // The step guard: the current transition ends unreached here.
            if let Some(&node) = targets.get(index) {
                transitions.push(Transition {
                    node,
                    kind: kind_of(index, targets.len()),
                    end: TransitionEnd::NotReached,
                    end_error_m: Some(error_to(robot.truth(), node)),
                    time_s: navigator.elapsed_s() - transition_start_s,
                });
            }
            NavStop::Timeout {
                detail: StopReason::RouteTimeout {
                    elapsed_s: navigator.elapsed_s(),
                },
            }
        }
    };
    // The transitions of the route left when the run stopped short: never started.
    if stop != NavStop::Arrived {
        for (i, &node) in targets.iter().enumerate().skip(index + 1) {
            transitions.push(Transition {
                node,
                kind: kind_of(i, targets.len()),
                end: TransitionEnd::NotReached,
                end_error_m: None,
                time_s: 0.0,
            });
        }
    }
    Ok(NavOutcome {
        graph_path_length_m: nav.path_length_m(&route),
        route,
        reached: stop == NavStop::Arrived,
        stop,
        transitions,
        skipped_relays: skipped,
        final_error_m: goal.map_or(f64::INFINITY, |g| error_to(robot.truth(), g)),
        driven_length_m: robot.driven_length_m(),
        time_s: navigator.elapsed_s(),
        steps,
        relocalisations: navigator.relocalisations(),
        structure_fixes: navigator.structure_fixes(),
        blocked_steps,
        path: robot.path().to_vec(),
    })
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
    let exec_cfg = executor_config(cfg);
    let mut executor = RouteExecutor::new(
        vec![RouteTarget {
            snapshot,
            kind: TargetKind::Final,
            position_xy_m: None,
        }],
        exec_cfg,
    )?;
    let mut robot = SimRobot::new(start, cfg.robot.clone(), mix_seed(seed, ODOMETRY_STREAM))?;
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(seed, SENSE_STREAM));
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
