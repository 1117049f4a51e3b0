"""LightZero's own algorithms on told's protocol (lightzero_adapter.sez): a tiny run end to end.

Runs in the LightZero environment (see conftest.py).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lightzero_adapter import sez
from told_harness.runs import read_eval, read_train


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


def test_an_interrupted_run_resumes_from_the_state_of_its_last_evaluation(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import numpy as np
    import torch

    small = {"policy.num_simulations": 8, "policy.batch_size": 64}
    out = tmp_path / "run"
    args = dict(env="pendulum", seed=1, max_env_step=400, out=out, eval_every=200, eval_episodes=1, quiet=True, changes=small)
    real_save, saves = sez._save_state, []

    def save_then_stop(*a: object, **k: object) -> None:
        real_save(*a, **k)
        saves.append(1)
        if len(saves) == 2:  # the state of the evaluation at env step 200
            raise KeyboardInterrupt("interrupted after the second saved state")

    monkeypatch.setattr(sez, "_save_state", save_then_stop)
    with pytest.raises(KeyboardInterrupt):
        sez.run(**args)
    state = out / "lightzero" / sez.RESUME_STATE
    assert state.exists()
    kept = (out / "eval.csv").read_text()
    assert [r["step"] for r in read_eval(out / "eval.csv")] == [0, 200]
    # another run's state is refused, naming the difference
    with pytest.raises(ValueError, match="seed: 1 there, 2 here"):
        sez.run(**{**args, "seed": 2}, resume=True)
    monkeypatch.setattr(sez, "_save_state", real_save)

    # the saved models, counters and random states are the ones the resumed run starts from
    real_restore, seen = sez._restore, {}

    def restore_and_look(saved: dict, policy: object, learner: object, collector: object, env: object) -> None:
        real_restore(saved, policy, learner, collector, env)
        now = policy._state_dict_learn()
        seen["same_model"] = all(torch.equal(now["model"][k], v) for k, v in saved["learn"]["model"].items())
        seen["same_target"] = all(torch.equal(now["target_model"][k], v) for k, v in saved["learn"]["target_model"].items())
        seen["same_numpy_rng"] = all(np.array_equal(a, b) for a, b in zip(np.random.get_state(), saved["rng"]["numpy"]))
        seen["iters"] = (learner.train_iter, collector.envstep, saved["step"])
        seen["transitions"] = saved["replay_buffer"].get_num_of_transitions()

    monkeypatch.setattr(sez, "_restore", restore_and_look)
    rows = sez.run(**args, resume=True)
    assert seen["same_model"] and seen["same_target"] and seen["same_numpy_rng"], seen
    assert seen["iters"] == (50, 200, 200) and seen["transitions"] == 200, seen
    # the rows up to the state kept as they were, the rest appended; the learner's iterations
    # go on from the state's (0.25 updates per env step), not from 0
    assert (out / "eval.csv").read_text().startswith(kept)
    assert [(r["step"], r["updates"]) for r in rows] == [(0, 0), (200, 50), (400, 100)]
    head = json.loads((out / "run.json").read_text())
    assert head["status"] == "complete" and len(head["resumed_at"]) == 1 and head["updates"] == 100
    # one 200-step episode a collect, logged once each across the resume
    episodes = [(r["episode"], r["step"]) for r in read_train(out / "train.jsonl")]
    assert episodes == [(0, 200), (1, 400)], episodes
    # DI-engine's logs go on in the same folder; the state is gone once the run is complete
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["lightzero"]
    assert not state.exists()
    with pytest.raises(FileNotFoundError, match="saved no state"):
        sez.run(**args, resume=True)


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
