//! Query parsing (paper §IV-A: the query names a target, optionally a supporter or anchor with a
//! relation, optionally a room). [`QueryParser`] is the hook (Python may pass an LLM);
//! [`EnglishParser`] is the deterministic default grammar, documented in `docs/query.md`.

use crate::hooks::HookError;
use crate::scene_graph::RelationLabel;
use serde::Serialize;

/// A query split into its parts. Phrases are lower-case, without articles or punctuation; the
/// head noun of the target and of the anchor is singular ("books" → "book"); adjectives stay
/// ("red mug"), so that the encoder sees them.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct ParsedQuery {
    /// What to find ("red mug").
    pub target: String,
    /// The relation of the target to a supporter or anchor object, when the query names one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub relation: Option<RelationClause>,
    /// The room the target is in ("living room"), when the query names one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub room: Option<String>,
    /// Clauses the grammar recognised but does not use (a second relation, which would
    /// describe the anchor, or a second object phrase), as written after normalisation.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub ignored: Vec<String>,
}

impl ParsedQuery {
    /// A query for `target` alone (no relation, no room).
    pub fn object(target: &str) -> ParsedQuery {
        ParsedQuery {
            target: target.to_string(),
            relation: None,
            room: None,
            ignored: Vec::new(),
        }
    }
}

/// "… `preposition` the `anchor`": the target's relation to another object.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct RelationClause {
    /// The scene-graph relation the preposition stands for.
    pub label: RelationLabel,
    /// The preposition as written ("on", "next to", "beside").
    pub preposition: String,
    /// The supporter or anchor object ("desk").
    pub anchor: String,
}

/// Why a query could not be parsed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ParseError {
    /// Nothing but spaces, punctuation or command words ("find", "please").
    #[error("the query {query:?} is empty: write what to find, e.g. \"the book on the desk\"")]
    Empty {
        /// The query as given.
        query: String,
    },
    /// Only clauses that qualify an object ("on the desk", "in the kitchen"), no object.
    #[error(
        "the query {query:?} names no object to find, only where it is: put the object first, e.g. \"the mug {clause}\""
    )]
    NoTarget {
        /// The query as given.
        query: String,
        /// The first clause found.
        clause: String,
    },
    /// A preposition with nothing after it ("the mug on").
    #[error("the query {query:?} ends its clause {preposition:?} without an object or room")]
    MissingAnchor {
        /// The query as given.
        query: String,
        /// The dangling preposition.
        preposition: String,
    },
}

/// Splits a query into target, relation and room (a hook, see [`crate::hooks`]).
pub trait QueryParser: Send + Sync {
    /// Parses one query, or says why it cannot (the retrieval stops with
    /// [`super::QueryError::Hook`], naming the query).
    fn parse(&self, query: &str) -> Result<ParsedQuery, HookError>;
}

/// Room words the default grammar knows besides the room labeler's open list
/// ([`crate::scene_graph::labels::ROOM_PHRASES`], all known too): a phrase ending in one of
/// them, or in "room", names a room.
pub const ROOM_WORDS: &[&str] = &[
    "den",
    "laundry",
    "lavatory",
    "pantry",
    "playroom",
    "stairwell",
];

/// Room words that also name an object ("the brush next to the toilet"): a room only after
/// "in", "inside", "within" or "into" ("the towel in the toilet").
pub const OBJECT_ROOM_WORDS: &[&str] = &["toilet"];

/// Prepositions and the relation each stands for, as token sequences. Proximity words without a
/// scene-graph label of their own ("near", "behind", "in front of", "at") map to
/// [`RelationLabel::NextTo`]; "above" maps to [`RelationLabel::OnTopOf`] (the scene graph has no
/// "above" edge; an object above another is on top of it or on a shelf over it).
const PREPOSITIONS: &[(&[&str], RelationLabel)] = &[
    (&["on", "top", "of"], RelationLabel::OnTopOf),
    (&["in", "front", "of"], RelationLabel::NextTo),
    (&["next", "to"], RelationLabel::NextTo),
    (&["close", "to"], RelationLabel::NextTo),
    (&["near", "to"], RelationLabel::NextTo),
    (&["adjacent", "to"], RelationLabel::NextTo),
    (&["inside", "of"], RelationLabel::Inside),
    (&["on"], RelationLabel::OnTopOf),
    (&["onto"], RelationLabel::OnTopOf),
    (&["atop"], RelationLabel::OnTopOf),
    (&["upon"], RelationLabel::OnTopOf),
    (&["above"], RelationLabel::OnTopOf),
    (&["in"], RelationLabel::Inside),
    (&["inside"], RelationLabel::Inside),
    (&["within"], RelationLabel::Inside),
    (&["into"], RelationLabel::Inside),
    (&["under"], RelationLabel::Under),
    (&["underneath"], RelationLabel::Under),
    (&["below"], RelationLabel::Under),
    (&["beneath"], RelationLabel::Under),
    (&["beside"], RelationLabel::NextTo),
    (&["by"], RelationLabel::NextTo),
    (&["near"], RelationLabel::NextTo),
    (&["nearby"], RelationLabel::NextTo),
    (&["at"], RelationLabel::NextTo),
    (&["behind"], RelationLabel::NextTo),
    (&["against"], RelationLabel::NextTo),
    (&["alongside"], RelationLabel::NextTo),
    (&["around"], RelationLabel::NextTo),
];

/// Command and politeness openings, stripped from the front (repeatedly, longest first).
const OPENINGS: &[&[&str]] = &[
    &["i", "would", "like", "to", "go", "to"],
    &["where", "can", "i", "find"],
    &["i", "am", "looking", "for"],
    &["i", "would", "like", "to"],
    &["take", "me", "to"],
    &["bring", "me", "to"],
    &["lead", "me", "to"],
    &["guide", "me", "to"],
    &["i", "want", "to"],
    &["i", "need", "to"],
    &["navigate", "to"],
    &["search", "for"],
    &["look", "for"],
    &["looking", "for"],
    &["can", "you"],
    &["could", "you"],
    &["would", "you"],
    &["will", "you"],
    &["let", "us"],
    &["show", "me"],
    &["find", "me"],
    &["get", "me"],
    &["go", "to"],
    &["move", "to"],
    &["head", "to"],
    &["drive", "to"],
    &["walk", "to"],
    &["where", "is"],
    &["where", "are"],
    &["the", "location", "of"],
    &["please"],
    &["hey"],
    &["ok"],
    &["okay"],
    &["robot"],
    &["lets"],
    &["find"],
    &["locate"],
    &["fetch"],
    &["reach"],
    &["go"],
    &["where"],
];

/// Closings stripped from the end.
const CLOSINGS: &[&[&str]] = &[&["for", "me"], &["please"], &["now"]];

/// Determiners and possessives, dropped from phrases (they carry no content for the encoder).
const DETERMINERS: &[&str] = &[
    "the", "a", "an", "some", "any", "my", "our", "your", "this", "that", "these", "those", "his",
    "her", "their",
];

/// Articles that start a new noun phrase inside a clause ("in the kitchen the mug").
const ARTICLES: &[&str] = &["the", "a", "an"];

/// Words of a relative clause or a posture, dropped at the end of a phrase ("the mug that is"
/// before "on the table", "the book lying" before "on the desk").
const FILLERS: &[&str] = &[
    "that", "which", "who", "is", "are", "was", "were", "be", "being", "sits", "sitting", "sit",
    "lies", "lying", "located", "placed", "put", "standing", "stands", "kept", "stored", "resting",
    "rests", "hanging", "hangs", "left", "found", "there",
];

/// Plurals that do not follow the rules (or that the rules would break).
const IRREGULAR_PLURALS: &[(&str, &str)] = &[
    ("children", "child"),
    ("cookies", "cookie"),
    ("feet", "foot"),
    ("halves", "half"),
    ("knives", "knife"),
    ("leaves", "leaf"),
    ("loaves", "loaf"),
    ("men", "man"),
    ("mice", "mouse"),
    ("movies", "movie"),
    ("people", "person"),
    ("potatoes", "potato"),
    ("scarves", "scarf"),
    ("shelves", "shelf"),
    ("teeth", "tooth"),
    ("tomatoes", "tomato"),
    ("women", "woman"),
];

/// Words that end in "s" but are not plurals (or have no singular in use).
const INVARIANT_S: &[&str] = &[
    "blinds", "clothes", "glasses", "jeans", "news", "pants", "scissors", "series", "shorts",
    "species", "stairs", "tissues", "towels",
];

/// The singular of an English noun: irregular forms, "-ies" → "-y", "-(s|sh|ch|x|z)es" → drop
/// "es", otherwise drop a final "s" except after "s", "u" or "i" ("glass", "bus", "tennis").
///
/// # Complexity
/// O(length of the word + irregular table).
pub fn singular(word: &str) -> String {
    if let Some((_, s)) = IRREGULAR_PLURALS.iter().find(|(p, _)| *p == word) {
        return (*s).to_string();
    }
    if INVARIANT_S.contains(&word) || word.len() <= 3 {
        // "glasses" stays: it names spectacles as often as drinking glasses, and the table
        // knows "glass"; the encoder's trigram fallback joins them when it must.
        return word.to_string();
    }
    if let Some(stem) = word.strip_suffix("ies")
        && stem.len() >= 2
    {
        return format!("{stem}y");
    }
    for suffix in ["sses", "shes", "ches", "xes", "zes"] {
        if word.ends_with(suffix) {
            return word[..word.len() - 2].to_string();
        }
    }
    if word.ends_with("ss") || word.ends_with("us") || word.ends_with("is") {
        return word.to_string();
    }
    match word.strip_suffix('s') {
        Some(stem) => stem.to_string(),
        None => word.to_string(),
    }
}

/// The default English grammar (`docs/query.md`):
///
/// ```text
/// query    := opening* clause ("," | clause)* closing*
/// clause   := [preposition] phrase
/// phrase   := determiner* word+ filler*         (a new article starts a new phrase)
/// ```
///
/// The first clause without a preposition is the target; a prepositional clause whose phrase
/// ends in a room word is the room; the first other prepositional clause is the relation
/// (preposition → [`RelationLabel`], its phrase the anchor); later ones are `ignored`.
#[derive(Clone, Debug)]
pub struct EnglishParser {
    room_words: Vec<String>,
}

impl Default for EnglishParser {
    fn default() -> Self {
        let mut room_words: Vec<String> = ROOM_WORDS
            .iter()
            .chain(crate::scene_graph::labels::ROOM_PHRASES)
            .map(|s| (*s).to_string())
            .collect();
        room_words.sort();
        room_words.dedup();
        Self { room_words }
    }
}

impl EnglishParser {
    /// The grammar with [`ROOM_WORDS`], the room labeler's phrases and `extra` room types
    /// (e.g. a graph's room labels), lower-cased; the label of a room without evidence
    /// ([`crate::scene_graph::labels::UNKNOWN_ROOM`]) is not a room word.
    pub fn with_room_words<I, S>(extra: I) -> EnglishParser
    where
        I: IntoIterator<Item = S>,
        S: AsRef<str>,
    {
        let mut p = EnglishParser::default();
        for w in extra {
            let w = normalise_words(w.as_ref()).join(" ");
            if !w.is_empty()
                && w != crate::scene_graph::labels::UNKNOWN_ROOM
                && !p.room_words.contains(&w)
            {
                p.room_words.push(w);
            }
        }
        p
    }

    /// Whether a phrase after a preposition meaning `label` names a room: it ends in a room
    /// word, or its last word is "room"; a word of [`OBJECT_ROOM_WORDS`] only after an "in".
    fn is_room(&self, words: &[&str], label: RelationLabel) -> bool {
        if words.len() >= 2 && words.last() == Some(&"room") {
            return true;
        }
        self.room_words.iter().any(|r| {
            let r: Vec<&str> = r.split(' ').collect();
            words.len() >= r.len()
                && words[words.len() - r.len()..] == r[..]
                && (label == RelationLabel::Inside
                    || !OBJECT_ROOM_WORDS.contains(&r.join(" ").as_str()))
        })
    }
}

/// One clause: its preposition (if any) and its phrase's words.
struct Clause<'a> {
    preposition: Option<(&'static [&'static str], RelationLabel)>,
    words: Vec<&'a str>,
}

/// Lower-case words of `text`: contractions expanded, apostrophes dropped, every other
/// non-alphanumeric character a separator. Commas, semicolons and colons become a "," token.
fn tokens(text: &str) -> Vec<String> {
    let lower = text.to_lowercase().replace(['’', '‘'], "'");
    let mut spaced = String::with_capacity(lower.len());
    for c in lower.chars() {
        match c {
            ',' | ';' | ':' => spaced.push_str(" , "),
            '\'' => spaced.push('\''),
            c if c.is_alphanumeric() => spaced.push(c),
            _ => spaced.push(' '),
        }
    }
    let mut out = Vec::new();
    for w in spaced.split_whitespace() {
        let w = match w {
            "where's" => "where is",
            "what's" => "what is",
            "that's" => "that is",
            "it's" => "it is",
            "let's" => "lets",
            "i'd" => "i would",
            "i'm" => "i am",
            other => other,
        };
        for part in w.split(' ') {
            let part: String = part
                .strip_suffix("'s")
                .unwrap_or(part)
                .chars()
                .filter(|c| *c != '\'')
                .collect();
            if !part.is_empty() {
                out.push(part);
            }
        }
    }
    out
}

/// `tokens` without the comma tokens: the words of a phrase, for comparing labels.
fn normalise_words(text: &str) -> Vec<String> {
    tokens(text).into_iter().filter(|t| t != ",").collect()
}

/// Removes every opening sequence at the front and closing sequence at the end.
fn strip_openings_and_closings(words: &mut Vec<String>) {
    loop {
        let hit = OPENINGS
            .iter()
            .find(|o| words.len() >= o.len() && words.iter().zip(o.iter()).all(|(w, o)| w == o));
        match hit {
            Some(o) => {
                words.drain(..o.len());
            }
            None => break,
        }
        // A comma right after an opening ("please, find …").
        while words.first().is_some_and(|w| w == ",") {
            words.remove(0);
        }
    }
    loop {
        while words.last().is_some_and(|w| w == ",") {
            words.pop();
        }
        let hit = CLOSINGS.iter().find(|c| {
            words.len() >= c.len()
                && words[words.len() - c.len()..]
                    .iter()
                    .zip(c.iter())
                    .all(|(w, c)| w == c)
        });
        match hit {
            Some(c) => words.truncate(words.len() - c.len()),
            None => break,
        }
    }
}

/// The preposition starting at `words[i]`, longest first.
fn preposition_at(words: &[String], i: usize) -> Option<(&'static [&'static str], RelationLabel)> {
    PREPOSITIONS
        .iter()
        .find(|(p, _)| {
            words.len() >= i + p.len()
                && words[i..i + p.len()]
                    .iter()
                    .zip(p.iter())
                    .all(|(w, p)| w == p)
        })
        .map(|(p, l)| (*p, *l))
}

/// Splits the words into clauses at prepositions, commas, and articles that follow a content
/// word (the start of a new noun phrase).
fn clauses(words: &[String]) -> Vec<Clause<'_>> {
    let mut out: Vec<Clause<'_>> = Vec::new();
    let mut current = Clause {
        preposition: None,
        words: Vec::new(),
    };
    let has_content = |c: &Clause<'_>| c.words.iter().any(|w| !DETERMINERS.contains(w));
    let mut i = 0;
    while i < words.len() {
        let w = words[i].as_str();
        if w == "," {
            out.push(std::mem::replace(
                &mut current,
                Clause {
                    preposition: None,
                    words: Vec::new(),
                },
            ));
            i += 1;
            continue;
        }
        if let Some(p) = preposition_at(words, i) {
            out.push(std::mem::replace(
                &mut current,
                Clause {
                    preposition: Some(p),
                    words: Vec::new(),
                },
            ));
            i += p.0.len();
            continue;
        }
        if ARTICLES.contains(&w) && has_content(&current) {
            out.push(std::mem::replace(
                &mut current,
                Clause {
                    preposition: None,
                    words: Vec::new(),
                },
            ));
        }
        current.words.push(w);
        i += 1;
    }
    out.push(current);
    out.retain(|c| c.preposition.is_some() || !c.words.is_empty());
    out
}

/// The content words of a phrase: determiners dropped, trailing fillers dropped.
fn content<'a>(words: &[&'a str]) -> Vec<&'a str> {
    let mut w: Vec<&str> = words
        .iter()
        .copied()
        .filter(|w| !DETERMINERS.contains(w))
        .collect();
    while w.last().is_some_and(|x| FILLERS.contains(x)) {
        w.pop();
    }
    // A leading filler goes, except where it names a room with the next word ("sitting room").
    while w.first().is_some_and(|x| FILLERS.contains(x)) && w.get(1) != Some(&"room") {
        w.remove(0);
    }
    w
}

/// A noun phrase with its last word (the head noun) singular.
fn noun_phrase(words: &[&str]) -> String {
    let mut out: Vec<String> = words.iter().map(|w| (*w).to_string()).collect();
    if let Some(last) = out.last_mut() {
        *last = singular(last);
    }
    out.join(" ")
}

impl QueryParser for EnglishParser {
    /// [`EnglishParser::parse_english`], its [`ParseError`] as the message and the source.
    fn parse(&self, query: &str) -> Result<ParsedQuery, HookError> {
        self.parse_english(query)
            .map_err(|e| HookError::with_source(e.to_string(), e))
    }
}

impl EnglishParser {
    /// Parses with the default grammar.
    ///
    /// # Errors
    /// [`ParseError`]: no words, no object, or a preposition without its object.
    ///
    /// # Complexity
    /// O(words × (prepositions + openings)).
    pub fn parse_english(&self, query: &str) -> Result<ParsedQuery, ParseError> {
        let mut words = tokens(query);
        strip_openings_and_closings(&mut words);
        let clauses = clauses(&words);
        let mut target: Option<String> = None;
        let mut relation: Option<RelationClause> = None;
        let mut room: Option<String> = None;
        let mut ignored = Vec::new();
        let mut first_clause: Option<String> = None;
        for c in &clauses {
            let words = content(&c.words);
            let Some((prep_words, label)) = c.preposition else {
                if words.is_empty() {
                    continue;
                }
                let phrase = noun_phrase(&words);
                if target.is_none() {
                    target = Some(phrase);
                } else {
                    ignored.push(words.join(" "));
                }
                continue;
            };
            let preposition = prep_words.join(" ");
            if words.is_empty() {
                return Err(ParseError::MissingAnchor {
                    query: query.to_string(),
                    preposition,
                });
            }
            if first_clause.is_none() {
                first_clause = Some(format!("{preposition} the {}", words.join(" ")));
            }
            if self.is_room(&words, label) {
                if room.is_none() {
                    room = Some(words.join(" "));
                } else {
                    ignored.push(format!("{preposition} {}", words.join(" ")));
                }
            } else if relation.is_none() && target.is_some() {
                relation = Some(RelationClause {
                    label,
                    preposition,
                    anchor: noun_phrase(&words),
                });
            } else {
                // A relation before any target ("on the desk, the book") would be the
                // target's; a second relation describes the anchor ("on the table by the
                // window"), which the retrieval does not use.
                if relation.is_none() && target.is_none() {
                    relation = Some(RelationClause {
                        label,
                        preposition,
                        anchor: noun_phrase(&words),
                    });
                } else {
                    ignored.push(format!("{preposition} {}", words.join(" ")));
                }
            }
        }
        match target {
            Some(target) => Ok(ParsedQuery {
                target,
                relation,
                room,
                ignored,
            }),
            None => match first_clause {
                Some(clause) => Err(ParseError::NoTarget {
                    query: query.to_string(),
                    clause,
                }),
                None => Err(ParseError::Empty {
                    query: query.to_string(),
                }),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use RelationLabel::{Inside, NextTo, OnTopOf, Under};

    fn q(
        target: &str,
        rel: Option<(RelationLabel, &str, &str)>,
        room: Option<&str>,
    ) -> ParsedQuery {
        ParsedQuery {
            target: target.into(),
            relation: rel.map(|(label, preposition, anchor)| RelationClause {
                label,
                preposition: preposition.into(),
                anchor: anchor.into(),
            }),
            room: room.map(Into::into),
            ignored: Vec::new(),
        }
    }

    #[test]
    fn every_room_phrase_of_the_labeler_is_a_room_word() {
        let p = EnglishParser::default();
        for room in crate::scene_graph::labels::ROOM_PHRASES {
            let q = p.parse_english(&format!("the cup in the {room}")).unwrap();
            assert_eq!(q.room.as_deref(), Some(*room), "{room}");
            assert_eq!(q.target, "cup", "{room}");
        }
        // A graph's `unknown` room is no room word.
        let p = EnglishParser::with_room_words(["unknown", "wine cellar"]);
        let q = p.parse_english("the cup in the unknown").unwrap();
        assert_eq!(q.room, None);
        let q = p.parse_english("the bottle in the wine cellar").unwrap();
        assert_eq!(q.room.as_deref(), Some("wine cellar"));
    }

    #[test]
    fn phrasings() {
        let cases: Vec<(&str, ParsedQuery)> = vec![
            // Objects alone: articles, case, punctuation, commands, plurals.
            ("mug", q("mug", None, None)),
            ("the mug", q("mug", None, None)),
            ("The Mug.", q("mug", None, None)),
            ("a mug!", q("mug", None, None)),
            ("  the   MUG ?? ", q("mug", None, None)),
            ("find the mug", q("mug", None, None)),
            ("Find me a mug, please.", q("mug", None, None)),
            ("go to the sofa", q("sofa", None, None)),
            ("Take me to the fridge!", q("fridge", None, None)),
            (
                "where is the remote control?",
                q("remote control", None, None),
            ),
            ("Where's my laptop?", q("laptop", None, None)),
            ("where are the books", q("book", None, None)),
            (
                "navigate to the coffee table",
                q("coffee table", None, None),
            ),
            ("show me the plants", q("plant", None, None)),
            ("can you find the pillows", q("pillow", None, None)),
            ("I want to go to the bed", q("bed", None, None)),
            (
                "please, locate the dining table",
                q("dining table", None, None),
            ),
            ("look for the boxes", q("box", None, None)),
            ("find the knives", q("knife", None, None)),
            ("find the shelves", q("shelf", None, None)),
            ("the glasses", q("glasses", None, None)),
            ("find the batteries", q("battery", None, None)),
            ("find the dishes", q("dish", None, None)),
            ("the benches", q("bench", None, None)),
            ("the glass", q("glass", None, None)),
            ("the tv-stand", q("tv stand", None, None)),
            ("the wine_bottle", q("wine bottle", None, None)),
            // Adjectives stay in the target.
            ("the red mug", q("red mug", None, None)),
            (
                "find the big blue ceramic vase",
                q("big blue ceramic vase", None, None),
            ),
            ("the yellow pillows", q("yellow pillow", None, None)),
            // Relations.
            (
                "the book on the desk",
                q("book", Some((OnTopOf, "on", "desk")), None),
            ),
            (
                "book on desk",
                q("book", Some((OnTopOf, "on", "desk")), None),
            ),
            (
                "the mug on top of the table",
                q("mug", Some((OnTopOf, "on top of", "table")), None),
            ),
            (
                "the mug that is on the table",
                q("mug", Some((OnTopOf, "on", "table")), None),
            ),
            (
                "the bread which is inside the fridge",
                q("bread", Some((Inside, "inside", "fridge")), None),
            ),
            (
                "the box in the shelving unit",
                q("box", Some((Inside, "in", "shelving unit")), None),
            ),
            (
                "the shoes under the bed",
                q("shoe", Some((Under, "under", "bed")), None),
            ),
            (
                "the cat beneath the tables",
                q("cat", Some((Under, "beneath", "table")), None),
            ),
            (
                "the lamp next to the sofa",
                q("lamp", Some((NextTo, "next to", "sofa")), None),
            ),
            (
                "the chair beside the desk",
                q("chair", Some((NextTo, "beside", "desk")), None),
            ),
            (
                "the plant near the window",
                q("plant", Some((NextTo, "near", "window")), None),
            ),
            (
                "the stool by the kitchen counter",
                q("stool", Some((NextTo, "by", "kitchen counter")), None),
            ),
            (
                "the rug in front of the couch",
                q("rug", Some((NextTo, "in front of", "couch")), None),
            ),
            (
                "the book lying on the desk",
                q("book", Some((OnTopOf, "on", "desk")), None),
            ),
            (
                "the pillows that are on the beds",
                q("pillow", Some((OnTopOf, "on", "bed")), None),
            ),
            (
                "find the red mug that's on the coffee table",
                q("red mug", Some((OnTopOf, "on", "coffee table")), None),
            ),
            (
                "the candle close to the vase",
                q("candle", Some((NextTo, "close to", "vase")), None),
            ),
            // Rooms.
            ("the mug in the kitchen", q("mug", None, Some("kitchen"))),
            (
                "the book in the living room",
                q("book", None, Some("living room")),
            ),
            (
                "the bed in the master bedroom",
                q("bed", None, Some("master bedroom")),
            ),
            ("the towel in the toilet", q("towel", None, Some("toilet"))),
            (
                "the brush next to the toilet",
                q("brush", Some((NextTo, "next to", "toilet")), None),
            ),
            (
                "the box on the staircase",
                q("box", None, Some("staircase")),
            ),
            (
                "a towel in the bathroom",
                q("towel", None, Some("bathroom")),
            ),
            (
                "the chair in the dining room",
                q("chair", None, Some("dining room")),
            ),
            (
                "the lamp in the laundry room",
                q("lamp", None, Some("laundry room")),
            ),
            (
                "the stool inside the guest room",
                q("stool", None, Some("guest room")),
            ),
            (
                "the printer in the office",
                q("printer", None, Some("office")),
            ),
            ("the office chair", q("office chair", None, None)),
            ("the kitchen cabinet", q("kitchen cabinet", None, None)),
            (
                "in the kitchen, the kettle",
                q("kettle", None, Some("kitchen")),
            ),
            // Room + relation, in every order.
            (
                "the book on the desk in the living room",
                q("book", Some((OnTopOf, "on", "desk")), Some("living room")),
            ),
            (
                "in the kitchen, the mug next to the kettle",
                q("mug", Some((NextTo, "next to", "kettle")), Some("kitchen")),
            ),
            (
                "in the kitchen the mug next to the kettle",
                q("mug", Some((NextTo, "next to", "kettle")), Some("kitchen")),
            ),
            (
                "the mug in the kitchen next to the kettle",
                q("mug", Some((NextTo, "next to", "kettle")), Some("kitchen")),
            ),
            (
                "go to the vase that is on the cabinet in the dining room",
                q(
                    "vase",
                    Some((OnTopOf, "on", "cabinet")),
                    Some("dining room"),
                ),
            ),
            (
                "Take me to the pillow on the bed in the bedroom, please!",
                q("pillow", Some((OnTopOf, "on", "bed")), Some("bedroom")),
            ),
            (
                "where is the book which is inside the bookshelf in the office?",
                q(
                    "book",
                    Some((Inside, "inside", "bookshelf")),
                    Some("office"),
                ),
            ),
            (
                "In the living room: the remote on the tv stand",
                q(
                    "remote",
                    Some((OnTopOf, "on", "tv stand")),
                    Some("living room"),
                ),
            ),
            (
                "on the desk, the laptop",
                q("laptop", Some((OnTopOf, "on", "desk")), None),
            ),
            (
                "the bread in the fridge in the kitchen",
                q("bread", Some((Inside, "in", "fridge")), Some("kitchen")),
            ),
        ];
        assert!(cases.len() >= 50, "{} phrasings", cases.len());
        let p = EnglishParser::default();
        for (text, want) in cases {
            assert_eq!(p.parse_english(text), Ok(want), "{text:?}");
        }
    }

    #[test]
    fn later_clauses_are_kept_as_ignored() {
        let p = EnglishParser::default();
        let got = p
            .parse_english("the mug on the table by the window")
            .unwrap();
        assert_eq!(got.relation.unwrap().anchor, "table");
        assert_eq!(got.ignored, vec!["by window".to_string()]);
        let got = p.parse_english("the mug, the kettle").unwrap();
        assert_eq!(got.target, "mug");
        assert_eq!(got.ignored, vec!["kettle".to_string()]);
    }

    #[test]
    fn extra_room_words() {
        let p = EnglishParser::with_room_words(["Sun Porch"]);
        assert_eq!(
            p.parse_english("the chair on the sun porch").unwrap(),
            q("chair", None, Some("sun porch"))
        );
        // Without it the porch is an anchor.
        let d = EnglishParser::default()
            .parse_english("the chair on the sun porch")
            .unwrap();
        assert_eq!(d.relation.unwrap().anchor, "sun porch");
    }

    #[test]
    fn errors_say_what_is_wrong() {
        let p = EnglishParser::default();
        for empty in ["", "   ", "?!.", "find", "please, find the", "go to"] {
            let e = p.parse_english(empty).unwrap_err();
            assert!(matches!(e, ParseError::Empty { .. }), "{empty:?}: {e}");
            assert!(e.to_string().contains("is empty"), "{e}");
        }
        let e = p.parse_english("on the desk").unwrap_err();
        assert!(matches!(e, ParseError::NoTarget { .. }), "{e}");
        assert!(e.to_string().contains("names no object"), "{e}");
        let e = p.parse_english("in the kitchen").unwrap_err();
        assert!(matches!(e, ParseError::NoTarget { .. }), "{e}");
        let e = p.parse_english("the mug on").unwrap_err();
        assert_eq!(
            e,
            ParseError::MissingAnchor {
                query: "the mug on".into(),
                preposition: "on".into()
            }
        );
        assert!(e.to_string().contains("\"on\""), "{e}");
    }

    #[test]
    fn singulars() {
        for (p, s) in [
            ("books", "book"),
            ("mugs", "mug"),
            ("boxes", "box"),
            ("couches", "couch"),
            ("glass", "glass"),
            ("bus", "bus"),
            ("tennis", "tennis"),
            ("stairs", "stairs"),
            ("mice", "mouse"),
            ("cookies", "cookie"),
            ("candies", "candy"),
            ("tv", "tv"),
            ("pies", "pie"),
        ] {
            assert_eq!(singular(p), s, "{p}");
        }
    }
}
