//! rosbag2 MCAP as the input of `opg map` and `opg build` (docs/ros.md, "Bags"): the fixture
//! recording exported as a plain rosbag2 (`opg ros bag-export`: `/odom` nav_msgs/Odometry,
//! `/tf_static`, `/segments`, `/structure`, `/detections`) maps to the recording's map.

mod common;

use common::{opg, repo, run_ok};
use opg::core::fused::FusedFile;

fn json(out: &std::process::Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout).unwrap()
}

fn export(dir: &std::path::Path) -> std::path::PathBuf {
    let bag = dir.join("apartment.bag.mcap");
    run_ok(
        opg()
            .args(["ros", "bag-export"])
            .arg(repo("fixtures/apartment.mcap"))
            .arg("-o")
            .arg(&bag),
    );
    bag
}

#[test]
fn a_bag_of_the_recording_maps_to_the_recordings_map() {
    let dir = tempfile::tempdir().unwrap();
    let bag = export(dir.path());
    let info = json(&run_ok(opg().args(["ros", "bag-info", "--json"]).arg(&bag)));
    assert_eq!(info["opg_recording"], false);
    let a = dir.path().join("a.fused");
    let b = dir.path().join("b.fused");
    run_ok(
        opg()
            .arg("map")
            .arg(repo("fixtures/apartment.mcap"))
            .arg("-o")
            .arg(&a),
    );
    let out = json(&run_ok(
        opg().arg("map").arg(&bag).args(["--json", "-o"]).arg(&b),
    ));
    assert_eq!(out["input_kind"], "rosbag2");
    assert_eq!(out["bag"]["base_from_camera_source"], "/tf_static");
    assert_eq!(out["bag"]["frames_interpolated"], 0);
    let (a, b) = (
        FusedFile::load(&a).unwrap().result,
        FusedFile::load(&b).unwrap().result,
    );
    // The camera pose is recomposed as odometry · (base_from_camera from /tf_static), which
    // rounds differently from the simulator's own product in the last bits (≤ 1e-15 m); the
    // mapper's f32 points and voxel keys absorb that: on this fixture the maps are equal bit
    // for bit (docs/ros.md), checked here with tolerances that allow for other rounding.
    assert_eq!(a.stats, b.stats);
    assert_eq!(a.frames, b.frames);
    assert_eq!(a.objects.len(), b.objects.len());
    assert_eq!(a.structure_points.len(), b.structure_points.len());
    for (x, y) in a.objects.iter().zip(&b.objects) {
        assert_eq!((&x.label, x.detection_count), (&y.label, y.detection_count));
        assert_eq!(x.points.len(), y.points.len());
        for k in 0..3 {
            assert!(
                (x.centroid[k] - y.centroid[k]).abs() < 1e-5,
                "{x:?} vs {y:?}"
            );
        }
        let cos: f32 = x.feature.iter().zip(&y.feature).map(|(p, q)| p * q).sum();
        assert!(cos > 0.99999, "{cos}");
    }
    for (p, q) in a.structure_points.iter().zip(&b.structure_points) {
        assert!((0..3).all(|k| (p[k] - q[k]).abs() < 1e-5));
    }
    // And a graph from it.
    let g = dir.path().join("b.opg");
    let built = json(&run_ok(
        opg().arg("build").arg(&bag).args(["--json", "-o"]).arg(&g),
    ));
    assert_eq!(built["input_kind"], "rosbag2");
    assert!(built["objects"].as_u64().unwrap() > 5, "{built}");
}

#[test]
fn a_bag_that_does_not_fit_gives_a_clear_error_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let bag = export(dir.path());
    let out_file = dir.path().join("x.fused");
    let fail = |args: &[&str]| {
        let out = opg()
            .arg("map")
            .arg(&bag)
            .arg("-o")
            .arg(&out_file)
            .args(args)
            .output()
            .unwrap();
        assert!(!out.status.success());
        assert!(!out_file.exists(), "nothing may be written on failure");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let e = fail(&["--odom-topic", "/wheel_odom"]);
    assert!(
        e.contains("apartment.bag.mcap") && e.contains("no topic `/wheel_odom` (--odom-topic)"),
        "{e}"
    );
    assert!(
        e.contains("/odom (nav_msgs/msg/Odometry)"),
        "lists the topics: {e}"
    );
    let e = fail(&["--odom-topic", "/segments"]);
    assert!(
        e.contains("/segments") && e.contains("expected schema `nav_msgs/msg/Odometry`"),
        "{e}"
    );
    let e = fail(&["--base-from-camera", "0,0,0,0,0,0,2"]);
    assert!(
        e.contains("base_from_camera") && e.contains("norm 2"),
        "{e}"
    );
    let e = fail(&["--base-from-camera", "1,2,3"]);
    assert!(e.contains("X,Y,Z,QX,QY,QZ,QW"), "{e}");
    // A cut bag: the MCAP layer's error, naming the file.
    let bytes = std::fs::read(&bag).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let out = opg()
        .arg("map")
        .arg(&cut)
        .arg("-o")
        .arg(&out_file)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("cut.mcap"), "{e}");
}
