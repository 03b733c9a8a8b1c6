//! The localisation judged against the ground truth during `merlin run`: each estimate on `pose`
//! paired with the truth stamped nearest to it (within 20 ms), errors summed over the run.

use std::collections::VecDeque;

use merlin_interfaces::{PoseEstimate, VehicleState};
use serde::Serialize;

/// Truth states kept to pair estimates with (2 s at 100 Hz).
const HISTORY: usize = 200;
/// An estimate is judged only against a truth stamped within this of it [ns].
const MAX_SKEW_NS: u64 = 20_000_000;

/// The localisation's errors over a run (`merlin run --json`'s `localisation`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PoseErrors {
    /// Estimates judged.
    pub estimates: usize,
    /// RMS position error [m].
    pub rms: f64,
    /// Largest position error [m].
    pub max: f64,
    /// RMS heading error [rad].
    pub heading_rms: f64,
}

/// Pairs estimates with the truth.
#[derive(Debug, Default)]
pub struct PoseJudge {
    truth: VecDeque<VehicleState>,
    sums: [f64; 2],
    out: PoseErrors,
}

impl PoseJudge {
    /// A truth state.
    pub fn on_truth(&mut self, s: VehicleState) {
        if self.truth.len() == HISTORY {
            self.truth.pop_front();
        }
        self.truth.push_back(s);
    }

    /// An estimate: judged against the truth stamped nearest to it, if one is close enough.
    pub fn on_pose(&mut self, p: &PoseEstimate) {
        let at = p.header.stamp_ns;
        let Some(t) =
            self.truth.iter().min_by_key(|t| t.header.stamp_ns.abs_diff(at)).filter(|t| t.header.stamp_ns.abs_diff(at) <= MAX_SKEW_NS)
        else {
            return;
        };
        let e = (p.pose.x - t.pose.x).hypot(p.pose.y - t.pose.y);
        let d = p.pose.theta - t.pose.theta;
        let h = d.sin().atan2(d.cos());
        self.sums[0] += e * e;
        self.sums[1] += h * h;
        self.out.estimates += 1;
        self.out.max = self.out.max.max(e);
    }

    /// The errors so far (`None` before the first estimate judged).
    pub fn errors(&self) -> Option<PoseErrors> {
        let n = self.out.estimates as f64;
        (self.out.estimates > 0).then(|| PoseErrors { rms: (self.sums[0] / n).sqrt(), heading_rms: (self.sums[1] / n).sqrt(), ..self.out })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use merlin_interfaces::{Header, Pose2};

    #[test]
    fn estimates_are_judged_against_the_truth_nearest_in_time() {
        let mut j = PoseJudge::default();
        for k in 0..10u64 {
            let header = Header { stamp_ns: k * 10_000_000, ..Default::default() };
            j.on_truth(VehicleState { header, pose: Pose2 { x: k as f64 * 0.01, y: 0.0, theta: 0.0 }, ..Default::default() });
        }
        assert_eq!(j.errors(), None);
        // at 50 ms the truth is at 0.05: 0.03 off in y, 0.04 in x
        let p = |stamp_ns, x, y| PoseEstimate {
            header: Header { stamp_ns, ..Default::default() },
            pose: Pose2 { x, y, theta: 0.1 },
            ..Default::default()
        };
        j.on_pose(&p(50_000_000, 0.09, 0.03));
        j.on_pose(&p(900_000_000, 5.0, 5.0)); // no truth near it: not judged
        let e = j.errors().unwrap();
        assert_eq!(e.estimates, 1);
        assert!((e.rms - 0.05).abs() < 1e-9 && (e.max - 0.05).abs() < 1e-9 && (e.heading_rms - 0.1).abs() < 1e-9, "{e:?}");
    }
}
