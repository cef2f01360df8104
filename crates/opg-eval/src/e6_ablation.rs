//! E6, ablations (evaluation.md E6; the paper's ablation table): E2's episodes — the same
//! targets, queries, starts and seeds — re-run with one part of the system switched off:
//! - `without_room`, `without_supporter`, `without_relation`: the query ignores that level of
//!   the hierarchy ([`opg_core::query::QueryOptions`]); the answer, and so the goal node, may
//!   change;
//! - `without_weighting`: the servo law weighs every match alike (`ServoConfig::weighting`);
//! - `full`: the system as E2 runs it.
//!
//! With the range aid on (`NavConfig::default`), the executor heads for the range-fixed node
//! position and the servo law steers only when no fix is available, so the weighting changes
//! little. With the paper's bearing-only law (`opg eval --servo bearing-only`, seed 0) route
//! driving itself fails — full NSR 0.046, SPL 0.016; without weighting NSR 0.048, SPL 0.018 —
//! so the ablation shows nothing there either (README, E6).
//!
//! Each variant reports SPL (as E2) and NSR over its episodes' node transitions (as E5: ending
//! within 0.3 m of the node). A drive shared by two variants (same start, goal node and servo)
//! is made once; drives are deterministic, so sharing changes no figure.

use super::e2_objnav::{ObjectNavRuns, ObjectNavScore, Variant, mean_over, score};
use serde::Serialize;
use std::collections::BTreeMap;

/// One variant's figures: means over scenes, and per scene.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AblationScore {
    /// Mean NSR over scenes.
    pub nsr: f64,
    /// Mean SPL over scenes.
    pub spl: f64,
    /// Mean success rate over scenes.
    pub success: f64,
    /// Episodes whose query answered another object, all scenes.
    pub wrong_object: usize,
    /// Per scene.
    pub per_scene: BTreeMap<String, ObjectNavScore>,
}

/// E6 (`report.json` key `E6`, evaluation.md).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct E6Report {
    /// The full system.
    pub full: AblationScore,
    /// Without the room level.
    pub without_room: AblationScore,
    /// Without the supporter level.
    pub without_supporter: AblationScore,
    /// Without the relation's kind.
    pub without_relation: AblationScore,
    /// Servo without similarity weighting.
    pub without_weighting: AblationScore,
}

impl E6Report {
    /// The variants with their figures, in report order.
    pub fn rows(&self) -> [(Variant, &AblationScore); 5] {
        [
            (Variant::Full, &self.full),
            (Variant::WithoutRoom, &self.without_room),
            (Variant::WithoutSupporter, &self.without_supporter),
            (Variant::WithoutRelation, &self.without_relation),
            (Variant::WithoutWeighting, &self.without_weighting),
        ]
    }
}

fn ablation(runs: &ObjectNavRuns, v: Variant) -> AblationScore {
    let per_scene: BTreeMap<String, ObjectNavScore> = runs
        .episodes
        .get(&v)
        .map(|m| m.iter().map(|(k, e)| (k.clone(), score(e))).collect())
        .unwrap_or_default();
    AblationScore {
        nsr: mean_over(per_scene.values(), |s| s.nsr),
        spl: mean_over(per_scene.values(), |s| s.spl),
        success: mean_over(per_scene.values(), |s| s.success),
        wrong_object: per_scene.values().map(|s| s.wrong_object).sum(),
        per_scene,
    }
}

/// E6's report from episodes run with [`Variant::ALL`].
pub fn e6_report(runs: &ObjectNavRuns) -> E6Report {
    E6Report {
        full: ablation(runs, Variant::Full),
        without_room: ablation(runs, Variant::WithoutRoom),
        without_supporter: ablation(runs, Variant::WithoutSupporter),
        without_relation: ablation(runs, Variant::WithoutRelation),
        without_weighting: ablation(runs, Variant::WithoutWeighting),
    }
}

/// The E6 table of the text report.
pub fn e6_text(r: &E6Report) -> String {
    let mut s = String::from(
        "\nE6 ablations (E2's episodes with one part switched off; NSR over their node transitions)\n",
    );
    s.push_str(&format!(
        "{:<32} {:>6} {:>6} {:>7} {:>6}\n",
        "variant", "NSR", "SPL", "success", "wrong"
    ));
    for (v, a) in r.rows() {
        s.push_str(&format!(
            "{:<32} {:>6.3} {:>6.3} {:>7.3} {:>6}\n",
            v.key(),
            a.nsr,
            a.spl,
            a.success,
            a.wrong_object
        ));
    }
    s.push_str("  paper: full 0.88 / 0.42\n");
    s
}
