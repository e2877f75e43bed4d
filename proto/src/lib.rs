//! Wire types and transport between the edge server and the onboard daemon.
pub mod link;
pub mod messages;
pub mod samples;
pub mod weights;
pub mod wire;

pub use messages::*;
pub use wire::{DecodeError, EncodeError, HEADER_LEN, MAGIC, Message, MessageKind, SCHEMA_VERSION, WireHeader};
