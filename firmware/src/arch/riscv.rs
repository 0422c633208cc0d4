//! RISC-V (RV32, machine mode): the core-local interruptor's `mtime` and `mtimecmp` at the
//! board's address as the control timer, `minstret` (instructions retired) as the counter,
//! `mstatus.MIE` and `wfi` to sleep.

use crate::board::{CLOCK_HZ, MTIME, MTIMECMP};
use crate::clock::RATE_HZ;
use core::ptr::{read_volatile, write_volatile};
use core::sync::atomic::{compiler_fence, AtomicBool, Ordering};
use riscv::interrupt::Interrupt;
pub use riscv_rt::entry;

/// The counter a step is measured with, as the self-test names it.
pub const COUNTER: &str = "minstret";

/// The control timer, as the self-test names it.
pub const TIMER: &str = "mtime";

/// `mtime` counts per tick.
const PERIOD: u64 = (CLOCK_HZ / RATE_HZ) as u64;

/// `mtime`, read as two halves: high, low, high again until the high half held still.
fn mtime() -> u64 {
    loop {
        // SAFETY: the CLINT's `mtime` registers, always mapped on this board.
        let (hi, lo, hi2) = unsafe {
            (
                read_volatile((MTIME + 4) as *const u32),
                read_volatile(MTIME as *const u32),
                read_volatile((MTIME + 4) as *const u32),
            )
        };
        if hi == hi2 {
            return (u64::from(hi) << 32) | u64::from(lo);
        }
    }
}

/// Sets `mtimecmp`: the high half to all ones first, so that no intermediate value fires.
fn set_mtimecmp(t: u64) {
    // SAFETY: hart 0's `mtimecmp` registers, always mapped on this board.
    unsafe {
        write_volatile((MTIMECMP + 4) as *mut u32, u32::MAX);
        write_volatile(MTIMECMP as *mut u32, t as u32);
        write_volatile((MTIMECMP + 4) as *mut u32, (t >> 32) as u32);
    }
}

/// The next deadline; kept by the timer's interrupt only (after [`start_timer`]).
static mut NEXT: u64 = 0;

/// Starts the timer: an interrupt every tick, at fixed deadlines (a late interrupt does not
/// move the next one). Enables the machine's interrupts.
pub fn start_timer() {
    // Once: a second start would race the handler for `NEXT` (as the Cortex-M's SysTick can
    // be taken once).
    static STARTED: AtomicBool = AtomicBool::new(false);
    assert!(
        !STARTED.swap(true, Ordering::Relaxed),
        "the control timer is started once"
    );
    let next = mtime() + PERIOD;
    // SAFETY: the timer's interrupt is not enabled yet and this runs once (above); from here
    // on only the handler touches `NEXT`.
    unsafe { NEXT = next };
    set_mtimecmp(next);
    // SAFETY: the handlers below are ready; nothing of the caller's runs in a critical section.
    unsafe {
        riscv::interrupt::enable_interrupt(Interrupt::MachineTimer);
        riscv::interrupt::enable();
    }
}

/// One interrupt per deadline reached; deadlines already past (the machine running QEMU paused
/// and its clock jumped) are skipped, not made up, as SysTick does: one tick, the next deadline
/// the first one ahead.
#[riscv_rt::core_interrupt(Interrupt::MachineTimer)]
fn machine_timer() {
    let now = mtime();
    // SAFETY: only this handler, which does not preempt itself, touches `NEXT` once started.
    let next = unsafe {
        NEXT += PERIOD * (now.saturating_sub(NEXT) / PERIOD + 1);
        NEXT
    };
    set_mtimecmp(next);
    crate::clock::tick();
}

/// What `f` returns and the instructions it retired (`minstret`, which QEMU's instruction
/// counting and the silicon alike keep), fenced as SysTick's counts are on a Cortex-M.
#[inline(always)]
pub fn counts<R>(f: impl FnOnce() -> R) -> (R, u32) {
    compiler_fence(Ordering::SeqCst);
    let a = riscv::register::minstret::read();
    compiler_fence(Ordering::SeqCst);
    let r = f();
    core::hint::black_box(&r);
    compiler_fence(Ordering::SeqCst);
    let b = riscv::register::minstret::read();
    compiler_fence(Ordering::SeqCst);
    (r, b.wrapping_sub(a) as u32)
}

/// Sleeps until the next interrupt unless `ready()` holds already (see [`crate::sleep_unless`]):
/// `wfi` returns on a pending enabled interrupt even while `mstatus.MIE` masks it.
pub fn sleep_unless(ready: impl FnOnce() -> bool) {
    let enabled = riscv::register::mstatus::read().mie();
    riscv::interrupt::disable();
    if !ready() {
        riscv::asm::wfi();
    }
    if enabled {
        // SAFETY: restores the state found on entry, where interrupts were enabled; no critical
        // section of the caller's spans this call.
        unsafe { riscv::interrupt::enable() };
    }
}

/// The stack pointer.
#[inline(always)]
pub fn stack_pointer() -> usize {
    let sp: usize;
    // SAFETY: reads the stack pointer.
    unsafe { core::arch::asm!("mv {}, sp", out(reg) sp, options(nomem, nostack)) };
    sp
}

/// Writes `pattern` to every word of `[bottom, top)` with registers only (no stack).
///
/// # Safety
/// `[bottom, top)` is word-aligned memory nothing lives in, and `bottom < top` (the loop
/// stores before it compares).
#[inline(always)]
pub unsafe fn paint(bottom: usize, top: usize, pattern: u32) {
    // SAFETY: the caller's.
    unsafe {
        core::arch::asm!(
            "1:",
            "sw {pat}, 0({p})",
            "addi {p}, {p}, 4",
            "bltu {p}, {end}, 1b",
            p = inout(reg) bottom => _,
            end = in(reg) top,
            pat = in(reg) pattern,
            options(nostack)
        )
    };
}
