"""told's Rust environments and agents behind gymnasium and DI-engine/LightZero interfaces.

- :func:`make_env` (``lightzero_adapter.envs``): gymnasium envs for every told env id.
- ``lightzero_adapter.ding_envs``: DI-engine ``BaseEnv`` envs in LightZero's format
  (``told_cartpole``, ``told_pendulum``, ...), registered in ``ENV_REGISTRY``.
- ``lightzero_adapter.policy``: the DI-engine policy ``told`` running the Rust agents.
- ``python -m lightzero_adapter.train``: a LightZero-style config through DI-engine's collector
  and evaluator; ``python -m lightzero_adapter.sez``: LightZero's own algorithms on told's
  protocol.

The last three need DI-engine and LightZero (``scripts/bootstrap.sh --lightzero``); importing
this package does not.
"""

import torch  # noqa: F401  (loads libtorch into the process before the native module)

from . import _native  # noqa: E402
from .envs import make_env  # noqa: E402

__version__ = _native.__version__

__all__ = ["make_env"]
