//! `merlin-motor-emulator`: MERLIN's motor controller on a pseudo-terminal, for testing the
//! bridge's serial backend without the robot. It prints `{"device": PATH}` first (open that with
//! `merlin-bridge --backend serial --device PATH`), then one JSON line per frame it receives
//! (with the receive time, `t_ms` since its start and `unix_ns` on the wall clock) and per thing
//! it did by itself (`link_lost`, `at_rest`); it answers each frame (`A` or `E`) and reports
//! odometry (`O`) at 50 Hz. The controller's rules (its own watchdog, acceleration limits, rising
//! sequence numbers, e-stop) are `merlin_bridge::controller`'s; this is its I/O.
//!
//! With `--world` it is the simulated rover itself (`merlin run --rover emulated`): the
//! controller drives the simulated vehicle (`merlin_bridge::controller::EmulatedRover`), its
//! odometry reports are the vehicle's wheels, and on the bus it plays the sensors the bridge does
//! not own: the range scans, the ground truth on `truth` (for the judges), and with `--pose sim`
//! the localised pose on `state` (standing in for a localisation system). The bridge
//! then runs its serial backend, the rover's code path, against it; killing the bridge no longer
//! freezes the world, and the rover brakes by its own physics.

#[path = "shared/simulated.rs"]
mod simulated;

use std::ffi::CStr;
use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::{AsRawFd, FromRawFd};
use std::os::unix::fs::OpenOptionsExt;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use std::path::PathBuf;

use anyhow::Result;
use clap::Parser;
use merlin_bridge::SimVehicle;
use merlin_bridge::controller::{ControllerConfig, EmulatedRover, Happened, MotorController};
use merlin_bridge::serial::{FromController, ToController};
use merlin_bus::node::now_ns;
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::{Level, RoverStatus};
use merlin_planner::State;

/// Emulate MERLIN's motor controller on a pseudo-terminal.
#[derive(Parser, Debug)]
#[command(name = "merlin-motor-emulator", version, about)]
struct Args {
    /// Exit after this long [s] (0, with `--world`: run until stopped).
    #[arg(long, default_value_t = 30.0)]
    duration: f64,
    /// No valid frame for this long [s]: the controller brakes to a stop by itself.
    #[arg(long, default_value_t = ControllerConfig::default().link_timeout)]
    link_timeout: f64,
    /// With `--world`: be the simulated rover in that world, its sensors on the bus.
    #[command(flatten)]
    sim: simulated::WorldArgs,
    /// With `--world`: where the pose comes from (`none`: `merlin-localisation` estimates it from
    /// the bridge's odometry and the scans; `sim`: the true pose plus noise on `state`).
    #[arg(long, value_enum, default_value_t = simulated::PoseSource::None)]
    pose: simulated::PoseSource,
    /// Make this path a symbolic link to the pseudo-terminal (a fixed device for the bridge).
    #[arg(long)]
    link: Option<PathBuf>,
    /// The bus (with `--world`).
    #[command(flatten)]
    node: NodeArgs,
}

/// Sets the terminal behind `fd` raw: no echo, no line editing.
///
/// # Safety
/// `fd` must be an open terminal descriptor.
unsafe fn make_raw(fd: libc::c_int) -> std::io::Result<()> {
    // SAFETY: the caller passes an open terminal; `t` is fully written by tcgetattr.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        if libc::tcgetattr(fd, &mut t) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        libc::cfmakeraw(&mut t);
        if libc::tcsetattr(fd, libc::TCSANOW, &t) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// Opens a pseudo-terminal: the master (the controller's end), the slave's path (the bridge's
/// end), and the slave held open in raw mode, so nothing the controller writes is echoed back
/// to it before the bridge connects.
fn open_pty() -> std::io::Result<(File, String, File)> {
    // SAFETY: plain libc calls on a descriptor this function owns; ptsname_r writes into `buf`.
    unsafe {
        let fd = libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY);
        if fd < 0 || libc::grantpt(fd) != 0 || libc::unlockpt(fd) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        let mut buf = [0 as libc::c_char; 128];
        if libc::ptsname_r(fd, buf.as_mut_ptr(), buf.len()) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        let flags = libc::fcntl(fd, libc::F_GETFL);
        libc::fcntl(fd, libc::F_SETFL, flags | libc::O_NONBLOCK);
        let path = CStr::from_ptr(buf.as_ptr()).to_string_lossy().into_owned();
        let master = File::from_raw_fd(fd);
        let slave = std::fs::OpenOptions::new().read(true).write(true).custom_flags(libc::O_NOCTTY).open(&path)?;
        make_raw(slave.as_raw_fd())?;
        Ok((master, path, slave))
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    let (mut pty, path, _slave) = match open_pty() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("merlin-motor-emulator: error: cannot open a pseudo-terminal: {e}");
            return ExitCode::from(1);
        }
    };
    if !(args.link_timeout.is_finite() && args.link_timeout > 0.0) {
        eprintln!("merlin-motor-emulator: error: --link-timeout: must be > 0 [s], got {}", args.link_timeout);
        return ExitCode::from(2);
    }
    if let Some(link) = &args.link {
        let _ = std::fs::remove_file(link);
        if let Err(e) = std::os::unix::fs::symlink(&path, link) {
            eprintln!("merlin-motor-emulator: error: --link {}: {e}", link.display());
            return ExitCode::from(1);
        }
    }
    println!("{}", serde_json::json!({ "device": path }));
    let _ = std::io::stdout().flush();
    if args.sim.world.is_some() {
        let r = run_rover(&args, pty);
        if let Some(link) = &args.link {
            let _ = std::fs::remove_file(link);
        }
        return merlin_bus::node::exit_code("merlin-motor-emulator", r);
    }
    let t0 = Instant::now();
    let mut controller = MotorController::new(ControllerConfig { link_timeout: args.link_timeout, ..ControllerConfig::default() });
    let mut last = 0.0;
    let mut next_odom = Instant::now();
    let mut pending = Vec::new();
    let mut buf = [0u8; 4096];
    while t0.elapsed().as_secs_f64() < args.duration {
        for line in read_lines(&mut pty, &mut pending, &mut buf) {
            let t = t0.elapsed().as_secs_f64();
            let (frame, reply) = match ToController::decode(&line) {
                Ok(frame) => (Ok(frame.clone()), controller.on_frame(t, frame)),
                Err(e) => (Err(e.reason.clone()), FromController::Error { code: 1, text: e.reason }),
            };
            let mut said = match frame {
                Ok(ToController::Drive { seq, cmd }) => {
                    serde_json::json!({"kind": "drive", "seq": seq, "speed": cmd.speed, "steer": cmd.steer})
                }
                Ok(ToController::Stop(seq)) => serde_json::json!({"kind": "stop", "seq": seq}),
                Ok(ToController::EStop(seq)) => serde_json::json!({"kind": "estop", "seq": seq}),
                Ok(ToController::Release(seq)) => serde_json::json!({"kind": "release", "seq": seq}),
                Err(reason) => serde_json::json!({"kind": "bad_line", "reason": reason}),
            };
            said["t_ms"] = ((t * 1000.0) as u64).into();
            said["unix_ns"] = now_ns().into();
            if let FromController::Error { code, text } = &reply {
                said["refused"] = serde_json::json!({"code": code, "reason": text});
            }
            println!("{said}");
            let _ = pty.write_all(reply.encode().as_bytes());
        }
        let t = t0.elapsed().as_secs_f64();
        let speed_before = controller.speed();
        let happened = controller.step(t, t - last);
        last = t;
        match happened {
            Some(Happened::LinkLost { silent }) => {
                println!(
                    "{}",
                    serde_json::json!({"kind": "link_lost", "silent_s": silent, "speed": speed_before, "t_ms": (t * 1000.0) as u64, "unix_ns": now_ns()})
                );
                let e = FromController::Error { code: 2, text: format!("link lost: no valid frame for {silent:.3} s; braking") };
                let _ = pty.write_all(e.encode().as_bytes());
            }
            Some(Happened::AtRest) => {
                println!("{}", serde_json::json!({"kind": "at_rest", "t_ms": (t * 1000.0) as u64, "unix_ns": now_ns()}));
            }
            None => {}
        }
        let now = Instant::now();
        if now >= next_odom {
            next_odom = now + Duration::from_millis(20);
            let _ = pty.write_all(controller.odometry((t * 1000.0) as u64).encode().as_bytes());
        }
        let _ = std::io::stdout().flush();
        std::thread::sleep(Duration::from_millis(2));
    }
    ExitCode::SUCCESS
}

/// Reads the complete lines waiting on the pty into `pending`'s lines.
fn read_lines(pty: &mut File, pending: &mut Vec<u8>, buf: &mut [u8]) -> Vec<String> {
    while let Ok(n) = pty.read(buf) {
        if n == 0 {
            break;
        }
        pending.extend_from_slice(&buf[..n]);
    }
    let mut lines = Vec::new();
    while let Some(i) = pending.iter().position(|&b| b == b'\n') {
        let line: Vec<u8> = pending.drain(..=i).collect();
        lines.push(String::from_utf8_lossy(&line).to_string());
    }
    lines
}

/// The simulated rover behind the serial line: controller and vehicle at the model's rate,
/// odometry to the bridge at 50 Hz, scans at 10 Hz, state and truth every step.
fn run_rover(a: &Args, mut pty: File) -> Result<()> {
    let simulated::Simulated { robot, cfg, world, start } = simulated::load(&a.sim)?;
    let vehicle = SimVehicle::new(robot.clone(), cfg, State::new(start.0, start.1, start.2, 0.0));
    let controller = MotorController::new(ControllerConfig { link_timeout: a.link_timeout, ..ControllerConfig::default() });
    let mut rover = EmulatedRover { controller, vehicle };
    let mut pushes = simulated::Pushes::parse(&a.sim.push)?;
    let mut node = Node::start("rover", &a.node)?;
    node.stop_deadline(merlin_bus::node::STOP_DEADLINE);
    // the wheel odometry goes to the bridge over the serial line, not onto the bus from here
    let mut sensors = simulated::Sensors::new(&node, &rover.vehicle, a.pose, false)?;
    let dt = rover.vehicle.dt();
    let period = Duration::from_secs_f64(dt);
    let odom_every = (0.02 / dt).round().max(1.0) as u64;
    node.status(
        Level::Ok,
        RoverStatus::Running,
        &format!("rover at ({:.2}, {:.2}, {:.2}), controller on the pty", start.0, start.1, start.2),
    );
    let (mut pending, mut buf) = (Vec::new(), [0u8; 4096]);
    let (t0, mut next, mut step) = (Instant::now(), Instant::now(), 0u64);
    while node.running() && (a.duration <= 0.0 || t0.elapsed().as_secs_f64() < a.duration) {
        node.tick();
        next += period;
        let t = step as f64 * dt;
        for line in read_lines(&mut pty, &mut pending, &mut buf) {
            let reply = rover.controller.on_line(t, &line);
            let _ = pty.write_all(reply.encode().as_bytes());
        }
        let speed_before = rover.controller.speed();
        match rover.step(t) {
            Some(Happened::LinkLost { silent }) => {
                let why = format!("link lost: no valid frame for {silent:.3} s at {speed_before:.2} m/s; braking by itself");
                node.status_always(Level::Warn, RoverStatus::LinkLost, &why);
                let e = FromController::Error { code: 2, text: format!("link lost: no valid frame for {silent:.3} s; braking") };
                let _ = pty.write_all(e.encode().as_bytes());
            }
            Some(Happened::AtRest) => node.status_always(Level::Ok, RoverStatus::AtRest, "the wheels came to rest"),
            None => {}
        }
        step += 1;
        for what in pushes.apply(rover.controller.speed(), &mut rover.vehicle) {
            node.status_always(Level::Warn, RoverStatus::Pushed, &what);
        }
        sensors.publish(&mut node, &mut rover.vehicle, &world, &cfg);
        if step.is_multiple_of(odom_every) {
            let _ = pty.write_all(rover.controller.odometry((t * 1000.0) as u64).encode().as_bytes());
        }
        if Instant::now() > next + period * 10 {
            next = Instant::now();
        }
        node.sleep_until(next);
    }
    Ok(())
}
