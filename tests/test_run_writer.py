"""lightzero_adapter._native.RunWriter: told-core's run-folder writer (the one told train uses)
for the runs driven from Python; what it writes, told_harness.runs reads."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from lightzero_adapter._native import RunWriter
from told_harness import runs


def test_a_run_folder_in_tolds_format(tmp_path: Path) -> None:
    d = tmp_path / "v" / "seed_3"
    w = RunWriter(d, {"algo": "lightzero:sez", "seed": 3, "config": {"batch": 64, "stop": math.inf, "path": Path("x")}})
    assert (d / "run.lock").exists(), "the writer holds the folder's lock"
    head = json.loads((d / "run.json").read_text())
    # The writer's own fields, as told train writes them.
    assert head["status"] == "running" and head["end_time"] is None and head["start_time"].endswith("Z")
    assert {"hostname", "os", "arch", "cpu", "cores", "memory_gib", "torch_threads", "cuda_available"} <= set(head["machine"])
    assert head["git_revision"] and isinstance(head["command"], list)
    # Python values as JSON: a non-finite float as a string, other objects as their repr.
    assert head["config"] == {"batch": 64, "stop": "inf", "path": repr(Path("x"))}
    row = w.eval(0, [-5.0, -7.0], wall_s=1.25)
    assert row == {"step": 0, "reward": -6.0, "seed": 3, "reward_std": 1.0, "reward_min": -7.0, "reward_max": -5.0, "episodes": 2, "wall_s": 1.25, "updates": None}
    assert w.eval(200, np.array([1.0, 2.0, 3.0]), updates=50)["updates"] == 50
    w.train({"step": 10, "loss": 0.5, "ok": True})
    w.set("updates", 7)
    assert (d / "eval.csv").read_text().splitlines()[0] == ",".join(runs.EVAL_COLUMNS)
    assert [r["step"] for r in runs.read_eval(d / "eval.csv")] == [0, 200] == [r["step"] for r in w.rows]
    # The update count where the writer gave one, left out of the row where it did not.
    assert [r.get("updates") for r in runs.read_eval(d / "eval.csv")] == [None, 50]
    assert runs.read_train(d / "train.jsonl") == [{"step": 10, "loss": 0.5, "ok": True}]
    w.finish("complete")
    head = runs.read_header(d)
    assert head["status"] == "complete" and head["end_time"].endswith("Z") and head["updates"] == 7
    assert head["wall_s"] >= 0 and head["peak_rss_mib"] > 0
    assert not (d / "run.lock").exists(), "finish releases the lock"
    v = runs.load_variant(d.parent)
    assert (v.seeds, v.complete, list(v.steps)) == ([3], 1, [0, 200])
    np.testing.assert_allclose(v.returns, [[-6.0, 2.0]])
    with pytest.raises(RuntimeError, match="finished"):
        w.eval(400, [1.0])


def test_a_folder_holding_a_run_is_refused_unless_overwritten(tmp_path: Path) -> None:
    w = RunWriter(tmp_path, {"seed": 0})
    with pytest.raises(FileExistsError, match="run.lock"):
        RunWriter(tmp_path, {"seed": 0}, overwrite=True)
    w.eval(0, [1.0])
    w.finish()
    with pytest.raises(FileExistsError, match="already holds a run.*--overwrite"):
        RunWriter(tmp_path, {"seed": 0})
    w = RunWriter(tmp_path, {"seed": 1}, overwrite=True)
    assert w.rows == [] and runs.read_header(tmp_path)["seed"] == 1


def test_bad_input_is_named(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="needs `seed`"):
        RunWriter(tmp_path / "a", {"algo": "x"})
    with pytest.raises(ValueError, match="needs `seed`"):
        RunWriter(tmp_path / "b", {"seed": -1})
    w = RunWriter(tmp_path / "c", {"seed": 0})
    with pytest.raises(ValueError, match="no episode returns"):
        w.eval(0, [])
