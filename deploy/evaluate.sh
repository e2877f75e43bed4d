#!/usr/bin/env bash
# The paper's evaluation (Section VI) of trained actors and the mission planner, through the
# deployed flight path: `onboard fly --json` (mean action, final curriculum values, full
# 800-step episodes) on the held-out test set, the ablation set, the energy-budget sweep and
# the sensing-channel sweep, then `server report` for the tables and pictures.
#
#   deploy/evaluate.sh [--quick] [--out DIR] LABEL=RUN_DIR_OR_ACTOR ...
#
#   LABEL      the row's name; seeds of one learner as NAME-s1, NAME-s2, … (one row, mean and
#              minimum over them). Names the report knows the paper's figures for: cg-sac,
#              td3, ddpg, ppo, sac, no_nav, no_rate, no_sens, no_ee.
#   RUN_DIR    a `deploy/run.sh` run folder (its actor.safetensors, and its metrics.jsonl,
#              server.txt and source.txt for the training curves and the budget table), or
#              an actor file (.safetensors) alone.
#   --quick    100 test scenarios and 20 per sweep point instead of 2000 and 100
#   --test-scenarios N, --sweep-scenarios M   any other size (the integration test's tiny run)
#   --out DIR  default results/eval-<time>[-quick]
#
# The mission planner is always flown too (hover 0, 2, 4, …, 16, 20, 25, 30 steps: the
# EE–steps frontier, the list of deploy/run.sh). Does its own set-up (libtorch, release
# build); idempotent. With UAV_ISAC_BIN_DIR set it uses the `onboard` and `server` binaries
# there and builds nothing.
set -euo pipefail

die() {
  echo "evaluate.sh: error: $*" >&2
  exit 1
}

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
quick=
out=
test_n=2000
sweep_n=100
policies=()
while [ $# -gt 0 ]; do
  case "$1" in
    --quick)
      quick=1
      shift
      ;;
    --out)
      [ $# -ge 2 ] || die "--out needs a folder"
      out=$2
      shift 2
      ;;
    --test-scenarios | --sweep-scenarios)
      [ $# -ge 2 ] && [[ "$2" =~ ^[1-9][0-9]*$ ]] || die "$1 needs a positive number"
      [ "$1" = --test-scenarios ] && test_n=$2 || sweep_n=$2
      shift 2
      ;;
    -*) die "unknown option $1 (known: --quick, --test-scenarios N, --sweep-scenarios M, --out DIR)" ;;
    *=*)
      policies+=("$1")
      shift
      ;;
    *) die "'$1' is not LABEL=RUN_DIR_OR_ACTOR" ;;
  esac
done

if [ -n "$quick" ]; then
  test_n=100
  sweep_n=20
fi
[ "$test_n" -le 2000 ] || die "--test-scenarios: the test set holds 2000 scenarios"
[ "$sweep_n" -le 100 ] || die "--sweep-scenarios: the ablation set holds 100 scenarios"
[ ${#policies[@]} -gt 0 ] || echo "evaluate.sh: no LABEL=RUN_DIR given: the planner alone" >&2
out=${out:-results/eval-$(date +%Y%m%d-%H%M%S)${quick:+-quick}}

# Check every argument before anything runs.
declare -A seen=()
for p in "${policies[@]}"; do
  label=${p%%=*}
  path=${p#*=}
  [[ "$label" =~ ^[A-Za-z0-9_.-]+$ ]] || die "label '$label' may hold only letters, digits, '_', '.', '-'"
  [[ "$label" == planner-* ]] && die "label '$label': planner-* names the planner's own rows"
  [ -z "${seen[$label]:-}" ] || die "label '$label' given twice"
  seen[$label]=1
  if [ -d "$path" ]; then
    [ -f "$path/actor.safetensors" ] || die "$path has no actor.safetensors (is it a run folder?)"
  else
    [ -f "$path" ] || die "no run folder or actor file '$path' (for $label)"
  fi
done

if [ -n "${UAV_ISAC_BIN_DIR:-}" ]; then
  bin=$UAV_ISAC_BIN_DIR
else
  deploy/setup-libtorch.sh
  cargo build --release -p server -p onboard --bins
  bin=target/release
fi
fly=$bin/onboard
mkdir -p "$out"
eval_commit=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)
[ -z "$(git status --porcelain 2>/dev/null)" ] || eval_commit="$eval_commit+dirty"

# Flights of one policy into $1 (every flight set the report reads); the rest: the policy's
# `onboard fly` arguments.
flights() {
  local dir=$1
  shift
  mkdir -p "$dir"
  "$fly" fly "$@" --scenarios "$test_n" --json --step-speeds >"$dir/test.jsonl"
  "$fly" fly "$@" --set ablation --scenarios "$sweep_n" --json >"$dir/ablation.jsonl"
  for pct in 100 85 71 56; do
    "$fly" fly "$@" --set ablation --scenarios "$sweep_n" --enforce-energy \
      --e-max-j $((212000 * pct / 100)) --json >"$dir/energy-$pct.jsonl"
  done
  for scale in 0.3 0.5 1.0 2.0 3.0; do
    "$fly" fly "$@" --set ablation --scenarios "$sweep_n" --sensing-scale "$scale" \
      --json >"$dir/sensing-$scale.jsonl"
  done
}

for p in "${policies[@]}"; do
  label=${p%%=*}
  path=${p#*=}
  dir=$out/$label
  mkdir -p "$dir"
  if [ -d "$path" ]; then
    actor=$path/actor.safetensors
    for f in metrics.jsonl server.txt; do
      [ -f "$path/$f" ] && cp "$path/$f" "$dir/$f"
    done
    if [ -f "$path/source.txt" ]; then
      cp "$path/source.txt" "$dir/source.txt"
    else
      # Runs from before run.sh wrote source.txt: what their folder name says.
      base=$(basename "$path")
      [[ "$base" =~ ^(.*)-[0-9]{8}-[0-9]{6}$ ]] && base=${BASH_REMATCH[1]}
      seed=-
      [[ "$base" =~ -s([0-9]+)$ ]] && seed=${BASH_REMATCH[1]}
      printf 'run=%s\nprofile=%s\nseed=%s\n' "$path" "${base%-s[0-9]*}" "$seed" >"$dir/source.txt"
    fi
  else
    actor=$path
    printf 'run=%s\n' "$path" >"$dir/source.txt"
  fi
  printf 'eval_commit=%s\n' "$eval_commit" >>"$dir/source.txt"
  echo "== $label: $actor =="
  flights "$dir" --weights "$actor"
done
for hover in 0 2 4 6 8 10 12 14 16 20 25 30; do
  echo "== planner, hover $hover =="
  mkdir -p "$out/planner-hover$hover"
  "$fly" fly --policy planner --hover "$hover" --scenarios "$test_n" --json --step-speeds \
    >"$out/planner-hover$hover/test.jsonl"
done

# The command that regenerates this report, with the sizes it ran at.
if [ -n "$quick" ] && [ "$test_n" = 100 ] && [ "$sweep_n" = 20 ]; then
  sizes=" --quick"
elif [ "$test_n" = 2000 ] && [ "$sweep_n" = 100 ]; then
  sizes=
else
  sizes=" --test-scenarios $test_n --sweep-scenarios $sweep_n"
fi
"$bin/server" report --eval "$out" \
  --regenerate "deploy/evaluate.sh$sizes --out $out ${policies[*]}" | tee "$out/report.txt"
echo "evaluation: $out"
