//! Occupancy grids between `merlin-world` and the bus: ROS cell values (0 free, 100 occupied,
//! -1 unknown), row 0 at the bottom, origin at the lower-left corner of cell (0, 0).
//!
//! A map update (`map_update`) is a rectangle of the map as a grid of its own, as ROS's
//! `map_msgs/OccupancyGridUpdate`: its origin the lower-left corner of one of the map's cells, its
//! cells the map's, the whole map at most. A receiver keeps its copy of the map
//! ([`MapCopy`]) and writes each update over it; a rectangle that does not fit the map is refused
//! with the reason.

use std::sync::Arc;

use merlin_interfaces::{Grid, GridHeader, Header, Invalid, Pose2};
use merlin_world::{Cell, CollisionChecker, Footprint, OccupancyGrid, World};

use crate::live::Region;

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
    region_to_message(g, Region { col: 0, row: 0, width: g.width, height: g.height }, header)
}

/// The rectangle `region` of `g` as a map update with `header`.
pub fn region_to_message(g: &OccupancyGrid, region: Region, header: Header) -> Grid {
    let mut cells = Vec::with_capacity(region.area());
    for r in region.row..region.row + region.height {
        let row = &g.cells[r * g.width + region.col..r * g.width + region.col + region.width];
        cells.extend(row.iter().map(|&c| value(c)));
    }
    let [x, y] = [g.origin[0] + region.col as f64 * g.resolution, g.origin[1] + region.row as f64 * g.resolution];
    Grid {
        info: GridHeader {
            header,
            width: region.width as u32,
            height: region.height as u32,
            resolution: g.resolution,
            origin: Pose2 { x, y, theta: 0.0 },
        },
        cells,
    }
}

/// Where update `u` lies in map `m`: its first column and row, after checking that it is a
/// rectangle of the map's cells (the same resolution, an origin on a cell corner, inside).
pub fn region_in(m: &GridHeader, u: &GridHeader, cells: usize) -> Result<Region, Invalid> {
    u.validate(cells)?;
    let bad = |field: &str, reason: String| Invalid::new("Grid", field, format!("map update: {reason}"));
    if (u.resolution - m.resolution).abs() > 1e-9 * m.resolution {
        return Err(bad("resolution", format!("{} m, the map's is {} m", u.resolution, m.resolution)));
    }
    if u.origin.theta != m.origin.theta {
        return Err(bad("origin.theta", format!("{}, the map's is {}", u.origin.theta, m.origin.theta)));
    }
    let (gc, gr) = ((u.origin.x - m.origin.x) / m.resolution, (u.origin.y - m.origin.y) / m.resolution);
    let (c, r) = (gc.round(), gr.round());
    if (gc - c).abs() > 1e-3 || (gr - r).abs() > 1e-3 {
        return Err(bad("origin", format!("({}, {}) is not a corner of the map's cells", u.origin.x, u.origin.y)));
    }
    if c < 0.0 || r < 0.0 || c + u.width as f64 > m.width as f64 || r + u.height as f64 > m.height as f64 {
        return Err(bad(
            "origin",
            format!("{} x {} cells from column {c}, row {r} leave the map of {} x {}", u.width, u.height, m.width, m.height),
        ));
    }
    Ok(Region { col: c as usize, row: r as usize, width: u.width as usize, height: u.height as usize })
}

/// A receiver's copy of the map: the last map, each update written over it in turn.
#[derive(Debug, Clone, Default)]
pub struct MapCopy {
    map: Option<Grid>,
}

impl MapCopy {
    /// A new map (on `map`): it replaces the copy, once its size is checked (the copy keeps the
    /// last good one otherwise).
    pub fn on_map(&mut self, m: Grid) -> Result<&Grid, Invalid> {
        m.info.validate(m.cells.len())?;
        Ok(self.map.insert(m))
    }

    /// An update (on `map_update`) written over the copy, which takes its stamp; refused when
    /// there is no map yet or the rectangle does not fit it.
    pub fn on_update(&mut self, u: &Grid) -> Result<&Grid, Invalid> {
        let Some(m) = self.map.as_mut() else {
            return Err(Invalid::new("Grid", "header", "map update before any map: ignored".to_string()));
        };
        let at = region_in(&m.info, &u.info, u.cells.len())?;
        let w = m.info.width as usize;
        for (i, row) in u.cells.chunks_exact(at.width).enumerate() {
            let start = (at.row + i) * w + at.col;
            m.cells[start..start + at.width].copy_from_slice(row);
        }
        m.info.header = u.info.header;
        Ok(m)
    }

    /// The map as it stands.
    pub fn get(&self) -> Option<&Grid> {
        self.map.as_ref()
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

    #[test]
    fn updates_are_rectangles_written_over_the_copy_and_must_fit() {
        let map = OccupancyGrid::new(4, 3, 0.5, [1.0, -2.0], vec![Cell::Free; 12]).unwrap();
        let mut live = map.clone();
        live.cells[4 + 2] = Cell::Occupied; // column 2, row 1
        live.cells[2 * 4 + 3] = Cell::Unknown; // column 3, row 2
        let region = Region { col: 2, row: 1, width: 2, height: 2 };
        let u = region_to_message(&live, region, Header { seq: 7, ..Header::default() });
        assert_eq!((u.info.origin.x, u.info.origin.y, u.cells.clone()), (2.0, -1.5, vec![100, 0, 0, -1]));
        let mut copy = MapCopy::default();
        assert!(copy.on_update(&u).unwrap_err().to_string().contains("before any map"));
        copy.on_map(grid_to_message(&map, Header::default())).unwrap();
        let after = copy.on_update(&u).unwrap();
        assert_eq!(grid_from_message(after).unwrap(), live, "the copy is the live map");
        assert_eq!(after.info.header.seq, 7, "and takes the update's stamp");
        // off the cell corners, outside, another resolution: refused, naming the field
        for (field, change) in [
            ("origin", Box::new(|g: &mut Grid| g.info.origin.x += 0.2) as Box<dyn Fn(&mut Grid)>),
            ("origin", Box::new(|g: &mut Grid| g.info.origin.x += 0.5)),
            ("origin", Box::new(|g: &mut Grid| g.info.origin.y -= 1.0)),
            ("resolution", Box::new(|g: &mut Grid| g.info.resolution = 0.25)),
        ] {
            let mut bad = u.clone();
            change(&mut bad);
            let e = copy.on_update(&bad).unwrap_err();
            assert_eq!(e.field, field, "{e}");
            assert!(e.to_string().contains("map update"), "{e}");
        }
        assert_eq!(grid_from_message(copy.get().unwrap()).unwrap(), live, "a refused update changes nothing");
    }
}
