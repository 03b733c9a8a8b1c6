//! The process graph, described once as data (`config/graph.toml`, compiled in as
//! [`Graph::shipped`]): per node its binary, arguments, the topics it reads and writes, host role
//! and restart policy. `merlin launch` runs a file as it is; `merlin run` and the benchmarks start
//! from the shipped graph and override what they change ([`NodeSpec::set`] and friends). Every
//! graph is checked when it is loaded or built: numbers, unique names, and its wiring against the
//! topic registry ([`crate::wiring`]). Errors name the file and the field.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use serde::Deserialize;

/// When a node that exited is started again.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Restart {
    /// Never.
    Never,
    /// When it exited with a failure or was killed by a signal.
    OnFailure,
    /// Whenever it exited.
    Always,
}

/// One node of the graph.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeSpec {
    /// Its name (unique in the graph).
    pub name: String,
    /// The program: a merlin binary (found beside `merlin`) or a path.
    pub binary: String,
    /// Its arguments; `--prefix` and `--robot-id` are added from the graph.
    #[serde(default)]
    pub args: Vec<String>,
    /// The topics it reads, each with its payload type (`{ drive = "DriveCommand" }`); `"*"`:
    /// every topic (an observer). Status and heartbeat are every node's and not listed.
    #[serde(default)]
    pub inputs: BTreeMap<String, String>,
    /// The topics it publishes, each with its payload type.
    #[serde(default)]
    pub outputs: BTreeMap<String, String>,
    /// The host role it runs on (`robot`, `remote`, ...).
    #[serde(default = "robot_role")]
    pub host: String,
    /// The restart policy.
    #[serde(default = "on_failure")]
    pub restart: Restart,
    /// Restarts before the node is given up.
    #[serde(default = "five")]
    pub max_restarts: u32,
    /// First restart delay [s], doubled per restart up to 8 s.
    #[serde(default = "half")]
    pub backoff: f64,
    /// A node silent this long [s] (no heartbeat from its process) is hung: the supervisor says
    /// so, kills it and restarts it by its policy. 0: not watched.
    #[serde(default = "two")]
    pub heartbeat_timeout: f64,
    /// The time [s] a started process has for its first heartbeat (loading maps, opening a
    /// Zenoh session) before it counts as hung.
    #[serde(default = "thirty")]
    pub startup_timeout: f64,
    /// A process that ran this long [s] before it ended was stable: the restart count starts
    /// again ([`crate::policy`]).
    #[serde(default = "thirty")]
    pub stable_after: f64,
}

impl NodeSpec {
    /// A node on the robot with the default timing: 5 restarts, 0.2 s backoff, a 2 s heartbeat
    /// timeout, 30 s to start, stable after 30 s.
    pub fn new(name: &str, binary: &str, args: Vec<String>, restart: Restart) -> Self {
        Self {
            name: name.into(),
            binary: binary.into(),
            args,
            inputs: BTreeMap::new(),
            outputs: BTreeMap::new(),
            host: robot_role(),
            restart,
            max_restarts: 5,
            backoff: 0.2,
            heartbeat_timeout: 2.0,
            startup_timeout: 30.0,
            stable_after: 30.0,
        }
    }

    /// Sets option `flag` to `value`: the value after the first `flag` is replaced, or both are
    /// appended.
    pub fn set(&mut self, flag: &str, value: impl ToString) -> &mut Self {
        match self.args.iter().position(|a| a == flag) {
            Some(i) if i + 1 < self.args.len() => self.args[i + 1] = value.to_string(),
            _ => self.args.extend([flag.to_string(), value.to_string()]),
        }
        self
    }

    /// Adds option `flag` with `value` again (a repeatable option).
    pub fn push(&mut self, flag: &str, value: impl ToString) -> &mut Self {
        self.args.extend([flag.to_string(), value.to_string()]);
        self
    }

    /// Adds the switch `flag` unless it is there.
    pub fn switch(&mut self, flag: &str) -> &mut Self {
        if !self.args.iter().any(|a| a == flag) {
            self.args.push(flag.to_string());
        }
        self
    }

    /// Reads every topic (an observer).
    fn observing(mut self) -> Self {
        self.inputs.insert("*".into(), "*".into());
        self
    }
}

/// The observing nodes a run or launch adds: `viz` (arguments `viz`, from the viewer's sink
/// options) when a Rerun sink is asked for, `recorder` with `record`; both first, so they see
/// everything. `recording_id` is shared by every Rerun writer of the run unless `viz` names
/// one; `meta_files` (KEY=PATH) go into the recording's metadata.
pub fn observers(viz: Option<&[String]>, record: Option<&Path>, recording_id: &str, meta_files: &[String]) -> Vec<NodeSpec> {
    let mut nodes = Vec::new();
    if let Some(file) = record {
        let mut args = vec![file.display().to_string()];
        for m in meta_files {
            args.extend(["--meta-file".to_string(), m.clone()]);
        }
        // never restarted: a new recorder would start the file again
        // observers get 5 s of silence: a recorder writing out, a viewer sink catching up
        nodes.push(NodeSpec { heartbeat_timeout: 5.0, ..NodeSpec::new("recorder", "merlin-record", args, Restart::Never) }.observing());
    }
    if let Some(viz) = viz {
        let mut args = viz.to_vec();
        if !args.iter().any(|a| a == "--recording-id") {
            args.extend(["--recording-id".to_string(), recording_id.to_string()]);
        }
        nodes.push(NodeSpec { heartbeat_timeout: 5.0, ..NodeSpec::new("viz", "merlin-viz", args, Restart::OnFailure) }.observing());
    }
    nodes
}

fn robot_role() -> String {
    "robot".into()
}
fn on_failure() -> Restart {
    Restart::OnFailure
}
fn five() -> u32 {
    5
}
fn half() -> f64 {
    0.5
}

/// The graph's own settings.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraphSettings {
    /// iceoryx2 service prefix.
    pub prefix: String,
    /// Robot id.
    pub robot: String,
    /// Seconds between SIGTERM and SIGKILL when stopping.
    #[serde(default = "two")]
    pub stop_timeout: f64,
}

fn two() -> f64 {
    2.0
}
fn thirty() -> f64 {
    30.0
}

/// A process graph.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Graph {
    /// The settings.
    pub graph: GraphSettings,
    /// The nodes.
    #[serde(rename = "node")]
    pub nodes: Vec<NodeSpec>,
}

impl Graph {
    /// Reads and checks a graph file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
        Self::parse(&path.display().to_string(), &text)
    }

    /// Parses and checks the graph `text` (named `name` in errors).
    pub fn parse(name: &str, text: &str) -> Result<Self> {
        let g: Graph = toml::from_str(text).map_err(|e| anyhow!("{name}: {e}"))?;
        g.validate().map_err(|e| anyhow!("{name}: {e}"))?;
        Ok(g)
    }

    /// The shipped graph (`config/graph.toml`, compiled in): the rover with the simulated bridge
    /// on the office scene, and the gateway. (The tests check that it loads.)
    pub fn shipped() -> Result<Self> {
        let (name, text) = merlin_presets::GRAPH;
        Self::parse(name, text)
    }

    /// Node `name`, to override.
    pub fn node_mut(&mut self, name: &str) -> Result<&mut NodeSpec> {
        let i = self.nodes.iter().position(|n| n.name == name);
        let i = i.ok_or_else(|| anyhow!("no node {name:?} in the graph (nodes: {})", self.names().join(", ")))?;
        Ok(&mut self.nodes[i])
    }

    /// Leaves node `name` out (no error when it is not there).
    pub fn remove(&mut self, name: &str) {
        self.nodes.retain(|n| n.name != name);
    }

    /// The nodes' names, in order.
    pub fn names(&self) -> Vec<String> {
        self.nodes.iter().map(|n| n.name.clone()).collect()
    }

    /// Unique names, usable numbers, and wiring that matches the topic registry.
    pub fn validate(&self) -> Result<()> {
        if !(self.graph.stop_timeout.is_finite() && self.graph.stop_timeout > 0.0) {
            bail!("graph.stop_timeout: must be > 0, got {}", self.graph.stop_timeout);
        }
        if self.nodes.is_empty() {
            bail!("node: the graph has no node");
        }
        merlin_interfaces::check_robot_id(&self.graph.robot).map_err(|e| anyhow!("graph.robot: {e}"))?;
        for (i, n) in self.nodes.iter().enumerate() {
            if n.name.is_empty() || self.nodes[..i].iter().any(|m| m.name == n.name) {
                bail!("node[{i}].name: {:?} is empty or used twice", n.name);
            }
            if !(n.backoff.is_finite() && n.backoff >= 0.0) {
                bail!("node[{i}].backoff: must be >= 0, got {}", n.backoff);
            }
            if !(n.heartbeat_timeout.is_finite() && n.heartbeat_timeout >= 0.0) {
                bail!("node[{i}].heartbeat_timeout: must be >= 0 (0: not watched), got {}", n.heartbeat_timeout);
            }
            if n.heartbeat_timeout > 0.0 && n.heartbeat_timeout < 0.3 {
                bail!("node[{i}].heartbeat_timeout: {} s is shorter than three heartbeats (0.1 s each)", n.heartbeat_timeout);
            }
            if !(n.startup_timeout.is_finite() && n.startup_timeout > 0.0) {
                bail!("node[{i}].startup_timeout: must be > 0, got {}", n.startup_timeout);
            }
            if !(n.stable_after.is_finite() && n.stable_after > 0.0) {
                bail!("node[{i}].stable_after: must be > 0, got {}", n.stable_after);
            }
        }
        crate::wiring::check(&self.nodes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_graph_loads_and_errors_name_the_field() {
        let g = Graph::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/graph.toml")).unwrap();
        assert!(g.nodes.iter().any(|n| n.name == "tracking" && n.restart == Restart::Always));
        let bad: Result<Graph, _> = toml::from_str("[graph]\nprefix='a'\nrobot='b'\n[[node]]\nname='x'\nbinary='y'\nrestart='sometimes'\n");
        assert!(bad.unwrap_err().to_string().contains("restart"));
        let g: Graph =
            toml::from_str("[graph]\nprefix='a'\nrobot='b'\n[[node]]\nname='x'\nbinary='y'\n[[node]]\nname='x'\nbinary='z'\n").unwrap();
        assert!(g.validate().unwrap_err().to_string().contains("node[1].name"));
        let g: Graph = toml::from_str("[graph]\nprefix='a'\nrobot='b'\n[[node]]\nname='x'\nbinary='y'\nheartbeat_timeout=0.1\n").unwrap();
        assert!(g.validate().unwrap_err().to_string().contains("node[0].heartbeat_timeout"));
        let g: Graph = toml::from_str("[graph]\nprefix='a'\nrobot='b/*'\n[[node]]\nname='x'\nbinary='y'\n").unwrap();
        assert!(g.validate().unwrap_err().to_string().contains("graph.robot: robot id \"b/*\""));
    }
}
