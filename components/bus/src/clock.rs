//! Stamps from another machine's clock, mapped onto this one's. A command's age is its arrival
//! time less its stamp; between machines that difference holds the clocks' offset too, which
//! nobody knows. [`RemoteClock`] takes the smallest difference seen as the offset (the offset plus
//! the fastest delivery), so a message delivered as fast as the fastest one maps to "now", and
//! one that waited in a queue maps to as long ago as it waited: a burst released after a stall
//! stays stale on the robot. A remote clock stepped forwards lowers the offset at once. One
//! stepped backwards makes every stamp look old, and the robot stops; the offset is learnt again
//! only from a stream that shows the step for what it is: for [`RemoteClock::RELEARN_AFTER`], a
//! steady stream (no silence over [`RemoteClock::STEADY_GAP`]) of messages late by the same amount
//! (within [`RemoteClock::SPREAD`]), so that its stamps advance as fast as its arrivals. A burst
//! that waited through a stall arrives faster than it was stamped, so it never passes for one. (A link that delays every message by the same amount for that long
//! cannot be told from a step without a round trip; its delay is then taken for the offset.)

/// The offset between a remote publisher's clock and this one [ns].
#[derive(Debug, Clone, Default)]
pub struct RemoteClock {
    offset_ns: Option<i128>,
    late: Option<LateRun>,
    relearnt_ns: Option<i128>,
}

/// Messages in a row that arrived later than the offset says, by about the same amount.
#[derive(Debug, Clone)]
struct LateRun {
    first_arrival_ns: u64,
    last_arrival_ns: u64,
    count: u32,
    lowest_ns: i128,
    highest_ns: i128,
}

impl RemoteClock {
    /// How late (beyond the offset) a message must be to count towards a clock step [ns]: more
    /// than the bridge's `cmd_timeout` (0.2 s), so that a latency it still takes for fresh moves
    /// nothing.
    pub const LATE: i128 = 250_000_000;
    /// How much the lateness of the messages of one step may differ [ns] (a wireless link's
    /// jitter).
    pub const SPREAD: i128 = 50_000_000;
    /// How long a stream must show a step before the offset is learnt again [ns].
    pub const RELEARN_AFTER: u64 = 1_000_000_000;
    /// The longest silence within such a stream [ns], and the fewest messages in it: a steady
    /// stream, not a few stragglers.
    pub const STEADY_GAP: u64 = 100_000_000;
    /// See [`RemoteClock::STEADY_GAP`].
    pub const STEADY_COUNT: u32 = 10;

    /// The remote stamp `stamp_ns` of a message that arrived at `arrival_ns` (this clock), on
    /// this clock.
    pub fn map(&mut self, stamp_ns: u64, arrival_ns: u64) -> u64 {
        let d = arrival_ns as i128 - stamp_ns as i128;
        let offset = match self.offset_ns {
            Some(o) if d - o > Self::LATE => self.late(o, d, arrival_ns),
            Some(o) => {
                self.late = None;
                o.min(d)
            }
            None => d,
        };
        self.offset_ns = Some(offset);
        (stamp_ns as i128 + offset).clamp(0, u64::MAX as i128) as u64
    }

    /// The step [ns] by which the offset was last learnt again (the remote clock went back by as
    /// much), once, for the caller to report.
    pub fn take_relearnt(&mut self) -> Option<i128> {
        self.relearnt_ns.take()
    }

    /// The offset after a message `d` late with offset `o`: `o` until the run of late ones shows
    /// a clock step.
    fn late(&mut self, o: i128, d: i128, arrival_ns: u64) -> i128 {
        let run = match self.late.take() {
            Some(r)
                if d.max(r.highest_ns) - d.min(r.lowest_ns) <= Self::SPREAD
                    && arrival_ns.saturating_sub(r.last_arrival_ns) <= Self::STEADY_GAP =>
            {
                r
            }
            _ => LateRun { first_arrival_ns: arrival_ns, last_arrival_ns: arrival_ns, count: 0, lowest_ns: d, highest_ns: d },
        };
        let run = LateRun {
            last_arrival_ns: arrival_ns,
            count: run.count + 1,
            lowest_ns: run.lowest_ns.min(d),
            highest_ns: run.highest_ns.max(d),
            ..run
        };
        // lateness within the spread all along: the stamps advanced with the arrivals, a
        // stream and not a burst
        if arrival_ns.saturating_sub(run.first_arrival_ns) >= Self::RELEARN_AFTER && run.count >= Self::STEADY_COUNT {
            self.relearnt_ns = Some(run.lowest_ns - o);
            return run.lowest_ns;
        }
        self.late = Some(run);
        o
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

    /// `n` commands every 20 ms from `remote`, arriving 2 ms after they were sent at `here`; the
    /// largest age on this clock of them.
    fn stream(c: &mut RemoteClock, remote: u64, here: u64, n: u64) -> u64 {
        (0..n).map(|i| here + i * 20 * MS + 2 * MS - c.map(remote + i * 20 * MS, here + i * 20 * MS + 2 * MS)).max().unwrap()
    }

    #[test]
    fn a_remote_clock_stepped_back_is_learnt_again_from_a_steady_stream_and_a_burst_never_is() {
        let mut c = RemoteClock::default();
        let (remote, here) = (1_000_000 * MS, 1_005_000 * MS);
        assert!(stream(&mut c, remote, here, 50) <= MS);
        // the laptop's clock steps back 3 s (NTP): its commands look 3 s old, and the bridge drops
        // them, until a second of them shows a steady stream late by the same amount
        let after = here + 1_100 * MS;
        let ages: Vec<u64> = (0..100)
            .map(|i| after + i * 20 * MS + 2 * MS - c.map(remote - 1_900 * MS + i * 20 * MS, after + i * 20 * MS + 2 * MS))
            .collect();
        assert!(ages[..50].iter().all(|&a| a > 2_900 * MS), "old for the first second");
        assert!(ages[51..].iter().all(|&a| a <= MS), "learnt again after it: {:?}", &ages[48..53]);
        assert_eq!(c.take_relearnt().map(|s| s / MS as i128), Some(3_000), "the step, once");
        assert_eq!(c.take_relearnt(), None);

        // after a steady stream, commands (stamp, arrival) that must all stay at least 0.99 s old,
        // the offset never learnt again
        let stays_old = |what: &str, commands: &mut dyn Iterator<Item = (u64, u64)>| {
            let mut c = RemoteClock::default();
            stream(&mut c, remote, here, 50);
            for (i, (stamp, at)) in commands.enumerate() {
                assert!(at - c.map(stamp, at) >= 990 * MS, "command {i} of {what} stays old");
            }
            assert_eq!(c.take_relearnt(), None, "{what}");
        };
        // a burst of 10,000 commands stamped over the second of a stall, delivered in 10 ms
        stays_old("the burst", &mut (0..10_000u64).map(|i| (remote + 1_000 * MS + i * MS / 10, here + 3_000 * MS + i * MS / 1_000)));
        // a stall's burst that drains slowly, faster than stamped: 3 s of stamps over 1.5 s
        stays_old("the slow burst", &mut (0..150u64).map(|i| (remote + 1_000 * MS + i * 20 * MS, here + 4_000 * MS + i * 10 * MS)));
        // a few stragglers late by the same amount, a second apart
        stays_old("the stragglers", &mut (0..5u64).map(|i| (remote + 2_000 * MS + i * 1_000 * MS, here + 3_000 * MS + i * 1_000 * MS)));
    }
}
