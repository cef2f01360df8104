//! `opg sim nav`'s set-up as library code (issue 15, item 2): load the scene, the graph and
//! the recording it was built from, align the graph's map frame with the world, take the
//! recording's sensors and seed, check the nodes asked for, and drive a route between them —
//! so that the command line keeps argument parsing and printing only.

use super::{NavConfig, NavError, NavGraph, NavOutcome, NavWorld, drive_route};
use crate::frames::FrameAlignment;
use crate::sensors::SensorConfig;
use crate::world::{Scene, SceneError};
use opg_core::NavNodeId;
use opg_core::geometry::Pose2;
use opg_core::graph::ObjectPathGraph;
use opg_core::route::{Route, RouteError};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Why `opg sim nav` could not run.
#[derive(Debug, thiserror::Error)]
pub enum SimNavError {
    /// The scene file could not be read.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The graph file could not be read (the message names the file).
    #[error("{0}")]
    Graph(String),
    /// The recording could not be read.
    #[error("reading the recording {path}: {message}")]
    Recording {
        /// The recording.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A node asked for is not in the graph.
    #[error("{flag} {id}: no such node in {graph} (it has {nodes} nav nodes, ids 0..{nodes})")]
    NoSuchNode {
        /// The option that named it (`--from`, `--to`).
        flag: String,
        /// The id given.
        id: u32,
        /// The graph file.
        graph: String,
        /// Nodes in the graph.
        nodes: usize,
    },
    /// No route between the nodes.
    #[error("routing on {graph}: {source}")]
    Route {
        /// The graph file.
        graph: String,
        /// Why.
        source: RouteError,
    },
    /// Sensing, preparing the graph or driving failed.
    #[error("{context}: {source}")]
    Nav {
        /// What was being done.
        context: String,
        /// Why it failed.
        source: NavError,
    },
}

/// A scene, a graph of it and what aligns the two, ready to drive routes on.
#[derive(Clone, Debug)]
pub struct SimNav {
    /// The scene file.
    pub scene_path: PathBuf,
    /// The scene.
    pub scene: Scene,
    /// The graph file.
    pub graph_path: PathBuf,
    /// The graph.
    pub graph: Arc<ObjectPathGraph>,
    /// The recording used, when one was given or the graph's source names an existing file.
    pub recording: Option<PathBuf>,
    /// Map (odometry) → world, from the recording's truth poses.
    pub alignment: Option<FrameAlignment>,
    /// The seed the recording's instance features were drawn with (0 without a recording).
    pub world_seed: u64,
    /// The recording's sensors (the standard condition without one).
    pub sensors: SensorConfig,
    /// What the user should know: a graph of another scene, no recording, unreadable sensors.
    pub notes: Vec<String>,
}

/// What a drive did.
#[derive(Clone, Debug)]
pub struct SimNavRun {
    /// The route planned (A*).
    pub route: Route,
    /// The outcome.
    pub outcome: NavOutcome,
    /// Whether node positions were carried into the world.
    pub aligned: bool,
}

impl SimNav {
    /// Loads `scene` and `graph`, and `recording` (default: the graph's source when that
    /// names an existing file): its frames align map and world, its seed and sensors give the
    /// objects' features.
    ///
    /// # Errors
    /// A file that cannot be read, named.
    pub fn load(
        scene: &Path,
        graph: &Path,
        recording: Option<&Path>,
    ) -> Result<SimNav, SimNavError> {
        let scene_data = Scene::load(scene)?;
        // The graph's error names the file and what is wrong in one message.
        let (graph_data, _) =
            ObjectPathGraph::load_with_limit(graph, opg_core::container::DEFAULT_MAX_FILE_BYTES)
                .map_err(|e| SimNavError::Graph(e.to_string()))?;
        let mut notes = Vec::new();
        if !graph_data.meta.source.is_empty() && graph_data.meta.source != scene_data.name {
            notes.push(format!(
                "the graph's source is {:?} but the scene is {:?}: node positions may not match the scene",
                graph_data.meta.source, scene_data.name
            ));
        }
        let recording = recording.map(Path::to_path_buf).or_else(|| {
            let p = PathBuf::from(&graph_data.meta.source);
            p.is_file().then_some(p)
        });
        let (alignment, world_seed, sensors) = match &recording {
            Some(p) => {
                let rec =
                    opg_core::recording::read_recording(p).map_err(|e| SimNavError::Recording {
                        path: p.clone(),
                        message: e.to_string(),
                    })?;
                let sensors = serde_json::from_str::<SensorConfig>(&rec.meta.sensor_config_json)
                    .unwrap_or_else(|e| {
                        notes.push(format!(
                            "{}: sensor configuration unreadable ({e}); the standard condition is used",
                            p.display()
                        ));
                        SensorConfig::default()
                    });
                let alignment = FrameAlignment::new(&rec.frames);
                if alignment.is_none() {
                    notes.push(format!(
                        "{} has no truth poses: map = world is assumed",
                        p.display()
                    ));
                }
                (alignment, rec.meta.seed, sensors)
            }
            None => {
                notes.push(
                    "no recording (give --recording): map = world is assumed and the objects' features are drawn with seed 0".into(),
                );
                (None, 0, SensorConfig::default())
            }
        };
        Ok(SimNav {
            scene_path: scene.to_path_buf(),
            scene: scene_data,
            graph_path: graph.to_path_buf(),
            graph: Arc::new(graph_data),
            recording,
            alignment,
            world_seed,
            sensors,
            notes,
        })
    }

    /// `id` when it is a node of the graph; else an error naming `flag` (`--from`, `--to`).
    pub fn check_node(&self, flag: &str, id: u32) -> Result<NavNodeId, SimNavError> {
        let nodes = self.graph.path.nodes.len();
        if (id as usize) < nodes {
            Ok(NavNodeId(id))
        } else {
            Err(SimNavError::NoSuchNode {
                flag: flag.into(),
                id,
                graph: self.graph_path.display().to_string(),
                nodes,
            })
        }
    }

    /// Drives the A* route from `from` to `to` ([`drive_route`]).
    ///
    /// # Errors
    /// An unknown node, no route, bad settings.
    pub fn run(
        &self,
        from: u32,
        to: u32,
        cfg: &NavConfig,
        seed: u64,
    ) -> Result<SimNavRun, SimNavError> {
        let (from, to) = (
            self.check_node("--from", from)?,
            self.check_node("--to", to)?,
        );
        let nav_err = |context: String| move |source| SimNavError::Nav { context, source };
        let world = NavWorld::new(&self.scene, &self.sensors, self.world_seed)
            .map_err(nav_err(format!("sensing {}", self.scene_path.display())))?;
        let nav = NavGraph::from_shared(
            self.graph.clone(),
            self.alignment.as_ref(),
            &cfg.navigator.executor.servo,
        )
        .map_err(nav_err(format!("preparing {}", self.graph_path.display())))?;
        let route = nav
            .router()
            .astar(from, to)
            .map_err(|source| SimNavError::Route {
                graph: self.graph_path.display().to_string(),
                source,
            })?;
        let outcome = drive_route(&world, &nav, &route.nodes, cfg, seed)
            .map_err(nav_err(format!("driving {from} → {to}")))?;
        Ok(SimNavRun {
            route,
            outcome,
            aligned: nav.aligned(),
        })
    }

    /// A world pose's position in the graph's (map) frame (m): where the graph is drawn.
    pub fn to_map(&self, p: &Pose2) -> [f64; 2] {
        match &self.alignment {
            Some(a) => {
                let q = a.to_odom(p);
                [q.x_m, q.y_m]
            }
            None => [p.x_m, p.y_m],
        }
    }
}
