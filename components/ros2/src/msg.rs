//! ROS 2 Jazzy's message types that merlin speaks, field for field as their `.msg` files (the
//! order of the fields is the order of CDR), with their type names and the `ros2msg` schema
//! text a recording carries. No I/O: DDS serialises these with serde, the MCAP converter too.
//!
//! Only the types merlin uses are here; each is the upstream definition (rcl_interfaces'
//! builtin_interfaces, common_interfaces' std_msgs, geometry_msgs, nav_msgs, sensor_msgs,
//! diagnostic_msgs, geometry2's tf2_msgs, navigation_msgs' map_msgs).

use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

/// `builtin_interfaces/Time`: seconds and nanoseconds since the Unix epoch.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// `geometry_msgs/Point`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }
    }
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

/// `geometry_msgs/PoseStamped` (RViz's "2D Goal Pose" on `/goal_pose`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}

/// `geometry_msgs/PoseWithCovariance`: row-major 6×6 over (x, y, z, roll, pitch, yaw).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    pub pose: Pose,
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        PoseWithCovariance { pose: Pose::default(), covariance: [0.0; 36] }
    }
}

/// `geometry_msgs/PoseWithCovarianceStamped` (`/amcl_pose`; RViz's "2D Pose Estimate" on `/initialpose`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseWithCovarianceStamped {
    pub header: Header,
    pub pose: PoseWithCovariance,
}

/// `geometry_msgs/PoseArray` (`/particle_cloud`: AMCL's particles, as RViz's PoseArray display
/// draws them).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseArray {
    pub header: Header,
    pub poses: Vec<Pose>,
}

/// `geometry_msgs/Twist` (`/cmd_vel`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}

/// `geometry_msgs/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    pub twist: Twist,
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        TwistWithCovariance { twist: Twist::default(), covariance: [0.0; 36] }
    }
}

/// `geometry_msgs/Transform`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}

/// `geometry_msgs/TransformStamped`: `child_frame_id` in `header.frame_id`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}

/// `tf2_msgs/TFMessage` (`/tf`, `/tf_static`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TFMessage {
    pub transforms: Vec<TransformStamped>,
}

/// `nav_msgs/MapMetaData`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MapMetaData {
    pub map_load_time: Time,
    pub resolution: f32,
    pub width: u32,
    pub height: u32,
    pub origin: Pose,
}

/// `nav_msgs/OccupancyGrid` (`/map`): row-major from the bottom row, 0 free ... 100 occupied, -1 unknown.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct OccupancyGrid {
    pub header: Header,
    pub info: MapMetaData,
    pub data: Vec<i8>,
}

/// `map_msgs/OccupancyGridUpdate` (`/map_updates`, as Nav2's costmaps publish it): a rectangle of `/map`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct OccupancyGridUpdate {
    pub header: Header,
    pub x: i32,
    pub y: i32,
    pub width: u32,
    pub height: u32,
    pub data: Vec<i8>,
}

/// `nav_msgs/Path` (`/plan`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Path {
    pub header: Header,
    pub poses: Vec<PoseStamped>,
}

/// `nav_msgs/Odometry` (`/odom`): the pose in `header.frame_id`, the twist in `child_frame_id`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Odometry {
    pub header: Header,
    pub child_frame_id: String,
    pub pose: PoseWithCovariance,
    pub twist: TwistWithCovariance,
}

/// `sensor_msgs/LaserScan` (`/scan`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LaserScan {
    pub header: Header,
    pub angle_min: f32,
    pub angle_max: f32,
    pub angle_increment: f32,
    pub time_increment: f32,
    pub scan_time: f32,
    pub range_min: f32,
    pub range_max: f32,
    pub ranges: Vec<f32>,
    pub intensities: Vec<f32>,
}

/// `diagnostic_msgs/KeyValue`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct KeyValue {
    pub key: String,
    pub value: String,
}

/// `diagnostic_msgs/DiagnosticStatus`: level OK 0, WARN 1, ERROR 2, STALE 3.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    pub level: u8,
    pub name: String,
    pub message: String,
    pub hardware_id: String,
    pub values: Vec<KeyValue>,
}

/// `diagnostic_msgs/DiagnosticArray` (`/diagnostics`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct DiagnosticArray {
    pub header: Header,
    pub status: Vec<DiagnosticStatus>,
}

/// A ROS message type: its package and name (`nav_msgs/msg/OccupancyGrid`) and its `ros2msg`
/// schema (the `.msg` text, then every type it uses, each after a `MSG:` line, as rosbag2 writes it).
pub trait RosType: Serialize + for<'de> Deserialize<'de> + Clone + Send + 'static {
    /// The package, e.g. `nav_msgs`.
    const PACKAGE: &'static str;
    /// The type's name, e.g. `OccupancyGrid`.
    const NAME: &'static str;
    /// The `.msg` text of this type.
    const DEFINITION: &'static str;
    /// The types it uses, as (package/Name, definition), nested ones included, each once.
    const USES: &'static [(&'static str, &'static str)];

    /// `package/msg/Name`, as DDS topics and MCAP schemas name it.
    fn type_name() -> String {
        format!("{}/msg/{}", Self::PACKAGE, Self::NAME)
    }

    /// The `ros2msg` schema of an MCAP channel.
    fn schema() -> String {
        let mut s = Self::DEFINITION.to_string();
        for (name, def) in Self::USES {
            s.push_str("\n================================================================================\nMSG: ");
            s.push_str(name);
            s.push('\n');
            s.push_str(def);
        }
        s
    }
}

const TIME: (&str, &str) = ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n");
const HEADER: (&str, &str) = ("std_msgs/Header", "builtin_interfaces/Time stamp\nstring frame_id\n");
const POINT: (&str, &str) = ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n");
const VECTOR3: (&str, &str) = ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n");
const QUATERNION: (&str, &str) = ("geometry_msgs/Quaternion", "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n");
const POSE: (&str, &str) = ("geometry_msgs/Pose", "Point position\nQuaternion orientation\n");
const POSE_STAMPED: (&str, &str) = ("geometry_msgs/PoseStamped", "std_msgs/Header header\nPose pose\n");
const POSE_COV: (&str, &str) = ("geometry_msgs/PoseWithCovariance", "Pose pose\nfloat64[36] covariance\n");
const TWIST: (&str, &str) = ("geometry_msgs/Twist", "Vector3 linear\nVector3 angular\n");
const TWIST_COV: (&str, &str) = ("geometry_msgs/TwistWithCovariance", "Twist twist\nfloat64[36] covariance\n");
const TRANSFORM: (&str, &str) = ("geometry_msgs/Transform", "Vector3 translation\nQuaternion rotation\n");
const TRANSFORM_STAMPED: (&str, &str) =
    ("geometry_msgs/TransformStamped", "std_msgs/Header header\nstring child_frame_id\nTransform transform\n");
const MAP_META: (&str, &str) = (
    "nav_msgs/MapMetaData",
    "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\nuint32 height\ngeometry_msgs/Pose origin\n",
);
const KEY_VALUE: (&str, &str) = ("diagnostic_msgs/KeyValue", "string key\nstring value\n");
const DIAG_STATUS: (&str, &str) = (
    "diagnostic_msgs/DiagnosticStatus",
    "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\nbyte level\nstring name\nstring message\nstring hardware_id\nKeyValue[] values\n",
);

macro_rules! ros_type {
    ($ty:ty, $pkg:literal, $name:literal, $def:expr, [$($uses:expr),*]) => {
        impl RosType for $ty {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
            const DEFINITION: &'static str = $def;
            const USES: &'static [(&'static str, &'static str)] = &[$($uses),*];
        }
    };
}

ros_type!(PoseStamped, "geometry_msgs", "PoseStamped", POSE_STAMPED.1, [HEADER, TIME, POSE, POINT, QUATERNION]);
ros_type!(
    PoseWithCovarianceStamped,
    "geometry_msgs",
    "PoseWithCovarianceStamped",
    "std_msgs/Header header\nPoseWithCovariance pose\n",
    [HEADER, TIME, POSE_COV, POSE, POINT, QUATERNION]
);
ros_type!(Twist, "geometry_msgs", "Twist", TWIST.1, [VECTOR3]);
ros_type!(PoseArray, "geometry_msgs", "PoseArray", "std_msgs/Header header\nPose[] poses\n", [HEADER, TIME, POSE, POINT, QUATERNION]);
ros_type!(
    TFMessage,
    "tf2_msgs",
    "TFMessage",
    "geometry_msgs/TransformStamped[] transforms\n",
    [TRANSFORM_STAMPED, HEADER, TIME, TRANSFORM, VECTOR3, QUATERNION]
);
ros_type!(
    OccupancyGrid,
    "nav_msgs",
    "OccupancyGrid",
    "std_msgs/Header header\nMapMetaData info\nint8[] data\n",
    [HEADER, TIME, MAP_META, POSE, POINT, QUATERNION]
);
ros_type!(
    OccupancyGridUpdate,
    "map_msgs",
    "OccupancyGridUpdate",
    "std_msgs/Header header\nint32 x\nint32 y\nuint32 width\nuint32 height\nint8[] data\n",
    [HEADER, TIME]
);
ros_type!(
    Path,
    "nav_msgs",
    "Path",
    "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
    [HEADER, TIME, POSE_STAMPED, POSE, POINT, QUATERNION]
);
ros_type!(
    Odometry,
    "nav_msgs",
    "Odometry",
    "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
    [HEADER, TIME, POSE_COV, POSE, POINT, QUATERNION, TWIST_COV, TWIST, VECTOR3]
);
ros_type!(
    LaserScan,
    "sensor_msgs",
    "LaserScan",
    "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\nfloat32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\nfloat32[] ranges\nfloat32[] intensities\n",
    [HEADER, TIME]
);
ros_type!(
    DiagnosticArray,
    "diagnostic_msgs",
    "DiagnosticArray",
    "std_msgs/Header header\nDiagnosticStatus[] status\n",
    [HEADER, TIME, DIAG_STATUS, KEY_VALUE]
);

#[cfg(test)]
mod tests {
    use super::*;
    use byteorder::LittleEndian;

    fn round_trip<M: RosType + PartialEq + std::fmt::Debug>(m: M) -> usize {
        let bytes = cdr_encoding::to_vec::<M, LittleEndian>(&m).unwrap();
        let (back, used) = cdr_encoding::from_bytes::<M, LittleEndian>(&bytes).unwrap();
        assert_eq!(back, m, "{}", M::type_name());
        assert_eq!(used, bytes.len());
        bytes.len()
    }

    #[test]
    fn every_type_survives_cdr() {
        let header = Header { stamp: Time { sec: 5, nanosec: 7 }, frame_id: "map".into() };
        let mut covariance = [0.0; 36];
        covariance.iter_mut().enumerate().for_each(|(i, c)| *c = i as f64);
        let pose = PoseWithCovariance { pose: Pose::default(), covariance };
        // 4 + 4 + 4 + "map\0" = 16, then 7 f64 of the pose and 36 of the covariance
        assert_eq!(round_trip(PoseWithCovarianceStamped { header: header.clone(), pose }), 16 + 56 + 288);
        round_trip(PoseStamped { header: header.clone(), pose: Pose::default() });
        round_trip(PoseArray { header: header.clone(), poses: vec![Pose::default(); 3] });
        round_trip(Twist { linear: Vector3 { x: 1.0, y: 0.0, z: 0.0 }, angular: Vector3::default() });
        round_trip(OccupancyGrid { header: header.clone(), info: MapMetaData::default(), data: vec![-1, 0, 100] });
        round_trip(Odometry { header: header.clone(), child_frame_id: "base_link".into(), ..Default::default() });
        round_trip(LaserScan { header: header.clone(), ranges: vec![1.0, f32::INFINITY], ..Default::default() });
        round_trip(DiagnosticArray {
            header,
            status: vec![DiagnosticStatus { level: 1, name: "merlin/x".into(), values: vec![KeyValue::default()], ..Default::default() }],
        });
    }
}
