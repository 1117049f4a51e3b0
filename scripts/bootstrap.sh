#!/usr/bin/env bash
# Sets up everything told needs, idempotently:
#   1. a Python 3.11 virtual environment with the pinned packages of scripts/requirements.txt
#      (every transitive version fixed by scripts/constraints.txt);
#   2. the release build of the `told` binary (tch on the libtorch inside that environment's torch);
#   3. the extension module lightzero_adapter._native, installed (editable) into that environment;
#   4. with --lightzero, a second environment for LightZero 0.2.0 and DI-engine 0.5.3, which pin
#      gymnasium 0.28 and numpy<2 (scripts/requirements-lightzero*.txt, resolved set in
#      constraints-lightzero.txt), with the same torch and the same build of lightzero_adapter.
#
# The environment and the cargo target directories live outside the checkout, under
# $TOLD_CACHE (default ~/.cache/told), keyed by what they depend on, so a second run takes seconds
# and several checkouts share one build.
#
# Usage:
#   scripts/bootstrap.sh              set up (or check) everything
#   scripts/bootstrap.sh --env        print the shell exports for the environment, build nothing:
#                                       eval "$(scripts/bootstrap.sh --env)"
#   scripts/bootstrap.sh --lightzero  also set up (or check) the LightZero environment
#   scripts/bootstrap.sh --env --lightzero   the exports for the LightZero environment
#   scripts/bootstrap.sh --help
set -euo pipefail

usage() { sed -n '2,23p' "$0" | sed 's/^# \{0,1\}//'; }

mode=setup
lightzero=0
for arg in "$@"; do
  case "$arg" in
    --env) mode=env ;;
    --lightzero) lightzero=1 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "bootstrap.sh: unknown argument '$arg' (see --help)" >&2; exit 2 ;;
  esac
done

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cache=${TOLD_CACHE:-$HOME/.cache/told}

step=""
fail() { echo "bootstrap.sh: FAILED at step: $step${1:+ ($1)}" >&2; step=""; exit 1; }
trap 'rc=$?; [ $rc -eq 0 ] || [ -z "$step" ] || echo "bootstrap.sh: FAILED at step: $step (exit $rc)" >&2' EXIT
say() { [ "$mode" = env ] || echo "==> $*" >&2; }

step="find Python 3.11"
py=""
for cand in "${TOLD_PYTHON:-}" python3.11 python3; do
  [ -n "$cand" ] || continue
  if command -v "$cand" >/dev/null 2>&1 && "$cand" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
    py=$(command -v "$cand"); break
  fi
done
[ -n "$py" ] || fail "no python3.11 on PATH; install Python 3.11 or set TOLD_PYTHON"

venv_key=$( { "$py" -VV; cat "$root/scripts/requirements.txt" "$root/scripts/constraints.txt"; } | sha256sum | cut -c1-12)
venv="$cache/venv-$venv_key"
# The Rust builds depend on the toolchain and on libtorch (the torch pin), not on the other packages.
rust_key=$( { rustc -vV 2>/dev/null || echo no-rustc; grep -E '^torch==' "$root/scripts/requirements.txt"; } | sha256sum | cut -c1-12)
test_key=$(sha256sum "$root/scripts/requirements-test.txt" | cut -c1-12)
target="$cache/target-$rust_key"
target_py="$cache/target-py-$rust_key"

# --lightzero: the LightZero environment, keyed by its requirements (set up at the end).
lz_key=$( { "$py" -VV; cat "$root/scripts/requirements-lightzero.txt" "$root/scripts/requirements-lightzero-nodeps.txt" \
  "$root/scripts/constraints-lightzero.txt"; } | sha256sum | cut -c1-12)
venv_lz="$cache/venv-lz-$lz_key"

# print_env [VENV]: the exports for VENV (default the main environment; the builds below always run
# in the main one: pyo3 keys its build on VIRTUAL_ENV, so build from the main environment's shell).
print_env() {
  local shown=${1:-$venv}
  cat <<EOF
export VIRTUAL_ENV="$shown"
export PATH="$target/release:$shown/bin:\$PATH"
export CARGO_TARGET_DIR="$target"
export LIBTORCH_USE_PYTORCH=1
export TOLD_VENV="$venv"
export TOLD_BIN="$target/release/told"
export OMP_WAIT_POLICY=PASSIVE
EOF
}

if [ "$mode" = env ]; then
  [ -f "$venv/.complete" ] || { echo "bootstrap.sh --env: the environment $venv is not built yet; run scripts/bootstrap.sh first" >&2; exit 1; }
  if [ "$lightzero" = 1 ] && [ ! -f "$venv_lz/.complete" ]; then
    echo "bootstrap.sh --env --lightzero: the environment $venv_lz is not built yet; run scripts/bootstrap.sh --lightzero first" >&2; exit 1
  fi
  if [ "$lightzero" = 1 ]; then print_env "$venv_lz"; else print_env; fi
  exit 0
fi

mkdir -p "$cache"

step="create the virtual environment $venv"
if [ ! -f "$venv/.complete" ]; then
  say "creating $venv (first run: downloads ~6 GB, a few minutes)"
  rm -rf "$venv"
  "$py" -m venv "$venv" || fail
  step="install the pinned Python packages (scripts/requirements.txt)"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --upgrade "pip<27" || fail
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --progress-bar off \
    -r "$root/scripts/requirements.txt" -c "$root/scripts/constraints.txt" || fail
  step="check the installed packages"
  "$venv/bin/python" -c 'import torch, gymnasium, numpy, mujoco, dm_control, rerun, matplotlib, pytest; from rliable import library' || fail
  touch "$venv/.complete"
else
  say "environment $venv is ready"
fi

step="install the test-only packages (scripts/requirements-test.txt)"
if [ ! -f "$venv/.test-$test_key" ]; then
  say "installing the test-only packages (mctx, jax, tensordict)"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --progress-bar off \
    -r "$root/scripts/requirements-test.txt" -c "$root/scripts/constraints.txt" || fail
  "$venv/bin/python" -c 'import mctx, jax, tensordict' || fail
  rm -f "$venv"/.test-* && touch "$venv/.test-$test_key"
fi

eval "$(print_env)"

step="check the Rust toolchain"
command -v cargo >/dev/null || fail "cargo is not on PATH"

step="build the told binary (cargo build --release -p told-cli)"
say "building told (release) in $target"
(cd "$root" && cargo build --release --quiet -p told-cli) || fail
"$target/release/told" --version >/dev/null || fail "the built binary does not run"

step="build and install the extension module lightzero_adapter._native (maturin develop --release)"
say "building lightzero_adapter._native in $target_py"
(cd "$root" && CARGO_TARGET_DIR="$target_py" "$venv/bin/maturin" develop --release --quiet >"$cache/maturin.log" 2>&1) \
  || { tail -n 40 "$cache/maturin.log" >&2; fail "see $cache/maturin.log"; }
step="import lightzero_adapter"
(cd /tmp && "$venv/bin/python" -c 'import lightzero_adapter') || fail

if [ "$lightzero" = 1 ]; then
  # DI-engine 0.5.3 pins setuptools<=66.1.1, torch 2.13.0 needs >=77.0.3, and DI-engine never
  # imports setuptools: its and LightZero's dependencies are listed in requirements-lightzero.txt
  # and the two packages themselves installed with --no-deps.
  step="create the LightZero environment $venv_lz"
  if [ ! -f "$venv_lz/.complete" ]; then
    say "creating $venv_lz (first run: downloads ~6 GB, a few minutes)"
    rm -rf "$venv_lz"
    "$py" -m venv "$venv_lz" || fail
    step="install the LightZero environment's packages (scripts/requirements-lightzero.txt)"
    "$venv_lz/bin/python" -m pip install --quiet --disable-pip-version-check --upgrade "pip<27" || fail
    "$venv_lz/bin/python" -m pip install --quiet --disable-pip-version-check --progress-bar off \
      -r "$root/scripts/requirements-lightzero.txt" -c "$root/scripts/constraints-lightzero.txt" || fail
    step="install DI-engine and LightZero (scripts/requirements-lightzero-nodeps.txt, --no-deps)"
    "$venv_lz/bin/python" -m pip install --quiet --disable-pip-version-check --progress-bar off --no-deps \
      -r "$root/scripts/requirements-lightzero-nodeps.txt" -c "$root/scripts/constraints-lightzero.txt" || fail
    step="check the LightZero environment's packages"
    (cd /tmp && "$venv_lz/bin/python" -c 'import torch, ding, lzero, gymnasium, numpy, dm_control, Box2D, pytest
import zoo.classic_control.pendulum.envs.pendulum_lightzero_env, zoo.box2d.bipedalwalker.envs.bipedalwalker_env') || fail
    touch "$venv_lz/.complete"
  else
    say "environment $venv_lz is ready"
  fi
  # The extension built above links the libtorch of torch==2.13.0, which this environment has
  # too: it is installed editable here as well (what `maturin develop` does: a .pth naming the
  # checkout, whose lightzero_adapter/ holds the built module), not built a second time.
  step="install lightzero_adapter (editable) into $venv_lz"
  site=$("$venv_lz/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])') || fail
  echo "$root" > "$site/lightzero_adapter.pth" || fail
  (cd /tmp && "$venv_lz/bin/python" -c 'import lightzero_adapter, lightzero_adapter.ding_envs, lightzero_adapter.policy') || fail
fi

step=""
say "ready: eval \"\$(scripts/bootstrap.sh --env)\" puts python and told on PATH"
[ "$lightzero" = 0 ] || say "       eval \"\$(scripts/bootstrap.sh --env --lightzero)\" the LightZero environment's python"
