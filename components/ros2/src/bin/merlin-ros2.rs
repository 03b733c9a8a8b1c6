//! `merlin-ros2`: the graph as ROS 2 sees it. It publishes the map, its updates, the plan,
//! wheel odometry, the transforms map → odom → base_link, the scans, the localisation's
//! estimate and every node's status as ROS 2 Jazzy's messages over DDS (the table in
//! `merlin_ros2::translate`), and takes RViz's "2D Goal Pose" (`/goal_pose`), "2D Pose
//! Estimate" (`/initialpose`) and, with `--allow-teleop`, `/cmd_vel` into the graph, each checked
//! at the door (`merlin_ros2::convert`): a refusal is a status naming the field, on merlin's
//! status topic and so on `/diagnostics`.
//!
//! Domain and discovery range come from ROS's own variables (`ROS_DOMAIN_ID`,
//! `ROS_AUTOMATIC_DISCOVERY_RANGE`), so it meets RViz and rclpy wherever they run. A process of
//! its own, like the Zenoh gateway: DDS never sits in the control loop. Status codes:
//! `merlin_interfaces::Ros2Status`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Result;
use clap::Parser;
use merlin_bus::node::{Stamper, now_ns};
use merlin_bus::{Node, NodeArgs, Pub, Sub};
use merlin_interfaces::{
    DriveCommand, Frame, Goal, Grid, Invalid, Level, ParticleCloud, ParticleCloudRef, PoseEstimate, Ros2Status, Scan, ScanRef, Status,
    Trajectory, TrajectoryRef, VehicleState, topics,
};
use merlin_ros2::convert::{self, GoalTolerance};
use merlin_ros2::dds::{self, Discovery};
use merlin_ros2::msg::{PoseStamped, PoseWithCovarianceStamped, Twist};
use merlin_ros2::translate::{RosOut, Translator};
use ros2_client::{Publisher, Subscription};

/// Speak ROS 2 (DDS) for the graph.
#[derive(Parser, Debug)]
#[command(name = "merlin-ros2", version, about)]
struct Args {
    /// The local graph (prefix, robot id).
    #[command(flatten)]
    node: NodeArgs,
    /// Take `/cmd_vel` as teleop (off: nobody on ROS 2 can steer; the bridge's arbitration and
    /// dead-man apply as to every teleop command).
    #[arg(long)]
    allow_teleop: bool,
    /// Position tolerance [m] of a goal from `/goal_pose` (a PoseStamped carries none).
    #[arg(long, default_value_t = 0.5)]
    goal_pos_tol: f64,
    /// Heading tolerance [rad] of a goal from `/goal_pose`.
    #[arg(long, default_value_t = std::f64::consts::FRAC_PI_4)]
    goal_yaw_tol: f64,
    /// Robot file (TOML with a [robot] table), for the wheelbase and the teleop limits; default MERLIN.
    #[arg(long)]
    robot: Option<PathBuf>,
    /// Where DDS discovery looks, over `ROS_AUTOMATIC_DISCOVERY_RANGE` (the shipped graph says
    /// `localhost`: DDS here has no authentication, so nothing on the network can send goals
    /// unless the robot is told to listen there).
    #[arg(long, value_enum)]
    discovery_range: Option<dds::Range>,
    /// map → odom is stamped this long [s] after the scan it comes from (AMCL's
    /// `transform_tolerance`), so lookups at the newest odometry do not extrapolate.
    #[arg(long, default_value_t = 0.1)]
    transform_tolerance: f64,
}

fn main() -> ExitCode {
    merlin_bus::node::exit_code("merlin-ros2", run(&Args::parse()))
}

/// The ROS side's publishers, one per topic of the translation table.
struct Out {
    map: Publisher<merlin_ros2::msg::OccupancyGrid>,
    map_updates: Publisher<merlin_ros2::msg::OccupancyGridUpdate>,
    plan: Publisher<merlin_ros2::msg::Path>,
    odom: Publisher<merlin_ros2::msg::Odometry>,
    tf: Publisher<merlin_ros2::msg::TFMessage>,
    tf_static: Publisher<merlin_ros2::msg::TFMessage>,
    scan: Publisher<merlin_ros2::msg::LaserScan>,
    amcl_pose: Publisher<PoseWithCovarianceStamped>,
    particle_cloud: Publisher<merlin_ros2::msg::PoseArray>,
    diagnostics: Publisher<merlin_ros2::msg::DiagnosticArray>,
}

impl Out {
    fn new(n: &mut ros2_client::Node) -> Result<Self> {
        Ok(Out {
            map: dds::publisher(n, "map")?,
            map_updates: dds::publisher(n, "map_updates")?,
            plan: dds::publisher(n, "plan")?,
            odom: dds::publisher(n, "odom")?,
            tf: dds::publisher(n, "tf")?,
            tf_static: dds::publisher(n, "tf_static")?,
            scan: dds::publisher(n, "scan")?,
            amcl_pose: dds::publisher(n, "amcl_pose")?,
            particle_cloud: dds::publisher(n, "particle_cloud")?,
            diagnostics: dds::publisher(n, "diagnostics")?,
        })
    }

    /// Sends one message; a failure is the error's text, naming the topic.
    fn send(&self, m: RosOut) -> Result<(), String> {
        let topic = m.topic();
        fn put<M: serde::Serialize>(p: &Publisher<M>, m: M) -> Result<(), String> {
            p.publish(m).map_err(|e| e.to_string())
        }
        let r = match m {
            RosOut::Map(m) => put(&self.map, m),
            RosOut::MapUpdate(m) => put(&self.map_updates, m),
            RosOut::Plan(m) => put(&self.plan, m),
            RosOut::Odom(m) => put(&self.odom, *m),
            RosOut::Tf(m) => put(&self.tf, m),
            RosOut::TfStatic(m) => put(&self.tf_static, m),
            RosOut::Scan(m) => put(&self.scan, m),
            RosOut::AmclPose(m) => put(&self.amcl_pose, *m),
            RosOut::ParticleCloud(m) => put(&self.particle_cloud, m),
            RosOut::Diagnostics(m) => put(&self.diagnostics, m),
            RosOut::GoalPose(_) => Ok(()),
        };
        r.map_err(|e| format!("ROS publish on {topic}: {e}"))
    }
}

/// merlin's topics this node reads.
struct In {
    map: Sub<Grid>,
    map_update: Sub<Grid>,
    trajectory: Sub<Trajectory>,
    odom: Sub<VehicleState>,
    pose: Sub<PoseEstimate>,
    particles: Sub<ParticleCloud>,
    scan: Sub<Scan>,
    status: Sub<Status>,
}

/// Refusals of a stream (`/cmd_vel` at a joystick's rate): each field's said at most once a
/// second, with the number of those not said since.
#[derive(Default)]
struct Throttle {
    last: std::collections::HashMap<String, (Instant, u64)>,
}

impl Throttle {
    /// The text to say now for a refusal of `field`, or `None` (counted) within a second of the last.
    fn say(&mut self, field: &str, why: String) -> Option<String> {
        let now = Instant::now();
        match self.last.get_mut(field) {
            Some((at, quiet)) if now.duration_since(*at) < Duration::from_secs(1) => {
                *quiet += 1;
                None
            }
            Some((at, quiet)) => {
                let n = std::mem::take(quiet);
                *at = now;
                Some(if n > 0 { format!("{why} ({n} more like it in the last second)") } else { why })
            }
            None => {
                self.last.insert(field.to_string(), (now, 0));
                Some(why)
            }
        }
    }
}

/// Takes every waiting ROS message of `sub`, each checked by `check`: what passes is returned,
/// what does not is refused with a status naming the field (`what` names the message; a stream's
/// refusals go through its `throttle`).
fn take_in<R: 'static + serde::de::DeserializeOwned, M>(
    node: &mut Node,
    sub: &Subscription<R>,
    what: &str,
    mut throttle: Option<&mut Throttle>,
    mut check: impl FnMut(&R) -> Result<M, merlin_interfaces::Invalid>,
) -> Vec<M> {
    let mut taken = Vec::new();
    for _ in 0..64 {
        match sub.take() {
            Ok(Some((r, _))) => match check(&r) {
                Ok(m) => taken.push(m),
                Err(e) => {
                    let why = format!("{what} from ROS 2 refused: {e}");
                    let said = match throttle.as_deref_mut() {
                        Some(t) => t.say(&e.field, why),
                        None => Some(why),
                    };
                    if let Some(why) = said {
                        node.status_always(Level::Warn, Ros2Status::Refused, &why);
                    }
                }
            },
            Ok(None) => break,
            Err(e) => node.status_always(Level::Warn, Ros2Status::Refused, &format!("{what} from ROS 2 unreadable: {e}")),
        }
    }
    taken
}

fn run(a: &Args) -> Result<()> {
    let robot = merlin_presets::robot(a.robot.as_deref())?;
    let mut discovery = Discovery::from_env()?;
    if let Some(r) = a.discovery_range {
        discovery.range = r;
    }
    if !(a.transform_tolerance.is_finite() && (0.0..=10.0).contains(&a.transform_tolerance)) {
        anyhow::bail!("--transform-tolerance: must be 0 to 10 s, got {}", a.transform_tolerance);
    }
    let tol = GoalTolerance { pos_tol: a.goal_pos_tol, yaw_tol: a.goal_yaw_tol };
    Goal { pos_tol: tol.pos_tol, yaw_tol: tol.yaw_tol, ..Default::default() }
        .validate()
        .map_err(|e| anyhow::anyhow!("--goal-*-tol: {e}"))?;
    let mut node = Node::start("ros2", &a.node)?;
    node.stop_deadline(merlin_bus::node::STOP_DEADLINE);
    let context = discovery.context()?;
    let mut ros = dds::node(&context, &format!("merlin_{}", a.node.robot_id.replace('-', "_")))?;
    let out = Out::new(&mut ros)?;
    let goals: Subscription<PoseStamped> = dds::subscription(&mut ros, "goal_pose")?;
    let initial: Subscription<PoseWithCovarianceStamped> = dds::subscription(&mut ros, "initialpose")?;
    // /cmd_vel is heard either way: without --allow-teleop each command is refused aloud
    let cmd_vel: Subscription<Twist> = dds::subscription(&mut ros, "cmd_vel")?;
    let bus = &node.bus;
    let mut inp = In {
        map: bus.subscriber(&topics::MAP)?,
        map_update: bus.subscriber(&topics::MAP_UPDATE)?,
        trajectory: bus.subscriber(&topics::TRAJECTORY)?,
        odom: bus.subscriber(&topics::ODOM)?,
        pose: bus.subscriber(&topics::POSE)?,
        particles: bus.subscriber(&topics::PARTICLES)?,
        scan: bus.subscriber(&topics::SCAN)?,
        status: bus.subscriber(&topics::STATUS)?,
    };
    let goal_pub: Pub<Goal> = bus.publisher(&topics::GOAL)?;
    let initial_pub: Pub<PoseEstimate> = bus.publisher(&topics::INITIAL_POSE)?;
    let teleop_pub: Option<Pub<DriveCommand>> = if a.allow_teleop { Some(bus.publisher(&topics::TELEOP)?) } else { None };
    let mut tr = Translator::new(robot.wheelbase, &a.node.robot_id);
    tr.tf_tolerance_ns = (a.transform_tolerance * 1e9) as u64;
    // one numbering per publisher, taken only by what is published: the reliable topics' readers
    // check it for gaps
    let (mut goal_stamps, mut initial_stamps, mut teleop_stamps) = (Stamper::default(), Stamper::default(), Stamper::default());
    let mut cmd_vel_refusals = Throttle::default();
    let mut retry: Vec<RosOut> = Vec::new();
    let teleop = if a.allow_teleop { "; /cmd_vel as teleop" } else { "; /cmd_vel refused (no --allow-teleop)" };
    let reason = format!("on ROS 2 domain {} ({:?} discovery): /goal_pose, /initialpose in{teleop}", discovery.domain, discovery.range);
    node.status(Level::Ok, Ros2Status::Bridging, &reason);
    let mut sent: Vec<RosOut> = vec![tr.tf_static(now_ns())];
    let car = convert::CarLimits {
        wheelbase: robot.wheelbase,
        max_speed: robot.v_max.max(robot.reverse_speed()),
        reverse_speed: if robot.reverse { robot.reverse_speed() } else { 0.0 },
        max_steer: robot.max_steer,
    };
    while node.running() {
        node.tick();
        let cycle = Instant::now() + Duration::from_millis(5);
        for e in inp.map.drain_view(|(info, cells)| sent.push(tr.map_msg(info, cells))) {
            node.report(&e);
        }
        let mut skipped = Vec::new();
        for e in inp.map_update.drain_view(|(info, cells)| match tr.map_update(info, cells) {
            Ok(m) => sent.push(m),
            Err(why) => skipped.push(why),
        }) {
            node.report(&e);
        }
        for why in skipped {
            node.status(Level::Warn, Ros2Status::NotSent, &why);
        }
        let errors = inp.trajectory.drain_view(|(info, points)| sent.push(tr.plan(&TrajectoryRef { info, points })));
        errors.iter().for_each(|e| node.report(e));
        let errors = inp.odom.drain_view(|s| sent.extend(tr.odom(s)));
        errors.iter().for_each(|e| node.report(e));
        let errors = inp.pose.drain_view(|p| sent.extend(tr.pose(p)));
        errors.iter().for_each(|e| node.report(e));
        let errors = inp.scan.drain_view(|(info, ranges)| sent.push(tr.scan(&ScanRef { info, ranges })));
        errors.iter().for_each(|e| node.report(e));
        let errors = inp.particles.drain_view(|(info, particles)| sent.push(tr.particles(&ParticleCloudRef { info, particles })));
        errors.iter().for_each(|e| node.report(e));
        let mut statuses = Vec::new();
        let errors = inp.status.drain_view(|s| statuses.push(*s));
        errors.iter().for_each(|e| node.report(e));
        if !statuses.is_empty() {
            sent.push(tr.statuses(&statuses));
        }
        // a latched message (the map, tf_static) that could not be sent is tried again next cycle:
        // it may be the only one there will be
        let again = std::mem::take(&mut retry);
        for m in again.into_iter().chain(sent.drain(..)) {
            let keep = matches!(m, RosOut::Map(_) | RosOut::TfStatic(_)).then(|| m.clone());
            if let Err(e) = out.send(m) {
                node.status(Level::Warn, Ros2Status::NotSent, &e);
                retry.extend(keep);
            }
        }
        let map = tr.map().copied();
        for mut g in take_in(&mut node, &goals, "goal", None, |p| convert::goal(p, map.as_ref(), tol, 0, now_ns())) {
            g.header = goal_stamps.next(Frame::Map);
            node.check(goal_pub.publish(&g));
            let why = format!("goal ({:.2}, {:.2}, {:.2}) from ROS 2 accepted", g.pose.x, g.pose.y, g.pose.theta);
            node.status_always(Level::Ok, Ros2Status::GoalAccepted, &why);
        }
        for mut e in take_in(&mut node, &initial, "initial pose", None, |p| convert::initial_pose(p, map.as_ref(), 0, now_ns())) {
            e.header = initial_stamps.next(Frame::Map);
            node.check(initial_pub.publish(&e));
            let why = format!("initial pose ({:.2}, {:.2}, {:.2}) from ROS 2 accepted", e.pose.x, e.pose.y, e.pose.theta);
            node.status_always(Level::Ok, Ros2Status::InitialPoseAccepted, &why);
        }
        let commands = take_in(&mut node, &cmd_vel, "cmd_vel", Some(&mut cmd_vel_refusals), |t| match &teleop_pub {
            Some(_) => convert::drive(t, &car, 0, now_ns()),
            None => Err(Invalid::new("geometry_msgs/Twist", "/cmd_vel", "teleop is not allowed (merlin-ros2 runs without --allow-teleop)")),
        });
        if let Some(to) = &teleop_pub {
            for mut c in commands {
                c.header = teleop_stamps.next(Frame::BaseLink);
                node.check(to.publish(&c));
            }
        }
        node.sleep_until(cycle);
    }
    Ok(())
}
