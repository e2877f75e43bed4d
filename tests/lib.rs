//! Helpers for the integration tests live here (paths to built binaries, watchdogs).
pub mod examples_util;

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The workspace root (the folder above this crate).
pub fn workspace_root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the integration crate lives inside the workspace")
}

/// A `cargo` command run from the workspace root, with the cargo that runs these tests.
pub fn cargo() -> Command {
    let program = std::env::var_os("CARGO")
        .or_else(|| option_env!("CARGO").map(OsString::from))
        .unwrap_or_else(|| "cargo".into());
    let mut command = Command::new(program);
    command.current_dir(workspace_root());
    command
}

/// Path to the workspace binary `name` (a `[[bin]]` target), built for the profile, target dir
/// and target triple of the running test binary.
///
/// `cargo test` builds only the binaries of the package under test, so the first call in a
/// process runs `cargo build --workspace --bins --tests` (a no-op when it is fresh), and a test
/// never runs a stale or missing binary. `--tests` makes Cargo resolve features as
/// `cargo test --workspace` does, so the binaries reuse its compiled dependencies (torch-sys
/// included) instead of building a second copy; after `cargo test -p integration` alone it
/// builds the other test targets once. Panics with cargo's output when the build fails.
pub fn cargo_bin(name: &str) -> PathBuf {
    static PROFILE_DIR: OnceLock<PathBuf> = OnceLock::new();
    let path = PROFILE_DIR
        .get_or_init(build_workspace_bins)
        .join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    assert!(
        path.is_file(),
        "no binary {} after building the workspace's binaries",
        path.display()
    );
    path
}

/// Builds every binary of the workspace like the running tests were built; returns the folder
/// they land in.
fn build_workspace_bins() -> PathBuf {
    // The test binary is <target-dir>[/<triple>]/<profile-dir>/deps/<test>-<hash>.
    let exe = std::env::current_exe().expect("path of the running test binary");
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .unwrap_or_else(|| panic!("{} is not in <target>/<profile>/deps", exe.display()));
    let profile_dir_name = profile_dir
        .file_name()
        .and_then(|n| n.to_str())
        .expect("profile folder name");
    // `test` builds land in debug/, `bench` builds in release/; other profiles in their own.
    let profile = match profile_dir_name {
        "debug" => "dev",
        other => other,
    };
    let mut command = cargo();
    command.args([
        "build",
        "--workspace",
        "--bins",
        "--tests",
        "--profile",
        profile,
    ]);
    let mut target_dir = profile_dir.parent().expect("target folder");
    // Cargo tags the root of a target dir; without the tag this level is a target triple.
    if !target_dir.join("CACHEDIR.TAG").exists()
        && let Some(root) = target_dir
            .parent()
            .filter(|p| p.join("CACHEDIR.TAG").exists())
    {
        command
            .arg("--target")
            .arg(target_dir.file_name().expect("triple"));
        target_dir = root;
    }
    command.arg("--target-dir").arg(target_dir);
    let output = command
        .output()
        .unwrap_or_else(|e| panic!("cannot run {command:?}: {e}"));
    assert!(
        output.status.success(),
        "{command:?} failed ({}):\n{}",
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
    profile_dir.to_path_buf()
}
