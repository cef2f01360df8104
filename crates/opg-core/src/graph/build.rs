//! The build pipeline (design.md §4.1–§4.3): a mapped scene (`MapResult`) → object scene graph
//! (paper §III-B) → traversability navigation graph (§III-C) → an [`ObjectPathGraph`] ready to
//! save. `opg build` calls it after mapping a recording or loading a fused file;
//! [`build_graph_with`] takes the hooks ([`Hooks`]) a binding passes.

use super::{GraphMeta, InvalidGraph, ObjectPathGraph};
use crate::fused::FusedFile;
use crate::hooks::{HookError, Hooks};
use crate::mapping::MapResult;
use crate::path_graph::{PathGraphConfig, PathGraphError, build_path_graph};
use crate::scene_graph::{
    GeometricRelationLabeler, PriorRoomLabeler, RelationLabeler, RoomLabeler, SceneGraphConfig,
    SceneGraphError, build_scene_graph_with,
};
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
    SceneGraph(SceneGraphError),
    /// The path graph could not be built.
    #[error("path graph: {0}")]
    PathGraph(#[from] PathGraphError),
    /// A hook failed (the error names the hook and what it was asked); nothing was built.
    #[error(transparent)]
    Hook(#[from] HookError),
    /// The result breaks a rule of the graph file (a bug in a stage: reported, not saved).
    #[error("the built graph is invalid: {0}")]
    Invalid(#[from] InvalidGraph),
}

impl From<SceneGraphError> for BuildError {
    /// A hook's failure keeps its own variant ([`BuildError::Hook`]), untouched.
    fn from(e: SceneGraphError) -> Self {
        match e {
            SceneGraphError::Hook(h) => BuildError::Hook(h),
            e => BuildError::SceneGraph(e),
        }
    }
}

/// The stage being run, for progress reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BuildStage {
    /// Occupancy, rooms, doorways, objects, relations.
    SceneGraph,
    /// Navigation nodes, edges, snapshots, goals.
    PathGraph,
}

/// What a graph is built from: the mapped scene and its provenance (kept in [`GraphMeta`]).
#[derive(Clone, Copy, Debug)]
pub struct BuildInput<'a> {
    /// The mapper's output (fused objects, structure points, per-frame visibility).
    pub map: &'a MapResult,
    /// The recording (or fused file) it came from, as the caller names it.
    pub source: &'a str,
    /// The mapper configuration used, as JSON (`"{}"` when unknown).
    pub mapper_config_json: &'a str,
}

impl<'a> From<&'a FusedFile> for BuildInput<'a> {
    fn from(f: &'a FusedFile) -> Self {
        BuildInput {
            map: &f.result,
            source: &f.source,
            mapper_config_json: &f.mapper_config_json,
        }
    }
}

/// Builds the object–path graph of a mapped scene with the default hooks and a progress
/// callback: [`build_graph_with`] with [`Hooks::default`] and `progress`.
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
    let input = BuildInput {
        map,
        source,
        mapper_config_json,
    };
    build_stages(input, cfg, &Hooks::default(), progress)
}

/// Builds the object–path graph of a mapped scene (paper §III-B, §III-C): the scene graph
/// with the hooks' labelers, then the navigation graph, then the file's rules.
///
/// # Arguments
/// - `input`: the map and its provenance (a [`FusedFile`] converts).
/// - `cfg`: both stages' settings (stored in the graph as JSON).
/// - `hooks`: the room and relation labelers (defaults where `None`) and the progress
///   callback.
///
/// # Returns
/// A validated graph: the same input, configuration and (deterministic) hooks give the same
/// graph (byte-identical file) at any thread count.
///
/// # Errors
/// A stage's error, or [`BuildError::Hook`] with the first hook failure (rooms in id order,
/// then object pairs in order): no graph is returned, so nothing can be saved.
pub fn build_graph_with(
    input: BuildInput<'_>,
    cfg: &BuildConfig,
    hooks: &Hooks,
) -> Result<ObjectPathGraph, BuildError> {
    build_stages(input, cfg, hooks, &|stage| {
        if let Some(p) = &hooks.progress {
            p(stage);
        }
    })
}

/// The pipeline behind [`build_graph`] and [`build_graph_with`].
fn build_stages(
    input: BuildInput<'_>,
    cfg: &BuildConfig,
    hooks: &Hooks,
    progress: &dyn Fn(BuildStage),
) -> Result<ObjectPathGraph, BuildError> {
    let map = input.map;
    progress(BuildStage::SceneGraph);
    let geometric = GeometricRelationLabeler::from_config(&cfg.scene_graph.objects);
    let bundled;
    let room_labeler: &dyn RoomLabeler = match &hooks.room_labeler {
        Some(l) => l.as_ref(),
        None => {
            bundled = PriorRoomLabeler::bundled();
            &bundled
        }
    };
    let relation_labeler: &dyn RelationLabeler = match &hooks.relation_labeler {
        Some(l) => l.as_ref(),
        None => &geometric,
    };
    let scene = build_scene_graph_with(map, &cfg.scene_graph, room_labeler, relation_labeler)?;
    progress(BuildStage::PathGraph);
    let path = build_path_graph(&scene, map, &cfg.path_graph)?;
    let graph = ObjectPathGraph {
        meta: GraphMeta {
            source: input.source.into(),
            mapper_config_json: input.mapper_config_json.into(),
            build_config_json: serde_json::to_string(cfg).expect("configs serialise"),
        },
        scene,
        path,
    };
    graph.validate()?;
    Ok(graph)
}
