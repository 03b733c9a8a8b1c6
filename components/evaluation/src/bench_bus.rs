//! `merlin bench-bus`: the latency of merlin's transports against the raw libraries, side by side
//! in one run, and the tracking loop's timing in the running graph.
//!
//! Latencies are one-way, half the round trip of a ping-pong between two threads, each with its
//! own iceoryx2 node (the same shared-memory path as between processes) or its own Zenoh session
//! (a peer listening on loopback and a client connected to it: a real TCP link). Receivers
//! busy-poll, so the figures are transport cost, not wake-up latency. Medians and p99 over
//! `--samples` round trips after a warm-up.

use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use clap::Args;
use iceoryx2::prelude::*;
use merlin_bus::remote::encode;
use merlin_bus::{Bus, LocalBus, ZenohBus, ZenohOptions};
use merlin_interfaces::{Grid, GridHeader, Priority, Qos, Reliability, Topic, VehicleState};

use crate::stats::Spread;
use zenoh::Wait;

/// Options of `merlin bench-bus`.
#[derive(Args, Debug, Clone)]
pub struct BenchBusArgs {
    /// Round trips per local case.
    #[arg(long, default_value_t = 10000)]
    pub samples: usize,
    /// Round trips per Zenoh case (1 MiB cases take a fifth of them).
    #[arg(long, default_value_t = 2000)]
    pub zenoh_samples: usize,
    /// Seconds of the running graph to time the tracking loop in (0: skip).
    #[arg(long, default_value_t = 20.0)]
    pub graph_seconds: f64,
    /// Planner processes loading the machine meanwhile.
    #[arg(long, default_value_t = 1)]
    pub load: usize,
    /// Write the rows as JSON here.
    #[arg(long)]
    pub json: Option<std::path::PathBuf>,
}

const QOS: Qos = Qos { history: 0, buffer: 2, reliability: Reliability::Reliable, priority: Priority::Data };
const PING: Topic = Topic { name: "bench_ping", producer: "bench", payload: "bench", initial_slice_len: 1 << 20, qos: QOS };
const PONG: Topic = Topic { name: "bench_pong", producer: "bench", payload: "bench", initial_slice_len: 1 << 20, qos: QOS };
const MIB: usize = 1 << 20;

/// One measured case.
#[derive(Debug, Clone, serde::Serialize)]
struct Row {
    transport: &'static str,
    path: &'static str,
    bytes: usize,
    samples: usize,
    median_us: f64,
    p99_us: f64,
}

fn stats(transport: &'static str, path: &'static str, bytes: usize, rtt_ns: Vec<f64>) -> Row {
    // one way: half the round trip
    let s = Spread::of(&rtt_ns);
    Row { transport, path, bytes, samples: rtt_ns.len(), median_us: s.median / 2e3, p99_us: s.p99 / 2e3 }
}

/// Ping-pong: `pong` runs on its own thread until told to stop; `ping(i)` sends one message and
/// waits for the answer. Returns the round trips of the measured (post warm-up) samples.
fn pingpong<P, Q>(samples: usize, pong: P, mut ping: Q) -> Result<Vec<f64>>
where
    P: FnOnce(Arc<AtomicBool>) -> Result<()> + Send + 'static,
    Q: FnMut(usize) -> Result<()>,
{
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let handle = std::thread::spawn(move || pong(s));
    // let the pong side come up and connect
    std::thread::sleep(Duration::from_millis(300));
    let warmup = (samples / 10).max(10);
    let mut out = Vec::with_capacity(samples);
    let mut result = Ok(());
    for i in 0..warmup + samples {
        let t = Instant::now();
        if let Err(e) = ping(i) {
            result = Err(e);
            break;
        }
        if i >= warmup {
            out.push(t.elapsed().as_nanos() as f64);
        }
    }
    stop.store(true, Ordering::SeqCst);
    handle.join().map_err(|_| anyhow!("the pong thread panicked"))??;
    result.map(|_| out)
}

fn spin_until<T>(mut f: impl FnMut() -> Result<Option<T>>) -> Result<T> {
    let t = Instant::now();
    loop {
        if let Some(v) = f()? {
            return Ok(v);
        }
        if t.elapsed() > Duration::from_secs(5) {
            return Err(anyhow!("no answer within 5 s"));
        }
        std::hint::spin_loop();
    }
}

/// Ping-pong of owned messages `M` through merlin's `Bus` on the local transport.
fn merlin_local<M: merlin_bus::Message>(prefix: &str, n: usize, msg: M, bytes: usize, path: &'static str) -> Result<Row> {
    let p = prefix.to_string();
    let pong = move |stop: Arc<AtomicBool>| -> Result<()> {
        let bus = Bus::Local(LocalBus::new(&p, "bench", "pong")?);
        let mut sub = bus.subscriber::<M>(&PING)?;
        let publ = bus.publisher::<M>(&PONG)?;
        while !stop.load(Ordering::Relaxed) {
            if let Some(m) = sub.receive()? {
                publ.publish(&m)?;
            }
        }
        Ok(())
    };
    let bus = Bus::Local(LocalBus::new(prefix, "bench", "ping")?);
    let publ = bus.publisher::<M>(&PING)?;
    let mut sub = bus.subscriber::<M>(&PONG)?;
    let rtt = pingpong(n, pong, |_| {
        publ.publish(&msg)?;
        spin_until(|| Ok(sub.receive()?))?;
        Ok(())
    })?;
    Ok(stats("iceoryx2", path, bytes, rtt))
}

fn merlin_local_grid_in_place(prefix: &str, n: usize) -> Result<Row> {
    let p = prefix.to_string();
    let pong = move |stop: Arc<AtomicBool>| -> Result<()> {
        let bus = LocalBus::new(&p, "bench", "pong")?;
        let sub = bus.slice_subscriber::<GridHeader, i8>(&PING)?;
        let publ = bus.slice_publisher::<GridHeader, i8>(&PONG)?;
        let reply = vec![1i8; MIB];
        while !stop.load(Ordering::Relaxed) {
            // read in place: the header and the last cell, no copy
            if let Some(h) = sub.receive_with(|h, cells| (*h, cells[cells.len() - 1]).0)? {
                publ.publish_slice(h, &reply)?;
            }
        }
        Ok(())
    };
    let bus = LocalBus::new(prefix, "bench", "ping")?;
    let publ = bus.slice_publisher::<GridHeader, i8>(&PING)?;
    let sub = bus.slice_subscriber::<GridHeader, i8>(&PONG)?;
    let cells = vec![0i8; MIB];
    let rtt = pingpong(n, pong, |_| {
        let h = GridHeader { width: 1024, height: 1024, resolution: 0.05, ..Default::default() };
        publ.publish_slice(h, &cells)?;
        spin_until(|| Ok(sub.receive_with(|_, c| c[0])?))?;
        Ok(())
    })?;
    Ok(stats("iceoryx2", "merlin slice: one memcpy in, read in place", MIB, rtt))
}

/// merlin's loan API, the message written in place (header and one cell), nothing copied.
fn merlin_local_loan(prefix: &str, n: usize) -> Result<Row> {
    let p = prefix.to_string();
    let h = GridHeader { width: 1024, height: 1024, resolution: 0.05, ..Default::default() };
    let pong = move |stop: Arc<AtomicBool>| -> Result<()> {
        let bus = LocalBus::new(&p, "bench", "pong")?;
        let sub = bus.slice_subscriber::<GridHeader, i8>(&PING)?;
        let publ = bus.slice_publisher::<GridHeader, i8>(&PONG)?;
        while !stop.load(Ordering::Relaxed) {
            if let Some(first) = sub.receive_with(|_, cells| cells[0])? {
                let mut loan = publ.loan(h, MIB)?;
                loan.elements()[0].write(first);
                // SAFETY: i8 is valid for any bits; the rest of the chunk is what earlier
                // samples left there, which this benchmark never reads.
                unsafe { loan.send()? };
            }
        }
        Ok(())
    };
    let bus = LocalBus::new(prefix, "bench", "ping")?;
    let publ = bus.slice_publisher::<GridHeader, i8>(&PING)?;
    let sub = bus.slice_subscriber::<GridHeader, i8>(&PONG)?;
    let rtt = pingpong(n, pong, |i| {
        let mut loan = publ.loan(h, MIB)?;
        loan.elements()[0].write((i % 100) as i8);
        // SAFETY: as on the pong side.
        unsafe { loan.send()? };
        spin_until(|| Ok(sub.receive_with(|_, c| c[0])?))?;
        Ok(())
    })?;
    Ok(stats("iceoryx2", "merlin loan, written in place (one cell)", MIB, rtt))
}

fn raw_node(name: &str) -> Result<Node<ipc::Service>> {
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(|e| anyhow!("{e:?}"))?)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("{e:?}"))
}

fn raw_local_fixed(prefix: &str, n: usize) -> Result<Row> {
    type Msg = [u8; 64];
    let (ping_name, pong_name) = (format!("{prefix}/raw64/ping"), format!("{prefix}/raw64/pong"));
    let service = |node: &Node<ipc::Service>, name: &str| {
        node.service_builder(&ServiceName::new(name).map_err(|e| anyhow!("{e:?}"))?)
            .publish_subscribe::<Msg>()
            .open_or_create()
            .map_err(|e| anyhow!("{e:?}"))
    };
    let (pi, po) = (ping_name.clone(), pong_name.clone());
    let pong = move |stop: Arc<AtomicBool>| -> Result<()> {
        let node = raw_node("raw-pong")?;
        let sub = service(&node, &pi)?.subscriber_builder().create().map_err(|e| anyhow!("{e:?}"))?;
        let publ = service(&node, &po)?.publisher_builder().create().map_err(|e| anyhow!("{e:?}"))?;
        while !stop.load(Ordering::Relaxed) {
            if let Some(s) = sub.receive().map_err(|e| anyhow!("{e:?}"))? {
                publ.loan_uninit().map_err(|e| anyhow!("{e:?}"))?.write_payload(*s.payload()).send().map_err(|e| anyhow!("{e:?}"))?;
            }
        }
        Ok(())
    };
    let node = raw_node("raw-ping")?;
    let publ = service(&node, &ping_name)?.publisher_builder().create().map_err(|e| anyhow!("{e:?}"))?;
    let sub = service(&node, &pong_name)?.subscriber_builder().create().map_err(|e| anyhow!("{e:?}"))?;
    let rtt = pingpong(n, pong, |i| {
        publ.loan_uninit().map_err(|e| anyhow!("{e:?}"))?.write_payload([i as u8; 64]).send().map_err(|e| anyhow!("{e:?}"))?;
        spin_until(|| Ok(sub.receive().map_err(|e| anyhow!("{e:?}"))?.map(|s| s.payload()[0])))?;
        Ok(())
    })?;
    Ok(stats("iceoryx2", "raw iceoryx2 [u8; 64]", 64, rtt))
}

type RawLoan = iceoryx2::sample_mut_uninit::SampleMutUninit<ipc::Service, [std::mem::MaybeUninit<i8>], ()>;

/// How the raw case fills its loan: a copy of the message, or (`None`) nothing at all.
type Filler = fn(RawLoan, &[i8]) -> Result<()>;

fn copy_in(loan: RawLoan, src: &[i8]) -> Result<()> {
    loan.write_from_slice(src).send().map(|_| ()).map_err(|e| anyhow!("{e:?}"))
}

fn untouched(loan: RawLoan, _: &[i8]) -> Result<()> {
    // SAFETY: i8 has no invalid bit patterns and the chunk is mapped shared memory that
    // earlier samples wrote; this is how iceoryx2's own benchmarks send without writing. The
    // receiving side reads one byte and only to keep the read from being optimised away.
    unsafe { loan.assume_init() }.send().map(|_| ()).map_err(|e| anyhow!("{e:?}"))
}

fn raw_local_slice(prefix: &str, n: usize, send: Filler, path: &'static str) -> Result<Row> {
    let (ping_name, pong_name) = (format!("{prefix}/rawmib/ping"), format!("{prefix}/rawmib/pong"));
    let service = |node: &Node<ipc::Service>, name: &str| {
        node.service_builder(&ServiceName::new(name).map_err(|e| anyhow!("{e:?}"))?)
            .publish_subscribe::<[i8]>()
            .open_or_create()
            .map_err(|e| anyhow!("{e:?}"))
    };
    let (pi, po) = (ping_name.clone(), pong_name.clone());
    let pong = move |stop: Arc<AtomicBool>| -> Result<()> {
        let node = raw_node("raw-pong")?;
        let sub = service(&node, &pi)?.subscriber_builder().create().map_err(|e| anyhow!("{e:?}"))?;
        let publ = service(&node, &po)?.publisher_builder().initial_max_slice_len(MIB).create().map_err(|e| anyhow!("{e:?}"))?;
        let reply = vec![1i8; MIB];
        while !stop.load(Ordering::Relaxed) {
            if let Some(s) = sub.receive().map_err(|e| anyhow!("{e:?}"))? {
                std::hint::black_box(s.payload()[MIB - 1]);
                let loan = publ.loan_slice_uninit(MIB).map_err(|e| anyhow!("{e:?}"))?;
                send(loan, &reply)?;
            }
        }
        Ok(())
    };
    let node = raw_node("raw-ping")?;
    let publ = service(&node, &ping_name)?.publisher_builder().initial_max_slice_len(MIB).create().map_err(|e| anyhow!("{e:?}"))?;
    let sub = service(&node, &pong_name)?.subscriber_builder().create().map_err(|e| anyhow!("{e:?}"))?;
    let cells = vec![0i8; MIB];
    let rtt = pingpong(n, pong, |_| {
        let loan = publ.loan_slice_uninit(MIB).map_err(|e| anyhow!("{e:?}"))?;
        send(loan, &cells)?;
        spin_until(|| Ok(sub.receive().map_err(|e| anyhow!("{e:?}"))?.map(|s| s.payload()[0])))?;
        Ok(())
    })?;
    Ok(stats("iceoryx2", path, MIB, rtt))
}

fn zenoh_pair(port: u16) -> Result<(ZenohBus, ZenohBus)> {
    let listen = ZenohOptions { mode: Some("peer".into()), listen: vec![format!("tcp/127.0.0.1:{port}")], ..Default::default() };
    let connect = ZenohOptions { mode: Some("client".into()), connect: vec![format!("tcp/127.0.0.1:{port}")], ..Default::default() };
    let a = ZenohBus::open("bench", &listen)?;
    let b = ZenohBus::open("bench", &connect)?;
    Ok((a, b))
}

fn merlin_zenoh<M: merlin_bus::Message + Send>(a: ZenohBus, b: ZenohBus, n: usize, msg: M, path: &'static str) -> Result<Row> {
    let bytes = encode(&msg).len();
    let pong = move |stop: Arc<AtomicBool>| -> Result<()> {
        let mut sub = b.subscriber_on::<M>("bench/ping", false)?;
        let publ = b.publisher_on::<M>("bench/pong", &PONG)?;
        while !stop.load(Ordering::Relaxed) {
            if let Some(m) = sub.receive()? {
                publ.publish(&m)?;
            }
        }
        Ok(())
    };
    let mut sub = a.subscriber_on::<M>("bench/pong", false)?;
    let publ = a.publisher_on::<M>("bench/ping", &PING)?;
    let rtt = pingpong(n, pong, |_| {
        publ.publish(&msg)?;
        spin_until(|| Ok(sub.receive()?))?;
        Ok(())
    })?;
    Ok(stats("zenoh", path, bytes, rtt))
}

fn raw_zenoh(a: ZenohBus, b: ZenohBus, n: usize, bytes: usize) -> Result<Row> {
    let pong = move |stop: Arc<AtomicBool>| -> Result<()> {
        let s = b.session();
        let sub = s.declare_subscriber("raw/ping").wait().map_err(|e| anyhow!("{e}"))?;
        let publ = s.declare_publisher("raw/pong").wait().map_err(|e| anyhow!("{e}"))?;
        while !stop.load(Ordering::Relaxed) {
            if let Some(m) = sub.try_recv().map_err(|e| anyhow!("{e}"))? {
                publ.put(m.payload().clone()).wait().map_err(|e| anyhow!("{e}"))?;
            }
        }
        Ok(())
    };
    let s = a.session().clone();
    let sub = s.declare_subscriber("raw/pong").wait().map_err(|e| anyhow!("{e}"))?;
    let publ = s.declare_publisher("raw/ping").wait().map_err(|e| anyhow!("{e}"))?;
    let payload = vec![7u8; bytes];
    let rtt = pingpong(n, pong, |_| {
        publ.put(payload.clone()).wait().map_err(|e| anyhow!("{e}"))?;
        spin_until(|| sub.try_recv().map_err(|e| anyhow!("{e}")))?;
        Ok(())
    })?;
    Ok(stats("zenoh", "raw zenoh bytes", bytes, rtt))
}

/// The time to copy 1 MiB, as a publisher copies its message into a loaned slice (the part of the
/// 1 MiB latency that is the producer's work, not the transport's).
fn fill_reference(n: usize) -> Row {
    let src = vec![3i8; MIB];
    let mut buf = vec![0i8; MIB];
    let mut times = Vec::with_capacity(n);
    for _ in 0..n {
        let t = Instant::now();
        // twice: the round trip copies two megabytes
        buf.copy_from_slice(std::hint::black_box(&src));
        std::hint::black_box(&buf);
        buf.copy_from_slice(std::hint::black_box(&src));
        std::hint::black_box(&buf);
        times.push(t.elapsed().as_nanos() as f64);
    }
    stats("memory", "memcpy of 1 MiB (no transport)", MIB, times)
}

/// The tracking loop in the running graph (office scene, the robot driving to its goal) while
/// planners load the machine: the period jitter of its drive commands, and the age of the newest
/// state when each command goes out (odometry to command).
fn graph_timing(seconds: f64, load: usize) -> Result<(Row, Row, usize)> {
    use merlin_bus::node::Stamper;
    use merlin_bus::{Node, NodeArgs};
    use merlin_interfaces::{DriveCommand, Frame, Goal, Pose2, topics};
    let dir = std::env::temp_dir().join(format!("merlin-bench-bus-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let prefix = format!("bench-graph-{}", std::process::id());
    let graph = crate::live::office_graph(&dir, &prefix)?;
    let o = crate::live::office_file(&dir).display().to_string();
    let args = NodeArgs::local(&prefix, "merlin");
    let watcher = Node::start("bench-bus", &args)?;
    let mut drives = watcher.bus.subscriber::<DriveCommand>(&topics::DRIVE)?;
    let mut states = watcher.bus.subscriber::<VehicleState>(&topics::STATE)?;
    let mut heartbeats = watcher.bus.subscriber::<merlin_interfaces::Heartbeat>(&topics::HEARTBEAT)?;
    let goals = watcher.bus.publisher::<Goal>(&topics::GOAL)?;
    let (mut sup, _) = merlin_launch::supervisor::Supervisor::start(graph, "robot", &dir.join("logs"))?;
    std::thread::sleep(Duration::from_secs(2));
    goals.publish(&Goal {
        header: Stamper::default().next(Frame::Map),
        pose: Pose2 { x: 11.2, y: 15.2, theta: 0.0 },
        pos_tol: 0.5,
        yaw_tol: 0.785,
        heading_free: false,
    })?;
    // the load: planners searching the office scene, one per core asked for
    let exe = std::env::current_exe()?;
    let mut loaders: Vec<std::process::Child> = (0..load)
        .map(|i| {
            std::process::Command::new(&exe)
                .args(["bench", "--scene", &o, "--trials", "100000", "--time-limit", "1", "--seed", &(1000 * i).to_string()])
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .spawn()
        })
        .collect::<Result<_, _>>()?;
    let (mut drive_stamps, mut ages) = (Vec::new(), Vec::new());
    let mut last_state = 0u64;
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < seconds {
        // the supervisor hears every node live (a silent one would count as hung)
        for hb in heartbeats.drain().0 {
            sup.heartbeat(hb.pid);
        }
        sup.poll();
        // states first: a command is compared with the newest state stamped before it
        let (ss, _) = states.drain();
        let (ds, _) = drives.drain();
        let mut ss = ss.into_iter().map(|s| s.header.stamp_ns).peekable();
        for d in ds {
            while let Some(&s) = ss.peek() {
                if s > d.header.stamp_ns {
                    break;
                }
                last_state = last_state.max(s);
                ss.next();
            }
            if last_state > 0 {
                ages.push(d.header.stamp_ns.saturating_sub(last_state) as f64);
            }
            drive_stamps.push(d.header.stamp_ns);
        }
        for s in ss {
            last_state = last_state.max(s);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    for l in &mut loaders {
        let _ = l.kill();
        let _ = l.wait();
    }
    sup.stop();
    let _ = std::fs::remove_dir_all(&dir);
    drive_stamps.sort_unstable();
    let jitter: Vec<f64> = drive_stamps.windows(2).map(|w| 2.0 * ((w[1] - w[0]) as f64 - 20e6).abs()).collect();
    if jitter.len() < 10 {
        return Err(anyhow!("only {} drive commands in {seconds} s", drive_stamps.len()));
    }
    // stats() halves (round trip to one way): the factor 2 above undoes that
    let ages2: Vec<f64> = ages.iter().map(|a| 2.0 * a).collect();
    Ok((
        stats("graph", "tracking period jitter |T - 20 ms|", 0, jitter),
        stats("graph", "age of the newest state at each command", 0, ages2),
        load,
    ))
}

/// Runs `merlin bench-bus`.
pub fn run_bench_bus(a: &BenchBusArgs) -> Result<ExitCode> {
    if a.samples < 100 || a.zenoh_samples < 50 {
        return Err(anyhow!("--samples must be at least 100 and --zenoh-samples at least 50"));
    }
    let prefix = format!("bench-bus-{}", std::process::id());
    let n = a.samples;
    let mut rows = Vec::new();
    let mut run = |name: &str, r: Result<Row>| -> Result<()> {
        let row = r.map_err(|e| anyhow!("{name}: {e:#}"))?;
        eprintln!("{:9} {:48} {:>8} B  median {:9.2} µs  p99 {:9.2} µs", row.transport, row.path, row.bytes, row.median_us, row.p99_us);
        rows.push(row);
        Ok(())
    };
    run("raw 64", raw_local_fixed(&format!("{prefix}-a"), n))?;
    run(
        "merlin 64",
        merlin_local(&format!("{prefix}-b"), n, VehicleState::default(), size_of::<VehicleState>(), "merlin Pub<VehicleState>"),
    )?;
    run("raw 1 MiB", raw_local_slice(&format!("{prefix}-c"), n / 10, copy_in, "raw iceoryx2 [i8] slice: one memcpy in"))?;
    run("merlin 1 MiB in place", merlin_local_grid_in_place(&format!("{prefix}-d"), n / 10))?;
    let grid = Grid { info: GridHeader { width: 1024, height: 1024, resolution: 0.05, ..Default::default() }, cells: vec![0; MIB] };
    run(
        "merlin 1 MiB owned",
        merlin_local(&format!("{prefix}-e"), n / 10, grid.clone(), MIB, "merlin Pub<Grid> (owned Vec copied in and out)"),
    )?;
    run("fill", Ok(fill_reference(n / 10)))?;
    run("raw 1 MiB untouched", raw_local_slice(&format!("{prefix}-f"), n / 10, untouched, "raw iceoryx2 [i8] slice, not rewritten"))?;
    run("merlin 1 MiB loan", merlin_local_loan(&format!("{prefix}-g"), n / 10))?;
    let zn = a.zenoh_samples;
    let port = || std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port());
    let (za, zb) = zenoh_pair(port()?)?;
    run("raw zenoh 64", raw_zenoh(za, zb, zn, 64))?;
    let (za, zb) = zenoh_pair(port()?)?;
    run("merlin zenoh 64", merlin_zenoh(za, zb, zn, VehicleState::default(), "merlin VehicleState (CBOR)"))?;
    let (za, zb) = zenoh_pair(port()?)?;
    run("raw zenoh 1 MiB", raw_zenoh(za, zb, zn / 5, MIB))?;
    let (za, zb) = zenoh_pair(port()?)?;
    run("merlin zenoh 1 MiB", merlin_zenoh(za, zb, zn / 5, grid, "merlin Grid (CBOR)"))?;
    let ratio = |a: usize, b: usize| rows[a].median_us / rows[b].median_us;
    println!("| transport | path | bytes | median [µs] | p99 [µs] |");
    println!("|---|---|---|---|---|");
    for r in &rows {
        println!("| {} | {} | {} | {:.2} | {:.2} |", r.transport, r.path, r.bytes, r.median_us, r.p99_us);
    }
    println!();
    println!("merlin / raw iceoryx2, 64 B: {:.2}×; 1 MiB with one memcpy: {:.2}×", ratio(1, 0), ratio(3, 2));
    println!("merlin 1 MiB with one memcpy / merlin 64 B: {:.2}×", ratio(3, 1));
    println!("raw iceoryx2 1 MiB not rewritten / raw 64 B: {:.2}×", ratio(6, 0));
    println!("merlin 1 MiB loan / raw 1 MiB not rewritten: {:.2}×; / merlin 64 B: {:.2}×", ratio(7, 6), ratio(7, 1));
    println!("merlin / raw Zenoh, 64 B: {:.2}×; 1 MiB: {:.2}×", ratio(9, 8), ratio(11, 10));
    if a.graph_seconds > 0.0 {
        let (jitter, age, load) = graph_timing(a.graph_seconds, a.load)?;
        println!();
        println!("tracking loop, {} s of the office run with {load} planner process(es) loading the machine:", a.graph_seconds);
        println!(
            "  period jitter: median {:.3} ms, p99 {:.3} ms ({} periods)",
            jitter.median_us / 1e3,
            jitter.p99_us / 1e3,
            jitter.samples
        );
        println!("  newest state's age at command: median {:.3} ms, p99 {:.3} ms", age.median_us / 1e3, age.p99_us / 1e3);
        rows.push(jitter);
        rows.push(age);
    }
    if let Some(p) = &a.json {
        std::fs::write(p, serde_json::to_string_pretty(&rows)?).map_err(|e| anyhow!("{}: {e}", p.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}
