//! Gaps in the sequence numbers: every publisher numbers its messages +1 each, so a message lost
//! anywhere between it and the recorder shows as a jump.

use std::collections::BTreeMap;

/// A jump in one publisher's sequence numbers.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Gap {
    /// The topic.
    pub topic: String,
    /// The publisher (the node's name on status and heartbeat topics; the topic otherwise).
    pub publisher: String,
    /// The last sequence number seen before the gap.
    pub after: u64,
    /// Messages missing.
    pub missing: u64,
}

/// Follows the sequence numbers of every publisher.
#[derive(Debug, Default)]
pub struct GapTracker {
    last: BTreeMap<(String, String), u64>,
    /// Messages missing, in all.
    pub missing: u64,
    /// Times a publisher started over (a lower number than before: a restarted process).
    pub restarts: u64,
}

impl GapTracker {
    /// Notes message `seq` of `publisher` on `topic`; a gap if numbers were skipped.
    pub fn see(&mut self, topic: &str, publisher: &str, seq: u64) -> Option<Gap> {
        let key = (topic.to_string(), publisher.to_string());
        let gap = match self.last.get(&key) {
            Some(&last) if seq > last + 1 => {
                Some(Gap { topic: key.0.clone(), publisher: key.1.clone(), after: last, missing: seq - last - 1 })
            }
            Some(&last) if seq <= last => {
                self.restarts += 1;
                None
            }
            _ => None,
        };
        if let Some(g) = &gap {
            self.missing += g.missing;
        }
        self.last.insert(key, seq);
        gap
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_and_restarts() {
        let mut t = GapTracker::default();
        assert_eq!(t.see("state", "state", 5), None, "the first message sets the start");
        assert_eq!(t.see("state", "state", 6), None);
        assert_eq!(t.see("state", "state", 9), Some(Gap { topic: "state".into(), publisher: "state".into(), after: 6, missing: 2 }));
        assert_eq!(t.see("status", "planning", 1), None, "publishers apart");
        assert_eq!(t.see("state", "state", 1), None, "a restart is not a gap");
        assert_eq!((t.missing, t.restarts), (2, 1));
    }
}
