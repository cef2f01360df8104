//! `opg demo`: the main job on the bundled fixture, the whole chain: scene → recording → read
//! back → map (fused objects) → build (object–path graph) → query ("the vase on the tv stand in
//! the living room") → localise (the robot at the start of its exploration, on one panoramic
//! observation) → route (to the answer's goal node) → simulate (servo along the route, then the
//! final approach to the object) → render (the graph with the route and the driven path).

use opg_core::geometry::Pose2;
use opg_core::graph::build::{BuildConfig, build_graph};
use opg_core::query::{EnglishParser, QueryIndex, QueryOptions, VocabularyEncoder};
use opg_core::recording::{WriteOptions, read_recording};
use opg_sim::frames::FrameAlignment;
use opg_sim::nav::{NavConfig, NavGraph, NavStop, NavWorld, drive_navigator};
use opg_sim::objnav::{ApproachEnd, approach_object, target_of};
use opg_sim::record::{RecordConfig, record_scene};
use opg_sim::world::Scene;
use opg_viz::graph::GraphRenderOptions;
use opg_viz::nav::render_nav_to_file;
use opg_viz::{RenderOptions, render_scene_to_file};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// What the demo did, with the files it wrote.
#[derive(Clone, Debug, Serialize)]
pub struct DemoSummary {
    /// Scene name.
    pub scene: String,
    /// Rooms, doors, objects of the scene.
    pub rooms: usize,
    /// Doors of the scene.
    pub doors: usize,
    /// Objects of the scene.
    pub objects: usize,
    /// The scene file written.
    pub scene_file: PathBuf,
    /// The recording written.
    pub recording: PathBuf,
    /// Frames recorded (and read back).
    pub frames: u64,
    /// Segments recorded.
    pub segments: u64,
    /// Detections recorded.
    pub detections: u64,
    /// Path length of the exploration (m).
    pub path_length_m: f64,
    /// Size of the recording (bytes).
    pub recording_bytes: u64,
    /// The fused segment file written.
    pub fused: PathBuf,
    /// Objects fused from the recording.
    pub fused_objects: usize,
    /// The picture of the exploration written.
    pub picture: PathBuf,
    /// The object–path graph written.
    pub graph: PathBuf,
    /// Its navigation nodes.
    pub nodes: usize,
    /// Its navigation edges.
    pub edges: usize,
    /// Its rooms.
    pub graph_rooms: usize,
    /// Its objects.
    pub graph_objects: usize,
    /// The query asked.
    pub query: String,
    /// What answered it: label, room and supporter as the explanation names them.
    pub answer: String,
    /// The answer's score.
    pub answer_score: f32,
    /// Distance from the answer's centroid to the truth object of the query's category nearest
    /// it (m, map frame vs world frame carried by the alignment; a check, not used to drive).
    pub answer_error_m: f64,
    /// The node the start observation was localised at.
    pub start_node: u32,
    /// Distance from the true start to that node's true position (m).
    pub start_node_distance_m: f64,
    /// The route's nodes.
    pub route: Vec<u32>,
    /// The route's length on the graph (m).
    pub route_length_m: f64,
    /// Whether the robot arrived at the goal node.
    pub arrived: bool,
    /// How the final approach ended.
    pub approach: Option<ApproachEnd>,
    /// Node transitions driven, and those ending within 0.3 m of their node.
    pub transitions: [usize; 2],
    /// Distance driven (m).
    pub driven_m: f64,
    /// Simulated time (s).
    pub time_s: f64,
    /// Distance from where the robot stopped to the answer's true position (m, floor plane).
    pub final_distance_m: f64,
    /// The navigation picture written (graph, route, driven path).
    pub nav_picture: PathBuf,
    /// The stages that ran, in order.
    pub stages: Vec<String>,
}

impl DemoSummary {
    /// A one-screen text summary.
    pub fn to_text(&self) -> String {
        format!(
            "opg demo — {scene}\n\
             \x20 scene      {rooms} rooms, {doors} doors, {objects} objects → {sf}\n\
             \x20 recording  {frames} frames over {len:.1} m: {seg} segments, {det} detections → {rec} ({mb:.1} MB, read back OK)\n\
             \x20 map        {fo} fused objects → {fused}\n\
             \x20 build      {gr} rooms, {go} objects, {nodes} nodes, {edges} edges → {graph}\n\
             \x20 query      {query:?} → {answer} (score {score:.2}; {aerr:.2} m from the true object)\n\
             \x20 localise   start observation → node {sn} ({snd:.2} m from the true start)\n\
             \x20 route      {rn} nodes, {rl:.1} m on the graph\n\
             \x20 simulate   {arr}; approach {app}; {tok}/{tn} transitions within 0.3 m; {dm:.1} m driven in {ts:.0} s; stopped {fd:.2} m from the object\n\
             \x20 pictures   {pic} (exploration), {nav} (route and driven path)\n\
             \x20 stages     {stages}\n",
            scene = self.scene,
            rooms = self.rooms,
            doors = self.doors,
            objects = self.objects,
            sf = self.scene_file.display(),
            frames = self.frames,
            len = self.path_length_m,
            seg = self.segments,
            det = self.detections,
            rec = self.recording.display(),
            mb = self.recording_bytes as f64 / 1e6,
            fo = self.fused_objects,
            fused = self.fused.display(),
            gr = self.graph_rooms,
            go = self.graph_objects,
            nodes = self.nodes,
            edges = self.edges,
            graph = self.graph.display(),
            query = self.query,
            answer = self.answer,
            score = self.answer_score,
            aerr = self.answer_error_m,
            sn = self.start_node,
            snd = self.start_node_distance_m,
            rn = self.route.len(),
            rl = self.route_length_m,
            arr = if self.arrived {
                "arrived at the goal node"
            } else {
                "did not arrive at the goal node"
            },
            app = self
                .approach
                .map_or("not run".into(), |a| format!("{a:?}").to_lowercase()),
            tok = self.transitions[1],
            tn = self.transitions[0],
            dm = self.driven_m,
            ts = self.time_s,
            fd = self.final_distance_m,
            pic = self.picture.display(),
            nav = self.nav_picture.display(),
            stages = self.stages.join(" → "),
        )
    }
}

/// The demo's query on the fixture apartment (a vase stands on the living room's TV stand).
pub const DEFAULT_QUERY: &str = "the vase on the tv stand in the living room";

/// Why the demo failed (the stage and its error).
#[derive(Debug, thiserror::Error)]
#[error("demo, stage {stage}: {message}")]
pub struct DemoError {
    /// The stage that failed.
    pub stage: &'static str,
    /// Its error.
    pub message: String,
}

fn stage<T, E: std::fmt::Display>(stage: &'static str, r: Result<T, E>) -> Result<T, DemoError> {
    r.map_err(|e| DemoError {
        stage,
        message: e.to_string(),
    })
}

/// Runs the demo into `out` (created if missing) on `scene` (default: the fixture apartment).
pub fn run(
    out: &Path,
    scene: Option<&Path>,
    query: &str,
    seed: u64,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<DemoSummary, DemoError> {
    stage("prepare", std::fs::create_dir_all(out))?;
    let scene = match scene {
        Some(p) => stage("load scene", Scene::load(p))?,
        None => stage("load fixture", opg_sim::fixtures::apartment())?,
    };
    let scene_file = out.join("scene.scene.json");
    stage("save scene", scene.save(&scene_file))?;
    let recording = out.join("run.mcap");
    let cfg = RecordConfig {
        seed,
        ..Default::default()
    };
    let outcome = stage(
        "record",
        record_scene(&scene, &cfg, &recording, &WriteOptions::default(), progress),
    )?;
    let back = stage("read back", read_recording(&recording))?;
    if back.frames.len() as u64 != outcome.summary.frames {
        return Err(DemoError {
            stage: "read back",
            message: format!(
                "wrote {} frames, read {}",
                outcome.summary.frames,
                back.frames.len()
            ),
        });
    }
    let mapper_cfg = opg_core::mapping::MapperConfig::default();
    let result = stage(
        "map",
        opg_core::mapping::map_frames(back.frames.iter(), &mapper_cfg, None),
    )?;
    let fused = out.join("run.fused");
    let fused_objects = result.objects.len();
    let file = opg_core::fused::FusedFile {
        source: back.meta.scene.clone(),
        mapper_config_json: serde_json::to_string(&mapper_cfg).expect("config serialises"),
        result,
    };
    stage("save map", file.save(&fused))?;
    let trajectory = back
        .frames
        .iter()
        .filter_map(|f| {
            f.world_from_base_truth
                .map(|p| [p.translation[0], p.translation[1]])
        })
        .collect();
    let picture = out.join("map.png");
    let opts = RenderOptions {
        trajectory: Some(trajectory),
        title: Some(format!("{} — exploration", scene.name)),
        ..Default::default()
    };
    stage(
        "picture",
        render_scene_to_file(&scene.picture(), &opts, &picture),
    )?;

    // Build: the object–path graph, as `opg build` makes it.
    let mut build_cfg = BuildConfig::default();
    build_cfg.path_graph.seed = seed;
    let graph = stage(
        "build",
        build_graph(
            &file.result,
            &file.source,
            &file.mapper_config_json,
            &build_cfg,
            &|_| (),
        ),
    )?;
    let graph_file = out.join("run.opg");
    stage("save graph", graph.save(&graph_file))?;

    // The navigator on the graph (its verified localiser, router and executor); the map's
    // frame is carried into the world by the recording's truth poses.
    let alignment = FrameAlignment::new(&back.frames);
    let nav_cfg = NavConfig::default();
    let world = stage("localise", NavWorld::new(&scene, &cfg.sensors, seed))?;
    let nav = stage(
        "localise",
        NavGraph::new(
            &graph,
            alignment.as_ref(),
            &nav_cfg.navigator.executor.servo,
        ),
    )?;
    let mut navigator = stage("localise", nav.navigator(&nav_cfg))?;

    // Query: the answer's goal node is where the route ends.
    let encoder = VocabularyEncoder::new(opg_core::query::bundled::minilm().clone());
    let index = stage("query", QueryIndex::new(&graph.scene, &encoder))?;
    let parser = EnglishParser::with_room_words(graph.scene.rooms.iter().map(|r| &r.label));
    let best = stage(
        "query",
        navigator.set_goal_text(query, &index, &parser, &QueryOptions::default()),
    )?;
    let object = graph
        .scene
        .objects
        .get(best.object.index())
        .ok_or_else(|| DemoError {
            stage: "query",
            message: format!("the answer {} is not in the graph", best.object),
        })?;
    let describe = {
        let e = &best.explanation;
        let mut d = format!("{} {}", best.label, best.object);
        if let Some(sup) = &e.supporter {
            let rel = sup
                .relation
                .map_or("by", opg_core::scene_graph::RelationLabel::phrase);
            d.push_str(&format!(" {rel} {}", sup.label));
        }
        if let Some(room) = &e.room {
            d.push_str(&format!(" in {}", room.label));
        }
        d
    };

    // Localise, route and simulate: the robot where its exploration began; the navigator
    // localises its first panoramic observation, plans to the answer's goal node and servoes.
    let start = back
        .frames
        .iter()
        .find_map(|f| f.world_from_base_truth)
        .map(|p| {
            let iso = p.to_isometry();
            Pose2::new(
                iso.translation.x,
                iso.translation.y,
                iso.rotation.euler_angles().2,
            )
        })
        .ok_or_else(|| DemoError {
            stage: "localise",
            message: "the recording has no true poses to start the robot at".into(),
        })?;
    let driven = stage(
        "simulate",
        drive_navigator(&world, &nav, navigator, start, &nav_cfg.robot, seed),
    )?;
    let start_node = match (driven.stop, driven.route.first()) {
        (NavStop::NotLocalised { attempts }, _) => {
            return Err(DemoError {
                stage: "localise",
                message: format!("the start observation was not localised ({attempts} attempts)"),
            });
        }
        (NavStop::NoRoute { from, to }, _) => {
            return Err(DemoError {
                stage: "route",
                message: format!("no route from node {from} to the goal node {to}"),
            });
        }
        (_, Some(&n)) => n,
        (_, None) => {
            return Err(DemoError {
                stage: "route",
                message: "the navigator planned no route".into(),
            });
        }
    };
    let approach = match (driven.reached, driven.path.last()) {
        (true, Some(&end)) => Some(stage(
            "simulate",
            approach_object(
                &world,
                end,
                &target_of(object),
                &opg_servo::ApproachConfig::default(),
                &nav_cfg.robot,
                opg_sim::nav::mix_seed(seed, 0xA9),
            ),
        )?),
        _ => None,
    };
    let mut path_world: Vec<Pose2> = driven.path.clone();
    if let Some(a) = &approach {
        path_world.extend_from_slice(&a.path);
    }
    let to_map = |p: &Pose2| match &alignment {
        Some(a) => {
            let m = a.to_odom(p);
            [m.x_m, m.y_m]
        }
        None => [p.x_m, p.y_m],
    };
    let to_world = |p: [f64; 2]| match &alignment {
        Some(a) => {
            let w = a.to_world(&Pose2::new(p[0], p[1], 0.0));
            [w.x_m, w.y_m]
        }
        None => p,
    };
    let path_map: Vec<[f64; 2]> = path_world.iter().map(to_map).collect();
    let nav_picture = out.join("nav.png");
    let nav_opts = GraphRenderOptions {
        route: Some(driven.route.clone()),
        title: Some(format!("{} — {query:?}", scene.name)),
        ..GraphRenderOptions::default()
    };
    stage(
        "render",
        render_nav_to_file(&graph, &nav_opts, &path_map, &nav_picture),
    )?;
    let answer_world = to_world([object.centroid[0], object.centroid[1]]);
    let answer_error_m = scene
        .objects
        .iter()
        .filter(|o| o.category == object.label)
        .map(|o| (o.center[0] - answer_world[0]).hypot(o.center[1] - answer_world[1]))
        .fold(f64::INFINITY, f64::min);
    let end = path_world.last().copied().unwrap_or(start);
    let start_node_distance_m = nav.true_position(start_node).map_or(f64::INFINITY, |p| {
        (p[0] - start.x_m).hypot(p[1] - start.y_m)
    });
    Ok(DemoSummary {
        scene: scene.name.clone(),
        rooms: scene.rooms.len(),
        doors: scene.doors.len(),
        objects: scene.objects.len(),
        scene_file,
        recording_bytes: std::fs::metadata(&recording).map(|m| m.len()).unwrap_or(0),
        recording,
        frames: outcome.summary.frames,
        segments: outcome.summary.segments,
        detections: outcome.summary.detections,
        path_length_m: outcome.path_length_m,
        fused,
        fused_objects,
        picture,
        graph: graph_file,
        nodes: graph.path.nodes.len(),
        edges: graph.path.edges.len(),
        graph_rooms: graph.scene.rooms.len(),
        graph_objects: graph.scene.objects.len(),
        query: query.into(),
        answer: describe,
        answer_score: best.score,
        answer_error_m,
        start_node: start_node.0,
        start_node_distance_m,
        route: driven.route.iter().map(|n| n.0).collect(),
        route_length_m: driven.graph_path_length_m,
        arrived: driven.reached,
        approach: approach.as_ref().map(|a| a.end),
        transitions: [
            driven.transitions.len(),
            driven.transitions.iter().filter(|t| t.success()).count(),
        ],
        driven_m: driven.driven_length_m + approach.as_ref().map_or(0.0, |a| a.driven_length_m),
        time_s: driven.time_s + approach.as_ref().map_or(0.0, |a| a.time_s),
        final_distance_m: (end.x_m - answer_world[0]).hypot(end.y_m - answer_world[1]),
        nav_picture,
        stages: [
            "scene",
            "record",
            "read back",
            "map",
            "build",
            "query",
            "localise",
            "route",
            "simulate",
            "render",
        ]
        .map(String::from)
        .to_vec(),
    })
}
