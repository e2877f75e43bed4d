//! Edge-link benchmark: `cargo run --release -p proto --example link_bench`.
//!
//! Spawns itself as the peer process and measures, between two processes:
//! 1. transition one-way latency (one transition per frame, paced so the receiver sleeps
//!    between frames and is woken by the doorbell: the realistic case);
//! 2. sustained transitions per second with the server draining (frames of 32);
//! 3. `ActorWeights` (paper actor, 75 278 floats) publish → received → decoded →
//!    checksum-verified.
//!
//! Timestamps are CLOCK_MONOTONIC nanoseconds carried in the messages (same host).
//! Ends with one line `transition_p99_us=… transitions_per_s=… weights_ready_us=… lost=…`.

use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use proto::link::{
    Fleet, LinkConfig, OnboardLink, ServerLink, remove_fleet_files, spawn_weights_receiver,
};
use proto::samples;

fn mono_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec into the valid pointer we pass.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn cfg(fleet: &str, spin_us: u64) -> LinkConfig {
    let mut c = LinkConfig::new(Fleet::new(fleet).expect("fleet"));
    c.spin = Duration::from_micros(spin_us);
    c.with_actor(1)
}

fn pct(h: &Histogram<u64>, q: f64) -> f64 {
    h.value_at_quantile(q) as f64 / 1000.0
}

const LAT_N: u64 = 20_000;
const LAT_WARMUP: u64 = 1_000;
const LAT_GAP: Duration = Duration::from_micros(100);
const TP_SECS: f64 = 1.0;
const W_N: u64 = 200;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() >= 4 && args[1] == "--peer" {
        peer(
            &args[2],
            &args[3],
            args.get(4).map(|s| s.parse().unwrap()).unwrap_or(20),
        );
        return;
    }
    let pid = std::process::id();
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "edge link benchmark (iceoryx2 0.10, {} cores, load average at start: {})",
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
        load.split_whitespace()
            .take(3)
            .collect::<Vec<_>>()
            .join(" ")
    );

    // 1. latency, default spin (20 µs)
    let (lat_default, lost_a) = latency(&format!("bench-lat-{pid}"), 20);
    // 1b. latency with a longer spin (the receiver catches most frames spinning)
    let (lat_spin, lost_b) = latency(&format!("bench-lats-{pid}"), 200);
    // 2. throughput
    let (tp_batched, lost_c, tp_single, lost_d) = throughput(&format!("bench-tp-{pid}"));
    // 3. weights
    let (w, w_bytes) = weights(&format!("bench-w-{pid}"));

    // the process-wide iceoryx2 management segment of each fleet outlives the links
    for f in ["bench-lat", "bench-lats", "bench-tp", "bench-w"] {
        remove_fleet_files(&Fleet::new(format!("{f}-{pid}")).unwrap());
    }
    let lost = lost_a + lost_b + lost_c + lost_d;
    println!();
    println!("| measurement | p50 | p99 | p99.9 | max | unit |");
    println!("|---|---|---|---|---|---|");
    for (name, h) in [
        (
            "transition one-way, woken by doorbell (spin 20 µs, a frame every ~150 µs)",
            &lat_default,
        ),
        ("transition one-way, spin 200 µs then block", &lat_spin),
    ] {
        println!(
            "| {name} | {:.1} | {:.1} | {:.1} | {:.1} | µs |",
            pct(h, 0.5),
            pct(h, 0.99),
            pct(h, 0.999),
            h.max() as f64 / 1000.0
        );
    }
    println!(
        "| ActorWeights {} KB publish → received → decoded → verified | {:.0} | {:.0} | {:.0} | {:.0} | µs |",
        w_bytes / 1000,
        pct(&w, 0.5),
        pct(&w, 0.99),
        pct(&w, 0.999),
        w.max() as f64 / 1000.0
    );
    println!();
    println!("| throughput | value |");
    println!("|---|---|");
    println!(
        "| transitions/s, frames of 32, server draining | {:.2} M |",
        tp_batched / 1e6
    );
    println!(
        "| transitions/s, one per frame, server draining | {:.2} M |",
        tp_single / 1e6
    );
    println!("| transitions lost or dropped in all runs | {lost} |");
    println!();
    println!(
        "transition_p99_us={:.1} transitions_per_s={:.0} weights_ready_us={:.0} lost={lost}",
        pct(&lat_default, 0.99),
        tp_batched,
        pct(&w, 0.99)
    );
}

struct PeerProc {
    child: std::process::Child,
    lines: Arc<Mutex<Vec<String>>>,
}

impl PeerProc {
    fn spawn(mode: &str, fleet: &str, spin_us: u64) -> PeerProc {
        let mut child = Command::new(std::env::current_exe().expect("exe"))
            .args(["--peer", mode, fleet, &spin_us.to_string()])
            .stdout(Stdio::piped())
            .spawn()
            .expect("spawn peer");
        let out = child.stdout.take().expect("stdout");
        let lines = Arc::new(Mutex::new(Vec::new()));
        let l2 = lines.clone();
        std::thread::spawn(move || {
            for l in BufReader::new(out).lines().map_while(Result::ok) {
                l2.lock().unwrap().push(l);
            }
        });
        PeerProc { child, lines }
    }
    fn wait_line(&self, prefix: &str, timeout: Duration) -> String {
        let end = Instant::now() + timeout;
        loop {
            if let Some(l) = self
                .lines
                .lock()
                .unwrap()
                .iter()
                .find(|l| l.starts_with(prefix))
            {
                return l.clone();
            }
            assert!(Instant::now() < end, "peer never printed {prefix}");
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    fn finish(mut self) {
        let _ = self.child.wait();
    }
}

fn field(l: &str, k: &str) -> f64 {
    l.split_whitespace()
        .find_map(|w| w.strip_prefix(&format!("{k}=")))
        .unwrap()
        .parse()
        .unwrap()
}

fn hist_from(line: &str) -> Histogram<u64> {
    // the peer sends its histogram as "V value count" pairs after the prefix
    let mut h = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3).unwrap();
    for kv in line.split_whitespace().skip(1) {
        if let Some((v, c)) = kv.split_once(':') {
            h.record_n(v.parse().unwrap(), c.parse().unwrap()).unwrap();
        }
    }
    h
}

fn latency(fleet: &str, spin_us: u64) -> (Histogram<u64>, u64) {
    let f = Fleet::new(fleet).unwrap();
    remove_fleet_files(&f);
    let peer = PeerProc::spawn("lat", fleet, spin_us);
    peer.wait_line("READY", Duration::from_secs(10));
    let mut link = OnboardLink::open(&cfg(fleet, spin_us)).expect("onboard link");
    let end = Instant::now() + Duration::from_secs(5);
    while !link.server_alive() && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut t = samples::transition(1, 0, 0);
    let mut next = Instant::now();
    let mut dropped = 0;
    for i in 0..LAT_N + LAT_WARMUP {
        // sleep, not spin, between frames: on 2 cores a spinning sender starves the receiver
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        }
        next = Instant::now() + LAT_GAP;
        t.step = i as u32;
        t.episode_id = mono_ns();
        if !link.send_transition(&t).unwrap().is_delivered() {
            dropped += 1;
        }
    }
    let l = peer.wait_line("HIST", Duration::from_secs(10));
    let lost = field(&peer.wait_line("LOST", Duration::from_secs(5)), "lost") as u64;
    drop(link);
    peer.finish();
    remove_fleet_files(&f);
    (hist_from(&l), lost + dropped)
}

fn throughput(fleet: &str) -> (f64, u64, f64, u64) {
    let f = Fleet::new(fleet).unwrap();
    remove_fleet_files(&f);
    let mut out = Vec::new();
    for batch in [32usize, 1] {
        let peer = PeerProc::spawn(if batch == 32 { "tp" } else { "tp1" }, fleet, 20);
        peer.wait_line("READY", Duration::from_secs(10));
        // the sender waits for room (up to 100 ms) instead of dropping: this measures what a
        // draining server sustains, not how much a faster sender can overrun it
        let mut c = cfg(fleet, 20);
        c.send_timeout = Duration::from_millis(100);
        let mut link = OnboardLink::open(&c).expect("onboard link");
        let end = Instant::now() + Duration::from_secs(5);
        while !link.server_alive() && Instant::now() < end {
            std::thread::sleep(Duration::from_millis(5));
        }
        let ts: Vec<_> = (0..batch as u32)
            .map(|i| samples::transition(1, 0, i))
            .collect();
        let t0 = Instant::now();
        let secs = if batch == 32 { TP_SECS } else { TP_SECS / 2.0 };
        let mut dropped = 0;
        while t0.elapsed().as_secs_f64() < secs {
            for _ in 0..64 {
                dropped += link.send_transitions(&ts).unwrap().dropped as u64;
            }
        }
        let sent = link.counters().transitions_sent;
        // a marker batch tells the peer we are done
        let mut m = samples::transition(1, u64::MAX, 0);
        m.step = u32::MAX;
        while !link.send_transition(&m).unwrap().is_delivered() {
            std::thread::sleep(Duration::from_millis(1));
        }
        let l = peer.wait_line("TP", Duration::from_secs(10));
        let (rate, received, lost) = (
            field(&l, "rate"),
            field(&l, "received") as u64,
            field(&l, "lost") as u64,
        );
        eprintln!(
            "  batch {batch}: sent {sent}, received {received}, dropped {dropped}, gaps {lost}"
        );
        drop(link);
        peer.finish();
        // gaps are the sender's drops seen from the receiver; count each loss once
        let _ = lost;
        out.push((rate, dropped + (sent - dropped).saturating_sub(received)));
    }
    remove_fleet_files(&f);
    (out[0].0, out[0].1, out[1].0, out[1].1)
}

fn weights(fleet: &str) -> (Histogram<u64>, usize) {
    let f = Fleet::new(fleet).unwrap();
    remove_fleet_files(&f);
    let mut c = cfg(fleet, 20);
    c.weights_refresh = Duration::from_millis(20);
    let mut link = ServerLink::open(&c).expect("server link");
    let peer = PeerProc::spawn("weights", fleet, 20);
    peer.wait_line("READY", Duration::from_secs(10));
    let w0 = samples::weights_paper(1);
    let bytes = proto::wire::encode(&w0, 0, 0).unwrap().len();
    // first publication: the receiver connects
    link.publish_weights(w0);
    peer.wait_line("FIRST", Duration::from_secs(5));
    for v in 2..W_N + 2 {
        let mut w = samples::weights_paper(v);
        w.learner_step = mono_ns();
        link.publish_weights(w);
        std::thread::sleep(Duration::from_millis(5));
    }
    let l = peer.wait_line("HIST", Duration::from_secs(10));
    drop(link);
    peer.finish();
    remove_fleet_files(&f);
    (hist_from(&l), bytes)
}

fn print_hist(h: &Histogram<u64>) {
    let mut s = String::from("HIST");
    for v in h.iter_recorded() {
        s.push_str(&format!(
            " {}:{}",
            v.value_iterated_to(),
            v.count_at_value()
        ));
    }
    println!("{s}");
}

fn peer(mode: &str, fleet: &str, spin_us: u64) {
    let c = cfg(fleet, spin_us);
    match mode {
        "lat" => {
            let mut link = ServerLink::open(&c).expect("server link");
            println!("READY");
            let mut h = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3).unwrap();
            let mut n = 0u64;
            let end = Instant::now() + Duration::from_secs(30);
            while n < LAT_N + LAT_WARMUP && Instant::now() < end {
                link.wait(Duration::from_millis(100));
                while let Some(b) = link.try_recv_transitions().unwrap() {
                    let now = mono_ns();
                    for t in &b.items {
                        if n >= LAT_WARMUP {
                            let d = now.saturating_sub(t.episode_id).max(1);
                            if std::env::var_os("LINK_BENCH_DEBUG").is_some() && d > 500_000 {
                                eprintln!("slow n={n} step={} d_us={}", t.step, d / 1000);
                            }
                            h.record(d).unwrap();
                        }
                        n += 1;
                    }
                }
            }
            print_hist(&h);
            println!("LOST lost={}", link.counters().transitions_lost);
        }
        "tp" | "tp1" => {
            let mut link = ServerLink::open(&c).expect("server link");
            println!("READY");
            let (mut first, mut last) = (None, Instant::now());
            let mut received = 0u64;
            let end = Instant::now() + Duration::from_secs(30);
            'outer: while Instant::now() < end {
                link.wait(Duration::from_millis(100));
                while let Some(b) = link.try_recv_transitions().unwrap() {
                    let now = Instant::now();
                    first.get_or_insert(now);
                    last = now;
                    for t in &b.items {
                        if t.step == u32::MAX {
                            break 'outer;
                        }
                        received += 1;
                    }
                }
            }
            let secs = first
                .map(|f| (last - f).as_secs_f64())
                .unwrap_or(1.0)
                .max(1e-9);
            println!(
                "TP rate={:.0} received={received} lost={}",
                received as f64 / secs,
                link.counters().transitions_lost
            );
        }
        "weights" => {
            let h = Arc::new(Mutex::new(
                Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3).unwrap(),
            ));
            let h2 = h.clone();
            let count = Arc::new(Mutex::new(0u64));
            let c2 = count.clone();
            let _t = spawn_weights_receiver(&c, move |w, _| {
                let now = mono_ns();
                let mut n = c2.lock().unwrap();
                *n += 1;
                if w.version == 1 {
                    println!("FIRST");
                    let _ = std::io::stdout().flush();
                } else {
                    h2.lock()
                        .unwrap()
                        .record(now.saturating_sub(w.learner_step).max(1))
                        .unwrap();
                }
            })
            .expect("weights receiver");
            println!("READY");
            let _ = std::io::stdout().flush();
            let end = Instant::now() + Duration::from_secs(30);
            while *count.lock().unwrap() < W_N + 1 && Instant::now() < end {
                std::thread::sleep(Duration::from_millis(10));
            }
            print_hist(&h.lock().unwrap());
        }
        other => panic!("unknown peer mode {other}"),
    }
    let _ = std::io::stdout().flush();
}
