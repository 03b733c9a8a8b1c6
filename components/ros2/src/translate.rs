//! Which merlin topic becomes which ROS 2 topic: the one table the live node and the MCAP
//! converter share. A map update is sent as a rectangle of the last whole map, so the
//! translator remembers that map's geometry; everything else is one message in, one (or two)
//! out.
//!
//! | merlin      | ROS 2                                   |
//! |-------------|-----------------------------------------|
//! | map         | `/map` nav_msgs/OccupancyGrid (latched) |
//! | map_update  | `/map_updates` map_msgs/OccupancyGridUpdate |
//! | trajectory  | `/plan` nav_msgs/Path                   |
//! | odom        | `/odom` nav_msgs/Odometry, `/tf` odom → base_link |
//! | pose        | `/amcl_pose` geometry_msgs/PoseWithCovarianceStamped (latched), `/tf` map → odom |
//! | particles   | `/particle_cloud` geometry_msgs/PoseArray (best effort, as AMCL's) |
//! | scan        | `/scan` sensor_msgs/LaserScan           |
//! | status      | `/diagnostics` diagnostic_msgs/DiagnosticArray (the statuses of one cycle in one) |
//! | goal        | `/goal_pose` geometry_msgs/PoseStamped (recordings only: the node takes it in) |
//! | (static)    | `/tf_static` base_link → base_footprint (merlin is planar: the identity) |

use merlin_interfaces::{Goal, GridHeader, ParticleCloudRef, PoseEstimate, ScanRef, Status, TrajectoryRef, VehicleState};

use crate::convert;
use crate::msg::{
    DiagnosticArray, LaserScan, OccupancyGrid, OccupancyGridUpdate, Odometry, Path, PoseArray, PoseStamped, PoseWithCovarianceStamped,
    RosType, TFMessage,
};

/// One ROS 2 message, for the topic it goes on.
#[derive(Debug, Clone, PartialEq)]
pub enum RosOut {
    Map(OccupancyGrid),
    MapUpdate(OccupancyGridUpdate),
    Plan(Path),
    Odom(Box<Odometry>),
    Tf(TFMessage),
    TfStatic(TFMessage),
    Scan(LaserScan),
    AmclPose(Box<PoseWithCovarianceStamped>),
    ParticleCloud(PoseArray),
    Diagnostics(DiagnosticArray),
    GoalPose(PoseStamped),
}

/// A topic's QoS by ROS convention: reliable or best effort, transient local (latched) or volatile, depth.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicQos {
    pub reliable: bool,
    pub latched: bool,
    pub depth: usize,
}

/// The QoS of each ROS topic merlin speaks (the node's publishers and subscriptions, and the
/// bag's `offered_qos_profiles`).
pub fn qos_of(topic: &str) -> TopicQos {
    let q = |reliable, latched, depth| TopicQos { reliable, latched, depth };
    match topic {
        // as map_server and AMCL: a late subscriber (RViz) gets the last one
        "/map" | "/tf_static" | "/amcl_pose" => q(true, true, 1),
        "/plan" => q(true, false, 1),
        "/tf" | "/diagnostics" => q(true, false, 100),
        // sensor data; /cmd_vel best effort so that either kind of publisher matches
        "/scan" | "/cmd_vel" | "/particle_cloud" => q(false, false, 5),
        _ => q(true, false, 10),
    }
}

/// Every ROS topic merlin writes, with its type name and schema: (topic, type, schema).
pub fn ros_topics() -> Vec<(&'static str, String, String)> {
    fn t<M: RosType>(name: &'static str) -> (&'static str, String, String) {
        (name, M::type_name(), M::schema())
    }
    vec![
        t::<OccupancyGrid>("/map"),
        t::<OccupancyGridUpdate>("/map_updates"),
        t::<Path>("/plan"),
        t::<Odometry>("/odom"),
        t::<TFMessage>("/tf"),
        t::<TFMessage>("/tf_static"),
        t::<LaserScan>("/scan"),
        t::<PoseWithCovarianceStamped>("/amcl_pose"),
        t::<PoseArray>("/particle_cloud"),
        t::<DiagnosticArray>("/diagnostics"),
        t::<PoseStamped>("/goal_pose"),
    ]
}

impl RosOut {
    /// The ROS topic it goes on.
    pub fn topic(&self) -> &'static str {
        match self {
            RosOut::Map(_) => "/map",
            RosOut::MapUpdate(_) => "/map_updates",
            RosOut::Plan(_) => "/plan",
            RosOut::Odom(_) => "/odom",
            RosOut::Tf(_) => "/tf",
            RosOut::TfStatic(_) => "/tf_static",
            RosOut::Scan(_) => "/scan",
            RosOut::AmclPose(_) => "/amcl_pose",
            RosOut::ParticleCloud(_) => "/particle_cloud",
            RosOut::Diagnostics(_) => "/diagnostics",
            RosOut::GoalPose(_) => "/goal_pose",
        }
    }

    /// Its CDR encoding as a ROS 2 recording holds it: the 4-byte encapsulation header
    /// (CDR, little endian), then the message.
    pub fn cdr(&self) -> Result<Vec<u8>, String> {
        fn enc<M: serde::Serialize>(m: &M) -> Result<Vec<u8>, String> {
            let mut out = vec![0x00, 0x01, 0x00, 0x00];
            out.extend(cdr_encoding::to_vec::<M, byteorder::LittleEndian>(m).map_err(|e| e.to_string())?);
            Ok(out)
        }
        match self {
            RosOut::Map(m) => enc(m),
            RosOut::MapUpdate(m) => enc(m),
            RosOut::Plan(m) => enc(m),
            RosOut::Odom(m) => enc(m),
            RosOut::Tf(m) | RosOut::TfStatic(m) => enc(m),
            RosOut::Scan(m) => enc(m),
            RosOut::AmclPose(m) => enc(m),
            RosOut::ParticleCloud(m) => enc(m),
            RosOut::Diagnostics(m) => enc(m),
            RosOut::GoalPose(m) => enc(m),
        }
    }
}

/// merlin's messages in, ROS 2's out.
#[derive(Debug, Clone)]
pub struct Translator {
    /// The wheelbase [m], for the yaw rate of odometry.
    pub wheelbase: f64,
    /// The robot id, the hardware id of diagnostics.
    pub robot_id: String,
    /// map → odom is stamped this long after its scan [ns] (AMCL's `transform_tolerance`).
    pub tf_tolerance_ns: u64,
    /// The last whole map's geometry, which updates are placed on.
    map: Option<GridHeader>,
}

impl Translator {
    /// A translator for a robot of this wheelbase.
    pub fn new(wheelbase: f64, robot_id: &str) -> Self {
        Translator { wheelbase, robot_id: robot_id.into(), tf_tolerance_ns: 100_000_000, map: None }
    }

    /// The last whole map's geometry (goals are checked against it).
    pub fn map(&self) -> Option<&GridHeader> {
        self.map.as_ref()
    }

    /// `/tf_static`: base_link → base_footprint, at `stamp_ns`.
    pub fn tf_static(&self, stamp_ns: u64) -> RosOut {
        let identity = merlin_interfaces::Pose2::default();
        RosOut::TfStatic(TFMessage { transforms: vec![convert::transform(stamp_ns, "base_link", "base_footprint", &identity)] })
    }

    /// A whole map.
    pub fn map_msg(&mut self, info: &GridHeader, cells: &[i8]) -> RosOut {
        self.map = Some(*info);
        RosOut::Map(convert::occupancy_grid(info, cells))
    }

    /// A changed rectangle: an update of the last map, or `None` (with the reason) when there is
    /// no map yet or it does not lie on the map's cells.
    pub fn map_update(&self, region: &GridHeader, cells: &[i8]) -> Result<RosOut, String> {
        let map = self.map.as_ref().ok_or("a map update before any map: not sent")?;
        convert::occupancy_grid_update(map, region, cells)
            .map(RosOut::MapUpdate)
            .ok_or_else(|| "a map update off the map's cells: not sent".to_string())
    }

    /// A trajectory (a hold, with no points, is an empty path: the robot stays).
    pub fn plan(&self, t: &TrajectoryRef) -> RosOut {
        RosOut::Plan(convert::path(t))
    }

    /// Wheel odometry: `/odom` and its transform.
    pub fn odom(&self, s: &VehicleState) -> [RosOut; 2] {
        [RosOut::Odom(Box::new(convert::odometry(s, self.wheelbase))), RosOut::Tf(convert::odom_to_base(s))]
    }

    /// The localisation's estimate: `/amcl_pose` and map → odom.
    pub fn pose(&self, e: &PoseEstimate) -> [RosOut; 2] {
        [RosOut::AmclPose(Box::new(convert::pose_with_covariance(e))), RosOut::Tf(convert::map_to_odom(e, self.tf_tolerance_ns))]
    }

    /// The localisation's particles.
    pub fn particles(&self, c: &ParticleCloudRef) -> RosOut {
        RosOut::ParticleCloud(convert::particle_cloud(c))
    }

    /// A range scan.
    pub fn scan(&self, s: &ScanRef) -> RosOut {
        RosOut::Scan(convert::laser_scan(s))
    }

    /// Nodes' statuses, in one message.
    pub fn statuses(&self, s: &[Status]) -> RosOut {
        RosOut::Diagnostics(convert::diagnostics(s, &self.robot_id))
    }

    /// A goal (for recordings: the live node takes goals in, it does not send them).
    pub fn goal(&self, g: &Goal) -> RosOut {
        RosOut::GoalPose(PoseStamped { header: convert::header(&g.header), pose: convert::pose(&g.pose) })
    }
}
