//! A bounded single-producer single-consumer queue of `Copy` records: the tick loop pushes, a
//! recording thread pops. No lock, no allocation after [`channel`], and a full queue is the
//! producer's to decide on (drop and count, or wait): the loop is never blocked by the queue.
//!
//! Invariants (each index only grows, and only its own end stores it):
//! - `tail` is the producer's: slots `head..tail` (modulo the capacity) hold written records;
//! - `head` is the consumer's: slots `tail..head + capacity` are free for the producer;
//! - `tail - head <= capacity` always; the producer writes a slot only while it is free, and
//!   publishes it with a release store of `tail` that the consumer's acquire load pairs with; the
//!   consumer frees a slot with a release store of `head` after reading it, which the producer's
//!   acquire load pairs with before it writes the slot again.
//!
//! The atomics and the cell are `sync-shim`'s, so `scripts/loom.sh` checks this very code.
#![warn(missing_docs)]

use std::mem::MaybeUninit;
use sync_shim::atomic::{AtomicBool, AtomicUsize, Ordering};
use sync_shim::{Arc, UnsafeCell};

struct Ring<T> {
    slots: Box<[UnsafeCell<MaybeUninit<T>>]>,
    /// The consumer's next slot (records read so far).
    head: AtomicUsize,
    /// The producer's next slot (records written so far).
    tail: AtomicUsize,
    /// Set when the producer is gone: what is queued is all there will be.
    closed: AtomicBool,
    /// Set when the consumer is gone (its thread ended, or panicked): nothing will make room.
    abandoned: AtomicBool,
}

// SAFETY: a slot is written only by the one producer while it is free and read only by the one
// consumer while it is full; the indices' release/acquire pairs order the two (the crate's doc).
unsafe impl<T: Copy + Send> Sync for Ring<T> {}
// SAFETY: as for `Sync`; the records themselves are `Send`.
unsafe impl<T: Copy + Send> Send for Ring<T> {}

/// The pushing end.
pub struct Producer<T> {
    ring: Arc<Ring<T>>,
}

/// The popping end.
pub struct Consumer<T> {
    ring: Arc<Ring<T>>,
}

/// A queue of `capacity` records (at least one), as its two ends.
pub fn channel<T: Copy + Send>(capacity: usize) -> (Producer<T>, Consumer<T>) {
    let capacity = capacity.max(1);
    let ring = Arc::new(Ring {
        slots: (0..capacity)
            .map(|_| UnsafeCell::new(MaybeUninit::uninit()))
            .collect(),
        head: AtomicUsize::new(0),
        tail: AtomicUsize::new(0),
        closed: AtomicBool::new(false),
        abandoned: AtomicBool::new(false),
    });
    (Producer { ring: ring.clone() }, Consumer { ring })
}

impl<T: Copy + Send> Producer<T> {
    /// Queues `record`, or gives it back when the queue is full.
    pub fn push(&mut self, record: T) -> Result<(), T> {
        let r = &*self.ring;
        let tail = r.tail.load(Ordering::Relaxed);
        // Pairs with the consumer's release of `head`: the slot's last read is done.
        let head = r.head.load(Ordering::Acquire);
        if tail - head == r.slots.len() {
            return Err(record);
        }
        let slot = &r.slots[tail % r.slots.len()];
        // SAFETY: the slot is free (`tail - head < capacity`) and only this producer writes.
        slot.with_mut(|p| unsafe { (*p).write(record) });
        r.tail.store(tail + 1, Ordering::Release);
        Ok(())
    }

    /// Records queued and not yet taken.
    pub fn len(&self) -> usize {
        let r = &*self.ring;
        r.tail.load(Ordering::Relaxed) - r.head.load(Ordering::Relaxed)
    }

    /// Whether nothing is queued.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The most records the queue holds.
    pub fn capacity(&self) -> usize {
        self.ring.slots.len()
    }

    /// Whether the consumer is gone: a full queue will then stay full.
    pub fn abandoned(&self) -> bool {
        self.ring.abandoned.load(Ordering::Relaxed)
    }
}

impl<T> Drop for Producer<T> {
    fn drop(&mut self) {
        self.ring.closed.store(true, Ordering::Release);
    }
}

/// What [`Consumer::pop`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Popped<T> {
    /// The oldest record.
    Record(T),
    /// Nothing now; more may come.
    Empty,
    /// Nothing, and the producer is gone: the queue is done.
    Closed,
}

impl<T> Drop for Consumer<T> {
    fn drop(&mut self) {
        self.ring.abandoned.store(true, Ordering::Relaxed);
    }
}

impl<T: Copy + Send> Consumer<T> {
    /// Takes the oldest record.
    pub fn pop(&mut self) -> Popped<T> {
        let r = &*self.ring;
        let head = r.head.load(Ordering::Relaxed);
        // Read before the queue is looked at: a producer that closed after its last push left
        // that push visible to the look below.
        let closed = r.closed.load(Ordering::Acquire);
        // Pairs with the producer's release of `tail`: the slot's write is done.
        let tail = r.tail.load(Ordering::Acquire);
        if head == tail {
            return if closed {
                Popped::Closed
            } else {
                Popped::Empty
            };
        }
        let slot = &r.slots[head % r.slots.len()];
        // SAFETY: the slot is full (`head < tail`), written before the release this acquired,
        // and only this consumer reads it; `T: Copy`, so reading leaves nothing to drop.
        let record = slot.with(|p| unsafe { (*p).assume_init_read() });
        r.head.store(head + 1, Ordering::Release);
        Popped::Record(record)
    }
}

#[cfg(all(test, not(feature = "loom")))]
mod tests {
    use super::*;

    #[test]
    fn records_come_out_in_order_and_a_full_queue_gives_the_record_back() {
        let (mut p, mut c) = channel::<u32>(3);
        assert_eq!(p.capacity(), 3);
        for v in 0..3 {
            p.push(v).unwrap();
        }
        assert_eq!(p.push(9), Err(9));
        assert_eq!(c.pop(), Popped::Record(0));
        p.push(3).unwrap();
        assert_eq!(p.len(), 3);
        for v in 1..4 {
            assert_eq!(c.pop(), Popped::Record(v));
        }
        assert_eq!(c.pop(), Popped::Empty);
        drop(p);
        assert_eq!(c.pop(), Popped::Closed);
    }

    #[test]
    fn a_producer_sees_its_consumer_gone() {
        let (p, c) = channel::<u8>(1);
        assert!(!p.abandoned());
        drop(c);
        assert!(p.abandoned());
    }

    #[test]
    fn a_closed_queue_still_gives_what_was_queued() {
        let (mut p, mut c) = channel::<u8>(2);
        p.push(1).unwrap();
        drop(p);
        assert_eq!(c.pop(), Popped::Record(1));
        assert_eq!(c.pop(), Popped::Closed);
    }

    /// Across threads, through many wraps of the ring: every record once, in order.
    #[test]
    fn across_threads_every_record_arrives_once_in_order() {
        const N: u64 = 200_000;
        let (mut p, mut c) = channel::<u64>(7);
        let producer = std::thread::spawn(move || {
            for v in 0..N {
                let mut r = v;
                while let Err(back) = p.push(r) {
                    r = back;
                    std::hint::spin_loop();
                }
            }
        });
        let mut next = 0;
        loop {
            match c.pop() {
                Popped::Record(v) => {
                    assert_eq!(v, next);
                    next += 1;
                }
                Popped::Empty => std::hint::spin_loop(),
                Popped::Closed => break,
            }
        }
        producer.join().unwrap();
        assert_eq!(next, N);
    }
}

#[cfg(all(test, feature = "loom"))]
mod model {
    use super::*;
    use sync_shim::thread;

    /// Three records through a queue of two: each arrives once, in order, whole (a record is two
    /// words that must match), and the end is seen only after the last.
    #[test]
    fn records_arrive_once_in_order_and_whole() {
        sync_shim::model(|| {
            let (mut p, mut c) = channel::<(u32, u32)>(2);
            let producer = thread::spawn(move || {
                for v in 1..=3u32 {
                    let mut r = (v, v * 10);
                    while let Err(back) = p.push(r) {
                        r = back;
                        thread::yield_now();
                    }
                }
            });
            let mut seen = Vec::new();
            loop {
                match c.pop() {
                    Popped::Record(r) => seen.push(r),
                    Popped::Empty => thread::yield_now(),
                    Popped::Closed => break,
                }
            }
            producer.join().unwrap();
            assert_eq!(
                seen,
                [(1, 10), (2, 20), (3, 30)],
                "model invariant broken: every record once, in order, whole"
            );
        });
    }
}
