//! The fused segment file (`*.fused`): the mapper's output ([`MapResult`], paper §III-A) on
//! disk, so that building the graph (§III-B, §III-C) does not have to map the recording again.
//!
//! A [`crate::container`] of kind [`Kind::Fused`] whose payload is a hand-written little-endian
//! layout (`docs/fused-format.md`): fixed-size object records, then the features as one
//! `objects × feature_dim` `f32` matrix, then all points as one `f32` array, then the texts and
//! the per-frame visibility log. Bulk arrays keep loading fast and let Python read them with
//! `numpy.frombuffer`; every length is checked against the bytes left before anything is
//! allocated, and the decoded result is validated ([`FusedFile::validate`]) before it is
//! returned, so later stages may rely on dense ids, finite values and sorted visibility.

use crate::ObjectId;
use crate::container::{self, ContainerError, Kind, PayloadReader};
use crate::mapping::{FrameVisibility, FusedObject, MapResult, MapStats};
use crate::recording::Pose3;
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};

/// The payload version this build writes.
pub const FORMAT_VERSION: u32 = 2;
/// The payload versions this build reads.
pub const SUPPORTED_VERSIONS: RangeInclusive<u32> = 1..=2;
/// Bytes of one object record (see `docs/fused-format.md`).
pub const OBJECT_RECORD_LEN: usize = 100;
/// Bytes of one frame record before its object ids (the id count included).
pub const FRAME_RECORD_LEN: usize = 72;

/// A fused segment file: the mapper's result and where it came from.
#[derive(Clone, Debug, PartialEq)]
pub struct FusedFile {
    /// The recording it was mapped from (its file name, as the caller chooses).
    pub source: String,
    /// The mapper configuration used, as JSON (kept so that a graph can say how it was made).
    pub mapper_config_json: String,
    /// The mapper's output.
    pub result: MapResult,
}

/// A fused file's contents break a rule of the format. Each names the object or frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InvalidFused {
    /// Ids must be dense `0..n` in order.
    #[error("object at position {position} has id {id}; ids must be dense 0..n in order")]
    IdOutOfOrder {
        /// Position in the object list.
        position: usize,
        /// The id found there.
        id: ObjectId,
    },
    /// A feature of the wrong length.
    #[error("object {object}: feature has {len} values, the file's feature_dim is {feature_dim}")]
    FeatureLength {
        /// The object.
        object: ObjectId,
        /// Its feature's length.
        len: usize,
        /// The dimension of the file.
        feature_dim: u32,
    },
    /// A NaN or infinity.
    #[error("object {object}: {field} is not finite")]
    NonFinite {
        /// The object.
        object: ObjectId,
        /// Which value (`"feature[3]"`, `"points[10]"`, `"centroid"`, …).
        field: String,
    },
    /// `bbox_min > bbox_max` on an axis.
    #[error("object {object}: bbox_min[{axis}] = {min} is above bbox_max[{axis}] = {max}")]
    BboxInverted {
        /// The object.
        object: ObjectId,
        /// 0 = x, 1 = y, 2 = z.
        axis: usize,
        /// The minimum corner's coordinate (m).
        min: f64,
        /// The maximum corner's coordinate (m).
        max: f64,
    },
    /// A negative volume.
    #[error("object {object}: volume_m3 = {volume_m3} is negative")]
    NegativeVolume {
        /// The object.
        object: ObjectId,
        /// The volume (m³).
        volume_m3: f64,
    },
    /// Frame indices must increase strictly.
    #[error(
        "frame at position {position} has frame_index {frame_index}, not above the previous {previous}; frames must be in strictly increasing order"
    )]
    FrameOrder {
        /// Position in the frame list.
        position: usize,
        /// Its frame index.
        frame_index: u32,
        /// The previous frame's index.
        previous: u32,
    },
    /// A frame lists an object that does not exist.
    #[error(
        "frame {frame_index}: object id {object} does not exist (the file has {objects} objects)"
    )]
    UnknownObject {
        /// The frame index.
        frame_index: u32,
        /// The id listed.
        object: ObjectId,
        /// Objects in the file.
        objects: usize,
    },
    /// A frame's object ids must be strictly ascending.
    #[error("frame {frame_index}: object ids not strictly ascending ({previous} then {object})")]
    ObjectIdsNotAscending {
        /// The frame index.
        frame_index: u32,
        /// The id before.
        previous: ObjectId,
        /// The id after.
        object: ObjectId,
    },
    /// A frame's pose has a NaN or infinity.
    #[error("frame {frame_index}: world_from_base is not finite")]
    NonFinitePose {
        /// The frame index.
        frame_index: u32,
    },
    /// `stats.objects` disagrees with the object list.
    #[error("stats.objects is {stats}, but there are {actual} objects")]
    StatsObjects {
        /// The count in the stats.
        stats: u64,
        /// Objects present.
        actual: usize,
    },
    /// A structure point with a NaN or infinity.
    #[error("structure point {index} is not finite")]
    NonFiniteStructure {
        /// Position in the structure point list.
        index: usize,
    },
    /// The mapper configuration is not JSON.
    #[error("mapper_config_json is not valid JSON: {reason}")]
    ConfigNotJson {
        /// What serde_json said.
        reason: String,
    },
    /// A count too large for the format's `u32` length fields.
    #[error("{what} has {len} entries, over the format's limit of 2^32 - 1")]
    TooMany {
        /// Which list or string.
        what: String,
        /// Its length.
        len: usize,
    },
}

/// What went wrong saving or loading a fused file.
#[derive(Debug, thiserror::Error)]
pub enum FusedError {
    /// The container (file, magic, length, checksum, version) is wrong.
    #[error(transparent)]
    Container(#[from] ContainerError),
    /// The payload cannot be decoded.
    #[error("fused payload, byte {offset}: {what}")]
    Decode {
        /// Byte offset inside the payload (the file offset is 24 more).
        offset: usize,
        /// What was wrong.
        what: String,
    },
    /// The contents break a rule of the format.
    #[error("invalid fused file: {0}")]
    Invalid(#[from] InvalidFused),
    /// An error in a named file's payload.
    #[error("{}: {source}", path.display())]
    InFile {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        source: Box<FusedError>,
    },
}

impl From<crate::container::DecodeError> for FusedError {
    fn from(e: crate::container::DecodeError) -> Self {
        FusedError::Decode {
            offset: e.offset,
            what: e.what,
        }
    }
}

impl FusedError {
    /// The error without the [`FusedError::InFile`] / [`ContainerError::InFile`] wrappers.
    pub fn root(&self) -> &FusedError {
        match self {
            FusedError::InFile { source, .. } => source.root(),
            other => other,
        }
    }
}

fn count_u32(what: impl Fn() -> String, len: usize) -> Result<u32, InvalidFused> {
    u32::try_from(len).map_err(|_| InvalidFused::TooMany { what: what(), len })
}

impl FusedFile {
    /// Checks the rules of the format: ids dense `0..n` in order; every feature has
    /// `feature_dim` finite values; centroids, boxes, volumes and points finite;
    /// `bbox_min ≤ bbox_max`; volume ≥ 0; frame indices strictly increasing; each frame's
    /// object ids strictly ascending and existing; poses finite; structure points finite;
    /// `stats.objects` equal to the object count; the mapper configuration valid JSON.
    ///
    /// Features are meant to be L2-normalised (paper eq. 1) but that is not checked: a zero
    /// feature is representable.
    pub fn validate(&self) -> Result<(), InvalidFused> {
        let r = &self.result;
        if let Err(e) = serde_json::from_str::<serde::de::IgnoredAny>(&self.mapper_config_json) {
            return Err(InvalidFused::ConfigNotJson {
                reason: e.to_string(),
            });
        }
        if r.stats.objects != r.objects.len() as u64 {
            return Err(InvalidFused::StatsObjects {
                stats: r.stats.objects,
                actual: r.objects.len(),
            });
        }
        for (position, o) in r.objects.iter().enumerate() {
            validate_object(position, o, r.feature_dim)?;
        }
        if let Some(index) = r
            .structure_points
            .iter()
            .position(|p| !p.iter().all(|v| v.is_finite()))
        {
            return Err(InvalidFused::NonFiniteStructure { index });
        }
        let mut previous: Option<u32> = None;
        for (position, f) in r.frames.iter().enumerate() {
            if let Some(previous) = previous
                && f.frame_index <= previous
            {
                return Err(InvalidFused::FrameOrder {
                    position,
                    frame_index: f.frame_index,
                    previous,
                });
            }
            previous = Some(f.frame_index);
            let p = &f.world_from_base;
            if !p
                .translation
                .iter()
                .chain(&p.rotation_xyzw)
                .all(|v| v.is_finite())
            {
                return Err(InvalidFused::NonFinitePose {
                    frame_index: f.frame_index,
                });
            }
            let mut last: Option<ObjectId> = None;
            for &id in &f.object_ids {
                if id.index() >= r.objects.len() {
                    return Err(InvalidFused::UnknownObject {
                        frame_index: f.frame_index,
                        object: id,
                        objects: r.objects.len(),
                    });
                }
                if let Some(prev) = last
                    && id <= prev
                {
                    return Err(InvalidFused::ObjectIdsNotAscending {
                        frame_index: f.frame_index,
                        previous: prev,
                        object: id,
                    });
                }
                last = Some(id);
            }
        }
        Ok(())
    }

    /// Encodes the payload (without the container), after [`FusedFile::validate`].
    pub fn to_payload(&self) -> Result<Vec<u8>, FusedError> {
        self.validate()?;
        let r = &self.result;
        let n_points: usize = r.objects.iter().map(|o| o.points.len()).sum();
        let n_ids: usize = r.frames.iter().map(|f| f.object_ids.len()).sum();
        let texts: usize = r
            .objects
            .iter()
            .map(|o| 8 + o.label.len() + o.caption.len())
            .sum();
        let capacity = 8
            + self.source.len()
            + self.mapper_config_json.len()
            + 12
            + 72
            + r.objects.len() * (OBJECT_RECORD_LEN + 4 * r.feature_dim as usize)
            + n_points * 12
            + texts
            + r.frames.len() * (FRAME_RECORD_LEN)
            + n_ids * 4
            + 4
            + r.structure_points.len() * 12;
        let mut w = Vec::with_capacity(capacity);
        put_str(&mut w, "source", &self.source)?;
        put_str(&mut w, "mapper_config_json", &self.mapper_config_json)?;
        w.extend_from_slice(&r.feature_dim.to_le_bytes());
        let n_objects = count_u32(|| "objects".into(), r.objects.len())?;
        w.extend_from_slice(&n_objects.to_le_bytes());
        let n_frames = count_u32(|| "frames".into(), r.frames.len())?;
        w.extend_from_slice(&n_frames.to_le_bytes());
        let MapStats {
            frames,
            segments_in,
            segments_rejected,
            nonfinite_points_dropped,
            merges,
            post_merges,
            dropped_few_detections,
            objects,
            points_out_of_range_dropped,
        } = &r.stats;
        for v in [
            frames,
            segments_in,
            segments_rejected,
            nonfinite_points_dropped,
            merges,
            post_merges,
            dropped_few_detections,
            objects,
            points_out_of_range_dropped,
        ] {
            w.extend_from_slice(&v.to_le_bytes());
        }
        for o in &r.objects {
            // Destructured so that a new field of FusedObject fails to compile here rather
            // than being silently dropped from the file.
            let FusedObject {
                id,
                centroid,
                bbox_min,
                bbox_max,
                volume_m3,
                feature: _,
                label: _,
                caption: _,
                point_count,
                detection_count,
                points,
            } = o;
            w.extend_from_slice(&id.0.to_le_bytes());
            for v in centroid.iter().chain(bbox_min).chain(bbox_max) {
                w.extend_from_slice(&v.to_le_bytes());
            }
            w.extend_from_slice(&volume_m3.to_le_bytes());
            w.extend_from_slice(&point_count.to_le_bytes());
            w.extend_from_slice(&detection_count.to_le_bytes());
            let n = count_u32(|| format!("object {id} points"), points.len())?;
            w.extend_from_slice(&n.to_le_bytes());
        }
        for o in &r.objects {
            for v in &o.feature {
                w.extend_from_slice(&v.to_le_bytes());
            }
        }
        for o in &r.objects {
            for p in &o.points {
                for v in p {
                    w.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
        for o in &r.objects {
            put_str(&mut w, &format!("object {} label", o.id), &o.label)?;
            put_str(&mut w, &format!("object {} caption", o.id), &o.caption)?;
        }
        for f in &r.frames {
            let FrameVisibility {
                frame_index,
                stamp_ns,
                world_from_base,
                object_ids,
            } = f;
            w.extend_from_slice(&frame_index.to_le_bytes());
            w.extend_from_slice(&stamp_ns.to_le_bytes());
            let Pose3 {
                translation,
                rotation_xyzw,
            } = world_from_base;
            for v in translation.iter().chain(rotation_xyzw) {
                w.extend_from_slice(&v.to_le_bytes());
            }
            let n = count_u32(
                || format!("frame {frame_index} object_ids"),
                object_ids.len(),
            )?;
            w.extend_from_slice(&n.to_le_bytes());
            for id in object_ids {
                w.extend_from_slice(&id.0.to_le_bytes());
            }
        }
        let n = count_u32(|| "structure_points".into(), r.structure_points.len())?;
        w.extend_from_slice(&n.to_le_bytes());
        for p in &r.structure_points {
            for v in p {
                w.extend_from_slice(&v.to_le_bytes());
            }
        }
        Ok(w)
    }

    /// Decodes and validates a payload (without the container).
    pub fn from_payload(payload: &[u8]) -> Result<FusedFile, FusedError> {
        FusedFile::from_payload_version(payload, FORMAT_VERSION)
    }

    /// Decodes and validates a payload of payload version `version` (one of
    /// [`SUPPORTED_VERSIONS`]; version 1 has no structure points).
    pub fn from_payload_version(payload: &[u8], version: u32) -> Result<FusedFile, FusedError> {
        let file = decode_payload(payload, version)?;
        file.validate()?;
        Ok(file)
    }

    /// The whole file's bytes (container and payload).
    pub fn to_bytes(&self) -> Result<Vec<u8>, FusedError> {
        let payload = self.to_payload()?;
        Ok(container::encode_container(
            Kind::Fused,
            FORMAT_VERSION,
            &payload,
        ))
    }

    /// Reads a whole file's bytes (container and payload), checked and validated.
    pub fn from_bytes(bytes: &[u8]) -> Result<FusedFile, FusedError> {
        let (version, payload) = container::read_container(bytes, Kind::Fused, SUPPORTED_VERSIONS)?;
        FusedFile::from_payload_version(payload, version)
    }

    /// Writes the file atomically (an existing file is untouched on failure). Refuses a
    /// result that breaks the format's rules: opg never writes a file it would not read.
    pub fn save(&self, path: &Path) -> Result<(), FusedError> {
        let payload = self.to_payload()?;
        container::write_container(path, Kind::Fused, FORMAT_VERSION, &payload)?;
        Ok(())
    }

    /// Reads a file, refusing one over [`container::DEFAULT_MAX_FILE_BYTES`].
    pub fn load(path: &Path) -> Result<FusedFile, FusedError> {
        FusedFile::load_with_limit(path, container::DEFAULT_MAX_FILE_BYTES)
    }

    /// Reads a file, refusing one over `max_bytes` before reading it. Errors name the file.
    pub fn load_with_limit(path: &Path, max_bytes: u64) -> Result<FusedFile, FusedError> {
        let file =
            container::read_container_file(path, Kind::Fused, SUPPORTED_VERSIONS, max_bytes)?;
        FusedFile::from_payload_version(file.payload(), file.version).map_err(|e| {
            FusedError::InFile {
                path: path.to_path_buf(),
                source: Box::new(e),
            }
        })
    }
}

fn validate_object(position: usize, o: &FusedObject, feature_dim: u32) -> Result<(), InvalidFused> {
    let object = o.id;
    if o.id.index() != position {
        return Err(InvalidFused::IdOutOfOrder { position, id: o.id });
    }
    let non_finite = |field: String| InvalidFused::NonFinite { object, field };
    if o.feature.len() != feature_dim as usize {
        return Err(InvalidFused::FeatureLength {
            object,
            len: o.feature.len(),
            feature_dim,
        });
    }
    if let Some(i) = o.feature.iter().position(|v| !v.is_finite()) {
        return Err(non_finite(format!("feature[{i}]")));
    }
    for (field, v) in [
        ("centroid", &o.centroid),
        ("bbox_min", &o.bbox_min),
        ("bbox_max", &o.bbox_max),
    ] {
        if !v.iter().all(|x| x.is_finite()) {
            return Err(non_finite(field.into()));
        }
    }
    if !o.volume_m3.is_finite() {
        return Err(non_finite("volume_m3".into()));
    }
    for axis in 0..3 {
        if o.bbox_min[axis] > o.bbox_max[axis] {
            return Err(InvalidFused::BboxInverted {
                object,
                axis,
                min: o.bbox_min[axis],
                max: o.bbox_max[axis],
            });
        }
    }
    if o.volume_m3 < 0.0 {
        return Err(InvalidFused::NegativeVolume {
            object,
            volume_m3: o.volume_m3,
        });
    }
    if let Some(i) = o
        .points
        .iter()
        .position(|p| !p.iter().all(|v| v.is_finite()))
    {
        return Err(non_finite(format!("points[{i}]")));
    }
    Ok(())
}

fn put_str(w: &mut Vec<u8>, what: &str, s: &str) -> Result<(), InvalidFused> {
    let n = count_u32(|| what.to_string(), s.len())?;
    w.extend_from_slice(&n.to_le_bytes());
    w.extend_from_slice(s.as_bytes());
    Ok(())
}

fn le_f64(b: &[u8; 8]) -> f64 {
    f64::from_le_bytes(*b)
}

fn f64x3(c: &[[u8; 8]]) -> [f64; 3] {
    [le_f64(&c[0]), le_f64(&c[1]), le_f64(&c[2])]
}

fn decode_payload(payload: &[u8], version: u32) -> Result<FusedFile, FusedError> {
    let mut r = PayloadReader::new(payload);
    let source = r.string("source")?;
    let mapper_config_json = r.string("mapper_config_json")?;
    let feature_dim = r.u32("feature_dim")?;
    let n_objects = r.u32("object count")? as usize;
    let n_frames = r.u32("frame count")? as usize;
    let mut s = [0u64; 9];
    for v in &mut s {
        *v = r.u64("stats")?;
    }
    let [
        frames,
        segments_in,
        segments_rejected,
        nonfinite_points_dropped,
        merges,
        post_merges,
        dropped_few_detections,
        objects,
        points_out_of_range_dropped,
    ] = s;
    let stats = MapStats {
        frames,
        segments_in,
        segments_rejected,
        nonfinite_points_dropped,
        merges,
        post_merges,
        dropped_few_detections,
        objects,
        points_out_of_range_dropped,
    };

    let records = r.take_n(n_objects, OBJECT_RECORD_LEN, "object records")?;
    let (records, _) = records.as_chunks::<OBJECT_RECORD_LEN>();
    let mut out: Vec<FusedObject> = Vec::with_capacity(n_objects);
    let mut n_points_of = Vec::with_capacity(n_objects);
    for rec in records {
        let u32_at =
            |at: usize| u32::from_le_bytes([rec[at], rec[at + 1], rec[at + 2], rec[at + 3]]);
        let (f64s, _) = rec[4..84].as_chunks::<8>();
        let mut pc = [0u8; 8];
        pc.copy_from_slice(&rec[84..92]);
        n_points_of.push(u32_at(96) as usize);
        out.push(FusedObject {
            id: ObjectId(u32_at(0)),
            centroid: f64x3(&f64s[0..3]),
            bbox_min: f64x3(&f64s[3..6]),
            bbox_max: f64x3(&f64s[6..9]),
            volume_m3: le_f64(&f64s[9]),
            feature: Vec::new(),
            label: String::new(),
            caption: String::new(),
            point_count: u64::from_le_bytes(pc),
            detection_count: u32_at(92),
            points: Vec::new(),
        });
    }

    let dim = feature_dim as usize;
    let features = r.take_n(n_objects, dim.saturating_mul(4), "features")?;
    let (features, _) = features.as_chunks::<4>();
    if dim > 0 {
        for (o, row) in out.iter_mut().zip(features.chunks_exact(dim)) {
            o.feature = row.iter().map(|b| f32::from_le_bytes(*b)).collect();
        }
    }

    // A sum of u32 counts fits in u64; checked against the bytes left before any allocation.
    let total_points: u64 = n_points_of.iter().map(|&n| n as u64).sum();
    let total_points = usize::try_from(total_points).unwrap_or(usize::MAX);
    let points = r.take_n(total_points, 12, "points")?;
    let (mut points, _) = points.as_chunks::<12>();
    for (o, &n) in out.iter_mut().zip(&n_points_of) {
        let (mine, rest) = points.split_at(n);
        points = rest;
        o.points = mine
            .iter()
            .map(|p| {
                let (v, _) = p.as_chunks::<4>();
                [
                    f32::from_le_bytes(v[0]),
                    f32::from_le_bytes(v[1]),
                    f32::from_le_bytes(v[2]),
                ]
            })
            .collect();
    }

    for (i, o) in out.iter_mut().enumerate() {
        o.label = r.string(&format!("object at position {i}: label"))?;
        o.caption = r.string(&format!("object at position {i}: caption"))?;
    }

    // Each frame is at least FRAME_RECORD_LEN bytes (no ids): bound the allocation.
    if n_frames.saturating_mul(FRAME_RECORD_LEN) > r.left() {
        return Err(FusedError::from(r.err(format!(
            "frame count {n_frames} needs at least {} bytes, {} left (truncated or corrupt count)",
            n_frames.saturating_mul(FRAME_RECORD_LEN),
            r.left()
        ))));
    }
    let mut frames = Vec::with_capacity(n_frames);
    for i in 0..n_frames {
        let what = format!("frame at position {i}");
        let rec = r.take_n(1, FRAME_RECORD_LEN - 4, &what)?;
        let frame_index = u32::from_le_bytes([rec[0], rec[1], rec[2], rec[3]]);
        let mut st = [0u8; 8];
        st.copy_from_slice(&rec[4..12]);
        let (f64s, _) = rec[12..68].as_chunks::<8>();
        let n_ids = r.u32(&what)? as usize;
        let ids = r.take_n(n_ids, 4, &format!("frame {frame_index}: object ids"))?;
        let (ids, _) = ids.as_chunks::<4>();
        frames.push(FrameVisibility {
            frame_index,
            stamp_ns: u64::from_le_bytes(st),
            world_from_base: Pose3 {
                translation: f64x3(&f64s[0..3]),
                rotation_xyzw: [
                    le_f64(&f64s[3]),
                    le_f64(&f64s[4]),
                    le_f64(&f64s[5]),
                    le_f64(&f64s[6]),
                ],
            },
            object_ids: ids
                .iter()
                .map(|b| ObjectId(u32::from_le_bytes(*b)))
                .collect(),
        });
    }
    let mut structure_points = Vec::new();
    if version >= 2 {
        let n = r.u32("structure point count")? as usize;
        let raw = r.take_n(n, 12, "structure points")?;
        let (xyz, _) = raw.as_chunks::<4>();
        structure_points = xyz
            .chunks_exact(3)
            .map(|c| [0, 1, 2].map(|a| f32::from_le_bytes(c[a])))
            .collect();
    }
    if r.left() != 0 {
        return Err(FusedError::from(r.err(format!(
            "{} bytes after the last {}; the payload should end here",
            r.left(),
            if version >= 2 {
                "structure point"
            } else {
                "frame"
            }
        ))));
    }
    Ok(FusedFile {
        source,
        mapper_config_json,
        result: MapResult {
            objects: out,
            frames,
            feature_dim,
            structure_points,
            stats,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> FusedFile {
        FusedFile {
            source: "a.mcap".into(),
            mapper_config_json: "{}".into(),
            result: MapResult {
                objects: vec![FusedObject {
                    id: ObjectId(0),
                    centroid: [1.0, 2.0, 0.5],
                    bbox_min: [0.5, 1.5, 0.0],
                    bbox_max: [1.5, 2.5, 1.0],
                    volume_m3: 1.0,
                    feature: vec![0.6, 0.8],
                    label: "chair".into(),
                    caption: "a wooden chair".into(),
                    point_count: 3,
                    detection_count: 2,
                    points: vec![[1.0, 2.0, 0.5]; 3],
                }],
                frames: vec![FrameVisibility {
                    frame_index: 4,
                    stamp_ns: 99,
                    world_from_base: Pose3::IDENTITY,
                    object_ids: vec![ObjectId(0)],
                }],
                feature_dim: 2,
                structure_points: Vec::new(),
                stats: MapStats {
                    objects: 1,
                    ..MapStats::default()
                },
            },
        }
    }

    #[test]
    fn payload_layout_offsets() {
        let f = tiny();
        let p = f.to_payload().unwrap();
        // source (4 + 6), config (4 + 2), dim/objects/frames (12), stats (72).
        let head = 10 + 6 + 12 + 72;
        assert_eq!(&p[16..20], &2u32.to_le_bytes(), "feature_dim");
        assert_eq!(&p[20..24], &1u32.to_le_bytes(), "object count");
        assert_eq!(&p[head..head + 4], &0u32.to_le_bytes(), "id");
        assert_eq!(&p[head + 96..head + 100], &3u32.to_le_bytes(), "n_points");
        let feat = head + OBJECT_RECORD_LEN;
        assert_eq!(&p[feat..feat + 4], &0.6f32.to_le_bytes());
        let texts = feat + 8 + 36;
        assert_eq!(&p[texts..texts + 4], &5u32.to_le_bytes());
        assert_eq!(&p[texts + 4..texts + 9], b"chair");
        let frames = texts + 9 + 4 + 14;
        let structure = frames + FRAME_RECORD_LEN + 4;
        assert_eq!(
            &p[structure..],
            &0u32.to_le_bytes(),
            "structure point count"
        );
        assert_eq!(FusedFile::from_payload(&p).unwrap(), f);
    }

    #[test]
    fn huge_counts_do_not_allocate() {
        let f = tiny();
        let mut p = f.to_payload().unwrap();
        // Object count u32::MAX: refused by the length check, not by an allocation failure.
        p[20..24].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = FusedFile::from_payload(&p).unwrap_err();
        assert!(e.to_string().contains("object records"), "{e}");
        let mut p = f.to_payload().unwrap();
        p[16..20].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = FusedFile::from_payload(&p).unwrap_err();
        assert!(e.to_string().contains("features"), "{e}");
        let mut p = f.to_payload().unwrap();
        p[24..28].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = FusedFile::from_payload(&p).unwrap_err();
        assert!(e.to_string().contains("frame count"), "{e}");
    }

    #[test]
    fn bad_utf8_label_is_named() {
        let f = tiny();
        let mut p = f.to_payload().unwrap();
        let at = p.windows(5).position(|w| w == b"chair").unwrap();
        p[at] = 0xFF;
        let e = FusedFile::from_payload(&p).unwrap_err();
        assert!(
            e.to_string()
                .contains("object at position 0: label is not valid UTF-8"),
            "{e}"
        );
    }
}
