//! QEMU's BBC micro:bit (`microbit`): an nRF51822, a Cortex-M0 without an FPU (the floats in
//! software) and 16 KiB of RAM. Its UART0 (the nRF51's own, not CMSDK's) with the receive-ready
//! interrupt feeding the queue, SysTick from the 16 MHz core clock, and semihosting, used only
//! to end the program.

use super::qemu_arm::unused;
use core::ptr::{read_volatile, write_volatile};

pub use super::qemu_arm::exit;

/// The core, as the self-test names it.
pub const CORE: &str = "Cortex-M0 (micro:bit, nRF51822)";
/// SysTick's clock: the core's (HCLK), 16 MHz.
pub const CLOCK_HZ: u32 = 16_000_000;

/// Instructions in `counts` SysTick counts under `qemu-system-arm -icount shift=0`, which
/// advances its virtual clock 1 ns per executed instruction: 62.5 per count at 16 MHz.
pub fn instructions(counts: u32) -> u32 {
    (u64::from(counts) * 1_000_000_000 / u64::from(CLOCK_HZ)) as u32
}

const UART0: usize = 0x4000_2000;
const TASKS_STARTRX: usize = UART0;
const TASKS_STARTTX: usize = UART0 + 0x008;
const EVENTS_RXDRDY: usize = UART0 + 0x108;
const EVENTS_TXDRDY: usize = UART0 + 0x11C;
const INTENSET: usize = UART0 + 0x304;
const ENABLE: usize = UART0 + 0x500;
const RXD: usize = UART0 + 0x518;
const TXD: usize = UART0 + 0x51C;
const BAUDRATE: usize = UART0 + 0x524;
/// ENABLE's value that enables the UART.
const ENABLED: u32 = 4;
/// INTENSET's receive-ready bit.
const INT_RXDRDY: u32 = 1 << 2;
/// BAUDRATE's value for 115,200 baud (QEMU ignores it).
const BAUD_115200: u32 = 0x01D7_E000;
/// UART0's interrupt.
const UART0_IRQ: u16 = 2;

fn read(addr: usize) -> u32 {
    // SAFETY: a UART0 register, always mapped on this chip.
    unsafe { read_volatile(addr as *const u32) }
}

fn write(addr: usize, v: u32) {
    // SAFETY: as in `read`.
    unsafe { write_volatile(addr as *mut u32, v) }
}

/// Enables UART0, starts its receiver and transmitter, and unmasks its receive interrupt.
pub fn init() {
    write(BAUDRATE, BAUD_115200);
    write(ENABLE, ENABLED);
    write(TASKS_STARTRX, 1);
    write(TASKS_STARTTX, 1);
    write(INTENSET, INT_RXDRDY);
    // SAFETY: the interrupt exists on this chip; the handler below touches only the UART and the
    // receive queue's producer end.
    unsafe { super::qemu_arm::unmask(UART0_IRQ) };
}

/// Sends `bytes`, each after the previous one left (its TXDRDY event).
pub fn send(bytes: &[u8]) {
    for &b in bytes {
        write(TXD, u32::from(b));
        while read(EVENTS_TXDRDY) == 0 {}
        write(EVENTS_TXDRDY, 0);
    }
}

/// UART0 received: moves every waiting byte into the queue. The event is cleared before RXD is
/// read: reading it raises the event again while bytes remain in the UART's FIFO.
extern "C" fn uart0() {
    while read(EVENTS_RXDRDY) != 0 {
        write(EVENTS_RXDRDY, 0);
        super::received(read(RXD) as u8);
    }
}

/// The device interrupts cortex-m-rt places after the core exceptions, up to UART0's.
#[link_section = ".vector_table.interrupts"]
#[no_mangle]
#[used]
static __INTERRUPTS: [extern "C" fn(); UART0_IRQ as usize + 1] = [unused, unused, uart0];
