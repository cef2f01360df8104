//! Maps simulated recordings with a chosen `MapperConfig` and reports the fused objects'
//! precision and recall against the scenes' ground truth — the measurement for choosing the
//! mapper's thresholds. The score is `opg eval`'s ([`opg_eval::mapping_score`]): truth objects
//! seen in at least `min_detections` segments (by the recording's truth channel), compared in
//! the odometry frame (the world-frame figures beside it), category + centroid within 0.5 m,
//! one-to-one.
//!
//! ```text
//! cargo run --release -p opg-eval --example map_quality -- SCENE.scene.json REC.mcap [...pairs]
//!     [--overlap 0.25] [--cosine 0.75] [--min-detections 2] [--voxel 0.025] [--min-points N]
//!     [--post-every N] [--delta M] [--norm-max] [--verbose]
//! ```

use std::time::Instant;

use anyhow::{Context, Result, bail};
use opg_core::mapping::{MapperConfig, OverlapNorm};
use opg_eval::figure::{Covered, f3};
use opg_eval::mapping_score::score_mapping;
use opg_sim::truth::read_sim_recording;
use opg_sim::world::Scene;

fn main() -> Result<()> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut cfg = MapperConfig::default();
    let mut verbose = false;
    let mut files = Vec::new();
    while !args.is_empty() {
        let a = args.remove(0);
        let mut val = || -> Result<f64> {
            if args.is_empty() {
                bail!("{a} needs a value");
            }
            let v = args.remove(0);
            v.parse().with_context(|| format!("{a} {v}: not a number"))
        };
        match a.as_str() {
            "--overlap" => cfg.overlap_threshold = val()?,
            "--cosine" => cfg.cosine_threshold = val()?,
            "--min-detections" => cfg.min_detections = val()? as u32,
            "--voxel" => cfg.voxel_size_m = val()?,
            "--min-points" => cfg.min_segment_points = val()? as usize,
            "--post-every" => cfg.post_merge_every_frames = val()? as u32,
            "--delta" => cfg.overlap_radius_m = Some(val()?),
            "--norm-max" => cfg.overlap_norm = OverlapNorm::Max,
            "--verbose" => verbose = true,
            _ => files.push(a),
        }
    }
    if files.is_empty() || files.len() % 2 != 0 {
        bail!("usage: map_quality SCENE.scene.json REC.mcap [SCENE REC ...] [options]");
    }
    let (mut ps, mut rs) = (Vec::new(), Vec::new());
    for pair in files.chunks(2) {
        let scene = Scene::load(pair[0].as_ref())?;
        let rec = read_sim_recording(pair[1].as_ref())?;
        let frames = &rec.recording.frames;
        let segments: usize = frames.iter().map(|f| f.segments.len()).sum();
        let t0 = Instant::now();
        let map = opg_core::mapping::map_frames(frames.iter(), &cfg, None)?;
        let dt = t0.elapsed().as_secs_f64();
        let score = score_mapping(
            &scene,
            frames,
            &rec.truth,
            &map.objects,
            cfg.min_detections as usize,
            0.5,
        );
        ps.push(score.precision);
        rs.push(score.recall);
        println!(
            "{}: frames {} segments {} ({:.0} seg/s) | truth {} fused {} matched {} | P {} R {} (world frame P {} R {}) | merges {} post {} rejected {} dropped {}",
            pair[1],
            frames.len(),
            segments,
            segments as f64 / dt,
            score.truth,
            score.predicted,
            score.matched,
            f3(score.precision),
            f3(score.recall),
            f3(score.precision_world),
            f3(score.recall_world),
            map.stats.merges,
            map.stats.post_merges,
            map.stats.segments_rejected,
            map.stats.dropped_few_detections
        );
        if verbose {
            println!("  missed truth categories: {:?}", score.missed);
            println!("  unmatched fused labels: {:?}", score.spurious);
        }
    }
    let (p, r) = (Covered::over(ps), Covered::over(rs));
    println!(
        "mean P {} mean R {} (over {} and {} of {} recordings)",
        f3(p.mean),
        f3(r.mean),
        p.scenes,
        r.scenes,
        p.of
    );
    Ok(())
}
