//! `merlin bench-track`: the three-stage tracker against open loop, pure pursuit (plain and
//! regulated) and Stanley, in closed loop with the simulated rover's model mismatch, on scenes
//! and maps. Each run plans a trajectory (seeded), then every controller follows that same
//! trajectory with the same noise seed; replans (stage 3) come from the same planner.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use crate::closed_loop::{Episode, Localise, Outcome, Push, run};
use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use merlin_bridge::SimConfig;
use merlin_interfaces::TrajectoryPoint;
use merlin_planner::{Planner, Problem, State};
use merlin_tracking::baselines::{OpenLoop, PurePursuit, Stanley};
use merlin_tracking::{Controller, Tracker, TrackerConfig, Vehicle};
use merlin_world::CollisionChecker;
use serde::Serialize;

use crate::clock;
use crate::scene::{PlannerChoice, SceneArgs, Setup};
use crate::stats::median;

/// The controllers, in table order.
pub const CONTROLLERS: &[&str] = &["open_loop", "pure_pursuit", "regulated_pure_pursuit", "stanley", "three_stage"];

/// Options of `merlin bench-track`.
#[derive(Args, Debug, Clone)]
pub struct BenchTrackArgs {
    /// Scene or map files (maps need --start and --goal; scenes use their own).
    #[arg(long, num_args = 1.., required = true)]
    pub scene: Vec<PathBuf>,
    /// Runs per scene; run i plans with seed SEED + i and simulates with noise seed SEED + i.
    #[arg(long, default_value_t = 20)]
    pub runs: usize,
    /// First seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Controllers to compare (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = CONTROLLERS.iter().map(|s| s.to_string()))]
    pub controllers: Vec<String>,
    /// Planner preset.
    #[arg(long, default_value = "default")]
    pub preset: String,
    /// CPU-time budget of each plan and replan [s] (the margin makes narrow passages harder than
    /// the preset's budget assumes).
    #[arg(long, default_value_t = 10.0)]
    pub time_limit: f64,
    /// Steering reserve [rad]: trajectories are planned with the largest steering angle reduced
    /// by this much, leaving the controllers authority to correct (the sim's bias alone is 2°);
    /// the rover and the controllers keep the full angle. 0: plan at the limit, as the paper did.
    #[arg(long, default_value_t = 0.07)]
    pub steer_reserve: f64,
    /// Safety margin the trajectories keep around the footprint [m] (at least the robot's own):
    /// the room the controllers' errors must stay within. The paper's scenes give their robot
    /// none, and a trajectory that touches an obstacle's edge cannot be followed by anything.
    #[arg(long, default_value_t = 0.1)]
    pub safety_margin: f64,
    /// Tracker settings (TOML with a [tracking] table); default config/nodes/tracking.toml.
    #[arg(long)]
    pub tracking_config: Option<PathBuf>,
    /// Simulator settings (TOML with a [sim] table); default config/nodes/sim.toml.
    #[arg(long)]
    pub sim_config: Option<PathBuf>,
    /// The start, goal, tolerances, cell size and robot, where a scene's own are not wanted.
    #[command(flatten)]
    pub problem: SceneArgs,
    /// Shove the rover's true pose in every run T s after the start by DX, DY [m] and DTHETA
    /// [rad] (a forced deviation; repeatable).
    #[arg(long, value_name = "T,DX,DY,DTHETA", allow_hyphen_values = true)]
    pub push: Vec<String>,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Write one row per scene and controller to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Localisation in the loop (`merlin bench-loc`).
#[derive(Debug, Clone)]
pub struct LocaliseOn {
    /// The map the filter localises on, where it differs from the world driven in.
    pub map: Option<PathBuf>,
    /// The filter's parameters.
    pub cfg: merlin_localisation::LocalisationConfig,
    /// Cell size of the map the filter gets [m].
    pub resolution: f64,
    /// Localise globally (no initial pose).
    pub global: bool,
}

/// One scene and controller in the JSON output.
#[derive(Debug, Serialize)]
pub struct Row {
    /// Scene file stem.
    pub scene: String,
    /// Controller.
    pub controller: String,
    /// Runs.
    pub runs: usize,
    /// Runs that stopped at the end inside the goal region without a collision.
    pub reached: usize,
    /// Runs whose first plan failed (counted as not reached).
    pub plan_failures: usize,
    /// Why those plans failed.
    pub plan_failure_reasons: Vec<String>,
    /// Median final distance from the goal A_S over all planned runs [m].
    pub a_s_median: f64,
    /// Largest A_S [m].
    pub a_s_max: f64,
    /// Median of the runs' RMS cross-track error [m].
    pub rms_cte: f64,
    /// Largest cross-track error of any run [m].
    pub max_cte: f64,
    /// Median time to the end [s].
    pub time_median: f64,
    /// Stage-2 manoeuvres, all runs.
    pub corrections: u32,
    /// Stage-3 replans, all runs.
    pub replans: u32,
    /// Runs with a collision (the true footprint touched an obstacle).
    pub collisions: usize,
    /// Every run (None: the plan failed).
    pub per_run: Vec<Option<Outcome>>,
}

/// One run: an outcome per controller, or why its plan failed.
type RunResult = Result<Vec<Outcome>, String>;

fn controller(name: &str, cfg: TrackerConfig, vehicle: Vehicle, checker: &CollisionChecker) -> Result<Box<dyn Controller>> {
    Ok(match name {
        "open_loop" => Box::new(OpenLoop::new(&cfg)),
        "pure_pursuit" => Box::new(PurePursuit::new(cfg, vehicle, false)),
        "regulated_pure_pursuit" => Box::new(PurePursuit::new(cfg, vehicle, true)),
        "stanley" => Box::new(Stanley::new(cfg, vehicle)),
        "three_stage" => {
            let mut t = Tracker::new(cfg, vehicle);
            t.set_map(std::sync::Arc::new(checker.clone()));
            Box::new(t)
        }
        other => bail!("--controllers: unknown controller {other:?} (one of {})", CONTROLLERS.join(", ")),
    })
}

fn points_of(planner: &Planner, problem: &Problem, seed: u64) -> Result<Vec<TrajectoryPoint>, String> {
    let out = planner.plan_with_clock(problem, seed, &clock::thread_cpu_seconds);
    out.result.map(|t| merlin_planning::to_points(&t.samples(planner.robot(), planner.config().dt))).map_err(|f| f.to_string())
}

/// Runs `merlin bench-track`.
pub fn run_bench_track(a: &BenchTrackArgs) -> Result<ExitCode> {
    let rows = track(a, None)?;
    print_table(&rows);
    if let Some(p) = &a.json {
        std::fs::write(p, serde_json::to_string_pretty(&rows)?).with_context(|| format!("{}: cannot write", p.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The runs of `a`, one row per scene and controller; with `localise`, every controller drives
/// on the localisation's estimate (its map: the world rasterised at `localise.resolution`).
pub fn track(a: &BenchTrackArgs, localise: Option<&LocaliseOn>) -> Result<Vec<Row>> {
    let tracking_name = a.tracking_config.as_ref().map_or("config/nodes/tracking.toml".into(), |p| p.display().to_string());
    let cfg: TrackerConfig = merlin_presets::node_table(a.tracking_config.as_deref(), "tracking", merlin_presets::TRACKING)?;
    cfg.validate().map_err(|e| anyhow!("{tracking_name}: {e}"))?;
    let sim_name = a.sim_config.as_ref().map_or("config/nodes/sim.toml".into(), |p| p.display().to_string());
    let sim: SimConfig = merlin_presets::node_table(a.sim_config.as_deref(), "sim", merlin_presets::SIM)?;
    sim.validate().map_err(|e| anyhow!("{sim_name}: {e}"))?;
    if !(a.safety_margin.is_finite() && a.safety_margin >= 0.0) {
        bail!("--safety-margin: must be a finite number >= 0, got {}", a.safety_margin);
    }
    if !(a.steer_reserve.is_finite() && a.steer_reserve >= 0.0) {
        bail!("--steer-reserve: must be a finite number >= 0, got {}", a.steer_reserve);
    }
    if a.runs == 0 {
        bail!("--runs: must be at least 1");
    }
    for c in &a.controllers {
        if !CONTROLLERS.contains(&c.as_str()) {
            bail!("--controllers: unknown controller {c:?} (one of {})", CONTROLLERS.join(", "));
        }
    }
    let pushes = a.push.iter().map(|p| Push::parse(p)).collect::<Result<Vec<_>, String>>().map_err(|e| anyhow!(e))?;
    let threads = a.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1);
    let bar = ProgressBar::new((a.scene.len() * a.runs) as u64);
    bar.set_style(ProgressStyle::with_template("{prefix:>16} [{bar:30}] {pos}/{len} runs {msg}").expect("template").progress_chars("=> "));
    let mut rows = Vec::new();
    for path in &a.scene {
        let choice = PlannerChoice { time_limit: Some(a.time_limit), ..PlannerChoice::preset(&a.preset) };
        let s = Setup::load(path, &a.problem, &choice).with_context(|| format!("cannot set up {}", path.display()))?;
        // the controllers and the rover get the robot as it is; the planner keeps the reserves
        let robot = s.planner.robot().clone();
        let world = s.planner.checker().world().clone();
        let mut planned = robot.clone();
        planned.max_steer = robot.max_steer - a.steer_reserve;
        planned.safety_margin = robot.safety_margin.max(a.safety_margin);
        let planner =
            Planner::new(planned.clone(), s.planner.config().clone(), CollisionChecker::new(world.clone(), planned.collision_footprint()))
                .map_err(|e| anyhow!("--steer-reserve {} / --safety-margin {}: {e}", a.steer_reserve, a.safety_margin))?;
        // a replan from a robot already inside the margin falls back to half the margin
        let mut near = planned.clone();
        near.safety_margin = 0.5 * planned.safety_margin;
        let fallback =
            Planner::new(near.clone(), s.planner.config().clone(), CollisionChecker::new(world.clone(), near.collision_footprint()))
                .map_err(|e| anyhow!("{e}"))?;
        let name = path.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default();
        bar.set_prefix(name.clone());
        let vehicle = Vehicle::of(&robot);
        let truth = CollisionChecker::new(world.clone(), robot.footprint);
        let localisation = match localise {
            Some(l) => {
                let (name, map) = match &l.map {
                    Some(m) => (m.clone(), Arc::new(merlin_maps::load(m, merlin_maps::LoadOptions::default())?.world)),
                    None => (path.clone(), world.clone()),
                };
                let map = map.to_grid(l.resolution).with_context(|| format!("{}: cannot rasterise the map", name.display()))?;
                Some(Localise { cfg: l.cfg, map, global: l.global })
            }
            None => None,
        };
        // manoeuvres keep the trajectories' margin
        let manoeuvres = CollisionChecker::new(world.clone(), planned.collision_footprint());
        // per run: one outcome per controller, or why the plan failed
        let results: Mutex<Vec<(usize, RunResult)>> = Mutex::new(Vec::new());
        let next = AtomicUsize::new(0);
        let failed: Mutex<Option<anyhow::Error>> = Mutex::new(None);
        std::thread::scope(|scope| {
            for _ in 0..threads.min(a.runs) {
                scope.spawn(|| {
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= a.runs {
                            break;
                        }
                        let seed = a.seed + i as u64;
                        let outcome = points_of(&planner, &s.problem, seed).map(|points| {
                            let duration = points.last().map_or(0.0, |p| p.t);
                            a.controllers
                                .iter()
                                .map(|c| {
                                    let mut ctrl = controller(c, cfg, vehicle, &manoeuvres)?;
                                    let ep = Episode {
                                        robot: &robot,
                                        sim: SimConfig { seed, ..sim },
                                        truth: &truth,
                                        goal: s.problem.goal,
                                        start: s.problem.start,
                                        points: points.clone(),
                                        rate_hz: cfg.rate_hz,
                                        time_limit: 3.0 * duration + 30.0,
                                        pushes: pushes.clone(),
                                        localise: localisation.as_ref(),
                                    };
                                    let mut k = 0u64;
                                    let mut replan = |from: State| {
                                        k += 1;
                                        let problem = Problem { start: from, goal: s.problem.goal };
                                        points_of(&planner, &problem, seed * 1000 + k)
                                            .or_else(|_| points_of(&fallback, &problem, seed * 1000 + k))
                                            .ok()
                                    };
                                    Ok(run(ctrl.as_mut(), &ep, &mut replan))
                                })
                                .collect::<Result<Vec<_>>>()
                        });
                        let outcome = match outcome {
                            Ok(Ok(o)) => Ok(Ok(o)),
                            Ok(Err(e)) => Err(e),
                            Err(why) => Ok(Err(why)),
                        };
                        match outcome {
                            Ok(o) => results.lock().expect("results").push((i, o)),
                            Err(e) => {
                                *failed.lock().expect("error") = Some(e);
                                break;
                            }
                        }
                        bar.inc(1);
                    }
                });
            }
        });
        if let Some(e) = failed.into_inner().expect("error") {
            return Err(e);
        }
        let mut results = results.into_inner().expect("results");
        results.sort_by_key(|(i, _)| *i);
        for (ci, c) in a.controllers.iter().enumerate() {
            let per_run: Vec<Option<Outcome>> = results.iter().map(|(_, o)| o.as_ref().ok().map(|v| v[ci].clone())).collect();
            let plan_failure_reasons = results.iter().filter_map(|(_, o)| o.as_ref().err().cloned()).collect();
            let done: Vec<&Outcome> = per_run.iter().flatten().collect();
            rows.push(Row {
                scene: name.clone(),
                controller: c.clone(),
                runs: a.runs,
                reached: done.iter().filter(|o| o.reached).count(),
                plan_failures: per_run.iter().filter(|o| o.is_none()).count(),
                plan_failure_reasons,
                a_s_median: median(&done.iter().map(|o| o.a_s).collect::<Vec<_>>()),
                a_s_max: done.iter().map(|o| o.a_s).fold(f64::NAN, f64::max),
                rms_cte: median(&done.iter().map(|o| o.rms_cte).collect::<Vec<_>>()),
                max_cte: done.iter().map(|o| o.max_cte).fold(f64::NAN, f64::max),
                time_median: median(&done.iter().map(|o| o.time).collect::<Vec<_>>()),
                corrections: done.iter().map(|o| o.corrections).sum(),
                replans: done.iter().map(|o| o.replans).sum(),
                collisions: done.iter().filter(|o| o.collided).count(),
                per_run,
            });
        }
    }
    bar.finish_and_clear();
    Ok(rows)
}

fn print_table(rows: &[Row]) {
    println!(
        "| scene | controller | reached | A_S median [m] | A_S max [m] | RMS CTE [m] | max CTE [m] | time [s] | stage 2 | stage 3 | collisions |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        println!(
            "| {} | {} | {}/{} | {:.3} | {:.3} | {:.3} | {:.3} | {:.1} | {} | {} | {} |",
            r.scene,
            r.controller,
            r.reached,
            r.runs,
            r.a_s_median,
            r.a_s_max,
            r.rms_cte,
            r.max_cte,
            r.time_median,
            r.corrections,
            r.replans,
            r.collisions
        );
    }
}
