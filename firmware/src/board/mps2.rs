//! QEMU's MPS2 and MPS3 boards, one CMSDK family: AN385 (Cortex-M3), AN386 (Cortex-M4F), AN500
//! (Cortex-M7), AN505 (Cortex-M33) and AN547 (Cortex-M55). The same CMSDK APB UART0, its receive
//! interrupt feeding the queue, SysTick from the core's clock, and semihosting, used only to end
//! the program; what differs per board (QEMU's `mps2.c` and `mps2-tz.c`) is the core's clock,
//! UART0's address and its receive interrupt's number, below, and the memory map (`memory/`).
//! The AN505 and AN547 boot in the Secure state and stay in it: with the SAU off every address is
//! Secure, and the peripheral protection controllers admit Secure accesses by default.

use super::qemu_arm::unused;
use core::ptr::{read_volatile, write_volatile};

pub use super::qemu_arm::exit;

/// One board's differences.
struct Board {
    /// The core, as the self-test names it.
    core: &'static str,
    /// The core's clock (SysTick's), Hz.
    clock_hz: u32,
    /// CMSDK APB UART0's registers.
    uart0: usize,
    /// UART0's receive interrupt.
    uart0_rx_irq: u16,
}

/// AN385, AN386 and AN500: one memory map and one set of devices.
#[cfg(any(feature = "mps2-an385", feature = "mps2-an386", feature = "mps2-an500"))]
const MPS2: Board = Board {
    core: "",
    clock_hz: 25_000_000,
    uart0: 0x4000_4000,
    uart0_rx_irq: 0,
};
#[cfg(feature = "mps2-an385")]
const BOARD: Board = Board {
    core: "Cortex-M3 (MPS2 AN385)",
    ..MPS2
};
#[cfg(feature = "mps2-an386")]
const BOARD: Board = Board {
    core: "Cortex-M4F (MPS2 AN386)",
    ..MPS2
};
#[cfg(feature = "mps2-an500")]
const BOARD: Board = Board {
    core: "Cortex-M7 (MPS2 AN500)",
    ..MPS2
};
/// The IoT Kit's expansion interrupts start at 32; UART0's receive is the first.
#[cfg(feature = "mps2-an505")]
const BOARD: Board = Board {
    core: "Cortex-M33 (MPS2 AN505)",
    clock_hz: 20_000_000,
    uart0: 0x4020_0000,
    uart0_rx_irq: 32,
};
/// The SSE-300's UART0 receive interrupt is 33.
#[cfg(feature = "mps3-an547")]
const BOARD: Board = Board {
    core: "Cortex-M55 (MPS3 AN547)",
    clock_hz: 32_000_000,
    uart0: 0x4930_3000,
    uart0_rx_irq: 33,
};

/// The core, as the self-test names it.
pub const CORE: &str = BOARD.core;
/// SysTick's clock: the core's.
pub const CLOCK_HZ: u32 = BOARD.clock_hz;

/// Instructions in `counts` SysTick counts under `qemu-system-arm -icount shift=0`, which
/// advances its virtual clock 1 ns per executed instruction: the counts' nanoseconds (40 per
/// count at 25 MHz, 50 at 20 MHz, 31.25 at 32 MHz).
pub fn instructions(counts: u32) -> u32 {
    (u64::from(counts) * 1_000_000_000 / u64::from(CLOCK_HZ)) as u32
}

const UART0: usize = BOARD.uart0;
const DATA: usize = UART0;
const STATE: usize = UART0 + 0x04;
const CTRL: usize = UART0 + 0x08;
const INTCLEAR: usize = UART0 + 0x0c;
const BAUDDIV: usize = UART0 + 0x10;
const STATE_TX_FULL: u32 = 1 << 0;
const STATE_RX_FULL: u32 = 1 << 1;
const CTRL_TX_RX_RX_INTERRUPT: u32 = (1 << 0) | (1 << 1) | (1 << 3);
const INT_RX: u32 = 1 << 1;
/// UART0's receive interrupt.
const UART0_RX_IRQ: u16 = BOARD.uart0_rx_irq;

fn read(addr: usize) -> u32 {
    // SAFETY: a CMSDK UART0 register, always mapped on this board.
    unsafe { read_volatile(addr as *const u32) }
}

fn write(addr: usize, v: u32) {
    // SAFETY: as `read`.
    unsafe { write_volatile(addr as *mut u32, v) }
}

/// Enables UART0 (transmitter, receiver and its interrupt).
pub fn init() {
    // 25 MHz / 217 = 115,200 baud on a real board; QEMU only needs a divider of 16 or more.
    write(BAUDDIV, 217);
    write(CTRL, CTRL_TX_RX_RX_INTERRUPT);
    // SAFETY: the interrupt exists on this board; the handler below touches only the UART and the
    // receive queue's producer end.
    unsafe { super::qemu_arm::unmask(UART0_RX_IRQ) };
}

/// Sends `bytes`, waiting while the transmit buffer is full.
pub fn send(bytes: &[u8]) {
    for &b in bytes {
        while read(STATE) & STATE_TX_FULL != 0 {}
        write(DATA, u32::from(b));
    }
}

/// UART0 received: moves every waiting byte into the queue (QEMU's UART holds one).
extern "C" fn uart0_rx() {
    write(INTCLEAR, INT_RX);
    while read(STATE) & STATE_RX_FULL != 0 {
        super::received(read(DATA) as u8);
    }
}

/// The device interrupts cortex-m-rt places after the core exceptions, up to UART0's receive.
#[link_section = ".vector_table.interrupts"]
#[no_mangle]
#[used]
static __INTERRUPTS: [extern "C" fn(); UART0_RX_IRQ as usize + 1] = {
    let mut v = [unused as extern "C" fn(); UART0_RX_IRQ as usize + 1];
    v[UART0_RX_IRQ as usize] = uart0_rx;
    v
};
