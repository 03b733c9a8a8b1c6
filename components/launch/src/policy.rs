//! What the supervisor does with a node whose process ended: restart it (after how long), give
//! it up, or leave it ended. Pure, so that every policy is tested without processes; the
//! supervisor ([`crate::supervisor`]) applies it.
//!
//! - `never`: left ended; `on-failure`: restarted when it failed (a non-zero exit, a signal, a
//!   kill for a hang); `always`: restarted whenever it ended.
//! - The delay doubles per restart from `backoff`, at most [`MAX_BACKOFF`].
//! - After `max_restarts` restarts the node is given up, unless its last process had run for
//!   `stable_after` seconds: a node that crashes once a day is not given up in a week; the count
//!   starts again.

use crate::graph::{NodeSpec, Restart};

/// The longest restart delay [s].
pub const MAX_BACKOFF: f64 = 8.0;

/// The decision for a node whose process ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AfterExit {
    /// Start it again after `delay` seconds; it will be restart number `restart`.
    Restart {
        /// Seconds to wait.
        delay: f64,
        /// The restart's number (1 for the first since the node was stable).
        restart: u32,
    },
    /// Out of restarts: the graph has lost it.
    GiveUp,
    /// Its policy does not restart it.
    Done,
}

/// The decision for node `spec` whose process ran `ran` seconds and ended (`failed`: not with
/// exit status 0), after `restarts` restarts so far.
pub fn after_exit(spec: &NodeSpec, restarts: u32, failed: bool, ran: f64) -> AfterExit {
    let wanted = match spec.restart {
        Restart::Never => false,
        Restart::OnFailure => failed,
        Restart::Always => true,
    };
    if !wanted {
        return AfterExit::Done;
    }
    let restarts = if ran >= spec.stable_after { 0 } else { restarts };
    if restarts >= spec.max_restarts {
        return AfterExit::GiveUp;
    }
    AfterExit::Restart { delay: (spec.backoff * 2f64.powi(restarts as i32)).min(MAX_BACKOFF), restart: restarts + 1 }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(restart: Restart) -> NodeSpec {
        NodeSpec { backoff: 0.5, max_restarts: 3, stable_after: 30.0, ..NodeSpec::new("n", "b", Vec::new(), restart) }
    }

    #[test]
    fn each_policy_restarts_what_it_should() {
        let r1 = AfterExit::Restart { delay: 0.5, restart: 1 };
        for (policy, clean, failed) in
            [(Restart::Never, AfterExit::Done, AfterExit::Done), (Restart::OnFailure, AfterExit::Done, r1), (Restart::Always, r1, r1)]
        {
            assert_eq!(after_exit(&spec(policy), 0, false, 1.0), clean, "{policy:?}, exit 0");
            assert_eq!(after_exit(&spec(policy), 0, true, 1.0), failed, "{policy:?}, failed");
        }
    }

    #[test]
    fn the_delay_doubles_up_to_its_limit_then_the_node_is_given_up() {
        let mut s = spec(Restart::Always);
        s.max_restarts = 6;
        let delays: Vec<AfterExit> = (0..7).map(|n| after_exit(&s, n, true, 1.0)).collect();
        let expected =
            [0.5, 1.0, 2.0, 4.0, 8.0, 8.0].iter().enumerate().map(|(i, &delay)| AfterExit::Restart { delay, restart: i as u32 + 1 });
        assert_eq!(delays[..6], expected.collect::<Vec<_>>()[..]);
        assert_eq!(delays[6], AfterExit::GiveUp);
    }

    #[test]
    fn a_node_that_ran_stably_starts_its_count_again() {
        let s = spec(Restart::OnFailure);
        assert_eq!(after_exit(&s, 3, true, 29.9), AfterExit::GiveUp, "out of restarts, crashing soon after each start");
        assert_eq!(after_exit(&s, 3, true, 30.0), AfterExit::Restart { delay: 0.5, restart: 1 }, "it ran 30 s: a new count");
    }
}
