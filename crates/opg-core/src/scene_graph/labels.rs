//! Room labels (paper §III-B: an LLM names the room from the objects in it; design.md §4.2: a
//! `RoomLabeler` hook whose default is a deterministic, data-driven prior).
//!
//! The default, [`PriorRoomLabeler`], is a naive-Bayes vote: `P(type | objects) ∝ P(type) ·
//! Π P(category | type)` with add-α smoothing, over a table of how often each object category
//! stands in each room type ([`RoomPriors`]). The bundled table (`crates/opg-core/data/room-priors.json`)
//! is derived by `cargo run --example derive_room_priors -p opg-eval` from generated apartments
//! and imported ProcTHOR houses that are not evaluation scenes (see its `source` field).

use super::model::SceneObject;
use crate::hooks::HookError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A room label with the labeler's score in [0, 1].
#[derive(Clone, Debug, PartialEq)]
pub struct RoomLabel {
    /// The room type ("kitchen"); empty for none.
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

/// Object-category → room-type counts (the data behind [`PriorRoomLabeler`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoomPriors {
    /// Always [`ROOM_PRIORS_FORMAT`].
    pub format: String,
    /// Format version (1).
    pub version: u32,
    /// Where the counts come from.
    pub source: String,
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
        if p.format != ROOM_PRIORS_FORMAT || p.version != 1 {
            return Err(RoomPriorsError::Invalid(format!(
                "field `format`/`version`: expected {ROOM_PRIORS_FORMAT:?} version 1, got {:?} version {}",
                p.format, p.version
            )));
        }
        if p.rooms.values().all(|&n| n == 0) {
            return Err(RoomPriorsError::Invalid(
                "field `rooms`: no room type has a room".into(),
            ));
        }
        Ok(p)
    }

    /// The table as pretty JSON with a final newline (the bundled file's bytes).
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).unwrap_or_default();
        s.push('\n');
        s
    }
}

/// The bundled table's bytes (`crates/opg-core/data/room-priors.json`).
pub const BUNDLED_ROOM_PRIORS: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/data/room-priors.json"
));

/// The default room labeler: naive Bayes over [`RoomPriors`].
#[derive(Clone, Debug, PartialEq)]
pub struct PriorRoomLabeler {
    priors: RoomPriors,
    /// Add-α smoothing of the per-type category likelihoods. Default 0.5: a category never seen
    /// in a type lowers it without vetoing it (labels can be confused).
    pub alpha: f64,
}

impl PriorRoomLabeler {
    /// A labeler over `priors`.
    pub fn new(priors: RoomPriors) -> PriorRoomLabeler {
        PriorRoomLabeler { priors, alpha: 0.5 }
    }

    /// The labeler over the bundled table.
    pub fn bundled() -> PriorRoomLabeler {
        // The bundled file is checked by a test; a broken build artefact still labels nothing
        // rather than panicking.
        let priors = RoomPriors::from_json(BUNDLED_ROOM_PRIORS.as_bytes()).unwrap_or(RoomPriors {
            format: ROOM_PRIORS_FORMAT.into(),
            version: 1,
            source: "empty".into(),
            rooms: BTreeMap::new(),
            counts: BTreeMap::new(),
        });
        PriorRoomLabeler::new(priors)
    }

    /// The table in use.
    pub fn priors(&self) -> &RoomPriors {
        &self.priors
    }
}

impl Default for PriorRoomLabeler {
    fn default() -> Self {
        PriorRoomLabeler::bundled()
    }
}

impl RoomLabeler for PriorRoomLabeler {
    /// Never fails.
    fn label_room(&self, objects: &[&SceneObject]) -> Result<RoomLabel, HookError> {
        let p = &self.priors;
        let total_rooms: u64 = p.rooms.values().sum();
        if total_rooms == 0 {
            return Ok(RoomLabel {
                label: String::new(),
                score: 0.0,
            });
        }
        let vocab = p.counts.len().max(1) as f64;
        let mut per_type_objects: BTreeMap<&str, u64> = BTreeMap::new();
        for by_type in p.counts.values() {
            for (t, &n) in by_type {
                *per_type_objects.entry(t.as_str()).or_default() += n;
            }
        }
        // Log posterior per type (BTreeMap order: ties go to the alphabetically first type).
        let mut logp: Vec<(&str, f64)> = p
            .rooms
            .iter()
            .filter(|&(_, &n)| n > 0)
            .map(|(t, &n)| {
                let mut l = (n as f64 / total_rooms as f64).ln();
                let denom = per_type_objects.get(t.as_str()).copied().unwrap_or(0) as f64
                    + self.alpha * vocab;
                for o in objects {
                    if let Some(by_type) = p.counts.get(&o.label) {
                        let c = by_type.get(t).copied().unwrap_or(0) as f64;
                        l += ((c + self.alpha) / denom).ln();
                    }
                }
                (t.as_str(), l)
            })
            .collect();
        let max = logp.iter().map(|x| x.1).fold(f64::NEG_INFINITY, f64::max);
        let z: f64 = logp.iter().map(|x| (x.1 - max).exp()).sum();
        logp.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(b.0)));
        let (label, l) = logp[0];
        Ok(RoomLabel {
            label: label.to_string(),
            score: ((l - max).exp() / z) as f32,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene_graph::objects::tests::obj;

    #[test]
    fn bundled_table_parses_and_labels_obvious_rooms() {
        let l = PriorRoomLabeler::bundled();
        assert!(l.priors().rooms.len() >= 4);
        let o = |label: &str| obj(0, label, [0.0; 3], [1.0; 3]);
        let (a, b, c) = (o("bed"), o("nightstand"), o("pillow"));
        assert_eq!(l.label_room(&[&a, &b, &c]).unwrap().label, "bedroom");
        let (a, b) = (o("fridge"), o("stove"));
        let r = l.label_room(&[&a, &b]).unwrap();
        assert_eq!(r.label, "kitchen");
        assert!(r.score > 0.5 && r.score <= 1.0);
        let (a, b) = (o("toilet"), o("toilet paper"));
        assert_eq!(l.label_room(&[&a, &b]).unwrap().label, "bathroom");
    }

    #[test]
    fn bad_tables_are_named() {
        assert!(RoomPriors::from_json(b"{}").is_err());
        let e = RoomPriors::from_json(
            br#"{"format":"x","version":1,"source":"","rooms":{},"counts":{}}"#,
        )
        .unwrap_err();
        assert!(e.to_string().contains("format"), "{e}");
    }
}
