//! CLOCK_MONOTONIC (system-wide, so host and agents share it), sleeps to absolute deadlines,
//! and the optional real-time settings (SCHED_FIFO, mlockall, CPU affinity).

/// Nanoseconds on CLOCK_MONOTONIC.
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (`clock_nanosleep`, TIMER_ABSTIME):
/// no drift accumulates from one period to the next.
pub fn sleep_until(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            return;
        }
    }
}

/// Asks for SCHED_FIFO at `priority`, locks memory and pins to `cpu`; says what worked.
pub fn make_realtime(priority: i32, cpu: Option<usize>) -> Vec<String> {
    let mut notes = Vec::new();
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: plain syscalls on the calling process with valid arguments.
    let fifo = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    notes.push(if fifo == 0 {
        format!("SCHED_FIFO priority {priority}: on")
    } else {
        format!(
            "SCHED_FIFO: not permitted ({})",
            std::io::Error::last_os_error()
        )
    });
    // SAFETY: as above.
    let lock = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    notes.push(if lock == 0 {
        "mlockall: on".into()
    } else {
        format!(
            "mlockall: not permitted ({})",
            std::io::Error::last_os_error()
        )
    });
    if let Some(cpu) = cpu {
        // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET stays within it for cpu < 1024.
        let pinned = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu % libc::CPU_SETSIZE as usize, &mut set);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        notes.push(if pinned == 0 {
            format!("pinned to CPU {cpu}")
        } else {
            format!(
                "CPU affinity {cpu}: not permitted ({})",
                std::io::Error::last_os_error()
            )
        });
    }
    notes
}

/// Percentiles of a set of durations (ns), as reported in `summary.json`.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Tail {
    /// Samples.
    pub count: usize,
    /// Median, µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// 99.9th percentile, µs.
    pub p999_us: f64,
    /// Largest, µs.
    pub max_us: f64,
}

impl Tail {
    /// The percentiles of `ns` (sorted in place).
    pub fn of(ns: &mut [u64]) -> Self {
        if ns.is_empty() {
            return Self::default();
        }
        ns.sort_unstable();
        let at = |q: f64| ns[((ns.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
        Self {
            count: ns.len(),
            p50_us: at(0.5),
            p99_us: at(0.99),
            p999_us: at(0.999),
            max_us: at(1.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn tail_percentiles_are_order_statistics() {
        let mut v: Vec<u64> = (1..=1000).map(|x| x * 1000).collect();
        let t = Tail::of(&mut v);
        assert_eq!((t.count, t.p50_us, t.max_us), (1000, 501.0, 1000.0));
        assert_eq!(t.p99_us, 990.0);
    }
}
