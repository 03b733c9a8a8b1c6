//! The controllers the three-stage tracker is measured against, behind [`Controller`]:
//!
//! - [`OpenLoop`]: the planned controls played back in time, no feedback (the paper's Fig. 5
//!   experiment; the steering a servo lag ahead, its best case).
//! - [`PurePursuit`]: steer onto the arc through the point a lookahead ahead (Coulter 1992);
//!   `regulated` adds Nav2's regulated pure pursuit speed rule (slower in tight curves).
//! - [`Stanley`]: heading error plus `atan(k e / (k_soft + v))` at the leading axle (Thrun et
//!   al. 2006; the rear axle when reversing).
//!
//! The feedback baselines share the tracker's segment handling (cusps, standstill steering, the
//! stop at the end) and its approach speed toward a stop, so the steering laws are compared, not
//! the bookkeeping. They never stop on a deviation: how far they drift is what is measured.

use merlin_interfaces::TrajectoryPoint;

use crate::config::TrackerConfig;
use crate::feedback::profile_speed;
use crate::path::{Reference, Waypoint, errors_at, wrap};
use crate::{Controller, Errors, Input, Output, Phase, Vehicle};

/// The planned controls played back in time.
#[derive(Debug, Clone)]
pub struct OpenLoop {
    points: Vec<TrajectoryPoint>,
    lead: f64,
    t: f64,
    idx: usize,
    phase: Phase,
}

impl OpenLoop {
    /// Open loop with the steering `servo_lead` seconds ahead (the feedback's setting).
    pub fn new(cfg: &TrackerConfig) -> Self {
        Self { points: Vec::new(), lead: cfg.feedback.servo_lead, t: 0.0, idx: 0, phase: Phase::Idle }
    }
}

impl Controller for OpenLoop {
    fn name(&self) -> &'static str {
        "open_loop"
    }

    fn set_trajectory(&mut self, points: Vec<TrajectoryPoint>) {
        self.phase = if points.is_empty() { Phase::Holding } else { Phase::Following };
        self.points = points;
        self.t = 0.0;
        self.idx = 0;
    }

    fn phase(&self) -> Phase {
        self.phase
    }

    fn update(&mut self, input: &Input) -> Output {
        let stop = |phase| Output {
            speed: 0.0,
            steer: input.phi,
            errors: Errors::default(),
            phase,
            replan: false,
            new_manoeuvre: false,
            index: 0,
        };
        if self.phase != Phase::Following {
            return stop(self.phase);
        }
        let last = self.points.len() - 1;
        if self.t > self.points[last].t {
            self.phase = Phase::Reached;
            return stop(self.phase);
        }
        while self.idx < last && self.points[self.idx + 1].t <= self.t {
            self.idx += 1;
        }
        let p = self.points[self.idx];
        let lead = self.points[self.idx..].iter().find(|q| q.t >= self.t + self.lead).unwrap_or(&self.points[last]);
        self.t += input.dt;
        Output {
            speed: p.v,
            steer: lead.phi,
            errors: errors_at(&p, input.x, input.y, input.theta),
            phase: self.phase,
            replan: false,
            new_manoeuvre: false,
            index: self.idx,
        }
    }
}

/// Shared bookkeeping of the feedback baselines: locate, cusps, standstill steering, the end.
fn step(r: &mut Reference, phase: &mut Phase, input: &Input, tol: f64) -> Result<Errors, Output> {
    let stop = |steer, errors, phase, index| Output { speed: 0.0, steer, errors, phase, replan: false, new_manoeuvre: false, index };
    if *phase != Phase::Following {
        return Err(stop(input.phi, Errors::default(), *phase, 0));
    }
    r.locate(input.x, input.y, input.theta);
    let errors = r.errors(input.x, input.y, input.theta);
    match r.waypoint(input.x, input.y, input.phi, tol) {
        Waypoint::Drive => Ok(errors),
        Waypoint::SteerInPlace(s) | Waypoint::NextSegment(s) => Err(stop(s, errors, *phase, r.index())),
        Waypoint::End => {
            *phase = Phase::Reached;
            Err(stop(input.phi, errors, *phase, r.index()))
        }
    }
}

/// Steering angle for a path curvature `kappa` (left of the travel direction positive) when
/// driving in direction `dir`: reversing, the heading turns the other way for the same steering.
fn steer_for(kappa: f64, dir: f64, vehicle: &Vehicle) -> f64 {
    (dir * kappa * vehicle.wheelbase).atan().clamp(-vehicle.max_steer, vehicle.max_steer)
}

/// Pure pursuit, plain or regulated.
#[derive(Debug, Clone)]
pub struct PurePursuit {
    cfg: TrackerConfig,
    vehicle: Vehicle,
    regulated: bool,
    r: Reference,
    phase: Phase,
}

impl PurePursuit {
    /// Plain pure pursuit (`regulated` false) or Nav2's regulated variant.
    pub fn new(cfg: TrackerConfig, vehicle: Vehicle, regulated: bool) -> Self {
        Self { cfg, vehicle, regulated, r: Reference::default(), phase: Phase::Idle }
    }
}

impl Controller for PurePursuit {
    fn name(&self) -> &'static str {
        if self.regulated { "regulated_pure_pursuit" } else { "pure_pursuit" }
    }

    fn set_trajectory(&mut self, points: Vec<TrajectoryPoint>) {
        self.phase = if points.is_empty() { Phase::Holding } else { Phase::Following };
        self.r = Reference::new(points);
    }

    fn phase(&self) -> Phase {
        self.phase
    }

    fn update(&mut self, input: &Input) -> Output {
        let errors = match step(&mut self.r, &mut self.phase, input, self.cfg.segment_tol) {
            Ok(e) => e,
            Err(out) => return out,
        };
        let pp = &self.cfg.pure_pursuit;
        let dir = self.r.direction();
        let mut v = profile_speed(&self.cfg.feedback, &self.r, &self.vehicle);
        let ld = pp.lookahead_min.max(pp.lookahead_time * v);
        // the goal point; past the segment's end, on the line through the end
        let remaining = self.r.remaining();
        let (_, mut g) = self.r.ahead(ld);
        if remaining < ld {
            let extra = dir * (ld - remaining);
            g.x += extra * g.theta.cos();
            g.y += extra * g.theta.sin();
        }
        // the goal point in the travel frame (the robot frame turned round when reversing)
        let (s, c) = input.theta.sin_cos();
        let (dx, dy) = (g.x - input.x, g.y - input.y);
        let (fx, fy) = (dir * (c * dx + s * dy), dir * (-s * dx + c * dy));
        let alpha = fy.atan2(fx);
        let kappa = 2.0 * alpha.sin() / ld;
        if self.regulated && kappa.abs() > 1.0 / pp.regulated_radius {
            v = (v / (kappa.abs() * pp.regulated_radius)).max(pp.regulated_min_speed.min(v));
        }
        let limit = if dir > 0.0 { self.vehicle.v_max } else { self.vehicle.v_reverse };
        Output {
            speed: dir * v.min(limit),
            steer: steer_for(kappa, dir, &self.vehicle),
            errors,
            phase: self.phase,
            replan: false,
            new_manoeuvre: false,
            index: self.r.index(),
        }
    }
}

/// The Stanley controller.
#[derive(Debug, Clone)]
pub struct Stanley {
    cfg: TrackerConfig,
    vehicle: Vehicle,
    r: Reference,
    phase: Phase,
}

impl Stanley {
    /// Stanley with the gains of `cfg.stanley`.
    pub fn new(cfg: TrackerConfig, vehicle: Vehicle) -> Self {
        Self { cfg, vehicle, r: Reference::default(), phase: Phase::Idle }
    }
}

impl Controller for Stanley {
    fn name(&self) -> &'static str {
        "stanley"
    }

    fn set_trajectory(&mut self, points: Vec<TrajectoryPoint>) {
        self.phase = if points.is_empty() { Phase::Holding } else { Phase::Following };
        self.r = Reference::new(points);
    }

    fn phase(&self) -> Phase {
        self.phase
    }

    fn update(&mut self, input: &Input) -> Output {
        let errors = match step(&mut self.r, &mut self.phase, input, self.cfg.segment_tol) {
            Ok(e) => e,
            Err(out) => return out,
        };
        let k = &self.cfg.stanley;
        let dir = self.r.direction();
        let v = profile_speed(&self.cfg.feedback, &self.r, &self.vehicle);
        // the leading axle: the front one forward, the rear one (the robot's reference) reversing
        let l = self.vehicle.wheelbase;
        let (ax, ay) = if dir > 0.0 { (input.x + l * input.theta.cos(), input.y + l * input.theta.sin()) } else { (input.x, input.y) };
        let p = self.r.points()[self.r.nearest_near(ax, ay, 2.0 * l + 0.5)];
        let e = errors_at(&p, ax, ay, input.theta);
        // in the travel frame: heading error is the same, the cross-track error's side flips
        let psi = wrap(p.theta - input.theta);
        let delta = k.k_heading * psi + (-(dir * e.cross_track) * k.k / (k.k_soft + v)).atan();
        let steer = (dir * delta).clamp(-self.vehicle.max_steer, self.vehicle.max_steer);
        let limit = if dir > 0.0 { self.vehicle.v_max } else { self.vehicle.v_reverse };
        Output { speed: dir * v.min(limit), steer, errors, phase: self.phase, replan: false, new_manoeuvre: false, index: self.r.index() }
    }
}
