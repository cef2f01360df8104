//! Mapper throughput on the synthetic stream (design.md §4.1): 100 boxes in a 10 × 8 m flat,
//! 30 segments per frame of 500 points, 384-d features at cosine 0.95 to their object's.
//! `OPG_BENCH_FRAMES` sets the stream's length (default 2000, evaluation.md's workload).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use opg_core::mapping::synthetic::{SyntheticConfig, synthetic_stream};
use opg_core::mapping::{Mapper, MapperConfig, map_frames};

fn bench(c: &mut Criterion) {
    let frames_n: usize = std::env::var("OPG_BENCH_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000);
    let (frames, _) = synthetic_stream(&SyntheticConfig {
        frames: frames_n,
        ..SyntheticConfig::default()
    });
    let segments: usize = frames.iter().map(|f| f.segments.len()).sum();
    // One timed run of the batch API, printed with the workload (criterion's figures follow).
    // The process's CPU time (all threads) is printed too where the OS gives it: on a shared
    // machine it varies less than the wall time.
    let cpu0 = process_cpu_s();
    let t0 = std::time::Instant::now();
    let r = map_frames(&frames, &MapperConfig::default(), None).expect("map");
    let dt = t0.elapsed().as_secs_f64();
    let cpu = match (cpu0, process_cpu_s()) {
        (Some(a), Some(b)) => format!(
            "; CPU {:.2} s = {:.1} µs/segment",
            b - a,
            (b - a) * 1e6 / segments as f64
        ),
        _ => String::new(),
    };
    eprintln!(
        "{segments} segments in {dt:.3} s = {:.0} segments/s on {} threads; {} objects{cpu}",
        segments as f64 / dt,
        rayon::current_num_threads(),
        r.objects.len()
    );
    let mut g = c.benchmark_group("mapping");
    g.sample_size(10);
    g.throughput(Throughput::Elements(segments as u64));
    g.bench_function("synthetic_stream_batch", |b| {
        b.iter(|| map_frames(&frames, &MapperConfig::default(), None).expect("map"))
    });
    // The online API, a frame at a time (what `opg map` streaming a recording does).
    g.bench_function("synthetic_stream", |b| {
        b.iter(|| {
            let mut m = Mapper::new(MapperConfig::default()).expect("config");
            for f in &frames {
                m.add_frame(f).expect("frame");
            }
            m.finish(None).expect("no hook")
        })
    });
    g.finish();
}

/// User + system CPU seconds of this process, all threads (Linux `/proc/self/stat`; `None`
/// elsewhere).
fn process_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    // USER_HZ is 100 on every Linux configuration in use.
    Some(ticks / 100.0)
}

criterion_group!(benches, bench);
criterion_main!(benches);
