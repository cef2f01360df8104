//! `opg world record --rgbd DIR`: the TUM RGB-D layout, what its files say (decoded PNGs
//! back-projected with the written intrinsics and poses land in the scene's boxes), the same
//! bytes at one and two threads, and the refusal to write into a folder that is not empty.

mod common;

use common::{json, opg, repo, run_err, run_ok};
use opg::sim::world::Scene;
use std::collections::BTreeMap;
use std::path::Path;

const SCENE: &str = "crates/opg-sim/data/apartment.scene.json";

/// `opg world record SCENE --rgbd DIR` with a few small frames.
fn record_rgbd(dir: &Path, threads: &str) -> std::process::Output {
    run_ok(
        opg()
            .env("RAYON_NUM_THREADS", threads)
            .args(["world", "record"])
            .arg(repo(SCENE))
            .arg("--rgbd")
            .arg(dir)
            .args(["--frames", "4", "--stride", "60", "--rgbd-size", "80x60"])
            .arg("--json"),
    )
}

/// Every file under `dir`, by relative path.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// The data lines of a TUM list (comments dropped), split at spaces.
fn rows(text: &[u8]) -> Vec<Vec<String>> {
    (String::from_utf8_lossy(text).lines())
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split(' ').map(str::to_string).collect())
        .collect()
}

/// A 16-bit grayscale PNG's samples.
fn read_png16(bytes: &[u8]) -> (u32, u32, Vec<u16>) {
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes))
        .read_info()
        .unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.bit_depth, png::BitDepth::Sixteen);
    assert_eq!(info.color_type, png::ColorType::Grayscale);
    let samples = (buf[..info.buffer_size()].chunks_exact(2))
        .map(|b| u16::from_be_bytes([b[0], b[1]]))
        .collect();
    (info.width, info.height, samples)
}

/// `q · v` for a unit quaternion `(x, y, z, w)`.
fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let (u, w) = ([q[0], q[1], q[2]], q[3]);
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let t = cross(u, v).map(|c| 2.0 * c);
    let ut = cross(u, t);
    [0, 1, 2].map(|i| v[i] + w * t[i] + ut[i])
}

#[test]
fn writes_the_tum_layout_whose_pixels_back_project_into_the_boxes() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("nested").join("apartment-rgbd");
    let v = json(&record_rgbd(&dir, "2"));
    assert_eq!(v["rgbd"]["frames"], 4, "{v}");
    assert_eq!(
        (v["rgbd"]["width"].clone(), v["rgbd"]["height"].clone()),
        (80.into(), 60.into())
    );
    assert!(
        v.get("summary").is_none() && v.get("frames").is_none(),
        "no MCAP without -o: {v}"
    );
    let f = files(&dir);
    for name in [
        "rgb.txt",
        "depth.txt",
        "label.txt",
        "groundtruth.txt",
        "odometry.txt",
        "intrinsics.json",
        "labels.json",
        "README.md",
    ] {
        assert!(f.contains_key(name), "{name} missing: {:?}", f.keys());
    }
    // The lists: one line a frame, the same stamps, the files they name exist.
    let lists = ["rgb", "depth", "label"].map(|l| rows(&f[&format!("{l}.txt")]));
    let stamps: Vec<&str> = lists[0].iter().map(|r| r[0].as_str()).collect();
    assert_eq!(stamps, ["0.000000", "6.000000", "12.000000", "18.000000"]);
    for (list, sub) in lists.iter().zip(["rgb", "depth", "label"]) {
        assert_eq!(list.len(), 4);
        for (row, stamp) in list.iter().zip(&stamps) {
            assert_eq!(row, &[stamp.to_string(), format!("{sub}/{stamp}.png")]);
            assert!(f[&row[1]].starts_with(b"\x89PNG"), "{}", row[1]);
        }
    }
    let images = f.keys().filter(|k| k.ends_with(".png")).count();
    assert_eq!(images, 12, "3 images a frame and nothing else");
    let truth = rows(&f["groundtruth.txt"]);
    assert_eq!(truth.len(), 4);
    assert!(truth.iter().all(|r| r.len() == 8));

    let k: serde_json::Value = serde_json::from_slice(&f["intrinsics.json"]).unwrap();
    assert_eq!(k["format"], "opg.rgbd");
    assert_eq!(
        (k["width"].clone(), k["height"].clone()),
        (80.into(), 60.into())
    );
    assert!((k["depth_scale"].as_f64().unwrap() - 1.0 / 5000.0).abs() < 1e-12);
    let [fx, fy, cx, cy] = ["fx", "fy", "cx", "cy"].map(|n| k[n].as_f64().unwrap());
    let scene = Scene::load(&repo(SCENE)).unwrap();
    let labels: serde_json::Value = serde_json::from_slice(&f["labels.json"]).unwrap();
    let entries = labels["labels"].as_array().unwrap();
    assert_eq!(entries.len(), scene.objects.len());
    let label_to_object: BTreeMap<u64, u64> = (entries.iter())
        .map(|e| {
            (
                e["label"].as_u64().unwrap(),
                e["object_id"].as_u64().unwrap(),
            )
        })
        .collect();
    for e in entries {
        let o = scene
            .object(e["object_id"].as_u64().unwrap() as u32)
            .unwrap();
        assert_eq!(e["category"], o.category.as_str());
    }

    // Decode, back-project with the written intrinsics and poses, and land in the boxes.
    let mut labelled = 0;
    for (i, stamp) in stamps.iter().enumerate() {
        let (w, h, depth) = read_png16(&f[&format!("depth/{stamp}.png")]);
        let (_, _, label) = read_png16(&f[&format!("label/{stamp}.png")]);
        assert_eq!((w, h), (80, 60));
        let p: Vec<f64> = truth[i][1..].iter().map(|s| s.parse().unwrap()).collect();
        assert!(
            depth.iter().filter(|d| **d > 0).count() > 2000,
            "frame {i} sees its room"
        );
        for (idx, (&raw, &l)) in depth.iter().zip(&label).enumerate() {
            if l == 0 {
                continue;
            }
            assert!(raw > 0, "a labelled pixel has a depth");
            let (u, v) = ((idx as u32 % w) as f64, (idx as u32 / w) as f64);
            let z = f64::from(raw) / 5000.0;
            let in_camera = [(u - cx) * z / fx, (v - cy) * z / fy, z];
            let r = rotate([p[3], p[4], p[5], p[6]], in_camera);
            let world = [r[0] + p[0], r[1] + p[1], r[2] + p[2]];
            let id = label_to_object[&u64::from(l)] as u32;
            let o = scene.object(id).unwrap();
            let (s, c) = o.yaw_rad.sin_cos();
            let d = [0, 1, 2].map(|a| world[a] - o.center[a]);
            let local = [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]];
            for a in 0..3 {
                assert!(
                    local[a].abs() <= o.size[a] / 2.0 + 0.03,
                    "frame {i} pixel ({u}, {v}) of object {id}: {local:?} outside {:?}",
                    o.size
                );
            }
            labelled += 1;
        }
    }
    assert!(labelled > 50, "{labelled} labelled pixels");
}

#[test]
fn the_same_bytes_at_one_and_two_threads_and_beside_a_recording() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("one"), tmp.path().join("two"));
    record_rgbd(&a, "1");
    // Two threads, and an MCAP recording of the same exploration in the same run.
    let mcap = tmp.path().join("run.mcap");
    let v = json(&run_ok(
        opg()
            .env("RAYON_NUM_THREADS", "2")
            .args(["world", "record"])
            .arg(repo(SCENE))
            .arg("-o")
            .arg(&mcap)
            .arg("--rgbd")
            .arg(&b)
            .args(["--frames", "4", "--stride", "60", "--rgbd-size", "80x60"])
            .arg("--json"),
    ));
    assert_eq!(v["frames"], 4, "{v}");
    assert_eq!(v["rgbd"]["frames"], 4, "{v}");
    let (fa, fb) = (files(&a), files(&b));
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    for (name, bytes) in &fa {
        assert!(bytes == &fb[name], "{name} differs between 1 and 2 threads");
    }
    assert!(mcap.exists());
}

#[test]
fn refuses_a_folder_that_is_not_empty_and_replaces_only_its_own() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("out");
    std::fs::create_dir(&dir).unwrap();
    std::fs::write(dir.join("notes.txt"), "mine").unwrap();
    let run = |frames: &str, extra: &[&str]| {
        let mut c = opg();
        c.args(["world", "record"])
            .arg(repo(SCENE))
            .arg("--rgbd")
            .arg(&dir)
            .args(["--frames", frames, "--rgbd-size", "32x24"])
            .args(extra);
        c
    };
    let e = run_err(&mut run("1", &[]));
    assert!(
        e.contains("is not empty") && e.contains("--overwrite"),
        "{e}"
    );
    let e = run_err(&mut run("1", &["--overwrite"]));
    assert!(e.contains("not an opg RGB-D folder"), "{e}");
    assert_eq!(files(&dir).len(), 1, "the folder is untouched");
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        1,
        "no staging left"
    );

    // An empty folder is filled; a second run needs --overwrite, which replaces it.
    std::fs::remove_file(dir.join("notes.txt")).unwrap();
    run_ok(&mut run("1", &[]));
    assert_eq!(rows(&files(&dir)["rgb.txt"]).len(), 1);
    let e = run_err(&mut run("1", &[]));
    assert!(e.contains("is not empty"), "{e}");
    run_ok(&mut run("2", &["--overwrite"]));
    assert_eq!(rows(&files(&dir)["rgb.txt"]).len(), 2);
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        1,
        "nothing left aside"
    );

    // A depth range beyond 16-bit TUM depth: a clear error, nothing written.
    let fresh = tmp.path().join("fresh");
    let e = run_err(
        opg()
            .args(["world", "record"])
            .arg(repo(SCENE))
            .arg("--rgbd")
            .arg(&fresh)
            .args(["--rgbd-max-depth", "20"]),
    );
    assert!(e.contains("13.107"), "{e}");
    assert!(!fresh.exists());
}

#[test]
fn needs_an_output_and_a_usable_size() {
    // Neither -o nor --rgbd: clap's usage error (exit 2) names the missing option.
    let out = opg()
        .args(["world", "record"])
        .arg(repo(SCENE))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--output"), "{stderr}");
    let tmp = tempfile::tempdir().unwrap();
    for bad in ["0x480", "640", "640xlots"] {
        let out = opg()
            .args(["world", "record"])
            .arg(repo(SCENE))
            .arg("--rgbd")
            .arg(tmp.path().join("never"))
            .args(["--rgbd-size", bad])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{bad}: {stderr}");
        assert!(
            stderr.contains("WIDTHxHEIGHT") || stderr.contains("1 to 16384"),
            "{stderr}"
        );
    }
    assert!(!tmp.path().join("never").exists());
}

/// `opg world record SCENE --rgbd DIR --condition NAME` with a few small frames, and `extra`.
fn record_condition(
    dir: &Path,
    threads: &str,
    condition: &str,
    extra: &[&str],
) -> serde_json::Value {
    json(&run_ok(
        opg()
            .env("RAYON_NUM_THREADS", threads)
            .args(["world", "record"])
            .arg(repo(SCENE))
            .arg("--rgbd")
            .arg(dir)
            .args(["--frames", "4", "--stride", "60", "--rgbd-size", "80x60"])
            .args(["--condition", condition])
            .args(extra)
            .arg("--json"),
    ))
}

#[test]
fn realistic_depth_is_noisy_and_the_same_bytes_at_one_and_two_threads() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b, s) = (
        tmp.path().join("one"),
        tmp.path().join("two"),
        tmp.path().join("standard"),
    );
    record_condition(&a, "1", "realistic", &[]);
    record_condition(&b, "2", "realistic", &[]);
    record_condition(&s, "2", "standard", &[]);
    let (fa, fb, fs) = (files(&a), files(&b), files(&s));
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    for (name, bytes) in &fa {
        assert!(bytes == &fb[name], "{name} differs between 1 and 2 threads");
    }
    // Against the standard condition: only the depth images and the metadata differ.
    assert_eq!(fa.keys().collect::<Vec<_>>(), fs.keys().collect::<Vec<_>>());
    let mut depth_differs = 0;
    for (name, bytes) in &fa {
        let same = bytes == &fs[name];
        if name.starts_with("depth/") {
            depth_differs += usize::from(!same);
        } else if name == "intrinsics.json" || name == "README.md" {
            assert!(!same, "{name}");
        } else {
            assert!(same, "{name} differs between the conditions");
        }
    }
    assert_eq!(depth_differs, 4, "every depth image is noisy");
    let k: serde_json::Value = serde_json::from_slice(&fa["intrinsics.json"]).unwrap();
    assert_eq!(k["condition"], "realistic", "{k}");
    assert_eq!(k["depth_noise"]["sigma_quadratic_per_m"], 0.0025, "{k}");
    let ks: serde_json::Value = serde_json::from_slice(&fs["intrinsics.json"]).unwrap();
    assert!(
        ks.get("condition").is_none() && ks.get("depth_noise").is_none(),
        "{ks}"
    );
    // Without --condition: the standard condition's bytes.
    let d = tmp.path().join("default");
    json(&record_rgbd(&d, "2"));
    assert!(files(&d) == fs, "no --condition is --condition standard");
}

#[test]
fn a_sensors_file_overrides_the_conditions_fields() {
    let tmp = tempfile::tempdir().unwrap();
    let sensors = tmp.path().join("sensors.json");
    std::fs::write(
        &sensors,
        r#"{"camera": {"depth_sigma_quadratic_per_m": 0.01}}"#,
    )
    .unwrap();
    let dir = tmp.path().join("k");
    let sensors_arg = sensors.to_str().unwrap();
    record_condition(&dir, "2", "realistic", &["--sensors", sensors_arg]);
    let k: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("intrinsics.json")).unwrap()).unwrap();
    assert_eq!(k["depth_noise"]["sigma_quadratic_per_m"], 0.01, "{k}");
    assert_eq!(
        k["depth_noise"]["sigma_fraction"], 0.0,
        "the realistic σ_f stays: {k}"
    );

    // Switched off by the file: noise-free depth, the standard condition's depth images.
    std::fs::write(&sensors, r#"{"camera": {"rgbd_depth_noise": false}}"#).unwrap();
    let (off, standard) = (tmp.path().join("off"), tmp.path().join("standard"));
    record_condition(&off, "2", "realistic", &["--sensors", sensors_arg]);
    record_condition(&standard, "2", "standard", &[]);
    let (fo, fs) = (files(&off), files(&standard));
    let k: serde_json::Value = serde_json::from_slice(&fo["intrinsics.json"]).unwrap();
    assert!(k.get("depth_noise").is_none(), "{k}");
    assert_eq!(k["condition"], "realistic");
    for (name, bytes) in &fo {
        if name.starts_with("depth/") {
            assert!(bytes == &fs[name], "{name}");
        }
    }

    // A bad field is refused with the file and the field named.
    std::fs::write(&sensors, r#"{"camera": {"depth_sigma": 0.01}}"#).unwrap();
    let e = run_err(
        opg()
            .args(["world", "record"])
            .arg(repo(SCENE))
            .arg("--rgbd")
            .arg(tmp.path().join("never"))
            .args(["--condition", "realistic", "--sensors", sensors_arg]),
    );
    assert!(
        e.contains("depth_sigma") && e.contains("sensors.json"),
        "{e}"
    );
    assert!(!tmp.path().join("never").exists());
}

#[test]
fn refuses_an_unknown_condition_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let out = opg()
        .args(["world", "record"])
        .arg(repo(SCENE))
        .arg("--rgbd")
        .arg(tmp.path().join("never"))
        .args(["--condition", "foggy"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("foggy") && stderr.contains("standard, realistic"),
        "{stderr}"
    );
    assert!(!tmp.path().join("never").exists());
}
