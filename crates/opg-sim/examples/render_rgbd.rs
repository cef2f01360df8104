//! Renders RGB-D frames of the bundled apartment and prints how long one 640×480 frame takes.
//!
//! ```sh
//! cargo run --release -p opg-sim --example render_rgbd [-- FRAMES]
//! ```

use opg_sim::sensors::rgbd::{BACKGROUND_LABEL, RgbdConfig, RgbdScene};
use opg_sim::sensors::{SensorConfig, world_from_camera};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let frames: usize = match std::env::args().nth(1) {
        Some(n) => n.parse()?,
        None => 20,
    };
    let scene = opg_sim::fixtures::apartment()?;
    let cfg = SensorConfig::default();
    let t0 = Instant::now();
    let renderer = RgbdScene::new(&scene, &RgbdConfig::default())?;
    let build_ms = t0.elapsed().as_secs_f64() * 1e3;
    let traj = opg_sim::record::plan(&scene, &Default::default())?;
    let step = (traj.truth.len() / frames.max(1)).max(1);
    let mut times_ms = Vec::new();
    let mut labelled = 0usize;
    for pose in traj.truth.iter().step_by(step).take(frames) {
        let pose = world_from_camera(pose, &cfg.mount);
        let t = Instant::now();
        let frame = renderer.render(&pose, &cfg.intrinsics)?;
        times_ms.push(t.elapsed().as_secs_f64() * 1e3);
        labelled += frame
            .labels
            .iter()
            .filter(|l| **l != BACKGROUND_LABEL)
            .count();
    }
    times_ms.sort_by(f64::total_cmp);
    let k = &cfg.intrinsics;
    println!(
        "{}: BVH build {build_ms:.2} ms; {} frames of {}×{} px on {} threads: median {:.1} ms, \
         min {:.1} ms, max {:.1} ms; {labelled} object pixels",
        scene.name,
        times_ms.len(),
        k.width,
        k.height,
        rayon::current_num_threads(),
        times_ms
            .get(times_ms.len() / 2)
            .copied()
            .unwrap_or(f64::NAN),
        times_ms.first().copied().unwrap_or(f64::NAN),
        times_ms.last().copied().unwrap_or(f64::NAN),
    );
    Ok(())
}
