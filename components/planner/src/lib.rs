//! The trajectory planner of Hess, Kempf and Schilling (2013): a kinodynamic RRT over the state
//! (x, y, θ, φ) of a car-like robot, with merlin's extensions as options of the same planner.
//!
//! No I/O: the planner takes a [`merlin_world::CollisionChecker`], a [`Problem`] and a
//! [`PlannerConfig`], and returns a [`PlanOutcome`]. The same call serves the `merlin` command
//! line, the benchmarks, the tests and the planning process.
//!
//! Map of the crate, following the paper:
//! - [`model`]: the vehicle model (eq. 1), its exact/RK3 integration and the servo's two stages;
//! - [`control`]: the control spaces R_C and R_CR, their quantised grids and the circle limitation;
//! - [`metric`]: the metric η (eq. 2, 3); [`nn`]: exact nearest neighbour under η with kiddo;
//! - [`sampling`]: uniform and goal-biased normal state sampling;
//! - [`guide`]: geodesic guidance of the sampling (merlin's extension);
//! - [`rrt`]: Algorithm 1 with k-best control sampling and ExtendWhileValid;
//! - [`steer`]: Reeds-Shepp and Dubins curves, for the analytic goal connection and [`shortcut`];
//! - [`trajectory`]: the backtracked trajectory (controls, dense timed states, cusps);
//! - [`star`]: RRT* with Reeds-Shepp/Dubins edges, anytime (the paper's future work);
//! - [`hybrid`]: Hybrid-A* over position and heading bins (Dolgov et al. 2010, as Nav2's Smac);
//! - [`relief`]: a start or goal within the safety margin, planned from or to with the margin
//!   growing back over the first metres;
//! - [`metrics`]: L_T, C_R, A_S, D_P, D_S and the rest.

#![warn(missing_docs)]

pub mod config;
pub mod control;
pub mod finish;
pub mod guide;
pub mod hybrid;
pub mod metric;
pub mod metrics;
pub mod model;
pub mod nn;
pub mod relief;
pub mod robot;
pub mod rrt;
pub mod sampling;
pub mod shortcut;
pub mod star;
pub mod state;
pub mod steer;
pub mod trajectory;

pub use config::{ControlSpaceKind, GoalCheck, PlannerConfig};
pub use metric::Metric;
pub use metrics::PlanMetrics;
pub use relief::Relieved;
pub use robot::Robot;
pub use rrt::{Failure, PlanOutcome, PlanStats, Planner, Problem, TreeGrowth};
pub use state::{Goal, State};
pub use trajectory::{Piece, Sample, Trajectory};

/// An invalid configuration or problem, naming the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct ConfigError {
    /// Dotted path of the offending field, e.g. `planner.t_min`.
    pub field: String,
    /// What is wrong with it.
    pub reason: String,
}

impl ConfigError {
    /// Builds the error.
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self { field: field.into(), reason: reason.into() }
    }
}

pub(crate) fn finite(field: &str, v: f64) -> Result<f64, ConfigError> {
    if v.is_finite() { Ok(v) } else { Err(ConfigError::new(field, format!("must be a finite number, got {v}"))) }
}

pub(crate) fn non_negative(field: &str, v: f64) -> Result<f64, ConfigError> {
    if finite(field, v)? < 0.0 { Err(ConfigError::new(field, format!("must be >= 0, got {v}"))) } else { Ok(v) }
}

pub(crate) fn positive(field: &str, v: f64) -> Result<f64, ConfigError> {
    if v.is_finite() && v > 0.0 { Ok(v) } else { Err(ConfigError::new(field, format!("must be a finite number > 0, got {v}"))) }
}
