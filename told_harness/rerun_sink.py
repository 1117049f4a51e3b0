"""Runs as rerun recordings: eval returns and training losses on an `env_step` timeline.

Two uses share the logging code here:

- live, `told train --rerun FILE.rrd` (or `--rerun-connect ADDR`) starts this file's source
  (compiled into the binary, run as `python -c SOURCE --save FILE.rrd --name NAME`, the same as
  `python -m told_harness.rerun_sink ...`: it imports nothing of the package) and writes the run's
  records to its stdin as JSON lines (`{"kind": "header"|"eval"|"train"|"status", ...}`, see
  `rust/told-core/src/results.rs`); the sink answers `ready` on stdout once it can record;
- after the fact, `scripts/to_rrd.py` replays finished run folders (run.json, eval.csv,
  train.jsonl) through the same functions into one recording.

Each run is an entity tree `runs/<algo>/<env>/<variant>/seed_<N>/...` (`run_name`; the same
name live and replayed): `eval/return` (mean over the evaluation's
episodes) with `eval/return_min` and `eval/return_max`, and `train/<metric>` for every numeric
training metric. Every value is logged on the shared `env_step` timeline (runs overlay) and on
the run's own timeline, named after the run.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import rerun as rr

EVAL_FIELDS = {"reward": "eval/return", "reward_min": "eval/return_min", "reward_max": "eval/return_max", "reward_std": "eval/return_std"}


def variant_of(run_dir: Path) -> str:
    """The variant a run folder belongs to: the folder holding it when it is called `seed_<...>`
    (a sweep's `<out>/<variant>/seed_N`), else its own name (told train's rule for live streams)."""
    p = Path(run_dir).resolve()
    return (p.parent.name if p.name.startswith("seed_") else p.name) or "run"


def run_name(header: dict, run_dir: Path | None = None) -> str:
    """`algo/env/variant/seed_N` from a run header (run.json) and its folder (variant: see
    `variant_of`; without a folder, the header's preset)."""
    c = header.get("config", {})
    algo = c.get("algo") or header.get("algo", "run")
    env = str(c.get("env") or header.get("env", "env")).replace(":", "_")
    variant = variant_of(run_dir) if run_dir is not None else str(c.get("preset") or header.get("preset") or "run")
    return f"{algo}/{env}/{variant}/seed_{header.get('seed', c.get('seed', 0))}"


class RunLogger:
    """Logs one run's records into a recording, under `runs/<name>`."""

    def __init__(self, rec: rr.RecordingStream, name: str):
        self.rec = rec
        self.name = name
        self.root = f"runs/{name}"
        rec.log(self.root, rr.TextDocument(f"run {name}"), static=True)

    def _time(self, step: int) -> None:
        self.rec.set_time("env_step", sequence=int(step))
        self.rec.set_time(self.name, sequence=int(step))

    def _scalar(self, path: str, value) -> None:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return
        self.rec.log(f"{self.root}/{path}", rr.Scalars([float(value)]))

    def header(self, header: dict) -> None:
        text = json.dumps({k: header.get(k) for k in ("algo", "env", "seed", "git_revision", "start_time", "config")}, indent=1, default=str)
        self.rec.log(f"{self.root}/header", rr.TextDocument(text, media_type="text/plain"), static=True)

    def eval(self, row: dict) -> None:
        self._time(row["step"])
        for key, path in EVAL_FIELDS.items():
            if key in row:
                self._scalar(path, row[key])

    def train(self, metrics: dict) -> None:
        if "step" not in metrics:
            return
        self._time(metrics["step"])
        for key, value in metrics.items():
            if key not in ("step", "episode"):
                self._scalar(f"train/{key}", value)

    def status(self, status: str) -> None:
        self.rec.log(f"{self.root}/status", rr.TextLog(str(status)))

    def record(self, rec: dict) -> None:
        """One JSON-lines record of the live stream."""
        kind = rec.get("kind")
        if kind == "header":
            self.header(rec["header"])
        elif kind == "eval":
            self.eval(rec["row"])
        elif kind == "train":
            self.train(rec["metrics"])
        elif kind == "status":
            self.status(rec["status"])


def run_name_of(run_dir: Path) -> str:
    """A run folder's name from its run.json and its place (see `run_name`)."""
    return run_name(json.loads((Path(run_dir) / "run.json").read_text()), run_dir)


def log_run_folder(rec: rr.RecordingStream, run_dir: Path, name: str | None = None) -> RunLogger:
    """Replays a finished (or running) run folder into `rec`."""
    from told_harness.runs import read_eval, read_train  # here: the live sink runs without the package

    header = json.loads((run_dir / "run.json").read_text())
    log = RunLogger(rec, name or run_name(header, run_dir))
    log.header(header)
    if (run_dir / "eval.csv").exists():
        for row in read_eval(run_dir / "eval.csv"):
            log.eval(row)
    for metrics in read_train(run_dir / "train.jsonl"):
        log.train(metrics)
    log.status(header.get("status", "?"))
    return log


def recording(app: str, save: str | None = None, connect: str | None = None) -> rr.RecordingStream:
    """A recording that saves to `save` or streams to the viewer at `connect`."""
    rec = rr.RecordingStream(app)
    if save:
        Path(save).parent.mkdir(parents=True, exist_ok=True)
        rec.save(save)
    elif connect:
        rec.connect_grpc(connect)
    else:
        raise ValueError("give save= or connect=")
    return rec


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Reads a run's JSON-lines records on stdin and logs them to rerun.")
    ap.add_argument("--name", default=None, help="the run's name in the recording (default: from its header)")
    where = ap.add_mutually_exclusive_group(required=True)
    where.add_argument("--save", help="write an .rrd file")
    where.add_argument("--connect", help="stream to a viewer, e.g. rerun+http://127.0.0.1:9876/proxy")
    args = ap.parse_args(argv)
    rec = recording("told", save=args.save, connect=args.connect)
    print("ready", flush=True)
    log = None
    for line in sys.stdin:
        if not line.strip():
            continue
        r = json.loads(line)
        if log is None:
            name = args.name or (run_name(r["header"]) if r.get("kind") == "header" else "run")
            log = RunLogger(rec, name)
        log.record(r)
    rec.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
