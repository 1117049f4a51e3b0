"""scripts/summarize_runs.py: the reach and hold figures the results READMEs quote, on small
synthetic run folders."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("summarize_runs", ROOT / "scripts" / "summarize_runs.py")
summ = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(summ)


def rows(returns: list[float]) -> list[dict[str, float]]:
    return [{"step": 100.0 * i, "reward": r, "wall_s": 10.0 * i} for i, r in enumerate(returns)]


def test_share_after_first_counts_from_the_first_reach_on():
    r = rows([10, 500, 400, 500, 500, 500, 500, 500, 500, 500, 500])
    # From step 100 on: 10 evaluations, one of them (400) below.
    assert summ.share_after_first(r, 475) == 0.9
    assert summ.share_after_first(rows([10, 20]), 475) is None


def test_held_is_the_first_reach_after_which_enough_stay():
    r = rows([10, 500, 100, 100, 500, 500, 500])
    assert summ.first_reach(r, 475) == 100
    # From 100: 4 of 6 at or above (67%); from 400: 3 of 3.
    assert summ.first_held(r, 475, 0.9) == 400
    assert summ.first_held(r, 475, 0.6) == 100
    assert summ.first_held(rows([10, 20]), 475, 0.9) is None


def write_run(d: Path, seed: int, returns: list[float]) -> None:
    d.mkdir(parents=True)
    (d / "run.json").write_text(json.dumps({"seed": seed, "status": "complete"}))
    lines = ["step,reward,seed,reward_std,reward_min,reward_max,episodes,wall_s"]
    lines += [f"{100 * i},{r},{seed},0,{r},{r},10,{10 * i}" for i, r in enumerate(returns)]
    (d / "eval.csv").write_text("\n".join(lines) + "\n")


def test_report_filters_variants_and_gives_the_wall_time_when_held(tmp_path):
    write_run(tmp_path / "a" / "seed_0", 0, [10, 200, 500, 500])
    write_run(tmp_path / "b" / "seed_0", 0, [10, 10, 10, 10])
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "summarize_runs.py"), str(tmp_path),
                          "--threshold", "475", "--variants", "a"], capture_output=True, text=True, check=True).stdout
    line = next(l for l in out.splitlines() if l.startswith("| a | 0 |"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    # variant, seed, status, first, share, held, wall when held, final, best, wall
    assert cells[3:7] == ["200", "100%", "200", "20"]
    assert not any(l.startswith("| b |") for l in out.splitlines())


def test_reach_counts_from_the_first_maximum_and_says_whether_the_bar_is_met(tmp_path):
    # 480 passes the threshold first; the bar counts from the first 500 (step 300) on.
    r = rows([10, 480, 300, 500, 500, 460, 500, 500, 500, 500, 500, 500, 500])
    assert summ.share_after_first(r, 475, 500) == 9 / 10
    assert summ.share_after_first(r, 475) == 10 / 12
    write_run(tmp_path / "a" / "seed_0", 0, [10, 480, 300, 500, 500, 460, 500, 500, 500, 500, 500, 500, 500])
    write_run(tmp_path / "a" / "seed_1", 1, [10, 480, 490, 470])
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "summarize_runs.py"), str(tmp_path),
                          "--threshold", "475", "--reach", "500"], capture_output=True, text=True, check=True).stdout
    cells = {l.split("|")[2].strip(): [c.strip() for c in l.strip().strip("|").split("|")] for l in out.splitlines() if l.startswith("| a |")}
    assert cells["0"][10:] == ["300", "90%", "yes"]
    assert cells["1"][10:] == ["never", "", "no"]
    bad = subprocess.run([sys.executable, str(ROOT / "scripts" / "summarize_runs.py"), str(tmp_path),
                          "--threshold", "475", "--reach", "400"], capture_output=True, text=True)
    assert bad.returncode != 0 and "--reach" in bad.stderr
