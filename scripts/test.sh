#!/usr/bin/env bash
# Runs every test of told: the Rust tests of the workspace and the Python tests in tests/
# (tests/lightzero in the LightZero environment of scripts/bootstrap.sh --lightzero).
# Calls scripts/bootstrap.sh first (a no-op in seconds when everything is built).
#
# The Rust tests build in the release profile, so they share the bootstrap's release build
# of libtorch's bindings and every dependency instead of building them a second time
# (`cargo test` without --release uses the fast dev profile, for day-to-day work).
#
# Usage: scripts/test.sh [--rust-only | --python-only] [extra args for pytest]
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"

rust=1 python=1
if [ "${1:-}" = "--rust-only" ]; then python=0; shift; fi
if [ "${1:-}" = "--python-only" ]; then rust=0; shift; fi
if [ "${1:-}" = "-h" ] || [ "${1:-}" = "--help" ]; then sed -n '2,10p' "$0" | sed 's/^# \{0,1\}//'; exit 0; fi

bash scripts/bootstrap.sh
eval "$(scripts/bootstrap.sh --env)"

status=0
if [ "$rust" = 1 ]; then
  echo "==> Rust tests (cargo test --release --workspace --exclude told-py)"
  cargo test --release --workspace --exclude told-py || status=1
fi
if [ "$python" = 1 ]; then
  echo "==> Python tests (pytest tests/)"
  python -m pytest tests/ "$@" || status=1
  # DI-engine / LightZero pin gymnasium 0.28 and numpy<2: their tests run in the second environment.
  echo "==> LightZero tests (pytest tests/lightzero in the environment of bootstrap.sh --lightzero)"
  if bash scripts/bootstrap.sh --lightzero; then
    (eval "$(scripts/bootstrap.sh --env --lightzero)" && TOLD_REQUIRE_LIGHTZERO=1 python -m pytest tests/lightzero "$@") || status=1
  else
    status=1
  fi
fi
exit $status
