//! The supervisor of `merlin launch` and `merlin run`: starts each node as a child process with
//! its output in a log file, restarts it by its policy ([`crate::policy`]: exponential backoff, a
//! restart limit that a stable run resets), and stops the graph cleanly: SIGTERM, then SIGKILL
//! after the stop timeout. One supervisor per prefix and host role ([`crate::lock`]).
//!
//! Each node runs in a process group of its own, so every signal the supervisor sends (the stop,
//! the kill of a hung node) reaches the processes the node started too; and with a parent-death
//! signal, so no node outlives a supervisor that was killed outright.
//!
//! It also watches for faults that do not end a process: fed every node's heartbeat, it kills a
//! node whose process has been silent longer than its `heartbeat_timeout` (a hang: a deadlock,
//! a loop stuck in a call, a stopped process), which its restart policy then restarts. Silence
//! is only counted while the supervisor itself runs: after a gap between two polls longer than
//! [`STALL`] (the supervisor stopped, swapped out, its machine suspended), the heartbeats of that
//! gap may still wait unread, so the checks start again instead of killing every node. After a
//! node died it reclaims the shared-memory resources the dead process could not release itself
//! (iceoryx2's dead-node cleanup), so nothing stale stays in /dev/shm.

use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

use crate::graph::{Graph, NodeSpec};
use crate::lock::GraphLock;
use crate::policy::{AfterExit, after_exit};

/// A gap between two polls longer than this is a stall of the supervisor's own.
pub const STALL: Duration = Duration::from_millis(250);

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
    /// The supervisor did not poll for `seconds`: the hang checks start again.
    Stalled {
        /// The gap between two polls [s].
        seconds: f64,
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
    /// The previous poll.
    last_poll: Instant,
    /// Silence is counted from here at the earliest (the end of the last stall).
    awake_since: Instant,
    /// Held while the graph runs.
    _lock: GraphLock,
}

/// Where merlin's binaries are: beside the running `merlin`.
pub fn bin_dir() -> PathBuf {
    std::env::current_exe().ok().and_then(|p| p.parent().map(Path::to_path_buf)).unwrap_or_else(|| PathBuf::from("."))
}

impl Supervisor {
    /// Starts the nodes of `graph` whose host role is `host`, writing each one's output to
    /// `log_dir/<node>.log`; refused while another supervisor runs the graph's prefix on `host`.
    pub fn start(graph: Graph, host: &str, log_dir: &Path) -> Result<(Self, Vec<Event>)> {
        let lock = GraphLock::take(&graph.graph.prefix, host)?;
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
        let now = Instant::now();
        let mut s =
            Self { graph, nodes, bin_dir: bin_dir(), log_dir: log_dir.to_path_buf(), last_poll: now, awake_since: now, _lock: lock };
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
        // thread, whose end is the process's. Its own process group: the supervisor's signals
        // reach what the node started, and a terminal's Ctrl-C reaches the supervisor alone,
        // which stops the graph in order.
        let parent = std::process::id() as libc::pid_t;
        // SAFETY: between fork and exec only async-signal-safe calls: setpgid(2), prctl(2) and
        // getppid(2).
        unsafe {
            cmd.pre_exec(move || {
                if libc::setpgid(0, 0) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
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

    /// Kills the nodes silent longer than their heartbeat timeout, counting silence only since
    /// the supervisor's last stall.
    fn kill_hung(&mut self, events: &mut Vec<Event>) {
        let now = Instant::now();
        let gap = now.duration_since(self.last_poll);
        self.last_poll = now;
        if gap > STALL {
            self.awake_since = now;
            events.push(Event::Stalled { seconds: gap.as_secs_f64() });
            return;
        }
        for m in &mut self.nodes {
            let Some(child) = &m.child else { continue };
            if m.spec.heartbeat_timeout <= 0.0 || m.killed_for.is_some() {
                continue;
            }
            let (since, limit) = match m.last_heartbeat {
                Some(t) => (t, m.spec.heartbeat_timeout),
                None => (m.started_at, m.spec.startup_timeout),
            };
            let silent_s = now.duration_since(since.max(self.awake_since)).as_secs_f64();
            if silent_s > limit {
                let pid = child.id();
                signal_group(pid, libc::SIGKILL);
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
                let pid = child.id();
                m.child = None;
                // what the node started dies with it
                signal_group(pid, libc::SIGKILL);
                let reclaimed = merlin_bus::local::remove_dead_nodes();
                let failed = !status.success() || m.killed_for.is_some();
                let decision = after_exit(&m.spec, m.restarts, failed, m.started_at.elapsed().as_secs_f64());
                let restarting = matches!(decision, AfterExit::Restart { .. });
                match decision {
                    AfterExit::Restart { delay, restart } => {
                        m.restarts = restart - 1;
                        m.restart_at = Some(Instant::now() + Duration::from_secs_f64(delay));
                    }
                    AfterExit::GiveUp => m.given_up = true,
                    AfterExit::Done => {}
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

    /// Stops every node (its process group): SIGTERM, then SIGKILL for those still running
    /// after the stop timeout.
    pub fn stop(&mut self) {
        for m in &mut self.nodes {
            m.restart_at = None;
            if let Some(c) = &m.child {
                signal_group(c.id(), libc::SIGTERM);
            }
        }
        let deadline = Instant::now() + Duration::from_secs_f64(self.graph.graph.stop_timeout);
        while Instant::now() < deadline && self.nodes.iter_mut().any(|m| m.child.as_mut().is_some_and(|c| matches!(c.try_wait(), Ok(None))))
        {
            std::thread::sleep(Duration::from_millis(20));
        }
        for m in &mut self.nodes {
            if let Some(mut c) = m.child.take() {
                // the group: the node if it is still running, and whatever it left behind
                signal_group(c.id(), libc::SIGKILL);
                let _ = c.wait();
            }
        }
    }
}

/// Sends `signal` to the process group that node process `pid` leads (the node and what it
/// started), or to the process alone when it leads no group (a program that left it).
fn signal_group(pid: u32, signal: libc::c_int) {
    // SAFETY: kill(2) with a negative pid signals the group our child leads (setpgid in
    // spawn); the kernel does not give its number to a new process while any process of the
    // group lives. Without the group (ESRCH), kill(2) on the pid of our own child, not yet
    // reaped; an error there means it is gone, which is what a stop wants.
    unsafe {
        if libc::kill(-(pid as libc::pid_t), signal) != 0 {
            libc::kill(pid as libc::pid_t, signal);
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

#[cfg(test)]
mod tests {
    //! The supervisor on real processes: small shell scripts as nodes (they ignore the
    //! `--prefix`/`--robot-id` arguments every node gets).
    use super::*;
    use crate::graph::{GraphSettings, Restart};
    use crate::procfs::running;
    use std::os::unix::fs::PermissionsExt;

    /// A node whose program is the shell script `body`, written into `dir`; not watched for
    /// heartbeats unless the test says so.
    fn node(dir: &Path, name: &str, restart: Restart, body: &str) -> NodeSpec {
        let path = dir.join(format!("{name}.sh"));
        std::fs::write(&path, format!("#!/bin/sh\n{body}\n")).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
        NodeSpec { heartbeat_timeout: 0.0, ..NodeSpec::new(name, &path.display().to_string(), Vec::new(), restart) }
    }

    fn graph(test: &str, nodes: Vec<NodeSpec>) -> Graph {
        let prefix = format!("supervisor-{test}-{}", std::process::id());
        Graph { graph: GraphSettings { prefix, robot: "r".into(), stop_timeout: 0.5 }, nodes }
    }

    /// Polls every 10 ms for `seconds`; the events.
    fn poll_for(s: &mut Supervisor, seconds: f64) -> Vec<Event> {
        let end = Instant::now() + Duration::from_secs_f64(seconds);
        let mut events = Vec::new();
        while Instant::now() < end {
            events.extend(s.poll());
            std::thread::sleep(Duration::from_millis(10));
        }
        events
    }

    /// Waits up to 5 s for `file`, which a script writes once it is ready.
    fn wait_for(file: &Path) -> String {
        let end = Instant::now() + Duration::from_secs(5);
        while Instant::now() < end {
            if let Ok(text) = std::fs::read_to_string(file)
                && text.ends_with('\n')
            {
                return text.trim().to_string();
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        panic!("{}: never written", file.display());
    }

    #[test]
    fn a_node_that_ignores_sigterm_is_killed_after_the_stop_timeout() {
        let dir = tempfile::tempdir().unwrap();
        let ready = dir.path().join("ready");
        let body = format!("trap '' TERM\necho up > {}\nwhile true; do sleep 0.05; done", ready.display());
        let (mut s, _) =
            Supervisor::start(graph("sigkill", vec![node(dir.path(), "stubborn", Restart::Never, &body)]), "robot", dir.path()).unwrap();
        wait_for(&ready);
        let pid = s.pid("stubborn").unwrap();
        let (done, stopped) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let t = Instant::now();
            s.stop();
            let _ = done.send(t.elapsed());
        });
        let took = stopped.recv_timeout(Duration::from_secs(10)).expect("the stop ends: the last rung kills what SIGTERM did not");
        assert!(took >= Duration::from_millis(500), "SIGTERM was ignored: the stop waited its timeout ({took:?})");
        assert!(!running(pid), "killed by the last rung");
    }

    #[test]
    fn what_a_node_started_is_stopped_with_it() {
        let dir = tempfile::tempdir().unwrap();
        let child = dir.path().join("child");
        let body = format!("sleep 300 &\necho $! > {}\nwait", child.display());
        let (mut s, _) =
            Supervisor::start(graph("group", vec![node(dir.path(), "parent", Restart::Never, &body)]), "robot", dir.path()).unwrap();
        let grandchild: u32 = wait_for(&child).parse().unwrap();
        assert!(running(grandchild));
        s.stop();
        let end = Instant::now() + Duration::from_secs(1);
        while running(grandchild) && Instant::now() < end {
            std::thread::sleep(Duration::from_millis(10));
        }
        let alive = running(grandchild);
        if alive {
            // SAFETY: kill(2) of the sleep this test started, so that it does not linger.
            unsafe { libc::kill(grandchild as libc::pid_t, libc::SIGKILL) };
        }
        assert!(!alive, "the node's own child got the stop too (its process group)");
    }

    #[test]
    fn a_stall_of_the_supervisor_is_not_taken_for_hung_nodes() {
        let dir = tempfile::tempdir().unwrap();
        let mut n = node(dir.path(), "quiet", Restart::Never, "while true; do sleep 0.05; done");
        (n.heartbeat_timeout, n.startup_timeout) = (0.3, 0.3);
        let (mut s, _) = Supervisor::start(graph("stall", vec![n]), "robot", dir.path()).unwrap();
        s.heartbeat(s.pid("quiet").unwrap());
        assert!(s.poll().is_empty());
        // the supervisor stops longer than the timeout; the node's heartbeats of that time
        // would still wait unread in the topic
        std::thread::sleep(Duration::from_millis(600));
        let events = s.poll();
        assert!(matches!(events[..], [Event::Stalled { seconds }] if seconds >= 0.6), "{events:?}");
        // silence counted from then on: a node that stays silent is found hung after its timeout
        let events = poll_for(&mut s, 0.6);
        assert!(events.iter().any(|e| matches!(e, Event::Hung { node, silent_s, .. } if node == "quiet" && *silent_s < 0.5)), "{events:?}");
    }

    #[test]
    fn a_node_crashing_in_a_row_is_given_up_and_one_that_ran_stably_is_not() {
        let dir = tempfile::tempdir().unwrap();
        let crashing = |stable_after: f64| NodeSpec {
            max_restarts: 1,
            backoff: 0.05,
            stable_after,
            ..node(dir.path(), "crashing", Restart::OnFailure, "sleep 0.3\nexit 1")
        };
        let (mut s, _) = Supervisor::start(graph("in-a-row", vec![crashing(100.0)]), "robot", dir.path()).unwrap();
        poll_for(&mut s, 1.2);
        assert_eq!(s.gave_up(), ["crashing"], "two crashes in a row, one restart allowed");
        drop(s);
        let (mut s, _) = Supervisor::start(graph("stable", vec![crashing(0.15)]), "robot", dir.path()).unwrap();
        let events = poll_for(&mut s, 1.5);
        let starts = events.iter().filter(|e| matches!(e, Event::Started { .. })).count();
        assert!(starts >= 2 && s.gave_up().is_empty(), "each run was long enough to start the count again: {events:?}");
    }

    #[test]
    fn a_second_supervisor_on_the_prefix_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let g = graph("twice", vec![node(dir.path(), "n", Restart::Never, "sleep 5")]);
        let (_first, _) = Supervisor::start(g.clone(), "robot", dir.path()).unwrap();
        let e = Supervisor::start(g, "robot", dir.path()).err().expect("refused").to_string();
        assert!(e.contains("already runs"), "{e}");
    }
}
