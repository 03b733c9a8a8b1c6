//! merlin's bus: publish and subscribe by [`Topic`], with the message types of
//! `merlin-interfaces`, over the transport the configuration picks.
//!
//! - [`local`]: iceoryx2 shared memory for processes on one machine. Nothing is serialised: a
//!   subscriber reads the publisher's sample in place.
//! - [`remote`]: Zenoh for anything on another machine (peer or client mode, explicit endpoints,
//!   multicast scouting off), messages encoded as CBOR under readable keys
//!   (`merlin/<robot_id>/<topic>`).
//! - [`Bus`]: one API over both, so a node moves to another machine by configuration alone.
//! - [`node`]: what every merlin process shares: its command-line options, clock, stop signal,
//!   heartbeat and status.
//!
//! [`SERIALIZED_BYTES`] counts every byte any merlin transport serialises in this process; the
//! local path never adds to it. [`COPIED_BYTES`] counts every byte the local path copies (a
//! message written from the caller's memory into shared memory, or read out of it into an owned
//! one); the in-place paths (a loan written in place, a view read in place) never add to it. The
//! zero-copy test checks both. [`gaps`] makes losses on reliable topics visible.

#![warn(missing_docs)]

pub mod any;
pub mod bus;
pub mod clock;
pub mod gaps;
pub mod local;
pub mod message;
pub mod node;
pub mod remote;

use std::fmt::Debug;
use std::sync::atomic::{AtomicU64, Ordering};

pub use bus::{Bus, Pub, Sub};
pub use clock::RemoteClock;
pub use local::LocalBus;
pub use merlin_interfaces::Topic;
pub use message::Message;
pub use node::{Node, NodeArgs};
pub use remote::{ZenohBus, ZenohOptions};

/// Bytes serialised by merlin's transports in this process (the network encoder adds to it; the
/// local shared-memory path never does).
pub static SERIALIZED_BYTES: AtomicU64 = AtomicU64::new(0);

/// The current value of [`SERIALIZED_BYTES`].
pub fn serialized_bytes() -> u64 {
    SERIALIZED_BYTES.load(Ordering::Relaxed)
}

/// Bytes the local (shared-memory) path copied in this process: publishing from the caller's
/// memory, receiving into an owned message. Loans written in place and views read in place
/// add nothing.
pub static COPIED_BYTES: AtomicU64 = AtomicU64::new(0);

/// The current value of [`COPIED_BYTES`].
pub fn copied_bytes() -> u64 {
    COPIED_BYTES.load(Ordering::Relaxed)
}

pub(crate) fn copied(bytes: usize) {
    COPIED_BYTES.fetch_add(bytes as u64, Ordering::Relaxed);
}

/// A bus failure, naming the topic (or key) and what was being done.
#[derive(Debug, thiserror::Error)]
#[error("topic {topic}: {what}: {detail}")]
pub struct BusError {
    /// The topic or key.
    pub topic: String,
    /// What was being done.
    pub what: &'static str,
    /// The transport's words.
    pub detail: String,
}

pub(crate) fn err(topic: &Topic, what: &'static str, e: impl Debug) -> BusError {
    BusError { topic: topic.name.to_string(), what, detail: format!("{e:?}") }
}

pub(crate) fn err_key(key: &str, what: &'static str, e: impl std::fmt::Display) -> BusError {
    BusError { topic: key.to_string(), what, detail: e.to_string() }
}
