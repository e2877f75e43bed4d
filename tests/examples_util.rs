//! Paths to example binaries of workspace packages (built on first use).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

/// Path to example `name` of package `package`, built for the profile and target dir of the
/// running test binary (`cargo build -p <package> --example <name>`, a no-op when fresh).
/// Panics with cargo's output when the build fails.
pub fn cargo_example(package: &str, name: &str) -> PathBuf {
    static BUILT: Mutex<Vec<(String, String)>> = Mutex::new(Vec::new());
    let exe = std::env::current_exe().expect("path of the running test binary");
    // <target-dir>[/<triple>]/<profile-dir>/deps/<test>-<hash>
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("test binary in <target>/<profile>/deps");
    let path = profile_dir
        .join("examples")
        .join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    let mut built = BUILT.lock().unwrap_or_else(|p| p.into_inner());
    let key = (package.to_string(), name.to_string());
    if built.contains(&key) {
        return path;
    }
    let profile = match profile_dir
        .file_name()
        .and_then(|n| n.to_str())
        .expect("profile folder")
    {
        "debug" => "dev".to_string(),
        other => other.to_string(),
    };
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.current_dir(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .expect("workspace root"),
    );
    cmd.args([
        "build",
        "-p",
        package,
        "--example",
        name,
        "--profile",
        &profile,
    ]);
    let mut target_dir = profile_dir.parent().expect("target folder");
    if !target_dir.join("CACHEDIR.TAG").exists()
        && let Some(root) = target_dir
            .parent()
            .filter(|p| p.join("CACHEDIR.TAG").exists())
    {
        cmd.arg("--target")
            .arg(target_dir.file_name().expect("triple"));
        target_dir = root;
    }
    cmd.arg("--target-dir").arg(target_dir);
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?} failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(path.is_file(), "no example binary at {}", path.display());
    built.push(key);
    path
}
