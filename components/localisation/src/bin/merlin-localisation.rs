//! `merlin-localisation`: the pose of the robot in `map`, estimated by a particle filter from the
//! wheel odometry on `odom` and the range scans on `scan` against the map on `map`. Publishes the
//! state in `map` on `state` (every odometry reading, composed with the filter's map → odom
//! correction, while localised) and the estimate with its covariance on `pose` (every update).
//!
//! It starts from `--initial-pose`, or from the last estimate in `--state-file` (a restarted
//! node goes on where it was), or from an initial pose on `initial_pose` (`merlin initial-pose`),
//! or, with none of those, localises globally over the map's free space.
//!
//! The decisions are `merlin_localisation::LocalisationNode`'s (unit-tested there). Status codes:
//! `merlin_interfaces::LocalisationStatus`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use clap::Parser;
use merlin_bus::node::Stamper;
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::{
    BusStatus, Frame, Grid, Header, Level, LocalisationStatus, ParticleCloud, ParticlesHeader, Pose2, PoseEstimate, Scan, VehicleState,
    topics,
};
use merlin_localisation::{Action, LocalisationConfig, LocalisationNode};

/// Estimate the pose from odometry and scans against the map.
#[derive(Parser, Debug)]
#[command(name = "merlin-localisation", version, about)]
struct Args {
    #[command(flatten)]
    node: NodeArgs,
    /// Filter settings (TOML with a [localisation] table); default config/nodes/localisation.toml.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Start around this pose X,Y,THETA [m, m, rad] in `map` (the filter's initial spread).
    #[arg(long, allow_hyphen_values = true)]
    initial_pose: Option<String>,
    /// Save the estimate here at every update, and start from it when the file exists (newer
    /// than any --initial-pose: a restarted node goes on from where the robot was).
    #[arg(long)]
    state_file: Option<PathBuf>,
}

fn main() -> ExitCode {
    merlin_bus::node::exit_code("merlin-localisation", run(&Args::parse()))
}

fn run(a: &Args) -> Result<()> {
    let name = a.config.as_ref().map_or("config/nodes/localisation.toml".into(), |p| p.display().to_string());
    let cfg: LocalisationConfig = merlin_presets::node_table(a.config.as_deref(), "localisation", merlin_presets::LOCALISATION)?;
    cfg.validate().map_err(|e| anyhow!("{name}: {e}"))?;
    let saved = match &a.state_file {
        Some(p) if p.exists() => Some(merlin_presets::state_file::read(p, |e: &PoseEstimate| e.validate().map_err(|e| e.to_string()))?),
        _ => None,
    };
    let initial = match (&saved, &a.initial_pose) {
        (Some(s), _) => Some(*s),
        (None, Some(text)) => {
            let (x, y, theta) = merlin_presets::parse_pose("initial-pose", text)?;
            Some(PoseEstimate {
                header: Header { frame: Frame::Map, ..Default::default() },
                pose: Pose2 { x, y, theta },
                ..Default::default()
            })
        }
        (None, None) => None,
    };
    let mut node = Node::start("localisation", &a.node)?;
    node.stop_deadline(merlin_bus::node::STOP_DEADLINE);
    let state_pub = node.bus.publisher::<VehicleState>(&topics::STATE)?;
    let pose_pub = node.bus.publisher::<PoseEstimate>(&topics::POSE)?;
    let particles_pub = node.bus.publisher::<ParticleCloud>(&topics::PARTICLES)?;
    let mut odom = node.bus.subscriber::<VehicleState>(&topics::ODOM)?;
    let mut scans = node.bus.subscriber::<Scan>(&topics::SCAN)?;
    let mut maps = node.bus.subscriber::<Grid>(&topics::MAP)?;
    let mut initial_poses = node.bus.subscriber::<PoseEstimate>(&topics::INITIAL_POSE)?;
    let mut loc = LocalisationNode::new(cfg, initial.is_none());
    let mut actions = Vec::new();
    if let Some(p) = &initial {
        actions.extend(loc.on_initial_pose(p));
    }
    node.status(Level::Warn, LocalisationStatus::WaitingForMap, "waiting for the map");
    let (mut state_stamp, mut pose_stamp) = (Stamper::default(), Stamper::default());
    let mut particles_stamp = Stamper::default();
    while node.running() {
        node.tick();
        node.check(state_pub.serve());
        node.check(pose_pub.serve());
        let cycle = Instant::now() + Duration::from_millis(5);
        let (grid, errors) = maps.latest();
        errors.iter().for_each(|e| node.report(e));
        if let Some(g) = grid {
            match merlin_mapping::grid_from_message(&g) {
                Ok(grid) => actions.extend(loc.on_map(grid)),
                Err(e) => node.status_always(Level::Error, LocalisationStatus::MapRejected, &format!("map refused: {e}")),
            }
        }
        let (poses, errors) = initial_poses.drain();
        errors.iter().for_each(|e| node.report(e));
        for p in poses {
            match p.validate() {
                Ok(()) => actions.extend(loc.on_initial_pose(&p)),
                Err(e) => node.status_always(Level::Warn, BusStatus::BadMessage, &format!("initial pose rejected: {e}")),
            }
        }
        let (readings, errors) = odom.drain();
        errors.iter().for_each(|e| node.report(e));
        for s in readings {
            if let Err(e) = s.validate() {
                node.status_always(Level::Warn, BusStatus::BadMessage, &format!("odometry rejected: {e}"));
                continue;
            }
            actions.extend(loc.on_odom(&s));
        }
        // the newest scan, read in place; older ones waiting behind it are stale by now
        let mut rejected = None;
        let (_, errors) = scans.latest_view(|(info, ranges)| match info.validate() {
            Ok(()) => actions.extend(loc.on_scan(info, ranges)),
            Err(e) => rejected = Some(format!("scan rejected: {e}")),
        });
        errors.iter().for_each(|e| node.report(e));
        if let Some(why) = rejected {
            node.status_always(Level::Warn, BusStatus::BadMessage, &why);
        }
        for action in actions.drain(..) {
            match action {
                // numbered by this node (the odometry's numbers skip the readings of a lost filter)
                Action::State(state) => {
                    let header = Header { seq: state_stamp.next(Frame::Map).seq, ..state.header };
                    node.check(state_pub.publish(&VehicleState { header, ..state }))
                }
                Action::Status(r) => node.say(&r),
                Action::Particles(c) => {
                    let header = Header { seq: particles_stamp.next(Frame::Map).seq, ..c.info.header };
                    node.check(particles_pub.publish(&ParticleCloud { info: ParticlesHeader { header, ..c.info }, ..c }))
                }
                Action::Pose(p) => {
                    node.check(
                        pose_pub.publish(&PoseEstimate { header: Header { seq: pose_stamp.next(Frame::Map).seq, ..p.header }, ..p }),
                    );
                    if let Some(path) = &a.state_file
                        && let Err(e) = merlin_presets::state_file::write(path, &p)
                    {
                        node.status(
                            Level::Warn,
                            LocalisationStatus::StateNotSaved,
                            &format!("{}: cannot save the estimate: {e}", path.display()),
                        );
                    }
                }
            }
        }
        node.sleep_until(cycle);
    }
    Ok(())
}
