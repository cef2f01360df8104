//! Graph diagnosis aid: the navigation nodes whose true position the robot cannot reach
//! because it lies inside true furniture (or a wall's clearance). Such a node is one the map
//! called free: its furniture was mapped partially or not at all (a depth camera sees a bed's
//! near side, a fridge's front), and every E5 or E2 drive to it ends cut short.
//!
//! ```text
//! cargo run --release -p opg-eval --example nodes_in_furniture -- SET CONDITION
//! cargo run --release -p opg-eval --example nodes_in_furniture -- fixture
//! ```
//! `SET` is `standard`, `realistic` or `all`; `fixture` reads the committed recording
//! (`fixtures/apartment.mcap`, the nav_eval tests' graph). Per scene it prints each node whose
//! true position lies outside the simulator's collision-free space (robot radius 0.2 m): its
//! kind, how far it lies from free space, the nearest true object and wall, and the mapped
//! objects around it (box relative to the node, heights). Then a count of the nodes more than
//! [`INSIDE_M`] inside, per scene and in all. Seed 0, as `opg eval`.

use anyhow::{Result, anyhow, bail};
use opg_core::NavNodeId;
use opg_core::geometry::{point_in_polygon, point_segment_distance};
use opg_eval::SceneRun;
use opg_eval::e5_nav::E5Config;
use opg_sim::frames::FrameAlignment;
use opg_sim::nav::{NavGraph, NavWorld};
use std::path::Path;

/// A node counts as inside when it lies farther than this from collision-free space (m): the
/// grid's 5 cm cells put nodes beside furniture a cell or so inside its clearance margin, and
/// those the simulator starts from beside them.
const INSIDE_M: f64 = 0.1;

/// Mapped objects whose box comes within this of the node (m, xy) are listed.
const LIST_M: f64 = 0.4;

fn fixture_run() -> Result<SceneRun> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/apartment.mcap");
    let opg_sim::truth::SimRecording {
        recording: rec,
        truth,
    } = opg_sim::truth::read_sim_recording(&path)?;
    let mapper_config = opg_core::mapping::MapperConfig::default();
    let map = opg_core::mapping::map_frames(rec.frames.iter(), &mapper_config, None)?;
    Ok(SceneRun {
        name: "fixture:apartment".into(),
        scene: opg_sim::fixtures::apartment()?,
        frames: rec.frames,
        truth,
        mapper_config,
        map,
        // The fixture recording is in the standard condition.
        sensors: opg_sim::sensors::SensorConfig::default(),
    })
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let runs: Vec<SceneRun> = match args.as_slice() {
        [f] if f == "fixture" => vec![fixture_run()?],
        [set, condition] => {
            let sensors = opg_sim::sensors::SensorConfig::for_condition(condition)
                .map_err(|e| anyhow!("{e}"))?;
            opg_eval::scene_set(set)?
                .iter()
                .map(|(name, scene)| opg_eval::run_scene_with(name, scene, 0, &sensors))
                .collect::<Result<_, _>>()?
        }
        _ => bail!("usage: SET CONDITION | fixture"),
    };
    let mut total = (0, 0);
    for run in &runs {
        let graph = opg_eval::graphs::graph_of_run(run, 0)?;
        let cfg = E5Config::default();
        let alignment = FrameAlignment::new(&run.frames);
        let world = NavWorld::new(&run.scene, &run.sensors, 0)?;
        let nav = NavGraph::new(
            &graph,
            alignment.as_ref(),
            &cfg.nav.navigator.executor.servo,
        )?;
        let mut inside = 0;
        for (i, node) in graph.path.nodes.iter().enumerate() {
            let id = NavNodeId(i as u32);
            let (Some(p), Some(m)) = (nav.true_position(id), nav.map_position(id)) else {
                continue;
            };
            if world.is_free(p) {
                continue;
            }
            let q = world.free_near(p);
            let depth = (p[0] - q[0]).hypot(p[1] - q[1]);
            if depth <= INSIDE_M {
                continue;
            }
            inside += 1;
            let nearest_object = run
                .scene
                .objects
                .iter()
                .map(|o| {
                    let fp = o.footprint();
                    let d = if point_in_polygon(p, &fp) {
                        0.0
                    } else {
                        (0..4)
                            .map(|k| point_segment_distance(p, fp[k], fp[(k + 1) % 4]))
                            .fold(f64::INFINITY, f64::min)
                    };
                    (d, o.category.as_str())
                })
                .min_by(|a, b| a.0.total_cmp(&b.0));
            let wall = run
                .scene
                .walls
                .iter()
                .map(|w| point_segment_distance(p, w.start, w.end) - w.thickness_m / 2.0)
                .fold(f64::INFINITY, f64::min);
            let (od, oc) = nearest_object.unwrap_or((f64::NAN, "-"));
            println!(
                "{} node {i} ({:?}): {depth:.2} m from free space; nearest true object {oc} at {od:.2} m, wall at {wall:.2} m",
                run.name, node.kind
            );
            for o in &graph.scene.objects {
                let near = m[0] > o.bbox_min[0] - LIST_M
                    && m[0] < o.bbox_max[0] + LIST_M
                    && m[1] > o.bbox_min[1] - LIST_M
                    && m[1] < o.bbox_max[1] + LIST_M;
                if near {
                    println!(
                        "    mapped {:?}: x {:+.2}..{:+.2}, y {:+.2}..{:+.2} m from the node, z {:.2}..{:.2} m",
                        o.label,
                        o.bbox_min[0] - m[0],
                        o.bbox_max[0] - m[0],
                        o.bbox_min[1] - m[1],
                        o.bbox_max[1] - m[1],
                        o.bbox_min[2],
                        o.bbox_max[2]
                    );
                }
            }
        }
        let n = graph.path.nodes.len();
        println!(
            "{}: {n} nodes, {inside} more than {INSIDE_M} m inside",
            run.name
        );
        total.0 += n;
        total.1 += inside;
    }
    println!(
        "all: {} nodes, {} more than {INSIDE_M} m inside",
        total.0, total.1
    );
    Ok(())
}
