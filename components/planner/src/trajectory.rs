//! Backtracked trajectories: per edge the control and its duration, and the dense timed states
//! that a tracker follows.

use serde::{Deserialize, Serialize};

use crate::control::Control;
use crate::model::advance;
use crate::robot::Robot;
use crate::state::State;

/// A constant input held for `duration` seconds: speed `v`, steering rate `vs`, and optionally an
/// instantaneous steering set at its start (R_CR with T_servo = 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Piece {
    /// Speed [m/s].
    pub v: f64,
    /// Steering rate [rad/s].
    pub vs: f64,
    /// Duration [s].
    pub duration: f64,
    /// Steering angle set at the start, if any [rad].
    pub set_phi: Option<f64>,
}

/// What the visitor of [`step_piece`] wants after seeing a state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Accept the state and go on.
    Go,
    /// Reject the state and stop: the piece ends at the state before.
    Reject,
    /// Accept the state and stop there.
    Done,
}

/// Integrates `piece` from `s` in steps of at most `dt` (full steps, then the remainder), calling
/// `visit(state, elapsed)` after each step. Returns the last accepted state, its elapsed time in
/// the piece, and whether the whole piece was run. Every consumer (planning, sampling, checking)
/// steps the same way, so they all see the same states.
#[inline]
pub fn step_piece(s: State, piece: &Piece, dt: f64, robot: &Robot, mut visit: impl FnMut(&State, f64) -> Flow) -> (State, f64, bool) {
    let mut s = s;
    if let Some(p) = piece.set_phi {
        s.phi = p;
    }
    let (l, pm) = (robot.wheelbase, robot.max_steer);
    let mut t = 0.0;
    let end = piece.duration - 1e-9;
    // φ is constant when vs = 0 or when it already sits at the limit vs pushes it to: then full
    // steps are one rotation each, with no trigonometry per step.
    let at_limit = |phi: f64| (piece.vs > 0.0 && phi >= pm) || (piece.vs < 0.0 && phi <= -pm);
    if piece.vs == 0.0 || at_limit(s.phi) {
        if piece.vs != 0.0 {
            s.phi = if piece.vs > 0.0 { pm } else { -pm };
        }
        let dth = piece.v * s.phi.tan() / l * dt;
        let half = 0.5 * dth;
        let sinc = if half.abs() < 1e-8 { 1.0 - half * half / 6.0 } else { half.sin() / half };
        let len = piece.v * dt * sinc;
        let (sr, cr) = dth.sin_cos();
        let (mut sm, mut cm) = (s.theta + half).sin_cos();
        while t + dt <= end {
            let next = State { x: s.x + len * cm, y: s.y + len * sm, theta: wrap_near(s.theta + dth), phi: s.phi };
            match visit(&next, t + dt) {
                Flow::Go => {}
                Flow::Reject => return (s, t, false),
                Flow::Done => return (next, t + dt, t + dt >= end),
            }
            (cm, sm) = (cm * cr - sm * sr, sm * cr + cm * sr);
            s = next;
            t += dt;
        }
    }
    // φ ramping: θ(t) is analytic, x and y by RK3 (Simpson) per step, as model::advance does;
    // the cosine logarithm and the heading's sine and cosine carry over from step to step.
    let mut carry: Option<(f64, f64, f64)> = None; // (ln cos φ, sin θ, cos θ) of s
    while t < end {
        let h = dt.min(piece.duration - t);
        let v = piece.v;
        let vs = piece.vs;
        let limit = if vs > 0.0 { pm } else { -pm };
        let t_lim = if vs != 0.0 { ((limit - s.phi) / vs).max(0.0) } else { 0.0 };
        let next = if vs != 0.0 && t_lim >= h {
            let (c0, s0, k0) = carry.unwrap_or_else(|| {
                let (a, b) = s.theta.sin_cos();
                (s.phi.cos().ln(), a, b)
            });
            let k = v / (l * vs);
            let (phm, ph1) = (s.phi + vs * 0.5 * h, s.phi + vs * h);
            let c1 = ph1.cos().ln();
            let tm = s.theta + k * (c0 - phm.cos().ln());
            let t1 = s.theta + k * (c0 - c1);
            let (sm, cm) = tm.sin_cos();
            let (s1, k1) = t1.sin_cos();
            let mut q = State {
                x: s.x + v * h / 6.0 * (k0 + 4.0 * cm + k1),
                y: s.y + v * h / 6.0 * (s0 + 4.0 * sm + s1),
                theta: crate::state::wrap_angle(t1),
                phi: ph1,
            };
            if t_lim <= h {
                q.phi = limit;
                carry = None;
            } else {
                carry = Some((c1, s1, k1));
            }
            q
        } else {
            carry = None;
            advance(s, piece.v, piece.vs, h, l, pm)
        };
        match visit(&next, t + h) {
            Flow::Go => {}
            Flow::Reject => return (s, t, false),
            Flow::Done => return (next, t + h, t + h >= end),
        }
        s = next;
        t += h;
    }
    (s, piece.duration, true)
}

/// Wraps an angle that is at most one turn outside (-π, π] back into it.
#[inline]
fn wrap_near(a: f64) -> f64 {
    if a > std::f64::consts::PI {
        a - std::f64::consts::TAU
    } else if a <= -std::f64::consts::PI {
        a + std::f64::consts::TAU
    } else {
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stepping_matches_the_model() {
        // the fast constant-steering path of step_piece against model::advance step by step
        let robot = Robot::merlin();
        for (phi, v, vs) in [(0.3, 0.8, 0.0), (-0.52, -0.4, 0.0), (0.5235987755982988, 1.0, 0.5), (0.0, 1.0, 0.0), (0.2, 0.7, -0.3)] {
            let piece = Piece { v, vs, duration: 2.37, set_phi: None };
            let s0 = State::new(1.0, 2.0, 3.0, phi);
            let mut a = Vec::new();
            step_piece(s0, &piece, 0.05, &robot, |q, _| {
                a.push(*q);
                Flow::Go
            });
            let mut s = s0;
            let mut t = 0.0;
            for q in &a {
                let h = 0.05f64.min(2.37 - t);
                s = advance(s, v, vs, h, robot.wheelbase, robot.max_steer);
                t += h;
                assert!((s.x - q.x).abs() < 1e-9 && (s.y - q.y).abs() < 1e-9, "{s:?} vs {q:?}");
                assert!(crate::state::wrap_angle(s.theta - q.theta).abs() < 1e-9 && (s.phi - q.phi).abs() < 1e-12);
            }
            assert!((t - 2.37).abs() < 1e-9);
        }
    }
}

/// Where an edge came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EdgeOrigin {
    /// A sampled control of the RRT (subject to the circle limitation).
    Tree,
    /// A Reeds-Shepp/Dubins curve from a tree node toward a guided sample (merlin's extension).
    Steer,
    /// The analytic Reeds-Shepp/Dubins connection to the goal.
    Connection,
    /// A shortcut that replaced part of the path.
    Shortcut,
    /// A stretch of a Hybrid-A* path (its primitives and analytic expansion).
    Search,
}

/// One edge: a control held for a duration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Edge {
    /// The control.
    pub control: Control,
    /// How long it is held [s].
    pub duration: f64,
    /// Where the edge came from.
    pub origin: EdgeOrigin,
}

/// One timed state of the dense trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Time since the start [s].
    pub t: f64,
    /// Position x [m].
    pub x: f64,
    /// Position y [m].
    pub y: f64,
    /// Heading [rad].
    pub theta: f64,
    /// Steering angle [rad].
    pub phi: f64,
    /// Commanded speed at this state [m/s].
    pub v: f64,
}

/// A trajectory: a start state and the edges applied in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// The start state.
    pub start: State,
    /// The edges, in order.
    pub edges: Vec<Edge>,
}

impl Trajectory {
    /// Total duration D_P [s].
    pub fn duration(&self) -> f64 {
        self.edges.iter().map(|e| e.duration).sum()
    }

    /// The state at the start of each edge, and the end state last (`edges.len() + 1` states).
    pub fn edge_states(&self, robot: &Robot, dt: f64) -> Vec<State> {
        let mut out = Vec::with_capacity(self.edges.len() + 1);
        let mut s = self.start;
        out.push(s);
        for e in &self.edges {
            s = run_edge(s, e, robot, dt);
            out.push(s);
        }
        out
    }

    /// The end state.
    pub fn end_state(&self, robot: &Robot, dt: f64) -> State {
        self.edges.iter().fold(self.start, |s, e| run_edge(s, e, robot, dt))
    }

    /// The pieces with their start states.
    pub fn pieces(&self, robot: &Robot, dt: f64) -> Vec<(State, Piece)> {
        let mut out = Vec::new();
        let mut s = self.start;
        for e in &self.edges {
            for p in e.control.pieces(s.phi, e.duration, robot).into_iter().flatten() {
                out.push((s, p));
                s = step_piece(s, &p, dt, robot, |_, _| Flow::Go).0;
            }
        }
        out
    }

    /// The dense timed states, at most `dt` apart, starting with the start state: exactly the
    /// states the planner checked.
    pub fn samples(&self, robot: &Robot, dt: f64) -> Vec<Sample> {
        let mut out = Vec::new();
        let mut t0 = 0.0;
        let first_v = self.edges.first().map_or(0.0, |e| e.control.speed());
        let s = self.start;
        out.push(Sample { t: 0.0, x: s.x, y: s.y, theta: s.theta, phi: s.phi, v: first_v });
        for (s, p) in self.pieces(robot, dt) {
            if let Some(phi) = p.set_phi {
                out.push(Sample { t: t0, x: s.x, y: s.y, theta: s.theta, phi, v: p.v });
            }
            step_piece(s, &p, dt, robot, |q, t| {
                out.push(Sample { t: t0 + t, x: q.x, y: q.y, theta: q.theta, phi: q.phi, v: p.v });
                Flow::Go
            });
            t0 += p.duration;
        }
        out
    }

    /// Driven path length [m]: ∫ |v| dt.
    pub fn length(&self, robot: &Robot, dt: f64) -> f64 {
        self.pieces(robot, dt).iter().map(|(_, p)| p.v.abs() * p.duration).sum()
    }

    /// Indices into [`Trajectory::samples`] where the driving direction reverses (cusps): the
    /// first sample of motion in the new direction. Standstill (v = 0) does not end a direction.
    pub fn cusp_indices(samples: &[Sample]) -> Vec<usize> {
        let mut out = Vec::new();
        let mut dir = 0.0f64;
        for (i, s) in samples.iter().enumerate().skip(1) {
            if s.v != 0.0 {
                let d = s.v.signum();
                if dir != 0.0 && d != dir {
                    out.push(i);
                }
                dir = d;
            }
        }
        out
    }
}

/// The state after holding `e` from `s`.
pub fn run_edge(s: State, e: &Edge, robot: &Robot, dt: f64) -> State {
    let mut s = s;
    for p in e.control.pieces(s.phi, e.duration, robot).into_iter().flatten() {
        s = step_piece(s, &p, dt, robot, |_, _| Flow::Go).0;
    }
    s
}
