#!/usr/bin/env python3
"""How the cost of an update, an MPPI action and a search grows, measured with `told bench`.

    python scripts/bench_scaling.py [--told BIN] [--out results/bench/scaling.json]

Runs, one libtorch thread each, on this machine:

- `told bench tdmpc2 --preset cpu` with batch 64, 256, 1,024 and horizon 3, 5, 10 (the update),
  and with 128, 512, 2,048 MPPI samples (the action);
- `told bench tdmpc2` at the presets cpu, 1 and 5 with the cpu preset's batch (64) and MPPI
  settings (128 samples, 16 elites, 8 policy trajectories, 4 iterations) held (the update and
  action against the number of parameters);
- `told bench told-zero --no-agent` with 1, 8, 32, 128 roots at 50 simulations and 25, 50, 200
  simulations at 8 roots (the frozen-model search, ms per search).

each point twice, its figure the faster of the two (interference on a shared machine only adds
time), and writes every row to the JSON, the log-log figure beside it (same name, .png) with the
ideal linear slope drawn through each series' first point, and prints each series' fitted slope
(1 is linear; above 1, worse than linear). Takes about ten minutes on a 2-core machine; run
nothing else meanwhile.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path


REPEATS = 2


def bench(told: str, args: list[str]) -> list[dict]:
    """`REPEATS` reports of one bench command (the point's figure is their minimum: on a shared
    machine interference only ever adds time)."""
    reports = []
    for _ in range(REPEATS):
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "b.json"
            cmd = [told, "bench", *args, "--out", str(out)]
            print("  $", " ".join(cmd[1:]), file=sys.stderr, flush=True)
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            reports.append(json.loads(out.read_text()))
    return reports


def slope(xs: list[float], ys: list[float]) -> float:
    """Least-squares slope of log y on log x."""
    lx, ly = [math.log(x) for x in xs], [math.log(y) for y in ys]
    mx, my = sum(lx) / len(lx), sum(ly) / len(ly)
    return sum((a - mx) * (b - my) for a, b in zip(lx, ly)) / sum((a - mx) ** 2 for a in lx)


def measure(told: str) -> tuple[dict, set]:
    series: dict[str, dict] = {}
    builds: set = set()

    def td(name: str, xlabel: str, ykey: str, points: list[tuple[float, list[str]]], updates: int, actions: int) -> None:
        xs, ys, rows = [], [], []
        for x, args in points:
            reps = bench(told, ["tdmpc2", "--updates", str(updates), "--actions", str(actions), *args])
            builds.update(r.get("git_revision") for r in reps)
            row = min((r["results"][0] for r in reps), key=lambda r: r[ykey])
            xs.append(x if x else row["num_params"])
            ys.append(row[ykey])
            rows.append({**row, "samples_ms": [r["results"][0][ykey] for r in reps], "matmul_512_gflops": [r["matmul_512_gflops"] for r in reps]})
        series[name] = {"x": xs, "y_ms": ys, "xlabel": xlabel, "y": ykey, "rows": rows}

    td("update vs batch", "batch size", "update_ms", [(b, ["--preset", "cpu", "--set", f"batch_size={b}"]) for b in (64, 256, 1024)], 10, 0)
    td("update vs horizon", "horizon", "update_ms", [(h, ["--preset", "cpu", "--set", f"horizon={h}"]) for h in (3, 5, 10)], 10, 0)
    # Model size with the cpu preset's batch and MPPI settings held, so that only the networks grow.
    same = ["--set", "batch_size=64", "--set", "num_samples=128", "--set", "num_elites=16", "--set", "num_pi_trajs=8", "--set", "iterations=4"]
    td("update vs parameters", "parameters (presets cpu, 1, 5; batch 64)", "update_ms", [(0, ["--preset", p, *same]) for p in ("cpu", "1", "5")], 5, 0)
    td("MPPI action vs samples", "MPPI samples", "mppi_action_ms", [(n, ["--preset", "cpu", "--set", f"num_samples={n}"]) for n in (128, 512, 2048)], 0, 10)
    td("MPPI action vs parameters", "parameters (presets cpu, 1, 5; 128 samples)", "mppi_action_ms", [(0, ["--preset", p, *same]) for p in ("cpu", "1", "5")], 0, 5)

    def tz(name: str, xlabel: str, points: list[tuple[int, int]]) -> None:
        xs, ys, rows = [], [], []
        for roots, sims in points:
            searches = max(3, min(200, 40_000 // (roots * sims)))
            reps = bench(told, ["told-zero", "--no-agent", "--roots", str(roots), "--simulations", str(sims), "--searches", str(searches)])
            builds.update(r.get("git_revision") for r in reps)
            gumbel = [next(r for r in rep["results"] if r["search"] == "gumbel") for rep in reps]
            row = max(gumbel, key=lambda r: r["frozen_mlp_model_sims_per_s"])
            xs.append(roots if "roots" in name else sims)
            ys.append(roots * sims / row["frozen_mlp_model_sims_per_s"] * 1e3)
            samples = [roots * sims / r["frozen_mlp_model_sims_per_s"] * 1e3 for r in gumbel]
            rows.append({**row, "roots": roots, "simulations": sims, "searches": searches, "samples_ms": samples, "matmul_512_gflops": [r["matmul_512_gflops"] for r in reps]})
        series[name] = {"x": xs, "y_ms": ys, "xlabel": xlabel, "y": "ms per Gumbel search, frozen latent-128 model", "rows": rows}

    tz("search vs roots", "roots (50 simulations)", [(r, 50) for r in (1, 8, 32, 128)])
    tz("search vs simulations", "simulations (8 roots)", [(8, s) for s in (25, 50, 200)])
    for s in series.values():
        s["slope"] = slope(s["x"], s["y_ms"])
    return series, builds


def plot(series: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 4, figsize=(16, 7.5))
    for ax, (name, s) in zip(axes.flat, series.items()):
        ax.loglog(s["x"], s["y_ms"], "o-", label=f"measured (slope {s['slope']:.2f})")
        x0, y0 = s["x"][0], s["y_ms"][0]
        ax.loglog([x0, s["x"][-1]], [y0, y0 * s["x"][-1] / x0], "k--", lw=1, label="linear from the first point")
        ax.set_title(name, fontsize=10)
        ax.set_xlabel(s["xlabel"])
        ax.set_ylabel("ms")
        ax.legend(fontsize=8)
    for ax in list(axes.flat)[len(series):]:
        ax.axis("off")
    fig.suptitle("told on this machine, one thread: cost against size (log-log)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--told", default=shutil.which("told") or "told", help="the told binary (default: told on PATH)")
    ap.add_argument("--out", type=Path, default=Path("results/bench/scaling.json"))
    a = ap.parse_args()
    series, builds = measure(a.told)
    for name, s in series.items():
        worse = " (worse than linear)" if s["slope"] > 1.1 else ""
        print(f"{name:<28} slope {s['slope']:.2f}{worse}: " + ", ".join(f"{x:g} -> {y:.2f} ms" for x, y in zip(s["x"], s["y_ms"])))
    a.out.parent.mkdir(parents=True, exist_ok=True)
    report = {"benchmark": "cost against size, one thread (scripts/bench_scaling.py)", "git_revision": sorted(str(b) for b in builds), "series": series}
    a.out.write_text(json.dumps(report, indent=1))
    plot(series, a.out.with_suffix(".png"))
    print(f"wrote {a.out} and {a.out.with_suffix('.png')}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
