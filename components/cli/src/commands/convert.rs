//! `merlin convert FILE.mcap --ros2 --out OUT.mcap`: a merlin recording rewritten as a ROS 2 bag
//! in MCAP (`cdr` messages, `ros2msg` schemas), for `ros2 bag`, Foxglove and `rosbags`. The
//! conversion lives in `merlin-ros2` (`merlin_ros2::bag`), beside the live node's translation.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Result, bail};
use clap::Args;

/// Options of `merlin convert`.
#[derive(Args, Debug, Clone)]
pub struct ConvertArgs {
    /// The merlin recording (`merlin record`, `merlin run --record`).
    pub file: PathBuf,
    /// Convert to a ROS 2 bag (MCAP, CDR): the one target there is.
    #[arg(long)]
    pub ros2: bool,
    /// Where the converted file goes (default: beside FILE, its name ending `-ros2.mcap`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Robot file (for the wheelbase of odometry's yaw rate; default MERLIN).
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// Print what was written as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Runs `merlin convert`.
pub fn run(a: &ConvertArgs) -> Result<ExitCode> {
    if !a.ros2 {
        bail!("convert: say what to convert to (--ros2)");
    }
    let robot = merlin_presets::robot(a.robot.as_deref())?;
    let stem = a.file.file_stem().map_or("recording".into(), |s| s.to_string_lossy().to_string());
    let out = a.out.clone().unwrap_or_else(|| a.file.with_file_name(format!("{stem}-ros2.mcap")));
    let same = |p: &std::path::Path| std::fs::canonicalize(p).ok();
    if same(&out).is_some() && same(&out) == same(&a.file) {
        bail!("convert: --out {} is the input file {}", out.display(), a.file.display());
    }
    let report = merlin_ros2::bag::convert(&a.file, &out, robot.wheelbase)?;
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        let total: u64 = report.messages.values().sum();
        println!("{}: {total} ROS 2 messages on {} topics", out.display(), report.messages.len());
        for (t, n) in &report.messages {
            println!("  {t}: {n}");
        }
        if !report.not_converted.is_empty() {
            println!("  not converted (no ROS counterpart): {:?}", report.not_converted);
        }
    }
    Ok(ExitCode::SUCCESS)
}
