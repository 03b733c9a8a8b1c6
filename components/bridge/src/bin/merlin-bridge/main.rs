//! `merlin-bridge`: the only process that moves the robot. It takes drive commands from the bus,
//! enforces the robot's limits and the command watchdog (no fresh command within `cmd_timeout`
//! means speed zero, latched until a fresh command arrives), and drives either the simulated
//! rover (`--backend sim`: the model at ≥ 100 Hz with servo lag, quantisation, bias, slip,
//! noise and a range sensor against a ground-truth world) or MERLIN's motor controller over a
//! serial line (`--backend serial`, protocol in `merlin_bridge::serial`).
//!
//! Who drives: an engaged e-stop (`estop`, latched until a release with a reason) over an
//! operator's `teleop` commands while fresh (a 0.2 s dead-man) over the tracker's `drive`
//! (`merlin_bridge::arbiter`).
//!
//! Publishes the wheel odometry in `odom` (sim: on `odom`, with `--pose sim` also the localised
//! pose in `map` on `state`; serial: on `state`, or on `odom` with `--odometry-topic odom`),
//! `scan` (sim), `truth` (sim: the true state, for evaluation only) and its status.
//!
//! Status codes: `merlin_interfaces::BridgeStatus`.

mod serial_port;
#[path = "../shared/simulated.rs"]
mod simulated;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use clap::Parser;
use merlin_bridge::serial::{CONTROLLER_ESTOPPED, DeadReckoning, FromController, ToController};
use merlin_bridge::{Actuation, Arbiter, DEAD_MAN, Limits, SimSnapshot, SimVehicle};
use merlin_bus::node::Stamper;
use merlin_bus::{Node, NodeArgs, Pub};
use merlin_interfaces::{BridgeStatus, BusStatus, DriveCommand, EStop, Frame, Level, VehicleState, topics};
use merlin_planner::State;

/// Drive the robot: simulated, or MERLIN's motor controller.
#[derive(Parser, Debug)]
#[command(name = "merlin-bridge", version, about)]
struct Args {
    #[command(flatten)]
    node: NodeArgs,
    /// `sim` (the simulated rover) or `serial` (MERLIN's motor controller).
    #[arg(long, default_value = "sim")]
    backend: String,
    /// The simulated rover (sim backend), the robot and the start (both backends).
    #[command(flatten)]
    sim: simulated::WorldArgs,
    /// Sim backend: save the rover's physical state here every step, and resume from it when the
    /// file exists at the start (a restarted bridge drives on the same rover from where it stood).
    #[arg(long)]
    state_file: Option<PathBuf>,
    /// Sim backend: where the pose comes from: `none` (the rover's sensors only: wheel odometry
    /// on `odom`, scans; `merlin-localisation` estimates the pose) or `sim` (the sim also stands in
    /// for a localisation: the true pose plus noise on `state`).
    #[arg(long, value_enum, default_value_t = simulated::PoseSource::None)]
    pose: simulated::PoseSource,
    /// Command watchdog timeout [s].
    #[arg(long, default_value_t = 0.2)]
    cmd_timeout: f64,
    /// Serial device of the motor controller (serial backend).
    #[arg(long)]
    device: Option<PathBuf>,
    /// Baud rate of the serial device.
    #[arg(long, default_value_t = 115200)]
    baud: u32,
    /// Control rate of the serial backend [Hz].
    #[arg(long, default_value_t = 100.0)]
    serial_rate: f64,
    /// Serial backend: the topic of the wheel odometry, `state` (the robot's pose, when nothing
    /// else localises it) or `odom` (beside a localisation, or the simulated rover, on `state`).
    #[arg(long, default_value = "state")]
    odometry_topic: String,
    /// Serial backend: wait this long [s] for the device to appear (a rover started beside).
    #[arg(long, default_value_t = 5.0)]
    device_wait: f64,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let r = match args.backend.as_str() {
        "sim" => run_sim(&args),
        "serial" => run_serial(&args),
        other => Err(anyhow!("--backend: {other:?} is not sim or serial")),
    };
    merlin_bus::node::exit_code("merlin-bridge", r)
}

/// The commands side, shared by both backends: e-stop, teleop and tracker arbitrated, limits,
/// watchdogs, status (the decisions are the arbiter's: `merlin_bridge::arbiter`).
struct Commands {
    drive: merlin_bus::Sub<DriveCommand>,
    teleop: merlin_bus::Sub<DriveCommand>,
    estop: merlin_bus::Sub<EStop>,
    arbiter: Arbiter,
    /// The watchdogs' monotonic clock: a step of the wall clock never keeps a command fresh.
    epoch: Instant,
}

impl Commands {
    fn new(node: &Node, limits: Limits, cmd_timeout: f64) -> Result<Self> {
        if !(cmd_timeout.is_finite() && cmd_timeout > 0.0) {
            bail!("--cmd-timeout: must be a number > 0 [s], got {cmd_timeout}");
        }
        Ok(Self {
            drive: node.bus.subscriber(&topics::DRIVE)?,
            teleop: node.bus.subscriber(&topics::TELEOP)?,
            estop: node.bus.subscriber(&topics::ESTOP)?,
            arbiter: Arbiter::new(limits, cmd_timeout, DEAD_MAN),
            epoch: Instant::now(),
        })
    }

    /// What the actuators get now. E-stops are read first, so a stop and the commands queued
    /// behind it in one cycle never drive.
    fn output(&mut self, node: &mut Node) -> Actuation {
        let now = self.epoch.elapsed().as_nanos() as u64;
        let wall = merlin_bus::node::now_ns();
        let (estops, errors) = self.estop.drain();
        errors.iter().for_each(|e| node.report(e));
        for r in estops.iter().flat_map(|e| self.arbiter.on_estop(e)) {
            node.say(&r);
        }
        let (cmds, errors) = self.drive.drain();
        errors.iter().for_each(|e| node.report(e));
        for r in cmds.iter().filter_map(|c| self.arbiter.on_drive(now, wall, c)) {
            node.say(&r);
        }
        let (cmds, errors) = self.teleop.drain();
        errors.iter().for_each(|e| node.report(e));
        for r in cmds.iter().filter_map(|c| self.arbiter.on_teleop(now, wall, c)) {
            node.say(&r);
        }
        let (out, reports) = self.arbiter.output(now);
        reports.iter().for_each(|r| node.say(r));
        out
    }

    fn stopped(&self) -> bool {
        self.arbiter.stopped()
    }
}

/// Serial errors in a row (a second at the default rate) before the bridge gives up, after
/// telling the controller to stop.
const MAX_SERIAL_ERRORS: u32 = 100;

fn run_sim(a: &Args) -> Result<()> {
    let simulated::Simulated { robot, cfg, world, start } = simulated::load(&a.sim)?;
    let mut pushes = simulated::Pushes::parse(&a.sim.push)?;
    let resumed = match &a.state_file {
        Some(p) if p.exists() => Some(merlin_presets::state_file::read(p, SimSnapshot::validate)?),
        _ => None,
    };
    let mut sim = match resumed {
        Some(snap) => SimVehicle::resume(robot.clone(), cfg, snap),
        None => SimVehicle::new(robot.clone(), cfg, State::new(start.0, start.1, start.2, 0.0)),
    };
    let mut node = Node::start("bridge", &a.node)?;
    node.stop_deadline(merlin_bus::node::STOP_DEADLINE);
    let mut commands = Commands::new(&node, Limits::of(&robot), a.cmd_timeout)?;
    let mut sensors = simulated::Sensors::new(&node, &sim, a.pose, true)?;
    let period = Duration::from_secs_f64(sim.dt());
    let at = sim.truth();
    let whence = if resumed.is_some() { "resumed from the state file" } else { "at its start" };
    node.status(
        Level::Warn,
        BridgeStatus::Stopped,
        &format!("sim rover {whence} ({:.2}, {:.2}, {:.2}), waiting for drive commands", at.x, at.y, at.theta),
    );
    let mut next = Instant::now();
    while node.running() {
        node.tick();
        next += period;
        let out = commands.output(&mut node);
        for what in pushes.apply(out.speed, &mut sim) {
            node.status_always(Level::Warn, BridgeStatus::Pushed, &what);
        }
        sim.step(out);
        if let Some(p) = &a.state_file
            && let Err(e) = merlin_presets::state_file::write(p, &sim.snapshot())
        {
            node.status(Level::Warn, BridgeStatus::StateNotSaved, &format!("{}: cannot save the rover's state: {e}", p.display()));
        }
        sensors.publish(&mut node, &mut sim, &world, &cfg);
        if Instant::now() > next + period * 10 {
            next = Instant::now();
        }
        node.sleep_until(next);
    }
    Ok(())
}

fn run_serial(a: &Args) -> Result<()> {
    let robot = merlin_presets::robot(a.sim.robot.as_deref())?;
    let device = a.device.as_ref().ok_or_else(|| anyhow!("--device PATH is required for the serial backend"))?;
    let odometry_topic = match a.odometry_topic.as_str() {
        "state" => topics::STATE,
        "odom" => topics::ODOM,
        other => bail!("--odometry-topic: {other:?} is not state or odom"),
    };
    let waited = Instant::now();
    while !device.exists() && waited.elapsed().as_secs_f64() < a.device_wait {
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut port =
        serial_port::SerialPort::open(device, a.baud).with_context(|| format!("{}: cannot open the serial device", device.display()))?;
    let start = match &a.sim.start {
        Some(s) => merlin_presets::parse_pose("start", s)?,
        None => (0.0, 0.0, 0.0),
    };
    let mut odom = DeadReckoning::new(State::new(start.0, start.1, start.2, 0.0), robot.wheelbase, robot.max_steer);
    let mut node = Node::start("bridge", &a.node)?;
    node.stop_deadline(merlin_bus::node::STOP_DEADLINE);
    let mut commands = Commands::new(&node, Limits::of(&robot), a.cmd_timeout)?;
    let state_pub: Pub<VehicleState> = node.bus.publisher(&odometry_topic)?;
    let mut stamp = Stamper::default();
    if !(a.serial_rate.is_finite() && a.serial_rate > 0.0) {
        bail!("--serial-rate: must be > 0, got {}", a.serial_rate);
    }
    let period = Duration::from_secs_f64(1.0 / a.serial_rate);
    let mut seq = 0u64;
    let mut serial_errors = 0u32;
    let mut controller_estopped = false;
    let mut next = Instant::now();
    node.status(Level::Warn, BridgeStatus::Stopped, &format!("serial bridge on {}, waiting for drive commands", device.display()));
    while node.running() {
        node.tick();
        next += period;
        let out = commands.output(&mut node);
        seq += 1;
        // the controller latches an e-stop too (braking at its emergency limit): told every
        // cycle while it holds, released once
        let line = match (commands.arbiter.estopped(), controller_estopped) {
            (true, _) => ToController::EStop(seq),
            (false, true) => ToController::Release(seq),
            (false, false) if commands.stopped() => ToController::Stop(seq),
            (false, false) => ToController::Drive { seq, cmd: out },
        };
        controller_estopped = commands.arbiter.estopped();
        let lines = port.write_line(&line.encode()).and_then(|()| port.read_lines());
        let lines = match lines {
            Ok(l) => {
                serial_errors = 0;
                l
            }
            Err(e) => {
                serial_errors += 1;
                node.status_always(
                    Level::Error,
                    BridgeStatus::ControllerError,
                    &format!("{}: {e} ({serial_errors} in a row)", device.display()),
                );
                if serial_errors >= MAX_SERIAL_ERRORS {
                    let _ = port.write_line(&ToController::Stop(seq + 1).encode());
                    bail!("{}: {serial_errors} serial errors in a row: {e}", device.display());
                }
                Vec::new()
            }
        };
        for l in lines {
            match FromController::decode(&l) {
                Ok(FromController::Odometry { speed, servo, distance, .. }) => {
                    let s = odom.report(distance, servo);
                    node.check(state_pub.publish(&simulated::state_msg(&mut stamp, Frame::Odom, s, speed)));
                }
                Ok(FromController::Accepted(_)) => {}
                Ok(FromController::Error { code, text }) => {
                    // the controller holds an e-stop this bridge does not (one engaged before a
                    // restart): released once the last word read on `estop` is a release
                    let latched_here = code == CONTROLLER_ESTOPPED && !commands.arbiter.estopped();
                    let hint = match latched_here {
                        true if commands.arbiter.release_seen() => " (a release was read: releasing the controller)",
                        true => " (it holds an e-stop from before this bridge started: `merlin estop --release` releases it)",
                        false => "",
                    };
                    node.status_always(Level::Error, BridgeStatus::ControllerError, &format!("controller error {code}: {text}{hint}"));
                    controller_estopped |= latched_here && commands.arbiter.release_seen();
                }
                Err(e) => node.status_always(Level::Warn, BusStatus::BadMessage, &e.to_string()),
            }
        }
        node.sleep_until(next);
    }
    // leave the robot standing
    let _ = port.write_line(&ToController::Stop(seq + 1).encode());
    Ok(())
}
