//! The shared-memory layer of a HIL run, beneath `hil`'s ports and loops, and all of its
//! `unsafe` code:
//!
//! - [`run`]: the run's names and iceoryx2 configuration, one node per process, `/dev/shm`'s room
//!   and the run's clean-up, waiting for the host's services.
//! - [`board`]: the services (blackboards, topics, events), their makers and openers, and the
//!   ends the loops use ([`Inbox`], [`Outbox`]): a copy into and out of shared memory.
//! - [`wake`]: how the processes wait for and wake each other (iceoryx2 events, or doorbells in
//!   sealed shared memory: futex, spin, busy; model-checked with loom).
//! - [`private`]: the user's private folder and the run's locks.
//! - [`error`]: one error enum per kind of operation, each naming what it was for.
#![warn(missing_docs)]

pub mod board;
pub mod error;
pub mod private;
pub mod run;
pub mod wake;

pub use board::{Board, Freshness, Inbox, Outbox, Sequenced, Topic};
pub use error::{DoorbellError, LinkError, NoHost, PortHeld, ServiceError};
pub use run::*;
