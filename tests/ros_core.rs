//! The ROS node's logic without DDS (issue 17, item 2): the watchdog's deadline measured on the
//! stamps of the commands it publishes, stops on cancel and on a goal that matches nothing,
//! limits, and bad messages dropped and counted — never a panic.

mod common;

use opg::core::graph::ObjectPathGraph;
use opg::core::observation::Observation;
use opg_ros::msg::{self, Header, Odometry, PanoramicDetections};
use opg_ros::{NodeCore, NodeParams, Output};
use std::sync::Arc;

const S: i64 = 1_000_000_000;

fn graph() -> Arc<ObjectPathGraph> {
    let (g, _) = ObjectPathGraph::load_with_limit(
        &common::repo("fixtures/example.opg"),
        opg::core::container::DEFAULT_MAX_FILE_BYTES,
    )
    .unwrap();
    Arc::new(g)
}

/// Node 0's snapshot as detections seen from node 0 (what the robot sees standing there).
fn detections(g: &ObjectPathGraph, stamp_ns: i64) -> PanoramicDetections {
    let obs = Observation {
        fov_rad: std::f64::consts::TAU,
        keypoints: g.path.nodes[0].snapshot.clone(),
    };
    PanoramicDetections::from_observation(&obs, stamp_ns)
}

fn odom(stamp_ns: i64, x: f64) -> Odometry {
    let mut o = Odometry {
        header: Header::at(stamp_ns, "odom"),
        ..Odometry::default()
    };
    o.pose.pose.position.x = x;
    o
}

fn cmds(out: &[Output]) -> Vec<(msg::Twist, i64)> {
    out.iter()
        .filter_map(|o| match o {
            Output::Cmd { twist, stamp_ns } => Some((*twist, *stamp_ns)),
            _ => None,
        })
        .collect()
}

fn status(out: &[Output]) -> Option<&msg::NavStatus> {
    out.iter().rev().find_map(|o| match o {
        Output::Status(s) => Some(&**s),
        _ => None,
    })
}

/// A node driving to node 5 with fresh data up to `t` (ns): returns it and the first commands.
fn driving(t_end: i64) -> (NodeCore, Vec<(msg::Twist, i64)>) {
    let g = graph();
    let mut core = NodeCore::new(g.clone(), NodeParams::default()).unwrap();
    core.start(0);
    core.on_odom(&odom(S, 0.0), S);
    core.on_goal_node(5, S);
    let mut all = Vec::new();
    let mut t = S;
    while t <= t_end {
        core.on_odom(&odom(t, 0.0), t);
        all.extend(cmds(&core.on_detections(&detections(&g, t), t)));
        t += S / 10;
    }
    (core, all)
}

#[test]
fn the_watchdog_zeroes_the_command_before_the_deadline() {
    let t_last = 3 * S;
    let (mut core, sent) = driving(t_last);
    assert!(
        sent.iter().any(|(tw, _)| !tw.is_zero()),
        "the node never commanded motion: {sent:?}"
    );
    // The node is moving; data stops. Tick the watchdog at its rate (100 Hz) on the clock.
    let period = S / 100;
    let mut first_zero = None;
    let mut t = t_last;
    while t < t_last + S {
        t += period;
        if let Some((tw, stamp)) = cmds(&core.on_tick(t, period)).first() {
            assert!(tw.is_zero());
            first_zero = Some(*stamp);
            break;
        }
    }
    let zero = first_zero.expect("no zero command after the data stopped");
    let after = (zero - t_last) as f64 / S as f64;
    assert!(
        after <= 0.2 + 1e-9,
        "zero {after:.3} s after the last detections (limit 0.2 s)"
    );
    assert!(after >= 0.15, "zero too early: {after:.3} s");
    // Detections newer than the last ones but 0.3 s old when they arrive are answered with a
    // zero, stamped as they are, and not driven on.
    let g = graph();
    let (arrive, stamp) = (t_last + S, t_last + S - 3 * S / 10);
    core.on_odom(&odom(arrive, 0.0), arrive);
    let dropped = core.dropped();
    let out = core.on_detections(&detections(&g, stamp), arrive);
    let c = cmds(&out);
    assert_eq!(c.len(), 1, "{out:?}");
    assert!(c[0].0.is_zero(), "drove on stale detections: {c:?}");
    assert_eq!(c[0].1, stamp);
    let st = core.status(arrive);
    assert!(st.reason.contains("stale detections"), "{}", st.reason);
    assert_eq!(
        core.dropped(),
        dropped,
        "the late detections were dropped, not judged stale"
    );
}

#[test]
fn stale_odometry_holds_the_robot() {
    let g = graph();
    let mut core = NodeCore::new(g.clone(), NodeParams::default()).unwrap();
    core.on_odom(&odom(S, 0.0), S);
    core.on_goal_node(5, S);
    // Detections keep coming, odometry stopped at 1 s.
    let mut last = Vec::new();
    for k in 1..20 {
        let t = S + k * S / 10;
        last = cmds(&core.on_detections(&detections(&g, t), t));
    }
    assert!(last.iter().all(|(t, _)| t.is_zero()), "{last:?}");
    let st = core.status(3 * S);
    assert!(st.reason.contains("stale odometry"), "{st:?}");
    assert!(st.stale_stops >= 1);
}

#[test]
fn cancel_and_a_goal_that_matches_nothing_stop_at_once() {
    let (mut core, _) = driving(2 * S);
    let out = core.on_cancel(2 * S + 5);
    let c = cmds(&out);
    assert_eq!(c.len(), 1);
    assert!(c[0].0.is_zero());
    assert_eq!(c[0].1, 2 * S + 5);
    let st = status(&out).unwrap();
    assert_eq!(st.state, "stopped");
    assert_eq!(st.reason, "cancelled");
    // Nothing drives after a cancel.
    let g = graph();
    let more = core.on_detections(&detections(&g, 3 * S), 3 * S);
    assert!(cmds(&more).is_empty());

    let out = core.on_goal_text("the giraffe in the garage", 4 * S);
    let st = status(&out).unwrap();
    assert_eq!(st.state, "stopped");
    assert!(st.reason.contains("giraffe"), "{}", st.reason);
    assert!(!st.match_explanation.is_empty());
    assert!(cmds(&out).iter().all(|(t, _)| t.is_zero()));
    let more = core.on_detections(&detections(&g, 5 * S), 5 * S);
    assert!(
        cmds(&more).is_empty(),
        "the robot moved after an unmatched goal"
    );
}

#[test]
fn bad_messages_are_dropped_and_counted() {
    let g = graph();
    let mut core = NodeCore::new(g.clone(), NodeParams::default()).unwrap();
    let mut bad = Vec::new();
    let mut nan = detections(&g, S);
    nan.detections[0].bearing_rad = f32::NAN;
    bad.push(nan);
    let mut dim = detections(&g, S);
    dim.detections[0].feature.push(0.5);
    bad.push(dim);
    let mut conf = detections(&g, S);
    conf.detections[0].confidence = 7.0;
    bad.push(conf);
    let mut huge = detections(&g, S);
    huge.detections = vec![huge.detections[0].clone(); 5000];
    bad.push(huge);
    let mut fov = detections(&g, S);
    fov.fov_rad = -1.0;
    bad.push(fov);
    let mut stamp = detections(&g, S);
    stamp.header.stamp.nanosec = 2_000_000_000;
    bad.push(stamp);
    bad.push(detections(&g, 100 * S)); // 99 s in the future
    for (i, m) in bad.iter().enumerate() {
        core.on_detections(m, S);
        assert_eq!(core.dropped(), i as u64 + 1, "message {i} was not dropped");
    }
    // In order, then out of order and a duplicate.
    core.on_detections(&detections(&g, 2 * S), 2 * S);
    let before = core.dropped();
    core.on_detections(&detections(&g, S + S / 2), 2 * S);
    core.on_detections(&detections(&g, 2 * S), 2 * S);
    assert_eq!(core.dropped(), before + 2);
    // Odometry: NaN position, zero quaternion.
    let mut o = odom(3 * S, f64::NAN);
    core.on_odom(&o, 3 * S);
    o = odom(3 * S, 0.0);
    o.pose.pose.orientation = msg::Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 0.0,
    };
    core.on_odom(&o, 3 * S);
    assert_eq!(core.dropped(), before + 4);
    // Goals: empty and huge phrases, unknown node.
    core.on_goal_text("", 3 * S);
    core.on_goal_text(&"x".repeat(5000), 3 * S);
    assert_eq!(core.dropped(), before + 6);
    let out = core.on_goal_node(9999, 3 * S);
    assert!(status(&out).unwrap().reason.contains("no such node"));
    let st = core.status(4 * S);
    assert_eq!(st.messages_dropped, before + 6);
    assert!(st.last_drop.starts_with("goal_text"), "{}", st.last_drop);
    assert!(core.on_malformed("odom", "bad CDR").is_empty());
    assert_eq!(core.dropped(), before + 7);
}

#[test]
fn speed_turn_rate_and_acceleration_are_limited() {
    let g = graph();
    let params = NodeParams {
        max_linear_m_s: 0.1,
        max_angular_rad_s: 0.2,
        max_linear_accel_m_s2: 0.2,
        max_angular_accel_rad_s2: 0.5,
        ..NodeParams::default()
    };
    let mut core = NodeCore::new(g.clone(), params).unwrap();
    core.on_odom(&odom(S, 0.0), S);
    core.on_goal_node(5, S);
    let mut prev = msg::Twist::default();
    let mut moved = false;
    for k in 1..40 {
        let t = S + k * S / 10;
        core.on_odom(&odom(t, 0.0), t);
        for (tw, _) in cmds(&core.on_detections(&detections(&g, t), t)) {
            assert!(tw.linear.x.hypot(tw.linear.y) <= 0.1 + 1e-12, "{tw:?}");
            assert!(tw.angular.z.abs() <= 0.2 + 1e-12, "{tw:?}");
            if !tw.is_zero() {
                moved = true;
                let dv = (tw.linear.x - prev.linear.x).hypot(tw.linear.y - prev.linear.y);
                assert!(dv <= 0.2 * 0.1 + 1e-9, "acceleration {dv} per 0.1 s");
                assert!((tw.angular.z - prev.angular.z).abs() <= 0.5 * 0.1 + 1e-9);
            }
            prev = tw;
        }
    }
    assert!(moved, "never moved: the limits were not exercised");
}

#[test]
fn a_lost_localisation_it_cannot_recover_stops_the_robot() {
    // Driving to node 5 from node 0's view, then the view goes blank (a covered camera, a
    // room the graph has never seen): the navigator loses its matches, re-localises until its
    // limit and gives up; the node zeroes the command and nothing moves afterwards.
    let (mut core, sent) = driving(2 * S);
    assert!(sent.iter().any(|(tw, _)| !tw.is_zero()), "never drove");
    let blank = |t: i64| PanoramicDetections {
        detections: vec![],
        ..detections(&graph(), t)
    };
    let mut t = 2 * S + S / 10;
    let mut gave_up_at = None;
    let mut after = Vec::new();
    while t <= 120 * S {
        core.on_odom(&odom(t, 0.0), t);
        let out = core.on_detections(&blank(t), t);
        let c = cmds(&out);
        match gave_up_at {
            None => {
                if let Some(st) = status(&out).filter(|s| s.state == "gave_up") {
                    gave_up_at = Some(t);
                    assert!(!st.reason.is_empty(), "gave up without saying why: {st:?}");
                    // The command of the step that gave up is zero.
                    assert!(c.last().is_some_and(|(tw, _)| tw.is_zero()), "{c:?}");
                }
            }
            Some(_) => after.extend(c),
        }
        t += S / 10;
    }
    let at = gave_up_at.unwrap_or_else(|| panic!("never gave up: {:?}", core.status(t)));
    assert!(at > 2 * S);
    assert!(
        after.iter().all(|(tw, _)| tw.is_zero()),
        "moved after giving up: {after:?}"
    );
    let st = core.status(t);
    assert_eq!(st.state, "gave_up", "{st:?}");
    assert!(core.has_ended());
}
