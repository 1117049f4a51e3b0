"""The paper's figures and the claims report, from run folders and experiment specs.

    python -m told_harness.plots benchmarks/fig*.toml benchmarks/beyond_*.toml --profile quick \\
        --figures results/figures --report results/README.md

For each spec (`benchmarks/*.toml`, see benchmarks/README.md) it asks `told sweep SPEC --status`
for the spec's runs (variants, folders, states), reads the runs
`<out>/<variant>/seed_<N>/eval.csv` that `told sweep` wrote and draws one PNG: the mean eval
return over seeds against environment steps with a 95% percentile-bootstrap band (over seeds,
per evaluation step), the paper's own curves from `reference/` beside them (dashed, labelled as
the paper's), and a panel of the final performance as IQM with a 95% stratified-bootstrap CI
(rliable). Then it checks each of the spec's claims against the runs and writes the report table
(`told_harness.claims`).

Reads only result files (run.json, eval.csv) and the reference files; nothing reads a plot.
Needs the `told` binary on PATH (the variant names are its); imports neither torch nor the
extension module.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path

import numpy as np

from .claims import write_report
from .runs import Spec, extra_runs, load_runs, load_spec, read_reference, sweep_status
from .stats import FINAL_EVALS, bootstrap_band, iqm_with_ci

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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("specs", type=Path, nargs="+")
    ap.add_argument("--profile", choices=["quick", "full"], default="full")
    ap.add_argument("--figures", type=Path, default=Path("results/figures"))
    ap.add_argument("--report", type=Path, default=None, help="write the claims report here (Markdown)")
    ap.add_argument("--append", type=Path, default=None, help="a Markdown file appended to the report")
    ap.add_argument("--no-status", action="store_true", help="read every run folder of the spec's variants, also those that `told sweep --status` says hold a run other than the spec's")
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
    if args.report:
        extra = args.append.read_text() if args.append and args.append.exists() else ""
        write_report(specs, figures, args.report, args.profile, extra=extra)
        print(f"wrote {args.report}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
