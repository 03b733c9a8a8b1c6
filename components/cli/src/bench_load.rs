//! `merlin bench-load`: the graph under load for a minute, with the recorder and the viewer
//! bridge attached. The real nodes run on the office scene with the simulated rover at a high
//! rate (state and truth at `--sim-rate`), planning publishing its whole tree with samples, the
//! robot driving to the goal and back again for the whole time, and a flood publisher adding
//! status messages at `--flood-rate`. At the end the recording is read back: every publisher's
//! sequence numbers must run without a gap. Reported: messages per topic and lost, peak RSS
//! (VmHWM) per process, the tracking loop's period jitter.

use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use clap::Args;
use merlin_bus::node::Stamper;
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::{DriveCommand, Frame, Goal, Heartbeat, Level, Pose2, Reliability, Status, text, topics};
use merlin_recorder::file::Recording;
use merlin_recorder::gaps::GapTracker;

use crate::graph::{Graph, GraphSettings, NodeSpec, Restart};
use crate::run::node;
use crate::supervisor::Supervisor;

/// Options of `merlin bench-load`.
#[derive(Args, Debug, Clone)]
pub struct BenchLoadArgs {
    /// Seconds of load.
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// The simulated rover's rate [Hz]: state and truth messages per second each.
    #[arg(long, default_value_t = 500.0)]
    pub sim_rate: f64,
    /// Status messages per second of the flood publisher (0: none).
    #[arg(long, default_value_t = 1000.0)]
    pub flood_rate: f64,
    /// Keep the recording, the .rrd and the logs here (default: a temporary directory, removed).
    #[arg(long)]
    pub keep: Option<std::path::PathBuf>,
    /// Write the figures as JSON here.
    #[arg(long)]
    pub json: Option<std::path::PathBuf>,
}

/// Messages of one topic in the recording.
#[derive(Debug, Clone, serde::Serialize)]
struct TopicRow {
    topic: &'static str,
    reliable: bool,
    recorded: u64,
    per_second: f64,
    missing: u64,
}

/// One process's peak memory.
#[derive(Debug, Clone, serde::Serialize)]
struct MemoryRow {
    process: String,
    peak_rss_mb: f64,
}

/// The whole report.
#[derive(Debug, Clone, serde::Serialize)]
struct Report {
    seconds: f64,
    sim_rate: f64,
    flood_rate: f64,
    goals_reached: u32,
    topics: Vec<TopicRow>,
    missing_reliable: u64,
    missing_best_effort: u64,
    memory: Vec<MemoryRow>,
    drive_commands: usize,
    jitter_median_ms: f64,
    jitter_p99_ms: f64,
    jitter_max_ms: f64,
    recording_mb: f64,
    rrd_mb: f64,
}

/// Peak resident memory of process `pid` [MB] (VmHWM).
fn peak_rss_mb(pid: u32) -> Option<f64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kb: f64 = s.lines().find(|l| l.starts_with("VmHWM:"))?.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Publishes status messages at `rate` until `stop` (the flood).
fn flood(args: NodeArgs, rate: f64, stop: Arc<AtomicBool>) -> Result<()> {
    let node = Node::start("load", &args)?;
    let publ = node.bus.publisher::<Status>(&topics::STATUS)?;
    let mut stamp = Stamper::default();
    let period = Duration::from_secs_f64(1.0 / rate);
    let mut next = Instant::now();
    while !stop.load(Ordering::SeqCst) {
        publ.publish(&Status { header: stamp.next(Frame::Map), node: text("load"), level: Level::Ok, code: 1, reason: text("load") })?;
        next += period;
        if let Some(d) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
    }
    Ok(())
}

fn table(r: &Report) {
    println!(
        "merlin bench-load: {:.0} s, sim at {} Hz, status flood at {} Hz, goals reached {}",
        r.seconds, r.sim_rate, r.flood_rate, r.goals_reached
    );
    println!("| topic | QoS | recorded | per second | lost |");
    println!("|---|---|---|---|---|");
    for t in &r.topics {
        let qos = if t.reliable { "reliable" } else { "best effort" };
        println!("| `{}` | {qos} | {} | {:.1} | {} |", t.topic, t.recorded, t.per_second, t.missing);
    }
    println!("lost: {} on reliable topics, {} on best-effort topics", r.missing_reliable, r.missing_best_effort);
    println!("| process | peak RSS [MB] |");
    println!("|---|---|");
    for m in &r.memory {
        println!("| {} | {:.1} |", m.process, m.peak_rss_mb);
    }
    println!(
        "tracking period jitter |T - 20 ms| over {} commands: median {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        r.drive_commands, r.jitter_median_ms, r.jitter_p99_ms, r.jitter_max_ms
    );
    println!("recording {:.1} MB, .rrd {:.1} MB", r.recording_mb, r.rrd_mb);
}

/// A running graph on the office scene whose robot drives to the goal and back to the start,
/// again and again, while its drive commands are collected.
pub(crate) struct Live {
    /// The supervisor of the graph's processes.
    pub sup: Supervisor,
    /// The nodes' names.
    pub names: Vec<String>,
    /// Goals reached so far.
    pub reached: u32,
    watcher: Node,
    heartbeats: merlin_bus::Sub<Heartbeat>,
    statuses: merlin_bus::Sub<Status>,
    drives: merlin_bus::Sub<DriveCommand>,
    goals: merlin_bus::Pub<Goal>,
    goal_stamp: Stamper,
    logs: std::path::PathBuf,
    started: bool,
}

impl Live {
    /// Starts `nodes` on prefix `prefix` (logs under `dir/logs`) and waits for every heartbeat.
    pub fn start(nodes: Vec<NodeSpec>, prefix: &str, dir: &Path, watcher_name: &str) -> Result<Self> {
        let names: Vec<String> = nodes.iter().map(|n| n.name.clone()).collect();
        let graph = Graph { graph: GraphSettings { prefix: prefix.into(), robot: "merlin".into(), stop_timeout: 60.0 }, nodes };
        let watcher = Node::start(watcher_name, &NodeArgs::local(prefix, "merlin"))?;
        let mut live = Self {
            heartbeats: watcher.bus.subscriber(&topics::HEARTBEAT)?,
            statuses: watcher.bus.subscriber(&topics::STATUS)?,
            drives: watcher.bus.subscriber(&topics::DRIVE)?,
            goals: watcher.bus.publisher(&topics::GOAL)?,
            sup: Supervisor::start(graph, "robot", &dir.join("logs"))?.0,
            watcher,
            names,
            reached: 0,
            goal_stamp: Stamper::default(),
            logs: dir.join("logs"),
            started: false,
        };
        let mut up: Vec<String> = Vec::new();
        let t_up = Instant::now();
        while !live.names.iter().all(|n| up.contains(n)) {
            if t_up.elapsed() > Duration::from_secs(60) {
                return Err(anyhow!("nodes up after 60 s: {up:?} of {:?} (logs in {})", live.names, live.logs.display()));
            }
            for hb in live.heartbeats.drain().0 {
                live.sup.heartbeat(hb.pid);
                if !up.contains(&hb.node.to_string()) {
                    up.push(hb.node.to_string());
                }
            }
            live.check()?;
            live.watcher.tick();
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(live)
    }

    fn check(&mut self) -> Result<()> {
        let events = self.sup.poll();
        match events.iter().find(|e| !matches!(e, crate::supervisor::Event::Started { .. })) {
            Some(e) => Err(anyhow!("a node failed: {e:?} (logs in {})", self.logs.display())),
            None => Ok(()),
        }
    }

    fn send_goal(&mut self) -> Result<()> {
        let ends = [Pose2 { x: 11.2, y: 15.2, theta: 0.0 }, Pose2 { x: 1.5, y: 2.2, theta: 0.0 }];
        let g = Goal {
            header: self.goal_stamp.next(Frame::Map),
            pose: ends[self.reached as usize % 2],
            pos_tol: 0.5,
            yaw_tol: 0.785,
            heading_free: false,
        };
        Ok(self.goals.publish(&g)?)
    }

    /// Drives on for `seconds`; returns the stamps of the drive commands sent meanwhile [ns].
    pub fn drive_for(&mut self, seconds: f64) -> Result<Vec<u64>> {
        if !self.started {
            self.started = true;
            self.send_goal()?;
        }
        let mut stamps = Vec::new();
        let t0 = Instant::now();
        while t0.elapsed().as_secs_f64() < seconds {
            self.watcher.tick();
            self.goals.serve()?;
            for hb in self.heartbeats.drain().0 {
                self.sup.heartbeat(hb.pid);
            }
            self.check()?;
            for st in self.statuses.drain().0 {
                if st.node == "tracking" && st.code == 2 {
                    self.reached += 1;
                    self.send_goal()?;
                }
            }
            stamps.extend(self.drives.drain().0.iter().map(|d| d.header.stamp_ns));
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(stamps)
    }
}

/// Period jitter |T - 20 ms| of the tracking loop [ms], sorted, from its drive command stamps.
pub(crate) fn jitter_ms(stamps: &mut [u64]) -> Vec<f64> {
    stamps.sort_unstable();
    let mut j: Vec<f64> = stamps.windows(2).map(|w| ((w[1] - w[0]) as f64 - 20e6).abs() / 1e6).collect();
    j.sort_by(f64::total_cmp);
    j
}

/// The median, p99 and largest of sorted values.
pub(crate) fn spread(sorted: &[f64]) -> (f64, f64, f64) {
    if sorted.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    (quantile(sorted, 0.5), quantile(sorted, 0.99), sorted[sorted.len() - 1])
}

/// Runs `merlin bench-load`.
pub fn run_bench_load(a: &BenchLoadArgs) -> Result<ExitCode> {
    if !(a.seconds.is_finite() && a.seconds >= 5.0) {
        return Err(anyhow!("--seconds: at least 5, got {}", a.seconds));
    }
    if !(a.sim_rate.is_finite() && a.sim_rate >= 100.0) {
        return Err(anyhow!("--sim-rate: at least 100 [Hz], got {}", a.sim_rate));
    }
    if !(a.flood_rate.is_finite() && (0.0..=20_000.0).contains(&a.flood_rate)) {
        return Err(anyhow!("--flood-rate: 0 to 20000 [Hz], got {}", a.flood_rate));
    }
    let dir = a.keep.clone().unwrap_or_else(|| std::env::temp_dir().join(format!("merlin-bench-load-{}", std::process::id())));
    std::fs::create_dir_all(&dir).map_err(|e| anyhow!("{}: {e}", dir.display()))?;
    let office = dir.join("office.json");
    std::fs::write(&office, crate::run::OFFICE)?;
    let sim = dir.join("sim.toml");
    let sim_toml = include_str!("../../../config/nodes/sim.toml").replace("rate_hz = 100.0", &format!("rate_hz = {:.1}", a.sim_rate));
    std::fs::write(&sim, sim_toml)?;
    let (mcap, rrd) = (dir.join("load.mcap"), dir.join("load.rrd"));
    let s = |p: &Path| p.display().to_string();
    let prefix = format!("bench-load-{}", std::process::id());
    let nodes: Vec<NodeSpec> = vec![
        node("recorder", "merlin-record", vec![s(&mcap)], Restart::Never),
        node("viz", "merlin-viz", vec!["--save-rrd".into(), s(&rrd)], Restart::Never),
        node("bridge", "merlin-bridge", vec!["--world".into(), s(&office), "--sim-config".into(), s(&sim)], Restart::Never),
        node("mapping", "merlin-mapping", vec!["--map".into(), s(&office), "--fuse-scans".into()], Restart::Never),
        node("planning", "merlin-planning", vec!["--tree".into(), "samples".into()], Restart::Never),
        node("tracking", "merlin-tracking", vec![], Restart::Never),
    ];
    let mut live = Live::start(nodes, &prefix, &dir, "bench-load")?;
    let stop = Arc::new(AtomicBool::new(false));
    let flooder = (a.flood_rate > 0.0).then(|| {
        let (args, rate, stop) = (NodeArgs::local(&prefix, "merlin"), a.flood_rate, stop.clone());
        std::thread::spawn(move || flood(args, rate, stop))
    });
    let mut drive_stamps = live.drive_for(a.seconds)?;
    stop.store(true, Ordering::SeqCst);
    if let Some(f) = flooder {
        f.join().map_err(|_| anyhow!("the flood publisher panicked"))??;
    }
    let mut memory: Vec<MemoryRow> = live
        .names
        .iter()
        .filter_map(|n| live.sup.pid(n).and_then(peak_rss_mb).map(|mb| MemoryRow { process: n.clone(), peak_rss_mb: mb }))
        .collect();
    memory.push(MemoryRow {
        process: "merlin bench-load (watcher and flood)".into(),
        peak_rss_mb: peak_rss_mb(std::process::id()).unwrap_or(0.0),
    });
    let reached = live.reached;
    // SIGTERM: the recorder writes out its queue, the viewer bridge its .rrd
    live.sup.stop();
    let recording = Recording::open(&mcap)?;
    let mut gaps = GapTracker::default();
    let mut topics_seen: Vec<TopicRow> = Vec::new();
    for m in &recording.messages {
        let publisher = m.message.node().unwrap_or_else(|| m.topic.name.to_string());
        let missing = gaps.see(m.topic.name, &publisher, m.message.header().seq).map_or(0, |g| g.missing);
        match topics_seen.iter_mut().find(|t| t.topic == m.topic.name) {
            Some(t) => {
                t.recorded += 1;
                t.missing += missing;
            }
            None => topics_seen.push(TopicRow {
                topic: m.topic.name,
                reliable: m.topic.qos.reliability == Reliability::Reliable,
                recorded: 1,
                per_second: 0.0,
                missing,
            }),
        }
    }
    for t in &mut topics_seen {
        t.per_second = t.recorded as f64 / a.seconds;
    }
    topics_seen.sort_by_key(|t| std::cmp::Reverse(t.recorded));
    let jitter = jitter_ms(&mut drive_stamps);
    if jitter.len() < 10 {
        return Err(anyhow!("only {} drive commands in {} s", drive_stamps.len(), a.seconds));
    }
    let (median, p99, max) = spread(&jitter);
    let mb = |p: &Path| std::fs::metadata(p).map_or(0.0, |m| m.len() as f64 / 1e6);
    let report = Report {
        seconds: a.seconds,
        sim_rate: a.sim_rate,
        flood_rate: a.flood_rate,
        goals_reached: reached,
        missing_reliable: topics_seen.iter().filter(|t| t.reliable).map(|t| t.missing).sum(),
        missing_best_effort: topics_seen.iter().filter(|t| !t.reliable).map(|t| t.missing).sum(),
        topics: topics_seen,
        memory,
        drive_commands: drive_stamps.len(),
        jitter_median_ms: median,
        jitter_p99_ms: p99,
        jitter_max_ms: max,
        recording_mb: mb(&mcap),
        rrd_mb: mb(&rrd),
    };
    if a.keep.is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    }
    table(&report);
    if let Some(p) = &a.json {
        std::fs::write(p, serde_json::to_string_pretty(&report)?).map_err(|e| anyhow!("{}: {e}", p.display()))?;
    }
    Ok(if report.missing_reliable == 0 { ExitCode::SUCCESS } else { ExitCode::from(2) })
}
