//! The node and the simulated robot over DDS (issue 17, items 3 and 7: faults on the detections,
//! a restarted robot participant, a restarted node), and the node's latency bench (item 6), each
//! test in its own
//! loopback-only network namespace (`unshare -rn`; shared/docs/ros.md's network rule): no DDS
//! traffic leaves the machine.

mod common;

use std::process::Command;

/// Runs `script` (sh) in a fresh user + network namespace with only loopback, up.
fn in_namespace(script: &str) -> std::process::Output {
    let probe = Command::new("unshare").args(["-rn", "true"]).status();
    assert!(
        probe.is_ok_and(|s| s.success()),
        "`unshare -rn` is not available: the DDS tests need a loopback-only network namespace \
         (util-linux unshare and unprivileged user namespaces)"
    );
    Command::new("unshare")
        .args(["-rn", "sh", "-c", &format!("ip link set lo up && {script}")])
        .output()
        .unwrap()
}

fn apartment_graph(dir: &std::path::Path) -> std::path::PathBuf {
    let g = dir.join("apartment.opg");
    common::run_ok(
        common::opg()
            .arg("build")
            .arg(common::repo("fixtures/apartment.mcap"))
            .arg("-o")
            .arg(&g),
    );
    g
}

/// The node (sim time) and the simulated robot with `sim_args`, in one namespace; returns the
/// robot's report and the node's summary.
fn closed_loop(
    domain: u16,
    sim_args: &str,
    node_args: &str,
) -> (serde_json::Value, serde_json::Value) {
    let dir = tempfile::tempdir().unwrap();
    let g = apartment_graph(dir.path());
    let bin = env!("CARGO_BIN_EXE_opg");
    let scene = common::repo("crates/opg-sim/data/apartment.scene.json");
    let node_out = dir.path().join("node.json");
    let sim_out = dir.path().join("sim.json");
    let script = format!(
        "{bin} ros run {g} --sim-time --exit-when-done --domain-id {domain} {node_args} --json > {node_out} & \
         {bin} ros sim {scene} {g} --recording {rec} --domain-id {domain} --json {sim_args} > {sim_out}; rc=$?; wait; exit $rc",
        g = g.display(),
        scene = scene.display(),
        rec = common::repo("fixtures/apartment.mcap").display(),
        node_out = node_out.display(),
        sim_out = sim_out.display(),
    );
    let out = in_namespace(&script);
    assert!(
        out.status.success(),
        "closed loop failed: {}\n{}",
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
    );
    let read = |p: &std::path::Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    (read(&sim_out), read(&node_out))
}

const GOAL: &str =
    "--start-node 0 --goal 'the mug on the coffee table in the living room' --target 7";

#[test]
fn a_phrase_drives_the_simulated_robot_to_the_object_over_dds() {
    let (sim, node) = closed_loop(11, GOAL, "--duration 100");
    assert_eq!(sim["state"], "arrived", "{sim}");
    assert_eq!(sim["success"], true, "{sim}");
    assert!(sim["target_distance_m"].as_f64().unwrap() <= 1.0);
    assert!(sim["driven_length_m"].as_f64().unwrap() > 2.0, "{sim}");
    assert_eq!(sim["missed_replies"], 0, "{sim}");
    assert_eq!(node["dropped"], 0, "{node}");
    assert_eq!(node["state"], "arrived", "{node}");
}

#[test]
fn delayed_detections_are_never_driven_on() {
    // Every detection arrives 0.3 s late (> stale_timeout_s = 0.2): the node must hold still.
    let (sim, node) = closed_loop(
        12,
        &format!("{GOAL} --delay 0.3 --max-time 6"),
        "--duration 15",
    );
    assert_eq!(sim["max_speed_m_s"].as_f64().unwrap(), 0.0, "{sim}");
    assert!(sim["driven_length_m"].as_f64().unwrap() < 1e-9, "{sim}");
    assert!(
        sim["commands"].as_u64().unwrap() > 10,
        "the node did not answer: {sim}"
    );
    assert_ne!(node["state"], "arrived");
    assert!(sim["reason"].as_str().unwrap().contains("stale"), "{sim}");
}

#[test]
fn a_phrase_that_matches_nothing_does_not_move_the_robot() {
    let (sim, _) = closed_loop(
        13,
        "--start-node 0 --goal 'the giraffe in the garage' --max-time 3",
        "--duration 15",
    );
    assert_eq!(sim["state"], "stopped", "{sim}");
    assert!(sim["reason"].as_str().unwrap().contains("giraffe"), "{sim}");
    assert_eq!(sim["driven_length_m"].as_f64().unwrap(), 0.0, "{sim}");
}

#[test]
fn dropped_duplicated_and_reordered_detections_still_arrive() {
    let (sim, node) = closed_loop(
        14,
        &format!("{GOAL} --drop 0.3 --duplicate 0.1 --reorder 0.1 --seed 3"),
        "--duration 100",
    );
    assert!(sim["dropped"].as_u64().unwrap() > 20, "{sim}");
    assert!(
        node["dropped"].as_u64().unwrap() > 0,
        "duplicates/reordered not dropped: {node}"
    );
    assert_eq!(sim["state"], "arrived", "{sim}");
    assert_eq!(sim["success"], true, "{sim}");
}

#[test]
fn a_restarted_robot_participant_is_driven_on_to_the_goal() {
    // At 8 s (simulated) the robot's participant goes away and a new one comes: the node
    // keeps its goal and drives the robot on once fresh detections arrive.
    let (sim, node) = closed_loop(
        15,
        &format!("{GOAL} --restart-participant-at 8"),
        "--duration 100",
    );
    assert_eq!(sim["participant_restarts"], 1, "{sim}");
    assert!(sim["time_s"].as_f64().unwrap() > 8.0, "{sim}");
    assert_eq!(sim["state"], "arrived", "{sim}");
    assert_eq!(sim["success"], true, "{sim}");
    assert_eq!(node["state"], "arrived", "{node}");
}

#[test]
fn a_node_restarted_mid_route_stops_the_robot_and_the_next_one_resumes() {
    // The first node shuts down 8 s (simulated) into the route; a second one starts, is sent
    // the goal again by the robot's operator (`--resend-goal`), re-localises and drives on.
    let dir = tempfile::tempdir().unwrap();
    let g = apartment_graph(dir.path());
    let bin = env!("CARGO_BIN_EXE_opg");
    let scene = common::repo("crates/opg-sim/data/apartment.scene.json");
    let (a, b, sim_out) = (
        dir.path().join("a.json"),
        dir.path().join("b.json"),
        dir.path().join("sim.json"),
    );
    let node = |extra: &str, out: &std::path::Path| {
        format!(
            "{bin} ros run {g} --sim-time --domain-id 16 --duration 100 {extra} --json > {out}",
            g = g.display(),
            out = out.display()
        )
    };
    let script = format!(
        "({first}; {second}) & \
         {bin} ros sim {scene} {g} --recording {rec} --domain-id 16 --json {GOAL} --resend-goal > {sim_out}; \
         rc=$?; wait; exit $rc",
        first = node("--sim-duration 8", &a),
        second = node("--exit-when-done", &b),
        g = g.display(),
        scene = scene.display(),
        rec = common::repo("fixtures/apartment.mcap").display(),
        sim_out = sim_out.display(),
    );
    let out = in_namespace(&script);
    assert!(
        out.status.success(),
        "run failed: {}\n{}",
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
    );
    let read = |p: &std::path::Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let (sim, first, second) = (read(&sim_out), read(&a), read(&b));
    assert_eq!(first["state"], "stopped", "{first}");
    assert_eq!(sim["node_restarts"], 1, "{sim}");
    // Nothing moved the robot between the first node's last word and the second's goal.
    assert!(
        sim["driven_without_node_m"].as_f64().unwrap() < 1e-9,
        "{sim}"
    );
    assert_eq!(second["state"], "arrived", "{second}");
    assert_eq!(sim["state"], "arrived", "{sim}");
    assert_eq!(sim["success"], true, "{sim}");
}

/// Whether `unshare -rn` works here (the DDS tests need it; this one says so and skips).
fn unshare_works() -> bool {
    Command::new("unshare")
        .args(["-rn", "true"])
        .status()
        .is_ok_and(|s| s.success())
}

#[test]
fn the_latency_bench_answers_every_message_over_dds() {
    if !unshare_works() {
        eprintln!(
            "skipped: `unshare -rn` is not available, and the latency bench's DDS participants \
             run only in a loopback-only network namespace"
        );
        return;
    }
    let bin = env!("CARGO_BIN_EXE_opg");
    let out = in_namespace(&format!("{bin} bench --only ros --ros-messages 200 --json"));
    assert!(
        out.status.success(),
        "bench failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let r = &v["ros"];
    assert_eq!(r["messages"], 200, "{r}");
    assert_eq!(r["lost"], 0, "{r}");
    assert_eq!(r["answered"], 200, "{r}");
    assert_eq!(r["warmup"], 20, "{r}");
    let (p50, p99, max) = (
        r["p50_ms"].as_f64().unwrap(),
        r["p99_ms"].as_f64().unwrap(),
        r["max_ms"].as_f64().unwrap(),
    );
    assert!(
        p50.is_finite() && p50 > 0.0 && p50 <= p99 && p99 <= max,
        "{r}"
    );
    assert!(r["node_cpu_us_per_step"].as_f64().unwrap() > 0.0, "{r}");
    assert!(r["core_step_us"].as_f64().unwrap() > 0.0, "{r}");
    assert!(r["goals"].as_u64().unwrap() >= 1, "{r}");
    assert_eq!(r["node_dropped"], 0, "{r}");
    assert!(v["record"].is_null(), "--only ros runs only the ROS case");
}

#[test]
fn the_latency_bench_runs_itself_in_a_loopback_only_namespace() {
    // Started outside a namespace: the bench must not start DDS here but run itself again
    // under `unshare -rn` (or, without it, say why it measured nothing).
    let v = common::json(&common::run_ok(common::opg().args([
        "bench",
        "--only",
        "ros",
        "--ros-messages",
        "50",
        "--json",
    ])));
    if !unshare_works() {
        assert!(v["ros"].is_null(), "{v}");
        assert!(
            v["ros_skipped"].as_str().unwrap().contains("unshare"),
            "{v}"
        );
        return;
    }
    assert_eq!(v["ros"]["messages"], 50, "{v}");
    assert_eq!(v["ros"]["lost"], 0, "{v}");
}
