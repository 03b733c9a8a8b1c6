//! Recording, replay and the Rerun picture, on the real binaries: a run recorded to MCAP (read
//! back with the `mcap` crate, every message, no sequence gap) and drawn to an `.rrd` that the
//! Rerun CLI of the matching version verifies; the recording replayed with a live planner in
//! place of the recorded one, which reproduces the recorded trajectories bit for bit; a real
//! headless Rerun viewer that a run streams to, whose screenshot shows the map and the robot;
//! and the recorder under load losing nothing. Each test has its own prefix, port and folder.

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use merlin_bus::any::AnyMessage;
use merlin_bus::node::Stamper;
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::*;
use merlin_recorder::file::Recording;
use merlin_recorder::gaps::GapTracker;

fn prefix(test: &str) -> String {
    format!("test-rec-{test}-{}", std::process::id())
}

/// A child in its own process group, stopped with the whole group on drop (a failing test
/// leaves nothing running; the `rerun` command from PyPI is a Python launcher with the viewer as
/// its child, so the group, not the launcher alone, must go).
struct Guard(Option<Child>);

impl Guard {
    fn spawn(cmd: &mut Command) -> Self {
        use std::os::unix::process::CommandExt;
        Self(Some(cmd.process_group(0).spawn().expect("spawn")))
    }

    /// SIGTERM to the group (SIGKILL after 120 s: a recorder writes out its queue first), then
    /// the exit status.
    fn stop(&mut self) -> std::process::ExitStatus {
        let mut c = self.0.take().expect("running");
        unsafe { libc::kill(-(c.id() as i32), libc::SIGTERM) };
        let t0 = Instant::now();
        while c.try_wait().expect("wait").is_none() {
            if t0.elapsed() > Duration::from_secs(120) {
                unsafe { libc::kill(-(c.id() as i32), libc::SIGKILL) };
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        c.wait().expect("wait")
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            unsafe { libc::kill(-(c.id() as i32), libc::SIGKILL) };
            let _ = c.wait();
        }
    }
}

/// The `rerun` CLI of the pinned version (from `pip install rerun-sdk==0.36.3`, as `.ci/run` does).
fn rerun() -> Command {
    let version = Command::new("rerun").arg("--version").output().expect("the rerun CLI: pip install rerun-sdk==0.36.3");
    let v = String::from_utf8_lossy(&version.stdout);
    assert!(v.contains("0.36.3"), "rerun CLI 0.36.3 expected (the SDK's version), got {v}");
    Command::new("rerun")
}

fn scratch_env<'a>(cmd: &'a mut Command, dir: &Path) -> &'a mut Command {
    cmd.env("XDG_CONFIG_HOME", dir.join("xdg")).env("XDG_DATA_HOME", dir.join("xdg")).env("RERUN_ANALYTICS", "0")
}

/// The entity paths an `.rrd` holds, from `rerun rrd stats`.
fn rrd_entities(rrd: &Path, dir: &Path) -> Vec<String> {
    let out = scratch_env(rerun().args(["rrd", "stats"]).arg(rrd), dir).output().unwrap();
    assert!(out.status.success(), "rerun rrd stats {}: {}", rrd.display(), String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    text.lines().filter_map(|l| l.trim().strip_prefix('/')).map(|l| format!("/{}", l.split(':').next().unwrap_or(""))).collect()
}

/// Rerun's own check of `rrd`, and the entities every run draws (and, `localised`, those of a
/// graph with the localisation: the correction as map → odom, the particles, the odometry).
fn verify_rrd(rrd: &Path, dir: &Path, localised: bool) {
    let out = scratch_env(rerun().args(["rrd", "verify"]).arg(rrd), dir).output().unwrap();
    assert!(
        out.status.success(),
        "rerun rrd verify {}: {}{}",
        rrd.display(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let entities = rrd_entities(rrd, dir);
    let of_localisation = ["/world/map/odom", "/world/map/odom/odometry", "/world/map/particles", "/world/map/estimate"];
    for e in [
        "/world/map",
        "/world/map/tree/edges/0000",
        "/world/map/trajectory",
        "/world/map/driven",
        "/world/map/odom/base_link",
        "/world/map/odom/base_link/footprint",
        "/world/map/odom/base_link/scan",
        "/world/map/goal/pose",
        "/plots/speed/measured",
        "/plots/speed/command",
        "/plots/error/cross_track",
        "/log/planning",
    ]
    .iter()
    .chain(of_localisation.iter().filter(|_| localised))
    {
        assert!(entities.iter().any(|x| x == e), "{}: no entity {e} among {entities:?}", rrd.display());
    }
}

/// No gap in any publisher's sequence numbers, in the file's order.
fn assert_no_gaps(r: &Recording, file: &Path) {
    let mut t = GapTracker::default();
    for m in &r.messages {
        let publisher = m.message.node().unwrap_or_else(|| m.topic.name.to_string());
        let g = t.see(m.topic.name, &publisher, m.message.header().seq);
        assert!(g.is_none(), "{}: {g:?}", file.display());
    }
}

fn trajectories(r: &Recording) -> Vec<Trajectory> {
    r.of(&topics::TRAJECTORY)
        .filter_map(|m| match m {
            AnyMessage::Trajectory(t) => Some(t.clone()),
            _ => None,
        })
        .collect()
}

#[test]
fn a_run_is_recorded_drawn_and_replayed_with_a_live_planner_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let (mcap, rrd) = (dir.path().join("run.mcap"), dir.path().join("run.rrd"));
    let p = prefix("run");
    let out = common::merlin(&[
        "run",
        "--json",
        "--map",
        "config/scenes/office.json",
        "--world",
        "config/scenes/office-blocked.json",
        // facing south-east, the box lies outside the sensor's 180 degrees until the robot has
        // turned on its way: the first plan is made before the box is on the map, so a hold and
        // a replan follow however slow the machine (facing east, a loaded machine's first search
        // could end after the box was mapped, and its result was dropped unpublished)
        "--start",
        "1.5,2.2,-1.0",
        "--prefix",
        &p,
        "--log-dir",
        dir.path().to_str().unwrap(),
        "--record",
        mcap.to_str().unwrap(),
        "--save-rrd",
        rrd.to_str().unwrap(),
        // a budget the successful searches here stay well within even on a loaded machine (a
        // search cut by its wall-clock budget depends on the load, and could not be reproduced);
        // the guided replan around the box fails either way, then the unguided retry succeeds
        "--plan-time-limit",
        "8",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "merlin run: {}\n{stderr}", String::from_utf8_lossy(&out.stdout));

    // the MCAP file: every topic, no gap, the metadata
    let r = Recording::open(&mcap).unwrap();
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for m in &r.messages {
        *counts.entry(m.topic.name).or_default() += 1;
    }
    println!("recorded {} messages: {counts:?}", r.messages.len());
    for t in ["map", "map_update", "state", "truth", "scan", "goal", "trajectory", "plan_tree", "drive", "status", "heartbeat"] {
        assert!(counts.get(t).is_some_and(|&n| n > 0), "{t} not recorded: {counts:?}");
    }
    assert_no_gaps(&r, &mcap);
    let recorder_log = std::fs::read_to_string(dir.path().join("recorder.log")).unwrap();
    assert!(recorder_log.contains(" 0 missing in 0 gaps"), "the recorder's own count: {recorder_log}");
    assert!(!r.metadata["git_commit"].is_empty() && r.metadata["robot_id"] == "merlin", "{:?}", r.metadata);
    let config: serde_json::Value = serde_json::from_str(&r.metadata["config"]).expect("the effective configuration, as JSON");
    assert_eq!(config["planner"]["name"], "default");

    // the Rerun file, read by Rerun's own tools; and the same picture made offline from the MCAP
    verify_rrd(&rrd, dir.path(), true);
    let offline = dir.path().join("offline.rrd");
    let out = common::merlin(&["viz", mcap.to_str().unwrap(), "--save", offline.to_str().unwrap()]);
    assert!(out.status.success(), "merlin viz: {}", String::from_utf8_lossy(&out.stderr));
    verify_rrd(&offline, dir.path(), true);

    // replay with planning replaced by a live planner with the recorded arguments (same seed and preset)
    let recorded = trajectories(&r);
    assert!(recorded.len() >= 3, "a plan, a hold for the box, a replan: {}", recorded.len());
    let p2 = prefix("replay");
    let planning_args: Vec<String> = config["planning"].as_array().unwrap().iter().map(|v| v.as_str().unwrap().to_string()).collect();
    let logs = |n: &str| std::fs::File::create(dir.path().join(n)).unwrap();
    let mut planner = Guard::spawn(
        Command::new(common::bin("merlin-planning", "merlin-planning"))
            .args(&planning_args)
            .args(["--prefix", &p2])
            .stderr(logs("live-planning.log")),
    );
    let again = dir.path().join("replayed.mcap");
    let mut recorder = Guard::spawn(
        Command::new(common::bin("merlin-recorder", "merlin-record"))
            .arg(&again)
            .args(["--topics", "trajectory,plan_tree,status", "--prefix", &p2])
            .stderr(logs("replay-recorder.log")),
    );
    let out = Command::new(common::merlin_bin())
        .args(["replay", mcap.to_str().unwrap(), "--replace", "planning", "--prefix", &p2])
        .stdout(Stdio::null())
        .output()
        .unwrap();
    assert!(out.status.success(), "merlin replay: {}", String::from_utf8_lossy(&out.stderr));
    std::thread::sleep(Duration::from_millis(500));
    assert!(recorder.stop().success());
    planner.stop();
    let replayed = Recording::open(&again).unwrap();
    let planning_lines = |r: &Recording| -> Vec<String> {
        r.of(&topics::STATUS)
            .filter_map(|m| match m {
                AnyMessage::Status(s) if s.node == "planning" => Some(s.reason.to_string()),
                _ => None,
            })
            .collect()
    };
    println!("recorded planning:\n  {}", planning_lines(&r).join("\n  "));
    println!("live planning on the replay:\n  {}", planning_lines(&replayed).join("\n  "));
    let live = trajectories(&replayed);
    println!("recorded {} trajectories, the live planner on the replay published {}", recorded.len(), live.len());
    assert_eq!(live.len(), recorded.len(), "as many trajectories");
    for (a, b) in recorded.iter().zip(&live) {
        assert_eq!((a.info.plan_id, a.info.seed, a.info.goal), (b.info.plan_id, b.info.seed, b.info.goal));
        let bits = |t: &Trajectory| -> Vec<[u64; 7]> {
            t.points.iter().map(|p| [p.t, p.x, p.y, p.theta, p.phi, p.v, p.vs].map(f64::to_bits)).collect()
        };
        assert_eq!(bits(a), bits(b), "plan {}: the same points, bit for bit", a.info.plan_id);
    }
}

/// Starts a real headless Rerun viewer on loopback port `port`.
fn headless_viewer(port: u16, dir: &Path) -> Guard {
    let g = Guard::spawn(
        scratch_env(&mut rerun(), dir)
            .args(["--headless", "--bind", "127.0.0.1", "--port", &port.to_string(), "--hide-welcome-screen", "--window-size", "1400x900"])
            .stdout(std::fs::File::create(dir.join("viewer.log")).unwrap())
            .stderr(std::fs::File::create(dir.join("viewer.err")).unwrap()),
    );
    let t0 = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(t0.elapsed() < Duration::from_secs(60), "the viewer did not listen on {port}");
        std::thread::sleep(Duration::from_millis(100));
    }
    g
}

/// An RGB(A) picture.
struct Picture {
    px: Vec<u8>,
    channels: usize,
    width: usize,
    height: usize,
}

impl Picture {
    fn read(path: &Path) -> Self {
        let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut px = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut px).unwrap();
        Self { px, channels: info.color_type.samples(), width: info.width as usize, height: info.height as usize }
    }

    fn is(&self, x: usize, y: usize, rgb: [u8; 3], tol: u8) -> bool {
        let p = &self.px[(y * self.width + x) * self.channels..];
        (0..3).all(|i| p[i].abs_diff(rgb[i]) <= tol)
    }

    /// The bounding box (x0, y0, x1, y1), within `region`, of the rows and columns that have at
    /// least `min` pixels of colour `rgb` (stray pixels of the same colour elsewhere do not count).
    fn bbox(&self, region: (usize, usize, usize, usize), rgb: [u8; 3], tol: u8, min: usize) -> Option<(usize, usize, usize, usize)> {
        let (x0, y0, x1, y1) = region;
        let rows: Vec<usize> = (y0..=y1).filter(|&y| (x0..=x1).filter(|&x| self.is(x, y, rgb, tol)).count() >= min).collect();
        let cols: Vec<usize> = (x0..=x1).filter(|&x| (y0..=y1).filter(|&y| self.is(x, y, rgb, tol)).count() >= min).collect();
        Some((*cols.first()?, *rows.first()?, *cols.last()?, *rows.last()?))
    }

    /// Pixels of colour `rgb` inside `bbox`.
    fn count(&self, bbox: (usize, usize, usize, usize), rgb: [u8; 3], tol: u8) -> usize {
        let (x0, y0, x1, y1) = bbox;
        (y0..=y1).flat_map(|y| (x0..=x1).map(move |x| (x, y))).filter(|&(x, y)| self.is(x, y, rgb, tol)).count()
    }
}

#[test]
fn a_remote_viewer_shows_the_map_and_the_robot() {
    let dir = tempfile::tempdir().unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let mut viewer = headless_viewer(port, dir.path());
    let addr = format!("127.0.0.1:{port}");
    let p = prefix("viewer");
    let out = common::merlin(&["run", "--json", "--prefix", &p, "--log-dir", dir.path().to_str().unwrap(), "--rerun-connect", &addr]);
    assert!(out.status.success(), "merlin run: {}", String::from_utf8_lossy(&out.stderr));
    let shot = dir.path().join("viewer.png");
    let script = format!(
        "import rerun as rr, time\nc = rr.experimental.ViewerClient('rerun+http://{addr}/proxy')\ntime.sleep(2)\nc.save_screenshot({:?})\n",
        shot.display().to_string()
    );
    let out = scratch_env(&mut Command::new("python3"), dir.path()).args(["-c", &script]).output().unwrap();
    assert!(out.status.success(), "screenshot: {}", String::from_utf8_lossy(&out.stderr));
    viewer.stop();

    // the map's free cells are white in the viewer's ROS colours and its walls black; the driven
    // path and the robot magenta, the trajectory green (merlin_viz::painter)
    let pic = Picture::read(&shot);
    assert!(pic.width >= 1000 && pic.height >= 600, "the viewer's window size");
    // the map view: the left two thirds of the window, below the viewer's top bar (the blueprint)
    let view = (0, 60, pic.width * 2 / 3 - 10, pic.height - 60);
    let map = pic.bbox(view, [255, 255, 255], 6, 20).expect("no white map pixels: the picture shows no map");
    let area = (map.2 - map.0 + 1) * (map.3 - map.1 + 1);
    let (white, black) = (pic.count(map, [255, 255, 255], 6), pic.count(map, [0, 0, 0], 6));
    let (magenta, green) = (pic.count(map, [230, 30, 200], 40), pic.count(map, [40, 200, 80], 40));
    println!(
        "viewer screenshot {}x{}: map region {map:?} ({area} px): free {white} px, walls {black} px, robot/path {magenta} px, trajectory {green} px",
        pic.width, pic.height
    );
    assert!(area > pic.width * pic.height / 10, "the map fills a good part of the picture: {area} px");
    assert!(white > area / 5, "the map's free space: {white} of {area}");
    assert!(black > area / 100, "the map's walls: {black} of {area}");
    // the driven path lies under the trajectory's green line wherever the tracker holds it, so what
    // shows is the robot and where the two part: 26-62 px in the runs seen
    assert!(magenta > 10, "the robot and its driven path are drawn on the map: {magenta}");
    assert!(green > 30, "the trajectory is drawn on the map: {green}");
    let keep = common::root().join("logs/latest");
    std::fs::create_dir_all(&keep).unwrap();
    std::fs::copy(&shot, keep.join("viewer.png")).unwrap();
}

#[test]
fn the_shipped_recording_reads_back_and_draws() {
    let dir = tempfile::tempdir().unwrap();
    let file = common::root().join("logs/office-run.mcap");
    let r = Recording::open(&file).unwrap();
    assert_no_gaps(&r, &file);
    assert!(trajectories(&r).len() == 1 && r.of(&topics::STATE).count() > 1000, "a whole run: {} messages", r.messages.len());
    let rrd = dir.path().join("office.rrd");
    let out = common::merlin(&["viz", file.to_str().unwrap(), "--save", rrd.to_str().unwrap()]);
    assert!(out.status.success(), "merlin viz: {}", String::from_utf8_lossy(&out.stderr));
    // recorded before the localisation node: the simulator's pose on `state`
    verify_rrd(&rrd, dir.path(), false);
}

#[test]
fn the_recorder_loses_nothing_under_load() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("load.mcap");
    let p = prefix("load");
    let mut recorder = Guard::spawn(
        Command::new(common::bin("merlin-recorder", "merlin-record"))
            .arg(&file)
            .args(["--prefix", &p])
            .stderr(std::fs::File::create(dir.path().join("recorder.log")).unwrap()),
    );
    let node = Node::start("load", &NodeArgs::local(&p, "merlin")).unwrap();
    let mut hbs = node.bus.subscriber::<Heartbeat>(&topics::HEARTBEAT).unwrap();
    let t0 = Instant::now();
    while !hbs.drain().0.iter().any(|h| h.node == "recorder") {
        assert!(t0.elapsed() < Duration::from_secs(20), "no heartbeat from the recorder");
        std::thread::sleep(Duration::from_millis(20));
    }
    let bus = &node.bus;
    let state = bus.publisher::<VehicleState>(&topics::STATE).unwrap();
    let truth = bus.publisher::<VehicleState>(&topics::TRUTH).unwrap();
    let drive = bus.publisher::<DriveCommand>(&topics::DRIVE).unwrap();
    let status = bus.publisher::<Status>(&topics::STATUS).unwrap();
    let scan = bus.publisher::<Scan>(&topics::SCAN).unwrap();
    let grid = bus.publisher::<Grid>(&topics::MAP_UPDATE).unwrap();
    let traj = bus.publisher::<Trajectory>(&topics::TRAJECTORY).unwrap();
    let tree = bus.publisher::<PlanTree>(&topics::PLAN_TREE).unwrap();
    let goal = bus.publisher::<Goal>(&topics::GOAL).unwrap();
    let mut st: Vec<Stamper> = (0..9).map(|_| Stamper::default()).collect();
    // 3 s: state, truth, drive and status at 1 kHz (10x and 20x the graph's rates), scans at
    // 200 Hz, 1 MiB map updates, 8192-point trajectories and 4096-edge trees at 20 Hz
    let ticks = 3000;
    let start = Instant::now();
    for i in 0..ticks {
        let h = |k: usize, st: &mut Vec<Stamper>| st[k].next(Frame::Map);
        let s = VehicleState { header: h(0, &mut st), v: 0.5, ..Default::default() };
        state.publish(&s).unwrap();
        truth.publish(&VehicleState { header: h(1, &mut st), ..s }).unwrap();
        drive.publish(&DriveCommand { header: h(2, &mut st), speed: 0.5, steer: 0.1 }).unwrap();
        status.publish(&Status { header: h(3, &mut st), node: text("load"), level: Level::Ok, code: 1, reason: text("load") }).unwrap();
        if i % 5 == 0 {
            let info = ScanHeader { header: h(4, &mut st), angle_min: -1.5, angle_increment: 0.003, range_min: 0.05, range_max: 8.0 };
            scan.publish(&Scan { info, ranges: vec![2.0; 1024] }).unwrap();
        }
        if i % 50 == 0 {
            let info = GridHeader { header: h(5, &mut st), width: 1024, height: 1024, resolution: 0.05, origin: Pose2::default() };
            grid.publish(&Grid { info, cells: vec![(i % 100) as i8; 1 << 20] }).unwrap();
            let info = TrajectoryHeader { header: h(6, &mut st), plan_id: i, ..Default::default() };
            traj.publish(&Trajectory { info, points: vec![TrajectoryPoint { v: 0.5, ..Default::default() }; 8192] }).unwrap();
            let info = PlanTreeHeader { header: h(7, &mut st), plan_id: i, iterations: 4096, edges_total: 4096, with_samples: true };
            tree.publish(&PlanTree { info, edges: vec![TreeEdge::default(); 4096] }).unwrap();
        }
        if i % 100 == 0 {
            goal.publish(&Goal { header: h(8, &mut st), pos_tol: 0.5, yaw_tol: 0.5, ..Default::default() }).unwrap();
        }
        let next = start + Duration::from_micros(1000 * (i + 1));
        if let Some(d) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
    }
    let took = start.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_millis(500));
    assert!(recorder.stop().success(), "the recorder exits cleanly on SIGTERM");
    let r = Recording::open(&file).unwrap();
    let n = |t: &Topic| r.messages.iter().filter(|m| m.topic.name == t.name && m.message.node().is_none_or(|n| n == "load")).count() as u64;
    let want = [
        (topics::STATE, ticks),
        (topics::TRUTH, ticks),
        (topics::DRIVE, ticks),
        (topics::STATUS, ticks),
        (topics::SCAN, ticks / 5),
        (topics::MAP_UPDATE, ticks / 50),
        (topics::TRAJECTORY, ticks / 50),
        (topics::PLAN_TREE, ticks / 50),
        (topics::GOAL, ticks / 100),
    ];
    let bytes = std::fs::metadata(&file).unwrap().len();
    println!(
        "load: {} messages published in {took:.2} s, {} recorded, file {:.1} MB",
        want.iter().map(|w| w.1).sum::<u64>(),
        r.messages.len(),
        bytes as f64 / 1e6
    );
    for (t, count) in want {
        assert_eq!(n(&t), count, "{}: every message recorded", t.name);
    }
    assert_no_gaps(&r, &file);
    let log = std::fs::read_to_string(dir.path().join("recorder.log")).unwrap();
    assert!(log.contains(" 0 missing in 0 gaps"), "{log}");
}
