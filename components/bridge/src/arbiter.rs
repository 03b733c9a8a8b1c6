//! Who drives the robot, as an event handler without I/O: an engaged e-stop over everything,
//! then an operator's teleop commands while fresh, then the tracker's.
//!
//! - **E-stop**: any `EStop { engaged: true }` latches at once (one without a reason or source is
//!   reported as refused, and still stops the robot: a malformed stop must not be ignored); the
//!   actuators get nothing until a release that gives a reason. Commands that arrive meanwhile are
//!   dropped (counted), so nothing queued from before drives on after the release.
//! - **Teleop** (the `teleop` topic) takes over while its commands are fresh: a dead-man of
//!   `dead_man` seconds (0.2 s), after which the tracker's fresh commands drive again. Each stream
//!   has its own [`CommandGate`]: stamps checked against the bridge's clock, limits, watchdog.
//! - **The tracker** (the `drive` topic) drives otherwise, watched by `cmd_timeout`.

use merlin_interfaces::{BridgeStatus, DriveCommand, EStop, Level, Report};

use crate::{Actuation, CommandGate, Limits};

/// Teleop commands expire this long after they were received [s] (the dead-man).
pub const DEAD_MAN: f64 = 0.2;

/// Who the actuators obey now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Driver {
    /// The tracker (fresh `drive` commands), or nobody: stopped by the watchdog.
    Tracker,
    /// An operator (fresh `teleop` commands).
    Teleop,
    /// The e-stop holds: nothing.
    EStopped,
}

/// An engaged e-stop: who, why, and the commands dropped while it holds.
#[derive(Debug, Clone)]
struct Latch {
    source: String,
    reason: String,
    dropped: u64,
}

/// The arbitration between e-stop, teleop and tracker.
#[derive(Debug, Clone)]
pub struct Arbiter {
    tracker: CommandGate,
    teleop: CommandGate,
    latch: Option<Latch>,
    /// Whose commands the actuators got at the last output outside an e-stop.
    driver: Driver,
    /// The last valid e-stop message read was a release: an operator's last word. A restarted
    /// bridge that finds the motor controller still latched may release it then, and only then
    /// (one that has read nothing yet may not have read an e-stop that holds).
    release_seen: bool,
}

impl Arbiter {
    /// The tracker watched by `cmd_timeout`, teleop by `dead_man` [s], both within `limits`.
    pub fn new(limits: Limits, cmd_timeout: f64, dead_man: f64) -> Self {
        Self {
            tracker: CommandGate::new(limits, cmd_timeout),
            teleop: CommandGate::new(limits, dead_man),
            latch: None,
            driver: Driver::Tracker,
            release_seen: false,
        }
    }

    /// Whether the last valid e-stop message read was a release (see the field).
    pub fn release_seen(&self) -> bool {
        self.release_seen
    }

    /// Who drives now.
    pub fn driver(&self) -> Driver {
        if self.latch.is_some() { Driver::EStopped } else { self.driver }
    }

    /// Whether an e-stop holds.
    pub fn estopped(&self) -> bool {
        self.latch.is_some()
    }

    /// Whether the actuators get a stop now (e-stop, or no fresh command from anyone).
    pub fn stopped(&self) -> bool {
        self.latch.is_some() || (self.tracker.stopped() && self.teleop.stopped())
    }

    /// Stale commands dropped so far, tracker's and teleop's.
    pub fn stale_dropped(&self) -> u64 {
        self.tracker.stale_dropped() + self.teleop.stale_dropped()
    }

    /// An e-stop message: the reports of what it changed.
    pub fn on_estop(&mut self, e: &EStop) -> Vec<Report<BridgeStatus>> {
        let mut out = Vec::new();
        let invalid = e.validate().err();
        let (source, reason) = (e.source.to_string(), e.reason.to_string());
        if let Some(why) = &invalid {
            let what = if e.engaged { "e-stop accepted anyway (a stop is never ignored)" } else { "release refused: the e-stop holds" };
            out.push(Report::always(Level::Warn, BridgeStatus::EStopRejected, format!("{why}: {what}")));
        }
        if e.engaged || invalid.is_none() {
            self.release_seen = !e.engaged;
        }
        match (e.engaged, &self.latch) {
            (true, None) => {
                out.push(Report::always(Level::Error, BridgeStatus::EStopped, format!("e-stop engaged by {source}: {reason} (latched)")));
                self.latch = Some(Latch { source, reason, dropped: 0 });
            }
            (false, Some(l)) if invalid.is_none() => {
                let said = format!(
                    "e-stop released by {source}: {reason} (engaged by {}: {}; {} command(s) dropped meanwhile)",
                    l.source, l.reason, l.dropped
                );
                out.push(Report::always(Level::Ok, BridgeStatus::EStopReleased, said));
                self.latch = None;
            }
            (true, Some(l)) => out.push(Report::always(
                Level::Error,
                BridgeStatus::EStopped,
                format!("e-stop engaged by {source}: {reason} (already held: engaged by {}: {})", l.source, l.reason),
            )),
            (false, None) if invalid.is_none() => {
                out.push(Report::always(Level::Ok, BridgeStatus::EStopReleased, format!("release by {source}: no e-stop held")))
            }
            _ => {}
        }
        out
    }

    /// A tracker's drive command at `now_ns` (monotonic) and `wall_ns` (the stamps' clock).
    pub fn on_drive(&mut self, now_ns: u64, wall_ns: u64, c: &DriveCommand) -> Option<Report<BridgeStatus>> {
        match &mut self.latch {
            Some(l) => {
                l.dropped += 1;
                None
            }
            None => self.tracker.on_command(now_ns, wall_ns, c),
        }
    }

    /// An operator's teleop command, as [`Arbiter::on_drive`].
    pub fn on_teleop(&mut self, now_ns: u64, wall_ns: u64, c: &DriveCommand) -> Option<Report<BridgeStatus>> {
        match &mut self.latch {
            Some(l) => {
                l.dropped += 1;
                None
            }
            None => self.teleop.on_command(now_ns, wall_ns, c),
        }
    }

    /// What the actuators get at `now_ns`, and the reports of what changed (who drives, stale
    /// commands dropped).
    pub fn output(&mut self, now_ns: u64) -> (Actuation, Vec<Report<BridgeStatus>>) {
        let mut out = Vec::new();
        out.extend(self.tracker.stale_report());
        out.extend(self.teleop.stale_report().map(|mut r| {
            r.reason = format!("teleop: {}", r.reason);
            r
        }));
        let (tracker, tracker_said) = self.tracker.output(now_ns);
        let (teleop, _) = self.teleop.output(now_ns);
        if self.latch.is_some() {
            return (Actuation::default(), out);
        }
        let driver = if self.teleop.stopped() { Driver::Tracker } else { Driver::Teleop };
        match (self.driver, driver) {
            (Driver::Teleop, Driver::Tracker) => out.push(Report::always(
                Level::Ok,
                BridgeStatus::TeleopEnded,
                format!("teleop ended: no teleop command for {DEAD_MAN} s (the dead-man); the tracker's commands drive again"),
            )),
            (Driver::Tracker, Driver::Teleop) => {
                out.push(Report::always(Level::Warn, BridgeStatus::Teleop, "teleop: an operator drives (the tracker's commands wait)"))
            }
            _ => {}
        }
        self.driver = driver;
        match driver {
            Driver::Teleop => (teleop, out),
            _ => {
                out.extend(tracker_said);
                (tracker, out)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use merlin_interfaces::{Header, text};

    const MS: u64 = 1_000_000;
    const WALL: u64 = 1_800_000_000_000_000_000;

    fn cmd(speed: f64) -> DriveCommand {
        DriveCommand { header: Header { stamp_ns: WALL, ..Header::default() }, speed, steer: 0.0 }
    }

    fn estop(engaged: bool, reason: &str) -> EStop {
        EStop { header: Header::default(), engaged, source: text("test"), reason: text(reason) }
    }

    fn arbiter() -> Arbiter {
        Arbiter::new(Limits { max_forward: 1.0, max_reverse: 0.5, max_steer: 0.5 }, 0.2, DEAD_MAN)
    }

    fn codes(r: &[Report<BridgeStatus>]) -> Vec<BridgeStatus> {
        r.iter().map(|r| r.code).collect()
    }

    #[test]
    fn an_estop_stops_everything_until_a_release_with_a_reason() {
        let mut a = arbiter();
        a.on_drive(0, WALL, &cmd(0.8));
        assert_eq!(a.output(MS).0.speed, 0.8);
        assert_eq!(codes(&a.on_estop(&estop(true, "a person in the way"))), [BridgeStatus::EStopped]);
        let again = a.on_estop(&estop(true, "again"));
        assert!(again.len() == 1 && again[0].reason.contains("already held"), "acknowledged, still latched: {:?}", again[0].reason);
        for i in 1..100u64 {
            a.on_drive(i * 10 * MS, WALL, &cmd(0.8));
            a.on_teleop(i * 10 * MS, WALL, &cmd(0.5));
            assert_eq!((a.output(i * 10 * MS + MS).0, a.driver()), (Actuation::default(), Driver::EStopped), "cycle {i}");
        }
        // a release without a reason is refused
        let r = a.on_estop(&estop(false, " "));
        assert_eq!(codes(&r), [BridgeStatus::EStopRejected]);
        assert!(r[0].reason.contains("EStop.reason") && a.estopped(), "{}", r[0].reason);
        assert!(!a.release_seen(), "a refused release is no release");
        let r = a.on_estop(&estop(false, "cleared"));
        assert_eq!(codes(&r), [BridgeStatus::EStopReleased]);
        assert!(r[0].reason.contains("198 command(s) dropped"), "{}", r[0].reason);
        assert!(a.release_seen(), "a controller found latched may be released now");
        // the commands from before the release do not drive; a fresh one does
        assert_eq!(a.output(1_000 * MS).0.speed, 0.0);
        a.on_drive(1_010 * MS, WALL, &cmd(0.3));
        assert_eq!(a.output(1_020 * MS).0.speed, 0.3);
    }

    #[test]
    fn an_estop_without_a_reason_still_stops() {
        let mut a = arbiter();
        assert!(!a.release_seen(), "a bridge that has read nothing releases nothing");
        a.on_drive(0, WALL, &cmd(0.8));
        let r = a.on_estop(&estop(true, ""));
        assert_eq!(codes(&r), [BridgeStatus::EStopRejected, BridgeStatus::EStopped]);
        assert_eq!(a.output(MS).0.speed, 0.0);
    }

    #[test]
    fn teleop_overrides_the_tracker_while_fresh_then_hands_back() {
        let mut a = arbiter();
        a.on_drive(0, WALL, &cmd(0.8));
        assert_eq!(a.output(MS).0.speed, 0.8);
        a.on_teleop(2 * MS, WALL, &cmd(-0.3));
        let (out, r) = a.output(3 * MS);
        assert_eq!((out.speed, a.driver(), codes(&r)), (-0.3, Driver::Teleop, vec![BridgeStatus::Teleop]));
        a.on_drive(100 * MS, WALL, &cmd(0.8));
        assert_eq!(a.output(150 * MS).0.speed, -0.3, "the tracker waits while teleop is fresh");
        // 0.2 s after the last teleop command: the dead-man hands back to the tracker
        a.on_drive(210 * MS, WALL, &cmd(0.7));
        let (out, r) = a.output(215 * MS);
        assert_eq!((out.speed, a.driver()), (0.7, Driver::Tracker));
        assert!(codes(&r).contains(&BridgeStatus::TeleopEnded), "{:?}", codes(&r));
        // neither fresh: stopped
        let (out, _) = a.output(600 * MS);
        assert_eq!((out.speed, a.stopped()), (0.0, true));
    }
}
