//! The message and topic contract of merlin's process graph.
//!
//! Every message is `#[repr(C)]` and iceoryx2 [`ZeroCopySend`](iceoryx2::prelude::ZeroCopySend):
//! on one machine, processes exchange them in shared memory without serialising. Variable-size
//! data (occupancy grid, trajectory, range scan) travels as an iceoryx2 slice of fixed-size
//! elements with a fixed-size user header ([`GridHeader`] + `[i8]`, [`TrajectoryHeader`] +
//! [`TrajectoryPoint`], [`ScanHeader`] + `[f32]`). The same types are serde-serialisable for the
//! network (Zenoh) and for recordings; the owned forms [`Grid`], [`Trajectory`] and [`Scan`] pair
//! a header with its elements there.
//!
//! Units are SI, axes REP-103, frames REP-105 (`map`, `odom`, `base_link`); every message carries
//! a [`Header`] with a stamp in nanoseconds, a sequence number and its frame. [`topics`] names each
//! topic once: its iceoryx2 service, its Zenoh key (`merlin/<robot_id>/<topic>`) and its QoS.

#![warn(missing_docs)]

pub mod fuzz;
pub mod messages;
pub mod schema;
pub mod status;
pub mod topics;
pub mod validate;

pub use messages::*;
pub use status::{
    BridgeStatus, BusStatus, GatewayStatus, LocalisationStatus, MappingStatus, PlanningStatus, RecorderStatus, Report, Ros2Status,
    RoverStatus, StatusCode, SupervisorStatus, TrackingStatus, VizStatus,
};
pub use topics::{Priority, Qos, Reliability, Topic, check_robot_id, robot_id_arg};
pub use validate::Invalid;
