//! QEMU's RISC-V `virt` machine with one RV32 hart in machine mode: the NS16550A UART at
//! 0x1000_0000 (its receive interrupt, source 10 of the PLIC, feeding the queue), the CLINT's
//! `mtime` at 10 MHz for the control timer (`arch::riscv`), and the SiFive test device to end
//! the program.

use core::ptr::{read_volatile, write_volatile};
use riscv::interrupt::Interrupt;

/// The core, as the self-test names it.
#[cfg(not(riscv_f))]
pub const CORE: &str = "RV32IMAC (QEMU virt)";
/// The core, as the self-test names it.
#[cfg(riscv_f)]
pub const CORE: &str = "RV32IMAFC (QEMU virt)";
/// `mtime`'s clock: 10 MHz.
pub const CLOCK_HZ: u32 = 10_000_000;
/// The CLINT's `mtime`.
pub const MTIME: usize = 0x0200_BFF8;
/// The CLINT's `mtimecmp` of hart 0.
pub const MTIMECMP: usize = 0x0200_4000;

/// Instructions in `counts` of `minstret`: the counter counts instructions retired.
pub fn instructions(counts: u32) -> u32 {
    counts
}

const UART0: usize = 0x1000_0000;
/// Receive buffer (read) and transmit holding register (write).
const RBR_THR: usize = UART0;
const IER: usize = UART0 + 1;
const LSR: usize = UART0 + 5;
/// IER's received-data-available interrupt.
const IER_RX: u8 = 1 << 0;
/// LSR: a byte waits; the transmit holding register is empty.
const LSR_DATA_READY: u8 = 1 << 0;
const LSR_THR_EMPTY: u8 = 1 << 5;

const PLIC: usize = 0x0C00_0000;
/// UART0's source at the PLIC.
const UART0_IRQ: usize = 10;
/// Hart 0's machine-mode context: its enable bits, priority threshold, claim and complete.
const PLIC_ENABLE: usize = PLIC + 0x2000;
const PLIC_THRESHOLD: usize = PLIC + 0x20_0000;
const PLIC_CLAIM: usize = PLIC + 0x20_0004;

/// The SiFive test device: a write ends QEMU, passing or with an exit code.
const TEST: usize = 0x0010_0000;
const TEST_PASS: u32 = 0x5555;
const TEST_FAIL: u32 = 0x3333;

fn read8(addr: usize) -> u8 {
    // SAFETY: a UART register, always mapped on this machine.
    unsafe { read_volatile(addr as *const u8) }
}

fn write8(addr: usize, v: u8) {
    // SAFETY: as in `read8`.
    unsafe { write_volatile(addr as *mut u8, v) }
}

fn write32(addr: usize, v: u32) {
    // SAFETY: a PLIC or test-device register, always mapped on this machine.
    unsafe { write_volatile(addr as *mut u32, v) }
}

fn read32(addr: usize) -> u32 {
    // SAFETY: as in `write32`.
    unsafe { read_volatile(addr as *const u32) }
}

/// Enables the UART's receive interrupt, routed through the PLIC to this hart's machine mode.
pub fn init() {
    write8(IER, IER_RX);
    write32(PLIC + 4 * UART0_IRQ, 1);
    write32(PLIC_ENABLE, 1 << UART0_IRQ);
    write32(PLIC_THRESHOLD, 0);
    // SAFETY: the handler below touches only the UART, the PLIC and the queue's producer end.
    unsafe { riscv::interrupt::enable_interrupt(Interrupt::MachineExternal) };
}

/// Sends `bytes`, waiting while the transmit holding register is full.
pub fn send(bytes: &[u8]) {
    for &b in bytes {
        while read8(LSR) & LSR_THR_EMPTY == 0 {}
        write8(RBR_THR, b);
    }
}

/// Ends the program: QEMU exits 0 on success, 1 otherwise.
pub fn exit(success: bool) -> ! {
    write32(
        TEST,
        if success {
            TEST_PASS
        } else {
            (1 << 16) | TEST_FAIL
        },
    );
    loop {
        riscv::asm::wfi();
    }
}

/// An external interrupt: the UART's moves every waiting byte into the queue, then the source
/// is completed at the PLIC.
#[riscv_rt::core_interrupt(Interrupt::MachineExternal)]
fn machine_external() {
    let source = read32(PLIC_CLAIM);
    if source as usize == UART0_IRQ {
        while read8(LSR) & LSR_DATA_READY != 0 {
            super::received(read8(RBR_THR));
        }
    }
    write32(PLIC_CLAIM, source);
}
