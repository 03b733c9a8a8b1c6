//! Recording and replay of merlin's bus.
//!
//! - [`file`]: the MCAP file: one channel per topic, messages as JSON with a JSON Schema per
//!   topic (both well-known MCAP encodings, so Foxglove or `mcap cat` decode them without
//!   plugins), the header's sequence number as the MCAP sequence, the receive time as log time,
//!   the message stamp as publish time, and a `merlin` metadata record (configuration, git
//!   commit, robot id).
//! - [`gaps`]: sequence numbers per publisher, so a lost message is reported, never hidden.
//! - [`record`]: the recording loop over every topic of a [`merlin_bus::Bus`].
//! - [`replay`]: republishing a recording at its recorded timing (or faster), leaving out what
//!   the nodes being replaced would publish.

#![warn(missing_docs)]

pub mod cli;
pub mod file;
pub mod gaps;
pub mod record;
pub mod replay;

/// The git commit this build came from (`-dirty` when the work tree had changes).
pub const GIT_COMMIT: &str = env!("MERLIN_GIT_COMMIT");
