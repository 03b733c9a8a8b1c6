//! What both simulators of this crate load, once: the sim backend of `merlin-bridge` and the
//! rover of `merlin-motor-emulator --world`. The robot, the simulator's settings, the
//! ground-truth world and the start, each error naming its file or option; and the header of
//! the range sensor's scans.

use std::path::Path;

use anyhow::{Result, anyhow, bail};
use merlin_bridge::SimConfig;
use merlin_interfaces::{Header, ScanHeader};
use merlin_maps::{LoadOptions, LoadedMap};
use merlin_planner::Robot;

/// A simulated rover's surroundings.
pub struct Simulated {
    /// The robot.
    pub robot: Robot,
    /// The simulator's settings.
    pub cfg: SimConfig,
    /// The ground truth.
    pub world: LoadedMap,
    /// Where the rover starts (x, y, theta).
    pub start: (f64, f64, f64),
}

/// Loads what a simulator needs from its options (`--robot`, `--sim-config`, `--world`,
/// `--cell-size`, `--start`).
pub fn load(
    robot: Option<&Path>,
    sim_config: Option<&Path>,
    world: Option<&Path>,
    cell_size: Option<f64>,
    start: Option<&str>,
) -> Result<Simulated> {
    let robot = merlin_presets::robot(robot)?;
    let cfg: SimConfig = merlin_presets::node_table(sim_config, "sim", merlin_presets::SIM)?;
    let name = sim_config.map_or("config/nodes/sim.toml".to_string(), |p| p.display().to_string());
    cfg.validate().map_err(|e| anyhow!("{name}: {e}"))?;
    let path = world.ok_or_else(|| anyhow!("--world FILE is required for the simulated rover (the ground truth)"))?;
    let world = merlin_maps::load(path, LoadOptions { unknown_is_obstacle: true, cell_size })
        .map_err(|e| anyhow!("--world {}: {e}", path.display()))?;
    let start = match (start, &world.scene) {
        (Some(s), _) => merlin_presets::parse_pose("start", s)?,
        (None, Some(sc)) => (sc.start.x, sc.start.y, sc.start.theta),
        (None, None) => bail!("--start X,Y,THETA is required for a world without its own start"),
    };
    Ok(Simulated { robot, cfg, world, start })
}

/// The fixed part of the range sensor's scans under `header`.
pub fn scan_header(cfg: &SimConfig, header: Header) -> ScanHeader {
    let n = cfg.beams.max(1);
    ScanHeader {
        header,
        angle_min: (-cfg.fov / 2.0) as f32,
        angle_increment: if n > 1 { (cfg.fov / (n - 1) as f64) as f32 } else { 0.0 },
        range_min: 0.02,
        range_max: cfg.range_max as f32,
    }
}
