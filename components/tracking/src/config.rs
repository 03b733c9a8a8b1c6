//! The tracker's gains and thresholds (`config/nodes/tracking.toml`), one table per stage.

use serde::{Deserialize, Serialize};

pub use crate::scan_guard::ScanGuardConfig;

/// Every setting of `[tracking]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackerConfig {
    /// Control loop rate [Hz].
    pub rate_hz: f64,
    /// Odometry older than this stops the robot [s].
    pub state_timeout: f64,
    /// A cusp counts as reached within this distance [m].
    pub segment_tol: f64,
    /// The trajectory's end (the goal) counts as reached within this distance, or once passed
    /// [m]: the robot is to stand on it.
    pub goal_tol: f64,
    /// Stage 1: feedback around the planned controls.
    pub feedback: FeedbackConfig,
    /// Stage 2: the correction manoeuvre.
    pub correction: CorrectionConfig,
    /// Stage 3: stop and replan.
    pub replan: ReplanConfig,
    /// The look ahead on the range scan, whatever the map says.
    pub scan_guard: ScanGuardConfig,
    /// The pure-pursuit baselines of `merlin bench-track`.
    pub pure_pursuit: PurePursuitConfig,
    /// The Stanley baseline of `merlin bench-track`.
    pub stanley: StanleyConfig,
}

/// `[tracking.feedback]`: stage 1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeedbackConfig {
    /// Cross-track gain [1/m²].
    pub k_y: f64,
    /// Heading gain [1/m].
    pub k_theta: f64,
    /// Gain on the integral of cross-track error over distance [1/m³].
    pub k_i: f64,
    /// Bound of that integral [m²].
    pub integral_limit: f64,
    /// The steering feed-forward looks this far ahead [s].
    pub servo_lead: f64,
    /// Speed correction per metre behind the speed profile [1/s].
    pub k_along: f64,
    /// Bound of the along-track error [m].
    pub along_limit: f64,
    /// Lateral acceleration allowed in curves [m/s²].
    pub a_lat: f64,
    /// The curve limit looks this far ahead [m].
    pub curve_preview: f64,
    /// Deceleration toward a cusp or the goal [m/s²].
    pub decel: f64,
    /// Slowest speed while a stop point is still ahead [m/s].
    pub creep_speed: f64,
    /// Steering error above which the speed scales down [rad].
    pub steer_slow: f64,
    /// The smallest fraction of the profile's speed the steering error scales down to.
    pub min_speed_factor: f64,
}

/// `[tracking.correction]`: stage 2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CorrectionConfig {
    /// |Cross-track error| that starts a manoeuvre [m].
    pub cross_track: f64,
    /// |Heading error| that starts a manoeuvre [rad].
    pub heading: f64,
    /// Manoeuvre turning radius over the robot's smallest.
    pub radius_factor: f64,
    /// Manoeuvre speed [m/s].
    pub speed: f64,
    /// Nearest rejoin point ahead of the robot's place on the trajectory [m].
    pub rejoin_min: f64,
    /// Farthest rejoin point [m].
    pub rejoin_max: f64,
    /// Spacing of the rejoin candidates [m].
    pub rejoin_step: f64,
    /// Longest manoeuvre [m].
    pub max_length: f64,
    /// Spacing of the manoeuvre's points [m].
    pub spacing: f64,
    /// Manoeuvres allowed on one trajectory before stage 3.
    pub max_per_trajectory: u32,
}

/// `[tracking.replan]`: stage 3.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplanConfig {
    /// |Cross-track error| that stops the robot and asks for a replan [m].
    pub cross_track: f64,
    /// |Heading error| likewise [rad].
    pub heading: f64,
    /// A request unanswered this long is sent again [s].
    pub retry: f64,
    /// Told to drive for this long [s] without moving `stuck_distance`: stuck, stop and ask.
    pub stuck_after: f64,
    /// See `stuck_after` [m].
    pub stuck_distance: f64,
}

/// `[tracking.pure_pursuit]`: the pure-pursuit baselines.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PurePursuitConfig {
    /// Smallest lookahead distance [m].
    pub lookahead_min: f64,
    /// Lookahead per speed [s].
    pub lookahead_time: f64,
    /// Regulated variant: below this path radius the speed scales with the radius [m].
    pub regulated_radius: f64,
    /// Regulated variant: slowest regulated speed [m/s].
    pub regulated_min_speed: f64,
}

/// `[tracking.stanley]`: the Stanley baseline.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StanleyConfig {
    /// Cross-track gain [1/s].
    pub k: f64,
    /// Softening speed [m/s].
    pub k_soft: f64,
    /// Heading-error gain.
    pub k_heading: f64,
}

fn positive(errors: &mut Vec<String>, name: &str, v: f64) {
    if !(v.is_finite() && v > 0.0) {
        errors.push(format!("tracking.{name}: must be a finite number > 0, got {v}"));
    }
}

fn non_negative(errors: &mut Vec<String>, name: &str, v: f64) {
    if !(v.is_finite() && v >= 0.0) {
        errors.push(format!("tracking.{name}: must be a finite number >= 0, got {v}"));
    }
}

impl TrackerConfig {
    /// Checks every field (finite, positive where it must be, ranges consistent); the error names
    /// the field.
    pub fn validate(&self) -> Result<(), String> {
        let mut e = Vec::new();
        positive(&mut e, "rate_hz", self.rate_hz);
        positive(&mut e, "state_timeout", self.state_timeout);
        positive(&mut e, "segment_tol", self.segment_tol);
        positive(&mut e, "goal_tol", self.goal_tol);
        let f = &self.feedback;
        for (n, v) in [
            ("k_y", f.k_y),
            ("k_theta", f.k_theta),
            ("integral_limit", f.integral_limit),
            ("along_limit", f.along_limit),
            ("a_lat", f.a_lat),
            ("curve_preview", f.curve_preview),
            ("decel", f.decel),
            ("creep_speed", f.creep_speed),
            ("steer_slow", f.steer_slow),
            ("min_speed_factor", f.min_speed_factor),
        ] {
            positive(&mut e, &format!("feedback.{n}"), v);
        }
        for (n, v) in [("k_i", f.k_i), ("servo_lead", f.servo_lead), ("k_along", f.k_along)] {
            non_negative(&mut e, &format!("feedback.{n}"), v);
        }
        if f.min_speed_factor > 1.0 {
            e.push(format!("tracking.feedback.min_speed_factor: must be at most 1, got {}", f.min_speed_factor));
        }
        let c = &self.correction;
        for (n, v) in [
            ("cross_track", c.cross_track),
            ("heading", c.heading),
            ("speed", c.speed),
            ("rejoin_min", c.rejoin_min),
            ("rejoin_max", c.rejoin_max),
            ("rejoin_step", c.rejoin_step),
            ("spacing", c.spacing),
        ] {
            positive(&mut e, &format!("correction.{n}"), v);
        }
        non_negative(&mut e, "correction.max_length", c.max_length);
        if !(c.radius_factor.is_finite() && c.radius_factor >= 1.0) {
            e.push(format!("tracking.correction.radius_factor: must be a finite number >= 1, got {}", c.radius_factor));
        }
        if c.rejoin_max < c.rejoin_min {
            e.push(format!("tracking.correction.rejoin_max: {} is below rejoin_min {}", c.rejoin_max, c.rejoin_min));
        }
        let r = &self.replan;
        positive(&mut e, "replan.cross_track", r.cross_track);
        positive(&mut e, "replan.heading", r.heading);
        positive(&mut e, "replan.retry", r.retry);
        positive(&mut e, "replan.stuck_after", r.stuck_after);
        positive(&mut e, "replan.stuck_distance", r.stuck_distance);
        if r.cross_track < c.cross_track {
            e.push(format!("tracking.replan.cross_track: {} is below correction.cross_track {}", r.cross_track, c.cross_track));
        }
        if r.heading < c.heading {
            e.push(format!("tracking.replan.heading: {} is below correction.heading {}", r.heading, c.heading));
        }
        let g = &self.scan_guard;
        for (n, v) in [("horizon", g.horizon), ("min_length", g.min_length), ("margin", g.margin), ("clear_for", g.clear_for)] {
            non_negative(&mut e, &format!("scan_guard.{n}"), v);
        }
        positive(&mut e, "scan_guard.replan_after", g.replan_after);
        positive(&mut e, "scan_guard.scan_timeout", g.scan_timeout);
        non_negative(&mut e, "scan_guard.slow_margin", g.slow_margin);
        non_negative(&mut e, "scan_guard.slow_length", g.slow_length);
        positive(&mut e, "scan_guard.slow_speed", g.slow_speed);
        if g.min_points == 0 {
            e.push("tracking.scan_guard.min_points: must be at least 1".to_string());
        }
        let p = &self.pure_pursuit;
        positive(&mut e, "pure_pursuit.lookahead_min", p.lookahead_min);
        non_negative(&mut e, "pure_pursuit.lookahead_time", p.lookahead_time);
        positive(&mut e, "pure_pursuit.regulated_radius", p.regulated_radius);
        positive(&mut e, "pure_pursuit.regulated_min_speed", p.regulated_min_speed);
        let s = &self.stanley;
        positive(&mut e, "stanley.k", s.k);
        positive(&mut e, "stanley.k_soft", s.k_soft);
        positive(&mut e, "stanley.k_heading", s.k_heading);
        if e.is_empty() { Ok(()) } else { Err(e.join("; ")) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> TrackerConfig {
        merlin_presets::node_table(None, "tracking", merlin_presets::TRACKING).unwrap()
    }

    #[test]
    fn the_config_names_a_bad_field() {
        let mut cfg = config();
        cfg.correction.rejoin_max = 0.1;
        cfg.feedback.decel = f64::NAN;
        let e = cfg.validate().unwrap_err();
        assert!(e.contains("tracking.correction.rejoin_max") && e.contains("tracking.feedback.decel"), "{e}");
        assert!(config().validate().is_ok());
    }
}
