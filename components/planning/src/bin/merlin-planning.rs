//! `merlin-planning`: plans when a goal arrives and publishes the trajectory; replans when a map
//! update makes the rest of the trajectory collide (publishing an empty "hold" trajectory first,
//! so the tracker stops), or when the tracker asks on `replan`. The planner runs on a worker
//! thread: the node keeps its heartbeat and reads the bus while it searches.
//!
//! Status codes: 1 planning, 2 trajectory published, 3 replanning (map changed),
//! 4 replanning (tracker asked), 10 waiting for map or odometry, 20 goal rejected, 21 no
//! solution, 900 bad message.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use clap::Parser;
use merlin_bus::node::Stamper;
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::{Frame, Goal, Grid, Level, Pose2, Trajectory, TrajectoryHeader, VehicleState, topics};
use merlin_planner::{PlanOutcome, Planner, PlannerConfig, Problem, Robot, State};
use merlin_planning::{first_collision, goal_of, progress, to_points};
use merlin_world::{CollisionChecker, World};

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
}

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
    result: Receiver<PlanOutcome>,
    goal: Goal,
    seed: u64,
    why: Why,
    started: Instant,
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
    let mut stamp = Stamper::default();

    let mut planner: Option<Planner> = None;
    let mut state: Option<VehicleState> = None;
    let mut goal: Option<Goal> = None;
    let mut wanted: Option<Why> = None;
    let mut job: Option<Job> = None;
    let mut attempts = 0u32;
    let mut plan_id = 0u64;
    let mut current: Option<Trajectory> = None;
    let mut at = 0usize;
    node.status(Level::Warn, 10, "waiting for the map and odometry");

    while node.running() {
        node.tick();
        node.check(traj_pub.serve());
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
            match merlin_mapping::grid_from_message(&g).map_err(|e| e.to_string()).and_then(|grid| {
                let world = World::from_grid(grid, !a.unknown_free).map_err(|e| e.to_string())?;
                let checker = CollisionChecker::new(Arc::new(world), robot.collision_footprint());
                Planner::new(robot.clone(), cfg.clone(), checker).map_err(|e| e.to_string())
            }) {
                Ok(p) => {
                    if let Some(t) = &current
                        && let Some(i) = first_collision(p.checker(), &t.points, at)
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
                        wanted = Some(Why::MapChanged);
                        attempts = 0;
                    }
                    planner = Some(p);
                }
                Err(e) => node.status_always(Level::Warn, 900, &format!("map rejected: {e}")),
            }
        }

        let (s, errors) = states.latest();
        errors.iter().for_each(|e| node.report(e));
        if let Some(s) = s {
            match s.validate() {
                Ok(()) => {
                    if let Some(t) = &current {
                        at = progress(&t.points, at, s.pose.x, s.pose.y);
                    }
                    state = Some(s);
                }
                Err(e) => node.status_always(Level::Warn, 900, &format!("state rejected: {e}")),
            }
        }

        let (gs, errors) = goals.drain();
        errors.iter().for_each(|e| node.report(e));
        for g in gs {
            match g.validate() {
                Ok(()) => {
                    node.status_always(Level::Ok, 1, &format!("goal ({:.2}, {:.2}, {:.2}) received", g.pose.x, g.pose.y, g.pose.theta));
                    goal = Some(g);
                    wanted = Some(Why::Goal);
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
            wanted = Some(Why::TrackerAsked);
            attempts = 0;
            current = None;
        }

        // start a plan when one is wanted, the map and state are known, and (for a replan) the robot stands
        if job.is_none()
            && let (Some(why), Some(g), Some(p), Some(s)) = (wanted, goal, planner.as_ref(), state)
        {
            let standing = s.v.abs() < 1e-3;
            if why == Why::Goal || standing {
                let mut target = goal_of(&g);
                target.pos_tol *= a.goal_margin;
                target.yaw_tol = target.yaw_tol.map(|t| t * a.goal_margin);
                // the servo may stand beyond the planner's steering range (the tracker's reserve)
                let phi = s.phi.clamp(-robot.max_steer, robot.max_steer);
                let problem = Problem { start: State::new(s.pose.x, s.pose.y, s.pose.theta, phi), goal: target };
                match p.validate_problem(&problem) {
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
                        std::thread::spawn(move || {
                            let _ = tx.send(worker.plan(&problem, seed));
                        });
                        let how = if attempts > 0 { ", unguided retry" } else { "" };
                        node.status(Level::Ok, 1, &format!("planning (seed {seed}{how})"));
                        job = Some(Job { result: rx, goal: g, seed, why, started: Instant::now() });
                        wanted = None;
                    }
                }
            }
        } else if wanted.is_some() && job.is_none() && (planner.is_none() || state.is_none()) {
            node.status(Level::Warn, 10, "waiting for the map and odometry");
        }

        // a finished plan
        if let Some(j) = &job
            && let Ok(out) = j.result.try_recv()
        {
            let finished = job.take();
            plan_id += 1;
            match (finished, planner.as_ref(), out.result) {
                (None, _, _) | (_, None, _) => {}
                // the goal changed while this search ran: its result is for a goal nobody wants
                (Some(j), Some(_), _) if !goal.is_some_and(|g| same_goal(&g, &j.goal)) => {
                    node.status(Level::Ok, 1, "a search for a superseded goal ended: result dropped");
                }
                (Some(j), Some(p), Ok(traj))
                    if first_collision(p.checker(), &to_points(&traj.samples(p.robot(), p.config().dt)), 0).is_some() =>
                {
                    // the map changed while this search ran, and the result crosses what was found
                    node.status_always(Level::Warn, 3, &format!("plan {plan_id} collides with the map updated meanwhile; replanning"));
                    wanted = Some(j.why);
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
                }
                (Some(j), Some(_), Err(f)) => {
                    attempts += 1;
                    if attempts < a.attempts && !f.is_bad_input() {
                        node.status_always(Level::Warn, 21, &format!("no solution ({f}); trying again"));
                        wanted = Some(j.why);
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
