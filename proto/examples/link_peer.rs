//! A peer process for the cross-process link tests (`tests/it/link.rs`): plays the server
//! or an onboard and prints what happens as `KEY k=v …` lines on stdout.
//!
//! ```text
//! link_peer server  --fleet F [--weights-every-ms N] [--exit-after-done K] [--run-ms N]
//! link_peer onboard --fleet F --actor A --count N --rate-hz R [--batch B] [--linger-ms N]
//! link_peer inject  --fleet F            (corrupted frames, then one good frame)
//! ```
//! Both roles take `--schema V` to stamp another schema version into their frames.

use std::io::Write;
use std::time::{Duration, Instant};

use clap::{Parser, Subcommand};
use proto::link::{
    Fleet, LinkConfig, LinkError, OnboardLink, RawInjector, ServerLink, spawn_weights_receiver,
};
use proto::{Control, EpisodeSummary, Outcome, TaskConfig, samples};

#[derive(Parser, Debug)]
struct Args {
    #[arg(long)]
    fleet: String,
    #[arg(long, default_value_t = 50)]
    hb_ms: u64,
    #[arg(long, default_value_t = 300)]
    deadline_ms: u64,
    #[arg(long, default_value_t = 100)]
    stats_ms: u64,
    /// Stamp this schema version into sent frames (0 = ours).
    #[arg(long, default_value_t = 0)]
    schema: u16,
    #[command(subcommand)]
    role: Role,
}

#[derive(Subcommand, Debug)]
enum Role {
    Server {
        #[arg(long, default_value_t = 0)]
        weights_every_ms: u64,
        /// Version of the first weights published.
        #[arg(long, default_value_t = 1)]
        weights_version: u64,
        /// Exit after this many onboard streams said they are done (0 = never).
        #[arg(long, default_value_t = 0)]
        exit_after_done: u32,
        #[arg(long, default_value_t = 30_000)]
        run_ms: u64,
        /// Print `GOT stream=… next=…` after every drain (exact accounting in tests).
        #[arg(long)]
        print_batches: bool,
    },
    Onboard {
        #[arg(long, default_value_t = 1)]
        actor: u32,
        #[arg(long)]
        count: u64,
        #[arg(long, default_value_t = 10_000)]
        rate_hz: u64,
        #[arg(long, default_value_t = 8)]
        batch: usize,
        #[arg(long, default_value_t = 5_000)]
        linger_ms: u64,
    },
    Inject,
}

/// Summary episode id that marks "this stream is done".
const DONE_MARK: u64 = u64::MAX;

macro_rules! say {
    ($($t:tt)*) => {{
        let mut o = std::io::stdout().lock();
        let _ = writeln!(o, $($t)*);
        let _ = o.flush();
    }};
}

fn main() {
    let args = Args::parse();
    if args.schema != 0 {
        proto::wire::__test_send_schema_version(args.schema);
    }
    let mut cfg = LinkConfig::new(Fleet::new(args.fleet.clone()).expect("fleet"));
    cfg.heartbeat_period = Duration::from_millis(args.hb_ms);
    cfg.peer_deadline = Duration::from_millis(args.deadline_ms);
    cfg.weights_refresh = Duration::from_millis(args.hb_ms);
    let r = match args.role {
        Role::Server {
            weights_every_ms,
            weights_version,
            exit_after_done,
            run_ms,
            print_batches,
        } => server(
            &cfg,
            args.stats_ms,
            weights_every_ms,
            weights_version,
            exit_after_done,
            run_ms,
            print_batches,
        ),
        Role::Onboard {
            actor,
            count,
            rate_hz,
            batch,
            linger_ms,
        } => onboard(
            &cfg.with_actor(actor),
            args.stats_ms,
            count,
            rate_hz,
            batch,
            linger_ms,
        ),
        Role::Inject => inject(&cfg),
    };
    if let Err(e) = r {
        say!("ERROR {e}");
        std::process::exit(1);
    }
}

fn server(
    cfg: &LinkConfig,
    stats_ms: u64,
    weights_every_ms: u64,
    weights_version: u64,
    exit_after_done: u32,
    run_ms: u64,
    print_batches: bool,
) -> Result<(), LinkError> {
    let mut link = ServerLink::open(cfg)?;
    say!("READY role=server");
    let mut version = weights_version;
    link.publish_weights(samples::weights_paper(version));
    let task = TaskConfig {
        task_id: 1,
        ..samples::task()
    };
    link.publish_task(task);
    let mut known: Vec<(Option<u32>, u64)> = Vec::new();
    let start = Instant::now();
    let mut last_stats = Instant::now();
    let mut last_weights = Instant::now();
    let (mut summaries, mut telemetry, mut done, mut rejects) = (0u64, 0u64, 0u32, 0u32);
    let mut problem_said = false;
    let mut buf = Vec::new();
    while start.elapsed() < Duration::from_millis(run_ms) {
        link.wait(Duration::from_millis(10));
        loop {
            buf.clear();
            match link.drain_transitions(&mut buf) {
                Ok(n) => {
                    if print_batches && n > 0 {
                        for st in link.streams() {
                            say!(
                                "GOT stream={:x} next={} received={}",
                                st.stream_id,
                                st.next_index,
                                st.received
                            );
                        }
                    }
                    break;
                }
                Err(e) => {
                    rejects += 1;
                    if rejects <= 5 {
                        say!("REJECT {e}");
                    }
                }
            }
        }
        loop {
            match link.try_recv_summary() {
                Ok(Some(s)) => {
                    summaries += 1;
                    if s.episode_id == DONE_MARK {
                        done += 1;
                        say!("DONE_FROM actor={} sent={}", s.actor_id, s.steps);
                        link.send_command(&Control::Stop {
                            actor: Some(s.actor_id),
                        })?;
                        link.send_command(&Control::Shutdown {
                            actor: Some(s.actor_id),
                        })?;
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    rejects += 1;
                    if rejects <= 5 {
                        say!("REJECT {e}");
                    }
                }
            }
        }
        while let Ok(Some(_)) = link.try_recv_telemetry() {
            telemetry += 1;
        }
        if !problem_said && let Some(p) = link.peer_problem() {
            say!("PROBLEM {p}");
            problem_said = true;
        }
        // a new onboard incarnation is told to start
        for p in link.peers() {
            if p.alive && !known.contains(&(p.actor_id, p.incarnation)) {
                known.push((p.actor_id, p.incarnation));
                let d = link.send_command(&Control::Start { actor: p.actor_id })?;
                say!("PEER_UP actor={:?} start={d:?}", p.actor_id);
            }
        }
        if weights_every_ms > 0 && last_weights.elapsed() >= Duration::from_millis(weights_every_ms)
        {
            version += 1;
            link.publish_weights(samples::weights_paper(version));
            last_weights = Instant::now();
        }
        if last_stats.elapsed() >= Duration::from_millis(stats_ms) {
            server_stats(&link, "STATS", summaries, telemetry);
            last_stats = Instant::now();
        }
        if exit_after_done > 0 && done >= exit_after_done {
            break;
        }
    }
    // Transitions and summaries are separate services: the last transitions a daemon sent
    // before its DONE summary may still be queued when DONE is read. Take them in before
    // the final count (a busy machine showed 1824 of 2000 without this).
    loop {
        buf.clear();
        match link.drain_transitions(&mut buf) {
            Ok(0) => break,
            Ok(_) => {}
            Err(e) => {
                rejects += 1;
                if rejects <= 5 {
                    say!("REJECT {e}");
                }
            }
        }
    }
    server_stats(&link, "FINAL", summaries, telemetry);
    Ok(())
}

fn server_stats(link: &ServerLink, key: &str, summaries: u64, telemetry: u64) {
    let c = link.counters();
    let peers = link.peers();
    let streams: Vec<String> = link
        .streams()
        .iter()
        .map(|s| {
            format!(
                "{:x}:{}:{}:{}:{}:{}",
                s.stream_id, s.actor_id, s.first_index, s.next_index, s.received, s.lost
            )
        })
        .collect();
    say!(
        "{key} received={} lost={} rejected={} summaries={summaries} telemetry={telemetry} alive={} losses={} restarts={} streams={}",
        c.transitions_received,
        c.transitions_lost,
        c.frames_rejected,
        peers.iter().filter(|p| p.alive).count(),
        peers.iter().map(|p| p.losses).sum::<u64>(),
        peers.iter().map(|p| p.restarts).sum::<u64>(),
        streams.join(",")
    );
}

fn onboard(
    cfg: &LinkConfig,
    stats_ms: u64,
    count: u64,
    rate_hz: u64,
    batch: usize,
    linger_ms: u64,
) -> Result<(), LinkError> {
    let mut link = OnboardLink::open(cfg)?;
    let _weights = spawn_weights_receiver(cfg, |w, _| {
        say!("WEIGHTS v={} params={}", w.version, w.params.len());
    })?;
    say!("READY role=onboard stream={:x}", link.stream_id());
    let actor = cfg.actor_id;
    let mut task_seen = false;
    let mut problem_said = false;
    let mut last_stats = Instant::now();
    let mut last_telemetry = Instant::now();
    let mut sent = 0u64;
    let period = Duration::from_secs_f64(batch as f64 / rate_hz.max(1) as f64);
    let mut next = Instant::now();
    let mut buf = Vec::with_capacity(batch);
    let mut shutdown = false;
    let mut done_at: Option<Instant> = None;
    loop {
        // inbound
        match link.try_recv_task() {
            Ok(Some(t)) => {
                task_seen = true;
                say!("TASK id={}", t.task_id);
            }
            Ok(None) => {}
            Err(e) => say!("REJECT {e}"),
        }
        loop {
            match link.try_recv_command() {
                Ok(Some(c)) => {
                    say!("CMD {c:?}");
                    if matches!(c, Control::Shutdown { .. }) {
                        shutdown = true;
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    say!("REJECT {e}");
                    break;
                }
            }
        }
        if !problem_said && let Some(p) = link.peer_problem() {
            say!("PROBLEM {p}");
            problem_said = true;
        }
        if shutdown {
            break;
        }
        // outbound
        if sent < count && Instant::now() >= next {
            buf.clear();
            let n = (count - sent).min(batch as u64);
            for k in 0..n {
                let i = sent + k;
                let mut t = samples::transition(actor, i / 100, (i % 100) as u32);
                t.step = i as u32;
                buf.push(t);
            }
            link.send_transitions(&buf)?;
            sent += n;
            if sent % 100 < n {
                let s = EpisodeSummary {
                    episode_id: sent / 100,
                    actor_id: actor,
                    outcome: Outcome::Timeout,
                    stream: link.stream_counters(),
                    ..samples::summary()
                };
                link.send_summary(&s)?;
            }
            next += period;
            if sent == count {
                let s = EpisodeSummary {
                    episode_id: DONE_MARK,
                    actor_id: actor,
                    steps: sent as u32,
                    stream: link.stream_counters(),
                    ..samples::summary()
                };
                let d = link.send_summary(&s)?;
                say!("SENT_ALL sent={sent} done_mark={d:?}");
                done_at = Some(Instant::now());
            }
        }
        if last_telemetry.elapsed() >= Duration::from_millis(200) {
            let t = proto::Telemetry {
                actor_id: actor,
                link: link.counters(),
                refused_task: None,
                ..samples::telemetry()
            };
            link.send_telemetry(&t)?;
            last_telemetry = Instant::now();
        }
        if last_stats.elapsed() >= Duration::from_millis(stats_ms) {
            onboard_stats(&link, "STATS", task_seen);
            last_stats = Instant::now();
        }
        if let Some(d) = done_at
            && d.elapsed() >= Duration::from_millis(linger_ms)
        {
            break;
        }
        if sent < count {
            let now = Instant::now();
            if next > now {
                link.wait((next - now).min(Duration::from_millis(5)));
            }
        } else {
            link.wait(Duration::from_millis(5));
        }
    }
    // let the last acks arrive
    let end = Instant::now() + Duration::from_millis(500);
    while link.transitions_unacked() > 0 && link.server_alive() && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(5));
    }
    onboard_stats(&link, "FINAL", task_seen);
    Ok(())
}

fn onboard_stats(link: &OnboardLink, key: &str, task_seen: bool) {
    let c = link.counters();
    say!(
        "{key} sent={} dropped={} unacked_lost={} unacked={} server_alive={} peer_losses={} task={} rejected={} loss={}",
        c.transitions_sent,
        c.transitions_dropped,
        c.transitions_unacked_at_peer_loss,
        link.transitions_unacked(),
        link.server_alive(),
        c.peer_losses,
        task_seen,
        c.frames_rejected,
        link.last_peer_loss()
            .map_or("none".to_string(), |r| format!("{}..{}", r.start, r.end))
    );
}

fn inject(cfg: &LinkConfig) -> Result<(), LinkError> {
    let mut inj = RawInjector::open(cfg, "transitions")?;
    let good = proto::wire::encode(&samples::transition_batch(), 0, 0x5eed).expect("encode");
    let mut frames: Vec<Vec<u8>> = Vec::new();
    frames.push(Vec::new());
    frames.push(b"garbage".to_vec());
    frames.push(good[..good.len() / 2].to_vec());
    let mut flipped = good.clone();
    flipped[100] ^= 0x40;
    frames.push(flipped);
    let mut bad_kind = good.clone();
    bad_kind[6] = 99;
    frames.push(bad_kind);
    let mut huge_len = good.clone();
    huge_len[24..28].copy_from_slice(&u32::MAX.to_le_bytes());
    frames.push(huge_len);
    // valid CRC over a payload that is not a TransitionBatch
    let mut forged = good[..32].to_vec();
    forged.extend_from_slice(&[0xff; 40]);
    let len = (forged.len() - 32) as u32;
    forged[24..28].copy_from_slice(&len.to_le_bytes());
    let crc = crc32fast::hash(&forged[32..]);
    forged[28..32].copy_from_slice(&crc.to_le_bytes());
    frames.push(forged);
    let start = Instant::now();
    // wait until a server subscriber is connected
    while inj.send(&good)? == 0 {
        if start.elapsed() > Duration::from_secs(5) {
            say!("ERROR no server");
            std::process::exit(1);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    for f in &frames {
        inj.send(f)?;
        std::thread::sleep(Duration::from_millis(2));
    }
    let good2 = proto::wire::encode(&samples::transition_batch(), 1, 0x5eed).expect("encode");
    inj.send(&good2)?;
    say!("INJECTED bad={} good=2", frames.len());
    std::thread::sleep(Duration::from_millis(200));
    Ok(())
}
