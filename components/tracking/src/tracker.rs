//! The three-stage tracker: stage 1 feedback, stage 2 correction manoeuvres, stage 3 replans.

use std::sync::Arc;

use merlin_interfaces::{ReplanReason, TrajectoryPoint};
use merlin_world::CollisionChecker;

use crate::config::TrackerConfig;
use crate::feedback::Feedback;
use crate::manoeuvre::{self, Manoeuvre};
use crate::path::{Reference, Waypoint};
use crate::{Controller, Counts, Errors, Input, Output, Phase, Vehicle};

/// The paper's proposed three-stage position correction.
#[derive(Debug, Clone)]
pub struct Tracker {
    cfg: TrackerConfig,
    vehicle: Vehicle,
    main: Reference,
    /// The manoeuvre being driven (stage 2) and its reference.
    manoeuvre: Option<(Manoeuvre, Reference)>,
    feedback: Feedback,
    phase: Phase,
    checker: Option<Arc<CollisionChecker>>,
    /// Manoeuvres on the current trajectory.
    on_trajectory: u32,
    counts: Counts,
    /// Seconds since the last replan request.
    waiting: f64,
    /// Why the last replan was asked for.
    reason: String,
    /// The same, for the request.
    cause: ReplanReason,
    /// Requests sent for the current replan (1 the first, more for repetitions).
    asks: u32,
    /// Where the robot last made progress while told to drive, and the driving time since [s].
    progress_at: Option<(f64, f64)>,
    stalled: f64,
    /// The speed cap [m/s] (infinite: none).
    speed_limit: f64,
}

impl Tracker {
    /// A tracker with no trajectory and no map (stage 2 needs one: [`Tracker::set_map`]).
    pub fn new(cfg: TrackerConfig, vehicle: Vehicle) -> Self {
        Self {
            cfg,
            vehicle,
            main: Reference::default(),
            manoeuvre: None,
            feedback: Feedback::default(),
            phase: Phase::Idle,
            checker: None,
            on_trajectory: 0,
            counts: Counts::default(),
            waiting: 0.0,
            reason: String::new(),
            cause: ReplanReason::default(),
            asks: 0,
            progress_at: None,
            stalled: 0.0,
            speed_limit: f64::INFINITY,
        }
    }

    /// Caps the speed [m/s] until told otherwise (`f64::INFINITY`: the plan's own): the scan
    /// guard's slow-down.
    pub fn set_speed_limit(&mut self, limit: f64) {
        self.speed_limit = limit;
    }

    /// The map manoeuvres are checked against, if one came.
    pub fn map(&self) -> Option<&Arc<CollisionChecker>> {
        self.checker.as_ref()
    }

    /// The map manoeuvres are checked against (the planner's footprint, safety margin included).
    pub fn set_map(&mut self, checker: Arc<CollisionChecker>) {
        self.checker = Some(checker);
    }

    /// The path the robot follows from its place on it (the manoeuvre's while one is driven), as
    /// far as `horizon` seconds of plan time ahead and at least `min_length` metres (a plan that
    /// is still speeding up covers little in its first second).
    pub fn path_ahead(&self, horizon: f64, min_length: f64) -> &[TrajectoryPoint] {
        let r = self.manoeuvre.as_ref().map_or(&self.main, |(_, r)| r);
        if r.is_empty() {
            return &[];
        }
        let (points, i) = (r.points(), r.index());
        let t0 = points[i].t;
        let mut length = 0.0;
        let mut end = i + 1;
        while end < points.len() && (points[end - 1].t <= t0 + horizon || length < min_length) {
            length += (points[end].x - points[end - 1].x).hypot(points[end].y - points[end - 1].y);
            end += 1;
        }
        &points[i..end]
    }

    /// The manoeuvre being driven, if any.
    pub fn manoeuvre(&self) -> Option<&Manoeuvre> {
        self.manoeuvre.as_ref().map(|(m, _)| m)
    }

    /// Why the last replan was asked for (stage 3), for a person.
    pub fn replan_reason(&self) -> &str {
        &self.reason
    }

    /// Why the last replan was asked for, and how many requests it has sent (1 the first).
    pub fn replan_request(&self) -> (ReplanReason, u32) {
        (self.cause, self.asks)
    }

    fn stop(&self, steer: f64, errors: Errors, replan: bool) -> Output {
        Output { speed: 0.0, steer, errors, phase: self.phase, replan, new_manoeuvre: false, index: self.main.index() }
    }

    /// Stage 3: stop and ask for a replan.
    fn replan(&mut self, steer: f64, errors: Errors, cause: ReplanReason, reason: String) -> Output {
        self.phase = Phase::Replanning;
        self.manoeuvre = None;
        self.counts.replans += 1;
        self.waiting = 0.0;
        self.reason = reason;
        self.cause = cause;
        self.asks = 1;
        (self.progress_at, self.stalled) = (None, 0.0);
        self.stop(steer, errors, true)
    }

    /// Stuck: told to drive for `stuck_after` seconds (counting the cycles whose command would
    /// cover twice `stuck_distance` in that time: a creep towards the goal is not counted)
    /// without moving `stuck_distance` from where it last made progress.
    fn stuck(&mut self, x: f64, y: f64, speed: f64, dt: f64) -> Option<String> {
        let r = self.cfg.replan;
        if speed.abs() < 2.0 * r.stuck_distance / r.stuck_after {
            return None;
        }
        let (px, py) = *self.progress_at.get_or_insert((x, y));
        if (x - px).hypot(y - py) > r.stuck_distance {
            (self.progress_at, self.stalled) = (Some((x, y)), 0.0);
            return None;
        }
        self.stalled += dt;
        (self.stalled >= r.stuck_after).then(|| {
            format!("stuck: told to drive ({speed:.2} m/s) for {:.1} s and moved less than {:.2} m", self.stalled, r.stuck_distance)
        })
    }

    fn beyond(errors: &Errors, cross_track: f64, heading: f64) -> bool {
        errors.cross_track.abs() > cross_track || errors.heading.abs() > heading
    }
}

impl Controller for Tracker {
    fn name(&self) -> &'static str {
        "three_stage"
    }

    fn set_trajectory(&mut self, points: Vec<TrajectoryPoint>) {
        self.phase = if points.is_empty() { Phase::Holding } else { Phase::Following };
        self.main = Reference::new(points);
        self.manoeuvre = None;
        self.feedback.reset();
        self.on_trajectory = 0;
        (self.progress_at, self.stalled) = (None, 0.0);
    }

    fn phase(&self) -> Phase {
        self.phase
    }

    fn counts(&self) -> Counts {
        self.counts
    }

    fn update(&mut self, input: &Input) -> Output {
        let (x, y, theta, phi) = (input.x, input.y, input.theta, input.phi);
        match self.phase {
            Phase::Following | Phase::Correcting => {}
            Phase::Replanning => {
                self.waiting += input.dt;
                let again = self.waiting >= self.cfg.replan.retry;
                if again {
                    self.waiting = 0.0;
                    self.asks += 1;
                }
                return self.stop(phi, Errors::default(), again);
            }
            Phase::Idle | Phase::Holding | Phase::Reached => return self.stop(phi, Errors::default(), false),
        }
        let tol = self.cfg.segment_tol;
        let mut new_manoeuvre = false;
        if self.phase == Phase::Correcting {
            let (_, r) = self.manoeuvre.as_mut().expect("correcting has a manoeuvre");
            r.locate(x, y, theta);
            let errors = r.errors(x, y, theta);
            if Self::beyond(&errors, self.cfg.replan.cross_track, self.cfg.replan.heading) {
                let why =
                    format!("left the correction manoeuvre (cross-track {:.2} m, heading {:.2} rad)", errors.cross_track, errors.heading);
                return self.replan(phi, errors, ReplanReason::LeftManoeuvre, why);
            }
            match r.waypoint(x, y, phi, tol) {
                Waypoint::Drive => {}
                Waypoint::SteerInPlace(s) => return self.stop(s, errors, false),
                Waypoint::NextSegment(s) => {
                    self.feedback.reset();
                    return self.stop(s, errors, false);
                }
                Waypoint::End => {
                    // back on the trajectory: stage 1 from the rejoin point
                    let (m, _) = self.manoeuvre.take().expect("correcting has a manoeuvre");
                    self.main.place_at(m.rejoin);
                    self.phase = Phase::Following;
                    self.feedback.reset();
                    return self.stop(phi, errors, false);
                }
            }
        } else {
            self.main.locate(x, y, theta);
            let errors = self.main.errors(x, y, theta);
            // far from its place on the path in any direction counts too (e.g. pushed ahead)
            let p = self.main.point();
            let off = (p.x - x).hypot(p.y - y);
            let c = self.cfg.correction;
            if Self::beyond(&errors, c.cross_track, c.heading) || off > c.cross_track.max(self.cfg.replan.cross_track) {
                if self.on_trajectory >= c.max_per_trajectory {
                    let why = format!("deviated again after {} manoeuvres on this trajectory", self.on_trajectory);
                    return self.replan(phi, errors, ReplanReason::DeviatedAgain, why);
                }
                match manoeuvre::plan(&self.main, (x, y, theta), &self.vehicle, &c, self.checker.as_deref()) {
                    Ok(m) => {
                        let mut r = Reference::new(m.points.clone());
                        r.locate(x, y, theta);
                        self.manoeuvre = Some((m, r));
                        self.phase = Phase::Correcting;
                        self.on_trajectory += 1;
                        self.counts.corrections += 1;
                        self.feedback.reset();
                        new_manoeuvre = true;
                    }
                    Err(e) => {
                        let why = format!("deviated (cross-track {:.2} m, heading {:.2} rad) and {e}", errors.cross_track, errors.heading);
                        return self.replan(phi, errors, ReplanReason::NoManoeuvre, why);
                    }
                }
            } else {
                // the goal is a pose to stand on; a cusp only a place to turn back at
                let tol = if self.main.on_last_segment() { self.cfg.goal_tol } else { tol };
                match self.main.waypoint(x, y, phi, tol) {
                    Waypoint::Drive => {}
                    Waypoint::SteerInPlace(s) => return self.stop(s, errors, false),
                    Waypoint::NextSegment(s) => {
                        self.feedback.reset();
                        return self.stop(s, errors, false);
                    }
                    Waypoint::End => {
                        self.phase = Phase::Reached;
                        return self.stop(phi, errors, false);
                    }
                }
            }
        }
        let r = match &self.manoeuvre {
            Some((_, r)) => r,
            None => &self.main,
        };
        let (speed, steer, errors) = self.feedback.control(&self.cfg.feedback, r, &self.vehicle, input, self.speed_limit);
        if let Some(why) = self.stuck(x, y, speed, input.dt) {
            return self.replan(phi, errors, ReplanReason::Stuck, why);
        }
        Output { speed, steer, errors, phase: self.phase, replan: false, new_manoeuvre, index: self.main.index() }
    }
}
