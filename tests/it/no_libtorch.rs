//! Which binaries link libtorch. `onboard` never does: it flies a backend-free MLP, and the
//! UAV has no libtorch. `server` does, and finds it without LD_LIBRARY_PATH (server/build.rs
//! bakes the folder in as an rpath).

use std::path::Path;
use std::process::Command;

use integration::{cargo, cargo_bin};

/// What the dynamic loader would load for `bin`, as `ldd` prints it; LD_LIBRARY_PATH is
/// cleared so that only the binary's own search path counts.
fn ldd(bin: &Path) -> String {
    let output = Command::new("ldd")
        .arg(bin)
        .env_remove("LD_LIBRARY_PATH")
        .output()
        .unwrap_or_else(|e| panic!("cannot run ldd (from libc-bin): {e}"));
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    assert!(
        output.status.success(),
        "ldd {} failed ({}): {}{}",
        bin.display(),
        output.status,
        stdout,
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(
        stdout.contains("libc.so"),
        "ldd listed no libc for {}, so it did not list libraries:\n{stdout}",
        bin.display()
    );
    stdout
}

fn mentions_torch(line: &str) -> bool {
    line.contains("torch") || line.contains("libc10")
}

#[test]
fn onboard_binary_loads_no_libtorch() {
    let libs = ldd(&cargo_bin("onboard"));
    let torch: Vec<&str> = libs.lines().filter(|l| mentions_torch(l)).collect();
    assert!(
        torch.is_empty(),
        "onboard loads {torch:?}; full ldd:\n{libs}"
    );
}

#[test]
fn onboard_dependency_tree_has_no_tch() {
    let output = cargo()
        .args(["tree", "-p", "onboard", "-e", "normal", "--prefix", "none"])
        .output()
        .expect("run cargo tree");
    let tree = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "cargo tree -p onboard failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(
        tree.starts_with("onboard v"),
        "unexpected cargo tree output:\n{tree}"
    );
    let torch: Vec<&str> = tree
        .lines()
        .filter(|l| l.starts_with("torch-sys ") || l.starts_with("tch "))
        .collect();
    assert!(torch.is_empty(), "onboard depends on {torch:?}:\n{tree}");
}

#[test]
fn server_binary_finds_libtorch_by_itself() {
    let server = cargo_bin("server");
    let libs = ldd(&server);
    let torch_cpu = libs
        .lines()
        .find(|l| l.trim_start().starts_with("libtorch_cpu.so"))
        .unwrap_or_else(|| panic!("server does not link libtorch_cpu.so:\n{libs}"));
    assert!(
        !torch_cpu.contains("not found"),
        "server cannot find libtorch on its own:\n{libs}"
    );

    let output = Command::new(&server)
        .arg("doctor")
        .env_remove("LD_LIBRARY_PATH")
        .output()
        .expect("run server doctor");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "server doctor failed ({}):\n{stdout}{}",
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(stdout.contains("2x2 matmul correct on:  [Cpu"), "{stdout}");
}
