"""The statistics of the figures and the claims: the bootstrap band of a mean curve, the IQM
of final returns with rliable's stratified-bootstrap CI, and the first step a curve reaches
(or reaches and holds) a threshold."""

from __future__ import annotations

import numpy as np

#: Evaluations averaged into a run's final performance.
FINAL_EVALS = 3
#: Bootstrap resamples.
REPS = 2000
#: A return is held from the first evaluation at or above it after which at least this share of
#: the evaluations stay at or above it (as scripts/summarize_runs.py's default).
HOLD = 0.9


def bootstrap_band(values: np.ndarray, rng: np.random.Generator, n: int = REPS) -> tuple[np.ndarray, np.ndarray]:
    """95% percentile-bootstrap CI of the mean over seeds (axis 0), per step."""
    idx = rng.integers(0, values.shape[0], size=(n, values.shape[0]))
    means = values[idx].mean(axis=1)
    return np.percentile(means, 2.5, axis=0), np.percentile(means, 97.5, axis=0)


def _rliable():
    """rliable's library and metrics. rliable 1.2 needs arch<8, whose import calls pandas 3's
    `deprecate_kwarg` in the pandas-2 form (old, new name); the wrapper maps that call for the
    duration of the import only."""
    import pandas.util._decorators as dec

    orig = dec.deprecate_kwarg

    def compat(*args, **kwargs):
        if args and isinstance(args[0], str):
            return orig(FutureWarning, *args, **kwargs)
        return orig(*args, **kwargs)

    dec.deprecate_kwarg = compat
    try:
        from rliable import library, metrics
    finally:
        dec.deprecate_kwarg = orig
    return library, metrics


def _quiet(f):
    """Runs f() without arch's FutureWarning about RandomState (rliable passes one)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        return f()


def iqm_with_ci(finals: dict[str, np.ndarray], reps: int = REPS, seed: int = 0) -> dict[str, tuple[float, float, float]]:
    """IQM of each variant's final returns (one task: runs x 1) with rliable's 95% stratified
    bootstrap CI: {name: (iqm, lo, hi)}."""
    library, metrics = _rliable()
    scores = {k: np.asarray(v, dtype=float).reshape(-1, 1) for k, v in finals.items() if len(v)}
    if not scores:
        return {}
    out = {}
    # rliable's stratified bootstrap draws its resamples from numpy's global generator (the
    # `random_state` it passes on goes unused), so each variant's CI is computed with that
    # generator seeded, and its state restored after: a variant's CI then depends on its own
    # runs only, not on the other variants of the call or on earlier draws.
    for k, v in scores.items():
        state = np.random.get_state()
        np.random.seed(seed)
        try:
            point, ci = _quiet(lambda: library.get_interval_estimates({k: v}, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=reps))
        finally:
            np.random.set_state(state)
        out[k] = (float(point[k][0]), float(ci[k][0][0]), float(ci[k][1][0]))
    return out


def first_reach(steps: np.ndarray, values: np.ndarray, threshold: float) -> float | None:
    """The first step whose value is at least `threshold`."""
    hit = np.nonzero(values >= threshold)[0]
    return float(steps[hit[0]]) if len(hit) else None


def first_held(steps: np.ndarray, values: np.ndarray, threshold: float, hold: float = HOLD, min_evals: int = FINAL_EVALS) -> float | None:
    """The first step at or above `threshold` from which at least `hold` of the evaluations stay
    at or above it, the last one included, over at least `min_evals` evaluations (reaching it
    at the last evaluation alone shows no holding)."""
    if len(values) == 0 or values[-1] < threshold:
        return None
    for i in range(len(values) - min_evals + 1):
        if values[i] >= threshold and np.mean(values[i:] >= threshold) >= hold:
            return float(steps[i])
    return None
