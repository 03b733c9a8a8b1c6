//! `merlin bench-worlds`: the whole graph in worlds that differ from its map. For each seed, a
//! variant of the map ([`crate::worlds`]: furniture moved, turned, removed, a box added near the
//! way; a scene or a map_server map) becomes the simulation's ground truth while the planner keeps
//! the plain map, and `merlin run --world` drives to the goal; the table says, per world, whether the
//! robot got there without touching anything, and which recoveries it needed.

use std::path::PathBuf;
use std::process::{Command, ExitCode};

use anyhow::{Context, Result, anyhow};
use clap::Args;
use serde_json::Value;

use crate::scene::SceneArgs;
use crate::stats::median;
use crate::worlds::{crossing, vary};

/// Options of `merlin bench-worlds`.
#[derive(Args, Debug)]
pub struct BenchWorldsArgs {
    /// The map: a scene (furniture tagged desk, table or cabinet) or a map_server `.yaml`
    /// (furniture: blobs up to 3 m across that touch nothing).
    #[arg(long, default_value = "config/scenes/office.json")]
    pub map: PathBuf,
    /// The start and goal (a scene's own by default; required for a map).
    #[command(flatten)]
    pub problem: SceneArgs,
    /// Worlds: seeds SEED, SEED + 1, ...
    #[arg(long, default_value_t = 20)]
    pub count: u64,
    /// First seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Where the worlds, each run's logs and the table go.
    #[arg(long, default_value = "logs/worlds")]
    pub out: PathBuf,
    /// Give each run up after this long [s].
    #[arg(long, default_value_t = 150.0)]
    pub time_limit: f64,
    /// Instead of changed furniture, the map itself with a person crossing the way (a scene
    /// only; `worlds::crossing`): timed ahead of the robot, at a seeded place and speed.
    #[arg(long)]
    pub crossing: bool,
    /// The simulated rover of each run (`merlin run --rover`): `sim` by default, the in-process
    /// one the published figures were measured on (no inertia, no serial line, one process fewer
    /// on a 2-core machine).
    #[arg(long, value_enum, default_value_t = crate::run::Rover::Sim)]
    pub rover: crate::run::Rover,
}

/// Runs `merlin bench-worlds`: exit 0 when the robot reached the goal in every world without a
/// collision.
pub fn run_bench_worlds(a: &BenchWorldsArgs) -> Result<ExitCode> {
    std::fs::create_dir_all(&a.out).with_context(|| format!("{}: cannot create", a.out.display()))?;
    let merlin = std::env::current_exe().context("the merlin binary")?;
    let ends = a.problem.endpoints(&a.problem.load(&a.map)?)?;
    // the options merlin run needs for the same problem
    let mut passed = Vec::new();
    for (flag, v) in [("--start", &a.problem.start), ("--goal", &a.problem.goal)] {
        if let Some(v) = v {
            passed.extend([flag.to_string(), v.clone()]);
        }
    }
    for (flag, v) in [("--pos-tol", a.problem.pos_tol), ("--yaw-tol", a.problem.yaw_tol)] {
        if let Some(v) = v {
            passed.extend([flag.to_string(), v.to_string()]);
        }
    }
    let mut rows = Vec::new();
    for seed in a.seed..a.seed + a.count {
        let v = if a.crossing { crossing(&a.map, &ends, seed)? } else { vary(&a.map, &ends, seed)? };
        let world = v.write(&a.out, &format!("world-{seed}"))?;
        let logs = a.out.join(format!("run-{seed}"));
        let out = Command::new(&merlin)
            .args(["run", "--json", "--map"])
            .arg(&a.map)
            .args(&passed)
            .arg("--world")
            .arg(&world)
            .arg("--log-dir")
            .arg(&logs)
            .args(["--seed", &seed.to_string(), "--time-limit", &a.time_limit.to_string()])
            .args(["--rover", a.rover.name()])
            .output()
            .context("merlin run")?;
        std::fs::write(logs.join("run.stderr"), &out.stderr).ok();
        let text = String::from_utf8_lossy(&out.stdout);
        let outcome: Value =
            serde_json::from_str(text.trim()).map_err(|e| anyhow!("world {seed}: no outcome from merlin run ({e}): {text}"))?;
        // with a person crossing: nothing may be left where it walked
        let ok = outcome["reached"] == true && outcome["collisions"] == 0 && (!a.crossing || outcome["ghost_cells"] == 0);
        println!(
            "world {seed:3}: {} in {:5.1} s, {} collision(s), ghost cells {}, recoveries {}, {} | {}",
            if ok { "reached" } else { "FAILED " },
            outcome["time"].as_f64().unwrap_or(f64::NAN),
            outcome["collisions"],
            outcome["ghost_cells"],
            outcome["recoveries"],
            outcome["reason"].as_str().unwrap_or(""),
            v.changes.join("; ")
        );
        rows.push(serde_json::json!({ "seed": seed, "changes": v.changes, "ok": ok, "outcome": outcome }));
    }
    let reached = rows.iter().filter(|r| r["ok"] == true).count();
    let times: Vec<f64> = rows.iter().filter_map(|r| r["outcome"]["time"].as_f64()).collect();
    println!("{reached}/{} worlds reached without a collision; median time {:.1} s", rows.len(), median(&times));
    let table = a.out.join("bench-worlds.json");
    std::fs::write(&table, serde_json::to_string_pretty(&rows)?).with_context(|| format!("{}: cannot write", table.display()))?;
    Ok(if reached == rows.len() { ExitCode::SUCCESS } else { ExitCode::from(2) })
}
