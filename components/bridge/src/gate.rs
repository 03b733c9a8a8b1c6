//! What the bridge makes of the drive commands, as an event handler without I/O: a command whose
//! stamp is older than `cmd_timeout` on the bridge's wall clock (a burst that waited in a queue
//! through a stall) or ahead of it by as much is dropped and counted, never fed to the watchdog;
//! each other command is clamped to the limits (a clamp reported, a non-finite command refused and
//! the robot stopped) and fed to the watchdog; each actuator cycle asks what the actuators get
//! now, and the change between driving and stopped (no fresh command within `cmd_timeout`,
//! latched) is reported. Freshness by arrival alone would take a queued burst for fresh commands.
//! Stamps from another machine's clock are mapped onto this one's before they reach the bridge
//! (the gateway's teleop: `merlin_bus::RemoteClock`). On one host the stamps and the judge read
//! the same wall clock, so a step of it (NTP on a rover without a real-time clock) costs only the
//! command in flight across it; the watchdog's timing runs on the monotonic clock.

use merlin_interfaces::{BridgeStatus, DriveCommand, Level, Report};

use crate::{Actuation, Limits, Watchdog};

/// The limits and the watchdog between the drive commands and the actuators.
#[derive(Debug, Clone)]
pub struct CommandGate {
    limits: Limits,
    watchdog: Watchdog,
    stopped: bool,
    max_age_ns: i128,
    stale: Stale,
}

/// Stale commands dropped: in all, since the last report, and the farthest from the bridge's
/// clock of those [ns].
#[derive(Debug, Clone, Default)]
struct Stale {
    all: u64,
    unsaid: u64,
    farthest_ns: i128,
}

impl CommandGate {
    /// A gate with `limits` and a watchdog of `cmd_timeout` seconds (checked by the process).
    pub fn new(limits: Limits, cmd_timeout: f64) -> Self {
        let timeout_ns = (cmd_timeout * 1e9) as u64;
        Self { limits, watchdog: Watchdog::new(timeout_ns), stopped: true, max_age_ns: timeout_ns as i128, stale: Stale::default() }
    }

    /// Stale commands dropped so far.
    pub fn stale_dropped(&self) -> u64 {
        self.stale.all
    }

    /// The report of the stale commands dropped since the last one, if any.
    pub fn stale_report(&mut self) -> Option<Report<BridgeStatus>> {
        let s = &mut self.stale;
        if s.unsaid == 0 {
            return None;
        }
        let reason = format!(
            "{} drive command(s) dropped: stamped up to {:.3} s from the bridge's clock, beyond cmd_timeout {:.3} s ({} in all)",
            s.unsaid,
            s.farthest_ns as f64 * 1e-9,
            self.max_age_ns as f64 * 1e-9,
            s.all
        );
        (s.unsaid, s.farthest_ns) = (0, 0);
        Some(Report::always(Level::Warn, BridgeStatus::StaleCommands, reason))
    }

    /// Whether the robot is stopped (no fresh command, or none yet).
    pub fn stopped(&self) -> bool {
        self.stopped
    }

    /// A drive command at `now_ns` of the process's monotonic clock and `wall_ns` of the clock
    /// stamps come from.
    pub fn on_command(&mut self, now_ns: u64, wall_ns: u64, c: &DriveCommand) -> Option<Report<BridgeStatus>> {
        let age = wall_ns as i128 - c.header.stamp_ns as i128;
        if age.abs() > self.max_age_ns {
            let s = &mut self.stale;
            s.all += 1;
            s.unsaid += 1;
            s.farthest_ns = s.farthest_ns.max(age.abs());
            return None;
        }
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

    /// The wall clock of these tests: a command is stamped when it is handed to the gate.
    const WALL: u64 = 1_800_000_000_000_000_000;

    fn cmd(speed: f64, steer: f64) -> DriveCommand {
        stamped(WALL, speed, steer)
    }

    fn stamped(stamp_ns: u64, speed: f64, steer: f64) -> DriveCommand {
        DriveCommand { header: Header { stamp_ns, ..Header::default() }, speed, steer }
    }

    fn gate() -> CommandGate {
        CommandGate::new(Limits { max_forward: 1.0, max_reverse: 0.5, max_steer: 0.5 }, 0.2)
    }

    #[test]
    fn a_burst_stamped_before_a_stall_is_dropped_and_counted() {
        let mut g = gate();
        // 10,000 commands that waited 1 s in a queue, then arrive at once
        for i in 0..10_000u64 {
            assert_eq!(g.on_command(10 * MS, WALL, &stamped(WALL - 1_000 * MS + i * 1_000, 1.0, 0.0)), None);
        }
        assert_eq!(g.output(20 * MS).0, Actuation::default(), "not a millimetre");
        assert_eq!(g.stale_dropped(), 10_000);
        let r = g.stale_report().expect("said");
        assert!(r.code == BridgeStatus::StaleCommands && r.reason.starts_with("10000 drive command(s) dropped"), "{}", r.reason);
        assert!(g.stale_report().is_none(), "said once");
        // stamped ahead of the bridge's clock by more than the timeout: dropped too
        g.on_command(30 * MS, WALL, &stamped(WALL + 300 * MS, 1.0, 0.0));
        assert_eq!((g.output(40 * MS).0.speed, g.stale_dropped()), (0.0, 10_001));
        // a command 0.1 s old is fresh
        g.on_command(50 * MS, WALL, &stamped(WALL - 100 * MS, 0.5, 0.0));
        assert_eq!(g.output(60 * MS).0.speed, 0.5);
    }

    #[test]
    fn a_step_of_the_shared_wall_clock_costs_the_command_in_flight_and_no_stop() {
        // the tracker stamps and the bridge judges by the same host clock, which NTP steps an hour
        // forward, then back, while commands go every 20 ms; the watchdog runs on the monotonic clock
        let mut g = gate();
        let mut wall = WALL;
        for i in 0..30u64 {
            let stamp = wall;
            wall = match i {
                10 => wall + 3_600_000 * MS,
                20 => wall - 3_600_000 * MS,
                _ => wall + 20 * MS,
            };
            g.on_command(i * 20 * MS, wall, &stamped(stamp, 0.5, 0.0));
            assert_eq!(g.output(i * 20 * MS + MS).0.speed, 0.5, "driving on at command {i}");
        }
        assert_eq!(g.stale_dropped(), 2, "only the two in flight across a step");
    }

    #[test]
    fn commands_are_clamped_refused_and_timed_out() {
        let mut g = gate();
        assert_eq!(g.output(0), (Actuation::default(), None), "stopped from the start, said by the first status");
        assert_eq!(g.on_command(10 * MS, WALL, &cmd(0.5, 0.1)), None);
        let (a, r) = g.output(20 * MS);
        assert_eq!((a, r.map(|r| r.code)), (Actuation { speed: 0.5, steer: 0.1 }, Some(BridgeStatus::Driving)));
        assert_eq!(g.on_command(30 * MS, WALL, &cmd(3.0, 0.1)).map(|r| r.code), Some(BridgeStatus::Clamped));
        assert_eq!(g.output(40 * MS).0.speed, 1.0);
        assert_eq!(g.on_command(50 * MS, WALL, &cmd(f64::NAN, 0.1)).map(|r| r.code), Some(BridgeStatus::CommandRejected));
        assert_eq!(g.output(60 * MS).0.speed, 0.0, "a refused command stops the robot");
        let (a, r) = g.output(300 * MS);
        assert_eq!((a.speed, r.map(|r| r.code)), (0.0, Some(BridgeStatus::Stopped)), "silence: the watchdog stops it");
        assert_eq!(g.output(310 * MS).1, None, "said once");
    }
}
