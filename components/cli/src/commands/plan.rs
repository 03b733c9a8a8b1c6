//! `merlin plan`: load a map, build the planner and the problem, plan, report (text or JSON, and
//! an SVG picture when asked for).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;
use merlin_evaluation::scene::{PlannerChoice, SceneArgs, Setup};
use merlin_evaluation::{clock, report, svg};

/// Options of `merlin plan`.
#[derive(Args, Debug, Clone)]
pub struct PlanArgs {
    /// Scene `.json`, map_server `.yaml` or MovingAI `.map`.
    #[arg(long)]
    pub map: PathBuf,
    /// The start, goal, tolerances, cell size and robot, where the scene's own are not wanted.
    #[command(flatten)]
    pub problem: SceneArgs,
    /// Planner preset (`merlin_presets::PRESETS`: default, paper, rrt-star, hybrid-astar, ...).
    #[arg(long, default_value = "default")]
    pub preset: String,
    /// Planner settings file (TOML with a [planner] table); replaces --preset.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Wall-clock budget [s] (default: the preset's).
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Iteration budget (default: the preset's).
    #[arg(long)]
    pub max_iterations: Option<u64>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Also draw the map and the trajectory into this SVG file.
    #[arg(long)]
    pub svg: Option<PathBuf>,
}

/// Runs `merlin plan`.
pub fn run(a: &PlanArgs) -> Result<ExitCode> {
    let choice =
        PlannerChoice { preset: a.preset.clone(), config: a.config.clone(), time_limit: a.time_limit, max_iterations: a.max_iterations };
    let s = Setup::load(&a.map, &a.problem, &choice).with_context(|| "cannot set up the plan".to_string())?;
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
