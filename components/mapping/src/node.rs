//! The mapping node's decisions, as an event handler without I/O: the process hands it each
//! state (`on_state`) and scan (`on_scan`) and asks it once per cycle whether a map update is due
//! (`on_tick`). What it owns: each scan is fused at the state stamped nearest to it (within
//! 20 ms, else not at all, said once), the found obstacles under the robot's footprint at that
//! state are cleared (the robot stands there), and the grid goes out on `map_update` at most once
//! per update period, only when a scan added or cleared cells.

use std::collections::VecDeque;

use merlin_interfaces::{ClearRequest, Level, MappingStatus, Report, Scan, ScanHeader, VehicleState};
use merlin_world::{Footprint, OccupancyGrid};

use crate::ScanFuser;

/// States kept to match scans against (1 s of a 100 Hz bridge).
const HISTORY: usize = 100;
/// A scan is fused only at a state stamped within this of it [ns].
const MAX_SKEW_NS: u64 = 20_000_000;

/// What the process must do.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Report a status.
    Status(Report<MappingStatus>),
    /// Publish the fused grid on `map_update`.
    PublishUpdate,
}

/// The mapping node's state.
pub struct MappingNode {
    fuser: ScanFuser,
    history: VecDeque<VehicleState>,
    /// Shortest time between two updates [s].
    update_period: f64,
    dirty: bool,
    added_total: usize,
    cleared_total: usize,
    last_update_s: Option<f64>,
    /// The robot's real footprint, cleared at every fused scan's state.
    footprint: Option<Footprint>,
}

impl MappingNode {
    /// A node fusing into `fuser`'s grid, updating at most every `update_period` seconds.
    pub fn new(fuser: ScanFuser, update_period: f64) -> Self {
        Self {
            fuser,
            history: VecDeque::with_capacity(HISTORY),
            update_period,
            dirty: false,
            added_total: 0,
            cleared_total: 0,
            last_update_s: None,
            footprint: None,
        }
    }

    /// The same node clearing what it found under the robot's real `footprint`.
    pub fn clearing(mut self, footprint: Footprint) -> Self {
        self.footprint = Some(footprint);
        self
    }

    /// The fused grid.
    pub fn grid(&self) -> &OccupancyGrid {
        self.fuser.grid()
    }

    /// A state (validated by the process).
    pub fn on_state(&mut self, s: VehicleState) {
        if self.history.len() == HISTORY {
            self.history.pop_front();
        }
        self.history.push_back(s);
    }

    /// A scan (validated by the process): fused at the state stamped nearest to it.
    pub fn on_scan(&mut self, scan: &Scan) -> Vec<Action> {
        self.on_scan_view(&scan.info, &scan.ranges)
    }

    /// [`MappingNode::on_scan`] on a scan read in place (header and ranges in shared memory).
    pub fn on_scan_view(&mut self, info: &ScanHeader, ranges: &[f32]) -> Vec<Action> {
        let stamp = info.header.stamp_ns;
        let Some(p) = self.history.iter().min_by_key(|s| s.header.stamp_ns.abs_diff(stamp)).copied() else {
            return vec![Action::Status(Report::new(
                Level::Warn,
                MappingStatus::NoOdometry,
                "scans arrive but no odometry yet: not fused",
            ))];
        };
        if p.header.stamp_ns.abs_diff(stamp) > MAX_SKEW_NS {
            return vec![Action::Status(Report::new(
                Level::Warn,
                MappingStatus::NoOdometry,
                "no odometry within 20 ms of a scan: not fused",
            ))];
        }
        let added = self.fuser.fuse_ranges(p.pose.x, p.pose.y, p.pose.theta, info, ranges);
        if !added.is_empty() {
            self.added_total += added.len();
            self.dirty = true;
        }
        let Some(fp) = self.footprint else { return Vec::new() };
        let cleared = self.fuser.clear_footprint(&fp, p.pose.x, p.pose.y, p.pose.theta);
        if cleared.is_empty() {
            return Vec::new();
        }
        self.cleared_total += cleared.len();
        self.dirty = true;
        let reason = format!("{} found cells under the robot's footprint at ({:.2}, {:.2}) cleared", cleared.len(), p.pose.x, p.pose.y);
        vec![Action::Status(Report::always(Level::Warn, MappingStatus::FootprintCleared, reason))]
    }

    /// A request (validated by the process) to forget what was found around a point: the
    /// update goes out at the next tick, even when nothing was found there (the asker waits for
    /// a map newer than its request).
    pub fn on_clear(&mut self, c: &ClearRequest) -> Vec<Action> {
        let n = self.fuser.forget_within(c.x, c.y, c.radius);
        self.dirty = true;
        let reason = format!("asked to forget the findings within {:.1} m of ({:.2}, {:.2}): {n} cells forgotten", c.radius, c.x, c.y);
        vec![Action::Status(Report::always(Level::Warn, MappingStatus::FindingsCleared, reason))]
    }

    /// Once per cycle, `now_s` seconds on the process's monotonic clock: the update, when one is due.
    pub fn on_tick(&mut self, now_s: f64) -> Vec<Action> {
        let due = self.last_update_s.is_none_or(|t| now_s - t >= self.update_period);
        if !(self.dirty && due) {
            return Vec::new();
        }
        self.dirty = false;
        self.last_update_s = Some(now_s);
        vec![
            Action::PublishUpdate,
            Action::Status(Report::always(
                Level::Ok,
                MappingStatus::MapUpdated,
                format!(
                    "map updated: {} cells found by the range sensor, {} cleared under the robot",
                    self.added_total, self.cleared_total
                ),
            )),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::FusionConfig;
    use merlin_interfaces::{Frame, Header, Pose2, ScanHeader};
    use merlin_world::Cell;

    const MS: u64 = 1_000_000;

    fn node() -> MappingNode {
        let grid = OccupancyGrid::new(100, 100, 0.1, [0.0, 0.0], vec![Cell::Free; 100 * 100]).unwrap();
        MappingNode::new(ScanFuser::new(grid, FusionConfig { min_hits: 1, ..FusionConfig::default() }), 0.25)
    }

    fn at(stamp_ns: u64) -> VehicleState {
        VehicleState {
            header: Header { stamp_ns, seq: 0, frame: Frame::Odom },
            pose: Pose2 { x: 2.0, y: 5.0, theta: 0.0 },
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

    #[test]
    fn a_scan_is_fused_only_at_a_state_close_in_time() {
        let mut n = node();
        assert_eq!(codes(&n.on_scan(&scan(100 * MS, 2.0))), [MappingStatus::NoOdometry], "no odometry yet");
        n.on_state(at(100 * MS));
        assert_eq!(codes(&n.on_scan(&scan(130 * MS, 2.0))), [MappingStatus::NoOdometry], "30 ms apart");
        assert!(n.on_tick(1.0).is_empty(), "nothing fused, nothing to publish");
        assert!(n.on_scan(&scan(110 * MS, 2.0)).is_empty());
        assert_eq!(n.grid().cell_of(4.05, 5.0).map(|(c, r)| n.grid().cells[r * 100 + c]), Some(Cell::Occupied), "the hit 2 m ahead");
    }

    #[test]
    fn updates_go_out_when_something_was_added_at_most_once_per_period() {
        let mut n = node();
        n.on_state(at(100 * MS));
        n.on_scan(&scan(100 * MS, 2.0));
        assert_eq!(n.on_tick(10.0)[0], Action::PublishUpdate);
        assert!(n.on_tick(10.5).is_empty(), "nothing new");
        n.on_scan(&scan(100 * MS, 3.0));
        assert!(n.on_tick(10.1).is_empty(), "within the update period");
        let a = n.on_tick(10.3);
        assert_eq!((a[0].clone(), codes(&a)), (Action::PublishUpdate, vec![MappingStatus::MapUpdated]));
        n.on_scan(&scan(100 * MS, 3.0));
        assert!(n.on_tick(20.0).is_empty(), "a cell already occupied adds nothing");
    }

    #[test]
    fn what_was_found_under_the_robot_is_cleared_and_published() {
        let mut n = node().clearing(Footprint::Rectangle { length: 0.45, width: 0.3, rear_overhang: 0.075 });
        n.on_state(at(100 * MS));
        assert!(n.on_scan(&scan(100 * MS, 2.0)).is_empty(), "found 2 m ahead, nothing under the robot");
        n.on_tick(10.0);
        // the robot drove up to it (its front 0.375 m ahead of the axle)
        let mut there = at(200 * MS);
        there.pose.x = 3.8;
        n.on_state(there);
        let a = n.on_scan(&scan(200 * MS, f32::INFINITY));
        assert_eq!(codes(&a), [MappingStatus::FootprintCleared], "{a:?}");
        assert_eq!(n.grid().cell_of(4.05, 5.0).map(|(c, r)| n.grid().cells[r * 100 + c]), Some(Cell::Free));
        assert_eq!(n.on_tick(11.0)[0], Action::PublishUpdate, "the clearing goes out");
        // a request to forget: an update goes out even when nothing was there
        let a = n.on_clear(&ClearRequest { x: 8.0, y: 8.0, radius: 1.0, ..Default::default() });
        assert_eq!(codes(&a), [MappingStatus::FindingsCleared]);
        assert_eq!(n.on_tick(12.0)[0], Action::PublishUpdate);
    }
}
