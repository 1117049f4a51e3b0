#!/usr/bin/env python3
"""Checks that two builds of told give the same numbers: record a fixed set of short runs with
each build, then compare the two recordings.

    python scripts/same_numbers.py record --told BIN --python-root DIR --out OUT [--only NAME ...]
    python scripts/same_numbers.py compare OUT_A OUT_B

A change that is meant to leave every number alone (a refactor) is checked by recording once with
the build before it and once with the build after it, then comparing:

    python scripts/same_numbers.py record --told /path/told-before --python-root /path/checkout-before --out numbers/before
    python scripts/same_numbers.py record --told /path/told-after  --python-root /path/checkout-after  --out numbers/after
    python scripts/same_numbers.py compare numbers/before numbers/after

``record`` runs the runs of ``RUNS`` (``--only`` picks some), each into ``OUT/<name>/`` (its
stdout and stderr in ``OUT/<name>.log``), one at a time, on one thread (``--threads 1``,
``OMP_NUM_THREADS=1``, ``MKL_NUM_THREADS=1``), and writes ``OUT/record.json``: the told binary
(path, ``--version``, sha256), the checkout (path, git revision), the LightZero interpreter, and
for each run its command line, working directory, the binary or checkout it ran, exit status,
wall time and the build that run.json names (``identity.build`` / ``git_revision``). Recording into an OUT that has a
record.json already adds to it (a run recorded again replaces its entry; ``--overwrite`` is needed
to replace a run folder). The checkpoints told writes (``checkpoint/``, ``checkpoint.prev/``,
``final/``) are deleted after each run (``--keep-checkpoints`` keeps them): nothing compares them.

- The ``told train`` runs use the binary ``--told``.
- The SEZ run (``sez_pendulum``) runs ``python -m lightzero_adapter.sez`` from the checkout
  ``--python-root`` (``PYTHONPATH=DIR``; the import is checked to resolve there) with the
  interpreter of the LightZero environment: ``--lz-python`` if given, else the one that
  ``DIR/scripts/bootstrap.sh --env --lightzero`` exports (with all its exports), else the one that
  this script's own checkout's bootstrap.sh exports. Its working directory is its run folder, so
  that DI-engine's ``exp_name`` (a path relative to the working directory) is ``lightzero`` in
  every recording and nothing is written into the checkout. LightZero's C++ search trees seed
  their random numbers from the clock, so that two stock runs never agree; the run has
  ``OUT/ctree_clock.so`` (``CTREE_CLOCK_C``, built with ``$CC`` or ``cc``) preloaded, which gives
  the trees, and only them, a counter for a clock: the SEZ numbers are then reproducible (and
  differ from those of a stock run with the same seed, which are not).

``compare A B`` compares, for every run in both recordings (those record.json lists; without a
record.json, the folders holding an eval.csv):

- ``eval.csv``, line by line as text, without the ``wall_s`` column (seconds since the run
  started: a clock). Every other column (step, reward, seed, reward_std, reward_min, reward_max,
  episodes) is a number the run computes. Any other column whose name looks like a clock or a
  host (``CLOCK_KEY``) would be dropped too; there is none today.
- ``train.jsonl``, row by row (episode rows and loss rows, in their order), every field but those
  whose name looks like a clock, a host or a build (``CLOCK_KEY``: ``wall``, ``time``, ``*_s``,
  ``sps``, ``host``, ``build``, ``git``, ``rss``, ...; today's rows have none), by value (NaN
  equals NaN; 1 and 1.0 and true differ). Both rows must have the same fields.
- for the SEZ run, LightZero's logged training tables (``lightzero/log/learner/learner_logger.txt``,
  each ``Training Iteration N Result``: losses, entropies, gradient norm, as printed, 6 decimals).
- run.json's numbers the runs are made of (``RUN_JSON_KEYS``: the resolved config, derived
  values, parameter count, spaces; for SEZ the zoo config as changed, updates, env steps),
  without clocks, hosts, paths, the command line and ``exp_name``; ``--skip-run-json`` leaves
  this out.
- that each run exited 0 on both sides (record.json's ``rc``).

It prints a line a run (``identical``, or the first differing row and field with both values),
the fields it dropped as clocks, and exits 0 only when both recordings hold the same runs and
everything compared is identical (1 otherwise; a run missing from one side is named).
``--only NAME ...`` compares just those runs (each must be in both recordings), e.g. when one
recording was made with ``record --only``.

The timings of the runs are not compared (they are in record.json: ``wall_s`` a run).
"""

from __future__ import annotations

import argparse
import datetime as dt
import hashlib
import json
import math
import os
import platform
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent.parent

#: told train's options that every told run takes (one thread, on the CPU, short evaluations,
#: losses logged every 10 updates).
TOLD_COMMON = ["--seed", "0", "--eval-every", "500", "--eval-episodes", "2", "--set", "log_every=10",
               "--threads", "1", "--device", "cpu", "--quiet"]

#: name -> how to run it: ("told", train arguments) or ("sez", sez arguments).
RUNS: dict[str, tuple[str, list[str]]] = {
    "tdmpc2_pendulum_mppi": ("told", ["--algo", "tdmpc2", "--env", "Pendulum-v1", "--preset", "cpu", "--steps", "1500"]),
    "tdmpc2_pendulum_no_mppi": ("told", ["--algo", "tdmpc2", "--env", "Pendulum-v1", "--preset", "cpu", "--steps", "1500",
                                         "--set", "mpc=false"]),
    "told_zero_cartpole_puct": ("told", ["--algo", "told-zero", "--env", "CartPole-v1", "--preset", "zero", "--steps", "1000",
                                         "--set", "search=puct"]),
    "told_zero_cartpole_gumbel": ("told", ["--algo", "told-zero", "--env", "CartPole-v1", "--preset", "zero", "--steps", "1000"]),
    # bare TOLD on the preset of benchmarks/fig6.toml's committed (quick) runs
    "told_cartpole_v0": ("told", ["--algo", "told", "--env", "CartPole-v0", "--preset", "zero", "--steps", "1000"]),
    # Pendulum's episodes are 200 steps: eval_every 200 makes one collect 200 env steps; the first
    # updates come after the collect that reaches 400 (LightZero waits for more transitions than
    # its batch of 256), so evaluations at 0, 200 and 400, the last after 50 updates (one learner
    # table, iteration 0). Even this took 17 minutes on a busy 2-core machine: every search
    # runs the zoo config's 50 simulations, which the command line cannot lower
    "sez_pendulum": ("sez", ["--env", "pendulum", "--seed", "0", "--max-env-step", "400", "--eval-every", "200",
                             "--eval-episodes", "1", "--quiet"]),
}

#: Field and column names that are clocks, hosts or builds, not numbers a run computes.
CLOCK_KEY = re.compile(r"(^|_)(wall|time|times|clock|elapsed|duration|sps|fps|secs?|seconds|ms|host|hostname|"
                       r"build|git|revision|date|rss|machine|command|exp_name)($|_)|_s$", re.IGNORECASE)

#: run.json's top-level keys compared (those present on either side).
RUN_JSON_KEYS = ("algo", "env", "seed", "status", "backend", "config", "derived", "num_params", "action_space",
                 "observation_space", "max_episode_steps",
                 # SEZ runs
                 "task", "zoo_config", "changes", "protocol", "replay_ratio", "update_per_collect", "num_simulations",
                 "batch_size", "lightzero_version", "ding_version", "main_config", "create_config", "updates",
                 "env_steps", "update_to_data")

THREAD_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OMP_WAIT_POLICY": "PASSIVE"}
CHECKPOINT_DIRS = ("checkpoint", "checkpoint.prev", "final")

#: LD_PRELOAD'ed into the SEZ run: LightZero's C++ search trees (lzero/mcts/ctree/) seed their
#: random numbers from the clock (srand(gettimeofday's microseconds) in every batch traverse, and
#: a std::default_random_engine seeded with system_clock::now() when they sample actions), so that
#: no two runs are the same whatever the seeds. For calls from those trees only (the caller's
#: shared object, by dladdr), both clocks return a counter instead: the same values in the same
#: order in every run. Every other caller gets the real clock.
CTREE_CLOCK_C = r"""
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdint.h>
#include <string.h>
#include <sys/time.h>
#include <time.h>

static unsigned long long calls;

static int from_ctree(void *ret) {
    Dl_info info;
    return dladdr(ret, &info) && info.dli_fname && strstr(info.dli_fname, "/lzero/mcts/ctree/");
}

int gettimeofday(struct timeval *tv, void *tz) {
    if (tv && from_ctree(__builtin_return_address(0))) {
        unsigned long long n = __atomic_add_fetch(&calls, 1, __ATOMIC_SEQ_CST);
        tv->tv_sec = 1700000000 + (long)(n / 1000000ULL);
        tv->tv_usec = (long)((n * 7919ULL) % 1000000ULL);
        return 0;
    }
    static int (*real)(struct timeval *, void *);
    if (!real) real = (int (*)(struct timeval *, void *))dlsym(RTLD_NEXT, "gettimeofday");
    return real(tv, tz);
}

/* std::chrono::_V2::system_clock::now(): a time_point (one int64 of nanoseconds, in a register) */
int64_t _ZNSt6chrono3_V212system_clock3nowEv(void) {
    if (from_ctree(__builtin_return_address(0))) {
        unsigned long long n = __atomic_add_fetch(&calls, 1, __ATOMIC_SEQ_CST);
        return (int64_t)(1700000000000000000ULL + n * 1000003ULL);
    }
    struct timespec ts; /* what libstdc++ does */
    clock_gettime(CLOCK_REALTIME, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}
"""


def build_ctree_clock(out: Path) -> Path:
    """Compiles ``CTREE_CLOCK_C`` into ``out/ctree_clock.so`` (with ``$CC``, else ``cc``)."""
    src, lib = out / "ctree_clock.c", out / "ctree_clock.so"
    src.write_text(CTREE_CLOCK_C)
    cc = os.environ.get("CC", "cc")
    try:
        res = subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", str(lib), str(src), "-ldl"], capture_output=True,
                             text=True, timeout=300)
    except OSError as e:
        raise SystemExit(f"same_numbers.py: no C compiler ({cc}: {e}) for the SEZ run's fixed search-tree clock; "
                         "set CC, or leave the SEZ run out (--only)") from e
    if res.returncode != 0:
        raise SystemExit(f"same_numbers.py: {cc} failed on {src}:\n{res.stderr}")
    return lib


# ---------------------------------------------------------------------------------------------- record

def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _git_revision(root: Path) -> str | None:
    try:
        rev = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=30).stdout.strip()
        if not rev:
            return None
        dirty = subprocess.run(["git", "-C", str(root), "diff", "--quiet", "HEAD", "--"], capture_output=True,
                               timeout=60).returncode == 1
        return rev + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


def _bootstrap_env(root: Path) -> dict[str, str] | None:
    """The environment after ``eval "$(root/scripts/bootstrap.sh --env --lightzero)"``, or None."""
    script = root / "scripts" / "bootstrap.sh"
    if not script.is_file():
        return None
    cmd = 'eval "$(bash "$1" --env --lightzero)" && env -0'
    out = subprocess.run(["bash", "-c", cmd, "bash", str(script)], capture_output=True, timeout=120)
    if out.returncode != 0:
        return None
    env = dict(item.split("=", 1) for item in out.stdout.decode().split("\0") if "=" in item)
    return env if env.get("VIRTUAL_ENV") else None


def lightzero_env(root: Path, lz_python: str | None) -> tuple[str, dict[str, str], str]:
    """``(python, environment, where it came from)`` for the SEZ run of the checkout ``root``."""
    if lz_python:
        env = dict(os.environ)
        env["PATH"] = str(Path(lz_python).parent) + os.pathsep + env.get("PATH", "")
        source = "--lz-python"
        python = lz_python
    else:
        for where in (root, HERE):
            env = _bootstrap_env(where)
            if env is not None:
                source = f"{where}/scripts/bootstrap.sh --env --lightzero"
                python = str(Path(env["VIRTUAL_ENV"]) / "bin" / "python")
                break
        else:
            raise SystemExit("same_numbers.py: no LightZero environment: neither "
                             f"{root}/scripts/bootstrap.sh nor {HERE}/scripts/bootstrap.sh exports one "
                             "(run scripts/bootstrap.sh --lightzero) and no --lz-python was given")
    env["PYTHONPATH"] = str(root) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.update(THREAD_ENV)
    return python, env, source


def _run(cmd: list[str], cwd: Path, env: dict[str, str], log: Path, timeout: float) -> tuple[int, float]:
    """Runs ``cmd`` (its own process group, killed whole on timeout); ``(exit status, wall seconds)``."""
    t0 = time.monotonic()
    with open(log, "wb") as f:
        p = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=f, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            rc = p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
            rc = 124
    return rc, round(time.monotonic() - t0, 1)


def _run_json(path: Path) -> dict[str, Any]:
    try:
        return json.loads((path / "run.json").read_text())
    except (OSError, ValueError):
        return {}


def _known(names: list[str]) -> list[str]:
    """``names``, when each is one of ``RUNS``; else exits naming those that are not."""
    unknown = [n for n in names if n not in RUNS]
    if unknown:
        raise SystemExit(f"same_numbers.py: unknown run(s) {', '.join(unknown)}; the runs: {', '.join(RUNS)}")
    return names


def record(args: argparse.Namespace) -> int:
    told = Path(args.told).resolve()
    root = Path(args.python_root).resolve()
    out = Path(args.out).resolve()
    names = _known(args.only or list(RUNS))
    for n in names:
        if (out / n).exists() and not args.overwrite:
            raise SystemExit(f"same_numbers.py: {out / n} exists; pass --overwrite to record it again")
    out.mkdir(parents=True, exist_ok=True)
    rec_path = out / "record.json"
    rec = json.loads(rec_path.read_text()) if rec_path.exists() else {"runs": {}}
    version = subprocess.run([str(told), "--version"], capture_output=True, text=True, timeout=60)
    told_info = {"path": str(told), "version": version.stdout.strip() or version.stderr.strip(),
                 "sha256": _sha256(told)}
    rec.update(told=told_info, python_root={"path": str(root), "git_revision": _git_revision(root)},
               host=platform.node(), recorded=dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"))

    lz = None
    if any(RUNS[n][0] == "sez" for n in names):
        python, env, source = lightzero_env(root, args.lz_python)
        probe = subprocess.run([python, "-c", "import lightzero_adapter; print(lightzero_adapter.__file__)"],
                               cwd="/", env=env, capture_output=True, text=True, timeout=300)
        found = probe.stdout.strip()
        if probe.returncode != 0 or not Path(found).resolve().is_relative_to(root):
            raise SystemExit(f"same_numbers.py: {python} imports lightzero_adapter from {found or probe.stderr.strip()!r}, "
                             f"not from {root}")
        env["LD_PRELOAD"] = str(build_ctree_clock(out)) + (" " + env["LD_PRELOAD"] if env.get("LD_PRELOAD") else "")
        lz = (python, env)
        rec["lightzero_python"] = {"python": python, "from": source, "lightzero_adapter": found,
                                   "ctree_clock_sha256": hashlib.sha256(CTREE_CLOCK_C.encode()).hexdigest()}

    failed = []
    for n in names:
        kind, run_args = RUNS[n]
        folder = out / n
        if folder.exists():
            shutil.rmtree(folder)
        if kind == "told":
            cmd = [str(told), "train", *run_args, *TOLD_COMMON, "--out", str(folder)]
            env = {**os.environ, **THREAD_ENV}
            cwd = out
        else:
            assert lz is not None
            cmd = [lz[0], "-m", "lightzero_adapter.sez", *run_args, "--out", str(folder)]
            env = lz[1]
            folder.mkdir()
            cwd = folder  # DI-engine's exp_name, relative to it: "lightzero"
        print(f"{n}: {' '.join(cmd)}", flush=True)
        rc, wall = _run(cmd, cwd, env, out / f"{n}.log", args.timeout)
        if not args.keep_checkpoints:
            for d in CHECKPOINT_DIRS:
                shutil.rmtree(folder / d, ignore_errors=True)
        head = _run_json(folder)
        build = (head.get("identity") or {}).get("build") or head.get("git_revision")
        rec["runs"][n] = {"kind": kind, "command": cmd, "cwd": str(cwd),
                          "env": {k: env[k] for k in ("PYTHONPATH", "LD_PRELOAD", *THREAD_ENV) if k in env},
                          "told": told_info if kind == "told" else None,
                          "python_root": str(root) if kind == "sez" else None,
                          "ctree_clock": rec["lightzero_python"]["ctree_clock_sha256"] if kind == "sez" else None,
                          "rc": rc, "wall_s": wall, "status": head.get("status"), "build": build,
                          "log": f"{n}.log"}
        rec_path.write_text(json.dumps(rec, indent=2) + "\n")
        print(f"{n}: exit {rc}, {wall} s, status {head.get('status')}, build {build}", flush=True)
        if rc != 0:
            failed.append(n)
    if failed:
        print(f"same_numbers.py: failed: {', '.join(failed)} (see OUT/<name>.log)", file=sys.stderr)
        return 1
    return 0


# --------------------------------------------------------------------------------------------- compare

def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def _first_row_difference(rows_a: list[dict[str, Any]], rows_b: list[dict[str, Any]], what: str) -> str | None:
    """The first row and field where two lists of rows differ, said in words; None when identical."""
    for i, (ra, rb) in enumerate(zip(rows_a, rows_b)):
        for k in [*ra, *(k for k in rb if k not in ra)]:
            if k not in ra or k not in rb:
                side = "A" if k in ra else "B"
                return f"{what} {i + 1}: field {k} only in {side} ({ra.get(k, rb.get(k))!r})"
            if not _same(ra[k], rb[k]):
                return f"{what} {i + 1}: {k}: A={ra[k]!r} B={rb[k]!r}"
    if len(rows_a) != len(rows_b):
        longer = "A" if len(rows_a) > len(rows_b) else "B"
        n = min(len(rows_a), len(rows_b))
        extra = (rows_a if longer == "A" else rows_b)[n]
        return f"{what}s: A has {len(rows_a)}, B has {len(rows_b)}; first extra ({what} {n + 1}, in {longer}): {extra!r}"
    return None


def read_eval(path: Path, dropped: set[str]) -> list[dict[str, Any]]:
    """eval.csv's lines as text without the clock columns (added to ``dropped``); the header first."""
    lines = path.read_text().splitlines()
    cols = lines[0].split(",")
    clocks = {i for i, c in enumerate(cols) if CLOCK_KEY.search(c)}
    dropped.update(cols[i] for i in clocks)

    def kept(line: str) -> str:
        return ",".join(cell for i, cell in enumerate(line.split(",")) if i not in clocks)

    rows: list[dict[str, Any]] = [{"(header)": kept(lines[0])}]
    for line in lines[1:]:
        cells = line.split(",")
        row = {cols[i] if i < len(cols) else f"column {i + 1}": cell for i, cell in enumerate(cells) if i not in clocks}
        row["(line)"] = kept(line)  # the rest: the text itself (last, so that a column is named first)
        rows.append(row)
    return rows


def read_jsonl(path: Path, dropped: set[str]) -> list[dict[str, Any]]:
    """train.jsonl's rows without the clock fields (added to ``dropped``)."""
    rows = []
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        row = json.loads(line)
        dropped.update(k for k in row if CLOCK_KEY.search(k))
        rows.append({k: v for k, v in row.items() if not CLOCK_KEY.search(k)})
    return rows


_TABLE_ROW = re.compile(r"^\|\s*(Name|Value)\s*\|(.*)\|\s*$")


def read_learner_log(path: Path, dropped: set[str]) -> list[dict[str, Any]]:
    """LightZero's ``Training Iteration N Result`` tables: one row an iteration (values as printed)."""
    rows: list[dict[str, Any]] = []
    names: list[str] = []
    for line in path.read_text().splitlines():
        m = re.search(r"=== Training Iteration (\d+) Result ===", line)
        if m:
            rows.append({"train_iter": int(m.group(1))})
            continue
        t = _TABLE_ROW.match(line.strip())
        if not t or not rows:
            continue
        cells = [c.strip() for c in t.group(2).split("|")]
        if t.group(1) == "Name":
            names = cells
        else:
            for k, v in zip(names, cells):
                if CLOCK_KEY.search(k):
                    dropped.add(k)
                else:
                    rows[-1][k] = v
    return rows


def _flatten(d: Any, prefix: str, out: dict[str, Any], dropped: set[str]) -> None:
    if isinstance(d, dict):
        for k, v in d.items():
            if CLOCK_KEY.search(str(k)):
                dropped.add(prefix + str(k))
                continue
            _flatten(v, f"{prefix}{k}.", out, dropped)
    elif isinstance(d, list):
        for i, v in enumerate(d):
            _flatten(v, f"{prefix}{i}.", out, dropped)
    else:
        out[prefix.rstrip(".")] = d


def read_run_json(path: Path, dropped: set[str]) -> list[dict[str, Any]]:
    head = json.loads(path.read_text())
    flat: dict[str, Any] = {}
    _flatten({k: head[k] for k in RUN_JSON_KEYS if k in head}, "", flat, dropped)
    return [flat]


def recorded_runs(root: Path) -> dict[str, dict[str, Any]]:
    """The runs of a recording: record.json's, else every folder holding an eval.csv."""
    rec = root / "record.json"
    if rec.exists():
        return json.loads(rec.read_text()).get("runs", {})
    return {p.name: {} for p in sorted(root.iterdir()) if (p / "eval.csv").is_file()}


def compare_run(a: Path, b: Path, skip_run_json: bool) -> tuple[list[str], list[str], set[str]]:
    """``(differences, what was compared, dropped fields)`` of one run's two folders."""
    files = [("eval.csv", read_eval, "line"), ("train.jsonl", read_jsonl, "line"),
             ("lightzero/log/learner/learner_logger.txt", read_learner_log, "iteration table")]
    if not skip_run_json:
        files.append(("run.json", read_run_json, "run.json"))
    diffs, compared, dropped, seen = [], [], set(), False
    for rel, reader, what in files:
        fa, fb = a / rel, b / rel
        if not fa.exists() and not fb.exists():
            continue
        seen = True
        if not fa.exists() or not fb.exists():
            diffs.append(f"{rel}: only in {'A' if fa.exists() else 'B'}")
            continue
        rows_a, rows_b = reader(fa, dropped), reader(fb, dropped)
        d = _first_row_difference(rows_a, rows_b, what)
        if d:
            diffs.append(f"{rel}: {d}")
        if rel == "run.json":
            compared.append(f"run.json {len(rows_a[0])} values")
        else:
            compared.append(f"{Path(rel).name} {len(rows_a) - (rel == 'eval.csv')} rows")
    if not seen:
        diffs.append("nothing to compare (no eval.csv, train.jsonl or run.json on either side)")
    return diffs, compared, dropped


def compare(args: argparse.Namespace) -> int:
    a, b = Path(args.a), Path(args.b)
    for p in (a, b):
        if not p.is_dir():
            raise SystemExit(f"same_numbers.py: {p} is not a recording (no such folder)")
    runs_a, runs_b = recorded_runs(a), recorded_runs(b)
    if args.only:
        _known(args.only)
        runs_a = {n: r for n, r in runs_a.items() if n in args.only}
        runs_b = {n: r for n, r in runs_b.items() if n in args.only}
        for n in args.only:  # a run asked for and on neither side is missing too
            if n not in runs_a and n not in runs_b:
                print(f"{n}: MISSING from both")
                return 1
    if not runs_a and not runs_b:
        print(f"no runs in {a} nor in {b} (no record.json runs, no folder with an eval.csv)")
        return 1
    ok = True
    all_dropped: set[str] = set()
    for name in sorted(runs_a.keys() | runs_b.keys()):
        if name not in runs_a or name not in runs_b:
            print(f"{name}: MISSING from {b if name in runs_a else a}")
            ok = False
            continue
        bad_rc = [f"{side} exited {r['rc']}" for side, r in (("A", runs_a[name]), ("B", runs_b[name]))
                  if r.get("rc", 0) != 0]
        clocks = [runs_a[name].get("ctree_clock"), runs_b[name].get("ctree_clock")]
        if clocks[0] != clocks[1]:
            bad_rc.append(f"search-tree clock (ctree_clock, sha256 of CTREE_CLOCK_C): A {clocks[0]}, B {clocks[1]}")
        diffs, compared, dropped = compare_run(a / name, b / name, args.skip_run_json)
        all_dropped |= dropped
        diffs = bad_rc + diffs
        if diffs:
            ok = False
            print(f"{name}: DIFFERENT" + (f" ({', '.join(compared)})" if compared else ""))
            for d in diffs:
                print(f"  {d}")
        else:
            print(f"{name}: identical ({', '.join(compared)})")
    print(f"not compared (clocks, hosts, builds, paths): {', '.join(sorted(all_dropped)) or 'nothing'}")
    print("SAME NUMBERS" if ok else "NOT THE SAME")
    return 0 if ok else 1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="same_numbers.py", description="\n\n".join(__doc__.split("\n\n")[:4]),
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="Runs: " + ", ".join(RUNS) + ". See the module docstring (this file's head) "
                                 "for what compare checks and drops.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record", help="run the fixed set of short runs into OUT",
                       description="Runs the fixed set of short runs, each into OUT/<name>/, and writes OUT/record.json.")
    r.add_argument("--told", required=True, help="the told binary")
    r.add_argument("--python-root", required=True, help="the checkout whose lightzero_adapter the SEZ run uses")
    r.add_argument("--out", required=True, help="the recording's folder")
    r.add_argument("--only", nargs="+", metavar="NAME", help=f"only these runs (of: {', '.join(RUNS)})")
    r.add_argument("--lz-python", help="the LightZero environment's python (default: the one bootstrap.sh exports)")
    r.add_argument("--timeout", type=float, default=1200, help="seconds a run may take before it is killed (default 1200)")
    r.add_argument("--overwrite", action="store_true", help="record runs whose folders exist in OUT again")
    r.add_argument("--keep-checkpoints", action="store_true", help="keep told's checkpoint/, checkpoint.prev/, final/")
    c = sub.add_parser("compare", help="compare two recordings; exit 0 only when the same",
                       description="Compares two recordings run by run; exit 0 only when both hold the same runs "
                       "and every compared value is identical.")
    c.add_argument("a", help="recording A (e.g. before the change)")
    c.add_argument("b", help="recording B (e.g. after the change)")
    c.add_argument("--only", nargs="+", metavar="NAME", help="compare only these runs (each must be in both)")
    c.add_argument("--skip-run-json", action="store_true", help="do not compare run.json's config and counts")
    args = ap.parse_args(argv)
    return record(args) if args.cmd == "record" else compare(args)


if __name__ == "__main__":
    sys.exit(main())
