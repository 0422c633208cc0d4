//! The processor-in-the-loop controller: one agent's core (in [`Float`], which its hello names)
//! at 1 kHz, driven over the UART by a
//! `sim-host run --firmware` (the protocol of the `pil` crate, docs/PORTING.md). Frames are
//! decoded as their bytes arrive; a step waits for the next timer tick, runs, and its reply goes
//! out at once. A link silent for 100 ticks makes the controller command zero torque until the
//! next step. Nothing allocates; semihosting is not used.
#![no_std]
#![no_main]

use controller::shared::MAX_NEIGHBOURS;
use firmware::{board, clock, entry, Float};
use pil::{Decoder, FromTarget, Target, ToTarget, MAX_FRAME};

/// Encodes and sends one frame.
fn send(msg: &FromTarget<Float>) {
    let mut frame = [0u8; MAX_FRAME];
    // Every target message fits a frame (`pil`'s tests); an encoding error would send nothing,
    // and the host's time-out would report the agent lost.
    if let Ok(n) = pil::encode(msg, &mut frame) {
        board::send(&frame[..n]);
    }
}

#[entry]
fn main() -> ! {
    board::init();
    clock::start();
    let mut target = Target::<Float, MAX_NEIGHBOURS>::default();
    let mut decoder = Decoder::default();
    let mut seen = clock::ticks();
    loop {
        while let Some(b) = board::receive() {
            if let Some(frame) = decoder.push::<ToTarget<Float>>(b) {
                if let Some(answer) = target.receive(frame) {
                    send(&answer);
                }
            }
        }
        let now = clock::ticks();
        if now == seen {
            // Asleep until the next byte or tick, unless one came since the looks above.
            // (Polling for the rest of a frame instead was measured slower under QEMU: the
            // spinning CPU thread competes with QEMU's I/O thread, which delivers the bytes.)
            firmware::sleep_unless(|| board::pending() || clock::ticks() != seen);
            continue;
        }
        // Ticks missed since the last one: the previous tick's work overran.
        for _ in 1..now.wrapping_sub(seen) {
            target.overran();
        }
        seen = now;
        if let Some(out) = target.tick(|step| clock::instructions(step)) {
            send(&out);
        }
        // A board would write `target.torque()` to its motor drive here: the step's torque, or
        // zero once the link went silent.
        let _ = target.torque();
    }
}
