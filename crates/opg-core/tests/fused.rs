//! The fused segment file (`*.fused`) and its container: round trips, corruption of every
//! kind, wrong files, versions, size limits, atomic writes and validation.

use opg_core::ObjectId;
use opg_core::container::{self, ContainerError, HEADER_LEN, Kind, TRAILER_LEN};
use opg_core::fused::{FORMAT_VERSION, FusedError, FusedFile, InvalidFused};
use opg_core::mapping::{FrameVisibility, FusedObject, MapResult, MapStats};
use opg_core::recording::Pose3;
use proptest::prelude::*;
use std::path::{Path, PathBuf};

fn repo_file(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

/// A deterministic pseudo-random generator (splitmix64) for building large inputs cheaply.
struct Mix(u64);
impl Mix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A valid result of `n_objects` objects with `points_per_object` points and `dim`-d features,
/// observed over `n_frames` frames.
fn synthetic(n_objects: usize, points_per_object: usize, dim: usize, n_frames: usize) -> FusedFile {
    let mut g = Mix(7);
    let objects = (0..n_objects)
        .map(|i| {
            let c = [g.unit() * 10.0, g.unit() * 10.0, g.unit()];
            let half = [0.1 + g.unit(), 0.1 + g.unit(), 0.1 + g.unit()];
            let mut feature: Vec<f32> = (0..dim).map(|_| g.unit() as f32 - 0.5).collect();
            opg_core::feature::normalize(&mut feature);
            FusedObject {
                id: ObjectId(i as u32),
                centroid: c,
                bbox_min: [c[0] - half[0], c[1] - half[1], c[2] - half[2]],
                bbox_max: [c[0] + half[0], c[1] + half[1], c[2] + half[2]],
                volume_m3: 8.0 * half[0] * half[1] * half[2],
                feature,
                label: format!("object {i}"),
                caption: format!("a thing number {i} in the room"),
                point_count: points_per_object as u64 * 3,
                detection_count: 3,
                points: (0..points_per_object)
                    .map(|_| {
                        [
                            (c[0] + g.unit() - 0.5) as f32,
                            (c[1] + g.unit() - 0.5) as f32,
                            (c[2] + g.unit() - 0.5) as f32,
                        ]
                    })
                    .collect(),
            }
        })
        .collect();
    let frames = (0..n_frames)
        .map(|i| FrameVisibility {
            frame_index: (i * 2) as u32,
            stamp_ns: i as u64 * 100_000_000,
            world_from_base: Pose3 {
                translation: [i as f64 * 0.1, 0.0, 0.0],
                rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
            },
            object_ids: (0..n_objects)
                .filter(|_| g.next().is_multiple_of(8))
                .map(|j| ObjectId(j as u32))
                .collect(),
        })
        .collect();
    FusedFile {
        source: "apartment.mcap".into(),
        mapper_config_json: r#"{"voxel_m":0.02,"similarity":0.75}"#.into(),
        result: MapResult {
            objects,
            frames,
            feature_dim: dim as u32,
            structure_points: (0..n_frames)
                .map(|i| [i as f32 * 0.05 + 0.025, -1.975, 0.025])
                .collect(),
            stats: MapStats {
                frames: n_frames as u64,
                segments_in: 3 * n_objects as u64,
                objects: n_objects as u64,
                ..MapStats::default()
            },
        },
    }
}

fn small() -> FusedFile {
    synthetic(3, 4, 5, 4)
}

// ---------------------------------------------------------------- round trips

fn arb_file() -> impl Strategy<Value = FusedFile> {
    (0usize..6, 0u32..9, 0usize..5).prop_flat_map(|(n_objects, dim, n_frames)| {
        let object = (
            prop::array::uniform3(-50.0f64..50.0),
            prop::array::uniform3(0.0f64..3.0),
            prop::collection::vec(-1.0f32..1.0, dim as usize),
            ".{0,12}",
            ".{0,24}",
            any::<u64>(),
            any::<u32>(),
            prop::collection::vec(prop::array::uniform3(-50.0f32..50.0), 0..20),
        );
        let frame = (
            1u32..5,
            any::<u64>(),
            prop::array::uniform3(-50.0f64..50.0),
            prop::array::uniform4(-1.0f64..1.0),
            prop::collection::btree_set(0..n_objects.max(1) as u32, 0..=n_objects),
        );
        (
            prop::collection::vec(object, n_objects),
            prop::collection::vec(frame, n_frames),
            any::<[u64; 7]>(),
            ".{0,16}",
        )
            .prop_map(move |(objects, frames, stats, source)| {
                let objects: Vec<FusedObject> = objects
                    .into_iter()
                    .enumerate()
                    .map(
                        |(i, (c, half, feature, label, caption, pc, dc, points))| FusedObject {
                            id: ObjectId(i as u32),
                            centroid: c,
                            bbox_min: [c[0] - half[0], c[1] - half[1], c[2] - half[2]],
                            bbox_max: [c[0] + half[0], c[1] + half[1], c[2] + half[2]],
                            volume_m3: 8.0 * half[0] * half[1] * half[2],
                            feature,
                            label,
                            caption,
                            point_count: pc,
                            detection_count: dc,
                            points,
                        },
                    )
                    .collect();
                let mut frame_index = 0u32;
                let frames = frames
                    .into_iter()
                    .map(|(step, stamp_ns, t, q, ids)| {
                        frame_index += step;
                        FrameVisibility {
                            frame_index,
                            stamp_ns,
                            world_from_base: Pose3 {
                                translation: t,
                                rotation_xyzw: q,
                            },
                            object_ids: ids
                                .into_iter()
                                .filter(|&j| (j as usize) < n_objects)
                                .map(ObjectId)
                                .collect(),
                        }
                    })
                    .collect();
                let [a, b, c, d, e, f, g] = stats;
                FusedFile {
                    source,
                    mapper_config_json: r#"{"k":[1,2.5,"x"]}"#.into(),
                    result: MapResult {
                        stats: MapStats {
                            frames: a,
                            segments_in: b,
                            segments_rejected: c,
                            nonfinite_points_dropped: d,
                            merges: e,
                            post_merges: f,
                            dropped_few_detections: g,
                            objects: objects.len() as u64,
                            points_out_of_range_dropped: a ^ g,
                        },
                        objects,
                        frames,
                        feature_dim: dim,
                        structure_points: (0..(a % 7))
                            .map(|i| [i as f32 * 0.5, e as f32, -0.25])
                            .collect(),
                    },
                }
            })
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn random_results_load_back_equal(file in arb_file()) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("map.fused");
        file.save(&path).unwrap();
        let back = FusedFile::load(&path).unwrap();
        prop_assert_eq!(&back, &file);
        // Deterministic: the same result gives the same bytes.
        prop_assert_eq!(std::fs::read(&path).unwrap(), file.to_bytes().unwrap());
    }
}

#[test]
fn extreme_values_round_trip_bit_exactly() {
    let mut f = small();
    let o = &mut f.result.objects[0];
    o.points[0] = [f32::MAX, f32::MIN_POSITIVE, -0.0];
    o.feature[0] = f32::from_bits(1); // subnormal
    o.centroid = [1e300, -1e-300, 0.1 + 0.2];
    o.label = "Küchenstuhl 🪑".into();
    o.caption = String::new();
    f.result.frames[0].stamp_ns = u64::MAX;
    let back = FusedFile::from_bytes(&f.to_bytes().unwrap()).unwrap();
    assert_eq!(back, f);
    assert_eq!(
        back.result.objects[0].points[0][2].to_bits(),
        (-0.0f32).to_bits()
    );
}

#[test]
fn empty_result_round_trips() {
    let f = synthetic(0, 0, 384, 0);
    let bytes = f.to_bytes().unwrap();
    assert_eq!(FusedFile::from_bytes(&bytes).unwrap(), f);
}

// ---------------------------------------------------------------- corruption

#[test]
fn every_truncation_is_an_error() {
    let bytes = small().to_bytes().unwrap();
    for len in 0..bytes.len() {
        let e = FusedFile::from_bytes(&bytes[..len])
            .expect_err(&format!("a file cut to {len} bytes was accepted"));
        if len >= HEADER_LEN {
            assert!(
                matches!(
                    e,
                    FusedError::Container(ContainerError::Truncated { expected_bytes, found_bytes, .. })
                        if expected_bytes == bytes.len() as u64 && found_bytes == len as u64
                ),
                "cut to {len}: {e}"
            );
            assert!(
                e.to_string()
                    .contains(&format!("expected {} bytes, found {len}", bytes.len())),
                "{e}"
            );
        }
    }
}

#[test]
fn every_flipped_byte_is_an_error() {
    let bytes = small().to_bytes().unwrap();
    let payload_end = bytes.len() - TRAILER_LEN;
    for at in 0..bytes.len() {
        for mask in [0x01u8, 0x80] {
            let mut bad = bytes.clone();
            bad[at] ^= mask;
            let e = FusedFile::from_bytes(&bad).expect_err(&format!(
                "flipping bit {mask:#x} of byte {at} went unnoticed"
            ));
            let e = match e {
                FusedError::Container(e) => e,
                other => panic!("byte {at}: not a container error: {other}"),
            };
            match at {
                0..8 => assert!(matches!(e, ContainerError::BadMagic { .. }), "{at}: {e}"),
                // The payload length: too short or too long for the bytes present.
                16..24 => assert!(
                    matches!(
                        e,
                        ContainerError::Truncated { .. } | ContainerError::TrailingBytes { .. }
                    ),
                    "{at}: {e}"
                ),
                // Version, flags, payload, checksum: the checksum catches each.
                _ => assert!(
                    matches!(e, ContainerError::ChecksumMismatch { .. }),
                    "{at} (payload ends at {payload_end}): {e}"
                ),
            }
        }
    }
}

#[test]
fn corrupt_payload_with_a_fixed_checksum_is_an_error_not_a_panic() {
    // A writer bug (or a deliberate edit) behind a valid checksum: the decoder must still
    // stop cleanly. Every byte of the payload is set to a few values and re-framed.
    let file = small();
    let payload = file.to_payload().unwrap();
    let mut accepted_changes = 0;
    for at in 0..payload.len() {
        for v in [0x00u8, 0xFF, 0x7F] {
            let mut p = payload.clone();
            if p[at] == v {
                continue;
            }
            p[at] = v;
            let bytes = container::encode_container(Kind::Fused, FORMAT_VERSION, &p);
            if let Ok(back) = FusedFile::from_bytes(&bytes) {
                // Some bytes are free data (a stamp, a count): then the result must differ
                // and still be valid.
                assert_ne!(back, file, "byte {at} = {v:#x} changed nothing");
                back.validate().unwrap();
                accepted_changes += 1;
            }
        }
    }
    assert!(accepted_changes > 0);
}

// ---------------------------------------------------------------- wrong files and versions

#[test]
fn a_scene_json_is_not_a_fused_file() {
    let path = repo_file("crates/opg-sim/data/apartment.scene.json");
    let e = FusedFile::load(&path).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("apartment.scene.json"), "{msg}");
    assert!(msg.contains("not an opg fused segment file"), "{msg}");
    assert!(msg.contains("scene description"), "{msg}");
    assert!(matches!(
        e.root(),
        FusedError::Container(c) if matches!(c.root(), ContainerError::BadMagic { expected: Kind::Fused, .. })
    ));
}

#[test]
fn an_mcap_recording_is_not_a_fused_file() {
    let path = repo_file("fixtures/apartment.mcap");
    let e = FusedFile::load(&path).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("apartment.mcap"), "{msg}");
    assert!(msg.contains("not an opg fused segment file"), "{msg}");
    assert!(msg.contains("an MCAP file"), "{msg}");
    // Just the MCAP magic, too.
    let e = FusedFile::from_bytes(b"\x89MCAP0\r\n").unwrap_err();
    assert!(e.to_string().contains("MCAP"), "{e}");
}

#[test]
fn a_graph_file_is_not_a_fused_file() {
    let bytes = container::encode_container(Kind::Graph, 1, b"");
    let e = FusedFile::from_bytes(&bytes).unwrap_err();
    assert!(
        e.to_string().contains("looks like an opg graph file"),
        "{e}"
    );
}

#[test]
fn a_future_version_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("future.fused");
    let payload = small().to_payload().unwrap();
    container::write_container(&path, Kind::Fused, FORMAT_VERSION + 2, &payload).unwrap();
    let e = FusedFile::load(&path).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("future.fused"), "{msg}");
    assert!(
        msg.contains(&format!(
            "written by a newer opg: version {}, this build reads versions 1 to {FORMAT_VERSION}",
            FORMAT_VERSION + 2
        )),
        "{msg}"
    );
    let e =
        FusedFile::from_bytes(&container::encode_container(Kind::Fused, 0, &payload)).unwrap_err();
    assert!(e.to_string().contains("older than this build reads"), "{e}");
}

/// A version-1 file (no structure points) still loads, with none.
#[test]
fn a_version_1_file_loads_without_structure_points() {
    let file = small();
    assert!(!file.result.structure_points.is_empty());
    let payload = file.to_payload().unwrap();
    let v1_len = payload.len() - 4 - 12 * file.result.structure_points.len();
    let v1 = container::encode_container(Kind::Fused, 1, &payload[..v1_len]);
    let back = FusedFile::from_bytes(&v1).unwrap();
    assert!(back.result.structure_points.is_empty());
    assert_eq!(back.result.objects, file.result.objects);
    assert_eq!(back.result.frames, file.result.frames);
    // The same bytes as version 2 lack the structure section: an error naming it.
    let e = FusedFile::from_bytes(&container::encode_container(
        Kind::Fused,
        2,
        &payload[..v1_len],
    ))
    .unwrap_err();
    assert!(e.to_string().contains("structure point count"), "{e}");
}

// ---------------------------------------------------------------- limits and atomicity

#[test]
fn an_oversized_file_is_refused_before_reading() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("huge.fused");
    // A sparse 64 GiB file: reading it would take minutes and all memory; refusing it is
    // instant.
    let f = std::fs::File::create(&path).unwrap();
    f.set_len(64 << 30).unwrap();
    drop(f);
    let t = std::time::Instant::now();
    let e = FusedFile::load(&path).unwrap_err();
    assert!(t.elapsed().as_secs_f64() < 1.0);
    let msg = e.to_string();
    assert!(msg.contains("huge.fused"), "{msg}");
    assert!(msg.contains("over the 4294967296-byte limit"), "{msg}");
    assert!(matches!(
        e,
        FusedError::Container(ContainerError::TooLarge { size_bytes, .. }) if size_bytes == 64 << 30
    ));

    // A caller's own limit, on a genuine file.
    let path = dir.path().join("ok.fused");
    let file = small();
    file.save(&path).unwrap();
    let size = std::fs::metadata(&path).unwrap().len();
    assert!(matches!(
        FusedFile::load_with_limit(&path, size - 1).unwrap_err(),
        FusedError::Container(ContainerError::TooLarge { .. })
    ));
    assert_eq!(FusedFile::load_with_limit(&path, size).unwrap(), file);
}

#[test]
fn a_failing_save_leaves_the_existing_file_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("map.fused");
    let good = small();
    good.save(&path).unwrap();
    let before = std::fs::read(&path).unwrap();

    // A result the format refuses: nothing is written.
    let mut bad = synthetic(3, 4, 5, 4);
    bad.result.objects[1].points[2][1] = f32::NAN;
    let e = bad.save(&path).unwrap_err();
    assert!(
        e.to_string().contains("object 1: points[2] is not finite"),
        "{e}"
    );
    assert_eq!(std::fs::read(&path).unwrap(), before);

    // A write that fails at the rename (the target is a directory): the error names the
    // path and no temporary file is left behind.
    let target = dir.path().join("a-directory.fused");
    std::fs::create_dir(&target).unwrap();
    let e = good.save(&target).unwrap_err();
    assert!(
        matches!(e, FusedError::Container(ContainerError::Io { .. })),
        "{e}"
    );
    assert!(e.to_string().contains("a-directory.fused"), "{e}");
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
    assert_eq!(std::fs::read(&path).unwrap(), before);
    assert_eq!(FusedFile::load(&path).unwrap(), good);

    // A missing folder.
    let e = good
        .save(&dir.path().join("no/such/dir/map.fused"))
        .unwrap_err();
    assert!(e.to_string().contains("no/such/dir/map.fused"), "{e}");
}

// ---------------------------------------------------------------- validation

fn invalid(edit: impl FnOnce(&mut FusedFile)) -> InvalidFused {
    let mut f = small();
    edit(&mut f);
    match f.validate() {
        Err(e) => {
            // save refuses it with the same error.
            match f.to_bytes() {
                Err(FusedError::Invalid(e2)) => assert_eq!(e2, e),
                other => panic!("to_bytes accepted an invalid file: {other:?}"),
            }
            e
        }
        Ok(()) => panic!("accepted"),
    }
}

#[test]
fn validation_failures_are_named() {
    let cases: Vec<(InvalidFused, &str)> = vec![
        (
            invalid(|f| f.result.objects[2].id = ObjectId(7)),
            "object at position 2 has id 7",
        ),
        (
            invalid(|f| {
                f.result.objects[1].feature.pop();
            }),
            "object 1: feature has 4 values, the file's feature_dim is 5",
        ),
        (
            invalid(|f| f.result.objects[0].feature[3] = f32::INFINITY),
            "object 0: feature[3] is not finite",
        ),
        (
            invalid(|f| f.result.objects[2].points[0][0] = f32::NAN),
            "object 2: points[0] is not finite",
        ),
        (
            invalid(|f| f.result.objects[1].centroid[2] = f64::NAN),
            "object 1: centroid is not finite",
        ),
        (
            invalid(|f| {
                let o = &mut f.result.objects[1];
                o.bbox_min[2] = o.bbox_max[2] + 1.0;
            }),
            "object 1: bbox_min[2]",
        ),
        (
            invalid(|f| f.result.objects[0].volume_m3 = -1.0),
            "object 0: volume_m3 = -1 is negative",
        ),
        (
            invalid(|f| f.result.frames[2].frame_index = f.result.frames[1].frame_index),
            "frame at position 2 has frame_index 2, not above the previous 2",
        ),
        (
            invalid(|f| f.result.frames[1].object_ids = vec![ObjectId(0), ObjectId(3)]),
            "frame 2: object id 3 does not exist (the file has 3 objects)",
        ),
        (
            invalid(|f| f.result.frames[1].object_ids = vec![ObjectId(2), ObjectId(1)]),
            "frame 2: object ids not strictly ascending (2 then 1)",
        ),
        (
            invalid(|f| f.result.frames[3].world_from_base.rotation_xyzw[0] = f64::NAN),
            "frame 6: world_from_base is not finite",
        ),
        (
            invalid(|f| f.result.stats.objects = 9),
            "stats.objects is 9, but there are 3 objects",
        ),
        (
            invalid(|f| f.mapper_config_json = "{voxel".into()),
            "mapper_config_json is not valid JSON",
        ),
    ];
    for (e, expected) in cases {
        assert!(e.to_string().contains(expected), "{e} ≠ {expected}");
    }
}

#[test]
fn load_validates_what_it_decodes() {
    // An invalid result behind a valid container (as a buggy or foreign writer might make):
    // load names the file and the object.
    let file = small();
    let mut payload = file.to_payload().unwrap();
    let head = 4 + file.source.len() + 4 + file.mapper_config_json.len() + 12 + 72;
    let second = head + opg_core::fused::OBJECT_RECORD_LEN;
    payload[second..second + 4].copy_from_slice(&5u32.to_le_bytes());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad-ids.fused");
    container::write_container(&path, Kind::Fused, FORMAT_VERSION, &payload).unwrap();
    let e = FusedFile::load(&path).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("bad-ids.fused"), "{msg}");
    assert!(msg.contains("object at position 1 has id 5"), "{msg}");
    assert!(matches!(
        e.root(),
        FusedError::Invalid(InvalidFused::IdOutOfOrder { position: 1, .. })
    ));
}

// ---------------------------------------------------------------- measurement

/// `cargo test --release -p opg-core --test fused -- --ignored --nocapture measure`
#[test]
#[ignore = "timing; run with --release"]
fn measure_save_and_load() {
    let dir = tempfile::tempdir().unwrap();
    for (name, file) in [
        (
            "100 objects x 5000 points, 384-d",
            synthetic(100, 5000, 384, 600),
        ),
        (
            "1500 objects x 20 points, 512-d",
            synthetic(1500, 20, 512, 600),
        ),
    ] {
        let path = dir.path().join("m.fused");
        let reps = 20;
        let t = std::time::Instant::now();
        for _ in 0..reps {
            file.save(&path).unwrap();
        }
        let save_ms = t.elapsed().as_secs_f64() * 1e3 / reps as f64;
        let t = std::time::Instant::now();
        for _ in 0..reps {
            let back = FusedFile::load(&path).unwrap();
            assert_eq!(back.result.objects.len(), file.result.objects.len());
        }
        let load_ms = t.elapsed().as_secs_f64() * 1e3 / reps as f64;
        let bytes = std::fs::read(&path).unwrap();
        let t = std::time::Instant::now();
        for _ in 0..reps {
            assert_eq!(file.to_bytes().unwrap().len(), bytes.len());
        }
        let encode_ms = t.elapsed().as_secs_f64() * 1e3 / reps as f64;
        let t = std::time::Instant::now();
        for _ in 0..reps {
            FusedFile::from_bytes(&bytes).unwrap();
        }
        let decode_ms = t.elapsed().as_secs_f64() * 1e3 / reps as f64;
        println!(
            "{name}: {:.2} MB, save {save_ms:.2} ms (incl. fsync), validate+encode in memory {encode_ms:.2} ms, load {load_ms:.2} ms, decode+validate from memory {decode_ms:.2} ms",
            bytes.len() as f64 / 1e6
        );
        assert_eq!(FusedFile::load(&path).unwrap(), file);
    }
}

// ---------------------------------------------------------------- the documented Python reader

/// The Python reader in `docs/fused-format.md` reads what `save` writes (keeps the layout
/// description honest). Skipped, loudly, where no `python3` is installed.
#[test]
fn the_documented_python_reader_reads_a_saved_file() {
    let doc = std::fs::read_to_string(repo_file("docs/fused-format.md")).unwrap();
    let start = doc.find("```python\n").expect("a python block") + "```python\n".len();
    let end = start + doc[start..].find("```").expect("end of the python block");
    let reader = &doc[start..end];
    let script =
        format!("{reader}\nimport json, sys\nprint(json.dumps(read_fused(sys.argv[1])))\n");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("py.fused");
    let mut file = small();
    file.result.objects[1].label = "Küchenstuhl".into();
    file.save(&path).unwrap();
    let out = match std::process::Command::new("python3")
        .arg("-c")
        .arg(&script)
        .arg(&path)
        .output()
    {
        Ok(out) => out,
        Err(e) => {
            eprintln!("SKIPPED: python3 not runnable ({e})");
            return;
        }
    };
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let r = &file.result;
    assert_eq!(v["source"], file.source.as_str());
    assert_eq!(v["mapper_config_json"], file.mapper_config_json.as_str());
    assert_eq!(v["feature_dim"], r.feature_dim);
    assert_eq!(v["stats"]["objects"], r.stats.objects);
    assert_eq!(v["stats"]["segments_in"], r.stats.segments_in);
    let objects = v["objects"].as_array().unwrap();
    assert_eq!(objects.len(), r.objects.len());
    for (py, o) in objects.iter().zip(&r.objects) {
        assert_eq!(py["id"], o.id.0);
        assert_eq!(py["label"], o.label.as_str());
        assert_eq!(py["caption"], o.caption.as_str());
        assert_eq!(py["point_count"], o.point_count);
        assert_eq!(py["detection_count"], o.detection_count);
        assert_eq!(py["volume_m3"].as_f64().unwrap(), o.volume_m3);
        for k in 0..3 {
            assert_eq!(py["centroid"][k].as_f64().unwrap(), o.centroid[k]);
            assert_eq!(py["bbox_min"][k].as_f64().unwrap(), o.bbox_min[k]);
            assert_eq!(py["bbox_max"][k].as_f64().unwrap(), o.bbox_max[k]);
        }
        let feature: Vec<f32> = py["feature"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap() as f32)
            .collect();
        assert_eq!(feature, o.feature);
        let points: Vec<[f32; 3]> = py["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| {
                let c = |k: usize| p[k].as_f64().unwrap() as f32;
                [c(0), c(1), c(2)]
            })
            .collect();
        assert_eq!(points, o.points);
    }
    let structure: Vec<[f32; 3]> = v["structure_points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| [0, 1, 2].map(|k| p[k].as_f64().unwrap() as f32))
        .collect();
    assert_eq!(structure, r.structure_points);
    let frames = v["frames"].as_array().unwrap();
    assert_eq!(frames.len(), r.frames.len());
    for (py, f) in frames.iter().zip(&r.frames) {
        assert_eq!(py["frame_index"], f.frame_index);
        assert_eq!(py["stamp_ns"], f.stamp_ns);
        let ids: Vec<u32> = py["object_ids"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap() as u32)
            .collect();
        assert_eq!(ids, f.object_ids.iter().map(|i| i.0).collect::<Vec<_>>());
        assert_eq!(
            py["translation"][0].as_f64().unwrap(),
            f.world_from_base.translation[0]
        );
        assert_eq!(
            py["rotation_xyzw"][3].as_f64().unwrap(),
            f.world_from_base.rotation_xyzw[3]
        );
    }
}
