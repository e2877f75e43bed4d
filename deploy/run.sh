#!/usr/bin/env bash
# The main job: train CG-SAC with `server` and `onboard` as two real processes over iceoryx2
# shared memory, then fly the untrained and the trained actor on held-out test scenarios and
# print their tables side by side.
#
#   deploy/run.sh [PROFILE] [--seed N | --seeds K] [--set section.key=value ...]
#
#   PROFILE    default (about 15 min), reference, paper, smoke, another deploy/profiles/ NAME,
#              or a TOML path
#   --seed N   learner and exploration seed N (default: the profile's learner seed)
#   --seeds K  K runs with seeds 1..K one after the other, then a table of all K and their
#              mean and minimum (`seeds: …` lines)
#   --set L    override one profile key (repeatable), as `server train --set` reads it
#
# Does its own set-up (libtorch, release build); idempotent. Results go to
# results/runs/<profile>-s<seed>-<time>/ (metrics.jsonl, validation.jsonl, checkpoint/,
# actor.safetensors = the best validated actor, actor-last.safetensors, eval-*.jsonl,
# planner-hover*.jsonl = the planner's hover-only line on the same scenarios,
# planner-grid.jsonl = the planner over every knob there (the envelope), ee-plane.png,
# source.txt = profile, seed, commit and machine for deploy/evaluate.sh's report).
# UAV_ISAC_ONBOARD_ARGS adds flags to `onboard train` (e.g. "--realtime --speedup 400").
set -euo pipefail

die() {
  echo "run.sh: error: $*" >&2
  exit 1
}

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
profile=default
seed=
seeds=
sets=()
while [ $# -gt 0 ]; do
  case "$1" in
    --seed)
      [ $# -ge 2 ] || die "--seed needs a number"
      seed=$2
      shift 2
      ;;
    --seeds)
      [ $# -ge 2 ] || die "--seeds needs a number"
      seeds=$2
      shift 2
      ;;
    --set)
      [ $# -ge 2 ] || die "--set needs section.key=value"
      sets+=("$2")
      shift 2
      ;;
    -*) die "unknown option $1 (known: --seed N, --seeds K, --set KEY=VALUE)" ;;
    *)
      profile=$1
      shift
      ;;
  esac
done
[ -z "$seed" ] || [[ "$seed" =~ ^[0-9]+$ ]] || die "--seed must be a non-negative integer, got '$seed'"
[ -z "$seeds" ] || [[ "$seeds" =~ ^[1-9][0-9]*$ ]] || die "--seeds must be a positive integer, got '$seeds'"
[ -z "$seed" ] || [ -z "$seeds" ] || die "give --seed or --seeds, not both"
name=$(basename "$profile" .toml)

deploy/setup-libtorch.sh
cargo build --release -p server -p onboard --bins

set_args=()
for line in "${sets[@]}"; do set_args+=(--set "$line"); done
# The resolved profile answers (its `extends` chain and the --set lines); a bad profile or
# --set line stops the job here, before anything runs.
config() { target/release/server config --profile "$profile" "${set_args[@]}" "$@"; }
config >/dev/null || die "profile $profile does not resolve (see above)"
eval_n=$(config --get run.eval_scenarios)
# The actor flies the world it was trained in (its observation and action frame).
preset=$(config --get run.preset)

# The mission planner's hover settings whose points make the EE–steps frontier (the list
# `server` validates against, frontier::PLANNER_HOVER_STEPS: dense where learners fly).
planner_hovers="0 2 4 6 8 10 12 14 16 20 25 30"

# One training run and its evaluation flights; prints the run folder last.
one_run() {
  local seed=$1 out fleet onboard_pid
  local seed_args=()
  local tag=
  if [ -n "$seed" ]; then
    seed_args=(--seed "$seed")
    tag=-s$seed
  fi
  out=results/runs/$name$tag-$(date +%Y%m%d-%H%M%S)
  mkdir -p "$out"
  # Where the run came from, for the evaluation report's budget table (deploy/evaluate.sh).
  local commit
  commit=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)
  [ -z "$(git status --porcelain 2>/dev/null)" ] || commit="$commit+dirty"
  printf 'run=%s\nprofile=%s\nseed=%s\ncommit=%s\nmachine=%s cores, %s\ndate=%s\n' \
    "$out" "$name" "${seed:-profile}" "$commit" "$(nproc)" "$(uname -m)" \
    "$(date -u +%Y-%m-%dT%H:%M:%SZ)" >"$out/source.txt"
  for line in "${sets[@]}"; do printf 'set=%s\n' "$line" >>"$out/source.txt"; done
  fleet=main-$$-$RANDOM

  # The onboard daemon runs free: the learner's flow control (its update-to-data ratio) and
  # the link's send window hold it, so it produces data as fast as the learner uses it.
  # shellcheck disable=SC2086
  target/release/onboard train --fleet "$fleet" "${seed_args[@]}" ${UAV_ISAC_ONBOARD_ARGS:-} \
    >"$out/onboard.txt" 2>"$out/onboard.log" &
  onboard_pid=$!
  trap 'kill -TERM '"$onboard_pid"' 2>/dev/null || true' EXIT

  target/release/server train --fleet "$fleet" --profile "$profile" "${set_args[@]}" --out "$out" "${seed_args[@]}" |
    tee "$out/server.txt"
  kill -TERM "$onboard_pid"
  wait "$onboard_pid" || die "onboard daemon failed (see $out/onboard.log)"
  trap - EXIT

  target/release/server curves --run "$out" || echo "run.sh: warning: no curves for $out (see above)" >&2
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
  # The planner frontier on the same scenarios: EE means something only beside steps.
  for hover in $planner_hovers; do
    target/release/onboard fly --policy planner --hover "$hover" --preset "$preset" \
      --scenarios "$eval_n" --json >"$out/planner-hover$hover.jsonl"
  done
  # The yardstick: the planner at all 192 settings of its knobs on the same scenarios;
  # `server frontier` measures the actor against their upper envelope.
  target/release/onboard fly --policy planner --planner-grid --preset "$preset" \
    --scenarios "$eval_n" --json >"$out/planner-grid.jsonl"
  echo
  echo "== trained actor against the planner frontier (EE and steps on completed missions) =="
  target/release/server frontier --run "$out" ||
    echo "run.sh: warning: no frontier comparison for $out (see above)" >&2
  echo
  echo "results: $out"
  [ -f "$out/curves.png" ] && echo "curves: $out/curves.png"
  runs+=("$out")
}

runs=()
if [ -n "$seeds" ]; then
  for s in $(seq 1 "$seeds"); do
    echo "== seed $s of $seeds =="
    one_run "$s"
  done
  echo
  echo "== $name: $seeds seeds, trained actor on $eval_n held-out test scenarios =="
  target/release/server seeds "${runs[@]/#/--run=}"
  echo
  echo "== $name: $seeds seeds against the planner frontier =="
  run_args=()
  for r in "${runs[@]}"; do run_args+=(--run "$r"); done
  target/release/server frontier "${run_args[@]}" --out "results/runs/$name-seeds-$(date +%Y%m%d-%H%M%S)-ee-plane.png" ||
    echo "run.sh: warning: no frontier comparison (see above)" >&2
else
  one_run "$seed"
fi
