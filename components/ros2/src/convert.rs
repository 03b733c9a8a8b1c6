//! merlin's messages to ROS 2's and back, by REP-103 (x forward, y left, z up; SI units) and
//! REP-105 (`map` → `odom` → `base_link`). Pure functions: the node calls them, the MCAP
//! converter too, and the unit tests check each against hand-made values.
//!
//! What comes in from ROS is checked at the door as every message from outside: a frame other
//! than `map`, a number that is not finite, a quaternion that is not a unit one or not about z,
//! a goal outside the map, a twist a car cannot drive: each is an error saying which field.

use merlin_interfaces::{
    DriveCommand, Frame, Goal, GridHeader, Header as MerlinHeader, Invalid, ParticleCloudRef, Pose2, PoseEstimate, ScanRef, Status,
    TrajectoryRef, VehicleState,
};

use merlin_interfaces::validate::finite;

use crate::msg::{
    DiagnosticArray, DiagnosticStatus, Header, KeyValue, LaserScan, MapMetaData, OccupancyGrid, OccupancyGridUpdate, Odometry, Path, Point,
    Pose, PoseArray, PoseStamped, PoseWithCovariance, PoseWithCovarianceStamped, Quaternion, TFMessage, Time, Transform, TransformStamped,
    Twist, TwistWithCovariance, Vector3,
};

/// A stamp of merlin's clock (ns since the Unix epoch) as ROS's `builtin_interfaces/Time`.
pub fn time(stamp_ns: u64) -> Time {
    Time { sec: (stamp_ns / 1_000_000_000) as i32, nanosec: (stamp_ns % 1_000_000_000) as u32 }
}

/// ROS's time as a stamp of merlin's clock; a negative time or nanoseconds past a second are refused.
pub fn stamp_ns(message: &'static str, t: &Time) -> Result<u64, Invalid> {
    if t.sec < 0 || t.nanosec >= 1_000_000_000 {
        return Err(Invalid::new(message, "header.stamp", format!("not a time: sec {} nanosec {}", t.sec, t.nanosec)));
    }
    Ok(t.sec as u64 * 1_000_000_000 + t.nanosec as u64)
}

/// The REP-105 name of a frame.
pub fn frame_id(frame: Frame) -> &'static str {
    match frame {
        Frame::Map => "map",
        Frame::Odom => "odom",
        Frame::BaseLink => "base_link",
    }
}

/// A header of the ROS side: merlin's stamp, the frame by name.
pub fn header(h: &MerlinHeader) -> Header {
    Header { stamp: time(h.stamp_ns), frame_id: frame_id(h.frame).to_string() }
}

/// A rotation by `yaw` about z.
pub fn quaternion(yaw: f64) -> Quaternion {
    Quaternion { x: 0.0, y: 0.0, z: (yaw / 2.0).sin(), w: (yaw / 2.0).cos() }
}

/// The heading of a unit quaternion about z; one off unit length by more than 1 %, or tilted
/// out of the plane by more than 0.05 rad, is refused.
pub fn yaw(message: &'static str, field: &str, q: &Quaternion) -> Result<f64, Invalid> {
    let parts = [q.x, q.y, q.z, q.w];
    if parts.iter().any(|v| !v.is_finite()) {
        return Err(Invalid::new(message, field, format!("must be finite, got {parts:?}")));
    }
    let norm = parts.iter().map(|v| v * v).sum::<f64>().sqrt();
    if (norm - 1.0).abs() > 0.01 {
        return Err(Invalid::new(message, field, format!("must be a unit quaternion, its norm is {norm:.4}")));
    }
    let (x, y, z, w) = (q.x / norm, q.y / norm, q.z / norm, q.w / norm);
    // the angle between the rotated z axis and z: 2 asin(sqrt(x² + y²))
    let tilt = 2.0 * (x * x + y * y).sqrt().min(1.0).asin();
    if tilt > 0.05 {
        return Err(Invalid::new(message, field, format!("must turn about z only (a pose in the plane), tilted {tilt:.3} rad")));
    }
    Ok((2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z)))
}

/// A planar pose as ROS's, at z = 0.
pub fn pose(p: &Pose2) -> Pose {
    Pose { position: Point { x: p.x, y: p.y, z: 0.0 }, orientation: quaternion(p.theta) }
}

/// ROS's pose in the plane: finite position, a rotation about z.
pub fn pose2(message: &'static str, field: &str, p: &Pose) -> Result<Pose2, Invalid> {
    for (axis, v) in [("x", p.position.x), ("y", p.position.y), ("z", p.position.z)] {
        finite(message, &format!("{field}.position.{axis}"), v)?;
    }
    let theta = yaw(message, &format!("{field}.orientation"), &p.orientation)?;
    Ok(Pose2 { x: p.position.x, y: p.position.y, theta })
}

fn require_frame(message: &'static str, h: &Header, want: &str) -> Result<(), Invalid> {
    if h.frame_id.trim_start_matches('/') != want {
        return Err(Invalid::new(message, "header.frame_id", format!("must be {want:?}, got {:?}", h.frame_id)));
    }
    Ok(())
}

/// A whole map as `nav_msgs/OccupancyGrid` (the cells' convention is ROS's already).
pub fn occupancy_grid(info: &GridHeader, cells: &[i8]) -> OccupancyGrid {
    OccupancyGrid {
        header: header(&info.header),
        info: MapMetaData {
            map_load_time: time(info.header.stamp_ns),
            resolution: info.resolution as f32,
            width: info.width,
            height: info.height,
            origin: pose(&info.origin),
        },
        data: cells.to_vec(),
    }
}

/// A changed rectangle of `map` as `map_msgs/OccupancyGridUpdate`, its corner in cells of the
/// whole map; `None` when it does not lie on the map's cells (another resolution, a corner off
/// the grid, or beyond its edges).
pub fn occupancy_grid_update(map: &GridHeader, region: &GridHeader, cells: &[i8]) -> Option<OccupancyGridUpdate> {
    let res = map.resolution;
    let cx = (region.origin.x - map.origin.x) / res;
    let cy = (region.origin.y - map.origin.y) / res;
    let on_cells = |c: f64| (c - c.round()).abs() < 1e-6;
    // merlin's rectangles are cut from the map's own cells: a turned map's corner offsets would need turning too
    let turned = map.origin.theta != 0.0 || region.origin.theta != 0.0;
    if turned || (region.resolution - res).abs() > 1e-9 || !on_cells(cx) || !on_cells(cy) || cx < -0.5 || cy < -0.5 {
        return None;
    }
    let (x, y) = (cx.round() as u64, cy.round() as u64);
    if x + region.width as u64 > map.width as u64 || y + region.height as u64 > map.height as u64 {
        return None;
    }
    Some(OccupancyGridUpdate {
        header: header(&region.header),
        x: x as i32,
        y: y as i32,
        width: region.width,
        height: region.height,
        data: cells.to_vec(),
    })
}

/// A trajectory as `nav_msgs/Path`: every state of it, each stamped as the path (as Nav2's
/// planners do: a pose stamped at its planned time, in the future, would make a tf lookup extrapolate).
pub fn path(t: &TrajectoryRef) -> Path {
    let h = header(&t.info.header);
    let poses = t.points.iter().map(|p| PoseStamped { header: h.clone(), pose: pose(&Pose2 { x: p.x, y: p.y, theta: p.theta }) }).collect();
    Path { header: h, poses }
}

/// The 6×6 covariance over (x, y, z, roll, pitch, yaw) of a planar 3×3 one over (x, y, θ).
pub fn covariance6(c: &[f64; 9]) -> [f64; 36] {
    let mut out = [0.0; 36];
    let map = [0, 1, 5];
    for (i, &r) in map.iter().enumerate() {
        for (j, &col) in map.iter().enumerate() {
            out[r * 6 + col] = c[i * 3 + j];
        }
    }
    out
}

/// The planar 3×3 covariance over (x, y, θ) inside a 6×6 one (the inverse of [`covariance6`]).
pub fn covariance3(c: &[f64; 36]) -> [f64; 9] {
    let map = [0, 1, 5];
    let mut out = [0.0; 9];
    for (i, &r) in map.iter().enumerate() {
        for (j, &col) in map.iter().enumerate() {
            out[i * 3 + j] = c[r * 6 + col];
        }
    }
    out
}

/// Wheel odometry (or a localised state) as `nav_msgs/Odometry`: the pose in the state's frame,
/// the twist in `base_link` (yaw rate from speed and steering angle by the bicycle model).
pub fn odometry(s: &VehicleState, wheelbase: f64) -> Odometry {
    let yaw_rate = s.v * s.phi.tan() / wheelbase;
    Odometry {
        header: header(&s.header),
        child_frame_id: "base_link".into(),
        pose: PoseWithCovariance { pose: pose(&s.pose), covariance: [0.0; 36] },
        twist: TwistWithCovariance {
            twist: Twist { linear: Vector3 { x: s.v, y: 0.0, z: 0.0 }, angular: Vector3 { x: 0.0, y: 0.0, z: yaw_rate } },
            covariance: [0.0; 36],
        },
    }
}

/// One transform of the tree, `parent` → `child`, as `p` (the child's pose in the parent).
pub fn transform(stamp_ns: u64, parent: &str, child: &str, p: &Pose2) -> TransformStamped {
    TransformStamped {
        header: Header { stamp: time(stamp_ns), frame_id: parent.into() },
        child_frame_id: child.into(),
        transform: Transform { translation: Vector3 { x: p.x, y: p.y, z: 0.0 }, rotation: quaternion(p.theta) },
    }
}

/// `/tf` of the localisation's estimate: map → odom, stamped `tolerance_ns` after the scan it
/// comes from (AMCL's `transform_tolerance`: valid until the next estimate, so a lookup at the
/// newest odometry's stamp does not extrapolate).
pub fn map_to_odom(e: &PoseEstimate, tolerance_ns: u64) -> TFMessage {
    TFMessage { transforms: vec![transform(e.header.stamp_ns + tolerance_ns, "map", "odom", &e.map_to_odom)] }
}

/// `/tf` of wheel odometry: odom → base_link.
pub fn odom_to_base(s: &VehicleState) -> TFMessage {
    TFMessage { transforms: vec![transform(s.header.stamp_ns, frame_id(s.header.frame), "base_link", &s.pose)] }
}

/// A range scan as `sensor_msgs/LaserScan` (no intensities; a beam with no return is +inf).
pub fn laser_scan(s: &ScanRef) -> LaserScan {
    let n = s.ranges.len().max(1) as f32;
    LaserScan {
        header: header(&s.info.header),
        angle_min: s.info.angle_min,
        angle_max: s.info.angle_min + s.info.angle_increment * (n - 1.0),
        angle_increment: s.info.angle_increment,
        time_increment: 0.0,
        scan_time: 0.0,
        range_min: s.info.range_min,
        range_max: s.info.range_max,
        ranges: s.ranges.to_vec(),
        intensities: Vec::new(),
    }
}

/// The localisation's estimate as `geometry_msgs/PoseWithCovarianceStamped` (`/amcl_pose`).
pub fn pose_with_covariance(e: &PoseEstimate) -> PoseWithCovarianceStamped {
    PoseWithCovarianceStamped {
        header: header(&e.header),
        pose: PoseWithCovariance { pose: pose(&e.pose), covariance: covariance6(&e.covariance) },
    }
}

/// The localisation's particles as `geometry_msgs/PoseArray` (`/particle_cloud`; the weights
/// have no place in it, as in nav2_amcl's PoseArray before its own ParticleCloud type).
pub fn particle_cloud(c: &ParticleCloudRef) -> PoseArray {
    let poses = c.particles.iter().map(|p| pose(&Pose2 { x: p.x as f64, y: p.y as f64, theta: p.theta as f64 })).collect();
    PoseArray { header: header(&c.info.header), poses }
}

/// Nodes' statuses as one `diagnostic_msgs/DiagnosticArray` (as diagnostic_aggregator sends
/// them): each named `merlin/<node>`, its code among the values, the robot id as the hardware
/// id; stamped with the newest.
pub fn diagnostics(statuses: &[Status], robot_id: &str) -> DiagnosticArray {
    use merlin_interfaces::Level;
    let status = statuses
        .iter()
        .map(|s| DiagnosticStatus {
            level: match s.level {
                Level::Ok => 0,
                Level::Warn => 1,
                Level::Error => 2,
            },
            name: format!("merlin/{}", s.node),
            message: s.reason.to_string(),
            hardware_id: robot_id.into(),
            values: vec![KeyValue { key: "code".into(), value: s.code.to_string() }],
        })
        .collect();
    let stamp = statuses.iter().map(|s| s.header.stamp_ns).max().unwrap_or(0);
    DiagnosticArray { header: Header { stamp: time(stamp), frame_id: String::new() }, status }
}

/// The goal's tolerances, which a `PoseStamped` does not carry.
#[derive(Debug, Clone, Copy)]
pub struct GoalTolerance {
    /// Position [m].
    pub pos_tol: f64,
    /// Heading [rad].
    pub yaw_tol: f64,
}

/// A position on the map `m` (its origin may be turned), or an error naming the field.
fn on_map(message: &'static str, field: &str, p: &Pose2, m: Option<&GridHeader>) -> Result<(), Invalid> {
    let m = m.ok_or_else(|| Invalid::new(message, field, "no map yet: a pose cannot be checked against it"))?;
    let (dx, dy) = (p.x - m.origin.x, p.y - m.origin.y);
    let (c, s) = (m.origin.theta.cos(), m.origin.theta.sin());
    let (gx, gy) = (c * dx + s * dy, -s * dx + c * dy);
    let (w, h) = (m.width as f64 * m.resolution, m.height as f64 * m.resolution);
    if !(0.0..=w).contains(&gx) || !(0.0..=h).contains(&gy) {
        let o = &m.origin;
        return Err(Invalid::new(
            message,
            field,
            format!(
                "({:.2}, {:.2}) is outside the map ({w:.2} x {h:.2} m from its origin ({:.2}, {:.2}, {:.2}))",
                p.x, p.y, o.x, o.y, o.theta
            ),
        ));
    }
    Ok(())
}

/// RViz's "2D Goal Pose" as a merlin goal: in `map`, planar, finite, and on the map (a goal
/// outside it, or one before any map, is refused, naming the map's bounds).
pub fn goal(p: &PoseStamped, map: Option<&GridHeader>, tol: GoalTolerance, seq: u64, now_ns: u64) -> Result<Goal, Invalid> {
    const M: &str = "geometry_msgs/PoseStamped";
    require_frame(M, &p.header, "map")?;
    let pose = pose2(M, "pose", &p.pose)?;
    on_map(M, "pose.position", &pose, map)?;
    let g = Goal {
        header: MerlinHeader { stamp_ns: now_ns, seq, frame: Frame::Map },
        pose,
        pos_tol: tol.pos_tol,
        yaw_tol: tol.yaw_tol,
        heading_free: false,
    };
    g.validate()?;
    Ok(g)
}

/// RViz's "2D Pose Estimate" as merlin's initial pose: in `map`, planar, on the map, its
/// (x, y, yaw) covariance taken over (zero: the localisation's defaults).
pub fn initial_pose(p: &PoseWithCovarianceStamped, map: Option<&GridHeader>, seq: u64, now_ns: u64) -> Result<PoseEstimate, Invalid> {
    const M: &str = "geometry_msgs/PoseWithCovarianceStamped";
    require_frame(M, &p.header, "map")?;
    let pose = pose2(M, "pose.pose", &p.pose.pose)?;
    on_map(M, "pose.pose.position", &pose, map)?;
    let e = PoseEstimate {
        header: MerlinHeader { stamp_ns: now_ns, seq, frame: Frame::Map },
        pose,
        covariance: covariance3(&p.pose.covariance),
        map_to_odom: Pose2::default(),
        particles: 0,
    };
    e.validate()?;
    Ok(e)
}

/// A `geometry_msgs/Twist` on `/cmd_vel` as a car's drive command: speed `linear.x`, steering
/// angle from the yaw rate by the bicycle model, atan(L ω / v). A car cannot turn on the spot
/// nor move sideways: a yaw rate at standstill, or any other component, is refused; so is a
/// command beyond the robot's limits (forward, reverse and steering).
pub fn drive(t: &Twist, car: &CarLimits, seq: u64, now_ns: u64) -> Result<DriveCommand, Invalid> {
    const M: &str = "geometry_msgs/Twist";
    let parts = [
        ("linear.x", t.linear.x),
        ("linear.y", t.linear.y),
        ("linear.z", t.linear.z),
        ("angular.x", t.angular.x),
        ("angular.y", t.angular.y),
        ("angular.z", t.angular.z),
    ];
    for (field, v) in parts {
        finite(M, field, v)?;
    }
    for (field, v) in [parts[1], parts[2], parts[3], parts[4]] {
        if v != 0.0 {
            return Err(Invalid::new(M, field, format!("a car-like robot moves only along x and turns about z, got {v}")));
        }
    }
    let (v, w) = (t.linear.x, t.angular.z);
    if v < -car.reverse_speed {
        return Err(Invalid::new(M, "linear.x", format!("reverse {v} m/s is beyond the robot's {} m/s", car.reverse_speed)));
    }
    let steer = if w == 0.0 {
        0.0
    } else if v.abs() < 1e-3 {
        return Err(Invalid::new(M, "angular.z", format!("a car cannot turn on the spot: {w} rad/s at {v} m/s")));
    } else {
        (car.wheelbase * w / v).atan()
    };
    let c = DriveCommand { header: MerlinHeader { stamp_ns: now_ns, seq, frame: Frame::BaseLink }, speed: v, steer };
    c.validate(car.max_speed, car.max_steer)?;
    Ok(c)
}

/// What a `/cmd_vel` is checked against: the robot's geometry and limits.
#[derive(Debug, Clone, Copy)]
pub struct CarLimits {
    /// Wheelbase [m].
    pub wheelbase: f64,
    /// Fastest forward [m/s].
    pub max_speed: f64,
    /// Fastest reverse [m/s] (a magnitude).
    pub reverse_speed: f64,
    /// Largest steering angle [rad].
    pub max_steer: f64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use merlin_interfaces::{ScanHeader, TrajectoryHeader, TrajectoryPoint};

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn time_round_trips_and_refuses_what_is_not_a_time() {
        let t = time(1_765_000_000_123_456_789);
        assert_eq!(t, Time { sec: 1_765_000_000, nanosec: 123_456_789 });
        assert_eq!(stamp_ns("m", &t).unwrap(), 1_765_000_000_123_456_789);
        assert!(stamp_ns("m", &Time { sec: -1, nanosec: 0 }).is_err());
        assert!(stamp_ns("m", &Time { sec: 1, nanosec: 1_000_000_000 }).is_err());
    }

    #[test]
    fn yaw_survives_the_quaternion_and_a_tilt_is_refused() {
        for yaw_in in [-3.1, -1.0, 0.0, 0.5, 1.57, 3.1] {
            assert!(close(yaw("m", "q", &quaternion(yaw_in)).unwrap(), yaw_in), "{yaw_in}");
        }
        // a quarter turn about x: not a pose in the plane
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let tilted = Quaternion { x: h, y: 0.0, z: 0.0, w: h };
        assert!(yaw("m", "q", &tilted).unwrap_err().reason.contains("about z"));
        let short = Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 0.5 };
        assert!(yaw("m", "q", &short).unwrap_err().reason.contains("unit"));
        let nan = Quaternion { x: 0.0, y: 0.0, z: f64::NAN, w: 1.0 };
        assert!(yaw("m", "q", &nan).is_err());
    }

    fn map_info() -> GridHeader {
        GridHeader {
            header: MerlinHeader { stamp_ns: 5, seq: 1, frame: Frame::Map },
            width: 100,
            height: 50,
            resolution: 0.1,
            origin: Pose2 { x: -2.0, y: 1.0, theta: 0.0 },
        }
    }

    #[test]
    fn a_map_and_its_updates_keep_their_geometry() {
        let info = map_info();
        let cells: Vec<i8> = (0..5000).map(|i| (i % 3) as i8 - 1).collect();
        let g = occupancy_grid(&info, &cells);
        assert_eq!((g.info.width, g.info.height, g.info.resolution), (100, 50, 0.1));
        assert_eq!((g.info.origin.position.x, g.info.origin.position.y), (-2.0, 1.0));
        assert_eq!(g.header.frame_id, "map");
        assert_eq!(g.data, cells);
        let region = GridHeader { width: 4, height: 3, origin: Pose2 { x: -1.0, y: 1.5, theta: 0.0 }, ..info };
        let u = occupancy_grid_update(&info, &region, &[100; 12]).unwrap();
        assert_eq!((u.x, u.y, u.width, u.height), (10, 5, 4, 3));
        let off_cells = GridHeader { origin: Pose2 { x: -0.95, ..region.origin }, ..region };
        assert!(occupancy_grid_update(&info, &off_cells, &[100; 12]).is_none());
        let beyond = GridHeader { origin: Pose2 { x: 7.9, ..region.origin }, ..region };
        assert!(occupancy_grid_update(&info, &beyond, &[100; 12]).is_none());
    }

    #[test]
    fn a_goal_is_taken_in_map_on_the_map_only() {
        let tol = GoalTolerance { pos_tol: 0.5, yaw_tol: 0.3 };
        let mut p = PoseStamped {
            header: Header { stamp: Time::default(), frame_id: "map".into() },
            pose: pose(&Pose2 { x: 3.0, y: 2.0, theta: 1.0 }),
        };
        let g = goal(&p, Some(&map_info()), tol, 7, 9).unwrap();
        assert!(close(g.pose.x, 3.0) && close(g.pose.y, 2.0) && close(g.pose.theta, 1.0));
        assert_eq!((g.pos_tol, g.header.seq, g.header.frame), (0.5, 7, Frame::Map));
        p.pose.position.x = 20.0;
        assert!(goal(&p, Some(&map_info()), tol, 7, 9).unwrap_err().reason.contains("outside the map"));
        p.pose.position.x = 3.0;
        assert!(goal(&p, None, tol, 7, 9).unwrap_err().reason.contains("no map yet"));
        // a turned map: (3, 2) is off its cells once the map turns a quarter about its origin
        let turned = GridHeader { origin: Pose2 { theta: std::f64::consts::FRAC_PI_2, ..map_info().origin }, ..map_info() };
        assert!(goal(&p, Some(&turned), tol, 7, 9).unwrap_err().reason.contains("outside the map"));
        p.pose.position = Point { x: -3.0, y: 3.0, z: 0.0 };
        assert!(goal(&p, Some(&turned), tol, 7, 9).is_ok(), "4 m up the turned map's x, 1 m across");
        p.pose.position.x = f64::NAN;
        assert_eq!(goal(&p, None, tol, 7, 9).unwrap_err().field, "pose.position.x");
        p.pose.position.x = 3.0;
        p.header.frame_id = "odom".into();
        assert_eq!(goal(&p, None, tol, 7, 9).unwrap_err().field, "header.frame_id");
    }

    #[test]
    fn an_initial_pose_keeps_its_planar_covariance() {
        let mut c = [0.0; 36];
        c[0] = 0.25;
        c[7] = 0.16;
        c[35] = 0.07;
        c[1] = 0.01;
        c[6] = 0.01;
        let p = PoseWithCovarianceStamped {
            header: Header { stamp: Time::default(), frame_id: "map".into() },
            pose: PoseWithCovariance { pose: pose(&Pose2 { x: 1.0, y: 2.0, theta: -0.5 }), covariance: c },
        };
        let e = initial_pose(&p, Some(&map_info()), 1, 2).unwrap();
        assert_eq!(e.covariance, [0.25, 0.01, 0.0, 0.01, 0.16, 0.0, 0.0, 0.0, 0.07]);
        assert_eq!(covariance6(&e.covariance), c);
        let mut bad = p.clone();
        bad.pose.covariance[0] = -1.0;
        assert!(initial_pose(&bad, Some(&map_info()), 1, 2).is_err());
        let mut off = p.clone();
        off.pose.pose.position.y = -20.0;
        assert!(initial_pose(&off, Some(&map_info()), 1, 2).unwrap_err().reason.contains("outside the map"));
    }

    #[test]
    fn a_twist_becomes_a_steering_angle_or_is_refused() {
        let t = |v, w| Twist { linear: Vector3 { x: v, y: 0.0, z: 0.0 }, angular: Vector3 { x: 0.0, y: 0.0, z: w } };
        let car = CarLimits { wheelbase: 0.25, max_speed: 1.0, reverse_speed: 0.4, max_steer: 0.5 };
        let c = drive(&t(0.5, 0.5), &car, 1, 2).unwrap();
        assert!(close(c.steer, (0.25f64).atan()) && close(c.speed, 0.5));
        assert_eq!(c.header.frame, Frame::BaseLink);
        assert!(drive(&t(0.0, 0.5), &car, 1, 2).unwrap_err().reason.contains("on the spot"));
        assert!(drive(&t(5.0, 0.0), &car, 1, 2).is_err());
        assert!(drive(&t(-0.3, 0.0), &car, 1, 2).is_ok());
        assert_eq!(drive(&t(-0.6, 0.0), &car, 1, 2).unwrap_err().field, "linear.x", "beyond the reverse limit");
        assert!(drive(&t(f64::NAN, 0.0), &car, 1, 2).is_err());
        let mut sideways = t(0.5, 0.0);
        sideways.linear.y = 0.1;
        assert_eq!(drive(&sideways, &car, 1, 2).unwrap_err().field, "linear.y");
    }

    #[test]
    fn path_odometry_scan_and_tf_speak_rep_105() {
        let info = TrajectoryHeader { header: MerlinHeader { stamp_ns: 1_000_000_000, seq: 1, frame: Frame::Map }, ..Default::default() };
        let points = [
            TrajectoryPoint { t: 0.0, x: 1.0, y: 2.0, theta: 0.0, ..Default::default() },
            TrajectoryPoint { t: 0.5, x: 1.5, y: 2.0, theta: 0.1, ..Default::default() },
        ];
        let p = path(&TrajectoryRef { info: &info, points: &points });
        assert_eq!(p.poses.len(), 2);
        assert_eq!(p.poses[1].header.stamp, Time { sec: 1, nanosec: 0 }, "stamped as the path");
        let s = VehicleState {
            header: MerlinHeader { stamp_ns: 3, seq: 1, frame: Frame::Odom },
            pose: Pose2 { x: 1.0, y: 2.0, theta: 0.3 },
            v: 1.0,
            phi: 0.2,
        };
        let o = odometry(&s, 0.25);
        assert_eq!((o.header.frame_id.as_str(), o.child_frame_id.as_str()), ("odom", "base_link"));
        assert!(close(o.twist.twist.angular.z, 0.2f64.tan() / 0.25));
        let tf = odom_to_base(&s);
        assert_eq!((tf.transforms[0].header.frame_id.as_str(), tf.transforms[0].child_frame_id.as_str()), ("odom", "base_link"));
        let sh = ScanHeader {
            header: MerlinHeader { stamp_ns: 3, seq: 1, frame: Frame::BaseLink },
            angle_min: -1.0,
            angle_increment: 0.5,
            range_min: 0.1,
            range_max: 8.0,
        };
        let l = laser_scan(&ScanRef { info: &sh, ranges: &[1.0, 2.0, 3.0, 4.0, 5.0] });
        assert_eq!((l.angle_min, l.angle_max, l.ranges.len()), (-1.0, 1.0, 5));
        assert_eq!(l.header.frame_id, "base_link");
    }
}
