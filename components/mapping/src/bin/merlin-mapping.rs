//! `merlin-mapping`: loads the map (scene JSON, map_server YAML or MovingAI), publishes it as an
//! occupancy grid on `map` (kept for late joiners), and with `--fuse-scans` fuses the range scans
//! into it, publishing the grid on `map_update` whenever a scan added obstacles.
//!
//! Status codes: `merlin_interfaces::MappingStatus`.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Parser;
use merlin_bus::node::Stamper;
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::{BusStatus, Frame, Grid, Level, MappingStatus, Scan, VehicleState, topics};
use merlin_mapping::{FusionConfig, ScanFuser, grid_to_message};
use merlin_maps::LoadOptions;

/// States kept to match scans against (1 s of a 100 Hz bridge).
const HISTORY: usize = 100;
/// A scan is fused only at a state stamped within this of it [ns].
const MAX_SKEW_NS: u64 = 20_000_000;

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
    let mut fuser = ScanFuser::new(grid, FusionConfig { min_hits: a.min_hits, ..FusionConfig::default() });
    // recent states, to fuse each scan at the pose it was taken from (matched by stamp)
    let mut history: VecDeque<VehicleState> = VecDeque::with_capacity(HISTORY);
    let (mut dirty, mut added_total, mut last_update) = (false, 0usize, Instant::now() - Duration::from_secs(3600));
    let mut update_stamp = Stamper::default();
    while node.running() {
        node.tick();
        node.check(map_pub.serve());
        node.check(update_pub.serve());
        let cycle = Instant::now() + Duration::from_millis(20);
        let (all, errors) = states.drain();
        for e in errors {
            node.report(&e);
        }
        for s in all {
            match s.validate() {
                Ok(()) => {
                    if history.len() == HISTORY {
                        history.pop_front();
                    }
                    history.push_back(s);
                }
                Err(e) => node.status_always(Level::Warn, BusStatus::BadMessage, &format!("state rejected: {e}")),
            }
        }
        if a.fuse_scans {
            let (all, errors) = scans.drain();
            for e in errors {
                node.report(&e);
            }
            for scan in all {
                if let Err(e) = scan.info.validate() {
                    node.status_always(Level::Warn, BusStatus::BadMessage, &format!("scan rejected: {e}"));
                    continue;
                }
                let stamp = scan.info.header.stamp_ns;
                let Some(p) = history.iter().min_by_key(|s| s.header.stamp_ns.abs_diff(stamp)).copied() else {
                    node.status(Level::Warn, MappingStatus::NoOdometry, "scans arrive but no odometry yet: not fused");
                    continue;
                };
                if p.header.stamp_ns.abs_diff(stamp) > MAX_SKEW_NS {
                    node.status(Level::Warn, MappingStatus::NoOdometry, "no odometry within 20 ms of a scan: not fused");
                    continue;
                }
                let added = fuser.fuse(p.pose.x, p.pose.y, p.pose.theta, &scan);
                if !added.is_empty() {
                    added_total += added.len();
                    dirty = true;
                }
            }
            if dirty && last_update.elapsed().as_secs_f64() >= a.update_period {
                node.check(update_pub.publish(&grid_to_message(fuser.grid(), update_stamp.next(Frame::Map))));
                node.status_always(
                    Level::Ok,
                    MappingStatus::MapUpdated,
                    &format!("map updated: {added_total} cells found by the range sensor"),
                );
                dirty = false;
                last_update = Instant::now();
            }
        }
        node.sleep_until(cycle);
    }
    Ok(())
}
