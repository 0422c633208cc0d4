//! Cortex-M (Armv6-M to Armv8.1-M): SysTick from the board's core clock as the control timer
//! and as the counter, PRIMASK and `wfi` to sleep.

use crate::board::CLOCK_HZ;
use crate::clock::RATE_HZ;
use core::sync::atomic::{compiler_fence, Ordering};
use cortex_m::peripheral::{syst::SystClkSource, SYST};
pub use cortex_m_rt::entry;

/// The counter a step is measured with, as the self-test names it.
pub const COUNTER: &str = "SysTick";

/// The control timer, as the self-test names it.
pub const TIMER: &str = "SysTick";

/// SysTick counts per tick.
const RELOAD: u32 = CLOCK_HZ / RATE_HZ;

/// Starts SysTick: an interrupt every tick.
pub fn start_timer() {
    let mut syst = cortex_m::Peripherals::take()
        .expect("the core's peripherals are taken once")
        .SYST;
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(RELOAD - 1);
    syst.clear_current();
    syst.enable_interrupt();
    syst.enable_counter();
}

#[cortex_m_rt::exception]
fn SysTick() {
    crate::clock::tick();
}

/// What `f` returns and the SysTick counts it took (the counter runs down; one tick is far
/// longer than any step). Fenced, and the result forced to memory before the second read, so
/// that the compiler moves nothing of `f` out of the window.
#[inline(always)]
pub fn counts<R>(f: impl FnOnce() -> R) -> (R, u32) {
    compiler_fence(Ordering::SeqCst);
    let a = SYST::get_current();
    compiler_fence(Ordering::SeqCst);
    let r = f();
    core::hint::black_box(&r);
    compiler_fence(Ordering::SeqCst);
    let b = SYST::get_current();
    compiler_fence(Ordering::SeqCst);
    // The counter reloads from RELOAD - 1 down to 0: a wrap adds RELOAD counts.
    let n = if a >= b { a - b } else { a + RELOAD - b };
    (r, n)
}

/// Sleeps until the next interrupt unless `ready()` holds already (see [`crate::sleep_unless`]).
pub fn sleep_unless(ready: impl FnOnce() -> bool) {
    let enabled = cortex_m::register::primask::read().is_active();
    cortex_m::interrupt::disable();
    if !ready() {
        cortex_m::asm::wfi();
    }
    if enabled {
        // SAFETY: restores the state found on entry, where interrupts were enabled; no critical
        // section of the caller's spans this call.
        unsafe { cortex_m::interrupt::enable() };
    }
}

/// The stack pointer.
#[inline(always)]
pub fn stack_pointer() -> usize {
    let sp: usize;
    // SAFETY: reads the stack pointer.
    unsafe { core::arch::asm!("mov {}, sp", out(reg) sp, options(nomem, nostack)) };
    sp
}

/// Writes `pattern` to every word of `[bottom, top)` with registers only (no stack).
///
/// # Safety
/// `[bottom, top)` is word-aligned memory nothing lives in, and `bottom < top` (the loop
/// stores before it compares).
#[inline(always)]
pub unsafe fn paint(bottom: usize, top: usize, pattern: u32) {
    // SAFETY: the caller's. Instructions every Cortex-M has (Armv6-M's Thumb; on Thumb-2 the
    // assembler may pick wider encodings for high registers).
    unsafe {
        core::arch::asm!(
            "1:",
            "str {pat}, [{p}]",
            "adds {p}, #4",
            "cmp {p}, {end}",
            "blo 1b",
            p = inout(reg) bottom => _,
            end = in(reg) top,
            pat = in(reg) pattern,
            options(nostack)
        )
    };
}
