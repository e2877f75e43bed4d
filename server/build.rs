//! Bakes the libtorch folder into the server's binaries as an rpath, so that `cargo run`,
//! `cargo test` and the installed `server` find libtorch without LD_LIBRARY_PATH.
//!
//! torch-sys (`links = "tch"`) publishes the folder it linked against as `libtorch_lib`;
//! Cargo hands that to the build scripts of its direct dependents as DEP_TCH_LIBTORCH_LIB,
//! which is why server names torch-sys as a dependency of its own. `rustc-link-arg` reaches
//! this package's binaries, tests, benches and examples, not crates that depend on `server`
//! (those need the same three lines in their own build.rs).
//!
//! The `build-version` file of that folder (written by deploy/setup-libtorch.sh, present in
//! official libtorch zips too) is passed on as LIBTORCH_BUILD_VERSION for `server doctor`.

use std::path::Path;

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    let Ok(lib_dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") else {
        // torch-sys always sets it on Linux and macOS; without it the loader's default search
        // (LD_LIBRARY_PATH, system folders) is all that is left.
        println!("cargo:warning=torch-sys gave no DEP_TCH_LIBTORCH_LIB; no rpath for libtorch");
        println!("cargo:rustc-env=LIBTORCH_BUILD_VERSION=unknown");
        return;
    };
    println!("cargo:rustc-link-arg=-Wl,-rpath,{lib_dir}");

    let version_file = Path::new(&lib_dir).with_file_name("build-version");
    let version = match std::fs::read_to_string(&version_file) {
        Ok(v) => {
            // Only an existing file: a missing one would make Cargo rerun this every build.
            println!("cargo:rerun-if-changed={}", version_file.display());
            v.trim().to_owned()
        }
        Err(_) => "unknown".to_owned(),
    };
    println!("cargo:rustc-env=LIBTORCH_BUILD_VERSION={version}");
}
