//! The process graph for real: `merlin run` starts the real binaries (the emulated rover on a
//! pseudo-terminal, the bridge on its serial backend, localisation, mapping, planning, tracking,
//! and the Zenoh gateway where asked), talking over real
//! iceoryx2 services, and drives to the goal. Each test has its own service prefix, log
//! directory and Zenoh port, so the tests run in parallel.

mod common;

use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use serde_json::Value;

/// A child process killed when the test ends, passed or not.
use common::Guard;

/// The emulated motor controller's deceleration on a stop [m/s²] (`ControllerConfig::decel` of
/// components/bridge/src/controller.rs): the bridge's watchdog stops the commands, the rover
/// brakes from its speed by physics.
const CONTROLLER_DECEL: f64 = 3.0;

fn prefix(test: &str) -> String {
    format!("test-{test}-{}", std::process::id())
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_nanos() as u64
}

/// Runs `merlin run ARGS --json` to the end; returns the exit code, the outcome and stderr.
fn run(test: &str, args: &[&str]) -> (i32, Value, String) {
    let logs = tempfile::tempdir().unwrap();
    let p = prefix(test);
    let mut all = vec!["run", "--json", "--prefix", &p, "--log-dir", logs.path().to_str().unwrap()];
    all.extend_from_slice(args);
    let out = common::merlin(&all);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let text = String::from_utf8_lossy(&out.stdout);
    let v: Value = serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("no JSON outcome ({e}): {text}\n{stderr}"));
    (out.status.code().unwrap_or(-1), v, stderr)
}

/// Starts `merlin run ARGS --json` from the repository root, its outcome and log piped.
fn spawn_run(args: &[&str]) -> Guard {
    let child = Command::new(common::merlin_bin())
        .current_dir(common::root())
        .args(["run", "--json"])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    Guard(Some(child))
}

fn assert_reached(test: &str, code: i32, v: &Value, stderr: &str) {
    println!(
        "{test}: A_S = {} m, heading error = {} rad, {} s, {} plans, {} replans",
        v["a_s"], v["heading_error"], v["time"], v["plans"], v["replans"]
    );
    assert_eq!(code, 0, "{test}: {}\n{stderr}", v["reason"]);
    assert_eq!(v["reached"], true);
    assert_eq!(v["collisions"], 0, "never touched an obstacle of the ground truth");
    assert!(v["a_s"].as_f64().unwrap() <= 0.5, "A_S within the office goal's 0.5 m tolerance");
}

/// The robot stands on the goal pose (true pose): within 5 cm and 3 degrees, where the plan ends
/// on it (the planning node's approach; the goal's tolerance is 0.5 m and 45 degrees).
fn assert_on_the_goal_pose(test: &str, v: &Value) {
    let (a_s, heading) = (v["a_s"].as_f64().unwrap(), v["heading_error"].as_f64().unwrap());
    assert!(a_s <= 0.05 && heading <= 3f64.to_radians(), "{test}: stands {a_s:.3} m and {:.1} degrees off the goal", heading.to_degrees());
}

#[test]
fn the_robot_reaches_the_goal_on_the_office_scene() {
    let (code, v, stderr) = run("office", &[]);
    assert_reached("office", code, &v, &stderr);
    assert!(stderr.contains("trajectory 1 published"), "{stderr}");
    assert_on_the_goal_pose("office", &v);
}

#[test]
fn the_robot_reaches_the_goal_on_a_real_map() {
    let (code, v, stderr) =
        run("smoothers", &["--map", "config/maps/nav2/smoothers_world.yaml", "--start", "13.58,1.43,1.57", "--goal", "3.58,13.43,3.14"]);
    assert_reached("smoothers_world", code, &v, &stderr);
    assert_on_the_goal_pose("smoothers_world", &v);
}

#[test]
fn an_obstacle_the_map_lacks_is_found_and_driven_around() {
    // the ground truth has a box where the plan on the plain office map drives
    // facing south-east: the box is out of the sensor's view until the robot has turned, so the
    // first plan is made before it is found (tests/recording.rs says why)
    let (code, v, stderr) = run("replan", &["--world", "config/scenes/office-blocked.json", "--start", "1.5,2.2,-1.0"]);
    assert_reached("office-blocked", code, &v, &stderr);
    assert!(stderr.contains("cells changed by the range sensor"), "mapping published what the sensor found:\n{stderr}");
    assert!(stderr.contains("collides at"), "planning saw the first trajectory blocked:\n{stderr}");
    assert!(v["replans"].as_u64().unwrap() >= 1);
    assert!(v["plans"].as_u64().unwrap() >= 2, "a second trajectory around the box");
}

#[test]
fn a_person_crossing_the_way_is_seen_passed_without_a_touch_and_leaves_nothing_on_the_map() {
    // a disc walking across the first room's diagonal about 1.3 s ahead of the robot (it starts
    // when the robot first moves): touching it counts as a collision (with the sensor blind to
    // it, the robot runs into it and this test fails)
    let (code, v, stderr) = run("crossing", &["--world", "config/scenes/office-crossing.json"]);
    let seen: Vec<&str> = stderr.lines().filter(|l| l.contains("range scan: something at") || l.contains("collides at")).collect();
    println!("crossing: {} replans, ghost cells {}, seen:\n  {}", v["replans"], v["ghost_cells"], seen.join("\n  "));
    assert_reached("crossing", code, &v, &stderr);
    assert!(!seen.is_empty(), "the scan guard stopped for it, or the map showed it on the way:\n{stderr}");
    assert_eq!(v["ghost_cells"], 0, "nothing left on the map where it walked: {v}");
}

/// `merlin run --empty-map ARGS`: the goal reached on a map found on the way, which holds no
/// phantom obstacles.
fn assert_maps_its_way(test: &str, args: &[&str]) {
    let mut all = vec!["--empty-map"];
    all.extend_from_slice(args);
    let (code, v, stderr) = run(test, &all);
    println!("{test}: {} replans, {} plans, map {}", v["replans"], v["plans"], v["map"]);
    assert_reached(test, code, &v, &stderr);
    assert!(v["replans"].as_u64().unwrap() >= 1, "walls the first plan drove through were found: {v}");
    let m = &v["map"];
    assert!(m["known"].as_f64().unwrap() > 0.2, "a fifth of the world seen at least: {m}");
    assert!(m["occupied_true"].as_f64().unwrap() > 0.9, "the obstacles mapped are real: {m}");
    assert!(m["iou"].as_f64().unwrap() > 0.1, "{m}");
}

#[test]
fn in_an_unknown_world_the_robot_maps_its_way_to_the_goal() {
    // the office's bounds only: every wall is found by the range sensor on the way
    assert_maps_its_way("empty-map", &[]);
}

#[test]
fn in_an_unknown_real_map_the_robot_maps_its_way_to_the_goal() {
    // Nav2's smoothers_world with its bounds only: 24 m of rooms and corridors found on the way
    assert_maps_its_way(
        "empty-real",
        &["--map", "config/maps/nav2/smoothers_world.yaml", "--start", "13.58,1.43,1.57", "--goal", "3.58,13.43,3.14"],
    );
}

#[test]
fn with_no_way_to_the_goal_every_recovery_runs_and_the_robot_ends_at_rest_with_the_reason() {
    // the goal room's door is closed by a crate the map lacks: found by the range sensor, every
    // replan fails, then each recovery behaviour in its order, then the goal is given up
    let (code, v, stderr) = run("no-way", &["--world", "config/scenes/office-door-blocked.json", "--time-limit", "120"]);
    println!("no way: {} after {} s, recoveries {}, speed at the end {}", v["reason"], v["time"], v["recoveries"], v["speed_at_end"]);
    assert_ne!(code, 0, "not reached");
    assert_eq!(v["reached"], false);
    assert_eq!(v["collisions"], 0, "never touched the crate or anything else: {v}");
    let reason = v["reason"].as_str().unwrap();
    assert!(reason.contains("no solution after every recovery (Unguided, Clear, Wait, BackUp, Turn, Squeeze)"), "{reason}\n{stderr}");
    // the recoveries' own lines last: a CI log keeps the tail of a failure
    let said: Vec<&str> = stderr.lines().filter(|l| l.contains("recover")).collect();
    for step in ["unguided", "clear", "wait", "back_up", "turn", "squeeze"] {
        assert!(v["recoveries"][step].as_u64().unwrap() >= 1, "{step} ran: {v}\n{stderr}\n{}", said.join("\n"));
    }
    assert!(stderr.contains("asked to forget what was seen"), "mapping heard the clear request:\n{stderr}");
    assert!(stderr.contains("backing up"), "{stderr}");
    assert!(v["speed_at_end"].as_f64().unwrap() < 0.01, "at rest: {v}");
}

#[test]
fn in_worlds_that_differ_from_the_map_the_robot_reaches_the_goal_without_touching_anything() {
    // two seeded variants of the office (furniture moved, turned, removed, a box near the way);
    // the planner has the plain office as its map; `merlin bench-worlds` runs `merlin run` in each
    let out = tempfile::tempdir().unwrap();
    let o = common::merlin(&["bench-worlds", "--count", "2", "--seed", "1", "--out", out.path().to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    println!("{text}");
    // (a run that wrote no table fails on its exit status below, with its stderr)
    let table = std::fs::read_to_string(out.path().join("bench-worlds.json")).unwrap_or_default();
    let rows: Vec<Value> = serde_json::from_str(&table).unwrap_or_default();
    // a failed world's own logs, last: a CI log keeps the tail of a failure
    let mut why = String::new();
    for r in rows.iter().filter(|r| r["ok"] != true) {
        let dir = out.path().join(format!("run-{}", r["seed"]));
        for file in ["localisation.log", "tracking.log", "planning.log", "run.stderr"] {
            let log = std::fs::read_to_string(dir.join(file)).unwrap_or_default();
            let tail: Vec<&str> = log.lines().rev().filter(|l| !l.contains("mapping: map updated")).take(40).collect();
            why += &format!("\n--- world {} {file}, last lines:\n{}", r["seed"], tail.into_iter().rev().collect::<Vec<_>>().join("\n"));
        }
    }
    assert_eq!(o.status.code(), Some(0), "{text}\n{}{why}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(rows.len(), 2);
    let mut replans = 0;
    for r in &rows {
        assert_eq!(r["outcome"]["reached"], true, "{r}");
        assert_eq!(r["outcome"]["collisions"], 0, "{r}");
        assert_eq!(r["changes"].as_array().unwrap().len(), 4, "moved, turned, removed, added: {r}");
        replans += r["outcome"]["replans"].as_u64().unwrap();
    }
    assert!(replans >= 1, "the worlds differ where the robot drives: something was found and driven around");
}

/// Spawns a process with piped stdout whose lines arrive on a channel.
fn spawn_lines(cmd: &mut Command) -> (Child, mpsc::Receiver<String>) {
    let mut child = cmd.stdout(Stdio::piped()).stderr(Stdio::null()).spawn().unwrap();
    let out = child.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    (child, rx)
}

#[test]
fn a_remote_laptop_over_zenoh_sees_the_state_and_sends_the_goal() {
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let p = prefix("remote");
    let logs = tempfile::tempdir().unwrap();
    let merlin = common::merlin_bin();
    let mut robot = Guard(Some(
        Command::new(merlin)
            .current_dir(common::root())
            .args(["run", "--json", "--remote-goal", "--zenoh-listen", &endpoint, "--robot-id", "rover7", "--prefix", &p])
            .args(["--log-dir", logs.path().to_str().unwrap(), "--time-limit", "150"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    ));
    // the laptop: a second Zenoh session, a client of the gateway, reads the state by its key
    let topic = common::bin("merlin-bus", "merlin-topic");
    let laptop = ["--transport", "zenoh", "--zenoh-mode", "client", "--zenoh-connect", &endpoint, "--robot-id", "rover7"];
    let deadline = Instant::now() + Duration::from_secs(60);
    let states = loop {
        let out = Command::new(&topic).args(laptop).args(["echo", "state", "--count", "3", "--timeout", "10"]).output().unwrap();
        if out.status.success() {
            break String::from_utf8_lossy(&out.stdout).to_string();
        }
        assert!(Instant::now() < deadline, "no state over Zenoh: {}", String::from_utf8_lossy(&out.stderr));
    };
    let first: Value = serde_json::from_str(states.lines().next().unwrap()).unwrap();
    assert!((first["pose"]["x"].as_f64().unwrap() - 1.5).abs() < 0.1, "the robot at the office start: {first}");
    // ... and sends the goal, which the gateway acknowledges
    let goal = Command::new(merlin).args(["goal", "11.2,15.2,0", "--wait", "30"]).args(laptop).output().unwrap();
    assert!(goal.status.success(), "goal not acknowledged: {}", String::from_utf8_lossy(&goal.stderr));
    // acknowledged by the gateway or by planning itself, whichever status comes first; the
    // laptop's only link to the robot is Zenoh either way
    let ack = String::from_utf8_lossy(&goal.stdout).to_string();
    assert!(ack.contains("remote goal (11.20, 15.20") || ack.contains("goal (11.20, 15.20, 0.00) received"), "{ack}");
    let out = robot.take().wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let v: Value = serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("{e}: {text}\n{stderr}"));
    assert_reached("remote goal", out.status.code().unwrap_or(-1), &v, &stderr);
}

#[test]
fn killing_tracking_stops_the_robot_within_the_command_timeout() {
    let p = prefix("kill");
    let logs = tempfile::tempdir().unwrap();
    let topic = common::bin("merlin-bus", "merlin-topic");
    let mut robot = spawn_run(&["--prefix", &p, "--log-dir", logs.path().to_str().unwrap(), "--time-limit", "150"]);
    // watch the drive commands and the true state
    let (drive, drives) = spawn_lines(Command::new(&topic).args(["--prefix", &p, "echo", "drive", "--timeout", "120"]));
    let (truth, truths) = spawn_lines(Command::new(&topic).args(["--prefix", &p, "echo", "truth", "--timeout", "120"]));
    let (_drive, _truth) = (Guard(Some(drive)), Guard(Some(truth)));
    // wait until the robot drives, and find tracking's pid from its heartbeat
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let s: Value = serde_json::from_str(&truths.recv_timeout(Duration::from_secs(30)).unwrap()).unwrap();
        if s["v"].as_f64().unwrap().abs() > 0.3 {
            break;
        }
        assert!(Instant::now() < deadline, "the robot never started to drive");
    }
    let mut speed = 0.0f64;
    let hb = Command::new(&topic).args(["--prefix", &p, "echo", "heartbeat", "--count", "20", "--timeout", "10"]).output().unwrap();
    let pid = String::from_utf8_lossy(&hb.stdout)
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .find(|h| h["node"] == "tracking")
        .map(|h| h["pid"].as_i64().unwrap())
        .expect("a heartbeat of tracking");
    let stamp = |l: &str| serde_json::from_str::<Value>(l).unwrap()["header"]["stamp_ns"].as_u64().unwrap();
    let mut last_cmd = 0u64;
    while let Ok(l) = drives.try_recv() {
        last_cmd = last_cmd.max(stamp(&l));
    }
    // the true speed at the kill, and below its peak until the stop (on the last command the
    // rover may speed up until the watchdog trips; it brakes from there at the controller's decel)
    while let Ok(l) = truths.try_recv() {
        speed = serde_json::from_str::<Value>(&l).unwrap()["v"].as_f64().unwrap().abs();
    }
    let killed_at = now_ns();
    // SAFETY: kill(2) with SIGKILL on the tracking process of this test's own graph.
    assert_eq!(unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) }, 0);
    // the last command tracking sent before it died (a restarted tracker starts after its
    // 0.2 s backoff, so anything stamped within 10 ms of the kill is the dead one's)
    let until = Instant::now() + Duration::from_millis(150);
    while Instant::now() < until {
        if let Ok(l) = drives.recv_timeout(Duration::from_millis(10)) {
            let t = stamp(&l);
            if t < killed_at + 10_000_000 {
                last_cmd = last_cmd.max(t);
            }
        }
    }
    assert!(last_cmd > 0, "tracking was commanding until the kill");
    // the first true state at standstill after the commands stopped
    let stopped_at = loop {
        let s: Value = serde_json::from_str(&truths.recv_timeout(Duration::from_secs(5)).unwrap()).unwrap();
        let t = s["header"]["stamp_ns"].as_u64().unwrap();
        speed = speed.max(s["v"].as_f64().unwrap().abs());
        if t > last_cmd && s["v"].as_f64().unwrap() == 0.0 {
            break t;
        }
    };
    let stop_s = (stopped_at - last_cmd) as f64 * 1e-9;
    let braking = speed / CONTROLLER_DECEL;
    println!(
        "tracking killed, at most {speed:.2} m/s after: robot stopped {stop_s:.3} s after the last command (cmd_timeout 0.2 s, bridge cycle 0.01 s, braking {braking:.3} s)"
    );
    // cmd_timeout + one bridge cycle + the controller's braking from the peak speed, and
    // 50 ms for the scheduler of a loaded 2-core machine, the serial line and the 100 Hz truth
    assert!(stop_s <= 0.2 + 0.01 + braking + 0.05, "stopped {stop_s:.3} s after the last command");
    // the supervisor restarts tracking and the robot still reaches the goal
    let out = robot.take().wait_with_output().unwrap();
    let v: Value = serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("tracking: restarted"), "{stderr}");
    assert_reached("after the kill", out.status.code().unwrap_or(-1), &v, &stderr);
}

/// `merlin-motor-emulator` on a pseudo-terminal and the serial bridge of graph `p` on it: the
/// emulator's JSON lines (its device line read), and both processes.
fn serial_bridge(p: &str) -> (mpsc::Receiver<String>, Guard, Guard) {
    let (emu, lines) = spawn_lines(Command::new(common::bin("merlin-bridge", "merlin-motor-emulator")).args(["--duration", "30"]));
    let emu = Guard(Some(emu));
    let dev: Value = serde_json::from_str(&lines.recv_timeout(Duration::from_secs(10)).unwrap()).unwrap();
    let device = dev["device"].as_str().unwrap().to_string();
    let bridge = Guard(Some(
        Command::new(common::bin("merlin-bridge", "merlin-bridge"))
            .args(["--prefix", p, "--backend", "serial", "--device", &device])
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    ));
    (lines, emu, bridge)
}

#[test]
fn the_serial_bridge_drives_the_motor_emulator_and_stops_on_silence() {
    let p = prefix("serial");
    let (lines, _emu, _bridge) = serial_bridge(&p);
    let topic = common::bin("merlin-bus", "merlin-topic");
    let (echo, states) = spawn_lines(Command::new(&topic).args(["--prefix", &p, "echo", "state", "--timeout", "25"]));
    let _echo = Guard(Some(echo));
    std::thread::sleep(Duration::from_millis(500));
    // one second of commands at 50 Hz: 0.5 m/s, 0.1 rad
    let out =
        Command::new(&topic).args(["--prefix", &p, "pub-drive", "--speed", "0.5", "--steer", "0.1", "--count", "50"]).output().unwrap();
    assert!(out.status.success());
    std::thread::sleep(Duration::from_millis(800));
    let mut drives = Vec::new();
    let mut stops_after_drive = Vec::new();
    while let Ok(l) = lines.try_recv() {
        let v: Value = serde_json::from_str(&l).unwrap();
        match v["kind"].as_str().unwrap() {
            "drive" => drives.push(v),
            "stop" if !drives.is_empty() => stops_after_drive.push(v),
            "bad_line" => panic!("the emulator could not read a line: {v}"),
            _ => {}
        }
    }
    assert!(drives.len() >= 50, "the controller received the commands: {}", drives.len());
    assert!(drives.iter().all(|d| d["speed"] == 0.5 && d["steer"] == 0.1), "{:?}", drives.first());
    // the bridge repeats the last command until the watchdog's 0.2 s run out, then stops
    let sent: Value = serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).unwrap();
    let last_cmd = sent["last_stamp_ns"].as_u64().unwrap();
    let first_stop = stops_after_drive.first().expect("a stop after the commands ended")["unix_ns"].as_u64().unwrap();
    let delay = (first_stop as f64 - last_cmd as f64) * 1e-9;
    println!("serial: the controller got the stop {delay:.3} s after the last drive command on the bus");
    assert!((0.19..=0.2 + 0.01 + 0.02).contains(&delay), "stop {delay:.3} s after the last command (cmd_timeout 0.2 s)");
    // wheel odometry from the controller's reports: about 0.5 m driven
    let mut last = None;
    while let Ok(l) = states.try_recv() {
        last = Some(serde_json::from_str::<Value>(&l).unwrap());
    }
    let last = last.expect("the bridge published odometry");
    assert_eq!(last["header"]["frame"], "odom");
    let x = last["pose"]["x"].as_f64().unwrap();
    assert!((0.35..0.65).contains(&x), "odometry integrated the 1 s at 0.5 m/s: x = {x}");
}

#[test]
fn the_motor_controller_brakes_by_itself_when_the_bridge_is_killed_at_full_speed() {
    // the bridge is the watchdog of the bus side only: SIGKILLed, it sends no final stop, and
    // the controller must stop MERLIN from its own link timeout
    let p = prefix("serial-kill");
    let (lines, _emu, mut bridge) = serial_bridge(&p);
    let topic = common::bin("merlin-bus", "merlin-topic");
    std::thread::sleep(Duration::from_millis(500));
    // 1 m/s for 4 s; the bridge dies 1.5 s in, at full speed (2 m/s² reach it in 0.5 s)
    let _drive = Guard(Some(
        Command::new(&topic)
            .args(["--prefix", &p, "pub-drive", "--speed", "1.0", "--steer", "0", "--count", "200"])
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    ));
    std::thread::sleep(Duration::from_millis(1500));
    let mut b = bridge.take();
    b.kill().unwrap();
    b.wait().unwrap();
    std::thread::sleep(Duration::from_millis(1000));
    let (mut last_frame, mut lost, mut rest) = (None, None, None);
    while let Ok(l) = lines.try_recv() {
        let v: Value = serde_json::from_str(&l).unwrap();
        let t = v["t_ms"].as_u64().unwrap_or_default();
        match v["kind"].as_str().unwrap() {
            "drive" | "stop" => last_frame = Some((t, v)),
            "link_lost" => lost = Some((t, v)),
            "at_rest" if lost.is_some() => rest = Some(t),
            "bad_line" => panic!("the emulator could not read a line: {v}"),
            _ => {}
        }
    }
    let (last_t, last) = last_frame.expect("frames from the bridge");
    assert_eq!(last["kind"], "drive", "killed while driving: no stop was sent: {last}");
    let (lost_t, lost) = lost.expect("the controller's watchdog tripped");
    assert!(lost["speed"].as_f64().unwrap() > 0.99, "at full speed: {lost}");
    let rest_t = rest.expect("at rest after the link was lost");
    println!("serial kill: link lost {} ms and at rest {} ms after the last frame", lost_t - last_t, rest_t - last_t);
    assert!(lost_t - last_t >= 250, "not before the link timeout");
    // the 0.25 s timeout and 1 m/s at 5 m/s² make 0.45 s; at the normal 3 m/s² it would be 0.58 s
    assert!(rest_t - last_t <= 500, "at rest {} ms after the last frame the controller received (at most 0.5 s)", rest_t - last_t);
}

#[test]
fn merlin_estop_brakes_the_motor_controller_and_teleop_overrides_the_tracker_until_its_dead_man() {
    // the tracker's stream (pub-drive on drive) at 1 m/s throughout; an e-stop 1.5 s in, its
    // release a second later, then half a second of teleop at -0.3 m/s
    let p = prefix("serial-estop");
    let (lines, _emu, _bridge) = serial_bridge(&p);
    let topic = common::bin("merlin-bus", "merlin-topic");
    let (echo, estops) = spawn_lines(Command::new(&topic).args(["--prefix", &p, "echo", "estop", "--timeout", "20"]));
    let _echo = Guard(Some(echo));
    std::thread::sleep(Duration::from_millis(500));
    let _tracker = Guard(Some(
        Command::new(&topic).args(["--prefix", &p, "pub-drive", "--speed", "1.0", "--count", "300"]).stdout(Stdio::null()).spawn().unwrap(),
    ));
    let estop = |extra: &[&str]| {
        let out = Command::new(common::merlin_bin()).args(["estop", "--prefix", &p]).args(extra).output().unwrap();
        assert!(
            out.status.success(),
            "merlin estop {extra:?}: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).trim().to_string()
    };
    std::thread::sleep(Duration::from_millis(1500));
    let said = estop(&["--reason", "a person in the way"]);
    assert!(said.contains("e-stop engaged by estop: a person in the way"), "{said}");
    std::thread::sleep(Duration::from_millis(1000));
    let said = estop(&["--release", "--reason", "the way is clear"]);
    assert!(said.contains("released by estop: the way is clear"), "{said}");
    std::thread::sleep(Duration::from_millis(500));
    let out =
        Command::new(&topic).args(["--prefix", &p, "pub-drive", "--topic", "teleop", "--speed", "-0.3", "--count", "25"]).output().unwrap();
    assert!(out.status.success());
    std::thread::sleep(Duration::from_millis(500));
    let stop_stamp = serde_json::from_str::<Value>(&estops.recv_timeout(Duration::from_secs(1)).expect("the e-stop on the bus")).unwrap()
        ["header"]["stamp_ns"]
        .as_u64()
        .unwrap();
    let frames: Vec<Value> = lines.try_iter().map(|l| serde_json::from_str(&l).unwrap()).collect();
    let kind = |v: &Value| v["kind"].as_str().unwrap().to_string();
    assert!(!frames.iter().any(|v| kind(v) == "bad_line"), "every line read");
    let first = |k: &str, from: usize| frames.iter().skip(from).position(|v| kind(v) == k).map(|i| i + from);
    let e = first("estop", 0).expect("the bridge sent e-stop frames");
    assert!(frames[..e].iter().any(|v| kind(v) == "drive" && v["speed"] == 1.0), "driving before the stop");
    let rest = first("at_rest", e).expect("at rest after the e-stop");
    let stopped = (frames[rest]["unix_ns"].as_u64().unwrap() - stop_stamp) as f64 * 1e-9;
    let r = first("release", e).expect("a release frame");
    assert!(rest < r, "at rest before the release");
    let held: Vec<String> = frames[e..r].iter().map(kind).filter(|k| k != "at_rest").collect();
    assert!(held.iter().all(|k| k == "estop"), "nothing but e-stop frames while held: {:?}", held.iter().find(|k| *k != "estop"));
    let last_teleop =
        serde_json::from_str::<Value>(String::from_utf8_lossy(&out.stdout).trim()).unwrap()["last_stamp_ns"].as_u64().unwrap();
    let speeds: Vec<(u64, f64)> =
        frames[r..].iter().filter(|v| kind(v) == "drive").map(|v| (v["unix_ns"].as_u64().unwrap(), v["speed"].as_f64().unwrap())).collect();
    let teleop_from = speeds.iter().position(|s| s.1 == -0.3).expect("teleop drove");
    assert!(speeds[..teleop_from].iter().any(|s| s.1 == 1.0), "the tracker's commands drove again after the release");
    let teleop_to = speeds.iter().rposition(|s| s.1 == -0.3).unwrap();
    assert!(speeds[teleop_from..=teleop_to].iter().all(|s| s.1 == -0.3), "the tracker waits while teleop is fresh");
    let back = speeds.get(teleop_to + 1).expect("the tracker's commands after teleop");
    let handed_back = (back.0 - last_teleop) / 1_000_000;
    println!("e-stop: at rest {stopped:.3} s after it was sent; teleop handed back {handed_back} ms after its last command");
    assert!(stopped <= 0.3, "at rest {stopped:.3} s after the e-stop was sent (at most 0.3 s)");
    assert_eq!(back.1, 1.0);
    assert!((150..=300).contains(&handed_back), "the dead-man of 0.2 s: {handed_back} ms");
}

#[test]
fn the_emulated_rover_brakes_by_its_own_physics_when_the_bridge_dies_or_hangs_and_obeys_an_estop() {
    // the rover as a process of its own behind the serial line; the bridge hung at 3 s (at full
    // speed on the office's first straight), killed at 10 s, an e-stop at 17 s held for a second
    // (the standalone serial test kills the bridge at full speed too), and the bridge killed again
    // while the e-stop holds: its successor starts after the release and must release the
    // controller, which still holds the e-stop, or the robot never drives again
    let args = ["--rover", "emulated", "--hang", "bridge@3", "--kill", "bridge@10", "--estop", "17,1", "--kill", "bridge@17.3"];
    let (code, v, stderr) = run("emulated", &args);
    assert_reached("the emulated rover", code, &v, &stderr);
    let faults = v["faults"].as_array().unwrap();
    assert_eq!(faults.len(), 3);
    let at = |t: f64| faults.iter().find(|f| f["at_s"].as_f64() == Some(t)).unwrap_or_else(|| panic!("no fault at {t} s: {faults:?}"));
    let (hang, kill, held) = (at(3.0), at(10.0), at(17.3));
    println!("emulated rover: the bridge killed during the e-stop: driving again {} s after it", held["moving_again_s"]);
    assert!(held["moving_again_s"].as_f64().is_some(), "the successor released the latched controller: {held}");
    assert!(stderr.contains("e-stopped: drive"), "the successor found the controller latched");
    for f in [hang, kill] {
        let (speed, stopped) = (f["speed_at_fault"].as_f64().unwrap(), f["rover_stopped_after_s"].as_f64());
        println!(
            "emulated rover: {} of the bridge at {speed:.2} m/s: at rest {stopped:?} s after it; driving again {} s after it",
            f["kind"], f["moving_again_s"]
        );
        let fastest = if f["kind"] == "hang" { 0.8 } else { 0.3 };
        assert!(speed > fastest, "the fault hit a rover moving faster than {fastest} m/s: {f}");
        let stopped = stopped.unwrap_or_else(|| panic!("the rover came to rest by itself: {f}"));
        // from the fault; the bridge's last frame went at most one 10 ms cycle before it, so this
        // is within 0.5 s of the last frame the controller received
        assert!(stopped <= 0.49, "at rest {stopped:.3} s after the bridge's {} (at most 0.49 s)", f["kind"]);
        assert!(f["moving_again_s"].as_f64().is_some(), "driving again after the restart: {f}");
    }
    assert!(hang["kind"] == "hang" && kill["kind"] == "kill", "{faults:?}");
    let e = &v["estop"];
    println!("emulated rover: e-stop drill {e}");
    assert!(e["stopped_after_s"].as_f64().is_some_and(|t| t <= 0.3), "at rest within 0.3 s of the e-stop: {e}");
    assert!(e["moved_while_held_m"].as_f64().unwrap() < 0.01, "{e}");
    assert!(stderr.contains("rover: link lost"), "the controller's own watchdog braked");
}

#[test]
fn an_estop_mid_run_stops_the_robot_holds_it_and_the_goal_is_reached_after_the_release() {
    let (code, v, stderr) = run("estop", &["--estop", "3,2"]);
    assert_reached("estop", code, &v, &stderr);
    let e = &v["estop"];
    println!("e-stop drill: {e}");
    let stopped = e["stopped_after_s"].as_f64().expect("at rest after the stop");
    assert!(stopped <= 0.3, "at rest {stopped:.3} s after the e-stop (at most 0.3 s)");
    assert!(e["moved_while_held_m"].as_f64().unwrap() < 1e-3 && e["fastest_while_held"].as_f64().unwrap() < 0.01, "{e}");
    assert_eq!(e["released"], true);
    assert!(e["moving_again_after_s"].as_f64().is_some_and(|t| t < 2.0), "drove on after the release: {e}");
    assert!(stderr.contains("bridge: e-stop engaged by run") && stderr.contains("tracking: e-stop engaged by run"), "both held");
}

#[test]
fn a_burst_of_stale_teleop_commands_moves_the_robot_not_at_all() {
    // the sim bridge alone; 10,000 teleop commands at 1 m/s stamped 1 s ago (what a queue
    // releases after a stall), then fresh ones: only those move it
    let p = prefix("stale");
    let _bridge = Guard(Some(
        Command::new(common::bin("merlin-bridge", "merlin-bridge"))
            .current_dir(common::root())
            .args(["--prefix", &p, "--world", "config/scenes/office.json"])
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    ));
    let topic = common::bin("merlin-bus", "merlin-topic");
    let (truth, truths) = spawn_lines(Command::new(&topic).args(["--prefix", &p, "echo", "truth", "--timeout", "60"]));
    let (status, statuses) = spawn_lines(Command::new(&topic).args(["--prefix", &p, "echo", "status", "--timeout", "60"]));
    let (_truth, _status) = (Guard(Some(truth)), Guard(Some(status)));
    // the newest true x: what waited is drained, then the next one
    let x_now = || {
        let _ = truths.try_iter().count();
        let l = truths.recv_timeout(Duration::from_secs(10)).expect("a true state");
        serde_json::from_str::<Value>(&l).unwrap()["pose"]["x"].as_f64().unwrap()
    };
    std::thread::sleep(Duration::from_millis(500));
    let x0 = x_now();
    let drive = |extra: &[&str]| {
        let out =
            Command::new(&topic).args(["--prefix", &p, "pub-drive", "--topic", "teleop", "--speed", "1.0"]).args(extra).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    };
    drive(&["--count", "10000", "--rate", "10000", "--stamp-age", "1.0"]);
    std::thread::sleep(Duration::from_millis(500));
    let x1 = x_now();
    let said: Vec<String> = statuses.try_iter().filter(|l| l.contains("dropped: stamped")).collect();
    assert!((x1 - x0).abs() < 1e-6, "the stale burst moved the robot by {:.4} m", x1 - x0);
    assert!(!said.is_empty(), "the bridge said it dropped them");
    // the same commands fresh: the robot drives (the bridge heard the topic all along)
    drive(&["--count", "50"]);
    std::thread::sleep(Duration::from_millis(500));
    let x2 = x_now();
    println!("stale teleop burst: moved {:.4} m; 50 fresh commands: {:.3} m; {}", x1 - x0, x2 - x1, said[0]);
    assert!(x2 - x1 > 0.2, "fresh commands move it: {:.3} m", x2 - x1);
}

#[test]
fn launch_starts_the_graph_file_and_ctrl_c_stops_every_node() {
    let p = prefix("launch");
    let port = free_port();
    let dir = tempfile::tempdir().unwrap();
    // the shipped graph, with this test's prefix and Zenoh port
    let graph = std::fs::read_to_string(common::root().join("config/graph.toml"))
        .unwrap()
        .replace("prefix = \"merlin\"", &format!("prefix = \"{p}\""))
        .replace(
            "args = [\"--zenoh-config\", \"config/zenoh/robot.json5\"]",
            &format!("args = [\"--zenoh-listen\", \"tcp/127.0.0.1:{port}\", \"--plain-tcp-on-loopback\"]"),
        );
    let graph_path = dir.path().join("graph.toml");
    std::fs::write(&graph_path, graph).unwrap();
    let logs = dir.path().join("logs");
    let launch_cmd = || {
        let mut c = Command::new(common::merlin_bin());
        c.current_dir(common::root()).args(["launch", graph_path.to_str().unwrap(), "--log-dir", logs.to_str().unwrap()]);
        // merlin-ros2's DDS on loopback only, on a domain of this test's own
        c.env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST").env("ROS_DOMAIN_ID", (std::process::id() % 59 + 1).to_string());
        c
    };
    let mut launch = Guard(Some(launch_cmd().stderr(Stdio::piped()).spawn().unwrap()));
    // every node of the file says it lives
    let seen = heartbeat_pids(&p, 8);
    // the seven nodes of the file, and the supervisor's own node (it hears the heartbeats)
    assert_eq!(
        seen.keys().cloned().collect::<Vec<_>>(),
        ["bridge", "gateway", "launch", "localisation", "mapping", "planning", "ros2", "tracking"]
    );
    // a second graph on the prefix is refused, naming the holder, and starts nothing
    let second = launch_cmd().output().unwrap();
    let said = String::from_utf8_lossy(&second.stderr);
    let holder = launch.0.as_ref().unwrap().id();
    assert!(!second.status.success() && said.contains(&format!("pid {holder}")), "the second launch: {said}");
    assert_eq!(heartbeat_pids(&p, 8), seen, "the same processes, none more");
    // Ctrl-C: every node stops, the supervisor exits 0
    let child = launch.take();
    // SAFETY: kill(2) with SIGINT on the launch process this test started.
    assert_eq!(unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) }, 0);
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let alive = merlin_launch::procfs::running;
    for (node, pid) in &seen {
        assert!(!alive(*pid), "{node} (pid {pid}) still runs after merlin launch stopped");
    }
    // again (the prefix free once more), and SIGKILL: no node alive a second later
    let mut launch = Guard(Some(launch_cmd().stderr(Stdio::null()).spawn().unwrap()));
    let seen = heartbeat_pids(&p, 8);
    let mut child = launch.take();
    child.kill().unwrap();
    child.wait().unwrap();
    std::thread::sleep(Duration::from_secs(1));
    for (node, pid) in seen.iter().filter(|(n, _)| *n != "launch") {
        assert!(!alive(*pid), "{node} (pid {pid}) still runs 1 s after merlin launch was SIGKILLed");
    }
}

#[test]
fn planning_placed_on_zenoh_by_its_arguments_alone_still_drives_the_robot() {
    // planning talks Zenoh only (as on a laptop); the gateway forwards its inputs and imports
    // its trajectories, clear requests, status and heartbeat
    let port = free_port();
    let (code, v, stderr) = run("zenoh-planning", &["--zenoh-listen", &format!("tcp/127.0.0.1:{port}"), "--planning-over-zenoh"]);
    assert!(stderr.contains("importing trajectory,map_clear,status,heartbeat"), "{stderr}");
    assert_reached("planning over Zenoh", code, &v, &stderr);
}

#[test]
fn every_node_killed_or_hung_in_turn_the_graph_resumes_and_the_robot_reaches_the_goal() {
    // one run, five faults: SIGKILL of mapping, planning, the bridge (the emulated rover brakes by
    // itself, a restarted bridge takes it over on the serial line) and the Zenoh gateway, then tracking hung
    // (SIGSTOP: alive, silent), which only its missing heartbeat gives away
    let port = free_port();
    let faults = ["--kill", "mapping@1", "--kill", "planning@3", "--kill", "bridge@6", "--kill", "gateway@9", "--hang", "tracking@11"];
    let mut args = vec!["--zenoh-listen".to_string(), format!("tcp/127.0.0.1:{port}"), "--time-limit".into(), "170".into()];
    args.extend(faults.iter().map(|s| s.to_string()));
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let (code, v, stderr) = run("faults", &args);
    let reports = v["faults"].as_array().expect("fault reports");
    for r in reports {
        println!("fault: {r}");
    }
    assert_reached("after five faults", code, &v, &stderr);
    let by_node = |n: &str| reports.iter().find(|r| r["node"] == n).unwrap_or_else(|| panic!("no report of {n}: {v}"));
    for node in ["mapping", "planning", "bridge", "gateway", "tracking"] {
        let r = by_node(node);
        assert!(r["pid"].as_u64().unwrap() > 0, "{node}: the fault was injected: {r}");
        let resumed = r["resumed_s"].as_f64().unwrap_or_else(|| panic!("{node} never sent a heartbeat again: {r}\n{stderr}"));
        assert!(resumed > 0.0, "{r}");
        assert!(r["shm_files"].as_u64().unwrap() > 0, "{node} had mapped the bus's shared memory: {r}");
        assert_eq!(r["stale_shm"], serde_json::json!([]), "{node}: nothing stale in /dev/shm once it resumed: {r}");
    }
    assert!(v["shm_files_checked"].as_u64().unwrap() > 0);
    assert_eq!(v["stale_shm_at_end"], serde_json::json!([]), "nothing stale in /dev/shm after the graph stopped: {v}");
    // the bridge's resumed rover drove on
    assert!(by_node("bridge")["moving_again_s"].as_f64().is_some(), "{}", by_node("bridge"));
    // the hang: found by its silence (heartbeat timeout 2 s), said with its name, killed, restarted
    let hang = by_node("tracking");
    assert_eq!(hang["kind"], "hang");
    let detected = hang["detected_s"].as_f64().unwrap_or_else(|| panic!("the hang was not detected: {hang}\n{stderr}"));
    // 2 s of silence since its last heartbeat, which came up to one period (0.1 s) before the stop
    assert!((1.85..5.0).contains(&detected), "found {detected:.2} s after the stop");
    assert!(stderr.contains("node tracking hung: no heartbeat from pid"), "{stderr}");
    // a hung tracker sends nothing: the bridge's watchdog stopped the robot within cmd_timeout
    // + one cycle + the controller's braking from the peak speed (and 50 ms for the scheduler of
    // a loaded 2-core machine, the serial line and the 100 Hz truth)
    assert_eq!(hang["commands_stopped"], true, "{hang}");
    let stop = hang["stop_after_last_command_s"].as_f64().unwrap_or_else(|| panic!("no standstill seen: {hang}"));
    let braking = hang["peak_speed_before_stop"].as_f64().unwrap() / CONTROLLER_DECEL;
    assert!(stop <= 0.2 + 0.01 + braking + 0.05, "stopped {stop:.3} s after the last command (braking {braking:.3} s)");
    assert!(hang["moving_again_s"].as_f64().is_some(), "drove on after the restart: {hang}");
    // planning, mapping and the gateway dying never stopped the commands: tracking drove on
    for node in ["mapping", "planning", "gateway"] {
        assert_eq!(by_node(node)["commands_stopped"], false, "{}", by_node(node));
    }
}

#[test]
fn bad_messages_are_refused_with_a_status_and_the_nodes_keep_running() {
    let p = prefix("bad-messages");
    let logs = tempfile::tempdir().unwrap();
    let mut robot = spawn_run(&["--remote-goal", "--prefix", &p, "--log-dir", logs.path().to_str().unwrap(), "--time-limit", "150"]);
    let topic = common::bin("merlin-bus", "merlin-topic");
    let (echo, statuses) = spawn_lines(Command::new(&topic).args(["--prefix", &p, "echo", "status", "--timeout", "140"]));
    let _echo = Guard(Some(echo));
    // the graph is up when planning waits for a goal
    let wait_for = |what: &str, pred: &dyn Fn(&Value) -> bool| -> Value {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let line = statuses.recv_timeout(left).unwrap_or_else(|_| panic!("no status: {what}"));
            let s: Value = serde_json::from_str(&line).unwrap();
            if pred(&s) {
                println!("{what}: {}: {}", s["node"], s["reason"]);
                return s;
            }
        }
    };
    wait_for("tracking idle", &|s| s["node"] == "tracking" && s["code"] == 0);
    let publish = |t: &str, json: String| {
        let out = Command::new(&topic).args(["--prefix", &p, "pub", t, &json, "--count", "2"]).output().unwrap();
        assert!(out.status.success(), "merlin-topic pub {t}: {}", String::from_utf8_lossy(&out.stderr));
    };
    let header = r#"{"stamp_ns":0,"seq":0,"frame":"map"}"#;
    let goal = |x: f64, y: f64| {
        format!(r#"{{"header":{header},"pose":{{"x":{x},"y":{y},"theta":0.0}},"pos_tol":0.5,"yaw_tol":0.785,"heading_free":false}}"#)
    };
    // a goal on the office's wall at y = 7.4, and one outside its 14 x 17 m
    publish("goal", goal(5.9, 7.4));
    let s = wait_for("goal in an obstacle", &|s| s["node"] == "planning" && s["code"] == 20);
    assert!(s["reason"].as_str().unwrap().contains("collision"), "{s}");
    publish("goal", goal(20.0, 5.0));
    let s = wait_for("goal outside the map", &|s| {
        s["node"] == "planning" && s["code"] == 20 && s["reason"].as_str().unwrap().contains("outside")
    });
    assert!(s["reason"].as_str().unwrap().contains("20"), "names the position: {s}");
    // a goal tolerance out of range: refused at the door
    publish("goal", goal(11.2, 15.2).replace(r#""pos_tol":0.5"#, r#""pos_tol":-1.0"#));
    let s = wait_for("negative tolerance", &|s| {
        s["node"] == "planning" && s["code"] == 20 && s["reason"].as_str().unwrap().contains("pos_tol")
    });
    assert_eq!(s["level"], "error");
    // a trajectory at 5 m/s, beyond MERLIN's limit
    let point = |t: f64, x: f64| format!(r#"{{"t":{t},"x":{x},"y":2.2,"theta":0.0,"phi":0.0,"v":5.0,"vs":0.0,"cusp":false}}"#);
    let traj = format!(
        r#"{{"info":{{"header":{header},"plan_id":77,"goal":{{"x":3.0,"y":2.2,"theta":0.0}},"seed":1}},"points":[{},{}]}}"#,
        point(0.0, 1.5),
        point(0.1, 2.0)
    );
    publish("trajectory", traj);
    let s = wait_for("trajectory over the speed limit", &|s| s["node"] == "tracking" && s["code"] == 20);
    let reason = s["reason"].as_str().unwrap();
    assert!(reason.contains("trajectory 77 rejected") && reason.contains("points[0].v"), "{s}");
    // a map whose header promises 10 x 10 cells and carries 7
    let grid = format!(
        r#"{{"info":{{"header":{header},"width":10,"height":10,"resolution":0.1,"origin":{{"x":0.0,"y":0.0,"theta":0.0}}}},"cells":[0,0,0,0,0,0,0]}}"#
    );
    publish("map", grid);
    let s = wait_for("grid size mismatch", &|s| s["node"] == "planning" && s["reason"].as_str().unwrap().contains("map rejected"));
    assert!(s["reason"].as_str().unwrap().contains("needs 100 cells, got 7"), "{s}");
    wait_for("grid size mismatch at tracking", &|s| s["node"] == "tracking" && s["reason"].as_str().unwrap().contains("map rejected"));
    // the localisation refuses poses in the wrong frame, naming both
    let odom_header = header.replace("map", "odom");
    let zero = r#"{"x":0.0,"y":0.0,"theta":0.0}"#;
    let pose = format!(
        r#"{{"header":{odom_header},"pose":{{"x":1.5,"y":2.2,"theta":0.0}},"covariance":[0,0,0,0,0,0,0,0,0],"map_to_odom":{zero},"particles":0}}"#
    );
    publish("initial_pose", pose);
    let s = wait_for("an initial pose in odom", &|s| s["node"] == "localisation" && s["code"] == 21);
    assert!(s["reason"].as_str().unwrap().contains("initial pose refused: frame Odom, must be Map"), "{s}");
    publish("odom", format!(r#"{{"header":{header},"pose":{{"x":1.5,"y":2.2,"theta":0.0}},"v":0.0,"phi":0.0}}"#));
    let s = wait_for("odometry in map", &|s| {
        s["node"] == "localisation" && s["code"] == 21 && s["reason"].as_str().unwrap().contains("odometry")
    });
    assert!(s["reason"].as_str().unwrap().contains("frame Map, must be Odom"), "{s}");
    // merlin initial-pose: the localisation starts again where the robot stands, and says so
    let out = common::merlin(&["initial-pose", "1.5,2.2,0", "--sigma-xy", "0.1", "--prefix", &p]);
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && said.contains("localisation: initial pose 1.50, 2.20, 0.00 (sigma 0.10 m"), "{said}");
    // every node still runs: a valid goal is planned and driven to
    publish("goal", goal(11.2, 15.2));
    let out = robot.take().wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let v: Value = serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).unwrap_or_else(|e| panic!("{e}\n{stderr}"));
    assert_reached("after the bad messages", out.status.code().unwrap_or(-1), &v, &stderr);
    assert!(!stderr.contains("restarted"), "no node died of a bad message: {stderr}");
}

#[test]
fn the_zenoh_link_drops_and_returns_and_a_stalled_laptop_never_holds_the_robot() {
    // the laptop listens, the robot's gateway connects to it: when the laptop goes, the gateway
    // must find it again by itself
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let p = prefix("link");
    let topic = common::bin("merlin-bus", "merlin-topic");
    let laptop = ["--transport", "zenoh", "--zenoh-mode", "peer", "--zenoh-listen", &endpoint];
    let (first, remote_states) = spawn_lines(Command::new(&topic).args(laptop).args(["echo", "state", "--timeout", "150"]));
    let mut first = Guard(Some(first));
    let logs = tempfile::tempdir().unwrap();
    let mut robot =
        spawn_run(&["--zenoh-connect", &endpoint, "--prefix", &p, "--log-dir", logs.path().to_str().unwrap(), "--time-limit", "170"]);
    // the local control loop, watched on the robot's own bus
    let (drive, drives) = spawn_lines(Command::new(&topic).args(["--prefix", &p, "echo", "drive", "--timeout", "160"]));
    let _drive = Guard(Some(drive));
    let moving = |line: &str| serde_json::from_str::<Value>(line).unwrap()["v"].as_f64().unwrap().abs() > 0.1;
    let deadline = Instant::now() + Duration::from_secs(90);
    while !moving(&remote_states.recv_timeout(Duration::from_secs(90)).expect("the laptop hears the robot's state")) {
        assert!(Instant::now() < deadline, "the robot never drove");
    }
    // the laptop stalls (SIGSTOP: its socket stays open, nobody reads it) for 5 s
    let pid = first.0.as_ref().unwrap().id() as libc::pid_t;
    let stalled_from = now_ns();
    // SAFETY: kill(2) on the laptop process this test started.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGSTOP) }, 0);
    std::thread::sleep(Duration::from_secs(5));
    // ... then dies: the link drops
    let mut dead = first.take();
    let _ = dead.kill();
    let _ = dead.wait();
    while remote_states.try_recv().is_ok() {}
    // a new laptop session on the same endpoint: the gateway reconnects, monitoring resumes
    let t_back = Instant::now();
    let (second, states_again) = spawn_lines(Command::new(&topic).args(laptop).args(["echo", "state", "--timeout", "60"]));
    let _second = Guard(Some(second));
    let s: Value = serde_json::from_str(&states_again.recv_timeout(Duration::from_secs(40)).expect("monitoring resumed")).unwrap();
    let resumed_at = now_ns();
    println!("zenoh link: the laptop heard the robot again {:.2} s after it came back", t_back.elapsed().as_secs_f64());
    assert_eq!(s["header"]["frame"], "map");
    let out = robot.take().wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let v: Value = serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).unwrap_or_else(|e| panic!("{e}\n{stderr}"));
    assert_reached("through a stalled and a dropped link", out.status.code().unwrap_or(-1), &v, &stderr);
    // the robot side was never restarted, and its loop never waited on the network: no gap in
    // the drive commands reached the bridge's 0.2 s watchdog while the laptop stalled or was gone
    assert!(!stderr.contains("restarted") && !stderr.contains("HUNG"), "{stderr}");
    let mut stamps: Vec<u64> = Vec::new();
    while let Ok(l) = drives.try_recv() {
        let t = serde_json::from_str::<Value>(&l).unwrap()["header"]["stamp_ns"].as_u64().unwrap();
        if (stalled_from..=resumed_at).contains(&t) {
            stamps.push(t);
        }
    }
    // 50 Hz for the 5 s of the stall and the time until the laptop was back
    assert!(stamps.len() > 200, "drive commands seen while the laptop stalled or was gone: {}", stamps.len());
    let worst = stamps.windows(2).map(|w| w[1].saturating_sub(w[0])).max().unwrap() as f64 * 1e-9;
    println!("zenoh link: longest gap between drive commands {worst:.3} s ({} commands)", stamps.len());
    assert!(worst < 0.2, "a drive command gap of {worst:.3} s: the bridge's watchdog would have stopped the robot");
}

#[test]
fn over_tls_a_monitor_sees_the_robot_only_the_operator_steers_it_and_strangers_get_nothing() {
    let port = free_port();
    let endpoint = format!("tls/127.0.0.1:{port}");
    let certs = tempfile::tempdir().unwrap();
    let dir = certs.path().join("fleet");
    let made = common::merlin(&["certs", "--out", dir.to_str().unwrap(), "--endpoint", &endpoint, "--extra", "stranger"]);
    assert!(made.status.success(), "{}", String::from_utf8_lossy(&made.stderr));
    // an intruder: a certificate from an authority the robot does not trust
    let other = certs.path().join("other");
    assert!(common::merlin(&["certs", "--out", other.to_str().unwrap(), "--endpoint", &endpoint]).status.success());
    let p = prefix("tls");
    let logs = tempfile::tempdir().unwrap();
    let robot_config = dir.join("robot.json5");
    let mut robot = spawn_run(&[
        "--remote-goal",
        "--gateway-zenoh-config",
        robot_config.to_str().unwrap(),
        "--prefix",
        &p,
        "--log-dir",
        logs.path().to_str().unwrap(),
        "--time-limit",
        "150",
    ]);
    let topic = common::bin("merlin-bus", "merlin-topic");
    let as_peer =
        |config: &std::path::Path| ["--transport".to_string(), "zenoh".into(), "--zenoh-config".into(), config.display().to_string()];
    let echo_state = |config: &std::path::Path, timeout: &str| {
        Command::new(&topic).args(as_peer(config)).args(["echo", "state", "--count", "2", "--timeout", timeout]).output().unwrap()
    };
    // the monitor sees the robot's state
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let out = echo_state(&dir.join("monitor.json5"), "10");
        if out.status.success() {
            break;
        }
        assert!(Instant::now() < deadline, "the monitor never saw the state: {}", String::from_utf8_lossy(&out.stderr));
    }
    // ... but its goal never reaches the robot: denied by the robot's access control
    let goal = |config: &std::path::Path, pose: &str| {
        Command::new(common::merlin_bin()).args(["goal", pose, "--wait", "6"]).args(as_peer(config)).output().unwrap()
    };
    let denied = goal(&dir.join("monitor.json5"), "5.0,3.0,0");
    assert!(!denied.status.success(), "a monitor's goal was acknowledged: {}", String::from_utf8_lossy(&denied.stdout));
    // a stranger with a certificate of the same authority, but no rights: neither sees nor steers
    assert!(!echo_state(&dir.join("stranger.json5"), "6").status.success(), "a stranger saw the robot's state");
    assert!(!goal(&dir.join("stranger.json5"), "5.0,3.0,0").status.success(), "a stranger's goal was acknowledged");
    // an intruder whose certificate the robot's authority did not sign does not even connect
    let intruder = Command::new(&topic)
        .args(as_peer(&other.join("operator.json5")))
        .args(["echo", "state", "--count", "1", "--timeout", "6"])
        .output()
        .unwrap();
    assert!(!intruder.status.success(), "an untrusted operator certificate saw the robot's state");
    // e-stops over the network: the monitor's never arrives; the operator's, and its release,
    // are acknowledged by the robot's bridge (its status forwarded back)
    let estop = |config: &std::path::Path, extra: &[&str]| {
        Command::new(common::merlin_bin()).args(["estop", "--wait", "6"]).args(extra).args(as_peer(config)).output().unwrap()
    };
    let denied = estop(&dir.join("monitor.json5"), &["--reason", "monitor"]);
    assert!(!denied.status.success(), "a monitor's e-stop was acknowledged: {}", String::from_utf8_lossy(&denied.stdout));
    let engaged = estop(&dir.join("operator.json5"), &["--reason", "operator stop"]);
    let said = String::from_utf8_lossy(&engaged.stdout);
    assert!(engaged.status.success() && said.contains("bridge: e-stop engaged by estop: operator stop"), "{said}");
    let released = estop(&dir.join("operator.json5"), &["--release", "--reason", "operator go"]);
    assert!(released.status.success(), "the operator's release: {}", String::from_utf8_lossy(&released.stderr));
    // the operator's goal is accepted and driven to
    let accepted = goal(&dir.join("operator.json5"), "11.2,15.2,0");
    assert!(accepted.status.success(), "the operator's goal: {}", String::from_utf8_lossy(&accepted.stderr));
    let out = robot.take().wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let v: Value = serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).unwrap_or_else(|e| panic!("{e}\n{stderr}"));
    assert_reached("the operator's goal over TLS", out.status.code().unwrap_or(-1), &v, &stderr);
    assert!(!stderr.contains("(5.00, 3.00"), "a denied goal reached the robot: {stderr}");
    assert!(!stderr.contains("e-stop engaged by estop: monitor"), "a denied e-stop reached the robot");
}

/// The pid of every node of graph `prefix` by its heartbeats, once `nodes` of them were heard.
fn heartbeat_pids(prefix: &str, nodes: usize) -> std::collections::BTreeMap<String, u32> {
    let topic = common::bin("merlin-bus", "merlin-topic");
    let mut seen = std::collections::BTreeMap::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    while seen.len() < nodes {
        assert!(Instant::now() < deadline, "heartbeats seen: {seen:?}");
        let hb = Command::new(&topic).args(["--prefix", prefix, "echo", "heartbeat", "--count", "50", "--timeout", "5"]).output().unwrap();
        for l in String::from_utf8_lossy(&hb.stdout).lines() {
            let h: Value = serde_json::from_str(l).unwrap();
            seen.insert(h["node"].as_str().unwrap().to_string(), h["pid"].as_u64().unwrap() as u32);
        }
    }
    seen
}

/// The shared-memory files a process maps (`merlin_launch::procfs`, as fault injection reads
/// them), with their mode and owner.
fn shm_of(pid: u32) -> Vec<(String, u32, u32)> {
    use std::os::unix::fs::MetadataExt;
    merlin_launch::procfs::mapped_shm(pid)
        .into_iter()
        .filter_map(|f| std::fs::metadata(&f).ok().map(|m| (f.display().to_string(), m.mode() & 0o777, m.uid())))
        .collect()
}

#[test]
fn the_local_bus_is_private_to_the_user_that_runs_the_graph_and_only_the_judge_reads_the_truth() {
    let p = prefix("private");
    let logs = tempfile::tempdir().unwrap();
    let _robot = Guard(Some(
        Command::new(common::merlin_bin())
            .current_dir(common::root())
            .args(["run", "--remote-goal", "--prefix", &p, "--log-dir", logs.path().to_str().unwrap(), "--time-limit", "60"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    ));
    // every node of the graph, and the supervisor's own
    let mut pids = heartbeat_pids(&p, 7);
    assert_eq!(pids.keys().cloned().collect::<Vec<_>>(), ["bridge", "localisation", "mapping", "planning", "rover", "run", "tracking"]);
    pids.remove("run");
    // SAFETY: getuid(2) cannot fail.
    let me = unsafe { libc::getuid() };
    let mut checked = 0;
    for (node, pid) in &pids {
        let files = shm_of(*pid);
        assert!(!files.is_empty(), "{node} maps the bus's shared memory");
        for (f, mode, uid) in files {
            assert_eq!(uid, me, "{f} of {node} belongs to the user running the graph");
            // iceoryx2's global management segment (16 bytes, a node counter) is the one file
            // every user may open; no data passes through it
            if !f.ends_with(".global_mgmt") {
                assert_eq!(mode & 0o077, 0, "{f} of {node}: mode {mode:o} lets others in");
                checked += 1;
            }
        }
    }
    println!("local bus: {checked} shared-memory segments of {} nodes, every one owner-only", pids.len());
    assert!(checked >= 8, "{checked}");
    // the simulator's truth is for judging: no node of the graph subscribes to it, only merlin
    // run's judge (iceoryx2's record of the service's subscriber ports, by node name)
    let topic = common::bin("merlin-bus", "merlin-topic");
    let readers = |t: &str| -> Vec<String> {
        let out = Command::new(&topic).args(["--prefix", &p, "readers", t]).output().unwrap();
        assert!(out.status.success(), "readers {t}: {}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stdout).lines().map(str::to_string).collect()
    };
    assert_eq!(readers("truth"), ["run"], "only the judge reads the truth");
    let state = readers("state");
    assert!(["planning", "tracking"].iter().all(|n| state.iter().any(|r| r == n)), "the readers are seen: {state:?}");
    // the supervisor killed outright (no stop of its own): its nodes follow it (parent-death
    // signal), a frozen one too: tracking SIGSTOPped first runs no thread until its process group,
    // orphaned by the supervisor's death, gets the kernel's SIGHUP and SIGCONT
    let frozen = pids["tracking"];
    // SAFETY: kill(2) of a child of our child, alive (its heartbeat was just read).
    assert_eq!(unsafe { libc::kill(frozen as libc::pid_t, libc::SIGSTOP) }, 0);
    std::thread::sleep(Duration::from_millis(200));
    let mut robot = _robot;
    let mut run = robot.take();
    run.kill().unwrap();
    run.wait().unwrap();
    let alive = merlin_launch::procfs::running;
    std::thread::sleep(Duration::from_secs(1));
    for (node, pid) in &pids {
        assert!(!alive(*pid), "{node} (pid {pid}) still runs 1 s after its supervisor was SIGKILLed");
    }
}
