//! One servo step (matching + law) with 32 keypoints of dimension 384 (`servo.step_us`,
//! target ≤ 10 µs).

use criterion::{Criterion, criterion_group, criterion_main};
use opg_servo::bench::{FEATURE_DIM, KEYPOINTS, fixture};
use opg_servo::servo_step;
use std::hint::black_box;

fn servo(c: &mut Criterion) {
    let (obs, snapshot, cfg) = fixture(KEYPOINTS, FEATURE_DIM);
    c.bench_function("servo_step_32_keypoints", |b| {
        b.iter(|| servo_step(black_box(&obs), black_box(&snapshot), &cfg))
    });
    let (obs, snapshot, cfg) = fixture(8, FEATURE_DIM);
    c.bench_function("servo_step_8_keypoints", |b| {
        b.iter(|| servo_step(black_box(&obs), black_box(&snapshot), &cfg))
    });
}

criterion_group!(benches, servo);
criterion_main!(benches);
