//! `merlin-viz`: the graph's only Rerun writer. Subscribes to every topic (locally, or over
//! Zenoh from a laptop) and streams the picture to a viewer, a gRPC server for viewers that
//! connect later, and/or an `.rrd` file. The nodes never wait for it: it is a subscriber like
//! any other, and a slow viewer only slows this process.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Parser;
use merlin_bus::any::TopicSubscriber;
use merlin_bus::node::now_ns;
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::{Level, VizStatus, topics};
use merlin_viz::Painter;
use merlin_viz::sinks::{SinkArgs, open};

/// Stream the graph to Rerun.
#[derive(Parser, Debug)]
#[command(name = "merlin-viz", version, about)]
struct Args {
    #[command(flatten)]
    node: NodeArgs,
    #[command(flatten)]
    sinks: SinkArgs,
    /// Robot file (TOML with a [robot] table) for the footprint; default MERLIN.
    #[arg(long)]
    robot: Option<std::path::PathBuf>,
}

fn main() -> ExitCode {
    merlin_bus::node::exit_code("merlin-viz", run(&Args::parse()))
}

fn run(a: &Args) -> Result<()> {
    let robot = merlin_presets::robot(a.robot.as_deref())?;
    let rec = open(&a.sinks)?;
    let mut painter = Painter::under(rec, robot.footprint, &a.sinks.entity_root).context("cannot start the Rerun stream")?;
    let mut node = Node::start("viz", &a.node)?;
    let mut subs = topics::ALL.iter().map(|t| TopicSubscriber::new(&node.bus, t)).collect::<Result<Vec<_>, _>>()?;
    node.status(Level::Ok, VizStatus::Streaming, "streaming to Rerun");
    let mut failures = 0u64;
    while node.running() {
        node.tick();
        for sub in &mut subs {
            let (ms, errors) = sub.drain();
            errors.iter().for_each(|e| node.report(e));
            let t = now_ns();
            for m in ms {
                if let Err(e) = painter.show(&sub.topic, &m, t) {
                    failures += 1;
                    node.status_always(Level::Warn, VizStatus::NotDrawn, &format!("Rerun: {e} ({failures} messages not drawn)"));
                }
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    painter.stream().flush_with_timeout(Duration::from_secs(5)).context("flushing the Rerun stream")?;
    let s = &painter.stats;
    eprintln!("merlin-viz: {} messages drawn, {} rejected", s.drawn, s.rejected);
    Ok(())
}
