//! `merlin convert FILE.mcap --ros2`: a merlin recording (JSON messages) rewritten as ROS 2
//! writes its bags in MCAP: profile `ros2`, `ros2msg` schemas, `cdr` messages on the ROS topics
//! of the translation table (`crate::translate`), so `ros2 bag info`, Foxglove's ROS panels and
//! `rosbags` read it. Each message keeps its log time; its publish time is its header stamp.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use anyhow::{Context, Result, anyhow};
use merlin_bus::any::AnyMessage;
use merlin_recorder::file::Recording;

use crate::translate::{RosOut, Translator, qos_of, ros_topics};

/// A channel's `offered_qos_profiles`, as rosbag2 (Jazzy) writes it, so `ros2 bag play` offers
/// each topic as it was published (a latched `/map` stays latched). Durations: infinite.
fn offered_qos(topic: &str) -> String {
    let q = qos_of(topic);
    let inf = "\n    sec: 2147483647\n    nsec: 4294967295";
    format!(
        "- history: 1\n  depth: {}\n  reliability: {}\n  durability: {}\n  deadline:{inf}\n  lifespan:{inf}\n  liveliness: 1\n  liveliness_lease_duration:{inf}\n  avoid_ros_namespace_conventions: false",
        q.depth,
        if q.reliable { 1 } else { 2 },
        if q.latched { 1 } else { 2 },
    )
}

/// What a conversion wrote.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Converted {
    /// Messages per ROS topic.
    pub messages: BTreeMap<String, u64>,
    /// merlin messages with no ROS counterpart (truth, drive commands, ...), per merlin topic.
    pub not_converted: BTreeMap<String, u64>,
    /// Map updates that could not be placed on a map (before any map, or off its cells).
    pub updates_dropped: u64,
}

/// The ROS messages of one recorded merlin message.
fn translate(tr: &mut Translator, topic: &str, m: &AnyMessage) -> Option<Result<Vec<RosOut>, String>> {
    use merlin_interfaces::topics as t;
    Some(Ok(match m {
        AnyMessage::Grid(g) if topic == t::MAP.name => vec![tr.map_msg(&g.info, &g.cells)],
        AnyMessage::Grid(g) if topic == t::MAP_UPDATE.name => return Some(tr.map_update(&g.info, &g.cells).map(|u| vec![u])),
        AnyMessage::Trajectory(x) => vec![tr.plan(&merlin_interfaces::TrajectoryRef { info: &x.info, points: &x.points })],
        AnyMessage::VehicleState(s) if topic == t::ODOM.name => tr.odom(s).to_vec(),
        AnyMessage::PoseEstimate(e) if topic == t::POSE.name => tr.pose(e).to_vec(),
        AnyMessage::Scan(s) => vec![tr.scan(&merlin_interfaces::ScanRef { info: &s.info, ranges: &s.ranges })],
        AnyMessage::ParticleCloud(c) => vec![tr.particles(&merlin_interfaces::ParticleCloudRef { info: &c.info, particles: &c.particles })],
        AnyMessage::Status(s) => vec![tr.statuses(std::slice::from_ref(s))],
        AnyMessage::Goal(g) => vec![tr.goal(g)],
        _ => return None,
    }))
}

/// Converts the merlin recording `input` into the ROS 2 MCAP file `output` (wheelbase [m] for
/// odometry's yaw rate).
pub fn convert(input: &Path, output: &Path, wheelbase: f64) -> Result<Converted> {
    let rec = Recording::open(input)?;
    let robot_id = rec.metadata.get("robot_id").cloned().unwrap_or_else(|| "merlin".into());
    let mut tr = Translator::new(wheelbase, &robot_id);
    let file = File::create(output).with_context(|| format!("{}: cannot create", output.display()))?;
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .library(format!("merlin {}", env!("CARGO_PKG_VERSION")))
        .compression(Some(mcap::Compression::Zstd))
        .create(BufWriter::new(file))
        .map_err(|e| anyhow!("{}: {e}", output.display()))?;
    let mut channels = BTreeMap::new();
    for (topic, type_name, schema) in ros_topics() {
        let schema_id = w.add_schema(&type_name, "ros2msg", schema.as_bytes()).map_err(|e| anyhow!("{}: {e}", output.display()))?;
        let meta = BTreeMap::from([("offered_qos_profiles".to_string(), offered_qos(topic))]);
        let id = w.add_channel(schema_id, topic, "cdr", &meta).map_err(|e| anyhow!("{}: {e}", output.display()))?;
        channels.insert(topic, (id, 0u32));
    }
    let mut report = Converted::default();
    let first = rec.messages.first().map_or(0, |r| r.log_time_ns);
    let mut pending = vec![(first, tr.tf_static(first))];
    for r in &rec.messages {
        match translate(&mut tr, r.topic.name, &r.message) {
            None => *report.not_converted.entry(r.topic.name.to_string()).or_default() += 1,
            Some(Err(_)) => report.updates_dropped += 1,
            Some(Ok(out)) => pending.extend(out.into_iter().map(|m| (r.log_time_ns, m))),
        }
        for (log_time, m) in pending.drain(..) {
            let (id, seq) = channels.get_mut(m.topic()).expect("every RosOut topic has a channel");
            *seq += 1;
            let data = m.cdr().map_err(|e| anyhow!("{}: {} message {seq}: {e}", input.display(), m.topic()))?;
            let header =
                mcap::records::MessageHeader { channel_id: *id, sequence: *seq, log_time, publish_time: r.message.header().stamp_ns };
            w.write_to_known_channel(&header, &data).map_err(|e| anyhow!("{}: {e}", output.display()))?;
            *report.messages.entry(m.topic().to_string()).or_default() += 1;
        }
    }
    w.finish().map_err(|e| anyhow!("{}: {e}", output.display()))?;
    Ok(report)
}
