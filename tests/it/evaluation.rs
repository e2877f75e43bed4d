//! `deploy/evaluate.sh` and `server report`, tiny: two seeds of a squashed-Gaussian actor and
//! one deterministic (TD3-style) actor, every flight set the report reads, and the planner;
//! every table and picture is written and not empty.

use std::path::Path;
use std::process::Command;

use integration::cargo_bin;
use proto::actor::{ActorMeta, HeadKind, PAPER_LAYER_SIZES, init_params, write_safetensors_file};

fn actor(path: &Path, head: HeadKind, seed: u64) {
    let mut sizes = PAPER_LAYER_SIZES.to_vec();
    *sizes.last_mut().unwrap() = head.out_dim() as u32;
    let meta = ActorMeta {
        version: 1,
        learner_step: 0,
        preset: Some(shared::Preset::EfficientRadio),
    };
    write_safetensors_file(path, &sizes, head, &init_params(&sizes, seed), &meta).unwrap();
}

fn evaluate(args: &[&str]) -> std::process::Output {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let bin_dir = cargo_bin("onboard").parent().unwrap().to_path_buf();
    // `server report` needs the server binary beside onboard's.
    assert!(cargo_bin("server").is_file());
    Command::new(repo.join("deploy/evaluate.sh"))
        .args(args)
        .env("UAV_ISAC_BIN_DIR", bin_dir)
        .output()
        .unwrap()
}

#[test]
fn a_tiny_evaluation_writes_every_table_and_picture() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    actor(&d.join("a1.safetensors"), HeadKind::SquashedGaussian, 1);
    actor(&d.join("a2.safetensors"), HeadKind::SquashedGaussian, 2);
    actor(&d.join("t.safetensors"), HeadKind::Deterministic, 3);
    let out = d.join("eval");
    let arg = |label: &str, f: &str| format!("{label}={}", d.join(f).display());
    let o = evaluate(&[
        "--test-scenarios",
        "3",
        "--sweep-scenarios",
        "2",
        "--out",
        out.to_str().unwrap(),
        &arg("cg-sac-s1", "a1.safetensors"),
        &arg("cg-sac-s2", "a2.safetensors"),
        &arg("td3", "t.safetensors"),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        stdout.contains("report: policy=cg-sac seeds=2 "),
        "{stdout}"
    );
    assert!(stdout.contains("report: policy=td3 seeds=1 "), "{stdout}");
    assert!(
        stdout.contains("report: policy=planner-hover10 seeds=1 "),
        "{stdout}"
    );
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    for section in [
        "## Main comparison: 3 held-out test scenarios",
        "## Budgets",
        "## Ablation set (2 scenarios",
        "## Rate-threshold sweep",
        "## Energy-budget sweep",
        "## Sensing-channel sweep",
        "Regenerate: `deploy/evaluate.sh --test-scenarios 3 --sweep-scenarios 2 --out",
        "## Per-step horizontal speed",
    ] {
        assert!(md.contains(section), "no {section:?} in\n{md}");
    }
    // Main, ablation, speed, rate sweep, 4 energy levels, sensing sweep.
    assert_eq!(
        md.matches("| cg-sac | ").count(),
        1 + 1 + 1 + 1 + 4 + 1,
        "{md}"
    );
    // The deterministic actor's per-step speeds are tested against CG-SAC's.
    assert!(
        md.lines()
            .any(|l| l.starts_with("| td3 | ") && l.contains("z = ")),
        "{md}"
    );
    for p in server::report::PICTURES {
        let bytes = std::fs::read(out.join(p)).unwrap_or_default();
        assert!(
            bytes.len() > 1000 && bytes.starts_with(b"\x89PNG"),
            "{p}: {} bytes",
            bytes.len()
        );
    }
}

#[test]
fn bad_arguments_are_named_before_anything_runs() {
    for (args, want) in [
        (vec!["nolabel"], "is not LABEL=RUN_DIR_OR_ACTOR"),
        (
            vec!["x=/nonexistent/actor.safetensors"],
            "no run folder or actor file",
        ),
        (vec!["planner-hover3=/tmp"], "names the planner's own rows"),
        (vec!["--test-scenarios", "0"], "needs a positive number"),
        (vec!["--frobnicate"], "unknown option --frobnicate"),
    ] {
        let o = evaluate(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(want), "{args:?}: {err}");
    }
}
