//! The build pipeline (design.md §4.1–§4.3): a mapped scene (`MapResult`) → object scene graph
//! (paper §III-B) → traversability navigation graph (§III-C) → an [`ObjectPathGraph`] ready to
//! save. `opg build` calls it after mapping a recording or loading a fused file.

use super::{GraphMeta, InvalidGraph, ObjectPathGraph};
use crate::mapping::MapResult;
use crate::path_graph::{PathGraphConfig, PathGraphError, build_path_graph};
use crate::scene_graph::{SceneGraphConfig, SceneGraphError, build_scene_graph};
use serde::{Deserialize, Serialize};

/// Settings of both graph stages (`opg build --config FILE` reads this as JSON; missing fields
/// keep their defaults, unknown ones are refused).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BuildConfig {
    /// The object scene graph (rooms, doorways, supporters, relations).
    pub scene_graph: SceneGraphConfig,
    /// The navigation graph (nodes, edges, snapshots).
    pub path_graph: PathGraphConfig,
}

/// Which stage failed, and why.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    /// The scene graph could not be built.
    #[error("scene graph: {0}")]
    SceneGraph(#[from] SceneGraphError),
    /// The path graph could not be built.
    #[error("path graph: {0}")]
    PathGraph(#[from] PathGraphError),
    /// The result breaks a rule of the graph file (a bug in a stage: reported, not saved).
    #[error("the built graph is invalid: {0}")]
    Invalid(#[from] InvalidGraph),
}

/// The stage being run, for progress reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BuildStage {
    /// Occupancy, rooms, doorways, objects, relations.
    SceneGraph,
    /// Navigation nodes, edges, snapshots, goals.
    PathGraph,
}

/// Builds the object–path graph of a mapped scene.
///
/// # Arguments
/// - `map`: the mapper's output (fused objects, structure points, per-frame visibility).
/// - `source`, `mapper_config_json`: provenance kept in [`GraphMeta`].
/// - `cfg`: both stages' settings (stored in the graph as JSON).
/// - `progress`: called as each stage starts.
///
/// # Returns
/// A validated graph: the same input and configuration give the same graph (byte-identical
/// file) at any thread count.
pub fn build_graph(
    map: &MapResult,
    source: &str,
    mapper_config_json: &str,
    cfg: &BuildConfig,
    progress: &dyn Fn(BuildStage),
) -> Result<ObjectPathGraph, BuildError> {
    progress(BuildStage::SceneGraph);
    let scene = build_scene_graph(map, &cfg.scene_graph)?;
    progress(BuildStage::PathGraph);
    let path = build_path_graph(&scene, map, &cfg.path_graph)?;
    let graph = ObjectPathGraph {
        meta: GraphMeta {
            source: source.into(),
            mapper_config_json: mapper_config_json.into(),
            build_config_json: serde_json::to_string(cfg).expect("configs serialise"),
        },
        scene,
        path,
    };
    graph.validate()?;
    Ok(graph)
}
