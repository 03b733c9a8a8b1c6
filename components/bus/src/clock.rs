//! Stamps from another machine's clock, mapped onto this one's. A command's age is its arrival
//! time less its stamp; between machines that difference holds the clocks' offset too, which
//! nobody knows. [`RemoteClock`] takes the smallest difference seen as the offset (the offset plus
//! the fastest delivery), so a message delivered as fast as the fastest one maps to "now", and
//! one that waited in a queue maps to as long ago as it waited: a burst released after a stall
//! stays stale on the robot. A remote clock stepped backwards makes its stamps look old (its
//! commands are then dropped: the robot stops); one stepped forwards lowers the offset at once.

/// The offset between a remote publisher's clock and this one [ns].
#[derive(Debug, Clone, Default)]
pub struct RemoteClock {
    offset_ns: Option<i128>,
}

impl RemoteClock {
    /// The remote stamp `stamp_ns` of a message that arrived at `arrival_ns` (this clock), on
    /// this clock.
    pub fn map(&mut self, stamp_ns: u64, arrival_ns: u64) -> u64 {
        let d = arrival_ns as i128 - stamp_ns as i128;
        let offset = self.offset_ns.map_or(d, |o| o.min(d));
        self.offset_ns = Some(offset);
        (stamp_ns as i128 + offset).clamp(0, u64::MAX as i128) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_queued_burst_stays_as_old_as_it_waited() {
        // the laptop's clock is 5 s behind; commands every 20 ms arrive 2-3 ms after they are sent
        let mut c = RemoteClock::default();
        let (remote, here) = (1_000_000 * MS, 1_005_000 * MS);
        for i in 0..50 {
            let mapped = c.map(remote + i * 20 * MS, here + i * 20 * MS + 2 * MS + (i % 2) * MS);
            assert!(here + i * 20 * MS + 3 * MS - mapped <= MS + 1, "fresh ones map to their arrival, within the jitter");
        }
        // then the link stalls for 1 s, and 50 commands sent during it arrive at once
        let arrival = here + 2_000 * MS;
        let oldest = c.map(remote + 1_000 * MS, arrival);
        assert!((arrival - oldest) as f64 >= 0.99e9, "the first of the burst waited a second: {} ms", (arrival - oldest) / MS);
    }
}
