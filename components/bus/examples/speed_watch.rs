//! A minimal merlin node: it reads the rover's `state`, and says on `status` when the speed
//! passes a limit (and when it is back under), with status codes of its own. Its heartbeat, stop
//! signal (Ctrl-C) and transport options come with [`Node`], as in every merlin process.
//!
//! ```sh
//! target/debug/merlin run --prefix demo --remote-goal &        # a graph to watch
//! cargo run -p merlin-bus --example speed_watch -- --prefix demo --limit 0.3
//! target/debug/merlin goal 11.2,15.2,0 --prefix demo           # and watch it drive
//! ```

use std::time::{Duration, Instant};

use clap::Parser;
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::{Level, VehicleState, status_codes, topics};

status_codes! {
    /// What this node reports.
    SpeedStatus for ["speed-watch"] {
        Under = 0: "at or under the limit",
        Over = 1: "over the limit",
    }
}

#[derive(Parser)]
struct Args {
    /// The graph to join: prefix, robot id, transport.
    #[command(flatten)]
    node: NodeArgs,
    /// Speed limit [m/s].
    #[arg(long, default_value_t = 0.5)]
    limit: f64,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let mut node = Node::start("speed-watch", &a.node)?;
    let mut states = node.bus.subscriber::<VehicleState>(&topics::STATE)?;
    let mut over = false;
    while node.running() {
        node.tick(); // the heartbeat
        let (received, errors) = states.drain();
        errors.iter().for_each(|e| node.report(e));
        for s in received.iter().filter(|s| s.validate().is_ok()) {
            if (s.v.abs() > a.limit) != over {
                over = !over;
                let (level, code) = if over { (Level::Warn, SpeedStatus::Over) } else { (Level::Ok, SpeedStatus::Under) };
                node.status_always(level, code, &format!("{:.2} m/s: {code:?} the limit of {} m/s", s.v, a.limit));
            }
        }
        node.sleep_until(Instant::now() + Duration::from_millis(20));
    }
    Ok(())
}
