//! Stage 1: feedback around the planned controls.
//!
//! Steering: the planned steering a servo lag ahead as feed-forward curvature, plus
//! `u = −k_y e_y − k_θ d e_θ − k_i ∫e_y ds` (d: +1 forward, −1 reverse), which places the error
//! dynamics per metre driven at `e'' + k_θ e' + k_y e = 0` in both directions.
//!
//! Speed: the plan's, limited in curves (`v ≤ √(a_lat/κ)` over a preview), toward the segment's
//! end (`v ≤ √(2 a d)`, creeping the last centimetres: a cusp or the goal is a stop), and while
//! the servo catches up (scaled down smoothly, not dropped); plus `k_along` times the along-track
//! error, the distance the profile asked for minus the distance driven, which makes up for
//! wheel slip (bounded by half the profile's speed, so it vanishes toward a stop).

use crate::config::FeedbackConfig;
use crate::path::Reference;
use crate::{Errors, Input, Vehicle};

/// The feedback's memory: the cross-track integral and the along-track error.
#[derive(Debug, Clone, Default)]
pub struct Feedback {
    integral: f64,
    along: f64,
    /// The profile speed asked for in the last cycle, and the position then.
    last: Option<(f64, f64, f64)>,
}

/// The speed limit of the profile at the robot's place (magnitude) [m/s].
pub fn profile_speed(cfg: &FeedbackConfig, r: &Reference, vehicle: &Vehicle) -> f64 {
    let v_plan = r.plan_speed().unwrap_or(cfg.creep_speed);
    let kappa = r.curvature_ahead(cfg.curve_preview, vehicle.wheelbase);
    let v_curve = if kappa > 1e-9 { (cfg.a_lat / kappa).sqrt() } else { f64::INFINITY };
    let v_stop = (2.0 * cfg.decel * r.remaining()).sqrt().max(cfg.creep_speed);
    v_plan.min(v_curve).min(v_stop)
}

impl Feedback {
    /// Forgets the along-track error (a new trajectory, segment or manoeuvre). The cross-track
    /// integral stays: it has learnt the vehicle's steering bias, which does not change with the
    /// path.
    pub fn reset(&mut self) {
        self.along = 0.0;
        self.last = None;
    }

    /// Speed and steering commands at the robot's place on `r` (located this cycle), the speed
    /// at most `cap` [m/s] (the profile itself is capped, so the along-track error does not
    /// grow while it holds), and the errors.
    pub fn control(&mut self, cfg: &FeedbackConfig, r: &Reference, vehicle: &Vehicle, input: &Input, cap: f64) -> (f64, f64, Errors) {
        let mut errors = r.errors(input.x, input.y, input.theta);
        let dir = r.direction();
        let l = vehicle.wheelbase;
        let kappa_ref = r.later(cfg.servo_lead).phi.tan() / l;
        let cap = cap.max(cfg.creep_speed);
        let v_profile = profile_speed(cfg, r, vehicle).min(cap);
        self.integral = (self.integral + errors.cross_track * v_profile * input.dt).clamp(-cfg.integral_limit, cfg.integral_limit);
        let u = -cfg.k_y * errors.cross_track - cfg.k_theta * dir * errors.heading - cfg.k_i * self.integral;
        let steer = (l * (kappa_ref + u)).atan().clamp(-vehicle.max_steer, vehicle.max_steer);
        // the servo catching up: scale the speed down, smoothly
        let lag = (steer - input.phi).abs();
        let mut v = v_profile;
        if lag > cfg.steer_slow {
            v *= (cfg.steer_slow / lag).max(cfg.min_speed_factor);
        }
        // along-track: distance asked for last cycle minus distance driven along the heading
        if let Some((v_last, x0, y0)) = self.last {
            let (s, c) = input.theta.sin_cos();
            let driven = dir * ((input.x - x0) * c + (input.y - y0) * s);
            self.along = (self.along + v_last * input.dt - driven).clamp(-cfg.along_limit, cfg.along_limit);
        }
        errors.along = self.along;
        self.last = Some((v, input.x, input.y));
        let limit = if dir > 0.0 { vehicle.v_max } else { vehicle.v_reverse };
        // (the correction is bounded by half the profile's speed: it vanishes toward a stop)
        let speed = (v + (cfg.k_along * self.along).clamp(-0.5 * v, 0.5 * v)).clamp(0.0, limit.min(cap).max(cfg.creep_speed));
        (dir * speed, steer, errors)
    }
}
