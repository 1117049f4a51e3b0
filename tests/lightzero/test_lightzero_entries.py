"""LightZero's and DI-engine's own entries on told's envs and policy.

- ``lzero.entry.train_muzero`` from LightZero's zoo configs (MuZero on CartPole, Sampled
  EfficientZero on Pendulum) with the env type changed to ``told_*``; the other changes only
  size the run for a test (CPU, a few hundred env steps, fewer envs, updates and simulations).
- ``ding.entry.serial_pipeline`` with the told policy (TD-MPC2 and TOLD-ZERO) from the configs
  in benchmarks/lightzero/*_ding_config.py: each collected env step is stored once in the
  agent's buffer, and the updates follow told's schedule.

Runs in the LightZero environment (see conftest.py).
"""

from __future__ import annotations

import copy
import importlib
import json
import re
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
from ding.utils import ENV_REGISTRY
from easydict import EasyDict

from lightzero_adapter import _native
from lightzero_adapter.ding_envs import ToldCartPoleEnv, ToldPendulumEnv
from lightzero_adapter.train import load_config

ROOT = Path(__file__).resolve().parents[2]


def _final_rewards(exp: Path) -> list[float]:
    """The episode returns LightZero's evaluator logged."""
    text = (exp / "log" / "evaluator" / "evaluator_logger.txt").read_text()
    return [float(x) for x in re.findall(r"finish episode, final reward: (-?[0-9.]+)", text)]


def _train_iterations(exp: Path) -> int:
    """The learner's iterations, from the checkpoint it writes when the run ends."""
    return max(int(p.name.split("_")[1].split(".")[0]) for p in (exp / "ckpt").glob("iteration_*.pth.tar"))


def _zoo(module: str, env_type: str, exp: str, **sizes: Any) -> tuple[EasyDict, EasyDict]:
    mod = importlib.import_module(module)
    main, create = copy.deepcopy(mod.main_config), copy.deepcopy(mod.create_config)
    create.env.type = env_type  # the one change that matters
    create.env.import_names = ["lightzero_adapter.ding_envs"]
    main.exp_name = exp
    main.policy.cuda = False
    for key, value in sizes.items():  # a test's size
        section = main.env if key in ("collector_env_num", "evaluator_env_num", "n_evaluator_episode") else main.policy
        section[key] = value
        if key in ("collector_env_num", "evaluator_env_num"):
            main.policy[key] = value
    return main, create


TEST_SIZE = dict(collector_env_num=2, n_episode=2, evaluator_env_num=2, n_evaluator_episode=2)


def test_train_muzero_runs_lightzeros_cartpole_config_on_told_cartpole(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from lzero.entry import train_muzero

    monkeypatch.chdir(tmp_path)  # LightZero writes under "./" + exp_name
    main, create = _zoo("zoo.classic_control.cartpole.config.cartpole_muzero_config", "told_cartpole", "mz",
                        **TEST_SIZE, update_per_collect=10, num_simulations=8, batch_size=32)
    assert main.env.continuous is False and main.env.manually_discretization is False  # the zoo's keys, kept
    train_muzero([main, create], seed=0, max_env_step=200)
    returns = _final_rewards(tmp_path / "mz")
    # evaluated at the start and after training; CartPole-v0 returns are whole steps in [1, 200]
    assert len(returns) >= 2 and all(1 <= r <= 200 and r == int(r) for r in returns)
    # the learner trained on LightZero's game buffer, built from our envs' rewards and observations
    assert _train_iterations(tmp_path / "mz") >= 10


def test_sampled_efficientzero_runs_lightzeros_pendulum_config_on_told_pendulum(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from lzero.entry import train_muzero

    monkeypatch.chdir(tmp_path)
    main, create = _zoo("zoo.classic_control.pendulum.config.pendulum_cont_sampled_efficientzero_config", "told_pendulum",
                        "sez", collector_env_num=1, n_episode=1, evaluator_env_num=1, n_evaluator_episode=1,
                        update_per_collect=10, num_simulations=8, batch_size=32, eval_freq=10)
    assert main.policy.model.continuous_action_space is True
    train_muzero([main, create], seed=0, max_env_step=400)  # two collects, an evaluation between them
    returns = _final_rewards(tmp_path / "sez")
    # one 200-step episode each evaluation: a return in Pendulum's range
    assert len(returns) >= 2 and all(-16.28 * 200 <= r <= 0 for r in returns)
    assert _train_iterations(tmp_path / "sez") >= 10


class _Counting:
    """Counts the env steps of collector envs (DI-engine seeds those with dynamic_seed=True),
    and those of the episodes they have not finished (still in DI-engine's collector)."""

    collected: ClassVar[int] = 0
    instances: ClassVar[list[Any]] = []

    def seed(self, seed: int, dynamic_seed: bool = True) -> None:
        super().seed(seed, dynamic_seed)  # type: ignore[misc]
        self._counted = dynamic_seed
        self._open_steps = 0
        type(self).instances.append(self)

    def reset(self) -> Any:
        self._open_steps = 0
        return super().reset()  # type: ignore[misc]

    def step(self, action: Any) -> Any:
        t = super().step(action)  # type: ignore[misc]
        if getattr(self, "_counted", False):
            type(self).collected += 1
            self._open_steps = 0 if t.done else self._open_steps + 1
        return t

    @classmethod
    def unfinished(cls) -> int:
        return sum(e._open_steps for e in cls.instances if getattr(e, "_counted", False))


@ENV_REGISTRY.register("told_pendulum_counted")
class _CountedPendulum(_Counting, ToldPendulumEnv):
    pass


@ENV_REGISTRY.register("told_cartpole_counted")
class _CountedCartPole(_Counting, ToldCartPoleEnv):
    pass


@pytest.mark.parametrize(
    ("config", "env_type", "overrides", "max_env_step"),
    [
        ("pendulum_tdmpc2_ding_config.py", "told_pendulum_counted", ["seed_steps=200", "batch_size=8", "horizon=3", "iterations=2"], 1200),
        ("cartpole_v0_told_zero_ding_config.py", "told_cartpole_counted", ["seed_steps=50", "batch_size=8", "simulations=4"], 300),
    ],
)
def test_serial_pipeline_stores_each_collected_step_once_and_follows_tolds_schedule(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, config: str, env_type: str, overrides: list[str], max_env_step: int,
) -> None:
    from ding.entry import serial_pipeline

    monkeypatch.chdir(tmp_path)
    main, create = load_config(ROOT / "benchmarks" / "lightzero" / config)
    main.exp_name = "ding"
    main.policy.overrides = overrides
    main.policy.learn.update_per_collect = 3  # more learner calls than needed: the extra ones make no update
    main.env.evaluator_env_num = main.env.n_evaluator_episode = 1
    create.env.type = env_type
    counter = ENV_REGISTRY.get(env_type)
    counter.collected, counter.instances = 0, []
    policy = serial_pipeline((main, create), seed=0, max_env_step=max_env_step)
    agent = policy._agent  # noqa: SLF001 (the NativeAgent behind the policy)
    stored = policy.env_steps_stored
    # every step of every finished episode, once, though DI-engine's learner replayed its samples
    # 3 times a collect (the steps of episodes still open when the run stopped were never handed on)
    assert counter.collected >= max_env_step
    assert stored == counter.collected - counter.unfinished()
    assert agent.buffer_len == stored
    utd = json.loads(_native.preset_config(main.policy.preset, overrides))["utd"]
    seed_steps = agent.seed_steps
    # told's schedule over the steps stored: seed_steps updates at the end of the seed phase, then utd per step
    assert agent.updates == seed_steps + int((stored - seed_steps) * utd)
    assert agent.buffer_episodes >= 2
    assert (tmp_path / "ding" / "log" / "evaluator").is_dir()


def test_interleaved_episodes_are_refused_with_the_fix() -> None:
    from ding.config import compile_config
    from ding.envs import BaseEnvTimestep
    from ding.policy import create_policy

    main, create = load_config(ROOT / "benchmarks" / "lightzero" / "pendulum_tdmpc2_ding_config.py")
    main.policy.overrides = ["seed_steps=20", "batch_size=8"]
    cfg = compile_config(main, seed=0, auto=True, create_cfg=create, save_cfg=False)
    policy = create_policy(cfg.policy, enable_field=["learn", "collect", "eval"])
    rng = np.random.default_rng(0)

    def stretch(n: int) -> list[dict[str, Any]]:
        o = rng.normal(size=3).astype(np.float32)
        out = []
        for t in range(n):
            nxt = rng.normal(size=3).astype(np.float32)
            obs = {"observation": o, "action_mask": None, "to_play": -1, "timestep": t}
            ts = BaseEnvTimestep({**obs, "observation": nxt, "timestep": t + 1}, np.float32(-1.0), False,
                                 {"terminated": False, "truncated": False})
            out.append(policy.collect_mode.process_transition(obs, {"action": np.zeros(1, np.float32)}, ts))
            o = nxt
        return out

    first = stretch(5)
    policy.collect_mode.get_train_sample(first[:3])
    policy.collect_mode.get_train_sample(first[3:])  # the same episode continues: fine
    with pytest.raises(RuntimeError, match=r"traj_len_inf=True"):
        policy.collect_mode.get_train_sample(stretch(2))  # another env's stretch while it is open
    assert policy.env_steps_stored == 5
