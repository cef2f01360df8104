//! `opg bench`: figures on the workloads of docs/evaluation.md ("Performance"). Each issue adds
//! its part: recording, mapping, the scene-graph and graph builds, routing, loading,
//! localisation, the servo step, and the ROS 2 node's latency ([`RosLatencyBench`], measured
//! by `opg::ros_bench` over DDS: this crate only carries and prints its figures).

use opg_core::recording::WriteOptions;
use opg_sim::record::{RecordConfig, record_scene};
use opg_sim::world::generate::{GenerateConfig, generate_apartment};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// One case of `opg bench` (`--only`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BenchCase {
    /// `record.*`.
    Record,
    /// `mapping.*`.
    Mapping,
    /// `scene_graph.*` (maps the apartment first, reported as `mapping.*` too).
    SceneGraph,
    /// `build.*` (maps the apartment first, reported as `mapping.*` too).
    Build,
    /// `route.*`.
    Route,
    /// `load.*`.
    Load,
    /// `localize.*`.
    Localize,
    /// `servo.*`.
    Servo,
    /// `ros.*`: the ROS 2 node's latency over loopback DDS (run by the `opg` crate, which has
    /// both the simulator and the node; see [`RosLatencyBench`]).
    Ros,
}

impl BenchCase {
    /// Every case, in the table's order.
    pub const ALL: [BenchCase; 9] = [
        BenchCase::Record,
        BenchCase::Mapping,
        BenchCase::SceneGraph,
        BenchCase::Build,
        BenchCase::Route,
        BenchCase::Load,
        BenchCase::Localize,
        BenchCase::Servo,
        BenchCase::Ros,
    ];

    /// The case's name, as `--only` takes it and as the JSON key.
    pub fn name(self) -> &'static str {
        match self {
            BenchCase::Record => "record",
            BenchCase::Mapping => "mapping",
            BenchCase::SceneGraph => "scene_graph",
            BenchCase::Build => "build",
            BenchCase::Route => "route",
            BenchCase::Load => "load",
            BenchCase::Localize => "localize",
            BenchCase::Servo => "servo",
            BenchCase::Ros => "ros",
        }
    }

    /// The case named `name`.
    ///
    /// # Errors
    /// An unknown name ([`BenchError::UnknownCase`] lists the known ones).
    pub fn parse(name: &str) -> Result<BenchCase, BenchError> {
        let name = name.trim();
        BenchCase::ALL
            .into_iter()
            .find(|c| c.name() == name)
            .ok_or_else(|| BenchError::UnknownCase(name.to_string()))
    }
}

/// Which cases `opg bench` runs.
#[derive(Clone, Debug, Default)]
pub struct BenchOptions {
    /// Smaller workloads (figures not comparable to the targets). Leaves out `localize` and
    /// `ros` unless `only` names them.
    pub quick: bool,
    /// Only these cases (empty: all, less what `quick` leaves out).
    pub only: Vec<BenchCase>,
}

impl BenchOptions {
    /// Whether `case` runs.
    pub fn wants(&self, case: BenchCase) -> bool {
        if self.only.is_empty() {
            !(self.quick && matches!(case, BenchCase::Localize | BenchCase::Ros))
        } else {
            self.only.contains(&case)
        }
    }
}

/// The ROS 2 node's latency (issue 17, item 6; docs/ros.md, "Latency"): a detections message
/// published by a driver participant → the `cmd_vel` that answers it (matched by stamp),
/// received by the driver, over loopback DDS; the node (`opg ros run`) is its own process.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RosLatencyBench {
    /// Detections messages measured (answered + lost), after the warm-up.
    pub messages: u64,
    /// Messages sent first and not measured (discovery, caches, the first localisation).
    pub warmup: u64,
    /// Messages answered by their command within the reply timeout.
    pub answered: u64,
    /// Messages whose command did not come within `reply_timeout_ms` while the node drove.
    pub lost: u64,
    /// Messages sent just as a goal ended (the node does not answer once it has arrived or
    /// given up): not measured; the driver sent the next goal.
    pub unanswered_goal_ended: u64,
    /// Goals sent (graph nodes, one after another as each ends).
    pub goals: u64,
    /// Median latency (ms, wall clock).
    pub p50_ms: f64,
    /// 99th percentile (ms).
    pub p99_ms: f64,
    /// Largest (ms).
    pub max_ms: f64,
    /// Mean (ms).
    pub mean_ms: f64,
    /// The target on p99 (docs/evaluation.md: ≤ 5 ms on 2 cores).
    pub target_p99_ms: f64,
    /// Whether p99 met the target on this machine (a figure, never a test).
    pub meets_target: bool,
    /// The node process's CPU time (user + system, all its threads: executor, DDS, watchdog)
    /// per detections message over the measured window (µs).
    pub node_cpu_us_per_step: f64,
    /// The driver process's CPU time per message (simulator, sensing, the in-process core
    /// below, its DDS participant), µs.
    pub driver_cpu_us_per_step: f64,
    /// `NodeCore::on_detections` alone, in-process on the same messages: median (µs).
    pub core_step_us: f64,
    /// … its 99th percentile (µs).
    pub core_step_p99_us: f64,
    /// … steps timed (those where the in-process core was driving).
    pub core_steps: u64,
    /// How long the driver waits for each command (ms).
    pub reply_timeout_ms: f64,
    /// Messages the node dropped as bad (its own count; 0 expected).
    pub node_dropped: u64,
    /// Wall time of the measured window (s).
    pub wall_s: f64,
    /// Mean detections per message (each with a feature of the graph's dimension).
    pub detections_per_message: f64,
    /// The machine's 1-minute load average when the window began and ended
    /// (`/proc/loadavg`; `None` where unreadable): other work on the cores shows in the tail.
    pub load_average: Option<[f64; 2]>,
    /// Cores available to the bench.
    pub cores: usize,
    /// How the figure was taken: processes, clock, network.
    pub setup: String,
}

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

/// Figures of the mapper (`opg map`): on evaluation.md's workload (the synthetic stream of
/// `opg_core::mapping::synthetic`: 30 segments of 500 points per frame, 100 boxes, 384-d
/// features; 2000 frames, 200 with `--quick`), and on the simulated benchmark apartment's
/// recording (lighter: a few segments per frame).
#[derive(Clone, Debug, Serialize)]
pub struct MappingBench {
    /// Segments fused per second on the synthetic stream (mapping only; the frames are in
    /// memory).
    pub segments_per_s: f64,
    /// Seconds to map the synthetic stream.
    pub seconds: f64,
    /// Frames in the synthetic stream.
    pub frames: u64,
    /// Segments in the synthetic stream.
    pub segments: u64,
    /// Mean points per segment (synthetic stream).
    pub points_per_segment: f64,
    /// Mean segments per frame (synthetic stream).
    pub segments_per_frame: f64,
    /// Objects fused from the synthetic stream.
    pub objects: u64,
    /// Segments fused per second on the apartment recording.
    pub apartment_segments_per_s: f64,
    /// Seconds to map the apartment recording.
    pub apartment_seconds: f64,
    /// Frames in the apartment recording.
    pub apartment_frames: u64,
    /// Segments in the apartment recording.
    pub apartment_segments: u64,
    /// Mean points per segment (apartment).
    pub apartment_points_per_segment: f64,
    /// Objects fused from the apartment recording.
    pub apartment_objects: u64,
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

/// Figures of the graph build (`opg build` after mapping: scene graph + path graph).
#[derive(Clone, Debug, Serialize)]
pub struct BuildBench {
    /// Seconds to build the benchmark apartment's graph from its map (median of 3).
    pub apartment_s: f64,
    /// Seconds to build a 60-room office floor's graph from its map (median of 3; not in the
    /// quick run).
    pub office_s: Option<f64>,
    /// Navigation nodes of the apartment's graph.
    pub apartment_nodes: u64,
    /// Navigation nodes of the office's graph.
    pub office_nodes: Option<u64>,
    /// Rooms found in the office.
    pub office_rooms: Option<u64>,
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
    /// Routing.
    pub route: Option<RouteBench>,
    /// Graph file loading.
    pub load: Option<LoadBench>,
    /// Scene-graph build.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scene_graph: Option<SceneGraphBench>,
    /// Graph build (scene graph + path graph).
    pub build: Option<BuildBench>,
    /// Node localisation on synthetic descriptor indexes (design.md §4.4).
    pub localize: Option<opg_retrieve::bench::LocalizeFigures>,
    /// One servo-law step (design.md §4.5).
    pub servo: Option<ServoBench>,
    /// The ROS 2 node's latency over loopback DDS (filled in by `opg::ros_bench`).
    pub ros: Option<RosLatencyBench>,
    /// Why `ros` was not measured, when it was asked for and could not be.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ros_skipped: Option<String>,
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
            && self.build.is_none()
            && self.localize.is_none()
            && self.servo.is_none()
            && self.route.is_none()
            && self.load.is_none()
            && self.ros.is_none()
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
                "{:<28} {:>12.0}  synthetic stream: {} frames, {} segments ({:.1}/frame, {:.0} points each), 100 boxes → {} objects in {:.2} s\n",
                "mapping.segments_per_s",
                m.segments_per_s,
                m.frames,
                m.segments,
                m.segments_per_frame,
                m.points_per_segment,
                m.objects,
                m.seconds
            ));
            s.push_str(&format!(
                // The key is 4 characters wider than the name column: the value column narrows.
                "{:<32} {:>8.0}  apartment recording: {} frames, {} segments ({:.0} points each) → {} objects in {:.2} s\n",
                "mapping.apartment_segments_per_s",
                m.apartment_segments_per_s,
                m.apartment_frames,
                m.apartment_segments,
                m.apartment_points_per_segment,
                m.apartment_objects,
                m.apartment_seconds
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
        if let Some(b) = &self.build {
            s.push_str(&format!(
                "{:<28} {:>12.3}  scene graph + path graph from the map, {} nav nodes\n",
                "build.apartment_s", b.apartment_s, b.apartment_nodes
            ));
            if let (Some(o), Some(n), Some(r)) = (b.office_s, b.office_nodes, b.office_rooms) {
                s.push_str(&format!(
                    "{:<28} {:>12.3}  60-room floor: {r} rooms found, {n} nav nodes\n",
                    "build.office_s", o
                ));
            }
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
        if let Some(r) = &self.route {
            s.push_str(&format!(
                "{:<28} {:>12.3}  A* corner to corner, {} nodes, {} edges, route of {} nodes ({:.1} m); Dijkstra {:.3} ms; router built in {:.1} ms\n",
                "route.nodes_100k_ms",
                r.nodes_100k_ms,
                r.nodes,
                r.edges,
                r.route_nodes,
                r.route_length_m,
                r.dijkstra_ms,
                r.build_router_ms
            ));
        }
        if let Some(l) = &self.load {
            s.push_str(&format!(
                "{:<28} {:>12.3}  {} objects × {}-d, {} nodes, {} keypoints, {:.1} MB (save {:.1} ms)\n",
                "load.objects_1500_ms",
                l.objects_1500_ms,
                l.objects,
                l.feature_dim,
                l.nodes,
                l.keypoints,
                l.file_mb,
                l.save_ms
            ));
        }
        if let Some(r) = &self.ros {
            s.push_str(&format!(
                "{:<28} {:>12.3}  detections → cmd_vel over loopback DDS: {} messages after {} warm-up, node in its own process ({})\n",
                "ros.p50_ms", r.p50_ms, r.messages, r.warmup, r.setup
            ));
            s.push_str(&format!(
                "{:<28} {:>12.3}  target ≤ {} ms on 2 cores: {} (measured on {} cores{}; {:.1} detections per message)\n",
                "ros.p99_ms",
                r.p99_ms,
                r.target_p99_ms,
                if r.meets_target { "pass" } else { "FAIL" },
                r.cores,
                r.load_average
                    .map(|[a, b]| format!(", load average {a:.1} → {b:.1}"))
                    .unwrap_or_default(),
                r.detections_per_message
            ));
            s.push_str(&format!(
                "{:<28} {:>12.3}  mean {:.3} ms; {} lost (no reply in {:.0} ms), {} unanswered as a goal ended, {} goals\n",
                "ros.max_ms",
                r.max_ms,
                r.mean_ms,
                r.lost,
                r.reply_timeout_ms,
                r.unanswered_goal_ended,
                r.goals
            ));
            s.push_str(&format!(
                "{:<28} {:>12.1}  node process CPU (all threads) per message; NodeCore::on_detections alone {:.1} µs (p99 {:.1})\n",
                "ros.node_cpu_us_per_step", r.node_cpu_us_per_step, r.core_step_us, r.core_step_p99_us
            ));
        } else if let Some(why) = &self.ros_skipped {
            s.push_str(&format!("{:<28} {:>12}  {why}\n", "ros", "skipped"));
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
    /// `--only` named a case that does not exist.
    #[error(
        "bench: no case {0:?}; the cases are record, mapping, scene_graph, build, route, load, localize, servo, ros"
    )]
    UnknownCase(String),
}

/// The apartment the benchmarks use: 10 rooms, about 2 000 frames of exploration.
pub const BENCH_SEED: u64 = 4;

/// Runs the cases of `opts` but `ros` (which the `opg` crate runs and adds: it needs the
/// simulator and the node on DDS).
///
/// # Errors
/// A workload that cannot be made.
pub fn run(
    opts: &BenchOptions,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<BenchReport, BenchError> {
    let quick = opts.quick;
    let want = |c| opts.wants(c);
    let wants_map =
        want(BenchCase::Mapping) || want(BenchCase::SceneGraph) || want(BenchCase::Build);
    let scene = if want(BenchCase::Record) || wants_map {
        Some(
            generate_apartment(
                BENCH_SEED,
                &GenerateConfig {
                    rooms: Some(10),
                    ..Default::default()
                },
            )
            .map_err(|e| BenchError::Workload(e.to_string()))?,
        )
    } else {
        None
    };
    let record = if let Some(scene) = scene.as_ref().filter(|_| want(BenchCase::Record)) {
        let dir = tempfile::tempdir()
            .map_err(|e| BenchError::Workload(format!("temporary folder: {e}")))?;
        let path = dir.path().join("bench.mcap");
        let cfg = RecordConfig {
            max_frames: quick.then_some(200),
            ..Default::default()
        };
        let t0 = Instant::now();
        let out = record_scene(scene, &cfg, &path, &WriteOptions::default(), progress)
            .map_err(|e| BenchError::Workload(e.to_string()))?;
        let s = t0.elapsed().as_secs_f64();
        let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        Some(RecordBench {
            apartment_s: s,
            frames: out.summary.frames,
            frames_per_s: out.summary.frames as f64 / s,
            segments: out.summary.segments,
            points: out.summary.points,
            file_mb: bytes as f64 / 1e6,
        })
    } else {
        None
    };
    // The scene-graph and build figures time the builds on the mapping bench's map.
    let mapped = match &scene {
        Some(scene) if wants_map => Some(bench_mapping(scene, quick)?),
        _ => None,
    };
    let map = mapped.as_ref().map(|(_, m)| m);
    Ok(BenchReport {
        cores: std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
        threads: rayon::current_num_threads(),
        quick,
        record,
        route: want(BenchCase::Route)
            .then(|| bench_route(quick))
            .transpose()?,
        load: want(BenchCase::Load)
            .then(|| bench_load(quick))
            .transpose()?,
        scene_graph: match map {
            Some(m) if want(BenchCase::SceneGraph) => Some(bench_scene_graph(m)?),
            _ => None,
        },
        build: match map {
            Some(m) if want(BenchCase::Build) => Some(bench_build(m, quick)?),
            _ => None,
        },
        mapping: mapped.map(|(f, _)| f),
        // Building 100 000 synthetic descriptors takes seconds: left out of the quick run.
        localize: want(BenchCase::Localize)
            .then(|| opg_retrieve::bench::localize_figures(BENCH_SEED)),
        servo: want(BenchCase::Servo).then(|| ServoBench {
            step_us: opg_servo::bench::step_us(),
            keypoints: opg_servo::bench::KEYPOINTS,
        }),
        ros: None,
        ros_skipped: None,
    })
}

/// Builds the benchmark apartment's scene graph from its map (mapped by the mapping bench, so
/// that only the build is timed): the median of 5 builds.
pub fn bench_scene_graph(
    map: &opg_core::mapping::MapResult,
) -> Result<SceneGraphBench, BenchError> {
    let cfg = opg_core::scene_graph::SceneGraphConfig::default();
    let mut ms = Vec::new();
    let mut graph = None;
    for _ in 0..5 {
        let t0 = Instant::now();
        let g = opg_core::scene_graph::build_scene_graph(map, &cfg)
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

/// Segments, points, seconds and the map of one timed `map_frames` run over `frames` (in
/// memory, so that only the mapper is timed).
fn time_mapping(
    frames: &[opg_core::recording::Frame],
) -> Result<(u64, u64, f64, opg_core::mapping::MapResult), BenchError> {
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
    Ok((segments, points, t0.elapsed().as_secs_f64(), result))
}

/// Maps evaluation.md's workload (the synthetic stream: 2000 frames × 30 segments × 500 points,
/// 100 boxes; 200 frames with `quick`), then the benchmark apartment's exploration (simulated
/// into memory first; its first 200 frames with `quick`), whose map is returned for the
/// scene-graph and build figures.
fn bench_mapping(
    scene: &opg_sim::world::Scene,
    quick: bool,
) -> Result<(MappingBench, opg_core::mapping::MapResult), BenchError> {
    use opg_core::mapping::synthetic::{SyntheticConfig, synthetic_stream};
    let (stream, _) = synthetic_stream(&SyntheticConfig {
        frames: if quick { 200 } else { 2000 },
        ..SyntheticConfig::default()
    });
    let (segments, points, seconds, result) = time_mapping(&stream)?;
    let frames = stream.len() as u64;
    drop(stream);
    let (mut apartment, _) = crate::simulate_scene("bench", scene, 0)
        .map_err(|e| BenchError::Workload(e.to_string()))?;
    if quick {
        apartment.truncate(200);
    }
    let (a_segments, a_points, a_seconds, map) = time_mapping(&apartment)?;
    let figures = MappingBench {
        segments_per_s: segments as f64 / seconds,
        seconds,
        frames,
        segments,
        points_per_segment: points as f64 / segments.max(1) as f64,
        segments_per_frame: segments as f64 / frames.max(1) as f64,
        objects: result.objects.len() as u64,
        apartment_segments_per_s: a_segments as f64 / a_seconds,
        apartment_seconds: a_seconds,
        apartment_frames: apartment.len() as u64,
        apartment_segments: a_segments,
        apartment_points_per_segment: a_points as f64 / a_segments.max(1) as f64,
        apartment_objects: map.objects.len() as u64,
    };
    Ok((figures, map))
}

/// Figures of routing (`opg route`) on a synthetic planar graph.
#[derive(Clone, Debug, Serialize)]
pub struct RouteBench {
    /// Median milliseconds of one A* query between far corners of the 100k-node graph (10k
    /// nodes with `--quick`), the router already built.
    pub nodes_100k_ms: f64,
    /// Median milliseconds of the same query by Dijkstra.
    pub dijkstra_ms: f64,
    /// Milliseconds to build the router (petgraph graph + components) once.
    pub build_router_ms: f64,
    /// Nodes in the graph.
    pub nodes: usize,
    /// Edges in the graph.
    pub edges: usize,
    /// Nodes on the route.
    pub route_nodes: usize,
    /// Route length (m).
    pub route_length_m: f64,
}

/// Figures of loading a graph file (`ObjectPathGraph::load`).
#[derive(Clone, Debug, Serialize)]
pub struct LoadBench {
    /// Median milliseconds to load (read, checksum, decode, validate) a graph of 1 500 objects
    /// with 512-d features (300 with `--quick`).
    pub objects_1500_ms: f64,
    /// Milliseconds to save it (validate, encode, write, fsync, rename).
    pub save_ms: f64,
    /// Objects.
    pub objects: usize,
    /// Feature dimension.
    pub feature_dim: u32,
    /// Navigation nodes.
    pub nodes: usize,
    /// Snapshot keypoints (each with a feature).
    pub keypoints: usize,
    /// File size (MB).
    pub file_mb: f64,
}

fn median_ms(mut samples: Vec<f64>) -> f64 {
    samples.sort_by(f64::total_cmp);
    samples.get(samples.len() / 2).copied().unwrap_or(f64::NAN)
}

/// A* (and Dijkstra) between the far corners of a jittered 317 × 317 lattice (100 489 nodes,
/// about 400 000 edges; 100 × 100 with `quick`), the workload of `route.nodes_100k_ms`.
pub fn bench_route(quick: bool) -> Result<RouteBench, BenchError> {
    use opg_core::NavNodeId;
    use opg_core::route::Router;
    let side = if quick { 100 } else { 317 };
    let graph = opg_core::graph::example::synthetic_path_graph(side, BENCH_SEED);
    let t = Instant::now();
    let router = Router::new(&graph).map_err(|e| BenchError::Workload(e.to_string()))?;
    let build_router_ms = t.elapsed().as_secs_f64() * 1e3;
    let (from, to) = (NavNodeId(0), NavNodeId((side * side - 1) as u32));
    let mut astar = Vec::new();
    let mut dijkstra = Vec::new();
    let mut route = None;
    for _ in 0..if quick { 3 } else { 7 } {
        let t = Instant::now();
        let r = router
            .astar(from, to)
            .map_err(|e| BenchError::Workload(e.to_string()))?;
        astar.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        router
            .dijkstra(from, to)
            .map_err(|e| BenchError::Workload(e.to_string()))?;
        dijkstra.push(t.elapsed().as_secs_f64() * 1e3);
        route = Some(r);
    }
    let route = route.ok_or_else(|| BenchError::Workload("no route query ran".into()))?;
    Ok(RouteBench {
        nodes_100k_ms: median_ms(astar),
        dijkstra_ms: median_ms(dijkstra),
        build_router_ms,
        nodes: graph.nodes.len(),
        edges: graph.edges.len(),
        route_nodes: route.nodes.len(),
        route_length_m: route.length_m,
    })
}

/// Saves a synthetic graph of 1 500 objects with 512-d features (and a snapshot of 8 objects
/// at each of its nav nodes) and loads it back, the workload of `load.objects_1500_ms`.
pub fn bench_load(quick: bool) -> Result<LoadBench, BenchError> {
    use opg_core::graph::ObjectPathGraph;
    let n_objects = if quick { 300 } else { 1500 };
    let graph = opg_core::graph::example::synthetic_graph(n_objects, 512, BENCH_SEED);
    let dir =
        tempfile::tempdir().map_err(|e| BenchError::Workload(format!("temporary folder: {e}")))?;
    let path = dir.path().join("bench.opg");
    let t = Instant::now();
    graph
        .save(&path)
        .map_err(|e| BenchError::Workload(e.to_string()))?;
    let save_ms = t.elapsed().as_secs_f64() * 1e3;
    let mut samples = Vec::new();
    for _ in 0..if quick { 3 } else { 9 } {
        let t = Instant::now();
        let back = ObjectPathGraph::load(&path).map_err(|e| BenchError::Workload(e.to_string()))?;
        samples.push(t.elapsed().as_secs_f64() * 1e3);
        if back.scene.objects.len() != n_objects {
            return Err(BenchError::Workload("the loaded graph lost objects".into()));
        }
    }
    Ok(LoadBench {
        objects_1500_ms: median_ms(samples),
        save_ms,
        objects: n_objects,
        feature_dim: graph.scene.feature_dim,
        nodes: graph.path.nodes.len(),
        keypoints: graph.path.nodes.iter().map(|n| n.snapshot.len()).sum(),
        file_mb: std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0) as f64 / 1e6,
    })
}

/// Seconds to build a graph from a map (median of 3) and the graph's node and room counts.
fn time_build(map: &opg_core::mapping::MapResult) -> Result<(f64, u64, u64), BenchError> {
    let cfg = opg_core::graph::build::BuildConfig::default();
    let mut s = Vec::new();
    let mut counts = (0, 0);
    for _ in 0..3 {
        let t0 = Instant::now();
        let g = opg_core::graph::build::build_graph(map, "bench", "{}", &cfg, &|_| {})
            .map_err(|e| BenchError::Workload(e.to_string()))?;
        s.push(t0.elapsed().as_secs_f64());
        counts = (g.path.nodes.len() as u64, g.scene.rooms.len() as u64);
    }
    s.sort_by(f64::total_cmp);
    Ok((s[1], counts.0, counts.1))
}

/// The generated 60-room floor of `build.office_s`. Not [`BENCH_SEED`]: at 60 rooms that seed
/// puts furniture across a door, and the exploration reaches only 14 rooms (a generator bug to
/// fix; seeds 1–3 and 5–12 reach all 60 rooms, ≈ 14 000 frames).
pub const OFFICE_SEED: u64 = 1;

/// `build.apartment_s` on the benchmark apartment's map and `build.office_s` on a generated
/// 60-room floor (explored, sensed and mapped here, not timed; evaluation.md: ≤ 0.3 s / ≤ 3 s).
pub fn bench_build(
    apartment: &opg_core::mapping::MapResult,
    quick: bool,
) -> Result<BuildBench, BenchError> {
    let (apartment_s, apartment_nodes, _) = time_build(apartment)?;
    let office = if quick {
        None
    } else {
        let floor = generate_apartment(
            OFFICE_SEED,
            &GenerateConfig {
                rooms: Some(60),
                ..Default::default()
            },
        )
        .map_err(|e| BenchError::Workload(e.to_string()))?;
        let (frames, _) = crate::simulate_scene("bench office", &floor, 0)
            .map_err(|e| BenchError::Workload(e.to_string()))?;
        let map = opg_core::mapping::map_frames(
            frames.iter(),
            &opg_core::mapping::MapperConfig::default(),
            None,
        )
        .map_err(|e| BenchError::Workload(e.to_string()))?;
        Some(time_build(&map)?)
    };
    Ok(BuildBench {
        apartment_s,
        office_s: office.map(|o| o.0),
        apartment_nodes,
        office_nodes: office.map(|o| o.1),
        office_rooms: office.map(|o| o.2),
    })
}
