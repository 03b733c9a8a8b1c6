//! Obstacles that move: discs (a person, a cart) walking a polyline at a steady speed, in the
//! simulated world only. Time counts from the robot's first motion (the first true state whose
//! speed is not zero), so the simulator and the judge, which both see that state, place every
//! disc alike, and a scene can time a crossing against the robot's drive. Before `start` a disc
//! stands at the path's first point; at the end it stays there, or walks back (`repeat`).

use serde::{Deserialize, Serialize};

use crate::{Footprint, WorldError, require_finite, require_positive};

/// The speed [m/s] above which the robot counts as moving: the movers' clock starts.
pub const FIRST_MOTION_SPEED: f64 = 1e-3;

/// A disc walking a path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mover {
    /// Radius [m].
    pub radius: f64,
    /// Walking speed [m/s].
    pub speed: f64,
    /// The points walked through, in order [m]; at least two.
    pub path: Vec<[f64; 2]>,
    /// Seconds after the robot first moves that the walk starts.
    #[serde(default)]
    pub start: f64,
    /// At the end, walk back (and forth, for ever); otherwise stay there.
    #[serde(default)]
    pub repeat: bool,
}

impl Mover {
    /// Checks the numbers, naming the field under `prefix` (e.g. `movers[0]`).
    pub fn validate(&self, prefix: &str) -> Result<(), WorldError> {
        require_positive(&format!("{prefix}.radius"), self.radius)?;
        require_positive(&format!("{prefix}.speed"), self.speed)?;
        require_finite(&format!("{prefix}.start"), self.start)?;
        if self.start < 0.0 {
            return Err(WorldError::invalid(format!("{prefix}.start"), format!("must be >= 0 [s], got {}", self.start)));
        }
        if self.path.len() < 2 {
            return Err(WorldError::invalid(format!("{prefix}.path"), format!("needs at least two points, got {}", self.path.len())));
        }
        for (i, p) in self.path.iter().enumerate() {
            require_finite(&format!("{prefix}.path[{i}][0]"), p[0])?;
            require_finite(&format!("{prefix}.path[{i}][1]"), p[1])?;
        }
        if self.length() == 0.0 {
            return Err(WorldError::invalid(format!("{prefix}.path"), "all points are the same: nothing to walk"));
        }
        Ok(())
    }

    /// The path's length [m].
    pub fn length(&self) -> f64 {
        self.path.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum()
    }

    /// Where the disc's centre is `t` seconds after the robot first moved (before it has: `t`
    /// of 0).
    pub fn at(&self, t: f64) -> [f64; 2] {
        let len = self.length();
        let mut s = (t - self.start).max(0.0) * self.speed;
        if self.repeat {
            s %= 2.0 * len;
            if s > len {
                s = 2.0 * len - s;
            }
        } else {
            s = s.min(len);
        }
        for w in self.path.windows(2) {
            let d = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
            if s <= d && d > 0.0 {
                let f = s / d;
                return [w[0][0] + f * (w[1][0] - w[0][0]), w[0][1] + f * (w[1][1] - w[0][1])];
            }
            s -= d;
        }
        self.path[self.path.len() - 1]
    }
}

/// Where a beam from (x, y) along heading `a` first meets a disc centred at `c` of radius `r`,
/// within `max` metres.
pub fn ray_hits_disc(x: f64, y: f64, a: f64, max: f64, c: [f64; 2], r: f64) -> Option<f64> {
    let (dx, dy) = (a.cos(), a.sin());
    let (ox, oy) = (x - c[0], y - c[1]);
    let b = ox * dx + oy * dy;
    let q = ox * ox + oy * oy - r * r;
    let disc = b * b - q;
    if disc < 0.0 {
        return None;
    }
    let root = disc.sqrt();
    let t = if -b - root >= 0.0 { -b - root } else { -b + root };
    (t >= 0.0 && t <= max && q > 0.0).then_some(t)
}

/// Whether `footprint` at (x, y, theta) touches a disc centred at `c` of radius `r`.
pub fn footprint_touches_disc(footprint: &Footprint, x: f64, y: f64, theta: f64, c: [f64; 2], r: f64) -> bool {
    if let Footprint::Disc { radius } = *footprint {
        return (c[0] - x).hypot(c[1] - y) <= radius + r;
    }
    if footprint.contains(x, y, theta, c[0], c[1]) {
        return true;
    }
    let corners: Vec<[f64; 2]> = footprint.world_corners(x, y, theta).iter().map(|p| [p.x, p.y]).collect();
    (0..corners.len()).any(|i| {
        let (a, b) = (corners[i], corners[(i + 1) % corners.len()]);
        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
        let l2 = ex * ex + ey * ey;
        let f = if l2 > 0.0 { (((c[0] - a[0]) * ex + (c[1] - a[1]) * ey) / l2).clamp(0.0, 1.0) } else { 0.0 };
        (a[0] + f * ex - c[0]).hypot(a[1] + f * ey - c[1]) <= r
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn walker(repeat: bool) -> Mover {
        Mover { radius: 0.25, speed: 0.5, path: vec![[0.0, 0.0], [2.0, 0.0], [2.0, 1.0]], start: 2.0, repeat }
    }

    #[test]
    fn a_mover_waits_walks_and_stays_or_walks_back() {
        let m = walker(false);
        assert_eq!(m.at(0.0), [0.0, 0.0]);
        assert_eq!(m.at(2.0), [0.0, 0.0], "starts at 2 s");
        assert_eq!(m.at(4.0), [1.0, 0.0]);
        assert_eq!(m.at(7.0), [2.0, 0.5], "round the corner");
        assert_eq!(m.at(100.0), [2.0, 1.0], "stays at the end");
        let back = walker(true);
        assert_eq!(back.at(9.0), [2.0, 0.5], "3 m walked of 6: 0.5 m back from the end");
        assert_eq!(back.at(14.0), [0.0, 0.0], "back at the start after 12 s");
        let mut bad = walker(false);
        bad.path.truncate(1);
        assert!(bad.validate("movers[2]").unwrap_err().to_string().contains("movers[2].path"));
        bad = Mover { speed: -1.0, ..walker(false) };
        assert!(bad.validate("movers[0]").unwrap_err().to_string().contains("movers[0].speed"));
    }

    #[test]
    fn beams_and_footprints_meet_discs() {
        assert_eq!(ray_hits_disc(0.0, 0.0, 0.0, 8.0, [3.0, 0.0], 0.5), Some(2.5));
        assert_eq!(ray_hits_disc(0.0, 0.0, std::f64::consts::PI, 8.0, [3.0, 0.0], 0.5), None, "behind");
        assert_eq!(ray_hits_disc(0.0, 0.0, 0.0, 2.0, [3.0, 0.0], 0.5), None, "out of range");
        assert_eq!(ray_hits_disc(0.0, 0.0, 0.0, 8.0, [3.0, 0.6], 0.5), None, "beside");
        let robot = Footprint::Rectangle { length: 0.45, width: 0.3, rear_overhang: 0.075 };
        // the front edge at x = 0.375, the sides at y = +-0.15
        assert!(footprint_touches_disc(&robot, 0.0, 0.0, 0.0, [0.6, 0.0], 0.25));
        assert!(!footprint_touches_disc(&robot, 0.0, 0.0, 0.0, [0.65, 0.0], 0.25));
        assert!(footprint_touches_disc(&robot, 0.0, 0.0, 0.0, [0.1, 0.39], 0.25), "at the side");
        assert!(!footprint_touches_disc(&robot, 0.0, 0.0, 0.0, [0.58, 0.33], 0.25), "off the corner (a grown box would say touching)");
    }
}
