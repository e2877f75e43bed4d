//! The shared-memory link between server and onboard (iceoryx2 0.10, `ipc` services).
//!
//! This module is the only place that touches iceoryx2. See the crate docs for the API
//! overview and an example; the design in short:
//!
//! * **Topics.** One publish-subscribe service per message kind, named
//!   `uav-isac/<fleet>/<topic>`: `transitions`, `summaries`, `telemetry` (onboard → server),
//!   `task`, `weights`, `control/to-onboard` (server → onboard), and `heartbeat/to-server`,
//!   `heartbeat/to-onboard`. Payloads are `[u8]` frames of [`crate::wire`]; a peer built with
//!   another schema still connects and its frames are refused with
//!   [`DecodeError::SchemaMismatch`](crate::DecodeError::SchemaMismatch).
//! * **Waking.** Receivers block on an iceoryx2 event ("doorbell", one per receiving side:
//!   `wake/server`, `wake/onboard`, `wake/weights`) that senders ring after each frame;
//!   optionally they spin for [`LinkConfig::spin`] first. No busy polling.
//! * **Reliable topics** (`transitions`, `summaries`, `control/to-onboard`): no overflow; when
//!   a receiver's buffer is full the sender retries for at most [`LinkConfig::send_timeout`],
//!   then drops the frame and counts it. After one timeout the port is *congested* and
//!   drops at once while the buffer stays full, so a stalled or dead receiver costs one
//!   timeout, not one per frame. A frame with no receiver connected is dropped and counted
//!   too. Receivers count sequence gaps. Nothing is lost without a counter moving.
//! * **Latest-wins topics** (`task`, `weights`, `telemetry`, heartbeats): safe overflow; task
//!   and weights keep a history of 1, and the server's weights thread refreshes connections
//!   every [`LinkConfig::weights_refresh`], so a late or restarted onboard gets the current
//!   policy within that time. A frame is handed over only once complete, and weights are
//!   decoded, CRC- and checksum-verified before anyone sees them.
//! * **Liveness.** A thread per link sends heartbeats every [`LinkConfig::heartbeat_period`]
//!   and declares the peer dead after [`LinkConfig::peer_deadline`] of silence; it then runs
//!   iceoryx2's dead-node cleanup (off the control thread), after which ports reconnect by
//!   themselves when the peer comes back. Node creation also cleans up dead nodes, so
//!   stale resources of a crashed run never block a new start.
//! * **Accounting.** The server acknowledges every transition stream in its heartbeats; when
//!   a server dies, the onboard counts what it delivered but was never acknowledged in
//!   [`LinkCounters::transitions_unacked_at_peer_loss`](crate::LinkCounters).
//! * **Isolation.** A fleet name goes into every service name and into the iceoryx2 file
//!   prefix (`uavisac_<fleet>.`), so fleets never see each other's nodes or files.

mod fleet;
mod ledger;
mod liveness;
mod onboard;
mod port;
mod server;
mod weights;

use std::time::Duration;

pub use fleet::{Fleet, FleetArgs, remove_fleet_files};
pub use liveness::PeerStatus;
pub use onboard::{OnboardLink, SEND_WINDOW};
pub use port::{Delivery, RawInjector, SendReport};
pub use server::{ServerCounters, ServerLink, StreamStats};
pub use weights::{WeightsReceiver, WeightsSource, WeightsThread, spawn_weights_receiver};

/// A random non-zero id for a new learner run ([`crate::RunIdentity::fresh`]).
pub(crate) fn random_run_id() -> u64 {
    port::random_id()
}

use crate::wire::DecodeError;

#[cfg(test)]
mod tests;

/// Settings of one side of the link. Both sides of a fleet should use the same periods.
#[derive(Debug, Clone)]
pub struct LinkConfig {
    /// Fleet (domain) the link belongs to.
    pub fleet: Fleet,
    /// This onboard's actor id (ignored by the server).
    pub actor_id: u32,
    /// Period of the heartbeats this side sends.
    pub heartbeat_period: Duration,
    /// Silence after which the peer is declared dead and cleaned up.
    pub peer_deadline: Duration,
    /// Longest a reliable send waits for room in a full receiver buffer before it drops.
    pub send_timeout: Duration,
    /// How long a `wait` spins on the subscribers before it blocks on the doorbell.
    pub spin: Duration,
    /// Largest weights frame the server can publish (bytes; the paper actor needs ~301 KB).
    pub max_weights_bytes: usize,
    /// How often the server's weights thread refreshes connections (late joiners get the
    /// current weights within this time).
    pub weights_refresh: Duration,
    /// Period of the routine dead-node sweep, besides the one after a missed deadline.
    pub cleanup_period: Duration,
}

impl LinkConfig {
    /// Defaults for `fleet`: heartbeat 100 ms, deadline 1 s, send timeout 1 ms, spin 20 µs,
    /// weights up to 1 MiB refreshed every 100 ms, dead-node sweep every 5 s.
    pub fn new(fleet: Fleet) -> Self {
        LinkConfig {
            fleet,
            actor_id: 0,
            heartbeat_period: Duration::from_millis(100),
            peer_deadline: Duration::from_secs(1),
            send_timeout: Duration::from_millis(1),
            spin: Duration::from_micros(20),
            max_weights_bytes: 1 << 20,
            weights_refresh: Duration::from_millis(100),
            cleanup_period: Duration::from_secs(5),
        }
    }

    /// Same config with another actor id.
    pub fn with_actor(mut self, actor_id: u32) -> Self {
        self.actor_id = actor_id;
        self
    }
}

/// Errors of the link. Every variant says which service or setting was involved.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// Fleet name not usable in service and file names.
    #[error("fleet name {name:?} is invalid: {reason}")]
    BadFleet {
        /// The name.
        name: String,
        /// Why.
        reason: &'static str,
    },
    /// The iceoryx2 node could not be created.
    #[error("cannot create iceoryx2 node {node:?} for fleet {fleet}: {reason}")]
    Node {
        /// Node name.
        node: String,
        /// Fleet.
        fleet: String,
        /// iceoryx2's failure.
        reason: String,
    },
    /// A service could not be opened or created.
    #[error("cannot open {pattern} service {service:?}: {reason} ({detail})")]
    Service {
        /// Full service name.
        service: String,
        /// `publish-subscribe` or `event`.
        pattern: &'static str,
        /// What did not match, in words.
        reason: String,
        /// iceoryx2's error value.
        detail: String,
    },
    /// A port could not be created.
    #[error("cannot create {port} port on {service:?}: {detail}")]
    Port {
        /// Full service name.
        service: String,
        /// Port kind.
        port: &'static str,
        /// iceoryx2's error value.
        detail: String,
    },
    /// A frame was received and refused; it is consumed and the link stays usable.
    #[error("refused a frame on {service:?}: {source}")]
    Rejected {
        /// Full service name.
        service: String,
        /// What was wrong with it.
        #[source]
        source: DecodeError,
    },
    /// Weights decoded but failed verification; the frame is consumed.
    #[error("refused weights version {version} on {service:?}: {source}")]
    BadWeights {
        /// Full service name.
        service: String,
        /// Version in the message.
        version: u64,
        /// What was wrong.
        #[source]
        source: crate::WeightsError,
    },
    /// A message could not be encoded or is larger than the topic allows.
    #[error("cannot send on {service:?}: {source}")]
    Encode {
        /// Full service name.
        service: String,
        /// Why.
        #[source]
        source: crate::EncodeError,
    },
    /// iceoryx2 failed while sending or receiving.
    #[error("{op} failed on {service:?}: {detail}")]
    Transport {
        /// Full service name.
        service: String,
        /// Operation.
        op: &'static str,
        /// iceoryx2's error value.
        detail: String,
    },
    /// A helper thread could not be started.
    #[error("cannot start the {what} thread: {source}")]
    Thread {
        /// Which thread.
        what: &'static str,
        /// OS error.
        #[source]
        source: std::io::Error,
    },
}
