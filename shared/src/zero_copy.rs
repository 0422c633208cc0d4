//! The messages may cross iceoryx2 shared memory: every one is `#[repr(C)]`, `Copy`, and holds
//! only numbers and fixed-size arrays of numbers (no pointers, no handles, no `Drop`), which is
//! what `ZeroCopySend` requires. The derive macro does the same for non-generic types.
#![allow(unsafe_code)]

use super::*;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

// SAFETY (all impls): `#[repr(C)]`, self-contained plain data as stated above; generic
// parameters are required to be `ZeroCopySend` themselves.
unsafe impl ZeroCopySend for AgentId {}
unsafe impl ZeroCopySend for AgentStatus {}
unsafe impl ZeroCopySend for FirmwareStatus {}
unsafe impl ZeroCopySend for LinkCounters {}
unsafe impl ZeroCopySend for Faults {}
unsafe impl ZeroCopySend for Session {}
unsafe impl ZeroCopySend for Announce {}
unsafe impl ZeroCopySend for PeerStatus {}
unsafe impl<F: ZeroCopySend> ZeroCopySend for Measurement<F> {}
unsafe impl<F: ZeroCopySend> ZeroCopySend for NeighbourSample<F> {}
unsafe impl<F: ZeroCopySend> ZeroCopySend for Command<F> {}
unsafe impl<F: ZeroCopySend> ZeroCopySend for Telemetry<F> {}
unsafe impl<F: ZeroCopySend> ZeroCopySend for StepOutput<F> {}
unsafe impl<F: ZeroCopySend> ZeroCopySend for AgentInput<F> {}
unsafe impl<F: ZeroCopySend> ZeroCopySend for AgentOutput<F> {}
unsafe impl<F: ZeroCopySend> ZeroCopySend for PeerSample<F> {}
