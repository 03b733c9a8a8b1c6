//! `merlin-record`: records every topic of a graph (or those asked for) to an MCAP file until
//! SIGINT/SIGTERM or `--duration`, and reports any gap in the sequence numbers.

use std::process::ExitCode;

use clap::Parser;
use merlin_recorder::cli::{RecordArgs, run_record};

/// Record the bus to MCAP.
#[derive(Parser, Debug)]
#[command(name = "merlin-record", version, about)]
struct Args {
    #[command(flatten)]
    record: RecordArgs,
}

fn main() -> ExitCode {
    merlin_bus::node::exit_code("merlin-record", run_record(&Args::parse().record).map(|_| ()))
}
