//! `approach_object` on [`opg_servo::FinalApproach`] gives exactly what the closed loop it
//! replaced gave: the loop as it was before the state machine moved to opg-servo is kept here as
//! the reference, and both run from many starts in the fixture apartment, holonomic and unicycle,
//! with settings that reach every end (arrived, blocked, not seen, timeout).

use opg_core::geometry::Pose2;
use opg_servo::{ApproachConfig, ApproachStep, ApproachTarget, Drive, Twist, approach_step};
use opg_sim::fixtures;
use opg_sim::nav::{NavError, NavWorld, mix_seed};
use opg_sim::objnav::{
    APPROACH_TIMEOUT_S, ApproachEnd, ApproachRun, DEFLECT_STEPS, DEFLECTIONS_RAD, NO_PROGRESS_S,
    PROGRESS_M, UNSEEN_STEPS, approach_object,
};
use opg_sim::robot::{Kinematics, RobotConfig, SimRobot};
use opg_sim::sensors::SensorConfig;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;

fn rotate(twist: &Twist, angle_rad: f64) -> Twist {
    let (s, c) = angle_rad.sin_cos();
    Twist {
        linear_x_m_s: c * twist.linear_x_m_s - s * twist.linear_y_m_s,
        linear_y_m_s: s * twist.linear_x_m_s + c * twist.linear_y_m_s,
        angular_z_rad_s: twist.angular_z_rad_s,
    }
}

/// `approach_object` as it was (commit 21a46d8), verbatim but for the paths.
fn reference(
    world: &NavWorld<'_>,
    start: Pose2,
    target: &ApproachTarget,
    cfg: &ApproachConfig,
    robot: &RobotConfig,
    seed: u64,
) -> Result<ApproachRun, NavError> {
    let mut cfg = *cfg;
    cfg.drive = match robot.kinematics {
        Kinematics::Holonomic => Drive::Holonomic,
        Kinematics::Unicycle => Drive::Unicycle,
    };
    cfg.validate()?;
    let mut sim = SimRobot::new(start, robot.clone(), mix_seed(seed, 2))?;
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(seed, 1));
    let dt = sim.dt_s();
    let max_steps = (APPROACH_TIMEOUT_S / dt).ceil() as usize;
    let (mut blocked, mut unseen) = (0usize, 0usize);
    let mut deflection: Option<(usize, usize)> = None;
    let (mut best_range, mut best_step) = (f64::INFINITY, 0usize);
    let mut end = ApproachEnd::Timeout;
    for step in 0..max_steps {
        let obs = world.sense(sim.truth(), &mut rng);
        match approach_step(&obs, target, &cfg) {
            ApproachStep::Arrived { .. } => {
                end = ApproachEnd::Arrived;
                break;
            }
            ApproachStep::NotSeen => {
                unseen += 1;
                if unseen >= UNSEEN_STEPS {
                    end = ApproachEnd::NotSeen;
                    break;
                }
            }
            ApproachStep::Move { twist, range_m, .. } => {
                unseen = 0;
                if let Some(r) = range_m
                    && r < best_range - PROGRESS_M
                {
                    (best_range, best_step) = (r, step);
                }
                if (step - best_step) as f64 * dt > NO_PROGRESS_S {
                    end = ApproachEnd::Blocked;
                    break;
                }
                let cmd = match deflection {
                    Some((k, _)) => rotate(&twist, DEFLECTIONS_RAD[k]),
                    None => twist,
                };
                if sim.step(&cmd, Some(world.grid())).blocked {
                    blocked += 1;
                    if blocked > DEFLECTIONS_RAD.len() {
                        end = ApproachEnd::Blocked;
                        break;
                    }
                    deflection = Some((blocked - 1, DEFLECT_STEPS));
                } else {
                    blocked = 0;
                    deflection = match deflection {
                        Some((k, n)) if n > 1 => Some((k, n - 1)),
                        _ => None,
                    };
                }
                continue;
            }
        }
        sim.step(&Twist::ZERO, Some(world.grid()));
    }
    let steps = sim.path().len().saturating_sub(1);
    Ok(ApproachRun {
        end,
        driven_length_m: sim.driven_length_m(),
        time_s: steps as f64 * dt,
        path: sim.path().to_vec(),
    })
}

/// A tiny deterministic generator (the test's own draws, apart from the simulator's).
struct Lcg(u64);

impl Lcg {
    fn unit(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[test]
fn approach_object_matches_the_loop_it_replaced() {
    let scene = fixtures::apartment().expect("the fixture apartment loads");
    let mut world = NavWorld::new(&scene, &SensorConfig::default(), fixtures::APARTMENT_SEED)
        .expect("the fixture world builds");
    let mut draw = Lcg(7);
    // Targets as the robot senses them: an object's label and feature from one look at it.
    let mut targets = Vec::new();
    let mut sense_rng = ChaCha8Rng::seed_from_u64(3);
    for o in scene.objects.iter().step_by(4) {
        for _ in 0..32 {
            let a = std::f64::consts::TAU * draw.unit();
            let p = world.free_near([o.center[0] + 1.2 * a.cos(), o.center[1] + 1.2 * a.sin()]);
            let yaw = (o.center[1] - p[1]).atan2(o.center[0] - p[0]);
            let obs = world.sense(Pose2::new(p[0], p[1], yaw), &mut sense_rng);
            let dist = (o.center[0] - p[0]).hypot(o.center[1] - p[1]);
            if let Some(k) = obs.keypoints.iter().find(|k| {
                k.label.eq_ignore_ascii_case(&o.category)
                    && k.bearing_rad.abs() < 0.15
                    && k.range_m.is_some_and(|r| (r - dist).abs() < 0.3)
            }) {
                targets.push((
                    o.center,
                    ApproachTarget {
                        label: k.label.clone(),
                        feature: k.feature.clone(),
                    },
                ));
                break;
            }
        }
    }
    assert!(targets.len() >= 8, "only {} targets", targets.len());
    let slow = ApproachConfig {
        max_speed_m_s: 0.06,
        ..ApproachConfig::default()
    };
    let wide = world.detection.clone();
    let mut narrow = wide.clone();
    narrow.fov_rad = 1.0;
    let mut ends: BTreeMap<String, usize> = BTreeMap::new();
    let mut runs = 0;
    for (i, (centre, target)) in targets.iter().enumerate() {
        for j in 0..6 {
            let a = std::f64::consts::TAU * draw.unit();
            let d = 0.8 + 3.0 * draw.unit();
            let p = world.free_near([centre[0] + d * a.cos(), centre[1] + d * a.sin()]);
            // Mostly facing the object, sometimes any way.
            let toward = (centre[1] - p[1]).atan2(centre[0] - p[0]);
            let yaw = if j % 3 == 2 {
                std::f64::consts::TAU * draw.unit()
            } else {
                toward + draw.unit() - 0.5
            };
            let start = Pose2::new(p[0], p[1], yaw);
            let kinematics = if j % 2 == 0 {
                Kinematics::Holonomic
            } else {
                Kinematics::Unicycle
            };
            let robot = RobotConfig {
                kinematics,
                ..RobotConfig::default()
            };
            let cfg = if j >= 3 && i % 2 == 0 {
                slow
            } else {
                ApproachConfig::default()
            };
            world.detection = if i % 3 == 1 {
                narrow.clone()
            } else {
                wide.clone()
            };
            let seed = (i * 6 + j) as u64;
            let want = reference(&world, start, target, &cfg, &robot, seed).unwrap();
            let got = approach_object(&world, start, target, &cfg, &robot, seed).unwrap();
            assert_eq!(got, want, "target {i}, start {j}");
            *ends.entry(format!("{:?}", want.end)).or_default() += 1;
            runs += 1;
        }
    }
    println!("{runs} runs: {ends:?}");
    for end in ["Arrived", "Blocked", "NotSeen", "Timeout"] {
        assert!(ends.contains_key(end), "no {end} among {ends:?}");
    }
}
