//! Faults against the real binaries (`onboard train`, `server train`), injected by the test:
//! a server that dies while it holds the daemon, a restarted server whose versions start
//! over, corrupted frames on every topic the daemon and the server read, and a task the
//! world model cannot fly. The processes keep running and say what they skipped.

use crate::common::{server_train, weights};
use integration::{cargo_bin, workspace_root};
use proto::link::{Fleet, LinkConfig, RawInjector, ServerLink, remove_fleet_files};
use proto::{TaskConfig, Transition};
use std::io::Read;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn fleet(tag: &str) -> Fleet {
    crate::common::fleet("fault", tag)
}

fn task(task_id: u64) -> TaskConfig {
    TaskConfig {
        task_id,
        enforce_energy: false,
        ablation: proto::Ablation::None,
        scenario_seed: 7,
        exploration: proto::ExplorationMode::Stochastic,
        ..proto::samples::task()
    }
}

/// `onboard train`, its stderr (the log) read on a thread so a full pipe never stalls it.
struct Daemon {
    child: Child,
    log: Option<std::thread::JoinHandle<String>>,
}

impl Daemon {
    fn spawn(fleet: &Fleet) -> Self {
        let mut child = Command::new(cargo_bin("onboard"))
            .args([
                "train",
                "--fleet",
                fleet.as_str(),
                "--actor-id",
                "3",
                "--batch",
                "16",
            ])
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn onboard");
        let mut err = child.stderr.take().expect("piped");
        let log = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = err.read_to_string(&mut s);
            s
        });
        Daemon {
            child,
            log: Some(log),
        }
    }

    fn assert_running(&mut self) {
        if self.child.try_wait().unwrap().is_some() {
            panic!("the daemon exited: {}", self.log());
        }
    }

    /// Ends the daemon and returns its log.
    fn log(&mut self) -> String {
        let _ = self.child.kill();
        let _ = self.child.wait();
        self.log
            .take()
            .map(|h| h.join().unwrap_or_default())
            .unwrap_or_default()
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Drains `server` until `want` holds for a drained batch or `within` passes; returns the
/// transitions of the batch that satisfied it.
fn wait_for(
    server: &mut ServerLink,
    within: Duration,
    mut want: impl FnMut(&[Transition]) -> bool,
) -> Option<Vec<Transition>> {
    let end = Instant::now() + within;
    let mut got = Vec::new();
    while Instant::now() < end {
        server.wait(Duration::from_millis(20));
        got.clear();
        server.drain_transitions(&mut got).unwrap();
        if !got.is_empty() && want(&got) {
            return Some(got);
        }
    }
    None
}

/// Bytes that fail every check in turn: empty, garbage, a truncated and a bit-flipped copy of
/// `good`, another message kind, a length past the frame.
fn bad_frames(good: &[u8]) -> Vec<Vec<u8>> {
    let mut flipped = good.to_vec();
    let at = good.len() - 1;
    flipped[at] ^= 0x40;
    let mut bad_kind = good.to_vec();
    bad_kind[6] = 99;
    let mut huge_len = good.to_vec();
    huge_len[24..28].copy_from_slice(&u32::MAX.to_le_bytes());
    vec![
        Vec::new(),
        b"garbage".to_vec(),
        good[..good.len() / 2].to_vec(),
        flipped,
        bad_kind,
        huge_len,
    ]
}

#[test]
fn a_held_daemon_flies_on_when_its_server_dies_and_takes_a_restarted_servers_versions() {
    let fleet = fleet("hold");
    let cfg = LinkConfig::new(fleet.clone());
    let mut first = ServerLink::open(&cfg).unwrap();
    let mut daemon = Daemon::spawn(&fleet);
    first.publish_weights(weights(50, 1));
    first.publish_task(task(1));
    wait_for(&mut first, Duration::from_secs(30), |b| {
        b.iter().any(|t| t.policy_version == 50)
    })
    .expect("the daemon flies the first server's v50");
    // Hold it, and check that it holds.
    first
        .send_command(&proto::Control::Stop { actor: None })
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let mut flushed = Vec::new();
    first.drain_transitions(&mut flushed).unwrap();
    assert!(
        wait_for(&mut first, Duration::from_millis(500), |_| true).is_none(),
        "a held daemon sends nothing"
    );
    // The server dies while it holds the daemon; a new server run starts, counting its
    // versions from 1, and never sends Start.
    drop(first);
    std::thread::sleep(Duration::from_millis(1500));
    daemon.assert_running();
    let mut second = ServerLink::open(&cfg).unwrap();
    second.publish_weights(weights(1, 2));
    second.publish_task(task(1));
    let got = wait_for(&mut second, Duration::from_secs(30), |b| {
        b.iter().any(|t| t.policy_version == 1)
    });
    let log = daemon.log();
    assert!(
        got.is_some(),
        "the daemon, released by its dead server's silence, flies the new run's v1: {log}"
    );
    assert!(log.contains("silent past its deadline"), "{log}");
    assert!(log.contains("new epoch"), "{log}");
    drop(second);
    remove_fleet_files(&fleet);
}

#[test]
fn bad_frames_and_an_unflyable_task_do_not_end_the_daemon() {
    let fleet = fleet("bad");
    let cfg = LinkConfig::new(fleet.clone());
    let mut server = ServerLink::open(&cfg).unwrap();
    let mut daemon = Daemon::spawn(&fleet);
    server.publish_weights(weights(1, 1));
    // A task the world model refuses (a negative service distance) first.
    let mut unflyable = task(1);
    unflyable.curriculum.d_th_m = -5.0;
    server.publish_task(unflyable);
    std::thread::sleep(Duration::from_millis(800));
    daemon.assert_running();
    // Garbage on the command and task topics.
    let good_cmd = proto::wire::encode(&proto::Control::Start { actor: None }, 0, 1).unwrap();
    let good_task = proto::wire::encode(&task(9), 0, 1).unwrap();
    for (topic, good) in [("control/to-onboard", good_cmd), ("task", good_task)] {
        let mut inj = RawInjector::open(&cfg, topic).unwrap();
        for f in bad_frames(&good) {
            inj.send(&f).unwrap();
        }
    }
    std::thread::sleep(Duration::from_millis(500));
    daemon.assert_running();
    // A flyable task: the daemon flies it.
    server.publish_task(task(2));
    let got = wait_for(&mut server, Duration::from_secs(30), |_| true);
    let mut rejected = 0;
    let mut refusal = None;
    let end = Instant::now() + Duration::from_secs(10);
    while (rejected == 0 || refusal.is_none()) && Instant::now() < end {
        while let Some(t) = server.try_recv_telemetry().unwrap() {
            rejected = rejected.max(t.link.frames_rejected);
            refusal = refusal.or(t.refused_task);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let refusal = refusal.expect("telemetry names the refused task");
    assert_eq!(refusal.task_id, 1);
    assert!(refusal.reason.contains("d_th"), "{refusal:?}");
    let log = daemon.log();
    assert!(got.is_some(), "the daemon flies the next good task: {log}");
    assert!(log.contains("refused a task"), "{log}");
    assert!(log.contains("refused a frame"), "{log}");
    assert!(rejected >= 1, "telemetry counts the refused frames");
    drop(server);
    remove_fleet_files(&fleet);
}

#[test]
fn server_train_skips_corrupted_frames_and_finishes() {
    let fleet = fleet("srv");
    let cfg = LinkConfig::new(fleet.clone());
    let out = tempfile::tempdir().unwrap();
    let daemon = Command::new(cargo_bin("onboard"))
        .args([
            "train",
            "--fleet",
            fleet.as_str(),
            "--realtime",
            "--speedup",
            "2000",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let server = server_train(
        &fleet,
        &workspace_root().join("deploy/profiles/smoke.toml"),
        out.path(),
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    let good_batch = proto::wire::encode(&proto::samples::transition_batch(), 0, 0xbad).unwrap();
    let good_summary = proto::wire::encode(&proto::samples::summary(), 0, 0xbad).unwrap();
    let mut transitions = RawInjector::open(&cfg, "transitions").unwrap();
    let mut summaries = RawInjector::open(&cfg, "summaries").unwrap();
    // wait until the server listens, then inject
    let end = Instant::now() + Duration::from_secs(30);
    let mut sent = 0;
    while Instant::now() < end && sent < 3 {
        let mut reached = 0;
        for f in bad_frames(&good_batch) {
            reached += transitions.send(&f).unwrap();
        }
        for f in bad_frames(&good_summary) {
            reached += summaries.send(&f).unwrap();
        }
        if reached > 0 {
            sent += 1;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(sent >= 1, "the server never subscribed");
    let out_s = server.wait_with_output().unwrap();
    let pid = daemon.id().to_string();
    let _ = Command::new("kill").args(["-TERM", &pid]).status();
    let _ = daemon.wait_with_output();
    let stdout = String::from_utf8_lossy(&out_s.stdout);
    assert!(
        out_s.status.success(),
        "server train ended on bad input: {}",
        String::from_utf8_lossy(&out_s.stderr)
    );
    let refused: u64 = stdout
        .split_whitespace()
        .find_map(|w| w.strip_prefix("frames_refused="))
        .unwrap_or_else(|| panic!("no frames_refused= in {stdout}"))
        .parse()
        .unwrap();
    assert!(refused >= 1, "{stdout}");
    remove_fleet_files(&fleet);
}

#[test]
fn a_fresh_server_after_a_kill_9_gets_its_episodes() {
    // What a user saw before: kill -9 of `server train` beside a live daemon, then a fresh
    // `server train` on the same fleet got none of its episodes (the daemon stayed held,
    // and refused the new run's weights as stale).
    let fleet = fleet("kill");
    let dir = tempfile::tempdir().unwrap();
    let smoke =
        std::fs::read_to_string(workspace_root().join("deploy/profiles/smoke.toml")).unwrap();
    let long = smoke
        .replace("episodes = 12\n", "episodes = 100000\n")
        .replace("time_budget_s = 120\n", "time_budget_s = 60\n");
    assert_ne!(long, smoke, "smoke.toml changed shape; adjust this test");
    let long_profile = dir.path().join("long.toml");
    std::fs::write(&long_profile, long).unwrap();
    let mut daemon = Daemon::spawn(&fleet);
    let mut first = server_train(&fleet, &long_profile, &dir.path().join("first"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // past its warm-up, with episodes coming in (metrics.jsonl has a line per episode)
    let metrics = dir.path().join("first/metrics.jsonl");
    let end = Instant::now() + Duration::from_secs(60);
    while Instant::now() < end
        && std::fs::read_to_string(&metrics).map_or(0, |s| s.lines().count()) < 5
    {
        std::thread::sleep(Duration::from_millis(100));
    }
    first.kill().unwrap(); // SIGKILL
    first.wait().unwrap();
    let out = server_train(
        &fleet,
        &workspace_root().join("deploy/profiles/smoke.toml"),
        &dir.path().join("second"),
    )
    .output()
    .unwrap();
    daemon.assert_running();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stderr),
        daemon.log()
    );
    let episodes: u64 = stdout
        .split_whitespace()
        .find_map(|w| w.strip_prefix("episodes="))
        .unwrap_or_else(|| panic!("no episodes= in {stdout}"))
        .parse()
        .unwrap();
    assert_eq!(episodes, 12, "{stdout}\n{}", daemon.log());
    remove_fleet_files(&fleet);
}
