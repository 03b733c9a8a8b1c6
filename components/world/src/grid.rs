//! Occupancy grids in the REP-103 layout: row 0 is the bottom (smallest y), cells are squares of
//! `resolution` metres, and `origin` is the world position of the lower-left corner of cell (0, 0).

use serde::{Deserialize, Serialize};

use crate::{WorldError, require_finite, require_positive};

/// What is known about one cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Cell {
    /// Known to be free.
    Free,
    /// Known to be occupied.
    Occupied,
    /// Not observed.
    Unknown,
}

/// A rectangular occupancy grid.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    /// Number of columns (along x).
    pub width: usize,
    /// Number of rows (along y).
    pub height: usize,
    /// Edge length of a cell [m].
    pub resolution: f64,
    /// World (x, y) of the lower-left corner of cell (0, 0) [m].
    pub origin: [f64; 2],
    /// `width * height` cells, row-major from the bottom row.
    pub cells: Vec<Cell>,
}

impl OccupancyGrid {
    /// Builds a grid after checking that the sizes agree and the numbers are usable.
    pub fn new(width: usize, height: usize, resolution: f64, origin: [f64; 2], cells: Vec<Cell>) -> Result<Self, WorldError> {
        require_positive("resolution", resolution)?;
        require_finite("origin[0]", origin[0])?;
        require_finite("origin[1]", origin[1])?;
        if width == 0 || height == 0 {
            return Err(WorldError::invalid("size", format!("grid must have at least one cell, got {width} x {height}")));
        }
        if cells.len() != width * height {
            return Err(WorldError::invalid(
                "cells",
                format!("expected {width} x {height} = {} cells, got {}", width * height, cells.len()),
            ));
        }
        Ok(Self { width, height, resolution, origin, cells })
    }

    /// The cell at column `col`, row `row`.
    pub fn get(&self, col: usize, row: usize) -> Cell {
        self.cells[row * self.width + col]
    }

    /// Column and row of the cell holding world point (x, y), or `None` outside the grid.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let c = ((x - self.origin[0]) / self.resolution).floor();
        let r = ((y - self.origin[1]) / self.resolution).floor();
        if c >= 0.0 && r >= 0.0 && (c as usize) < self.width && (r as usize) < self.height { Some((c as usize, r as usize)) } else { None }
    }

    /// Column and row of the cell nearest to world point (x, y), clamped into the grid; `None`
    /// for a non-finite point.
    pub fn clamped_cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        if !(x.is_finite() && y.is_finite()) {
            return None;
        }
        let c = ((x - self.origin[0]) / self.resolution).floor().clamp(0.0, (self.width - 1) as f64);
        let r = ((y - self.origin[1]) / self.resolution).floor().clamp(0.0, (self.height - 1) as f64);
        Some((c as usize, r as usize))
    }

    /// World (x, y) of the centre of cell (`col`, `row`).
    pub fn cell_center(&self, col: usize, row: usize) -> [f64; 2] {
        [self.origin[0] + (col as f64 + 0.5) * self.resolution, self.origin[1] + (row as f64 + 0.5) * self.resolution]
    }

    /// Counts of free, occupied and unknown cells.
    pub fn counts(&self) -> (usize, usize, usize) {
        self.cells.iter().fold((0, 0, 0), |(f, o, u), c| match c {
            Cell::Free => (f + 1, o, u),
            Cell::Occupied => (f, o + 1, u),
            Cell::Unknown => (f, o, u + 1),
        })
    }
}
