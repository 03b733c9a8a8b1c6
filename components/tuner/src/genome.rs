//! The genes: the paper's parameters (§3.6) as numbers in [0, 1], decoded into a
//! [`PlannerConfig`] on top of a base preset. Switches (circle limitation, adaptive interval)
//! are genes too: on from 0.5 up.

use merlin_planner::PlannerConfig;
use merlin_planner::config::AdaptiveInterval;

/// One gene: its name (the preset field it sets) and its range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gene {
    /// The field it sets, as in the preset file.
    pub name: &'static str,
    /// Smallest value.
    pub lo: f64,
    /// Largest value.
    pub hi: f64,
}

/// The genes, in genome order.
pub const GENES: [Gene; 11] = [
    Gene { name: "goal_bias", lo: 0.0, hi: 0.5 },
    Gene { name: "k", lo: 1.0, hi: 20.0 },
    Gene { name: "t_min", lo: 0.1, hi: 2.0 },
    // t_max = t_min + this, so the interval is never empty
    Gene { name: "t_max - t_min", lo: 0.0, hi: 5.0 },
    Gene { name: "max_heading_change on", lo: 0.0, hi: 1.0 },
    Gene { name: "max_heading_change", lo: 0.1, hi: std::f64::consts::PI },
    Gene { name: "metric.w_heading", lo: 0.0, hi: 2.0 },
    Gene { name: "metric.w_steer", lo: 0.0, hi: 1.0 },
    Gene { name: "adaptive_interval on", lo: 0.0, hi: 1.0 },
    Gene { name: "adaptive_interval.distance", lo: 0.5, hi: 20.0 },
    Gene { name: "adaptive_interval.min_scale", lo: 0.05, hi: 1.0 },
];

/// A genome: one number in [0, 1] per entry of [`GENES`].
pub type Genome = [f64; GENES.len()];

fn value(g: &Genome, i: usize) -> f64 {
    let gene = GENES[i];
    gene.lo + g[i].clamp(0.0, 1.0) * (gene.hi - gene.lo)
}

fn unit(i: usize, v: f64) -> f64 {
    let gene = GENES[i];
    ((v - gene.lo) / (gene.hi - gene.lo)).clamp(0.0, 1.0)
}

/// The preset a genome stands for: `base` with the genes' fields replaced. `t_min` is at least
/// the base's δt (an expansion of less than one step does nothing); the metric's position weight
/// stays the base's (η only ranks distances, so one weight is a free scale).
pub fn decode(base: &PlannerConfig, g: &Genome, name: &str) -> PlannerConfig {
    let mut c = base.clone();
    c.name = name.to_string();
    c.goal_bias = value(g, 0);
    c.k = value(g, 1).round() as usize;
    c.t_min = value(g, 2).max(base.dt);
    c.t_max = c.t_min + value(g, 3);
    c.max_heading_change = (g[4] >= 0.5).then(|| value(g, 5));
    c.metric.w_heading = value(g, 6);
    c.metric.w_steer = value(g, 7);
    c.adaptive_interval = (g[8] >= 0.5).then(|| AdaptiveInterval { distance: value(g, 9), min_scale: value(g, 10) });
    c
}

/// The genome of `c` (the inverse of [`decode`] within the genes' ranges), so that the
/// hand-tuned preset can be one individual of the first generation.
pub fn encode(c: &PlannerConfig) -> Genome {
    let mut g = [0.5; GENES.len()];
    g[0] = unit(0, c.goal_bias);
    g[1] = unit(1, c.k as f64);
    g[2] = unit(2, c.t_min);
    g[3] = unit(3, c.t_max - c.t_min);
    g[4] = if c.max_heading_change.is_some() { 1.0 } else { 0.0 };
    g[5] = unit(5, c.max_heading_change.unwrap_or(std::f64::consts::FRAC_PI_4));
    g[6] = unit(6, c.metric.w_heading);
    g[7] = unit(7, c.metric.w_steer);
    g[8] = if c.adaptive_interval.is_some() { 1.0 } else { 0.0 };
    if let Some(a) = c.adaptive_interval {
        g[9] = unit(9, a.distance);
        g[10] = unit(10, a.min_scale);
    }
    g
}
