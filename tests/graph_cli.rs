//! End-to-end tests of the graph commands: `opg inspect`, `opg route`, `opg render`,
//! `opg export`, on the hand-built example graph (`opg::core::graph::example_graph`), and
//! their errors on bad graph files (truncated, corrupted, oversized, future version, not a
//! graph): a clear message, exit status 1, no panic, nothing half-written.

mod common;

use common::{json, opg, repo, run_err, run_ok};
use opg::core::NavNodeId;
use opg::core::container::{self, Kind};
use opg::core::graph::{FORMAT_VERSION, ObjectPathGraph, example_graph, node_link};
use std::path::{Path, PathBuf};

fn example_file(dir: &Path) -> PathBuf {
    let path = dir.join("example.opg");
    example_graph().save(&path).unwrap();
    path
}

/// `fixtures/example.opg` (read by the Python export test) is what `example_graph` saves.
/// Regenerate with `OPG_REGEN_FIXTURES=1 cargo test --test graph_cli example_fixture`.
#[test]
fn example_fixture_is_current() {
    let path = repo("fixtures/example.opg");
    if std::env::var_os("OPG_REGEN_FIXTURES").is_some() {
        example_graph().save(&path).unwrap();
    }
    let committed = std::fs::read(&path).unwrap_or_default();
    assert!(
        committed == example_graph().to_bytes().unwrap(),
        "fixtures/example.opg is stale: run OPG_REGEN_FIXTURES=1 cargo test --test graph_cli example_fixture"
    );
}

#[test]
fn inspect_counts_everything() {
    let dir = tempfile::tempdir().unwrap();
    let g = example_file(dir.path());
    let v = json(&run_ok(opg().arg("inspect").arg(&g).arg("--json")));
    assert_eq!(v["file_version"], FORMAT_VERSION);
    assert_eq!(v["feature_dim"], 8);
    assert_eq!(v["rooms"], 2);
    assert_eq!(v["rooms_by_label"]["living room"], 1);
    assert_eq!(v["supporters"], 4);
    assert_eq!(v["supporters_by_label"]["sofa"], 1);
    assert_eq!(v["regular_objects"], 4);
    assert_eq!(v["regular_objects_by_label"]["book"], 2);
    assert_eq!(v["relations"], 4);
    assert_eq!(v["relations_by_label"]["inside"], 1);
    assert_eq!(v["nav_nodes"], 7);
    assert_eq!(v["nav_nodes_by_kind"]["trajectory"], 4);
    assert_eq!(v["nav_nodes_by_kind"]["doorway"], 1);
    assert_eq!(v["edges"], 8);
    assert_eq!(v["components"], 1);
    let text = String::from_utf8(run_ok(opg().arg("inspect").arg(&g)).stdout).unwrap();
    assert!(text.contains("connected components: 1"), "{text}");
    assert!(
        text.contains("supporters: 4 (fridge 1, shelf 1, sofa 1, table 1)"),
        "{text}"
    );
}

#[test]
fn route_by_node_position_and_object() {
    let dir = tempfile::tempdir().unwrap();
    let g = example_file(dir.path());
    let v = json(&run_ok(
        opg()
            .arg("route")
            .arg(&g)
            .args(["--from", "0", "--to", "4", "--json"]),
    ));
    let nodes: Vec<u64> = v["route"]["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_u64().unwrap())
        .collect();
    assert_eq!(nodes.first(), Some(&0));
    assert_eq!(nodes.last(), Some(&4));
    assert!(nodes.contains(&2), "through the doorway node: {nodes:?}");
    let length = v["route"]["length_m"].as_f64().unwrap();
    // Dijkstra agrees.
    let d = json(&run_ok(opg().arg("route").arg(&g).args([
        "--from",
        "0",
        "--to",
        "4",
        "--algorithm",
        "dijkstra",
        "--json",
    ])));
    assert!((d["route"]["length_m"].as_f64().unwrap() - length).abs() < 1e-9);
    assert_eq!(d["algorithm"], "dijkstra");

    // From a position in the living room to the book inside the shelf (object 7).
    let v = json(&run_ok(opg().arg("route").arg(&g).args([
        "--at",
        "6.0,3.0",
        "--to-object",
        "7",
        "--json",
    ])));
    assert_eq!(v["from_position"]["line_of_sight"], true);
    assert_eq!(v["from"], 3, "{v}");
    assert_eq!(v["object"], 7);
    let goal = example_graph()
        .path
        .goal_of(opg::core::ObjectId(7))
        .unwrap();
    assert_eq!(v["to"], goal.0);
    let text = String::from_utf8(
        run_ok(
            opg()
                .arg("route")
                .arg(&g)
                .args(["--at", "6,3", "--to-object", "7"]),
        )
        .stdout,
    )
    .unwrap();
    assert!(text.contains("goal: object 7 (book)"), "{text}");
    assert!(text.contains(" → "), "{text}");

    // Negative coordinates parse (outside the flat: nearest node, not in sight).
    let v = json(&run_ok(
        opg()
            .arg("route")
            .arg(&g)
            .args(["--at", "-3,1.4", "--to", "0", "--json"]),
    ));
    assert_eq!(v["from_position"]["line_of_sight"], false);
}

#[test]
fn route_errors_say_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let mut g = example_graph();
    // Node 5 cut off from the rest.
    g.path
        .edges
        .retain(|e| e.a != NavNodeId(5) && e.b != NavNodeId(5));
    let path = dir.path().join("split.opg");
    g.save(&path).unwrap();
    let e = run_err(
        opg()
            .arg("route")
            .arg(&path)
            .args(["--from", "0", "--to", "5"]),
    );
    assert!(e.contains("split.opg"), "{e}");
    assert!(e.contains("different connected components"), "{e}");
    let v = json(&run_ok(opg().arg("inspect").arg(&path).arg("--json")));
    assert_eq!(v["components"], 2);
    let e = run_err(
        opg()
            .arg("route")
            .arg(&path)
            .args(["--from", "0", "--to", "70"]),
    );
    assert!(e.contains("nav node 70 does not exist"), "{e}");
    let e = run_err(
        opg()
            .arg("route")
            .arg(&path)
            .args(["--from", "0", "--to-object", "99"]),
    );
    assert!(e.contains("object 99 does not exist"), "{e}");
    // Arguments: exactly one start, one goal, X,Y well formed (clap's usage error, exit 2).
    for args in [
        vec!["--to", "1"],
        vec!["--from", "0"],
        vec!["--from", "0", "--at", "1,2", "--to", "1"],
        vec!["--at", "1;2", "--to", "1"],
    ] {
        let out = opg().arg("route").arg(&path).args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
    }
}

#[test]
fn render_draws_png_and_svg_with_a_route() {
    let dir = tempfile::tempdir().unwrap();
    let g = example_file(dir.path());
    let png = dir.path().join("map.png");
    let v = json(&run_ok(
        opg()
            .arg("render")
            .arg(&g)
            .arg("-o")
            .arg(&png)
            .args(["--route", "0:5", "--json"]),
    ));
    assert_eq!(v["route"]["nodes"][0], 0);
    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.starts_with(b"\x89PNG"));
    let svg = dir.path().join("map.svg");
    run_ok(
        opg()
            .arg("render")
            .arg(&g)
            .arg("-o")
            .arg(&svg)
            .args(["--route", "0:4"]),
    );
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(
        text.contains("kitchen") && text.contains("route"),
        "labels and legend"
    );
    // Kept for a look: target/tmp/graph-example.png.
    let keep = Path::new(env!("CARGO_TARGET_TMPDIR")).join("graph-example.png");
    let _ = std::fs::copy(&png, keep);

    // A bad extension is refused before anything is drawn; a failing route leaves the old
    // picture.
    let e = run_err(
        opg()
            .arg("render")
            .arg(&g)
            .arg("-o")
            .arg(dir.path().join("map.jpg")),
    );
    assert!(e.contains("use .svg or .png"), "{e}");
    let e = run_err(
        opg()
            .arg("render")
            .arg(&g)
            .arg("-o")
            .arg(&png)
            .args(["--route", "0:77"]),
    );
    assert!(e.contains("nav node 77 does not exist"), "{e}");
    assert_eq!(std::fs::read(&png).unwrap(), bytes);
}

#[test]
fn export_json_is_lossless_and_graphml_dot_hold_the_graph() {
    let dir = tempfile::tempdir().unwrap();
    let g = example_file(dir.path());
    let out = dir.path().join("g.json");
    let v = json(&run_ok(
        opg()
            .arg("export")
            .arg(&g)
            .args(["--format", "json", "-o"])
            .arg(&out)
            .arg("--json"),
    ));
    assert_eq!(v["format"], "json");
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(
        node_link::from_node_link_str(&text).unwrap(),
        example_graph()
    );
    // stdout without -o: the same document.
    let stdout = run_ok(opg().arg("export").arg(&g)).stdout;
    assert_eq!(stdout, text.as_bytes());
    let graphml =
        String::from_utf8(run_ok(opg().arg("export").arg(&g).args(["--format", "graphml"])).stdout)
            .unwrap();
    assert_eq!(graphml.matches("<node id=").count(), 2 + 8 + 7);
    let dot =
        String::from_utf8(run_ok(opg().arg("export").arg(&g).args(["--format", "dot"])).stdout)
            .unwrap();
    assert!(dot.contains("\"nav:0\" -- \"nav:1\""), "{dot}");
    // A missing folder: an error naming it, nothing written.
    let e = run_err(
        opg()
            .arg("export")
            .arg(&g)
            .arg("-o")
            .arg(dir.path().join("no/such/g.json")),
    );
    assert!(e.contains("no/such/g.json"), "{e}");
}

#[test]
fn bad_graph_files_give_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let good = example_graph().to_bytes().unwrap();
    let write = |name: &str, bytes: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    let truncated = write("truncated.opg", &good[..good.len() / 2]);
    let mut flipped = good.clone();
    flipped[good.len() / 3] ^= 0x10;
    let corrupt = write("corrupt.opg", &flipped);
    let payload = example_graph().to_payload().unwrap();
    let future = write(
        "future.opg",
        &container::encode_container(Kind::Graph, FORMAT_VERSION + 1, &payload),
    );
    let huge = dir.path().join("huge.opg");
    std::fs::File::create(&huge)
        .unwrap()
        .set_len(5 << 30)
        .unwrap();
    let cases: [(&Path, &str); 5] = [
        (&truncated, "truncated opg graph file (.opg): expected"),
        (&corrupt, "checksum mismatch"),
        (
            &future,
            &format!("written by a newer opg: version {}", FORMAT_VERSION + 1),
        ),
        (&huge, "over the 4294967296-byte limit"),
        (
            &repo("crates/opg-sim/data/apartment.scene.json"),
            "not an opg graph file (.opg)",
        ),
    ];
    for (path, expected) in cases {
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        for cmd in [
            vec!["inspect"],
            vec!["route", "--from", "0", "--to", "1"],
            vec!["export"],
        ] {
            let e = run_err(opg().arg(cmd[0]).arg(path).args(&cmd[1..]));
            assert!(e.contains(&name), "{cmd:?} {name}: {e}");
            assert!(e.contains(expected), "{cmd:?} {name}: {e}");
            // Said once, not repeated by an error chain.
            assert_eq!(e.matches(expected).count(), 1, "{e}");
        }
        let out = dir.path().join(format!("{name}.png"));
        run_err(opg().arg("render").arg(path).arg("-o").arg(&out));
        assert!(!out.exists(), "a picture of a bad file was written");
    }
    // The good bytes still load.
    assert!(ObjectPathGraph::from_bytes(&good).is_ok());
}

/// `opg build` on the committed fixture recording: one connected graph with rooms, doorways and
/// goals; byte-identical at 1 and 2 threads; the same graph from the fused file as from the
/// recording; it routes and inspects; a bad input names the file and leaves no output.
#[test]
fn build_from_recording_and_fused_is_deterministic_and_routable() {
    let dir = tempfile::tempdir().unwrap();
    let rec = repo("fixtures/apartment.mcap");
    let mut bytes = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.path().join(format!("t{threads}.opg"));
        let v = json(&run_ok(
            opg()
                .env("RAYON_NUM_THREADS", threads)
                .arg("build")
                .arg(&rec)
                .arg("-o")
                .arg(&out)
                .arg("--json"),
        ));
        assert_eq!(v["input_kind"], "recording");
        assert_eq!(v["components"], 1, "{v}");
        assert!(v["rooms"].as_u64().unwrap() >= 5, "{v}");
        assert!(v["doorways"].as_u64().unwrap() >= 4, "{v}");
        bytes.push(std::fs::read(&out).unwrap());
    }
    assert_eq!(bytes[0], bytes[1], "graph differs between 1 and 2 threads");
    let fused = dir.path().join("a.fused");
    run_ok(opg().arg("map").arg(&rec).arg("-o").arg(&fused));
    let from_fused = dir.path().join("f.opg");
    let v = json(&run_ok(
        opg()
            .arg("build")
            .arg(&fused)
            .arg("-o")
            .arg(&from_fused)
            .arg("--json"),
    ));
    assert_eq!(v["input_kind"], "fused");
    assert_eq!(std::fs::read(&from_fused).unwrap(), bytes[0]);
    let g = ObjectPathGraph::load(&from_fused).unwrap();
    let goal = g
        .path
        .object_goals
        .iter()
        .position(|x| x.is_some())
        .unwrap();
    let v = json(&run_ok(opg().arg("route").arg(&from_fused).args([
        "--from",
        "0",
        "--to-object",
        &goal.to_string(),
        "--json",
    ])));
    assert!(!v["route"]["nodes"].as_array().unwrap().is_empty(), "{v}");
    assert!(v["route"]["length_m"].as_f64().unwrap() >= 0.0, "{v}");
    // Not a recording nor a fused file: a clear error, no output written.
    let bad = dir.path().join("bad.mcap");
    std::fs::write(&bad, b"not a recording at all").unwrap();
    let out = dir.path().join("bad.opg");
    let e = run_err(opg().arg("build").arg(&bad).arg("-o").arg(&out));
    assert!(e.contains("bad.mcap"), "{e}");
    assert!(!out.exists());
    // A build configuration with an unknown field is refused, naming it.
    let cfg = dir.path().join("cfg.json");
    std::fs::write(&cfg, br#"{"path_graph": {"robot_radius": 0.3}}"#).unwrap();
    let e = run_err(
        opg()
            .arg("build")
            .arg(&fused)
            .arg("-o")
            .arg(&out)
            .arg("--config")
            .arg(&cfg),
    );
    assert!(e.contains("robot_radius"), "{e}");
}

/// `opg map --config` and `opg build --mapper-config` read a mapper configuration through one
/// reader: the same bad file gets the same error (file and field named), for a parse error, an
/// unknown field, trailing bytes and an out-of-range value alike, and neither writes anything.
#[test]
fn map_and_build_refuse_a_bad_mapper_config_alike() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("mapper.json");
    let rec = repo("fixtures/apartment.mcap");
    for (text, expect) in [
        (r#"{"voxel_size_m": "small"}"#, "voxel_size_m: invalid type"),
        (r#"{"voxel_size": 0.02}"#, "unknown field `voxel_size`"),
        (r#"{"voxel_size_m": 0.02} {}"#, "trailing characters"),
        (r#"{"voxel_size_m": -1.0}"#, "voxel_size_m"),
    ] {
        std::fs::write(&cfg, text).unwrap();
        let fused = dir.path().join("out.fused");
        let graph = dir.path().join("out.opg");
        let from_map = run_err(
            opg()
                .arg("map")
                .arg(&rec)
                .arg("-o")
                .arg(&fused)
                .arg("--config")
                .arg(&cfg),
        );
        let from_build = run_err(
            opg()
                .arg("build")
                .arg(&rec)
                .arg("-o")
                .arg(&graph)
                .arg("--mapper-config")
                .arg(&cfg),
        );
        assert_eq!(from_map, from_build, "{text}");
        assert!(
            from_map.contains("mapper.json") || from_map.contains("apartment.mcap"),
            "{from_map}"
        );
        assert!(from_map.contains(expect), "{text}: {from_map}");
        assert!(!fused.exists() && !graph.exists(), "{text}");
    }
}
