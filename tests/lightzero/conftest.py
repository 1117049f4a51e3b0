"""The LightZero tests run in the LightZero environment (scripts/bootstrap.sh --lightzero).

Collected by the main environment's ``pytest tests/`` too, where DI-engine and LightZero are
absent: there they are left out (and said so). ``scripts/test.sh`` runs them in the second
environment with ``TOLD_REQUIRE_LIGHTZERO=1``, where a missing package is an error.
"""

from __future__ import annotations

import importlib.util
import os

_have = all(importlib.util.find_spec(m) is not None for m in ("ding", "lzero", "zoo"))
if not _have:
    if os.environ.get("TOLD_REQUIRE_LIGHTZERO") == "1":
        raise RuntimeError(
            "TOLD_REQUIRE_LIGHTZERO=1 but DI-engine / LightZero are not importable: "
            "run these tests in the environment of scripts/bootstrap.sh --lightzero"
        )
    collect_ignore_glob = ["test_*.py"]

    def pytest_terminal_summary(terminalreporter) -> None:  # noqa: ANN001 (pytest's reporter)
        terminalreporter.write_line(
            "tests/lightzero left out: DI-engine / LightZero are not in this environment "
            "(run them in the one of scripts/bootstrap.sh --lightzero, as scripts/test.sh does)"
        )
