//! End-to-end tests of the `opg` command: determinism across thread counts, the committed
//! fixtures, `--json` outputs, clear errors.

mod common;

use common::{json, opg, repo, run_err, run_ok};
use std::path::Path;

#[test]
fn generate_and_record_are_identical_at_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let mut files = Vec::new();
    for threads in ["1", "2"] {
        let scene = dir.path().join(format!("s{threads}.scene.json"));
        let rec = dir.path().join(format!("r{threads}.mcap"));
        run_ok(
            opg()
                .env("RAYON_NUM_THREADS", threads)
                .args(["world", "generate", "--seed", "21", "-o"])
                .arg(&scene),
        );
        run_ok(
            opg()
                .env("RAYON_NUM_THREADS", threads)
                .args(["world", "record"])
                .arg(&scene)
                .arg("-o")
                .arg(&rec)
                .args(["--frames", "150", "--seed", "5"]),
        );
        files.push((std::fs::read(&scene).unwrap(), std::fs::read(&rec).unwrap()));
    }
    assert!(
        files[0].0 == files[1].0,
        "generate differs between 1 and 2 threads"
    );
    assert!(
        files[0].1 == files[1].1,
        "record differs between 1 and 2 threads"
    );
    assert!(files[0].1.len() > 10_000, "the recording has content");
}

#[test]
fn committed_fixtures_are_what_regeneration_makes() {
    // The same commands as scripts/regen-fixtures, into a temporary folder.
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("apartment.scene.json");
    let rec = dir.path().join("apartment.mcap");
    let house = dir.path().join("procthor_746.scene.json");
    run_ok(
        opg()
            .args(["world", "generate", "--seed", "1", "-o"])
            .arg(&scene),
    );
    run_ok(
        opg()
            .args(["world", "record"])
            .arg(&scene)
            .arg("-o")
            .arg(&rec)
            .args(["--seed", "0", "--stride", "30"]),
    );
    run_ok(
        opg()
            .args(["world", "import-procthor"])
            .arg(repo("fixtures/procthor/houses/procthor_746.json"))
            .arg("-o")
            .arg(&house),
    );
    for (made, committed) in [
        (scene, "crates/opg-sim/data/apartment.scene.json"),
        (rec, "fixtures/apartment.mcap"),
        (house, "crates/opg-sim/data/procthor_746.scene.json"),
    ] {
        let a = std::fs::read(&made).unwrap();
        let b = std::fs::read(repo(committed)).unwrap_or_default();
        assert!(
            a == b,
            "{committed} is stale: run scripts/regen-fixtures and commit the result"
        );
    }
}

#[test]
fn record_json_reports_channels() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("r.mcap");
    let out = run_ok(
        opg()
            .args(["world", "record"])
            .arg(repo("crates/opg-sim/data/apartment.scene.json"))
            .arg("-o")
            .arg(&rec)
            .args(["--frames", "20", "--json"]),
    );
    let v = json(&out);
    assert_eq!(v["frames"], 20);
    let channels = v["messages_per_channel"].as_object().unwrap();
    assert!(channels.len() >= 4, "{channels:?}");
    assert!(v["segments"].as_u64().unwrap() > 0);
    assert!(
        out.stderr.is_empty(),
        "no progress output when not a terminal: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn generate_json_and_errors() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("s.scene.json");
    let v = json(&run_ok(
        opg()
            .args([
                "world", "generate", "--seed", "3", "--rooms", "6", "--json", "-o",
            ])
            .arg(&scene),
    ));
    assert_eq!(v["rooms"], 6);
    assert!(v["objects"].as_u64().unwrap() > v["supporters"].as_u64().unwrap());

    let bad = dir.path().join("bad.scene.json");
    std::fs::write(&bad, b"{\"format\": \"opg.scene\", \"version\": 9}").unwrap();
    let out = opg()
        .args(["world", "show"])
        .arg(&bad)
        .arg("-o")
        .arg(dir.path().join("x.png"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("unknown version 9") && err.contains("bad.scene.json"),
        "{err}"
    );
    assert!(!dir.path().join("x.png").exists());
}

#[test]
fn show_writes_png_and_svg() {
    let dir = tempfile::tempdir().unwrap();
    for ext in ["png", "svg"] {
        let p = dir.path().join(format!("map.{ext}"));
        run_ok(
            opg()
                .args(["world", "show"])
                .arg(repo("crates/opg-sim/data/apartment.scene.json"))
                .arg("-o")
                .arg(&p)
                .arg("--trajectory"),
        );
        let bytes = std::fs::read(&p).unwrap();
        match ext {
            "png" => assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n"),
            _ => assert!(String::from_utf8(bytes).unwrap().contains("<svg")),
        }
    }
}

#[test]
fn eval_rejects_unknown_keys_and_missing_scenes() {
    let out = opg().args(["eval", "--only", "E9"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown experiment \"E9\""));
    let out = opg()
        .args(["eval", "--only", "E2", "--scenes", "no/such.scene.json"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no/such.scene.json"));
}

#[test]
fn bench_quick_reports_the_record_figure() {
    let v = json(&run_ok(opg().args(["bench", "--quick", "--json"])));
    assert!(v["cores"].as_u64().unwrap() >= 1);
    assert_eq!(v["record"]["frames"], 200);
    assert!(v["record"]["apartment_s"].as_f64().unwrap() > 0.0);
    assert_eq!(v["mapping"]["frames"], 200);
    assert!(v["mapping"]["segments_per_s"].as_f64().unwrap() > 0.0);
    assert!(v["servo"]["step_us"].as_f64().unwrap() > 0.0);
    assert_eq!(v["servo"]["keypoints"], 32);
    assert!(
        v["localize"].is_null(),
        "the quick run leaves localisation out"
    );
}

#[test]
fn bench_names_the_cases_when_only_names_an_unknown_one() {
    let err = run_err(opg().args(["bench", "--only", "servo,nosuch"]));
    assert!(err.contains("\"nosuch\""), "{err}");
    assert!(err.contains("ros"), "the cases are listed: {err}");
}

#[test]
fn demo_runs_and_summarises() {
    let dir = tempfile::tempdir().unwrap();
    let v = json(&run_ok(
        opg().args(["demo", "--json", "--out"]).arg(dir.path()),
    ));
    assert!(v["frames"].as_u64().unwrap() > 100);
    assert!(v["fused_objects"].as_u64().unwrap() > 10);
    for f in [
        "scene_file",
        "recording",
        "fused",
        "picture",
        "graph",
        "nav_picture",
    ] {
        assert!(Path::new(v[f].as_str().unwrap()).exists(), "{f} missing");
    }
    // The whole chain ran: the default query found the vase on the TV stand, the route ends at
    // its goal node and the robot stopped within evaluation.md's 1.0 m of it (measured 0.77 m).
    assert_eq!(v["stages"].as_array().unwrap().len(), 10);
    let answer = v["answer"].as_str().unwrap();
    assert!(
        answer.starts_with("vase") && answer.contains("tv stand"),
        "{answer}"
    );
    assert!(v["answer_error_m"].as_f64().unwrap() < 0.5);
    assert!(v["route"].as_array().unwrap().len() >= 2);
    assert_eq!(v["arrived"], true);
    assert!(v["final_distance_m"].as_f64().unwrap() < 1.0, "{v}");
    // The graph it wrote is one `opg` reads back.
    let graph = v["graph"].as_str().unwrap();
    let info = json(&run_ok(opg().args(["inspect", graph, "--json"])));
    assert_eq!(info["nav_nodes"], v["nodes"]);
}

#[test]
fn map_is_identical_at_one_and_two_threads_and_reports_json() {
    let dir = tempfile::tempdir().unwrap();
    let mut outs = Vec::new();
    for threads in ["1", "2"] {
        let fused = dir.path().join(format!("m{threads}.fused"));
        let v = json(&run_ok(
            opg()
                .env("RAYON_NUM_THREADS", threads)
                .args(["map"])
                .arg(repo("fixtures/apartment.mcap"))
                .arg("-o")
                .arg(&fused)
                .arg("--json"),
        ));
        assert_eq!(v["frames"], 62);
        assert!(v["objects"].as_u64().unwrap() > 10, "{v}");
        assert!(v["segments_per_s"].as_f64().unwrap() > 0.0);
        outs.push(std::fs::read(&fused).unwrap());
    }
    assert!(
        outs[0] == outs[1],
        "opg map differs between 1 and 2 threads"
    );
    let back = opg::core::fused::FusedFile::load(&dir.path().join("m1.fused")).unwrap();
    assert_eq!(back.result.frames.len(), 62);
}

#[test]
fn map_rejects_a_truncated_recording_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(repo("fixtures/apartment.mcap")).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let fused = dir.path().join("out.fused");
    let out = opg()
        .args(["map"])
        .arg(&cut)
        .arg("-o")
        .arg(&fused)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cut.mcap"), "the error names the file: {err}");
    assert!(!fused.exists(), "nothing may be written on failure");
}

#[test]
fn mapping_quality_holds_on_the_fixture_scenes() {
    // The bar (precision and recall ≥ 0.90, standard condition) on the two committed
    // scenes; `opg eval --only mapping` reports all seven.
    let v = json(&run_ok(
        opg()
            .args(["eval", "--only", "mapping", "--json", "--scenes"])
            .arg(repo("crates/opg-sim/data/apartment.scene.json"))
            .arg(repo("crates/opg-sim/data/procthor_746.scene.json")),
    ));
    let per_scene = v["mapping"]["per_scene"].as_object().unwrap();
    assert_eq!(per_scene.len(), 2);
    for (name, s) in per_scene {
        let (p, r) = (
            s["precision"].as_f64().unwrap(),
            s["recall"].as_f64().unwrap(),
        );
        assert!(
            p >= 0.9 && r >= 0.9,
            "{name}: precision {p:.3}, recall {r:.3}"
        );
    }
}

#[test]
fn generate_realistic_style_and_its_errors() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("r.scene.json");
    let v = json(&run_ok(
        opg()
            .args([
                "world",
                "generate",
                "--style",
                "realistic",
                "--seed",
                "1",
                "--json",
                "-o",
            ])
            .arg(&scene),
    ));
    assert!(v["rooms"].as_u64().unwrap() >= 14, "{v}");
    assert_eq!(v["name"], "realistic-1");
    let again = dir.path().join("r2.scene.json");
    run_ok(
        opg()
            .args([
                "world",
                "generate",
                "--style",
                "realistic",
                "--seed",
                "1",
                "-o",
            ])
            .arg(&again),
    );
    assert_eq!(
        std::fs::read(&scene).unwrap(),
        std::fs::read(&again).unwrap()
    );

    // --rooms does not apply to a floor plan: refused, nothing written.
    let refused = dir.path().join("x.scene.json");
    let err = run_err(
        opg()
            .args([
                "world",
                "generate",
                "--style",
                "realistic",
                "--seed",
                "1",
                "--rooms",
                "5",
                "-o",
            ])
            .arg(&refused),
    );
    assert!(
        err.contains("--rooms 5 applies to --style apartment only"),
        "{err}"
    );
    assert!(!refused.exists());
}

#[test]
fn a_closed_stdout_ends_the_command_quietly() {
    // `opg inspect G --json | head -c 10`: the reader closes the pipe before opg writes. A plain
    // `println!` panics there ("failed printing to stdout: Broken pipe"); opg stops quietly.
    let mut child = opg()
        .args(["inspect"])
        .arg(repo("fixtures/example.opg"))
        .arg("--json")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(out.status.success(), "{:?}: {stderr}", out.status);
}
