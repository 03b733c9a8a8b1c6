//! merlin's trajectory tracking (no I/O): the paper's proposed three-stage position correction,
//! and the usual baselines.
//!
//! - Stage 1 ([`feedback`]): feedback on cross-track, heading and along-track error around the
//!   planned controls, the speed regulated in curves and toward cusps and the goal.
//! - Stage 2 ([`manoeuvre`]): past a threshold, a Reeds-Shepp manoeuvre (Dubins when the robot
//!   does not reverse) from where the robot is back onto the trajectory a little ahead,
//!   collision-checked against the current map, followed by the same feedback.
//! - Stage 3 ([`Tracker`]): when no manoeuvre is feasible, a manoeuvre is left too, or the robot
//!   keeps deviating, it stops and asks the planner for a new trajectory from here, and holds
//!   still until one arrives.
//!
//! Reverse segments and cusps are followed ([`path::Reference`] splits a trajectory at its cusps);
//! the goal is approached to the segment tolerance and the robot stops there.
//! [`baselines`] holds open loop (the paper's experiment), pure pursuit (plain and regulated) and
//! Stanley behind the same [`Controller`] trait. Their closed loop with the simulated rover, and
//! its tests, live in `merlin-evaluation` (`closed_loop`), which `merlin bench-track` runs.

#![warn(missing_docs)]

pub mod baselines;
pub mod config;
pub mod feedback;
pub mod manoeuvre;
pub mod node;
pub mod path;
pub mod scan_guard;
mod tracker;

use merlin_interfaces::TrajectoryPoint;
use serde::Serialize;

pub use config::TrackerConfig;
pub use tracker::Tracker;

/// What a controller is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// No trajectory yet.
    Idle,
    /// Stage 1: following the trajectory.
    Following,
    /// Stage 2: driving a correction manoeuvre back onto the trajectory.
    Correcting,
    /// Stage 3: stopped, waiting for the planner's new trajectory.
    Replanning,
    /// Stopped on an empty trajectory (the planner is replanning on its own).
    Holding,
    /// Stopped at the end of the trajectory.
    Reached,
}

impl Phase {
    /// The stage of the position correction: 1, 2 or 3; 0 when not tracking.
    pub fn stage(self) -> u8 {
        match self {
            Phase::Following => 1,
            Phase::Correcting => 2,
            Phase::Replanning => 3,
            Phase::Idle | Phase::Holding | Phase::Reached => 0,
        }
    }
}

/// The errors of the robot against its reference.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Errors {
    /// Left of the path is positive [m].
    pub cross_track: f64,
    /// Robot heading minus path heading [rad].
    pub heading: f64,
    /// Behind the speed profile is positive: distance asked for minus distance driven [m].
    pub along: f64,
}

/// What the controller sees each cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Input {
    /// Position x in `map` [m].
    pub x: f64,
    /// Position y in `map` [m].
    pub y: f64,
    /// Heading [rad].
    pub theta: f64,
    /// Steering angle the servo reports [rad].
    pub phi: f64,
    /// Time since the last cycle [s].
    pub dt: f64,
}

/// One cycle's result.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Output {
    /// Speed command [m/s].
    pub speed: f64,
    /// Steering angle command [rad].
    pub steer: f64,
    /// The errors (against the manoeuvre while correcting).
    pub errors: Errors,
    /// The phase after this cycle.
    pub phase: Phase,
    /// Whether this cycle asks the planner for a new trajectory from here.
    pub replan: bool,
    /// Whether this cycle started a new correction manoeuvre ([`Tracker::manoeuvre`] has it).
    pub new_manoeuvre: bool,
    /// Index of the reference point on the trajectory.
    pub index: usize,
}

/// How often the stages above 1 were needed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct Counts {
    /// Correction manoeuvres started (stage 2).
    pub corrections: u32,
    /// Replans asked for (stage 3; retries of one request not counted).
    pub replans: u32,
}

/// The vehicle parameters a controller needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vehicle {
    /// Wheelbase [m].
    pub wheelbase: f64,
    /// Largest steering angle [rad].
    pub max_steer: f64,
    /// Whether the robot may drive backwards (Reeds-Shepp manoeuvres; Dubins otherwise).
    pub reverse: bool,
    /// Fastest forward speed [m/s].
    pub v_max: f64,
    /// Fastest reverse speed magnitude [m/s].
    pub v_reverse: f64,
}

impl Vehicle {
    /// The vehicle of a planner robot.
    pub fn of(robot: &merlin_planner::Robot) -> Self {
        Self {
            wheelbase: robot.wheelbase,
            max_steer: robot.max_steer,
            reverse: robot.reverse,
            v_max: robot.v_max,
            v_reverse: if robot.reverse { robot.reverse_speed() } else { 0.0 },
        }
    }

    /// Smallest turning radius [m].
    pub fn min_turning_radius(&self) -> f64 {
        self.wheelbase / self.max_steer.tan()
    }
}

/// A trajectory-following controller: the three-stage tracker or a baseline.
pub trait Controller {
    /// Its name in tables (`three_stage`, `open_loop`, `pure_pursuit`, ...).
    fn name(&self) -> &'static str;
    /// Follows `points` from now on; an empty list means hold still.
    fn set_trajectory(&mut self, points: Vec<TrajectoryPoint>);
    /// One control cycle.
    fn update(&mut self, input: &Input) -> Output;
    /// The current phase.
    fn phase(&self) -> Phase;
    /// Stage 2 and 3 counts (0 for the baselines).
    fn counts(&self) -> Counts {
        Counts::default()
    }
}
