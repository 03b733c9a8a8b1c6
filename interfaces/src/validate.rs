//! Checks at the door: every message is validated where it enters a node, and a rejected one
//! says why (which field, what is wrong).

use crate::messages::{
    ClearRequest, DriveCommand, EStop, Goal, GridHeader, Pose2, PoseEstimate, ReplanRequest, ScanHeader, Trajectory, TrajectoryPoint,
    VehicleState,
};

/// Why a message was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}.{field}: {reason}")]
pub struct Invalid {
    /// The message type.
    pub message: &'static str,
    /// The field.
    pub field: String,
    /// What is wrong.
    pub reason: String,
}

impl Invalid {
    /// A rejection of `message.field`, saying why.
    pub fn new(message: &'static str, field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self { message, field: field.into(), reason: reason.into() }
    }
}

/// `v` is finite, or an error naming `message.field`.
pub fn finite(message: &'static str, field: &str, v: f64) -> Result<(), Invalid> {
    if v.is_finite() { Ok(()) } else { Err(Invalid { message, field: field.into(), reason: format!("must be finite, got {v}") }) }
}

fn pose(message: &'static str, prefix: &str, p: &Pose2) -> Result<(), Invalid> {
    finite(message, &format!("{prefix}.x"), p.x)?;
    finite(message, &format!("{prefix}.y"), p.y)?;
    finite(message, &format!("{prefix}.theta"), p.theta)
}

impl Goal {
    /// Finite pose, positive tolerances.
    pub fn validate(&self) -> Result<(), Invalid> {
        pose("Goal", "pose", &self.pose)?;
        if !(self.pos_tol.is_finite() && self.pos_tol > 0.0) {
            return Err(Invalid { message: "Goal", field: "pos_tol".into(), reason: format!("must be > 0, got {}", self.pos_tol) });
        }
        let yaw_ok = self.yaw_tol.is_finite() && self.yaw_tol > 0.0;
        if !(self.heading_free || yaw_ok) {
            return Err(Invalid { message: "Goal", field: "yaw_tol".into(), reason: format!("must be > 0, got {}", self.yaw_tol) });
        }
        Ok(())
    }
}

impl EStop {
    /// A reason and a source, both non-empty.
    pub fn validate(&self) -> Result<(), Invalid> {
        if self.reason.to_string().trim().is_empty() {
            return Err(Invalid::new("EStop", "reason", "must say why (an e-stop or its release without a reason is refused)"));
        }
        if self.source.is_empty() {
            return Err(Invalid::new("EStop", "source", "must name who sent it"));
        }
        Ok(())
    }
}

impl VehicleState {
    /// Finite numbers.
    pub fn validate(&self) -> Result<(), Invalid> {
        pose("VehicleState", "pose", &self.pose)?;
        finite("VehicleState", "v", self.v)?;
        finite("VehicleState", "phi", self.phi)
    }
}

impl PoseEstimate {
    /// Finite numbers, a covariance with non-negative variances and symmetric (the frame is
    /// the receiving node's to check: it says which it needs).
    pub fn validate(&self) -> Result<(), Invalid> {
        pose("PoseEstimate", "pose", &self.pose)?;
        pose("PoseEstimate", "map_to_odom", &self.map_to_odom)?;
        let c = &self.covariance;
        if let Some(i) = c.iter().position(|v| !v.is_finite()) {
            return Err(Invalid::new("PoseEstimate", format!("covariance[{i}]"), "must be finite"));
        }
        if let Some(i) = [0, 4, 8].into_iter().find(|&i| c[i] < 0.0) {
            return Err(Invalid::new("PoseEstimate", format!("covariance[{i}]"), format!("a variance must be >= 0, got {}", c[i])));
        }
        for (i, j) in [(1, 3), (2, 6), (5, 7)] {
            if (c[i] - c[j]).abs() > 1e-9 * (1.0 + c[i].abs()) {
                return Err(Invalid::new("PoseEstimate", format!("covariance[{i}]"), format!("must equal covariance[{j}] (symmetric)")));
            }
        }
        Ok(())
    }
}

impl ReplanRequest {
    /// Finite numbers, a first attempt numbered 1.
    pub fn validate(&self) -> Result<(), Invalid> {
        pose("ReplanRequest", "pose", &self.pose)?;
        finite("ReplanRequest", "phi", self.phi)?;
        if self.attempt == 0 {
            return Err(Invalid { message: "ReplanRequest", field: "attempt".into(), reason: "attempts count from 1".into() });
        }
        Ok(())
    }
}

impl ClearRequest {
    /// Finite numbers, a radius > 0.
    pub fn validate(&self) -> Result<(), Invalid> {
        finite("ClearRequest", "x", self.x)?;
        finite("ClearRequest", "y", self.y)?;
        finite("ClearRequest", "radius", self.radius)?;
        if self.radius <= 0.0 {
            return Err(Invalid {
                message: "ClearRequest",
                field: "radius".into(),
                reason: format!("must be > 0 [m], got {}", self.radius),
            });
        }
        Ok(())
    }
}

impl DriveCommand {
    /// Finite, and within the robot's limits `max_speed` [m/s] and `max_steer` [rad].
    pub fn validate(&self, max_speed: f64, max_steer: f64) -> Result<(), Invalid> {
        finite("DriveCommand", "speed", self.speed)?;
        finite("DriveCommand", "steer", self.steer)?;
        if self.speed.abs() > max_speed {
            return Err(Invalid {
                message: "DriveCommand",
                field: "speed".into(),
                reason: format!("|{}| exceeds {max_speed}", self.speed),
            });
        }
        if self.steer.abs() > max_steer {
            return Err(Invalid {
                message: "DriveCommand",
                field: "steer".into(),
                reason: format!("|{}| exceeds {max_steer}", self.steer),
            });
        }
        Ok(())
    }
}

impl GridHeader {
    /// Positive size and resolution, finite origin, and `cells` elements matching the size.
    pub fn validate(&self, cells: usize) -> Result<(), Invalid> {
        if self.width == 0 || self.height == 0 {
            return Err(Invalid {
                message: "Grid",
                field: "width/height".into(),
                reason: format!("{} x {} is empty", self.width, self.height),
            });
        }
        if !(self.resolution.is_finite() && self.resolution > 0.0) {
            return Err(Invalid { message: "Grid", field: "resolution".into(), reason: format!("must be > 0, got {}", self.resolution) });
        }
        pose("Grid", "origin", &self.origin)?;
        let n = self.width as usize * self.height as usize;
        if cells != n {
            return Err(Invalid {
                message: "Grid",
                field: "cells".into(),
                reason: format!("{} x {} needs {n} cells, got {cells}", self.width, self.height),
            });
        }
        Ok(())
    }
}

impl ScanHeader {
    /// Finite angles, 0 <= range_min < range_max.
    pub fn validate(&self) -> Result<(), Invalid> {
        for (f, v) in [
            ("angle_min", self.angle_min),
            ("angle_increment", self.angle_increment),
            ("range_min", self.range_min),
            ("range_max", self.range_max),
        ] {
            finite("Scan", f, v as f64)?;
        }
        if !(self.range_min >= 0.0 && self.range_min < self.range_max) {
            return Err(Invalid {
                message: "Scan",
                field: "range_min".into(),
                reason: format!("need 0 <= {} < {}", self.range_min, self.range_max),
            });
        }
        Ok(())
    }
}

impl Trajectory {
    /// A hold without points, or a trajectory whose points pass [`trajectory`].
    pub fn validate(&self, max_speed: f64, max_steer: f64) -> Result<(), Invalid> {
        if self.info.hold && self.info.recovery {
            return Err(Invalid { message: "Trajectory", field: "info.recovery".into(), reason: "a hold is no manoeuvre".into() });
        }
        match (self.info.hold, self.points.is_empty()) {
            (true, true) => Ok(()),
            (true, false) => Err(Invalid { message: "Trajectory", field: "info.hold".into(), reason: "a hold has no points".into() }),
            (false, true) => {
                Err(Invalid { message: "Trajectory", field: "points".into(), reason: "empty, and not a hold (info.hold)".into() })
            }
            (false, false) => trajectory(&self.points, max_speed, max_steer),
        }
    }
}

/// Checks a trajectory's points: finite, time increasing, and within the robot's limits.
pub fn trajectory(points: &[TrajectoryPoint], max_speed: f64, max_steer: f64) -> Result<(), Invalid> {
    if points.is_empty() {
        return Err(Invalid { message: "Trajectory", field: "points".into(), reason: "empty".into() });
    }
    let mut last_t = f64::NEG_INFINITY;
    for (i, p) in points.iter().enumerate() {
        for (f, v) in [("t", p.t), ("x", p.x), ("y", p.y), ("theta", p.theta), ("phi", p.phi), ("v", p.v), ("vs", p.vs)] {
            finite("Trajectory", &format!("points[{i}].{f}"), v)?;
        }
        if p.t < last_t {
            return Err(Invalid { message: "Trajectory", field: format!("points[{i}].t"), reason: format!("{} is before {last_t}", p.t) });
        }
        if p.v.abs() > max_speed + 1e-9 {
            return Err(Invalid {
                message: "Trajectory",
                field: format!("points[{i}].v"),
                reason: format!("|{}| exceeds {max_speed}", p.v),
            });
        }
        if p.phi.abs() > max_steer + 1e-9 {
            return Err(Invalid {
                message: "Trajectory",
                field: format!("points[{i}].phi"),
                reason: format!("|{}| exceeds {max_steer}", p.phi),
            });
        }
        last_t = p.t;
    }
    Ok(())
}

impl crate::messages::PlanTree {
    /// Finite points and samples.
    pub fn validate(&self) -> Result<(), Invalid> {
        for (i, e) in self.edges.iter().enumerate() {
            if !e.points.iter().flatten().chain(e.sample.iter()).all(|v| v.is_finite()) {
                return Err(Invalid::new("PlanTree", format!("edges[{i}]"), "points and sample must be finite"));
            }
        }
        Ok(())
    }
}

impl crate::messages::ParticleCloud {
    /// Finite poses, weights finite and >= 0.
    pub fn validate(&self) -> Result<(), Invalid> {
        for (i, p) in self.particles.iter().enumerate() {
            if ![p.x, p.y, p.theta, p.weight].iter().all(|v| v.is_finite()) {
                return Err(Invalid::new("ParticleCloud", format!("particles[{i}]"), "x, y, theta and weight must be finite"));
            }
            if p.weight < 0.0 {
                return Err(Invalid::new("ParticleCloud", format!("particles[{i}].weight"), format!("must be >= 0, got {}", p.weight)));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::*;

    #[test]
    fn rejects_bad_numbers_and_names_the_field() {
        let mut g = Goal { pose: Pose2 { x: 1.0, y: 2.0, theta: 0.0 }, pos_tol: 0.5, yaw_tol: 0.3, ..Default::default() };
        g.validate().unwrap();
        g.pose.y = f64::NAN;
        assert!(g.validate().unwrap_err().to_string().contains("Goal.pose.y"));
        let c = DriveCommand { speed: 3.0, steer: 0.1, ..Default::default() };
        assert!(c.validate(1.0, 0.5).unwrap_err().to_string().contains("DriveCommand.speed"));
        let h = GridHeader { width: 10, height: 10, resolution: 0.05, ..Default::default() };
        h.validate(100).unwrap();
        assert!(h.validate(99).unwrap_err().to_string().contains("needs 100 cells, got 99"));
        let p = TrajectoryPoint { t: 0.0, v: 0.5, ..Default::default() };
        let q = TrajectoryPoint { t: -1.0, ..p };
        assert!(trajectory(&[p, q], 1.0, 0.5).unwrap_err().to_string().contains("points[1].t"));
        assert!(trajectory(&[TrajectoryPoint { phi: 0.9, ..p }], 1.0, 0.5).unwrap_err().to_string().contains("points[0].phi"));
        let mut cloud =
            ParticleCloud { info: ParticlesHeader::default(), particles: vec![Particle { weight: 1.0, ..Default::default() }; 2] };
        cloud.validate().unwrap();
        cloud.particles[1].weight = -0.5;
        assert!(cloud.validate().unwrap_err().to_string().contains("ParticleCloud.particles[1].weight"));
        cloud.particles[1] = Particle { x: f32::NAN, ..Default::default() };
        assert!(cloud.validate().unwrap_err().to_string().contains("particles[1]"));
    }
}
