"""Type stubs for ``lightzero_adapter._native`` (the Rust extension, rust/told-py)."""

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
