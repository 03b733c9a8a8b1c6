//! `merlin-tracking`: follows the trajectory in a fixed-rate loop (50 Hz by default) with the
//! three-stage tracker, publishes drive commands and its stage and errors (`tracking`), asks the
//! planner for a replan when no correction manoeuvre brings the robot back, and reports.
//!
//! The map (for collision-checking manoeuvres) is turned into a collision checker on a worker
//! thread, so a large map never stalls the control loop.
//!
//! Status codes: 0 idle, 1 following (stage 1), 2 goal reached, 3 holding (planner replanning),
//! 4 replan asked (stage 3), 5 odometry stale, 6 correcting (stage 2), 20 trajectory rejected,
//! 21 map rejected, 900 bad message.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use clap::Parser;
use merlin_bus::node::{Stamper, now_ns};
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::{DriveCommand, Frame, Grid, Level, TrackingPhase, TrackingState, Trajectory, VehicleState, topics, validate};
use merlin_tracking::{Controller, Input, Phase, Tracker, TrackerConfig, Vehicle};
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

fn phase_message(p: Phase) -> TrackingPhase {
    match p {
        Phase::Idle => TrackingPhase::Idle,
        Phase::Following => TrackingPhase::Following,
        Phase::Correcting => TrackingPhase::Correcting,
        Phase::Replanning => TrackingPhase::Replanning,
        Phase::Holding => TrackingPhase::Holding,
        Phase::Reached => TrackingPhase::Reached,
    }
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
    let mut states = node.bus.subscriber::<VehicleState>(&topics::STATE)?;
    let mut trajectories = node.bus.subscriber::<Trajectory>(&topics::TRAJECTORY)?;
    let mut maps = node.bus.subscriber::<Grid>(&topics::MAP)?;
    let mut updates = node.bus.subscriber::<Grid>(&topics::MAP_UPDATE)?;
    let drive = node.bus.publisher::<DriveCommand>(&topics::DRIVE)?;
    let replan = node.bus.publisher::<VehicleState>(&topics::REPLAN)?;
    let tracking = node.bus.publisher::<TrackingState>(&topics::TRACKING)?;
    let (mut drive_stamp, mut replan_stamp, mut tracking_stamp) = (Stamper::default(), Stamper::default(), Stamper::default());
    let (grid_tx, checkers) = map_worker(robot.collision_footprint(), !a.unknown_free);
    let mut tracker = Tracker::new(cfg, Vehicle::of(&robot));
    let period = Duration::from_secs_f64(1.0 / cfg.rate_hz);
    let max_speed = robot.v_max.max(robot.reverse_speed());
    let mut state: Option<VehicleState> = None;
    let mut plan_id = 0u64;
    let mut next = Instant::now();
    node.status(Level::Ok, 0, "idle: no trajectory");
    while node.running() {
        node.tick();
        next += period;
        for sub in [&mut maps, &mut updates] {
            let (g, errors) = sub.latest();
            errors.iter().for_each(|e| node.report(e));
            if let Some(g) = g {
                let _ = grid_tx.send(g);
            }
        }
        while let Ok(built) = checkers.try_recv() {
            match built {
                Ok((_, checker)) => tracker.set_map(checker),
                Err(e) => node.status_always(Level::Error, 21, &format!("map rejected (manoeuvres checked against the previous one): {e}")),
            }
        }
        let (t, errors) = trajectories.latest();
        errors.iter().for_each(|e| node.report(e));
        if let Some(t) = t {
            let check = if t.points.is_empty() { Ok(()) } else { validate::trajectory(&t.points, max_speed, robot.max_steer) };
            match check {
                Ok(()) => {
                    plan_id = t.info.plan_id;
                    let n = t.points.len();
                    tracker.set_trajectory(t.points);
                    if n == 0 {
                        node.status_always(
                            Level::Warn,
                            3,
                            &format!("holding: trajectory {} is empty (planner replanning)", t.info.plan_id),
                        );
                    } else {
                        node.status_always(Level::Ok, 1, &format!("following trajectory {} ({n} points)", t.info.plan_id));
                    }
                }
                Err(e) => {
                    // a bad trajectory is not followed, nor is the one before it: hold still
                    tracker.set_trajectory(Vec::new());
                    node.status_always(Level::Error, 20, &format!("trajectory {} rejected, holding: {e}", t.info.plan_id))
                }
            }
        }
        let (s, errors) = states.latest();
        errors.iter().for_each(|e| node.report(e));
        if let Some(s) = s {
            match s.validate() {
                Ok(()) => state = Some(s),
                Err(e) => node.status_always(Level::Warn, 900, &format!("state rejected: {e}")),
            }
        }
        let fresh = state.filter(|s| now_ns().saturating_sub(s.header.stamp_ns) as f64 * 1e-9 <= cfg.state_timeout);
        let (speed, steer) = match fresh {
            None => {
                if state.is_some() {
                    node.status(Level::Warn, 5, "odometry stale: stopped");
                }
                (0.0, state.map_or(0.0, |s| s.phi))
            }
            Some(s) => {
                let before = tracker.phase();
                let input = Input { x: s.pose.x, y: s.pose.y, theta: s.pose.theta, phi: s.phi, dt: period.as_secs_f64() };
                let out = tracker.update(&input);
                let e = out.errors;
                if out.replan {
                    node.check(replan.publish(&VehicleState { header: replan_stamp.next(Frame::Map), ..s }));
                    node.status_always(
                        Level::Warn,
                        4,
                        &format!("stage 3 at point {}: {}; stopped, replan asked", out.index, tracker.replan_reason()),
                    );
                }
                if out.new_manoeuvre
                    && let Some(m) = tracker.manoeuvre()
                {
                    node.status_always(
                        Level::Warn,
                        6,
                        &format!(
                            "stage 2: deviated (cross-track {:.2} m, heading {:.2} rad), manoeuvre of {:.2} m back to point {}",
                            e.cross_track, e.heading, m.length, m.rejoin
                        ),
                    );
                }
                if out.phase == Phase::Reached && before != Phase::Reached {
                    node.status_always(
                        Level::Ok,
                        2,
                        &format!("goal reached: trajectory {plan_id} done at ({:.3}, {:.3}, {:.3})", s.pose.x, s.pose.y, s.pose.theta),
                    );
                }
                if out.phase == Phase::Following && before != Phase::Following {
                    node.status(Level::Ok, 1, "following");
                }
                let counts = tracker.counts();
                node.check(tracking.publish(&TrackingState {
                    header: tracking_stamp.next(Frame::Map),
                    plan_id,
                    phase: phase_message(out.phase),
                    stage: out.phase.stage(),
                    cross_track: e.cross_track,
                    heading: e.heading,
                    along: e.along,
                    index: out.index as u32,
                    corrections: counts.corrections,
                    replans: counts.replans,
                }));
                (out.speed, out.steer)
            }
        };
        node.check(drive.publish(&DriveCommand { header: drive_stamp.next(Frame::BaseLink), speed, steer }));
        if Instant::now() > next + period {
            // fell behind (the machine was busy): skip the lost cycles instead of bursting
            next = Instant::now();
        }
        node.sleep_until(next);
    }
    Ok(())
}
