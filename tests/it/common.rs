//! Helpers more than one module of the test binary uses.

use integration::cargo_bin;
use proto::link::Fleet;
use proto::{ActorArch, ActorWeights};
use std::process::Command;

/// A fleet of its own for one test (`it-<module>-<tag>-<pid>`).
pub fn fleet(module: &str, tag: &str) -> Fleet {
    Fleet::new(format!("it-{module}-{tag}-{}", std::process::id())).unwrap()
}

/// Small deterministic weights of the paper's actor that make it move (not all zero);
/// `salt` gives another parameter set of the same version.
pub fn weights(version: u64, salt: u32) -> ActorWeights {
    let arch = ActorArch::paper();
    let n = arch.param_count().unwrap();
    let params = (0..n)
        .map(|i| {
            ((((i as u32).wrapping_mul(2_654_435_761) ^ salt) % 1000) as f32 / 1000.0 - 0.5) * 0.06
        })
        .collect();
    ActorWeights::new(version, version * 100, arch, params)
}

/// `server train` on `fleet` with `profile`, writing to `out`, without a progress bar.
pub fn server_train(fleet: &Fleet, profile: &std::path::Path, out: &std::path::Path) -> Command {
    let mut c = Command::new(cargo_bin("server"));
    c.args([
        "train",
        "--fleet",
        fleet.as_str(),
        "--no-progress",
        "--profile",
    ])
    .arg(profile)
    .arg("--out")
    .arg(out);
    c
}
