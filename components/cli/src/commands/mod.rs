//! One module a command: its options and the few lines that call the library doing the work.
//! The evaluation commands' options live with their code in `merlin-evaluation`, `merlin certs`'
//! in `merlin-launch`.

pub mod estop;
pub mod goal;
pub mod initial_pose;
pub mod launch;
pub mod plan;
pub mod recording;
pub mod run;
