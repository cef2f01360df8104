//! Room labels (paper §III-B: an LLM names the room from the objects in it; design.md §4.2: a
//! `RoomLabeler` hook whose default is a deterministic, data-driven prior over an **open** list
//! of room phrases, scored through the text encoder).
//!
//! The default, [`PriorRoomLabeler`], answers from the open list [`RoomPriors::phrases`]
//! (at least [`ROOM_PHRASES`], 39 phrases):
//! 1. **Counts** (naive Bayes over the phrases the counts have rooms of):
//!    `score(t) = ln P(t) + Σ_objects ln P(c | t)`, with `P(t)` the share of counted rooms
//!    (add-½) and `P(c | t) = (count(c, t) + α) / (objects_t + α·V)` over the V counted
//!    categories.
//! 2. **A category the counts never saw** ("salt shaker") borrows the likelihoods of its
//!    [`BORROW_NEIGHBOURS`] nearest counted categories by the text encoder's cosine (softmax
//!    weights, β), mixed with the uniform `1/V` by how near the nearest is
//!    ([`PriorRoomLabeler::borrow_min_cos`]); an unknown word the encoder has no vector for is
//!    no evidence.
//! 3. **A phrase the counts never saw** ("staircase" in a table without staircases; "nursery")
//!    names the room when the mean cosine of the objects' words to it exceeds their mean cosine
//!    to the counted answer by [`PriorRoomLabeler::text_margin`]; a phrase within
//!    [`PriorRoomLabeler::synonym_cos`] of a counted one ("kitchenette" of "kitchen") is left to
//!    the counted one, which has data.
//!
//! A room with no objects, or none whose category the counts or the encoder know, is
//! [`UNKNOWN_ROOM`] with score 0, not a guess.
//!
//! The bundled counts (`crates/opg-core/data/room-priors.json`) are derived by
//! `cargo run --example derive_room_priors -p opg-eval` from generated worlds that are not
//! evaluation scenes (see its `source` field).

use super::model::SceneObject;
use crate::hooks::HookError;
use crate::query::TextEncoder;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Arc;

/// The label of a room without evidence (no objects, or none the labeler can read).
pub const UNKNOWN_ROOM: &str = "unknown";

/// The open list of room phrases the default labeler chooses from (design.md §4.2): every room
/// phrase of the bundled MiniLM table plus "closet" and "toilet" (rooms of the realistic worlds
/// that share an object's word). The query parser knows each of them as a room word.
pub const ROOM_PHRASES: &[&str] = &[
    "attic",
    "balcony",
    "basement",
    "bathroom",
    "bedroom",
    "classroom",
    "closet",
    "closet room",
    "corridor",
    "dining room",
    "entryway",
    "family room",
    "foyer",
    "garage",
    "guest room",
    "hall",
    "hallway",
    "home office",
    "kids room",
    "kitchen",
    "kitchenette",
    "laundry room",
    "living room",
    "lobby",
    "lounge",
    "master bedroom",
    "meeting room",
    "nursery",
    "office",
    "restroom",
    "sitting room",
    "staircase",
    "storage room",
    "study",
    "study room",
    "toilet",
    "toilet room",
    "utility room",
    "washroom",
];

/// A room label with the labeler's score in [0, 1].
#[derive(Clone, Debug, PartialEq)]
pub struct RoomLabel {
    /// The room type ("kitchen"); [`UNKNOWN_ROOM`] (or empty) for none.
    pub label: String,
    /// Score in [0, 1].
    pub score: f32,
}

/// Names a room from the objects in it (a hook, see [`crate::hooks`]).
pub trait RoomLabeler: Send + Sync {
    /// The label of a room holding `objects` (its supporters and regular objects, by id), or
    /// the labeler's failure, which stops the build ([`super::SceneGraphError::Hook`]).
    fn label_room(&self, objects: &[&SceneObject]) -> Result<RoomLabel, HookError>;
}

/// The value of [`RoomPriors::format`].
pub const ROOM_PRIORS_FORMAT: &str = "opg.room-priors";

/// Object-category → room-type counts over an open list of room phrases (the data behind
/// [`PriorRoomLabeler`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoomPriors {
    /// Always [`ROOM_PRIORS_FORMAT`].
    pub format: String,
    /// Format version: 2 (1, without `phrases`, is read too).
    pub version: u32,
    /// Where the counts come from.
    pub source: String,
    /// The room phrases a labeler may answer (version 2; with version 1, the keys of `rooms`).
    /// A phrase without rooms in `rooms` is scored through the text encoder alone.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub phrases: Vec<String>,
    /// Rooms seen per room type.
    pub rooms: BTreeMap<String, u64>,
    /// Per object category, objects seen per room type.
    pub counts: BTreeMap<String, BTreeMap<String, u64>>,
}

/// Why a room-priors table was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RoomPriorsError {
    /// Not JSON of the right shape.
    #[error("room priors: {0}")]
    Parse(String),
    /// Wrong format or version, or no rooms.
    #[error("room priors: {0}")]
    Invalid(String),
}

impl RoomPriors {
    /// Parses and checks a table.
    pub fn from_json(bytes: &[u8]) -> Result<RoomPriors, RoomPriorsError> {
        let p: RoomPriors =
            serde_json::from_slice(bytes).map_err(|e| RoomPriorsError::Parse(e.to_string()))?;
        if p.format != ROOM_PRIORS_FORMAT || !(1..=2).contains(&p.version) {
            return Err(RoomPriorsError::Invalid(format!(
                "field `format`/`version`: expected {ROOM_PRIORS_FORMAT:?} version 1 or 2, got {:?} version {}",
                p.format, p.version
            )));
        }
        if p.version == 1 && !p.phrases.is_empty() {
            return Err(RoomPriorsError::Invalid(
                "field `phrases`: version 1 has none (use version 2)".into(),
            ));
        }
        if p.rooms.values().all(|&n| n == 0) {
            return Err(RoomPriorsError::Invalid(
                "field `rooms`: no room type has a room".into(),
            ));
        }
        if let Some(p) = p.phrases.iter().find(|p| p.trim().is_empty()) {
            return Err(RoomPriorsError::Invalid(format!(
                "field `phrases`: an empty phrase {p:?}"
            )));
        }
        Ok(p)
    }

    /// The table as pretty JSON with a final newline (the bundled file's bytes).
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).unwrap_or_default();
        s.push('\n');
        s
    }

    /// The room phrases a labeler may answer: [`RoomPriors::phrases`] and every type of
    /// [`RoomPriors::rooms`], sorted and without duplicates.
    pub fn all_phrases(&self) -> Vec<String> {
        let mut v: Vec<String> = self
            .phrases
            .iter()
            .cloned()
            .chain(self.rooms.keys().cloned())
            .collect();
        v.sort();
        v.dedup();
        v
    }
}

/// The bundled table's bytes (`crates/opg-core/data/room-priors.json`).
pub const BUNDLED_ROOM_PRIORS: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/data/room-priors.json"
));

/// The text side of [`PriorRoomLabeler`]: the encoder and the vectors of the phrases and of the
/// categories the counts know, with their cosines.
#[derive(Clone)]
struct TextSide {
    encoder: Arc<dyn TextEncoder>,
    /// Per phrase (the labeler's phrase order): its vector, `None` when the encoder has none.
    phrase: Vec<Option<Vec<f32>>>,
    /// Per known category (the counts' order): its vector.
    category: Vec<Option<Vec<f32>>>,
    /// `cos[t][c]` for phrase t and known category c (the counts' order); `None` where either
    /// vector is missing.
    cos: Vec<Vec<Option<f32>>>,
}

/// How many known categories an unknown category borrows its counts from.
pub const BORROW_NEIGHBOURS: usize = 3;

/// The default room labeler: naive Bayes over [`RoomPriors`] mixed with text-encoder
/// similarities, over an open list of phrases (see the module docs for the model).
#[derive(Clone)]
pub struct PriorRoomLabeler {
    priors: RoomPriors,
    /// Phrases the labeler answers ([`RoomPriors::all_phrases`]).
    phrases: Vec<String>,
    /// Known categories in the counts' order, with their object counts per phrase index.
    categories: BTreeMap<String, usize>,
    /// `count[c][t]`.
    count: Vec<Vec<u64>>,
    /// Objects counted per phrase, rooms per phrase.
    objects_per: Vec<u64>,
    rooms_per: Vec<u64>,
    text: Option<TextSide>,
    /// Add-α smoothing of the per-type category likelihoods. Default 0.5: a category never seen
    /// in a type lowers it without vetoing it (labels can be confused).
    pub alpha: f64,
    /// Add-α smoothing of the room-type prior over the counted phrases. Default 0.5 (half a
    /// room).
    pub alpha_room: f64,
    /// β, the inverse temperature of the softmax over an unknown category's neighbours.
    /// Default 10: cosines of related MiniLM phrases differ by 0.1–0.3, so the nearest
    /// neighbour weighs e–e³ times the next. Not tuned: the held-out worlds have no unknown
    /// category (the ProcTHOR houses, which do, are evaluation scenes).
    pub beta: f64,
    /// The cosine to its nearest known category below which an unknown category's borrowed
    /// counts get no weight (weight rises linearly to 1 at cosine 1). Default 0.4.
    pub borrow_min_cos: f64,
    /// The cosine to a counted phrase at which a phrase the counts never saw counts as its
    /// synonym and is not answered ("kitchenette" 0.72 to "kitchen", "restroom" 0.87 to
    /// "bathroom"; "foyer" 0.68 to "hallway" stays, "nursery" 0.42 too). Default 0.65.
    pub synonym_cos: f64,
    /// How much higher the objects' mean word cosine to a phrase the counts never saw must be
    /// than to the counted answer for that phrase to name the room instead. Default 0.2: on
    /// held-out worlds, where every true type is counted, 0.1 renames 2–4 % of rooms wrongly
    /// and 0.2 none (`cargo run --release --example room_labels -p opg-eval`, docs/scene-graph.md).
    pub text_margin: f64,
}

impl std::fmt::Debug for PriorRoomLabeler {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PriorRoomLabeler")
            .field("source", &self.priors.source)
            .field("phrases", &self.phrases.len())
            .field("categories", &self.categories.len())
            .field("text", &self.text.is_some())
            .field("alpha", &self.alpha)
            .field("alpha_room", &self.alpha_room)
            .field("beta", &self.beta)
            .field("borrow_min_cos", &self.borrow_min_cos)
            .field("synonym_cos", &self.synonym_cos)
            .field("text_margin", &self.text_margin)
            .finish()
    }
}

fn cosine_f32(a: &[f32], b: &[f32]) -> f32 {
    crate::feature::cosine(a, b)
}

impl PriorRoomLabeler {
    /// A labeler over `priors` from the counts alone (no text encoder: only the phrases the
    /// counts have rooms for can be answered, and an unknown category is no evidence).
    pub fn new(priors: RoomPriors) -> PriorRoomLabeler {
        let phrases = priors.all_phrases();
        let index: BTreeMap<&str, usize> = phrases
            .iter()
            .enumerate()
            .map(|(i, p)| (p.as_str(), i))
            .collect();
        let mut categories = BTreeMap::new();
        let mut count = Vec::with_capacity(priors.counts.len());
        let mut objects_per = vec![0u64; phrases.len()];
        for (c, by_type) in &priors.counts {
            categories.insert(c.clone(), count.len());
            let mut row = vec![0u64; phrases.len()];
            for (t, &n) in by_type {
                if let Some(&i) = index.get(t.as_str()) {
                    row[i] += n;
                    objects_per[i] += n;
                }
            }
            count.push(row);
        }
        let rooms_per = phrases
            .iter()
            .map(|p| priors.rooms.get(p).copied().unwrap_or(0))
            .collect();
        PriorRoomLabeler {
            priors,
            phrases,
            categories,
            count,
            objects_per,
            rooms_per,
            text: None,
            alpha: 0.5,
            alpha_room: 0.5,
            beta: 10.0,
            borrow_min_cos: 0.4,
            synonym_cos: 0.65,
            text_margin: 0.2,
        }
    }

    /// A labeler over `priors` that scores phrases and categories through `encoder` too (the
    /// module docs' `P_text`). Encodes every phrase and known category once.
    ///
    /// # Errors
    /// The encoder's failure on a phrase or category (named).
    pub fn with_text_encoder(
        priors: RoomPriors,
        encoder: Arc<dyn TextEncoder>,
    ) -> Result<PriorRoomLabeler, HookError> {
        let mut l = PriorRoomLabeler::new(priors);
        let encode = |t: &str| -> Result<Option<Vec<f32>>, HookError> { encoder.encode(t) };
        let phrase: Vec<Option<Vec<f32>>> = l
            .phrases
            .iter()
            .map(|p| encode(p))
            .collect::<Result<_, _>>()?;
        let cats: Vec<Option<Vec<f32>>> = l
            .categories
            .keys()
            .map(|c| encode(c))
            .collect::<Result<_, _>>()?;
        let cos = phrase
            .iter()
            .map(|p| {
                cats.iter()
                    .map(|c| match (p, c) {
                        (Some(p), Some(c)) => Some(cosine_f32(p, c)),
                        _ => None,
                    })
                    .collect()
            })
            .collect();
        l.text = Some(TextSide {
            encoder,
            phrase,
            category: cats,
            cos,
        });
        Ok(l)
    }

    /// The labeler over the bundled table, scored through the bundled MiniLM phrase table
    /// (without the `bundled-phrases` feature: the counts alone).
    pub fn bundled() -> PriorRoomLabeler {
        // The bundled file is checked by a test; a broken build artefact still labels nothing
        // rather than panicking.
        let priors = RoomPriors::from_json(BUNDLED_ROOM_PRIORS.as_bytes()).unwrap_or(RoomPriors {
            format: ROOM_PRIORS_FORMAT.into(),
            version: 2,
            source: "empty".into(),
            phrases: Vec::new(),
            rooms: BTreeMap::new(),
            counts: BTreeMap::new(),
        });
        #[cfg(feature = "bundled-phrases")]
        {
            // The bundled table encoder never fails.
            if let Ok(l) =
                PriorRoomLabeler::with_text_encoder(priors.clone(), Arc::new(BundledText))
            {
                return l;
            }
        }
        PriorRoomLabeler::new(priors)
    }

    /// The table in use.
    pub fn priors(&self) -> &RoomPriors {
        &self.priors
    }

    /// The phrases this labeler can answer (those with rooms in the counts, and, with a text
    /// encoder, every other phrase the encoder has a vector for that is no synonym of a counted
    /// one), sorted.
    pub fn phrases(&self) -> Vec<&str> {
        (0..self.phrases.len())
            .filter(|&t| self.answerable(t))
            .map(|t| self.phrases[t].as_str())
            .collect()
    }

    /// The known categories an unknown one borrows its counts from: the
    /// [`BORROW_NEIGHBOURS`] nearest by cosine, weighted by a softmax of β · cosine, and the
    /// nearest cosine; `None` without a text encoder or a known category vector.
    fn borrow(&self, v: &[f32]) -> Option<(Vec<(usize, f64)>, f64)> {
        let x = self.text.as_ref()?;
        let mut near: Vec<(usize, f64)> = x
            .category
            .iter()
            .enumerate()
            .filter_map(|(c, e)| e.as_ref().map(|e| (c, f64::from(cosine_f32(e, v)))))
            .collect();
        near.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        near.truncate(BORROW_NEIGHBOURS);
        let max_cos = near.first()?.1;
        let logits: Vec<f64> = near.iter().map(|n| self.beta * n.1).collect();
        let lz = log_sum_exp(&logits)?;
        Some((
            near.iter()
                .zip(&logits)
                .map(|(n, l)| (n.0, (l - lz).exp()))
                .collect(),
            max_cos,
        ))
    }

    /// Whether phrase t can be answered: the counts have rooms of it, or the encoder has its
    /// vector and no counted phrase means the same (cosine below [`Self::synonym_cos`]: a
    /// synonym of a counted phrase is answered by that phrase, which has data).
    fn answerable(&self, t: usize) -> bool {
        if self.rooms_per[t] > 0 {
            return true;
        }
        let Some(x) = &self.text else { return false };
        let Some(v) = &x.phrase[t] else { return false };
        !(0..self.phrases.len()).any(|u| {
            self.rooms_per[u] > 0
                && x.phrase[u]
                    .as_ref()
                    .is_some_and(|w| f64::from(cosine_f32(v, w)) >= self.synonym_cos)
        })
    }
}

impl Default for PriorRoomLabeler {
    fn default() -> Self {
        PriorRoomLabeler::bundled()
    }
}

impl PriorRoomLabeler {
    /// `P(c | t)` for every counted candidate phrase t and known category c, add-α.
    fn likelihoods(&self, cands: &[usize]) -> Vec<Vec<f64>> {
        let v = self.categories.len();
        let vf = v as f64;
        cands
            .iter()
            .map(|&t| {
                let n_t = self.objects_per[t] as f64;
                (0..v)
                    .map(|c| (self.count[c][t] as f64 + self.alpha) / (n_t + self.alpha * vf))
                    .collect()
            })
            .collect()
    }

    /// The mean over `objects` (those the encoder has vectors for) of the cosine between the
    /// object's word and phrase t, per phrase in `phrases`; `None` without a text encoder or
    /// without a vector.
    fn mean_text_cos(
        &self,
        objects: &[&SceneObject],
        phrases: &[usize],
    ) -> Result<Option<Vec<f64>>, HookError> {
        let Some(x) = &self.text else { return Ok(None) };
        let mut sum = vec![0.0f64; phrases.len()];
        let mut n = 0usize;
        for o in objects {
            let row: Vec<Option<f32>> = match self.categories.get(&o.label) {
                Some(&c) => phrases.iter().map(|&t| x.cos[t][c]).collect(),
                None => match x.encoder.encode(&o.label)? {
                    Some(v) => phrases
                        .iter()
                        .map(|&t| x.phrase[t].as_ref().map(|p| cosine_f32(p, &v)))
                        .collect(),
                    None => continue,
                },
            };
            if row.iter().any(Option::is_none) {
                continue;
            }
            n += 1;
            for (s, c) in sum.iter_mut().zip(row) {
                *s += f64::from(c.unwrap_or(0.0));
            }
        }
        Ok((n > 0).then(|| sum.iter().map(|s| s / n as f64).collect()))
    }
}

impl RoomLabeler for PriorRoomLabeler {
    /// Fails only when its text encoder fails on a category the counts do not know.
    fn label_room(&self, objects: &[&SceneObject]) -> Result<RoomLabel, HookError> {
        let unknown = RoomLabel {
            label: UNKNOWN_ROOM.into(),
            score: 0.0,
        };
        let cands: Vec<usize> = (0..self.phrases.len())
            .filter(|&t| self.rooms_per[t] > 0)
            .collect();
        if objects.is_empty() || cands.is_empty() || self.categories.is_empty() {
            return Ok(unknown);
        }
        let t_n = cands.len() as f64;
        let vf = self.categories.len() as f64;
        let total_rooms: u64 = cands.iter().map(|&t| self.rooms_per[t]).sum();
        let mut score: Vec<f64> = cands
            .iter()
            .map(|&t| {
                ((self.rooms_per[t] as f64 + self.alpha_room)
                    / (total_rooms as f64 + self.alpha_room * t_n))
                    .ln()
            })
            .collect();
        let like = self.likelihoods(&cands);
        let mut evidence = false;
        for o in objects {
            if let Some(&c) = self.categories.get(&o.label) {
                evidence = true;
                for (k, s) in score.iter_mut().enumerate() {
                    *s += like[k][c].max(f64::MIN_POSITIVE).ln();
                }
                continue;
            }
            // A category the counts do not know borrows its nearest known categories'
            // likelihoods, weighted by how near they are (else it is no evidence).
            let Some(x) = &self.text else { continue };
            let Some(v) = x.encoder.encode(&o.label)? else {
                continue;
            };
            let Some((weights, max_cos)) = self.borrow(&v) else {
                continue;
            };
            let mu =
                ((max_cos - self.borrow_min_cos) / (1.0 - self.borrow_min_cos)).clamp(0.0, 1.0);
            if mu <= 0.0 {
                continue;
            }
            evidence = true;
            for (k, s) in score.iter_mut().enumerate() {
                let borrowed: f64 = weights.iter().map(|&(c, w)| w * like[k][c]).sum();
                *s += (mu * borrowed + (1.0 - mu) / vf)
                    .max(f64::MIN_POSITIVE)
                    .ln();
            }
        }
        let max = score.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let z: f64 = score.iter().map(|l| (l - max).exp()).sum();
        // Best first; ties go to the alphabetically first phrase.
        let mut order: Vec<usize> = (0..cands.len()).collect();
        order.sort_by(|&a, &b| {
            score[b]
                .total_cmp(&score[a])
                .then(self.phrases[cands[a]].cmp(&self.phrases[cands[b]]))
        });
        let best = order[0];
        let label_score = ((score[best] - max).exp() / z) as f32;
        // A phrase the counts never saw names the room when the objects' words point to it
        // clearly more than to the counted answer (without count evidence: to any counted
        // phrase): mean cosine higher by the margin.
        let uncounted: Vec<usize> = (0..self.phrases.len())
            .filter(|&t| self.rooms_per[t] == 0 && self.answerable(t))
            .collect();
        let reference: Vec<usize> = if evidence {
            vec![cands[best]]
        } else {
            cands.clone()
        };
        let mut phrases = uncounted.clone();
        phrases.extend(&reference);
        if let Some(mean) = self.mean_text_cos(objects, &phrases)? {
            let counted = mean[uncounted.len()..]
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max);
            let mut top: Option<(usize, f64)> = None;
            for (k, &t) in uncounted.iter().enumerate() {
                if mean[k] >= counted + self.text_margin && top.is_none_or(|(_, m)| mean[k] > m) {
                    top = Some((t, mean[k]));
                }
            }
            if let Some((t, m)) = top {
                return Ok(RoomLabel {
                    label: self.phrases[t].clone(),
                    score: if evidence {
                        label_score
                    } else {
                        m.clamp(0.0, 1.0) as f32
                    },
                });
            }
        }
        if !evidence {
            return Ok(unknown);
        }
        Ok(RoomLabel {
            label: self.phrases[cands[best]].clone(),
            score: label_score,
        })
    }
}

/// ln Σ exp(x), `None` for no terms.
fn log_sum_exp(x: &[f64]) -> Option<f64> {
    let m = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !m.is_finite() {
        return None;
    }
    Some(m + x.iter().map(|v| (v - m).exp()).sum::<f64>().ln())
}

/// The bundled MiniLM table encoder behind an `Arc` without copying the table.
#[cfg(feature = "bundled-phrases")]
struct BundledText;

#[cfg(feature = "bundled-phrases")]
impl TextEncoder for BundledText {
    fn dim(&self) -> usize {
        crate::query::bundled::minilm_encoder().dim()
    }
    fn encode(&self, text: &str) -> Result<Option<Vec<f32>>, HookError> {
        crate::query::bundled::minilm_encoder().encode(text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene_graph::objects::tests::obj;

    fn o(label: &str) -> SceneObject {
        obj(0, label, [0.0; 3], [1.0; 3])
    }

    fn label(l: &PriorRoomLabeler, labels: &[&str]) -> String {
        let objs: Vec<SceneObject> = labels.iter().map(|x| o(x)).collect();
        let refs: Vec<&SceneObject> = objs.iter().collect();
        l.label_room(&refs).unwrap().label
    }

    /// Two counted types: bedroom (bed, pillow) and kitchen (stove, fridge, pepper shaker).
    fn tiny() -> RoomPriors {
        RoomPriors::from_json(
            br#"{"format":"opg.room-priors","version":2,"source":"test","phrases":["staircase","nursery"],
            "rooms":{"bedroom":5,"kitchen":5},
            "counts":{"bed":{"bedroom":5},"pillow":{"bedroom":9},"stove":{"kitchen":5},
            "fridge":{"kitchen":5},"pepper shaker":{"kitchen":4}}}"#,
        )
        .unwrap()
    }

    #[test]
    fn bundled_table_labels_obvious_rooms() {
        let l = PriorRoomLabeler::bundled();
        assert!(l.priors().rooms.len() >= 15);
        assert!(l.phrases().len() >= 20, "{:?}", l.phrases());
        assert_eq!(label(&l, &["bed", "nightstand", "pillow"]), "bedroom");
        assert_eq!(label(&l, &["fridge", "stove"]), "kitchen");
        assert_eq!(
            label(&l, &["toilet", "toilet paper", "bathtub", "towel"]),
            "bathroom"
        );
        assert_eq!(label(&l, &["stairs"]), "staircase");
        assert_eq!(label(&l, &["bicycle", "box", "vacuum cleaner"]), "garage");
        assert_eq!(label(&l, &["washing machine", "basket"]), "laundry room");
        assert_eq!(label(&l, &["bench", "umbrella"]), "lobby");
        let (a, b) = (o("fridge"), o("stove"));
        let r = l.label_room(&[&a, &b]).unwrap();
        assert!(r.score > 0.5 && r.score <= 1.0, "{r:?}");
    }

    #[test]
    fn a_room_without_evidence_is_unknown_not_a_guess() {
        let l = PriorRoomLabeler::bundled();
        let r = l.label_room(&[]).unwrap();
        assert_eq!((r.label.as_str(), r.score), (UNKNOWN_ROOM, 0.0));
        // A word neither the counts nor the encoder know.
        assert_eq!(label(&l, &["qqxzv"]), UNKNOWN_ROOM);
        // Counts alone cannot read an unknown category.
        assert_eq!(
            label(&PriorRoomLabeler::new(tiny()), &["salt shaker"]),
            UNKNOWN_ROOM
        );
    }

    #[test]
    fn an_unknown_category_borrows_its_nearest_known_ones() {
        let l = PriorRoomLabeler::bundled();
        let tiny = PriorRoomLabeler::with_text_encoder(tiny(), Arc::new(BundledText)).unwrap();
        // "salt shaker" is not counted; its nearest counted category is "pepper shaker".
        assert!(!tiny.categories.contains_key("salt shaker"));
        assert_eq!(label(&tiny, &["salt shaker"]), "kitchen");
        assert_eq!(label(&tiny, &["salt shaker", "bed", "pillow"]), "bedroom");
        // The bundled labeler on a ProcTHOR-style kitchen full of categories it never counted.
        assert_eq!(
            label(
                &l,
                &["countertop", "salt shaker", "spatula", "toaster", "egg"]
            ),
            "kitchen"
        );
    }

    #[test]
    fn a_phrase_the_counts_never_saw_is_named_from_the_objects_words() {
        let text = PriorRoomLabeler::with_text_encoder(tiny(), Arc::new(BundledText)).unwrap();
        assert!(
            text.phrases().contains(&"staircase"),
            "{:?}",
            text.phrases()
        );
        assert_eq!(label(&text, &["stairs"]), "staircase");
        // Without the text side the counts can only say a counted type.
        let counts = PriorRoomLabeler::new(tiny());
        assert_eq!(counts.phrases(), vec!["bedroom", "kitchen"]);
        assert_ne!(label(&counts, &["stairs"]), "staircase");
        // A counted room keeps its counted label.
        assert_eq!(label(&text, &["bed", "pillow"]), "bedroom");
        // A synonym of a counted phrase is left to it.
        let mut p = tiny();
        p.phrases.push("kitchenette".into());
        let syn = PriorRoomLabeler::with_text_encoder(p, Arc::new(BundledText)).unwrap();
        assert!(!syn.phrases().contains(&"kitchenette"));
        assert_eq!(label(&syn, &["stove", "fridge"]), "kitchen");
    }

    #[test]
    fn bad_tables_are_named() {
        assert!(RoomPriors::from_json(b"{}").is_err());
        let e = RoomPriors::from_json(
            br#"{"format":"x","version":1,"source":"","rooms":{},"counts":{}}"#,
        )
        .unwrap_err();
        assert!(e.to_string().contains("format"), "{e}");
        let e = RoomPriors::from_json(
            br#"{"format":"opg.room-priors","version":1,"source":"","phrases":["a"],"rooms":{"a":1},"counts":{}}"#,
        )
        .unwrap_err();
        assert!(e.to_string().contains("phrases"), "{e}");
        let e = RoomPriors::from_json(
            br#"{"format":"opg.room-priors","version":2,"source":"","phrases":[" "],"rooms":{"a":1},"counts":{}}"#,
        )
        .unwrap_err();
        assert!(e.to_string().contains("empty phrase"), "{e}");
        // Version 1 (no phrases) still reads.
        let v1 = RoomPriors::from_json(
            br#"{"format":"opg.room-priors","version":1,"source":"","rooms":{"a":1},"counts":{}}"#,
        )
        .unwrap();
        assert_eq!(v1.all_phrases(), vec!["a".to_string()]);
    }
}
