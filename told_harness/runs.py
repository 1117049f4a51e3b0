"""Reading run folders, experiment specs and reference curves.

A run folder holds (written by ``rust/told-core/src/results.rs``: ``told train``, and the runs
driven from Python through the extension's ``RunWriter``):

- ``run.json``: the header (config, seed, git revision, machine, start and end time, status);
- ``eval.csv``: one row per evaluation, ``step,reward,seed`` first (TD-MPC2's published format),
  then ``reward_std,reward_min,reward_max,episodes,wall_s,updates`` (``updates``: gradient
  updates before the evaluation, empty where the writer did not know them; files from before
  the column have the first eight);
- ``train.jsonl``: one JSON object per line of training metrics.

A spec's runs are ``<out>/<variant>/seed_<N>``; which variants a spec has, their folders,
labels and states are ``told sweep SPEC --status``'s (rust/told-cli/src/sweep.rs names them),
read by :func:`sweep_status`, never computed here. Only complete runs of the spec's seeds are
read (the others are counted, :attr:`Spec.left_out`); final performance is averaged over a window
of evaluations every compared run has (:func:`common_window`).

``told sweep --verify`` writes ``results/verify/<spec name>.json`` (read by
:func:`read_verification`).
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

from .stats import Window, final_window

#: The columns of ``eval.csv``, in order.
EVAL_COLUMNS = ("step", "reward", "seed", "reward_std", "reward_min", "reward_max", "episodes", "wall_s", "updates")


# --------------------------------------------------------------------------------------------
# Run folders


def read_eval(path: str | Path) -> list[dict[str, float]]:
    """The rows of an ``eval.csv`` (told's or TD-MPC2's: at least ``step,reward,seed``), as floats;
    an empty field (``updates`` a writer did not know) is left out of its row.

    Raises:
        ValueError: the file's first columns are not ``step,reward,seed``.
    """
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        if list(reader.fieldnames or [])[:3] != ["step", "reward", "seed"]:
            raise ValueError(f"{path}: not an eval.csv (columns {reader.fieldnames}; expected step,reward,seed first)")
        return [{k: float(v) for k, v in row.items() if v not in ("", None)} for row in reader]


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


def short_rev(rev: str | None) -> str:
    """A build as `git log --oneline` names it: a commit's first 7 digits (and `-dirty`)."""
    if not rev:
        return "unknown"
    dirty = rev.endswith("-dirty")
    base = rev.removesuffix("-dirty")
    return (base[:7] if len(base) >= 7 and all(c in "0123456789abcdef" for c in base) else base) + ("-dirty" if dirty else "")


def read_reference(ref: dict, root: Path) -> tuple[np.ndarray, np.ndarray]:
    path = root / ref["file"]
    if ref.get("format") == "lightzero_collector_log":
        s, y = read_lightzero_collector_log(path)
        keep = s <= ref["max_step"] if ref.get("max_step") is not None else np.ones(len(s), bool)
        return s[keep], y[keep]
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
    #: Per seed (in `seeds`' order): its run folder, its build (run.json's `git_revision`) and
    #: its random seed steps (run.json's config.agent.seed_steps, else derived.seed_steps).
    run_dirs: list[Path] = field(default_factory=list)
    revisions: list[str] = field(default_factory=list)
    seed_steps: list[float | None] = field(default_factory=list)
    #: Run folders not read: (folder, "incomplete" | "outside", why).
    left_out: list[tuple[str, str, str]] = field(default_factory=list)
    #: The evaluation steps `final()` averages when given none (set by `load_runs` and
    #: `extra_runs` to the window all of a figure's runs have); None: this variant's own window.
    window: np.ndarray | None = None
    #: False for `[[plot.runs]]` drawn for context only (`compare = false`: other steps, other
    #: settings): no final-return panel, no window shared with the figure's runs.
    compared: bool = True
    #: The gradient updates made before each evaluation (seeds x steps, eval.csv's `updates`;
    #: NaN where a run's file has none), or None when no run has the column.
    updates: np.ndarray | None = None

    @property
    def n(self) -> int:
        return len(self.seeds)

    @property
    def max_seed_steps(self) -> float:
        return max((s for s in self.seed_steps if s is not None), default=0.0)

    def own_window(self, final_from: float | None = None) -> Window:
        """The final window of this variant alone (see `stats.final_window`)."""
        return final_window(self.steps, self.max_seed_steps, final_from)

    def at(self, steps) -> np.ndarray:
        """The returns (seeds x len(steps)) at these evaluation steps (all of them must be this
        variant's)."""
        idx = [int(np.nonzero(self.steps == s)[0][0]) for s in steps]
        return self.returns[:, idx]

    def final(self, steps=None) -> np.ndarray:
        """Each seed's final performance: the mean of its evaluations at `steps` (default: the
        window set on the variant, else its own: the last FINAL_EVALS evaluations after step 0
        and the seed steps). Empty when the window is."""
        if steps is None:
            steps = self.window if self.window is not None else self.own_window().steps
        if len(steps) == 0:
            return np.empty(0)
        return self.at(steps).mean(axis=1)

    def mean(self) -> np.ndarray:
        return self.returns.mean(axis=0)


def _seed_steps(head: dict) -> float | None:
    cfg = head.get("config") or {}
    agent = cfg.get("agent") if isinstance(cfg.get("agent"), dict) else {}
    for v in (agent.get("seed_steps"), (head.get("derived") or {}).get("seed_steps")):
        if v is not None:
            return float(v)
    return None


def _folder_seed(run: Path) -> int | None:
    tail = run.name.split("_", 1)[1] if "_" in run.name else ""
    return int(tail) if tail.isdigit() else None


def _protocol(head: dict) -> tuple[float | None, float | None]:
    """The evaluation interval and the last env step of a run whose evaluations follow its own
    collects: run.json's `protocol.eval_every` and `protocol.max_env_step`, written by
    `python -m lightzero_adapter.sez` (told's runs evaluate on the grid and have neither)."""
    p = head.get("protocol") or {}
    every, last = p.get("eval_every"), p.get("max_env_step")
    return (float(every) if every else None), (float(last) if last else None)


def on_grid(returns: dict[float, float], every: float, last: float | None = None) -> dict[float, float]:
    """A run's evaluations (step -> return) placed on the grid of multiples of `every`.

    LightZero evaluates after the first collect that reaches each multiple of ``eval_every``
    (``lightzero_adapter/sez.py``), at the env step that collect reached: 539 for 500, and,
    once CartPole episodes last 500 steps, one collect of 8 episodes can pass several multiples.
    Runs with evaluations off the grid are read this way: each evaluation is labelled with the
    multiple it was triggered by (the largest at or below its step: it stands for "the first
    evaluation after that many steps"), and a multiple a collect stepped over carries the
    previous evaluation forward (what the policy was last measured at). The run's final
    evaluation, which comes after the collect that passed `last` (its `max_env_step`), is
    labelled `last`, where told's runs end. Runs on the grid (all of told's) are returned
    unchanged."""
    if every <= 0 or all(s % every == 0 for s in returns):
        return returns
    labelled: dict[float, float] = {}
    for s in sorted(returns):
        g = float(s // every * every)
        labelled.setdefault(g if last is None else min(g, last), returns[s])
    out: dict[float, float] = {}
    prev = None
    g = 0.0
    top = max(labelled)
    while g <= top:
        prev = labelled.get(g, prev)
        if prev is not None:
            out[g] = prev
        g += every
    return out


def load_variant(
    vdir: Path,
    name: str | None = None,
    label: str | None = None,
    exclude: frozenset[Path] = frozenset(),
    seeds: list[int] | None = None,
    complete_only: bool = True,
    left_out: list[tuple[str, str, str]] | None = None,
) -> Variant | None:
    """Reads `vdir/seed_*/eval.csv` (but the run folders in `exclude`); the curves are cut to the
    evaluation steps all seeds have, after placing each run's evaluations on its `eval_every`
    grid where they are off it (`on_grid`). Left out: runs whose run.json status is not "complete"
    (unless not `complete_only`) and, when `seeds` is given, runs of other seeds; each is
    appended to `left_out` (when given) and to the variant's, as (folder, "incomplete" or
    "outside", why)."""
    runs = []
    updates: list[dict[float, float]] = []
    left_out = [] if left_out is None else left_out
    first = len(left_out)
    complete = 0
    for run in sorted(vdir.glob("seed_*"), key=lambda p: _folder_seed(p) or 0):
        if run.resolve() in exclude or not ((run / "eval.csv").exists() or (run / "run.json").exists()):
            continue
        head = read_header(run)
        rows = read_eval(run / "eval.csv") if (run / "eval.csv").exists() else []
        seed = head.get("seed", rows[0]["seed"] if rows else _folder_seed(run))
        seed = int(seed) if seed is not None else None
        if seeds is not None and seed not in seeds:
            left_out.append((str(run), "outside", f"{run.name}: seed {seed} is not one of the spec's seeds ({', '.join(map(str, seeds))})"))
            continue
        status = head.get("status")
        if complete_only and status != "complete":
            left_out.append((str(run), "incomplete", f"{run.name}: status {status or 'unknown (no run.json)'}"))
            continue
        if not rows:
            continue
        complete += status == "complete"
        curve = {r["step"]: r["reward"] for r in rows}
        counted = {r["step"]: r["updates"] for r in rows if "updates" in r}
        every, last = _protocol(head)
        if every is not None:
            curve = on_grid(curve, every, last)
            counted = on_grid(counted, every, last) if counted else counted
        runs.append((seed if seed is not None else int(rows[0]["seed"]), curve, run, head))
        updates.append(counted)
    v = None
    if runs:
        common = sorted(set.intersection(*(set(r) for _, r, _, _ in runs)))
        if common:
            returns = np.array([[r[s] for s in common] for _, r, _, _ in runs])
            counts = np.array([[u.get(s, np.nan) for s in common] for u in updates]) if any(updates) else None
            v = Variant(
                name or vdir.name, label or name or vdir.name, np.array(common), returns, [s for s, *_ in runs], complete, vdir,
                run_dirs=[d for _, _, d, _ in runs],
                revisions=[str(h.get("git_revision") or "unknown") for *_, h in runs],
                seed_steps=[_seed_steps(h) for *_, h in runs],
                left_out=left_out[first:],
                updates=counts,
            )
    return v


def common_window(variants: list[Variant], final_from: float | None = None) -> Window:
    """The final window for comparing `variants`: among the evaluation steps all of them have,
    after every run's seed steps (see `stats.final_window`)."""
    if not variants:
        return final_window([], None, final_from)
    common = sorted(set.intersection(*(set(v.steps.tolist()) for v in variants)))
    return final_window(common, max(v.max_seed_steps for v in variants), final_from, last=max(float(v.steps[-1]) for v in variants))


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
    #: The seeds the spec's settings were tuned on (its `[tuning]` table's `seeds`; None: the
    #: spec does not say), and what was tuned (`what`).
    tuning_seeds: list[int] | None = None
    tuning_what: str = ""
    #: Run folders not read: incomplete runs and seeds outside the spec's, (folder, kind, why).
    left_out: list[tuple[str, str, str]] = field(default_factory=list)
    #: The final window of the figure: the evaluations all its runs have (`load_runs`, and
    #: `extra_runs` once the other harnesses' runs are read).
    window: Window | None = None

    @property
    def slug(self) -> str:
        return f"fig{self.figure}" if self.figure else self.name

    @property
    def final_from(self) -> float | None:
        """`[plot]`'s `final_from`: the env step the final window starts at (None: the default)."""
        v = self.plot.get("final_from")
        return None if v is None else float(v)

    @property
    def seeds(self) -> list[int] | None:
        """The seeds the spec runs under its profile."""
        s = self.params.get("seeds")
        return None if s is None else [int(x) for x in s]

    @property
    def out(self) -> Path:
        default = f"runs/fresh/{self.name}" if self.profile == "fresh" else f"results/{self.profile}/{self.name}"
        return Path(self.params.get("out") or default)


def load_spec(path: Path, profile: str) -> Spec:
    raw = tomllib.loads(Path(path).read_text())
    params = dict(raw["run"])
    # quick: [run] with [quick] on top (the committed CPU-sized runs); fresh: [quick] with [fresh]
    # on top (the from-scratch reproduction of `run_ablations.sh --quick`, outside results/).
    if profile in ("quick", "fresh"):
        params.update(raw.get("quick", {}))
    if profile == "fresh":
        params.pop("out", None)
        params.pop("note", None)
        params.update(raw.get("fresh", {}))
    spec = Spec(Path(path), raw["name"], raw.get("figure"), raw.get("title", raw["name"]), params, raw.get("settings", []), raw.get("plot", {}), raw.get("claims", []), profile)
    tuning = raw.get("tuning")
    if tuning is not None:
        seeds = tuning.get("seeds", [])
        if not isinstance(seeds, list) or not all(isinstance(x, int) for x in seeds):
            raise ValueError(f"{path}: [tuning] seeds must be a list of integers, not {seeds!r}")
        spec.tuning_seeds = list(seeds)
        spec.tuning_what = str(tuning.get("what", ""))
    return spec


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
    spec.left_out = []
    spec.variants = [v for name, (label, vdir) in variants.items() if (v := load_variant(vdir, name, label, exclude, seeds=spec.seeds, left_out=spec.left_out))]
    _set_window(spec, spec.variants)
    return spec


def _set_window(spec: Spec, variants: list[Variant]) -> None:
    spec.window = common_window(variants, spec.final_from)
    for v in variants:
        v.window = spec.window.steps


def extra_runs(spec: Spec, root: Path = Path("."), left_out: list[tuple[str, str, str]] | None = None) -> list[Variant]:
    """The `[[plot.runs]]` of a spec: other run folders drawn beside ours (LightZero's SEZ, the
    adapter's runs), each `dir` a variant folder (`dir/seed_N/eval.csv`) or a folder of them;
    missing ones are left out, and so are incomplete runs (appended to `left_out`). Any seeds
    (theirs are not the spec's).

    When there are any, sets the final window of the spec's variants and of these to the
    evaluations all of them have (`spec.window`): a panel of their final returns then compares
    them at equal env steps. An entry with `compare = false` (context: runs of other lengths or
    settings, such as the tuning seeds' runs) is drawn only: it takes no part in that window and
    keeps its own (`Variant.compared` is False)."""
    out = []
    compared = []
    for extra in spec.plot.get("runs", []):
        d = root / extra["dir"]
        if any(d.glob("seed_*")):
            dirs = [(d, extra["label"])]
        else:
            dirs = [(p, f"{extra['label']}: {p.name}") for p in sorted(d.glob("*")) if p.is_dir() and any(p.glob("seed_*"))]
        loaded = [v for p, label in dirs if (v := load_variant(p, p.name, label, left_out=left_out))]
        if not extra.get("compare", True):
            for v in loaded:
                v.compared = False
        else:
            compared += loaded
        out += loaded
    if compared:
        _set_window(spec, list(spec.variants) + compared)
    return out


# --------------------------------------------------------------------------------------------
# Verification (`told sweep --verify`)

#: A verified run's status.
VERIFY_STATUSES = ("reproduced", "differs", "cannot be checked")


@dataclass
class Verification:
    """`results/verify/<spec>.json`: the build `revision` reran the first `k` evaluations of each
    run (`runs`: dicts with `dir`, `status` (one of VERIFY_STATUSES), `step` (where a run that
    differs first differs, else None), `why` and `build`, the committed run's build; "" when the
    file does not say)."""

    revision: str
    k: int | None
    runs: list[dict]
    path: Path | None = None

    def count(self, status: str) -> int:
        return sum(r["status"] == status for r in self.runs)


def verify_path(spec: Spec, root: Path = Path(".")) -> Path:
    """Where `told sweep --verify` writes a spec's verification."""
    return root / "results" / "verify" / f"{spec.name}.json"


def read_verification(path: str | Path) -> Verification | None:
    """A `told sweep --verify` file (None when there is none).

    Raises:
        ValueError: the file is not of that format (the message says what is wrong).
    """
    path = Path(path)
    if not path.exists():
        return None
    try:
        raw = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not JSON ({e})") from e
    if not isinstance(raw, dict) or not isinstance(raw.get("revision"), str) or not isinstance(raw.get("runs"), list):
        raise ValueError(f"{path}: expected {{\"revision\": ..., \"k\": ..., \"runs\": [...]}}")
    runs = []
    for i, r in enumerate(raw["runs"]):
        if not isinstance(r, dict) or r.get("status") not in VERIFY_STATUSES:
            raise ValueError(f"{path}: runs[{i}]: status must be one of {', '.join(VERIFY_STATUSES)}, not {r.get('status') if isinstance(r, dict) else r!r}")
        step = r.get("step")
        runs.append({"dir": str(r.get("dir", "")), "status": r["status"], "step": None if step is None else float(step), "why": str(r.get("why") or ""), "build": str(r.get("build") or "")})
    k = raw.get("k")
    return Verification(raw["revision"], None if k is None else int(k), runs, path)
