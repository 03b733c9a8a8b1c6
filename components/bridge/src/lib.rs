//! The logic of the MERLIN actuator bridge, the only process that moves the robot: who drives
//! (e-stop, teleop, tracker), command limits, the command watchdog, the simulated rover of the `sim` backend, and the motor controller at the
//! serial line's other end (its own watchdog, physics and e-stop; run by `merlin-motor-emulator`). No I/O: the bridge process
//! wires these to the bus and to the motor controller.

#![warn(missing_docs)]

pub mod arbiter;
pub mod controller;
pub mod gate;
pub mod serial;
pub mod sim;
pub mod watchdog;

pub use arbiter::{Arbiter, DEAD_MAN, Driver};
pub use gate::CommandGate;
pub use sim::{Push, SimConfig, SimSnapshot, SimVehicle};
pub use watchdog::Watchdog;

/// A drive command after the limits: what the actuators are asked for.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Actuation {
    /// Speed [m/s] (negative: reverse).
    pub speed: f64,
    /// Steering angle [rad] (positive: left).
    pub steer: f64,
}

/// The robot's command limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Fastest forward speed [m/s].
    pub max_forward: f64,
    /// Fastest reverse speed, as a magnitude [m/s] (0: no reverse).
    pub max_reverse: f64,
    /// Largest steering angle [rad].
    pub max_steer: f64,
}

impl Limits {
    /// The limits of a planner robot.
    pub fn of(robot: &merlin_planner::Robot) -> Self {
        Self { max_forward: robot.v_max, max_reverse: if robot.reverse { robot.reverse_speed() } else { 0.0 }, max_steer: robot.max_steer }
    }

    /// Clamps a command into the limits; a non-finite number becomes 0 (stop, straight).
    pub fn clamp(&self, speed: f64, steer: f64) -> Actuation {
        let speed = if speed.is_finite() { speed.clamp(-self.max_reverse, self.max_forward) } else { 0.0 };
        let steer = if steer.is_finite() { steer.clamp(-self.max_steer, self.max_steer) } else { 0.0 };
        Actuation { speed, steer }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_clamp_and_stop_on_nan() {
        let l = Limits { max_forward: 1.0, max_reverse: 0.5, max_steer: 0.5 };
        assert_eq!(l.clamp(2.0, -1.0), Actuation { speed: 1.0, steer: -0.5 });
        assert_eq!(l.clamp(-2.0, 0.1), Actuation { speed: -0.5, steer: 0.1 });
        assert_eq!(l.clamp(f64::NAN, f64::INFINITY), Actuation { speed: 0.0, steer: 0.0 });
        let no_reverse = Limits { max_reverse: 0.0, ..l };
        assert_eq!(no_reverse.clamp(-0.3, 0.0).speed, 0.0);
    }
}
