"""told sweep (local pool and a local Ray instance), told sweep --status (states, and the variant
names the plots take from it), live rerun streams (told train --rerun) and scripts/to_rrd.py,
end to end on tiny random-policy runs."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TOLD = shutil.which("told")
RERUN = shutil.which("rerun")
pytestmark = pytest.mark.skipif(TOLD is None, reason="needs the told binary on PATH (eval \"$(scripts/bootstrap.sh --env)\")")

SPEC = """
name = "tiny"
[run]
algos = ["random"]
tasks = ["CartPole-v1"]
seeds = [0, 1, 2]
steps = {steps}
eval_every = 50
eval_episodes = 2
out = "runs"
"""


def told(*args: str, cwd: Path, check: bool = True) -> subprocess.CompletedProcess:
    out = subprocess.run([TOLD, *args], cwd=cwd, capture_output=True, text=True, timeout=600)
    if check and out.returncode != 0:
        raise AssertionError(f"told {' '.join(args)} failed:\n{out.stdout}\n{out.stderr}")
    return out


def status(cwd: Path) -> dict[str, dict]:
    out = told("sweep", "s.toml", "--status", cwd=cwd)
    return {Path(s["dir"]).parent.name + "/" + Path(s["dir"]).name: s for s in map(json.loads, out.stdout.splitlines())}


def test_sweep_skips_complete_runs_restarts_broken_ones_and_reports_conflicts(tmp_path):
    (tmp_path / "s.toml").write_text(SPEC.format(steps=100))
    assert {s["state"] for s in status(tmp_path).values()} == {"start"}
    out = told("sweep", "s.toml", "--jobs", "2", cwd=tmp_path)
    assert "3 runs: 0 complete, 0 to resume, 3 to start" in out.stderr
    for seed in range(3):
        rows = (tmp_path / f"runs/default/seed_{seed}/eval.csv").read_text().splitlines()
        assert [r.split(",")[0] for r in rows[1:]] == ["0", "50", "100"]
    assert {s["state"] for s in status(tmp_path).values()} == {"complete"}
    assert "3 complete, 0 to resume, 0 to start" in told("sweep", "s.toml", cwd=tmp_path).stderr
    # An interrupted run without a checkpoint starts again; a folder holding another run
    # (here: seed 2 made with 50 steps) is reported and left alone, and the sweep fails.
    run1 = tmp_path / "runs/default/seed_1/run.json"
    run1.write_text(run1.read_text().replace('"status": "complete"', '"status": "running"'))
    # (Both checkpoints gone: with checkpoint.prev alone it would be resumed.)
    for ckpt in ("checkpoint", "checkpoint.prev"):
        shutil.rmtree(tmp_path / f"runs/default/seed_1/{ckpt}", ignore_errors=True)
    run2 = tmp_path / "runs/default/seed_2/run.json"
    head = json.loads(run2.read_text())
    head["config"]["steps"] = 50
    run2.write_text(json.dumps(head))
    st = status(tmp_path)
    assert (st["default/seed_0"]["state"], st["default/seed_1"]["state"], st["default/seed_2"]["state"]) == ("complete", "start", "different")
    assert "steps is 50, the spec says 100" in st["default/seed_2"]["why"]
    out = told("sweep", "s.toml", cwd=tmp_path, check=False)
    assert out.returncode != 0
    assert "NOT RUN tiny/default/seed_2" in out.stderr and "delete it to rerun" in out.stderr
    assert "done   tiny/default/seed_1" in out.stderr
    assert json.loads(run1.read_text())["status"] == "complete"
    assert json.loads(run2.read_text())["config"]["steps"] == 50, "left alone"


def test_sweep_on_a_local_ray_instance(tmp_path):
    (tmp_path / "s.toml").write_text(SPEC.format(steps=60))
    out = told("sweep", "s.toml", "--ray", "local", cwd=tmp_path)
    assert "on Ray" in out.stderr, out.stderr
    for seed in range(3):
        head = json.loads((tmp_path / f"runs/default/seed_{seed}/run.json").read_text())
        assert head["status"] == "complete" and head["config"]["seed"] == seed


LONG = """
name = "long"
[run]
algos = ["random"]
tasks = ["Pendulum-v1"]
seeds = [0, 1, 2]
steps = 1_000_000_000
eval_every = 100_000_000
eval_episodes = 1
out = "runs"
"""


def start_long_ray_sweep(tmp_path: Path) -> subprocess.Popen:
    """A Ray sweep of runs far too long to end by themselves (3 runs: on 2 CPUs one is queued),
    returned once a run has made a few episodes."""
    (tmp_path / "s.toml").write_text(LONG)
    sweep = subprocess.Popen([TOLD, "sweep", "s.toml", "--ray", "local"], cwd=tmp_path, start_new_session=True,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while not any(p.read_text().count("episode_return") >= 3 for p in tmp_path.glob("runs/default/seed_*/train.jsonl")):
        assert sweep.poll() is None and time.time() - t0 < 180, "no run started"
        time.sleep(0.5)
    return sweep


def assert_stopped_in_order(tmp_path: Path) -> None:
    """Every started run stopped as told train stops on SIGTERM (checkpointed: `interrupted`, the
    sweep resumes it); a queued one never started."""
    states = status(tmp_path)
    started = 0
    for seed in range(3):
        head = tmp_path / f"runs/default/seed_{seed}/run.json"
        if head.exists():
            assert json.loads(head.read_text())["status"] == "interrupted", f"seed {seed} was not stopped in order"
            assert states[f"default/seed_{seed}"]["state"] == "resume"
            started += 1
        else:
            assert states[f"default/seed_{seed}"]["state"] == "start"
    assert started >= 1


def test_a_ray_sweep_stopped_by_a_signal_to_its_group_leaves_its_runs_checkpointed_to_resume(tmp_path):
    # The signal goes to the sweep's whole process group, as Ctrl-C or `kill -- -PGID` sends it.
    sweep = start_long_ray_sweep(tmp_path)
    os.killpg(sweep.pid, signal.SIGTERM)
    try:
        _, err = sweep.communicate(timeout=180)
    except subprocess.TimeoutExpired:
        os.killpg(sweep.pid, signal.SIGKILL)
        raise AssertionError("the sweep did not stop within 180 s of SIGTERM") from None
    assert sweep.returncode == 1, err
    assert "stopped: 3 of 3 runs not finished; the started ones checkpointed where they were" in err, err
    assert_stopped_in_order(tmp_path)


def test_a_ray_driver_whose_sweep_is_killed_stops_its_runs_in_order(tmp_path):
    # SIGKILL to the sweep alone: it cannot forward anything; the driver sees its parent gone.
    sweep = start_long_ray_sweep(tmp_path)
    sweep.kill()
    sweep.wait(timeout=60)
    t0 = time.time()
    while any(json.loads(p.read_text())["status"] == "running" for p in tmp_path.glob("runs/default/seed_*/run.json")):
        assert time.time() - t0 < 180, "runs still training 180 s after their sweep was killed"
        time.sleep(0.5)
    # The driver, which still holds the sweep's stderr, ends too.
    _, err = sweep.communicate(timeout=180)
    assert "the sweep that started this driver is gone" in err, err
    assert_stopped_in_order(tmp_path)


NAMED = """
name = "named"
[run]
algos = [{algos}]
tasks = [{tasks}]
seeds = [0, 1]
steps = 100
out = "runs"
[quick]
seeds = [5]
{settings}
"""


def variants(cwd: Path, algos: str, tasks: str, settings: str = "", profile: str = "full") -> list[tuple[str, str, str, int, str]]:
    (cwd / "n.toml").write_text(NAMED.format(algos=algos, tasks=tasks, settings=settings))
    out = told("sweep", "n.toml", "--profile", profile, "--status", cwd=cwd)
    lines = [json.loads(line) for line in out.stdout.splitlines()]
    for s in lines:
        assert s["spec"] == "named" and Path(s["dir"]) == Path("runs") / s["variant"] / f"seed_{s['seed']}"
        assert s["label"] == f"named/{s['variant']}/seed_{s['seed']}"
    return [(s["variant"], s["setting"], s["variant_label"], s["seed"], s["state"]) for s in lines]


def test_status_names_each_runs_variant_as_the_sweep_does(tmp_path):
    two = '[[settings]]\nname = "a"\nlabel = "setting A"\n[[settings]]\nname = "b"\n'
    # One algo and one task: the setting's name; with no settings, "default" labelled by the algo.
    assert variants(tmp_path, '"random"', '"CartPole-v1"') == [("default", "default", "random", s, "start") for s in (0, 1)]
    assert [v[:3] for v in variants(tmp_path, '"random"', '"CartPole-v1"', two)[::2]] == [("a", "a", "setting A"), ("b", "b", "b")]
    # Several algos and tasks: algo_task[_setting] (':' in a task id becomes '_'), algo first.
    got = variants(tmp_path, '"random", "tdmpc2"', '"CartPole-v1", "gym:Acrobot-v1"')
    assert [v[:3] for v in got[::2]] == [
        ("random_CartPole-v1", "default", "random"), ("random_gym_Acrobot-v1", "default", "random"),
        ("tdmpc2_CartPole-v1", "default", "tdmpc2"), ("tdmpc2_gym_Acrobot-v1", "default", "tdmpc2"),
    ]
    got = variants(tmp_path, '"random", "tdmpc2"', '"CartPole-v1"', two)
    assert [v[:3] for v in got[::2]] == [("random_a", "a", "setting A"), ("random_b", "b", "b"), ("tdmpc2_a", "a", "setting A"), ("tdmpc2_b", "b", "b")]
    # A setting that --profile quick leaves out is listed as skipped, under the quick seeds.
    skipping = two.replace('name = "b"\n', 'name = "b"\nquick = false\nset = ["horizon=3"]\n')
    assert variants(tmp_path, '"random"', '"CartPole-v1"', skipping, "quick") == [("a", "a", "setting A", 5, "start"), ("b", "b", "b", 5, "skipped")]


@pytest.mark.skipif(RERUN is None, reason="needs rerun-sdk's rerun command (scripts/requirements.txt)")
def test_live_rerun_stream_and_to_rrd(tmp_path):
    # two variants with the same algorithm, env and seed, and a second folder with a variant of the same name
    told("train", "--algo", "random", "--env", "CartPole-v1", "--seed", "3", "--steps", "100", "--eval-every", "50",
         "--eval-episodes", "2", "--out", "runs/a/seed_3", "--quiet", "--rerun", "live.rrd", cwd=tmp_path)
    told("train", "--algo", "random", "--env", "CartPole-v1", "--seed", "3", "--steps", "100", "--eval-every", "50",
         "--eval-episodes", "1", "--out", "runs/b/seed_3", "--quiet", cwd=tmp_path)
    told("train", "--algo", "random", "--env", "CartPole-v1", "--seed", "3", "--steps", "100", "--eval-every", "50",
         "--eval-episodes", "1", "--out", "other/a/seed_3", "--quiet", cwd=tmp_path)
    subprocess.run([sys.executable, str(ROOT / "scripts/to_rrd.py"), "runs", "other", "--out", "all.rrd"], cwd=tmp_path, check=True, timeout=300)
    named = "random/CartPole-v1/{}/seed_3"
    expect = {
        "live.rrd": [named.format("a")],  # the live stream names it as to_rrd does
        "all.rrd": ["runs/" + named.format("a"), "other/" + named.format("a"), named.format("b")],
    }
    for rrd, runs in expect.items():
        verify = subprocess.run([RERUN, "rrd", "verify", rrd], cwd=tmp_path, capture_output=True, text=True, timeout=300)
        assert verify.returncode == 0, verify.stdout + verify.stderr
        printed = subprocess.run([RERUN, "rrd", "print", rrd], cwd=tmp_path, capture_output=True, text=True, timeout=300).stdout
        if rrd == "live.rrd":
            assert "/train/episode_return" in printed
        for r in runs:
            assert f"runs/{r}/eval/return" in printed, printed[:2000]
    printed = subprocess.run([RERUN, "rrd", "print", "all.rrd"], cwd=tmp_path, capture_output=True, text=True, timeout=300).stdout
    assert f" /runs/{named.format('a')}/" not in printed  # the shared name is not used bare


def test_to_rrd_names_are_unique_wherever_the_runs_come_from():
    sys.path.insert(0, str(ROOT / "scripts"))
    import to_rrd

    found = [(Path("x/quick"), None, "t/E/a/seed_0"), (Path("y/fresh"), None, "t/E/a/seed_0"), (Path("z/quick"), None, "t/E/a/seed_0"),
             (Path("x/quick"), None, "t/E/b/seed_0")]
    assert to_rrd.unique_names(found) == ["quick/t/E/a/seed_0_1", "fresh/t/E/a/seed_0", "quick/t/E/a/seed_0_2", "t/E/b/seed_0"]
