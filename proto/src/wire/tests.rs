use super::*;
use crate::messages::*;
use crate::samples;

// Golden frames: one encoded instance of each message (sequence 7, stream
// 0x0102030405060708). A failure here means the wire format changed: if that is
// deliberate, bump SCHEMA_VERSION and re-pin with
// `cargo test -p proto --lib print_golden -- --ignored --nocapture`.
const GOLDEN_TRANSITIONS: &str = concat!(
    "5541564c0900010007000000000000000807060504030201fe010000f486bf66280201090003000000000ad7233c0ad7",
    "a33c8fc2f53c0ad7233dcccc4c3d8fc2753d295c8f3d0ad7a33deb51b83dcccccc3dae47e13d8fc2f53db81e053e295c",
    "0f3e9999193e0ad7233e7b142e3eeb51383e5c8f423ecccc4c3e3d0a573e000040bf000000bf000080be000000000000",
    "803e0000003f0000403f010000c0bf0000003f000000000000803e0000403f0000003e0000803f00000000000048410a",
    "d7233c0ad7a33c8fc2f53c0ad7233dcccc4c3d8fc2753d295c8f3d0ad7a33deb51b83dcccccc3dae47e13d8fc2f53db8",
    "1e053e295c0f3e9999193e0ad7233e7b142e3eeb51383e5c8f423ecccc4c3e3d0a573eae47613e00000081808080e0fd",
    "bf60010901030ad7233c0ad7a33c8fc2f53c0ad7233dcccc4c3d8fc2753d295c8f3d0ad7a33deb51b83dcccccc3dae47",
    "e13d8fc2f53db81e053e295c0f3e9999193e0ad7233e7b142e3eeb51383e5c8f423ecccc4c3e3d0a573eae47613e0000",
    "40bf000000bf000080be000000000000803e0000003f0000403f000000003f000000000000803e0000403f0000003e00",
    "00803f00000000000048410ad7a33c8fc2f53c0ad7233dcccc4c3d8fc2753d295c8f3d0ad7a33deb51b83dcccccc3dae",
    "47e13d8fc2f53db81e053e295c0f3e9999193e0ad7233e7b142e3eeb51383e5c8f423ecccc4c3e3d0a573eae47613e1e",
    "856b3e01000181808080e0fdbf60",
);
const GOLDEN_TASK: &str = concat!(
    "5541564c09000200070000000000000008070605040302014300000036709bbb0500b8170000000084d7774100000020",
    "5fa002420000000000004e400000000000001440010000000000e10941000000000000f03f000400effdb6f50d01cdcc",
    "cc3d00",
);
const GOLDEN_WEIGHTS: &str = concat!(
    "5541564c0900030007000000000000000807060504030201ad0000002229885607bc050316010700019401000080c000",
    "0060c0000040c0000020c0000000c00000c0bf000080bf000000bf000000000000003f0000803f0000c03f0000004000",
    "002040000040400000604000008040000090400000a0400000b0400000c0400000d0400000e0400000f0400000004100",
    "000841000010410000184100002041000028410000304100003841000040410000484100005041000058410000604197",
    "a6c99d0681808080e0fdbf6001",
);
const GOLDEN_SUMMARY: &str = concat!(
    "5541564c0900040007000000000000000807060504030201770000006dd4a54409010502030103060101010101010000",
    "00c00b5ad6410000000000409f40000000000000e83f00000000008036400000000000028040030000a0410000c44100",
    "00b84102000100000000389c7c410101040000020000000084d77741000000205fa002420000000000004e4000000000",
    "00001440ac0202",
);
const GOLDEN_TELEMETRY: &str = concat!(
    "5541564c090005000700000000000000080706050403020166000000d97f73bd01e0d403030000204200005e420000a0",
    "420000f042000200007a4301e8070200cc08025a000000010104327461736b3a2060645f74685f6d60206d7573742062",
    "6520612066696e697465206e756d626572203e20302c20676f74202d3581808080e0fdbf6001",
);
const GOLDEN_CONTROL: &str = concat!(
    "5541564c0900060007000000000000000807060504030201110000003ab1db4e000000ef9bafcdf8acd19101dc0b014d",
    "2a",
);

const SEQ: u64 = 7;
const STREAM: u64 = 0x0102030405060708;

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

fn check_golden<M: Message + PartialEq + std::fmt::Debug>(msg: &M, golden: &str) {
    let frame = encode(msg, SEQ, STREAM).unwrap();
    assert_eq!(hex(&frame), golden, "wire bytes of {:?} changed", M::KIND);
    let (h, back) = decode::<M>(&unhex(golden)).unwrap();
    assert_eq!(&back, msg);
    assert_eq!(
        (h.kind, h.sequence, h.stream_id, h.schema_version),
        (M::KIND, SEQ, STREAM, SCHEMA_VERSION)
    );
}

#[test]
fn golden_transitions() {
    check_golden(&samples::transition_batch(), GOLDEN_TRANSITIONS);
}
#[test]
fn golden_task() {
    check_golden(&samples::task(), GOLDEN_TASK);
}
#[test]
fn golden_weights() {
    check_golden(&samples::weights_small(), GOLDEN_WEIGHTS);
}
#[test]
fn golden_summary() {
    check_golden(&samples::summary(), GOLDEN_SUMMARY);
}
#[test]
fn golden_telemetry() {
    check_golden(&samples::telemetry(), GOLDEN_TELEMETRY);
}
#[test]
fn golden_control() {
    check_golden(&samples::heartbeat(), GOLDEN_CONTROL);
}

#[test]
#[ignore = "prints the golden frames for re-pinning"]
fn print_golden() {
    for (name, frame) in [
        (
            "transitions",
            encode(&samples::transition_batch(), SEQ, STREAM).unwrap(),
        ),
        ("task", encode(&samples::task(), SEQ, STREAM).unwrap()),
        (
            "weights",
            encode(&samples::weights_small(), SEQ, STREAM).unwrap(),
        ),
        ("summary", encode(&samples::summary(), SEQ, STREAM).unwrap()),
        (
            "telemetry",
            encode(&samples::telemetry(), SEQ, STREAM).unwrap(),
        ),
        (
            "control",
            encode(&samples::heartbeat(), SEQ, STREAM).unwrap(),
        ),
    ] {
        println!("{name} {}", hex(&frame));
    }
}

#[test]
fn header_layout_is_fixed() {
    let f = unhex(GOLDEN_CONTROL);
    assert_eq!(&f[0..4], b"UAVL");
    assert_eq!(u16::from_le_bytes([f[4], f[5]]), SCHEMA_VERSION);
    assert_eq!(f[6], MessageKind::Control as u8);
    assert_eq!(f[7], 0);
    assert_eq!(u64::from_le_bytes(f[8..16].try_into().unwrap()), SEQ);
    assert_eq!(u64::from_le_bytes(f[16..24].try_into().unwrap()), STREAM);
    assert_eq!(
        u32::from_le_bytes(f[24..28].try_into().unwrap()) as usize,
        f.len() - HEADER_LEN
    );
    assert_eq!(
        u32::from_le_bytes(f[28..32].try_into().unwrap()),
        crc32fast::hash(&f[32..])
    );
}

#[test]
fn every_message_round_trips() {
    let paper = samples::weights_paper(4);
    let (_, w) = decode::<ActorWeights>(&encode(&paper, 1, 2).unwrap()).unwrap();
    assert_eq!(w, paper);
    assert_eq!(w.verify(), Ok(()));
    for c in samples::commands() {
        assert_eq!(decode::<Control>(&encode(&c, 1, 2).unwrap()).unwrap().1, c);
    }
    let mut t = samples::task();
    for e in [ExplorationMode::Stochastic, ExplorationMode::Mean] {
        t.exploration = e;
        assert_eq!(
            decode::<TaskConfig>(&encode(&t, 1, 2).unwrap()).unwrap().1,
            t
        );
    }
}

#[test]
fn other_schema_is_refused_naming_both_versions() {
    let mut f = encode(&samples::task(), 0, 0).unwrap();
    f[4..6].copy_from_slice(&(SCHEMA_VERSION + 1).to_le_bytes());
    let e = decode::<TaskConfig>(&f).unwrap_err();
    assert_eq!(
        e,
        DecodeError::SchemaMismatch {
            ours: SCHEMA_VERSION,
            theirs: SCHEMA_VERSION + 1
        }
    );
    let s = e.to_string();
    assert!(
        s.contains(&format!("version {}", SCHEMA_VERSION + 1))
            && s.contains(&format!("version {SCHEMA_VERSION}")),
        "{s}"
    );
}

#[test]
fn corrupted_frames_are_refused_without_panic() {
    let good = encode(&samples::summary(), 3, 4).unwrap();
    // every truncation
    for n in 0..good.len() {
        assert!(
            decode::<EpisodeSummary>(&good[..n]).is_err(),
            "truncated to {n}"
        );
    }
    // every single-bit flip is caught (header fields or CRC)
    for i in 0..good.len() {
        for bit in 0..8 {
            let mut f = good.clone();
            f[i] ^= 1 << bit;
            let r = decode::<EpisodeSummary>(&f);
            // flips of sequence / stream id change nothing the receiver can check
            if (8..24).contains(&i) {
                assert!(r.is_ok());
            } else {
                assert!(r.is_err(), "flip byte {i} bit {bit} accepted");
            }
        }
    }
    assert!(matches!(
        decode::<TaskConfig>(&good),
        Err(DecodeError::WrongKind { .. })
    ));
    let mut extra = good.clone();
    extra.push(0);
    assert!(matches!(
        decode::<EpisodeSummary>(&extra),
        Err(DecodeError::LengthMismatch { .. })
    ));
}

#[test]
fn payload_with_valid_crc_but_garbage_is_a_decode_error() {
    let mut f = encode(&samples::task(), 0, 0).unwrap();
    f[HEADER_LEN + 1] = 0xff; // overlong varint region
    f.truncate(HEADER_LEN + 3);
    let len = (f.len() - HEADER_LEN) as u32;
    f[24..28].copy_from_slice(&len.to_le_bytes());
    let crc = crc32fast::hash(&f[HEADER_LEN..]);
    f[28..32].copy_from_slice(&crc.to_le_bytes());
    assert!(matches!(
        decode::<TaskConfig>(&f),
        Err(DecodeError::Payload { .. })
    ));
}

#[test]
fn trailing_payload_bytes_are_refused() {
    let mut f = encode(&samples::telemetry(), 0, 0).unwrap();
    f.push(0);
    let len = (f.len() - HEADER_LEN) as u32;
    f[24..28].copy_from_slice(&len.to_le_bytes());
    let crc = crc32fast::hash(&f[HEADER_LEN..]);
    f[28..32].copy_from_slice(&crc.to_le_bytes());
    assert_eq!(
        decode::<Telemetry>(&f),
        Err(DecodeError::TrailingBytes {
            kind: MessageKind::Telemetry,
            extra: 1
        })
    );
}

#[test]
fn borrowed_batch_encodes_like_owned() {
    let b = samples::transition_batch();
    let mut a = Vec::new();
    encode_raw(
        MessageKind::Transitions,
        &TransitionBatchRef {
            first_index: b.first_index,
            items: &b.items,
        },
        SEQ,
        STREAM,
        &mut a,
    )
    .unwrap();
    assert_eq!(a, encode(&b, SEQ, STREAM).unwrap());
}
