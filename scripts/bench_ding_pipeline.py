"""The cost of DI-engine's serial_pipeline per env step, against `told train`, on the same run.

    eval "$(scripts/bootstrap.sh --env --lightzero)"
    python scripts/bench_ding_pipeline.py [--steps 600] [--rounds 2] [--out results/bench/ding_pipeline.json]

The same agent and settings on both sides: TD-MPC2 (cpu preset, `seed_steps=200`, so 200 random
steps, 200 updates at their end, then one per step) on Pendulum-v1 (told's Rust env; in DI-engine
`told_pendulum` with one collector env), `--steps` env steps, one thread. `told train` evaluates
only at the end (one episode); the pipeline's evaluator runs once at the start and once per
`eval_freq` learner iterations (set past the run, so once), one episode. The two alternate for
`--rounds` rounds; the JSON holds every wall time and the env steps per second of each side.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OVERRIDES = ["seed_steps=200"]

PIPELINE = r"""
import sys, json, time
from pathlib import Path
sys.path.insert(0, sys.argv[1])
from lightzero_adapter.train import load_config
from ding.entry import serial_pipeline
main, create = load_config(Path(sys.argv[1]) / "benchmarks/lightzero/pendulum_tdmpc2_ding_config.py")
main.exp_name = "ding"
main.env.collector_env_num = 1
main.env.evaluator_env_num = main.env.n_evaluator_episode = 1
main.policy.overrides = json.loads(sys.argv[3])
main.policy.collect.n_sample = 1
main.policy.traj_len_inf = False
main.policy.eval.evaluator.eval_freq = 10**9
import logging; logging.getLogger().setLevel(logging.WARNING)
t0 = time.monotonic()
policy = serial_pipeline((main, create), seed=0, max_env_step=int(sys.argv[2]))
print(json.dumps({"wall_s": time.monotonic() - t0, "env_steps": policy.env_steps_stored, "updates": policy._agent.updates}))
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--told", default=shutil.which("told") or "told", help="the told binary (default: the one on PATH)")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "bench" / "ding_pipeline.json")
    a = ap.parse_args()
    rows = []
    for r in range(a.rounds):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.monotonic()
            cmd = [a.told, "train", "--algo", "tdmpc2", "--env", "Pendulum-v1", "--preset", "cpu", "--seed", "0",
                   "--steps", str(a.steps), "--eval-every", str(a.steps), "--eval-episodes", "1", "--threads", "1",
                   "--out", f"{d}/run", "--quiet"] + [x for o in OVERRIDES for x in ("--set", o)]
            subprocess.run(cmd, check=True, capture_output=True)
            told_s = time.monotonic() - t0
            t0 = time.monotonic()
            out = subprocess.run([sys.executable, "-c", PIPELINE, str(ROOT), str(a.steps), json.dumps(OVERRIDES)],
                                 cwd=d, check=True, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
            ding_s = time.monotonic() - t0
            inner = json.loads(out.stdout.strip().splitlines()[-1])
        rows.append({"round": r, "told_train_s": round(told_s, 2), "serial_pipeline_s": round(ding_s, 2),
                     "serial_pipeline_inner_s": round(inner["wall_s"], 2), "pipeline_env_steps": inner["env_steps"],
                     "pipeline_updates": inner["updates"]})
        print(json.dumps(rows[-1]), file=sys.stderr)
    told_s = min(r["told_train_s"] for r in rows)
    ding_s = min(r["serial_pipeline_inner_s"] for r in rows)
    summary = {
        "what": __doc__.split("\n\n")[0], "steps": a.steps, "overrides": OVERRIDES, "rounds": rows,
        "told_train_env_steps_per_s": round(a.steps / told_s, 1),
        "serial_pipeline_env_steps_per_s": round(rows[0]["pipeline_env_steps"] / ding_s, 1),
        "ratio_pipeline_over_told_s_per_step": round((ding_s / rows[0]["pipeline_env_steps"]) / (told_s / a.steps), 2),
        "note": "best of the rounds each side; the pipeline's time is its own (serial_pipeline's call), without "
                "Python's and DI-engine's import; told train's includes its process start",
    }
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps({k: v for k, v in summary.items() if k != "rounds"}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
