//! `merlin bench-loc`: `merlin-localisation`'s particle filter in closed loop with the simulated
//! rover (slip, steering bias, scan noise), the three-stage tracker driving on its estimate, on
//! scenes and maps: the estimate's errors against the truth beside wheel odometry alone, and the
//! time each scan's update takes. The runs are `merlin bench-track`'s (planned, seeded) with the
//! filter in the loop.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, anyhow};
use clap::Args;
use merlin_localisation::LocalisationConfig;
use serde::Serialize;

use crate::bench_track::{BenchTrackArgs, LocaliseOn, track};
use crate::stats::{median, percentile};

/// Options of `merlin bench-loc`.
#[derive(Args, Debug)]
pub struct BenchLocArgs {
    /// The runs: scenes, seeds, planner, sim settings (those of `merlin bench-track`; the
    /// controller is the three-stage tracker).
    #[command(flatten)]
    pub track: BenchTrackArgs,
    /// Filter settings (TOML with a [localisation] table); default config/nodes/localisation.toml.
    #[arg(long)]
    pub localisation_config: Option<PathBuf>,
    /// Cell size of the map the filter localises on [m].
    #[arg(long, default_value_t = 0.05)]
    pub map_resolution: f64,
    /// The map the filter localises on, where it differs from the world driven in (the
    /// `--scene`): a scene `.json` or map_server `.yaml`.
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Localise globally: no initial pose, particles over the whole free space.
    #[arg(long)]
    pub global: bool,
}

/// One scene's figures.
#[derive(Debug, Serialize)]
pub struct LocRow {
    /// Scene file stem.
    pub scene: String,
    /// Runs.
    pub runs: usize,
    /// Runs whose plan failed (nothing driven; bench-track's failures).
    pub plan_failures: usize,
    /// Runs that reached the goal (on the estimate).
    pub reached: usize,
    /// Runs with a collision.
    pub collisions: usize,
    /// Runs whose estimate converged (within 0.2 m and 0.2 rad, localised).
    pub converged: usize,
    /// Median simulated time to convergence [s].
    pub converged_after_median: f64,
    /// Pushes (kidnaps) recovered from, of all pushed.
    pub recovered: usize,
    /// Pushes, all runs.
    pub pushes: usize,
    /// Median time to recover from a push [s].
    pub recovered_after_median: f64,
    /// Longest time to recover from a push [s].
    pub recovered_after_max: f64,
    /// Position RMS over every scan of every run [m].
    pub rms: f64,
    /// Largest position error of any run [m].
    pub max: f64,
    /// Heading RMS over every scan of every run [rad].
    pub heading_rms: f64,
    /// Wheel odometry alone: position RMS [m].
    pub odom_rms: f64,
    /// Wheel odometry alone: largest position error [m].
    pub odom_max: f64,
    /// Update time per scan, median [ms].
    pub update_p50_ms: f64,
    /// Update time per scan, 99th percentile [ms].
    pub update_p99_ms: f64,
    /// Every run (None: its plan failed).
    pub per_run: Vec<Option<LocRun>>,
}

/// One run's figures.
#[derive(Debug, Serialize)]
pub struct LocRun {
    /// Reached the goal.
    pub reached: bool,
    /// Collided.
    pub collided: bool,
    /// The localisation's errors.
    pub localisation: Option<crate::closed_loop::LocStats>,
}

/// Runs `merlin bench-loc`.
pub fn run_bench_loc(a: &BenchLocArgs) -> Result<ExitCode> {
    let name = a.localisation_config.as_ref().map_or("config/nodes/localisation.toml".into(), |p| p.display().to_string());
    let cfg: LocalisationConfig =
        merlin_presets::node_table(a.localisation_config.as_deref(), "localisation", merlin_presets::LOCALISATION)?;
    cfg.validate().map_err(|e| anyhow!("{name}: {e}"))?;
    if !(a.map_resolution.is_finite() && a.map_resolution > 0.0) {
        anyhow::bail!("--map-resolution: must be a finite number > 0 [m], got {}", a.map_resolution);
    }
    let mut track_args = BenchTrackArgs { controllers: vec!["three_stage".into()], json: None, ..a.track.clone() };
    track_args.controllers = vec!["three_stage".into()];
    let rows = track(&track_args, Some(&LocaliseOn { map: a.map.clone(), cfg, resolution: a.map_resolution, global: a.global }))?;
    let out: Vec<LocRow> = rows
        .iter()
        .map(|r| {
            let runs: Vec<_> = r.per_run.iter().flatten().collect();
            let loc: Vec<_> = runs.iter().filter_map(|o| o.localisation.as_ref()).collect();
            // pooled over the runs' scans: the mean of squares weighted alike per run
            let pooled = |f: &dyn Fn(&crate::closed_loop::LocStats) -> f64| {
                (loc.iter().map(|l| f(l).powi(2)).sum::<f64>() / loc.len().max(1) as f64).sqrt()
            };
            let times: Vec<f64> = loc.iter().flat_map(|l| l.update_seconds.iter().map(|s| s * 1e3)).collect();
            LocRow {
                scene: r.scene.clone(),
                runs: r.runs,
                plan_failures: r.plan_failures,
                reached: r.reached,
                collisions: r.collisions,
                converged: loc.iter().filter(|l| l.converged_after.is_some()).count(),
                converged_after_median: median(&loc.iter().filter_map(|l| l.converged_after).collect::<Vec<_>>()),
                pushes: loc.iter().map(|l| l.recovered_after.len()).sum(),
                recovered: loc.iter().flat_map(|l| l.recovered_after.iter()).filter(|r| r.is_some()).count(),
                recovered_after_median: median(&loc.iter().flat_map(|l| l.recovered_after.iter().flatten().copied()).collect::<Vec<_>>()),
                recovered_after_max: loc.iter().flat_map(|l| l.recovered_after.iter().flatten().copied()).fold(f64::NAN, f64::max),
                rms: pooled(&|l| l.rms),
                max: loc.iter().map(|l| l.max).fold(0.0, f64::max),
                heading_rms: pooled(&|l| l.heading_rms),
                odom_rms: pooled(&|l| l.odom_rms),
                odom_max: loc.iter().map(|l| l.odom_max).fold(0.0, f64::max),
                update_p50_ms: median(&times),
                update_p99_ms: percentile(&times, 99.0),
                per_run: r
                    .per_run
                    .iter()
                    .map(|o| o.as_ref().map(|o| LocRun { reached: o.reached, collided: o.collided, localisation: o.localisation.clone() }))
                    .collect(),
            }
        })
        .collect();
    if out.iter().any(|r| r.pushes > 0) {
        println!("| scene | pushes recovered | recovery median [s] | recovery max [s] |\n|---|---|---|---|");
        for r in &out {
            println!("| {} | {}/{} | {:.1} | {:.1} |", r.scene, r.recovered, r.pushes, r.recovered_after_median, r.recovered_after_max);
        }
    }
    println!(
        "| scene | plans failed | reached | collisions | converged | RMS [m] | max [m] | heading RMS [deg] | odometry RMS [m] | odometry max [m] | update p50 / p99 [ms] |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for r in &out {
        println!(
            "| {} | {} | {}/{} | {} | {}/{} | {:.3} | {:.3} | {:.2} | {:.3} | {:.3} | {:.2} / {:.2} |",
            r.scene,
            r.plan_failures,
            r.reached,
            r.runs,
            r.collisions,
            r.converged,
            r.runs,
            r.rms,
            r.max,
            r.heading_rms.to_degrees(),
            r.odom_rms,
            r.odom_max,
            r.update_p50_ms,
            r.update_p99_ms
        );
    }
    if let Some(p) = &a.track.json {
        std::fs::write(p, serde_json::to_string_pretty(&out)?).with_context(|| format!("{}: cannot write", p.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}
