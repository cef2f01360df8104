//! Integration tests of the hooks (`opg_core::hooks`): every hook is `Send + Sync`, a failing
//! hook stops its stage with an error naming the hook and what it was asked, a hook's vector
//! is checked, and the shared query index answers as the borrowed one.

use opg_core::graph::ObjectPathGraph;
use opg_core::graph::build::{BuildConfig, BuildError, BuildInput, build_graph, build_graph_with};
use opg_core::hooks::{
    CaptionHook, HookError, HookKind, Hooks, QueryParser, RelationLabeler, RoomLabeler, TextEncoder,
};
use opg_core::mapping::{HookCaption, MapError, MapResult, Mapper, MapperConfig, ObjectVotes};
use opg_core::query::{
    EnglishParser, ParsedQuery, QueryError, QueryIndex, QueryOptions, SharedQueryIndex,
    VocabularyEncoder,
};
use opg_core::recording::RecordingReader;
use opg_core::scene_graph::{
    GeometricRelationLabeler, PriorRoomLabeler, RelationLabel, RoomLabel, SceneGraphError,
    SceneObject,
};
use std::error::Error;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

fn repo_file(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

/// Maps the fixture recording (what `opg build fixtures/apartment.mcap` maps) with `hook`.
fn map_apartment(hook: Option<&dyn CaptionHook>) -> Result<MapResult, MapError> {
    let reader = RecordingReader::open(&repo_file("fixtures/apartment.mcap")).unwrap();
    let mut mapper = Mapper::new(MapperConfig::default())?;
    for frame in reader {
        mapper.add_frame(&frame.unwrap())?;
    }
    mapper.finish(hook)
}

/// The fixture recording mapped once.
fn apartment() -> &'static MapResult {
    static MAP: OnceLock<MapResult> = OnceLock::new();
    MAP.get_or_init(|| map_apartment(None).unwrap())
}

/// The hook error inside a stage's error.
trait HookInside: Error {
    fn hook_error(&self) -> Option<&HookError>;
}

impl HookInside for BuildError {
    fn hook_error(&self) -> Option<&HookError> {
        match self {
            BuildError::Hook(h) => Some(h),
            _ => None,
        }
    }
}

impl HookInside for MapError {
    fn hook_error(&self) -> Option<&HookError> {
        match self {
            MapError::Hook(h) => Some(h),
            _ => None,
        }
    }
}

impl HookInside for QueryError {
    fn hook_error(&self) -> Option<&HookError> {
        match self {
            QueryError::Hook(h) => Some(h),
            _ => None,
        }
    }
}

/// Asserts that `e` is `kind`'s failure on `context` with `message`, its text the hook
/// error's own (not wrapped again).
fn assert_hook_failed(e: &impl HookInside, kind: HookKind, context: &str, message: &str) {
    let h = e
        .hook_error()
        .unwrap_or_else(|| panic!("not a hook error: {e}"));
    assert_eq!(h.hook(), Some(kind), "{e}");
    assert_eq!(h.context(), context, "{e}");
    assert_eq!(h.message(), message, "{e}");
    assert_eq!(
        e.to_string(),
        format!("{} failed on {context}: {message}", kind.name())
    );
}

fn input(map: &MapResult) -> BuildInput<'_> {
    BuildInput {
        map,
        source: "apartment.mcap",
        mapper_config_json: "{}",
    }
}

fn minilm() -> &'static VocabularyEncoder {
    opg_core::query::bundled::minilm_encoder()
}

/// A Python exception's stand-in: the error a binding puts behind a hook's message.
#[derive(Debug)]
struct PyErr(&'static str);

impl std::fmt::Display for PyErr {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Traceback: {}", self.0)
    }
}

impl Error for PyErr {}

fn assert_send_sync<T: Send + Sync + ?Sized>() {}

#[test]
fn hook_objects_and_shared_forms_are_send_and_sync() {
    assert_send_sync::<dyn CaptionHook>();
    assert_send_sync::<dyn RoomLabeler>();
    assert_send_sync::<dyn RelationLabeler>();
    assert_send_sync::<dyn QueryParser>();
    assert_send_sync::<dyn TextEncoder>();
    assert_send_sync::<Hooks>();
    assert_send_sync::<HookError>();
    assert_send_sync::<SharedQueryIndex>();
    assert_send_sync::<BuildError>();
    assert_send_sync::<QueryError>();
}

#[test]
fn default_hooks_build_the_same_bytes_as_build_graph() {
    let map = apartment();
    let cfg = BuildConfig::default();
    let plain = build_graph(map, "apartment.mcap", "{}", &cfg, &|_| ()).unwrap();
    let stages = Arc::new(Mutex::new(Vec::new()));
    let seen = Arc::clone(&stages);
    let hooks = Hooks {
        progress: Some(Arc::new(move |s| seen.lock().unwrap().push(s))),
        ..Hooks::default()
    };
    let with = build_graph_with(input(map), &cfg, &hooks).unwrap();
    assert_eq!(plain.to_bytes().unwrap(), with.to_bytes().unwrap());
    assert_eq!(stages.lock().unwrap().len(), 2, "one report per stage");
    // The built-in labelers passed explicitly are the defaults.
    let explicit = Hooks {
        room_labeler: Some(Arc::new(PriorRoomLabeler::bundled())),
        relation_labeler: Some(Arc::new(GeometricRelationLabeler::from_config(
            &cfg.scene_graph.objects,
        ))),
        progress: None,
    };
    let with = build_graph_with(input(map), &cfg, &explicit).unwrap();
    assert_eq!(plain.to_bytes().unwrap(), with.to_bytes().unwrap());
    assert!(plain.scene.rooms.len() >= 3, "{}", plain.scene.rooms.len());
    assert!(plain.scene.relations.len() >= 3);
}

/// Labels rooms "room", failing at the `fail_at`-th call (0-based).
struct FlakyRoomLabeler {
    calls: AtomicUsize,
    fail_at: usize,
}

impl RoomLabeler for FlakyRoomLabeler {
    fn label_room(&self, _objects: &[&SceneObject]) -> Result<RoomLabel, HookError> {
        if self.calls.fetch_add(1, Ordering::SeqCst) == self.fail_at {
            return Err(HookError::with_source(
                "the language model timed out",
                PyErr("TimeoutError"),
            ));
        }
        Ok(RoomLabel {
            label: "room".into(),
            score: 1.0,
        })
    }
}

#[test]
fn a_failing_room_labeler_stops_the_build_naming_the_room() {
    let labeler = Arc::new(FlakyRoomLabeler {
        calls: AtomicUsize::new(0),
        fail_at: 2,
    });
    let hooks = Hooks {
        room_labeler: Some(labeler.clone()),
        ..Hooks::default()
    };
    let e = build_graph_with(input(apartment()), &BuildConfig::default(), &hooks).unwrap_err();
    // Rooms are labelled in id order; the build error is the hook's, untouched, its source
    // the hook's source.
    assert_hook_failed(
        &e,
        HookKind::RoomLabeler,
        "room 2",
        "the language model timed out",
    );
    assert_eq!(
        e.source().unwrap().to_string(),
        "Traceback: TimeoutError",
        "the source chain reaches the Python error"
    );
    assert_eq!(
        labeler.calls.load(Ordering::SeqCst),
        3,
        "no room after the failure"
    );
    // The scene-graph stage alone says the same.
    let relations = GeometricRelationLabeler::default();
    let labeler = FlakyRoomLabeler {
        calls: AtomicUsize::new(0),
        fail_at: 0,
    };
    let e = opg_core::scene_graph::build_scene_graph_with(
        apartment(),
        &Default::default(),
        &labeler,
        &relations,
    )
    .unwrap_err();
    assert!(
        matches!(&e, SceneGraphError::Hook(h) if h.context() == "room 0"),
        "{e}"
    );
}

/// The geometric labeler that fails on the `fail_at`-th pair, recording the pairs it was asked.
struct FlakyRelationLabeler {
    asked: Mutex<Vec<(u32, u32)>>,
    fail_at: usize,
}

impl RelationLabeler for FlakyRelationLabeler {
    fn label(
        &self,
        subject: &SceneObject,
        object: &SceneObject,
        object_top_z_m: f64,
    ) -> Result<Option<(RelationLabel, f32)>, HookError> {
        let mut asked = self.asked.lock().unwrap();
        asked.push((subject.id.0, object.id.0));
        if asked.len() - 1 == self.fail_at {
            return Err(HookError::new("ValueError: no relation for this pair"));
        }
        GeometricRelationLabeler::default().label(subject, object, object_top_z_m)
    }
}

#[test]
fn a_failing_relation_labeler_stops_the_build_naming_the_pair() {
    let labeler = Arc::new(FlakyRelationLabeler {
        asked: Mutex::new(Vec::new()),
        fail_at: 1,
    });
    let hooks = Hooks {
        relation_labeler: Some(labeler.clone()),
        ..Hooks::default()
    };
    let e = build_graph_with(input(apartment()), &BuildConfig::default(), &hooks).unwrap_err();
    let asked = labeler.asked.lock().unwrap().clone();
    assert_eq!(asked.len(), 2, "no pair after the failure");
    let (s, o) = asked[1];
    assert_hook_failed(
        &e,
        HookKind::RelationLabeler,
        &format!("objects {s} and {o}"),
        "ValueError: no relation for this pair",
    );
    assert!(e.source().is_none(), "no source was given");
    // Deterministic: the same pair fails again.
    let again = Arc::new(FlakyRelationLabeler {
        asked: Mutex::new(Vec::new()),
        fail_at: 1,
    });
    let hooks = Hooks {
        relation_labeler: Some(again),
        ..Hooks::default()
    };
    let e2 = build_graph_with(input(apartment()), &BuildConfig::default(), &hooks).unwrap_err();
    assert_eq!(e.to_string(), e2.to_string());
}

struct FlakyCaptions;

impl CaptionHook for FlakyCaptions {
    fn caption(&self, votes: &ObjectVotes) -> Result<Option<HookCaption>, HookError> {
        if votes.id.0 == 1 {
            return Err(HookError::with_source(
                "the VLM returned no caption",
                PyErr("RuntimeError"),
            ));
        }
        Ok(None)
    }
}

#[test]
fn a_failing_caption_hook_stops_the_mapper_naming_the_object() {
    assert!(apartment().objects.len() >= 2);
    let e = map_apartment(Some(&FlakyCaptions)).unwrap_err();
    assert_hook_failed(
        &e,
        HookKind::CaptionHook,
        "object 1",
        "the VLM returned no caption",
    );
    assert_eq!(e.source().unwrap().to_string(), "Traceback: RuntimeError");
}

/// A parser that always fails (an LLM without quota).
struct NoQuota;

impl QueryParser for NoQuota {
    fn parse(&self, _query: &str) -> Result<ParsedQuery, HookError> {
        Err(HookError::new("quota exceeded"))
    }
}

#[test]
fn a_failing_parser_names_the_query() {
    let graph = opg_core::graph::example_graph();
    let index = QueryIndex::new(&graph.scene, minilm()).unwrap();
    let e = index
        .query_text(&NoQuota, "the mug", &QueryOptions::default())
        .unwrap_err();
    assert_hook_failed(
        &e,
        HookKind::QueryParser,
        "query \"the mug\"",
        "quota exceeded",
    );
}

/// The bundled encoder, except for one text, where it fails or answers `bad`.
struct Faulty {
    text: String,
    bad: Option<Vec<f32>>,
}

fn faulty(text: &str, bad: Option<Vec<f32>>) -> Faulty {
    Faulty {
        text: text.into(),
        bad,
    }
}

impl TextEncoder for Faulty {
    fn dim(&self) -> usize {
        minilm().dim()
    }

    fn encode(&self, text: &str) -> Result<Option<Vec<f32>>, HookError> {
        if text != self.text {
            return minilm().encode(text);
        }
        match &self.bad {
            Some(v) => Ok(Some(v.clone())),
            None => Err(HookError::with_source(
                "CUDA out of memory",
                PyErr("OutOfMemoryError"),
            )),
        }
    }
}

fn query_with(encoder: &Faulty, text: &str) -> Result<String, QueryError> {
    let graph = opg_core::graph::example_graph();
    let index = QueryIndex::new(&graph.scene, encoder)?;
    let answer = index.query_text(&EnglishParser::default(), text, &QueryOptions::default())?;
    Ok(serde_json::to_string(&answer).unwrap())
}

#[test]
fn a_failing_encoder_names_the_text() {
    let graph = opg_core::graph::example_graph();
    let label = graph.scene.objects[0].label.clone();
    // While the index encodes the graph's labels.
    let e = query_with(&faulty(&label, None), "the mug").unwrap_err();
    let context = format!("the label of object 0 {label:?}");
    assert_hook_failed(&e, HookKind::TextEncoder, &context, "CUDA out of memory");
    assert_eq!(
        e.source().unwrap().to_string(),
        "Traceback: OutOfMemoryError"
    );
    // While it encodes the query.
    let e = query_with(&faulty("kettle", None), "the kettle").unwrap_err();
    let context = "the query's target \"kettle\"";
    assert_hook_failed(&e, HookKind::TextEncoder, context, "CUDA out of memory");
}

#[test]
fn a_wrong_dimension_or_non_finite_vector_is_the_encoders_error() {
    let e = query_with(&faulty("kettle", Some(vec![1.0, 0.0, 0.0])), "the kettle").unwrap_err();
    let context = "the query's target \"kettle\"";
    let message = "returned 3 values, its dimension is 384";
    assert_hook_failed(&e, HookKind::TextEncoder, context, message);
    let mut nan = vec![0.0f32; 384];
    nan[0] = 1.0;
    nan[7] = f32::NAN;
    let e = query_with(&faulty("desk", Some(nan)), "the kettle on the desk").unwrap_err();
    let message = "returned the non-finite value NaN at index 7";
    assert_hook_failed(
        &e,
        HookKind::TextEncoder,
        "the query's anchor \"desk\"",
        message,
    );
    // The same encoder answers other texts as the bundled one does.
    let ok = query_with(&faulty("desk", Some(vec![])), "the kettle").unwrap();
    let graph = opg_core::graph::example_graph();
    let plain = QueryIndex::new(&graph.scene, minilm())
        .unwrap()
        .query_text(
            &EnglishParser::default(),
            "the kettle",
            &QueryOptions::default(),
        )
        .unwrap();
    assert_eq!(ok, serde_json::to_string(&plain).unwrap());
}

#[test]
fn a_shared_index_answers_as_the_borrowed_one() {
    let built = build_graph(
        apartment(),
        "apartment.mcap",
        "{}",
        &BuildConfig::default(),
        &|_| (),
    )
    .unwrap();
    let fixture = ObjectPathGraph::load(&repo_file("fixtures/example.opg")).unwrap();
    let queries = [
        "the mug on the table",
        "the book in the bedroom",
        "the sofa in the living room",
        "the lamp next to the bed",
        "the giraffe",
    ];
    for graph in [built, fixture] {
        let graph = Arc::new(graph);
        let parser = EnglishParser::with_room_words(graph.scene.rooms.iter().map(|r| &r.label));
        let borrowed = QueryIndex::new(&graph.scene, minilm()).unwrap();
        let encoder: Arc<dyn TextEncoder> = Arc::new(minilm().clone());
        let shared: SharedQueryIndex = QueryIndex::new(Arc::clone(&graph), encoder).unwrap();
        // Held by another thread, as a binding releasing the GIL would.
        let shared = Arc::new(shared);
        for q in queries {
            let want = serde_json::to_string(
                &borrowed
                    .query_text(&parser, q, &QueryOptions::default())
                    .unwrap(),
            )
            .unwrap();
            let (index, parser) = (Arc::clone(&shared), parser.clone());
            let got = std::thread::spawn(move || {
                serde_json::to_string(
                    &index
                        .query_text(&parser, q, &QueryOptions::default())
                        .unwrap(),
                )
                .unwrap()
            })
            .join()
            .unwrap();
            assert_eq!(got, want, "{q}");
        }
    }
}
