//! Weights: the server publishes from a thread of its own (encode, publish, refresh
//! connections for late joiners); the onboard receives, decodes and verifies on a thread of
//! its own and hands finished [`ActorWeights`] to a callback.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::port::{self, Bell, Doorbell, Publisher, Ringer, Subscriber};
use super::{LinkConfig, LinkError};
use crate::messages::{ActorWeights, TaskConfig};

#[derive(Debug, Default)]
struct WpInner {
    slot: Mutex<Slots>,
    cv: Condvar,
    stop: AtomicBool,
    published: AtomicU64,
}

#[derive(Debug, Default)]
struct Slots {
    weights: Option<ActorWeights>,
    task: Option<TaskConfig>,
}

impl Slots {
    fn is_empty(&self) -> bool {
        self.weights.is_none() && self.task.is_none()
    }
}

/// Server-side thread for the latest-wins topics, weights and task (owned by
/// [`super::ServerLink`]): encodes and publishes off the learner thread, and refreshes
/// connections every `weights_refresh` so late joiners get both within that time.
#[derive(Debug)]
pub(crate) struct WeightsPublisher {
    inner: Arc<WpInner>,
    handle: Option<JoinHandle<()>>,
}

impl WeightsPublisher {
    pub fn spawn(cfg: &LinkConfig, stream_id: u64) -> Result<Self, LinkError> {
        let inner = Arc::new(WpInner::default());
        let (tx, rx) = std::sync::mpsc::sync_channel::<Result<(), LinkError>>(1);
        let cfg = cfg.clone();
        let inn = inner.clone();
        let handle = std::thread::Builder::new()
            .name("link-weights-pub".into())
            .spawn(move || {
                let setup = || -> Result<_, LinkError> {
                    let node = port::create_node(&cfg.fleet, "uav-isac-server-weights")?;
                    let ringer = Some(Ringer::open(&node, &cfg.fleet, Bell::Weights)?);
                    let publ = Publisher::<ActorWeights>::open(&node, &cfg, &port::WEIGHTS, stream_id, ringer.clone())?;
                    let task_ringer = Some(Ringer::open(&node, &cfg.fleet, Bell::Onboard)?);
                    let task = Publisher::<TaskConfig>::open(&node, &cfg, &port::TASK, stream_id, task_ringer)?;
                    Ok((node, ringer, publ, task))
                };
                match setup() {
                    Ok((_node, ringer, mut publ, mut task_publ)) => {
                        let _ = tx.send(Ok(()));
                        let mut subs = publ.subscriber_count();
                        while !inn.stop.load(Ordering::Relaxed) {
                            let (next, next_task) = {
                                let g = inn.slot.lock().expect("weights slot");
                                let (mut g, _) = inn
                                    .cv
                                    .wait_timeout_while(g, cfg.weights_refresh, |s| {
                                        s.is_empty() && !inn.stop.load(Ordering::Relaxed)
                                    })
                                    .expect("weights slot");
                                (g.weights.take(), g.task.take())
                            };
                            if let Some(t) = next_task
                                && let Err(e) = task_publ.send(&t)
                            {
                                tracing::error!(task = t.task_id, error = %e, "task not published");
                            }
                            task_publ.update_connections();
                            if let Some(w) = next {
                                match publ.send(&w) {
                                    Ok(d) => tracing::debug!(version = w.version, delivery = ?d, "weights published"),
                                    Err(e) => tracing::error!(version = w.version, error = %e, "weights not published"),
                                }
                            }
                            // late joiners get the history (the current weights) from here
                            publ.update_connections();
                            let now = publ.subscriber_count();
                            if now != subs {
                                subs = now;
                                if let Some(r) = &ringer {
                                    r.ring(crate::MessageKind::Weights);
                                }
                            }
                        }
                    }
                    Err(e) => {
                        let _ = tx.send(Err(e));
                    }
                }
            })
            .map_err(|source| LinkError::Thread { what: "weights publisher", source })?;
        match rx.recv() {
            Ok(Ok(())) => Ok(WeightsPublisher {
                inner,
                handle: Some(handle),
            }),
            Ok(Err(e)) => {
                let _ = handle.join();
                Err(e)
            }
            Err(_) => Err(LinkError::Thread {
                what: "weights publisher",
                source: std::io::Error::other("thread ended during setup"),
            }),
        }
    }

    pub fn publish_task(&self, t: TaskConfig) {
        self.inner.slot.lock().expect("weights slot").task = Some(t);
        self.inner.cv.notify_one();
    }

    pub fn publish(&self, w: ActorWeights) {
        self.inner.slot.lock().expect("weights slot").weights = Some(w);
        self.inner.published.fetch_add(1, Ordering::Relaxed);
        self.inner.cv.notify_one();
    }

    pub fn published(&self) -> u64 {
        self.inner.published.load(Ordering::Relaxed)
    }
}

impl Drop for WeightsPublisher {
    fn drop(&mut self) {
        self.inner.stop.store(true, Ordering::Relaxed);
        self.inner.cv.notify_all();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// Who published a weights update: the id of the publishing server link, new for every
/// server process. Versions compare only within one source (a restarted server starts its
/// count again; a resumed one continues it, from a new source).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct WeightsSource(pub u64);

/// Onboard-side weights port. Create it on the thread that waits for weights (or use
/// [`spawn_weights_receiver`]).
#[derive(Debug)]
pub struct WeightsReceiver {
    sub: Subscriber<ActorWeights>,
    bell: Doorbell,
    last: Option<(WeightsSource, u64, u32)>,
    source: WeightsSource,
    /// Verified weights returned.
    pub received: u64,
    /// Weights refused (frame or verification).
    pub rejected: u64,
    _node: port::IoxNode,
}

impl WeightsReceiver {
    /// Opens the weights topic of the fleet.
    pub fn open(cfg: &LinkConfig) -> Result<Self, LinkError> {
        let node = port::create_node(
            &cfg.fleet,
            &format!("uav-isac-onboard-{}-weights", cfg.actor_id),
        )?;
        let sub = Subscriber::open(&node, cfg, &port::WEIGHTS)?;
        let bell = Doorbell::open(&node, &cfg.fleet, Bell::Weights)?;
        Ok(WeightsReceiver {
            sub,
            bell,
            last: None,
            source: WeightsSource(0),
            received: 0,
            rejected: 0,
            _node: node,
        })
    }

    /// The newest verified weights waiting, if any. A repeat of the last returned weights
    /// (same version and checksum) is skipped. A refused frame or failed verification is
    /// returned as an error (the frame is consumed; call again).
    pub fn try_recv(&mut self) -> Result<Option<ActorWeights>, LinkError> {
        let mut newest = None;
        loop {
            match self.sub.try_recv() {
                Ok(Some((h, w))) => {
                    self.source = WeightsSource(h.stream_id);
                    newest = Some(w)
                }
                Ok(None) => break,
                Err(e) => {
                    self.rejected += 1;
                    return Err(e);
                }
            }
        }
        let Some(w) = newest else { return Ok(None) };
        if self.last == Some((self.source, w.version, w.checksum)) {
            return Ok(None);
        }
        if let Err(source) = w.verify() {
            self.rejected += 1;
            return Err(LinkError::BadWeights {
                service: self.sub.service.clone(),
                version: w.version,
                source,
            });
        }
        self.last = Some((self.source, w.version, w.checksum));
        self.received += 1;
        Ok(Some(w))
    }

    /// Who published the weights last returned (or refused).
    pub fn source(&self) -> WeightsSource {
        self.source
    }

    /// Blocks until verified weights arrive or `timeout` passes.
    pub fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<ActorWeights>, LinkError> {
        let end = Instant::now() + timeout;
        loop {
            if let Some(w) = self.try_recv()? {
                return Ok(Some(w));
            }
            let now = Instant::now();
            if now >= end {
                return Ok(None);
            }
            self.bell.wait(end - now);
        }
    }
}

#[derive(Debug, Default)]
struct WtStats {
    stop: AtomicBool,
    received: AtomicU64,
    rejected: AtomicU64,
    last_version: AtomicU64,
    last_ready_us: AtomicU64,
    last_error: Mutex<Option<String>>,
}

/// A running weights thread; stops and joins on drop (within ~100 ms).
#[derive(Debug)]
pub struct WeightsThread {
    stats: Arc<WtStats>,
    handle: Option<JoinHandle<()>>,
}

impl WeightsThread {
    /// Verified weights handed to the callback.
    pub fn received(&self) -> u64 {
        self.stats.received.load(Ordering::Relaxed)
    }
    /// Weights refused.
    pub fn rejected(&self) -> u64 {
        self.stats.rejected.load(Ordering::Relaxed)
    }
    /// Version of the last weights handed over (0 before the first).
    pub fn last_version(&self) -> u64 {
        self.stats.last_version.load(Ordering::Relaxed)
    }
    /// Receive + decode + verify time of the last weights, in µs.
    pub fn last_ready_us(&self) -> u64 {
        self.stats.last_ready_us.load(Ordering::Relaxed)
    }
    /// The last refusal, in words.
    pub fn last_error(&self) -> Option<String> {
        self.stats.last_error.lock().expect("stats").clone()
    }
}

impl Drop for WeightsThread {
    fn drop(&mut self) {
        self.stats.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// Starts a thread that waits for weights, decodes and verifies them there, and calls
/// `on_weights` with each new verified [`ActorWeights`] (build the actor inside the
/// callback and hand it to the control loop). Refusals are logged and counted.
pub fn spawn_weights_receiver<F>(
    cfg: &LinkConfig,
    mut on_weights: F,
) -> Result<WeightsThread, LinkError>
where
    F: FnMut(ActorWeights, WeightsSource) + Send + 'static,
{
    let stats = Arc::new(WtStats::default());
    let st = stats.clone();
    let cfg = cfg.clone();
    let (tx, rx) = std::sync::mpsc::sync_channel::<Result<(), LinkError>>(1);
    let handle = std::thread::Builder::new()
        .name("link-weights-rx".into())
        .spawn(move || {
            let mut rxp = match WeightsReceiver::open(&cfg) {
                Ok(r) => {
                    let _ = tx.send(Ok(()));
                    r
                }
                Err(e) => {
                    let _ = tx.send(Err(e));
                    return;
                }
            };
            while !st.stop.load(Ordering::Relaxed) {
                if !rxp.sub.has_frames() {
                    rxp.bell.wait(Duration::from_millis(100));
                }
                let t0 = Instant::now();
                match rxp.try_recv() {
                    Ok(Some(w)) => {
                        st.last_ready_us.store(t0.elapsed().as_micros() as u64, Ordering::Relaxed);
                        st.received.fetch_add(1, Ordering::Relaxed);
                        st.last_version.store(w.version, Ordering::Relaxed);
                        on_weights(w, rxp.source());
                    }
                    Ok(None) => {}
                    Err(e) => {
                        st.rejected.fetch_add(1, Ordering::Relaxed);
                        tracing::warn!(error = %e, "weights update refused; the current policy keeps flying");
                        *st.last_error.lock().expect("stats") = Some(e.to_string());
                    }
                }
            }
        })
        .map_err(|source| LinkError::Thread { what: "weights receiver", source })?;
    match rx.recv() {
        Ok(Ok(())) => Ok(WeightsThread {
            stats,
            handle: Some(handle),
        }),
        Ok(Err(e)) => {
            let _ = handle.join();
            Err(e)
        }
        Err(_) => Err(LinkError::Thread {
            what: "weights receiver",
            source: std::io::Error::other("thread ended during setup"),
        }),
    }
}
