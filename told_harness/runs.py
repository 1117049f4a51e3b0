"""Reading run folders, experiment specs and reference curves.

A run folder holds (written by ``rust/told-core/src/results.rs``: ``told train``, and the runs
driven from Python through the extension's ``RunWriter``):

- ``run.json``: the header (config, seed, git revision, machine, start and end time, status);
- ``eval.csv``: one row per evaluation, ``step,reward,seed`` first (TD-MPC2's published format),
  then ``reward_std,reward_min,reward_max,episodes,wall_s``;
- ``train.jsonl``: one JSON object per line of training metrics.

A spec's runs are ``<out>/<variant>/seed_<N>``; which variants a spec has, their folders,
labels and states are ``told sweep SPEC --status``'s (rust/told-cli/src/sweep.rs names them),
read by :func:`sweep_status`, never computed here.
"""

from __future__ import annotations

import csv
import json
import re
import shutil
import subprocess
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .stats import FINAL_EVALS

#: The columns of ``eval.csv``, in order.
EVAL_COLUMNS = ("step", "reward", "seed", "reward_std", "reward_min", "reward_max", "episodes", "wall_s")


# --------------------------------------------------------------------------------------------
# Run folders


def read_eval(path: str | Path) -> list[dict[str, float]]:
    """The rows of an ``eval.csv`` (told's or TD-MPC2's: at least ``step,reward,seed``), as floats.

    Raises:
        ValueError: the file's first columns are not ``step,reward,seed``.
    """
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        if list(reader.fieldnames or [])[:3] != ["step", "reward", "seed"]:
            raise ValueError(f"{path}: not an eval.csv (columns {reader.fieldnames}; expected step,reward,seed first)")
        return [{k: float(v) for k, v in row.items()} for row in reader]


def read_train(path: str | Path) -> list[dict]:
    """The records of a ``train.jsonl`` (none when the file is missing)."""
    path = Path(path)
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def read_header(run_dir: str | Path) -> dict:
    """A run folder's ``run.json`` (empty when it has none)."""
    p = Path(run_dir) / "run.json"
    return json.loads(p.read_text()) if p.exists() else {}


# --------------------------------------------------------------------------------------------
# Reference curves


def read_curve(path: Path, step_col: str | None = None, value_col: str | None = None, max_step: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(steps, values) of a CSV with a step column and a return column (ours, the paper's
    `Step,...,Return`, TD-MPC2's `step,reward,seed`: values at the same step are averaged).
    Blank rows and blank values are skipped."""
    with open(path, newline="") as f:
        reader = csv.DictReader(f, skipinitialspace=True)
        cols = [c.strip() for c in (reader.fieldnames or [])]
        rows = [{(k or "").strip(): (v or "").strip() for k, v in r.items()} for r in reader]
    sc = step_col or next(c for c in cols if c.lower() == "step")
    vc = value_col or next(c for c in cols if c != sc and c.lower() in ("reward", "episode_reward", "return"))
    by_step: dict[float, list[float]] = {}
    for r in rows:
        if r.get(sc) and r.get(vc):
            s = float(r[sc])
            if max_step is None or s <= max_step:
                by_step.setdefault(s, []).append(float(r[vc]))
    steps = np.array(sorted(by_step))
    return steps, np.array([np.mean(by_step[s]) for s in steps])


def read_lightzero_collector_log(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(total env steps, mean return) of each `collect end:` block of a LightZero text log:
    collector (training-episode) returns, not evaluator returns."""
    steps, values = [], []
    mean = None
    for line in Path(path).read_text().splitlines():
        m = re.match(r"\s*reward_mean:\s*(\S+)", line)
        if m:
            mean = float(m.group(1))
        m = re.match(r"\s*total_envstep_count:\s*(\d+)", line)
        if m and mean is not None:
            steps.append(float(m.group(1)))
            values.append(mean)
            mean = None
    return np.array(steps), np.array(values)


def read_reference(ref: dict, root: Path) -> tuple[np.ndarray, np.ndarray]:
    path = root / ref["file"]
    if ref.get("format") == "lightzero_collector_log":
        return read_lightzero_collector_log(path)
    return read_curve(path, max_step=ref.get("max_step"))


# --------------------------------------------------------------------------------------------
# Variants


@dataclass
class Variant:
    """The runs of one setting: eval returns as an array (seeds x common eval steps)."""

    name: str
    label: str
    steps: np.ndarray
    returns: np.ndarray
    seeds: list[int]
    complete: int
    dir: Path | None = None

    @property
    def n(self) -> int:
        return len(self.seeds)

    def final(self) -> np.ndarray:
        """Each seed's final performance: the mean of its last FINAL_EVALS evaluations."""
        return self.returns[:, -FINAL_EVALS:].mean(axis=1)

    def mean(self) -> np.ndarray:
        return self.returns.mean(axis=0)


def load_variant(vdir: Path, name: str | None = None, label: str | None = None, exclude: frozenset[Path] = frozenset()) -> Variant | None:
    """Reads `vdir/seed_*/eval.csv` (but the run folders in `exclude`); the curves are cut to the
    evaluation steps all seeds have."""
    runs = []
    complete = 0
    for run in sorted(vdir.glob("seed_*"), key=lambda p: int(p.name.split("_")[1]) if p.name.split("_")[1].isdigit() else 0):
        if not (run / "eval.csv").exists() or run.resolve() in exclude:
            continue
        rows = read_eval(run / "eval.csv")
        if not rows:
            continue
        head = read_header(run)
        complete += head.get("status") == "complete"
        runs.append((int(head.get("seed", rows[0]["seed"])), {r["step"]: r["reward"] for r in rows}))
    if not runs:
        return None
    common = sorted(set.intersection(*(set(r) for _, r in runs)))
    if not common:
        return None
    returns = np.array([[r[s] for s in common] for _, r in runs])
    return Variant(name or vdir.name, label or name or vdir.name, np.array(common), returns, [s for s, _ in runs], complete, vdir)


# --------------------------------------------------------------------------------------------
# Specs


@dataclass
class Spec:
    path: Path
    name: str
    figure: str | None
    title: str
    params: dict
    settings: list[dict]
    plot: dict
    claims: list[dict]
    profile: str
    variants: list[Variant] = field(default_factory=list)
    #: Variants this profile does not run (settings with `quick = false` under quick).
    skipped: list[str] = field(default_factory=list)
    #: Run folders left out because they hold a run other than the spec's: (folder, why).
    excluded: list[tuple[str, str]] = field(default_factory=list)

    @property
    def slug(self) -> str:
        return f"fig{self.figure}" if self.figure else self.name

    @property
    def out(self) -> Path:
        return Path(self.params.get("out") or f"results/{self.profile}/{self.name}")


def load_spec(path: Path, profile: str) -> Spec:
    raw = tomllib.loads(Path(path).read_text())
    params = dict(raw["run"])
    if profile == "quick":
        params.update(raw.get("quick", {}))
    return Spec(Path(path), raw["name"], raw.get("figure"), raw.get("title", raw["name"]), params, raw.get("settings", []), raw.get("plot", {}), raw.get("claims", []), profile)


class ToldNotFound(RuntimeError):
    """No `told` binary to ask for a spec's runs."""


#: The fields of a `told sweep --status` line that the plots read.
STATUS_FIELDS = ("spec", "variant", "variant_label", "seed", "dir", "state")


def find_told(told: str | None = None) -> str:
    """The `told` binary: `told`, else the one on PATH.

    Raises:
        ToldNotFound: there is none (the message says how to build it and put it on PATH).
    """
    found = told or shutil.which("told")
    if not found:
        raise ToldNotFound(
            "the runs of a spec (variants, folders, states) are `told sweep SPEC --status`'s, and there is no "
            "`told` on PATH: build it (scripts/bootstrap.sh, or cargo build --release -p told-cli) and put it "
            'on PATH (eval "$(scripts/bootstrap.sh --env)")'
        )
    return found


def sweep_status(spec: Spec, told: str | None = None) -> list[dict]:
    """`told sweep SPEC --status`: one dict a run of the spec under its profile, in the sweep's
    order: `spec`, `variant` (its folder's name), `setting`, `variant_label` (for plots), `seed`,
    `label`, `dir` and `state` (complete, resume, start, different: the folder holds a run
    other than the spec's, e.g. one made before its preset changed, with `why`; or skipped:
    a setting this profile does not run).

    Raises:
        ToldNotFound: no `told` binary.
        RuntimeError: `told` failed, or is too old to name the variants.
    """
    told = find_told(told)
    out = subprocess.run([told, "sweep", str(spec.path), "--profile", spec.profile, "--status"], capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"told sweep {spec.path} --status failed: {out.stderr.strip()}")
    lines = [json.loads(line) for line in out.stdout.splitlines() if line.strip()]
    missing = [k for k in STATUS_FIELDS if lines and k not in lines[0]]
    if missing:
        raise RuntimeError(f"`{told} sweep --status` does not name {', '.join(missing)}: it is older than these plots; rebuild it (cargo build --release -p told-cli)")
    return lines


def load_runs(spec: Spec, status: list[dict] | None = None, read_different: bool = False) -> Spec:
    """Reads the spec's runs, the variants and folders that `status` (`sweep_status`, asked when
    not given) names; folders holding other runs are left out (and listed in `spec.excluded`)
    unless `read_different`."""
    if status is None:
        status = sweep_status(spec)
    variants: dict[str, tuple[str, Path]] = {}
    skipped: list[str] = []
    for s in status:
        if s["state"] == "skipped":
            if s["variant"] not in skipped:
                skipped.append(s["variant"])
        else:
            variants.setdefault(s["variant"], (s["variant_label"], Path(s["dir"]).parent))
    spec.skipped = skipped
    spec.excluded = [] if read_different else [(s["dir"], s["why"]) for s in status if s["state"] == "different"]
    exclude = frozenset(Path(d).resolve() for d, _ in spec.excluded)
    spec.variants = [v for name, (label, vdir) in variants.items() if (v := load_variant(vdir, name, label, exclude))]
    return spec


def extra_runs(spec: Spec, root: Path = Path(".")) -> list[Variant]:
    """The `[[plot.runs]]` of a spec: other run folders drawn beside ours (LightZero's SEZ, the
    adapter's runs), each `dir` a variant folder (`dir/seed_N/eval.csv`) or a folder of them;
    missing ones are left out."""
    out = []
    for extra in spec.plot.get("runs", []):
        d = root / extra["dir"]
        if any(d.glob("seed_*")):
            dirs = [(d, extra["label"])]
        else:
            dirs = [(p, f"{extra['label']}: {p.name}") for p in sorted(d.glob("*")) if p.is_dir() and any(p.glob("seed_*"))]
        out += [v for p, label in dirs if (v := load_variant(p, p.name, label))]
    return out
