//! The planning node's decisions, as an event handler without I/O: the process hands it every
//! message (`on_map`, `on_state`, `on_goal`, `on_replan`), asks it once per cycle what to start
//! (`on_tick`), and gives it each finished search (`on_search_done`); it answers with
//! [`Action`]s for the process to carry out (publish, report, search on a worker thread).
//!
//! The decisions it owns: which map and which state a plan starts from (by stamp, so a replay
//! reproduces it), a goal that supersedes a running search, a map change that makes the rest of
//! the trajectory collide (a hold first, then a replan from where the robot stands), the
//! tracker's request, a start or goal within the safety margin (relieved: planned out of or into
//! with the real footprint, the margin growing back over `relief_length`), the recovery
//! behaviours when a search fails (node/recover.rs, crate::recovery), the seed of each search (the
//! first seed plus the searches before it), giving up.

use std::collections::VecDeque;

use merlin_interfaces::{
    ClearRequest, Goal, Grid, Level, PlanningStatus, ReplanRequest, Report, Trajectory, TrajectoryHeader, VehicleState,
};
use merlin_planner::{Failure, PlanOutcome, Planner, PlannerConfig, Problem, Robot, State};
use merlin_world::CollisionChecker;

use crate::recovery::{DrivenPath, RecoveryConfig};
use crate::{STANDING_SPEED, first_collision, goal_of, progress, start_state, to_points};

mod recover;

/// Maps kept to choose a plan's map from by stamp.
const MAPS_KEPT: usize = 8;

/// States kept to choose a plan's start from by stamp [ns].
const STATE_HISTORY_NS: u64 = 4_000_000_000;

/// A goal stamped further ahead of the newest state than this [ns] (another machine's clock) is
/// treated as stamped now.
const CLOCK_SKEW_NS: u64 = 500_000_000;

/// How long a start whose real footprint collides waits for a map update that clears it, on
/// the state's clock [ns].
const BLOCKED_WAIT_NS: u64 = 2_000_000_000;

/// The node's settings, checked by the process.
#[derive(Debug, Clone)]
pub struct Settings {
    /// The robot the plans are for (steering reserve and extra margin applied).
    pub robot: Robot,
    /// The planner's settings.
    pub planner: PlannerConfig,
    /// The first plan's seed.
    pub seed: u64,
    /// Unknown map cells are free.
    pub unknown_free: bool,
    /// A start or goal within the margin is relieved over this many metres about it.
    pub relief_length: f64,
    /// Plans end within this fraction of the goal's tolerances.
    pub goal_margin: f64,
    /// The part of the robot's safety margin [m] that is the process's own (`--extra-margin`),
    /// dropped by the squeeze recovery.
    pub extra_margin: f64,
    /// What to try when a search fails, before the goal is given up.
    pub recovery: RecoveryConfig,
}

impl Settings {
    /// The safety margin [m] the squeeze recovery keeps: the robot's own, without the extra.
    pub fn squeeze_margin(&self) -> f64 {
        (self.robot.safety_margin - self.extra_margin).max(0.0)
    }
}

/// What the process must do.
#[derive(Debug)]
pub enum Action {
    /// Report a status.
    Status(Report<PlanningStatus>),
    /// Publish this trajectory (its header's stamp is the process's to set); a hold has no points.
    Publish(Trajectory),
    /// Run this search on a worker thread and hand its outcome to [`PlanningNode::on_search_done`].
    Search(Box<Search>),
    /// Publish this request to mapping (a recovery; its header's stamp is the process's to set).
    Clear(ClearRequest),
}

/// A search to run.
#[derive(Debug)]
pub struct Search {
    /// The planner (its map, robot and settings for this attempt).
    pub planner: Planner,
    /// From where to where.
    pub problem: Problem,
    /// The seed.
    pub seed: u64,
    /// Its plan id: the trajectory it makes gets this id.
    pub plan_id: u64,
}

/// Why a plan is wanted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Why {
    /// A goal arrived.
    Goal,
    /// The map changed under the trajectory.
    MapChanged,
    /// The tracker asked.
    TrackerAsked,
}

/// What a search is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum JobKind {
    /// The way to the goal.
    Plan,
    /// A recovery's turn manoeuvre.
    Turn,
}

/// Waiting for a map other than the one stamped `map_ns`, or for the state clock to reach
/// `until_ns`, whichever comes first.
#[derive(Debug, Clone, Copy, PartialEq)]
struct MapWait {
    map_ns: u64,
    until_ns: u64,
}

impl MapWait {
    /// Still waiting, with the newest map stamped `newest_map` and the state clock at `now`.
    fn pending(&self, newest_map: u64, now: u64) -> bool {
        newest_map == self.map_ns && now < self.until_ns
    }
}

/// A recovery under way: what the next search waits for.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Recovering {
    /// Nothing: the next search is unguided, with twice the time.
    Unguided,
    /// Nothing: the next search is without the extra margin, slowly.
    Squeeze,
    /// Mapping's cleared map.
    Clear(MapWait),
    /// The state clock at `until_ns`.
    Wait { until_ns: u64 },
    /// The robot standing at the end of the manoeuvre (the current trajectory), or the state
    /// clock at `until_ns`.
    Manoeuvre { until_ns: u64 },
}

/// The search that runs.
#[derive(Debug, Clone)]
struct Job {
    kind: JobKind,
    goal: Goal,
    seed: u64,
    why: Why,
    trigger_ns: u64,
    start: VehicleState,
    /// The checker the search used (with its relief zones), for the result on a newer map.
    checker: CollisionChecker,
}

/// The planning node's state.
pub struct PlanningNode {
    s: Settings,
    /// The planner on each of the last maps, by the map's stamp (newest last).
    planners: VecDeque<(u64, Planner)>,
    states: VecDeque<VehicleState>,
    goal: Option<Goal>,
    wanted: Option<(Why, u64)>,
    /// A retry starts where the failed search did (by then its state may have left the history).
    retry_from: Option<VehicleState>,
    job: Option<Job>,
    /// The next recovery step (an index into the settings' steps).
    step: usize,
    /// Where the robot stood at the failure that began the sequence (x, y) [m].
    sequence_at: Option<(f64, f64)>,
    /// Recoveries this goal has used.
    used: usize,
    /// Where the tracker last asked for a replan because the scan blocked the way (x, y), and
    /// how many such asks came from there in a row.
    blocked_asks: Option<((f64, f64), u32)>,
    recovering: Option<Recovering>,
    /// The last search's failure, for the reason a goal is given up.
    failure: String,
    /// The path driven, for backing up along.
    driven: DrivenPath,
    /// The robot moved since the current manoeuvre was published.
    moved: bool,
    plan_id: u64,
    current: Option<Trajectory>,
    /// The checker the current trajectory was planned with (footprint and relief zones): a new
    /// map is checked with the same.
    current_checker: Option<CollisionChecker>,
    /// The robot's place on the current trajectory.
    at: usize,
    /// A start whose real footprint collides waits for a newer map, until the deadline.
    blocked: Option<MapWait>,
}

fn status(level: Level, code: PlanningStatus, reason: impl Into<String>, always: bool) -> Action {
    Action::Status(if always { Report::always(level, code, reason) } else { Report::new(level, code, reason) })
}

/// The same goal region (a goal sent again has a new header, not a new meaning).
fn same_goal(a: &Goal, b: &Goal) -> bool {
    a.pose == b.pose && a.pos_tol == b.pos_tol && a.yaw_tol == b.yaw_tol && a.heading_free == b.heading_free
}

impl PlanningNode {
    /// A node without map, state or goal.
    pub fn new(s: Settings) -> Self {
        Self {
            s,
            planners: VecDeque::new(),
            states: VecDeque::new(),
            goal: None,
            wanted: None,
            retry_from: None,
            job: None,
            step: 0,
            sequence_at: None,
            used: 0,
            blocked_asks: None,
            recovering: None,
            failure: String::new(),
            driven: DrivenPath::default(),
            moved: false,
            plan_id: 0,
            current: None,
            current_checker: None,
            at: 0,
            blocked: None,
        }
    }

    /// The status to start with.
    pub fn on_start(&self) -> Vec<Action> {
        vec![status(Level::Warn, PlanningStatus::Waiting, "waiting for the map and odometry", false)]
    }

    /// Whether a search runs.
    pub fn searching(&self) -> bool {
        self.job.is_some()
    }

    /// The planner on the newest map.
    pub fn newest_planner(&self) -> Option<&Planner> {
        self.planners.back().map(|(_, p)| p)
    }

    fn hold(&self) -> Trajectory {
        let goal = self.goal.map(|g| g.pose).unwrap_or_default();
        Trajectory { info: TrajectoryHeader { plan_id: self.plan_id, goal, hold: true, ..Default::default() }, points: Vec::new() }
    }

    fn want(&mut self, why: Why, trigger_ns: u64) {
        self.wanted = Some((why, trigger_ns));
        self.retry_from = None;
        self.blocked = None;
        // a new reason to plan ends a recovery under way; a new goal starts the sequence again
        self.recovering = None;
        if why == Why::Goal {
            self.step = 0;
            self.used = 0;
            self.blocked_asks = None;
        }
    }

    /// A map (or map update): a new world; when the rest of the trajectory now collides, a hold
    /// and a replan.
    pub fn on_map(&mut self, g: &Grid) -> Vec<Action> {
        let built = merlin_mapping::checker_from_message(g, !self.s.unknown_free, self.s.robot.collision_footprint())
            .and_then(|c| Planner::new(self.s.robot.clone(), self.s.planner.clone(), c).map_err(|e| e.to_string()));
        let p = match built {
            Ok(p) => p,
            Err(e) => return vec![status(Level::Warn, PlanningStatus::MapRejected, format!("map rejected: {e}"), true)],
        };
        let mut out = Vec::new();
        if let (Some(t), Some(c)) = (&self.current, &self.current_checker)
            && let Some(i) = first_collision(&c.on_world(p.checker().world().clone()), &t.points, self.at)
        {
            let (x, y) = (t.points[i].x, t.points[i].y);
            out.push(status(
                Level::Warn,
                PlanningStatus::ReplanMapChanged,
                format!("map changed: trajectory {} collides at ({x:.2}, {y:.2}); replanning", self.plan_id),
                true,
            ));
            self.plan_id += 1;
            out.push(Action::Publish(self.hold()));
            self.current = None;
            self.want(Why::MapChanged, g.info.header.stamp_ns);
        }
        self.planners.push_back((g.info.header.stamp_ns, p));
        if self.planners.len() > MAPS_KEPT {
            self.planners.pop_front();
        }
        out
    }

    /// A state (odometry): kept by stamp for the starts of plans; the robot's place on the
    /// trajectory follows it. The process has validated it.
    pub fn on_state(&mut self, s: VehicleState) {
        if let Some(t) = &self.current {
            self.at = progress(&t.points, self.at, s.pose.x, s.pose.y);
        }
        self.moved |= s.v.abs() > 0.05;
        self.driven.on_state(&s);
        self.states.push_back(s);
        let newest = s.header.stamp_ns;
        while self.states.front().is_some_and(|o| o.header.stamp_ns + STATE_HISTORY_NS < newest) {
            self.states.pop_front();
        }
    }

    fn newest_ns(&self) -> u64 {
        self.states.back().map_or(0, |s| s.header.stamp_ns)
    }

    /// A goal (validated by the process): it replaces any other, and is planned from the first
    /// state stamped at or after it.
    pub fn on_goal(&mut self, g: Goal) -> Vec<Action> {
        let mut out = vec![status(
            Level::Ok,
            PlanningStatus::GoalAccepted,
            format!("goal ({:.2}, {:.2}, {:.2}) received", g.pose.x, g.pose.y, g.pose.theta),
            true,
        )];
        self.goal = Some(g);
        let mut trigger = g.header.stamp_ns;
        let newest = self.newest_ns();
        if newest > 0 && trigger > newest + CLOCK_SKEW_NS {
            out.push(status(
                Level::Warn,
                PlanningStatus::GoalAheadOfClock,
                "goal stamped ahead of the robot's clock: planning from the newest state",
                true,
            ));
            trigger = newest;
        }
        self.want(Why::Goal, trigger);
        out
    }

    /// The tracker asks for a new trajectory from where the robot stands (validated by the
    /// process); without a goal there is nothing to plan.
    pub fn on_replan(&mut self, r: ReplanRequest) -> Vec<Action> {
        if self.goal.is_none() {
            return Vec::new();
        }
        self.want(Why::TrackerAsked, r.header.stamp_ns);
        self.current = None;
        let asked = status(
            Level::Warn,
            PlanningStatus::ReplanAsked,
            format!(
                "tracker asks for a replan at ({:.2}, {:.2}): {:?}, request {} for trajectory {}",
                r.pose.x, r.pose.y, r.reason, r.attempt, r.plan_id
            ),
            true,
        );
        // stuck against something unseen: the same way would be planned again; back up first
        let backed_up = match r.reason {
            merlin_interfaces::ReplanReason::Stuck => self.back_up_stuck("the tracker is stuck"),
            merlin_interfaces::ReplanReason::Blocked => self.blocked_again(&r),
            _ => None,
        };
        std::iter::once(asked).chain(backed_up.into_iter().flatten()).collect()
    }

    /// Once per cycle: starts the search that is wanted when the map and the state it needs are
    /// there (for a replan, a standing state), and no search runs.
    pub fn on_tick(&mut self) -> Vec<Action> {
        let (Some((why, trigger_ns)), Some(g), None) = (self.wanted, self.goal, &self.job) else {
            return Vec::new();
        };
        if self.planners.is_empty() || self.states.is_empty() {
            return vec![status(Level::Warn, PlanningStatus::Waiting, "waiting for the map and odometry", false)];
        }
        let newest_map = self.planners.back().map_or(0, |(t, _)| *t);
        if self.blocked.is_some_and(|w| w.pending(newest_map, self.newest_ns())) || self.recovery_pending(newest_map) {
            return Vec::new();
        }
        // a blocked start, and one after a recovery, is taken from the newest state (standing)
        // on the newest map
        let fresh = self.blocked.is_some() || self.recovering.is_some_and(|r| !matches!(r, Recovering::Unguided | Recovering::Squeeze));
        let s = if fresh {
            self.states.back().copied().filter(|s| s.v.abs() < STANDING_SPEED)
        } else {
            self.retry_from.or_else(|| start_state(&self.states, trigger_ns, why != Why::Goal))
        };
        let Some(s) = s else {
            return Vec::new();
        };
        let by_stamp = self.planners.iter().rev().find(|(t, _)| *t <= s.header.stamp_ns).or(self.planners.front());
        let Some((map_ns, p)) = (if fresh { self.planners.back() } else { by_stamp }) else {
            return Vec::new();
        };
        let (map_ns, p) = (*map_ns, p.clone());
        // the squeeze recovery: the same world, the robot with its own margin only, slowly
        let squeeze = self.recovering == Some(Recovering::Squeeze);
        let p = if squeeze { squeezed(&p, &self.s).unwrap_or(p) } else { p };
        let mut out = Vec::new();
        let mut target = goal_of(&g);
        target.pos_tol *= self.s.goal_margin;
        target.yaw_tol = target.yaw_tol.map(|t| t * self.s.goal_margin);
        // the servo may stand beyond the planner's steering range (the tracker's reserve)
        let phi = s.phi.clamp(-self.s.robot.max_steer, self.s.robot.max_steer);
        let problem = Problem { start: State::new(s.pose.x, s.pose.y, s.pose.theta, phi), goal: target };
        let relieved = match p.relieved(&problem, self.s.relief_length) {
            Ok(r) => r,
            // the robot stands there, so its real footprint is free in the world: what the map
            // holds there is a finding fused at a noisy pose (mapping clears its findings under
            // the robot) or the map's or the pose's mistake; a newer map may clear it
            Err(f @ Failure::StartInCollision(..)) => {
                let now = self.newest_ns();
                return match self.blocked {
                    Some(w) if now >= w.until_ns => {
                        self.blocked = None;
                        self.reject(out, f)
                    }
                    Some(w) => {
                        self.blocked = Some(MapWait { map_ns: newest_map, ..w });
                        out
                    }
                    None => {
                        self.blocked = Some(MapWait { map_ns: newest_map, until_ns: now + BLOCKED_WAIT_NS });
                        let reason = format!(
                            "{f}, with the robot's real footprint: waiting up to {} s for a map update that clears it",
                            BLOCKED_WAIT_NS / 1_000_000_000
                        );
                        out.push(status(Level::Warn, PlanningStatus::StartBlocked, reason, true));
                        out
                    }
                };
            }
            Err(f) => return self.reject(out, f),
        };
        self.blocked = None;
        let full = p.robot().safety_margin;
        if let Some(m) = relieved.start_margin {
            let reason = format!(
                "the start lies within the safety margin (free with {m:.3} of {full:.3} m): planned out of it, the margin growing back over {:.1} m",
                self.s.relief_length
            );
            out.push(status(Level::Warn, PlanningStatus::StartInMargin, reason, true));
        }
        if let Some(m) = relieved.goal_margin {
            let reason = format!(
                "the goal lies within the safety margin (free with {m:.3} of {full:.3} m): planned into it, the margin shrinking over the last {:.1} m",
                self.s.relief_length
            );
            out.push(status(Level::Warn, PlanningStatus::GoalInMargin, reason, true));
        }
        let p = relieved.planner;
        let seed = self.s.seed + self.plan_id;
        // the unguided recovery searches without the geodesic guide (whose corridor may run
        // through a passage too narrow to drive) and with twice the time
        let retry = self.recovering == Some(Recovering::Unguided);
        let planner = if retry { unguided(&p).unwrap_or(p) } else { p };
        let how = match (retry, squeeze) {
            (true, _) => ", unguided, twice the time".to_string(),
            (_, true) => format!(", margin {:.3} m, at most {} m/s", planner.robot().safety_margin, planner.robot().v_max),
            _ => String::new(),
        };
        out.push(status(
            Level::Ok,
            PlanningStatus::Planning,
            format!("planning (seed {seed}{how}; start stamped {}, map stamped {map_ns})", s.header.stamp_ns),
            false,
        ));
        let checker = planner.checker().clone();
        self.job = Some(Job { kind: JobKind::Plan, goal: g, seed, why, trigger_ns, start: s, checker });
        self.wanted = None;
        self.retry_from = None;
        self.recovering = None;
        out.push(Action::Search(Box::new(Search { planner, problem, seed, plan_id: self.plan_id + 1 })));
        out
    }

    fn reject(&mut self, mut out: Vec<Action>, f: Failure) -> Vec<Action> {
        let why = match f {
            Failure::StartInCollision(..) => " with the robot's real footprint (the map or the pose is wrong)",
            Failure::GoalInCollision(..) => " with the robot's real footprint",
            _ => "",
        };
        out.push(status(Level::Error, PlanningStatus::GoalRejected, format!("goal rejected: {f}{why}"), true));
        self.wanted = None;
        self.goal = None;
        out
    }

    /// A finished search: its trajectory published, or a retry, or the goal given up; a result
    /// for a goal since replaced is dropped, one that crosses a map updated meanwhile replanned.
    /// `seconds`: the search's wall time, for the report.
    pub fn on_search_done(&mut self, out: PlanOutcome, seconds: f64) -> Vec<Action> {
        let Some(j) = self.job.take() else {
            return Vec::new();
        };
        self.plan_id += 1;
        let Some(p) = self.planners.back().map(|(_, p)| p.clone()) else {
            return Vec::new();
        };
        if !self.goal.is_some_and(|g| same_goal(&g, &j.goal)) {
            return vec![status(Level::Ok, PlanningStatus::Superseded, "a search for a superseded goal ended: result dropped", false)];
        }
        match out.result {
            Ok(traj) => {
                let samples = traj.samples(p.robot(), p.config().dt);
                let points = to_points(&samples);
                if first_collision(&j.checker.on_world(p.checker().world().clone()), &points, 0).is_some() {
                    // the map changed while this search ran, and the result crosses what was found:
                    // on the newest map, from the first state after it
                    self.wanted = Some((j.why, self.planners.back().map_or(j.trigger_ns, |(t, _)| *t)));
                    let reason = format!("plan {} collides with the map updated meanwhile; replanning", self.plan_id);
                    return vec![status(Level::Warn, PlanningStatus::ReplanMapChanged, reason, true)];
                }
                if j.kind == JobKind::Turn {
                    return self.manoeuvre(samples, j.checker, PlanningStatus::TurnPublished, "turning by a short manoeuvre".into());
                }
                let length = traj.length(p.robot(), p.config().dt);
                let info = TrajectoryHeader { plan_id: self.plan_id, goal: j.goal.pose, seed: j.seed, ..Default::default() };
                let msg = Trajectory { info, points };
                let reason = format!(
                    "trajectory {} published ({:?}): {length:.2} m, {:.1} s, {} points, planned in {:.3} s",
                    self.plan_id,
                    j.why,
                    traj.duration(),
                    msg.points.len(),
                    seconds,
                );
                self.at = 0;
                self.current = Some(msg.clone());
                self.current_checker = Some(j.checker);
                vec![Action::Publish(msg), status(Level::Ok, PlanningStatus::Published, reason, true)]
            }
            Err(f) if f.is_bad_input() => self.give_up(format!("no solution: {f}")),
            Err(f) if j.kind == JobKind::Turn => {
                let skipped = status(Level::Warn, PlanningStatus::RecoverySkipped, format!("turn: no manoeuvre found ({f})"), true);
                let mut out = vec![skipped];
                out.extend(self.recover(&j));
                out
            }
            Err(f) => {
                self.failure = f.to_string();
                self.recover(&j)
            }
        }
    }
}

/// The planner of the squeeze recovery on `p`'s world: the robot's safety margin without the
/// process's extra margin, its speeds at most the recovery's `squeeze_speed`.
fn squeezed(p: &Planner, s: &Settings) -> Option<Planner> {
    let mut robot = p.robot().clone();
    robot.safety_margin = s.squeeze_margin();
    robot.v_max = robot.v_max.min(s.recovery.squeeze_speed).max(robot.v_min);
    robot.v_reverse_max = Some(robot.reverse_speed().min(robot.v_max));
    let checker = CollisionChecker::new(p.checker().world().clone(), robot.collision_footprint());
    Planner::new(robot, p.config().clone(), checker).ok()
}

/// The planner of a retry: no guide, twice the time.
fn unguided(p: &Planner) -> Option<Planner> {
    let mut c = p.config().clone();
    c.guidance = None;
    c.time_limit *= 2.0;
    Planner::new(p.robot().clone(), c, p.checker().clone()).ok()
}

#[cfg(test)]
mod tests;
