//! How a process of a run waits for the other side and wakes it: iceoryx2's event service (a
//! Unix datagram per wake-up), or a doorbell in shared memory — a counter the ringer bumps and
//! the waiter watches, spinning for a budget and then sleeping on it with a futex, which the
//! ringer calls only when the waiter said it sleeps. The data itself always travels on the
//! run's blackboards (`hil::link`); a doorbell only says "look".
//!
//! One waiter per doorbell (an agent on its own, the host on its one), any number of ringers.
//! Nothing here allocates after [`Doorbells::create`] / [`Doorbells::open`].

use crate::error::{DoorbellError, LinkError};
use crate::run::{self as shm, Ipc};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use rustix::fs::{fcntl_add_seals, fcntl_get_seals, memfd_create, MemfdFlags, SealFlags};
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::PathBuf;
use std::rc::Rc;
use std::time::Duration;
// The primitives are std's and the kernel's, or loom's under the model (`model` below).
use sync_shim::atomic::{fence, AtomicU32, Ordering};
use sync_shim::futex;
use timing::now_ns;

pub use settings::Wait;

/// How long a `spin-then-wait` waiter polls before it sleeps: longer than one lockstep round
/// of the paper's six agents, so that in a running loop the next input is caught while polling.
pub const SPIN_BUDGET: Duration = Duration::from_micros(50);

/// How long a waiter with strategy `wait` polls before it sleeps (0 for iceoryx2's events,
/// which are not polled).
fn spin_ns(wait: Wait) -> u64 {
    match wait {
        Wait::Event | Wait::Futex => 0,
        Wait::SpinThenWait => SPIN_BUDGET.as_nanos() as u64,
        Wait::Busy => u64::MAX,
    }
}

/// The machine's CPUs and a run's processes: whether each spinning process can have a core.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Cores {
    /// CPUs this process may run on.
    pub available: usize,
    /// The run's processes (the host and one per agent).
    pub processes: usize,
}

impl Cores {
    /// The CPUs available here for a run of `agents` agents.
    pub fn for_run(agents: usize) -> Self {
        Self {
            available: std::thread::available_parallelism().map_or(1, |n| n.get()),
            processes: agents + 1,
        }
    }

    /// More processes than CPUs: a spinner holds a CPU that another process needs, so spinners
    /// yield it between polls.
    pub fn oversubscribed(self) -> bool {
        self.processes > self.available
    }
}

/// One cache line per doorbell, so that ringing one never disturbs another's waiter.
#[repr(C, align(64))]
#[derive(Default)]
struct Line {
    /// Bumped by every ring.
    count: AtomicU32,
    /// 1 while the waiter sleeps (or is about to) on `count`.
    sleeping: AtomicU32,
}

impl Line {
    /// Rings: the count moves on, and a sleeping waiter is woken.
    fn ring(&self) {
        self.count.fetch_add(1, Ordering::SeqCst);
        // Pairs with the waiter's fence: either it sees the new count, or this sees it asleep.
        fence(Ordering::SeqCst);
        if self.sleeping.load(Ordering::SeqCst) != 0 {
            futex::wake(&self.count);
        }
    }

    /// Waits until the count differs from `*seen` (updated): polls while `spinning()` says so,
    /// yielding the CPU between polls when `yield_cpu`, then sleeps for at most what `left()`
    /// says is left, giving up when it says nothing is. Whether it rang.
    fn wait(
        &self,
        seen: &mut u32,
        yield_cpu: bool,
        mut spinning: impl FnMut() -> bool,
        mut left: impl FnMut() -> Option<Duration>,
    ) -> bool {
        let rang = |seen: &mut u32| {
            let c = self.count.load(Ordering::Acquire);
            (c != *seen).then(|| *seen = c).is_some()
        };
        loop {
            if rang(seen) {
                return true;
            }
            if !spinning() {
                break;
            }
            if yield_cpu {
                sync_shim::thread::yield_now();
            } else {
                sync_shim::spin_loop();
            }
        }
        loop {
            let Some(left) = left() else {
                return rang(seen);
            };
            self.sleeping.store(1, Ordering::SeqCst);
            // Pairs with the ringer's fence (above).
            fence(Ordering::SeqCst);
            let c = self.count.load(Ordering::SeqCst);
            if c == *seen {
                futex::wait(&self.count, c, left);
            }
            self.sleeping.store(0, Ordering::SeqCst);
            if rang(seen) {
                return true;
            }
        }
    }
}

/// The doorbells of a run: one per agent (index = agent index) and the host's (the last), in
/// memory sealed against any change of size (a `memfd` with `F_SEAL_SHRINK | F_SEAL_GROW`), so
/// that no process can shrink it under another's mapping (a touch past the end of a file is
/// SIGBUS). The host makes it; the processes of the run find it through a link in `/dev/shm`
/// named with the run's prefix (so that the run's clean-up removes it) to the host's descriptor,
/// `/proc/HOST/fd/N`, and refuse anything unsealed.
pub struct Doorbells {
    lines: *const Line,
    count: usize,
    /// The memory's descriptor, kept open for as long as it is mapped (the host's is the one
    /// the link names).
    _file: std::fs::File,
}

/// The seals the doorbells carry: their size is fixed for good.
const SEALS: SealFlags = SealFlags::SHRINK
    .union(SealFlags::GROW)
    .union(SealFlags::SEAL);

impl Doorbells {
    /// The file of run `run`'s doorbells.
    pub fn path(run: &str) -> PathBuf {
        PathBuf::from(format!("/dev/shm/{}doorbells", shm::run_prefix(run)))
    }

    fn bytes(agents: usize) -> u64 {
        ((agents + 1) * core::mem::size_of::<Line>()) as u64
    }

    /// Makes run `run`'s doorbells for `agents` agents (the host, which holds the run's lock:
    /// a link left by a killed host of the same name is replaced).
    pub fn create(run: &str, agents: usize) -> Result<Self, DoorbellError> {
        use std::os::fd::AsRawFd;
        let path = Self::path(run);
        let io = |cause: std::io::Error| DoorbellError::Io {
            path: path.clone(),
            cause,
        };
        let name = format!("{}doorbells", shm::run_prefix(run));
        let flags = MemfdFlags::CLOEXEC | MemfdFlags::ALLOW_SEALING;
        let file = std::fs::File::from(memfd_create(name, flags).map_err(|e| io(e.into()))?);
        file.set_len(Self::bytes(agents)).map_err(io)?;
        // A memfd is made 0777: the user's alone, as every file of the run.
        file.set_permissions(std::fs::Permissions::from_mode(0o600))
            .map_err(io)?;
        fcntl_add_seals(&file, SEALS).map_err(|e| io(e.into()))?;
        match std::fs::remove_file(&path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(io(e)),
            _ => {}
        }
        let target = format!("/proc/{}/fd/{}", std::process::id(), file.as_raw_fd());
        std::os::unix::fs::symlink(&target, &path).map_err(io)?;
        Self::map(file, agents).map_err(io)
    }

    /// Opens run `run`'s doorbells (an agent): the memory must be this user's, of the size
    /// `agents` agents give, and sealed against any change of size.
    pub fn open(run: &str, agents: usize) -> Result<Self, DoorbellError> {
        let path = Self::path(run);
        let io = |cause| DoorbellError::Io {
            path: path.clone(),
            cause,
        };
        // Through the host's link to its descriptor (a file of the same size but unsealed, or
        // someone else's, is refused below).
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&path)
            .map_err(io)?;
        let meta = file.metadata().map_err(io)?;
        let expected = Self::bytes(agents);
        if meta.uid() != nix::unistd::getuid().as_raw() || meta.len() != expected || !meta.is_file()
        {
            return Err(DoorbellError::Foreign {
                path,
                owner: meta.uid(),
                size: meta.len(),
                expected,
            });
        }
        let fixed = SealFlags::SHRINK | SealFlags::GROW;
        match fcntl_get_seals(&file) {
            Ok(seals) if seals.contains(fixed) => Self::map(file, agents).map_err(io),
            _ => Err(DoorbellError::Unsealed { path }),
        }
    }

    fn map(file: std::fs::File, agents: usize) -> std::io::Result<Self> {
        use rustix::mm::{mmap, MapFlags, ProtFlags};
        let len = Self::bytes(agents) as usize;
        // SAFETY: a fresh shared mapping of the whole file, which outlives no one: unmapped on drop.
        let p = unsafe {
            mmap(
                core::ptr::null_mut(),
                len,
                ProtFlags::READ | ProtFlags::WRITE,
                MapFlags::SHARED,
                &file,
                0,
            )
        }?;
        Ok(Self {
            lines: p.cast(),
            count: agents + 1,
            _file: file,
        })
    }

    fn line(&self, i: usize) -> &Line {
        assert!(i < self.count, "doorbell {i} of {}", self.count);
        // SAFETY: `i` is in the mapping, page-aligned and sized in whole lines; `Line` is two
        // atomics, valid for any bytes another process may have written.
        unsafe { &*self.lines.add(i) }
    }

    /// The host's doorbell.
    pub fn host(&self) -> usize {
        self.count - 1
    }

    /// Rings doorbell `i`: the count moves on, and a sleeping waiter is woken.
    pub fn ring(&self, i: usize) {
        self.line(i).ring();
    }

    /// Waits on doorbell `i` until its count differs from `*seen` (updated), for at most
    /// `timeout`: polls for `spin_ns`, yielding the CPU between polls when `yield_cpu`, then
    /// sleeps. Whether it rang.
    fn wait(
        &self,
        i: usize,
        seen: &mut u32,
        spin_ns: u64,
        yield_cpu: bool,
        timeout: Duration,
    ) -> bool {
        let start = now_ns();
        let timeout_ns = timeout.as_nanos() as u64;
        let spin_until = start.saturating_add(spin_ns.min(timeout_ns));
        let until = start.saturating_add(timeout_ns);
        let mut polls = 0u32;
        // A yield can take long on a busy machine: then every poll looks at the clock.
        let spinning = || {
            polls = polls.wrapping_add(1);
            !((yield_cpu || polls % 32 == 0) && now_ns() >= spin_until)
        };
        let left = || {
            let now = now_ns();
            (now < until).then(|| Duration::from_nanos(until - now))
        };
        self.line(i).wait(seen, yield_cpu, spinning, left)
    }
}

// SAFETY: the mapping holds only atomics, shared on purpose (with other processes, too); the
// pointer is never written through except by atomic operations.
unsafe impl Send for Doorbells {}
// SAFETY: as for `Send`.
unsafe impl Sync for Doorbells {}

impl Drop for Doorbells {
    fn drop(&mut self) {
        let len = Self::bytes(self.count - 1) as usize;
        // SAFETY: the mapping `map` made, of this length; nothing refers to it after drop. An
        // error would leave the mapping in place until the process ends: nothing to undo.
        let _ = unsafe { rustix::mm::munmap(self.lines as *mut _, len) };
    }
}

/// What a process waits on.
pub enum Waiter {
    /// iceoryx2's listener, and its event's name for its errors.
    Event(Box<Listener<Ipc>>, String),
    /// A doorbell.
    Bell {
        /// The run's doorbells.
        bells: Rc<Doorbells>,
        /// Which one is ours.
        line: usize,
        /// Its count when last looked at.
        seen: u32,
        /// Poll for this long before sleeping.
        spin_ns: u64,
        /// Yield the CPU between polls.
        yield_cpu: bool,
    },
}

impl Waiter {
    /// A waiter on doorbell `line` of `bells` with strategy `wait` (not `Event`).
    pub fn bell(bells: Rc<Doorbells>, line: usize, wait: Wait, cores: Cores) -> Self {
        let seen = bells.line(line).count.load(Ordering::Acquire);
        Self::Bell {
            bells,
            line,
            seen,
            spin_ns: spin_ns(wait),
            yield_cpu: cores.oversubscribed(),
        }
    }

    /// Waits for a wake-up for at most `timeout`; whether one came.
    pub fn wait(&mut self, timeout: Duration) -> Result<bool, LinkError> {
        match self {
            // A time-out under a µs is a look: iceoryx2 rounds it down to whole µs, and a socket
            // time-out of zero blocks forever.
            Self::Event(l, name) if timeout < Duration::from_micros(1) => {
                Ok(l.try_wait(|_| {}).map_err(LinkError::of(name))? > 0)
            }
            Self::Event(l, name) => {
                Ok(l.timed_wait(|_| {}, timeout).map_err(LinkError::of(name))? > 0)
            }
            Self::Bell {
                bells,
                line,
                seen,
                spin_ns,
                yield_cpu,
            } => Ok(bells.wait(*line, seen, *spin_ns, *yield_cpu, timeout)),
        }
    }
}

/// What a process rings to wake another.
pub enum Ringer {
    /// iceoryx2's notifier, and its event's name for its errors.
    Event(Box<Notifier<Ipc>>, String),
    /// A doorbell.
    Bell {
        /// The run's doorbells.
        bells: Rc<Doorbells>,
        /// Which one.
        line: usize,
    },
}

impl Ringer {
    /// Wakes the other side.
    pub fn ring(&self) -> Result<(), LinkError> {
        match self {
            // The error's name is copied only when there is an error: no allocation per tick.
            Self::Event(n, name) => n.notify().map(drop).map_err(LinkError::of(name)),
            Self::Bell { bells, line } => {
                bells.ring(*line);
                Ok(())
            }
        }
    }
}

#[cfg(all(test, not(feature = "loom")))]
mod tests {
    use super::*;

    fn run(name: &str) -> String {
        format!("unit-bell-{name}-{}", std::process::id())
    }

    /// A ring before the wait, and a ring from another thread during a sleep, both wake the
    /// waiter; no ring times out.
    #[test]
    fn a_ring_wakes_the_waiter_whether_it_spins_or_sleeps() {
        let r = run("wake");
        let bells = Rc::new(Doorbells::create(&r, 2).unwrap());
        let cores = Cores::for_run(2);
        for wait in [Wait::Futex, Wait::SpinThenWait, Wait::Busy] {
            let mut w = Waiter::bell(bells.clone(), 1, wait, cores);
            assert!(
                !w.wait(Duration::from_millis(5)).unwrap(),
                "{wait:?}: no ring"
            );
            bells.ring(1);
            assert!(
                w.wait(Duration::from_millis(5)).unwrap(),
                "{wait:?}: rung before"
            );
            assert!(
                !w.wait(Duration::from_millis(5)).unwrap(),
                "{wait:?}: one ring, one wake"
            );
            // Another process's view of the same file rings while this one sleeps.
            let other = Doorbells::open(&r, 2).unwrap();
            let t0 = now_ns();
            std::thread::scope(|s| {
                s.spawn(|| {
                    std::thread::sleep(Duration::from_millis(20));
                    other.ring(1);
                });
                assert!(
                    w.wait(Duration::from_secs(5)).unwrap(),
                    "{wait:?}: rung while waiting"
                );
            });
            assert!(
                now_ns() - t0 < 4_000_000_000,
                "{wait:?}: woken, not timed out"
            );
        }
        drop(bells);
        std::fs::remove_file(Doorbells::path(&r)).unwrap();
    }

    /// A same-user process that shrinks the doorbells under the host's mapping would kill it
    /// with SIGBUS at its next ring: the memory is sealed, the shrink refused, and a file put
    /// in the link's place, unsealed, is refused.
    #[test]
    fn the_doorbells_cannot_be_shrunk_or_swapped_for_an_unsealed_file() {
        let r = run("seal");
        let bells = Doorbells::create(&r, 2).unwrap();
        let peer = std::fs::OpenOptions::new()
            .write(true)
            .open(Doorbells::path(&r))
            .unwrap();
        let shrink = peer.set_len(0).unwrap_err();
        let eperm = Some(rustix::io::Errno::PERM.raw_os_error());
        assert_eq!(shrink.raw_os_error(), eperm, "{shrink}");
        assert_eq!(peer.set_len(4096).unwrap_err().raw_os_error(), eperm);
        bells.ring(0);
        bells.ring(bells.host());
        // The memory is private to the user.
        let mode = std::fs::metadata(Doorbells::path(&r))
            .unwrap()
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o600);
        drop(bells);
        // An ordinary file of the right size where the link was: refused.
        let path = Doorbells::path(&r);
        std::fs::remove_file(&path).unwrap();
        std::fs::write(&path, vec![0u8; Doorbells::bytes(2) as usize]).unwrap();
        assert!(matches!(
            Doorbells::open(&r, 2),
            Err(DoorbellError::Unsealed { .. })
        ));
        std::fs::remove_file(path).unwrap();
    }

    #[test]
    fn a_doorbell_file_of_another_size_is_refused() {
        let r = run("size");
        let _bells = Doorbells::create(&r, 3).unwrap();
        assert!(matches!(
            Doorbells::open(&r, 6),
            Err(DoorbellError::Foreign {
                size: 256,
                expected: 448,
                ..
            })
        ));
        std::fs::remove_file(Doorbells::path(&r)).unwrap();
    }
}

/// The doorbell's protocol under loom (`scripts/loom.sh`), on the real [`Line`] code: every
/// interleaving of ringers and a waiter that sleeps at once (no spin, no time-out, so a lost
/// ring is a deadlock that loom reports).
#[cfg(all(test, feature = "loom"))]
mod model {
    use super::*;
    use sync_shim::{thread, Arc, UnsafeCell};

    /// Sleeps until rung: no poll first, no time-out.
    fn wait_for_ring(line: &Line, seen: &mut u32) {
        assert!(line.wait(seen, false, || false, || Some(Duration::MAX)));
    }

    /// What a ringer wrote before it rang, which the woken waiter reads.
    struct Payload(UnsafeCell<u32>);
    // SAFETY: written by the ringer before its ring, read by the waiter after its wake: the
    // order the model checks.
    unsafe impl Sync for Payload {}

    /// One ringer, one waiter: the ring is never lost, and what the ringer wrote before it is
    /// seen after the wake.
    #[test]
    fn a_ring_is_never_lost_and_what_came_before_it_is_seen() {
        sync_shim::model(|| {
            let line = Arc::new(Line::default());
            let payload = Arc::new(Payload(UnsafeCell::new(0)));
            let ringer = {
                let (line, payload) = (line.clone(), payload.clone());
                thread::spawn(move || {
                    // SAFETY: see `Payload`.
                    payload.0.with_mut(|p| unsafe { *p = 7 });
                    line.ring();
                })
            };
            let mut seen = 0;
            wait_for_ring(&line, &mut seen);
            // SAFETY: see `Payload`.
            assert_eq!(payload.0.with(|p| unsafe { *p }), 7);
            assert_eq!(seen, 1);
            ringer.join().unwrap();
        });
    }

    /// Two ringers and a waiter that waits again after each wake until it has seen both rings:
    /// no ring is lost, whichever order they come in.
    #[test]
    fn two_ringers_wake_a_waiter_until_it_has_seen_both() {
        sync_shim::model(|| {
            let line = Arc::new(Line::default());
            let ringers: Vec<_> = (0..2)
                .map(|_| {
                    let line = line.clone();
                    thread::spawn(move || line.ring())
                })
                .collect();
            let mut seen = 0;
            while seen < 2 {
                wait_for_ring(&line, &mut seen);
            }
            for r in ringers {
                r.join().unwrap();
            }
        });
    }

    /// A waiter that polls once before it sleeps: a ring during the poll or during the way to
    /// sleep is caught.
    #[test]
    fn a_ring_while_the_waiter_polls_is_caught() {
        sync_shim::model(|| {
            let line = Arc::new(Line::default());
            let ringer = {
                let line = line.clone();
                thread::spawn(move || line.ring())
            };
            let mut polls = 1;
            let mut seen = 0;
            let spinning = || std::mem::replace(&mut polls, 0) > 0;
            assert!(line.wait(&mut seen, true, spinning, || Some(Duration::MAX)));
            ringer.join().unwrap();
        });
    }
}
