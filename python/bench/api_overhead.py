"""What the Python API costs over the Rust calls it wraps (issue 16, item 11), in one run.

    cargo build --release -p opg-py --example api_baseline
    .venv/bin/python python/bench/api_overhead.py [--frames 2000] [--repeat 3] [--json OUT]

Two workloads, each timed on both sides on the same input, medians of ``--repeat`` runs:

- **Mapping** — the mapping benchmark's stream (``opg bench``'s ``mapping.*``: 30 segments of
  500 points a frame, 384-d features; written as a recording by ``api_baseline write-stream``):
  - ``read+map``: Python ``mapper.add_frames(opg.read_recording(p))`` + ``finish`` against Rust
    ``opg_core::pipeline::map_recording`` (what ``opg map`` does before it writes);
  - ``map``: the frames already in memory (Python: the dicts ``read_recording`` gave; Rust: the
    decoded ``Frame`` s) fed to the mapper with ``add_frames`` (batches of 128, as ``opg map``),
    and one by one with ``add_frame`` (the mapper cannot overlap frames then).
  The fused maps must be the same bytes (checked).
- **Load + query** — ``opg.Graph.load(p).query(text)`` against ``ObjectPathGraph::load`` +
  ``QueryIndex::new`` + query (what ``opg query`` does, the phrase table's encoder made per
  call), and against the same with the encoder made once (the Python module keeps one per
  process: the like-for-like figure), on the fixture graph and on the graph-load benchmark's
  1 500-object graph.

A benchmark, not a test: the machines are shared and noisy, so quote the ratios of one run.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import opg

REPO = Path(__file__).resolve().parents[2]


def run_baseline(exe: Path, *args: str) -> dict[str, Any]:
    out = subprocess.run([str(exe), *args], check=True, capture_output=True, text=True).stdout
    return json.loads(out) if out.strip() else {}


def median_of(repeat: int, f: Callable[[], Any]) -> tuple[float, Any]:
    times, value = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        value = f()
        times.append(time.perf_counter() - t)
    return statistics.median(times), value


def feed(mapper: Any, frames: Any) -> None:
    for f in frames:
        mapper.add_frame(
            f["world_from_camera"],
            f["segments"],
            stamp_ns=f["stamp_ns"],
            world_from_base=f["world_from_base"],
            structure_points=f["structure_points"],
        )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", type=Path, default=REPO / "target/release/examples/api_baseline")
    ap.add_argument("--frames", type=int, default=2000, help="frames of the mapping stream")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--query-repeat", type=int, default=20)
    ap.add_argument("--json", type=Path, help="also write the figures here")
    a = ap.parse_args()
    if not a.baseline.exists():
        print(f"error: {a.baseline} does not exist: cargo build --release -p opg-py --example api_baseline",
              file=sys.stderr)
        return 2
    report: dict[str, Any] = {"cores": os.cpu_count(), "opg": opg.__version__}
    with tempfile.TemporaryDirectory() as tmp:
        stream = Path(tmp) / "stream.mcap"
        rust_fused = Path(tmp) / "rust.fused"
        run_baseline(a.baseline, "write-stream", "--frames", str(a.frames), "-o", str(stream))
        rust = run_baseline(a.baseline, "map", str(stream), "--repeat", str(a.repeat), "-o", str(rust_fused))

        def read_map() -> Any:
            m = opg.Mapper()
            m.add_frames(opg.read_recording(stream))
            return m.finish(source="synthetic mapping stream")

        py_read_map_s, fused = median_of(a.repeat, read_map)
        same = fused.to_bytes() == rust_fused.read_bytes()
        frames = list(opg.read_recording(stream))

        def map_only() -> Any:
            m = opg.Mapper()
            m.add_frames(frames)
            return m.finish(source="synthetic mapping stream")

        def map_frame_by_frame() -> Any:
            m = opg.Mapper()
            feed(m, frames)
            return m.finish(source="synthetic mapping stream")

        py_map_s, _ = median_of(a.repeat, map_only)
        py_each_s, by_frame = median_of(a.repeat, map_frame_by_frame)
        same = same and by_frame.to_bytes() == rust_fused.read_bytes()
        del frames
        report["mapping"] = {
            "frames": rust["frames"],
            "segments": rust["segments"],
            "rust_read_map_s": rust["read_map_s"],
            "python_read_map_s": py_read_map_s,
            "read_map_ratio": py_read_map_s / rust["read_map_s"],
            "rust_map_s": rust["map_s"],
            "python_map_s": py_map_s,
            "map_ratio": py_map_s / rust["map_s"],
            "python_add_frame_each_s": py_each_s,
            "add_frame_each_ratio": py_each_s / rust["map_s"],
            "same_bytes": same,
        }

        big = Path(tmp) / "synthetic1500.opg"
        run_baseline(a.baseline, "write-graph", "--objects", "1500", "-o", str(big))
        report["query"] = []
        for graph, text in [
            (REPO / "fixtures/example.opg", "the vase on the tv stand in the living room"),
            (big, "the mug on the table"),
        ]:
            r = run_baseline(a.baseline, "query", str(graph), text, "--repeat", str(a.query_repeat))
            py_s, hits = median_of(a.query_repeat, lambda: opg.Graph.load(graph).query(text))
            report["query"].append({
                "graph": graph.name,
                "text": text,
                "rust_load_query_ms": r["load_query_ms"],
                "python_load_query_ms": py_s * 1e3,
                "ratio": py_s * 1e3 / r["load_query_ms"],
                "rust_load_query_shared_encoder_ms": r["load_query_shared_encoder_ms"],
                "ratio_shared_encoder": py_s * 1e3 / r["load_query_shared_encoder_ms"],
                "rust_matches": r["matches"],
                "python_matches": len(hits),
            })

    m = report["mapping"]
    print(f"cores {report['cores']}; mapping stream: {m['frames']} frames, {m['segments']} segments")
    print(f"  read+map   Rust {m['rust_read_map_s']:.3f} s   Python {m['python_read_map_s']:.3f} s   "
          f"ratio {m['read_map_ratio']:.3f}")
    print(f"  map only   Rust {m['rust_map_s']:.3f} s   Python {m['python_map_s']:.3f} s   "
          f"ratio {m['map_ratio']:.3f}")
    print(f"  add_frame one by one   Python {m['python_add_frame_each_s']:.3f} s   "
          f"ratio {m['add_frame_each_ratio']:.3f} (to Rust map only)")
    print(f"  same fused bytes: {m['same_bytes']}")
    for q in report["query"]:
        print(f"load+query {q['graph']}: Rust {q['rust_load_query_ms']:.3f} ms "
              f"(encoder made once: {q['rust_load_query_shared_encoder_ms']:.3f} ms)   "
              f"Python {q['python_load_query_ms']:.3f} ms   ratio {q['ratio']:.3f} "
              f"({q['ratio_shared_encoder']:.3f})")
    if a.json:
        a.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0 if m["same_bytes"] else 1


if __name__ == "__main__":
    sys.exit(main())
