//! The board: its UART (a byte queue filled by the receive interrupt), its clock and how the
//! program ends. One module per board, chosen by a cargo feature; the same interface for each.

use core::cell::RefCell;
use critical_section::Mutex;
use heapless::Deque;

#[cfg(feature = "mps2-an386")]
mod mps2_an386;
#[cfg(feature = "mps2-an386")]
pub use mps2_an386::{exit, init, send, CLOCK_HZ, INSTRUCTIONS_PER_COUNT};

#[cfg(all(feature = "stm32f407", not(feature = "mps2-an386")))]
mod stm32f407;
#[cfg(all(feature = "stm32f407", not(feature = "mps2-an386")))]
pub use stm32f407::{exit, init, send, CLOCK_HZ, INSTRUCTIONS_PER_COUNT};

#[cfg(not(any(feature = "mps2-an386", feature = "stm32f407")))]
compile_error!("choose a board: feature `mps2-an386` (the default) or `stm32f407`");

/// Received bytes not yet read: two of the largest frames.
const RX_CAPACITY: usize = 2 * pil::MAX_FRAME;

/// The receive queue: the UART's interrupt pushes, the main loop pops.
static RX: Mutex<RefCell<Deque<u8, RX_CAPACITY>>> = Mutex::new(RefCell::new(Deque::new()));

/// Queues a received byte (the receive interrupt, inside its critical section). A full queue
/// drops it: the frame it belonged to then fails its CRC and is counted.
fn received_in(cs: critical_section::CriticalSection, b: u8) {
    let _ = RX.borrow_ref_mut(cs).push_back(b);
}

/// Whether a received byte waits in the queue.
pub fn pending() -> bool {
    critical_section::with(|cs| !RX.borrow_ref(cs).is_empty())
}

/// The next received byte, if any.
pub fn receive() -> Option<u8> {
    critical_section::with(|cs| RX.borrow_ref_mut(cs).pop_front())
}
