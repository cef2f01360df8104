//! `opg.build` and `opg.Graph`: the object–path graph (paper §III-B, §III-C) built from a
//! fused map, with Python callables as hooks, saved and loaded as the `.opg` file `opg build`
//! writes, and queried in text (§IV-A) with the bundled phrase table; its contents as dicts and
//! numpy arrays, routes (`opg_core::route`), node localisation (`opg_retrieve::GraphLocalizer`)
//! and the node-link export (`opg_core::graph::node_link`, networkx), each as the CLI gives it.

use super::convert::{config_from, to_python};
use super::errors::{Error, OrRaise, input};
use super::hooks::{PyRelationLabeler, PyRoomLabeler, PyTextEncoder, object_dict};
use super::mapping::Map;
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use opg::retrieve::{GraphLocalizer, LocalizeReport};
use opg_core::fused::FusedFile;
use opg_core::graph::ObjectPathGraph;
use opg_core::graph::build::{BuildConfig, BuildInput, build_graph_with};
use opg_core::hooks::Hooks;
use opg_core::observation::Observation;
use opg_core::query::{
    EnglishParser, QueryIndex, QueryOptions, SharedQueryIndex, TextEncoder, VocabularyEncoder,
};
use opg_core::route::{Algorithm, Goal, Router, Start, plan_route};
use opg_core::scene_graph::{RelationLabeler, RoomLabeler};
use opg_core::{NavNodeId, ObjectId};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use serde::Serialize;
use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Graph>()?;
    m.add_function(wrap_pyfunction!(build, m)?)?;
    m.add_function(wrap_pyfunction!(load_graph, m)?)?;
    m.add_function(wrap_pyfunction!(phrase_embedding, m)?)?;
    Ok(())
}

/// The bundled all-MiniLM-L6-v2 vector of a phrase: the vector the default query encoder
/// gives it and the one the simulator draws its object features around, so that objects given
/// this feature (e.g. a label image's categories) are found by ``Graph.query`` without a model.
///
/// The whole phrase, normalised (lower case, ``_`` and ``-`` as spaces), when the table has it;
/// otherwise the normalised mean of its longest table phrases, unknown words replaced by the
/// nearest table phrase by character trigrams (docs/query.md).
///
/// Args:
///     text: the phrase (``"coffee table"``).
///
/// Returns:
///     ``(384,)`` ``float32``, L2-normalised.
///
/// Raises:
///     InputError: the text has no words, or none the table knows or is close to.
#[pyfunction]
fn phrase_embedding<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyArray1<f32>>> {
    let e = opg_core::query::bundled::minilm_encoder()
        .explain(text)
        .or_raise()?;
    Ok(PyArray1::from_vec(py, e.vector))
}

/// Builds the object–path graph of a fused map (paper §III-B, §III-C): occupancy, rooms,
/// doorways, supporters, relations, then the navigation graph — what ``opg build`` does.
///
/// Args:
///     map: the fused map (``Mapper.finish`` or ``load_map``).
///     config: build settings as a dict (``{"scene_graph": {...}, "path_graph": {...}}``, as in
///         ``opg build --config build.json``); unknown keys are an error.
///     room_labeler: a callable ``f(labels: list[str]) -> str | tuple[str, float]`` naming a
///         room from its objects' labels (e.g. an LLM); default the bundled category → room
///         priors. Called one room at a time, rooms in id order.
///     relation_labeler: a callable ``f(subject: dict, object: dict, object_top_z_m: float)
///         -> None | str | tuple[str, float]`` labelling each candidate pair (e.g. a VLM):
///         ``"on_top_of"``, ``"inside"``, ``"under"`` or ``"next_to"`` with a confidence in
///         [0, 1], or None for no relation; each object a dict of ``id``, ``label``,
///         ``caption``, ``centroid``, ``bbox_min``, ``bbox_max`` (m, world). Default the
///         geometric labeler (boxes and the object's top surface).
///     caption_hook: a callable ``f(obj: dict) -> None | tuple[str, str]`` relabelling each
///         map object before the build (e.g. a VLM over its crops): ``obj`` has ``id``,
///         ``label``, ``caption``, ``centroid``, ``bbox_min``, ``bbox_max``,
///         ``detection_count``, ``point_count`` and ``frames`` (indices of the frames that saw
///         it, where its crops are); None keeps the map's. Called once per object, in id
///         order. (The label and caption votes exist only while mapping: ``Mapper.finish``'s
///         ``caption_hook`` sees them, with the segments' ``crop`` s.)
///
/// Returns:
///     The graph; the same map, settings and (deterministic) hooks give the same bytes.
///
/// Raises:
///     ConfigError: a bad setting. HookError: a hook raised or returned something else (the
///     original exception is its ``__cause__``); nothing is built. InputError: the map
///     cannot be built on.
#[pyfunction]
#[pyo3(signature = (map, config=None, *, room_labeler=None, relation_labeler=None, caption_hook=None))]
fn build(
    py: Python<'_>,
    map: &Map,
    config: Option<&Bound<'_, PyAny>>,
    room_labeler: Option<Py<PyAny>>,
    relation_labeler: Option<Py<PyAny>>,
    caption_hook: Option<Py<PyAny>>,
) -> PyResult<Graph> {
    let cfg: BuildConfig = config_from(config, "build config")?;
    let hooks = Hooks {
        room_labeler: room_labeler.map(|f| Arc::new(PyRoomLabeler(f)) as Arc<dyn RoomLabeler>),
        relation_labeler: relation_labeler
            .map(|f| Arc::new(PyRelationLabeler(f)) as Arc<dyn RelationLabeler>),
        ..Hooks::default()
    };
    let relabelled;
    let file = match caption_hook {
        None => map.file(),
        Some(f) => {
            relabelled = relabel(py, map.file(), &f)?;
            &relabelled
        }
    };
    let graph = py
        .detach(|| build_graph_with(BuildInput::from(file), &cfg, &hooks))
        .or_raise()?;
    Ok(Graph::new(graph))
}

/// The map with each object's label and caption as `hook` gives them (`build`'s caption hook).
fn relabel(py: Python<'_>, file: &FusedFile, hook: &Py<PyAny>) -> Result<FusedFile, Error> {
    let mut seen_in: Vec<Vec<u32>> = vec![Vec::new(); file.result.objects.len()];
    for f in &file.result.frames {
        for id in &f.object_ids {
            if let Some(v) = seen_in.get_mut(id.index()) {
                v.push(f.frame_index);
            }
        }
    }
    let mut out = file.clone();
    for (o, frames) in out.result.objects.iter_mut().zip(seen_in) {
        let d = object_dict(
            py,
            o.id.0,
            &o.label,
            &o.caption,
            o.centroid,
            (o.bbox_min, o.bbox_max),
        )?;
        d.set_item("detection_count", o.detection_count)?;
        d.set_item("point_count", o.point_count)?;
        d.set_item("frames", frames)?;
        let r = hook
            .bind(py)
            .call1((d,))
            .map_err(|e| hook_failure(e, o.id.0))?;
        if r.is_none() {
            continue;
        }
        let (label, caption) = r.extract::<(String, String)>().map_err(|_| {
            hook_failure(
                pyo3::exceptions::PyTypeError::new_err(format!(
                    "caption_hook returned {}, not None or (label, caption)",
                    r.repr().map(|s| s.to_string()).unwrap_or_default()
                )),
                o.id.0,
            )
        })?;
        o.label = label;
        o.caption = caption;
    }
    Ok(out)
}

/// A build caption hook's exception as the `HookError` the other hooks raise.
fn hook_failure(e: PyErr, object: u32) -> Error {
    let failure = opg_core::hooks::HookError::with_source(e.to_string(), e).in_call(
        opg_core::hooks::HookKind::CaptionHook,
        format!("object {object}"),
    );
    Error::Opg(failure.into())
}

/// The bundled phrase table's encoder, made once per process and shared by every graph's
/// index (the CLI, one query a process, makes it per call: a copy of the table).
fn bundled_encoder() -> Arc<dyn TextEncoder> {
    static ENCODER: OnceLock<Arc<dyn TextEncoder>> = OnceLock::new();
    ENCODER
        .get_or_init(|| {
            Arc::new(VocabularyEncoder::new(
                opg_core::query::bundled::minilm().clone(),
            ))
        })
        .clone()
}

/// Reads a ``.opg`` graph file (``Graph.load``).
///
/// Raises:
///     FileFormatError: the file is not a valid graph (named). OSError: it cannot be read.
#[pyfunction]
fn load_graph(py: Python<'_>, path: PathBuf) -> PyResult<Graph> {
    Graph::load(py, path)
}

/// An object–path graph: rooms, objects with supporters and relations, navigation nodes (the
/// ``.opg`` file ``opg build`` writes).
#[pyclass(module = "opg", frozen)]
pub(crate) struct Graph {
    graph: Arc<ObjectPathGraph>,
    /// The query index with the bundled phrase table (labels, captions and room labels
    /// encoded), prepared on the first `query` without an encoder.
    index: OnceLock<SharedQueryIndex>,
    /// The router, prepared on the first route (O(nodes + edges)).
    router: OnceLock<Router>,
    /// The localiser (node descriptors), prepared on the first `localize`.
    localizer: OnceLock<GraphLocalizer>,
}

/// One room as `Graph.rooms` gives it.
#[derive(Serialize)]
struct RoomRow<'a> {
    id: u32,
    label: &'a str,
    label_score: f32,
    centroid_xy_m: [f64; 2],
    area_m2: f64,
}

/// One object as `Graph.objects` gives it (no feature: `Graph.object_features`).
#[derive(Serialize)]
struct ObjectRow<'a> {
    id: u32,
    label: &'a str,
    caption: &'a str,
    centroid: [f64; 3],
    bbox_min: [f64; 3],
    bbox_max: [f64; 3],
    volume_m3: f64,
    role: opg_core::scene_graph::model::ObjectRole,
    room: Option<u32>,
    supporters: Vec<(u32, opg_core::scene_graph::model::SupportKind)>,
    goal_node: Option<u32>,
}

/// One navigation node as `Graph.nodes` gives it (no snapshot).
#[derive(Serialize)]
struct NodeRow {
    id: u32,
    kind: opg_core::path_graph::NavNodeKind,
    position_xy_m: [f64; 2],
    room: Option<u32>,
    snapshot_keypoints: usize,
}

/// One edge as `Graph.edges` gives it.
#[derive(Serialize)]
struct EdgeRow {
    a: u32,
    b: u32,
    length_m: f64,
}

/// The search named by `algorithm`.
fn algorithm(name: &str) -> Result<Algorithm, Error> {
    match name {
        "astar" => Ok(Algorithm::AStar),
        "dijkstra" => Ok(Algorithm::Dijkstra),
        other => Err(input(format!(
            "algorithm: {other:?} is not \"astar\" or \"dijkstra\""
        ))),
    }
}

/// `rows × N` values as a `(rows, N)` `float64` array.
fn table<'py, const N: usize>(
    py: Python<'py>,
    rows: impl ExactSizeIterator<Item = [f64; N]>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let n = rows.len();
    let flat: Vec<f64> = rows.flatten().collect();
    PyArray1::from_vec(py, flat).reshape([n, N])
}

/// A node or object id given from Python (any int): itself, or an `InputError` naming it when
/// no id can be it (negative, or past `u32`), as the library names an id out of range.
pub(crate) fn id_of(value: i64, what: &str, count: usize) -> Result<u32, Error> {
    u32::try_from(value).map_err(|_| {
        input(format!(
            "{what} {value} does not exist (the graph has {count} {what}s, ids 0..{count})"
        ))
    })
}

/// An observation argument (a dict in the observation format, or its JSON text) as JSON text.
pub(crate) fn observation_from(py: Python<'_>, obj: &Bound<'_, PyAny>) -> PyResult<String> {
    if let Ok(t) = obj.extract::<String>() {
        return Ok(t);
    }
    py.import("json")?
        .call_method1("dumps", (obj,))
        .map_err(|e| input(format!("observation is not JSON data: {e}")))?
        .extract()
}

impl Graph {
    /// The graph.
    pub(crate) fn graph(&self) -> &ObjectPathGraph {
        &self.graph
    }

    fn new(graph: ObjectPathGraph) -> Graph {
        Graph {
            graph: Arc::new(graph),
            index: OnceLock::new(),
            router: OnceLock::new(),
            localizer: OnceLock::new(),
        }
    }

    /// The query index of the bundled phrase table, built once.
    fn bundled_index(&self) -> Result<&SharedQueryIndex, opg::Error> {
        if let Some(i) = self.index.get() {
            return Ok(i);
        }
        let index = QueryIndex::new(self.graph.clone(), bundled_encoder())?;
        Ok(self.index.get_or_init(|| index))
    }

    fn router(&self) -> Result<&Router, Error> {
        if let Some(r) = self.router.get() {
            return Ok(r);
        }
        let r = Router::new(&self.graph.path).or_raise()?;
        Ok(self.router.get_or_init(|| r))
    }

    fn localizer(&self) -> Result<&GraphLocalizer, Error> {
        if let Some(l) = self.localizer.get() {
            return Ok(l);
        }
        let l =
            GraphLocalizer::with_defaults(&self.graph.path, self.graph.scene.feature_dim as usize)
                .or_raise()?;
        Ok(self.localizer.get_or_init(|| l))
    }

    fn plan<'py>(
        &self,
        py: Python<'py>,
        from: Start,
        goal: Goal,
        algo: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let algo = algorithm(algo)?;
        let plan = py.detach(|| -> Result<_, Error> {
            let router = self.router()?;
            plan_route(&self.graph, router, from, goal, algo).or_raise()
        })?;
        to_python(py, &plan)
    }

    /// A route's start: a node id, or an `(x, y)` position (m, world frame).
    fn start(&self, obj: &Bound<'_, PyAny>) -> Result<Start, Error> {
        if let Ok(n) = obj.extract::<i64>() {
            let n = id_of(n, "nav node", self.graph.path.nodes.len())?;
            return Ok(Start::Node(NavNodeId(n)));
        }
        let xy: Vec<f64> = obj.extract().map_err(|_| {
            input("start: not a node id (int) nor a position (x, y) in metres".to_string())
        })?;
        match xy[..] {
            [x, y] if x.is_finite() && y.is_finite() => Ok(Start::At([x, y])),
            _ => Err(input(format!(
                "start: a position is two finite numbers (x, y) in metres, not {xy:?}"
            ))),
        }
    }
}

#[pymethods]
impl Graph {
    /// Reads a ``.opg`` file.
    ///
    /// Raises:
    ///     FileFormatError: the file is not a valid graph (named). OSError: it cannot be read.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Graph> {
        Ok(Graph::new(
            py.detach(|| ObjectPathGraph::load(&path)).or_raise()?,
        ))
    }

    /// Reads a graph file's bytes.
    ///
    /// Raises:
    ///     FileFormatError: the bytes are not a valid graph.
    #[staticmethod]
    fn from_bytes(data: &[u8]) -> PyResult<Graph> {
        Ok(Graph::new(ObjectPathGraph::from_bytes(data).or_raise()?))
    }

    /// Writes the ``.opg`` file atomically.
    ///
    /// Raises:
    ///     OSError: the file cannot be written.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        Ok(py.detach(|| self.graph.save(&path)).or_raise()?)
    }

    /// The graph file's bytes (what ``save`` writes).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        Ok(PyBytes::new(py, &self.graph.to_bytes().or_raise()?))
    }

    /// Rooms, in id order, each a dict: ``id``, ``label`` (the room type, "" when the labeler
    /// gave none), ``label_score``, ``centroid_xy_m`` ``[x, y]`` (m, world), ``area_m2``.
    #[getter]
    fn rooms<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let rows: Vec<RoomRow<'_>> = self
            .graph
            .scene
            .rooms
            .iter()
            .map(|r| RoomRow {
                id: r.id.0,
                label: &r.label,
                label_score: r.label_score,
                centroid_xy_m: r.centroid_xy_m,
                area_m2: r.area_m2,
            })
            .collect();
        to_python(py, &rows)
    }

    /// Objects, in id order, each a dict: ``id``, ``label``, ``caption``, ``centroid``
    /// ``[x, y, z]``, ``bbox_min``, ``bbox_max`` (m, world), ``volume_m3``, ``role``
    /// (``"supporter"`` or ``"regular"``), ``room`` (id or None), ``supporters`` (``[id, kind]``
    /// pairs, nearest first; kind ``"on"``, ``"inside"``, ``"next_to"`` or ``"nearest"``) and
    /// ``goal_node`` (the closest node that sees it, or None). Features: ``object_features``.
    #[getter]
    fn objects<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let g = &self.graph;
        let rows: Vec<ObjectRow<'_>> = g
            .scene
            .objects
            .iter()
            .map(|o| ObjectRow {
                id: o.id.0,
                label: &o.label,
                caption: &o.caption,
                centroid: o.centroid,
                bbox_min: o.bbox_min,
                bbox_max: o.bbox_max,
                volume_m3: o.volume_m3,
                role: o.role,
                room: o.room.map(|r| r.0),
                supporters: o.supporters.iter().map(|(s, k)| (s.0, *k)).collect(),
                goal_node: g.path.goal_of(o.id).map(|n| n.0),
            })
            .collect();
        to_python(py, &rows)
    }

    /// Navigation nodes, in id order, each a dict: ``id``, ``kind`` (``"trajectory"``,
    /// ``"doorway"``, ``"free_space"``, ``"bridge"`` or ``"approach"``), ``position_xy_m``
    /// ``[x, y]`` (m, world), ``room`` (id or None) and ``snapshot_keypoints`` (objects in its panoramic snapshot).
    #[getter]
    fn nodes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let rows: Vec<NodeRow> = self
            .graph
            .path
            .nodes
            .iter()
            .map(|n| NodeRow {
                id: n.id.0,
                kind: n.kind,
                position_xy_m: n.position_xy_m,
                room: n.room.map(|r| r.0),
                snapshot_keypoints: n.snapshot.len(),
            })
            .collect();
        to_python(py, &rows)
    }

    /// Navigation edges (undirected, sorted by ``(a, b)``, ``a < b``), each a dict: ``a``,
    /// ``b`` (node ids) and ``length_m``. As arrays: ``edge_index`` and ``edge_lengths``.
    #[getter]
    fn edges<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let rows: Vec<EdgeRow> = self
            .graph
            .path
            .edges
            .iter()
            .map(|e| EdgeRow {
                a: e.a.0,
                b: e.b.0,
                length_m: e.length_m,
            })
            .collect();
        to_python(py, &rows)
    }

    /// ``(N, 2)`` ``float64`` navigation node positions (m, world xy), row = node id.
    #[getter]
    fn node_positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        table(py, self.graph.path.nodes.iter().map(|n| n.position_xy_m))
    }

    /// ``(E, 2)`` ``uint32`` edge end node ids, rows as ``edges``.
    #[getter]
    fn edge_index<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<u32>>> {
        let e = &self.graph.path.edges;
        let flat: Vec<u32> = e.iter().flat_map(|e| [e.a.0, e.b.0]).collect();
        PyArray1::from_vec(py, flat).reshape([e.len(), 2])
    }

    /// ``(E,)`` ``float64`` edge lengths (m), rows as ``edges``.
    #[getter]
    fn edge_lengths<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_iter(py, self.graph.path.edges.iter().map(|e| e.length_m))
    }

    /// ``(R, 2)`` ``float64`` room centroids (m, world xy), row = room id.
    #[getter]
    fn room_centroids<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        table(py, self.graph.scene.rooms.iter().map(|r| r.centroid_xy_m))
    }

    /// ``(M, 3)`` ``float64`` object centroids (m, world), row = object id.
    #[getter]
    fn object_centroids<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        table(py, self.graph.scene.objects.iter().map(|o| o.centroid))
    }

    /// ``(M, 2, 3)`` ``float64`` object boxes, ``[min corner, max corner]`` (m, world).
    #[getter]
    fn object_boxes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let o = &self.graph.scene.objects;
        let flat = table(
            py,
            o.iter().map(|o| {
                let (a, b) = (o.bbox_min, o.bbox_max);
                [a[0], a[1], a[2], b[0], b[1], b[2]]
            }),
        )?;
        Ok(flat.reshape([o.len(), 2, 3])?.into_any())
    }

    /// ``(M, D)`` ``float32`` object features (L2-normalised), row = object id.
    #[getter]
    fn object_features<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let o = &self.graph.scene.objects;
        let flat: Vec<f32> = o.iter().flat_map(|o| o.feature.iter().copied()).collect();
        PyArray1::from_vec(py, flat).reshape([o.len(), self.graph.scene.feature_dim as usize])
    }

    /// The shortest route on the navigation graph, as ``opg route --json`` gives it.
    ///
    /// Args:
    ///     start: a node id (``--from N``), or a position ``(x, y)`` in metres in the map's
    ///         world frame (``--at X,Y``: the nearest node in line of sight).
    ///     goal: a node id (``--to N``), or a text query (``--to "the mug on the table"``:
    ///         the goal node of its best match, with the bundled phrase table).
    ///     algorithm: ``"astar"`` (default) or ``"dijkstra"``.
    ///
    /// Returns:
    ///     A dict: ``from``, ``to``, ``algorithm`` and ``route`` (``{"nodes": [ids, start
    ///     first], "length_m": float}``), ``from_position`` for a position start, and for a
    ///     text goal ``object`` and ``query`` (the best match, as ``query`` gives it).
    ///
    /// Raises:
    ///     InputError: a node that does not exist (named), a bad position, a text no object
    ///     matches (with the nearest objects), or no route (the ends are in different
    ///     connected components).
    #[pyo3(signature = (start, goal, *, algorithm="astar"))]
    fn route<'py>(
        &self,
        py: Python<'py>,
        start: &Bound<'py, PyAny>,
        goal: &Bound<'py, PyAny>,
        algorithm: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let from = self.start(start)?;
        if let Ok(n) = goal.extract::<i64>() {
            let n = id_of(n, "nav node", self.graph.path.nodes.len())?;
            return self.plan(py, from, Goal::Node(NavNodeId(n)), algorithm);
        }
        let Ok(text) = goal.extract::<String>() else {
            return Err(input("goal: not a node id (int) nor a text query (str)").into());
        };
        let answer = py
            .detach(|| -> Result<_, opg::Error> {
                let parser =
                    EnglishParser::with_room_words(self.graph.scene.rooms.iter().map(|r| &r.label));
                let parsed = parser.parse_english(&text)?;
                Ok(self
                    .bundled_index()?
                    .query(&parsed, &QueryOptions::default())?)
            })
            .or_raise()?;
        let Some(best) = answer.best() else {
            let why = answer.no_match.as_ref().map_or_else(
                || "no object matches".to_string(),
                |nm| format!("{}{}", nm.message, nm.nearest_text()),
            );
            return Err(input(format!("goal {text:?}: {why}")).into());
        };
        let plan = self
            .plan(py, from, Goal::Object(best.object), algorithm)?
            .cast_into::<PyDict>()?;
        plan.set_item("query", to_python(py, best)?)?;
        Ok(plan.into_any())
    }

    /// The shortest route from a navigation node to an object's goal node (the closest node
    /// that sees it), as ``opg route --from N --to-object ID --json`` gives it.
    ///
    /// Returns:
    ///     As ``route``, with ``object`` (the id) added.
    ///
    /// Raises:
    ///     InputError: a node or object that does not exist, an object no node sees, or no
    ///     route (each named).
    #[pyo3(signature = (start_node, object_id, *, algorithm="astar"))]
    fn route_to_object<'py>(
        &self,
        py: Python<'py>,
        start_node: i64,
        object_id: i64,
        algorithm: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let object = id_of(object_id, "object", self.graph.scene.objects.len())?;
        let from = id_of(start_node, "nav node", self.graph.path.nodes.len())?;
        self.plan(
            py,
            Start::Node(NavNodeId(from)),
            Goal::Object(ObjectId(object)),
            algorithm,
        )
    }

    /// Localises a panoramic observation on the navigation nodes (paper §III-D.2), as ``opg
    /// localize --observation FILE --json`` does (descriptors over all circular shifts, then
    /// geometric verification of the first candidates).
    ///
    /// Args:
    ///     observation: a dict in the observation format (docs/observation-format.md:
    ///         ``{"fov_rad": …, "keypoints": [{"bearing_rad", "label", "feature", "range_m"},
    ///         …]}``, base-frame bearings), or its JSON text.
    ///     top: at most this many nodes.
    ///
    /// Returns:
    ///     The ``matches`` of ``opg localize --json``, best first, each a dict: ``rank``,
    ///     ``node``, ``kind``, ``room`` (label or None), ``position_xy_m``, ``score``,
    ///     ``heading_rad``, ``heading_deg``, ``offset_xy_m`` (the robot's offset from the node,
    ///     or None) and ``inliers``.
    ///
    /// Raises:
    ///     InputError: an observation that does not parse or is not valid (no keypoints, a
    ///     feature of another dimension; the field is named), ``top`` below 1, or a graph
    ///     with no node to localise on.
    #[pyo3(signature = (observation, top=5))]
    fn localize<'py>(
        &self,
        py: Python<'py>,
        observation: &Bound<'py, PyAny>,
        top: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        let text = observation_from(py, observation)?;
        if top == 0 {
            return Err(input("top: 0; ask for at least one node").into());
        }
        let dim = self.graph.scene.feature_dim as usize;
        let report = py.detach(|| -> Result<_, Error> {
            let obs: Observation =
                serde_json::from_str(&text).map_err(|e| input(format!("observation: {e}")))?;
            obs.validate(dim)
                .map_err(|e| input(format!("observation: {e}")))?;
            let loc = self.localizer()?;
            let found = loc.localize(&obs, top).or_raise()?;
            Ok(LocalizeReport::new(
                &self.graph,
                loc,
                &found,
                "",
                "",
                obs.keypoints.len(),
                0.0,
                0.0,
            ))
        })?;
        to_python(py, &report.matches)
    }

    /// The graph as a ``networkx.Graph`` (``networkx.node_link_graph`` of the node-link JSON
    /// ``opg export --format json`` writes: room, object and nav nodes with their attributes,
    /// door/relation/nav/contains/supported_by/goal edges; docs/graph-format.md §6). networkx
    /// is imported here, not with ``opg``.
    ///
    /// Raises:
    ///     ImportError: networkx is not installed.
    fn to_networkx<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let nx = py.import("networkx")?;
        let doc = self.to_node_link(py)?;
        let kwargs = PyDict::new(py);
        kwargs.set_item("edges", "edges")?;
        nx.call_method("node_link_graph", (doc,), Some(&kwargs))
    }

    /// Reads a node-link document (``to_node_link``, or the JSON ``opg export --format json``
    /// writes; a dict or its text), checked as a graph file is.
    ///
    /// Raises:
    ///     FileFormatError: the document is not a valid graph (the field is named).
    #[staticmethod]
    fn from_node_link(py: Python<'_>, doc: &Bound<'_, PyAny>) -> PyResult<Graph> {
        let text: String = match doc.extract::<String>() {
            Ok(t) => t,
            Err(_) => py
                .import("json")?
                .call_method1("dumps", (doc,))
                .map_err(|e| input(format!("node-link document is not JSON data: {e}")))?
                .extract()?,
        };
        let graph = py
            .detach(|| opg_core::graph::node_link::from_node_link_str(&text))
            .or_raise()?;
        Ok(Graph::new(graph))
    }

    /// The node-link document ``opg export --format json`` writes, as a dict.
    fn to_node_link<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let text = py.detach(|| {
            opg_core::graph::export::export(
                &self.graph,
                opg_core::graph::export::ExportFormat::Json,
            )
        });
        py.import("json")?.call_method1("loads", (text,))
    }

    /// Room labels, in room id order.
    #[getter]
    fn room_labels(&self) -> Vec<String> {
        self.graph
            .scene
            .rooms
            .iter()
            .map(|r| r.label.clone())
            .collect()
    }

    /// Object labels, in object id order.
    #[getter]
    fn object_labels(&self) -> Vec<String> {
        self.graph
            .scene
            .objects
            .iter()
            .map(|o| o.label.clone())
            .collect()
    }

    /// Navigation nodes.
    #[getter]
    fn nav_node_count(&self) -> usize {
        self.graph.path.nodes.len()
    }

    /// Answers an open-vocabulary object query (paper §IV-A) as ``opg query`` does: the text is
    /// parsed (target, relation, anchor, room) and encoded with the bundled phrase table.
    ///
    /// Args:
    ///     text: e.g. ``"the vase on the tv stand in the living room"``.
    ///     top: at most this many matches.
    ///     encoder: a callable ``f(text: str) -> array (D,) | None`` encoding phrases into the
    ///         map's feature space (e.g. CLIP's text tower, when the features are CLIP's);
    ///         default the bundled all-MiniLM-L6-v2 phrase table (the simulator's features).
    ///         It is called for every object label, caption and room label, then the query's
    ///         phrases.
    ///
    /// Returns:
    ///     A list of matches, best first, each a dict: ``rank``, ``object``, ``label``,
    ///     ``caption``, ``centroid``, ``score``, ``explanation`` and ``goal_node`` (the
    ///     navigation node to drive to, or None). Empty when nothing matches.
    ///
    /// Raises:
    ///     InputError: an empty or unparsable query. HookError: the encoder raised or returned
    ///     a vector of another dimension (the original exception is its ``__cause__``).
    #[pyo3(signature = (text, top=5, *, encoder=None))]
    fn query<'py>(
        &self,
        py: Python<'py>,
        text: &str,
        top: usize,
        encoder: Option<Py<PyAny>>,
    ) -> PyResult<Vec<Bound<'py, PyAny>>> {
        let g = &self.graph;
        let opts = QueryOptions {
            top_k: top,
            ..QueryOptions::default()
        };
        let answer = py
            .detach(|| -> Result<_, opg::Error> {
                let parser = EnglishParser::with_room_words(g.scene.rooms.iter().map(|r| &r.label));
                let parsed = parser.parse_english(text)?;
                Ok(match encoder {
                    // The bundled table: the index is kept for the next query.
                    None => self.bundled_index()?.query(&parsed, &opts)?,
                    // A caller's encoder may change between calls: encoded anew.
                    Some(f) => {
                        let encoder = PyTextEncoder {
                            f,
                            dim: g.scene.feature_dim as usize,
                        };
                        QueryIndex::new(&g.scene, &encoder)?.query(&parsed, &opts)?
                    }
                })
            })
            .or_raise()?;
        answer
            .matches
            .iter()
            .map(|m| {
                let d = to_python(py, m)?.cast_into::<PyDict>()?;
                d.set_item("goal_node", g.path.goal_of(m.object).map(|n| n.0))?;
                Ok(d.into_any())
            })
            .collect()
    }

    fn __repr__(&self) -> String {
        format!(
            "Graph(rooms={}, objects={}, nav_nodes={}, source={:?})",
            self.graph.scene.rooms.len(),
            self.graph.scene.objects.len(),
            self.graph.path.nodes.len(),
            self.graph.meta.source
        )
    }
}
