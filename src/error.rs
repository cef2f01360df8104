//! One error type for the whole library surface: [`Error`], with a [`ErrorKind`] per family
//! (file format, configuration, input, hook, I/O). Every crate's error converts into it
//! (`?` works across crates), and a binding maps the kind to its own exception class
//! (`opg.FileFormatError`, `opg.ConfigError`, `opg.InputError`, `opg.HookError`, `OSError`).
//!
//! The message is the crate error's own (it names the file, the field, the frame or the hook);
//! [`Error::source`](std::error::Error::source) continues with that error's cause, so a
//! printed chain never repeats a line. The original error stays reachable with
//! [`Error::downcast_ref`], and a hook's failure with [`Error::hook`].

use crate::core::hooks::HookError;
use std::fmt;

/// Which family an error belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ErrorKind {
    /// A file (graph, fused, recording, scene, model table) is not what its format says:
    /// wrong magic, bad checksum, truncated, a record that breaks the format's rules.
    FileFormat,
    /// A configuration value is out of its range, or a configuration file does not parse.
    Config,
    /// Data handed in is unusable: a non-finite pose, a feature of the wrong dimension, an
    /// unknown node, an empty query, a route that cannot be planned.
    Input,
    /// A hook (caption hook, room or relation labeler, query parser, text encoder) failed.
    Hook,
    /// The operating system refused a read or a write.
    Io,
}

impl ErrorKind {
    /// The family's name, as in messages ("file format").
    pub fn name(self) -> &'static str {
        match self {
            ErrorKind::FileFormat => "file format",
            ErrorKind::Config => "config",
            ErrorKind::Input => "input",
            ErrorKind::Hook => "hook",
            ErrorKind::Io => "I/O",
        }
    }
}

impl fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An error from any opg crate, with its family.
pub struct Error {
    kind: ErrorKind,
    inner: Box<dyn std::error::Error + Send + Sync + 'static>,
    /// The hook's failure, taken when the error was converted (crate errors show a hook's
    /// failure transparently, so the source chain skips it).
    hook: Option<HookError>,
}

impl Error {
    /// Wraps `error` as a `kind` error.
    pub fn new(
        kind: ErrorKind,
        error: impl Into<Box<dyn std::error::Error + Send + Sync + 'static>>,
    ) -> Error {
        Error {
            kind,
            inner: error.into(),
            hook: None,
        }
    }

    /// The family.
    pub fn kind(&self) -> ErrorKind {
        self.kind
    }

    /// The crate error this came from, when it is a `T`.
    pub fn downcast_ref<T: std::error::Error + 'static>(&self) -> Option<&T> {
        self.inner.downcast_ref::<T>()
    }

    /// The hook's failure, when a hook failed (its source is the hook's own error, e.g. a
    /// Python exception).
    pub fn hook(&self) -> Option<&HookError> {
        self.hook.as_ref()
    }

    /// The crate error this came from.
    pub fn into_inner(self) -> Box<dyn std::error::Error + Send + Sync + 'static> {
        self.inner
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(&self.inner, f)
    }
}

impl fmt::Debug for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Error")
            .field("kind", &self.kind)
            .field("inner", &self.inner)
            .finish()
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        // The message is the inner error's: continue with its cause, not with it again.
        self.inner.source()
    }
}

/// The family of a crate error (variant by variant where a crate's error spans several).
pub trait Classify {
    /// The family.
    fn kind(&self) -> ErrorKind;

    /// The hook's failure inside, if a hook failed.
    fn hook_error(&self) -> Option<&HookError> {
        None
    }
}

macro_rules! into_error {
    ($($ty:ty),* $(,)?) => {
        $(impl From<$ty> for Error {
            fn from(e: $ty) -> Error {
                Error { kind: e.kind(), hook: e.hook_error().cloned(), inner: Box::new(e) }
            }
        })*
    };
}

/// `impl Classify for T` by a `match` on the variants.
/// With `hooks { … }`: also `hook_error`, `None` for every variant not listed.
macro_rules! classify {
    ($ty:ty { $($arm:pat => $kind:expr),* $(,)? }) => {
        impl Classify for $ty {
            fn kind(&self) -> ErrorKind {
                match self {
                    $($arm => $kind),*
                }
            }
        }
    };
    ($ty:ty { $($arm:pat => $kind:expr),* $(,)? } hooks { $($harm:pat => $hook:expr),* $(,)? }) => {
        impl Classify for $ty {
            fn kind(&self) -> ErrorKind {
                match self {
                    $($arm => $kind),*
                }
            }
            fn hook_error(&self) -> Option<&HookError> {
                match self {
                    $($harm => $hook,)*
                    #[allow(unreachable_patterns)]
                    _ => None,
                }
            }
        }
    };
}

macro_rules! one_kind {
    ($kind:expr => $($ty:ty),* $(,)?) => {
        $(impl Classify for $ty {
            fn kind(&self) -> ErrorKind {
                $kind
            }
        })*
    };
}

use crate::core::container::ContainerError;
use crate::core::embedding::EmbeddingError;
use crate::core::fused::FusedError;
use crate::core::graph::build::BuildError;
use crate::core::graph::node_link::NodeLinkError;
use crate::core::graph::{GraphError, InvalidGraph};
use crate::core::mapping::{GivenObjectsError, MapError};
use crate::core::observation::ObservationError;
use crate::core::path_graph::PathGraphError;
use crate::core::pipeline::{ConfigFileError, PipelineError};
use crate::core::query::{EncodeError, ParseError, QueryError};
use crate::core::recording::RecordingError;
use crate::core::route::RouteError;
use crate::core::scene_graph::{OccupancyError, RoomPriorsError, SceneGraphError};
use crate::retrieve::RetrieveError;
use crate::servo::{NavigatorError, ServoError};
use crate::viz::RenderError;

impl Classify for HookError {
    fn kind(&self) -> ErrorKind {
        ErrorKind::Hook
    }
    fn hook_error(&self) -> Option<&HookError> {
        Some(self)
    }
}
one_kind!(ErrorKind::FileFormat => EmbeddingError, NodeLinkError, RoomPriorsError, InvalidGraph);
one_kind!(ErrorKind::Input => ObservationError, ParseError, EncodeError, RouteError);

classify!(GivenObjectsError {
    GivenObjectsError::Config(c) => c.kind(),
    _ => ErrorKind::Input,
});

impl Classify for ContainerError {
    fn kind(&self) -> ErrorKind {
        match self.root() {
            ContainerError::Io { .. } => ErrorKind::Io,
            _ => ErrorKind::FileFormat,
        }
    }
}

impl Classify for FusedError {
    fn kind(&self) -> ErrorKind {
        match self.root() {
            FusedError::Container(c) => c.kind(),
            _ => ErrorKind::FileFormat,
        }
    }
}

classify!(GraphError {
    GraphError::Container(c) => c.kind(),
    GraphError::InFile { source, .. } => source.kind(),
    _ => ErrorKind::FileFormat,
});

classify!(RecordingError {
    RecordingError::Io { .. } | RecordingError::Write { .. } => ErrorKind::Io,
    _ => ErrorKind::FileFormat,
});

classify!(MapError {
    MapError::Config { .. } => ErrorKind::Config,
    MapError::Hook(_) => ErrorKind::Hook,
    _ => ErrorKind::Input,
} hooks {
    MapError::Hook(h) => Some(h),
});

classify!(OccupancyError {
    OccupancyError::Config { .. } => ErrorKind::Config,
    _ => ErrorKind::Input,
});

classify!(SceneGraphError {
    SceneGraphError::Occupancy(o) => o.kind(),
    SceneGraphError::Config { .. } => ErrorKind::Config,
    SceneGraphError::Hook(_) => ErrorKind::Hook,
    _ => ErrorKind::Input,
} hooks {
    SceneGraphError::Hook(h) => Some(h),
});

classify!(PathGraphError {
    PathGraphError::Config { .. } => ErrorKind::Config,
    _ => ErrorKind::Input,
});

classify!(BuildError {
    BuildError::SceneGraph(e) => e.kind(),
    BuildError::PathGraph(e) => e.kind(),
    BuildError::Hook(_) => ErrorKind::Hook,
    BuildError::Invalid(_) => ErrorKind::Input,
} hooks {
    BuildError::Hook(h) => Some(h),
    BuildError::SceneGraph(e) => e.hook_error(),
});

classify!(QueryError {
    QueryError::Hook(_) => ErrorKind::Hook,
    _ => ErrorKind::Input,
} hooks {
    QueryError::Hook(h) => Some(h),
});

classify!(RetrieveError {
    RetrieveError::Config { .. } => ErrorKind::Config,
    _ => ErrorKind::Input,
});

classify!(ServoError {
    ServoError::Config { .. } => ErrorKind::Config,
    _ => ErrorKind::Input,
});

classify!(NavigatorError {
    NavigatorError::Servo(e) => e.kind(),
    NavigatorError::Config { .. } | NavigatorError::PreparedForOtherServo { .. } => ErrorKind::Config,
    NavigatorError::Localizer(e) => e.kind(),
    NavigatorError::Query(e) => e.kind(),
    _ => ErrorKind::Input,
} hooks {
    NavigatorError::Query(e) => e.hook_error(),
});

classify!(RenderError {
    RenderError::Io { .. } => ErrorKind::Io,
    _ => ErrorKind::Input,
});

classify!(ConfigFileError {
    ConfigFileError::Io { .. } => ErrorKind::Io,
    ConfigFileError::Parse { .. } => ErrorKind::Config,
});

classify!(PipelineError {
    PipelineError::Config(e) => e.kind(),
    PipelineError::Io { .. } => ErrorKind::Io,
    PipelineError::Recording(e) => e.kind(),
    PipelineError::Fused(e) => e.kind(),
    PipelineError::Map { error, .. } => error.kind(),
    PipelineError::MapperConfigForFused { .. } => ErrorKind::Input,
} hooks {
    PipelineError::Map { error, .. } => error.hook_error(),
});

into_error!(
    HookError,
    EmbeddingError,
    NodeLinkError,
    RoomPriorsError,
    InvalidGraph,
    ObservationError,
    ParseError,
    EncodeError,
    RouteError,
    ContainerError,
    FusedError,
    GraphError,
    RecordingError,
    MapError,
    GivenObjectsError,
    OccupancyError,
    SceneGraphError,
    PathGraphError,
    BuildError,
    QueryError,
    RetrieveError,
    ServoError,
    NavigatorError,
    RenderError,
    ConfigFileError,
    PipelineError,
);

impl From<std::io::Error> for Error {
    fn from(e: std::io::Error) -> Error {
        Error::new(ErrorKind::Io, e)
    }
}

// The simulator's and the evaluation's errors: with the command line (feature `cli`), which
// brings those crates; the bindings use the facade without them.
#[cfg(feature = "cli")]
mod sim;

/// `Result` with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_send_sync<T: Send + Sync + 'static>() {}

    #[test]
    fn every_family_is_reached_and_the_message_is_the_crate_errors() {
        assert_send_sync::<Error>();
        // A truncated graph file: its format's family, with the file named once.
        let dir = std::env::temp_dir().join(format!("opg-error-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("short.opg");
        std::fs::write(&p, b"OPGGRAPH").unwrap();
        let e: Error = crate::core::graph::ObjectPathGraph::load(&p)
            .unwrap_err()
            .into();
        assert_eq!(e.kind(), ErrorKind::FileFormat, "{e}");
        let text = e.to_string();
        assert_eq!(text.matches("short.opg").count(), 1, "{text}");
        // A missing file: I/O.
        let e: Error = crate::core::graph::ObjectPathGraph::load(&dir.join("absent.opg"))
            .unwrap_err()
            .into();
        assert_eq!(e.kind(), ErrorKind::Io, "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
        // A configuration value out of range: config.
        let cfg = crate::core::mapping::MapperConfig {
            voxel_size_m: -1.0,
            ..Default::default()
        };
        let Err(e) = crate::core::mapping::Mapper::new(cfg) else {
            panic!("a negative voxel size is refused");
        };
        let e: Error = e.into();
        assert_eq!(e.kind(), ErrorKind::Config, "{e}");
        assert!(e.downcast_ref::<MapError>().is_some());
        // An unknown node: input.
        let g = crate::core::graph::example_graph();
        let router = crate::core::route::Router::new(&g.path).unwrap();
        let e: Error = router
            .astar(crate::core::NavNodeId(0), crate::core::NavNodeId(9999))
            .unwrap_err()
            .into();
        assert_eq!(e.kind(), ErrorKind::Input, "{e}");
        // A hook's failure, reachable through the chain.
        let h = HookError::new("model offline")
            .in_call(crate::core::hooks::HookKind::RoomLabeler, "room 3");
        let e: Error = BuildError::Hook(h).into();
        assert_eq!(e.kind(), ErrorKind::Hook);
        assert_eq!(e.hook().map(|h| h.context()), Some("room 3"));
        assert!(e.to_string().contains("model offline"), "{e}");
    }
}
