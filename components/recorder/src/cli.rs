//! The recorder and the replayer as programs (`merlin-record`, `merlin record`, `merlin
//! replay`): their options and loops, shared by the node binary and the `merlin` command.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::{Heartbeat, Level, RecorderStatus, Topic, topics};

use crate::file::Recording;
use crate::record::{RecordReport, Recorder};
use crate::replay::{ReplayOptions, Replayer};

/// Options of the recorder.
#[derive(clap::Args, Debug, Clone)]
pub struct RecordArgs {
    /// The MCAP file to write.
    pub file: PathBuf,
    /// Topics to record, comma-separated (default: all).
    #[arg(long, value_delimiter = ',')]
    pub topics: Vec<String>,
    /// Metadata KEY=VALUE written into the file (repeatable).
    #[arg(long)]
    pub meta: Vec<String>,
    /// Metadata KEY=PATH: the file's contents under KEY, e.g. the effective configuration (repeatable).
    #[arg(long)]
    pub meta_file: Vec<String>,
    /// Stop after this long [s] (default: until SIGINT/SIGTERM).
    #[arg(long)]
    pub duration: Option<f64>,
    /// The bus to record.
    #[command(flatten)]
    pub node: NodeArgs,
}

fn key_value(option: &str, s: &str) -> Result<(String, String)> {
    let (k, v) = s.split_once('=').ok_or_else(|| anyhow!("{option} {s:?}: expected KEY=VALUE"))?;
    if k.is_empty() {
        bail!("{option} {s:?}: empty key");
    }
    Ok((k.to_string(), v.to_string()))
}

/// The metadata a recording starts with: robot id, git commit, version, start time, command
/// line, and what `--meta`/`--meta-file` add.
pub fn metadata(a: &RecordArgs) -> Result<BTreeMap<String, String>> {
    let mut m = BTreeMap::from([
        ("robot_id".to_string(), a.node.robot_id.clone()),
        ("prefix".to_string(), a.node.prefix.clone()),
        ("transport".to_string(), a.node.transport.clone()),
        ("git_commit".to_string(), crate::GIT_COMMIT.to_string()),
        ("merlin_version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
        ("started_unix_ns".to_string(), merlin_bus::node::now_ns().to_string()),
        ("command_line".to_string(), std::env::args().collect::<Vec<_>>().join(" ")),
    ]);
    for s in &a.meta {
        let (k, v) = key_value("--meta", s)?;
        m.insert(k, v);
    }
    for s in &a.meta_file {
        let (k, p) = key_value("--meta-file", s)?;
        let text = std::fs::read_to_string(&p).with_context(|| format!("--meta-file {k}={p}: cannot read"))?;
        m.insert(k, text);
    }
    Ok(m)
}

/// The topics `names` pick (all when empty); an unknown name is an error naming it.
pub fn pick_topics(names: &[String]) -> Result<Vec<&'static Topic>> {
    if names.is_empty() {
        return Ok(topics::ALL.iter().collect());
    }
    names.iter().map(|n| topics::by_name(n).ok_or_else(|| anyhow!("--topics: unknown topic {n:?} (known: {})", topic_names()))).collect()
}

fn topic_names() -> String {
    topics::ALL.iter().map(|t| t.name).collect::<Vec<_>>().join(", ")
}

/// Records until stopped (or `--duration`), reporting each gap as a status; prints and returns
/// the summary.
pub fn run_record(a: &RecordArgs) -> Result<RecordReport> {
    let topics = pick_topics(&a.topics)?;
    let meta = metadata(a)?;
    let mut node = Node::start("recorder", &a.node)?;
    let mut rec = Recorder::start(&node.bus, &a.file, &topics, &meta).with_context(|| format!("{}: cannot record", a.file.display()))?;
    let end = a.duration.map(|d| Instant::now() + Duration::from_secs_f64(d));
    node.status(Level::Ok, RecorderStatus::Recording, &format!("recording {} topics to {}", topics.len(), a.file.display()));
    while node.running() && end.is_none_or(|e| Instant::now() < e) {
        node.tick();
        let (gaps, errors) = rec.poll()?;
        errors.iter().for_each(|e| node.report(e));
        for g in gaps {
            node.status_always(
                Level::Warn,
                RecorderStatus::Gap,
                &format!("gap: {} from {} lost {} after seq {}", g.topic, g.publisher, g.missing, g.after),
            );
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    rec.poll()?;
    let r = rec.finish()?;
    let counts: Vec<String> = r.messages.iter().map(|(t, n)| format!("{t} {n}")).collect();
    eprintln!(
        "merlin-record: {}: {} messages ({}); {} missing in {} gaps; {} publisher restarts",
        a.file.display(),
        r.total(),
        counts.join(", "),
        r.missing,
        r.gaps.len(),
        r.restarts
    );
    Ok(r)
}

/// Options of the replayer.
#[derive(clap::Args, Debug, Clone)]
pub struct ReplayArgs {
    /// The MCAP file to replay.
    pub file: PathBuf,
    /// Speed factor (2: twice as fast; 0: as fast as possible).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Start again at the end, until stopped.
    #[arg(long = "loop")]
    pub looped: bool,
    /// Leave out what these nodes publish (their topics, status and heartbeat), so they run live
    /// on the recorded inputs; the replay waits for their heartbeats first (repeatable or comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub replace: Vec<String>,
    /// How long to wait for the replacing nodes [s].
    #[arg(long, default_value_t = 30.0)]
    pub wait: f64,
    /// The bus to replay onto.
    #[command(flatten)]
    pub node: NodeArgs,
}

const NODES: &[&str] = &["rover", "bridge", "localisation", "mapping", "planning", "tracking", "gateway", "ros2", "operator"];

/// Replays until the end (or, with `--loop`, until stopped).
pub fn run_replay(a: &ReplayArgs) -> Result<()> {
    if a.speed.is_nan() || a.speed < 0.0 {
        bail!("--speed: must be >= 0, got {}", a.speed);
    }
    for n in &a.replace {
        if !NODES.contains(&n.as_str()) {
            bail!("--replace: unknown node {n:?} (known: {})", NODES.join(", "));
        }
    }
    let recording = Recording::open(&a.file)?;
    if recording.messages.is_empty() {
        bail!("{}: no messages", a.file.display());
    }
    let mut node = Node::start("replay", &a.node)?;
    let replayer = Replayer::new(&node.bus)?;
    let mut heartbeats = node.bus.subscriber::<Heartbeat>(&topics::HEARTBEAT)?;
    let deadline = Instant::now() + Duration::from_secs_f64(a.wait);
    let mut waiting: Vec<&String> = a.replace.iter().filter(|n| n.as_str() != "operator").collect();
    while !waiting.is_empty() {
        if !node.running() {
            return Ok(());
        }
        if Instant::now() > deadline {
            bail!(
                "--replace: no heartbeat from {} within {} s: start the live node(s) on prefix {:?}",
                waiting.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", "),
                a.wait,
                a.node.prefix
            );
        }
        node.tick();
        let (hbs, _) = heartbeats.drain();
        waiting.retain(|n| !hbs.iter().any(|h| h.node.to_string() == **n));
        std::thread::sleep(Duration::from_millis(20));
    }
    let speed = if a.speed == 0.0 { f64::INFINITY } else { a.speed };
    let opts = ReplayOptions { speed, replace: a.replace.clone(), outputs: ReplayOptions::outputs_of(&recording) };
    let last = recording.messages.last().map_or(0, |m| m.log_time_ns);
    let span = (last - recording.messages[0].log_time_ns) as f64 * 1e-9;
    eprintln!("merlin replay: {}: {} messages over {span:.1} s at {}x", a.file.display(), recording.messages.len(), a.speed);
    let stop = node.stop_flag();
    let running = move || !stop.load(std::sync::atomic::Ordering::SeqCst);
    loop {
        let sent = replayer.play(&recording, &opts, &running)?;
        eprintln!("merlin replay: published {sent} messages");
        if !a.looped || !running() {
            break;
        }
    }
    // let late readers get the history before the publishers go away
    let linger = Instant::now() + Duration::from_millis(500);
    while Instant::now() < linger && running() {
        replayer.serve()?;
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(())
}
