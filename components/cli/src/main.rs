//! `merlin`: the command-line front of the merlin navigation stack.
//!
//! - `merlin plan`: plan one trajectory on a scene or map and print it (or JSON with `--json`).
//! - `merlin bench`: the paper's Table 1 columns over many seeded trials per scene.
//! - `merlin tune`: a genetic algorithm over the planner's parameters; writes the tuned preset.
//! - `merlin bench-bus`: transport latency against the raw libraries; tracking-loop timing.
//! - `merlin bench-load`: a minute under load with recorder and viewer: loss, peak memory, jitter.
//! - `merlin bench-fleet`: N robots through one router: latency, router CPU, bytes, jitter with the monitor stalled.
//! - `merlin bench-link`: tracking-loop jitter with the Zenoh link fine, stalled, gone and back.
//! - `merlin run`: the whole process graph with the simulated rover; exits 0 at the goal
//!   (`--kill NODE@T`, `--hang NODE@T`: fault injection, measured in the outcome).
//! - `merlin launch GRAPH`: start and supervise a graph from a file.
//! - `merlin certs`: test certificates and Zenoh configurations for TLS with access control.
//! - `merlin fleet --robots N`: a router, N simulated robots and a monitor; exits 0 when all reached.
//! - `merlin router`: a fleet's Zenoh router (TLS, mutual authentication, access rules).
//! - `merlin goal X,Y,THETA`: send a goal to a running graph, locally or over Zenoh.
//! - `merlin estop --reason TEXT [--release]`: engage or release the e-stop, locally or over Zenoh.
//! - `merlin record FILE`: every bus message to MCAP; `merlin replay FILE`: back onto the bus.
//! - `merlin viz FILE --save OUT.rrd`: a recording as a Rerun file.
//!
//! It only parses and dispatches: the graph's runtime is `merlin-launch`, every evaluation
//! (planning trials, the tracker's closed loop, tuning, the bus benchmarks, `merlin run`'s judged
//! drive) `merlin-evaluation`; `commands` holds the few commands that are a screenful of glue.
//!
//! Exit status: 0 success, 2 no solution, 1 bad input (message on stderr).

mod commands;

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use commands::{convert, estop, goal, initial_pose, launch, plan, recording, run};
use merlin_evaluation::{bench, bench_bus, bench_fleet, bench_link, bench_load, bench_loc, bench_track, bench_worlds, fleet, tune};
use merlin_launch::{certs, router};

/// merlin: kinodynamic RRT planning for car-like robots (Hess, Kempf, Schilling 2013) and the
/// navigation stack around it.
#[derive(Parser, Debug)]
#[command(name = "merlin", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Plan one trajectory.
    Plan(plan::PlanArgs),
    /// Run seeded trials on scenes and report the paper's criteria.
    Bench(bench::BenchArgs),
    /// Tune the planner's parameters with a genetic algorithm on scenes; write the tuned preset.
    Tune(tune::TuneArgs),
    /// The three-stage tracker against open loop, pure pursuit and Stanley with the sim's model mismatch.
    BenchTrack(bench_track::BenchTrackArgs),
    /// The localisation's particle filter in closed loop: errors against the truth beside odometry alone, update time.
    BenchLoc(bench_loc::BenchLocArgs),
    /// The whole graph in seeded worlds that differ from its map: reached, collisions, recoveries.
    BenchWorlds(bench_worlds::BenchWorldsArgs),
    /// Latency of merlin's transports against raw iceoryx2 and Zenoh; the tracking loop's timing.
    BenchBus(bench_bus::BenchBusArgs),
    /// A minute of the graph at high rates with the recorder and viewer attached: messages lost, peak memory, jitter.
    BenchLoad(bench_load::BenchLoadArgs),
    /// A fleet through one router: state latency, router CPU, bytes per robot, jitter with the monitor stalled.
    BenchFleet(bench_fleet::BenchFleetArgs),
    /// The tracking loop's jitter while the Zenoh link to a laptop is fine, stalled, gone and back.
    BenchLink(bench_link::BenchLinkArgs),
    /// Make a test certificate authority, certificates and Zenoh TLS configurations (robot, operator, monitor).
    Certs(certs::CertsArgs),
    /// A fleet on this machine: a router, N simulated robots, a monitor; each robot sent its goal.
    Fleet(fleet::FleetArgs),
    /// A fleet's Zenoh router: every robot's gateway and every laptop connects to it.
    Router(router::RouterArgs),
    /// Run the whole graph with the simulated rover and drive to the goal.
    Run(Box<run::RunCommand>),
    /// Start and supervise a process graph from a file.
    Launch(launch::LaunchArgs),
    /// Send a goal to a running graph.
    Goal(goal::GoalArgs),
    /// Tell a running graph's localisation where the robot is.
    InitialPose(initial_pose::InitialPoseArgs),
    /// Engage (or `--release`) the e-stop of a running graph.
    Estop(estop::EStopArgs),
    /// Record every message of a running graph to an MCAP file.
    Record(merlin_recorder::cli::RecordArgs),
    /// Republish a recording on the bus at its recorded timing, optionally leaving out nodes that run live.
    Replay(merlin_recorder::cli::ReplayArgs),
    /// Draw a recording as a Rerun file (or stream it to a viewer).
    Viz(recording::VizArgs),
    /// Convert a recording for other tools (`--ros2`: a ROS 2 bag in MCAP).
    Convert(convert::ConvertArgs),
}

fn main() -> ExitCode {
    // a usage error is bad input: exit status 1 (clap's own default would be 2, "not found")
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 1 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    let result = match cli.command {
        Command::Plan(a) => plan::run(&a),
        Command::Bench(a) => bench::run_bench(&a),
        Command::Tune(a) => tune::run_tune(&a),
        Command::BenchTrack(a) => bench_track::run_bench_track(&a),
        Command::BenchLoc(a) => bench_loc::run_bench_loc(&a),
        Command::BenchWorlds(a) => bench_worlds::run_bench_worlds(&a),
        Command::BenchBus(a) => bench_bus::run_bench_bus(&a),
        Command::BenchLoad(a) => bench_load::run_bench_load(&a),
        Command::BenchFleet(a) => bench_fleet::run_bench_fleet(&a),
        Command::BenchLink(a) => bench_link::run_bench_link(&a),
        Command::Certs(a) => certs::run_certs(&a),
        Command::Fleet(a) => fleet::run_fleet(&a),
        Command::Router(a) => router::run_router(&a),
        Command::Run(a) => run::run(&a),
        Command::Launch(a) => launch::run(&a),
        Command::Goal(a) => goal::run(&a),
        Command::InitialPose(a) => initial_pose::run(&a),
        Command::Estop(a) => estop::run(&a),
        Command::Record(a) => recording::record(&a),
        Command::Replay(a) => recording::replay(&a),
        Command::Viz(a) => recording::viz(&a),
        Command::Convert(a) => convert::run(&a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("merlin: error: {e:#}");
            ExitCode::from(1)
        }
    }
}
