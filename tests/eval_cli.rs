//! `opg eval` end to end (issue 8): E2 object navigation and E6 ablations on the fixture
//! apartment, the report's files, and the same report.json at one and two threads; E2's
//! episodes over DDS beside their in-process drives (issue 17).

mod common;
use common::{opg, repo, run_ok};

#[test]
fn e2_and_e6_on_the_fixture_give_the_same_report_at_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let mut reports = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.path().join(format!("t{threads}"));
        run_ok(
            opg()
                .env("RAYON_NUM_THREADS", threads)
                .args(["eval", "--only", "E2,E6", "--scenes"])
                .arg(repo("crates/opg-sim/data/apartment.scene.json"))
                .arg("--out")
                .arg(&out),
        );
        reports.push(std::fs::read(out.join("report.json")).expect("report.json written"));
    }
    assert!(
        reports[0] == reports[1],
        "report.json differs between 1 and 2 threads"
    );
    let v: serde_json::Value = serde_json::from_slice(&reports[0]).unwrap();
    assert_eq!(v["ran"], serde_json::json!(["E2", "E6"]));
    let e2 = &v["E2"];
    // evaluation.md: 5 targets × 10 starts.
    assert_eq!(e2["episodes"], 50);
    let (spl, success) = (e2["spl"].as_f64().unwrap(), e2["success"].as_f64().unwrap());
    // SPL weighs each success by at most 1, so it cannot exceed the success rate. Measured
    // 0.572 / 0.740 on this scene (seed 0; its draws are seeded by the name
    // `file:apartment.scene.json`).
    assert!(spl > 0.2 && spl <= success, "{e2}");
    // The final approach can only help: the same drives stopped at the goal node succeed less.
    assert!(e2["success_at_node"].as_f64().unwrap() <= success, "{e2}");
    // Every failed episode is counted once, at the first stage that failed (issue 18, item 3).
    let stages = e2["failure_stages"].as_object().unwrap();
    assert_eq!(stages.len(), 6, "{stages:?}");
    let failed: u64 = stages.values().map(|v| v.as_u64().unwrap()).sum();
    assert_eq!(
        failed,
        (50.0 * (1.0 - success)).round() as u64,
        "{stages:?}"
    );
    let scene = e2["per_scene"]
        .as_object()
        .unwrap()
        .values()
        .next()
        .unwrap();
    assert_eq!(scene["spl_by_target"].as_array().unwrap().len(), 5);
    // E6: every variant of evaluation.md (query switches and graph ablations), with its NSR
    // and SPL, under both laws; the range-aided full system is E2 (issue 18, item 3).
    for law in [&v["E6"], &v["E6"]["bearing_only"]] {
        for key in [
            "full",
            "without_room",
            "without_supporter",
            "without_relation",
            "graph_without_rooms",
            "graph_without_supporters",
            "graph_without_relations",
            "without_weighting",
        ] {
            let a = &law[key];
            assert!(
                a["nsr"].as_f64().is_some_and(|x| (0.0..=1.0).contains(&x)),
                "{key}: {a}"
            );
            assert!(a["spl"].as_f64().is_some(), "{key}: {a}");
            assert_eq!(a["covers"]["spl"]["scenes"], 1, "{key}: {a}");
        }
    }
    assert_eq!(v["E6"]["full"]["spl"], e2["spl"]);
    // report.md holds the paper-shaped tables, and the map of the scene's episodes is written.
    let out = dir.path().join("t1");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    for needle in [
        "## Summary",
        "| method / scene | Obj-1 | Obj-2 | Obj-3 | Obj-4 | Obj-5 | Avg. SPL |",
        "| variant | what is removed | NSR | SPL |",
        "**Bearing-only law (the paper's)**",
        "HOV-SG (paper)",
    ] {
        assert!(md.contains(needle), "report.md lacks {needle:?}");
    }
    let png = std::fs::read_dir(&out)
        .unwrap()
        .filter_map(|e| e.ok())
        .find(|e| e.file_name().to_string_lossy().starts_with("e2_"))
        .expect("an E2 map");
    let bytes = std::fs::read(png.path()).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
}

#[test]
fn e2_episodes_over_dds_succeed_as_they_do_in_process() {
    // Issue 17, item 3: the node and the simulated robot over DDS (the command re-runs itself
    // in a loopback-only network namespace), on 6 of the fixture's 50 E2 episodes, the same
    // seeds as in process.
    let v = common::json(&run_ok(
        opg()
            .args([
                "eval",
                "--only",
                "E2",
                "--over-dds",
                "6",
                "--json",
                "--scenes",
            ])
            .arg(repo("crates/opg-sim/data/apartment.scene.json")),
    ));
    let c = &v["E2"]["over_dds"];
    assert_eq!(c["episodes"], 6, "{c}");
    let eps = c["per_episode"].as_array().unwrap();
    assert_eq!(eps.len(), 6);
    // Evenly spaced: every target of the five is driven.
    let targets: std::collections::BTreeSet<u64> =
        eps.iter().map(|e| e["target"].as_u64().unwrap()).collect();
    assert_eq!(targets.len(), 5, "{c}");
    // An episode may fail both ways (measured: 5 of these 6 succeed in process; the pen's
    // start gives up on relocalisation before it moves), but one that succeeded in process
    // must have been driven over DDS.
    let mut driven = 0;
    for e in eps {
        assert!(e["driven"]["time_s"].as_f64().unwrap() > 1.0, "{e}");
        if e["success_in_process"] == true {
            assert!(
                e["driven"]["driven_m"].as_f64().unwrap() > 0.5,
                "never drove: {e}"
            );
            driven += 1;
        }
    }
    assert!(driven >= 4, "only {driven} of 6 succeeded in process: {c}");
    let diff = c["difference_points"].as_f64().unwrap();
    assert!(
        diff.abs() <= 2.0,
        "over DDS {diff:+} points from in process: {c}"
    );
    assert_eq!(c["agree"], 6, "{c}");
}

#[test]
fn the_realistic_condition_is_deterministic_harder_and_named_in_the_report() {
    // Issue 18, item 2: `--condition realistic` senses every scene with occluding objects,
    // CLIP-like features, a detector's labels and missing ranges (docs/conditions.md). Same
    // bytes at one and two threads; the report names its condition; fewer objects are mapped
    // than in the standard condition (measured on the fixture: recall 0.532 vs 0.968).
    let dir = tempfile::tempdir().unwrap();
    let scene = repo("crates/opg-sim/data/apartment.scene.json");
    let mut reports = Vec::new();
    for (condition, threads) in [("realistic", "1"), ("realistic", "2"), ("standard", "2")] {
        let out = dir.path().join(format!("{condition}{threads}"));
        run_ok(
            opg()
                .env("RAYON_NUM_THREADS", threads)
                .args(["eval", "--only", "mapping,E1", "--condition", condition])
                .arg("--scenes")
                .arg(&scene)
                .arg("--out")
                .arg(&out),
        );
        reports.push(std::fs::read(out.join("report.json")).expect("report.json written"));
    }
    assert!(
        reports[0] == reports[1],
        "the realistic report differs between 1 and 2 threads"
    );
    let real: serde_json::Value = serde_json::from_slice(&reports[0]).unwrap();
    let standard: serde_json::Value = serde_json::from_slice(&reports[2]).unwrap();
    assert_eq!(real["condition"], "realistic");
    assert_eq!(standard["condition"], "standard");
    let recall = |v: &serde_json::Value| v["mapping"]["recall"].as_f64().unwrap();
    assert!(
        recall(&real) < recall(&standard) - 0.1,
        "realistic recall {} vs standard {}",
        recall(&real),
        recall(&standard)
    );
    let md = std::fs::read_to_string(dir.path().join("realistic1/report.md")).unwrap();
    assert!(
        md.contains("*realistic*"),
        "report.md does not name its condition"
    );
    // An unknown condition is refused by name.
    let out = opg()
        .args(["eval", "--condition", "foggy", "--only", "mapping"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("foggy"));
}

#[test]
fn realistic_worlds_in_the_realistic_condition_give_the_same_report_at_one_and_two_threads() {
    // Issue 18, item 7: `opg eval --set realistic --condition realistic` is deterministic at one
    // and two threads. The whole set takes about a quarter of an hour (docs/eval.md), so this
    // test takes one scene of each of the set's families — a realistic floor plan (corridor,
    // open plan, narrow doors) and a ProcTHOR house — in the realistic condition, and runs the
    // sensing, mapping, both graphs, E1, E3 and E4 (both servo laws) on them. The drives of
    // E2, E5 and E6 reduce as E4's do; the fixture test above runs E2 and E6 (both laws) at one
    // and two threads.
    let dir = tempfile::tempdir().unwrap();
    let plan = dir.path().join("plan.scene.json");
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
            .arg(&plan),
    );
    let house = dir.path().join("house.scene.json");
    run_ok(
        opg()
            .args(["world", "import-procthor"])
            .arg(repo("fixtures/procthor/houses/house_3703.json"))
            .arg("-o")
            .arg(&house),
    );
    let mut reports = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.path().join(format!("t{threads}"));
        run_ok(
            opg()
                .env("RAYON_NUM_THREADS", threads)
                .args(["eval", "--condition", "realistic"])
                .args([
                    "--only",
                    "mapping,scene_graph,path_graph,E1,E3,E4",
                    "--scenes",
                ])
                .arg(&plan)
                .arg(&house)
                .arg("--out")
                .arg(&out),
        );
        reports.push(std::fs::read(out.join("report.json")).expect("report.json written"));
    }
    assert!(
        reports[0] == reports[1],
        "report.json differs between 1 and 2 threads"
    );
    let v: serde_json::Value = serde_json::from_slice(&reports[0]).unwrap();
    assert_eq!(v["condition"], "realistic");
    assert_eq!(
        v["ran"],
        serde_json::json!(["mapping", "scene_graph", "path_graph", "E1", "E3", "E4"])
    );
    // Both laws in E4 (issue 18, item 3), on the same pairs.
    assert!(
        v["E4"]["bearing_only"].is_object(),
        "E4 has no bearing_only block"
    );
    assert!(v["E4"]["episodes"].as_u64().unwrap() > 0, "{}", v["E4"]);
}
