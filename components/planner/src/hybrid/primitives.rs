//! The motion primitives of Hybrid-A*: arcs at the robot's smallest turning radius (left,
//! right) and straight lines, forward and, where the robot reverses, backward, each long enough
//! to leave its position bin and turning by a whole number of heading bins.

use crate::steer::Turn;

/// One primitive: a steering and a signed length [m] (negative: reverse).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Primitive {
    /// Left, straight or right.
    pub turn: Turn,
    /// Length [m]; negative in reverse.
    pub length: f64,
}

/// The primitive set of a search.
#[derive(Debug, Clone)]
pub struct Primitives {
    /// The primitives, forward first.
    pub all: Vec<Primitive>,
    /// Turning radius [m].
    pub rho: f64,
}

impl Primitives {
    /// Primitives for turning radius `rho`, position bins of `cell` metres and `heading_bins`
    /// heading bins: an arc turns by k bins, k the least for which it is at least a bin's diagonal
    /// long; the straight line is as long as the arc.
    pub fn new(rho: f64, cell: f64, heading_bins: u32, reverse: bool) -> Self {
        let bin = std::f64::consts::TAU / heading_bins as f64;
        let k = ((std::f64::consts::SQRT_2 * cell) / (rho * bin)).ceil().max(1.0);
        let length = rho * bin * k;
        let mut all = Vec::with_capacity(6);
        for sign in if reverse { [1.0, -1.0].as_slice() } else { [1.0].as_slice() } {
            for turn in [Turn::Straight, Turn::Left, Turn::Right] {
                all.push(Primitive { turn, length: sign * length });
            }
        }
        Self { all, rho }
    }

    /// The pose reached from `from` after `s` metres (signed) of `turn`.
    pub fn pose_along(&self, from: (f64, f64, f64), turn: Turn, s: f64) -> (f64, f64, f64) {
        crate::steer::pose_after(from, &[(turn, s / self.rho)], self.rho)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arcs_turn_by_whole_bins_and_leave_the_bin() {
        let p = Primitives::new(0.52, 0.1, 72, true);
        assert_eq!(p.all.len(), 6);
        let l = p.all[0].length;
        assert!(l >= std::f64::consts::SQRT_2 * 0.1 - 1e-12);
        let bins = l / 0.52 / (std::f64::consts::TAU / 72.0);
        assert!((bins - bins.round()).abs() < 1e-9, "{bins} bins");
        // a quarter turn left from the origin, heading +x, ends at (rho, rho) heading +y
        let q = p.pose_along((0.0, 0.0, 0.0), Turn::Left, 0.52 * std::f64::consts::FRAC_PI_2);
        assert!((q.0 - 0.52).abs() < 1e-12 && (q.1 - 0.52).abs() < 1e-12 && (q.2 - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // and right, in reverse: backing with the wheels turned right, the car swings round the
        // centre on its right: it ends behind and to the right, heading +y
        let r = p.pose_along((0.0, 0.0, 0.0), Turn::Right, -0.52 * std::f64::consts::FRAC_PI_2);
        assert!((r.0 + 0.52).abs() < 1e-12 && (r.1 + 0.52).abs() < 1e-12 && (r.2 - std::f64::consts::FRAC_PI_2).abs() < 1e-12, "{r:?}");
    }
}
