//! `server train` with a live `onboard train` as two real processes (smoke profile): the
//! run completes, the onboard swaps to newer weights during it, the checkpoint resumes,
//! and the exported actor flies in `onboard fly`.

use integration::{cargo_bin, workspace_root};
use proto::link::{Fleet, remove_fleet_files};
use std::process::{Command, Stdio};

fn onboard(fleet: &Fleet) -> std::process::Child {
    onboard_with(fleet, &["--realtime", "--speedup", "2000"])
}

fn onboard_with(fleet: &Fleet, extra: &[&str]) -> std::process::Child {
    Command::new(cargo_bin("onboard"))
        .args(["train", "--fleet", fleet.as_str()])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

/// `key=value` of the server's summary line.
fn summary_value<'a>(stdout: &'a str, key: &str) -> &'a str {
    stdout
        .split_whitespace()
        .find_map(|w| w.strip_prefix(key).and_then(|v| v.strip_prefix('=')))
        .unwrap_or_else(|| panic!("no {key}= in {stdout}"))
}

fn stop(child: std::process::Child) -> String {
    let pid = child.id().to_string();
    let _ = Command::new("kill").args(["-TERM", &pid]).status();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "onboard exit {:?}", out.status);
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// `server train` beside a daemon started with `daemon_args`; returns the server's stdout
/// (after checking it succeeded) and the daemon's exit report.
fn train_beside_daemon(
    fleet: &Fleet,
    daemon_args: &[&str],
    profile: &std::path::Path,
    out: &std::path::Path,
) -> (String, String) {
    let daemon = onboard_with(fleet, daemon_args);
    let run = server_train_with(fleet, profile, out, &[]);
    let report = stop(daemon);
    assert!(
        run.status.success(),
        "server train failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    (String::from_utf8_lossy(&run.stdout).into_owned(), report)
}

fn server_train(fleet: &Fleet, out: &std::path::Path, extra: &[&str]) -> std::process::Output {
    server_train_with(
        fleet,
        &workspace_root().join("deploy/profiles/smoke.toml"),
        out,
        extra,
    )
}

fn server_train_with(
    fleet: &Fleet,
    profile: &std::path::Path,
    out: &std::path::Path,
    extra: &[&str],
) -> std::process::Output {
    crate::common::server_train(fleet, profile, out)
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn tiny_run_swaps_resumes_and_exports_a_flyable_actor() {
    let fleet = Fleet::new(format!("it-train-{}", std::process::id())).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");

    let smoke = workspace_root().join("deploy/profiles/smoke.toml");
    let (stdout, report) =
        train_beside_daemon(&fleet, &["--realtime", "--speedup", "2000"], &smoke, &run);
    assert!(stdout.contains("episodes=12 "), "{stdout}");
    let metrics = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    assert_eq!(metrics.lines().count(), 12);
    let last: serde_json::Value = serde_json::from_str(metrics.lines().last().unwrap()).unwrap();
    assert!(last["learner/updates"].as_u64().unwrap() > 20, "{last}");
    // the daemon flew more than one weights version: it swapped at runtime
    let swaps: u64 = report
        .split_whitespace()
        .skip_while(|w| *w != "swaps")
        .nth(1)
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    assert!(swaps >= 1, "no runtime swap in: {report}");
    assert!(run.join("checkpoint").is_dir() && run.join("actor.safetensors").is_file());

    // resume: the episode counter continues from the checkpoint
    let daemon = onboard(&fleet);
    let resumed = dir.path().join("resumed");
    let ckpt = run.join("checkpoint");
    let out = server_train(
        &fleet,
        &resumed,
        &["--resume", ckpt.to_str().unwrap(), "--episodes", "14"],
    );
    stop(daemon);
    assert!(
        out.status.success(),
        "resume failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let m = std::fs::read_to_string(resumed.join("metrics.jsonl")).unwrap();
    let first: serde_json::Value = serde_json::from_str(m.lines().next().unwrap()).unwrap();
    assert_eq!(
        first["episode"], 12,
        "resumed run continues the episode count"
    );

    // the exported actor flies standalone
    let fly = Command::new(cargo_bin("onboard"))
        .args([
            "fly",
            "--preset",
            "guided",
            "--scenarios",
            "3",
            "--json",
            "--weights",
        ])
        .arg(run.join("actor.safetensors"))
        .output()
        .unwrap();
    assert!(
        fly.status.success(),
        "{}",
        String::from_utf8_lossy(&fly.stderr)
    );
    let text = String::from_utf8_lossy(&fly.stdout);
    let summary: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    assert_eq!(summary["summary"]["episodes"], 3);
    remove_fleet_files(&fleet);
}

/// Issue 14: a free-running daemon against a learner at a low update-to-data ratio. Before
/// the fix the server stopped taking transitions and updating after a while (its summary
/// loop never let go while the unthrottled daemon's episodes poured in) and the daemon's
/// drops were reported as `transitions_lost=0`. Now both sides move for the whole budget,
/// the daemon is held before the server's buffer overflows, and the loss figure counts
/// everything sent (before the fix a 20 s run of this kind reported 0 with thousands dropped).
#[test]
fn free_running_daemon_and_low_utd_learner_keep_moving_and_lose_nothing() {
    let fleet = Fleet::new(format!("it-utd-{}", std::process::id())).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let profile = dir.path().join("utd.toml");
    // Short episodes (many summaries), no episode budget: the run is 20 s of wall time.
    std::fs::write(
        &profile,
        r#"
[run]
episodes = 0
time_budget_s = 20
preset = "guided"
episode_step_limit = 40
progress_bar = false
validation_every_s = 0

[learner]
batch_size = 64
hidden = 64
warmup_steps = 500
replay_capacity = 200000
updates_per_insert = 0.05
rate_tolerance_updates = 10.0
weights_publish_every = 5
checkpoint_every_episodes = 0
checkpoint_every_s = 5
threads = 1

[curriculum]
horizon_env_steps = 20000
"#,
    )
    .unwrap();
    let run = dir.path().join("run");
    let (stdout, report) = train_beside_daemon(&fleet, &[], &profile, &run);
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let at = |wall: f64| {
        lines
            .iter()
            .rev()
            .find(|l| l["wall_s"].as_f64().unwrap() <= wall)
            .unwrap_or(&lines[0])
    };
    let (mid, last) = (at(12.0), lines.last().unwrap());
    for key in ["learner/env_steps", "learner/updates"] {
        assert!(
            last[key].as_u64().unwrap() > mid[key].as_u64().unwrap(),
            "{key} froze between 12 s ({mid}) and the end ({last})"
        );
    }
    assert!(last["wall_s"].as_f64().unwrap() > 17.0, "{last}");
    assert_eq!(
        summary_value(&stdout, "transitions_lost"),
        "0",
        "{stdout}\n{report}"
    );
    assert_eq!(
        summary_value(&stdout, "transitions_dropped_onboard"),
        "0",
        "{stdout}"
    );
    remove_fleet_files(&fleet);
}

/// The baselines through the same split path: a tiny run of each (the smoke profile with
/// the learner switched) completes, its daemon flies what it publishes, nothing is lost, and
/// the exported actor has the learner's head and flies in `onboard fly`.
#[test]
fn td3_ddpg_and_ppo_train_through_the_daemon_and_export_flyable_actors() {
    let smoke =
        std::fs::read_to_string(workspace_root().join("deploy/profiles/smoke.toml")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    for (algorithm, head, extra) in [
        ("td3", "deterministic", ""),
        ("ddpg", "deterministic", ""),
        ("ppo", "squashed_gaussian", "ppo_rollout = 256\n"),
    ] {
        let profile = dir.path().join(format!("{algorithm}.toml"));
        // 40 episodes, not the smoke's 12, and a paced daemon: a free-running debug daemon
        // flies a send window (4096 steps, 27 episodes) before the end-of-warm-up hold
        // reaches it, and with a checkpoint every 4 episodes the queued summaries ended the
        // run after 4 updates and no publication (seen here and in CI); checkpoints every
        // 20 episodes still write two.
        let text = smoke
            .replace(
                "[learner]\n",
                &format!("[learner]\nalgorithm = \"{algorithm}\"\n{extra}"),
            )
            .replace("episodes = 12\n", "episodes = 40\n")
            .replace(
                "checkpoint_every_episodes = 4\n",
                "checkpoint_every_episodes = 20\n",
            );
        assert_ne!(text, smoke, "smoke.toml has no [learner] table");
        std::fs::write(&profile, text).unwrap();
        let fleet = Fleet::new(format!("it-base-{algorithm}-{}", std::process::id())).unwrap();
        let run = dir.path().join(algorithm);
        let (stdout, _) =
            train_beside_daemon(&fleet, &["--realtime", "--speedup", "2000"], &profile, &run);
        remove_fleet_files(&fleet);
        assert!(stdout.contains("episodes=40 "), "{algorithm}: {stdout}");
        let updates: u64 = summary_value(&stdout, "updates").parse().unwrap();
        let version: u64 = summary_value(&stdout, "weights_version").parse().unwrap();
        assert!(updates > 0 && version >= 2, "{algorithm}: {stdout}");
        assert_eq!(
            summary_value(&stdout, "transitions_lost"),
            "0",
            "{algorithm}: {stdout}"
        );
        let off_policy: u64 = summary_value(&stdout, "transitions_off_policy")
            .parse()
            .unwrap();
        assert_eq!(off_policy > 0, algorithm == "ppo", "{algorithm}: {stdout}");
        let actor = run.join("actor.safetensors");
        let file = proto::actor::read_safetensors_file(&actor).unwrap();
        assert_eq!(file.head.as_str(), head, "{algorithm}");
        let fly = Command::new(cargo_bin("onboard"))
            .args(["fly", "--scenarios", "2", "--weights"])
            .arg(&actor)
            .output()
            .unwrap();
        assert!(
            fly.status.success(),
            "{algorithm}: {}",
            String::from_utf8_lossy(&fly.stderr)
        );
    }
}
