//! Maps simulated recordings and reports precision / recall of the fused objects against the
//! scene's ground truth (a measurement for choosing `MapperConfig`'s thresholds).
//!
//! ```text
//! cargo run --release -p opg-core --example map_quality -- SCENE.scene.json REC.mcap [...pairs]
//!     [--overlap 0.25] [--cosine 0.75] [--min-detections 2] [--voxel 0.025] [--verbose]
//! ```
//!
//! Ground truth = scene objects named by `truth_object_ids` in at least `min_detections`
//! segments (objects never seen cannot be mapped). A fused object matches a truth object when
//! its label equals the category and its centroid is within 0.5 m, one-to-one, greedy by
//! distance. (The mapper itself never reads `truth_object_ids`.)

use std::collections::BTreeMap;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use opg_core::mapping::MapperConfig;
use opg_core::recording::read_recording;

struct Truth {
    category: String,
    center: [f64; 3],
}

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
            Ok(args.remove(0).parse()?)
        };
        match a.as_str() {
            "--overlap" => cfg.overlap_threshold = val()?,
            "--cosine" => cfg.cosine_threshold = val()?,
            "--min-detections" => cfg.min_detections = val()? as u32,
            "--voxel" => cfg.voxel_size_m = val()?,
            "--min-points" => cfg.min_segment_points = val()? as usize,
            "--post-every" => cfg.post_merge_every_frames = val()? as u32,
            "--verbose" => verbose = true,
            "--delta" => cfg.overlap_radius_m = Some(val()?),
            "--norm-max" => cfg.overlap_norm = opg_core::mapping::OverlapNorm::Max,
            _ => files.push(a),
        }
    }
    if files.is_empty() || files.len() % 2 != 0 {
        bail!("usage: map_quality SCENE.scene.json REC.mcap [SCENE REC ...] [options]");
    }
    let (mut sum_p, mut sum_r) = (0.0, 0.0);
    for pair in files.chunks(2) {
        let scene: serde_json::Value = serde_json::from_slice(
            &std::fs::read(&pair[0]).with_context(|| format!("reading {}", pair[0]))?,
        )?;
        let mut truth: BTreeMap<u32, Truth> = BTreeMap::new();
        for o in scene["objects"]
            .as_array()
            .context("scene has no objects")?
        {
            let c = &o["center"];
            truth.insert(
                o["id"].as_u64().context("object id")? as u32,
                Truth {
                    category: o["category"].as_str().context("category")?.to_string(),
                    center: [
                        c[0].as_f64().unwrap_or(0.0),
                        c[1].as_f64().unwrap_or(0.0),
                        c[2].as_f64().unwrap_or(0.0),
                    ],
                },
            );
        }
        let rec = read_recording(std::path::Path::new(&pair[1]))
            .with_context(|| format!("reading {}", pair[1]))?;
        let mut seen: BTreeMap<u32, u32> = BTreeMap::new();
        let mut segments = 0usize;
        for f in &rec.frames {
            segments += f.segments.len();
            for s in &f.segments {
                for t in &s.truth_object_ids {
                    *seen.entry(*t).or_default() += 1;
                }
            }
        }
        let t0 = Instant::now();
        let mut mapper = opg_core::mapping::Mapper::new(cfg.clone())?;
        for f in &rec.frames {
            mapper.add_frame(f)?;
        }
        let map = mapper.finish(None)?;
        let dt = t0.elapsed().as_secs_f64();
        let gt: Vec<u32> = seen
            .iter()
            .filter(|(_, n)| **n >= cfg.min_detections)
            .map(|(t, _)| *t)
            .filter(|t| truth.contains_key(t))
            .collect();
        // Greedy one-to-one matching by distance.
        let mut pairs = Vec::new();
        for (oi, o) in map.objects.iter().enumerate() {
            for &t in &gt {
                let tr = &truth[&t];
                if tr.category != o.label {
                    continue;
                }
                let d = (0..3)
                    .map(|a| (o.centroid[a] - tr.center[a]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                if d <= 0.5 {
                    pairs.push((d, oi, t));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut used_o = vec![false; map.objects.len()];
        let mut used_t: BTreeMap<u32, bool> = BTreeMap::new();
        let mut matched = 0usize;
        for (_, oi, t) in pairs {
            if used_o[oi] || used_t.contains_key(&t) {
                continue;
            }
            used_o[oi] = true;
            used_t.insert(t, true);
            matched += 1;
        }
        let p = matched as f64 / map.objects.len().max(1) as f64;
        let r = matched as f64 / gt.len().max(1) as f64;
        sum_p += p;
        sum_r += r;
        println!(
            "{}: frames {} segments {} ({:.0} seg/s) | truth {} fused {} matched {} | P {:.3} R {:.3} | merges {} post {} rejected {} dropped {}",
            pair[1],
            rec.frames.len(),
            segments,
            segments as f64 / dt,
            gt.len(),
            map.objects.len(),
            matched,
            p,
            r,
            map.stats.merges,
            map.stats.post_merges,
            map.stats.segments_rejected,
            map.stats.dropped_few_detections
        );
        if verbose {
            for &t in &gt {
                if !used_t.contains_key(&t) {
                    let tr = &truth[&t];
                    let near: Vec<String> = map
                        .objects
                        .iter()
                        .filter(|o| {
                            (0..3)
                                .map(|a| (o.centroid[a] - tr.center[a]).powi(2))
                                .sum::<f64>()
                                .sqrt()
                                < 1.0
                        })
                        .map(|o| {
                            let d = (0..3)
                                .map(|a| (o.centroid[a] - tr.center[a]).powi(2))
                                .sum::<f64>()
                                .sqrt();
                            format!("{}@{:.2}m/{}det", o.label, d, o.detection_count)
                        })
                        .collect();
                    println!(
                        "  missed truth {t} {} (seen in {} segments) near: {near:?}",
                        tr.category, seen[&t]
                    );
                }
            }
            for (oi, o) in map.objects.iter().enumerate() {
                if !used_o[oi] {
                    println!(
                        "  unmatched fused {} {} at {:.2?} ({} det, {} pts)",
                        o.id,
                        o.label,
                        o.centroid,
                        o.detection_count,
                        o.points.len()
                    );
                }
            }
        }
    }
    let k = (files.len() / 2) as f64;
    println!("mean P {:.3} mean R {:.3}", sum_p / k, sum_r / k);
    Ok(())
}
