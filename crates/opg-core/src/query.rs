//! Open-vocabulary object query (paper §IV-A, design.md §4.6, `docs/query.md`): a
//! [`QueryParser`] splits the text into target, relation + anchor and room; a [`TextEncoder`]
//! maps phrases into the objects' feature space; [`QueryIndex`] retrieves hierarchically
//! room → supporter → target and explains its ranking, or says that no object matches.
//!
//! ```
//! use opg_core::query::EnglishParser;
//! let q = EnglishParser::default().parse_english("Find the red mug on the table in the kitchen.")?;
//! assert_eq!(q.target, "red mug");
//! assert_eq!(q.relation.as_ref().map(|r| r.anchor.as_str()), Some("table"));
//! assert_eq!(q.room.as_deref(), Some("kitchen"));
//! # Ok::<(), opg_core::query::ParseError>(())
//! ```

#[cfg(feature = "bundled-phrases")]
pub mod bundled;
pub mod encode;
mod explain;
#[cfg(feature = "text-model")]
pub mod model;
pub mod parse;
pub mod retrieve;

pub use encode::{EncodeError, Encoding, Piece, TextEncoder, VocabularyEncoder};
pub use parse::{EnglishParser, ParseError, ParsedQuery, QueryParser, RelationClause};
pub use retrieve::{
    AnchorScore, Candidate, Evidence, Explanation, LevelStatus, Levels, NoMatch, QueryAnswer,
    QueryError, QueryIndex, QueryMatch, QueryOptions, RoomScore, SceneSource, SharedQueryIndex,
    TargetScore, query_scene,
};
