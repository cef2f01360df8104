//! The object–path graph (design.md §4.2–§4.3, §5): the object scene graph `G_O` (paper §III-B)
//! and the traversability graph `G_P` (§III-C) of one scene, with where they came from, and the
//! `.opg` graph file that stores them.
//!
//! - [`ObjectPathGraph`] — the whole graph: [`GraphMeta`], [`SceneGraph`], [`PathGraph`].
//! - [`ObjectPathGraph::validate`] — the rules every saved or loaded graph obeys ([`InvalidGraph`]).
//! - `save` / `load` / `to_bytes` / `from_bytes` — the binary file, a [`crate::container`] of
//!   kind [`Kind::Graph`] (layout in `docs/graph-format.md`, codec in `codec`).
//! - [`node_link`] — the lossless JSON export, compatible with networkx `node_link_graph`.
//! - [`export`] — GraphML and DOT for other tools (not lossless).
//! - [`summary`] — the counts `opg inspect` prints.
//! - [`build`] — the pipeline map → scene graph → path graph (`opg build`).
//! - [`example`] — a small hand-built graph and synthetic large ones, for tests, docs and
//!   benchmarks.

pub mod build;
mod codec;
// Test and benchmark fixtures (a small hand-made graph): not part of the public API.
#[doc(hidden)]
pub mod example;
pub mod export;
pub mod node_link;
pub mod summary;

#[doc(hidden)]
pub use example::{example_graph, example_observation, observation_near};

use crate::container::{self, ContainerError, Kind};
use crate::observation::{ObservationError, validate_keypoints};
use crate::path_graph::PathGraph;
use crate::scene_graph::{ObjectRole, SceneGraph};
use crate::{NavNodeId, ObjectId, RoomId};
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};

/// The payload version this build writes.
pub const FORMAT_VERSION: u32 = 1;
/// The payload versions this build reads.
pub const SUPPORTED_VERSIONS: RangeInclusive<u32> = 1..=1;
/// Largest grid this format accepts (cells): 2²⁸ cells (e.g. 16 384 × 16 384, an 820 m square
/// at 5 cm), so that a corrupt width × height cannot ask for gigabytes.
pub const MAX_GRID_CELLS: u64 = 1 << 28;

/// Where a graph came from and how it was built.
#[derive(Clone, Debug, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct GraphMeta {
    /// The recording (or fused file) it was built from (a file name, as the caller chooses).
    pub source: String,
    /// The mapper configuration used, as JSON (`"{}"` when unknown).
    pub mapper_config_json: String,
    /// The scene-graph and path-graph configuration used, as JSON (`"{}"` when unknown).
    pub build_config_json: String,
}

/// An object–path graph: the scene graph `G_O` and the navigation graph `G_P` of one scene.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectPathGraph {
    /// Provenance.
    pub meta: GraphMeta,
    /// The object scene graph (paper §III-B).
    pub scene: SceneGraph,
    /// The traversability navigation graph (paper §III-C).
    pub path: PathGraph,
}

/// A graph breaks a rule of the format. Each names the room, object, node or edge.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InvalidGraph {
    /// A configuration string is not JSON.
    #[error("meta.{field} is not valid JSON: {reason}")]
    ConfigNotJson {
        /// `mapper_config_json` or `build_config_json`.
        field: &'static str,
        /// What serde_json said.
        reason: String,
    },
    /// The grid's placement is unusable.
    #[error("grid: {0}")]
    Grid(String),
    /// A list whose length must match another's.
    #[error("{what} has {len} entries, expected {expected}")]
    Length {
        /// Which list.
        what: &'static str,
        /// Its length.
        len: usize,
        /// The length required.
        expected: usize,
    },
    /// Ids must be dense `0..n` in order.
    #[error("{what} at position {position} has id {id}; ids must be dense 0..n in order")]
    IdOutOfOrder {
        /// `room`, `object` or `nav node`.
        what: &'static str,
        /// Position in its list.
        position: usize,
        /// The id found there.
        id: u32,
    },
    /// A reference to a room, object or node that does not exist.
    #[error("{at}: {what} {id} does not exist (the graph has {count})")]
    Dangling {
        /// Where the reference is (`"object 3 room"`, `"edge 7"`, `"room_of_cell[812]"`…).
        at: String,
        /// `room`, `object` or `nav node`.
        what: &'static str,
        /// The id referred to.
        id: u32,
        /// How many exist.
        count: usize,
    },
    /// A NaN or infinity, or a value out of its range.
    #[error("{at}: {field} = {value} is {problem}")]
    BadValue {
        /// Which record (`"room 2"`, `"object 5"`, `"edge 3"`…).
        at: String,
        /// Which field.
        field: &'static str,
        /// The value.
        value: f64,
        /// What is wrong ("not finite", "negative", …).
        problem: &'static str,
    },
    /// A feature of the wrong length.
    #[error("object {object}: feature has {len} values, the graph's feature_dim is {feature_dim}")]
    FeatureLength {
        /// The object.
        object: ObjectId,
        /// Its feature's length.
        len: usize,
        /// The graph's dimension.
        feature_dim: u32,
    },
    /// `bbox_min > bbox_max` on an axis.
    #[error("object {object}: bbox_min[{axis}] = {min} is above bbox_max[{axis}] = {max}")]
    BboxInverted {
        /// The object.
        object: ObjectId,
        /// 0 = x, 1 = y, 2 = z.
        axis: usize,
        /// Minimum corner (m).
        min: f64,
        /// Maximum corner (m).
        max: f64,
    },
    /// A list that must be strictly sorted is not (unsorted or a duplicate).
    #[error("{what} at position {position} is {found}, not after {previous}: {rule}")]
    Order {
        /// `doorway`, `relation` or `edge`.
        what: &'static str,
        /// Its position.
        position: usize,
        /// Its key, as text.
        found: String,
        /// The previous key, as text.
        previous: String,
        /// The rule it breaks.
        rule: &'static str,
    },
    /// A support link that breaks the hierarchy.
    #[error("object {object}: supporter {supporter} {problem}")]
    Support {
        /// The supported object.
        object: ObjectId,
        /// The supporter listed.
        supporter: ObjectId,
        /// What is wrong.
        problem: &'static str,
    },
    /// A relation of an object to itself.
    #[error("relation at position {position} relates object {object} to itself")]
    SelfRelation {
        /// Its position.
        position: usize,
        /// The object.
        object: ObjectId,
    },
    /// An edge whose ends are not `a < b`.
    #[error("edge at position {position} is ({a}, {b}); an edge must have a < b")]
    EdgeEnds {
        /// Its position.
        position: usize,
        /// First end.
        a: NavNodeId,
        /// Second end.
        b: NavNodeId,
    },
    /// A snapshot keypoint is malformed.
    #[error("nav node {node} snapshot: {source}")]
    Snapshot {
        /// The node.
        node: NavNodeId,
        /// What is wrong.
        source: ObservationError,
    },
    /// A count too large for the format's `u32` length fields.
    #[error("{what} has {len} entries, over the format's limit of 2^32 - 2")]
    TooMany {
        /// Which list or string.
        what: String,
        /// Its length.
        len: usize,
    },
}

/// What went wrong saving or loading a graph file.
#[derive(Debug, thiserror::Error)]
pub enum GraphError {
    /// The container (file, magic, length, checksum, version) is wrong.
    #[error(transparent)]
    Container(#[from] ContainerError),
    /// The payload cannot be decoded.
    #[error("graph payload, byte {offset}: {what}")]
    Decode {
        /// Byte offset inside the payload (the file offset is 24 more).
        offset: usize,
        /// What was wrong.
        what: String,
    },
    /// The contents break a rule of the format.
    #[error("invalid graph: {0}")]
    Invalid(#[from] InvalidGraph),
    /// An error in a named file's payload.
    #[error("{}: {source}", path.display())]
    InFile {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        source: Box<GraphError>,
    },
}

impl From<crate::container::DecodeError> for GraphError {
    fn from(e: crate::container::DecodeError) -> Self {
        GraphError::Decode {
            offset: e.offset,
            what: e.what,
        }
    }
}

impl GraphError {
    /// The error without the [`GraphError::InFile`] / [`ContainerError::InFile`] wrappers.
    pub fn root(&self) -> &GraphError {
        match self {
            GraphError::InFile { source, .. } => source.root(),
            other => other,
        }
    }
}

fn finite(at: impl Fn() -> String, field: &'static str, v: f64) -> Result<(), InvalidGraph> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(InvalidGraph::BadValue {
            at: at(),
            field,
            value: v,
            problem: "not finite",
        })
    }
}

fn non_negative(at: impl Fn() -> String, field: &'static str, v: f64) -> Result<(), InvalidGraph> {
    finite(&at, field, v)?;
    if v < 0.0 {
        return Err(InvalidGraph::BadValue {
            at: at(),
            field,
            value: v,
            problem: "negative",
        });
    }
    Ok(())
}

fn unit_interval(at: impl Fn() -> String, field: &'static str, v: f64) -> Result<(), InvalidGraph> {
    finite(&at, field, v)?;
    if !(0.0..=1.0).contains(&v) {
        return Err(InvalidGraph::BadValue {
            at: at(),
            field,
            value: v,
            problem: "outside [0, 1]",
        });
    }
    Ok(())
}

fn dangling(at: impl Fn() -> String, what: &'static str, id: u32, count: usize) -> InvalidGraph {
    InvalidGraph::Dangling {
        at: at(),
        what,
        id,
        count,
    }
}

impl ObjectPathGraph {
    /// Checks the rules of the format (`docs/graph-format.md` §3):
    ///
    /// - both configuration strings are JSON;
    /// - the grid: origin finite, resolution finite and > 0, at most [`MAX_GRID_CELLS`] cells,
    ///   `cells` and `room_of_cell` of `width × height` entries, every room of a cell existing;
    /// - rooms, objects and nav nodes have dense ids `0..n` in order;
    /// - every float finite; areas, volumes, widths, lengths ≥ 0; scores and confidences in
    ///   [0, 1]; `bbox_min ≤ bbox_max`;
    /// - every feature (objects and snapshot keypoints) has `feature_dim` values;
    /// - doorways: rooms `a < b`, existing, sorted by room pair (one per passage);
    /// - objects: room existing; supporters only on regular objects, each an existing
    ///   supporter-role object other than itself, none twice;
    /// - relations: objects existing and distinct, strictly sorted by (subject, object, label);
    /// - nav nodes: room existing, snapshots valid ([`validate_keypoints`]) with existing
    ///   objects; edges `a < b < nodes`, strictly sorted by `(a, b)`;
    /// - `object_goals` has one entry per object, each an existing node.
    ///
    /// Features are meant to be L2-normalised but that is not checked (a zero feature is
    /// representable).
    ///
    /// # Complexity
    /// O(cells + objects · feature_dim + keypoints · feature_dim + edges + relations).
    pub fn validate(&self) -> Result<(), InvalidGraph> {
        let g = &self.scene;
        let p = &self.path;
        for (field, text) in [
            ("mapper_config_json", &self.meta.mapper_config_json),
            ("build_config_json", &self.meta.build_config_json),
        ] {
            if let Err(e) = serde_json::from_str::<serde::de::IgnoredAny>(text) {
                return Err(InvalidGraph::ConfigNotJson {
                    field,
                    reason: e.to_string(),
                });
            }
        }
        let n_rooms = g.rooms.len();
        let n_objects = g.objects.len();
        let n_nodes = p.nodes.len();
        let dim = g.feature_dim as usize;

        // Grid.
        let spec = &g.grid.spec;
        let grid_at = || "grid".to_string();
        finite(grid_at, "origin_xy_m[0]", spec.origin_xy_m[0])?;
        finite(grid_at, "origin_xy_m[1]", spec.origin_xy_m[1])?;
        finite(grid_at, "resolution_m", spec.resolution_m)?;
        if spec.resolution_m <= 0.0 {
            return Err(InvalidGraph::Grid(format!(
                "resolution_m = {} must be above 0",
                spec.resolution_m
            )));
        }
        let cells = (spec.width as u64).checked_mul(spec.height as u64);
        match cells {
            Some(c) if c <= MAX_GRID_CELLS => {}
            _ => {
                return Err(InvalidGraph::Grid(format!(
                    "{} × {} cells is over the limit of {MAX_GRID_CELLS}",
                    spec.width, spec.height
                )));
            }
        }
        let n_cells = spec.width * spec.height;
        if g.grid.cells.len() != n_cells {
            return Err(InvalidGraph::Length {
                what: "grid.cells",
                len: g.grid.cells.len(),
                expected: n_cells,
            });
        }
        if g.room_of_cell.len() != n_cells {
            return Err(InvalidGraph::Length {
                what: "room_of_cell",
                len: g.room_of_cell.len(),
                expected: n_cells,
            });
        }
        if let Some((i, r)) = g
            .room_of_cell
            .iter()
            .enumerate()
            .find_map(|(i, r)| r.filter(|r| r.index() >= n_rooms).map(|r| (i, r)))
        {
            return Err(dangling(
                || format!("room_of_cell[{i}]"),
                "room",
                r.0,
                n_rooms,
            ));
        }

        // Rooms.
        for (position, room) in g.rooms.iter().enumerate() {
            if room.id.index() != position {
                return Err(InvalidGraph::IdOutOfOrder {
                    what: "room",
                    position,
                    id: room.id.0,
                });
            }
            let at = || format!("room {position}");
            unit_interval(at, "label_score", f64::from(room.label_score))?;
            finite(at, "centroid_xy_m[0]", room.centroid_xy_m[0])?;
            finite(at, "centroid_xy_m[1]", room.centroid_xy_m[1])?;
            non_negative(at, "area_m2", room.area_m2)?;
        }

        // Doorways.
        let room_ref = |at: &dyn Fn() -> String, r: RoomId| {
            if r.index() < n_rooms {
                Ok(())
            } else {
                Err(dangling(at, "room", r.0, n_rooms))
            }
        };
        for (position, d) in g.doorways.iter().enumerate() {
            let at = || format!("doorway {position}");
            room_ref(&at, d.rooms[0])?;
            room_ref(&at, d.rooms[1])?;
            if d.rooms[0] >= d.rooms[1] {
                return Err(InvalidGraph::Order {
                    what: "doorway",
                    position,
                    found: format!("rooms ({}, {})", d.rooms[0], d.rooms[1]),
                    previous: "itself".into(),
                    rule: "a doorway joins two different rooms, lower id first",
                });
            }
            if position > 0 {
                let prev = &g.doorways[position - 1];
                if prev.rooms > d.rooms {
                    return Err(InvalidGraph::Order {
                        what: "doorway",
                        position,
                        found: format!("rooms ({}, {})", d.rooms[0], d.rooms[1]),
                        previous: format!("rooms ({}, {})", prev.rooms[0], prev.rooms[1]),
                        rule: "doorways are sorted by room pair (one per passage, so a pair may have several)",
                    });
                }
            }
            finite(at, "center_xy_m[0]", d.center_xy_m[0])?;
            finite(at, "center_xy_m[1]", d.center_xy_m[1])?;
            non_negative(at, "width_m", d.width_m)?;
        }

        // Objects.
        for (position, o) in g.objects.iter().enumerate() {
            if o.id.index() != position {
                return Err(InvalidGraph::IdOutOfOrder {
                    what: "object",
                    position,
                    id: o.id.0,
                });
            }
            let object = o.id;
            let at = || format!("object {position}");
            if o.feature.len() != dim {
                return Err(InvalidGraph::FeatureLength {
                    object,
                    len: o.feature.len(),
                    feature_dim: g.feature_dim,
                });
            }
            if let Some(v) = o.feature.iter().find(|v| !v.is_finite()) {
                finite(at, "feature", f64::from(*v))?;
            }
            for (field, v) in [
                ("centroid", &o.centroid),
                ("bbox_min", &o.bbox_min),
                ("bbox_max", &o.bbox_max),
            ] {
                for x in v {
                    finite(at, field, *x)?;
                }
            }
            for axis in 0..3 {
                if o.bbox_min[axis] > o.bbox_max[axis] {
                    return Err(InvalidGraph::BboxInverted {
                        object,
                        axis,
                        min: o.bbox_min[axis],
                        max: o.bbox_max[axis],
                    });
                }
            }
            non_negative(at, "volume_m3", o.volume_m3)?;
            if let Some(r) = o.room {
                room_ref(&|| format!("object {position} room"), r)?;
            }
            for (i, &(s, _)) in o.supporters.iter().enumerate() {
                let support = |problem| InvalidGraph::Support {
                    object,
                    supporter: s,
                    problem,
                };
                let Some(so) = g.objects.get(s.index()) else {
                    return Err(dangling(
                        || format!("object {position} supporters[{i}]"),
                        "object",
                        s.0,
                        n_objects,
                    ));
                };
                if o.role == ObjectRole::Supporter {
                    return Err(support("is listed, but a supporter has no supporters"));
                }
                if s == object {
                    return Err(support("is the object itself"));
                }
                if so.role != ObjectRole::Supporter {
                    return Err(support("is a regular object, not a supporter"));
                }
                if o.supporters[..i].iter().any(|&(t, _)| t == s) {
                    return Err(support("is listed twice"));
                }
            }
        }

        // Relations.
        for (position, r) in g.relations.iter().enumerate() {
            for id in [r.subject, r.object] {
                if id.index() >= n_objects {
                    return Err(dangling(
                        || format!("relation {position}"),
                        "object",
                        id.0,
                        n_objects,
                    ));
                }
            }
            if r.subject == r.object {
                return Err(InvalidGraph::SelfRelation {
                    position,
                    object: r.subject,
                });
            }
            unit_interval(
                || format!("relation {position}"),
                "confidence",
                f64::from(r.confidence),
            )?;
            if position > 0 {
                let q = &g.relations[position - 1];
                if (q.subject, q.object, q.label) >= (r.subject, r.object, r.label) {
                    return Err(InvalidGraph::Order {
                        what: "relation",
                        position,
                        found: format!("({}, {}, {:?})", r.subject, r.object, r.label),
                        previous: format!("({}, {}, {:?})", q.subject, q.object, q.label),
                        rule: "relations are strictly sorted by (subject, object, label)",
                    });
                }
            }
        }

        // Nav nodes.
        for (position, n) in p.nodes.iter().enumerate() {
            if n.id.index() != position {
                return Err(InvalidGraph::IdOutOfOrder {
                    what: "nav node",
                    position,
                    id: n.id.0,
                });
            }
            let at = || format!("nav node {position}");
            finite(at, "position_xy_m[0]", n.position_xy_m[0])?;
            finite(at, "position_xy_m[1]", n.position_xy_m[1])?;
            if let Some(r) = n.room {
                room_ref(&|| format!("nav node {position} room"), r)?;
            }
            validate_keypoints(&n.snapshot, dim)
                .map_err(|source| InvalidGraph::Snapshot { node: n.id, source })?;
            for (k, kp) in n.snapshot.iter().enumerate() {
                if let Some(o) = kp.object
                    && o.index() >= n_objects
                {
                    return Err(dangling(
                        || format!("nav node {position} snapshot[{k}]"),
                        "object",
                        o.0,
                        n_objects,
                    ));
                }
            }
        }

        // Edges.
        for (position, e) in p.edges.iter().enumerate() {
            if e.a >= e.b {
                return Err(InvalidGraph::EdgeEnds {
                    position,
                    a: e.a,
                    b: e.b,
                });
            }
            if e.b.index() >= n_nodes {
                return Err(dangling(
                    || format!("edge {position}"),
                    "nav node",
                    e.b.0,
                    n_nodes,
                ));
            }
            non_negative(|| format!("edge {position}"), "length_m", e.length_m)?;
            if position > 0 {
                let q = &p.edges[position - 1];
                if (q.a, q.b) >= (e.a, e.b) {
                    return Err(InvalidGraph::Order {
                        what: "edge",
                        position,
                        found: format!("({}, {})", e.a, e.b),
                        previous: format!("({}, {})", q.a, q.b),
                        rule: "edges are strictly sorted by (a, b), no duplicates",
                    });
                }
            }
        }

        // Object goals.
        if p.object_goals.len() != n_objects {
            return Err(InvalidGraph::Length {
                what: "object_goals",
                len: p.object_goals.len(),
                expected: n_objects,
            });
        }
        for (i, goal) in p.object_goals.iter().enumerate() {
            if let Some(n) = goal
                && n.index() >= n_nodes
            {
                return Err(dangling(
                    || format!("object_goals[{i}]"),
                    "nav node",
                    n.0,
                    n_nodes,
                ));
            }
        }
        Ok(())
    }

    /// Encodes the payload (without the container), after [`ObjectPathGraph::validate`].
    pub fn to_payload(&self) -> Result<Vec<u8>, GraphError> {
        self.validate()?;
        Ok(codec::encode(self)?)
    }

    /// Decodes and validates a payload (without the container) of [`FORMAT_VERSION`].
    pub fn from_payload(payload: &[u8]) -> Result<ObjectPathGraph, GraphError> {
        let g = codec::decode(payload)?;
        g.validate()?;
        Ok(g)
    }

    /// The whole file's bytes (container and payload).
    pub fn to_bytes(&self) -> Result<Vec<u8>, GraphError> {
        let payload = self.to_payload()?;
        Ok(container::encode_container(
            Kind::Graph,
            FORMAT_VERSION,
            &payload,
        ))
    }

    /// Reads a whole file's bytes (container and payload), checked and validated.
    pub fn from_bytes(bytes: &[u8]) -> Result<ObjectPathGraph, GraphError> {
        let (_version, payload) =
            container::read_container(bytes, Kind::Graph, SUPPORTED_VERSIONS)?;
        ObjectPathGraph::from_payload(payload)
    }

    /// Writes the file atomically (temporary file + rename: an existing file is untouched on
    /// failure). Refuses a graph that breaks the format's rules: opg never writes a file it
    /// would not read.
    pub fn save(&self, path: &Path) -> Result<(), GraphError> {
        let payload = self.to_payload()?;
        container::write_container(path, Kind::Graph, FORMAT_VERSION, &payload)?;
        Ok(())
    }

    /// Reads a file, refusing one over [`container::DEFAULT_MAX_FILE_BYTES`].
    pub fn load(path: &Path) -> Result<ObjectPathGraph, GraphError> {
        ObjectPathGraph::load_with_limit(path, container::DEFAULT_MAX_FILE_BYTES).map(|(g, _)| g)
    }

    /// Reads a file, refusing one over `max_bytes` before reading it; returns the graph and
    /// the file's format version. Errors name the file.
    pub fn load_with_limit(
        path: &Path,
        max_bytes: u64,
    ) -> Result<(ObjectPathGraph, u32), GraphError> {
        let file =
            container::read_container_file(path, Kind::Graph, SUPPORTED_VERSIONS, max_bytes)?;
        let g = ObjectPathGraph::from_payload(file.payload()).map_err(|e| GraphError::InFile {
            path: path.to_path_buf(),
            source: Box::new(e),
        })?;
        Ok((g, file.version))
    }
}
