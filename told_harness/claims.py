"""Each spec's claims checked against its runs, and the claims report (`results/README.md`).

A claim (`[[claims]]` of `benchmarks/<figure>.toml`) names a test: `reaches`, `holds`,
`similar`, `better`, `lowest`, `not_worse`, `below`, `improves`, `faster`, `episodes_to`,
`faster_than_reference` or `untested` (benchmarks/README.md says what each checks);
`check_claim` says whether the runs show it, what they show and which seeds it used.
`write_report` writes the table of every claim, then each figure with its variants' final IQMs,
its final window, the runs left out, the builds its runs came from, their wall time and their
verification, and at the end the wall time of every run the report reads (`wall_table`).

Every comparison of final returns across variants is at equal env steps: the final window is
chosen among the evaluation steps all compared runs have (`runs.common_window`), never at step 0
or within a run's random seed steps, or from the spec's `[plot] final_from`.
"""

from __future__ import annotations

import subprocess
from datetime import datetime, timezone
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .runs import Spec, Variant, Verification, common_window, extra_runs, read_eval, read_header, read_reference, read_train, read_verification, short_rev, verify_path
from .stats import FINAL_EVALS, HOLD, Window, first_held, first_reach, iqm_diff_ci, iqm_with_ci

#: A claim's variant name that names a `[[plot.runs]]` (other harnesses' runs) by its label.
RUNS_PREFIX = "runs:"


@dataclass
class Verdict:
    holds: str  # "holds" | "does not hold" | "inconclusive" | "not tested" | "not run"
    text: str
    #: The seeds each compared set of runs used: (label, seeds, ours), ours False for the
    #: `[[plot.runs]]` of other harnesses.
    seeds: list[tuple[str, list[int], bool]] = field(default_factory=list)

    @property
    def own_seeds(self) -> set[int]:
        return {s for _, seeds, ours in self.seeds if ours for s in seeds}


def _fmt(x: float | None) -> str:
    return "never" if x is None else f"{x:,.0f}"


def _ci(t: tuple[float, float, float]) -> str:
    return f"{t[0]:.1f} [{t[1]:.1f}, {t[2]:.1f}]"


def fmt_seeds(seeds) -> str:
    """0, 1, 2, 3, 4 as "0-4"; 0, 2, 5, 6, 7 as "0, 2, 5-7"."""
    s = sorted(set(int(x) for x in seeds))
    parts, i = [], 0
    while i < len(s):
        j = i
        while j + 1 < len(s) and s[j + 1] == s[j] + 1:
            j += 1
        parts.append(str(s[i]) if j == i else f"{s[i]}-{s[j]}" if j > i + 1 else f"{s[i]}, {s[j]}")
        i = j + 1
    return ", ".join(parts) if parts else "none"


def _window_finals(vs: list[Variant], spec: Spec) -> tuple[Window, dict[str, np.ndarray]]:
    w = common_window(vs, spec.final_from)
    return w, ({v.name: v.final(w.steps) for v in vs} if w else {})


def _diff(a: Variant, b: Variant, fa: np.ndarray, fb: np.ndarray) -> tuple[tuple[float, float, float] | None, str]:
    """The bootstrap CI of IQM(a) - IQM(b), or None and why (a side with one seed has no CI)."""
    one = [v.label for v, f in ((a, fa), (b, fb)) if len(f) < 2]
    if one:
        return None, f"{' and '.join(one)}: one seed, so no CI of the difference: the seeds cannot tell"
    d = iqm_diff_ci(fa, fb)
    return d, f"difference {d[0]:.1f} [{d[1]:.1f}, {d[2]:.1f}]"


def _combine(verdicts: list[str]) -> str:
    if "does not hold" in verdicts:
        return "does not hold"
    return "holds" if verdicts and all(v == "holds" for v in verdicts) else "inconclusive"


def check_claim(claim: dict, spec: Spec, root: Path = Path(".")) -> Verdict:
    """Tests one claim of a spec against its runs; the sentence says what the runs show."""
    test = claim["test"]
    if test == "untested":
        return Verdict("not tested", claim.get("why", ""))
    wanted = claim.get("variants", ["*"])
    skipped = [n for n in wanted if n in spec.skipped]
    if skipped:
        # Settings this profile does not run: the claim is checked on the others.
        note = f" ({', '.join(skipped)}: not run under --{spec.profile})"
        wanted = [n for n in wanted if n not in spec.skipped]
        also = [p for p in claim.get("also", []) if not set(p) & set(spec.skipped)]
        if test == "similar" and len(wanted) < 2 and also:
            wanted, also = also[0], also[1:]
        if not wanted or (test in ("similar", "better", "faster") and len(wanted) < 2):
            return Verdict("not run", f"its runs are not part of --{spec.profile}{note}")
        v = check_claim({**claim, "variants": wanted, "also": also}, Spec(**{**spec.__dict__, "skipped": []}), root)
        return Verdict(v.holds, v.text + note, v.seeds)
    by_name = {v.name: v for v in spec.variants}
    names = set(wanted) | {n for p in claim.get("also", []) for n in p}
    if any(n.startswith(RUNS_PREFIX) for n in names):
        by_name |= {RUNS_PREFIX + v.label: v for v in extra_runs(spec, root)}
    vs = list(spec.variants) if wanted == ["*"] else [by_name[n] for n in wanted if n in by_name]
    if not vs or (wanted != ["*"] and len(vs) < len(wanted)):
        missing = [n for n in wanted if n not in by_name]
        return Verdict("not run", f"no runs yet for {', '.join(missing) or 'this figure'}")
    used = {id(v): v for v in vs}
    for p in claim.get("also", []):
        used |= {id(by_name[n]): by_name[n] for n in p if n in by_name}
    theirs = {id(v) for n, v in by_name.items() if n.startswith(RUNS_PREFIX)}
    seeds = [(v.label, list(v.seeds), id(v) not in theirs) for v in used.values()]
    holds, text = _judge(test, claim, spec, vs, by_name, root)
    return Verdict(holds, text, seeds)


def _judge(test: str, claim: dict, spec: Spec, vs: list[Variant], by_name: dict[str, Variant], root: Path) -> tuple[str, str]:
    nseeds = "/".join(str(v.n) for v in vs)
    last = max(v.steps[-1] for v in vs)
    span = f"({nseeds} seeds, to {last:,.0f} env steps)"
    if "min_steps" in claim and last < claim["min_steps"]:
        w, finals = _window_finals(vs, spec)
        if not w:
            return "inconclusive", f"our runs end at {last:,.0f} env steps, the claim is about {claim['min_steps']:,}+; {w.describe()} {span}"
        iqm = iqm_with_ci(finals)
        shown = "; ".join(f"{v.label} {_ci(iqm[v.name])}" for v in vs if v.name in iqm)
        return "inconclusive", f"our runs end at {last:,.0f} env steps, the claim is about {claim['min_steps']:,}+; final IQM so far {shown}; final: {w.describe()} {span}"
    thr = claim.get("threshold")
    if test in ("reaches", "holds"):
        parts, ok = [], True
        for v in vs:
            first = first_reach(v.steps, v.mean(), thr)
            if test == "reaches":
                good = first is not None and ("by" not in claim or first <= claim["by"])
                parts.append(f"{v.label}: mean first >= {thr:g} at {_fmt(first)}")
            else:
                held = first_held(v.steps, v.mean(), thr)
                good = held is not None
                parts.append(f"{v.label}: first >= {thr:g} at {_fmt(first)}, held from {_fmt(held)}, final mean {v.mean()[-1]:.1f}")
            ok &= good
        by = f" (the claim: by {claim['by']:,})" if "by" in claim else ""
        return ("holds" if ok else "does not hold"), "; ".join(parts) + by + f" {span}"
    if test == "episodes_to":
        return _episodes_to(claim, vs, span)
    if test == "faster":
        return _faster(claim, vs)
    if test == "faster_than_reference":
        ref = next(r for r in spec.plot.get("reference", []) if r["label"] == claim["reference"])
        rs, ry = read_reference(ref, root)
        theirs = first_reach(rs, ry, thr)
        parts, ok = [], True
        for v in vs:
            ours = first_reach(v.steps, v.mean(), thr)
            ok &= ours is not None and (theirs is None or ours < theirs)
            parts.append(f"{v.label} first >= {thr:g} at {_fmt(ours)}")
        return ("holds" if ok else "does not hold"), "; ".join(parts) + f"; {claim['reference']} at {_fmt(theirs)} (its log ends at {rs[-1]:,.0f}) {span}"
    if test == "similar":
        return _similar(claim, spec, vs, by_name, span)
    if test not in ("better", "lowest", "not_worse", "below", "improves"):
        raise ValueError(f"{spec.path}: unknown claim test {test!r}")
    w, finals = _window_finals(vs, spec)
    if not w:
        return "inconclusive", f"{w.describe()} {span}"
    where = f"; final: {w.describe()} {span}"
    if test == "better":
        a, rest = vs[0], vs[1:]
        iqm = iqm_with_ci(finals)
        parts, verdicts = [], []
        for o in rest:
            d, shown = _diff(a, o, finals[a.name], finals[o.name])
            if d is None:
                verdicts.append("inconclusive")
            elif d[1] > 0:
                verdicts.append("holds")
                shown += ": above 0"
            elif d[2] <= 0:
                verdicts.append("does not hold")
                shown += ": not above 0 anywhere (no better)"
            else:
                verdicts.append("inconclusive")
                shown += ": the CI spans 0, the seeds cannot tell"
            parts.append(f"final IQM {a.label} {_ci(iqm[a.name])} vs {o.label} {_ci(iqm[o.name])}; {shown}")
        return _combine(verdicts), "; ".join(parts) + where
    iqm = iqm_with_ci(finals)
    if test in ("lowest", "not_worse"):
        a, rest = vs[0], vs[1:]
        ia = iqm[a.name]
        others = {v.name: iqm[v.name] for v in rest}
        shown = f"final IQM {a.label} {_ci(ia)}; " + ", ".join(f"{v.label} {_ci(others[v.name])}" for v in rest)
        if test == "lowest":
            if all(ia[2] < o[1] for o in others.values()):
                return "holds", shown + ": the lowest, CIs apart" + where
            if all(ia[0] <= o[0] for o in others.values()):
                return "inconclusive", shown + ": the lowest point estimate, CIs overlap" + where
            return "does not hold", shown + ": not the lowest" + where
        if any(ia[2] < o[1] for o in others.values()):
            return "does not hold", shown + ": worse, CIs apart" + where
        if all(ia[0] >= o[0] for o in others.values()):
            return "holds", shown + where
        return "inconclusive", shown + ": lower point estimate, CIs overlap" + where
    v = vs[0]
    t = iqm[v.name]
    if test == "below":
        shown = f"final IQM {v.label} {_ci(t)}, best mean eval {v.mean().max():.1f}"
        if t[2] < thr:
            return "holds", shown + f" (below {thr:g})" + where
        if t[1] >= thr:
            return "does not hold", shown + f": it learns (the CI at or above {thr:g})" + where
        return "inconclusive", shown + f": the CI spans {thr:g}" + where
    # improves
    start = float(v.mean()[0])
    shown = f"first evaluation {start:.1f}, final IQM {_ci(t)}"
    if t[1] > start:
        return "holds", shown + where
    return ("does not hold" if t[2] < start else "inconclusive"), shown + where


def _similar(claim: dict, spec: Spec, vs: list[Variant], by_name: dict[str, Variant], span: str) -> tuple[str, str]:
    """An equivalence test: the 95% CI of the difference of final IQMs inside +-margin."""
    margin = claim.get("margin")
    if margin is None:
        raise ValueError(f"{spec.path}: the similar claim {claim['claim']!r} names no margin (in return units)")
    pairs = [claim.get("variants", [])[:2]] + claim.get("also", [])
    parts, verdicts = [], []
    for a, b in pairs:
        if a not in by_name or b not in by_name:
            continue
        va, vb = by_name[a], by_name[b]
        w, finals = _window_finals([va, vb], spec)
        if not w:
            verdicts.append("inconclusive")
            parts.append(f"{va.label} vs {vb.label}: {w.describe()}")
            continue
        iqm = iqm_with_ci(finals)
        d, shown = _diff(va, vb, finals[va.name], finals[vb.name])
        if d is None:
            verdicts.append("inconclusive")
        elif -margin <= d[1] and d[2] <= margin:
            verdicts.append("holds")
            shown += f": inside ±{margin:g}"
        elif d[1] > margin or d[2] < -margin:
            verdicts.append("does not hold")
            shown += f": outside ±{margin:g}, they differ by more than the margin"
        else:
            verdicts.append("inconclusive")
            shown += f": reaches past ±{margin:g}, the seeds cannot tell"
        parts.append(f"final IQM {va.label} {_ci(iqm[va.name])} vs {vb.label} {_ci(iqm[vb.name])}; {shown}; final: {w.describe()}")
    return _combine(verdicts), "; ".join(parts) + f" {span}"


def _faster(claim: dict, vs: list[Variant]) -> tuple[str, str]:
    """The first variant's mean curve reaches `threshold` at an evaluation step before the
    second's does, on the steps both have, and at that step the CI of the difference of their
    IQMs lies above 0."""
    thr = claim["threshold"]
    a, b = vs[:2]
    common = np.array(sorted(set(a.steps.tolist()) & set(b.steps.tolist())))
    if not len(common):
        return "inconclusive", f"{a.label} and {b.label} have no evaluation step in common"
    end = float(common[-1])
    ma, mb = a.at(common).mean(axis=0), b.at(common).mean(axis=0)
    fa, fb = first_reach(common, ma, thr), first_reach(common, mb, thr)
    cut = max(a.steps[-1], b.steps[-1]) > end
    shown = (
        f"on the evaluations both have, to {end:,.0f} env steps{' (cut to the shorter runs)' if cut else ''}: "
        f"{a.label} ({a.n} seeds) mean first >= {thr:g} at {_fmt(fa)}, "
        f"{b.label} ({b.n} seeds) {f'at {fb:,.0f}' if fb is not None else f'never by {end:,.0f}'}"
    )
    after = f"; after {end:,.0f} env steps not compared" if cut else ""
    if fa is None:
        return ("does not hold" if fb is not None else "inconclusive"), shown + ("" if fb is not None else ": neither reaches it") + after
    if fb is not None and fb <= fa:
        return "does not hold", shown + after
    d, diff = _diff(a, b, a.at([fa])[:, 0], b.at([fa])[:, 0])
    shown += f"; at {fa:,.0f}, {diff}"
    if d is None:
        return "inconclusive", shown + after
    if d[1] > 0:
        return "holds", shown + ": above 0" + after
    return "inconclusive", shown + ": the CI spans 0, the seeds cannot tell" + after


def episodes_before(run_dir: Path, threshold: float) -> tuple[int | None, float | None]:
    """(training episodes finished at or before the run's first evaluation at or above
    `threshold`, that evaluation's step) from its `eval.csv` and `train.jsonl` (the lines with
    `episode` and `step`); (None, None) when no evaluation reaches it, (None, step) when
    train.jsonl logs no episode."""
    rows = read_eval(run_dir / "eval.csv")
    first = next((r["step"] for r in rows if r["reward"] >= threshold), None)
    if first is None:
        return None, None
    eps = {r["episode"]: r["step"] for r in read_train(run_dir / "train.jsonl") if "episode" in r and "step" in r}
    if not eps:
        return None, first
    return sum(1 for s in eps.values() if s <= first), first


def _episodes_to(claim: dict, vs: list[Variant], span: str) -> tuple[str, str]:
    """Every seed reaches `threshold` at an evaluation with at most `episodes` training
    episodes finished before it (each seed's count shown with that evaluation's step and the
    run's wall time to it, eval.csv's `wall_s`)."""
    thr, limit = claim["threshold"], claim["episodes"]
    parts, verdicts = [], []
    for v in vs:
        per, within, n = [], 0, 0
        for seed, d in zip(v.seeds, v.run_dirs):
            count, step = episodes_before(Path(d), thr)
            if step is None:
                per.append(f"seed {seed}: never >= {thr:g}")
                verdicts.append("does not hold")
            elif count is None:
                per.append(f"seed {seed}: no episodes in train.jsonl")
                verdicts.append("inconclusive")
            else:
                n += 1
                within += count <= limit
                wall = next((r.get("wall_s") for r in read_eval(Path(d) / "eval.csv") if r["step"] == step), None)
                at = f"{step:,.0f}" + (f", {wall:,.0f} s of wall time" if wall is not None else "")
                per.append(f"seed {seed}: {count} (first >= {thr:g} at {at})")
                verdicts.append("holds" if count <= limit else "does not hold")
        parts.append(f"{v.label}: training episodes before the first evaluation >= {thr:g}: " + ", ".join(per) + f"; {within} of {v.n} seeds within {limit}")
    text = "; ".join(parts) + f" {span}"
    if claim.get("not_tested"):
        text += f"; not tested: {claim['not_tested']}"
    return _combine(verdicts), text


# --------------------------------------------------------------------------------------------
# The report

REPORT_HEAD = """# Results

Written by {how} (`python -m told_harness.plots ... --profile {profile}`)
from the runs' files; rerunning regenerates every figure and this page. Only complete runs of the
seeds a spec names are read (the others are counted under each figure). Curves: mean eval return
over seeds against environment steps, with a 95% bootstrap confidence band (over seeds); the
paper's own curves (one seed each, `reference/`) are drawn dashed beside ours. Final
performance: each seed's mean over a final window of evaluations, aggregated as the IQM with a
95% stratified-bootstrap CI (rliable). The window is the last {final} evaluations, never one at
step 0 or within the run's random seed steps, or every evaluation from a step the spec names
(`final_from`); runs compared with each other are compared at the evaluation steps all of them
have (each figure and claim says which). A claim "holds" when our runs show it by the test named
in its spec (`benchmarks/<figure>.toml`, `[[claims]]`): `reaches` (the mean curve first at or
above the threshold, by the step the claim names), `holds` (reached and held: from then on at
least {hold:.0%} of the evaluations, the last {final} or more, stay at or above it), `similar` (an
equivalence test: the 95% bootstrap CI of the difference of the final IQMs lies inside plus or
minus the margin the claim names; entirely outside it: "does not hold"), `better` (that CI lies
entirely above 0), `faster` (the mean curve reaches the threshold at an earlier evaluation than
the other's, on the steps both have, and the CI of the difference there lies above 0),
`episodes_to` (every seed's first evaluation at or above the threshold comes within the named
number of training episodes, counted in its `train.jsonl`), `lowest` / `not_worse` / `below` /
`improves` (by the IQM CIs); "inconclusive" when the runs cannot tell (too short, one seed, CIs
that reach past the margin or span 0), "not run" when the runs are missing. A verdict on seeds
that the spec's settings were tuned on (its `[tuning]` seeds) is marked "on tuning seeds (not
held out)": it is not a finding.

{caveat}

## The paper's claims

| figure | claim (source) | seeds | what our runs show | holds? |
|---|---|---|---|---|
"""

QUICK_CAVEAT = """**These are the committed CPU-sized runs** (each spec's `[quick]` profile; `scripts/run_ablations.sh
--quick` trains a smaller reproduction of them from scratch): CPU-sized presets (`cpu`, `zero`), 1-5 seeds and far fewer
env steps than the paper (each figure's title and section say how many and what differs);
BipedalWalker and dog-run in particular run about a thousand steps, enough to exercise the
pipeline and nothing more, and some ablation settings are left out. A verdict here is about
these short runs, not the paper's settings: those are `scripts/run_ablations.sh --full`
(GPU-sized)."""


def seeds_cell(v: Verdict, spec: Spec) -> str:
    """Which seeds a verdict used (and which of them the spec's settings were tuned on)."""
    if not v.seeds:
        return "—"
    groups = {tuple(sorted(s)) for _, s, _ in v.seeds}
    if len(groups) == 1:
        cell = fmt_seeds(next(iter(groups)))
    else:
        cell = "; ".join(f"{label}: {fmt_seeds(s)}" for label, s, _ in v.seeds)
    tuned = sorted(v.own_seeds & set(spec.tuning_seeds or []))
    return cell + (f" (tuned on {fmt_seeds(tuned)})" if tuned else "")


def holds_cell(v: Verdict, spec: Spec) -> str:
    """The verdict, or, when it used seeds the settings were tuned on, the verdict marked as such."""
    if v.own_seeds & set(spec.tuning_seeds or []):
        return f"*{v.holds}, on tuning seeds (not held out)*"
    return f"**{v.holds}**"


def builds_line(variants: list[Variant], extras: list[Variant]) -> str:
    """The builds (run.json's `git_revision`) the runs came from, with counts; a figure of ours
    from more than one build is flagged."""

    def counts(vs):
        c = Counter(short_rev(r) for v in vs for r in v.revisions)
        return ", ".join(f"{rev} ({n} run{'s' * (n != 1)})" for rev, n in sorted(c.items(), key=lambda kv: (-kv[1], kv[0]))), len(c)

    text, n = counts(variants)
    if not variants:
        line = "Builds: no runs."
    elif n > 1:
        line = f"Builds: **from {n} builds**: {text}."
    else:
        line = f"Builds: {text}."
    for v in extras:
        line += f" {v.label}: {counts([v])[0]}."
    return line


@dataclass
class RunTime:
    """One run's wall time: its eval.csv's last `wall_s` (the seconds its processes ran for the
    work it kept: a resumed run's clock goes on from its last kept evaluation, so the time spent
    past it before an interruption is not counted), and the start and end its run.json records."""

    dir: Path
    wall_s: float | None
    start: datetime | None
    end: datetime | None
    revision: str


def _utc(text) -> datetime | None:
    """An ISO time as UTC (one without an offset is taken as UTC), or None."""
    try:
        t = datetime.fromisoformat(str(text).replace("Z", "+00:00")) if text else None
    except ValueError:
        return None
    return t.replace(tzinfo=timezone.utc) if t and t.tzinfo is None else t.astimezone(timezone.utc) if t else None


def run_time(run_dir: Path) -> RunTime:
    header = read_header(run_dir)
    try:
        rows = read_eval(Path(run_dir) / "eval.csv")
    except (OSError, ValueError):
        rows = []
    wall = rows[-1].get("wall_s") if rows else None
    return RunTime(Path(run_dir), wall, _utc(header.get("start_time")), _utc(header.get("end_time")), short_rev(header.get("git_revision")))


def _dur(s: float) -> str:
    """Seconds as the report writes them: "850 s", "3.4 h"."""
    return f"{s:,.0f} s" if s < 3600 else f"{s / 3600:.1f} h"


def _wall_cells(times: list[RunTime]) -> tuple[str, str, str, str]:
    """(run time summed, a run's range, first start, last end) of some runs; the sum says how
    many runs it leaves out for want of a `wall_s`."""
    walls = [t.wall_s for t in times if t.wall_s is not None]
    starts = [t.start for t in times if t.start]
    ends = [t.end for t in times if t.end]
    missing = len(times) - len(walls)
    total = (_dur(sum(walls)) if walls else "—") + (f" ({missing} run{'s' * (missing != 1)} without a wall clock)" if missing else "")
    each = (f"{min(walls):,.0f}-{max(walls):,.0f} s" if len(walls) > 1 else f"{walls[0]:,.0f} s") if walls else "—"
    fmt = lambda t: t.strftime("%Y-%m-%d %H:%M")  # noqa: E731
    return total, each, fmt(min(starts)) if starts else "—", fmt(max(ends)) if ends else "—"


def wall_line(variants: list[Variant]) -> str:
    """ "Wall time: 10 runs, 1.7 h of run time (258-889 s a run; ...), made from ... to ... UTC"
    for a figure's own runs ("" when it has none)."""
    times = [run_time(d) for v in variants for d in v.run_dirs]
    if not times:
        return ""
    total, each, first, last = _wall_cells(times)
    return (f"Wall time: {len(times)} run{'s' * (len(times) != 1)}, {total} of run time ({each} a run; "
            f"each run's last `wall_s`), made from {first} to {last} UTC (first start to last end, "
            "interruptions and other runs on the machine included).")


def wall_table(specs: list[Spec], root: Path = Path(".")) -> str:
    """The wall time of every run the report reads, per spec and build, and over all specs per
    build: what the figures cost. A run folder is counted once: under the spec whose own runs it
    is, else under the first spec that draws it beside its own."""
    seen: set[Path] = set()
    per_spec: dict[str, list[RunTime]] = {s.name: [] for s in specs}
    for own in (True, False):
        for s in specs:
            for v in list(s.variants) if own else extra_runs(s, root):
                for d in map(Path, v.run_dirs):
                    if d.resolve() not in seen:
                        seen.add(d.resolve())
                        per_spec[s.name].append(run_time(d))

    def by_build(times: list[RunTime]) -> list[tuple[str, list[RunTime]]]:
        groups: dict[str, list[RunTime]] = {}
        for t in times:
            groups.setdefault(t.revision, []).append(t)
        return sorted(groups.items(), key=lambda kv: (-len(kv[1]), kv[0]))

    rows = [(name, rev, ts) for name, times in per_spec.items() for rev, ts in by_build(times)]
    if not rows:
        return ""
    everything = [t for times in per_spec.values() for t in times]
    text = ("\n## Wall time\n\nEvery run this report reads, once (under the spec whose runs it is, else the first spec "
            "that draws it), by spec and build: the seconds its processes ran for the work it kept (its eval.csv's last "
            "`wall_s`: a resumed run's clock goes on from its last kept evaluation), and when it was made (run.json's "
            "first start and last end, UTC). Runs made side by side share the machine, so their summed run time exceeds "
            "the time the machine took.\n\n"
            "| spec | build | runs | run time | a run | first start | last end |\n|---|---|---|---|---|---|---|\n")
    for name, rev, ts in rows + [("**all specs**", rev, ts) for rev, ts in by_build(everything)]:
        total, each, first, last = _wall_cells(ts)
        text += f"| {name} | {rev} | {len(ts)} | {total} | {each} | {first} | {last} |\n"
    return text


def left_out_line(left_out: list[tuple[str, str, str]]) -> str:
    """ "2 incomplete runs and 1 seed outside the spec left out" (empty when none was)."""
    inc = [w for _, k, w in left_out if k == "incomplete"]
    out = [w for _, k, w in left_out if k == "outside"]
    parts = []
    if inc:
        parts.append(f"{len(inc)} incomplete run{'s' * (len(inc) != 1)}")
    if out:
        parts.append(f"{len(out)} seed{'s' * (len(out) != 1)} outside the spec")
    if not parts:
        return ""
    return " and ".join(parts) + " left out: " + "; ".join(f"`{Path(d).parent.name}/{w}`" for d, _, w in left_out)


def _current_revision(root: Path) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else None


def verification_line(ver: Verification | None, current: str | None = None, shown: list[tuple[Path, str]] | None = None, root: Path = Path(".")) -> str:
    """ "verified at abc1234: 4 reproduced, 1 differs from step 250, 1 cannot be checked (why)",
    or "not verified". With `shown` (the run folders a figure reads, each with its run's build)
    only the verdicts on those runs count: a verification of other folders, or of the run a
    folder held before, says nothing of these."""
    if ver is None:
        return "not verified"
    rev = short_rev(ver.revision)
    verdicts = ver.runs
    if shown is not None:
        norm = lambda d: (Path(d) if Path(d).is_absolute() else root / d).resolve()  # noqa: E731
        builds = {norm(d): b for d, b in shown}
        verdicts = [r for r in ver.runs if norm(r["dir"]) in builds and (not r["build"] or r["build"] == builds[norm(r["dir"])])]
        if not verdicts:
            return f"not verified (the last verification, at {rev}, checked other runs)"
    parts = []
    if n := sum(r["status"] == "reproduced" for r in verdicts):
        parts.append(f"{n} reproduced")
    differs = [r for r in verdicts if r["status"] == "differs"]
    if differs:
        steps = sorted({r["step"] for r in differs if r["step"] is not None})
        at = f" from step {steps[0]:,.0f}" if len(steps) == 1 else f" from steps {', '.join(f'{s:,.0f}' for s in steps)}" if steps else ""
        parts.append(f"{len(differs)} differ{'s' if len(differs) == 1 else ''}{at}")
    cannot = [r for r in verdicts if r["status"] == "cannot be checked"]
    if cannot:
        whys = list(dict.fromkeys(r["why"] for r in cannot if r["why"]))
        parts.append(f"{len(cannot)} cannot be checked" + (f" ({'; '.join(whys)})" if whys else ""))
    k = f", first {ver.k} evaluations of each run" if ver.k else ""
    line = f"verified at {rev}{k}: " + (", ".join(parts) if parts else "no runs")
    if shown is not None and len(verdicts) < len(shown):
        line += f"; {len(shown) - len(verdicts)} of the {len(shown)} runs shown not verified"
    if current and not current.startswith(ver.revision.removesuffix("-dirty")[:7]):
        line += f" (the current revision is {current[:7]}: not verified at it)"
    return line


def figure_section(s: Spec, root: Path, profile: str, figure: str, current: str | None) -> str:
    text = f"\n### {s.title}\n\n"
    if s.params.get("note"):
        text += f"{profile}: {s.params['note']}; runs in `{s.out}` (spec `{s.path.as_posix()}`).\n\n"
    extra_left: list[tuple[str, str, str]] = []
    extras = extra_runs(s, root, left_out=extra_left)
    shown = list(s.variants) + extras
    ours = {id(v) for v in s.variants}
    w = common_window([v for v in shown if v.compared], s.final_from)
    if shown:
        iqm = iqm_with_ci({str(i): v.final(w.steps) for i, v in enumerate(shown) if v.compared}) if w else {}
        text += "| variant | seeds | left out | last step | final IQM [95% CI] | best mean eval |\n|---|---|---|---|---|---|\n"
        for i, v in enumerate(shown):
            key = str(i)
            label = v.label if id(v) in ours else f"{v.label} (other runs)"
            lo = Counter(k for _, k, _ in v.left_out)
            left = ", ".join(f"{n} {'incomplete' if k == 'incomplete' else 'outside the spec'}" for k, n in sorted(lo.items())) or "—"
            final = _ci(iqm[key]) if key in iqm else ("— (context, not compared)" if not v.compared else "—")
            text += f"| {label} | {fmt_seeds(v.seeds)} | {left} | {v.steps[-1]:,.0f} | {final} | {v.mean().max():.1f} |\n"
        text += f"\nFinal window: {w.describe()}.\n\n"
    else:
        text += "No runs yet.\n\n"
    left = left_out_line(s.left_out + extra_left)
    if left:
        text += f"{left[0].upper()}{left[1:]}.\n\n"
    if s.excluded:
        text += f"Left out: {len(s.excluded)} run folders that hold a run other than this spec's (`told sweep {s.path.as_posix()} --status`):\n\n"
        text += "".join(f"- {why}\n" for _, why in s.excluded) + "\n"
    text += builds_line(s.variants, extras) + "\n\n"
    if wall := wall_line(s.variants):
        text += wall + "\n\n"
    try:
        ver = read_verification(verify_path(s, root))
        text += f"Verification (`told sweep --verify`): {verification_line(ver, current, [(d, b) for v in s.variants for d, b in zip(v.run_dirs, v.revisions)], root)}.\n\n"
    except ValueError as e:
        text += f"Verification: cannot read it ({e}).\n\n"
    if s.tuning_seeds is None:
        text += "Tuning seeds: the spec does not say (no `[tuning]`).\n\n"
    else:
        what = f" What was tuned: {s.tuning_what}" if s.tuning_what else ""
        text += f"Tuning seeds: {fmt_seeds(s.tuning_seeds) if s.tuning_seeds else 'none'}.{what}\n\n"
    text += f"![{s.title}]({figure})\n"
    return text


def write_report(specs: list[Spec], figures: dict[str, Path], out: Path, profile: str, root: Path = Path("."), extra: str = "") -> str:
    rel = lambda p: Path(p).resolve().relative_to(out.parent.resolve()).as_posix() if Path(p).resolve().is_relative_to(out.parent.resolve()) else str(p)  # noqa: E731
    how = {"quick": "`scripts/run_ablations.sh --redraw` (and `--verify`, `--quick`)", "full": "`scripts/run_ablations.sh --full`"}.get(profile, f"`--profile {profile}`")
    text = REPORT_HEAD.format(how=how, profile=profile, final=FINAL_EVALS, hold=HOLD, caveat=QUICK_CAVEAT if profile == "quick" else "")
    paper = [s for s in specs if s.figure]
    beyond = [s for s in specs if not s.figure]
    for s in paper:
        for c in s.claims:
            v = check_claim(c, s, root)
            text += f"| [{s.figure}]({rel(figures[s.slug])}) | {c['claim']} ({c.get('source', '')}) | {seeds_cell(v, s)} | {v.text} | {holds_cell(v, s)} |\n"
    if beyond:
        text += "\n## Beyond the paper\n\n| runs | question | seeds | what our runs show | holds? |\n|---|---|---|---|---|\n"
        for s in beyond:
            for c in s.claims:
                v = check_claim(c, s, root)
                text += f"| [{s.name}]({rel(figures[s.slug])}) | {c['claim']} | {seeds_cell(v, s)} | {v.text} | {holds_cell(v, s)} |\n"
    text += "\n## Figures\n"
    current = _current_revision(root)
    for s in specs:
        text += figure_section(s, root, profile, rel(figures[s.slug]), current)
    text += wall_table(specs, root)
    text += extra
    out.write_text(text)
    return text
