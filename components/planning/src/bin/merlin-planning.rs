//! `merlin-planning`: plans when a goal arrives and publishes the trajectory; replans when a map
//! update makes the rest of the trajectory collide (publishing an empty "hold" trajectory first,
//! so the tracker stops), or when the tracker asks on `replan`. The planner runs on a worker
//! thread: the node keeps its heartbeat and reads the bus while it searches. Each search's tree
//! goes out on `plan_tree` (for the viewer).
//!
//! A plan starts from the first state stamped at or after what asked for it (the goal, the map
//! update, the replan request; for a replan, the first standing one), so a replay of the same
//! inputs with the same seed reproduces the same trajectories.
//!
//! Status codes: 1 planning, 2 trajectory published, 3 replanning (map changed),
//! 4 replanning (tracker asked), 5 the start lies within the extra margin only (this plan keeps
//! the robot's own safety margin), 10 waiting for map or odometry, 20 goal rejected, 21 no
//! solution, 900 bad message.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use clap::Parser;
use merlin_bus::node::Stamper;
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::{Frame, Goal, Grid, Level, PlanTree, PlanTreeHeader, Pose2, Trajectory, TrajectoryHeader, VehicleState, topics};
use merlin_planner::{PlanOutcome, Planner, PlannerConfig, Problem, Robot, State};
use merlin_planning::tree::{Grown, tree_edges};
use merlin_planning::{first_collision, goal_of, progress, start_state, to_points};
use merlin_world::CollisionChecker;

/// Plan on goals, replan on map changes and tracker requests.
#[derive(Parser, Debug)]
#[command(name = "merlin-planning", version, about)]
struct Args {
    #[command(flatten)]
    node: NodeArgs,
    /// Planner preset (config/planner/NAME.toml, compiled in).
    #[arg(long, default_value = "default")]
    preset: String,
    /// Planner settings file (TOML with a [planner] table); replaces --preset.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Robot file (TOML with a [robot] table); default MERLIN.
    #[arg(long)]
    robot: Option<PathBuf>,
    /// Seed of the first plan; each later attempt uses the seed plus the number of trajectories
    /// and attempts before it, so a run with the same inputs is reproducible.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Wall-clock budget per plan [s] (default: the preset's).
    #[arg(long)]
    time_limit: Option<f64>,
    /// Treat unknown cells as free (default: obstacles).
    #[arg(long)]
    unknown_free: bool,
    /// Steering authority kept back from the planner for the tracker's feedback [rad]: plans
    /// use at most max_steer minus this, so a steering bias or slip can still be corrected in a
    /// full-lock turn.
    #[arg(long, default_value_t = 0.05)]
    steer_reserve: f64,
    /// Clearance [m] added to the robot's safety margin for plans the robot will drive: the
    /// tracker's error in tight turns must not reach the obstacles.
    #[arg(long, default_value_t = 0.05)]
    extra_margin: f64,
    /// Plans end within this fraction of the goal's tolerances, leaving the rest for the
    /// tracker's error, so the robot itself ends inside the goal region.
    #[arg(long, default_value_t = 0.5)]
    goal_margin: f64,
    /// Attempts (each with the next seed) before a goal is given up.
    #[arg(long, default_value_t = 3)]
    attempts: u32,
    /// What of each search goes out on `plan_tree`: `none`, `edges` (the tree), or `samples`
    /// (each edge with the random sample it was grown toward).
    #[arg(long, default_value = "edges", value_parser = ["none", "edges", "samples"])]
    tree: String,
    /// Most tree edges published per search (the first ones; the header tells the total).
    #[arg(long, default_value_t = 32768)]
    tree_max_edges: usize,
}

/// Maps kept to choose a plan's map from by stamp.
const MAPS_KEPT: usize = 8;

/// States kept to choose a plan's start from by stamp [ns].
const STATE_HISTORY_NS: u64 = 4_000_000_000;

/// A goal stamped further ahead of the newest state than this [ns] (another machine's clock) is
/// treated as stamped now.
const CLOCK_SKEW_NS: u64 = 500_000_000;

fn main() -> ExitCode {
    merlin_bus::node::exit_code("merlin-planning", run(&Args::parse()))
}

/// Why a plan is wanted.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Why {
    Goal,
    MapChanged,
    TrackerAsked,
}

struct Job {
    result: Receiver<(PlanOutcome, Vec<Grown>)>,
    goal: Goal,
    seed: u64,
    why: Why,
    trigger_ns: u64,
    start: VehicleState,
    started: Instant,
    /// The footprint the search checked (the extra margin dropped when the start lay in it).
    footprint: merlin_world::Footprint,
}

fn run(a: &Args) -> Result<()> {
    let mut robot: Robot = merlin_presets::robot(a.robot.as_deref())?;
    if !(a.steer_reserve.is_finite() && a.steer_reserve >= 0.0 && a.steer_reserve < robot.max_steer) {
        return Err(anyhow!("--steer-reserve: must be in [0, max_steer = {}), got {}", robot.max_steer, a.steer_reserve));
    }
    robot.max_steer -= a.steer_reserve;
    if !(a.extra_margin.is_finite() && a.extra_margin >= 0.0) {
        return Err(anyhow!("--extra-margin: must be >= 0 [m], got {}", a.extra_margin));
    }
    robot.safety_margin += a.extra_margin;
    if !(a.goal_margin.is_finite() && a.goal_margin > 0.0 && a.goal_margin <= 1.0) {
        return Err(anyhow!("--goal-margin: must be in (0, 1], got {}", a.goal_margin));
    }
    robot.validate().map_err(|e| anyhow!("--steer-reserve: {e}"))?;
    let mut cfg: PlannerConfig = merlin_presets::planner(&a.preset, a.config.as_deref())?;
    if let Some(t) = a.time_limit {
        cfg.time_limit = t;
    }
    cfg.validate().map_err(|e| anyhow!("--time-limit: {e}"))?;
    let mut node = Node::start("planning", &a.node)?;
    let mut maps = node.bus.subscriber::<Grid>(&topics::MAP)?;
    let mut updates = node.bus.subscriber::<Grid>(&topics::MAP_UPDATE)?;
    let mut states = node.bus.subscriber::<VehicleState>(&topics::STATE)?;
    let mut goals = node.bus.subscriber::<Goal>(&topics::GOAL)?;
    let mut replans = node.bus.subscriber::<VehicleState>(&topics::REPLAN)?;
    let traj_pub = node.bus.publisher::<Trajectory>(&topics::TRAJECTORY)?;
    let tree_pub = node.bus.publisher::<PlanTree>(&topics::PLAN_TREE)?;
    let mut tree_stamp = Stamper::default();
    let mut stamp = Stamper::default();

    // the planner on each of the last maps, by the map's stamp (newest last): a plan uses the
    // newest map stamped at or before its start state, so a replay picks the same one
    let mut planners: VecDeque<(u64, Planner)> = VecDeque::new();
    let mut states_seen: VecDeque<VehicleState> = VecDeque::new();
    let mut goal: Option<Goal> = None;
    let mut wanted: Option<(Why, u64)> = None;
    // a retry after a failed search starts where the failed one did (by then its state may have
    // left the history)
    let mut retry_from: Option<VehicleState> = None;
    let mut job: Option<Job> = None;
    let mut attempts = 0u32;
    let mut plan_id = 0u64;
    let mut current: Option<Trajectory> = None;
    // the footprint the current trajectory was planned for (the extra margin dropped when its
    // start lay in it): a new map is checked against that
    let mut current_footprint = robot.collision_footprint();
    let mut at = 0usize;
    node.status(Level::Warn, 10, "waiting for the map and odometry");

    while node.running() {
        node.tick();
        node.check(traj_pub.serve());
        node.check(tree_pub.serve());
        let cycle = Instant::now() + Duration::from_millis(20);

        // the map: a new one replaces the world; a collision ahead asks for a replan
        let mut new_grid = None;
        for sub in [&mut maps, &mut updates] {
            let (g, errors) = sub.latest();
            errors.iter().for_each(|e| node.report(e));
            if g.is_some() {
                new_grid = g;
            }
        }
        if let Some(g) = new_grid {
            match merlin_mapping::checker_from_message(&g, !a.unknown_free, robot.collision_footprint())
                .and_then(|checker| Planner::new(robot.clone(), cfg.clone(), checker).map_err(|e| e.to_string()))
            {
                Ok(p) => {
                    if let Some(t) = &current
                        && let Some(i) =
                            first_collision(&CollisionChecker::new(p.checker().world().clone(), current_footprint), &t.points, at)
                    {
                        let (x, y) = (t.points[i].x, t.points[i].y);
                        node.status_always(
                            Level::Warn,
                            3,
                            &format!("map changed: trajectory {plan_id} collides at ({x:.2}, {y:.2}); replanning"),
                        );
                        plan_id += 1;
                        let hold = Trajectory { info: header(&mut stamp, plan_id, goal.map(|g| g.pose), 0), points: Vec::new() };
                        node.check(traj_pub.publish(&hold));
                        current = None;
                        wanted = Some((Why::MapChanged, g.info.header.stamp_ns));
                        retry_from = None;
                        attempts = 0;
                    }
                    planners.push_back((g.info.header.stamp_ns, p));
                    if planners.len() > MAPS_KEPT {
                        planners.pop_front();
                    }
                }
                Err(e) => node.status_always(Level::Warn, 900, &format!("map rejected: {e}")),
            }
        }

        let (ss, errors) = states.drain();
        errors.iter().for_each(|e| node.report(e));
        for s in ss {
            match s.validate() {
                Ok(()) => {
                    if let Some(t) = &current {
                        at = progress(&t.points, at, s.pose.x, s.pose.y);
                    }
                    states_seen.push_back(s);
                }
                Err(e) => node.status_always(Level::Warn, 900, &format!("state rejected: {e}")),
            }
        }
        let newest_ns = states_seen.back().map_or(0, |s| s.header.stamp_ns);
        while states_seen.front().is_some_and(|s| s.header.stamp_ns + STATE_HISTORY_NS < newest_ns) {
            states_seen.pop_front();
        }

        let (gs, errors) = goals.drain();
        errors.iter().for_each(|e| node.report(e));
        for g in gs {
            match g.validate() {
                Ok(()) => {
                    node.status_always(Level::Ok, 1, &format!("goal ({:.2}, {:.2}, {:.2}) received", g.pose.x, g.pose.y, g.pose.theta));
                    goal = Some(g);
                    let mut trigger = g.header.stamp_ns;
                    if newest_ns > 0 && trigger > newest_ns + CLOCK_SKEW_NS {
                        node.status_always(Level::Warn, 1, "goal stamped ahead of the robot's clock: planning from the newest state");
                        trigger = newest_ns;
                    }
                    wanted = Some((Why::Goal, trigger));
                    retry_from = None;
                    attempts = 0;
                }
                Err(e) => node.status_always(Level::Error, 20, &format!("goal rejected: {e}")),
            }
        }
        let (rs, errors) = replans.drain();
        errors.iter().for_each(|e| node.report(e));
        if let Some(r) = rs.last()
            && goal.is_some()
        {
            node.status_always(Level::Warn, 4, &format!("tracker asks for a replan at ({:.2}, {:.2})", r.pose.x, r.pose.y));
            wanted = Some((Why::TrackerAsked, r.header.stamp_ns));
            retry_from = None;
            attempts = 0;
            current = None;
        }

        // start a plan when one is wanted, the map and state are known, and (for a replan) the robot stands
        if job.is_none()
            && let (Some((why, trigger_ns)), Some(g), false) = (wanted, goal, planners.is_empty())
        {
            if let Some(s) = retry_from.or_else(|| start_state(&states_seen, trigger_ns, why != Why::Goal))
                && let Some((map_ns, p)) = planners.iter().rev().find(|(t, _)| *t <= s.header.stamp_ns).or(planners.front())
            {
                let mut target = goal_of(&g);
                target.pos_tol *= a.goal_margin;
                target.yaw_tol = target.yaw_tol.map(|t| t * a.goal_margin);
                // the servo may stand beyond the planner's steering range (the tracker's reserve)
                let phi = s.phi.clamp(-robot.max_steer, robot.max_steer);
                let problem = Problem { start: State::new(s.pose.x, s.pose.y, s.pose.theta, phi), goal: target };
                // a start that collides only within the extra margin (the robot stands there, and
                // its own safety margin is free) is planned from with the robot's own margin
                let own_margin = || {
                    let mut r = p.robot().clone();
                    r.safety_margin = (r.safety_margin - a.extra_margin).max(0.0);
                    let checker = CollisionChecker::new(p.checker().world().clone(), r.collision_footprint());
                    Planner::new(r, p.config().clone(), checker).ok()
                };
                let (checked, p) = match p.validate_problem(&problem) {
                    Err(f @ merlin_planner::Failure::StartInCollision(..)) if a.extra_margin > 0.0 => match own_margin() {
                        Some(q) if q.validate_problem(&problem).is_ok() => {
                            node.status_always(
                                Level::Warn,
                                5,
                                "the start lies within the extra margin only: this plan keeps the robot's own safety margin",
                            );
                            (Ok(()), q)
                        }
                        _ => (Err(f), p.clone()),
                    },
                    r => (r, p.clone()),
                };
                match checked {
                    Err(f) => {
                        node.status_always(Level::Error, 20, &format!("goal rejected: {f}"));
                        wanted = None;
                        goal = None;
                    }
                    Ok(()) => {
                        let seed = a.seed + plan_id;
                        let (tx, rx) = channel();
                        // a retry searches without the geodesic guide (whose corridor may run
                        // through a passage too narrow to drive) and with twice the time
                        let unguided = || {
                            let mut c = p.config().clone();
                            c.guidance = None;
                            c.time_limit *= 2.0;
                            Planner::new(p.robot().clone(), c, p.checker().clone()).ok()
                        };
                        let worker = if attempts > 0 { unguided().unwrap_or_else(|| p.clone()) } else { p.clone() };
                        let keep_tree = a.tree != "none";
                        std::thread::spawn(move || {
                            let mut grown = Vec::new();
                            let t0 = Instant::now();
                            let clock = || t0.elapsed().as_secs_f64();
                            let out = worker.plan_observed(&problem, seed, &clock, &mut |g| {
                                if keep_tree {
                                    grown.push(Grown::from(g));
                                }
                            });
                            let _ = tx.send((out, grown));
                        });
                        let how = if attempts > 0 { ", unguided retry" } else { "" };
                        node.status(
                            Level::Ok,
                            1,
                            &format!("planning (seed {seed}{how}; start stamped {}, map stamped {map_ns})", s.header.stamp_ns),
                        );
                        let footprint = *p.checker().footprint();
                        job = Some(Job { result: rx, goal: g, seed, why, trigger_ns, start: s, started: Instant::now(), footprint });
                        wanted = None;
                        retry_from = None;
                    }
                }
            }
        } else if wanted.is_some() && job.is_none() && (planners.is_empty() || states_seen.is_empty()) {
            node.status(Level::Warn, 10, "waiting for the map and odometry");
        }

        // a finished plan
        if let Some(j) = &job
            && let Ok((out, grown)) = j.result.try_recv()
        {
            let finished = job.take();
            plan_id += 1;
            if a.tree != "none"
                && let Some((_, p)) = planners.back()
            {
                let edges = tree_edges(&grown, p.robot(), p.config().dt, a.tree_max_edges, a.tree == "samples");
                let info = PlanTreeHeader {
                    header: tree_stamp.next(Frame::Map),
                    plan_id,
                    iterations: out.stats.iterations,
                    edges_total: grown.len() as u64,
                    with_samples: a.tree == "samples",
                };
                node.check(tree_pub.publish(&PlanTree { info, edges }));
            }
            match (finished, planners.back().map(|(_, p)| p), out.result) {
                (None, _, _) | (_, None, _) => {}
                // the goal changed while this search ran: its result is for a goal nobody wants
                (Some(j), Some(_), _) if !goal.is_some_and(|g| same_goal(&g, &j.goal)) => {
                    node.status(Level::Ok, 1, "a search for a superseded goal ended: result dropped");
                }
                (Some(j), Some(p), Ok(traj))
                    if first_collision(
                        &CollisionChecker::new(p.checker().world().clone(), j.footprint),
                        &to_points(&traj.samples(p.robot(), p.config().dt)),
                        0,
                    )
                    .is_some() =>
                {
                    // the map changed while this search ran, and the result crosses what was found
                    node.status_always(Level::Warn, 3, &format!("plan {plan_id} collides with the map updated meanwhile; replanning"));
                    // on the newest map, from the first state after it
                    wanted = Some((j.why, planners.back().map_or(j.trigger_ns, |(t, _)| *t)));
                }
                (Some(j), Some(p), Ok(traj)) => {
                    let samples = traj.samples(p.robot(), p.config().dt);
                    let points = to_points(&samples);
                    let length = traj.length(p.robot(), p.config().dt);
                    let msg = Trajectory { info: header(&mut stamp, plan_id, Some(j.goal.pose), j.seed), points };
                    node.check(traj_pub.publish(&msg));
                    node.status_always(
                        Level::Ok,
                        2,
                        &format!(
                            "trajectory {plan_id} published ({:?}): {length:.2} m, {:.1} s, {} points, planned in {:.3} s",
                            j.why,
                            traj.duration(),
                            msg.points.len(),
                            j.started.elapsed().as_secs_f64()
                        ),
                    );
                    at = 0;
                    current = Some(msg);
                    current_footprint = j.footprint;
                }
                (Some(j), Some(_), Err(f)) => {
                    attempts += 1;
                    if attempts < a.attempts && !f.is_bad_input() {
                        node.status_always(Level::Warn, 21, &format!("no solution ({f}); trying again"));
                        wanted = Some((j.why, j.trigger_ns));
                        retry_from = Some(j.start);
                    } else {
                        node.status_always(Level::Error, 21, &format!("no solution after {attempts} attempts: {f}"));
                        goal = None;
                    }
                }
            }
        }
        node.sleep_until(cycle);
    }
    Ok(())
}

/// The same goal region (a goal sent again has a new header, not a new meaning).
fn same_goal(a: &Goal, b: &Goal) -> bool {
    a.pose == b.pose && a.pos_tol == b.pos_tol && a.yaw_tol == b.yaw_tol && a.heading_free == b.heading_free
}

fn header(stamp: &mut Stamper, plan_id: u64, goal: Option<Pose2>, seed: u64) -> TrajectoryHeader {
    TrajectoryHeader { header: stamp.next(Frame::Map), plan_id, goal: goal.unwrap_or_default(), seed }
}
