"""Plots run folders <root>/<variant>/seed_<N>/eval.csv: the mean eval return over seeds with a
95% bootstrap confidence band, one line per variant, and reference curves (CSV files with a step
column and a return column) drawn beside them and labelled as such. The curves, their bands and
the layout (wrapped title and legend, nothing clipped) are told_harness.plots'.

    python scripts/plot_runs.py results/tdmpc2_pendulum --out results/tdmpc2_pendulum/curves.png \\
        --ref "paper, MPPI=../shared/reference/told_zero_paper/tdmpc2_pendulum_mppi.csv" \\
        --title "TD-MPC2, Pendulum-v1"
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from told_harness.plots import Layout, draw_variant, legend_rows  # noqa: E402
from told_harness.runs import load_variant, read_curve  # noqa: E402


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("root", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--ref", action="append", default=[], help="LABEL=PATH of a reference CSV (repeatable)")
    ap.add_argument("--title", default="")
    ap.add_argument("--variants", default=None, help="comma-separated variant folders to plot (default: all)")
    args = ap.parse_args(argv)
    keep = set(args.variants.split(",")) if args.variants else None
    rng = np.random.default_rng(0)
    variants = [v for p in sorted(p for p in args.root.iterdir() if p.is_dir() and (keep is None or p.name in keep)) if (v := load_variant(p))]
    lay = Layout.new(args.title, entries=0, legend_rows=legend_rows(len(variants) + len(args.ref)))
    ax = lay.ax
    for v in variants:
        draw_variant(ax, v, f"ours: {v.name} ({v.n} seed{'s' * (v.n != 1)})", rng)
    for spec in args.ref:
        label, path = spec.split("=", 1)
        s, y = read_curve(Path(path))
        ax.plot(s, y, linestyle="--", linewidth=1, label=f"{label} (reference, 1 seed)")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("eval return")
    ax.grid(alpha=0.3)
    lay.finish()
    lay.save(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
