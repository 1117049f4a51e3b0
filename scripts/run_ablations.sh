#!/usr/bin/env bash
# Reproduces the paper's experiments (every figure of SPEC.md §5 and the beyond-the-paper runs),
# draws the figures beside the paper's curves and writes the claims report.
#
# Usage:
#   scripts/run_ablations.sh --quick  [--only FIGURE]...  train a reproduction from scratch (the README's main command)
#   scripts/run_ablations.sh --redraw                     redraw the committed runs' figures and report (seconds)
#   scripts/run_ablations.sh --verify [--only FIGURE]...  rerun the first evaluations of every committed run, compare exactly
#   scripts/run_ablations.sh --full   [--only FIGURE]...  the paper's settings (GPU-sized)
#   options: --jobs N (runs at a time; default 2, or $TOLD_JOBS)   --dry-run (list the runs)
#            --evals K (with --verify: evaluations compared a run; default 2)   --no-plots
#            --ray ADDRESS (run on a Ray cluster; `local` starts one)
#            --device cpu|cuda|auto (where the runs compute; default cpu, auto with --full: CUDA
#              when present; a spec's runs_per_gpu runs share a GPU, locally or as Ray's fractional GPUs)
#            --note TEXT (a sentence for the report about the machine, e.g. that it was shared)
#   FIGURE: 4a 4b 4c 4d 5 6 7 B, or a spec name (fig7, beyond_acrobot, ...; see benchmarks/).
#
# --quick: scripts/bootstrap.sh, then `told sweep --profile fresh`: each spec's [fresh] table (on
#   top of [quick]) trains one held-out seed (100), never seen by any tuning, from scratch into
#   runs/fresh/<spec>/ (not tracked by git), sized so that all of them take about 45 minutes on 2
#   cores (README: measured). Then runs/fresh/README.md: every fresh curve beside the committed
#   runs' band (runs/fresh/figures/<fig>_fresh.png), whether it lies within it, per figure, and
#   the claims report of the committed runs. A finished fresh run is reused; delete runs/fresh to
#   train again.
# --redraw: the figures (results/figures/<fig>.png) and the claims report (results/README.md) of
#   the committed runs (each spec's [quick] profile); trains nothing.
# --verify: `told sweep --verify --profile quick`: the first K evaluations of every committed run,
#   again with this build on one thread, compared exactly: reproduced, differs from step S, or
#   cannot be checked (why); results/verify/<spec>.json, then the report again (it shows them).
# --full: `told sweep --profile full` into results/full/<spec>/, results/full/README.md.
#   Runs already complete are reused, interrupted ones resume from their checkpoints.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"

usage() { sed -n '2,33p' "$0" | sed 's/^# \{0,1\}//'; }
die() { echo "run_ablations.sh: $*" >&2; exit 2; }
mode="" only=() jobs=${TOLD_JOBS:-2} dry=0 plots=1 ray=() note="" evals=2 device=""
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) mode=quick ;;
    --full) mode=full ;;
    --redraw) mode=redraw ;;
    --verify) mode=verify ;;
    --evals) [ $# -ge 2 ] || die "--evals needs a number"; evals=$2; shift ;;
    --only) [ $# -ge 2 ] || die "--only needs a figure (4a ... B, or a spec name)"; only+=("$2"); shift ;;
    --only=*) only+=("${1#--only=}") ;;
    --jobs) [ $# -ge 2 ] || die "--jobs needs a number"; jobs=$2; shift ;;
    --ray) [ $# -ge 2 ] || die "--ray needs an address (or local)"; ray=(--ray "$2"); shift ;;
    --device) [ $# -ge 2 ] || die "--device needs cpu, cuda or auto"; device=$2; shift ;;
    --device=*) device=${1#--device=} ;;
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
# The paper's settings are GPU-sized: --full takes CUDA when present unless told otherwise.
[ -n "$device" ] || { [ "$mode" = full ] && device=auto || device=cpu; }
case "$device" in cpu|cuda|auto) ;; *) die "--device must be cpu, cuda or auto, not '$device'" ;; esac
[ "$device" = cpu ] || [ "$mode" = quick ] || [ "$mode" = full ] || die "--device is for --quick and --full (--verify reruns on the CPU; --redraw trains nothing)"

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

[[ "$evals" =~ ^[1-9][0-9]*$ ]] || die "--evals must be a positive number, not '$evals'"
[ "$mode" = redraw ] && [ ${#only[@]} -gt 0 ] && die "--redraw draws every figure; drop --only"

start=$(date +%s)
if [ "$mode" = redraw ] && eval "$(scripts/bootstrap.sh --env)" 2>/dev/null && command -v told >/dev/null; then
  :  # set up already: a redraw only reads
else
  bash scripts/bootstrap.sh
  eval "$(scripts/bootstrap.sh --env)"
fi
setup_s=$(( $(date +%s) - start ))

case "$mode" in
  quick) profile=fresh figures=runs/fresh/figures report=runs/fresh/README.md ;;
  redraw|verify) profile=quick figures=results/figures report=results/README.md ;;
  full) profile=full figures=results/full/figures report=results/full/README.md ;;
esac
failed=0
train_start=$(date +%s)

if [ "$mode" = quick ] && [ ${#only[@]} -eq 0 ] && [ "$dry" = 0 ]; then
  # The random-policy baseline, the floor every curve is read against (committed; complete runs
  # are skipped, so this trains only what a checkout lacks).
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

case "$mode" in
  quick|full)
    echo "==> told sweep --profile $profile: ${specs[*]}"
    sweep_args=(--profile "$profile" --jobs "$jobs" --device "$device" "${ray[@]}")
    [ "$dry" = 1 ] && sweep_args+=(--dry-run)
    told sweep "${specs[@]}" "${sweep_args[@]}" || failed=1
    [ "$dry" = 1 ] && exit $failed ;;
  verify)
    [ "$dry" = 1 ] && die "--verify has no --dry-run: told sweep --profile quick --dry-run lists the committed runs"
    echo "==> told sweep --verify --profile quick --evals $evals: ${specs[*]}"
    told sweep --verify "${specs[@]}" --profile quick --evals "$evals" --jobs "$jobs" || failed=1 ;;
esac
train_s=$(( $(date +%s) - train_start ))

if [ "$plots" = 1 ]; then
  report_start=$(date +%s)
  # What the report says about how it was made: appended below the figures.
  extra=$(mktemp)
  {
    echo
    echo "## How these results were made"
    echo
    echo "\`scripts/run_ablations.sh --$mode${only[*]:+ --only ${only[*]}}\` on $(nproc) cores ($(uname -m)), $jobs runs at a time,"
    echo "finished $(date -u '+%Y-%m-%d %H:%M UTC') at revision $(git rev-parse --short HEAD 2>/dev/null || echo unknown): setup $setup_s s,"
    case "$mode" in
      quick) echo "training $train_s s (fresh runs already complete are reused, not rerun: see \`scripts/run_ablations.sh --help\`)." ;;
      verify) echo "verification $train_s s." ;;
      *) echo "runs $train_s s (runs already complete are reused, not rerun)." ;;
    esac
    echo "Each run's own \`run.json\` records its command, build, machine, and start and end time."
    [ -z "$note" ] || { echo; echo "$note"; }
    if [ "$profile" = quick ]; then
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
      echo "| \`verify/\` | \`told sweep --verify\`'s verdicts per spec: does the build named there reproduce each run's first evaluations |"
      echo "| \`quick/\` | the committed runs of the [quick] profiles that no other folder holds, and the random-policy baseline on every task (\`quick/baseline.md\`, the floor every curve is read against) |"
      for d in results/*/; do
        d=${d%/}; n=${d#results/}
        case "$n" in figures|quick|full|verify) continue ;; esac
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
  plot_args=(--profile "$profile" --figures "$figures" --report "$report" --append "$extra")
  # --quick: the committed runs' report with every fresh curve beside their band.
  [ "$mode" = quick ] && plot_args=(--profile quick --fresh --figures "$figures" --report "$report" --append "$extra")
  python -m told_harness.plots "${all_specs[@]}" "${plot_args[@]}" || failed=1
  rm -f "$extra"
  echo "==> report: $(( $(date +%s) - report_start )) s"
fi
case "$mode" in quick) phase=", training $train_s s" ;; verify) phase=", verification $train_s s" ;; full) phase=", runs $train_s s" ;; *) phase="" ;; esac
echo "==> run_ablations.sh --$mode: $(( $(date +%s) - start )) s (setup $setup_s s$phase); figures in $figures/, report $report"
[ "$failed" = 0 ] || { echo "run_ablations.sh: some runs failed (see above; each run's sweep.log says why)" >&2; exit 1; }
