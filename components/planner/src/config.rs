//! Planner settings: one preset is one [`PlannerConfig`], read from TOML (`config/planner/*.toml`).

use serde::{Deserialize, Serialize};

use crate::metric::Metric;
use crate::{ConfigError, finite, non_negative, positive};

/// Which control space the tree expands in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControlSpaceKind {
    /// (v_t, v_s): speed and steering rate; steering stays continuous.
    Rc,
    /// (v, φ_s): speed and target steering angle through the servo (MERLIN's interface).
    Rcr,
}

/// When the goal test runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalCheck {
    /// At the new node only (Algorithm 1 as printed).
    Node,
    /// At every δt state of an expansion; the edge ends at the first state in the goal region.
    EveryStep,
}

/// Standard deviations of the goal-biased normal sampling.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalSigma {
    /// Of x and y [m].
    pub pos: f64,
    /// Of the heading [rad].
    pub heading: f64,
    /// Of the steering angle [rad].
    pub steer: f64,
}

/// The paper's proposed fix (§3.6): an expansion interval that shrinks near the goal.
/// With d the distance of the expanded node to the goal and s = clamp(d / `distance`,
/// `min_scale`, 1), the interval is [max(δt, s·T_min), max(δt, s·T_max)].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveInterval {
    /// Distance [m] beyond which the full interval is used.
    pub distance: f64,
    /// Smallest scale of the interval, in (0, 1].
    pub min_scale: f64,
}

/// The analytic connection to the goal: a Reeds-Shepp curve (Dubins when the robot cannot
/// reverse) from a new node to the exact goal pose, driven with steering changes made at
/// standstill, so that it stays inside the control space; accepted when every δt state is free.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Connect {
    /// Probability of trying it from a new node; a node closer to the goal than every node tried
    /// before is always tried.
    pub probability: f64,
    /// Longest straight-line distance [m] to the goal from which it is tried (none: any).
    #[serde(default)]
    pub max_distance: Option<f64>,
}

/// Feasibility-preserving shortcutting of the found trajectory: a Reeds-Shepp/Dubins curve
/// between two random states of it replaces the part between them when it is collision-free and
/// cheaper (duration plus `cusp_penalty` per cusp).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Shortcut {
    /// Number of attempts (fixed, so a seed gives one result).
    pub iterations: usize,
    /// Cost of one cusp, in seconds of driving.
    #[serde(default = "default_cusp_penalty")]
    pub cusp_penalty: f64,
}

fn default_cusp_penalty() -> f64 {
    2.0
}

impl Finish {
    /// The approach over the last `back` metres with a final `straight` [m], cusps at their
    /// default cost.
    pub fn new(back: f64, straight: f64) -> Self {
        Self { back, straight, cusp_penalty: default_cusp_penalty() }
    }
}

fn default_final_straight() -> f64 {
    1.2
}

/// The approach ([`crate::finish`]): the found trajectory made to end on the goal pose itself,
/// by a Reeds-Shepp/Dubins curve from one of its last states, where one is free.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Finish {
    /// How far back from the end, in metres of driving, the curve may start.
    pub back: f64,
    /// The curve ends with a straight this long into the pose where one is free [m]: the
    /// tracker settles its heading on it (0: any curve).
    #[serde(default = "default_final_straight")]
    pub straight: f64,
    /// Cost of one cusp, in seconds of driving, in choosing among the curves.
    #[serde(default = "default_cusp_penalty")]
    pub cusp_penalty: f64,
}

/// Geodesic guidance (merlin's extension, [`crate::guide`]): with probability `probability` the
/// sample is drawn about the guide path, `lookahead` metres ahead of the tree's best progress,
/// with spread `sigma` [m] (heading: the path direction with spread `sigma_heading`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Guidance {
    /// Share of guided samples.
    pub probability: f64,
    /// How far ahead of the best node the samples reach [m].
    pub lookahead: f64,
    /// Position spread [m].
    pub sigma: f64,
    /// Heading spread [rad].
    pub sigma_heading: f64,
    /// Share of guided samples reached by a Reeds-Shepp/Dubins curve (driven inside the control
    /// space, kept up to its last valid state) instead of k sampled controls.
    #[serde(default)]
    pub steer: f64,
    /// Iterations without progress along the guide after which the guided share has halved (and
    /// after twice as many, fallen to a third, ...), so that a tree stuck where the guide is wrong
    /// for the car (a turn too tight) explores uniformly until it makes progress again; none:
    /// the share stays fixed.
    #[serde(default)]
    pub patience: Option<f64>,
}

/// RRT* instead of the paper's RRT ([`crate::star`]): Reeds-Shepp/Dubins edges, choose-parent
/// and rewiring, anytime until the budget is spent. The paper's sampling and control settings
/// (k, the expansion interval, η's weights, Δθ_max) do not apply; the goal bias does.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Star {
    /// Longest curve an extension drives toward its sample [m] (OMPL's `range`); none: a fifth
    /// of the map's diagonal, as OMPL's default (a fifth of the space's extent).
    #[serde(default)]
    pub range: Option<f64>,
    /// Scale of the neighbour count k = ⌈rewire_factor · e · (1 + 1/3) · ln n⌉ (OMPL's
    /// `rewire_factor`, 1.1 there).
    pub rewire_factor: f64,
}

/// Hybrid-A* instead of the RRT ([`crate::hybrid`]): a search over position and heading bins with
/// forward and reverse primitives of the model, closed by an analytic Reeds-Shepp/Dubins
/// expansion. The RRT's sampling options do not apply; `max_iterations` counts expansions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hybrid {
    /// Edge of a position bin [m].
    pub cell: f64,
    /// Heading bins over a full turn (72: 5° each).
    pub heading_bins: u32,
    /// Cost factor of a metre in reverse (at least 1; Smac's `reverse_penalty`).
    pub reverse_penalty: f64,
    /// Cost factor of a metre on an arc over one straight (at least 1; Smac's `non_straight_penalty`).
    pub turn_penalty: f64,
    /// Cost [m] added at each change of driving direction (a cusp).
    pub gear_change_penalty: f64,
    /// Cost [m] added at each change of steering between primitives.
    pub steering_change_penalty: f64,
    /// Longest reverse stretch [m] between two forward ones; none: no cap.
    #[serde(default)]
    pub max_reverse_length: Option<f64>,
    /// The analytic expansion is tried every this many expansions, and at every expansion within
    /// ten turning radii of the goal.
    pub analytic_every: u32,
}

/// Largest wall-clock budget accepted [s] (a week).
pub const MAX_TIME_LIMIT: f64 = 7.0 * 24.0 * 3600.0;

/// One planner preset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerConfig {
    /// Preset name.
    pub name: String,
    /// Control space of the tree's expansions.
    pub control_space: ControlSpaceKind,
    /// Integration and collision-check step δt [s].
    pub dt: f64,
    /// Expansion interval: smallest duration T_min [s].
    pub t_min: f64,
    /// Expansion interval: largest duration T_max [s].
    pub t_max: f64,
    /// k of k-best control sampling: controls tried per iteration.
    pub k: usize,
    /// Probability GB of a goal-biased sample.
    pub goal_bias: f64,
    /// Spread of the goal-biased samples.
    pub goal_sigma: GoalSigma,
    /// Circle limitation Δθ_max [rad]; none disables it.
    #[serde(default)]
    pub max_heading_change: Option<f64>,
    /// Weights of η.
    pub metric: Metric,
    /// When the goal test runs.
    pub goal_check: GoalCheck,
    /// Iteration budget n_max.
    pub max_iterations: u64,
    /// Wall-clock budget [s].
    pub time_limit: f64,
    /// The adaptive expansion interval, if on.
    #[serde(default)]
    pub adaptive_interval: Option<AdaptiveInterval>,
    /// The analytic goal connection, if on.
    #[serde(default)]
    pub connect: Option<Connect>,
    /// Shortcutting, if on.
    #[serde(default)]
    pub shortcut: Option<Shortcut>,
    /// Geodesic guidance of the sampling, if on.
    #[serde(default)]
    pub guidance: Option<Guidance>,
    /// RRT* instead of RRT, if set.
    #[serde(default)]
    pub star: Option<Star>,
    /// Hybrid-A* instead of RRT, if set.
    #[serde(default)]
    pub hybrid: Option<Hybrid>,
    /// End on the goal pose itself where a curve from near the end reaches it (none: anywhere
    /// in the goal region, as the paper).
    #[serde(default)]
    pub finish: Option<Finish>,
}

impl PlannerConfig {
    /// Checks every field, naming the first bad one under `planner.`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let dt = positive("planner.dt", self.dt)?;
        positive("planner.t_min", self.t_min)?;
        positive("planner.t_max", self.t_max)?;
        if self.t_min > self.t_max {
            return Err(ConfigError::new("planner.t_min", format!("{} exceeds t_max {}", self.t_min, self.t_max)));
        }
        if self.t_max < dt {
            return Err(ConfigError::new("planner.t_max", format!("{} is shorter than dt {dt}", self.t_max)));
        }
        if self.k == 0 {
            return Err(ConfigError::new("planner.k", "must be at least 1"));
        }
        let gb = finite("planner.goal_bias", self.goal_bias)?;
        if !(0.0..=1.0).contains(&gb) {
            return Err(ConfigError::new("planner.goal_bias", format!("must lie in [0, 1], got {gb}")));
        }
        positive("planner.goal_sigma.pos", self.goal_sigma.pos)?;
        positive("planner.goal_sigma.heading", self.goal_sigma.heading)?;
        positive("planner.goal_sigma.steer", self.goal_sigma.steer)?;
        if let Some(m) = self.max_heading_change {
            positive("planner.max_heading_change", m)?;
        }
        self.metric.validate("planner.metric")?;
        if self.max_iterations == 0 {
            return Err(ConfigError::new("planner.max_iterations", "must be at least 1"));
        }
        positive("planner.time_limit", self.time_limit)?;
        if self.time_limit > MAX_TIME_LIMIT {
            return Err(ConfigError::new(
                "planner.time_limit",
                format!("{} s exceeds the largest budget, {MAX_TIME_LIMIT} s", self.time_limit),
            ));
        }
        if let Some(a) = self.adaptive_interval {
            positive("planner.adaptive_interval.distance", a.distance)?;
            let s = positive("planner.adaptive_interval.min_scale", a.min_scale)?;
            if s > 1.0 {
                return Err(ConfigError::new("planner.adaptive_interval.min_scale", format!("must lie in (0, 1], got {s}")));
            }
        }
        if let Some(c) = self.connect {
            let p = finite("planner.connect.probability", c.probability)?;
            if !(0.0..=1.0).contains(&p) {
                return Err(ConfigError::new("planner.connect.probability", format!("must lie in [0, 1], got {p}")));
            }
            if let Some(d) = c.max_distance {
                positive("planner.connect.max_distance", d)?;
            }
        }
        if let Some(g) = self.guidance {
            let p = finite("planner.guidance.probability", g.probability)?;
            if !(0.0..=1.0).contains(&p) {
                return Err(ConfigError::new("planner.guidance.probability", format!("must lie in [0, 1], got {p}")));
            }
            positive("planner.guidance.lookahead", g.lookahead)?;
            positive("planner.guidance.sigma", g.sigma)?;
            positive("planner.guidance.sigma_heading", g.sigma_heading)?;
            if let Some(p) = g.patience {
                positive("planner.guidance.patience", p)?;
            }
            let st = finite("planner.guidance.steer", g.steer)?;
            if !(0.0..=1.0).contains(&st) {
                return Err(ConfigError::new("planner.guidance.steer", format!("must lie in [0, 1], got {st}")));
            }
        }
        if self.star.is_some() {
            for (field, on) in [
                ("planner.connect", self.connect.is_some()),
                ("planner.shortcut", self.shortcut.is_some()),
                ("planner.guidance", self.guidance.is_some()),
                ("planner.adaptive_interval", self.adaptive_interval.is_some()),
            ] {
                if on {
                    return Err(ConfigError::new(
                        field,
                        "is an option of the RRT; RRT* (planner.star) does not use it: remove one of them",
                    ));
                }
            }
        }
        if let Some(f) = self.finish {
            non_negative("planner.finish.back", f.back)?;
            non_negative("planner.finish.straight", f.straight)?;
            non_negative("planner.finish.cusp_penalty", f.cusp_penalty)?;
        }
        if let Some(h) = self.hybrid {
            if self.star.is_some() {
                return Err(ConfigError::new("planner.hybrid", "and planner.star are two searches: choose one"));
            }
            for (field, on) in [
                ("planner.connect", self.connect.is_some()),
                ("planner.guidance", self.guidance.is_some()),
                ("planner.adaptive_interval", self.adaptive_interval.is_some()),
            ] {
                if on {
                    return Err(ConfigError::new(
                        field,
                        "is an option of the RRT; Hybrid-A* (planner.hybrid) does not use it: remove one of them",
                    ));
                }
            }
            positive("planner.hybrid.cell", h.cell)?;
            if !(8..=720).contains(&h.heading_bins) {
                return Err(ConfigError::new("planner.hybrid.heading_bins", format!("must lie in [8, 720], got {}", h.heading_bins)));
            }
            for (field, v) in [("planner.hybrid.reverse_penalty", h.reverse_penalty), ("planner.hybrid.turn_penalty", h.turn_penalty)] {
                if finite(field, v)? < 1.0 {
                    return Err(ConfigError::new(field, format!("must be >= 1, got {v}")));
                }
            }
            for (field, v) in [
                ("planner.hybrid.gear_change_penalty", h.gear_change_penalty),
                ("planner.hybrid.steering_change_penalty", h.steering_change_penalty),
            ] {
                non_negative(field, v)?;
            }
            if let Some(m) = h.max_reverse_length {
                positive("planner.hybrid.max_reverse_length", m)?;
            }
            if h.analytic_every == 0 {
                return Err(ConfigError::new("planner.hybrid.analytic_every", "must be at least 1"));
            }
        }
        if let Some(st) = self.star {
            if let Some(r) = st.range {
                positive("planner.star.range", r)?;
            }
            positive("planner.star.rewire_factor", st.rewire_factor)?;
        }
        if let Some(s) = self.shortcut {
            non_negative("planner.shortcut.cusp_penalty", s.cusp_penalty)?;
        }
        Ok(())
    }
}
