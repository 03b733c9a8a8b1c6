//! `merlin run --estop AT,HOLD`: an e-stop drill, measured on the ground truth. The e-stop is
//! engaged AT seconds after the robot first moved and released HOLD seconds later; the report
//! says how long the robot took to come to rest after the stop was sent, how far and how fast it
//! moved while held (it must not), and whether the release let it go on.

use anyhow::{Result, anyhow, bail};

/// Slower than this [m/s] is at rest.
const AT_REST: f64 = 0.01;

/// What the drill measured.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct EStopReport {
    /// When the stop was sent: seconds after the robot first moved.
    pub at_s: f64,
    /// How long it was held [s].
    pub hold_s: f64,
    /// From sending the stop to the first true state at rest [s].
    pub stopped_after_s: Option<f64>,
    /// True distance travelled from coming to rest until the release [m].
    pub moved_while_held_m: f64,
    /// The fastest true speed from coming to rest until the release [m/s].
    pub fastest_while_held: f64,
    /// Whether the release was sent.
    pub released: bool,
    /// From the release until the robot moved again [s].
    pub moving_again_after_s: Option<f64>,
}

/// The drill under way.
#[derive(Debug, Clone)]
pub struct EStopDrill {
    report: EStopReport,
    engaged_ns: Option<u64>,
    at_rest: bool,
    released_ns: Option<u64>,
    last: Option<(f64, f64)>,
}

/// What to do now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// Nothing.
    Wait,
    /// Send the e-stop.
    Engage,
    /// Send the release.
    Release,
}

impl EStopDrill {
    /// Parses `AT,HOLD` [s] of `--estop`.
    pub fn parse(text: &str) -> Result<Self> {
        let (at, hold) = text.split_once(',').ok_or_else(|| anyhow!("--estop: {text:?} is not AT,HOLD (seconds)"))?;
        let num = |s: &str, what: &str| -> Result<f64> {
            let v: f64 = s.trim().parse().map_err(|_| anyhow!("--estop: {text:?}: {what} {s:?} is not a number of seconds"))?;
            if !(v.is_finite() && v >= 0.0) {
                bail!("--estop: {text:?}: {what} must be >= 0 [s]");
            }
            Ok(v)
        };
        let report = EStopReport { at_s: num(at, "AT")?, hold_s: num(hold, "HOLD")?, ..Default::default() };
        Ok(Self { report, engaged_ns: None, at_rest: false, released_ns: None, last: None })
    }

    /// What to send at `now_ns`, `moving_for` seconds after the robot first moved.
    pub fn step(&mut self, moving_for: Option<f64>, now_ns: u64) -> Step {
        match (self.engaged_ns, self.released_ns) {
            (None, _) if moving_for.is_some_and(|t| t >= self.report.at_s) => {
                self.engaged_ns = Some(now_ns);
                Step::Engage
            }
            (Some(e), None) if now_ns.saturating_sub(e) as f64 * 1e-9 >= self.report.hold_s => {
                self.released_ns = Some(now_ns);
                self.report.released = true;
                Step::Release
            }
            _ => Step::Wait,
        }
    }

    /// A true state at `stamp_ns`.
    pub fn on_truth(&mut self, stamp_ns: u64, x: f64, y: f64, v: f64) {
        let Some(engaged) = self.engaged_ns.filter(|e| stamp_ns >= *e) else { return };
        match self.released_ns {
            Some(r) if stamp_ns >= r => {
                if self.report.moving_again_after_s.is_none() && v.abs() > 0.05 {
                    self.report.moving_again_after_s = Some((stamp_ns - r) as f64 * 1e-9);
                }
            }
            _ if !self.at_rest => {
                if v.abs() < AT_REST {
                    self.at_rest = true;
                    self.report.stopped_after_s = Some((stamp_ns - engaged) as f64 * 1e-9);
                    self.last = Some((x, y));
                }
            }
            _ => {
                if let Some((px, py)) = self.last.replace((x, y)) {
                    self.report.moved_while_held_m += (x - px).hypot(y - py);
                }
                self.report.fastest_while_held = self.report.fastest_while_held.max(v.abs());
            }
        }
    }

    /// The measurements.
    pub fn report(&self) -> EStopReport {
        self.report.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn the_drill_measures_the_stop_and_the_hold() {
        let mut d = EStopDrill::parse("2,1").unwrap();
        assert_eq!(d.step(Some(1.0), 0), Step::Wait);
        assert_eq!(d.step(Some(2.0), 1_000 * MS), Step::Engage);
        d.on_truth(1_010 * MS, 1.0, 0.0, 0.5);
        d.on_truth(1_050 * MS, 1.02, 0.0, 0.0);
        d.on_truth(1_500 * MS, 1.05, 0.0, 0.2); // crept while held
        assert_eq!(d.step(Some(3.0), 1_900 * MS), Step::Wait);
        assert_eq!(d.step(Some(3.1), 2_000 * MS), Step::Release);
        d.on_truth(2_100 * MS, 1.1, 0.0, 0.3);
        let r = d.report();
        assert!((r.stopped_after_s.unwrap() - 0.05).abs() < 1e-9);
        assert!((r.moved_while_held_m - 0.03).abs() < 1e-9 && r.fastest_while_held == 0.2, "{r:?}");
        assert!(r.released && (r.moving_again_after_s.unwrap() - 0.1).abs() < 1e-9);
        assert!(EStopDrill::parse("2").unwrap_err().to_string().contains("AT,HOLD"));
        assert!(EStopDrill::parse("2,-1").unwrap_err().to_string().contains("HOLD"));
    }
}
