//! `onboard bench`: single-sample forward latency of every kernel (one table), then a
//! real-time run of the daemon at a fixed control tick while weight updates arrive over
//! the real iceoryx2 link from a server side in this process, on a private fleet.
//! Ends with one machine-readable line:
//! `forward_p50_us=… forward_p99_us=… swap_max_us=… deadline_misses=…`.

use crate::daemon::{DaemonReport, Pacing, TrainOptions, run_train};
use crate::policy::bench::{bench_forward_paths, paper_params, render_table};
use proto::link::{Fleet, LinkConfig, LinkError, ServerLink, remove_fleet_files};
use proto::{ActorArch, ActorWeights};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Timed forward calls per kernel.
    pub forward_iters: u64,
    /// Weight updates to deliver during the real-time run (after the first, installed weights).
    pub swaps: u64,
    /// Control tick of the real-time run.
    pub tick: Duration,
    /// Gap between two weight updates.
    pub update_every: Duration,
    /// SCHED_FIFO priority of the control thread (`None`: default scheduling).
    pub rt_priority: Option<i32>,
    /// Spin this long before each deadline instead of sleeping (see `TrainOptions`).
    pub spin_margin: Duration,
}

impl Default for BenchOptions {
    fn default() -> Self {
        Self {
            forward_iters: 200_000,
            swaps: 100,
            tick: Duration::from_millis(1),
            update_every: Duration::from_millis(30),
            rt_priority: Some(10),
            spin_margin: Duration::from_micros(150),
        }
    }
}

#[derive(Debug)]
pub struct BenchResult {
    pub forward_table: String,
    pub forward_p50_us: f64,
    pub forward_p99_us: f64,
    pub swap_run: DaemonReport,
    pub updates_published: u64,
    pub line: String,
}

fn task() -> proto::TaskConfig {
    // The final-curriculum sample task, flown with SAC's stochastic actions and the full reward.
    proto::TaskConfig {
        task_id: 1,
        enforce_energy: false,
        ablation: proto::Ablation::None,
        scenario_seed: 1,
        exploration: proto::ExplorationMode::Stochastic,
        ..proto::samples::task()
    }
}

/// Run both parts. The server side publishes `swaps` versions, one every
/// `update_every`, and stops the daemon once telemetry reports every swap (or after a
/// deadline).
pub fn run_bench(opts: &BenchOptions) -> Result<BenchResult, crate::daemon::DaemonError> {
    let rows = bench_forward_paths(opts.forward_iters);
    let forward_table = render_table(&rows);
    let auto = rows.iter().find(|r| r.auto_selected).cloned();
    let (p50, p99) = auto.map_or((0.0, 0.0), |r| (r.p50_us, r.p99_us));

    let fleet = Fleet::new(format!("bench-{}", std::process::id()))?;
    let stop = Arc::new(AtomicBool::new(false));
    let published = Arc::new(AtomicU64::new(0));
    let server = {
        let (fleet, stop, published, swaps, every) = (
            fleet.clone(),
            stop.clone(),
            published.clone(),
            opts.swaps,
            opts.update_every,
        );
        std::thread::spawn(move || -> Result<(), LinkError> {
            let mut link = ServerLink::open(&LinkConfig::new(fleet))?;
            link.publish_task(task());
            let arch = ActorArch::paper();
            let deadline = Instant::now() + Duration::from_secs(60) + every * swaps as u32 * 2;
            let mut version: u64 = 0;
            let mut next = Instant::now();
            let mut sink = Vec::new();
            // Done once the onboard flies the last version (an update that arrives while
            // another is still pending replaces it: latest wins, so swaps <= updates).
            let last = swaps + 1;
            let mut flying = 0;
            while Instant::now() < deadline && flying < last {
                if version < last && Instant::now() >= next {
                    version += 1;
                    link.publish_weights(ActorWeights::new(
                        version,
                        version,
                        arch.clone(),
                        paper_params(version),
                    ));
                    published.store(version, Ordering::Relaxed);
                    next += every;
                }
                link.wait(Duration::from_millis(2));
                sink.clear();
                link.drain_transitions(&mut sink)?;
                while link.try_recv_summary()?.is_some() {}
                while let Some(t) = link.try_recv_telemetry()? {
                    flying = flying.max(t.weights_version);
                }
            }
            stop.store(true, Ordering::Relaxed);
            Ok(())
        })
    };
    let mut topts = TrainOptions::new(LinkConfig::new(fleet.clone()));
    topts.pacing = Pacing::RealTime { tick: opts.tick };
    topts.telemetry_period = Duration::from_millis(20);
    topts.rt_priority = opts.rt_priority;
    topts.spin_margin = opts.spin_margin;
    let report = run_train(&topts, &stop);
    stop.store(true, Ordering::Relaxed);
    let server_result = server.join();
    remove_fleet_files(&fleet);
    let report = report?;
    if let Ok(Err(e)) = server_result {
        return Err(e.into());
    }
    let line = format!(
        "forward_p50_us={:.2} forward_p99_us={:.2} swap_max_us={:.1} deadline_misses={}",
        p50, p99, report.swap_max_us, report.deadline_misses
    );
    Ok(BenchResult {
        forward_table,
        forward_p50_us: p50,
        forward_p99_us: p99,
        updates_published: published.load(Ordering::Relaxed),
        swap_run: report,
        line,
    })
}

impl BenchResult {
    pub fn render(&self, opts: &BenchOptions) -> String {
        let r = &self.swap_run;
        format!(
            "{}\nreal-time run ({}): tick {:?}, {} weight updates published over the iceoryx2 link (one every {:?})\n\
             steps {}  swaps {}  swap arrival→first step: last {:.1} us, max {:.1} us  deadline misses {}  \
             rejected {}\nlongest step {:.1} us, latest wake-up {:.1} us after its deadline\ncontrol-loop inference p50 {:.2} us  p99 {:.2} us  p99.9 {:.2} us  max {:.2} us\n{}\n",
            self.forward_table,
            opts.rt_priority.map_or_else(
                || "default scheduling".to_string(),
                |p| format!("control thread SCHED_FIFO {p}")
            ),
            opts.tick,
            self.updates_published,
            opts.update_every,
            r.steps,
            r.swaps,
            r.swap_last_us,
            r.swap_max_us,
            r.deadline_misses,
            r.weights_rejected,
            r.max_step_work_us,
            r.max_wake_late_us,
            r.inference.p50_us,
            r.inference.p99_us,
            r.inference.p999_us,
            r.inference.max_us,
            self.line
        )
    }
}
