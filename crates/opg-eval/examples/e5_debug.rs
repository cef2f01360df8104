//! E5 diagnosis aid: drives the E5 routes of chosen scenes (the same routes and seeds as
//! `opg eval --only E5`) with an instrumented copy of the simulator's loop and prints, per
//! transition, how it ended, the true end error, the executor's pose-estimate error, the
//! target's range fix (matches, residual, fixed vs true distance) and the share of wrong
//! correspondences among the matches (the simulator knows each observed object; a match is
//! wrong when the snapshot keypoint's place is > 0.5 m from the observed object).
//!
//! ```text
//! cargo run --release -p opg-eval --example e5_debug -- SET CONDITION SCENE [ra|bo] [pass|stop] [ROUTES]
//! ```
//! Then a summary of the far / lost / cut transitions. `E5_DEBUG_NO_TRACKING=1` turns the
//! navigator's structure tracking off (the drive without wall scans' corrections).

use anyhow::{Result, bail};
use opg_core::NavNodeId;
use opg_core::geometry::{Pose2, odometry_increment};
use opg_eval::e5_nav::{E5Config, episode_seed, routes_of};
use opg_servo::{NavEvent, RelayMode, ServoMode, match_keypoints, range_fix};
use opg_sim::frames::FrameAlignment;
use opg_sim::nav::{
    NODE_SUCCESS_RADIUS_M, NavGraph, NavWorld, ODOMETRY_STREAM, SCAN_STREAM, SENSE_STREAM,
    mix_seed, route_start,
};
use opg_sim::robot::SimRobot;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A match is a wrong correspondence when the snapshot keypoint's place (node + its range
/// along its bearing, world frame) is farther than this (m) from the observed object (the
/// module docs' rule; a diagnostic threshold, not tuned).
const WRONG_MATCH_M: f64 = 0.5;

/// Steps at most per route: a guard above the executor's default route timeout (600 s, 6 000
/// steps at 10 Hz), which ends a drive first.
const MAX_STEPS: usize = 20_000;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 3 {
        bail!("usage: SET CONDITION SCENE [ra|bo] [pass|stop] [ROUTES]");
    }
    let law = if args.get(3).is_some_and(|a| a == "bo") {
        ServoMode::BearingOnly
    } else {
        ServoMode::RangeAided
    };
    let mode = if args.get(4).is_some_and(|a| a == "stop") {
        RelayMode::StopAtEveryNode
    } else {
        RelayMode::PassThrough
    };
    let max_routes: usize = args.get(5).map_or(Ok(usize::MAX), |a| a.parse())?;
    let seed = 0u64;
    let sensors = opg_sim::sensors::SensorConfig::for_condition(&args[1])
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let set = opg_eval::scene_set(&args[0])?;
    let Some(s) = set.iter().position(|(n, _)| *n == args[2]) else {
        bail!("no scene {}", args[2]);
    };
    let (name, scene) = &set[s];
    let run = opg_eval::run_scene_with(name, scene, seed, &sensors)?;
    let graph = opg_eval::graphs::graph_of_run(&run, seed)?;
    let cfg = E5Config::default();
    let alignment = FrameAlignment::new(&run.frames);
    let world = NavWorld::new(&run.scene, &run.sensors, seed)?;
    let nav = NavGraph::new(
        &graph,
        alignment.as_ref(),
        &cfg.nav.navigator.executor.servo,
    )?;
    let routes = routes_of(&nav, &cfg, seed, s as u64);
    let to_world = |p: [f64; 2]| match &alignment {
        Some(a) => {
            let w = a.to_world(&Pose2::new(p[0], p[1], 0.0));
            [w.x_m, w.y_m]
        }
        None => p,
    };
    let to_map = |p: Pose2| match &alignment {
        Some(a) => a.to_odom(&p),
        None => p,
    };
    let object_xy = |id: u32| {
        run.scene
            .objects
            .iter()
            .find(|o| o.id == id)
            .map(|o| [o.center[0], o.center[1]])
    };
    let (mut far, mut lost, mut cut, mut ok) = (0, 0, 0, 0);
    let mut far_pose_err = Vec::new();
    let mut far_wrong = Vec::new();
    for (k, route) in routes.iter().enumerate().take(max_routes) {
        let mut ncfg = cfg.nav.clone();
        ncfg.navigator.set_servo_mode(law);
        ncfg.navigator.executor.relay_mode = mode;
        if std::env::var_os("E5_DEBUG_NO_TRACKING").is_some() {
            ncfg.navigator.structure_tracking = None;
        }
        // As `opg_sim::nav::drive_route` starts and seeds E5's drives.
        let episode_seed = episode_seed(seed, s, k);
        let mut navigator = nav.navigator(&ncfg)?;
        navigator.follow_route(route)?;
        let mut robot = SimRobot::new(
            route_start(&world, &nav, route, episode_seed),
            ncfg.robot.clone(),
            mix_seed(episode_seed, ODOMETRY_STREAM),
        )?;
        let mut sense_rng = ChaCha8Rng::seed_from_u64(mix_seed(episode_seed, SENSE_STREAM));
        let mut scan_rng = ChaCha8Rng::seed_from_u64(mix_seed(episode_seed, SCAN_STREAM));
        let dt = robot.dt_s();
        let mut motion = [0.0; 3];
        let mut t0 = 0.0;
        let mut blocked = 0usize;
        println!(
            "route {k}: {:?} graph {:.2} m",
            route.iter().map(|n| n.0).collect::<Vec<_>>(),
            nav.path_length_m(route)
        );
        let mut done = false;
        let mut steps = 0;
        while !done && steps < MAX_STEPS {
            steps += 1;
            let pose = robot.truth();
            let obs = world.sense(pose, &mut sense_rng);
            // Before the step: what the target's fix says.
            let target: Option<NavNodeId> =
                navigator.targets().get(navigator.target_index()).copied();
            let scan = world.scan(pose, &mut scan_rng);
            let out = navigator.step_with_scan(&obs, scan.as_ref(), Some(motion), dt);
            let now = navigator.elapsed_s();
            for ev in &out.events {
                let (node, how) = match ev {
                    NavEvent::PassedRelay { node } => (*node, "pass"),
                    NavEvent::Arrived { node } => (*node, "arrive"),
                    NavEvent::Lost { node, .. } => (*node, "lost"),
                    NavEvent::TimedOut { node, reason, .. } => {
                        println!("   timeout {reason:?}");
                        (*node, "timeout")
                    }
                    NavEvent::Relocalised { fix, .. } => {
                        println!(
                            "   reloc -> node {} (true err {:.2} m)",
                            fix.node.0,
                            nav.true_position(fix.node)
                                .map_or(f64::NAN, |p| (p[0] - pose.x_m).hypot(p[1] - pose.y_m))
                        );
                        continue;
                    }
                    NavEvent::GaveUp { reason } => {
                        println!("   gave up {reason:?}");
                        done = true;
                        continue;
                    }
                    _ => continue,
                };
                let tp = nav.true_position(node).unwrap_or([f64::NAN; 2]);
                let err = (tp[0] - pose.x_m).hypot(tp[1] - pose.y_m);
                let mp = nav.map_position(node).unwrap_or([f64::NAN; 2]);
                let true_map = to_map(pose);
                let true_d_map = (mp[0] - true_map.x_m).hypot(mp[1] - true_map.y_m);
                // The executor's pose estimate (after the step; ≈ before for one step).
                let est = navigator.executor().and_then(|e| e.pose_estimate());
                let (pose_err, est_d, since) =
                    est.map_or((f64::NAN, f64::NAN, f64::NAN), |(p, _, s)| {
                        (
                            (p[0] - true_map.x_m).hypot(p[1] - true_map.y_m),
                            (p[0] - mp[0]).hypot(p[1] - mp[1]),
                            s,
                        )
                    });
                let snap = nav.snapshot(node);
                let (nm, wrong, fixd, res) = match snap {
                    Some(sn) => {
                        let servo = &ncfg.navigator.executor.servo;
                        let ms = match_keypoints(&obs.keypoints, sn, &servo.matching);
                        let mut wrong = 0;
                        for m in &ms {
                            let o = &obs.keypoints[m.observation_index];
                            let g = &sn.keypoints()[m.snapshot_index];
                            let (Some(id), Some(r)) = (o.object, g.range_m) else {
                                continue;
                            };
                            let gm = [
                                mp[0] + r * g.bearing_rad.cos(),
                                mp[1] + r * g.bearing_rad.sin(),
                            ];
                            let gw = to_world(gm);
                            if let Some(ow) = object_xy(id.0)
                                && (gw[0] - ow[0]).hypot(gw[1] - ow[1]) > WRONG_MATCH_M
                            {
                                wrong += 1;
                            }
                        }
                        let aid = ncfg.navigator.executor.range_aid.unwrap_or_default();
                        let f = range_fix(&obs, sn, &servo.matching, &aid);
                        (
                            ms.len(),
                            wrong,
                            f.map_or(f64::NAN, |f| f.distance_m),
                            f.map_or(f64::NAN, |f| f.residual_m),
                        )
                    }
                    None => (0, 0, f64::NAN, f64::NAN),
                };
                let class = match how {
                    "pass" | "arrive" if err <= NODE_SUCCESS_RADIUS_M => {
                        ok += 1;
                        "ok"
                    }
                    "pass" | "arrive" => {
                        far += 1;
                        far_pose_err.push(pose_err);
                        far_wrong.push(if nm > 0 {
                            wrong as f64 / nm as f64
                        } else {
                            0.0
                        });
                        "FAR"
                    }
                    "lost" => {
                        lost += 1;
                        "LOST"
                    }
                    _ => {
                        cut += 1;
                        "CUT"
                    }
                };
                println!(
                    "  {class:4} {how:7} node {:3} tgt {:?} t {:5.1}s err {err:.2} | est: pose_err {pose_err:.2} d_est {est_d:.2} d_true_map {true_d_map:.2} since_fix {since:.2} | fix: d {fixd:.2} res {res:.2} matches {nm} wrong {wrong} | blocked {blocked}",
                    node.0,
                    target.map(|n| n.0),
                    now - t0
                );
                t0 = now;
                if how == "arrive" {
                    done = true;
                }
            }
            if navigator.is_done() {
                done = true;
            }
            if done {
                break;
            }
            let before = robot.odometry();
            if robot.step(&out.twist, Some(world.grid())).blocked {
                blocked += 1;
            }
            motion = odometry_increment(before, robot.odometry());
        }
        println!(
            "  end: driven {:.2} m, reached {}, t {:.1}, structure fixes {}",
            robot.driven_length_m(),
            navigator.state() == opg_servo::NavState::Arrived,
            navigator.elapsed_s(),
            navigator.structure_fixes()
        );
    }
    far_pose_err.sort_by(f64::total_cmp);
    println!(
        "summary {name}: ok {ok} far {far} lost {lost} cut(timeouts) {cut}; far pose_err median {:.2}; far with wrong>0: {}",
        far_pose_err
            .get(far_pose_err.len() / 2)
            .copied()
            .unwrap_or(f64::NAN),
        far_wrong.iter().filter(|&&w| w > 0.0).count()
    );
    Ok(())
}
