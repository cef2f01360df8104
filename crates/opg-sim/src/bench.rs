//! `opg bench`: figures on the workloads of docs/evaluation.md ("Performance"). Each issue adds
//! its part; today: recording a full apartment exploration.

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
}

impl BenchReport {
    /// Whether no benchmark ran.
    pub fn is_empty(&self) -> bool {
        self.record.is_none()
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
    })
}
