//! Text → feature-space vectors (paper §IV-A: the query's text feature is compared with the
//! objects' fused features). [`TextEncoder`] is the hook (Python passes CLIP's text tower or any
//! callable); [`VocabularyEncoder`] looks phrases up in a [`PhraseTable`] such as the bundled
//! all-MiniLM-L6-v2 table — the table the simulator draws object features from, so that a
//! category name encodes to the vector its simulated objects lie near.
//!
//! The fallback chain (`docs/query.md`):
//! 1. the whole phrase, normalised (lower case, `_`/`-` as spaces) — exactly what the
//!    simulator's `category_embedding` looks up first;
//! 2. otherwise a greedy longest-match split into table phrases ("wooden dining table" →
//!    "wooden" + "dining table"), skipping stop words, each unknown word replaced by
//!    3. the table phrase nearest to it by character-trigram Jaccard similarity (of `#word#`),
//!    when that is at least [`TRIGRAM_MIN_JACCARD`];
//! 4. the normalised mean of the pieces' vectors; no piece at all → [`EncodeError::Unknown`].

use crate::embedding::PhraseTable;
use crate::hooks::HookError;
use serde::Serialize;

/// Why a text could not be encoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EncodeError {
    /// Nothing but spaces and punctuation.
    #[error("cannot encode {text:?}: it has no words")]
    Empty {
        /// The text as given.
        text: String,
    },
    /// No word of the text is in the vocabulary, nor close to a word that is.
    #[error(
        "cannot encode {text:?}: none of its words is in the {model} vocabulary ({phrases} phrases) or close to one"
    )]
    Unknown {
        /// The text as given.
        text: String,
        /// The table's model.
        model: String,
        /// The table's size.
        phrases: usize,
    },
}

/// Maps text into the objects' feature space (a hook, see [`crate::hooks`]).
pub trait TextEncoder: Send + Sync {
    /// The dimension of every vector it returns.
    fn dim(&self) -> usize;
    /// The vector of `text`: [`TextEncoder::dim`] finite values, L2-normalised (similarities
    /// are cosines, so another norm does not change a ranking); `None` when the encoder has no
    /// vector for the text (no words, or none it knows: the retrieval says so and goes on);
    /// or the encoder's failure, which stops the retrieval ([`super::QueryError::Hook`]).
    /// A vector of another length or with a non-finite value is refused as the encoder's
    /// failure too.
    fn encode(&self, text: &str) -> Result<Option<Vec<f32>>, HookError>;
}

/// The least character-trigram Jaccard similarity at which an unknown word stands for a table
/// phrase. 1/3 keeps a doubled or dropped letter at the end of a short word ("bookk" → "book"
/// scores 3/6, "mugg" → "mug" 2/5) and refuses unrelated words ("giraffe" shares no trigram
/// with any household phrase).
pub const TRIGRAM_MIN_JACCARD: f64 = 1.0 / 3.0;

/// Words that carry no content and are skipped when a phrase is split (they are not matched
/// by trigrams either: "the" would otherwise drift to some table phrase).
const STOP_WORDS: &[&str] = &[
    "a", "an", "and", "any", "at", "for", "is", "it", "its", "my", "of", "one", "or", "some",
    "that", "the", "this", "to", "with",
];

/// How one piece of a phrase was encoded.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "how", rename_all = "snake_case")]
pub enum Piece {
    /// Words found as a table phrase.
    Phrase {
        /// The words.
        text: String,
    },
    /// An unknown word replaced by the nearest table phrase by trigrams.
    Trigram {
        /// The word.
        word: String,
        /// The table phrase used.
        nearest: String,
        /// Their trigram Jaccard similarity.
        jaccard: f64,
    },
    /// An unknown word with no phrase close enough: left out.
    Skipped {
        /// The word.
        word: String,
    },
}

/// An encoding with how it was made.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Encoding {
    /// The L2-normalised vector.
    #[serde(skip)]
    pub vector: Vec<f32>,
    /// Whether the whole phrase was in the table.
    pub exact: bool,
    /// The pieces, in text order (one `Phrase` piece when `exact`).
    pub pieces: Vec<Piece>,
}

/// The vocabulary-table encoder: exact phrase, then longest-match phrases, then trigram
/// neighbours of unknown words, averaged (see the module docs).
#[derive(Clone, Debug)]
pub struct VocabularyEncoder {
    table: PhraseTable,
    /// Per table phrase (in the table's order), its sorted trigram set.
    trigrams: Vec<(String, Vec<u32>)>,
    /// The longest phrase of the table, in words.
    max_words: usize,
}

/// The trigrams of `#word#` (spaces kept), each packed into a `u32` by its characters' code
/// points hashed together, sorted and deduplicated. Deterministic (no random hasher).
fn trigram_set(word: &str) -> Vec<u32> {
    let chars: Vec<char> = std::iter::once('#')
        .chain(word.chars())
        .chain(std::iter::once('#'))
        .collect();
    let mut out: Vec<u32> = chars
        .windows(3)
        .map(|w| {
            // FNV-1a over the three code points: collisions only merge trigrams, which
            // raises a similarity slightly and never breaks determinism.
            w.iter().fold(0x811c_9dc5u32, |h, c| {
                (h ^ u32::from(*c)).wrapping_mul(0x0100_0193)
            })
        })
        .collect();
    out.sort_unstable();
    out.dedup();
    out
}

/// |A ∩ B| / |A ∪ B| of two sorted, deduplicated sets.
fn jaccard(a: &[u32], b: &[u32]) -> f64 {
    let (mut i, mut j, mut both) = (0, 0, 0usize);
    while i < a.len() && j < b.len() {
        match a[i].cmp(&b[j]) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                both += 1;
                i += 1;
                j += 1;
            }
        }
    }
    let union = a.len() + b.len() - both;
    if union == 0 {
        0.0
    } else {
        both as f64 / union as f64
    }
}

/// The character-trigram Jaccard similarity of two texts (normalised, words joined by one
/// space), in [0, 1].
pub fn trigram_similarity(a: &str, b: &str) -> f64 {
    jaccard(
        &trigram_set(&normalise(a).join(" ")),
        &trigram_set(&normalise(b).join(" ")),
    )
}

/// Lower-case words of a text: `_` and `-` as spaces, other punctuation dropped.
pub fn normalise(text: &str) -> Vec<String> {
    let mut s = String::with_capacity(text.len());
    for c in text.to_lowercase().chars() {
        if c.is_alphanumeric() {
            s.push(c);
        } else if c == '\'' || c == '’' {
            // "kid's room" → "kids room".
        } else {
            s.push(' ');
        }
    }
    s.split_whitespace().map(str::to_string).collect()
}

impl VocabularyEncoder {
    /// An encoder over `table`.
    ///
    /// # Complexity
    /// O(p · l) for p phrases of l characters (the trigram index).
    pub fn new(table: PhraseTable) -> VocabularyEncoder {
        let trigrams = table
            .iter()
            .map(|(p, _)| (p.to_string(), trigram_set(p)))
            .collect();
        let max_words = table
            .iter()
            .map(|(p, _)| p.split(' ').count())
            .max()
            .unwrap_or(1);
        VocabularyEncoder {
            table,
            trigrams,
            max_words,
        }
    }

    /// The table.
    pub fn table(&self) -> &PhraseTable {
        &self.table
    }

    /// Whether the normalised text is a phrase of the table.
    pub fn knows(&self, text: &str) -> bool {
        self.table.get(&normalise(text).join(" ")).is_some()
    }

    /// The table phrase nearest to `word` by trigram Jaccard similarity, if at least
    /// [`TRIGRAM_MIN_JACCARD`]; ties go to the lexicographically first phrase.
    ///
    /// # Complexity
    /// O(p · t) for p phrases of t trigrams.
    pub fn nearest_phrase(&self, word: &str) -> Option<(&str, f64)> {
        let w = trigram_set(word);
        let mut best: Option<(&str, f64)> = None;
        for (p, t) in &self.trigrams {
            let j = jaccard(&w, t);
            if j >= TRIGRAM_MIN_JACCARD && best.is_none_or(|(_, b)| j > b) {
                best = Some((p.as_str(), j));
            }
        }
        best
    }

    /// Encodes `text` and says how (see the module docs for the chain).
    ///
    /// # Returns
    /// The encoding, [`EncodeError::Empty`] for a text without words, or
    /// [`EncodeError::Unknown`] when no piece could be encoded.
    ///
    /// # Complexity
    /// O(w · (m · log p + d)) for w words, longest phrase m words, p phrases, dimension d; plus
    /// O(p · t) per unknown word.
    pub fn explain(&self, text: &str) -> Result<Encoding, EncodeError> {
        let words = normalise(text);
        if words.is_empty() {
            return Err(EncodeError::Empty { text: text.into() });
        }
        let whole = words.join(" ");
        if let Some(v) = self.table.get(&whole) {
            return Ok(Encoding {
                vector: v.to_vec(),
                exact: true,
                pieces: vec![Piece::Phrase { text: whole }],
            });
        }
        let mut sum = vec![0.0f32; self.table.dim()];
        let mut used = 0usize;
        let mut pieces = Vec::new();
        let mut add = |v: &[f32], sum: &mut Vec<f32>| {
            sum.iter_mut().zip(v).for_each(|(s, x)| *s += x);
            used += 1;
        };
        let mut i = 0;
        while i < words.len() {
            // Longest table phrase starting here.
            let longest = (1..=self.max_words.min(words.len() - i))
                .rev()
                .find_map(|n| {
                    let p = words[i..i + n].join(" ");
                    self.table.get(&p).map(|v| (n, p, v))
                });
            if let Some((n, p, v)) = longest {
                add(v, &mut sum);
                pieces.push(Piece::Phrase { text: p });
                i += n;
                continue;
            }
            let w = &words[i];
            i += 1;
            if STOP_WORDS.contains(&w.as_str()) {
                continue;
            }
            match self.nearest_phrase(w) {
                Some((p, j)) => {
                    if let Some(v) = self.table.get(p) {
                        add(v, &mut sum);
                    }
                    pieces.push(Piece::Trigram {
                        word: w.clone(),
                        nearest: p.to_string(),
                        jaccard: j,
                    });
                }
                None => pieces.push(Piece::Skipped { word: w.clone() }),
            }
        }
        if used == 0 || !crate::feature::normalize(&mut sum) {
            return Err(EncodeError::Unknown {
                text: text.into(),
                model: self.table.model().to_string(),
                phrases: self.table.len(),
            });
        }
        Ok(Encoding {
            vector: sum,
            exact: false,
            pieces,
        })
    }
}

impl TextEncoder for VocabularyEncoder {
    fn dim(&self) -> usize {
        self.table.dim()
    }

    /// [`VocabularyEncoder::explain`]'s vector; `None` for [`EncodeError::Empty`] and
    /// [`EncodeError::Unknown`]. Never fails.
    fn encode(&self, text: &str) -> Result<Option<Vec<f32>>, HookError> {
        match self.explain(text) {
            Ok(e) => Ok(Some(e.vector)),
            Err(EncodeError::Empty { .. } | EncodeError::Unknown { .. }) => Ok(None),
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::feature::cosine;

    /// The bundled MiniLM table.
    pub(crate) fn minilm() -> &'static PhraseTable {
        crate::query::bundled::minilm()
    }

    pub(crate) fn encoder() -> &'static VocabularyEncoder {
        crate::query::bundled::minilm_encoder()
    }

    #[test]
    fn exact_phrase_is_the_table_vector() {
        let e = encoder();
        assert_eq!(
            e.explain("mug").unwrap().vector,
            minilm().get("mug").unwrap()
        );
        // Normalised like the simulator's category_embedding: case, '_' and '-'.
        assert_eq!(
            e.explain("Dining_Table").unwrap().vector,
            minilm().get("dining table").unwrap()
        );
        assert_eq!(
            e.explain("coffee-machine").unwrap().vector,
            minilm().get("coffee machine").unwrap()
        );
        let x = e.explain("living room").unwrap();
        assert!(x.exact);
        assert_eq!(e.dim(), 384);
    }

    #[test]
    fn multi_word_phrases_split_into_known_phrases() {
        let e = encoder();
        let x = e.explain("red dining table").unwrap();
        assert!(!x.exact);
        assert_eq!(
            x.pieces,
            vec![
                Piece::Phrase { text: "red".into() },
                Piece::Phrase {
                    text: "dining table".into()
                }
            ]
        );
        let t = minilm();
        let c_table = cosine(&x.vector, t.get("dining table").unwrap());
        let c_red = cosine(&x.vector, t.get("red").unwrap());
        assert!(c_table > 0.7 && c_red > 0.5, "{c_table} {c_red}");
        // Synonym-ish: "big comfy couch" lies nearer the sofa than the bed.
        let v = e.explain("the big comfy couch").unwrap().vector;
        assert!(
            cosine(&v, t.get("sofa").unwrap()) > cosine(&v, t.get("bed").unwrap()) + 0.1,
            "couch vs sofa/bed"
        );
        // Stop words are skipped, not fuzzy-matched.
        let x = e.explain("the chest of drawers").unwrap();
        assert_eq!(
            x.pieces,
            vec![Piece::Phrase {
                text: "chest of drawers".into()
            }]
        );
        let x = e.explain("cup of the tea").unwrap();
        assert!(
            x.pieces.iter().all(
                |p| !matches!(p, Piece::Trigram { word, .. } if word == "the" || word == "of")
            )
        );
    }

    #[test]
    fn unknown_words_fall_back_to_trigram_neighbours() {
        let e = encoder();
        let x = e.explain("bookk").unwrap();
        assert_eq!(
            x.pieces,
            vec![Piece::Trigram {
                word: "bookk".into(),
                nearest: "book".into(),
                jaccard: 0.5
            }]
        );
        assert_eq!(x.vector, minilm().get("book").unwrap());
        let v = e.explain("refridgerator").unwrap().vector;
        assert!(cosine(&v, minilm().get("fridge").unwrap()) > 0.9);
        // Known words stay; a hopeless word is skipped.
        let x = e.explain("red xqzvw mug").unwrap();
        assert!(x.pieces.contains(&Piece::Skipped {
            word: "xqzvw".into()
        }));
        assert!(cosine(&x.vector, minilm().get("mug").unwrap()) > 0.7);
    }

    #[test]
    fn all_unknown_and_empty_are_clear_errors() {
        let e = encoder();
        let err = e.explain("giraffe").unwrap_err();
        assert!(matches!(err, EncodeError::Unknown { .. }), "{err}");
        assert!(err.to_string().contains("\"giraffe\""), "{err}");
        assert!(err.to_string().contains("vocabulary"), "{err}");
        assert!(matches!(
            e.explain(" ?! ").unwrap_err(),
            EncodeError::Empty { .. }
        ));
        assert!(matches!(
            e.explain("the of").unwrap_err(),
            EncodeError::Unknown { .. }
        ));
    }

    #[test]
    fn the_hook_returns_none_for_unknown_and_empty_text() {
        let e: &dyn TextEncoder = encoder();
        assert_eq!(e.encode("giraffe"), Ok(None));
        assert_eq!(e.encode(" ?! "), Ok(None));
        assert_eq!(
            e.encode("mug").unwrap().as_deref(),
            minilm().get("mug"),
            "a known phrase is its table vector"
        );
    }

    #[test]
    fn deterministic_and_unit_norm() {
        let e = encoder();
        for t in ["red mug", "bookk on a shelff", "Television"] {
            let a = e.explain(t).unwrap().vector;
            let b = VocabularyEncoder::new(minilm().clone())
                .explain(t)
                .unwrap()
                .vector;
            assert_eq!(a, b);
            let n: f32 = a.iter().map(|x| x * x).sum();
            assert!((n - 1.0).abs() < 1e-5, "{t}: {n}");
        }
    }

    #[test]
    fn trigram_similarity() {
        assert!((jaccard(&trigram_set("book"), &trigram_set("book")) - 1.0).abs() < 1e-12);
        assert!((jaccard(&trigram_set("bookk"), &trigram_set("book")) - 0.5).abs() < 1e-12);
        assert_eq!(jaccard(&[], &[]), 0.0);
    }
}
