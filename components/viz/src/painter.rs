//! [`Painter`]: bus messages in, Rerun entities out. It keeps what a picture needs across
//! messages (the first map, to show what was discovered; the current trajectory, to compute the
//! tracking error; the driven path, the odometry's path and the latest map → odom correction) and
//! nothing else.
//!
//! The frames are REP-105's, as a transform tree: `world/map/odom` is the localisation's
//! map → odom correction (identity until an estimate says otherwise), `world/map/odom/base_link`
//! the robot's pose in `odom` (the state in `map` taken back through the correction), so the
//! robot is drawn where the state says and the odometry's own path, under `odom`, shows how far
//! dead reckoning has drifted from it.

use merlin_bus::any::AnyMessage;
use merlin_interfaces::{
    ClearRequest, DriveCommand, Frame, Goal, Grid, Level, ParticleCloud, PlanTree, Pose2, ReplanRequest, Scan, Status, Topic,
    TrackingState, Trajectory, VehicleState, topics,
};
use merlin_localisation::pose::Se2;
use merlin_mapping::MapCopy;
use merlin_world::Footprint;
use re_sdk::RecordingStream;
use re_sdk_types::archetypes::{Arrows3D, Clear, GridMap, LineStrips3D, Points3D, Scalars, TextLog, Transform3D, ViewCoordinates};
use re_sdk_types::components::{Color, Colormap, ImageFormat, TextLogLevel};
use re_sdk_types::datatypes::{Angle, ChannelDatatype, ColorModel, RotationAxisAngle};

/// The timeline of the messages' stamps.
pub const ROBOT_TIME: &str = "robot_time";
/// The timeline of the planner's search iterations.
pub const PLAN_ITER: &str = "plan_iter";

/// Tree edges per logged batch (one entity each, so the tree grows along `plan_iter`).
const TREE_BATCH: usize = 256;
/// Driven path: logged again at most this often [ns] of robot time.
const PATH_PERIOD_NS: u64 = 200_000_000;
/// Driven path: points kept at most (older ones thinned to every other).
const PATH_POINTS: usize = 20_000;

const GREEN: [u8; 3] = [40, 200, 80];
const ORANGE: [u8; 3] = [255, 140, 0];
const ROBOT: [u8; 3] = [230, 30, 200];
const TRUTH: [u8; 3] = [120, 120, 255];
const TREE: [u8; 3] = [150, 150, 150];
const SAMPLE: [u8; 3] = [255, 220, 0];
const NEW: [u8; 3] = [230, 20, 20];
const GOAL: [u8; 3] = [20, 120, 255];
const RECOVERY: [u8; 3] = [255, 60, 160];
const ODOMETRY: [u8; 3] = [160, 160, 160];
const PARTICLE: [u8; 3] = [255, 170, 60];
/// A particle's heading arrow [m].
const PARTICLE_ARROW: f64 = 0.12;

/// What was drawn, and what was refused.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PainterStats {
    /// Messages drawn.
    pub drawn: u64,
    /// Messages refused as invalid (each is also logged under `log/viz`).
    pub rejected: u64,
}

/// Turns bus messages into Rerun entities on one recording stream.
pub struct Painter {
    rec: RecordingStream,
    /// Prefix of every entity path (empty, or `robots/r1/`).
    root: String,
    footprint: Footprint,
    first_map: Option<Grid>,
    /// The map with every update written over it.
    live: MapCopy,
    trajectory: Option<Trajectory>,
    /// The driven path (the state's), the true one, and the odometry's (in `odom`).
    driven: DrawnPath,
    truth_path: DrawnPath,
    odom_path: DrawnPath,
    /// The newest map → odom correction (identity before any estimate).
    map_to_odom: Pose2,
    /// Counters.
    pub stats: PainterStats,
}

fn rgb(c: [u8; 3]) -> Color {
    Color::from_rgb(c[0], c[1], c[2])
}

/// Pose `p` (in `map`) in `odom`, given the map → odom correction `m`: m⁻¹ ∘ p.
fn in_odom(m: &Pose2, p: &Pose2) -> (f64, f64, f64) {
    let q = Se2::from(*m).inverse().compose(&Se2::from(*p));
    (q.x, q.y, q.theta)
}

fn pose_transform(x: f64, y: f64, theta: f64) -> Transform3D {
    Transform3D::from_translation_rotation(
        [x as f32, y as f32, 0.0],
        RotationAxisAngle::new([0.0, 0.0, 1.0], Angle::from_radians(theta as f32)),
    )
}

fn level(l: Level) -> TextLogLevel {
    TextLogLevel::from(match l {
        Level::Ok => TextLogLevel::INFO,
        Level::Warn => TextLogLevel::WARN,
        Level::Error => TextLogLevel::ERROR,
    })
}

/// A path drawn as one line strip: points 1 cm apart at least (the oldest thinned to every
/// other past [`PATH_POINTS`]), the strip logged again at most every [`PATH_PERIOD_NS`].
struct DrawnPath {
    entity: &'static str,
    color: [u8; 3],
    /// Height [m] and line radius [m] (which path lies above which).
    z: f32,
    radius: f32,
    points: Vec<[f32; 3]>,
    logged_ns: u64,
}

impl DrawnPath {
    fn new(entity: &'static str, color: [u8; 3], z: f32, radius: f32) -> Self {
        Self { entity, color, z, radius, points: Vec::new(), logged_ns: 0 }
    }

    /// Adds (x, y) at `stamp_ns`; the entity and its strip when it is due to be logged again.
    fn add(&mut self, x: f64, y: f64, stamp_ns: u64) -> Option<(&'static str, LineStrips3D)> {
        let p = [x as f32, y as f32, self.z];
        if !self.points.last().is_some_and(|q| (q[0] - p[0]).hypot(q[1] - p[1]) < 0.01) {
            self.points.push(p);
            if self.points.len() > PATH_POINTS {
                self.points = self.points.iter().step_by(2).copied().collect();
            }
        }
        if stamp_ns < self.logged_ns + PATH_PERIOD_NS {
            return None;
        }
        self.logged_ns = stamp_ns;
        Some((self.entity, LineStrips3D::new([self.points.clone()]).with_colors([rgb(self.color)]).with_radii([self.radius])))
    }
}

impl Painter {
    /// A painter on `rec`, drawing the robot with `footprint`. Logs the static parts: axes
    /// (z up), the footprint, and the blueprint (`map` → `odom` is the localisation's, not
    /// static: identity until the first estimate).
    pub fn new(rec: RecordingStream, footprint: Footprint) -> re_sdk::RecordingStreamResult<Self> {
        Self::under(rec, footprint, "")
    }

    /// A painter whose entities are all under `root` (`robots/r1`: one robot of a fleet, drawn
    /// in one viewer beside the others); no blueprint of its own there (the viewer's default
    /// shows every robot).
    pub fn under(rec: RecordingStream, footprint: Footprint, root: &str) -> re_sdk::RecordingStreamResult<Self> {
        let root = if root.is_empty() { String::new() } else { format!("{}/", root.trim_matches('/')) };
        let at = |p: &str| format!("{root}{p}");
        rec.log_static(at("world"), &ViewCoordinates::RIGHT_HAND_Z_UP())?;
        let outline: Vec<[f32; 3]> = match footprint {
            Footprint::Rectangle { length, width, rear_overhang } => {
                let (r, f, w) = (-rear_overhang as f32, (length - rear_overhang) as f32, (width / 2.0) as f32);
                vec![[r, -w, 0.0], [f, -w, 0.0], [f, w, 0.0], [r, w, 0.0], [r, -w, 0.0]]
            }
            Footprint::Disc { radius } => (0..=32)
                .map(|i| {
                    let a = i as f64 / 32.0 * std::f64::consts::TAU;
                    [(radius * a.cos()) as f32, (radius * a.sin()) as f32, 0.0]
                })
                .collect(),
        };
        rec.log_static(
            at("world/map/odom/base_link/footprint"),
            &LineStrips3D::new([outline]).with_colors([rgb(ROBOT)]).with_radii([0.015]),
        )?;
        rec.log_static(
            at("world/map/odom/base_link/heading"),
            &Arrows3D::from_vectors([[0.4, 0.0, 0.0]]).with_colors([rgb(ROBOT)]).with_radii([0.02]),
        )?;
        if root.is_empty() {
            crate::blueprint::send(&rec)?;
        }
        Ok(Self {
            rec,
            root,
            footprint,
            first_map: None,
            live: MapCopy::default(),
            trajectory: None,
            driven: DrawnPath::new("world/map/driven", ROBOT, 0.02, 0.01),
            truth_path: DrawnPath::new("world/map/truth", TRUTH, 0.015, 0.008),
            odom_path: DrawnPath::new("world/map/odom/odometry", ODOMETRY, 0.012, 0.008),
            map_to_odom: Pose2::default(),
            stats: PainterStats::default(),
        })
    }

    /// Entity path `p` under this painter's root.
    fn at(&self, p: &str) -> String {
        format!("{}{p}", self.root)
    }

    /// The recording stream.
    pub fn stream(&self) -> &RecordingStream {
        &self.rec
    }

    /// The robot's footprint.
    pub fn footprint(&self) -> Footprint {
        self.footprint
    }

    fn reject(&mut self, topic: &Topic, why: &str) -> re_sdk::RecordingStreamResult<()> {
        self.stats.rejected += 1;
        self.rec.log(
            self.at("log/viz"),
            &TextLog::new(format!("{} rejected: {why}", topic.name)).with_level(TextLogLevel::from(TextLogLevel::WARN)),
        )
    }

    /// Draws `m`, received on `topic` (at `log_time_ns`, used when the message has no stamp).
    /// An invalid message is counted and reported under `log/viz`, never drawn.
    pub fn show(&mut self, topic: &Topic, m: &AnyMessage, log_time_ns: u64) -> re_sdk::RecordingStreamResult<()> {
        let stamp = match m.header().stamp_ns {
            0 => log_time_ns,
            s => s,
        };
        self.rec.reset_time();
        self.rec.set_timestamp_nanos_since_epoch(ROBOT_TIME, stamp as i64);
        let r = match m {
            AnyMessage::Grid(g) => match self.follow(topic, g) {
                Ok(()) => self.grid(topic),
                Err(why) => return self.reject(topic, &why),
            },
            AnyMessage::VehicleState(s) => match s.validate() {
                Ok(()) if topic.name == topics::TRUTH.name => self.truth(s),
                Ok(()) if topic.name == topics::STATE.name => self.state(s),
                Ok(()) if topic.name == topics::ODOM.name => self.odometry(s),
                Ok(()) => Ok(()),
                Err(e) => return self.reject(topic, &e.to_string()),
            },
            AnyMessage::Trajectory(t) => self.trajectory(t),
            AnyMessage::PlanTree(t) => match t.validate() {
                Ok(()) => self.tree(t),
                Err(e) => return self.reject(topic, &e.to_string()),
            },
            AnyMessage::ParticleCloud(c) => match c.validate() {
                Ok(()) => self.particles(c),
                Err(e) => return self.reject(topic, &e.to_string()),
            },
            AnyMessage::Scan(s) => match s.info.validate() {
                Ok(()) => self.scan(s),
                Err(e) => return self.reject(topic, &e.to_string()),
            },
            AnyMessage::Goal(g) => match g.validate() {
                Ok(()) => self.goal(g),
                Err(e) => return self.reject(topic, &e.to_string()),
            },
            AnyMessage::DriveCommand(d) => self.drive(topic, d),
            AnyMessage::EStop(e) => self.estop(e),
            AnyMessage::TrackingState(t) => self.tracking(t),
            AnyMessage::ReplanRequest(r) => match r.validate() {
                Ok(()) => self.replan(r),
                Err(e) => return self.reject(topic, &e.to_string()),
            },
            AnyMessage::ClearRequest(c) => match c.validate() {
                Ok(()) => self.clear(c),
                Err(e) => return self.reject(topic, &e.to_string()),
            },
            AnyMessage::Status(s) => self.status(s),
            AnyMessage::Heartbeat(_) => Ok(()),
            AnyMessage::PoseEstimate(e) => match e.validate() {
                Ok(()) => self.pose_estimate(topic, e),
                Err(why) => return self.reject(topic, &why.to_string()),
            },
        };
        self.stats.drawn += 1;
        r
    }

    /// A map, or a map update (a rectangle) written over the copy of the map; why not.
    fn follow(&mut self, topic: &Topic, g: &Grid) -> Result<(), String> {
        if topic.name == topics::MAP.name {
            self.live.on_map(g.clone()).map_err(|e| e.to_string())?;
            self.first_map = Some(g.clone());
        } else {
            self.live.on_update(g).map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    /// The whole map as it stands, and what the scans found that the loaded map did not have.
    fn grid(&self, topic: &Topic) -> re_sdk::RecordingStreamResult<()> {
        let Some(g) = self.live.get() else { return Ok(()) };
        let (w, h) = (g.info.width, g.info.height);
        let cells: Vec<u8> = g.cells.iter().map(|&c| c as u8).collect();
        let o = g.info.origin;
        let map = GridMap::new(cells, ImageFormat::from_color_model([w, h], ColorModel::L, ChannelDatatype::U8), g.info.resolution as f32)
            .with_translation([o.x as f32, o.y as f32, 0.0])
            .with_rotation_axis_angle(RotationAxisAngle::new([0.0, 0.0, 1.0], Angle::from_radians(o.theta as f32)))
            .with_colormap(Colormap::RvizMap);
        self.rec.log(self.at("world/map"), &map)?;
        if topic.name == topics::MAP.name {
            return Ok(());
        }
        // what the scans found that the map did not have
        let Some(first) = &self.first_map else { return Ok(()) };
        let r = g.info.resolution;
        let (c, s) = (o.theta.cos(), o.theta.sin());
        let found: Vec<[f32; 3]> = g
            .cells
            .iter()
            .zip(&first.cells)
            .enumerate()
            .filter(|(_, (new, old))| **new >= 50 && **old < 50)
            .map(|(i, _)| {
                let (ix, iy) = ((i % w as usize) as f64 + 0.5, (i / w as usize) as f64 + 0.5);
                let (lx, ly) = (ix * r, iy * r);
                [(o.x + c * lx - s * ly) as f32, (o.y + s * lx + c * ly) as f32, 0.01]
            })
            .collect();
        self.rec.log(self.at("world/map/discovered"), &Points3D::new(found).with_colors([rgb(NEW)]).with_radii([(r * 0.5) as f32]))
    }

    fn state(&mut self, s: &VehicleState) -> re_sdk::RecordingStreamResult<()> {
        let p = s.pose;
        // base_link under odom: a state in `map` taken back through the correction
        let (x, y, theta) = match s.header.frame {
            Frame::Odom => (p.x, p.y, p.theta),
            _ => in_odom(&self.map_to_odom, &p),
        };
        self.rec.log(self.at("world/map/odom/base_link"), &pose_transform(x, y, theta))?;
        self.rec.log(self.at("plots/speed/measured"), &Scalars::single(s.v))?;
        self.rec.log(self.at("plots/steer/measured"), &Scalars::single(s.phi))?;
        if let Some(t) = &self.trajectory
            && let Some((cte, he)) = tracking_error(t, s)
        {
            self.rec.log(self.at("plots/error/cross_track"), &Scalars::single(cte))?;
            self.rec.log(self.at("plots/error/heading"), &Scalars::single(he))?;
        }
        match self.driven.add(p.x, p.y, s.header.stamp_ns) {
            Some((entity, strip)) => self.rec.log(self.at(entity), &strip),
            None => Ok(()),
        }
    }

    /// Wheel odometry: its path in `odom` (drawn through the current correction, so its drift
    /// from the estimate shows).
    fn odometry(&mut self, s: &VehicleState) -> re_sdk::RecordingStreamResult<()> {
        match self.odom_path.add(s.pose.x, s.pose.y, s.header.stamp_ns) {
            Some((entity, strip)) => self.rec.log(self.at(entity), &strip),
            None => Ok(()),
        }
    }

    /// The localisation's particles, each an arrow along its heading.
    fn particles(&mut self, c: &ParticleCloud) -> re_sdk::RecordingStreamResult<()> {
        // low, under the robot's outline and the paths (a cloud tight about the robot hid its outline)
        let origins: Vec<[f32; 3]> = c.particles.iter().map(|p| [p.x, p.y, 0.004]).collect();
        let vectors: Vec<[f32; 3]> = c
            .particles
            .iter()
            .map(|p| [(PARTICLE_ARROW * (p.theta as f64).cos()) as f32, (PARTICLE_ARROW * (p.theta as f64).sin()) as f32, 0.0])
            .collect();
        let arrows = Arrows3D::from_vectors(vectors).with_origins(origins).with_colors([rgb(PARTICLE)]).with_radii([0.003]);
        self.rec.log(self.at("world/map/particles"), &arrows)?;
        self.rec.log(self.at("plots/localisation/particles_shown"), &Scalars::single(c.particles.len() as f64))
    }

    /// The localisation's estimate: its 2σ position ellipse (or an initial pose's marker), the
    /// spreads and the map → odom correction, as the `map` → `odom` transform and as plots.
    fn pose_estimate(&mut self, topic: &Topic, e: &merlin_interfaces::PoseEstimate) -> re_sdk::RecordingStreamResult<()> {
        let (p, c) = (e.pose, e.covariance);
        if topic.name == topics::INITIAL_POSE.name {
            return self.rec.log(
                self.at("world/map/initial_pose"),
                &Arrows3D::from_vectors([[0.4 * p.theta.cos() as f32, 0.4 * p.theta.sin() as f32, 0.0]])
                    .with_origins([[p.x as f32, p.y as f32, 0.03]])
                    .with_colors([rgb(GOAL)]),
            );
        }
        // the ellipse of the position's covariance: its axes from the 2 x 2 block's eigenvalues
        let (a, b, d) = (c[0], c[1], c[4]);
        let mid = (a + d) / 2.0;
        let rad = (((a - d) / 2.0).powi(2) + b * b).sqrt();
        let (l1, l2) = ((mid + rad).max(0.0).sqrt() * 2.0, (mid - rad).max(0.0).sqrt() * 2.0);
        let angle = 0.5 * (2.0 * b).atan2(a - d);
        let ring: Vec<[f32; 3]> = (0..=36)
            .map(|k| {
                let t = k as f64 * std::f64::consts::TAU / 36.0;
                let (u, v) = (l1 * t.cos(), l2 * t.sin());
                [(p.x + u * angle.cos() - v * angle.sin()) as f32, (p.y + u * angle.sin() + v * angle.cos()) as f32, 0.03]
            })
            .collect();
        self.rec.log(self.at("world/map/estimate"), &LineStrips3D::new([ring]).with_colors([rgb(ORANGE)]).with_radii([0.005]))?;
        self.rec.log(self.at("plots/localisation/sigma_xy"), &Scalars::single((c[0] + c[4]).max(0.0).sqrt()))?;
        self.rec.log(self.at("plots/localisation/sigma_theta"), &Scalars::single(c[8].max(0.0).sqrt()))?;
        self.rec.log(self.at("plots/localisation/particles"), &Scalars::single(e.particles as f64))?;
        let m = e.map_to_odom;
        self.map_to_odom = m;
        self.rec.log(self.at("world/map/odom"), &pose_transform(m.x, m.y, m.theta))?;
        self.rec.log(self.at("plots/localisation/map_to_odom/x"), &Scalars::single(m.x))?;
        self.rec.log(self.at("plots/localisation/map_to_odom/y"), &Scalars::single(m.y))?;
        self.rec.log(self.at("plots/localisation/map_to_odom/theta"), &Scalars::single(m.theta))
    }

    fn truth(&mut self, s: &VehicleState) -> re_sdk::RecordingStreamResult<()> {
        match self.truth_path.add(s.pose.x, s.pose.y, s.header.stamp_ns) {
            Some((entity, strip)) => self.rec.log(self.at(entity), &strip),
            None => Ok(()),
        }
    }

    fn trajectory(&mut self, t: &Trajectory) -> re_sdk::RecordingStreamResult<()> {
        if t.points.is_empty() {
            self.trajectory = None;
            self.rec.log(self.at("world/map/trajectory"), &Clear::recursive())?;
            return self.rec.log(self.at("log/planning"), &TextLog::new(format!("plan {}: hold (stop and wait)", t.info.plan_id)));
        }
        // one strip per driving direction: forward green, reverse orange
        let mut strips: Vec<Vec<[f32; 3]>> = Vec::new();
        let mut colors = Vec::new();
        for (i, p) in t.points.iter().enumerate() {
            let q = [p.x as f32, p.y as f32, 0.03];
            if i == 0 || p.cusp {
                if let Some(last) = strips.last().and_then(|s| s.last()).copied() {
                    strips.push(vec![last]);
                } else {
                    strips.push(Vec::new());
                }
                colors.push(rgb(if p.v < 0.0 { ORANGE } else { GREEN }));
            }
            if let Some(s) = strips.last_mut() {
                s.push(q);
            }
        }
        self.trajectory = Some(t.clone());
        self.rec.log(self.at("world/map/trajectory"), &LineStrips3D::new(strips).with_colors(colors).with_radii([0.02]))
    }

    fn tree(&mut self, t: &PlanTree) -> re_sdk::RecordingStreamResult<()> {
        self.rec.log(self.at("world/map/tree"), &Clear::recursive())?;
        for (b, batch) in t.edges.chunks(TREE_BATCH).enumerate() {
            let last = batch.last().map_or(0, |e| e.iteration);
            self.rec.set_time_sequence(PLAN_ITER, last as i64);
            let strips: Vec<Vec<[f32; 3]>> = batch.iter().map(|e| e.points.iter().map(|p| [p[0], p[1], 0.005]).collect()).collect();
            self.rec.log(
                self.at(&format!("world/map/tree/edges/{b:04}")),
                &LineStrips3D::new(strips).with_colors([rgb(TREE)]).with_radii([0.004]),
            )?;
            if t.info.with_samples {
                let samples: Vec<[f32; 3]> = batch.iter().map(|e| [e.sample[0], e.sample[1], 0.006]).collect();
                self.rec.log(
                    self.at(&format!("world/map/tree/samples/{b:04}")),
                    &Points3D::new(samples).with_colors([rgb(SAMPLE)]).with_radii([0.02]),
                )?;
            }
        }
        self.rec.disable_timeline(PLAN_ITER);
        let cut = if t.edges.len() as u64 == t.info.edges_total { String::new() } else { format!(" (first {} shown)", t.edges.len()) };
        self.rec.log(
            self.at("log/planning"),
            &TextLog::new(format!(
                "plan {}: tree of {} edges in {} iterations{cut}",
                t.info.plan_id, t.info.edges_total, t.info.iterations
            )),
        )
    }

    fn scan(&mut self, s: &Scan) -> re_sdk::RecordingStreamResult<()> {
        let i = &s.info;
        let hits: Vec<[f32; 3]> = s
            .ranges
            .iter()
            .enumerate()
            .filter(|(_, r)| r.is_finite() && **r >= i.range_min && **r <= i.range_max)
            .map(|(k, r)| {
                let a = i.angle_min + k as f32 * i.angle_increment;
                [r * a.cos(), r * a.sin(), 0.05]
            })
            .collect();
        self.rec.log(self.at("world/map/odom/base_link/scan"), &Points3D::new(hits).with_colors([rgb(NEW)]).with_radii([0.015]))
    }

    fn goal(&mut self, g: &Goal) -> re_sdk::RecordingStreamResult<()> {
        let (x, y, t) = (g.pose.x as f32, g.pose.y as f32, g.pose.theta as f32);
        let circle: Vec<[f32; 3]> = (0..=48)
            .map(|i| {
                let a = i as f32 / 48.0 * std::f32::consts::TAU;
                [x + g.pos_tol as f32 * a.cos(), y + g.pos_tol as f32 * a.sin(), 0.01]
            })
            .collect();
        self.rec.log(self.at("world/map/goal/region"), &LineStrips3D::new([circle]).with_colors([rgb(GOAL)]).with_radii([0.01]))?;
        self.rec.log(
            self.at("world/map/goal/pose"),
            &Arrows3D::from_vectors([[0.5 * t.cos(), 0.5 * t.sin(), 0.0]])
                .with_origins([[x, y, 0.01]])
                .with_colors([rgb(GOAL)])
                .with_radii([0.025]),
        )
    }

    /// A recovery of the planning node: the circle mapping is asked to forget its findings in.
    fn clear(&mut self, c: &ClearRequest) -> re_sdk::RecordingStreamResult<()> {
        let (x, y, r) = (c.x as f32, c.y as f32, c.radius as f32);
        let circle: Vec<[f32; 3]> = (0..=48)
            .map(|i| {
                let a = i as f32 / 48.0 * std::f32::consts::TAU;
                [x + r * a.cos(), y + r * a.sin(), 0.02]
            })
            .collect();
        self.rec.log(self.at("world/map/recovery/clear"), &LineStrips3D::new([circle]).with_colors([rgb(RECOVERY)]).with_radii([0.015]))?;
        let text = format!("mapping asked to forget its findings within {:.1} m of ({:.2}, {:.2})", c.radius, c.x, c.y);
        self.rec.log(self.at("log/recovery"), &TextLog::new(text).with_level(level(Level::Warn)))
    }

    /// The tracker's commands (`command`) and an operator's (`teleop`) beside each other.
    fn drive(&mut self, topic: &Topic, d: &DriveCommand) -> re_sdk::RecordingStreamResult<()> {
        let who = if topic.name == topics::TELEOP.name { "teleop" } else { "command" };
        self.rec.log(self.at(&format!("plots/speed/{who}")), &Scalars::single(d.speed))?;
        self.rec.log(self.at(&format!("plots/steer/{who}")), &Scalars::single(d.steer))
    }

    /// An e-stop as a step in a plot (1 engaged, 0 released) and a line of the log.
    fn estop(&mut self, e: &merlin_interfaces::EStop) -> re_sdk::RecordingStreamResult<()> {
        self.rec.log(self.at("plots/estop"), &Scalars::single(if e.engaged { 1.0 } else { 0.0 }))?;
        let what = if e.engaged { "e-stop engaged" } else { "e-stop released" };
        let level = if e.engaged { TextLogLevel::ERROR } else { TextLogLevel::INFO };
        self.rec
            .log(self.at("log/estop"), &TextLog::new(format!("{what} by {}: {}", e.source, e.reason)).with_level(TextLogLevel::from(level)))
    }

    /// The tracker's own view: its stage (1 feedback, 2 manoeuvre, 3 replan) and errors.
    fn tracking(&mut self, t: &TrackingState) -> re_sdk::RecordingStreamResult<()> {
        self.rec.log(self.at("plots/tracker/stage"), &Scalars::single(f64::from(t.stage)))?;
        self.rec.log(self.at("plots/tracker/cross_track"), &Scalars::single(t.cross_track))?;
        self.rec.log(self.at("plots/tracker/heading"), &Scalars::single(t.heading))?;
        self.rec.log(self.at("plots/tracker/along"), &Scalars::single(t.along))
    }

    fn replan(&mut self, r: &ReplanRequest) -> re_sdk::RecordingStreamResult<()> {
        let text =
            format!("replan asked at ({:.2}, {:.2}): {:?}, attempt {}, trajectory {}", r.pose.x, r.pose.y, r.reason, r.attempt, r.plan_id);
        self.rec.log(self.at("log/replan"), &TextLog::new(text).with_level(level(Level::Warn)))
    }

    fn status(&mut self, s: &Status) -> re_sdk::RecordingStreamResult<()> {
        let node = s.node.to_string();
        let node = if node.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') && !node.is_empty() {
            node
        } else {
            "unnamed".into()
        };
        self.rec.log(self.at(&format!("log/{node}")), &TextLog::new(format!("[{}] {}", s.code, s.reason)).with_level(level(s.level)))
    }
}

/// Signed cross-track error [m] (positive: the robot is left of the path) and heading error
/// [rad] of `s` against the nearest point of `t`.
pub fn tracking_error(t: &Trajectory, s: &VehicleState) -> Option<(f64, f64)> {
    let (x, y) = (s.pose.x, s.pose.y);
    let p = t.points.iter().min_by(|a, b| (a.x - x).hypot(a.y - y).total_cmp(&(b.x - x).hypot(b.y - y)))?;
    let (c, sn) = (p.theta.cos(), p.theta.sin());
    let cte = -sn * (x - p.x) + c * (y - p.y);
    let he = (s.pose.theta - p.theta + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    Some((cte, he))
}

/// Draws every message of `recording` in order, at its recorded stamps; returns the counters.
pub fn paint_recording(painter: &mut Painter, recording: &merlin_recorder::file::Recording) -> re_sdk::RecordingStreamResult<PainterStats> {
    for r in &recording.messages {
        painter.show(r.topic, &r.message, r.log_time_ns)?;
    }
    Ok(painter.stats.clone())
}

#[cfg(test)]
mod tests {
    use super::*;
    use merlin_interfaces::{Pose2, TrajectoryHeader, TrajectoryPoint};

    #[test]
    fn a_state_in_map_is_taken_back_into_odom_through_the_correction() {
        // odom is map turned by 90 degrees and shifted by (1, 2): the robot at (1, 3) in map,
        // facing +x, stands at (1, 0) in odom facing -y
        let m = Pose2 { x: 1.0, y: 2.0, theta: std::f64::consts::FRAC_PI_2 };
        let (x, y, theta) = in_odom(&m, &Pose2 { x: 1.0, y: 3.0, theta: 0.0 });
        assert!((x - 1.0).abs() < 1e-12 && y.abs() < 1e-12 && (theta + std::f64::consts::FRAC_PI_2).abs() < 1e-12, "{x} {y} {theta}");
        // and composing the correction with it gives the state again
        let (s, c) = m.theta.sin_cos();
        assert!((m.x + c * x - s * y - 1.0).abs() < 1e-12 && (m.y + s * x + c * y - 3.0).abs() < 1e-12);
    }

    #[test]
    fn tracking_error_is_signed() {
        let points = (0..10).map(|i| TrajectoryPoint { x: i as f64 * 0.1, ..Default::default() }).collect();
        let t = Trajectory { info: TrajectoryHeader::default(), points };
        let s = VehicleState { pose: Pose2 { x: 0.5, y: 0.2, theta: 0.1 }, ..Default::default() };
        let (cte, he) = tracking_error(&t, &s).unwrap();
        assert!((cte - 0.2).abs() < 1e-9 && (he - 0.1).abs() < 1e-9, "{cte} {he}");
        let s = VehicleState { pose: Pose2 { x: 0.5, y: -0.3, theta: -3.0 }, ..Default::default() };
        let (cte, he) = tracking_error(&t, &s).unwrap();
        assert!((cte + 0.3).abs() < 1e-9 && (he + 3.0).abs() < 1e-9, "right of the path is negative: {cte} {he}");
    }
}
