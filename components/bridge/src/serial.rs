//! The line protocol between the bridge's `serial` backend and MERLIN's motor controller.
//!
//! ASCII lines, NMEA-like: comma-separated fields, then `*` and two hex digits, the XOR of every
//! byte between the start and the `*`, then `\n`. Integers only (mm, mm/s, mrad, ms), so both
//! sides parse them exactly.
//!
//! | direction | line | meaning |
//! |---|---|---|
//! | bridge → controller | `C,<seq>,<speed mm/s>,<servo mrad>*hh` | drive command: wheel speed and servo target angle |
//! | bridge → controller | `S,<seq>*hh` | stop now (speed zero, servo held) |
//! | bridge → controller | `X,<seq>*hh` | e-stop: brake at the emergency limit, refuse drive commands until a release |
//! | bridge → controller | `R,<seq>*hh` | release the e-stop |
//! | controller → bridge | `O,<t ms>,<speed mm/s>,<servo mrad>,<distance mm>*hh` | odometry: wheel speed, servo angle, distance driven since start (signed) |
//! | controller → bridge | `A,<seq>*hh` | command `seq` accepted |
//! | controller → bridge | `E,<code>,<text>*hh` | error reported by the controller: 1 bad line, 2 link lost (no valid frame for the link timeout: braking), 3 sequence not rising, 4 drive refused while e-stopped (a restarted bridge that read a release on `estop` as the last word sends `R` then) |
//!
//! Sequence numbers rise with every frame; the bridge sends one frame every cycle (50 Hz: a
//! drive command, or a stop while it stands), so every frame is also the keep-alive. The
//! controller brakes to a stop by itself when no valid frame arrived for its link timeout
//! (0.25 s on MERLIN), whatever the last command was; [`crate::controller`] has its rules.

use crate::Actuation;

/// A line that could not be understood, naming what was wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("serial line {line:?}: {reason}")]
pub struct LineError {
    /// The line as received (without the newline).
    pub line: String,
    /// What is wrong.
    pub reason: String,
}

/// The controller's error code for a drive refused while it holds an e-stop (`E,4`).
pub const CONTROLLER_ESTOPPED: u32 = 4;

/// What the controller reports.
#[derive(Debug, Clone, PartialEq)]
pub enum FromController {
    /// Odometry.
    Odometry {
        /// Controller time [ms].
        t_ms: u64,
        /// Wheel speed [m/s].
        speed: f64,
        /// Servo angle [rad].
        servo: f64,
        /// Signed distance driven since start [m].
        distance: f64,
    },
    /// Command `seq` was accepted.
    Accepted(u64),
    /// An error of the controller.
    Error {
        /// Its code.
        code: u32,
        /// Its text.
        text: String,
    },
}

/// What the bridge sends.
#[derive(Debug, Clone, PartialEq)]
pub enum ToController {
    /// Drive: speed [m/s] and servo target [rad], rounded to mm/s and mrad.
    Drive {
        /// Sequence number.
        seq: u64,
        /// The command.
        cmd: Actuation,
    },
    /// Stop now.
    Stop(u64),
    /// E-stop: brake at the emergency limit, latched until a release.
    EStop(u64),
    /// Release the e-stop.
    Release(u64),
}

fn checksum(body: &str) -> u8 {
    body.bytes().fold(0, |a, b| a ^ b)
}

fn frame(body: String) -> String {
    format!("{body}*{:02X}\n", checksum(&body))
}

/// Splits `line` into its fields after checking the checksum.
fn fields(line: &str) -> Result<Vec<&str>, LineError> {
    let bad = |reason: String| LineError { line: line.to_string(), reason };
    let line_trim = line.trim_end_matches(['\r', '\n']);
    let (body, sum) = line_trim.rsplit_once('*').ok_or_else(|| bad("no '*' checksum".into()))?;
    let want = u8::from_str_radix(sum, 16).map_err(|_| bad(format!("checksum {sum:?} is not two hex digits")))?;
    if sum.len() != 2 {
        return Err(bad(format!("checksum {sum:?} is not two hex digits")));
    }
    let got = checksum(body);
    if got != want {
        return Err(bad(format!("checksum {want:02X} does not match the line ({got:02X})")));
    }
    Ok(body.split(',').collect())
}

fn int<T: std::str::FromStr>(line: &str, f: &[&str], i: usize, name: &str) -> Result<T, LineError> {
    let v = f.get(i).ok_or_else(|| LineError { line: line.to_string(), reason: format!("field {name} missing") })?;
    v.parse().map_err(|_| LineError { line: line.to_string(), reason: format!("field {name}: {v:?} is not a whole number") })
}

impl ToController {
    /// The line to send.
    pub fn encode(&self) -> String {
        match self {
            ToController::Drive { seq, cmd } => {
                frame(format!("C,{seq},{},{}", (cmd.speed * 1000.0).round() as i64, (cmd.steer * 1000.0).round() as i64))
            }
            ToController::Stop(seq) => frame(format!("S,{seq}")),
            ToController::EStop(seq) => frame(format!("X,{seq}")),
            ToController::Release(seq) => frame(format!("R,{seq}")),
        }
    }

    /// The frame's sequence number.
    pub fn seq(&self) -> u64 {
        match *self {
            ToController::Drive { seq, .. } | ToController::Stop(seq) | ToController::EStop(seq) | ToController::Release(seq) => seq,
        }
    }

    /// Parses a line the bridge sent (the emulator's side).
    pub fn decode(line: &str) -> Result<Self, LineError> {
        let f = fields(line)?;
        match f[0] {
            "C" if f.len() == 4 => Ok(ToController::Drive {
                seq: int(line, &f, 1, "seq")?,
                cmd: Actuation {
                    speed: int::<i64>(line, &f, 2, "speed")? as f64 / 1000.0,
                    steer: int::<i64>(line, &f, 3, "servo")? as f64 / 1000.0,
                },
            }),
            "S" if f.len() == 2 => Ok(ToController::Stop(int(line, &f, 1, "seq")?)),
            "X" if f.len() == 2 => Ok(ToController::EStop(int(line, &f, 1, "seq")?)),
            "R" if f.len() == 2 => Ok(ToController::Release(int(line, &f, 1, "seq")?)),
            k => Err(LineError { line: line.to_string(), reason: format!("unknown command {k:?} with {} fields", f.len()) }),
        }
    }
}

impl FromController {
    /// The line to send (the emulator's side).
    pub fn encode(&self) -> String {
        match self {
            FromController::Odometry { t_ms, speed, servo, distance } => frame(format!(
                "O,{t_ms},{},{},{}",
                (speed * 1000.0).round() as i64,
                (servo * 1000.0).round() as i64,
                (distance * 1000.0).round() as i64
            )),
            FromController::Accepted(seq) => frame(format!("A,{seq}")),
            FromController::Error { code, text } => frame(format!("E,{code},{}", text.replace([',', '*', '\n'], " "))),
        }
    }

    /// Parses a line from the controller.
    pub fn decode(line: &str) -> Result<Self, LineError> {
        let f = fields(line)?;
        match f[0] {
            "O" if f.len() == 5 => Ok(FromController::Odometry {
                t_ms: int(line, &f, 1, "t")?,
                speed: int::<i64>(line, &f, 2, "speed")? as f64 / 1000.0,
                servo: int::<i64>(line, &f, 3, "servo")? as f64 / 1000.0,
                distance: int::<i64>(line, &f, 4, "distance")? as f64 / 1000.0,
            }),
            "A" if f.len() == 2 => Ok(FromController::Accepted(int(line, &f, 1, "seq")?)),
            "E" if f.len() == 3 => Ok(FromController::Error { code: int(line, &f, 1, "code")?, text: f[2].to_string() }),
            k => Err(LineError { line: line.to_string(), reason: format!("unknown report {k:?} with {} fields", f.len()) }),
        }
    }
}

/// Wheel odometry from the controller's reports: the signed distance driven and the servo
/// angle, integrated along the single-track model's arcs.
#[derive(Debug, Clone)]
pub struct DeadReckoning {
    state: merlin_planner::State,
    last_distance: Option<f64>,
    wheelbase: f64,
    max_steer: f64,
}

impl DeadReckoning {
    /// Starts at `start` for a robot of `wheelbase` and `max_steer`.
    pub fn new(start: merlin_planner::State, wheelbase: f64, max_steer: f64) -> Self {
        Self { state: start, last_distance: None, wheelbase, max_steer }
    }

    /// Takes one odometry report (distance since the controller's start [m], servo angle [rad]).
    pub fn report(&mut self, distance: f64, servo: f64) -> merlin_planner::State {
        let ds = self.last_distance.map_or(0.0, |d| distance - d);
        self.last_distance = Some(distance);
        let mut s = self.state;
        s.phi = servo.clamp(-self.max_steer, self.max_steer);
        // one unit of time at speed ds: the same arc
        self.state = merlin_planner::model::advance(s, ds, 0.0, 1.0, self.wheelbase, self.max_steer);
        self.state
    }

    /// The current estimate.
    pub fn state(&self) -> merlin_planner::State {
        self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dead_reckoning_follows_the_arc() {
        let mut d = DeadReckoning::new(merlin_planner::State::new(0.0, 0.0, 0.0, 0.0), 0.3, 0.5);
        d.report(0.0, 0.0);
        let s = d.report(1.0, 0.0);
        assert!((s.x - 1.0).abs() < 1e-9 && s.y.abs() < 1e-12);
        // a quarter circle of radius 0.3 / tan(0.3) to the left
        let r = 0.3 / 0.3f64.tan();
        let s = d.report(1.0 + r * std::f64::consts::FRAC_PI_2, 0.3);
        assert!((s.theta - std::f64::consts::FRAC_PI_2).abs() < 1e-6 && (s.y - r).abs() < 1e-6, "{s:?}");
    }

    #[test]
    fn lines_round_trip() {
        let c = ToController::Drive { seq: 42, cmd: Actuation { speed: 0.5, steer: -0.12 } };
        let line = c.encode();
        assert!(line.starts_with("C,42,500,-120*") && line.ends_with('\n'), "{line}");
        assert_eq!(ToController::decode(&line).unwrap(), c);
        for f in [ToController::Stop(7), ToController::EStop(8), ToController::Release(9)] {
            assert_eq!(ToController::decode(&f.encode()).unwrap(), f);
        }
        let o = FromController::Odometry { t_ms: 1234, speed: -0.25, servo: 0.3, distance: 12.345 };
        assert_eq!(FromController::decode(&o.encode()).unwrap(), o);
        let e = FromController::Error { code: 3, text: "motor over temperature".into() };
        assert_eq!(FromController::decode(&e.encode()).unwrap(), e);
    }

    #[test]
    fn bad_lines_say_why() {
        let line = ToController::Drive { seq: 1, cmd: Actuation { speed: 0.5, steer: 0.0 } }.encode();
        let corrupt = line.replace("500", "900");
        assert!(ToController::decode(&corrupt).unwrap_err().reason.contains("does not match"));
        assert!(FromController::decode("O,1,2,3\n").unwrap_err().reason.contains("checksum"));
        let body = "O,1,fast,3,4";
        let framed = format!("{body}*{:02X}", checksum(body));
        assert!(FromController::decode(&framed).unwrap_err().reason.contains("field speed"));
        let body = "X,1";
        assert!(FromController::decode(&format!("{body}*{:02X}", checksum(body))).unwrap_err().reason.contains("unknown report"));
    }
}
