//! `merlin run`'s judge, as an event handler without I/O: it hears the graph's statuses and
//! trajectories and the simulation's ground truth, counts plans, replans, manoeuvres and
//! collisions (the true footprint, without margin, touching the true world), and judges the end:
//! reached when the tracker says so at the end of a way to the goal (not of a recovery manoeuvre)
//! and the true pose lies in the goal region without a collision; failed when planning gives up on
//! the run's own goal. Each recovery behaviour planning ran is counted by name.

use merlin_interfaces::{Goal, PlanningStatus, Status, TrackingStatus, Trajectory, VehicleState};
use merlin_world::movers::{FIRST_MOTION_SPEED, footprint_touches_disc};
use merlin_world::{CollisionChecker, Mover};

/// What the run comes to so far.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Still going.
    Going,
    /// The tracker stopped at the goal: judge by the truth ([`Judge::judge`]).
    TrackerReached,
    /// Planning gave up on the goal.
    Failed(String),
}

/// The run's counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Counts {
    /// Trajectories published (holds not counted).
    pub plans: u64,
    /// Replans planning started (map changed, tracker asked).
    pub replans: u64,
    /// Correction manoeuvres the tracker started (stage 2).
    pub corrections: u64,
    /// Replans the tracker asked for (stage 3).
    pub tracker_replans: u64,
    /// Times the true footprint came to touch an obstacle.
    pub collisions: u64,
    /// Recovery behaviours planning ran, by name.
    pub recoveries: Recoveries,
}

/// Recovery behaviours of the planning node, counted by name.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Recoveries {
    /// Searches again without the guide.
    pub unguided: u64,
    /// Mapping asked to forget its findings.
    pub clear: u64,
    /// Waits.
    pub wait: u64,
    /// Back-ups along the path driven (manoeuvres published).
    pub back_up: u64,
    /// Turn searches (each may publish a manoeuvre).
    pub turn: u64,
    /// Searches again without the extra margin, slowly.
    pub squeeze: u64,
    /// Steps skipped (cannot run where the robot stood).
    pub skipped: u64,
}

/// The judge of one run.
pub struct Judge {
    truth: CollisionChecker,
    /// The goal comes from elsewhere: a refused one is waited past.
    remote_goal: bool,
    /// The counters.
    pub counts: Counts,
    in_collision: bool,
    last_truth: Option<VehicleState>,
    /// The newest trajectory is a recovery manoeuvre: the tracker's "reached" is its end.
    manoeuvring: bool,
    /// The true world's discs that walk about, and the stamp of the first true state in motion
    /// (their clock starts there, as the simulator's does).
    movers: Vec<Mover>,
    first_moved_ns: Option<u64>,
}

/// The end of a run, judged by the truth.
#[derive(Debug, Clone, PartialEq)]
pub struct Judgement {
    /// In the goal region, no collision.
    pub reached: bool,
    /// Distance of the true position from the goal [m].
    pub a_s: f64,
    /// |heading error| [rad].
    pub heading_error: f64,
    /// Why, for a person.
    pub reason: String,
}

impl Judge {
    /// A judge against `truth` (the real footprint in the true world).
    pub fn new(truth: CollisionChecker, remote_goal: bool) -> Self {
        Self {
            truth,
            remote_goal,
            counts: Counts::default(),
            in_collision: false,
            last_truth: None,
            manoeuvring: false,
            movers: Vec::new(),
            first_moved_ns: None,
        }
    }

    /// The same judge in a world where `movers` walk about: touching one counts as a collision.
    pub fn with_movers(mut self, movers: Vec<Mover>) -> Self {
        self.movers = movers;
        self
    }

    /// Where the movers are at the true state stamped `stamp_ns`: (centre, radius).
    pub fn movers_at(&self, stamp_ns: u64) -> Vec<([f64; 2], f64)> {
        let t = self.first_moved_ns.map_or(0.0, |t0| stamp_ns.saturating_sub(t0) as f64 * 1e-9);
        self.movers.iter().map(|m| (m.at(t), m.radius)).collect()
    }

    /// A status of the graph.
    pub fn on_status(&mut self, s: &Status) -> Verdict {
        if let Some(t) = s.code_of::<TrackingStatus>() {
            match t {
                TrackingStatus::Reached if !self.manoeuvring => return Verdict::TrackerReached,
                TrackingStatus::Correcting => self.counts.corrections += 1,
                TrackingStatus::ReplanAsked => self.counts.tracker_replans += 1,
                _ => {}
            }
        }
        match s.code_of::<PlanningStatus>() {
            Some(PlanningStatus::ReplanMapChanged | PlanningStatus::ReplanAsked) => self.counts.replans += 1,
            Some(PlanningStatus::RecoverUnguided) => self.counts.recoveries.unguided += 1,
            Some(PlanningStatus::RecoverClear) => self.counts.recoveries.clear += 1,
            Some(PlanningStatus::RecoverWait) => self.counts.recoveries.wait += 1,
            Some(PlanningStatus::RecoverBackUp) => self.counts.recoveries.back_up += 1,
            Some(PlanningStatus::RecoverTurn) => self.counts.recoveries.turn += 1,
            Some(PlanningStatus::RecoverSqueeze) => self.counts.recoveries.squeeze += 1,
            Some(PlanningStatus::RecoverySkipped) => self.counts.recoveries.skipped += 1,
            // a goal from elsewhere that planning refused: wait for the next one
            Some(PlanningStatus::GoalRejected | PlanningStatus::NoSolution) if !self.remote_goal => {
                return Verdict::Failed(format!("planning: {}", s.reason));
            }
            _ => {}
        }
        Verdict::Going
    }

    /// A trajectory of planning.
    pub fn on_trajectory(&mut self, t: &Trajectory) {
        self.manoeuvring = t.info.recovery;
        if !t.info.hold && !t.info.recovery {
            self.counts.plans += 1;
        }
    }

    /// A true state: `true` when the robot has just come to touch an obstacle.
    pub fn on_truth(&mut self, s: VehicleState) -> bool {
        if self.first_moved_ns.is_none() && s.v.abs() > FIRST_MOTION_SPEED {
            self.first_moved_ns = Some(s.header.stamp_ns);
        }
        let (x, y, th) = (s.pose.x, s.pose.y, s.pose.theta);
        let fp = self.truth.footprint();
        let hit = !self.truth.is_valid(x, y, th)
            || self.movers_at(s.header.stamp_ns).iter().any(|&(c, r)| footprint_touches_disc(fp, x, y, th, c, r));
        let new = hit && !self.in_collision;
        if new {
            self.counts.collisions += 1;
        }
        self.in_collision = hit;
        self.last_truth = Some(s);
        new
    }

    /// The newest true state.
    pub fn last_truth(&self) -> Option<VehicleState> {
        self.last_truth
    }

    /// The end, by the newest true state against `goal`; `None` without any true state.
    pub fn judge(&self, goal: &Goal) -> Option<Judgement> {
        let s = self.last_truth?;
        let a_s = (s.pose.x - goal.pose.x).hypot(s.pose.y - goal.pose.y);
        let heading_error = merlin_planner::state::wrap_angle(s.pose.theta - goal.pose.theta).abs();
        let collisions = self.counts.collisions;
        let reached = a_s <= goal.pos_tol && (goal.heading_free || heading_error <= goal.yaw_tol) && collisions == 0;
        let reason = if reached {
            "goal reached".to_string()
        } else {
            format!(
                "tracking stopped outside the goal region (A_S {a_s:.3} m, heading error {heading_error:.3} rad, {collisions} collisions)"
            )
        };
        Some(Judgement { reached, a_s, heading_error, reason })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use merlin_interfaces::{Header, Level, Pose2, StatusCode, TrajectoryHeader, text};
    use merlin_world::{Bounds, Footprint, Obstacle, Scene, World};
    use std::sync::Arc;

    fn judge(remote_goal: bool) -> Judge {
        let scene = Scene {
            bounds: Bounds { xmin: 0.0, xmax: 10.0, ymin: 0.0, ymax: 10.0 },
            obstacles: vec![Obstacle::Rect { cx: 5.0, cy: 5.0, w: 1.0, h: 1.0, angle: 0.0 }],
        };
        let world = World::from_scene(&scene, Some(0.05)).unwrap();
        Judge::new(CollisionChecker::new(Arc::new(world), Footprint::Disc { radius: 0.2 }), remote_goal)
    }

    fn status<C: StatusCode>(node: &str, code: C) -> Status {
        Status { header: Header::default(), node: text(node), level: Level::Ok, code: code.code(), reason: text("why") }
    }

    fn at(x: f64, y: f64) -> VehicleState {
        VehicleState { pose: Pose2 { x, y, theta: 0.1 }, ..Default::default() }
    }

    #[test]
    fn statuses_are_read_by_node_and_code() {
        let mut j = judge(false);
        assert_eq!(j.on_status(&status("tracking", TrackingStatus::Reached)), Verdict::TrackerReached);
        // planning's code 2 (published) is not the tracker's 2 (reached)
        assert_eq!(j.on_status(&status("planning", PlanningStatus::Published)), Verdict::Going);
        j.on_status(&status("tracking", TrackingStatus::Correcting));
        j.on_status(&status("tracking", TrackingStatus::ReplanAsked));
        j.on_status(&status("planning", PlanningStatus::ReplanAsked));
        j.on_status(&status("planning", PlanningStatus::ReplanMapChanged));
        j.on_status(&status("planning", PlanningStatus::RecoverUnguided));
        assert_eq!((j.counts.corrections, j.counts.tracker_replans, j.counts.replans), (1, 1, 2));
        assert_eq!(j.counts.recoveries.unguided, 1);
        assert!(matches!(j.on_status(&status("planning", PlanningStatus::NoSolution)), Verdict::Failed(_)));
        assert!(matches!(j.on_status(&status("planning", PlanningStatus::GoalRejected)), Verdict::Failed(_)));
        let mut remote = judge(true);
        assert_eq!(remote.on_status(&status("planning", PlanningStatus::GoalRejected)), Verdict::Going, "the next goal may do");
    }

    #[test]
    fn the_end_of_a_recovery_manoeuvre_is_not_the_goal() {
        let mut j = judge(false);
        let info = TrajectoryHeader { recovery: true, ..Default::default() };
        j.on_trajectory(&Trajectory { info, points: vec![Default::default()] });
        assert_eq!(j.on_status(&status("tracking", TrackingStatus::Reached)), Verdict::Going, "the back-up's end");
        assert_eq!(j.counts.plans, 0, "a manoeuvre is no plan");
        j.on_trajectory(&Trajectory { info: TrajectoryHeader::default(), points: vec![Default::default()] });
        assert_eq!(j.on_status(&status("tracking", TrackingStatus::Reached)), Verdict::TrackerReached);
    }

    #[test]
    fn holds_are_not_plans_and_a_collision_counts_once_per_contact() {
        let mut j = judge(false);
        j.on_trajectory(&Trajectory { info: TrajectoryHeader { hold: true, ..Default::default() }, points: Vec::new() });
        assert_eq!(j.counts.plans, 0);
        assert!(!j.on_truth(at(2.0, 2.0)));
        assert!(j.on_truth(at(4.5, 5.0)), "touching the box");
        assert!(!j.on_truth(at(4.6, 5.0)), "still touching: the same collision");
        j.on_truth(at(2.0, 5.0));
        assert!(j.on_truth(at(4.4, 5.0)), "a second contact");
        assert_eq!(j.counts.collisions, 2);
    }

    #[test]
    fn a_mover_counts_from_the_robots_first_motion_and_touching_it_is_a_collision() {
        // a disc walking from (2, 4) to (2, 0) at 1 m/s, 1 s after the robot first moves
        let walker = Mover { radius: 0.3, speed: 1.0, path: vec![[2.0, 4.0], [2.0, 0.0]], start: 1.0, repeat: false };
        let mut j = judge(false).with_movers(vec![walker]);
        let s = 1_000_000_000u64;
        let truth = |stamp_ns: u64, v: f64| VehicleState { header: Header { stamp_ns, ..Header::default() }, v, ..at(2.0, 2.0) };
        assert!(!j.on_truth(truth(10 * s, 0.0)), "standing: the disc waits at (2, 4)");
        assert!(!j.on_truth(truth(20 * s, 0.0)), "still waiting: the clock has not started");
        assert!(!j.on_truth(truth(30 * s, 0.5)), "the robot moves: the clock starts");
        assert!(!j.on_truth(truth(31 * s, 0.5)), "1.5 m away");
        assert!(j.on_truth(truth(32 * s + 6 * s / 10, 0.5)), "at (2, 2.4): 0.4 m from the robot's centre, touching");
        assert!(!j.on_truth(truth(35 * s, 0.5)), "gone by");
        assert_eq!(j.counts.collisions, 1);
    }

    #[test]
    fn the_end_is_judged_by_the_truth() {
        let goal =
            Goal { header: Header::default(), pose: Pose2 { x: 8.0, y: 8.0, theta: 0.0 }, pos_tol: 0.5, yaw_tol: 0.2, heading_free: false };
        let mut j = judge(false);
        assert!(j.judge(&goal).is_none(), "no truth yet");
        j.on_truth(at(8.3, 8.0));
        let v = j.judge(&goal).unwrap();
        assert!(v.reached && (v.a_s - 0.3).abs() < 1e-9, "{v:?}");
        j.on_truth(at(8.0, 8.6));
        assert!(!j.judge(&goal).unwrap().reached, "0.6 m off");
        j.on_truth(at(8.0, 8.0));
        assert!(!j.judge(&Goal { yaw_tol: 0.05, ..goal }).unwrap().reached, "heading 0.1 rad off");
        assert!(j.judge(&Goal { yaw_tol: 0.05, heading_free: true, ..goal }).unwrap().reached, "any heading");
        j.on_truth(at(4.5, 5.0));
        j.on_truth(at(8.0, 8.0));
        assert!(!j.judge(&goal).unwrap().reached, "a collision on the way fails the run");
    }
}
