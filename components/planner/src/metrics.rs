//! The paper's criteria and merlin's additions, for one plan and for a set of trials.
//!
//! - `l_t` = L / L_d: driven length over the straight-line start-goal distance.
//! - `c_r`, the relative rate of curvature: the mean absolute curvature along the path divided by
//!   the robot's largest curvature, C_R = (1 / (κ_max · L)) ∫ |κ| ds, κ = tan φ / l; 0 for a
//!   straight path, 1 for one driven at full lock throughout (Bench-MR's normalised curvature
//!   idea, made dimensionless by κ_max).
//! - `a_s`: final deviation, the distance of the end position from the goal position [m].
//! - `d_p`: duration of the trajectory [s], standstill steering included.
//! - `d_s`: time to find the solution [s] (as measured by the caller: CPU time of the planning
//!   thread in `merlin bench`).
//! - `length` [m], `cusps`, `min_clearance` [m] (exact distance from the footprint to the nearest
//!   obstacle or map edge over all trajectory states, for the footprint of the checker passed in:
//!   `merlin` passes the real one, so the safety margin the planner keeps is part of it), `nodes`,
//!   `iterations`.

use merlin_world::CollisionChecker;
use serde::Serialize;

use crate::robot::Robot;
use crate::rrt::PlanStats;
use crate::state::{Goal, State, wrap_angle};
use crate::trajectory::{Sample, Trajectory};

/// Metrics of one plan, in SI units.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanMetrics {
    /// L / L_d.
    pub l_t: f64,
    /// Relative rate of curvature (see the module docs).
    pub c_r: f64,
    /// Final position deviation from the goal [m].
    pub a_s: f64,
    /// Final heading deviation from the goal [rad].
    pub a_s_heading: f64,
    /// Duration of the trajectory [s].
    pub d_p: f64,
    /// Time to the returned solution [s].
    pub d_s: f64,
    /// Time to the first solution, before shortcutting [s].
    pub d_s_first: f64,
    /// Driven length [m].
    pub length: f64,
    /// Reversals of the driving direction.
    pub cusps: usize,
    /// Smallest distance from the footprint to an obstacle or the map edge [m].
    pub min_clearance: f64,
    /// Tree nodes.
    pub nodes: usize,
    /// Iterations.
    pub iterations: u64,
}

/// Computes the metrics of `traj` (whose dense states are `samples`); `checker` measures the
/// clearance.
#[allow(clippy::too_many_arguments)]
pub fn plan_metrics(
    traj: &Trajectory,
    samples: &[Sample],
    robot: &Robot,
    checker: &CollisionChecker,
    goal: &Goal,
    stats: &PlanStats,
    d_s: f64,
    d_s_first: f64,
) -> PlanMetrics {
    let start = traj.start;
    let end = samples.last().map_or(start, |s| State::new(s.x, s.y, s.theta, s.phi));
    let airline = (goal.x - start.x).hypot(goal.y - start.y);
    let mut length = 0.0;
    let mut curv = 0.0;
    for w in samples.windows(2) {
        let ds = (w[1].t - w[0].t) * w[1].v.abs();
        let phi = 0.5 * (w[0].phi + w[1].phi);
        length += ds;
        curv += (phi.tan() / robot.wheelbase).abs() * ds;
    }
    let c_r = if length > 0.0 { curv / (robot.max_curvature() * length) } else { 0.0 };
    PlanMetrics {
        l_t: if airline > 0.0 { length / airline } else { f64::NAN },
        c_r,
        a_s: (end.x - goal.x).hypot(end.y - goal.y),
        a_s_heading: wrap_angle(end.theta - goal.theta).abs(),
        d_p: traj.duration(),
        d_s,
        d_s_first,
        length,
        cusps: Trajectory::cusp_indices(samples).len(),
        min_clearance: min_clearance(samples, checker),
        nodes: stats.nodes,
        iterations: stats.iterations,
    }
}

/// Exact smallest clearance over `samples`: cheap bounds for all, the exact distance only where
/// the lower bound can beat the best upper bound.
pub fn min_clearance(samples: &[Sample], checker: &CollisionChecker) -> f64 {
    let bounds: Vec<(f64, f64)> = samples.iter().map(|s| checker.clearance_bounds(s.x, s.y, s.theta)).collect();
    let ub = bounds.iter().map(|b| b.1).fold(f64::INFINITY, f64::min);
    let mut best = ub;
    for (s, b) in samples.iter().zip(&bounds) {
        if b.0 <= best {
            best = best.min(checker.clearance(s.x, s.y, s.theta));
        }
    }
    best
}

/// Figures of a set of trials on one scene (the paper's Table 1 columns and more).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialSummary {
    /// Trials run.
    pub trials: usize,
    /// Trials without a solution.
    pub n_fail: usize,
    /// Successes / trials.
    pub success_rate: f64,
    /// Medians over the successful trials (NaN when none).
    pub a_s: f64,
    /// Median C_R.
    pub c_r: f64,
    /// Median D_P [s].
    pub d_p: f64,
    /// Median L_T.
    pub l_t: f64,
    /// Median D_S [s].
    pub d_s_median: f64,
    /// 90th percentile (nearest rank) of D_S [s].
    pub d_s_p90: f64,
    /// Median time to the first solution [s].
    pub d_s_first_median: f64,
    /// Median cusps.
    pub cusps: f64,
    /// Median minimum clearance [m].
    pub min_clearance: f64,
    /// Median time over every trial, a failure counted at the time it spent (a search that ran
    /// out: its whole budget; a refused problem: the moment it took to refuse) [s]: the figure
    /// that does not drop failures.
    pub time_all_median: f64,
    /// Median L_T over every trial, a failure counted as infinitely long: infinite when half or
    /// more of the trials failed.
    pub l_t_all_median: f64,
}

/// Median (NaN when empty).
pub fn median(v: &[f64]) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 { s[n / 2] } else { 0.5 * (s[n / 2 - 1] + s[n / 2]) }
}

/// Nearest-rank percentile `p` in (0, 100] (NaN when empty).
pub fn percentile(v: &[f64], p: f64) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(f64::total_cmp);
    let rank = ((p / 100.0) * s.len() as f64).ceil().max(1.0) as usize;
    s[rank.min(s.len()) - 1]
}

impl TrialSummary {
    /// Summarises trials: `None` for a failed trial, its metrics otherwise; `spent[i]` is the
    /// time trial i took, found or not (the clock of D_S).
    pub fn of(trials: &[Option<PlanMetrics>], spent: &[f64]) -> Self {
        let ok: Vec<&PlanMetrics> = trials.iter().flatten().collect();
        let col = |f: fn(&PlanMetrics) -> f64| ok.iter().map(|m| f(m)).collect::<Vec<f64>>();
        let d_s = col(|m| m.d_s);
        Self {
            trials: trials.len(),
            n_fail: trials.len() - ok.len(),
            success_rate: if trials.is_empty() { f64::NAN } else { ok.len() as f64 / trials.len() as f64 },
            a_s: median(&col(|m| m.a_s)),
            c_r: median(&col(|m| m.c_r)),
            d_p: median(&col(|m| m.d_p)),
            l_t: median(&col(|m| m.l_t)),
            d_s_median: median(&d_s),
            d_s_p90: percentile(&d_s, 90.0),
            d_s_first_median: median(&col(|m| m.d_s_first)),
            cusps: median(&col(|m| m.cusps as f64)),
            min_clearance: median(&col(|m| m.min_clearance)),
            time_all_median: median(spent),
            l_t_all_median: median(&trials.iter().map(|t| t.as_ref().map_or(f64::INFINITY, |m| m.l_t)).collect::<Vec<_>>()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_and_percentile() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        let v: Vec<f64> = (1..=20).map(|i| i as f64).collect();
        assert_eq!(percentile(&v, 90.0), 18.0);
        assert!(median(&[]).is_nan());
    }

    #[test]
    fn all_trial_figures_keep_failures() {
        let m = |l_t: f64| PlanMetrics {
            l_t,
            c_r: 0.0,
            a_s: 0.0,
            a_s_heading: 0.0,
            d_p: 1.0,
            d_s: 0.1,
            d_s_first: 0.1,
            length: l_t,
            cusps: 0,
            min_clearance: 0.1,
            nodes: 1,
            iterations: 1,
        };
        let s = TrialSummary::of(&[Some(m(1.2)), None, Some(m(1.1))], &[0.1, 5.0, 0.2]);
        assert_eq!((s.trials, s.n_fail), (3, 1));
        assert_eq!(s.l_t, 1.15, "successes only");
        assert_eq!(s.l_t_all_median, 1.2, "the failure counts as infinitely long");
        assert_eq!(s.time_all_median, 0.2, "the failure counts at the time it spent");
        let s = TrialSummary::of(&[Some(m(1.2)), None], &[0.1, 5.0]);
        assert!(s.l_t_all_median.is_infinite(), "half failed: no finite median");
    }
}
