//! A controller in closed loop with the simulated rover ([`SimVehicle`]: servo lag, steering
//! bias, wheel slip, quantised commands, localisation noise), measured against the truth: the
//! tests' and `merlin bench-track`'s experiment.
//!
//! The controller runs at its rate on the localised state; the rover integrates at its own. The
//! cross-track error is the true position's against the trajectory being followed; a collision
//! is the true footprint (without safety margin) touching an obstacle, which ends the run. A
//! replan request is answered by `replanner` at once (the robot stands meanwhile, so simulated
//! time lost planning would only add standing time).
//!
//! With [`Episode::localise`], the controller drives on `merlin-localisation`'s estimate instead:
//! the filter gets the rover's wheel odometry at the rover's rate and its range scans every 0.1 s
//! (as the sim publishes them), starts from the start pose as an initial pose (or globally: until
//! the filter is localised, the controller drives on the simulator's pose, as an operator who sees
//! the robot would), and the estimate is measured against the truth at every scan, beside odometry
//! alone.

pub use merlin_bridge::Push;
use merlin_bridge::{Actuation, Limits, SimConfig, SimVehicle};
use merlin_interfaces::TrajectoryPoint;
use merlin_planner::{Goal, Robot, State};
use merlin_world::CollisionChecker;
use serde::Serialize;

use merlin_interfaces::{Frame, Header, Pose2, PoseEstimate, ScanHeader, VehicleState};
use merlin_localisation::{LocalisationConfig, LocalisationNode, Se2};
use merlin_tracking::path::errors_at;
use merlin_tracking::{Controller, Input, Phase};
use merlin_world::OccupancyGrid;

/// The truth's place on the trajectory being followed, across its segments: the nearest point
/// (distance plus half the heading difference, so the passes before and after a cusp are told
/// apart) searched forward from the last place until it is a metre worse.
#[derive(Debug, Default)]
struct Measure {
    points: Vec<TrajectoryPoint>,
    idx: usize,
}

impl Measure {
    fn cross_track(&mut self, x: f64, y: f64, theta: f64) -> Option<f64> {
        let cost = |p: &TrajectoryPoint| (p.x - x).hypot(p.y - y) + 0.5 * merlin_tracking::path::wrap(theta - p.theta).abs();
        let mut best = (self.idx, f64::INFINITY);
        for (i, p) in self.points.iter().enumerate().skip(self.idx) {
            let c = cost(p);
            if c < best.1 {
                best = (i, c);
            } else if c > best.1 + 1.0 {
                break;
            }
        }
        self.idx = best.0;
        self.points.get(self.idx).map(|p| errors_at(p, x, y, theta).cross_track)
    }
}

/// One run's setting.
#[derive(Debug, Clone)]
pub struct Episode<'a> {
    /// The robot.
    pub robot: &'a Robot,
    /// The rover's model mismatch and noise (its seed makes the run's noise).
    pub sim: SimConfig,
    /// The real footprint against the true world, for collisions.
    pub truth: &'a CollisionChecker,
    /// The goal region.
    pub goal: Goal,
    /// Start state.
    pub start: State,
    /// The trajectory to follow.
    pub points: Vec<TrajectoryPoint>,
    /// Control rate [Hz].
    pub rate_hz: f64,
    /// Give up after this long [s].
    pub time_limit: f64,
    /// Forced deviations.
    pub pushes: Vec<Push>,
    /// Drive on the localisation's estimate instead of the sim's localised state.
    pub localise: Option<&'a Localise>,
}

/// The localisation of an episode: its parameters and the map it localises on.
#[derive(Debug, Clone)]
pub struct Localise {
    /// The filter's parameters (its seed is the run's).
    pub cfg: LocalisationConfig,
    /// The map.
    pub map: OccupancyGrid,
    /// Start without an initial pose (particles over the free space).
    pub global: bool,
}

/// The localisation's errors over a run, each against the truth at every scan.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LocStats {
    /// RMS position error of the estimate [m].
    pub rms: f64,
    /// Largest position error [m].
    pub max: f64,
    /// RMS heading error [rad].
    pub heading_rms: f64,
    /// RMS position error of wheel odometry alone from the start [m].
    pub odom_rms: f64,
    /// Largest position error of odometry alone [m].
    pub odom_max: f64,
    /// Simulated time until the estimate was first within 0.2 m and 0.2 rad and localised [s].
    pub converged_after: Option<f64>,
    /// After each push (a kidnap the odometry does not see): the time until the estimate was
    /// within 0.2 m and 0.2 rad again and localised [s] (None: never). Errors between a push and
    /// its recovery count in no RMS.
    pub recovered_after: Vec<Option<f64>>,
    /// Wall-clock time of each scan's update [s] (a benchmark's, not a test's).
    #[serde(skip)]
    pub update_seconds: Vec<f64>,
}

/// The filter in the loop and its bookkeeping.
struct InLoop {
    node: LocalisationNode,
    /// The state in `map` while the filter is localised (None: not localised now).
    state: Option<VehicleState>,
    /// The filter has been localised at some time (a later `None` is a lost robot's).
    was_localised: bool,
    /// The last pose the node published.
    published: Option<Pose2>,
    /// Started without an initial pose.
    global: bool,
    odom_start: Se2,
    start: Se2,
    sums: [f64; 3],
    n: usize,
    stats: LocStats,
    /// The push being recovered from, when.
    kidnapped_at: Option<f64>,
}

impl InLoop {
    fn new(l: &Localise, seed: u64, start: State) -> Self {
        let mut node = LocalisationNode::new(LocalisationConfig { seed, ..l.cfg }, l.global);
        node.on_map(l.map.clone());
        let s = Se2::new(start.x, start.y, start.theta);
        if !l.global {
            node.on_initial_pose(&PoseEstimate { pose: Pose2::from(s), ..Default::default() });
        }
        Self {
            node,
            state: None,
            was_localised: false,
            published: None,
            global: l.global,
            odom_start: s,
            start: s,
            sums: [0.0; 3],
            n: 0,
            stats: LocStats::default(),
            kidnapped_at: None,
        }
    }

    /// The rover was pushed at `t`.
    fn kidnapped(&mut self, t: f64) {
        if self.kidnapped_at.is_some() {
            self.stats.recovered_after.push(None);
        }
        self.kidnapped_at = Some(t);
    }

    /// The readings after simulator step `step` (of `sim.dt()` each): odometry, and a scan every
    /// `scan_steps` steps.
    fn sense(&mut self, step: usize, scan_steps: usize, sim: &mut SimVehicle, ep: &Episode) {
        let t = step as f64 * sim.dt();
        self.odom(t, sim);
        if step.is_multiple_of(scan_steps) {
            self.scan(t, sim, &ep.sim, ep.truth.world());
        }
    }

    /// One odometry reading at `t`.
    fn odom(&mut self, t: f64, sim: &SimVehicle) {
        let (o, v) = sim.odometry();
        let header = Header { stamp_ns: (t * 1e9) as u64, seq: 0, frame: Frame::Odom };
        let msg = VehicleState { header, pose: Pose2 { x: o.x, y: o.y, theta: o.theta }, v, phi: o.phi };
        // the node publishes the state only while localised: a lost robot's tracker gets none
        self.state = None;
        for a in self.node.on_odom(&msg) {
            if let merlin_localisation::Action::State(s) = a {
                (self.state, self.was_localised) = (Some(s), true);
            }
        }
    }

    /// One scan at `t`, measured against the truth.
    fn scan(&mut self, t: f64, sim: &mut SimVehicle, cfg: &SimConfig, world: &merlin_world::World) {
        let ranges = sim.scan(world);
        let n = cfg.beams.max(1);
        let info = ScanHeader {
            header: Header { stamp_ns: (t * 1e9) as u64, seq: 0, frame: Frame::BaseLink },
            angle_min: (-cfg.fov / 2.0) as f32,
            angle_increment: if n > 1 { (cfg.fov / (n - 1) as f64) as f32 } else { 0.0 },
            range_min: 0.02,
            range_max: cfg.range_max as f32,
        };
        let t0 = std::time::Instant::now();
        let actions = self.node.on_scan(&info, &ranges);
        self.stats.update_seconds.push(t0.elapsed().as_secs_f64());
        // what the node publishes is judged (a standing robot's last pose stands)
        for a in actions {
            if let merlin_localisation::Action::Pose(p) = a {
                self.published = Some(p.pose);
            }
        }
        let truth = sim.truth();
        let Some(e) = self.published else { return };
        let (pe, he) = ((e.x - truth.x).hypot(e.y - truth.y), merlin_tracking::path::wrap(e.theta - truth.theta).abs());
        let good = pe < 0.2 && he < 0.2 && self.node.is_localised();
        if self.stats.converged_after.is_none() {
            if good {
                self.stats.converged_after = Some(t);
            } else {
                return; // errors count from convergence on
            }
        }
        if let Some(k) = self.kidnapped_at {
            if !good {
                return;
            }
            self.stats.recovered_after.push(Some(t - k));
            self.kidnapped_at = None;
        }
        let o = sim.odometry().0;
        let dead = self.start.compose(&self.odom_start.between(&Se2::new(o.x, o.y, o.theta)));
        let oe = (dead.x - truth.x).hypot(dead.y - truth.y);
        self.sums[0] += pe * pe;
        self.sums[1] += he * he;
        self.sums[2] += oe * oe;
        self.n += 1;
        self.stats.max = self.stats.max.max(pe);
        self.stats.odom_max = self.stats.odom_max.max(oe);
    }

    fn finish(mut self) -> LocStats {
        if self.kidnapped_at.is_some() {
            self.stats.recovered_after.push(None);
        }
        let n = self.n.max(1) as f64;
        (self.stats.rms, self.stats.heading_rms, self.stats.odom_rms) =
            ((self.sums[0] / n).sqrt(), (self.sums[1] / n).sqrt(), (self.sums[2] / n).sqrt());
        self.stats
    }
}

/// What a run did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Outcome {
    /// Stopped at the end with the goal region reached and no collision.
    pub reached: bool,
    /// The controller said it reached the end.
    pub finished: bool,
    /// Distance of the true final position from the goal (the paper's A_S) [m].
    pub a_s: f64,
    /// Heading error at the end [rad].
    pub final_heading: f64,
    /// RMS cross-track error of the true position while tracking [m].
    pub rms_cte: f64,
    /// Largest |cross-track error| [m].
    pub max_cte: f64,
    /// Simulated time to the end (or to giving up) [s].
    pub time: f64,
    /// Stage-2 manoeuvres.
    pub corrections: u32,
    /// Stage-3 replans.
    pub replans: u32,
    /// Whether the true footprint touched an obstacle.
    pub collided: bool,
    /// The true pose (x, y, θ) of the first collision.
    pub collision_at: Option<[f64; 3]>,
    /// Distance driven in reverse [m].
    pub reversed: f64,
    /// The phases seen, in order (each once per stretch).
    pub phases: Vec<Phase>,
    /// The localisation's errors, when it was in the loop.
    pub localisation: Option<LocStats>,
}

/// Runs `ctrl` on `ep`; `replanner` answers replan requests from a state.
pub fn run(ctrl: &mut dyn Controller, ep: &Episode, replanner: &mut dyn FnMut(State) -> Option<Vec<TrajectoryPoint>>) -> Outcome {
    let mut sim = SimVehicle::new(ep.robot.clone(), ep.sim, ep.start);
    let limits = Limits::of(ep.robot);
    ctrl.set_trajectory(ep.points.clone());
    let mut measure = Measure { points: ep.points.clone(), idx: 0 };
    let period = 1.0 / ep.rate_hz;
    let steps = ((period / sim.dt()).round() as usize).max(1);
    let (mut t, mut sum_sq, mut n) = (0.0, 0.0, 0usize);
    let mut out = Outcome::default();
    let mut pushes = ep.pushes.clone();
    let mut filter = ep.localise.map(|l| InLoop::new(l, ep.sim.seed, ep.start));
    let scan_steps = ((0.1 / sim.dt()).round() as usize).max(1);
    if let Some(f) = &mut filter {
        f.odom(0.0, &sim);
        f.scan(0.0, &mut sim, &ep.sim, ep.truth.world());
    }
    let mut step_count = 0usize;
    while t < ep.time_limit {
        if let Some(i) = pushes.iter().position(|p| p.at <= t) {
            let p = pushes.remove(i);
            sim.push(p.dx, p.dy, p.dtheta);
            if let Some(f) = &mut filter {
                f.kidnapped(t);
            }
        }
        let s = match &filter {
            Some(f) => match f.state {
                Some(st) => State::new(st.pose.x, st.pose.y, st.pose.theta, st.phi),
                // a global start, not localised yet: an operator who sees the robot drives it
                // along the path (the simulator's pose) until the filter has found itself, so the
                // filter's time to converge is one of driving, as a robot's first minute would be
                None if f.global && !f.was_localised => sim.localised(),
                // lost: no state, so the tracker commands nothing and the robot stands until the
                // filter has found itself again (the graph's tracker stops on a stale state)
                None => {
                    for _ in 0..steps {
                        sim.step(Actuation { speed: 0.0, steer: 0.0 });
                        step_count += 1;
                        filter.as_mut().expect("in the loop").sense(step_count, scan_steps, &mut sim, ep);
                    }
                    t += period;
                    continue;
                }
            },
            None => sim.localised(),
        };
        let o = ctrl.update(&Input { x: s.x, y: s.y, theta: s.theta, phi: s.phi, dt: period });
        if out.phases.last() != Some(&o.phase) {
            out.phases.push(o.phase);
        }
        if o.replan {
            let mut from = s;
            from.phi = sim.odometry().0.phi;
            match replanner(from) {
                Some(points) => {
                    ctrl.set_trajectory(points.clone());
                    measure = Measure { points, idx: 0 };
                }
                None => break,
            }
        }
        match ctrl.phase() {
            Phase::Following | Phase::Correcting => {
                let truth = sim.truth();
                if let Some(e) = measure.cross_track(truth.x, truth.y, truth.theta) {
                    sum_sq += e * e;
                    n += 1;
                    out.max_cte = out.max_cte.max(e.abs());
                }
            }
            Phase::Reached => {
                out.finished = true;
                break;
            }
            Phase::Idle | Phase::Holding | Phase::Replanning => {}
        }
        let cmd: Actuation = limits.clamp(o.speed, o.steer);
        for _ in 0..steps {
            sim.step(cmd);
            step_count += 1;
            if let Some(f) = &mut filter {
                f.sense(step_count, scan_steps, &mut sim, ep);
            }
            let truth = sim.truth();
            if cmd.speed < 0.0 {
                out.reversed += -cmd.speed * sim.dt();
            }
            if !out.collided && !ep.truth.is_valid(truth.x, truth.y, truth.theta) {
                out.collided = true;
                out.collision_at = Some([truth.x, truth.y, truth.theta]);
            }
        }
        t += period;
        if out.collided {
            break;
        }
    }
    out.localisation = filter.map(InLoop::finish);
    let f = sim.truth();
    out.time = t;
    out.a_s = (f.x - ep.goal.x).hypot(f.y - ep.goal.y);
    out.final_heading = merlin_tracking::path::wrap(f.theta - ep.goal.theta);
    out.rms_cte = if n > 0 { (sum_sq / n as f64).sqrt() } else { 0.0 };
    let counts = ctrl.counts();
    (out.corrections, out.replans) = (counts.corrections, counts.replans);
    let heading_ok = ep.goal.yaw_tol.is_none_or(|tol| out.final_heading.abs() <= tol);
    out.reached = out.finished && !out.collided && out.a_s <= ep.goal.pos_tol && heading_ok;
    out
}

#[cfg(test)]
mod tests;
