//! Writing rendered RGB-D frames of an exploration in the TUM RGB-D layout
//! (`docs/rgbd-layout.md`): `rgb/`, `depth/` and `label/` PNGs with their `# timestamp
//! filename` lists, the camera's true trajectory (`groundtruth.txt`) and its odometry
//! (`odometry.txt`), the intrinsics and the label → object table.
//!
//! The frames follow the same exploration as [`crate::record::record_scene`] (same
//! [`RecordConfig`]: seed, stride, frame count; same time stamps), rendered from the **true**
//! camera pose with [`crate::sensors::rgbd`]. With `sensors.camera.rgbd_depth_noise` (the
//! realistic condition) the depth images get the camera's depth noise ([`DepthNoise`], seeded
//! from the recording's seed, the frame and the row); labels, colour and poses stay exact.
//! Everything is written into a staging folder beside `dir` and renamed to `dir` at the end, so
//! an error leaves nothing behind.

use crate::record::{RecordConfig, mix, plan};
use crate::sensors::rgbd::{DepthNoise, RgbdConfig, RgbdError, RgbdFrame, RgbdScene, object_label};
use crate::sensors::{SensorConfig, SensorError, check_intrinsics, world_from_camera};
use crate::trajectory::TrajectoryError;
use crate::world::Scene;
use nalgebra::Isometry3;
use opg_core::geometry::Pose2;
use opg_core::recording::CameraIntrinsics;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Metres per raw unit of a depth PNG (TUM: `depth_m = raw / 5000`). Open3D's `depth_scale`
/// is the inverse (5000).
pub const DEPTH_SCALE_M: f64 = 1.0 / 5000.0;
/// The deepest depth a 16-bit TUM depth PNG holds (m).
pub const MAX_TUM_DEPTH_M: f64 = u16::MAX as f64 * DEPTH_SCALE_M;
/// The `format` of `intrinsics.json`, which also marks a folder as this writer's output.
pub const RGBD_FORMAT: &str = "opg.rgbd";
/// The `format` of `labels.json`.
pub const LABELS_FORMAT: &str = "opg.rgbd.labels";
/// The version of both files.
pub const RGBD_VERSION: u32 = 1;
/// The stream of the record seed the rendered depth noise draws from (each frame `i` then seeds
/// with `mix(mix(seed, RGBD_NOISE_STREAM), i)`, each row its own ChaCha8 stream).
const RGBD_NOISE_STREAM: u64 = 0x5247_4244_6e6f_6973; // "RGBDnois"

/// How the RGB-D frames are rendered and written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RgbdOptions {
    /// The camera's intrinsics (default: the simulated camera's, 640×480, 90° horizontal).
    pub intrinsics: CameraIntrinsics,
    /// The renderer (maximum depth, ceiling); `max_depth_m` at most [`MAX_TUM_DEPTH_M`].
    pub render: RgbdConfig,
    /// Replace `dir` when it holds an earlier output of this writer.
    pub overwrite: bool,
    /// Frames rendered together in one parallel batch (memory ∝ batch).
    pub batch_frames: usize,
    /// The name of the sensor condition `RecordConfig::sensors` came from (`standard`,
    /// `realistic`), written into `intrinsics.json` unless it is `standard`. The noise itself
    /// follows the sensors (`camera.rgbd_depth_noise`), not this name.
    pub condition: String,
}

impl Default for RgbdOptions {
    fn default() -> Self {
        RgbdOptions {
            intrinsics: SensorConfig::default().intrinsics,
            render: RgbdConfig::default(),
            overwrite: false,
            batch_frames: 16,
            condition: "standard".into(),
        }
    }
}

/// The intrinsics `k` for an image of `width × height` px: focal lengths and principal point
/// scaled by the same factors as the image, so the field of view stays.
pub fn scaled_intrinsics(k: &CameraIntrinsics, width: u32, height: u32) -> CameraIntrinsics {
    let (sx, sy) = (
        f64::from(width) / f64::from(k.width.max(1)),
        f64::from(height) / f64::from(k.height.max(1)),
    );
    CameraIntrinsics {
        width,
        height,
        fx: k.fx * sx,
        fy: k.fy * sy,
        cx: k.cx * sx,
        cy: k.cy * sy,
    }
}

/// Why an RGB-D folder could not be written.
#[derive(Debug, thiserror::Error)]
pub enum RgbdRecordError {
    /// The intrinsics, the renderer's or the sensors' settings are unusable.
    #[error(transparent)]
    Render(#[from] RgbdError),
    /// No exploration could be planned.
    #[error(transparent)]
    Trajectory(#[from] TrajectoryError),
    /// The maximum depth is beyond what a TUM depth PNG holds.
    #[error(
        "rgbd.max_depth_m is {max_depth_m} m; a 16-bit TUM depth PNG (1/5000 m a unit) holds at \
         most {MAX_TUM_DEPTH_M} m, so give a smaller maximum depth"
    )]
    DepthRange {
        /// The configured maximum depth (m).
        max_depth_m: f64,
    },
    /// An object's label does not fit a 16-bit label PNG.
    #[error(
        "object {object_id}'s label {label} is over 65535, the most a 16-bit label PNG holds; \
         renumber the scene's objects"
    )]
    LabelRange {
        /// The object.
        object_id: u32,
        /// Its label (id + 1).
        label: u64,
    },
    /// Frames closer together than TUM's microsecond stamps tell apart.
    #[error(
        "frames are {period_ns} ns apart; TUM stamps have microseconds, so the frame period must \
         be at least 1000 ns"
    )]
    FramePeriod {
        /// The period between kept frames (ns).
        period_ns: u64,
    },
    /// The output folder exists and has files in it.
    #[error(
        "{path} exists and is not empty; give a new or empty folder, or --overwrite to replace an \
         earlier RGB-D output there"
    )]
    NotEmpty {
        /// The folder.
        path: String,
    },
    /// `--overwrite` was asked for a folder this writer did not make.
    #[error(
        "{path} is not an opg RGB-D folder (no intrinsics.json with format \"{RGBD_FORMAT}\"); \
         --overwrite replaces only those, so remove or rename it yourself"
    )]
    NotRgbdOutput {
        /// The folder.
        path: String,
    },
    /// The output path exists and is not a folder.
    #[error("{path} exists and is not a folder; give a folder path")]
    NotAFolder {
        /// The path.
        path: String,
    },
    /// A read or write failed.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// A PNG could not be encoded.
    #[error("{path}: PNG encoding failed: {message}")]
    Png {
        /// The image (relative to the output folder).
        path: String,
        /// The encoder's message.
        message: String,
    },
}

impl From<SensorError> for RgbdRecordError {
    fn from(e: SensorError) -> Self {
        RgbdRecordError::Render(RgbdError::Config(e))
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> RgbdRecordError + '_ {
    move |source| RgbdRecordError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// What an RGB-D run wrote.
#[derive(Clone, Debug, Serialize)]
pub struct RgbdOutcome {
    /// The folder.
    pub dir: String,
    /// Frames written (each an RGB, a depth and a label PNG).
    pub frames: usize,
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Entries of `labels.json` (one per scene object).
    pub labels: usize,
    /// Bytes written in all.
    pub bytes: u64,
    /// Length of the true path (m).
    pub path_length_m: f64,
}

/// One frame's encoded images and pose lines.
struct Encoded {
    stamp: String,
    rgb: Vec<u8>,
    depth: Vec<u8>,
    label: Vec<u8>,
    truth: String,
    odom: String,
}

/// Renders the exploration of `scene` and writes it to `dir` in the TUM RGB-D layout.
///
/// # Arguments
/// * `cfg` — the recording's settings: seed, exploration, `frame_stride`, `max_frames`, the
///   camera mount (`sensors.mount`);
/// * `opts` — intrinsics, renderer, `overwrite`;
/// * `dir` — created (with its parents); it must not exist, be empty, or (with `overwrite`)
///   hold an earlier output of this function;
/// * `progress` — called with (frames done, frames in all) after each batch.
///
/// # Returns
/// What was written; on error nothing is left at `dir` (an earlier output stays as it was).
///
/// # Complexity
/// O(frames · width · height · log n) for n scene primitives; frames and rows in parallel, the
/// bytes independent of the thread count.
pub fn record_rgbd(
    scene: &Scene,
    cfg: &RecordConfig,
    opts: &RgbdOptions,
    dir: &Path,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<RgbdOutcome, RgbdRecordError> {
    cfg.sensors.validate()?;
    check_intrinsics(&opts.intrinsics)?;
    opts.render.validate()?;
    if opts.render.max_depth_m > MAX_TUM_DEPTH_M {
        return Err(RgbdRecordError::DepthRange {
            max_depth_m: opts.render.max_depth_m,
        });
    }
    if let Some(o) = (scene.objects.iter()).find(|o| u64::from(o.id) + 1 > u64::from(u16::MAX)) {
        return Err(RgbdRecordError::LabelRange {
            object_id: o.id,
            label: u64::from(o.id) + 1,
        });
    }
    let target = Target::check(dir, opts.overwrite)?;
    let renderer = RgbdScene::new(scene, &opts.render)?;
    let traj = plan(scene, cfg)?;
    let n = traj.truth.len();
    // The recording's time line (record::record_scene): a strided run has gaps, not a faster
    // robot.
    let period_ns = cfg.exploration.frame_period_ns * cfg.frame_stride.max(1) as u64;
    if n > 1 && period_ns < 1000 {
        return Err(RgbdRecordError::FramePeriod { period_ns });
    }

    let staging = target.staging()?;
    let root = staging.path();
    for sub in ["rgb", "depth", "label"] {
        let p = root.join(sub);
        std::fs::create_dir(&p).map_err(io(&p))?;
    }
    let mut lists = Lists::new(scene);
    let batch = opts.batch_frames.max(1);
    let mount = &cfg.sensors.mount;
    let noise = DepthNoise::of(&cfg.sensors.camera);
    let noise_seed = mix(cfg.seed, RGBD_NOISE_STREAM);
    for start in (0..n).step_by(batch) {
        let end = (start + batch).min(n);
        let frames: Vec<Encoded> = (start..end)
            .into_par_iter()
            .map(|i| {
                let stamp = tum_stamp(i as u64 * period_ns);
                let truth = world_from_camera(&traj.truth[i], mount);
                let mut frame = renderer.render(&truth, &opts.intrinsics)?;
                if let Some(noise) = &noise {
                    let (min, max) = (DEPTH_SCALE_M, opts.render.max_depth_m);
                    noise.apply(&mut frame, mix(noise_seed, i as u64), min, max);
                }
                encode(stamp, &frame, &truth, &traj.odom[i], cfg)
            })
            .collect::<Result<_, RgbdRecordError>>()?;
        for f in frames {
            lists.add(root, f)?;
        }
        progress(end as u64, n as u64);
    }
    lists.finish(root, scene, cfg, opts, noise, n)?;
    let outcome = RgbdOutcome {
        dir: dir.display().to_string(),
        frames: n,
        width: opts.intrinsics.width,
        height: opts.intrinsics.height,
        labels: scene.objects.len(),
        bytes: lists.bytes,
        // `+ 0.0`: an empty sum is -0.0, which would print as "-0.0 m".
        path_length_m: traj.length_m() + 0.0,
    };
    target.commit(staging)?;
    Ok(outcome)
}

/// TUM's stamp: seconds with 6 decimals (microseconds, truncated).
fn tum_stamp(ns: u64) -> String {
    format!("{}.{:06}", ns / 1_000_000_000, (ns % 1_000_000_000) / 1000)
}

/// A TUM trajectory line: `timestamp tx ty tz qx qy qz qw` of `world_from_camera` (the optical
/// frame in the world frame), the quaternion with `qw ≥ 0`.
fn tum_pose_line(stamp: &str, world_from_camera: &Isometry3<f64>) -> String {
    let t = world_from_camera.translation.vector;
    let mut q = world_from_camera.rotation.into_inner().coords; // (x, y, z, w)
    if q.w < 0.0 {
        q = -q;
    }
    let v = [t.x, t.y, t.z, q.x, q.y, q.z, q.w].map(fixed6);
    format!("{stamp} {}\n", v.join(" "))
}

/// `x` with 6 decimals, never `-0.000000` (a tiny negative rounds to plain zero).
fn fixed6(x: f64) -> String {
    let s = format!("{x:.6}");
    match s.strip_prefix('-') {
        Some(rest) if rest.bytes().all(|b| b == b'0' || b == b'.') => rest.to_string(),
        _ => s,
    }
}

/// The three PNGs and the two pose lines of one frame.
fn encode(
    stamp: String,
    frame: &RgbdFrame,
    truth: &Isometry3<f64>,
    odom: &Pose2,
    cfg: &RecordConfig,
) -> Result<Encoded, RgbdRecordError> {
    let depth: Vec<u8> = (frame.depth_m.iter())
        .flat_map(|z| {
            let raw = (f64::from(*z) / DEPTH_SCALE_M).round().clamp(0.0, 65535.0) as u16;
            raw.to_be_bytes() // PNG stores 16-bit samples big-endian
        })
        .collect();
    let label: Vec<u8> = (frame.labels.iter())
        // Every label fits: `record_rgbd` refused ids over 65534 before rendering.
        .flat_map(|l| u16::try_from(*l).unwrap_or(u16::MAX).to_be_bytes())
        .collect();
    let png = |what: &str, color, bits, data: &[u8]| {
        encode_png(frame.width, frame.height, color, bits, data).map_err(|e| RgbdRecordError::Png {
            path: format!("{what}/{stamp}.png"),
            message: e.to_string(),
        })
    };
    use png::{BitDepth, ColorType};
    Ok(Encoded {
        rgb: png("rgb", ColorType::Rgb, BitDepth::Eight, &frame.rgb)?,
        depth: png("depth", ColorType::Grayscale, BitDepth::Sixteen, &depth)?,
        label: png("label", ColorType::Grayscale, BitDepth::Sixteen, &label)?,
        truth: tum_pose_line(&stamp, truth),
        odom: tum_pose_line(&stamp, &world_from_camera(odom, &cfg.sensors.mount)),
        stamp,
    })
}

/// One PNG in memory (fixed settings, so the same pixels give the same bytes).
fn encode_png(
    width: u32,
    height: u32,
    color: png::ColorType,
    bits: png::BitDepth,
    data: &[u8],
) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, width, height);
    enc.set_color(color);
    enc.set_depth(bits);
    enc.set_compression(png::Compression::Fast);
    let mut w = enc.write_header()?;
    w.write_image_data(data)?;
    w.finish()?;
    Ok(out)
}

/// The lists under construction and the bytes written so far.
struct Lists {
    rgb: String,
    depth: String,
    label: String,
    truth: String,
    odom: String,
    bytes: u64,
}

impl Lists {
    fn new(scene: &Scene) -> Lists {
        let about = format!(
            "# scene: {} (opg {} simulator)\n",
            scene.name,
            env!("CARGO_PKG_VERSION")
        );
        let list = |what: &str| format!("# {what}\n{about}# timestamp filename\n");
        let poses = |what: &str| format!("# {what}\n{about}# timestamp tx ty tz qx qy qz qw\n");
        Lists {
            rgb: list("color images"),
            depth: list("depth maps (16-bit, depth_m = raw / 5000, 0 = no reading)"),
            label: list("instance label images (16-bit, 0 = background, see labels.json)"),
            truth: poses("ground truth trajectory (camera optical frame in the world frame)"),
            odom: poses("odometry trajectory (camera optical frame, drifting odometry)"),
            bytes: 0,
        }
    }

    fn add(&mut self, root: &Path, f: Encoded) -> Result<(), RgbdRecordError> {
        let images = [
            ("rgb", &f.rgb, &mut self.rgb),
            ("depth", &f.depth, &mut self.depth),
            ("label", &f.label, &mut self.label),
        ];
        for (sub, bytes, list) in images {
            let name = format!("{sub}/{}.png", f.stamp);
            self.bytes += write_file(&root.join(&name), bytes)?;
            list.push_str(&format!("{} {name}\n", f.stamp));
        }
        self.truth.push_str(&f.truth);
        self.odom.push_str(&f.odom);
        Ok(())
    }

    fn finish(
        &mut self,
        root: &Path,
        scene: &Scene,
        cfg: &RecordConfig,
        opts: &RgbdOptions,
        noise: Option<DepthNoise>,
        frames: usize,
    ) -> Result<(), RgbdRecordError> {
        let k = &opts.intrinsics;
        let intrinsics = IntrinsicsFile {
            format: RGBD_FORMAT.into(),
            version: RGBD_VERSION,
            width: k.width,
            height: k.height,
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
            depth_scale: DEPTH_SCALE_M,
            max_depth_m: opts.render.max_depth_m,
            conventions: CONVENTIONS.into(),
            scene: scene.name.clone(),
            seed: cfg.seed,
            frames,
            condition: (opts.condition != "standard").then(|| opts.condition.clone()),
            depth_noise: noise.map(|noise| DepthNoiseFile {
                model: DEPTH_NOISE_MODEL.into(),
                noise,
            }),
        };
        let mut objects: Vec<_> = scene.objects.iter().collect();
        objects.sort_by_key(|o| o.id);
        let labels = LabelsFile {
            format: LABELS_FORMAT.into(),
            version: RGBD_VERSION,
            background: crate::sensors::rgbd::BACKGROUND_LABEL,
            labels: (objects.iter())
                .filter_map(|o| {
                    Some(LabelEntry {
                        label: object_label(o.id)?,
                        object_id: o.id,
                        category: o.category.clone(),
                        caption: o.caption.clone(),
                        room: o.room,
                    })
                })
                .collect(),
        };
        let files: [(&str, Vec<u8>); 8] = [
            ("rgb.txt", std::mem::take(&mut self.rgb).into_bytes()),
            ("depth.txt", std::mem::take(&mut self.depth).into_bytes()),
            ("label.txt", std::mem::take(&mut self.label).into_bytes()),
            (
                "groundtruth.txt",
                std::mem::take(&mut self.truth).into_bytes(),
            ),
            ("odometry.txt", std::mem::take(&mut self.odom).into_bytes()),
            ("intrinsics.json", pretty_json(&intrinsics)),
            ("labels.json", pretty_json(&labels)),
            ("README.md", readme(noise).into_bytes()),
        ];
        for (name, bytes) in files {
            self.bytes += write_file(&root.join(name), &bytes)?;
        }
        Ok(())
    }
}

/// Writes a file into the staging folder; returns its size.
fn write_file(path: &Path, bytes: &[u8]) -> Result<u64, RgbdRecordError> {
    std::fs::write(path, bytes).map_err(io(path))?;
    Ok(bytes.len() as u64)
}

/// Pretty JSON with a final newline.
fn pretty_json<T: Serialize>(v: &T) -> Vec<u8> {
    let mut out = serde_json::to_vec_pretty(v).expect("plain structs serialise");
    out.push(b'\n');
    out
}

/// What `intrinsics.json` holds.
#[derive(Serialize, Deserialize)]
struct IntrinsicsFile {
    format: String,
    version: u32,
    width: u32,
    height: u32,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    /// Metres per raw depth unit.
    depth_scale: f64,
    max_depth_m: f64,
    conventions: String,
    scene: String,
    seed: u64,
    frames: usize,
    /// The sensor condition, when not `standard` (a standard folder keeps its earlier bytes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    condition: Option<String>,
    /// The depth images' noise; absent when they are noise-free (the standard condition).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    depth_noise: Option<DepthNoiseFile>,
}

/// `intrinsics.json`'s `depth_noise`: the model in words and its two σ terms.
#[derive(Serialize, Deserialize)]
struct DepthNoiseFile {
    model: String,
    #[serde(flatten)]
    noise: DepthNoise,
}

const DEPTH_NOISE_MODEL: &str = "depth_m = z * (1 + (sigma_fraction + sigma_quadratic_per_m * z) \
    * N(0, 1)) for the true z-depth z, i.e. sigma(z) = sigma_fraction * z + sigma_quadratic_per_m \
    * z^2 (m); seeded per frame and row; a reading at or beyond max_depth_m is 0 (not seen); \
    labels, rgb, groundtruth and odometry are not affected";

/// What `labels.json` holds.
#[derive(Serialize)]
struct LabelsFile {
    format: String,
    version: u32,
    background: u32,
    labels: Vec<LabelEntry>,
}

#[derive(Serialize)]
struct LabelEntry {
    label: u32,
    object_id: u32,
    category: String,
    caption: String,
    room: u32,
}

const CONVENTIONS: &str = "camera optical frame x right, y down, z forward; pixel (u, v) = \
    (column, row), pixel centres at integer coordinates; depth is z-depth along the optical \
    axis, depth_m = raw * depth_scale, 0 = no reading; back-projection x = (u - cx) * z / fx, \
    y = (v - cy) * z / fy; poses are world_from_camera in the scene's world frame (z up, m)";

/// The README written into every output folder: [`README`], and a paragraph on the depth noise
/// when there is some.
fn readme(noise: Option<DepthNoise>) -> String {
    let mut s = README.to_string();
    if let Some(n) = noise {
        s.push_str(&format!(
            "\nThe depth images are **noisy** (the sensor condition's depth noise, `depth_noise` in\n\
             `intrinsics.json`): a pixel at true depth z reads z·(1 + ({} + {}·z)·N(0, 1)), i.e.\n\
             σ(z) = {}·z + {}·z² m; a reading pushed to `max_depth_m` or beyond is 0. Labels, colour\n\
             and poses are exact.\n",
            n.sigma_fraction, n.sigma_quadratic_per_m, n.sigma_fraction, n.sigma_quadratic_per_m
        ));
    }
    s
}

/// The README's text (all of it for noise-free depth).
const README: &str = "# Simulated RGB-D frames (opg world record --rgbd)

TUM RGB-D layout (https://cvg.cit.tum.de/data/datasets/rgbd-dataset/file_formats), rendered
by ray casting the scene; see docs/rgbd-layout.md in the opg repository.

- `rgb/<stamp>.png`: 8-bit RGB, flat colour per category, headlight shading.
- `depth/<stamp>.png`: 16-bit grayscale, depth_m = raw / 5000 (z-depth along the optical axis),
  0 = nothing within `max_depth_m`.
- `label/<stamp>.png`: 16-bit grayscale instance labels, 0 = wall, floor, ceiling or nothing,
  otherwise scene object id + 1 (`labels.json`).
- `rgb.txt`, `depth.txt`, `label.txt`: `timestamp filename`, one line a frame, the same stamps.
- `groundtruth.txt`: `timestamp tx ty tz qx qy qz qw`, the true pose of the camera's optical
  centre in the world frame (world_from_camera; optical frame x right, y down, z forward; world
  z up, metres); `odometry.txt`: the same from the drifting odometry.
- `intrinsics.json`: fx fy cx cy (px, pixel centres at integer coordinates), width, height,
  depth_scale (metres per raw unit).
- Stamps: seconds from the start of the exploration, 6 decimals; equal to the stamps of
  `opg world record`'s MCAP frames with the same seed, stride and frame count.
";

/// Where the output goes and what is there now.
struct Target {
    dir: PathBuf,
    parent: PathBuf,
    existing: Existing,
}

enum Existing {
    Nothing,
    EmptyFolder,
    EarlierOutput,
}

impl Target {
    /// Checks `dir` before any work: absent, empty, or (with `overwrite`) an earlier output.
    fn check(dir: &Path, overwrite: bool) -> Result<Target, RgbdRecordError> {
        let name = || dir.display().to_string();
        let existing = match std::fs::metadata(dir) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Existing::Nothing,
            Err(e) => return Err(io(dir)(e)),
            Ok(m) if !m.is_dir() => return Err(RgbdRecordError::NotAFolder { path: name() }),
            Ok(_) => {
                let mut entries = std::fs::read_dir(dir).map_err(io(dir))?;
                if entries.next().is_none() {
                    Existing::EmptyFolder
                } else if !overwrite {
                    return Err(RgbdRecordError::NotEmpty { path: name() });
                } else if is_rgbd_output(dir) {
                    Existing::EarlierOutput
                } else {
                    return Err(RgbdRecordError::NotRgbdOutput { path: name() });
                }
            }
        };
        let parent = match dir.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        Ok(Target {
            dir: dir.to_path_buf(),
            parent,
            existing,
        })
    }

    /// A fresh staging folder beside the output (removed again if dropped).
    fn staging(&self) -> Result<tempfile::TempDir, RgbdRecordError> {
        std::fs::create_dir_all(&self.parent).map_err(io(&self.parent))?;
        let stem = (self.dir.file_name())
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "rgbd".into());
        tempfile::Builder::new()
            .prefix(&format!(".{stem}.partial-"))
            .tempdir_in(&self.parent)
            .map_err(io(&self.parent))
    }

    /// Moves the staging folder to the output path (an earlier output is removed only once the
    /// new one is in place).
    fn commit(self, staging: tempfile::TempDir) -> Result<(), RgbdRecordError> {
        let dir = &self.dir;
        let mut previous = None;
        match self.existing {
            Existing::Nothing => {}
            Existing::EmptyFolder => std::fs::remove_dir(dir).map_err(io(dir))?,
            Existing::EarlierOutput => {
                // Move it aside into a folder that is removed on drop.
                let aside = tempfile::Builder::new()
                    .prefix(".rgbd.previous-")
                    .tempdir_in(&self.parent)
                    .map_err(io(&self.parent))?;
                let to = aside.path().join("previous");
                std::fs::rename(dir, &to).map_err(io(dir))?;
                previous = Some((aside, to));
            }
        }
        if let Err(e) = std::fs::rename(staging.path(), dir) {
            if let Some((_, to)) = &previous {
                // Put the earlier output back; the error below is the one to report.
                let _ = std::fs::rename(to, dir);
            }
            return Err(io(dir)(e));
        }
        // The staging path is now `dir`: nothing left for the guard to remove.
        let _ = staging.keep();
        Ok(())
    }
}

/// Whether `dir` holds an `intrinsics.json` of [`RGBD_FORMAT`].
fn is_rgbd_output(dir: &Path) -> bool {
    #[derive(Deserialize)]
    struct Header {
        format: String,
    }
    std::fs::read(dir.join("intrinsics.json"))
        .ok()
        .and_then(|b| serde_json::from_slice::<Header>(&b).ok())
        .is_some_and(|h| h.format == RGBD_FORMAT)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    #[test]
    fn stamps_have_six_decimals() {
        assert_eq!(tum_stamp(0), "0.000000");
        assert_eq!(tum_stamp(100_000_000), "0.100000");
        assert_eq!(tum_stamp(12_345_678_999), "12.345678");
    }

    #[test]
    fn no_negative_zeros() {
        assert_eq!(fixed6(-1e-12), "0.000000");
        assert_eq!(fixed6(-0.0), "0.000000");
        assert_eq!(fixed6(-0.5), "-0.500000");
        assert_eq!(fixed6(2.0), "2.000000");
    }

    #[test]
    fn pose_lines_have_a_non_negative_w() {
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 3.0);
        let iso = Isometry3::from_parts(Translation3::new(1.0, -2.0, 1.2), q);
        let flipped = Isometry3::from_parts(
            iso.translation,
            UnitQuaternion::new_unchecked(-q.into_inner()),
        );
        let line = tum_pose_line("0.100000", &iso);
        assert_eq!(line, tum_pose_line("0.100000", &flipped));
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|s| s.parse().unwrap())
            .collect();
        assert_eq!(v.len(), 8);
        assert!(v[7] >= 0.0, "{line}");
        assert!((v[6].abs() - (1.5f64).sin()).abs() < 1e-6, "{line}");
    }

    #[test]
    fn sixteen_bit_pngs_are_big_endian() {
        let samples: [u16; 2] = [0x0102, 10_000];
        let data: Vec<u8> = samples.iter().flat_map(|s| s.to_be_bytes()).collect();
        let bytes = encode_png(
            2,
            1,
            png::ColorType::Grayscale,
            png::BitDepth::Sixteen,
            &data,
        )
        .unwrap();
        let mut reader = png::Decoder::new(std::io::Cursor::new(bytes))
            .read_info()
            .unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.bit_depth, png::BitDepth::Sixteen);
        assert_eq!(&buf[..4], &[0x01, 0x02, 0x27, 0x10]);
    }

    #[test]
    fn scaled_intrinsics_keep_the_field_of_view() {
        let k = SensorConfig::default().intrinsics;
        let s = scaled_intrinsics(&k, 160, 120);
        assert_eq!((s.width, s.height), (160, 120));
        assert!((s.cx / s.fx - k.cx / k.fx).abs() < 1e-12);
        assert!((s.cy / s.fy - k.cy / k.fy).abs() < 1e-12);
    }
}
