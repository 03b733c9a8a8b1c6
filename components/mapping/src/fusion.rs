//! Range scans into the occupancy grid: a beam's end point votes for its cell, and a free cell
//! that gathers `min_hits` votes becomes occupied. Hits close to an obstacle the map already holds
//! are that obstacle seen again (odometry drift moves them by a few centimetres) and do not vote;
//! hits outside the grid, or near its edge, are the map's edge. A scan never erases an obstacle
//! of the loaded map. What the robot's own footprint covers is cleared of found obstacles, as
//! costmaps clear the footprint: the robot stands there, so nothing found there is real (a hit
//! fused at a noisy pose, the robot's own wheel seen); a loaded obstacle under the robot is the
//! map's mistake or the pose's, and stays for the planner to refuse with that reason.

use merlin_interfaces::{Scan, ScanHeader};
use merlin_world::{Cell, Footprint, OccupancyGrid};

/// Settings of the fusion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusionConfig {
    /// Votes a cell needs to become occupied.
    pub min_hits: u16,
    /// Hits within this distance [m] of an obstacle of the loaded map do not vote.
    pub known_guard: f64,
    /// A cell found occupied also blocks its free neighbours within this distance [m]: the
    /// sensor sees only an obstacle's surface, a few cells of it at first, and the gaps between
    /// them are not passages.
    pub inflate: f64,
}

impl Default for FusionConfig {
    fn default() -> Self {
        Self { min_hits: 3, known_guard: 0.15, inflate: 0.1 }
    }
}

/// The grid, the votes, and the distance of each cell to the loaded map's obstacles.
#[derive(Debug, Clone)]
pub struct ScanFuser {
    grid: OccupancyGrid,
    votes: Vec<u16>,
    near_known: Vec<bool>,
    /// Occupied in the loaded map (never cleared).
    loaded: Vec<bool>,
    cfg: FusionConfig,
}

impl ScanFuser {
    /// Starts from the loaded map `grid`.
    pub fn new(grid: OccupancyGrid, cfg: FusionConfig) -> Self {
        let (w, h) = (grid.width, grid.height);
        let reach = (cfg.known_guard / grid.resolution).ceil() as isize;
        let mut near_known = vec![false; w * h];
        // the map's edge is an obstacle too (the planner never leaves the map): beams that end
        // there see the edge, not a new obstacle
        let border = reach.max(1) as usize;
        for r in 0..h {
            for c in 0..w {
                if r < border || c < border || r + border >= h || c + border >= w {
                    near_known[r * w + c] = true;
                }
            }
        }
        for r in 0..h {
            for c in 0..w {
                if grid.cells[r * w + c] != Cell::Occupied {
                    continue;
                }
                for dr in -reach..=reach {
                    for dc in -reach..=reach {
                        let (rr, cc) = (r as isize + dr, c as isize + dc);
                        if rr >= 0 && cc >= 0 && (rr as usize) < h && (cc as usize) < w {
                            near_known[rr as usize * w + cc as usize] = true;
                        }
                    }
                }
            }
        }
        let loaded = grid.cells.iter().map(|c| *c == Cell::Occupied).collect();
        Self { votes: vec![0; w * h], near_known, loaded, grid, cfg }
    }

    /// Forgets the found obstacles (and the votes) of every cell whose centre lies within
    /// `radius` of (x, y); returns how many obstacle cells were forgotten.
    pub fn forget_within(&mut self, x: f64, y: f64, radius: f64) -> usize {
        let (Some((c0, r0)), Some((c1, r1))) =
            (self.grid.clamped_cell_of(x - radius, y - radius), self.grid.clamped_cell_of(x + radius, y + radius))
        else {
            return 0;
        };
        let mut n = 0;
        for r in r0..=r1 {
            for c in c0..=c1 {
                let [qx, qy] = self.grid.cell_center(c, r);
                let k = r * self.grid.width + c;
                if (qx - x).hypot(qy - y) > radius || self.loaded[k] {
                    continue;
                }
                self.votes[k] = 0;
                if self.grid.cells[k] == Cell::Occupied {
                    self.grid.cells[k] = Cell::Free;
                    n += 1;
                }
            }
        }
        n
    }

    /// Clears the found obstacles (and their votes) in every cell that `footprint` at (x, y,
    /// theta) touches; returns the cells cleared.
    pub fn clear_footprint(&mut self, footprint: &Footprint, x: f64, y: f64, theta: f64) -> Vec<(usize, usize)> {
        let res = self.grid.resolution;
        // a cell's square touches the footprint when its centre lies within the footprint grown
        // by half the square's diagonal (a superset: the cells cleared are the robot's or next to it)
        let grown = footprint.grown(res * std::f64::consts::FRAC_1_SQRT_2);
        let [x0, y0, x1, y1] = grown.world_aabb(x, y, theta);
        let (Some((c0, r0)), Some((c1, r1))) = (self.grid.clamped_cell_of(x0, y0), self.grid.clamped_cell_of(x1, y1)) else {
            return Vec::new();
        };
        let mut cleared = Vec::new();
        for r in r0..=r1 {
            for col in c0..=c1 {
                let k = r * self.grid.width + col;
                if self.grid.cells[k] != Cell::Occupied || self.loaded[k] {
                    continue;
                }
                let [qx, qy] = self.grid.cell_center(col, r);
                if grown.contains(x, y, theta, qx, qy) {
                    self.grid.cells[k] = Cell::Free;
                    self.votes[k] = 0;
                    cleared.push((col, r));
                }
            }
        }
        cleared
    }

    /// The grid with every obstacle found so far.
    pub fn grid(&self) -> &OccupancyGrid {
        &self.grid
    }

    /// Fuses `scan`, taken at pose (x, y, theta) of the sensor; returns the cells that became
    /// occupied.
    pub fn fuse(&mut self, x: f64, y: f64, theta: f64, scan: &Scan) -> Vec<(usize, usize)> {
        self.fuse_ranges(x, y, theta, &scan.info, &scan.ranges)
    }

    /// [`ScanFuser::fuse`] on a scan's header and ranges where they lie (a view of the bus's
    /// shared memory: nothing copied).
    pub fn fuse_ranges(&mut self, x: f64, y: f64, theta: f64, info: &ScanHeader, ranges: &[f32]) -> Vec<(usize, usize)> {
        let mut added = Vec::new();
        for (i, &r) in ranges.iter().enumerate() {
            if !r.is_finite() || r < info.range_min || r >= info.range_max {
                continue;
            }
            let a = theta + (info.angle_min + info.angle_increment * i as f32) as f64;
            // a hit lies on the obstacle's surface: go half a cell further to land inside it
            let d = r as f64 + self.grid.resolution * 0.5;
            let (hx, hy) = (x + d * a.cos(), y + d * a.sin());
            let Some((c, row)) = self.grid.cell_of(hx, hy) else { continue };
            let k = row * self.grid.width + c;
            if self.near_known[k] || self.grid.cells[k] == Cell::Occupied {
                continue;
            }
            self.votes[k] = self.votes[k].saturating_add(1);
            if self.votes[k] >= self.cfg.min_hits {
                self.grid.cells[k] = Cell::Occupied;
                added.push((c, row));
                self.inflate_around(c, row, &mut added);
            }
        }
        added
    }
}

impl ScanFuser {
    fn inflate_around(&mut self, c: usize, r: usize, added: &mut Vec<(usize, usize)>) {
        let res = self.grid.resolution;
        let n = (self.cfg.inflate / res).floor() as isize;
        let (w, h) = (self.grid.width as isize, self.grid.height as isize);
        for dr in -n..=n {
            for dc in -n..=n {
                let (cc, rr) = (c as isize + dc, r as isize + dr);
                if cc < 0 || rr < 0 || cc >= w || rr >= h || ((dc * dc + dr * dr) as f64).sqrt() * res > self.cfg.inflate {
                    continue;
                }
                let k = rr as usize * self.grid.width + cc as usize;
                if self.grid.cells[k] == Cell::Free {
                    self.grid.cells[k] = Cell::Occupied;
                    added.push((cc as usize, rr as usize));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use merlin_interfaces::ScanHeader;

    fn scan(ranges: Vec<f32>) -> Scan {
        let n = ranges.len() as f32;
        Scan {
            info: ScanHeader {
                angle_min: -0.5,
                angle_increment: if n > 1.0 { 1.0 / (n - 1.0) } else { 0.0 },
                range_min: 0.05,
                range_max: 8.0,
                ..Default::default()
            },
            ranges,
        }
    }

    #[test]
    fn new_obstacles_need_votes_and_known_ones_are_left_alone() {
        // 4 x 4 m at 0.1 m, a wall along x = 3.5 m
        let (w, h) = (40, 40);
        let mut cells = vec![Cell::Free; w * h];
        for r in 0..h {
            cells[r * w + 35] = Cell::Occupied;
        }
        let grid = OccupancyGrid::new(w, h, 0.1, [0.0, 0.0], cells).unwrap();
        let mut f = ScanFuser::new(grid, FusionConfig { inflate: 0.0, ..FusionConfig::default() });
        // one beam straight ahead (angle_min -0.5 + 0.5 = 0 for 3 beams at index 1), hitting at 2 m
        let s = scan(vec![f32::INFINITY, 1.95, f32::INFINITY]);
        assert!(f.fuse(0.5, 2.05, 0.0, &s).is_empty(), "one vote is not enough");
        assert!(f.fuse(0.5, 2.05, 0.0, &s).is_empty());
        let added = f.fuse(0.5, 2.05, 0.0, &s);
        assert_eq!(added, vec![(25, 20)], "the third vote marks the cell at x = 2.5 m");
        assert_eq!(f.grid().get(25, 20), Cell::Occupied);
        // the known wall seen again, a little off: no change
        let wall = scan(vec![f32::INFINITY, 2.93, f32::INFINITY]);
        for _ in 0..5 {
            assert!(f.fuse(0.5, 1.05, 0.0, &wall).is_empty());
        }
        // out of range and outside the grid: ignored
        let far = scan(vec![f32::INFINITY, 9.0, f32::INFINITY]);
        assert!(f.fuse(0.5, 1.05, 0.0, &far).is_empty());
    }

    #[test]
    fn the_footprint_clears_found_obstacles_but_not_loaded_ones() {
        // a loaded wall along x = 2.55 m; found obstacles at x = 2.05 m, under the robot
        let (w, h) = (40, 40);
        let mut cells = vec![Cell::Free; w * h];
        for r in 0..h {
            cells[r * w + 25] = Cell::Occupied;
        }
        let grid = OccupancyGrid::new(w, h, 0.1, [0.0, 0.0], cells).unwrap();
        let mut f = ScanFuser::new(grid, FusionConfig { min_hits: 1, known_guard: 0.15, inflate: 0.0 });
        let s = scan(vec![f32::INFINITY, 1.95, f32::INFINITY]);
        assert_eq!(f.fuse(0.0, 2.05, 0.0, &s), vec![(20, 20)]);
        let robot = Footprint::Rectangle { length: 0.45, width: 0.3, rear_overhang: 0.075 };
        assert!(f.clear_footprint(&robot, 1.0, 2.05, 0.0).is_empty(), "nothing found under the robot 1 m before it");
        let cleared = f.clear_footprint(&robot, 1.8, 2.05, 0.0);
        assert_eq!(cleared, vec![(20, 20)], "the robot stands on it now");
        assert_eq!(f.grid().get(20, 20), Cell::Free);
        assert!(f.clear_footprint(&robot, 2.3, 2.05, 0.0).is_empty(), "the loaded wall under the robot stays");
        assert_eq!(f.grid().get(25, 20), Cell::Occupied);
        assert_eq!(f.fuse(0.0, 2.05, 0.0, &s), vec![(20, 20)], "its votes start again from none (one needed here)");
        // asked to forget within 0.3 m of (2, 2): the finding goes, the loaded wall 0.5 m away stays
        assert_eq!(f.forget_within(2.0, 2.0, 0.3), 1);
        assert_eq!((f.grid().get(20, 20), f.grid().get(25, 20)), (Cell::Free, Cell::Occupied));
        assert_eq!(f.forget_within(2.55, 2.05, 0.3), 0, "a loaded obstacle is never forgotten");
    }

    #[test]
    fn a_found_cell_blocks_its_neighbours() {
        let grid = OccupancyGrid::new(40, 40, 0.1, [0.0, 0.0], vec![Cell::Free; 1600]).unwrap();
        let mut f = ScanFuser::new(grid, FusionConfig { min_hits: 1, known_guard: 0.15, inflate: 0.1 });
        let added = f.fuse(0.5, 2.05, 0.0, &scan(vec![f32::INFINITY, 1.95, f32::INFINITY]));
        assert_eq!(added.len(), 5, "the cell and its four neighbours within 0.1 m: {added:?}");
        assert_eq!(f.grid().get(26, 20), Cell::Occupied);
        assert_eq!(f.grid().get(26, 21), Cell::Free, "the diagonal is 0.14 m away");
    }
}
