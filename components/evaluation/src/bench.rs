//! `merlin bench`: seeded trials per scene (or per MovingAI scenario problem), the paper's Table 1
//! columns, a progress bar, JSON, and OMPL's benchmark log format for Planner Arena.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use merlin_maps::scen;
use merlin_planner::guide::Guide;
use merlin_planner::metrics::{PlanMetrics, plan_metrics};
use merlin_planner::{Failure, Goal, Planner, Problem, State};

use crate::summary::TrialSummary;
use serde::Serialize;

use crate::clock;
use crate::ompl_log::{self, Experiment, Kind, PlannerBlock};
use crate::scene::{PlannerChoice, SceneArgs, Setup, load_planner};

/// Options of `merlin bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Scene or map files (maps need --start and --goal).
    #[arg(long, num_args = 1.., required_unless_present = "scen")]
    pub scene: Vec<PathBuf>,
    /// MovingAI scenario files (`.scen`); each names its `.map`, found beside it; needs --cell-size.
    /// Headings: see `merlin_maps::scen` and the README (the start faces along the grid's shortest
    /// path for the inscribed disc of the checked footprint, margin included; the goal faces the
    /// way that path arrives).
    #[arg(long, num_args = 1..)]
    pub scen: Vec<PathBuf>,
    /// Problems taken from each scenario file, spread evenly over it (the file is sorted by
    /// length, so short and long problems alike).
    #[arg(long, default_value_t = 20)]
    pub problems: usize,
    /// Trials per scene; trial i uses seed SEED + i. A scenario problem runs once, with seed
    /// SEED + its place in the selection.
    #[arg(long, default_value_t = 18)]
    pub trials: usize,
    /// Wall-clock budget per trial [s].
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Presets to compare (comma-separated), each on every scene.
    #[arg(long, default_value = "default", value_delimiter = ',')]
    pub preset: Vec<String>,
    /// Planner settings files to compare as well (each a TOML with a [planner] table).
    #[arg(long, num_args = 1..)]
    pub config: Vec<PathBuf>,
    /// First seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write one object per scene and preset, with the per-trial metrics, to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write one OMPL benchmark log per scene (or scenario file) into this folder, for
    /// `ompl_benchmark_statistics.py` and Planner Arena.
    #[arg(long)]
    pub ompl_log: Option<PathBuf>,
    /// For anytime presets (RRT*): also report the median L_T at these CPU times [s]
    /// (comma-separated), from each trial's improvements; a trial without a solution by then
    /// counts as infinitely long.
    #[arg(long, value_delimiter = ',')]
    pub at: Vec<f64>,
    /// For anytime presets: draw the median L_T over CPU time, one SVG per scene, into this folder.
    #[arg(long)]
    pub progress_plot: Option<PathBuf>,
    /// The start, goal, tolerances, cell size and robot, where a scene's own are not wanted.
    #[command(flatten)]
    pub problem: SceneArgs,
}

/// A scenario problem a trial ran on.
#[derive(Debug, Clone, Serialize)]
pub struct ScenRef {
    /// Line of the `.scen` file.
    pub line: usize,
    /// Its bucket.
    pub bucket: u32,
    /// The optimal grid path [m] (the file's length times the cell size).
    pub optimal: f64,
    /// Start pose (x, y, θ) by the heading rule, for `merlin plan --start` (none when undefined).
    pub start: Option<[f64; 3]>,
    /// Goal pose (x, y, θ) by the heading rule.
    pub goal: Option<[f64; 3]>,
}

/// One trial in the JSON output.
#[derive(Debug, Serialize)]
pub struct TrialRecord {
    /// Seed.
    pub seed: u64,
    /// Whether a trajectory was found.
    pub found: bool,
    /// "found" or why not.
    pub reason: String,
    /// Metrics when found.
    pub metrics: Option<PlanMetrics>,
    /// Wall-clock seconds of the call.
    pub wall_s: f64,
    /// CPU seconds of the call, found or not (D_S when found).
    pub spent_s: f64,
    /// Iterations run.
    pub iterations: u64,
    /// Tree nodes.
    pub nodes: usize,
    /// Each improvement of an anytime search: [CPU seconds, length [m]].
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub progress: Vec<[f64; 2]>,
    /// Straight-line distance from the start to the goal [m] (L_T's denominator).
    pub airline: f64,
    /// OMPL's status of the run (index into `ompl_log::STATUS`).
    #[serde(skip)]
    pub status: usize,
    /// The scenario problem, for `--scen`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub problem: Option<ScenRef>,
    /// Driven length over the optimal grid path, for `--scen`: above 1 where the car's turning
    /// radius costs, below where it drives straight what the 8-connected grid path (which may
    /// not cut corners) zig-zags, and where the goal tolerance ends it early.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub over_optimal: Option<f64>,
}

/// One scene and preset in the JSON output.
#[derive(Debug, Serialize)]
pub struct SceneRecord {
    /// Scene name (the file's stem).
    pub scene: String,
    /// The scene or scenario file.
    pub file: String,
    /// Preset.
    pub preset: String,
    /// Wall-clock budget per trial [s].
    pub time_limit: f64,
    /// The summary (Table 1 columns).
    #[serde(flatten)]
    pub summary: TrialSummary,
    /// Median L_T over all trials at each `--at` time: [seconds, L_T] (infinite: half or more
    /// had no solution yet).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub l_t_at: Vec<[f64; 2]>,
    /// Median driven length over the optimal grid path (`--scen`), successes only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub over_optimal_median: Option<f64>,
    /// Every trial.
    pub per_trial: Vec<TrialRecord>,
    /// The settings, one `key = value` per line (for the OMPL log).
    #[serde(skip)]
    pub settings: Vec<String>,
    /// Setup text of the problem (for the OMPL log).
    #[serde(skip)]
    pub setup: String,
    /// Wall-clock seconds of all trials.
    #[serde(skip)]
    pub total_s: f64,
}

/// OMPL's status of a planning result.
fn status_of(r: &Result<merlin_planner::Trajectory, Failure>) -> usize {
    match r {
        Ok(_) => ompl_log::EXACT,
        Err(Failure::BudgetExhausted { .. }) => ompl_log::TIMEOUT,
        Err(Failure::SearchExhausted { .. }) => ompl_log::INFEASIBLE,
        Err(Failure::GoalOutsideMap(..) | Failure::GoalInCollision(..)) => ompl_log::INVALID_GOAL,
        Err(Failure::InvalidProblem(why)) if why.starts_with("goal") => ompl_log::INVALID_GOAL,
        Err(_) => ompl_log::INVALID_START,
    }
}

/// Runs one seeded trial: plans on the thread's CPU clock and measures the result.
pub fn run_trial(planner: &Planner, problem: &Problem, seed: u64) -> TrialRecord {
    let out = planner.plan_with_clock(problem, seed, &clock::thread_cpu_seconds);
    let (found, reason, metrics) = match &out.result {
        Ok(t) => {
            let robot = planner.robot();
            let samples = t.samples(robot, planner.config().dt);
            let m = plan_metrics(
                t,
                &samples,
                robot,
                &crate::report::real_checker(planner),
                &problem.goal,
                &out.stats,
                out.stats.clock_total,
                out.stats.clock_first.unwrap_or(f64::NAN),
            );
            (true, "found".to_string(), Some(m))
        }
        Err(f) => (false, f.to_string(), None),
    };
    let airline = (problem.goal.x - problem.start.x).hypot(problem.goal.y - problem.start.y);
    TrialRecord {
        progress: out.stats.progress.clone(),
        airline,
        seed,
        found,
        reason,
        metrics,
        wall_s: out.stats.wall_total,
        spent_s: out.stats.clock_total,
        iterations: out.stats.iterations,
        nodes: out.stats.nodes,
        status: status_of(&out.result),
        problem: None,
        over_optimal: None,
    }
}

/// The problem of a scenario line, by merlin's heading rule: the start faces along the shortest
/// grid path of the inscribed disc of the footprint the checker uses, margin included (geodesic
/// guidance's path), the goal faces the way that path arrives. `Err` when the disc has no path (the rule is undefined; the trial fails).
pub fn scen_problem(planner: &Planner, p: &scen::Problem, cell: f64, pos_tol: f64, yaw_tol: Option<f64>) -> Result<Problem, String> {
    let (sx, sy) = p.start.centre(p.height, cell);
    let (gx, gy) = p.goal.centre(p.height, cell);
    let r = planner.checker().footprint().inner_radius();
    let guide = Guide::new(planner.checker(), (sx, sy), (gx, gy), r)
        .ok_or_else(|| format!("no grid path for the robot's {r:.2} m disc from ({sx:.2}, {sy:.2}) to ({gx:.2}, {gy:.2})"))?;
    let start_heading = guide.point_at(guide.path[0][2]).1;
    let goal_heading = guide.point_at(0.0).1;
    Ok(Problem { start: State::new(sx, sy, start_heading, 0.0), goal: Goal { x: gx, y: gy, theta: goal_heading, pos_tol, yaw_tol } })
}

fn choice(a: &BenchArgs, preset: &str, config: Option<&PathBuf>) -> PlannerChoice {
    PlannerChoice { preset: preset.to_string(), config: config.cloned(), time_limit: a.time_limit, max_iterations: None }
}

fn settings_of(planner: &Planner) -> Vec<String> {
    let text = toml::to_string(planner.config()).unwrap_or_default();
    let mut table = String::new();
    let mut out = Vec::new();
    for l in text.lines().map(str::trim).filter(|l| !l.is_empty()) {
        if let Some(t) = l.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            table = format!("{t}.");
        } else {
            out.push(format!("{table}{l}"));
        }
    }
    out
}

fn stem(p: &Path) -> String {
    p.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default()
}

fn progress_bar(total: u64) -> ProgressBar {
    let bar = ProgressBar::new(total);
    bar.set_style(ProgressStyle::with_template("{prefix:>24} [{bar:30}] {pos}/{len} {msg}").expect("template").progress_chars("=> "));
    bar
}

/// The best L_T a trial had at CPU time `t` (infinite before its first solution).
pub fn l_t_at(t: &TrialRecord, at: f64) -> f64 {
    t.progress.iter().take_while(|p| p[0] <= at).last().map_or(f64::INFINITY, |p| p[1] / t.airline)
}

fn finish(file: &Path, planner: &Planner, setup: String, trials: Vec<TrialRecord>, t0: Instant, at: &[f64]) -> SceneRecord {
    let anytime = trials.iter().any(|t| !t.progress.is_empty());
    let l_t_at = if anytime {
        at.iter().map(|&a| [a, crate::stats::median(&trials.iter().map(|t| l_t_at(t, a)).collect::<Vec<_>>())]).collect()
    } else {
        Vec::new()
    };
    let summary = TrialSummary::of(
        &trials.iter().map(|t| t.metrics.clone()).collect::<Vec<_>>(),
        &trials.iter().map(|t| t.spent_s).collect::<Vec<_>>(),
    );
    let ratios: Vec<f64> = trials.iter().filter_map(|t| t.over_optimal).collect();
    SceneRecord {
        scene: stem(file),
        file: file.display().to_string(),
        preset: planner.config().name.clone(),
        time_limit: planner.config().time_limit,
        summary,
        over_optimal_median: (!ratios.is_empty()).then(|| crate::stats::median(&ratios)),
        l_t_at,
        per_trial: trials,
        settings: settings_of(planner),
        setup,
        total_s: t0.elapsed().as_secs_f64(),
    }
}

/// Runs `merlin bench`.
pub fn run_bench(a: &BenchArgs) -> Result<ExitCode> {
    let runs: Vec<(String, Option<PathBuf>)> =
        a.preset.iter().map(|p| (p.clone(), None)).chain(a.config.iter().map(|c| (c.display().to_string(), Some(c.clone())))).collect();
    if !a.scen.is_empty() && a.problems == 0 {
        bail!("--problems: must be at least 1");
    }
    let mut scens = Vec::new();
    for path in &a.scen {
        let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
        let all = scen::parse(path, &bytes)?;
        let chosen = scen::spread(&all, a.problems);
        if a.problem.cell_size.is_none() {
            bail!("{}: a MovingAI scenario needs --cell-size M (its map has no scale)", path.display());
        }
        if let Some(p) = chosen.iter().find(|p| p.map != chosen[0].map) {
            bail!(
                "{}: line {}: map {:?} differs from the first problem's {:?}; one map per scenario file",
                path.display(),
                p.line,
                p.map,
                chosen[0].map
            );
        }
        scens.push((path.clone(), chosen));
    }
    let total = (runs.len() * (a.scene.len() * a.trials + scens.iter().map(|s| s.1.len()).sum::<usize>())) as u64;
    let bar = progress_bar(total);
    let mut records = Vec::new();
    for path in &a.scene {
        for (preset, config) in &runs {
            let s = Setup::load(path, &a.problem, &choice(a, preset, config.as_ref()))
                .with_context(|| format!("cannot set up {}", path.display()))?;
            let name = stem(path);
            bar.set_prefix(format!("{name}/{preset}"));
            let t0 = Instant::now();
            let trials = (0..a.trials as u64)
                .map(|i| {
                    let t = run_trial(&s.planner, &s.problem, a.seed.wrapping_add(i));
                    bar.inc(1);
                    t
                })
                .collect();
            let setup =
                format!("map {}\nstart {:?}\ngoal {:?}\nrobot {:?}", path.display(), s.problem.start, s.problem.goal, s.planner.robot());
            records.push(finish(path, &s.planner, setup, trials, t0, &a.at));
        }
    }
    for (path, problems) in &scens {
        let map = path.parent().unwrap_or(Path::new(".")).join(&problems[0].map);
        let cell = a.problem.cell_size.unwrap_or(1.0);
        for (preset, config) in &runs {
            let (loaded, planner) = load_planner(&map, &a.problem, &choice(a, preset, config.as_ref()))
                .with_context(|| format!("{}: cannot load its map {}", path.display(), map.display()))?;
            if let merlin_world::world::Geometry::Grid { grid, .. } = &loaded.world.geometry
                && let Some(p) = problems.iter().find(|p| (p.width, p.height) != (grid.width, grid.height))
            {
                bail!(
                    "{}: line {}: the problem is for a {} x {} map, {} is {} x {}",
                    path.display(),
                    p.line,
                    p.width,
                    p.height,
                    map.display(),
                    grid.width,
                    grid.height
                );
            }
            let name = stem(path);
            bar.set_prefix(format!("{name}/{preset}"));
            let t0 = Instant::now();
            let mut trials = Vec::with_capacity(problems.len());
            for (i, p) in problems.iter().enumerate() {
                let seed = a.seed.wrapping_add(i as u64);
                let yaw_tol = match a.problem.yaw_tol {
                    Some(t) if t < 0.0 => None,
                    Some(t) => Some(t),
                    None => Some(std::f64::consts::FRAC_PI_4),
                };
                let problem = scen_problem(&planner, p, cell, a.problem.pos_tol.unwrap_or(0.5), yaw_tol);
                let pose = |s: &State| [s.x, s.y, s.theta];
                let (start, goal) = match &problem {
                    Ok(q) => (Some(pose(&q.start)), Some([q.goal.x, q.goal.y, q.goal.theta])),
                    Err(_) => (None, None),
                };
                let mut t = match problem {
                    Ok(problem) => run_trial(&planner, &problem, seed),
                    Err(reason) => TrialRecord {
                        progress: Vec::new(),
                        airline: f64::NAN,
                        seed,
                        found: false,
                        reason,
                        metrics: None,
                        wall_s: 0.0,
                        spent_s: 0.0,
                        iterations: 0,
                        nodes: 0,
                        status: ompl_log::INVALID_GOAL,
                        problem: None,
                        over_optimal: None,
                    },
                };
                let optimal = p.optimal * cell;
                t.over_optimal = t.metrics.as_ref().filter(|_| optimal > 0.0).map(|m| m.length / optimal);
                t.problem = Some(ScenRef { line: p.line, bucket: p.bucket, optimal, start, goal });
                trials.push(t);
                bar.inc(1);
            }
            let setup = format!(
                "scenario {} ({} problems), map {}, cell {cell} m\nrobot {:?}",
                path.display(),
                problems.len(),
                map.display(),
                planner.robot()
            );
            records.push(finish(path, &planner, setup, trials, t0, &a.at));
        }
    }
    bar.finish_and_clear();
    print_table(&records);
    if let Some(p) = &a.json {
        std::fs::write(p, serde_json::to_string_pretty(&records)?).with_context(|| format!("{}: cannot write", p.display()))?;
    }
    if let Some(dir) = &a.ompl_log {
        write_ompl_logs(dir, &records, a.seed)?;
    }
    if let Some(dir) = &a.progress_plot {
        write_progress_plots(dir, &records)?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The run properties merlin writes, in order, with their values for one trial.
fn run_row(t: &TrialRecord) -> Vec<(&'static str, Kind, f64)> {
    let m = t.metrics.as_ref();
    let f = |g: fn(&PlanMetrics) -> f64| m.map_or(f64::NAN, g);
    let mut v = vec![
        ("time", Kind::Real, t.spent_s),
        ("solved", Kind::Boolean, f64::from(u8::from(t.found))),
        ("status", Kind::Enum, t.status as f64),
        ("approximate solution", Kind::Boolean, 0.0),
        ("solution length", Kind::Real, f(|m| m.length)),
        ("first solution time", Kind::Real, f(|m| m.d_s_first)),
        ("l_t", Kind::Real, f(|m| m.l_t)),
        ("c_r", Kind::Real, f(|m| m.c_r)),
        ("a_s", Kind::Real, f(|m| m.a_s)),
        ("d_p", Kind::Real, f(|m| m.d_p)),
        ("cusps", Kind::Integer, f(|m| m.cusps as f64)),
        ("min clearance", Kind::Real, f(|m| m.min_clearance)),
        ("graph states", Kind::Integer, t.nodes as f64),
        ("iterations", Kind::Integer, t.iterations as f64),
        ("seed", Kind::Integer, t.seed as f64),
    ];
    if let Some(p) = &t.problem {
        v.push(("scen line", Kind::Integer, p.line as f64));
        v.push(("optimal length", Kind::Real, p.optimal));
        v.push(("length over optimal", Kind::Real, t.over_optimal.unwrap_or(f64::NAN)));
    }
    v
}

/// The records grouped by their file, in order, each group with a name unique among them (the
/// file's stem; `-2`, `-3`, … after it when two files share one).
fn by_file(records: &[SceneRecord]) -> Vec<(String, Vec<&SceneRecord>)> {
    let mut groups: Vec<(String, Vec<&SceneRecord>)> = Vec::new();
    let mut files: Vec<&str> = Vec::new();
    for r in records {
        match files.iter().position(|f| *f == r.file) {
            Some(i) => groups[i].1.push(r),
            None => {
                let taken = groups.iter().filter(|g| g.1[0].scene == r.scene).count();
                let name = if taken == 0 { r.scene.clone() } else { format!("{}-{}", r.scene, taken + 1) };
                files.push(&r.file);
                groups.push((name, vec![r]));
            }
        }
    }
    groups
}

/// One log per scene (or scenario file), its presets as planners.
fn write_ompl_logs(dir: &Path, records: &[SceneRecord], seed: u64) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let (host, cpu) = ompl_log::machine();
    for (scene, recs) in by_file(records) {
        let planners = recs
            .iter()
            .map(|r| {
                let rows: Vec<_> = r.per_trial.iter().map(run_row).collect();
                PlannerBlock {
                    name: format!("merlin_{}", r.preset),
                    settings: r.settings.clone(),
                    properties: rows.first().map(|row| row.iter().map(|(n, k, _)| (n.to_string(), *k)).collect()).unwrap_or_default(),
                    runs: rows.iter().map(|row| row.iter().map(|c| c.2).collect()).collect(),
                    progress: r.per_trial.iter().map(|t| t.progress.iter().map(|p| (p[0], p[1])).collect()).collect(),
                }
            })
            .collect();
        let e = Experiment {
            name: scene.clone(),
            setup: recs[0].setup.clone(),
            host: host.clone(),
            cpu: cpu.clone(),
            date: ompl_log::now_utc(),
            seed,
            time_limit: recs[0].time_limit,
            runs: recs.iter().map(|r| r.per_trial.len()).max().unwrap_or(0),
            total_time: recs.iter().map(|r| r.total_s).sum(),
            planners,
        };
        let path = dir.join(format!("{scene}.log"));
        std::fs::write(&path, e.to_log()).with_context(|| format!("{}: cannot write", path.display()))?;
    }
    Ok(())
}

fn print_table(records: &[SceneRecord]) {
    println!(
        "| scene | preset | success | N_fail | A_S [m] | C_R | D_P [s] | L_T | D_S median [s] | D_S p90 [s] | first sol. median [s] | cusps | time, all trials [s] | L_T, all trials |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in records {
        let s = &r.summary;
        println!(
            "| {} | {} | {}/{} | {} | {:.3} | {:.3} | {:.2} | {:.3} | {:.4} | {:.4} | {:.4} | {:.0} | {:.4} | {:.3} |",
            r.scene,
            r.preset,
            s.trials - s.n_fail,
            s.trials,
            s.n_fail,
            s.a_s,
            s.c_r,
            s.d_p,
            s.l_t,
            s.d_s_median,
            s.d_s_p90,
            s.d_s_first_median,
            s.cusps,
            s.time_all_median,
            s.l_t_all_median
        );
    }
    if records.iter().any(|r| !r.l_t_at.is_empty()) {
        let times: Vec<f64> =
            records.iter().find(|r| !r.l_t_at.is_empty()).map(|r| r.l_t_at.iter().map(|p| p[0]).collect()).unwrap_or_default();
        println!("\n| scene | preset | {} |", times.iter().map(|t| format!("L_T at {t} s")).collect::<Vec<_>>().join(" | "));
        println!("|---|---|{}", "---|".repeat(times.len()));
        for r in records.iter().filter(|r| !r.l_t_at.is_empty()) {
            println!(
                "| {} | {} | {} |",
                r.scene,
                r.preset,
                r.l_t_at.iter().map(|p| format!("{:.3}", p[1])).collect::<Vec<_>>().join(" | ")
            );
        }
    }
    if records.iter().any(|r| r.over_optimal_median.is_some()) {
        println!("\n| scenario | preset | solved | length / optimal grid path (median, solved) |");
        println!("|---|---|---|---|");
        for r in records.iter().filter(|r| r.over_optimal_median.is_some()) {
            println!(
                "| {} | {} | {}/{} | {:.3} |",
                r.scene,
                r.preset,
                r.summary.trials - r.summary.n_fail,
                r.summary.trials,
                r.over_optimal_median.unwrap_or(f64::NAN)
            );
        }
    }
}

/// One SVG per scene: the median L_T over every trial against CPU time, a line per anytime preset
/// (a trial without a solution yet counts as infinitely long, so a line starts where half the
/// trials have one).
fn write_progress_plots(dir: &Path, records: &[SceneRecord]) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let colors = ["#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e"];
    for (scene, recs) in by_file(records) {
        let recs: Vec<&SceneRecord> = recs.into_iter().filter(|r| r.per_trial.iter().any(|t| !t.progress.is_empty())).collect();
        if recs.is_empty() {
            continue;
        }
        let series: Vec<crate::svg::Series> = recs
            .iter()
            .zip(colors.iter().cycle())
            .map(|(r, color)| {
                let (lo, hi) = (0.01f64, r.time_limit.max(0.02));
                let points = (0..=60)
                    .map(|i| {
                        let t = lo * (hi / lo).powf(i as f64 / 60.0);
                        (t.log10(), crate::stats::median(&r.per_trial.iter().map(|tr| l_t_at(tr, t)).collect::<Vec<_>>()))
                    })
                    .collect();
                crate::svg::Series { name: r.preset.as_str(), color, points }
            })
            .collect();
        let chart = crate::svg::line_chart(
            &format!("{scene}: median L_T over {} trials", recs[0].per_trial.len()),
            "log10 CPU time [s]",
            "L_T",
            &series,
        );
        let path = dir.join(format!("{scene}-progress.svg"));
        std::fs::write(&path, chart).with_context(|| format!("{}: cannot write", path.display()))?;
    }
    Ok(())
}
