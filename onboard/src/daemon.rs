//! `onboard train`: the daemon of the edge deployment. It flies episodes on the task the
//! server sends, with the weights the server publishes, and streams every transition,
//! episode summary and telemetry back over the link.
//!
//! Threads: the **control thread** (this function) owns the world, the flying policy and
//! the link's ports; the **weights thread** receives, verifies and builds each new actor
//! and offers it to the [`WeightSlot`], from which the control loop takes it between two
//! steps without blocking or allocating.

use crate::actor_loop::EpisodeRunner;
use crate::latency::{LatencyRecorder, LatencySummary};
use crate::policy::ActorPolicy;
use crate::weight_slot::ActorUpdate;
use crate::weight_slot::{SwapPolicy, WeightSlot};
use proto::ExplorationMode;
use proto::actor::{ActorError, HeadKind, PAPER_LAYER_SIZES};
use proto::link::{LinkConfig, LinkError, OnboardLink, spawn_weights_receiver};
use shared::scenario::mix_seed;
use shared::{ConfigError, Scenario};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    #[error("edge link")]
    Link(#[from] LinkError),
    #[error("cannot load initial weights `{path}`")]
    Weights {
        path: String,
        #[source]
        source: ActorError,
    },
    #[error("world model refused the task")]
    Config(#[from] ConfigError),
}

/// How fast the control loop runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pacing {
    /// As fast as the CPU allows (training).
    Free,
    /// One step per `tick` (δt divided by the speed-up); a step that ends past its
    /// deadline counts as a miss and the schedule restarts from now.
    RealTime { tick: Duration },
}

#[derive(Debug, Clone)]
pub struct TrainOptions {
    pub link: LinkConfig,
    pub pacing: Pacing,
    pub swap_policy: SwapPolicy,
    /// Transitions per wire frame (the last frame of an episode may be shorter).
    pub batch_transitions: usize,
    pub telemetry_period: Duration,
    /// Weights to fly before the server's first update (safetensors export).
    pub initial_weights: Option<PathBuf>,
    /// Stop after this many episodes (tests, benches).
    pub max_episodes: Option<u64>,
    /// Seed of the exploration noise.
    pub noise_seed: u64,
    /// Run the control thread under SCHED_FIFO at this priority (1–99), so that the link's
    /// and the weights decoder's threads cannot preempt a control step. Needs root or
    /// CAP_SYS_NICE; when refused, a warning is logged and the loop runs as before.
    pub rt_priority: Option<i32>,
    /// Real-time pacing spins for the last `spin_margin` before each deadline instead of
    /// sleeping, since an OS sleep can wake late (this VM: up to several ms at times).
    /// Under SCHED_FIFO keep it well below the tick: a thread that spins a whole tick
    /// hits the kernel's RT throttling (sched_rt_runtime_us, 50 ms per second).
    pub spin_margin: Duration,
}

impl TrainOptions {
    pub fn new(link: LinkConfig) -> Self {
        Self {
            link,
            pacing: Pacing::Free,
            swap_policy: SwapPolicy::AnyStep,
            batch_transitions: 32,
            telemetry_period: Duration::from_millis(500),
            initial_weights: None,
            max_episodes: None,
            noise_seed: 0x5EED,
            rt_priority: None,
            spin_margin: Duration::from_micros(150),
        }
    }
}

/// Latency of the steps flown on one weights version.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VersionLatency {
    pub version: u64,
    pub latency: LatencySummary,
}

/// What a daemon run did, printed at exit.
#[derive(Debug, Clone, Default)]
pub struct DaemonReport {
    pub episodes: u64,
    pub steps: u64,
    pub inference: LatencySummary,
    pub per_version: Vec<VersionLatency>,
    /// Versions flown before the newest `per_version` holds (it keeps the last 1024).
    pub versions_not_listed: u64,
    /// The last task refused as unflyable, and why (sent with every telemetry report).
    pub refused_task: Option<proto::TaskRefusal>,
    pub swaps: u64,
    /// Message arrival → first step flown on the new weights, largest seen.
    pub swap_max_us: f64,
    pub swap_last_us: f64,
    pub deadline_misses: u64,
    /// Real-time pacing diagnostics: longest step (wake-up to end of work) and latest
    /// wake-up after a deadline, µs.
    pub max_step_work_us: f64,
    pub max_wake_late_us: f64,
    pub weights_rejected: u64,
    pub weights_version: u64,
    pub link: proto::LinkCounters,
}

impl DaemonReport {
    /// Book one swap's time (message arrival → first step on the new weights).
    fn record_swap(&mut self, d: Duration) {
        let us = d.as_secs_f64() * 1e6;
        self.swap_last_us = us;
        self.swap_max_us = self.swap_max_us.max(us);
    }

    /// The latency table printed at exit.
    pub fn render(&self) -> String {
        let mut t = String::new();
        t.push_str(&format!(
            "episodes {}  steps {}  swaps {} (max {:.1} us arrival→first step)  deadline misses {}  rejected updates {}\n",
            self.episodes, self.steps, self.swaps, self.swap_max_us, self.deadline_misses, self.weights_rejected
        ));
        if self.max_step_work_us > 0.0 {
            t.push_str(&format!(
                "real-time pacing: longest step {:.1} us, latest wake-up {:.1} us after its deadline\n",
                self.max_step_work_us, self.max_wake_late_us
            ));
        }
        t.push_str(&format!(
            "transitions sent {}  dropped {}  unacked at peer loss {}\n",
            self.link.transitions_sent,
            self.link.transitions_dropped,
            self.link.transitions_unacked_at_peer_loss
        ));
        t.push_str("weights version      steps    p50 us    p99 us  p99.9 us    max us\n");
        let row = |name: String, l: &LatencySummary| {
            format!(
                "{name:<15} {:>10} {:>9.2} {:>9.2} {:>9.2} {:>9.2}\n",
                l.count, l.p50_us, l.p99_us, l.p999_us, l.max_us
            )
        };
        if self.versions_not_listed > 0 {
            t.push_str(&format!(
                "({} earlier versions not listed; \"all\" counts them)\n",
                self.versions_not_listed
            ));
        }
        for v in &self.per_version {
            t.push_str(&row(v.version.to_string(), &v.latency));
        }
        t.push_str(&row("all".to_string(), &self.inference));
        t
    }
}

fn placeholder_policy() -> ActorPolicy {
    let n: usize = PAPER_LAYER_SIZES
        .windows(2)
        .map(|w| (w[0] * w[1] + w[1]) as usize)
        .sum();
    // Version 0 marks "no weights yet": it is never flown except under uniform exploration,
    // which ignores the network.
    ActorPolicy::from_parts(
        &PAPER_LAYER_SIZES,
        HeadKind::SquashedGaussian,
        &vec![0.0; n],
        0,
    )
    .expect("the paper architecture with zero weights is valid")
}

/// What versions compare within: the publishing run and epoch, or for weights of no run
/// (`RunIdentity::NONE`, a test peer) the publishing link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum WeightsKey {
    Run(proto::RunIdentity),
    Link(proto::link::WeightsSource),
}

impl WeightsKey {
    fn of(w: &proto::ActorWeights, source: proto::link::WeightsSource) -> Self {
        if w.run.id != 0 {
            WeightsKey::Run(w.run)
        } else {
            WeightsKey::Link(source)
        }
    }

    /// The same run, an epoch before `other`'s.
    fn is_earlier_epoch_of(&self, other: &WeightsKey) -> bool {
        matches!((self, other), (WeightsKey::Run(a), WeightsKey::Run(b)) if a.id == b.id && a.epoch < b.epoch)
    }
}

/// The scenario seed of an actor's `episode_on_task`-th episode on a task: every actor of
/// a fleet and every episode on one task draws its own scenario (the actor id goes into
/// the high half of the index; actor 0's first episode keeps the task's seed).
fn episode_scenario_seed(task_seed: u64, actor_id: u32, episode_on_task: u64) -> u64 {
    let index = (u64::from(actor_id) << 32) | (episode_on_task & 0xFFFF_FFFF);
    if index == 0 {
        task_seed
    } else {
        mix_seed(task_seed, index)
    }
}

/// Bad input on the wire is skipped, never fatal: a refused frame (the link counts it in
/// `frames_rejected`, which telemetry carries) is logged the first time and the receive
/// goes on. `Ok(Some(None))`: a frame was refused, try again; `Ok(None)`: nothing waits.
fn skip_refused<T>(r: Result<Option<T>, LinkError>) -> Result<Option<Option<T>>, LinkError> {
    static SAID: AtomicBool = AtomicBool::new(false);
    match r {
        Ok(v) => Ok(v.map(Some)),
        Err(e @ LinkError::Rejected { .. }) => {
            if !SAID.swap(true, Ordering::Relaxed) {
                tracing::warn!(error = %e, "refused a frame from the server; skipping it (counted in frames_rejected, logged once)");
            }
            Ok(Some(None))
        }
        Err(e) => Err(e),
    }
}

/// Apply every waiting command addressed to this actor: `Start` releases a hold, `Stop`
/// holds the control loop, `Shutdown` ends the run.
fn drain_commands(
    link: &mut OnboardLink,
    actor_id: u32,
    paused: &mut bool,
    shutdown: &mut bool,
) -> Result<(), LinkError> {
    while let Some(c) = skip_refused(link.try_recv_command())? {
        let Some(c) = c else { continue };
        if !c.is_for(actor_id) {
            continue;
        }
        match c {
            proto::Control::Start { .. } => *paused = false,
            proto::Control::Stop { .. } => *paused = true,
            proto::Control::Shutdown { .. } => *shutdown = true,
            proto::Control::Heartbeat(_) => {}
        }
    }
    // A hold is the server's to keep: once the server that held this daemon has been
    // silent past the link's peer deadline, nobody will release it, so it flies on with the
    // weights it has (transitions count as dropped until a server returns).
    if *paused && link.server_status().is_some_and(|s| !s.alive) {
        *paused = false;
        tracing::warn!(
            "the server that held this daemon is silent past its deadline: flying on with the weights it has"
        );
    }
    Ok(())
}

/// Book a taken update. The first weights after start (replacing the version-0
/// placeholder) are an install, not a swap: they are not counted or timed.
fn note_swap(
    rec: &crate::weight_slot::SwapRecord,
    report: &mut DaemonReport,
    swap_arrival: &mut Option<Instant>,
    current: &mut LatencyRecorder,
    per_version: &mut Vec<VersionLatency>,
) {
    if rec.from_version == 0 {
        return;
    }
    report.swaps += 1;
    *swap_arrival = Some(rec.arrived_at);
    // Pre-reserved: pushing never allocates on the control thread. Full, the oldest entry
    // makes room (a shift of at most 1024 small records, once per swap).
    if per_version.len() == per_version.capacity() && !per_version.is_empty() {
        per_version.remove(0);
        report.versions_not_listed += 1;
    }
    per_version.push(VersionLatency {
        version: rec.from_version,
        latency: current.summary(),
    });
    current.reset();
}

/// Put the calling thread under SCHED_FIFO at `priority`; `Err` with the OS error if refused.
pub fn set_realtime_priority(priority: i32) -> Result<(), std::io::Error> {
    // Large buffers (weights, frames) would otherwise come from mmap and go back with
    // munmap on every update; both take the process's mmap lock, which a page fault of the
    // control thread then waits for. Keep them on the heap, and keep every page resident.
    // SAFETY: plain libc calls with constant arguments.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 64 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 256 << 20);
        if libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) != 0 {
            tracing::warn!(error = %std::io::Error::last_os_error(), "mlockall refused; pages may fault in the control loop");
        }
    }
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: pthread_self() is the calling thread; `param` outlives the call.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::from_raw_os_error(rc))
    }
}

/// Sleep until `deadline`: the OS sleep for all but the last `spin_margin`, then spin,
/// because a plain sleep overshoots by tens of microseconds (and by far more when the
/// scheduler is busy), which at a 1 ms tick is a large share of the step.
fn sleep_until(deadline: Instant, spin_margin: Duration) {
    let now = Instant::now();
    if deadline > now + spin_margin {
        std::thread::sleep(deadline - now - spin_margin);
    }
    while Instant::now() < deadline {
        std::hint::spin_loop();
    }
}

fn wire_latency(l: &LatencySummary) -> proto::LatencyUs {
    proto::LatencyUs {
        p50: l.p50_us as f32,
        p99: l.p99_us as f32,
        p999: l.p999_us as f32,
        max: l.max_us as f32,
    }
}

/// Run the daemon until `stop` is set, a `Shutdown` command arrives, or `max_episodes`.
/// On stop the current step finishes, unsent transitions are flushed, and the report is
/// returned.
pub fn run_train(opts: &TrainOptions, stop: &AtomicBool) -> Result<DaemonReport, DaemonError> {
    let started = Instant::now();
    let actor_id = opts.link.actor_id;
    if let Some(p) = opts.rt_priority {
        match set_realtime_priority(p) {
            Ok(()) => tracing::info!(priority = p, "control thread runs under SCHED_FIFO"),
            Err(e) => {
                tracing::warn!(priority = p, error = %e, "SCHED_FIFO refused; control thread keeps the default policy")
            }
        }
    }
    let mut link = OnboardLink::open(&opts.link)?;
    let mut policy = match &opts.initial_weights {
        Some(p) => {
            ActorPolicy::from_safetensors_file(p).map_err(|source| DaemonError::Weights {
                path: p.display().to_string(),
                source,
            })?
        }
        None => placeholder_policy(),
    };
    // Only weights newer than the flying ones may replace them, where newer means a later
    // version of the same run and epoch (`proto::RunIdentity`); a new run, or a later epoch
    // of this one (a resumed server may count again from an older checkpoint's version),
    // starts a new epoch in the slot, and so do the first server's weights over a file's.
    // An earlier epoch of the flying run is a dead process's: refused as stale.
    let slot = Arc::new(WeightSlot::new(policy.version(), opts.swap_policy));
    let slot_rx = slot.clone();
    let weights_run = Arc::new(Mutex::new(proto::RunIdentity::NONE));
    let weights_run_rx = weights_run.clone();
    let mut last_key: Option<WeightsKey> = None;
    let from_file = opts.initial_weights.is_some();
    let weights_thread = spawn_weights_receiver(&opts.link, move |w, source| {
        let arrived = Instant::now();
        let key = WeightsKey::of(&w, source);
        match last_key {
            Some(last) if last == key => {}
            Some(last) if key.is_earlier_epoch_of(&last) => {
                slot_rx.record_reject(proto::actor::RejectReason::StaleVersion);
                tracing::warn!(
                    run = %w.run,
                    version = w.version,
                    "weights from an earlier epoch of the flying run refused as stale"
                );
                return;
            }
            _ => {
                if last_key.is_some() || from_file {
                    tracing::info!(
                        run = %w.run,
                        source = format_args!("{:#x}", source.0),
                        version = w.version,
                        "weights from a new server run or epoch: its versions start a new epoch"
                    );
                    slot_rx.begin_epoch();
                }
                last_key = Some(key);
            }
        }
        // A refusal is counted and logged by the slot; the flying weights stay.
        if slot_rx
            .submit_from_run(&ActorUpdate::from_wire(&w), arrived, w.run.id)
            .is_ok()
        {
            *weights_run_rx.lock().unwrap_or_else(|p| p.into_inner()) = w.run;
        }
    })?;
    let _weights_thread = weights_thread;

    let mut report = DaemonReport::default();
    let mut overall = LatencyRecorder::new();
    let mut current = LatencyRecorder::new();
    let mut per_version: Vec<VersionLatency> = Vec::with_capacity(1024);
    let mut task: Option<proto::TaskConfig> = None;
    // A task received while held inside an episode, applied at the next episode start.
    let mut pending_task: Option<proto::TaskConfig> = None;
    let mut episodes_on_task = 0u64;
    // The last task refused as unflyable (not taken again when the topic repeats it).
    let mut refused_task: Option<u64> = None;
    let mut paused = false;
    let mut shutdown = false;
    let mut runner: Option<(proto::Preset, proto::Interference, EpisodeRunner)> = None;
    let mut batch: Vec<proto::Transition> = Vec::with_capacity(opts.batch_transitions.max(1));
    let mut last_telemetry = Instant::now();
    let mut episode_id = 0u64;
    // Arrival time of weights taken but not flown yet (for arrival → first step).
    let mut swap_arrival: Option<Instant> = None;

    let send_telemetry =
        |link: &mut OnboardLink, report: &DaemonReport, overall: &LatencyRecorder, version: u64| {
            let t = proto::Telemetry {
                actor_id,
                uptime_ms: started.elapsed().as_millis() as u64,
                weights_version: version,
                inference_us: wire_latency(&overall.summary()),
                deadline_misses: report.deadline_misses,
                weight_swaps: report.swaps,
                last_swap_us: report.swap_last_us as f32,
                weights_rejected: report.weights_rejected,
                link: link.counters(),
                refused_task: report.refused_task.clone(),
                weights_run: *weights_run.lock().unwrap_or_else(|p| p.into_inner()),
            };
            if let Err(e) = link.send_telemetry(&t) {
                tracing::warn!(error = %e, "telemetry not sent");
            }
        };

    'episodes: while !stop.load(Ordering::Relaxed) && !shutdown {
        if opts.max_episodes.is_some_and(|m| report.episodes >= m) {
            break;
        }
        // Commands and the newest task.
        drain_commands(&mut link, actor_id, &mut paused, &mut shutdown)?;
        let mut newest = pending_task.take();
        while let Some(t) = skip_refused(link.try_recv_task())? {
            if let Some(t) = t
                && t.actor.is_none_or(|a| a == actor_id)
            {
                newest = Some(t);
            }
        }
        if let Some(t) = newest
            && task.as_ref().is_none_or(|old| old.task_id != t.task_id)
            && refused_task != Some(t.task_id)
        {
            task = Some(t);
            episodes_on_task = 0;
        }
        if shutdown {
            break;
        }
        if let Some(rec) = slot.take_if_newer(&mut policy, true) {
            note_swap(
                &rec,
                &mut report,
                &mut swap_arrival,
                &mut current,
                &mut per_version,
            );
        }
        report.weights_rejected = slot.reject_counts().total();
        if last_telemetry.elapsed() >= opts.telemetry_period {
            send_telemetry(&mut link, &report, &overall, policy.version());
            last_telemetry = Instant::now();
        }
        let Some(tc) = task.clone() else {
            link.wait(Duration::from_millis(50));
            continue;
        };
        let exploration = tc.exploration;
        if paused || (policy.version() == 0 && exploration != ExplorationMode::Uniform) {
            link.wait(Duration::from_millis(50));
            continue;
        }

        // (Re)build the world when the preset or interference model changes.
        if runner
            .as_ref()
            .is_none_or(|(p, i, _)| *p != tc.preset || *i != tc.interference)
        {
            let mut world = tc.preset.world();
            world.channel.interference = tc.interference;
            let r = EpisodeRunner::new(
                world,
                tc.ablation,
                mix_seed(opts.noise_seed, actor_id.into()),
            )?;
            runner = Some((tc.preset, tc.interference, r));
        }
        let (_, _, r) = runner.as_mut().expect("built above");
        r.set_ablation(tc.ablation);
        let world = r.env().config().clone();
        let seed = episode_scenario_seed(tc.scenario_seed, actor_id, episodes_on_task);
        let scenario = Scenario::generate(seed, &world.area, &world.scenario);
        let wtask = tc.world_task();
        if let Err(e) = r.begin(scenario, wtask, exploration) {
            // A task this world cannot fly: refused and named, and the daemon waits for
            // the next one (a restart reads the same task from the topic's history, so
            // exiting here would be a crash loop).
            tracing::warn!(task = tc.task_id, error = %e, "refused a task the world model cannot fly; waiting for another");
            task = None;
            refused_task = Some(tc.task_id);
            // the server hears why at once, not at the next telemetry period
            report.refused_task = Some(proto::TaskRefusal::new(tc.task_id, &e.to_string()));
            send_telemetry(&mut link, &report, &overall, policy.version());
            last_telemetry = Instant::now();
            continue;
        }
        episodes_on_task += 1;
        episode_id += 1;
        let stochastic = exploration == ExplorationMode::Stochastic;
        let mut versions = proto::PolicyVersions {
            first: policy.version(),
            last: policy.version(),
        };
        let mut next_deadline = Instant::now();
        let mut first_step = true;

        while r.is_running() {
            // Commands between two steps: `Stop` holds the loop here (the server's flow
            // control while its learner catches up; the simulated episode resumes where it
            // stopped), `Start` releases it, `Shutdown` ends the run after this step. A full
            // send window holds it the same way until the server's acks arrive.
            loop {
                drain_commands(&mut link, actor_id, &mut paused, &mut shutdown)?;
                // Credit: a live server that has not acknowledged a window's worth of
                // transitions holds the loop too, before its receive buffer could overflow
                // (the server may be busy writing a checkpoint), so nothing is dropped.
                let held = paused || link.send_window_full();
                if !held || shutdown || stop.load(Ordering::Relaxed) {
                    break;
                }
                // Keep the task subscriber drained too, or its pending frame would end every
                // wait at once (the next episode takes the newest task).
                while let Some(t) = skip_refused(link.try_recv_task())? {
                    if let Some(t) = t
                        && t.actor.is_none_or(|a| a == actor_id)
                    {
                        pending_task = Some(t);
                    }
                }
                // Weights that arrive while held are installed now; their swap time is
                // arrival → install, since the hold (not the swap) delays the next step.
                if let Some(rec) = slot.take_if_newer(&mut policy, first_step) {
                    note_swap(
                        &rec,
                        &mut report,
                        &mut swap_arrival,
                        &mut current,
                        &mut per_version,
                    );
                    if swap_arrival.take().is_some() {
                        report.record_swap(rec.arrival_to_take());
                    }
                }
                link.wait(Duration::from_millis(5));
                // Time spent held is not a missed deadline.
                next_deadline = Instant::now();
            }
            if shutdown {
                break 'episodes;
            }
            if let Some(rec) = slot.take_if_newer(&mut policy, first_step) {
                note_swap(
                    &rec,
                    &mut report,
                    &mut swap_arrival,
                    &mut current,
                    &mut per_version,
                );
            }
            first_step = false;
            let step_began = Instant::now();
            let (a, lp) = r.act(&mut policy);
            let dt = step_began.elapsed();
            current.record(dt);
            overall.record(dt);
            let Some(step) = r.apply(a, lp) else { break };
            if let Some(arrived) = swap_arrival.take() {
                report.record_swap(arrived.elapsed());
            }
            versions.last = policy.version();
            report.steps += 1;
            let stopping = stop.load(Ordering::Relaxed);
            // The server's training step limit: the episode ends here as a truncation.
            let cut =
                tc.episode_step_limit > 0 && step.step >= tc.episode_step_limit && !step.terminated;
            batch.push(step.to_wire(
                actor_id,
                episode_id,
                policy.version(),
                policy.run_id(),
                stochastic,
                (stopping || cut) && !step.terminated,
            ));
            if batch.len() >= opts.batch_transitions || step.terminated || stopping || cut {
                link.send_transitions(&batch)?;
                batch.clear();
            }
            if let Pacing::RealTime { tick } = opts.pacing {
                let now = Instant::now();
                report.max_step_work_us = report
                    .max_step_work_us
                    .max((now - step_began).as_secs_f64() * 1e6);
                next_deadline += tick;
                if now > next_deadline {
                    report.deadline_misses += 1;
                    next_deadline = now;
                } else {
                    sleep_until(next_deadline, opts.spin_margin);
                    let late = Instant::now().saturating_duration_since(next_deadline);
                    report.max_wake_late_us = report.max_wake_late_us.max(late.as_secs_f64() * 1e6);
                }
            }
            if stopping {
                break 'episodes;
            }
            if cut {
                break;
            }
            if last_telemetry.elapsed() >= opts.telemetry_period {
                send_telemetry(&mut link, &report, &overall, policy.version());
                last_telemetry = Instant::now();
            }
        }
        report.episodes += 1;
        let ep = r.report();
        let summary = proto::EpisodeSummary::from_report(
            &ep,
            proto::convert::SummaryContext {
                actor_id,
                episode_id,
                task_id: tc.task_id,
                policy_versions: versions,
                task: &wtask,
                stream: link.stream_counters(),
            },
        );
        if let Err(e) = link.send_summary(&summary) {
            tracing::warn!(error = %e, episode = episode_id, "episode summary not sent");
        }
        tracing::debug!(episode = episode_id, outcome = ?ep.outcome, steps = ep.steps, "episode done");
    }
    if !batch.is_empty() {
        link.send_transitions(&batch)?;
    }
    per_version.push(VersionLatency {
        version: policy.version(),
        latency: current.summary(),
    });
    report.weights_rejected = slot.reject_counts().total();
    send_telemetry(&mut link, &report, &overall, policy.version());
    report.inference = overall.summary();
    report.per_version = per_version
        .into_iter()
        .filter(|v| v.latency.count > 0)
        .collect();
    report.weights_version = policy.version();
    report.link = link.counters();
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_actor_and_episode_of_a_task_draws_its_own_scenario() {
        let task_seed = 0xDEAD_BEEF;
        assert_eq!(episode_scenario_seed(task_seed, 0, 0), task_seed);
        let mut seen = std::collections::HashSet::new();
        for actor in 0..8 {
            for episode in 0..200 {
                assert!(
                    seen.insert(episode_scenario_seed(task_seed, actor, episode)),
                    "actor {actor} episode {episode} repeats a seed"
                );
            }
        }
        // and so their scenarios differ (the node layouts, not only the seeds)
        let cfg = shared::WorldConfig::default();
        let layout = |actor| {
            Scenario::generate(
                episode_scenario_seed(task_seed, actor, 0),
                &cfg.area,
                &cfg.scenario,
            )
        };
        assert_ne!(layout(0), layout(1));
        assert_ne!(layout(1), layout(2));
    }
}
