//! The topic registry: every topic once, with its iceoryx2 service name, its Zenoh key and its QoS.

/// Checks a robot id, the middle of every service name and Zenoh key (`merlin/<robot_id>/...`):
/// 1 to 32 of `a-z`, `0-9`, `_` and `-`, so that it can neither widen a key expression (`*`,
/// `**`, `/`) nor collide with another robot's by case; the error names what is wrong.
pub fn check_robot_id(id: &str) -> Result<(), String> {
    if id.is_empty() || id.len() > 32 {
        return Err(format!("robot id {id:?}: must be 1 to 32 characters long, is {}", id.len()));
    }
    match id.chars().find(|c| !(c.is_ascii_lowercase() || c.is_ascii_digit() || *c == '_' || *c == '-')) {
        Some(c) => Err(format!("robot id {id:?}: {c:?} is not one of a-z, 0-9, _ and -")),
        None => Ok(()),
    }
}

/// [`check_robot_id`] as a command-line value parser.
pub fn robot_id_arg(id: &str) -> Result<String, String> {
    check_robot_id(id).map(|()| id.to_string())
}

/// How a lost message is handled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reliability {
    /// Every message must arrive (blocking or retransmitting); gaps are errors.
    Reliable,
    /// The newest message matters; older ones may be dropped.
    BestEffort,
}

/// Which messages go first when a link is busy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Priority {
    /// Drive commands and safety: never wait behind anything.
    Control,
    /// State, goals, status.
    Data,
    /// Maps, trajectories, scans.
    Bulk,
}

/// Quality of service of a topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Messages kept for a subscriber that joins late (the map: 1, so it gets the last one).
    pub history: usize,
    /// Messages a subscriber buffers before the oldest is dropped or the publisher waits. Topics
    /// of small messages buffer at least 250 ms at their highest rate (1 kHz state and status in
    /// the recorder's load test, 200 Hz scans), so a subscriber descheduled that long on a loaded
    /// machine (the recorder) loses nothing; a control loop reads the newest anyway.
    pub buffer: usize,
    /// Loss handling.
    pub reliability: Reliability,
    /// Precedence on a busy link.
    pub priority: Priority,
}

/// A topic of merlin's graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Topic {
    /// The name, also the last part of the service name and the Zenoh key.
    pub name: &'static str,
    /// The payload type's name (for schemas and recordings).
    pub payload: &'static str,
    /// The node that publishes it (`*`: every node; `operator`: `merlin goal`, `merlin run`, a
    /// gateway), so `merlin replay --replace NODE` knows what to leave to the live node.
    pub producer: &'static str,
    /// Largest slice length a publisher starts with, for slice topics (0: fixed-size message).
    pub initial_slice_len: usize,
    /// Quality of service.
    pub qos: Qos,
}

impl Topic {
    /// The iceoryx2 service name, `<prefix>/<robot_id>/<name>`; the prefix (`merlin` in
    /// production) keeps test runs apart.
    pub fn service_name(&self, prefix: &str, robot_id: &str) -> String {
        format!("{prefix}/{robot_id}/{}", self.name)
    }

    /// The Zenoh key expression, `merlin/<robot_id>/<name>`, readable so a laptop can subscribe
    /// by name (`merlin/*/state` for every robot's state).
    pub fn zenoh_key(&self, robot_id: &str) -> String {
        format!("merlin/{robot_id}/{}", self.name)
    }
}

#[cfg(test)]
mod robot_id_tests {
    use super::*;

    #[test]
    fn robot_ids_cannot_widen_a_key() {
        for ok in ["merlin", "rover7", "r1", "fleet_a-03", &"x".repeat(32)] {
            assert_eq!(check_robot_id(ok), Ok(()), "{ok}");
        }
        for (bad, says) in [
            ("", "1 to 32"),
            (&"x".repeat(33) as &str, "1 to 32"),
            ("*", "'*'"),
            ("a/b", "'/'"),
            ("Rover", "'R'"),
            ("a b", "' '"),
            ("**", "'*'"),
        ] {
            let e = check_robot_id(bad).unwrap_err();
            assert!(e.contains(says) && e.contains("robot id"), "{bad}: {e}");
        }
    }
}

const fn qos(history: usize, buffer: usize, reliability: Reliability, priority: Priority) -> Qos {
    Qos { history, buffer, reliability, priority }
}

/// The occupancy grid (`GridHeader` + `[i8]`); the last one is kept for late joiners.
pub const MAP: Topic = Topic {
    name: "map",
    producer: "mapping",
    payload: "Grid",
    initial_slice_len: 1 << 20,
    qos: qos(1, 2, Reliability::Reliable, Priority::Bulk),
};
/// The live map's updates (the same type as the map): the rectangle of cells that changed, its
/// origin a corner of the map's cells, or the whole live map (every keyframe period); a receiver
/// writes each over its copy of the map (`merlin_mapping::MapCopy`).
pub const MAP_UPDATE: Topic = Topic {
    name: "map_update",
    producer: "mapping",
    payload: "Grid",
    initial_slice_len: 1 << 20,
    qos: qos(1, 4, Reliability::Reliable, Priority::Bulk),
};
/// The vehicle state in `map`: the localisation's pose (its map → odom correction applied to each
/// odometry reading), speed and steering angle; what planning and tracking drive on.
pub const STATE: Topic = Topic {
    name: "state",
    producer: "localisation",
    payload: "VehicleState",
    initial_slice_len: 0,
    qos: qos(1, 256, Reliability::BestEffort, Priority::Data),
};
/// The simulation's true vehicle state (sim bridge only; for evaluation, never for control).
pub const TRUTH: Topic = Topic {
    name: "truth",
    producer: "bridge",
    payload: "VehicleState",
    initial_slice_len: 0,
    qos: qos(1, 256, Reliability::BestEffort, Priority::Data),
};
/// Range scans (`ScanHeader` + `[f32]`).
pub const SCAN: Topic = Topic {
    name: "scan",
    producer: "bridge",
    payload: "Scan",
    initial_slice_len: 1024,
    qos: qos(1, 64, Reliability::BestEffort, Priority::Bulk),
};
/// Wheel odometry in `odom` (dead reckoning from the motor controller's reports) where something
/// else gives the pose on `state` (`merlin-bridge --backend serial --odometry-topic odom`).
pub const ODOM: Topic = Topic {
    name: "odom",
    producer: "bridge",
    payload: "VehicleState",
    initial_slice_len: 0,
    qos: qos(1, 256, Reliability::BestEffort, Priority::Data),
};
/// The localisation's estimate of the pose in `map`, with its covariance and the map → odom
/// correction, once per filter update (`merlin-localisation`).
pub const POSE: Topic = Topic {
    name: "pose",
    producer: "localisation",
    payload: "PoseEstimate",
    initial_slice_len: 0,
    qos: qos(1, 64, Reliability::BestEffort, Priority::Data),
};
/// A sample of the localisation's particles (`ParticlesHeader` + `[Particle]`), a few times a
/// second, for the viewers (Nav2's `particle_cloud`).
pub const PARTICLES: Topic = Topic {
    name: "particles",
    producer: "localisation",
    payload: "ParticleCloud",
    initial_slice_len: 1024,
    qos: qos(1, 4, Reliability::BestEffort, Priority::Bulk),
};
/// An operator's initial pose for the localisation (`merlin initial-pose`); the last one is kept,
/// so a localisation that starts later still gets it.
pub const INITIAL_POSE: Topic = Topic {
    name: "initial_pose",
    producer: "operator",
    payload: "PoseEstimate",
    initial_slice_len: 0,
    qos: qos(1, 8, Reliability::Reliable, Priority::Data),
};
/// Goals.
pub const GOAL: Topic = Topic {
    name: "goal",
    producer: "operator",
    payload: "Goal",
    initial_slice_len: 0,
    qos: qos(1, 8, Reliability::Reliable, Priority::Data),
};
/// Trajectories (`TrajectoryHeader` + `[TrajectoryPoint]`); the last one is kept for late joiners.
pub const TRAJECTORY: Topic = Topic {
    name: "trajectory",
    producer: "planning",
    payload: "Trajectory",
    initial_slice_len: 8192,
    qos: qos(1, 4, Reliability::Reliable, Priority::Bulk),
};
/// The planner's search tree of each plan (`PlanTreeHeader` + `[TreeEdge]`), for visualisation.
pub const PLAN_TREE: Topic = Topic {
    name: "plan_tree",
    producer: "planning",
    payload: "PlanTree",
    initial_slice_len: 4096,
    qos: qos(1, 4, Reliability::BestEffort, Priority::Bulk),
};
/// Drive commands (speed, steering angle) to the bridge.
pub const DRIVE: Topic = Topic {
    name: "drive",
    producer: "tracking",
    payload: "DriveCommand",
    initial_slice_len: 0,
    qos: qos(0, 256, Reliability::BestEffort, Priority::Control),
};
/// Drive commands of an operator (teleop through the gateway, `merlin-topic pub-drive --topic
/// teleop`): they take precedence over the tracker's while fresh (the bridge's dead-man).
pub const TELEOP: Topic = Topic {
    name: "teleop",
    producer: "operator",
    payload: "DriveCommand",
    initial_slice_len: 0,
    qos: qos(0, 256, Reliability::BestEffort, Priority::Control),
};
/// Emergency stops and their releases; the last one is kept, so the latch outlives a restart.
pub const ESTOP: Topic = Topic {
    name: "estop",
    producer: "operator",
    payload: "EStop",
    initial_slice_len: 0,
    qos: qos(1, 64, Reliability::Reliable, Priority::Control),
};
/// Requests of the tracker for a replan from where the robot stands, with the reason.
pub const REPLAN: Topic = Topic {
    name: "replan",
    producer: "tracking",
    payload: "ReplanRequest",
    initial_slice_len: 0,
    qos: qos(0, 8, Reliability::Reliable, Priority::Data),
};
/// Requests of the planning node (a recovery) to mapping to forget what it found around the robot.
pub const MAP_CLEAR: Topic = Topic {
    name: "map_clear",
    producer: "planning",
    payload: "ClearRequest",
    initial_slice_len: 0,
    qos: qos(0, 8, Reliability::Reliable, Priority::Data),
};
/// The tracker's stage and errors, every control cycle.
pub const TRACKING: Topic = Topic {
    name: "tracking",
    producer: "tracking",
    payload: "TrackingState",
    initial_slice_len: 0,
    qos: qos(1, 256, Reliability::BestEffort, Priority::Data),
};
/// Node status (planner, tracker, bridge, ...), with reasons.
pub const STATUS: Topic = Topic {
    name: "status",
    producer: "*",
    payload: "Status",
    initial_slice_len: 0,
    qos: qos(8, 256, Reliability::Reliable, Priority::Data),
};
/// Heartbeats of every node.
pub const HEARTBEAT: Topic = Topic {
    name: "heartbeat",
    producer: "*",
    payload: "Heartbeat",
    initial_slice_len: 0,
    qos: qos(0, 256, Reliability::BestEffort, Priority::Data),
};

/// Every topic.
pub const ALL: &[Topic] = &[
    MAP,
    MAP_UPDATE,
    STATE,
    ODOM,
    TRUTH,
    SCAN,
    POSE,
    PARTICLES,
    INITIAL_POSE,
    GOAL,
    TRAJECTORY,
    PLAN_TREE,
    DRIVE,
    TELEOP,
    ESTOP,
    REPLAN,
    MAP_CLEAR,
    TRACKING,
    STATUS,
    HEARTBEAT,
];

/// The topic of a name.
pub fn by_name(name: &str) -> Option<&'static Topic> {
    ALL.iter().find(|t| t.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_keys_readable() {
        for (i, a) in ALL.iter().enumerate() {
            assert!(ALL[i + 1..].iter().all(|b| b.name != a.name), "{} twice", a.name);
            assert_eq!(by_name(a.name), Some(a));
            assert_eq!(a.zenoh_key("rover1"), format!("merlin/rover1/{}", a.name));
            assert_eq!(a.service_name("test-42", "rover1"), format!("test-42/rover1/{}", a.name));
        }
        assert_eq!(DRIVE.qos.priority, Priority::Control, "drive commands never wait behind bulk data");
        assert_eq!(MAP.qos.history, 1, "a late joiner gets the map");
    }
}
