//! The process graph for real: `merlin run` starts the real binaries (bridge with the simulated
//! rover, mapping, planning, tracking, and the Zenoh gateway where asked), talking over real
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
struct Guard(Option<Child>);

impl Guard {
    fn take(&mut self) -> Child {
        self.0.take().unwrap()
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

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

#[test]
fn the_robot_reaches_the_goal_on_the_office_scene() {
    let (code, v, stderr) = run("office", &[]);
    assert_reached("office", code, &v, &stderr);
    assert!(stderr.contains("trajectory 1 published"), "{stderr}");
}

#[test]
fn the_robot_reaches_the_goal_on_a_real_map() {
    let (code, v, stderr) =
        run("smoothers", &["--map", "config/maps/nav2/smoothers_world.yaml", "--start", "13.58,1.43,1.57", "--goal", "3.58,13.43,3.14"]);
    assert_reached("smoothers_world", code, &v, &stderr);
}

#[test]
fn an_obstacle_the_map_lacks_is_found_and_driven_around() {
    // the ground truth has a box where the plan on the plain office map drives
    let (code, v, stderr) = run("replan", &["--world", "config/scenes/office-blocked.json"]);
    assert_reached("office-blocked", code, &v, &stderr);
    assert!(stderr.contains("cells found by the range sensor"), "mapping published what the sensor found:\n{stderr}");
    assert!(stderr.contains("collides at"), "planning saw the first trajectory blocked:\n{stderr}");
    assert!(v["replans"].as_u64().unwrap() >= 1);
    assert!(v["plans"].as_u64().unwrap() >= 2, "a second trajectory around the box");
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
    let mut robot = Guard(Some(
        Command::new(common::merlin_bin())
            .current_dir(common::root())
            .args(["run", "--json", "--prefix", &p, "--log-dir", logs.path().to_str().unwrap(), "--time-limit", "150"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    ));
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
        if t > last_cmd && s["v"].as_f64().unwrap() == 0.0 {
            break t;
        }
    };
    let stop_s = (stopped_at - last_cmd) as f64 * 1e-9;
    println!("tracking killed: robot stopped {stop_s:.3} s after the last command (cmd_timeout 0.2 s, bridge cycle 0.01 s)");
    // cmd_timeout + one bridge cycle, and 20 ms for the scheduler of a loaded 2-core machine
    assert!(stop_s <= 0.2 + 0.01 + 0.02, "stopped {stop_s:.3} s after the last command");
    // the supervisor restarts tracking and the robot still reaches the goal
    let out = robot.take().wait_with_output().unwrap();
    let v: Value = serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("tracking: restarted"), "{stderr}");
    assert_reached("after the kill", out.status.code().unwrap_or(-1), &v, &stderr);
}

#[test]
fn the_serial_bridge_drives_the_motor_emulator_and_stops_on_silence() {
    let p = prefix("serial");
    let (emu, lines) = spawn_lines(Command::new(common::bin("merlin-bridge", "merlin-motor-emulator")).args(["--duration", "30"]));
    let dev: Value = serde_json::from_str(&lines.recv_timeout(Duration::from_secs(10)).unwrap()).unwrap();
    let device = dev["device"].as_str().unwrap().to_string();
    let _emu = Guard(Some(emu));
    let _bridge = Guard(Some(
        Command::new(common::bin("merlin-bridge", "merlin-bridge"))
            .args(["--prefix", &p, "--backend", "serial", "--device", &device])
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    ));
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
            &format!("args = [\"--zenoh-listen\", \"tcp/127.0.0.1:{port}\"]"),
        );
    let graph_path = dir.path().join("graph.toml");
    std::fs::write(&graph_path, graph).unwrap();
    let mut launch = Guard(Some(
        Command::new(common::merlin_bin())
            .current_dir(common::root())
            .args(["launch", graph_path.to_str().unwrap(), "--log-dir", dir.path().join("logs").to_str().unwrap()])
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    ));
    // every node of the file says it lives
    let topic = common::bin("merlin-bus", "merlin-topic");
    let mut seen: std::collections::BTreeMap<String, i64> = Default::default();
    let deadline = Instant::now() + Duration::from_secs(60);
    while seen.len() < 5 {
        assert!(Instant::now() < deadline, "heartbeats seen: {seen:?}");
        let hb = Command::new(&topic).args(["--prefix", &p, "echo", "heartbeat", "--count", "50", "--timeout", "5"]).output().unwrap();
        for l in String::from_utf8_lossy(&hb.stdout).lines() {
            let h: Value = serde_json::from_str(l).unwrap();
            seen.insert(h["node"].as_str().unwrap().to_string(), h["pid"].as_i64().unwrap());
        }
    }
    assert_eq!(seen.keys().cloned().collect::<Vec<_>>(), ["bridge", "gateway", "mapping", "planning", "tracking"]);
    // Ctrl-C: every node stops, the supervisor exits 0
    let child = launch.take();
    // SAFETY: kill(2) with SIGINT on the launch process this test started.
    assert_eq!(unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) }, 0);
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for (node, pid) in &seen {
        // SAFETY: signal 0 only asks whether the process exists.
        let alive = unsafe { libc::kill(*pid as libc::pid_t, 0) } == 0;
        assert!(!alive, "{node} (pid {pid}) still runs after merlin launch stopped");
    }
}

#[test]
fn planning_placed_on_zenoh_by_its_arguments_alone_still_drives_the_robot() {
    // planning talks Zenoh only (as on a laptop); the gateway forwards its inputs and imports
    // its trajectories, status and heartbeat
    let port = free_port();
    let (code, v, stderr) = run("zenoh-planning", &["--zenoh-listen", &format!("tcp/127.0.0.1:{port}"), "--planning-over-zenoh"]);
    assert!(stderr.contains("importing trajectory,status,heartbeat"), "{stderr}");
    assert_reached("planning over Zenoh", code, &v, &stderr);
}
