//! `merlin-mapping`: loads the map (scene JSON, map_server YAML or MovingAI), publishes it as an
//! occupancy grid on `map` (kept for late joiners), and with `--fuse-scans` keeps a live map:
//! each range scan ray-cast into log-odds beside the loaded map (the robot's footprint seen free),
//! the rectangle of cells that changed published on `map_update` at most every update period,
//! the whole live map every keyframe period. With `--empty-map` the map is all unknown: only its
//! bounds are the file's.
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
use merlin_mapping::node::{Action, MappingNode, UpdatePolicy};
use merlin_mapping::{LiveMap, LiveMapConfig, grid_to_message, region_to_message};
use merlin_maps::LoadOptions;
use merlin_world::Cell;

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
    /// Scans may clear the map's own obstacles too (a door found open); by default they stay.
    #[arg(long)]
    scans_clear_map: bool,
    /// Start from an all-unknown grid of the map's bounds (a world to be discovered).
    #[arg(long)]
    empty_map: bool,
    /// Shortest time between two map updates [s].
    #[arg(long, default_value_t = UpdatePolicy::default().period)]
    update_period: f64,
    /// The whole live map goes out on `map_update` this often once it differs from the loaded
    /// one, for nodes that joined late or lost an update [s] (0: never).
    #[arg(long, default_value_t = UpdatePolicy::default().keyframe_period)]
    keyframe_period: f64,
    /// Robot file (TOML with a [robot] table; default MERLIN): its real footprint is cleared of
    /// found obstacles at every fused scan.
    #[arg(long)]
    robot: Option<PathBuf>,
    /// Keep found obstacles under the robot's footprint (no footprint clearing).
    #[arg(long)]
    no_footprint_clearing: bool,
    /// Forget an obstacle that moved in where the map says free once no scan has hit it for this
    /// long [s] (out of view: what a person walking past left; `inf`: never). Those found where
    /// the map says unknown (`--empty-map`) are kept.
    #[arg(long, default_value_t = LiveMapConfig::default().forget_after)]
    forget_after: f64,
    /// A cell moved in when a beam had passed it and ended at least this much further on [m]
    /// before it was hit (nearer: the surface's own noise, an obstacle that was there).
    #[arg(long, default_value_t = LiveMapConfig::default().seen_through)]
    seen_through: f64,
}

fn main() -> ExitCode {
    merlin_bus::node::exit_code("merlin-mapping", run(&Args::parse()))
}

fn run(a: &Args) -> Result<()> {
    let loaded = merlin_maps::load(&a.map, LoadOptions { unknown_is_obstacle: true, cell_size: a.cell_size })?;
    let b = loaded.world.bounds;
    let resolution = a.resolution.unwrap_or_else(|| (b.width().max(b.height()) / 1024.0).clamp(0.025, 0.1));
    let mut grid = loaded.world.to_grid(resolution).with_context(|| format!("{}: cannot rasterise", a.map.display()))?;
    if a.empty_map {
        grid.cells.fill(Cell::Unknown);
    }
    for (flag, v) in [("--update-period", a.update_period), ("--keyframe-period", a.keyframe_period)] {
        if !(v.is_finite() && v >= 0.0) {
            anyhow::bail!("{flag}: must be a finite number >= 0 [s], got {v}");
        }
    }
    let mut node = Node::start("mapping", &a.node)?;
    node.stop_deadline(merlin_bus::node::STOP_DEADLINE);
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
    let cfg = LiveMapConfig {
        prior_fixed: !a.scans_clear_map,
        forget_after: a.forget_after,
        seen_through: a.seen_through,
        ..LiveMapConfig::default()
    };
    cfg.validate().map_err(|e| anyhow::anyhow!("--forget-after or --seen-through: {e}"))?;
    let live = LiveMap::new(grid, cfg);
    let mut mapping = MappingNode::new(live, UpdatePolicy { period: a.update_period, keyframe_period: a.keyframe_period });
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
            // each scan read in place, in shared memory: ray-cast, never copied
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
                Action::Publish(region) => {
                    node.check(update_pub.publish(&region_to_message(mapping.grid(), region, update_stamp.next(Frame::Map))))
                }
            }
        }
        node.sleep_until(cycle);
    }
    Ok(())
}
