//! The robot: single-track geometry, actuator limits and resolutions, footprint.

use merlin_world::Footprint;
use serde::{Deserialize, Serialize};

use crate::{ConfigError, positive};

/// A car-like robot reduced to the single-track model (paper §3.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Robot {
    /// Name, for logs.
    #[serde(default = "default_name")]
    pub name: String,
    /// Wheelbase l [m].
    pub wheelbase: f64,
    /// Largest steering angle |φ| [rad].
    pub max_steer: f64,
    /// Largest steering rate |v_s| [rad/s] (control space R_C).
    pub max_steer_rate: f64,
    /// Slowest forward speed sampled [m/s] (> 0).
    pub v_min: f64,
    /// Fastest forward speed [m/s].
    pub v_max: f64,
    /// Whether the robot may drive backwards.
    pub reverse: bool,
    /// Fastest reverse speed, as a magnitude [m/s]; defaults to `v_max`.
    #[serde(default)]
    pub v_reverse_max: Option<f64>,
    /// Resolution δv of the speed grid [m/s].
    pub speed_resolution: f64,
    /// Resolution δφ of the steering-angle grid of R_CR [rad].
    pub steer_resolution: f64,
    /// Resolution δv_s of the steering-rate grid of R_C [rad/s].
    pub steer_rate_resolution: f64,
    /// Regulation time T_servo of the steering servo [s] (R_CR; 0 = instantaneous).
    pub servo_time: f64,
    /// What the robot occupies, in `base_link`.
    pub footprint: Footprint,
    /// Margin [m] added to the footprint on every side for collision checking (0: touch-exact).
    #[serde(default)]
    pub safety_margin: f64,
}

fn default_name() -> String {
    "robot".into()
}

impl Robot {
    /// Checks every field, naming the first bad one under `robot.`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("robot.wheelbase", self.wheelbase)?;
        positive("robot.max_steer", self.max_steer)?;
        if self.max_steer >= std::f64::consts::FRAC_PI_2 {
            return Err(ConfigError::new("robot.max_steer", format!("must be below pi/2, got {}", self.max_steer)));
        }
        positive("robot.max_steer_rate", self.max_steer_rate)?;
        positive("robot.v_min", self.v_min)?;
        positive("robot.v_max", self.v_max)?;
        if self.v_min > self.v_max {
            return Err(ConfigError::new("robot.v_min", format!("{} exceeds v_max {}", self.v_min, self.v_max)));
        }
        if let Some(v) = self.v_reverse_max {
            positive("robot.v_reverse_max", v)?;
            if v < self.v_min {
                return Err(ConfigError::new("robot.v_reverse_max", format!("{v} is below v_min {}", self.v_min)));
            }
        }
        positive("robot.speed_resolution", self.speed_resolution)?;
        positive("robot.steer_resolution", self.steer_resolution)?;
        positive("robot.steer_rate_resolution", self.steer_rate_resolution)?;
        if !(self.servo_time.is_finite() && self.servo_time >= 0.0) {
            return Err(ConfigError::new("robot.servo_time", format!("must be a finite number >= 0, got {}", self.servo_time)));
        }
        if !(self.safety_margin.is_finite() && self.safety_margin >= 0.0) {
            return Err(ConfigError::new("robot.safety_margin", format!("must be a finite number >= 0, got {}", self.safety_margin)));
        }
        self.footprint.validate("robot.footprint").map_err(|e| match e {
            merlin_world::WorldError::Invalid { field, reason } => ConfigError::new(field, reason),
        })
    }

    /// The footprint the planner checks: the real one grown by `safety_margin` on every side.
    pub fn collision_footprint(&self) -> Footprint {
        self.footprint.grown(self.safety_margin)
    }

    /// Fastest reverse speed magnitude [m/s].
    pub fn reverse_speed(&self) -> f64 {
        self.v_reverse_max.unwrap_or(self.v_max)
    }

    /// Smallest turning radius l / tan(φ_max) [m].
    pub fn min_turning_radius(&self) -> f64 {
        self.wheelbase / self.max_steer.tan()
    }

    /// Largest curvature tan(φ_max) / l [1/m].
    pub fn max_curvature(&self) -> f64 {
        self.max_steer.tan() / self.wheelbase
    }

    /// The quantised speeds [m/s]: v_min..=v_max in steps of δv, and their negatives when
    /// reversing is allowed (up to the reverse limit). Zero is never in the grid.
    pub fn speed_grid(&self) -> Vec<f64> {
        let mut out = grid(self.v_min, self.v_max, self.speed_resolution);
        if self.reverse {
            out.extend(grid(self.v_min, self.reverse_speed(), self.speed_resolution).into_iter().map(|v| -v));
        }
        out
    }

    /// The quantised steering angles of R_CR: -φ_max..=φ_max in steps of δφ, always holding 0
    /// and both limits.
    pub fn steer_grid(&self) -> Vec<f64> {
        symmetric_grid(self.max_steer, self.steer_resolution)
    }

    /// The quantised steering rates of R_C: -v_s,max..=v_s,max in steps of δv_s, with 0 and both limits.
    pub fn steer_rate_grid(&self) -> Vec<f64> {
        symmetric_grid(self.max_steer_rate, self.steer_rate_resolution)
    }

    /// MERLIN as merlin ships it (`config/robot/merlin.toml` holds the same numbers).
    pub fn merlin() -> Self {
        Self {
            name: "merlin".into(),
            wheelbase: 0.3,
            max_steer: 30f64.to_radians(),
            max_steer_rate: 1.0,
            v_min: 0.1,
            v_max: 1.0,
            reverse: true,
            v_reverse_max: Some(0.5),
            speed_resolution: 0.1,
            steer_resolution: 1f64.to_radians(),
            steer_rate_resolution: 0.1,
            servo_time: 0.1,
            footprint: Footprint::Rectangle { length: 0.45, width: 0.3, rear_overhang: 0.075 },
            safety_margin: 0.05,
        }
    }
}

/// `lo..=hi` in steps of `step`; the last value is `hi` even when the step does not divide.
fn grid(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let n = ((hi - lo) / step + 1e-9).floor() as usize;
    let mut v: Vec<f64> = (0..=n).map(|i| lo + i as f64 * step).collect();
    if (v[v.len() - 1] - hi).abs() > 1e-9 {
        v.push(hi);
    }
    v
}

/// `-m..=m` in steps of `step` about 0, including 0 and both limits.
fn symmetric_grid(m: f64, step: f64) -> Vec<f64> {
    let pos = grid(0.0, m, step);
    let mut out: Vec<f64> = pos.iter().rev().map(|v| -v).filter(|v| *v < 0.0).collect();
    out.extend(pos);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grids_hold_limits_and_zero() {
        let r = Robot::merlin();
        let s = r.steer_grid();
        assert_eq!(s.first().copied(), Some(-r.max_steer));
        assert_eq!(s.last().copied(), Some(r.max_steer));
        assert!(s.contains(&0.0));
        assert!(s.windows(2).all(|w| w[0] < w[1]));
        let v = r.speed_grid();
        assert!(!v.contains(&0.0));
        assert!(v.iter().any(|&x| x < 0.0), "MERLIN reverses");
        assert!((v.iter().cloned().fold(f64::NEG_INFINITY, f64::max) - 1.0).abs() < 1e-12);
        assert!((v.iter().cloned().fold(f64::INFINITY, f64::min) + 0.5).abs() < 1e-12);
        r.validate().unwrap();
    }
}
