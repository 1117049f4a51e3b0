"""Run folders in told's result format, for runs driven from Python (DI-engine, LightZero).

A run folder holds ``run.json`` (config, seed, git revision, machine, start and end time,
status) and ``eval.csv`` with told's columns
``step,reward,seed,reward_std,reward_min,reward_max,episodes,wall_s`` (the first three as
TD-MPC2 publishes them; std is the population std, as ``told train`` writes it).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

__all__ = ["EVAL_COLUMNS", "RunFolder", "read_eval_csv", "jsonable", "add_run_options", "run_command", "drop_checkpoints"]

EVAL_COLUMNS = ("step", "reward", "seed", "reward_std", "reward_min", "reward_max", "episodes", "wall_s")


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _git_revision() -> str | None:
    try:
        root = Path(__file__).resolve().parent.parent
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10)
        rev = out.stdout.strip()
        if not rev:
            return None
        # "-dirty" when tracked files differ from HEAD, as told train marks it
        diff = subprocess.run(["git", "-C", str(root), "diff", "--quiet", "HEAD", "--"], capture_output=True, timeout=10)
        return rev + ("-dirty" if diff.returncode == 1 else "")
    except (OSError, subprocess.SubprocessError):
        return None


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


class RunFolder:
    """A run folder being written: ``run.json`` at once, ``eval.csv`` row by row.

    Args:
        out: the folder (created; an existing ``run.json`` there raises unless ``overwrite``).
        header: what ``run.json`` holds besides the bookkeeping fields (config, seed, ...).
        seed: the run seed (the ``seed`` column).
        overwrite: replace a previous run in ``out``.
    """

    def __init__(self, out: str | os.PathLike[str], header: dict[str, Any], seed: int, overwrite: bool = False) -> None:
        self.dir = Path(out)
        self.dir.mkdir(parents=True, exist_ok=True)
        if (self.dir / "run.json").exists() and not overwrite:
            raise FileExistsError(f"{self.dir} already holds a run (run.json); pass --overwrite or choose another --out")
        self.seed = int(seed)
        self._start = time.monotonic()
        self._head = dict(header)
        self._head.update(
            seed=self.seed,
            start_time=_now(),
            status="running",
            git_revision=_git_revision(),
            command=sys.argv,
            machine={"hostname": platform.node(), "cpus": os.cpu_count(), "python": platform.python_version()},
        )
        self._write_head()
        (self.dir / "eval.csv").write_text(",".join(EVAL_COLUMNS) + "\n")
        self.rows: list[dict[str, float]] = []

    def _write_head(self) -> None:
        _write_atomic(self.dir / "run.json", json.dumps(self._head, indent=2, default=str) + "\n")

    def set(self, key: str, value: Any) -> None:
        """Sets one field of ``run.json`` (written at once)."""
        self._head[key] = value
        self._write_head()

    def eval(self, step: int, returns: Sequence[float]) -> dict[str, float]:
        """Appends the row of one evaluation (its episode returns) at env step ``step``."""
        r = np.asarray(list(returns), dtype=np.float64)
        if r.size == 0:
            raise ValueError(f"evaluation at step {step} has no episode returns")
        row = dict(
            step=int(step), reward=float(r.mean()), seed=self.seed, reward_std=float(r.std()),
            reward_min=float(r.min()), reward_max=float(r.max()), episodes=int(r.size),
            wall_s=round(time.monotonic() - self._start, 3),
        )
        with open(self.dir / "eval.csv", "a") as f:
            f.write(",".join(repr(row[c]) if isinstance(row[c], float) else str(row[c]) for c in EVAL_COLUMNS) + "\n")
        self.rows.append(row)
        return row

    def evaluation(self, step: int, info: dict[str, Any] | None, updates: int, source: str,
                   quiet: bool = False) -> dict[str, float]:
        """Appends the row of a DI-engine / LightZero evaluator's ``info`` (its ``eval_episode_return``).

        Raises:
            RuntimeError: ``info`` holds no episode returns (``source`` names the evaluator).
        """
        returns = info.get("eval_episode_return") if info else None
        if not returns:
            raise RuntimeError(f"{source}'s evaluator returned no episode returns at env step {step}: {info!r}")
        row = self.eval(step, [float(r) for r in returns])
        if not quiet:
            print(f"env step {step}: eval return {row['reward']:.2f} ({row['episodes']} episodes), "
                  f"{updates} updates, {row['wall_s']:.1f} s", file=sys.stderr)
        return row

    def finish(self, status: str = "complete") -> None:
        """Marks the run ended (``complete`` or ``failed: ...``)."""
        self._head.update(status=status, end_time=_now(), wall_s=round(time.monotonic() - self._start, 3))
        try:
            import resource

            self._head["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        except ImportError:  # pragma: no cover (not Linux)
            pass
        self._write_head()


def read_eval_csv(path: str | os.PathLike[str]) -> list[dict[str, float]]:
    """The rows of an ``eval.csv`` (told's or TD-MPC2's: at least ``step,reward,seed``)."""
    lines = Path(path).read_text().strip().splitlines()
    cols = lines[0].split(",")
    if cols[:3] != ["step", "reward", "seed"]:
        raise ValueError(f"{path}: not an eval.csv (columns {cols}; expected step,reward,seed first)")
    return [{c: float(v) for c, v in zip(cols, line.split(","))} for line in lines[1:] if line.strip()]


def jsonable(d: Any) -> Any:
    """``d`` as plain JSON values (what JSON cannot hold as its ``repr``)."""
    return json.loads(json.dumps(d, default=repr))


def add_run_options(ap: argparse.ArgumentParser, default_out: str) -> None:
    """The run-folder options both command lines take: ``--out``, ``--overwrite``, ``--quiet``."""
    ap.add_argument("--out", default=None, help=f"run folder (default {default_out})")
    ap.add_argument("--overwrite", action="store_true", help="replace a previous run in --out")
    ap.add_argument("--quiet", action="store_true", help="no per-evaluation lines")


def run_command(prog: str, out: str, run: Callable[[], list[dict[str, float]]]) -> int:
    """Runs ``run`` for a command line: its input errors as one line naming them (exit 2), else a summary."""
    try:
        rows = run()
    except (FileNotFoundError, FileExistsError, ValueError) as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return 2
    print(f"{out}: {len(rows)} evaluations, last eval return {rows[-1]['reward']:.2f}")
    return 0


def drop_checkpoints(exp_dir: str | os.PathLike[str]) -> None:
    """Removes ``exp_dir/ckpt``: the checkpoints DI-engine's learner writes at its start and end
    (the whole policy; for told's, its replay buffer too), which a result folder does not keep."""
    shutil.rmtree(Path(exp_dir) / "ckpt", ignore_errors=True)
