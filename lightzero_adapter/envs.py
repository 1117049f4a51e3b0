"""gymnasium environments for every told env id: :func:`make_env`, and ``told/<id>`` in
gymnasium's registry.

- Native ids (``CartPole-v1``, ``Pendulum-v1``, ...) give a :class:`RustEnv`, a
  ``gymnasium.Env`` backed by the Rust port, with exactly gymnasium's spaces and its spec's
  time limit and reward threshold; ``reset(seed=s)`` gives the observation gymnasium's own env
  gives for ``s``. Importing this module (``import lightzero_adapter`` does) registers each as
  ``told/<id>``, so ``gymnasium.make("told/CartPole-v1")`` and
  ``gymnasium.make_vec("told/CartPole-v1", num_envs=8)`` give the Rust env (and
  ``gymnasium.make("lightzero_adapter:told/CartPole-v1")`` imports it first). The ``told``
  namespace keeps the ids apart from gymnasium's: ``CartPole-v1`` stays gymnasium's Python env,
  and ``env.spec.id`` of a Rust env is ``told/CartPole-v1``.
- ``gym:<ID>`` and the named gymnasium tasks (``BipedalWalker-v3``, ``LunarLander-v3``,
  ``LunarLanderContinuous-v3``) give ``gymnasium.make(ID, **kwargs)`` itself, wrapped in
  :class:`StateWrapper` for ``get_state`` / ``set_state``.
- ``dmc:<domain>-<task>`` gives a :class:`RustEnv` on told's dm_control backend: the
  flattened observation (float32), an action repeat (``action_repeat``, default 2), and
  ``reset(seed=s)`` giving the episode of ``dm_control.suite.load(domain, task,
  task_kwargs={"random": s})``.

Unknown ids raise ``ValueError`` with the Rust registry's suggestions.
"""

from __future__ import annotations

import dataclasses
from typing import Any, SupportsFloat

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec, load_env_creator

from . import _native

__all__ = ["RustEnv", "StateWrapper", "make_env", "native_ids", "registry", "register_envs", "NAMESPACE"]

_ENTRY_POINT = "lightzero_adapter.envs:RustEnv"
#: The gymnasium namespace of the Rust envs' ids.
NAMESPACE = "told"


def registry() -> list[tuple[str, str]]:
    """Every named env id with its backend (``native``, ``gymnasium``, ``dm_control``)."""
    return list(_native.registry())


def native_ids() -> list[str]:
    """The ids of the native (Rust) environments."""
    return [i for i, backend in _native.registry() if backend == "native"]


def _gym_space(desc: dict[str, Any]) -> spaces.Space[Any]:
    """A ``gymnasium.spaces`` space from the dict ``_native.NativeEnv`` describes it with."""
    if desc["kind"] == "discrete":
        return spaces.Discrete(int(desc["n"]))
    if desc["kind"] == "box":
        return spaces.Box(low=desc["low"], high=desc["high"], shape=tuple(desc["shape"]), dtype=np.float32)
    raise ValueError(f"unknown space kind {desc['kind']!r}")


class RustEnv(gymnasium.Env[np.ndarray, Any]):
    """A ``gymnasium.Env`` backed by a told Rust env (a native port or the dm_control backend).

    The Rust env keeps the time limit: ``step`` returns ``truncated=True`` at
    ``spec.max_episode_steps``. It cannot render (``render_mode`` is None).

    Args:
        env_id: a native id (``CartPole-v1``) or ``dmc:<domain>-<task>``.
        action_repeat: dm_control only: env steps per step (default 2).
        render_mode: must be None.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, env_id: str, action_repeat: int | None = None, render_mode: str | None = None) -> None:
        if render_mode is not None:
            raise ValueError(f"{env_id}: told's Rust envs cannot render (render_mode={render_mode!r}); use gym:{env_id}")
        is_dmc = env_id.startswith("dmc:")
        if action_repeat is not None and not is_dmc:
            raise ValueError(f"{env_id}: action_repeat is only for dmc: tasks")
        if is_dmc and action_repeat is None:
            action_repeat = 2
        self._env = _native.NativeEnv(env_id, action_repeat=action_repeat)
        self.observation_space = _gym_space(self._env.observation_space)
        self.action_space = _gym_space(self._env.action_space)
        self.render_mode = None
        if is_dmc:
            self.spec = EnvSpec(
                id=env_id,
                entry_point=_ENTRY_POINT,
                max_episode_steps=self._env.max_episode_steps,
                kwargs={"env_id": env_id, "action_repeat": action_repeat},
            )
            self.metadata = {"render_modes": []}
        else:
            ref = gymnasium.spec(env_id)
            # told/<id>, the registration register_envs makes: `env.spec.make()` gives a RustEnv
            self.spec = _told_spec(ref)
            ref_meta = getattr(load_env_creator(ref.entry_point), "metadata", {})
            self.metadata = {"render_modes": [], "render_fps": ref_meta.get("render_fps")}
            if ref.max_episode_steps != self._env.max_episode_steps:
                raise RuntimeError(
                    f"{env_id}: the Rust env's time limit {self._env.max_episode_steps} differs from "
                    f"gymnasium's {ref.max_episode_steps}"
                )

    @property
    def env_id(self) -> str:
        """The told id this env was made from."""
        return str(self._env.id)

    @property
    def backend(self) -> str:
        """``native`` or ``dm_control``."""
        return str(self._env.backend)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Starts an episode; ``seed`` reseeds as gymnasium's ``reset(seed=seed)`` does.

        Reset ``options`` are not supported (an empty dict is accepted).
        """
        if options:
            raise NotImplementedError(f"{self.env_id}: reset options are not supported by the Rust env (got {options!r})")
        super().reset(seed=seed)  # seeds self.np_random as gymnasium's envs do
        return self._env.reset(seed), {}

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """One step: ``(obs, reward, terminated, truncated, info)``.

        Raises:
            ValueError: the action is not an element of the action space's type and shape.
        """
        obs, reward, terminated, truncated = self._env.step(action)
        return obs, reward, terminated, truncated, {}

    def get_state(self) -> np.ndarray:
        """The simulator state (float64): what gymnasium's ``env.unwrapped.state`` holds."""
        return self._env.state()

    def set_state(self, state: Any) -> None:
        """Sets the simulator state (the time-limit counter is left as it is)."""
        self._env.set_state(state)

    def render(self) -> None:
        """Nothing: the Rust envs do not render."""
        return None

    def close(self) -> None:
        """Nothing to release."""

    def __repr__(self) -> str:
        return f"<RustEnv {self.env_id} ({self.backend})>"


class StateWrapper(gymnasium.Wrapper[Any, Any, Any, Any]):
    """A gymnasium env with ``get_state`` / ``set_state`` on ``env.unwrapped.state``."""

    def get_state(self) -> np.ndarray:
        """``env.unwrapped.state`` as a float64 array.

        Raises:
            NotImplementedError: the env has no ``state`` vector (e.g. Box2D envs).
            RuntimeError: before the first ``reset``.
        """
        u = self.env.unwrapped
        if not hasattr(u, "state"):
            raise NotImplementedError(f"get_state() is not supported by {self.spec.id if self.spec else u}: "
                                      "env.unwrapped has no `state` vector")
        if u.state is None:
            raise RuntimeError("get_state() called before reset()")
        return np.array(u.state, dtype=np.float64).ravel()

    def set_state(self, state: Any) -> None:
        """Sets ``env.unwrapped.state`` (same size and dtype as the current state)."""
        u = self.env.unwrapped
        if not hasattr(u, "state"):
            raise NotImplementedError(f"set_state() is not supported by {self.spec.id if self.spec else u}: "
                                      "env.unwrapped has no `state` vector")
        if u.state is None:
            raise RuntimeError("set_state() called before reset()")
        old = np.asarray(u.state)
        new = np.asarray(state, dtype=np.float64).ravel()
        if new.size != old.size:
            raise ValueError(f"bad state: expected {old.size} values, got {new.size}")
        u.state = new.astype(old.dtype if old.dtype.kind == "f" else np.float64).reshape(old.shape)


def _told_spec(ref: EnvSpec) -> EnvSpec:
    """``told/<id>``: gymnasium's spec of a native id with the Rust env as its entry point."""
    return dataclasses.replace(
        ref, id=f"{NAMESPACE}/{ref.id}", entry_point=_ENTRY_POINT, kwargs={"env_id": ref.id}, vector_entry_point=None,
        additional_wrappers=(),
    )


def register_envs() -> list[str]:
    """Registers ``told/<id>`` in gymnasium's registry for every native env (idempotent), with
    gymnasium's time limit and reward threshold for the id; returns the registered ids."""
    ids = []
    for env_id in native_ids():
        spec = _told_spec(gymnasium.spec(env_id))
        if spec.id not in gymnasium.registry:
            gymnasium.register(
                id=spec.id, entry_point=spec.entry_point, kwargs=spec.kwargs, max_episode_steps=spec.max_episode_steps,
                reward_threshold=spec.reward_threshold, nondeterministic=spec.nondeterministic,
            )
        ids.append(spec.id)
    return ids


def make_env(id: str, **kwargs: Any) -> gymnasium.Env:  # noqa: A002 (gymnasium.make's name)
    """The gymnasium env for a told id (see the module docs).

    Args:
        id: a native id, ``gym:<ID>``, a named gymnasium task, or ``dmc:<domain>-<task>``.
        **kwargs: ``gymnasium.make`` keyword arguments for gymnasium ids;
            ``action_repeat`` for ``dmc:`` tasks; none for native ids.

    Raises:
        ValueError: an unknown id (with close ids suggested) or options the backend does not take.
    """
    backends = dict(_native.registry())
    if backends.get(id) == "native":
        if kwargs:
            raise ValueError(f"{id}: native envs take no options (got {sorted(kwargs)}); gym:{id} runs gymnasium's own")
        return RustEnv(id)
    if id.startswith("dmc:"):
        action_repeat = kwargs.pop("action_repeat", 2)
        if kwargs:
            raise ValueError(f"{id}: dm_control tasks take only action_repeat (got {sorted(kwargs)})")
        return RustEnv(id, action_repeat=action_repeat)
    gym_id = id[len("gym:"):] if id.startswith("gym:") else (id if backends.get(id) == "gymnasium" else None)
    if gym_id is not None:
        return StateWrapper(gymnasium.make(gym_id, **kwargs))
    # unknown: the Rust registry's message, with its suggestions
    try:
        _native.NativeEnv(id)
    except ValueError as e:
        raise ValueError(str(e)) from None
    raise ValueError(f"unknown env id {id!r}")  # pragma: no cover (the registry knows every id)


register_envs()
