//! `merlin estop --reason TEXT` (and `--release`): engage or release the e-stop of a running
//! graph, locally or over Zenoh (through the gateway), until the bridge acknowledges it. The
//! bridge latches an engaged stop until a release with a reason; the tracker holds meanwhile.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use clap::Args;
use merlin_bus::node::Stamper;
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::{BridgeStatus, EStop, Frame, GatewayStatus, Status, text, topics};

/// Options of `merlin estop`.
#[derive(Args, Debug, Clone)]
pub struct EStopArgs {
    /// Why (required: recorded with the stop, and a release without one is refused).
    #[arg(long)]
    pub reason: String,
    /// Release the e-stop instead of engaging it.
    #[arg(long)]
    pub release: bool,
    /// Wait this long [s] for the bridge to acknowledge.
    #[arg(long, default_value_t = 5.0)]
    pub wait: f64,
    /// The graph to talk to, locally or over Zenoh.
    #[command(flatten)]
    pub node: NodeArgs,
}

/// Runs `merlin estop`: 0 acknowledged, 2 refused or not acknowledged.
pub fn run(a: &EStopArgs) -> Result<ExitCode> {
    let e = EStop { header: Default::default(), engaged: !a.release, source: text("estop"), reason: text(&a.reason) };
    e.validate().map_err(|err| anyhow!("--reason: {err}"))?;
    let node = Node::start("estop", &a.node)?;
    let mut status = node.bus.subscriber::<Status>(&topics::STATUS)?;
    let publ = node.bus.publisher::<EStop>(&topics::ESTOP)?;
    let mut stamp = Stamper::default();
    let t0 = Instant::now();
    let sent_from = merlin_bus::node::now_ns();
    let mut next_send = Instant::now();
    let acked = if a.release { BridgeStatus::EStopReleased } else { BridgeStatus::EStopped };
    while t0.elapsed().as_secs_f64() < a.wait && node.running() {
        if Instant::now() >= next_send {
            publ.publish(&EStop { header: stamp.next(Frame::BaseLink), ..e })?;
            next_send = Instant::now() + Duration::from_millis(200);
        }
        let refused = |s: &Status| (a.release && s.is(BridgeStatus::EStopRejected)) || s.is(GatewayStatus::Rejected);
        if let Some(code) = super::answer(&mut status, sent_from, |s| s.is(acked), refused) {
            return Ok(code);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    eprintln!(
        "merlin estop: no acknowledgement from the bridge within {} s (is the graph running with --prefix/--robot as given?)",
        a.wait
    );
    Ok(ExitCode::from(2))
}
