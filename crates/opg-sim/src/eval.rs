//! `opg eval`: the frame of the evaluation harness (docs/evaluation.md). The experiments fill it
//! as their issues land; until then it says which are pending and reports no figure.

use crate::world::Scene;
use serde::Serialize;
use std::path::PathBuf;

/// Every experiment key of `report.json`, in report order, with the part of the design that
/// implements it.
pub const EXPERIMENTS: &[(&str, &str)] = &[
    ("mapping", "open-vocabulary 3D object mapping (design §4.1)"),
    ("scene_graph", "object scene graph (design §4.2)"),
    (
        "path_graph",
        "traversability navigation graph (design §4.3)",
    ),
    ("E1", "object query (design §4.6)"),
    ("E2", "object navigation (design §4.5–4.6)"),
    ("E3", "node retrieval (design §4.4)"),
    ("E4", "edge navigation (design §4.5)"),
    ("E5", "route navigation (design §4.5)"),
    ("E6", "ablations"),
];

/// What to evaluate.
#[derive(Clone, Debug, Default)]
pub struct EvalOptions {
    /// Subset of [`EXPERIMENTS`] keys (empty = all).
    pub only: Vec<String>,
    /// Scene files (empty = the default set).
    pub scenes: Vec<PathBuf>,
    /// Folder for `report.json` and `report.md`.
    pub out: Option<PathBuf>,
    /// Seed.
    pub seed: u64,
}

/// An experiment that cannot run yet.
#[derive(Clone, Debug, Serialize)]
pub struct Pending {
    /// Its key.
    pub key: String,
    /// What it needs.
    pub needs: String,
}

/// The report: figures of the experiments that ran (none yet) and the ones pending.
#[derive(Clone, Debug, Serialize)]
pub struct EvalReport {
    /// Seed.
    pub seed: u64,
    /// Sensor condition.
    pub condition: String,
    /// Scenes.
    pub scenes: Vec<String>,
    /// Experiments that ran.
    pub ran: Vec<String>,
    /// Experiments asked for that are not implemented yet.
    pub pending: Vec<Pending>,
}

impl EvalReport {
    /// Plain text for the terminal.
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "opg eval — seed {}, condition {}, scenes: {}\n",
            self.seed,
            self.condition,
            self.scenes.join(", ")
        );
        if self.ran.is_empty() {
            s.push_str("Nothing to evaluate yet: no experiment is implemented in this build.\n");
        }
        for p in &self.pending {
            s.push_str(&format!("  {:<12} pending — needs {}\n", p.key, p.needs));
        }
        s
    }
}

/// Why the evaluation could not run.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// `--only` names no experiment.
    #[error("eval: unknown experiment {0:?}; known: {known}", known = EXPERIMENTS.iter().map(|e| e.0).collect::<Vec<_>>().join(", "))]
    UnknownExperiment(String),
    /// A scene file is bad.
    #[error(transparent)]
    Scene(#[from] crate::world::SceneError),
    /// The report could not be written.
    #[error("eval: writing {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
}

/// The default scenes: the fixture, 5 generated apartments and the imported ProcTHOR house.
pub fn default_scene_names() -> Vec<String> {
    let mut v = vec!["fixture:apartment".to_string()];
    v.extend((1..=5).map(|s| format!("generated:seed={}", 100 + s)));
    v.push("procthor:procthor_746".into());
    v
}

/// Runs the selected experiments.
pub fn run(opts: &EvalOptions) -> Result<EvalReport, EvalError> {
    for k in &opts.only {
        if !EXPERIMENTS.iter().any(|e| e.0.eq_ignore_ascii_case(k)) {
            return Err(EvalError::UnknownExperiment(k.clone()));
        }
    }
    let scenes = if opts.scenes.is_empty() {
        default_scene_names()
    } else {
        let mut names = Vec::new();
        for p in &opts.scenes {
            names.push(Scene::load(p)?.name);
        }
        names
    };
    let pending = EXPERIMENTS
        .iter()
        .filter(|e| opts.only.is_empty() || opts.only.iter().any(|k| k.eq_ignore_ascii_case(e.0)))
        .map(|e| Pending {
            key: e.0.into(),
            needs: e.1.into(),
        })
        .collect();
    let report = EvalReport {
        seed: opts.seed,
        condition: "standard".into(),
        scenes,
        ran: Vec::new(),
        pending,
    };
    if let Some(dir) = &opts.out {
        let io = |p: &std::path::Path, source| EvalError::Io {
            path: p.display().to_string(),
            source,
        };
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        let json = dir.join("report.json");
        let mut bytes = serde_json::to_vec_pretty(&report).expect("report serialises");
        bytes.push(b'\n');
        opg_core::fsutil::write_atomic(&json, &bytes).map_err(|e| io(&json, e))?;
        let md = dir.join("report.md");
        let text = format!("# opg evaluation\n\n```\n{}```\n", report.to_text());
        opg_core::fsutil::write_atomic(&md, text.as_bytes()).map_err(|e| io(&md, e))?;
    }
    Ok(report)
}
