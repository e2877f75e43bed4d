//! The topics and their fixed QoS, and which side each doorbell wakes.

#[allow(unused_imports)]
use super::*;

/// Which receiving side a doorbell wakes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Bell {
    Server,
    Onboard,
    Weights,
}

impl Bell {
    pub(super) fn topic(self) -> &'static str {
        match self {
            Bell::Server => "wake/server",
            Bell::Onboard => "wake/onboard",
            Bell::Weights => "wake/weights",
        }
    }
}

/// Fixed QoS of one topic. Both sides use these exact values, so whichever side creates a
/// service, the other can open it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Topic {
    pub name: &'static str,
    pub kind: MessageKind,
    /// No overflow, bounded retry, drop-and-count; receivers count sequence gaps.
    pub reliable: bool,
    pub buffer: usize,
    pub history: usize,
    pub max_frame: usize,
    pub max_publishers: usize,
    pub max_subscribers: usize,
}

pub(super) const MAX_NODES: usize = 128;

/// Largest number of transitions put in one frame (larger batches are split).
pub(crate) const TRANSITIONS_PER_FRAME: usize = 32;

pub(crate) const TRANSITIONS: Topic = Topic {
    name: "transitions",
    kind: MessageKind::Transitions,
    reliable: true,
    buffer: 256,
    history: 0,
    // 32 transitions of at most 280 bytes each, the batch prefix and the header
    max_frame: 10 * 1024,
    max_publishers: 32,
    max_subscribers: 4,
};
pub(crate) const SUMMARIES: Topic = Topic {
    name: "summaries",
    kind: MessageKind::Summary,
    reliable: true,
    buffer: 64,
    history: 0,
    max_frame: 64 * 1024,
    max_publishers: 32,
    max_subscribers: 4,
};
pub(crate) const TELEMETRY: Topic = Topic {
    name: "telemetry",
    kind: MessageKind::Telemetry,
    reliable: false,
    buffer: 16,
    history: 0,
    max_frame: 4 * 1024,
    max_publishers: 32,
    max_subscribers: 4,
};
pub(crate) const TASK: Topic = Topic {
    name: "task",
    kind: MessageKind::Task,
    reliable: false,
    buffer: 4,
    history: 1,
    max_frame: 4 * 1024,
    max_publishers: 4,
    max_subscribers: 64,
};
pub(crate) const COMMANDS: Topic = Topic {
    name: "control/to-onboard",
    kind: MessageKind::Control,
    reliable: true,
    buffer: 64,
    history: 0,
    max_frame: 4 * 1024,
    max_publishers: 4,
    max_subscribers: 64,
};
pub(crate) const WEIGHTS: Topic = Topic {
    name: "weights",
    kind: MessageKind::Weights,
    reliable: false,
    buffer: 1,
    history: 1,
    max_frame: 0, // from LinkConfig::max_weights_bytes
    max_publishers: 4,
    max_subscribers: 64,
};
pub(crate) const HEARTBEAT_TO_SERVER: Topic = Topic {
    name: "heartbeat/to-server",
    kind: MessageKind::Control,
    reliable: false,
    buffer: 64,
    history: 0,
    max_frame: 1024,
    max_publishers: 32,
    max_subscribers: 4,
};
pub(crate) const HEARTBEAT_TO_ONBOARD: Topic = Topic {
    name: "heartbeat/to-onboard",
    kind: MessageKind::Control,
    reliable: false,
    buffer: 4,
    history: 0,
    max_frame: 64 * 1024,
    max_publishers: 4,
    max_subscribers: 64,
};
