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


@pytest.mark.parametrize("case", ["told_pendulum", "told_cartpole_v1", "told_acrobot", "told_mountaincar"])
def test_an_env_pickled_mid_episode_goes_on_as_the_original_does(case: str) -> None:
    """DI-engine's env managers, and so a LightZero run's resume state, pickle their envs: a copy
    taken mid-episode steps as the original does, and ends the episode at the same step (the
    time limit too), then resets as the original does."""
    import pickle

    rng = np.random.default_rng(0)
    env = _make(case)
    env.seed(7, dynamic_seed=True)
    discrete = env._discrete
    actions = [np.array([rng.integers(2)]) if discrete else rng.uniform(-1, 1, 1).astype(np.float32) for _ in range(700)]
    env.reset()
    for a in actions[:150]:
        t = env.step(a)
        if t.done:
            env.reset()
    copy = pickle.loads(pickle.dumps(env))
    np.random.seed(11)  # the dynamic seed of the next reset is drawn from numpy's global state

    def rest(e: Any) -> list[tuple[Any, ...]]:
        np.random.seed(11)
        out = []
        for a in actions[150:]:
            t = e.step(a)
            out.append((t.obs["observation"].tolist(), float(np.asarray(t.reward).reshape(-1)[0]), t.done, t.obs["timestep"],
                        t.info.get("truncated")))
            if t.done:
                out.append(e.reset()["observation"].tolist())
        return out

    theirs, ours = rest(env), rest(copy)
    assert ours == theirs
    assert any(r[4] for r in theirs if isinstance(r, tuple)) or case != "told_pendulum"  # a time limit was crossed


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
    with pytest.raises(ValueError, match=r"unknown config key\(s\) 'env_idd' \(did you mean 'env_id'\?\).*env_id"):
        ding_envs.ToldCartPoleEnv(EasyDict(env_idd="CartPole-v1"))
    with pytest.raises(ValueError, match=r"not one of \['CartPole-v0', 'CartPole-v1'\]"):
        ding_envs.ToldCartPoleEnv(EasyDict(env_id="Pendulum-v1"))
    with pytest.raises(ValueError, match="told_dmc"):
        ding_envs.ToldDmcEnv(EasyDict(domain_name="nosuch", task_name="run"))


def _structure(x: Any) -> Any:
    """The types, dtypes and shapes of a (nested) value, leaf by leaf."""
    if isinstance(x, dict):
        return {k: _structure(v) for k, v in x.items()}
    if isinstance(x, np.ndarray):
        return ("ndarray", x.shape, str(x.dtype))
    if isinstance(x, np.generic):
        return ("numpy scalar", str(x.dtype))
    return type(x).__name__


def _lightzero_pairs() -> list[tuple[str, Any, Any]]:
    from zoo.box2d.bipedalwalker.envs.bipedalwalker_env import BipedalWalkerEnv
    from zoo.box2d.lunarlander.envs.lunarlander_env import LunarLanderEnv
    from zoo.classic_control.cartpole.envs.cartpole_lightzero_env import CartPoleEnv
    from zoo.classic_control.mountain_car.envs.mtcar_lightzero_env import MountainCarEnv
    from zoo.classic_control.pendulum.envs.pendulum_lightzero_env import PendulumEnv

    pend_disc = PendulumEnv.default_config()
    pend_disc.continuous = False
    lunar_cont = LunarLanderEnv.default_config()
    lunar_cont.env_id = "LunarLanderContinuous-v2"
    mtcar = EasyDict(env_id="MountainCar-v0", replay_path=None, save_replay_gif=False, replay_path_gif=None, act_scale=False)
    return [
        ("told_cartpole", lambda: CartPoleEnv(CartPoleEnv.default_config()), lambda: np.array([0])),
        ("told_pendulum", lambda: PendulumEnv(PendulumEnv.default_config()), lambda: np.array([0.3], np.float32)),
        ("told_pendulum_discrete", lambda: PendulumEnv(pend_disc), lambda: np.array([3])),
        ("told_mountaincar", lambda: MountainCarEnv(mtcar), lambda: np.array([1])),
        ("told_bipedalwalker", lambda: BipedalWalkerEnv(BipedalWalkerEnv.default_config()), lambda: np.full(4, 0.5, np.float32)),
        ("told_lunarlander", lambda: LunarLanderEnv(LunarLanderEnv.default_config()), lambda: np.array([0])),
        ("told_lunarlander_continuous", lambda: LunarLanderEnv(lunar_cont), lambda: np.zeros(2, np.float32)),
    ]


def _shapes_of_one_episode(env: Any, action: Any) -> dict[str, Any]:
    env.seed(0, dynamic_seed=False)
    out = {"reset": _structure(env.reset())}
    t = env.step(action())
    out |= {"step": _structure(t.obs), "reward": _structure(t.reward), "done": _structure(t.done), "info": set(t.info)}
    for _ in range(2000):
        if t.done:
            break
        t = env.step(action())
    assert t.done
    out |= {"last step": _structure(t.obs), "last reward": _structure(t.reward), "last info": set(t.info)}
    env.close()
    return out


@pytest.mark.parametrize("case", [
    "told_cartpole", "told_pendulum", "told_pendulum_discrete", "told_mountaincar", "told_bipedalwalker",
    "told_lunarlander", "told_lunarlander_continuous",
])
def test_what_each_env_returns_has_lightzeros_types_dtypes_and_shapes(case: str) -> None:
    """Reward, observation dict and info, leaf by leaf, against LightZero's env for the task (not flattened)."""
    _, make_theirs, action = next(p for p in _lightzero_pairs() if p[0] == case)
    theirs = _shapes_of_one_episode(make_theirs(), action)
    ours = _shapes_of_one_episode(_make(case), action)
    for key in ("reset", "step", "reward", "done", "last step", "last reward"):
        assert ours[key] == theirs[key], (case, key)
    for key in ("info", "last info"):
        # old gym's TimeLimit key (LightZero's MountainCar runs on gym): our 'truncated' says it
        missing = theirs[key] - ours[key] - {"TimeLimit.truncated"}
        assert not missing, (case, key, missing)
        assert ours[key] - theirs[key] <= {"terminated", "truncated"}, (case, key)


def test_lightzeros_zoo_keys_are_accepted_with_one_warning_and_unsupported_values_refused(caplog: pytest.LogCaptureFixture) -> None:
    ding_envs.ToldEnv._warned.clear()  # noqa: SLF001 (a fresh process's state)
    zoo_cartpole = dict(env_id="CartPole-v0", continuous=False, manually_discretization=False, env_name="CartPole-v0",
                        collector_env_num=8, evaluator_env_num=3, n_evaluator_episode=3, manager=dict(shared_memory=False))
    with caplog.at_level("WARNING"):
        for _ in range(3):
            env = ding_envs.ToldCartPoleEnv(EasyDict(zoo_cartpole))
    lines = [r.getMessage() for r in caplog.records if "ignoring LightZero config key" in r.getMessage()]
    assert lines == ["ToldCartPoleEnv: ignoring LightZero config key(s) ['env_name', 'manually_discretization']: they change nothing in this env"]
    assert env.env_id == "CartPole-v0"
    with pytest.raises(ValueError, match=r"continuous=True is not possible here"):
        ding_envs.ToldCartPoleEnv(EasyDict(continuous=True))
    with pytest.raises(ValueError, match=r"enable_chance=True is a LightZero option that told's envs do not implement"):
        ding_envs.ToldCartPoleEnv(EasyDict(enable_chance=True))
    with pytest.raises(ValueError, match=r"save_replay_gif=True"):
        ding_envs.ToldPendulumEnv(EasyDict(save_replay_gif=True))
    # Pendulum's own continuous is honoured, not ignored
    assert ding_envs.ToldPendulumEnv(EasyDict(continuous=False, each_dim_disc_size=11)).action_space.n == 11
