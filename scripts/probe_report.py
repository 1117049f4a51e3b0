"""What changes when a run's evaluations dip: a table from the probe.jsonl of `told train --probe`.

    python scripts/probe_report.py RUN_DIR [RUN_DIR ...] [--bar 475] [--from-step 2000] [--json OUT]

For each run, every evaluation from --from-step on is put in one of two groups: "held" (its mean
return at or above --bar) and "dip" (below). For each group the table gives the means of the
probe's measures over the group's evaluations, and over its failing episodes (those that
terminated before the time limit) apart from the others, on the whole episode and on its last
20 steps. CartPole's failing episodes are also classed by which limit ended them: the cart
left the track (|x| > 2.4) or the pole fell (|theta| > 12 degrees).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

MEASURES = [
    "root_value_err",
    "root_value_abs_err",
    "net_value_err",
    "true_return",
    "prior_entropy",
    "policy_entropy",
    "prior_agrees",
    "q_gap",
    "reward_abs_err",
    "latent_err",
]

# CartPole's termination limits (gymnasium's cartpole.py).
X_LIMIT = 2.4
THETA_LIMIT = 12 * 2 * math.pi / 360


def read(run: Path) -> list[dict]:
    path = run / "probe.jsonl"
    if not path.exists():
        sys.exit(f"{run}: no probe.jsonl (train the run with told train --probe)")
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def end_kind(ep: dict) -> str:
    """How an episode ended: 'time limit', or for CartPole 'cart' / 'pole'; 'terminated' otherwise."""
    if not ep["terminated"]:
        return "time limit"
    obs = ep.get("final_obs") or []
    if len(obs) == 4:
        if abs(obs[0]) > X_LIMIT:
            return "cart"
        if abs(obs[2]) > THETA_LIMIT:
            return "pole"
    return "terminated"


def mean(xs: list[float]) -> float | None:
    xs = [x for x in xs if x is not None]
    return sum(xs) / len(xs) if xs else None


def group_stats(records: list[dict]) -> dict:
    eps = [e for r in records for e in r["episodes"]]
    failing = [e for e in eps if e["terminated"]]
    others = [e for e in eps if not e["terminated"]]
    out: dict = {
        "evaluations": len(records),
        "episodes": len(eps),
        "mean_return": mean([e["return"] for e in eps]),
        "ends": {k: sum(1 for e in eps if end_kind(e) == k) for k in ("time limit", "cart", "pole", "terminated")},
        "failing_length": mean([e["length"] for e in failing]),
    }
    for name, group in (("failing", failing), ("time_limit", others)):
        for part in ("all", "tail"):
            out[f"{name}.{part}"] = {m: mean([e[part].get(m) for e in group]) for m in MEASURES}
    out["final_x_failing"] = mean([abs(e["final_obs"][0]) for e in failing if len(e.get("final_obs") or []) == 4])
    return out


def fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.3g}"
    return str(x)


def report(runs: list[Path], bar: float, from_step: int) -> dict:
    result = {}
    for run in runs:
        recs = [r for r in read(run) if r["step"] >= from_step]
        ret = lambda r: sum(e["return"] for e in r["episodes"]) / len(r["episodes"])  # noqa: E731
        held = [r for r in recs if ret(r) >= bar]
        dip = [r for r in recs if ret(r) < bar]
        result[str(run)] = {"held": group_stats(held), "dip": group_stats(dip), "dip_steps": [r["step"] for r in dip]}
    return result


def print_report(result: dict) -> None:
    for run, groups in result.items():
        print(f"== {run}: dips at {groups['dip_steps']}")
        for g in ("held", "dip"):
            s = groups[g]
            print(f"  {g}: {s['evaluations']} evaluations, {s['episodes']} episodes, mean return {fmt(s['mean_return'])}, ends {s['ends']}, failing episodes' mean length {fmt(s['failing_length'])}, their final |x| {fmt(s['final_x_failing'])}")
            for key in ("failing.all", "failing.tail", "time_limit.all"):
                row = s[key]
                if all(v is None for v in row.values()):
                    continue
                print(f"    {key:<15} " + "  ".join(f"{m}={fmt(row[m])}" for m in MEASURES))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--bar", type=float, default=475.0, help="an evaluation below this mean return is a dip (default 475, CartPole-v1's)")
    p.add_argument("--from-step", type=int, default=0, help="leave out evaluations before this env step")
    p.add_argument("--json", type=Path, help="also write the table as JSON here")
    a = p.parse_args(argv)
    result = report(a.runs, a.bar, a.from_step)
    print_report(result)
    if a.json:
        a.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
