//! ROS 2 speaks with merlin, tested against real ROS 2: rclpy with Fast DDS (ROS 2 Jazzy from pip,
//! in the venv `.ci/run` makes: `.venv-ros2`, or the interpreter `MERLIN_ROS2_PYTHON` names) on
//! one side, `merlin run --ros2` on the other, DDS discovery on loopback only
//! (`ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`) and a domain of each test's own.
//!
//! The ROS side is `tests/ros2/ros_side.py`; it prints what it saw as JSON lines, and the
//! assertions are here.

mod common;

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use merlin_bus::any::AnyMessage;
use merlin_recorder::file::Recording;
use serde_json::Value;

use common::Guard;

/// The venv's Python with rclpy; a missing one fails the test (CI installs it), naming the fix.
fn python() -> PathBuf {
    let p = std::env::var_os("MERLIN_ROS2_PYTHON").map(PathBuf::from).unwrap_or_else(|| common::root().join(".venv-ros2/bin/python"));
    assert!(
        p.exists(),
        "{}: no Python with ROS 2 Jazzy's rclpy; make it as .ci/run does (python3 -m venv .venv-ros2 and pip install ros-jazzy-rclpy ...)",
        p.display()
    );
    p
}

/// A ROS domain of this test's own: 60 to 99 (below 102, whose DDS ports stay out of Linux's
/// ephemeral range; tests/graph.rs's launch test takes 1 to 59), parallel test processes apart by pid.
fn domain(k: u32) -> String {
    (60 + (std::process::id() % 20) * 2 + k).to_string()
}

/// ROS's environment for both sides: the domain, loopback discovery, logs in `dir`.
fn ros_env(c: &mut Command, domain: &str, dir: &Path) {
    c.env("ROS_DOMAIN_ID", domain).env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST").env("ROS_LOG_DIR", dir).env("ROS_HOME", dir);
}

/// Starts the ROS side; its events come back by name.
fn ros_side(domain: &str, dir: &Path, args: &[&str]) -> (Guard, std::sync::mpsc::Receiver<Value>) {
    let mut c = Command::new(python());
    c.arg(common::root().join("tests/ros2/ros_side.py")).args(args).stdout(Stdio::piped());
    ros_env(&mut c, domain, dir);
    let mut child = c.spawn().unwrap();
    let out = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            match serde_json::from_str::<Value>(&line) {
                Ok(v) => {
                    let _ = tx.send(v);
                }
                Err(_) => eprintln!("ros side: {line}"),
            }
        }
    });
    (Guard(Some(child)), rx)
}

/// The next events until `last` (by name), or a failure naming what did not come.
fn events_until(rx: &std::sync::mpsc::Receiver<Value>, last: &str, timeout: Duration) -> BTreeMap<String, Value> {
    let end = Instant::now() + timeout;
    let mut got = BTreeMap::new();
    while Instant::now() < end {
        if let Ok(v) = rx.recv_timeout(Duration::from_millis(200)) {
            println!("ros side: {v}");
            let name = v["event"].as_str().unwrap_or("?").to_string();
            assert_ne!(name, "timeout", "the ROS side waited in vain: {v}");
            let key = if name == "refused" { format!("refused {}", v["case"].as_str().unwrap()) } else { name.clone() };
            got.insert(key, v);
            if name == last {
                return got;
            }
        }
    }
    panic!("no {last:?} event from the ROS side within {timeout:?}; got {:?}", got.keys().collect::<Vec<_>>());
}

fn spawn_run(domain: &str, dir: &Path, args: &[&str]) -> Guard {
    let mut c = Command::new(common::merlin_bin());
    c.current_dir(common::root()).arg("run").args(args).stdout(Stdio::piped()).stderr(Stdio::piped());
    ros_env(&mut c, domain, dir);
    Guard(Some(c.spawn().unwrap()))
}

/// The pid of the `merlin-ros2` process whose command line names `prefix`.
fn ros2_pid(prefix: &str) -> Option<u32> {
    std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
        let pid: u32 = e.file_name().to_str()?.parse().ok()?;
        let cmd = std::fs::read(e.path().join("cmdline")).ok()?;
        let cmd = String::from_utf8_lossy(&cmd);
        (cmd.contains("merlin-ros2") && cmd.contains(prefix)).then_some(pid)
    })
}

#[test]
fn a_ros2_user_sees_the_map_plan_odometry_and_scan_and_sends_the_goal_rviz_style() {
    let p = format!("test-ros2-drive-{}", std::process::id());
    let dir = tempfile::tempdir().unwrap();
    let d = domain(0);
    let rec = dir.path().join("run.mcap");
    let logs = dir.path().join("logs");
    let mut run = spawn_run(
        &d,
        dir.path(),
        &[
            "--json",
            "--ros2",
            // a person crosses the way: the map changes, and ROS hears it on /map_updates
            "--world",
            "config/scenes/office-crossing.json",
            "--remote-goal",
            "--prefix",
            &p,
            "--time-limit",
            "150",
            "--log-dir",
            logs.to_str().unwrap(),
            "--record",
            rec.to_str().unwrap(),
        ],
    );
    let map_out = dir.path().join("map.bin");
    let (mut ros, rx) =
        ros_side(&d, dir.path(), &["--phase", "drive", "--goal", "11.2,15.2,0.0", "--map-out", map_out.to_str().unwrap(), "--watch", "5"]);
    let first = events_until(&rx, "goal", Duration::from_secs(120));
    let pid = ros2_pid(&p).expect("the merlin-ros2 process");
    let cpu0 = (merlin_launch::procfs::cpu_seconds(pid), Instant::now());
    let watched = events_until(&rx, "watched", Duration::from_secs(30));
    let cpu = match (cpu0.0, merlin_launch::procfs::cpu_seconds(pid)) {
        (Some(a), Some(b)) => (b - a) / cpu0.1.elapsed().as_secs_f64(),
        _ => f64::NAN,
    };
    let _ = ros.0.take().map(|mut c| c.wait());

    // the map: the scene's geometry, and the very cells merlin published at that stamp
    let m = &first["map"];
    assert_eq!(m["frame"], "map");
    let (w, h) = (m["width"].as_u64().unwrap(), m["height"].as_u64().unwrap());
    let ros_cells: Vec<i8> = std::fs::read(&map_out).unwrap().into_iter().map(|b| b as i8).collect();
    assert_eq!(ros_cells.len() as u64, w * h);
    // the odometry in odom, twist in base_link; the scan in base_link; the estimate in map
    assert_eq!((first["odom"]["frame"].as_str(), first["odom"]["child"].as_str()), (Some("odom"), Some("base_link")));
    assert_eq!(first["scan"]["frame"], "base_link");
    assert!(first["scan"]["n"].as_u64().unwrap() > 10 && first["scan"]["range_max"].as_f64().unwrap() > 1.0);
    let a = &first["amcl_pose"];
    assert_eq!(a["frame"], "map");
    assert!((a["x"].as_f64().unwrap() - 1.5).abs() < 0.3 && (a["y"].as_f64().unwrap() - 2.2).abs() < 0.3, "estimate at the start: {a}");
    // the particles, as RViz's PoseArray display takes them: about the start, at most 500
    let p = &first["particle_cloud"];
    assert_eq!(p["frame"], "map");
    let n = p["n"].as_u64().unwrap();
    assert!(n > 0 && n <= 500 && p["unit_quaternions"] == true, "{p}");
    assert!((p["x"].as_f64().unwrap() - 1.5).abs() < 0.3 && (p["y"].as_f64().unwrap() - 2.2).abs() < 0.3, "particles at the start: {p}");
    // what the graph advertises to ROS: the transforms and map updates too
    let topics = &first["topics"]["topics"];
    for (t, ty) in [
        ("/tf", "tf2_msgs/msg/TFMessage"),
        ("/tf_static", "tf2_msgs/msg/TFMessage"),
        ("/map_updates", "map_msgs/msg/OccupancyGridUpdate"),
        ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
        ("/plan", "nav_msgs/msg/Path"),
    ] {
        assert!(topics[t].as_array().is_some_and(|v| v.iter().any(|x| x == ty)), "{t} as {ty}: {topics}");
    }
    // teleop not allowed: refused aloud, and the robot did not move
    let c = &first["cmd_vel_refused"];
    assert!(c["moved"].as_f64().unwrap() < 0.005, "{c}");
    assert!(c["said"].as_str().unwrap().contains("--allow-teleop"), "{c}");
    // malformed goals, each refused naming what is wrong
    for (case, says) in [("nan", "pose.position.x"), ("frame", "header.frame_id"), ("outside", "outside the map"), ("tilted", "about z")] {
        let said = first[&format!("refused {case}")]["said"].as_str().unwrap();
        assert!(said.contains(says), "{case}: {said}");
    }
    // the goal, acknowledged, planned to
    let g = &first["goal"];
    assert_eq!(g["plan_frame"], "map");
    let end = g["plan_end"].as_array().unwrap();
    assert!((end[0].as_f64().unwrap() - 11.2).hypot(end[1].as_f64().unwrap() - 15.2) < 0.5, "the plan ends at the goal: {g}");
    assert!(watched["watched"]["max_speed"].as_f64().unwrap() > 0.2, "it drives: {watched:?}");
    println!(
        "rclpy -> merlin-ros2 -> rclpy: goal acknowledged by merlin-ros2 in {:.1} ms, by the planner in {:.1} ms; merlin-ros2 {:.1} % of a core while driving",
        g["ros2_ack_s"].as_f64().unwrap() * 1e3,
        g["planner_ack_s"].as_f64().unwrap() * 1e3,
        cpu * 100.0
    );

    // merlin run reaches the goal RViz-style and exits 0
    let out = run.0.take().unwrap().wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "merlin run: {stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let outcome: Value = serde_json::from_str(stdout.trim().lines().last().unwrap()).unwrap();
    assert_eq!(outcome["reached"], true, "{outcome}");

    // the cells ROS got are merlin's map of that stamp, cell for cell
    let recording = Recording::open(&rec).unwrap();
    let stamp = m["stamp_ns"].as_u64().unwrap();
    let grids: Vec<_> = recording
        .messages
        .iter()
        .filter(|r| r.topic.name == "map")
        .filter_map(|r| match &r.message {
            AnyMessage::Grid(g) => Some(g),
            _ => None,
        })
        .collect();
    let same = grids.iter().find(|g| g.info.header.stamp_ns == stamp).unwrap_or_else(|| panic!("no recorded map stamped {stamp}"));
    assert_eq!((same.info.width as u64, same.info.height as u64), (w, h));
    assert!((same.info.resolution - m["resolution"].as_f64().unwrap()).abs() < 1e-6);
    assert!((same.info.origin.x - m["origin"][0].as_f64().unwrap()).abs() < 1e-9);
    let differ = same.cells.iter().zip(&ros_cells).filter(|(a, b)| a != b).count();
    assert_eq!(differ, 0, "cells that differ from merlin's (row-major from the bottom row)");

    // the recording converted to ROS 2 MCAP, read back by rosbags: every message deserialises
    let bag = dir.path().join("run-ros2.mcap");
    let conv = common::merlin(&["convert", rec.to_str().unwrap(), "--ros2", "--out", bag.to_str().unwrap(), "--json"]);
    assert!(conv.status.success(), "{}", String::from_utf8_lossy(&conv.stderr));
    let report: Value = serde_json::from_slice(&conv.stdout).unwrap();
    let bag_map = dir.path().join("bag-map.bin");
    let (_guard, rx) =
        ros_side(&d, dir.path(), &["--phase", "bag", "--bag", bag.to_str().unwrap(), "--map-out", bag_map.to_str().unwrap()]);
    let b = &events_until(&rx, "bag", Duration::from_secs(60))["bag"];
    assert_eq!(b["counts"], report["messages"], "rosbags read every message written");
    for t in [
        "/map",
        "/map_updates",
        "/odom",
        "/tf",
        "/tf_static",
        "/scan",
        "/plan",
        "/amcl_pose",
        "/particle_cloud",
        "/diagnostics",
        "/goal_pose",
    ] {
        assert!(b["counts"][t].as_u64().unwrap_or(0) > 0, "{t} in the bag: {b}");
    }
    assert_eq!(b["types"]["/map"], "nav_msgs/msg/OccupancyGrid");
    let first_map = grids[0];
    assert_eq!(b["map"]["width"].as_u64(), Some(first_map.info.width as u64));
    assert_eq!(b["map"]["stamp_ns"].as_u64(), Some(first_map.info.header.stamp_ns));
    let bag_cells: Vec<i8> = std::fs::read(&bag_map).unwrap().into_iter().map(|b| b as i8).collect();
    assert_eq!(bag_cells.len(), first_map.cells.len());
    let differ = bag_cells.iter().zip(&first_map.cells).filter(|(a, b)| a != b).count();
    assert_eq!(differ, 0, "cells of the bag's first map that differ from merlin's");
    // the first update: the rectangle on the map's cells, its cells as recorded
    let update = recording.messages.iter().find_map(|r| match &r.message {
        AnyMessage::Grid(g) if r.topic.name == "map_update" => Some(g),
        _ => None,
    });
    let update = update.expect("the person crossing changed the map");
    let u = &b["map_update"];
    let res = first_map.info.resolution;
    let cell = |a: f64, b: f64| ((a - b) / res).round() as i64;
    assert_eq!(u["x"].as_i64(), Some(cell(update.info.origin.x, first_map.info.origin.x)), "{u}");
    assert_eq!(u["y"].as_i64(), Some(cell(update.info.origin.y, first_map.info.origin.y)), "{u}");
    assert_eq!((u["width"].as_u64(), u["height"].as_u64()), (Some(update.info.width as u64), Some(update.info.height as u64)));
    assert_eq!(u["occupied"].as_u64(), Some(update.cells.iter().filter(|&&c| c >= 65).count() as u64), "{u}");
    // every message's values: the sums over each topic as rosbags read them, against the recording's
    let mut want = BTreeMap::<&str, f64>::new();
    for r in &recording.messages {
        let mut add = |k, v: f64| *want.entry(k).or_default() += v;
        match (&r.message, r.topic.name) {
            (AnyMessage::VehicleState(s), "odom") => {
                add("odom_x", s.pose.x);
                add("odom_y", s.pose.y);
                add("odom_v", s.v);
            }
            (AnyMessage::PoseEstimate(e), "pose") => {
                add("amcl_x", e.pose.x);
                add("amcl_var_x", e.covariance[0]);
            }
            (AnyMessage::Scan(s), _) => add("scan_finite", s.ranges.iter().filter(|r| r.is_finite()).map(|&r| r as f64).sum()),
            (AnyMessage::Trajectory(t), _) => add("plan_poses", t.points.len() as f64),
            (AnyMessage::Grid(g), "map_update") => add("update_cells", g.cells.len() as f64),
            _ => {}
        }
    }
    for (k, v) in &want {
        let got = b["sums"][*k].as_f64().unwrap();
        assert!((got - v).abs() <= 1e-6 * v.abs().max(1.0), "{k}: the bag sums {got}, the recording {v}");
    }
    println!("the bag read back: {:?}; its values summed as the recording's: {want:?}", b["counts"]);
    // the transforms: odom → base_link the first odometry, map → odom the first estimate's
    // correction, stamped 0.1 s after its scan (the transform tolerance)
    let pose = recording.messages.iter().find_map(|r| match &r.message {
        AnyMessage::PoseEstimate(e) if r.topic.name == "pose" => Some(e),
        _ => None,
    });
    let pose = pose.expect("estimates recorded");
    let m2o = &b["tf"]["map>odom"];
    assert!((m2o[0].as_f64().unwrap() - pose.map_to_odom.x).abs() < 1e-12, "map → odom: {m2o}");
    assert!((m2o[2].as_f64().unwrap() - (pose.map_to_odom.theta / 2.0).sin()).abs() < 1e-12, "map → odom: {m2o}");
    assert_eq!(m2o[4].as_u64(), Some(pose.header.stamp_ns + 100_000_000), "map → odom post-dated by the tolerance");
    let odom = recording.messages.iter().find(|r| r.topic.name == "odom").unwrap();
    let AnyMessage::VehicleState(s) = &odom.message else { panic!("odom carries VehicleState") };
    assert_eq!(b["odom"]["stamp_ns"].as_u64(), Some(s.header.stamp_ns));
    assert_eq!(b["odom"]["x"].as_f64(), Some(s.pose.x), "the first odometry, to the bit");
    assert_eq!((b["odom"]["frame"].as_str(), b["odom"]["child"].as_str()), (Some("odom"), Some("base_link")));
    let o2b = &b["tf"]["odom>base_link"];
    assert_eq!((o2b[0].as_f64(), o2b[4].as_u64()), (Some(s.pose.x), Some(s.header.stamp_ns)), "odom → base_link: {o2b}");
}

#[test]
fn a_ros2_pose_estimate_moves_the_estimate_and_cmd_vel_drives_only_when_allowed() {
    let p = format!("test-ros2-teleop-{}", std::process::id());
    let dir = tempfile::tempdir().unwrap();
    let d = domain(1);
    let logs = dir.path().join("logs");
    let _run = spawn_run(
        &d,
        dir.path(),
        &["--ros2", "--ros2-allow-teleop", "--remote-goal", "--prefix", &p, "--time-limit", "90", "--log-dir", logs.to_str().unwrap()],
    );
    // the start is (1.5, 2.2, 0); RViz's estimate half a metre off in x
    let (_ros, rx) = ros_side(&d, dir.path(), &["--phase", "teleop", "--initial", "2.0,2.2,0.0", "--map-out", "/dev/null"]);
    let got = events_until(&rx, "spot_turn_refused", Duration::from_secs(120));
    let i = &got["initial_pose"];
    let at = |k: &str| (i[k][0].as_f64().unwrap(), i[k][1].as_f64().unwrap());
    let off = |(x, y): (f64, f64)| (x - 2.0).hypot(y - 2.2);
    // the filter takes the pose, then its first scan pulls it back towards the truth (1.5, 2.2)
    assert!(i["localisation_said"].as_str().unwrap().contains("initial pose"), "{i}");
    assert!(off(at("after")) < off(at("before")) - 0.1, "the estimate moved towards RViz's pose: {i}");
    let t = &got["teleop"];
    assert!(t["moved"].as_f64().unwrap() > 0.2 && t["max_speed"].as_f64().unwrap() > 0.2, "cmd_vel drove: {t}");
    assert!(t["yaw_rate"].as_f64().unwrap() > 0.05, "and turned left: {t}");
    assert!(t["speed_after"].as_f64().unwrap().abs() < 0.05, "stopped after the last command (the dead-man): {t}");
    assert!(got["spot_turn_refused"]["said"].as_str().unwrap().contains("on the spot"), "{got:?}");
}
