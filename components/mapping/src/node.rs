//! The mapping node's decisions, as an event handler without I/O: the process hands it each
//! state (`on_state`) and scan (`on_scan`) and asks it once per cycle whether a map update is due
//! (`on_tick`). What it owns: each scan goes into the live map at the state stamped nearest to it
//! (within 20 ms, else not at all, said), the robot's footprint at that state is seen free (the
//! robot stands there), and at most once per update period the rectangle of cells that changed
//! goes out on `map_update`; the whole live map goes out instead every `keyframe_period` once it
//! differs from the loaded map, so that a node that joins late, or lost an update, catches up.

use std::collections::VecDeque;

use merlin_interfaces::{ClearRequest, Level, MappingStatus, Report, Scan, ScanHeader, VehicleState};
use merlin_world::{Footprint, OccupancyGrid};

use crate::{LiveMap, Region};

/// States kept to match scans against (1 s of a 100 Hz bridge).
const HISTORY: usize = 100;
/// A scan is used only at a state stamped within this of it [ns].
const MAX_SKEW_NS: u64 = 20_000_000;

/// What the process must do.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Report a status.
    Status(Report<MappingStatus>),
    /// Publish this rectangle of the live grid on `map_update` (the whole grid at times).
    Publish(Region),
}

/// When updates go out [s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdatePolicy {
    /// Shortest time between two updates.
    pub period: f64,
    /// The whole live map at least this often once it differs from the loaded one (0: never).
    pub keyframe_period: f64,
}

impl Default for UpdatePolicy {
    fn default() -> Self {
        Self { period: 0.25, keyframe_period: 2.0 }
    }
}

/// The mapping node's state.
pub struct MappingNode {
    map: LiveMap,
    history: VecDeque<VehicleState>,
    policy: UpdatePolicy,
    /// Changed cells not yet published.
    pending: Option<Region>,
    /// Something changed since the start: keyframes are due.
    differs: bool,
    changed_total: usize,
    cleared_total: usize,
    forgotten_total: usize,
    last_update_s: Option<f64>,
    /// The last whole-map update (the first update counts as one).
    last_keyframe_s: Option<f64>,
    /// The robot's real footprint, seen free at every scan's state.
    footprint: Option<Footprint>,
}

impl MappingNode {
    /// A node keeping `map` live, publishing by `policy`.
    pub fn new(map: LiveMap, policy: UpdatePolicy) -> Self {
        Self {
            map,
            history: VecDeque::with_capacity(HISTORY),
            policy,
            pending: None,
            differs: false,
            changed_total: 0,
            cleared_total: 0,
            forgotten_total: 0,
            last_update_s: None,
            last_keyframe_s: None,
            footprint: None,
        }
    }

    /// The same node seeing the robot's real `footprint` free at every scan.
    pub fn clearing(mut self, footprint: Footprint) -> Self {
        self.footprint = Some(footprint);
        self
    }

    /// The live grid.
    pub fn grid(&self) -> &OccupancyGrid {
        self.map.grid()
    }

    /// A state (validated by the process).
    pub fn on_state(&mut self, s: VehicleState) {
        if self.history.len() == HISTORY {
            self.history.pop_front();
        }
        self.history.push_back(s);
    }

    /// A scan (validated by the process): inserted at the state stamped nearest to it.
    pub fn on_scan(&mut self, scan: &Scan) -> Vec<Action> {
        self.on_scan_view(&scan.info, &scan.ranges)
    }

    /// [`MappingNode::on_scan`] on a scan read in place (header and ranges in shared memory).
    pub fn on_scan_view(&mut self, info: &ScanHeader, ranges: &[f32]) -> Vec<Action> {
        let stamp = info.header.stamp_ns;
        let Some(p) = self.history.iter().min_by_key(|s| s.header.stamp_ns.abs_diff(stamp)).copied() else {
            return vec![Action::Status(Report::new(Level::Warn, MappingStatus::NoOdometry, "scans arrive but no pose yet: not used"))];
        };
        if p.header.stamp_ns.abs_diff(stamp) > MAX_SKEW_NS {
            return vec![Action::Status(Report::new(Level::Warn, MappingStatus::NoOdometry, "no pose within 20 ms of a scan: not used"))];
        }
        let (x, y, theta) = (p.pose.x, p.pose.y, p.pose.theta);
        let done = self.map.insert(x, y, theta, info, ranges);
        (self.changed_total, self.forgotten_total) = (self.changed_total + done.changed, self.forgotten_total + done.forgotten);
        let cleared = self.footprint.map_or(0, |fp| self.map.clear_footprint(&fp, x, y, theta));
        self.take_changes();
        if cleared == 0 {
            return Vec::new();
        }
        self.cleared_total += cleared;
        let reason = format!("{cleared} occupied cells under the robot's footprint at ({x:.2}, {y:.2}) cleared");
        vec![Action::Status(Report::always(Level::Warn, MappingStatus::FootprintCleared, reason))]
    }

    /// A request (validated by the process) to forget what was seen around a point: an update
    /// of that circle goes out at the next tick, even when nothing was seen there (the asker
    /// waits for a map newer than its request).
    pub fn on_clear(&mut self, c: &ClearRequest) -> Vec<Action> {
        let n = self.map.forget_within(c.x, c.y, c.radius);
        let g = self.map.grid();
        if let (Some((c0, r0)), Some((c1, r1))) =
            (g.clamped_cell_of(c.x - c.radius, c.y - c.radius), g.clamped_cell_of(c.x + c.radius, c.y + c.radius))
        {
            self.join(Region { col: c0, row: r0, width: c1 - c0 + 1, height: r1 - r0 + 1 });
        }
        self.take_changes();
        let reason =
            format!("asked to forget what was seen within {:.1} m of ({:.2}, {:.2}): {n} occupied cells forgotten", c.radius, c.x, c.y);
        vec![Action::Status(Report::always(Level::Warn, MappingStatus::FindingsCleared, reason))]
    }

    /// Once per cycle, `now_s` seconds on the process's monotonic clock: the update, when one is due.
    pub fn on_tick(&mut self, now_s: f64) -> Vec<Action> {
        let due = self.last_update_s.is_none_or(|t| now_s - t >= self.policy.period);
        let keyframe = self.differs
            && self.policy.keyframe_period > 0.0
            && self.last_keyframe_s.is_some_and(|t| now_s - t >= self.policy.keyframe_period);
        if !due || (self.pending.is_none() && !keyframe) {
            return Vec::new();
        }
        let g = self.map.grid();
        let whole = Region { col: 0, row: 0, width: g.width, height: g.height };
        let region = match self.pending.take() {
            Some(r) if !keyframe && 2 * r.area() < whole.area() => r,
            _ => whole,
        };
        if region == whole || self.last_keyframe_s.is_none() {
            self.last_keyframe_s = Some(now_s);
        }
        self.last_update_s = Some(now_s);
        let what = if region == whole { "the whole map".to_string() } else { format!("{} x {} cells", region.width, region.height) };
        let reason = format!(
            "map updated ({what}): {} cells changed by the range sensor, {} cleared under the robot, {} forgotten out of view so far",
            self.changed_total, self.cleared_total, self.forgotten_total
        );
        vec![Action::Publish(region), Action::Status(Report::always(Level::Ok, MappingStatus::MapUpdated, reason))]
    }
}

impl MappingNode {
    fn take_changes(&mut self) {
        if let Some(r) = self.map.take_changes() {
            self.differs = true;
            self.join(r);
        }
    }

    fn join(&mut self, r: Region) {
        self.pending = Some(match self.pending {
            Some(p) => p.union(r),
            None => r,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::LiveMapConfig;
    use merlin_interfaces::{Frame, Header, Pose2, ScanHeader};
    use merlin_world::Cell;

    const MS: u64 = 1_000_000;

    /// 10 x 10 m at 0.1 m, free; whole-map keyframes every 2 s.
    fn node() -> MappingNode {
        let grid = OccupancyGrid::new(100, 100, 0.1, [0.0, 0.0], vec![Cell::Free; 100 * 100]).unwrap();
        MappingNode::new(LiveMap::new(grid, LiveMapConfig::default()), UpdatePolicy::default())
    }

    fn at(stamp_ns: u64) -> VehicleState {
        VehicleState {
            header: Header { stamp_ns, seq: 0, frame: Frame::Map },
            pose: Pose2 { x: 2.0, y: 5.05, theta: 0.0 },
            v: 0.0,
            phi: 0.0,
        }
    }

    /// One beam straight ahead hitting something `range` metres away.
    fn scan(stamp_ns: u64, range: f32) -> Scan {
        let info = ScanHeader {
            header: Header { stamp_ns, seq: 0, frame: Frame::BaseLink },
            angle_min: 0.0,
            angle_increment: 0.1,
            range_min: 0.1,
            range_max: 8.0,
        };
        Scan { info, ranges: vec![range] }
    }

    fn codes(a: &[Action]) -> Vec<MappingStatus> {
        a.iter().filter_map(|a| if let Action::Status(r) = a { Some(r.code) } else { None }).collect()
    }

    fn cell(n: &MappingNode, x: f64, y: f64) -> Cell {
        n.grid().cell_of(x, y).map(|(c, r)| n.grid().get(c, r)).unwrap()
    }

    #[test]
    fn a_scan_is_used_only_at_a_state_close_in_time() {
        let mut n = node();
        assert_eq!(codes(&n.on_scan(&scan(100 * MS, 2.0))), [MappingStatus::NoOdometry], "no pose yet");
        n.on_state(at(100 * MS));
        assert_eq!(codes(&n.on_scan(&scan(130 * MS, 2.0))), [MappingStatus::NoOdometry], "30 ms apart");
        assert!(n.on_tick(1.0).is_empty(), "nothing seen, nothing to publish");
        for _ in 0..3 {
            assert!(n.on_scan(&scan(110 * MS, 2.0)).is_empty());
        }
        assert_eq!(cell(&n, 4.05, 5.05), Cell::Occupied, "the hit 2 m ahead, seen three times");
    }

    #[test]
    fn the_changed_rectangle_goes_out_at_most_once_per_period_and_the_whole_map_at_times() {
        let mut n = node();
        n.on_state(at(100 * MS));
        for _ in 0..3 {
            n.on_scan(&scan(100 * MS, 2.0));
        }
        let a = n.on_tick(10.0);
        assert_eq!(a[0], Action::Publish(Region { col: 40, row: 50, width: 1, height: 1 }), "the one new cell: {a:?}");
        assert_eq!(codes(&a), [MappingStatus::MapUpdated]);
        // the obstacle moved 1 m further: the old cell clears, the new one appears
        for _ in 0..4 {
            n.on_scan(&scan(100 * MS, 3.0));
        }
        assert!(n.on_tick(10.1).is_empty(), "within the update period");
        let a = n.on_tick(10.3);
        assert_eq!(a[0], Action::Publish(Region { col: 40, row: 50, width: 11, height: 1 }), "both cells: {a:?}");
        assert_eq!((cell(&n, 4.05, 5.05), cell(&n, 5.05, 5.05)), (Cell::Free, Cell::Occupied));
        assert!(n.on_tick(11.5).is_empty());
        let whole = Region { col: 0, row: 0, width: 100, height: 100 };
        assert_eq!(n.on_tick(12.0)[0], Action::Publish(whole), "the keyframe, 2 s after the first update");
        assert!(n.on_tick(13.0).is_empty());
        assert_eq!(n.on_tick(14.0)[0], Action::Publish(whole), "and every 2 s from then on");
    }

    #[test]
    fn what_was_seen_under_the_robot_is_cleared_and_published() {
        let mut n = node().clearing(Footprint::Rectangle { length: 0.45, width: 0.3, rear_overhang: 0.075 });
        n.on_state(at(100 * MS));
        for _ in 0..3 {
            assert!(n.on_scan(&scan(100 * MS, 2.0)).is_empty(), "seen 2 m ahead, nothing under the robot");
        }
        n.on_tick(10.0);
        // the robot stands on it (its front 0.375 m ahead of the axle), seeing nothing ahead
        let mut there = at(200 * MS);
        there.pose.x = 3.8;
        n.on_state(there);
        let a = n.on_scan(&scan(200 * MS, f32::NAN));
        assert_eq!(codes(&a), [MappingStatus::FootprintCleared], "{a:?}");
        assert_eq!(cell(&n, 4.05, 5.05), Cell::Free);
        assert!(matches!(n.on_tick(11.0)[0], Action::Publish(_)), "the clearing goes out");
        // a request to forget: an update of the circle goes out even when nothing was there
        let a = n.on_clear(&ClearRequest { x: 8.0, y: 8.0, radius: 1.0, ..Default::default() });
        assert_eq!(codes(&a), [MappingStatus::FindingsCleared]);
        assert_eq!(n.on_tick(11.3)[0], Action::Publish(Region { col: 70, row: 70, width: 21, height: 21 }));
    }
}
