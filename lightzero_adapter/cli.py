"""The ``told`` command of a ``pip install``: the Rust command line, inside the extension module.

``pip install .`` installs this as the ``told`` console script: ``told train ...``, ``told sweep
...``, every subcommand of the binary that ``scripts/bootstrap.sh`` builds, with the same
arguments and output. It imports torch first (that loads libtorch, which the extension links),
then runs ``lightzero_adapter._native.cli`` in this process. Two settings reach the processes
the command starts:

- ``TOLD_EXE``: this script's path, so that a sweep (local or on Ray) starts its ``told train``
  runs with it, not with the Python interpreter the process belongs to;
- ``TOLD_PYTHON``: this interpreter, for the Python helpers a run starts (gymnasium's Box2D
  tasks, dm_control, the rerun sink, the Ray driver).

Both are kept when already set.
"""

from __future__ import annotations

import os
import shutil
import sys


def _this_script() -> str | None:
    """The path of the running console script (``sys.argv[0]``), or the ``told`` on PATH."""
    arg0 = sys.argv[0] if sys.argv else ""
    if arg0 and not arg0.endswith(".py") and os.path.isfile(arg0):
        return os.path.abspath(arg0)
    return shutil.which("told")


def main() -> None:
    """Runs ``told`` with this process's arguments and exits with its status."""
    exe = _this_script()
    if exe:
        os.environ.setdefault("TOLD_EXE", exe)
    os.environ.setdefault("TOLD_PYTHON", sys.executable)
    import torch  # noqa: F401  (libtorch into the process before the extension module runs)

    from . import _native

    sys.stdout.flush()
    sys.exit(_native.cli(["told", *sys.argv[1:]]))


if __name__ == "__main__":
    main()
