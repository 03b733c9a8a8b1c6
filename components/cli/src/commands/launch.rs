//! `merlin launch GRAPH`: start every node of a graph file on this host role, supervise it by its
//! restart policy and heartbeat, tell the graph what the supervisor saw, stop it all on Ctrl-C.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Result;
use clap::Args;
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::{Heartbeat, topics};
use merlin_launch::graph::{Graph, observers};
use merlin_launch::supervisor::Supervisor;
use merlin_launch::watch::{announce, print_events, stop_flag, stopped};
use merlin_viz::sinks::SinkArgs;

/// Options of `merlin launch`.
#[derive(Args, Debug, Clone)]
pub struct LaunchArgs {
    /// The graph file.
    pub graph: PathBuf,
    /// Start the nodes of this host role.
    #[arg(long, default_value = "robot")]
    pub host: String,
    /// Where the nodes' logs go.
    #[arg(long, default_value = "logs/latest")]
    pub log_dir: PathBuf,
    /// Rerun sinks of a `viz` node added to the graph (none: no viz node).
    #[command(flatten)]
    pub viz: SinkArgs,
    /// Record every message to this MCAP file (a `recorder` node added to the graph).
    #[arg(long)]
    pub record: Option<PathBuf>,
}

/// Runs `merlin launch`.
pub fn run(a: &LaunchArgs) -> Result<ExitCode> {
    let mut graph = Graph::load(&a.graph)?;
    let id = format!("{}-{}", graph.graph.prefix, merlin_bus::node::now_ns());
    let viz = a.viz.any().then(|| a.viz.to_args());
    let extra = observers(viz.as_deref(), a.record.as_deref(), &id, &[format!("graph={}", a.graph.display())]);
    graph.nodes.splice(0..0, extra);
    graph.validate()?;
    stop_flag();
    let t0 = Instant::now();
    // the supervisor's own node: it hears every heartbeat and tells the graph what it saw
    let mut watcher = Node::start("launch", &NodeArgs::local(&graph.graph.prefix, &graph.graph.robot))?;
    let mut heartbeats = watcher.bus.subscriber::<Heartbeat>(&topics::HEARTBEAT)?;
    let (mut sup, events) = Supervisor::start(graph, &a.host, &a.log_dir)?;
    print_events(&events, t0);
    eprintln!("merlin launch: running; logs in {}; Ctrl-C stops the graph", a.log_dir.display());
    while !stopped() {
        watcher.tick();
        for hb in heartbeats.drain().0 {
            sup.heartbeat(hb.pid);
        }
        let events = sup.poll();
        print_events(&events, t0);
        announce(&mut watcher, &events);
        std::thread::sleep(Duration::from_millis(20));
    }
    eprintln!("merlin launch: stopping");
    sup.stop();
    Ok(ExitCode::SUCCESS)
}
