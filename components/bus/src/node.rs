//! What every merlin process shares: its command-line options (graph prefix, robot id,
//! transport), the clock its stamps come from, the stop signal (SIGINT/SIGTERM), its heartbeat
//! and its status.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use merlin_interfaces::{BusStatus, Frame, Header, Heartbeat, Level, Report, Status, StatusCode, text, topics};

use crate::{Bus, BusError, LocalBus, Pub, ZenohBus, ZenohOptions};

/// Options every node takes.
#[derive(clap::Args, Debug, Clone)]
pub struct NodeArgs {
    /// Service prefix of the graph's iceoryx2 services (keeps graphs, and tests, apart).
    #[arg(long, default_value = "merlin")]
    pub prefix: String,
    /// Robot id: the middle of every service name and Zenoh key (1-32 of a-z, 0-9, _, -).
    #[arg(long, default_value = "merlin", value_parser = merlin_interfaces::robot_id_arg)]
    pub robot_id: String,
    /// Transport: `local` (iceoryx2, same machine) or `zenoh` (another machine).
    #[arg(long, default_value = "local")]
    pub transport: String,
    /// Zenoh configuration file (`config/zenoh/*.json5`), for `--transport zenoh`.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// Zenoh mode: peer, client or router (overrides the file).
    #[arg(long)]
    pub zenoh_mode: Option<String>,
    /// Zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable; overrides the file).
    #[arg(long)]
    pub zenoh_listen: Vec<String>,
    /// Zenoh endpoint to connect to (repeatable; overrides the file).
    #[arg(long)]
    pub zenoh_connect: Vec<String>,
}

impl NodeArgs {
    /// The options of a node on the local bus of graph `prefix`, robot `robot_id`.
    pub fn local(prefix: &str, robot_id: &str) -> Self {
        Self {
            prefix: prefix.into(),
            robot_id: robot_id.into(),
            transport: "local".into(),
            zenoh_config: None,
            zenoh_mode: None,
            zenoh_listen: vec![],
            zenoh_connect: vec![],
        }
    }

    /// The Zenoh options these arguments give.
    pub fn zenoh_options(&self) -> ZenohOptions {
        ZenohOptions {
            config: self.zenoh_config.clone(),
            mode: self.zenoh_mode.clone(),
            listen: self.zenoh_listen.clone(),
            connect: self.zenoh_connect.clone(),
        }
    }

    /// Opens the transport these arguments pick, as node `name`.
    pub fn open_bus(&self, name: &str) -> Result<Bus, BusError> {
        match self.transport.as_str() {
            "local" => Ok(Bus::Local(LocalBus::new(&self.prefix, &self.robot_id, name)?)),
            "zenoh" => Ok(Bus::Zenoh(ZenohBus::open(&self.robot_id, &self.zenoh_options())?)),
            other => Err(BusError { topic: "--transport".into(), what: "option", detail: format!("{other:?} is not local or zenoh") }),
        }
    }
}

/// The exit status of a node's `run`: success, or the error printed as `<program>: error: ...`
/// with status 1 (every merlin binary ends this way).
pub fn exit_code<E: std::fmt::Display>(program: &str, result: Result<(), E>) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{program}: error: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}

/// Now on the robot's clock [ns since the Unix epoch]: every stamp of the graph comes from here.
pub fn now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

/// Numbers the messages of one publisher, so that a gap is visible.
#[derive(Debug, Default, Clone)]
pub struct Stamper {
    seq: u64,
}

impl Stamper {
    /// The header of the next message in `frame`, stamped now.
    pub fn next(&mut self, frame: Frame) -> Header {
        self.seq += 1;
        Header { stamp_ns: now_ns(), seq: self.seq, frame }
    }
}

/// How long a node of the graph may take to stop after SIGINT/SIGTERM before it exits at once
/// ([`Node::stop_deadline`]): longer than the supervisor's `stop_timeout` (2 s), whose SIGKILL
/// comes first when the supervisor lives.
pub const STOP_DEADLINE: Duration = Duration::from_secs(3);
/// The exit code of a process that did not stop within its deadline.
pub const STOP_DEADLINE_EXIT: i32 = 70;

/// The stop deadline in ns (0: none), read by the signal handler.
static DEADLINE_NS: AtomicU64 = AtomicU64::new(0);

/// The process's stop flag, set by SIGINT/SIGTERM; the handler is installed on the first call.
/// Every node of the process, and a supervising command, share it.
pub fn stop_flag() -> Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = flag.clone();
        // a second handler in one process is refused: then the first one's flag stays in charge
        let _ = ctrlc::set_handler(move || {
            if !f.swap(true, Ordering::SeqCst) {
                exit_after_deadline();
            }
        });
        flag
    })
    .clone()
}

/// The process exits at once when it has not stopped within `deadline` of the first stop signal
/// (see [`Node::stop_deadline`]).
pub fn set_stop_deadline(deadline: Duration) {
    DEADLINE_NS.store(deadline.as_nanos().clamp(1, u64::MAX as u128) as u64, Ordering::SeqCst);
}

/// On the first stop signal, with a deadline set: a thread that ends the process once it has
/// passed. A node hung in its loop (a blocking call, a deadlock) never reads its stop flag, and
/// the parent-death signal its supervisor leaves it is SIGTERM (so that a healthy node stops as on
/// Ctrl-C, the bridge with its final stop): without this, such a node would outlive a supervisor
/// killed outright.
fn exit_after_deadline() {
    let ns = DEADLINE_NS.load(Ordering::SeqCst);
    if ns == 0 {
        return;
    }
    std::thread::spawn(move || {
        std::thread::sleep(Duration::from_nanos(ns));
        eprintln!("still running {:.1} s after the stop signal (hung?): exiting at once", ns as f64 * 1e-9);
        // SAFETY: _exit(2) ends the process without running anything of it (a hung thread may
        // hold a lock that exit's handlers would wait for).
        unsafe { libc::_exit(STOP_DEADLINE_EXIT) }
    });
}

/// How often a node says it lives.
pub const HEARTBEAT_PERIOD: Duration = Duration::from_millis(100);

/// A running merlin process: its name, its bus, its heartbeat and status publishers.
pub struct Node {
    /// The node's name (in status, heartbeat and logs).
    pub name: String,
    /// The transport.
    pub bus: Bus,
    heartbeat: Pub<Heartbeat>,
    status: Pub<Status>,
    heartbeat_stamp: Stamper,
    status_stamp: Stamper,
    next_heartbeat: Instant,
    stop: Arc<AtomicBool>,
    last_status: Option<(Level, u32, String)>,
}

impl Node {
    /// Starts node `name` on the transport of `args`; SIGINT and SIGTERM ask it to stop.
    pub fn start(name: &str, args: &NodeArgs) -> Result<Self, BusError> {
        let stop = stop_flag();
        let bus = args.open_bus(name)?;
        let heartbeat = bus.publisher(&topics::HEARTBEAT)?;
        let status = bus.publisher(&topics::STATUS)?;
        Ok(Self {
            name: name.to_string(),
            bus,
            heartbeat,
            status,
            heartbeat_stamp: Stamper::default(),
            status_stamp: Stamper::default(),
            next_heartbeat: Instant::now(),
            stop,
            last_status: None,
        })
    }

    /// Exits the process at once ([`STOP_DEADLINE_EXIT`]) when it has not stopped within
    /// `deadline` of the first SIGINT/SIGTERM: for the graph's nodes, not for a supervisor or a
    /// recorder, whose orderly stop may take longer.
    pub fn stop_deadline(&self, deadline: Duration) {
        set_stop_deadline(deadline);
    }

    /// The stop flag (set by SIGINT/SIGTERM), for loops that run outside the node.
    pub fn stop_flag(&self) -> Arc<AtomicBool> {
        self.stop.clone()
    }

    /// Whether the node should go on (no SIGINT/SIGTERM yet).
    pub fn running(&self) -> bool {
        !self.stop.load(Ordering::SeqCst)
    }

    /// Publishes the heartbeat when it is due; call once per loop.
    pub fn tick(&mut self) {
        if let Err(e) = self.status.serve() {
            eprintln!("{}: status: {e}", self.name);
        }
        let now = Instant::now();
        if now >= self.next_heartbeat {
            self.next_heartbeat = now + HEARTBEAT_PERIOD;
            let hb = Heartbeat { header: self.heartbeat_stamp.next(Frame::Map), node: text(&self.name), pid: std::process::id() };
            if let Err(e) = self.heartbeat.publish(&hb) {
                eprintln!("{}: heartbeat: {e}", self.name);
            }
        }
    }

    /// Publishes a status with one of the node's codes (`merlin_interfaces::status`) and logs
    /// it to stderr; a status equal to the last one is sent again only by [`Node::status_always`].
    pub fn status(&mut self, level: Level, code: impl StatusCode, reason: &str) {
        let code = code.code();
        let same = self.last_status.as_ref().is_some_and(|(l, c, r)| *l == level && *c == code && r == reason);
        if !same {
            self.publish_status(level, code, reason);
        }
    }

    /// Publishes what a node's event handler reported ([`Report::always`]: even if it repeats
    /// the last status).
    pub fn say<C: StatusCode>(&mut self, r: &Report<C>) {
        if r.always {
            self.status_always(r.level, r.code, &r.reason);
        } else {
            self.status(r.level, r.code, &r.reason);
        }
    }

    /// Publishes a status even if it repeats the last one.
    pub fn status_always(&mut self, level: Level, code: impl StatusCode, reason: &str) {
        self.publish_status(level, code.code(), reason);
    }

    fn publish_status(&mut self, level: Level, code: u32, reason: &str) {
        eprintln!("{}: {:?}: {reason}", self.name, level);
        let s = Status { header: self.status_stamp.next(Frame::Map), node: text(&self.name), level, code, reason: text(reason) };
        if let Err(e) = self.status.publish(&s) {
            eprintln!("{}: status: {e}", self.name);
        }
        self.last_status = Some((level, code, reason.to_string()));
    }

    /// Reports a bus error (a message that could not be read or sent) as a warning status; the
    /// node goes on.
    pub fn report(&mut self, e: &BusError) {
        let code = if e.what == "lost" { BusStatus::Lost } else { BusStatus::BadMessage };
        self.status_always(Level::Warn, code, &e.to_string());
    }

    /// Reports the error of a failed send or serve, if any, as a warning status; the node goes on
    /// (a transient bus failure never ends a running node).
    pub fn check(&mut self, r: Result<(), BusError>) {
        if let Err(e) = r {
            self.report(&e);
        }
    }

    /// Sleeps until `deadline` (or not at all if it passed), returning early on a stop signal.
    pub fn sleep_until(&self, deadline: Instant) {
        while self.running() {
            let now = Instant::now();
            if now >= deadline {
                return;
            }
            std::thread::sleep((deadline - now).min(Duration::from_millis(20)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};

    const HUNG_CHILD: &str = "node::tests::hung_child_ignoring_its_stop_flag";

    /// Not a test of its own: the process the test below starts (this test binary again), hung
    /// in a loop that never reads its stop flag.
    #[test]
    #[ignore = "started by a_process_hung_in_its_loop_exits_by_itself_after_the_stop_deadline"]
    fn hung_child_ignoring_its_stop_flag() {
        set_stop_deadline(Duration::from_millis(500));
        let _flag = stop_flag();
        println!("ready");
        loop {
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    #[test]
    fn a_process_hung_in_its_loop_exits_by_itself_after_the_stop_deadline() {
        let mut child = Command::new(std::env::current_exe().unwrap())
            .args([HUNG_CHILD, "--exact", "--ignored", "--nocapture", "--test-threads", "1"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        assert!(lines.by_ref().map_while(Result::ok).any(|l| l.contains("ready")), "the child started");
        // SAFETY: kill(2) on our own child's pid
        assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
        let sent = Instant::now();
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            if sent.elapsed() > Duration::from_secs(5) {
                let _ = child.kill();
                panic!("still running 5 s after SIGTERM with a 0.5 s deadline");
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        let took = sent.elapsed();
        let mut said = String::new();
        std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut said).unwrap();
        assert_eq!(status.code(), Some(STOP_DEADLINE_EXIT), "{said}");
        assert!(took >= Duration::from_millis(450), "not before the deadline: {took:?}");
        assert!(said.contains("after the stop signal (hung?)"), "{said}");
    }
}
