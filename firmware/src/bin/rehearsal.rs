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
    /// Median (`None`: not known, see [`Median`]) and largest instructions of one step.
    p50: Option<u32>,
    max: u32,
    /// Stack of the first step, bytes.
    stack: usize,
    /// Ticks whose interrupt came before the previous tick's work was done.
    overruns: u32,
    /// Steps the timer's interrupt ran inside, left out of the figures.
    interrupted: u32,
}

/// The histogram's buckets, each one count of the board's counter wide.
const BUCKETS: usize = 1024;

/// The median of the steps' instructions, from a histogram of one count of the board's counter
/// per bucket (`board::instructions(1)`, 1 on RISC-V), centred on the first value: 2 KiB, where
/// the 2,999 values themselves would not fit a micro:bit. A value beyond the window counts in
/// its edge bucket; a median there is not known, and `get` says so.
struct Median {
    width: u32,
    base: Option<u32>,
    counts: [u16; BUCKETS],
    n: u32,
}

impl Default for Median {
    fn default() -> Self {
        Self {
            width: board::instructions(1).max(1),
            base: None,
            counts: [0; BUCKETS],
            n: 0,
        }
    }
}

impl Median {
    fn add(&mut self, v: u32) {
        let half = self.width * BUCKETS as u32 / 2;
        let base = *self.base.get_or_insert(v.saturating_sub(half));
        let i = ((v.saturating_sub(base) / self.width) as usize).min(BUCKETS - 1);
        self.counts[i] = self.counts[i].saturating_add(1);
        self.n += 1;
    }

    /// The smallest bucket's value with at least half of the values at or below it; `None`
    /// when that is an edge bucket (the values spread wider than the window).
    fn get(&self) -> Option<u32> {
        let mut seen = 0;
        for (i, &c) in self.counts.iter().enumerate() {
            seen += u32::from(c);
            if 2 * seen >= self.n {
                let inside = i > 0 && i < BUCKETS - 1;
                return inside.then(|| self.base.unwrap_or(0) + i as u32 * self.width);
            }
        }
        None
    }
}

fn run(form: Form) -> Figures {
    let mut r = Rehearsal::<Float>::paper_agent1_in(form);
    let mut seen = clock::wait_after(clock::ticks());
    // The first step, on a painted stack.
    let (m, s) = r.inputs();
    let mut first = None;
    let stack = stack::used_by(|| first = Some(r.core_mut().step(&m, &s)));
    r.apply(&first.expect("ran").expect("the first step is valid"));
    let (mut median, mut max, mut overruns, mut interrupted) = (Median::default(), 0, 0, 0);
    let report = r.run(TICKS - 1, |core, m, s| {
        let now = clock::wait_after(seen);
        // More than one tick since the last: the work of the last overran.
        overruns += now.wrapping_sub(seen) - 1;
        seen = now;
        // The inputs are hidden from the optimizer before the clock starts.
        let (m, s) = (black_box(m), black_box(s));
        match clock::uninterrupted(|| core.step(m, s)) {
            (out, Some(n)) => {
                median.add(n);
                max = max.max(n);
                out
            }
            (out, None) => {
                interrupted += 1;
                out
            }
        }
    });
    Figures {
        report,
        p50: median.get(),
        max,
        stack,
        overruns,
        interrupted,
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
    // The counter's resolution: a step's figure is good to one count.
    say!(
        "counter: {}, {} instructions per 1000 counts",
        firmware::COUNTER,
        board::instructions(1000)
    );
    let literal = run(Form::Literal);
    let chain_rule = run(Form::ChainRule);
    let mut passed = true;
    for (name, f) in [("literal", &literal), ("chain-rule", &chain_rule)] {
        let r = &f.report;
        say!(
            "{name}: tracking error {:.6} m -> {:.6} m, peak |tau| {:.3} N m, overruns {}, steps interrupted {}",
            r.tracking_error[0],
            r.tracking_error[1],
            r.peak_tau,
            f.overruns,
            f.interrupted
        );
        say!(
            "{name}: instructions per step p50 {} (max {}), stack of one step {} bytes",
            f.p50.unwrap_or(0),
            f.max,
            f.stack
        );
        passed &=
            r.passed() && f.p50.is_some() && u64::from(f.overruns + f.interrupted) <= TICKS / 100;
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
