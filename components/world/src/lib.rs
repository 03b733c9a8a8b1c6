//! What the robot must not hit, and the exact test of whether it hits it.
//!
//! A [`World`] is either a scene of analytic shapes (rectangles and circles inside rectangular
//! bounds, the `merlin-scene/1` format) or an occupancy grid (ROS map_server, MovingAI). Both
//! carry a precomputed [`DistanceField`] over a raster, which answers most queries with one
//! memory read; only states within about one cell diagonal of the contact distance fall through
//! to an exact footprint-versus-obstacle test with parry2d. The result is exact to the geometry
//! (scenes) or to the map resolution (grids) at every state checked.
//!
//! Frames follow REP-103/REP-105: x forward/right, y left/up, angles counter-clockwise, all in the
//! `map` frame; units are SI.

#![warn(missing_docs)]

pub mod checker;
pub mod distance;
pub mod footprint;
pub mod grid;
pub mod movers;
pub mod relief;
pub mod scene;
pub mod world;

pub use checker::CollisionChecker;
pub use distance::DistanceField;
pub use footprint::Footprint;
pub use grid::{Cell, OccupancyGrid};
pub use movers::Mover;
pub use relief::ReliefZone;
pub use scene::{Bounds, Obstacle, Scene};
pub use world::World;

/// Errors raised when a world or footprint is built from invalid numbers.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum WorldError {
    /// A field holds a value that cannot describe real geometry (NaN, negative size, ...).
    #[error("{field}: {reason}")]
    Invalid {
        /// Dotted path of the offending field, e.g. `obstacles[3].w`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
}

impl WorldError {
    /// Shorthand for [`WorldError::Invalid`].
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid { field: field.into(), reason: reason.into() }
    }
}

/// Checks that `value` is finite, naming `field` otherwise.
pub fn require_finite(field: &str, value: f64) -> Result<f64, WorldError> {
    if value.is_finite() { Ok(value) } else { Err(WorldError::invalid(field, format!("must be a finite number, got {value}"))) }
}

/// Checks that `value` is finite and strictly positive, naming `field` otherwise.
pub fn require_positive(field: &str, value: f64) -> Result<f64, WorldError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(WorldError::invalid(field, format!("must be a finite number > 0, got {value}")))
    }
}
