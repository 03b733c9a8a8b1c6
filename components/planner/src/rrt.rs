//! Algorithm 1 of the paper: the kinodynamic RRT with k-best control sampling and
//! ExtendWhileValid, plus the options of [`PlannerConfig`].

use std::time::{Duration, Instant};

use merlin_world::CollisionChecker;
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde::Serialize;

use crate::config::{GoalCheck, PlannerConfig};
use crate::control::{Control, ControlSampler};
use crate::guide::Guide;
use crate::nn::NearestNeighbors;
use crate::robot::Robot;
use crate::sampling::StateSampler;
use crate::state::{Goal, State};
use crate::steer;
use crate::trajectory::{Edge, EdgeOrigin, Flow, Trajectory, step_piece};
use crate::{ConfigError, shortcut};

/// How many nearby nodes a steering extension chooses its start from.
const STEER_CANDIDATES: usize = 4;

/// Room [m] (clearance beyond the robot) at which the guided window reaches one lookahead.
const LOOKAHEAD_ROOM: f64 = 0.5;

/// How far back [m] the guided sampling window reaches per iteration without progress.
const STALL_WIDENING: f64 = 0.01;

/// What to plan: from a start state into a goal region.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Problem {
    /// Start state (its φ is the steering angle the robot has now).
    pub start: State,
    /// Goal region.
    pub goal: Goal,
}

/// Why no trajectory was returned.
#[derive(Debug, Clone, PartialEq, Serialize, thiserror::Error)]
pub enum Failure {
    /// A number of the problem is unusable.
    #[error("invalid problem: {0}")]
    InvalidProblem(String),
    /// The start lies outside the map.
    #[error("start ({0:.3}, {1:.3}) is outside the map")]
    StartOutsideMap(f64, f64),
    /// The robot's footprint at the start touches an obstacle or the map's edge.
    #[error("start ({0:.3}, {1:.3}, {2:.3}) is in collision")]
    StartInCollision(f64, f64, f64),
    /// The goal lies outside the map.
    #[error("goal ({0:.3}, {1:.3}) is outside the map")]
    GoalOutsideMap(f64, f64),
    /// The robot's footprint at the goal touches an obstacle or the map's edge.
    #[error("goal ({0:.3}, {1:.3}, {2:.3}) is in collision")]
    GoalInCollision(f64, f64, f64),
    /// The budget ran out before the goal was reached.
    #[error("budget exhausted: no solution after {iterations} iterations in {seconds:.3} s ({limit} limit)")]
    BudgetExhausted {
        /// Iterations run.
        iterations: u64,
        /// Wall-clock seconds used.
        seconds: f64,
        /// Which budget ended the search: `time` or `iterations`.
        limit: &'static str,
    },
    /// A complete search (Hybrid-A*) ran out of states to expand: no path at its resolution.
    #[error("no path: the search space was exhausted after {iterations} expansions in {seconds:.3} s")]
    SearchExhausted {
        /// Expansions run.
        iterations: u64,
        /// Wall-clock seconds used.
        seconds: f64,
    },
}

impl Failure {
    /// Whether the problem itself was unusable (bad numbers, start or goal outside the map or in
    /// collision), as opposed to a search that ran out of budget.
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, Failure::BudgetExhausted { .. } | Failure::SearchExhausted { .. })
    }
}

/// Counters of one planning call.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct PlanStats {
    /// RRT iterations run.
    pub iterations: u64,
    /// Tree nodes, the start included.
    pub nodes: usize,
    /// Footprint collision checks made.
    pub collision_checks: u64,
    /// Analytic goal connections tried, and how many succeeded.
    pub connect_attempts: u64,
    /// Shortcuts accepted.
    pub shortcuts_accepted: u64,
    /// Whether geodesic guidance was in use.
    pub guided: bool,
    /// Stage time: wall-clock seconds spent loading the map, set by the caller that loaded it
    /// (`None`: not measured, e.g. a map already in memory).
    pub load_seconds: Option<f64>,
    /// Stage time: wall-clock seconds of the map's distance field, set by the caller.
    pub distance_field_seconds: Option<f64>,
    /// Stage time: wall-clock seconds spent computing the guide.
    pub guide_seconds: f64,
    /// Stage time: wall-clock seconds of the search (to the first solution, or to the end of the
    /// budget), the guide excluded.
    pub search_seconds: f64,
    /// Stage time: wall-clock seconds spent shortcutting the first solution.
    pub shortcut_seconds: f64,
    /// Stage time: wall-clock seconds spent making the trajectory end on the goal pose
    /// ([`crate::finish`]).
    pub finish_seconds: f64,
    /// Whether the trajectory ends on the goal pose with the approach asked for (made to, or
    /// found so).
    pub finished: bool,
    /// Wall-clock seconds to the first solution.
    pub wall_first: Option<f64>,
    /// Wall-clock seconds of the whole call.
    pub wall_total: f64,
    /// Seconds to the first solution on the caller's clock (see [`Planner::plan_with_clock`]).
    pub clock_first: Option<f64>,
    /// Seconds of the whole call on the caller's clock.
    pub clock_total: f64,
    /// Each improvement of an anytime search (RRT*): [seconds on the caller's clock, length [m]].
    pub progress: Vec<[f64; 2]>,
}

/// One edge added to the search tree, as [`Planner::plan_observed`] reports it.
#[derive(Debug, Clone, Copy)]
pub struct TreeGrowth<'a> {
    /// The iteration that added it (1-based).
    pub iteration: u64,
    /// The random sample the tree was extended toward.
    pub sample: &'a State,
    /// The node it leaves from.
    pub parent: &'a State,
    /// The control and duration driven.
    pub edge: &'a Edge,
    /// The new node.
    pub child: &'a State,
}

/// The result of a planning call.
#[derive(Debug, Clone)]
pub struct PlanOutcome {
    /// The trajectory, or why there is none.
    pub result: Result<Trajectory, Failure>,
    /// The first solution, before shortcutting.
    pub first: Option<Trajectory>,
    /// Counters.
    pub stats: PlanStats,
}

/// The planner: a robot, a preset and a collision checker.
#[derive(Debug, Clone)]
pub struct Planner {
    robot: Robot,
    config: PlannerConfig,
    checker: CollisionChecker,
    controls: ControlSampler,
}

struct Node {
    state: State,
    parent: u32,
    edge: Option<Edge>,
}

impl Planner {
    /// A planner; fails with the field named when the robot or the preset is invalid.
    pub fn new(robot: Robot, config: PlannerConfig, checker: CollisionChecker) -> Result<Self, ConfigError> {
        robot.validate()?;
        config.validate()?;
        let controls = ControlSampler::new(&robot, config.control_space, config.max_heading_change);
        Ok(Self { robot, config, checker, controls })
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The preset.
    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// The collision checker.
    pub fn checker(&self) -> &CollisionChecker {
        &self.checker
    }

    /// The same planner checking with `checker` (e.g. with relief zones).
    pub fn with_checker(&self, checker: CollisionChecker) -> Planner {
        Planner { checker, ..self.clone() }
    }

    /// Checks a problem against the map: numbers, start and goal inside the map and free.
    pub fn validate_problem(&self, p: &Problem) -> Result<(), Failure> {
        p.start.validate("start").map_err(|e| Failure::InvalidProblem(e.to_string()))?;
        p.goal.validate().map_err(|e| Failure::InvalidProblem(e.to_string()))?;
        if p.start.phi.abs() > self.robot.max_steer + 1e-12 {
            return Err(Failure::InvalidProblem(format!("start.phi: |{}| exceeds robot.max_steer {}", p.start.phi, self.robot.max_steer)));
        }
        let w = self.checker.world();
        let (s, g) = (&p.start, &p.goal);
        if !w.bounds.contains(s.x, s.y) {
            return Err(Failure::StartOutsideMap(s.x, s.y));
        }
        if !self.checker.is_valid(s.x, s.y, s.theta) {
            return Err(Failure::StartInCollision(s.x, s.y, s.theta));
        }
        if !w.bounds.contains(g.x, g.y) {
            return Err(Failure::GoalOutsideMap(g.x, g.y));
        }
        if !g.poses_checked().iter().any(|&(x, y, t)| self.checker.is_valid(x, y, t)) {
            return Err(Failure::GoalInCollision(g.x, g.y, g.theta));
        }
        Ok(())
    }

    /// Plans from `problem.start` into `problem.goal` with the random seed `seed`. With the same
    /// seed and an iteration budget that ends the search before the time limit, the result is the
    /// same bit for bit.
    pub fn plan(&self, problem: &Problem, seed: u64) -> PlanOutcome {
        let t0 = Instant::now();
        self.plan_with_clock(problem, seed, &|| t0.elapsed().as_secs_f64())
    }

    /// [`Planner::plan`], also timing the call with `clock` (seconds; e.g. the thread's CPU
    /// time, which `merlin bench` reports as D_S). The budget stays on the wall clock.
    pub fn plan_with_clock(&self, problem: &Problem, seed: u64, clock: &dyn Fn() -> f64) -> PlanOutcome {
        self.plan_observed(problem, seed, clock, &mut |_| {})
    }

    /// [`Planner::plan_with_clock`], calling `on_edge` for every edge added to the tree (for
    /// visualisation; it must be cheap, it runs inside the timed search).
    pub fn plan_observed(
        &self,
        problem: &Problem,
        seed: u64,
        clock: &dyn Fn() -> f64,
        on_edge: &mut dyn FnMut(&TreeGrowth),
    ) -> PlanOutcome {
        let c0 = clock();
        let t0 = Instant::now();
        let deadline = t0 + Duration::from_secs_f64(self.config.time_limit);
        let mut stats = PlanStats::default();
        if let Err(f) = self.validate_problem(problem) {
            stats.wall_total = t0.elapsed().as_secs_f64();
            stats.clock_total = clock() - c0;
            return PlanOutcome { result: Err(f), first: None, stats };
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        if let Some(star) = self.config.star {
            let elapsed = || clock() - c0;
            let result = self.search_star(problem, star, &mut rng, crate::star::Clock { deadline, elapsed: &elapsed }, &mut stats, on_edge);
            stats.search_seconds = t0.elapsed().as_secs_f64();
            stats.wall_total = t0.elapsed().as_secs_f64();
            stats.clock_total = clock() - c0;
            return match result {
                Ok((first, best)) => {
                    let best = self.finish(problem, best, &mut stats);
                    stats.wall_total = t0.elapsed().as_secs_f64();
                    stats.clock_total = clock() - c0;
                    PlanOutcome { result: Ok(best), first: Some(first), stats }
                }
                Err(f) => PlanOutcome { result: Err(f), first: None, stats },
            };
        }
        let ts = Instant::now();
        let found = match self.config.hybrid {
            Some(h) => self.search_hybrid(problem, h, deadline, &mut stats),
            None => self.search(problem, &mut rng, deadline, &mut stats, on_edge),
        };
        stats.search_seconds = ts.elapsed().as_secs_f64() - stats.guide_seconds;
        let result = match found {
            Ok(traj) => {
                stats.wall_first = Some(t0.elapsed().as_secs_f64());
                stats.clock_first = Some(clock() - c0);
                let tc = Instant::now();
                let best = match self.config.shortcut {
                    Some(cfg) => shortcut::run(self, &problem.goal, traj.clone(), cfg, &mut rng, deadline, &mut stats),
                    None => traj.clone(),
                };
                stats.shortcut_seconds = tc.elapsed().as_secs_f64();
                let best = self.finish(problem, best, &mut stats);
                stats.wall_total = t0.elapsed().as_secs_f64();
                stats.clock_total = clock() - c0;
                return PlanOutcome { result: Ok(best), first: Some(traj), stats };
            }
            Err(f) => Err(f),
        };
        stats.wall_total = t0.elapsed().as_secs_f64();
        stats.clock_total = clock() - c0;
        PlanOutcome { result, first: None, stats }
    }

    /// `traj` made to end on the goal pose when the settings ask for it, timed.
    fn finish(&self, problem: &Problem, traj: Trajectory, stats: &mut PlanStats) -> Trajectory {
        let Some(cfg) = self.config.finish else { return traj };
        let t = Instant::now();
        let out = crate::finish::run(self, &problem.goal, traj, cfg, stats);
        stats.finish_seconds = t.elapsed().as_secs_f64();
        out
    }

    fn search(
        &self,
        problem: &Problem,
        rng: &mut ChaCha8Rng,
        deadline: Instant,
        stats: &mut PlanStats,
        on_edge: &mut dyn FnMut(&TreeGrowth),
    ) -> Result<Trajectory, Failure> {
        let cfg = &self.config;
        let goal = &problem.goal;
        let goal_state = goal.state();
        let sampler = StateSampler::new(self.checker.world().sampling_bounds, self.robot.max_steer, goal, cfg.goal_bias, cfg.goal_sigma);
        let mut nn = NearestNeighbors::new(cfg.metric);
        let mut nodes = vec![Node { state: problem.start, parent: u32::MAX, edge: None }];
        nn.add(problem.start);
        stats.nodes = 1;
        let every_step = cfg.goal_check == GoalCheck::EveryStep;
        if goal.contains(&problem.start) {
            return Ok(Trajectory { start: problem.start, edges: Vec::new() });
        }
        let tg = Instant::now();
        let guide = cfg.guidance.and_then(|g| {
            let r = self.checker.footprint().inner_radius();
            Guide::new(&self.checker, (problem.start.x, problem.start.y), (goal.x, goal.y), r).map(|guide| (g, guide))
        });
        stats.guided = guide.is_some();
        stats.guide_seconds = tg.elapsed().as_secs_f64();
        // the start's cost-to-go is that of its way onto the guide grid
        let mut best_h = guide.as_ref().map_or(f64::INFINITY, |(_, g)| g.path[0][2]);
        let mut best_connect = f64::INFINITY;
        let mut stall = 0u64;
        // after a steering chain, the connection is retried when its end is this much closer to
        // the goal (under η) than any node tried before; after a sampled extension, on any
        // improvement or with the connection's probability
        let connect_step = (0.02 * cfg.metric.distance(&problem.start, &goal_state)).max(0.25);
        if cfg.connect.is_some() {
            best_connect = cfg.metric.distance(&problem.start, &goal_state);
            stats.connect_attempts += 1;
            if let Some(edges) = self.connect_to_goal(&problem.start, goal, stats) {
                return Ok(Trajectory { start: problem.start, edges });
            }
        }
        let t0 = Instant::now();
        let mut iter = 0u64;
        while iter < cfg.max_iterations {
            if iter.is_multiple_of(16) && Instant::now() >= deadline {
                stats.iterations = iter;
                return Err(Failure::BudgetExhausted { iterations: iter, seconds: t0.elapsed().as_secs_f64(), limit: "time" });
            }
            iter += 1;
            stall += 1;
            let (qs, guided) = match &guide {
                // the guided share falls while progress along the guide has stalled
                Some((g, guide)) if rng.random_bool(g.probability / (1.0 + g.patience.map_or(0.0, |p| stall as f64 / p))) => {
                    // the window reaches ahead of the best progress by the lookahead, scaled by
                    // the room there (short in doors, long in the open), and further back the
                    // longer progress has stalled, so that other branches can take over
                    let h0 = if best_h.is_finite() { best_h } else { guide.path[0][2] };
                    let (here, _) = guide.point_at(h0);
                    let ahead = g.lookahead * (guide.room_at(here[0], here[1]) / LOOKAHEAD_ROOM).clamp(0.5, 3.0);
                    let back = (stall as f64 * STALL_WIDENING).min(guide.path[0][2] - h0).max(0.0);
                    let h = (h0 - rng.random_range(-back..ahead)).max(0.0);
                    let (p, dir) = guide.point_at(h);
                    (sampler.around(rng, p, dir, g.sigma, g.sigma_heading), Some((*g, ahead)))
                }
                _ => (sampler.sample(rng), None),
            };
            let near = nn.nearest(&qs).expect("tree holds the start");
            let from = nodes[near].state;
            if let Some((g, ahead)) = guided
                && g.steer > 0.0
                && rng.random_bool(g.steer)
            {
                // of a few nearby nodes, steer from the one with the shortest curve to the sample
                let near = nn
                    .candidates(&qs, STEER_CANDIDATES)
                    .into_iter()
                    .filter_map(|c| Some((steer::curves(&self.robot, steer::pose(nn.state(c)), steer::pose(&qs)).first()?.length(), c)))
                    .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
                    .map_or(near, |b| b.1);
                let from = nodes[near].state;
                let Some((chain, in_goal)) = self.steer_toward(&from, &qs, ahead, goal, every_step, stats) else { continue };
                let mut parent = near;
                for (edge, end) in chain {
                    on_edge(&TreeGrowth { iteration: iter, sample: &qs, parent: &nodes[parent].state, edge: &edge, child: &end });
                    nodes.push(Node { state: end, parent: parent as u32, edge: Some(edge) });
                    parent = nn.add(end);
                    if let Some((_, gd)) = &guide {
                        let h = gd.cost_to_go(end.x, end.y);
                        if h < best_h {
                            best_h = h;
                            stall = 0;
                        }
                    }
                }
                stats.nodes = nodes.len();
                let id = nodes.len() - 1;
                let end = nodes[id].state;
                if in_goal || (!every_step && goal.contains(&end)) {
                    stats.iterations = iter;
                    return Ok(backtrack(&nodes, id, problem.start, Vec::new()));
                }
                let eta = cfg.metric.distance(&end, &goal_state);
                if cfg.connect.is_some() && eta < best_connect - connect_step {
                    best_connect = eta;
                    stats.connect_attempts += 1;
                    if let Some(edges) = self.connect_to_goal(&end, goal, stats) {
                        stats.iterations = iter;
                        return Ok(backtrack(&nodes, id, problem.start, edges));
                    }
                }
                continue;
            }
            let (smin, smax) = self.step_range(&from, goal);
            let mut best: Option<(f64, State, Edge, bool)> = None;
            for _ in 0..cfg.k {
                let steps = rng.random_range(smin..=smax);
                let duration = steps as f64 * cfg.dt;
                let Some(control) = self.controls.sample(rng, from.phi, duration) else {
                    continue;
                };
                let Some((end, dur, hit)) = self.extend(&from, control, duration, goal, every_step, stats) else {
                    continue;
                };
                let in_goal = hit || (!every_step && goal.contains(&end));
                let score = if in_goal && every_step { f64::NEG_INFINITY } else { cfg.metric.distance(&end, &qs) };
                if best.as_ref().is_none_or(|b| score < b.0) {
                    best = Some((score, end, Edge { control, duration: dur, origin: EdgeOrigin::Tree }, in_goal));
                }
                if in_goal && every_step {
                    break;
                }
            }
            let Some((_, end, edge, in_goal)) = best else {
                continue;
            };
            let id = nodes.len();
            on_edge(&TreeGrowth { iteration: iter, sample: &qs, parent: &from, edge: &edge, child: &end });
            nodes.push(Node { state: end, parent: near as u32, edge: Some(edge) });
            nn.add(end);
            stats.nodes = nodes.len();
            if let Some((_, g)) = &guide {
                let h = g.cost_to_go(end.x, end.y);
                if h < best_h {
                    best_h = h;
                    stall = 0;
                }
            }
            if in_goal {
                stats.iterations = iter;
                return Ok(backtrack(&nodes, id, problem.start, Vec::new()));
            }
            if let Some(c) = cfg.connect {
                let d = (end.x - goal.x).hypot(end.y - goal.y);
                if c.max_distance.is_none_or(|m| d <= m) {
                    let eta = cfg.metric.distance(&end, &goal_state);
                    if eta < best_connect || (c.probability > 0.0 && rng.random_bool(c.probability)) {
                        best_connect = best_connect.min(eta);
                        stats.connect_attempts += 1;
                        if let Some(edges) = self.connect_to_goal(&end, goal, stats) {
                            stats.iterations = iter;
                            return Ok(backtrack(&nodes, id, problem.start, edges));
                        }
                    }
                }
            }
        }
        stats.iterations = iter;
        Err(Failure::BudgetExhausted { iterations: iter, seconds: t0.elapsed().as_secs_f64(), limit: "iterations" })
    }

    /// The expansion interval in whole δt steps, adapted to the distance to the goal if enabled.
    fn step_range(&self, from: &State, goal: &Goal) -> (u32, u32) {
        let cfg = &self.config;
        let (mut lo, mut hi) = (cfg.t_min, cfg.t_max);
        if let Some(a) = cfg.adaptive_interval {
            let s = ((from.x - goal.x).hypot(from.y - goal.y) / a.distance).clamp(a.min_scale, 1.0);
            lo = (lo * s).max(cfg.dt);
            hi = (hi * s).max(cfg.dt);
        }
        let smin = ((lo / cfg.dt) - 1e-9).ceil().max(1.0) as u32;
        let smax = ((hi / cfg.dt) + 1e-9).floor().max(smin as f64) as u32;
        (smin, smax)
    }

    /// ExtendWhileValid: holds `control` from `from` for up to `duration`, checking the footprint
    /// at every δt state; ends at the last valid state (or, with `stop_at_goal`, at the first state
    /// in the goal region). Returns the end state, the duration held and whether the goal was hit;
    /// `None` when not even the first step was valid.
    pub fn extend(
        &self,
        from: &State,
        control: Control,
        duration: f64,
        goal: &Goal,
        stop_at_goal: bool,
        stats: &mut PlanStats,
    ) -> Option<(State, f64, bool)> {
        let mut s = *from;
        let mut elapsed = 0.0;
        let mut hit = false;
        for piece in control.pieces(from.phi, duration, &self.robot).into_iter().flatten() {
            let mut blocked = false;
            let (last, t, _) = step_piece(s, &piece, self.config.dt, &self.robot, |q, _| {
                if piece.v != 0.0 {
                    stats.collision_checks += 1;
                    if !self.checker.is_valid(q.x, q.y, q.theta) {
                        blocked = true;
                        return Flow::Reject;
                    }
                }
                if stop_at_goal && goal.contains(q) {
                    hit = true;
                    return Flow::Done;
                }
                Flow::Go
            });
            s = last;
            elapsed += t;
            if blocked || hit {
                break;
            }
        }
        (elapsed > 0.0).then_some((s, elapsed, hit))
    }

    /// Checks `edges` driven from `start` at every δt state; returns the end state when all are free.
    pub fn edges_valid(&self, start: &State, edges: &[Edge], stats: &mut PlanStats) -> Option<State> {
        let mut s = *start;
        for e in edges {
            for piece in e.control.pieces(s.phi, e.duration, &self.robot).into_iter().flatten() {
                let (last, _, complete) = step_piece(s, &piece, self.config.dt, &self.robot, |q, _| {
                    if piece.v == 0.0 {
                        return Flow::Go;
                    }
                    stats.collision_checks += 1;
                    if self.checker.is_valid(q.x, q.y, q.theta) { Flow::Go } else { Flow::Reject }
                });
                if !complete {
                    return None;
                }
                s = last;
            }
        }
        Some(s)
    }

    /// Drives the shortest Reeds-Shepp/Dubins curve from `from` toward `to` for at most
    /// `max_len` metres, ExtendWhileValid-style: every δt state is checked and the chain ends at
    /// the last valid one (or at the first state in the goal region with `stop_at_goal`). Returns
    /// the edges with their end states and whether the goal was hit; `None` when nothing was valid.
    fn steer_toward(
        &self,
        from: &State,
        to: &State,
        max_len: f64,
        goal: &Goal,
        stop_at_goal: bool,
        stats: &mut PlanStats,
    ) -> Option<(Vec<(Edge, State)>, bool)> {
        let curve = steer::curves(&self.robot, steer::pose(from), steer::pose(to)).into_iter().next()?;
        let edges = steer::curve_edges(&curve, from.phi, None, &self.robot, self.config.control_space, EdgeOrigin::Steer);
        let mut out = Vec::with_capacity(edges.len());
        let mut s = *from;
        let mut travelled = 0.0;
        for e in edges {
            let v = e.control.speed().abs();
            let mut duration = e.duration;
            if v > 0.0 && travelled + v * duration > max_len {
                duration = ((max_len - travelled) / v).max(0.0);
            }
            if duration <= 0.0 {
                break;
            }
            let Some((end, held, hit)) = self.extend(&s, e.control, duration, goal, stop_at_goal, stats) else {
                break;
            };
            out.push((Edge { duration: held, ..e }, end));
            s = end;
            travelled += v * held;
            if hit {
                return Some((out, true));
            }
            if held < duration - 1e-9 || duration < e.duration {
                break;
            }
        }
        (!out.is_empty()).then_some((out, false))
    }

    /// The analytic connection: the shortest few Reeds-Shepp/Dubins curves to the goal pose,
    /// the first one that is collision-free.
    fn connect_to_goal(&self, from: &State, goal: &Goal, stats: &mut PlanStats) -> Option<Vec<Edge>> {
        // the goal pose itself, then poses turned by part of the heading tolerance: any pose of
        // the goal region will do, and a slightly turned one often avoids a loop
        let turns = goal.yaw_tol.map_or([0.0; 3], |t| [0.0, 0.6 * t, -0.6 * t]);
        let mut curves: Vec<steer::Curve> = turns
            .iter()
            .take(if goal.yaw_tol.is_some() { 3 } else { 1 })
            .flat_map(|dt| steer::curves(&self.robot, steer::pose(from), (goal.x, goal.y, goal.theta + dt)).into_iter().take(2))
            .collect();
        curves.sort_by(|a, b| a.length().total_cmp(&b.length()));
        for curve in curves.iter().take(3) {
            let edges = steer::curve_edges(curve, from.phi, None, &self.robot, self.config.control_space, EdgeOrigin::Connection);
            if let Some(end) = self.edges_valid(from, &edges, stats)
                && goal.contains(&end)
            {
                return Some(edges);
            }
        }
        None
    }
}

/// The edges from the root to node `id`, followed by `tail`.
fn backtrack(nodes: &[Node], id: usize, start: State, tail: Vec<Edge>) -> Trajectory {
    let mut edges = Vec::new();
    let mut i = id;
    while let Some(e) = nodes[i].edge {
        edges.push(e);
        i = nodes[i].parent as usize;
    }
    edges.reverse();
    edges.extend(tail);
    Trajectory { start, edges }
}
