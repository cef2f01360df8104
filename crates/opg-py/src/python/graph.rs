//! `opg.build` and `opg.Graph`: the object–path graph (paper §III-B, §III-C) built from a
//! fused map, with Python callables as hooks, saved and loaded as the `.opg` file `opg build`
//! writes, and queried in text (§IV-A) with the bundled phrase table.

use super::convert::{config_from, to_python};
use super::errors::OrRaise;
use super::hooks::{PyRoomLabeler, PyTextEncoder};
use super::mapping::Map;
use opg_core::graph::ObjectPathGraph;
use opg_core::graph::build::{BuildConfig, BuildInput, build_graph_with};
use opg_core::hooks::Hooks;
use opg_core::query::{EnglishParser, QueryIndex, QueryOptions, TextEncoder, VocabularyEncoder};
use opg_core::scene_graph::RoomLabeler;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use std::path::PathBuf;
use std::sync::Arc;

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Graph>()?;
    m.add_function(wrap_pyfunction!(build, m)?)?;
    m.add_function(wrap_pyfunction!(load_graph, m)?)?;
    Ok(())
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
///
/// Returns:
///     The graph; the same map, settings and (deterministic) labeler give the same bytes.
///
/// Raises:
///     ConfigError: a bad setting. HookError: the labeler raised (the original exception is
///     its ``__cause__``); nothing is built. InputError: the map cannot be built on.
#[pyfunction]
#[pyo3(signature = (map, config=None, *, room_labeler=None))]
fn build(
    py: Python<'_>,
    map: &Map,
    config: Option<&Bound<'_, PyAny>>,
    room_labeler: Option<Py<PyAny>>,
) -> PyResult<Graph> {
    let cfg: BuildConfig = config_from(config, "build config")?;
    let hooks = Hooks {
        room_labeler: room_labeler.map(|f| Arc::new(PyRoomLabeler(f)) as Arc<dyn RoomLabeler>),
        ..Hooks::default()
    };
    let file = map.file();
    let graph = py
        .detach(|| build_graph_with(BuildInput::from(file), &cfg, &hooks))
        .or_raise()?;
    Ok(Graph { graph })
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
    graph: ObjectPathGraph,
}

#[pymethods]
impl Graph {
    /// Reads a ``.opg`` file.
    ///
    /// Raises:
    ///     FileFormatError: the file is not a valid graph (named). OSError: it cannot be read.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Graph> {
        Ok(Graph {
            graph: py.detach(|| ObjectPathGraph::load(&path)).or_raise()?,
        })
    }

    /// Reads a graph file's bytes.
    ///
    /// Raises:
    ///     FileFormatError: the bytes are not a valid graph.
    #[staticmethod]
    fn from_bytes(data: &[u8]) -> PyResult<Graph> {
        Ok(Graph {
            graph: ObjectPathGraph::from_bytes(data).or_raise()?,
        })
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

    /// Room labels, in room id order.
    #[getter]
    fn rooms(&self) -> Vec<String> {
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
        let encoder: Box<dyn TextEncoder> = match encoder {
            Some(f) => Box::new(PyTextEncoder {
                f,
                dim: g.scene.feature_dim as usize,
            }),
            None => Box::new(VocabularyEncoder::new(
                opg_core::query::bundled::minilm().clone(),
            )),
        };
        let answer = py
            .detach(|| -> Result<_, opg::Error> {
                let parser = EnglishParser::with_room_words(g.scene.rooms.iter().map(|r| &r.label));
                let index = QueryIndex::new(&g.scene, encoder)?;
                let opts = QueryOptions {
                    top_k: top,
                    ..QueryOptions::default()
                };
                Ok(index.query(&parser.parse_english(text)?, &opts)?)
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
