//! A self-timed servo step for `opg bench` (`servo.step_us`, target ≤ 10 µs for 32 keypoints,
//! `docs/evaluation.md`).
//!
//! **The one exception to this crate's "no clock" rule**: [`step_us`] reads
//! `std::time::Instant` to time the law. Nothing else in the crate calls it, and the law itself
//! never reads a clock. The criterion bench `benches/servo.rs` measures the same
//! [`fixture`].

use crate::law::{ServoConfig, servo_step};
use crate::matching::Snapshot;
use opg_core::geometry::wrap_angle;
use opg_core::observation::{Keypoint, Observation};
use std::f64::consts::TAU;
use std::hint::black_box;
use std::time::Instant;

/// Keypoints per view in the benchmark.
pub const KEYPOINTS: usize = 32;
/// Feature dimension in the benchmark (MiniLM's).
pub const FEATURE_DIM: usize = 384;

/// A deterministic view pair: `n` snapshot keypoints around a goal and the observation of them
/// from 0.5 m away (panoramic), with features of dimension `dim`. Every eighth label repeats
/// once, with a distinct feature, so that both the unique-label and the repeated-label paths
/// of the matcher run.
///
/// # Complexity
/// O(n·dim).
pub fn fixture(n: usize, dim: usize) -> (Observation, Snapshot, ServoConfig) {
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = move || {
        // SplitMix64: a fixed, dependency-free stream.
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut goal = Vec::with_capacity(n);
    let mut seen = Vec::with_capacity(n);
    for i in 0..n {
        let angle = TAU * (i as f64 + 0.3 * next()) / n as f64;
        let range = 1.5 + 2.5 * next();
        let p = [range * angle.cos(), range * angle.sin()];
        let label = if i % 8 == 7 {
            format!("object {}", i - 1)
        } else {
            format!("object {i}")
        };
        let mut f: Vec<f32> = (0..dim).map(|_| (next() - 0.5) as f32).collect();
        let norm = f.iter().map(|x| x * x).sum::<f32>().sqrt();
        f.iter_mut().for_each(|x| *x /= norm);
        let mut g: Vec<f32> = f.iter().map(|x| x + 0.01 * (next() - 0.5) as f32).collect();
        let gn = g.iter().map(|x| x * x).sum::<f32>().sqrt();
        g.iter_mut().for_each(|x| *x /= gn);
        let kp = |bearing_rad: f64, feature: Vec<f32>| Keypoint {
            bearing_rad,
            range_m: None,
            label: label.clone(),
            feature,
            confidence: 1.0,
            object: None,
        };
        goal.push(kp(wrap_angle(p[1].atan2(p[0])), f));
        seen.push(kp(wrap_angle((p[1] - 0.3).atan2(p[0] + 0.4) - 0.2), g));
    }
    let cfg = ServoConfig::default();
    let snapshot = Snapshot::new(goal, &cfg.matching).expect("the fixture is well formed");
    let obs = Observation {
        fov_rad: TAU,
        keypoints: seen,
    };
    (obs, snapshot, cfg)
}

/// Mean wall time of one [`servo_step`] on the [`fixture`] of [`KEYPOINTS`] keypoints (µs):
/// the median of 7 batches of 2 000 steps, after a warm-up.
pub fn step_us() -> f64 {
    let (obs, snapshot, cfg) = fixture(KEYPOINTS, FEATURE_DIM);
    const BATCH: u32 = 2_000;
    for _ in 0..200 {
        black_box(servo_step(black_box(&obs), black_box(&snapshot), &cfg));
    }
    let mut batches: Vec<f64> = (0..7)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..BATCH {
                black_box(servo_step(black_box(&obs), black_box(&snapshot), &cfg));
            }
            t.elapsed().as_secs_f64() * 1e6 / f64::from(BATCH)
        })
        .collect();
    batches.sort_by(f64::total_cmp);
    batches[batches.len() / 2]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::law::ServoOutcome;

    #[test]
    fn the_fixture_matches_every_keypoint_and_moves() {
        let (obs, snapshot, cfg) = fixture(KEYPOINTS, FEATURE_DIM);
        assert_eq!(snapshot.distinctive_count(), KEYPOINTS);
        let ServoOutcome::Moving(s) = servo_step(&obs, &snapshot, &cfg) else {
            panic!("the fixture's robot is off the goal")
        };
        assert_eq!((s.matches, s.sectors), (KEYPOINTS, KEYPOINTS));
    }
}
