"""DI-engine environments for every task of told (SPEC §1), in LightZero's format.

Each class is a ``ding.envs.BaseEnv`` registered in DI-engine's ``ENV_REGISTRY`` under a
``told_*`` name that does not clash with LightZero's own (``cartpole_lightzero``,
``pendulum_lightzero``, ``bipedalwalker``, ``dmc2gym_lightzero``):

============================  =====================================  =====================
name                          task (``env_id`` in the config)        backend
============================  =====================================  =====================
``told_cartpole``             ``CartPole-v0`` (or ``CartPole-v1``)   native Rust
``told_pendulum``             ``Pendulum-v1``                        native Rust
``told_acrobot``              ``Acrobot-v1``                         native Rust
``told_mountaincar``          ``MountainCar-v0`` (or ``...Continuous-v0``)  native Rust
``told_bipedalwalker``        ``BipedalWalker-v3``                   gymnasium (Box2D)
``told_lunarlander``          ``LunarLander-v3`` (``-v2`` on gymnasium < 1.0)  gymnasium (Box2D)
``told_dmc``                  ``domain_name`` / ``task_name``        dm_control (told's backend)
============================  =====================================  =====================

What they return is what LightZero's env for the same task returns (tests/lightzero compares
the types, dtypes and shapes leaf by leaf against LightZero 0.2.0's classes):

- ``reset()``: ``{'observation': float32 array, 'action_mask': int8 ones (discrete) or None
  (continuous), 'to_play': -1, 'timestep': 0}``;
- ``step(action)``: ``BaseEnvTimestep(obs, reward, done, info)``. ``reward`` is what LightZero's
  env gives: a Python float for CartPole (``cartpole_lightzero``), a 0-d float32 array for every
  other task (LightZero's ``to_ndarray(rew).astype(np.float32)``). On BipedalWalker and
  LunarLander the step's ``to_play`` and ``timestep`` are 0-d int64 arrays, as LightZero's
  ``to_ndarray(obs)`` makes them there. When ``done``, ``info['eval_episode_return']`` is the
  undiscounted, unclipped return. ``info`` holds one thing LightZero's envs do not:
  ``terminated`` and ``truncated`` (``done`` is their or), so a learner can tell a time limit
  from a terminal state; DI-engine and LightZero read no other info key than the return.
- Config: the keys of ``default_config()`` are honoured. The keys LightZero's zoo configs set
  for the same env that change nothing here (``env_name``, ``manually_discretization``,
  ``each_dim_disc_size``, replay paths, ...) are accepted with one warning line per process;
  one that would change the env in a way told does not implement (``enable_chance=True``,
  ``save_replay_gif=True``, ``continuous=True`` on a discrete task) is a ValueError, and so is
  an unknown key, with the nearest valid one suggested. DI-engine's own keys
  (``collector_env_num``, ``manager``, ...) are accepted silently, as every DI-engine env does.
- Observation spaces are the task's own, except for the gymnasium-backed tasks, whose
  observations leave the bounds gymnasium declares: theirs are unbounded.
- Continuous actions are taken in [-1, 1] and mapped to the task's bounds when ``act_scale``
  (LightZero's default, through DI-engine's ``affine_transform``); ``told_pendulum`` with
  ``continuous=False`` has LightZero's 11 discrete bins.
- ``seed(seed, dynamic_seed=True)`` as DI-engine defines it (and LightZero's Pendulum and
  BipedalWalker implement it): ``np.random.seed(seed)``; with ``dynamic_seed`` every reset
  adds ``100 * np.random.randint(1, 1000)`` to the seed before ``reset(seed=...)``, without it
  every episode resets with the same seed (DI-engine's evaluators). The action space is
  seeded with the episode seed, so ``random_action`` is reproducible. Unlike LightZero's
  ``cartpole_lightzero``, whose ``reset`` never passes its seed on, every ``told_*`` env is
  seeded.
- Pickling (DI-engine's env managers pickle their envs, and so does a LightZero run's resume
  state, ``lightzero_adapter.sez``): an env pickled mid-episode goes on after unpickling as the
  original would, to the same end of the episode (its time limit included), and resets as it.

DI-engine's own checker (``ding.envs.env.env_implementation_check.check_all``) walks the
observation as arrays and wants rewards of ``reward_space``'s shape (1,), so a LightZero env
(``to_play`` an int, ``action_mask`` None, a scalar reward) fails it whatever the env;
:class:`CheckerView` presents the same steps in the checker's terms, which is how
tests/lightzero runs the checker on each env.
"""

from __future__ import annotations

import copy
import difflib
import logging
import math
from typing import Any, ClassVar

import gymnasium
import numpy as np
from ding.envs import BaseEnv, BaseEnvTimestep
from ding.envs.common.common_function import affine_transform
from ding.utils import ENV_REGISTRY
from easydict import EasyDict

from . import _native

__all__ = [
    "ToldEnv",
    "ToldCartPoleEnv",
    "ToldPendulumEnv",
    "ToldAcrobotEnv",
    "ToldMountainCarEnv",
    "ToldBipedalWalkerEnv",
    "ToldLunarLanderEnv",
    "ToldDmcEnv",
    "CheckerView",
    "ENV_NAMES",
]

#: Bounds of one step's reward per task (DI-engine's ``reward_space``).
_REWARD_BOUNDS: dict[str, tuple[float, float]] = {
    "CartPole-v0": (0.0, 1.0),
    "CartPole-v1": (0.0, 1.0),
    # -(pi^2 + 0.1 * 8^2 + 0.001 * 2^2), the largest cost (LightZero's bound, with 3.14 for pi, is
    # 0.01 tighter than rewards can reach)
    "Pendulum-v1": (-(math.pi**2 + 0.1 * 8 * 8 + 0.001 * 2 * 2) - 1e-3, 0.0),
    "Acrobot-v1": (-1.0, 0.0),
    "MountainCar-v0": (-1.0, 0.0),
}


def _space(desc: dict[str, Any]) -> gymnasium.spaces.Space:
    if desc["kind"] == "discrete":
        return gymnasium.spaces.Discrete(int(desc["n"]))
    return gymnasium.spaces.Box(low=desc["low"], high=desc["high"], shape=tuple(desc["shape"]), dtype=np.float32)


class _GymBackend:
    """A gymnasium env behind the ``_native.NativeEnv`` interface (reset(seed), step -> 4-tuple)."""

    backend = "gymnasium"

    def __init__(self, env_id: str, **kwargs: Any) -> None:
        self._env = gymnasium.make(env_id, **kwargs)
        self.id = env_id
        # BipedalWalker's and LunarLander's observations leave the bounds gymnasium declares
        # (angles past pi, speeds past 5): the space here is unbounded, same shape and dtype.
        space = self._env.observation_space
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, space.shape, np.float32)
        self.action_space = self._env.action_space
        self.max_episode_steps = self._env.spec.max_episode_steps if self._env.spec else None

    def reset(self, seed: int | None = None) -> np.ndarray:
        obs, _ = self._env.reset(seed=seed)
        return obs

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool]:
        obs, rew, terminated, truncated, _ = self._env.step(action)
        return obs, float(rew), bool(terminated), bool(truncated)

    def close(self) -> None:
        self._env.close()


class ToldEnv(BaseEnv):
    """The DI-engine env of one told task, in LightZero's format (see the module docs).

    Config keys (``default_config()`` lists them with their defaults): ``env_id``;
    ``continuous`` (Pendulum only: False gives 11 discrete bins); ``act_scale`` (continuous
    actions in [-1, 1] mapped to the bounds); ``rew_clip`` (clip the returned reward below at
    -10, as LightZero's BipedalWalker; ``eval_episode_return`` stays unclipped); for
    ``told_dmc``, ``domain_name``, ``task_name`` and ``frame_skip`` (the action repeat).
    Unknown keys raise ValueError naming the valid ones.
    """

    config: ClassVar[dict[str, Any]] = dict(env_id="CartPole-v0", continuous=True, act_scale=True, rew_clip=False)
    #: Env ids this class accepts (None: any).
    env_ids: ClassVar[tuple[str, ...] | None] = None
    #: DI-engine's own keys (its env managers', collectors' and evaluators'), in every env
    #: section: accepted silently, as every DI-engine env does.
    _FRAMEWORK_KEYS = frozenset({
        "collector_env_num", "evaluator_env_num", "n_evaluator_episode", "stop_value", "manager", "type",
        "import_names", "cfg_type", "max_episode_steps", "collect_max_episode_steps", "eval_max_episode_steps",
    })
    #: Keys LightZero's env classes or zoo configs set that change nothing in a told env as long
    #: as they hold one of the values listed (None: any value): accepted with one warning line.
    #: Any other value would ask for something told's envs do not do: a ValueError.
    _LIGHTZERO_KEYS: ClassVar[dict[str, tuple[Any, ...] | None]] = {
        "env_name": None,                  # a label in LightZero's configs
        "env_type": None,                  # BipedalWalker's 'normal' / 'hardcore' label (hardcore is another env_id)
        "manually_discretization": (False,),
        "each_dim_disc_size": None,        # read only by LightZero's *_cont_disc envs
        "observation_shape": None,
        "replay_path": (None,),
        "save_replay_gif": (False,),
        "replay_path_gif": (None,),
        "enable_chance": (False,),         # CartPole's stochastic-MuZero test mode
        "from_pixels": (False,),
        "render_image": (False,),
    }
    #: (class name, ignored keys) already warned about in this process.
    _warned: ClassVar[set[tuple[str, tuple[str, ...]]]] = set()
    #: What ``step`` returns as the reward: LightZero's type for this task (see the module docs).
    _reward_type: ClassVar[str] = "0d"
    #: Whether ``step`` gives ``to_play`` and ``timestep`` as 0-d int64 arrays (LightZero's Box2D envs).
    _step_int_arrays: ClassVar[bool] = False
    #: Keys of ``config`` that must keep their default here (a discrete task's ``continuous``).
    _fixed_keys: ClassVar[tuple[str, ...]] = ()
    _DISCRETE_BINS = 11

    @classmethod
    def default_config(cls) -> EasyDict:
        """The env's config with its defaults (DI-engine's ``default_config`` convention)."""
        cfg = EasyDict(copy.deepcopy(cls.config))
        cfg.cfg_type = cls.__name__ + "Dict"
        return cfg

    def __init__(self, cfg: dict | None = None) -> None:
        cfg = EasyDict(cfg or {})
        self._check_keys(cfg)
        cfg = EasyDict({k: v for k, v in cfg.items() if k not in self._fixed_keys})
        merged = self.default_config()
        merged.update(cfg)
        self._cfg = merged
        self._env_id = self._resolve_env_id(merged)
        if self.env_ids is not None and self._env_id not in self.env_ids:
            raise ValueError(f"{type(self).__name__}: env_id {self._env_id!r} is not one of {list(self.env_ids)}")
        self._inner = self._make_inner()
        self._task_obs_space = _space(self._inner.observation_space) if isinstance(self._inner.observation_space, dict) else self._inner.observation_space
        task_act = _space(self._inner.action_space) if isinstance(self._inner.action_space, dict) else self._inner.action_space
        self._task_action_space = task_act
        self._discretised = isinstance(task_act, gymnasium.spaces.Box) and not merged.get("continuous", True)
        if self._discretised:
            if task_act.shape != (1,):
                raise ValueError(f"{self._env_id}: continuous=False is only for one-dimensional action spaces")
            self._action_space = gymnasium.spaces.Discrete(self._DISCRETE_BINS)
        else:
            self._action_space = task_act
        self._discrete = isinstance(self._action_space, gymnasium.spaces.Discrete)
        self._observation_space = self._task_obs_space
        low, high = self._reward_bounds()
        self._reward_space = gymnasium.spaces.Box(low=low, high=high, shape=(1,), dtype=np.float32)
        self._action_space.seed(0)
        self._init_flag = True
        self._timestep = 0
        self._eval_episode_return = 0.0
        self._in_episode = False
        self._own_time_limit = False

    @classmethod
    def _check_keys(cls, cfg: dict) -> None:
        """Refuses unknown keys and unsupported values; warns once of LightZero keys it ignores."""
        name = cls.__name__
        own = set(cls.config)
        lightzero = {k for k in cfg if k in cls._LIGHTZERO_KEYS and k not in own}
        unknown = sorted(set(cfg) - own - cls._FRAMEWORK_KEYS - lightzero)
        if unknown:
            valid = sorted(own | cls._FRAMEWORK_KEYS | set(cls._LIGHTZERO_KEYS))
            hints = []
            for k in unknown:
                near = difflib.get_close_matches(k, valid, n=1)
                hints.append(f"{k!r} (did you mean {near[0]!r}?)" if near else repr(k))
            raise ValueError(
                f"{name}: unknown config key(s) {', '.join(hints)}; this env's own keys are {sorted(own)} "
                f"(LightZero's and DI-engine's keys that change nothing here are accepted too: {sorted(set(valid) - own)})"
            )
        for k in cls._fixed_keys:
            if k in cfg and cfg[k] != cls.config[k]:
                raise ValueError(f"{name}: {k}={cfg[k]!r} is not possible here: this task has {k}={cls.config[k]!r}")
        for k in sorted(lightzero):
            allowed = cls._LIGHTZERO_KEYS[k]
            if allowed is not None and cfg[k] not in allowed:
                raise ValueError(
                    f"{name}: {k}={cfg[k]!r} is a LightZero option that told's envs do not implement "
                    f"(accepted only as {' or '.join(repr(a) for a in allowed)}); remove it from the env config"
                )
        if lightzero:
            key = (name, tuple(sorted(lightzero)))
            if key not in cls._warned:
                cls._warned.add(key)
                logging.getLogger(__name__).warning(
                    "%s: ignoring LightZero config key(s) %s: they change nothing in this env", name, sorted(lightzero)
                )

    # -- what subclasses choose -------------------------------------------------------------

    def _resolve_env_id(self, cfg: EasyDict) -> str:
        return str(cfg.env_id)

    def _make_inner(self) -> Any:
        backends = dict(_native.registry())
        if backends.get(self._env_id) == "native":
            return _native.NativeEnv(self._env_id)
        try:
            return _GymBackend(self._env_id)
        except gymnasium.error.Error as e:
            raise ValueError(f"{type(self).__name__}: cannot make {self._env_id!r} ({e})") from None

    def _reward_bounds(self) -> tuple[float, float]:
        return _REWARD_BOUNDS.get(self._env_id, (-math.inf, math.inf))

    # -- BaseEnv ------------------------------------------------------------------------------

    def seed(self, seed: int, dynamic_seed: bool = True) -> None:
        """DI-engine's seeding: ``np.random.seed(seed)``; see the module docs for ``dynamic_seed``."""
        self._seed = int(seed)
        self._dynamic_seed = dynamic_seed
        np.random.seed(self._seed)

    def reset(self) -> dict[str, Any]:
        """Starts an episode; returns LightZero's observation dict."""
        if hasattr(self, "_seed") and getattr(self, "_dynamic_seed", False):
            self._seed = self._seed + 100 * int(np.random.randint(1, 1000))
        seed = getattr(self, "_seed", None)
        if seed is not None:
            self._action_space.seed(seed)
        obs = self._inner.reset(seed)
        self._eval_episode_return = 0.0
        self._timestep = 0
        self._in_episode = True
        self._own_time_limit = False
        return self._obs(obs)

    def step(self, action: Any) -> BaseEnvTimestep:
        """One step: ``BaseEnvTimestep(obs, reward, done, info)`` (see the module docs).

        Raises:
            ValueError: the action is not of the action space's type and shape.
        """
        a = self._task_action(action)
        obs, rew, terminated, truncated = self._inner.step(a)
        self._eval_episode_return += float(rew)
        if self._cfg.get("rew_clip", False):
            rew = max(-10.0, float(rew))
        self._timestep += 1
        if self._own_time_limit and not terminated:
            # an episode restored from a pickle: the new task env counts its steps from the
            # restore, so the time limit is read from the episode's own count
            limit = self._inner.max_episode_steps
            truncated = bool(truncated or (limit is not None and self._timestep >= limit))
        done = bool(terminated or truncated)
        if done:
            self._in_episode = False
        info: dict[str, Any] = {"terminated": bool(terminated), "truncated": bool(truncated)}
        if done:
            info["eval_episode_return"] = self._eval_episode_return
        out = self._obs(obs)
        if self._step_int_arrays:
            out["to_play"] = np.array(out["to_play"], dtype=np.int64)
            out["timestep"] = np.array(out["timestep"], dtype=np.int64)
        reward: Any = float(rew) if self._reward_type == "float" else np.array(rew, dtype=np.float32)
        return BaseEnvTimestep(out, reward, done, info)

    def __getstate__(self) -> dict[str, Any]:
        """What pickling keeps. DI-engine's env managers, and so a LightZero run's resume state
        (``lightzero_adapter.sez``), pickle their envs; a told-native task env cannot be pickled
        itself, so its place holds its simulator state when an episode is under way (``state()``:
        the episode goes on from there after unpickling) and nothing between episodes.

        Raises:
            TypeError: an episode is under way on a task env that cannot give its state
                (``state()`` of a Box2D env): it cannot be saved mid-episode.
        """
        d = dict(self.__dict__)
        if isinstance(self._inner, _native.NativeEnv):
            d["_inner"] = None
            d["_inner_state"] = None
            if self._in_episode:
                try:
                    d["_inner_state"] = np.asarray(self._inner.state(), dtype=np.float64)
                except NotImplementedError:
                    raise TypeError(
                        f"{type(self).__name__}({self._env_id}): an episode under way cannot be pickled: its "
                        f"{self._inner.backend} task env has no state(); pickle it between episodes"
                    ) from None
        return d

    def __setstate__(self, d: dict[str, Any]) -> None:
        """Unpickles: a told-native task env is made afresh and, mid-episode, put back in its
        state (reset with the episode's seed, then ``set_state``); the episode's time limit
        then counts from the episode's own steps."""
        state = d.pop("_inner_state", None)
        self.__dict__.update(d)
        if self._inner is None:
            self._inner = self._make_inner()
            if state is not None:
                self._inner.reset(getattr(self, "_seed", None))
                if self._timestep > 0:
                    # as in gymnasium, a state set before an episode's first step keeps the
                    # float32 of reset's draw (Acrobot, MountainCar): one step first, so that a
                    # later state is set at float64, as it was
                    space = self._task_action_space
                    self._inner.step(0 if isinstance(space, gymnasium.spaces.Discrete) else np.zeros(space.shape, np.float32))
                self._inner.set_state(state)
                self._own_time_limit = True

    def random_action(self) -> np.ndarray:
        """A uniformly random action: int64 of shape (1,) (discrete) or float32 of the space's shape."""
        a = self._action_space.sample()
        if self._discrete:
            return np.array([a], dtype=np.int64)
        return np.asarray(a, dtype=np.float32)

    def close(self) -> None:
        """Releases the task env (the Rust envs hold nothing)."""
        if hasattr(self._inner, "close"):
            self._inner.close()

    @property
    def observation_space(self) -> gymnasium.spaces.Space:
        """The task's observation space (float32 Box)."""
        return self._observation_space

    @property
    def action_space(self) -> gymnasium.spaces.Space:
        """Discrete(n), or the task's Box (the actions ``step`` takes are in [-1, 1] with ``act_scale``)."""
        return self._action_space

    @property
    def reward_space(self) -> gymnasium.spaces.Box:
        """Bounds of one step's reward, float32 of shape (1,)."""
        return self._reward_space

    @property
    def env_id(self) -> str:
        """The task's id."""
        return self._env_id

    @property
    def backend(self) -> str:
        """``native``, ``gymnasium`` or ``dm_control``."""
        return str(self._inner.backend)

    @property
    def max_episode_steps(self) -> int | None:
        """The task's time limit."""
        return self._inner.max_episode_steps

    def __repr__(self) -> str:
        return f"told {type(self).__name__}({self._env_id}, backend={self.backend})"

    # -- helpers ------------------------------------------------------------------------------

    def _obs(self, obs: Any) -> dict[str, Any]:
        mask = np.ones(self._action_space.n, "int8") if self._discrete else None
        return {
            "observation": np.asarray(obs, dtype=np.float32).copy(),
            "action_mask": mask,
            "to_play": -1,
            "timestep": self._timestep,
        }

    def _task_action(self, action: Any) -> Any:
        """The action the task env takes, from what the DI-engine side passes."""
        if self._discrete:
            arr = np.asarray(action)
            n = self._action_space.n
            if arr.size != 1 or arr.dtype.kind not in "iu" or not 0 <= int(arr.reshape(-1)[0]) < n:
                raise ValueError(
                    f"{self._env_id}: bad action {action!r}: expected an integer in [0, {n}) "
                    f"(an int or an int array of shape (1,))"
                )
            a = int(arr.reshape(-1)[0])
            if not self._discretised:
                return a
            # LightZero's Pendulum bins: 0..10 -> [-1, 1]
            u = np.array([(a / (self._DISCRETE_BINS - 1)) * 2 - 1], dtype=np.float32)
            return self._scale(u)
        box = self._task_action_space
        arr = np.asarray(action, dtype=np.float32)
        if arr.size != int(np.prod(box.shape)):
            raise ValueError(
                f"{self._env_id}: bad action of shape {arr.shape}: expected {box.shape} floats "
                f"({'in [-1, 1]' if self._cfg.get('act_scale', True) else f'in [{box.low}, {box.high}]'})"
            )
        return self._scale(arr.reshape(box.shape))

    def _scale(self, u: np.ndarray) -> np.ndarray:
        if not self._cfg.get("act_scale", True):
            return u
        box = self._task_action_space
        return np.asarray(affine_transform(u, min_val=box.low, max_val=box.high), dtype=np.float32)


@ENV_REGISTRY.register("told_cartpole")
class ToldCartPoleEnv(ToldEnv):
    """CartPole (``CartPole-v0``, LightZero's default, or ``CartPole-v1``) on the native Rust port."""

    config: ClassVar[dict[str, Any]] = dict(env_id="CartPole-v0", continuous=False)
    env_ids = ("CartPole-v0", "CartPole-v1")
    _reward_type = "float"
    _fixed_keys = ("continuous",)


@ENV_REGISTRY.register("told_pendulum")
class ToldPendulumEnv(ToldEnv):
    """Pendulum-v1 on the native Rust port; ``continuous=False`` gives LightZero's 11 bins."""

    config: ClassVar[dict[str, Any]] = dict(env_id="Pendulum-v1", continuous=True, act_scale=True)
    env_ids = ("Pendulum-v1",)


@ENV_REGISTRY.register("told_acrobot")
class ToldAcrobotEnv(ToldEnv):
    """Acrobot-v1 on the native Rust port."""

    config: ClassVar[dict[str, Any]] = dict(env_id="Acrobot-v1", continuous=False)
    env_ids = ("Acrobot-v1",)
    _fixed_keys = ("continuous",)


@ENV_REGISTRY.register("told_mountaincar")
class ToldMountainCarEnv(ToldEnv):
    """MountainCar-v0 (or ``MountainCarContinuous-v0``) on the native Rust port."""

    config: ClassVar[dict[str, Any]] = dict(env_id="MountainCar-v0", act_scale=True)
    env_ids = ("MountainCar-v0", "MountainCarContinuous-v0")


@ENV_REGISTRY.register("told_bipedalwalker")
class ToldBipedalWalkerEnv(ToldEnv):
    """BipedalWalker-v3 through gymnasium; ``rew_clip`` (default, as LightZero's) clips the reward at -10."""

    config: ClassVar[dict[str, Any]] = dict(env_id="BipedalWalker-v3", continuous=True, act_scale=True, rew_clip=True)
    env_ids = ("BipedalWalker-v3",)
    _step_int_arrays = True
    _fixed_keys = ("continuous",)


@ENV_REGISTRY.register("told_lunarlander")
class ToldLunarLanderEnv(ToldEnv):
    """LunarLander through gymnasium: ``continuous`` picks the Box(2) version (v3, or v2 on gymnasium < 1.0)."""

    config: ClassVar[dict[str, Any]] = dict(env_id="LunarLander", continuous=False, act_scale=True)
    _step_int_arrays = True

    def _resolve_env_id(self, cfg: EasyDict) -> str:
        base = "LunarLanderContinuous" if cfg.get("continuous", False) else "LunarLander"
        if cfg.env_id not in ("LunarLander", "LunarLanderContinuous"):
            return str(cfg.env_id)
        for v in ("v3", "v2"):
            if f"{base}-{v}" in gymnasium.registry:
                return f"{base}-{v}"
        raise ValueError(f"no {base} in this gymnasium ({gymnasium.__version__})")

    def _make_inner(self) -> Any:
        # the version gymnasium has; the Box(2) variant is a separate id, so continuous is not a discretisation
        self._cfg.continuous = True
        return _GymBackend(self._env_id)


@ENV_REGISTRY.register("told_dmc")
class ToldDmcEnv(ToldEnv):
    """A dm_control task (state observations, flattened) through told's dm_control backend.

    ``frame_skip`` is the action repeat (LightZero's dmc2gym state configs use 2); the reward
    of a step is the sum over its repeats.
    """

    config: ClassVar[dict[str, Any]] = dict(domain_name="cartpole", task_name="swingup", frame_skip=2, act_scale=True)
    #: LightZero's dmc2gym keys on top: the pixel ones change nothing with state observations.
    _LIGHTZERO_KEYS: ClassVar[dict[str, tuple[Any, ...] | None]] = {
        **ToldEnv._LIGHTZERO_KEYS,
        "warp_frame": None, "scale": None, "frame_stack": (1,), "visualize_reward": None, "height": None,
        "width": None, "channels_first": None, "resize": None, "clip_rewards": (False,), "action_repeat": (1,),
    }

    def _resolve_env_id(self, cfg: EasyDict) -> str:
        return f"dmc:{cfg.domain_name}-{cfg.task_name}"

    def _make_inner(self) -> Any:
        fs = int(self._cfg.frame_skip)
        if fs < 1:
            raise ValueError(f"told_dmc: frame_skip must be at least 1, got {fs}")
        try:
            return _native.NativeEnv(self._env_id, action_repeat=fs)
        except ValueError as e:
            raise ValueError(f"told_dmc: {e}") from None

    def _reward_bounds(self) -> tuple[float, float]:
        return (0.0, float(self._cfg.frame_skip))


#: The DI-engine names of the envs above.
ENV_NAMES = (
    "told_cartpole", "told_pendulum", "told_acrobot", "told_mountaincar",
    "told_bipedalwalker", "told_lunarlander", "told_dmc",
)


class CheckerView(BaseEnv):
    """One of these envs as DI-engine's ``check_all`` can walk it (see the module docs).

    ``observation_space`` is a ``Dict`` of ``observation`` (the task's Box), ``action_mask``
    (discrete only, int64 Box: the checker wants int64) and ``to_play`` / ``timestep``
    (int64 Box of shape ()); observations are the env's own, with ``to_play`` and ``timestep``
    as 0-d int64 arrays, ``action_mask`` as int64 and dropped where it is None; the reward as
    DI-engine's float32 array of shape (1,) (LightZero's scalar or 0-d reward, which the env
    returns, is refused by the checker's ``reward_space`` shape test). ``done``, ``info`` and
    ``random_action`` are the env's, untouched.
    """

    def __init__(self, env: ToldEnv) -> None:  # noqa: D107 (documented on the class)
        self._env = env
        spaces: dict[str, gymnasium.spaces.Space] = {"observation": env.observation_space}
        if isinstance(env.action_space, gymnasium.spaces.Discrete):
            spaces["action_mask"] = gymnasium.spaces.Box(0, 1, (env.action_space.n,), np.int64)
        big = np.iinfo(np.int64).max
        spaces["to_play"] = gymnasium.spaces.Box(-1, -1, (), np.int64)
        spaces["timestep"] = gymnasium.spaces.Box(0, big, (), np.int64)
        self._observation_space = gymnasium.spaces.Dict(spaces)

    @staticmethod
    def _view(obs: dict[str, Any]) -> dict[str, Any]:
        out = {"observation": obs["observation"]}
        if obs["action_mask"] is not None:
            out["action_mask"] = obs["action_mask"].astype(np.int64)
        out["to_play"] = np.array(obs["to_play"], dtype=np.int64)
        out["timestep"] = np.array(obs["timestep"], dtype=np.int64)
        return out

    def reset(self) -> dict[str, Any]:
        return self._view(self._env.reset())

    def step(self, action: Any) -> BaseEnvTimestep:
        t = self._env.step(action)
        return BaseEnvTimestep(self._view(t.obs), np.asarray(t.reward, dtype=np.float32).reshape(1), t.done, t.info)

    def seed(self, seed: int, dynamic_seed: bool = True) -> None:
        self._env.seed(seed, dynamic_seed)

    def random_action(self) -> Any:
        return self._env.random_action()

    def close(self) -> None:
        self._env.close()

    @property
    def observation_space(self) -> gymnasium.spaces.Dict:
        return self._observation_space

    @property
    def action_space(self) -> gymnasium.spaces.Space:
        return self._env.action_space

    @property
    def reward_space(self) -> gymnasium.spaces.Box:
        return self._env.reward_space

    def __repr__(self) -> str:
        return f"CheckerView({self._env!r})"
