//! Hardware-in-the-loop over iceoryx2 shared memory: each agent's controller runs as its own
//! process (`sim-host agent`) and talks to the host only through the `shared` messages. The
//! shared memory itself (names, services, doorbells, typed errors, every `unsafe` block) is the
//! `shm` crate's; this one holds none.
//!
//! - [`link`]: the ports both sides open on `shm` (each agent's boards or topics, the run's
//!   stamp, announcements, wake-ups), set up once before the loop, as in iceoryx2's own
//!   examples; [`clock`]: the host's clock as an agent on another machine sees it.
//! - [`agent`]: the controller process's loop; its controller is the core, or (`pil_host`) the
//!   firmware image under QEMU behind a serial link (processor in the loop).
//! - [`host`]: the host's [`sim::ControllerBank`] for `lockstep` and `realtime`, built from
//!   [`health`] (one state machine per agent: healthy, late, lost, restarted), [`inspect`] (the
//!   gate on every output and peer sample), [`peer`] (neighbour data peer to peer) and
//!   [`supervisor`] (the agent processes, each started with its `settings::AgentArgs`).
//! - [`request`]: the rules between a run's HIL settings, checked before anything starts.
//! - `inject` (feature `fault-injection`, test builds only): faults injected on purpose.
#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod agent;
pub mod clock;
pub mod health;
pub mod host;
#[cfg(feature = "fault-injection")]
pub mod inject;
pub mod inspect;
pub mod link;
pub mod peer;
pub mod request;
pub mod supervisor;

pub use host::{Hil, HilError, HilOptions, RunFiles};
pub use request::{Request, RuleError, Settled};

/// The torque the host applies to a plant whose controller is lost: a joint brake
/// τ = −D q̇ with D = [`BRAKE_DAMPING`] N m s/rad. It only removes energy, needs no model, and is
/// what a drive's safe-torque-off with dynamic braking does.
pub const BRAKE_DAMPING: f64 = 2.0;

/// The brake torque for joint rates `q_dot`.
pub fn brake(q_dot: [f64; 2]) -> [f64; 2] {
    [-BRAKE_DAMPING * q_dot[0], -BRAKE_DAMPING * q_dot[1]]
}
