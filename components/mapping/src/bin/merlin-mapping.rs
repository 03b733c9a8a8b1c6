//! `merlin-mapping`: loads the map (scene JSON, map_server YAML or MovingAI), publishes it as an
//! occupancy grid on `map` (kept for late joiners), and with `--fuse-scans` fuses the range scans
//! into it (clearing what it found under the robot's footprint), publishing the grid on
//! `map_update` whenever a scan added or cleared cells.
//!
//! The decisions are `merlin_mapping::node::MappingNode`'s (unit-tested there). Status codes:
//! `merlin_interfaces::MappingStatus`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Parser;
use merlin_bus::node::Stamper;
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::{BusStatus, ClearRequest, Frame, Grid, Level, MappingStatus, Scan, VehicleState, topics};
use merlin_mapping::node::{Action, MappingNode};
use merlin_mapping::{FusionConfig, ScanFuser, grid_to_message};
use merlin_maps::LoadOptions;

/// Publish the map; fuse range scans into it.
#[derive(Parser, Debug)]
#[command(name = "merlin-mapping", version, about)]
struct Args {
    #[command(flatten)]
    node: NodeArgs,
    /// The map: scene `.json`, map_server `.yaml` or MovingAI `.map`.
    #[arg(long)]
    map: PathBuf,
    /// Cell size [m] the grid of a scene is rasterised at (default: the larger side / 1024,
    /// within 0.025..0.1 m).
    #[arg(long)]
    resolution: Option<f64>,
    /// Cell size [m] of a MovingAI map.
    #[arg(long)]
    cell_size: Option<f64>,
    /// Fuse range scans into the map and publish map updates.
    #[arg(long)]
    fuse_scans: bool,
    /// Votes a cell needs to become an obstacle.
    #[arg(long, default_value_t = FusionConfig::default().min_hits)]
    min_hits: u16,
    /// Shortest time between two map updates [s].
    #[arg(long, default_value_t = 0.25)]
    update_period: f64,
    /// Robot file (TOML with a [robot] table; default MERLIN): its real footprint is cleared of
    /// found obstacles at every fused scan.
    #[arg(long)]
    robot: Option<PathBuf>,
    /// Keep found obstacles under the robot's footprint (no footprint clearing).
    #[arg(long)]
    no_footprint_clearing: bool,
}

fn main() -> ExitCode {
    merlin_bus::node::exit_code("merlin-mapping", run(&Args::parse()))
}

fn run(a: &Args) -> Result<()> {
    let loaded = merlin_maps::load(&a.map, LoadOptions { unknown_is_obstacle: true, cell_size: a.cell_size })?;
    let b = loaded.world.bounds;
    let resolution = a.resolution.unwrap_or_else(|| (b.width().max(b.height()) / 1024.0).clamp(0.025, 0.1));
    let grid = loaded.world.to_grid(resolution).with_context(|| format!("{}: cannot rasterise", a.map.display()))?;
    let mut node = Node::start("mapping", &a.node)?;
    let map_pub = node.bus.publisher::<Grid>(&topics::MAP)?;
    let update_pub = node.bus.publisher::<Grid>(&topics::MAP_UPDATE)?;
    let mut states = node.bus.subscriber::<VehicleState>(&topics::STATE)?;
    let mut scans = node.bus.subscriber::<Scan>(&topics::SCAN)?;
    let mut clears = node.bus.subscriber::<ClearRequest>(&topics::MAP_CLEAR)?;
    let mut stamp = Stamper::default();
    map_pub.publish(&grid_to_message(&grid, stamp.next(Frame::Map)))?;
    node.status(
        Level::Ok,
        MappingStatus::MapPublished,
        &format!("map {} published: {} x {} cells of {resolution} m", a.map.display(), grid.width, grid.height),
    );
    if a.min_hits == 0 {
        anyhow::bail!("--min-hits: must be at least 1");
    }
    if !(a.update_period.is_finite() && a.update_period >= 0.0) {
        anyhow::bail!("--update-period: must be a finite number >= 0 [s], got {}", a.update_period);
    }
    let fuser = ScanFuser::new(grid, FusionConfig { min_hits: a.min_hits, ..FusionConfig::default() });
    let mut mapping = MappingNode::new(fuser, a.update_period);
    if !a.no_footprint_clearing {
        mapping = mapping.clearing(merlin_presets::robot(a.robot.as_deref()).context("--robot")?.footprint);
    }
    let mut update_stamp = Stamper::default();
    let epoch = Instant::now();
    while node.running() {
        node.tick();
        node.check(map_pub.serve());
        node.check(update_pub.serve());
        let cycle = Instant::now() + Duration::from_millis(20);
        let (all, errors) = states.drain();
        errors.iter().for_each(|e| node.report(e));
        for s in all {
            match s.validate() {
                Ok(()) => mapping.on_state(s),
                Err(e) => node.status_always(Level::Warn, BusStatus::BadMessage, &format!("state rejected: {e}")),
            }
        }
        let mut actions = Vec::new();
        let (all, errors) = clears.drain();
        errors.iter().for_each(|e| node.report(e));
        for c in all {
            match c.validate() {
                Ok(()) if a.fuse_scans => actions.extend(mapping.on_clear(&c)),
                Ok(()) => {
                    node.status_always(Level::Warn, MappingStatus::FindingsCleared, "asked to forget findings: none, scans are not fused")
                }
                Err(e) => node.status_always(Level::Warn, BusStatus::BadMessage, &format!("clear request rejected: {e}")),
            }
        }
        if a.fuse_scans {
            // each scan read in place, in shared memory: fused, never copied
            let mut rejected = Vec::new();
            let errors = scans.drain_view(|(info, ranges)| match info.validate() {
                Ok(()) => actions.extend(mapping.on_scan_view(info, ranges)),
                Err(e) => rejected.push(format!("scan rejected: {e}")),
            });
            errors.iter().for_each(|e| node.report(e));
            for why in rejected {
                node.status_always(Level::Warn, BusStatus::BadMessage, &why);
            }
            actions.extend(mapping.on_tick(epoch.elapsed().as_secs_f64()));
        }
        for action in actions {
            match action {
                Action::Status(r) => node.say(&r),
                Action::PublishUpdate => node.check(update_pub.publish(&grid_to_message(mapping.grid(), update_stamp.next(Frame::Map)))),
            }
        }
        node.sleep_until(cycle);
    }
    Ok(())
}
