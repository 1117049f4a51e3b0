"""The statistics of the figures and the claims: the bootstrap band of a mean curve, the IQM
of final returns with rliable's stratified-bootstrap CI, the bootstrap CI of the difference of
two IQMs, the window of evaluations a run's final performance averages, and the first step a
curve reaches (or reaches and holds) a threshold."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats as _scipy_stats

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
    """rliable's library and metrics (imported on first use: the figures need them, the run
    readers do not)."""
    from rliable import library, metrics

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


def iqm(x: np.ndarray, axis: int | None = None) -> np.ndarray | float:
    """The interquartile mean, as rliable's `metrics.aggregate_iqm` (scipy's 25% trimmed mean)."""
    return _scipy_stats.trim_mean(x, proportiontocut=0.25, axis=axis)


def iqm_diff_ci(a: np.ndarray, b: np.ndarray, reps: int = REPS, seed: int = 0) -> tuple[float, float, float]:
    """IQM(a) - IQM(b) with its 95% percentile-bootstrap CI: (diff, lo, hi). Each resample draws
    the seeds of `a` and of `b` independently, with replacement, each from its own runs (as
    rliable's stratified bootstrap, one task); the generator is seeded, so the CI is the same on
    every call."""
    a = np.asarray(a, dtype=float).ravel()
    b = np.asarray(b, dtype=float).ravel()
    if not len(a) or not len(b):
        raise ValueError("iqm_diff_ci: both sides need at least one run")
    rng = np.random.default_rng(seed)
    da = iqm(a[rng.integers(0, len(a), size=(reps, len(a)))], axis=1)
    db = iqm(b[rng.integers(0, len(b), size=(reps, len(b)))], axis=1)
    diffs = da - db
    return float(iqm(a) - iqm(b)), float(np.percentile(diffs, 2.5)), float(np.percentile(diffs, 97.5))


@dataclass
class Window:
    """The evaluations a run's final performance averages: `steps` (empty when none is left,
    `why` says why), chosen among the evaluation steps every compared run has (up to `end`)."""

    steps: np.ndarray
    end: float
    final_from: float | None = None
    seed_steps: float = 0.0
    why: str = ""
    cut: bool = False  #: `end` is before the last evaluation of some compared run

    def __bool__(self) -> bool:
        return len(self.steps) > 0

    def describe(self) -> str:
        """One phrase: which evaluations, and why those ("the mean of the evaluations at ...")."""
        cut = f", cut to {self.end:,.0f} env steps, which every compared run has" if self.cut else ""
        if not len(self.steps):
            return f"no evaluation left for the final window: {self.why}{cut}"
        at = _steps(self.steps)
        n = len(self.steps)
        if self.final_from is not None:
            rule = f"every evaluation from the spec's final_from, {self.final_from:,.0f}"
        else:
            after = f"after the {self.seed_steps:,.0f} seed steps" if self.seed_steps > 0 else "after step 0"
            rule = f"the last {FINAL_EVALS} evaluations {after}" + ("" if n == FINAL_EVALS else f": there {'is' if n == 1 else 'are'} only {n}")
        return f"the mean of the evaluation{'s' if n > 1 else ''} at {at} env steps ({rule}{cut})"


def _steps(steps) -> str:
    s = [f"{x:,.0f}" for x in steps]
    return s[0] if len(s) == 1 else ", ".join(s[:-1]) + " and " + s[-1]


def final_window(common: np.ndarray, seed_steps: float | None = None, final_from: float | None = None, last: float | None = None, n: int = FINAL_EVALS) -> Window:
    """The final window among the evaluation steps `common` (those every compared run has):
    with `final_from`, every evaluation at or after it; else the last `n`, but never an
    evaluation at step 0 or at or before `seed_steps` (the random seeding). `last`: the last
    evaluation of the longest compared run (to say that the comparison was cut)."""
    common = np.asarray(sorted(common), dtype=float)
    end = float(common[-1]) if len(common) else 0.0
    floor = float(seed_steps or 0)
    cut = last is not None and len(common) > 0 and last > end
    if not len(common):
        return Window(common, end, final_from, floor, "the compared runs have no evaluation step in common", cut)
    if final_from is not None:
        w = common[common >= final_from]
        why = "" if len(w) else f"no evaluation at or after the spec's final_from = {final_from:,.0f} (the runs end at {end:,.0f})"
        return Window(w, end, float(final_from), floor, why, cut)
    w = common[(common > 0) & (common > floor)][-n:]
    why = ""
    if not len(w):
        why = f"every evaluation up to {end:,.0f} env steps is at step 0" + (f" or within the {floor:,.0f} seed steps" if floor > 0 else "")
    return Window(w, end, None, floor, why, cut)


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
