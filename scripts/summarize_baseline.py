"""Summarises random-baseline run folders (eval.csv per run) as a Markdown table."""

from __future__ import annotations

import csv
import json
import statistics
import sys
from pathlib import Path


def main(root: str) -> None:
    rows = []
    for task_dir in sorted(Path(root).iterdir()):
        returns, seeds, steps = [], [], None
        for run in sorted(task_dir.glob("seed_*")):
            head = json.loads((run / "run.json").read_text())
            if head.get("status") != "complete":
                continue
            with open(run / "eval.csv", newline="") as f:
                evals = list(csv.DictReader(f))
            returns += [float(r["reward"]) for r in evals]
            seeds.append(int(head["seed"]))
            steps = head["config"]["steps"]
        if returns:
            env = json.loads((next(task_dir.glob("seed_*")) / "run.json").read_text())["env"]
            sd = statistics.pstdev(returns) if len(returns) > 1 else 0.0
            rows.append((env, len(seeds), steps, statistics.fmean(returns), sd))
    print("# Random-policy baseline\n")
    print("Mean eval return (10 episodes an evaluation, every evaluation of every seed) of uniform random actions.\n")
    print("| task | seeds | env steps | mean return | std over evaluations |")
    print("|---|---|---|---|---|")
    for env, n, steps, mean, sd in rows:
        print(f"| {env} | {n} | {steps} | {mean:.2f} | {sd:.2f} |")


if __name__ == "__main__":
    main(sys.argv[1])
