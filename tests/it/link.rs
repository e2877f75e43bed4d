//! The server–onboard link across real processes (`proto/examples/link_peer.rs` plays
//! each side): every message kind crosses, either side survives the other's `kill -9` and
//! reconnects with every transition accounted for, another schema is refused with a clear
//! error, corrupted frames are refused without a panic, and stale resources of a killed run
//! never block a new start. Every test runs in its own fleet under deadlines and removes
//! the fleet's files at the end.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use integration::examples_util::cargo_example;
use proto::link::{Fleet, remove_fleet_files};

fn peer_bin() -> PathBuf {
    cargo_example("proto", "link_peer")
}

/// A fleet for one test; its files are removed when it goes out of scope.
struct TestFleet(Fleet);

impl TestFleet {
    fn new(test: &str) -> Self {
        let f = Fleet::new(format!("it-{test}-{}", std::process::id())).expect("fleet");
        remove_fleet_files(&f);
        TestFleet(f)
    }
    fn name(&self) -> &str {
        self.0.as_str()
    }
}

impl Drop for TestFleet {
    fn drop(&mut self) {
        remove_fleet_files(&self.0);
    }
}

/// A peer process whose stdout lines are collected; killed on drop.
struct Peer {
    name: &'static str,
    child: Child,
    lines: Arc<Mutex<Vec<String>>>,
}

impl Peer {
    fn spawn(name: &'static str, fleet: &TestFleet, args: &[&str]) -> Peer {
        let mut cmd = Command::new(peer_bin());
        cmd.arg("--fleet")
            .arg(fleet.name())
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        let mut child = cmd
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        let out = child.stdout.take().expect("stdout");
        let lines = Arc::new(Mutex::new(Vec::new()));
        let l2 = lines.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                l2.lock().unwrap().push(line);
            }
        });
        Peer { name, child, lines }
    }

    fn lines(&self) -> Vec<String> {
        self.lines.lock().unwrap().clone()
    }

    fn dump(&self) -> String {
        let l = self.lines();
        let skip = l.len().saturating_sub(40);
        format!(
            "--- {} ({} lines, last 40) ---\n{}",
            self.name,
            l.len(),
            l[skip..].join("\n")
        )
    }

    /// Waits for a line that satisfies `pred`; panics with the output at the deadline.
    fn wait_for(&self, what: &str, timeout: Duration, pred: impl Fn(&str) -> bool) -> String {
        let end = Instant::now() + timeout;
        loop {
            if let Some(l) = self.lines().into_iter().find(|l| pred(l)) {
                return l;
            }
            assert!(
                Instant::now() < end,
                "{}: no {what} within {timeout:?}\n{}",
                self.name,
                self.dump()
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Waits for the process to exit with success.
    fn wait_success(&mut self, timeout: Duration) {
        let end = Instant::now() + timeout;
        loop {
            if let Some(st) = self.child.try_wait().expect("try_wait") {
                std::thread::sleep(Duration::from_millis(50)); // let the reader drain
                assert!(
                    st.success(),
                    "{} exited with {st}\n{}",
                    self.name,
                    self.dump()
                );
                return;
            }
            assert!(
                Instant::now() < end,
                "{} still running after {timeout:?}\n{}",
                self.name,
                self.dump()
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn is_running(&mut self) -> bool {
        self.child.try_wait().expect("try_wait").is_none()
    }

    fn kill9(&mut self) {
        self.child.kill().expect("SIGKILL");
        let _ = self.child.wait();
    }

    fn last(&self, key: &str) -> Option<String> {
        self.lines().into_iter().rev().find(|l| l.starts_with(key))
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Value of `key=` in a `KEY k=v …` line.
fn field<'a>(line: &'a str, key: &str) -> &'a str {
    let pat = format!("{key}=");
    line.split_whitespace()
        .find_map(|w| w.strip_prefix(&pat))
        .unwrap_or_else(|| panic!("no {key}= in {line:?}"))
}

fn num(line: &str, key: &str) -> u64 {
    field(line, key)
        .parse()
        .unwrap_or_else(|_| panic!("{key} is not a number in {line:?}"))
}

/// (first, next, received, lost) of stream `id` in a server STATS/FINAL line.
fn stream(line: &str, id: &str) -> Option<(u64, u64, u64, u64)> {
    field(line, "streams").split(',').find_map(|s| {
        let p: Vec<&str> = s.split(':').collect();
        (p.len() == 6 && p[0] == id).then(|| {
            let n = |i: usize| p[i].parse::<u64>().unwrap();
            (n(2), n(3), n(4), n(5))
        })
    })
}

const T: Duration = Duration::from_secs(20);

#[test]
fn every_message_kind_crosses_between_processes() {
    let fleet = TestFleet::new("kinds");
    let mut s = Peer::spawn(
        "server",
        &fleet,
        &[
            "server",
            "--exit-after-done",
            "1",
            "--weights-every-ms",
            "300",
            "--run-ms",
            "20000",
        ],
    );
    s.wait_for("READY", T, |l| l.starts_with("READY"));
    let mut o = Peer::spawn(
        "onboard",
        &fleet,
        &[
            "onboard",
            "--actor",
            "4",
            "--count",
            "3000",
            "--rate-hz",
            "10000",
            "--linger-ms",
            "3000",
        ],
    );
    o.wait_success(T);
    s.wait_success(T);
    let ol = o.lines();
    for want in [
        "TASK id=1",
        "CMD Start { actor: Some(4) }",
        "CMD Stop { actor: Some(4) }",
        "CMD Shutdown { actor: Some(4) }",
    ] {
        assert!(
            ol.iter().any(|l| l == want),
            "onboard never printed {want:?}\n{}",
            o.dump()
        );
    }
    // Weights keep a history of one: a daemon that joins after the first update starts from
    // the current version, not v=1. It must get the current weights whole, then an update.
    let versions: Vec<u64> = ol
        .iter()
        .filter(|l| l.starts_with("WEIGHTS "))
        .map(|l| {
            assert!(l.ends_with(" params=75278"), "{l}\n{}", o.dump());
            num(l, "v")
        })
        .collect();
    assert!(!versions.is_empty(), "no weights arrived\n{}", o.dump());
    assert!(
        versions.windows(2).any(|w| w[1] > w[0]),
        "weights updates did not arrive\n{}",
        o.dump()
    );
    let of = o.last("FINAL").unwrap();
    assert_eq!(
        (
            num(&of, "sent"),
            num(&of, "dropped"),
            num(&of, "unacked_lost"),
            num(&of, "rejected")
        ),
        (3000, 0, 0, 0),
        "{of}"
    );
    let sf = s.last("FINAL").unwrap();
    assert_eq!(
        (num(&sf, "received"), num(&sf, "lost"), num(&sf, "rejected")),
        (3000, 0, 0),
        "{sf}"
    );
    assert!(num(&sf, "summaries") >= 31, "{sf}");
    assert!(num(&sf, "telemetry") >= 1, "{sf}");
}

#[test]
fn server_killed_mid_stream_restarts_and_every_transition_is_accounted_for() {
    let fleet = TestFleet::new("killsrv");
    let mut s1 = Peer::spawn(
        "server-1",
        &fleet,
        &["server", "--run-ms", "20000", "--print-batches"],
    );
    s1.wait_for("READY", T, |l| l.starts_with("READY"));
    // 8 s of sending at 10 kHz: the stream must outlast what the checks below allow for
    // noticing the death and for the new server's weights (3 s each) after the kill at
    // 8000, or on a busy machine server-2 comes up after the onboard has sent its last
    // transition and sees no stream at all (seen once with 30 000).
    let count = 80_000u64;
    let mut o = Peer::spawn(
        "onboard",
        &fleet,
        &[
            "onboard",
            "--count",
            "80000",
            "--rate-hz",
            "10000",
            "--linger-ms",
            "2500",
        ],
    );
    let stream_id = field(
        &o.wait_for("READY", T, |l| l.starts_with("READY")),
        "stream",
    )
    .to_string();
    o.wait_for("8000 sent", T, |l| {
        l.starts_with("STATS") && num(l, "sent") >= 8000
    });
    s1.kill9();
    let killed_at = Instant::now();
    o.wait_for("server declared dead", Duration::from_secs(5), |l| {
        l.starts_with("STATS") && field(l, "server_alive") == "false"
    });
    let detect = killed_at.elapsed();
    let mut s2 = Peer::spawn(
        "server-2",
        &fleet,
        &[
            "server",
            "--exit-after-done",
            "1",
            "--weights-version",
            "100",
            "--run-ms",
            "20000",
        ],
    );
    let s2_start = Instant::now();
    o.wait_for(
        "current weights from the new server",
        Duration::from_secs(5),
        |l| l == "WEIGHTS v=100 params=75278",
    );
    let weights_after = s2_start.elapsed();
    o.wait_success(T);
    s2.wait_success(T);

    let of = o.last("FINAL").unwrap();
    let (sent, dropped, unacked_lost) = (
        num(&of, "sent"),
        num(&of, "dropped"),
        num(&of, "unacked_lost"),
    );
    assert_eq!(sent, count, "{of}");
    assert_eq!(num(&of, "peer_losses"), 1, "{of}");
    assert!(
        dropped > 0,
        "the onboard sent while no server ran; those must be counted\n{of}"
    );
    let s1_last = s1.last("STATS").expect("server-1 stats");
    let (f1, _, _, l1) = stream(&s1_last, &stream_id).expect("stream at server-1");
    // what server-1 consumed before it died, from its line after every drain
    let r1 = s1
        .lines()
        .iter()
        .filter(|l| l.starts_with("GOT") && field(l, "stream") == stream_id)
        .map(|l| num(l, "received"))
        .max()
        .expect("server-1 received transitions");
    let s2f = s2.last("FINAL").unwrap();
    let (_, n2, r2, _) = stream(&s2f, &stream_id).expect("stream at server-2");
    assert_eq!(
        (f1, l1),
        (0, 0),
        "server-1 saw the stream from its start, without gaps: {s1_last}"
    );
    assert_eq!(n2, count, "server-2 saw the stream to its end: {s2f}");
    // The onboard names the range it counted as lost with server-1; server-1 cannot have
    // received past it.
    let (loss_first, loss_end) = field(&of, "loss")
        .split_once("..")
        .map(|(a, b)| (a.parse::<u64>().unwrap(), b.parse::<u64>().unwrap()))
        .unwrap_or_else(|| panic!("the onboard reports the loss range: {of}"));
    assert!(
        loss_first <= loss_end && unacked_lost <= loss_end - loss_first,
        "{of}"
    );
    assert!(
        r1 <= loss_end,
        "server-1 received {r1}, beyond what was delivered to it before it died ({loss_end})"
    );
    // Every transition was received by a server, counted as dropped, or counted as lost
    // with server-1 ...
    let accounted = r1 + r2 + dropped + unacked_lost;
    assert!(
        accounted >= sent,
        "unaccounted transitions: r1={r1} r2={r2} dropped={dropped} unacked_lost={unacked_lost} sent={sent}\n{}\n{}",
        o.dump(),
        s2.dump()
    );
    // ... and nothing counted as dropped reached a server. (What server-1 received but had
    // not acknowledged when it died is counted both received and lost: the onboard cannot
    // know it arrived.)
    assert!(
        r1 + r2 + dropped <= sent,
        "received and dropped overlap: r1={r1} r2={r2} dropped={dropped} sent={sent}\n{}\n{}",
        o.dump(),
        s2.dump()
    );
    assert!(
        detect < Duration::from_secs(3),
        "death noticed after {detect:?}"
    );
    assert!(
        weights_after < Duration::from_secs(3),
        "weights after {weights_after:?}"
    );
}

#[test]
fn onboard_killed_mid_stream_is_cleaned_up_and_its_successor_flies() {
    let fleet = TestFleet::new("killob");
    let mut s = Peer::spawn(
        "server",
        &fleet,
        &["server", "--exit-after-done", "1", "--run-ms", "20000"],
    );
    s.wait_for("READY", T, |l| l.starts_with("READY"));
    let mut o1 = Peer::spawn(
        "onboard-1",
        &fleet,
        &[
            "onboard",
            "--actor",
            "2",
            "--count",
            "1000000",
            "--rate-hz",
            "10000",
        ],
    );
    let id1 = field(
        &o1.wait_for("READY", T, |l| l.starts_with("READY")),
        "stream",
    )
    .to_string();
    o1.wait_for("5000 sent", T, |l| {
        l.starts_with("STATS") && num(l, "sent") >= 5000
    });
    o1.kill9();
    let sent1 = num(&o1.last("STATS").unwrap(), "sent");
    s.wait_for("onboard declared dead", Duration::from_secs(5), |l| {
        l.starts_with("STATS") && num(l, "losses") == 1
    });
    assert!(
        s.is_running(),
        "the server must survive the onboard's death"
    );
    let mut o2 = Peer::spawn(
        "onboard-2",
        &fleet,
        &[
            "onboard",
            "--actor",
            "2",
            "--count",
            "5000",
            "--rate-hz",
            "20000",
            "--linger-ms",
            "3000",
        ],
    );
    let id2 = field(
        &o2.wait_for("READY", T, |l| l.starts_with("READY")),
        "stream",
    )
    .to_string();
    o2.wait_for("current weights", Duration::from_secs(3), |l| {
        l == "WEIGHTS v=1 params=75278"
    });
    o2.wait_for("task", Duration::from_secs(3), |l| l == "TASK id=1");
    o2.wait_success(T);
    s.wait_success(T);
    let sf = s.last("FINAL").unwrap();
    let (f1, _, r1, l1) = stream(&sf, &id1).expect("first stream");
    assert_eq!((f1, l1), (0, 0), "{sf}");
    assert!(
        r1 >= sent1,
        "server got {r1} of the {sent1} the killed onboard reported sent: {sf}"
    );
    assert_eq!(stream(&sf, &id2), Some((0, 5000, 5000, 0)), "{sf}");
    assert_eq!(
        (
            num(&sf, "losses"),
            num(&sf, "restarts"),
            num(&sf, "rejected")
        ),
        (1, 1, 0),
        "{sf}"
    );
    let of = o2.last("FINAL").unwrap();
    assert_eq!(
        (num(&of, "dropped"), num(&of, "unacked_lost")),
        (0, 0),
        "{of}"
    );
}

#[test]
fn a_peer_with_another_schema_gets_an_error_naming_both_versions() {
    let fleet = TestFleet::new("schema");
    let mut s = Peer::spawn("server", &fleet, &["server", "--run-ms", "2500"]);
    s.wait_for("READY", T, |l| l.starts_with("READY"));
    let mut o = Peer::spawn(
        "onboard-v99",
        &fleet,
        &[
            "--schema",
            "99",
            "onboard",
            "--count",
            "200",
            "--rate-hz",
            "2000",
            "--linger-ms",
            "500",
        ],
    );
    let want_s = format!(
        "the peer sends schema version 99, this build speaks version {}",
        proto::SCHEMA_VERSION
    );
    s.wait_for("schema error", T, |l| {
        (l.starts_with("REJECT") || l.starts_with("PROBLEM")) && l.contains(&want_s)
    });
    let want_o = format!(
        "the peer sends schema version {}, this build speaks version 99",
        proto::SCHEMA_VERSION
    );
    o.wait_for("schema error", T, |l| {
        (l.starts_with("REJECT") || l.starts_with("PROBLEM")) && l.contains(&want_o)
    });
    o.wait_success(T);
    s.wait_success(T);
    let sf = s.last("FINAL").unwrap();
    assert_eq!(num(&sf, "received"), 0, "{sf}");
    assert!(num(&sf, "rejected") > 0, "{sf}");
    assert!(
        o.lines()
            .iter()
            .all(|l| !l.starts_with("WEIGHTS") && !l.starts_with("TASK")),
        "{}",
        o.dump()
    );
}

#[test]
fn corrupted_frames_are_refused_without_a_panic() {
    let fleet = TestFleet::new("corrupt");
    let mut s = Peer::spawn("server", &fleet, &["server", "--run-ms", "3000"]);
    s.wait_for("READY", T, |l| l.starts_with("READY"));
    let mut inj = Peer::spawn("injector", &fleet, &["inject"]);
    let line = inj.wait_for("INJECTED", T, |l| l.starts_with("INJECTED"));
    let bad = num(&line, "bad");
    inj.wait_success(T);
    s.wait_success(T);
    let sf = s.last("FINAL").unwrap();
    assert_eq!(
        (num(&sf, "rejected"), num(&sf, "received"), num(&sf, "lost")),
        (bad, 4, 0),
        "{sf}"
    );
    assert!(
        s.lines().iter().filter(|l| l.starts_with("REJECT")).count() >= 5,
        "{}",
        s.dump()
    );
}

#[test]
fn stale_resources_of_a_killed_run_never_block_a_new_start() {
    let fleet = TestFleet::new("stale");
    let mut s = Peer::spawn("server-1", &fleet, &["server", "--run-ms", "20000"]);
    s.wait_for("READY", T, |l| l.starts_with("READY"));
    let mut o = Peer::spawn(
        "onboard-1",
        &fleet,
        &["onboard", "--count", "1000000", "--rate-hz", "10000"],
    );
    o.wait_for("1000 sent", T, |l| {
        l.starts_with("STATS") && num(l, "sent") >= 1000
    });
    o.kill9();
    s.kill9();
    let mut s2 = Peer::spawn(
        "server-2",
        &fleet,
        &["server", "--exit-after-done", "1", "--run-ms", "20000"],
    );
    s2.wait_for("READY", T, |l| l.starts_with("READY"));
    let mut o2 = Peer::spawn(
        "onboard-2",
        &fleet,
        &[
            "onboard",
            "--count",
            "2000",
            "--rate-hz",
            "20000",
            "--linger-ms",
            "3000",
        ],
    );
    o2.wait_success(T);
    s2.wait_success(T);
    let of = o2.last("FINAL").unwrap();
    assert_eq!(
        (
            num(&of, "sent"),
            num(&of, "dropped"),
            num(&of, "unacked_lost")
        ),
        (2000, 0, 0),
        "{of}"
    );
    assert_eq!(num(&s2.last("FINAL").unwrap(), "received"), 2000);
}
