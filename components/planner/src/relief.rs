//! A start or a goal within the safety margin. The robot stands where it stands: localisation
//! noise in a door, or an obstacle found beside it, can put its own pose inside its margin, and
//! a refusal would strand it. Where the real footprint is free, the planner plans out of (or
//! into) such a pose with relief zones (merlin_world::relief): near the pose the footprint
//! checked is the real one grown by the largest margin that is free there, growing back ring by
//! ring to the full margin over `length` metres; beyond, the full margin applies. A pose whose
//! real footprint collides is still refused: that is the map's mistake or the pose's.

use merlin_world::{CollisionChecker, ReliefZone};

use crate::rrt::{Failure, Planner, Problem};

/// Rings between the pose's own margin and the full one.
pub const RELIEF_RINGS: usize = 4;

/// Margins tried at a pose, from the full one down to none.
const MARGIN_STEPS: usize = 8;

/// A planner for a problem, relieved where its start or goal lies within the margin.
#[derive(Debug, Clone)]
pub struct Relieved {
    /// The planner to search with (its checker carries the zones).
    pub planner: Planner,
    /// The margin [m] free at the start, when it lies within the full margin.
    pub start_margin: Option<f64>,
    /// The margin [m] free at the goal, when it lies within the full margin.
    pub goal_margin: Option<f64>,
}

impl Planner {
    /// This planner for `problem`, relieved over `length` metres about a start or goal that
    /// collides only within the robot's safety margin. Fails as [`Planner::validate_problem`]
    /// does when the problem is bad otherwise or the real footprint collides.
    pub fn relieved(&self, problem: &Problem, length: f64) -> Result<Relieved, Failure> {
        match self.validate_problem(problem) {
            Ok(()) => return Ok(Relieved { planner: self.clone(), start_margin: None, goal_margin: None }),
            Err(Failure::StartInCollision(..) | Failure::GoalInCollision(..)) => {}
            Err(f) => return Err(f),
        }
        let real = self.robot().footprint;
        let full = self.robot().safety_margin;
        let world = self.checker().world().clone();
        // the largest margin, in steps of an eighth, at which one of the poses is free
        let free_margin = |poses: &[(f64, f64, f64)]| {
            (0..=MARGIN_STEPS).rev().map(|k| full * k as f64 / MARGIN_STEPS as f64).find(|&m| {
                let c = CollisionChecker::new(world.clone(), real.grown(m));
                poses.iter().any(|&(x, y, t)| c.is_valid(x, y, t))
            })
        };
        let mut zones = Vec::new();
        let s = problem.start;
        let start_margin = if self.checker().is_valid(s.x, s.y, s.theta) {
            None
        } else {
            let m = free_margin(&[(s.x, s.y, s.theta)]).ok_or(Failure::StartInCollision(s.x, s.y, s.theta))?;
            zones.push(ReliefZone::growing(s.x, s.y, real, m, full, length, RELIEF_RINGS));
            Some(m)
        };
        let g = problem.goal;
        let headings = g.poses_checked();
        let goal_margin = if headings.iter().any(|&(x, y, t)| self.checker().is_valid(x, y, t)) {
            None
        } else {
            let m = free_margin(&headings).ok_or(Failure::GoalInCollision(g.x, g.y, g.theta))?;
            // the innermost ring holds the whole goal region
            let mut zone = ReliefZone::growing(g.x, g.y, real, m, full, length, RELIEF_RINGS);
            zone.rings.iter_mut().for_each(|(r, _)| *r += g.pos_tol);
            zones.push(zone);
            Some(m)
        };
        let planner = self.with_checker(self.checker().clone().with_relief(zones));
        planner.validate_problem(problem)?;
        Ok(Relieved { planner, start_margin, goal_margin })
    }
}
