//! `merlin-gateway`: the robot's door to the network. It forwards chosen local (iceoryx2) topics
//! to Zenoh under `merlin/<robot_id>/<topic>`, and takes goals from `merlin/<robot_id>/goal`
//! (and, with `--allow-teleop`, drive commands from `merlin/<robot_id>/teleop`) into the local
//! graph after validating them. E-stops from `merlin/<robot_id>/estop` always come in: one that
//! engages is passed on even when malformed (the bridge stops on it and says what was wrong). It is a process of its own, so the local control loop never
//! waits on the network: a slow or absent remote side only ever slows the gateway.
//!
//! The network's share: the ground truth is never forwarded unless asked for (`--forward`),
//! best-effort topics go out at most at their `--max-rate` (scans at 2 Hz, the state at 20 Hz by
//! default; the map goes once and then as changed rectangles, as mapping publishes it), and every
//! endpoint is TLS with mutual authentication (listening: with access rules) or plain TCP on
//! loopback with `--plain-tcp-on-loopback` (`merlin_bus::remote::check_endpoints`).
//!
//! Status codes: `merlin_interfaces::GatewayStatus`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use clap::Parser;
use merlin_bus::remote::{ZenohPublisher, ZenohSubscriber};
use merlin_bus::{Bus, BusError, LocalBus, Message, Node, NodeArgs, Pub, Sub, ZenohBus};
use merlin_interfaces::{
    ClearRequest, DriveCommand, EStop, GatewayStatus, Goal, Grid, Heartbeat, Level, ParticleCloud, PoseEstimate, ReplanRequest, Scan,
    Status, Topic, Trajectory, VehicleState, topics,
};

/// Forward local topics to Zenoh; take goals from it.
#[derive(Parser, Debug)]
#[command(name = "merlin-gateway", version, about)]
struct Args {
    /// The local graph (prefix, robot id) and the Zenoh session (config file, mode, endpoints).
    #[command(flatten)]
    node: NodeArgs,
    /// Local topics forwarded to Zenoh, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "state,trajectory,status,heartbeat,map,map_update,scan,estop")]
    forward: Vec<String>,
    /// Topics taken from Zenoh into the local bus, comma-separated: for nodes that run on
    /// another machine (e.g. `trajectory,status,heartbeat` for a planner on a laptop). The gateway
    /// never hears its own messages, so a topic may go both ways.
    #[arg(long, value_delimiter = ',')]
    import: Vec<String>,
    /// Accept drive commands from `merlin/<robot>/teleop` (off: nobody on the network can steer).
    #[arg(long)]
    allow_teleop: bool,
    /// The most a best-effort topic is forwarded per second, TOPIC=HZ, comma-separated (a topic
    /// not named goes at its own rate; reliable topics always do); `none`: no cap at all.
    #[arg(long, value_delimiter = ',', default_value = "scan=2,state=20")]
    max_rate: Vec<String>,
    /// Allow plain-TCP endpoints on loopback (development on one machine); anything else must
    /// be TLS with mutual authentication.
    #[arg(long)]
    plain_tcp_on_loopback: bool,
    /// Robot file (TOML with a [robot] table), for the teleop limits; default MERLIN.
    #[arg(long)]
    robot: Option<PathBuf>,
}

fn main() -> ExitCode {
    merlin_bus::node::exit_code("merlin-gateway", run(&Args::parse()))
}

/// Moves one topic from the local bus to Zenoh.
trait Forward {
    /// Forwards what waits; returns how many and the errors met.
    fn pump(&mut self) -> (usize, Vec<BusError>);
}

/// Moves one topic from Zenoh to the local bus.
struct Importer<M: Message> {
    from: ZenohSubscriber<M>,
    to: Pub<M>,
}

impl<M: Message> Forward for Importer<M> {
    fn pump(&mut self) -> (usize, Vec<BusError>) {
        let (mut n, mut errors) = (0, Vec::new());
        // late local subscribers get the topic's history
        if let Err(e) = self.to.serve() {
            errors.push(e);
        }
        for _ in 0..1024 {
            match self.from.receive() {
                Ok(Some(m)) => {
                    n += 1;
                    if let Err(e) = self.to.publish(&m) {
                        errors.push(e);
                    }
                }
                Ok(None) => break,
                Err(e) => errors.push(e),
            }
        }
        (n, errors)
    }
}

fn importer<M: Message>(local: &Bus, zenoh: &ZenohBus, t: &Topic) -> Result<Box<dyn Forward>> {
    Ok(Box::new(Importer::<M> { from: zenoh.subscriber(t)?, to: local.publisher(t)? }))
}

/// A mover of topic `t` in either direction, by its payload type (forwarding at most once per `period_ns`).
fn mover(local: &Bus, zenoh: &ZenohBus, t: &Topic, import: bool, period_ns: u64) -> Result<Box<dyn Forward>> {
    macro_rules! by_type {
        ($($name:literal => $ty:ty),*) => {
            match t.payload {
                $($name => if import { importer::<$ty>(local, zenoh, t) } else { forwarder::<$ty>(local, zenoh, t, period_ns) },)*
                other => Err(anyhow!("topic {} carries {other}, which the gateway cannot move", t.name)),
            }
        };
    }
    by_type!("Grid" => Grid, "VehicleState" => VehicleState, "Scan" => Scan, "Goal" => Goal, "Trajectory" => Trajectory,
        "Status" => Status, "Heartbeat" => Heartbeat, "DriveCommand" => DriveCommand, "ReplanRequest" => ReplanRequest, "ClearRequest" => ClearRequest, "EStop" => EStop,
        "PoseEstimate" => PoseEstimate, "ParticleCloud" => ParticleCloud)
}

struct Forwarder<M: Message> {
    from: Sub<M>,
    to: ZenohPublisher<M>,
    /// At most one message per this many ns (0: every message).
    period_ns: u64,
    last_ns: u64,
}

impl<M: Message> Forward for Forwarder<M> {
    /// Each message encoded where it lies (a view of the shared memory): not copied out first.
    fn pump(&mut self) -> (usize, Vec<BusError>) {
        let (mut n, mut failed) = (0, Vec::new());
        let (to, period, last) = (&self.to, self.period_ns, &mut self.last_ns);
        let mut errors = self.from.drain_view(|v| {
            let now = merlin_bus::node::now_ns();
            if period > 0 && now.saturating_sub(*last) < period {
                return;
            }
            *last = now;
            n += 1;
            if let Err(e) = to.publish_encoded(M::encode_view(v)) {
                failed.push(e);
            }
        });
        errors.extend(failed);
        (n, errors)
    }
}

fn forwarder<M: Message>(local: &Bus, zenoh: &ZenohBus, t: &Topic, period_ns: u64) -> Result<Box<dyn Forward>> {
    Ok(Box::new(Forwarder::<M> { from: local.subscriber(t)?, to: zenoh.publisher(t)?, period_ns, last_ns: 0 }))
}

/// The forwarding period [ns] of each topic `--max-rate` names; a reliable topic, an unknown one
/// or a rate that is not a positive number is an error naming it.
fn periods(rates: &[String]) -> Result<Vec<(&'static str, u64)>> {
    if rates == ["none"] {
        return Ok(Vec::new());
    }
    rates
        .iter()
        .map(|r| {
            let (name, hz) = r.split_once('=').ok_or_else(|| anyhow!("--max-rate: {r:?} is not TOPIC=HZ"))?;
            let t = topics::by_name(name).ok_or_else(|| anyhow!("--max-rate: unknown topic {name:?}"))?;
            if t.qos.reliability == merlin_interfaces::Reliability::Reliable {
                return Err(anyhow!("--max-rate: {name} is reliable: every message of it is forwarded"));
            }
            match hz.parse::<f64>() {
                Ok(hz) if hz.is_finite() && hz > 0.0 => Ok((t.name, (1e9 / hz) as u64)),
                _ => Err(anyhow!("--max-rate: {name}: {hz:?} is not a positive rate [Hz]")),
            }
        })
        .collect()
}

fn run(a: &Args) -> Result<()> {
    let robot = merlin_presets::robot(a.robot.as_deref())?;
    let local = Bus::Local(LocalBus::new(&a.node.prefix, &a.node.robot_id, "gateway-forward")?);
    let periods = periods(&a.max_rate)?;
    let options = a.node.zenoh_options();
    let file = a.node.zenoh_config.as_ref().map_or("the gateway's options".to_string(), |p| p.display().to_string());
    merlin_bus::remote::check_endpoints(&options.to_config()?, &file, a.plain_tcp_on_loopback)?;
    let zenoh = ZenohBus::open(&a.node.robot_id, &options)?.remote_only();
    let local_args = NodeArgs { transport: "local".into(), ..a.node.clone() };
    let mut node = Node::start("gateway", &local_args)?;
    node.stop_deadline(merlin_bus::node::STOP_DEADLINE);
    let mut movers: Vec<Box<dyn Forward>> = Vec::new();
    for (names, import) in [(&a.forward, false), (&a.import, true)] {
        for name in names {
            let flag = if import { "--import" } else { "--forward" };
            let t = topics::by_name(name).ok_or_else(|| anyhow!("{flag}: unknown topic {name:?}"))?;
            if import && [topics::GOAL, topics::DRIVE, topics::TELEOP, topics::ESTOP].iter().any(|own| own.name == t.name) {
                return Err(anyhow!(
                    "--import: {name} comes in only through the gateway's own checks (goals and e-stops always, teleop with --allow-teleop)"
                ));
            }
            let period = periods.iter().find(|(n, _)| *n == t.name).map_or(0, |p| p.1);
            movers.push(mover(&local, &zenoh, t, import, period).map_err(|e| anyhow!("{flag}: {e}"))?);
        }
    }
    let mut remote_goals: ZenohSubscriber<Goal> = zenoh.subscriber_on(&topics::GOAL.zenoh_key(&a.node.robot_id), false)?;
    let goal_pub: Pub<Goal> = local.publisher(&topics::GOAL)?;
    let teleop_key = topics::TELEOP.zenoh_key(&a.node.robot_id);
    let mut teleop_clock = merlin_bus::RemoteClock::default();
    let mut teleop: Option<(ZenohSubscriber<DriveCommand>, Pub<DriveCommand>)> =
        if a.allow_teleop { Some((zenoh.subscriber_on(&teleop_key, false)?, local.publisher(&topics::TELEOP)?)) } else { None };
    let mut remote_estops: ZenohSubscriber<EStop> = zenoh.subscriber_on(&topics::ESTOP.zenoh_key(&a.node.robot_id), false)?;
    let estop_pub: Pub<EStop> = local.publisher(&topics::ESTOP)?;
    let imports = if a.import.is_empty() { "nothing".to_string() } else { a.import.join(",") };
    let goal_key = topics::GOAL.zenoh_key(&a.node.robot_id);
    node.status(
        Level::Ok,
        GatewayStatus::Forwarding,
        &format!("forwarding {} to Zenoh; importing {imports}; goals from {goal_key}", a.forward.join(",")),
    );
    let max_speed = robot.v_max.max(robot.reverse_speed());
    while node.running() {
        node.tick();
        let cycle = Instant::now() + Duration::from_millis(5);
        node.check(goal_pub.serve());
        node.check(estop_pub.serve());
        // e-stops first, and more of them per cycle than of anything else
        for _ in 0..1024 {
            match remote_estops.receive() {
                Ok(Some(e)) => {
                    node.check(estop_pub.publish(&e));
                    let what = if e.engaged { "e-stop" } else { "e-stop release" };
                    let why = format!("remote {what} from {} passed on: {}", e.source, e.reason);
                    node.status_always(Level::Warn, GatewayStatus::EStopPassedOn, &why);
                }
                Ok(None) => break,
                Err(e) => node.status_always(Level::Warn, GatewayStatus::Rejected, &format!("remote e-stop message unreadable: {e}")),
            }
        }
        for f in movers.iter_mut() {
            let (_, errors) = f.pump();
            errors.iter().for_each(|e| node.report(e));
        }
        // bounded per cycle: a flood from the network cannot starve the forwarding
        for _ in 0..64 {
            match remote_goals.receive() {
                Ok(Some(g)) => match g.validate() {
                    Ok(()) => {
                        node.check(goal_pub.publish(&g));
                        node.status_always(
                            Level::Ok,
                            GatewayStatus::GoalAccepted,
                            &format!("remote goal ({:.2}, {:.2}, {:.2}) accepted", g.pose.x, g.pose.y, g.pose.theta),
                        );
                    }
                    Err(e) => node.status_always(Level::Warn, GatewayStatus::Rejected, &format!("remote goal rejected: {e}")),
                },
                Ok(None) => break,
                Err(e) => node.status_always(Level::Warn, GatewayStatus::Rejected, &format!("remote goal rejected: {e}")),
            }
        }
        if let Some((sub, publ)) = teleop.as_mut() {
            for _ in 0..64 {
                match sub.receive() {
                    Ok(Some(mut c)) => match c.validate(max_speed, robot.max_steer) {
                        Ok(()) => {
                            // the laptop's stamp on the robot's clock: the bridge drops what is stale
                            c.header.stamp_ns = teleop_clock.map(c.header.stamp_ns, merlin_bus::node::now_ns());
                            if let Some(step) = teleop_clock.take_relearnt() {
                                let reason = format!(
                                    "teleop stamps {:.3} s later than before for over {:.1} s at a steady rate: the sender's clock went back (or its link delays every command by as much); offset learnt again",
                                    step as f64 * 1e-9,
                                    merlin_bus::RemoteClock::RELEARN_AFTER as f64 * 1e-9
                                );
                                node.status_always(Level::Warn, GatewayStatus::TeleopClockStepped, &reason);
                            }
                            node.check(publ.publish(&c))
                        }
                        Err(e) => node.status_always(Level::Warn, GatewayStatus::Rejected, &format!("teleop command rejected: {e}")),
                    },
                    Ok(None) => break,
                    Err(e) => node.status_always(Level::Warn, GatewayStatus::Rejected, &format!("teleop command rejected: {e}")),
                }
            }
        }
        node.sleep_until(cycle);
    }
    Ok(())
}
