//! The live occupancy grid: the loaded map as a prior layer beside an observation layer of
//! log-odds, as occupancy-grid mapping does it (Thrun, Burgard, Fox, *Probabilistic Robotics*
//! ch. 9; OctoMap's clamping). Each beam is ray-cast through the grid: the cells it passes
//! are seen free, the cell it ends in is seen occupied; a beam with no return (at or beyond the
//! maximum range) clears up to the maximum range and marks nothing. Each cell is updated at most
//! once per scan, a hit taking precedence over a miss, so the many beams that pass near the robot
//! do not outvote the few that end on a thin obstacle. The log-odds are clamped so that a cell
//! changes its mind in a few scans: a moving obstacle's cells clear soon after it has gone.
//!
//! What is published combines the layers: an obstacle of the loaded map stays (unless
//! `prior_fixed` is off: then scans may clear it, a door found open), a cell seen occupied is
//! occupied, a cell seen free is free, and a cell not seen either way is what the map says
//! (free, occupied, or unknown for a map that starts empty). Hits close to an obstacle of the
//! map are that obstacle seen again from a pose a few centimetres off, and mark nothing.
//!
//! Something that moved in is forgotten once out of view: a cell the map says free that the beams
//! had seen through before it was hit, and that no scan has hit for `forget_after` seconds (by the
//! scans' stamps), is what the map says again. Seen through means a beam passed the cell and
//! ended at least `seen_through` further on: a beam ending a few centimetres beyond is the
//! surface's own range noise and pose error (at 2.5 cm cells, nearly every cell of a crate's face
//! is passed by some beam before another ends in it). Cells in view are cleared by the beams through
//! them; this is for those out of view, what a person walking past left where the robot no longer
//! looks (as the decay of Nav2's spatio-temporal voxel layer, but only for what moved). An
//! obstacle that was there when first seen (a crate the map lacks: beams end on it, none passed
//! through it) is kept however long it is out of view, and so is everything found where the map
//! says unknown (a world being discovered).
//!
//! The cells whose published value changed are gathered as one rectangle, so that an update
//! carries that rectangle, not the whole grid ([`LiveMap::take_changes`]).

use merlin_interfaces::ScanHeader;
use merlin_world::{Cell, Footprint, OccupancyGrid};

/// Settings of the live map (log-odds: ln(p / (1 - p))).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveMapConfig {
    /// Added to a cell a beam ends in (0.85: p = 0.7).
    pub hit: f32,
    /// Added to a cell a beam passes (-0.4: p = 0.4).
    pub miss: f32,
    /// Upper clamp (3.5: p = 0.97): an obstacle that has gone clears after 4 scans through it.
    pub max: f32,
    /// Lower clamp (-1.2: p = 0.23): a free cell an obstacle moves into is occupied after 4 scans.
    pub min: f32,
    /// A cell is seen occupied from this value up (2.0: 3 hits on a cell never seen).
    pub occupied_at: f32,
    /// A cell is seen free from this value down (-0.8: 2 misses).
    pub free_at: f32,
    /// Hits within this distance [m] of an obstacle of the map (or its edge) mark nothing.
    pub known_guard: f64,
    /// The map's obstacles stay whatever the scans see (off: scans clear them too).
    pub prior_fixed: bool,
    /// An obstacle that moved into a cell the map says free, seen through before, and not hit
    /// again for this long [s] is forgotten (infinite: never).
    pub forget_after: f64,
    /// A beam passing a cell saw through it when it ended at least this much further on [m]
    /// (or returned nothing): then what is hit there later moved in.
    pub seen_through: f64,
}

impl Default for LiveMapConfig {
    fn default() -> Self {
        Self {
            hit: 0.85,
            miss: -0.4,
            max: 3.5,
            min: -1.2,
            occupied_at: 2.0,
            free_at: -0.8,
            known_guard: 0.15,
            prior_fixed: true,
            forget_after: 5.0,
            seen_through: 0.2,
        }
    }
}

impl LiveMapConfig {
    /// Checks that the numbers make a map that can change its mind.
    pub fn validate(&self) -> Result<(), String> {
        let all = [("hit", self.hit), ("miss", self.miss), ("max", self.max), ("min", self.min)];
        if let Some((name, v)) = all.iter().find(|(_, v)| !v.is_finite()) {
            return Err(format!("mapping.{name}: must be finite, got {v}"));
        }
        if !(self.hit > 0.0 && self.miss < 0.0) {
            return Err(format!("mapping.hit must be > 0 and mapping.miss < 0, got {} and {}", self.hit, self.miss));
        }
        if !(self.min < self.free_at && self.free_at < 0.0 && 0.0 < self.occupied_at && self.occupied_at <= self.max) {
            return Err(format!(
                "mapping: need min < free_at < 0 < occupied_at <= max, got {} < {} < 0 < {} <= {}",
                self.min, self.free_at, self.occupied_at, self.max
            ));
        }
        if !(self.known_guard.is_finite() && self.known_guard >= 0.0) {
            return Err(format!("mapping.known_guard: must be a finite number >= 0 [m], got {}", self.known_guard));
        }
        if self.forget_after.is_nan() || self.forget_after <= 0.0 {
            return Err(format!("mapping.forget_after: must be > 0 [s] (infinite: never), got {}", self.forget_after));
        }
        if !(self.seen_through.is_finite() && self.seen_through >= 0.0) {
            return Err(format!("mapping.seen_through: must be a finite number >= 0 [m], got {}", self.seen_through));
        }
        Ok(())
    }
}

/// A rectangle of cells: columns `col..col + width`, rows `row..row + height`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Region {
    /// First column.
    pub col: usize,
    /// First row.
    pub row: usize,
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
}

impl Region {
    /// The smallest rectangle holding this one and cell (`col`, `row`).
    fn with(self, col: usize, row: usize) -> Region {
        let (c0, r0) = (self.col.min(col), self.row.min(row));
        let (c1, r1) = ((self.col + self.width).max(col + 1), (self.row + self.height).max(row + 1));
        Region { col: c0, row: r0, width: c1 - c0, height: r1 - r0 }
    }

    /// The smallest rectangle holding both.
    pub fn union(self, o: Region) -> Region {
        self.with(o.col, o.row).with(o.col + o.width - 1, o.row + o.height - 1)
    }

    /// Cells in it.
    pub fn area(&self) -> usize {
        self.width * self.height
    }
}

/// What one scan did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Inserted {
    /// Cells whose published value the beams changed (those forgotten are counted in
    /// `forgotten` only).
    pub changed: usize,
    /// Beams that ended on something (within range).
    pub hits: usize,
    /// Obstacles not seen again for `forget_after`, forgotten.
    pub forgotten: usize,
}

/// The prior, the log-odds, and the published grid.
#[derive(Debug, Clone)]
pub struct LiveMap {
    prior: OccupancyGrid,
    /// The observation layer; 0 = never seen (or forgotten).
    odds: Vec<f32>,
    /// Within `known_guard` of the map's obstacles or edge: hits mark nothing.
    near_prior: Vec<bool>,
    /// The scan that last updated each cell (at most once per scan).
    seen_in: Vec<u32>,
    scan_no: u32,
    /// Each cell a beam has seen through (passed, and ended `seen_through` beyond it).
    through: Vec<bool>,
    /// The stamp of the last hit on each cell that something moved into (the map says free, the
    /// beams had seen it through and free last) [ns], and those cells while their log-odds are
    /// above 0 (what may be forgotten).
    hit_at: Vec<u64>,
    transient: Vec<usize>,
    /// The newest scan's stamp when the transient cells were last looked at [ns].
    swept_at: u64,
    /// The combined layers, as published.
    out: OccupancyGrid,
    changed: Option<Region>,
    cfg: LiveMapConfig,
}

impl LiveMap {
    /// Starts from the loaded map `prior` (all unknown for a world to be discovered).
    pub fn new(prior: OccupancyGrid, cfg: LiveMapConfig) -> Self {
        let (w, h) = (prior.width, prior.height);
        let reach = (cfg.known_guard / prior.resolution).ceil() as isize;
        let border = reach.max(1) as usize;
        let mut near_prior = vec![false; w * h];
        for r in 0..h {
            for c in 0..w {
                // the map's edge is an obstacle too (the planner never leaves the map)
                if r < border || c < border || r + border >= h || c + border >= w {
                    near_prior[r * w + c] = true;
                }
                if prior.cells[r * w + c] != Cell::Occupied {
                    continue;
                }
                for dr in -reach..=reach {
                    for dc in -reach..=reach {
                        let (rr, cc) = (r as isize + dr, c as isize + dc);
                        if rr >= 0 && cc >= 0 && (rr as usize) < h && (cc as usize) < w {
                            near_prior[rr as usize * w + cc as usize] = true;
                        }
                    }
                }
            }
        }
        Self {
            odds: vec![0.0; w * h],
            near_prior,
            seen_in: vec![0; w * h],
            scan_no: 0,
            through: vec![false; w * h],
            hit_at: vec![0; w * h],
            transient: Vec::new(),
            swept_at: 0,
            out: prior.clone(),
            prior,
            changed: None,
            cfg,
        }
    }

    /// The published grid: the map with what the scans saw.
    pub fn grid(&self) -> &OccupancyGrid {
        &self.out
    }

    /// The loaded map.
    pub fn prior(&self) -> &OccupancyGrid {
        &self.prior
    }

    /// The rectangle of cells whose published value changed since the last call, if any.
    pub fn take_changes(&mut self) -> Option<Region> {
        self.changed.take()
    }

    /// Inserts a scan taken at the sensor pose (x, y, theta) in the map's frame, its header and
    /// ranges where they lie (a view of the bus's shared memory: nothing copied). NaN and ranges
    /// below the minimum are no reading; infinite ones and those at the maximum are no return.
    pub fn insert(&mut self, x: f64, y: f64, theta: f64, info: &ScanHeader, ranges: &[f32]) -> Inserted {
        self.scan_no = self.scan_no.wrapping_add(1).max(1);
        let res = self.out.resolution;
        let mut done = Inserted::default();
        // hits first: a cell a beam ends in is not also passed by its neighbours' beams
        let mut ends = Vec::with_capacity(ranges.len());
        for (i, &r) in ranges.iter().enumerate() {
            if r.is_nan() || r < info.range_min {
                continue;
            }
            let a = theta + (info.angle_min + info.angle_increment * i as f32) as f64;
            let returned = r.is_finite() && r < info.range_max;
            // a hit lies on the obstacle's surface: half a cell further lands inside it
            let d = if returned { r as f64 + res * 0.5 } else { info.range_max as f64 };
            let end = (x + d * a.cos(), y + d * a.sin());
            if returned && let Some((c, row)) = self.out.cell_of(end.0, end.1) {
                done.hits += 1;
                let k = row * self.out.width + c;
                if self.seen_in[k] != self.scan_no {
                    self.seen_in[k] = self.scan_no;
                    if !self.near_prior[k] {
                        let seen_free = self.odds[k] < 0.0 && self.through[k];
                        self.add(c, row, self.cfg.hit, &mut done);
                        self.hit(k, seen_free, info.header.stamp_ns);
                    }
                }
            }
            ends.push((end, returned));
        }
        for (end, returned) in ends {
            self.trace((x, y), end, returned, &mut done);
        }
        done.forgotten = self.forget_unseen(info.header.stamp_ns);
        done
    }

    /// Sets every cell `footprint` at (x, y, theta) touches to seen free: the robot stands there,
    /// so nothing seen there is real (a hit at a noisy pose, the robot's own wheel). The map's
    /// fixed obstacles stay for the planner to refuse with that reason. Returns the cells that
    /// were occupied.
    pub fn clear_footprint(&mut self, footprint: &Footprint, x: f64, y: f64, theta: f64) -> usize {
        let res = self.out.resolution;
        // a cell's square touches the footprint when its centre lies within the footprint grown
        // by half the square's diagonal
        let grown = footprint.grown(res * std::f64::consts::FRAC_1_SQRT_2);
        let [x0, y0, x1, y1] = grown.world_aabb(x, y, theta);
        let (Some((c0, r0)), Some((c1, r1))) = (self.out.clamped_cell_of(x0, y0), self.out.clamped_cell_of(x1, y1)) else {
            return 0;
        };
        let mut cleared = 0;
        for r in r0..=r1 {
            for c in c0..=c1 {
                let [qx, qy] = self.out.cell_center(c, r);
                if grown.contains(x, y, theta, qx, qy) {
                    cleared += usize::from(self.set(c, r, self.cfg.min));
                }
            }
        }
        cleared
    }

    /// Forgets what the scans saw in every cell whose centre lies within `radius` of (x, y): those
    /// cells are what the map says again. Returns the cells that were occupied and no longer are.
    pub fn forget_within(&mut self, x: f64, y: f64, radius: f64) -> usize {
        let (Some((c0, r0)), Some((c1, r1))) =
            (self.out.clamped_cell_of(x - radius, y - radius), self.out.clamped_cell_of(x + radius, y + radius))
        else {
            return 0;
        };
        let mut forgotten = 0;
        for r in r0..=r1 {
            for c in c0..=c1 {
                let [qx, qy] = self.out.cell_center(c, r);
                if (qx - x).hypot(qy - y) <= radius {
                    forgotten += usize::from(self.set(c, r, 0.0));
                }
            }
        }
        forgotten
    }
}

impl LiveMap {
    /// A hit on cell `k` at `stamp_ns`, seen through and free last before it (`seen_free`):
    /// something that moved into a cell the map says free may be forgotten later.
    fn hit(&mut self, k: usize, seen_free: bool, stamp_ns: u64) {
        let moved_in = self.hit_at[k] != 0 || seen_free;
        if self.prior.cells[k] != Cell::Free || !self.cfg.forget_after.is_finite() || !moved_in {
            return;
        }
        if self.hit_at[k] == 0 {
            self.transient.push(k);
        }
        self.hit_at[k] = stamp_ns.max(1);
    }

    /// Forgets, at most every 0.1 s of scan time, the transient cells not hit for
    /// `forget_after` by `now_ns`; drops those whose log-odds fell to 0 or below (seen free since,
    /// or forgotten). Returns the occupied cells forgotten.
    fn forget_unseen(&mut self, now_ns: u64) -> usize {
        // (stamps that went back, a replay looped: swept at once)
        if self.transient.is_empty() || (now_ns >= self.swept_at && now_ns - self.swept_at < 100_000_000) {
            return 0;
        }
        self.swept_at = now_ns;
        let after_ns = (self.cfg.forget_after * 1e9) as u64;
        let w = self.out.width;
        let mut forgotten = 0;
        let mut kept = Vec::with_capacity(self.transient.len());
        for k in std::mem::take(&mut self.transient) {
            if self.odds[k] > 0.0 && now_ns.saturating_sub(self.hit_at[k]) > after_ns {
                // just below 0: what the map says (above free_at), and still seen free last, so
                // what stands there when the robot looks again counts as moved in
                forgotten += usize::from(self.set(k % w, k / w, -1e-3));
            }
            if self.odds[k] > 0.0 {
                kept.push(k);
            } else {
                self.hit_at[k] = 0;
            }
        }
        self.transient = kept;
        forgotten
    }

    /// Sets a cell's log-odds to `l` and refreshes its published value: whether it was occupied
    /// and no longer is.
    fn set(&mut self, c: usize, r: usize, l: f32) -> bool {
        let k = r * self.out.width + c;
        let was = self.out.cells[k];
        self.odds[k] = l;
        self.refresh(c, r, &mut Inserted::default());
        was == Cell::Occupied && self.out.cells[k] != Cell::Occupied
    }

    /// Adds `delta` to a cell's log-odds (clamped) and refreshes its published value.
    fn add(&mut self, c: usize, r: usize, delta: f32, done: &mut Inserted) {
        let k = r * self.out.width + c;
        self.odds[k] = (self.odds[k] + delta).clamp(self.cfg.min, self.cfg.max);
        self.refresh(c, r, done);
    }

    /// The published value of a cell from its two layers; a change joins the changed rectangle.
    fn refresh(&mut self, c: usize, r: usize, done: &mut Inserted) {
        let k = r * self.out.width + c;
        let (prior, l) = (self.prior.cells[k], self.odds[k]);
        let v = if (prior == Cell::Occupied && self.cfg.prior_fixed) || l >= self.cfg.occupied_at {
            Cell::Occupied
        } else if l <= self.cfg.free_at {
            Cell::Free
        } else {
            prior
        };
        if v != self.out.cells[k] {
            self.out.cells[k] = v;
            done.changed += 1;
            self.changed = Some(match self.changed {
                Some(g) => g.with(c, r),
                None => Region { col: c, row: r, width: 1, height: 1 },
            });
        }
    }

    /// Walks the cells from `from` towards `to` (Amanatides and Woo), each seen free once per
    /// scan; the cell `to` lies in is left out when the beam ended there (`returned`).
    fn trace(&mut self, from: (f64, f64), to: (f64, f64), returned: bool, done: &mut Inserted) {
        let (res, [ox, oy]) = (self.out.resolution, self.out.origin);
        let (w, h) = (self.out.width as i64, self.out.height as i64);
        let (gx0, gy0) = ((from.0 - ox) / res, (from.1 - oy) / res);
        let (gx1, gy1) = ((to.0 - ox) / res, (to.1 - oy) / res);
        let (mut c, mut r) = (gx0.floor() as i64, gy0.floor() as i64);
        let (ce, re) = (gx1.floor() as i64, gy1.floor() as i64);
        let (dx, dy) = (gx1 - gx0, gy1 - gy0);
        let (sc, sr) = (if dx > 0.0 { 1 } else { -1 }, if dy > 0.0 { 1 } else { -1 });
        let step = |d: f64| if d != 0.0 { (1.0 / d).abs() } else { f64::INFINITY };
        let (tdx, tdy) = (step(dx), step(dy));
        let first = |g: f64, cell: i64, d: f64| {
            if d > 0.0 {
                ((cell + 1) as f64 - g) / d
            } else if d < 0.0 {
                (g - cell as f64) / -d
            } else {
                f64::INFINITY
            }
        };
        let (mut tx, mut ty) = (first(gx0, c, dx), first(gy0, r, dy));
        // the cells left before this fraction of the beam ended `seen_through` before its end
        let length = (to.0 - from.0).hypot(to.1 - from.1);
        let through_until = if returned && length > 0.0 { 1.0 - self.cfg.seen_through / length } else { f64::INFINITY };
        let cells = (ce - c).abs() + (re - r).abs();
        for _ in 0..=cells {
            let at_end = c == ce && r == re;
            if at_end && returned {
                break;
            }
            if c < 0 || r < 0 || c >= w || r >= h {
                break;
            }
            let k = (r * w + c) as usize;
            if self.seen_in[k] != self.scan_no {
                self.seen_in[k] = self.scan_no;
                self.add(c as usize, r as usize, self.cfg.miss, done);
            }
            if tx.min(ty) <= through_until {
                self.through[k] = true;
            }
            if at_end {
                break;
            }
            if tx < ty {
                tx += tdx;
                c += sc;
            } else {
                ty += tdy;
                r += sr;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fan of `n` beams over `fov` centred ahead, all at `range`.
    fn fan(n: usize, fov: f32, range: f32) -> (ScanHeader, Vec<f32>) {
        let info = ScanHeader {
            angle_min: -fov / 2.0,
            angle_increment: if n > 1 { fov / (n - 1) as f32 } else { 0.0 },
            range_min: 0.05,
            range_max: 8.0,
            ..Default::default()
        };
        (info, vec![range; n])
    }

    fn empty(prior: Cell) -> OccupancyGrid {
        OccupancyGrid::new(100, 100, 0.05, [0.0, 0.0], vec![prior; 100 * 100]).unwrap()
    }

    fn at(m: &LiveMap, x: f64, y: f64) -> Cell {
        let (c, r) = m.grid().cell_of(x, y).unwrap();
        m.grid().get(c, r)
    }

    #[test]
    fn an_obstacle_seen_three_times_appears_and_clears_when_it_has_gone() {
        let mut m = LiveMap::new(empty(Cell::Free), LiveMapConfig::default());
        // one beam ahead from (1, 2.5), ending on something at 2 m: x = 3.0..3.05
        let (info, hit) = fan(1, 0.0, 2.0);
        for n in 1..=3 {
            m.insert(1.0, 2.52, 0.0, &info, &hit);
            assert_eq!(at(&m, 3.02, 2.52) == Cell::Occupied, n == 3, "after {n} scans");
        }
        assert_eq!(at(&m, 2.5, 2.52), Cell::Free, "the cells before it are free");
        let r = m.take_changes().expect("the new cell changed");
        assert_eq!((r.col, r.row, r.area()), (60, 50, 1), "only that cell changed its published value: {r:?}");
        assert!(m.take_changes().is_none(), "taken");
        // it is gone: the beam now returns nothing and clears through the cell
        let (info, none) = fan(1, 0.0, f32::INFINITY);
        for _ in 0..5 {
            m.insert(1.0, 2.52, 0.0, &info, &none);
        }
        assert_eq!(at(&m, 3.02, 2.52), Cell::Free, "cleared within 5 scans through it");
        assert!(m.take_changes().is_some());
    }

    #[test]
    fn the_maps_obstacles_stay_unless_told_otherwise_and_hits_beside_them_mark_nothing() {
        // a wall along x = 3.0..3.05 in the map
        let mut prior = empty(Cell::Free);
        for r in 0..100 {
            prior.cells[r * 100 + 60] = Cell::Occupied;
        }
        let (info, none) = fan(1, 0.0, f32::INFINITY);
        let mut fixed = LiveMap::new(prior.clone(), LiveMapConfig::default());
        let mut open = LiveMap::new(prior, LiveMapConfig { prior_fixed: false, ..LiveMapConfig::default() });
        for _ in 0..5 {
            fixed.insert(1.0, 2.52, 0.0, &info, &none);
            open.insert(1.0, 2.52, 0.0, &info, &none);
        }
        assert_eq!(at(&fixed, 3.02, 2.52), Cell::Occupied, "a fixed prior stays");
        assert_eq!(at(&open, 3.02, 2.52), Cell::Free, "seen through: a door found open");
        assert_eq!(at(&open, 3.02, 3.5), Cell::Occupied, "the rest of the wall, not seen through, stays");
        // the wall seen again 8 cm short (a pose a little off): nothing marked
        let mut m = LiveMap::new(fixed.prior().clone(), LiveMapConfig::default());
        let (info, short) = fan(1, 0.0, 1.92);
        for _ in 0..5 {
            m.insert(1.0, 2.52, 0.0, &info, &short);
        }
        assert_eq!(at(&m, 2.94, 2.52), Cell::Free, "a hit within the guard of the map's wall");
        assert!(m.take_changes().is_none(), "nothing changed");
    }

    #[test]
    fn a_thin_obstacle_is_not_outvoted_by_the_beams_passing_beside_it() {
        // 360 beams, one of which (straight ahead) ends on a post at 1 m; its neighbours pass
        // within a cell of it at 1 m (1 degree = 1.7 cm)
        let mut m = LiveMap::new(empty(Cell::Free), LiveMapConfig::default());
        let (mut info, mut ranges) = fan(361, std::f32::consts::TAU - 0.0175, f32::INFINITY);
        info.angle_min = -std::f32::consts::PI;
        ranges[180] = 1.0;
        for _ in 0..3 {
            m.insert(2.01, 2.52, 0.0, &info, &ranges);
        }
        assert_eq!(at(&m, 3.03, 2.51), Cell::Occupied, "the post");
        assert_eq!(at(&m, 4.0, 4.0), Cell::Free, "beams without return clear up to their range");
    }

    #[test]
    fn an_unknown_map_is_discovered_and_the_footprint_and_forgetting_clear() {
        let mut m = LiveMap::new(empty(Cell::Unknown), LiveMapConfig::default());
        let (info, hit) = fan(1, 0.0, 1.5);
        m.insert(1.0, 2.52, 0.0, &info, &hit);
        assert_eq!(at(&m, 1.5, 2.52), Cell::Unknown, "one miss is not yet free");
        assert_eq!(at(&m, 3.0, 4.0), Cell::Unknown, "never seen");
        for _ in 0..2 {
            m.insert(1.0, 2.52, 0.0, &info, &hit);
        }
        assert_eq!((at(&m, 1.5, 2.52), at(&m, 2.52, 2.52)), (Cell::Free, Cell::Occupied));
        let robot = Footprint::Rectangle { length: 0.45, width: 0.3, rear_overhang: 0.075 };
        assert_eq!(m.clear_footprint(&robot, 2.2, 2.52, 0.0), 1, "the robot stands on it");
        assert_eq!(at(&m, 2.52, 2.52), Cell::Free);
        for _ in 0..4 {
            m.insert(1.0, 2.52, 0.0, &info, &hit);
        }
        assert_eq!(at(&m, 2.52, 2.52), Cell::Occupied, "seen again, 4 scans after it was seen free");
        assert_eq!(m.forget_within(2.5, 2.5, 0.2), 1);
        assert_eq!((at(&m, 2.52, 2.52), at(&m, 1.5, 2.52)), (Cell::Unknown, Cell::Free), "what the map says again");
    }

    #[test]
    fn what_moved_in_is_forgotten_out_of_view_and_what_was_there_or_was_unknown_is_kept() {
        let (mut ahead, hit) = fan(1, 0.0, 2.0);
        // the same sensor looking the other way (west, into open space): the cell is out of view
        let (mut away, none) = fan(1, 0.0, f32::INFINITY);
        away.angle_min = std::f32::consts::PI;
        let (mut clear, _) = fan(1, 0.0, f32::INFINITY);
        let at_s = |info: &mut ScanHeader, t: f64| info.header.stamp_ns = ((t + 2.0) * 1e9) as u64;
        let mut run = |prior: Cell, cfg: LiveMapConfig, moved_in: bool| {
            let mut m = LiveMap::new(empty(prior), cfg);
            // the beam ahead first passes the cell (free): what is hit there later moved in
            for n in 0..usize::from(moved_in) * 3 {
                at_s(&mut clear, -1.0 + 0.1 * n as f64);
                m.insert(1.0, 2.52, 0.0, &clear, &none);
            }
            // four hits (the last at 0.15 s) outweigh the three misses
            for n in 0..4 {
                at_s(&mut ahead, 0.05 * n as f64);
                m.insert(1.0, 2.52, 0.0, &ahead, &hit);
            }
            assert_eq!(at(&m, 3.02, 2.52), Cell::Occupied, "seen four times");
            let mut states = Vec::new();
            for t in [1.0, 4.0, 5.1, 5.3, 9.0] {
                at_s(&mut away, t);
                let done = m.insert(1.0, 2.52, 0.0, &away, &none);
                states.push((t, at(&m, 3.02, 2.52), done.forgotten));
            }
            states
        };
        // last hit at 0.15 s: forgotten once more than 5 s have passed (at the sweep of 5.3 s)
        let free = run(Cell::Free, LiveMapConfig::default(), true);
        let occupied_until = free.iter().filter(|(_, c, _)| *c == Cell::Occupied).map(|(t, _, _)| *t).fold(0.0, f64::max);
        assert_eq!(occupied_until, 5.1, "kept while seen within 5 s, forgotten after: {free:?}");
        assert_eq!(free.iter().map(|s| s.2).sum::<usize>(), 1, "one cell forgotten, once: {free:?}");
        assert_eq!(free[3].1, Cell::Free, "what the map says again: {free:?}");
        // an obstacle there when first seen stays (a crate the map lacks), a world being
        // discovered keeps what it found, and forgetting can be turned off
        assert!(run(Cell::Free, LiveMapConfig::default(), false).iter().all(|(_, c, _)| *c == Cell::Occupied));
        assert!(run(Cell::Unknown, LiveMapConfig::default(), true).iter().all(|(_, c, _)| *c == Cell::Occupied));
        let never = LiveMapConfig { forget_after: f64::INFINITY, ..LiveMapConfig::default() };
        assert!(run(Cell::Free, never, true).iter().all(|(_, c, n)| *c == Cell::Occupied && *n == 0));
        assert!(LiveMapConfig { forget_after: 0.0, ..LiveMapConfig::default() }.validate().unwrap_err().contains("forget_after"));
        // still standing there when the robot looks again: moved in still, and forgotten again
        let mut m = LiveMap::new(empty(Cell::Free), LiveMapConfig::default());
        let see = |m: &mut LiveMap, info: &mut ScanHeader, ranges: &[f32], from: f64, n: usize| {
            for i in 0..n {
                at_s(info, from + 0.05 * i as f64);
                m.insert(1.0, 2.52, 0.0, info, ranges);
            }
            at(m, 3.02, 2.52)
        };
        see(&mut m, &mut clear, &none, -1.0, 3);
        assert_eq!(see(&mut m, &mut ahead, &hit, 0.0, 4), Cell::Occupied);
        assert_eq!(see(&mut m, &mut away, &none, 5.3, 1), Cell::Free, "forgotten");
        assert_eq!(see(&mut m, &mut ahead, &hit, 6.0, 4), Cell::Occupied, "seen again");
        assert_eq!(see(&mut m, &mut away, &none, 11.3, 1), Cell::Free, "forgotten again");
        // a face passed only by beams that ended just beyond it (its range noise) was there: kept
        let mut m = LiveMap::new(empty(Cell::Free), LiveMapConfig::default());
        let (mut grazing, beyond) = fan(1, 0.0, 2.06);
        see(&mut m, &mut grazing, &beyond, -1.0, 3);
        assert_eq!(see(&mut m, &mut ahead, &hit, 0.0, 4), Cell::Occupied);
        assert_eq!(see(&mut m, &mut away, &none, 5.3, 1), Cell::Occupied, "not seen through: kept");
        let short = LiveMapConfig { seen_through: 0.02, ..LiveMapConfig::default() };
        let mut m = LiveMap::new(empty(Cell::Free), short);
        see(&mut m, &mut grazing, &beyond, -1.0, 3);
        see(&mut m, &mut ahead, &hit, 0.0, 4);
        assert_eq!(see(&mut m, &mut away, &none, 5.3, 1), Cell::Free, "seen through at 0.02 m: forgotten");
        assert!(LiveMapConfig { seen_through: -1.0, ..LiveMapConfig::default() }.validate().unwrap_err().contains("seen_through"));
    }

    #[test]
    fn beams_are_traced_through_every_cell_they_pass() {
        // a diagonal beam from (0.51, 0.52) at 45 degrees, no return at 8 m: it leaves the
        // 5 x 5 m grid; each cell it passes is seen free once
        let mut m = LiveMap::new(empty(Cell::Unknown), LiveMapConfig { free_at: -0.3, ..LiveMapConfig::default() });
        let (mut info, none) = fan(1, 0.0, f32::INFINITY);
        info.angle_min = std::f32::consts::FRAC_PI_4;
        m.insert(0.51, 0.52, 0.0, &info, &none);
        let free = m.grid().counts().0;
        assert!((175..=185).contains(&free), "about 2 x 90 cells crossed on a diagonal of 90 cells: {free}");
        for d in [0.2, 1.0, 3.0, 4.3] {
            let s = std::f64::consts::FRAC_1_SQRT_2 * d;
            assert_eq!(at(&m, 0.51 + s, 0.52 + s), Cell::Free, "{d} m along the beam");
        }
    }
}
