//! `merlin goal X,Y,THETA`: send a goal to a running graph, locally or over Zenoh, until the
//! planner (or the gateway) acknowledges it.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use clap::Args;
use merlin_bus::node::Stamper;
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::{Frame, GatewayStatus, Goal, PlanningStatus, Pose2, Status, topics};
use merlin_presets::parse_pose;

/// Options of `merlin goal`.
#[derive(Args, Debug, Clone)]
pub struct GoalArgs {
    /// Goal pose X,Y,THETA [m, m, rad].
    #[arg(allow_hyphen_values = true)]
    pub pose: String,
    /// Position tolerance [m].
    #[arg(long, default_value_t = 0.5)]
    pub pos_tol: f64,
    /// Heading tolerance [rad] (negative: any heading).
    #[arg(long, default_value_t = std::f64::consts::FRAC_PI_4, allow_hyphen_values = true)]
    pub yaw_tol: f64,
    /// Wait this long [s] for the planner (or the gateway) to acknowledge.
    #[arg(long, default_value_t = 10.0)]
    pub wait: f64,
    /// The graph to talk to, locally or over Zenoh.
    #[command(flatten)]
    pub node: NodeArgs,
}

/// Runs `merlin goal`.
pub fn run(a: &GoalArgs) -> Result<ExitCode> {
    let (x, y, theta) = parse_pose("goal", &a.pose)?;
    let node = Node::start("goal", &a.node)?;
    let mut status = node.bus.subscriber::<Status>(&topics::STATUS)?;
    let publ = node.bus.publisher::<Goal>(&topics::GOAL)?;
    let mut stamp = Stamper::default();
    let g = Goal {
        header: stamp.next(Frame::Map),
        pose: Pose2 { x, y, theta },
        pos_tol: a.pos_tol,
        yaw_tol: if a.yaw_tol < 0.0 { std::f64::consts::PI } else { a.yaw_tol },
        heading_free: a.yaw_tol < 0.0,
    };
    g.validate().map_err(|e| anyhow!("goal: {e}"))?;
    let t0 = Instant::now();
    let sent_from = merlin_bus::node::now_ns();
    let mut next_send = Instant::now();
    while t0.elapsed().as_secs_f64() < a.wait && node.running() {
        if Instant::now() >= next_send {
            publ.publish(&Goal { header: stamp.next(Frame::Map), ..g })?;
            next_send = Instant::now() + Duration::from_millis(500);
        }
        let accepted = |s: &Status| s.is(PlanningStatus::GoalAccepted) || s.is(GatewayStatus::GoalAccepted);
        let refused = |s: &Status| s.is(PlanningStatus::GoalRejected) || s.is(GatewayStatus::Rejected);
        if let Some(code) = super::answer(&mut status, sent_from, accepted, refused) {
            return Ok(code);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    eprintln!("merlin goal: no acknowledgement within {} s (is the graph running with --prefix/--robot as given?)", a.wait);
    Ok(ExitCode::from(2))
}
