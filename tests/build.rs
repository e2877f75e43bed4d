//! Gives the integration test binary libtorch's folder as an rpath, as `server/build.rs` does
//! for the server's own targets: the binary links the learner (the learning regression
//! check), and `rustc-link-arg` of a dependency does not reach it.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    if let Ok(lib_dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib_dir}");
    }
}
