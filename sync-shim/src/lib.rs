//! The primitives the project's lock-free code is built on (`sim::team`, `hil::wake`): the
//! standard library's and the kernel's, or, with feature `loom`, loom's models of them, so that
//! the very code that runs is what the model checker explores (docs/DESIGN.md, "Verification").
//!
//! Feature `loom` is for the models alone (`scripts/loom.sh`): loom's types panic outside
//! `loom::model`. It is a feature rather than `--cfg loom` so that only the crates that use this
//! one are built again for the models, not every dependency.
//!
//! What the model changes, and why it keeps the check honest:
//! - no time passes: [`Instant::elapsed`] is always past any budget, so a spinner gives up at
//!   once and sleeps; the schedules in which a wake-up could be lost are those where the waiter
//!   sleeps, so these are the ones explored;
//! - a futex sleep has no time-out ([`futex::wait`]): a lost wake-up is then a deadlock, which
//!   loom reports, instead of a late return that a time-out would hide;
//! - a thread's park is a poll ([`thread::park_timeout`] yields) and an unpark does nothing
//!   ([`thread::unpark`]): loom's unpark orders the two threads at once, which a real one does
//!   only with the park it ends, so it would hide a missing acquire in a thread that saw the
//!   news while it was still polling (it did: the team's worker with a relaxed look at the
//!   generation passed until unparks were taken out of the model);
//! - a futex is a mutex and a condition variable: `wait` checks the word and sleeps under the
//!   lock, as the kernel does under its hash bucket's lock, and `wake` wakes under it.
#![forbid(unsafe_code)]

#[cfg(feature = "loom")]
pub use loom::{
    cell::UnsafeCell,
    sync::{atomic, Arc, Mutex},
};
#[cfg(not(feature = "loom"))]
pub use std::sync::{atomic, Arc, Mutex};

/// Threads: std's, or loom's with parks that are polls (see the crate's doc).
pub mod thread {
    #[cfg(feature = "loom")]
    pub use loom::thread::{spawn, yield_now, Builder, JoinHandle, Thread};
    #[cfg(not(feature = "loom"))]
    pub use std::thread::{park_timeout, spawn, yield_now, Builder, JoinHandle, Thread};

    /// Under the model, a poll (see the crate's doc).
    #[cfg(feature = "loom")]
    pub fn park_timeout(_: std::time::Duration) {
        yield_now();
    }

    /// Ends `thread`'s park, or lets its next one return at once; under the model, nothing
    /// (see the crate's doc).
    pub fn unpark(thread: &Thread) {
        #[cfg(not(feature = "loom"))]
        thread.unpark();
        #[cfg(feature = "loom")]
        let _ = thread;
    }
}

/// Runs `f` under loom, every interleaving with at most [`PREEMPTIONS`] preemptions
/// (`LOOM_MAX_PREEMPTIONS` sets another bound): loom's advice, since almost every concurrency
/// bug shows within two, while an unbounded search of threads that poll never ends.
#[cfg(feature = "loom")]
pub fn model(f: impl Fn() + Sync + Send + 'static) {
    let mut builder = loom::model::Builder::new();
    builder.preemption_bound.get_or_insert(PREEMPTIONS);
    builder.check(f);
}

/// The models' preemption bound.
#[cfg(feature = "loom")]
pub const PREEMPTIONS: usize = 2;

/// A poll of a spin-wait loop: the CPU's hint, or under the model a yield to the other threads
/// (loom only ends a loop that waits for another thread if that thread gets to run).
pub fn spin_loop() {
    #[cfg(feature = "loom")]
    loom::thread::yield_now();
    #[cfg(not(feature = "loom"))]
    core::hint::spin_loop();
}

/// A point in time, to bound a spin: the monotonic clock's, or under the model one whose budget
/// is always spent.
#[derive(Clone, Copy, Debug)]
pub struct Instant(#[cfg(not(feature = "loom"))] std::time::Instant);

impl Instant {
    /// Now.
    pub fn now() -> Self {
        #[cfg(not(feature = "loom"))]
        return Self(std::time::Instant::now());
        #[cfg(feature = "loom")]
        Self()
    }

    /// The time since `self`: under the model, longer than any budget.
    pub fn elapsed(&self) -> std::time::Duration {
        #[cfg(not(feature = "loom"))]
        return self.0.elapsed();
        #[cfg(feature = "loom")]
        std::time::Duration::MAX
    }
}

/// std's `UnsafeCell` behind loom's interface (`with`, `with_mut`), through which loom sees every
/// access and reports one that races.
#[cfg(not(feature = "loom"))]
#[derive(Debug, Default)]
pub struct UnsafeCell<T>(std::cell::UnsafeCell<T>);

#[cfg(not(feature = "loom"))]
impl<T> UnsafeCell<T> {
    /// A cell holding `value`.
    pub const fn new(value: T) -> Self {
        Self(std::cell::UnsafeCell::new(value))
    }

    /// Reads through the cell's pointer.
    pub fn with<R>(&self, f: impl FnOnce(*const T) -> R) -> R {
        f(self.0.get())
    }

    /// Writes through the cell's pointer.
    pub fn with_mut<R>(&self, f: impl FnOnce(*mut T) -> R) -> R {
        f(self.0.get())
    }
}

/// Futexes on a word another process may map too (shared, not process-private): rustix's, or
/// under the model a mutex and a condition variable (see the crate's doc).
pub mod futex {
    use crate::atomic::AtomicU32;
    use std::time::Duration;

    /// Sleeps while `word` holds `expected`, for at most `timeout` (none under the model); may
    /// return early, so the caller looks again.
    pub fn wait(word: &AtomicU32, expected: u32, timeout: Duration) {
        #[cfg(not(feature = "loom"))]
        {
            use rustix::thread::futex;
            let timeout = futex::Timespec {
                tv_sec: timeout.as_secs().try_into().unwrap_or(i64::MAX),
                tv_nsec: timeout.subsec_nanos().into(),
            };
            // EAGAIN (the word moved on), EINTR and ETIMEDOUT all mean "look again".
            let _ = futex::wait(word, futex::Flags::empty(), expected, Some(&timeout));
        }
        #[cfg(feature = "loom")]
        {
            let _ = timeout;
            let (lock, sleepers) = &*model::FUTEX;
            let held = lock.lock().expect("the model's futex lock");
            if word.load(crate::atomic::Ordering::SeqCst) == expected {
                drop(sleepers.wait(held));
            }
        }
    }

    /// Wakes a sleeper on `word` (under the model every sleeper: each looks again).
    pub fn wake(word: &AtomicU32) {
        #[cfg(not(feature = "loom"))]
        {
            use rustix::thread::futex;
            // Nothing can fail for a valid word: the count woken is not needed.
            let _ = futex::wake(word, futex::Flags::empty(), 1);
        }
        #[cfg(feature = "loom")]
        {
            let _ = word;
            let (lock, sleepers) = &*model::FUTEX;
            let _held = lock.lock().expect("the model's futex lock");
            sleepers.notify_all();
        }
    }

    #[cfg(feature = "loom")]
    mod model {
        use loom::sync::{Condvar, Mutex};
        loom::lazy_static! {
            /// One bucket for every word: a wake may wake more than its word's sleepers, which a
            /// futex may do too (a sleeper that finds its word unchanged sleeps again).
            pub static ref FUTEX: (Mutex<()>, Condvar) = (Mutex::new(()), Condvar::new());
        }
    }
}
