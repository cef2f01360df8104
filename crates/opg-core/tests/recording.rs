//! Integration tests of the recording format (`opg_core::recording`, docs/recording-format.md).

use std::collections::BTreeMap;
use std::io::Cursor;

use opg_core::recording::*;
use proptest::prelude::*;

const DIM: u32 = 8;

fn meta(dim: u32) -> RecordingMeta {
    RecordingMeta {
        scene: "crates/opg-sim/data/apartment.scene.json".into(),
        seed: 42,
        feature_dim: dim,
        sensor_config_json: r#"{"camera":{"width":64}}"#.into(),
        generator: "opg-core tests".into(),
    }
}

/// SplitMix64: deterministic filler for synthetic frames without a rand dependency.
struct Mix(u64);
impl Mix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn f32(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    }
}

fn unit_quat(m: &mut Mix) -> [f64; 4] {
    let q = [m.f32(), m.f32(), m.f32(), m.f32() + 2.0].map(f64::from);
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    q.map(|v| v / n)
}

fn synthetic_frame(
    m: &mut Mix,
    index: u32,
    segments: usize,
    points: usize,
    dim: u32,
    truth: bool,
) -> Frame {
    let pose = |m: &mut Mix| Pose3 {
        translation: [m.f32(), m.f32(), m.f32()].map(f64::from),
        rotation_xyzw: unit_quat(m),
    };
    Frame {
        index,
        stamp_ns: u64::from(index) * 100_000_000 + 7,
        world_from_base_odom: pose(m),
        world_from_base_truth: truth.then(|| pose(m)),
        world_from_camera: pose(m),
        intrinsics: CameraIntrinsics {
            width: 640,
            height: 480,
            fx: 500.0,
            fy: 501.0,
            cx: 319.5,
            cy: 239.5,
        },
        segments: (0..segments)
            .map(|s| Segment {
                points_in_camera: (0..points).map(|_| [m.f32(), m.f32(), m.f32()]).collect(),
                feature: (0..dim).map(|_| m.f32()).collect(),
                label: format!("object {s}"),
                caption: if s % 2 == 0 {
                    String::new()
                } else {
                    "a wooden chair".into()
                },
                confidence: 0.5,
                mask_centroid_px: [m.f32() * 300.0, m.f32() * 200.0],
                mask_area_px: 1234 + s as u32,
            })
            .collect(),
        structure_points_in_camera: (0..points).map(|_| [m.f32(), m.f32(), m.f32()]).collect(),
        detections: (0..3)
            .map(|d| Detection {
                bearing_rad: m.f32() * 3.0,
                range_m: (d != 1).then(|| m.f32() + 2.0),
                label: "tv".into(),
                feature: (0..dim).map(|_| m.f32()).collect(),
                confidence: 0.75,
            })
            .collect(),
        detection_fov_rad: std::f32::consts::TAU,
    }
}

fn small_frames(n: u32, truth: bool) -> Vec<Frame> {
    let mut m = Mix(1);
    (0..n)
        .map(|i| synthetic_frame(&mut m, i, 2, 3, DIM, truth))
        .collect()
}

fn write_bytes(
    meta: &RecordingMeta,
    frames: &[Frame],
    opts: &WriteOptions,
) -> Result<(RecordingSummary, Vec<u8>), RecordingError> {
    let mut w = RecordingWriter::new(Cursor::new(Vec::new()), meta, opts)?;
    for f in frames {
        w.write_frame(f)?;
    }
    let (s, c) = w.finish_into_inner()?;
    Ok((s, c.into_inner()))
}

fn opts(compression: Compression) -> WriteOptions {
    WriteOptions {
        compression,
        chunk_size: Some(64 << 10),
    }
}

/// Rewrites a recording message by message (same schemas and channels), with new metadata, so a
/// test can produce files this crate's writer refuses to write. `edit` gets (topic, sequence,
/// data) and returns the data to keep, or `None` to drop the message.
fn remux(
    bytes: &[u8],
    metadata: BTreeMap<String, String>,
    mut edit: impl FnMut(&str, u32, Vec<u8>) -> Option<Vec<u8>>,
) -> Vec<u8> {
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(None)
        .create(Cursor::new(Vec::new()))
        .unwrap();
    w.write_metadata(&mcap::records::Metadata {
        name: METADATA_NAME.into(),
        metadata,
    })
    .unwrap();
    for msg in mcap::MessageStream::new(bytes).unwrap() {
        let msg = msg.unwrap();
        let topic = msg.channel.topic.clone();
        if let Some(data) = edit(&topic, msg.sequence, msg.data.to_vec()) {
            w.write(&mcap::Message {
                data: data.into(),
                ..msg
            })
            .unwrap();
        }
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

fn meta_map(meta: &RecordingMeta) -> BTreeMap<String, String> {
    BTreeMap::from([
        ("format_version".into(), FORMAT_VERSION.into()),
        ("scene".into(), meta.scene.clone()),
        ("seed".into(), meta.seed.to_string()),
        ("feature_dim".into(), meta.feature_dim.to_string()),
        ("sensor_config".into(), meta.sensor_config_json.clone()),
        ("generator".into(), meta.generator.clone()),
    ])
}

#[test]
fn round_trip_every_compression_and_summary_counts() {
    let frames = small_frames(5, true);
    for c in [Compression::None, Compression::Lz4, Compression::Zstd] {
        let (summary, bytes) = write_bytes(&meta(DIM), &frames, &opts(c)).unwrap();
        assert_eq!(summary.frames, 5);
        assert_eq!(summary.segments, 10);
        assert_eq!(summary.points, 30);
        assert_eq!(summary.structure_points, 15);
        assert_eq!(summary.detections, 15);
        let expected: BTreeMap<String, u64> = [
            TOPIC_POSE_ODOM,
            TOPIC_POSE_TRUTH,
            TOPIC_SEGMENTS,
            TOPIC_STRUCTURE,
            TOPIC_DETECTIONS,
        ]
        .iter()
        .map(|t| (t.to_string(), 5))
        .collect();
        assert_eq!(summary.messages_per_channel, expected);
        // The counts agree with what the mcap crate itself sees in the file.
        let mut seen = BTreeMap::<String, u64>::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            *seen.entry(m.unwrap().channel.topic.clone()).or_default() += 1;
        }
        assert_eq!(seen, expected);
        let rec = Recording::from_bytes(&bytes).unwrap();
        assert_eq!(rec.meta, meta(DIM));
        assert_eq!(rec.frames, frames);
    }
}

#[test]
fn no_truth_means_no_truth_channel() {
    let frames = small_frames(3, false);
    let (summary, bytes) = write_bytes(&meta(DIM), &frames, &WriteOptions::default()).unwrap();
    assert!(!summary.messages_per_channel.contains_key(TOPIC_POSE_TRUTH));
    assert_eq!(summary.messages_per_channel.len(), 4);
    let rec = Recording::from_bytes(&bytes).unwrap();
    assert!(rec.frames.iter().all(|f| f.world_from_base_truth.is_none()));
    assert_eq!(rec.frames, frames);
}

#[test]
fn file_round_trip_is_atomic_and_streams() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let frames = small_frames(4, true);
    let s =
        write_recording_file(&path, &meta(DIM), frames.clone(), &WriteOptions::default()).unwrap();
    assert_eq!(s.frames, 4);
    assert_eq!(read_recording(&path).unwrap().frames, frames);
    let reader = RecordingReader::open(&path).unwrap();
    assert_eq!(reader.meta().feature_dim, DIM);
    let streamed: Vec<Frame> = reader.map(Result::unwrap).collect();
    assert_eq!(streamed, frames);

    // A failing write leaves nothing at a new path and the old file untouched.
    let mut bad = small_frames(3, true);
    bad[2].segments[1].feature.pop();
    let fresh = dir.path().join("fresh.mcap");
    let e = write_recording_file(&fresh, &meta(DIM), bad.clone(), &WriteOptions::default())
        .unwrap_err();
    assert!(
        matches!(e, RecordingError::InvalidFrame { frame: 2, .. }),
        "{e}"
    );
    assert!(!fresh.exists());
    let before = std::fs::read(&path).unwrap();
    assert!(write_recording_file(&path, &meta(DIM), bad, &WriteOptions::default()).is_err());
    assert_eq!(std::fs::read(&path).unwrap(), before);
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "temp file left"
    );

    let e = read_recording(&dir.path().join("missing.mcap")).unwrap_err();
    assert!(e.to_string().contains("missing.mcap"), "{e}");
}

#[test]
fn writing_is_deterministic() {
    let frames = small_frames(6, true);
    for c in [Compression::None, Compression::Lz4, Compression::Zstd] {
        let a = write_bytes(&meta(DIM), &frames, &opts(c)).unwrap().1;
        let b = write_bytes(&meta(DIM), &frames, &opts(c)).unwrap().1;
        assert_eq!(a, b, "{c:?}");
    }
}

#[test]
fn wrong_feature_dim_names_frame_and_segment() {
    let mut frames = small_frames(4, true);
    frames[3].segments[1].feature.push(0.0);
    let e = write_bytes(&meta(DIM), &frames, &WriteOptions::default()).unwrap_err();
    let text = e.to_string();
    assert!(
        matches!(e, RecordingError::InvalidFrame { frame: 3, .. }),
        "{text}"
    );
    assert!(
        text.contains("frame 3") && text.contains("segment 1"),
        "{text}"
    );

    let mut frames = small_frames(2, true);
    frames[1].detections[2].feature.clear();
    let text = write_bytes(&meta(DIM), &frames, &WriteOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        text.contains("frame 1") && text.contains("detection 2"),
        "{text}"
    );

    // Reading: metadata that disagrees with the features.
    let frames = small_frames(3, true);
    let bytes = write_bytes(&meta(DIM), &frames, &WriteOptions::default())
        .unwrap()
        .1;
    let bytes = remux(&bytes, meta_map(&meta(DIM + 1)), |_, _, d| Some(d));
    let e = Recording::from_bytes(&bytes).unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("frame 0") && text.contains("segment 0"),
        "{text}"
    );
}

#[test]
fn non_unit_quaternion_is_rejected() {
    let mut frames = small_frames(3, true);
    frames[1].world_from_camera.rotation_xyzw = [0.0, 0.0, 0.0, 1.001];
    let e = write_bytes(&meta(DIM), &frames, &WriteOptions::default()).unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("frame 1") && text.contains("world_from_camera"),
        "{text}"
    );

    // Within tolerance is fine.
    let mut frames = small_frames(1, true);
    frames[0].world_from_base_odom.rotation_xyzw = [0.0, 0.0, 0.0, 1.0 + 1e-7];
    assert!(write_bytes(&meta(DIM), &frames, &WriteOptions::default()).is_ok());

    // Reading: patch orientation.w of frame 2's odometry PoseStamped. Body layout: stamp (8),
    // frame_id "odom" (4 + 5), pad to 24, position (24), orientation x y z (24) → w at body 72.
    let frames = small_frames(3, true);
    let bytes = write_bytes(&meta(DIM), &frames, &WriteOptions::default())
        .unwrap()
        .1;
    let bytes = remux(&bytes, meta_map(&meta(DIM)), |topic, seq, mut d| {
        if topic == TOPIC_POSE_ODOM && seq == 2 {
            d[4 + 72..4 + 80].copy_from_slice(&2.0f64.to_le_bytes());
        }
        Some(d)
    });
    let text = Recording::from_bytes(&bytes).unwrap_err().to_string();
    assert!(
        text.contains("frame 2") && text.contains("world_from_base_odom"),
        "{text}"
    );
}

#[test]
fn missing_or_misordered_parts_are_errors_naming_the_frame() {
    let frames = small_frames(4, true);
    let bytes = write_bytes(&meta(DIM), &frames, &WriteOptions::default())
        .unwrap()
        .1;
    let dropped = remux(&bytes, meta_map(&meta(DIM)), |topic, seq, d| {
        (!(topic == TOPIC_STRUCTURE && seq == 2)).then_some(d)
    });
    let e = Recording::from_bytes(&dropped).unwrap_err();
    let text = e.to_string();
    assert!(
        matches!(e, RecordingError::FrameAssembly { frame: 2, .. }),
        "{text}"
    );
    assert!(text.contains(TOPIC_STRUCTURE), "{text}");
    // The streaming reader hands out frames 0 and 1 before failing on 2.
    let mut r = RecordingReader::with_file_name(&dropped[..], "x".into()).unwrap();
    assert_eq!(r.next().unwrap().unwrap(), frames[0]);
    assert_eq!(r.next().unwrap().unwrap(), frames[1]);
    assert!(r.next().unwrap().is_err());
    assert!(r.next().is_none());

    // Sequence number and frame_index disagree (frame_index sits at body offset 28).
    let renumbered = remux(&bytes, meta_map(&meta(DIM)), |topic, seq, mut d| {
        if topic == TOPIC_SEGMENTS && seq == 1 {
            d[4 + 28..4 + 32].copy_from_slice(&7u32.to_le_bytes());
        }
        Some(d)
    });
    let e = Recording::from_bytes(&renumbered).unwrap_err();
    assert!(
        matches!(e, RecordingError::FrameAssembly { frame: 1, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("frame_index 7"), "{e}");
    let missing_meta = remux(&bytes, BTreeMap::new(), |_, _, d| Some(d));
    let e = Recording::from_bytes(&missing_meta).unwrap_err();
    assert!(matches!(e, RecordingError::Metadata { .. }), "{e}");
    let mut m = meta_map(&meta(DIM));
    m.remove("seed");
    let text = Recording::from_bytes(&remux(&bytes, m, |_, _, d| Some(d)))
        .unwrap_err()
        .to_string();
    assert!(text.contains("seed"), "{text}");
}

#[test]
fn decode_errors_name_channel_and_sequence() {
    let frames = small_frames(3, true);
    let bytes = write_bytes(&meta(DIM), &frames, &WriteOptions::default())
        .unwrap()
        .1;
    // A huge sequence length in frame 1's segments: the first segment's points length sits
    // after header (8 + 4 + 15 → 28), frame_index (4 → 32), pose (56 → 88), intrinsics
    // (8 + 32 → 128) and the segment count (4 → 132).
    let bad = remux(&bytes, meta_map(&meta(DIM)), |topic, seq, mut d| {
        if topic == TOPIC_SEGMENTS && seq == 1 {
            d[4 + 132..4 + 136].copy_from_slice(&u32::MAX.to_le_bytes());
        }
        Some(d)
    });
    let e = Recording::from_bytes(&bad).unwrap_err();
    let text = e.to_string();
    match e {
        RecordingError::Decode {
            channel, sequence, ..
        } => {
            assert_eq!(channel, TOPIC_SEGMENTS);
            assert_eq!(sequence, 1);
            assert!(text.contains("points_in_camera"), "{text}");
        }
        other => panic!("expected a decode error, got {other}"),
    }
}

#[test]
fn truncated_files_are_errors() {
    let frames = small_frames(3, true);
    for c in [Compression::None, Compression::Zstd] {
        let bytes = write_bytes(&meta(DIM), &frames, &opts(c)).unwrap().1;
        for len in 0..bytes.len() {
            let r = Recording::from_bytes(&bytes[..len]);
            assert!(
                r.is_err(),
                "{c:?}: truncated at {len} of {} read fine",
                bytes.len()
            );
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(
            Recording::from_bytes(&longer).is_err(),
            "trailing byte accepted"
        );
    }
}

#[test]
fn corrupted_bytes_are_errors() {
    let frames = small_frames(2, true);
    for c in [Compression::None, Compression::Lz4, Compression::Zstd] {
        let bytes = write_bytes(&meta(DIM), &frames, &opts(c)).unwrap().1;
        let step = if matches!(c, Compression::None) { 1 } else { 7 };
        for i in (0..bytes.len()).step_by(step) {
            let mut bad = bytes.clone();
            bad[i] ^= 0x5a;
            assert!(
                Recording::from_bytes(&bad).is_err(),
                "{c:?}: flipping byte {i} of {} went unnoticed",
                bytes.len()
            );
        }
    }
}

#[test]
fn bad_writer_input_is_rejected() {
    let frames = small_frames(3, true);
    let mut w = RecordingWriter::new(
        Cursor::new(Vec::new()),
        &meta(DIM),
        &WriteOptions::default(),
    )
    .unwrap();
    w.write_frame(&frames[1]).unwrap();
    let e = w.write_frame(&frames[0]).unwrap_err();
    assert!(e.to_string().contains("frame 0"), "{e}");
    let mut m = meta(DIM);
    m.sensor_config_json = "{not json".into();
    let e =
        RecordingWriter::new(Cursor::new(Vec::new()), &m, &WriteOptions::default()).unwrap_err();
    assert!(e.to_string().contains("sensor_config"), "{e}");
}

/// The hand-written CDR is what RustDDS's `cdr-encoding` produces and reads.
mod cdr_cross_check {
    use super::*;
    use byteorder::LittleEndian;
    use serde::{Deserialize, Serialize};

    #[derive(Serialize, Deserialize, Debug, PartialEq)]
    struct Time {
        sec: i32,
        nanosec: u32,
    }
    #[derive(Serialize, Deserialize, Debug, PartialEq)]
    struct Header {
        stamp: Time,
        frame_id: String,
    }
    #[derive(Serialize, Deserialize, Debug, PartialEq)]
    struct Pose {
        position: [f64; 3],
        orientation: [f64; 4],
    }
    #[derive(Serialize, Deserialize, Debug, PartialEq)]
    struct PoseStamped {
        header: Header,
        pose: Pose,
    }
    #[derive(Serialize, Deserialize, Debug, PartialEq)]
    struct Intrinsics {
        width: u32,
        height: u32,
        k: [f64; 4],
    }
    #[derive(Serialize, Deserialize, Debug, PartialEq)]
    struct Seg {
        points: Vec<f32>,
        feature: Vec<f32>,
        label: String,
        caption: String,
        confidence: f32,
        centroid: [f32; 2],
        area: u32,
    }
    #[derive(Serialize, Deserialize, Debug, PartialEq)]
    struct SegmentFrame {
        header: Header,
        frame_index: u32,
        world_from_camera: Pose,
        intrinsics: Intrinsics,
        segments: Vec<Seg>,
    }
    #[derive(Serialize, Deserialize, Debug, PartialEq)]
    struct Det {
        bearing: f32,
        has_range: bool,
        range: f32,
        label: String,
        feature: Vec<f32>,
        confidence: f32,
    }
    #[derive(Serialize, Deserialize, Debug, PartialEq)]
    struct Detections {
        header: Header,
        frame_index: u32,
        world_from_base: Pose,
        fov: f32,
        detections: Vec<Det>,
    }

    fn pose(p: &Pose3) -> Pose {
        Pose {
            position: p.translation,
            orientation: p.rotation_xyzw,
        }
    }

    fn messages(bytes: &[u8]) -> BTreeMap<(String, u32), Vec<u8>> {
        mcap::MessageStream::new(bytes)
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                ((m.channel.topic.clone(), m.sequence), m.data.to_vec())
            })
            .collect()
    }

    fn cdr<T: Serialize>(v: &T) -> Vec<u8> {
        let mut out = vec![0, 1, 0, 0];
        out.extend(cdr_encoding::to_vec::<T, LittleEndian>(v).unwrap());
        out
    }

    #[test]
    fn bytes_equal_cdr_encoding() {
        let frames = small_frames(2, true);
        let bytes = write_bytes(&meta(DIM), &frames, &WriteOptions::default())
            .unwrap()
            .1;
        let msgs = messages(&bytes);
        for f in &frames {
            let header = |frame_id: &str| Header {
                stamp: Time {
                    sec: (f.stamp_ns / 1_000_000_000) as i32,
                    nanosec: (f.stamp_ns % 1_000_000_000) as u32,
                },
                frame_id: frame_id.into(),
            };
            let odom = PoseStamped {
                header: header("odom"),
                pose: pose(&f.world_from_base_odom),
            };
            assert_eq!(msgs[&(TOPIC_POSE_ODOM.into(), f.index)], cdr(&odom));
            let sf = SegmentFrame {
                header: header("camera_optical"),
                frame_index: f.index,
                world_from_camera: pose(&f.world_from_camera),
                intrinsics: Intrinsics {
                    width: f.intrinsics.width,
                    height: f.intrinsics.height,
                    k: [
                        f.intrinsics.fx,
                        f.intrinsics.fy,
                        f.intrinsics.cx,
                        f.intrinsics.cy,
                    ],
                },
                segments: f
                    .segments
                    .iter()
                    .map(|s| Seg {
                        points: s.points_in_camera.iter().flatten().copied().collect(),
                        feature: s.feature.clone(),
                        label: s.label.clone(),
                        caption: s.caption.clone(),
                        confidence: s.confidence,
                        centroid: s.mask_centroid_px,
                        area: s.mask_area_px,
                    })
                    .collect(),
            };
            let ours = &msgs[&(TOPIC_SEGMENTS.into(), f.index)];
            assert_eq!(ours, &cdr(&sf));
            let (back, _) =
                cdr_encoding::from_bytes::<SegmentFrame, LittleEndian>(&ours[4..]).unwrap();
            assert_eq!(back, sf);
            let det = Detections {
                header: header("base_link"),
                frame_index: f.index,
                world_from_base: pose(&f.world_from_base_odom),
                fov: f.detection_fov_rad,
                detections: f
                    .detections
                    .iter()
                    .map(|d| Det {
                        bearing: d.bearing_rad,
                        has_range: d.range_m.is_some(),
                        range: d.range_m.unwrap_or(0.0),
                        label: d.label.clone(),
                        feature: d.feature.clone(),
                        confidence: d.confidence,
                    })
                    .collect(),
            };
            assert_eq!(msgs[&(TOPIC_DETECTIONS.into(), f.index)], cdr(&det));
        }
    }
}

/// Throughput of a synthetic 200-frame recording shaped like a full one (30 segments × 500
/// points, 384-d features): prints MB/s of raw float payload for writing and reading.
#[test]
fn throughput_200_frames() {
    let mut m = Mix(7);
    let frames: Vec<Frame> = (0..200)
        .map(|i| synthetic_frame(&mut m, i, 30, 500, 384, true))
        .collect();
    let raw_bytes: usize = frames
        .iter()
        .map(|f| {
            f.segments
                .iter()
                .map(|s| s.points_in_camera.len() * 12 + s.feature.len() * 4)
                .sum::<usize>()
                + f.structure_points_in_camera.len() * 12
        })
        .sum();
    let mb = raw_bytes as f64 / 1e6;
    for c in [Compression::None, Compression::Lz4, Compression::Zstd] {
        let o = WriteOptions {
            compression: c,
            ..WriteOptions::default()
        };
        let t = std::time::Instant::now();
        let (summary, bytes) = write_bytes(&meta(384), &frames, &o).unwrap();
        let tw = t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        let rec = Recording::from_bytes(&bytes).unwrap();
        let tr = t.elapsed().as_secs_f64();
        assert_eq!(summary.frames, 200);
        assert_eq!(rec.frames.len(), 200);
        assert!(rec.frames == frames);
        eprintln!(
            "{c:?}: {mb:.1} MB raw → {:.1} MB file; write {:.0} MB/s, read {:.0} MB/s",
            bytes.len() as f64 / 1e6,
            mb / tw,
            mb / tr
        );
    }
}

/// Writes a small recording to `$OPG_RECORDING_OUT` (for checking independent readers, e.g.
/// `python/tests/test_recording_mcap.py::decode_recording`). Run with `--ignored`.
#[test]
#[ignore = "writes to $OPG_RECORDING_OUT for manual cross-tool checks"]
fn write_sample_recording() {
    let Ok(out) = std::env::var("OPG_RECORDING_OUT") else {
        return;
    };
    let mut m = Mix(3);
    let frames: Vec<Frame> = (0..30)
        .map(|i| synthetic_frame(&mut m, i, 4, 20, 384, true))
        .collect();
    let s = write_recording_file(
        std::path::Path::new(&out),
        &meta(384),
        frames,
        &WriteOptions::default(),
    )
    .unwrap();
    println!("{}", serde_json::to_string(&s).unwrap());
}

fn arb_frame(index: u32) -> impl Strategy<Value = Frame> {
    let f = || -1e3f32..1e3f32;
    let pose = (
        prop::array::uniform3(-1e3f64..1e3),
        prop::array::uniform4(0.1f64..1.0),
    )
        .prop_map(|(t, q)| {
            let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            Pose3 {
                translation: t,
                rotation_xyzw: q.map(|v| v / n),
            }
        });
    let segment = (
        prop::collection::vec(prop::array::uniform3(f()), 0..20),
        prop::collection::vec(f(), DIM as usize),
        "[a-z ]{0,12}",
        "\\PC{0,8}",
        0f32..1.0,
        prop::array::uniform2(0f32..640.0),
        any::<u32>(),
    )
        .prop_map(|(p, feat, label, caption, c, uv, area)| Segment {
            points_in_camera: p,
            feature: feat,
            label,
            caption,
            confidence: c,
            mask_centroid_px: uv,
            mask_area_px: area,
        });
    let detection = (
        -std::f32::consts::PI..std::f32::consts::PI,
        prop::option::of(0f32..20.0),
        "[a-z]{0,6}",
        prop::collection::vec(f(), DIM as usize),
        0f32..1.0,
    )
        .prop_map(|(b, r, label, feat, c)| Detection {
            bearing_rad: b,
            range_m: r,
            label,
            feature: feat,
            confidence: c,
        });
    (
        0u64..1_000_000_000_000,
        pose.clone(),
        prop::option::of(pose.clone()),
        pose,
        prop::collection::vec(segment, 0..4),
        prop::collection::vec(prop::array::uniform3(f()), 0..30),
        prop::collection::vec(detection, 0..4),
        0f32..7.0,
    )
        .prop_map(
            move |(stamp, odom, truth, cam, segments, structure, detections, fov)| Frame {
                index,
                stamp_ns: stamp,
                world_from_base_odom: odom,
                world_from_base_truth: truth,
                world_from_camera: cam,
                intrinsics: CameraIntrinsics {
                    width: 320,
                    height: 240,
                    fx: 200.5,
                    fy: 200.25,
                    cx: 160.0,
                    cy: 120.0,
                },
                segments,
                structure_points_in_camera: structure,
                detections,
                detection_fov_rad: fov,
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn random_frames_round_trip(
        a in arb_frame(0), b in arb_frame(3), c in arb_frame(4),
        compression in prop_oneof![Just(Compression::None), Just(Compression::Lz4), Just(Compression::Zstd)],
    ) {
        let mut frames = vec![a, b, c];
        // Stamps must not decrease.
        frames.sort_by_key(|f| f.stamp_ns);
        for (f, i) in frames.iter_mut().zip([0, 3, 4]) {
            f.index = i;
        }
        let (summary, bytes) = write_bytes(&meta(DIM), &frames, &opts(compression)).unwrap();
        prop_assert_eq!(summary.frames, 3);
        let rec = Recording::from_bytes(&bytes).unwrap();
        prop_assert_eq!(rec.frames, frames);
    }
}

#[test]
fn known_topic_with_foreign_schema_is_an_error() {
    let mut w = mcap::Writer::new(Cursor::new(Vec::new())).unwrap();
    w.write_metadata(&mcap::records::Metadata {
        name: METADATA_NAME.into(),
        metadata: meta_map(&meta(DIM)),
    })
    .unwrap();
    let schema = w
        .add_schema("foo_msgs/msg/Bar", "ros2msg", b"int32 x")
        .unwrap();
    let ch = w
        .add_channel(schema, TOPIC_POSE_ODOM, "cdr", &BTreeMap::new())
        .unwrap();
    w.write_to_known_channel(
        &mcap::records::MessageHeader {
            channel_id: ch,
            sequence: 0,
            log_time: 0,
            publish_time: 0,
        },
        &[0, 1, 0, 0, 0, 0, 0, 0],
    )
    .unwrap();
    w.finish().unwrap();
    let bytes = w.into_inner().into_inner();
    let e = Recording::from_bytes(&bytes).unwrap_err();
    let text = e.to_string();
    assert!(matches!(e, RecordingError::UnknownSchema { .. }), "{text}");
    assert!(
        text.contains("foo_msgs/msg/Bar") && text.contains(TOPIC_POSE_ODOM),
        "{text}"
    );
}

fn extra(topic: &str, schema: &str) -> ExtraChannel {
    ExtraChannel {
        topic: topic.into(),
        schema_name: schema.into(),
        schema_text: ros2msg_schema((schema, "uint32 n\n"), &[]),
    }
}

fn cdr_u32(n: u32) -> Vec<u8> {
    let mut w = cdr::CdrWriter::with_capacity(4);
    w.u32(n);
    w.into_bytes()
}

#[test]
fn extra_channels_travel_with_their_frames_and_only_when_asked_for() {
    let frames = small_frames(3, true);
    let a = extra("/producer/a", "pkg_msgs/msg/A");
    let b = extra("/producer/b", "pkg_msgs/msg/B");
    let mut w = RecordingWriter::new(
        Cursor::new(Vec::new()),
        &meta(DIM),
        &WriteOptions::default(),
    )
    .unwrap();
    for f in &frames {
        let (ma, mb) = (cdr_u32(f.index * 10), cdr_u32(f.index * 100));
        // Frame 1 carries no message on b.
        let extras: Vec<(&ExtraChannel, &[u8])> = if f.index == 1 {
            vec![(&a, &ma)]
        } else {
            vec![(&a, &ma), (&b, &mb)]
        };
        w.write_frame_with_extras(f, &extras).unwrap();
    }
    let (summary, bytes) = w.finish_into_inner().unwrap();
    assert_eq!(summary.messages_per_channel["/producer/a"], 3);
    assert_eq!(summary.messages_per_channel["/producer/b"], 2);
    let bytes = bytes.into_inner();

    // A reader that does not ask sees the plain recording.
    assert_eq!(Recording::from_bytes(&bytes).unwrap().frames, frames);

    // One that asks for a gets each frame's message on a, and nothing of b.
    let mut r = RecordingReader::with_file_name(&bytes[..], "<memory>".into()).unwrap();
    r.read_extras(["/producer/a", "/not/there"]);
    let mut n = 0;
    while let Some(next) = r.next_with_extras() {
        let (f, x) = next.unwrap();
        assert_eq!(f, frames[n]);
        assert_eq!(x.keys().collect::<Vec<_>>(), ["/producer/a"]);
        let mut c = cdr::CdrReader::new(&x["/producer/a"]).unwrap();
        assert_eq!(c.u32("n").unwrap(), f.index * 10);
        n += 1;
    }
    assert_eq!(n, 3);

    // The schema is a ros2msg schema an independent tool can read back from the file.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let ch = summary
        .channels
        .values()
        .find(|c| c.topic == "/producer/b")
        .unwrap();
    let schema = ch.schema.as_ref().unwrap();
    assert_eq!(schema.name, "pkg_msgs/msg/B");
    assert_eq!(schema.encoding, "ros2msg");
    assert_eq!(ch.message_encoding, "cdr");
}

#[test]
fn bad_extra_channels_are_refused_before_anything_of_the_frame_is_written() {
    let frames = small_frames(2, true);
    let a = extra("/producer/a", "pkg_msgs/msg/A");
    let ok = cdr_u32(1);
    let mut w = RecordingWriter::new(
        Cursor::new(Vec::new()),
        &meta(DIM),
        &WriteOptions::default(),
    )
    .unwrap();
    w.write_frame_with_extras(&frames[0], &[(&a, &ok)]).unwrap();
    let cases: Vec<(ExtraChannel, Vec<u8>, &str)> = vec![
        (
            extra(TOPIC_SEGMENTS, "pkg_msgs/msg/A"),
            ok.clone(),
            "is a topic of the format",
        ),
        (
            extra("/producer/a", "pkg_msgs/msg/Other"),
            ok.clone(),
            "cannot change",
        ),
        (
            extra("/producer/c", "pkg_msgs/msg/A2"),
            vec![0, 0, 0, 0, 1, 0, 0, 0],
            "big-endian",
        ),
        (
            extra("/producer/c", "geometry_msgs/msg/PoseStamped"),
            ok.clone(),
            "already used",
        ),
        (extra("", "pkg_msgs/msg/A"), ok.clone(), "empty topic"),
    ];
    for (ch, data, want) in &cases {
        let e = w
            .write_frame_with_extras(&frames[1], &[(ch, data)])
            .unwrap_err();
        assert!(
            matches!(e, RecordingError::InvalidFrame { frame: 1, .. }),
            "{e}"
        );
        assert!(e.to_string().contains(want), "{want}: {e}");
    }
    let e = w
        .write_frame_with_extras(&frames[1], &[(&a, &ok), (&a, &ok)])
        .unwrap_err();
    assert!(e.to_string().contains("appears twice"), "{e}");
    // Nothing of frame 1 was written: it still goes in whole.
    assert_eq!(w.summary().frames, 1);
    w.write_frame_with_extras(&frames[1], &[(&a, &ok)]).unwrap();
    let (_, bytes) = w.finish_into_inner().unwrap();
    assert_eq!(
        Recording::from_bytes(bytes.get_ref()).unwrap().frames,
        frames
    );
}

#[test]
fn an_extra_message_twice_in_a_frame_is_an_error_naming_its_topic() {
    let frames = small_frames(1, false);
    let mut w = mcap::Writer::new(Cursor::new(Vec::new())).unwrap();
    // Write a valid frame through our writer into bytes, then remux it with a doubled extra.
    let a = extra("/producer/a", "pkg_msgs/msg/A");
    let mut ours = RecordingWriter::new(
        Cursor::new(Vec::new()),
        &meta(DIM),
        &WriteOptions::default(),
    )
    .unwrap();
    ours.write_frame_with_extras(&frames[0], &[(&a, &cdr_u32(7))])
        .unwrap();
    let (_, plain) = ours.finish_into_inner().unwrap();
    let plain = plain.into_inner();
    w.write_metadata(&mcap::records::Metadata {
        name: METADATA_NAME.into(),
        metadata: meta_map(&meta(DIM)),
    })
    .unwrap();
    for m in mcap::MessageStream::new(&plain).unwrap() {
        let m = m.unwrap();
        let times = if m.channel.topic == "/producer/a" {
            2
        } else {
            1
        };
        for _ in 0..times {
            w.write(&m).unwrap();
        }
    }
    w.finish().unwrap();
    let bytes = w.into_inner().into_inner();
    // Ignored when not asked for …
    assert_eq!(Recording::from_bytes(&bytes).unwrap().frames, frames);
    // … an error naming the topic when it is.
    let mut r = RecordingReader::with_file_name(&bytes[..], "<memory>".into()).unwrap();
    r.read_extras(["/producer/a"]);
    let e = r.next_with_extras().unwrap().unwrap_err();
    assert!(
        e.to_string()
            .contains("more than one message on /producer/a"),
        "{e}"
    );
}

#[test]
fn a_recording_of_another_format_version_is_refused_naming_both() {
    let mut m = meta_map(&meta(DIM));
    m.insert("format_version".into(), "1".into());
    let mut w = mcap::Writer::new(Cursor::new(Vec::new())).unwrap();
    w.write_metadata(&mcap::records::Metadata {
        name: METADATA_NAME.into(),
        metadata: m,
    })
    .unwrap();
    w.finish().unwrap();
    let e = Recording::from_bytes(w.into_inner().get_ref()).unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("format_version is `1`") && text.contains(&format!("`{FORMAT_VERSION}`")),
        "{text}"
    );
}
