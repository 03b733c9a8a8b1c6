//! The robot's footprint in its `base_link` frame, whose origin is the state's (x, y): the
//! middle of the rear axle for the single-track model.

use nalgebra::{Isometry2, Point2, Vector2};
use parry2d::shape::{Ball, Cuboid, SharedShape};
use serde::{Deserialize, Serialize};

use crate::{WorldError, require_positive};

/// The shape the robot occupies, in `base_link` (x forward, y left).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Footprint {
    /// A disc of `radius` centred at the state's (x, y), as in the OMPL peer's scenes.
    Disc {
        /// Radius [m].
        radius: f64,
    },
    /// A rectangle `length` long (along x) and `width` wide; its rear edge lies
    /// `rear_overhang` behind the rear axle (the state's origin).
    Rectangle {
        /// Extent along x [m].
        length: f64,
        /// Extent along y [m].
        width: f64,
        /// Distance from the rear edge forward to the rear axle [m].
        rear_overhang: f64,
    },
}

impl Footprint {
    /// Checks the numbers, naming the field under `prefix` that is wrong.
    pub fn validate(&self, prefix: &str) -> Result<(), WorldError> {
        match *self {
            Footprint::Disc { radius } => require_positive(&format!("{prefix}.radius"), radius).map(|_| ()),
            Footprint::Rectangle { length, width, rear_overhang } => {
                require_positive(&format!("{prefix}.length"), length)?;
                require_positive(&format!("{prefix}.width"), width)?;
                if !rear_overhang.is_finite() {
                    return Err(WorldError::invalid(format!("{prefix}.rear_overhang"), "must be a finite number"));
                }
                Ok(())
            }
        }
    }

    /// Offset of the footprint's centre from the `base_link` origin, along x [m].
    pub fn center_offset(&self) -> f64 {
        match *self {
            Footprint::Disc { .. } => 0.0,
            Footprint::Rectangle { length, rear_overhang, .. } => length / 2.0 - rear_overhang,
        }
    }

    /// Radius of the smallest disc about the centre that holds the footprint.
    pub fn outer_radius(&self) -> f64 {
        match *self {
            Footprint::Disc { radius } => radius,
            Footprint::Rectangle { length, width, .. } => (length * length + width * width).sqrt() / 2.0,
        }
    }

    /// Radius of the largest disc about the centre inside the footprint.
    pub fn inner_radius(&self) -> f64 {
        match *self {
            Footprint::Disc { radius } => radius,
            Footprint::Rectangle { length, width, .. } => length.min(width) / 2.0,
        }
    }

    /// The footprint as a polygon in `base_link`, counter-clockwise (a disc as the 32-gon around
    /// it, so that the polygon contains the disc).
    pub fn polygon(&self) -> Vec<[f64; 2]> {
        match *self {
            Footprint::Disc { radius } => {
                let r = radius / (std::f64::consts::PI / 32.0).cos();
                (0..32)
                    .map(|i| {
                        let a = i as f64 * std::f64::consts::TAU / 32.0;
                        [r * a.cos(), r * a.sin()]
                    })
                    .collect()
            }
            Footprint::Rectangle { length, width, rear_overhang } => {
                let (r, f, h) = (-rear_overhang, length - rear_overhang, width / 2.0);
                vec![[r, -h], [f, -h], [f, h], [r, h]]
            }
        }
    }

    /// The parry2d shape centred at its own origin (see [`Footprint::center_offset`]).
    pub fn shape(&self) -> SharedShape {
        match *self {
            Footprint::Disc { radius } => SharedShape::new(Ball::new(radius)),
            Footprint::Rectangle { length, width, .. } => SharedShape::new(Cuboid::new(Vector2::new(length / 2.0, width / 2.0))),
        }
    }

    /// Pose of the shape's centre for a robot at (x, y, theta).
    pub fn center_pose(&self, x: f64, y: f64, theta: f64) -> Isometry2<f64> {
        let off = self.center_offset();
        let (s, c) = theta.sin_cos();
        Isometry2::new(Vector2::new(x + off * c, y + off * s), theta)
    }

    /// The footprint grown by `margin` [m] on every side (the rear overhang by the same).
    pub fn grown(&self, margin: f64) -> Footprint {
        match *self {
            Footprint::Disc { radius } => Footprint::Disc { radius: radius + margin },
            Footprint::Rectangle { length, width, rear_overhang } => {
                Footprint::Rectangle { length: length + 2.0 * margin, width: width + 2.0 * margin, rear_overhang: rear_overhang + margin }
            }
        }
    }

    /// The world's axis-aligned box `[x0, y0, x1, y1]` of the footprint at (x, y, theta).
    pub fn world_aabb(&self, x: f64, y: f64, theta: f64) -> [f64; 4] {
        let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        for p in self.world_corners(x, y, theta) {
            b = [b[0].min(p.x), b[1].min(p.y), b[2].max(p.x), b[3].max(p.y)];
        }
        b
    }

    /// Whether the world point (px, py) lies in the footprint at (x, y, theta).
    pub fn contains(&self, x: f64, y: f64, theta: f64, px: f64, py: f64) -> bool {
        let (s, c) = theta.sin_cos();
        let off = self.center_offset();
        let (dx, dy) = (px - x - off * c, py - y - off * s);
        match *self {
            Footprint::Disc { radius } => dx.hypot(dy) <= radius,
            Footprint::Rectangle { length, width, .. } => {
                (dx * c + dy * s).abs() <= length / 2.0 && (-dx * s + dy * c).abs() <= width / 2.0
            }
        }
    }

    /// The footprint's corners in the world for a robot at (x, y, theta) (a disc gives its
    /// axis-aligned bounding square).
    pub fn world_corners(&self, x: f64, y: f64, theta: f64) -> [Point2<f64>; 4] {
        match *self {
            Footprint::Disc { radius: r } => {
                [Point2::new(x - r, y - r), Point2::new(x + r, y - r), Point2::new(x + r, y + r), Point2::new(x - r, y + r)]
            }
            Footprint::Rectangle { length, width, rear_overhang } => {
                let (r, f, h) = (-rear_overhang, length - rear_overhang, width / 2.0);
                let (s, c) = theta.sin_cos();
                let t = |px: f64, py: f64| Point2::new(x + c * px - s * py, y + s * px + c * py);
                [t(r, -h), t(f, -h), t(f, h), t(r, h)]
            }
        }
    }
}
