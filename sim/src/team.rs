//! A team of worker threads for a tick's per-agent work in large scenarios (measuring,
//! deliveries, controller steps, publishing, plant integration, the recording's per-agent parts):
//! the caller and one worker per other CPU each take a contiguous share of the agents, the same
//! share in every phase, so an agent's data stay in one CPU's cache. Workers poll a generation
//! counter for [`SPIN`] after each job before they park, so a hand-over costs a few µs instead of
//! a cross-core wake-up (≈ 50 µs on the project's VM: rayon's fork-join made a 1,024-agent tick
//! slower, 791 against 691 µs).
//!
//! Each agent's work depends only on its own inputs, so the results are the same bits whatever
//! the split (tested against the serial loop). One process-wide team; a caller that finds it busy
//! (another simulation on another thread) does its work alone.

use std::ops::Range;
use std::sync::OnceLock;
use std::time::Duration;
// The primitives are std's, or loom's under the model (`model` below; sync-shim's doc).
use sync_shim::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use sync_shim::{spin_loop, thread, Arc, Instant, Mutex, UnsafeCell};

/// How long a worker polls for the next job before it parks.
const SPIN: Duration = Duration::from_millis(2);

/// A job: run share `part` of `parts`.
type Job = dyn Fn(usize) + Sync;

struct Shared {
    /// Bumped for every job.
    generation: AtomicU64,
    /// Workers that finished the current job.
    done: AtomicUsize,
    /// The current job, valid while `run` waits (its lifetime erased): written before the
    /// generation's bump (release), read after it is seen (acquire).
    job: UnsafeCell<*const Job>,
    /// A worker's job panicked.
    panicked: AtomicBool,
    /// The team is dropped: workers return.
    stop: AtomicBool,
}

// SAFETY: `job` is written only by the caller holding `Team::busy`, before the generation bump
// that the workers acquire, and read only by them after it; everything else is atomic.
unsafe impl Sync for Shared {}
// SAFETY: as for `Sync`; the pointer is never dereferenced outside a job.
unsafe impl Send for Shared {}

/// The team: worker threads, and the lock a caller holds while it uses them.
struct Team {
    shared: Arc<Shared>,
    workers: Vec<thread::JoinHandle<()>>,
    busy: Mutex<()>,
}

impl Team {
    fn new(workers: usize) -> Self {
        let shared = Arc::new(Shared {
            generation: AtomicU64::new(0),
            done: AtomicUsize::new(0),
            job: UnsafeCell::new(std::ptr::null::<fn(usize)>() as *const Job),
            panicked: AtomicBool::new(false),
            stop: AtomicBool::new(false),
        });
        let workers = (1..=workers)
            .map(|part| {
                let shared = shared.clone();
                thread::Builder::new()
                    .name(format!("tick-worker-{part}"))
                    .spawn(move || work(&shared, part))
                    .expect("a worker thread starts")
            })
            .collect();
        Self {
            shared,
            workers,
            busy: Mutex::new(()),
        }
    }

    /// The process's team: one worker per CPU but the caller's.
    fn global() -> &'static Team {
        static TEAM: OnceLock<Team> = OnceLock::new();
        TEAM.get_or_init(|| {
            let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
            Team::new(cpus.saturating_sub(1))
        })
    }

    /// Shares of the work: the caller's and each worker's.
    fn parts(&self) -> usize {
        self.workers.len() + 1
    }

    /// Runs `f(part)` for every part, part 0 on the caller; returns once all are done. `false`
    /// (nothing run) when the team is busy with another caller or has no workers.
    fn run(&self, f: &(dyn Fn(usize) + Sync + '_)) -> bool {
        if self.workers.is_empty() {
            return false;
        }
        // A poisoned lock only means an earlier caller panicked after its job was done.
        let guard = match self.busy.try_lock() {
            Ok(g) => g,
            Err(std::sync::TryLockError::Poisoned(g)) => g.into_inner(),
            Err(std::sync::TryLockError::WouldBlock) => return false,
        };
        let s = &self.shared;
        // SAFETY: only the lifetime is erased; the workers use the pointer only between this
        // job's generation bump and their `done` count, which this call waits for before `f`
        // goes out of scope. Writing it is ours alone: we hold `busy`, and no worker reads it
        // until the bump below.
        s.job.with_mut(|job| unsafe {
            *job = std::mem::transmute::<*const (dyn Fn(usize) + Sync + '_), *const Job>(f);
        });
        s.done.store(0, Ordering::Relaxed);
        s.generation.fetch_add(1, Ordering::Release);
        for w in &self.workers {
            thread::unpark(w.thread());
        }
        // The workers use `f` until they count themselves done: wait for them even if our own
        // share panics, and only then let the panic go on.
        let own = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(0)));
        let since = Instant::now();
        while s.done.load(Ordering::Acquire) < self.workers.len() {
            // A worker that is not running (a VM pause, a real-time process on its CPU) is not
            // waited for at full spin: after SPIN the caller yields its CPU between looks.
            if since.elapsed() > SPIN {
                thread::yield_now();
            } else {
                spin_loop();
            }
        }
        let worker_panicked = s.panicked.swap(false, Ordering::Relaxed);
        drop(guard);
        if let Err(p) = own {
            std::panic::resume_unwind(p);
        }
        assert!(!worker_panicked, "a tick worker panicked");
        true
    }
}

impl Drop for Team {
    /// Stops the workers and waits for them (the process's team lives for good; a team made for
    /// a model is dropped at its end).
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        for w in self.workers.drain(..) {
            thread::unpark(w.thread());
            // A worker's job's panic was caught and reported to its caller.
            let _ = w.join();
        }
    }
}

fn work(s: &Shared, part: usize) {
    let mut seen = 0u64;
    loop {
        let since = Instant::now();
        let generation = loop {
            let g = s.generation.load(Ordering::Acquire);
            if g != seen {
                break g;
            }
            if s.stop.load(Ordering::Acquire) {
                return;
            }
            // A park's time-out is no part of the hand-over (an unpark before the park makes it
            // return at once; the model checks it without one): it only bounds a lost wake-up.
            if since.elapsed() > SPIN {
                thread::park_timeout(Duration::from_millis(100));
            } else {
                spin_loop();
            }
        };
        seen = generation;
        // SAFETY: see `Team::run`: written before the generation we acquired, and alive until
        // our `done` count below.
        let f: &Job = s.job.with(|job| unsafe { &**job });
        if std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(part))).is_err() {
            s.panicked.store(true, Ordering::Relaxed);
        }
        s.done.fetch_add(1, Ordering::Release);
    }
}

/// The range of share `part` of `parts` over `n` items.
fn share(n: usize, part: usize, parts: usize) -> Range<usize> {
    n * part / parts..n * (part + 1) / parts
}

/// A pointer that may cross threads: each part makes its own disjoint slice from it.
struct Base<T>(*mut T);
// SAFETY: only disjoint ranges are made from it, one per part (`share`), and `T: Send`.
unsafe impl<T: Send> Sync for Base<T> {}

impl<T> Base<T> {
    /// The items `r` of the slice this points into.
    ///
    /// # Safety
    /// `r` lies within the slice, and no other live reference covers any of it.
    #[allow(clippy::mut_from_ref)]
    unsafe fn items(&self, r: &Range<usize>) -> &mut [T] {
        // SAFETY: the caller's contract.
        unsafe { std::slice::from_raw_parts_mut(self.0.add(r.start), r.len()) }
    }
}

/// [`split2`] over one slice.
pub fn split<A: Send>(shared: bool, a: &mut [A], f: impl Fn(Range<usize>, &mut [A]) + Sync) {
    // A slice of `()` takes no memory.
    let mut none = vec![(); a.len()];
    split2(shared, a, &mut none, |r, a, _| f(r, a));
}

/// Runs `f(range, &mut a[range], &mut b[range])` over shares of `a` and `b` (of equal length) on
/// the team when `shared`, else (or when the team is busy: another caller, or a nested call from
/// inside a job; or has no workers) over the whole on the caller. Either way, when it returns the
/// ranges `f` was called on partition `0..len` (each item once), which `unsafe` callers rely on
/// (`Simulation::agent_ticks`); a panicking share panics here after all are done.
pub fn split2<A: Send, B: Send>(
    shared: bool,
    a: &mut [A],
    b: &mut [B],
    f: impl Fn(Range<usize>, &mut [A], &mut [B]) + Sync,
) {
    // A slice of `()` takes no memory.
    let mut none = vec![(); a.len()];
    split3(shared, a, b, &mut none, |r, a, b, _| f(r, a, b));
}

/// [`split2`] over three slices of equal length.
pub fn split3<A: Send, B: Send, C: Send>(
    shared: bool,
    a: &mut [A],
    b: &mut [B],
    c: &mut [C],
    f: impl Fn(Range<usize>, &mut [A], &mut [B], &mut [C]) + Sync,
) {
    let n = a.len();
    assert!(
        b.len() == n && c.len() == n,
        "the split slices have one item per agent"
    );
    if !shared {
        return f(0..n, a, b, c);
    }
    let team = Team::global();
    let parts = team.parts();
    let (pa, pb, pc) = (
        Base(a.as_mut_ptr()),
        Base(b.as_mut_ptr()),
        Base(c.as_mut_ptr()),
    );
    let job = |part: usize| {
        let r = share(n, part, parts);
        // SAFETY: `share` gives each part a disjoint range within `0..n`; the slices are
        // borrowed mutably for this whole call, which returns only when every part is done.
        let (sa, sb, sc) = unsafe { (pa.items(&r), pb.items(&r), pc.items(&r)) };
        f(r, sa, sb, sc);
    };
    if team.run(&job) {
        SHARED.with(|c| c.set(c.get() + 1));
    } else {
        f(0..n, a, b, c);
    }
}

std::thread_local! {
    static SHARED: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

/// Jobs this thread has shared with the team so far: lets a test see that its run was shared
/// (the team is process-wide, and a caller that finds it busy does its work alone).
pub fn shared_jobs() -> u64 {
    SHARED.with(std::cell::Cell::get)
}

#[cfg(all(test, not(feature = "loom")))]
mod tests {
    use super::*;

    #[test]
    fn every_item_is_visited_once_by_one_part() {
        for n in [0, 1, 2, 7, 64, 1000] {
            let mut a = vec![0u32; n];
            let mut b: Vec<usize> = (0..n).collect();
            for round in 1..=50u32 {
                split2(true, &mut a, &mut b, |r, sa, sb| {
                    for ((x, y), i) in sa.iter_mut().zip(sb.iter()).zip(r) {
                        assert_eq!(*y, i, "the slices line up with the range");
                        *x += 1;
                    }
                });
                assert!(a.iter().all(|&x| x == round), "n = {n}");
            }
        }
        assert_eq!(share(10, 0, 3), 0..3);
        assert_eq!(share(10, 2, 3), 6..10);
    }

    /// A share that panics (the caller's or a worker's) is reported to the caller once every
    /// share is done with the slices, and the team goes on sharing afterwards.
    #[test]
    fn a_panicking_share_is_reported_after_all_are_done_and_the_team_goes_on() {
        for bad in [10usize, 90] {
            let mut a = vec![0u32; 100];
            let mut b = vec![0u8; 100];
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                split2(true, &mut a, &mut b, |range, sa, _| {
                    assert!(!range.contains(&bad), "share with item {bad} fails");
                    sa.iter_mut().for_each(|x| *x = 1);
                })
            }));
            assert!(r.is_err(), "item {bad}: the panic reaches the caller");
            split2(true, &mut a, &mut b, |_, sa, _| {
                sa.iter_mut().for_each(|x| *x = 2)
            });
            assert!(
                a.iter().all(|&x| x == 2),
                "item {bad}: every item done after the panic"
            );
        }
    }
}

/// The team under loom (`scripts/loom.sh`): every interleaving of the hand-over and the count of
/// done parts, with each part's result in a cell that loom watches, so that a read of a result
/// that does not happen after its write is reported as a race.
#[cfg(all(test, feature = "loom"))]
mod model {
    use super::*;

    /// One result per part.
    struct Results(Vec<UnsafeCell<u32>>);
    // SAFETY: part `i` writes only cell `i`, inside a job; the caller reads them only after
    // `run` has returned (which is what the model checks).
    unsafe impl Sync for Results {}

    impl Results {
        fn new(parts: usize) -> Self {
            Self((0..parts).map(|_| UnsafeCell::new(0)).collect())
        }

        /// The job of round `round`: each part writes it into its cell.
        fn job(&self, round: u32) -> impl Fn(usize) + Sync + '_ {
            move |part| {
                // SAFETY: this part's cell alone (see `Sync`).
                self.0[part].with_mut(|p| unsafe { *p = round })
            }
        }

        fn all(&self, round: u32) -> bool {
            self.0.iter().all(|c| {
                // SAFETY: after `run`, which the model checks.
                c.with(|p| unsafe { *p }) == round
            })
        }
    }

    /// One caller, one worker, two jobs in a row: every part of each is done, and seen done,
    /// when `run` returns; the worker then stops.
    #[test]
    fn a_caller_sees_every_part_of_every_job_done() {
        sync_shim::model(|| {
            let team = Team::new(1);
            let results = Results::new(team.parts());
            for round in 1..=2 {
                assert!(team.run(&results.job(round)));
                assert!(results.all(round), "round {round}");
            }
        });
    }

    /// Two callers at once on a team of one worker: one has the team, the other finds it busy
    /// and does its share alone; neither sees the other's job, each sees its own done.
    #[test]
    fn two_callers_each_see_their_own_job_done() {
        sync_shim::model(|| {
            let team = Arc::new(Team::new(1));
            let callers: Vec<_> = (1..=2u32)
                .map(|round| {
                    let team = team.clone();
                    thread::spawn(move || {
                        let results = Results::new(team.parts());
                        let job = results.job(round);
                        if !team.run(&job) {
                            (0..team.parts()).for_each(&job);
                        }
                        assert!(results.all(round), "caller {round}");
                    })
                })
                .collect();
            for c in callers {
                c.join().unwrap();
            }
        });
    }
}
