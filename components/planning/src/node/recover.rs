//! The planning node's recovery behaviours (crate::recovery): after a failed search, the next
//! step of the configured sequence that can run where the robot stands, what the next search
//! waits for, the manoeuvres (backing up, turning) published as trajectories marked `recovery`,
//! and giving a goal up with the reason once every step was tried.

use merlin_interfaces::{ClearRequest, Header, Pose2};
use merlin_planner::{Goal as PlanGoal, Sample};

use super::*;
use crate::recovery::Step;

/// Replan requests because the scan blocked the way, in a row from within
/// [`BLOCKED_SAME_PLACE`] [m] of each other, before the robot backs up.
const BLOCKED_ASKS: u32 = 2;
const BLOCKED_SAME_PLACE: f64 = 0.1;
/// ... and before the goal is given up where it cannot back up (30 s at a request every 3 s).
const BLOCKED_GIVE_UP: u32 = 10;

/// Within this of a manoeuvre's end [m] and of its heading [rad], standing, the robot is there.
const AT_END: f64 = 0.15;
const AT_END_HEADING: f64 = 0.3;

/// The turn manoeuvre's goal region: within this of where the robot stands [m], this heading
/// tolerance [rad].
const TURN_POS_TOL: f64 = 0.4;
const TURN_YAW_TOL: f64 = 0.3;

fn ns(seconds: f64) -> u64 {
    (seconds * 1e9) as u64
}

impl PlanningNode {
    /// Whether the next search still waits for a recovery under way.
    pub(super) fn recovery_pending(&self, newest_map: u64) -> bool {
        let now = self.newest_ns();
        match self.recovering {
            Some(Recovering::Wait { until_ns }) => now < until_ns,
            Some(Recovering::Clear(w)) => w.pending(newest_map, now),
            Some(Recovering::Manoeuvre { until_ns }) => !self.manoeuvre_ended() && now < until_ns,
            Some(Recovering::Unguided | Recovering::Squeeze) | None => false,
        }
    }

    /// The robot drove the manoeuvre and stands at its end: in its last tenth, near the end's
    /// place and heading (a turn's cusps stand near its end too, facing elsewhere).
    fn manoeuvre_ended(&self) -> bool {
        let (Some(t), Some(s)) = (&self.current, self.states.back()) else { return true };
        let Some(end) = t.points.last() else { return true };
        let heading = merlin_planner::state::wrap_angle(s.pose.theta - end.theta).abs();
        self.moved
            && s.v.abs() < STANDING_SPEED
            && self.at + t.points.len() / 10 + 1 >= t.points.len()
            && (s.pose.x - end.x).hypot(s.pose.y - end.y) <= AT_END
            && heading <= AT_END_HEADING
    }

    /// After the failed search `j`: the next recovery step that can run, or the goal given up.
    pub(super) fn recover(&mut self, j: &Job) -> Vec<Action> {
        let mut out = Vec::new();
        // the robot stands while the recoveries run (it may be driving a replaced goal's way)
        if self.current.take().is_some() {
            self.plan_id += 1;
            out.push(Action::Publish(self.hold()));
        }
        // a failure away from where the sequence began (the robot got on and met something
        // else) starts it from the first step again; one at the same place goes on with it
        // (a plan through what the clear step forgot, found blocked again)
        let here = self.states.back().map(|s| (s.pose.x, s.pose.y));
        let restart = self.s.recovery.restart_distance;
        if self.step > 0 && self.sequence_at.zip(here).is_some_and(|(at, h)| (h.0 - at.0).hypot(h.1 - at.1) > restart) {
            self.step = 0;
        }
        if self.step == 0 {
            self.sequence_at = here;
        }
        let steps = self.s.recovery.steps.clone();
        while let Some(&step) = steps.get(self.step) {
            if self.used >= self.s.recovery.max_per_goal {
                let reason = format!("no solution after {} recoveries for this goal: {}", self.used, self.failure);
                out.extend(self.give_up(reason));
                return out;
            }
            self.step += 1;
            self.wanted = Some((j.why, j.trigger_ns));
            let (x, y) = here.unwrap_or_default();
            let head = format!("no solution ({}) at ({x:.2}, {y:.2}); recovery {} of {}", self.failure, self.step, steps.len());
            match self.run_step(step, j, &head) {
                Ok(actions) => {
                    self.used += 1;
                    out.extend(actions);
                    return out;
                }
                Err(why) => {
                    out.push(status(Level::Warn, PlanningStatus::RecoverySkipped, format!("{head}, {step:?}: skipped, {why}"), true))
                }
            }
        }
        let names: Vec<String> = steps.iter().map(|s| format!("{s:?}")).collect();
        out.extend(self.give_up(format!("no solution after every recovery ({}): {}", names.join(", "), self.failure)));
        out
    }

    /// The robot is stuck (the tracker says so): a back-up along the path driven, counted as a
    /// recovery of the goal, then the replan from its end; `None` when it cannot back up (the
    /// replan goes ahead from where it stands).
    pub(super) fn back_up_stuck(&mut self, head: &str) -> Option<Vec<Action>> {
        if self.used >= self.s.recovery.max_per_goal {
            return None;
        }
        let out = self.back_up(head).ok()?;
        self.used += 1;
        Some(out)
    }

    /// The scan blocks the way of trajectory after trajectory from the same place (`r`): each
    /// replan found a way the tracker stops on at once (something the map lacks, or touching
    /// the robot), and no search failed, so no recovery would ever run. From the second such ask
    /// the robot backs up (a recovery of the goal); with the goal's recoveries spent, or where it
    /// cannot back up after [`BLOCKED_GIVE_UP`] asks, the goal is given up with the reason, so
    /// the robot is not left standing for good.
    pub(super) fn blocked_again(&mut self, r: &merlin_interfaces::ReplanRequest) -> Option<Vec<Action>> {
        let here = (r.pose.x, r.pose.y);
        let again = self.blocked_asks.is_some_and(|(at, _)| (at.0 - here.0).hypot(at.1 - here.1) <= BLOCKED_SAME_PLACE);
        let count = if again { self.blocked_asks.map_or(1, |(_, n)| n + 1) } else { 1 };
        self.blocked_asks = Some((here, count));
        if count < BLOCKED_ASKS {
            return None;
        }
        let head =
            format!("the way is blocked by what the range scan shows, {count} trajectories in a row from ({:.2}, {:.2})", here.0, here.1);
        if let Some(out) = self.back_up_stuck(&head) {
            self.blocked_asks = None;
            return Some(out);
        }
        if self.used >= self.s.recovery.max_per_goal {
            return Some(self.give_up(format!("{head}, after {} recoveries for this goal", self.used)));
        }
        // it cannot back up (nothing driven behind it that it fits): replans go on, for a while
        (count >= BLOCKED_GIVE_UP).then(|| self.give_up(format!("{head}, and it cannot back up")))
    }

    /// The back-up step: a reverse along the path driven, published as a manoeuvre, or why not.
    fn back_up(&mut self, head: &str) -> Result<Vec<Action>, String> {
        if !self.s.robot.reverse {
            return Err("the robot cannot reverse".into());
        }
        let here = self.states.back().copied().ok_or("no state")?;
        // the robot's real footprint stood on every pose of the path driven a moment ago: what
        // may block it now is a finding since, not the safety margin (the path passed within it
        // where the tracker cut a corner or a door is tight)
        let world = self.newest_planner().ok_or("no map")?.checker().world().clone();
        let checker = CollisionChecker::new(world, self.s.robot.footprint);
        let cfg = &self.s.recovery;
        let speed = cfg.back_up_speed.min(self.s.robot.reverse_speed());
        let samples = self
            .driven
            .back_up(&here, cfg.back_up, speed, &checker)
            .ok_or("no path driven behind the robot that its real footprint still fits")?;
        let length: f64 = samples.windows(2).map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y)).sum();
        self.plan_id += 1;
        let what = format!("{head}: backing up {length:.2} m along the path driven");
        Ok(self.manoeuvre(samples, checker, PlanningStatus::RecoverBackUp, what))
    }

    /// Starts recovery `step`, or says why it cannot run here.
    fn run_step(&mut self, step: Step, j: &Job, head: &str) -> Result<Vec<Action>, String> {
        let cfg = self.s.recovery.clone();
        let now = self.newest_ns();
        let newest_map = self.planners.back().map_or(0, |(t, _)| *t);
        let here = self.states.back().copied().ok_or("no state")?;
        match step {
            Step::Squeeze => {
                if self.s.extra_margin <= 0.0 {
                    return Err("no extra margin to drop".into());
                }
                self.recovering = Some(Recovering::Squeeze);
                self.retry_from = Some(j.start);
                let (margin, speed) = (self.s.squeeze_margin(), cfg.squeeze_speed);
                let reason = format!(
                    "{head}: searching again without the extra margin of {:.3} m (margin {margin:.3} m), at most {speed} m/s",
                    self.s.extra_margin
                );
                Ok(vec![status(Level::Warn, PlanningStatus::RecoverSqueeze, reason, true)])
            }
            Step::Unguided => {
                self.recovering = Some(Recovering::Unguided);
                self.retry_from = Some(j.start);
                let reason = format!("{head}: searching again unguided, twice the time");
                Ok(vec![status(Level::Warn, PlanningStatus::RecoverUnguided, reason, true)])
            }
            Step::Clear => {
                self.recovering = Some(Recovering::Clear(MapWait { map_ns: newest_map, until_ns: now + ns(cfg.clear_timeout) }));
                let (x, y, radius) = (here.pose.x, here.pose.y, cfg.clear_radius);
                let reason = format!("{head}: mapping asked to forget its findings within {radius:.1} m of ({x:.2}, {y:.2})");
                Ok(vec![
                    Action::Clear(ClearRequest { header: Header::default(), x, y, radius }),
                    status(Level::Warn, PlanningStatus::RecoverClear, reason, true),
                ])
            }
            Step::Wait => {
                self.recovering = Some(Recovering::Wait { until_ns: now + ns(cfg.wait) });
                let reason = format!("{head}: waiting {:.1} s before searching again", cfg.wait);
                Ok(vec![status(Level::Warn, PlanningStatus::RecoverWait, reason, true)])
            }
            Step::BackUp => self.back_up(head),
            Step::Turn => {
                let (x, y, theta) = (here.pose.x, here.pose.y, here.pose.theta);
                let (goal, planner) = self.turn_goal(&here, j.goal.pose)?;
                let target = goal.theta;
                let mut c = planner.config().clone();
                c.time_limit = cfg.turn_time_limit;
                // a turn on the spot ends anywhere in its loose region: no approach to an exact pose
                c.finish = None;
                let planner = Planner::new(planner.robot().clone(), c, planner.checker().clone()).map_err(|e| e.to_string())?;
                let phi = here.phi.clamp(-self.s.robot.max_steer, self.s.robot.max_steer);
                let problem = Problem { start: State::new(x, y, theta, phi), goal };
                let seed = self.s.seed + self.plan_id;
                let checker = planner.checker().clone();
                let job = Job { kind: JobKind::Turn, goal: j.goal, seed, why: j.why, trigger_ns: j.trigger_ns, start: here, checker };
                self.job = Some(job);
                let reason = format!("{head}: searching a turn to heading {target:.2} within {:.1} s", cfg.turn_time_limit);
                Ok(vec![
                    status(Level::Warn, PlanningStatus::RecoverTurn, reason, true),
                    Action::Search(Box::new(Search { planner, problem, seed, plan_id: self.plan_id + 1 })),
                ])
            }
        }
    }

    /// The turn's goal and its planner: facing the goal (or a quarter turn towards its side when
    /// the robot faces it already, then the other quarter, then about), at the robot's place or
    /// within 0.3 m of it, the first whose pose is free.
    fn turn_goal(&self, s: &VehicleState, towards: Pose2) -> Result<(PlanGoal, Planner), String> {
        use std::f64::consts::{FRAC_PI_2, PI};
        let (x, y, theta) = (s.pose.x, s.pose.y, s.pose.theta);
        let to_goal = (towards.y - y).atan2(towards.x - x);
        let off = merlin_planner::state::wrap_angle(to_goal - theta);
        let side = if off < 0.0 { -1.0 } else { 1.0 };
        let mut headings = vec![theta + side * FRAC_PI_2, theta - side * FRAC_PI_2, theta + PI];
        if off.abs() > 0.5 {
            headings.insert(0, to_goal);
        }
        let places: Vec<(f64, f64)> = std::iter::once((x, y))
            .chain((0..8).map(|i| {
                let a = i as f64 * PI / 4.0;
                (x + 0.3 * a.cos(), y + 0.3 * a.sin())
            }))
            .collect();
        let mut last = String::from("no heading to turn to");
        for &h in &headings {
            for &(gx, gy) in &places {
                let goal = PlanGoal { x: gx, y: gy, theta: h, pos_tol: TURN_POS_TOL, yaw_tol: Some(TURN_YAW_TOL) };
                match self.planner_here(s, Some(goal)) {
                    Ok(p) => return Ok((goal, p)),
                    Err(e) => last = e,
                }
            }
        }
        Err(format!("no free pose to turn to ({last})"))
    }

    /// The planner on the newest map, relieved about the robot's pose `s` (and `goal`, by
    /// default a small region where it stands).
    fn planner_here(&self, s: &VehicleState, goal: Option<PlanGoal>) -> Result<Planner, String> {
        let p = self.newest_planner().ok_or("no map")?;
        let (x, y, theta) = (s.pose.x, s.pose.y, s.pose.theta);
        let goal = goal.unwrap_or(PlanGoal { x, y, theta, pos_tol: TURN_POS_TOL, yaw_tol: None });
        let phi = s.phi.clamp(-self.s.robot.max_steer, self.s.robot.max_steer);
        let problem = Problem { start: State::new(x, y, theta, phi), goal };
        p.relieved(&problem, self.s.relief_length).map(|r| r.planner).map_err(|f| f.to_string())
    }

    /// Publishes the manoeuvre `samples` (checked with `checker`) as the current trajectory,
    /// marked `recovery`, with id `plan_id`; the next search waits for its end.
    pub(super) fn manoeuvre(&mut self, samples: Vec<Sample>, checker: CollisionChecker, code: PlanningStatus, what: String) -> Vec<Action> {
        let points = to_points(&samples);
        let Some(end) = points.last().copied() else {
            return vec![status(Level::Warn, PlanningStatus::RecoverySkipped, format!("{what}: an empty manoeuvre"), true)];
        };
        let goal = Pose2 { x: end.x, y: end.y, theta: end.theta };
        let info = TrajectoryHeader { plan_id: self.plan_id, goal, recovery: true, ..Default::default() };
        let t = Trajectory { info, points };
        self.current = Some(t.clone());
        self.current_checker = Some(checker);
        self.at = 0;
        self.moved = false;
        let until_ns = self.newest_ns() + ns(end.t + self.s.recovery.manoeuvre_timeout);
        self.recovering = Some(Recovering::Manoeuvre { until_ns });
        let reason = format!("{what}: trajectory {} ({:.1} s, {} points)", self.plan_id, end.t, t.points.len());
        vec![Action::Publish(t), status(Level::Warn, code, reason, true)]
    }

    /// Gives the goal up: the robot holds where it stands, the reason is said.
    pub(super) fn give_up(&mut self, reason: String) -> Vec<Action> {
        let mut out = Vec::new();
        if self.current.take().is_some() {
            self.plan_id += 1;
            out.push(Action::Publish(self.hold()));
        }
        self.goal = None;
        self.wanted = None;
        self.recovering = None;
        self.retry_from = None;
        out.push(status(Level::Error, PlanningStatus::NoSolution, reason, true));
        out
    }
}
