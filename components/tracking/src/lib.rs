//! merlin's trajectory tracker (no I/O): stage 1 of the paper's proposed position correction,
//! feedback on cross-track and heading error around the planned controls.
//!
//! The trajectory splits at its cusps into segments of one driving direction. Each cycle the
//! tracker finds the robot's nearest point on the current segment (never moving backwards),
//! takes the planned steering a servo lag ahead as feed-forward curvature, and adds feedback
//! `u = −k_y e_y − k_θ d e_θ − k_i ∫e_y ds` (d: +1 forward, −1 reverse), which places the error
//! dynamics per metre driven at `e'' + k_θ e' + k_y e = 0` in both directions. Speed follows the
//! plan, slowed near cusps and the goal and while the servo catches up. At a cusp it stops and
//! takes the next segment; past the last point it stops: reached. A deviation beyond the limits
//! stops the robot and asks for a replan.

#![warn(missing_docs)]

use merlin_interfaces::TrajectoryPoint;
use serde::{Deserialize, Serialize};

/// The tracker's gains and thresholds (`config/nodes/tracking.toml`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackerConfig {
    /// Control loop rate [Hz].
    pub rate_hz: f64,
    /// Cross-track gain [1/m²].
    pub k_y: f64,
    /// Heading gain [1/m].
    pub k_theta: f64,
    /// Gain on the integral of cross-track error over distance [1/m³].
    pub k_i: f64,
    /// Bound of that integral [m²].
    pub integral_limit: f64,
    /// The steering feed-forward looks this far ahead [s].
    pub servo_lead: f64,
    /// Slowest speed when nearing a cusp or the goal [m/s].
    pub approach_speed: f64,
    /// Slow down within this distance of a cusp or the goal [m].
    pub slow_distance: f64,
    /// Slow down while the steering is this far from its command [rad].
    pub steer_wait: f64,
    /// A cusp or the goal counts as reached within this distance [m].
    pub segment_tol: f64,
    /// Beyond this cross-track error: stop, ask for a replan [m].
    pub max_cross_track: f64,
    /// Beyond this heading error: stop, ask for a replan [rad].
    pub max_heading: f64,
    /// Odometry older than this stops the robot [s].
    pub state_timeout: f64,
}

impl TrackerConfig {
    /// Checks every field is finite and positive (k_i may be 0).
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("rate_hz", self.rate_hz),
            ("k_y", self.k_y),
            ("k_theta", self.k_theta),
            ("integral_limit", self.integral_limit),
            ("approach_speed", self.approach_speed),
            ("slow_distance", self.slow_distance),
            ("steer_wait", self.steer_wait),
            ("segment_tol", self.segment_tol),
            ("max_cross_track", self.max_cross_track),
            ("max_heading", self.max_heading),
            ("state_timeout", self.state_timeout),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("tracking.{name}: must be a finite number > 0, got {v}"));
            }
        }
        for (name, v) in [("k_i", self.k_i), ("servo_lead", self.servo_lead)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("tracking.{name}: must be a finite number >= 0, got {v}"));
            }
        }
        Ok(())
    }
}

/// What the tracker is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// No trajectory yet.
    Idle,
    /// Following a segment.
    Following,
    /// Stopped on an empty trajectory (the planner is replanning).
    Holding,
    /// Stopped: the deviation passed the limits; a replan was asked for.
    Deviated,
    /// Stopped at the end of the trajectory.
    Reached,
}

/// The errors of the robot against its reference point.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Errors {
    /// Left of the path is positive [m].
    pub cross_track: f64,
    /// Robot heading minus path heading [rad].
    pub heading: f64,
    /// Ahead of the reference point is positive [m].
    pub along: f64,
}

/// One cycle's result.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Output {
    /// Speed command [m/s].
    pub speed: f64,
    /// Steering angle command [rad].
    pub steer: f64,
    /// The errors.
    pub errors: Errors,
    /// The phase after this cycle.
    pub phase: Phase,
    /// Whether this cycle asks the planner for a replan (once per deviation).
    pub replan: bool,
    /// Index of the reference point.
    pub index: usize,
}

/// The vehicle parameters the tracker needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vehicle {
    /// Wheelbase [m].
    pub wheelbase: f64,
    /// Largest steering angle [rad].
    pub max_steer: f64,
}

/// The tracker.
#[derive(Debug, Clone)]
pub struct Tracker {
    cfg: TrackerConfig,
    vehicle: Vehicle,
    points: Vec<TrajectoryPoint>,
    /// (first, last) point index of each segment.
    segments: Vec<(usize, usize)>,
    seg: usize,
    idx: usize,
    integral: f64,
    phase: Phase,
    /// Whether the robot has been located on the current segment once (the first search
    /// covers the whole segment: a tracker restarted mid-run finds the robot wherever it is).
    located: bool,
}

/// Standstill steering is done when the wheels are this close to the planned angle [rad].
const STANDSTILL_STEER_TOL: f64 = 0.05;

fn wrap(a: f64) -> f64 {
    let t = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU);
    t - std::f64::consts::PI
}

impl Tracker {
    /// A tracker with no trajectory.
    pub fn new(cfg: TrackerConfig, vehicle: Vehicle) -> Self {
        Self { cfg, vehicle, points: Vec::new(), segments: Vec::new(), seg: 0, idx: 0, integral: 0.0, phase: Phase::Idle, located: false }
    }

    /// The current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Follows `points` from their start; an empty list means hold still.
    pub fn set_trajectory(&mut self, points: Vec<TrajectoryPoint>) {
        self.segments.clear();
        let mut start = 0;
        for (i, p) in points.iter().enumerate() {
            if p.cusp && i > start {
                self.segments.push((start, i - 1));
                start = i;
            }
        }
        if !points.is_empty() {
            self.segments.push((start, points.len() - 1));
        }
        self.phase = if points.is_empty() { Phase::Holding } else { Phase::Following };
        self.points = points;
        self.seg = 0;
        self.idx = 0;
        self.integral = 0.0;
        self.located = false;
    }

    fn direction(&self, (a, b): (usize, usize)) -> f64 {
        self.points[a..=b].iter().find(|p| p.v != 0.0).map_or(1.0, |p| p.v.signum())
    }

    fn stop(&self, steer: f64, errors: Errors, replan: bool) -> Output {
        Output { speed: 0.0, steer, errors, phase: self.phase, replan, index: self.idx }
    }

    /// One control cycle at the robot's pose (x, y, θ) and steering angle φ, `dt` after the last.
    pub fn update(&mut self, x: f64, y: f64, theta: f64, phi: f64, dt: f64) -> Output {
        if self.phase != Phase::Following {
            return self.stop(phi, Errors::default(), false);
        }
        if !self.located {
            // first look at a new trajectory: the segment the robot is nearest to (a tracker
            // restarted after a cusp finds its place, not the first segment)
            let nearest = |&(a, b): &(usize, usize)| {
                self.points[a..=b]
                    .iter()
                    .map(|p| (p.x - x).hypot(p.y - y) + (wrap(theta - p.theta)).abs() * 0.5)
                    .fold(f64::INFINITY, f64::min)
            };
            self.seg =
                (0..self.segments.len()).min_by(|&i, &j| nearest(&self.segments[i]).total_cmp(&nearest(&self.segments[j]))).unwrap_or(0);
        }
        let (s0, s1) = self.segments[self.seg];
        // the nearest point ahead on this segment
        let mut best = (self.idx.max(s0), f64::INFINITY);
        for i in self.idx.max(s0)..=s1 {
            let p = &self.points[i];
            let d = (p.x - x).hypot(p.y - y);
            if d < best.1 {
                best = (i, d);
            } else if self.located && d > best.1 + 1.0 {
                break;
            }
        }
        self.idx = best.0;
        self.located = true;
        let p = self.points[self.idx];
        let (dx, dy) = (x - p.x, y - p.y);
        let (sp, cp) = p.theta.sin_cos();
        let errors = Errors { cross_track: -sp * dx + cp * dy, heading: wrap(theta - p.theta), along: cp * dx + sp * dy };
        // along-track too: a robot far ahead of (or behind) its reference point is lost as well
        if errors.cross_track.abs() > self.cfg.max_cross_track
            || errors.along.abs() > self.cfg.max_cross_track
            || errors.heading.abs() > self.cfg.max_heading
        {
            self.phase = Phase::Deviated;
            return self.stop(phi, errors, true);
        }
        let dir = self.direction((s0, s1));
        // standstill steering: the plan turns the wheels without moving; do the same, then go on
        if p.v == 0.0 && self.idx < s1 {
            let mut j = self.idx;
            while j < s1 && self.points[j + 1].v == 0.0 {
                j += 1;
            }
            let target = self.points[j].phi;
            if (phi - target).abs() > STANDSTILL_STEER_TOL {
                return Output { speed: 0.0, steer: target, errors, phase: self.phase, replan: false, index: self.idx };
            }
            self.idx = (j + 1).min(s1);
        }
        // the end of the segment: a cusp or the goal (counted only in the segment's last metre of
        // path, so a segment that ends near its own start is still driven)
        let e = self.points[s1];
        let d_end = (e.x - x).hypot(e.y - y);
        let (se, ce) = e.theta.sin_cos();
        let past_end = dir * (ce * (x - e.x) + se * (y - e.y)) >= 0.0;
        let remaining: f64 = self.points[self.idx..=s1].windows(2).map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y)).sum();
        // (the end may be a run of standstill points at one place: "at the end" is by path length)
        if (d_end < self.cfg.segment_tol && remaining < 1.0) || (remaining < self.cfg.segment_tol && past_end) {
            if self.seg + 1 < self.segments.len() {
                self.seg += 1;
                self.idx = self.segments[self.seg].0;
                self.integral = 0.0;
                return self.stop(self.points[self.idx].phi, errors, false);
            }
            self.phase = Phase::Reached;
            return self.stop(phi, errors, false);
        }
        // feed-forward: the planned steering a servo lag ahead
        let t_lead = p.t + self.cfg.servo_lead;
        let lead = self.points[self.idx..=s1].iter().find(|q| q.t >= t_lead).copied().unwrap_or(e);
        let l = self.vehicle.wheelbase;
        let kappa_ref = lead.phi.tan() / l;
        let v_plan = self.points[self.idx..=s1].iter().find(|q| q.v != 0.0).map_or(self.cfg.approach_speed, |q| q.v.abs());
        self.integral = (self.integral + errors.cross_track * v_plan * dt).clamp(-self.cfg.integral_limit, self.cfg.integral_limit);
        let u = -self.cfg.k_y * errors.cross_track - self.cfg.k_theta * dir * errors.heading - self.cfg.k_i * self.integral;
        let steer = (l * (kappa_ref + u)).atan().clamp(-self.vehicle.max_steer, self.vehicle.max_steer);
        // speed: the plan's, slower near the end of the segment and while the servo catches up
        let mut speed = v_plan;
        if d_end < self.cfg.slow_distance {
            speed = speed.min(self.cfg.approach_speed.max(v_plan * d_end / self.cfg.slow_distance));
        }
        if (steer - phi).abs() > self.cfg.steer_wait {
            speed = speed.min(self.cfg.approach_speed);
        }
        Output { speed: dir * speed, steer, errors, phase: self.phase, replan: false, index: self.idx }
    }
}

#[cfg(test)]
mod tests;
