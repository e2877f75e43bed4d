//! The typed sending port: framing, bounded retry and drop-and-count on reliable topics.

#[allow(unused_imports)]
use super::*;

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
    /// iceoryx2 itself failed to loan or send the frame (not a full buffer): dropped,
    /// counted in `transport_errors`, logged once per operation; the port stays usable.
    TransportFailed,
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
    /// Loans and sends iceoryx2 failed (each frame counted in `frames_dropped` too).
    pub transport_errors: u64,
    transport_said: [bool; 2],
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
            transport_errors: 0,
            transport_said: [false; 2],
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
        // A transport failure drops this frame, never the process: the caller's accounting
        // treats it like any undelivered frame.
        let sample = match self.port.loan_slice_uninit(self.scratch.len()) {
            Ok(s) => s,
            Err(e) => {
                self.transport_failed(0, "loan", &format!("{e:?}"));
                return Ok(Delivery::TransportFailed);
            }
        };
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
                self.frames_sent -= 1;
                self.transport_failed(1, "send", &format!("{e:?}"));
                return Ok(Delivery::TransportFailed);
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

    /// Counts and (the first time per operation) logs a frame iceoryx2 failed to loan or
    /// send.
    fn transport_failed(&mut self, op_index: usize, op: &'static str, detail: &str) {
        self.transport_errors += 1;
        self.frames_dropped += 1;
        if !std::mem::replace(&mut self.transport_said[op_index], true) {
            tracing::warn!(service = %self.service, op, error = detail, "iceoryx2 failed; frame dropped and counted (logged once per operation)");
        }
    }

    /// Connects to new subscribers (delivers the history to them).
    pub fn update_connections(&self) {
        if let Err(e) = self.port.update_connections() {
            tracing::debug!(service = %self.service, error = ?e, "update_connections failed");
        }
    }
}
