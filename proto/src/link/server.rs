//! Server side of the link: transitions, summaries and telemetry in; task, commands and
//! weights out (task and weights through a thread of their own). Create it on the thread that drains the transitions (its iceoryx2 ports
//! cannot move between threads).

use std::collections::HashMap;
use std::rc::Rc;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use super::liveness::{self, Liveness, PeerStatus, Shared};
use super::onboard::wait_on;
use super::port::{self, Bell, Delivery, Doorbell, Publisher, Ringer, Subscriber};
use super::weights::WeightsPublisher;
use super::{LinkConfig, LinkError};
use crate::messages::*;
use crate::wire::DecodeError;

/// Server-side counters, for the server's log and run summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ServerCounters {
    /// Transitions received.
    pub transitions_received: u64,
    /// Transitions sent on a stream that this server never received, lost anywhere: per
    /// stream, the indices from its first frame here to the larger of the last index seen and
    /// the `stream.sent` of its last episode summary, less what arrived (so gaps inside the
    /// stream and what was dropped after its last frame count), and at least what the sender
    /// itself reports dropped (which covers what it dropped before the first frame).
    pub transitions_lost: u64,
    /// Transitions the senders report they could not deliver (their `stream.dropped`, from
    /// each stream's last summary): the part of `transitions_lost` known at the sender.
    pub transitions_dropped_onboard: u64,
    /// Frames received on every topic.
    pub frames_received: u64,
    /// Frames refused (bad header, other schema, CRC, decode).
    pub frames_rejected: u64,
    /// Frame sequence gaps on reliable topics.
    pub frames_lost: u64,
    /// Summaries received.
    pub summaries_received: u64,
    /// Weights publications handed to the weights thread.
    pub weights_published: u64,
    /// Command frames not delivered (no onboard, or buffer full).
    pub frames_dropped: u64,
    /// Times an onboard was declared dead.
    pub peer_losses: u64,
    /// Streams dropped from the per-stream table: silent past [`STREAM_SILENCE`], or the
    /// longest silent of a table full at [`MAX_STREAMS`]; their loss counts stay in the
    /// totals.
    pub streams_evicted: u64,
    /// Receives and command sends iceoryx2 itself failed (counted, logged once, skipped;
    /// the weights thread logs its own).
    pub transport_errors: u64,
}

/// Most transition streams the server keeps apart (a stream per onboard link incarnation;
/// a long run with restarting daemons, or forged stream ids, would otherwise grow the table
/// without bound).
pub const MAX_STREAMS: usize = 1024;

/// A stream silent this long is done (its link closed or died): the next new stream evicts it.
pub const STREAM_SILENCE: Duration = Duration::from_secs(600);

/// The per-stream table, bounded: a new stream evicts the streams silent past
/// [`STREAM_SILENCE`], and into a table still full at [`MAX_STREAMS`] the one silent longest.
/// What evicted streams counted stays in the totals.
#[derive(Debug)]
struct StreamTable {
    map: HashMap<u64, StreamStats>,
    silence: Duration,
    evicted_lost: u64,
    evicted_dropped: u64,
    evictions: u64,
}

impl Default for StreamTable {
    fn default() -> Self {
        StreamTable {
            map: HashMap::new(),
            silence: STREAM_SILENCE,
            evicted_lost: 0,
            evicted_dropped: 0,
            evictions: 0,
        }
    }
}

impl StreamTable {
    fn evict(&mut self, stream_id: u64) {
        if let Some(gone) = self.map.remove(&stream_id) {
            self.evicted_lost += gone.not_received();
            self.evicted_dropped += gone.reported.dropped;
            self.evictions += 1;
            tracing::debug!(
                stream = format_args!("{stream_id:#x}"),
                "stream evicted from the table"
            );
        }
    }

    fn entry(&mut self, stream_id: u64, actor_id: u32, first_index: u64) -> &mut StreamStats {
        if !self.map.contains_key(&stream_id) {
            let silent: Vec<u64> = self
                .map
                .values()
                .filter(|s| s.last_seen.elapsed() > self.silence)
                .map(|s| s.stream_id)
                .collect();
            for id in silent {
                self.evict(id);
            }
        }
        if self.map.len() >= MAX_STREAMS
            && !self.map.contains_key(&stream_id)
            && let Some(oldest) = self
                .map
                .values()
                .min_by_key(|s| s.last_seen)
                .map(|s| s.stream_id)
        {
            self.evict(oldest);
        }
        let s = self
            .map
            .entry(stream_id)
            .or_insert_with(|| StreamStats::new(stream_id, actor_id, first_index));
        s.last_seen = Instant::now();
        s
    }

    fn lost(&self) -> u64 {
        self.evicted_lost
            + self
                .map
                .values()
                .map(StreamStats::not_received)
                .sum::<u64>()
    }

    fn dropped_onboard(&self) -> u64 {
        self.evicted_dropped + self.map.values().map(|s| s.reported.dropped).sum::<u64>()
    }
}

/// What the server knows about one transition stream (one onboard link incarnation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StreamStats {
    /// Stream id (the onboard link's incarnation).
    pub stream_id: u64,
    /// Actor id of its first transition.
    pub actor_id: u32,
    /// Index of the first transition this server saw.
    pub first_index: u64,
    /// Index after the last transition seen.
    pub next_index: u64,
    /// Transitions received.
    pub received: u64,
    /// Transitions missing between `first_index` and `next_index`.
    pub lost: u64,
    /// The sender's own count, from its last episode summary on this stream.
    pub reported: StreamCounters,
    /// When a frame or summary of this stream last arrived.
    last_seen: Instant,
}

impl StreamStats {
    fn new(stream_id: u64, actor_id: u32, first_index: u64) -> Self {
        StreamStats {
            stream_id,
            actor_id,
            first_index,
            next_index: first_index,
            received: 0,
            lost: 0,
            reported: StreamCounters::default(),
            last_seen: Instant::now(),
        }
    }

    /// Transitions of this stream never received here (see
    /// [`ServerCounters::transitions_lost`]).
    pub fn not_received(&self) -> u64 {
        let known = self.next_index.max(self.reported.sent);
        known
            .saturating_sub(self.first_index)
            .saturating_sub(self.received)
            .max(self.reported.dropped)
    }
}

/// The server end of the link. See the crate docs for an example.
#[derive(Debug)]
pub struct ServerLink {
    cfg: LinkConfig,
    transitions: Subscriber<TransitionBatch>,
    summaries: Subscriber<EpisodeSummary>,
    telemetry: Subscriber<Telemetry>,
    commands: Publisher<Control>,
    doorbell: Doorbell,
    streams: StreamTable,
    transitions_received: u64,
    transitions_gaps: u64,
    summaries_received: u64,
    weights: WeightsPublisher,
    shared: Arc<Shared>,
    _liveness: Liveness,
    _ringer: Option<Rc<Ringer>>,
    _node: port::IoxNode,
}

impl ServerLink {
    /// Serves the fleet: opens every service, starts the heartbeat and weights threads.
    /// Cleans up dead nodes of the fleet first.
    pub fn open(cfg: &LinkConfig) -> Result<Self, LinkError> {
        let shared = Shared::new(Role::Server, None);
        let node = port::create_node(&cfg.fleet, "uav-isac-server")?;
        let ringer = Some(Ringer::open(&node, &cfg.fleet, Bell::Onboard)?);
        let id = shared.incarnation;
        let transitions = Subscriber::open(&node, cfg, &port::TRANSITIONS)?;
        let summaries = Subscriber::open(&node, cfg, &port::SUMMARIES)?;
        let telemetry = Subscriber::open(&node, cfg, &port::TELEMETRY)?;
        let commands = Publisher::open(&node, cfg, &port::COMMANDS, id, ringer.clone())?;
        let doorbell = Doorbell::open(&node, &cfg.fleet, Bell::Server)?;
        let weights = WeightsPublisher::spawn(cfg, id)?;
        let liveness = liveness::spawn(cfg, shared.clone())?;
        tracing::info!(fleet = %cfg.fleet, "server link open");
        Ok(ServerLink {
            cfg: cfg.clone(),
            transitions,
            summaries,
            telemetry,
            commands,
            doorbell,
            streams: StreamTable::default(),
            transitions_received: 0,
            transitions_gaps: 0,
            summaries_received: 0,
            weights,
            shared,
            _liveness: liveness,
            _ringer: ringer,
            _node: node,
        })
    }

    /// Next transition frame, if any. Lost transitions (index gaps) are counted; the batch
    /// is acknowledged to its sender with the next heartbeat.
    pub fn try_recv_transitions(&mut self) -> Result<Option<TransitionBatch>, LinkError> {
        let Some((h, b)) = self.transitions.try_recv()? else {
            return Ok(None);
        };
        let n = b.items.len() as u64;
        let actor_id = b.items.first().map_or(0, |t| t.actor_id);
        let s = self.streams.entry(h.stream_id, actor_id, b.first_index);
        if s.received == 0 && s.next_index == s.first_index {
            // The first frame of a stream a summary announced: the stream starts here.
            (s.first_index, s.next_index) = (b.first_index, b.first_index);
        }
        s.received += n;
        if b.first_index > s.next_index {
            let gap = b.first_index - s.next_index;
            s.lost += gap;
            self.transitions_gaps += gap;
            tracing::warn!(
                stream = format_args!("{:#x}", h.stream_id),
                lost = gap,
                gaps_total = self.transitions_gaps,
                "transition stream has a gap (sender dropped frames)"
            );
        }
        s.next_index = s.next_index.max(b.first_index.saturating_add(n));
        self.transitions_received += n;
        self.shared.ack(h.stream_id, s.next_index);
        Ok(Some(b))
    }

    /// Appends every waiting transition to `out`; returns how many. On a refused frame it
    /// stops and returns the error (what was appended stays appended).
    pub fn drain_transitions(&mut self, out: &mut Vec<Transition>) -> Result<usize, LinkError> {
        let mut n = 0;
        while let Some(b) = self.try_recv_transitions()? {
            n += b.items.len();
            out.extend(b.items);
        }
        Ok(n)
    }

    /// Next episode summary, if any. Its `stream` counters update the loss figure of the
    /// sender's transition stream.
    pub fn try_recv_summary(&mut self) -> Result<Option<EpisodeSummary>, LinkError> {
        let Some((h, s)) = self.summaries.try_recv()? else {
            return Ok(None);
        };
        self.summaries_received += 1;
        // Summaries and transitions of one onboard link share its stream id.
        let st = self.streams.entry(h.stream_id, s.actor_id, 0);
        st.reported.sent = st.reported.sent.max(s.stream.sent);
        st.reported.dropped = st.reported.dropped.max(s.stream.dropped);
        Ok(Some(s))
    }

    /// Next telemetry report, if any.
    pub fn try_recv_telemetry(&mut self) -> Result<Option<Telemetry>, LinkError> {
        Ok(self.telemetry.try_recv()?.map(|(_, t)| t))
    }

    /// Blocks until a transition, summary or telemetry frame may be waiting, or `timeout`
    /// passes (spins for [`LinkConfig::spin`] first). Returns whether something is waiting.
    pub fn wait(&mut self, timeout: Duration) -> bool {
        let ready = |s: &Self| {
            s.transitions.has_frames() || s.summaries.has_frames() || s.telemetry.has_frames()
        };
        wait_on(&self.doorbell, self.cfg.spin, timeout, || ready(self))
    }

    /// Publishes the task for the next episodes through the latest-wins thread: only the
    /// newest task is kept, and onboards that join later get it within
    /// [`LinkConfig::weights_refresh`]. Returns at once.
    pub fn publish_task(&mut self, t: TaskConfig) {
        self.weights.publish_task(t);
    }

    /// Sends a command (`Start`, `Stop`, `Shutdown`; heartbeats are sent for you).
    pub fn send_command(&mut self, c: &Control) -> Result<Delivery, LinkError> {
        self.commands.send(c)
    }

    /// Hands weights to the weights thread, which encodes and publishes them (only the
    /// latest is kept) and re-offers them to late joiners. Returns at once.
    pub fn publish_weights(&mut self, w: ActorWeights) {
        self.weights.publish(w);
    }

    /// What this side knows about every onboard it has heard from.
    pub fn peers(&self) -> Vec<PeerStatus> {
        self.shared.peers()
    }

    /// Whether any onboard's heartbeats arrive within the deadline.
    pub fn any_onboard_alive(&self) -> bool {
        self.shared.any_alive()
    }

    /// Last refused heartbeat frame, e.g. an onboard speaking another schema.
    pub fn peer_problem(&self) -> Option<DecodeError> {
        self.shared
            .heartbeat_rejection
            .lock()
            .expect("rejection")
            .clone()
    }

    /// Every transition stream seen, by actor id.
    pub fn streams(&self) -> Vec<StreamStats> {
        let mut v: Vec<_> = self.streams.map.values().copied().collect();
        v.sort_by_key(|s| (s.actor_id, s.stream_id));
        v
    }

    /// Counters for the server's log and summary.
    pub fn counters(&self) -> ServerCounters {
        ServerCounters {
            transitions_received: self.transitions_received,
            transitions_lost: self.streams.lost(),
            transitions_dropped_onboard: self.streams.dropped_onboard(),
            frames_received: self.transitions.frames_received
                + self.summaries.frames_received
                + self.telemetry.frames_received,
            frames_rejected: self.transitions.frames_rejected
                + self.summaries.frames_rejected
                + self.telemetry.frames_rejected,
            frames_lost: self.transitions.frames_lost + self.summaries.frames_lost,
            summaries_received: self.summaries_received,
            weights_published: self.weights.published(),
            frames_dropped: self.commands.frames_dropped,
            peer_losses: self.shared.peer_losses.load(Ordering::Relaxed),
            streams_evicted: self.streams.evictions,
            transport_errors: self.transitions.transport_errors
                + self.summaries.transport_errors
                + self.telemetry.transport_errors
                + self.commands.transport_errors,
        }
    }
}

#[cfg(test)]
mod stream_table {
    use super::*;

    #[test]
    fn a_full_table_evicts_the_longest_silent_stream_and_keeps_its_counts() {
        let mut t = StreamTable::default();
        for id in 0..MAX_STREAMS as u64 {
            let s = t.entry(id, 1, 0);
            s.next_index = 10;
            s.received = 10 - (id == 0) as u64; // stream 0 lost one transition
            if id == 0 {
                // stream 0 is then silent longer than any other, whatever the clock's grain
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        assert_eq!(t.lost(), 1);
        // stream 0 is the longest silent; a new stream takes its place
        t.entry(1, 1, 0);
        t.entry(u64::MAX, 1, 0);
        assert_eq!(t.map.len(), MAX_STREAMS);
        assert!(!t.map.contains_key(&0) && t.map.contains_key(&1));
        assert_eq!((t.evictions, t.lost()), (1, 1));
    }

    #[test]
    fn streams_silent_past_the_deadline_go_when_a_new_one_comes() {
        let mut t = StreamTable {
            silence: Duration::from_millis(5),
            ..StreamTable::default()
        };
        t.entry(1, 1, 0).next_index = 4; // 4 sent, none received: lost
        t.entry(2, 1, 0);
        std::thread::sleep(Duration::from_millis(10));
        t.entry(2, 1, 0); // heard again: stays
        t.entry(3, 1, 0); // new: stream 1 is past the deadline
        assert!(!t.map.contains_key(&1) && t.map.contains_key(&2));
        assert_eq!((t.evictions, t.lost()), (1, 4));
    }
}
