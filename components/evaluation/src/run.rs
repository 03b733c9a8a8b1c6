//! `merlin run`: the process graph with the simulated rover, driven to a goal and judged.
//!
//! `merlin run` is the embedded default: it starts the whole graph against the emulated rover (a
//! process playing MERLIN's motor controller on a pseudo-terminal, the bridge on its serial
//! backend; on the office scene unless told otherwise), sends the goal, prints progress, and exits 0 when the
//! robot reached the goal within tolerance without touching anything. It judges by the
//! simulation's ground truth (`truth` topic), not by the robot's own estimate.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use merlin_bus::node::Stamper;
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::{
    DriveCommand, EStop, Frame, Goal, Grid, Heartbeat, Pose2, PoseEstimate, Status, Trajectory, VehicleState, text, topics,
};
use merlin_mapping::{MapCopy, follow_map, grid_from_message};
use merlin_maps::LoadOptions;
use merlin_world::{CollisionChecker, World};

use merlin_launch::faults::{FaultKind, FaultReport, FaultSpec, Faults};
use merlin_launch::graph::{Graph, observers};
use merlin_launch::supervisor::{Event, Supervisor};
use merlin_launch::watch::{announce, print_events, stop_flag, stopped};

use crate::estop_drill::{EStopDrill, EStopReport, Step};
use crate::judge::{Counts, Judge, Verdict};
use crate::map_judge::{MapScore, score};
use crate::pose_judge::{PoseErrors, PoseJudge};
use crate::scene::SceneArgs;

/// Options of `merlin run`.
#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    /// The planner's map: scene `.json`, map_server `.yaml` or MovingAI `.map` (default: the office scene).
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// The simulation's ground truth, when it differs from the map (obstacles the planner does not know).
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// The start, goal, tolerances, cell size and robot (passed to the nodes too), where the scene's own are not wanted.
    #[command(flatten)]
    pub problem: SceneArgs,
    /// Planner preset.
    #[arg(long, default_value = "default")]
    pub preset: String,
    /// Planner seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The planner's wall-clock budget per plan [s] (default: the preset's). A search that ends
    /// within it is reproducible (replay); one cut by it depends on the machine's load.
    #[arg(long)]
    pub plan_time_limit: Option<f64>,
    /// Give up after this long [s].
    #[arg(long, default_value_t = 180.0)]
    pub time_limit: f64,
    /// Tracker settings for the tracking node (TOML with a [tracking] table).
    #[arg(long)]
    pub tracking_config: Option<PathBuf>,
    /// Shove the simulated rover's true pose T s after it first moves by DX, DY [m] and DTHETA
    /// [rad] (a forced deviation; repeatable).
    #[arg(long, value_name = "T,DX,DY,DTHETA", allow_hyphen_values = true)]
    pub push: Vec<String>,
    /// The simulated rover: `emulated` (a process of its own playing MERLIN's motor controller on
    /// a pseudo-terminal, with the vehicle and the range sensor behind it; the bridge runs its
    /// serial backend, the rover's code path) or `sim` (inside the bridge, its sim backend: no
    /// inertia, no serial line; fast, for benchmarks).
    #[arg(long, value_enum, default_value_t = Rover::Emulated)]
    pub rover: Rover,
    /// Where the pose comes from: `filter` (`merlin-localisation`, from the rover's wheel
    /// odometry and scans, starting at the start pose) or `sim` (the simulator stands in for a
    /// localisation: the true pose plus noise; no localisation node).
    /// (default `filter`; `sim` with `--empty-map`, whose map the filter cannot match scans
    /// against).
    #[arg(long, value_enum)]
    pub localisation: Option<PoseFrom>,
    /// A world to be discovered: the map starts all unknown (only its bounds are the file's),
    /// unknown cells are planned as free and replanned as the range sensor finds them; the
    /// outcome's `map` compares the map made with the ground truth.
    #[arg(long)]
    pub empty_map: bool,
    /// Where the nodes' logs go.
    #[arg(long, default_value = "logs/latest")]
    pub log_dir: PathBuf,
    /// iceoryx2 service prefix (default: merlin-run-<pid>, so runs never meet).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Robot id (1-32 of a-z, 0-9, _, -).
    #[arg(long, default_value = "merlin", value_parser = merlin_interfaces::robot_id_arg)]
    pub robot_id: String,
    /// Also start the Zenoh gateway, listening here (e.g. tcp/127.0.0.1:7447), for remote monitoring and goals.
    #[arg(long)]
    pub zenoh_listen: Vec<String>,
    /// Also start the Zenoh gateway, connecting to this endpoint (a router, or a laptop that
    /// listens); it reconnects whenever the link comes back.
    #[arg(long)]
    pub zenoh_connect: Vec<String>,
    /// Also start the Zenoh gateway with this configuration file (e.g. TLS and access control
    /// from `merlin certs`).
    #[arg(long)]
    pub gateway_zenoh_config: Option<PathBuf>,
    /// Run planning as if on another machine: it talks Zenoh only, through the gateway (needs
    /// --zenoh-listen), which forwards its inputs and imports its trajectories.
    #[arg(long)]
    pub planning_over_zenoh: bool,
    /// Do not send the goal: wait for one from elsewhere (`merlin goal`, locally or over Zenoh)
    /// and judge the run by it.
    #[arg(long)]
    pub remote_goal: bool,
    /// Also start `merlin-ros2`: the graph on ROS 2 (DDS) for RViz, rclpy and Nav2's tools, on the
    /// domain and discovery range that `ROS_DOMAIN_ID` and `ROS_AUTOMATIC_DISCOVERY_RANGE` give.
    #[arg(long)]
    pub ros2: bool,
    /// Let ROS 2's `/cmd_vel` drive (with --ros2), through the bridge's teleop arbitration.
    #[arg(long, requires = "ros2")]
    pub ros2_allow_teleop: bool,
    /// ROS 2 discovery on the machine's networks (with --ros2; default: this machine only, as
    /// DDS here has no authentication: use it on a network you trust).
    #[arg(long, requires = "ros2")]
    pub ros2_subnet: bool,
    /// Print the outcome as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Record every message of the run to this MCAP file (a `recorder` node).
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Fault injection: SIGKILL node NODE's process T s after the robot first moved (repeatable);
    /// the outcome reports the time to stop and to resume.
    #[arg(long, value_name = "NODE@T")]
    pub kill: Vec<String>,
    /// Fault injection: SIGSTOP node NODE's process T s after the robot first moved (a hang:
    /// alive but silent), which the supervisor must find by its heartbeat (repeatable).
    #[arg(long, value_name = "NODE@T")]
    pub hang: Vec<String>,
    /// An e-stop drill: engage the e-stop AT s after the robot first moved, release it HOLD s
    /// later; the outcome's `estop` measures the stop and the hold on the ground truth.
    #[arg(long, value_name = "AT,HOLD")]
    pub estop: Option<String>,
}

fn path_arg(p: &Path) -> String {
    p.display().to_string()
}

/// The outcome of a run.
#[derive(Debug, serde::Serialize)]
struct Outcome {
    reached: bool,
    a_s: Option<f64>,
    heading_error: Option<f64>,
    time: f64,
    /// Plans, replans, manoeuvres, the tracker's replan requests, collisions.
    #[serde(flatten)]
    counts: Counts,
    reason: String,
    /// The true speed [m/s] half a second after the end (a run that fails must end at rest).
    speed_at_end: Option<f64>,
    /// The faults injected (`--kill`, `--hang`), measured.
    faults: Vec<FaultReport>,
    /// Shared-memory files the faults' processes had mapped, checked again after the graph stopped.
    shm_files_checked: usize,
    /// Of those, the ones left behind (there, but mapped by no living process).
    stale_shm_at_end: Vec<String>,
    /// The e-stop drill (`--estop`), measured.
    estop: Option<EStopReport>,
    /// The localisation's estimate against the truth over the run (`--localisation filter`).
    localisation: Option<PoseErrors>,
    /// The map made against the ground truth (`--empty-map`).
    map: Option<MapScore>,
    /// With movers in the world: occupied cells of the live map at the end that are neither near
    /// a true obstacle nor near a mover where it stands (what a mover left behind).
    ghost_cells: Option<usize>,
}

impl RunArgs {
    /// Where the pose comes from: the asked source, `sim` by default with `--empty-map`.
    pub fn pose_from(&self) -> Result<PoseFrom> {
        match (self.localisation, self.empty_map) {
            (Some(PoseFrom::Filter), true) => Err(anyhow!(
                "--localisation filter: the particle filter needs a map to match scans against; --empty-map runs with --localisation sim"
            )),
            (Some(p), _) => Ok(p),
            (None, true) => Ok(PoseFrom::Sim),
            (None, false) => Ok(PoseFrom::Filter),
        }
    }
}

/// The made map against the ground truth rasterised on its cells; what stands in the way of a
/// score is said on stderr.
fn made_map_score(made: Option<&Grid>, truth: &World) -> Option<MapScore> {
    let scored = made
        .ok_or_else(|| "no map received".to_string())
        .and_then(|m| grid_from_message(m).map_err(|e| e.to_string()))
        .and_then(|m| truth.to_grid(m.resolution).map_err(|e| e.to_string()).and_then(|t| score(&m, &t)));
    match scored {
        Ok(s) => Some(s),
        Err(e) => {
            eprintln!("merlin run: the made map is not scored: {e}");
            None
        }
    }
}

/// Occupied cells of `live` farther than 0.15 m from every obstacle of `truth` and from every
/// mover (centre, radius) where it stands.
fn ghost_cells(live: &merlin_world::OccupancyGrid, truth: &World, movers: &[([f64; 2], f64)]) -> usize {
    const NEAR: f64 = 0.15;
    (0..live.height)
        .flat_map(|r| (0..live.width).map(move |c| (c, r)))
        .filter(|&(c, r)| live.get(c, r) == merlin_world::Cell::Occupied)
        .filter(|&(c, r)| {
            let [x, y] = live.cell_center(c, r);
            let far_from_truth = truth.field.at(x, y).is_some_and(|d| d - truth.field.slack() > NEAR) && !truth.point_blocked(x, y);
            far_from_truth && movers.iter().all(|&(m, rad)| (x - m[0]).hypot(y - m[1]) > rad + NEAR)
        })
        .count()
}

/// Where `merlin run`'s simulated rover lives.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rover {
    /// Inside the bridge (its sim backend): fast, no inertia.
    Sim,
    /// A process of its own behind the serial line (`merlin-motor-emulator --world`).
    Emulated,
}

impl Rover {
    /// The name `--rover` takes.
    pub fn name(self) -> &'static str {
        match self {
            Rover::Sim => "sim",
            Rover::Emulated => "emulated",
        }
    }
}

/// Where `merlin run`'s pose comes from.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseFrom {
    /// `merlin-localisation`'s particle filter.
    Filter,
    /// The simulator, standing in for a localisation.
    Sim,
}

/// `--rover emulated`: the simulated rover as a node of its own (`merlin-motor-emulator --world`,
/// on a pseudo-terminal linked at `<log dir>/rover.tty`) publishing state, truth and scans, and the
/// bridge on its serial backend against it, its wheel odometry on `odom`.
fn emulated_rover(g: &mut Graph, a: &RunArgs, world: &Path, start: (f64, f64, f64)) -> Result<()> {
    let link = path_arg(&std::path::absolute(a.log_dir.join("rover.tty"))?);
    let mut rover = g.node_mut("bridge")?.clone();
    rover.name = "rover".into();
    rover.binary = "merlin-motor-emulator".into();
    rover.args.clear();
    rover.set("--world", path_arg(world)).set("--start", format!("{},{},{}", start.0, start.1, start.2));
    rover.set("--link", &link).set("--duration", 0);
    for p in &a.push {
        rover.push("--push", p);
    }
    rover.inputs.clear();
    rover.outputs = [("truth", "VehicleState"), ("scan", "Scan")].map(|(t, p)| (t.into(), p.into())).into();
    if a.pose_from()? == PoseFrom::Sim {
        rover.set("--pose", "sim");
        rover.outputs.insert("state".into(), "VehicleState".into());
    }
    // a rover that died took its world with it: nothing to restart
    rover.restart = merlin_launch::graph::Restart::Never;
    let bridge = g.node_mut("bridge")?;
    bridge.args.clear();
    bridge.set("--backend", "serial").set("--device", &link).set("--odometry-topic", "odom");
    // restarted after the controller has braked to rest by itself (link timeout 0.25 s, then
    // 1 m/s at 5 m/s²), not into its braking with a sequence it refuses until the link times out
    bridge.backoff = bridge.backoff.max(1.0);
    bridge.outputs = [("odom".to_string(), "VehicleState".to_string())].into_iter().collect();
    let at = g.nodes.iter().position(|n| n.name == "bridge").expect("the bridge was found above");
    g.nodes.insert(at, rover);
    Ok(())
}

/// `merlin run`'s graph: the shipped graph (`config/graph.toml`) with this run's world, map, start,
/// preset and options; the gateway only when a Zenoh option asks for it.
pub fn sim_graph(a: &RunArgs, prefix: &str, map: &Path, world: &Path, start: (f64, f64, f64), state_file: &Path) -> Result<Graph> {
    let mut g = Graph::shipped()?;
    g.graph.prefix = prefix.to_string();
    g.graph.robot = a.robot_id.clone();
    let bridge = g.node_mut("bridge")?;
    bridge.set("--backend", "sim").set("--world", path_arg(world)).set("--start", format!("{},{},{}", start.0, start.1, start.2));
    bridge.set("--state-file", path_arg(state_file));
    for p in &a.push {
        bridge.push("--push", p);
    }
    match a.pose_from()? {
        PoseFrom::Filter => {
            let loc = g.node_mut("localisation")?;
            loc.set("--initial-pose", format!("{},{},{}", start.0, start.1, start.2));
            loc.set("--state-file", path_arg(&state_file.with_file_name("localisation-state.json")));
        }
        PoseFrom::Sim => {
            g.remove("localisation");
            let bridge = g.node_mut("bridge")?;
            bridge.set("--pose", "sim");
            bridge.outputs.insert("state".into(), "VehicleState".into());
        }
    }
    if a.rover == Rover::Emulated {
        emulated_rover(&mut g, a, world, start)?;
    }
    let mapping = g.node_mut("mapping")?;
    mapping.set("--map", path_arg(map)).switch("--fuse-scans");
    if a.empty_map {
        mapping.switch("--empty-map");
    }
    if let Some(c) = a.problem.cell_size {
        let simulator = if a.rover == Rover::Emulated { "rover" } else { "bridge" };
        g.node_mut(simulator)?.set("--cell-size", c);
        g.node_mut("mapping")?.set("--cell-size", c);
    }
    let planning = g.node_mut("planning")?;
    planning.set("--preset", &a.preset).set("--seed", a.seed);
    if let Some(t) = a.plan_time_limit {
        planning.set("--time-limit", t);
    }
    if let Some(c) = &a.tracking_config {
        g.node_mut("tracking")?.set("--config", path_arg(c));
    }
    for name in ["bridge", "rover", "mapping", "planning", "tracking", "ros2"] {
        if let Some(r) = &a.problem.robot
            && let Ok(n) = g.node_mut(name)
        {
            n.set("--robot", path_arg(r));
        }
    }
    if a.problem.unknown_free || a.empty_map {
        g.node_mut("planning")?.switch("--unknown-free");
        g.node_mut("tracking")?.switch("--unknown-free");
    }
    if a.zenoh_listen.is_empty() && a.zenoh_connect.is_empty() && a.gateway_zenoh_config.is_none() {
        g.remove("gateway");
    } else {
        let gateway = g.node_mut("gateway")?;
        gateway.args.clear();
        for l in &a.zenoh_listen {
            gateway.push("--zenoh-listen", l);
        }
        for c in &a.zenoh_connect {
            gateway.push("--zenoh-connect", c);
        }
        if let Some(c) = &a.gateway_zenoh_config {
            gateway.set("--zenoh-config", path_arg(c));
        }
        // connecting only (to a router, or a laptop that listens): a client, which never meshes
        // with other robots around the router
        if a.zenoh_listen.is_empty() && a.gateway_zenoh_config.is_none() {
            gateway.set("--zenoh-mode", "client");
        }
        // merlin run is development on one machine: plain TCP where it is loopback (the gateway
        // refuses it anywhere else)
        let plain = a.zenoh_listen.iter().chain(&a.zenoh_connect).any(|e| e.starts_with("tcp/"));
        if plain && a.zenoh_listen.iter().chain(&a.zenoh_connect).all(|e| !e.starts_with("tcp/") || merlin_bus::remote::on_loopback(e)) {
            gateway.switch("--plain-tcp-on-loopback");
        }
    }
    if a.ros2 {
        if a.ros2_allow_teleop {
            g.node_mut("ros2")?.switch("--allow-teleop");
        }
        if a.ros2_subnet {
            g.node_mut("ros2")?.set("--discovery-range", "subnet");
        }
    } else {
        g.remove("ros2");
    }
    if a.planning_over_zenoh {
        let endpoint = a.zenoh_listen.first().ok_or_else(|| anyhow!("--planning-over-zenoh needs --zenoh-listen ENDPOINT"))?;
        let planning = g.node_mut("planning")?;
        planning.set("--transport", "zenoh").set("--zenoh-mode", "client").set("--zenoh-connect", endpoint.replace("0.0.0.0", "127.0.0.1"));
        // a planner on Zenoh is heard through the gateway: its silence may be the gateway's
        planning.heartbeat_timeout = 0.0;
        let forward = "state,truth,map,map_update,goal,replan,status,heartbeat";
        let gateway = g.node_mut("gateway")?;
        gateway.set("--forward", forward).set("--import", "trajectory,map_clear,status,heartbeat");
        gateway.inputs = forward
            .split(',')
            .filter_map(merlin_interfaces::topics::by_name)
            .filter(|t| t.producer != "*")
            .map(|t| (t.name.to_string(), t.payload.to_string()))
            .collect();
    }
    g.validate()?;
    Ok(g)
}

/// Runs `merlin run`.
pub fn run(a: &RunArgs, viz: Option<&[String]>) -> Result<ExitCode> {
    std::fs::create_dir_all(&a.log_dir).with_context(|| format!("{}: cannot create the log directory", a.log_dir.display()))?;
    let map_path = match &a.map {
        Some(p) => p.clone(),
        None => {
            let p = a.log_dir.join("office.json");
            std::fs::write(&p, merlin_presets::OFFICE_SCENE).with_context(|| format!("{}: cannot write", p.display()))?;
            p
        }
    };
    let world_path = a.world.clone().unwrap_or_else(|| map_path.clone());
    let opts = LoadOptions { unknown_is_obstacle: true, ..a.problem.load_options() };
    let map = merlin_maps::load(&map_path, a.problem.load_options())?;
    let truth_world = merlin_maps::load(&world_path, opts)?;
    let ends = a.problem.endpoints(&map)?;
    let start = (ends.start.x, ends.start.y, ends.start.theta);
    let goal = (ends.goal.x, ends.goal.y, ends.goal.theta);
    let (pos_tol, yaw_tol) = (ends.goal.pos_tol, ends.goal.yaw_tol);
    // the nodes get the same robot file; a scene's robot block is the planner's alone
    let robot = merlin_presets::robot(a.problem.robot.as_deref())?;
    let movers = truth_world.scene.as_ref().map(|s| s.movers.clone()).unwrap_or_default();
    let has_movers = !movers.is_empty();
    let follow = a.empty_map || has_movers;
    let truth_world = Arc::new(truth_world.world);
    let mut judge = Judge::new(CollisionChecker::new(truth_world.clone(), robot.footprint), a.remote_goal).with_movers(movers);

    let prefix = a.prefix.clone().unwrap_or_else(|| format!("merlin-run-{}", std::process::id()));
    // the simulated rover outlives a killed bridge: a restarted one resumes it from this file
    let state_file = a.log_dir.join("bridge-state.json");
    // and a restarted localisation from its last estimate in the file beside it; the emulated
    // rover links its pseudo-terminal beside them (a link left by a killed run is not the rover)
    for f in [state_file.clone(), state_file.with_file_name("localisation-state.json"), a.log_dir.join("rover.tty")] {
        if f.symlink_metadata().is_ok() {
            std::fs::remove_file(&f).with_context(|| format!("{}: cannot remove the last run's state", f.display()))?;
        }
    }
    let mut graph = sim_graph(a, &prefix, &map_path, &world_path, start, &state_file)?;
    let config_path = a.log_dir.join("effective-config.json");
    let args_of = |name: &str| graph.nodes.iter().find(|n| n.name == name).map(|n| n.args.clone()).unwrap_or_default();
    let effective = serde_json::json!({
        "map": path_arg(&map_path), "world": path_arg(&world_path),
        "start": [start.0, start.1, start.2], "goal": [goal.0, goal.1, goal.2], "pos_tol": pos_tol, "yaw_tol": yaw_tol,
        "preset": a.preset, "planner": merlin_presets::planner(&a.preset, None)?, "seed": a.seed,
        "robot": robot, "robot_id": a.robot_id, "prefix": prefix,
        "planning": args_of("planning"), "bridge": args_of("bridge"), "mapping": args_of("mapping"), "tracking": args_of("tracking"),
        "localisation": args_of("localisation"), "rover": args_of("rover"),
        "simulated_rover": a.rover.name(),
        // who publishes what in this run (replay leaves out a replaced node's topics by it)
        "outputs": graph.nodes.iter().map(|n| (n.name.clone(), n.outputs.keys().cloned().collect::<Vec<_>>())).collect::<std::collections::BTreeMap<_, _>>(),
    });
    std::fs::write(&config_path, serde_json::to_string_pretty(&effective)?)
        .with_context(|| format!("{}: cannot write", config_path.display()))?;
    let extra = observers(viz, a.record.as_deref(), &prefix, &[format!("config={}", path_arg(&config_path))]);
    graph.nodes.splice(0..0, extra);
    graph.validate()?;
    let names: Vec<String> = graph.nodes.iter().map(|n| n.name.clone()).collect();
    let specs = a
        .kill
        .iter()
        .map(|k| FaultSpec::parse(FaultKind::Kill, k))
        .chain(a.hang.iter().map(|h| FaultSpec::parse(FaultKind::Hang, h)))
        .collect::<Result<Vec<_>>>()?;
    if let Some(f) = specs.iter().find(|f| f.node == "rover") {
        bail!(
            "--kill/--hang {}@{}: the emulated rover is the simulated world, not a node of the robot (it is never restarted); fault the bridge, its side of the serial line",
            f.node,
            f.at
        );
    }
    if let Some(f) = specs.iter().find(|f| !names.contains(&f.node)) {
        bail!("--kill/--hang {}@{}: no node {:?} in the graph (nodes: {})", f.node, f.at, f.node, names.join(", "));
    }
    let mut faults = Faults::new(specs, 0.2, a.rover == Rover::Emulated);
    let mut drill = a.estop.as_deref().map(EStopDrill::parse).transpose()?;

    stop_flag();
    let t0 = Instant::now();
    let args = NodeArgs::local(&prefix, &a.robot_id);
    let mut watcher = Node::start("run", &args)?;
    let mut status = watcher.bus.subscriber::<Status>(&topics::STATUS)?;
    let mut heartbeats = watcher.bus.subscriber::<Heartbeat>(&topics::HEARTBEAT)?;
    let mut truth = watcher.bus.subscriber::<VehicleState>(&topics::TRUTH)?;
    let mut poses = watcher.bus.subscriber::<PoseEstimate>(&topics::POSE)?;
    // the map as it is made (--empty-map): the map, each update written over it
    let (mut maps, mut map_updates) = (watcher.bus.subscriber::<Grid>(&topics::MAP)?, watcher.bus.subscriber::<Grid>(&topics::MAP_UPDATE)?);
    let mut made = MapCopy::default();
    let mut pose_judge = PoseJudge::default();
    let mut trajectories = watcher.bus.subscriber::<Trajectory>(&topics::TRAJECTORY)?;
    let mut drives = watcher.bus.subscriber::<DriveCommand>(&topics::DRIVE)?;
    let goal_pub = watcher.bus.publisher::<Goal>(&topics::GOAL)?;
    let estop_pub = watcher.bus.publisher::<EStop>(&topics::ESTOP)?;
    let mut goals = watcher.bus.subscriber::<Goal>(&topics::GOAL)?;
    let (mut sup, events) = Supervisor::start(graph, "robot", &a.log_dir)?;
    print_events(&events, t0);

    let mut goal_msg = Goal {
        header: Stamper::default().next(Frame::Map),
        pose: Pose2 { x: goal.0, y: goal.1, theta: goal.2 },
        pos_tol,
        yaw_tol: yaw_tol.unwrap_or(std::f64::consts::PI),
        heading_free: yaw_tol.is_none(),
    };
    goal_msg.validate().map_err(|e| anyhow!("--goal: {e}"))?;
    let mut alive: Vec<String> = Vec::new();
    let mut last_said = std::collections::BTreeMap::<String, String>::new();
    let mut goal_sent = false;
    let mut out = Outcome {
        reached: false,
        a_s: None,
        heading_error: None,
        time: 0.0,
        counts: Counts::default(),
        reason: String::new(),
        speed_at_end: None,
        faults: Vec::new(),
        shm_files_checked: 0,
        stale_shm_at_end: Vec::new(),
        estop: None,
        localisation: None,
        map: None,
        ghost_cells: None,
    };
    let mut next_progress = Instant::now() + Duration::from_secs(2);
    let mut moving_since: Option<Instant> = None;
    let deadline = t0 + Duration::from_secs_f64(a.time_limit);
    eprintln!(
        "merlin run: {} from ({:.2}, {:.2}, {:.2}) to ({:.2}, {:.2}, {:.2}), logs in {}",
        map_path.display(),
        start.0,
        start.1,
        start.2,
        goal.0,
        goal.1,
        goal.2,
        a.log_dir.display()
    );
    let finished = loop {
        if stopped() {
            break "interrupted".to_string();
        }
        if Instant::now() > deadline {
            // where it stood and what each node said last: a timed-out run says why
            let at = judge.last_truth().map_or(String::new(), |s| {
                let d = (s.pose.x - goal_msg.pose.x).hypot(s.pose.y - goal_msg.pose.y);
                format!(", the robot at ({:.2}, {:.2}), {d:.2} m from the goal, at {:.2} m/s", s.pose.x, s.pose.y, s.v)
            });
            let said: Vec<String> = last_said.iter().map(|(n, r)| format!("{n}: {r}")).collect();
            break format!("time limit of {} s passed{at}; last said: {}", a.time_limit, said.join("; "));
        }
        watcher.tick();
        // heartbeats first: the supervisor judges silence on what it has read
        for hb in heartbeats.drain().0 {
            let n = hb.node.to_string();
            sup.heartbeat(hb.pid);
            faults.on_heartbeat(&n, hb.pid);
            if !alive.contains(&n) {
                alive.push(n);
            }
        }
        let events = sup.poll();
        print_events(&events, t0);
        announce(&mut watcher, &events);
        for e in &events {
            if let Event::Hung { pid, .. } = e {
                faults.on_hung(*pid);
            }
        }
        for line in faults.inject_due(moving_since.map(|t| t.elapsed().as_secs_f64()), &sup, merlin_bus::node::now_ns())? {
            eprintln!("[{:7.2} s] run: {line}", t0.elapsed().as_secs_f64());
        }
        if let Some(d) = drill.as_mut() {
            let step = d.step(moving_since.map(|t| t.elapsed().as_secs_f64()), merlin_bus::node::now_ns());
            if step != Step::Wait {
                let engaged = step == Step::Engage;
                let reason = if engaged { "merlin run --estop: the drill's stop" } else { "merlin run --estop: the drill is over" };
                let e = EStop { header: Stamper::default().next(Frame::BaseLink), engaged, source: text("run"), reason: text(reason) };
                estop_pub.publish(&e)?;
                eprintln!("[{:7.2} s] run: {}", t0.elapsed().as_secs_f64(), if engaged { "e-stop engaged" } else { "e-stop released" });
            }
        }
        // commands first: the stream counts as stopped only after what waited was read
        for d in drives.drain().0 {
            faults.on_drive(d.header.stamp_ns);
        }
        faults.tick(merlin_bus::node::now_ns());
        // a late subscriber (a restarted planner) gets the goal from the topic's history
        if let Err(e) = goal_pub.serve() {
            eprintln!("run: goal: {e}");
        }
        // and the drill's last word (a bridge restarted after its release reads the release)
        if let Err(e) = estop_pub.serve() {
            eprintln!("run: estop: {e}");
        }
        let gave_up = sup.gave_up();
        if !gave_up.is_empty() {
            break format!("node {} failed and is not restarted", gave_up.join(", "));
        }
        if !goal_sent && names.iter().all(|n| alive.contains(n)) {
            goal_sent = true;
            if a.remote_goal {
                eprintln!("[{:7.2} s] run: every node is up; waiting for a goal", t0.elapsed().as_secs_f64());
            } else {
                goal_pub.publish(&Goal { header: Stamper::default().next(Frame::Map), ..goal_msg })?;
                eprintln!("[{:7.2} s] run: every node is up; goal sent", t0.elapsed().as_secs_f64());
            }
        }
        if a.remote_goal
            && let (Some(g), _) = goals.latest()
            && g.validate().is_ok()
        {
            goal_msg = g;
            eprintln!("[{:7.2} s] run: goal ({:.2}, {:.2}, {:.2}) arrived", t0.elapsed().as_secs_f64(), g.pose.x, g.pose.y, g.pose.theta);
        }
        let mut reached_status = false;
        let mut failed: Option<String> = None;
        for s in status.drain().0 {
            let node = s.node.to_string();
            if node == "run" {
                continue;
            }
            eprintln!("[{:7.2} s] {node}: {}", t0.elapsed().as_secs_f64(), s.reason);
            last_said.insert(node.clone(), s.reason.to_string());
            match judge.on_status(&s) {
                Verdict::TrackerReached => reached_status = true,
                Verdict::Failed(why) => failed = Some(why),
                Verdict::Going => {}
            }
        }
        for t in trajectories.drain().0 {
            judge.on_trajectory(&t);
        }
        for s in truth.drain().0 {
            pose_judge.on_truth(s);
            faults.on_truth(s.header.stamp_ns, s.v);
            if let Some(d) = drill.as_mut() {
                d.on_truth(s.header.stamp_ns, s.pose.x, s.pose.y, s.v);
            }
            if moving_since.is_none() && s.v.abs() > 0.05 {
                moving_since = Some(Instant::now());
            }
            if judge.on_truth(s) {
                eprintln!("[{:7.2} s] run: COLLISION at ({:.2}, {:.2})", t0.elapsed().as_secs_f64(), s.pose.x, s.pose.y);
            }
        }
        for p in poses.drain().0 {
            pose_judge.on_pose(&p);
        }
        if follow {
            follow_map(&mut watcher, &mut made, &mut maps, &mut map_updates);
        }
        if let Some(f) = failed {
            break f;
        }
        if Instant::now() >= next_progress
            && let Some(s) = judge.last_truth()
        {
            next_progress = Instant::now() + Duration::from_secs(2);
            let d = (s.pose.x - goal_msg.pose.x).hypot(s.pose.y - goal_msg.pose.y);
            eprintln!(
                "[{:7.2} s] run: robot at ({:.2}, {:.2}), {:.2} m to the goal, {:.2} m/s",
                t0.elapsed().as_secs_f64(),
                s.pose.x,
                s.pose.y,
                d,
                s.v
            );
        }
        if reached_status {
            // let the robot settle on its last command, then judge by the ground truth
            std::thread::sleep(Duration::from_millis(200));
            for s in truth.drain().0 {
                judge.on_truth(s);
            }
            let v = judge.judge(&goal_msg).ok_or_else(|| anyhow!("no ground truth received from the bridge"))?;
            (out.a_s, out.heading_error, out.reached) = (Some(v.a_s), Some(v.heading_error), v.reached);
            break v.reason;
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    out.time = t0.elapsed().as_secs_f64();
    out.reason = finished;
    std::thread::sleep(Duration::from_millis(500));
    for s in truth.drain().0 {
        judge.on_truth(s);
    }
    out.speed_at_end = judge.last_truth().map(|s| s.v.abs());
    out.counts = judge.counts;
    out.localisation = pose_judge.errors();
    if follow {
        follow_map(&mut watcher, &mut made, &mut maps, &mut map_updates);
    }
    if a.empty_map {
        out.map = made_map_score(made.get(), &truth_world);
    }
    if has_movers {
        let at_end = judge.last_truth().map_or(Vec::new(), |s| judge.movers_at(s.header.stamp_ns));
        out.ghost_cells = made.get().and_then(|m| grid_from_message(m).ok()).map(|m| ghost_cells(&m, &truth_world, &at_end));
    }
    // the last fault's measuring ends (its node resumed, its shared memory checked)
    let settle = Instant::now() + Duration::from_secs(5);
    while !faults.settled() && Instant::now() < settle {
        for hb in heartbeats.drain().0 {
            sup.heartbeat(hb.pid);
            faults.on_heartbeat(&hb.node.to_string(), hb.pid);
        }
        sup.poll();
        faults.tick(merlin_bus::node::now_ns());
        std::thread::sleep(Duration::from_millis(10));
    }
    sup.stop();
    drop((heartbeats, status, truth, poses, trajectories, drives, goal_pub, goals, estop_pub, maps, map_updates));
    drop(watcher);
    out.faults = faults.reports();
    out.estop = drill.map(|d| d.report());
    let files = faults.shm_files();
    out.shm_files_checked = files.len();
    out.stale_shm_at_end = merlin_launch::procfs::stale_shm(&files).iter().map(|p| p.display().to_string()).collect();
    if a.json {
        println!("{}", serde_json::to_string(&out)?);
    } else {
        println!(
            "merlin run: {}: A_S = {} m, heading error = {} rad, {:.1} s, {} plan(s), {} replan(s), {} manoeuvre(s), {} collision(s), recoveries {:?}",
            out.reason,
            out.a_s.map_or("-".into(), |v| format!("{v:.3}")),
            out.heading_error.map_or("-".into(), |v| format!("{v:.3}")),
            out.time,
            out.counts.plans,
            out.counts.replans,
            out.counts.corrections,
            out.counts.collisions,
            out.counts.recoveries
        );
    }
    Ok(if out.reached { ExitCode::SUCCESS } else { ExitCode::from(2) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use merlin_launch::graph::Restart;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        run: RunArgs,
    }

    fn graph_of(args: &[&str]) -> Result<Graph> {
        let a = Cli::try_parse_from(std::iter::once("run").chain(args.iter().copied())).unwrap().run;
        sim_graph(&a, "p", Path::new("m.json"), Path::new("w.json"), (1.0, 2.0, 0.5), Path::new("s.json"))
    }

    fn arg<'a>(g: &'a Graph, node: &str, flag: &str) -> Option<&'a str> {
        let n = g.nodes.iter().find(|n| n.name == node)?;
        n.args.iter().position(|a| a == flag).map(|i| n.args[i + 1].as_str())
    }

    #[test]
    fn the_run_graph_is_the_shipped_one_with_the_runs_overrides() {
        let g = graph_of(&["--rover", "sim", "--preset", "paper", "--seed", "7", "--push", "1,0,0.3,0", "--push", "2,0,0,1"]).unwrap();
        assert_eq!(g.names(), ["bridge", "localisation", "mapping", "planning", "tracking"], "no gateway without a Zenoh option");
        assert_eq!(arg(&g, "bridge", "--world"), Some("w.json"));
        assert_eq!(arg(&g, "bridge", "--pose"), None, "the sim gives no pose: the localisation does");
        assert_eq!(arg(&g, "localisation", "--initial-pose"), Some("1,2,0.5"), "the localisation starts at the start");
        let sim = graph_of(&["--rover", "sim", "--localisation", "sim"]).unwrap();
        assert_eq!(sim.names(), ["bridge", "mapping", "planning", "tracking"], "the sim stands in for the localisation");
        assert_eq!(arg(&sim, "bridge", "--pose"), Some("sim"));
        assert_eq!(arg(&g, "bridge", "--start"), Some("1,2,0.5"));
        assert_eq!(arg(&g, "mapping", "--map"), Some("m.json"));
        assert_eq!((arg(&g, "planning", "--preset"), arg(&g, "planning", "--seed")), (Some("paper"), Some("7")));
        let bridge = &g.nodes[0].args;
        assert_eq!(bridge.iter().filter(|a| *a == "--push").count(), 2, "{bridge:?}");
        assert_eq!(bridge.iter().filter(|a| *a == "--world").count(), 1, "the shipped world replaced, not added: {bridge:?}");
        let tracking = g.nodes.iter().find(|n| n.name == "tracking").unwrap();
        assert_eq!((tracking.restart, tracking.backoff), (Restart::Always, 1.0), "the file's policy");
    }

    #[test]
    fn by_default_the_emulated_rover_is_pushed_and_the_bridge_drives_it_over_the_serial_line() {
        let g = graph_of(&["--push", "1,0,0.3,0", "--log-dir", "L"]).unwrap();
        assert_eq!(g.names(), ["rover", "bridge", "localisation", "mapping", "planning", "tracking"]);
        assert_eq!(arg(&g, "rover", "--push"), Some("1,0,0.3,0"), "the rover is the world: it is pushed");
        assert_eq!(arg(&g, "bridge", "--push"), None);
        assert_eq!(arg(&g, "bridge", "--backend"), Some("serial"));
        assert!(arg(&g, "bridge", "--device").unwrap().ends_with("L/rover.tty"));
        assert_eq!(arg(&g, "rover", "--start"), Some("1,2,0.5"));
        assert_eq!(arg(&g, "rover", "--world"), Some("w.json"));
        let outputs = |n: &str| g.nodes.iter().find(|x| x.name == n).unwrap().outputs.keys().cloned().collect::<Vec<_>>();
        assert_eq!(outputs("rover"), ["scan", "truth"], "the world's sensor and its truth");
        assert_eq!(outputs("bridge"), ["odom"], "the rover's wheel odometry, through the serial line");
        let sim = graph_of(&["--localisation", "sim"]).unwrap();
        assert_eq!(sim.names(), ["rover", "bridge", "mapping", "planning", "tracking"]);
        assert_eq!(arg(&sim, "rover", "--pose"), Some("sim"), "the emulator stands in for the localisation");
    }

    #[test]
    fn ros2_joins_the_graph_only_when_asked_and_steers_only_when_allowed() {
        let g = graph_of(&["--ros2"]).unwrap();
        assert_eq!(g.names(), ["rover", "bridge", "localisation", "mapping", "planning", "tracking", "ros2"]);
        let ros2 = g.nodes.iter().find(|n| n.name == "ros2").unwrap();
        assert!(!ros2.args.iter().any(|a| a == "--allow-teleop"), "{:?}", ros2.args);
        let teleop = graph_of(&["--ros2", "--ros2-allow-teleop"]).unwrap();
        assert!(teleop.nodes.iter().find(|n| n.name == "ros2").unwrap().args.iter().any(|a| a == "--allow-teleop"));
        assert_eq!(arg(&g, "ros2", "--discovery-range"), Some("localhost"), "DDS on this machine unless asked");
        let subnet = graph_of(&["--ros2", "--ros2-subnet"]).unwrap();
        assert_eq!(arg(&subnet, "ros2", "--discovery-range"), Some("subnet"));
        let robot = graph_of(&["--ros2", "--robot", "r.toml"]).unwrap();
        assert_eq!(arg(&robot, "ros2", "--robot"), Some("r.toml"), "the wheelbase and limits of the robot run");
    }

    #[test]
    fn an_empty_map_is_mapped_on_the_sims_pose_and_planned_with_unknown_free() {
        let g = graph_of(&["--empty-map"]).unwrap();
        assert_eq!(g.names(), ["rover", "bridge", "mapping", "planning", "tracking"], "no map to localise against: the sim's pose");
        let has = |node: &str, flag: &str| g.nodes.iter().find(|n| n.name == node).unwrap().args.iter().any(|a| a == flag);
        assert!(has("mapping", "--empty-map") && has("planning", "--unknown-free") && has("tracking", "--unknown-free"));
        let both = graph_of(&["--empty-map", "--unknown-free"]).unwrap();
        let planning = both.nodes.iter().find(|n| n.name == "planning").unwrap();
        assert_eq!(planning.args.iter().filter(|a| *a == "--unknown-free").count(), 1, "{:?}", planning.args);
        let e = graph_of(&["--empty-map", "--localisation", "filter"]).unwrap_err().to_string();
        assert!(e.contains("--localisation filter") && e.contains("--empty-map"), "{e}");
    }

    #[test]
    fn planning_over_zenoh_goes_through_the_gateway() {
        let g = graph_of(&["--zenoh-listen", "tcp/0.0.0.0:7447", "--planning-over-zenoh"]).unwrap();
        assert_eq!(arg(&g, "gateway", "--zenoh-listen"), Some("tcp/0.0.0.0:7447"));
        assert_eq!(arg(&g, "gateway", "--zenoh-config"), None, "the shipped configuration file is not used");
        assert_eq!(arg(&g, "planning", "--zenoh-connect"), Some("tcp/127.0.0.1:7447"));
        let gateway = g.nodes.iter().find(|n| n.name == "gateway").unwrap();
        assert!(gateway.inputs.contains_key("replan") && gateway.inputs.contains_key("goal"), "{:?}", gateway.inputs);
        assert_eq!(g.nodes.iter().find(|n| n.name == "planning").unwrap().heartbeat_timeout, 0.0);
        assert!(graph_of(&["--planning-over-zenoh"]).unwrap_err().to_string().contains("--zenoh-listen"));
    }
}
