//! Recovery behaviours: what the planning node tries, in the order `config/nodes/recovery.toml`
//! gives, when a search for the goal finds nothing, before it gives the goal up (Nav2 answers
//! the same with a behaviour tree: clear the costmap, spin, back up, wait). Each step ends in a
//! new search; a step that cannot run where the robot stands is skipped with its reason.
//!
//! - `unguided`: search again without the geodesic guide and with twice the time (the guide's
//!   corridor may run through a passage too narrow to drive);
//! - `clear`: ask mapping to forget what it found within `clear_radius` of the robot (a person
//!   since gone, a finding fused at a noisy pose), then search on the cleared map;
//! - `wait`: stand for `wait` seconds (a person or a door may move), then search again;
//! - `back_up`: reverse up to `back_up` metres along the path driven, each pose checked with the
//!   robot's real footprint (it stood there a moment ago; only a finding since may block it, not
//!   the safety margin it may have passed within), then search from there;
//! - `turn`: a short manoeuvre to about the same place facing the goal (or a quarter turn when it
//!   faces it already), searched within `turn_time_limit`, then search from there;
//! - `squeeze`: search again with the planning node's extra margin dropped (the robot's own
//!   safety margin kept) and at most `squeeze_speed`: a passage as narrow as the robot with its
//!   margins (a door half blocked by something found) is driven slowly rather than given up.
//!   Last, since it gives up clearance.

use std::collections::VecDeque;

use merlin_interfaces::VehicleState;
use merlin_planner::Sample;
use merlin_world::CollisionChecker;
use serde::Deserialize;

/// One recovery behaviour.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Step {
    /// Search again without the guide, with twice the time.
    Unguided,
    /// Ask mapping to forget its findings around the robot, then search again.
    Clear,
    /// Stand still for a while, then search again.
    Wait,
    /// Reverse along the path driven, then search again.
    BackUp,
    /// Turn by a short manoeuvre, then search again.
    Turn,
    /// Search again without the extra margin, slowly.
    Squeeze,
}

/// The recovery behaviours and their settings (`[recovery]` of `config/nodes/recovery.toml`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecoveryConfig {
    /// The behaviours, in order; the goal is given up after the last.
    pub steps: Vec<Step>,
    /// `wait`: how long [s].
    pub wait: f64,
    /// `clear`: the radius about the robot [m].
    pub clear_radius: f64,
    /// `clear`: how long to wait for mapping's cleared map [s] before searching anyway.
    pub clear_timeout: f64,
    /// `back_up`: the longest reverse [m]; shorter when the path driven is.
    pub back_up: f64,
    /// `back_up`: the speed [m/s] (at most the robot's reverse speed).
    pub back_up_speed: f64,
    /// `turn`: the search's time limit [s].
    pub turn_time_limit: f64,
    /// `squeeze`: the fastest speed [m/s] of the plan without the extra margin.
    pub squeeze_speed: f64,
    /// A manoeuvre (`back_up`, `turn`) that has not ended this long [s] after its planned
    /// duration is over: the search starts anyway.
    pub manoeuvre_timeout: f64,
    /// A failure farther than this [m] from where the robot stood at the one that began the
    /// sequence starts it again from the first step (the robot got on and met something else).
    pub restart_distance: f64,
    /// Recoveries one goal may use in all; then it is given up.
    pub max_per_goal: usize,
}

impl RecoveryConfig {
    /// Checks the numbers, naming the field.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("wait", self.wait),
            ("clear_radius", self.clear_radius),
            ("clear_timeout", self.clear_timeout),
            ("back_up", self.back_up),
            ("back_up_speed", self.back_up_speed),
            ("turn_time_limit", self.turn_time_limit),
            ("squeeze_speed", self.squeeze_speed),
            ("manoeuvre_timeout", self.manoeuvre_timeout),
            ("restart_distance", self.restart_distance),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("recovery.{name}: must be a finite number > 0, got {v}"));
            }
        }
        Ok(())
    }
}

/// Poses at least this far apart [m] make the path driven.
const DRIVEN_SPACING: f64 = 0.02;
/// Poses of the path driven kept.
const DRIVEN_KEPT: usize = 500;

/// The path the robot drove (forward only: a back-up retraces it), newest last.
#[derive(Debug, Clone, Default)]
pub struct DrivenPath {
    poses: VecDeque<VehicleState>,
}

impl DrivenPath {
    /// A state: kept when the robot drove forward at least the spacing since the last one; a
    /// reverse ends the path (a back-up never retraces it the wrong way round).
    pub fn on_state(&mut self, s: &VehicleState) {
        if s.v < -crate::STANDING_SPEED {
            self.poses.clear();
            return;
        }
        let far = self.poses.back().is_none_or(|p| (p.pose.x - s.pose.x).hypot(p.pose.y - s.pose.y) >= DRIVEN_SPACING);
        if far && s.v > crate::STANDING_SPEED {
            if self.poses.len() == DRIVEN_KEPT {
                self.poses.pop_front();
            }
            self.poses.push_back(*s);
        }
    }

    /// A reverse from `from` back along the path driven, up to `length` metres at `speed` [m/s],
    /// every sample free in `checker` (the first that is not ends it); `None` when less than a
    /// tenth of `length` or 5 cm is free.
    pub fn back_up(&self, from: &VehicleState, length: f64, speed: f64, checker: &CollisionChecker) -> Option<Vec<Sample>> {
        let mut out = vec![Sample { t: 0.0, x: from.pose.x, y: from.pose.y, theta: from.pose.theta, phi: from.phi, v: -speed }];
        let mut driven = 0.0;
        for p in self.poses.iter().rev() {
            let last = out[out.len() - 1];
            let step = (p.pose.x - last.x).hypot(p.pose.y - last.y);
            if step < 1e-9 {
                continue;
            }
            if driven + step > length || !checker.is_valid(p.pose.x, p.pose.y, p.pose.theta) {
                break;
            }
            driven += step;
            out.push(Sample { t: last.t + step / speed, x: p.pose.x, y: p.pose.y, theta: p.pose.theta, phi: p.phi, v: -speed });
        }
        (driven >= (0.1 * length).max(0.05)).then_some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use merlin_interfaces::{Header, Pose2};
    use merlin_world::{Bounds, Footprint, Obstacle, Scene, World};
    use std::sync::Arc;

    fn at(x: f64, v: f64) -> VehicleState {
        VehicleState { header: Header::default(), pose: Pose2 { x, y: 2.0, theta: 0.0 }, v, phi: 0.01 }
    }

    fn checker(obstacles: Vec<Obstacle>) -> CollisionChecker {
        let s = Scene { bounds: Bounds { xmin: 0.0, xmax: 10.0, ymin: 0.0, ymax: 4.0 }, obstacles };
        CollisionChecker::new(Arc::new(World::from_scene(&s, Some(0.05)).unwrap()), Footprint::Disc { radius: 0.3 })
    }

    #[test]
    fn a_back_up_retraces_the_path_driven_forward() {
        let mut d = DrivenPath::default();
        for i in 0..=100 {
            d.on_state(&at(1.0 + i as f64 * 0.01, 0.5));
        }
        d.on_state(&at(2.0, 0.0));
        let s = d.back_up(&at(2.0, 0.0), 0.5, 0.25, &checker(Vec::new())).expect("free behind");
        assert!(s.iter().all(|p| p.v == -0.25 && p.theta == 0.0), "reverse, facing as driven");
        let end = s.last().unwrap();
        assert!((end.x - 1.5).abs() < 0.021, "0.5 m back: {end:?}");
        assert!((end.t - 2.0).abs() < 0.1, "0.5 m at 0.25 m/s: {end:?}");
        // something behind now (found since): the back-up ends before it
        let blocked = checker(vec![Obstacle::Circle { cx: 1.3, cy: 2.0, r: 0.2 }]);
        let s = d.back_up(&at(2.0, 0.0), 0.5, 0.25, &blocked).expect("part of it is free");
        assert!(s.iter().all(|p| blocked.is_valid(p.x, p.y, p.theta)) && s.last().unwrap().x > 1.79, "{:?}", s.last());
        // a reverse ends the path driven: nothing to retrace
        d.on_state(&at(1.9, -0.3));
        assert!(d.back_up(&at(1.9, 0.0), 0.5, 0.25, &checker(Vec::new())).is_none());
    }

    #[test]
    fn the_shipped_settings_are_valid() {
        let c: RecoveryConfig = merlin_presets::node_table(None, "recovery", merlin_presets::RECOVERY).unwrap();
        c.validate().unwrap();
        assert_eq!(c.steps, [Step::Unguided, Step::Clear, Step::Wait, Step::BackUp, Step::Turn, Step::Squeeze]);
        let bad = RecoveryConfig { wait: -1.0, ..c };
        assert_eq!(bad.validate().unwrap_err(), "recovery.wait: must be a finite number > 0, got -1");
    }
}
