//! The core's architecture: what the program needs of it beyond the board's devices. The entry
//! point (the runtime crate's `#[entry]`), the control timer and its interrupt, the counter a
//! step is measured with, sleeping until an interrupt, and the stack pointer. One module per
//! architecture, chosen by the target; the same interface for each.

#[cfg(target_arch = "arm")]
mod cortex_m;
#[cfg(target_arch = "arm")]
pub use cortex_m::{
    counts, entry, paint, sleep_unless, stack_pointer, start_timer, COUNTER, TIMER,
};

#[cfg(target_arch = "riscv32")]
mod riscv;
#[cfg(target_arch = "riscv32")]
pub use riscv::{counts, entry, paint, sleep_unless, stack_pointer, start_timer, COUNTER, TIMER};
