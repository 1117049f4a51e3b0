"""told's Rust environments and agents behind gymnasium and DI-engine/LightZero interfaces."""

import torch  # noqa: F401  (loads libtorch into the process before the native module)

from . import _native  # noqa: E402
from .envs import make_env  # noqa: E402

__version__ = _native.__version__

__all__ = ["make_env"]
