//! `merlin-tracking`: follows the trajectory in a fixed-rate loop (50 Hz by default), publishes
//! drive commands, asks the planner for a replan when the robot leaves the path, and reports its
//! phase and errors.
//!
//! Status codes: 0 idle, 1 following, 2 goal reached, 3 holding (planner replanning),
//! 4 deviated (replan asked), 5 odometry stale, 20 trajectory rejected, 900 bad message.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use clap::Parser;
use merlin_bus::node::{Stamper, now_ns};
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::{DriveCommand, Frame, Level, Trajectory, VehicleState, topics, validate};
use merlin_tracking::{Phase, Tracker, TrackerConfig, Vehicle};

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
}

fn main() -> ExitCode {
    merlin_bus::node::exit_code("merlin-tracking", run(&Args::parse()))
}

const DEFAULT: &str = include_str!("../../../../config/nodes/tracking.toml");

fn run(a: &Args) -> Result<()> {
    let robot = merlin_presets::robot(a.robot.as_deref())?;
    let cfg: TrackerConfig = merlin_presets::table(a.config.as_deref(), "tracking", "config/nodes/tracking.toml", DEFAULT)?;
    let name = a.config.as_ref().map_or("config/nodes/tracking.toml".to_string(), |p| p.display().to_string());
    cfg.validate().map_err(|e| anyhow!("{name}: {e}"))?;
    let mut node = Node::start("tracking", &a.node)?;
    let mut states = node.bus.subscriber::<VehicleState>(&topics::STATE)?;
    let mut trajectories = node.bus.subscriber::<Trajectory>(&topics::TRAJECTORY)?;
    let drive = node.bus.publisher::<DriveCommand>(&topics::DRIVE)?;
    let replan = node.bus.publisher::<VehicleState>(&topics::REPLAN)?;
    let (mut drive_stamp, mut replan_stamp) = (Stamper::default(), Stamper::default());
    let mut tracker = Tracker::new(cfg, Vehicle { wheelbase: robot.wheelbase, max_steer: robot.max_steer });
    let period = Duration::from_secs_f64(1.0 / cfg.rate_hz);
    let max_speed = robot.v_max.max(robot.reverse_speed());
    let mut state: Option<VehicleState> = None;
    let mut plan_id = None;
    let mut next = Instant::now();
    node.status(Level::Ok, 0, "idle: no trajectory");
    while node.running() {
        node.tick();
        next += period;
        let (t, errors) = trajectories.latest();
        errors.iter().for_each(|e| node.report(e));
        if let Some(t) = t {
            let check = if t.points.is_empty() { Ok(()) } else { validate::trajectory(&t.points, max_speed, robot.max_steer) };
            match check {
                Ok(()) => {
                    plan_id = Some(t.info.plan_id);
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
                let out = tracker.update(s.pose.x, s.pose.y, s.pose.theta, s.phi, period.as_secs_f64());
                if out.replan {
                    node.check(replan.publish(&VehicleState { header: replan_stamp.next(Frame::Map), ..s }));
                    let e = out.errors;
                    node.status_always(
                        Level::Warn,
                        4,
                        &format!(
                            "deviated at point {} (cross-track {:.2} m, along {:.2} m, heading {:.2} rad): stopped, replan asked",
                            out.index, e.cross_track, e.along, e.heading
                        ),
                    );
                }
                if out.phase == Phase::Reached && before != Phase::Reached {
                    node.status_always(
                        Level::Ok,
                        2,
                        &format!(
                            "goal reached: trajectory {} done at ({:.3}, {:.3}, {:.3})",
                            plan_id.unwrap_or(0),
                            s.pose.x,
                            s.pose.y,
                            s.pose.theta
                        ),
                    );
                }
                if out.phase == Phase::Following && before != Phase::Following {
                    node.status(Level::Ok, 1, "following");
                }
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
