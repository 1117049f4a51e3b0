"""What the two DI-engine / LightZero drivers (``lightzero_adapter.train``, ``lightzero_adapter.sez``) share.

Their run folders are told's (``run.json``, ``eval.csv``, ``train.jsonl``), written by the
extension's :class:`~lightzero_adapter._native.RunWriter`: told-core's writer, the one
``told train`` uses (rust/told-core/src/results.rs). ``told_harness.runs`` reads them.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import sys
from pathlib import Path
from typing import Any, Callable

from ._native import RunWriter

__all__ = ["RunWriter", "open_run", "evaluation", "add_run_options", "run_command", "drop_checkpoints"]


def open_run(out: str | os.PathLike[str], header: dict[str, Any], seed: int, overwrite: bool = False,
             resume_at: int | None = None) -> RunWriter:
    """The run folder ``out`` opened for writing: ``run.json`` holds ``header`` with the ``seed``
    and the Python version (``python``) besides the writer's fields. ``resume_at``: the env step
    a resumed run goes on from (its rows after it are dropped, the rest kept).

    Raises:
        FileExistsError: ``out`` already holds a run (and not ``overwrite`` or ``resume_at``), or
            another process is writing it.
    """
    return RunWriter(str(out), {**header, "seed": int(seed), "python": platform.python_version()}, overwrite=overwrite,
                     resume_at=resume_at)


def evaluation(run: RunWriter, step: int, info: dict[str, Any] | None, updates: int, source: str,
               quiet: bool = False, wall_s: float | None = None) -> dict[str, float]:
    """Appends to ``run``'s ``eval.csv`` the row of a DI-engine / LightZero evaluator's ``info``
    (its ``eval_episode_return``) at env step ``step``, and returns it.

    Raises:
        RuntimeError: ``info`` holds no episode returns (``source`` names the evaluator).
    """
    returns = info.get("eval_episode_return") if info else None
    if not returns:
        raise RuntimeError(f"{source}'s evaluator returned no episode returns at env step {step}: {info!r}")
    row = run.eval(step, [float(r) for r in returns], wall_s=wall_s, updates=int(updates))
    if not quiet:
        print(f"env step {step}: eval return {row['reward']:.2f} ({row['episodes']} episodes), "
              f"{updates} updates, {row['wall_s']:.1f} s", file=sys.stderr)
    return row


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
