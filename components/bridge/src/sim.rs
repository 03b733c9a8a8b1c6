//! The simulated rover of the `sim` backend: the single-track model integrated at a fixed rate,
//! with the steering servo's regulation time, quantised commands, wheel slip, a steering bias,
//! odometry noise, and a range sensor against a ground-truth world.

use merlin_planner::model::advance;
use merlin_planner::{Robot, State};
use merlin_world::World;
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::Actuation;

/// The simulation's model mismatch and sensors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// Integration rate [Hz] (at least 100).
    pub rate_hz: f64,
    /// Regulation time of the steering servo [s]: φ follows the command as dφ/dt = (φ_s − φ)/T.
    pub servo_time: f64,
    /// Speed quantisation of the motor controller [m/s] (0: none).
    pub speed_quantum: f64,
    /// Steering quantisation of the servo [rad] (0: none).
    pub steer_quantum: f64,
    /// Constant steering bias of the real wheels [rad].
    pub steer_bias: f64,
    /// Wheel slip: the ground speed is (1 − slip) times the wheel speed.
    pub slip: f64,
    /// Standard deviation of odometry noise per metre driven [m/√m].
    pub odom_noise: f64,
    /// Resolution of the wheel encoders [m of travel per tick]: the odometry counts whole ticks
    /// (0: continuous).
    pub odom_tick: f64,
    /// Standard deviation of the localised position the bridge reports as the state, where the
    /// sim stands in for localisation (`--pose sim`) [m].
    pub pose_noise: f64,
    /// Standard deviation of the localised heading [rad].
    pub heading_noise: f64,
    /// Number of range-sensor beams.
    pub beams: usize,
    /// Field of view of the range sensor [rad], centred ahead.
    pub fov: f64,
    /// Longest range [m].
    pub range_max: f64,
    /// Standard deviation of range noise [m].
    pub range_noise: f64,
    /// Probability that a beam returns nothing (a dropout: reported as no return, infinite).
    pub scan_dropout: f64,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for SimConfig {
    /// The model mismatch of the tracking benchmark: servo 0.1 s, bias 2°, slip 5 %, quantised
    /// commands, odometry noise.
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            servo_time: 0.1,
            speed_quantum: 0.01,
            steer_quantum: 1f64.to_radians(),
            steer_bias: 2f64.to_radians(),
            slip: 0.05,
            odom_noise: 0.01,
            odom_tick: 0.001,
            pose_noise: 0.005,
            heading_noise: 0.002,
            beams: 181,
            fov: std::f64::consts::PI,
            range_max: 8.0,
            range_noise: 0.01,
            scan_dropout: 0.02,
            seed: 1,
        }
    }
}

impl SimConfig {
    /// Checks every number, naming the field (`sim.<field>`).
    pub fn validate(&self) -> Result<(), String> {
        if !(self.rate_hz.is_finite() && self.rate_hz >= 100.0) {
            return Err(format!("sim.rate_hz: must be at least 100, got {}", self.rate_hz));
        }
        for (name, v) in [
            ("servo_time", self.servo_time),
            ("speed_quantum", self.speed_quantum),
            ("steer_quantum", self.steer_quantum),
            ("odom_noise", self.odom_noise),
            ("odom_tick", self.odom_tick),
            ("pose_noise", self.pose_noise),
            ("heading_noise", self.heading_noise),
            ("range_noise", self.range_noise),
            ("fov", self.fov),
            ("range_max", self.range_max),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("sim.{name}: must be a finite number >= 0, got {v}"));
            }
        }
        if !self.steer_bias.is_finite() {
            return Err(format!("sim.steer_bias: must be finite, got {}", self.steer_bias));
        }
        if !(0.0..=1.0).contains(&self.scan_dropout) {
            return Err(format!("sim.scan_dropout: must be in [0, 1], got {}", self.scan_dropout));
        }
        if !(0.0..1.0).contains(&self.slip) {
            return Err(format!("sim.slip: must be in [0, 1), got {}", self.slip));
        }
        Ok(())
    }
}

/// A shove of the true pose (a forced deviation, for tests and `merlin bench-track`): at `at`
/// seconds, by (dx, dy) in the world frame, turned by `dtheta`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Push {
    /// When [s].
    pub at: f64,
    /// Shift x [m].
    pub dx: f64,
    /// Shift y [m].
    pub dy: f64,
    /// Turn [rad].
    pub dtheta: f64,
}

impl Push {
    /// Parses `T,DX,DY,DTHETA` (the `--push` option); the error names the option.
    pub fn parse(s: &str) -> Result<Self, String> {
        let v: Vec<f64> = s
            .split(',')
            .map(|t| t.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| format!("--push: {s:?} is not T,DX,DY,DTHETA"))?;
        match v[..] {
            [at, dx, dy, dtheta] if v.iter().all(|n| n.is_finite()) && at >= 0.0 => Ok(Self { at, dx, dy, dtheta }),
            _ => Err(format!("--push: {s:?} is not T,DX,DY,DTHETA of finite numbers with T >= 0")),
        }
    }
}

/// What the simulated rover physically is at one instant: its true state and its odometry's
/// estimate, `[x, y, theta, phi]` each. A bridge saves it every step (`--state-file`), so a
/// bridge that was killed and restarted drives on the same rover from where it stood, as a real
/// bridge would find the real robot where its motor controller stopped it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimSnapshot {
    /// The true state.
    pub truth: [f64; 4],
    /// The odometry estimate.
    pub odom: [f64; 4],
}

impl SimSnapshot {
    /// Refuses non-finite numbers (a snapshot is read from a file).
    pub fn validate(&self) -> Result<(), String> {
        if self.truth.iter().chain(&self.odom).all(|v| v.is_finite()) { Ok(()) } else { Err("a state is not finite".into()) }
    }
}

fn state_of(v: [f64; 4]) -> State {
    State::new(v[0], v[1], v[2], v[3])
}

fn array_of(s: State) -> [f64; 4] {
    [s.x, s.y, s.theta, s.phi]
}

/// The simulated rover.
#[derive(Debug)]
pub struct SimVehicle {
    cfg: SimConfig,
    robot: Robot,
    truth: State,
    odom: State,
    speed: f64,
    /// Wheel travel not yet counted as a whole encoder tick [m].
    tick_residual: f64,
    rng: ChaCha8Rng,
}

fn quantise(v: f64, q: f64) -> f64 {
    if q > 0.0 { (v / q).round() * q } else { v }
}

impl SimVehicle {
    /// A rover at `start` (truth and odometry agree at the start).
    pub fn new(robot: Robot, cfg: SimConfig, start: State) -> Self {
        Self { rng: ChaCha8Rng::seed_from_u64(cfg.seed), cfg, robot, truth: start, odom: start, speed: 0.0, tick_residual: 0.0 }
    }

    /// The rover of `snapshot`, standing (its motors stopped while no bridge drove them).
    pub fn resume(robot: Robot, cfg: SimConfig, snapshot: SimSnapshot) -> Self {
        Self { odom: state_of(snapshot.odom), ..Self::new(robot, cfg, state_of(snapshot.truth)) }
    }

    /// The rover's physical state now, for [`SimVehicle::resume`].
    pub fn snapshot(&self) -> SimSnapshot {
        SimSnapshot { truth: array_of(self.truth), odom: array_of(self.odom) }
    }

    /// The integration step [s].
    pub fn dt(&self) -> f64 {
        1.0 / self.cfg.rate_hz.max(100.0)
    }

    /// The true state (for the ground truth and the tests).
    pub fn truth(&self) -> State {
        self.truth
    }

    /// The odometry estimate, as the wheel encoders and the servo report it.
    pub fn odometry(&self) -> (State, f64) {
        (self.odom, self.speed)
    }

    /// The localised state: the true pose with the localisation's noise (the simulation stands
    /// in for a localisation system; wheel odometry alone cannot see the steering bias or slip).
    pub fn localised(&mut self) -> State {
        let mut s = self.truth;
        if self.cfg.pose_noise > 0.0 {
            let n = Normal::new(0.0, self.cfg.pose_noise).expect("finite sigma");
            s.x += n.sample(&mut self.rng);
            s.y += n.sample(&mut self.rng);
        }
        if self.cfg.heading_noise > 0.0 {
            s.theta += Normal::new(0.0, self.cfg.heading_noise).expect("finite sigma").sample(&mut self.rng);
        }
        s.phi = self.odom.phi;
        s
    }

    /// Shoves the true pose by (dx, dy) [m] in the world frame and turns it by `dtheta` [rad]: a
    /// forced deviation (a collision, a slide) the wheel odometry does not see.
    pub fn push(&mut self, dx: f64, dy: f64, dtheta: f64) {
        self.truth.x += dx;
        self.truth.y += dy;
        self.truth.theta = merlin_planner::state::wrap_angle(self.truth.theta + dtheta);
    }

    /// The wheel speed of the last step [m/s].
    pub fn wheel_speed(&self) -> f64 {
        self.speed
    }

    /// Advances one step under `cmd` (already limited by the bridge).
    pub fn step(&mut self, cmd: Actuation) {
        let dt = self.dt();
        let (l, pm) = (self.robot.wheelbase, self.robot.max_steer);
        let target = quantise(cmd.steer, self.cfg.steer_quantum).clamp(-pm, pm);
        let wheel = quantise(cmd.speed, self.cfg.speed_quantum);
        // servo: first-order lag with the regulation time
        let reported = self.odom.phi;
        let next_phi =
            if self.cfg.servo_time > 0.0 { reported + (target - reported) * (1.0 - (-dt / self.cfg.servo_time).exp()) } else { target };
        let vs = (next_phi - reported) / dt;
        // the truth: biased steering, slipping wheels
        let mut t = self.truth;
        t.phi = (reported + self.cfg.steer_bias).clamp(-pm, pm);
        let mut t = advance(t, wheel * (1.0 - self.cfg.slip), vs, dt, l, pm);
        t.phi = next_phi;
        self.truth = t;
        // odometry: wheel speed and commanded steering, no bias, no slip, whole encoder ticks,
        // plus noise
        let counted = if self.cfg.odom_tick > 0.0 {
            let travel = wheel * dt + self.tick_residual;
            let ticks = (travel / self.cfg.odom_tick).trunc() * self.cfg.odom_tick;
            self.tick_residual = travel - ticks;
            ticks / dt
        } else {
            wheel
        };
        let mut o = advance(self.odom, counted, vs, dt, l, pm);
        let sigma = self.cfg.odom_noise * (wheel.abs() * dt).sqrt();
        if sigma > 0.0 {
            let n = Normal::new(0.0, sigma).expect("finite sigma");
            o.x += n.sample(&mut self.rng);
            o.y += n.sample(&mut self.rng);
        }
        o.phi = next_phi;
        self.odom = o;
        self.speed = wheel;
    }

    /// A range scan from the true pose against the ground-truth `world`: `beams` ranges over the
    /// field of view, counter-clockwise from −fov/2, infinite where nothing is within range or
    /// the beam dropped out.
    pub fn scan(&mut self, world: &World) -> Vec<f32> {
        self.scan_among(world, &[])
    }

    /// [`SimVehicle::scan`] in a world where discs (centre, radius) walk about too.
    pub fn scan_among(&mut self, world: &World, discs: &[([f64; 2], f64)]) -> Vec<f32> {
        let n = self.cfg.beams.max(1);
        let noise = Normal::new(0.0, self.cfg.range_noise.max(1e-12)).expect("finite sigma");
        (0..n)
            .map(|i| {
                if self.cfg.scan_dropout > 0.0 && rand::RngExt::random::<f64>(&mut self.rng) < self.cfg.scan_dropout {
                    return f32::INFINITY;
                }
                let a = self.truth.theta - self.cfg.fov / 2.0 + self.cfg.fov * i as f64 / (n.max(2) - 1) as f64;
                let (x, y, max) = (self.truth.x, self.truth.y, self.cfg.range_max);
                let disc = discs.iter().filter_map(|&(c, r)| merlin_world::movers::ray_hits_disc(x, y, a, max, c, r)).reduce(f64::min);
                let wall = cast(world, x, y, a, max);
                match wall.into_iter().chain(disc).reduce(f64::min) {
                    Some(r) => (r + noise.sample(&mut self.rng)).max(0.0) as f32,
                    None => f32::INFINITY,
                }
            })
            .collect()
    }
}

/// Distance along the ray from (x, y) in direction `a` to the first obstacle, within `max`:
/// sphere tracing on the distance field, then steps of a quarter cell (so within a quarter cell of
/// the true distance).
pub fn cast(world: &World, x: f64, y: f64, a: f64, max: f64) -> Option<f64> {
    let (s, c) = a.sin_cos();
    let step = world.field.resolution * 0.25;
    let mut r = 0.0;
    while r <= max {
        let (px, py) = (x + r * c, y + r * s);
        if world.point_blocked(px, py) {
            return Some(r);
        }
        // the field knows the obstacles, not the map's edge: bound the step by both
        let edge = world.bounds.edge_distance(px, py);
        let free = world.field.at(px, py).map_or(0.0, |d| d - world.field.slack()).min(edge);
        r += free.max(step);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use merlin_world::{Bounds, Obstacle, Scene};

    fn ideal() -> SimConfig {
        SimConfig {
            servo_time: 0.0,
            speed_quantum: 0.0,
            steer_quantum: 0.0,
            steer_bias: 0.0,
            slip: 0.0,
            odom_noise: 0.0,
            odom_tick: 0.0,
            pose_noise: 0.0,
            heading_noise: 0.0,
            scan_dropout: 0.0,
            ..SimConfig::default()
        }
    }

    #[test]
    fn ideal_rover_follows_the_model() {
        let mut v = SimVehicle::new(Robot::merlin(), ideal(), State::new(0.0, 0.0, 0.0, 0.0));
        for _ in 0..100 {
            v.step(Actuation { speed: 0.5, steer: 0.0 });
        }
        assert!((v.truth().x - 0.5).abs() < 1e-9 && v.truth().y.abs() < 1e-12);
        assert_eq!(v.truth(), v.odometry().0, "no mismatch: odometry is the truth");
    }

    #[test]
    fn slip_bias_and_servo_lag_make_odometry_drift() {
        let cfg = SimConfig { odom_noise: 0.0, odom_tick: 0.0, ..SimConfig::default() };
        let mut v = SimVehicle::new(Robot::merlin(), cfg, State::default());
        v.step(Actuation { speed: 0.0, steer: 0.3 });
        // one step of 10 ms against a 100 ms servo: about 10 % of the way
        let phi = v.odometry().0.phi;
        assert!(phi > 0.02 && phi < 0.04, "servo lag: {phi}");
        let mut v = SimVehicle::new(Robot::merlin(), cfg, State::default());
        for _ in 0..200 {
            v.step(Actuation { speed: 0.5, steer: 0.0 });
        }
        let (o, t) = (v.odometry().0, v.truth());
        assert!((o.x - 1.0).abs() < 1e-9, "odometry counts wheel turns: {}", o.x);
        assert!(t.x < 0.96 && t.x > 0.9, "slip: ground {} m for 1 m of wheel", t.x);
        assert!(t.y > 0.01, "the 2° bias turns the truth left: {}", t.y);
    }

    #[test]
    fn a_resumed_rover_stands_where_the_snapshot_left_it() {
        let mut v = SimVehicle::new(Robot::merlin(), SimConfig::default(), State::default());
        for _ in 0..150 {
            v.step(Actuation { speed: 0.8, steer: 0.2 });
        }
        let snap = v.snapshot();
        let text = serde_json::to_string(&snap).unwrap();
        let back: SimSnapshot = serde_json::from_str(&text).unwrap();
        assert_eq!(back, snap, "a snapshot reads back to the last bit");
        let r = SimVehicle::resume(Robot::merlin(), SimConfig::default(), back);
        assert_eq!((r.truth(), r.odometry().0), (v.truth(), v.odometry().0));
        assert_ne!(r.truth(), v.odometry().0, "truth and odometry stay apart (slip, bias)");
        assert_eq!(r.wheel_speed(), 0.0, "its motors stopped meanwhile");
        assert!(SimSnapshot { truth: [f64::NAN, 0.0, 0.0, 0.0], ..snap }.validate().is_err());
    }

    #[test]
    fn scan_sees_a_wall() {
        let scene = Scene {
            bounds: Bounds { xmin: -5.0, xmax: 5.0, ymin: -5.0, ymax: 5.0 },
            obstacles: vec![Obstacle::Rect { cx: 3.0, cy: 0.0, w: 0.2, h: 4.0, angle: 0.0 }],
        };
        let world = World::from_scene(&scene, Some(0.05)).unwrap();
        let cfg = SimConfig { beams: 3, range_noise: 0.0, ..ideal() };
        let mut v = SimVehicle::new(Robot::merlin(), cfg, State::default());
        let r = v.scan(&world);
        assert_eq!(r.len(), 3);
        assert!((r[1] - 2.9).abs() < 0.02, "straight ahead the wall is 2.9 m away: {}", r[1]);
        assert!((r[0] - 5.0).abs() < 0.02, "to the right, the map edge at 5 m: {}", r[0]);
    }
}
