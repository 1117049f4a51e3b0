"""Turns finished run folders into one rerun recording, a timeline (and entity tree) per run.

    python scripts/to_rrd.py results/quick --out results/quick.rrd   # then: rerun results/quick.rrd

Every folder under the given ones that holds a run.json is a run, named `algo/env/variant/seed_N`
(the variant: the folder holding a `seed_N` run folder, e.g. `tdmpc2/Pendulum-v1/mppi/seed_0`),
as `told train --rerun` names it live. Runs that would share a name (the same variant name and
seed under two folders given) are told apart by the given folder's name in front, then by a
number. The logging is `told_harness/rerun_sink.py`'s.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from told_harness import rerun_sink  # noqa: E402  (no torch, no extension module)


def unique_names(found: list[tuple[Path, Path, str]]) -> list[str]:
    """Each run's name, made unique: a name two runs share gets the given folder's name in front
    (`quick/tdmpc2/...`), and a number after it if that is not enough."""
    from collections import Counter

    count = Counter(name for _, _, name in found)
    names = [f"{Path(root).resolve().name or 'root'}/{name}" if count[name] > 1 else name for root, _, name in found]
    again, seen = Counter(names), Counter()
    out = []
    for name in names:
        if again[name] > 1:
            seen[name] += 1
            name = f"{name}_{seen[name]}"
        out.append(name)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("roots", type=Path, nargs="+", help="run folders, or folders holding them")
    ap.add_argument("--out", type=Path, required=True, help="the .rrd file to write")
    args = ap.parse_args()
    found, seen = [], set()  # (root, run folder, name); a folder under two roots given counts once
    for root in args.roots:
        for run_json in sorted(root.rglob("run.json")):
            if run_json.parent.resolve() not in seen:
                seen.add(run_json.parent.resolve())
                found.append((root, run_json.parent, rerun_sink.run_name_of(run_json.parent)))
    names = unique_names(found)
    rec = rerun_sink.recording("told", save=str(args.out))
    for (_, run, _), name in zip(found, names):
        rerun_sink.log_run_folder(rec, run, name=name)
    n = len(found)
    rec.flush()
    if n == 0:
        print(f"to_rrd.py: no run folders (run.json) under {', '.join(map(str, args.roots))}", file=sys.stderr)
        return 1
    print(f"wrote {args.out}: {n} runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
