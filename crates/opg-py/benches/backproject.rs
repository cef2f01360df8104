//! `backproject` of one 640 × 480 uint16 frame with 20 masks of 100 × 100 px (issue 16's speed
//! figure: ≥ 1000 frames/s), as boolean masks and as a label image, at stride 1.
//!
//! `cargo bench -p opg-py --bench backproject`

use criterion::{Criterion, criterion_group, criterion_main};
use opg_py::rgbd::{DepthImage, Intrinsics, Sampling, backproject_labels, backproject_masks};

const W: usize = 640;
const H: usize = 480;
const MASKS: usize = 20;

fn frame() -> (Vec<u16>, Vec<bool>, Vec<u16>) {
    let depth: Vec<u16> = (0..W * H).map(|i| 5000 + (i % 997) as u16).collect();
    let mut masks = vec![false; MASKS * W * H];
    let mut labels = vec![0u16; W * H];
    for k in 0..MASKS {
        let (u0, v0) = (20 + (k % 5) * 120, 20 + (k / 5) * 110);
        for v in v0..v0 + 100 {
            for u in u0..u0 + 100 {
                masks[k * W * H + v * W + u] = true;
                labels[v * W + u] = k as u16 + 1;
            }
        }
    }
    (depth, masks, labels)
}

fn bench(c: &mut Criterion) {
    let (depth, masks, labels) = frame();
    let image = DepthImage::new(&depth, H, W).unwrap();
    let k = Intrinsics::new(525.0, 525.0, 319.5, 239.5).unwrap();
    let s = Sampling::new(1.0 / 5000.0, f64::INFINITY, 1).unwrap();
    c.bench_function("backproject 640x480, 20 masks", |b| {
        b.iter(|| backproject_masks(&image, &masks, MASKS, &k, s).unwrap())
    });
    c.bench_function("backproject 640x480, label image of 20", |b| {
        b.iter(|| backproject_labels(&image, &labels, &k, s).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
