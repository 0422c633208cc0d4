//! Agent 1's controller core in f32 on a Cortex-M4F, in closed loop against its on-board f32 arm
//! for 3 simulated seconds (`onboard::Rehearsal`). Prints its results over semihosting, the exact
//! bits of the final state for the host to compare, the stack one step uses and the instructions
//! per step, then exits with success only if the loop converged.
#![no_std]
#![no_main]

use core::fmt::Write;
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hio};
use onboard::Rehearsal;
use panic_semihosting as _;

/// Simulated ticks (1 ms each).
const TICKS: u64 = 3000;
/// SysTick's clock on the MPS2 boards: 25 MHz, so 40 ns of virtual time per count; with
/// `-icount shift=0` that is 40 instructions.
const INSTRUCTIONS_PER_COUNT: u64 = 40;
/// Bytes of stack painted below the current stack pointer to find one step's high-water mark.
const PAINT: usize = 16 * 1024;
const PATTERN: u32 = 0xDEAD_BEEF;

/// A line buffer: semihosting writes per call, so lines go out whole.
struct Line {
    buf: [u8; 256],
    len: usize,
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

fn print(args: core::fmt::Arguments) {
    let mut l = Line {
        buf: [0; 256],
        len: 0,
    };
    let _ = l.write_fmt(args);
    let _ = l.write_str("\n");
    if let Ok(mut out) = hio::hstdout() {
        let _ = out.write_all(&l.buf[..l.len]);
    }
}

/// Fills the `PAINT` bytes below the caller's stack pointer with `PATTERN`.
#[inline(never)]
fn paint_stack() -> usize {
    let sp = cortex_m::register::msp::read() as usize;
    // Start a little below the current frame, so painting does not overwrite it.
    let top = sp - 64;
    for a in (top - PAINT..top).step_by(4) {
        // SAFETY: this region lies below the live stack and above .bss (4 MiB of RAM, a small
        // program): nothing lives there until the stack grows into it.
        unsafe { core::ptr::write_volatile(a as *mut u32, PATTERN) };
    }
    top
}

/// Bytes below `top` that no longer hold the pattern: the deepest stack use since painting.
fn stack_used(top: usize) -> usize {
    let bottom = top - PAINT;
    let first_touched = (bottom..top).step_by(4).find(|&a| {
        // SAFETY: the painted region, see `paint_stack`.
        unsafe { core::ptr::read_volatile(a as *const u32) != PATTERN }
    });
    first_touched.map_or(0, |a| top - a)
}

#[entry]
fn main() -> ! {
    let mut cp = cortex_m::Peripherals::take().expect("peripherals are taken once");
    cp.SYST.set_clock_source(SystClkSource::Core);
    cp.SYST.set_reload(0x00FF_FFFF);
    cp.SYST.clear_current();
    cp.SYST.enable_counter();

    let mut r = Rehearsal::<f32>::paper_agent1();

    // Stack of one step, measured on the first one.
    let (m, s) = r.inputs();
    let top = paint_stack();
    let out = r.core_mut().step(&m, &s);
    let stack = stack_used(top);
    let first = out.expect("the first step is valid");
    r.apply(&first);

    // Calibration: a loop of known length, to check the instruction estimate.
    let cal_iterations = 100_000u32;
    let c0 = cortex_m::peripheral::SYST::get_current();
    let mut n = cal_iterations;
    // SAFETY: a counted loop of `subs` and `bne` on a register; no memory access.
    unsafe {
        core::arch::asm!("1:", "subs {0}, {0}, #1", "bne 1b", inout(reg) n, options(nomem, nostack))
    };
    let c1 = cortex_m::peripheral::SYST::get_current();
    let _ = n;
    let cal = u64::from(c0.wrapping_sub(c1) & 0x00FF_FFFF) * INSTRUCTIONS_PER_COUNT;

    let mut counts = 0u64;
    let report = r.run(TICKS - 1, |step| {
        let a = cortex_m::peripheral::SYST::get_current();
        step();
        let b = cortex_m::peripheral::SYST::get_current();
        // SysTick counts down and wraps at 2^24; one step is far shorter than a wrap.
        counts += u64::from(a.wrapping_sub(b) & 0x00FF_FFFF);
    });

    print(format_args!(
        "firmware: agent 1 of the paper, f32, {} ticks of 1 ms on a Cortex-M4F",
        report.ticks
    ));
    print(format_args!(
        "tracking error {:.6} m -> {:.6} m, peak |tau| {:.3} N m",
        report.tracking_error[0], report.tracking_error[1], report.peak_tau
    ));
    print(format_args!(
        "theta_k = ({:.5}, {:.5}), theta_d = ({:.5}, {:.5})",
        report.theta_k[0], report.theta_k[1], report.theta_d[0], report.theta_d[1]
    ));
    print(format_args!("stack of one step: {} bytes", stack));
    print(format_args!(
        "controller state: {} bytes (Agent<f32, Masses, Circle, P = 2, N = 3>)",
        core::mem::size_of::<onboard::Core<f32>>()
    ));
    print(format_args!(
        "instructions per step: {} (SysTick x {} over {} steps); calibration loop: {} instructions for {} x 2",
        counts * INSTRUCTIONS_PER_COUNT / (TICKS - 1),
        INSTRUCTIONS_PER_COUNT,
        TICKS - 1,
        cal,
        cal_iterations
    ));
    let mut l = Line {
        buf: [0; 256],
        len: 0,
    };
    let _ = report.write_bits(&mut l);
    print(format_args!(
        "{}",
        core::str::from_utf8(&l.buf[..l.len]).unwrap_or("bits ?")
    ));
    let passed = report.passed();
    print(format_args!("{}", if passed { "PASS" } else { "FAIL" }));
    debug::exit(if passed {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    // Only reached without a debugger or QEMU to end the program.
    loop {
        cortex_m::asm::wfi();
    }
}
