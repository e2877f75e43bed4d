//! `onboard trace` as a user runs it: real process, files, exit codes (spec §5).

use integration::cargo_bin;
use std::io::Write;
use std::process::Command;

const SCENARIO: &str = r#"{"cus": [[500, 600], [700, 500], [200, 200]],
 "targets": [[800, 800], [300, 700], [900, 100]],
 "start": [500, 500, 100],
 "task": {"r_min_bps": 2.5e7, "gamma_sens": 1e10, "d_th_m": 60.0, "w_pen": 5.0,
          "enforce_energy": false, "e_max_j": 212000.0, "sensing_scale": 1.0},
 "preset": "paper", "ablation": null, "interference": "paper",
 "actions": [[0, 0, 0, 1, 0, 0, 0], [0.5, 1, -0.4, 0.2, 1, -1, 0.3], [0, 0, 0, 0, 0, 0, 0]]}"#;

fn trace(input: &str) -> std::process::Output {
    let mut file = tempfile::NamedTempFile::new().unwrap();
    file.write_all(input.as_bytes()).unwrap();
    Command::new(cargo_bin("onboard"))
        .args(["trace", "--scenario"])
        .arg(file.path())
        .output()
        .unwrap()
}

#[test]
fn writes_one_json_line_per_step_with_every_key() {
    let out = trace(SCENARIO);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3);
    for (i, l) in lines.iter().enumerate() {
        assert_eq!(l["t"], i as u64 + 1);
        for key in [
            "q",
            "v",
            "rates_bps",
            "p_total_w",
            "energy_j",
            "eps_sens",
            "tracked",
            "served",
            "arrivals",
            "reward",
            "obs",
            "outcome",
        ] {
            assert!(l.get(key).is_some(), "line {i} lacks `{key}`");
        }
        assert_eq!(l["obs"].as_array().unwrap().len(), 22);
        assert_eq!(l["served"].as_array().unwrap().len(), 6);
    }
    // hand-worked first step (see shared::env tests): hover, all power to communication
    assert_eq!(lines[0]["p_total_w"], 95.0);
    let total = lines[0]["reward"]["total"].as_f64().unwrap();
    assert!((total - 15.429_009_543_093_327).abs() < 1e-8, "{total}");
    // energy accumulates P_total δt
    let e: Vec<f64> = lines
        .iter()
        .map(|l| l["energy_j"].as_f64().unwrap())
        .collect();
    let p: Vec<f64> = lines
        .iter()
        .map(|l| l["p_total_w"].as_f64().unwrap())
        .collect();
    assert!((e[2] - (p[0] + p[1] + p[2])).abs() < 1e-9);
}

#[test]
fn bad_input_exits_2_naming_the_problem_without_panicking() {
    let cases = [
        ("{\"cus\": ", "not valid JSON"),
        (
            r#"{"cus": [[1,2]], "targets": [[1,2],[3,4],[5,6]], "actions": []}"#,
            "`cus`",
        ),
        (
            &SCENARIO.replace("[0, 0, 0, 1, 0, 0, 0]", "[0, 0, 0, 1, 0, 0]"),
            "actions[0]",
        ),
        (
            &SCENARIO.replace("[0, 0, 0, 1, 0, 0, 0]", "[0, 0, 0, 1, 0, 0, -1.01]"),
            "actions[0][6]",
        ),
        (
            &SCENARIO.replace("\"paper\", \"ablation\"", "\"cartoon\", \"ablation\""),
            "unknown preset `cartoon`",
        ),
        (
            &SCENARIO.replace("\"ablation\": null", "\"ablation\": \"no_fun\""),
            "unknown ablation `no_fun`",
        ),
        (
            &SCENARIO.replace("[500, 600]", "[1e999, 600]"),
            "not valid JSON",
        ),
    ];
    for (input, needle) in cases {
        let out = trace(input);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "input {input}: {err}");
        assert!(err.contains(needle), "stderr for {needle:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(out.stdout.is_empty());
    }
    let out = Command::new(cargo_bin("onboard"))
        .args(["trace", "--scenario", "/nonexistent/scenario.json"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/scenario.json"));
}
