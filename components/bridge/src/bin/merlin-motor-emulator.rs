//! `merlin-motor-emulator`: MERLIN's motor controller on a pseudo-terminal, for testing the
//! bridge's serial backend without the robot. It prints `{"device": PATH}` first (open that with
//! `merlin-bridge --backend serial --device PATH`), then one JSON line per command it receives;
//! (with the receive time, `t_ms` since its start and `unix_ns` on the wall clock); it answers
//! each drive command with `A`, reports odometry (`O`) at 50 Hz, and drives an ideal
//! motor: the wheel speed is the last command's, zero after a stop.

use std::ffi::CStr;
use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::{AsRawFd, FromRawFd};
use std::os::unix::fs::OpenOptionsExt;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;
use merlin_bridge::serial::{FromController, ToController};

/// Emulate MERLIN's motor controller on a pseudo-terminal.
#[derive(Parser, Debug)]
#[command(name = "merlin-motor-emulator", version, about)]
struct Args {
    /// Exit after this long [s].
    #[arg(long, default_value_t = 30.0)]
    duration: f64,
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
    println!("{}", serde_json::json!({ "device": path }));
    let t0 = Instant::now();
    let (mut speed, mut servo, mut distance) = (0.0f64, 0.0f64, 0.0f64);
    let mut last = Instant::now();
    let mut next_odom = Instant::now();
    let mut pending = Vec::new();
    let mut buf = [0u8; 4096];
    while t0.elapsed().as_secs_f64() < args.duration {
        match pty.read(&mut buf) {
            Ok(n) if n > 0 => pending.extend_from_slice(&buf[..n]),
            _ => {}
        }
        while let Some(i) = pending.iter().position(|&b| b == b'\n') {
            let line: Vec<u8> = pending.drain(..=i).collect();
            let line = String::from_utf8_lossy(&line).to_string();
            let t_ms = t0.elapsed().as_millis() as u64;
            let unix_ns = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
            let reply = match ToController::decode(&line) {
                Ok(ToController::Drive { seq, cmd }) => {
                    speed = cmd.speed;
                    servo = cmd.steer;
                    println!(
                        "{}",
                        serde_json::json!({"kind": "drive", "seq": seq, "speed": cmd.speed, "steer": cmd.steer, "t_ms": t_ms, "unix_ns": unix_ns})
                    );
                    FromController::Accepted(seq)
                }
                Ok(ToController::Stop(seq)) => {
                    speed = 0.0;
                    println!("{}", serde_json::json!({"kind": "stop", "seq": seq, "t_ms": t_ms, "unix_ns": unix_ns}));
                    FromController::Accepted(seq)
                }
                Err(e) => {
                    println!("{}", serde_json::json!({"kind": "bad_line", "reason": e.reason, "t_ms": t_ms}));
                    FromController::Error { code: 1, text: e.reason }
                }
            };
            let _ = pty.write_all(reply.encode().as_bytes());
        }
        let now = Instant::now();
        distance += speed * (now - last).as_secs_f64();
        last = now;
        if now >= next_odom {
            next_odom = now + Duration::from_millis(20);
            let o = FromController::Odometry { t_ms: t0.elapsed().as_millis() as u64, speed, servo, distance };
            let _ = pty.write_all(o.encode().as_bytes());
        }
        let _ = std::io::stdout().flush();
        std::thread::sleep(Duration::from_millis(2));
    }
    ExitCode::SUCCESS
}
