//! The tracker's own look ahead on the range scan, whatever the map says: the robot stops when
//! the newest scan shows something inside the footprint (grown by a small margin) swept along the
//! next `horizon` seconds of the path it follows, goes on when the way has been clear for
//! `clear_for`, and asks for a replan every `replan_after` while it stays blocked. Beyond the stop
//! corridor lies a wider, longer one (grown by `slow_margin`, `slow_length` of the path): a scan
//! point there that the map does not explain (a person about to step onto the way, not the wall
//! the plan passed) caps the speed at `slow_speed`, lower the nearer the way it is, until it has
//! been gone for `clear_for`, so that
//! what steps into the stop corridor meets a robot that can stop (Nav2's collision monitor has
//! such a slow-down zone). The map is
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
    /// The slow-down corridor: the stop corridor's footprint grown by this more [m] ...
    pub slow_margin: f64,
    /// ... along this much of the path ahead [m] (0: no slow-down) ...
    pub slow_length: f64,
    /// ... caps the speed at this while the map does not explain a scan point in it [m/s].
    pub slow_speed: f64,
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

/// A scan point inside the footprint where the robot stands blocks only if it is still inside
/// this far along the path [m]: a motion that leaves it (backing away from what the robot
/// touches) is let go, one into it is not.
pub const FREED_WITHIN: f64 = 0.1;

/// The first place along `path` (sampled every `step` metres) where `footprint` holds at least
/// `min_points` of `points`; those inside it at the path's start count only from
/// [`FREED_WITHIN`] on.
pub fn first_blocked(
    path: &[TrajectoryPoint],
    footprint: &Footprint,
    points: &[[f64; 2]],
    min_points: usize,
    step: f64,
) -> Option<Obstacle> {
    let reach = footprint.outer_radius();
    let offset = footprint.center_offset();
    let first = path.first()?;
    let inside = |x: f64, y: f64, th: f64, p: &[f64; 2]| {
        let (cx, cy) = (x + offset * th.cos(), y + offset * th.sin());
        (p[0] - cx).hypot(p[1] - cy) <= reach && footprint.contains(x, y, th, p[0], p[1])
    };
    let touching: Vec<bool> = points.iter().map(|p| inside(first.x, first.y, first.theta, p)).collect();
    let check = |x: f64, y: f64, th: f64, ahead: f64| {
        let counted = |(i, p): &(usize, &[f64; 2])| (ahead >= FREED_WITHIN || !touching[*i]) && inside(x, y, th, p);
        let mut hits = points.iter().enumerate().filter(counted);
        let (_, first) = hits.next()?;
        (1 + hits.count() >= min_points).then_some(Obstacle { x: first[0], y: first[1], ahead })
    };
    if let Some(o) = check(first.x, first.y, first.theta, 0.0) {
        return Some(o);
    }
    let mut ahead = 0.0;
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

/// A scan point this close to an obstacle of the map is the map's (the wall the plan passed,
/// placed by an estimate a few centimetres off) [m].
pub const EXPLAINED_WITHIN: f64 = 0.15;

/// The slow-down corridor in nested steps: something in the outermost caps the speed at
/// `slow_speed`, in the k-th of them at `k / SLOW_LEVELS` of it (a person walking toward the way
/// meets a robot the slower the nearer it comes).
const SLOW_LEVELS: usize = 4;

/// The slow-down's word this cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Slow {
    /// Nothing the map does not explain near the way: the plan's speed.
    No,
    /// Cap the speed at this [m/s]; `first`: the way was free of it the cycle before.
    Cap {
        /// The cap [m/s].
        speed: f64,
        /// What is near the way (the last seen, while waiting for it to be gone).
        obstacle: Obstacle,
        /// The first cycle of this slow-down.
        first: bool,
    },
}

/// The guard's memory between cycles.
#[derive(Debug, Clone)]
pub struct ScanGuard {
    cfg: ScanGuardConfig,
    footprint: Footprint,
    /// The slow-down corridor's footprints, the innermost first.
    slow_footprints: Vec<Footprint>,
    /// What caps the speed and the cap, and for how long the corridor has been free of it [s].
    slowed: Option<(Obstacle, f64)>,
    slow_clear: f64,
    points: Vec<[f64; 2]>,
    /// Those of `points` the map does not explain (all of them until [`Self::explain`]).
    unexplained: Vec<[f64; 2]>,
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
            slow_footprints: (1..=SLOW_LEVELS)
                .map(|i| footprint.grown(cfg.margin + cfg.slow_margin * i as f64 / SLOW_LEVELS as f64))
                .collect(),
            slowed: None,
            slow_clear: 0.0,
            cfg,
            points: Vec::new(),
            unexplained: Vec::new(),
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

    /// How much of the path ahead the slow-down checks [m].
    pub fn slow_length(&self) -> f64 {
        self.cfg.slow_length
    }

    /// Keeps of the newest scan's points, for the slow-down, only those the map does not
    /// explain (`explained`: the map's obstacle or edge is there).
    pub fn explain(&mut self, explained: impl Fn(f64, f64) -> bool) {
        self.unexplained.retain(|p| !explained(p[0], p[1]));
    }

    /// Whether the speed is capped this cycle (`dt` seconds after the last, at `now_ns`), with
    /// `path` the path ahead within [`Self::slow_length`], by what the newest scan shows that
    /// the map does not explain ([`Self::explain`]). Only a fresh scan slows (a blind guard is
    /// said by [`Self::check`]).
    pub fn slowing(&mut self, now_ns: u64, dt: f64, path: &[TrajectoryPoint]) -> Slow {
        let fresh = self.scan_ns.is_some_and(|t| now_ns.saturating_sub(t) as f64 * 1e-9 <= self.cfg.scan_timeout);
        if self.cfg.slow_length <= 0.0 || !fresh {
            (self.slowed, self.slow_clear) = (None, 0.0);
            return Slow::No;
        }
        let first = self.slowed.is_none();
        // the innermost corridor that holds it: the nearer the way, the slower
        let min_points = self.cfg.min_points.max(1) as usize;
        let near = self
            .slow_footprints
            .iter()
            .enumerate()
            .find_map(|(i, f)| first_blocked(path, f, &self.unexplained, min_points, 0.05).map(|o| (o, i)));
        match near {
            Some((obstacle, i)) => {
                let cap = self.cfg.slow_speed * (i + 1) as f64 / SLOW_LEVELS as f64;
                (self.slowed, self.slow_clear) = (Some((obstacle, cap)), 0.0);
            }
            None if self.slowed.is_some() => {
                self.slow_clear += dt;
                if self.slow_clear + 1e-9 >= self.cfg.clear_for {
                    (self.slowed, self.slow_clear) = (None, 0.0);
                }
            }
            None => {}
        }
        match self.slowed {
            Some((obstacle, speed)) => Slow::Cap { speed, obstacle, first },
            None => Slow::No,
        }
    }

    /// A scan taken at the robot's pose (x, y, theta) in the map frame, stamped `stamp_ns`;
    /// only points within `reach` metres matter.
    pub fn on_scan(&mut self, x: f64, y: f64, theta: f64, info: &ScanHeader, ranges: &[f32], reach: f64) {
        self.points = scan_points(x, y, theta, info, ranges, reach);
        self.unexplained.clone_from(&self.points);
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

    /// Forgets a stop (a new trajectory, an e-stop): the next cycle judges afresh. A slow-down
    /// stays: what is near the way is there whatever the plan.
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
        // touching the front bumper: blocked driving on into it (from 0.1 m), free backing away
        let bumper = [[0.37, 0.0], [0.37, 0.01]];
        let o = first_blocked(&path, &ROBOT, &bumper, 2, 0.05).expect("driving into it");
        assert!((o.ahead - FREED_WITHIN).abs() < 1e-9, "{o:?}");
        let back: Vec<TrajectoryPoint> = path.iter().map(|p| TrajectoryPoint { x: -p.x, v: -p.v, ..*p }).collect();
        assert!(first_blocked(&back, &ROBOT, &bumper, 2, 0.05).is_none(), "backing away from it");
    }

    /// The guard's settings in the tests below: one second ahead, at least `min_length` [m].
    fn test_config(min_length: f64) -> ScanGuardConfig {
        ScanGuardConfig {
            horizon: 1.0,
            min_length,
            margin: 0.02,
            min_points: 2,
            clear_for: 0.5,
            replan_after: 3.0,
            scan_timeout: 0.5,
            slow_margin: 0.3,
            slow_length: 2.0,
            slow_speed: 0.3,
        }
    }

    #[test]
    fn the_guard_stops_waits_for_the_way_to_clear_asks_for_a_replan_and_is_not_blind_by_default() {
        let cfg = test_config(1.0);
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

    #[test]
    fn what_the_map_lacks_beside_the_way_slows_the_robot_until_it_has_gone() {
        let cfg = test_config(0.0);
        let mut g = ScanGuard::new(cfg, ROBOT);
        let path: Vec<TrajectoryPoint> =
            (0..=40).map(|i| TrajectoryPoint { t: i as f64 * 0.1, x: i as f64 * 0.05, v: 0.5, ..Default::default() }).collect();
        const MS: u64 = 1_000_000;
        // two beams end 1.0 m ahead and 0.4 m to the left: beside the body (0.15 m), inside the
        // slow corridor (0.15 + 0.02 + 0.3 m)
        let beside = [(0.4f32).atan2(1.0), 0.4f32.atan2(1.0) + 0.001];
        let mut info = header(100 * MS);
        info.angle_min = beside[0];
        info.angle_increment = beside[1] - beside[0];
        let r = 1.0f32.hypot(0.4);
        g.on_scan(0.0, 0.0, 0.0, &info, &[r, r], 3.0);
        assert_eq!(g.check(100 * MS, 0.02, &path[..20]), Verdict::Clear, "not on the way: no stop");
        let Slow::Cap { speed, obstacle, first: true } = g.slowing(100 * MS, 0.02, &path) else { panic!("slowed") };
        assert_eq!(speed, 0.3);
        assert!((obstacle.x - 1.0).abs() < 1e-3 && (obstacle.y - 0.4).abs() < 1e-3, "{obstacle:?}");
        assert!(matches!(g.slowing(120 * MS, 0.02, &path), Slow::Cap { first: false, .. }));
        // nearer the way, slower: 0.25 m to the left lies in the second of four steps
        let mut nearer = ScanGuard::new(cfg, ROBOT);
        let mut close = info;
        close.angle_min = 0.25f32.atan2(1.0);
        nearer.on_scan(0.0, 0.0, 0.0, &close, &[1.0f32.hypot(0.25), 1.0f32.hypot(0.25)], 3.0);
        let Slow::Cap { speed, .. } = nearer.slowing(100 * MS, 0.02, &path) else { panic!("slowed") };
        assert!((speed - 0.15).abs() < 1e-9, "{speed}");
        // the wall the plan passed is the map's: no slow-down for it
        let mut walled = ScanGuard::new(cfg, ROBOT);
        walled.on_scan(0.0, 0.0, 0.0, &info, &[r, r], 3.0);
        walled.explain(|_, y| y > 0.3);
        assert_eq!(walled.slowing(100 * MS, 0.02, &path), Slow::No);
        // beyond the corridor: 0.7 m to the left
        let mut far = ScanGuard::new(cfg, ROBOT);
        let mut wide = info;
        wide.angle_min = 0.7f32.atan2(1.0);
        far.on_scan(0.0, 0.0, 0.0, &wide, &[1.0f32.hypot(0.7), 1.0f32.hypot(0.7)], 3.0);
        assert_eq!(far.slowing(100 * MS, 0.02, &path), Slow::No);
        // gone: still slow for 0.5 s, then the plan's speed
        let mut caps = 0;
        for i in 1..=40u64 {
            let now = (120 + 20 * i) * MS;
            g.on_scan(0.0, 0.0, 0.0, &header(now), &[f32::INFINITY, f32::INFINITY], 3.0);
            if matches!(g.slowing(now, 0.02, &path), Slow::Cap { .. }) {
                caps += 1;
            }
        }
        assert_eq!(caps, 24, "held for 24 clear cycles of 20 ms, freed on the 25th (0.5 s)");
        // a stale scan does not slow (the blind guard is said by `check`)
        g.on_scan(0.0, 0.0, 0.0, &info, &[r, r], 3.0);
        assert_eq!(g.slowing(2000 * MS, 0.02, &path), Slow::No);
    }
}
