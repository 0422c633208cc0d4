//! The self-test: agent 1's core in the firmware's float at 1 kHz (its timer) in closed loop
//! against its on-board arm in that float for 3 s, once in each form of (15). Prints on the UART the run's figures (instructions
//! per step, the stack of one step, overruns), the exact bits of the literal run's final state
//! for the host to compare, and PASS only if both runs converged and overran on at most 1 % of
//! their ticks. (Under QEMU a pause of the machine running it makes the virtual clock jump while
//! the CPU sleeps, which the firmware cannot tell from an overrun; a real overrun of this loop
//! would hit every tick.)
#![no_std]
#![no_main]

use controller::Form;
use core::hint::black_box;
use firmware::{board, clock, entry, say, stack, Float, FLOAT};
use onboard::{Core, Rehearsal, Report};

/// Ticks per run (1 ms each).
const TICKS: u64 = 3000;

/// What one run showed.
struct Figures {
    report: Report<Float>,
    /// Mean and largest instructions of one step.
    mean: u64,
    max: u32,
    /// Stack of the first step, bytes.
    stack: usize,
    /// Ticks whose interrupt came before the previous tick's work was done.
    overruns: u32,
}

fn run(form: Form) -> Figures {
    let mut r = Rehearsal::<Float>::paper_agent1_in(form);
    let mut seen = clock::wait_after(clock::ticks());
    // The first step, on a painted stack.
    let (m, s) = r.inputs();
    let mut first = None;
    let stack = stack::used_by(|| first = Some(r.core_mut().step(&m, &s)));
    r.apply(&first.expect("ran").expect("the first step is valid"));
    let (mut total, mut max, mut overruns) = (0u64, 0u32, 0u32);
    let report = r.run(TICKS - 1, |core, m, s| {
        let now = clock::wait_after(seen);
        // More than one tick since the last: the work of the last overran.
        overruns += now.wrapping_sub(seen) - 1;
        seen = now;
        // The inputs are hidden from the optimizer before the clock starts.
        let (m, s) = (black_box(m), black_box(s));
        let (out, n) = clock::instructions(|| core.step(m, s));
        total += u64::from(n);
        max = max.max(n);
        out
    });
    Figures {
        report,
        mean: total / (TICKS - 1),
        max,
        stack,
        overruns,
    }
}

#[entry]
fn main() -> ! {
    board::init();
    clock::start();
    say!(
        "firmware: agent 1 of the paper, {FLOAT}, {TICKS} ticks at 1 kHz ({}) per form, {}",
        firmware::TIMER,
        board::CORE
    );
    let literal = run(Form::Literal);
    let chain_rule = run(Form::ChainRule);
    let mut passed = true;
    for (name, f) in [("literal", &literal), ("chain-rule", &chain_rule)] {
        let r = &f.report;
        say!(
            "{name}: tracking error {:.6} m -> {:.6} m, peak |tau| {:.3} N m, overruns {}",
            r.tracking_error[0],
            r.tracking_error[1],
            r.peak_tau,
            f.overruns
        );
        say!(
            "{name}: instructions per step {} (max {}), stack of one step {} bytes",
            f.mean,
            f.max,
            f.stack
        );
        passed &= r.passed() && u64::from(f.overruns) <= TICKS / 100;
    }
    say!(
        "controller state: {} bytes (Agent<{FLOAT}, Masses, Ticked, P = 2, N = 3>)",
        core::mem::size_of::<Core<Float>>()
    );
    let r = &literal.report;
    say!(
        "theta_k = ({:.5}, {:.5}), theta_d = ({:.5}, {:.5})",
        r.theta_k[0],
        r.theta_k[1],
        r.theta_d[0],
        r.theta_d[1]
    );
    let mut bits = firmware::Line::default();
    let _ = r.write_bits(&mut bits);
    bits.flush();
    say!("{}", if passed { "PASS" } else { "FAIL" });
    board::exit(passed)
}
