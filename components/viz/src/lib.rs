//! merlin's picture in Rerun. One process ([`merlin-viz`](../merlin_viz/index.html) live, or
//! `merlin viz FILE` from a recording) is the only Rerun writer, so the nodes stay free of
//! Rerun, and the same [`Painter`] renders a live run, a remote one (over Zenoh) and a recorded
//! one.
//!
//! Entity paths follow the REP-105 frames: `world` (z up), `world/map` (the occupancy grid, the
//! goal, the trajectory, the tree, the driven path), `world/map/odom/base_link` (the robot's
//! footprint and heading, its range scan). Time series under `plots/`, node status under
//! `log/<node>`. Timelines: `robot_time` (the messages' stamps) and `plan_iter` (the search).

#![warn(missing_docs)]

pub mod blueprint;
pub mod painter;
pub mod sinks;

pub use painter::{Painter, PainterStats, paint_recording};
