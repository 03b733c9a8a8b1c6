//! What a set of trials on one scene comes to: the paper's Table 1 columns (medians over the
//! solved trials) and the figures that keep failures in.

use merlin_planner::PlanMetrics;
use serde::Serialize;

use crate::stats::{median, percentile};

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
