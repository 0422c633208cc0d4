//! The step's worst case against the link count: agent 1's core with 0 to `MAX_NEIGHBOURS`
//! links and every branch of a successful step on (`onboard::stress`), in each form of (15);
//! the most instructions of 16 steps per link count, each step right after a timer tick as the
//! self-test's; then, at 16 links, the most instructions of a step each guard refuses
//! (`onboard::stress::Guard`). Its own image, so that the self-test's image (and its figures)
//! holds the paper's agent alone. Prints one line per form, one of the refusals, and PASS if
//! every step succeeded and every guard refused.
#![no_std]
#![no_main]

use controller::shared::MAX_NEIGHBOURS;
use controller::Form;
use core::fmt::Write;
use core::hint::black_box;
use firmware::{board, clock, entry, say, Float, FLOAT};
use onboard::stress::{Guard, Stress};

/// Steps per link count; the most instructions of them is its figure.
const TICKS: usize = 16;

/// The most instructions of a step in `form` with 0, 1, … `MAX_NEIGHBOURS` links; `None` if a
/// step failed.
fn worst_case(form: Form) -> Option<[u32; MAX_NEIGHBOURS + 1]> {
    let mut worst = [0; MAX_NEIGHBOURS + 1];
    for (n, w) in worst.iter_mut().enumerate() {
        let mut s = Stress::<Float>::new(n, form).ok()?;
        for _ in 0..TICKS {
            clock::wait_after(clock::ticks());
            let (m, samples) = s.inputs();
            let (m, samples) = (black_box(&m), black_box(&samples[..n]));
            // A step the timer interrupted (the machine running QEMU paused) is not counted.
            let (out, count) = clock::uninterrupted(|| s.core_mut().step(m, samples));
            out.ok()?;
            *w = (*w).max(count.unwrap_or(0));
            s.advance();
        }
    }
    Some(worst)
}

/// The most instructions of a refused step at `MAX_NEIGHBOURS` links in the chain-rule form,
/// per guard (`onboard::stress::Guard`); `None` if a guard let its input through.
fn refused() -> Option<[u32; Guard::ALL.len()]> {
    let mut s = Stress::<Float>::new(MAX_NEIGHBOURS, Form::ChainRule).ok()?;
    // One step first: the links then have send ticks, as in the sweep.
    let (m, samples) = s.inputs();
    s.core_mut().step(&m, &samples).ok()?;
    s.advance();
    let mut worst = [0; Guard::ALL.len()];
    for (guard, w) in Guard::ALL.into_iter().zip(&mut worst) {
        for _ in 0..TICKS {
            clock::wait_after(clock::ticks());
            let (m, samples, n) = s.refused(guard);
            let (m, samples) = (black_box(&m), black_box(&samples[..n]));
            let (out, count) = clock::uninterrupted(|| s.core_mut().step(m, samples));
            out.err()?;
            *w = (*w).max(count.unwrap_or(0));
        }
    }
    Some(worst)
}

#[entry]
fn main() -> ! {
    board::init();
    clock::start();
    say!("firmware: the step's worst case, {FLOAT}, {}", board::CORE);
    let mut passed = true;
    for (name, form) in [("literal", Form::Literal), ("chain-rule", Form::ChainRule)] {
        let Some(worst) = worst_case(form) else {
            say!("worst case {name}: a step failed");
            passed = false;
            continue;
        };
        let mut line = firmware::Line::default();
        let _ = write!(line, "worst case {name}, 0 to {MAX_NEIGHBOURS} links:");
        for w in worst {
            let _ = write!(line, " {w}");
        }
        line.flush();
    }
    match refused() {
        Some(worst) => {
            let mut line = firmware::Line::default();
            let _ = write!(line, "refused at {MAX_NEIGHBOURS} links:");
            for (guard, w) in Guard::ALL.into_iter().zip(worst) {
                let _ = write!(line, " {} {w}", guard.name());
            }
            line.flush();
        }
        None => {
            say!("refused: a guard let its input through");
            passed = false;
        }
    }
    say!("{}", if passed { "PASS" } else { "FAIL" });
    board::exit(passed)
}
