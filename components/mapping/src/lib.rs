//! merlin's mapping logic (no I/O): occupancy grids to and from bus messages (map updates as
//! rectangles), and the live map, where range scans mark and clear cells beside the loaded map,
//! so that obstacles unknown at planning time appear while the robot drives and go when they
//! have gone. The `merlin-mapping` process wires it to the bus.

#![warn(missing_docs)]

pub mod follow;
pub mod grid;
pub mod live;
pub mod node;

pub use follow::follow_map;
pub use grid::{MapCopy, checker_from_message, grid_from_message, grid_to_message, region_to_message};
pub use live::{LiveMap, LiveMapConfig, Region};
