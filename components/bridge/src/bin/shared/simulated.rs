//! What both simulators of this crate share, once: the sim backend of `merlin-bridge` and the
//! rover of `merlin-motor-emulator --world`. Their options ([`WorldArgs`]) and what those load
//! (the robot, the simulator's settings, the ground-truth world and the start, each error naming
//! its file or option), and the sensors they publish each step ([`Sensors`]: the wheel
//! odometry, the truth, the range scans, and where the sim stands in for localisation the
//! localised state).

use std::path::PathBuf;

use anyhow::{Result, anyhow, bail};
use merlin_bridge::{SimConfig, SimVehicle};
use merlin_bus::node::Stamper;
use merlin_bus::{Node, Pub};
use merlin_interfaces::{Frame, Header, Pose2, Scan, ScanHeader, VehicleState, topics};
use merlin_maps::{LoadOptions, LoadedMap};
use merlin_planner::{Robot, State};
use merlin_world::movers::FIRST_MOTION_SPEED;

/// The options of a simulated rover.
#[derive(clap::Args, Debug)]
pub struct WorldArgs {
    /// Ground-truth world of the simulated rover: scene `.json`, map_server `.yaml` or MovingAI `.map`.
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Cell size [m] of a MovingAI world.
    #[arg(long)]
    pub cell_size: Option<f64>,
    /// Start pose X,Y,THETA (default: the scene's start; wheel odometry starts here too).
    #[arg(long, allow_hyphen_values = true)]
    pub start: Option<String>,
    /// Simulator settings (TOML with a [sim] table); default config/nodes/sim.toml.
    #[arg(long)]
    pub sim_config: Option<PathBuf>,
    /// Robot file (TOML with a [robot] table); default MERLIN.
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// Shove the true pose T seconds after the robot first moves, by DX, DY [m] (map frame) and
    /// DTHETA [rad]: a forced deviation for tests (repeatable).
    #[arg(long, value_name = "T,DX,DY,DTHETA", allow_hyphen_values = true)]
    pub push: Vec<String>,
}

/// The `--push`es still to come, timed from the rover's first motion.
pub struct Pushes {
    left: Vec<merlin_bridge::Push>,
    moving_since: Option<std::time::Instant>,
}

impl Pushes {
    /// The pushes of `--push`; a malformed one is an error naming the option.
    pub fn parse(args: &[String]) -> Result<Self> {
        let left = args.iter().map(|p| merlin_bridge::Push::parse(p)).collect::<Result<Vec<_>, String>>().map_err(|e| anyhow!(e))?;
        Ok(Pushes { left, moving_since: None })
    }

    /// After a step at `speed` [m/s] (the clock starts at the first that is not zero): shoves the
    /// rover by every push that is due, and says what each did.
    pub fn apply(&mut self, speed: f64, vehicle: &mut SimVehicle) -> Vec<String> {
        if speed != 0.0 && self.moving_since.is_none() {
            self.moving_since = Some(std::time::Instant::now());
        }
        let Some(t0) = self.moving_since else { return Vec::new() };
        let elapsed = t0.elapsed().as_secs_f64();
        let (due, later): (Vec<_>, Vec<_>) = self.left.drain(..).partition(|p| elapsed >= p.at);
        self.left = later;
        due.iter()
            .map(|p| {
                vehicle.push(p.dx, p.dy, p.dtheta);
                format!("sim: pushed by ({:.2} m, {:.2} m, {:.2} rad) {:.1} s after the start", p.dx, p.dy, p.dtheta, p.at)
            })
            .collect()
    }
}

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

/// Loads what a simulator needs from its options.
pub fn load(a: &WorldArgs) -> Result<Simulated> {
    let (sim_config, cell_size) = (a.sim_config.as_deref(), a.cell_size);
    let robot = merlin_presets::robot(a.robot.as_deref())?;
    let cfg: SimConfig = merlin_presets::node_table(sim_config, "sim", merlin_presets::SIM)?;
    let name = sim_config.map_or("config/nodes/sim.toml".to_string(), |p| p.display().to_string());
    cfg.validate().map_err(|e| anyhow!("{name}: {e}"))?;
    let path = a.world.as_deref().ok_or_else(|| anyhow!("--world FILE is required for the simulated rover (the ground truth)"))?;
    let world = merlin_maps::load(path, LoadOptions { unknown_is_obstacle: true, cell_size })
        .map_err(|e| anyhow!("--world {}: {e}", path.display()))?;
    let start = match (a.start.as_deref(), &world.scene) {
        (Some(s), _) => merlin_presets::parse_pose("start", s)?,
        (None, Some(sc)) => (sc.start.x, sc.start.y, sc.start.theta),
        (None, None) => bail!("--start X,Y,THETA is required for a world without its own start"),
    };
    Ok(Simulated { robot, cfg, world, start })
}

/// Where a simulated rover's pose comes from.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseSource {
    /// Nothing here: `merlin-localisation` estimates it from the odometry and the scans (a real rover).
    None,
    /// The sim stands in for localisation: the true pose plus noise on `state`.
    Sim,
}

/// A vehicle state message of `s` at speed `v` in `frame`.
pub fn state_msg(stamp: &mut Stamper, frame: Frame, s: State, v: f64) -> VehicleState {
    VehicleState { header: stamp.next(frame), pose: Pose2 { x: s.x, y: s.y, theta: s.theta }, v, phi: s.phi }
}

/// The sensors of a simulated rover on the bus: every step the wheel odometry in `odom` (unless
/// a serial bridge reports it) and the truth (for the judges), every tenth of a second a range
/// scan; with [`PoseSource::Sim`] also the localised state in `map`.
pub struct Sensors {
    state: Option<Pub<VehicleState>>,
    odom: Option<Pub<VehicleState>>,
    truth: Pub<VehicleState>,
    scan: Pub<Scan>,
    stamps: [Stamper; 4],
    scan_every: u64,
    step: u64,
    /// The stamp of the first true state in motion: the movers' clock starts there.
    first_moved_ns: Option<u64>,
}

impl Sensors {
    /// The publishers, on `node`, of a rover stepped at `vehicle.dt()`; `odometry`: publish the
    /// wheel odometry (false where the motor controller reports it to a serial bridge).
    pub fn new(node: &Node, vehicle: &SimVehicle, pose: PoseSource, odometry: bool) -> Result<Self> {
        Ok(Self {
            state: (pose == PoseSource::Sim).then(|| node.bus.publisher(&topics::STATE)).transpose()?,
            odom: odometry.then(|| node.bus.publisher(&topics::ODOM)).transpose()?,
            truth: node.bus.publisher(&topics::TRUTH)?,
            scan: node.bus.publisher(&topics::SCAN)?,
            stamps: Default::default(),
            scan_every: (0.1 / vehicle.dt()).round().max(1.0) as u64,
            step: 0,
            first_moved_ns: None,
        })
    }

    /// Publishes what the sensors see after one step of `vehicle` in `world`.
    pub fn publish(&mut self, node: &mut Node, vehicle: &mut SimVehicle, world: &LoadedMap, cfg: &SimConfig) {
        self.step += 1;
        let [state_stamp, odom_stamp, truth_stamp, scan_stamp] = &mut self.stamps;
        let v = vehicle.wheel_speed();
        let truth = state_msg(truth_stamp, Frame::Map, vehicle.truth(), v * (1.0 - cfg.slip));
        node.check(self.truth.publish(&truth));
        if self.first_moved_ns.is_none() && truth.v.abs() > FIRST_MOTION_SPEED {
            self.first_moved_ns = Some(truth.header.stamp_ns);
        }
        // every sensor of a step stamped alike: the instant the truth was
        let at = |mut m: VehicleState| {
            m.header.stamp_ns = truth.header.stamp_ns;
            m
        };
        if let Some(p) = &self.odom {
            let (o, speed) = vehicle.odometry();
            node.check(p.publish(&at(state_msg(odom_stamp, Frame::Odom, o, speed))));
        }
        if let Some(p) = &self.state {
            node.check(p.publish(&at(state_msg(state_stamp, Frame::Map, vehicle.localised(), v))));
        }
        if self.step.is_multiple_of(self.scan_every) {
            // the scene's movers where they are now (their clock starts when the robot first moves)
            let t = self.first_moved_ns.map_or(0.0, |t0| truth.header.stamp_ns.saturating_sub(t0) as f64 * 1e-9);
            let movers = world.scene.as_ref().map_or(&[][..], |s| &s.movers[..]);
            let discs: Vec<([f64; 2], f64)> = movers.iter().map(|m| (m.at(t), m.radius)).collect();
            let ranges = vehicle.scan_among(&world.world, &discs);
            // stamped as the odometry and the truth of this step: the pose the scan was taken from
            let header = Header { stamp_ns: truth.header.stamp_ns, ..scan_stamp.next(Frame::BaseLink) };
            node.check(self.scan.publish(&Scan { info: scan_header(cfg, header), ranges }));
        }
    }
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
