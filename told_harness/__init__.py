"""The harness's own Python: reading run folders, statistics, figures, the claims report, rerun.

- ``told_harness.runs``: run folders (``run.json``, ``eval.csv``, ``train.jsonl``, as
  ``rust/told-core/src/results.rs`` writes them), experiment specs and their runs (each run's
  variant, folder and state from ``told sweep SPEC --status``), reference curves.
- ``told_harness.stats``: the bootstrap band, IQM with a CI (rliable), first reach and first held.
- ``told_harness.plots``: the figures; ``python -m told_harness.plots SPEC... --report FILE``.
- ``told_harness.claims``: each spec's claims checked against its runs, and the report.
- ``told_harness.rerun_sink``: runs as rerun recordings (``told train --rerun``, ``scripts/to_rrd.py``).

No module here imports torch or the extension module (``lightzero_adapter._native``): the
format is written once, by the Rust writer (``told train``, and through the extension for the
runs driven from Python, ``lightzero_adapter.sez``); this package only reads it.
"""
