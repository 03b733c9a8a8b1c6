//! merlin's localisation (no I/O): the pose of `base_link` in `map`, estimated by a particle
//! filter in the manner of AMCL (Thrun, Burgard, Fox, *Probabilistic Robotics*, ch. 8) from wheel
//! odometry and range scans against the map. The `merlin-localisation` process wires it to the bus.
//!
//! Split by concern: [`pose`] (SE(2) algebra, the map → odom correction), [`config`] (the
//! parameters, checked), [`field`] (the likelihood field of a map), [`motion`] (the odometry
//! motion model), [`search`] (global scan matching over the free space: what seeds a global start
//! and a lost filter's recovery), [`filter`] (particles: predict, weigh, KLD-adaptive low-variance resampling,
//! recovery particles, the estimate) and [`node`] (the process's decisions, an event handler).

#![warn(missing_docs)]

pub mod config;
pub mod field;
pub mod filter;
pub mod motion;
pub mod node;
pub mod pose;
pub mod search;

pub use config::LocalisationConfig;
pub use field::LikelihoodField;
pub use filter::{Estimate, ParticleFilter};
pub use motion::OdomDelta;
pub use node::{Action, LocalisationNode};
pub use pose::Se2;
pub use search::{Hypothesis, search};

#[cfg(test)]
mod tests;
