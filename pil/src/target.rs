//! The target's side of the link: what the firmware does with each frame and each timer tick.

use crate::{Core, FrameError, FromTarget, Refusal, Reply, Step, TargetStatus, ToTarget, VERSION};
use controller::Real;
use shared::{StepOutput, MAX_NEIGHBOURS};

/// What one step of the core gives.
pub type StepResult<F> = Result<StepOutput<F>, controller::StepError>;

/// Timer ticks without a good frame after which a running target goes safe: 100 ticks, 100 ms
/// at 1 kHz.
pub const SAFE_AFTER_TICKS: u32 = 100;

/// The conversation's state on the target, with a controller in `F` of up to `N` neighbours.
pub struct Target<F: Real, const N: usize> {
    hello: bool,
    core: Option<Core<F, N>>,
    last_seq: u32,
    pending: Option<Step<F>>,
    silent_ticks: u32,
    safe: bool,
    tick: u64,
    tau: [F; 2],
    /// The last reply, sent again when its step comes again (its reply was lost).
    last_reply: Option<Reply<F>>,
    status: TargetStatus,
}

impl<F: Real, const N: usize> Default for Target<F, N> {
    fn default() -> Self {
        Self {
            hello: false,
            core: None,
            last_seq: 0,
            pending: None,
            silent_ticks: 0,
            safe: false,
            tick: 0,
            tau: [F::zero(); 2],
            last_reply: None,
            status: TargetStatus::default(),
        }
    }
}

impl<F: Real, const N: usize> Target<F, N> {
    /// A frame (or a frame that failed its checks) arrived; returns the immediate answer, if any.
    /// A step is kept for the next timer tick; a newer one replaces an older one not yet run.
    pub fn receive(&mut self, frame: Result<ToTarget<F>, FrameError>) -> Option<FromTarget<F>> {
        let Ok(msg) = frame else {
            self.status.frame_errors += 1;
            return None;
        };
        self.silent_ticks = 0;
        match msg {
            ToTarget::Hello { version } if version == VERSION => {
                // A hello starts a new session (a host that restarted): the controller, the
                // sequence and the counters go; the timer runs on.
                *self = Self {
                    hello: true,
                    tick: self.tick,
                    ..Self::default()
                };
                Some(FromTarget::Hello {
                    version: VERSION,
                    capacity: N.min(MAX_NEIGHBOURS) as u16,
                    float_bytes: core::mem::size_of::<F>() as u8,
                })
            }
            ToTarget::Hello { version } => Some(FromTarget::Refused(Refusal::Version(version))),
            ToTarget::Setup(s) if self.hello && self.core.is_none() => match s.agent::<N>() {
                Ok(core) => {
                    self.core = Some(core);
                    Some(FromTarget::Ready)
                }
                Err(_) => Some(FromTarget::Refused(Refusal::Config)),
            },
            ToTarget::Setup(_) => Some(FromTarget::Refused(Refusal::OutOfOrder)),
            ToTarget::Step(_) if self.core.is_none() => {
                Some(FromTarget::Refused(Refusal::OutOfOrder))
            }
            ToTarget::Step(step) => {
                if step.seq <= self.last_seq {
                    // A repeated frame: never applied twice. The host repeats a step whose reply
                    // it did not get: that reply goes again.
                    self.status.duplicates += 1;
                    return self.last_reply.filter(|r| r.seq == step.seq).map(|r| {
                        FromTarget::Reply(Reply {
                            status: self.status,
                            ..r
                        })
                    });
                } else {
                    if step.seq != self.last_seq + 1 {
                        self.status.gaps += 1;
                    }
                    self.last_seq = step.seq;
                    self.pending = Some(step);
                }
                None
            }
        }
    }

    /// The timer ticked: runs the waiting step, if any, through `timed` (which runs the step it
    /// is given and returns its result and the instructions it took), else counts the silence
    /// and goes safe after [`SAFE_AFTER_TICKS`].
    pub fn tick(
        &mut self,
        timed: impl FnOnce(&mut dyn FnMut() -> StepResult<F>) -> (StepResult<F>, u32),
    ) -> Option<FromTarget<F>> {
        self.tick += 1;
        let (Some(core), Some(step)) = (self.core.as_mut(), self.pending.take()) else {
            if self.core.is_some() && !self.safe {
                self.silent_ticks += 1;
                if self.silent_ticks >= SAFE_AFTER_TICKS {
                    self.safe = true;
                    self.tau = [F::zero(); 2];
                    self.status.safe_entries += 1;
                    return Some(FromTarget::Safe {
                        at_tick: self.tick,
                        silent_ticks: self.silent_ticks,
                    });
                }
            }
            return None;
        };
        let (result, instructions) = timed(&mut || core.step(&step.measurement, &step.samples));
        self.safe = false;
        self.status.step_instructions = instructions;
        let result = match result {
            Ok(out) => {
                self.tau = out.command.tau;
                Ok(out)
            }
            Err(e) => Err(e.fault()),
        };
        let reply = Reply {
            seq: step.seq,
            result,
            status: self.status,
        };
        self.last_reply = Some(reply);
        Some(FromTarget::Reply(reply))
    }

    /// An overrun: the timer interrupt came before the previous tick's work was done.
    pub fn overran(&mut self) {
        self.status.overruns += 1;
    }

    /// The torque to command now: the last step's, zero before the first and when safe.
    pub fn torque(&self) -> [F; 2] {
        self.tau
    }

    /// Whether the target is in its safe state (zero torque) after a silent link.
    pub fn is_safe(&self) -> bool {
        self.safe
    }

    /// The counters.
    pub fn status(&self) -> TargetStatus {
        self.status
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Setup, TargetStatus};
    use controller::{fixtures, Form, Link, Plausible};
    use shared::{AgentId, Measurement, NeighbourSample};

    fn setup() -> Setup<f32> {
        setup_in()
    }

    /// The set-up, in `F`.
    fn setup_in<F: Real>() -> Setup<F> {
        let c = |x: f64| -> F { controller::nalgebra::convert(x) };
        Setup {
            id: AgentId::from_index(0),
            arm: fixtures::arm().cast(),
            trajectory: fixtures::circle().ticked_as(1e-3),
            gains: fixtures::gains().cast(),
            form: Form::Literal,
            period: c(1e-3),
            min_det: c(1e-6),
            plausible: Plausible {
                position: c(10.0),
                rate: c(100.0),
            },
            theta_k_box: None,
            d_dot_gain: c(1.0),
            links: [Link {
                from: AgentId::from_index(1),
                w: c(0.5),
                gamma1: c(1.0),
                gamma2: c(0.5),
            }]
            .into_iter()
            .collect(),
            xh0: [c(0.9), c(1.2)],
            theta_k0: [c(1.1), c(0.9)],
            theta_d0: [c(0.4), c(0.6)],
        }
    }

    fn step(seq: u32, tick: u64) -> ToTarget<f32> {
        ToTarget::Step(Step {
            seq,
            measurement: Measurement {
                tick,
                t: tick as f32 * 1e-3,
                q: [0.3, 1.2],
                q_dot: [0.0; 2],
                x: [0.9, 1.2],
                agent: AgentId::from_index(0),
                reserved: Default::default(),
            },
            samples: [NeighbourSample {
                sent_tick: tick as i64 - 1,
                sent_t: 0.0,
                dxh: [0.0; 2],
                dxh_dot: [0.0; 2],
                from: AgentId::from_index(1),
                reserved: Default::default(),
            }]
            .into_iter()
            .collect(),
        })
    }

    fn counted(f: &mut dyn FnMut() -> StepResult<f32>) -> (StepResult<f32>, u32) {
        (f(), 1)
    }

    fn running() -> Target<f32, 4> {
        let mut t = Target::<f32, 4>::default();
        assert!(matches!(
            t.receive(Ok(ToTarget::Hello { version: VERSION })),
            Some(FromTarget::Hello {
                capacity: 4,
                float_bytes: 4,
                ..
            })
        ));
        assert_eq!(
            t.receive(Ok(ToTarget::Setup(setup()))),
            Some(FromTarget::Ready)
        );
        t
    }

    fn reply(r: Option<FromTarget<f32>>) -> Reply<f32> {
        match r {
            Some(FromTarget::Reply(r)) => r,
            other => panic!("expected a reply, got {other:?}"),
        }
    }

    #[test]
    fn the_setup_builds_the_same_agent_it_was_taken_from() {
        let s = setup();
        let agent = s.agent::<4>().unwrap();
        assert_eq!(Setup::of(&agent), s);
    }

    #[test]
    fn a_step_runs_at_the_next_tick_and_its_reply_carries_the_core_s_output() {
        let mut t = running();
        assert_eq!(t.receive(Ok(step(1, 0))), None);
        let r = reply(t.tick(counted));
        assert_eq!(r.seq, 1);
        let mut core = setup().agent::<4>().unwrap();
        let ToTarget::Step(s) = step(1, 0) else {
            unreachable!()
        };
        assert_eq!(r.result, Ok(core.step(&s.measurement, &s.samples).unwrap()));
        assert_eq!(r.status.step_instructions, 1);
        assert_eq!(t.tick(counted), None, "nothing waiting, nothing sent");
    }

    #[test]
    fn a_duplicate_is_counted_never_applied_and_answered_with_its_reply_again() {
        let mut t = running();
        t.receive(Ok(step(1, 0)));
        let first = reply(t.tick(counted));
        let again = reply(t.receive(Ok(step(1, 0))));
        assert_eq!((again.seq, again.result), (first.seq, first.result));
        assert_eq!(again.status.duplicates, 1);
        assert_eq!(t.tick(counted), None, "the repeated step is not run");
        // A step repeated before it ran: counted, and its one reply comes at the tick.
        t.receive(Ok(step(2, 1)));
        assert_eq!(t.receive(Ok(step(2, 1))), None);
        assert_eq!(reply(t.tick(counted)).seq, 2);
        assert_eq!(t.tick(counted), None);
        assert_eq!(t.status().duplicates, 2);
        // An older one: counted, not answered.
        assert_eq!(t.receive(Ok(step(1, 0))), None);
        assert_eq!(t.status().duplicates, 3);
        t.receive(Ok(step(4, 3)));
        let fourth = reply(t.tick(counted));
        assert_eq!((fourth.seq, fourth.status.gaps), (4, 1));
        assert_ne!(first.result, fourth.result);
    }

    #[test]
    fn a_corrupt_frame_is_counted_and_changes_nothing() {
        let mut t = running();
        assert_eq!(t.receive(Err(FrameError::Crc)), None);
        assert_eq!(t.status().frame_errors, 1);
        assert_eq!(t.tick(counted), None);
    }

    #[test]
    fn steps_before_a_setup_and_a_second_setup_are_refused() {
        let mut t = Target::<f32, 4>::default();
        let refused = Some(FromTarget::Refused(Refusal::OutOfOrder));
        assert_eq!(
            t.receive(Ok(ToTarget::Setup(setup()))),
            refused,
            "no hello yet"
        );
        t.receive(Ok(ToTarget::Hello { version: VERSION }));
        assert_eq!(t.receive(Ok(step(1, 0))), refused);
        t.receive(Ok(ToTarget::Setup(setup())));
        assert_eq!(t.receive(Ok(ToTarget::Setup(setup()))), refused);
        assert_eq!(
            Target::<f32, 4>::default().receive(Ok(ToTarget::Hello { version: 99 })),
            Some(FromTarget::Refused(Refusal::Version(99)))
        );
    }

    #[test]
    fn a_hello_starts_a_new_session() {
        let mut t = running();
        t.receive(Ok(step(1, 0)));
        reply(t.tick(counted));
        t.receive(Ok(step(1, 0)));
        assert_eq!(t.status().duplicates, 1);
        t.receive(Ok(ToTarget::Hello { version: VERSION }));
        assert_eq!(t.status(), TargetStatus::default());
        assert_eq!(
            t.receive(Ok(step(1, 0))),
            Some(FromTarget::Refused(Refusal::OutOfOrder))
        );
        assert_eq!(
            t.receive(Ok(ToTarget::Setup(setup()))),
            Some(FromTarget::Ready)
        );
        t.receive(Ok(step(1, 0)));
        assert_eq!(
            reply(t.tick(counted)).seq,
            1,
            "sequence numbers start again"
        );
    }

    #[test]
    fn an_invalid_setup_is_refused() {
        let mut t = Target::<f32, 4>::default();
        t.receive(Ok(ToTarget::Hello { version: VERSION }));
        let mut s = setup();
        s.gains.k3 = -1.0;
        assert_eq!(
            t.receive(Ok(ToTarget::Setup(s))),
            Some(FromTarget::Refused(Refusal::Config))
        );
    }

    #[test]
    fn a_silent_link_makes_the_target_safe_within_safe_after_ticks_and_a_step_ends_it() {
        let mut t = running();
        t.receive(Ok(step(1, 0)));
        let r = reply(t.tick(counted));
        assert_ne!(r.result.unwrap().command.tau, [0.0; 2]);
        assert_ne!(t.torque(), [0.0; 2]);
        for i in 1..SAFE_AFTER_TICKS {
            assert_eq!(t.tick(counted), None, "silent tick {i}");
            assert!(!t.is_safe());
        }
        assert_eq!(
            t.tick(counted),
            Some(FromTarget::Safe {
                at_tick: 1 + u64::from(SAFE_AFTER_TICKS),
                silent_ticks: SAFE_AFTER_TICKS
            })
        );
        assert!(t.is_safe());
        assert_eq!(t.torque(), [0.0; 2]);
        assert_eq!(t.tick(counted), None, "said once");
        t.receive(Ok(step(2, 1)));
        reply(t.tick(counted));
        assert!(!t.is_safe());
        assert_eq!(t.status().safe_entries, 1);
    }

    #[test]
    fn an_f64_target_says_so_and_runs_the_f64_core_bit_for_bit() {
        let mut t = Target::<f64, 4>::default();
        assert!(matches!(
            t.receive(Ok(ToTarget::Hello { version: VERSION })),
            Some(FromTarget::Hello { float_bytes: 8, .. })
        ));
        assert_eq!(
            t.receive(Ok(ToTarget::Setup(setup_in()))),
            Some(FromTarget::Ready)
        );
        let ToTarget::Step(s) = step(1, 0) else {
            unreachable!()
        };
        let s = Step {
            seq: s.seq,
            measurement: s.measurement.map(f64::from),
            samples: s.samples.iter().map(|x| x.map(f64::from)).collect(),
        };
        t.receive(Ok(ToTarget::Step(s.clone())));
        let Some(FromTarget::Reply(r)) = t.tick(|f| (f(), 1)) else {
            panic!("a reply")
        };
        let mut core = setup_in::<f64>().agent::<4>().unwrap();
        assert_eq!(r.result, Ok(core.step(&s.measurement, &s.samples).unwrap()));
    }
}
