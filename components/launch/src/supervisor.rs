//! The supervisor of `merlin launch` and `merlin run`: starts each node as a child process with
//! its output in a log file, restarts it by its policy (exponential backoff, a restart limit),
//! and stops the graph cleanly: SIGTERM, then SIGKILL after the stop timeout.
//!
//! It also watches for faults that do not end a process: fed every node's heartbeat, it kills a
//! node whose process has been silent longer than its `heartbeat_timeout` (a hang: a deadlock,
//! a loop stuck in a call, a stopped process), which its restart policy then restarts. After a
//! node died it reclaims the shared-memory resources the dead process could not release itself
//! (iceoryx2's dead-node cleanup), so nothing stale stays in /dev/shm.

use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

use crate::graph::{Graph, NodeSpec, Restart};

/// What happened to a node.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// Started (again) with this pid.
    Started {
        /// Node name.
        node: String,
        /// Its pid.
        pid: u32,
        /// Restarts so far.
        restarts: u32,
    },
    /// Silent longer than its heartbeat timeout: killed, and restarted by its policy.
    Hung {
        /// Node name.
        node: String,
        /// The pid of the hung process.
        pid: u32,
        /// Seconds since its last heartbeat (since its start, if it never sent one).
        silent_s: f64,
    },
    /// Exited; `status` in words.
    Exited {
        /// Node name.
        node: String,
        /// How it ended.
        status: String,
        /// Whether it will be restarted.
        restarting: bool,
    },
}

struct Managed {
    spec: NodeSpec,
    child: Option<Child>,
    restarts: u32,
    restart_at: Option<Instant>,
    given_up: bool,
    /// When the running process was started.
    started_at: Instant,
    /// The running process's last heartbeat.
    last_heartbeat: Option<Instant>,
    /// Why the supervisor killed the running process, if it did (a hang).
    killed_for: Option<String>,
}

/// A running graph.
pub struct Supervisor {
    graph: Graph,
    nodes: Vec<Managed>,
    bin_dir: PathBuf,
    log_dir: PathBuf,
}

/// Where merlin's binaries are: beside the running `merlin`.
pub fn bin_dir() -> PathBuf {
    std::env::current_exe().ok().and_then(|p| p.parent().map(Path::to_path_buf)).unwrap_or_else(|| PathBuf::from("."))
}

impl Supervisor {
    /// Starts the nodes of `graph` whose host role is `host`, writing each one's output to
    /// `log_dir/<node>.log`.
    pub fn start(graph: Graph, host: &str, log_dir: &Path) -> Result<(Self, Vec<Event>)> {
        std::fs::create_dir_all(log_dir).with_context(|| format!("{}: cannot create the log directory", log_dir.display()))?;
        let nodes = graph
            .nodes
            .iter()
            .filter(|n| n.host == host)
            .map(|n| Managed {
                spec: n.clone(),
                child: None,
                restarts: 0,
                restart_at: None,
                given_up: false,
                started_at: Instant::now(),
                last_heartbeat: None,
                killed_for: None,
            })
            .collect();
        let mut s = Self { graph, nodes, bin_dir: bin_dir(), log_dir: log_dir.to_path_buf() };
        let mut events = Vec::new();
        for i in 0..s.nodes.len() {
            events.push(s.spawn(i)?);
        }
        Ok((s, events))
    }

    fn spawn(&mut self, i: usize) -> Result<Event> {
        let m = &mut self.nodes[i];
        let exe = if m.spec.binary.contains('/') { PathBuf::from(&m.spec.binary) } else { self.bin_dir.join(&m.spec.binary) };
        let log_path = self.log_dir.join(format!("{}.log", m.spec.name));
        let log =
            File::options().create(true).append(true).open(&log_path).with_context(|| format!("{}: cannot open", log_path.display()))?;
        let mut cmd = Command::new(&exe);
        cmd.args(["--prefix", &self.graph.graph.prefix, "--robot-id", &self.graph.graph.robot])
            .args(&m.spec.args)
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log);
        // a node never outlives its supervisor: when the supervising process dies (SIGKILL
        // included, which skips every stop), the kernel sends the node SIGTERM, and the node
        // stops as on Ctrl-C (the bridge with a final stop). The supervisor spawns from its main
        // thread, whose end is the process's.
        let parent = std::process::id() as libc::pid_t;
        // SAFETY: between fork and exec only async-signal-safe calls: prctl(2) and getppid(2).
        unsafe {
            cmd.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                // the supervisor died before the request took effect
                if libc::getppid() != parent {
                    return Err(std::io::Error::other("the supervisor is gone"));
                }
                Ok(())
            });
        }
        let child = cmd.spawn().with_context(|| {
            format!(
                "node {}: cannot start {} (the node binaries are built by `cargo build --workspace --bins`)",
                m.spec.name,
                exe.display()
            )
        })?;
        let pid = child.id();
        m.child = Some(child);
        m.restart_at = None;
        m.started_at = Instant::now();
        m.last_heartbeat = None;
        m.killed_for = None;
        Ok(Event::Started { node: m.spec.name.clone(), pid, restarts: m.restarts })
    }

    /// Notes a heartbeat sent by process `pid`. Heartbeats are matched by pid, not by the name
    /// a node gives itself: one of an earlier process of a node (still in the topic's queue) or
    /// of a process this supervisor did not start is ignored.
    pub fn heartbeat(&mut self, pid: u32) {
        if let Some(m) = self.nodes.iter_mut().find(|m| m.child.as_ref().is_some_and(|c| c.id() == pid)) {
            m.last_heartbeat = Some(Instant::now());
        }
    }

    /// The pid of node `name`'s running process.
    pub fn pid(&self, name: &str) -> Option<u32> {
        self.nodes.iter().find(|m| m.spec.name == name).and_then(|m| m.child.as_ref()).map(Child::id)
    }

    /// Sends `signal` to node `name`'s running process (fault injection: SIGKILL, SIGSTOP);
    /// returns its pid.
    pub fn signal(&self, name: &str, signal: libc::c_int) -> Result<u32> {
        let pid = self.pid(name).ok_or_else(|| anyhow::anyhow!("node {name}: no running process to signal"))?;
        // SAFETY: kill(2) on the pid of our own child, which has not been reaped yet.
        if unsafe { libc::kill(pid as libc::pid_t, signal) } != 0 {
            anyhow::bail!("node {name}: kill({pid}, {signal}): {}", std::io::Error::last_os_error());
        }
        Ok(pid)
    }

    /// Kills the nodes silent longer than their heartbeat timeout.
    fn kill_hung(&mut self, events: &mut Vec<Event>) {
        let now = Instant::now();
        for m in &mut self.nodes {
            let Some(child) = &m.child else { continue };
            if m.spec.heartbeat_timeout <= 0.0 || m.killed_for.is_some() {
                continue;
            }
            let (since, limit) = match m.last_heartbeat {
                Some(t) => (t, m.spec.heartbeat_timeout),
                None => (m.started_at, m.spec.startup_timeout),
            };
            let silent_s = now.duration_since(since).as_secs_f64();
            if silent_s > limit {
                let pid = child.id();
                // SAFETY: kill(2) on the pid of our own child, which has not been reaped yet.
                unsafe {
                    libc::kill(pid as libc::pid_t, libc::SIGKILL);
                }
                let what = if m.last_heartbeat.is_some() { "no heartbeat" } else { "no first heartbeat" };
                m.killed_for = Some(format!("hung ({what} for {silent_s:.2} s, timeout {limit} s): killed"));
                events.push(Event::Hung { node: m.spec.name.clone(), pid, silent_s });
            }
        }
    }

    /// Checks every node: kills the hung ones, reaps the ones that exited (reclaiming what
    /// they left in shared memory), restarts those due. Call often.
    pub fn poll(&mut self) -> Vec<Event> {
        let mut events = Vec::new();
        self.kill_hung(&mut events);
        for i in 0..self.nodes.len() {
            let m = &mut self.nodes[i];
            if let Some(child) = m.child.as_mut()
                && let Ok(Some(status)) = child.try_wait()
            {
                m.child = None;
                let reclaimed = merlin_bus::local::remove_dead_nodes();
                let failed = !status.success() || m.killed_for.is_some();
                let wanted = match m.spec.restart {
                    Restart::Never => false,
                    Restart::OnFailure => failed,
                    Restart::Always => true,
                };
                let restarting = wanted && m.restarts < m.spec.max_restarts;
                if restarting {
                    let delay = (m.spec.backoff * 2f64.powi(m.restarts as i32)).min(8.0);
                    m.restart_at = Some(Instant::now() + Duration::from_secs_f64(delay));
                } else if wanted {
                    m.given_up = true;
                }
                let mut said = m.killed_for.take().unwrap_or_else(|| describe(status));
                if reclaimed > 0 {
                    said += &format!(" (shared memory of {reclaimed} dead iceoryx2 node(s) reclaimed)");
                }
                events.push(Event::Exited { node: m.spec.name.clone(), status: said, restarting });
            }
            if m.restart_at.is_some_and(|t| Instant::now() >= t) {
                m.restarts += 1;
                match self.spawn(i) {
                    Ok(e) => events.push(e),
                    Err(e) => {
                        let m = &mut self.nodes[i];
                        m.restart_at = None;
                        m.given_up = true;
                        events.push(Event::Exited { node: m.spec.name.clone(), status: format!("{e:#}"), restarting: false });
                    }
                }
            }
        }
        events
    }

    /// Whether any node ran out of restarts.
    pub fn gave_up(&self) -> Vec<String> {
        self.nodes.iter().filter(|m| m.given_up).map(|m| m.spec.name.clone()).collect()
    }

    /// Stops every node: SIGTERM, then SIGKILL for those still running after the stop timeout.
    pub fn stop(&mut self) {
        for m in &mut self.nodes {
            m.restart_at = None;
            if let Some(c) = &m.child {
                // SAFETY: kill(2) on the pid of our own child, which has not been reaped yet.
                unsafe {
                    libc::kill(c.id() as libc::pid_t, libc::SIGTERM);
                }
            }
        }
        let deadline = Instant::now() + Duration::from_secs_f64(self.graph.graph.stop_timeout);
        while Instant::now() < deadline && self.nodes.iter_mut().any(|m| m.child.as_mut().is_some_and(|c| matches!(c.try_wait(), Ok(None))))
        {
            std::thread::sleep(Duration::from_millis(20));
        }
        for m in &mut self.nodes {
            if let Some(mut c) = m.child.take() {
                if matches!(c.try_wait(), Ok(None)) {
                    let _ = c.kill();
                }
                let _ = c.wait();
            }
        }
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        self.stop();
    }
}

fn describe(s: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (s.code(), s.signal()) {
        (Some(c), _) => format!("exit status {c}"),
        (None, Some(sig)) => format!("killed by signal {sig}"),
        _ => "ended".into(),
    }
}
