//! `merlin run`, `merlin launch` and `merlin goal`: the process graph from the command line.
//!
//! `merlin run` is the embedded default: it starts the whole graph with the sim bridge (on the
//! office scene unless told otherwise), sends the goal, prints progress, and exits 0 when the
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
use merlin_interfaces::{DriveCommand, Frame, Goal, Heartbeat, Level, Pose2, Status, Trajectory, VehicleState, topics};
use merlin_maps::LoadOptions;
use merlin_world::CollisionChecker;

use merlin_viz::sinks::SinkArgs;

use crate::faults::{FaultKind, FaultReport, FaultSpec, Faults};
use crate::graph::{Graph, GraphSettings, NodeSpec, Restart};
use crate::problem::parse_pose;
use crate::supervisor::{Event, Supervisor};

/// The office scene, compiled in, so `merlin run` works from any directory.
pub(crate) const OFFICE: &str = include_str!("../../../config/scenes/office.json");

/// Options of `merlin run`.
#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    /// The planner's map: scene `.json`, map_server `.yaml` or MovingAI `.map` (default: the office scene).
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// The simulation's ground truth, when it differs from the map (obstacles the planner does not know).
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Start pose X,Y,THETA (default: the scene's).
    #[arg(long, allow_hyphen_values = true)]
    pub start: Option<String>,
    /// Goal pose X,Y,THETA (default: the scene's).
    #[arg(long, allow_hyphen_values = true)]
    pub goal: Option<String>,
    /// Goal position tolerance [m] (default: the scene's, else 0.5).
    #[arg(long)]
    pub pos_tol: Option<f64>,
    /// Goal heading tolerance [rad] (default: the scene's, else 0.785; negative: any heading).
    #[arg(long, allow_hyphen_values = true)]
    pub yaw_tol: Option<f64>,
    /// Cell size [m] of a MovingAI map.
    #[arg(long)]
    pub cell_size: Option<f64>,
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
    /// Where the nodes' logs go.
    #[arg(long, default_value = "logs/latest")]
    pub log_dir: PathBuf,
    /// iceoryx2 service prefix (default: merlin-run-<pid>, so runs never meet).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Robot id.
    #[arg(long, default_value = "merlin")]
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
    /// Print the outcome as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Rerun sinks of the run's `viz` node (none: no viz node).
    #[command(flatten)]
    pub viz: SinkArgs,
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
}

/// Options of `merlin launch`.
#[derive(Args, Debug, Clone)]
pub struct LaunchArgs {
    /// The graph file.
    pub graph: PathBuf,
    /// Start the nodes of this host role.
    #[arg(long, default_value = "robot")]
    pub host: String,
    /// Where the nodes' logs go.
    #[arg(long, default_value = "logs/latest")]
    pub log_dir: PathBuf,
    /// Rerun sinks of a `viz` node added to the graph (none: no viz node).
    #[command(flatten)]
    pub viz: SinkArgs,
    /// Record every message to this MCAP file (a `recorder` node added to the graph).
    #[arg(long)]
    pub record: Option<PathBuf>,
}

/// The observing nodes a run or launch adds: `viz` when a Rerun sink is asked for, `recorder`
/// with `record`; both first, so they see everything. `recording_id` is shared by every Rerun
/// writer of the run; `meta_files` (KEY=PATH) go into the recording's metadata.
fn observers(viz: &SinkArgs, record: Option<&Path>, recording_id: &str, meta_files: &[String]) -> Vec<NodeSpec> {
    let mut nodes = Vec::new();
    if let Some(file) = record {
        let mut args = vec![path_arg(file)];
        for m in meta_files {
            args.extend(["--meta-file".to_string(), m.clone()]);
        }
        // never restarted: a new recorder would start the file again
        // observers get 5 s of silence: a recorder writing out, a viewer sink catching up
        nodes.push(NodeSpec { heartbeat_timeout: 5.0, ..node("recorder", "merlin-record", args, Restart::Never) });
    }
    if viz.any() {
        let mut v = viz.clone();
        v.recording_id.get_or_insert_with(|| recording_id.to_string());
        nodes.push(NodeSpec { heartbeat_timeout: 5.0, ..node("viz", "merlin-viz", v.to_args(), Restart::OnFailure) });
    }
    nodes
}

/// Options of `merlin goal`.
#[derive(Args, Debug, Clone)]
pub struct GoalArgs {
    /// Goal pose X,Y,THETA [m, m, rad].
    #[arg(allow_hyphen_values = true)]
    pub pose: String,
    /// Position tolerance [m].
    #[arg(long, default_value_t = 0.5)]
    pub pos_tol: f64,
    /// Heading tolerance [rad] (negative: any heading).
    #[arg(long, default_value_t = std::f64::consts::FRAC_PI_4, allow_hyphen_values = true)]
    pub yaw_tol: f64,
    /// Wait this long [s] for the planner (or the gateway) to acknowledge.
    #[arg(long, default_value_t = 10.0)]
    pub wait: f64,
    /// The graph to talk to, locally or over Zenoh.
    #[command(flatten)]
    pub node: NodeArgs,
}

fn stop_flag() -> Arc<std::sync::atomic::AtomicBool> {
    use std::sync::OnceLock;
    use std::sync::atomic::{AtomicBool, Ordering};
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let f = Arc::new(AtomicBool::new(false));
        let g = f.clone();
        let _ = ctrlc::set_handler(move || g.store(true, Ordering::SeqCst));
        f
    })
    .clone()
}

fn stopped() -> bool {
    stop_flag().load(std::sync::atomic::Ordering::SeqCst)
}

fn print_events(events: &[Event], t0: Instant) {
    for e in events {
        let t = t0.elapsed().as_secs_f64();
        match e {
            Event::Started { node, pid, restarts: 0 } => eprintln!("[{t:7.2} s] {node}: started (pid {pid})"),
            Event::Started { node, pid, restarts } => eprintln!("[{t:7.2} s] {node}: restarted (pid {pid}, restart {restarts})"),
            Event::Exited { node, status, restarting } => {
                eprintln!("[{t:7.2} s] {node}: {status}{}", if *restarting { "; restarting" } else { "" })
            }
            Event::Hung { node, pid, silent_s } => {
                eprintln!("[{t:7.2} s] {node}: HUNG: no heartbeat from pid {pid} for {silent_s:.2} s; killing it")
            }
        }
    }
}

/// Tells the graph what the supervisor saw (status of node `watcher`): a hang (code 30), a node
/// that exited and is restarted (31) or given up (32).
fn announce(watcher: &mut Node, events: &[Event]) {
    for e in events {
        match e {
            Event::Hung { node, pid, silent_s } => watcher.status_always(
                Level::Error,
                30,
                &format!("node {node} hung: no heartbeat from pid {pid} for {silent_s:.2} s; killed, restarted by its policy"),
            ),
            Event::Exited { node, status, restarting: true } => {
                watcher.status_always(Level::Warn, 31, &format!("node {node}: {status}; restarting"))
            }
            Event::Exited { node, status, restarting: false } => {
                watcher.status_always(Level::Error, 32, &format!("node {node}: {status}; not restarted"))
            }
            Event::Started { .. } => {}
        }
    }
}

/// Runs `merlin launch`.
pub fn run_launch(a: &LaunchArgs) -> Result<ExitCode> {
    let mut graph = Graph::load(&a.graph)?;
    let id = format!("{}-{}", graph.graph.prefix, merlin_bus::node::now_ns());
    let extra = observers(&a.viz, a.record.as_deref(), &id, &[format!("graph={}", a.graph.display())]);
    graph.nodes.splice(0..0, extra);
    graph.validate()?;
    stop_flag();
    let t0 = Instant::now();
    // the supervisor's own node: it hears every heartbeat and tells the graph what it saw
    let mut watcher = Node::start("launch", &NodeArgs::local(&graph.graph.prefix, &graph.graph.robot))?;
    let mut heartbeats = watcher.bus.subscriber::<Heartbeat>(&topics::HEARTBEAT)?;
    let (mut sup, events) = Supervisor::start(graph, &a.host, &a.log_dir)?;
    print_events(&events, t0);
    eprintln!("merlin launch: running; logs in {}; Ctrl-C stops the graph", a.log_dir.display());
    while !stopped() {
        watcher.tick();
        for hb in heartbeats.drain().0 {
            sup.heartbeat(hb.pid);
        }
        let events = sup.poll();
        print_events(&events, t0);
        announce(&mut watcher, &events);
        std::thread::sleep(Duration::from_millis(20));
    }
    eprintln!("merlin launch: stopping");
    sup.stop();
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn node(name: &str, binary: &str, args: Vec<String>, restart: Restart) -> NodeSpec {
    NodeSpec {
        name: name.into(),
        binary: binary.into(),
        args,
        host: "robot".into(),
        restart,
        max_restarts: 5,
        backoff: 0.2,
        heartbeat_timeout: 2.0,
        startup_timeout: 30.0,
    }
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
    plans: u64,
    replans: u64,
    /// Correction manoeuvres the tracker started (stage 2).
    corrections: u64,
    /// Replans the tracker asked for (stage 3).
    tracker_replans: u64,
    collisions: u64,
    reason: String,
    /// The faults injected (`--kill`, `--hang`), measured.
    faults: Vec<FaultReport>,
    /// Shared-memory files the faults' processes had mapped, checked again after the graph stopped.
    shm_files_checked: usize,
    /// Of those, the ones left behind (there, but mapped by no living process).
    stale_shm_at_end: Vec<String>,
}

/// Runs `merlin run`.
pub fn run_run(a: &RunArgs) -> Result<ExitCode> {
    std::fs::create_dir_all(&a.log_dir).with_context(|| format!("{}: cannot create the log directory", a.log_dir.display()))?;
    let map_path = match &a.map {
        Some(p) => p.clone(),
        None => {
            let p = a.log_dir.join("office.json");
            std::fs::write(&p, OFFICE).with_context(|| format!("{}: cannot write", p.display()))?;
            p
        }
    };
    let world_path = a.world.clone().unwrap_or_else(|| map_path.clone());
    let opts = LoadOptions { unknown_is_obstacle: true, cell_size: a.cell_size };
    let map = merlin_maps::load(&map_path, opts)?;
    let truth_world = merlin_maps::load(&world_path, opts)?;
    let scene = map.scene.as_ref();
    let start = match (&a.start, scene) {
        (Some(s), _) => parse_pose("start", s)?,
        (None, Some(s)) => (s.start.x, s.start.y, s.start.theta),
        (None, None) => bail!("--start X,Y,THETA is required for a map without its own start"),
    };
    let goal = match (&a.goal, scene) {
        (Some(g), _) => parse_pose("goal", g)?,
        (None, Some(s)) => (s.goal.x, s.goal.y, s.goal.theta),
        (None, None) => bail!("--goal X,Y,THETA is required for a map without its own goal"),
    };
    let pos_tol = a.pos_tol.or(scene.map(|s| s.goal.pos_tol)).unwrap_or(0.5);
    let yaw_tol = match a.yaw_tol {
        Some(t) if t < 0.0 => None,
        Some(t) => Some(t),
        None => scene.map_or(Some(std::f64::consts::FRAC_PI_4), |s| s.goal.yaw_tol),
    };
    let robot = merlin_presets::robot(None)?;
    let truth_checker = CollisionChecker::new(Arc::new(truth_world.world), robot.footprint);

    let prefix = a.prefix.clone().unwrap_or_else(|| format!("merlin-run-{}", std::process::id()));
    let start_arg = format!("{},{},{}", start.0, start.1, start.2);
    // the simulated rover outlives a killed bridge: a restarted one resumes it from this file
    let state_file = a.log_dir.join("bridge-state.json");
    if state_file.exists() {
        std::fs::remove_file(&state_file).with_context(|| format!("{}: cannot remove the last run's rover state", state_file.display()))?;
    }
    let mut bridge = vec![
        "--backend".into(),
        "sim".into(),
        "--world".into(),
        path_arg(&world_path),
        "--start".into(),
        start_arg,
        "--state-file".into(),
        path_arg(&state_file),
    ];
    for p in &a.push {
        bridge.extend(["--push".into(), p.clone()]);
    }
    let mut tracking: Vec<String> = Vec::new();
    if let Some(c) = &a.tracking_config {
        tracking.extend(["--config".into(), path_arg(c)]);
    }
    let mut mapping = vec!["--map".into(), path_arg(&map_path), "--fuse-scans".into()];
    if let Some(c) = a.cell_size {
        bridge.extend(["--cell-size".into(), c.to_string()]);
        mapping.extend(["--cell-size".into(), c.to_string()]);
    }
    let mut planning: Vec<String> = vec!["--preset".into(), a.preset.clone(), "--seed".into(), a.seed.to_string()];
    if let Some(t) = a.plan_time_limit {
        planning.extend(["--time-limit".into(), t.to_string()]);
    }
    let mut gateway: Vec<String> = a.zenoh_listen.iter().flat_map(|l| ["--zenoh-listen".to_string(), l.clone()]).collect();
    gateway.extend(a.zenoh_connect.iter().flat_map(|l| ["--zenoh-connect".to_string(), l.clone()]));
    if let Some(c) = &a.gateway_zenoh_config {
        gateway.extend(["--zenoh-config".to_string(), path_arg(c)]);
    }
    if a.planning_over_zenoh {
        let endpoint = a.zenoh_listen.first().ok_or_else(|| anyhow!("--planning-over-zenoh needs --zenoh-listen ENDPOINT"))?;
        planning.extend(["--transport", "zenoh", "--zenoh-mode", "client", "--zenoh-connect"].map(String::from));
        planning.push(endpoint.replace("0.0.0.0", "127.0.0.1"));
        gateway.extend(
            ["--forward", "state,truth,map,map_update,goal,replan,status,heartbeat", "--import", "trajectory,status,heartbeat"]
                .map(String::from),
        );
    }
    let config_path = a.log_dir.join("effective-config.json");
    let effective = serde_json::json!({
        "map": path_arg(&map_path), "world": path_arg(&world_path),
        "start": [start.0, start.1, start.2], "goal": [goal.0, goal.1, goal.2], "pos_tol": pos_tol, "yaw_tol": yaw_tol,
        "preset": a.preset, "planner": merlin_presets::planner(&a.preset, None)?, "seed": a.seed,
        "robot": robot, "robot_id": a.robot_id, "prefix": prefix,
        "planning": planning, "bridge": bridge, "mapping": mapping, "tracking": tracking,
    });
    std::fs::write(&config_path, serde_json::to_string_pretty(&effective)?)
        .with_context(|| format!("{}: cannot write", config_path.display()))?;
    let mut nodes = observers(&a.viz, a.record.as_deref(), &prefix, &[format!("config={}", path_arg(&config_path))]);
    nodes.extend([
        node("bridge", "merlin-bridge", bridge, Restart::OnFailure),
        node("mapping", "merlin-mapping", mapping, Restart::OnFailure),
        // a planner on Zenoh is heard through the gateway: its silence may be the gateway's
        NodeSpec {
            heartbeat_timeout: if a.planning_over_zenoh { 0.0 } else { 2.0 },
            ..node("planning", "merlin-planning", planning, Restart::OnFailure)
        },
        // restarted after 1 s: longer than cmd_timeout, so a stop after a crash is the bridge's watchdog
        NodeSpec { backoff: 1.0, ..node("tracking", "merlin-tracking", tracking, Restart::Always) },
    ]);
    if !a.zenoh_listen.is_empty() || !a.zenoh_connect.is_empty() || a.gateway_zenoh_config.is_some() {
        nodes.push(node("gateway", "merlin-gateway", gateway, Restart::Always));
    }
    let graph = Graph { graph: GraphSettings { prefix: prefix.clone(), robot: a.robot_id.clone(), stop_timeout: 2.0 }, nodes };
    graph.validate()?;
    let names: Vec<String> = graph.nodes.iter().map(|n| n.name.clone()).collect();
    let specs = a
        .kill
        .iter()
        .map(|k| FaultSpec::parse(FaultKind::Kill, k))
        .chain(a.hang.iter().map(|h| FaultSpec::parse(FaultKind::Hang, h)))
        .collect::<Result<Vec<_>>>()?;
    if let Some(f) = specs.iter().find(|f| !names.contains(&f.node)) {
        bail!("--kill/--hang {}@{}: no node {:?} in the graph (nodes: {})", f.node, f.at, f.node, names.join(", "));
    }
    let mut faults = Faults::new(specs, 0.2);

    stop_flag();
    let t0 = Instant::now();
    let args = NodeArgs::local(&prefix, &a.robot_id);
    let mut watcher = Node::start("run", &args)?;
    let mut status = watcher.bus.subscriber::<Status>(&topics::STATUS)?;
    let mut heartbeats = watcher.bus.subscriber::<Heartbeat>(&topics::HEARTBEAT)?;
    let mut truth = watcher.bus.subscriber::<VehicleState>(&topics::TRUTH)?;
    let mut trajectories = watcher.bus.subscriber::<Trajectory>(&topics::TRAJECTORY)?;
    let mut drives = watcher.bus.subscriber::<DriveCommand>(&topics::DRIVE)?;
    let goal_pub = watcher.bus.publisher::<Goal>(&topics::GOAL)?;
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
    let mut goal_sent = false;
    let mut last_truth: Option<VehicleState> = None;
    let mut in_collision = false;
    let mut out = Outcome {
        reached: false,
        a_s: None,
        heading_error: None,
        time: 0.0,
        plans: 0,
        replans: 0,
        corrections: 0,
        tracker_replans: 0,
        collisions: 0,
        reason: String::new(),
        faults: Vec::new(),
        shm_files_checked: 0,
        stale_shm_at_end: Vec::new(),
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
            break format!("time limit of {} s passed", a.time_limit);
        }
        watcher.tick();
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
        // commands first: the stream counts as stopped only after what waited was read
        for d in drives.drain().0 {
            faults.on_drive(d.header.stamp_ns);
        }
        faults.tick(merlin_bus::node::now_ns());
        // a late subscriber (a restarted planner) gets the goal from the topic's history
        if let Err(e) = goal_pub.serve() {
            eprintln!("run: goal: {e}");
        }
        let gave_up = sup.gave_up();
        if !gave_up.is_empty() {
            break format!("node {} failed and is not restarted", gave_up.join(", "));
        }
        for hb in heartbeats.drain().0 {
            let n = hb.node.to_string();
            sup.heartbeat(hb.pid);
            faults.on_heartbeat(&n, hb.pid);
            if !alive.contains(&n) {
                alive.push(n);
            }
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
            match (node.as_str(), s.level, s.code) {
                ("tracking", _, 2) => reached_status = true,
                ("tracking", _, 6) => out.corrections += 1,
                ("tracking", _, 4) => out.tracker_replans += 1,
                // a goal from elsewhere that planning refused: wait for the next one
                ("planning", Level::Error, _) if !a.remote_goal => failed = Some(format!("planning: {}", s.reason)),
                ("planning", _, 3) | ("planning", _, 4) => out.replans += 1,
                _ => {}
            }
        }
        for t in trajectories.drain().0 {
            if !t.points.is_empty() {
                out.plans += 1;
            }
        }
        for s in truth.drain().0 {
            faults.on_truth(s.header.stamp_ns, s.v);
            if moving_since.is_none() && s.v.abs() > 0.05 {
                moving_since = Some(Instant::now());
            }
            let hit = !truth_checker.is_valid(s.pose.x, s.pose.y, s.pose.theta);
            if hit && !in_collision {
                out.collisions += 1;
                eprintln!("[{:7.2} s] run: COLLISION at ({:.2}, {:.2})", t0.elapsed().as_secs_f64(), s.pose.x, s.pose.y);
            }
            in_collision = hit;
            last_truth = Some(s);
        }
        if let Some(f) = failed {
            break f;
        }
        if Instant::now() >= next_progress
            && let Some(s) = last_truth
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
            if let (Some(s), _) = truth.latest() {
                last_truth = Some(s);
            }
            let s = last_truth.ok_or_else(|| anyhow!("no ground truth received from the bridge"))?;
            let g = goal_msg;
            let a_s = (s.pose.x - g.pose.x).hypot(s.pose.y - g.pose.y);
            let dh = merlin_planner::state::wrap_angle(s.pose.theta - g.pose.theta).abs();
            out.a_s = Some(a_s);
            out.heading_error = Some(dh);
            out.reached = a_s <= g.pos_tol && (g.heading_free || dh <= g.yaw_tol) && out.collisions == 0;
            break if out.reached {
                "goal reached".to_string()
            } else {
                format!(
                    "tracking stopped outside the goal region (A_S {a_s:.3} m, heading error {dh:.3} rad, {} collisions)",
                    out.collisions
                )
            };
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    out.time = t0.elapsed().as_secs_f64();
    out.reason = finished;
    // the last fault's measuring ends (its node resumed, its shared memory checked)
    let settle = Instant::now() + Duration::from_secs(5);
    while !faults.settled() && Instant::now() < settle {
        sup.poll();
        for hb in heartbeats.drain().0 {
            sup.heartbeat(hb.pid);
            faults.on_heartbeat(&hb.node.to_string(), hb.pid);
        }
        faults.tick(merlin_bus::node::now_ns());
        std::thread::sleep(Duration::from_millis(10));
    }
    sup.stop();
    drop((heartbeats, status, truth, trajectories, drives, goal_pub, goals));
    drop(watcher);
    out.faults = faults.reports();
    let files = faults.shm_files();
    out.shm_files_checked = files.len();
    out.stale_shm_at_end = crate::faults::stale_shm(&files).iter().map(|p| p.display().to_string()).collect();
    if a.json {
        println!("{}", serde_json::to_string(&out)?);
    } else {
        println!(
            "merlin run: {}: A_S = {} m, heading error = {} rad, {:.1} s, {} plan(s), {} replan(s), {} manoeuvre(s), {} collision(s)",
            out.reason,
            out.a_s.map_or("-".into(), |v| format!("{v:.3}")),
            out.heading_error.map_or("-".into(), |v| format!("{v:.3}")),
            out.time,
            out.plans,
            out.replans,
            out.corrections,
            out.collisions
        );
    }
    Ok(if out.reached { ExitCode::SUCCESS } else { ExitCode::from(2) })
}

/// Runs `merlin goal`.
pub fn run_goal(a: &GoalArgs) -> Result<ExitCode> {
    let (x, y, theta) = parse_pose("goal", &a.pose)?;
    let node = Node::start("goal", &a.node)?;
    let mut status = node.bus.subscriber::<Status>(&topics::STATUS)?;
    let publ = node.bus.publisher::<Goal>(&topics::GOAL)?;
    let mut stamp = Stamper::default();
    let g = Goal {
        header: stamp.next(Frame::Map),
        pose: Pose2 { x, y, theta },
        pos_tol: a.pos_tol,
        yaw_tol: if a.yaw_tol < 0.0 { std::f64::consts::PI } else { a.yaw_tol },
        heading_free: a.yaw_tol < 0.0,
    };
    g.validate().map_err(|e| anyhow!("goal: {e}"))?;
    let t0 = Instant::now();
    let sent_from = merlin_bus::node::now_ns();
    let mut next_send = Instant::now();
    while t0.elapsed().as_secs_f64() < a.wait && node.running() {
        if Instant::now() >= next_send {
            publ.publish(&Goal { header: stamp.next(Frame::Map), ..g })?;
            next_send = Instant::now() + Duration::from_millis(500);
        }
        // statuses kept from before this goal (the topic's history) say nothing about it
        for s in status.drain().0.into_iter().filter(|s| s.header.stamp_ns >= sent_from) {
            let who = s.node.to_string();
            let reason = s.reason.to_string();
            let ack = (who == "planning" && ((s.code == 1 && reason.contains("received")) || s.code == 20))
                || (who == "gateway" && (s.code == 10 || s.code == 20));
            if ack {
                println!("{who}: {reason}");
                return Ok(if s.level == Level::Error || s.code == 20 { ExitCode::from(2) } else { ExitCode::SUCCESS });
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    eprintln!("merlin goal: no acknowledgement within {} s (is the graph running with --prefix/--robot as given?)", a.wait);
    Ok(ExitCode::from(2))
}
