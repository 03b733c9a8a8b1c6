//! `merlin bench-link`: the tracking loop's timing while the Zenoh link to a laptop is fine,
//! stalled, gone and back. The graph drives the office scene back and forth; its gateway connects
//! to a laptop session that listens (`merlin-topic echo state` over Zenoh). Phase by phase, side
//! by side in one run: connected; the laptop stalled (SIGSTOP: its socket open, nothing read);
//! the laptop killed (the link drops); a new laptop session on the same endpoint (the gateway
//! reconnects by itself). Reported per phase: the drive commands' period jitter, and the states
//! the laptop received; and how long the new laptop waited for its first state.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, ExitCode, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow};
use clap::Args;

use crate::live::{Live, jitter_ms, office_graph};
use crate::stats::Spread;
use merlin_launch::graph::{Graph, Restart};

/// Options of `merlin bench-link`.
#[derive(Args, Debug, Clone)]
pub struct BenchLinkArgs {
    /// Seconds per phase.
    #[arg(long, default_value_t = 10.0)]
    pub phase_seconds: f64,
    /// Write the rows as JSON here.
    #[arg(long)]
    pub json: Option<std::path::PathBuf>,
}

/// One phase, measured.
#[derive(Debug, Clone, serde::Serialize)]
struct Phase {
    phase: &'static str,
    drive_commands: usize,
    jitter_median_ms: f64,
    jitter_p99_ms: f64,
    jitter_max_ms: f64,
    laptop_states: usize,
}

/// A laptop session: `merlin-topic echo state` over Zenoh, listening on `endpoint`; each state
/// line it prints is sent, as its arrival time, on the channel.
fn laptop(endpoint: &str) -> Result<(Child, mpsc::Receiver<Instant>)> {
    let exe = merlin_launch::supervisor::bin_dir().join("merlin-topic");
    let mut child = Command::new(&exe)
        .args(["--transport", "zenoh", "--zenoh-mode", "peer", "--zenoh-listen", endpoint, "echo", "state"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .with_context(|| format!("cannot start {}", exe.display()))?;
    let out = child.stdout.take().ok_or_else(|| anyhow!("no stdout of the laptop session"))?;
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for _ in BufReader::new(out).lines().map_while(Result::ok) {
            if tx.send(Instant::now()).is_err() {
                break;
            }
        }
    });
    Ok((child, rx))
}

/// Sends signal `sig` to `child`.
pub(crate) fn signal(child: &Child, sig: libc::c_int) -> Result<()> {
    // SAFETY: kill(2) on a child this process started and has not reaped.
    if unsafe { libc::kill(child.id() as libc::pid_t, sig) } != 0 {
        return Err(anyhow!("kill({}, {sig}): {}", child.id(), std::io::Error::last_os_error()));
    }
    Ok(())
}

/// Runs `merlin bench-link`.
pub fn run_bench_link(a: &BenchLinkArgs) -> Result<ExitCode> {
    if !(a.phase_seconds.is_finite() && a.phase_seconds >= 3.0) {
        return Err(anyhow!("--phase-seconds: at least 3, got {}", a.phase_seconds));
    }
    let dir = std::env::temp_dir().join(format!("merlin-bench-link-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| anyhow!("{}: {e}", dir.display()))?;
    let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let (mut first, mut arrivals) = laptop(&endpoint)?;
    let prefix = format!("bench-link-{}", std::process::id());
    let mut graph = office_graph(&dir, &prefix)?;
    // the shipped gateway, connecting to the laptop
    let mut gateway = Graph::shipped()?.node_mut("gateway")?.clone();
    gateway.args =
        vec!["--zenoh-connect".into(), endpoint.clone(), "--zenoh-mode".into(), "client".into(), "--plain-tcp-on-loopback".into()];
    gateway.restart = Restart::Never;
    graph.nodes.push(gateway);
    let mut live = Live::start(graph, &dir, "bench-link")?;
    let mut phases = Vec::new();
    let mut measure = |name: &'static str, live: &mut Live, arrivals: &mpsc::Receiver<Instant>| -> Result<()> {
        let mut stamps = live.drive_for(a.phase_seconds)?;
        let jitter = jitter_ms(&mut stamps);
        let Spread { median, p99, max } = Spread::of(&jitter);
        phases.push(Phase {
            phase: name,
            drive_commands: stamps.len(),
            jitter_median_ms: median,
            jitter_p99_ms: p99,
            jitter_max_ms: max,
            laptop_states: arrivals.try_iter().count(),
        });
        Ok(())
    };
    // the link up and the robot driving
    live.drive_for(3.0)?;
    let _ = arrivals.try_iter().count();
    measure("connected", &mut live, &arrivals)?;
    signal(&first, libc::SIGSTOP)?;
    measure("laptop stalled (SIGSTOP)", &mut live, &arrivals)?;
    signal(&first, libc::SIGKILL)?;
    let _ = first.wait();
    measure("laptop gone (SIGKILL)", &mut live, &arrivals)?;
    let back = Instant::now();
    let (mut second, again) = laptop(&endpoint)?;
    arrivals = again;
    let reconnect = arrivals.recv_timeout(Duration::from_secs(60)).map(|t| t.duration_since(back).as_secs_f64()).ok();
    measure("laptop back (new session)", &mut live, &arrivals)?;
    let _ = second.kill();
    let _ = second.wait();
    live.sup.stop();
    let _ = std::fs::remove_dir_all(&dir);
    println!("merlin bench-link: {} s per phase, the robot driving the office scene back and forth", a.phase_seconds);
    println!("| phase | drive commands | jitter median [ms] | p99 [ms] | max [ms] | states at the laptop |");
    println!("|---|---|---|---|---|---|");
    for p in &phases {
        println!(
            "| {} | {} | {:.3} | {:.3} | {:.3} | {} |",
            p.phase, p.drive_commands, p.jitter_median_ms, p.jitter_p99_ms, p.jitter_max_ms, p.laptop_states
        );
    }
    match reconnect {
        Some(s) => println!("the new laptop session's first state came {s:.2} s after it started (the gateway reconnected)"),
        None => println!("the new laptop session got no state within 60 s: the gateway did not reconnect"),
    }
    if let Some(p) = &a.json {
        let v = serde_json::json!({ "phases": phases, "reconnect_s": reconnect });
        std::fs::write(p, serde_json::to_string_pretty(&v)?).map_err(|e| anyhow!("{}: {e}", p.display()))?;
    }
    Ok(if reconnect.is_some() { ExitCode::SUCCESS } else { ExitCode::from(2) })
}
