#!/usr/bin/env bash
# The main job: train CG-SAC with `server` and `onboard` as two real processes over iceoryx2
# shared memory, then fly the untrained and the trained actor on held-out test scenarios and
# print their tables side by side.
#
#   deploy/run.sh [PROFILE]     PROFILE: default (about 15 min), paper, smoke, or a TOML path
#
# Does its own set-up (libtorch, release build); idempotent. Results go to
# results/runs/<profile>-<time>/ (metrics.jsonl, checkpoint/, actor.safetensors, eval-*.jsonl).
set -euo pipefail

die() {
  echo "run.sh: error: $*" >&2
  exit 1
}

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
profile=${1:-default}
case "$profile" in
  */* | *.toml) profile_file=$profile ;;
  *) profile_file=deploy/profiles/$profile.toml ;;
esac
[ -f "$profile_file" ] || die "no profile $profile_file (known: $(ls deploy/profiles | sed 's/\.toml//' | tr '\n' ' '))"
name=$(basename "$profile_file" .toml)

deploy/setup-libtorch.sh
cargo build --release -p server -p onboard --bins

eval_n=$(sed -n 's/^eval_scenarios *= *\([0-9]*\).*/\1/p' "$profile_file" | head -n 1)
eval_n=${eval_n:-200}
# The actor flies the world it was trained in (its observation and action frame).
preset=$(sed -n 's/^preset *= *"\([a-z_]*\)".*/\1/p' "$profile_file" | head -n 1)
preset=${preset:-paper}
out=results/runs/$name-$(date +%Y%m%d-%H%M%S)
mkdir -p "$out"
fleet=main-$$-$RANDOM

# The onboard daemon paces itself (400 control steps per simulated second of wall time) so
# the learner's flow control, not the receive buffer, sets the pace.
target/release/onboard train --fleet "$fleet" --realtime --speedup 400 >"$out/onboard.txt" 2>"$out/onboard.log" &
onboard_pid=$!
cleanup() { kill -TERM "$onboard_pid" 2>/dev/null || true; }
trap cleanup EXIT

target/release/server train --fleet "$fleet" --profile "$profile_file" --out "$out" | tee "$out/server.txt"
kill -TERM "$onboard_pid"
wait "$onboard_pid" || die "onboard daemon failed (see $out/onboard.log)"
trap - EXIT

echo
echo "== onboard daemon during training =="
head -n 2 "$out/onboard.txt"
for actor in initial trained; do
  file=$out/actor.safetensors
  [ "$actor" = initial ] && file=$out/actor-initial.safetensors
  echo
  echo "== $actor actor on $eval_n held-out test scenarios ($preset preset) =="
  target/release/onboard fly --weights "$file" --preset "$preset" --scenarios "$eval_n" --json >"$out/eval-$actor.jsonl"
  target/release/onboard fly --weights "$file" --preset "$preset" --scenarios "$eval_n"
done
echo
echo "results: $out"
