//! The messages may cross iceoryx2 shared memory. `ZeroCopySend` asks for a `#[repr(C)]`,
//! self-contained type: no pointers, no handles, no `Drop`, the same meaning in every process.
//! The compiler proves what it can of that: every message is `Copy` (no `Drop`) and derives
//! zerocopy's `FromBytes` (every field is a number or an array of numbers: no reference,
//! pointer or handle, and any bytes another process leaves are a value), `Immutable` (no
//! interior mutability) and, for the non-generic types, `IntoBytes` (no padding); the generic
//! ones are proven free of padding for both floats in [`crate::layout`]. Each impl below asks for
//! those traits in its `where` clause, so that it stops compiling if a derive goes. What the
//! source still states is the `#[repr(C)]` on each type, which fixes its layout across
//! processes.
//!
//! The generic messages are `ZeroCopySend` only for a [`WireFloat`] (`f32`, `f64`): the sealed
//! trait is what makes the proofs cover every instance.
#![allow(unsafe_code)]

use super::*;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// What the derives prove of a message: no `Drop`, any bytes a value, no interior mutability.
trait Plain: Copy + FromBytes + Immutable {}

impl<T: Copy + FromBytes + Immutable> Plain for T {}

// SAFETY: `#[repr(transparent)]` plain numbers, no padding (the bounds; module docs).
unsafe impl ZeroCopySend for AgentId where Self: Plain + IntoBytes {}
// SAFETY: `#[repr(C)]` plain numbers, no padding (the bounds; module docs).
unsafe impl ZeroCopySend for AgentStatus where Self: Plain + IntoBytes {}
// SAFETY: `#[repr(C)]` plain numbers, no padding (the bounds; module docs).
unsafe impl ZeroCopySend for FirmwareStatus where Self: Plain + IntoBytes {}
// SAFETY: `#[repr(C)]` plain numbers, no padding (the bounds; module docs).
unsafe impl ZeroCopySend for LinkCounters where Self: Plain + IntoBytes {}
// SAFETY: `#[repr(transparent)]` plain numbers, no padding (the bounds; module docs).
unsafe impl ZeroCopySend for Faults where Self: Plain + IntoBytes {}
// SAFETY: `#[repr(C)]` plain numbers, no padding (the bounds; module docs).
unsafe impl ZeroCopySend for Session where Self: Plain + IntoBytes {}
// SAFETY: `#[repr(C)]` plain numbers, no padding (the bounds; module docs).
unsafe impl ZeroCopySend for Announce where Self: Plain + IntoBytes {}
// SAFETY: `#[repr(C)]` plain numbers, no padding (the bounds; module docs).
unsafe impl ZeroCopySend for PeerStatus where Self: Plain + IntoBytes {}
// SAFETY: `#[repr(C)]` plain numbers (the bounds), no padding (`layout`).
unsafe impl<F: WireFloat> ZeroCopySend for Measurement<F> where Self: Plain {}
// SAFETY: `#[repr(C)]` plain numbers (the bounds), no padding (`layout`).
unsafe impl<F: WireFloat> ZeroCopySend for NeighbourSample<F> where
    Self: FromBytes + Immutable + Copy
{
}
// SAFETY: `#[repr(C)]` plain numbers (the bounds), no padding (`layout`).
unsafe impl<F: WireFloat> ZeroCopySend for Command<F> where Self: Plain {}
// SAFETY: `#[repr(C)]` plain numbers (the bounds), no padding (`layout`).
unsafe impl<F: WireFloat> ZeroCopySend for Telemetry<F> where Self: Plain {}
// SAFETY: `#[repr(C)]` plain numbers (the bounds), no padding (`layout`).
unsafe impl<F: WireFloat> ZeroCopySend for StepOutput<F> where Self: Plain {}
// SAFETY: `#[repr(C)]` plain numbers (the bounds), no padding (`layout`).
unsafe impl<F: WireFloat> ZeroCopySend for AgentInput<F> where Self: Plain {}
// SAFETY: `#[repr(C)]` plain numbers (the bounds), no padding (`layout`).
unsafe impl<F: WireFloat> ZeroCopySend for AgentOutput<F> where Self: Plain {}
// SAFETY: `#[repr(C)]` plain numbers (the bounds), no padding (`layout`).
unsafe impl<F: WireFloat> ZeroCopySend for PeerSample<F> where Self: Plain {}
