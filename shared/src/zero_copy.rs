//! The messages may cross iceoryx2 shared memory: every one is `#[repr(C)]`, `Copy`, and holds
//! only numbers and fixed-size arrays of numbers (no pointers, no handles, no `Drop`), which is
//! what `ZeroCopySend` requires. The derive macro does the same for non-generic types.
#![allow(unsafe_code)]

use super::*;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

// SAFETY (all impls): `#[repr(C)]`, self-contained plain data as stated above; generic
// parameters are required to be `ZeroCopySend` themselves.
// SAFETY: `#[repr(C)]` self-contained plain data (above).
unsafe impl ZeroCopySend for AgentId {}
// SAFETY: `#[repr(C)]` self-contained plain data (above).
unsafe impl ZeroCopySend for AgentStatus {}
// SAFETY: `#[repr(C)]` self-contained plain data (above).
unsafe impl ZeroCopySend for FirmwareStatus {}
// SAFETY: `#[repr(C)]` self-contained plain data (above).
unsafe impl ZeroCopySend for LinkCounters {}
// SAFETY: `#[repr(C)]` self-contained plain data (above).
unsafe impl ZeroCopySend for Faults {}
// SAFETY: `#[repr(C)]` self-contained plain data (above).
unsafe impl ZeroCopySend for Session {}
// SAFETY: `#[repr(C)]` self-contained plain data (above).
unsafe impl ZeroCopySend for Announce {}
// SAFETY: `#[repr(C)]` self-contained plain data (above).
unsafe impl ZeroCopySend for PeerStatus {}
// SAFETY: `#[repr(C)]` self-contained plain data (above).
unsafe impl<F: ZeroCopySend> ZeroCopySend for Measurement<F> {}
// SAFETY: `#[repr(C)]` self-contained plain data (above).
unsafe impl<F: ZeroCopySend> ZeroCopySend for NeighbourSample<F> {}
// SAFETY: `#[repr(C)]` self-contained plain data (above).
unsafe impl<F: ZeroCopySend> ZeroCopySend for Command<F> {}
// SAFETY: `#[repr(C)]` self-contained plain data (above).
unsafe impl<F: ZeroCopySend> ZeroCopySend for Telemetry<F> {}
// SAFETY: `#[repr(C)]` self-contained plain data (above).
unsafe impl<F: ZeroCopySend> ZeroCopySend for StepOutput<F> {}
// SAFETY: `#[repr(C)]` self-contained plain data (above).
unsafe impl<F: ZeroCopySend> ZeroCopySend for AgentInput<F> {}
// SAFETY: `#[repr(C)]` self-contained plain data (above).
unsafe impl<F: ZeroCopySend> ZeroCopySend for AgentOutput<F> {}
// SAFETY: `#[repr(C)]` self-contained plain data (above).
unsafe impl<F: ZeroCopySend> ZeroCopySend for PeerSample<F> {}
