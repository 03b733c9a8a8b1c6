//! Scenes of analytic obstacles (the `merlin-scene/1` model): solid rectangles and discs inside
//! rectangular bounds.

use nalgebra::{Isometry2, Vector2};
use parry2d::shape::{Ball, Cuboid, SharedShape};
use serde::{Deserialize, Serialize};

use crate::{WorldError, require_finite, require_positive};

/// The walls of the world: an axis-aligned rectangle [m].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bounds {
    /// Smallest x.
    pub xmin: f64,
    /// Largest x.
    pub xmax: f64,
    /// Smallest y.
    pub ymin: f64,
    /// Largest y.
    pub ymax: f64,
}

impl Bounds {
    /// Checks that the bounds are finite and not empty.
    pub fn validate(&self) -> Result<(), WorldError> {
        for (f, v) in [("bounds.xmin", self.xmin), ("bounds.xmax", self.xmax), ("bounds.ymin", self.ymin), ("bounds.ymax", self.ymax)] {
            require_finite(f, v)?;
        }
        if self.xmax <= self.xmin || self.ymax <= self.ymin {
            return Err(WorldError::invalid(
                "bounds",
                format!("empty: x [{}, {}], y [{}, {}]", self.xmin, self.xmax, self.ymin, self.ymax),
            ));
        }
        Ok(())
    }

    /// Whether (x, y) lies inside or on the bounds.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.xmin && x <= self.xmax && y >= self.ymin && y <= self.ymax
    }

    /// How far (x, y) lies inside the bounds: the distance to the nearest edge [m] (negative
    /// outside).
    pub fn edge_distance(&self, x: f64, y: f64) -> f64 {
        (x - self.xmin).min(self.xmax - x).min(y - self.ymin).min(self.ymax - y)
    }

    /// Width along x [m].
    pub fn width(&self) -> f64 {
        self.xmax - self.xmin
    }

    /// Height along y [m].
    pub fn height(&self) -> f64 {
        self.ymax - self.ymin
    }
}

/// One solid obstacle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Obstacle {
    /// A rectangle centred at (cx, cy), `w` along its local x, `h` along its local y, rotated by
    /// `angle` counter-clockwise.
    Rect {
        /// Centre x [m].
        cx: f64,
        /// Centre y [m].
        cy: f64,
        /// Extent along the local x axis [m].
        w: f64,
        /// Extent along the local y axis [m].
        h: f64,
        /// Rotation [rad].
        angle: f64,
    },
    /// A disc.
    Circle {
        /// Centre x [m].
        cx: f64,
        /// Centre y [m].
        cy: f64,
        /// Radius [m].
        r: f64,
    },
}

impl Obstacle {
    /// Checks the numbers, naming the field under `prefix`.
    pub fn validate(&self, prefix: &str) -> Result<(), WorldError> {
        match *self {
            Obstacle::Rect { cx, cy, w, h, angle } => {
                require_finite(&format!("{prefix}.cx"), cx)?;
                require_finite(&format!("{prefix}.cy"), cy)?;
                require_positive(&format!("{prefix}.w"), w)?;
                require_positive(&format!("{prefix}.h"), h)?;
                require_finite(&format!("{prefix}.angle"), angle)?;
            }
            Obstacle::Circle { cx, cy, r } => {
                require_finite(&format!("{prefix}.cx"), cx)?;
                require_finite(&format!("{prefix}.cy"), cy)?;
                require_positive(&format!("{prefix}.r"), r)?;
            }
        }
        Ok(())
    }

    /// Euclidean distance from (x, y) to the closed shape (0 inside), the rule of `FORMAT.md`.
    pub fn distance_to_point(&self, x: f64, y: f64) -> f64 {
        match *self {
            Obstacle::Rect { cx, cy, w, h, angle } => {
                let (s, c) = angle.sin_cos();
                let (dx, dy) = (x - cx, y - cy);
                let u = (c * dx + s * dy).abs() - w / 2.0;
                let v = (-s * dx + c * dy).abs() - h / 2.0;
                u.max(0.0).hypot(v.max(0.0))
            }
            Obstacle::Circle { cx, cy, r } => ((x - cx).hypot(y - cy) - r).max(0.0),
        }
    }

    /// Axis-aligned bounding box `[xmin, ymin, xmax, ymax]`.
    pub fn aabb(&self) -> [f64; 4] {
        match *self {
            Obstacle::Rect { cx, cy, w, h, angle } => {
                let (s, c) = angle.sin_cos();
                let ex = (c * w / 2.0).abs() + (s * h / 2.0).abs();
                let ey = (s * w / 2.0).abs() + (c * h / 2.0).abs();
                [cx - ex, cy - ey, cx + ex, cy + ey]
            }
            Obstacle::Circle { cx, cy, r } => [cx - r, cy - r, cx + r, cy + r],
        }
    }

    /// The parry2d shape and its pose.
    pub fn shape(&self) -> (Isometry2<f64>, SharedShape) {
        match *self {
            Obstacle::Rect { cx, cy, w, h, angle } => {
                (Isometry2::new(Vector2::new(cx, cy), angle), SharedShape::new(Cuboid::new(Vector2::new(w / 2.0, h / 2.0))))
            }
            Obstacle::Circle { cx, cy, r } => (Isometry2::translation(cx, cy), SharedShape::new(Ball::new(r))),
        }
    }
}

/// A scene: bounds and obstacles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// The walls of the world.
    pub bounds: Bounds,
    /// The obstacles; they may overlap and stick out of the bounds.
    pub obstacles: Vec<Obstacle>,
}

impl Scene {
    /// Checks bounds and every obstacle, naming the first bad field.
    pub fn validate(&self) -> Result<(), WorldError> {
        self.bounds.validate()?;
        for (i, o) in self.obstacles.iter().enumerate() {
            o.validate(&format!("obstacles[{i}]"))?;
        }
        Ok(())
    }
}
