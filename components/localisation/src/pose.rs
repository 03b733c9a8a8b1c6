//! Poses in the plane as rigid transforms (SE(2)): composition, inverse and the relative motion
//! between two poses, the algebra of the map → odom correction (REP-105: `map` → `odom` →
//! `base_link`).

use merlin_interfaces::Pose2;

/// A rigid transform of the plane: rotate by `theta`, then shift by (`x`, `y`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Se2 {
    /// x [m].
    pub x: f64,
    /// y [m].
    pub y: f64,
    /// Heading [rad], within (−π, π].
    pub theta: f64,
}

/// `a` wrapped into (−π, π].
pub fn wrap(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI { w - std::f64::consts::TAU } else { w }
}

impl Se2 {
    /// The transform (x, y, θ).
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta: wrap(theta) }
    }

    /// `self ∘ b`: `b` expressed in the frame `self` maps from.
    pub fn compose(&self, b: &Se2) -> Se2 {
        let (s, c) = self.theta.sin_cos();
        Se2::new(self.x + c * b.x - s * b.y, self.y + s * b.x + c * b.y, self.theta + b.theta)
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Se2 {
        let (s, c) = self.theta.sin_cos();
        Se2::new(-c * self.x - s * self.y, s * self.x - c * self.y, -self.theta)
    }

    /// `self⁻¹ ∘ b`: where `b` lies seen from `self`.
    pub fn between(&self, b: &Se2) -> Se2 {
        self.inverse().compose(b)
    }

    /// A point (px, py) of this frame in the outer frame.
    #[inline]
    pub fn apply(&self, px: f64, py: f64) -> (f64, f64) {
        let (s, c) = self.theta.sin_cos();
        (self.x + c * px - s * py, self.y + s * px + c * py)
    }
}

impl From<Pose2> for Se2 {
    fn from(p: Pose2) -> Self {
        Se2::new(p.x, p.y, p.theta)
    }
}

impl From<Se2> for Pose2 {
    fn from(p: Se2) -> Self {
        Pose2 { x: p.x, y: p.y, theta: p.theta }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Se2, b: Se2) -> bool {
        (a.x - b.x).abs() < 1e-12 && (a.y - b.y).abs() < 1e-12 && wrap(a.theta - b.theta).abs() < 1e-12
    }

    #[test]
    fn composition_inverse_and_between_agree() {
        let a = Se2::new(1.0, 2.0, 0.7);
        let b = Se2::new(-0.5, 0.3, -2.9);
        assert!(close(a.compose(&a.inverse()), Se2::default()));
        assert!(close(a.compose(&a.between(&b)), b));
        // a quarter turn maps x onto y
        let q = Se2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let (x, y) = q.apply(1.0, 0.0);
        assert!(x.abs() < 1e-12 && (y - 1.0).abs() < 1e-12);
        assert!((wrap(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
    }
}
