//! `merlin bench-fleet`: a fleet's cost through one Zenoh router on this machine, over TLS with
//! the fleet's access rules. Robot r1 is the whole office graph driving back and forth (its
//! tracking loop timed); robots r2..rN are each a real `merlin-gateway` fed by a stand-in that
//! publishes what a graph publishes at its real rates (state and the sim's truth 100 Hz, scans 10 Hz with 360 beams,
//! six nodes' heartbeats at 10 Hz, the 400 x 400 map once and a changed rectangle 4 times a
//! second; statuses, a few a minute in a steady graph, are left out); the gateways cap what leaves as they do on a rover. One monitor
//! process subscribes `merlin/**` and measures each state's latency (stamp to arrival, one clock).
//!
//! Phases, side by side in one run: the monitor reading; the monitor stalled (SIGSTOP, its socket
//! open and nothing read); the monitor resumed (from 1 s after SIGCONT: the states queued in the
//! sockets meanwhile arrive first, seconds late). Reported per phase: state latency at the monitor
//! p50/p99/max, the router's CPU, bytes per second per robot at the monitor, r1's tracking-loop
//! jitter, the stand-ins' publishing-loop jitter.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Command, ExitCode, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use merlin_bus::node::{Stamper, now_ns};
use merlin_bus::{Node, NodeArgs, Pub, ZenohBus};
use merlin_interfaces::{Frame, Grid, GridHeader, Heartbeat, Pose2, Scan, ScanHeader, VehicleState, text, topics};
use merlin_launch::certs::{CertsArgs, run_certs};
use merlin_launch::graph::{Graph, Restart};
use zenoh::Wait;

use crate::bench_link::signal;
use crate::fleet::{Process, wait_for_router};
use crate::live::{Live, jitter_ms, office_graph};
use crate::stats::Spread;

/// Options of `merlin bench-fleet`.
#[derive(Args, Debug, Clone)]
pub struct BenchFleetArgs {
    /// Robots in the fleet (r1 the whole graph, the others a gateway and a stand-in each).
    #[arg(long, default_value_t = 10)]
    pub robots: usize,
    /// Seconds the monitor reads.
    #[arg(long, default_value_t = 20.0)]
    pub seconds: f64,
    /// Seconds the monitor is stalled (SIGSTOP).
    #[arg(long, default_value_t = 5.0)]
    pub stall: f64,
    /// Robots r2..r(1+K) forward everything at full rate, the ground truth too
    /// (`--forward ...,truth --max-rate none`), beside the others' defaults: the network's share
    /// of the caps, side by side.
    #[arg(long, default_value_t = 0)]
    pub uncapped: usize,
    /// Write the phases as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// (internal) Run as the monitor with this Zenoh configuration, printing what arrives.
    #[arg(long, hide = true)]
    pub monitor_config: Option<PathBuf>,
}

/// What the monitor saw of one sample.
enum Seen {
    /// A state of robot `.0` arrived at `.1` [ns] after `.2` [ns].
    State(String, u64, u64),
    /// Robot `.0`'s payload bytes arrived in the second ending at `.1` [ns].
    Bytes(String, u64, u64),
}

/// The monitor: every sample under `merlin/**`; a line per state (`S robot arrival latency`) and
/// a line per robot and second (`B robot end bytes`).
fn monitor(config: &std::path::Path) -> Result<ExitCode> {
    let bus = ZenohBus::open("monitor", &merlin_bus::remote::ZenohOptions { config: Some(config.into()), ..Default::default() })?;
    let sub = bus.session().declare_subscriber("merlin/**").wait().map_err(|e| anyhow!("merlin/**: {e}"))?;
    let stop = merlin_bus::node::stop_flag();
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let mut bytes: BTreeMap<String, u64> = BTreeMap::new();
    let mut second = Instant::now() + Duration::from_secs(1);
    while !stop.load(Ordering::SeqCst) {
        while let Ok(Some(s)) = sub.try_recv() {
            let key = s.key_expr().as_str();
            let robot = key.split('/').nth(1).unwrap_or("").to_string();
            let payload = s.payload().to_bytes();
            *bytes.entry(robot.clone()).or_default() += payload.len() as u64;
            if key.ends_with("/state")
                && let Ok(st) = merlin_bus::remote::decode::<VehicleState>(key, &payload)
            {
                let now = now_ns();
                writeln!(out, "S {robot} {now} {}", now.saturating_sub(st.header.stamp_ns))?;
            }
        }
        if Instant::now() >= second {
            second += Duration::from_secs(1);
            let now = now_ns();
            for (r, b) in std::mem::take(&mut bytes) {
                writeln!(out, "B {r} {now} {b}")?;
            }
            out.flush()?;
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    out.flush()?;
    Ok(ExitCode::SUCCESS)
}

/// One stand-in robot's publishers on its own prefix.
struct StandIn {
    node: Node,
    state: Pub<VehicleState>,
    truth: Pub<VehicleState>,
    scan: Pub<Scan>,
    map: Pub<Grid>,
    update: Pub<Grid>,
    heartbeat: Pub<Heartbeat>,
    stamp: Stamper,
}

const MAP_SIDE: u32 = 400;

impl StandIn {
    fn new(prefix: &str, robot: &str) -> Result<Self> {
        let node = Node::start("standin", &NodeArgs::local(prefix, robot))?;
        Ok(Self {
            state: node.bus.publisher(&topics::STATE)?,
            truth: node.bus.publisher(&topics::TRUTH)?,
            scan: node.bus.publisher(&topics::SCAN)?,
            map: node.bus.publisher(&topics::MAP)?,
            update: node.bus.publisher(&topics::MAP_UPDATE)?,
            heartbeat: node.bus.publisher(&topics::HEARTBEAT)?,
            node,
            stamp: Stamper::default(),
        })
    }

    fn grid(&mut self, side: u32) -> Grid {
        let info =
            GridHeader { header: self.stamp.next(Frame::Map), width: side, height: side, resolution: 0.05, origin: Pose2::default() };
        Grid { info, cells: vec![0; (side * side) as usize] }
    }

    /// What a graph publishes in tick `k` of a 100 Hz loop.
    fn tick(&mut self, k: u64) -> Result<()> {
        let t = k as f64 * 0.01;
        let pose = Pose2 { x: 5.0 + (t * 0.1).cos(), y: 5.0 + (t * 0.1).sin(), theta: t * 0.1 };
        self.state.publish(&VehicleState { header: self.stamp.next(Frame::Map), pose, v: 0.5, phi: 0.0 })?;
        self.truth.publish(&VehicleState { header: self.stamp.next(Frame::Map), pose, v: 0.5, phi: 0.0 })?;
        if k.is_multiple_of(10) {
            let info = ScanHeader {
                header: self.stamp.next(Frame::BaseLink),
                angle_min: -std::f32::consts::PI,
                angle_increment: std::f32::consts::TAU / 360.0,
                range_min: 0.05,
                range_max: 8.0,
            };
            self.scan.publish(&Scan { info, ranges: vec![3.0; 360] })?;
            for name in ["bridge", "localisation", "mapping", "planning", "tracking"] {
                let hb = Heartbeat { header: self.stamp.next(Frame::Map), node: text(name), pid: std::process::id() };
                self.heartbeat.publish(&hb)?;
            }
        }
        if k == 0 {
            let map = self.grid(MAP_SIDE);
            self.map.publish(&map)?;
        }
        if k.is_multiple_of(25) {
            let update = self.grid(20);
            self.update.publish(&update)?;
        }
        self.node.tick();
        self.map.serve()?;
        Ok(())
    }
}

/// One phase, measured.
#[derive(Debug, Clone, serde::Serialize)]
struct Phase {
    phase: &'static str,
    seconds: f64,
    states_at_monitor: usize,
    latency_p50_ms: f64,
    latency_p99_ms: f64,
    latency_max_ms: f64,
    latency_p99_worst_robot_ms: f64,
    robots_heard: usize,
    router_cpu_percent: f64,
    bytes_per_s_per_robot_median: f64,
    bytes_per_s_per_robot_max: f64,
    bytes_per_s_uncapped_median: f64,
    tracking_jitter_p99_ms: f64,
    tracking_jitter_max_ms: f64,
    standin_jitter_p99_ms: f64,
    standin_jitter_max_ms: f64,
}

/// Runs `merlin bench-fleet`.
pub fn run_bench_fleet(a: &BenchFleetArgs) -> Result<ExitCode> {
    if let Some(c) = &a.monitor_config {
        return monitor(c);
    }
    if !(2..=32).contains(&a.robots) {
        bail!("--robots: {} is not 2 to 32", a.robots);
    }
    if a.uncapped >= a.robots {
        bail!("--uncapped: {} of {} robots (r1 keeps its gateway's defaults)", a.uncapped, a.robots);
    }
    if !(a.seconds >= 3.0 && a.stall >= 1.0) {
        bail!("--seconds: at least 3, --stall: at least 1");
    }
    let dir = std::env::temp_dir().join(format!("merlin-bench-fleet-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    let ids: Vec<String> = (1..=a.robots).map(|k| format!("r{k}")).collect();
    let certs = dir.join("certs");
    run_certs(&CertsArgs::test_fleet(certs.clone(), &format!("tls/127.0.0.1:{port}"), &ids))?;
    let merlin = std::env::current_exe().context("cannot find the merlin program")?;
    let bin = merlin_launch::supervisor::bin_dir();
    let log = |name: &str| std::fs::File::create(dir.join(name)).with_context(|| format!("{name}: cannot create"));
    let router = Process::new(
        Command::new(&merlin)
            .args(["router".as_ref(), "--config".as_ref(), certs.join("router.json5").as_os_str()])
            .stderr(log("router.log")?),
        "router",
    )?;
    wait_for_router(&dir.join("router.log"), Duration::from_secs(10))?;

    // r2..rN: a stand-in's publishers and a real gateway each
    let prefix = |id: &str| format!("bench-fleet-{}-{id}", std::process::id());
    let mut gateways = Vec::new();
    for (k, id) in ids.iter().enumerate().skip(1) {
        let mut c = Command::new(bin.join("merlin-gateway"));
        c.args(["--prefix", &prefix(id), "--robot-id", id, "--zenoh-config"]).arg(certs.join(format!("robot-{id}.json5")));
        if k <= a.uncapped {
            c.args(["--forward", "state,truth,trajectory,status,heartbeat,map,map_update,scan,estop", "--max-rate", "none"]);
        }
        gateways.push(Process::new(c.stderr(log(&format!("gateway-{id}.log"))?), "a gateway")?);
    }
    let running = Arc::new(AtomicBool::new(true));
    let lateness: Arc<Mutex<Vec<(u64, f64)>>> = Arc::default();
    let standins = {
        let (running, lateness, ids) = (running.clone(), lateness.clone(), ids[1..].to_vec());
        let prefixes: Vec<String> = ids.iter().map(|id| prefix(id)).collect();
        std::thread::spawn(move || -> Result<()> {
            let mut robots = ids.iter().zip(&prefixes).map(|(id, p)| StandIn::new(p, id)).collect::<Result<Vec<_>>>()?;
            let t0 = Instant::now();
            let mut k = 0u64;
            while running.load(Ordering::SeqCst) {
                let due = t0 + Duration::from_millis(10 * k);
                let now = Instant::now();
                if now < due {
                    std::thread::sleep(due - now);
                }
                let late = Instant::now().saturating_duration_since(due).as_secs_f64() * 1e3;
                if let Ok(mut l) = lateness.lock() {
                    l.push((now_ns(), late));
                }
                for r in &mut robots {
                    r.tick(k)?;
                }
                k += 1;
            }
            Ok(())
        })
    };

    // r1: the whole office graph, its gateway a client of the router
    let mut graph = office_graph(&dir, &prefix(&ids[0]))?;
    graph.graph.robot = ids[0].clone();
    let mut gateway = Graph::shipped()?.node_mut("gateway")?.clone();
    gateway.args = vec!["--zenoh-config".into(), certs.join("robot-r1.json5").display().to_string()];
    gateway.restart = Restart::Never;
    graph.nodes.push(gateway);
    let mut live = Live::start(graph, &dir, "bench-fleet")?;

    let mut mon = Command::new(&merlin);
    mon.args(["bench-fleet".as_ref(), "--monitor-config".as_ref(), certs.join("monitor.json5").as_os_str()]).stdout(Stdio::piped());
    let mut monitor = Process::new(mon.stderr(log("monitor.log")?), "the monitor")?;
    let seen: Arc<Mutex<Vec<Seen>>> = Arc::default();
    {
        let out = monitor.0.stdout.take().ok_or_else(|| anyhow!("no stdout of the monitor"))?;
        let seen = seen.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                let f: Vec<&str> = line.split_whitespace().collect();
                let n = |i: usize| f.get(i).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
                let item = match f.first() {
                    Some(&"S") => Seen::State(f[1].to_string(), n(2), n(3)),
                    Some(&"B") => Seen::Bytes(f[1].to_string(), n(2), n(3)),
                    _ => continue,
                };
                if let Ok(mut s) = seen.lock() {
                    s.push(item);
                }
            }
        });
    }
    live.drive_for(5.0)?;

    let (robots, uncapped) = (a.robots, a.uncapped);
    let mut phases = Vec::new();
    let mut measure = |phase: &'static str, seconds: f64, live: &mut Live| -> Result<()> {
        let (t0, cpu0) = (now_ns(), merlin_launch::procfs::cpu_seconds(router.0.id()).unwrap_or(f64::NAN));
        let mut stamps = live.drive_for(seconds)?;
        let (t1, cpu1) = (now_ns(), merlin_launch::procfs::cpu_seconds(router.0.id()).unwrap_or(f64::NAN));
        let tracking = Spread::of(&jitter_ms(&mut stamps));
        let standin: Vec<f64> =
            lateness.lock().map(|l| l.iter().filter(|(t, _)| (t0..t1).contains(t)).map(|(_, j)| *j).collect()).unwrap_or_default();
        let standin = Spread::of(&standin);
        let seen = seen.lock().map_err(|_| anyhow!("the monitor's reader panicked"))?;
        let mut by_robot: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
        for s in seen.iter() {
            if let Seen::State(r, at, l) = s
                && (t0..t1).contains(at)
            {
                by_robot.entry(r.as_str()).or_default().push(*l as f64 / 1e6);
            }
        }
        let worst = by_robot.values().map(|l| Spread::of(l).p99).fold(f64::NAN, f64::max);
        let heard = by_robot.len();
        let latencies: Vec<f64> = by_robot.into_values().flatten().collect();
        let mut bytes: BTreeMap<&str, u64> = BTreeMap::new();
        for s in seen.iter() {
            if let Seen::Bytes(r, at, b) = s
                && (t0..t1).contains(at)
            {
                *bytes.entry(r.as_str()).or_default() += b;
            }
        }
        let rate = |k: usize| *bytes.get(format!("r{}", k + 1).as_str()).unwrap_or(&0) as f64 / seconds;
        // r1 (index 0) and r(2+uncapped).. keep the defaults
        let per_robot: Vec<f64> = (0..robots).filter(|k| *k == 0 || *k > uncapped).map(rate).collect();
        let uncapped_rate = Spread::of(&(1..=uncapped).map(rate).collect::<Vec<_>>()).median;
        let lat = Spread::of(&latencies);
        let b = Spread::of(&per_robot);
        phases.push(Phase {
            phase,
            seconds,
            states_at_monitor: latencies.len(),
            latency_p50_ms: lat.median,
            latency_p99_ms: lat.p99,
            latency_max_ms: lat.max,
            latency_p99_worst_robot_ms: worst,
            robots_heard: heard,
            router_cpu_percent: (cpu1 - cpu0) / seconds * 100.0,
            bytes_per_s_per_robot_median: b.median,
            bytes_per_s_per_robot_max: b.max,
            bytes_per_s_uncapped_median: uncapped_rate,
            tracking_jitter_p99_ms: tracking.p99,
            tracking_jitter_max_ms: tracking.max,
            standin_jitter_p99_ms: standin.p99,
            standin_jitter_max_ms: standin.max,
        });
        Ok(())
    };
    measure("monitor reading", a.seconds, &mut live)?;
    signal(&monitor.0, libc::SIGSTOP)?;
    measure("monitor stalled (SIGSTOP)", a.stall, &mut live)?;
    signal(&monitor.0, libc::SIGCONT)?;
    // what queued in the sockets during the stall arrives late, then the states are fresh again
    live.drive_for(1.0)?;
    measure("monitor resumed (from 1 s after SIGCONT)", a.seconds.min(10.0), &mut live)?;
    running.store(false, Ordering::SeqCst);
    let standins = standins.join().map_err(|_| anyhow!("the stand-ins panicked"))?;
    live.sup.stop();
    drop((monitor, gateways, router));
    standins?;

    println!(
        "merlin bench-fleet: {} robots through one router (TLS, access rules) on loopback; r1 the office graph, the others a gateway and a stand-in each; {} of them uncapped",
        a.robots, a.uncapped
    );
    println!(
        "| phase | robots heard | states at the monitor | latency p50 / p99 / max [ms] | worst robot's p99 [ms] | router CPU [%] | bytes/s per robot (median, max) | uncapped robots' bytes/s (median) | r1 tracking jitter p99 / max [ms] | stand-in loop jitter p99 / max [ms] |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for p in &phases {
        println!(
            "| {} | {} | {} | {:.2} / {:.2} / {:.2} | {:.2} | {:.1} | {:.0}, {:.0} | {:.0} | {:.3} / {:.3} | {:.3} / {:.3} |",
            p.phase,
            p.robots_heard,
            p.states_at_monitor,
            p.latency_p50_ms,
            p.latency_p99_ms,
            p.latency_max_ms,
            p.latency_p99_worst_robot_ms,
            p.router_cpu_percent,
            p.bytes_per_s_per_robot_median,
            p.bytes_per_s_per_robot_max,
            p.bytes_per_s_uncapped_median,
            p.tracking_jitter_p99_ms,
            p.tracking_jitter_max_ms,
            p.standin_jitter_p99_ms,
            p.standin_jitter_max_ms
        );
    }
    if let Some(p) = &a.json {
        let v = serde_json::json!({ "robots": a.robots, "uncapped": a.uncapped, "phases": phases });
        std::fs::write(p, serde_json::to_string_pretty(&v)?).with_context(|| format!("{}: cannot write", p.display()))?;
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(if phases[0].states_at_monitor > 0 { ExitCode::SUCCESS } else { ExitCode::from(2) })
}
