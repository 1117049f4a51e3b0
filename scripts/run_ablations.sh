#!/usr/bin/env bash
# Reproduces the paper's experiments and writes their results under results/.
#
# Usage:
#   scripts/run_ablations.sh --quick     CPU-sized: fewer steps and seeds (the README's main command)
#   scripts/run_ablations.sh --help
#
# What runs today: the random-policy baseline on every task of SPEC.md §1 (the floor every
# learning curve is read against), 3 seeds each, written in the result format
# (results/quick/random/<task>/seed_<N>/{run.json,eval.csv,train.jsonl}) and summarised in
# results/quick/baseline.md. Runs already complete are skipped; runs go two at a time.
# Calls scripts/bootstrap.sh first.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"

usage() { sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//'; }
mode=""
for arg in "$@"; do
  case "$arg" in
    --quick) mode=quick ;;
    -h|--help) usage; exit 0 ;;
    *) echo "run_ablations.sh: unknown argument '$arg' (see --help)" >&2; exit 2 ;;
  esac
done
[ -n "$mode" ] || { usage >&2; exit 2; }

bash scripts/bootstrap.sh
eval "$(scripts/bootstrap.sh --env)"

tasks=(CartPole-v0 CartPole-v1 Pendulum-v1 Acrobot-v1 MountainCar-v0 MountainCarContinuous-v0
       BipedalWalker-v3 LunarLander-v3 LunarLanderContinuous-v3 dmc:dog-run)
seeds=(0 1 2)
steps=2000
eval_every=1000
out_root="results/$mode/random"
jobs=${TOLD_JOBS:-2}

start=$(date +%s)
list=$(mktemp)
trap 'rm -f "$list"' EXIT
for task in "${tasks[@]}"; do
  for seed in "${seeds[@]}"; do
    dir="$out_root/${task//:/_}/seed_$seed"
    if [ -f "$dir/run.json" ] && grep -q '"status": "complete"' "$dir/run.json"; then
      continue
    fi
    rm -rf "$dir"
    printf '%s\t%s\t%s\n' "$task" "$seed" "$dir" >>"$list"
  done
done
n=$(wc -l <"$list")
echo "==> $n runs to do ($(( ${#tasks[@]} * ${#seeds[@]} - n )) already complete), $jobs at a time"
# One process per run; a failed run is reported and the others go on.
failed=0
tr '\t' ' ' <"$list" | xargs -P "$jobs" -L 1 sh -c \
  'told train --algo random --env "$0" --seed "$1" --steps '"$steps"' --eval-every '"$eval_every"' --eval-episodes 10 --out "$2" --quiet' \
  || failed=1

python scripts/summarize_baseline.py "$out_root" >"results/$mode/baseline.md"
echo "==> wrote results/$mode/baseline.md ($(( $(date +%s) - start )) s)"
cat "results/$mode/baseline.md"
[ "$failed" = 0 ] || { echo "run_ablations.sh: some runs failed (see above)" >&2; exit 1; }
