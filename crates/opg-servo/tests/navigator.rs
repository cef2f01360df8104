//! The Navigator on the hand-built example graph (`opg_core::graph::example_graph`): a
//! noise-free kinematic robot that sees the objects of the room it stands in, driven by
//! `Navigator::step` alone; goals by node, object and text; errors that name the node; lost
//! matches that re-localise and re-plan; the re-localisation limit; determinism.

use opg_core::graph::{ObjectPathGraph, example_graph};
use opg_core::hooks::HookError;
use opg_core::observation::{Keypoint, Observation};
use opg_core::query::{EnglishParser, QueryIndex, QueryOptions, TextEncoder, encode::normalise};
use opg_core::route::Goal;
use opg_core::{NavNodeId, ObjectId};
use opg_servo::{
    Drive, GiveUpReason, NavEvent, NavState, NavStep, Navigator, NavigatorConfig, NavigatorError,
    PreparedGraph, ServoMode, TargetKind, Twist,
};
use std::f64::consts::TAU;
use std::sync::Arc;

const DT_S: f64 = 0.1;

/// The doorway between the kitchen and the living room (m, graph frame).
const DOOR: [f64; 2] = [4.0, 2.5];

/// A robot in the example flat (graph frame = world frame): it sees, panoramic and without
/// noise, every object of the room it stands in (both rooms within 0.5 m of the doorway), and
/// moves exactly as commanded.
#[derive(Clone, Debug)]
struct Robot {
    xy_m: [f64; 2],
    yaw_rad: f64,
}

impl Robot {
    fn sense(&self, g: &ObjectPathGraph) -> Observation {
        let room = g.scene.room_at_m(self.xy_m[0], self.xy_m[1]);
        let at_door = (self.xy_m[0] - DOOR[0]).hypot(self.xy_m[1] - DOOR[1]) < 0.5;
        let keypoints = g
            .scene
            .objects
            .iter()
            .filter(|o| at_door || (room.is_some() && o.room == room))
            .map(|o| {
                let (dx, dy) = (o.centroid[0] - self.xy_m[0], o.centroid[1] - self.xy_m[1]);
                Keypoint {
                    bearing_rad: opg_core::geometry::wrap_angle(dy.atan2(dx) - self.yaw_rad),
                    range_m: Some(dx.hypot(dy)),
                    label: o.label.clone(),
                    feature: o.feature.clone(),
                    confidence: 1.0,
                    object: None,
                }
            })
            .collect();
        Observation {
            fov_rad: TAU,
            keypoints,
        }
    }

    /// Applies `twist` for `dt` (mid-motion heading) and returns the odometry delta.
    fn apply(&mut self, t: &Twist, dt: f64) -> [f64; 3] {
        let d = [
            t.linear_x_m_s * dt,
            t.linear_y_m_s * dt,
            t.angular_z_rad_s * dt,
        ];
        let (s, c) = (self.yaw_rad + d[2] / 2.0).sin_cos();
        self.xy_m[0] += c * d[0] - s * d[1];
        self.xy_m[1] += s * d[0] + c * d[1];
        self.yaw_rad += d[2];
        d
    }
}

fn graph() -> Arc<ObjectPathGraph> {
    Arc::new(example_graph())
}

fn config(drive: Drive) -> NavigatorConfig {
    let mut cfg = NavigatorConfig::default();
    cfg.executor.drive = drive;
    cfg
}

fn node_xy(g: &ObjectPathGraph, n: u32) -> [f64; 2] {
    g.path.nodes[n as usize].position_xy_m
}

/// Steps `nav` with `robot` until done or `max_steps`; every step's output.
fn drive(nav: &mut Navigator, robot: &mut Robot, max_steps: usize) -> Vec<NavStep> {
    let g = nav.graph().shared_graph().clone();
    let mut steps = Vec::new();
    let mut odom = [0.0; 3];
    for _ in 0..max_steps {
        let out = nav.step(&robot.sense(&g), Some(odom), DT_S);
        odom = robot.apply(&out.twist, DT_S);
        let done = nav.is_done();
        steps.push(out);
        if done {
            break;
        }
    }
    steps
}

fn events(steps: &[NavStep]) -> Vec<NavEvent> {
    steps.iter().flat_map(|s| s.events.clone()).collect()
}

fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

#[test]
fn a_goal_by_node_is_planned_passed_relay_by_relay_and_reached() {
    let g = graph();
    for drive_kind in [Drive::Holonomic, Drive::Unicycle] {
        let mut nav = Navigator::new(g.clone(), config(drive_kind)).unwrap();
        nav.start_at(NavNodeId(0)).unwrap();
        assert_eq!(
            nav.set_goal(Goal::Node(NavNodeId(4))).unwrap(),
            NavNodeId(4)
        );
        assert_eq!(nav.state(), NavState::Localising);
        let mut robot = Robot {
            xy_m: node_xy(&g, 0),
            yaw_rad: 0.7,
        };
        let steps = drive(&mut nav, &mut robot, 2000);
        let ev = events(&steps);
        let expected = nav
            .graph()
            .router()
            .astar(NavNodeId(0), NavNodeId(4))
            .unwrap();
        assert_eq!(
            ev.first(),
            Some(&NavEvent::Planned {
                route: expected.nodes.clone(),
                skipped: vec![],
            }),
            "{drive_kind:?}"
        );
        // Each relay passed in order, then the goal, and nothing else went wrong.
        let passed: Vec<NavNodeId> = ev
            .iter()
            .filter_map(|e| match e {
                NavEvent::PassedRelay { node } => Some(*node),
                _ => None,
            })
            .collect();
        assert_eq!(passed, expected.nodes[1..expected.nodes.len() - 1].to_vec());
        assert_eq!(
            ev.last(),
            Some(&NavEvent::Arrived { node: NavNodeId(4) }),
            "{drive_kind:?}: {ev:?}"
        );
        assert!(!ev.iter().any(|e| matches!(e, NavEvent::Lost { .. })));
        let last = steps.last().unwrap();
        assert_eq!(last.state, NavState::Arrived);
        assert_eq!(last.twist, Twist::ZERO);
        assert_eq!(last.current_node, Some(NavNodeId(4)));
        assert_eq!(last.route, expected.nodes[1..].to_vec());
        let err = distance(robot.xy_m, node_xy(&g, 4));
        assert!(err < 0.3, "{drive_kind:?}: stopped {err} m from node 4");
        // Done: zero commands, no events, whatever is seen.
        let after = nav.step(&robot.sense(&g), None, DT_S);
        assert_eq!((after.twist, after.events.len()), (Twist::ZERO, 0));
    }
}

#[test]
fn a_goal_by_object_from_an_unknown_start_localises_first() {
    let g = graph();
    let mut nav = Navigator::new(g.clone(), config(Drive::Holonomic)).unwrap();
    // The mug (object 1) on the kitchen table; its goal node is the closest node seeing it.
    let goal = nav.set_goal(Goal::Object(ObjectId(1))).unwrap();
    assert_eq!(Some(goal), g.path.goal_of(ObjectId(1)));
    // The robot stands in the living room beside node 4, facing anywhere.
    let mut robot = Robot {
        xy_m: [7.3, 3.2],
        yaw_rad: -2.0,
    };
    let steps = drive(&mut nav, &mut robot, 3000);
    let ev = events(&steps);
    let NavEvent::Localised { fix } = &ev[0] else {
        panic!("{ev:?}")
    };
    assert_eq!(fix.node, NavNodeId(4), "{fix:?}");
    // Planned from the node found, which is servoed to first.
    let NavEvent::Planned { route, .. } = &ev[1] else {
        panic!("{ev:?}")
    };
    assert_eq!((route[0], *route.last().unwrap()), (NavNodeId(4), goal));
    assert_eq!(steps[0].route[0], NavNodeId(4));
    assert_eq!(ev.last(), Some(&NavEvent::Arrived { node: goal }), "{ev:?}");
    assert!(distance(robot.xy_m, node_xy(&g, goal.0)) < 0.3);
}

/// Words → one axis each of the example graph's 8-d feature space (a toy text encoder).
struct WordAxes;

const WORDS: [&str; 8] = [
    "table", "mug", "fridge", "sofa", "book", "lamp", "shelf", "kitchen",
];

impl TextEncoder for WordAxes {
    fn dim(&self) -> usize {
        WORDS.len()
    }

    fn encode(&self, text: &str) -> Result<Option<Vec<f32>>, HookError> {
        let mut v = vec![0.0f32; WORDS.len()];
        for w in normalise(text) {
            if let Some(i) = WORDS.iter().position(|k| *k == w) {
                v[i] += 1.0;
            }
        }
        let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
        // No known word: no vector (the query layer falls back to labels).
        if n == 0.0 {
            return Ok(None);
        }
        Ok(Some(v.into_iter().map(|x| x / n).collect()))
    }
}

#[test]
fn a_goal_by_text_goes_through_the_query_layer() {
    let g = graph();
    let mut nav = Navigator::new(g.clone(), config(Drive::Holonomic)).unwrap();
    let index = QueryIndex::new(&g.scene, &WordAxes).unwrap();
    let parser = EnglishParser::default();
    let m = nav
        .set_goal_text(
            "the mug on the table",
            &index,
            &parser,
            &QueryOptions::default(),
        )
        .unwrap();
    assert_eq!((m.object, m.label.as_str()), (ObjectId(1), "mug"));
    assert_eq!(nav.goal(), g.path.goal_of(ObjectId(1)));
    // Nothing matches: an error that says so, and the goal stands.
    let e = nav
        .set_goal_text("a giraffe", &index, &parser, &QueryOptions::default())
        .unwrap_err();
    assert!(matches!(e, NavigatorError::NoMatch { .. }), "{e}");
    assert!(e.to_string().contains("giraffe"), "{e}");
    assert_eq!(nav.goal(), g.path.goal_of(ObjectId(1)));
    // An index over another scene graph is refused.
    let mut other = example_graph();
    other.scene.objects.truncate(3);
    let foreign = QueryIndex::new(&other.scene, &WordAxes).unwrap();
    let e = nav
        .set_goal_text("the mug", &foreign, &parser, &QueryOptions::default())
        .unwrap_err();
    assert!(matches!(e, NavigatorError::ForeignQueryIndex { .. }), "{e}");
}

#[test]
fn unknown_nodes_objects_and_bad_settings_are_errors_that_name_them() {
    let g = graph();
    let mut nav = Navigator::new(g.clone(), NavigatorConfig::default()).unwrap();
    let e = nav.set_goal(Goal::Node(NavNodeId(99))).unwrap_err();
    assert!(
        e.to_string().contains("node 99") && e.to_string().contains("7 nodes"),
        "{e}"
    );
    let e = nav.start_at(NavNodeId(7)).unwrap_err();
    assert!(e.to_string().contains("node 7"), "{e}");
    let e = nav.set_goal(Goal::Object(ObjectId(42))).unwrap_err();
    assert!(e.to_string().contains("object 42"), "{e}");
    assert!(matches!(
        nav.follow_route(&[]).unwrap_err(),
        NavigatorError::EmptyRoute
    ));
    let e = nav
        .follow_route(&[NavNodeId(0), NavNodeId(100_000)])
        .unwrap_err();
    assert!(e.to_string().contains("100000"), "{e}");
    // Without a goal the navigator idles.
    let s = nav.step(&example_graph_view(&g), None, DT_S);
    assert_eq!((s.state, s.twist), (NavState::Idle, Twist::ZERO));

    // A goal whose snapshot cannot be servoed to.
    let mut few = example_graph();
    few.path.nodes[5].snapshot.truncate(2);
    let mut nav = Navigator::new(Arc::new(few), NavigatorConfig::default()).unwrap();
    let e = nav.set_goal(Goal::Node(NavNodeId(5))).unwrap_err();
    assert!(
        matches!(
            e,
            NavigatorError::GoalNotServoable {
                node: NavNodeId(5),
                usable: 2,
                ..
            }
        ),
        "{e}"
    );

    // Settings are checked, by field.
    let bad = NavigatorConfig {
        localize_top_k: 0,
        ..NavigatorConfig::default()
    };
    let e = Navigator::new(g.clone(), bad).unwrap_err();
    assert!(e.to_string().contains("localize_top_k"), "{e}");
    let mut bad = NavigatorConfig::default();
    bad.executor.edge_timeout_s = f64::NAN;
    let e = Navigator::new(g.clone(), bad).unwrap_err();
    assert!(e.to_string().contains("edge_timeout_s"), "{e}");
    // A graph prepared for other snapshot matching.
    let prepared = Arc::new(
        PreparedGraph::new(g.clone(), &NavigatorConfig::default().executor.servo).unwrap(),
    );
    let mut other = NavigatorConfig::default();
    other.executor.servo.matching.match_cosine = 0.7;
    let e = Navigator::with_prepared(prepared, other).unwrap_err();
    assert!(e.to_string().contains("matching"), "{e}");
}

fn example_graph_view(g: &ObjectPathGraph) -> Observation {
    Robot {
        xy_m: node_xy(g, 0),
        yaw_rad: 0.0,
    }
    .sense(g)
}

#[test]
fn lost_matches_re_localise_and_re_plan_from_the_node_found() {
    let g = graph();
    let cfg = config(Drive::Holonomic);
    let mut nav = Navigator::new(g.clone(), cfg).unwrap();
    nav.start_at(NavNodeId(0)).unwrap();
    nav.set_goal(Goal::Node(NavNodeId(5))).unwrap();
    // The robot is carried off to the living room beside node 3 but keeps reporting that it
    // does not move: the kitchen targets are never seen, re-acquisition times out.
    let lost = Robot {
        xy_m: [5.6, 2.6],
        yaw_rad: 1.0,
    }
    .sense(&g);
    let mut ev = Vec::new();
    let mut t = 0.0;
    while t < cfg.executor.reacquire_timeout_s + 1.0 {
        let s = nav.step(&lost, Some([0.0; 3]), DT_S);
        t += DT_S;
        let replanned = s
            .events
            .iter()
            .any(|e| matches!(e, NavEvent::Replanned { .. }));
        ev.extend(s.events);
        if replanned {
            break;
        }
    }
    let first_target = nav
        .graph()
        .router()
        .astar(NavNodeId(0), NavNodeId(5))
        .unwrap()
        .nodes[1];
    assert!(
        ev.contains(&NavEvent::LostSight { node: first_target }),
        "{ev:?}"
    );
    let lost_at = ev
        .iter()
        .position(|e| matches!(e, NavEvent::Lost { .. }))
        .unwrap_or_else(|| panic!("{ev:?}"));
    assert_eq!(
        ev[lost_at],
        NavEvent::Lost {
            node: first_target,
            kind: TargetKind::Relay
        }
    );
    assert!(t >= cfg.executor.reacquire_timeout_s - 1e-9, "{t}");
    let NavEvent::Relocalised {
        fix,
        relocalisations: 1,
    } = &ev[lost_at + 1]
    else {
        panic!("{ev:?}")
    };
    assert_eq!(fix.node, NavNodeId(3), "{fix:?}");
    let NavEvent::Replanned { route, .. } = &ev[lost_at + 2] else {
        panic!("{ev:?}")
    };
    let expected = nav
        .graph()
        .router()
        .astar(NavNodeId(3), NavNodeId(5))
        .unwrap();
    assert_eq!(route, &expected.nodes);
    assert_eq!(nav.relocalisations(), 1);
    assert_eq!(nav.current_node(), Some(NavNodeId(3)));
    assert_eq!(nav.targets(), &expected.nodes[..]);
    // From there the robot drives on to the goal.
    let mut robot = Robot {
        xy_m: [5.6, 2.6],
        yaw_rad: 1.0,
    };
    let steps = drive(&mut nav, &mut robot, 3000);
    assert_eq!(
        events(&steps).last(),
        Some(&NavEvent::Arrived { node: NavNodeId(5) })
    );
}

#[test]
fn a_re_localisation_that_disagrees_with_the_pose_estimate_is_passed_over() {
    let g = graph();
    let cfg = config(Drive::Holonomic);
    // A few steps in the kitchen, at node 0: the range fixes give a pose estimate there.
    let at_start = Robot {
        xy_m: node_xy(&g, 0),
        yaw_rad: 0.0,
    };
    // Then the view turns into the living room's beside node 3 (what a wrong localisation
    // sees) while odometry says the robot stays put.
    let other_room = Robot {
        xy_m: [5.6, 2.6],
        yaw_rad: 1.0,
    }
    .sense(&g);
    // The first re-localisation of a navigator with `cfg` so driven, and every event to it.
    let first_relocalisation = |cfg: NavigatorConfig| {
        let mut nav = Navigator::new(g.clone(), cfg).unwrap();
        nav.start_at(NavNodeId(0)).unwrap();
        nav.set_goal(Goal::Node(NavNodeId(5))).unwrap();
        for _ in 0..3 {
            nav.step(&at_start.sense(&g), Some([0.0; 3]), DT_S);
        }
        let mut ev = Vec::new();
        for _ in 0..2000 {
            let s = nav.step(&other_room, Some([0.0; 3]), DT_S);
            ev.extend(s.events);
            let fix = ev.iter().find_map(|e| match e {
                NavEvent::Relocalised { fix, .. } => Some(fix.node),
                _ => None,
            });
            if fix.is_some() || nav.is_done() {
                return (fix, ev);
            }
        }
        (None, ev)
    };
    let loc = Navigator::new(g.clone(), cfg).unwrap();
    assert_eq!(
        loc.graph().localizer().localize(&other_room, 1).unwrap()[0].node,
        NavNodeId(3)
    );
    // The localiser's answer disagrees with the estimate (else the test shows nothing).
    assert!(distance(node_xy(&g, 3), node_xy(&g, 0)) > opg_servo::RELOCALISE_AGREE_M);
    let (fix, ev) = first_relocalisation(cfg);
    let Some(node) = fix else { panic!("{ev:?}") };
    // Not the localiser's node 3 (5 m off the estimate) but a node near the estimate.
    assert!(
        distance(node_xy(&g, node.0), node_xy(&g, 0)) <= opg_servo::RELOCALISE_AGREE_M,
        "{ev:?}"
    );
    // Bearing-only execution has no estimate: the localiser's answer stands.
    let (found, ev) = first_relocalisation(cfg.with_servo_mode(ServoMode::BearingOnly));
    assert_eq!(found, Some(NavNodeId(3)), "{ev:?}");
}

#[test]
fn the_navigator_gives_up_after_the_relocalisation_limit() {
    let g = graph();
    let mut cfg = config(Drive::Holonomic);
    cfg.max_relocalisations = 1;
    let mut nav = Navigator::new(g.clone(), cfg).unwrap();
    nav.start_at(NavNodeId(0)).unwrap();
    nav.set_goal(Goal::Node(NavNodeId(4))).unwrap();
    // Nothing is ever seen: no fix, so the rest of the route is tried again, then the limit.
    let blind = Observation {
        fov_rad: TAU,
        keypoints: vec![],
    };
    let mut ev = Vec::new();
    let mut steps = 0;
    while !nav.is_done() && steps < 10_000 {
        ev.extend(nav.step(&blind, Some([0.0; 3]), DT_S).events);
        steps += 1;
    }
    let gave_up = GiveUpReason::RelocalisationLimit { relocalisations: 2 };
    assert_eq!(
        ev.last(),
        Some(&NavEvent::GaveUp { reason: gave_up }),
        "{ev:?}"
    );
    assert_eq!(nav.state(), NavState::GaveUp { reason: gave_up });
    let lost = ev
        .iter()
        .filter(|e| matches!(e, NavEvent::Lost { .. }))
        .count();
    let replans = ev
        .iter()
        .filter(|e| matches!(e, NavEvent::Replanned { .. }))
        .count();
    assert_eq!((lost, replans), (2, 1), "{ev:?}");
    assert!(!ev.iter().any(|e| matches!(e, NavEvent::Relocalised { .. })));
    // Two re-acquisition timeouts.
    let expected_s = 2.0 * cfg.executor.reacquire_timeout_s;
    assert!(
        (nav.elapsed_s() - expected_s).abs() < 2.0 * DT_S + 1e-9,
        "{} vs {expected_s}",
        nav.elapsed_s()
    );
    let s = nav.step(&example_graph_view(&g), None, DT_S);
    assert_eq!((s.twist, s.events.len()), (Twist::ZERO, 0));

    // An unknown start that is never localised gives up too.
    let mut nav = Navigator::new(g.clone(), cfg).unwrap();
    nav.set_goal(Goal::Node(NavNodeId(4))).unwrap();
    let mut ev = Vec::new();
    for _ in 0..5 {
        let s = nav.step(&blind, None, DT_S);
        assert_eq!(s.twist, Twist::ZERO);
        ev.extend(s.events);
    }
    assert_eq!(
        ev,
        vec![NavEvent::GaveUp {
            reason: GiveUpReason::NotLocalised { attempts: 2 }
        }]
    );
}

#[test]
fn the_same_calls_give_the_same_outputs() {
    let g = graph();
    let run = |mode: ServoMode| {
        let mut nav =
            Navigator::new(g.clone(), config(Drive::Unicycle).with_servo_mode(mode)).unwrap();
        nav.set_goal(Goal::Node(NavNodeId(5))).unwrap();
        let mut robot = Robot {
            xy_m: [2.0, 1.0],
            yaw_rad: 2.5,
        };
        let steps = drive(&mut nav, &mut robot, 3000);
        (steps, robot.xy_m)
    };
    for mode in ServoMode::ALL {
        let (a, end_a) = run(mode);
        let (b, end_b) = run(mode);
        assert_eq!(a, b, "{mode}");
        assert_eq!(end_a, end_b);
        assert!(a.len() > 10);
    }
    // A clone taken mid-run goes on exactly as the original.
    let mut nav = Navigator::new(g.clone(), config(Drive::Holonomic)).unwrap();
    nav.set_goal(Goal::Node(NavNodeId(4))).unwrap();
    let mut robot = Robot {
        xy_m: [2.0, 1.0],
        yaw_rad: 0.0,
    };
    drive(&mut nav, &mut robot, 30);
    let mut twin = nav.clone();
    let mut twin_robot = robot.clone();
    assert_eq!(
        drive(&mut nav, &mut robot, 3000),
        drive(&mut twin, &mut twin_robot, 3000)
    );
}

#[test]
fn the_bearing_only_law_is_a_navigator_option() {
    let cfg = NavigatorConfig::default();
    assert_eq!(cfg.servo_mode(), ServoMode::RangeAided);
    let bo = cfg.with_servo_mode(ServoMode::BearingOnly);
    assert_eq!(
        (
            bo.servo_mode(),
            bo.executor.range_aid,
            bo.structure_localisation
        ),
        (ServoMode::BearingOnly, None, false)
    );
    assert_eq!(bo.with_servo_mode(ServoMode::RangeAided), cfg);
    assert_eq!(
        "bearing-only".parse::<ServoMode>(),
        Ok(ServoMode::BearingOnly)
    );
    assert_eq!(
        "range_aided".parse::<ServoMode>(),
        Ok(ServoMode::RangeAided)
    );
    assert!("sonar".parse::<ServoMode>().is_err());
    // The configuration round-trips through JSON, and unknown fields are refused.
    let json = serde_json::to_string(&bo).unwrap();
    let back: NavigatorConfig = serde_json::from_str(&json).unwrap();
    assert_eq!(back, bo);
    assert!(serde_json::from_str::<NavigatorConfig>(r#"{"top_k": 3}"#).is_err());
    let partial: NavigatorConfig = serde_json::from_str(r#"{"max_relocalisations": 7}"#).unwrap();
    assert_eq!(partial.max_relocalisations, 7);
    assert_eq!(partial.servo_mode(), ServoMode::RangeAided);

    // In the noise-free flat the paper's law alone reaches a node of the same room.
    let g = graph();
    let mut nav = Navigator::new(
        g.clone(),
        config(Drive::Holonomic).with_servo_mode(ServoMode::BearingOnly),
    )
    .unwrap();
    nav.start_at(NavNodeId(3)).unwrap();
    nav.set_goal(Goal::Node(NavNodeId(4))).unwrap();
    let mut robot = Robot {
        xy_m: node_xy(&g, 3),
        yaw_rad: 0.3,
    };
    let steps = drive(&mut nav, &mut robot, 2000);
    assert_eq!(
        events(&steps).last(),
        Some(&NavEvent::Arrived { node: NavNodeId(4) }),
        "{:?}",
        events(&steps)
    );
    assert!(distance(robot.xy_m, node_xy(&g, 4)) < 0.3);
}

#[test]
fn a_relay_with_no_keypoints_is_passed_blind_range_aided_and_skipped_bearing_only() {
    let base = graph();
    let route = Navigator::new(base.clone(), config(Drive::Holonomic))
        .unwrap()
        .graph()
        .router()
        .astar(NavNodeId(0), NavNodeId(4))
        .unwrap()
        .nodes;
    assert!(route.len() >= 3, "{route:?}");
    // The first relay as if mapped in an object-free corridor: no keypoints at all.
    let blind = route[1];
    let mut g = (*base).clone();
    g.path.nodes[blind.index()].snapshot.clear();
    let g = Arc::new(g);
    let mut nav = Navigator::new(g.clone(), config(Drive::Holonomic)).unwrap();
    assert!(nav.graph().snapshot(blind).is_none());
    nav.start_at(NavNodeId(0)).unwrap();
    nav.set_goal(Goal::Node(NavNodeId(4))).unwrap();
    let mut robot = Robot {
        xy_m: node_xy(&g, 0),
        yaw_rad: 0.7,
    };
    let ev = events(&drive(&mut nav, &mut robot, 2000));
    assert_eq!(
        ev.first(),
        Some(&NavEvent::Planned {
            route: route.clone(),
            skipped: vec![],
        })
    );
    assert!(
        ev.contains(&NavEvent::PassedRelay { node: blind }),
        "{ev:?}"
    );
    assert_eq!(ev.last(), Some(&NavEvent::Arrived { node: NavNodeId(4) }));
    // The paper's bearing-only law cannot servo to it: the route skips it.
    let mut nav = Navigator::new(
        g.clone(),
        config(Drive::Holonomic).with_servo_mode(ServoMode::BearingOnly),
    )
    .unwrap();
    nav.start_at(NavNodeId(0)).unwrap();
    nav.set_goal(Goal::Node(NavNodeId(4))).unwrap();
    let out = nav.step(&robot.sense(&g), None, DT_S);
    assert_eq!(
        out.events.first(),
        Some(&NavEvent::Planned {
            route,
            skipped: vec![blind],
        })
    );
}

#[test]
fn an_object_whose_goal_node_cannot_be_servoed_to_gets_the_nearest_one_that_can() {
    let base = graph();
    // An object whose goal node is not the only node holding it in its snapshot.
    let holders = |g: &ObjectPathGraph, o: ObjectId| -> Vec<NavNodeId> {
        g.path
            .nodes
            .iter()
            .filter(|n| n.snapshot.iter().any(|k| k.object == Some(o)))
            .map(|n| n.id)
            .collect()
    };
    let (object, goal) = (0..base.scene.objects.len() as u32)
        .map(ObjectId)
        .find_map(|o| {
            let goal = base.path.goal_of(o)?;
            (holders(&base, o).len() >= 2).then_some((o, goal))
        })
        .expect("the example graph has an object seen from two nodes");
    let prepared =
        PreparedGraph::new(base.clone(), &config(Drive::Holonomic).executor.servo).unwrap();
    assert_eq!(prepared.object_goal(object), Some(goal));
    // Its goal node mapped with two keypoints (too few to servo to).
    let mut g = (*base).clone();
    g.path.nodes[goal.index()].snapshot.truncate(2);
    let g = Arc::new(g);
    let prepared = PreparedGraph::new(g.clone(), &config(Drive::Holonomic).executor.servo).unwrap();
    assert!(prepared.snapshot(goal).is_none());
    let c = g.scene.objects[object.index()].centroid;
    let expected = holders(&g, object)
        .into_iter()
        .filter(|&n| n != goal && prepared.snapshot(n).is_some())
        .min_by(|&a, &b| {
            let d = |n: NavNodeId| distance(node_xy(&g, n.0), [c[0], c[1]]);
            d(a).total_cmp(&d(b)).then(a.cmp(&b))
        })
        .unwrap();
    assert_eq!(prepared.object_goal(object), Some(expected));
    let mut nav = Navigator::new(g.clone(), config(Drive::Holonomic)).unwrap();
    assert_eq!(nav.set_goal(Goal::Object(object)).unwrap(), expected);
    // No other node holds it: the graph's goal node, refused by name when routed to.
    let mut lone = (*g).clone();
    for n in &mut lone.path.nodes {
        if n.id != goal {
            n.snapshot.retain(|k| k.object != Some(object));
        }
    }
    let prepared =
        PreparedGraph::new(Arc::new(lone), &config(Drive::Holonomic).executor.servo).unwrap();
    assert_eq!(prepared.object_goal(object), Some(goal));
}
