//! `opg sim nav` on the fixture: build the graph of the committed recording, drive a route,
//! check the JSON outcome and the picture, and the errors for bad input.

mod common;

use common::{opg, repo, run_ok};

use std::process::{Command, Output};

fn run(cmd: &mut Command) -> Output {
    cmd.output().expect("opg runs")
}

#[test]
fn sim_nav_drives_a_route_reports_json_and_draws_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("a.opg");
    run_ok(
        opg()
            .arg("build")
            .arg(repo("fixtures/apartment.mcap"))
            .arg("-o")
            .arg(&graph)
            .arg("--json"),
    );
    let png = dir.path().join("nav.png");
    let nav = |extra: &[&str]| {
        let mut c = opg();
        c.args(["sim", "nav"])
            .arg(repo("crates/opg-sim/data/apartment.scene.json"))
            .arg(&graph)
            .args(["--from", "11", "--to", "13", "--recording"])
            .arg(repo("fixtures/apartment.mcap"))
            .args(extra);
        c
    };
    let out = run_ok(
        nav(&["--json", "--render", png.to_str().unwrap()])
            .arg("--seed")
            .arg("0"),
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    assert_eq!(v["aligned"], true);
    assert_eq!(v["reached"], true, "{v:#}");
    assert_eq!(v["stop"]["reason"], "arrived");
    let route = v["route"].as_array().unwrap();
    assert_eq!(route.first().unwrap(), 11);
    assert_eq!(route.last().unwrap(), 13);
    let transitions = v["transitions"].as_array().unwrap();
    assert_eq!(transitions.len(), route.len() - 1);
    let last = transitions.last().unwrap();
    assert_eq!(last["node"], 13);
    assert!(last["end_error_m"].as_f64().unwrap() < 0.3, "{last}");
    let driven = v["driven_length_m"].as_f64().unwrap();
    let graph_m = v["graph_path_length_m"].as_f64().unwrap();
    assert!(
        driven > 0.5 * graph_m && driven < 2.0 * graph_m,
        "{driven} vs {graph_m}"
    );
    assert!(v["time_s"].as_f64().unwrap() > 0.0);
    let bytes = std::fs::read(&png).expect("the picture is written");
    assert!(bytes.starts_with(b"\x89PNG"));

    assert_eq!(v["servo"], "range-aided");

    // The paper's bearing-only law is an option: same route and seed, another drive.
    let out = run_ok(&mut nav(&[
        "--json",
        "--servo",
        "bearing-only",
        "--seed",
        "0",
    ]));
    let b: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    assert_eq!(b["servo"], "bearing-only");
    assert_eq!(b["route"], v["route"]);
    assert!(b["time_s"].as_f64().unwrap() > 0.0);
    assert_ne!(b["driven_length_m"], v["driven_length_m"], "{b:#}");

    // Text output names the route and the outcome.
    let out = run_ok(&mut nav(&[]));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("route 11 → 13"), "{text}");
    assert!(text.contains("reached node 13"), "{text}");

    // Without a recording the output says that map = world is assumed.
    let out = run_ok(
        opg()
            .args(["sim", "nav"])
            .arg(repo("crates/opg-sim/data/apartment.scene.json"))
            .arg(&graph)
            .args(["--from", "11", "--to", "13", "--json"]),
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["aligned"], false);
    let notes = v["notes"].to_string();
    assert!(notes.contains("map = world is assumed"), "{notes}");
}

#[test]
fn sim_nav_errors_name_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    // A graph file that is not one.
    let bogus = dir.path().join("bogus.opg");
    std::fs::write(&bogus, b"not a graph").unwrap();
    let out = run(opg()
        .args(["sim", "nav"])
        .arg(repo("crates/opg-sim/data/apartment.scene.json"))
        .arg(&bogus)
        .args(["--from", "0", "--to", "1"]));
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bogus.opg"), "{err}");

    // An unknown node.
    let out = run(opg()
        .args(["sim", "nav"])
        .arg(repo("crates/opg-sim/data/apartment.scene.json"))
        .arg(repo("fixtures/example.opg"))
        .args(["--from", "0", "--to", "99999"]));
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--to 99999") && err.contains("no such node"),
        "{err}"
    );

    // A missing scene file.
    let out = run(opg()
        .args(["sim", "nav"])
        .arg(dir.path().join("missing.scene.json"))
        .arg(repo("fixtures/example.opg"))
        .args(["--from", "0", "--to", "1"]));
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("missing.scene.json"), "{err}");
}
