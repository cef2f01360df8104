//! Closed-loop route navigation on the fixture apartment (issue 7): `opg_sim::nav::drive_route`
//! on the graph built from the committed recording, and the E4 / E5 harness on that one scene
//! with small counts.
//!
//! Run with `--nocapture` to see the figures.

use opg_core::NavNodeId;
use opg_core::geometry::Pose2;
use opg_core::graph::ObjectPathGraph;
use opg_core::route::Goal;
use opg_eval::e4_servo::{E4Config, FOVS_DEG, PLOT_FILE, SNAPSHOT_SIZES, evaluate_e4};
use opg_eval::e5_nav::{E5Config, evaluate_e5};
use opg_eval::graphs::graph_of_run;
use opg_eval::{SceneRun, e4_servo};
use opg_servo::RelayMode;
use opg_sim::frames::FrameAlignment;
use opg_sim::nav::{
    NavConfig, NavGraph, NavStop, NavWorld, TransitionEnd, drive_route, drive_to_goal,
};
use std::path::Path;
use std::sync::OnceLock;

struct Fixture {
    run: SceneRun,
    graph: ObjectPathGraph,
}

/// The committed recording mapped and built as `opg build` does (once per test binary).
fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/apartment.mcap");
        let opg_sim::truth::SimRecording {
            recording: rec,
            truth,
        } = opg_sim::truth::read_sim_recording(&path).expect("the fixture recording reads");
        let mapper_config = opg_core::mapping::MapperConfig::default();
        let map = opg_core::mapping::map_frames(rec.frames.iter(), &mapper_config, None)
            .expect("the fixture maps");
        let run = SceneRun {
            name: "fixture:apartment".into(),
            scene: opg_sim::fixtures::apartment().expect("the fixture scene loads"),
            frames: rec.frames,
            truth,
            mapper_config,
            map,
            // The fixture recording is in the standard condition.
            sensors: opg_sim::sensors::SensorConfig::default(),
        };
        let graph = graph_of_run(&run, 0).expect("the graph builds");
        Fixture { run, graph }
    })
}

/// The fixture's world (the recording's sensors and features) and navigation graph, with the
/// default navigation settings.
fn fixture_world() -> (NavWorld<'static>, NavGraph, NavConfig) {
    let f = fixture();
    let sensors = opg_sim::record::RecordConfig::default().sensors;
    let world = NavWorld::new(&f.run.scene, &sensors, RECORDING_SEED).unwrap();
    let alignment = FrameAlignment::new(&f.run.frames);
    let cfg = NavConfig::default();
    let nav = NavGraph::new(&f.graph, alignment.as_ref(), &cfg.navigator.executor.servo).unwrap();
    (world, nav, cfg)
}

/// The fixture recording was made with seed 0 (scripts/regen-fixtures).
const RECORDING_SEED: u64 = 0;

fn drive(from: u32, to: u32, mode: RelayMode, seed: u64) -> opg_sim::nav::NavOutcome {
    drive_scanning(from, to, mode, seed, opg_sim::nav::NAV_SCAN_RAYS)
}

/// [`drive`] with wall scans of `scan_rays` rays (0: none).
fn drive_scanning(
    from: u32,
    to: u32,
    mode: RelayMode,
    seed: u64,
    scan_rays: usize,
) -> opg_sim::nav::NavOutcome {
    let f = fixture();
    let sensors = opg_sim::record::RecordConfig::default().sensors;
    let mut world = NavWorld::new(&f.run.scene, &sensors, RECORDING_SEED).unwrap();
    world.scan_rays = scan_rays;
    let alignment = FrameAlignment::new(&f.run.frames);
    let mut cfg = NavConfig::default();
    cfg.navigator.executor.relay_mode = mode;
    let nav = NavGraph::new(&f.graph, alignment.as_ref(), &cfg.navigator.executor.servo).unwrap();
    let route = nav.router().astar(NavNodeId(from), NavNodeId(to)).unwrap();
    drive_route(&world, &nav, &route.nodes, &cfg, seed).unwrap()
}

fn show(o: &opg_sim::nav::NavOutcome) {
    eprintln!(
        "route {:?}: reached {} ({:?}), final {:.3} m, driven {:.2} / graph {:.2} m, {:.1} s",
        o.route,
        o.reached,
        o.stop,
        o.final_error_m,
        o.driven_length_m,
        o.graph_path_length_m,
        o.time_s
    );
    for t in &o.transitions {
        eprintln!("   {:?}", t);
    }
}

#[test]
fn a_short_route_reaches_its_goal_within_the_node_radius() {
    // Living room → kitchen through the doorway: four transitions.
    let o = drive(11, 13, RelayMode::PassThrough, 0);
    show(&o);
    assert!(o.reached, "{:?}", o.stop);
    let last = o.transitions.last().unwrap();
    assert_eq!(last.node, NavNodeId(13));
    assert!(last.success(), "{last:?}");
    assert!(o.final_error_m < 0.3, "{}", o.final_error_m);
    // Every planned node was servoed to, in order, none abandoned.
    let nodes: Vec<NavNodeId> = o.transitions.iter().map(|t| t.node).collect();
    assert_eq!(nodes, o.route[1..].to_vec());
    assert!(
        o.transitions
            .iter()
            .all(|t| t.end == TransitionEnd::Reached)
    );
    // The robot drove about the graph's length, not a detour (nor a teleport).
    let ratio = o.path_length_ratio().unwrap();
    assert!((0.8..1.5).contains(&ratio), "{ratio}");
    assert_eq!(o.path.len(), o.steps + 1);
}

#[test]
fn wall_scans_keep_the_pose_estimate_on_the_map_while_driving() {
    let o = drive_scanning(
        11,
        13,
        RelayMode::PassThrough,
        0,
        opg_sim::nav::NAV_SCAN_RAYS,
    );
    show(&o);
    assert!(o.reached, "{:?}", o.stop);
    // In a furnished apartment the walls are in sight all the way: most steps' scans fit the
    // map near the estimate and correct it.
    assert!(
        o.structure_fixes as usize > o.steps / 2,
        "{} of {} steps",
        o.structure_fixes,
        o.steps
    );
    // Without scans there is nothing to track on, and the route is still driven.
    let blind = drive_scanning(11, 13, RelayMode::PassThrough, 0, 0);
    assert_eq!(blind.structure_fixes, 0);
    assert!(blind.reached, "{:?}", blind.stop);
}

#[test]
fn stopping_at_every_node_takes_longer_than_passing_through() {
    let pass = drive(11, 13, RelayMode::PassThrough, 1);
    let stop = drive(11, 13, RelayMode::StopAtEveryNode, 1);
    show(&pass);
    show(&stop);
    assert!(pass.reached && stop.reached);
    // Stopping costs at least the settle steps at each of the three relays.
    assert!(
        stop.time_s > pass.time_s + 0.5,
        "{} vs {}",
        stop.time_s,
        pass.time_s
    );
    // Converging on each relay ends closer to it than passing it does.
    let mean_relay = |o: &opg_sim::nav::NavOutcome| {
        let v: Vec<f64> = o.transitions[..o.transitions.len() - 1]
            .iter()
            .filter_map(|t| t.end_error_m)
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    assert!(mean_relay(&stop) < mean_relay(&pass));
}

#[test]
fn walls_localise_a_view_whose_objects_cannot() {
    let (world, nav, cfg) = fixture_world();
    // At node 11 (living room) with the camera covered: no detection, only the wall scan.
    let p = nav.true_position(NavNodeId(11)).unwrap();
    let pose = Pose2::new(p[0], p[1], 0.7);
    let scan = world
        .scan(pose, &mut rand::SeedableRng::seed_from_u64(3))
        .unwrap();
    let blank = opg_core::observation::Observation {
        fov_rad: std::f64::consts::TAU,
        keypoints: vec![],
    };
    let first_event = |structure_localisation: bool| {
        let mut ncfg = cfg.clone();
        ncfg.navigator.structure_localisation = structure_localisation;
        let mut navigator = nav.navigator(&ncfg).unwrap();
        navigator.set_goal(Goal::Node(NavNodeId(13))).unwrap();
        let out = navigator.step_with_scan(&blank, Some(&scan), Some([0.0; 3]), 0.1);
        out.events.into_iter().next()
    };
    match first_event(true) {
        Some(opg_servo::NavEvent::Localised { fix }) => {
            let q = nav.true_position(fix.node).unwrap();
            let d = (q[0] - p[0]).hypot(q[1] - p[1]);
            assert!(d < 1.0, "localised at node {} {d:.2} m away", fix.node.0);
            assert!(fix.offset_xy_m.is_some(), "{fix:?}");
        }
        other => panic!("the walls did not localise: {other:?}"),
    }
    // By objects alone (the paper's localisation) a blank view places nothing.
    assert!(
        !matches!(
            first_event(false),
            Some(opg_servo::NavEvent::Localised { .. })
        ),
        "a blank view was localised without the walls"
    );
}

#[test]
fn a_robot_started_anywhere_is_localised_by_the_navigator_and_reaches_the_goal() {
    let (world, nav, cfg) = fixture_world();
    // Half a metre off node 11 (living room), facing anywhere; the goal is node 13 (kitchen).
    let p = nav.true_position(NavNodeId(11)).unwrap();
    let xy = world.free_near([p[0] + 0.3, p[1] - 0.4]);
    let start = Pose2::new(xy[0], xy[1], 2.0);
    let o = drive_to_goal(&world, &nav, Goal::Node(NavNodeId(13)), start, &cfg, 5).unwrap();
    show(&o);
    assert_eq!(o.stop, NavStop::Arrived, "{:?}", o.stop);
    // The route was planned from the node the first observation was localised at: one near
    // the start, servoed to first.
    let first = *o.route.first().unwrap();
    let d = nav
        .true_position(first)
        .map(|q| (q[0] - xy[0]).hypot(q[1] - xy[1]))
        .unwrap();
    assert!(d < 1.0, "localised at node {first}, {d} m from the start");
    assert_eq!(o.transitions.first().map(|t| t.node), Some(first));
    assert_eq!(*o.route.last().unwrap(), NavNodeId(13));
    assert!(o.final_error_m < 0.3, "{}", o.final_error_m);
    // The same seed drives the same way.
    let again = drive_to_goal(&world, &nav, Goal::Node(NavNodeId(13)), start, &cfg, 5).unwrap();
    assert_eq!(o, again);
}

#[test]
fn bad_routes_are_errors() {
    let f = fixture();
    let sensors = opg_sim::record::RecordConfig::default().sensors;
    let world = NavWorld::new(&f.run.scene, &sensors, RECORDING_SEED).unwrap();
    let cfg = NavConfig::default();
    let nav = NavGraph::new(&f.graph, None, &cfg.navigator.executor.servo).unwrap();
    let e = drive_route(&world, &nav, &[], &cfg, 0).unwrap_err();
    assert!(e.to_string().contains("no nodes"), "{e}");
    let e = drive_route(&world, &nav, &[NavNodeId(0), NavNodeId(100_000)], &cfg, 0).unwrap_err();
    assert!(e.to_string().contains("100000"), "{e}");
    // A goal whose snapshot the law cannot use is refused up front.
    if let Some(bad) = f
        .graph
        .path
        .nodes
        .iter()
        .find(|n| nav.snapshot(n.id).is_none())
    {
        let e = drive_route(&world, &nav, &[NavNodeId(11), bad.id], &cfg, 0).unwrap_err();
        assert!(e.to_string().contains("usable snapshot keypoints"), "{e}");
    }
}

#[test]
fn e5_on_the_fixture() {
    let f = fixture();
    let cfg = E5Config {
        min_transitions: 12,
        ..E5Config::default()
    };
    let r = evaluate_e5(
        std::slice::from_ref(&f.run),
        std::slice::from_ref(&f.graph),
        &cfg,
        0,
    )
    .unwrap();
    eprintln!("{}", opg_eval::e5_nav::e5_text(&r));
    let ra = &r.range_aided;
    let bo = &r.bearing_only;
    let s = &ra.per_scene["fixture:apartment"];
    assert!(s.aligned);
    assert!(ra.transitions >= 12);
    assert_eq!(s.pass_through.routes, s.stop_at_every_node.routes);
    assert!((0.0..=1.0).contains(&ra.nsr) && (0.0..=1.0).contains(&ra.stop_at_every_node.nsr));
    // The committed recording is sparse (every 30th frame), its map and snapshots thin; with
    // range-aided dead reckoning through the doors every transition succeeds here (measured
    // 1.00 over 13; 0.53 over 15 before it). Reached routes are driven about as long as the
    // graph says.
    assert!(ra.nsr >= 0.85, "{}", ra.nsr);
    assert!((0.9..1.4).contains(&ra.plr), "{}", ra.plr);
    // The paper's bearing-only law drives the same routes (same route count and plan) and
    // does worse on them: it has no range to fix a node's position.
    let b = &bo.per_scene["fixture:apartment"];
    assert_eq!(b.pass_through.routes, s.pass_through.routes);
    assert!(
        bo.nsr < ra.nsr,
        "bearing-only {} vs range-aided {}",
        bo.nsr,
        ra.nsr
    );
    let json = serde_json::to_value(&r).unwrap();
    for key in ["nsr", "plr", "transitions"] {
        assert!(json[key].is_number(), "{key}");
        assert!(json["stop_at_every_node"][key].is_number(), "{key}");
    }
    // A bearing-only figure without data is null with its reason, never 0 (issue 18, item 4):
    // measured here, stopping at every node, no route reaches its goal, so there is no PLR.
    let bscene = &json["bearing_only"]["per_scene"]["fixture:apartment"];
    for key in ["nsr", "plr"] {
        let v = &bscene["stop_at_every_node"][key];
        let why = &bscene["null_reasons"][format!("stop_at_every_node.{key}")];
        assert!(v.is_number() != why.is_string(), "{key}: {v} / {why}");
    }
    assert_eq!(json["covers"]["nsr"]["scenes"], 1);
    assert_eq!(json["bearing_only"]["covers"]["nsr"]["of"], 1);
    // Same seed, same figures.
    let again = evaluate_e5(
        std::slice::from_ref(&f.run),
        std::slice::from_ref(&f.graph),
        &cfg,
        0,
    )
    .unwrap();
    // Same seed, same figures (compared as JSON: a null figure is NaN, unequal to itself).
    assert_eq!(
        serde_json::to_string(&r).unwrap(),
        serde_json::to_string(&again).unwrap()
    );
}

#[test]
fn e4_on_the_fixture_runs_both_laws_on_the_same_pairs_and_plots() {
    let f = fixture();
    let cfg = E4Config {
        goals_per_scene: 2,
        min_usable_keypoints: 12,
        timeout_s: 25.0,
        ..E4Config::default()
    };
    // A second scene whose nodes have no snapshot: no usable goal, so no run.
    let mut bare = f.graph.clone();
    for n in &mut bare.path.nodes {
        n.snapshot.clear();
    }
    let mut bare_run = f.run.clone();
    bare_run.name = "fixture:no-snapshots".into();
    let r = evaluate_e4(
        &[f.run.clone(), bare_run],
        &[f.graph.clone(), bare],
        &cfg,
        0,
    )
    .unwrap();
    eprintln!("{}", e4_servo::e4_text(&r));
    assert_eq!(r.episodes, 2);
    assert_eq!(r.goals_per_scene["fixture:apartment"], 2);
    assert_eq!(r.goals_per_scene["fixture:no-snapshots"], 0);
    assert!(
        r.scenes_without_goals["fixture:no-snapshots"].contains("usable keypoints"),
        "{:?}",
        r.scenes_without_goals
    );
    assert!(!r.scenes_without_goals.contains_key("fixture:apartment"));
    assert_eq!((r.covers.scenes, r.covers.of), (1, 2));
    let mut differ = 0;
    for fov in FOVS_DEG {
        for size in SNAPSHOT_SIZES {
            let (fk, sk) = (fov.to_string(), e4_servo::size_key(size));
            for law in [&r.range_aided, &r.bearing_only] {
                let c = &law.cells[&fk][&sk];
                // Every pair runs in every cell under both laws.
                assert_eq!(c.runs, 2);
                let m = c.median_error_m.expect("a cell with runs has a median");
                assert!(m.is_finite() && m >= 0.0);
                assert_eq!(law.median_error_m[&fk][&sk], c.median_error_m);
                assert!(c.within_0_3_m.is_some() && c.converged.is_some());
            }
            if r.range_aided.cells[&fk][&sk] != r.bearing_only.cells[&fk][&sk] {
                differ += 1;
            }
        }
    }
    // The laws differ (range aid decides arrival), so the two sets of figures are not one.
    assert!(differ > 0, "both laws gave the same figures in every cell");
    assert!(r.range_aided.null_reasons.is_empty() && r.bearing_only.null_reasons.is_empty());
    // report.json: the range-aided figures at the top level, the paper's law beside them.
    let json = serde_json::to_value(&r).unwrap();
    assert_eq!(
        json["median_error_m"],
        serde_json::to_value(&r.range_aided.median_error_m).unwrap()
    );
    assert_eq!(
        json["bearing_only"]["median_error_m"],
        serde_json::to_value(&r.bearing_only.median_error_m).unwrap()
    );
    assert_eq!(json["cells"]["360"]["all"]["runs"], 2);
    assert_eq!(json["bearing_only"]["cells"]["360"]["all"]["runs"], 2);
    assert!(json.get("range_aided").is_none(), "flattened");
    assert_eq!(json["covers"]["scenes"], 1);
    let text = e4_servo::e4_text(&r);
    assert!(text.contains("range-aided (ours)") && text.contains("bearing-only (paper's law)"));
    assert!(text.contains("fixture:no-snapshots: no goal"), "{text}");
    assert!(!text.contains("NaN"), "{text}");
    // Starts are 0.5–1.5 m out.
    let start = r.median_start_m.expect("pairs have starts");
    assert!((0.5..=1.5).contains(&start), "{start}");
    let svg = e4_servo::plot_svg(&r);
    assert!(svg.contains("bearing-only (paper") && svg.contains("range-aided (ours)"));
    let dir = tempfile::tempdir().unwrap();
    e4_servo::write_plot(&r, dir.path()).unwrap();
    let png = std::fs::read(dir.path().join(PLOT_FILE)).unwrap();
    assert!(png.starts_with(b"\x89PNG"));
}

#[test]
fn e6_graph_ablations_remove_the_part_and_the_query_runs_without_it() {
    // Issue 18, item 3: E6's graph ablations take the part out of the scene graph (not only a
    // query switch); the objects keep their ids, so answers still name goal nodes.
    use opg_core::query::{
        EnglishParser, LevelStatus, QueryIndex, QueryOptions, VocabularyEncoder,
    };
    use opg_eval::e2_objnav::{GraphAblation, ablated_scene};
    let full = &fixture().graph.scene;
    assert!(!full.rooms.is_empty() && !full.relations.is_empty());
    assert!(full.objects.iter().any(|o| !o.supporters.is_empty()));
    let rooms = ablated_scene(full, GraphAblation::Rooms);
    assert!(rooms.rooms.is_empty() && rooms.doorways.is_empty());
    assert!(rooms.objects.iter().all(|o| o.room.is_none()));
    assert!(rooms.room_of_cell.iter().all(Option::is_none));
    let sup = ablated_scene(full, GraphAblation::Supporters);
    assert!(sup.objects.iter().all(|o| o.supporters.is_empty()));
    assert_eq!(sup.relations, full.relations);
    let rel = ablated_scene(full, GraphAblation::Relations);
    assert!(rel.relations.is_empty());
    for g in [&rooms, &sup, &rel] {
        assert_eq!(g.objects.len(), full.objects.len());
        assert!(
            g.objects
                .iter()
                .zip(&full.objects)
                .all(|(a, b)| a.id == b.id)
        );
    }
    // A query naming a room uses the room level on the full graph and cannot on the graph
    // without rooms (object-level search, said in a note).
    let encoder = VocabularyEncoder::new(opg_core::query::bundled::minilm().clone());
    let parser = EnglishParser::with_room_words(full.rooms.iter().map(|r| &r.label));
    let room = &full
        .rooms
        .iter()
        .find(|r| !r.label.is_empty())
        .unwrap()
        .label;
    let text = format!("the chair in the {room}");
    let opts = QueryOptions::default();
    let a = QueryIndex::new(full, &encoder)
        .unwrap()
        .query_text(&parser, &text, &opts)
        .unwrap();
    assert_eq!(a.levels.room, LevelStatus::Used, "{text}");
    let b = QueryIndex::new(&rooms, &encoder)
        .unwrap()
        .query_text(&parser, &text, &opts)
        .unwrap();
    assert_ne!(b.levels.room, LevelStatus::Used, "{text}");
    assert!(
        b.best().is_some(),
        "object-level search still answers {text}"
    );
}
