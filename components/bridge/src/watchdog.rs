//! The command watchdog (fed from a monotonic clock: the bridge uses its own `Instant`): no fresh command within `cmd_timeout` means speed zero, latched until a
//! fresh command arrives.

use crate::Actuation;

/// Tracks the age of the last command, in nanoseconds of the caller's monotonic clock.
#[derive(Debug, Clone)]
pub struct Watchdog {
    timeout_ns: u64,
    last: Option<(u64, Actuation)>,
    tripped: bool,
}

impl Watchdog {
    /// A watchdog with `timeout_ns` (MERLIN's default: 200 ms).
    pub fn new(timeout_ns: u64) -> Self {
        Self { timeout_ns, last: None, tripped: false }
    }

    /// A fresh command arrived at `now_ns`.
    pub fn command(&mut self, now_ns: u64, a: Actuation) {
        self.last = Some((now_ns, a));
        self.tripped = false;
    }

    /// What the actuators get at `now_ns`: the last command while it is fresh; speed zero (the
    /// steering held) once it is older than the timeout, or before any command, until the next.
    pub fn output(&mut self, now_ns: u64) -> Actuation {
        match self.last {
            Some((t, a)) if !self.tripped && now_ns.saturating_sub(t) <= self.timeout_ns => a,
            Some((_, a)) => {
                self.tripped = true;
                Actuation { speed: 0.0, steer: a.steer }
            }
            None => Actuation::default(),
        }
    }

    /// Whether the watchdog has stopped the robot.
    pub fn tripped(&self) -> bool {
        self.tripped || self.last.is_none()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn stops_after_the_timeout_and_latches() {
        let mut w = Watchdog::new(200 * MS);
        assert_eq!(w.output(0), Actuation::default(), "no command yet: stand still");
        let go = Actuation { speed: 0.8, steer: 0.1 };
        w.command(10 * MS, go);
        assert_eq!(w.output(100 * MS), go);
        assert_eq!(w.output(210 * MS), go, "exactly at the timeout still fresh");
        let stopped = w.output(211 * MS);
        assert_eq!(stopped.speed, 0.0);
        assert!(w.tripped());
        // latched: time going backwards (a clock quirk) does not revive the old command
        assert_eq!(w.output(150 * MS).speed, 0.0);
        w.command(300 * MS, go);
        assert!(!w.tripped());
        assert_eq!(w.output(301 * MS), go);
    }
}
