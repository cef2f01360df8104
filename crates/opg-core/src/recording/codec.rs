//! Encoding and decoding of the recording's messages (CDR, the `.msg` files in
//! `crates/opg-core/msg/`), and the invariants every frame must satisfy.

use super::cdr::{CdrError, CdrReader, CdrWriter, xyz_from_le_bytes};
use super::schema::{FRAME_BASE, FRAME_CAMERA};
use super::{CameraIntrinsics, Detection, Frame, Pose3, Segment};

const NS_PER_S: u64 = 1_000_000_000;

/// A field too long for CDR's 32-bit lengths.
fn too_long(field: &str) -> impl Fn(usize) -> String + '_ {
    move |n| format!("{field} has {n} elements, more than CDR's 32-bit length allows")
}

/// `builtin_interfaces/Time` of a stamp (ns since the start of the recording).
fn time_of(stamp_ns: u64) -> Result<(i32, u32), String> {
    let sec = i32::try_from(stamp_ns / NS_PER_S).map_err(|_| {
        format!("stamp {stamp_ns} ns does not fit builtin_interfaces/Time (int32 seconds)")
    })?;
    // The remainder is < 10^9 and fits u32.
    Ok((sec, (stamp_ns % NS_PER_S) as u32))
}

pub(crate) fn write_header(w: &mut CdrWriter, stamp_ns: u64, frame_id: &str) -> Result<(), String> {
    let (sec, nanosec) = time_of(stamp_ns)?;
    w.i32(sec);
    w.u32(nanosec);
    w.string(frame_id).map_err(too_long("header.frame_id"))
}

pub(crate) fn read_header(r: &mut CdrReader<'_>) -> Result<(u64, String), CdrError> {
    let sec = r.i32("header.stamp.sec")?;
    let nanosec = r.u32("header.stamp.nanosec")?;
    let frame_id = r.string("header.frame_id")?;
    if sec < 0 || u64::from(nanosec) >= NS_PER_S {
        return Err(CdrError {
            offset: 4,
            what: format!(
                "header.stamp {sec} s {nanosec} ns is not a time since the start of the recording (sec ≥ 0, nanosec < 10^9)"
            ),
        });
    }
    Ok((sec as u64 * NS_PER_S + u64::from(nanosec), frame_id))
}

pub(crate) fn write_pose(w: &mut CdrWriter, p: &Pose3) {
    for v in p.translation {
        w.f64(v);
    }
    for v in p.rotation_xyzw {
        w.f64(v);
    }
}

pub(crate) fn read_pose(r: &mut CdrReader<'_>, field: &str) -> Result<Pose3, CdrError> {
    let mut p = Pose3::IDENTITY;
    for (v, n) in p.translation.iter_mut().zip(["x", "y", "z"]) {
        *v = r.f64(&format!("{field}.position.{n}"))?;
    }
    for (v, n) in p.rotation_xyzw.iter_mut().zip(["x", "y", "z", "w"]) {
        *v = r.f64(&format!("{field}.orientation.{n}"))?;
    }
    Ok(p)
}

/// `geometry_msgs/msg/PoseStamped`.
pub(crate) fn encode_pose_stamped(
    stamp_ns: u64,
    frame_id: &str,
    pose: &Pose3,
) -> Result<Vec<u8>, String> {
    let mut w = CdrWriter::with_capacity(96);
    write_header(&mut w, stamp_ns, frame_id)?;
    write_pose(&mut w, pose);
    Ok(w.into_bytes())
}

/// A decoded `PoseStamped`: stamp (ns) and pose.
pub(crate) fn decode_pose_stamped(data: &[u8]) -> Result<(u64, Pose3), CdrError> {
    let mut r = CdrReader::new(data)?;
    let (stamp_ns, _frame_id) = read_header(&mut r)?;
    let pose = read_pose(&mut r, "pose")?;
    r.finish()?;
    Ok((stamp_ns, pose))
}

/// `opg_msgs/msg/SegmentFrame` of a frame.
pub(crate) fn encode_segment_frame(f: &Frame) -> Result<Vec<u8>, String> {
    let cap: usize = f
        .segments
        .iter()
        .map(|s| {
            64 + s.points_in_camera.len() * 12
                + s.feature.len() * 4
                + s.label.len()
                + s.caption.len()
        })
        .sum::<usize>()
        + 160;
    let mut w = CdrWriter::with_capacity(cap);
    write_header(&mut w, f.stamp_ns, FRAME_CAMERA)?;
    w.u32(f.index);
    write_pose(&mut w, &f.world_from_camera);
    let k = &f.intrinsics;
    w.u32(k.width);
    w.u32(k.height);
    for v in [k.fx, k.fy, k.cx, k.cy] {
        w.f64(v);
    }
    w.seq_len(f.segments.len()).map_err(too_long("segments"))?;
    for s in &f.segments {
        w.f32_seq_xyz(&s.points_in_camera)
            .map_err(too_long("segment points"))?;
        w.f32_seq(&s.feature).map_err(too_long("segment feature"))?;
        w.string(&s.label).map_err(too_long("segment label"))?;
        w.string(&s.caption).map_err(too_long("segment caption"))?;
        w.f32(s.confidence);
        w.f32_array(&s.mask_centroid_px);
        w.u32(s.mask_area_px);
    }
    Ok(w.into_bytes())
}

/// The content of a decoded `SegmentFrame`.
pub(crate) struct SegmentFramePart {
    pub(crate) stamp_ns: u64,
    /// `header.frame_id` (the camera's frame).
    pub(crate) frame_id: String,
    pub(crate) frame_index: u32,
    pub(crate) world_from_camera: Pose3,
    pub(crate) intrinsics: CameraIntrinsics,
    pub(crate) segments: Vec<Segment>,
}

/// The fewest bytes one encoded `Segment` takes (4 lengths, 2 strings' NULs, 4 scalars).
const MIN_SEGMENT_BYTES: usize = 4 * 4 + 2 + 4 * 4;
/// The fewest bytes one encoded `Detection` takes.
const MIN_DETECTION_BYTES: usize = 4 + 1 + 4 + 4 + 1 + 4 + 4;

pub(crate) fn decode_segment_frame(data: &[u8]) -> Result<SegmentFramePart, CdrError> {
    let mut r = CdrReader::new(data)?;
    let (stamp_ns, frame_id) = read_header(&mut r)?;
    let frame_index = r.u32("frame_index")?;
    let world_from_camera = read_pose(&mut r, "world_from_camera")?;
    let intrinsics = CameraIntrinsics {
        width: r.u32("intrinsics.width")?,
        height: r.u32("intrinsics.height")?,
        fx: r.f64("intrinsics.fx")?,
        fy: r.f64("intrinsics.fy")?,
        cx: r.f64("intrinsics.cx")?,
        cy: r.f64("intrinsics.cy")?,
    };
    let n = r.seq_len(MIN_SEGMENT_BYTES, "segments")?;
    let mut segments = Vec::with_capacity(n);
    for _ in 0..n {
        segments.push(Segment {
            points_in_camera: r.f32_seq_xyz("segments[].points_in_camera")?,
            feature: r.f32_seq("segments[].feature")?,
            label: r.string("segments[].label")?,
            caption: r.string("segments[].caption")?,
            confidence: r.f32("segments[].confidence")?,
            mask_centroid_px: r.f32_array::<2>("segments[].mask_centroid_px")?,
            mask_area_px: r.u32("segments[].mask_area_px")?,
        });
    }
    r.finish()?;
    Ok(SegmentFramePart {
        stamp_ns,
        frame_id,
        frame_index,
        world_from_camera,
        intrinsics,
        segments,
    })
}

/// `sensor_msgs/msg/PointField` datatype of float32.
const FLOAT32: u8 = 7;

/// `sensor_msgs/msg/PointCloud2` of the structure points (x y z float32, 12-byte points).
pub(crate) fn encode_structure(f: &Frame) -> Result<Vec<u8>, String> {
    let pts = &f.structure_points_in_camera;
    let n = u32::try_from(pts.len()).map_err(|_| too_long("structure points")(pts.len()))?;
    let row_step = n
        .checked_mul(12)
        .ok_or_else(|| too_long("structure points")(pts.len()))?;
    let mut w = CdrWriter::with_capacity(160 + pts.len() * 12);
    write_header(&mut w, f.stamp_ns, FRAME_CAMERA)?;
    w.u32(1); // height
    w.u32(n); // width
    w.seq_len(3).map_err(too_long("fields"))?;
    for (name, offset) in [("x", 0), ("y", 4), ("z", 8)] {
        w.string(name).map_err(too_long("field name"))?;
        w.u32(offset);
        w.u8(FLOAT32);
        w.u32(1);
    }
    w.bool(false); // is_bigendian
    w.u32(12); // point_step
    w.u32(row_step);
    w.seq_len(pts.len() * 12).map_err(too_long("data"))?;
    w.f32_xyz_raw(pts);
    w.bool(true); // is_dense
    Ok(w.into_bytes())
}

/// A decoded structure cloud: stamp (ns) and points. Accepts any PointCloud2 with float32 x, y
/// and z fields in little-endian order.
pub(crate) fn decode_structure(data: &[u8]) -> Result<(u64, Vec<[f32; 3]>), CdrError> {
    decode_structure_with_frame(data).map(|(t, _, p)| (t, p))
}

/// [`decode_structure`] with the cloud's `header.frame_id`.
pub(crate) fn decode_structure_with_frame(
    data: &[u8],
) -> Result<(u64, String, Vec<[f32; 3]>), CdrError> {
    let mut r = CdrReader::new(data)?;
    let (stamp_ns, frame_id) = read_header(&mut r)?;
    let height = r.u32("height")? as usize;
    let width = r.u32("width")? as usize;
    let n_fields = r.seq_len(4 + 1 + 4 + 1 + 4, "fields")?;
    let mut xyz: [Option<usize>; 3] = [None; 3];
    for _ in 0..n_fields {
        let name = r.string("fields[].name")?;
        let offset = r.u32("fields[].offset")? as usize;
        let datatype = r.u8("fields[].datatype")?;
        let count = r.u32("fields[].count")?;
        let slot = match name.as_str() {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => continue,
        };
        if datatype != FLOAT32 || count != 1 {
            return Err(CdrError {
                offset: 4,
                what: format!(
                    "field `{name}` has datatype {datatype} × {count}; expected FLOAT32 (7) × 1"
                ),
            });
        }
        xyz[slot] = Some(offset);
    }
    let big_endian = r.bool("is_bigendian")?;
    let point_step = r.u32("point_step")? as usize;
    let row_step = r.u32("row_step")? as usize;
    let bytes = r.u8_seq("data")?;
    let _is_dense = r.bool("is_dense")?;
    r.finish()?;
    let bad = |what: String| CdrError { offset: 4, what };
    let [Some(ox), Some(oy), Some(oz)] = xyz else {
        return Err(bad("the cloud lacks one of the fields x, y, z".into()));
    };
    if big_endian {
        return Err(bad("big-endian point data is not supported".into()));
    }
    if [ox, oy, oz].iter().any(|&o| o + 4 > point_step) {
        return Err(bad(format!(
            "field offsets {ox}, {oy}, {oz} do not fit point_step {point_step}"
        )));
    }
    if width.checked_mul(point_step).is_none_or(|w| w > row_step)
        || height.checked_mul(row_step) != Some(bytes.len())
    {
        return Err(bad(format!(
            "{height} rows × row_step {row_step} (width {width} × point_step {point_step}) do not match the {} data bytes",
            bytes.len()
        )));
    }
    let mut points = Vec::with_capacity(width * height);
    if (ox, oy, oz) == (0, 4, 8) && row_step == width * point_step {
        // The layout this crate writes: one bulk pass.
        points = xyz_from_le_bytes(bytes, point_step);
    } else {
        let f = |c: &[u8], o: usize| f32::from_le_bytes([c[o], c[o + 1], c[o + 2], c[o + 3]]);
        for row in bytes.chunks_exact(row_step.max(1)) {
            for p in row[..width * point_step].chunks_exact(point_step) {
                points.push([f(p, ox), f(p, oy), f(p, oz)]);
            }
        }
    }
    Ok((stamp_ns, frame_id, points))
}

/// `opg_msgs/msg/PanoramicDetections` of a frame.
pub(crate) fn encode_detections(f: &Frame) -> Result<Vec<u8>, String> {
    let cap: usize = f
        .detections
        .iter()
        .map(|d| 48 + d.feature.len() * 4 + d.label.len())
        .sum::<usize>()
        + 128;
    let mut w = CdrWriter::with_capacity(cap);
    write_header(&mut w, f.stamp_ns, FRAME_BASE)?;
    w.u32(f.index);
    write_pose(&mut w, &f.world_from_base_odom);
    w.f32(f.detection_fov_rad);
    w.seq_len(f.detections.len())
        .map_err(too_long("detections"))?;
    for d in &f.detections {
        w.f32(d.bearing_rad);
        w.bool(d.range_m.is_some());
        w.f32(d.range_m.unwrap_or(0.0));
        w.string(&d.label).map_err(too_long("detection label"))?;
        w.f32_seq(&d.feature)
            .map_err(too_long("detection feature"))?;
        w.f32(d.confidence);
    }
    Ok(w.into_bytes())
}

/// The content of a decoded `PanoramicDetections`.
pub(crate) struct DetectionsPart {
    pub(crate) stamp_ns: u64,
    pub(crate) frame_index: u32,
    pub(crate) world_from_base: Pose3,
    pub(crate) fov_rad: f32,
    pub(crate) detections: Vec<Detection>,
}

pub(crate) fn decode_detections(data: &[u8]) -> Result<DetectionsPart, CdrError> {
    let mut r = CdrReader::new(data)?;
    let (stamp_ns, _frame_id) = read_header(&mut r)?;
    let frame_index = r.u32("frame_index")?;
    let world_from_base = read_pose(&mut r, "world_from_base")?;
    let fov_rad = r.f32("fov_rad")?;
    let n = r.seq_len(MIN_DETECTION_BYTES, "detections")?;
    let mut detections = Vec::with_capacity(n);
    for _ in 0..n {
        let bearing_rad = r.f32("detections[].bearing_rad")?;
        let has_range = r.bool("detections[].has_range")?;
        let range_m = r.f32("detections[].range_m")?;
        let label = r.string("detections[].label")?;
        let feature = r.f32_seq("detections[].feature")?;
        let confidence = r.f32("detections[].confidence")?;
        detections.push(Detection {
            bearing_rad,
            range_m: has_range.then_some(range_m),
            label,
            feature,
            confidence,
        });
    }
    r.finish()?;
    Ok(DetectionsPart {
        stamp_ns,
        frame_index,
        world_from_base,
        fov_rad,
        detections,
    })
}

/// Tolerance on `|q| = 1` (relative).
pub(crate) const UNIT_QUATERNION_TOLERANCE: f64 = 1e-6;

pub(crate) fn check_pose(name: &str, p: &Pose3) -> Result<(), String> {
    if p.translation.iter().any(|v| !v.is_finite()) {
        return Err(format!(
            "{name}: translation {:?} is not finite",
            p.translation
        ));
    }
    let norm = p.rotation_xyzw.iter().map(|v| v * v).sum::<f64>().sqrt();
    // Written so that a NaN norm fails too.
    let unit = (norm - 1.0).abs() <= UNIT_QUATERNION_TOLERANCE;
    if !unit {
        return Err(format!(
            "{name}: rotation quaternion {:?} has norm {norm}, not 1 (±{UNIT_QUATERNION_TOLERANCE})",
            p.rotation_xyzw
        ));
    }
    Ok(())
}

/// The invariants of a frame: unit quaternions, finite translations, and every feature of length
/// `feature_dim`. The error names the pose, segment or detection.
pub(crate) fn validate_frame(f: &Frame, feature_dim: u32) -> Result<(), String> {
    check_pose("world_from_base_odom", &f.world_from_base_odom)?;
    if let Some(t) = &f.world_from_base_truth {
        check_pose("world_from_base_truth", t)?;
    }
    check_pose("world_from_camera", &f.world_from_camera)?;
    let dim = feature_dim as usize;
    for (i, s) in f.segments.iter().enumerate() {
        if s.feature.len() != dim {
            return Err(format!(
                "segment {i}: feature has {} values, the recording's feature_dim is {feature_dim}",
                s.feature.len()
            ));
        }
    }
    for (i, d) in f.detections.iter().enumerate() {
        if d.feature.len() != dim {
            return Err(format!(
                "detection {i}: feature has {} values, the recording's feature_dim is {feature_dim}",
                d.feature.len()
            ));
        }
    }
    Ok(())
}
