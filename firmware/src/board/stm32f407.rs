//! An STM32F407 board (the STM32F4DISCOVERY): 168 MHz from its 8 MHz crystal, USART2 on PA2 (TX)
//! and PA3 (RX) at 921,600 baud, its receive interrupt feeding the queue. No semihosting: a
//! board without a debugger runs on; `exit` parks the core.

use core::cell::RefCell;
use critical_section::Mutex;
use stm32f4xx_hal::pac::{self, interrupt};
use stm32f4xx_hal::prelude::*;
use stm32f4xx_hal::serial::{config::Config, Rx, Tx};

/// The core, as the self-test names it.
pub const CORE: &str = "Cortex-M4F (STM32F407)";

/// SysTick's clock: the 168 MHz core clock.
pub const CLOCK_HZ: u32 = 168_000_000;
/// SysTick counts core cycles here: what `clock::instructions` reports on this board are
/// cycles (the Cortex-M4 retires at most one instruction per cycle).
pub fn instructions(counts: u32) -> u32 {
    counts
}

/// The link's rate (`pil::BAUD`): a step frame and its reply (about 210 bytes, 2,100 bits) take
/// 2.3 ms at 921,600 baud; see docs/PORTING.md for what a 1 kHz link needs.
const BAUD: u32 = pil::BAUD;

static RX: Mutex<RefCell<Option<Rx<pac::USART2>>>> = Mutex::new(RefCell::new(None));
static TX: Mutex<RefCell<Option<Tx<pac::USART2>>>> = Mutex::new(RefCell::new(None));

/// Clocks the core at 168 MHz and enables USART2 with its receive interrupt.
pub fn init() {
    let dp = pac::Peripherals::take().expect("device peripherals are taken once");
    let rcc = dp.RCC.constrain();
    let clocks = rcc.cfgr.use_hse(8.MHz()).sysclk(168.MHz()).freeze();
    let gpioa = dp.GPIOA.split();
    let serial = dp
        .USART2
        .serial(
            (gpioa.pa2, gpioa.pa3),
            Config::default().baudrate(BAUD.bps()),
            &clocks,
        )
        .expect("USART2 runs at 921,600 baud from 42 MHz");
    let (tx, mut rx) = serial.split();
    rx.listen();
    critical_section::with(|cs| {
        RX.replace(cs, Some(rx));
        TX.replace(cs, Some(tx));
    });
    // SAFETY: the handler below touches only the receiver (behind a critical section) and the
    // receive queue's producer end.
    unsafe { cortex_m::peripheral::NVIC::unmask(pac::Interrupt::USART2) };
}

/// Sends `bytes`, waiting while the transmit register is full (one short critical section per
/// byte, so the timer and the receiver are never held off for a frame's length).
pub fn send(bytes: &[u8]) {
    for &b in bytes {
        while critical_section::with(|cs| {
            TX.borrow_ref_mut(cs)
                .as_mut()
                .is_some_and(|tx| tx.write(b).is_err())
        }) {}
    }
}

/// A board has nothing to exit to: the core parks, the watchdog (if any) decides.
pub fn exit(_success: bool) -> ! {
    loop {
        cortex_m::asm::wfi();
    }
}

#[interrupt]
fn USART2() {
    critical_section::with(|cs| {
        if let Some(rx) = RX.borrow_ref_mut(cs).as_mut() {
            // An overrun or framing error drops the byte: the frame's CRC catches the gap.
            while let Ok(b) = rx.read() {
                super::received(b);
            }
        }
    });
}
