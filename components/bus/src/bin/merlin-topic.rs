//! `merlin-topic`: publish or echo merlin topics from the command line, like `ros2 topic
//! pub/echo`, on the local bus or (with `--transport zenoh`) over the network. `echo TOPIC` prints
//! every message as one JSON line, `pub TOPIC JSON` publishes one, `readers TOPIC` names the
//! nodes subscribed to a topic of the local bus (iceoryx2's record of the ports); the grid commands move occupancy grids of any size through
//! shared memory and print a checksum per message, computed on the sample in place.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::{Parser, Subcommand};
use merlin_bus::any::AnyMessage;
use merlin_bus::node::Stamper;
use merlin_bus::{LocalBus, Message, Node, NodeArgs, copied_bytes, serialized_bytes};
use merlin_interfaces::{
    ClearRequest, DriveCommand, Frame, Goal, Grid, GridHeader, Header, Heartbeat, Pose2, ReplanRequest, Scan, Status, TrackingState,
    Trajectory, VehicleState, topics,
};

/// Publish or echo merlin topics on the local (iceoryx2) bus.
#[derive(Parser, Debug)]
#[command(name = "merlin-topic", version, about)]
struct Cli {
    #[command(flatten)]
    node: NodeArgs,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Print every message on TOPIC as one JSON line (and each loss found on a reliable topic as
    /// one JSON line on stderr, `{"lost": N, "said": ...}`).
    Echo {
        /// The topic (map, map_update, state, truth, scan, goal, trajectory, drive, replan, status, heartbeat).
        topic: String,
        /// Exit after this many messages (default: run until stopped).
        #[arg(long)]
        count: Option<u64>,
        /// Give up after this long [s] (exit status 1 if fewer than --count arrived).
        #[arg(long)]
        timeout: Option<f64>,
        /// Wait this long [ms] between reads (a slow subscriber, whose buffer overflows).
        #[arg(long, default_value_t = 2)]
        poll_ms: u64,
    },
    /// Publish MESSAGE, JSON as `echo` prints it, on TOPIC: any message, also one the nodes must
    /// refuse (what their input checks are tested with). Its header is stamped now and numbered.
    Pub {
        /// The topic.
        topic: String,
        /// The message as JSON.
        message: String,
        /// How many times.
        #[arg(long, default_value_t = 1)]
        count: u64,
        /// The first alone, then after this pause [ms] all the others back to back (a burst; the
        /// subscribers have seen the publisher before it).
        #[arg(long)]
        burst_after_ms: Option<u64>,
        /// Pause between them [ms] (the first waits as long, for subscribers to connect).
        #[arg(long, default_value_t = 200)]
        interval_ms: u64,
    },
    /// Publish drive commands at a fixed rate; prints the stamp of the last one.
    PubDrive {
        /// Speed [m/s].
        #[arg(long, allow_hyphen_values = true)]
        speed: f64,
        /// Steering angle [rad].
        #[arg(long, allow_hyphen_values = true, default_value_t = 0.0)]
        steer: f64,
        /// Rate [Hz].
        #[arg(long, default_value_t = 50.0)]
        rate: f64,
        /// How many commands.
        #[arg(long)]
        count: u64,
        /// Stamp each command this long [s] before it is sent: a burst that waited in a queue.
        #[arg(long, default_value_t = 0.0)]
        stamp_age: f64,
        /// The topic: `drive` (as the tracker) or `teleop` (as an operator).
        #[arg(long, default_value = "drive")]
        topic: String,
    },
    /// Publish `count` occupancy grids of `cells` cells on the map topic.
    PubGrid {
        /// Cells per grid (1 MiB = 1048576).
        #[arg(long)]
        cells: usize,
        /// How many grids.
        #[arg(long, default_value_t = 1)]
        count: u64,
        /// Pause between grids [ms].
        #[arg(long, default_value_t = 20)]
        interval_ms: u64,
        /// The first alone, then after this pause [ms] the others back to back (a burst).
        #[arg(long)]
        burst_after_ms: Option<u64>,
        /// Build each grid in the process's memory and publish a copy (the copying path), instead
        /// of writing it straight into the loaned shared memory.
        #[arg(long)]
        copy: bool,
    },
    /// Name the nodes subscribed to TOPIC on the local bus now, one a line (fixed-size topics:
    /// state, truth, odom, goal, drive, teleop, estop, status, heartbeat, ...).
    Readers {
        /// The topic.
        topic: String,
    },
    /// Receive `count` grids on the map topic and print one JSON line each (and one per loss
    /// found: `{"lost": N, ...}`).
    EchoGrid {
        /// How many grids before exiting.
        #[arg(long, default_value_t = 1)]
        count: u64,
        /// Give up after this long [s] (exit status 1 if fewer than --count arrived).
        #[arg(long, default_value_t = 20.0)]
        timeout: f64,
        /// Take each grid as an owned message (a copy out of shared memory) instead of reading it
        /// in place.
        #[arg(long)]
        copy: bool,
        /// Wait this long [ms] between reads (a slow subscriber, whose buffer overflows).
        #[arg(long, default_value_t = 2)]
        poll_ms: u64,
        /// Exit (successfully) once the grid numbered this was read, whatever --count says.
        #[arg(long)]
        last_seq: Option<u64>,
    },
}

/// The value of cell `i` of grid `seq`: any deterministic pattern the echo side can check.
fn cell(i: usize, seq: u64) -> i8 {
    ((i as u64 * 31 + seq) % 101) as i8
}

/// A checksum over the cells (FNV-1a).
fn checksum(cells: &[i8]) -> u64 {
    cells.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &c| (h ^ (c as u8 as u64)).wrapping_mul(0x0100_0000_01b3))
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let (prefix, robot) = (cli.node.prefix.clone(), cli.node.robot_id.clone());
    match cli.command {
        Command::Echo { topic, count, timeout, poll_ms } => {
            let t = topics::by_name(&topic).ok_or_else(|| {
                anyhow::anyhow!(
                    "unknown topic {topic:?}; the topics are: {}",
                    topics::ALL.iter().map(|t| t.name).collect::<Vec<_>>().join(", ")
                )
            })?;
            let node = Node::start("merlin-topic-echo", &cli.node)?;
            match t.payload {
                "Grid" => echo::<Grid>(&node, t, count, timeout, poll_ms),
                "VehicleState" => echo::<VehicleState>(&node, t, count, timeout, poll_ms),
                "Scan" => echo::<Scan>(&node, t, count, timeout, poll_ms),
                "Goal" => echo::<Goal>(&node, t, count, timeout, poll_ms),
                "Trajectory" => echo::<Trajectory>(&node, t, count, timeout, poll_ms),
                "DriveCommand" => echo::<DriveCommand>(&node, t, count, timeout, poll_ms),
                "ReplanRequest" => echo::<ReplanRequest>(&node, t, count, timeout, poll_ms),
                "ClearRequest" => echo::<ClearRequest>(&node, t, count, timeout, poll_ms),
                "TrackingState" => echo::<TrackingState>(&node, t, count, timeout, poll_ms),
                "Status" => echo::<Status>(&node, t, count, timeout, poll_ms),
                "Heartbeat" => echo::<Heartbeat>(&node, t, count, timeout, poll_ms),
                "EStop" => echo::<merlin_interfaces::EStop>(&node, t, count, timeout, poll_ms),
                other => Err(anyhow::anyhow!("topic {} carries {other}, which echo cannot print", t.name)),
            }
        }
        Command::Readers { topic } => {
            let t = topics::by_name(&topic).ok_or_else(|| anyhow::anyhow!("unknown topic {topic:?}"))?;
            let bus = LocalBus::new(&prefix, &robot, "merlin-topic-readers")?;
            let names = match t.payload {
                "VehicleState" => bus.subscriber_nodes::<VehicleState>(t)?,
                "Goal" => bus.subscriber_nodes::<Goal>(t)?,
                "DriveCommand" => bus.subscriber_nodes::<DriveCommand>(t)?,
                "EStop" => bus.subscriber_nodes::<merlin_interfaces::EStop>(t)?,
                "Status" => bus.subscriber_nodes::<Status>(t)?,
                "Heartbeat" => bus.subscriber_nodes::<Heartbeat>(t)?,
                "ReplanRequest" => bus.subscriber_nodes::<ReplanRequest>(t)?,
                "ClearRequest" => bus.subscriber_nodes::<ClearRequest>(t)?,
                other => {
                    anyhow::bail!("readers: topic {} carries {other}, a message with a slice; only fixed-size topics are listed", t.name)
                }
            };
            names.iter().for_each(|n| println!("{n}"));
            Ok(ExitCode::SUCCESS)
        }
        Command::Pub { topic, message, count, interval_ms, burst_after_ms } => {
            let t = topics::by_name(&topic).ok_or_else(|| anyhow::anyhow!("unknown topic {topic:?}"))?;
            let mut value: serde_json::Value = serde_json::from_str(&message).map_err(|e| anyhow::anyhow!("message: not JSON: {e}"))?;
            let node = Node::start("merlin-topic-pub", &cli.node)?;
            let publ = merlin_bus::any::TopicPublisher::new(&node.bus, t)?;
            for seq in 1..=count {
                let pause = match burst_after_ms {
                    Some(b) if seq == 2 => b,
                    Some(_) if seq > 2 => 0,
                    _ => interval_ms,
                };
                node.sleep_until(Instant::now() + Duration::from_millis(pause));
                let header = if value.get("header").is_some() { value.get_mut("header") } else { value.pointer_mut("/info/header") };
                if let Some(h) = header {
                    h["stamp_ns"] = merlin_bus::node::now_ns().into();
                    h["seq"] = seq.into();
                }
                let m = AnyMessage::from_json(t.payload, value.to_string().as_bytes())
                    .map_err(|e| anyhow::anyhow!("message: not a {} of topic {}: {e}", t.payload, t.name))?;
                publ.publish(&m)?;
            }
            println!("{}", serde_json::json!({ "sent": count, "topic": t.name }));
            Ok(ExitCode::SUCCESS)
        }
        Command::PubDrive { speed, steer, rate, count, stamp_age, topic } => {
            let t = [topics::DRIVE, topics::TELEOP]
                .into_iter()
                .find(|t| t.name == topic)
                .ok_or_else(|| anyhow::anyhow!("--topic: {topic:?} is not drive or teleop"))?;
            if !(rate.is_finite() && rate > 0.0) {
                anyhow::bail!("--rate: must be > 0, got {rate}");
            }
            if !(stamp_age.is_finite() && stamp_age >= 0.0) {
                anyhow::bail!("--stamp-age: must be >= 0 [s], got {stamp_age}");
            }
            let node = Node::start("merlin-topic-drive", &cli.node)?;
            let p = node.bus.publisher::<DriveCommand>(&t)?;
            let mut stamp = Stamper::default();
            let period = Duration::from_secs_f64(1.0 / rate);
            let mut next = Instant::now();
            let mut last_stamp_ns = 0;
            for _ in 0..count {
                if !node.running() {
                    break;
                }
                let mut header = stamp.next(Frame::BaseLink);
                header.stamp_ns = header.stamp_ns.saturating_sub((stamp_age * 1e9) as u64);
                last_stamp_ns = header.stamp_ns;
                p.publish(&DriveCommand { header, speed, steer })?;
                next += period;
                node.sleep_until(next);
            }
            println!("{}", serde_json::json!({ "sent": count, "last_stamp_ns": last_stamp_ns }));
            Ok(ExitCode::SUCCESS)
        }
        Command::PubGrid { cells, count, interval_ms, burst_after_ms, copy } => {
            let bus = LocalBus::new(&prefix, &robot, "merlin-topic-pub")?;
            let publisher = bus.slice_publisher::<GridHeader, i8>(&topics::MAP)?;
            let width = (cells as f64).sqrt().floor().max(1.0) as u32;
            let height = cells.div_ceil(width as usize) as u32;
            for seq in 1..=count {
                let info = GridHeader {
                    header: Header { stamp_ns: 0, seq, frame: Frame::Map },
                    width,
                    height,
                    resolution: 0.05,
                    origin: Pose2::default(),
                };
                let n = width as usize * height as usize;
                let sum = checksum(&(0..n).map(|i| cell(i, seq)).collect::<Vec<_>>());
                if copy {
                    let cells: Vec<i8> = (0..n).map(|i| cell(i, seq)).collect();
                    publisher.publish_slice(info, &cells)?;
                } else {
                    publisher.publish_with(info, n, |i| cell(i, seq))?;
                }
                println!("{}", serde_json::json!({"seq": seq, "cells": n, "checksum": sum, "copied_bytes": copied_bytes()}));
                let pause = match burst_after_ms {
                    Some(b) if seq == 1 => b,
                    Some(_) => 0,
                    None => interval_ms,
                };
                if pause > 0 {
                    bus.wait(Duration::from_millis(pause));
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::EchoGrid { count, timeout, copy, poll_ms, last_seq } => {
            let node = Node::start("merlin-topic-echo", &cli.node)?;
            let mut subscriber = node.bus.subscriber::<Grid>(&topics::MAP)?;
            println!("{}", serde_json::json!({"ready": true}));
            let t0 = Instant::now();
            let mut got = 0;
            let mut newest = 0;
            let line = |seq: u64, n: usize, sum: u64, valid: bool| {
                serde_json::json!({"seq": seq, "cells": n, "checksum": sum, "valid": valid,
                    "serialized_bytes": serialized_bytes(), "copied_bytes": copied_bytes()})
            };
            while got < count && last_seq.is_none_or(|l| newest < l) {
                let errors = if copy {
                    let (all, errors) = subscriber.drain();
                    for g in all {
                        println!("{}", line(g.info.header.seq, g.cells.len(), checksum(&g.cells), g.info.validate(g.cells.len()).is_ok()));
                        (got, newest) = (got + 1, g.info.header.seq);
                    }
                    errors
                } else {
                    // read in place: the checksum runs over the shared-memory slice itself
                    subscriber.drain_view(|(h, cells)| {
                        println!("{}", line(h.header.seq, cells.len(), checksum(cells), h.validate(cells.len()).is_ok()));
                        (got, newest) = (got + 1, h.header.seq);
                    })
                };
                for e in errors {
                    println!("{}", serde_json::json!({"lost": subscriber.lost(), "what": e.what, "said": e.to_string()}));
                }
                if t0.elapsed().as_secs_f64() > timeout {
                    eprintln!("merlin-topic: timeout after {got} of {count} grids");
                    return Ok(ExitCode::from(1));
                }
                std::thread::sleep(Duration::from_millis(poll_ms));
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// Prints messages `M` of topic `t` as JSON lines until `count` or `timeout`, reading every
/// `poll_ms`.
fn echo<M: Message>(
    node: &Node,
    t: &merlin_interfaces::Topic,
    count: Option<u64>,
    timeout: Option<f64>,
    poll_ms: u64,
) -> anyhow::Result<ExitCode> {
    let mut sub = node.bus.subscriber::<M>(t)?;
    let t0 = Instant::now();
    let mut got = 0u64;
    while node.running() {
        let (all, errors) = sub.drain();
        for m in all {
            println!("{}", serde_json::to_string(&m)?);
            got += 1;
            if count.is_some_and(|c| got >= c) {
                return Ok(ExitCode::SUCCESS);
            }
        }
        for e in errors {
            match e.what {
                // a loss is a finding: one JSON line on stderr (stdout holds only messages)
                "lost" => eprintln!("{}", serde_json::json!({"lost": sub.lost(), "said": e.to_string()})),
                _ => eprintln!("merlin-topic: {e}"),
            }
        }
        if timeout.is_some_and(|t| t0.elapsed().as_secs_f64() > t) {
            eprintln!("merlin-topic: timeout after {got} messages on {}", t.name);
            return Ok(if count.is_some() { ExitCode::from(1) } else { ExitCode::SUCCESS });
        }
        std::thread::sleep(Duration::from_millis(poll_ms));
    }
    Ok(ExitCode::SUCCESS)
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 1 } else { 0 });
        }
    };
    match run(cli) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("merlin-topic: error: {e:#}");
            ExitCode::from(1)
        }
    }
}
