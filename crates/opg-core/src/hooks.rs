//! Hooks: the places where code from outside (an LLM, a VLM, CLIP's text tower — Python
//! callables through the bindings, or any Rust type) takes over a decision of the pipeline
//! (design.md §4.1, §4.2, §4.6).
//!
//! | hook | trait | called by | asked about |
//! |---|---|---|---|
//! | caption hook | [`CaptionHook`] | [`crate::mapping::Mapper::finish`] | one final object |
//! | room labeler | [`RoomLabeler`] | [`crate::scene_graph::build_scene_graph_with`] | one room |
//! | relation labeler | [`RelationLabeler`] | the same | one candidate object pair |
//! | query parser | [`QueryParser`] | [`crate::query::QueryIndex::query_text`] | one query text |
//! | text encoder | [`TextEncoder`] | [`crate::query::QueryIndex`] | one phrase |
//!
//! Every hook trait is `Send + Sync` (a binding holds it as `Arc<dyn …>` and may call it from
//! any thread) and fallible: a hook returns a [`HookError`] with its own message (a Python
//! exception's text) and, optionally, the error behind it. The caller stamps the error with
//! which hook failed ([`HookKind`]) and on what (`"room 3"`, `"objects 4 and 7"`,
//! `"query \"the mug\""`), stops its stage and returns the error unchanged inside its own error
//! type (`MapError::Hook`, `SceneGraphError::Hook`, `BuildError::Hook`, `QueryError::Hook`).
//! Hooks are called one at a time in a fixed order (objects and rooms by id, pairs sorted), so
//! the first failure in that order is the one reported, whatever the thread count.
//!
//! [`Hooks`] holds the graph build's hooks as shared trait objects, the form a binding keeps;
//! its default is the deterministic built-in labelers.
//!
//! ```
//! use opg_core::hooks::{HookError, HookKind};
//! use opg_core::scene_graph::{RoomLabel, RoomLabeler, SceneObject};
//! struct Offline;
//! impl RoomLabeler for Offline {
//!     fn label_room(&self, _objects: &[&SceneObject]) -> Result<RoomLabel, HookError> {
//!         Err(HookError::new("the language model is not reachable"))
//!     }
//! }
//! // What a builder does with it (the context is the builder's):
//! let e = Offline.label_room(&[]).unwrap_err().in_call(HookKind::RoomLabeler, "room 3");
//! assert_eq!(e.to_string(), "room labeler failed on room 3: the language model is not reachable");
//! ```

pub use crate::mapping::CaptionHook;
pub use crate::query::{QueryParser, TextEncoder};
pub use crate::scene_graph::{RelationLabeler, RoomLabeler};

use crate::graph::build::BuildStage;
use std::error::Error;
use std::fmt;
use std::sync::Arc;

/// Which hook failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum HookKind {
    /// [`CaptionHook`]: an object's label and caption.
    CaptionHook,
    /// [`RoomLabeler`]: a room's label.
    RoomLabeler,
    /// [`RelationLabeler`]: an object pair's relation.
    RelationLabeler,
    /// [`QueryParser`]: a query's parts.
    QueryParser,
    /// [`TextEncoder`]: a phrase's vector.
    TextEncoder,
}

impl HookKind {
    /// The hook's name in messages ("room labeler").
    pub fn name(self) -> &'static str {
        match self {
            HookKind::CaptionHook => "caption hook",
            HookKind::RoomLabeler => "room labeler",
            HookKind::RelationLabeler => "relation labeler",
            HookKind::QueryParser => "query parser",
            HookKind::TextEncoder => "text encoder",
        }
    }
}

impl fmt::Display for HookKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A hook's failure: which hook, on what, its message, and the error behind it.
///
/// A hook builds it with [`HookError::new`] (a message) or [`HookError::with_source`] (a
/// message and the error behind it, e.g. a Python exception, which
/// [`std::error::Error::source`] returns). The pipeline stamps it with [`HookError::in_call`]
/// before returning it, so that [`HookError::hook`] and [`HookError::context`] say which hook
/// failed and on what; a hook need not know either.
///
/// Equality compares hook, context and message (the source is a trait object).
#[derive(Clone)]
pub struct HookError {
    hook: Option<HookKind>,
    context: String,
    message: String,
    source: Option<Arc<dyn Error + Send + Sync + 'static>>,
}

impl HookError {
    /// A failure with `message` (what went wrong, in the hook's words).
    pub fn new(message: impl Into<String>) -> HookError {
        HookError {
            hook: None,
            context: String::new(),
            message: message.into(),
            source: None,
        }
    }

    /// A failure with `message` caused by `source` (returned by [`Error::source`]).
    pub fn with_source(
        message: impl Into<String>,
        source: impl Into<Box<dyn Error + Send + Sync + 'static>>,
    ) -> HookError {
        HookError {
            source: Some(Arc::from(source.into())),
            ..HookError::new(message)
        }
    }

    /// Says which hook failed and what it was asked (`"room 3"`, `"objects 4 and 7"`,
    /// `"query \"the mug\""`): the caller's knowledge, which replaces whatever was set.
    pub fn in_call(mut self, hook: HookKind, context: impl Into<String>) -> HookError {
        self.hook = Some(hook);
        self.context = context.into();
        self
    }

    /// The hook that failed; `None` only before the pipeline stamped the error (inside the
    /// hook that made it).
    pub fn hook(&self) -> Option<HookKind> {
        self.hook
    }

    /// What the hook was asked ("room 3"); empty before the pipeline stamped the error.
    pub fn context(&self) -> &str {
        &self.context
    }

    /// The hook's own message.
    pub fn message(&self) -> &str {
        &self.message
    }
}

impl fmt::Display for HookError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.hook, self.context.is_empty()) {
            (Some(h), false) => write!(f, "{h} failed on {}: {}", self.context, self.message),
            (Some(h), true) => write!(f, "{h} failed: {}", self.message),
            (None, _) => f.write_str(&self.message),
        }
    }
}

impl fmt::Debug for HookError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("HookError")
            .field("hook", &self.hook)
            .field("context", &self.context)
            .field("message", &self.message)
            .field("source", &self.source.as_ref().map(|s| s.to_string()))
            .finish()
    }
}

impl PartialEq for HookError {
    fn eq(&self, other: &Self) -> bool {
        self.hook == other.hook && self.context == other.context && self.message == other.message
    }
}

impl Error for HookError {
    fn source(&self) -> Option<&(dyn Error + 'static)> {
        self.source.as_deref().map(|s| s as &(dyn Error + 'static))
    }
}

/// Called as each stage of the graph build starts.
pub type ProgressHook = dyn Fn(BuildStage) + Send + Sync;

/// The graph build's hooks ([`crate::graph::build::build_graph_with`]), held as shared trait
/// objects so that a binding can keep them without lifetimes. `None` (the default) is the
/// built-in, deterministic choice.
///
/// The other hooks go where they are used: the [`CaptionHook`] to
/// [`crate::mapping::Mapper::finish`], the [`QueryParser`] and [`TextEncoder`] to
/// [`crate::query::QueryIndex`].
#[derive(Clone, Default)]
pub struct Hooks {
    /// Names each room; default [`crate::scene_graph::PriorRoomLabeler::bundled`].
    pub room_labeler: Option<Arc<dyn RoomLabeler>>,
    /// Labels each candidate object pair; default a
    /// [`crate::scene_graph::GeometricRelationLabeler`] with the build configuration's
    /// object tolerances.
    pub relation_labeler: Option<Arc<dyn RelationLabeler>>,
    /// Told as each stage starts; default nothing.
    pub progress: Option<Arc<ProgressHook>>,
}

impl fmt::Debug for Hooks {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let set = |b: bool| if b { "custom" } else { "default" };
        f.debug_struct("Hooks")
            .field("room_labeler", &set(self.room_labeler.is_some()))
            .field("relation_labeler", &set(self.relation_labeler.is_some()))
            .field("progress", &self.progress.is_some())
            .finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_names_hook_context_and_message_and_keeps_the_source() {
        let io = std::io::Error::other("connection refused");
        let e = HookError::with_source("the model server did not answer", io)
            .in_call(HookKind::RelationLabeler, "objects 4 and 7");
        assert_eq!(
            e.to_string(),
            "relation labeler failed on objects 4 and 7: the model server did not answer"
        );
        assert_eq!(e.hook(), Some(HookKind::RelationLabeler));
        assert_eq!(e.context(), "objects 4 and 7");
        assert_eq!(e.message(), "the model server did not answer");
        assert_eq!(e.source().unwrap().to_string(), "connection refused");
        // Clones share the source; equality ignores it.
        let c = e.clone();
        assert!(c.source().is_some());
        assert_eq!(
            c,
            HookError::new(e.message()).in_call(HookKind::RelationLabeler, "objects 4 and 7")
        );
        // Unstamped: the message alone, no source.
        let bare = HookError::new("boom");
        assert_eq!(bare.to_string(), "boom");
        assert!(bare.source().is_none() && bare.hook().is_none());
        assert_ne!(bare, c);
    }
}
