//! The control spaces and their sampling, with the circle limitation (paper §3.4, §3.5).
//!
//! - R_C: (v_t, v_s), speed and steering rate, each on its quantised grid.
//! - R_CR: (v, φ_s), speed and target steering angle, MERLIN's servo interface, simulated in two
//!   stages: the servo moves φ to φ_s over T_servo with v = 0, then v is applied with φ fixed
//!   (instantaneous when T_servo = 0; skipped when φ already equals φ_s).
//!
//! The circle limitation bounds the heading change of one expansion, |Δθ| ≤ Δθ_max. Sampling
//! draws uniformly from the grid pairs that satisfy it, i.e. the grid cut to the admissible set:
//! for R_C the bound |v_t| · |∫ tan φ dt| / l ≤ Δθ_max, for R_CR |v| tan|φ_s| T_drive / l ≤ Δθ_max.

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::config::ControlSpaceKind;
use crate::model::tan_integral;
use crate::robot::Robot;
use crate::trajectory::Piece;

/// One control, held for an expansion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "space", rename_all = "snake_case")]
pub enum Control {
    /// R_C: speed v [m/s] and steering rate vs [rad/s].
    Rc {
        /// Speed [m/s] (negative: reverse).
        v: f64,
        /// Steering rate [rad/s].
        vs: f64,
    },
    /// R_CR: speed v [m/s] and target steering angle [rad].
    Rcr {
        /// Speed [m/s] (negative: reverse).
        v: f64,
        /// Target steering angle φ_s [rad].
        steer: f64,
    },
}

impl Control {
    /// The commanded speed [m/s].
    pub fn speed(&self) -> f64 {
        match *self {
            Control::Rc { v, .. } | Control::Rcr { v, .. } => v,
        }
    }

    /// The constant-input pieces this control produces for `duration` seconds from steering
    /// angle `phi0` (at most two: the servo stage and the drive stage of R_CR).
    pub fn pieces(&self, phi0: f64, duration: f64, robot: &Robot) -> [Option<Piece>; 2] {
        match *self {
            Control::Rc { v, vs } => [Some(Piece { v, vs, duration, set_phi: None }), None],
            Control::Rcr { v, steer } => {
                if same_angle(steer, phi0) {
                    [Some(Piece { v, vs: 0.0, duration, set_phi: None }), None]
                } else if robot.servo_time <= 0.0 {
                    [Some(Piece { v, vs: 0.0, duration, set_phi: Some(steer) }), None]
                } else {
                    let ts = robot.servo_time.min(duration);
                    let servo = Piece { v: 0.0, vs: (steer - phi0) / robot.servo_time, duration: ts, set_phi: None };
                    let drive =
                        (duration > robot.servo_time).then_some(Piece { v, vs: 0.0, duration: duration - robot.servo_time, set_phi: None });
                    [Some(servo), drive]
                }
            }
        }
    }

    /// |Δθ| of this control held for `duration` from `phi0` [rad].
    pub fn heading_change(&self, phi0: f64, duration: f64, robot: &Robot) -> f64 {
        match *self {
            Control::Rc { v, vs } => (v / robot.wheelbase * tan_integral(phi0, vs, duration, robot.max_steer)).abs(),
            Control::Rcr { v, steer } => {
                let servo = if same_angle(steer, phi0) || robot.servo_time <= 0.0 { 0.0 } else { robot.servo_time };
                (v / robot.wheelbase * steer.tan() * (duration - servo).max(0.0)).abs()
            }
        }
    }
}

/// Whether two steering angles are the same up to the rounding of the servo ramp, so that no servo
/// stage is needed between them.
pub fn same_angle(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9
}

/// Draws controls and expansion times from the quantised grids.
#[derive(Debug, Clone)]
pub struct ControlSampler {
    space: ControlSpaceKind,
    speeds: Vec<f64>,
    second: Vec<f64>,
    max_heading_change: Option<f64>,
    robot: Robot,
}

/// How many draws the rejection sampler makes before it gives up on one control.
const MAX_TRIES: usize = 64;

impl ControlSampler {
    /// A sampler for `robot` in `space`, with the circle limitation `max_heading_change` (rad).
    pub fn new(robot: &Robot, space: ControlSpaceKind, max_heading_change: Option<f64>) -> Self {
        let second = match space {
            ControlSpaceKind::Rc => robot.steer_rate_grid(),
            ControlSpaceKind::Rcr => robot.steer_grid(),
        };
        Self { space, speeds: robot.speed_grid(), second, max_heading_change, robot: robot.clone() }
    }

    /// Draws a control uniformly from the grid cut by the circle limitation for an expansion of
    /// `duration` seconds from steering angle `phi0`; `None` if no admissible pair was drawn.
    pub fn sample<R: Rng>(&self, rng: &mut R, phi0: f64, duration: f64) -> Option<Control> {
        for _ in 0..MAX_TRIES {
            let v = self.speeds[rng.random_range(0..self.speeds.len())];
            let w = self.second[rng.random_range(0..self.second.len())];
            let c = match self.space {
                ControlSpaceKind::Rc => Control::Rc { v, vs: w },
                ControlSpaceKind::Rcr => Control::Rcr { v, steer: w },
            };
            if self.max_heading_change.is_none_or(|m| c.heading_change(phi0, duration, &self.robot) <= m) {
                return Some(c);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::ChaCha8Rng;

    #[test]
    fn sampled_controls_respect_the_circle_limit() {
        let robot = Robot::merlin();
        for space in [ControlSpaceKind::Rc, ControlSpaceKind::Rcr] {
            let s = ControlSampler::new(&robot, space, Some(0.785));
            let mut rng = ChaCha8Rng::seed_from_u64(7);
            let mut n = 0;
            for i in 0..2000 {
                let phi0 = (i as f64 / 2000.0 - 0.5) * 2.0 * robot.max_steer;
                let t = 0.5 + (i % 25) as f64 * 0.1;
                if let Some(c) = s.sample(&mut rng, phi0, t) {
                    n += 1;
                    assert!(c.heading_change(phi0, t, &robot) <= 0.785 + 1e-12, "{c:?}");
                }
            }
            assert!(n > 1900, "sampler gave up too often: {n}");
        }
    }

    #[test]
    fn servo_stage_comes_first_and_stands_still() {
        let mut robot = Robot::merlin();
        robot.servo_time = 0.1;
        let c = Control::Rcr { v: 0.5, steer: 0.3 };
        let [a, b] = c.pieces(0.0, 1.0, &robot);
        let (a, b) = (a.unwrap(), b.unwrap());
        assert_eq!(a.v, 0.0);
        assert!((a.vs * a.duration - 0.3).abs() < 1e-12);
        assert!((b.duration - 0.9).abs() < 1e-12 && b.v == 0.5 && b.vs == 0.0);
        robot.servo_time = 0.0;
        let [a, b] = c.pieces(0.0, 1.0, &robot);
        assert_eq!(a.unwrap().set_phi, Some(0.3));
        assert!(b.is_none());
    }
}
