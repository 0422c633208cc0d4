//! The processor-in-the-loop controller (what `firmware/src/bin/pil.rs` does) as an RTIC v2
//! application for an STM32H743: one agent's controller core, computing in `f64` on the
//! Cortex-M7's double-precision FPU, run at 1 kHz and driven over a serial link by a host that
//! speaks the protocol of the `pil` crate (docs/PORTING.md).
//!
//! - `USART3` (priority 2) moves every received byte into a lock-free queue;
//! - `SysTick` (priority 1) counts the 1 kHz ticks;
//! - `idle` decodes the queued bytes into frames and answers them, runs the waiting step at each
//!   new tick and sends its reply, and sleeps (`wfi`) when there is nothing to do.
//!
//! A step's `step_instructions` in its reply are core CYCLES from the DWT cycle counter (at
//! 400 MHz; the Cortex-M7 is dual-issue, so they are not instructions retired). A link silent
//! for 100 ticks makes the controller command zero torque until the next step. Nothing
//! allocates; semihosting is not used.
//!
//! # Wiring
//!
//! A NUCLEO-H743ZI (or -ZI2): USART3 on PD8 (TX) and PD9 (RX) is wired to the on-board
//! ST-LINK's virtual COM port, so the one USB cable carries both the probe and the link
//! (`/dev/ttyACM0` on a Linux host). 921,600 baud (`pil::BAUD`), 8N1, no flow control. On
//! another board, connect a 3.3 V USB-serial adapter's RX to PD8 and its TX to PD9.
//!
//! # Build, flash, drive
//!
//! ```text
//! cd firmware/rtic-stm32h743 && cargo build --release
//! probe-rs run --chip STM32H743ZITx target/thumbv7em-none-eabihf/release/rtic-stm32h743
//! sim-host run --float f64 --firmware-serial 1=/dev/ttyACM0 --out DIR
//! ```
//!
//! The host says hello, sends the agent's set-up, then one step per tick; this board answers
//! each with the core's output and its counters.
#![no_std]
#![no_main]

use core::panic::PanicInfo;

/// Bytes the receive queue holds: two whole frames (a `heapless` queue of `N` holds `N - 1`).
const QUEUE: usize = 2 * pil::MAX_FRAME + 1;

/// Control ticks per second.
const RATE_HZ: u32 = 1_000;

#[rtic::app(device = stm32h7xx_hal::pac, peripherals = true)]
mod app {
    use super::{QUEUE, RATE_HZ};
    use controller::shared::MAX_NEIGHBOURS;
    use core::sync::atomic::{compiler_fence, Ordering};
    use cortex_m::peripheral::{syst::SystClkSource, DWT};
    use heapless::spsc::{Consumer, Producer, Queue};
    use pil::{Decoder, FromTarget, StepResult, Target, ToTarget, MAX_FRAME};
    use stm32h7xx_hal::pac::USART3;
    use stm32h7xx_hal::prelude::*;
    use stm32h7xx_hal::serial::{config::Config, Rx, Tx};

    #[shared]
    struct Shared {
        /// 1 kHz ticks since start (wraps after 49 days; the loop takes differences).
        ticks: u32,
    }

    #[local]
    struct Local {
        rx: Rx<USART3>,
        tx: Tx<USART3>,
        producer: Producer<'static, u8>,
        consumer: Consumer<'static, u8>,
    }

    #[init(local = [queue: Queue<u8, QUEUE> = Queue::new()])]
    fn init(cx: init::Context) -> (Shared, Local) {
        let dp = cx.device;
        let mut core = cx.core;

        // The H743's internal LDO at voltage scale 1, which allows 400 MHz.
        let pwrcfg = dp.PWR.constrain().freeze();
        // 400 MHz sys_ck from the 64 MHz HSI through PLL1: the internal oscillator runs on every
        // board with no solder bridge to check (the NUCLEO's 8 MHz HSE is the ST-LINK's MCO;
        // `.use_hse(8.MHz()).bypass_hse()` would take it). Core 400 MHz, AXI/AHB 200 MHz,
        // APB1 100 MHz: USART3's kernel clock, divided by 108 for 925,926 baud (+0.5 %). That
        // and the factory-trimmed HSI's error stay within what 8N1 at 16x oversampling
        // tolerates (about 3 %); a link that must hold over the full temperature range takes
        // the crystal.
        let ccdr = dp
            .RCC
            .constrain()
            .sys_ck(400.MHz())
            .pclk1(100.MHz())
            .freeze(pwrcfg, &dp.SYSCFG);

        // The flash has wait states at 400 MHz: the caches keep the step from waiting on it.
        // Nothing uses DMA, so the data cache needs no maintenance (and the RAM, the DTCM, is
        // not cached at all).
        core.SCB.enable_icache();
        core.SCB.enable_dcache(&mut core.CPUID);

        // A debugger stays connected while the core sleeps in `wfi` (the D1 domain's debug
        // clock runs on), so `probe-rs run` does not lose the core.
        dp.DBGMCU
            .cr
            .modify(|_, w| w.dbgsleep_d1().set_bit().d1dbgcken().set_bit());

        // USART3 on PD8 (TX) / PD9 (RX), AF7: the ST-LINK's virtual COM port. 8N1, and the
        // receive interrupt (in FIFO mode: the receive FIFO is not empty).
        let gpiod = dp.GPIOD.split(ccdr.peripheral.GPIOD);
        let pins = (gpiod.pd8.into_alternate(), gpiod.pd9.into_alternate());
        let serial = dp
            .USART3
            .serial(
                pins,
                Config::new(pil::BAUD.bps()).parity_none(),
                ccdr.peripheral.USART3,
                &ccdr.clocks,
            )
            .expect("USART3 runs at 921,600 baud, 8N1");
        let (tx, mut rx) = serial.split();
        rx.listen();

        // The cycle counter a step is measured with. The M7's DWT is software-locked after a
        // power cycle: unlocked first.
        core.DCB.enable_trace();
        DWT::unlock();
        core.DWT.enable_cycle_counter();

        // SysTick at 1 kHz from the core clock (400,000 cycles a tick, within its 24 bits).
        let reload = ccdr.clocks.c_ck().raw() / RATE_HZ;
        core.SYST.set_clock_source(SystClkSource::Core);
        core.SYST.set_reload(reload - 1);
        core.SYST.clear_current();
        core.SYST.enable_interrupt();
        core.SYST.enable_counter();

        let (producer, consumer) = cx.local.queue.split();
        (
            Shared { ticks: 0 },
            Local {
                rx,
                tx,
                producer,
                consumer,
            },
        )
    }

    /// Every received byte into the queue. A full queue drops the byte, and an overrun, framing
    /// or noise error loses one (the HAL's `read` clears its flag): the frame's CRC catches the
    /// gap and the host sends the step again.
    #[task(binds = USART3, priority = 2, local = [rx, producer])]
    fn usart3(cx: usart3::Context) {
        loop {
            match cx.local.rx.read() {
                Ok(b) => {
                    let _ = cx.local.producer.enqueue(b);
                }
                // An error flag, which `read` cleared: the FIFO may hold more.
                Err(nb::Error::Other(_)) => {}
                Err(nb::Error::WouldBlock) => break,
            }
        }
    }

    /// One control tick.
    #[task(binds = SysTick, priority = 1, shared = [ticks])]
    fn tick(mut cx: tick::Context) {
        cx.shared.ticks.lock(|t| *t = t.wrapping_add(1));
    }

    /// The loop of `firmware/src/bin/pil.rs`: frames are decoded as their bytes arrive; a step
    /// waits for the next tick, runs, and its reply goes out at once.
    #[idle(local = [consumer, tx], shared = [ticks])]
    fn idle(mut cx: idle::Context) -> ! {
        // On idle's stack (in the DTCM): the controller's state and the frame being collected.
        let mut target = Target::<f64, MAX_NEIGHBOURS>::default();
        let mut decoder = Decoder::default();
        let mut seen = cx.shared.ticks.lock(|t| *t);
        loop {
            while let Some(b) = cx.local.consumer.dequeue() {
                if let Some(frame) = decoder.push::<ToTarget<f64>>(b) {
                    if let Some(answer) = target.receive(frame) {
                        send(cx.local.tx, &answer);
                    }
                }
            }
            let now = cx.shared.ticks.lock(|t| *t);
            if now == seen {
                // Asleep until the next byte or tick, unless one came since the looks above. The
                // check and the `wfi` run with interrupts masked (PRIMASK): an interrupt that
                // lands between them stays pending, and a pending interrupt ends `wfi` even
                // while masked, so the core never sleeps past the event it checked for. The
                // interrupt is taken when `free` unmasks them again.
                let consumer = &cx.local.consumer;
                let ticks = &mut cx.shared.ticks;
                cortex_m::interrupt::free(|_| {
                    if !consumer.ready() && ticks.lock(|t| *t) == seen {
                        cortex_m::asm::wfi();
                    }
                });
                continue;
            }
            // Ticks missed since the last one: the previous tick's work overran.
            for _ in 1..now.wrapping_sub(seen) {
                target.overran();
            }
            seen = now;
            if let Some(out) = target.tick(cycles) {
                send(cx.local.tx, &out);
            }
            // A board would write `target.torque()` to its motor drive here: the step's torque,
            // or zero once the link went silent.
            let _ = target.torque();
        }
    }

    /// Runs the step and returns its result and the core cycles it took (DWT's counter, which
    /// wraps every 10.7 s at 400 MHz: `wrapping_sub` keeps a difference across a wrap right).
    /// Fenced, and the result forced to memory before the second read, so that the compiler
    /// moves nothing of the step out of the window.
    fn cycles(step: &mut dyn FnMut() -> StepResult<f64>) -> (StepResult<f64>, u32) {
        compiler_fence(Ordering::SeqCst);
        let start = DWT::cycle_count();
        compiler_fence(Ordering::SeqCst);
        let result = step();
        core::hint::black_box(&result);
        compiler_fence(Ordering::SeqCst);
        let end = DWT::cycle_count();
        compiler_fence(Ordering::SeqCst);
        (result, end.wrapping_sub(start))
    }

    /// Encodes and sends one frame, waiting while the transmit FIFO is full.
    fn send(tx: &mut Tx<USART3>, msg: &FromTarget<f64>) {
        let mut frame = [0u8; MAX_FRAME];
        // Every target message fits a frame (`pil`'s tests); an encoding error would send
        // nothing, and the host's time-out would report the agent lost.
        if let Ok(n) = pil::encode(msg, &mut frame) {
            for &b in &frame[..n] {
                // The error is `Infallible`: `block!` only waits.
                let _ = nb::block!(tx.write(b));
            }
        }
    }
}

/// A panic parks the core with interrupts off: no more replies, so the host's time-out reports
/// the agent lost (a motor drive would be left at its last command; a real one needs its own
/// watchdog). No semihosting: a board without a debugger must not halt on a breakpoint.
#[panic_handler]
fn panic(_: &PanicInfo) -> ! {
    cortex_m::interrupt::disable();
    loop {
        cortex_m::asm::wfi();
    }
}
