//! Stage 2: a correction manoeuvre back onto the trajectory.
//!
//! Candidates rejoin the current segment between `rejoin_min` and `rejoin_max` ahead of the
//! robot's place, `rejoin_step` apart. To each, the Reeds-Shepp curves (Dubins when the robot
//! does not reverse) at `radius_factor` times the smallest turning radius are tried shortest first
//! up to `max_length`; the first whose every point clears the current map (the planner's
//! footprint with its safety margin) is the candidate's. Of all candidates, the one with the least
//! detour wins: length minus the path it skips, plus half a metre per cusp.

use merlin_interfaces::TrajectoryPoint;
use merlin_planner::State;
use merlin_planner::model::arc;
use merlin_planner::steer::{Curve, Turn, dubins, reeds_shepp};
use merlin_world::CollisionChecker;

use crate::Vehicle;
use crate::config::CorrectionConfig;
use crate::path::Reference;

/// Detour cost of one change of driving direction [m].
const CUSP_COST: f64 = 0.5;

/// A correction manoeuvre.
#[derive(Debug, Clone)]
pub struct Manoeuvre {
    /// Its points, from the robot's pose to the rejoin point, `spacing` apart.
    pub points: Vec<TrajectoryPoint>,
    /// Index of the rejoin point on the trajectory.
    pub rejoin: usize,
    /// Length [m].
    pub length: f64,
}

/// The points of `curve` driven from `from` at `speed`, about `spacing` apart; cusps marked at
/// the first point of each new direction.
pub fn sample(curve: &Curve, from: (f64, f64, f64), speed: f64, spacing: f64, wheelbase: f64) -> Vec<TrajectoryPoint> {
    let steer_of = |t: Turn| match t {
        Turn::Left => (wheelbase / curve.rho).atan(),
        Turn::Straight => 0.0,
        Turn::Right => -(wheelbase / curve.rho).atan(),
    };
    let segments: Vec<(Turn, f64)> = curve.segments.iter().copied().filter(|s| s.1.abs() * curve.rho > 1e-9).collect();
    let Some(&(first_turn, first_len)) = segments.first() else { return Vec::new() };
    let mut s = State::new(from.0, from.1, from.2, steer_of(first_turn));
    let mut t = 0.0;
    let mut out =
        vec![TrajectoryPoint { t, x: s.x, y: s.y, theta: s.theta, phi: s.phi, v: first_len.signum() * speed, vs: 0.0, cusp: false }];
    let mut last_dir = first_len.signum();
    for &(turn, len) in &segments {
        let dir = len.signum();
        let metres = len.abs() * curve.rho;
        let n = (metres / spacing).ceil().max(1.0) as usize;
        let h = metres / n as f64 / speed;
        s.phi = steer_of(turn);
        let v = dir * speed;
        // the first point of a segment carries its steering (and its direction, at a cusp)
        let more_than_one = out.len() > 1;
        if let Some(last) = out.last_mut() {
            last.phi = s.phi;
            last.v = v;
            last.cusp = last.cusp || (dir != last_dir && more_than_one);
        }
        last_dir = dir;
        for _ in 0..n {
            s = arc(s, v, h, wheelbase);
            t += h;
            out.push(TrajectoryPoint { t, x: s.x, y: s.y, theta: s.theta, phi: s.phi, v, vs: 0.0, cusp: false });
        }
    }
    out
}

/// Why no manoeuvre was found.
#[derive(Debug, Clone, PartialEq)]
pub enum NoManoeuvre {
    /// No map to check a manoeuvre against.
    NoMap,
    /// Every curve to every candidate was too long or collided.
    Infeasible {
        /// Rejoin candidates tried.
        candidates: usize,
    },
}

impl std::fmt::Display for NoManoeuvre {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NoManoeuvre::NoMap => write!(f, "no map to check a manoeuvre against"),
            NoManoeuvre::Infeasible { candidates } => {
                write!(f, "no collision-free manoeuvre within the length limit to any of {candidates} rejoin points")
            }
        }
    }
}

/// The best manoeuvre from the pose (x, y, θ) back onto the current segment of `r` (located).
pub fn plan(
    r: &Reference,
    pose: (f64, f64, f64),
    vehicle: &Vehicle,
    cfg: &CorrectionConfig,
    checker: Option<&CollisionChecker>,
) -> Result<Manoeuvre, NoManoeuvre> {
    let checker = checker.ok_or(NoManoeuvre::NoMap)?;
    let rho = vehicle.min_turning_radius() * cfg.radius_factor;
    let speed = cfg.speed.min(vehicle.v_max).min(if vehicle.reverse { vehicle.v_reverse } else { f64::INFINITY });
    let mut candidates = Vec::new();
    let mut d = cfg.rejoin_min;
    while d <= cfg.rejoin_max + 1e-9 {
        let (i, p) = r.ahead(d);
        if candidates.last().is_none_or(|&(j, _, _)| j != i) {
            candidates.push((i, p, d.min(r.remaining())));
        }
        d += cfg.rejoin_step;
    }
    let mut best: Option<(f64, Manoeuvre)> = None;
    for &(i, p, skipped) in &candidates {
        let to = (p.x, p.y, p.theta);
        let curves = if vehicle.reverse { reeds_shepp::paths(pose, to, rho) } else { dubins::paths(pose, to, rho) };
        for c in curves {
            let length = c.length();
            if length > cfg.max_length {
                break;
            }
            let cusps = c.segments.windows(2).filter(|w| w[0].1.signum() != w[1].1.signum()).count();
            let cost = length - skipped + CUSP_COST * cusps as f64;
            if best.as_ref().is_some_and(|(b, _)| *b <= cost) {
                continue;
            }
            let points = sample(&c, pose, speed, cfg.spacing, vehicle.wheelbase);
            if points.iter().all(|q| checker.is_valid(q.x, q.y, q.theta)) {
                best = Some((cost, Manoeuvre { points, rejoin: i, length }));
                break;
            }
        }
    }
    best.map(|(_, m)| m).ok_or(NoManoeuvre::Infeasible { candidates: candidates.len() })
}
