//! The Rust side of `python/bench/api_overhead.py` (issue 16's speed figures): the calls the
//! Python API wraps, timed in Rust on the same inputs, so that the script can put the two side
//! by side in one run.
//!
//! ```text
//! api_baseline write-stream --frames N -o STREAM.mcap   # the mapping benchmark's stream (opg bench)
//! api_baseline write-graph --objects N -o GRAPH.opg     # the graph-load benchmark's graph
//! api_baseline map STREAM.mcap [--repeat R] [-o OUT.fused]
//! api_baseline query GRAPH.opg TEXT [--repeat R]
//! ```
//!
//! `map` and `query` print one JSON object of medians over `R` runs (seconds / milliseconds):
//! - `map`: `read_map_s` — open, read and map the recording (what `opg map` does before it
//!   writes the file); `map_s` — map the frames already in memory; `frames`, `segments`.
//! - `query`: `load_query_ms` — `ObjectPathGraph::load` + parse + `QueryIndex::new` (bundled
//!   phrase table) + one query (what `opg query` does); `load_ms`; `query_ms` (index and
//!   query on the loaded graph); `load_query_shared_encoder_ms` — the same with the phrase
//!   table's encoder made once before the runs (as the Python module keeps it); `index_ms`
//!   (`QueryIndex::new` on a loaded graph) and `parse_query_ms` (parser + parse + query on a
//!   built index: Python's `graph.query` after its first call).
//!
//! `cargo run --release -p opg-py --example api_baseline -- …`

use opg_core::graph::ObjectPathGraph;
use opg_core::mapping::MapperConfig;
use opg_core::mapping::synthetic::{SyntheticConfig, synthetic_stream};
use opg_core::query::{EnglishParser, QueryIndex, QueryOptions, VocabularyEncoder};
use opg_core::recording::{RecordingMeta, RecordingReader, WriteOptions, write_recording_file};
use std::path::{Path, PathBuf};
use std::time::Instant;

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The value after `--name`, if given.
fn option(args: &[String], name: &str) -> Result<Option<String>> {
    match args.iter().position(|a| a == name) {
        None => Ok(None),
        Some(i) => args
            .get(i + 1)
            .cloned()
            .map(Some)
            .ok_or_else(|| format!("{name} needs a value").into()),
    }
}

fn number(args: &[String], name: &str, default: usize) -> Result<usize> {
    Ok(match option(args, name)? {
        None => default,
        Some(v) => v.parse().map_err(|e| format!("{name} {v:?}: {e}"))?,
    })
}

fn out(args: &[String]) -> Result<PathBuf> {
    Ok(PathBuf::from(
        option(args, "-o")?.ok_or("-o FILE is required")?,
    ))
}

fn write_stream(args: &[String]) -> Result<()> {
    let frames = number(args, "--frames", 2000)?;
    let cfg = SyntheticConfig {
        frames,
        ..SyntheticConfig::default()
    };
    let (stream, _) = synthetic_stream(&cfg);
    let meta = RecordingMeta {
        scene: "synthetic mapping stream".into(),
        seed: cfg.seed,
        feature_dim: cfg.feature_dim as u32,
        sensor_config_json: "{}".into(),
        generator: "opg-py example api_baseline".into(),
    };
    write_recording_file(&out(args)?, &meta, stream, &WriteOptions::default())?;
    Ok(())
}

fn write_graph(args: &[String]) -> Result<()> {
    let n = number(args, "--objects", 1500)?;
    opg_core::graph::example::synthetic_graph(n, 512, 7).save(&out(args)?)?;
    Ok(())
}

fn map(args: &[String]) -> Result<()> {
    let path = Path::new(args.first().ok_or("map STREAM.mcap")?);
    let repeat = number(args, "--repeat", 3)?.max(1);
    let cfg = MapperConfig::default();
    let (mut read_map, mut in_memory) = (Vec::new(), Vec::new());
    let mut fused = None;
    let (mut frames, mut segments) = (0, 0);
    for _ in 0..repeat {
        let t = Instant::now();
        let f = opg_core::pipeline::map_recording(path, &cfg, &mut |_| {})?;
        read_map.push(t.elapsed().as_secs_f64());
        fused = Some(f);
        let stream = RecordingReader::open(path)?.collect::<std::result::Result<Vec<_>, _>>()?;
        frames = stream.len();
        segments = stream.iter().map(|f| f.segments.len()).sum();
        let t = Instant::now();
        let result = opg_core::mapping::map_frames(stream.iter(), &cfg, None)?;
        in_memory.push(t.elapsed().as_secs_f64());
        drop(result);
    }
    if let (Some(o), Some(f)) = (option(args, "-o")?, fused) {
        f.save(Path::new(&o))?;
    }
    println!(
        "{}",
        serde_json::json!({
            "read_map_s": median(read_map),
            "map_s": median(in_memory),
            "frames": frames,
            "segments": segments,
            "repeat": repeat,
        })
    );
    Ok(())
}

fn query(args: &[String]) -> Result<()> {
    let path = Path::new(args.first().ok_or("query GRAPH.opg TEXT")?);
    let text = args.get(1).ok_or("query GRAPH.opg TEXT")?;
    let repeat = number(args, "--repeat", 20)?.max(1);
    let (mut total, mut load, mut query) = (Vec::new(), Vec::new(), Vec::new());
    let mut shared = Vec::new();
    let mut matches = 0;
    // As a long-lived process (the Python module) does: the phrase table's encoder made once.
    let encoder = VocabularyEncoder::new(opg_core::query::bundled::minilm().clone());
    for _ in 0..repeat {
        let t0 = Instant::now();
        {
            let g = ObjectPathGraph::load(path)?;
            let parser = EnglishParser::with_room_words(g.scene.rooms.iter().map(|r| &r.label));
            let index = QueryIndex::new(&g.scene, &encoder)?;
            index.query(&parser.parse_english(text)?, &QueryOptions::default())?;
        } // Freed inside the timing, as the Python call frees its graph.
        shared.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    // The query alone on an index built once (Python: `graph.query` after the first call).
    let mut cached = Vec::new();
    let mut first = Vec::new();
    {
        let g = ObjectPathGraph::load(path)?;
        for _ in 0..repeat {
            let t0 = Instant::now();
            let index = QueryIndex::new(&g.scene, &encoder)?;
            first.push(t0.elapsed().as_secs_f64() * 1e3);
            let t0 = Instant::now();
            let parser = EnglishParser::with_room_words(g.scene.rooms.iter().map(|r| &r.label));
            index.query(&parser.parse_english(text)?, &QueryOptions::default())?;
            cached.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    for _ in 0..repeat {
        let t0 = Instant::now();
        let t1;
        {
            let g = ObjectPathGraph::load(path)?;
            t1 = Instant::now();
            let parser = EnglishParser::with_room_words(g.scene.rooms.iter().map(|r| &r.label));
            let encoder = VocabularyEncoder::new(opg_core::query::bundled::minilm().clone());
            let index = QueryIndex::new(&g.scene, &encoder)?;
            let answer = index.query(&parser.parse_english(text)?, &QueryOptions::default())?;
            matches = answer.matches.len();
        }
        let t2 = Instant::now();
        total.push((t2 - t0).as_secs_f64() * 1e3);
        load.push((t1 - t0).as_secs_f64() * 1e3);
        query.push((t2 - t1).as_secs_f64() * 1e3);
    }
    println!(
        "{}",
        serde_json::json!({
            "load_query_ms": median(total),
            "load_query_shared_encoder_ms": median(shared),
            "index_ms": median(first),
            "parse_query_ms": median(cached),
            "load_ms": median(load),
            "query_ms": median(query),
            "matches": matches,
            "repeat": repeat,
        })
    );
    Ok(())
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let rest = args.get(1..).unwrap_or_default();
    match args.first().map(String::as_str) {
        Some("write-stream") => write_stream(rest),
        Some("write-graph") => write_graph(rest),
        Some("map") => map(rest),
        Some("query") => query(rest),
        _ => Err(
            "usage: api_baseline write-stream|write-graph|map|query … (see the file's docs)".into(),
        ),
    }
}
