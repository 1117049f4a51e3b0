"""The told DI-engine policy: collect / evaluate / learn cycles through DI-engine's workers on
LightZero's own envs, its state round trip, and its errors.

Runs in the LightZero environment (see conftest.py). Small agents (the cpu preset with a
short seed phase) so a cycle takes seconds.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from easydict import EasyDict

from lightzero_adapter import _native
from lightzero_adapter.train import load_config, train

ROOT = Path(__file__).resolve().parents[2]
SMALL = ["seed_steps=20", "batch_size=8", "buffer_size=1000"]


def _configs(name: str, **told: int) -> tuple[EasyDict, EasyDict]:
    main, create = load_config(ROOT / "benchmarks" / "lightzero" / name)
    main.policy.overrides = list(main.policy.overrides) + SMALL
    main.told = EasyDict(told)
    return main, create


def _rows(run: Path) -> list[dict[str, str]]:
    with open(run / "eval.csv") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize(
    ("config", "lo", "hi"),
    [("pendulum_tdmpc2_no_mppi_config.py", -16.28 * 200, 0.0), ("cartpole_v0_told_config.py", 1.0, 200.0)],
)
def test_a_short_collect_evaluate_learn_cycle_on_lightzeros_env(tmp_path: Path, config: str, lo: float, hi: float) -> None:
    main, create = _configs(config, max_env_step=40, eval_every=20, eval_episodes=2)
    rows = train(main, create, seed=3, out=tmp_path / "run", quiet=True)
    assert [r["step"] for r in rows] == [0, 20, 40]
    assert all(r["episodes"] == 2 and lo <= r["reward_min"] <= r["reward_max"] <= hi for r in rows)
    head = json.loads((tmp_path / "run" / "run.json").read_text())
    assert head["status"] == "complete" and head["seed"] == 3
    # told train's schedule: 20 random steps, 20 updates at their end, then the preset's
    # updates per env step (cpu: 1, zero: 0.25) over the 20 steps after them
    utd = json.loads(_native.preset_config(main.policy.preset, list(main.policy.overrides)))["utd"]
    assert head["seed_steps"] == 20 and head["utd"] == utd
    assert head["updates"] == 20 + int(20 * utd)
    assert head["env_type"] == create.env.type
    assert (tmp_path / "run" / "ding" / "log").is_dir() and not (tmp_path / "run" / "ding" / "ckpt").exists()
    assert [r["step"] for r in _rows(tmp_path / "run")] == ["0", "20", "40"]
    assert list(_rows(tmp_path / "run")[0]) == [
        "step", "reward", "seed", "reward_std", "reward_min", "reward_max", "episodes", "wall_s", "updates",
    ]
    # the updates made before each evaluation: none before the first, all of them before the last
    updates = [int(r["updates"]) for r in _rows(tmp_path / "run")]
    assert updates[0] == 0 and updates[-1] == head["updates"] and updates == sorted(updates)


def test_told_zero_runs_through_the_same_pipeline(tmp_path: Path) -> None:
    main, create = _configs("cartpole_v0_told_zero_config.py", max_env_step=25, eval_every=25, eval_episodes=1)
    main.policy.overrides = list(main.policy.overrides) + ["simulations=4"]
    rows = train(main, create, seed=0, out=tmp_path / "run", quiet=True)
    assert [r["step"] for r in rows] == [0, 25]
    # 20 updates at the end of the seed phase, then 0.25 per env step (the zero preset) over 5 steps
    assert json.loads(_native.preset_config("zero", []))["utd"] == 0.25
    assert json.loads((tmp_path / "run" / "run.json").read_text())["updates"] == 20 + 1


def _policy(**policy: Any) -> Any:
    from ding.config import compile_config
    from ding.policy import create_policy

    main, create = _configs("pendulum_tdmpc2_no_mppi_config.py")
    main.pop("told")
    main.policy.update(policy)
    create.env.type = "told_pendulum"
    create.env.import_names = ["lightzero_adapter.ding_envs"]
    cfg = compile_config(main, seed=0, auto=True, create_cfg=create, save_cfg=False)
    return create_policy(cfg.policy, enable_field=["learn", "collect", "eval"])


def _obs(o: np.ndarray, t: int) -> dict[str, Any]:
    return {"observation": o, "action_mask": None, "to_play": -1, "timestep": t}


def test_the_learn_state_round_trips(tmp_path: Path) -> None:
    from ding.envs import BaseEnvTimestep

    a = _policy()
    rng = np.random.default_rng(0)
    data = []
    n = rng.normal(size=3).astype(np.float32)
    for t in range(30):
        o, n = n, rng.normal(size=3).astype(np.float32)  # one episode: each obs the last next_obs
        out = a.collect_mode.forward({0: _obs(o, t)})
        assert out[0]["action"].shape == (1,) and -1 <= float(out[0]["action"][0]) <= 1
        ts = BaseEnvTimestep(_obs(n, t + 1), np.array([-1.0], np.float32), False, {"terminated": False, "truncated": False})
        data.append(a.collect_mode.process_transition(_obs(o, t), out[0], ts))
    samples = a.collect_mode.get_train_sample(data)  # where the agent stores them
    assert a.agent.buffer_len == 30 and len(samples) == 30
    info = a.learn_mode.forward(samples)
    assert info["updates"] == 20 + 10 and info["env_step"] == 30
    # DI-engine's learner calling again with the same replayed samples: nothing stored, no update
    again = a.learn_mode.forward(samples)
    assert again["updates"] == 30 and a.agent.buffer_len == 30
    assert set(a.learn_mode.monitor_vars()) <= set(info)
    state = a.learn_mode.state_dict()
    b = _policy(seed=1)
    probe = {i: _obs(rng.normal(size=3).astype(np.float32), 0) for i in range(3)}
    before = b.eval_mode.forward(probe)
    b.learn_mode.load_state_dict(state)
    ea, eb = a.eval_mode.forward(probe), b.eval_mode.forward(probe)
    for i in probe:
        np.testing.assert_array_equal(ea[i]["action"], eb[i]["action"])
    assert any(not np.array_equal(before[i]["action"], eb[i]["action"]) for i in probe)
    assert b.agent.updates == 30
    with pytest.raises(ValueError, match="not a told policy state"):
        b.learn_mode.load_state_dict({"model": {}})


def test_lightzeros_done_only_envs_get_truncation_from_the_step_count() -> None:
    from ding.envs import BaseEnvTimestep

    p = _policy()
    o = np.zeros(3, np.float32)
    out = {"action": np.zeros(1, np.float32)}
    at_limit = p.collect_mode.process_transition(_obs(o, 199), out, BaseEnvTimestep(_obs(o, 200), np.zeros(1), True, {}))
    early = p.collect_mode.process_transition(_obs(o, 9), out, BaseEnvTimestep(_obs(o, 10), np.zeros(1), True, {}))
    assert (at_limit["terminated"], at_limit["truncated"]) == (False, True)
    assert (early["terminated"], early["truncated"]) == (True, False)


def test_bad_policy_config_names_the_fix() -> None:
    with pytest.raises(ValueError, match=r"policy.algo 'sac' is not one of \['tdmpc2', 'told', 'told-zero'\]"):
        _policy(algo="sac")
    with pytest.raises(ValueError, match="needs a discrete action space.*use tdmpc2"):
        _policy(algo="told")
    with pytest.raises(ValueError, match="unknown config key.*horizn"):
        _policy(overrides=["horizn=5"])
    with pytest.raises(ValueError, match="unknown preset 'tiny'"):
        _policy(preset="tiny")


def test_the_native_agent_checks_shapes() -> None:
    agent = _native.NativeAgent("tdmpc2", 3, 1, 200, 0, overrides=SMALL)
    with pytest.raises(ValueError, match=r"shape \(batch, 3\)"):
        agent.act(np.zeros((1, 4), np.float32), [True])
    with pytest.raises(ValueError, match="t0 has 2 flags for 1 observations"):
        agent.act(np.zeros((1, 3), np.float32), [True, False])
    z = np.zeros((1, 3), np.float32)
    with pytest.raises(ValueError, match=r"expected 1 floats in \[-1, 1\]"):
        agent.observe(z, np.zeros(2, np.float32), 0.0, z, False, False)
    with pytest.raises(ValueError, match="unknown algorithm 'ppo'"):
        _native.NativeAgent("ppo", 3, 1, 200, 0)


def test_non_finite_data_is_a_value_error_naming_env_step_and_value() -> None:
    agent = _native.NativeAgent("tdmpc2", 3, 1, 200, 0, overrides=SMALL, env_id="Pendulum-v1")
    z = np.zeros((1, 3), np.float32)
    a = np.zeros(1, np.float32)
    agent.observe(z, a, 0.0, z, False, False)
    bad = z.copy()
    bad[0, 2] = np.nan
    with pytest.raises(ValueError, match=r"^Pendulum-v1: the next observation\[2\] at env step 2 is NaN"):
        agent.observe(z, a, 0.0, bad, False, False)
    with pytest.raises(ValueError, match=r"the reward at env step 2 is -inf"):
        agent.observe(z, a, float("-inf"), z, False, False)
    # Nothing of the refused transitions was stored: the next good one is env step 2.
    agent.observe(z, a, 0.0, z, False, False)
    # An agent not told its env's id says so.
    fresh = _native.NativeAgent("tdmpc2", 3, 1, 200, 0, overrides=SMALL)
    with pytest.raises(ValueError, match=r"^the environment: the observation\[0\] at env step 1 is inf"):
        fresh.observe(np.full((1, 3), np.inf, np.float32), a, 0.0, z, False, False)


def test_told_zero_visit_temperature_is_resolved_from_total_steps() -> None:
    anneal = SMALL + ["visit_temperature_start=1.0", "visit_temperature_end=0.25"]
    with pytest.raises(ValueError, match=r"visit_temperature_steps = 0 means the run's length.*total_steps="):
        _native.NativeAgent("told-zero", 4, 2, 200, 0, overrides=anneal)
    agent = _native.NativeAgent("told-zero", 4, 2, 200, 0, overrides=anneal, total_steps=5000)
    assert json.loads(agent.describe())["config"]["visit_temperature_steps"] == 5000


def test_train_entry_point_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from lightzero_adapter.train import main

    assert main(["--config", str(tmp_path / "nope.py")]) == 2
    assert "no config file" in capsys.readouterr().err
    bad = tmp_path / "bad.py"
    bad.write_text("main_config = {}\n")
    assert main(["--config", str(bad)]) == 2
    assert "defines no create_config" in capsys.readouterr().err
    cfg = str(ROOT / "benchmarks" / "lightzero" / "pendulum_tdmpc2_no_mppi_config.py")
    # --set reaches the agent (its config check names the bad key); nothing is written
    assert main(["--config", cfg, "--out", str(tmp_path / "r"), "--set", "horizn=5"]) == 2
    assert "horizn" in capsys.readouterr().err
    assert not (tmp_path / "r" / "run.json").exists()


def test_the_command_line_overrides_the_protocol_and_adds_agent_overrides() -> None:
    import argparse

    from lightzero_adapter.train import _apply_cli

    main, _ = load_config(ROOT / "benchmarks" / "lightzero" / "pendulum_tdmpc2_no_mppi_config.py")
    a = argparse.Namespace(max_env_step=700, eval_every=None, eval_episodes=1, set=["seed_steps=200"])
    out = _apply_cli(main, a)
    assert dict(out.told) == {"max_env_step": 700, "eval_every": 1000, "eval_episodes": 1}
    assert list(out.policy.overrides) == ["mpc=false", "seed_steps=200"]
