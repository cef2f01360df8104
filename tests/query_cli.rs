//! End-to-end tests of `opg query` and `opg route --to "text"` on the hand-built example graph
//! (`fixtures/example.opg`: a kitchen with a table, mug and fridge; a living room with a sofa,
//! a book on it, a lamp next to it, and a shelf with a book inside) and on the graph built from
//! the fixture recording (`fixtures/apartment.mcap`): real queries find the right category and
//! instance, a query for something absent says so, bad input fails cleanly.

mod common;

use common::{json, opg, repo, run_err, run_ok};
use opg::core::ObjectId;
use opg::core::graph::ObjectPathGraph;
use serde_json::Value;
use std::path::{Path, PathBuf};

fn query(graph: &Path, text: &str) -> Value {
    json(&run_ok(
        opg().arg("query").arg(graph).arg(text).arg("--json"),
    ))
}

fn example() -> PathBuf {
    repo("fixtures/example.opg")
}

#[test]
fn example_queries_find_the_instance_and_explain() {
    let g = example();
    let graph = ObjectPathGraph::load(&g).unwrap();
    for (text, object) in [
        ("the book on the sofa", 4),
        ("Where is the book inside the shelf?", 7),
        ("take me to the red mug", 1),
        ("the mug on the table in the kitchen", 1),
        ("the couch", 3),
        ("the lamp next to the sofa", 5),
        ("the refrigerator", 2),
        ("the bookk in the shelf", 7),
    ] {
        let v = query(&g, text);
        assert_eq!(v["matches"][0]["object"], object, "{text:?}: {v}");
        assert_eq!(v["matches"][0]["rank"], 1);
        let goal = graph.path.goal_of(ObjectId(object)).map(|n| n.0);
        assert_eq!(
            v["goal_nodes"][0].as_u64().map(|n| n as u32),
            goal,
            "{text:?}"
        );
        assert!(v["query_s"].as_f64().unwrap() >= 0.0);
        assert!(v["no_match"].is_null());
    }
    let v = query(&g, "the book on the sofa");
    assert_eq!(v["text"], "the book on the sofa");
    assert_eq!(v["query"]["target"], "book");
    assert_eq!(v["query"]["relation"]["label"], "on_top_of");
    assert_eq!(v["query"]["relation"]["anchor"], "sofa");
    assert_eq!(v["levels"]["supporter"], "used");
    assert_eq!(v["levels"]["room"], "not_in_query");
    let sup = &v["matches"][0]["explanation"]["supporter"];
    assert_eq!(sup["object"], 3);
    assert_eq!(sup["label"], "sofa");
    assert_eq!(sup["holds"], true);
    // The other book ranks lower: the relation does not hold for it.
    assert_eq!(v["matches"][1]["object"], 7);
    assert_eq!(
        v["matches"][1]["explanation"]["supporter"]["anchor_matches"],
        false
    );
    assert!(v["matches"][0]["score"].as_f64() > v["matches"][1]["score"].as_f64());
    // The example's features are 8-d: labels and captions decide, the feature is left out.
    assert!(v["matches"][0]["explanation"]["target"]["feature"].is_null());
    // Room level in the explanation.
    let v = query(&g, "the mug on the table in the kitchen");
    assert_eq!(v["matches"][0]["explanation"]["room"]["label"], "kitchen");
    assert_eq!(v["matches"][0]["explanation"]["room"]["best"], true);
    // --top.
    let v = json(&run_ok(
        opg()
            .arg("query")
            .arg(&g)
            .args(["the book", "--top", "1", "--json"]),
    ));
    assert_eq!(v["matches"].as_array().unwrap().len(), 1);
    // Text output: one line per match and its explanation.
    let text =
        String::from_utf8(run_ok(opg().arg("query").arg(&g).arg("the book on the sofa")).stdout)
            .unwrap();
    assert!(
        text.contains("target \"book\", on top of \"sofa\""),
        "{text}"
    );
    assert!(text.contains(" 1. object 4 book"), "{text}");
    assert!(text.contains("on top of object 3 (sofa)"), "{text}");
    assert!(text.contains("holds"), "{text}");
}

#[test]
fn no_match_says_so_with_the_nearest_candidates() {
    let g = example();
    let v = query(&g, "the giraffe");
    assert_eq!(v["matches"].as_array().unwrap().len(), 0);
    let msg = v["no_match"]["message"].as_str().unwrap();
    assert!(msg.starts_with("no object matches \"giraffe\""), "{msg}");
    let v = query(&g, "the toaster");
    assert_eq!(v["matches"].as_array().unwrap().len(), 0);
    let nearest = v["no_match"]["nearest"].as_array().unwrap();
    assert!(!nearest.is_empty());
    assert!(
        nearest
            .iter()
            .all(|c| c["similarity"].as_f64().unwrap() < 0.65)
    );
    let text =
        String::from_utf8(run_ok(opg().arg("query").arg(&g).arg("the toaster")).stdout).unwrap();
    assert!(text.contains("no object matches \"toaster\""), "{text}");
    assert!(text.contains("nearest: "), "{text}");
    // Routing to it is an error that says why.
    let e = run_err(
        opg()
            .arg("route")
            .arg(&g)
            .args(["--from", "0", "--to", "the giraffe"]),
    );
    assert!(e.contains("no object matches \"giraffe\""), "{e}");
}

#[test]
fn query_errors_are_clear() {
    let g = example();
    let e = run_err(opg().arg("query").arg(&g).arg(""));
    assert!(e.contains("is empty"), "{e}");
    let e = run_err(opg().arg("query").arg(&g).arg("  find, please  "));
    assert!(e.contains("is empty"), "{e}");
    let e = run_err(opg().arg("query").arg(&g).arg("on the table"));
    assert!(e.contains("names no object"), "{e}");
    let e = run_err(opg().arg("query").arg(&g).arg("the mug on"));
    assert!(e.contains("without an object"), "{e}");
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.opg");
    std::fs::write(&bad, b"not a graph").unwrap();
    let e = run_err(opg().arg("query").arg(&bad).arg("the mug"));
    assert!(e.contains("bad.opg"), "{e}");
    let e = run_err(
        opg()
            .arg("query")
            .arg(dir.path().join("missing.opg"))
            .arg("the mug"),
    );
    assert!(e.contains("missing.opg"), "{e}");
    // --top 0 is refused by the argument parser.
    let out = opg()
        .arg("query")
        .arg(&g)
        .args(["the mug", "--top", "0"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn route_to_a_text_query_goes_to_the_best_match() {
    let g = example();
    let graph = ObjectPathGraph::load(&g).unwrap();
    let v = json(&run_ok(opg().arg("route").arg(&g).args([
        "--from",
        "0",
        "--to",
        "the book inside the shelf",
        "--json",
    ])));
    assert_eq!(v["object"], 7, "{v}");
    assert_eq!(v["to"], graph.path.goal_of(ObjectId(7)).unwrap().0);
    assert_eq!(v["query"]["label"], "book");
    let nodes = v["route"]["nodes"].as_array().unwrap();
    assert_eq!(nodes.first().unwrap(), 0);
    assert_eq!(nodes.last().unwrap(), &v["to"]);
    // Node ids still work, and say nothing about a query.
    let v = json(&run_ok(
        opg()
            .arg("route")
            .arg(&g)
            .args(["--from", "0", "--to", "4", "--json"]),
    ));
    assert_eq!(v["to"], 4);
    assert!(v["query"].is_null());
    let text = String::from_utf8(
        run_ok(
            opg()
                .arg("route")
                .arg(&g)
                .args(["--at", "1,1", "--to", "the mug on the table"]),
        )
        .stdout,
    )
    .unwrap();
    assert!(text.contains("query: object 1 (mug)"), "{text}");
    assert!(text.contains("goal: object 1 (mug)"), "{text}");
}

/// On the graph mapped from the fixture recording (real MiniLM-space features, fused labels and
/// captions, labelled rooms, geometric relations).
#[test]
fn apartment_queries_find_the_right_category() {
    let dir = tempfile::tempdir().unwrap();
    let g = dir.path().join("apartment.opg");
    run_ok(
        opg()
            .arg("build")
            .arg(repo("fixtures/apartment.mcap"))
            .arg("-o")
            .arg(&g),
    );
    let graph = ObjectPathGraph::load(&g).unwrap();
    let label = |v: &Value, k: usize| -> String {
        let id = v["matches"][k]["object"].as_u64().unwrap() as usize;
        graph.scene.objects[id].label.clone()
    };
    for (text, want) in [
        ("the mug on the coffee table", "mug"),
        ("the bread inside the fridge", "bread"),
        ("the vase on the tv stand", "vase"),
        ("the pillow in the bedroom", "pillow"),
        ("find the laptop next to the bed", "laptop"),
        ("the couch", "sofa"),
        ("the refrigerator in the kitchen", "fridge"),
        ("the knife on the dining table", "knife"),
    ] {
        let v = query(&g, text);
        assert_eq!(label(&v, 0), want, "{text:?}: {v}");
    }
    // Relations and rooms pick the instance the query names.
    let v = query(&g, "the vase on the tv stand");
    let sup = &v["matches"][0]["explanation"]["supporter"];
    assert_eq!(sup["label"], "tv stand", "{v}");
    assert_eq!(sup["holds"], true);
    let v = query(&g, "the pillow in the bedroom");
    assert_eq!(
        v["matches"][0]["explanation"]["room"]["label"], "bedroom",
        "{v}"
    );
    let v = query(&g, "the vase in the dining room");
    assert_eq!(
        v["matches"][0]["explanation"]["room"]["label"],
        "dining room"
    );
    // Absent things.
    // (Neither is in the apartment at all, so a better mapper cannot make them appear.)
    for text in ["the giraffe", "the piano", "the tv"] {
        let v = query(&g, text);
        assert!(v["matches"].as_array().unwrap().is_empty(), "{text}: {v}");
        assert!(
            v["no_match"]["message"]
                .as_str()
                .unwrap()
                .starts_with("no object matches"),
            "{v}"
        );
    }
}
