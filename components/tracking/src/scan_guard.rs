//! The tracker's own look ahead on the range scan, whatever the map says: the robot stops when
//! the newest scan shows something inside the footprint (grown by a small margin) swept along the
//! next `horizon` seconds of the path it follows, goes on when the way has been clear for
//! `clear_for`, and asks for a replan every `replan_after` while it stays blocked. The map is
//! late by design (a cell needs several scans, an update goes out every 0.25 s, the planner then
//! replans); a person stepping in front of the robot is not. The check is relative: the scan and
//! the path are placed by the same estimated pose, so a localisation error does not move one
//! against the other.

use merlin_interfaces::{ScanHeader, TrajectoryPoint};
use merlin_world::Footprint;
use serde::{Deserialize, Serialize};

use crate::path::wrap;

/// `[tracking.scan_guard]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScanGuardConfig {
    /// How much of the path ahead is checked [s of plan time] (0: no guard) ...
    pub horizon: f64,
    /// ... and at least this much of it [m] (a plan still speeding up covers little in a second).
    pub min_length: f64,
    /// The footprint is grown by this for the check [m].
    pub margin: f64,
    /// Scan points inside the swept footprint that block the way (one is dust).
    pub min_points: u32,
    /// The way must stay clear this long before the robot goes on [s].
    pub clear_for: f64,
    /// Blocked this long: ask for a replan, and again every as long [s].
    pub replan_after: f64,
    /// A scan older than this is not used: the guard is blind (said) [s].
    pub scan_timeout: f64,
}

/// Something on the way.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    /// The first scan point inside the swept footprint, in the map frame [m].
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// How far along the path the footprint first meets it [m].
    pub ahead: f64,
}

/// What the guard says this cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// Drive on.
    Clear,
    /// Stop. `first`: the way was clear the cycle before; `replan`: ask for a replan now.
    Stop {
        /// What is on the way (the last seen, while waiting for the way to clear).
        obstacle: Obstacle,
        /// The first cycle of this stop.
        first: bool,
        /// Ask for a replan this cycle.
        replan: bool,
    },
    /// The way has been clear for `clear_for`: drive on (said once).
    Resume,
    /// No recent scan: drive on the map alone (said once per blind spell).
    Blind,
}

/// The scan points, in the map frame, of the newest scan: beams that returned within range.
pub fn scan_points(x: f64, y: f64, theta: f64, info: &ScanHeader, ranges: &[f32], reach: f64) -> Vec<[f64; 2]> {
    ranges
        .iter()
        .enumerate()
        .filter(|(_, r)| r.is_finite() && **r >= info.range_min && **r < info.range_max && (**r as f64) <= reach)
        .map(|(i, &r)| {
            let a = theta + (info.angle_min + info.angle_increment * i as f32) as f64;
            [x + r as f64 * a.cos(), y + r as f64 * a.sin()]
        })
        .collect()
}

/// The first place along `path` (sampled every `step` metres) where `footprint` holds at least
/// `min_points` of `points`.
pub fn first_blocked(
    path: &[TrajectoryPoint],
    footprint: &Footprint,
    points: &[[f64; 2]],
    min_points: usize,
    step: f64,
) -> Option<Obstacle> {
    let reach = footprint.outer_radius();
    let offset = footprint.center_offset();
    let mut ahead = 0.0;
    let check = |x: f64, y: f64, th: f64, ahead: f64| {
        let (cx, cy) = (x + offset * th.cos(), y + offset * th.sin());
        let mut inside = points.iter().filter(|p| (p[0] - cx).hypot(p[1] - cy) <= reach && footprint.contains(x, y, th, p[0], p[1]));
        let first = inside.next()?;
        (1 + inside.count() >= min_points).then_some(Obstacle { x: first[0], y: first[1], ahead })
    };
    let first = path.first()?;
    if let Some(o) = check(first.x, first.y, first.theta, 0.0) {
        return Some(o);
    }
    for w in path.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = (b.x - a.x).hypot(b.y - a.y);
        let n = (len / step).ceil().max(1.0) as usize;
        let turn = wrap(b.theta - a.theta);
        for k in 1..=n {
            let f = k as f64 / n as f64;
            let (x, y, th) = (a.x + f * (b.x - a.x), a.y + f * (b.y - a.y), a.theta + f * turn);
            if let Some(o) = check(x, y, th, ahead + f * len) {
                return Some(o);
            }
        }
        ahead += len;
    }
    None
}

/// The guard's memory between cycles.
#[derive(Debug, Clone)]
pub struct ScanGuard {
    cfg: ScanGuardConfig,
    footprint: Footprint,
    points: Vec<[f64; 2]>,
    scan_ns: Option<u64>,
    blocked: Option<Obstacle>,
    blocked_for: f64,
    clear_since: f64,
    next_ask: f64,
    blind: bool,
}

impl ScanGuard {
    /// A guard of the robot's real `footprint`.
    pub fn new(cfg: ScanGuardConfig, footprint: Footprint) -> Self {
        Self {
            footprint: footprint.grown(cfg.margin),
            cfg,
            points: Vec::new(),
            scan_ns: None,
            blocked: None,
            blocked_for: 0.0,
            clear_since: 0.0,
            next_ask: cfg.replan_after,
            blind: false,
        }
    }

    /// Whether it checks at all (a horizon of 0 turns it off).
    pub fn enabled(&self) -> bool {
        self.cfg.horizon > 0.0
    }

    /// The horizon [s] and the least length checked [m].
    pub fn horizon(&self) -> (f64, f64) {
        (self.cfg.horizon, self.cfg.min_length)
    }

    /// A scan taken at the robot's pose (x, y, theta) in the map frame, stamped `stamp_ns`;
    /// only points within `reach` metres matter.
    pub fn on_scan(&mut self, x: f64, y: f64, theta: f64, info: &ScanHeader, ranges: &[f32], reach: f64) {
        self.points = scan_points(x, y, theta, info, ranges, reach);
        self.scan_ns = Some(info.header.stamp_ns);
    }

    /// One cycle at `now_ns`, `dt` seconds after the last, with `path` the part of the path
    /// ahead within the horizon.
    pub fn check(&mut self, now_ns: u64, dt: f64, path: &[TrajectoryPoint]) -> Verdict {
        let fresh = self.scan_ns.is_some_and(|t| now_ns.saturating_sub(t) as f64 * 1e-9 <= self.cfg.scan_timeout);
        if !fresh {
            let said = std::mem::replace(&mut self.blind, true);
            // blind while stopped: stay stopped until a scan shows the way (a sensor that died
            // is no reason to drive into what it last saw)
            if let Some(obstacle) = self.blocked {
                return self.stop(obstacle, dt);
            }
            return if said { Verdict::Clear } else { Verdict::Blind };
        }
        self.blind = false;
        match first_blocked(path, &self.footprint, &self.points, self.cfg.min_points.max(1) as usize, 0.05) {
            Some(obstacle) => {
                self.clear_since = 0.0;
                self.stop(obstacle, dt)
            }
            None => match self.blocked {
                Some(obstacle) => {
                    self.clear_since += dt;
                    if self.clear_since + 1e-9 < self.cfg.clear_for {
                        return self.stop(obstacle, dt);
                    }
                    (self.blocked, self.blocked_for, self.clear_since, self.next_ask) = (None, 0.0, 0.0, self.cfg.replan_after);
                    Verdict::Resume
                }
                None => Verdict::Clear,
            },
        }
    }

    /// Forgets a stop (a new trajectory, an e-stop): the next cycle judges afresh.
    pub fn reset(&mut self) {
        (self.blocked, self.blocked_for, self.clear_since, self.next_ask) = (None, 0.0, 0.0, self.cfg.replan_after);
    }

    fn stop(&mut self, obstacle: Obstacle, dt: f64) -> Verdict {
        let first = self.blocked.is_none();
        self.blocked = Some(obstacle);
        if !first {
            self.blocked_for += dt;
        }
        let replan = self.blocked_for + 1e-9 >= self.next_ask;
        if replan {
            self.next_ask += self.cfg.replan_after;
        }
        Verdict::Stop { obstacle, first, replan }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROBOT: Footprint = Footprint::Rectangle { length: 0.45, width: 0.3, rear_overhang: 0.075 };

    /// Straight along x at 0.5 m/s, a point every 0.1 s.
    fn straight() -> Vec<TrajectoryPoint> {
        (0..=10).map(|i| TrajectoryPoint { t: i as f64 * 0.1, x: i as f64 * 0.05, v: 0.5, ..Default::default() }).collect()
    }

    fn header(stamp_ns: u64) -> ScanHeader {
        let mut info = ScanHeader { angle_min: 0.0, angle_increment: 0.01, range_min: 0.05, range_max: 8.0, ..Default::default() };
        info.header.stamp_ns = stamp_ns;
        info
    }

    #[test]
    fn points_in_the_swept_footprint_block_and_those_beside_it_do_not() {
        let path = straight();
        // the robot's front reaches 0.375 m ahead of the axle, 0.875 m at the path's end
        let ahead = |x: f64, y: f64| first_blocked(&path, &ROBOT, &[[x, y], [x, y + 0.001]], 2, 0.05);
        let o = ahead(0.8, 0.0).expect("0.8 m ahead, on the way");
        assert!((o.ahead - 0.425).abs() < 0.051, "met after about 0.43 m: {o:?}");
        assert!(ahead(0.9, 0.0).is_none(), "beyond the swept footprint");
        assert!(ahead(0.5, 0.16).is_none(), "beside the 0.3 m wide body");
        assert!(ahead(0.5, 0.14).is_some(), "inside it");
        assert!(first_blocked(&path, &ROBOT, &[[0.5, 0.0]], 2, 0.05).is_none(), "one point is dust");
    }

    #[test]
    fn the_guard_stops_waits_for_the_way_to_clear_asks_for_a_replan_and_is_not_blind_by_default() {
        let cfg = ScanGuardConfig {
            horizon: 1.0,
            min_length: 1.0,
            margin: 0.02,
            min_points: 2,
            clear_for: 0.5,
            replan_after: 3.0,
            scan_timeout: 0.5,
        };
        let mut g = ScanGuard::new(cfg, ROBOT);
        let path = straight();
        const MS: u64 = 1_000_000;
        assert_eq!(g.check(0, 0.02, &path), Verdict::Blind, "no scan yet: said once");
        assert_eq!(g.check(20 * MS, 0.02, &path), Verdict::Clear);
        // two beams end 0.7 m ahead
        let blocked = [0.7f32, 0.7];
        g.on_scan(0.0, 0.0, 0.0, &header(100 * MS), &blocked, 2.0);
        assert!(matches!(g.check(100 * MS, 0.02, &path), Verdict::Stop { first: true, replan: false, .. }));
        let mut asked = Vec::new();
        for i in 1..=200u64 {
            let now = (100 + 20 * i) * MS;
            g.on_scan(0.0, 0.0, 0.0, &header(now), &blocked, 2.0);
            if let Verdict::Stop { first, replan, .. } = g.check(now, 0.02, &path) {
                assert!(!first);
                if replan {
                    asked.push(i);
                }
            } else {
                panic!("blocked at cycle {i}");
            }
        }
        assert_eq!(asked, vec![150], "a replan asked after 3 s blocked, not before");
        // the way clears: still stopped for 0.5 s, then on
        let mut verdicts = Vec::new();
        for i in 1..=30u64 {
            let now = (4100 + 20 * i) * MS;
            g.on_scan(0.0, 0.0, 0.0, &header(now), &[f32::INFINITY, f32::INFINITY], 2.0);
            verdicts.push(g.check(now, 0.02, &path));
        }
        let resumed = verdicts.iter().position(|v| *v == Verdict::Resume).expect("resumed");
        assert_eq!(resumed, 24, "after 25 clear cycles of 20 ms");
        assert!(verdicts[..resumed].iter().all(|v| matches!(v, Verdict::Stop { .. })));
        assert_eq!(verdicts[resumed + 1], Verdict::Clear);
        // the sensor dies while something is on the way: the robot stays stopped
        g.on_scan(0.0, 0.0, 0.0, &header(5000 * MS), &blocked, 2.0);
        assert!(matches!(g.check(5000 * MS, 0.02, &path), Verdict::Stop { first: true, .. }));
        assert!(matches!(g.check(6000 * MS, 0.02, &path), Verdict::Stop { .. }), "blind, but stopped");
    }
}
