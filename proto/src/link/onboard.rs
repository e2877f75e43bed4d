//! Onboard side of the link: transitions, summaries and telemetry out; task and commands
//! in. Create it on the control thread (its iceoryx2 ports cannot move between threads);
//! weights arrive on a thread of their own ([`super::spawn_weights_receiver`]).

use std::rc::Rc;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use super::liveness::{self, Liveness, PeerStatus, Shared};
use super::port::{self, Bell, Delivery, Doorbell, Publisher, Ringer, SendReport, Subscriber};
use super::{LinkConfig, LinkError};
use crate::messages::*;
use crate::wire::DecodeError;

/// Delivered but unacknowledged transitions a sender may have in flight: half of what the
/// server's receive buffer holds in full frames, so partial frames (episode ends) and one
/// heartbeat period of acks in flight still fit.
pub const SEND_WINDOW: u64 = (port::TRANSITIONS.buffer * port::TRANSITIONS_PER_FRAME / 2) as u64;

/// The onboard end of the link. See the crate docs for an example.
#[derive(Debug)]
pub struct OnboardLink {
    cfg: LinkConfig,
    transitions: Publisher<TransitionBatch>,
    summaries: Publisher<EpisodeSummary>,
    telemetry: Publisher<Telemetry>,
    task: Subscriber<TaskConfig>,
    commands: Subscriber<Control>,
    doorbell: Doorbell,
    next_index: u64,
    transitions_sent: u64,
    transitions_dropped: u64,
    shared: Arc<Shared>,
    _liveness: Liveness,
    _ringer: Option<Rc<Ringer>>,
    _node: port::IoxNode,
}

impl OnboardLink {
    /// Joins the fleet as actor `cfg.actor_id`: opens every service, starts the heartbeat
    /// thread. Cleans up dead nodes of the fleet first.
    pub fn open(cfg: &LinkConfig) -> Result<Self, LinkError> {
        let shared = Shared::new(Role::Onboard, Some(cfg.actor_id));
        let node = port::create_node(&cfg.fleet, &format!("uav-isac-onboard-{}", cfg.actor_id))?;
        let ringer = Some(Ringer::open(&node, &cfg.fleet, Bell::Server)?);
        let id = shared.incarnation;
        let transitions = Publisher::open(&node, cfg, &port::TRANSITIONS, id, ringer.clone())?;
        let summaries = Publisher::open(&node, cfg, &port::SUMMARIES, id, ringer.clone())?;
        let telemetry = Publisher::open(&node, cfg, &port::TELEMETRY, id, ringer.clone())?;
        let task = Subscriber::open(&node, cfg, &port::TASK)?;
        let commands = Subscriber::open(&node, cfg, &port::COMMANDS)?;
        let doorbell = Doorbell::open(&node, &cfg.fleet, Bell::Onboard)?;
        let liveness = liveness::spawn(cfg, shared.clone())?;
        tracing::info!(fleet = %cfg.fleet, actor = cfg.actor_id, stream = format_args!("{id:#x}"), "onboard link open");
        Ok(OnboardLink {
            cfg: cfg.clone(),
            transitions,
            summaries,
            telemetry,
            task,
            commands,
            doorbell,
            next_index: 0,
            transitions_sent: 0,
            transitions_dropped: 0,
            shared,
            _liveness: liveness,
            _ringer: ringer,
            _node: node,
        })
    }

    /// Sends one transition (a frame of one). Never blocks longer than the send timeout;
    /// a transition that cannot be delivered is dropped and counted.
    pub fn send_transition(&mut self, t: &Transition) -> Result<Delivery, LinkError> {
        self.send_chunk(std::slice::from_ref(t))
    }

    /// Sends transitions in frames of up to 32. Drops are counted per transition.
    pub fn send_transitions(&mut self, ts: &[Transition]) -> Result<SendReport, LinkError> {
        let mut rep = SendReport::default();
        for chunk in ts.chunks(port::TRANSITIONS_PER_FRAME) {
            if self.send_chunk(chunk)?.is_delivered() {
                rep.delivered += chunk.len();
            } else {
                rep.dropped += chunk.len();
            }
        }
        Ok(rep)
    }

    fn send_chunk(&mut self, chunk: &[Transition]) -> Result<Delivery, LinkError> {
        let first = self.next_index;
        // The ledger stays locked across the send, so a peer loss declared meanwhile sees
        // either none of this frame or all of it.
        let mut ledger = self.shared.ledger();
        let d = if ledger.server_lost() {
            Delivery::ServerLost
        } else {
            self.transitions.send_raw(&TransitionBatchRef {
                first_index: first,
                items: chunk,
            })?
        };
        let n = chunk.len() as u64;
        self.next_index += n;
        self.transitions_sent += n;
        if d.is_delivered() {
            ledger.delivered(self.next_index);
        } else {
            ledger.dropped(first, n);
            let before = self.transitions_dropped;
            self.transitions_dropped += n;
            drop(ledger);
            // log the first drop and then at every doubling, never per frame
            if before == 0 || (before.leading_zeros() != self.transitions_dropped.leading_zeros()) {
                tracing::warn!(dropped_total = self.transitions_dropped, reason = ?d, "transitions dropped");
            }
        }
        Ok(d)
    }

    /// Sends an episode summary (reliable topic: bounded wait, then drop and count).
    pub fn send_summary(&mut self, s: &EpisodeSummary) -> Result<Delivery, LinkError> {
        self.summaries.send(s)
    }

    /// Sends telemetry (latest wins; a full receiver loses the oldest report).
    pub fn send_telemetry(&mut self, t: &Telemetry) -> Result<Delivery, LinkError> {
        self.telemetry.send(t)
    }

    /// The newest task addressed to this actor, if one arrived since the last call.
    pub fn try_recv_task(&mut self) -> Result<Option<TaskConfig>, LinkError> {
        let mut latest = None;
        while let Some((_, t)) = self.task.try_recv()? {
            if t.actor.is_none_or(|a| a == self.cfg.actor_id) {
                latest = Some(t);
            }
        }
        Ok(latest)
    }

    /// The next command addressed to this actor.
    pub fn try_recv_command(&mut self) -> Result<Option<Control>, LinkError> {
        while let Some((_, c)) = self.commands.try_recv()? {
            if c.is_for(self.cfg.actor_id) && !matches!(c, Control::Heartbeat(_)) {
                return Ok(Some(c));
            }
        }
        Ok(None)
    }

    /// Blocks until a task or command may be waiting, or `timeout` passes (spins for
    /// [`LinkConfig::spin`] first). Returns whether something is waiting.
    pub fn wait(&mut self, timeout: Duration) -> bool {
        let ready = |s: &Self| s.task.has_frames() || s.commands.has_frames();
        wait_on(&self.doorbell, self.cfg.spin, timeout, || ready(self))
    }

    /// Whether the server's heartbeats arrive within the deadline.
    pub fn server_alive(&self) -> bool {
        self.shared.any_alive()
    }

    /// What this side knows about the server (None until its first heartbeat).
    pub fn server_status(&self) -> Option<PeerStatus> {
        self.shared.peers().into_iter().next()
    }

    /// Last refused heartbeat frame, e.g. a server speaking another schema.
    pub fn peer_problem(&self) -> Option<DecodeError> {
        self.shared
            .heartbeat_rejection
            .lock()
            .expect("rejection")
            .clone()
    }

    /// Id of this link; transitions carry it as their stream id.
    pub fn stream_id(&self) -> u64 {
        self.shared.incarnation
    }

    /// This link's transition stream so far (what episode summaries carry).
    pub fn stream_counters(&self) -> StreamCounters {
        StreamCounters {
            sent: self.transitions_sent,
            dropped: self.transitions_dropped,
        }
    }

    /// Counters for [`Telemetry::link`].
    pub fn counters(&self) -> LinkCounters {
        let frames_dropped = self.transitions.frames_dropped + self.summaries.frames_dropped;
        LinkCounters {
            transitions_sent: self.transitions_sent,
            transitions_dropped: self.transitions_dropped,
            transitions_unacked_at_peer_loss: self.shared.ledger().unacked_lost(),
            frames_sent: self.transitions.frames_sent
                + self.summaries.frames_sent
                + self.telemetry.frames_sent,
            frames_dropped,
            frames_received: self.task.frames_received + self.commands.frames_received,
            frames_rejected: self.task.frames_rejected + self.commands.frames_rejected,
            frames_lost: self.commands.frames_lost,
            peer_losses: self.shared.peer_losses.load(Ordering::Relaxed),
            transport_errors: self.transitions.transport_errors
                + self.summaries.transport_errors
                + self.telemetry.transport_errors
                + self.task.transport_errors
                + self.commands.transport_errors,
        }
    }

    /// Transitions delivered but not yet acknowledged by the server.
    pub fn transitions_unacked(&self) -> u64 {
        self.shared.ledger().unacked()
    }

    /// Stream index range `[first, end)` that was delivered to the last server to die but
    /// never acknowledged by it (transitions dropped inside it are counted as dropped, not
    /// here). None until a server dies with transitions unacknowledged.
    pub fn last_peer_loss(&self) -> Option<std::ops::Range<u64>> {
        self.shared.ledger().last_loss().map(|(a, b)| a..b)
    }

    /// Whether a live server has left [`SEND_WINDOW`] delivered transitions unacknowledged:
    /// one more frame could then find its receive buffer full and be dropped, so the sender
    /// should wait for acks instead (credit-based flow control; acks come with the server's
    /// heartbeats). With no live server nothing is held: sends are counted as dropped.
    pub fn send_window_full(&self) -> bool {
        self.transitions_unacked() >= SEND_WINDOW && self.server_alive()
    }
}

/// Spin on `ready` for `spin`, then block on the doorbell until `timeout`.
pub(crate) fn wait_on(
    bell: &Doorbell,
    spin: Duration,
    timeout: Duration,
    mut ready: impl FnMut() -> bool,
) -> bool {
    if ready() {
        return true;
    }
    let start = Instant::now();
    let spin = spin.min(timeout);
    while start.elapsed() < spin {
        if ready() {
            return true;
        }
        std::hint::spin_loop();
    }
    let end = start + timeout;
    loop {
        let now = Instant::now();
        if ready() {
            bell.clear();
            return true;
        }
        if now >= end {
            return false;
        }
        bell.wait(end - now);
        if ready() {
            return true;
        }
    }
}
