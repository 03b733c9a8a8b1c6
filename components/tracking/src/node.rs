//! The tracking node's decisions, as an event handler without I/O: the process hands it each
//! trajectory (`on_trajectory`), each collision checker built from a map (`on_map`), each state
//! (`on_state`), and runs one control cycle at its rate (`on_cycle`); it answers with what to
//! publish and report. What it owns: a hold is held, an invalid trajectory (or an empty one that
//! is not a hold) is refused and the robot holds still, stale odometry stops the robot, stage 3's
//! request goes out with its reason and attempt, every change of stage is reported. An e-stop
//! holds the tracker too (commands of zero, the trajectory kept, nothing judged) until its
//! release, so a restarted bridge finds no command to drive on; and the tracker's own safety
//! check engages one when the robot runs away from its commands (faster than any trajectory
//! may go, or moving while told to stop with no operator driving). The scan guard
//! ([`crate::scan_guard`]) stops the robot when the newest range scan shows something on the
//! path ahead, whatever the map says, and asks for a replan while it stays.

use std::sync::Arc;

use merlin_interfaces::{
    DriveCommand, EStop, Header, Level, ReplanRequest, Report, TrackingPhase, TrackingState, TrackingStatus, Trajectory, VehicleState,
};
use merlin_world::CollisionChecker;

use crate::scan_guard::{EXPLAINED_WITHIN, ScanGuard, Slow, Verdict};
use crate::{Controller, Input, Phase, Tracker};

/// What the process must do.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Report a status.
    Status(Report<TrackingStatus>),
    /// Ask the planner for a new trajectory (the process stamps the header).
    Replan(ReplanRequest),
    /// The stage and errors of this cycle (the process stamps the header).
    Tracking(TrackingState),
    /// Engage the e-stop (the process stamps the header).
    EStop(EStop),
}

/// The runaway check: moving faster than this over the fastest a trajectory may ask [m/s] ...
const OVERSPEED: f64 = 0.1;
/// ... or faster than this [m/s] ...
const CREEP: f64 = 0.2;
/// ... after commands of zero for this long [s] (the robot's braking time, with room), with no
/// teleop command for as long ...
const STOPPED_FOR: f64 = 1.0;
/// ... for this long [s] engages the e-stop.
const RUNAWAY_FOR: f64 = 0.3;

fn status(level: Level, code: TrackingStatus, reason: impl Into<String>, always: bool) -> Action {
    Action::Status(if always { Report::always(level, code, reason) } else { Report::new(level, code, reason) })
}

fn phase_message(p: Phase) -> TrackingPhase {
    match p {
        Phase::Idle => TrackingPhase::Idle,
        Phase::Following => TrackingPhase::Following,
        Phase::Correcting => TrackingPhase::Correcting,
        Phase::Replanning => TrackingPhase::Replanning,
        Phase::Holding => TrackingPhase::Holding,
        Phase::Reached => TrackingPhase::Reached,
    }
}

/// The tracking node's state.
pub struct TrackingNode {
    tracker: Tracker,
    /// The fastest a trajectory may ask for [m/s], forward or reverse.
    max_speed: f64,
    /// The largest steering angle a trajectory may ask for [rad].
    max_steer: f64,
    /// Odometry older than this [s] stops the robot.
    state_timeout: f64,
    state: Option<VehicleState>,
    plan_id: u64,
    /// Who engaged the e-stop that holds, if one does.
    estop: Option<String>,
    /// Seconds of commands of zero (and no teleop), and of running away.
    zero_for: f64,
    runaway_for: f64,
    /// The look ahead on the range scan, if the robot has one.
    guard: Option<ScanGuard>,
    /// Replans the guard asked for in this stop.
    guard_asks: u32,
    /// The guard's slow-down holds.
    slowed: bool,
}

impl TrackingNode {
    /// A node around `tracker`, for trajectories within `max_speed` and `max_steer`.
    pub fn new(tracker: Tracker, max_speed: f64, max_steer: f64, state_timeout: f64) -> Self {
        Self {
            tracker,
            max_speed,
            max_steer,
            state_timeout,
            state: None,
            plan_id: 0,
            estop: None,
            zero_for: 0.0,
            runaway_for: 0.0,
            guard: None,
            guard_asks: 0,
            slowed: false,
        }
    }

    /// The same node with a look ahead on the range scan.
    pub fn guarded(mut self, guard: ScanGuard) -> Self {
        self.guard = Some(guard).filter(ScanGuard::enabled);
        self
    }

    /// A range scan (validated by the process), placed at the newest state: the guard's view.
    pub fn on_scan(&mut self, info: &merlin_interfaces::ScanHeader, ranges: &[f32]) {
        let (Some(g), Some(s)) = (self.guard.as_mut(), self.state) else { return };
        // what the footprint can meet within the horizon, with room
        let (horizon, min_length) = g.horizon();
        let reach = (horizon * self.max_speed).max(min_length).max(g.slow_length()) + 2.0;
        g.on_scan(s.pose.x, s.pose.y, s.pose.theta, info, ranges, reach);
        // which points the map explains: an obstacle of the map near, or the map's edge (a wall
        // on the boundary); judged once per scan, the slow-down reads it every cycle
        if let Some(w) = self.tracker.map().map(|c| c.world()) {
            g.explain(|x, y| {
                w.bounds.edge_distance(x, y) <= EXPLAINED_WITHIN
                    || w.point_blocked(x, y)
                    || w.field.at(x, y).is_some_and(|d| d <= EXPLAINED_WITHIN + w.field.slack())
            });
        }
    }

    /// The status to start with.
    pub fn on_start(&self) -> Vec<Action> {
        vec![status(Level::Ok, TrackingStatus::Idle, "idle: no trajectory", false)]
    }

    /// A trajectory: followed, held (a hold), or refused (and the robot holds still: the one
    /// before it is not followed either).
    pub fn on_trajectory(&mut self, t: Trajectory) -> Vec<Action> {
        let id = t.info.plan_id;
        if let Err(e) = t.validate(self.max_speed, self.max_steer) {
            self.tracker.set_trajectory(Vec::new());
            return vec![status(Level::Error, TrackingStatus::TrajectoryRejected, format!("trajectory {id} rejected, holding: {e}"), true)];
        }
        self.plan_id = id;
        if let Some(g) = self.guard.as_mut() {
            g.reset();
            self.guard_asks = 0;
        }
        let n = t.points.len();
        self.tracker.set_trajectory(t.points);
        if t.info.hold {
            vec![status(Level::Warn, TrackingStatus::Holding, format!("holding: trajectory {id} is a hold (planner replanning)"), true)]
        } else {
            vec![status(Level::Ok, TrackingStatus::Following, format!("following trajectory {id} ({n} points)"), true)]
        }
    }

    /// A collision checker built from a map, or why the map was refused.
    pub fn on_map(&mut self, built: Result<Arc<CollisionChecker>, String>) -> Vec<Action> {
        match built {
            Ok(checker) => {
                self.tracker.set_map(checker);
                Vec::new()
            }
            Err(e) => vec![status(
                Level::Error,
                TrackingStatus::MapRejected,
                format!("map rejected (manoeuvres checked against the previous one): {e}"),
                true,
            )],
        }
    }

    /// An e-stop message: engaged, the tracker holds until a release with a reason.
    pub fn on_estop(&mut self, e: &EStop) -> Vec<Action> {
        match (e.engaged, &self.estop) {
            (true, None) => {
                self.estop = Some(e.source.to_string());
                let why = format!("e-stop engaged by {}: {}; holding until it is released", e.source, e.reason);
                vec![status(Level::Warn, TrackingStatus::EStopHeld, why, true)]
            }
            (false, Some(by)) if e.validate().is_ok() => {
                let why = format!("e-stop (engaged by {by}) released by {}: {}; following again", e.source, e.reason);
                self.estop = None;
                (self.zero_for, self.runaway_for) = (0.0, 0.0);
                vec![status(Level::Ok, TrackingStatus::Following, why, true)]
            }
            _ => Vec::new(),
        }
    }

    /// An operator's teleop command was seen: the robot may move while the tracker says stop.
    pub fn on_teleop(&mut self) {
        self.zero_for = 0.0;
    }

    /// Whether an e-stop holds.
    pub fn estopped(&self) -> bool {
        self.estop.is_some()
    }

    /// The runaway check on state `s` after a cycle that commanded `speed`: the e-stop to engage
    /// and the status saying why pushed onto `actions`; whether it engaged.
    fn runaway(&mut self, s: &VehicleState, speed: f64, dt: f64, actions: &mut Vec<Action>) -> bool {
        self.zero_for = if speed == 0.0 { self.zero_for + dt } else { 0.0 };
        let over = s.v.abs() > self.max_speed + OVERSPEED;
        let unbidden = self.zero_for >= STOPPED_FOR && s.v.abs() > CREEP;
        self.runaway_for = if over || unbidden { self.runaway_for + dt } else { 0.0 };
        if self.runaway_for < RUNAWAY_FOR || self.estop.is_some() {
            return false;
        }
        let why = if over {
            format!("runaway: {:.2} m/s for {:.1} s, faster than {:.2} m/s", s.v, self.runaway_for, self.max_speed + OVERSPEED)
        } else {
            format!("runaway: {:.2} m/s for {:.1} s while told to stop for {:.1} s", s.v, self.runaway_for, self.zero_for)
        };
        self.estop = Some("tracking".into());
        actions.push(status(Level::Error, TrackingStatus::EStopEngaged, why.clone(), true));
        actions.push(Action::EStop(EStop {
            header: Header::default(),
            engaged: true,
            source: merlin_interfaces::text("tracking"),
            reason: merlin_interfaces::text(&why),
        }));
        true
    }

    /// The scan guard's verdict on this cycle while the robot follows a path: whether it stops
    /// the robot (the statuses and replan requests pushed onto `actions`).
    fn guard_stops(&mut self, s: &VehicleState, now_ns: u64, dt: f64, actions: &mut Vec<Action>) -> bool {
        let Some(g) = self.guard.as_mut() else { return false };
        if !matches!(self.tracker.phase(), Phase::Following | Phase::Correcting) {
            return false;
        }
        let (horizon, min_length) = g.horizon();
        let verdict = g.check(now_ns, dt, self.tracker.path_ahead(horizon, min_length));
        if !matches!(verdict, Verdict::Stop { .. }) {
            // near the way, what the map does not explain: slow, so what steps onto it meets a
            // robot that can stop
            let limit = match g.slowing(now_ns, dt, self.tracker.path_ahead(0.0, g.slow_length())) {
                Slow::No => f64::INFINITY,
                Slow::Cap { speed, obstacle: o, first } => {
                    if first {
                        let why = format!(
                            "range scan: something the map lacks at ({:.2}, {:.2}) beside the way {:.2} m ahead: slowed to {speed:.2} m/s",
                            o.x, o.y, o.ahead
                        );
                        actions.push(status(Level::Warn, TrackingStatus::ScanSlowed, why, true));
                    }
                    speed
                }
            };
            if limit.is_infinite() && self.slowed {
                actions.push(status(
                    Level::Ok,
                    TrackingStatus::Following,
                    "nothing the map lacks near the way any more: following at the plan's speed",
                    true,
                ));
            }
            self.slowed = limit.is_finite();
            self.tracker.set_speed_limit(limit);
        }
        match verdict {
            Verdict::Clear => false,
            Verdict::Blind => {
                actions.push(status(
                    Level::Warn,
                    TrackingStatus::ScanBlind,
                    "no recent range scan: the path ahead is checked against the map alone",
                    false,
                ));
                false
            }
            Verdict::Resume => {
                self.guard_asks = 0;
                actions.push(status(Level::Ok, TrackingStatus::Following, "the way ahead is clear again: following", true));
                false
            }
            Verdict::Stop { obstacle: o, first, replan } => {
                if first {
                    let why = format!("range scan: something at ({:.2}, {:.2}), {:.2} m ahead on the path: stopped", o.x, o.y, o.ahead);
                    actions.push(status(Level::Warn, TrackingStatus::ScanBlocked, why, true));
                }
                if replan {
                    self.guard_asks += 1;
                    actions.push(self.replan_request(s, merlin_interfaces::ReplanReason::Blocked, self.guard_asks));
                    let why = format!(
                        "the range scan shows something at ({:.2}, {:.2}) on the way still: replan asked (request {})",
                        o.x, o.y, self.guard_asks
                    );
                    actions.push(status(Level::Warn, TrackingStatus::ReplanAsked, why, true));
                }
                true
            }
        }
    }

    /// A request for a new trajectory from state `s` (the process stamps the header).
    fn replan_request(&self, s: &VehicleState, reason: merlin_interfaces::ReplanReason, attempt: u32) -> Action {
        Action::Replan(ReplanRequest { header: Header::default(), pose: s.pose, phi: s.phi, plan_id: self.plan_id, reason, attempt })
    }

    /// A state (validated by the process).
    pub fn on_state(&mut self, s: VehicleState) {
        self.state = Some(s);
    }

    /// One control cycle at `now_ns`, `dt` [s] after the last: the drive command and what to
    /// publish and report.
    pub fn on_cycle(&mut self, now_ns: u64, dt: f64) -> (DriveCommand, Vec<Action>) {
        let command = |speed, steer| DriveCommand { header: Header::default(), speed, steer };
        let fresh = self.state.filter(|s| now_ns.saturating_sub(s.header.stamp_ns) as f64 * 1e-9 <= self.state_timeout);
        let Some(s) = fresh else {
            let actions = match self.state {
                Some(_) => vec![status(Level::Warn, TrackingStatus::OdometryStale, "odometry stale: stopped", false)],
                None => Vec::new(),
            };
            return (command(0.0, self.state.map_or(0.0, |s| s.phi)), actions);
        };
        if self.estop.is_some() {
            return (command(0.0, s.phi), Vec::new());
        }
        let mut actions = Vec::new();
        if self.guard_stops(&s, now_ns, dt, &mut actions) {
            self.runaway(&s, 0.0, dt, &mut actions);
            return (command(0.0, s.phi), actions);
        }
        let before = self.tracker.phase();
        let out = self.tracker.update(&Input { x: s.pose.x, y: s.pose.y, theta: s.pose.theta, phi: s.phi, dt });
        let e = out.errors;
        if out.replan {
            let (reason, attempt) = self.tracker.replan_request();
            actions.push(self.replan_request(&s, reason, attempt));
            let why =
                format!("stage 3 at point {}: {}; stopped, replan asked (request {attempt})", out.index, self.tracker.replan_reason());
            actions.push(status(Level::Warn, TrackingStatus::ReplanAsked, why, true));
        }
        if out.new_manoeuvre
            && let Some(m) = self.tracker.manoeuvre()
        {
            let why = format!(
                "stage 2: deviated (cross-track {:.2} m, heading {:.2} rad), manoeuvre of {:.2} m back to point {}",
                e.cross_track, e.heading, m.length, m.rejoin
            );
            actions.push(status(Level::Warn, TrackingStatus::Correcting, why, true));
        }
        if out.phase == Phase::Reached && before != Phase::Reached {
            let why = format!("goal reached: trajectory {} done at ({:.3}, {:.3}, {:.3})", self.plan_id, s.pose.x, s.pose.y, s.pose.theta);
            actions.push(status(Level::Ok, TrackingStatus::Reached, why, true));
        }
        if out.phase == Phase::Following && before != Phase::Following {
            actions.push(status(Level::Ok, TrackingStatus::Following, "following", false));
        }
        if self.runaway(&s, out.speed, dt, &mut actions) {
            return (command(0.0, s.phi), actions);
        }
        let counts = self.tracker.counts();
        actions.push(Action::Tracking(TrackingState {
            header: Header::default(),
            plan_id: self.plan_id,
            phase: phase_message(out.phase),
            stage: out.phase.stage(),
            cross_track: e.cross_track,
            heading: e.heading,
            along: e.along,
            index: out.index as u32,
            corrections: counts.corrections,
            replans: counts.replans,
        }));
        (command(out.speed, out.steer), actions)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scan_guard::ScanGuard;
    use crate::{TrackerConfig, Vehicle};
    use merlin_interfaces::{Frame, Pose2, TrajectoryHeader, TrajectoryPoint};

    fn node() -> TrackingNode {
        let robot = merlin_presets::robot(None).unwrap();
        let cfg: TrackerConfig = merlin_presets::node_table(None, "tracking", merlin_presets::TRACKING).unwrap();
        TrackingNode::new(Tracker::new(cfg, Vehicle::of(&robot)), 1.0, robot.max_steer, cfg.state_timeout)
    }

    fn straight(plan_id: u64) -> Trajectory {
        let points = (0..50).map(|i| TrajectoryPoint { t: i as f64 * 0.1, x: i as f64 * 0.05, v: 0.5, ..Default::default() }).collect();
        Trajectory { info: TrajectoryHeader { plan_id, ..Default::default() }, points }
    }

    fn at(stamp_ns: u64, x: f64, y: f64) -> VehicleState {
        VehicleState { header: Header { stamp_ns, seq: 0, frame: Frame::Map }, pose: Pose2 { x, y, theta: 0.0 }, v: 0.0, phi: 0.0 }
    }

    fn codes(a: &[Action]) -> Vec<TrackingStatus> {
        a.iter().filter_map(|a| if let Action::Status(r) = a { Some(r.code) } else { None }).collect()
    }

    const S: u64 = 1_000_000_000;

    #[test]
    fn a_trajectory_is_followed_a_hold_held_and_a_bad_one_refused() {
        let mut n = node();
        assert_eq!(codes(&n.on_trajectory(straight(1))), [TrackingStatus::Following]);
        n.on_state(at(S, 0.0, 0.0));
        let (cmd, _) = n.on_cycle(S, 0.02);
        assert!(cmd.speed > 0.0, "driving: {cmd:?}");
        let hold = Trajectory { info: TrajectoryHeader { plan_id: 2, hold: true, ..Default::default() }, points: Vec::new() };
        assert_eq!(codes(&n.on_trajectory(hold)), [TrackingStatus::Holding]);
        assert_eq!(n.on_cycle(S, 0.02).0.speed, 0.0, "a hold stands still");
        n.on_trajectory(straight(3));
        // an empty trajectory that is not a hold, and one over the speed limit: refused, holding
        let empty = Trajectory { info: TrajectoryHeader { plan_id: 4, ..Default::default() }, points: Vec::new() };
        assert_eq!(codes(&n.on_trajectory(empty)), [TrackingStatus::TrajectoryRejected]);
        assert_eq!(n.on_cycle(S, 0.02).0.speed, 0.0);
        n.on_trajectory(straight(5));
        let mut fast = straight(6);
        fast.points[3].v = 5.0;
        assert_eq!(codes(&n.on_trajectory(fast)), [TrackingStatus::TrajectoryRejected]);
        assert_eq!(n.on_cycle(S, 0.02).0.speed, 0.0, "the one before a refused trajectory is not followed either");
    }

    #[test]
    fn the_range_scan_stops_the_robot_before_what_the_map_lacks_and_it_goes_on_when_that_has_gone() {
        let robot = merlin_presets::robot(None).unwrap();
        let cfg: TrackerConfig = merlin_presets::node_table(None, "tracking", merlin_presets::TRACKING).unwrap();
        let mut n = node().guarded(ScanGuard::new(cfg.scan_guard, robot.footprint));
        n.on_trajectory(straight(1));
        let scan = |stamp_ns: u64| {
            let header = Header { stamp_ns, seq: 0, frame: Frame::BaseLink };
            merlin_interfaces::ScanHeader { header, angle_min: -0.05, angle_increment: 0.05, range_min: 0.05, range_max: 8.0 }
        };
        n.on_state(at(S, 0.0, 0.0));
        let (cmd, a) = n.on_cycle(S, 0.02);
        assert!(cmd.speed > 0.0 && codes(&a).contains(&TrackingStatus::ScanBlind), "no scan yet: on the map alone ({a:?})");
        // three beams end 0.8 m ahead: the front (0.375 m ahead of the axle) meets them within
        // the next second at 0.5 m/s
        let mut t = S + 20_000_000;
        n.on_state(at(t, 0.0, 0.0));
        n.on_scan(&scan(t), &[0.8; 3]);
        let (cmd, a) = n.on_cycle(t, 0.02);
        assert_eq!((cmd.speed, codes(&a)), (0.0, vec![TrackingStatus::ScanBlocked]), "{a:?}");
        // it has gone: stopped for clear_for more, then on
        let mut resumed = None;
        for i in 1..=40 {
            t += 20_000_000;
            n.on_state(at(t, 0.0, 0.0));
            n.on_scan(&scan(t), &[f32::INFINITY; 3]);
            let (cmd, a) = n.on_cycle(t, 0.02);
            if cmd.speed > 0.0 {
                assert!(codes(&a).contains(&TrackingStatus::Following), "{a:?}");
                resumed = Some(i);
                break;
            }
        }
        assert_eq!(resumed, Some(25), "after 0.5 s clear");
        // something 1.5 m ahead is beyond the next second and the least length (1 m): no stop
        n.on_scan(&scan(t), &[1.5; 3]);
        assert!(n.on_cycle(t, 0.02).0.speed > 0.0);
        // 1.2 m ahead is beyond this slow plan's next second (0.5 m), not beyond its first metre
        t += 20_000_000;
        n.on_state(at(t, 0.0, 0.0));
        n.on_scan(&scan(t), &[1.2; 3]);
        let (cmd, a) = n.on_cycle(t, 0.02);
        assert_eq!((cmd.speed, codes(&a)), (0.0, vec![TrackingStatus::ScanBlocked]), "{a:?}");
    }

    #[test]
    fn what_the_map_lacks_beside_the_way_slows_the_robot_and_a_wall_the_map_has_does_not() {
        use merlin_world::{Cell, CollisionChecker, OccupancyGrid, World};
        let robot = merlin_presets::robot(None).unwrap();
        let cfg: TrackerConfig = merlin_presets::node_table(None, "tracking", merlin_presets::TRACKING).unwrap();
        // 0.8 m/s along x
        let fast = || {
            let points = (0..60).map(|i| TrajectoryPoint { t: i as f64 * 0.1, x: i as f64 * 0.08, v: 0.8, ..Default::default() }).collect();
            Trajectory { info: TrajectoryHeader { plan_id: 1, ..Default::default() }, points }
        };
        // two beams end 1.2 m ahead, 0.4 m to the left: beside the body, in the slow corridor
        let scan = |stamp_ns: u64| {
            let header = Header { stamp_ns, seq: 0, frame: Frame::BaseLink };
            let a = (0.4f32).atan2(1.2);
            merlin_interfaces::ScanHeader { header, angle_min: a, angle_increment: 0.001, range_min: 0.05, range_max: 8.0 }
        };
        let r = 1.2f32.hypot(0.4);
        // a wall along y = 0.45 from x = 0.5 to 2 on a 4 x 2 m map at 5 cm
        let (w, h) = (80, 40);
        let cells = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f64 * 0.05 - 1.0, (i / w) as f64 * 0.05 - 1.0);
                if (0.4..0.5).contains(&y) && (0.5..2.0).contains(&x) { Cell::Occupied } else { Cell::Free }
            })
            .collect();
        let grid = OccupancyGrid::new(w, h, 0.05, [-1.0, -1.0], cells).unwrap();
        let walled = Arc::new(CollisionChecker::new(Arc::new(World::from_grid(grid, false).unwrap()), robot.footprint));
        for (map, slowed) in [(None, true), (Some(walled), false)] {
            let mut n = node().guarded(ScanGuard::new(cfg.scan_guard, robot.footprint));
            if let Some(m) = map {
                n.on_map(Ok(m));
            }
            n.on_trajectory(fast());
            let mut t = S;
            let (mut top, mut said) = (0.0f64, Vec::new());
            for _ in 0..50 {
                n.on_state(VehicleState { v: top, ..at(t, 0.0, 0.0) });
                n.on_scan(&scan(t), &[r, r]);
                let (cmd, a) = n.on_cycle(t, 0.02);
                top = top.max(cmd.speed);
                said.extend(codes(&a));
                t += 20_000_000;
            }
            assert!(!said.contains(&TrackingStatus::ScanBlocked), "not on the way: {said:?}");
            assert_eq!(said.contains(&TrackingStatus::ScanSlowed), slowed, "{said:?}");
            if slowed {
                assert!(top <= cfg.scan_guard.slow_speed + 1e-9, "capped: {top}");
            } else {
                assert!(top > 0.5, "the wall the map has: the plan's speed ({top})");
            }
        }
    }

    fn estop(engaged: bool, reason: &str) -> EStop {
        EStop { header: Header::default(), engaged, source: merlin_interfaces::text("estop"), reason: merlin_interfaces::text(reason) }
    }

    #[test]
    fn an_estop_holds_the_tracker_until_a_release_with_a_reason() {
        let mut n = node();
        n.on_trajectory(straight(1));
        n.on_state(at(S, 0.0, 0.0));
        assert!(n.on_cycle(S, 0.02).0.speed > 0.0);
        assert_eq!(codes(&n.on_estop(&estop(true, "test"))), [TrackingStatus::EStopHeld]);
        for i in 0..500u64 {
            let t = S + i * 20_000_000;
            n.on_state(at(t, 0.0, 0.0));
            let (cmd, a) = n.on_cycle(t, 0.02);
            assert_eq!(cmd.speed, 0.0, "cycle {i}");
            assert!(!a.iter().any(|a| matches!(a, Action::Replan(_))), "an e-stopped robot is not stuck (cycle {i})");
        }
        assert!(n.on_estop(&estop(false, "")).is_empty() && n.estopped(), "a release without a reason is no release");
        assert_eq!(codes(&n.on_estop(&estop(false, "clear"))), [TrackingStatus::Following]);
        n.on_state(at(11 * S, 0.0, 0.0));
        assert!(n.on_cycle(11 * S, 0.02).0.speed > 0.0, "following the same trajectory again");
    }

    #[test]
    fn a_runaway_robot_engages_the_estop() {
        // idle (commands of zero) and the robot moves at 0.5 m/s: after 1 s + 0.3 s, an e-stop
        let mut n = node();
        let mut engaged = None;
        for i in 0..200u64 {
            let t = S + i * 20_000_000;
            n.on_state(VehicleState { v: 0.5, ..at(t, i as f64 * 0.01, 0.0) });
            let (cmd, a) = n.on_cycle(t, 0.02);
            if let Some(e) = a.iter().find_map(|a| if let Action::EStop(e) = a { Some(*e) } else { None }) {
                engaged = Some((i, e, cmd, codes(&a)));
                break;
            }
        }
        let (i, e, cmd, said) = engaged.expect("an e-stop");
        assert!((62..=65).contains(&i), "after 1.3 s: cycle {i}");
        assert!(e.engaged && e.validate().is_ok() && e.reason.to_string().contains("while told to stop"), "{e:?}");
        assert_eq!((cmd.speed, said), (0.0, vec![TrackingStatus::EStopEngaged]));
        assert!(n.estopped());
        // an operator driving is no runaway
        let mut n = node();
        for i in 0..200u64 {
            let t = S + i * 20_000_000;
            n.on_teleop();
            n.on_state(VehicleState { v: 0.5, ..at(t, i as f64 * 0.01, 0.0) });
            assert!(!n.on_cycle(t, 0.02).1.iter().any(|a| matches!(a, Action::EStop(_))), "teleop: cycle {i}");
        }
        // faster than any trajectory may go: 0.3 s
        let mut n = node();
        n.on_trajectory(straight(1));
        let first = (0..100u64).find(|i| {
            let t = S + i * 20_000_000;
            n.on_state(VehicleState { v: 1.5, ..at(t, 0.0, 0.0) });
            n.on_cycle(t, 0.02).1.iter().any(|a| matches!(a, Action::EStop(_)))
        });
        assert!(matches!(first, Some(14..=16)), "{first:?}");
    }

    #[test]
    fn stale_odometry_stops_the_robot() {
        let mut n = node();
        n.on_trajectory(straight(1));
        n.on_state(at(S, 0.0, 0.0));
        assert!(n.on_cycle(S, 0.02).0.speed > 0.0);
        let (cmd, a) = n.on_cycle(S + 2 * S, 0.02);
        assert_eq!((cmd.speed, codes(&a)), (0.0, vec![TrackingStatus::OdometryStale]));
    }

    #[test]
    fn a_robot_told_to_drive_that_does_not_move_is_stuck_and_asks_for_a_replan() {
        let mut n = node();
        n.on_trajectory(straight(3));
        // on the path, commanded forward, and never moving (a wheel against something unseen)
        let mut asked = None;
        for i in 0..200u64 {
            let t = S + i * 20_000_000;
            n.on_state(at(t, 0.0, 0.0));
            let (cmd, a) = n.on_cycle(t, 0.02);
            if let Some(r) = a.iter().find_map(|a| if let Action::Replan(r) = a { Some(*r) } else { None }) {
                asked = Some((i, r, cmd));
                break;
            }
        }
        let (i, r, cmd) = asked.expect("a replan request");
        assert_eq!((r.reason, cmd.speed), (merlin_interfaces::ReplanReason::Stuck, 0.0), "stopped, and why");
        assert!((99..=102).contains(&i), "after the 2 s of stuck_after: cycle {i}");
        // one that moves is not stuck
        let mut n = node();
        n.on_trajectory(straight(4));
        for i in 0..200u64 {
            let t = S + i * 20_000_000;
            n.on_state(at(t, (i as f64 * 0.01).min(2.3), 0.0));
            let (_, a) = n.on_cycle(t, 0.02);
            assert!(!a.iter().any(|a| matches!(a, Action::Replan(_))), "moving: not stuck (cycle {i})");
        }
    }

    #[test]
    fn a_deviation_without_a_manoeuvre_asks_for_a_replan_with_its_reason_and_again() {
        let mut n = node();
        n.on_trajectory(straight(7));
        // far off the path, and no map: no manoeuvre can be checked, so stage 3
        n.on_state(at(S, 0.5, 1.0));
        let (cmd, a) = n.on_cycle(S, 0.02);
        assert_eq!(cmd.speed, 0.0);
        let r = a.iter().find_map(|a| if let Action::Replan(r) = a { Some(*r) } else { None }).expect("a request");
        assert_eq!((r.plan_id, r.attempt, r.reason, r.pose.y), (7, 1, merlin_interfaces::ReplanReason::NoManoeuvre, 1.0));
        assert!(codes(&a).contains(&TrackingStatus::ReplanAsked));
        // no answer: asked again after the retry period, numbered
        let mut again = None;
        for i in 1..400 {
            let (_, a) = n.on_cycle(S + i * 20_000_000, 0.02);
            if let Some(r) = a.iter().find_map(|a| if let Action::Replan(r) = a { Some(*r) } else { None }) {
                again = Some(r);
                break;
            }
            n.on_state(at(S + i * 20_000_000, 0.5, 1.0));
        }
        assert_eq!(again.expect("asked again").attempt, 2);
    }
}
