//! Steering functions: Reeds-Shepp and Dubins curves, and their conversion into controls of the
//! robot's control space.
//!
//! A curve is a list of segments (left arc, straight, right arc) of signed length (negative:
//! reverse) at the robot's smallest turning radius. It is driven with the steering angle at
//! 0 or ±φ_max; a change of steering between segments is made at standstill (R_C: v = 0 at the
//! largest steering rate; R_CR: the servo stage), so the result stays inside the model's limits
//! with continuous steering.

pub mod dubins;
pub mod reeds_shepp;

use crate::config::ControlSpaceKind;
use crate::control::Control;
use crate::robot::Robot;
use crate::state::State;
use crate::trajectory::{Edge, EdgeOrigin};

/// Kind of one curve segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Turn {
    /// Arc turning left (φ = +φ_max).
    Left,
    /// Straight line (φ = 0).
    Straight,
    /// Arc turning right (φ = −φ_max).
    Right,
}

/// A curve: segments with signed lengths in units of the turning radius `rho`.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// The segments; a negative length is driven in reverse.
    pub segments: Vec<(Turn, f64)>,
    /// Turning radius [m].
    pub rho: f64,
}

impl Curve {
    /// Length in metres.
    pub fn length(&self) -> f64 {
        self.segments.iter().map(|s| s.1.abs()).sum::<f64>() * self.rho
    }
}

/// Pose (x, y, θ) reached from (0, 0, 0) by `segments` in normalised units (ρ = 1).
pub(crate) fn endpoint(segments: &[(Turn, f64)]) -> (f64, f64, f64) {
    let (mut x, mut y, mut p) = (0.0f64, 0.0f64, 0.0f64);
    for &(t, l) in segments {
        match t {
            Turn::Left => {
                x += (p + l).sin() - p.sin();
                y += -(p + l).cos() + p.cos();
                p += l;
            }
            Turn::Right => {
                x += -(p - l).sin() + p.sin();
                y += (p - l).cos() - p.cos();
                p -= l;
            }
            Turn::Straight => {
                x += l * p.cos();
                y += l * p.sin();
            }
        }
    }
    (x, y, p)
}

/// Goal pose in the start's frame, in units of `rho`.
pub(crate) fn normalise(from: (f64, f64, f64), to: (f64, f64, f64), rho: f64) -> (f64, f64, f64) {
    let (dx, dy) = ((to.0 - from.0) / rho, (to.1 - from.1) / rho);
    let (s, c) = from.2.sin_cos();
    (dx * c + dy * s, -dx * s + dy * c, to.2 - from.2)
}

/// Whether `segments` really lead to the normalised goal `(x, y, phi)`: every candidate is
/// checked, so a curve that is returned is never wrong.
pub(crate) fn reaches(segments: &[(Turn, f64)], goal: (f64, f64, f64)) -> bool {
    let (x, y, p) = endpoint(segments);
    (x - goal.0).abs() < 1e-6 && (y - goal.1).abs() < 1e-6 && crate::state::wrap_angle(p - goal.2).abs() < 1e-6
}

/// Curves from `from` to the pose `to`, shortest first: Reeds-Shepp when the robot reverses,
/// Dubins otherwise.
pub fn curves(robot: &Robot, from: (f64, f64, f64), to: (f64, f64, f64)) -> Vec<Curve> {
    let rho = robot.min_turning_radius();
    if robot.reverse { reeds_shepp::paths(from, to, rho) } else { dubins::paths(from, to, rho) }
}

/// The edges that drive `curve` from steering angle `phi0`, ending with steering angle
/// `end_phi` when given.
pub fn curve_edges(
    curve: &Curve,
    phi0: f64,
    end_phi: Option<f64>,
    robot: &Robot,
    space: ControlSpaceKind,
    origin: EdgeOrigin,
) -> Vec<Edge> {
    let mut out = Vec::with_capacity(curve.segments.len() * 2 + 1);
    let mut phi = phi0;
    for &(turn, len) in &curve.segments {
        let metres = len.abs() * curve.rho;
        if metres < 1e-9 {
            continue;
        }
        let target = match turn {
            Turn::Left => robot.max_steer,
            Turn::Straight => 0.0,
            Turn::Right => -robot.max_steer,
        };
        let v = if len > 0.0 { robot.v_max } else { -robot.reverse_speed() };
        let drive = metres / v.abs();
        match space {
            ControlSpaceKind::Rc => {
                steer_at_standstill(&mut out, &mut phi, target, robot, space, origin);
                out.push(Edge { control: Control::Rc { v, vs: 0.0 }, duration: drive, origin });
            }
            ControlSpaceKind::Rcr => {
                // the servo stage opens the drive edge when the angle changes
                let servo = if crate::control::same_angle(phi, target) { 0.0 } else { robot.servo_time };
                out.push(Edge { control: Control::Rcr { v, steer: target }, duration: drive + servo, origin });
                phi = target;
            }
        }
    }
    if let Some(e) = end_phi {
        steer_at_standstill(&mut out, &mut phi, e, robot, space, origin);
    }
    out
}

/// Appends a steering change from `phi` to `target` made at standstill.
fn steer_at_standstill(out: &mut Vec<Edge>, phi: &mut f64, target: f64, robot: &Robot, space: ControlSpaceKind, origin: EdgeOrigin) {
    if crate::control::same_angle(*phi, target) {
        return;
    }
    let dphi = target - *phi;
    let (control, duration) = match space {
        ControlSpaceKind::Rc => (Control::Rc { v: 0.0, vs: robot.max_steer_rate.copysign(dphi) }, dphi.abs() / robot.max_steer_rate),
        ControlSpaceKind::Rcr => (Control::Rcr { v: 0.0, steer: target }, robot.servo_time),
    };
    out.push(Edge { control, duration, origin });
    *phi = target;
}

/// Where `segments` (in units of `rho`, as in [`Curve`]) end when driven from `from`.
pub fn pose_after(from: (f64, f64, f64), segments: &[(Turn, f64)], rho: f64) -> (f64, f64, f64) {
    let (x, y, p) = endpoint(segments);
    let (s, c) = from.2.sin_cos();
    (from.0 + rho * (x * c - y * s), from.1 + rho * (x * s + y * c), crate::state::wrap_angle(from.2 + p))
}

/// Pose of a state as a tuple.
pub fn pose(s: &State) -> (f64, f64, f64) {
    (s.x, s.y, s.theta)
}
