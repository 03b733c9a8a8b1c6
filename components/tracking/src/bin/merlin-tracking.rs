//! `merlin-tracking`: follows the trajectory in a fixed-rate loop (50 Hz by default) with the
//! three-stage tracker, publishes drive commands and its stage and errors (`tracking`), asks the
//! planner for a replan when no correction manoeuvre brings the robot back, and reports. It holds
//! while an e-stop does, engages one when the robot runs away from its commands, and stops
//! when the newest range scan shows something on the path ahead (the scan guard).
//!
//! The map (for collision-checking manoeuvres) is turned into a collision checker on a worker
//! thread, so a large map never stalls the control loop.
//!
//! The decisions are `merlin_tracking::node::TrackingNode`'s (unit-tested there); this process
//! reads the bus, hands it each message, runs its cycle at the rate and publishes what it
//! answers. Status codes: `merlin_interfaces::TrackingStatus`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use clap::Parser;
use merlin_bus::node::{Stamper, now_ns};
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::{
    BusStatus, DriveCommand, EStop, Frame, Grid, Level, ReplanRequest, Scan, TrackingState, Trajectory, VehicleState, topics,
};
use merlin_tracking::node::{Action, TrackingNode};
use merlin_tracking::scan_guard::ScanGuard;
use merlin_tracking::{Tracker, TrackerConfig, Vehicle};
use merlin_world::CollisionChecker;

/// Follow the trajectory.
#[derive(Parser, Debug)]
#[command(name = "merlin-tracking", version, about)]
struct Args {
    #[command(flatten)]
    node: NodeArgs,
    /// Tracker settings (TOML with a [tracking] table); default config/nodes/tracking.toml.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Robot file (TOML with a [robot] table); default MERLIN.
    #[arg(long)]
    robot: Option<PathBuf>,
    /// Treat unknown map cells as free when checking manoeuvres (default: obstacles).
    #[arg(long)]
    unknown_free: bool,
}

fn main() -> ExitCode {
    merlin_bus::node::exit_code("merlin-tracking", run(&Args::parse()))
}

/// A map's collision checker with the map's stamp, or why the map was rejected.
type Built = Result<(u64, Arc<CollisionChecker>), String>;

/// Builds collision checkers from grids on a worker thread: send a grid, receive its checker.
fn map_worker(footprint: merlin_world::Footprint, unknown_is_obstacle: bool) -> (mpsc::Sender<Grid>, mpsc::Receiver<Built>) {
    let (grid_tx, grid_rx) = mpsc::channel::<Grid>();
    let (out_tx, out_rx) = mpsc::channel();
    std::thread::spawn(move || {
        while let Ok(mut g) = grid_rx.recv() {
            // only the newest of a burst matters
            while let Ok(newer) = grid_rx.try_recv() {
                g = newer;
            }
            let built =
                merlin_mapping::checker_from_message(&g, unknown_is_obstacle, footprint).map(|c| (g.info.header.stamp_ns, Arc::new(c)));
            if out_tx.send(built).is_err() {
                break;
            }
        }
    });
    (grid_tx, out_rx)
}

fn run(a: &Args) -> Result<()> {
    let robot = merlin_presets::robot(a.robot.as_deref())?;
    let cfg: TrackerConfig = merlin_presets::node_table(a.config.as_deref(), "tracking", merlin_presets::TRACKING)?;
    let name = a.config.as_ref().map_or("config/nodes/tracking.toml".to_string(), |p| p.display().to_string());
    cfg.validate().map_err(|e| anyhow!("{name}: {e}"))?;
    let mut node = Node::start("tracking", &a.node)?;
    node.stop_deadline(merlin_bus::node::STOP_DEADLINE);
    let mut states = node.bus.subscriber::<VehicleState>(&topics::STATE)?;
    let mut trajectories = node.bus.subscriber::<Trajectory>(&topics::TRAJECTORY)?;
    let mut maps = node.bus.subscriber::<Grid>(&topics::MAP)?;
    let mut updates = node.bus.subscriber::<Grid>(&topics::MAP_UPDATE)?;
    let mut estops = node.bus.subscriber::<EStop>(&topics::ESTOP)?;
    let mut teleop = node.bus.subscriber::<DriveCommand>(&topics::TELEOP)?;
    let mut scans = node.bus.subscriber::<Scan>(&topics::SCAN)?;
    let drive = node.bus.publisher::<DriveCommand>(&topics::DRIVE)?;
    let estop = node.bus.publisher::<EStop>(&topics::ESTOP)?;
    let replan = node.bus.publisher::<ReplanRequest>(&topics::REPLAN)?;
    let tracking = node.bus.publisher::<TrackingState>(&topics::TRACKING)?;
    let (mut drive_stamp, mut replan_stamp, mut tracking_stamp) = (Stamper::default(), Stamper::default(), Stamper::default());
    let mut estop_stamp = Stamper::default();
    let (grid_tx, checkers) = map_worker(robot.collision_footprint(), !a.unknown_free);
    let period = Duration::from_secs_f64(1.0 / cfg.rate_hz);
    let max_speed = robot.v_max.max(robot.reverse_speed());
    let mut tracking_node = TrackingNode::new(Tracker::new(cfg, Vehicle::of(&robot)), max_speed, robot.max_steer, cfg.state_timeout)
        .guarded(ScanGuard::new(cfg.scan_guard, robot.footprint));
    let mut map_copy = merlin_mapping::MapCopy::default();
    let mut actions = tracking_node.on_start();
    let mut next = Instant::now();
    while node.running() {
        node.tick();
        next += period;
        if let Some(g) = merlin_mapping::follow_map(&mut node, &mut map_copy, &mut maps, &mut updates) {
            let _ = grid_tx.send(g.clone());
        }
        while let Ok(built) = checkers.try_recv() {
            actions.extend(tracking_node.on_map(built.map(|(_, c)| c)));
        }
        let (es, errors) = estops.drain();
        errors.iter().for_each(|e| node.report(e));
        for e in &es {
            actions.extend(tracking_node.on_estop(e));
        }
        let (ts, errors) = teleop.drain();
        errors.iter().for_each(|e| node.report(e));
        if !ts.is_empty() {
            tracking_node.on_teleop();
        }
        let (t, errors) = trajectories.latest();
        errors.iter().for_each(|e| node.report(e));
        if let Some(t) = t {
            actions.extend(tracking_node.on_trajectory(t));
        }
        let (s, errors) = states.latest();
        errors.iter().for_each(|e| node.report(e));
        if let Some(s) = s {
            match s.validate() {
                Ok(()) => tracking_node.on_state(s),
                Err(e) => node.status_always(Level::Warn, BusStatus::BadMessage, &format!("state rejected: {e}")),
            }
        }
        // the newest scan, read in place in shared memory
        let mut rejected = None;
        let (_, errors) = scans.latest_view(|(info, ranges)| match info.validate() {
            Ok(()) => tracking_node.on_scan(info, ranges),
            Err(e) => rejected = Some(format!("scan rejected: {e}")),
        });
        errors.iter().for_each(|e| node.report(e));
        if let Some(why) = rejected {
            node.status_always(Level::Warn, BusStatus::BadMessage, &why);
        }
        let (mut command, cycle) = tracking_node.on_cycle(now_ns(), period.as_secs_f64());
        actions.extend(cycle);
        for action in actions.drain(..) {
            match action {
                Action::Status(r) => node.say(&r),
                Action::Replan(r) => node.check(replan.publish(&ReplanRequest { header: replan_stamp.next(Frame::Map), ..r })),
                Action::Tracking(t) => node.check(tracking.publish(&TrackingState { header: tracking_stamp.next(Frame::Map), ..t })),
                Action::EStop(e) => node.check(estop.publish(&EStop { header: estop_stamp.next(Frame::BaseLink), ..e })),
            }
        }
        command.header = drive_stamp.next(Frame::BaseLink);
        node.check(drive.publish(&command));
        node.check(estop.serve());
        if Instant::now() > next + period {
            // fell behind (the machine was busy): skip the lost cycles instead of bursting
            next = Instant::now();
        }
        node.sleep_until(next);
    }
    Ok(())
}
