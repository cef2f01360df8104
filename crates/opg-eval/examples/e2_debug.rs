//! E2 diagnosis aid: runs E2's episodes of one scene (the same targets, starts and seeds as
//! `opg eval --only E2`), then drives each episode that did not arrive at its goal node again
//! and prints what its route did: the start localisation (node and its true distance), each
//! transition's node, kind, end and true end error, the re-localisations and how the drive
//! stopped.
//!
//! ```text
//! cargo run --release -p opg-eval --example e2_debug -- SET CONDITION SCENE [EPISODES]
//! ```
//! Then a summary: the failed drives' first bad transition by kind and end.

use anyhow::{Result, bail};
use opg_core::route::Goal;
use opg_eval::e2_objnav::{E2Config, EpisodeEnd, Variant, run_object_nav};
use opg_sim::frames::FrameAlignment;
use opg_sim::nav::{
    NavGraph, NavWorld, SCAN_STREAM, SENSE_STREAM, TransitionEnd, drive_to_goal, mix_seed,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 3 {
        bail!("usage: SET CONDITION SCENE [EPISODES]");
    }
    let max: usize = args.get(3).map_or(Ok(usize::MAX), |a| a.parse())?;
    let seed = 0u64;
    let sensors = opg_sim::sensors::SensorConfig::for_condition(&args[1])
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let set = opg_eval::scene_set(&args[0])?;
    let Some((name, scene)) = set.iter().find(|(n, _)| *n == args[2]) else {
        bail!("no scene {}", args[2]);
    };
    let run = opg_eval::run_scene_with(name, scene, seed, &sensors)?;
    let graph = opg_eval::graphs::graph_of_run(&run, seed)?;
    let cfg = E2Config::default();
    let runs = run_object_nav(
        std::slice::from_ref(&run),
        std::slice::from_ref(&graph),
        &cfg,
        seed,
        &[Variant::Full],
    )?;
    let episodes = &runs.episodes[&Variant::Full][name.as_str()];
    // As E2's setup: the recording's instance features, drawn with the report seed.
    let world = NavWorld::new(&run.scene, &run.sensors, seed)?;
    let alignment = FrameAlignment::new(&run.frames);
    let nav = NavGraph::new(
        &graph,
        alignment.as_ref(),
        &cfg.nav.navigator.executor.servo,
    )?;
    let mut first_bad: BTreeMap<String, usize> = BTreeMap::new();
    for (i, e) in episodes.iter().enumerate().take(max) {
        let Some(goal) = e.goal_node.filter(|_| e.end == EpisodeEnd::NotArrived) else {
            continue;
        };
        let start =
            opg_core::geometry::Pose2::new(e.start_xy_m[0], e.start_xy_m[1], e.start_yaw_rad);
        let o = drive_to_goal(&world, &nav, Goal::Node(goal), start, &cfg.nav, e.seed)?;
        let dist = |n: opg_core::NavNodeId| {
            nav.true_position(n)
                .map_or(f64::NAN, |p| (p[0] - start.x_m).hypot(p[1] - start.y_m))
        };
        println!(
            "episode {i}: target {} goal node {} start ({:.2}, {:.2}) shortest {:.1} m; start node {:?} ({:.2} m from the start); stop {:?}; relocs {}; driven {:.1} m in {:.0} s",
            e.target,
            goal.0,
            e.start_xy_m[0],
            e.start_xy_m[1],
            e.shortest_m,
            o.route.first().map(|n| n.0),
            o.route.first().map_or(f64::NAN, |&n| dist(n)),
            o.stop,
            o.relocalisations,
            o.driven_length_m,
            o.time_s
        );
        // The first step's view and scan, as `drive_navigator` senses them.
        let mut sense_rng = ChaCha8Rng::seed_from_u64(mix_seed(e.seed, SENSE_STREAM));
        let mut scan_rng = ChaCha8Rng::seed_from_u64(mix_seed(e.seed, SCAN_STREAM));
        let obs = world.sense(start, &mut sense_rng);
        let scan = world.scan(start, &mut scan_rng);
        let loc = nav.prepared().localizer();
        let show = |what: &str, m: Option<&opg_retrieve::NodeMatch>| match m {
            Some(m) => println!(
                "   {what}: node {} ({:.2} m from the start) score {:.3} placed {} inliers {}",
                m.node.0,
                dist(m.node),
                m.score,
                m.offset_xy_m.is_some(),
                m.inliers
            ),
            None => println!("   {what}: none"),
        };
        println!("   view: {} keypoints", obs.keypoints.len());
        show(
            "objects",
            loc.localize(&obs, 3).ok().as_ref().and_then(|v| v.first()),
        );
        show(
            "objects+walls",
            loc.localize_with_structure(&obs, scan.as_ref(), 3)
                .ok()
                .as_ref()
                .and_then(|v| v.first()),
        );
        let mut flagged = false;
        for t in &o.transitions {
            let ok = t.success();
            println!(
                "   {:4} node {:4} {:?} {:?} err {}",
                if ok { "ok" } else { "BAD" },
                t.node.0,
                t.kind,
                t.end,
                t.end_error_m.map_or("-".to_string(), |v| format!("{v:.2}"))
            );
            if !ok && !flagged && t.end_error_m.is_some() {
                flagged = true;
                let how = match t.end {
                    TransitionEnd::Reached => "reached far",
                    TransitionEnd::Abandoned => "abandoned",
                    TransitionEnd::NotReached => "not reached",
                };
                *first_bad.entry(format!("{:?} {how}", t.kind)).or_default() += 1;
            }
        }
    }
    println!("summary {name}: first bad transition of the failed drives: {first_bad:?}");
    Ok(())
}
