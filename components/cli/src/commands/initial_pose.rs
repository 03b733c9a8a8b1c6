//! `merlin initial-pose X,Y,THETA`: tell a running graph's localisation where the robot is (the
//! particles start again around it), locally or over Zenoh, until it acknowledges.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use clap::Args;
use merlin_bus::node::Stamper;
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::{BusStatus, Frame, LocalisationStatus, Pose2, PoseEstimate, Status, topics};
use merlin_presets::parse_pose;

/// Options of `merlin initial-pose`.
#[derive(Args, Debug, Clone)]
pub struct InitialPoseArgs {
    /// The robot's pose X,Y,THETA [m, m, rad] in `map`.
    #[arg(allow_hyphen_values = true)]
    pub pose: String,
    /// Standard deviation of the position [m] (0: the localisation's default spread).
    #[arg(long, default_value_t = 0.0)]
    pub sigma_xy: f64,
    /// Standard deviation of the heading [rad] (0: the localisation's default spread).
    #[arg(long, default_value_t = 0.0)]
    pub sigma_theta: f64,
    /// Wait this long [s] for the localisation to acknowledge.
    #[arg(long, default_value_t = 10.0)]
    pub wait: f64,
    /// The graph to talk to, locally or over Zenoh.
    #[command(flatten)]
    pub node: NodeArgs,
}

/// Runs `merlin initial-pose`.
pub fn run(a: &InitialPoseArgs) -> Result<ExitCode> {
    let (x, y, theta) = parse_pose("initial-pose", &a.pose)?;
    let (vxy, vth) = (a.sigma_xy * a.sigma_xy, a.sigma_theta * a.sigma_theta);
    let mut p = PoseEstimate {
        header: Stamper::default().next(Frame::Map),
        pose: Pose2 { x, y, theta },
        covariance: [vxy, 0.0, 0.0, 0.0, vxy, 0.0, 0.0, 0.0, vth],
        ..Default::default()
    };
    p.validate().map_err(|e| anyhow!("initial pose: {e}"))?;
    let mut node = Node::start("initial-pose", &a.node)?;
    let mut status = node.bus.subscriber::<Status>(&topics::STATUS)?;
    let publ = node.bus.publisher::<PoseEstimate>(&topics::INITIAL_POSE)?;
    let sent_from = merlin_bus::node::now_ns();
    p.header.stamp_ns = sent_from;
    // once: each initial pose starts the particles again; a localisation that starts later
    // gets it from the topic's history
    publ.publish(&p)?;
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < a.wait && node.running() {
        node.tick();
        node.check(publ.serve());
        let refused = |s: &Status| s.is(LocalisationStatus::WrongFrame) || (s.node == "localisation" && s.is(BusStatus::BadMessage));
        if let Some(code) = super::answer(&mut status, sent_from, |s| s.is(LocalisationStatus::InitialPose), refused) {
            return Ok(code);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    eprintln!("merlin initial-pose: no acknowledgement within {} s (is the graph running with --prefix/--robot as given?)", a.wait);
    Ok(ExitCode::from(2))
}
