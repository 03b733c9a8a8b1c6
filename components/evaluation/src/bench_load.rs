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
use merlin_interfaces::{Frame, Level, Reliability, Status, text, topics};
use merlin_recorder::file::Recording;
use merlin_recorder::gaps::GapTracker;

use merlin_launch::graph::{NodeSpec, Restart, observers};

use crate::live::{Live, jitter_ms, office_graph};
use crate::stats::Spread;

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
    let sim = dir.join("sim.toml");
    let sim_toml = merlin_presets::SIM.1.replace("rate_hz = 100.0", &format!("rate_hz = {:.1}", a.sim_rate));
    std::fs::write(&sim, sim_toml)?;
    let (mcap, rrd) = (dir.join("load.mcap"), dir.join("load.rrd"));
    let prefix = format!("bench-load-{}", std::process::id());
    let mut graph = office_graph(&dir, &prefix)?;
    graph.node_mut("bridge")?.set("--sim-config", sim.display());
    graph.node_mut("planning")?.set("--tree", "samples");
    let viz = ["--save-rrd".to_string(), rrd.display().to_string()];
    graph
        .nodes
        .splice(0..0, observers(Some(&viz), Some(&mcap), &prefix, &[]).into_iter().map(|n| NodeSpec { restart: Restart::Never, ..n }));
    let mut live = Live::start(graph, &dir, "bench-load")?;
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
    let Spread { median, p99, max } = Spread::of(&jitter);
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
