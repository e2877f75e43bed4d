//! iceoryx2 nodes, topics and the typed port wrappers over `[u8]` frames.

use std::collections::HashMap;
use std::marker::PhantomData;
use std::rc::Rc;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::config::Config;
use iceoryx2::node::NodeBuilder;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError as PsErr;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PsFactory;
use serde::Serialize;

use super::{Fleet, LinkConfig, LinkError};
use crate::wire::{self, DecodeError, Message, MessageKind, WireHeader};

pub(crate) type Ipc = ipc::Service;
pub(crate) type IoxNode = Node<Ipc>;
/// Port factory of a `[u8]` publish-subscribe service.
pub(crate) type Frames = PsFactory<Ipc, [u8], ()>;

/// Which receiving side a doorbell wakes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Bell {
    Server,
    Onboard,
    Weights,
}

impl Bell {
    fn topic(self) -> Option<&'static str> {
        match self {
            Bell::Server => Some("wake/server"),
            Bell::Onboard => Some("wake/onboard"),
            Bell::Weights => Some("wake/weights"),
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

const MAX_NODES: usize = 128;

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

/// The iceoryx2 config of a fleet: defaults, with the fleet's file prefix.
pub(crate) fn iox_config(fleet: &Fleet) -> Result<Config, LinkError> {
    let mut c = Config::default();
    c.global.prefix =
        FileName::new(fleet.file_prefix().as_bytes()).map_err(|e| LinkError::BadFleet {
            name: fleet.to_string(),
            reason: if matches!(e, SemanticStringError::ExceedsMaximumLength) {
                "too long for an iceoryx2 file prefix"
            } else {
                "not a valid iceoryx2 file prefix"
            },
        })?;
    Ok(c)
}

/// Creates a node of the fleet. Signal handling stays with the application (iceoryx2 would
/// otherwise take over SIGINT/SIGTERM at the first wait). Creation removes the resources
/// of dead nodes of the fleet.
pub(crate) fn create_node(fleet: &Fleet, name: &str) -> Result<IoxNode, LinkError> {
    let config = iox_config(fleet)?;
    let err = |reason: String| LinkError::Node {
        node: name.to_string(),
        fleet: fleet.to_string(),
        reason,
    };
    let node_name = NodeName::new(name).map_err(|e| err(format!("{e:?}")))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| err(format!("{e:?}")))
}

fn service_name(fleet: &Fleet, topic: &str) -> Result<(String, ServiceName), LinkError> {
    let full = fleet.service_name(topic);
    let name = ServiceName::new(&full).map_err(|e| LinkError::Service {
        service: full.clone(),
        pattern: "publish-subscribe",
        reason: "invalid service name".into(),
        detail: format!("{e:?}"),
    })?;
    Ok((full, name))
}

fn explain_ps(e: &PsErr) -> String {
    use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError as O;
    let open = match e {
        PsErr::PublishSubscribeOpenError(o) => Some(*o),
        _ => None,
    };
    match open {
        Some(O::IncompatibleTypes) => "the existing service carries another payload type (iceoryx2 matches type name, size and alignment; ours is [u8] without user header): the peer is not built from this proto".into(),
        Some(O::IncompatibleMessagingPattern) => "a service of another messaging pattern has this name".into(),
        Some(O::IncompatibleOverflowBehavior) => "the existing service has another overflow setting: the peer is built from another proto".into(),
        Some(
            O::DoesNotSupportRequestedMinBufferSize
            | O::DoesNotSupportRequestedMinHistorySize
            | O::DoesNotSupportRequestedMinSubscriberBorrowedSamples
            | O::DoesNotSupportRequestedAmountOfPublishers
            | O::DoesNotSupportRequestedAmountOfSubscribers
            | O::DoesNotSupportRequestedAmountOfNodes,
        ) => "the existing service was created with smaller limits (buffer, history, ports or nodes): the peer is built from another proto".into(),
        Some(O::ExceedsMaxNumberOfNodes) => "the service already has its maximum number of nodes attached".into(),
        Some(O::VersionMismatch) => "the service was created by another iceoryx2 version".into(),
        Some(O::InsufficientPermissions) => "insufficient permissions for the service files".into(),
        Some(O::HangsInCreation | O::IsMarkedForDestruction | O::ServiceInCorruptedState) => {
            "the service is being created, removed or is corrupted (a crashed run?); retry after dead-node cleanup".into()
        }
        _ => "iceoryx2 refused to open or create it".into(),
    }
}

/// Opens or creates the publish-subscribe service of a topic (retrying briefly while a
/// crashed or concurrent peer leaves it in transition).
pub(crate) fn open_topic(
    node: &IoxNode,
    fleet: &Fleet,
    t: &Topic,
) -> Result<(String, Frames), LinkError> {
    let (full, name) = service_name(fleet, t.name)?;
    let deadline = Instant::now() + Duration::from_secs(2);
    loop {
        let r = node
            .service_builder(&name)
            .publish_subscribe::<[u8]>()
            .enable_safe_overflow(!t.reliable)
            .subscriber_max_buffer_size(t.buffer)
            .history_size(t.history)
            .subscriber_max_borrowed_samples(2)
            .max_publishers(t.max_publishers)
            .max_subscribers(t.max_subscribers)
            .max_nodes(MAX_NODES)
            .open_or_create();
        match r {
            Ok(f) => return Ok((full, f)),
            Err(e) => {
                let transient = matches!(
                    e,
                    PsErr::SystemInFlux
                        | PsErr::PublishSubscribeOpenError(
                            iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError::IsMarkedForDestruction
                                | iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError::HangsInCreation
                                | iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError::DoesNotExist
                        )
                        | PsErr::PublishSubscribeCreateError(
                            iceoryx2::service::builder::publish_subscribe::PublishSubscribeCreateError::IsBeingCreatedByAnotherInstance
                                | iceoryx2::service::builder::publish_subscribe::PublishSubscribeCreateError::AlreadyExists
                        )
                );
                if transient && Instant::now() < deadline {
                    node.try_cleanup_dead_nodes();
                    std::thread::sleep(Duration::from_millis(5));
                    continue;
                }
                return Err(LinkError::Service {
                    service: full,
                    pattern: "publish-subscribe",
                    reason: explain_ps(&e),
                    detail: format!("{e:?}"),
                });
            }
        }
    }
}

fn open_event(
    node: &IoxNode,
    fleet: &Fleet,
    topic: &str,
) -> Result<
    (
        String,
        iceoryx2::service::port_factory::event::PortFactory<Ipc>,
    ),
    LinkError,
> {
    let full = fleet.service_name(topic);
    let name = ServiceName::new(&full).map_err(|e| LinkError::Service {
        service: full.clone(),
        pattern: "event",
        reason: "invalid service name".into(),
        detail: format!("{e:?}"),
    })?;
    let deadline = Instant::now() + Duration::from_secs(2);
    loop {
        match node
            .service_builder(&name)
            .event()
            .max_notifiers(64)
            .max_listeners(64)
            .max_nodes(MAX_NODES)
            .event_id_max_value(15)
            .open_or_create()
        {
            Ok(f) => return Ok((full, f)),
            Err(e) => {
                if Instant::now() < deadline {
                    node.try_cleanup_dead_nodes();
                    std::thread::sleep(Duration::from_millis(5));
                    continue;
                }
                return Err(LinkError::Service {
                    service: full,
                    pattern: "event",
                    reason: "iceoryx2 refused to open or create the doorbell".into(),
                    detail: format!("{e:?}"),
                });
            }
        }
    }
}

/// Rings the doorbell of a receiving side.
#[derive(Debug)]
pub(crate) struct Ringer {
    notifier: Notifier<Ipc>,
}

impl Ringer {
    pub fn open(
        node: &IoxNode,
        fleet: &Fleet,
        bell: Bell,
    ) -> Result<Option<Rc<Ringer>>, LinkError> {
        let Some(topic) = bell.topic() else {
            return Ok(None);
        };
        let (full, f) = open_event(node, fleet, topic)?;
        let notifier = f.notifier_builder().create().map_err(|e| LinkError::Port {
            service: full,
            port: "notifier",
            detail: format!("{e:?}"),
        })?;
        Ok(Some(Rc::new(Ringer { notifier })))
    }

    pub fn ring(&self, kind: MessageKind) {
        if let Err(e) = self
            .notifier
            .notify_with_custom_event_id(EventId::new(kind as usize))
        {
            tracing::debug!(error = ?e, "doorbell notify failed");
        }
    }
}

/// Waits on the doorbell of this side.
#[derive(Debug)]
pub(crate) struct Doorbell {
    listener: Listener<Ipc>,
}

impl Doorbell {
    pub fn open(node: &IoxNode, fleet: &Fleet, bell: Bell) -> Result<Doorbell, LinkError> {
        let topic = bell.topic().expect("a doorbell for a real side");
        let (full, f) = open_event(node, fleet, topic)?;
        let listener = f.listener_builder().create().map_err(|e| LinkError::Port {
            service: full,
            port: "listener",
            detail: format!("{e:?}"),
        })?;
        Ok(Doorbell { listener })
    }

    /// Blocks until rung or `timeout`; true if rung.
    pub fn wait(&self, timeout: Duration) -> bool {
        if timeout.is_zero() {
            return self.listener.try_wait(|_| {}).is_ok_and(|n| n > 0);
        }
        // iceoryx2 0.10 turns the timeout into a socket SO_RCVTIMEO by truncating it to whole
        // microseconds, and a zero timeval means "block forever": never hand it less than 1 µs.
        let timeout = timeout.max(Duration::from_micros(1));
        match self.listener.timed_wait(|_| {}, timeout) {
            Ok(n) => n > 0,
            Err(e) => {
                tracing::debug!(error = ?e, "doorbell wait failed");
                false
            }
        }
    }

    /// Consumes pending rings without blocking.
    pub fn clear(&self) {
        let _ = self.listener.try_wait(|_| {});
    }
}

/// Result of sending one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delivery {
    /// At least one receiver has the frame.
    Delivered,
    /// No receiver was connected: the frame is dropped (and counted on reliable topics).
    NoReceiver,
    /// A receiver's buffer stayed full past the send timeout (or the port is congested):
    /// dropped and counted.
    Backpressure,
    /// Onboard transitions only: the server was declared dead and no live one has been
    /// heard since, so the frame was not sent (a dead server's leftover port would take it
    /// and never acknowledge it); dropped and counted.
    ServerLost,
}

impl Delivery {
    /// True for [`Delivery::Delivered`].
    pub fn is_delivered(self) -> bool {
        self == Delivery::Delivered
    }
}

/// Result of sending several transitions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SendReport {
    /// Transitions delivered.
    pub delivered: usize,
    /// Transitions dropped (and counted).
    pub dropped: usize,
}

/// Typed sending port.
pub(crate) struct Publisher<M> {
    pub service: String,
    port: IoxPublisher<Ipc, [u8], ()>,
    _factory: PsFactory<Ipc, [u8], ()>,
    ringer: Option<Rc<Ringer>>,
    kind: MessageKind,
    max_frame: usize,
    sequence: u64,
    stream_id: u64,
    scratch: Vec<u8>,
    congested: Arc<AtomicBool>,
    pub frames_sent: u64,
    pub frames_dropped: u64,
    _m: PhantomData<fn(M)>,
}

impl<M> std::fmt::Debug for Publisher<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Publisher")
            .field("service", &self.service)
            .field("sequence", &self.sequence)
            .finish()
    }
}

impl<M: Message> Publisher<M> {
    pub fn open(
        node: &IoxNode,
        cfg: &LinkConfig,
        t: &Topic,
        stream_id: u64,
        ringer: Option<Rc<Ringer>>,
    ) -> Result<Self, LinkError> {
        let (service, factory) = open_topic(node, &cfg.fleet, t)?;
        let max_frame = if t.kind == MessageKind::Weights {
            cfg.max_weights_bytes
        } else {
            t.max_frame
        };
        let congested = Arc::new(AtomicBool::new(false));
        let c2 = congested.clone();
        let timeout = cfg.send_timeout;
        let mut b = factory
            .publisher_builder()
            .initial_max_slice_len(max_frame)
            .allocation_strategy(AllocationStrategy::Static)
            .max_loaned_samples(2);
        if t.reliable {
            b = b
                .backpressure_strategy(BackpressureStrategy::DiscardData)
                .set_backpressure_handler(move |info: &BackpressureInfo| {
                    if c2.load(Ordering::Relaxed) || info.elapsed_time >= timeout {
                        c2.store(true, Ordering::Relaxed);
                        BackpressureAction::DiscardDataAndFail
                    } else {
                        BackpressureAction::Retry
                    }
                });
        }
        let port = b.create().map_err(|e| LinkError::Port {
            service: service.clone(),
            port: "publisher",
            detail: format!("{e:?}"),
        })?;
        Ok(Publisher {
            service,
            port,
            _factory: factory,
            ringer,
            kind: t.kind,
            max_frame,
            sequence: 0,
            stream_id,
            scratch: Vec::with_capacity(max_frame.min(1 << 16)),
            congested,
            frames_sent: 0,
            frames_dropped: 0,
            _m: PhantomData,
        })
    }

    pub fn send(&mut self, msg: &M) -> Result<Delivery, LinkError> {
        self.send_raw(msg)
    }

    /// Number of subscribers registered on the service (dead ones included until cleaned up).
    pub fn subscriber_count(&self) -> usize {
        self._factory.dynamic_config().number_of_subscribers()
    }

    /// Sends anything that encodes with this topic's kind (borrowed batch forms).
    pub(crate) fn send_raw<T: Serialize + ?Sized>(
        &mut self,
        msg: &T,
    ) -> Result<Delivery, LinkError> {
        wire::encode_raw(
            self.kind,
            msg,
            self.sequence,
            self.stream_id,
            &mut self.scratch,
        )
        .map_err(|source| LinkError::Encode {
            service: self.service.clone(),
            source,
        })?;
        if self.scratch.len() > self.max_frame {
            return Err(LinkError::Encode {
                service: self.service.clone(),
                source: crate::EncodeError::TooLarge {
                    kind: self.kind,
                    len: self.scratch.len(),
                    max: self.max_frame,
                },
            });
        }
        let sample = self
            .port
            .loan_slice_uninit(self.scratch.len())
            .map_err(|e| LinkError::Transport {
                service: self.service.clone(),
                op: "loan",
                detail: format!("{e:?}"),
            })?;
        let sample = sample.write_from_slice(&self.scratch);
        self.sequence += 1;
        self.frames_sent += 1;
        let d = match sample.send() {
            Ok(0) => Delivery::NoReceiver,
            Ok(_) => {
                self.congested.store(false, Ordering::Relaxed);
                Delivery::Delivered
            }
            Err(iceoryx2::port::SendError::UnableToDeliver) => Delivery::Backpressure,
            Err(e) => {
                return Err(LinkError::Transport {
                    service: self.service.clone(),
                    op: "send",
                    detail: format!("{e:?}"),
                });
            }
        };
        if d != Delivery::Delivered {
            self.frames_dropped += 1;
        }
        if d != Delivery::NoReceiver
            && let Some(r) = &self.ringer
        {
            r.ring(self.kind);
        }
        Ok(d)
    }

    /// Connects to new subscribers (delivers the history to them).
    pub fn update_connections(&self) {
        if let Err(e) = self.port.update_connections() {
            tracing::debug!(service = %self.service, error = ?e, "update_connections failed");
        }
    }
}

/// Per-stream receive state of reliable topics.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StreamSeq {
    pub next_seq: u64,
    pub last_seen: Instant,
}

/// Typed receiving port.
pub(crate) struct Subscriber<M> {
    pub service: String,
    port: IoxSubscriber<Ipc, [u8], ()>,
    _factory: PsFactory<Ipc, [u8], ()>,
    reliable: bool,
    streams: HashMap<u64, StreamSeq>,
    pub frames_received: u64,
    pub frames_rejected: u64,
    pub frames_lost: u64,
    pub last_rejection: Option<DecodeError>,
    _m: PhantomData<fn() -> M>,
}

impl<M> std::fmt::Debug for Subscriber<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Subscriber")
            .field("service", &self.service)
            .finish()
    }
}

const MAX_TRACKED_STREAMS: usize = 256;

impl<M: Message> Subscriber<M> {
    pub fn open(node: &IoxNode, cfg: &LinkConfig, t: &Topic) -> Result<Self, LinkError> {
        let (service, factory) = open_topic(node, &cfg.fleet, t)?;
        let mut b = factory.subscriber_builder().buffer_size(t.buffer);
        if t.history > 0 {
            b = b.history_request(t.history);
        }
        let port = b.create().map_err(|e| LinkError::Port {
            service: service.clone(),
            port: "subscriber",
            detail: format!("{e:?}"),
        })?;
        Ok(Subscriber {
            service,
            port,
            _factory: factory,
            reliable: t.reliable,
            streams: HashMap::new(),
            frames_received: 0,
            frames_rejected: 0,
            frames_lost: 0,
            last_rejection: None,
            _m: PhantomData,
        })
    }

    /// Whether a frame is waiting.
    pub fn has_frames(&self) -> bool {
        self.port.has_samples().unwrap_or(false)
    }

    /// Next frame, decoded. A refused frame is consumed and returned as an error.
    pub fn try_recv(&mut self) -> Result<Option<(WireHeader, M)>, LinkError> {
        let sample = match self.port.receive() {
            Ok(Some(s)) => s,
            Ok(None) => return Ok(None),
            Err(e) => {
                return Err(LinkError::Transport {
                    service: self.service.clone(),
                    op: "receive",
                    detail: format!("{e:?}"),
                });
            }
        };
        match wire::decode::<M>(sample.payload()) {
            Ok((h, m)) => {
                self.frames_received += 1;
                if self.reliable {
                    self.track(&h);
                }
                Ok(Some((h, m)))
            }
            Err(source) => {
                self.frames_rejected += 1;
                if self.last_rejection.as_ref() != Some(&source) {
                    tracing::warn!(service = %self.service, error = %source, "refused frame");
                }
                self.last_rejection = Some(source.clone());
                Err(LinkError::Rejected {
                    service: self.service.clone(),
                    source,
                })
            }
        }
    }

    fn track(&mut self, h: &WireHeader) {
        let now = Instant::now();
        if self.streams.len() >= MAX_TRACKED_STREAMS
            && !self.streams.contains_key(&h.stream_id)
            && let Some(oldest) = self
                .streams
                .iter()
                .min_by_key(|(_, s)| s.last_seen)
                .map(|(k, _)| *k)
        {
            self.streams.remove(&oldest);
        }
        let s = self.streams.entry(h.stream_id).or_insert(StreamSeq {
            next_seq: h.sequence,
            last_seen: now,
        });
        if h.sequence > s.next_seq {
            self.frames_lost += h.sequence - s.next_seq;
        }
        s.next_seq = s.next_seq.max(h.sequence + 1);
        s.last_seen = now;
    }
}

/// A random 64-bit id (process id, time and std's random hasher keys).
pub(crate) fn random_id() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u32(std::process::id());
    h.write_u128(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0),
    );
    h.finish() | 1
}

/// Raw frame injection for tests (corrupted bytes, foreign frames). Not for production.
#[doc(hidden)]
#[derive(Debug)]
pub struct RawInjector {
    port: IoxPublisher<Ipc, [u8], ()>,
    _factory: PsFactory<Ipc, [u8], ()>,
    ringer: Option<Rc<Ringer>>,
    _node: IoxNode,
}

impl RawInjector {
    /// Opens a publisher on `topic` (`"transitions"`, `"weights"`, …) of the fleet.
    pub fn open(cfg: &LinkConfig, topic: &str) -> Result<Self, LinkError> {
        let all = [
            &TRANSITIONS,
            &SUMMARIES,
            &TELEMETRY,
            &TASK,
            &COMMANDS,
            &WEIGHTS,
            &HEARTBEAT_TO_SERVER,
            &HEARTBEAT_TO_ONBOARD,
        ];
        let t = all
            .into_iter()
            .find(|t| t.name == topic)
            .ok_or_else(|| LinkError::Service {
                service: topic.to_string(),
                pattern: "publish-subscribe",
                reason: "no such topic".into(),
                detail: String::new(),
            })?;
        let node = create_node(&cfg.fleet, "uav-isac-injector")?;
        let (service, factory) = open_topic(&node, &cfg.fleet, t)?;
        let bell = match t.kind {
            MessageKind::Transitions | MessageKind::Summary | MessageKind::Telemetry => {
                Bell::Server
            }
            MessageKind::Weights => Bell::Weights,
            _ => Bell::Onboard,
        };
        let ringer = Ringer::open(&node, &cfg.fleet, bell)?;
        let max = if t.kind == MessageKind::Weights {
            cfg.max_weights_bytes
        } else {
            t.max_frame
        };
        let port = factory
            .publisher_builder()
            .initial_max_slice_len(max)
            .create()
            .map_err(|e| LinkError::Port {
                service,
                port: "publisher",
                detail: format!("{e:?}"),
            })?;
        Ok(RawInjector {
            port,
            _factory: factory,
            ringer,
            _node: node,
        })
    }

    /// Sends raw bytes as one frame; returns the number of receivers.
    pub fn send(&mut self, bytes: &[u8]) -> Result<usize, LinkError> {
        let err = |op, e: String| LinkError::Transport {
            service: "raw".into(),
            op,
            detail: e,
        };
        let s = self
            .port
            .loan_slice_uninit(bytes.len())
            .map_err(|e| err("loan", format!("{e:?}")))?;
        let n = s
            .write_from_slice(bytes)
            .send()
            .map_err(|e| err("send", format!("{e:?}")))?;
        if let Some(r) = &self.ringer {
            r.ring(MessageKind::Transitions);
        }
        Ok(n)
    }
}
