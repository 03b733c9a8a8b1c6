//! merlin's process graph at run time: the graph file ([`graph`]), the supervisor that starts,
//! watches and restarts its processes ([`supervisor`]) by their policies ([`policy`]), one graph
//! per prefix ([`lock`]), what it tells the graph and the terminal
//! ([`watch`]), fault injection with its measuring ([`faults`], [`procfs`]), and the test
//! certificates and Zenoh configurations for TLS with access control (`merlin certs`, [`certs`],
//! their rules [`access`]), and a fleet's Zenoh router (`merlin router`, [`router`], its log of
//! refusals [`refusals`]).
//!
//! The command-line program (`merlin`) only parses and calls in here; the integration tests use
//! [`procfs`] to check that a killed process left no shared memory behind.

#![warn(missing_docs)]

pub mod access;
pub mod certs;
pub mod faults;
pub mod graph;
pub mod lock;
pub mod policy;
pub mod procfs;
pub mod refusals;
pub mod router;
pub mod supervisor;
pub mod watch;
pub mod wiring;

pub use graph::{Graph, GraphSettings, NodeSpec, Restart};
pub use supervisor::{Event, Supervisor};
