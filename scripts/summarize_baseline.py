"""Summarises random-baseline run folders (eval.csv per run) as a Markdown table."""

from __future__ import annotations

import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from told_harness.runs import read_eval, read_header  # noqa: E402


def main(root: str) -> None:
    rows = []
    for task_dir in sorted(Path(root).iterdir()):
        returns, seeds, steps = [], [], None
        for run in sorted(task_dir.glob("seed_*")):
            head = read_header(run)
            if head.get("status") != "complete":
                continue
            returns += [r["reward"] for r in read_eval(run / "eval.csv")]
            seeds.append(int(head["seed"]))
            steps = head["config"]["steps"]
        if returns:
            env = read_header(next(task_dir.glob("seed_*")))["env"]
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
