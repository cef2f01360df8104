//! The `opg` command: parses arguments (`cli`), calls the library, prints the result as text or
//! JSON (`--json`). Progress bars appear only on a terminal and never with `--json`.

/// `print!` to stdout that ends the process quietly when stdout is closed (`opg … | head`): the
/// reader closing the pipe is its choice, not an error, and a plain `print!` panics on it.
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = write!(std::io::stdout().lock(), $($t)*) {
            crate::stdout_failed(&e);
        }
    }};
}

/// [`out!`] with a newline.
macro_rules! outln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = writeln!(std::io::stdout().lock(), $($t)*) {
            crate::stdout_failed(&e);
        }
    }};
}

mod cli;

use anyhow::{Context, Result, bail};
use clap::Parser;
use cli::{Cli, Command, CompressionArg, SimCommand, WorldCommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use opg_core::recording::{Compression, WriteOptions};
use opg_sim::world::Scene;
use serde::Serialize;
use std::io::IsTerminal;
use std::path::Path;
use std::time::Instant;

fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

/// Stdout could not be written: a closed pipe ends the process quietly (status 0, as the
/// reader asked for no more), anything else is an error.
fn stdout_failed(e: &std::io::Error) -> ! {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        std::process::exit(0);
    }
    eprintln!("error: writing to stdout: {e}");
    std::process::exit(1);
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Demo(a) => demo(a),
        Command::Map(a) => map(a),
        Command::Build(a) => build(a),
        Command::World(WorldCommand::Generate(a)) => generate(a),
        Command::World(WorldCommand::ImportProcthor(a)) => import(a),
        Command::World(WorldCommand::Record(a)) => record(a),
        Command::World(WorldCommand::Show(a)) => show(a),
        Command::Eval(a) => eval(a),
        Command::Bench(a) => bench(a),
        Command::Inspect(a) => inspect(a),
        Command::Localize(a) => localize(a),
        Command::Route(a) => route(a),
        Command::Query(a) => query(a),
        Command::Render(a) => render(a),
        Command::Export(a) => export(a),
        Command::Sim(SimCommand::Nav(a)) => sim_nav(a),
        Command::Ros(cli::RosCommand::Run(a)) => ros_run(a),
        Command::Ros(cli::RosCommand::Sim(a)) => ros_sim(a),
        Command::Ros(cli::RosCommand::BagInfo(a)) => ros_bag_info(a),
        Command::Ros(cli::RosCommand::BagExport(a)) => ros_bag_export(a),
    }
}

/// A progress bar on stderr when it is a terminal and the output is not JSON; hidden otherwise.
fn progress_bar(json: bool, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(0);
    if json || !std::io::stderr().is_terminal() {
        pb.set_draw_target(ProgressDrawTarget::hidden());
    }
    pb.set_style(
        ProgressStyle::with_template("{msg:>10} [{bar:40}] {pos}/{len} frames ({eta})")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

fn print_json<T: Serialize>(v: &T) -> Result<()> {
    outln!("{}", serde_json::to_string_pretty(v)?);
    Ok(())
}

fn load_scene(path: &Path) -> Result<Scene> {
    Ok(Scene::load(path)?)
}

fn compression(c: CompressionArg) -> Compression {
    match c {
        CompressionArg::None => Compression::None,
        CompressionArg::Lz4 => Compression::Lz4,
        CompressionArg::Zstd => Compression::Zstd,
    }
}

fn generate(a: cli::GenerateArgs) -> Result<()> {
    let scene = match a.style {
        cli::WorldStyle::Apartment => {
            let cfg = opg_sim::world::generate::GenerateConfig {
                rooms: a.rooms,
                ..Default::default()
            };
            opg_sim::world::generate::generate_apartment(a.seed, &cfg)?
        }
        cli::WorldStyle::Realistic => {
            if let Some(n) = a.rooms {
                bail!(
                    "--rooms {n} applies to --style apartment only: a realistic floor plan's \
                     rooms follow from its seed; leave --rooms out"
                );
            }
            let cfg = opg_sim::world::realistic::RealisticConfig::default();
            opg_sim::world::realistic::generate_realistic(a.seed, &cfg)?
        }
    };
    scene.save(&a.output)?;
    let c = scene.counts();
    if a.out.json {
        print_json(&c)
    } else {
        outln!("{}", c.to_text(&a.output));
        Ok(())
    }
}

fn import(a: cli::ImportArgs) -> Result<()> {
    use opg_sim::world::procthor;
    let house =
        std::fs::read(&a.house).with_context(|| format!("reading {}", a.house.display()))?;
    let owned;
    let assets = match &a.assets {
        Some(p) => {
            let bytes = std::fs::read(p).with_context(|| format!("reading {}", p.display()))?;
            owned = procthor::AssetDatabase::from_json(&bytes)
                .with_context(|| format!("asset database {}", p.display()))?;
            &owned
        }
        None => procthor::bundled_assets()?,
    };
    let name = a
        .house
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("procthor")
        .to_string();
    let (scene, report) = procthor::import_procthor(&house, assets, &name)
        .with_context(|| format!("importing {}", a.house.display()))?;
    scene.save(&a.output)?;
    #[derive(Serialize)]
    struct Out<'a> {
        #[serde(flatten)]
        counts: opg_sim::world::SceneCounts,
        report: &'a procthor::ImportReport,
    }
    let out = Out {
        counts: scene.counts(),
        report: &report,
    };
    if a.out.json {
        return print_json(&out);
    }
    outln!("{}", out.counts.to_text(&a.output));
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    Ok(())
}

fn record(a: cli::RecordArgs) -> Result<()> {
    let scene = load_scene(&a.scene)?;
    let mut cfg = opg_sim::record::RecordConfig {
        seed: a.seed,
        max_frames: a.frames,
        frame_stride: a.stride as usize,
        ..Default::default()
    };
    cfg.sensors = sensor_config(&a.condition, a.sensors.as_deref())?;
    let recording = match &a.output {
        Some(path) => Some(record_mcap(&scene, &cfg, &a, path)?),
        None => None,
    };
    let rgbd = match &a.rgbd {
        Some(dir) => Some(record_rgbd(&scene, &cfg, &a, dir)?),
        None => None,
    };
    if a.out.json {
        #[derive(Serialize)]
        struct Out {
            #[serde(flatten)]
            recording: Option<McapOut>,
            #[serde(skip_serializing_if = "Option::is_none")]
            rgbd: Option<RgbdOut>,
        }
        return print_json(&Out { recording, rgbd });
    }
    if let (Some(r), Some(path)) = (&recording, &a.output) {
        let s = &r.outcome.summary;
        outln!(
            "{}: {} frames over {:.1} m ({} of {} rooms), {} segments, {} points, {} structure points, {} detections → {} ({:.1} MB) in {:.2} s",
            scene.name,
            s.frames,
            r.outcome.path_length_m,
            r.outcome.rooms_visited,
            r.outcome.rooms,
            s.segments,
            s.points,
            s.structure_points,
            s.detections,
            path.display(),
            r.bytes as f64 / 1e6,
            r.seconds
        );
        for (topic, n) in &s.messages_per_channel {
            outln!("  {topic:<20} {n} messages");
        }
    }
    if let Some(r) = &rgbd {
        let o = &r.outcome;
        outln!(
            "{}: {} RGB-D frames of {}×{} px over {:.1} m, {} labels → {} ({:.1} MB) in {:.2} s",
            scene.name,
            o.frames,
            o.width,
            o.height,
            o.path_length_m,
            o.labels,
            o.dir,
            o.bytes as f64 / 1e6,
            r.seconds
        );
    }
    Ok(())
}

/// The sensors of `opg world record`: the `condition`'s (`SensorConfig::for_condition`), with
/// the fields a `--sensors` file gives in place of the condition's (a nested object overrides
/// field by field, anything else replaces the value).
fn sensor_config(condition: &str, file: Option<&Path>) -> Result<opg_sim::sensors::SensorConfig> {
    use opg_sim::sensors::SensorConfig;
    let base = SensorConfig::for_condition(condition)?;
    let Some(p) = file else {
        return Ok(base);
    };
    // Parsed on its own first: a bad file is refused with the field and the file named.
    let alone: SensorConfig = opg_core::pipeline::read_config(Some(p), "sensor configuration")?;
    if base == SensorConfig::default() {
        return Ok(alone); // over the standard condition: the file as it is parsed on its own
    }
    let bytes = std::fs::read(p).with_context(|| p.display().to_string())?;
    let given: serde_json::Value = serde_json::from_slice(&bytes)?;
    let mut merged = serde_json::to_value(&base)?;
    merge_json(&mut merged, given);
    serde_json::from_value(merged).with_context(|| {
        format!(
            "{}: the sensor configuration over the {condition} condition",
            p.display()
        )
    })
}

/// Puts `over`'s fields into `base`: objects merge key by key, any other value replaces.
fn merge_json(base: &mut serde_json::Value, over: serde_json::Value) {
    match (base, over) {
        (serde_json::Value::Object(b), serde_json::Value::Object(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => merge_json(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, o) => *b = o,
    }
}

/// What `opg world record -o` reports.
#[derive(Serialize)]
struct McapOut {
    #[serde(flatten)]
    outcome: opg_sim::record::RecordOutcome,
    bytes: u64,
    seconds: f64,
}

/// What `opg world record --rgbd` reports.
#[derive(Serialize)]
struct RgbdOut {
    #[serde(flatten)]
    outcome: opg_sim::record_rgbd::RgbdOutcome,
    seconds: f64,
}

fn record_mcap(
    scene: &Scene,
    cfg: &opg_sim::record::RecordConfig,
    a: &cli::RecordArgs,
    path: &Path,
) -> Result<McapOut> {
    let write = WriteOptions {
        compression: compression(a.compression),
        ..Default::default()
    };
    let pb = progress_bar(a.out.json, "record");
    let t0 = Instant::now();
    let outcome = opg_sim::record::record_scene(scene, cfg, path, &write, &|done, total| {
        pb.set_length(total);
        pb.set_position(done);
    })?;
    pb.finish_and_clear();
    let seconds = t0.elapsed().as_secs_f64();
    let bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    Ok(McapOut {
        outcome,
        bytes,
        seconds,
    })
}

fn record_rgbd(
    scene: &Scene,
    cfg: &opg_sim::record::RecordConfig,
    a: &cli::RecordArgs,
    dir: &Path,
) -> Result<RgbdOut> {
    use opg_sim::record_rgbd::{RgbdOptions, scaled_intrinsics};
    let mut opts = RgbdOptions {
        intrinsics: cfg.sensors.intrinsics,
        overwrite: a.overwrite,
        condition: a.condition.clone(),
        ..Default::default()
    };
    opts.render.max_depth_m = a.rgbd_max_depth;
    if let Some((w, h)) = a.rgbd_size {
        opts.intrinsics = scaled_intrinsics(&cfg.sensors.intrinsics, w, h);
    }
    let pb = progress_bar(a.out.json, "rgbd");
    let t0 = Instant::now();
    let outcome = opg_sim::record_rgbd::record_rgbd(scene, cfg, &opts, dir, &|done, total| {
        pb.set_length(total);
        pb.set_position(done);
    })?;
    pb.finish_and_clear();
    Ok(RgbdOut {
        outcome,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

fn map(a: cli::MapArgs) -> Result<()> {
    use opg_core::mapping::MapperConfig;
    use opg_core::pipeline::{map_frames_to_fused, map_summary_text, read_config};
    let cfg: MapperConfig = read_config(a.config.as_deref(), "mapper configuration")?;
    let t0 = Instant::now();
    let pb = progress_bar(a.out.json, "map");
    // Time spent reading frames, apart from mapping them.
    let mut read_s = 0.0;
    let (source, frames, bag): (String, Box<dyn Iterator<Item = _>>, _) =
        if opg_core::recording::rosbag::is_opg_recording(&a.recording)? {
            let reader = opg_core::recording::RecordingReader::open(&a.recording)?;
            (reader.meta().scene.clone(), Box::new(reader), None)
        } else {
            // A rosbag2 MCAP: read whole (its odometry is needed at every frame's stamp).
            let rec = opg_core::recording::rosbag::read_rosbag(&a.recording, &bag_input(&a.bag))?;
            read_s = t0.elapsed().as_secs_f64();
            (
                rec.meta.scene,
                Box::new(rec.frames.into_iter().map(Ok)),
                Some(rec.sources),
            )
        };
    let timed = std::iter::from_fn({
        let mut frames = frames;
        let read_s = &mut read_s;
        move || {
            let t = Instant::now();
            let next = frames.next();
            *read_s += t.elapsed().as_secs_f64();
            next
        }
    });
    let file = map_frames_to_fused(&a.recording, source, &cfg, timed, &mut |n| pb.inc(n as u64))?;
    pb.finish_and_clear();
    let total_s = t0.elapsed().as_secs_f64();
    let map_s = total_s - read_s;
    let t_write = Instant::now();
    file.save(&a.output)?;
    let write_s = t_write.elapsed().as_secs_f64();
    let stats = &file.result.stats;
    #[derive(Serialize)]
    struct Out<'a> {
        #[serde(flatten)]
        stats: &'a opg_core::mapping::MapStats,
        feature_dim: u32,
        structure_points: usize,
        read_s: f64,
        map_s: f64,
        write_s: f64,
        segments_per_s: f64,
        output: &'a Path,
        input_kind: &'a str,
        #[serde(skip_serializing_if = "Option::is_none")]
        bag: Option<&'a opg_core::recording::rosbag::BagSources>,
    }
    let out = Out {
        input_kind: if bag.is_some() {
            "rosbag2"
        } else {
            "recording"
        },
        bag: bag.as_ref(),
        stats,
        feature_dim: file.result.feature_dim,
        structure_points: file.result.structure_points.len(),
        read_s,
        map_s,
        write_s,
        segments_per_s: stats.segments_in as f64 / map_s.max(1e-9),
        output: &a.output,
    };
    if a.out.json {
        return print_json(&out);
    }
    outln!("{}", map_summary_text(&file, &a.output));
    outln!(
        "  read {read_s:.2} s, map {map_s:.2} s ({:.0} segments/s), write {write_s:.2} s",
        out.segments_per_s
    );
    Ok(())
}

/// The rosbag2 input options of `opg map` / `opg build`.
fn bag_input(a: &cli::BagArgs) -> opg_core::recording::rosbag::BagInput {
    opg_core::recording::rosbag::BagInput {
        segments_topic: a.segments_topic.clone(),
        odom_topic: a.odom_topic.clone(),
        structure_topic: a.structure_topic.clone(),
        detections_topic: a.detections_topic.clone(),
        base_from_camera: a.base_from_camera.map(|[x, y, z, qx, qy, qz, qw]| {
            opg_core::recording::Pose3 {
                translation: [x, y, z],
                rotation_xyzw: [qx, qy, qz, qw],
            }
        }),
        max_odom_gap_s: a.max_odom_gap,
    }
}

fn ros_bag_info(a: cli::RosBagInfoArgs) -> Result<()> {
    let info = opg_core::recording::rosbag::bag_info(&a.bag)?;
    if a.out.json {
        return print_json(&info);
    }
    outln!("{}", a.bag.display());
    out!("{}", info.to_text());
    Ok(())
}

fn ros_bag_export(a: cli::RosBagExportArgs) -> Result<()> {
    let rec = opg_core::recording::read_recording(&a.recording)?;
    let messages = opg_core::recording::rosbag::write_rosbag(&a.output, &rec.frames)?;
    if a.out.json {
        return print_json(&serde_json::json!({
            "recording": a.recording,
            "output": a.output,
            "frames": rec.frames.len(),
            "messages": messages,
        }));
    }
    outln!(
        "{} ({} frames) → {}: {messages} messages",
        a.recording.display(),
        rec.frames.len(),
        a.output.display()
    );
    Ok(())
}

fn show(a: cli::ShowArgs) -> Result<()> {
    let scene = load_scene(&a.scene)?;
    let trajectory = if a.trajectory {
        let cfg = opg_sim::record::RecordConfig {
            seed: a.seed,
            ..Default::default()
        };
        let t = opg_sim::record::plan(&scene, &cfg)?;
        Some(t.truth.iter().map(|p| [p.x_m, p.y_m]).collect())
    } else {
        None
    };
    let opts = opg_viz::RenderOptions {
        width_px: a.width,
        trajectory,
        ..Default::default()
    };
    opg_viz::render_scene_to_file(&scene.picture(), &opts, &a.output)?;
    if a.out.json {
        return print_json(
            &serde_json::json!({"scene": scene.name, "output": a.output, "trajectory": a.trajectory}),
        );
    }
    outln!("{} → {}", scene.name, a.output.display());
    Ok(())
}

fn demo(a: cli::DemoArgs) -> Result<()> {
    let pb = progress_bar(a.output.json, "record");
    let summary = opg_eval::demo::run(
        &a.out,
        a.scene.as_deref(),
        &a.query,
        a.seed,
        &|done, total| {
            pb.set_length(total);
            pb.set_position(done);
        },
    )?;
    pb.finish_and_clear();
    if a.output.json {
        return print_json(&summary);
    }
    out!("{}", summary.to_text());
    Ok(())
}

fn eval(a: cli::EvalArgs) -> Result<()> {
    let mut only = a.only;
    let e2_driver = match a.over_dds {
        None => None,
        Some(0) => bail!("--over-dds 0: give the number of E2 episodes to drive over DDS (≥ 1)"),
        Some(k) => {
            if !a.loopback_only && !opg_ros::dds::in_loopback_namespace() {
                return rerun_in_loopback_namespace("--over-dds");
            }
            if !only.is_empty() && !only.iter().any(|k| k == "E2") {
                only.push("E2".into());
            }
            let driver: std::sync::Arc<dyn opg_eval::e2_loops::EpisodeDriver> =
                std::sync::Arc::new(opg::ros_sim::DdsEpisodeDriver {
                    loopback_only: a.loopback_only,
                    first_domain: 100,
                    progress: !a.output.json,
                });
            Some((driver, k))
        }
    };
    let opts = opg_eval::EvalOptions {
        only,
        scenes: a.scenes,
        set: a.set.unwrap_or_default(),
        out: a.out,
        seed: a.seed,
        condition: a.condition,
        servo: a.servo.into(),
        e2_driver,
        text_encoder: text_model(a.text_model.text_model.as_deref())?,
    };
    let report = opg_eval::run(&opts)?;
    if a.output.json {
        return print_json(&report);
    }
    out!("{}", report.to_text());
    Ok(())
}

fn bench(a: cli::BenchArgs) -> Result<()> {
    use opg_eval::bench::{BenchCase, BenchOptions};
    let opts = BenchOptions {
        quick: a.quick,
        only: a
            .only
            .iter()
            .map(|c| BenchCase::parse(c))
            .collect::<Result<_, _>>()?,
    };
    let pb = progress_bar(a.output.json, "bench");
    let mut report = opg_eval::bench::run(&opts, &|done, total| {
        pb.set_length(total);
        pb.set_position(done);
    })?;
    pb.finish_and_clear();
    if opts.wants(BenchCase::Ros) {
        let exe = std::env::current_exe().context("finding this executable (the node)")?;
        let ros = opg::ros_bench::RosBenchOptions::new(a.ros_messages, exe);
        // Figures, not a test: a machine without `unshare -rn` reports why it has none.
        match opg::ros_bench::run_isolated(&ros) {
            Ok(r) => report.ros = Some(r),
            Err(e @ opg::ros_bench::RosBenchError::NoNamespace(_)) => {
                report.ros_skipped = Some(e.to_string());
            }
            Err(e) => return Err(e.into()),
        }
    }
    if a.output.json {
        return print_json(&report);
    }
    out!("{}", report.to_text());
    if report.is_empty() {
        bail!("no benchmark ran");
    }
    Ok(())
}

fn build(a: cli::BuildArgs) -> Result<()> {
    use opg_core::graph::build::{BuildConfig, BuildStage, build_graph};
    let cfg: BuildConfig =
        opg_core::pipeline::read_config(a.config.as_deref(), "build configuration")?;
    let t0 = Instant::now();
    let pb = progress_bar(a.out.json, "map");
    let (fused, kind) = opg_core::pipeline::map_or_load_with(
        &a.input,
        a.mapper_config.as_deref(),
        &bag_input(&a.bag),
        &mut |n| pb.inc(n as u64),
    )?;
    pb.finish_and_clear();
    let kind = kind.name();
    let map_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let verbose = !a.out.json && std::io::stderr().is_terminal();
    let graph = build_graph(
        &fused.result,
        &fused.source,
        &fused.mapper_config_json,
        &cfg,
        &|stage| {
            if verbose {
                eprintln!(
                    "{}",
                    match stage {
                        BuildStage::SceneGraph => "building the scene graph…",
                        BuildStage::PathGraph => "building the navigation graph…",
                    }
                );
            }
        },
    )?;
    let build_s = t1.elapsed().as_secs_f64();
    graph.save(&a.output).map_err(|e| anyhow::anyhow!("{e}"))?;
    let summary = opg_core::graph::summary::summarize(&graph, opg_core::graph::FORMAT_VERSION);
    #[derive(Serialize)]
    struct Out<'a> {
        input: &'a Path,
        input_kind: &'a str,
        output: &'a Path,
        map_s: f64,
        build_s: f64,
        #[serde(flatten)]
        summary: &'a opg_core::graph::summary::GraphSummary,
    }
    let out = Out {
        input: &a.input,
        input_kind: kind,
        output: &a.output,
        map_s,
        build_s,
        summary: &summary,
    };
    if a.out.json {
        return print_json(&out);
    }
    outln!(
        "{} ({kind}) → {}: {} in {map_s:.2} s, graphs in {build_s:.2} s",
        a.input.display(),
        a.output.display(),
        if kind == "fused" { "loaded" } else { "mapped" },
    );
    out!("{}", summary.to_text());
    Ok(())
}

fn load_graph(path: &Path) -> Result<(opg_core::graph::ObjectPathGraph, u32)> {
    // The error names the file and what is wrong in one message; its source chain would
    // repeat it.
    opg_core::graph::ObjectPathGraph::load_with_limit(
        path,
        opg_core::container::DEFAULT_MAX_FILE_BYTES,
    )
    .map_err(|e| anyhow::anyhow!("{e}"))
}

fn inspect(a: cli::InspectArgs) -> Result<()> {
    let (graph, version) = load_graph(&a.graph)?;
    let summary = opg_core::graph::summary::summarize(&graph, version);
    if a.output.json {
        return print_json(&summary);
    }
    outln!("{}", a.graph.display());
    out!("{}", summary.to_text());
    Ok(())
}

fn localize(a: cli::LocalizeArgs) -> Result<()> {
    use opg_retrieve::GraphLocalizer;
    let (graph, _) = load_graph(&a.graph)?;
    let bytes = std::fs::read(&a.observation)
        .with_context(|| format!("reading the observation {}", a.observation.display()))?;
    let mut de = serde_json::Deserializer::from_slice(&bytes);
    let obs: opg_core::observation::Observation = serde_path_to_error::deserialize(&mut de)
        .map_err(|e| {
            anyhow::anyhow!(
                "observation {}: {}: {}",
                a.observation.display(),
                e.path(),
                e.inner()
            )
        })?;
    let dim = graph.scene.feature_dim as usize;
    obs.validate(dim)
        .map_err(|e| anyhow::anyhow!("observation {}: {e}", a.observation.display()))?;
    let t0 = std::time::Instant::now();
    let loc = GraphLocalizer::with_defaults(&graph.path, dim)
        .map_err(|e| anyhow::anyhow!("graph {}: {e}", a.graph.display()))?;
    let index_ms = t0.elapsed().as_secs_f64() * 1e3;
    let t1 = std::time::Instant::now();
    let found = loc.localize(&obs, a.top as usize).map_err(|e| {
        anyhow::anyhow!(
            "localising {} on {}: {e}",
            a.observation.display(),
            a.graph.display()
        )
    })?;
    let query_ms = t1.elapsed().as_secs_f64() * 1e3;
    let report = opg_retrieve::LocalizeReport::new(
        &graph,
        &loc,
        &found,
        &a.graph.display().to_string(),
        &a.observation.display().to_string(),
        obs.keypoints.len(),
        index_ms,
        query_ms,
    );
    if a.output.json {
        return print_json(&report);
    }
    out!("{}", report.to_text());
    Ok(())
}

fn route(a: cli::RouteArgs) -> Result<()> {
    use opg_core::route::{Algorithm, Goal, Router, Start, plan_route};
    use opg_core::{NavNodeId, ObjectId};
    let (graph, _) = load_graph(&a.graph)?;
    let router = Router::new(&graph.path)?;
    let start = match (a.from, a.at) {
        (Some(n), _) => Start::Node(NavNodeId(n)),
        (None, Some(xy)) => Start::At(xy),
        (None, None) => bail!("give --from NODE or --at X,Y"),
    };
    // `--to` is a node id when it is a number, otherwise a text query.
    let mut answer = None;
    let goal = match (a.to.as_deref().map(str::trim), a.to_object) {
        (Some(t), _) if t.parse::<u32>().is_ok() => Goal::Node(NavNodeId(t.parse()?)),
        (Some(t), _) => {
            let encoder = text_encoder(a.text_model.text_model.as_deref())?;
            let (ans, _, _) = answer_query(
                &graph,
                t,
                &opg_core::query::QueryOptions::default(),
                &*encoder.encoder,
            )
            .with_context(|| format!("--to {t:?} on {}", a.graph.display()))?;
            let best = match (ans.best(), &ans.no_match) {
                (Some(m), _) => m.object,
                (None, Some(nm)) => bail!("--to {t:?}: {}{}", nm.message, nm.nearest_text()),
                (None, None) => bail!("--to {t:?}: no object matches"),
            };
            answer = Some(ans);
            Goal::Object(best)
        }
        (None, Some(o)) => Goal::Object(ObjectId(o)),
        (None, None) => bail!("give --to NODE or --to-object ID"),
    };
    let algorithm = match a.algorithm {
        cli::AlgorithmArg::Astar => Algorithm::AStar,
        cli::AlgorithmArg::Dijkstra => Algorithm::Dijkstra,
    };
    let plan = plan_route(&graph, &router, start, goal, algorithm)
        .with_context(|| format!("routing on {}", a.graph.display()))?;
    if a.output.json {
        #[derive(Serialize)]
        struct Out<'a> {
            #[serde(flatten)]
            plan: &'a opg_core::route::RoutePlan,
            /// The best match of a text `--to`.
            #[serde(skip_serializing_if = "Option::is_none")]
            query: Option<&'a opg_core::query::QueryMatch>,
        }
        return print_json(&Out {
            plan: &plan,
            query: answer.as_ref().and_then(|a| a.best()),
        });
    }
    if let Some(m) = answer.as_ref().and_then(|a| a.best()) {
        outln!(
            "query: object {} ({}) — {}",
            m.object,
            m.label,
            m.explain_line()
        );
    }
    if let Some(c) = &plan.from_position {
        outln!(
            "start: nav node {} at {:.2} m{}",
            c.node,
            c.distance_m,
            if c.line_of_sight {
                " (in line of sight)"
            } else {
                " (nearest; none in line of sight)"
            }
        );
    }
    if let Some(o) = plan.object {
        let label = graph
            .scene
            .objects
            .get(o.index())
            .map_or("", |o| o.label.as_str());
        outln!("goal: object {o} ({label}) seen from nav node {}", plan.to);
    }
    let nodes: Vec<String> = plan.route.nodes.iter().map(|n| n.to_string()).collect();
    outln!(
        "route {} → {}: {} nodes, {:.2} m\n  {}",
        plan.from,
        plan.to,
        plan.route.nodes.len(),
        plan.route.length_m,
        nodes.join(" → ")
    );
    Ok(())
}

/// The model folder of `--text-model` (else `$OPG_TEXT_MODEL`) loaded as a text encoder, with
/// its description; `None` when neither names one (the bundled table).
fn text_model(flag: Option<&Path>) -> Result<Option<opg_eval::NamedEncoder>> {
    use opg_core::query::model::{BertEncoder, TEXT_MODEL_ENV, model_folder};
    let Some(dir) = model_folder(flag) else {
        return Ok(None);
    };
    let encoder = BertEncoder::load(&dir).with_context(|| {
        if flag.is_some() {
            "--text-model".to_string()
        } else {
            format!("${TEXT_MODEL_ENV}")
        }
    })?;
    Ok(Some(opg_eval::NamedEncoder {
        name: encoder.describe(),
        encoder: std::sync::Arc::new(encoder),
    }))
}

/// [`text_model`], or the bundled MiniLM table when no model folder is named.
fn text_encoder(flag: Option<&Path>) -> Result<opg_eval::NamedEncoder> {
    use opg_core::query::VocabularyEncoder;
    Ok(match text_model(flag)? {
        Some(e) => e,
        None => opg_eval::NamedEncoder {
            encoder: std::sync::Arc::new(VocabularyEncoder::new(
                opg_core::query::bundled::minilm().clone(),
            )),
            name: opg_eval::e1_query::bundled_table_name(),
        },
    })
}

/// Answers a text query on a graph with the default English parser (plus the graph's room
/// labels) and `encoder`; returns the answer, the setup time (the index: every label, caption
/// and room label encoded once; not the encoder's loading) and the query time (s).
fn answer_query(
    graph: &opg_core::graph::ObjectPathGraph,
    text: &str,
    opts: &opg_core::query::QueryOptions,
    encoder: &dyn opg_core::query::TextEncoder,
) -> Result<(opg_core::query::QueryAnswer, f64, f64)> {
    use opg_core::query::{EnglishParser, QueryIndex};
    let t_setup = Instant::now();
    let parser = EnglishParser::with_room_words(graph.scene.rooms.iter().map(|r| &r.label));
    let index = QueryIndex::new(&graph.scene, encoder)?;
    let setup_s = t_setup.elapsed().as_secs_f64();
    let t0 = Instant::now();
    // The grammar's own error (not wrapped as a hook's): the CLI's message stays the grammar's.
    let answer = index.query(&parser.parse_english(text)?, opts)?;
    Ok((answer, setup_s, t0.elapsed().as_secs_f64()))
}

fn query(a: cli::QueryArgs) -> Result<()> {
    let (graph, _) = load_graph(&a.graph)?;
    let opts = opg_core::query::QueryOptions {
        use_room: !a.no_room,
        use_supporter: !a.no_supporter,
        use_relation: !a.no_relation,
        top_k: usize::try_from(a.top).unwrap_or(usize::MAX),
        min_similarity: a.min_similarity,
    };
    let encoder = text_encoder(a.text_model.text_model.as_deref())?;
    let (answer, setup_s, query_s) = answer_query(&graph, &a.text, &opts, &*encoder.encoder)
        .with_context(|| format!("query {:?} on {}", a.text, a.graph.display()))?;
    let goals: Vec<Option<u32>> = answer
        .matches
        .iter()
        .map(|m| graph.path.goal_of(m.object).map(|n| n.0))
        .collect();
    if a.output.json {
        #[derive(Serialize)]
        struct Out<'a> {
            graph: &'a Path,
            text: &'a str,
            encoder: &'a str,
            #[serde(flatten)]
            answer: &'a opg_core::query::QueryAnswer,
            /// Per match, its goal node (the closest node that sees it).
            goal_nodes: &'a [Option<u32>],
            /// Encoder and index (labels, captions, room labels encoded once), seconds.
            setup_s: f64,
            /// The query alone (parse, encode, score), seconds.
            query_s: f64,
        }
        return print_json(&Out {
            graph: &a.graph,
            text: &a.text,
            encoder: &encoder.name,
            answer: &answer,
            goal_nodes: &goals,
            setup_s,
            query_s,
        });
    }
    let q = &answer.query;
    let mut parsed = format!("target {:?}", q.target);
    if let Some(r) = &q.relation {
        parsed.push_str(&format!(
            ", {} {:?} ({:?})",
            r.label.phrase(),
            r.anchor,
            r.preposition
        ));
    }
    if let Some(r) = &q.room {
        parsed.push_str(&format!(", room {r:?}"));
    }
    outln!("query {:?} → {parsed}", a.text);
    let l = &answer.levels;
    outln!(
        "levels: room {}, supporter {}, relation {}",
        l.room.name(),
        l.supporter.name(),
        l.relation.name()
    );
    for n in &answer.notes {
        outln!("note: {n}");
    }
    if let Some(nm) = &answer.no_match {
        outln!("{}{}", nm.message, nm.nearest_text());
        return Ok(());
    }
    for (m, goal) in answer.matches.iter().zip(&goals) {
        outln!(
            "{:>2}. object {} {} ({:?}) score {:.3}, goal node {}",
            m.rank,
            m.object,
            m.label,
            m.caption,
            m.score,
            goal.map_or("none".to_string(), |g| g.to_string())
        );
        outln!("    {}", m.explain_line());
    }
    Ok(())
}

fn render(a: cli::RenderArgs) -> Result<()> {
    use opg_core::NavNodeId;
    use opg_core::route::Router;
    opg_viz::PictureFormat::from_path(&a.output)?;
    let (graph, _) = load_graph(&a.graph)?;
    let route = match a.route {
        Some((from, to)) => {
            let router = Router::new(&graph.path)?;
            Some(
                router
                    .astar(NavNodeId(from), NavNodeId(to))
                    .with_context(|| format!("routing on {}", a.graph.display()))?,
            )
        }
        None => None,
    };
    let opts = opg_viz::graph::GraphRenderOptions {
        width_px: a.width,
        labels: !a.no_labels,
        route: route.as_ref().map(|r| r.nodes.clone()),
        title: None,
    };
    opg_viz::graph::render_graph_to_file(&graph, &opts, &a.output)?;
    if a.out.json {
        return print_json(&serde_json::json!({
            "graph": a.graph,
            "output": a.output,
            "route": route,
        }));
    }
    match &route {
        Some(r) => outln!(
            "{} → {} (route of {} nodes, {:.2} m)",
            a.graph.display(),
            a.output.display(),
            r.nodes.len(),
            r.length_m
        ),
        None => outln!("{} → {}", a.graph.display(), a.output.display()),
    }
    Ok(())
}

fn export(a: cli::ExportArgs) -> Result<()> {
    use opg_core::graph::export::ExportFormat;
    let (graph, _) = load_graph(&a.graph)?;
    let (format, name) = match a.format {
        cli::ExportFormatArg::Json => (ExportFormat::Json, "json"),
        cli::ExportFormatArg::Graphml => (ExportFormat::Graphml, "graphml"),
        cli::ExportFormatArg::Dot => (ExportFormat::Dot, "dot"),
    };
    let doc = opg_core::graph::export::export(&graph, format);
    let Some(out) = &a.output else {
        out!("{doc}");
        return Ok(());
    };
    opg_core::atomic::write_atomic(out, doc.as_bytes())
        .with_context(|| format!("writing {}", out.display()))?;
    if a.out.json {
        return print_json(&serde_json::json!({
            "graph": a.graph,
            "output": out,
            "format": name,
            "bytes": doc.len(),
        }));
    }
    outln!(
        "{} → {} ({name}, {} bytes)",
        a.graph.display(),
        out.display(),
        doc.len()
    );
    Ok(())
}

fn sim_nav(a: cli::SimNavArgs) -> Result<()> {
    use opg_sim::nav::{NavConfig, NavStop, SimNav, TransitionEnd};
    let t0 = Instant::now();
    let setup = SimNav::load(&a.scene, &a.graph, a.recording.as_deref())?;
    let notes = &setup.notes;
    let recording = setup.recording.as_deref();
    let mut cfg = NavConfig::default();
    cfg.robot.kinematics = match a.kinematics {
        cli::KinematicsArg::Unicycle => opg_sim::robot::Kinematics::Unicycle,
        cli::KinematicsArg::Holonomic => opg_sim::robot::Kinematics::Holonomic,
    };
    let servo = opg_servo::ServoMode::from(a.servo);
    cfg.navigator.set_servo_mode(servo);
    let run = setup.run(a.from, a.to, &cfg, a.seed)?;
    let (route, outcome) = (&run.route, &run.outcome);
    if let Some(out) = &a.render {
        let path_map: Vec<[f64; 2]> = outcome.path.iter().map(|p| setup.to_map(p)).collect();
        let opts = opg_viz::graph::GraphRenderOptions {
            route: Some(route.nodes.clone()),
            ..Default::default()
        };
        opg_viz::nav::render_nav_to_file(&setup.graph, &opts, &path_map, out)?;
    }
    let wall_s = t0.elapsed().as_secs_f64();
    if a.out.json {
        #[derive(Serialize)]
        struct Out<'a> {
            scene: &'a Path,
            graph: &'a Path,
            recording: Option<&'a Path>,
            aligned: bool,
            from: u32,
            to: u32,
            kinematics: &'a str,
            servo: &'a str,
            seed: u64,
            #[serde(flatten)]
            outcome: &'a opg_sim::nav::NavOutcome,
            path_length_ratio: Option<f64>,
            successes: usize,
            render: Option<&'a Path>,
            notes: &'a [String],
            wall_s: f64,
        }
        return print_json(&Out {
            scene: &a.scene,
            graph: &a.graph,
            recording,
            aligned: run.aligned,
            from: a.from,
            to: a.to,
            kinematics: match a.kinematics {
                cli::KinematicsArg::Unicycle => "unicycle",
                cli::KinematicsArg::Holonomic => "holonomic",
            },
            servo: servo.name(),
            seed: a.seed,
            outcome,
            path_length_ratio: outcome.path_length_ratio(),
            successes: outcome.transitions.iter().filter(|t| t.success()).count(),
            render: a.render.as_deref(),
            notes,
            wall_s,
        });
    }
    for n in notes {
        eprintln!("note: {n}");
    }
    let ids: Vec<String> = route.nodes.iter().map(|n| n.to_string()).collect();
    outln!(
        "route {} → {}: {} nodes, {:.2} m on the graph\n  {}",
        a.from,
        a.to,
        route.nodes.len(),
        route.length_m,
        ids.join(" → ")
    );
    match outcome.stop {
        NavStop::Arrived => outln!(
            "outcome: reached node {} ({:.2} m from its true position)",
            a.to,
            outcome.final_error_m
        ),
        NavStop::Timeout { detail } => outln!(
            "outcome: stopped by a timeout ({detail:?}), {:.2} m from the goal",
            outcome.final_error_m
        ),
        NavStop::RelocalisationLimit { relocalisations } => outln!(
            "outcome: gave up after {relocalisations} re-localisations, {:.2} m from the goal",
            outcome.final_error_m
        ),
        NavStop::NotLocalised { attempts } => {
            outln!("outcome: the start was not localised ({attempts} attempts)")
        }
        NavStop::NoRoute { from, to } => outln!("outcome: no route from node {from} to {to}"),
    }
    outln!("transitions (end error to the node's true position; ✓ within 0.3 m):");
    for (i, t) in outcome.transitions.iter().enumerate() {
        let end = match t.end {
            TransitionEnd::Reached => "reached",
            TransitionEnd::Abandoned => "lost, re-planned",
            TransitionEnd::NotReached => "not reached",
        };
        let err = t
            .end_error_m
            .map_or("—".to_string(), |e| format!("{e:.2} m"));
        outln!(
            "  {:>2}. node {:>4} {:<6} {:<16} {:>8} {:>6.1} s {}",
            i + 1,
            t.node,
            format!("{:?}", t.kind).to_lowercase(),
            end,
            err,
            t.time_s,
            if t.success() { "✓" } else { "" }
        );
    }
    if !outcome.skipped_relays.is_empty() {
        let s: Vec<String> = outcome
            .skipped_relays
            .iter()
            .map(|n| n.to_string())
            .collect();
        outln!(
            "  skipped relays (too few usable snapshot keypoints): {}",
            s.join(", ")
        );
    }
    outln!(
        "driven {:.2} m vs {:.2} m on the graph (ratio {}), {:.1} s simulated in {} steps, {} re-localisations, {} blocked steps ({wall_s:.2} s)",
        outcome.driven_length_m,
        outcome.graph_path_length_m,
        outcome
            .path_length_ratio()
            .map_or("—".into(), |r| format!("{r:.2}")),
        outcome.time_s,
        outcome.steps,
        outcome.relocalisations,
        outcome.blocked_steps
    );
    if let Some(out) = &a.render {
        outln!("map with the driven path → {}", out.display());
    }
    Ok(())
}

fn ros_run(a: cli::RosRunArgs) -> Result<()> {
    let mut params = match &a.params {
        Some(p) => opg_ros::NodeParams::load(p)?,
        None => opg_ros::NodeParams::default(),
    };
    if a.sim_time {
        params.use_sim_time = true;
        params.stamped_cmd_vel = true;
    }
    if a.domain_id.is_some() {
        params.domain_id = a.domain_id;
    }
    let (graph, _) = load_graph(&a.graph)?;
    let core = opg_ros::NodeCore::new(std::sync::Arc::new(graph), params.clone())
        .with_context(|| format!("preparing {}", a.graph.display()))?;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone()).context("installing the Ctrl-C handler")?;
    }
    let duration = match a.duration {
        Some(d) if d.is_finite() && d > 0.0 => Some(std::time::Duration::from_secs_f64(d)),
        Some(d) => bail!("--duration {d}: must be a positive number of seconds"),
        None => None,
    };
    let sim_duration = match a.sim_duration {
        Some(d) if d.is_finite() && d > 0.0 => Some(std::time::Duration::from_secs_f64(d)),
        Some(d) => bail!("--sim-duration {d}: must be a positive number of seconds"),
        None => None,
    };
    if sim_duration.is_some() && !params.use_sim_time {
        bail!("--sim-duration needs simulated time (--sim-time, or use_sim_time: true)");
    }
    if !a.out.json {
        eprintln!(
            "opg ros run: {} on DDS domain {} ({}), topics {} → {}; Ctrl-C stops",
            a.graph.display(),
            opg_ros::dds::domain_id(params.domain_id),
            if params.use_sim_time {
                "sim time"
            } else {
                "system clock"
            },
            params.topics.detections,
            params.topics.cmd_vel,
        );
    }
    let opts = opg_ros::RunOptions {
        loopback_only: a.loopback_only,
        record: a.record.clone(),
        duration,
        sim_duration,
        stop: Some(stop),
        exit_when_done: a.exit_when_done,
    };
    let summary = opg_ros::run(core, &opts)?;
    if a.out.json {
        return print_json(&summary);
    }
    outln!(
        "stopped: state {}, {} messages received ({} dropped as bad), {} commands sent{}",
        summary.state,
        summary.received,
        summary.dropped,
        summary.commands,
        summary
            .record
            .as_ref()
            .map(|p| format!(
                ", {} messages recorded to {}",
                summary.recorded,
                p.display()
            ))
            .unwrap_or_default()
    );
    Ok(())
}

fn ros_sim(a: cli::RosSimArgs) -> Result<()> {
    use opg::ros_sim::{Faults, RosSimOptions};
    let setup = opg_sim::nav::SimNav::load(&a.scene, &a.graph, a.recording.as_deref())?;
    for n in &setup.notes {
        eprintln!("note: {n}");
    }
    let start = match (a.start, a.start_node) {
        (Some([x, y, yaw]), _) => opg_core::geometry::Pose2::new(x, y, yaw),
        (None, node) => {
            let id = setup.check_node("--start-node", node.unwrap_or(0))?;
            let p = setup.graph.path.nodes[id.index()].position_xy_m;
            let w = match &setup.alignment {
                Some(al) => al.to_world(&opg_core::geometry::Pose2::new(p[0], p[1], 0.0)),
                None => opg_core::geometry::Pose2::new(p[0], p[1], 0.0),
            };
            opg_core::geometry::Pose2::new(w.x_m, w.y_m, 0.0)
        }
    };
    for (name, v) in [
        ("--drop", a.drop),
        ("--duplicate", a.duplicate),
        ("--reorder", a.reorder),
    ] {
        if !(0.0..=1.0).contains(&v) {
            bail!("{name} {v}: must be a fraction in [0, 1]");
        }
    }
    if !(a.delay.is_finite() && a.delay >= 0.0 && a.max_time.is_finite() && a.max_time > 0.0) {
        bail!("--delay must be ≥ 0 and --max-time > 0 (seconds)");
    }
    if let Some(t) = a.restart_participant_at
        && !(t.is_finite() && t > 0.0)
    {
        bail!("--restart-participant-at {t}: must be a positive number of simulated seconds");
    }
    let opts = RosSimOptions {
        domain: opg_ros::dds::domain_id(a.domain_id),
        loopback_only: a.loopback_only,
        start,
        seed: a.seed,
        goal_text: a.goal.clone(),
        target: a.target,
        max_time_s: a.max_time,
        faults: Faults {
            drop: a.drop,
            delay_s: a.delay,
            duplicate: a.duplicate,
            reorder: a.reorder,
        },
        restart_participant_at_s: a.restart_participant_at,
        resend_goal: a.resend_goal,
        ..RosSimOptions::default()
    };
    let report = opg::ros_sim::run(&setup, &opts)?;
    if a.out.json {
        return print_json(&report);
    }
    outln!(
        "simulated robot: {} steps ({:.1} s), {} commands ({} replies missed), node state {}{}",
        report.steps,
        report.time_s,
        report.commands,
        report.missed_replies,
        report.state,
        if report.reason.is_empty() {
            String::new()
        } else {
            format!(" ({})", report.reason)
        }
    );
    outln!(
        "final pose ({:.2}, {:.2}, {:.2} rad), driven {:.2} m",
        report.final_pose[0],
        report.final_pose[1],
        report.final_pose[2],
        report.driven_length_m
    );
    if report.participant_restarts + report.node_restarts > 0 {
        outln!(
            "restarts: participant {}, node {} (driven without a node: {:.2} m)",
            report.participant_restarts,
            report.node_restarts,
            report.driven_without_node_m
        );
    }
    if let (Some(d), Some(ok)) = (report.target_distance_m, report.success) {
        outln!(
            "target {}: {:.2} m from its centre — {}",
            a.target.unwrap_or_default(),
            d,
            if ok {
                "success (≤ 1.0 m)"
            } else {
                "not within 1.0 m"
            }
        );
    }
    Ok(())
}

/// DDS never leaves the machine (docs/ros.md, the network rule): runs this same command again
/// in a fresh user and network namespace with only loopback, up, and exits with its status.
fn rerun_in_loopback_namespace(why: &str) -> Result<()> {
    const MARK: &str = "OPG_IN_LOOPBACK_NAMESPACE";
    if std::env::var_os(MARK).is_some() {
        bail!("{why}: still not in a loopback-only network namespace after `unshare -rn`");
    }
    let exe = std::env::current_exe().context("finding this program to re-run it")?;
    let status = std::process::Command::new("unshare")
        .args(["-rn", "sh", "-c", "ip link set lo up && exec \"$0\" \"$@\""])
        .arg(exe)
        .args(std::env::args_os().skip(1))
        .env(MARK, "1")
        .status()
        .with_context(|| {
            format!(
                "{why} starts DDS participants, which must stay on this machine: running \
                 `unshare -rn` for a loopback-only network namespace (util-linux) failed; \
                 give --loopback-only to restrict them to 127.0.0.1 instead"
            )
        })?;
    std::process::exit(status.code().unwrap_or(1));
}
