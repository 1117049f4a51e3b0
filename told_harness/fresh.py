"""A fresh reproduction set beside the committed runs: does the from-scratch run lie within the
committed seeds' band?

`scripts/run_ablations.sh --quick` trains a small reproduction of every spec from scratch, its
`fresh` profile (`[run]`, then `[quick]`, then `[fresh]` on top; `told sweep SPEC --profile
fresh`, runs in `runs/fresh/<spec>/<variant>/seed_<N>`, not tracked by git). This module sets
each fresh variant against the committed runs of the same variant under the `quick` profile:

- the **band** is the min-max range across the committed seeds at each evaluation step (with the
  2-5 seeds of the committed runs a percentile band is that range anyway);
- only the evaluation steps both have are compared (the fresh runs are shorter);
- several fresh seeds are compared by their mean curve (usually there is one);
- the verdict: **within** when the fresh curve's mean over the last `FINAL_EVALS` shared (after step 0 and the seeding)
  evaluations lies inside the range of the committed seeds' means over the same evaluations
  *and* more than half of the shared steps are inside the band; otherwise **outside (above)** or
  **outside (below)** (the window's side, or where most of the outside steps are); **no shared
  steps** when the fresh runs have no evaluation step the committed ones have; **no committed
  runs**; **not run** (no fresh runs yet: not an error).

`compare` gives one `Row` a variant, `markdown` the report's section, `plot_fresh` the figure
(the committed band shaded with its mean, the fresh curves on top, and beside them the verdict's
window means). `python -m told_harness.plots ... --fresh` draws and reports all of it.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import plots
from .claims import fmt_seeds
from .runs import Spec, Variant, load_runs, load_spec, short_rev, sweep_status
from .stats import FINAL_EVALS, final_window

#: The verdicts, in the order the report explains them.
VERDICTS = ("within", "outside (above)", "outside (below)", "no shared steps", "no committed runs", "not run")

SECTION = "## Fresh reproduction against the committed runs"


@dataclass
class Row:
    """One variant of one spec: its fresh runs against its committed runs."""

    figure: str  # the paper's figure ("B"), or the spec's name for the specs beyond the paper
    slug: str
    variant: str
    label: str
    committed_seeds: list[int]
    committed_builds: str  # the run.json git_revision(s): "f4cd167", or "3d78a62 (seed 0), 82cfe91 (seeds 1, 2)"
    fresh_seeds: list[int]
    fresh_builds: str
    shared_steps: int  # evaluation steps both have
    last_shared: float | None  # the last of them
    inside: int  # shared steps at which the fresh curve lies inside the committed band
    fraction: float | None  # inside / shared_steps
    fresh_window: float | None  # the fresh curve's mean over the last FINAL_EVALS shared evaluations
    committed_window: tuple[float, float] | None  # the committed seeds' range of the same window's means
    verdict: str  # one of VERDICTS
    why: str = ""


# --------------------------------------------------------------------------------------------
# Loading


def load_committed(path: Path, read_different: bool = False) -> Spec:
    """The spec's committed runs: its `quick` profile."""
    spec = load_spec(path, "quick")
    return load_runs(spec, sweep_status(spec), read_different=read_different)


def load_fresh(path: Path, read_different: bool = False) -> Spec:
    """The spec's fresh runs (its `fresh` profile). When `told sweep --profile fresh --status`
    cannot list them (a `told` without the profile) the spec comes back without runs, and says
    so on stderr: its variants count as not run."""
    spec = load_spec(path, "fresh")
    try:
        status = sweep_status(spec)
    except RuntimeError as e:
        print(f"fresh: {spec.name}: cannot list the fresh runs ({e}); they count as not run", file=sys.stderr)
        return spec
    return load_runs(spec, status, read_different=read_different)


def builds(v: Variant) -> str:
    """The builds (run.json `git_revision`) of a variant's runs: one, or each with its seeds."""
    by: dict[str, list[int]] = {}
    for seed, rev in zip(v.seeds, v.revisions):
        by.setdefault(short_rev(rev), []).append(seed)
    if len(by) == 1:
        return next(iter(by))
    return ", ".join(f"{rev} (seed{'s' * (len(s) > 1)} {', '.join(map(str, s))})" for rev, s in by.items())


# --------------------------------------------------------------------------------------------
# The comparison


def _tol(*arrays: np.ndarray) -> float:
    return 1e-9 * max(1.0, *(float(np.abs(a).max()) for a in arrays if np.size(a)))


def shared(fresh: Variant, committed: Variant) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(steps both have, the fresh mean curve at them, the committed runs at them: seeds x steps)."""
    steps = np.intersect1d(fresh.steps, committed.steps)
    fi = np.searchsorted(fresh.steps, steps)
    ci = np.searchsorted(committed.steps, steps)
    return steps, fresh.returns[:, fi].mean(axis=0), committed.returns[:, ci]


def window_of(fresh: Variant, committed: Variant, steps: np.ndarray) -> tuple[np.ndarray, bool]:
    """The verdict's window among the shared `steps`, as a mask: the last FINAL_EVALS shared
    evaluations after step 0 and the random seeding (`stats.final_window`), else, when every
    shared step is in the seeding, the last ones there are (and False)."""
    win = final_window(steps, max(fresh.max_seed_steps, committed.max_seed_steps))
    if win:
        return np.isin(steps, win.steps), True
    return np.arange(len(steps)) >= len(steps) - min(FINAL_EVALS, len(steps)), False


def judge(fresh: Variant, committed: Variant) -> dict:
    """The band verdict of one variant (the fields of `Row` from `shared_steps` on)."""
    steps, f, c = shared(fresh, committed)
    if len(steps) == 0:
        return dict(shared_steps=0, last_shared=None, inside=0, fraction=None, fresh_window=None, committed_window=None, verdict="no shared steps",
                    why=f"fresh steps {fresh.steps[0]:,.0f}-{fresh.steps[-1]:,.0f}, committed {committed.steps[0]:,.0f}-{committed.steps[-1]:,.0f}: no evaluation step in common")
    tol = _tol(f, c)
    lo, hi = c.min(axis=0), c.max(axis=0)
    above, below = f > hi + tol, f < lo - tol
    inside = ~(above | below)
    sel, past_seeding = window_of(fresh, committed, steps)
    k = int(sel.sum())
    fw = float(f[sel].mean())
    cw = c[:, sel].mean(axis=1)
    cmin, cmax = float(cw.min()), float(cw.max())
    most = 2 * int(inside.sum()) > len(steps)
    if fw > cmax + tol:
        verdict = "outside (above)"
    elif fw < cmin - tol:
        verdict = "outside (below)"
    elif most:
        verdict = "within"
    else:
        # The window is inside, most steps are not: the side of the outside steps.
        excess = float(np.sum(np.where(above, f - hi, 0.0)) - np.sum(np.where(below, lo - f, 0.0)))
        verdict = "outside (above)" if (above.sum(), excess) >= (below.sum(), 0.0) else "outside (below)"
    ws = steps[sel]
    window = f"{ws[0]:,.0f}" + (f"-{ws[-1]:,.0f}" if k > 1 else "")
    why = f"last {k} shared eval{'s' * (k != 1)} ({window}{'' if past_seeding else ', within the seeding: no later one is shared'}): fresh {fw:.1f}, committed {cmin:.1f} to {cmax:.1f}"
    if above.any() or below.any():
        why += f"; above the band at {int(above.sum())}, below at {int(below.sum())} of {len(steps)} steps"
    if committed.n == 1:
        why += "; the committed band is one seed"
    return dict(shared_steps=len(steps), last_shared=float(steps[-1]), inside=int(inside.sum()), fraction=float(inside.mean()),
                fresh_window=fw, committed_window=(cmin, cmax), verdict=verdict, why=why)


def compare(fresh_spec: Spec, committed_spec: Spec) -> list[Row]:
    """One row a variant (the committed spec's, then any only the fresh runs have): whether the
    fresh runs lie within the committed seeds' band. Both specs come with their runs loaded."""
    committed = {v.name: v for v in committed_spec.variants}
    fresh = {v.name: v for v in fresh_spec.variants}
    figure = committed_spec.figure or committed_spec.name
    slug = committed_spec.slug
    names = list(committed) + [n for n in fresh if n not in committed]
    if not names:
        return [Row(figure, slug, "", "", [], "", [], "", 0, None, 0, None, None, None, "not run", f"no runs yet, committed ({committed_spec.out}) or fresh ({fresh_spec.out})")]
    rows = []
    for name in names:
        c, f = committed.get(name), fresh.get(name)
        head = dict(figure=figure, slug=slug, variant=name, label=(c or f).label,
                    committed_seeds=list(c.seeds) if c else [], committed_builds=builds(c) if c else "",
                    fresh_seeds=list(f.seeds) if f else [], fresh_builds=builds(f) if f else "")
        empty = dict(shared_steps=0, last_shared=None, inside=0, fraction=None, fresh_window=None, committed_window=None)
        if f is None:
            why = f"not part of the fresh profile of {committed_spec.path.as_posix()}" if name in fresh_spec.skipped else f"no fresh runs in {(fresh_spec.out / name).as_posix()} (scripts/run_ablations.sh --quick trains them)"
            rows.append(Row(**head, **empty, verdict="not run", why=why))
        elif c is None:
            rows.append(Row(**head, **empty, verdict="no committed runs", why=f"no committed runs of {name} in {committed_spec.out.as_posix()}"))
        else:
            rows.append(Row(**head, **judge(f, c)))
    return rows


# --------------------------------------------------------------------------------------------
# The report


def _seeds(seeds: list[int]) -> str:
    return f"{len(seeds)} ({fmt_seeds(seeds)})" if seeds else "none"


def markdown(rows: list[Row], figures: dict[str, Path] | None = None, relative_to: Path | None = None) -> str:
    """The report's section: one table row a figure and variant (the figure linked to its
    `plot_fresh` PNG when `figures`, {slug: path}, names it)."""

    def link(r: Row) -> str:
        if not figures or r.slug not in figures:
            return r.figure
        p = Path(figures[r.slug])
        if relative_to is not None and p.resolve().is_relative_to(Path(relative_to).resolve()):
            p = p.resolve().relative_to(Path(relative_to).resolve())
        return f"[{r.figure}]({p.as_posix()})"

    text = f"\n{SECTION}\n\n"
    text += (
        "`scripts/run_ablations.sh --quick` trains every figure again from scratch with the current build (the `fresh`\n"
        "profile of each spec: `[run]`, `[quick]`, then `[fresh]`; runs in `runs/fresh/`, not committed). Each fresh\n"
        "curve is set against the committed runs of the same variant (the `quick` profile) at the evaluation steps both\n"
        "have. The **band** is the min-max range across the committed seeds at each step (with 2-5 seeds a percentile\n"
        "band is that range anyway); several fresh seeds are compared by their mean. **within**: the fresh curve's mean\n"
        f"over the last {FINAL_EVALS} shared evaluations after step 0 and the random seeding lies inside the committed seeds' range of the same window's means, and\n"
        "more than half of the shared steps lie inside the band; otherwise **outside (above)** / **outside (below)**;\n"
        "**not run**: no fresh runs yet.\n\n"
    )
    text += "| figure | variant | committed seeds | committed build(s) | fresh seeds | fresh build(s) | shared steps | inside the band | verdict | what the runs show |\n"
    text += "|---|---|---|---|---|---|---|---|---|---|\n"
    for r in rows:
        steps = f"{r.shared_steps} (to {r.last_shared:,.0f})" if r.shared_steps else "0"
        inside = f"{r.inside}/{r.shared_steps} ({r.fraction:.0%})" if r.fraction is not None else "-"
        text += (f"| {link(r)} | {r.label or '-'} | {_seeds(r.committed_seeds)} | {r.committed_builds or '-'} | {_seeds(r.fresh_seeds)} | {r.fresh_builds or '-'} "
                 f"| {steps} | {inside} | **{r.verdict}** | {r.why} |\n")
    verdicts = [r.verdict for r in rows]
    text += "\n" + "; ".join(f"{verdicts.count(v)} {v}" for v in VERDICTS if v in verdicts) + f" (of {len(rows)} variant{'s' * (len(rows) != 1)}).\n"
    return text


# --------------------------------------------------------------------------------------------
# The figure


def draw_fresh(fresh_spec: Spec, committed_spec: Spec, root: Path = Path(".")) -> plots.Layout:
    """The committed band (min-max across seeds, shaded, with the committed mean) and the fresh
    curves on top, per variant; beside them the verdict's window: each committed seed's mean over
    the last shared evaluations (dots, their range as a bar) and the fresh one's (a star)."""
    rows = compare(fresh_spec, committed_spec)
    fresh = {v.name: v for v in fresh_spec.variants}
    committed = {v.name: v for v in committed_spec.variants}
    shown = [r for r in rows if r.variant]
    tasks = list(committed_spec.params.get("tasks", []))
    n_legend = sum((r.variant in committed) + len(fresh[r.variant].seeds if r.variant in fresh else []) for r in shown) + len(tasks)
    note = f"fresh: {fresh_spec.params['note']}" if fresh_spec.params.get("note") else ""
    note += ("; " if note else "") + f"fresh runs in {fresh_spec.out.as_posix()}, committed ({committed_spec.profile}) in {committed_spec.out.as_posix()}; the band: min-max across the committed seeds"
    lay = plots.Layout.new(f"{committed_spec.title}: a fresh reproduction against the committed runs", note, max(len(shown), 1), plots.legend_rows(n_legend))
    ax, bx = lay.ax, lay.bx
    colors = []
    windows: set[tuple[float, float]] = set()
    for i, r in enumerate(shown):
        color = f"C{i % 10}"
        colors.append(color)
        c, f = committed.get(r.variant), fresh.get(r.variant)
        if c is not None:
            plots.draw_curve(ax, c.steps, c.returns, f"committed: {c.label} ({c.n} seed{'s' * (c.n != 1)} to {c.steps[-1]:,.0f} steps, {r.committed_builds}; band: min-max)", band="range", alpha=0.22, color=color, linewidth=1.2, zorder=2)
        if f is not None:
            for j, seed in enumerate(f.seeds):
                ax.plot(f.steps, f.returns[j], color=color, linewidth=2.2, marker="o", markersize=3.5, markeredgecolor="k", markeredgewidth=0.4, zorder=4,
                        label=f"fresh: {f.label}, seed {seed} ({r.fresh_builds}): {r.verdict}")
        if c is not None and f is not None and r.shared_steps:
            steps, fc, cc = shared(f, c)
            sel, _ = window_of(f, c, steps)
            cw = cc[:, sel].mean(axis=1)
            bx.vlines(i, cw.min(), cw.max(), color=color, linewidth=6, alpha=0.35, zorder=2)
            bx.plot(np.full(len(cw), i), cw, "o", color=color, markersize=4, zorder=3)
            bx.plot([i], [fc[sel].mean()], "*", color=color, markersize=13, markeredgecolor="k", markeredgewidth=0.6, zorder=4)
            span = (float(steps[sel][0]), float(steps[sel][-1]))
            if span not in windows:
                ax.axvspan(*span, color="0.5", alpha=0.08, linewidth=0, label=None if windows else f"the verdict's window (last {FINAL_EVALS} shared evals)")
                windows.add(span)
    plots.draw_baseline([ax, bx], tasks, root)
    if fresh_spec.variants:
        # The fresh runs are shorter: the steps they cover, where the comparison is.
        last = max(float(v.steps[-1]) for v in fresh_spec.variants)
        first = min(float(v.steps[0]) for v in fresh_spec.variants)
        if last > first:
            pad = 0.04 * (last - first)
            ax.set_xlim(first - pad, last + pad)
    ax.set_xlabel(committed_spec.plot.get("xlabel", "environment steps"))
    ax.set_ylabel(committed_spec.plot.get("ylabel", "eval return"))
    ax.grid(alpha=0.3)
    if not fresh_spec.variants:
        ax.text(0.5, 0.5, "no fresh runs yet", transform=ax.transAxes, ha="center", va="center", color="grey")
    bx.set_title(f"mean of the last {FINAL_EVALS} shared evals: committed seeds (dots, their range), fresh (star)", fontsize=8)
    bx.grid(alpha=0.3, axis="y")
    lay.entries([f"{r.label}: {r.verdict}" for r in shown], colors)
    if not shown:
        bx.set_xticks([])
    lay.finish()
    return lay


def plot_fresh(fresh_spec: Spec, committed_spec: Spec, out_png: Path, root: Path = Path(".")) -> Path:
    """Draws `draw_fresh` into `out_png`."""
    return draw_fresh(fresh_spec, committed_spec, root).save(out_png)
