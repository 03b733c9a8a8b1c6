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
//! The decisions are `merlin_planning::node::PlanningNode`'s (unit-tested there); this process
//! reads the bus, hands it each message, runs its searches on a worker thread and carries out
//! what it answers. Status codes: `merlin_interfaces::PlanningStatus`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use clap::Parser;
use merlin_bus::node::Stamper;
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::{
    BusStatus, ClearRequest, Frame, Goal, Grid, Level, PlanTree, PlanTreeHeader, ReplanRequest, Trajectory, VehicleState, topics,
};
use merlin_mapping::{MapCopy, follow_map};
use merlin_planner::{PlanOutcome, PlannerConfig, Robot};
use merlin_planning::node::{Action, PlanningNode, Search, Settings};
use merlin_planning::recovery::RecoveryConfig;
use merlin_planning::tree::{Grown, tree_edges};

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
    #[arg(long, default_value_t = merlin_planning::STEER_RESERVE)]
    steer_reserve: f64,
    /// Clearance [m] added to the robot's safety margin for plans the robot will drive: the
    /// tracker's error in tight turns must not reach the obstacles.
    #[arg(long, default_value_t = merlin_planning::EXTRA_MARGIN)]
    extra_margin: f64,
    /// Plans end within this fraction of the goal's tolerances, leaving the rest for the
    /// tracker's error, so the robot itself ends inside the goal region.
    #[arg(long, default_value_t = 0.5)]
    goal_margin: f64,
    /// Plans end on the goal pose itself where a curve from a state this many metres of
    /// driving before the end reaches it, free (0: anywhere in the goal region); a preset's own
    /// [planner.finish] stays.
    #[arg(long, default_value_t = 5.0)]
    approach_back: f64,
    /// ... preferably with a straight this long into the pose [m], on which the tracker
    /// settles (0: any curve).
    #[arg(long, default_value_t = 1.2)]
    approach_straight: f64,
    /// A start or goal within the safety margin (its real footprint free) is planned out of or
    /// into with the margin growing back over this many metres about it.
    #[arg(long, default_value_t = 1.0)]
    relief_length: f64,
    /// Recovery behaviours (TOML with a [recovery] table; default config/nodes/recovery.toml):
    /// what is tried, in order, when a search fails, before the goal is given up.
    #[arg(long)]
    recovery: Option<PathBuf>,
    /// What of each search goes out on `plan_tree`: `none`, `edges` (the tree), or `samples`
    /// (each edge with the random sample it was grown toward).
    #[arg(long, default_value = "edges", value_parser = ["none", "edges", "samples"])]
    tree: String,
    /// Most tree edges published per search (the first ones; the header tells the total).
    #[arg(long, default_value_t = 32768)]
    tree_max_edges: usize,
}

fn main() -> ExitCode {
    merlin_bus::node::exit_code("merlin-planning", run(&Args::parse()))
}

/// The node's settings from the options, checked.
fn settings(a: &Args) -> Result<Settings> {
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
    if !(a.relief_length.is_finite() && a.relief_length > 0.0) {
        return Err(anyhow!("--relief-length: must be > 0 [m], got {}", a.relief_length));
    }
    robot.validate().map_err(|e| anyhow!("--steer-reserve: {e}"))?;
    let mut planner: PlannerConfig = merlin_presets::planner(&a.preset, a.config.as_deref())?;
    if let Some(t) = a.time_limit {
        planner.time_limit = t;
    }
    if !(a.approach_back.is_finite() && a.approach_back >= 0.0) {
        return Err(anyhow!("--approach-back: must be >= 0 [m], got {}", a.approach_back));
    }
    if !(a.approach_straight.is_finite() && a.approach_straight >= 0.0) {
        return Err(anyhow!("--approach-straight: must be >= 0 [m], got {}", a.approach_straight));
    }
    if planner.finish.is_none() && a.approach_back > 0.0 {
        planner.finish = Some(merlin_planner::config::Finish::new(a.approach_back, a.approach_straight));
    }
    planner.validate().map_err(|e| anyhow!("planner settings (--preset or --config, --time-limit): {e}"))?;
    let recovery: RecoveryConfig = merlin_presets::node_table(a.recovery.as_deref(), "recovery", merlin_presets::RECOVERY)?;
    let file = a.recovery.as_ref().map_or(merlin_presets::RECOVERY.0.to_string(), |p| p.display().to_string());
    recovery.validate().map_err(|e| anyhow!("{file}: {e}"))?;
    Ok(Settings {
        robot,
        planner,
        seed: a.seed,
        unknown_free: a.unknown_free,
        relief_length: a.relief_length,
        goal_margin: a.goal_margin,
        extra_margin: a.extra_margin,
        recovery,
    })
}

/// A search on its worker thread.
struct Running {
    result: Receiver<(PlanOutcome, Vec<Grown>)>,
    started: Instant,
    /// The id its trajectory gets (its tree's too).
    plan_id: u64,
}

fn spawn(s: Search, keep_tree: bool) -> Running {
    let (tx, rx) = channel();
    let plan_id = s.plan_id;
    std::thread::spawn(move || {
        let mut grown = Vec::new();
        let t0 = Instant::now();
        let clock = || t0.elapsed().as_secs_f64();
        let out = s.planner.plan_observed(&s.problem, s.seed, &clock, &mut |g| {
            if keep_tree {
                grown.push(Grown::from(g));
            }
        });
        let _ = tx.send((out, grown));
    });
    Running { result: rx, started: Instant::now(), plan_id }
}

fn run(a: &Args) -> Result<()> {
    let mut planning = PlanningNode::new(settings(a)?);
    let mut node = Node::start("planning", &a.node)?;
    node.stop_deadline(merlin_bus::node::STOP_DEADLINE);
    let mut maps = node.bus.subscriber::<Grid>(&topics::MAP)?;
    let mut updates = node.bus.subscriber::<Grid>(&topics::MAP_UPDATE)?;
    let mut states = node.bus.subscriber::<VehicleState>(&topics::STATE)?;
    let mut goals = node.bus.subscriber::<Goal>(&topics::GOAL)?;
    let mut replans = node.bus.subscriber::<ReplanRequest>(&topics::REPLAN)?;
    let traj_pub = node.bus.publisher::<Trajectory>(&topics::TRAJECTORY)?;
    let tree_pub = node.bus.publisher::<PlanTree>(&topics::PLAN_TREE)?;
    let clear_pub = node.bus.publisher::<ClearRequest>(&topics::MAP_CLEAR)?;
    let (mut stamp, mut tree_stamp, mut clear_stamp) = (Stamper::default(), Stamper::default(), Stamper::default());
    let mut search: Option<Running> = None;
    let mut map_copy = MapCopy::default();
    let mut actions = planning.on_start();
    while node.running() {
        node.tick();
        node.check(traj_pub.serve());
        node.check(tree_pub.serve());
        let cycle = Instant::now() + Duration::from_millis(20);
        if let Some(g) = follow_map(&mut node, &mut map_copy, &mut maps, &mut updates) {
            actions.extend(planning.on_map(g));
        }
        let (ss, errors) = states.drain();
        errors.iter().for_each(|e| node.report(e));
        for s in ss {
            match s.validate() {
                Ok(()) => planning.on_state(s),
                Err(e) => node.status_always(Level::Warn, BusStatus::BadMessage, &format!("state rejected: {e}")),
            }
        }
        let (gs, errors) = goals.drain();
        errors.iter().for_each(|e| node.report(e));
        for g in gs {
            match g.validate() {
                Ok(()) => actions.extend(planning.on_goal(g)),
                Err(e) => node.status_always(Level::Error, merlin_interfaces::PlanningStatus::GoalRejected, &format!("goal rejected: {e}")),
            }
        }
        let (rs, errors) = replans.drain();
        errors.iter().for_each(|e| node.report(e));
        if let Some(r) = rs.last() {
            match r.validate() {
                Ok(()) => actions.extend(planning.on_replan(*r)),
                Err(e) => node.status_always(Level::Warn, BusStatus::BadMessage, &format!("replan request rejected: {e}")),
            }
        }
        if let Some(r) = &search
            && let Ok((out, grown)) = r.result.try_recv()
        {
            let (seconds, plan_id) = (r.started.elapsed().as_secs_f64(), r.plan_id);
            search = None;
            if a.tree != "none"
                && let Some(p) = planning.newest_planner()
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
            actions.extend(planning.on_search_done(out, seconds));
        }
        actions.extend(planning.on_tick());
        for action in actions.drain(..) {
            match action {
                Action::Status(r) => node.say(&r),
                Action::Publish(mut t) => {
                    t.info.header = stamp.next(Frame::Map);
                    node.check(traj_pub.publish(&t));
                }
                Action::Search(s) => search = Some(spawn(*s, a.tree != "none")),
                Action::Clear(mut c) => {
                    c.header = clear_stamp.next(Frame::Map);
                    node.check(clear_pub.publish(&c));
                }
            }
        }
        node.sleep_until(cycle);
    }
    Ok(())
}
