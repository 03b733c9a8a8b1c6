//! `merlin plan`: load a map, build the planner and the problem, plan, report.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use merlin_maps::{LoadOptions, LoadedMap};
use merlin_planner::{Goal, Planner, PlannerConfig, Problem, Robot, State};
use merlin_world::CollisionChecker;

use crate::{clock, report, svg};
use merlin_presets as presets;

/// Options of `merlin plan`.
#[derive(Args, Debug, Clone)]
pub struct PlanArgs {
    /// Scene `.json`, map_server `.yaml` or MovingAI `.map`.
    #[arg(long)]
    pub map: PathBuf,
    /// Start pose X,Y,THETA [m, m, rad] (default: the scene's).
    #[arg(long, allow_hyphen_values = true)]
    pub start: Option<String>,
    /// Goal pose X,Y,THETA [m, m, rad] (default: the scene's).
    #[arg(long, allow_hyphen_values = true)]
    pub goal: Option<String>,
    /// Planner preset: default, paper, paper-adaptive, paper-connect, paper-shortcut, paper-guided.
    #[arg(long, default_value = "default")]
    pub preset: String,
    /// Planner settings file (TOML with a [planner] table); replaces --preset.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Robot file (TOML with a [robot] table); default MERLIN. A scene's robot block wins.
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Wall-clock budget [s] (default: the preset's).
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Iteration budget (default: the preset's).
    #[arg(long)]
    pub max_iterations: Option<u64>,
    /// Cell size [m] of a MovingAI map.
    #[arg(long)]
    pub cell_size: Option<f64>,
    /// Treat unknown cells as free (default: obstacles).
    #[arg(long)]
    pub unknown_free: bool,
    /// Goal position tolerance [m] (default: the scene's, else 0.5).
    #[arg(long)]
    pub pos_tol: Option<f64>,
    /// Goal heading tolerance [rad] (default: the scene's, else 0.785; negative: ignore heading).
    #[arg(long, allow_hyphen_values = true)]
    pub yaw_tol: Option<f64>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Also draw the map and the trajectory into this SVG file.
    #[arg(long)]
    pub svg: Option<PathBuf>,
}

/// Everything needed to plan on one map.
pub struct Setup {
    /// The map as loaded.
    pub map: LoadedMap,
    /// The planner.
    pub planner: Planner,
    /// The problem.
    pub problem: Problem,
    /// Stage time: wall-clock seconds to load the map and build the planner, the distance field excluded.
    pub load_seconds: f64,
    /// Stage time: wall-clock seconds of the map's distance field.
    pub field_seconds: f64,
}

/// Parses `X,Y,THETA`.
pub fn parse_pose(what: &str, s: &str) -> Result<(f64, f64, f64)> {
    let v: Vec<&str> = s.split(',').map(str::trim).collect();
    if v.len() != 3 {
        bail!("--{what}: expected X,Y,THETA, got {s:?}");
    }
    let mut out = [0.0; 3];
    for (i, (t, name)) in v.iter().zip(["X", "Y", "THETA"]).enumerate() {
        out[i] = t.parse::<f64>().map_err(|_| anyhow!("--{what}: {name} is not a number: {t:?}"))?;
        if !out[i].is_finite() {
            bail!("--{what}: {name} must be finite, got {t}");
        }
    }
    Ok((out[0], out[1], out[2]))
}

/// Loads the map and builds the planner and the problem from `a`.
pub fn setup(a: &PlanArgs, map_path: &Path) -> Result<Setup> {
    let t0 = std::time::Instant::now();
    let (map, planner) = load_planner(a, map_path)?;
    let field_seconds = map.world.field.seconds;
    let load_seconds = t0.elapsed().as_secs_f64() - field_seconds;
    let (start, goal) = problem_of(a, &map)?;
    Ok(Setup { map, planner, problem: Problem { start, goal }, load_seconds, field_seconds })
}

/// Loads the map and builds the planner from `a` (preset, robot, budgets), without a problem.
pub fn load_planner(a: &PlanArgs, map_path: &Path) -> Result<(LoadedMap, Planner)> {
    let map = merlin_maps::load(map_path, LoadOptions { unknown_is_obstacle: !a.unknown_free, cell_size: a.cell_size })?;
    let mut cfg: PlannerConfig = presets::planner(&a.preset, a.config.as_deref())?;
    let base = presets::robot(a.robot.as_deref())?;
    let robot: Robot = match map.scene.as_ref().and_then(|s| s.robot) {
        Some(r) => r.to_robot(&base),
        None => base,
    };
    robot.validate().map_err(|e| anyhow!("{}: {e}", map_path.display()))?;
    if let Some(p) = map.scene.as_ref().and_then(|s| s.planning)
        && let Some(dt) = p.dt
    {
        cfg.dt = dt;
    }
    if let Some(t) = a.time_limit {
        cfg.time_limit = t;
    }
    if let Some(n) = a.max_iterations {
        cfg.max_iterations = n;
    }
    let checker = CollisionChecker::new(Arc::new(map.world.clone()), robot.collision_footprint());
    let planner = Planner::new(robot, cfg, checker).map_err(|e| anyhow!("{e}"))?;
    Ok((map, planner))
}

fn problem_of(a: &PlanArgs, map: &LoadedMap) -> Result<(State, Goal)> {
    let scene = map.scene.as_ref();
    let start = match (&a.start, scene) {
        (Some(s), _) => {
            let (x, y, t) = parse_pose("start", s)?;
            State::new(x, y, t, 0.0)
        }
        (None, Some(s)) => State::new(s.start.x, s.start.y, s.start.theta, s.start.phi),
        (None, None) => bail!("--start X,Y,THETA is required for a map without its own start"),
    };
    let (gx, gy, gt) = match (&a.goal, scene) {
        (Some(g), _) => parse_pose("goal", g)?,
        (None, Some(s)) => (s.goal.x, s.goal.y, s.goal.theta),
        (None, None) => bail!("--goal X,Y,THETA is required for a map without its own goal"),
    };
    let pos_tol = a.pos_tol.or(scene.map(|s| s.goal.pos_tol)).unwrap_or(0.5);
    let yaw_tol = match a.yaw_tol {
        Some(t) if t < 0.0 => None,
        Some(t) => Some(t),
        None => match scene {
            Some(s) => s.goal.yaw_tol,
            None => Some(std::f64::consts::FRAC_PI_4),
        },
    };
    Ok((start, Goal { x: gx, y: gy, theta: gt, pos_tol, yaw_tol }))
}

/// Runs `merlin plan`.
pub fn run_plan(a: &PlanArgs) -> Result<ExitCode> {
    let s = setup(a, &a.map).with_context(|| "cannot set up the plan".to_string())?;
    let mut tree = Vec::new();
    let mut out = if a.svg.is_some() {
        s.planner.plan_observed(&s.problem, a.seed, &clock::thread_cpu_seconds, &mut |g| {
            tree.push([g.parent.x, g.parent.y, g.child.x, g.child.y])
        })
    } else {
        s.planner.plan_with_clock(&s.problem, a.seed, &clock::thread_cpu_seconds)
    };
    out.stats.load_seconds = Some(s.load_seconds);
    out.stats.distance_field_seconds = Some(s.field_seconds);
    let rep = report::PlanReport::new(&s.planner, &s.problem, &out, a.seed, &a.map);
    if a.json {
        println!("{}", serde_json::to_string(&rep)?);
    } else {
        report::print_text(&rep);
    }
    if let Some(path) = &a.svg {
        let picture = svg::render(&s.map.world, s.planner.robot(), &s.problem, &rep, &tree);
        std::fs::write(path, picture).with_context(|| format!("{}: cannot write", path.display()))?;
    }
    match &out.result {
        Ok(_) => Ok(ExitCode::SUCCESS),
        Err(f) if f.is_bad_input() => {
            eprintln!("merlin: error: {}: {f}", a.map.display());
            Ok(ExitCode::from(1))
        }
        Err(_) => Ok(ExitCode::from(2)),
    }
}
