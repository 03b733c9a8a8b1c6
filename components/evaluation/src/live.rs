//! A running graph on the office scene for the bus benchmarks (`bench-load`, `bench-link`): its
//! robot drives to the goal and back, again and again, while its drive commands are collected.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use merlin_bus::node::Stamper;
use merlin_bus::{Node, NodeArgs};
use merlin_interfaces::{DriveCommand, Frame, Goal, Heartbeat, Pose2, Status, TrackingStatus, topics};
use merlin_launch::{Event, Graph, Restart, Supervisor};

/// Where [`office_graph`] writes the office scene in `dir`.
pub fn office_file(dir: &Path) -> PathBuf {
    dir.join("office.json")
}

/// The shipped graph (`config/graph.toml`) on prefix `prefix` with the office scene written into
/// `dir` as world and map, without the gateway, the localisation started at the scene's start,
/// no node restarted (a benchmark reports a crash).
pub fn office_graph(dir: &Path, prefix: &str) -> Result<Graph> {
    let office = office_file(dir);
    std::fs::write(&office, merlin_presets::OFFICE_SCENE).map_err(|e| anyhow!("{}: {e}", office.display()))?;
    let o = office.display().to_string();
    let mut g = Graph::shipped()?;
    g.graph.prefix = prefix.to_string();
    g.remove("gateway");
    g.node_mut("bridge")?.set("--world", &o);
    g.node_mut("mapping")?.set("--map", &o);
    // the localisation starts where the rover does (the scene's start), not globally
    let scene =
        merlin_maps::load(&office, merlin_maps::LoadOptions::default())?.scene.ok_or_else(|| anyhow!("the office scene has no start"))?;
    g.node_mut("localisation")?.set("--initial-pose", format!("{},{},{}", scene.start.x, scene.start.y, scene.start.theta));
    for n in &mut g.nodes {
        n.restart = Restart::Never;
    }
    Ok(g)
}

/// A running graph on the office scene whose robot drives to the goal and back to the start,
/// again and again, while its drive commands are collected.
pub struct Live {
    /// The supervisor of the graph's processes.
    pub sup: Supervisor,
    /// The nodes' names.
    pub names: Vec<String>,
    /// Goals reached so far.
    pub reached: u32,
    watcher: Node,
    heartbeats: merlin_bus::Sub<Heartbeat>,
    statuses: merlin_bus::Sub<Status>,
    drives: merlin_bus::Sub<DriveCommand>,
    goals: merlin_bus::Pub<Goal>,
    goal_stamp: Stamper,
    logs: std::path::PathBuf,
    started: bool,
}

impl Live {
    /// Starts `graph` (logs under `dir/logs`) and waits for every heartbeat; its nodes get a
    /// minute to write out when it stops (the recorder).
    pub fn start(mut graph: Graph, dir: &Path, watcher_name: &str) -> Result<Self> {
        graph.graph.stop_timeout = 60.0;
        graph.validate()?;
        let names = graph.names();
        let watcher = Node::start(watcher_name, &NodeArgs::local(&graph.graph.prefix, &graph.graph.robot))?;
        let mut live = Self {
            heartbeats: watcher.bus.subscriber(&topics::HEARTBEAT)?,
            statuses: watcher.bus.subscriber(&topics::STATUS)?,
            drives: watcher.bus.subscriber(&topics::DRIVE)?,
            goals: watcher.bus.publisher(&topics::GOAL)?,
            sup: Supervisor::start(graph, "robot", &dir.join("logs"))?.0,
            watcher,
            names,
            reached: 0,
            goal_stamp: Stamper::default(),
            logs: dir.join("logs"),
            started: false,
        };
        let mut up: Vec<String> = Vec::new();
        let t_up = Instant::now();
        while !live.names.iter().all(|n| up.contains(n)) {
            if t_up.elapsed() > Duration::from_secs(60) {
                return Err(anyhow!("nodes up after 60 s: {up:?} of {:?} (logs in {})", live.names, live.logs.display()));
            }
            for hb in live.heartbeats.drain().0 {
                live.sup.heartbeat(hb.pid);
                if !up.contains(&hb.node.to_string()) {
                    up.push(hb.node.to_string());
                }
            }
            live.check()?;
            live.watcher.tick();
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(live)
    }

    fn check(&mut self) -> Result<()> {
        let events = self.sup.poll();
        match events.iter().find(|e| !matches!(e, Event::Started { .. } | Event::Stalled { .. })) {
            Some(e) => Err(anyhow!("a node failed: {e:?} (logs in {})", self.logs.display())),
            None => Ok(()),
        }
    }

    fn send_goal(&mut self) -> Result<()> {
        let ends = [Pose2 { x: 11.2, y: 15.2, theta: 0.0 }, Pose2 { x: 1.5, y: 2.2, theta: 0.0 }];
        let g = Goal {
            header: self.goal_stamp.next(Frame::Map),
            pose: ends[self.reached as usize % 2],
            pos_tol: 0.5,
            yaw_tol: 0.785,
            heading_free: false,
        };
        Ok(self.goals.publish(&g)?)
    }

    /// Drives on for `seconds`; returns the stamps of the drive commands sent meanwhile [ns].
    pub fn drive_for(&mut self, seconds: f64) -> Result<Vec<u64>> {
        if !self.started {
            self.started = true;
            self.send_goal()?;
        }
        let mut stamps = Vec::new();
        let t0 = Instant::now();
        while t0.elapsed().as_secs_f64() < seconds {
            self.watcher.tick();
            self.goals.serve()?;
            for hb in self.heartbeats.drain().0 {
                self.sup.heartbeat(hb.pid);
            }
            self.check()?;
            for st in self.statuses.drain().0 {
                if st.is(TrackingStatus::Reached) {
                    self.reached += 1;
                    self.send_goal()?;
                }
            }
            stamps.extend(self.drives.drain().0.iter().map(|d| d.header.stamp_ns));
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(stamps)
    }
}

/// Period jitter |T - 20 ms| of the tracking loop [ms], sorted, from its drive command stamps.
pub fn jitter_ms(stamps: &mut [u64]) -> Vec<f64> {
    stamps.sort_unstable();
    let mut j: Vec<f64> = stamps.windows(2).map(|w| ((w[1] - w[0]) as f64 - 20e6).abs() / 1e6).collect();
    j.sort_by(f64::total_cmp);
    j
}
