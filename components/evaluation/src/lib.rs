//! merlin measured. Everything the `merlin` command evaluates, as a library, so the command-line
//! program only parses and dispatches:
//!
//! - a map and the user's options resolved into a problem, in one place ([`scene`]);
//! - seeded planner trials per scene or MovingAI problem, the paper's Table 1 columns, OMPL's
//!   benchmark logs for Planner Arena ([`bench`], [`summary`], [`ompl_log`], [`report`], [`svg`]);
//! - the tracker in closed loop with the simulated rover ([`closed_loop`], [`bench_track`]);
//! - the genetic algorithm's tuning run ([`tune`]);
//! - the bus benchmarks: transport latency, a minute under load, a stalled link ([`bench_bus`],
//!   [`bench_load`], [`bench_link`], over a [`live`] graph);
//! - `merlin run`: the whole graph with the simulated rover, judged by its ground truth ([`run`],
//!   [`judge`]); in seeded worlds that differ from the map ([`worlds`], [`bench_worlds`]).
//!
//! Every figure is reported with the one rank rule of [`stats`]; CPU time comes from [`clock`].

#![warn(missing_docs)]

pub mod bench;
pub mod bench_bus;
pub mod bench_fleet;
pub mod bench_link;
pub mod bench_load;
pub mod bench_loc;
pub mod bench_track;
pub mod bench_worlds;
pub mod clock;
pub mod closed_loop;
pub mod estop_drill;
pub mod fleet;
pub mod judge;
pub mod live;
pub mod map_judge;
pub mod ompl_log;
pub mod pose_judge;
pub mod report;
pub mod run;
pub mod scene;
pub mod stats;
pub mod summary;
pub mod svg;
pub mod tune;
pub mod worlds;
