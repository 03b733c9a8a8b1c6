//! `merlin tune`: the genetic algorithm of `merlin-tuner` over the planner's parameters on
//! scene files, in parallel over the cores, with a progress bar; writes the tuned preset (TOML),
//! a convergence plot (SVG) and the same curves as a Rerun time series (`.rrd`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use merlin_planner::{Planner, PlannerConfig};
use merlin_presets as presets;
use merlin_tuner::{Generation, TuneConfig, Tuning, ga, plan_trial};
use serde::Serialize;

use crate::clock;
use crate::scene::{PlannerChoice, SceneArgs, Setup};
use crate::svg::{self, Series};

/// Options of `merlin tune`.
#[derive(Args, Debug)]
pub struct TuneArgs {
    /// Scene files to tune on (one preset for all of them; the paper tuned one per scene).
    #[arg(long, num_args = 1.., required = true)]
    pub scene: Vec<PathBuf>,
    /// Generations, the first included (default: the tune settings').
    #[arg(long)]
    pub generations: Option<usize>,
    /// Individuals per generation (default: the tune settings').
    #[arg(long)]
    pub population: Option<usize>,
    /// Seed of the GA; the planner seeds are SEED·1000 + 1 … SEED·1000 + `--seeds`.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Planner seeds each individual is tried with on every scene.
    #[arg(long, default_value_t = 3)]
    pub seeds: usize,
    /// Iteration budget of one trial (default: the tune settings').
    #[arg(long)]
    pub iterations: Option<u64>,
    /// The preset the GA starts from and modifies (a shipped name).
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// A planner settings file to start from instead (TOML with a [planner] table).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Tune settings (objective weights, GA operators): default `config/tune.toml`.
    #[arg(long)]
    pub tune_config: Option<PathBuf>,
    /// Name of the tuned preset (default: `tuned-` and the scene names).
    #[arg(long)]
    pub name: Option<String>,
    /// The tuned preset's file (default: `config/planner/<name>.toml`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Convergence plot, SVG (default: beside the preset, `.svg`).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Convergence as a Rerun time series (default: beside the preset, `.rrd`).
    #[arg(long)]
    pub rrd: Option<PathBuf>,
    /// Worker threads (default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Robot file for scenes without a robot block.
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// Also write the history and the best and base individuals' figures as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

#[derive(Serialize)]
struct PresetFile<'a> {
    planner: &'a PlannerConfig,
}

#[derive(Serialize)]
struct Report<'a> {
    name: &'a str,
    scenes: Vec<String>,
    seeds: &'a [u64],
    settings: &'a TuneConfig,
    base_cost: f64,
    base_success_rate: f64,
    best_cost: f64,
    best_success_rate: f64,
    history: &'a [Generation],
    best: &'a PlannerConfig,
}

fn stem(p: &Path) -> String {
    p.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default()
}

/// Runs `merlin tune`.
pub fn run_tune(a: &TuneArgs) -> Result<ExitCode> {
    let mut settings: TuneConfig = presets::table(a.tune_config.as_deref(), "tune", "config/tune.toml", presets::TUNE)?;
    if let Some(n) = a.generations {
        settings.ga.generations = n;
    }
    if let Some(n) = a.population {
        settings.ga.population = n;
    }
    if let Some(n) = a.iterations {
        settings.iterations = n;
    }
    let source = a.tune_config.as_ref().map_or("config/tune.toml".to_string(), |p| p.display().to_string());
    settings.validate().map_err(|e| anyhow!("{source} (or its command-line override): {e}"))?;
    if a.seeds == 0 {
        bail!("--seeds: must be at least 1");
    }
    let mut cases = Vec::new();
    for path in &a.scene {
        let choice = PlannerChoice {
            preset: a.preset.clone(),
            config: a.config.clone(),
            time_limit: Some(settings.time_limit),
            max_iterations: Some(settings.iterations),
        };
        let scene = SceneArgs { robot: a.robot.clone(), ..SceneArgs::default() };
        cases.push(Setup::load(path, &scene, &choice).with_context(|| format!("cannot set up {}", path.display()))?);
    }
    let original = presets::planner(&a.preset, a.config.as_deref())?;
    let name = a.name.clone().unwrap_or_else(|| format!("tuned-{}", a.scene.iter().map(|p| stem(p)).collect::<Vec<_>>().join("-")));
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from(format!("config/planner/{name}.toml")));
    let plot = a.plot.clone().unwrap_or_else(|| out.with_extension("svg"));
    let rrd = a.rrd.clone().unwrap_or_else(|| out.with_extension("rrd"));
    let seeds: Vec<u64> = (1..=a.seeds as u64).map(|i| a.seed * 1000 + i).collect();
    let threads = a.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let t = Tuning {
        base: cases[0].planner.config().clone(),
        name: name.clone(),
        operators: settings.ga,
        weights: settings.objective,
        cases: cases.len(),
        seeds: seeds.clone(),
        seed: a.seed,
        threads,
    };
    let per_gen = |n: usize| (n * cases.len() * seeds.len()) as u64;
    let op = settings.ga;
    let bar = ProgressBar::new(per_gen(op.population) + (op.generations as u64 - 1) * per_gen(op.population - op.elite));
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} trials, {elapsed_precise} (eta {eta}) {msg}")
            .expect("template")
            .progress_chars("=> "),
    );
    bar.set_prefix(name.clone());
    bar.set_message("generation 1");
    let evaluate = |c: &PlannerConfig, case: usize, seed: u64| {
        let s = &cases[case];
        match Planner::new(s.planner.robot().clone(), c.clone(), s.planner.checker().clone()) {
            Ok(p) => plan_trial(&p, &s.problem, seed, settings.effort_checks, &clock::thread_cpu_seconds),
            // the genes decode to valid presets (a property test holds it); a failure to build is
            // scored as a failed trial rather than ending the run
            Err(_) => merlin_tuner::Trial::failed(1.0, 0.0),
        }
    };
    let outcome = ga::run(&t, &evaluate, &|| bar.inc(1), &mut |g| {
        bar.set_message(format!(
            "generation {}: best {:.4} ({:.0} % solved), mean {:.4}",
            g.index + 1,
            g.best,
            100.0 * g.best_success_rate,
            g.mean
        ));
        let line = format!(
            "generation {:>3}: best {:.4}  mean {:.4}  median {:.4}  best solves {:.0} %",
            g.index + 1,
            g.best,
            g.mean,
            g.median,
            100.0 * g.best_success_rate
        );
        // a hidden bar (stderr not a terminal) prints nothing, so the log gets the line itself
        if bar.is_hidden() { eprintln!("{line}") } else { bar.println(line) }
    });
    bar.finish_and_clear();
    // the tuned preset keeps the base's own budgets: the tuning budget was for the search only
    let mut best = outcome.best.config.clone();
    best.time_limit = original.time_limit;
    best.max_iterations = original.max_iterations;
    best.validate().map_err(|e| anyhow!("the tuned preset is invalid: {e}"))?;
    let header = format!(
        "# Tuned by `merlin tune --scene {} --generations {} --population {} --seed {} --seeds {} --preset {}` (iteration budget {}):\n\
         # cost {:.4} ({:.0} % solved) against the base's {:.4} ({:.0} % solved), weights in config/tune.toml.\n",
        a.scene.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(" "),
        op.generations,
        op.population,
        a.seed,
        a.seeds,
        a.preset,
        settings.iterations,
        outcome.best.cost,
        100.0 * outcome.best.success_rate(),
        outcome.base.cost,
        100.0 * outcome.base.success_rate(),
    );
    let body = toml::to_string(&PresetFile { planner: &best })?;
    write(&out, &format!("{header}{body}"))?;
    let points = |f: fn(&Generation) -> f64| outcome.history.iter().map(|g| ((g.index + 1) as f64, f(g))).collect::<Vec<_>>();
    let chart = svg::line_chart(
        &format!("merlin tune: {name}"),
        "generation",
        "cost (lower is better)",
        &[
            Series { name: "best so far", color: "#d62728", points: points(|g| g.best) },
            Series { name: "generation median", color: "#1f77b4", points: points(|g| g.median) },
            Series { name: "generation mean", color: "#7f7f7f", points: points(|g| g.mean) },
        ],
    );
    write(&plot, &chart)?;
    write_rrd(&rrd, &name, &outcome.history)?;
    if let Some(j) = &a.json {
        let rep = Report {
            name: &name,
            scenes: a.scene.iter().map(|p| p.display().to_string()).collect(),
            seeds: &seeds,
            settings: &settings,
            base_cost: outcome.base.cost,
            base_success_rate: outcome.base.success_rate(),
            best_cost: outcome.best.cost,
            best_success_rate: outcome.best.success_rate(),
            history: &outcome.history,
            best: &best,
        };
        write(j, &serde_json::to_string_pretty(&rep)?)?;
    }
    println!(
        "{name}: cost {:.4} ({:.0} % solved), base {:.4} ({:.0} % solved); wrote {}, {}, {}",
        outcome.best.cost,
        100.0 * outcome.best.success_rate(),
        outcome.base.cost,
        100.0 * outcome.base.success_rate(),
        out.display(),
        plot.display(),
        rrd.display()
    );
    Ok(ExitCode::SUCCESS)
}

fn write(path: &Path, text: &str) -> Result<()> {
    if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).with_context(|| format!("{}: cannot create", d.display()))?;
    }
    std::fs::write(path, text).with_context(|| format!("{}: cannot write", path.display()))
}

/// The convergence curves as Rerun scalars on a `generation` timeline.
fn write_rrd(path: &Path, name: &str, history: &[Generation]) -> Result<()> {
    use re_sdk_types::archetypes::Scalars;
    let rec = re_sdk::RecordingStreamBuilder::new("merlin-tune").save(path).with_context(|| format!("{}: cannot write", path.display()))?;
    for g in history {
        rec.set_time_sequence("generation", (g.index + 1) as i64);
        rec.log(format!("tune/{name}/best"), &Scalars::single(g.best))?;
        rec.log(format!("tune/{name}/median"), &Scalars::single(g.median))?;
        rec.log(format!("tune/{name}/mean"), &Scalars::single(g.mean))?;
        rec.log(format!("tune/{name}/best_success_rate"), &Scalars::single(g.best_success_rate))?;
    }
    rec.flush_blocking().map_err(|e| anyhow!("{}: {e}", path.display()))?;
    Ok(())
}
