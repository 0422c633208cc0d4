//! QEMU's MPS2 boards AN385 (Cortex-M3), AN386 (Cortex-M4F) and AN500 (Cortex-M7): one memory
//! map and one set of devices (QEMU's `mps2.c` models them alike): the core at 25 MHz, CMSDK
//! APB UART0 at 0x4000_4000 with its receive interrupt on IRQ 0, and semihosting, used only to
//! end the program.

use core::ptr::{read_volatile, write_volatile};

/// The core, as the self-test names it.
#[cfg(feature = "mps2-an385")]
pub const CORE: &str = "Cortex-M3 (MPS2 AN385)";
/// The core, as the self-test names it.
#[cfg(feature = "mps2-an386")]
pub const CORE: &str = "Cortex-M4F (MPS2 AN386)";
/// The core, as the self-test names it.
#[cfg(feature = "mps2-an500")]
pub const CORE: &str = "Cortex-M7 (MPS2 AN500)";

/// SysTick's clock: 25 MHz.
pub const CLOCK_HZ: u32 = 25_000_000;
/// Instructions per SysTick count under `qemu-system-arm -icount shift=0` (1 ns of virtual time
/// per instruction, 40 ns per count).
pub const INSTRUCTIONS_PER_COUNT: u32 = 40;

const UART0: usize = 0x4000_4000;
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
const UART0_RX_IRQ: u16 = 0;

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
    // SAFETY: the handler below touches only the UART and the receive queue's producer end.
    unsafe { cortex_m::peripheral::NVIC::unmask(Irq(UART0_RX_IRQ)) };
}

/// Sends `bytes`, waiting while the transmit buffer is full.
pub fn send(bytes: &[u8]) {
    for &b in bytes {
        while read(STATE) & STATE_TX_FULL != 0 {}
        write(DATA, u32::from(b));
    }
}

/// Ends the program (QEMU exits with the status); on a board with no debugger, sleeps.
pub fn exit(success: bool) -> ! {
    use cortex_m_semihosting::debug;
    debug::exit(if success {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    loop {
        cortex_m::asm::wfi();
    }
}

#[derive(Clone, Copy)]
struct Irq(u16);

// SAFETY: IRQ 0 exists on this board.
unsafe impl cortex_m::interrupt::InterruptNumber for Irq {
    fn number(self) -> u16 {
        self.0
    }
}

/// UART0 received: moves every waiting byte into the queue (QEMU's UART holds one).
extern "C" fn uart0_rx() {
    write(INTCLEAR, INT_RX);
    while read(STATE) & STATE_RX_FULL != 0 {
        super::received(read(DATA) as u8);
    }
}

/// The device interrupts cortex-m-rt places after the core exceptions: IRQ 0 only.
#[link_section = ".vector_table.interrupts"]
#[no_mangle]
#[used]
static __INTERRUPTS: [extern "C" fn(); 1] = [uart0_rx];
