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
        Self::spawn_as(fleet, 3)
    }

    fn spawn_as(fleet: &Fleet, actor_id: u32) -> Self {
        let mut child = Command::new(cargo_bin("onboard"))
            .args([
                "train",
                "--fleet",
                fleet.as_str(),
                "--actor-id",
                &actor_id.to_string(),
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
    // Garbage on every topic the daemon reads: commands, task, weights, heartbeats.
    let good_cmd = proto::wire::encode(&proto::Control::Start { actor: None }, 0, 1).unwrap();
    let good_task = proto::wire::encode(&task(9), 0, 1).unwrap();
    let good_weights = proto::wire::encode(&proto::samples::weights_small(), 0, 1).unwrap();
    let good_beat = proto::wire::encode(&proto::samples::heartbeat(), 0, 1).unwrap();
    for (topic, good) in [
        ("control/to-onboard", good_cmd),
        ("task", good_task),
        ("weights", good_weights),
        ("heartbeat/to-onboard", good_beat),
    ] {
        // A new publisher reaches the daemon's subscriber only once iceoryx2 has connected
        // them: send the bad frames until they reached it (each try is counted as refused).
        let mut inj = RawInjector::open(&cfg, topic).unwrap();
        let end = Instant::now() + Duration::from_secs(10);
        let mut reached = 0;
        while reached == 0 {
            assert!(
                Instant::now() < end,
                "the daemon never subscribed to {topic}"
            );
            for f in bad_frames(&good) {
                reached += inj.send(&f).unwrap();
            }
            std::thread::sleep(Duration::from_millis(50));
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
    // Garbage on every topic the server reads: transitions, summaries, telemetry, heartbeats.
    let good_batch = proto::wire::encode(&proto::samples::transition_batch(), 0, 0xbad).unwrap();
    let good_summary = proto::wire::encode(&proto::samples::summary(), 0, 0xbad).unwrap();
    let good_telemetry = proto::wire::encode(&proto::samples::telemetry(), 0, 0xbad).unwrap();
    let mut beat = proto::samples::heartbeat();
    if let proto::Control::Heartbeat(h) = &mut beat {
        h.role = proto::Role::Onboard;
        h.actor_id = Some(9);
        h.acks.clear();
    }
    let good_beat = proto::wire::encode(&beat, 0, 0xbad).unwrap();
    let mut transitions = RawInjector::open(&cfg, "transitions").unwrap();
    let mut summaries = RawInjector::open(&cfg, "summaries").unwrap();
    let mut telemetry = RawInjector::open(&cfg, "telemetry").unwrap();
    let mut beats = RawInjector::open(&cfg, "heartbeat/to-server").unwrap();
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
        for f in bad_frames(&good_telemetry) {
            reached += telemetry.send(&f).unwrap();
        }
        for f in bad_frames(&good_beat) {
            reached += beats.send(&f).unwrap();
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

/// `smoke.toml` with a large episode budget and `time_budget_s` seconds, written to `dir`.
fn long_smoke(dir: &std::path::Path, time_budget_s: u64) -> std::path::PathBuf {
    let smoke =
        std::fs::read_to_string(workspace_root().join("deploy/profiles/smoke.toml")).unwrap();
    let long = smoke
        .replace("episodes = 12\n", "episodes = 100000\n")
        .replace(
            "time_budget_s = 120\n",
            &format!("time_budget_s = {time_budget_s}\n"),
        );
    assert_ne!(long, smoke, "smoke.toml changed shape; adjust this test");
    let path = dir.join(format!("long-{time_budget_s}.toml"));
    std::fs::write(&path, long).unwrap();
    path
}

/// Lines of `metrics.jsonl` (one per episode the server took in) written by `actor`.
fn episodes_of(metrics: &std::path::Path, actor: u32) -> usize {
    let needle = format!("\"actor\":{actor},");
    std::fs::read_to_string(metrics)
        .map_or(0, |s| s.lines().filter(|l| l.contains(&needle)).count())
}

/// What the server's metrics say so far: episodes per actor and its last line (for a
/// failure message: a starved learner and a daemon that never joined look different).
fn metrics_state(metrics: &std::path::Path) -> String {
    let text = std::fs::read_to_string(metrics).unwrap_or_default();
    let counts: Vec<String> = (0..8)
        .map(|a| (a, episodes_of(metrics, a)))
        .filter(|&(_, n)| n > 0)
        .map(|(a, n)| format!("actor {a}: {n}"))
        .collect();
    format!(
        "metrics.jsonl: {} lines ({}); last: {}",
        text.lines().count(),
        counts.join(", "),
        text.lines().last().unwrap_or("-")
    )
}

/// Waits until `f` holds or `within` passes (then fails the test, naming `what`).
fn wait_until(within: Duration, what: &str, f: impl FnMut() -> bool) {
    wait_until_or(within, what, f, String::new);
}

/// [`wait_until`], adding what `diagnose` says to the failure (the state of the run).
fn wait_until_or(
    within: Duration,
    what: &str,
    mut f: impl FnMut() -> bool,
    diagnose: impl FnOnce() -> String,
) {
    let start = Instant::now();
    while !f() {
        assert!(
            start.elapsed() < within,
            "timed out after {within:?} waiting for {what}\n{}",
            diagnose()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    eprintln!("{what}: {:.1} s", start.elapsed().as_secs_f64());
}

/// `s` without its terminal colour sequences (ESC [ … m), as tracing writes them.
fn strip_ansi(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for c in chars.by_ref() {
                if c == 'm' {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// `key=` of a `key=value` summary line.
fn summary_value<'a>(stdout: &'a str, key: &str) -> &'a str {
    stdout
        .split_whitespace()
        .find_map(|w| w.strip_prefix(key).and_then(|r| r.strip_prefix('=')))
        .unwrap_or_else(|| panic!("no {key}= in {stdout}"))
}

#[test]
fn a_resumed_server_after_a_kill_9_continues_its_run_in_a_new_epoch() {
    // kill -9 leaves only the last periodic checkpoint; the resumed process continues its
    // episode count and replay from there, keeps the run's identity one epoch on, and the
    // daemon flies its weights although their versions may lie below what the dead
    // process had already published.
    let fleet = fleet("resume");
    let dir = tempfile::tempdir().unwrap();
    // The first server is killed long before its ceiling.
    let profile = long_smoke(dir.path(), LONG_RUN_CEILING_S);
    let out = dir.path().join("run");
    let mut daemon = Daemon::spawn(&fleet);
    let first_log = dir.path().join("first.log");
    let mut first = server_train(&fleet, &profile, &out)
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&first_log).unwrap())
        .spawn()
        .unwrap();
    let metrics = out.join("metrics.jsonl");
    // past two checkpoints (every 4 episodes)
    wait_until(
        Duration::from_secs(120),
        "10 episodes of the first server",
        || episodes_of(&metrics, 3) >= 10,
    );
    first.kill().unwrap(); // SIGKILL: no final checkpoint
    first.wait().unwrap();
    let before = episodes_of(&metrics, 3);
    let log = strip_ansi(&std::fs::read_to_string(&first_log).unwrap());
    let run_line = log
        .lines()
        .find(|l| l.contains("learner run"))
        .unwrap_or_else(|| panic!("the server names its run: {log}"));
    let run0 = run_line
        .split_whitespace()
        .find_map(|w| w.strip_prefix("run="))
        .map(|r| {
            r.trim_end_matches(|c: char| !c.is_ascii_hexdigit())
                .to_string()
        })
        .unwrap_or_else(|| panic!("no run= in {run_line}"));
    let id = run0.rsplit_once('.').map(|(id, _)| id.to_string()).unwrap();
    assert!(run0.ends_with(".0"), "a fresh run is epoch 0: {run0}");
    // It ends once it has three episodes more than the dead process logged (the budget
    // counts from the checkpoint's episodes, so at least three are its own), or at the time
    // ceiling on a machine too loaded for that. On a loaded CI machine (30 tests on 2 cores)
    // the resumed learner made 8 updates a second and took no episode in 120 s: the daemon
    // is held to the ratio (UTD 1) until the learner catches up, so the ceiling is wide.
    let target = (before + 3).to_string();
    let resumed = server_train(&fleet, &profile, &out)
        .args([
            "--resume-existing",
            "--time-budget-s",
            "300",
            "--episodes",
            &target,
        ])
        .output()
        .unwrap();
    daemon.assert_running();
    let stdout = String::from_utf8_lossy(&resumed.stdout);
    let dlog = daemon.log();
    assert!(
        resumed.status.success(),
        "{}\n{dlog}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    assert_eq!(summary_value(&stdout, "run"), format!("{id}.1"), "{stdout}");
    // It continued the count from the checkpoint (episode 8 at the latest) and took in
    // episodes flown with its own weights.
    let episodes: u64 = summary_value(&stdout, "episodes").parse().unwrap();
    assert_eq!(episodes, before as u64 + 3, "{stdout}\n{dlog}");
    assert!(
        episodes_of(&metrics, 3) >= before + 3,
        "the resumed run got episodes: {dlog}"
    );
    assert!(
        dlog.contains(&format!("{id}.1")),
        "the daemon took the resumed epoch: {dlog}"
    );
    assert!(
        !dlog.contains("stale"),
        "no weights of the resumed run refused: {dlog}"
    );
    remove_fleet_files(&fleet);
}

/// The time budget of a `LongRun`'s server: a ceiling above every wait of its tests (120 s,
/// then up to 180 s; a loaded CI machine once took over 90 s for a restarted daemon's two
/// episodes); `finish` stops the server with SIGTERM once the test has seen what it waits for.
const LONG_RUN_CEILING_S: u64 = 480;

/// A `server train` on a long smoke profile (`time_budget_s` seconds) in a fresh fleet and
/// folder; daemons are the caller's.
struct LongRun {
    fleet: Fleet,
    _dir: tempfile::TempDir,
    metrics: std::path::PathBuf,
    /// Taken by `finish`; killed on drop if a test fails before.
    server: Option<Child>,
}

impl Drop for LongRun {
    fn drop(&mut self) {
        if let Some(mut c) = self.server.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

impl LongRun {
    fn start(tag: &str, time_budget_s: u64) -> Self {
        let fleet = fleet(tag);
        let dir = tempfile::tempdir().unwrap();
        let profile = long_smoke(dir.path(), time_budget_s);
        // These tests are about who feeds the server, not learning: a low update-to-data
        // ratio keeps a starved learner (CI: 8 updates a second) from holding every daemon
        // to a few transitions a second, and rarer checkpoints (the smoke's every 4 episodes
        // save the whole replay, seconds each in a debug build) keep the loop turning.
        let text = std::fs::read_to_string(&profile).unwrap();
        let tuned = text
            .replace("[learner]\n", "[learner]\nupdates_per_insert = 0.1\n")
            .replace(
                "checkpoint_every_episodes = 4\n",
                "checkpoint_every_episodes = 50\n",
            );
        assert_eq!(
            tuned.matches("updates_per_insert").count() + tuned.matches("= 50\n").count(),
            2,
            "smoke.toml changed shape; adjust this test"
        );
        std::fs::write(&profile, tuned).unwrap();
        let out = dir.path().join("run");
        let server = server_train(&fleet, &profile, &out)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        LongRun {
            fleet,
            metrics: out.join("metrics.jsonl"),
            _dir: dir,
            server: Some(server),
        }
    }

    /// Stops the server with SIGTERM and waits for its exit; it must succeed, and what the daemons sent arrived or is
    /// counted lost (a killed daemon's partial episode has no summary, its frames that
    /// arrived count). Returns its summary line.
    fn finish(mut self, daemon_logs: &str) -> String {
        let server = self.server.take().expect("finished once");
        // The budget is only a ceiling for a slow CI machine: the test has seen what it
        // waited for, so stop the server the way an operator does (it checkpoints, exports
        // and prints its summary line on SIGTERM).
        let pid = server.id().to_string();
        let _ = Command::new("kill").args(["-TERM", &pid]).status();
        let out = server.wait_with_output().unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(
            out.status.success(),
            "server train ended when a daemon died: {}\n{daemon_logs}",
            String::from_utf8_lossy(&out.stderr)
        );
        let lost: u64 = summary_value(&stdout, "transitions_lost").parse().unwrap();
        let env_steps: u64 = summary_value(&stdout, "env_steps").parse().unwrap();
        assert!(env_steps > 0 && lost < env_steps, "{stdout}");
        remove_fleet_files(&self.fleet);
        stdout
    }
}

#[test]
fn a_daemon_killed_mid_episode_is_replaced_and_the_server_learns_on() {
    let run = LongRun::start("dkill", LONG_RUN_CEILING_S);
    let mut a = Daemon::spawn_as(&run.fleet, 3);
    wait_until(Duration::from_secs(120), "episodes of daemon 3", || {
        episodes_of(&run.metrics, 3) >= 3
    });
    a.child.kill().unwrap(); // SIGKILL mid-episode
    let _ = a.log();
    let killed_at = Instant::now();
    let mut b = Daemon::spawn_as(&run.fleet, 4);
    wait_until(
        Duration::from_secs(20),
        "episodes of the replacement daemon",
        || episodes_of(&run.metrics, 4) >= 2,
    );
    let took = killed_at.elapsed();
    b.assert_running();
    let blog = b.log();
    // The replacement flew at once under the server's hold state (a held daemon would show
    // no episode until the server's next Start; 2 s for the state plus two short episodes
    // of a free-running daemon).
    assert!(took < Duration::from_secs(15), "{took:?}\n{blog}");
    run.finish(&blog);
}

#[test]
fn three_daemons_one_killed_and_restarted_all_feed_one_server() {
    let run = LongRun::start("three", LONG_RUN_CEILING_S);
    let mut daemons: Vec<Daemon> = (3..6).map(|id| Daemon::spawn_as(&run.fleet, id)).collect();
    wait_until(
        Duration::from_secs(120),
        "episodes of all three daemons",
        || (3..6).all(|id| episodes_of(&run.metrics, id) >= 2),
    );
    daemons[1].child.kill().unwrap();
    let _ = daemons[1].log();
    let before = episodes_of(&run.metrics, 4);
    daemons[1] = Daemon::spawn_as(&run.fleet, 4);
    let restarted = &mut daemons[1];
    wait_until_or(
        Duration::from_secs(180),
        "episodes of the restarted daemon 4",
        || episodes_of(&run.metrics, 4) >= before + 2,
        || {
            format!(
                "{} before the restart: {before}\nrestarted daemon's log:\n{}",
                metrics_state(&run.metrics),
                restarted.log()
            )
        },
    );
    let logs: Vec<String> = daemons.iter_mut().map(|d| d.log()).collect();
    run.finish(&logs.join("\n"));
}
