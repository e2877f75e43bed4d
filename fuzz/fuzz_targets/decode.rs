//! Decodes arbitrary bytes as every message: as a whole frame of any kind (header checks,
//! then the payload) and, so the fuzzer reaches postcard without having to forge a CRC, as
//! the payload of each kind behind a valid header. Nothing may panic; whatever decodes must
//! re-encode to bytes that decode to the same frame.
#![no_main]

use libfuzzer_sys::fuzz_target;
use proto::wire::{self, MessageKind};

fn round_trip(frame: &[u8]) {
    if let Ok((h, m)) = wire::decode_any(frame) {
        if let wire::AnyMessage::Weights(w) = &m {
            let _ = w.verify();
        }
        let again =
            wire::encode_any(&m, h.sequence, h.stream_id).expect("a decoded message encodes");
        let (_, m2) = wire::decode_any(&again).expect("a re-encoded frame decodes");
        // compare bytes, not values: NaN floats are unequal to themselves
        assert_eq!(
            wire::encode_any(&m2, h.sequence, h.stream_id).unwrap(),
            again
        );
    }
}

fuzz_target!(|data: &[u8]| {
    round_trip(data);
    for kind in MessageKind::ALL {
        round_trip(&wire::frame_raw_payload(kind, data));
    }
});
