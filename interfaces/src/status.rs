//! What each node's status codes mean: one enum per node, one meaning per code. A [`Status`]
//! message carries the code as a number (`code`) beside the node's name; [`Status::is`] and
//! [`Status::code_of`] read it back as the node's enum, so no consumer matches bare numbers or
//! the reason's text. Codes 900 and up are the bus's own ([`BusStatus`]), the same for every node.
//!
//! The numbering keeps the families every node shares: 0-9 what it is doing, 10-19 waiting or
//! accepting, 20-29 refusals and failures, 30-39 the supervisor's findings.

use crate::messages::{Level, Status};

/// A node's status codes.
pub trait StatusCode: Copy + Sized + 'static {
    /// The nodes that report them (the `node` of their [`Status`] messages); empty: any node.
    const NODES: &'static [&'static str];
    /// Every code, in order.
    const ALL: &'static [Self];
    /// Its number on the wire.
    fn code(self) -> u32;
    /// What it means, for a person (the documentation's line).
    fn meaning(self) -> &'static str;
    /// The code of a number, if it is one of this node's.
    fn from_code(code: u32) -> Option<Self> {
        Self::ALL.iter().copied().find(|c| c.code() == code)
    }
}

/// Declares a node's status codes: an enum with one variant per code, its number and its
/// meaning, and its [`StatusCode`] implementation (a node of your own declares its codes so).
///
/// `status_codes! { MyStatus for ["my-node"] { Busy = 1: "working", Stuck = 20: "cannot go on", } }`
#[macro_export]
macro_rules! status_codes {
    ($(#[$doc:meta])* $name:ident for [$($node:literal),*] { $($(#[$vdoc:meta])* $variant:ident = $code:literal: $meaning:literal,)* }) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name {
            $(
                #[doc = $meaning]
                $(#[$vdoc])*
                $variant,
            )*
        }

        impl $crate::status::StatusCode for $name {
            const NODES: &'static [&'static str] = &[$($node),*];
            const ALL: &'static [Self] = &[$($name::$variant),*];
            fn code(self) -> u32 {
                match self { $($name::$variant => $code,)* }
            }
            fn meaning(self) -> &'static str {
                match self { $($name::$variant => $meaning,)* }
            }
        }
    };
}

status_codes! {
    /// The bus's own codes, reported by any node.
    BusStatus for [] {
        BadMessage = 900: "a message could not be received or failed its checks; dropped",
        Lost = 901: "messages of a reliable topic were lost (a subscriber's buffer overflowed): the newest was read",
    }
}

status_codes! {
    /// `merlin-bridge`.
    BridgeStatus for ["bridge"] {
        Driving = 0: "driving on fresh commands",
        Stopped = 1: "stopped: no fresh command within cmd_timeout (latched until one comes), or waiting for the first",
        Clamped = 2: "a command was clamped to the limits",
        ControllerError = 3: "the motor controller (serial) reported an error or cannot be reached",
        Pushed = 4: "sim: the rover was pushed (--push)",
        StateNotSaved = 5: "sim: the rover's state file cannot be written",
        Teleop = 6: "an operator's teleop commands drive the robot (the tracker's wait)",
        TeleopEnded = 7: "teleop ended (no teleop command within the 0.2 s dead-man): the tracker's commands again",
        EStopReleased = 8: "the e-stop was released (with a reason): fresh commands drive again",
        EStopped = 22: "e-stop engaged: the actuators get nothing until a release with a reason (latched)",
        EStopRejected = 23: "an e-stop message was refused (no reason or source): an engage still stops the robot",
        CommandRejected = 20: "a drive command was refused (not finite): stopping",
        StaleCommands = 21: "drive commands stamped longer ago than cmd_timeout (or ahead of the bridge's clock) were dropped",
    }
}

status_codes! {
    /// `merlin-motor-emulator --world`: the simulated rover behind the serial line.
    RoverStatus for ["rover"] {
        Running = 0: "the simulated rover runs, its motor controller on the pseudo-terminal",
        LinkLost = 1: "the controller heard no valid frame for its link timeout: braking by itself",
        AtRest = 2: "the rover's wheels came to rest",
        Pushed = 3: "the rover was pushed (--push)",
    }
}

status_codes! {
    /// `merlin-mapping`.
    MappingStatus for ["mapping"] {
        MapPublished = 0: "the map is published",
        MapUpdated = 1: "the live map changed: map_update published (the rectangle that changed, or the whole map)",
        NoOdometry = 2: "scans arrive without a pose close in time: not used",
        FootprintCleared = 3: "occupied cells under the robot's own footprint were cleared",
        FindingsCleared = 4: "asked by planning (a recovery), what the scans saw around the robot was forgotten",
    }
}

status_codes! {
    /// `merlin-localisation`.
    LocalisationStatus for ["localisation"] {
        Localised = 0: "localised: the estimate's spread is small (under 0.2 m and 0.2 rad): pose and state published",
        Localising = 1: "global localisation: particles over the free space; no state until they agree on one place",
        OdometryReset = 2: "the odometry jumped between two readings (a restarted controller or bridge): the correction was re-anchored on the estimate",
        InitialPose = 10: "an initial pose was set: particles around it",
        WaitingForMap = 11: "waiting for the map (no pose without it)",
        Lost = 20: "lost: the estimate spread (over 0.5 m or 0.5 rad, or no cluster holds most of the weight) or the scans fit the map far worse than lately: no state published until localised again; random particles search the free space",
        WrongFrame = 21: "a message in the wrong frame was refused (the frame it had and the one it needs named)",
        NoOdometry = 22: "a scan without odometry within 20 ms of its stamp was not used",
        MapRejected = 23: "a map was refused (its field named); the last good one stays",
        StateNotSaved = 24: "the estimate cannot be saved to the state file (a restart would start without it)",
    }
}

status_codes! {
    /// `merlin-planning`.
    PlanningStatus for ["planning"] {
        Planning = 1: "a search started",
        Published = 2: "a trajectory was published",
        ReplanMapChanged = 3: "replanning: the map changed under the trajectory (a hold was published first)",
        ReplanAsked = 4: "replanning: the tracker asked",
        StartInMargin = 5: "the start lies within the safety margin (its real footprint free): planned out of it, the margin growing back over the first metres",
        GoalInMargin = 6: "the goal lies within the safety margin (its real footprint free): planned into it, the margin shrinking over the last metres",
        TurnPublished = 7: "a recovery's turn manoeuvre was found and published",
        Waiting = 10: "waiting for the map and odometry",
        GoalAccepted = 11: "a goal was accepted",
        GoalAheadOfClock = 12: "the goal is stamped ahead of the robot's clock: planned from the newest state",
        Superseded = 13: "a search for a goal since replaced ended: its result was dropped",
        StartBlocked = 14: "the start's real footprint collides with the map: waiting for a map update that clears it",
        GoalRejected = 20: "the goal was refused (invalid, or its start or goal cannot be planned from)",
        NoSolution = 21: "no solution after every attempt: the goal is given up",
        MapRejected = 23: "a map was refused: plans go on with the previous one",
        RecoverUnguided = 30: "no solution: recovery, searching again unguided with twice the time",
        RecoverClear = 31: "no solution: recovery, mapping asked to forget its findings around the robot",
        RecoverWait = 32: "no solution: recovery, waiting before searching again",
        RecoverBackUp = 33: "no solution: recovery, backing up along the path driven",
        RecoverTurn = 34: "no solution: recovery, turning by a short manoeuvre",
        RecoverySkipped = 35: "a recovery behaviour cannot run here: the next one",
        RecoverSqueeze = 36: "no solution: recovery, searching again without the extra margin, slowly",
    }
}

status_codes! {
    /// `merlin-tracking`.
    TrackingStatus for ["tracking"] {
        Idle = 0: "idle: no trajectory",
        Following = 1: "following the trajectory (stage 1)",
        Reached = 2: "the goal is reached: stopped",
        Holding = 3: "holding still: the planner replans",
        ReplanAsked = 4: "stopped and asked for a replan (stage 3)",
        EStopEngaged = 22: "the robot ran away from its commands (moving while told to stop, or faster than allowed): e-stop engaged",
        OdometryStale = 5: "odometry stale: stopped",
        Correcting = 6: "driving a manoeuvre back onto the trajectory (stage 2)",
        EStopHeld = 7: "an e-stop holds: commands of zero until it is released",
        ScanBlocked = 8: "the range scan shows something on the path ahead, whatever the map says: stopped until the way is clear (a replan asked while it stays)",
        ScanBlind = 9: "no recent range scan: the path ahead is checked against the map alone",
        ScanSlowed = 10: "the range scan shows something the map lacks beside the path ahead: slowed until it has gone",
        TrajectoryRejected = 20: "a trajectory was refused: holding",
        MapRejected = 21: "a map was refused: manoeuvres are checked against the previous one",
    }
}

status_codes! {
    /// `merlin-gateway`.
    GatewayStatus for ["gateway"] {
        Forwarding = 0: "forwarding to Zenoh",
        GoalAccepted = 10: "a remote goal was accepted and passed on",
        EStopPassedOn = 11: "a remote e-stop (or its release) was passed on to the bridge",
        Rejected = 20: "a remote goal or teleop command was refused",
        TeleopClockStepped = 21: "the teleop sender's clock went back: its offset learnt again from a steady stream",
    }
}

status_codes! {
    /// `merlin-ros2`.
    Ros2Status for ["ros2"] {
        Bridging = 0: "speaking ROS 2 (DDS)",
        GoalAccepted = 10: "a goal from ROS 2 (/goal_pose) was accepted and passed on",
        InitialPoseAccepted = 11: "an initial pose from ROS 2 (/initialpose) was accepted and passed on",
        Refused = 20: "a message from ROS 2 was refused (its field named)",
        NotSent = 21: "a message could not be sent to ROS 2",
    }
}

status_codes! {
    /// `merlin-record`.
    RecorderStatus for ["recorder"] {
        Recording = 1: "recording",
        Gap = 2: "messages of a topic were lost before the recorder read them",
    }
}

status_codes! {
    /// `merlin-viz`.
    VizStatus for ["viz"] {
        Streaming = 1: "streaming to Rerun",
        NotDrawn = 2: "Rerun refused messages: not drawn",
    }
}

status_codes! {
    /// The supervisor's own node (`launch` for `merlin launch`, `run` for `merlin run`).
    SupervisorStatus for ["launch", "run"] {
        Hung = 30: "a node sent no heartbeat for its timeout: killed, restarted by its policy",
        Restarting = 31: "a node exited and is restarted",
        GivenUp = 32: "a node exited and is not restarted",
        Stalled = 33: "the supervisor itself did not run for a while: the hang checks start again",
    }
}

/// A status for a node to send, with one of its codes: what a node's event handler answers and
/// its process publishes (`merlin_bus::Node::say`).
#[derive(Debug, Clone, PartialEq)]
pub struct Report<C> {
    /// Severity.
    pub level: Level,
    /// What it means.
    pub code: C,
    /// Why, for a person.
    pub reason: String,
    /// Sent even when it repeats the node's last status.
    pub always: bool,
}

impl<C> Report<C> {
    /// A status sent only when it differs from the node's last one.
    pub fn new(level: Level, code: C, reason: impl Into<String>) -> Self {
        Self { level, code, reason: reason.into(), always: false }
    }

    /// A status sent even when it repeats the node's last one.
    pub fn always(level: Level, code: C, reason: impl Into<String>) -> Self {
        Self { level, code, reason: reason.into(), always: true }
    }
}

impl Status {
    /// Whether this is the status `code` of one of `C`'s nodes.
    pub fn is<C: StatusCode + PartialEq>(&self, code: C) -> bool {
        self.code_of::<C>() == Some(code)
    }

    /// This status as a code of `C`: `None` for another node's status or an unknown code.
    pub fn code_of<C: StatusCode>(&self) -> Option<C> {
        (C::NODES.is_empty() || C::NODES.iter().any(|n| self.node == *n)).then(|| C::from_code(self.code)).flatten()
    }
}

/// Every node's codes, as (nodes, code, meaning): the table the documentation prints.
pub fn table() -> Vec<(&'static [&'static str], u32, &'static str)> {
    fn rows<C: StatusCode>(out: &mut Vec<(&'static [&'static str], u32, &'static str)>) {
        out.extend(C::ALL.iter().map(|c| (C::NODES, c.code(), c.meaning())));
    }
    let mut out = Vec::new();
    rows::<BridgeStatus>(&mut out);
    rows::<RoverStatus>(&mut out);
    rows::<MappingStatus>(&mut out);
    rows::<LocalisationStatus>(&mut out);
    rows::<PlanningStatus>(&mut out);
    rows::<TrackingStatus>(&mut out);
    rows::<GatewayStatus>(&mut out);
    rows::<Ros2Status>(&mut out);
    rows::<RecorderStatus>(&mut out);
    rows::<VizStatus>(&mut out);
    rows::<SupervisorStatus>(&mut out);
    rows::<BusStatus>(&mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Header, Level, text};

    #[test]
    fn one_meaning_per_code_and_node() {
        let t = table();
        for (i, a) in t.iter().enumerate() {
            assert!(t[i + 1..].iter().all(|b| (b.0, b.1) != (a.0, a.1)), "{:?} code {} twice", a.0, a.1);
            assert_eq!(a.1 >= 900, a.0.is_empty(), "{:?} code {}: 900 and up are the bus's", a.0, a.1);
        }
        assert_eq!(PlanningStatus::from_code(11), Some(PlanningStatus::GoalAccepted));
        assert_eq!(PlanningStatus::from_code(8), None);
    }

    #[test]
    fn the_documented_table_is_the_codes_table() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/graph.md");
        let doc = std::fs::read_to_string(path).unwrap();
        let rows: Vec<&str> = doc.lines().filter(|l| l.starts_with("| ") && l.contains("Status::")).collect();
        let t = table();
        assert_eq!(rows.len(), t.len(), "docs/graph.md lists {} codes, the code has {}", rows.len(), t.len());
        for (nodes, code, meaning) in t {
            let who = if nodes.is_empty() { "any".to_string() } else { nodes.join(", ") };
            let row = format!("| {who} | {code} | ");
            assert!(
                rows.iter().any(|r| r.starts_with(&row) && r.ends_with(&format!("| {meaning} |"))),
                "docs/graph.md: no row {row}... | {meaning} |"
            );
        }
    }

    #[test]
    fn a_status_reads_back_as_its_nodes_code_only() {
        let s = |node: &str, code: u32| Status { header: Header::default(), node: text(node), level: Level::Ok, code, reason: text("") };
        assert!(s("tracking", 2).is(TrackingStatus::Reached));
        assert!(!s("planning", 2).is(TrackingStatus::Reached), "planning's 2 is not the tracker's");
        assert_eq!(s("planning", 2).code_of::<PlanningStatus>(), Some(PlanningStatus::Published));
        assert_eq!(s("bridge", 900).code_of::<BusStatus>(), Some(BusStatus::BadMessage));
        assert!(s("run", 30).is(SupervisorStatus::Hung) && s("launch", 30).is(SupervisorStatus::Hung));
    }
}
