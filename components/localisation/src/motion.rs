//! The odometry motion model (Thrun et al., *Probabilistic Robotics* §5.4, AMCL's `diff` model):
//! the motion between two odometry poses as a turn, a straight stretch and a second turn, each
//! sampled with noise that grows with the turns and the distance. A car-like robot's arc between
//! two odometry readings a few centimetres apart is such a motion to well within the noise. Driving
//! backwards is a negative stretch (not a half-turn, a straight stretch and another half-turn,
//! whose rotation noise would scatter the particles).

use rand_distr::{Distribution, Normal};

use crate::LocalisationConfig;
use crate::pose::{Se2, wrap};

/// A motion between two odometry poses.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OdomDelta {
    /// First turn [rad].
    pub rot1: f64,
    /// Stretch along the heading after it [m] (negative: backwards).
    pub trans: f64,
    /// Second turn [rad].
    pub rot2: f64,
}

impl OdomDelta {
    /// The motion from odometry pose `a` to `b`.
    pub fn between(a: Se2, b: Se2) -> Self {
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        let mut trans = dx.hypot(dy);
        let mut rot1 = if trans < 1e-4 { 0.0 } else { wrap(dy.atan2(dx) - a.theta) };
        if rot1.abs() > std::f64::consts::FRAC_PI_2 {
            // backwards: the stretch goes against the heading
            rot1 = wrap(rot1 - std::f64::consts::PI);
            trans = -trans;
        }
        Self { rot1, trans, rot2: wrap(b.theta - a.theta - rot1) }
    }

    /// Its translation [m] and rotation [rad], unsigned: what `update_min_d` and `update_min_a` measure.
    pub fn size(&self) -> (f64, f64) {
        (self.trans.abs(), wrap(self.rot1 + self.rot2).abs())
    }

    /// `p` moved by this motion exactly.
    pub fn apply(&self, p: Se2) -> Se2 {
        let heading = p.theta + self.rot1;
        Se2::new(p.x + self.trans * heading.cos(), p.y + self.trans * heading.sin(), heading + self.rot2)
    }

    /// `p` moved by this motion with noise drawn from `rng`.
    pub fn sample(&self, p: Se2, cfg: &LocalisationConfig, rng: &mut impl rand::Rng) -> Se2 {
        let t = self.trans.abs();
        // turns through the half-turn (a small turn backwards) count as small turns
        let r1 = self.rot1.abs().min((std::f64::consts::PI - self.rot1.abs()).abs());
        let r2 = self.rot2.abs().min((std::f64::consts::PI - self.rot2.abs()).abs());
        let n = |sd: f64, rng: &mut dyn rand::Rng| if sd > 0.0 { Normal::new(0.0, sd).map_or(0.0, |d| d.sample(rng)) } else { 0.0 };
        let rot1 = self.rot1 - n(cfg.alpha_rot_rot * r1 + cfg.alpha_rot_trans * t, rng);
        let trans = self.trans - n(cfg.alpha_trans_trans * t + cfg.alpha_trans_rot * (r1 + r2), rng);
        let rot2 = self.rot2 - n(cfg.alpha_rot_rot * r2 + cfg.alpha_rot_trans * t, rng);
        let heading = p.theta + rot1;
        Se2::new(p.x + trans * heading.cos(), p.y + trans * heading.sin(), heading + rot2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::ChaCha8Rng;

    #[test]
    fn a_noiseless_motion_carries_a_pose_from_a_to_b() {
        let quiet = LocalisationConfig {
            alpha_rot_rot: 0.0,
            alpha_rot_trans: 0.0,
            alpha_trans_trans: 0.0,
            alpha_trans_rot: 0.0,
            ..Default::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for (a, b) in [
            (Se2::new(0.0, 0.0, 0.0), Se2::new(0.1, 0.01, 0.05)),
            (Se2::new(1.0, 2.0, 1.0), Se2::new(1.0 - 0.05 * 1f64.cos(), 2.0 - 0.05 * 1f64.sin(), 1.02)), // backwards
            (Se2::new(0.0, 0.0, 3.1), Se2::new(0.0, 0.0, -3.1)),                                         // turn on the spot
        ] {
            let d = OdomDelta::between(a, b);
            let p = d.sample(a, &quiet, &mut rng);
            assert!((p.x - b.x).abs() < 1e-12 && (p.y - b.y).abs() < 1e-12 && wrap(p.theta - b.theta).abs() < 1e-12, "{a:?} {b:?} {d:?}");
        }
        let back = OdomDelta::between(Se2::new(0.0, 0.0, 0.0), Se2::new(-0.1, 0.0, 0.0));
        assert!(back.trans < 0.0 && back.rot1.abs() < 1e-12, "backwards is a negative stretch: {back:?}");
    }

    #[test]
    fn noise_grows_with_the_distance() {
        let cfg = LocalisationConfig::default();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let spread = |d: f64, rng: &mut ChaCha8Rng| {
            let m = OdomDelta::between(Se2::default(), Se2::new(d, 0.0, 0.0));
            let ys: Vec<f64> = (0..2000).map(|_| m.sample(Se2::default(), &cfg, rng).y).collect();
            (ys.iter().map(|y| y * y).sum::<f64>() / ys.len() as f64).sqrt()
        };
        let (short, long) = (spread(0.05, &mut rng), spread(0.5, &mut rng));
        assert!(long > 5.0 * short, "{short} {long}");
    }
}
