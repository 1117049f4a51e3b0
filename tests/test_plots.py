"""told_harness (runs, stats, claims, plots) on small synthetic run folders: the statistics, the
claim verdicts, the figures and the report; the variants of a spec are `told sweep --status`'s."""

from __future__ import annotations

import json
import shutil
import stat
import textwrap
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as scipy_stats

from told_harness import claims, plots, runs
from told_harness import stats as hstats

TOLD = shutil.which("told")
needs_told = pytest.mark.skipif(TOLD is None, reason="the spec's variants come from told sweep --status: needs the told binary on PATH (eval \"$(scripts/bootstrap.sh --env)\")")


def write_run(d: Path, seed: int, steps: list[int], returns: list[float], status: str = "complete") -> None:
    d.mkdir(parents=True, exist_ok=True)
    (d / "run.json").write_text(json.dumps({"seed": seed, "status": status, "config": {"seed": seed}}))
    rows = ["step,reward,seed,reward_std,reward_min,reward_max,episodes,wall_s"]
    rows += [f"{s},{r},{seed},0,{r},{r},5,{i}" for i, (s, r) in enumerate(zip(steps, returns))]
    (d / "eval.csv").write_text("\n".join(rows) + "\n")


STEPS = [0, 250, 500, 750, 1000]
#: variant -> per-seed curves. "fast" reaches 195 at 250 on every seed and holds it; "slow"
#: reaches 195 only at the last evaluation; "flat" never learns.
CURVES = {
    "fast": [[10, 200, 200, 200, 200], [12, 196, 200, 198, 200], [9, 200, 199, 200, 200]],
    "slow": [[10, 20, 40, 80, 195], [11, 22, 41, 90, 196], [9, 18, 39, 70, 199]],
    "flat": [[10, 11, 9, 10, 12], [9, 10, 12, 11, 10], [11, 9, 10, 10, 11]],
}

SPEC = """
name = "demo"
figure = "7"
title = "Demo: three settings"

[run]
algos = ["told-zero"]
tasks = ["CartPole-v0"]
preset = "paper"
seeds = [0, 1, 2, 3, 4]
steps = 10_000

[quick]
seeds = [0, 1, 2]
steps = 1000
out = "{out}"
note = "3 seeds, 1k env steps"

[[settings]]
name = "fast"
label = "fast learner"
[[settings]]
name = "slow"
[[settings]]
name = "flat"
[[settings]]
name = "never_run"
[[settings]]
name = "big"
quick = false

[plot]
[[plot.reference]]
label = "paper, demo"
file = "ref.csv"
[[plot.runs]]
label = "other harness"
dir = "other/sez"

[[claims]]
claim = "fast reaches 195 by 300"
test = "reaches"
variants = ["fast"]
threshold = 195
by = 300
[[claims]]
claim = "slow reaches 195 by 300"
test = "reaches"
variants = ["slow"]
threshold = 195
by = 300
[[claims]]
claim = "fast holds 195"
test = "holds"
variants = ["fast"]
threshold = 195
[[claims]]
claim = "slow holds 195"
test = "holds"
variants = ["slow"]
threshold = 195
[[claims]]
claim = "flat is the lowest"
test = "lowest"
variants = ["flat", "fast", "slow"]
[[claims]]
claim = "fast and slow end alike"
test = "similar"
variants = ["fast", "slow"]
margin = 20
[[claims]]
claim = "flat stays below 100"
test = "below"
variants = ["flat"]
threshold = 100
[[claims]]
claim = "fast improves"
test = "improves"
variants = ["fast"]
[[claims]]
claim = "fast is faster than the paper"
test = "faster_than_reference"
variants = ["fast"]
reference = "paper, demo"
threshold = 195
[[claims]]
claim = "needs runs we do not have"
test = "reaches"
variants = ["never_run"]
threshold = 1
[[claims]]
claim = "flat is lower than fast and big"
test = "lowest"
variants = ["flat", "fast", "big"]
[[claims]]
claim = "big and fast end alike, and so do fast and slow"
test = "similar"
variants = ["big", "fast"]
also = [["fast", "slow"]]
margin = 20
[[claims]]
claim = "big reaches 1"
test = "reaches"
variants = ["big"]
threshold = 1
[[claims]]
claim = "not measurable here"
test = "untested"
why = "needs other runs"
"""


@pytest.fixture()
def demo(tmp_path: Path):
    if TOLD is None:
        pytest.skip("the spec's variants come from told sweep --status: needs the told binary on PATH")
    out = tmp_path / "runs"
    for name, curves in CURVES.items():
        for seed, ys in enumerate(curves):
            write_run(out / name / f"seed_{seed}", seed, STEPS, ys)
    # The paper's reference curve reaches 195 only at step 800.
    (tmp_path / "ref.csv").write_text("Step,Return\n0,10\n400,100\n800,200\n1200,30\n")
    for seed in (0, 1):
        write_run(tmp_path / "other" / "sez" / f"seed_{seed}", seed, STEPS, [10, 20, 30, 40, 50])
    spec_path = tmp_path / "demo.toml"
    spec_path.write_text(SPEC.format(out=out.as_posix()))
    # The folders' run.json are not told train's: told sweep --status says they hold other runs.
    spec = runs.load_runs(runs.load_spec(spec_path, "quick"), read_different=True)
    return tmp_path, spec


def test_loading_follows_the_sweep_layout(demo):
    _, spec = demo
    names = [v.name for v in spec.variants]
    assert names == ["fast", "slow", "flat"], "never_run has no folder"
    fast = spec.variants[0]
    assert fast.label == "fast learner" and fast.n == 3 and fast.complete == 3
    np.testing.assert_array_equal(fast.steps, STEPS)
    np.testing.assert_allclose(fast.mean(), np.mean(CURVES["fast"], axis=0))
    np.testing.assert_allclose(fast.final(), np.mean(np.array(CURVES["fast"])[:, -hstats.FINAL_EVALS:], axis=1))


def test_folders_holding_other_runs_are_left_out(demo):
    _, spec = demo
    bad = spec.out / "fast" / "seed_1"
    status = runs.sweep_status(spec)
    for s in status:
        if s["state"] == "different":
            s.update(state="complete", why="")
        if Path(s["dir"]) == bad:
            s.update(state="different", why="seed_1 holds a different run (td_steps)")
    spec = runs.load_runs(spec, status)
    fast = spec.variants[0]
    assert fast.seeds == [0, 2]
    np.testing.assert_allclose(fast.mean(), np.mean(np.array(CURVES["fast"])[[0, 2]], axis=0))
    assert spec.variants[1].n == 3
    assert spec.excluded == [(str(bad), "seed_1 holds a different run (td_steps)")]
    assert runs.load_runs(spec, status, read_different=True).variants[0].seeds == [0, 1, 2]


def test_the_variants_and_their_labels_are_told_sweeps(demo):
    _, spec = demo
    status = runs.sweep_status(spec)
    assert [(s["variant"], s["variant_label"], s["seed"], s["state"]) for s in status if s["seed"] == 0] == [
        ("fast", "fast learner", 0, "different"), ("slow", "slow", 0, "different"), ("flat", "flat", 0, "different"),
        ("never_run", "never_run", 0, "start"), ("big", "big", 0, "skipped"),
    ]
    assert "algo is null, the spec says \"told-zero\"" in status[0]["why"]
    assert runs.load_runs(spec, status).variants == [], "every folder holds another run"
    assert {Path(s["dir"]).parent for s in status} == {spec.out / n for n in ("fast", "slow", "flat", "never_run", "big")}
    assert spec.skipped == ["big"]


def test_without_told_the_plots_say_how_to_get_it(demo, monkeypatch, capsys):
    _, spec = demo
    monkeypatch.setenv("PATH", "")
    with pytest.raises(runs.ToldNotFound, match=r"cargo build --release -p told-cli"):
        runs.sweep_status(spec)
    assert plots.main([str(spec.path), "--profile", "quick", "--figures", str(spec.path.parent / "figs")]) == 2
    err = capsys.readouterr().err
    assert "no `told` on PATH" in err and "scripts/bootstrap.sh" in err


def test_a_told_too_old_to_name_the_variants_is_refused(demo, tmp_path):
    _, spec = demo
    old = tmp_path / "old_told"
    old.write_text('#!/bin/sh\necho \'{"label": "demo/fast/seed_0", "dir": "runs/fast/seed_0", "state": "start", "why": ""}\'\n')
    old.chmod(old.stat().st_mode | stat.S_IEXEC)
    with pytest.raises(RuntimeError, match="does not name spec, variant, variant_label, seed.*rebuild it"):
        runs.sweep_status(spec, told=str(old))


def test_curves_are_cut_to_the_steps_every_seed_has(tmp_path):
    write_run(tmp_path / "v" / "seed_0", 0, [0, 500, 1000], [1, 2, 3])
    write_run(tmp_path / "v" / "seed_1", 1, [0, 500], [5, 6], status="running")
    write_run(tmp_path / "v" / "seed_2", 2, [0, 500], [7, 8])
    v = runs.load_variant(tmp_path / "v")
    np.testing.assert_array_equal(v.steps, [0, 500])
    np.testing.assert_allclose(v.mean(), [4, 5])
    assert (v.seeds, v.complete) == ([0, 2], 2), "the running seed_1 is left out"
    assert [k for _, k, _ in v.left_out] == ["incomplete"]
    v = runs.load_variant(tmp_path / "v", complete_only=False)
    assert (v.seeds, v.complete) == ([0, 1, 2], 2)


def test_evaluations_that_follow_collects_are_placed_on_the_eval_grid(tmp_path):
    # Two LightZero-style runs (evaluations after the collect that passed each multiple of 500,
    # at the step it reached; the second run's long collect steps over 1,000 and 1,500): on the
    # raw steps the two have only step 0 in common.
    # The final evaluation, after the collect that passed max_env_step (2,000), is read at 2,000.
    for seed, steps, rets in [(100, [0, 539, 1063, 1585, 2012], [10, 20, 30, 40, 50]),
                              (101, [0, 512, 1704, 2600], [1, 2, 3, 4])]:
        write_run(tmp_path / "v" / f"seed_{seed}", seed, steps, rets)
        head = json.loads((tmp_path / "v" / f"seed_{seed}" / "run.json").read_text())
        head["protocol"] = {"eval_every": 500, "max_env_step": 2000}
        (tmp_path / "v" / f"seed_{seed}" / "run.json").write_text(json.dumps(head))
    v = runs.load_variant(tmp_path / "v")
    np.testing.assert_array_equal(v.steps, [0, 500, 1000, 1500, 2000])
    # each labelled by the multiple it crossed; 1,000, stepped over by seed 101, carries 512's
    np.testing.assert_array_equal(v.returns, [[10, 20, 30, 40, 50], [1, 2, 2, 3, 4]])
    # told's runs (no protocol block) are read as they are
    write_run(tmp_path / "w" / "seed_0", 0, [0, 500, 1000], [1, 2, 3])
    w = runs.load_variant(tmp_path / "w")
    assert w.steps.tolist() == [0, 500, 1000]
    assert runs.on_grid({0.0: 1.0, 250.0: 2.0}, 250) == {0.0: 1.0, 250.0: 2.0}
    assert max(runs.on_grid({0.0: 1.0, 512.0: 2.0, 2600.0: 4.0}, 500, 2000)) == 2000, "the final evaluation is read at max_env_step"


def test_update_counts_are_read_where_the_files_have_them(tmp_path):
    # a run with eval.csv's updates column, one with it empty, and one written before it
    for seed, updates in [(0, ["0", "125", "250"]), (1, ["0", "", "250"])]:
        d = tmp_path / "v" / f"seed_{seed}"
        write_run(d, seed, [0, 500, 1000], [1, 2, 3])
        lines = (d / "eval.csv").read_text().splitlines()
        lines = [lines[0] + ",updates"] + [f"{line},{u}" for line, u in zip(lines[1:], updates)]
        (d / "eval.csv").write_text("\n".join(lines) + "\n")
    v = runs.load_variant(tmp_path / "v")
    np.testing.assert_array_equal(v.updates[0], [0, 125, 250])
    assert np.isnan(v.updates[1, 1]) and v.updates[1, 2] == 250
    write_run(tmp_path / "w" / "seed_0", 0, [0, 500], [1, 2])
    assert runs.load_variant(tmp_path / "w").updates is None
    # LightZero-style evaluations off the grid: the counts are placed as the returns are
    d = tmp_path / "lz" / "seed_0"
    write_run(d, 0, [0, 539, 1063], [1, 2, 3])
    lines = (d / "eval.csv").read_text().splitlines()
    (d / "eval.csv").write_text("\n".join([lines[0] + ",updates"] + [f"{x},{u}" for x, u in zip(lines[1:], [0, 135, 266])]) + "\n")
    head = json.loads((d / "run.json").read_text())
    head["protocol"] = {"eval_every": 500, "max_env_step": 1000}
    (d / "run.json").write_text(json.dumps(head))
    lz = runs.load_variant(tmp_path / "lz")
    assert lz.steps.tolist() == [0, 500, 1000] and lz.updates.tolist() == [[0, 135, 266]]


def test_bootstrap_band_brackets_the_mean_and_shrinks_with_agreement():
    rng = np.random.default_rng(0)
    spread = np.array([[0.0, 0.0], [10.0, 1.0], [20.0, 2.0], [30.0, 3.0]])
    lo, hi = hstats.bootstrap_band(spread, rng)
    mean = spread.mean(axis=0)
    assert np.all(lo <= mean) and np.all(mean <= hi)
    assert np.all(lo >= spread.min(axis=0)) and np.all(hi <= spread.max(axis=0))
    assert (hi - lo)[0] > 5 * (hi - lo)[1], "ten times the spread, a much wider band"
    lo, hi = hstats.bootstrap_band(np.full((3, 2), 7.0), rng)
    np.testing.assert_allclose([lo, hi], 7.0)


def test_iqm_is_rliables_interquartile_mean_with_a_ci():
    x = np.array([1.0, 2.0, 3.0, 4.0, 100.0, -50.0, 5.0, 6.0])
    out = hstats.iqm_with_ci({"a": x, "b": np.full(4, 3.0)}, reps=500)
    m, lo, hi = out["a"]
    assert m == pytest.approx(scipy_stats.trim_mean(x, 0.25))
    assert lo <= m <= hi and hi - lo > 0
    assert out["b"] == pytest.approx((3.0, 3.0, 3.0))


def test_a_variants_iqm_ci_does_not_depend_on_the_others_in_the_call():
    a = np.array([1.0, 2.0, 3.0, 4.0, 100.0, -50.0, 5.0, 6.0])
    b = np.array([10.0, 0.0, 7.0, 3.0, 8.0])
    alone = hstats.iqm_with_ci({"a": a}, reps=300)["a"]
    np.random.rand(7)  # draws in between change nothing
    assert hstats.iqm_with_ci({"b": b, "a": a}, reps=300)["a"] == alone
    assert hstats.iqm_with_ci({"a": a, "b": b, "c": a + 1}, reps=300)["a"] == alone


def test_first_reach_and_first_held():
    s = np.array([0, 1, 2, 3, 4, 5])
    assert hstats.first_reach(s, np.array([0, 5, 1, 6, 6, 6]), 5) == 1
    assert hstats.first_reach(s, np.zeros(6), 5) is None
    assert hstats.first_held(s, np.array([0, 5, 1, 6, 6, 6]), 5) == 3, "4 of 5 from step 1 on is too few"
    assert hstats.first_held(s, np.array([0, 5, 1, 6, 6, 6]), 5, hold=0.8) == 1
    s8 = np.arange(8)
    assert hstats.first_held(s8, np.array([0, 5, 1, 1, 6, 6, 6, 6]), 5) == 4, "5 of 7 is too few"
    assert hstats.first_held(s, np.array([0, 6, 6, 6, 6, 0]), 5) is None, "the last evaluation fell"
    assert hstats.first_held(s, np.array([0, 0, 0, 0, 6, 6]), 5) is None, "two evaluations show no holding"
    assert hstats.first_held(s, np.array([0, 0, 0, 0, 6, 6]), 5, min_evals=2) == 4


def test_claim_verdicts(demo):
    root, spec = demo
    verdicts = {c["claim"]: claims.check_claim(c, spec, root) for c in spec.claims}
    holds = {k: v.holds for k, v in verdicts.items()}
    assert holds == {
        "fast reaches 195 by 300": "holds",
        "slow reaches 195 by 300": "does not hold",
        "fast holds 195": "holds",
        "slow holds 195": "does not hold",
        "flat is the lowest": "holds",
        "fast and slow end alike": "does not hold",
        "flat stays below 100": "holds",
        "fast improves": "holds",
        "fast is faster than the paper": "holds",
        "needs runs we do not have": "not run",
        "flat is lower than fast and big": "holds",
        "big and fast end alike, and so do fast and slow": "does not hold",
        "big reaches 1": "not run",
        "not measurable here": "not tested",
    }
    assert spec.skipped == ["big"]
    for claim in ("flat is lower than fast and big", "big and fast end alike, and so do fast and slow", "big reaches 1"):
        assert "(big: not run under --quick)" in verdicts[claim].text, verdicts[claim].text
    assert "fast learner" in verdicts["big and fast end alike, and so do fast and slow"].text
    assert "at 250" in verdicts["fast reaches 195 by 300"].text
    assert "at 1,000" in verdicts["slow reaches 195 by 300"].text
    assert "paper, demo at 800" in verdicts["fast is faster than the paper"].text
    assert "never_run" in verdicts["needs runs we do not have"].text


def test_similar_and_min_steps(demo):
    root, spec = demo
    same = claims.check_claim({"claim": "x", "test": "similar", "variants": ["fast", "fast"], "margin": 5}, spec, root)
    assert same.holds == "holds" and "difference 0.0 [" in same.text and "inside ±5" in same.text
    short = claims.check_claim({"claim": "x", "test": "similar", "variants": ["fast", "slow"], "margin": 5, "min_steps": 40_000}, spec, root)
    assert short.holds == "inconclusive" and "40,000" in short.text
    with pytest.raises(ValueError, match="unknown claim test 'nope'"):
        claims.check_claim({"claim": "x", "test": "nope", "variants": ["fast"]}, spec, root)


def test_extra_runs_and_figure(demo):
    root, spec = demo
    extra = runs.extra_runs(spec, root)
    assert [(v.label, v.n) for v in extra] == [("other harness", 2)]
    png = plots.plot_spec(spec, root / "figs" / "fig7.png", root)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 20_000
    # against updates: the demo's runs were written before the column, and the note says so
    lay = plots.draw_updates(spec, root)
    note = lay.ax.get_title(loc="left").replace("\n", " ")
    assert "no update count in the runs of: ours: fast learner" in note and not lay.ax.get_lines(), note
    assert lay.save(root / "figs" / "fig7_updates.png").stat().st_size > 10_000
    # a variant with counts is drawn at its seeds' mean count, the others are named
    fast = spec.variants[0]
    fast.updates = np.array([[0, 60, 125, 190, 250], [0, 64, 125, 186, 250], [0, 62, 125, 188, 250]], dtype=float)
    lay = plots.draw_updates(spec, root)
    (line,) = lay.ax.get_lines()
    np.testing.assert_allclose(line.get_xdata(), [0, 62, 125, 188, 250])
    np.testing.assert_allclose(line.get_ydata(), fast.returns.mean(axis=0))
    assert "ours: fast learner" not in lay.ax.get_title(loc="left").replace("\n", " ")


def test_main_writes_every_figure_and_the_report(demo, monkeypatch):
    root, spec = demo
    other = root / "beyond.toml"
    other.write_text(textwrap.dedent(f"""
        name = "beyond_demo"
        [run]
        algos = ["told-zero"]
        tasks = ["Acrobot-v1"]
        seeds = [0]
        steps = 10
        out = "{(root / 'none').as_posix()}"
        [[claims]]
        claim = "learns Acrobot"
        test = "reaches"
        variants = ["*"]
        threshold = -100
        """))
    monkeypatch.chdir(root)
    (root / "extra.md").write_text("\n## Wall time\n\n42 minutes\n")
    assert plots.main([str(spec.path), str(other), "--profile", "quick", "--figures", "figs", "--report", "README.md", "--append", "extra.md", "--no-status"]) == 0
    assert (root / "figs" / "fig7.png").stat().st_size > 20_000
    assert (root / "figs" / "beyond_demo.png").stat().st_size > 5_000, "a figure even without runs"
    report = (root / "README.md").read_text()
    assert "| [7](figs/fig7.png) | fast reaches 195 by 300 () |" in report
    assert "**does not hold**" in report and "**not run**" in report
    assert "| [beyond_demo](figs/beyond_demo.png) | learns Acrobot |" in report
    assert "| fast learner | 0-2 | — | 1,000 |" in report
    assert report.rstrip().endswith("42 minutes")


def test_a_collector_log_reference_is_cut_at_its_max_step():
    root = Path(__file__).resolve().parents[1]
    ref = {"file": "reference/told_zero_paper/sez_pendulum_collector_log.txt", "format": "lightzero_collector_log"}
    s_all, _ = runs.read_reference(ref, root)
    s_cut, y_cut = runs.read_reference({**ref, "max_step": 20_000}, root)
    assert s_all.max() > 100_000 and 0 < len(s_cut) < len(s_all) and len(y_cut) == len(s_cut)
    assert s_cut.max() <= 20_000
