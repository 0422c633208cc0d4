//! Hardware-in-the-loop over iceoryx2 shared memory: each agent's controller runs as its own
//! process (`sim-host agent`) and talks to the host only through the `shared` messages.
//!
//! - [`shm`]: the shared-memory layer's base (the run's names and iceoryx2 configuration, one
//!   node per process, `/dev/shm`'s room and clean-up, the set-up error); [`link`]: the ports
//!   both sides share on it (blackboards, topics, announcements), set up once before the loop,
//!   as in iceoryx2's own examples; [`wake`]: how the processes wait for and wake each other
//!   (iceoryx2 events, or doorbells in shared memory: futex, spin, busy).
//! - [`agent`]: the controller process's loop; its controller is the core, or (`pil_host`) the
//!   firmware image under QEMU behind a serial link (processor in the loop).
//! - [`host`]: the host's [`sim::ControllerBank`] for `lockstep` and `realtime`, built from
//!   [`health`] (one state machine per agent: healthy, late, lost, restarted) and
//!   [`supervisor`] (the agent processes).
//! - `inject` (feature `fault-injection`, test builds only): faults injected on purpose.
#![warn(missing_docs)]

pub mod agent;
pub mod health;
pub mod host;
#[cfg(feature = "fault-injection")]
pub mod inject;
pub mod inspect;
pub mod link;
pub mod peer;
pub mod private;
pub mod shm;
pub mod supervisor;
pub mod wake;

pub use host::{Hil, HilError, HilOptions, RunFiles};

/// The torque the host applies to a plant whose controller is lost: a joint brake
/// τ = −D q̇ with D = [`BRAKE_DAMPING`] N m s/rad. It only removes energy, needs no model, and is
/// what a drive's safe-torque-off with dynamic braking does.
pub const BRAKE_DAMPING: f64 = 2.0;

/// The brake torque for joint rates `q_dot`.
pub fn brake(q_dot: [f64; 2]) -> [f64; 2] {
    [-BRAKE_DAMPING * q_dot[0], -BRAKE_DAMPING * q_dot[1]]
}
