//! The front door (issue 36): a README a newcomer can read, links that lead somewhere,
//! scripts that ask the binaries instead of parsing TOML, and `server config` / `--set` as
//! a user meets them.

use integration::{cargo_bin, workspace_root};
use std::path::Path;
use std::process::Command;

fn read(rel: &str) -> String {
    std::fs::read_to_string(workspace_root().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// The relative targets of a Markdown file's `](target)` links, anchors cut off.
fn relative_links(text: &str) -> Vec<String> {
    text.split("](")
        .skip(1)
        .filter_map(|rest| rest.split_once(')').map(|(t, _)| t))
        .map(|t| t.split('#').next().unwrap_or("").trim().to_string())
        .filter(|t| !t.is_empty() && !t.contains("://") && !t.starts_with("mailto:"))
        .collect()
}

#[test]
fn the_readme_is_short_and_every_page_link_leads_somewhere() {
    let readme = read("README.md");
    let lines = readme.lines().count();
    assert!(lines <= 300, "README.md has {lines} lines (at most 300)");
    let mut pages = vec!["README.md".to_string()];
    for dir in ["docs", "docs/research"] {
        let Ok(entries) = std::fs::read_dir(workspace_root().join(dir)) else {
            continue;
        };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            if name.ends_with(".md") {
                pages.push(format!("{dir}/{name}"));
            }
        }
    }
    let mut broken = Vec::new();
    for page in &pages {
        let base = Path::new(page).parent().unwrap_or(Path::new(""));
        for link in relative_links(&read(page)) {
            let target = workspace_root().join(base).join(&link);
            // Links out of the checkout (the paper beside it) are not ours to check.
            if !link.starts_with("../../") && !link.starts_with("../shared") && !target.exists() {
                broken.push(format!("{page}: {link}"));
            }
        }
    }
    assert!(
        broken.is_empty(),
        "links to nothing:\n{}",
        broken.join("\n")
    );
}

#[test]
fn deploy_scripts_ask_the_binaries_instead_of_parsing() {
    for script in ["deploy/run.sh", "deploy/evaluate.sh", "deploy/test.sh"] {
        let text = read(script);
        for (i, line) in text.lines().enumerate() {
            let code = line.split(" #").next().unwrap_or("").trim_start();
            if code.starts_with('#') {
                continue;
            }
            let words = code.split(|c: char| c.is_whitespace() || "|;()$`\"'".contains(c));
            for word in words {
                assert!(
                    !["python", "python3", "sed", "awk"].contains(&word),
                    "{script}:{}: `{word}` in a deploy script: {line}",
                    i + 1
                );
            }
        }
    }
}

fn server_config(args: &[&str]) -> std::process::Output {
    Command::new(cargo_bin("server"))
        .current_dir(workspace_root())
        .arg("config")
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn server_config_resolves_overlays_and_names_a_bad_set_line() {
    let out = server_config(&[
        "--profile",
        "reference_td3",
        "--set",
        "run.time_budget_s=60",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.starts_with("# profile: reference_td3 -> reference"),
        "{text}"
    );
    assert!(text.contains("# --set run.time_budget_s=60"), "{text}");
    assert!(
        text.contains("algorithm = \"td3\"") && text.contains("time_budget_s = 60"),
        "{text}"
    );
    let out = server_config(&["--profile", "reference", "--get", "run.preset"]);
    assert!(out.status.success());
    let preset = String::from_utf8(out.stdout).unwrap();
    assert!(
        !preset.trim().is_empty() && !preset.contains('"'),
        "{preset}"
    );
    for (args, says) in [
        (
            &["--profile", "smoke", "--set", "run.episodez=3"][..],
            "--set run.episodez=3",
        ),
        (
            &["--profile", "smoke", "--set", "learner.batch_size=big"][..],
            "learner.batch_size",
        ),
        (&["--profile", "no_such_profile"][..], "no_such_profile"),
        (&["--profile", "smoke", "--get", "run.nope"][..], "run.nope"),
    ] {
        let out = server_config(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(says),
            "{args:?}: {err}"
        );
    }
}
