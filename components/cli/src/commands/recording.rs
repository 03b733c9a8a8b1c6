//! `merlin record`, `merlin replay` and `merlin viz`: recordings of the bus and their pictures.
//! The loops live in `merlin-recorder` and `merlin-viz` (shared with the node binaries).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::Args;
use merlin_recorder::cli::{RecordArgs, ReplayArgs, run_record, run_replay};
use merlin_recorder::file::Recording;
use merlin_viz::sinks::{SinkArgs, open};
use merlin_viz::{Painter, paint_recording};

/// Options of `merlin viz`.
#[derive(Args, Debug, Clone)]
pub struct VizArgs {
    /// The MCAP recording to draw.
    pub file: PathBuf,
    /// Write the picture to this `.rrd` file.
    #[arg(long)]
    pub save: Option<PathBuf>,
    /// Other sinks (a viewer to stream to, a server).
    #[command(flatten)]
    pub sinks: SinkArgs,
    /// Robot file for the footprint (default MERLIN).
    #[arg(long)]
    pub robot: Option<PathBuf>,
}

/// Runs `merlin record`.
pub fn record(a: &RecordArgs) -> Result<ExitCode> {
    let r = run_record(a)?;
    Ok(if r.missing == 0 { ExitCode::SUCCESS } else { ExitCode::from(3) })
}

/// Runs `merlin replay`.
pub fn replay(a: &ReplayArgs) -> Result<ExitCode> {
    run_replay(a)?;
    Ok(ExitCode::SUCCESS)
}

/// Runs `merlin viz FILE --save OUT.rrd`: the recording drawn offline, as a live run would be.
pub fn viz(a: &VizArgs) -> Result<ExitCode> {
    let mut sinks = a.sinks.clone();
    if a.save.is_some() {
        sinks.save_rrd = a.save.clone();
    }
    if !sinks.any() {
        bail!("merlin viz: give --save OUT.rrd (or --rerun-connect ADDR)");
    }
    let recording = Recording::open(&a.file)?;
    let robot = merlin_presets::robot(a.robot.as_deref())?;
    let mut painter = Painter::new(open(&sinks)?, robot.footprint).context("cannot start the Rerun stream")?;
    let stats = paint_recording(&mut painter, &recording).context("drawing the recording")?;
    painter.stream().flush_blocking().context("writing the Rerun stream")?;
    eprintln!("merlin viz: {}: {} messages drawn, {} rejected", a.file.display(), stats.drawn, stats.rejected);
    Ok(ExitCode::SUCCESS)
}
