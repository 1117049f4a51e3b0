"""The paper's figures and the claims report, from run folders and experiment specs.

    python -m told_harness.plots benchmarks/fig*.toml benchmarks/beyond_*.toml --profile quick \\
        --figures results/figures --report results/README.md [--fresh]

For each spec (`benchmarks/*.toml`, see benchmarks/README.md) it asks `told sweep SPEC --status`
for the spec's runs (variants, folders, states), reads the runs
`<out>/<variant>/seed_<N>/eval.csv` that `told sweep` wrote and draws one PNG: the mean eval
return over seeds against environment steps with a 95% percentile-bootstrap band (over seeds,
per evaluation step), the paper's own curves from `reference/` beside them (dashed, labelled as
the paper's), the random-policy baseline of the spec's task (`results/quick/random/<task>`, a
horizontal line), and, beside the curves on the same return axis, a panel of the final
performance as IQM with a 95% stratified-bootstrap CI (rliable). Then it checks each of the
spec's claims against the runs and writes the report table (`told_harness.claims`).

With `--fresh` it also reads each spec's from-scratch reproduction (the `fresh` profile,
`runs/fresh/...`, `scripts/run_ablations.sh --quick`), draws it over the committed runs' band
(`<figures>/<slug>_fresh.png`) and adds the section saying whether it lies within that band
(`told_harness.fresh`) to the report.

Reads only result files (run.json, eval.csv) and the reference files; nothing reads a plot.
Needs the `told` binary on PATH (the variant names are its); imports neither torch nor the
extension module.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .claims import write_report
from .runs import Spec, Variant, extra_runs, load_runs, load_spec, read_eval, read_reference, sweep_status
from .stats import FINAL_EVALS, bootstrap_band, iqm_with_ci

#: Where the committed random-policy runs are: `<RANDOM_DIR>/<task, ':' as '_'>/seed_*/eval.csv`.
RANDOM_DIR = Path("results/quick/random")
#: The label of the random-policy line.
RANDOM_LABEL = "random policy"

# --------------------------------------------------------------------------------------------
# Pieces shared by every figure (this module's, scripts/plot_runs.py's, told_harness.fresh's)


def wrap(text: str, width: int) -> str:
    """`text` wrapped to lines of at most `width` characters (its own line breaks kept)."""
    width = max(int(width), 8)
    return "\n".join("\n".join(textwrap.wrap(p, width, break_on_hyphens=False) or [""]) for p in str(text).split("\n"))


def random_baseline(tasks: list[str], root: Path = Path(".")) -> list[tuple[str, float, int]]:
    """(task, mean return, seeds) of the committed random-policy runs of each task that has them:
    the mean over seeds of each seed's mean over its evaluations (`eval.csv` rows, `reward`)."""
    out = []
    for task in tasks:
        means = []
        for run in sorted((root / RANDOM_DIR / task.replace(":", "_")).glob("seed_*")):
            try:
                rows = read_eval(run / "eval.csv")
            except (OSError, ValueError):
                continue
            if rows:
                means.append(float(np.mean([r["reward"] for r in rows])))
        if means:
            out.append((task, float(np.mean(means)), len(means)))
    return out


def draw_baseline(axes: list, tasks: list[str], root: Path = Path(".")) -> list[tuple[str, float, int]]:
    """Draws the random-policy baseline of each task as a horizontal line on every axes of
    `axes` (labelled, for the legend, on the first only)."""
    lines = random_baseline(tasks, root)
    for task, y, n in lines:
        label = RANDOM_LABEL if len(lines) == 1 else f"{RANDOM_LABEL} ({task})"
        for i, a in enumerate(axes):
            a.axhline(y, color="0.25", linewidth=1.1, linestyle=(0, (6, 2, 1, 2)), alpha=0.8, zorder=1.5, label=label if i == 0 else None)
    return lines


def draw_curve(ax, steps: np.ndarray, returns: np.ndarray, label: str, rng: np.random.Generator | None = None, band: str = "bootstrap", alpha: float = 0.2, **style):
    """A mean curve over seeds (`returns`: seeds x steps) with its band, the 95%
    percentile-bootstrap CI of the mean (`band="bootstrap"`) or the seeds' min-max range
    (`band="range"`), for more than one seed. Returns the line's colour."""
    returns = np.asarray(returns, dtype=float)
    line, = ax.plot(steps, returns.mean(axis=0), label=label, **style)
    if returns.shape[0] > 1:
        if band == "range":
            lo, hi = returns.min(axis=0), returns.max(axis=0)
        else:
            lo, hi = bootstrap_band(returns, rng if rng is not None else np.random.default_rng(0))
        ax.fill_between(steps, lo, hi, color=line.get_color(), alpha=alpha, linewidth=0)
    return line.get_color()


def draw_variant(ax, v: Variant, label: str, rng: np.random.Generator | None = None, **style):
    """`draw_curve` of a variant's runs."""
    return draw_curve(ax, v.steps, v.returns, label, rng, **style)


@dataclass
class Layout:
    """A figure of a curve panel and, beside it on the same return axis, a narrow panel of one
    entry a variant (`bx`; None without one), a title over both, a note over the curves and the
    legend below both; every text wrapped to the room it has, and checked after layout."""

    fig: object
    ax: object
    bx: object | None
    #: The final panel's width, inches.
    bx_w: float = 0.0
    #: (the text artist, a function setting its text, its unwrapped text, the room it has: a
    #: function of the laid-out figure, px), for each text that `finish` fits.
    fit: list = field(default_factory=list)

    @staticmethod
    def new(title: str, note: str = "", entries: int = 0, legend_rows: int = 4) -> "Layout":
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        ax_w = 7.2
        bx_w = min(max(0.95 * entries, 1.6), 5.0) if entries else 0.0
        width = ax_w + bx_w + 0.9
        title_w = int(width * 72 / (0.6 * 11))
        note_w = int(ax_w * 72 / (0.5 * 8.5))
        title_t, note_t = wrap(title, title_w), wrap(note, note_w) if note else ""
        lines = lambda s: s.count("\n") + 1 if s else 0  # noqa: E731
        height = 3.3 + 0.22 * lines(title_t) + 0.17 * lines(note_t) + 0.19 * legend_rows + 1.0
        fig = plt.figure(figsize=(width, height), layout="constrained")
        fig.get_layout_engine().set(w_pad=0.06, h_pad=0.06, wspace=0.01)
        if entries:
            gs = fig.add_gridspec(1, 2, width_ratios=[ax_w, bx_w])
            ax = fig.add_subplot(gs[0])
            bx = fig.add_subplot(gs[1], sharey=ax)
            bx.tick_params(labelleft=False)
        else:
            ax, bx = fig.add_subplot(), None
        lay = Layout(fig, ax, bx, bx_w)
        t = fig.suptitle(title_t, fontsize=11)
        lay.fit.append((lambda: t, t.set_text, title, lambda: fig.bbox.width - 12))
        if note:
            n = ax.set_title(note_t, fontsize=8.5, loc="left")
            lay.fit.append((lambda: n, n.set_text, note, lambda: ax.get_window_extent().width))
        return lay

    def entries(self, labels: list[str], colors: list | None = None, fontsize: float = 7.0) -> None:
        """The final panel's x axis: one slot an entry, labelled (wrapped) below it."""
        bx = self.bx
        n = len(labels)
        est = int((self.bx_w / max(n, 1) - 0.15) * 72 / (0.56 * fontsize))
        shown = [wrap(s, est) for s in labels]
        # Room below the panels for labels of more than two lines.
        lines = max((s.count("\n") + 1 for s in shown), default=0)
        if lines > 2:
            self.fig.set_figheight(self.fig.get_figheight() + 0.12 * (lines - 2))

        def put(i: int, text: str) -> None:
            # Tick labels are the axis formatter's: a new text goes through set_xticks.
            shown[i] = text
            bx.set_xticks(range(n), shown, fontsize=fontsize)
            if colors:
                for t, c in zip(bx.get_xticklabels(), colors):
                    t.set_color(c)

        if n:
            put(0, shown[0])
        bx.set_xlim(-0.6, max(n, 1) - 0.4)
        for i in range(n):
            self.fit.append(((lambda i=i: bx.get_xticklabels()[i]), (lambda text, i=i: put(i, text)), labels[i], lambda: bx.get_window_extent().width / max(n, 1) - 12))

    def finish(self, fontsize: float = 7.5) -> None:
        """The legend (every labelled artist of the curve panel, wrapped) below the panels, then
        each text re-wrapped until it fits its room."""
        fig, ax, bx = self.fig, self.ax, self.bx
        if bx is not None and bx.get_title():
            raw = bx.get_title()
            bx.title.set_text(wrap(raw, int(self.bx_w * 72 / (0.55 * bx.title.get_fontsize()))))
            self.fit.append((lambda: bx.title, bx.title.set_text, raw, lambda: bx.get_window_extent().width))
        handles, labels = ax.get_legend_handles_labels()
        if handles:
            ncols = 1 if len(handles) == 1 else 2
            width = int((fig.get_figwidth() / ncols - 0.7) * 72 / (0.56 * fontsize))
            leg = fig.legend(handles, [wrap(s, width) for s in labels], loc="outside lower center", ncols=ncols, fontsize=fontsize, frameon=False)
            for t, raw in zip(leg.get_texts(), labels):
                self.fit.append(((lambda t=t: t), t.set_text, raw, lambda: fig.bbox.width / ncols - 60))
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        for _ in range(6):
            changed = False
            for get, put, raw, room in self.fit:
                t = get()
                text = t.get_text()
                if not text:
                    continue
                have, need = room(), t.get_window_extent(renderer).width
                if need > have > 0:
                    longest = max(len(s) for s in text.split("\n"))
                    put(wrap(raw, max(int(longest * have / need) - 1, 4)))
                    changed = True
            if not changed:
                break
            fig.canvas.draw()

    def save(self, out_png: Path, dpi: int = 110) -> Path:
        import matplotlib.pyplot as plt

        out_png.parent.mkdir(parents=True, exist_ok=True)
        self.fig.savefig(out_png, dpi=dpi)
        plt.close(self.fig)
        return out_png


def legend_rows(n: int) -> int:
    return n if n <= 1 else (n + 1) // 2


# --------------------------------------------------------------------------------------------
# Figures


def draw_spec(spec: Spec, root: Path = Path(".")) -> Layout:
    """One spec's figure: curves (ours with bands, the paper's dashed, the random-policy
    baseline) and, beside them on the same return axis, the final IQMs with their CIs."""
    rng = np.random.default_rng(0)
    extras = extra_runs(spec, root)
    refs = []
    for ref in spec.plot.get("reference", []):
        try:
            refs.append((ref, *read_reference(ref, root)))
        except (OSError, StopIteration, ValueError) as e:
            print(f"plots: {spec.name}: cannot read the reference {ref['file']}: {e}", file=sys.stderr)
    tasks = list(spec.params.get("tasks", []))
    n_final = len(spec.variants) + len(extras)
    n_legend = n_final + len(refs) + len(spec.plot.get("hline", [])) + len(tasks) + 1
    note = spec.params.get("note", "")
    lay = Layout.new(spec.title, f"{spec.profile}: {note}" if note else "", max(n_final, 1), legend_rows(n_legend))
    ax, bx = lay.ax, lay.bx
    colors = {}
    for v in spec.variants:
        colors[v.name] = draw_variant(ax, v, f"ours: {v.label} ({v.n} seed{'s' * (v.n != 1)})", rng, zorder=3)
    for v in extras:
        colors[f"extra:{v.label}"] = draw_variant(ax, v, f"{v.label} ({v.n} seed{'s' * (v.n != 1)})", rng, alpha=0.15, linestyle="-.", zorder=2.5)
    ours_max = max((v.steps[-1] for v in spec.variants), default=None)
    cut = False
    for ref, s, y in refs:
        # In the colour of the variant it corresponds to (`variant = "..."`), when that has runs.
        style = {"color": colors[ref["variant"]]} if ref.get("variant") in colors else {}
        # A curve of a few points (the published runs cut at the spec's steps) shows its points.
        marker = {"marker": "o", "markersize": 4} if len(s) <= 3 else {}
        ax.plot(s, y, linestyle="--", linewidth=1, alpha=0.8, label=f"{ref['label']} (the paper's / published curve)", **style, **marker)
        cut |= ours_max is not None and len(s) > 0 and s[-1] > 4 * ours_max
    if cut:
        ax.axvline(ours_max, color="grey", linewidth=0.8, linestyle=":", label=f"our runs end ({ours_max:,.0f} steps)")
    for h in spec.plot.get("hline", []):
        ax.axhline(h["y"], color="grey", linewidth=0.8, linestyle=":", label=h["label"])
    draw_baseline([ax] + ([bx] if bx else []), tasks, root)
    ax.set_xlabel(spec.plot.get("xlabel", "environment steps"))
    ax.set_ylabel(spec.plot.get("ylabel", "eval return"))
    ax.grid(alpha=0.3)
    if not spec.variants:
        ax.text(0.5, 0.5, "no runs yet", transform=ax.transAxes, ha="center", va="center", color="grey")
    # Ours, then the other harnesses' runs (their final IQM over their own seeds and steps).
    panel = {v.name: v for v in spec.variants} | {f"extra:{v.label}": v for v in extras if v.compared}
    iqm = iqm_with_ci({k: v.final() for k, v in panel.items()})
    names = [k for k in panel if k in iqm]
    for i, n in enumerate(names):
        m, lo, hi = iqm[n]
        # Lines, not bars: a bar's end would stick to the axis limit (no margin above a 500).
        bx.vlines(i, lo, hi, color=colors[n], linewidth=12, alpha=0.3, zorder=2)
        bx.errorbar([i], [m], yerr=[[m - lo], [hi - m]], fmt="o", color=colors[n], markersize=5, capsize=4, elinewidth=1.5, zorder=3)
    w = spec.window
    at = f"mean of its evals at {', '.join(f'{x:,.0f}' for x in w.steps)} env steps" if w is not None and len(w.steps) else f"mean of its last {FINAL_EVALS} evals"
    bx.set_title(f"final return: IQM, 95% CI\n(a seed: {at})", fontsize=8)
    bx.grid(alpha=0.3, axis="y")
    lay.entries([f"{panel[n].label}\n({panel[n].n} seed{'s' * (panel[n].n != 1)})" for n in names], [colors[n] for n in names])
    if not names:
        bx.set_xticks([])
    lay.finish()
    return lay


def draw_updates(spec: Spec, root: Path = Path(".")) -> Layout:
    """A spec's curves against the gradient updates made before each evaluation (eval.csv's
    `updates`; `[plot] updates_panel = true`): each curve's x is its seeds' mean count at each
    evaluation, so runs of different update-to-data ratios are read at equal learning effort.
    Runs whose files have no update count (written before the column) are named in the note."""
    rng = np.random.default_rng(0)
    curves = [(v, f"ours: {v.label}") for v in spec.variants] + [(v, v.label) for v in extra_runs(spec, root)]
    drawn = [(v, label) for v, label in curves if v.updates is not None and np.isfinite(v.updates).all()]
    missing = [label for v, label in curves if (v, label) not in drawn]
    note = "x: the gradient updates before each evaluation, the mean over a curve's seeds"
    if missing:
        note += f"; no update count in the runs of: {'; '.join(missing)}"
    lay = Layout.new(f"{spec.title}, against gradient updates", note, 0, legend_rows(len(drawn) + 1))
    ax = lay.ax
    for i, (v, label) in enumerate(drawn):
        draw_curve(ax, v.updates.mean(axis=0), v.returns, f"{label} ({v.n} seed{'s' * (v.n != 1)})", rng,
                   zorder=3 - 0.5 * (i >= len(spec.variants)))
    for h in spec.plot.get("hline", []):
        ax.axhline(h["y"], color="grey", linewidth=0.8, linestyle=":", label=h["label"])
    ax.set_xlabel("gradient updates")
    ax.set_ylabel(spec.plot.get("ylabel", "eval return"))
    ax.grid(alpha=0.3)
    if not drawn:
        ax.text(0.5, 0.5, "no runs with an update count", transform=ax.transAxes, ha="center", va="center", color="grey")
    lay.finish()
    return lay


def plot_spec(spec: Spec, out_png: Path, root: Path = Path(".")) -> Path:
    """Draws one spec's figure (`draw_spec`) into `out_png`."""
    return draw_spec(spec, root).save(out_png)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("specs", type=Path, nargs="+")
    ap.add_argument("--profile", choices=["quick", "full"], default="full")
    ap.add_argument("--figures", type=Path, default=Path("results/figures"))
    ap.add_argument("--report", type=Path, default=None, help="write the claims report here (Markdown)")
    ap.add_argument("--append", type=Path, default=None, help="a Markdown file appended to the report")
    ap.add_argument("--no-status", action="store_true", help="read every run folder of the spec's variants, also those that `told sweep --status` says hold a run other than the spec's")
    ap.add_argument("--fresh", action="store_true", help="also each spec's from-scratch reproduction (the fresh profile, runs/fresh/...): drawn over the committed quick runs' band (<figures>/<slug>_fresh.png), and the report says whether it lies within it")
    args = ap.parse_args(argv)
    specs = []
    try:
        for p in args.specs:
            spec = load_spec(p, args.profile)
            specs.append(load_runs(spec, sweep_status(spec), read_different=args.no_status))
    except RuntimeError as e:
        print(f"plots: {e}", file=sys.stderr)
        return 2
    figures = {}
    for s in specs:
        figures[s.slug] = plot_spec(s, args.figures / f"{s.slug}.png")
        print(f"wrote {figures[s.slug]} ({sum(v.n for v in s.variants)} runs)")
        if s.plot.get("updates_panel"):
            print(f"wrote {draw_updates(s).save(args.figures / f'{s.slug}_updates.png')} (against gradient updates)")
    fresh_md = ""
    if args.fresh:
        from . import fresh

        rows, fresh_figures = [], {}
        for p, s in zip(args.specs, specs):
            committed = s if args.profile == "quick" else fresh.load_committed(p, read_different=args.no_status)
            new = fresh.load_fresh(p, read_different=args.no_status)
            rows += fresh.compare(new, committed)
            fresh_figures[s.slug] = fresh.plot_fresh(new, committed, args.figures / f"{s.slug}_fresh.png")
            print(f"wrote {fresh_figures[s.slug]} ({sum(v.n for v in new.variants)} fresh runs)")
        fresh_md = fresh.markdown(rows, fresh_figures, args.report.parent if args.report else None)
        if not args.report:
            print(fresh_md)
    if args.report:
        extra = args.append.read_text() if args.append and args.append.exists() else ""
        write_report(specs, figures, args.report, args.profile, extra=fresh_md + extra)
        print(f"wrote {args.report}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
