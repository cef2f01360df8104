//! The steps `opg map` and `opg build` share, as library calls: reading a JSON configuration
//! file ([`read_config`], one reader for every configuration, so the same bad file gets the
//! same error from every command), mapping a recording into a fused file ([`map_recording`],
//! [`map_frames_to_fused`]), and telling a recording from a fused file ([`map_or_load`]).
//!
//! The configuration reader is always built; the mapping steps need the `recording` feature.
//!
//! Nothing here reads a clock or draws a progress bar: the callers time what they want (wrap
//! the frame iterator) and get a callback per batch of frames.

#[cfg(feature = "recording")]
use crate::fused::FusedError;
use crate::fused::FusedFile;
#[cfg(feature = "recording")]
use crate::mapping::{FrameInput, MapError, Mapper, MapperConfig};
#[cfg(feature = "recording")]
use crate::recording::rosbag::{BagInput, is_opg_recording, read_rosbag};
#[cfg(feature = "recording")]
use crate::recording::{Frame, RecordingError, RecordingReader};
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// Frames read from a recording and given to the mapper at once (`Mapper::add_frames`
/// pipelines cleaning and fusion within and across its batches): a few seconds of recording,
/// a few tens of MB of points.
pub const MAP_BATCH_FRAMES: usize = 128;

/// Why a configuration file was refused. Every variant names the file and what it configures.
#[derive(Debug, thiserror::Error)]
pub enum ConfigFileError {
    /// The file could not be read.
    #[error("{what} {}: {error}", path.display())]
    Io {
        /// What the file configures ("mapper configuration").
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// The OS error (in the message, so not a `source`: a printed chain says it once).
        error: std::io::Error,
    },
    /// The file is not a valid document for this configuration (not JSON, a wrong type, an
    /// unknown field).
    #[error("{what} {}: {field}: {message}", path.display())]
    Parse {
        /// What the file configures.
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// Where in the document (`path_graph.robot_radius_m`, `.` for the whole).
        field: String,
        /// What is wrong there.
        message: String,
    },
}

/// Reads the configuration `T` from the JSON file `path` (`None`: `T`'s defaults). Missing
/// fields keep their defaults when `T` says so (`#[serde(default)]`); unknown ones are refused
/// when `T` says so (`deny_unknown_fields`).
///
/// # Errors
/// The file cannot be read, or does not parse as `T` (the error names the file and the field).
pub fn read_config<T: DeserializeOwned + Default>(
    path: Option<&Path>,
    what: &'static str,
) -> Result<T, ConfigFileError> {
    let Some(p) = path else {
        return Ok(T::default());
    };
    let bytes = std::fs::read(p).map_err(|error| ConfigFileError::Io {
        what,
        path: p.to_path_buf(),
        error,
    })?;
    parse_config(&bytes).map_err(|(field, message)| ConfigFileError::Parse {
        what,
        path: p.to_path_buf(),
        field,
        message,
    })
}

/// Parses the configuration `T` from a JSON document (what [`read_config`] does with a file's
/// bytes; the Python bindings hand in a dict as JSON).
///
/// # Errors
/// `(field, message)`: where in the document (`path_graph.robot_radius_m`, `.` for the whole)
/// and what is wrong there (not JSON, a wrong type, an unknown field).
pub fn parse_config<T: DeserializeOwned>(json: &[u8]) -> Result<T, (String, String)> {
    let mut de = serde_json::Deserializer::from_slice(json);
    let value = serde_path_to_error::deserialize(&mut de)
        .map_err(|e| (e.path().to_string(), e.inner().to_string()))?;
    de.end().map_err(|e| (".".to_string(), e.to_string()))?;
    Ok(value)
}

#[cfg(feature = "recording")]
/// Why mapping (or loading) an input failed.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// A configuration file was refused.
    #[error(transparent)]
    Config(#[from] ConfigFileError),
    /// The input could not be read at all.
    #[error("reading {}: {error}", path.display())]
    Io {
        /// The input.
        path: PathBuf,
        /// The OS error (in the message, so not a `source`).
        error: std::io::Error,
    },
    /// The recording is not valid (the error names the file and the record).
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// The fused file is not valid (the error names the file).
    #[error(transparent)]
    Fused(#[from] FusedError),
    /// The mapper refused its configuration or a frame, or its caption hook failed.
    #[error("mapping {}: {error}", path.display())]
    Map {
        /// The recording.
        path: PathBuf,
        /// Why (in the message, so not a `source`: a printed chain says it once).
        error: MapError,
    },
    /// A mapper configuration was given for a fused file, which is mapped already.
    #[error(
        "{} is a fused file (already mapped): a mapper configuration applies to recordings only",
        path.display()
    )]
    MapperConfigForFused {
        /// The fused file.
        path: PathBuf,
    },
}

#[cfg(feature = "recording")]
/// Feeds `frames` to `mapper` in batches of [`MAP_BATCH_FRAMES`], so that it cleans one batch
/// while it fuses the previous one (`Mapper::add_frames`; the result is the same as frame by
/// frame), calling `on_batch` with each batch's frame count.
///
/// # Errors
/// A frame that cannot be read ([`FeedError::Recording`]), or one the mapper refuses, named
/// by frame and segment ([`FeedError::Map`], for the caller to name its input).
pub fn feed_mapper(
    mapper: &mut Mapper,
    mut frames: impl Iterator<Item = Result<Frame, RecordingError>>,
    on_batch: &mut dyn FnMut(usize),
) -> Result<(), FeedError> {
    let mut batch = Vec::with_capacity(MAP_BATCH_FRAMES);
    loop {
        batch.clear();
        for frame in frames.by_ref().take(MAP_BATCH_FRAMES) {
            batch.push(frame?);
        }
        if batch.is_empty() {
            return Ok(());
        }
        let inputs: Vec<_> = batch.iter().map(FrameInput::from).collect();
        mapper.add_frames(&inputs)?;
        on_batch(batch.len());
    }
}

#[cfg(feature = "recording")]
/// Why [`feed_mapper`] stopped.
#[derive(Debug, thiserror::Error)]
pub enum FeedError {
    /// A frame could not be read.
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// The mapper refused a frame.
    #[error(transparent)]
    Map(#[from] MapError),
}

#[cfg(feature = "recording")]
/// Maps `frames` (of the recording `path`, whose scene is `source`) with `cfg` into a fused
/// file, calling `on_batch` per batch of frames.
///
/// # Errors
/// As [`feed_mapper`], and a configuration the mapper refuses; mapping errors name `path`.
pub fn map_frames_to_fused(
    path: &Path,
    source: String,
    cfg: &MapperConfig,
    frames: impl Iterator<Item = Result<Frame, RecordingError>>,
    on_batch: &mut dyn FnMut(usize),
) -> Result<FusedFile, PipelineError> {
    let map_err = |error| PipelineError::Map {
        path: path.to_path_buf(),
        error,
    };
    let mut mapper = Mapper::new(cfg.clone()).map_err(map_err)?;
    feed_mapper(&mut mapper, frames, on_batch).map_err(|e| match e {
        FeedError::Recording(e) => PipelineError::Recording(e),
        FeedError::Map(e) => map_err(e),
    })?;
    Ok(FusedFile {
        source,
        mapper_config_json: serde_json::to_string(cfg).expect("a mapper config serialises"),
        result: mapper.finish(None).map_err(map_err)?,
    })
}

#[cfg(feature = "recording")]
/// Opens the recording `path` and maps it ([`map_frames_to_fused`]).
///
/// # Errors
/// As [`map_frames_to_fused`], and a file that is not a recording.
pub fn map_recording(
    path: &Path,
    cfg: &MapperConfig,
    on_batch: &mut dyn FnMut(usize),
) -> Result<FusedFile, PipelineError> {
    let reader = RecordingReader::open(path)?;
    let source = reader.meta().scene.clone();
    map_frames_to_fused(path, source, cfg, reader, on_batch)
}

#[cfg(feature = "recording")]
/// Maps the MCAP file `path`: an opg recording (it has the `opg.recording` metadata record) or
/// a rosbag2 MCAP read with `bag` ([`read_rosbag`]: segments, odometry, `/tf_static`).
///
/// # Errors
/// As [`map_recording`] and [`read_rosbag`].
pub fn map_mcap(
    path: &Path,
    cfg: &MapperConfig,
    bag: &BagInput,
    on_batch: &mut dyn FnMut(usize),
) -> Result<(FusedFile, InputKind), PipelineError> {
    if is_opg_recording(path)? {
        return Ok((map_recording(path, cfg, on_batch)?, InputKind::Recording));
    }
    let rec = read_rosbag(path, bag)?;
    let fused = map_frames_to_fused(
        path,
        rec.meta.scene,
        cfg,
        rec.frames.into_iter().map(Ok),
        on_batch,
    )?;
    Ok((fused, InputKind::Rosbag))
}

/// What [`map_or_load`] was given.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InputKind {
    /// A recording, mapped.
    Recording,
    /// A rosbag2 MCAP (not an opg recording), read into frames and mapped.
    Rosbag,
    /// A fused file, loaded.
    Fused,
}

impl InputKind {
    /// `recording`, `rosbag2` or `fused`.
    pub fn name(self) -> &'static str {
        match self {
            InputKind::Recording => "recording",
            InputKind::Rosbag => "rosbag2",
            InputKind::Fused => "fused",
        }
    }
}

#[cfg(feature = "recording")]
/// Maps a recording or loads a fused file, told apart by the input's first bytes;
/// `mapper_config` (a JSON file, [`read_config`]) applies to a recording only. A rosbag2 MCAP
/// is read with [`BagInput`]'s defaults ([`map_or_load_with`] takes them).
///
/// # Errors
/// The input cannot be read; a mapper configuration for a fused file; and as
/// [`map_recording`] or [`FusedFile::load`].
pub fn map_or_load(
    input: &Path,
    mapper_config: Option<&Path>,
    on_batch: &mut dyn FnMut(usize),
) -> Result<(FusedFile, InputKind), PipelineError> {
    map_or_load_with(input, mapper_config, &BagInput::default(), on_batch)
}

#[cfg(feature = "recording")]
/// [`map_or_load`] with the options of a rosbag2 input ([`map_mcap`]).
///
/// # Errors
/// As [`map_or_load`] and [`read_rosbag`].
pub fn map_or_load_with(
    input: &Path,
    mapper_config: Option<&Path>,
    bag: &BagInput,
    on_batch: &mut dyn FnMut(usize),
) -> Result<(FusedFile, InputKind), PipelineError> {
    use std::io::Read;
    let mut magic = [0u8; 8];
    let n = std::fs::File::open(input)
        .and_then(|mut f| f.read(&mut magic))
        .map_err(|error| PipelineError::Io {
            path: input.to_path_buf(),
            error,
        })?;
    if n == 8 && &magic == crate::container::Kind::Fused.magic() {
        if mapper_config.is_some() {
            return Err(PipelineError::MapperConfigForFused {
                path: input.to_path_buf(),
            });
        }
        return Ok((FusedFile::load(input)?, InputKind::Fused));
    }
    let cfg: MapperConfig = read_config(mapper_config, "mapper configuration")?;
    map_mcap(input, &cfg, bag, on_batch)
}

/// The line `opg map` prints about a fused file written to `output`.
pub fn map_summary_text(file: &FusedFile, output: &Path) -> String {
    let stats = &file.result.stats;
    format!(
        "{}: {} frames, {} segments ({} rejected, {} non-finite points dropped) → {} objects ({} merges, {} post-merges, {} dropped for few detections), {} structure voxels → {}",
        file.source,
        stats.frames,
        stats.segments_in,
        stats.segments_rejected,
        stats.nonfinite_points_dropped,
        stats.objects,
        stats.merges,
        stats.post_merges,
        stats.dropped_few_detections,
        file.result.structure_points.len(),
        output.display()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Default, serde::Deserialize)]
    #[serde(default, deny_unknown_fields)]
    struct Cfg {
        radius_m: f64,
        #[allow(dead_code)]
        name: String,
    }

    #[test]
    fn config_errors_name_file_and_field() {
        let dir = std::env::temp_dir().join(format!("opg-pipeline-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("c.json");
        let read = |text: &str| {
            std::fs::write(&p, text).unwrap();
            read_config::<Cfg>(Some(&p), "test configuration")
        };
        assert_eq!(read(r#"{"radius_m": 0.5}"#).unwrap().radius_m, 0.5);
        let e = read(r#"{"radius_m": "far"}"#).unwrap_err().to_string();
        assert!(
            e.starts_with("test configuration ") && e.contains("c.json: radius_m: invalid type"),
            "{e}"
        );
        let e = read(r#"{"radius": 1}"#).unwrap_err().to_string();
        assert!(e.contains("unknown field `radius`"), "{e}");
        // Nothing may follow the document.
        let e = read(r#"{"radius_m": 1} {}"#).unwrap_err().to_string();
        assert!(e.contains("c.json: .: trailing characters"), "{e}");
        let e = read_config::<Cfg>(Some(&dir.join("absent.json")), "test configuration")
            .unwrap_err()
            .to_string();
        assert!(e.contains("absent.json"), "{e}");
        assert_eq!(read_config::<Cfg>(None, "x").unwrap().radius_m, 0.0);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
