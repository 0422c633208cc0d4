//! Fixed-rate timing for the host and the benchmarks: CLOCK_MONOTONIC (system-wide, so host
//! and agent processes share it), a [`Schedule`] of absolute deadlines that skips past stalls,
//! latency tails from an HdrHistogram ([`Histogram`], [`Tail`]), and the optional real-time
//! settings (SCHED_FIFO, mlockall, CPU affinity).
#![warn(missing_docs)]

use nix::sys::time::TimeSpec;
use nix::time::{clock_gettime, clock_nanosleep, ClockId, ClockNanosleepFlags};
use serde::Serialize;

/// Nanoseconds on CLOCK_MONOTONIC.
pub fn now_ns() -> u64 {
    // CLOCK_MONOTONIC always exists on Linux; the call cannot fail with a valid clock id.
    let ts = clock_gettime(ClockId::CLOCK_MONOTONIC).expect("CLOCK_MONOTONIC is readable");
    ts.tv_sec() as u64 * 1_000_000_000 + ts.tv_nsec() as u64
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (`clock_nanosleep`, TIMER_ABSTIME):
/// no drift accumulates from one period to the next.
pub fn sleep_until(deadline_ns: u64) {
    let ts = TimeSpec::new(
        (deadline_ns / 1_000_000_000) as _,
        (deadline_ns % 1_000_000_000) as _,
    );
    // EINTR (a signal) only shortens the sleep: sleep again to the same absolute deadline.
    while let Err(nix::errno::Errno::EINTR) = clock_nanosleep(
        ClockId::CLOCK_MONOTONIC,
        ClockNanosleepFlags::TIMER_ABSTIME,
        &ts,
    ) {}
}

/// A wake-up later than this many periods is a stall (the VM or the process was paused), not
/// lateness: counted apart, and the schedule moves past it.
pub const STALL_PERIODS: u64 = 10;

/// A fixed-rate schedule: tick k is due at `epoch + k · period` (deadline += period, never
/// `now + period`, so no drift accumulates). A wake-up more than [`STALL_PERIODS`] late moves
/// the epoch past the gap, so that the schedule resumes instead of racing to catch up.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Schedule {
    epoch_ns: u64,
    period_ns: u64,
}

/// What one wake-up of a [`Schedule`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Wake {
    /// The tick's deadline after any stall skip, ns.
    pub deadline_ns: u64,
    /// How late the wake-up was against the deadline it slept to, ns.
    pub lateness_ns: u64,
    /// Whether that lateness was a stall (and the schedule moved).
    pub stalled: bool,
}

impl Schedule {
    /// Tick 0 due at `epoch_ns`, one tick every `period_ns` (> 0).
    pub fn new(epoch_ns: u64, period_ns: u64) -> Self {
        Self {
            epoch_ns,
            period_ns: period_ns.max(1),
        }
    }

    /// The epoch (tick 0's deadline), ns; moves when a stall is skipped.
    pub fn epoch_ns(&self) -> u64 {
        self.epoch_ns
    }

    /// The period, ns.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Tick `k`'s deadline, ns; saturates, since an agent takes `k` and the epoch from its
    /// input (any number from shared memory) and must not overflow on a bad one.
    pub fn deadline(&self, k: u64) -> u64 {
        self.epoch_ns
            .saturating_add(k.saturating_mul(self.period_ns))
    }

    /// Judges a wake-up at `now_ns` for tick `k`: its lateness, and whether it was a stall; a
    /// stall moves the epoch by whole periods past the gap.
    pub fn judge(&mut self, k: u64, now_ns: u64) -> Wake {
        let lateness_ns = now_ns.saturating_sub(self.deadline(k));
        let stalled = lateness_ns > STALL_PERIODS * self.period_ns;
        if stalled {
            self.epoch_ns += lateness_ns / self.period_ns * self.period_ns;
        }
        Wake {
            deadline_ns: self.deadline(k),
            lateness_ns,
            stalled,
        }
    }

    /// Sleeps to tick `k`'s deadline and judges the wake-up.
    pub fn wait(&mut self, k: u64) -> Wake {
        sleep_until(self.deadline(k));
        self.judge(k, now_ns())
    }
}

/// Percentiles of a set of durations, as the reports give them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct Tail {
    /// Samples.
    pub count: u64,
    /// Median, µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// 99.9th percentile, µs.
    pub p999_us: f64,
    /// Largest, µs.
    pub max_us: f64,
}

/// Percentiles of a set of counts (instructions, bytes), as the reports give them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct Spread {
    /// Samples.
    pub count: u64,
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// Largest.
    pub max: u64,
}

/// Durations in ns, 1 ns to 100 s at 3 significant digits: fixed memory, recording never
/// allocates. Values outside the range are clamped to it.
#[derive(Clone, Debug)]
pub struct Histogram(hdrhistogram::Histogram<u64>);

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

impl Histogram {
    /// Largest value kept exactly, ns.
    pub const MAX_NS: u64 = 100_000_000_000;

    /// An empty histogram.
    pub fn new() -> Self {
        Self(
            hdrhistogram::Histogram::new_with_bounds(1, Self::MAX_NS, 3)
                .expect("1 ns .. 100 s at 3 digits are valid bounds"),
        )
    }

    /// Adds one duration.
    #[inline]
    pub fn record(&mut self, ns: u64) {
        self.0.saturating_record(ns.clamp(1, Self::MAX_NS));
    }

    /// Durations recorded.
    pub fn len(&self) -> u64 {
        self.0.len()
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The value at quantile `q` (0..=1), ns (within 0.1 %).
    pub fn quantile(&self, q: f64) -> u64 {
        self.0.value_at_quantile(q)
    }

    /// The largest value, ns (within 0.1 %).
    pub fn max(&self) -> u64 {
        self.0.max()
    }

    /// The recorded values as plain counts (within 0.1 %).
    pub fn spread(&self) -> Spread {
        if self.is_empty() {
            return Spread::default();
        }
        Spread {
            count: self.len(),
            p50: self.quantile(0.5),
            p99: self.quantile(0.99),
            max: self.max(),
        }
    }

    /// The report's percentiles.
    pub fn tail(&self) -> Tail {
        if self.is_empty() {
            return Tail::default();
        }
        let us = |ns: u64| ns as f64 / 1e3;
        Tail {
            count: self.len(),
            p50_us: us(self.quantile(0.5)),
            p99_us: us(self.quantile(0.99)),
            p999_us: us(self.quantile(0.999)),
            max_us: us(self.max()),
        }
    }
}

/// SCHED_FIFO priority of a host's (or a timing harness's) loop with `--rt`.
pub const HOST_PRIORITY: i32 = 80;
/// SCHED_FIFO priority of an agent process with `--rt`: below the host, which feeds it.
pub const AGENT_PRIORITY: i32 = 70;
/// The CPU a host's loop is pinned to with `--rt`.
pub const HOST_CPU: usize = 0;

/// The CPUs online on this machine: not this process's affinity, which a process started by a
/// pinned host inherits.
pub fn online_cpus() -> usize {
    // SAFETY: sysconf reads a system value; no pointers.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    usize::try_from(n).ok().filter(|&n| n > 0).unwrap_or(1)
}

/// The CPU agent `index` (0-based) is pinned to with `--rt` on a machine of `cpus` CPUs: the
/// CPUs after the host's ([`HOST_CPU`]) in turn, or the only one there is.
pub fn agent_cpu(index: usize, cpus: usize) -> usize {
    if cpus <= 1 {
        return 0;
    }
    (HOST_CPU + 1 + index % (cpus - 1)) % cpus
}

/// SCHED_FIFO at `priority` for the calling thread, not inherited by the processes it starts.
fn fifo(priority: i32) -> std::io::Result<()> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // nix has no wrapper for sched_setscheduler.
    // SAFETY: a plain syscall on the calling thread with a valid parameter struct.
    let r = unsafe {
        libc::sched_setscheduler(0, libc::SCHED_FIFO | libc::SCHED_RESET_ON_FORK, &param)
    };
    if r == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Asks for SCHED_FIFO at `priority`, locks memory and pins to `cpu`; says what worked. The
/// policy is not inherited (SCHED_RESET_ON_FORK): a process this one starts runs as an
/// ordinary one, on every CPU it had, until it asks for its own.
pub fn make_realtime(priority: i32, cpu: Option<usize>) -> Vec<String> {
    let mut notes = Vec::new();
    notes.push(match fifo(priority) {
        Ok(()) => format!("SCHED_FIFO priority {priority}: on"),
        Err(e) => format!("SCHED_FIFO: not permitted ({e})"),
    });
    use nix::sys::mman::{mlockall, MlockAllFlags};
    notes.push(
        match mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE) {
            Ok(()) => "mlockall: on".into(),
            Err(e) => format!("mlockall: not permitted ({e})"),
        },
    );
    if let Some(cpu) = cpu {
        let mut set = nix::sched::CpuSet::new();
        let pinned = set
            .set(cpu)
            .and_then(|()| nix::sched::sched_setaffinity(nix::unistd::Pid::from_raw(0), &set));
        notes.push(match pinned {
            Ok(()) => format!("pinned to CPU {cpu}"),
            Err(e) => format!("CPU affinity {cpu}: not permitted ({e})"),
        });
    }
    notes
}

/// A global allocator that counts every allocation of the process (one relaxed atomic add per
/// allocation): the HIL processes report how many their loops made after start-up.
/// `#[global_allocator] static A: timing::CountingAllocator = timing::CountingAllocator;`
pub struct CountingAllocator;

static ALLOCATIONS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

std::thread_local! {
    /// This thread's allocations: a loop's own count, apart from the threads it hands work to
    /// (a recording's encoder). Const-initialised and without a destructor, so reading it never
    /// allocates or registers anything.
    static THIS_THREAD: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

impl CountingAllocator {
    /// Allocations so far in the process (reallocations included), if this is its allocator.
    pub fn count() -> u64 {
        ALLOCATIONS.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// Allocations so far on the calling thread, if this is the process's allocator.
    pub fn this_thread() -> u64 {
        THIS_THREAD.try_with(std::cell::Cell::get).unwrap_or(0)
    }

    fn counted() {
        ALLOCATIONS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        // A thread being torn down has no counter left: its last allocations count only above.
        let _ = THIS_THREAD.try_with(|c| c.set(c.get() + 1));
    }
}

// SAFETY: every call forwards to the system allocator with the caller's contract unchanged.
unsafe impl std::alloc::GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        Self::counted();
        // SAFETY: forwards the caller's layout contract to the system allocator.
        unsafe { std::alloc::System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new_size: usize) -> *mut u8 {
        Self::counted();
        // SAFETY: as for `alloc` and `dealloc`.
        unsafe { std::alloc::System.realloc(ptr, layout, new_size) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The scheduling policy field of a `/proc/…/stat` text (the 41st field; the command name
    /// in parentheses may hold spaces).
    fn policy(stat: &str) -> u32 {
        let after = &stat[stat.rfind(')').expect("stat has the command") + 2..];
        after
            .split(' ')
            .nth(38)
            .expect("41 fields")
            .parse()
            .unwrap()
    }

    #[test]
    fn a_realtime_thread_starts_ordinary_processes() {
        std::thread::spawn(|| {
            if let Err(e) = fifo(1) {
                // Not root, no CAP_SYS_NICE: nothing to inherit.
                eprintln!("skipped: SCHED_FIFO not permitted here ({e})");
                return;
            }
            let own = std::fs::read_to_string("/proc/thread-self/stat").unwrap();
            assert_eq!(policy(&own), libc::SCHED_FIFO as u32, "{own}");
            let child = std::process::Command::new("cat")
                .arg("/proc/self/stat")
                .output()
                .unwrap();
            let stat = String::from_utf8(child.stdout).unwrap();
            assert_eq!(policy(&stat), libc::SCHED_OTHER as u32, "{stat}");
        })
        .join()
        .unwrap();
    }

    #[test]
    fn agents_are_pinned_beside_the_host() {
        assert_eq!(agent_cpu(0, 1), 0);
        assert_eq!(agent_cpu(5, 1), 0);
        assert!((0..6).all(|i| agent_cpu(i, 2) == 1));
        let on4: Vec<usize> = (0..6).map(|i| agent_cpu(i, 4)).collect();
        assert_eq!(on4, [1, 2, 3, 1, 2, 3]);
        assert!(online_cpus() >= 1);
    }

    #[test]
    fn sleeping_to_an_absolute_deadline_never_wakes_early() {
        let start = now_ns();
        for k in 1..=5 {
            let deadline = start + k * 2_000_000;
            sleep_until(deadline);
            assert!(now_ns() >= deadline);
        }
    }

    #[test]
    fn tail_percentiles_are_order_statistics_within_a_tenth_of_a_percent() {
        let mut h = Histogram::new();
        for x in 1..=1000u64 {
            h.record(x * 1000);
        }
        let t = h.tail();
        assert_eq!(t.count, 1000);
        for (got, want) in [(t.p50_us, 500.0), (t.p99_us, 990.0), (t.max_us, 1000.0)] {
            assert!((got - want).abs() <= want * 1e-3, "{got} vs {want}");
        }
        assert_eq!(Histogram::new().tail(), Tail::default());
    }

    #[test]
    fn a_deadline_of_any_tick_is_a_time() {
        let s = Schedule::new(u64::MAX - 10, 1_000_000);
        assert_eq!(s.deadline(0), u64::MAX - 10);
        assert_eq!(s.deadline(u64::MAX), u64::MAX);
    }

    #[test]
    fn a_late_wake_up_is_lateness_and_a_stall_moves_the_schedule() {
        let mut s = Schedule::new(1_000, 100);
        let w = s.judge(2, 1_250);
        assert_eq!((w.lateness_ns, w.stalled, s.epoch_ns()), (50, false, 1_000));
        // 10 periods late is still lateness; more is a stall, skipped in whole periods.
        assert!(!s.judge(3, 1_300 + 1_000).stalled);
        let w = s.judge(3, 1_300 + 1_050);
        assert!(w.stalled);
        assert_eq!(s.epoch_ns(), 1_000 + 1_000);
        assert_eq!(s.deadline(3), 2_300, "tick 3 is now due after the gap");
        assert_eq!(w.deadline_ns, 2_300);
    }
}
