"""Type stubs for ``lightzero_adapter._native`` (the Rust extension, rust/told-py)."""

import os
import pathlib
from typing import Any, Literal, TypedDict, final

import numpy as np
import numpy.typing as npt

__version__: str

class DiscreteSpace(TypedDict):
    kind: Literal["discrete"]
    n: int

class BoxSpace(TypedDict):
    kind: Literal["box"]
    low: npt.NDArray[np.float32]
    high: npt.NDArray[np.float32]
    shape: tuple[int, ...]
    dtype: Literal["float32"]

@final
class NativeEnv:
    """A told environment, made by ``told_envs::make(id)``.

    Errors: unknown ids, bad actions, bad states and bad options raise ValueError;
    unsupported operations (``state()`` of a Box2D env) NotImplementedError; a step
    before ``reset`` and Python-backend failures RuntimeError.
    """

    def __init__(self, id: str, action_repeat: int | None = None, gym_kwargs: dict[str, Any] | None = None) -> None: ...
    @property
    def id(self) -> str: ...
    @property
    def backend(self) -> Literal["native", "gymnasium", "dm_control"]: ...
    @property
    def max_episode_steps(self) -> int | None: ...
    @property
    def observation_space(self) -> DiscreteSpace | BoxSpace: ...
    @property
    def action_space(self) -> DiscreteSpace | BoxSpace: ...
    def reset(self, seed: int | None = None) -> npt.NDArray[np.float32]: ...
    def step(self, action: int | np.integer[Any] | npt.ArrayLike) -> tuple[npt.NDArray[np.float32], float, bool, bool]: ...
    def state(self) -> npt.NDArray[np.float64]: ...
    def set_state(self, state: npt.ArrayLike) -> None: ...

def registry() -> list[tuple[str, str]]:
    """Every named env id: ``[(id, backend), ...]``, native ones first."""

def suggest(id: str) -> list[str]:
    """Named ids close to ``id``, closest first."""

@final
class NativeAgent:
    """A told agent (rust/told-core): ``tdmpc2`` (continuous actions in [-1, 1]^A), ``told`` or
    ``told-zero`` (discrete actions 0..n), behind the ``Agent`` trait ``told train`` drives.

    Call ``act``, then per env step ``observe`` and ``update(env_step)``: the agent keeps its
    replay buffer, seed phase and update schedule. Unknown algorithms, presets, config keys
    or bad values raise ValueError naming the valid ones; a wrong observation or action shape
    raises ValueError naming the expected one; libtorch failures RuntimeError.
    """

    def __init__(
        self,
        algo: Literal["tdmpc2", "told", "told-zero"],
        obs_dim: int,
        n_actions: int,
        episode_length: int,
        seed: int,
        preset: str = "cpu",
        overrides: list[str] = ...,
        device: str = "cpu",
    ) -> None: ...
    @property
    def name(self) -> Literal["tdmpc2", "told", "told-zero"]: ...
    @property
    def discrete(self) -> bool: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def n_actions(self) -> int: ...
    @property
    def updates(self) -> int:
        """Gradient updates made so far."""
    @property
    def seed_steps(self) -> int:
        """Random-action steps before learning."""
    @property
    def utd(self) -> float:
        """Updates per env step after the seed phase."""
    @property
    def buffer_len(self) -> int:
        """Transitions in the agent's replay buffer (the open episode's included)."""
    @property
    def buffer_episodes(self) -> int:
        """Episodes in the agent's replay buffer (the open one included)."""
    def act(self, obs: npt.NDArray[np.float32], t0: list[bool], eval: bool = False) -> npt.NDArray[np.float32] | npt.NDArray[np.int64]:
        """float32 ``(batch, n_actions)`` in [-1, 1] (tdmpc2) or int64 ``(batch,)`` for obs ``(batch, obs_dim)``."""
    def observe(
        self,
        obs: npt.NDArray[np.float32],
        action: npt.ArrayLike,
        reward: float,
        next_obs: npt.NDArray[np.float32],
        terminated: bool,
        truncated: bool,
    ) -> None:
        """One training transition; ``obs`` and ``next_obs`` of shape ``(1, obs_dim)``."""
    def update(self, env_step: int) -> str | None:
        """The updates owed at env step ``env_step``; the last logged metrics as JSON, if any."""
    def save(self, dir: str | os.PathLike[str]) -> None: ...
    def load(self, dir: str | os.PathLike[str]) -> None: ...
    def describe(self) -> str:
        """The resolved config, derived values and parameter count (JSON)."""

def config_keys() -> list[str]:
    """The config keys ``overrides`` may set."""

def preset_config(preset: str = "cpu", overrides: list[str] = ...) -> str:
    """A preset's resolved config, overrides applied (JSON)."""

class EvalRow(TypedDict):
    step: int
    reward: float
    seed: int
    reward_std: float
    reward_min: float
    reward_max: float
    episodes: int
    wall_s: float
    updates: int | None

@final
class RunWriter:
    """A run folder being written in told's result format by told-core's writer (the one ``told
    train`` uses): ``run.json`` (rewritten atomically at each change), ``eval.csv`` and
    ``train.jsonl`` (each row flushed as written).

    ``header`` holds what ``run.json`` says besides the writer's own fields (``start_time``,
    ``end_time``, ``status``, ``git_revision``, ``machine``, ``command``), and at least ``seed``.
    Python values go to JSON as themselves, non-finite floats as ``"inf"``, ``"-inf"``,
    ``"nan"``, anything else as its ``repr``. The writer holds ``run.lock`` until ``finish``.

    Raises (constructor): FileExistsError when ``dir`` holds a run (and not ``overwrite``) or
    another process writes it; ValueError without a non-negative integer ``seed``.
    """

    def __init__(self, dir: str | os.PathLike[str], header: dict[str, Any], overwrite: bool = False) -> None: ...
    @property
    def dir(self) -> pathlib.Path: ...
    @property
    def rows(self) -> list[EvalRow]:
        """The rows of ``eval.csv`` so far, read back from the file."""
    @property
    def header(self) -> dict[str, Any]:
        """``run.json`` as it is now."""
    def set(self, key: str, value: Any) -> None:
        """Sets one top-level field of ``run.json``."""
    def eval(self, step: int, returns: list[float], wall_s: float | None = None, updates: int | None = None) -> EvalRow:
        """Appends one evaluation's row (``wall_s``: default the seconds since the writer was made;
        ``updates``: the gradient updates made before it, left empty without)."""
    def train(self, metrics: dict[str, Any]) -> None:
        """Appends one record of training metrics to ``train.jsonl``."""
    def finish(self, status: str = "complete") -> None:
        """Ends the run: status, end time, ``wall_s``, ``peak_rss_mib``; releases the lock."""

def cli(argv: list[str]) -> int:
    """The ``told`` command line on ``argv`` (the program name first), in this process; the exit status."""
