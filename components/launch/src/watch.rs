//! What a supervising command does with the supervisor's events: print them with the time since
//! start, and tell the graph (status messages of its own node); and the Ctrl-C flag that ends it.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use merlin_bus::Node;
use merlin_interfaces::{Level, SupervisorStatus};

use crate::supervisor::Event;

/// Installs the Ctrl-C handler once (the one every merlin process has); the flag it sets.
pub fn stop_flag() -> Arc<AtomicBool> {
    merlin_bus::node::stop_flag()
}

/// Whether Ctrl-C was pressed (after [`stop_flag`] installed the handler).
pub fn stopped() -> bool {
    stop_flag().load(Ordering::SeqCst)
}

/// Prints the supervisor's events on stderr, stamped with the seconds since `t0`.
pub fn print_events(events: &[Event], t0: Instant) {
    for e in events {
        let t = t0.elapsed().as_secs_f64();
        match e {
            Event::Started { node, pid, restarts: 0 } => eprintln!("[{t:7.2} s] {node}: started (pid {pid})"),
            Event::Started { node, pid, restarts } => eprintln!("[{t:7.2} s] {node}: restarted (pid {pid}, restart {restarts})"),
            Event::Exited { node, status, restarting } => {
                eprintln!("[{t:7.2} s] {node}: {status}{}", if *restarting { "; restarting" } else { "" })
            }
            Event::Hung { node, pid, silent_s } => {
                eprintln!("[{t:7.2} s] {node}: HUNG: no heartbeat from pid {pid} for {silent_s:.2} s; killing it")
            }
            Event::Stalled { seconds } => {
                eprintln!("[{t:7.2} s] supervisor: did not run for {seconds:.2} s; the hang checks start again")
            }
        }
    }
}

/// Tells the graph what the supervisor saw (status of node `watcher`): a hang, a node that
/// exited and is restarted or given up ([`SupervisorStatus`]).
pub fn announce(watcher: &mut Node, events: &[Event]) {
    for e in events {
        match e {
            Event::Hung { node, pid, silent_s } => watcher.status_always(
                Level::Error,
                SupervisorStatus::Hung,
                &format!("node {node} hung: no heartbeat from pid {pid} for {silent_s:.2} s; killed, restarted by its policy"),
            ),
            Event::Exited { node, status, restarting: true } => {
                watcher.status_always(Level::Warn, SupervisorStatus::Restarting, &format!("node {node}: {status}; restarting"))
            }
            Event::Exited { node, status, restarting: false } => {
                watcher.status_always(Level::Error, SupervisorStatus::GivenUp, &format!("node {node}: {status}; not restarted"))
            }
            Event::Stalled { seconds } => watcher.status_always(
                Level::Warn,
                SupervisorStatus::Stalled,
                &format!("the supervisor did not run for {seconds:.2} s; the hang checks start again"),
            ),
            Event::Started { .. } => {}
        }
    }
}
