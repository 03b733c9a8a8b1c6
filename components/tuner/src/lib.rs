//! Parameter tuning of the planner by a genetic algorithm, as the paper did per scene (§3.6):
//! the genes are its parameters (goal bias, k, [T_min, T_max], Δθ_max, the metric's weights,
//! the adaptive interval), the objective its criteria (N_fail, L_T, C_R, A_S, D_P, D_S).
//!
//! No I/O: [`ga::run`] takes an evaluation function, so `merlin tune` plans on scene files,
//! and the tests on synthetic objectives and on the real planner alike.
//! - [`genome`]: the genes and their decoding into a preset;
//! - [`objective`]: a trial's cost under the criteria's weights;
//! - [`ga`]: selection, crossover, mutation, elitism, parallel evaluation.

#![warn(missing_docs)]

pub mod ga;
pub mod genome;
pub mod objective;

use merlin_planner::metrics::plan_metrics;
use merlin_planner::{ConfigError, Planner, Problem};
use serde::{Deserialize, Serialize};

pub use ga::{Generation, Operators, Outcome, Scored, Tuning};
pub use objective::{Trial, Weights};

/// The tuning settings (`[tune]` in `config/tune.toml`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TuneConfig {
    /// Iteration budget of one trial.
    pub iterations: u64,
    /// Collision checks that make an effort of 1 in the D_S term (about a second of search).
    pub effort_checks: u64,
    /// Wall-clock safety budget of one trial [s]; a trial cut by it is no longer reproducible,
    /// so it should be well above what `iterations` take.
    pub time_limit: f64,
    /// The criteria's weights.
    pub objective: Weights,
    /// The GA's operators.
    pub ga: Operators,
}

impl TuneConfig {
    /// Checks every field, naming the first bad one under `tune.`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.iterations == 0 {
            return Err(ConfigError::new("tune.iterations", "must be at least 1"));
        }
        if self.effort_checks == 0 {
            return Err(ConfigError::new("tune.effort_checks", "must be at least 1"));
        }
        if !(self.time_limit.is_finite() && self.time_limit > 0.0) {
            return Err(ConfigError::new("tune.time_limit", format!("must be a finite number > 0, got {}", self.time_limit)));
        }
        self.objective.validate("tune.objective")?;
        self.ga.validate("tune.ga")
    }
}

/// One trial of `planner` on `problem` with `seed`, timed on `clock`, as the objective sees it;
/// `effort_checks` collision checks make an effort of 1.
pub fn plan_trial(planner: &Planner, problem: &Problem, seed: u64, effort_checks: u64, clock: &dyn Fn() -> f64) -> Trial {
    let out = planner.plan_with_clock(problem, seed, clock);
    let robot = planner.robot();
    let metrics = out.result.as_ref().ok().map(|t| {
        let samples = t.samples(robot, planner.config().dt);
        plan_metrics(t, &samples, robot, planner.checker(), &problem.goal, &out.stats, out.stats.clock_total, out.stats.clock_total)
    });
    Trial::of(metrics.as_ref(), problem, robot, out.stats.collision_checks, effort_checks, out.stats.clock_total)
}

#[cfg(test)]
mod tests;
