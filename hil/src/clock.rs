//! The host's clock as an agent on another machine sees it: pure arithmetic on the inputs'
//! send times, no shared memory, so it is tested on its own.

/// The smallest (agent's clock − host's send time) taken for two clocks: below it the two are
/// taken for one clock and the difference for the latency (between processes of one machine or
/// its namespaces it is µs; two machines' monotonic clocks differ by their boot times).
pub const SAME_CLOCK: std::time::Duration = std::time::Duration::from_millis(10);

/// The host's clock as an agent on topics sees it: the least (the agent's clock − an input's
/// send time) over the inputs so far puts the host's clock in the agent's, up to the fastest
/// input's latency; an offset under [`SAME_CLOCK`] is taken for that latency on one clock.
#[derive(Clone, Copy, Debug, Default)]
pub struct HostClock {
    least: Option<i64>,
}

impl HostClock {
    /// An input sent at `sent_ns` (host's clock) arrived at `now_ns` (this clock).
    pub fn observe(&mut self, now_ns: u64, sent_ns: u64) {
        let d = (i128::from(now_ns) - i128::from(sent_ns))
            .clamp(i128::from(i64::MIN), i128::from(i64::MAX)) as i64;
        self.least = Some(self.least.map_or(d, |o| o.min(d)));
    }

    fn offset(&self) -> i64 {
        self.least
            .filter(|o| o.unsigned_abs() >= SAME_CLOCK.as_nanos() as u64)
            .unwrap_or(0)
    }

    /// A time of the host's clock (an input's `epoch_ns`) in this one's.
    pub fn local(&self, host_ns: u64) -> u64 {
        (i128::from(host_ns) + i128::from(self.offset())).clamp(0, i128::from(u64::MAX)) as u64
    }

    /// A time of this clock in the host's (an output's `sent_ns`).
    pub fn host(&self, local_ns: u64) -> u64 {
        (i128::from(local_ns) - i128::from(self.offset())).clamp(0, i128::from(u64::MAX)) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One clock (namespaces): no shift, the least difference being the latency. Two clocks
    /// (another boot, earlier or later): the host's times shift by the least difference, and
    /// back; nothing overflows at the ends of the range.
    #[test]
    fn the_host_clock_is_shifted_only_when_it_is_another_clock() {
        let mut one = HostClock::default();
        one.observe(1_000_400_000, 1_000_000_000);
        one.observe(2_000_300_000, 2_000_000_000);
        assert_eq!(one.local(5_000), 5_000, "300 µs is a latency, not a clock");
        let mut later = HostClock::default();
        for (sent, lat) in [(7_000_000_000u64, 900_000u64), (8_000_000_000, 350_000)] {
            later.observe(sent + 3_600_000_000_000 + lat, sent);
        }
        let offset = 3_600_000_000_000 + 350_000;
        assert_eq!(later.local(9_000_000_000), 9_000_000_000 + offset);
        assert_eq!(later.host(later.local(9_000_000_000)), 9_000_000_000);
        let mut earlier = HostClock::default();
        earlier.observe(5, u64::MAX);
        assert_eq!(earlier.local(1_000), 0, "clamped at the clock's start");
        assert_eq!(earlier.host(u64::MAX), u64::MAX, "clamped at its end");
    }
}
