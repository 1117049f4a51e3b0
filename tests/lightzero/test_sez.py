"""LightZero's own algorithms on told's protocol (lightzero_adapter.sez): a tiny run end to end.

Runs in the LightZero environment (see conftest.py).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lightzero_adapter import sez
from told_harness.runs import read_eval


def test_sez_on_pendulum_evaluates_on_our_cadence_and_writes_our_format(tmp_path: Path) -> None:
    # a smaller search and batch than the zoo's, so that the test takes a minute, not four
    small = {"policy.num_simulations": 8, "policy.batch_size": 64}
    rows = sez.run("pendulum", seed=1, max_env_step=400, out=tmp_path / "run", eval_every=200, eval_episodes=1,
                   quiet=True, changes=small)
    assert [r["step"] for r in rows] == [0, 200, 400]
    assert all(r["episodes"] == 1 and -16.28 * 200 <= r["reward_min"] <= r["reward_max"] <= 0 for r in rows)
    assert [r["step"] for r in read_eval(tmp_path / "run" / "eval.csv")] == [0, 200, 400]
    head = json.loads((tmp_path / "run" / "run.json").read_text())
    assert head["zoo_config"].endswith("pendulum_cont_sampled_efficientzero_config")
    assert head["replay_ratio"] == 0.25 and head["env_steps"] == 400
    # one 200-step episode per collect (eval_every / 200 collector envs)
    assert head["changes"]["policy.n_episode"] == {"zoo": 8, "here": 1}
    assert head["changes"]["policy.num_simulations"] == {"zoo": 50, "here": 8}
    assert head["num_simulations"] == 8 and head["batch_size"] == 64
    # replay_ratio updates per collected transition once the buffer holds more than a batch
    assert head["updates"] == 0.25 * 400 and head["update_to_data"] == 0.25
    assert head["status"] == "complete"
    # written by told-core's writer (the extension's RunWriter), as told train writes its folders:
    # its machine fields, RFC 3339 times, train.jsonl, the lock released at the end
    assert {"os", "arch", "cpu", "cores", "memory_gib", "torch_threads", "cuda_available"} <= set(head["machine"])
    assert head["start_time"].endswith("Z") and head["end_time"].endswith("Z")
    assert head["changes"]["env.stop_value"]["here"] == "inf" and head["seed"] == 1 and head["python"]
    assert (tmp_path / "run" / "train.jsonl").exists() and not (tmp_path / "run" / "run.lock").exists()
    assert (tmp_path / "run" / "lightzero" / "log").is_dir() and not (tmp_path / "run" / "lightzero" / "ckpt").exists()


def test_cartpole_v1_runs_the_zoos_cartpole_config_on_tolds_500_step_env(tmp_path: Path) -> None:
    from easydict import EasyDict

    from lightzero_adapter.ding_envs import ToldCartPoleEnv

    small = {"policy.num_simulations": 4, "policy.update_per_collect": 2, "env.collector_env_num": 2,
             "policy.collector_env_num": 2, "policy.n_episode": 2}
    rows = sez.run("cartpole-v1", seed=100, max_env_step=300, out=tmp_path / "run", algo="mz", eval_every=300,
                   eval_episodes=2, quiet=True, changes=small)
    assert rows[0]["step"] == 0 and rows[-1]["step"] >= 300
    head = json.loads((tmp_path / "run" / "run.json").read_text())
    assert head["env"] == "CartPole-v1" and head["zoo_config"].endswith("cartpole_muzero_config")
    assert head["changes"]["env.env_id"] == {"zoo": "CartPole-v0", "here": "CartPole-v1"}
    assert head["changes"]["create.env.type"] == {"zoo": "cartpole_lightzero", "here": "told_cartpole"}
    # the env that config makes runs to v1's time limit, not the zoo env's 200 steps
    env = ToldCartPoleEnv(EasyDict(env_id="CartPole-v1"))
    assert env.max_episode_steps == 500


def test_an_unknown_pair_names_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="--env pendulum --algo sampled_efficientzero"):
        sez.zoo_config("pendulum", "alphazero")


@pytest.mark.parametrize(("env", "algo"), sorted(sez.ZOO_CONFIGS))
def test_every_zoo_config_is_lightzeros_for_its_task_and_algorithm(env: str, algo: str) -> None:
    main, create, module = sez.zoo_config(env, algo)
    assert module == sez.ZOO_CONFIGS[(env, algo)]
    assert create["policy"]["type"] == algo
    # the task's LightZero env (Pendulum's, CartPole's, BipedalWalker's own classes)
    assert create["env"]["type"].startswith({"pendulum": "pendulum", "cartpole": "cartpole", "cartpole-v1": "cartpole", "bipedalwalker": "bipedalwalker"}[env])
    # deep copies: changing one leaves the module's config as it was
    main["policy"]["num_simulations"] = -1
    assert sez.zoo_config(env, algo)[0]["policy"]["num_simulations"] != -1


def test_told_sweep_runs_a_lightzero_algo_and_then_reuses_it(tmp_path: Path) -> None:
    import os
    import shutil
    import subprocess
    import sys

    told = shutil.which("told")
    if told is None:
        pytest.skip("no told binary on PATH (cargo build --release -p told-cli)")
    spec = tmp_path / "lz.toml"
    spec.write_text(f"""
name = "lz"
[run]
algos = ["lightzero:muzero"]
tasks = ["CartPole-v1"]
seeds = [100]
steps = 200
eval_every = 200
eval_episodes = 2
set = ["policy.num_simulations=4", "policy.update_per_collect=2", "env.collector_env_num=2", "policy.collector_env_num=2", "policy.n_episode=2"]
out = "{tmp_path / 'runs'}"
[tuning]
seeds = []
what = "none"
""")
    # as `eval "$(scripts/bootstrap.sh --env --lightzero)"` leaves it: the active environment is
    # LightZero's, the project's is elsewhere, no TOLD_LIGHTZERO_PYTHON
    env = {k: v for k, v in os.environ.items() if k != "TOLD_LIGHTZERO_PYTHON"}
    env.update(VIRTUAL_ENV=sys.prefix, TOLD_VENV=str(tmp_path / "project-venv"))
    first = subprocess.run([told, "sweep", str(spec), "--jobs", "1"], capture_output=True, text=True, env=env, timeout=600)
    assert first.returncode == 0, first.stderr
    run = tmp_path / "runs" / "default" / "seed_100"
    head = json.loads((run / "run.json").read_text())
    assert head["status"] == "complete" and head["algo"] == "lightzero:muzero" and head["env"] == "CartPole-v1"
    assert head["changes"]["policy.num_simulations"] == {"zoo": 25, "here": 4}
    assert read_eval(run / "eval.csv")[0]["step"] == 0
    # the finished run matches the spec: the second sweep starts nothing
    again = subprocess.run([told, "sweep", str(spec), "--jobs", "1"], capture_output=True, text=True, env=env, timeout=120)
    assert again.returncode == 0 and "1 complete" in again.stderr, again.stderr


def test_set_values_are_read_as_json_else_as_strings() -> None:
    assert sez.parse_changes(["policy.replay_ratio=1.0", "create.env.type=told_cartpole", "policy.use_priority=false"]) == {
        "policy.replay_ratio": 1.0, "create.env.type": "told_cartpole", "policy.use_priority": False}
    with pytest.raises(ValueError, match="PATH=VALUE"):
        sez.parse_changes(["policy.replay_ratio"])
