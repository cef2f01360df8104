//! `opg localize GRAPH --observation OBS.json` (issue 6, paper §III-D.2) on the hand-built
//! example graph and the committed example observation: the right node at rank 1 with the
//! robot's heading, every node's own view finds it, and bad observations get clear errors.

mod common;

use common::{json, opg, repo, run_err, run_ok};
use opg::core::geometry::wrap_angle;
use opg::core::graph::example::{EXAMPLE_OBSERVATION_NODE, EXAMPLE_OBSERVATION_YAW_RAD};
use opg::core::graph::{example_graph, example_observation, observation_near};
use std::path::{Path, PathBuf};

fn write_json(dir: &Path, name: &str, v: &impl serde::Serialize) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, serde_json::to_vec_pretty(v).unwrap()).unwrap();
    p
}

/// `fixtures/example.observation.json` is what `example_observation` writes.
/// Regenerate with `OPG_REGEN_FIXTURES=1 cargo test --test localize_cli example_observation`.
#[test]
fn example_observation_fixture_is_current() {
    let path = repo("fixtures/example.observation.json");
    let mut bytes = serde_json::to_vec_pretty(&example_observation()).unwrap();
    bytes.push(b'\n');
    if std::env::var_os("OPG_REGEN_FIXTURES").is_some() {
        std::fs::write(&path, &bytes).unwrap();
    }
    assert!(
        std::fs::read(&path).unwrap_or_default() == bytes,
        "fixtures/example.observation.json is stale: run OPG_REGEN_FIXTURES=1 cargo test --test localize_cli example_observation"
    );
}

#[test]
fn the_example_observation_finds_its_node_and_heading() {
    let out = run_ok(
        opg()
            .arg("localize")
            .arg(repo("fixtures/example.opg"))
            .arg("--observation")
            .arg(repo("fixtures/example.observation.json"))
            .args(["--top", "3", "--json"]),
    );
    let v = json(&out);
    let m = v["matches"].as_array().unwrap();
    assert_eq!(m.len(), 3);
    assert_eq!(m[0]["node"], EXAMPLE_OBSERVATION_NODE.0);
    assert_eq!(m[0]["rank"], 1);
    let heading = m[0]["heading_rad"].as_f64().unwrap();
    // 10° bins, sub-bin refined; the 0.2 m offset moves near objects' bearings a little.
    assert!(
        wrap_angle(heading - EXAMPLE_OBSERVATION_YAW_RAD).abs() < 0.1,
        "heading {heading}"
    );
    // Verification places the robot where the example put it (0.2 m east, 0.1 m south of the
    // node; the observation is noise-free), and the other nodes follow by distance from there.
    let off = |x: &serde_json::Value| {
        let o = x["offset_xy_m"].as_array().expect("verified");
        [o[0].as_f64().unwrap(), o[1].as_f64().unwrap()]
    };
    let o = off(&m[0]);
    assert!(
        (o[0] - 0.2).abs() < 1e-6 && (o[1] + 0.1).abs() < 1e-6,
        "{o:?}"
    );
    assert!(m[0]["inliers"].as_u64().unwrap() >= 3);
    let d: Vec<f64> = m.iter().map(|x| off(x)[0].hypot(off(x)[1])).collect();
    assert!(d.windows(2).all(|w| w[0] <= w[1]), "{d:?}");
    assert_eq!(v["keypoints"], example_observation().keypoints.len());
    // The text form names the node and the heading in degrees.
    let text = String::from_utf8(
        run_ok(
            opg()
                .arg("localize")
                .arg(repo("fixtures/example.opg"))
                .arg("--observation")
                .arg(repo("fixtures/example.observation.json")),
        )
        .stdout,
    )
    .unwrap();
    let first = text.lines().nth(2).unwrap_or_default();
    assert!(
        first.trim_start().starts_with('1')
            && first.contains(&format!(" {} ", EXAMPLE_OBSERVATION_NODE.0)),
        "{text}"
    );
    assert!(
        first.contains("57.") || first.contains("58.") || first.contains("56."),
        "{text}"
    );
}

#[test]
fn every_node_with_a_view_is_found_from_near_it_at_any_heading() {
    let g = example_graph();
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("g.opg");
    g.save(&graph).unwrap();
    for n in g.path.nodes.iter().filter(|n| n.snapshot.len() >= 3) {
        let yaw = -2.5 + 0.7 * f64::from(n.id.0);
        let obs = observation_near(&g, n.id, [0.0, 0.0], yaw).unwrap();
        let p = write_json(dir.path(), &format!("obs{}.json", n.id.0), &obs);
        let v = json(&run_ok(
            opg()
                .arg("localize")
                .arg(&graph)
                .arg("--observation")
                .arg(&p)
                .args(["--top", "1", "--json"]),
        ));
        assert_eq!(v["matches"][0]["node"], n.id.0, "node {}", n.id.0);
        let h = v["matches"][0]["heading_rad"].as_f64().unwrap();
        assert!(
            wrap_angle(h - yaw).abs() < 0.05,
            "node {}: {h} vs {yaw}",
            n.id.0
        );
    }
}

#[test]
fn bad_observations_are_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let graph = repo("fixtures/example.opg");
    let localize = |obs: &Path| {
        let mut c = opg();
        c.arg("localize").arg(&graph).arg("--observation").arg(obs);
        c
    };
    // No detections.
    let empty = dir.path().join("empty.json");
    std::fs::write(&empty, r#"{"fov_rad": 6.28, "keypoints": []}"#).unwrap();
    let e = run_err(&mut localize(&empty));
    assert!(e.contains("no keypoints"), "{e}");
    // A feature of the wrong dimension (the graph's is 8).
    let mut obs = example_observation();
    obs.keypoints[1].feature.truncate(5);
    let label = obs.keypoints[1].label.clone();
    let short = write_json(dir.path(), "short.json", &obs);
    let e = run_err(&mut localize(&short));
    assert!(
        e.contains("keypoint 1") && e.contains(&label) && e.contains('5') && e.contains('8'),
        "{e}"
    );
    // A misspelt field names its path.
    let typo = dir.path().join("typo.json");
    std::fs::write(
        &typo,
        r#"{"keypoints": [{"bearing_rad": 0.1, "lable": "mug", "feature": [1,0,0,0,0,0,0,0]}]}"#,
    )
    .unwrap();
    let e = run_err(&mut localize(&typo));
    assert!(e.contains("keypoints[0]") && e.contains("lable"), "{e}");
    // Not JSON, and a missing file.
    let junk = dir.path().join("junk.json");
    std::fs::write(&junk, b"\x00\x01 not json").unwrap();
    let e = run_err(&mut localize(&junk));
    assert!(e.contains("junk.json"), "{e}");
    let e = run_err(&mut localize(&dir.path().join("missing.json")));
    assert!(e.contains("missing.json"), "{e}");
    // A graph that is not a graph.
    let e = run_err(
        opg()
            .arg("localize")
            .arg(&junk)
            .arg("--observation")
            .arg(repo("fixtures/example.observation.json")),
    );
    assert!(e.contains("junk.json"), "{e}");
}
