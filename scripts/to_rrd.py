"""Turns finished run folders into one rerun recording, a timeline (and entity tree) per run.

    python scripts/to_rrd.py results/quick --out results/quick.rrd   # then: rerun results/quick.rrd

Every folder under the given ones that holds a run.json is a run; it is named by its path
relative to the folder given (e.g. `fig4a/mppi/seed_0`). The logging is
`told_harness/rerun_sink.py`'s, the same as `told train --rerun` streams live.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from told_harness import rerun_sink  # noqa: E402  (no torch, no extension module)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("roots", type=Path, nargs="+", help="run folders, or folders holding them")
    ap.add_argument("--out", type=Path, required=True, help="the .rrd file to write")
    args = ap.parse_args()
    rec = rerun_sink.recording("told", save=str(args.out))
    n = 0
    for root in args.roots:
        for run_json in sorted(root.rglob("run.json")):
            run = run_json.parent
            name = str(run.relative_to(root)) if run != root else rerun_sink.run_name_of(run)
            rerun_sink.log_run_folder(rec, run, name=name)
            n += 1
    rec.flush()
    if n == 0:
        print(f"to_rrd.py: no run folders (run.json) under {', '.join(map(str, args.roots))}", file=sys.stderr)
        return 1
    print(f"wrote {args.out}: {n} runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
