//! `opg bench`: figures on the workloads of docs/evaluation.md ("Performance"). Each issue adds
//! its part; today: recording a full apartment exploration, and mapping it.

use crate::record::{RecordConfig, record_scene};
use crate::world::generate::{GenerateConfig, generate_apartment};
use opg_core::recording::WriteOptions;
use serde::Serialize;
use std::time::Instant;

/// Figures of `opg world record` on a full apartment exploration.
#[derive(Clone, Debug, Serialize)]
pub struct RecordBench {
    /// Seconds to plan, simulate and write the whole recording.
    pub apartment_s: f64,
    /// Frames recorded.
    pub frames: u64,
    /// Frames per second.
    pub frames_per_s: f64,
    /// Segments recorded.
    pub segments: u64,
    /// Segment points recorded.
    pub points: u64,
    /// Size of the file (MB).
    pub file_mb: f64,
}

/// Figures of the mapper (`opg map`) on a full-length simulated apartment recording.
#[derive(Clone, Debug, Serialize)]
pub struct MappingBench {
    /// Segments fused per second (mapping only; the frames are in memory).
    pub segments_per_s: f64,
    /// Seconds to map the whole recording.
    pub seconds: f64,
    /// Frames in the recording.
    pub frames: u64,
    /// Segments in the recording.
    pub segments: u64,
    /// Mean points per segment.
    pub points_per_segment: f64,
    /// Mean segments per frame.
    pub segments_per_frame: f64,
    /// Objects fused.
    pub objects: u64,
}

/// Figures of the object-scene-graph build (`opg_core::scene_graph::build_scene_graph`) on
/// the benchmark apartment's map.
#[derive(Clone, Debug, Serialize)]
pub struct SceneGraphBench {
    /// Milliseconds per build (median of 5; the map is in memory).
    pub apartment_ms: f64,
    /// Occupancy-grid cells.
    pub cells: u64,
    /// Rooms found.
    pub rooms: u64,
    /// Objects in the graph.
    pub objects: u64,
    /// Relations labelled.
    pub relations: u64,
}

/// The benchmark report (`opg bench --json`).
#[derive(Clone, Debug, Serialize)]
pub struct BenchReport {
    /// Cores available to this process.
    pub cores: usize,
    /// rayon worker threads.
    pub threads: usize,
    /// Whether the quick (smaller) workloads ran.
    pub quick: bool,
    /// Recording.
    pub record: Option<RecordBench>,
    /// Mapping.
    pub mapping: Option<MappingBench>,
    /// Scene-graph build.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scene_graph: Option<SceneGraphBench>,
    /// Node localisation on synthetic descriptor indexes (design.md §4.4).
    pub localize: Option<opg_retrieve::bench::LocalizeFigures>,
    /// One servo-law step (design.md §4.5).
    pub servo: Option<ServoBench>,
}

/// Figures of the servo law.
#[derive(Clone, Debug, Serialize)]
pub struct ServoBench {
    /// Microseconds per `servo_step` with 32 keypoints of 384-d features (median of batches).
    pub step_us: f64,
    /// Keypoints in the workload.
    pub keypoints: usize,
}

impl BenchReport {
    /// Whether no benchmark ran.
    pub fn is_empty(&self) -> bool {
        self.record.is_none()
            && self.mapping.is_none()
            && self.scene_graph.is_none()
            && self.localize.is_none()
            && self.servo.is_none()
    }

    /// A table.
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "opg bench — {} cores, {} threads{}\n",
            self.cores,
            self.threads,
            if self.quick { " (quick)" } else { "" }
        );
        s.push_str(&format!(
            "{:<28} {:>12}  {}\n",
            "figure", "value", "workload"
        ));
        if let Some(r) = &self.record {
            s.push_str(&format!(
                "{:<28} {:>12.3}  {} frames, {} segments, {} points, {:.0} MB\n",
                "record.apartment_s", r.apartment_s, r.frames, r.segments, r.points, r.file_mb
            ));
            s.push_str(&format!(
                "{:<28} {:>12.0}\n",
                "record.frames_per_s", r.frames_per_s
            ));
        }
        if let Some(m) = &self.mapping {
            s.push_str(&format!(
                "{:<28} {:>12.0}  {} frames, {} segments ({:.1}/frame, {:.0} points each) → {} objects in {:.2} s\n",
                "mapping.segments_per_s",
                m.segments_per_s,
                m.frames,
                m.segments,
                m.segments_per_frame,
                m.points_per_segment,
                m.objects,
                m.seconds
            ));
        }
        if let Some(g) = &self.scene_graph {
            s.push_str(&format!(
                "{:<28} {:>12.1}  {} cells → {} rooms, {} objects, {} relations\n",
                "scene_graph.apartment_ms",
                g.apartment_ms,
                g.cells,
                g.rooms,
                g.objects,
                g.relations
            ));
        }
        if let Some(l) = &self.localize {
            s.push_str(&format!(
                "{:<28} {:>12.3}  synthetic descriptors, top 5 (median query)\n",
                "localize.nodes_10k_ms", l.nodes_10k_ms
            ));
            s.push_str(&format!(
                "{:<28} {:>12.3}  synthetic descriptors, top 5 (median query); R@1 {:.3}\n",
                "localize.nodes_100k_ms", l.nodes_100k_ms, l.synthetic_r1_100k
            ));
            s.push_str(&format!(
                "{:<28} {:>12}  descriptor + prefilter vector\n",
                "localize.bytes_per_node", l.bytes_per_node
            ));
        }
        if let Some(v) = &self.servo {
            s.push_str(&format!(
                "{:<28} {:>12.2}  {} keypoints\n",
                "servo.step_us", v.step_us, v.keypoints
            ));
        }
        s
    }
}

/// Why a benchmark failed.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// Making the workload failed.
    #[error("bench: {0}")]
    Workload(String),
}

/// The apartment the benchmarks use: 10 rooms, about 2 000 frames of exploration.
pub const BENCH_SEED: u64 = 4;

/// Runs every benchmark.
pub fn run(quick: bool, progress: &(dyn Fn(u64, u64) + Sync)) -> Result<BenchReport, BenchError> {
    let scene = generate_apartment(
        BENCH_SEED,
        &GenerateConfig {
            rooms: Some(10),
            ..Default::default()
        },
    )
    .map_err(|e| BenchError::Workload(e.to_string()))?;
    let dir =
        tempfile::tempdir().map_err(|e| BenchError::Workload(format!("temporary folder: {e}")))?;
    let path = dir.path().join("bench.mcap");
    let cfg = RecordConfig {
        max_frames: quick.then_some(200),
        ..Default::default()
    };
    let t0 = Instant::now();
    let out = record_scene(&scene, &cfg, &path, &WriteOptions::default(), progress)
        .map_err(|e| BenchError::Workload(e.to_string()))?;
    let s = t0.elapsed().as_secs_f64();
    let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    let mapping = bench_mapping(&scene, quick)?;
    Ok(BenchReport {
        cores: std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
        threads: rayon::current_num_threads(),
        quick,
        record: Some(RecordBench {
            apartment_s: s,
            frames: out.summary.frames,
            frames_per_s: out.summary.frames as f64 / s,
            segments: out.summary.segments,
            points: out.summary.points,
            file_mb: bytes as f64 / 1e6,
        }),
        mapping: Some(mapping),
        scene_graph: Some(bench_scene_graph(&scene, quick)?),
        // Building 100 000 synthetic descriptors takes seconds: left out of the quick run.
        localize: (!quick).then(|| opg_retrieve::bench::localize_figures(BENCH_SEED)),
        servo: Some(ServoBench {
            step_us: opg_servo::bench::step_us(),
            keypoints: opg_servo::bench::KEYPOINTS,
        }),
    })
}

/// Builds the benchmark apartment's scene graph from its map (simulated and mapped first, so
/// that only the build is timed): the median of 5 builds.
pub fn bench_scene_graph(
    scene: &crate::world::Scene,
    quick: bool,
) -> Result<SceneGraphBench, BenchError> {
    let mut frames = crate::eval::simulate_scene("bench", scene, 0)
        .map_err(|e| BenchError::Workload(e.to_string()))?;
    if quick {
        frames.truncate(200);
    }
    let map = opg_core::mapping::map_frames(
        frames.iter(),
        &opg_core::mapping::MapperConfig::default(),
        None,
    )
    .map_err(|e| BenchError::Workload(e.to_string()))?;
    let cfg = opg_core::scene_graph::SceneGraphConfig::default();
    let mut ms = Vec::new();
    let mut graph = None;
    for _ in 0..5 {
        let t0 = Instant::now();
        let g = opg_core::scene_graph::build_scene_graph(&map, &cfg)
            .map_err(|e| BenchError::Workload(e.to_string()))?;
        ms.push(t0.elapsed().as_secs_f64() * 1e3);
        graph = Some(g);
    }
    ms.sort_by(f64::total_cmp);
    let g = graph.ok_or_else(|| BenchError::Workload("no scene graph built".into()))?;
    Ok(SceneGraphBench {
        apartment_ms: ms[ms.len() / 2],
        cells: g.grid.spec.len() as u64,
        rooms: g.rooms.len() as u64,
        objects: g.objects.len() as u64,
        relations: g.relations.len() as u64,
    })
}

/// Maps the benchmark apartment's full exploration (simulated into memory first, so that only
/// the mapper is timed).
fn bench_mapping(scene: &crate::world::Scene, quick: bool) -> Result<MappingBench, BenchError> {
    let mut frames = crate::eval::simulate_scene("bench", scene, 0)
        .map_err(|e| BenchError::Workload(e.to_string()))?;
    if quick {
        frames.truncate(200);
    }
    let segments: u64 = frames.iter().map(|f| f.segments.len() as u64).sum();
    let points: u64 = frames
        .iter()
        .flat_map(|f| &f.segments)
        .map(|s| s.points_in_camera.len() as u64)
        .sum();
    let cfg = opg_core::mapping::MapperConfig::default();
    let t0 = Instant::now();
    let result = opg_core::mapping::map_frames(frames.iter(), &cfg, None)
        .map_err(|e| BenchError::Workload(e.to_string()))?;
    let seconds = t0.elapsed().as_secs_f64();
    Ok(MappingBench {
        segments_per_s: segments as f64 / seconds,
        seconds,
        frames: frames.len() as u64,
        segments,
        points_per_segment: points as f64 / segments.max(1) as f64,
        segments_per_frame: segments as f64 / frames.len().max(1) as f64,
        objects: result.objects.len() as u64,
    })
}
