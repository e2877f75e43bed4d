//! What the edge server and the onboard daemon must agree on: the messages, their wire
//! format, the schema version, the service names, the iceoryx2 link between them, and the
//! actor file the server exports and the daemon flies. `server` and `onboard` both depend
//! on this crate and neither depends on the other.
//!
//! * [`messages`] — plain data (serde + postcard): [`TransitionBatch`] of [`Transition`]s,
//!   [`TaskConfig`], [`ActorWeights`], [`EpisodeSummary`], [`Telemetry`], [`Control`].
//! * [`actor`] — the actor's shape, head kinds, log-std clamps, plain parameter layout and
//!   its validation, and the safetensors file format ([`actor::file`]).
//! * [`convert`] — the few mappings between the world model's structs and their wire form.
//!
//! # One definition per concept
//! This crate depends on `shared` (the pure world model) and carries its types where the
//! wire form is the model's: [`Outcome`], [`Preset`], [`Ablation`], [`Interference`] and
//! [`Arrival`] travel as they are, and [`OBS_DIM`] / [`ACT_DIM`] are `shared`'s.
//! Mirrors kept in step by hand let a variant be added on one side and swapped in both
//! conversions without any test noticing; a single type cannot drift. The price is that
//! postcard encodes a variant by its index and a struct by field order, so the order of
//! those types in `shared` is part of this contract: the golden-bytes tests in [`wire`] pin
//! every message, and reordering a variant or field fails them. Where the wire form
//! deliberately differs (f32 rewards, the curriculum part of a task, the link's counters in
//! a summary), the wire struct is this crate's and its mapping is in [`convert`], tested
//! field by field with distinct values.
//! * [`wire`] — a fixed 32-byte header (magic, [`SCHEMA_VERSION`], kind, flags, sequence,
//!   stream id, payload length, payload CRC32) in front of the postcard payload. A receiver
//!   checks the header first and refuses another schema with
//!   [`DecodeError::SchemaMismatch`], which names both versions. Golden-bytes tests pin one
//!   encoded instance of each message.
//! * [`link`] — the only module that touches iceoryx2: [`link::ServerLink`],
//!   [`link::OnboardLink`], [`link::spawn_weights_receiver`] (or [`link::WeightsReceiver`]),
//!   per-fleet service names `uav-isac/<fleet>/<topic>`; see its docs for overflow,
//!   liveness and accounting.
//!
//! # Onboard
//!
//! ```no_run
//! use std::time::Duration;
//! use proto::link::{Fleet, LinkConfig, OnboardLink, spawn_weights_receiver};
//!
//! # fn main() -> Result<(), proto::link::LinkError> {
//! let cfg = LinkConfig::new(Fleet::resolve(None)?).with_actor(1); // --fleet / UAV_ISAC_FLEET
//! // weights are received, decoded and verified on their own thread
//! let _weights = spawn_weights_receiver(&cfg, |w, _source| {
//!     // build the actor from `w` here and hand it to the control loop (e.g. a swap slot)
//!     let _ = w.version;
//! })?;
//! let mut link = OnboardLink::open(&cfg)?; // on the control thread
//! loop {
//!     if let Some(task) = link.try_recv_task()? { let _ = task; /* next episode's settings */ }
//!     if let Some(cmd) = link.try_recv_command()? { let _ = cmd; /* Start / Stop / Shutdown */ }
//!     # let transitions: Vec<proto::Transition> = Vec::new();
//!     let report = link.send_transitions(&transitions)?; // never blocks past send_timeout
//!     let _ = report.dropped; // counted in link.counters() too
//!     link.wait(Duration::from_millis(10)); // or step the world
//!     # break;
//! }
//! # Ok(()) }
//! ```
//!
//! # Server
//!
//! ```no_run
//! use std::time::Duration;
//! use proto::link::{Fleet, LinkConfig, ServerLink};
//!
//! # fn main() -> Result<(), proto::link::LinkError> {
//! let cfg = LinkConfig::new(Fleet::resolve(Some("run-42"))?);
//! let mut link = ServerLink::open(&cfg)?; // on the thread that drains transitions
//! link.publish_task(proto::samples::task()); // latest wins; late joiners get it
//! link.publish_weights(proto::samples::weights_paper(1)); // encoded on the weights thread
//! let mut replay = Vec::new();
//! loop {
//!     link.wait(Duration::from_millis(10));
//!     match link.drain_transitions(&mut replay) {
//!         Ok(_) => {}
//!         Err(e) => tracing::warn!("{e}"), // a refused frame; the link stays usable
//!     }
//!     while let Some(_summary) = link.try_recv_summary()? {}
//!     while let Some(_telemetry) = link.try_recv_telemetry()? {}
//!     let _c = link.counters(); // transitions_lost, frames_rejected, peer_losses, … for the log
//!     # break;
//! }
//! # Ok(()) }
//! ```
pub mod actor;
pub mod cli;
pub mod convert;
pub mod link;
pub mod messages;
pub mod samples;
pub mod weights;
pub mod wire;

pub use messages::*;
pub use wire::{
    DecodeError, EncodeError, HEADER_LEN, MAGIC, Message, MessageKind, SCHEMA_VERSION, WireHeader,
};
