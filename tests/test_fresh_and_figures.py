"""The fresh reproduction against the committed runs' band (told_harness.fresh), and the figures'
layout (told_harness.plots): the random-policy baseline drawn, every text inside the figure,
the final-return panel beside the curves; on synthetic run folders."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from told_harness import fresh, plots, runs

TOLD = shutil.which("told")
needs_told = pytest.mark.skipif(TOLD is None, reason="the spec's variants come from told sweep --status: needs the told binary on PATH (eval \"$(scripts/bootstrap.sh --env)\")")


def write_run(d: Path, seed: int, steps: list[int], returns: list[float], status: str = "complete", rev: str = "abc1234def5678") -> None:
    d.mkdir(parents=True, exist_ok=True)
    (d / "run.json").write_text(json.dumps({"seed": seed, "status": status, "git_revision": rev, "config": {"seed": seed}}))
    rows = ["step,reward,seed,reward_std,reward_min,reward_max,episodes,wall_s"]
    rows += [f"{s},{r},{seed},0,{r},{r},5,{i}" for i, (s, r) in enumerate(zip(steps, returns))]
    (d / "eval.csv").write_text("\n".join(rows) + "\n")


def spec_of(tmp: Path, name: str, profile: str, variants: dict[str, dict[int, tuple[list[int], list[float]]]], *, title: str = "Demo", note: str = "", tasks=("CartPole-v0",), labels: dict[str, str] | None = None, rev: str = "abc1234def5678") -> runs.Spec:
    """A spec whose variants are the run folders written here (no `told` needed)."""
    out = tmp / profile / name
    spec = runs.Spec(tmp / f"{name}.toml", name, "9", title, {"tasks": list(tasks), "note": note, "out": out.as_posix()}, [], {}, [], profile)
    for vname, seeds in variants.items():
        for seed, (steps, ys) in seeds.items():
            write_run(out / vname / f"seed_{seed}", seed, steps, ys, rev=rev)
        spec.variants.append(runs.load_variant(out / vname, vname, (labels or {}).get(vname, vname)))
    return spec


STEPS = [0, 500, 1000, 1500, 2000, 2500, 3000]
#: Three committed seeds: the band is their min-max at each step.
COMMITTED = {
    0: (STEPS, [10, 50, 100, 150, 180, 190, 195]),
    1: (STEPS, [12, 70, 130, 170, 190, 198, 200]),
    2: (STEPS, [9, 40, 90, 140, 170, 185, 190]),
}
FRESH_STEPS = STEPS[:5]  # the fresh runs are shorter: 0-2,000


def committed_spec(tmp: Path, **kw) -> runs.Spec:
    return spec_of(tmp, "demo", "quick", {"v": COMMITTED}, **kw)


def fresh_spec(tmp: Path, steps: list[int], ys: list[float], **kw) -> runs.Spec:
    return spec_of(tmp, "demo", "fresh", {"v": {100: (steps, ys)}}, rev="fff0000aaa1111-dirty", **kw)


# --------------------------------------------------------------------------------------------
# The band verdict


def test_a_fresh_curve_inside_the_band_is_within(tmp_path):
    rows = fresh.compare(fresh_spec(tmp_path, FRESH_STEPS, [11, 55, 110, 160, 185]), committed_spec(tmp_path))
    assert len(rows) == 1
    r = rows[0]
    assert r.verdict == "within", r.why
    assert (r.shared_steps, r.inside, r.fraction, r.last_shared) == (5, 5, 1.0, 2000)
    # the window: the last 3 shared evaluations (1,000-2,000)
    assert r.fresh_window == pytest.approx(np.mean([110, 160, 185]))
    assert r.committed_window == pytest.approx((np.mean([90, 140, 170]), np.mean([130, 170, 190])))
    assert (r.committed_seeds, r.fresh_seeds) == ([0, 1, 2], [100])
    assert (r.committed_builds, r.fresh_builds) == ("abc1234", "fff0000-dirty")


def test_a_fresh_curve_above_or_below_the_band_is_outside(tmp_path):
    above = fresh.compare(fresh_spec(tmp_path, FRESH_STEPS, [11, 100, 180, 199, 200]), committed_spec(tmp_path))[0]
    assert above.verdict == "outside (above)", above.why
    assert above.inside == 1 and above.fraction == pytest.approx(0.2), "only step 0 is inside"
    shutil.rmtree(tmp_path / "fresh")
    below = fresh.compare(fresh_spec(tmp_path, FRESH_STEPS, [10, 20, 30, 40, 50]), committed_spec(tmp_path))[0]
    assert below.verdict == "outside (below)", below.why
    assert below.inside == 1


def test_a_window_inside_is_not_enough_when_most_steps_are_outside(tmp_path):
    # Its last-3 mean lies inside the committed range, but it is below the band at 0 and 1,000
    # and above it at 500: 2 of 5 steps inside.
    r = fresh.compare(fresh_spec(tmp_path, FRESH_STEPS, [5, 90, 60, 160, 190]), committed_spec(tmp_path))[0]
    lo, hi = r.committed_window
    assert lo <= r.fresh_window <= hi
    assert (r.inside, r.shared_steps) == (2, 5)
    assert r.verdict == "outside (below)", r.why


def test_the_last_evaluations_decide_even_when_most_steps_are_inside(tmp_path):
    # Inside the band at 0-1,500, then well below at 2,000: 4 of 5 steps inside, but the mean of
    # the last 3 shared evaluations (120) is below every committed seed's (133-163).
    r = fresh.compare(fresh_spec(tmp_path, FRESH_STEPS, [11, 55, 110, 150, 100]), committed_spec(tmp_path))[0]
    assert (r.inside, r.shared_steps) == (4, 5)
    assert r.fresh_window < r.committed_window[0]
    assert r.verdict == "outside (below)", r.why


def test_a_fresh_run_with_no_shared_steps_cannot_be_compared(tmp_path):
    r = fresh.compare(fresh_spec(tmp_path, [250, 750, 1250], [20, 80, 120]), committed_spec(tmp_path))[0]
    assert r.verdict == "no shared steps"
    assert r.shared_steps == 0 and r.fraction is None


def test_missing_fresh_or_committed_runs_are_named_not_an_error(tmp_path):
    committed = committed_spec(tmp_path)
    none = runs.Spec(tmp_path / "demo.toml", "demo", "9", "Demo", {"tasks": ["CartPole-v0"], "out": (tmp_path / "nowhere").as_posix()}, [], {}, [], "fresh")
    rows = fresh.compare(none, committed)
    assert [(r.variant, r.verdict) for r in rows] == [("v", "not run")]
    only_fresh = spec_of(tmp_path, "demo", "fresh", {"w": {0: (FRESH_STEPS, [1, 2, 3, 4, 5])}})
    rows = fresh.compare(only_fresh, committed)
    assert [(r.variant, r.verdict) for r in rows] == [("v", "not run"), ("w", "no committed runs")]
    empty = runs.Spec(tmp_path / "e.toml", "e", None, "E", {"out": "x"}, [], {}, [], "quick")
    assert [r.verdict for r in fresh.compare(none, empty)] == ["not run"]


def test_the_report_section_says_what_the_band_is_and_gives_a_row_a_variant(tmp_path):
    committed = spec_of(tmp_path, "demo", "quick", {"v": COMMITTED, "u": COMMITTED}, labels={"v": "the v setting"})
    new = spec_of(tmp_path, "demo", "fresh", {"v": {100: (FRESH_STEPS, [11, 55, 110, 160, 185])}})
    figs = {committed.slug: tmp_path / "figs" / "fig9_fresh.png"}
    text = fresh.markdown(fresh.compare(new, committed), figs, tmp_path)
    assert text.lstrip().startswith("## Fresh reproduction against the committed runs")
    assert "min-max range across the committed seeds" in text
    assert "| [9](figs/fig9_fresh.png) | the v setting | 3 (0-2) | abc1234 | 1 (100) | abc1234 | 5 (to 2,000) | 5/5 (100%) | **within** |" in text
    assert "| [9](figs/fig9_fresh.png) | u | 3 (0-2) | abc1234 | none | - | 0 | - | **not run** |" in text


def test_mixed_builds_are_named_with_their_seeds(tmp_path):
    out = tmp_path / "mix"
    write_run(out / "seed_0", 0, STEPS, COMMITTED[0][1], rev="3d78a62ce122b67ada1d627768b726bbd6a257d3")
    write_run(out / "seed_1", 1, STEPS, COMMITTED[1][1], rev="82cfe91aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa")
    write_run(out / "seed_2", 2, STEPS, COMMITTED[2][1], rev="82cfe91aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa")
    assert fresh.builds(runs.load_variant(out)) == "3d78a62 (seed 0), 82cfe91 (seeds 1, 2)"


# --------------------------------------------------------------------------------------------
# The figures


def write_random(root: Path, task: str, per_seed: list[list[float]]) -> float:
    for seed, ys in enumerate(per_seed):
        write_run(root / "results" / "quick" / "random" / task.replace(":", "_") / f"seed_{seed}", seed, [0, 1000, 2000][: len(ys)], ys)
    return float(np.mean([np.mean(ys) for ys in per_seed]))


def test_the_random_policy_baseline_is_drawn(tmp_path):
    expected = write_random(tmp_path, "dmc:dog-run", [[5.0, 6.0, 7.0], [4.0, 5.0, 6.0]])
    assert expected == pytest.approx(5.5)
    assert plots.random_baseline(["dmc:dog-run", "CartPole-v0"], tmp_path) == [("dmc:dog-run", pytest.approx(5.5), 2)]
    spec = committed_spec(tmp_path, tasks=("dmc:dog-run",))
    lay = plots.draw_spec(spec, tmp_path)
    try:
        lines = [ln for ln in lay.ax.get_lines() if ln.get_label() == "random policy"]
        assert len(lines) == 1
        assert np.allclose(lines[0].get_ydata(), expected)
        assert "random policy" in [t.get_text() for t in lay.fig.legends[0].get_texts()]
        assert any(np.allclose(ln.get_ydata(), expected) for ln in lay.bx.get_lines()), "and beside the final returns"
    finally:
        import matplotlib.pyplot as plt

        plt.close(lay.fig)
    # The fresh figure draws it too; no baseline runs, no line.
    lay = fresh.draw_fresh(fresh_spec(tmp_path, FRESH_STEPS, [11, 55, 110, 160, 185], tasks=("dmc:dog-run",)), spec, tmp_path)
    assert [np.mean(ln.get_ydata()) for ln in lay.ax.get_lines() if ln.get_label() == "random policy"] == [pytest.approx(expected)]
    lay = plots.draw_spec(committed_spec(tmp_path, tasks=("Acrobot-v1",)), tmp_path)
    assert not [ln for ln in lay.ax.get_lines() if ln.get_label().startswith("random policy")]


LONG_TITLE = "Figure 9: " + "a very long title about what this figure compares and why, " * 4
LONG_NOTE = "cpu preset (" + ", ".join(f"setting_{i}=value_{i}" for i in range(40)) + ")"
LONG_LABEL = "TOLD-ZERO (Gumbel search, value scale 0.02, discount 0.997, five-step targets, batch 256 at 0.25 updates per step)"


def drawn_texts(fig) -> list:
    """The texts the figure draws: every text artist, but of the axes' tick labels only those
    of the ticks inside the view (matplotlib keeps, and does not draw, the others)."""
    from matplotlib.text import Text

    ticks, drawn = set(), []
    for a in fig.axes:
        for axis in (a.xaxis, a.yaxis):
            for t in axis.get_major_ticks() + axis.get_minor_ticks():
                ticks |= {id(t.label1), id(t.label2)}
            drawn += [lb for t in axis._update_ticks() for lb in (t.label1, t.label2)]
    drawn += [t for t in fig.findobj(Text) if id(t) not in ticks]
    return [t for t in drawn if t.get_visible() and t.get_text().strip()]


def outside(fig) -> list[str]:
    """The texts of the figure drawn (partly) outside it."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = fig.bbox
    bad = []
    for t in drawn_texts(fig):
        e = t.get_window_extent(renderer)
        if e.x0 < box.x0 - 0.5 or e.y0 < box.y0 - 0.5 or e.x1 > box.x1 + 0.5 or e.y1 > box.y1 + 0.5:
            bad.append(f"{t.get_text()[:40]!r} at {e.bounds}")
    return bad


def overlapping(texts, renderer) -> list[tuple[str, str]]:
    boxes = [(t.get_text(), t.get_window_extent(renderer)) for t in texts if t.get_visible() and t.get_text().strip()]
    return [(a[:20], b[:20]) for i, (a, ea) in enumerate(boxes) for b, eb in boxes[i + 1:] if ea.overlaps(eb)]


def long_spec(tmp: Path, n: int = 3) -> runs.Spec:
    variants = {"a": COMMITTED, "b": COMMITTED, "c": {0: COMMITTED[0]}}
    return spec_of(tmp, "long", "quick", dict(list(variants.items())[:n]), title=LONG_TITLE, note=LONG_NOTE, labels={"a": LONG_LABEL, "b": LONG_LABEL + " but another", "c": "c"})


@pytest.mark.parametrize("n", [1, 3])
def test_long_texts_stay_inside_the_figure_and_the_panels_sit_together(tmp_path, n):
    import matplotlib.pyplot as plt

    write_random(tmp_path, "CartPole-v0", [[20.0, 22.0]])
    lay = plots.draw_spec(long_spec(tmp_path, n), tmp_path)
    fig = lay.fig
    try:
        assert outside(fig) == []
        renderer = fig.canvas.get_renderer()
        assert "\n" in fig._suptitle.get_text() and "\n" in lay.ax.get_title(loc="left"), "the title and the note are wrapped"
        assert overlapping(lay.bx.get_xticklabels(), renderer) == [], "the variant labels side by side"
        assert lay.bx.title.get_window_extent(renderer).width <= lay.bx.get_window_extent(renderer).width + 1, "the final panel's title within it"
        assert overlapping(fig.legends[0].get_texts(), renderer) == []
        # The note sits over the curve panel, within its width.
        note, panel = lay.ax._left_title.get_window_extent(renderer), lay.ax.get_window_extent(renderer)
        assert panel.x0 - 1 <= note.x0 and note.x1 <= panel.x1 + 1
        # The final-return panel right beside the curves: less than 0.4 in between.
        gap = lay.bx.get_window_extent(renderer).x0 - lay.ax.get_window_extent(renderer).x1
        assert 0 <= gap < 0.4 * fig.dpi, gap
        # The legend below the panels, not over the curves.
        assert fig.legends[0].get_window_extent(renderer).y1 <= min(a.get_tightbbox(renderer).y0 for a in (lay.ax, lay.bx)) + 1
        path = lay.save(tmp_path / "long.png")
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    finally:
        plt.close(fig)
    lay = fresh.draw_fresh(fresh_spec(tmp_path, FRESH_STEPS, [11, 55, 110, 160, 185], title=LONG_TITLE, note=LONG_NOTE, labels={"v": LONG_LABEL}), long_spec(tmp_path, n), tmp_path)
    try:
        assert outside(lay.fig) == []
        renderer = lay.fig.canvas.get_renderer()
        assert overlapping(lay.bx.get_xticklabels(), renderer) == []
        assert lay.bx.title.get_window_extent(renderer).width <= lay.bx.get_window_extent(renderer).width + 1
    finally:
        plt.close(lay.fig)


def test_the_fresh_figure_draws_the_committed_band_and_the_fresh_curve(tmp_path):
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    # Five committed seeds: their min-max range is wider than a bootstrap band of their mean.
    five = {**COMMITTED, 3: (STEPS, [30, 90, 150, 180, 195, 199, 200]), 4: (STEPS, [0, 20, 60, 100, 150, 170, 180])}
    committed = spec_of(tmp_path, "demo", "quick", {"v": five})
    lay = fresh.draw_fresh(fresh_spec(tmp_path, FRESH_STEPS, [11, 55, 110, 160, 185]), committed, tmp_path)
    try:
        band = [c for c in lay.ax.collections if isinstance(c, PolyCollection) and len(c.get_paths()[0].vertices) > 4]
        assert len(band) == 1
        verts = band[0].get_paths()[0].vertices
        c = np.array([five[s][1] for s in sorted(five)])
        for step, lo, hi in zip(STEPS, c.min(axis=0), c.max(axis=0)):
            ys = verts[verts[:, 0] == step][:, 1]
            assert (ys.min(), ys.max()) == pytest.approx((lo, hi)), f"the band at {step} is the seeds' min-max"
        labels = [ln.get_label() for ln in lay.ax.get_lines()]
        assert any(lb.startswith("committed: v (5 seeds") for lb in labels)
        fresh_line = [ln for ln in lay.ax.get_lines() if ln.get_label().startswith("fresh: v, seed 100")]
        assert len(fresh_line) == 1 and fresh_line[0].get_label().endswith("within")
        np.testing.assert_allclose(fresh_line[0].get_ydata(), [11, 55, 110, 160, 185])
        assert [t.get_text() for t in lay.bx.get_xticklabels()] == ["v: within"]
    finally:
        plt.close(lay.fig)


@needs_told
def test_main_with_fresh_reports_specs_without_fresh_runs_as_not_run(tmp_path, monkeypatch):
    out = tmp_path / "committed"
    for seed, (steps, ys) in COMMITTED.items():
        write_run(out / "fast" / f"seed_{seed}", seed, steps, ys)
    (tmp_path / "demo.toml").write_text(f"""
name = "demo"
figure = "9"
title = "Demo"
[run]
algos = ["told-zero"]
tasks = ["CartPole-v0"]
seeds = [0, 1, 2]
steps = 3000
[quick]
out = "{out.as_posix()}"
[[settings]]
name = "fast"
""")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "extra.md").write_text("\n## Wall time\n\n42 minutes\n")
    assert plots.main(["demo.toml", "--profile", "quick", "--figures", "figs", "--report", "README.md", "--append", "extra.md", "--no-status", "--fresh"]) == 0
    report = (tmp_path / "README.md").read_text()
    assert "## Fresh reproduction against the committed runs" in report
    assert "| [9](figs/fig9_fresh.png) | fast | 3 (0-2) | abc1234 | none | - | 0 | - | **not run** |" in report
    assert report.rstrip().endswith("42 minutes"), "the appended text stays last"
    assert (tmp_path / "figs" / "fig9_fresh.png").stat().st_size > 10_000
    assert (tmp_path / "figs" / "fig9.png").stat().st_size > 10_000


def test_plot_runs_keeps_its_command_line_and_uses_the_harness_curves(tmp_path, monkeypatch):
    import subprocess
    import sys

    root = Path(__file__).resolve().parent.parent
    for seed, (steps, ys) in COMMITTED.items():
        write_run(tmp_path / "runs" / "v" / f"seed_{seed}", seed, steps, ys)
    write_run(tmp_path / "runs" / "w" / "seed_0", 0, STEPS, COMMITTED[0][1])
    (tmp_path / "ref.csv").write_text("Step,Return\n0,10\n1000,100\n")
    out = subprocess.run([sys.executable, str(root / "scripts" / "plot_runs.py"), str(tmp_path / "runs"), "--out", str(tmp_path / "c.png"), "--ref", f"paper={tmp_path / 'ref.csv'}", "--title", LONG_TITLE, "--variants", "v,w"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "c.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # In process: the band is told_harness.plots' (draw_curve), the layout its Layout.
    monkeypatch.syspath_prepend(str(root / "scripts"))
    import plot_runs

    drawn = []
    monkeypatch.setattr(plot_runs, "draw_variant", lambda ax, v, label, rng=None, **kw: drawn.append((v.name, v.n)) or plots.draw_variant(ax, v, label, rng, **kw))
    saved = []
    monkeypatch.setattr(plots.Layout, "save", lambda self, p, dpi=110: saved.append(outside(self.fig)) or p)
    plot_runs.main([str(tmp_path / "runs"), "--out", str(tmp_path / "d.png"), "--title", LONG_TITLE])
    assert drawn == [("v", 3), ("w", 1)]
    assert saved == [[]], "nothing outside the figure"
