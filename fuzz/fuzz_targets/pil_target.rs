//! The firmware's side of the PIL link (firmware/src/bin/pil.rs): whatever bytes the
//! host sends, with whatever timer ticks between them, `pil::Target` never panics and keeps what
//! pil/src/lib.rs and pil/src/target.rs say of it. Every frame the decoder ends (a message or an
//! error) goes to `Target::receive`, and every answer is checked against a model of the
//! conversation that runs its own controller from the same set-up:
//! - a hello of our version starts a new session (controller, sequence and counters go, the
//!   timer runs on) and is answered with the capacity; another version is refused;
//! - a set-up is answered `Ready` exactly when the core accepts it, and only after a hello and
//!   before any other set-up (else `OutOfOrder`); a step before a set-up is `OutOfOrder`;
//! - a step runs at the next tick, a newer one replacing one not yet run; a repeated sequence
//!   number is counted and never applied, and answered with its reply again if that was the
//!   last; a skipped one is counted and applied; the replies carry the core's results bit for
//!   bit, as the model's own controller computes them from the steps it should have run;
//! - after `SAFE_AFTER_TICKS` ticks without a good frame a running target goes safe, once, with
//!   zero torque until a step runs;
//! - the torque is always finite: the last step's, zero before the first and when safe; every
//!   answer fits a frame; the counters count what their docs say.
//!
//! Input: `project_fuzz::ops`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pil::{
    Core, Decoder, FrameError, FromTarget, Refusal, Reply, Step, Target, TargetStatus, ToTarget,
    MAX_FRAME, SAFE_AFTER_TICKS, VERSION,
};
use project_fuzz::{line_bytes, ops, Op};
use shared::MAX_NEIGHBOURS;

/// The firmware's controller size (firmware/src/bin/pil.rs).
const N: usize = MAX_NEIGHBOURS;
/// The float of the target modelled: a Cortex-M4F's (the f64 target differs only in the type).
type F = f32;

fuzz_target!(|data: &[u8]| {
    let mut target = Target::<F, N>::default();
    let mut model = Model::default();
    let mut decoder = Decoder::default();
    assert_eq!(target.torque(), [0.0; 2], "zero before the first step");
    for op in ops(data) {
        match op {
            Op::Raw(_) | Op::Framed(_) => {
                for &b in line_bytes(op).iter() {
                    if let Some(frame) = decoder.push::<ToTarget<F>>(b) {
                        let expected = model.receive(frame.clone());
                        let got = target.receive(frame);
                        same(&got, &expected);
                        model.check(&target);
                    }
                }
            }
            Op::Tick {
                ticks,
                instructions,
            } => {
                for _ in 0..ticks {
                    let expected = model.tick(instructions);
                    let got = target.tick(|run| (run(), instructions));
                    same(&got, &expected);
                    model.check(&target);
                }
            }
            Op::Overrun => {
                target.overran();
                model.status.overruns += 1;
                model.check(&target);
            }
        }
    }
});

/// What the target should be: the conversation as the docs state it, with a controller of its
/// own built from the same set-up.
#[derive(Default)]
struct Model {
    hello: bool,
    core: Option<Core<F, N>>,
    last_seq: u32,
    pending: Option<Step<F>>,
    silent_ticks: u32,
    safe: bool,
    tick: u64,
    tau: [F; 2],
    last_reply: Option<Reply<F>>,
    status: TargetStatus,
}

impl Model {
    /// The answer to `frame`.
    fn receive(&mut self, frame: Result<ToTarget<F>, FrameError>) -> Option<FromTarget<F>> {
        let Ok(msg) = frame else {
            self.status.frame_errors += 1;
            return None;
        };
        self.silent_ticks = 0;
        match msg {
            ToTarget::Hello { version } if version == VERSION => {
                *self = Self {
                    hello: true,
                    tick: self.tick,
                    ..Self::default()
                };
                Some(FromTarget::Hello {
                    version: VERSION,
                    capacity: N as u16,
                    float_bytes: 4,
                })
            }
            ToTarget::Hello { version } => Some(FromTarget::Refused(Refusal::Version(version))),
            ToTarget::Setup(setup) => {
                if !self.hello || self.core.is_some() {
                    return Some(FromTarget::Refused(Refusal::OutOfOrder));
                }
                match setup.agent::<N>() {
                    Ok(core) => {
                        self.core = Some(core);
                        Some(FromTarget::Ready)
                    }
                    Err(_) => Some(FromTarget::Refused(Refusal::Config)),
                }
            }
            ToTarget::Step(_) if self.core.is_none() => {
                Some(FromTarget::Refused(Refusal::OutOfOrder))
            }
            ToTarget::Step(step) if step.seq <= self.last_seq => {
                self.status.duplicates += 1;
                let last = self.last_reply.filter(|r| r.seq == step.seq)?;
                Some(FromTarget::Reply(Reply {
                    status: self.status,
                    ..last
                }))
            }
            ToTarget::Step(step) => {
                if step.seq - self.last_seq > 1 {
                    self.status.gaps += 1;
                }
                self.last_seq = step.seq;
                self.pending = Some(step);
                None
            }
        }
    }

    /// The answer to a timer tick.
    fn tick(&mut self, instructions: u32) -> Option<FromTarget<F>> {
        self.tick += 1;
        // Before a set-up nothing runs and nothing is silent.
        let core = self.core.as_mut()?;
        let Some(step) = self.pending.take() else {
            if self.safe {
                return None;
            }
            self.silent_ticks += 1;
            if self.silent_ticks < SAFE_AFTER_TICKS {
                return None;
            }
            self.safe = true;
            self.tau = [0.0; 2];
            self.status.safe_entries += 1;
            return Some(FromTarget::Safe {
                at_tick: self.tick,
                silent_ticks: SAFE_AFTER_TICKS,
            });
        };
        let result = core.step(&step.measurement, &step.samples);
        self.safe = false;
        self.status.step_instructions = instructions;
        if let Ok(out) = &result {
            assert!(
                out.command.tau.iter().all(|t| t.is_finite()),
                "the core let a non-finite torque out: {out:?}"
            );
            self.tau = out.command.tau;
        }
        let reply = Reply {
            seq: step.seq,
            result: result.map_err(|e| e.fault()),
            status: self.status,
        };
        self.last_reply = Some(reply);
        Some(FromTarget::Reply(reply))
    }

    /// What the target shows is what the model holds.
    fn check(&self, target: &Target<F, N>) {
        let tau = target.torque();
        assert!(tau.iter().all(|t| t.is_finite()), "torque {tau:?}");
        assert_eq!(
            tau.map(f32::to_bits),
            self.tau.map(f32::to_bits),
            "the torque is the last step's, zero before the first and when safe"
        );
        assert_eq!(target.is_safe(), self.safe);
        if target.is_safe() {
            assert_eq!(tau, [0.0; 2], "safe means zero torque");
        }
        assert_eq!(target.status(), self.status);
    }
}

/// The target's answer is the model's, bit for bit (floats compared by their frames: NaN is not
/// equal to itself), and it fits a frame.
fn same(got: &Option<FromTarget<F>>, expected: &Option<FromTarget<F>>) {
    let frame = |m: &FromTarget<F>| {
        let mut out = [0u8; MAX_FRAME];
        let len = pil::encode(m, &mut out)
            .unwrap_or_else(|e| panic!("the answer {m:?} does not fit a frame: {e}"));
        out[..len].to_vec()
    };
    let same = match (got, expected) {
        (Some(g), Some(e)) => frame(g) == frame(e),
        (None, None) => true,
        _ => false,
    };
    assert!(same, "the target answered {got:?}, expected {expected:?}");
}
