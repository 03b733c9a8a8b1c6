//! Real processes on iceoryx2: 1 MiB occupancy grids read in place (the subscriber's checksum runs
//! over the shared-memory slice) with no byte serialised and none copied on either side, and the
//! same grids on the copying path with every byte counted; bursts of 100 maps and 100 goals
//! within a few milliseconds into subscribers whose buffers hold 2 and 8: each loss reported with
//! its count, the newest always read.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

use serde_json::Value;

const CELLS: u64 = 1_048_576;
/// `GridHeader`'s size in bytes, copied with the cells.
const GRID_HEADER: u64 = std::mem::size_of::<merlin_interfaces::GridHeader>() as u64;

/// `echo-grid` (with `echo_args`) against `pub-grid` (with `pub_args`): what each printed.
fn grids(test: &str, echo_args: &[&str], pub_args: &[&str]) -> (Vec<Value>, Vec<Value>) {
    let topic = common::bin("merlin-bus", "merlin-topic");
    // a prefix of this test's own, so parallel tests never share a service
    let prefix = format!("test-local-bus-{test}-{}", std::process::id());
    let mut echo = Command::new(&topic)
        .args(["--prefix", &prefix, "--robot-id", "r1", "echo-grid", "--timeout", "30"])
        .args(echo_args)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(echo.stdout.take().unwrap()).lines();
    let ready: Value = serde_json::from_str(&lines.next().unwrap().unwrap()).unwrap();
    assert_eq!(ready["ready"], true);
    let publisher = Command::new(&topic)
        .args(["--prefix", &prefix, "--robot-id", "r1", "pub-grid"])
        .args(pub_args)
        .stderr(Stdio::null())
        .output()
        .unwrap();
    assert!(publisher.status.success());
    let sent = String::from_utf8_lossy(&publisher.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let got = lines.map(|l| serde_json::from_str(&l.unwrap()).unwrap()).collect();
    assert!(echo.wait().unwrap().success(), "the echo side received what it waited for");
    (sent, got)
}

#[test]
fn one_mib_grids_cross_processes_read_in_place_and_the_copying_path_is_counted() {
    // in place: a loan written in place, a view read in place
    let cells = CELLS.to_string();
    let (sent, got) = grids("in-place", &["--count", "3"], &["--cells", &cells, "--count", "3"]);
    assert_eq!((sent.len(), got.len()), (3, 3));
    for (s, g) in sent.iter().zip(&got) {
        assert_eq!(g["cells"], CELLS, "a full 1 MiB grid");
        assert_eq!(s["seq"], g["seq"]);
        assert_eq!(s["checksum"], g["checksum"], "the subscriber read the publisher's bytes");
        assert_eq!(g["valid"], true, "header and slice agree");
        assert_eq!(g["serialized_bytes"], 0, "nothing serialised on the local path");
        assert_eq!((&s["copied_bytes"], &g["copied_bytes"]), (&Value::from(0), &Value::from(0)), "nothing copied in place");
    }
    // the copying path: the publisher's grid copied into shared memory, the subscriber's out of it
    let (sent, got) = grids("copy", &["--count", "3", "--copy"], &["--cells", &cells, "--count", "3", "--copy"]);
    for (i, (s, g)) in sent.iter().zip(&got).enumerate() {
        let bytes = (i as u64 + 1) * (CELLS + GRID_HEADER);
        assert_eq!(s["checksum"], g["checksum"]);
        assert_eq!((s["copied_bytes"].as_u64(), g["copied_bytes"].as_u64()), (Some(bytes), Some(bytes)), "grid {i}: every byte counted");
    }
}

#[test]
fn bursts_of_100_maps_and_100_goals_lose_none_without_a_report_and_the_newest_is_read() {
    // the map topic buffers 2: a subscriber that reads every 50 ms meets 100 grids of 1,000
    // cells published back to back after the first (in about a millisecond)
    let (_, got) = grids(
        "burst",
        &["--count", "100", "--last-seq", "100", "--poll-ms", "50"],
        &["--cells", "1000", "--count", "100", "--burst-after-ms", "300"],
    );
    let read: Vec<&Value> = got.iter().filter(|v| v.get("seq").is_some()).collect();
    let lost = got.iter().filter_map(|v| v["lost"].as_u64()).max().unwrap_or(0);
    let said = got.iter().find(|v| v.get("said").is_some()).map_or(String::new(), |v| v["said"].to_string());
    println!("burst of 100 maps: {} read, {lost} lost and reported: {said}", read.len());
    assert_eq!(read.last().unwrap()["seq"], 100, "the newest is read");
    assert_eq!(read.len() as u64 + lost, 100, "each map read or reported lost");
    assert!(lost > 0 && said.contains("topic map: lost:"), "the burst overflowed the buffer of 2 (a test of the report, not of luck)");
    // goals (buffer 8): the same through the generic echo, losses on its stderr
    let topic = common::bin("merlin-bus", "merlin-topic");
    let prefix = format!("test-local-bus-goals-{}", std::process::id());
    let echo = Command::new(&topic)
        .args(["--prefix", &prefix, "echo", "goal", "--timeout", "3", "--poll-ms", "50"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(300));
    let goal = r#"{"header":{"stamp_ns":0,"seq":0,"frame":"map"},"pose":{"x":1.0,"y":2.0,"theta":0.0},"pos_tol":0.5,"yaw_tol":0.5,"heading_free":false}"#;
    let sent = Command::new(&topic)
        .args(["--prefix", &prefix, "pub", "goal", goal, "--count", "100", "--burst-after-ms", "300"])
        .output()
        .unwrap();
    assert!(sent.status.success(), "{}", String::from_utf8_lossy(&sent.stderr));
    let out = echo.wait_with_output().unwrap();
    let goals: Vec<Value> = String::from_utf8_lossy(&out.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let losses: Vec<Value> = String::from_utf8_lossy(&out.stderr).lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
    let lost = losses.iter().filter_map(|v| v["lost"].as_u64()).max().unwrap_or(0);
    println!("burst of 100 goals: {} read, {lost} lost and reported", goals.len());
    assert_eq!(goals.last().unwrap()["header"]["seq"], 100, "the newest goal is read");
    assert_eq!(goals.len() as u64 + lost, 100, "each goal read or reported lost");
    assert!(lost > 0, "the burst overflowed the buffer of 8");
}
