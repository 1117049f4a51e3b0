"""Each spec's claims checked against its runs, and the claims report (`results/README.md`).

A claim (`[[claims]]` of `benchmarks/<figure>.toml`) names a test: `reaches`, `holds`,
`similar`, `lowest`, `not_worse`, `below`, `improves`, `faster_than_reference` or `untested`;
`check_claim` says whether the runs show it and what they show. `write_report` writes the
table of every claim, then each figure with its variants' final IQMs.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .runs import Spec, read_reference
from .stats import FINAL_EVALS, HOLD, first_held, first_reach, iqm_with_ci

@dataclass
class Verdict:
    holds: str  # "holds" | "does not hold" | "inconclusive" | "not tested" | "not run"
    text: str


def _fmt(x: float | None) -> str:
    return "never" if x is None else f"{x:,.0f}"


def _ci(t: tuple[float, float, float]) -> str:
    return f"{t[0]:.1f} [{t[1]:.1f}, {t[2]:.1f}]"


def check_claim(claim: dict, spec: Spec, root: Path = Path(".")) -> Verdict:
    """Tests one claim of a spec against its runs; the sentence says what the runs show."""
    test = claim["test"]
    if test == "untested":
        return Verdict("not tested", claim.get("why", ""))
    by_name = {v.name: v for v in spec.variants}
    wanted = claim.get("variants", ["*"])
    skipped = [n for n in wanted if n in spec.skipped]
    if skipped:
        # Settings this profile does not run: the claim is checked on the others.
        note = f" ({', '.join(skipped)}: not run under --{spec.profile})"
        wanted = [n for n in wanted if n not in spec.skipped]
        also = [p for p in claim.get("also", []) if not set(p) & set(spec.skipped)]
        if test == "similar" and len(wanted) < 2 and also:
            wanted, also = also[0], also[1:]
        if not wanted or (test == "similar" and len(wanted) < 2):
            return Verdict("not run", f"its runs are not part of --{spec.profile}{note}")
        v = check_claim({**claim, "variants": wanted, "also": also}, Spec(**{**spec.__dict__, "skipped": []}), root)
        return Verdict(v.holds, v.text + note)
    vs = list(spec.variants) if wanted == ["*"] else [by_name[n] for n in wanted if n in by_name]
    if not vs or (wanted != ["*"] and len(vs) < len(wanted)):
        missing = [n for n in wanted if n not in by_name]
        return Verdict("not run", f"no runs yet for {', '.join(missing) or 'this figure'}")
    seeds = "/".join(str(v.n) for v in vs)
    last = max(v.steps[-1] for v in vs)
    span = f"({seeds} seeds, to {last:,.0f} env steps)"
    if "min_steps" in claim and last < claim["min_steps"]:
        iqm = iqm_with_ci({v.name: v.final() for v in vs})
        shown = "; ".join(f"{v.label} {_ci(iqm[v.name])}" for v in vs)
        return Verdict("inconclusive", f"our runs end at {last:,.0f} env steps, the claim is about {claim['min_steps']:,}+; final IQM so far {shown} {span}")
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
        return Verdict("holds" if ok else "does not hold", "; ".join(parts) + by + f" {span}")
    iqm = iqm_with_ci({v.name: v.final() for v in vs})
    if test == "similar":
        pairs = [wanted] + claim.get("also", [])
        parts, verdicts = [], []
        for a, b in pairs:
            if a not in by_name or b not in by_name:
                continue
            if a not in iqm or b not in iqm:
                iqm.update(iqm_with_ci({n: by_name[n].final() for n in (a, b)}))
            ia, ib = iqm[a], iqm[b]
            overlap = ia[1] <= ib[2] and ib[1] <= ia[2]
            verdicts.append(overlap)
            parts.append(f"final IQM {by_name[a].label} {_ci(ia)} vs {by_name[b].label} {_ci(ib)}: CIs {'overlap' if overlap else 'do not overlap'}")
        return Verdict("holds" if all(verdicts) else "does not hold", "; ".join(parts) + f" {span}")
    if test in ("lowest", "not_worse"):
        a, rest = vs[0], vs[1:]
        ia = iqm[a.name]
        others = {v.name: iqm[v.name] for v in rest}
        shown = f"final IQM {a.label} {_ci(ia)}; " + ", ".join(f"{v.label} {_ci(others[v.name])}" for v in rest)
        if test == "lowest":
            if all(ia[2] < o[1] for o in others.values()):
                return Verdict("holds", shown + f": the lowest, CIs apart {span}")
            if all(ia[0] <= o[0] for o in others.values()):
                return Verdict("inconclusive", shown + f": the lowest point estimate, CIs overlap {span}")
            return Verdict("does not hold", shown + f": not the lowest {span}")
        if any(ia[2] < o[1] for o in others.values()):
            return Verdict("does not hold", shown + f": worse, CIs apart {span}")
        if all(ia[0] >= o[0] for o in others.values()):
            return Verdict("holds", shown + f" {span}")
        return Verdict("inconclusive", shown + f": lower point estimate, CIs overlap {span}")
    if test == "below":
        v = vs[0]
        t = iqm[v.name]
        shown = f"final IQM {v.label} {_ci(t)}, best mean eval {v.mean().max():.1f}"
        if t[2] < thr:
            return Verdict("holds", shown + f" (below {thr:g}) {span}")
        if t[0] >= thr:
            return Verdict("does not hold", shown + f": it learns (at least {thr:g}) {span}")
        return Verdict("inconclusive", shown + f": the CI spans {thr:g} {span}")
    if test == "improves":
        v = vs[0]
        t = iqm[v.name]
        start = float(v.mean()[0])
        shown = f"first evaluation {start:.1f}, final IQM {_ci(t)}"
        if t[1] > start:
            return Verdict("holds", shown + f" {span}")
        return Verdict("does not hold" if t[2] < start else "inconclusive", shown + f" {span}")
    if test == "faster_than_reference":
        ref = next(r for r in spec.plot.get("reference", []) if r["label"] == claim["reference"])
        rs, ry = read_reference(ref, root)
        theirs = first_reach(rs, ry, thr)
        parts, ok = [], True
        for v in vs:
            ours = first_reach(v.steps, v.mean(), thr)
            ok &= ours is not None and (theirs is None or ours < theirs)
            parts.append(f"{v.label} first >= {thr:g} at {_fmt(ours)}")
        return Verdict("holds" if ok else "does not hold", "; ".join(parts) + f"; {claim['reference']} at {_fmt(theirs)} (its log ends at {rs[-1]:,.0f}) {span}")
    raise ValueError(f"{spec.path}: unknown claim test {test!r}")


# --------------------------------------------------------------------------------------------
# The report

REPORT_HEAD = """# Results

Written by `scripts/run_ablations.sh --{profile}` (`python -m told_harness.plots ... --profile {profile}`)
from the runs' files; rerunning regenerates every figure and this page. Curves: mean eval return
over seeds against environment steps, with a 95% bootstrap confidence band (over seeds); the
paper's own curves (one seed each, `reference/`) are drawn dashed beside ours. Final
performance: each seed's mean of its last {final} evaluations, aggregated as the IQM with a 95%
stratified-bootstrap CI (rliable). A claim "holds" when our runs show it by the test named in its
spec (`benchmarks/<figure>.toml`, `[[claims]]`): `reaches` (the mean curve first at or above the
threshold, by the step the claim names), `holds` (reached and held: from then on at least
{hold:.0%} of the evaluations, the last {final} or more, stay at or above it), `similar` (the final
IQMs' CIs overlap), `lowest` / `not_worse` / `below` / `improves` (by the IQM CIs); "inconclusive"
when they cannot tell (too short, CIs overlap); "not run" when the runs are missing.

{caveat}

## The paper's claims

| figure | claim (source) | what our runs show | holds? |
|---|---|---|---|
"""

QUICK_CAVEAT = """**These are `--quick` runs**: CPU-sized presets (`cpu`, `zero`), 1-5 seeds and far fewer
env steps than the paper (each figure's title and section say how many and what differs);
BipedalWalker and dog-run in particular run about a thousand steps, enough to exercise the
pipeline and nothing more, and some ablation settings are left out. A verdict here is about
these short runs, not the paper's settings: those are `scripts/run_ablations.sh --full`
(GPU-sized)."""


def write_report(specs: list[Spec], figures: dict[str, Path], out: Path, profile: str, root: Path = Path("."), extra: str = "") -> str:
    rel = lambda p: Path(p).resolve().relative_to(out.parent.resolve()).as_posix() if Path(p).resolve().is_relative_to(out.parent.resolve()) else str(p)  # noqa: E731
    text = REPORT_HEAD.format(profile=profile, final=FINAL_EVALS, hold=HOLD, caveat=QUICK_CAVEAT if profile == "quick" else "")
    paper = [s for s in specs if s.figure]
    beyond = [s for s in specs if not s.figure]
    for s in paper:
        for c in s.claims:
            v = check_claim(c, s, root)
            text += f"| [{s.figure}]({rel(figures[s.slug])}) | {c['claim']} ({c.get('source', '')}) | {v.text} | **{v.holds}** |\n"
    if beyond:
        text += "\n## Beyond the paper\n\n| runs | question | what our runs show | holds? |\n|---|---|---|---|\n"
        for s in beyond:
            for c in s.claims:
                v = check_claim(c, s, root)
                text += f"| [{s.name}]({rel(figures[s.slug])}) | {c['claim']} | {v.text} | **{v.holds}** |\n"
    text += "\n## Figures\n"
    for s in specs:
        text += f"\n### {s.title}\n\n"
        if s.params.get("note"):
            text += f"{profile}: {s.params['note']}; runs in `{s.out}` (spec `{s.path.as_posix()}`).\n\n"
        if s.variants:
            iqm = iqm_with_ci({v.name: v.final() for v in s.variants})
            text += "| variant | seeds (complete) | last step | final IQM [95% CI] | best mean eval |\n|---|---|---|---|---|\n"
            for v in s.variants:
                text += f"| {v.label} | {v.n} ({v.complete}) | {v.steps[-1]:,.0f} | {_ci(iqm[v.name])} | {v.mean().max():.1f} |\n"
            text += "\n"
        else:
            text += "No runs yet.\n\n"
        if s.excluded:
            text += f"Left out: {len(s.excluded)} run folders that hold a run other than this spec's (`told sweep {s.path.as_posix()} --status`):\n\n"
            text += "".join(f"- {why}\n" for _, why in s.excluded) + "\n"
        text += f"![{s.title}]({rel(figures[s.slug])})\n"
    text += extra
    out.write_text(text)
    return text

