//! `onboard train` as a real process against a server-side link held by the test:
//! tasks and weights in, transitions tagged with the policy version out, runtime swaps,
//! a refused stale update, and SIGTERM handling.

use crate::common::weights;
use integration::cargo_bin;
use proto::TaskConfig;
use proto::link::{Fleet, LinkConfig, ServerLink, remove_fleet_files};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn fleet(tag: &str) -> Fleet {
    crate::common::fleet("onb", tag)
}

fn task(seed: u64) -> TaskConfig {
    TaskConfig {
        task_id: 1,
        enforce_energy: false,
        ablation: proto::Ablation::None,
        scenario_seed: seed,
        exploration: proto::ExplorationMode::Stochastic,
        ..proto::samples::task()
    }
}

struct Daemon(Child);

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn spawn(fleet: &Fleet, extra: &[&str]) -> Daemon {
    Daemon(
        Command::new(cargo_bin("onboard"))
            .args([
                "train",
                "--fleet",
                fleet.as_str(),
                "--actor-id",
                "7",
                "--batch",
                "16",
                "--telemetry-ms",
                "50",
            ])
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn onboard"),
    )
}

#[test]
fn flies_server_weights_swaps_at_runtime_and_refuses_stale_updates() {
    let fleet = fleet("swap");
    let mut server = ServerLink::open(&LinkConfig::new(fleet.clone())).unwrap();
    let mut daemon = spawn(&fleet, &[]);
    server.publish_weights(weights(1, 1));
    server.publish_task(task(42));
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut got = Vec::new();
    let mut published_v2 = false;
    let mut published_stale = false;
    let mut rejected_seen = 0;
    let mut versions = Vec::new();
    while Instant::now() < deadline {
        server.wait(Duration::from_millis(20));
        got.clear();
        server.drain_transitions(&mut got).unwrap();
        for t in &got {
            assert_eq!(t.actor_id, 7);
            assert!(
                t.log_prob.is_some_and(f32::is_finite),
                "stochastic mode carries log π"
            );
            assert!(t.action.iter().all(|a| (-1.0..=1.0).contains(a)));
            if versions.last() != Some(&t.policy_version) {
                versions.push(t.policy_version);
            }
        }
        let n_v1 = versions.contains(&1);
        if n_v1 && !published_v2 {
            server.publish_weights(weights(2, 2));
            published_v2 = true;
        }
        if versions.contains(&2) && !published_stale {
            // an older version with other parameters: must be refused, v2 keeps flying
            server.publish_weights(weights(1, 99));
            published_stale = true;
        }
        while let Some(tel) = server.try_recv_telemetry().unwrap() {
            rejected_seen = rejected_seen.max(tel.weights_rejected);
        }
        if published_stale && rejected_seen >= 1 {
            break;
        }
    }
    assert_eq!(versions.first(), Some(&1), "{versions:?}");
    assert!(
        versions.contains(&2),
        "onboard swapped to v2 at runtime: {versions:?}"
    );
    assert!(
        rejected_seen >= 1,
        "the stale update was counted as rejected"
    );
    // v2 keeps flying after the refusal
    std::thread::sleep(Duration::from_millis(200));
    got.clear();
    server.drain_transitions(&mut got).unwrap();
    assert!(
        got.iter().all(|t| t.policy_version == 2),
        "{:?}",
        got.iter().map(|t| t.policy_version).collect::<Vec<_>>()
    );

    // SIGTERM: finish the step, flush, print the latency table, exit 0.
    let pid = daemon.0.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap()
            .success()
    );
    let out = std::mem::replace(&mut daemon.0, Command::new("true").spawn().unwrap())
        .wait_with_output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "exit {:?}: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("weights version") && stdout.contains("p99 us"),
        "{stdout}"
    );
    drop(server);
    remove_fleet_files(&fleet);
}

#[test]
fn episodes_end_with_summaries_and_max_episodes_exits_cleanly() {
    let fleet = fleet("eps");
    let mut server = ServerLink::open(&LinkConfig::new(fleet.clone())).unwrap();
    let daemon = spawn(&fleet, &["--max-episodes", "2"]);
    server.publish_weights(weights(5, 5));
    server.publish_task(task(7));
    let mut summaries = Vec::new();
    let mut transitions = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    while summaries.len() < 2 && Instant::now() < deadline {
        server.wait(Duration::from_millis(20));
        server.drain_transitions(&mut transitions).unwrap();
        while let Some(s) = server.try_recv_summary().unwrap() {
            summaries.push(s);
        }
    }
    assert_eq!(summaries.len(), 2);
    let out = {
        let mut d = daemon;
        let c = std::mem::replace(&mut d.0, Command::new("true").spawn().unwrap());
        c.wait_with_output().unwrap()
    };
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    server.drain_transitions(&mut transitions).unwrap();
    // every step of both episodes arrived, and each episode ends with a terminal transition
    let steps: u32 = summaries.iter().map(|s| s.steps).sum();
    assert_eq!(transitions.len() as u32, steps);
    assert_eq!(transitions.iter().filter(|t| t.terminated).count(), 2);
    for s in &summaries {
        assert_eq!(s.policy_versions.first, 5);
        assert_eq!(s.speeds_mps.len() as u32, s.steps);
    }
    drop(server);
    remove_fleet_files(&fleet);
}
