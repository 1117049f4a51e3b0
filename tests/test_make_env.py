"""lightzero_adapter.make_env: native envs against gymnasium, the gymnasium and dm_control backends.

Needs the told environment (scripts/bootstrap.sh) with the extension built; nothing here skips.
"""

from __future__ import annotations

import re
import warnings
from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env

from lightzero_adapter import _native, make_env
from lightzero_adapter.envs import RustEnv, StateWrapper, native_ids

# SPEC §1: every one of these must be native.
NATIVE = ["CartPole-v0", "CartPole-v1", "Pendulum-v1", "Acrobot-v1", "MountainCar-v0", "MountainCarContinuous-v0"]
ROLLOUT_STEPS = 1200


def test_the_native_ids_are_the_spec_ones() -> None:
    assert native_ids() == NATIVE
    backends = dict(_native.registry())
    assert all(backends[i] == "native" for i in NATIVE)


def _check_env_warnings(env: gymnasium.Env, **kw: Any) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, **kw)
    return sorted(str(w.message) for w in caught)


@pytest.mark.parametrize("env_id", NATIVE)
def test_check_env_passes_with_gymnasiums_own_warnings(env_id: str) -> None:
    env = make_env(env_id)
    assert isinstance(env, RustEnv) and env.unwrapped is env
    ours = _check_env_warnings(env)
    theirs = _check_env_warnings(gymnasium.make(env_id).unwrapped, skip_render_check=True)
    assert ours == theirs, f"check_env warnings differ from gymnasium's {env_id}"
    # and through gymnasium.make(env.spec), with gymnasium's wrappers
    wrapped = env.spec.make()
    assert isinstance(wrapped.unwrapped, RustEnv)
    wrapped.reset(seed=0)
    wrapped.step(wrapped.action_space.sample())


@pytest.mark.parametrize("env_id", NATIVE)
def test_spaces_and_spec_equal_gymnasiums(env_id: str) -> None:
    env, ref = make_env(env_id), gymnasium.make(env_id)
    assert env.observation_space == ref.observation_space
    assert env.action_space == ref.action_space
    for ours, theirs in [(env.observation_space, ref.observation_space), (env.action_space, ref.action_space)]:
        assert type(ours) is type(theirs)
        if isinstance(ours, spaces.Box):
            assert ours.dtype == np.float32 and ours.shape == theirs.shape
            np.testing.assert_array_equal(ours.low, theirs.low)
            np.testing.assert_array_equal(ours.high, theirs.high)
        else:
            assert ours.n == theirs.n and ours.start == theirs.start
    assert env.spec is not None and ref.spec is not None
    assert env.spec.id == f"told/{env_id}"  # apart from gymnasium's own id
    assert env.spec.max_episode_steps == ref.spec.max_episode_steps
    assert env.spec.reward_threshold == ref.spec.reward_threshold
    assert env.render_mode is None
    assert env.metadata["render_fps"] == ref.metadata["render_fps"]


def _random_actions(space: spaces.Space[Any], n: int, seed: int) -> list[Any]:
    """Random actions; continuous ones reach 20% past the bounds (the envs clip)."""
    rng = np.random.default_rng(seed)
    if isinstance(space, spaces.Discrete):
        return [int(a) for a in rng.integers(0, space.n, size=n)]
    assert isinstance(space, spaces.Box)
    width = space.high - space.low
    lo, hi = space.low - 0.2 * width, space.high + 0.2 * width
    return [rng.uniform(lo, hi).astype(np.float32) for _ in range(n)]


def _rollout(env: gymnasium.Env, seed: int, actions: list[Any]) -> tuple[list[np.ndarray], list[tuple[np.ndarray, float, bool, bool]]]:
    """``reset(seed)``, then the actions, resetting with ``reset()`` (no seed) at each episode end."""
    resets = [env.reset(seed=seed)[0]]
    steps = []
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(a)
        steps.append((obs, float(reward), bool(terminated), bool(truncated)))
        if terminated or truncated:
            resets.append(env.reset()[0])
    return resets, steps


@pytest.mark.parametrize("env_id", NATIVE)
def test_seeded_rollouts_equal_gymnasiums(env_id: str) -> None:
    env, ref = make_env(env_id), gymnasium.make(env_id)
    actions = _random_actions(ref.action_space, ROLLOUT_STEPS, seed=1)
    for seed in [0, 12345]:
        ours_resets, ours_steps = _rollout(env, seed, actions)
        ref_resets, ref_steps = _rollout(ref, seed, actions)
        assert len(ours_resets) == len(ref_resets), f"{env_id} seed {seed}: number of episodes"
        for k, (a, b) in enumerate(zip(ours_resets, ref_resets, strict=True)):
            assert a.dtype == np.float32 and a.shape == b.shape
            np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6, err_msg=f"{env_id} seed {seed}: reset {k}")
        for t, (a, b) in enumerate(zip(ours_steps, ref_steps, strict=True)):
            np.testing.assert_allclose(a[0], b[0], rtol=1e-6, atol=1e-6, err_msg=f"{env_id} seed {seed}: obs at step {t}")
            assert a[1] == pytest.approx(b[1], rel=1e-6, abs=1e-6), f"{env_id} seed {seed}: reward at step {t}"
            assert a[2:] == b[2:], f"{env_id} seed {seed}: (terminated, truncated) at step {t}"
    # the first seeded reset is exactly gymnasium's
    np.testing.assert_array_equal(env.reset(seed=7)[0], ref.reset(seed=7)[0])
    assert not np.array_equal(env.reset(seed=8)[0], ref.reset(seed=7)[0])


@pytest.mark.parametrize("env_id", NATIVE)
def test_state_round_trip(env_id: str) -> None:
    env, ref = make_env(env_id), gymnasium.make(env_id)
    env.reset(seed=3)
    ref.reset(seed=3)
    state = env.get_state()
    assert state.dtype == np.float64
    np.testing.assert_allclose(state, np.asarray(ref.unwrapped.state, dtype=np.float64).ravel(), rtol=1e-12, atol=1e-12)
    actions = _random_actions(env.action_space, 5, seed=2)
    first = [env.step(a)[:4] for a in actions]
    env.set_state(state)
    # (float32-state envs, MountainCarContinuous, keep float32 as gymnasium's array does)
    np.testing.assert_allclose(env.get_state(), state, rtol=1e-6, atol=1e-7)
    again = [env.step(a)[:4] for a in actions]
    for a, b in zip(first, again, strict=True):
        np.testing.assert_allclose(a[0], b[0], rtol=1e-6, atol=1e-6)
        assert a[1] == pytest.approx(b[1], rel=1e-6, abs=1e-6)
        assert a[2:] == b[2:]
    # a state from gymnasium's env continues as gymnasium's does
    ref_state = np.asarray(ref.unwrapped.state, dtype=np.float64).ravel()
    env.set_state(ref_state)
    for a in actions:
        ours, theirs = env.step(a), ref.step(a)
        np.testing.assert_allclose(ours[0], theirs[0], rtol=1e-6, atol=1e-6)
    with pytest.raises(ValueError, match="bad state"):
        env.set_state(np.zeros(state.size + 1))


@pytest.mark.parametrize("env_id", NATIVE)
def test_bad_actions_raise_value_error_naming_the_space(env_id: str) -> None:
    env = make_env(env_id)
    env.reset(seed=0)
    space = env.action_space
    if isinstance(space, spaces.Discrete):
        bad: list[Any] = [int(space.n), -1, 0.5, "a", None, np.zeros(2)]
        name = f"Discrete({space.n})"
    else:
        bad = [np.zeros(space.shape[0] + 1, dtype=np.float32), "x", None, np.zeros((2, 2), dtype=np.float32)]
        name = "Box("
    for a in bad:
        with pytest.raises(ValueError, match=re.escape(name)):
            env.step(a)
    # numpy scalars and arrays of the right type work
    ok = np.int64(0) if isinstance(space, spaces.Discrete) else np.zeros(space.shape, dtype=np.float64)
    env.step(ok)


def test_native_ids_take_no_options() -> None:
    with pytest.raises(ValueError, match="no options"):
        make_env("CartPole-v1", render_mode="human")


def test_unknown_ids_suggest_close_ones() -> None:
    with pytest.raises(ValueError, match="did you mean CartPole-v1"):
        make_env("CartPol-v1")
    with pytest.raises(ValueError, match="unknown env id"):
        make_env("SpaceInvadersNoFrameskip-v4")


@pytest.mark.parametrize(
    ("env_id", "obs_dim", "action_space"),
    [
        ("BipedalWalker-v3", 24, spaces.Box(-1.0, 1.0, (4,), np.float32)),
        ("LunarLander-v3", 8, spaces.Discrete(4)),
        ("gym:LunarLanderContinuous-v3", 8, spaces.Box(-1.0, 1.0, (2,), np.float32)),
    ],
)
def test_gymnasium_tasks(env_id: str, obs_dim: int, action_space: spaces.Space[Any]) -> None:
    env = make_env(env_id)
    gym_id = env_id.removeprefix("gym:")
    ref = gymnasium.make(gym_id)
    assert isinstance(env, StateWrapper)
    assert env.observation_space.shape == (obs_dim,)
    assert env.action_space == action_space
    assert env.spec is not None and env.spec.max_episode_steps == ref.spec.max_episode_steps
    actions = _random_actions(ref.action_space, 300, seed=4)
    ours_resets, ours_steps = _rollout(env, 11, actions)
    ref_resets, ref_steps = _rollout(ref, 11, actions)
    for a, b in zip(ours_resets, ref_resets, strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(ours_steps, ref_steps, strict=True):
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1:] == b[1:]
    with pytest.raises(NotImplementedError, match="state"):
        env.get_state()
    with pytest.raises(NotImplementedError, match="state"):
        env.set_state(np.zeros(4))


def test_gym_prefix_state_and_kwargs() -> None:
    env = make_env("gym:CartPole-v1", max_episode_steps=20)
    assert env.spec.max_episode_steps == 20
    env.reset(seed=0)
    s = env.get_state()
    a = env.step(1)[0]
    env.set_state(s)
    np.testing.assert_array_equal(env.step(1)[0], a)


def test_dmc_dog_run() -> None:
    env = make_env("dmc:dog-run")
    assert isinstance(env, RustEnv)
    assert env.observation_space.shape == (223,) and env.observation_space.dtype == np.float32
    assert env.action_space == spaces.Box(-1.0, 1.0, (38,), np.float32)
    assert env.spec.max_episode_steps == 500
    obs, info = env.reset(seed=5)
    assert obs.shape == (223,) and obs.dtype == np.float32 and info == {}
    again, _ = env.reset(seed=5)
    np.testing.assert_array_equal(obs, again)
    assert not np.array_equal(env.reset(seed=6)[0], obs)
    a = np.zeros(38, dtype=np.float32)
    step = env.step(a)
    assert step[0].shape == (223,) and isinstance(step[1], float)
    assert step[2] is False and step[3] is False
    assert env.get_state().dtype == np.float64
    with pytest.raises(ValueError, match=r"Box\(-1, 1, \(38,\)\)"):
        env.step(np.zeros(37))
    assert make_env("dmc:dog-run", action_repeat=4).spec.max_episode_steps == 250


def test_dmc_check_env() -> None:
    env = make_env("dmc:cartpole-balance")
    warns = _check_env_warnings(env)
    assert all("infinity" in w for w in warns), warns
    # a whole episode: 1000 env steps at action repeat 2, truncated, never terminated
    env.reset(seed=0)
    flags = [env.step(env.action_space.sample())[2:4] for _ in range(500)]
    assert flags[-1] == (False, True)
    assert all(f == (False, False) for f in flags[:-1])


def test_every_native_env_is_registered_in_the_told_namespace() -> None:
    from lightzero_adapter.envs import register_envs

    ids = register_envs()  # idempotent: import already registered them
    assert ids == [f"told/{i}" for i in NATIVE]
    for env_id in NATIVE:
        spec, ref = gymnasium.spec(f"told/{env_id}"), gymnasium.spec(env_id)
        assert spec.namespace == "told" and spec.name == ref.name and spec.version == ref.version
        assert spec.max_episode_steps == ref.max_episode_steps and spec.reward_threshold == ref.reward_threshold
        # gymnasium's own id is untouched
        assert ref.entry_point != spec.entry_point and not isinstance(gymnasium.make(env_id).unwrapped, RustEnv)


@pytest.mark.parametrize("env_id", NATIVE)
def test_gymnasium_make_on_told_ids_matches_make_env(env_id: str) -> None:
    env = gymnasium.make(f"told/{env_id}")
    assert isinstance(env.unwrapped, RustEnv) and env.spec is not None and env.spec.id == f"told/{env_id}"
    ours = make_env(env_id)
    actions = _random_actions(ours.action_space, 300, seed=4)
    a, b = _rollout(env, 9, actions), _rollout(ours, 9, actions)
    for x, y in zip(a[0], b[0]):
        np.testing.assert_array_equal(x, y)
    assert len(a[1]) == len(b[1])
    for (o1, r1, t1, u1), (o2, r2, t2, u2) in zip(a[1], b[1]):
        np.testing.assert_array_equal(o1, o2)
        assert (r1, t1, u1) == (r2, t2, u2)


@pytest.mark.parametrize("env_id", ["CartPole-v1", "Pendulum-v1"])
def test_make_vec_on_told_ids_steps_each_env_as_make_env(env_id: str) -> None:
    vec = gymnasium.make_vec(f"told/{env_id}", num_envs=3)
    obs, _ = vec.reset(seed=[5, 6, 7])
    singles = [make_env(env_id) for _ in range(3)]
    first = [e.reset(seed=s)[0] for e, s in zip(singles, [5, 6, 7])]
    np.testing.assert_array_equal(obs, np.stack(first))
    actions = _random_actions(singles[0].action_space, 40, seed=2)
    for a in actions:
        batch = np.array([a] * 3)
        vobs, vrew, vterm, vtrunc, _ = vec.step(batch)
        for k, e in enumerate(singles):
            o, r, t, u, _ = e.step(a)
            if t or u:
                o, _ = e.reset()  # the vector env resets on the next step (gymnasium's next-step autoreset)
                break
            np.testing.assert_array_equal(vobs[k], o)
            assert (float(vrew[k]), bool(vterm[k]), bool(vtrunc[k])) == (float(r), t, u)
        else:
            continue
        break
    vec.close()


def test_the_module_colon_form_imports_and_gives_the_rust_env() -> None:
    env = gymnasium.make("lightzero_adapter:told/Acrobot-v1")
    assert isinstance(env.unwrapped, RustEnv)
