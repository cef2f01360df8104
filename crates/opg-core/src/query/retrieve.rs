//! Hierarchical retrieval room → supporter → target (paper §IV-A) over a scene graph, with
//! fallback to object-level search when a level is missing, ranked results with an
//! explanation, and a clear "no object matches" answer (`docs/query.md` has the formula).
//!
//! The levels are soft terms of one score rather than hard filters, so that a wrong room
//! label or a relation the geometric labeler named differently lowers a candidate's rank
//! instead of removing the right object:
//!
//! ```text
//! score(o) = t(o) + W_ROOM · (ρ(room(o)) − ρ_max) + W_ANCHOR · (A(o) − 1)
//! t(o)     = (W_FEATURE·cos(q, f_o) + W_LABEL·cos(q, e(label_o)) + W_CAPTION·cos(q, e(caption_o)))
//!            / (sum of the weights of the terms present)
//! A(o)     = max over other objects a of max(0, t_anchor(a)) · ε(o, a)
//! ```
//!
//! with `ρ` the room label's similarity to the query's room and `ε` the evidence that the
//! asked relation holds between `o` and `a` (relation edge, supporter link, or proximity).

use super::encode::TextEncoder;
use super::parse::{ParsedQuery, QueryParser};
use crate::ObjectId;
use crate::RoomId;
use crate::feature::cosine;
use crate::graph::ObjectPathGraph;
use crate::hooks::{HookError, HookKind};
use crate::scene_graph::objects::box_gap_m;
use crate::scene_graph::{RelationLabel, SceneGraph, SupportKind};
use serde::Serialize;
use std::ops::Deref;
use std::sync::Arc;

/// Weight of the fused feature in the target similarity: the paper's signal (§IV-A compares
/// the text feature with the objects' fused features) and the only one every graph has.
pub const W_FEATURE: f32 = 0.5;
/// Weight of the fused label's text embedding: the vote of many detections, exact for the
/// category (cos 1 where the feature, an average of noisy views, reaches ~0.85).
pub const W_LABEL: f32 = 0.3;
/// Weight of the caption's embedding: it carries the attributes ("red", "ceramic") that tell
/// instances of one category apart; lowest because captions are optional hooks.
pub const W_CAPTION: f32 = 0.2;
/// Weight of the room term. Half the gap between the query's room and another room type
/// (living room vs office ≈ 0.5 in MiniLM, so −0.25) decides between two instances of one
/// category, never against a category mismatch (≥ 0.35 in the target term).
pub const W_ROOM: f32 = 0.5;
/// Weight of the supporter/anchor term: a target with no matching anchor in the asked
/// relation loses 0.5, enough to rank it below the same category where the relation holds,
/// not enough to rank a wrong category above the right one.
pub const W_ANCHOR: f32 = 0.5;
/// Room similarity given to an object without a room, or in a room without a label: about
/// the similarity of two unrelated room types, so that such a room neither matches nor is
/// ruled out.
pub const UNKNOWN_ROOM_SIMILARITY: f32 = 0.5;
/// Gap (m) at which proximity stops counting as "next to" evidence (it falls linearly from
/// 1 at touching to 0 here).
pub const PROXIMITY_M: f64 = 1.0;
/// Weight of proximity evidence: below an explicit relation edge or supporter link, since
/// boxes merely near each other are weaker evidence than the labeler's verdict.
pub const PROXIMITY_WEIGHT: f32 = 0.5;
/// Weight of a "nearest supporter" link (an orphan attached to the closest supporter of its
/// room), which says little about the relation.
pub const NEAREST_SUPPORT_WEIGHT: f32 = 0.5;

/// How the retrieval runs (the E6 ablations switch levels off).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct QueryOptions {
    /// Use the room named in the query.
    pub use_room: bool,
    /// Use the supporter/anchor named in the query.
    pub use_supporter: bool,
    /// Use the relation's kind (on/inside/under/next to); off, any link to the anchor counts.
    pub use_relation: bool,
    /// How many matches to return (0: all).
    pub top_k: usize,
    /// The least similarity (cosine) at which an object's label, or its feature when it has
    /// no label, counts as the target; the same bound decides whether the named room or
    /// anchor exists in the graph. 0.65 sits above the similarity of most distinct household
    /// categories in MiniLM (kettle–pot 0.60, couch–armchair 0.62) and below that of
    /// synonyms (mug–cup 0.71, sofa–couch 0.86, tv–television 0.96).
    pub min_similarity: f32,
}

impl Default for QueryOptions {
    fn default() -> Self {
        Self {
            use_room: true,
            use_supporter: true,
            use_relation: true,
            top_k: 5,
            min_similarity: 0.65,
        }
    }
}

/// Why a query failed (a query that matches nothing is not an error: see [`QueryAnswer`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QueryError {
    /// The parser refused the query, or the encoder failed (not merely an unknown word) or
    /// returned a vector of the wrong length or with a non-finite value; the error names the
    /// hook and the text.
    #[error(transparent)]
    Hook(#[from] HookError),
    /// The encoder's dimension is zero.
    #[error("the text encoder has dimension 0")]
    ZeroDimension,
}

/// Whether, and why not, a level of the hierarchy took part.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LevelStatus {
    /// It scored the candidates.
    Used,
    /// The query does not name it.
    NotInQuery,
    /// Switched off by [`QueryOptions`].
    Disabled,
    /// The graph has nothing to compare with (no labelled rooms).
    MissingInGraph,
    /// Nothing in the graph is similar enough to what the query names: object-level search.
    NoMatch,
    /// The encoder knows none of its words.
    UnknownWords,
}

impl LevelStatus {
    /// The snake-case name (as in JSON).
    pub fn name(self) -> &'static str {
        match self {
            LevelStatus::Used => "used",
            LevelStatus::NotInQuery => "not_in_query",
            LevelStatus::Disabled => "disabled",
            LevelStatus::MissingInGraph => "missing_in_graph",
            LevelStatus::NoMatch => "no_match",
            LevelStatus::UnknownWords => "unknown_words",
        }
    }
}

/// The state of each level.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Levels {
    /// The room level.
    pub room: LevelStatus,
    /// The supporter/anchor level.
    pub supporter: LevelStatus,
    /// The relation kind.
    pub relation: LevelStatus,
}

/// The target level of one candidate.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TargetScore {
    /// `t(o)`: the weighted similarity used for ranking.
    pub similarity: f32,
    /// The similarity that decides whether the object is the target at all (label, else
    /// feature, else caption; the best of the whole phrase and its last word).
    pub gate: f32,
    /// cos(query, fused feature), when the dimensions agree.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feature: Option<f32>,
    /// cos(query, label embedding), when the label encodes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub label: Option<f32>,
    /// cos(query, caption embedding), when the caption encodes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub caption: Option<f32>,
}

/// The room level of one candidate.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RoomScore {
    /// The candidate's room, if any.
    pub room: Option<RoomId>,
    /// Its label ("" when none).
    pub label: String,
    /// `ρ`: its similarity to the query's room.
    pub similarity: f32,
    /// Whether it is (one of) the most similar rooms.
    pub best: bool,
    /// The term added to the score (≤ 0).
    pub term: f32,
}

/// What says the relation holds between a candidate and an anchor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Evidence {
    /// A relation edge of the scene graph.
    Relation,
    /// The candidate's supporter link.
    Supporter,
    /// The boxes are close.
    Proximity,
    /// Nothing.
    None,
}

impl Evidence {
    /// The snake-case name (as in JSON).
    pub fn name(self) -> &'static str {
        match self {
            Evidence::Relation => "relation",
            Evidence::Supporter => "supporter",
            Evidence::Proximity => "proximity",
            Evidence::None => "none",
        }
    }
}

/// The supporter/anchor level of one candidate.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AnchorScore {
    /// The best anchor, when any object had evidence.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub object: Option<ObjectId>,
    /// Its label.
    pub label: String,
    /// Its similarity to the query's anchor phrase.
    pub similarity: f32,
    /// The graph's relation between the candidate and it, when one was found.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub relation: Option<RelationLabel>,
    /// Where that came from.
    pub evidence: Evidence,
    /// `ε`: evidence × compatibility with the asked relation, in [0, 1].
    pub relation_score: f32,
    /// Whether the anchor's similarity reaches [`QueryOptions::min_similarity`] (it is the
    /// object the query names, not merely the nearest thing to it).
    pub anchor_matches: bool,
    /// Whether the asked relation holds exactly (same kind, from an edge or supporter link;
    /// any link when the relation kind is switched off).
    pub holds: bool,
    /// The term added to the score (≤ 0).
    pub term: f32,
}

/// Why a candidate scored what it did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Explanation {
    /// The target level.
    pub target: TargetScore,
    /// The room level, when used.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub room: Option<RoomScore>,
    /// The supporter level, when used.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub supporter: Option<AnchorScore>,
}

/// One ranked result.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct QueryMatch {
    /// 1 for the best.
    pub rank: usize,
    /// The object.
    pub object: ObjectId,
    /// Its label.
    pub label: String,
    /// Its caption.
    pub caption: String,
    /// Its centroid (m, world).
    pub centroid: [f64; 3],
    /// The total score.
    pub score: f32,
    /// How the score came about.
    pub explanation: Explanation,
}

/// A near miss, listed when nothing matches.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Candidate {
    /// The object.
    pub object: ObjectId,
    /// Its label.
    pub label: String,
    /// Its gate similarity (below [`QueryOptions::min_similarity`]), or the trigram
    /// similarity of its label when the target's words are unknown.
    pub similarity: f32,
}

/// The answer when no object matches.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NoMatch {
    /// "no object matches …", with the reason.
    pub message: String,
    /// The nearest objects, best first (at most 3).
    pub nearest: Vec<Candidate>,
}

/// The answer to one query.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct QueryAnswer {
    /// The parsed query.
    pub query: ParsedQuery,
    /// Which levels were used.
    pub levels: Levels,
    /// The matches, best first (empty when nothing matches).
    pub matches: Vec<QueryMatch>,
    /// Set when `matches` is empty.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub no_match: Option<NoMatch>,
    /// Remarks on levels that fell back (an unknown anchor word, no such room).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
}

impl QueryAnswer {
    /// The best match, if any.
    pub fn best(&self) -> Option<&QueryMatch> {
        self.matches.first()
    }
}

/// How compatible a relation the graph holds is with the asked one, in [0, 1]: 1 for the same
/// kind; 0.6 between "on" and "inside" (people say "on the shelf" of what the labeler puts
/// inside a shelving unit, and the labeler splits the two by a height tolerance); 0.3 between
/// "next to" and any other (an object on or under another is also beside it); 0 otherwise
/// ("under" is not "on").
pub fn relation_compatibility(asked: RelationLabel, held: RelationLabel) -> f32 {
    use RelationLabel::{Inside, NextTo, OnTopOf};
    match (asked, held) {
        (a, h) if a == h => 1.0,
        (OnTopOf, Inside) | (Inside, OnTopOf) => 0.6,
        (NextTo, _) | (_, NextTo) => 0.3,
        _ => 0.0,
    }
}

fn support_relation(k: SupportKind) -> RelationLabel {
    match k {
        SupportKind::On => RelationLabel::OnTopOf,
        SupportKind::Inside => RelationLabel::Inside,
        SupportKind::NextTo | SupportKind::Nearest => RelationLabel::NextTo,
    }
}

/// Where a [`QueryIndex`] reads its scene graph: borrowed (`&SceneGraph`) or shared
/// (`Arc<SceneGraph>`, `Arc<ObjectPathGraph>`, what a binding holds).
pub trait SceneSource {
    /// The scene graph.
    fn scene_graph(&self) -> &SceneGraph;
}

impl SceneSource for &SceneGraph {
    fn scene_graph(&self) -> &SceneGraph {
        self
    }
}

impl SceneSource for Arc<SceneGraph> {
    fn scene_graph(&self) -> &SceneGraph {
        self
    }
}

impl SceneSource for Arc<ObjectPathGraph> {
    fn scene_graph(&self) -> &SceneGraph {
        &self.scene
    }
}

/// Per-graph precomputation for many queries: each object's label and caption embedding and
/// each room's label embedding, encoded once.
///
/// `G` holds the scene graph ([`SceneSource`]), `E` the encoder (a reference or a smart
/// pointer to a [`TextEncoder`]): `QueryIndex::new(&graph.scene, &encoder)` borrows both,
/// a [`SharedQueryIndex`] owns shared handles (no lifetime, `Send + Sync`) and answers the
/// same.
pub struct QueryIndex<G, E> {
    graph: G,
    encoder: E,
    labels: Vec<Option<Vec<f32>>>,
    captions: Vec<Option<Vec<f32>>>,
    rooms: Vec<Option<Vec<f32>>>,
    /// Per object (by id), the indices of the relations it is the subject of.
    relations_of: Vec<Vec<usize>>,
    use_features: bool,
}

/// The index a binding holds: the graph and the encoder shared, no lifetime.
pub type SharedQueryIndex = QueryIndex<Arc<ObjectPathGraph>, Arc<dyn TextEncoder>>;

/// Encodes `text` (`what` it is, for errors: "the label of object 3"): `None` when the encoder
/// has no vector for it; the encoder's failure, or a vector of a length other than its
/// dimension or with a non-finite value, is a [`HookError`] naming the text.
fn encode_opt<E: TextEncoder + ?Sized>(
    encoder: &E,
    text: &str,
    what: impl Fn() -> String,
) -> Result<Option<Vec<f32>>, HookError> {
    let stamp = |e: HookError| e.in_call(HookKind::TextEncoder, format!("{} {text:?}", what()));
    let v = encoder.encode(text).map_err(stamp)?;
    if let Some(v) = &v {
        let dim = encoder.dim();
        if v.len() != dim {
            return Err(stamp(HookError::new(format!(
                "returned {} values, its dimension is {dim}",
                v.len()
            ))));
        }
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(stamp(HookError::new(format!(
                "returned the non-finite value {} at index {i}",
                v[i]
            ))));
        }
    }
    Ok(v)
}

/// The per-object signals of one query phrase.
struct Signals {
    feature: Option<f32>,
    label: Option<f32>,
    caption: Option<f32>,
}

impl Signals {
    fn combined(&self) -> Option<f32> {
        let terms = [
            (W_FEATURE, self.feature),
            (W_LABEL, self.label),
            (W_CAPTION, self.caption),
        ];
        let (sum, w) = terms
            .iter()
            .filter_map(|(w, s)| s.map(|s| (w * s, *w)))
            .fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
        (w > 0.0).then(|| sum / w)
    }
}

impl<G: SceneSource, E: Deref<Target: TextEncoder>> QueryIndex<G, E> {
    /// Encodes the graph's labels, captions and room labels once (objects in id order, then
    /// rooms).
    ///
    /// # Returns
    /// The index, or [`QueryError::Hook`] when the encoder fails outright, naming the text
    /// (a label made of unknown words is simply not used).
    ///
    /// # Complexity
    /// O(objects + rooms) encodings.
    pub fn new(graph: G, encoder: E) -> Result<Self, QueryError> {
        let scene = graph.scene_graph();
        let enc = &*encoder;
        if enc.dim() == 0 {
            return Err(QueryError::ZeroDimension);
        }
        let mut labels = Vec::with_capacity(scene.objects.len());
        let mut captions = Vec::with_capacity(scene.objects.len());
        for o in &scene.objects {
            labels.push(encode_opt(enc, &o.label, || {
                format!("the label of object {}", o.id)
            })?);
            captions.push(encode_opt(enc, &o.caption, || {
                format!("the caption of object {}", o.id)
            })?);
        }
        let rooms = scene
            .rooms
            .iter()
            .map(|r| encode_opt(enc, &r.label, || format!("the label of room {}", r.id)))
            .collect::<Result<_, _>>()?;
        let mut relations_of = vec![Vec::new(); scene.objects.len()];
        for (k, r) in scene.relations.iter().enumerate() {
            // A relation naming a missing object is skipped, not trusted.
            if let Some(list) = relations_of.get_mut(r.subject.index())
                && r.object.index() < scene.objects.len()
            {
                list.push(k);
            }
        }
        let use_features = scene.feature_dim as usize == enc.dim();
        Ok(Self {
            graph,
            encoder,
            labels,
            captions,
            rooms,
            relations_of,
            use_features,
        })
    }

    /// The scene graph.
    pub fn scene(&self) -> &SceneGraph {
        self.graph.scene_graph()
    }

    /// The encoder.
    pub fn encoder(&self) -> &E::Target {
        &self.encoder
    }

    fn signals(&self, i: usize, q: &[f32]) -> Signals {
        let o = &self.scene().objects[i];
        Signals {
            feature: (self.use_features && o.feature.len() == q.len())
                .then(|| cosine(q, &o.feature)),
            label: self.labels[i].as_ref().map(|l| cosine(q, l)),
            caption: self.captions[i].as_ref().map(|c| cosine(q, c)),
        }
    }

    /// The gate similarity: the label's (best of whole phrase and head word), else the
    /// feature's, else the caption's.
    fn gate(&self, full: &Signals, head: Option<&Signals>) -> Option<f32> {
        let best = |f: fn(&Signals) -> Option<f32>| -> Option<f32> {
            let a = f(full);
            let b = head.and_then(f);
            match (a, b) {
                (Some(a), Some(b)) => Some(a.max(b)),
                (a, b) => a.or(b),
            }
        };
        best(|s| s.label)
            .or(full.feature)
            .or_else(|| best(|s| s.caption))
    }

    /// Parses `text` with `parser` and answers it ([`QueryIndex::query`]).
    ///
    /// # Errors
    /// [`QueryError::Hook`] when the parser refuses the text (naming the query) or the
    /// encoder fails.
    pub fn query_text<P: QueryParser + ?Sized>(
        &self,
        parser: &P,
        text: &str,
        opts: &QueryOptions,
    ) -> Result<QueryAnswer, QueryError> {
        let parsed = parser
            .parse(text)
            .map_err(|e| e.in_call(HookKind::QueryParser, format!("query {text:?}")))?;
        self.query(&parsed, opts)
    }

    /// Answers a parsed query: ranks the objects by the score in the module docs, keeps
    /// those whose gate similarity reaches `opts.min_similarity`, best first (ties by object
    /// id), at most `opts.top_k`.
    ///
    /// # Returns
    /// The answer; with no match, `matches` is empty and `no_match` lists the nearest
    /// objects. Errors only when the encoder fails outright.
    ///
    /// # Complexity
    /// O(n·d) for n objects of dimension d, plus O(m·n) anchor pairs for the m objects that
    /// pass the gate (O(log r) per pair for r relations), plus the encoder's cost for up to
    /// four phrases.
    pub fn query(
        &self,
        parsed: &ParsedQuery,
        opts: &QueryOptions,
    ) -> Result<QueryAnswer, QueryError> {
        let mut notes = Vec::new();
        let n = self.scene().objects.len();
        let mut levels = Levels {
            room: LevelStatus::NotInQuery,
            supporter: LevelStatus::NotInQuery,
            relation: LevelStatus::NotInQuery,
        };
        let Some(q) = encode_opt(self.encoder(), &parsed.target, || {
            "the query's target".into()
        })?
        else {
            return Ok(self.unknown_target(parsed, levels));
        };
        let head_word = parsed
            .target
            .rsplit(' ')
            .next()
            .filter(|h| *h != parsed.target);
        let q_head = match head_word {
            Some(h) => encode_opt(self.encoder(), h, || {
                "the head word of the query's target".into()
            })?,
            None => None,
        };
        let mut target = Vec::with_capacity(n);
        for i in 0..n {
            let full = self.signals(i, &q);
            let head = q_head.as_ref().map(|h| self.signals(i, h));
            let gate = self.gate(&full, head.as_ref());
            target.push(match (full.combined(), gate) {
                (Some(similarity), Some(gate)) => Some(TargetScore {
                    similarity,
                    gate,
                    feature: full.feature,
                    label: full.label,
                    caption: full.caption,
                }),
                _ => None,
            });
        }

        // Room level.
        let room_sims = self.room_level(parsed, opts, &mut levels, &mut notes)?;
        // Supporter level: each object's similarity to the anchor phrase.
        let anchor_sims = self.anchor_level(parsed, opts, &mut levels, &mut notes)?;
        levels.relation = match (&parsed.relation, levels.supporter) {
            (None, _) => LevelStatus::NotInQuery,
            (Some(_), LevelStatus::Used) if !opts.use_relation => LevelStatus::Disabled,
            (Some(_), s) => s,
        };

        let mut scored: Vec<QueryMatch> = Vec::new();
        for (i, t) in target.iter().enumerate() {
            let Some(t) = t else { continue };
            // NaN (a non-finite feature in the file) never passes.
            if t.gate.is_nan() || t.gate < opts.min_similarity {
                continue;
            }
            let o = &self.scene().objects[i];
            let mut score = t.similarity;
            let room = room_sims.as_ref().map(|(sims, max)| {
                // Indexed by the object's room id, checked against both lists: a graph file
                // is untrusted input.
                let room = o.room.map(|r| r.index());
                let (label, sim) =
                    match room.and_then(|r| Some((self.scene().rooms.get(r)?, sims.get(r)?))) {
                        Some((r, sim)) => (r.label.clone(), *sim),
                        None => (String::new(), UNKNOWN_ROOM_SIMILARITY),
                    };
                let term = W_ROOM * (sim - max);
                score += term;
                RoomScore {
                    room: o.room,
                    label,
                    similarity: sim,
                    best: sim >= max - 1e-6,
                    term,
                }
            });
            let supporter = match (&anchor_sims, &parsed.relation) {
                (Some(sims), Some(rel)) => {
                    let a = self.best_anchor(i, sims, rel.label, opts);
                    score += a.term;
                    Some(a)
                }
                _ => None,
            };
            scored.push(QueryMatch {
                rank: 0,
                object: o.id,
                label: o.label.clone(),
                caption: o.caption.clone(),
                centroid: o.centroid,
                score,
                explanation: Explanation {
                    target: t.clone(),
                    room,
                    supporter,
                },
            });
        }
        scored.sort_by(|a, b| b.score.total_cmp(&a.score).then(a.object.cmp(&b.object)));
        if opts.top_k > 0 {
            scored.truncate(opts.top_k);
        }
        for (k, m) in scored.iter_mut().enumerate() {
            m.rank = k + 1;
        }
        let no_match = scored.is_empty().then(|| {
            let mut nearest: Vec<Candidate> = target
                .iter()
                .enumerate()
                .filter_map(|(i, t)| {
                    t.as_ref().map(|t| Candidate {
                        object: self.scene().objects[i].id,
                        label: self.scene().objects[i].label.clone(),
                        similarity: t.gate,
                    })
                })
                .collect();
            nearest.sort_by(|a, b| {
                b.similarity
                    .total_cmp(&a.similarity)
                    .then(a.object.cmp(&b.object))
            });
            nearest.truncate(3);
            let message = if n == 0 {
                format!(
                    "no object matches {:?}: the graph has no objects",
                    parsed.target
                )
            } else {
                format!(
                    "no object matches {:?}: the most similar is {} (similarity {:.2} < {:.2})",
                    parsed.target,
                    nearest.first().map_or("none".to_string(), |c| format!(
                        "{:?} (object {})",
                        c.label, c.object
                    )),
                    nearest.first().map_or(0.0, |c| c.similarity),
                    opts.min_similarity
                )
            };
            NoMatch { message, nearest }
        });
        Ok(QueryAnswer {
            query: parsed.clone(),
            levels,
            matches: scored,
            no_match,
            notes,
        })
    }

    /// The answer for a target whose words the encoder does not know: no match, the nearest
    /// labels by character trigrams.
    fn unknown_target(&self, parsed: &ParsedQuery, levels: Levels) -> QueryAnswer {
        let mut nearest: Vec<Candidate> = self
            .scene()
            .objects
            .iter()
            .map(|o| Candidate {
                object: o.id,
                label: o.label.clone(),
                similarity: super::encode::trigram_similarity(&parsed.target, &o.label) as f32,
            })
            .filter(|c| c.similarity > 0.0)
            .collect();
        nearest.sort_by(|a, b| {
            b.similarity
                .total_cmp(&a.similarity)
                .then(a.object.cmp(&b.object))
        });
        nearest.truncate(3);
        QueryAnswer {
            query: parsed.clone(),
            levels,
            matches: Vec::new(),
            no_match: Some(NoMatch {
                message: format!(
                    "no object matches {:?}: the text encoder knows none of its words",
                    parsed.target
                ),
                nearest,
            }),
            notes: Vec::new(),
        }
    }

    /// Per room, the similarity of its label to the query's room, and the maximum; `None`
    /// when the level is not used (and `levels.room` says why).
    fn room_level(
        &self,
        parsed: &ParsedQuery,
        opts: &QueryOptions,
        levels: &mut Levels,
        notes: &mut Vec<String>,
    ) -> Result<Option<(Vec<f32>, f32)>, QueryError> {
        let Some(room) = &parsed.room else {
            return Ok(None);
        };
        if !opts.use_room {
            levels.room = LevelStatus::Disabled;
            return Ok(None);
        }
        if self.rooms.iter().all(Option::is_none) {
            levels.room = LevelStatus::MissingInGraph;
            notes.push(format!(
                "the graph has no labelled rooms: {room:?} is not used (object-level search)"
            ));
            return Ok(None);
        }
        let Some(q) = encode_opt(self.encoder(), room, || "the query's room".into())? else {
            levels.room = LevelStatus::UnknownWords;
            notes.push(format!(
                "the text encoder knows no word of the room {room:?}: it is not used"
            ));
            return Ok(None);
        };
        let sims: Vec<f32> = self
            .rooms
            .iter()
            .map(|r| {
                r.as_ref()
                    .map_or(UNKNOWN_ROOM_SIMILARITY, |v| cosine(&q, v))
            })
            .collect();
        let max = sims.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        if max < opts.min_similarity {
            levels.room = LevelStatus::NoMatch;
            notes.push(format!(
                "no room matches {room:?} (best similarity {max:.2} < {:.2}): object-level search",
                opts.min_similarity
            ));
            return Ok(None);
        }
        levels.room = LevelStatus::Used;
        Ok(Some((sims, max)))
    }

    /// Per object, its similarity to the anchor phrase (clamped at 0); `None` when the level
    /// is not used.
    fn anchor_level(
        &self,
        parsed: &ParsedQuery,
        opts: &QueryOptions,
        levels: &mut Levels,
        notes: &mut Vec<String>,
    ) -> Result<Option<Vec<f32>>, QueryError> {
        let Some(rel) = &parsed.relation else {
            return Ok(None);
        };
        if !opts.use_supporter {
            levels.supporter = LevelStatus::Disabled;
            return Ok(None);
        }
        let Some(q) = encode_opt(self.encoder(), &rel.anchor, || "the query's anchor".into())?
        else {
            levels.supporter = LevelStatus::UnknownWords;
            notes.push(format!(
                "the text encoder knows no word of the anchor {:?}: it is not used",
                rel.anchor
            ));
            return Ok(None);
        };
        let mut best_gate = f32::NEG_INFINITY;
        let sims: Vec<f32> = (0..self.scene().objects.len())
            .map(|i| {
                let s = self.signals(i, &q);
                if let Some(g) = self.gate(&s, None) {
                    best_gate = best_gate.max(g);
                }
                s.combined().unwrap_or(0.0).max(0.0)
            })
            .collect();
        if best_gate < opts.min_similarity {
            levels.supporter = LevelStatus::NoMatch;
            notes.push(format!(
                "no object matches the anchor {:?}{}: object-level search",
                rel.anchor,
                if best_gate.is_finite() {
                    format!(
                        " (best similarity {best_gate:.2} < {:.2})",
                        opts.min_similarity
                    )
                } else {
                    String::new()
                }
            ));
            return Ok(None);
        }
        levels.supporter = LevelStatus::Used;
        Ok(Some(sims))
    }

    /// The anchor that best supports candidate `i` in the asked relation.
    fn best_anchor(
        &self,
        i: usize,
        sims: &[f32],
        asked: RelationLabel,
        opts: &QueryOptions,
    ) -> AnchorScore {
        let use_relation = opts.use_relation;
        let o = &self.scene().objects[i];
        let compat = |held: RelationLabel| {
            if use_relation {
                relation_compatibility(asked, held)
            } else {
                1.0
            }
        };
        // (score, anchor, held relation, evidence, relation score, holds)
        let mut best: (
            f32,
            Option<usize>,
            Option<RelationLabel>,
            Evidence,
            f32,
            bool,
        ) = (0.0, None, None, Evidence::None, 0.0, false);
        for (j, a) in self.scene().objects.iter().enumerate() {
            if j == i || sims[j] <= 0.0 {
                continue;
            }
            let mut ev: (f32, Option<RelationLabel>, Evidence) = (0.0, None, Evidence::None);
            let mut consider = |e: f32, l: RelationLabel, kind: Evidence| {
                if e > ev.0 {
                    ev = (e, Some(l), kind);
                }
            };
            for r in self.relations_between(o.id, a.id) {
                let conf = r.confidence.clamp(0.0, 1.0);
                // The labeler's confidence scales the evidence mildly: a weak "on" is
                // still an "on".
                consider(
                    compat(r.label) * (0.5 + 0.5 * conf),
                    r.label,
                    Evidence::Relation,
                );
            }
            for (s, k) in &o.supporters {
                if *s == a.id {
                    let l = support_relation(*k);
                    let w = if *k == SupportKind::Nearest {
                        NEAREST_SUPPORT_WEIGHT
                    } else {
                        1.0
                    };
                    consider(compat(l) * w, l, Evidence::Supporter);
                }
            }
            let gap = box_gap_m(o, a);
            if gap < PROXIMITY_M {
                let p = (1.0 - gap / PROXIMITY_M) as f32;
                consider(
                    compat(RelationLabel::NextTo) * p * PROXIMITY_WEIGHT,
                    RelationLabel::NextTo,
                    Evidence::Proximity,
                );
            }
            let s = sims[j].min(1.0) * ev.0;
            if s > best.0 {
                let holds =
                    matches!(ev.2, Evidence::Relation | Evidence::Supporter) && ev.1 == Some(asked);
                best = (s, Some(j), ev.1, ev.2, ev.0, holds);
            }
        }
        let (s, j, relation, evidence, relation_score, holds) = best;
        let term = W_ANCHOR * (s - 1.0);
        match j {
            Some(j) => AnchorScore {
                object: Some(self.scene().objects[j].id),
                label: self.scene().objects[j].label.clone(),
                similarity: sims[j],
                relation,
                evidence,
                relation_score,
                anchor_matches: sims[j] >= opts.min_similarity,
                holds: holds || (!use_relation && relation.is_some()),
                term,
            },
            None => AnchorScore {
                object: None,
                label: String::new(),
                similarity: 0.0,
                relation: None,
                evidence: Evidence::None,
                relation_score: 0.0,
                anchor_matches: false,
                holds: false,
                term,
            },
        }
    }

    /// The relation edges between two objects that describe the first relative to the
    /// second: `subject = a, object = b`, and "next to" in either direction (it is symmetric).
    fn relations_between(
        &self,
        a: ObjectId,
        b: ObjectId,
    ) -> impl Iterator<Item = &crate::scene_graph::Relation> + '_ {
        let rels = &self.scene().relations;
        let of = |s: ObjectId| {
            self.relations_of
                .get(s.index())
                .map_or(&[][..], Vec::as_slice)
        };
        let forward = of(a)
            .iter()
            .map(|&k| &rels[k])
            .filter(move |r| r.object == b);
        let backward = of(b)
            .iter()
            .map(|&k| &rels[k])
            .filter(move |r| r.object == a && r.label == RelationLabel::NextTo);
        forward.chain(backward)
    }
}

/// Parses, indexes and answers one query (for many queries on one graph, build a
/// [`QueryIndex`] once).
pub fn query_scene<P: QueryParser + ?Sized, E: TextEncoder + ?Sized>(
    scene: &SceneGraph,
    parser: &P,
    encoder: &E,
    text: &str,
    opts: &QueryOptions,
) -> Result<QueryAnswer, QueryError> {
    QueryIndex::new(scene, encoder)?.query_text(parser, text, opts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::query::encode::VocabularyEncoder;
    use crate::query::encode::tests::{encoder, minilm};
    use crate::query::parse::{EnglishParser, ParseError};
    use crate::scene_graph::{GridSpec, ObjectRole, OccupancyGrid, Relation, Room, SceneObject};

    fn object(
        id: u32,
        label: &str,
        caption: &str,
        room: u32,
        center: [f64; 3],
        half: f64,
        supporters: Vec<(u32, SupportKind)>,
    ) -> SceneObject {
        let role = if supporters.is_empty() && half >= 0.3 {
            ObjectRole::Supporter
        } else {
            ObjectRole::Regular
        };
        SceneObject {
            id: ObjectId(id),
            label: label.into(),
            caption: caption.into(),
            centroid: center,
            bbox_min: center.map(|c| c - half),
            bbox_max: center.map(|c| c + half),
            volume_m3: (2.0 * half).powi(3),
            // The category's text embedding, like a simulated object's (at cos 0.85–0.9).
            feature: minilm()
                .get(label)
                .map_or_else(|| vec![0.0; 384], <[f32]>::to_vec),
            point_count: 100,
            detection_count: 5,
            role,
            room: Some(RoomId(room)),
            supporters: supporters
                .into_iter()
                .map(|(s, k)| (ObjectId(s), k))
                .collect(),
        }
    }

    /// An office (room 0: a desk with a book on it, a book under it, two mugs) and a living
    /// room (room 1: a shelf with a book inside, a sofa).
    fn scene() -> SceneGraph {
        let spec = GridSpec {
            origin_xy_m: [0.0, 0.0],
            resolution_m: 1.0,
            width: 1,
            height: 1,
        };
        let room = |id: u32, label: &str| Room {
            id: RoomId(id),
            label: label.into(),
            label_score: 0.9,
            centroid_xy_m: [0.0, 0.0],
            area_m2: 10.0,
        };
        use SupportKind::{Inside, On};
        let objects = vec![
            object(0, "desk", "a wooden desk", 0, [1.0, 1.0, 0.4], 0.4, vec![]),
            object(
                1,
                "book",
                "a blue book",
                0,
                [1.0, 1.0, 0.85],
                0.05,
                vec![(0, On)],
            ),
            object(2, "shelf", "a white shelf", 1, [8.0, 1.0, 1.0], 0.5, vec![]),
            object(
                3,
                "book",
                "a green book",
                1,
                [8.0, 1.0, 1.2],
                0.05,
                vec![(2, Inside)],
            ),
            object(4, "sofa", "a grey sofa", 1, [8.0, 5.0, 0.4], 0.5, vec![]),
            object(5, "book", "a red book", 0, [1.0, 1.0, 0.05], 0.05, vec![]),
            object(
                6,
                "mug",
                "a red ceramic mug",
                0,
                [3.0, 3.0, 0.5],
                0.05,
                vec![],
            ),
            object(
                7,
                "mug",
                "a white metal mug",
                0,
                [3.5, 3.0, 0.5],
                0.05,
                vec![],
            ),
        ];
        let relation = |s: u32, o: u32, label, confidence| Relation {
            subject: ObjectId(s),
            object: ObjectId(o),
            label,
            confidence,
        };
        SceneGraph {
            grid: OccupancyGrid::unknown(spec),
            room_of_cell: vec![None],
            rooms: vec![room(0, "office"), room(1, "living room")],
            doorways: vec![],
            objects,
            relations: vec![
                relation(1, 0, RelationLabel::OnTopOf, 0.95),
                relation(3, 2, RelationLabel::Inside, 0.9),
                relation(5, 0, RelationLabel::Under, 0.8),
                relation(6, 7, RelationLabel::NextTo, 0.7),
            ],
            feature_dim: 384,
        }
    }

    fn ask(scene: &SceneGraph, text: &str, opts: &QueryOptions) -> QueryAnswer {
        query_scene(scene, &EnglishParser::default(), encoder(), text, opts).unwrap()
    }

    fn best(scene: &SceneGraph, text: &str) -> u32 {
        let a = ask(scene, text, &QueryOptions::default());
        a.best()
            .unwrap_or_else(|| panic!("{text:?}: no match: {:?}", a.no_match))
            .object
            .0
    }

    fn score_of(a: &QueryAnswer, id: u32) -> f32 {
        a.matches
            .iter()
            .find(|m| m.object.0 == id)
            .map(|m| m.score)
            .unwrap_or_else(|| panic!("object {id} not among {:?}", a.matches))
    }

    #[test]
    fn hierarchy_picks_the_right_instance() {
        let s = scene();
        assert_eq!(best(&s, "the book on the desk"), 1);
        assert_eq!(best(&s, "the book in the living room"), 3);
        assert_eq!(best(&s, "the book under the desk"), 5);
        assert_eq!(best(&s, "find the book on the desk in the office"), 1);
        // "on the shelf" of a book the labeler put inside it: compatible, still the one.
        assert_eq!(best(&s, "the book on the shelf"), 3);
        assert_eq!(best(&s, "the couch"), 4);
        assert_eq!(best(&s, "the sofa in the living room"), 4);
        // Adjectives reach the captions.
        assert_eq!(best(&s, "the red mug"), 6);
        assert_eq!(best(&s, "the white mug"), 7);
    }

    #[test]
    fn explanation_names_room_supporter_and_relation() {
        let s = scene();
        let a = ask(
            &s,
            "the book on the desk in the office",
            &QueryOptions::default(),
        );
        assert_eq!(
            a.levels,
            Levels {
                room: LevelStatus::Used,
                supporter: LevelStatus::Used,
                relation: LevelStatus::Used
            }
        );
        let m = a.best().unwrap();
        assert_eq!(m.rank, 1);
        let room = m.explanation.room.as_ref().unwrap();
        assert_eq!(
            (room.room, room.label.as_str(), room.best),
            (Some(RoomId(0)), "office", true)
        );
        assert!(room.similarity > 0.99 && room.term.abs() < 1e-5, "{room:?}");
        let sup = m.explanation.supporter.as_ref().unwrap();
        assert_eq!(sup.object, Some(ObjectId(0)));
        assert_eq!(sup.label, "desk");
        assert_eq!(sup.relation, Some(RelationLabel::OnTopOf));
        // The supporter link ("on", weight 1) outweighs the edge at confidence 0.95.
        assert_eq!(sup.evidence, Evidence::Supporter);
        assert!(sup.holds && sup.anchor_matches);
        let t = &m.explanation.target;
        assert!(t.label.unwrap() > 0.99 && t.feature.unwrap() > 0.99 && t.gate > 0.99);
        let v = serde_json::to_value(&a).unwrap();
        assert_eq!(
            v["matches"][0]["explanation"]["supporter"]["relation"],
            "on_top_of"
        );
        assert_eq!(v["matches"][0]["explanation"]["room"]["label"], "office");
        assert_eq!(v["levels"]["room"], "used");
        assert_eq!(v["query"]["relation"]["anchor"], "desk");
    }

    #[test]
    fn a_relation_that_does_not_hold_lowers_the_rank() {
        let s = scene();
        let on = ask(&s, "the book on the desk", &QueryOptions::default());
        let under = ask(&s, "the book under the desk", &QueryOptions::default());
        assert!(score_of(&on, 1) > score_of(&under, 1) + 0.3);
        assert!(score_of(&under, 5) > score_of(&on, 5) + 0.3);
        // The book on the shelf does not sit on the desk: below the one that does.
        assert!(score_of(&on, 1) > score_of(&on, 3) + 0.2);
        let not = on.matches.iter().find(|m| m.object.0 == 5).unwrap();
        let sup = not.explanation.supporter.as_ref().unwrap();
        assert!(sup.anchor_matches && !sup.holds, "{sup:?}");
        // The wrong room lowers the rank too.
        let lr = ask(&s, "the book in the living room", &QueryOptions::default());
        assert!(score_of(&lr, 3) > score_of(&lr, 1) + 0.1);
        assert!(
            !lr.matches
                .iter()
                .find(|m| m.object.0 == 1)
                .unwrap()
                .explanation
                .room
                .as_ref()
                .unwrap()
                .best
        );
    }

    #[test]
    fn no_match_is_an_answer_with_the_nearest_candidates() {
        let s = scene();
        let a = ask(&s, "the giraffe", &QueryOptions::default());
        assert!(a.matches.is_empty());
        let nm = a.no_match.unwrap();
        assert!(
            nm.message.starts_with("no object matches \"giraffe\""),
            "{}",
            nm.message
        );
        assert!(
            nm.message.contains("knows none of its words"),
            "{}",
            nm.message
        );
        // Nothing shares a letter trigram with "giraffe" here: no made-up neighbours.
        assert!(
            nm.nearest.iter().all(|c| c.similarity > 0.0),
            "{:?}",
            nm.nearest
        );
        let a = ask(&s, "the bookz", &QueryOptions::default());
        assert_eq!(a.best().unwrap().label, "book", "trigram fallback");
        // A known word with nothing like it in the graph.
        let a = ask(&s, "the toaster on the desk", &QueryOptions::default());
        assert!(a.matches.is_empty());
        let nm = a.no_match.unwrap();
        assert!(
            nm.message.contains("no object matches \"toaster\""),
            "{}",
            nm.message
        );
        assert!(nm.message.contains("< 0.65"), "{}", nm.message);
        assert_eq!(nm.nearest.len(), 3);
        assert!(nm.nearest.iter().all(|c| c.similarity < 0.65));
        assert!(
            nm.nearest
                .windows(2)
                .all(|w| w[0].similarity >= w[1].similarity)
        );
        // No object at all.
        let mut empty = scene();
        empty.objects.clear();
        empty.relations.clear();
        let a = ask(&empty, "the book", &QueryOptions::default());
        assert!(a.no_match.unwrap().message.contains("no objects"));
    }

    #[test]
    fn missing_levels_fall_back_to_object_search() {
        let s = scene();
        let plain = ask(&s, "the book", &QueryOptions::default());
        assert_eq!(plain.matches.len(), 3);
        // Room switched off: the same ranking as the plain query.
        let off = QueryOptions {
            use_room: false,
            ..QueryOptions::default()
        };
        let a = ask(&s, "the book in the living room", &off);
        assert_eq!(a.levels.room, LevelStatus::Disabled);
        assert_eq!(a.matches, plain.matches);
        // No labelled rooms in the graph.
        let mut unlabelled = scene();
        unlabelled.rooms.iter_mut().for_each(|r| r.label.clear());
        let a = ask(
            &unlabelled,
            "the book in the living room",
            &QueryOptions::default(),
        );
        assert_eq!(a.levels.room, LevelStatus::MissingInGraph);
        assert_eq!(a.matches.len(), 3);
        assert!(a.notes[0].contains("no labelled rooms"), "{:?}", a.notes);
        // A room the graph does not have.
        let a = ask(&s, "the book in the garage", &QueryOptions::default());
        assert_eq!(a.levels.room, LevelStatus::NoMatch, "{:?}", a.notes);
        assert_eq!(a.matches.len(), 3);
        // An anchor the encoder does not know, or that the graph lacks.
        let a = ask(&s, "the book on the xqzvw", &QueryOptions::default());
        assert_eq!(a.levels.supporter, LevelStatus::UnknownWords);
        assert_eq!(a.levels.relation, LevelStatus::UnknownWords);
        assert_eq!(a.matches, plain.matches);
        let a = ask(&s, "the book on the toaster", &QueryOptions::default());
        assert_eq!(a.levels.supporter, LevelStatus::NoMatch);
        assert_eq!(a.matches, plain.matches);
        // Supporter switched off.
        let off = QueryOptions {
            use_supporter: false,
            ..QueryOptions::default()
        };
        let a = ask(&s, "the book under the desk", &off);
        assert_eq!(a.levels.supporter, LevelStatus::Disabled);
        assert_eq!(a.matches, plain.matches);
        // Relation kind switched off: both books at the desk count.
        let off = QueryOptions {
            use_relation: false,
            ..QueryOptions::default()
        };
        let a = ask(&s, "the book under the desk", &off);
        assert_eq!(a.levels.relation, LevelStatus::Disabled);
        assert!((score_of(&a, 1) - score_of(&a, 5)).abs() < 0.1);
        assert!(score_of(&a, 1) > score_of(&a, 3) + 0.2);
    }

    #[test]
    fn labels_alone_or_features_alone() {
        // Features of another dimension (like the 8-d example graph): labels decide.
        let mut s = scene();
        s.feature_dim = 8;
        s.objects.iter_mut().for_each(|o| o.feature = vec![0.5; 8]);
        assert_eq!(best(&s, "the book on the desk"), 1);
        let a = ask(&s, "the giraffe", &QueryOptions::default());
        assert!(a.matches.is_empty());
        // No labels or captions: features decide (and gate).
        let mut s = scene();
        s.objects.iter_mut().for_each(|o| {
            o.label.clear();
            o.caption.clear();
        });
        assert_eq!(best(&s, "the book in the living room"), 3);
        assert_eq!(best(&s, "the couch"), 4);
        assert!(
            ask(&s, "the toaster", &QueryOptions::default())
                .matches
                .is_empty()
        );
    }

    #[test]
    fn top_k_and_determinism() {
        let s = scene();
        let enc = VocabularyEncoder::new(minilm().clone());
        let index = QueryIndex::new(&s, &enc).unwrap();
        let p = EnglishParser::default();
        let one = QueryOptions {
            top_k: 1,
            ..QueryOptions::default()
        };
        let a = index.query_text(&p, "the book", &one).unwrap();
        assert_eq!(a.matches.len(), 1);
        let all = QueryOptions {
            top_k: 0,
            ..QueryOptions::default()
        };
        let a = index.query_text(&p, "the book", &all).unwrap();
        assert_eq!(a.matches.len(), 3);
        assert_eq!(a, index.query_text(&p, "the book", &all).unwrap());
        assert!(a.matches.windows(2).all(|w| w[0].score >= w[1].score));
        let Err(QueryError::Hook(e)) = index.query_text(&p, "  ", &all) else {
            panic!("an empty query is the parser's error");
        };
        assert_eq!(e.hook(), Some(HookKind::QueryParser));
        assert_eq!(e.context(), "query \"  \"");
        assert!(
            e.to_string()
                .starts_with("query parser failed on query \"  \": the query \"  \" is empty"),
            "{e}"
        );
        let source = std::error::Error::source(&e).expect("the grammar's error is the source");
        assert!(matches!(
            source.downcast_ref::<ParseError>(),
            Some(ParseError::Empty { .. })
        ));
    }

    #[test]
    fn compatibility_table() {
        use RelationLabel::*;
        for l in [OnTopOf, Inside, Under, NextTo] {
            assert_eq!(relation_compatibility(l, l), 1.0);
        }
        assert_eq!(relation_compatibility(Under, OnTopOf), 0.0);
        assert_eq!(relation_compatibility(OnTopOf, Inside), 0.6);
        assert_eq!(relation_compatibility(NextTo, Under), 0.3);
    }
}
