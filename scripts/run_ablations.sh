#!/usr/bin/env bash
# Reruns the paper's experiments (every figure of SPEC.md §5 and the beyond-the-paper runs), then
# draws the figures beside the paper's curves and writes the claims report.
#
# Usage:
#   scripts/run_ablations.sh --quick [--only FIGURE]...   CPU-sized (the README's main command)
#   scripts/run_ablations.sh --full  [--only FIGURE]...   the paper's settings (GPU-sized)
#   options: --jobs N (runs at a time; default 2, or $TOLD_JOBS)   --dry-run (list the runs)
#            --ray ADDRESS (run on a Ray cluster; `local` starts one)   --no-plots
#            --note TEXT (a sentence for the report about the machine, e.g. that it was shared)
#   FIGURE: 4a 4b 4c 4d 5 6 7 B, or a spec name (fig7, beyond_acrobot, ...; see benchmarks/).
#
# Steps: scripts/bootstrap.sh; with --quick, the random-policy baseline on every task
# (results/quick/random, summarised in results/quick/baseline.md); `told sweep --profile quick|full`
# over benchmarks/fig*.toml and benchmarks/beyond_*.toml (each spec's [quick] table says how it
# differs from the paper); `python -m told_harness.plots` for the figures and the report.
#
# Runs already complete are REUSED, never rerun: a run folder whose run.json is complete and
# matches the spec (algorithm, task, seed, steps, every config key) is skipped, and an interrupted
# one resumes from its checkpoint. --quick therefore reuses the runs committed under results/
# that the [quick] profiles point at (fig4a and fig5: results/tdmpc2_pendulum; fig6:
# results/told_cartpole_v0; fig7: results/told_zero_cartpole_v0; figB: results/told_zero_cartpole_v1) and runs the rest into
# results/quick/<spec>/. To rerun a run, delete its folder; a folder holding a different run
# stops the sweep with its name and the difference.
#
# Writes: --quick: results/figures/<fig>.png and results/README.md; --full: results/full/figures/
# and results/full/README.md. The figures and the report always cover every spec (a spec
# without runs is reported "not run"); --only limits what runs.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"

usage() { sed -n '2,28p' "$0" | sed 's/^# \{0,1\}//'; }
die() { echo "run_ablations.sh: $*" >&2; exit 2; }
mode="" only=() jobs=${TOLD_JOBS:-2} dry=0 plots=1 ray=() note=""
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) mode=quick ;;
    --full) mode=full ;;
    --only) [ $# -ge 2 ] || die "--only needs a figure (4a ... B, or a spec name)"; only+=("$2"); shift ;;
    --only=*) only+=("${1#--only=}") ;;
    --jobs) [ $# -ge 2 ] || die "--jobs needs a number"; jobs=$2; shift ;;
    --ray) [ $# -ge 2 ] || die "--ray needs an address (or local)"; ray=(--ray "$2"); shift ;;
    --dry-run) dry=1 ;;
    --note) [ $# -ge 2 ] || die "--note needs a sentence"; note=$2; shift ;;
    --no-plots) plots=0 ;;
    -h|--help) usage; exit 0 ;;
    *) die "unknown argument '$1' (see --help)" ;;
  esac
  shift
done
[ -n "$mode" ] || { usage >&2; exit 2; }
[[ "$jobs" =~ ^[1-9][0-9]*$ ]] || die "--jobs must be a positive number, not '$jobs'"

all_specs=(benchmarks/fig*.toml benchmarks/beyond_*.toml)
# The specs to run: all, or those --only names (a figure id as in SPEC §5, or a spec name).
specs=()
if [ ${#only[@]} -eq 0 ]; then
  specs=("${all_specs[@]}")
else
  for o in "${only[@]}"; do
    found=""
    for f in "${all_specs[@]}"; do
      name=$(basename "$f" .toml)
      if [ "$name" = "$o" ] || [ "$name" = "fig$o" ] || [ "$name" = "fig${o^^}" ] || [ "$name" = "fig${o,,}" ]; then
        found=$f
      fi
    done
    [ -n "$found" ] || die "no experiment spec for '$o'; the figures are 4a 4b 4c 4d 5 6 7 B, the specs: $(for f in "${all_specs[@]}"; do printf '%s ' "$(basename "$f" .toml)"; done)"
    specs+=("$found")
  done
fi

bash scripts/bootstrap.sh
eval "$(scripts/bootstrap.sh --env)"

if [ "$mode" = quick ]; then
  figures=results/figures report=results/README.md
else
  figures=results/full/figures report=results/full/README.md
fi
start=$(date +%s)
failed=0

if [ "$mode" = quick ] && [ ${#only[@]} -eq 0 ] && [ "$dry" = 0 ]; then
  # The random-policy baseline, the floor every curve is read against (complete runs are skipped).
  tasks=(CartPole-v0 CartPole-v1 Pendulum-v1 Acrobot-v1 MountainCar-v0 MountainCarContinuous-v0
         BipedalWalker-v3 LunarLander-v3 LunarLanderContinuous-v3 dmc:dog-run)
  list=$(mktemp)
  trap 'rm -f "$list"' EXIT
  for task in "${tasks[@]}"; do
    for seed in 0 1 2; do
      dir="results/quick/random/${task//:/_}/seed_$seed"
      if [ -f "$dir/run.json" ] && grep -q '"status": "complete"' "$dir/run.json"; then continue; fi
      rm -rf "$dir"
      printf '%s %s %s\n' "$task" "$seed" "$dir" >>"$list"
    done
  done
  echo "==> random baseline: $(wc -l <"$list") of $(( ${#tasks[@]} * 3 )) runs to do"
  xargs -r -P "$jobs" -L 1 sh -c \
    'told train --algo random --env "$0" --seed "$1" --steps 2000 --eval-every 1000 --eval-episodes 10 --out "$2" --quiet' \
    <"$list" || failed=1
  python scripts/summarize_baseline.py results/quick/random >results/quick/baseline.md
fi

echo "==> told sweep --profile $mode: ${specs[*]}"
sweep_args=(--profile "$mode" --jobs "$jobs" "${ray[@]}")
[ "$dry" = 1 ] && sweep_args+=(--dry-run)
told sweep "${specs[@]}" "${sweep_args[@]}" || failed=1
[ "$dry" = 1 ] && exit $failed
secs=$(( $(date +%s) - start ))

if [ "$plots" = 1 ]; then
  # What the report says about how it was made: appended below the figures.
  extra=$(mktemp)
  {
    echo
    echo "## How these results were made"
    echo
    echo "\`scripts/run_ablations.sh --$mode${only[*]:+ --only ${only[*]}}\` on $(nproc) cores ($(uname -m)), $jobs runs at a time;"
    echo "this invocation took $(( secs / 60 )) min $(( secs % 60 )) s of wall time (runs already complete are reused, not rerun:"
    echo "see \`scripts/run_ablations.sh --help\`), finished $(date -u '+%Y-%m-%d %H:%M UTC') at revision $(git rev-parse --short HEAD 2>/dev/null || echo unknown)."
    echo "Each run's own \`run.json\` records its command, machine, and start and end time."
    [ -z "$note" ] || { echo; echo "$note"; }
    if [ "$mode" = quick ]; then
      echo
      echo "## Other folders of results/"
      echo
      echo "Every run folder holds \`run.json\` (resolved config, git revision, seed, machine, start and end"
      echo "time, status, peak memory), \`eval.csv\` (\`step,reward,seed,...\`) and \`train.jsonl\`; checkpoints are"
      echo "not committed. \`scripts/to_rrd.py FOLDER --out FILE.rrd\` turns any of them into a rerun recording."
      echo
      echo "| folder | what |"
      echo "|---|---|"
      echo "| \`figures/\` | the figures above |"
      echo "| \`quick/\` | the runs of the [quick] profiles that no committed folder holds, and the random-policy baseline on every task (\`quick/baseline.md\`, the floor every curve is read against) |"
      for d in results/*/; do
        d=${d%/}; n=${d#results/}
        case "$n" in figures|quick|full) continue ;; esac
        if [ -f "$d/README.md" ]; then
          echo "| \`$n/\` | $(grep -m1 '^# ' "$d/README.md" | sed 's/^# //'); see its README.md |"
        elif [ "$n" = bench ]; then
          echo "| \`bench/\` | speed: envs (native vs gymnasium), TD-MPC2 updates and actions per preset, threads, TOLD-ZERO search (see the repository README) |"
        else
          echo "| \`$n/\` | runs in the result format |"
        fi
      done
    fi
  } >"$extra"
  python -m told_harness.plots "${all_specs[@]}" --profile "$mode" --figures "$figures" --report "$report" --append "$extra" || failed=1
  rm -f "$extra"
fi
echo "==> run_ablations.sh --$mode: $(( $(date +%s) - start )) s; figures in $figures/, report $report"
[ "$failed" = 0 ] || { echo "run_ablations.sh: some runs failed (see above; each run's sweep.log says why)" >&2; exit 1; }
