//! The state q = (x, y, θ, φ) and the goal region.

use serde::{Deserialize, Serialize};

use crate::{ConfigError, finite};

/// The state of the single-track model: position [m], heading [rad] and steering angle [rad],
/// in the `map` frame (REP-103: θ counter-clockwise from +x, φ > 0 steers left).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct State {
    /// Position x [m] of the rear-axle midpoint.
    pub x: f64,
    /// Position y [m].
    pub y: f64,
    /// Heading θ [rad].
    pub theta: f64,
    /// Steering angle φ [rad].
    pub phi: f64,
}

impl State {
    /// A state.
    pub const fn new(x: f64, y: f64, theta: f64, phi: f64) -> Self {
        Self { x, y, theta, phi }
    }

    /// Checks that all four numbers are finite, naming `what` (e.g. `start`) otherwise.
    pub fn validate(&self, what: &str) -> Result<(), ConfigError> {
        finite(&format!("{what}.x"), self.x)?;
        finite(&format!("{what}.y"), self.y)?;
        finite(&format!("{what}.theta"), self.theta)?;
        finite(&format!("{what}.phi"), self.phi)?;
        Ok(())
    }
}

/// Wraps an angle to (-π, π].
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    let mut r = a.rem_euclid(std::f64::consts::TAU);
    if r > std::f64::consts::PI {
        r -= std::f64::consts::TAU;
    }
    r
}

/// The goal region: within `pos_tol` of (x, y) and, if `yaw_tol` is set, within `yaw_tol` of θ.
/// The steering angle at the goal is free.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    /// Goal x [m].
    pub x: f64,
    /// Goal y [m].
    pub y: f64,
    /// Goal heading [rad].
    pub theta: f64,
    /// Position tolerance [m].
    pub pos_tol: f64,
    /// Heading tolerance [rad]; `None` ignores the heading.
    pub yaw_tol: Option<f64>,
}

impl Goal {
    /// The poses (x, y, theta) a goal's centre is checked at for being free: its heading, or
    /// 16 headings around when any heading will do.
    pub fn poses_checked(&self) -> Vec<(f64, f64, f64)> {
        match self.yaw_tol {
            Some(_) => vec![(self.x, self.y, self.theta)],
            None => (0..16).map(|i| (self.x, self.y, self.theta + i as f64 * std::f64::consts::TAU / 16.0)).collect(),
        }
    }

    /// Whether `s` lies in the goal region.
    #[inline]
    pub fn contains(&self, s: &State) -> bool {
        let (dx, dy) = (s.x - self.x, s.y - self.y);
        dx * dx + dy * dy <= self.pos_tol * self.pos_tol && self.yaw_tol.is_none_or(|t| wrap_angle(s.theta - self.theta).abs() <= t)
    }

    /// The goal pose as a state with φ = 0.
    pub fn state(&self) -> State {
        State::new(self.x, self.y, self.theta, 0.0)
    }

    /// Checks the numbers, naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        finite("goal.x", self.x)?;
        finite("goal.y", self.y)?;
        finite("goal.theta", self.theta)?;
        crate::positive("goal.pos_tol", self.pos_tol)?;
        if let Some(t) = self.yaw_tol {
            crate::positive("goal.yaw_tol", t)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_is_in_range_and_periodic() {
        for i in -100..100 {
            let a = i as f64 * 0.37;
            let w = wrap_angle(a);
            assert!(w > -std::f64::consts::PI - 1e-12 && w <= std::f64::consts::PI + 1e-12);
            assert!(((a - w) / std::f64::consts::TAU - ((a - w) / std::f64::consts::TAU).round()).abs() < 1e-9);
        }
    }
}
