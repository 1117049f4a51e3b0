"""The told_* DI-engine envs: DI-engine's own checker, and LightZero's envs seed for seed.

Runs in the LightZero environment (see conftest.py). References are LightZero 0.2.0's own env
classes and DI-engine 0.5.3's checker, run here.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from ding.envs import BaseEnvTimestep
from ding.envs.env.env_implementation_check import check_all
from ding.utils import ENV_REGISTRY
from easydict import EasyDict

from lightzero_adapter import ding_envs
from lightzero_adapter.ding_envs import CheckerView

CONFIGS: dict[str, dict[str, Any]] = {
    "told_cartpole": {},
    "told_cartpole_v1": {"env_id": "CartPole-v1"},
    "told_pendulum": {},
    "told_pendulum_discrete": {"continuous": False},
    "told_acrobot": {},
    "told_mountaincar": {},
    "told_mountaincar_continuous": {"env_id": "MountainCarContinuous-v0"},
    "told_bipedalwalker": {},
    "told_lunarlander": {},
    "told_lunarlander_continuous": {"continuous": True},
    "told_dmc": {"domain_name": "cartpole", "task_name": "swingup"},
}


def _make(case: str) -> ding_envs.ToldEnv:
    name = next(n for n in sorted(ding_envs.ENV_NAMES, key=len, reverse=True) if case.startswith(n))
    return ENV_REGISTRY.get(name)(EasyDict(CONFIGS[case]))


def test_every_told_env_is_registered_under_its_own_name() -> None:
    for name in ding_envs.ENV_NAMES:
        cls = ENV_REGISTRY.get(name)
        assert issubclass(cls, ding_envs.ToldEnv)
        assert cls.default_config().cfg_type == cls.__name__ + "Dict"
    # LightZero's own names still map to LightZero's classes
    import zoo.classic_control.pendulum.envs.pendulum_lightzero_env  # noqa: F401

    assert not issubclass(ENV_REGISTRY.get("pendulum_lightzero"), ding_envs.ToldEnv)


@pytest.mark.parametrize("case", sorted(CONFIGS))
def test_dings_checker_passes(case: str) -> None:
    env = _make(case)
    env.seed(3, dynamic_seed=True)
    check_all(CheckerView(env))  # raises AssertionError / TypeError on any failure
    env.close()


def test_dings_checker_cannot_walk_lightzeros_dict_whatever_the_env() -> None:
    """Why CheckerView exists: LightZero's own env fails check_all on its to_play int / None mask."""
    from zoo.classic_control.pendulum.envs.pendulum_lightzero_env import PendulumEnv

    lz = PendulumEnv(PendulumEnv.default_config())
    with pytest.raises(TypeError):
        check_all(lz)
    ours = _make("told_pendulum")
    with pytest.raises(TypeError):
        check_all(ours)


def _rollout(env: Any, seed: int, dynamic: bool, actions: list[Any], episodes: int) -> list[tuple[Any, ...]]:
    """(obs dict, reward, done, eval_episode_return) for every reset and step."""
    env.seed(seed, dynamic_seed=dynamic)
    out: list[tuple[Any, ...]] = []
    for _ in range(episodes):
        out.append((env.reset(), None, False, None))
        for a in actions:
            t = env.step(a)
            assert isinstance(t, BaseEnvTimestep)
            out.append((t.obs, float(np.asarray(t.reward).reshape(-1)[0]), bool(t.done), t.info.get("eval_episode_return")))
            if t.done:
                break
    return out


def _assert_same(ours: list[tuple[Any, ...]], theirs: list[tuple[Any, ...]], atol: float = 1e-5) -> None:
    """Equal obs dicts, rewards, flags and returns; floats to ``atol`` (float32 rounding: the native
    envs reproduce gymnasium 1.4 on numpy 2, LightZero runs gymnasium 0.28 on numpy 1.26, whose
    float32 / float64 promotion differs; over 200 Pendulum steps they differ by at most ~2e-6)."""
    assert len(ours) == len(theirs)
    for k, ((o, r, d, ret), (lo, lr, ld, lret)) in enumerate(zip(ours, theirs)):
        assert set(o) == set(lo) == {"observation", "action_mask", "to_play", "timestep"}, k
        assert o["observation"].dtype == np.float32 and o["observation"].shape == np.asarray(lo["observation"]).shape
        np.testing.assert_allclose(o["observation"], lo["observation"], atol=atol, rtol=0, err_msg=f"row {k}")
        if lo["action_mask"] is None:
            assert o["action_mask"] is None
        else:
            assert o["action_mask"].dtype == lo["action_mask"].dtype
            np.testing.assert_array_equal(o["action_mask"], lo["action_mask"])
        assert o["to_play"] == lo["to_play"] == -1
        assert o["timestep"] == lo["timestep"]
        assert d == ld, k
        if r is not None:
            assert r == pytest.approx(lr, abs=atol), k
        if ld:
            assert ret == pytest.approx(lret, rel=1e-5), k
        else:
            assert ret is None


@pytest.mark.parametrize("dynamic", [True, False])
def test_pendulum_matches_lightzeros_on_the_same_seed_and_actions(dynamic: bool) -> None:
    from zoo.classic_control.pendulum.envs.pendulum_lightzero_env import PendulumEnv

    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, size=(1,)).astype(np.float32) for _ in range(200)]
    theirs = _rollout(PendulumEnv(PendulumEnv.default_config()), 7, dynamic, actions, episodes=2)
    ours = _rollout(_make("told_pendulum"), 7, dynamic, actions, episodes=2)
    assert len(ours) == 2 * 201 and ours[-1][2]
    _assert_same(ours, theirs)
    first_obs = [row[0]["observation"] for row in ours if row[1] is None]
    # dynamic seeds: each episode its own start; static seeds (evaluators): the same start
    assert (not np.array_equal(*first_obs)) == dynamic


def test_pendulum_discrete_bins_match_lightzeros() -> None:
    from zoo.classic_control.pendulum.envs.pendulum_lightzero_env import PendulumEnv

    cfg = PendulumEnv.default_config()
    cfg.continuous = False
    actions = [np.array([a], dtype=np.int64) for a in np.random.default_rng(1).integers(0, 11, 200)]
    theirs = _rollout(PendulumEnv(cfg), 11, True, actions, episodes=1)
    ours = _rollout(_make("told_pendulum_discrete"), 11, True, actions, episodes=1)
    _assert_same(ours, theirs)
    assert ours[0][0]["action_mask"].tolist() == [1] * 11


def test_cartpole_matches_lightzeros_once_its_inner_env_is_seeded() -> None:
    """LightZero's cartpole_lightzero never passes its seed on; seeded by hand it is ours exactly."""
    from zoo.classic_control.cartpole.envs.cartpole_lightzero_env import CartPoleEnv

    a, b = CartPoleEnv(CartPoleEnv.default_config()), CartPoleEnv(CartPoleEnv.default_config())
    a.seed(5, dynamic_seed=False)
    b.seed(5, dynamic_seed=False)
    assert not np.array_equal(a.reset()["observation"], b.reset()["observation"])  # unseeded resets

    actions = [np.array([x], dtype=np.int64) for x in np.random.default_rng(2).integers(0, 2, 200)]
    theirs: list[tuple[Any, ...]] = []
    lz = CartPoleEnv(CartPoleEnv.default_config())
    lz.reset()  # makes its gymnasium env
    obs, _ = lz._env.reset(seed=5)  # noqa: SLF001 (what its reset would do if it used the seed)
    lz._eval_episode_return = 0  # noqa: SLF001
    lz._timestep = 0  # noqa: SLF001
    theirs.append(({"observation": obs, "action_mask": np.ones(2, "int8"), "to_play": -1, "timestep": 0}, None, False, None))
    for act in actions:
        t = lz.step(act)
        theirs.append((t.obs, float(t.reward), bool(t.done), t.info.get("eval_episode_return")))
        if t.done:
            break
    ours = _rollout(_make("told_cartpole"), 5, False, actions, episodes=1)
    _assert_same(ours, theirs)
    assert ours[-1][2] and ours[-1][3] == len(ours) - 1  # CartPole: return = steps survived


def test_bipedalwalker_matches_lightzeros_and_clips_only_the_training_reward() -> None:
    from zoo.box2d.bipedalwalker.envs.bipedalwalker_env import BipedalWalkerEnv

    rng = np.random.default_rng(3)
    actions = [rng.uniform(-1, 1, size=(4,)).astype(np.float32) for _ in range(1600)]
    theirs = _rollout(BipedalWalkerEnv(BipedalWalkerEnv.default_config()), 2, True, actions, episodes=1)
    ours = _rollout(_make("told_bipedalwalker"), 2, True, actions, episodes=1)
    _assert_same(ours, theirs)
    # random actions fall over: the -100 of a fall is clipped to -10 in the reward, not in the return
    assert ours[-1][1] == -10.0
    assert ours[-1][3] < sum(r for _, r, _, _ in ours[1:])


def test_info_tells_termination_from_the_time_limit() -> None:
    env = _make("told_pendulum")
    env.seed(0, dynamic_seed=False)
    env.reset()
    for _ in range(200):
        t = env.step(np.zeros(1, np.float32))
    assert t.done and t.info["truncated"] and not t.info["terminated"]
    assert t.obs["timestep"] == 200


@pytest.mark.parametrize(
    ("case", "action", "match"),
    [
        ("told_pendulum", np.zeros(2, np.float32), r"expected \(1,\) floats"),
        ("told_cartpole", np.array([2]), r"integer in \[0, 2\)"),
        ("told_cartpole", np.array([0.5]), r"integer in \[0, 2\)"),
    ],
)
def test_a_bad_action_names_the_expected_one(case: str, action: np.ndarray, match: str) -> None:
    env = _make(case)
    env.seed(0)
    env.reset()
    with pytest.raises(ValueError, match=match):
        env.step(action)


def test_bad_config_names_the_valid_keys() -> None:
    with pytest.raises(ValueError, match=r"unknown config key\(s\) \['env_idd'\].*env_id"):
        ding_envs.ToldCartPoleEnv(EasyDict(env_idd="CartPole-v1"))
    with pytest.raises(ValueError, match=r"not one of \['CartPole-v0', 'CartPole-v1'\]"):
        ding_envs.ToldCartPoleEnv(EasyDict(env_id="Pendulum-v1"))
    with pytest.raises(ValueError, match="told_dmc"):
        ding_envs.ToldDmcEnv(EasyDict(domain_name="nosuch", task_name="run"))
