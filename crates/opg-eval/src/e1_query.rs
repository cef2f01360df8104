//! E1, open-vocabulary object query (evaluation.md E1; the paper's §IV-A query experiment).
//!
//! Per scene, on the graph `opg build` makes from the scene's recording:
//! - **targets**: ground-truth objects the map found (matched one-to-one to a graph object by
//!   category and centroid within 0.5 m, truth carried into the map frame as in the mapping
//!   score). A query about an object the mapper never produced measures the mapper, not the
//!   query; those are counted in `unmapped_targets`.
//! - **queries**, three types, generated from the ground truth, each phrase unambiguous in the
//!   ground truth at its level:
//!   - `object`: "the sofa" — the target's category is unique in the scene;
//!   - `relation`: "the mug on the coffee table" — (category, relation, supporter category)
//!     unique;
//!   - `room_relation`: "the book on the desk in the office" — the same with the room's type.
//!
//!   Each query draws a template (plain, "find …", "where is …", "take me to …", "the … that is
//!   on …", the room first: "in the kitchen, the …") and, with probability ½, a synonym for each
//!   of its nouns from [`SYNONYMS`] (couch for sofa, refrigerator for fridge, lounge for living
//!   room, …). At least [`QUERIES_PER_TYPE`] queries per type per scene (targets are reused
//!   with other templates); a scene with no eligible target for a type reports none.
//! - **success**: the first result of `opg query` (default options) is the target's graph object.
//!
//! **The paper's object-only protocol** ([`PaperObjectOnly`], issue 18 item 3), beside ours: one
//! object-only query ("the chair", same templates and synonyms) per ground-truth object, every
//! category present, repeated ones included — "the chair" of a scene with three chairs is asked
//! three times, once per chair, and only that chair is the intended instance (the paper's
//! object-only SR is low for exactly this reason). Targets the map never produced count as
//! failures (their number is reported). **Instance success**: the first result is the intended
//! instance's graph object; **category success**: it is a graph object matched to a truth object
//! of the target's category.

use super::mapping_score::centres_in_odom_frame;
use super::{EvalError, SceneRun};
use crate::graphs::name_seed;
use opg_core::graph::ObjectPathGraph;
use opg_core::query::{EnglishParser, QueryIndex, QueryOptions, TextEncoder, VocabularyEncoder};
use opg_sim::world::{Relation, Scene};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;

/// Queries per type per scene (evaluation.md: at least 30).
pub const QUERIES_PER_TYPE: usize = 30;
/// Match radius between a truth object and a graph object (m), as the mapping score.
pub const MATCH_RADIUS_M: f64 = 0.5;

/// Synonyms the generator may use (every one is a phrase of the MiniLM table).
pub const SYNONYMS: &[(&str, &[&str])] = &[
    ("sofa", &["couch", "settee"]),
    ("fridge", &["refrigerator"]),
    ("garbage can", &["trash can", "dustbin", "wastebasket"]),
    ("house plant", &["houseplant", "potted plant", "plant"]),
    ("remote control", &["remote", "tv remote"]),
    ("nightstand", &["night table", "bedside table"]),
    ("mug", &["coffee mug"]),
    ("desk", &["work desk", "writing desk"]),
    ("side table", &["end table"]),
    ("armchair", &["easy chair"]),
    ("countertop", &["counter", "kitchen counter"]),
    ("bathtub", &["bath"]),
    ("kitchen cabinet", &["cupboard"]),
    ("laptop", &["notebook computer"]),
    ("pillow", &["cushion", "throw pillow"]),
    ("tv", &["television"]),
    ("shelf", &["bookshelf"]),
    ("living room", &["lounge", "sitting room", "family room"]),
    ("bathroom", &["washroom", "restroom"]),
    ("office", &["study", "home office"]),
    ("coffee machine", &["coffee maker"]),
];

/// Success rates of one scene (or the mean).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct QueryScore {
    /// Object-only queries answered with the target.
    pub object: f64,
    /// Relation queries.
    pub relation: f64,
    /// Room + relation queries.
    pub room_relation: f64,
    /// Mean of the three (over the types that have queries).
    pub avg: f64,
    /// Queries per type `[object, relation, room_relation]`.
    pub queries_by_type: [usize; 3],
    /// Ground-truth objects the map did not produce (not queried).
    pub unmapped_targets: usize,
    /// Up to 5 failed queries with what came first, for reading.
    pub failures: Vec<String>,
    /// Why each `null` figure is `null` (a type with no query: no mapped target is unique in
    /// the ground truth at that level).
    #[serde(skip_serializing_if = "crate::figure::NullReasons::is_empty")]
    pub null_reasons: crate::figure::NullReasons,
}

/// The paper's object-only protocol on one scene (module docs).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PaperObjectOnlyScore {
    /// Queries: one per ground-truth object.
    pub queries: usize,
    /// Of them, targets whose category appears more than once in the scene.
    pub repeated_category: usize,
    /// Targets the map never produced (each a failed query).
    pub unmapped_targets: usize,
    /// First result is the intended instance / queries; `null` without queries.
    pub instance_success: Option<f64>,
    /// First result is of the target's category / queries; `null` without queries.
    pub category_success: Option<f64>,
}

/// The paper's object-only protocol over the scenes.
#[derive(Clone, Debug, Serialize)]
pub struct PaperObjectOnly {
    /// Instance success, mean over scenes with queries.
    pub instance_success: Option<f64>,
    /// Category success, mean over scenes with queries.
    pub category_success: Option<f64>,
    /// Queries, all scenes.
    pub queries: usize,
    /// Targets the map never produced, all scenes (failures).
    pub unmapped_targets: usize,
    /// How many scenes the means cover.
    pub covers: crate::figure::Covered,
    /// Per scene.
    pub per_scene: BTreeMap<String, PaperObjectOnlyScore>,
}

/// E1 (`report.json` key `E1`).
#[derive(Clone, Debug, Serialize)]
pub struct QueryReport {
    /// Object-only SR, mean over scenes.
    pub object: f64,
    /// Relation SR, mean over scenes.
    pub relation: f64,
    /// Room + relation SR, mean over scenes.
    pub room_relation: f64,
    /// Mean of the three.
    pub avg: f64,
    /// How many scenes each type's mean covers (scenes with queries of the type).
    pub covers: BTreeMap<String, crate::figure::Covered>,
    /// Queries, all scenes and types.
    pub queries: usize,
    /// Per scene.
    pub per_scene: BTreeMap<String, QueryScore>,
    /// The paper's object-only protocol, beside ours.
    pub paper_object_only: PaperObjectOnly,
    /// The text encoder the queries (and the graphs' labels and captions) were encoded with:
    /// the bundled phrase table, or a model folder (`opg eval --text-model DIR`).
    pub text_encoder: String,
}

/// The name [`evaluate_query`] reports for the bundled phrase table.
pub fn bundled_table_name() -> String {
    let t = opg_core::query::bundled::minilm();
    format!("bundled phrase table ({}, {} phrases)", t.model(), t.len())
}

/// One generated query.
#[derive(Clone, Debug)]
struct Generated {
    kind: usize,
    text: String,
    /// The graph object that answers it.
    answer: u32,
}

fn synonym(rng: &mut ChaCha8Rng, phrase: &str) -> String {
    match SYNONYMS.iter().find(|(p, _)| *p == phrase) {
        Some((_, alts)) if rng.random_bool(0.5) => alts[rng.random_range(0..alts.len())].into(),
        _ => phrase.into(),
    }
}

fn relation_words(rng: &mut ChaCha8Rng, r: Relation) -> &'static str {
    let v: &[&str] = match r {
        Relation::On => &["on", "on top of"],
        Relation::Inside => &["in", "inside"],
        Relation::NextTo => &["next to", "beside", "near"],
    };
    v[rng.random_range(0..v.len())]
}

/// The phrase of query type `kind` (0 object, 1 relation, 2 room + relation) for a target.
pub(crate) fn phrase(
    rng: &mut ChaCha8Rng,
    kind: usize,
    target: &str,
    relation: Option<(Relation, &str)>,
    room: &str,
) -> String {
    let t = synonym(rng, target);
    let lead = ["", "find ", "where is ", "take me to ", "go to "][rng.random_range(0..5)];
    match (kind, relation) {
        (1 | 2, Some((r, parent))) => {
            let words = relation_words(rng, r);
            let p = synonym(rng, parent);
            let core = if rng.random_bool(0.25) {
                format!("the {t} that is {words} the {p}")
            } else {
                format!("the {t} {words} the {p}")
            };
            if kind == 2 {
                let room = synonym(rng, room);
                if rng.random_bool(0.3) {
                    format!("in the {room}, {core}")
                } else {
                    format!("{lead}{core} in the {room}")
                }
            } else {
                format!("{lead}{core}")
            }
        }
        _ => format!("{lead}the {t}"),
    }
}

/// Truth object id → graph object id, one-to-one by category and centroid (map frame).
pub(crate) fn match_truth(run: &SceneRun, graph: &ObjectPathGraph) -> BTreeMap<u32, u32> {
    let centres = centres_in_odom_frame(&run.scene, &run.frames, &run.truth);
    let mut pairs = Vec::new();
    for o in &run.scene.objects {
        let Some(c) = centres.get(&o.id) else {
            continue;
        };
        for g in &graph.scene.objects {
            let d = ((g.centroid[0] - c[0]).powi(2)
                + (g.centroid[1] - c[1]).powi(2)
                + (g.centroid[2] - c[2]).powi(2))
            .sqrt();
            if d <= MATCH_RADIUS_M && g.label == o.category {
                pairs.push((d, o.id, g.id.0));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut out = BTreeMap::new();
    let mut used = std::collections::BTreeSet::new();
    for (_, t, g) in pairs {
        if !out.contains_key(&t) && used.insert(g) {
            out.insert(t, g);
        }
    }
    out
}

/// The queries of one scene (see the module docs).
fn generate(scene: &Scene, matched: &BTreeMap<u32, u32>, seed: u64) -> Vec<Generated> {
    let room_type = |id: u32| {
        scene
            .rooms
            .iter()
            .find(|r| r.id == id)
            .map_or(String::new(), |r| r.room_type.replace('_', " "))
    };
    let by_id: BTreeMap<u32, &opg_sim::world::Object> =
        scene.objects.iter().map(|o| (o.id, o)).collect();
    let key = |o: &opg_sim::world::Object, kind: usize| -> Option<String> {
        let sup = o.support.as_ref();
        match kind {
            0 => Some(o.category.clone()),
            1 | 2 => {
                let s = sup?;
                let p = by_id.get(&s.parent)?;
                let k = format!("{}|{}|{}", o.category, s.relation.as_str(), p.category);
                Some(if kind == 2 {
                    format!("{k}|{}", room_type(o.room))
                } else {
                    k
                })
            }
            _ => None,
        }
    };
    let mut out = Vec::new();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for kind in 0..3 {
        let mut counts: BTreeMap<String, usize> = BTreeMap::new();
        for o in &scene.objects {
            if let Some(k) = key(o, kind) {
                *counts.entry(k).or_default() += 1;
            }
        }
        let eligible: Vec<&opg_sim::world::Object> = scene
            .objects
            .iter()
            .filter(|o| matched.contains_key(&o.id))
            .filter(|o| key(o, kind).is_some_and(|k| counts[&k] == 1))
            .collect();
        if eligible.is_empty() {
            continue;
        }
        let n = QUERIES_PER_TYPE.max(eligible.len());
        for i in 0..n {
            let o = eligible[i % eligible.len()];
            let rel = o.support.as_ref().and_then(|s| {
                by_id
                    .get(&s.parent)
                    .map(|p| (s.relation, p.category.as_str()))
            });
            out.push(Generated {
                kind,
                text: phrase(&mut rng, kind, &o.category, rel, &room_type(o.room)),
                answer: matched[&o.id],
            });
        }
    }
    out
}

/// The paper's object-only protocol on one scene (module docs): one query per truth object.
fn paper_object_only<G, E>(
    run: &SceneRun,
    matched: &BTreeMap<u32, u32>,
    index: &QueryIndex<G, E>,
    parser: &EnglishParser,
    seed: u64,
) -> PaperObjectOnlyScore
where
    G: opg_core::query::SceneSource + Sync,
    E: std::ops::Deref<Target: opg_core::query::TextEncoder> + Sync,
{
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x00E1_9A9E);
    let mut per_category: BTreeMap<&str, usize> = BTreeMap::new();
    for o in &run.scene.objects {
        *per_category.entry(o.category.as_str()).or_default() += 1;
    }
    // Graph object → the category of the truth object it is matched to.
    let truth_category: BTreeMap<u32, &str> = run
        .scene
        .objects
        .iter()
        .filter_map(|o| matched.get(&o.id).map(|g| (*g, o.category.as_str())))
        .collect();
    let queries: Vec<(&opg_sim::world::Object, String)> = run
        .scene
        .objects
        .iter()
        .map(|o| (o, phrase(&mut rng, 0, &o.category, None, "")))
        .collect();
    let opts = QueryOptions::default();
    let answers: Vec<(bool, bool)> = queries
        .par_iter()
        .map(|(o, text)| {
            let best = index
                .query_text(parser, text, &opts)
                .ok()
                .and_then(|a| a.best().map(|m| m.object.0));
            let instance = best.is_some() && best == matched.get(&o.id).copied();
            let category =
                best.is_some_and(|b| truth_category.get(&b).is_some_and(|c| *c == o.category));
            (instance, category)
        })
        .collect();
    let n = queries.len();
    PaperObjectOnlyScore {
        queries: n,
        repeated_category: queries
            .iter()
            .filter(|(o, _)| per_category[o.category.as_str()] > 1)
            .count(),
        unmapped_targets: queries
            .iter()
            .filter(|(o, _)| !matched.contains_key(&o.id))
            .count(),
        instance_success: crate::figure::ratio(answers.iter().filter(|a| a.0).count(), n),
        category_success: crate::figure::ratio(answers.iter().filter(|a| a.1).count(), n),
    }
}

/// E1 over every run (with its graph, `graphs[i]` of `runs[i]`), seeded by `seed`, with the
/// bundled phrase table.
pub fn evaluate_query(
    runs: &[SceneRun],
    graphs: &[ObjectPathGraph],
    seed: u64,
) -> Result<QueryReport, EvalError> {
    let encoder = VocabularyEncoder::new(opg_core::query::bundled::minilm().clone());
    evaluate_query_with(runs, graphs, seed, &encoder, &bundled_table_name())
}

/// [`evaluate_query`] with another text encoder (`encoder_name` goes into the report): the
/// same queries (they depend on the seed and the ground truth only), encoded by `encoder`.
pub fn evaluate_query_with(
    runs: &[SceneRun],
    graphs: &[ObjectPathGraph],
    seed: u64,
    encoder: &dyn TextEncoder,
    encoder_name: &str,
) -> Result<QueryReport, EvalError> {
    let mut per_scene = BTreeMap::new();
    let mut paper = BTreeMap::new();
    let mut total = 0;
    for (run, graph) in runs.iter().zip(graphs) {
        let matched = match_truth(run, graph);
        let truth_with_room = run.scene.objects.len();
        let queries = generate(&run.scene, &matched, seed ^ name_seed(&run.name));
        let parser = EnglishParser::with_room_words(graph.scene.rooms.iter().map(|r| &r.label));
        let index = QueryIndex::new(&graph.scene, encoder).map_err(|e| EvalError::Simulation {
            scene: run.name.clone(),
            message: format!("E1: {e}"),
        })?;
        paper.insert(
            run.name.clone(),
            paper_object_only(run, &matched, &index, &parser, seed ^ name_seed(&run.name)),
        );
        let opts = QueryOptions::default();
        let answers: Vec<(bool, String)> = queries
            .par_iter()
            .map(|q| match index.query_text(&parser, &q.text, &opts) {
                Ok(a) => match a.best() {
                    Some(m) if m.object.0 == q.answer => (true, String::new()),
                    Some(m) => (
                        false,
                        format!(
                            "{:?} → {} {} (want {})",
                            q.text, m.label, m.object, q.answer
                        ),
                    ),
                    None => (false, format!("{:?} → no match", q.text)),
                },
                Err(e) => (false, format!("{:?} → error: {e}", q.text)),
            })
            .collect();
        let mut ok = [0usize; 3];
        let mut n = [0usize; 3];
        let mut failures = Vec::new();
        for (q, (good, why)) in queries.iter().zip(&answers) {
            n[q.kind] += 1;
            if *good {
                ok[q.kind] += 1;
            } else if failures.len() < 5 {
                failures.push(why.clone());
            }
        }
        total += n.iter().sum::<usize>();
        let sr = |k: usize| {
            if n[k] == 0 {
                f64::NAN
            } else {
                ok[k] as f64 / n[k] as f64
            }
        };
        let have: Vec<f64> = (0..3).map(sr).filter(|v| !v.is_nan()).collect();
        let mut null_reasons = crate::figure::NullReasons::new();
        for (k, name) in ["object", "relation", "room_relation"].iter().enumerate() {
            if n[k] == 0 {
                null_reasons.insert(
                    (*name).to_owned(),
                    format!("no mapped target is unique in the ground truth as a {name} query"),
                );
            }
        }
        per_scene.insert(
            run.name.clone(),
            QueryScore {
                object: sr(0),
                relation: sr(1),
                room_relation: sr(2),
                avg: have.iter().sum::<f64>() / have.len().max(1) as f64,
                queries_by_type: n,
                unmapped_targets: truth_with_room - matched.len(),
                failures,
                null_reasons,
            },
        );
    }
    let mean = |f: fn(&QueryScore) -> f64| {
        let v: Vec<f64> = per_scene.values().map(f).filter(|v| !v.is_nan()).collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    let (object, relation, room_relation) = (
        mean(|s| s.object),
        mean(|s| s.relation),
        mean(|s| s.room_relation),
    );
    let instance = crate::figure::Covered::over(paper.values().map(|p| p.instance_success));
    let category = crate::figure::Covered::over(paper.values().map(|p| p.category_success));
    let paper_object_only = PaperObjectOnly {
        instance_success: instance.mean,
        category_success: category.mean,
        queries: paper.values().map(|p| p.queries).sum(),
        unmapped_targets: paper.values().map(|p| p.unmapped_targets).sum(),
        covers: instance,
        per_scene: paper,
    };
    use crate::figure::finite;
    let covers: BTreeMap<String, crate::figure::Covered> = [
        (
            "object",
            (|s: &QueryScore| s.object) as fn(&QueryScore) -> f64,
        ),
        ("relation", |s| s.relation),
        ("room_relation", |s| s.room_relation),
    ]
    .into_iter()
    .map(|(k, f)| {
        (
            k.to_owned(),
            crate::figure::Covered::over(per_scene.values().map(|s| finite(f(s)))),
        )
    })
    .collect();
    Ok(QueryReport {
        object,
        relation,
        room_relation,
        avg: (object + relation + room_relation) / 3.0,
        covers,
        queries: total,
        per_scene,
        paper_object_only,
        text_encoder: encoder_name.to_owned(),
    })
}

/// The E1 table of the text report.
pub fn query_text(r: &QueryReport) -> String {
    let mut s = String::from(
        "\nE1 object query (SR: first result is the target; targets the map found, phrases unique\n in the ground truth; templates and synonyms)\n",
    );
    s.push_str(&format!("text encoder: {}\n", r.text_encoder));
    s.push_str(&format!(
        "{:<24} {:>7} {:>8} {:>9} {:>6} {:>12} {:>9}\n",
        "scene", "object", "relation", "room+rel", "avg", "queries", "unmapped"
    ));
    // A type without queries is `null` in report.json (NaN there), `—` here.
    let g = |v: f64| crate::figure::f3(crate::figure::finite(v));
    for (name, x) in &r.per_scene {
        s.push_str(&format!(
            "{name:<24} {:>7} {:>8} {:>9} {:>6} {:>12} {:>9}\n",
            g(x.object),
            g(x.relation),
            g(x.room_relation),
            g(x.avg),
            format!(
                "{}/{}/{}",
                x.queries_by_type[0], x.queries_by_type[1], x.queries_by_type[2]
            ),
            x.unmapped_targets
        ));
    }
    s.push_str(&format!(
        "{:<24} {:>7} {:>8} {:>9} {:>6} {:>12}\n",
        "mean",
        g(r.object),
        g(r.relation),
        g(r.room_relation),
        g(r.avg),
        r.queries
    ));
    for (name, x) in &r.per_scene {
        for f in &x.failures {
            s.push_str(&format!("  {name}: {f}\n"));
        }
        for (figure, why) in &x.null_reasons {
            s.push_str(&format!("  {name}: {figure} is null: {why}\n"));
        }
    }
    for (figure, c) in &r.covers {
        if c.scenes != c.of {
            s.push_str(&format!(
                "  the {figure} mean covers {}\n",
                c.coverage_note()
            ));
        }
    }
    let p = &r.paper_object_only;
    s.push_str(
        "\nE1, the paper's object-only protocol (one query per truth object, repeated categories\n included, unmapped targets fail; instance: the intended object first; category: one of\n its category first)\n",
    );
    s.push_str(&format!(
        "{:<24} {:>8} {:>8} {:>8} {:>8} {:>8}\n",
        "scene", "instance", "category", "queries", "repeated", "unmapped"
    ));
    use crate::figure::f3;
    for (name, x) in &p.per_scene {
        s.push_str(&format!(
            "{name:<24} {:>8} {:>8} {:>8} {:>8} {:>8}\n",
            f3(x.instance_success),
            f3(x.category_success),
            x.queries,
            x.repeated_category,
            x.unmapped_targets
        ));
    }
    s.push_str(&format!(
        "{:<24} {:>8} {:>8} {:>8} {:>8} {:>8}\n",
        "mean",
        f3(p.instance_success),
        f3(p.category_success),
        p.queries,
        "",
        p.unmapped_targets
    ));
    if p.covers.scenes != p.covers.of {
        s.push_str(&format!("  the means cover {}\n", p.covers.coverage_note()));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figure::Covered;

    #[test]
    fn a_type_without_queries_is_null_with_its_reason_and_left_out_of_the_mean() {
        let score = |relation: f64, n: usize| QueryScore {
            object: 1.0,
            relation,
            room_relation: 0.5,
            avg: 0.75,
            queries_by_type: [30, n, 30],
            unmapped_targets: 0,
            failures: vec![],
            null_reasons: if n == 0 {
                [("relation".to_owned(), "no query".to_owned())].into()
            } else {
                Default::default()
            },
        };
        let per_scene: BTreeMap<String, QueryScore> = [
            ("a".to_owned(), score(f64::NAN, 0)),
            ("b".to_owned(), score(0.8, 30)),
        ]
        .into();
        let covers = [(
            "relation".to_owned(),
            Covered::over(
                per_scene
                    .values()
                    .map(|s| crate::figure::finite(s.relation)),
            ),
        )]
        .into();
        let r = QueryReport {
            object: 1.0,
            relation: 0.8,
            room_relation: 0.5,
            avg: 0.766,
            covers,
            queries: 150,
            per_scene,
            paper_object_only: PaperObjectOnly {
                instance_success: None,
                category_success: None,
                queries: 0,
                unmapped_targets: 0,
                covers: Covered::over([]),
                per_scene: BTreeMap::new(),
            },
            text_encoder: "a test encoder".into(),
        };
        let text = query_text(&r);
        assert!(text.contains("text encoder: a test encoder"), "{text}");
        assert!(text.contains("a: relation is null: no query"), "{text}");
        assert!(
            text.contains("the relation mean covers 1 of 2 scenes"),
            "{text}"
        );
        assert!(!text.contains("NaN"), "{text}");
        let json = serde_json::to_value(&r).unwrap();
        assert!(json["per_scene"]["a"]["relation"].is_null());
        assert_eq!(json["covers"]["relation"]["scenes"], 1);
        assert_eq!(json["text_encoder"], "a test encoder");
    }
}
