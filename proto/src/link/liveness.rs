//! Heartbeats both ways, peer deadlines, dead-node cleanup and the ack bookkeeping, on a
//! thread of their own (its own iceoryx2 node), so neither the control loop nor the
//! learner has to call anything periodically.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::ledger::SendLedger;
use super::port::{self, Publisher, Subscriber};
use super::{LinkConfig, LinkError};
use crate::messages::{Control, Heartbeat, Role, StreamAck};
use crate::wire::DecodeError;

/// What one side knows about a peer.
#[derive(Debug, Clone, PartialEq)]
pub struct PeerStatus {
    /// Peer's role.
    pub role: Role,
    /// Peer's actor id (onboard peers).
    pub actor_id: Option<u32>,
    /// Peer's current incarnation (changes when it restarts).
    pub incarnation: u64,
    /// Heard from within the deadline.
    pub alive: bool,
    /// Time since its last heartbeat.
    pub silent_for: Duration,
    /// Peer's own uptime at its last heartbeat, in ms.
    pub uptime_ms: u64,
    /// Times it was declared dead.
    pub losses: u64,
    /// Times it came back with a new incarnation.
    pub restarts: u64,
}

#[derive(Debug)]
struct PeerEntry {
    actor_id: Option<u32>,
    incarnation: u64,
    last_seen: Instant,
    uptime_ms: u64,
    alive: bool,
    losses: u64,
    restarts: u64,
}

/// State shared by a link, its liveness thread and (on the server) its ingest side.
#[derive(Debug)]
pub(crate) struct Shared {
    pub role: Role,
    pub actor_id: Option<u32>,
    /// Id of this link (also the stream id of everything it sends).
    pub incarnation: u64,
    pub started: Instant,
    stop: AtomicBool,
    peers: Mutex<HashMap<Option<u32>, PeerEntry>>,
    peer_role: Role,
    /// Onboard: delivered, acknowledged, dropped and lost transitions of this stream.
    pub ledger: Mutex<SendLedger>,
    pub peer_losses: AtomicU64,
    pub cleanups: AtomicU64,
    /// Server: next index per transition stream, sent as acks.
    pub acks: Mutex<HashMap<u64, (u64, Instant)>>,
    pub heartbeat_rejection: Mutex<Option<DecodeError>>,
}

impl Shared {
    pub fn new(role: Role, actor_id: Option<u32>) -> Arc<Self> {
        Arc::new(Shared {
            role,
            actor_id,
            incarnation: port::random_id(),
            started: Instant::now(),
            stop: AtomicBool::new(false),
            peers: Mutex::new(HashMap::new()),
            peer_role: match role {
                Role::Server => Role::Onboard,
                Role::Onboard => Role::Server,
            },
            ledger: Mutex::new(SendLedger::default()),
            peer_losses: AtomicU64::new(0),
            cleanups: AtomicU64::new(0),
            acks: Mutex::new(HashMap::new()),
            heartbeat_rejection: Mutex::new(None),
        })
    }

    pub fn peers(&self) -> Vec<PeerStatus> {
        let now = Instant::now();
        let mut v: Vec<PeerStatus> = self
            .peers
            .lock()
            .expect("peer table")
            .values()
            .map(|p| PeerStatus {
                role: self.peer_role,
                actor_id: p.actor_id,
                incarnation: p.incarnation,
                alive: p.alive,
                silent_for: now.saturating_duration_since(p.last_seen),
                uptime_ms: p.uptime_ms,
                losses: p.losses,
                restarts: p.restarts,
            })
            .collect();
        v.sort_by_key(|p| p.actor_id);
        v
    }

    pub fn any_alive(&self) -> bool {
        self.peers
            .lock()
            .expect("peer table")
            .values()
            .any(|p| p.alive)
    }

    fn stopping(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// Server: records that stream `stream_id` is consumed up to `next_index`.
    pub fn ack(&self, stream_id: u64, next_index: u64) {
        let mut a = self.acks.lock().expect("acks");
        let e = a.entry(stream_id).or_insert((0, Instant::now()));
        e.0 = e.0.max(next_index);
        e.1 = Instant::now();
        if a.len() > 64
            && let Some(oldest) = a.iter().min_by_key(|(_, v)| v.1).map(|(k, _)| *k)
        {
            a.remove(&oldest);
        }
    }

    pub fn ledger(&self) -> std::sync::MutexGuard<'_, SendLedger> {
        self.ledger.lock().expect("send ledger")
    }

    fn account_peer_loss(&self) {
        if self.role == Role::Onboard {
            let lost = self.ledger().peer_lost();
            if lost > 0 {
                tracing::warn!(
                    transitions = lost,
                    "server died before acknowledging these transitions; counted as unacked_at_peer_loss"
                );
            }
        }
    }
}

/// Handle of a liveness thread; stops and joins it on drop.
#[derive(Debug)]
pub(crate) struct Liveness {
    shared: Arc<Shared>,
    handle: Option<JoinHandle<()>>,
}

impl Drop for Liveness {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            h.thread().unpark();
            let _ = h.join();
        }
    }
}

pub(crate) fn spawn(cfg: &LinkConfig, shared: Arc<Shared>) -> Result<Liveness, LinkError> {
    let cfg = cfg.clone();
    let sh = shared.clone();
    let (tx, rx) = std::sync::mpsc::sync_channel::<Result<(), LinkError>>(1);
    let role = shared.role;
    let handle = std::thread::Builder::new()
        .name(format!("link-liveness-{role:?}").to_lowercase())
        .spawn(move || {
            let setup = || -> Result<_, LinkError> {
                let name = match role {
                    Role::Server => "uav-isac-server-liveness".to_string(),
                    Role::Onboard => format!("uav-isac-onboard-{}-liveness", cfg.actor_id),
                };
                let node = port::create_node(&cfg.fleet, &name)?;
                let (out_t, in_t) = match role {
                    Role::Server => (&port::HEARTBEAT_TO_ONBOARD, &port::HEARTBEAT_TO_SERVER),
                    Role::Onboard => (&port::HEARTBEAT_TO_SERVER, &port::HEARTBEAT_TO_ONBOARD),
                };
                let publ = Publisher::<Control>::open(&node, &cfg, out_t, sh.incarnation, None)?;
                let sub = Subscriber::<Control>::open(&node, &cfg, in_t)?;
                Ok((node, publ, sub))
            };
            match setup() {
                Ok((node, publ, sub)) => {
                    let _ = tx.send(Ok(()));
                    run(&cfg, &sh, &node, publ, sub);
                }
                Err(e) => {
                    let _ = tx.send(Err(e));
                }
            }
        })
        .map_err(|source| LinkError::Thread {
            what: "liveness",
            source,
        })?;
    match rx.recv() {
        Ok(Ok(())) => Ok(Liveness {
            shared,
            handle: Some(handle),
        }),
        Ok(Err(e)) => {
            let _ = handle.join();
            Err(e)
        }
        Err(_) => Err(LinkError::Thread {
            what: "liveness",
            source: std::io::Error::other("liveness thread ended during setup"),
        }),
    }
}

fn run(
    cfg: &LinkConfig,
    sh: &Shared,
    node: &port::IoxNode,
    mut publ: Publisher<Control>,
    mut sub: Subscriber<Control>,
) {
    let mut next = Instant::now();
    let mut last_sweep = Instant::now();
    while !sh.stopping() {
        // 1. our heartbeat
        send_heartbeat(sh, &mut publ);
        // 2. the peers' heartbeats
        loop {
            match sub.try_recv() {
                Ok(Some((_, Control::Heartbeat(h)))) => on_heartbeat(sh, h),
                Ok(Some(_)) => {}
                Ok(None) => break,
                Err(LinkError::Rejected { source, .. }) => {
                    *sh.heartbeat_rejection.lock().expect("rejection") = Some(source);
                }
                Err(e) => {
                    tracing::warn!(error = %e, "heartbeat receive failed");
                    break;
                }
            }
        }
        // 3. deadlines
        let now = Instant::now();
        let mut lost = Vec::new();
        for p in sh.peers.lock().expect("peer table").values_mut() {
            if p.alive && now.saturating_duration_since(p.last_seen) > cfg.peer_deadline {
                p.alive = false;
                p.losses += 1;
                lost.push((p.actor_id, p.incarnation));
            }
        }
        // 4. cleanup of dead nodes, then the accounting of what the dead server never acked
        if !lost.is_empty() || last_sweep.elapsed() >= cfg.cleanup_period {
            let t0 = Instant::now();
            let st = node.try_cleanup_dead_nodes();
            last_sweep = Instant::now();
            sh.cleanups.fetch_add(st.cleanups, Ordering::Relaxed);
            for (actor, inc) in &lost {
                sh.peer_losses.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(
                    peer = ?sh.peer_role, actor = ?actor, incarnation = format_args!("{inc:#x}"),
                    deadline_ms = cfg.peer_deadline.as_millis() as u64,
                    cleaned_nodes = st.cleanups, failed_cleanups = st.failed_cleanups,
                    cleanup_us = t0.elapsed().as_micros() as u64,
                    "peer silent past its deadline: declared dead, dead nodes cleaned up"
                );
            }
            if !lost.is_empty() {
                sh.account_peer_loss();
            } else if st.cleanups > 0 {
                tracing::info!(
                    cleaned_nodes = st.cleanups,
                    "routine sweep removed dead nodes"
                );
            }
        }
        // 5. sleep to the next period (drop unparks us)
        next += cfg.heartbeat_period;
        let now = Instant::now();
        if next < now {
            next = now;
        }
        while !sh.stopping() {
            let now = Instant::now();
            if now >= next {
                break;
            }
            std::thread::park_timeout(next - now);
        }
    }
    // a last heartbeat carries the final acks of a clean shutdown
    send_heartbeat(sh, &mut publ);
}

fn send_heartbeat(sh: &Shared, publ: &mut Publisher<Control>) {
    let acks = if sh.role == Role::Server {
        sh.acks
            .lock()
            .expect("acks")
            .iter()
            .map(|(s, (n, _))| StreamAck {
                stream_id: *s,
                next_index: *n,
            })
            .collect()
    } else {
        Vec::new()
    };
    let hb = Control::Heartbeat(Heartbeat {
        role: sh.role,
        actor_id: sh.actor_id,
        incarnation: sh.incarnation,
        uptime_ms: sh.started.elapsed().as_millis() as u64,
        acks,
    });
    if let Err(e) = publ.send(&hb) {
        tracing::warn!(error = %e, "heartbeat send failed");
    }
}

fn on_heartbeat(sh: &Shared, h: Heartbeat) {
    if h.role == sh.role {
        return;
    }
    if sh.role == Role::Onboard
        && let Some(a) = h.acks.iter().find(|a| a.stream_id == sh.incarnation)
    {
        sh.ledger().acknowledged(a.next_index);
    }
    if sh.role == Role::Onboard && h.role == Role::Server {
        sh.ledger().server_heard();
    }
    let key = if sh.role == Role::Server {
        h.actor_id
    } else {
        None
    };
    let now = Instant::now();
    let mut peers = sh.peers.lock().expect("peer table");
    // A server that came back as a new process before its deadline ran out was never
    // declared dead, so what the dead one had not acknowledged must be settled here: the new
    // one never acks those indices, and a daemon held by a full send window would wait on
    // them for ever (seen on CI: a kill -9 and a fresh server within a second).
    let mut settle_old_server = false;
    match peers.get_mut(&key) {
        Some(p) => {
            if p.incarnation != h.incarnation {
                p.restarts += 1;
                settle_old_server = sh.role == Role::Onboard && h.role == Role::Server && p.alive;
                tracing::info!(peer = ?h.role, actor = ?h.actor_id, "peer restarted (new incarnation)");
            } else if !p.alive {
                tracing::info!(peer = ?h.role, actor = ?h.actor_id, "peer back");
            }
            if !p.alive {
                tracing::info!(peer = ?h.role, actor = ?h.actor_id, "peer alive again");
            }
            p.incarnation = h.incarnation;
            p.last_seen = now;
            p.uptime_ms = h.uptime_ms;
            p.alive = true;
        }
        None => {
            tracing::info!(peer = ?h.role, actor = ?h.actor_id, "peer connected");
            peers.insert(
                key,
                PeerEntry {
                    actor_id: h.actor_id,
                    incarnation: h.incarnation,
                    last_seen: now,
                    uptime_ms: h.uptime_ms,
                    alive: true,
                    losses: 0,
                    restarts: 0,
                },
            );
        }
    }
    drop(peers);
    if settle_old_server {
        sh.account_peer_loss();
        // This heartbeat is the new server's: sends reach a live server again.
        sh.ledger().server_heard();
    }
}

#[cfg(test)]
mod restart_tests {
    use super::*;

    fn server_heartbeat(incarnation: u64, acks: Vec<StreamAck>) -> Heartbeat {
        Heartbeat {
            role: Role::Server,
            actor_id: None,
            incarnation,
            uptime_ms: 0,
            acks,
        }
    }

    #[test]
    fn a_server_restarted_within_its_deadline_settles_what_the_old_one_never_acked() {
        let sh = Shared::new(Role::Onboard, Some(3));
        on_heartbeat(&sh, server_heartbeat(1, Vec::new()));
        sh.ledger().delivered(100);
        let ack = StreamAck {
            stream_id: sh.incarnation,
            next_index: 40,
        };
        on_heartbeat(&sh, server_heartbeat(1, vec![ack]));
        assert_eq!(sh.ledger().unacked(), 60);
        // Same incarnation again: nothing settled.
        on_heartbeat(&sh, server_heartbeat(1, Vec::new()));
        assert_eq!(sh.ledger().unacked(), 60);
        // A new server process, never declared dead: the old one's 60 are lost with it,
        // and the window is free for the new one.
        on_heartbeat(&sh, server_heartbeat(2, Vec::new()));
        assert_eq!(sh.ledger().unacked(), 0);
        assert_eq!(sh.ledger().unacked_lost(), 60);
        assert!(!sh.ledger().server_lost());
    }
}
