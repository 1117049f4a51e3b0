"""Plots run folders <root>/<variant>/seed_<N>/eval.csv: the mean eval return over seeds with a
95% bootstrap confidence band, one line per variant, and reference curves (CSV files with a step
column and a return column) drawn beside them and labelled as such.

    python scripts/plot_runs.py results/tdmpc2_pendulum --out results/tdmpc2_pendulum/curves.png \\
        --ref "paper, MPPI=../shared/reference/told_zero_paper/tdmpc2_pendulum_mppi.csv" \\
        --title "TD-MPC2, Pendulum-v1"
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from told_harness.runs import load_variant, read_curve  # noqa: E402
from told_harness.stats import bootstrap_band  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("root", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--ref", action="append", default=[], help="LABEL=PATH of a reference CSV (repeatable)")
    ap.add_argument("--title", default="")
    ap.add_argument("--variants", default=None, help="comma-separated variant folders to plot (default: all)")
    args = ap.parse_args()
    keep = set(args.variants.split(",")) if args.variants else None
    rng = np.random.default_rng(0)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for variant in sorted(p for p in args.root.iterdir() if p.is_dir() and (keep is None or p.name in keep)):
        v = load_variant(variant)
        if v is None:
            continue
        lo, hi = bootstrap_band(v.returns, rng)
        line, = ax.plot(v.steps, v.mean(), label=f"ours: {v.name} ({v.n} seeds)")
        ax.fill_between(v.steps, lo, hi, color=line.get_color(), alpha=0.2)
    for spec in args.ref:
        label, path = spec.split("=", 1)
        s, v = read_curve(Path(path))
        ax.plot(s, v, linestyle="--", linewidth=1, label=f"{label} (reference, 1 seed)")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("eval return")
    ax.set_title(args.title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
