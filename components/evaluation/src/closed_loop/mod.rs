//! A controller in closed loop with the simulated rover ([`SimVehicle`]: servo lag, steering
//! bias, wheel slip, quantised commands, localisation noise), measured against the truth: the
//! tests' and `merlin bench-track`'s experiment.
//!
//! The controller runs at its rate on the localised state; the rover integrates at its own. The
//! cross-track error is the true position's against the trajectory being followed; a collision
//! is the true footprint (without safety margin) touching an obstacle, which ends the run. A
//! replan request is answered by `replanner` at once (the robot stands meanwhile, so simulated
//! time lost planning would only add standing time).

pub use merlin_bridge::Push;
use merlin_bridge::{Actuation, Limits, SimConfig, SimVehicle};
use merlin_interfaces::TrajectoryPoint;
use merlin_planner::{Goal, Robot, State};
use merlin_world::CollisionChecker;
use serde::Serialize;

use merlin_tracking::path::errors_at;
use merlin_tracking::{Controller, Input, Phase};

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
    while t < ep.time_limit {
        if let Some(i) = pushes.iter().position(|p| p.at <= t) {
            let p = pushes.remove(i);
            sim.push(p.dx, p.dy, p.dtheta);
        }
        let s = sim.localised();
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
