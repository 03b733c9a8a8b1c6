//! The three-stage tracker in the real process graph: `merlin run` on the office scene with the
//! simulated rover shoved off its path (`--push`, the sim bridge's forced deviation). A moderate
//! push is corrected by a stage-2 manoeuvre; with manoeuvres limited so none can bring the robot
//! back, the tracker stops, its replan request reaches the planner, a new trajectory comes back,
//! and the robot resumes and reaches the goal. The recorded `tracking` topic shows the stages.
//!
//! A push is a forced deviation no sensor of the rover's own reports at once: to the
//! localisation it is a kidnap, which it recovers from by its scans (`merlin bench-loc --push`
//! measures that). These tests are the tracker's, so they run on the simulator's pose
//! (`--localisation sim`), as a robot with an external positioning system would.

mod common;

use merlin_bus::any::AnyMessage;
use merlin_interfaces::{TrackingPhase, topics};
use merlin_recorder::file::Recording;
use serde_json::Value;

/// Runs `merlin run ARGS --json --record` on the office; returns the outcome, stderr and the
/// stages the recorded `tracking` topic went through.
fn run(test: &str, args: &[&str]) -> (i32, Value, String, Vec<u8>) {
    let logs = tempfile::tempdir().unwrap();
    let prefix = format!("test-track-{test}-{}", std::process::id());
    let mcap = logs.path().join("run.mcap");
    let mut all = vec!["run", "--json", "--prefix", &prefix, "--log-dir", logs.path().to_str().unwrap()];
    all.extend(["--record", mcap.to_str().unwrap(), "--plan-time-limit", "8", "--localisation", "sim"]);
    all.extend_from_slice(args);
    let out = common::merlin(&all);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let text = String::from_utf8_lossy(&out.stdout);
    let v: Value = serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("no JSON outcome ({e}): {text}\n{stderr}"));
    let r = Recording::open(&mcap).unwrap_or_else(|e| panic!("{}: {e}", mcap.display()));
    let mut stages = Vec::new();
    for m in r.of(&topics::TRACKING) {
        if let AnyMessage::TrackingState(t) = m {
            assert_eq!(
                t.stage,
                match t.phase {
                    TrackingPhase::Following => 1,
                    TrackingPhase::Correcting => 2,
                    TrackingPhase::Replanning => 3,
                    _ => 0,
                }
            );
            if stages.last() != Some(&t.stage) {
                stages.push(t.stage);
            }
        }
    }
    println!("{test}: {v}\nstages {stages:?}");
    (out.status.code().unwrap_or(-1), v, stderr, stages)
}

#[test]
fn a_push_is_corrected_by_a_manoeuvre_and_the_goal_reached() {
    let (code, v, stderr, stages) = run("manoeuvre", &["--push", "1.5,0,0.45,0.5"]);
    assert_eq!(code, 0, "{}\n{stderr}", v["reason"]);
    assert_eq!(v["reached"], true);
    assert_eq!(v["collisions"], 0);
    assert!(stderr.contains("sim: pushed"), "the push happened: {stderr}");
    assert!(v["corrections"].as_u64().unwrap() >= 1, "stage 2 ran: {stderr}");
    assert!(stderr.contains("stage 2: deviated"), "{stderr}");
    assert!(stages.windows(2).any(|w| w == [2, 1]), "the tracking topic went from stage 2 back to 1: {stages:?}");
}

#[test]
fn with_no_manoeuvre_feasible_the_planner_replans_and_the_robot_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let shipped = std::fs::read_to_string(common::root().join("config/nodes/tracking.toml")).unwrap();
    let cfg = dir.path().join("tracking.toml");
    let limited = shipped.replace("max_length = 8.0", "max_length = 0.5");
    assert_ne!(limited, shipped, "the shipped config has the field");
    std::fs::write(&cfg, limited).unwrap();
    // on the rover's code path: the emulated rover (its motor controller behind the serial line) is pushed
    let args = ["--rover", "emulated", "--push", "1.5,0,0.45,0.5", "--tracking-config", cfg.to_str().unwrap()];
    let (code, v, stderr, stages) = run("replan", &args);
    assert_eq!(code, 0, "{}\n{stderr}", v["reason"]);
    assert_eq!(v["reached"], true);
    assert_eq!(v["collisions"], 0);
    assert_eq!(v["corrections"], 0, "no manoeuvre within 0.5 m: {stderr}");
    assert!(v["tracker_replans"].as_u64().unwrap() >= 1, "stage 3: {stderr}");
    assert!(stderr.contains("rover: sim: pushed"), "the emulated rover was pushed: {stderr}");
    assert!(stderr.contains("no collision-free manoeuvre"), "{stderr}");
    assert!(stderr.contains("tracker asks for a replan"), "the request reached the planner: {stderr}");
    assert!(v["plans"].as_u64().unwrap() >= 2, "a new trajectory came back: {v}");
    assert!(stages.windows(2).any(|w| w == [3, 1]), "stopped in stage 3, then followed again: {stages:?}");
}
