//! `merlin fleet --robots N`: the fleet's embedded default. A Zenoh router (`merlin router`), N
//! simulated robots each its own graph (`merlin run` with its own prefix, robot id `r1`..`rN`,
//! its gateway a client of the router), one monitor subscribing `merlin/*/state` and
//! `merlin/*/status`, and the operator sending each robot its goal over the router. With `--tls`
//! every link is TLS with mutual authentication and the router enforces the fleet's access rules
//! (`merlin certs --router`, made in the log directory): each robot's goal comes from its own
//! operator's certificate. Exits 0 when every robot reached its goal and the monitor heard every
//! robot's state and map, and every robot answered the monitor's late query for `merlin/*/map`
//! (3 s after the last goal was accepted); each
//! robot's outcome and log are under `--log-dir`/`rK`, the router's in `router.log`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use merlin_bus::ZenohBus;
use merlin_bus::node::{Stamper, now_ns};
use merlin_bus::remote::{ZenohOptions, ZenohPublisher, ZenohSubscriber};
use merlin_interfaces::{Frame, GatewayStatus, Goal, Grid, Pose2, Status, VehicleState, topics};
use merlin_launch::certs::{CertsArgs, run_certs};
use merlin_launch::watch::stopped;
use zenoh::Wait;

/// Options of `merlin fleet`.
#[derive(Args, Debug, Clone)]
pub struct FleetArgs {
    /// How many simulated robots (ids r1, r2, ...).
    #[arg(long, default_value_t = 3)]
    pub robots: usize,
    /// The router's port on loopback.
    #[arg(long, default_value_t = 7448)]
    pub port: u16,
    /// TLS with mutual authentication and the fleet's access rules on every link (certificates
    /// of a test authority made in `--log-dir`/certs); default: plain TCP on loopback.
    #[arg(long)]
    pub tls: bool,
    /// TLS with the certificates in this directory (`merlin certs --router --robots r1,...`):
    /// router.json5, robot-rK.json5, operator-rK.json5, monitor.json5.
    #[arg(long)]
    pub certs: Option<PathBuf>,
    /// Where the router's, the fleet's and every robot's logs go.
    #[arg(long, default_value = "logs/fleet")]
    pub log_dir: PathBuf,
    /// Give up after this long [s].
    #[arg(long, default_value_t = 240.0)]
    pub time_limit: f64,
    /// Print the outcome as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// More options for every robot's `merlin run` (after `--`), e.g. `--localisation sim` or
    /// `--rerun-connect ADDR` (each robot drawn under `robots/<id>` of one recording in one
    /// viewer).
    #[arg(last = true)]
    pub run_args: Vec<String>,
}

/// A child process stopped (SIGTERM, then SIGKILL after 5 s) when dropped.
pub(crate) struct Process(pub(crate) Child, &'static str);

impl Process {
    /// Starts `c`, named `what` in messages.
    pub(crate) fn new(c: &mut Command, what: &'static str) -> Result<Self> {
        Ok(Self(c.spawn().with_context(|| format!("cannot start {what}"))?, what))
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            // SAFETY: kill(2) on our own child's pid, which has not been reaped yet
            unsafe { libc::kill(self.0.id() as i32, libc::SIGTERM) };
            let t = Instant::now();
            while t.elapsed() < Duration::from_secs(5) && matches!(self.0.try_wait(), Ok(None)) {
                std::thread::sleep(Duration::from_millis(20));
            }
            if matches!(self.0.try_wait(), Ok(None)) {
                eprintln!("fleet: {} did not stop on SIGTERM: killed", self.1);
                let _ = self.0.kill();
            }
            let _ = self.0.wait();
        }
    }
}

fn log_file(path: &Path) -> Result<std::fs::File> {
    std::fs::File::create(path).with_context(|| format!("{}: cannot create", path.display()))
}

/// One robot of the fleet as the operator and the monitor see it.
#[derive(Debug, Default, serde::Serialize)]
struct RobotOutcome {
    reached: bool,
    exit_code: Option<i32>,
    goal_accepted_s: Option<f64>,
    states_heard: u64,
    maps_heard: u64,
    /// Whether it answered the monitor's late query for `merlin/*/map`.
    map_answered: bool,
    run: serde_json::Value,
}

/// Runs `merlin fleet`.
pub fn run_fleet(a: &FleetArgs) -> Result<ExitCode> {
    if a.robots == 0 || a.robots > 32 {
        bail!("--robots: {} is not 1 to 32", a.robots);
    }
    std::fs::create_dir_all(&a.log_dir).with_context(|| format!("{}: cannot create", a.log_dir.display()))?;
    let merlin = std::env::current_exe().context("cannot find the merlin program")?;
    let ids: Vec<String> = (1..=a.robots).map(|k| format!("r{k}")).collect();
    let tls = a.tls || a.certs.is_some();
    let endpoint = format!("{}/127.0.0.1:{}", if tls { "tls" } else { "tcp" }, a.port);
    let certs = a.certs.clone().unwrap_or_else(|| a.log_dir.join("certs"));
    if let Some(dir) = &a.certs {
        let mut files = vec!["router.json5".to_string(), "monitor.json5".to_string()];
        files.extend(ids.iter().flat_map(|id| [format!("robot-{id}.json5"), format!("operator-{id}.json5")]));
        if let Some(f) = files.iter().find(|f| !dir.join(f).exists()) {
            bail!("--certs: {} is missing (merlin certs --router --robots {})", dir.join(f).display(), ids.join(","));
        }
    } else if tls {
        let _ = std::fs::remove_dir_all(&certs);
        run_certs(&CertsArgs::test_fleet(certs.clone(), &endpoint, &ids))?;
    }
    let options = |role: &str| -> ZenohOptions {
        if tls {
            ZenohOptions { config: Some(certs.join(format!("{role}.json5"))), ..Default::default() }
        } else {
            ZenohOptions { mode: Some("client".into()), connect: vec![endpoint.clone()], ..Default::default() }
        }
    };

    let mut router = Command::new(&merlin);
    router.arg("router").stdout(Stdio::null()).stderr(log_file(&a.log_dir.join("router.log"))?);
    if tls {
        router.args(["--config".as_ref(), certs.join("router.json5").as_os_str()]);
    } else {
        router.args(["--listen", &endpoint, "--plain-tcp-on-loopback"]);
    }
    let _router = Process::new(&mut router, "merlin router")?;
    wait_for_router(&a.log_dir.join("router.log"), Duration::from_secs(10))?;

    let scene = a.log_dir.join("office.json");
    std::fs::write(&scene, merlin_presets::OFFICE_SCENE).with_context(|| format!("{}: cannot write", scene.display()))?;
    let map = merlin_maps::load(&scene, merlin_maps::LoadOptions::default())?;
    let g = map.scene.as_ref().ok_or_else(|| anyhow!("{}: the office scene has no goal", scene.display()))?.goal;
    let goal = Goal {
        header: Stamper::default().next(Frame::Map),
        pose: Pose2 { x: g.x, y: g.y, theta: g.theta },
        pos_tol: g.pos_tol,
        yaw_tol: g.yaw_tol.unwrap_or(std::f64::consts::PI),
        heading_free: g.yaw_tol.is_none(),
    };

    let t0 = Instant::now();
    let mut robots: Vec<(String, Process)> = Vec::new();
    for id in &ids {
        let dir = a.log_dir.join(id);
        std::fs::create_dir_all(&dir).with_context(|| format!("{}: cannot create", dir.display()))?;
        let mut c = Command::new(&merlin);
        c.args(["run", "--json", "--remote-goal", "--robot-id", id, "--prefix", &format!("fleet-{}-{id}", std::process::id())]);
        c.args(["--log-dir".as_ref(), dir.as_os_str(), "--map".as_ref(), scene.as_os_str()]);
        c.args(["--time-limit", &format!("{}", a.time_limit - 10.0)]);
        if tls {
            c.args(["--gateway-zenoh-config".as_ref(), certs.join(format!("robot-{id}.json5")).as_os_str()]);
        } else {
            c.args(["--zenoh-connect", &endpoint]);
        }
        if a.run_args.iter().any(|r| r.starts_with("--rerun")) {
            c.args(["--entity-root", &format!("robots/{id}")]);
            if !a.run_args.iter().any(|r| r == "--recording-id") {
                c.args(["--recording-id", &format!("fleet-{}", std::process::id())]);
            }
        }
        c.args(&a.run_args).stdout(log_file(&dir.join("outcome.json"))?).stderr(log_file(&dir.join("run.log"))?);
        robots.push((id.clone(), Process::new(&mut c, "a robot's merlin run").with_context(|| format!("robot {id}"))?));
    }
    eprintln!("fleet: router on {endpoint}; {} robots started ({})", ids.len(), ids.join(", "));

    let monitor = ZenohBus::open("fleet", &options("monitor"))?;
    let mut states: ZenohSubscriber<VehicleState> = monitor.subscriber_for("merlin/*/state", &topics::STATE)?;
    // one query for every robot's map: each robot answers for itself
    let mut maps: ZenohSubscriber<Grid> = monitor.subscriber_for("merlin/*/map", &topics::MAP)?;
    let mut statuses: ZenohSubscriber<Status> = monitor.subscriber_for("merlin/*/status", &topics::STATUS)?;
    let mut operators: Vec<(ZenohBus, ZenohPublisher<Goal>)> = Vec::new();
    for id in &ids {
        // over TLS each robot's goal comes from its own operator's certificate
        let bus = ZenohBus::open(id, &options(&merlin_launch::access::fleet_operator(id)))?;
        let publ = bus.publisher::<Goal>(&topics::GOAL)?;
        operators.push((bus, publ));
    }
    let mut out: BTreeMap<String, RobotOutcome> = ids.iter().map(|id| (id.clone(), RobotOutcome::default())).collect();
    let sent_from = now_ns();
    let mut next_send = Instant::now();
    let mut stamp = Stamper::default();
    let robot_of = |key: &str| key.split('/').nth(1).unwrap_or("").to_string();
    // once every goal is accepted (every graph up), a late joiner's question: one query for
    // every robot's last map, answered by each robot for itself through the router's rules
    let mut late_query: Option<(Instant, Option<zenoh::handlers::FifoChannelHandler<zenoh::query::Reply>>)> = None;
    loop {
        if stopped() {
            bail!("stopped by a signal");
        }
        if t0.elapsed().as_secs_f64() > a.time_limit {
            eprintln!("fleet: time limit of {} s reached", a.time_limit);
            break;
        }
        while let Ok(Some((key, _))) = states.receive_keyed() {
            if let Some(r) = out.get_mut(&robot_of(&key)) {
                r.states_heard += 1;
            }
        }
        while let Ok(Some((key, _))) = maps.receive_keyed() {
            if let Some(r) = out.get_mut(&robot_of(&key)) {
                r.maps_heard += 1;
            }
        }
        while let Ok(Some((key, s))) = statuses.receive_keyed() {
            let id = robot_of(&key);
            if let Some(r) = out.get_mut(&id)
                && r.goal_accepted_s.is_none()
                && s.is(GatewayStatus::GoalAccepted)
                && s.header.stamp_ns >= sent_from
            {
                r.goal_accepted_s = Some(t0.elapsed().as_secs_f64());
                eprintln!("[{:7.2} s] fleet: {id}'s gateway accepted its goal", t0.elapsed().as_secs_f64());
            }
        }
        if late_query.is_none() && out.values().all(|r| r.goal_accepted_s.is_some()) {
            late_query = Some((Instant::now() + Duration::from_secs(3), None));
        }
        if let Some((at, replies)) = late_query.as_mut() {
            if replies.is_none() && Instant::now() >= *at {
                let get = monitor.session().get("merlin/*/map").timeout(Duration::from_secs(5)).wait();
                *replies = Some(get.map_err(|e| anyhow!("the monitor's query merlin/*/map: {e}"))?);
            }
            while let Some(Ok(Some(reply))) = replies.as_ref().map(|r| r.try_recv()) {
                if let Ok(sample) = reply.result()
                    && let Some(r) = out.get_mut(&robot_of(sample.key_expr().as_str()))
                {
                    r.map_answered = true;
                }
            }
        }
        if Instant::now() >= next_send {
            next_send = Instant::now() + Duration::from_millis(500);
            for (id, (_, publ)) in ids.iter().zip(&operators) {
                if out[id].goal_accepted_s.is_none() {
                    publ.publish(&Goal { header: stamp.next(Frame::Map), ..goal })?;
                }
            }
        }
        let mut running = 0;
        for (id, p) in robots.iter_mut() {
            match p.0.try_wait()? {
                Some(status) => {
                    let r = out.get_mut(id.as_str()).expect("every robot has an outcome");
                    if r.exit_code.is_none() {
                        r.exit_code = status.code();
                        let text = std::fs::read_to_string(a.log_dir.join(id.as_str()).join("outcome.json")).unwrap_or_default();
                        r.run = serde_json::from_str(&text).unwrap_or(serde_json::Value::Null);
                        r.reached = status.success() && r.run["reached"] == serde_json::Value::Bool(true);
                        eprintln!(
                            "[{:7.2} s] fleet: {id} ended: {}",
                            t0.elapsed().as_secs_f64(),
                            if r.reached { "reached its goal" } else { "did not reach its goal" }
                        );
                    }
                }
                None => running += 1,
            }
        }
        if running == 0 {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    drop(robots);
    let all = out.values().all(|r| r.reached && r.states_heard > 0 && r.maps_heard > 0 && r.map_answered);
    if a.json {
        println!("{}", serde_json::json!({ "reached_all": all, "robots": out, "seconds": t0.elapsed().as_secs_f64(), "tls": tls }));
    }
    for (id, r) in &out {
        eprintln!(
            "fleet: {id}: {} ({} states and {} maps heard by the monitor, {} its late query for merlin/*/map; log {})",
            if r.reached { "reached" } else { "NOT reached" },
            r.states_heard,
            r.maps_heard,
            if r.map_answered { "answered" } else { "did NOT answer" },
            a.log_dir.join(id).join("run.log").display()
        );
    }
    Ok(if all { ExitCode::SUCCESS } else { ExitCode::from(2) })
}

/// Waits until the router says it listens (a probe connection would be logged as a failed
/// handshake).
pub(crate) fn wait_for_router(log: &Path, within: Duration) -> Result<()> {
    let t = Instant::now();
    while t.elapsed() < within {
        if std::fs::read_to_string(log).is_ok_and(|l| l.contains("listening on")) {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    bail!("the router does not listen after {} s (its log: {})", within.as_secs(), log.display())
}
