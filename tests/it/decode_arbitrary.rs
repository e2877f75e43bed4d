//! Stable-toolchain twin of the `cargo fuzz` target `fuzz/fuzz_targets/decode.rs`: decodes
//! arbitrary and mutated bytes as every message, as whole frames and as payloads behind a
//! valid header. Nothing may panic; whatever decodes re-encodes to a frame that decodes to
//! the same bytes. `PROTO_FUZZ_CASES` sets the number of cases (default 4096 per test).

use proptest::prelude::*;
use proto::samples;
use proto::wire::{self, MessageKind};

fn cases() -> u32 {
    std::env::var("PROTO_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(4096)
}

fn round_trip(frame: &[u8]) {
    if let Ok((h, m)) = wire::decode_any(frame) {
        if let wire::AnyMessage::Weights(w) = &m {
            let _ = w.verify();
        }
        let again = wire::encode_any(&m, h.sequence, h.stream_id).expect("decoded message encodes");
        let (_, m2) = wire::decode_any(&again).expect("re-encoded frame decodes");
        assert_eq!(
            wire::encode_any(&m2, h.sequence, h.stream_id).unwrap(),
            again
        );
    }
}

fn check(data: &[u8]) {
    round_trip(data);
    for kind in MessageKind::ALL {
        round_trip(&wire::frame_raw_payload(kind, data));
    }
}

fn seeds() -> Vec<Vec<u8>> {
    let p = |f: Vec<u8>| f[wire::HEADER_LEN..].to_vec();
    vec![
        p(wire::encode(&samples::transition_batch(), 0, 0).unwrap()),
        p(wire::encode(&samples::task(), 0, 0).unwrap()),
        p(wire::encode(&samples::weights_small(), 0, 0).unwrap()),
        p(wire::encode(&samples::summary(), 0, 0).unwrap()),
        p(wire::encode(&samples::telemetry(), 0, 0).unwrap()),
        p(wire::encode(&samples::heartbeat(), 0, 0).unwrap()),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic(data in proptest::collection::vec(any::<u8>(), 0..2048)) {
        check(&data);
    }

    #[test]
    fn mutated_valid_payloads_never_panic(
        seed in 0usize..6,
        edits in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8),
        cut in any::<usize>(),
    ) {
        let mut d = seeds()[seed].clone();
        for (i, b) in edits {
            let n = d.len();
            d[i % n] = b;
        }
        let keep = cut % (d.len() + 1);
        d.truncate(keep.max(d.len() / 2));
        check(&d);
    }
}
