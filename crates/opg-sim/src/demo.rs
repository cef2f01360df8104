//! `opg demo`: the main job on the bundled fixture. Today: scene → recording → read back →
//! map (fused objects) → picture; later issues extend it to the whole chain (build → query →
//! localise → route → simulate → render).

use crate::record::{RecordConfig, record_scene};
use crate::render::{RenderOptions, render_scene_to_file};
use crate::world::Scene;
use opg_core::recording::{WriteOptions, read_recording};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// What the demo did, with the files it wrote.
#[derive(Clone, Debug, Serialize)]
pub struct DemoSummary {
    /// Scene name.
    pub scene: String,
    /// Rooms, doors, objects of the scene.
    pub rooms: usize,
    /// Doors of the scene.
    pub doors: usize,
    /// Objects of the scene.
    pub objects: usize,
    /// The scene file written.
    pub scene_file: PathBuf,
    /// The recording written.
    pub recording: PathBuf,
    /// Frames recorded (and read back).
    pub frames: u64,
    /// Segments recorded.
    pub segments: u64,
    /// Detections recorded.
    pub detections: u64,
    /// Path length of the exploration (m).
    pub path_length_m: f64,
    /// Size of the recording (bytes).
    pub recording_bytes: u64,
    /// The fused segment file written.
    pub fused: PathBuf,
    /// Objects fused from the recording.
    pub fused_objects: usize,
    /// The picture written.
    pub picture: PathBuf,
    /// The stages that ran, in order.
    pub stages: Vec<String>,
}

impl DemoSummary {
    /// A one-screen text summary.
    pub fn to_text(&self) -> String {
        format!(
            "opg demo — {scene}\n\
             \x20 scene      {rooms} rooms, {doors} doors, {objects} objects → {sf}\n\
             \x20 recording  {frames} frames over {len:.1} m: {seg} segments, {det} detections → {rec} ({mb:.1} MB, read back OK)\n\
             \x20 map        {fo} fused objects → {fused}\n\
             \x20 picture    {pic}\n\
             \x20 stages     {stages}\n",
            scene = self.scene,
            rooms = self.rooms,
            doors = self.doors,
            objects = self.objects,
            sf = self.scene_file.display(),
            frames = self.frames,
            len = self.path_length_m,
            seg = self.segments,
            det = self.detections,
            rec = self.recording.display(),
            mb = self.recording_bytes as f64 / 1e6,
            fo = self.fused_objects,
            fused = self.fused.display(),
            pic = self.picture.display(),
            stages = self.stages.join(" → "),
        )
    }
}

/// Why the demo failed (the stage and its error).
#[derive(Debug, thiserror::Error)]
#[error("demo, stage {stage}: {message}")]
pub struct DemoError {
    /// The stage that failed.
    pub stage: &'static str,
    /// Its error.
    pub message: String,
}

fn stage<T, E: std::fmt::Display>(stage: &'static str, r: Result<T, E>) -> Result<T, DemoError> {
    r.map_err(|e| DemoError {
        stage,
        message: e.to_string(),
    })
}

/// Runs the demo into `out` (created if missing) on `scene` (default: the fixture apartment).
pub fn run(
    out: &Path,
    scene: Option<&Path>,
    seed: u64,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<DemoSummary, DemoError> {
    stage("prepare", std::fs::create_dir_all(out))?;
    let scene = match scene {
        Some(p) => stage("load scene", Scene::load(p))?,
        None => stage("load fixture", crate::fixtures::apartment())?,
    };
    let scene_file = out.join("scene.scene.json");
    stage("save scene", scene.save(&scene_file))?;
    let recording = out.join("run.mcap");
    let cfg = RecordConfig {
        seed,
        ..Default::default()
    };
    let outcome = stage(
        "record",
        record_scene(&scene, &cfg, &recording, &WriteOptions::default(), progress),
    )?;
    let back = stage("read back", read_recording(&recording))?;
    if back.frames.len() as u64 != outcome.summary.frames {
        return Err(DemoError {
            stage: "read back",
            message: format!(
                "wrote {} frames, read {}",
                outcome.summary.frames,
                back.frames.len()
            ),
        });
    }
    let mapper_cfg = opg_core::mapping::MapperConfig::default();
    let result = stage(
        "map",
        opg_core::mapping::map_frames(back.frames.iter(), &mapper_cfg, None),
    )?;
    let fused = out.join("run.fused");
    let fused_objects = result.objects.len();
    let file = opg_core::fused::FusedFile {
        source: back.meta.scene.clone(),
        mapper_config_json: serde_json::to_string(&mapper_cfg).expect("config serialises"),
        result,
    };
    stage("save map", file.save(&fused))?;
    let trajectory = back
        .frames
        .iter()
        .filter_map(|f| {
            f.world_from_base_truth
                .map(|p| [p.translation[0], p.translation[1]])
        })
        .collect();
    let picture = out.join("map.png");
    let opts = RenderOptions {
        trajectory: Some(trajectory),
        title: Some(format!("{} — exploration", scene.name)),
        ..Default::default()
    };
    stage("picture", render_scene_to_file(&scene, &opts, &picture))?;
    Ok(DemoSummary {
        scene: scene.name.clone(),
        rooms: scene.rooms.len(),
        doors: scene.doors.len(),
        objects: scene.objects.len(),
        scene_file,
        recording_bytes: std::fs::metadata(&recording).map(|m| m.len()).unwrap_or(0),
        recording,
        frames: outcome.summary.frames,
        segments: outcome.summary.segments,
        detections: outcome.summary.detections,
        path_length_m: outcome.path_length_m,
        fused,
        fused_objects,
        picture,
        stages: ["scene", "record", "read back", "map", "picture"]
            .map(String::from)
            .to_vec(),
    })
}
