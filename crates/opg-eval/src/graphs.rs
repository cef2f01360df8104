//! The object–path graph of a mapped run, built as `opg build` builds it, and per-scene seeds:
//! what the navigation experiments (E3–E6) share.

use crate::{EvalError, SceneRun};
use opg_core::graph::ObjectPathGraph;
use opg_core::graph::build::{BuildConfig, build_graph};

/// The object–path graph of `run` (scene graph + path graph, default configuration, the path
/// graph seeded with `seed`): what `opg build` writes for the run's recording.
pub fn graph_of_run(run: &SceneRun, seed: u64) -> Result<ObjectPathGraph, EvalError> {
    let mut cfg = BuildConfig::default();
    cfg.path_graph.seed = seed;
    let mapper_json = serde_json::to_string(&run.mapper_config).expect("config serialises");
    build_graph(&run.map, &run.name, &mapper_json, &cfg, &|_| ()).map_err(|e| {
        EvalError::Simulation {
            scene: run.name.clone(),
            message: format!("graph build: {e}"),
        }
    })
}

/// A scene's name as a seed component (FNV-1a), so that an experiment's draws for a scene do
/// not depend on which other scenes run.
pub fn name_seed(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    })
}
