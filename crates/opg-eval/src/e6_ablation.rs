//! E6, ablations (evaluation.md E6; the paper's ablation table): E2's episodes — the same
//! targets, queries, starts and seeds — re-run with one part of the system removed, under both
//! servo laws (the range-aided executor, the top-level figures; the paper's bearing-only law,
//! `bearing_only`):
//! - `without_room`, `without_supporter`, `without_relation`: query switches, the retrieval
//!   ignores that level of the hierarchy ([`opg_core::query::QueryOptions`]) on the full graph;
//! - `graph_without_rooms`, `graph_without_supporters`, `graph_without_relations`: the part is
//!   removed from the object scene graph ([`ablated_scene`](super::e2_objnav::ablated_scene):
//!   no rooms / no supporter links / no relation edges) and the full retrieval answers on what
//!   is left, as a system built without that part would (issue 18, item 3). The navigation
//!   graph is unchanged, so only the answer, and so the goal node, may change;
//! - `without_weighting`: the servo law weighs every match alike (`ServoConfig::weighting`);
//! - `full`: the system as E2 runs it.
//!
//! With the range aid on, the executor heads for the range-fixed node position and the servo
//! law steers only when no fix is available, so the weighting changes little there; the
//! bearing-only rows show the law's own sensitivity.
//!
//! Each variant reports SPL (as E2) and NSR over its episodes' node transitions (as E5: ending
//! within 0.3 m of the node). A drive shared by two variants (same start, goal node and servo)
//! is made once; drives are deterministic, so sharing changes no figure.

use super::e2_objnav::{ObjectNavRuns, ObjectNavScore, Variant, score};
use crate::figure::{Covered, f3, finite};
use serde::Serialize;
use std::collections::BTreeMap;

/// One variant's figures: means over scenes, and per scene.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AblationScore {
    /// Mean NSR over the scenes with a transition (`null` when none has one).
    pub nsr: Option<f64>,
    /// Mean SPL over the scenes with an episode.
    pub spl: Option<f64>,
    /// Mean success rate over the scenes with an episode.
    pub success: Option<f64>,
    /// Episodes whose query answered another object, all scenes.
    pub wrong_object: usize,
    /// How many scenes each mean covers (`nsr`, `spl`, `success`).
    pub covers: BTreeMap<String, Covered>,
    /// Per scene.
    pub per_scene: BTreeMap<String, ObjectNavScore>,
}

/// One law's ablation table (`report.json` keys `E6.<variant>` and
/// `E6.bearing_only.<variant>`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct E6Law {
    /// The full system.
    pub full: AblationScore,
    /// The query ignores the room.
    pub without_room: AblationScore,
    /// The query ignores the supporter.
    pub without_supporter: AblationScore,
    /// The query ignores the relation's kind.
    pub without_relation: AblationScore,
    /// The scene graph has no room level.
    pub graph_without_rooms: AblationScore,
    /// The scene graph has no supporter links.
    pub graph_without_supporters: AblationScore,
    /// The scene graph has no relation edges.
    pub graph_without_relations: AblationScore,
    /// Servo without similarity weighting.
    pub without_weighting: AblationScore,
}

impl E6Law {
    /// The variants with their figures, in report order.
    pub fn rows(&self) -> [(Variant, &AblationScore); 8] {
        [
            (Variant::Full, &self.full),
            (Variant::WithoutRoom, &self.without_room),
            (Variant::WithoutSupporter, &self.without_supporter),
            (Variant::WithoutRelation, &self.without_relation),
            (Variant::GraphWithoutRooms, &self.graph_without_rooms),
            (
                Variant::GraphWithoutSupporters,
                &self.graph_without_supporters,
            ),
            (
                Variant::GraphWithoutRelations,
                &self.graph_without_relations,
            ),
            (Variant::WithoutWeighting, &self.without_weighting),
        ]
    }
}

/// E6 (`report.json` key `E6`, evaluation.md): the range-aided executor's table at the top
/// level, the paper's bearing-only law's under `bearing_only`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct E6Report {
    /// Driven by the range-aided executor (ours).
    #[serde(flatten)]
    pub range_aided: E6Law,
    /// Driven by the paper's bearing-only law.
    pub bearing_only: E6Law,
}

impl E6Report {
    /// The laws with their tables, in report order.
    pub fn laws(&self) -> [(opg_servo::ServoMode, &E6Law); 2] {
        [
            (opg_servo::ServoMode::RangeAided, &self.range_aided),
            (opg_servo::ServoMode::BearingOnly, &self.bearing_only),
        ]
    }
}

fn ablation(runs: &ObjectNavRuns, v: Variant) -> AblationScore {
    let per_scene: BTreeMap<String, ObjectNavScore> = runs
        .episodes
        .get(&v)
        .map(|m| m.iter().map(|(k, e)| (k.clone(), score(e))).collect())
        .unwrap_or_default();
    let cover =
        |f: fn(&ObjectNavScore) -> f64| Covered::over(per_scene.values().map(|s| finite(f(s))));
    let covers: BTreeMap<String, Covered> = [
        ("nsr", cover(|s| s.nsr)),
        ("spl", cover(|s| s.spl)),
        ("success", cover(|s| s.success)),
    ]
    .into_iter()
    .map(|(k, c)| (k.to_owned(), c))
    .collect();
    AblationScore {
        nsr: covers["nsr"].mean,
        spl: covers["spl"].mean,
        success: covers["success"].mean,
        wrong_object: per_scene.values().map(|s| s.wrong_object).sum(),
        covers,
        per_scene,
    }
}

fn law(runs: &ObjectNavRuns) -> E6Law {
    E6Law {
        full: ablation(runs, Variant::Full),
        without_room: ablation(runs, Variant::WithoutRoom),
        without_supporter: ablation(runs, Variant::WithoutSupporter),
        without_relation: ablation(runs, Variant::WithoutRelation),
        graph_without_rooms: ablation(runs, Variant::GraphWithoutRooms),
        graph_without_supporters: ablation(runs, Variant::GraphWithoutSupporters),
        graph_without_relations: ablation(runs, Variant::GraphWithoutRelations),
        without_weighting: ablation(runs, Variant::WithoutWeighting),
    }
}

/// E6's report from episodes run with [`Variant::ALL`], once by the range-aided executor and
/// once by the bearing-only law (the same targets, starts and seeds).
pub fn e6_report(range_aided: &ObjectNavRuns, bearing_only: &ObjectNavRuns) -> E6Report {
    E6Report {
        range_aided: law(range_aided),
        bearing_only: law(bearing_only),
    }
}

/// What a variant removes, for the tables.
pub fn variant_note(v: Variant) -> &'static str {
    match v {
        Variant::Full => "the system as E2 runs it",
        Variant::WithoutRoom => "query switch: the room is ignored",
        Variant::WithoutSupporter => "query switch: the supporter is ignored",
        Variant::WithoutRelation => "query switch: the relation's kind is ignored",
        Variant::GraphWithoutRooms => "graph: no room level",
        Variant::GraphWithoutSupporters => "graph: no supporter links",
        Variant::GraphWithoutRelations => "graph: no relation edges",
        Variant::WithoutWeighting => "servo: matches not weighted",
    }
}

/// The E6 tables of the text report.
pub fn e6_text(r: &E6Report) -> String {
    let mut s = String::from(
        "\nE6 ablations (E2's episodes with one part removed; NSR over their node transitions)\n",
    );
    for (mode, t) in r.laws() {
        let name = match mode {
            opg_servo::ServoMode::RangeAided => "range-aided executor (ours)",
            opg_servo::ServoMode::BearingOnly => "bearing-only law (the paper's)",
        };
        s.push_str(&format!("{name}\n"));
        s.push_str(&format!(
            "{:<26} {:>6} {:>6} {:>7} {:>6}  {}\n",
            "variant", "NSR", "SPL", "success", "wrong", "what is removed"
        ));
        for (v, a) in t.rows() {
            s.push_str(&format!(
                "{:<26} {:>6} {:>6} {:>7} {:>6}  {}\n",
                v.key(),
                f3(a.nsr),
                f3(a.spl),
                f3(a.success),
                a.wrong_object,
                variant_note(v)
            ));
        }
        let c = &t.full.covers["spl"];
        if c.scenes < c.of {
            s.push_str(&format!(
                "  means over the scenes with episodes: {}\n",
                c.coverage_note()
            ));
        }
    }
    s.push_str("  paper: full 0.88 / 0.42 (bearing-only)\n");
    s
}
