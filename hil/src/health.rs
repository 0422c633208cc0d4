//! One agent as the host sees it: a state machine over the run, and what the host applies to
//! its plant in each state.
//!
//! ```text
//!   Healthy ──no output by the deadline──► Late(1) ─► … ─► Late(n) ──n = lost_after──► Lost
//!      ▲  ▲                                  │                                          │
//!      │  └──────────── an output ───────────┘            process gone / no answer ─────┤
//!      │                                                                                │
//!      └──── its first output ──── Restarted ◄──── restarted (`--restart-faulted`) ◄────┘
//! ```

use crate::inspect::BadOutput;
use shared::{Faults, Measurement, StepOutput};
use shm::Output;

/// An agent's answer to the tick under way, as the host judged it.
// Kept inline in the slot: boxing the large variant would allocate on every tick.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Answer {
    /// Well formed: it may be applied.
    Good(Output),
    /// Refused by [`crate::inspect::inspect`]: nothing of it is applied.
    Bad(BadOutput),
}

/// Where an agent stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Health {
    /// Answering on time.
    Healthy,
    /// Realtime: this many consecutive ticks without an output by the collection deadline.
    Late(u32),
    /// Given up on: its plant gets the brake, its neighbours hold its last sample.
    Lost,
    /// A new process replaced a lost one and has not answered yet.
    Restarted,
}

/// One agent's state, its answer for the tick under way, and the last output it sent.
#[derive(Clone, Debug)]
pub struct AgentSlot {
    health: Health,
    /// Its process's incarnation: 0, +1 per restart.
    incarnation: u32,
    /// The process admitted for the current incarnation (the first to announce itself).
    admitted: Option<u32>,
    answer: Option<Answer>,
    held: Option<StepOutput<f64>>,
}

impl Default for AgentSlot {
    fn default() -> Self {
        Self {
            health: Health::Healthy,
            incarnation: 0,
            admitted: None,
            answer: None,
            held: None,
        }
    }
}

impl AgentSlot {
    /// Keeps `a` as its answer for the tick under way, or refuses it: a second answer for the
    /// same tick is a duplicate, and a refused answer stays refused (a later good one does not
    /// undo the fault). Returns why `a` was refused, if it was.
    pub fn answered(&mut self, a: Answer) -> Result<(), BadOutput> {
        let a = match self.answer {
            None => a,
            Some(_) => Answer::Bad(BadOutput::Duplicate),
        };
        if !matches!(self.answer, Some(Answer::Bad(_))) {
            self.answer = Some(a);
        }
        match a {
            Answer::Good(_) => Ok(()),
            Answer::Bad(reason) => Err(reason),
        }
    }

    /// Whether the host still waits for its answer to the tick under way.
    pub fn awaited(&self) -> bool {
        self.expected() && self.answer.is_none()
    }

    /// Its answer for the tick under way, if it came; the slot is ready for the next tick.
    pub fn take_answer(&mut self) -> Option<Answer> {
        self.answer.take()
    }

    /// Its state.
    pub fn health(&self) -> Health {
        self.health
    }

    /// Whether the host still expects its answers.
    pub fn expected(&self) -> bool {
        self.health != Health::Lost
    }

    /// Takes its answer for this tick: the output applied, and the faults it reported. It
    /// becomes the output held if a later one is missing.
    pub fn accept(&mut self, o: &Output) -> (StepOutput<f64>, Faults) {
        self.health = Health::Healthy;
        self.held = Some(o.output);
        (o.output, o.status.faults)
    }

    /// It answered, but with an output the host refused: the held torque goes on, no sample.
    pub fn refused(&mut self, m: &Measurement<f64>) -> (StepOutput<f64>, Faults) {
        self.health = Health::Healthy;
        (self.held_output(m), Faults::BAD_OUTPUT)
    }

    /// Realtime: no answer by the deadline. The held torque goes on; how many ticks in a row.
    pub fn late(&mut self, m: &Measurement<f64>) -> (StepOutput<f64>, Faults, u32) {
        let n = match self.health {
            Health::Late(n) => n + 1,
            _ => 1,
        };
        self.health = Health::Late(n);
        (self.held_output(m), Faults::LATE, n)
    }

    /// A late tick that happened during a host stall: held torque, no count.
    pub fn held(&self, m: &Measurement<f64>) -> (StepOutput<f64>, Faults) {
        (self.held_output(m), Faults::LATE)
    }

    /// Declares it lost.
    pub fn lose(&mut self) {
        self.health = Health::Lost;
    }

    /// A new process stands in for it; healthy again at its first answer.
    pub fn restart(&mut self) {
        self.health = Health::Restarted;
        self.incarnation += 1;
        self.admitted = None;
    }

    /// Hears that process `pid` of incarnation `incarnation` (of the run's session) means to be
    /// this agent: `true` if it is the admitted one (the first of the current incarnation).
    pub fn admit(&mut self, pid: u32, incarnation: u32) -> bool {
        if incarnation != self.incarnation {
            return false;
        }
        *self.admitted.get_or_insert(pid) == pid
    }

    /// Whether a process of the current incarnation announced itself and was admitted.
    pub fn is_admitted(&self) -> bool {
        self.admitted.is_some()
    }

    /// Whether an output from process `pid` may be this agent's: the admitted process's, or
    /// any while none is admitted yet (its announcement may come after its first output).
    pub fn from_admitted(&self, pid: u32) -> bool {
        self.admitted.is_none_or(|p| p == pid)
    }

    /// Its process's incarnation (what its outputs must carry).
    pub fn incarnation(&self) -> u32 {
        self.incarnation
    }

    /// What a lost agent's plant gets: the held telemetry with the brake torque.
    pub fn braked(&self, m: &Measurement<f64>) -> (StepOutput<f64>, Faults) {
        let mut o = self.held_output(m);
        o.command.tau = crate::brake(m.q_dot);
        (o, Faults::LOST)
    }

    /// The last output it sent (zero before its first), stamped for the tick of `m`.
    fn held_output(&self, m: &Measurement<f64>) -> StepOutput<f64> {
        let mut o = self.held.unwrap_or_else(|| sim::bank::idle_output(m.agent));
        o.command.tick = m.tick;
        o
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::{AgentId, AgentStatus};

    fn measurement() -> Measurement<f64> {
        Measurement {
            tick: 7,
            t: 0.007,
            q: [0.1, 0.2],
            q_dot: [1.5, -0.25],
            x: [0.6, 0.5],
            agent: AgentId::from_index(2),
            reserved: Default::default(),
        }
    }

    fn answer(tau: [f64; 2]) -> Output {
        let mut output = sim::bank::idle_output(AgentId::from_index(2));
        output.command.tau = tau;
        output.telemetry.xh = [0.3, 0.4];
        Output {
            output,
            status: AgentStatus::default(),
        }
    }

    #[test]
    fn a_second_answer_is_a_duplicate_and_a_refusal_is_never_undone() {
        let mut slot = AgentSlot::default();
        assert_eq!(slot.answered(Answer::Good(answer([1.0, 2.0]))), Ok(()));
        let again = slot.answered(Answer::Good(answer([3.0, 4.0])));
        assert_eq!(again, Err(BadOutput::Duplicate));
        assert_eq!(slot.take_answer(), Some(Answer::Bad(BadOutput::Duplicate)));
        let bad = BadOutput::Faults { bits: 16 };
        assert_eq!(slot.answered(Answer::Bad(bad)), Err(bad));
        assert_eq!(
            slot.answered(Answer::Good(answer([1.0, 2.0]))),
            Err(BadOutput::Duplicate)
        );
        assert_eq!(
            slot.take_answer(),
            Some(Answer::Bad(bad)),
            "the first refusal stays"
        );
    }

    #[test]
    fn a_lost_agent_gets_the_brake_and_keeps_its_last_telemetry() {
        let m = measurement();
        let mut slot = AgentSlot::default();
        slot.accept(&answer([5.0, 6.0]));
        slot.lose();
        assert!(!slot.expected());
        let (o, f) = slot.braked(&m);
        assert_eq!(
            o.command.tau,
            [-2.0 * 1.5, 2.0 * 0.25],
            "tau = -D q_dot with D = 2 N m s/rad"
        );
        assert_eq!(
            (o.command.tick, o.telemetry.xh, f),
            (7, [0.3, 0.4], Faults::LOST)
        );
        assert_eq!(AgentSlot::default().braked(&m).0.command.tau, [-3.0, 0.5]);
    }

    #[test]
    fn late_ticks_count_up_hold_the_torque_and_an_answer_ends_them() {
        let m = measurement();
        let mut slot = AgentSlot::default();
        slot.accept(&answer([5.0, 6.0]));
        assert_eq!(slot.late(&m).2, 1);
        let (o, f, n) = slot.late(&m);
        assert_eq!((o.command.tau, f, n), ([5.0, 6.0], Faults::LATE, 2));
        assert_eq!(slot.health(), Health::Late(2));
        slot.accept(&answer([1.0, 1.0]));
        assert_eq!(slot.health(), Health::Healthy);
        assert_eq!(slot.late(&m).2, 1, "the count starts again");
    }

    #[test]
    fn a_restarted_agent_is_healthy_at_its_first_answer() {
        let mut slot = AgentSlot::default();
        slot.lose();
        slot.restart();
        assert_eq!(slot.health(), Health::Restarted);
        assert!(slot.expected());
        slot.accept(&answer([0.0; 2]));
        assert_eq!(slot.health(), Health::Healthy);
    }
}
