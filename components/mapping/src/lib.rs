//! merlin's mapping logic (no I/O): occupancy grids to and from bus messages, and the fusion of
//! range scans into the grid, so that obstacles unknown at planning time appear while the robot
//! drives. The `merlin-mapping` process wires it to the bus.

#![warn(missing_docs)]

pub mod fusion;
pub mod grid;
pub mod node;

pub use fusion::{FusionConfig, ScanFuser};
pub use grid::{checker_from_message, grid_from_message, grid_to_message};
