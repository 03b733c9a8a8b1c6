//! The reference a controller follows: a trajectory split at its cusps into segments of one
//! driving direction, the robot's place on the current segment (found forward only, so a path
//! that passes the same place twice is not skipped), its errors against that place, and what lies
//! ahead (the segment's end, its curvature, the point a distance or a time ahead).

use merlin_interfaces::TrajectoryPoint;

use crate::Errors;

/// Wraps an angle into (−π, π].
pub fn wrap(a: f64) -> f64 {
    let t = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU);
    t - std::f64::consts::PI
}

/// Cross-track and heading error of the pose (x, y, θ) against the point `p` (the along-track
/// error is the controller's; 0 here).
pub fn errors_at(p: &TrajectoryPoint, x: f64, y: f64, theta: f64) -> Errors {
    let (sp, cp) = p.theta.sin_cos();
    Errors { cross_track: -sp * (x - p.x) + cp * (y - p.y), heading: wrap(theta - p.theta), along: 0.0 }
}

/// Standstill steering is done when the wheels are this close to the planned angle [rad].
pub const STANDSTILL_STEER_TOL: f64 = 0.05;

/// What the reference asks for at the robot's place, before any steering law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Waypoint {
    /// Drive on along the segment.
    Drive,
    /// Stand and turn the wheels to this angle (the plan does so here).
    SteerInPlace(f64),
    /// The segment's end (a cusp) was reached; stand, the next segment starts with this angle.
    NextSegment(f64),
    /// The last segment's end was reached.
    End,
}

/// A trajectory and the robot's place on it.
#[derive(Debug, Clone, Default)]
pub struct Reference {
    points: Vec<TrajectoryPoint>,
    /// (first, last) point index of each segment.
    segments: Vec<(usize, usize)>,
    seg: usize,
    idx: usize,
    /// Whether the robot has been located once (the first search covers every segment: a
    /// tracker restarted mid-run finds the robot wherever it is).
    located: bool,
}

impl Reference {
    /// The reference of `points`, to be followed from the segment the robot turns out nearest to.
    pub fn new(points: Vec<TrajectoryPoint>) -> Self {
        let mut segments = Vec::new();
        let mut start = 0;
        for (i, p) in points.iter().enumerate() {
            if p.cusp && i > start {
                segments.push((start, i - 1));
                start = i;
            }
        }
        if !points.is_empty() {
            segments.push((start, points.len() - 1));
        }
        Self { points, segments, seg: 0, idx: 0, located: false }
    }

    /// Whether there is nothing to follow.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The points.
    pub fn points(&self) -> &[TrajectoryPoint] {
        &self.points
    }

    /// Index of the robot's place.
    pub fn index(&self) -> usize {
        self.idx
    }

    /// The robot's place.
    pub fn point(&self) -> TrajectoryPoint {
        self.points[self.idx]
    }

    /// (first, last) point of the current segment.
    pub fn segment(&self) -> (usize, usize) {
        self.segments[self.seg]
    }

    /// Whether the current segment is the last.
    pub fn on_last_segment(&self) -> bool {
        self.seg + 1 >= self.segments.len()
    }

    /// Driving direction of the current segment: +1 forward, −1 reverse.
    pub fn direction(&self) -> f64 {
        let (a, b) = self.segment();
        self.points[a..=b].iter().find(|p| p.v != 0.0).map_or(1.0, |p| p.v.signum())
    }

    /// Finds the robot's place: the nearest point ahead on the current segment (on the first
    /// call, on the nearest segment). Returns its index.
    pub fn locate(&mut self, x: f64, y: f64, theta: f64) -> usize {
        if !self.located {
            let nearest = |&(a, b): &(usize, usize)| {
                self.points[a..=b]
                    .iter()
                    .map(|p| (p.x - x).hypot(p.y - y) + wrap(theta - p.theta).abs() * 0.5)
                    .fold(f64::INFINITY, f64::min)
            };
            self.seg =
                (0..self.segments.len()).min_by(|&i, &j| nearest(&self.segments[i]).total_cmp(&nearest(&self.segments[j]))).unwrap_or(0);
            self.idx = self.segments[self.seg].0;
        }
        let (s0, s1) = self.segment();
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
        self.idx
    }

    /// Moves the robot's place to point `i` (clamped into the current segment), as after a
    /// manoeuvre that rejoined there.
    pub fn place_at(&mut self, i: usize) {
        let (s0, s1) = self.segment();
        self.idx = i.clamp(s0, s1);
        self.located = true;
    }

    /// Takes the next segment; false on the last.
    pub fn next_segment(&mut self) -> bool {
        if self.on_last_segment() {
            return false;
        }
        self.seg += 1;
        self.idx = self.segments[self.seg].0;
        true
    }

    /// Path length from the robot's place to the end of the segment [m].
    pub fn remaining(&self) -> f64 {
        let (_, s1) = self.segment();
        self.points[self.idx..=s1].windows(2).map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y)).sum()
    }

    /// The segment's last point (a cusp or the goal).
    pub fn end(&self) -> TrajectoryPoint {
        self.points[self.segment().1]
    }

    /// Whether (x, y) is at the segment's end: within `tol` of it with less than a metre of path
    /// left (a segment that ends near its own start is still driven), or past it with less than
    /// `tol` left.
    pub fn at_end(&self, x: f64, y: f64, tol: f64) -> bool {
        let e = self.end();
        let (se, ce) = e.theta.sin_cos();
        let past = self.direction() * (ce * (x - e.x) + se * (y - e.y)) >= 0.0;
        let remaining = self.remaining();
        ((e.x - x).hypot(e.y - y) < tol && remaining < 1.0) || (remaining < tol && past)
    }

    /// The point `dist` metres of path ahead of the robot's place on this segment (its end when
    /// the segment is shorter), with its index.
    pub fn ahead(&self, dist: f64) -> (usize, TrajectoryPoint) {
        let (_, s1) = self.segment();
        let mut s = 0.0;
        for i in self.idx..s1 {
            s += (self.points[i + 1].x - self.points[i].x).hypot(self.points[i + 1].y - self.points[i].y);
            if s >= dist {
                return (i + 1, self.points[i + 1]);
            }
        }
        (s1, self.points[s1])
    }

    /// The first point of this segment planned `dt` seconds after the robot's place (its end
    /// when none is).
    pub fn later(&self, dt: f64) -> TrajectoryPoint {
        let (_, s1) = self.segment();
        let t = self.points[self.idx].t + dt;
        self.points[self.idx..=s1].iter().find(|q| q.t >= t).copied().unwrap_or(self.points[s1])
    }

    /// The planned speed magnitude from the robot's place (the next moving point's).
    pub fn plan_speed(&self) -> Option<f64> {
        let (_, s1) = self.segment();
        self.points[self.idx..=s1].iter().find(|q| q.v != 0.0).map(|q| q.v.abs())
    }

    /// Largest planned path curvature |tan φ| / l within `dist` metres ahead [1/m].
    pub fn curvature_ahead(&self, dist: f64, wheelbase: f64) -> f64 {
        let (_, s1) = self.segment();
        let mut s = 0.0;
        let mut k = self.points[self.idx].phi.tan().abs() / wheelbase;
        for i in self.idx..s1 {
            s += (self.points[i + 1].x - self.points[i].x).hypot(self.points[i + 1].y - self.points[i].y);
            if s > dist {
                break;
            }
            k = k.max(self.points[i + 1].phi.tan().abs() / wheelbase);
        }
        k
    }

    /// When the plan turns the wheels at standstill from the robot's place: the steering angle
    /// to reach and the index of the run's last standstill point.
    pub fn standstill_steering(&self) -> Option<(f64, usize)> {
        let (_, s1) = self.segment();
        if self.points[self.idx].v != 0.0 || self.idx >= s1 {
            return None;
        }
        let mut j = self.idx;
        while j < s1 && self.points[j + 1].v == 0.0 {
            j += 1;
        }
        Some((self.points[j].phi, j))
    }

    /// What to do at the robot's place (call after [`Reference::locate`]): finish a standstill
    /// steering run of the plan, or take the next segment at a cusp, or stop at the end.
    pub fn waypoint(&mut self, x: f64, y: f64, phi: f64, tol: f64) -> Waypoint {
        if let Some((target, last)) = self.standstill_steering() {
            if (phi - target).abs() > STANDSTILL_STEER_TOL {
                return Waypoint::SteerInPlace(target);
            }
            self.idx = (last + 1).min(self.segment().1);
        }
        if self.at_end(x, y, tol) {
            return if self.next_segment() { Waypoint::NextSegment(self.points[self.idx].phi) } else { Waypoint::End };
        }
        Waypoint::Drive
    }

    /// Index of the point nearest to (x, y) within `window` metres of path either side of the
    /// robot's place on this segment (for a controller whose reference is not the rear axle).
    pub fn nearest_near(&self, x: f64, y: f64, window: f64) -> usize {
        let (s0, s1) = self.segment();
        let d = |i: usize| (self.points[i].x - x).hypot(self.points[i].y - y);
        let mut best = self.idx;
        let mut s = 0.0;
        let mut i = self.idx;
        while i < s1 && s < window {
            s += (self.points[i + 1].x - self.points[i].x).hypot(self.points[i + 1].y - self.points[i].y);
            i += 1;
            if d(i) < d(best) {
                best = i;
            }
        }
        let (mut s, mut i) = (0.0, self.idx);
        while i > s0 && s < window {
            s += (self.points[i].x - self.points[i - 1].x).hypot(self.points[i].y - self.points[i - 1].y);
            i -= 1;
            if d(i) < d(best) {
                best = i;
            }
        }
        best
    }

    /// Errors of (x, y, θ) against the robot's place.
    pub fn errors(&self, x: f64, y: f64, theta: f64) -> Errors {
        errors_at(&self.points[self.idx], x, y, theta)
    }
}
