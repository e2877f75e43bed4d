//! The service units under `deploy/systemd/`: they cannot drift from the binaries. Each has
//! the keys a unit needs, its `ExecStart` parses with the real command-line parser of the
//! binary it starts, and a profile it names is one of `deploy/profiles/` and validates.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use clap::Parser;

fn workspace_root() -> PathBuf {
    integration::workspace_root().to_path_buf()
}

/// Where the units expect this checkout's `deploy/` folder to be installed.
const INSTALL_ROOT: &str = "/opt/uav-isac/";

/// A unit file as section → (key, value) pairs, in file order (keys may repeat).
type Unit = BTreeMap<String, Vec<(String, String)>>;

fn parse_unit(path: &Path) -> Unit {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let mut unit = Unit::new();
    let mut section: Option<String> = None;
    for (n, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with(';') {
            continue;
        }
        assert!(
            !line.ends_with('\\'),
            "{}:{}: line continuations are not used in these units",
            path.display(),
            n + 1
        );
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            section = Some(name.to_owned());
            unit.entry(name.to_owned()).or_default();
            continue;
        }
        let (key, value) = line
            .split_once('=')
            .unwrap_or_else(|| panic!("{}:{}: not `key=value`: {line}", path.display(), n + 1));
        let s = section
            .clone()
            .unwrap_or_else(|| panic!("{}:{}: key outside a section", path.display(), n + 1));
        unit.entry(s)
            .or_default()
            .push((key.trim().to_owned(), value.trim().to_owned()));
    }
    unit
}

fn get<'a>(unit: &'a Unit, section: &str, key: &str) -> Option<&'a str> {
    unit.get(section)?
        .iter()
        .rev()
        .find(|(k, _)| k == key)
        .map(|(_, v)| v.as_str())
}

fn units() -> Vec<(PathBuf, Unit)> {
    let dir = workspace_root().join("deploy/systemd");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "service"))
        .collect();
    paths.sort();
    paths
        .into_iter()
        .map(|p| (p.clone(), parse_unit(&p)))
        .collect()
}

/// The checkout file an installed path under [`INSTALL_ROOT`] stands for.
fn installed_to_checkout(path: &Path) -> PathBuf {
    let rel = path
        .to_str()
        .and_then(|p| p.strip_prefix(INSTALL_ROOT))
        .unwrap_or_else(|| panic!("{} is not under {INSTALL_ROOT}", path.display()));
    workspace_root().join(rel)
}

#[test]
fn every_unit_has_the_keys_a_service_needs() {
    let all = units();
    let names: Vec<String> = all
        .iter()
        .map(|(p, _)| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        ["uav-isac-onboard.service", "uav-isac-server.service"],
        "one unit per daemon"
    );
    for (path, unit) in &all {
        let p = path.display();
        for (section, key) in [
            ("Unit", "Description"),
            ("Service", "ExecStart"),
            ("Service", "User"),
            ("Service", "Restart"),
            ("Service", "KillSignal"),
            ("Install", "WantedBy"),
        ] {
            assert!(
                get(unit, section, key).is_some(),
                "{p}: [{section}] {key}= missing"
            );
        }
        // Both daemons must see the same /tmp/iceoryx2 service files.
        assert_ne!(
            get(unit, "Service", "PrivateTmp"),
            Some("true"),
            "{p}: PrivateTmp"
        );
        // The daemons stop cleanly (checkpoint, flush) on SIGTERM or SIGINT only.
        let sig = get(unit, "Service", "KillSignal").unwrap();
        assert!(matches!(sig, "SIGTERM" | "SIGINT"), "{p}: KillSignal={sig}");
    }
}

fn exec_start(unit: &Unit) -> Vec<String> {
    get(unit, "Service", "ExecStart")
        .expect("ExecStart")
        .split_whitespace()
        .map(str::to_owned)
        .collect()
}

fn fleet_of(argv: &[String]) -> String {
    let i = argv.iter().position(|a| a == "--fleet").expect("--fleet");
    argv[i + 1].clone()
}

#[test]
fn unit_command_lines_parse_with_the_real_clis() {
    let all = units();
    let mut fleets = Vec::new();
    // the onboard unit's steps per second, and the server profile's warm-up and budget
    let mut onboard_pace = None;
    let mut server_profile = None;
    for (path, unit) in &all {
        let argv = exec_start(unit);
        let bin = Path::new(&argv[0])
            .file_name()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        match bin.as_str() {
            "server" => {
                let cli = server::cli::Cli::try_parse_from(&argv).unwrap_or_else(|e| {
                    panic!("{}: ExecStart does not parse:\n{e}", path.display())
                });
                let server::cli::Command::Train(train) = cli.command else {
                    panic!(
                        "{}: the server unit must run `server train`",
                        path.display()
                    );
                };
                let profile = installed_to_checkout(&train.profile);
                assert!(
                    profile.starts_with(workspace_root().join("deploy/profiles")),
                    "{}: profile {} is not one of deploy/profiles/",
                    path.display(),
                    profile.display()
                );
                let p = server::train::TrainProfile::from_file(&profile)
                    .and_then(|p| p.validate().map(|()| p))
                    .unwrap_or_else(|e| panic!("{}: {e}", profile.display()));
                server_profile = Some(p);
                assert!(
                    train.resume_existing,
                    "{}: a restarted learner must continue its checkpoint (--resume-existing)",
                    path.display()
                );
            }
            "onboard" => {
                let cli = onboard::cli::Cli::try_parse_from(&argv).unwrap_or_else(|e| {
                    panic!("{}: ExecStart does not parse:\n{e}", path.display())
                });
                let onboard::cli::Command::Train(train) = cli.command else {
                    panic!(
                        "{}: the onboard unit must run `onboard train`",
                        path.display()
                    );
                };
                assert!(
                    train.realtime,
                    "{}: the UAV flies in real time",
                    path.display()
                );
                onboard_pace = Some(train.speedup);
            }
            other => panic!(
                "{}: ExecStart runs `{other}`, not server or onboard",
                path.display()
            ),
        }
        fleets.push(fleet_of(&argv));
    }
    assert!(
        fleets.windows(2).all(|w| w[0] == w[1]),
        "the units join different fleets: {fleets:?}"
    );
    // A pair that can learn: at the daemon's pace (δt = 1 s of world time a step) the
    // warm-up takes at most a tenth of the server's time budget.
    let (pace, p) = (
        onboard_pace.expect("an onboard unit"),
        server_profile.expect("a server unit"),
    );
    let warmup_s = p.learner.warmup_steps as f64 / pace;
    assert!(
        p.run.time_budget_s == 0 || warmup_s <= 0.1 * p.run.time_budget_s as f64,
        "at --speedup {pace} the warm-up of {} steps takes {warmup_s:.0} s of a {} s budget",
        p.learner.warmup_steps,
        p.run.time_budget_s
    );
}
