"""Summarises run folders <root>/<variant>/seed_<N>/eval.csv as a Markdown report.

For each variant and seed: the first env step whose eval return reaches --threshold, the share
of the evaluations from that one on that are at or above it, the first step from which the
return is "held" (at least --hold of the later evaluations stay at or above the threshold) and
the wall time then, the final and best eval returns, and wall time; then the mean curve over
seeds. Reads only the result files (run.json, eval.csv).

With --reach R (the task's maximum: 500 on CartPole-v1, 200 on v0), two more columns give the
hold bar exactly as the project states it: the first evaluation at or above R, the share of the
evaluations from that one on at or above --threshold, and whether that share is at least --hold.

    python scripts/summarize_runs.py results/tdmpc2_pendulum --threshold -200 --title "..."
    python scripts/summarize_runs.py results/told_zero_cartpole_v1 --threshold 475 --reach 500
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from told_harness.runs import read_eval, read_header  # noqa: E402


def first_reach(rows: list[dict[str, float]], threshold: float) -> float | None:
    return next((r["step"] for r in rows if r["reward"] >= threshold), None)


def first_held(rows: list[dict[str, float]], threshold: float, hold: float) -> float | None:
    for i, r in enumerate(rows):
        if r["reward"] < threshold:
            continue
        later = rows[i:]
        if sum(x["reward"] >= threshold for x in later) >= hold * len(later):
            return r["step"]
    return None


def share_after_first(rows: list[dict[str, float]], threshold: float, start: float | None = None) -> float | None:
    """The fraction of the evaluations from the first one at or above `start` (default: the
    threshold) on, that one included, that are at or above the threshold: the project's hold
    bar asks for >= 0.9 from the first evaluation at the task's maximum."""
    start = threshold if start is None else start
    i = next((i for i, r in enumerate(rows) if r["reward"] >= start), None)
    if i is None:
        return None
    later = rows[i:]
    return sum(r["reward"] >= threshold for r in later) / len(later)


def fmt(x: float | None) -> str:
    return "never" if x is None else f"{x:,.0f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("root", type=Path)
    ap.add_argument("--threshold", type=float, required=True)
    ap.add_argument("--hold", type=float, default=0.9, help="fraction of later evaluations at or above the threshold")
    ap.add_argument("--title", default=None)
    ap.add_argument("--variants", default=None, help="comma-separated variant folders to report (default: all)")
    ap.add_argument("--reach", type=float, default=None,
                    help="the return to reach first (the task's maximum); adds the hold bar's columns")
    args = ap.parse_args()
    if args.reach is not None and args.reach < args.threshold:
        ap.error(f"--reach ({args.reach:g}) must be at least --threshold ({args.threshold:g})")
    keep = set(args.variants.split(",")) if args.variants else None

    print(f"# {args.title or args.root.name}\n")
    print(f"Threshold {args.threshold:g}; 'held' = the first evaluation at or above it after which "
          f"at least {args.hold:.0%} of the evaluations stay at or above it.\n")
    extra = "" if args.reach is None else f" first >= {args.reach:g} | share >= threshold from it on | bar met |"
    print("| variant | seed | status | first >= threshold | share >= threshold from the first on | held from | wall s when held | final | best | wall s |" + extra)
    print("|---|---|---|---|---|---|---|---|---|---|" + ("" if args.reach is None else "---|---|---|"))
    curves: dict[str, dict[float, list[float]]] = {}
    for variant in sorted(p for p in args.root.iterdir() if p.is_dir() and (keep is None or p.name in keep)):
        # Run folders are seed_<N>; anything else beside them (a log file) is not a run.
        runs = [p for p in variant.glob("seed_*") if p.is_dir() and p.name[5:].isdigit()]
        for run in sorted(runs, key=lambda p: int(p.name[5:])):
            if not (run / "eval.csv").exists():
                continue
            head = read_header(run)
            rows = read_eval(run / "eval.csv")
            if not rows:
                continue
            status = head.get("status", "?")
            held = first_held(rows, args.threshold, args.hold)
            held_wall = next((f"{r['wall_s']:.0f}" for r in rows if r["step"] == held), "")
            share = share_after_first(rows, args.threshold)
            print(f"| {variant.name} | {head.get('seed')} | {status} | {fmt(first_reach(rows, args.threshold))} | "
                  f"{'' if share is None else f'{share:.0%}'} | {fmt(held)} | {held_wall} | {rows[-1]['reward']:.1f} | "
                  f"{max(r['reward'] for r in rows):.1f} | {rows[-1]['wall_s']:.0f} |", end="")
            if args.reach is not None:
                bar = share_after_first(rows, args.threshold, args.reach)
                met = "yes" if bar is not None and bar >= args.hold else "no"
                print(f" {fmt(first_reach(rows, args.reach))} | {'' if bar is None else f'{bar:.0%}'} | {met} |", end="")
            print()
            for r in rows:
                curves.setdefault(variant.name, {}).setdefault(r["step"], []).append(r["reward"])
    print("\n## Mean eval return over seeds\n")
    variants = sorted(curves)
    steps = sorted({s for c in curves.values() for s in c})
    print("| step | " + " | ".join(variants) + " |")
    print("|---|" + "---|" * len(variants))
    for s in steps:
        cells = []
        for v in variants:
            vals = curves[v].get(s, [])
            cells.append(f"{statistics.fmean(vals):.1f} (n={len(vals)})" if vals else "")
        print(f"| {s:,.0f} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
