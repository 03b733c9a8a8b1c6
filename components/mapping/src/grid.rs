//! Occupancy grids between `merlin-world` and the bus: ROS cell values (0 free, 100 occupied,
//! -1 unknown), row 0 at the bottom, origin at the lower-left corner of cell (0, 0).

use std::sync::Arc;

use merlin_interfaces::{Grid, GridHeader, Header, Invalid, Pose2};
use merlin_world::{Cell, CollisionChecker, Footprint, OccupancyGrid, World};

/// The ROS value of a cell.
fn value(c: Cell) -> i8 {
    match c {
        Cell::Free => 0,
        Cell::Occupied => 100,
        Cell::Unknown => -1,
    }
}

/// A grid as a bus message with `header`.
pub fn grid_to_message(g: &OccupancyGrid, header: Header) -> Grid {
    Grid {
        info: GridHeader {
            header,
            width: g.width as u32,
            height: g.height as u32,
            resolution: g.resolution,
            origin: Pose2 { x: g.origin[0], y: g.origin[1], theta: 0.0 },
        },
        cells: g.cells.iter().map(|&c| value(c)).collect(),
    }
}

/// A bus message as a grid, after checking that it is one: the size matches the header, the
/// numbers are finite, the origin is not rotated; cells 1..=100 count as occupied from 50 up
/// (Nav2's occupied threshold 0.65 rounds to the same cells for merlin's own maps, which hold
/// only 0 and 100).
pub fn grid_from_message(m: &Grid) -> Result<OccupancyGrid, Invalid> {
    m.info.validate(m.cells.len())?;
    if m.info.origin.theta != 0.0 {
        return Err(Invalid::new("Grid", "origin.theta", format!("a rotated map origin ({}) is not supported", m.info.origin.theta)));
    }
    let cells = m
        .cells
        .iter()
        .map(|&v| match v {
            v if v < 0 => Cell::Unknown,
            v if v >= 50 => Cell::Occupied,
            _ => Cell::Free,
        })
        .collect();
    OccupancyGrid::new(m.info.width as usize, m.info.height as usize, m.info.resolution, [m.info.origin.x, m.info.origin.y], cells)
        .map_err(|e| Invalid::new("Grid", "cells", e.to_string()))
}

/// A map message as the collision checker of `footprint`: the grid checked, the world and its
/// distance field built (unknown cells blocked when `unknown_is_obstacle`). Planning and
/// tracking turn every map they receive into a checker this one way.
pub fn checker_from_message(m: &Grid, unknown_is_obstacle: bool, footprint: Footprint) -> Result<CollisionChecker, String> {
    let grid = grid_from_message(m).map_err(|e| e.to_string())?;
    let world = World::from_grid(grid, unknown_is_obstacle).map_err(|e| e.to_string())?;
    Ok(CollisionChecker::new(Arc::new(world), footprint))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_size_check() {
        let g = OccupancyGrid::new(
            3,
            2,
            0.5,
            [1.0, -2.0],
            vec![Cell::Free, Cell::Occupied, Cell::Unknown, Cell::Free, Cell::Free, Cell::Occupied],
        )
        .unwrap();
        let m = grid_to_message(&g, Header::default());
        assert_eq!(m.cells, vec![0, 100, -1, 0, 0, 100]);
        assert_eq!(grid_from_message(&m).unwrap(), g);
        let mut short = m.clone();
        short.cells.pop();
        let e = grid_from_message(&short).unwrap_err().to_string();
        assert!(e.contains("Grid"), "{e}");
    }
}
