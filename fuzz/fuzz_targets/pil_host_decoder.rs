//! The host's side of the PIL link (pil-host/src/lib.rs reads the target's frames so): whatever
//! bytes come off the serial line, the decoder never panics, and every message it decodes is
//! encoded again by `pil::encode` and decodes to the same value, bit for bit: read as the f32
//! messages of a Cortex-M4F's firmware and as the f64 ones of a Cortex-M7's.
//!
//! Input: `project_fuzz::ops` (raw line bytes, or bodies the line frames with a valid CRC); the
//! timer's ops mean nothing here and are skipped.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pil::{Decoder, Float, FrameError, FromTarget, MAX_FRAME};
use project_fuzz::{line_bytes, ops};

fuzz_target!(|data: &[u8]| {
    read_as::<f32>(data);
    read_as::<f64>(data);
});

/// The line's bytes decoded as messages in `F`, each checked by [`round_trip`].
fn read_as<F: Float>(data: &[u8]) {
    let mut decoder = Decoder::default();
    for op in ops(data) {
        for &b in line_bytes(op).iter() {
            match decoder.push::<FromTarget<F>>(b) {
                Some(Ok(msg)) => round_trip(&msg),
                // Only the receiving side's errors: `Encode` is the sender's.
                Some(Err(e)) => assert_ne!(e, FrameError::Encode),
                None => {}
            }
        }
    }
}

/// `msg` survives encoding and decoding unchanged. Compared as the frames of the two: NaN is not
/// equal to itself, and postcard writes a float's bits, so equal frames are equal bits.
fn round_trip<F: Float>(msg: &FromTarget<F>) {
    let mut first = [0u8; MAX_FRAME];
    let len = pil::encode(msg, &mut first)
        .unwrap_or_else(|e| panic!("a decoded message does not encode again ({e}): {msg:?}"));
    let mut decoder = Decoder::default();
    let mut back = first[..len]
        .iter()
        .filter_map(|&b| decoder.push::<FromTarget<F>>(b));
    let again = match (back.next(), back.next()) {
        (Some(Ok(again)), None) => again,
        other => panic!(
            "{msg:?} encoded as {:?} decodes as {other:?}",
            &first[..len]
        ),
    };
    let mut second = [0u8; MAX_FRAME];
    let len2 = pil::encode(&again, &mut second).expect("it encoded once");
    assert_eq!(
        &first[..len],
        &second[..len2],
        "{msg:?} came back as {again:?}"
    );
    // Where the message is equal to itself (no NaN in it), equal as values too.
    #[allow(clippy::eq_op)]
    if msg == msg {
        assert_eq!(&again, msg);
    }
}
