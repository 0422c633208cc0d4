//! Timing of short calls: the TSC (invariant on this machine) read with fences, calibrated to
//! ns against the monotonic clock; tails in the project's one histogram
//! ([`timing::Histogram`]); stalls counted apart.

use serde::Serialize;
use std::time::Instant;

/// Reads a fenced timestamp counter (x86_64), or the monotonic clock in ns elsewhere.
#[inline(always)]
pub fn stamp() -> u64 {
    #[cfg(target_arch = "x86_64")]
    {
        // SAFETY: lfence and rdtsc have no memory effects; the fences keep the read in order
        // with the timed code.
        unsafe {
            core::arch::x86_64::_mm_lfence();
            let t = core::arch::x86_64::_rdtsc();
            core::arch::x86_64::_mm_lfence();
            t
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        timing::now_ns()
    }
}

/// Stamps per ns, measured over `ms` milliseconds.
pub fn calibrate(ms: u64) -> f64 {
    let (t0, s0) = (Instant::now(), stamp());
    while t0.elapsed().as_millis() < u128::from(ms) {}
    let (dt, ds) = (t0.elapsed().as_nanos() as f64, (stamp() - s0) as f64);
    ds / dt
}

/// Percentiles of the calls that were not stalls, and the stalls.
#[derive(Clone, Debug, Default, Serialize, serde::Deserialize)]
pub struct TailReport {
    /// Calls timed.
    pub calls: u64,
    /// Calls in the histogram (not stalls).
    pub counted: u64,
    /// Median, ns.
    pub p50_ns: f64,
    /// 90th percentile, ns.
    pub p90_ns: f64,
    /// 99th percentile, ns.
    pub p99_ns: f64,
    /// 99.9th percentile, ns.
    pub p999_ns: f64,
    /// 99.99th percentile, ns.
    pub p9999_ns: f64,
    /// Largest counted call, ns.
    pub max_ns: f64,
    /// Calls longer than the stall threshold (the thread was descheduled or the VM paused).
    pub stalled_calls: u64,
    /// Gaps between consecutive calls longer than the threshold (a pause outside a call).
    pub clock_gaps: u64,
    /// The longest stall or gap, ns.
    pub longest_stall_ns: f64,
    /// The stall threshold, ns.
    pub stall_threshold_ns: f64,
    /// Cost of an empty timed region (timer overhead, included above), ns, median.
    pub timer_overhead_ns: f64,
}

/// Records call durations; calls or gaps above `threshold_ns` are stalls, counted apart.
pub struct Recorder {
    hist: timing::Histogram,
    per_ns: f64,
    threshold: u64,
    report: TailReport,
    last_end: Option<u64>,
}

impl Recorder {
    /// A recorder with `per_ns` stamps per ns and a stall threshold in ns.
    pub fn new(per_ns: f64, threshold_ns: f64) -> Self {
        Self {
            hist: timing::Histogram::new(),
            per_ns,
            threshold: (threshold_ns * per_ns) as u64,
            report: TailReport {
                stall_threshold_ns: threshold_ns,
                ..TailReport::default()
            },
            last_end: None,
        }
    }

    /// Adds one call timed from `start` to `end` (stamps).
    #[inline]
    pub fn add(&mut self, start: u64, end: u64) {
        let d = end.saturating_sub(start);
        self.report.calls += 1;
        if let Some(prev) = self.last_end {
            let gap = start.saturating_sub(prev);
            if gap > self.threshold {
                self.report.clock_gaps += 1;
                self.report.longest_stall_ns =
                    self.report.longest_stall_ns.max(gap as f64 / self.per_ns);
            }
        }
        self.last_end = Some(end);
        if d > self.threshold {
            self.report.stalled_calls += 1;
            self.report.longest_stall_ns = self.report.longest_stall_ns.max(d as f64 / self.per_ns);
        } else {
            let ns = ((d as f64 / self.per_ns).round() as u64).max(1);
            self.hist.record(ns);
        }
    }

    /// The report, with the timer overhead measured separately.
    pub fn finish(mut self, timer_overhead_ns: f64) -> TailReport {
        let h = &self.hist;
        let r = &mut self.report;
        r.counted = h.len();
        r.p50_ns = h.quantile(0.5) as f64;
        r.p90_ns = h.quantile(0.9) as f64;
        r.p99_ns = h.quantile(0.99) as f64;
        r.p999_ns = h.quantile(0.999) as f64;
        r.p9999_ns = h.quantile(0.9999) as f64;
        r.max_ns = h.max() as f64;
        r.timer_overhead_ns = timer_overhead_ns;
        self.report
    }
}

/// Median cost of an empty timed region, ns.
pub fn timer_overhead(per_ns: f64) -> f64 {
    let mut h = timing::Histogram::new();
    for _ in 0..100_000 {
        let a = stamp();
        let b = stamp();
        h.record(b - a);
    }
    h.quantile(0.5) as f64 / per_ns
}

impl TailReport {
    /// One table row.
    pub fn row(&self, name: &str) -> String {
        format!(
            "| {name} | {} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {} + {} gaps (longest {:.1} ms) |",
            self.calls,
            self.p50_ns,
            self.p90_ns,
            self.p99_ns,
            self.p999_ns,
            self.p9999_ns,
            self.max_ns,
            self.stalled_calls,
            self.clock_gaps,
            self.longest_stall_ns / 1e6
        )
    }

    /// The table header matching [`TailReport::row`].
    pub fn header() -> &'static str {
        "| what | calls | p50 ns | p90 ns | p99 ns | p99.9 ns | p99.99 ns | max ns | stalls |\n|---|---|---|---|---|---|---|---|---|"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stalls_and_gaps_are_counted_apart_from_the_histogram() {
        let mut r = Recorder::new(1.0, 1000.0);
        r.add(0, 100);
        r.add(200, 300);
        r.add(400, 5000); // a stalled call
        r.add(100_000, 100_050); // after a gap
        let t = r.finish(0.0);
        assert_eq!(
            (t.calls, t.counted, t.stalled_calls, t.clock_gaps),
            (4, 3, 1, 1)
        );
        assert_eq!(t.max_ns, 100.0);
        assert_eq!(t.longest_stall_ns, 95_000.0);
    }
}
