//! The typed receiving port: decoding, refusing bad frames, and sequence tracking per
//! stream (gaps counted as lost frames).

#[allow(unused_imports)]
use super::*;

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
    /// Receives iceoryx2 failed: counted, logged once, and read as "nothing waiting".
    pub transport_errors: u64,
    _m: PhantomData<fn() -> M>,
}

impl<M> std::fmt::Debug for Subscriber<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Subscriber")
            .field("service", &self.service)
            .finish()
    }
}

pub(super) const MAX_TRACKED_STREAMS: usize = 256;
/// A stream silent this long is forgotten when a new one arrives (should it speak again,
/// its sequence numbering restarts from its next frame, losing no count).
pub(super) const STREAM_SEQ_SILENCE: Duration = Duration::from_secs(600);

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
            transport_errors: 0,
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
                // Not fatal: what could not be read now is read as nothing; the next call
                // tries again.
                if self.transport_errors == 0 {
                    tracing::warn!(service = %self.service, error = ?e, "iceoryx2 receive failed; counted, retried on the next call (logged once)");
                }
                self.transport_errors += 1;
                return Ok(None);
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
        // A new stream first clears out senders silent past the deadline (a restarted peer's
        // old incarnations), then, at capacity, the longest silent.
        if !self.streams.contains_key(&h.stream_id) {
            self.streams
                .retain(|_, s| now.duration_since(s.last_seen) < STREAM_SEQ_SILENCE);
        }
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
        s.next_seq = s.next_seq.max(h.sequence.saturating_add(1));
        s.last_seen = now;
    }
}
