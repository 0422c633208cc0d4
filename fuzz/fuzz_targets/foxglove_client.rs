//! A viewer's text messages to the live Foxglove server (telemetry/src/live.rs): any text is one
//! of the operations it offers or an error (which prints), never a panic; what it accepts holds
//! to its docs, restated here: a subscription names an advertised channel (1 to the count) with
//! a 32-bit id, and the operation read back from its own JSON is the same.
#![no_main]

use libfuzzer_sys::fuzz_target;
use telemetry::live::{client_op, ClientOp};

/// The paper run's channel count in a HIL mode (run, log, transforms, scene, hil, six agents,
/// fourteen edges), as a viewer is offered.
const CHANNELS: usize = 25;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let op = match client_op(text, CHANNELS) {
        Ok(op) => op,
        Err(e) => {
            let _ = e.to_string();
            return;
        }
    };
    let again = match &op {
        ClientOp::Subscribe(pairs) => {
            for &(_, channel) in pairs {
                assert!(
                    (1..=CHANNELS as u32).contains(&channel),
                    "channel {channel}"
                );
            }
            let subs: Vec<_> = pairs
                .iter()
                .map(|(id, channel)| format!(r#"{{"id":{id},"channelId":{channel}}}"#))
                .collect();
            format!(
                r#"{{"op":"subscribe","subscriptions":[{}]}}"#,
                subs.join(",")
            )
        }
        ClientOp::Unsubscribe(ids) => {
            let ids: Vec<_> = ids.iter().map(u32::to_string).collect();
            format!(
                r#"{{"op":"unsubscribe","subscriptionIds":[{}]}}"#,
                ids.join(",")
            )
        }
    };
    assert_eq!(
        client_op(&again, CHANNELS).expect("its own JSON is accepted"),
        op
    );
});
