//! What the bridge makes of the drive commands, as an event handler without I/O: each command is
//! clamped to the limits (a clamp reported, a non-finite command refused and the robot stopped)
//! and fed to the watchdog; each actuator cycle asks what the actuators get now, and the change
//! between driving and stopped (no fresh command within `cmd_timeout`, latched) is reported.

use merlin_interfaces::{BridgeStatus, DriveCommand, Level, Report};

use crate::{Actuation, Limits, Watchdog};

/// The limits and the watchdog between the drive commands and the actuators.
#[derive(Debug, Clone)]
pub struct CommandGate {
    limits: Limits,
    watchdog: Watchdog,
    stopped: bool,
}

impl CommandGate {
    /// A gate with `limits` and a watchdog of `cmd_timeout` seconds (checked by the process).
    pub fn new(limits: Limits, cmd_timeout: f64) -> Self {
        Self { limits, watchdog: Watchdog::new((cmd_timeout * 1e9) as u64), stopped: true }
    }

    /// Whether the robot is stopped (no fresh command, or none yet).
    pub fn stopped(&self) -> bool {
        self.stopped
    }

    /// A drive command at `now_ns` of the process's monotonic clock.
    pub fn on_command(&mut self, now_ns: u64, c: &DriveCommand) -> Option<Report<BridgeStatus>> {
        let a = self.limits.clamp(c.speed, c.steer);
        let report = if !(c.speed.is_finite() && c.steer.is_finite()) {
            Some(Report::always(
                Level::Warn,
                BridgeStatus::CommandRejected,
                format!("drive command {} rejected: not finite; stopping", c.header.seq),
            ))
        } else if (a.speed - c.speed).abs() > 1e-9 || (a.steer - c.steer).abs() > 1e-9 {
            Some(Report::new(
                Level::Warn,
                BridgeStatus::Clamped,
                format!("command ({:.3} m/s, {:.3} rad) clamped to the limits", c.speed, c.steer),
            ))
        } else {
            None
        };
        self.watchdog.command(now_ns, a);
        report
    }

    /// What the actuators get at `now_ns`, and the report when the robot starts or stops driving.
    pub fn output(&mut self, now_ns: u64) -> (Actuation, Option<Report<BridgeStatus>>) {
        let out = self.watchdog.output(now_ns);
        let tripped = self.watchdog.tripped();
        let report = match (tripped, self.stopped) {
            (true, false) => {
                Some(Report::always(Level::Warn, BridgeStatus::Stopped, "no fresh drive command within cmd_timeout: stopped (latched)"))
            }
            (false, true) => Some(Report::always(Level::Ok, BridgeStatus::Driving, "driving")),
            _ => None,
        };
        self.stopped = tripped;
        (out, report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use merlin_interfaces::Header;

    const MS: u64 = 1_000_000;

    fn cmd(speed: f64, steer: f64) -> DriveCommand {
        DriveCommand { header: Header::default(), speed, steer }
    }

    #[test]
    fn commands_are_clamped_refused_and_timed_out() {
        let mut g = CommandGate::new(Limits { max_forward: 1.0, max_reverse: 0.5, max_steer: 0.5 }, 0.2);
        assert_eq!(g.output(0), (Actuation::default(), None), "stopped from the start, said by the first status");
        assert_eq!(g.on_command(10 * MS, &cmd(0.5, 0.1)), None);
        let (a, r) = g.output(20 * MS);
        assert_eq!((a, r.map(|r| r.code)), (Actuation { speed: 0.5, steer: 0.1 }, Some(BridgeStatus::Driving)));
        assert_eq!(g.on_command(30 * MS, &cmd(3.0, 0.1)).map(|r| r.code), Some(BridgeStatus::Clamped));
        assert_eq!(g.output(40 * MS).0.speed, 1.0);
        assert_eq!(g.on_command(50 * MS, &cmd(f64::NAN, 0.1)).map(|r| r.code), Some(BridgeStatus::CommandRejected));
        assert_eq!(g.output(60 * MS).0.speed, 0.0, "a refused command stops the robot");
        let (a, r) = g.output(300 * MS);
        assert_eq!((a.speed, r.map(|r| r.code)), (0.0, Some(BridgeStatus::Stopped)), "silence: the watchdog stops it");
        assert_eq!(g.output(310 * MS).1, None, "said once");
    }
}
