//! The objective: the paper's criteria (N_fail, L_T, C_R, A_S, D_P, D_S) folded into one cost
//! per trial, lower is better, averaged over every scene and seed an individual is tried on.
//!
//! A solved trial costs
//! `l_t·(L_T − 1) + c_r·C_R + a_s·A_S/tol + d_p·(D_P·v_max/L_d − 1) + d_s·checks/effort_checks`,
//! capped at `fail`; a failed trial costs `fail`, so no solution ever costs more than a failure.
//! Every term is dimensionless: L_T and D_P against the straight line at top speed, A_S against
//! the goal's position tolerance, and the search effort D_S as footprint collision checks (the
//! work that dominates the search time, so k controls per iteration count k times) over a
//! reference count. Unlike seconds, the count is the same on every run, so a tuning run is
//! reproducible from its seed.

use merlin_planner::metrics::PlanMetrics;
use merlin_planner::{ConfigError, Problem, Robot};
use serde::{Deserialize, Serialize};

/// Weights of the criteria (`[tune.objective]` in `config/tune.toml`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Weights {
    /// Cost of a failed trial (N_fail), and the cap of a solved one's.
    pub fail: f64,
    /// Of L_T − 1.
    pub l_t: f64,
    /// Of C_R.
    pub c_r: f64,
    /// Of A_S over the goal's position tolerance.
    pub a_s: f64,
    /// Of D_P over the straight line's time at top speed, minus 1.
    pub d_p: f64,
    /// Of D_S, as collision checks over the reference count.
    pub d_s: f64,
}

impl Weights {
    /// Checks every weight, naming the first bad one under `field.`.
    pub fn validate(&self, field: &str) -> Result<(), ConfigError> {
        for (name, v) in
            [("fail", self.fail), ("l_t", self.l_t), ("c_r", self.c_r), ("a_s", self.a_s), ("d_p", self.d_p), ("d_s", self.d_s)]
        {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ConfigError::new(format!("{field}.{name}"), format!("must be a finite number >= 0, got {v}")));
            }
        }
        if self.fail <= 0.0 {
            return Err(ConfigError::new(format!("{field}.fail"), "must be > 0: a failure has to cost something"));
        }
        Ok(())
    }
}

/// What one trial contributes, dimensionless.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Trial {
    /// Whether a trajectory was found.
    pub found: bool,
    /// L_T.
    pub l_t: f64,
    /// C_R.
    pub c_r: f64,
    /// A_S over the position tolerance.
    pub a_s: f64,
    /// D_P·v_max/L_d.
    pub d_p: f64,
    /// Collision checks over the reference count.
    pub effort: f64,
    /// CPU seconds spent (reported, not part of the cost).
    pub seconds: f64,
}

impl Trial {
    /// A trial that found nothing, after `effort` of search and `seconds`.
    pub fn failed(effort: f64, seconds: f64) -> Self {
        Self { found: false, l_t: f64::NAN, c_r: f64::NAN, a_s: f64::NAN, d_p: f64::NAN, effort, seconds }
    }

    /// The trial of a planning call on `problem`: `metrics` when solved, and the collision
    /// `checks` it made against the reference count `effort_checks`.
    pub fn of(metrics: Option<&PlanMetrics>, problem: &Problem, robot: &Robot, checks: u64, effort_checks: u64, seconds: f64) -> Self {
        let airline = (problem.goal.x - problem.start.x).hypot(problem.goal.y - problem.start.y).max(1e-9);
        let effort = checks as f64 / effort_checks.max(1) as f64;
        match metrics {
            Some(m) => Self {
                found: true,
                l_t: m.l_t,
                c_r: m.c_r,
                a_s: m.a_s / problem.goal.pos_tol.max(1e-9),
                d_p: m.d_p * robot.v_max / airline,
                effort,
                seconds,
            },
            None => Self::failed(effort, seconds),
        }
    }

    /// Its cost under `w`.
    pub fn cost(&self, w: &Weights) -> f64 {
        if !self.found {
            return w.fail;
        }
        let c = w.l_t * (self.l_t - 1.0).max(0.0)
            + w.c_r * self.c_r
            + w.a_s * self.a_s
            + w.d_p * (self.d_p - 1.0).max(0.0)
            + w.d_s * self.effort;
        if c.is_finite() { c.min(w.fail) } else { w.fail }
    }
}
