//! A Raspberry Pi Pico (RP2040: two Cortex-M0+ cores, this firmware on core 0, no FPU): 125 MHz
//! from its 12 MHz crystal, UART0 on GP0 (TX, pin 1) and GP1 (RX, pin 2) at 921,600 baud, its
//! receive interrupt feeding the queue. No semihosting: `exit` parks the core.
//!
//! rp2040-hal would replace compiler-builtins' float operations with the boot ROM's, faster, but
//! not promised to round as IEEE 754 does; `disable-intrinsics` keeps compiler-builtins', so the
//! bits are the host's as on the other software-float cores.

use core::cell::RefCell;
use critical_section::Mutex;
use rp2040_hal::fugit::RateExtU32;
use rp2040_hal::gpio::{bank0, FunctionUart, Pin, PullDown};
use rp2040_hal::pac::{self, interrupt};
use rp2040_hal::uart::{DataBits, Reader, StopBits, UartConfig, UartPeripheral, Writer};
use rp2040_hal::Clock;

/// The second-stage boot loader, for the Pico's W25Q080 flash, at the start of the flash.
#[link_section = ".boot2"]
#[used]
static BOOT2: [u8; 256] = rp2040_boot2::BOOT_LOADER_W25Q080;

/// The core, as the self-test names it.
pub const CORE: &str = "Cortex-M0+ (RP2040)";

/// SysTick's clock: the 125 MHz core clock.
pub const CLOCK_HZ: u32 = 125_000_000;
/// SysTick counts core cycles here: what `clock::instructions` reports on this board are
/// cycles.
pub fn instructions(counts: u32) -> u32 {
    counts
}

/// The Pico's crystal.
const XOSC_HZ: u32 = 12_000_000;

type Pins = (
    Pin<bank0::Gpio0, FunctionUart, PullDown>,
    Pin<bank0::Gpio1, FunctionUart, PullDown>,
);

static RX: Mutex<RefCell<Option<Reader<pac::UART0, Pins>>>> = Mutex::new(RefCell::new(None));
static TX: Mutex<RefCell<Option<Writer<pac::UART0, Pins>>>> = Mutex::new(RefCell::new(None));

/// Clocks the core at 125 MHz and enables UART0 with its receive interrupt.
pub fn init() {
    let mut dp = pac::Peripherals::take().expect("device peripherals are taken once");
    let mut watchdog = rp2040_hal::Watchdog::new(dp.WATCHDOG);
    let clocks = rp2040_hal::clocks::init_clocks_and_plls(
        XOSC_HZ,
        dp.XOSC,
        dp.CLOCKS,
        dp.PLL_SYS,
        dp.PLL_USB,
        &mut dp.RESETS,
        &mut watchdog,
    )
    .expect("the PLLs lock on the Pico's 12 MHz crystal");
    let sio = rp2040_hal::Sio::new(dp.SIO);
    let pins =
        rp2040_hal::gpio::Pins::new(dp.IO_BANK0, dp.PADS_BANK0, sio.gpio_bank0, &mut dp.RESETS);
    let uart = UartPeripheral::new(
        dp.UART0,
        (pins.gpio0.into_function(), pins.gpio1.into_function()),
        &mut dp.RESETS,
    )
    .enable(
        UartConfig::new(pil::BAUD.Hz(), DataBits::Eight, None, StopBits::One),
        clocks.peripheral_clock.freq(),
    )
    .expect("UART0 runs at 921,600 baud from the 125 MHz peripheral clock");
    let (mut rx, tx) = uart.split();
    rx.enable_rx_interrupt();
    critical_section::with(|cs| {
        RX.replace(cs, Some(rx));
        TX.replace(cs, Some(tx));
    });
    // SAFETY: the handler below touches only the receiver (behind a critical section) and the
    // receive queue's producer end.
    unsafe { cortex_m::peripheral::NVIC::unmask(pac::Interrupt::UART0_IRQ) };
}

/// Sends `bytes`, each frame's bytes as the transmit FIFO takes them (one short critical
/// section per byte, so the timer and the receiver are never held off for a frame's length).
pub fn send(bytes: &[u8]) {
    for b in bytes {
        critical_section::with(|cs| {
            if let Some(tx) = TX.borrow_ref_mut(cs).as_mut() {
                tx.write_full_blocking(core::slice::from_ref(b));
            }
        });
    }
}

/// A board has nothing to exit to: the core parks, the watchdog (if any) decides.
pub fn exit(_success: bool) -> ! {
    loop {
        cortex_m::asm::wfi();
    }
}

#[interrupt]
fn UART0_IRQ() {
    critical_section::with(|cs| {
        if let Some(rx) = RX.borrow_ref_mut(cs).as_mut() {
            let mut byte = [0u8];
            // An error drops the byte: the frame's CRC catches the gap.
            while let Ok(1) = rx.read_raw(&mut byte) {
                super::received(byte[0]);
            }
        }
    });
}
