"""told_harness (run-folder reader, statistics, plots, claims, rerun sink) imports neither torch
nor lightzero_adapter (whose package imports torch and the extension module): every module of
it, in a fresh interpreter, and the imports its functions make when called (rliable,
matplotlib)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

PROBE = """
import importlib, json, pkgutil, sys
from pathlib import Path
import told_harness
names = sorted(m.name for m in pkgutil.iter_modules(told_harness.__path__, "told_harness."))
for name in names:
    importlib.import_module(name)
from told_harness import plots, runs, stats
stats.iqm_with_ci({"a": [1.0, 2.0, 3.0, 4.0]}, reps=20)
spec = runs.Spec(Path("none.toml"), "none", None, "none", {}, [], {}, [], "quick")
plots.plot_spec(spec, Path(sys.argv[1]) / "none.png")
heavy = sorted(m for m in sys.modules if m.split(".")[0] in ("torch", "lightzero_adapter"))
print(json.dumps({"modules": names, "heavy": heavy}))
"""


def test_no_told_harness_module_imports_torch_or_the_extension(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    out = subprocess.run([sys.executable, "-c", PROBE, str(tmp_path)], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert {"told_harness.runs", "told_harness.stats", "told_harness.plots", "told_harness.claims", "told_harness.rerun_sink"} <= set(got["modules"])
    assert got["heavy"] == [], f"told_harness imported {got['heavy'][:5]}"


def test_rliable_imports_in_the_main_environment():
    """`from rliable import library` as a user writes it, in a fresh interpreter, with no shim
    (the pins in scripts/requirements.txt keep arch and pandas importable together)."""
    code = "from rliable import library, metrics; import numpy as np; print(library.get_interval_estimates({'a': np.ones((4, 1))}, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=10)[0]['a'][0])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert float(out.stdout.strip()) == 1.0
