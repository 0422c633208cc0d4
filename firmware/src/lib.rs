//! The controller core on a microcontroller (Cortex-M0 to M55, RV32) at a fixed 1 kHz rate: what
//! the two programs share. It computes in [`Float`]: f32, or f64 with the `f64` feature (the
//! Cortex-M7's and M55's double-precision FPUs).
//!
//! - [`board`]: the UART (received bytes queued by its interrupt), the clock, how to end.
//! - `arch`: the core's architecture (Cortex-M or RISC-V): the entry point, the control timer,
//!   the counter a step is measured with, sleeping, the stack pointer.
//! - [`clock`]: timer interrupts at 1 kHz counted as the integer tick; a counter read for the
//!   instructions of a piece of code; overruns.
//! - [`stack`]: the stack one call uses, painted from the real stack pointer.
//! - [`Line`]: text lines on the UART (works without a debugger attached).
//!
//! `rehearsal` (the default `cargo run`) runs agent 1 against its on-board arm and prints its
//! figures; `pil` is the processor-in-the-loop controller a `sim-host run --firmware` drives.
#![no_std]

mod arch;
pub mod board;
pub use arch::{entry, COUNTER, TIMER};

/// The float the controller computes in (feature `f64`).
#[cfg(not(feature = "f64"))]
pub type Float = f32;
/// The float the controller computes in (feature `f64`).
#[cfg(feature = "f64")]
pub type Float = f64;

/// [`Float`]'s name, for the self-test's report.
pub const FLOAT: &str = if cfg!(feature = "f64") { "f64" } else { "f32" };

use core::fmt::Write;

/// Sleeps until the next interrupt unless `ready()` holds already. The check and the `wfi` run
/// with interrupts masked: an interrupt that lands between them stays pending, and a pending
/// interrupt ends `wfi` even while masked, so the core never sleeps past the event it checked
/// for (with interrupts on it would sleep until the next one, a period late). The interrupt is
/// taken as soon as they are unmasked again.
pub fn sleep_unless(ready: impl FnOnce() -> bool) {
    arch::sleep_unless(ready)
}

/// The control timer at 1 kHz and the tick count its interrupt keeps.
pub mod clock {
    use core::sync::atomic::{AtomicU32, Ordering};

    /// Control ticks per second.
    pub const RATE_HZ: u32 = 1_000;

    static TICKS: AtomicU32 = AtomicU32::new(0);

    /// Starts the timer: an interrupt every 1 ms.
    pub fn start() {
        crate::arch::start_timer();
    }

    /// One tick: called only by the timer's interrupt.
    pub(crate) fn tick() {
        // The handler is the count's one writer and does not preempt itself: a load and a store
        // (all a Cortex-M0 has; no read-modify-write atomics) lose nothing.
        TICKS.store(
            TICKS.load(Ordering::Relaxed).wrapping_add(1),
            Ordering::Relaxed,
        );
    }

    /// Ticks since [`start`] (wraps after 49 days; callers take differences).
    pub fn ticks() -> u32 {
        TICKS.load(Ordering::Relaxed)
    }

    /// Waits (asleep) for the next tick after `seen`; returns it.
    pub fn wait_after(seen: u32) -> u32 {
        loop {
            crate::sleep_unless(|| ticks() != seen);
            let now = ticks();
            if now != seen {
                return now;
            }
        }
    }

    /// What `f` returns and the instructions it took, from the architecture's counter
    /// (`arch::counts`) as the board converts it.
    #[inline(always)]
    pub fn instructions<R>(f: impl FnOnce() -> R) -> (R, u32) {
        let (r, n) = crate::arch::counts(f);
        (r, crate::board::instructions(n))
    }

    /// [`instructions`], or `None` when the timer's interrupt ran inside `f` (its handler's
    /// instructions would be counted as `f`'s). Under QEMU that happens when a pause of the
    /// machine running it makes the virtual clock jump mid-step.
    #[inline(always)]
    pub fn uninterrupted<R>(f: impl FnOnce() -> R) -> (R, Option<u32>) {
        let before = ticks();
        let (r, n) = instructions(f);
        (r, (ticks() == before).then_some(n))
    }
}

/// The stack depth of one call, from a pattern painted below the real stack pointer.
pub mod stack {
    /// Bytes painted at most: more than any step needs, unless the RAM ends first.
    const PAINT: usize = 8 * 1024;
    const PATTERN: u32 = 0xDEAD_BEEF;

    extern "C" {
        /// The runtime's linker script (cortex-m-rt's and riscv-rt's alike): the first address
        /// past the statics, where a heap would start; the stack may grow down to it and no
        /// further.
        static __sheap: u32;
    }

    /// Runs `f` and returns the bytes of stack it used below the caller's stack pointer.
    #[inline(always)]
    pub fn used_by(f: impl FnOnce()) -> usize {
        let sp = crate::arch::stack_pointer();
        // The paint stops at the statics' end (on a 16 KiB micro:bit they are close).
        let statics_end = (&raw const __sheap as usize).next_multiple_of(4);
        let bottom = sp.saturating_sub(PAINT).max(statics_end);
        if bottom >= sp {
            // No room below the stack pointer: nothing painted, nothing measured.
            f();
            return 0;
        }
        // SAFETY: [bottom, sp), not empty, lies below the live stack and at or above the end
        // of the statics (the runtime's linker symbol): nothing lives there until the stack
        // grows into it; both ends are word-aligned.
        unsafe { crate::arch::paint(bottom, sp, PATTERN) };
        f();
        let first_touched = (bottom..sp).step_by(4).find(|&a| {
            // SAFETY: the painted region.
            unsafe { core::ptr::read_volatile(a as *const u32) != PATTERN }
        });
        first_touched.map_or(0, |a| sp - a)
    }
}

/// A line of text for the UART, sent whole by [`Line::flush`] (longer lines are cut).
pub struct Line {
    buf: [u8; 256],
    len: usize,
}

impl Default for Line {
    fn default() -> Self {
        Self {
            buf: [0; 256],
            len: 0,
        }
    }
}

impl Line {
    /// Formats `args` and sends it as one line.
    pub fn send(args: core::fmt::Arguments) {
        let mut l = Line::default();
        let _ = l.write_fmt(args);
        l.flush();
    }

    /// Sends the line and its end.
    pub fn flush(self) {
        board::send(&self.buf[..self.len]);
        board::send(b"\r\n");
    }
}

impl Write for Line {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        let b = s.as_bytes();
        let end = (self.len + b.len()).min(self.buf.len());
        self.buf[self.len..end].copy_from_slice(&b[..end - self.len]);
        self.len = end;
        Ok(())
    }
}

/// `println!` on the UART.
#[macro_export]
macro_rules! say {
    ($($arg:tt)*) => { $crate::Line::send(format_args!($($arg)*)) };
}

/// A panic says where on the UART (the channel a board without a debugger has) and ends the
/// program: QEMU exits with failure, a board stops.
#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    say!("panic: {info}");
    board::exit(false)
}
