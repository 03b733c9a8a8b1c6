//! MERLIN's motor controller, the side of the serial line that the bridge talks to: what it does
//! with each frame and how its motor moves. `merlin-motor-emulator` runs it on a pseudo-terminal;
//! firmware for the real controller implements the same rules ([`crate::serial`] has the lines).
//!
//! - **Its own watchdog**: no valid frame for `link_timeout` (the bridge killed, hung, the cable
//!   off) and the controller brakes to a stop at `emergency_decel` by itself, saying so once
//!   (`E,2`). It does not wait for a Stop that may never come: the bridge sends a frame every
//!   cycle (a drive command, or a stop while it stands), so every frame is the keep-alive.
//! - **Physics**: the wheel speed follows the target within `accel` and `decel`; the servo moves
//!   at most `servo_rate`.
//! - **Sequence numbers** rise: a frame whose number is not above the last one's is refused
//!   (`E,3`), so a duplicated or replayed line does nothing. After the watchdog tripped the
//!   next frame starts a new sequence (a restarted bridge counts from 1 again).
//! - **E-stop** (`X`): brake at `emergency_decel`, latched; drive commands are refused (`E,4`)
//!   until a release (`R`); the watchdog cannot release it.

use crate::serial::{CONTROLLER_ESTOPPED, FromController, ToController};

/// The controller's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerConfig {
    /// No valid frame for this long [s]: brake to a stop.
    pub link_timeout: f64,
    /// Speeding up [m/s²].
    pub accel: f64,
    /// Slowing down on command [m/s²].
    pub decel: f64,
    /// Slowing down after a lost link or an e-stop [m/s²].
    pub emergency_decel: f64,
    /// Servo speed [rad/s].
    pub servo_rate: f64,
}

impl Default for ControllerConfig {
    /// MERLIN's: at 1 m/s the robot is at rest 0.45 s after the last frame.
    fn default() -> Self {
        Self { link_timeout: 0.25, accel: 2.0, decel: 3.0, emergency_decel: 5.0, servo_rate: 3.0 }
    }
}

/// Something the controller did by itself, for its log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Happened {
    /// The watchdog tripped: no valid frame for `silent` seconds.
    LinkLost {
        /// Seconds since the last valid frame.
        silent: f64,
    },
    /// The wheels came to rest.
    AtRest,
}

/// MERLIN's motor controller driving the simulated vehicle: the rover behind the serial line
/// (`merlin-motor-emulator --world`). The controller's wheel speed and servo angle (its watchdog,
/// acceleration limits and e-stop) are what the vehicle model gets; the model adds the servo lag,
/// quantisation, steering bias, slip and noise of [`crate::SimVehicle`].
#[derive(Debug)]
pub struct EmulatedRover {
    /// The controller.
    pub controller: MotorController,
    /// The vehicle it drives.
    pub vehicle: crate::SimVehicle,
}

impl EmulatedRover {
    /// Moves controller and vehicle on by one step of the vehicle model, to time `t` [s]; what
    /// the controller did by itself.
    pub fn step(&mut self, t: f64) -> Option<Happened> {
        let happened = self.controller.step(t, self.vehicle.dt());
        self.vehicle.step(crate::Actuation { speed: self.controller.speed(), steer: self.controller.servo() });
        happened
    }
}

/// The controller's state.
#[derive(Debug, Clone)]
pub struct MotorController {
    cfg: ControllerConfig,
    /// The wheel speed [m/s] and servo angle [rad] now.
    speed: f64,
    servo: f64,
    /// What the last command asked for.
    target_speed: f64,
    target_servo: f64,
    /// Signed distance driven [m].
    distance: f64,
    last_frame: Option<f64>,
    last_seq: Option<u64>,
    link_lost: bool,
    estopped: bool,
}

impl MotorController {
    /// A controller at rest.
    pub fn new(cfg: ControllerConfig) -> Self {
        let (speed, servo, target_speed, target_servo, distance) = (0.0, 0.0, 0.0, 0.0, 0.0);
        Self {
            cfg,
            speed,
            servo,
            target_speed,
            target_servo,
            distance,
            last_frame: None,
            last_seq: None,
            link_lost: false,
            estopped: false,
        }
    }

    /// A line from the bridge at time `t` [s]: the reply.
    pub fn on_line(&mut self, t: f64, line: &str) -> FromController {
        match ToController::decode(line) {
            Ok(frame) => self.on_frame(t, frame),
            Err(e) => FromController::Error { code: 1, text: e.reason },
        }
    }

    /// A frame (a line decoded) from the bridge at time `t` [s]: the reply.
    pub fn on_frame(&mut self, t: f64, frame: ToController) -> FromController {
        let seq = frame.seq();
        if let Some(last) = self.last_seq
            && seq <= last
            && !self.link_lost
        {
            return FromController::Error { code: 3, text: format!("sequence {seq} is not above {last}: refused") };
        }
        self.last_seq = Some(seq);
        self.last_frame = Some(t);
        self.link_lost = false;
        match frame {
            ToController::Drive { cmd, .. } if self.estopped => {
                self.target_servo = cmd.steer;
                return FromController::Error {
                    code: CONTROLLER_ESTOPPED,
                    text: format!("e-stopped: drive {seq} refused until a release"),
                };
            }
            ToController::Drive { cmd, .. } => (self.target_speed, self.target_servo) = (cmd.speed, cmd.steer),
            ToController::Stop(_) => self.target_speed = 0.0,
            ToController::EStop(_) => (self.estopped, self.target_speed) = (true, 0.0),
            ToController::Release(_) => self.estopped = false,
        }
        FromController::Accepted(seq)
    }

    /// Moves the motor on to time `t` [s] (`dt` since the last step); what it did by itself.
    pub fn step(&mut self, t: f64, dt: f64) -> Option<Happened> {
        let mut happened = None;
        if let Some(last) = self.last_frame
            && !self.link_lost
            && t - last > self.cfg.link_timeout
        {
            self.link_lost = true;
            self.target_speed = 0.0;
            happened = Some(Happened::LinkLost { silent: t - last });
        }
        let emergency = self.link_lost || self.estopped;
        let slowing = self.target_speed.abs() < self.speed.abs() || self.target_speed * self.speed < 0.0;
        let rate = match (slowing, emergency) {
            (true, true) => self.cfg.emergency_decel,
            (true, false) => self.cfg.decel,
            (false, _) => self.cfg.accel,
        };
        let moving = self.speed != 0.0;
        self.speed += (self.target_speed - self.speed).clamp(-rate * dt, rate * dt);
        self.servo += (self.target_servo - self.servo).clamp(-self.cfg.servo_rate * dt, self.cfg.servo_rate * dt);
        self.distance += self.speed * dt;
        if moving && self.speed == 0.0 {
            happened = happened.or(Some(Happened::AtRest));
        }
        happened
    }

    /// The odometry report at controller time `t_ms`.
    pub fn odometry(&self, t_ms: u64) -> FromController {
        FromController::Odometry { t_ms, speed: self.speed, servo: self.servo, distance: self.distance }
    }

    /// The wheel speed now [m/s].
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// The servo angle now [rad].
    pub fn servo(&self) -> f64 {
        self.servo
    }

    /// Whether an e-stop holds.
    pub fn estopped(&self) -> bool {
        self.estopped
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Actuation;

    fn drive(seq: u64, speed: f64) -> String {
        ToController::Drive { seq, cmd: Actuation { speed, steer: 0.1 } }.encode()
    }

    /// The controller, the bridge's sequence counter and the time of its last frame.
    struct Link {
        c: MotorController,
        seq: u64,
        last_frame: f64,
    }

    impl Link {
        fn new() -> Self {
            Self { c: MotorController::new(ControllerConfig::default()), seq: 0, last_frame: 0.0 }
        }

        /// Steps at 2 ms from `from` to `to` [s], with a drive frame at 1 m/s every 20 ms while
        /// `frames`; what the controller did by itself.
        fn run(&mut self, from: f64, to: f64, frames: bool) -> Vec<(f64, Happened)> {
            let mut out = Vec::new();
            let steps = ((to - from) / 0.002).round() as usize;
            for i in 0..steps {
                let t = from + i as f64 * 0.002;
                if frames && i % 10 == 0 {
                    self.seq += 1;
                    self.last_frame = t;
                    assert_eq!(self.c.on_line(t, &drive(self.seq, 1.0)), FromController::Accepted(self.seq));
                }
                if let Some(h) = self.c.step(t, 0.002) {
                    out.push((t, h));
                }
            }
            out
        }
    }

    #[test]
    fn the_motor_speeds_up_within_its_limit_and_brakes_by_itself_when_the_frames_stop() {
        let cfg = ControllerConfig::default();
        let mut l = Link::new();
        l.run(0.0, 0.25, true);
        assert!((l.c.speed() - 0.5).abs() < 0.01, "2 m/s² for 0.25 s: {}", l.c.speed());
        l.run(0.25, 2.0, true);
        assert_eq!(l.c.speed(), 1.0);
        // the bridge dies after its last frame
        let last = l.last_frame;
        let said = l.run(2.0, 3.0, false);
        let [(lost_at, Happened::LinkLost { .. }), (rest_at, Happened::AtRest)] = said[..] else { panic!("{said:?}") };
        assert!((lost_at - (last + cfg.link_timeout)).abs() < 0.005, "tripped after the link timeout: {lost_at}");
        assert!(rest_at - last <= 0.45 + 0.005, "at rest {:.3} s after the last frame", rest_at - last);
        // a restarted bridge counts from 1 again: a new sequence after the trip
        assert_eq!(l.c.on_line(3.0, &drive(1, 0.5)), FromController::Accepted(1));
    }

    #[test]
    fn an_old_or_repeated_frame_is_refused() {
        let mut c = MotorController::new(ControllerConfig::default());
        assert_eq!(c.on_line(0.0, &drive(5, 0.5)), FromController::Accepted(5));
        for seq in [5, 4] {
            let r = c.on_line(0.01, &drive(seq, 1.0));
            assert!(matches!(&r, FromController::Error { code: 3, .. }), "{r:?}");
        }
        assert!(matches!(c.on_line(0.02, "C,6,1000,0*00"), FromController::Error { code: 1, .. }), "a bad checksum");
    }

    #[test]
    fn an_estop_brakes_and_holds_until_released() {
        let mut l = Link::new();
        l.run(0.0, 1.0, true);
        l.seq += 1;
        let seq = l.seq;
        assert_eq!(l.c.on_line(1.0, &ToController::EStop(seq).encode()), FromController::Accepted(seq));
        let said = l.run(1.0, 1.3, false);
        assert!(said.iter().any(|&(t, h)| h == Happened::AtRest && t - 1.0 <= 0.2 + 0.005), "1 m/s at 5 m/s²: {said:?}");
        assert!(matches!(l.c.on_line(1.3, &drive(seq + 1, 1.0)), FromController::Error { code: 4, .. }), "latched");
        l.c.step(1.4, 0.1);
        assert_eq!(l.c.speed(), 0.0);
        assert_eq!(l.c.on_line(1.4, &ToController::Release(seq + 2).encode()), FromController::Accepted(seq + 2));
        assert_eq!(l.c.on_line(1.41, &drive(seq + 3, 1.0)), FromController::Accepted(seq + 3));
        l.c.step(1.5, 0.1);
        assert!(l.c.speed() > 0.0 && !l.c.estopped(), "driving again after the release");
    }
}
