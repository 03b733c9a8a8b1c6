//! Fault injection of `merlin run`: `--kill NODE@T` sends SIGKILL to a node's process, `--hang
//! NODE@T` sends SIGSTOP (the process lives on but says nothing: a hang), T seconds after the
//! robot first moved. Each fault is then measured from the graph's own messages, into a
//! [`FaultReport`]: how long after its last drive command the robot stood still (when the
//! command stream stopped), how long the supervisor took to see a hang, how long until the
//! node's new process sent its first heartbeat, until the robot drove again, and whether the dead
//! process left anything stale in shared memory.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow, bail};

use crate::procfs::{mapped_shm, stale_shm};
use crate::supervisor::Supervisor;

/// What a fault does to the process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FaultKind {
    /// SIGKILL: the process dies at once, releasing nothing itself.
    Kill,
    /// SIGSTOP: the process stops running but stays (a hang); only its silence shows it.
    Hang,
}

/// One fault to inject.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultSpec {
    /// The node.
    pub node: String,
    /// What is done to it.
    pub kind: FaultKind,
    /// When: seconds after the robot first moved.
    pub at: f64,
}

impl FaultSpec {
    /// Parses `NODE@T` of option `--kill` or `--hang`.
    pub fn parse(kind: FaultKind, text: &str) -> Result<Self> {
        let option = if kind == FaultKind::Kill { "--kill" } else { "--hang" };
        let (node, at) = text.split_once('@').ok_or_else(|| anyhow!("{option}: {text:?} is not NODE@SECONDS"))?;
        let at: f64 = at.trim().parse().map_err(|_| anyhow!("{option}: {text:?}: {at:?} is not a number of seconds"))?;
        if node.is_empty() || !(at.is_finite() && at >= 0.0) {
            bail!("{option}: {text:?} needs a node name and a time >= 0 [s]");
        }
        Ok(Self { node: node.to_string(), kind, at })
    }
}

/// What one fault did, measured.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct FaultReport {
    /// The node.
    pub node: String,
    /// `kill` or `hang`.
    pub kind: Option<FaultKind>,
    /// When it was injected: seconds after the robot first moved.
    pub at_s: f64,
    /// The pid of the process it hit.
    pub pid: u32,
    /// Whether the drive commands stopped for longer than the bridge's command timeout.
    pub commands_stopped: bool,
    /// From the last drive command to the first true state at standstill [s] (when the
    /// commands stopped and the bridge lived).
    pub stop_after_last_command_s: Option<f64>,
    /// A hang: from the SIGSTOP until the supervisor found the node silent and killed it [s].
    pub detected_s: Option<f64>,
    /// From the fault until the node's new process sent its first heartbeat [s].
    pub resumed_s: Option<f64>,
    /// From the fault until the robot drove again [s] (when it had stopped).
    pub moving_again_s: Option<f64>,
    /// The true speed when it was injected [m/s].
    pub speed_at_fault: Option<f64>,
    /// The highest true speed from the fault to the stop [m/s] (`stop_after_last_command_s`):
    /// on the last command the rover may speed up until the bridge's watchdog trips.
    pub peak_speed_before_stop: Option<f64>,
    /// A fault of the bridge: from the fault to the first true state at rest [s] (on the
    /// emulated rover, `merlin run --rover emulated`, whose world goes on without the bridge:
    /// braking by the controller's own watchdog and physics; the bridge's last frame went at most
    /// one bridge cycle, 10 ms, before the fault).
    pub rover_stopped_after_s: Option<f64>,
    /// Shared-memory files (/dev/shm) the hit process had mapped.
    pub shm_files: usize,
    /// Of those, the ones still there but mapped by no living process, a second after the node
    /// resumed (stale resources of the dead process).
    pub stale_shm: Vec<String>,
}

/// A fault under way: its spec, what was measured, and the state of the measuring.
struct Active {
    report: FaultReport,
    spec: FaultSpec,
    injected: Option<Instant>,
    injected_ns: u64,
    shm: Vec<PathBuf>,
    /// The newest drive command stamp seen since the fault [ns].
    last_cmd_ns: u64,
    /// The last command before the stream stopped [ns].
    stopped_after_ns: Option<u64>,
    /// The first heartbeat of the new process arrived (Instant).
    resumed_at: Option<Instant>,
    /// The robot has stood still since the fault.
    at_rest: bool,
    shm_checked: bool,
    /// The true states since the fault (stamp, speed), until the stop is measured: the stop may
    /// come before the command stream is known to have stopped.
    truths: Vec<(u64, f64)>,
}

impl Active {
    /// Whether this fault is still being measured: from its injection until a second after its
    /// node resumed, or, if the robot stopped, until it drives again. A later fault's effects
    /// are not this one's.
    fn measuring(&self) -> bool {
        let stopped = self.report.commands_stopped || self.spec.node == "bridge";
        self.injected.is_some() && (!self.shm_checked || (stopped && self.report.moving_again_s.is_none()))
    }

    /// The stop after the last command, from the true states kept, once the commands stopped.
    fn measure_stop(&mut self) {
        if let (Some(last), None) = (self.stopped_after_ns, self.report.stop_after_last_command_s)
            && let Some(&(t, _)) = self.truths.iter().find(|&&(t, v)| t > last && v == 0.0)
        {
            self.report.stop_after_last_command_s = Some((t - last) as f64 * 1e-9);
            self.report.peak_speed_before_stop = self.truths.iter().filter(|&&(s, _)| s <= t).map(|&(_, v)| v.abs()).reduce(f64::max);
            self.truths = Vec::new();
        }
    }
}

/// True states kept per fault while its stop is not measured (a minute at 100 Hz).
const MAX_TRUTHS: usize = 6000;

/// The faults of a run, injected on time and measured.
pub struct Faults {
    active: Vec<Active>,
    cmd_timeout_ns: u64,
    last_cmd_ns: u64,
    /// The newest true speed [m/s].
    speed: Option<f64>,
    /// The simulated world goes on without the bridge (the emulated rover): its braking is
    /// measured.
    rover_outlives_bridge: bool,
}

impl Faults {
    /// The faults `specs`, against a bridge whose command watchdog trips after `cmd_timeout` [s].
    /// `rover_outlives_bridge`: the rover is a process of its own, whose braking after a fault of
    /// the bridge is measured (`rover_stopped_after_s`).
    pub fn new(specs: Vec<FaultSpec>, cmd_timeout: f64, rover_outlives_bridge: bool) -> Self {
        let active = specs
            .into_iter()
            .map(|spec| Active {
                report: FaultReport { node: spec.node.clone(), kind: Some(spec.kind), at_s: spec.at, ..Default::default() },
                spec,
                injected: None,
                injected_ns: 0,
                shm: Vec::new(),
                last_cmd_ns: 0,
                stopped_after_ns: None,
                resumed_at: None,
                at_rest: false,
                shm_checked: false,
                truths: Vec::new(),
            })
            .collect();
        Self { active, cmd_timeout_ns: (cmd_timeout * 1e9) as u64, last_cmd_ns: 0, speed: None, rover_outlives_bridge }
    }

    /// Injects the faults that are due, `moved_for` seconds after the robot first moved; returns
    /// a line per fault injected.
    pub fn inject_due(&mut self, moved_for: Option<f64>, sup: &Supervisor, now_ns: u64) -> Result<Vec<String>> {
        let mut said = Vec::new();
        let Some(t) = moved_for else { return Ok(said) };
        for a in self.active.iter_mut().filter(|a| a.injected.is_none() && t >= a.spec.at) {
            let pid = sup.pid(&a.spec.node).ok_or_else(|| anyhow!("--kill/--hang {}: no such node running", a.spec.node))?;
            a.shm = mapped_shm(pid);
            let signal = if a.spec.kind == FaultKind::Kill { libc::SIGKILL } else { libc::SIGSTOP };
            sup.signal(&a.spec.node, signal)?;
            a.injected = Some(Instant::now());
            a.injected_ns = now_ns;
            a.last_cmd_ns = self.last_cmd_ns;
            a.report.pid = pid;
            a.report.speed_at_fault = self.speed;
            a.report.shm_files = a.shm.len();
            let what = if a.spec.kind == FaultKind::Kill { "SIGKILL" } else { "SIGSTOP (hang)" };
            said.push(format!("fault: {what} to {} (pid {pid}), {} shared-memory files mapped", a.spec.node, a.shm.len()));
        }
        Ok(said)
    }

    /// A drive command stamped `stamp_ns` went out.
    pub fn on_drive(&mut self, stamp_ns: u64) {
        self.last_cmd_ns = self.last_cmd_ns.max(stamp_ns);
        for a in self.active.iter_mut().filter(|a| a.measuring() && a.stopped_after_ns.is_none()) {
            a.last_cmd_ns = a.last_cmd_ns.max(stamp_ns);
        }
    }

    /// A heartbeat of node `node` from process `pid` arrived.
    pub fn on_heartbeat(&mut self, node: &str, pid: u32) {
        for a in self.active.iter_mut().filter(|a| a.spec.node == node && a.report.pid != pid && a.resumed_at.is_none()) {
            if let Some(t) = a.injected {
                a.resumed_at = Some(Instant::now());
                a.report.resumed_s = Some(t.elapsed().as_secs_f64());
            }
        }
    }

    /// The supervisor found process `pid` hung and killed it.
    pub fn on_hung(&mut self, pid: u32) {
        for a in self.active.iter_mut().filter(|a| a.report.pid == pid && a.report.detected_s.is_none()) {
            a.report.detected_s = a.injected.map(|t| t.elapsed().as_secs_f64());
        }
    }

    /// A true state stamped `stamp_ns` with speed `v` arrived.
    pub fn on_truth(&mut self, stamp_ns: u64, v: f64) {
        self.speed = Some(v);
        let rover = self.rover_outlives_bridge;
        for a in self.active.iter_mut().filter(|a| a.measuring()) {
            if stamp_ns <= a.injected_ns {
                continue;
            }
            if rover && a.spec.node == "bridge" && a.report.rover_stopped_after_s.is_none() && !a.at_rest && v.abs() < 1e-3 {
                a.report.rover_stopped_after_s = Some((stamp_ns - a.injected_ns) as f64 * 1e-9);
            }
            if a.report.stop_after_last_command_s.is_none() && a.truths.len() < MAX_TRUTHS {
                a.truths.push((stamp_ns, v));
                a.measure_stop();
            }
            if v.abs() < 1e-3 {
                a.at_rest = true;
            }
            // driving again: after a stop, once the node is back
            let stopped = a.report.commands_stopped || a.spec.node == "bridge";
            if stopped
                && a.resumed_at.is_some()
                && a.report.moving_again_s.is_none()
                && v.abs() > 0.05
                && (a.at_rest || a.spec.node == "bridge")
            {
                a.report.moving_again_s = a.injected.map(|t| t.elapsed().as_secs_f64());
            }
        }
    }

    /// Watches the command stream and checks shared memory when due; call once per loop.
    pub fn tick(&mut self, now_ns: u64) {
        for a in self.active.iter_mut().filter(|a| a.measuring()) {
            if a.stopped_after_ns.is_none() && a.last_cmd_ns > 0 && now_ns > a.last_cmd_ns + self.cmd_timeout_ns + 50_000_000 {
                a.stopped_after_ns = Some(a.last_cmd_ns);
                a.report.commands_stopped = true;
                a.measure_stop();
            }
            if !a.shm_checked && a.resumed_at.is_some_and(|t| t.elapsed() >= Duration::from_secs(1)) {
                a.shm_checked = true;
                a.report.stale_shm = stale_shm(&a.shm).iter().map(|p| p.display().to_string()).collect();
            }
        }
    }

    /// Every fault injected so far is measured to its end (the node resumed and its shared
    /// memory was checked; a hang was detected).
    pub fn settled(&self) -> bool {
        self.active
            .iter()
            .all(|a| a.injected.is_none() || (a.shm_checked && (a.spec.kind == FaultKind::Kill || a.report.detected_s.is_some())))
    }

    /// The reports, in the order given.
    pub fn reports(&self) -> Vec<FaultReport> {
        self.active.iter().map(|a| a.report.clone()).collect()
    }

    /// Every shared-memory file the hit processes had mapped.
    pub fn shm_files(&self) -> Vec<PathBuf> {
        let mut all: Vec<PathBuf> = self.active.iter().flat_map(|a| a.shm.iter().cloned()).collect();
        all.sort();
        all.dedup();
        all
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_options_parse_and_name_the_option() {
        assert_eq!(
            FaultSpec::parse(FaultKind::Kill, "planning@4.5").unwrap(),
            FaultSpec { node: "planning".into(), kind: FaultKind::Kill, at: 4.5 }
        );
        assert!(FaultSpec::parse(FaultKind::Hang, "tracking").unwrap_err().to_string().contains("--hang"));
        assert!(FaultSpec::parse(FaultKind::Kill, "@3").is_err());
        assert!(FaultSpec::parse(FaultKind::Kill, "bridge@-1").is_err());
        assert!(FaultSpec::parse(FaultKind::Kill, "bridge@soon").unwrap_err().to_string().contains("soon"));
    }
}
