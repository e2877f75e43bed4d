//! `server train` with a live `onboard train` as two real processes (smoke profile): the
//! run completes, the onboard swaps to newer weights during it, the checkpoint resumes,
//! and the exported actor flies in `onboard fly`.

use integration::{cargo_bin, workspace_root};
use proto::link::{Fleet, remove_fleet_files};
use std::process::{Command, Stdio};

fn onboard(fleet: &Fleet) -> std::process::Child {
    Command::new(cargo_bin("onboard"))
        .args([
            "train",
            "--fleet",
            fleet.as_str(),
            "--realtime",
            "--speedup",
            "2000",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

fn stop(child: std::process::Child) -> String {
    let pid = child.id().to_string();
    let _ = Command::new("kill").args(["-TERM", &pid]).status();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "onboard exit {:?}", out.status);
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn server_train(fleet: &Fleet, out: &std::path::Path, extra: &[&str]) -> std::process::Output {
    Command::new(cargo_bin("server"))
        .args([
            "train",
            "--fleet",
            fleet.as_str(),
            "--no-progress",
            "--profile",
        ])
        .arg(workspace_root().join("deploy/profiles/smoke.toml"))
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn tiny_run_swaps_resumes_and_exports_a_flyable_actor() {
    let fleet = Fleet::new(format!("it-train-{}", std::process::id())).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");

    let daemon = onboard(&fleet);
    let out = server_train(&fleet, &run, &[]);
    let report = stop(daemon);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "server train failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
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
