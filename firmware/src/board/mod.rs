//! The board: its UART (a byte queue filled by the receive interrupt), its clock, its core's
//! name and how the program ends. One module per board family, chosen by a cargo feature; the
//! same interface for each (`init`, `send`, `exit`, `CLOCK_HZ`, `instructions`, `CORE`): a new
//! board is a `Board` value in `mps2.rs` (its family's file) or one file here, and its memory map
//! in `memory/`.

use heapless::spsc::{Consumer, Producer, Queue};

#[cfg(any(feature = "mps2", feature = "microbit"))]
mod qemu_arm;

#[cfg(feature = "mps2")]
mod mps2;
#[cfg(feature = "mps2")]
pub use mps2::{exit, init, instructions, send, CLOCK_HZ, CORE};

#[cfg(all(feature = "microbit", not(feature = "mps2")))]
mod nrf51;
#[cfg(all(feature = "microbit", not(feature = "mps2")))]
pub use nrf51::{exit, init, instructions, send, CLOCK_HZ, CORE};

#[cfg(feature = "virt")]
mod virt;
#[cfg(feature = "virt")]
pub use virt::{exit, init, instructions, send, CLOCK_HZ, CORE, MTIME, MTIMECMP};

#[cfg(all(feature = "rp2040", not(feature = "mps2")))]
mod rp2040;
#[cfg(all(feature = "rp2040", not(feature = "mps2")))]
pub use rp2040::{exit, init, instructions, send, CLOCK_HZ, CORE};

#[cfg(all(feature = "stm32f407", not(feature = "mps2")))]
mod stm32f407;
#[cfg(all(feature = "stm32f407", not(feature = "mps2")))]
pub use stm32f407::{exit, init, instructions, send, CLOCK_HZ, CORE};

#[cfg(not(any(
    feature = "mps2",
    feature = "microbit",
    feature = "virt",
    feature = "rp2040",
    feature = "stm32f407"
)))]
compile_error!(
    "choose a board: feature `mps2-an386` (the default), `mps2-an385`, `mps2-an500`, `mps2-an505`, \
     `mps3-an547`, `microbit`, `virt`, `rp2040` or `stm32f407`"
);

/// The receive queue's slots: two of the largest frames, and the one slot heapless keeps empty
/// to tell a full queue from an empty one.
const RX_SLOTS: usize = 2 * pil::MAX_FRAME + 1;

/// The receive queue's two ends: heapless's single-producer single-consumer queue, lock-free.
/// The UART's receive interrupt is its one producer (`.0`), the main loop its one consumer
/// (`.1`), so neither takes a critical section per byte. Each end is reached only through the
/// one function below that owns it, and never as a reference to the pair.
static mut RX: (Producer<'static, u8>, Consumer<'static, u8>) = {
    static mut QUEUE: Queue<u8, RX_SLOTS> = Queue::new();
    let queue: *mut Queue<u8, RX_SLOTS> = &raw mut QUEUE;
    // SAFETY: `QUEUE` is reachable only in this initializer, which splits it once.
    unsafe { (*queue).split_const() }
};

/// Queues a received byte: called only by the board's receive interrupt, which does not
/// preempt itself. A full queue drops it: the frame it belonged to then fails its CRC and is
/// counted.
fn received(b: u8) {
    // SAFETY: the producer end is touched only here, and only the receive interrupt (one
    // context, never nested with itself) calls this; the consumer end is a separate field.
    let _ = unsafe {
        let producer = &raw mut RX.0;
        (*producer).enqueue(b)
    };
}

/// The consumer end: the main loop's (neither function below is called from an interrupt).
fn consumer() -> &'static mut Consumer<'static, u8> {
    // SAFETY: the consumer end is touched only by `pending` and `receive`, which only the main
    // loop calls and which hold the reference no longer than their own call; the producer end
    // is a separate field.
    unsafe {
        let consumer = &raw mut RX.1;
        &mut *consumer
    }
}

/// Whether a received byte waits in the queue.
pub fn pending() -> bool {
    consumer().ready()
}

/// The next received byte, if any.
pub fn receive() -> Option<u8> {
    consumer().dequeue()
}
