//! `merlin run`: the whole graph with the simulated rover, driven to the goal and judged by the
//! ground truth (`merlin_evaluation::run`), with the viewer's sinks when asked for.

use std::process::ExitCode;

use anyhow::Result;
use clap::Args;
use merlin_evaluation::run::RunArgs;
use merlin_viz::sinks::SinkArgs;

/// Options of `merlin run`.
#[derive(Args, Debug, Clone)]
pub struct RunCommand {
    /// The run.
    #[command(flatten)]
    pub run: RunArgs,
    /// Rerun sinks of the run's `viz` node (none: no viz node).
    #[command(flatten)]
    pub viz: SinkArgs,
}

/// Runs `merlin run`.
pub fn run(a: &RunCommand) -> Result<ExitCode> {
    let viz = a.viz.any().then(|| a.viz.to_args());
    merlin_evaluation::run::run(&a.run, viz.as_deref())
}
