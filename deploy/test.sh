#!/usr/bin/env bash
# The project's test command (README, CI): set up what a fresh machine needs, check formatting
# and lints (`cargo fmt --check`, `cargo clippy -D warnings`), then run every test of the
# workspace (unit, integration and doc tests, debug profile).
#
# Idempotent: a second run skips the set-up and recompiles only what changed.
# Extra arguments go to `cargo test`, e.g. `deploy/test.sh -- --nocapture`.
set -euo pipefail

die() {
  echo "test.sh: error: $*" >&2
  exit 1
}

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"

command -v cargo >/dev/null 2>&1 || die "cargo not found; install Rust (rustup, toolchain >= 1.89)"
command -v c++ >/dev/null 2>&1 || die "no C++ compiler (c++); torch-sys compiles its C++ glue, e.g. apt-get install g++"
cargo fmt --version >/dev/null 2>&1 || die "rustfmt not found; rustup component add rustfmt"
cargo clippy --version >/dev/null 2>&1 || die "clippy not found; rustup component add clippy"
command -v ldd >/dev/null 2>&1 || die "ldd not found (libc-bin); the linkage tests need it"

# libtorch for `server` (cached outside the checkout, .libtorch points at it).
deploy/setup-libtorch.sh

start=$SECONDS
# Style first (seconds), then lints as errors: a warning fails the test command.
cargo fmt --all --check || die "cargo fmt --all --check: run \`cargo fmt --all\`"
cargo clippy --workspace --all-targets -- -D warnings || die "cargo clippy found warnings (above)"
echo "test.sh: fmt and clippy passed in $((SECONDS - start)) s" >&2
start=$SECONDS
cargo test --workspace "$@"
echo "test.sh: cargo test --workspace passed in $((SECONDS - start)) s" >&2
