//! A map and the options a user gives with it, resolved into a problem in one place: the rule for
//! a scene's defaults (its own start, goal, tolerances and robot) that `merlin plan`, `bench`,
//! `bench-track`, `tune` and `run` share.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Result, anyhow, bail};
use clap::Args;
use merlin_maps::{LoadOptions, LoadedMap};
use merlin_planner::{Goal, Planner, PlannerConfig, Problem, Robot, State};
use merlin_presets as presets;
use merlin_presets::parse_pose;
use merlin_world::CollisionChecker;

/// How a map becomes a problem: each option, when given, wins over the scene's own value.
#[derive(Args, Debug, Clone, Default)]
pub struct SceneArgs {
    /// Start pose X,Y,THETA [m, m, rad] (default: the scene's; required for other maps).
    #[arg(long, allow_hyphen_values = true)]
    pub start: Option<String>,
    /// Goal pose X,Y,THETA [m, m, rad] (default: the scene's; required for other maps).
    #[arg(long, allow_hyphen_values = true)]
    pub goal: Option<String>,
    /// Goal position tolerance [m] (default: the scene's, else 0.5).
    #[arg(long)]
    pub pos_tol: Option<f64>,
    /// Goal heading tolerance [rad] (default: the scene's, else 0.785; negative: any heading).
    #[arg(long, allow_hyphen_values = true)]
    pub yaw_tol: Option<f64>,
    /// Cell size [m] of a MovingAI map.
    #[arg(long)]
    pub cell_size: Option<f64>,
    /// Treat unknown cells as free (default: obstacles).
    #[arg(long)]
    pub unknown_free: bool,
    /// Robot file (TOML with a [robot] table); default MERLIN. A scene's robot block wins.
    #[arg(long)]
    pub robot: Option<PathBuf>,
}

/// Which planner settings: a shipped preset or a file, with budgets overridden.
#[derive(Debug, Clone)]
pub struct PlannerChoice {
    /// The shipped preset's name (used when `config` is `None`).
    pub preset: String,
    /// A settings file (TOML with a [planner] table), in place of the preset.
    pub config: Option<PathBuf>,
    /// The wall-clock budget [s] (default: the settings').
    pub time_limit: Option<f64>,
    /// The iteration budget (default: the settings').
    pub max_iterations: Option<u64>,
}

impl PlannerChoice {
    /// The shipped preset `name` with its own budgets.
    pub fn preset(name: &str) -> Self {
        Self { preset: name.to_string(), config: None, time_limit: None, max_iterations: None }
    }
}

/// A start and a goal region, resolved from the options and the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Endpoints {
    /// The start (its steering angle the scene's, else 0).
    pub start: State,
    /// The goal region.
    pub goal: Goal,
}

impl SceneArgs {
    /// The map's load options.
    pub fn load_options(&self) -> LoadOptions {
        LoadOptions { unknown_is_obstacle: !self.unknown_free, cell_size: self.cell_size }
    }

    /// Loads `path`.
    pub fn load(&self, path: &Path) -> Result<LoadedMap> {
        Ok(merlin_maps::load(path, self.load_options())?)
    }

    /// The start and goal: each option given wins, else the scene's own, else an error naming
    /// the option.
    pub fn endpoints(&self, map: &LoadedMap) -> Result<Endpoints> {
        let scene = map.scene.as_ref();
        let start = match (&self.start, scene) {
            (Some(s), _) => {
                let (x, y, t) = parse_pose("start", s)?;
                State::new(x, y, t, 0.0)
            }
            (None, Some(s)) => State::new(s.start.x, s.start.y, s.start.theta, s.start.phi),
            (None, None) => bail!("--start X,Y,THETA is required for a map without its own start"),
        };
        let (x, y, theta) = match (&self.goal, scene) {
            (Some(g), _) => parse_pose("goal", g)?,
            (None, Some(s)) => (s.goal.x, s.goal.y, s.goal.theta),
            (None, None) => bail!("--goal X,Y,THETA is required for a map without its own goal"),
        };
        let pos_tol = self.pos_tol.or(scene.map(|s| s.goal.pos_tol)).unwrap_or(0.5);
        let yaw_tol = match self.yaw_tol {
            Some(t) if t < 0.0 => None,
            Some(t) => Some(t),
            None => scene.map_or(Some(std::f64::consts::FRAC_PI_4), |s| s.goal.yaw_tol),
        };
        Ok(Endpoints { start, goal: Goal { x, y, theta, pos_tol, yaw_tol } })
    }

    /// The robot: `--robot` (else MERLIN), with the scene's robot block over it.
    pub fn robot(&self, map: &LoadedMap, path: &Path) -> Result<Robot> {
        let base = presets::robot(self.robot.as_deref())?;
        let robot = match map.scene.as_ref().and_then(|s| s.robot) {
            Some(r) => r.to_robot(&base),
            None => base,
        };
        robot.validate().map_err(|e| anyhow!("{}: {e}", path.display()))?;
        Ok(robot)
    }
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

impl Setup {
    /// Loads the map at `path`, builds the planner and resolves the problem.
    pub fn load(path: &Path, scene: &SceneArgs, choice: &PlannerChoice) -> Result<Self> {
        let t0 = std::time::Instant::now();
        let (map, planner) = load_planner(path, scene, choice)?;
        let field_seconds = map.world.field.seconds;
        let load_seconds = t0.elapsed().as_secs_f64() - field_seconds;
        let e = scene.endpoints(&map)?;
        Ok(Self { map, planner, problem: Problem { start: e.start, goal: e.goal }, load_seconds, field_seconds })
    }
}

/// Loads the map at `path` and builds the planner (settings, robot, budgets, the scene's δt),
/// without a problem.
pub fn load_planner(path: &Path, scene: &SceneArgs, choice: &PlannerChoice) -> Result<(LoadedMap, Planner)> {
    let map = scene.load(path)?;
    let mut cfg: PlannerConfig = presets::planner(&choice.preset, choice.config.as_deref())?;
    let robot = scene.robot(&map, path)?;
    if let Some(dt) = map.scene.as_ref().and_then(|s| s.planning).and_then(|p| p.dt) {
        cfg.dt = dt;
    }
    if let Some(t) = choice.time_limit {
        cfg.time_limit = t;
    }
    if let Some(n) = choice.max_iterations {
        cfg.max_iterations = n;
    }
    let checker = CollisionChecker::new(Arc::new(map.world.clone()), robot.collision_footprint());
    let planner = Planner::new(robot, cfg, checker).map_err(|e| anyhow!("{e}"))?;
    Ok((map, planner))
}
