//! One module a command: its options and the few lines that call the library doing the work.
//! The evaluation commands' options live with their code in `merlin-evaluation`, `merlin certs`'
//! in `merlin-launch`.

use std::process::ExitCode;

use merlin_bus::Sub;
use merlin_interfaces::Status;

pub mod convert;
pub mod estop;
pub mod goal;
pub mod initial_pose;
pub mod launch;
pub mod plan;
pub mod recording;
pub mod run;

/// The answer to what a command just sent: the first status stamped at or after `sent_from`
/// (those kept from before, the topic's history, say nothing about it) that `accepted` or
/// `refused` recognises, printed; exit 0 accepted, 2 refused; `None` while none has come.
pub fn answer(
    status: &mut Sub<Status>,
    sent_from: u64,
    accepted: impl Fn(&Status) -> bool,
    refused: impl Fn(&Status) -> bool,
) -> Option<ExitCode> {
    let s = status.drain().0.into_iter().filter(|s| s.header.stamp_ns >= sent_from).find(|s| accepted(s) || refused(s))?;
    println!("{}: {}", s.node, s.reason);
    Some(if refused(&s) { ExitCode::from(2) } else { ExitCode::SUCCESS })
}
