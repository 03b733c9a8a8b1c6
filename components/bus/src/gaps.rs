//! Losses on the local bus made visible. iceoryx2 overwrites a subscriber's oldest sample when
//! its buffer is full, so on a reliable topic (map, goal, trajectory, e-stop, ...) a burst larger
//! than the buffer would lose messages without a word. Every message carries a sequence number per
//! publisher (+1 each, [`crate::node::Stamper`]); [`Gaps`] follows it per publisher (iceoryx2's
//! publisher id) and counts what went missing, so each loss is reported as a status naming the
//! topic. What was lost is superseded: merlin's reliable topics carry whole states (a map, a goal,
//! a trajectory, the e-stop's state), the newest of which is read, and the tracker repeats its
//! replan requests until answered.

use std::collections::HashMap;

/// Sequence numbers seen per publisher, and the losses not yet reported.
#[derive(Debug, Clone, Default)]
pub struct Gaps {
    last: HashMap<u128, u64>,
    lost: u64,
    unsaid: u64,
    missing: Option<(u64, u64)>,
}

impl Gaps {
    /// A message with sequence number `seq` from publisher `publisher`. A number that does not
    /// rise (a publisher that counts afresh) starts its count again; one that skips counts the
    /// skipped as lost.
    pub fn see(&mut self, publisher: u128, seq: u64) {
        if let Some(&last) = self.last.get(&publisher)
            && seq > last + 1
        {
            let n = seq - last - 1;
            self.lost += n;
            self.unsaid += n;
            let (first, _) = self.missing.unwrap_or((last + 1, 0));
            self.missing = Some((first, seq - 1));
        }
        self.last.insert(publisher, seq);
    }

    /// Messages lost so far.
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// What to say about the losses since the last report, if any.
    pub fn report(&mut self, buffer: usize) -> Option<String> {
        if self.unsaid == 0 {
            return None;
        }
        let (first, last) = self.missing.take().unwrap_or_default();
        let said = format!(
            "{} message(s) lost (sequence numbers {first}..={last} of a publisher; {} in all): the subscriber's buffer of {buffer} overflowed; the newest was read",
            self.unsaid, self.lost
        );
        self.unsaid = 0;
        Some(said)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_counted_per_publisher_and_said_once() {
        let mut g = Gaps::default();
        for seq in [1, 2, 3] {
            g.see(7, seq);
        }
        g.see(9, 40); // another publisher, first seen mid-stream: no loss
        assert_eq!((g.lost(), g.report(4)), (0, None));
        g.see(7, 10);
        g.see(9, 41);
        g.see(7, 12);
        assert_eq!(g.lost(), 7);
        let said = g.report(4).unwrap();
        assert!(said.starts_with("7 message(s) lost (sequence numbers 4..=11"), "{said}");
        assert_eq!(g.report(4), None, "said once");
        g.see(7, 1); // the publisher counts afresh (restarted): no loss
        g.see(7, 2);
        assert_eq!(g.lost(), 7);
    }
}
