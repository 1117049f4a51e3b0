"""scripts/probe_report.py on a synthetic probe.jsonl: evaluations split at the bar into held
and dip, failing episodes apart from those the time limit ended, and CartPole's ends classed
by the limit that ended them."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("probe_report", ROOT / "scripts" / "probe_report.py")
probe_report = importlib.util.module_from_spec(spec)
spec.loader.exec_module(probe_report)


def episode(length: int, final_obs, err: float) -> dict:
    m = {k: err for k in probe_report.MEASURES}
    return {"return": float(length), "length": length, "terminated": length < 500, "final_obs": final_obs, "all": m, "tail": m}


def test_dips_and_ends_are_told_apart(tmp_path: Path):
    recs = [
        {"step": 0, "episodes": [episode(20, [0, 0, 0.3, 0], 9.0)]},  # before --from-step
        {"step": 500, "episodes": [episode(500, [0.1, 0, 0, 0], 1.0), episode(500, [2.0, 0, 0, 0], 1.0)]},
        {"step": 1000, "episodes": [episode(300, [-2.5, 0, 0.01, 0], 4.0), episode(100, [0.2, 0, -0.25, 0], 2.0)]},
    ]
    (tmp_path / "probe.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    out = probe_report.report([tmp_path], bar=475, from_step=500)[str(tmp_path)]
    assert out["dip_steps"] == [1000]
    held, dip = out["held"], out["dip"]
    assert held["evaluations"] == 1 and held["ends"]["time limit"] == 2 and held["failing_length"] is None
    assert dip["ends"] == {"time limit": 0, "cart": 1, "pole": 1, "terminated": 0}
    assert dip["failing_length"] == 200
    assert dip["failing.all"]["root_value_err"] == 3.0
    assert dip["final_x_failing"] == (2.5 + 0.2) / 2
