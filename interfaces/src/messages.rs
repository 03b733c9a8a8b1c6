//! The messages. Fixed-size ones are plain `#[repr(C)]` structs; variable-size ones are a header
//! plus a slice of elements.

use iceoryx2::prelude::ZeroCopySend;
use iceoryx2_bb_container::string::static_string::StaticString;
use serde::{Deserialize, Serialize};

/// A node's name, as carried in status and heartbeat messages (at most 31 ASCII bytes).
pub type NodeName = StaticString<31>;

/// A human-readable reason (at most 159 ASCII bytes).
pub type Reason = StaticString<159>;

/// The REP-105 frame a message is expressed in.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ZeroCopySend, Default)]
#[serde(rename_all = "snake_case")]
pub enum Frame {
    /// The world-fixed map frame.
    #[default]
    Map = 0,
    /// The continuous odometry frame.
    Odom = 1,
    /// The robot's body frame: origin at the rear-axle midpoint, x forward, y left.
    BaseLink = 2,
}

/// Common to every message.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend, Default)]
pub struct Header {
    /// Time of the data [ns] on the robot's clock.
    pub stamp_ns: u64,
    /// Sequence number per publisher, +1 per message, so that a gap is visible.
    pub seq: u64,
    /// Frame of the data.
    pub frame: Frame,
}

/// A pose in the plane.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend, Default)]
pub struct Pose2 {
    /// x [m].
    pub x: f64,
    /// y [m].
    pub y: f64,
    /// Heading [rad], counter-clockwise from +x.
    pub theta: f64,
}

/// Vehicle state, as odometry: pose, speed and steering angle.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend, Default)]
pub struct VehicleState {
    /// Stamp, sequence, frame (`odom` for wheel odometry, `map` for a localised pose).
    pub header: Header,
    /// Pose of `base_link`.
    pub pose: Pose2,
    /// Speed along x of `base_link` [m/s] (negative: reverse).
    pub v: f64,
    /// Steering angle [rad] (positive: left).
    pub phi: f64,
}

/// A pose estimate with its uncertainty, as ROS's `PoseWithCovarianceStamped`: the localisation's
/// output on `pose`, and an operator's initial pose on `initial_pose`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend, Default)]
pub struct PoseEstimate {
    /// Stamp (of the scan it comes from), sequence, frame (`map`).
    pub header: Header,
    /// Pose of `base_link`.
    pub pose: Pose2,
    /// Covariance of (x, y, θ), row-major [m², m·rad, rad²] (all zero on an initial pose: the
    /// localisation's defaults).
    pub covariance: [f64; 9],
    /// The map → odom correction at the stamp: `pose` = `map_to_odom` ∘ the odometry pose.
    pub map_to_odom: Pose2,
    /// Particles behind the estimate (0 on an initial pose).
    pub particles: u32,
}

/// The fixed part of a sample of the localisation's particles; its [`Particle`]s follow as a
/// slice.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend, Default)]
pub struct ParticlesHeader {
    /// Stamp (of the scan of the update), sequence, frame (`map`).
    pub header: Header,
    /// Particles the filter holds; more than the slice lists when it was thinned.
    pub total: u32,
}

/// One particle: a pose of `base_link` in `map` and its weight.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend, Default)]
pub struct Particle {
    /// Position [m].
    pub x: f32,
    /// Position [m].
    pub y: f32,
    /// Heading [rad].
    pub theta: f32,
    /// Weight, the listed particles' summing to 1.
    pub weight: f32,
}

/// A sample of the localisation's particles, for the network and recordings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParticleCloud {
    /// The fixed part.
    pub info: ParticlesHeader,
    /// The particles.
    pub particles: Vec<Particle>,
}

/// A goal: a pose and the tolerances of the goal region.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend, Default)]
pub struct Goal {
    /// Stamp, sequence, frame (`map`).
    pub header: Header,
    /// The goal pose.
    pub pose: Pose2,
    /// Position tolerance [m].
    pub pos_tol: f64,
    /// Heading tolerance [rad]; ignored when `heading_free`.
    pub yaw_tol: f64,
    /// Whether any heading will do.
    pub heading_free: bool,
}

/// A drive command, as MERLIN's R_CR control space takes it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend, Default)]
pub struct DriveCommand {
    /// Stamp, sequence, frame (`base_link`).
    pub header: Header,
    /// Speed [m/s] (negative: reverse).
    pub speed: f64,
    /// Steering angle [rad] (positive: left).
    pub steer: f64,
}

/// Severity of a status.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ZeroCopySend, Default)]
#[serde(rename_all = "snake_case")]
pub enum Level {
    /// All is well.
    #[default]
    Ok = 0,
    /// Degraded, still working.
    Warn = 1,
    /// Not working.
    Error = 2,
}

/// What a node reports about itself: planner, tracker and bridge status.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend)]
pub struct Status {
    /// Stamp, sequence, frame.
    pub header: Header,
    /// The reporting node.
    pub node: NodeName,
    /// Severity.
    pub level: Level,
    /// A node-specific state code (documented by each node).
    pub code: u32,
    /// Why, for a person.
    pub reason: Reason,
}

/// An emergency stop: engaged by anyone (`merlin estop`, the operator's gateway, the tracker's
/// own safety check), latched by the bridge until a release, which must give a reason. The
/// topic keeps the last one, so a restarted bridge comes up as it was left.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend)]
pub struct EStop {
    /// Stamp, sequence, frame (`base_link`).
    pub header: Header,
    /// `true`: stop now and stay stopped; `false`: release the latch.
    pub engaged: bool,
    /// Who sent it (`estop`, `gateway`, `tracking`, ...).
    pub source: NodeName,
    /// Why, for a person (required).
    pub reason: Reason,
}

/// A node's sign of life, published at a fixed rate.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend)]
pub struct Heartbeat {
    /// Stamp, sequence, frame.
    pub header: Header,
    /// The node.
    pub node: NodeName,
    /// Its process id.
    pub pid: u32,
}

/// The fixed part of an occupancy grid; the cells follow as an `[i8]` slice, row-major from the
/// bottom row, ROS values: 0 free ... 100 occupied, -1 unknown.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend, Default)]
pub struct GridHeader {
    /// Stamp, sequence, frame (`map`).
    pub header: Header,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Cell edge [m].
    pub resolution: f64,
    /// Pose of the lower-left corner of cell (0, 0).
    pub origin: Pose2,
}

/// One timed state of a trajectory, with the control that leads on from it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend, Default)]
pub struct TrajectoryPoint {
    /// Time since the trajectory's start [s].
    pub t: f64,
    /// x [m].
    pub x: f64,
    /// y [m].
    pub y: f64,
    /// Heading [rad].
    pub theta: f64,
    /// Steering angle [rad].
    pub phi: f64,
    /// Speed commanded from here [m/s].
    pub v: f64,
    /// Steering rate commanded from here [rad/s].
    pub vs: f64,
    /// Whether the driving direction reverses at this point.
    pub cusp: bool,
}

/// The fixed part of a trajectory; its [`TrajectoryPoint`]s follow as a slice.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend, Default)]
pub struct TrajectoryHeader {
    /// Stamp, sequence, frame (`map`).
    pub header: Header,
    /// Identifies the plan (a replan gets a new id).
    pub plan_id: u64,
    /// The goal it leads to.
    pub goal: Pose2,
    /// The seed it was planned with.
    pub seed: u64,
    /// Stand still where you are: the planner is replanning. A hold has no points, and a
    /// trajectory without points is a hold or invalid.
    #[serde(default)]
    pub hold: bool,
    /// A recovery manoeuvre (backing up, turning), not a way to the goal: its end is where the
    /// planner searches again from.
    #[serde(default)]
    pub recovery: bool,
}

/// The fixed part of a range scan; the ranges [m] follow as an `[f32]` slice (infinite: no return).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend, Default)]
pub struct ScanHeader {
    /// Stamp, sequence, frame (`base_link`).
    pub header: Header,
    /// Angle of the first beam [rad].
    pub angle_min: f32,
    /// Angle between beams [rad].
    pub angle_increment: f32,
    /// Shortest valid range [m].
    pub range_min: f32,
    /// Longest valid range [m].
    pub range_max: f32,
}

/// An occupancy grid with its cells, for the network and recordings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Grid {
    /// The fixed part.
    pub info: GridHeader,
    /// `width * height` cells (one byte string in binary encodings, numbers in JSON).
    #[serde(with = "cells_serde")]
    pub cells: Vec<i8>,
}

/// What the tracker is doing, as [`TrackingState::phase`] carries it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ZeroCopySend, Default)]
#[serde(rename_all = "snake_case")]
pub enum TrackingPhase {
    /// No trajectory yet.
    #[default]
    Idle = 0,
    /// Stage 1: following the trajectory with feedback.
    Following = 1,
    /// Stage 2: driving a correction manoeuvre back onto the trajectory.
    Correcting = 2,
    /// Stage 3: stopped, a replan asked for.
    Replanning = 3,
    /// Stopped on an empty trajectory (the planner replans on its own).
    Holding = 4,
    /// Stopped at the end of the trajectory.
    Reached = 5,
}

/// Why the tracker asks for a new trajectory (stage 3).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ZeroCopySend, Default)]
#[serde(rename_all = "snake_case")]
pub enum ReplanReason {
    /// It deviated, and no collision-free manoeuvre leads back onto the trajectory.
    #[default]
    NoManoeuvre = 0,
    /// It left the correction manoeuvre it was driving.
    LeftManoeuvre = 1,
    /// It deviated again after as many manoeuvres as one trajectory may take.
    DeviatedAgain = 2,
    /// It was told to drive and did not move (a wheel blocked by something neither the map nor
    /// the range sensor holds).
    Stuck = 3,
    /// The range sensor has shown something on the way for a while (the tracker's scan guard).
    Blocked = 4,
}

/// The tracker's request for a new trajectory from where the robot stands (stopped).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend, Default)]
pub struct ReplanRequest {
    /// Stamp (when asked: the planner plans from the first standing state at or after it),
    /// sequence, frame (`map`).
    pub header: Header,
    /// Where it stands.
    pub pose: Pose2,
    /// Its steering angle [rad].
    pub phi: f64,
    /// The trajectory it gives up.
    pub plan_id: u64,
    /// Why.
    pub reason: ReplanReason,
    /// 1 for the first request, 2, 3, ... for each repetition while no trajectory came.
    pub attempt: u32,
}

/// A request to mapping to forget the obstacles it found within `radius` of (x, y): a recovery
/// of the planning node when no plan is found (a finding may be a person since gone, or noise).
/// The loaded map is never cleared.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend, Default)]
pub struct ClearRequest {
    /// Stamp, sequence, frame (`map`).
    pub header: Header,
    /// Centre x [m].
    pub x: f64,
    /// Centre y [m].
    pub y: f64,
    /// Radius [m].
    pub radius: f64,
}

/// The tracker's stage and errors, every control cycle (so Rerun and recordings show them).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend, Default)]
pub struct TrackingState {
    /// Stamp (when the cycle ran), sequence, frame (`map`).
    pub header: Header,
    /// The trajectory followed (0: none yet).
    pub plan_id: u64,
    /// What the tracker is doing.
    pub phase: TrackingPhase,
    /// Stage of the position correction: 1, 2 or 3 (0: not tracking).
    pub stage: u8,
    /// Cross-track error, left positive [m] (against the manoeuvre while correcting).
    pub cross_track: f64,
    /// Heading error [rad].
    pub heading: f64,
    /// Along-track error: distance the speed profile asked for minus distance driven [m].
    pub along: f64,
    /// Index of the reference point on the trajectory.
    pub index: u32,
    /// Correction manoeuvres started since the tracker started.
    pub corrections: u32,
    /// Replans asked for since the tracker started.
    pub replans: u32,
}

/// A trajectory with its points, for the network and recordings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// The fixed part.
    pub info: TrajectoryHeader,
    /// The points, at most one integration step apart.
    pub points: Vec<TrajectoryPoint>,
}

/// A range scan with its ranges, for the network and recordings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scan {
    /// The fixed part.
    pub info: ScanHeader,
    /// The ranges [m] (infinite: no return; `null` in JSON, which has no infinity).
    #[serde(with = "ranges_serde")]
    pub ranges: Vec<f32>,
}

/// The fixed part of a planner's search tree; its [`TreeEdge`]s follow as a slice.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend, Default)]
pub struct PlanTreeHeader {
    /// Stamp, sequence, frame (`map`).
    pub header: Header,
    /// The plan the tree belongs to ([`TrajectoryHeader::plan_id`]).
    pub plan_id: u64,
    /// Iterations the search ran.
    pub iterations: u64,
    /// Edges the tree had; more than the slice holds when it was cut to its capacity.
    pub edges_total: u64,
    /// Whether each edge carries the random sample it was grown toward (debug level `samples`).
    pub with_samples: bool,
}

/// Points along one edge of the search tree, parent first.
pub const TREE_EDGE_POINTS: usize = 5;

/// One edge of the search tree, as a short polyline along the driven curve.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ZeroCopySend, Default)]
pub struct TreeEdge {
    /// The search iteration that added it (the `plan_iter` timeline).
    pub iteration: u32,
    /// (x, y) [m] along the edge, from the parent to the child.
    pub points: [[f32; 2]; TREE_EDGE_POINTS],
    /// The sample (x [m], y [m], heading [rad]) the edge was grown toward; zero unless the header
    /// says `with_samples`.
    pub sample: [f32; 3],
}

/// A search tree with its edges, for the network and recordings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanTree {
    /// The fixed part.
    pub info: PlanTreeHeader,
    /// The edges, in the order the search added them.
    pub edges: Vec<TreeEdge>,
}

/// Grid cells: a byte string in binary formats (CBOR: one length and the megabyte as it is,
/// instead of a million one-byte integers), signed numbers in human-readable ones (JSON).
/// A [`Grid`] read in place (its cells in the bus's shared memory), encoded exactly as the owned
/// one: what a forwarder encodes without copying the cells first.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct GridRef<'a> {
    /// The fixed part.
    pub info: &'a GridHeader,
    /// The cells.
    #[serde(serialize_with = "cells_serde::serialize")]
    pub cells: &'a [i8],
}

/// A [`Trajectory`] read in place, encoded as the owned one.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TrajectoryRef<'a> {
    /// The fixed part.
    pub info: &'a TrajectoryHeader,
    /// The points.
    pub points: &'a [TrajectoryPoint],
}

/// A [`Scan`] read in place, encoded as the owned one.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ScanRef<'a> {
    /// The fixed part.
    pub info: &'a ScanHeader,
    /// The ranges.
    #[serde(serialize_with = "ranges_serde::serialize")]
    pub ranges: &'a [f32],
}

/// A [`ParticleCloud`] read in place, encoded as the owned one.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ParticleCloudRef<'a> {
    /// The fixed part.
    pub info: &'a ParticlesHeader,
    /// The particles.
    pub particles: &'a [Particle],
}

/// A [`PlanTree`] read in place, encoded as the owned one.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PlanTreeRef<'a> {
    /// The fixed part.
    pub info: &'a PlanTreeHeader,
    /// The edges.
    pub edges: &'a [TreeEdge],
}

mod cells_serde {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(cells: &[i8], s: S) -> Result<S::Ok, S::Error> {
        if s.is_human_readable() {
            s.collect_seq(cells)
        } else {
            let bytes: Vec<u8> = cells.iter().map(|&c| c as u8).collect();
            s.serialize_bytes(&bytes)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<i8>, D::Error> {
        if d.is_human_readable() {
            Vec::<i8>::deserialize(d)
        } else {
            Ok(serde_bytes::ByteBuf::deserialize(d)?.into_iter().map(|b| b as i8).collect())
        }
    }
}

/// Scan ranges: infinite (no return) is `null` in human-readable formats, which have no infinity.
mod ranges_serde {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(ranges: &[f32], s: S) -> Result<S::Ok, S::Error> {
        if s.is_human_readable() { s.collect_seq(ranges.iter().map(|r| r.is_finite().then_some(*r))) } else { s.collect_seq(ranges) }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f32>, D::Error> {
        if d.is_human_readable() {
            Ok(Vec::<Option<f32>>::deserialize(d)?.into_iter().map(|r| r.unwrap_or(f32::INFINITY)).collect())
        } else {
            Vec::<f32>::deserialize(d)
        }
    }
}

/// A short ASCII text as a [`NodeName`] or [`Reason`], cut at the capacity.
pub fn text<const N: usize>(s: &str) -> StaticString<N> {
    let ascii: std::string::String = s.chars().map(|c| if c.is_ascii() && !c.is_ascii_control() { c } else { '?' }).take(N).collect();
    StaticString::from_bytes_truncated(ascii.as_bytes()).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn zero_copy<T: iceoryx2::prelude::ZeroCopySend>() {}

    #[test]
    fn fixed_size_messages_are_zero_copy() {
        zero_copy::<Header>();
        zero_copy::<VehicleState>();
        zero_copy::<Goal>();
        zero_copy::<DriveCommand>();
        zero_copy::<Status>();
        zero_copy::<Heartbeat>();
        zero_copy::<GridHeader>();
        zero_copy::<TrajectoryHeader>();
        zero_copy::<TrajectoryPoint>();
        zero_copy::<ScanHeader>();
        zero_copy::<PlanTreeHeader>();
        zero_copy::<TreeEdge>();
        zero_copy::<ParticlesHeader>();
        zero_copy::<Particle>();
        zero_copy::<i8>();
        zero_copy::<f32>();
    }

    #[test]
    fn serde_round_trips() {
        let s = Status {
            header: Header { stamp_ns: 5, seq: 7, frame: Frame::Map },
            node: text("planning"),
            level: Level::Warn,
            code: 3,
            reason: text("replanning: map changed"),
        };
        let j = serde_json::to_string(&s).unwrap();
        assert!(j.contains("\"planning\"") && j.contains("\"warn\""), "{j}");
        assert_eq!(serde_json::from_str::<Status>(&j).unwrap(), s);
        let g = Grid { info: GridHeader { width: 2, height: 1, resolution: 0.1, ..Default::default() }, cells: vec![0, 100] };
        assert_eq!(serde_json::from_str::<Grid>(&serde_json::to_string(&g).unwrap()).unwrap(), g);
        // CBOR: the cells as one byte string, negative values intact
        let big = Grid {
            info: GridHeader { width: 1024, height: 1024, resolution: 0.05, ..Default::default() },
            cells: (0..1 << 20).map(|i| [0, 100, -1][i % 3]).collect(),
        };
        let mut cbor = Vec::new();
        ciborium::into_writer(&big, &mut cbor).unwrap();
        assert!(cbor.len() < (1 << 20) + 200, "one byte per cell: {}", cbor.len());
        assert_eq!(ciborium::from_reader::<Grid, _>(&cbor[..]).unwrap(), big);
        assert!(serde_json::to_string(&g).unwrap().contains("\"cells\":[0,100]"), "numbers in JSON");
        let scan = Scan { info: ScanHeader::default(), ranges: vec![1.5, f32::INFINITY] };
        let j = serde_json::to_string(&scan).unwrap();
        assert!(j.contains("[1.5,null]"), "no return is null in JSON: {j}");
        assert_eq!(serde_json::from_str::<Scan>(&j).unwrap(), scan);
        let long = "x".repeat(500);
        let r: Reason = text(&long);
        assert_eq!(r.len(), 159, "cut at the capacity");
    }
}
