//! Wire format: a fixed 32-byte header in front of a postcard payload.
//!
//! ```text
//! offset size field
//!      0    4 magic          b"UAVL"
//!      4    2 schema_version u16 LE   (SCHEMA_VERSION of the sender)
//!      6    1 kind           u8       (MessageKind)
//!      7    1 flags          u8       (0 in schema 1)
//!      8    8 sequence       u64 LE   (per sender port, from 0)
//!     16    8 stream_id      u64 LE   (random per sending link; a new one = a restart)
//!     24    4 payload_len    u32 LE
//!     28    4 payload_crc    u32 LE   (CRC32 of the payload bytes)
//!     32    … payload        postcard
//! ```
//!
//! The magic and the schema version stay at these offsets in every future schema, so a
//! receiver can always name the peer's version. [`decode`] checks, in order: length, magic,
//! schema version, kind, flags, payload length, CRC, then decodes the payload and refuses
//! trailing bytes. It never panics on any input.

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::messages::{
    ActorWeights, Control, EpisodeSummary, TaskConfig, Telemetry, TransitionBatch,
};

/// Version of the wire schema (header layout and every message type). Bump it with every
/// change of the bytes; the golden-bytes tests make such a change visible.
pub const SCHEMA_VERSION: u16 = 9;
/// First four bytes of every frame.
pub const MAGIC: [u8; 4] = *b"UAVL";
/// Length of the fixed header.
pub const HEADER_LEN: usize = 32;

/// Message kind byte of the header.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum MessageKind {
    /// [`TransitionBatch`].
    Transitions = 1,
    /// [`TaskConfig`].
    Task = 2,
    /// [`ActorWeights`].
    Weights = 3,
    /// [`EpisodeSummary`].
    Summary = 4,
    /// [`Telemetry`].
    Telemetry = 5,
    /// [`Control`].
    Control = 6,
}

impl MessageKind {
    /// Every kind, in byte order.
    pub const ALL: [MessageKind; 6] = [
        MessageKind::Transitions,
        MessageKind::Task,
        MessageKind::Weights,
        MessageKind::Summary,
        MessageKind::Telemetry,
        MessageKind::Control,
    ];

    /// Kind for a header byte.
    pub fn from_u8(b: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|k| *k as u8 == b)
    }
}

/// A type that travels as one frame.
pub trait Message: Serialize + DeserializeOwned {
    /// Header kind byte.
    const KIND: MessageKind;
}

impl Message for TransitionBatch {
    const KIND: MessageKind = MessageKind::Transitions;
}
impl Message for TaskConfig {
    const KIND: MessageKind = MessageKind::Task;
}
impl Message for ActorWeights {
    const KIND: MessageKind = MessageKind::Weights;
}
impl Message for EpisodeSummary {
    const KIND: MessageKind = MessageKind::Summary;
}
impl Message for Telemetry {
    const KIND: MessageKind = MessageKind::Telemetry;
}
impl Message for Control {
    const KIND: MessageKind = MessageKind::Control;
}

/// The decoded fixed header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WireHeader {
    /// Sender's schema version.
    pub schema_version: u16,
    /// Message kind.
    pub kind: MessageKind,
    /// Sequence number of the frame on its sender port.
    pub sequence: u64,
    /// Sending link's stream id.
    pub stream_id: u64,
    /// Payload length in bytes.
    pub payload_len: u32,
    /// CRC32 of the payload.
    pub payload_crc: u32,
}

/// Why a frame was refused. Every variant names what did not match.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Shorter than the part of the header needed so far.
    #[error("frame of {len} bytes is shorter than the {needed}-byte wire header")]
    TooShort {
        /// Frame length.
        len: usize,
        /// Bytes needed.
        needed: usize,
    },
    /// Not one of our frames.
    #[error("frame does not start with the magic {expected:?} (found {found:?})")]
    BadMagic {
        /// `MAGIC`.
        expected: [u8; 4],
        /// First four bytes found.
        found: [u8; 4],
    },
    /// The peer was built with another schema.
    #[error(
        "wire schema mismatch: the peer sends schema version {theirs}, this build speaks version {ours}; \
         build server and onboard from the same proto"
    )]
    SchemaMismatch {
        /// Our `SCHEMA_VERSION`.
        ours: u16,
        /// The sender's.
        theirs: u16,
    },
    /// Kind byte unknown to this schema.
    #[error("unknown message kind byte {kind}")]
    UnknownKind {
        /// The byte.
        kind: u8,
    },
    /// A frame of another kind on this topic.
    #[error("expected a {expected:?} frame, got {found:?}")]
    WrongKind {
        /// Kind the caller decodes.
        expected: MessageKind,
        /// Kind in the header.
        found: MessageKind,
    },
    /// Flags this schema does not define.
    #[error("header flags {flags:#04x} are not defined in schema {SCHEMA_VERSION}")]
    BadFlags {
        /// The flags byte.
        flags: u8,
    },
    /// Header length and frame length disagree.
    #[error("header announces a {announced}-byte payload, the frame holds {available}")]
    LengthMismatch {
        /// `payload_len`.
        announced: u32,
        /// Bytes after the header.
        available: usize,
    },
    /// Payload bytes do not match their CRC.
    #[error("payload CRC mismatch: header says {expected:#010x}, bytes give {computed:#010x}")]
    Crc {
        /// CRC in the header.
        expected: u32,
        /// CRC of the bytes.
        computed: u32,
    },
    /// Postcard could not decode the payload as the kind's type.
    #[error("cannot decode {kind:?} payload: {reason}")]
    Payload {
        /// Kind decoded.
        kind: MessageKind,
        /// Postcard's reason.
        reason: String,
    },
    /// The payload decoded but bytes were left over.
    #[error("{kind:?} payload has {extra} bytes left over after decoding")]
    TrailingBytes {
        /// Kind decoded.
        kind: MessageKind,
        /// Bytes left.
        extra: usize,
    },
}

/// Why a message could not be encoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// Postcard failed (should not happen for our types).
    #[error("cannot encode {kind:?}: {reason}")]
    Postcard {
        /// Kind encoded.
        kind: MessageKind,
        /// Postcard's reason.
        reason: String,
    },
    /// The payload does not fit the 32-bit length field or the topic's frame size.
    #[error("{kind:?} frame of {len} bytes exceeds the maximum of {max}")]
    TooLarge {
        /// Kind encoded.
        kind: MessageKind,
        /// Frame length.
        len: usize,
        /// Maximum.
        max: usize,
    },
}

static SCHEMA_OVERRIDE: std::sync::atomic::AtomicU16 = std::sync::atomic::AtomicU16::new(0);

/// Testing only: makes this process stamp `version` into every frame it sends and expect
/// it in every frame it receives, to play a peer built with another schema. 0 restores
/// [`SCHEMA_VERSION`].
#[doc(hidden)]
pub fn __test_send_schema_version(version: u16) {
    SCHEMA_OVERRIDE.store(version, std::sync::atomic::Ordering::Relaxed);
}

fn sent_schema_version() -> u16 {
    match SCHEMA_OVERRIDE.load(std::sync::atomic::Ordering::Relaxed) {
        0 => SCHEMA_VERSION,
        v => v,
    }
}

/// Encodes `msg` as a whole frame into `out` (cleared first; its capacity is reused).
pub fn encode_into<M: Message>(
    msg: &M,
    sequence: u64,
    stream_id: u64,
    out: &mut Vec<u8>,
) -> Result<(), EncodeError> {
    encode_raw(M::KIND, msg, sequence, stream_id, out)
}

/// Encodes `msg` as a new frame.
pub fn encode<M: Message>(msg: &M, sequence: u64, stream_id: u64) -> Result<Vec<u8>, EncodeError> {
    let mut v = Vec::new();
    encode_into(msg, sequence, stream_id, &mut v)?;
    Ok(v)
}

pub(crate) fn encode_raw<T: Serialize + ?Sized>(
    kind: MessageKind,
    msg: &T,
    sequence: u64,
    stream_id: u64,
    out: &mut Vec<u8>,
) -> Result<(), EncodeError> {
    out.clear();
    out.resize(HEADER_LEN, 0);
    let taken = std::mem::take(out);
    *out = postcard::to_io(msg, taken).map_err(|e| EncodeError::Postcard {
        kind,
        reason: e.to_string(),
    })?;
    let payload_len = out.len() - HEADER_LEN;
    let len32 = u32::try_from(payload_len).map_err(|_| EncodeError::TooLarge {
        kind,
        len: out.len(),
        max: u32::MAX as usize,
    })?;
    let crc = crc32fast::hash(&out[HEADER_LEN..]);
    let h = &mut out[..HEADER_LEN];
    h[0..4].copy_from_slice(&MAGIC);
    h[4..6].copy_from_slice(&sent_schema_version().to_le_bytes());
    h[6] = kind as u8;
    h[7] = 0;
    h[8..16].copy_from_slice(&sequence.to_le_bytes());
    h[16..24].copy_from_slice(&stream_id.to_le_bytes());
    h[24..28].copy_from_slice(&len32.to_le_bytes());
    h[28..32].copy_from_slice(&crc.to_le_bytes());
    Ok(())
}

/// Checks the header (and the payload CRC) of a frame without decoding the payload.
pub fn decode_header(frame: &[u8]) -> Result<WireHeader, DecodeError> {
    if frame.len() < 6 {
        return Err(DecodeError::TooShort {
            len: frame.len(),
            needed: 6,
        });
    }
    let magic = [frame[0], frame[1], frame[2], frame[3]];
    if magic != MAGIC {
        return Err(DecodeError::BadMagic {
            expected: MAGIC,
            found: magic,
        });
    }
    let theirs = u16::from_le_bytes([frame[4], frame[5]]);
    let ours = sent_schema_version();
    if theirs != ours {
        return Err(DecodeError::SchemaMismatch { ours, theirs });
    }
    if frame.len() < HEADER_LEN {
        return Err(DecodeError::TooShort {
            len: frame.len(),
            needed: HEADER_LEN,
        });
    }
    let kind = MessageKind::from_u8(frame[6]).ok_or(DecodeError::UnknownKind { kind: frame[6] })?;
    if frame[7] != 0 {
        return Err(DecodeError::BadFlags { flags: frame[7] });
    }
    let u64_at = |o: usize| u64::from_le_bytes(frame[o..o + 8].try_into().expect("8 bytes"));
    let u32_at = |o: usize| u32::from_le_bytes(frame[o..o + 4].try_into().expect("4 bytes"));
    let header = WireHeader {
        schema_version: theirs,
        kind,
        sequence: u64_at(8),
        stream_id: u64_at(16),
        payload_len: u32_at(24),
        payload_crc: u32_at(28),
    };
    let available = frame.len() - HEADER_LEN;
    if header.payload_len as usize != available {
        return Err(DecodeError::LengthMismatch {
            announced: header.payload_len,
            available,
        });
    }
    let computed = crc32fast::hash(&frame[HEADER_LEN..]);
    if computed != header.payload_crc {
        return Err(DecodeError::Crc {
            expected: header.payload_crc,
            computed,
        });
    }
    Ok(header)
}

/// Decodes a frame as `M`: header checks first (see the module docs), then the payload.
pub fn decode<M: Message>(frame: &[u8]) -> Result<(WireHeader, M), DecodeError> {
    let header = decode_header(frame)?;
    if header.kind != M::KIND {
        return Err(DecodeError::WrongKind {
            expected: M::KIND,
            found: header.kind,
        });
    }
    Ok((header, decode_payload::<M>(M::KIND, &frame[HEADER_LEN..])?))
}

fn decode_payload<M: DeserializeOwned>(
    kind: MessageKind,
    payload: &[u8],
) -> Result<M, DecodeError> {
    let (msg, rest) =
        postcard::take_from_bytes::<M>(payload).map_err(|e| DecodeError::Payload {
            kind,
            reason: e.to_string(),
        })?;
    if !rest.is_empty() {
        return Err(DecodeError::TrailingBytes {
            kind,
            extra: rest.len(),
        });
    }
    Ok(msg)
}

/// Any message, for tools and fuzzing that do not know the kind in advance.
#[derive(Debug, Clone, PartialEq)]
pub enum AnyMessage {
    /// A transition batch.
    Transitions(TransitionBatch),
    /// A task.
    Task(TaskConfig),
    /// Weights.
    Weights(ActorWeights),
    /// An episode summary.
    Summary(EpisodeSummary),
    /// Telemetry.
    Telemetry(Telemetry),
    /// A control message.
    Control(Control),
}

/// Decodes a frame of any kind.
pub fn decode_any(frame: &[u8]) -> Result<(WireHeader, AnyMessage), DecodeError> {
    let h = decode_header(frame)?;
    let p = &frame[HEADER_LEN..];
    let m = match h.kind {
        MessageKind::Transitions => AnyMessage::Transitions(decode_payload(h.kind, p)?),
        MessageKind::Task => AnyMessage::Task(decode_payload(h.kind, p)?),
        MessageKind::Weights => AnyMessage::Weights(decode_payload(h.kind, p)?),
        MessageKind::Summary => AnyMessage::Summary(decode_payload(h.kind, p)?),
        MessageKind::Telemetry => AnyMessage::Telemetry(decode_payload(h.kind, p)?),
        MessageKind::Control => AnyMessage::Control(decode_payload(h.kind, p)?),
    };
    Ok((h, m))
}

/// Encodes any message as a frame.
pub fn encode_any(m: &AnyMessage, sequence: u64, stream_id: u64) -> Result<Vec<u8>, EncodeError> {
    match m {
        AnyMessage::Transitions(x) => encode(x, sequence, stream_id),
        AnyMessage::Task(x) => encode(x, sequence, stream_id),
        AnyMessage::Weights(x) => encode(x, sequence, stream_id),
        AnyMessage::Summary(x) => encode(x, sequence, stream_id),
        AnyMessage::Telemetry(x) => encode(x, sequence, stream_id),
        AnyMessage::Control(x) => encode(x, sequence, stream_id),
    }
}

/// Puts a valid header (this schema, `kind`, correct length and CRC) in front of `payload`,
/// so fuzzers and tests reach the payload decoder with arbitrary bytes.
pub fn frame_raw_payload(kind: MessageKind, payload: &[u8]) -> Vec<u8> {
    let mut out = vec![0u8; HEADER_LEN];
    out.extend_from_slice(payload);
    out[0..4].copy_from_slice(&MAGIC);
    out[4..6].copy_from_slice(&sent_schema_version().to_le_bytes());
    out[6] = kind as u8;
    out[24..28].copy_from_slice(&(payload.len() as u32).to_le_bytes());
    out[28..32].copy_from_slice(&crc32fast::hash(payload).to_le_bytes());
    out
}

/// Decodes the payload bytes alone (no header) as every message type in turn. Used by the
/// fuzz target to reach the postcard decoder without first forging a valid CRC.
pub fn decode_payload_as_each(payload: &[u8]) -> [bool; 6] {
    [
        decode_payload::<TransitionBatch>(MessageKind::Transitions, payload).is_ok(),
        decode_payload::<TaskConfig>(MessageKind::Task, payload).is_ok(),
        decode_payload::<ActorWeights>(MessageKind::Weights, payload).is_ok(),
        decode_payload::<EpisodeSummary>(MessageKind::Summary, payload).is_ok(),
        decode_payload::<Telemetry>(MessageKind::Telemetry, payload).is_ok(),
        decode_payload::<Control>(MessageKind::Control, payload).is_ok(),
    ]
}

#[cfg(test)]
mod tests;
