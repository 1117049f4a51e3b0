"""The paper's figures and the claims report, from run folders and experiment specs.

    python -m lightzero_adapter.plots benchmarks/fig*.toml benchmarks/beyond_*.toml --profile quick \\
        --figures results/figures --report results/README.md

For each spec (`benchmarks/*.toml`, see benchmarks/README.md) it reads the runs
`<out>/<variant>/seed_<N>/eval.csv` that `told sweep` wrote and draws one PNG: the mean eval
return over seeds against environment steps with a 95% percentile-bootstrap band (over seeds,
per evaluation step), the paper's own curves from `reference/` beside them (dashed, labelled as
the paper's), and a panel of the final performance as IQM with a 95% stratified-bootstrap CI
(rliable). Then it checks each of the spec's claims against the runs and writes the report table.

Reads only result files (run.json, eval.csv) and the reference files; nothing reads a plot.
Importable without torch (`scripts/plot_runs.py` loads this file alone).
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import shutil
import subprocess
import sys
import textwrap
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: Evaluations averaged into a run's final performance.
FINAL_EVALS = 3
#: Bootstrap resamples.
REPS = 2000
#: A return is held from the first evaluation at or above it after which at least this share of
#: the evaluations stay at or above it (as scripts/summarize_runs.py's default).
HOLD = 0.9


# --------------------------------------------------------------------------------------------
# Result files


def read_eval(path: Path) -> list[dict[str, float]]:
    """The rows of an eval.csv, as floats."""
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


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
        head = json.loads((run / "run.json").read_text()) if (run / "run.json").exists() else {}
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
# Statistics


def bootstrap_band(values: np.ndarray, rng: np.random.Generator, n: int = REPS) -> tuple[np.ndarray, np.ndarray]:
    """95% percentile-bootstrap CI of the mean over seeds (axis 0), per step."""
    idx = rng.integers(0, values.shape[0], size=(n, values.shape[0]))
    means = values[idx].mean(axis=1)
    return np.percentile(means, 2.5, axis=0), np.percentile(means, 97.5, axis=0)


def _rliable():
    """rliable's library and metrics. rliable 1.2 needs arch<8, whose import calls pandas 3's
    `deprecate_kwarg` in the pandas-2 form (old, new name); the wrapper maps that call for the
    duration of the import only."""
    import pandas.util._decorators as dec

    orig = dec.deprecate_kwarg

    def compat(*args, **kwargs):
        if args and isinstance(args[0], str):
            return orig(FutureWarning, *args, **kwargs)
        return orig(*args, **kwargs)

    dec.deprecate_kwarg = compat
    try:
        from rliable import library, metrics
    finally:
        dec.deprecate_kwarg = orig
    return library, metrics


def _quiet(f):
    """Runs f() without arch's FutureWarning about RandomState (rliable passes one)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        return f()


def iqm_with_ci(finals: dict[str, np.ndarray], reps: int = REPS, seed: int = 0) -> dict[str, tuple[float, float, float]]:
    """IQM of each variant's final returns (one task: runs x 1) with rliable's 95% stratified
    bootstrap CI: {name: (iqm, lo, hi)}."""
    library, metrics = _rliable()
    scores = {k: np.asarray(v, dtype=float).reshape(-1, 1) for k, v in finals.items() if len(v)}
    if not scores:
        return {}
    out = {}
    # rliable's stratified bootstrap draws its resamples from numpy's global generator (the
    # `random_state` it passes on goes unused), so each variant's CI is computed with that
    # generator seeded, and its state restored after: a variant's CI then depends on its own
    # runs only, not on the other variants of the call or on earlier draws.
    for k, v in scores.items():
        state = np.random.get_state()
        np.random.seed(seed)
        try:
            point, ci = _quiet(lambda: library.get_interval_estimates({k: v}, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=reps))
        finally:
            np.random.set_state(state)
        out[k] = (float(point[k][0]), float(ci[k][0][0]), float(ci[k][1][0]))
    return out


def first_reach(steps: np.ndarray, values: np.ndarray, threshold: float) -> float | None:
    """The first step whose value is at least `threshold`."""
    hit = np.nonzero(values >= threshold)[0]
    return float(steps[hit[0]]) if len(hit) else None


def first_held(steps: np.ndarray, values: np.ndarray, threshold: float, hold: float = HOLD, min_evals: int = FINAL_EVALS) -> float | None:
    """The first step at or above `threshold` from which at least `hold` of the evaluations stay
    at or above it, the last one included, over at least `min_evals` evaluations (reaching it
    at the last evaluation alone shows no holding)."""
    if len(values) == 0 or values[-1] < threshold:
        return None
    for i in range(len(values) - min_evals + 1):
        if values[i] >= threshold and np.mean(values[i:] >= threshold) >= hold:
            return float(steps[i])
    return None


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


def variant_names(params: dict, settings: list[dict], profile: str = "full") -> list[tuple[str, str]]:
    """(folder, label) of every variant the profile runs, named as `told sweep` names them
    (rust/told-cli/src/sweep.rs)."""
    return [(n, label) for n, label, s in _variants(params, settings) if profile != "quick" or s.get("quick", True)]


def _variants(params: dict, settings: list[dict]) -> list[tuple[str, str, dict]]:
    algos, tasks = params.get("algos", []), params.get("tasks", [])
    settings = settings or [{"name": "default"}]
    out = []
    for algo in algos:
        for task in tasks:
            for s in settings:
                parts = []
                if len(algos) > 1:
                    parts.append(algo)
                if len(tasks) > 1:
                    parts.append(task.replace(":", "_"))
                if len(settings) > 1 or not parts:
                    parts.append(s["name"])
                label = s.get("label") or (algo if len(algos) > 1 and len(settings) == 1 else s["name"])
                if s["name"] == "default" and len(algos) == 1:
                    label = algo
                out.append(("_".join(parts), label, s))
    return out


def load_spec(path: Path, profile: str) -> Spec:
    raw = tomllib.loads(Path(path).read_text())
    params = dict(raw["run"])
    if profile == "quick":
        params.update(raw.get("quick", {}))
    return Spec(Path(path), raw["name"], raw.get("figure"), raw.get("title", raw["name"]), params, raw.get("settings", []), raw.get("plot", {}), raw.get("claims", []), profile)


def sweep_status(spec: Spec, told: str | None = None) -> list[dict] | None:
    """`told sweep SPEC --status`: each run's folder and state ("different" when the folder holds
    a run that does not match the spec, e.g. one made before its preset changed); None without
    a `told` binary (then every run folder is read)."""
    told = told or shutil.which("told")
    if not told:
        return None
    out = subprocess.run([told, "sweep", str(spec.path), "--profile", spec.profile, "--status"], capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"told sweep {spec.path} --status failed: {out.stderr.strip()}")
    return [json.loads(line) for line in out.stdout.splitlines() if line.strip()]


def load_runs(spec: Spec, status: list[dict] | None = None) -> Spec:
    """Reads the spec's runs; `status` (`sweep_status`) leaves out folders holding other runs."""
    names = variant_names(spec.params, spec.settings, spec.profile)
    spec.skipped = [n for n, _, _ in _variants(spec.params, spec.settings) if n not in dict(names)]
    spec.excluded = [(s["dir"], s["why"]) for s in status or [] if s["state"] == "different"]
    exclude = frozenset(Path(d).resolve() for d, _ in spec.excluded)
    spec.variants = [v for name, label in names if (v := load_variant(spec.out / name, name, label, exclude))]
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


# --------------------------------------------------------------------------------------------
# Figures


def plot_spec(spec: Spec, out_png: Path, root: Path = Path(".")) -> Path:
    """Draws one spec's figure: curves (ours with bands, the paper's dashed) and final IQMs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(0)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.5), gridspec_kw={"width_ratios": [3, 1]})
    colors = {}
    for v in spec.variants:
        line, = ax.plot(v.steps, v.mean(), label=f"ours: {v.label} ({v.n} seeds)")
        colors[v.name] = line.get_color()
        if v.n > 1:
            lo, hi = bootstrap_band(v.returns, rng)
            ax.fill_between(v.steps, lo, hi, color=line.get_color(), alpha=0.2)
    extras = extra_runs(spec, root)
    for v in extras:
        line, = ax.plot(v.steps, v.mean(), linestyle="-.", label=f"{v.label} ({v.n} seeds)")
        colors[f"extra:{v.label}"] = line.get_color()
        if v.n > 1:
            lo, hi = bootstrap_band(v.returns, rng)
            ax.fill_between(v.steps, lo, hi, color=line.get_color(), alpha=0.15)
    for ref in spec.plot.get("reference", []):
        try:
            s, y = read_reference(ref, root)
        except (OSError, StopIteration, ValueError) as e:
            print(f"plots: {spec.name}: cannot read the reference {ref['file']}: {e}", file=sys.stderr)
            continue
        ours_max = max((v.steps[-1] for v in spec.variants), default=None)
        # In the colour of the variant it corresponds to (`variant = "..."`), when that has runs.
        style = {"color": colors[ref["variant"]]} if ref.get("variant") in colors else {}
        ax.plot(s, y, linestyle="--", linewidth=1, alpha=0.8, label=f"{ref['label']} (the paper's / published curve)", **style)
        if ours_max is not None and len(s) and s[-1] > 4 * ours_max:
            ax.axvline(ours_max, color="grey", linewidth=0.8, linestyle=":")
    for h in spec.plot.get("hline", []):
        ax.axhline(h["y"], color="grey", linewidth=0.8, linestyle=":", label=h["label"])
    ax.set_xlabel(spec.plot.get("xlabel", "environment steps"))
    ax.set_ylabel(spec.plot.get("ylabel", "eval return"))
    note = spec.params.get("note", "")
    sub = "\n".join(textwrap.wrap(f"{spec.profile}: {note}", 110)) if note else ""
    ax.set_title(f"{spec.title}\n{sub}" if sub else spec.title, fontsize=9)
    ax.grid(alpha=0.3)
    if not spec.variants:
        ax.text(0.5, 0.5, "no runs yet", transform=ax.transAxes, ha="center", va="center", color="grey")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="best")
    # Ours, then the other harnesses' runs (their final IQM over their own seeds and steps).
    panel = {v.name: v for v in spec.variants} | {f"extra:{v.label}": v for v in extras}
    iqm = iqm_with_ci({k: v.final() for k, v in panel.items()})
    names = [k for k in panel if k in iqm]
    for i, n in enumerate(names):
        m, lo, hi = iqm[n]
        bx.barh(i, hi - lo, left=lo, height=0.5, color=colors[n], alpha=0.5)
        bx.plot([m], [i], "k|", markersize=14)
    bx.set_yticks(range(len(names)), [panel[n].label for n in names], fontsize=7)
    bx.set_ylim(-0.75, max(len(names), 2) - 0.25)
    bx.set_xlabel(f"final return: IQM, 95% CI\n(mean of last {FINAL_EVALS} evals a seed)", fontsize=8)
    bx.grid(alpha=0.3, axis="x")
    fig.tight_layout()
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png


def plot_dir(root: Path, out_png: Path, refs: list[tuple[str, Path]], title: str = "") -> Path:
    """Plots every `<root>/<variant>/seed_N` beside reference CSVs (scripts/plot_runs.py)."""
    variants = [v for p in sorted(root.iterdir()) if p.is_dir() and (v := load_variant(p))]
    spec = Spec(root, root.name, None, title, {}, [], {"reference": [{"label": label, "file": str(path)} for label, path in refs]}, [], "runs", variants)
    return plot_spec(spec, out_png)


# --------------------------------------------------------------------------------------------
# Claims


@dataclass
class Verdict:
    holds: str  # "holds" | "does not hold" | "inconclusive" | "not tested" | "not run"
    text: str


def _fmt(x: float | None) -> str:
    return "never" if x is None else f"{x:,.0f}"


def _ci(t: tuple[float, float, float]) -> str:
    return f"{t[0]:.1f} [{t[1]:.1f}, {t[2]:.1f}]"


def check_claim(claim: dict, spec: Spec, root: Path = Path(".")) -> Verdict:
    """Tests one claim of a spec against its runs; the sentence says what the runs show."""
    test = claim["test"]
    if test == "untested":
        return Verdict("not tested", claim.get("why", ""))
    by_name = {v.name: v for v in spec.variants}
    wanted = claim.get("variants", ["*"])
    skipped = [n for n in wanted if n in spec.skipped]
    if skipped:
        # Settings this profile does not run: the claim is checked on the others.
        note = f" ({', '.join(skipped)}: not run under --{spec.profile})"
        wanted = [n for n in wanted if n not in spec.skipped]
        also = [p for p in claim.get("also", []) if not set(p) & set(spec.skipped)]
        if test == "similar" and len(wanted) < 2 and also:
            wanted, also = also[0], also[1:]
        if not wanted or (test == "similar" and len(wanted) < 2):
            return Verdict("not run", f"its runs are not part of --{spec.profile}{note}")
        v = check_claim({**claim, "variants": wanted, "also": also}, Spec(**{**spec.__dict__, "skipped": []}), root)
        return Verdict(v.holds, v.text + note)
    vs = list(spec.variants) if wanted == ["*"] else [by_name[n] for n in wanted if n in by_name]
    if not vs or (wanted != ["*"] and len(vs) < len(wanted)):
        missing = [n for n in wanted if n not in by_name]
        return Verdict("not run", f"no runs yet for {', '.join(missing) or 'this figure'}")
    seeds = "/".join(str(v.n) for v in vs)
    last = max(v.steps[-1] for v in vs)
    span = f"({seeds} seeds, to {last:,.0f} env steps)"
    if "min_steps" in claim and last < claim["min_steps"]:
        iqm = iqm_with_ci({v.name: v.final() for v in vs})
        shown = "; ".join(f"{v.label} {_ci(iqm[v.name])}" for v in vs)
        return Verdict("inconclusive", f"our runs end at {last:,.0f} env steps, the claim is about {claim['min_steps']:,}+; final IQM so far {shown} {span}")
    thr = claim.get("threshold")
    if test in ("reaches", "holds"):
        parts, ok = [], True
        for v in vs:
            first = first_reach(v.steps, v.mean(), thr)
            if test == "reaches":
                good = first is not None and ("by" not in claim or first <= claim["by"])
                parts.append(f"{v.label}: mean first >= {thr:g} at {_fmt(first)}")
            else:
                held = first_held(v.steps, v.mean(), thr)
                good = held is not None
                parts.append(f"{v.label}: first >= {thr:g} at {_fmt(first)}, held from {_fmt(held)}, final mean {v.mean()[-1]:.1f}")
            ok &= good
        by = f" (the claim: by {claim['by']:,})" if "by" in claim else ""
        return Verdict("holds" if ok else "does not hold", "; ".join(parts) + by + f" {span}")
    iqm = iqm_with_ci({v.name: v.final() for v in vs})
    if test == "similar":
        pairs = [wanted] + claim.get("also", [])
        parts, verdicts = [], []
        for a, b in pairs:
            if a not in by_name or b not in by_name:
                continue
            if a not in iqm or b not in iqm:
                iqm.update(iqm_with_ci({n: by_name[n].final() for n in (a, b)}))
            ia, ib = iqm[a], iqm[b]
            overlap = ia[1] <= ib[2] and ib[1] <= ia[2]
            verdicts.append(overlap)
            parts.append(f"final IQM {by_name[a].label} {_ci(ia)} vs {by_name[b].label} {_ci(ib)}: CIs {'overlap' if overlap else 'do not overlap'}")
        return Verdict("holds" if all(verdicts) else "does not hold", "; ".join(parts) + f" {span}")
    if test in ("lowest", "not_worse"):
        a, rest = vs[0], vs[1:]
        ia = iqm[a.name]
        others = {v.name: iqm[v.name] for v in rest}
        shown = f"final IQM {a.label} {_ci(ia)}; " + ", ".join(f"{v.label} {_ci(others[v.name])}" for v in rest)
        if test == "lowest":
            if all(ia[2] < o[1] for o in others.values()):
                return Verdict("holds", shown + f": the lowest, CIs apart {span}")
            if all(ia[0] <= o[0] for o in others.values()):
                return Verdict("inconclusive", shown + f": the lowest point estimate, CIs overlap {span}")
            return Verdict("does not hold", shown + f": not the lowest {span}")
        if any(ia[2] < o[1] for o in others.values()):
            return Verdict("does not hold", shown + f": worse, CIs apart {span}")
        if all(ia[0] >= o[0] for o in others.values()):
            return Verdict("holds", shown + f" {span}")
        return Verdict("inconclusive", shown + f": lower point estimate, CIs overlap {span}")
    if test == "below":
        v = vs[0]
        t = iqm[v.name]
        shown = f"final IQM {v.label} {_ci(t)}, best mean eval {v.mean().max():.1f}"
        if t[2] < thr:
            return Verdict("holds", shown + f" (below {thr:g}) {span}")
        if t[0] >= thr:
            return Verdict("does not hold", shown + f": it learns (at least {thr:g}) {span}")
        return Verdict("inconclusive", shown + f": the CI spans {thr:g} {span}")
    if test == "improves":
        v = vs[0]
        t = iqm[v.name]
        start = float(v.mean()[0])
        shown = f"first evaluation {start:.1f}, final IQM {_ci(t)}"
        if t[1] > start:
            return Verdict("holds", shown + f" {span}")
        return Verdict("does not hold" if t[2] < start else "inconclusive", shown + f" {span}")
    if test == "faster_than_reference":
        ref = next(r for r in spec.plot.get("reference", []) if r["label"] == claim["reference"])
        rs, ry = read_reference(ref, root)
        theirs = first_reach(rs, ry, thr)
        parts, ok = [], True
        for v in vs:
            ours = first_reach(v.steps, v.mean(), thr)
            ok &= ours is not None and (theirs is None or ours < theirs)
            parts.append(f"{v.label} first >= {thr:g} at {_fmt(ours)}")
        return Verdict("holds" if ok else "does not hold", "; ".join(parts) + f"; {claim['reference']} at {_fmt(theirs)} (its log ends at {rs[-1]:,.0f}) {span}")
    raise ValueError(f"{spec.path}: unknown claim test {test!r}")


# --------------------------------------------------------------------------------------------
# The report

REPORT_HEAD = """# Results

Written by `scripts/run_ablations.sh --{profile}` (`python -m lightzero_adapter.plots ... --profile {profile}`)
from the runs' files; rerunning regenerates every figure and this page. Curves: mean eval return
over seeds against environment steps, with a 95% bootstrap confidence band (over seeds); the
paper's own curves (one seed each, `reference/`) are drawn dashed beside ours. Final
performance: each seed's mean of its last {final} evaluations, aggregated as the IQM with a 95%
stratified-bootstrap CI (rliable). A claim "holds" when our runs show it by the test named in its
spec (`benchmarks/<figure>.toml`, `[[claims]]`): `reaches` (the mean curve first at or above the
threshold, by the step the claim names), `holds` (reached and held: from then on at least
{hold:.0%} of the evaluations, the last {final} or more, stay at or above it), `similar` (the final
IQMs' CIs overlap), `lowest` / `not_worse` / `below` / `improves` (by the IQM CIs); "inconclusive"
when they cannot tell (too short, CIs overlap); "not run" when the runs are missing.

{caveat}

## The paper's claims

| figure | claim (source) | what our runs show | holds? |
|---|---|---|---|
"""

QUICK_CAVEAT = """**These are `--quick` runs**: CPU-sized presets (`cpu`, `zero`), 1-5 seeds and far fewer
env steps than the paper (each figure's title and section say how many and what differs);
BipedalWalker and dog-run in particular run about a thousand steps, enough to exercise the
pipeline and nothing more, and some ablation settings are left out. A verdict here is about
these short runs, not the paper's settings: those are `scripts/run_ablations.sh --full`
(GPU-sized)."""


def write_report(specs: list[Spec], figures: dict[str, Path], out: Path, profile: str, root: Path = Path("."), extra: str = "") -> str:
    rel = lambda p: Path(p).resolve().relative_to(out.parent.resolve()).as_posix() if Path(p).resolve().is_relative_to(out.parent.resolve()) else str(p)  # noqa: E731
    text = REPORT_HEAD.format(profile=profile, final=FINAL_EVALS, hold=HOLD, caveat=QUICK_CAVEAT if profile == "quick" else "")
    paper = [s for s in specs if s.figure]
    beyond = [s for s in specs if not s.figure]
    for s in paper:
        for c in s.claims:
            v = check_claim(c, s, root)
            text += f"| [{s.figure}]({rel(figures[s.slug])}) | {c['claim']} ({c.get('source', '')}) | {v.text} | **{v.holds}** |\n"
    if beyond:
        text += "\n## Beyond the paper\n\n| runs | question | what our runs show | holds? |\n|---|---|---|---|\n"
        for s in beyond:
            for c in s.claims:
                v = check_claim(c, s, root)
                text += f"| [{s.name}]({rel(figures[s.slug])}) | {c['claim']} | {v.text} | **{v.holds}** |\n"
    text += "\n## Figures\n"
    for s in specs:
        text += f"\n### {s.title}\n\n"
        if s.params.get("note"):
            text += f"{profile}: {s.params['note']}; runs in `{s.out}` (spec `{s.path.as_posix()}`).\n\n"
        if s.variants:
            iqm = iqm_with_ci({v.name: v.final() for v in s.variants})
            text += "| variant | seeds (complete) | last step | final IQM [95% CI] | best mean eval |\n|---|---|---|---|---|\n"
            for v in s.variants:
                text += f"| {v.label} | {v.n} ({v.complete}) | {v.steps[-1]:,.0f} | {_ci(iqm[v.name])} | {v.mean().max():.1f} |\n"
            text += "\n"
        else:
            text += "No runs yet.\n\n"
        if s.excluded:
            text += f"Left out: {len(s.excluded)} run folders that hold a run other than this spec's (`told sweep {s.path.as_posix()} --status`):\n\n"
            text += "".join(f"- {why}\n" for _, why in s.excluded) + "\n"
        text += f"![{s.title}]({rel(figures[s.slug])})\n"
    text += extra
    out.write_text(text)
    return text


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("specs", type=Path, nargs="+")
    ap.add_argument("--profile", choices=["quick", "full"], default="full")
    ap.add_argument("--figures", type=Path, default=Path("results/figures"))
    ap.add_argument("--report", type=Path, default=None, help="write the claims report here (Markdown)")
    ap.add_argument("--append", type=Path, default=None, help="a Markdown file appended to the report")
    ap.add_argument("--no-status", action="store_true", help="read every run folder, without asking `told sweep --status` which match their spec")
    args = ap.parse_args(argv)
    specs = []
    for p in args.specs:
        spec = load_spec(p, args.profile)
        status = None if args.no_status else sweep_status(spec)
        if status is None and not args.no_status:
            print("plots: no told binary on PATH: every run folder is read, matching its spec or not", file=sys.stderr)
        specs.append(load_runs(spec, status))
    figures = {}
    for s in specs:
        figures[s.slug] = plot_spec(s, args.figures / f"{s.slug}.png")
        print(f"wrote {figures[s.slug]} ({sum(v.n for v in s.variants)} runs)")
    if args.report:
        extra = args.append.read_text() if args.append and args.append.exists() else ""
        write_report(specs, figures, args.report, args.profile, extra=extra)
        print(f"wrote {args.report}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
