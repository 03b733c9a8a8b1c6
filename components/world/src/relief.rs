//! Relief: places where the robot may come closer to obstacles than its safety margin allows.
//!
//! A robot that stands within its own margin (localisation noise in a door, an obstacle found
//! beside it) must still be able to drive away, and a goal whose region touches the margin must
//! still be reachable. A [`ReliefZone`] is a set of rings about a point; inside a ring the
//! footprint checked is the ring's (the real one at the centre, growing back to the full margin
//! ring by ring). Outside every zone the checker's own footprint applies, so the margin is
//! restored as soon as the path leaves the zone. Costmaps solve the same problem by clearing the
//! robot's footprint; here the clearance is given up only where the robot already is or must go.

use serde::{Deserialize, Serialize};

use crate::footprint::Footprint;

/// Rings about a point, each with the footprint checked inside it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReliefZone {
    /// Centre x [m] (the pose's reference point: the rear axle's middle).
    pub x: f64,
    /// Centre y [m].
    pub y: f64,
    /// `(radius [m], footprint)`, radii ascending; the footprint of the innermost ring that holds
    /// a point applies to it.
    pub rings: Vec<(f64, Footprint)>,
}

impl ReliefZone {
    /// Rings about (x, y) out to `length` [m]: `steps` rings whose margins over the real
    /// `footprint` grow from `from` to `to` (the full margin is not a ring: outside the zone it
    /// applies anyway).
    pub fn growing(x: f64, y: f64, footprint: Footprint, from: f64, to: f64, length: f64, steps: usize) -> Self {
        let steps = steps.max(1);
        let rings = (0..steps)
            .map(|i| {
                let f = i as f64 / steps as f64;
                (length * (i + 1) as f64 / steps as f64, footprint.grown(from + (to - from) * f))
            })
            .collect();
        Self { x, y, rings }
    }

    /// The footprint checked at (x, y), if the point lies in the zone.
    pub fn footprint_at(&self, x: f64, y: f64) -> Option<(usize, &Footprint)> {
        let d2 = (x - self.x).powi(2) + (y - self.y).powi(2);
        self.rings.iter().enumerate().find(|(_, (r, _))| d2 <= r * r).map(|(i, (_, f))| (i, f))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rings_grow_outwards_and_end_below_the_full_margin() {
        let real = Footprint::Rectangle { length: 0.45, width: 0.3, rear_overhang: 0.075 };
        let z = ReliefZone::growing(1.0, 2.0, real, 0.0, 0.1, 1.0, 4);
        assert_eq!(z.rings.len(), 4);
        assert_eq!(z.footprint_at(1.0, 2.0).map(|(i, f)| (i, *f)), Some((0, real)), "the real footprint at the centre");
        let (i, f) = z.footprint_at(1.6, 2.0).unwrap();
        assert_eq!(i, 2);
        assert_eq!(*f, real.grown(0.05));
        assert!(z.footprint_at(2.01, 2.0).is_none(), "outside the zone the checker's own footprint applies");
    }
}
