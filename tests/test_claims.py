"""The claim tests and the claims report on synthetic run folders and spec files: the
equivalence test (`similar` with a margin), `better`, `faster` against other runs, `episodes_to`,
the final window (never step 0 or the seed steps; `final_from`), comparisons at equal env steps,
runs left out (incomplete, seeds outside the spec), tuning seeds, builds and verification.
None of these need the `told` binary: the sweep's status lines are written here."""

from __future__ import annotations

import json
import textwrap
import tomllib
from pathlib import Path

import numpy as np
import pytest

from told_harness import claims, runs
from told_harness import stats as hstats

ROOT = Path(__file__).resolve().parent.parent


def write_run(d: Path, seed: int, steps, returns, status: str = "complete", seed_steps=None, revision: str = "abc1234" + "0" * 33, episodes=None, walls=None, made=None) -> None:
    """A run folder: run.json, eval.csv and (with `episodes`: [(step, return)]) train.jsonl;
    `walls`: eval.csv's `wall_s` per row (default the row's index), `made`: run.json's
    (start_time, end_time)."""
    d.mkdir(parents=True, exist_ok=True)
    head = {"seed": seed, "status": status, "git_revision": revision, "config": {"seed": seed, "agent": {"seed_steps": seed_steps}}}
    if made:
        head["start_time"], head["end_time"] = made
    (d / "run.json").write_text(json.dumps(head))
    rows = ["step,reward,seed,reward_std,reward_min,reward_max,episodes,wall_s"]
    walls = walls if walls is not None else list(range(len(steps)))
    rows += [f"{s},{r},{seed},0,{r},{r},5,{w}" for s, r, w in zip(steps, returns, walls)]
    (d / "eval.csv").write_text("\n".join(rows) + "\n")
    if episodes is not None:
        lines = []
        for i, (s, r) in enumerate(episodes):
            lines.append(json.dumps({"step": s, "episode": i, "episode_return": r, "episode_length": 10, "terminated": True}))
            lines.append(json.dumps({"step": s, "total_loss": 0.1, "updates": s}))  # a metrics line
        (d / "train.jsonl").write_text("\n".join(lines) + "\n")


def make_spec(tmp: Path, variants: dict, claims_toml: str = "", seeds=(0, 1, 2), extra_toml: str = "", name: str = "demo") -> runs.Spec:
    """A spec file `name.toml` whose variants' runs are under tmp/name; `variants`:
    {name: {seed: kwargs of write_run}}; read through `load_runs` with status lines for the
    spec's seeds (as `told sweep --status` gives them)."""
    out = tmp / name
    for v, by_seed in variants.items():
        for seed, kw in by_seed.items():
            write_run(out / v / f"seed_{seed}", seed, **kw)
    settings = "".join(f'\n[[settings]]\nname = "{v}"\n' for v in variants)
    path = tmp / f"{name}.toml"
    path.write_text(
        f'name = "{name}"\nfigure = "9"\ntitle = "Demo"\n{extra_toml}\n[run]\nalgos = ["told-zero"]\ntasks = ["CartPole-v0"]\n'
        f'seeds = {list(seeds)}\nsteps = 1000\nout = "{out.as_posix()}"\n{settings}\n{claims_toml}'
    )
    spec = runs.load_spec(path, "full")
    status = [
        {"spec": name, "variant": v, "variant_label": v, "seed": s, "dir": str(out / v / f"seed_{s}"), "state": "complete", "why": ""}
        for v in variants for s in seeds
    ]
    return runs.load_runs(spec, status)


STEPS = [0, 100, 200, 300]


def flat(values: list[float], steps=STEPS, **kw) -> dict:
    """Seeds whose every evaluation after step 0 is their value (step 0: -1000)."""
    return {seed: {"steps": steps, "returns": [-1000] + [v] * (len(steps) - 1), **kw} for seed, v in enumerate(values)}


def claim(spec: runs.Spec, **c) -> claims.Verdict:
    return claims.check_claim({"claim": "c", **c}, spec, spec.path.parent)


# --------------------------------------------------------------------------------------------
# The difference of IQMs


def test_iqm_diff_ci_resamples_each_variant_within_itself():
    a, b = np.array([10.0, 11.0, 12.0]), np.array([0.0, 1.0, 2.0, 3.0])
    d, lo, hi = hstats.iqm_diff_ci(a, b)
    library, metrics = hstats._rliable()
    assert d == pytest.approx(metrics.aggregate_iqm(a) - metrics.aggregate_iqm(b)), "IQM as rliable's"
    # Resampled within each side, every difference lies between 10 - 3 and 12 - 0 (pooling the
    # runs would mix the sides and reach below 0).
    assert 7 <= lo < d < hi <= 12
    assert (d, lo, hi) == hstats.iqm_diff_ci(a, b), "a seeded generator: the same CI every call"
    assert hstats.iqm_diff_ci(b, a) == pytest.approx((-d, -hi, -lo), abs=0.5), "the other way round: the CI mirrored (up to the draws)"
    assert hstats.iqm_diff_ci(np.full(3, 5.0), np.full(4, 2.0)) == (3.0, 3.0, 3.0)


# --------------------------------------------------------------------------------------------
# similar: an equivalence test


def test_similar_holds_only_when_the_ci_of_the_difference_lies_inside_the_margin(tmp_path):
    spec = make_spec(tmp_path, {
        "a": flat([100, 101, 102]),
        "close": flat([101, 102, 103]),
        "far": flat([150, 151, 152]),
        "spread": flat([50, 100, 160]),
    })
    ok = claim(spec, test="similar", variants=["a", "close"], margin=10)
    assert ok.holds == "holds" and "inside ±10" in ok.text, ok.text
    assert "difference -1.0 [" in ok.text
    far = claim(spec, test="similar", variants=["a", "far"], margin=10)
    assert far.holds == "does not hold" and "outside ±10" in far.text, far.text
    unsure = claim(spec, test="similar", variants=["a", "spread"], margin=10)
    assert unsure.holds == "inconclusive" and "the seeds cannot tell" in unsure.text, unsure.text
    # The same pair with a margin wide enough for its CI holds: the margin decides, not overlap.
    assert claim(spec, test="similar", variants=["a", "spread"], margin=80).holds == "holds"
    # The CIs of a and spread overlap: the old test ("the IQM CIs overlap") said "holds".
    iqm = hstats.iqm_with_ci({v.name: v.final() for v in spec.variants})
    assert iqm["a"][1] <= iqm["spread"][2] and iqm["spread"][1] <= iqm["a"][2]
    with pytest.raises(ValueError, match="names no margin"):
        claim(spec, test="similar", variants=["a", "close"])


def test_similar_with_one_seed_is_inconclusive(tmp_path):
    spec = make_spec(tmp_path, {"a": flat([100]), "b": flat([100])}, seeds=[0])
    v = claim(spec, test="similar", variants=["a", "b"], margin=10)
    assert v.holds == "inconclusive" and "one seed" in v.text


# --------------------------------------------------------------------------------------------
# better: the CI of the difference above 0


def test_better_needs_the_ci_of_the_difference_above_zero(tmp_path):
    spec = make_spec(tmp_path, {
        "top": flat([190, 195, 200]),
        "low": flat([100, 105, 110]),
        "mixed": flat([120, 185, 199]),
    })
    assert claim(spec, test="better", variants=["top", "low"]).holds == "holds"
    # A higher point estimate whose CI of the difference spans 0: not_worse says holds, better cannot tell.
    mixed = claim(spec, test="better", variants=["top", "mixed"])
    assert mixed.holds == "inconclusive" and "spans 0" in mixed.text, mixed.text
    assert claim(spec, test="not_worse", variants=["top", "mixed"]).holds == "holds"
    worse = claim(spec, test="better", variants=["low", "top"])
    assert worse.holds == "does not hold", worse.text


# --------------------------------------------------------------------------------------------
# The final window


def test_final_window_never_holds_step_0_or_the_seed_steps():
    w = hstats.final_window([0, 250, 500, 750, 1000, 1250], seed_steps=250)
    assert w.steps.tolist() == [500, 750, 1000, 1250][-hstats.FINAL_EVALS:]
    w = hstats.final_window([0, 500, 1000], seed_steps=None)
    assert w.steps.tolist() == [500, 1000], "not step 0"
    w = hstats.final_window([0, 500, 1000], seed_steps=500)
    assert w.steps.tolist() == [1000], "not the evaluation at the end of the seed steps"
    w = hstats.final_window([0, 500, 1000], seed_steps=1000)
    assert not w and "within the 1,000 seed steps" in w.why
    w = hstats.final_window([0, 500, 1000, 1500, 2000], final_from=1000)
    assert w.steps.tolist() == [1000, 1500, 2000] and "final_from, 1,000" in w.describe()
    assert not hstats.final_window([0, 500], final_from=1000)


def test_the_seed_steps_come_from_run_json_and_an_empty_window_is_inconclusive(tmp_path):
    steps = [0, 250, 500]
    spec = make_spec(tmp_path, {
        "short": {s: {"steps": steps, "returns": [10, 10, 90 + s], "seed_steps": 250} for s in range(3)},
        "seeding": {s: {"steps": steps, "returns": [10, 10, 90], "seed_steps": 500} for s in range(3)},
    })
    short = spec.variants[0]
    np.testing.assert_allclose(short.final(short.own_window().steps), [90, 91, 92])
    v = claim(spec, test="below", variants=["short"], threshold=100)
    assert v.holds == "holds" and "at 500 env steps" in v.text and "after the 250 seed steps" in v.text, v.text
    v = claim(spec, test="below", variants=["seeding"], threshold=100)
    assert v.holds == "inconclusive" and "within the 500 seed steps" in v.text, v.text


def test_final_from_sets_the_window(tmp_path):
    steps = [0, 100, 200, 300, 400]
    spec = make_spec(tmp_path, {"v": {s: {"steps": steps, "returns": [0, 50, 150, 150, 150]} for s in range(3)}}, extra_toml="[plot]\nfinal_from = 100\n")
    v = claim(spec, test="below", variants=["v"], threshold=140)
    assert v.holds == "holds" and "at 100, 200, 300 and 400 env steps" in v.text, v.text  # mean 125
    assert "final_from" in spec.window.describe()


def test_comparisons_are_cut_to_the_steps_every_compared_variant_has(tmp_path):
    long_steps = [0, 100, 200, 300, 400, 500, 600]
    spec = make_spec(tmp_path, {
        # Equal to 300, then the long runs climb far away.
        "long": {s: {"steps": long_steps, "returns": [0, 100 + s, 100 + s, 100 + s, 500, 500, 500]} for s in range(3)},
        "short": {s: {"steps": STEPS, "returns": [0, 100 + s, 100 + s, 100 + s]} for s in range(3)},
    })
    v = claim(spec, test="similar", variants=["long", "short"], margin=5)
    assert v.holds == "holds", v.text
    assert "cut to 300 env steps" in v.text and "at 100, 200 and 300 env steps" in v.text
    # The figure's window (its table, and the panel of `plots`) is cut the same way.
    assert spec.window.steps.tolist() == [100, 200, 300] and spec.window.cut
    np.testing.assert_allclose(spec.variants[0].final(), [100, 101, 102])


# --------------------------------------------------------------------------------------------
# Runs left out


def test_incomplete_runs_and_seeds_outside_the_spec_are_left_out_and_counted(tmp_path):
    spec = make_spec(tmp_path, {"v": {
        0: {"steps": STEPS, "returns": [0, 1, 2, 3]},
        1: {"steps": STEPS, "returns": [0, 9, 9, 9], "status": "running"},
        2: {"steps": STEPS, "returns": [0, 3, 4, 5]},
        7: {"steps": STEPS, "returns": [0, 50, 50, 50]},
    }})
    v = spec.variants[0]
    assert v.seeds == [0, 2]
    np.testing.assert_allclose(v.mean(), [0, 2, 3, 4])
    assert sorted(k for _, k, _ in spec.left_out) == ["incomplete", "outside"]
    assert claims.left_out_line(spec.left_out).startswith("1 incomplete run and 1 seed outside the spec left out")
    report = claims.write_report([spec], {spec.slug: tmp_path / "f.png"}, tmp_path / "README.md", "full", root=tmp_path)
    assert "| v | 0, 2 | 1 incomplete, 1 outside the spec |" in report
    assert "1 incomplete run and 1 seed outside the spec left out" in report and "seed_1: status running" in report


# --------------------------------------------------------------------------------------------
# Tuning seeds, builds, verification in the report


CLAIM = """
[[claims]]
claim = "top does better than low"
test = "better"
variants = ["top", "low"]
"""


def test_tuning_seeds_are_read_from_the_spec_and_mark_the_verdicts(tmp_path):
    variants = {"top": flat([190, 195, 200]), "low": flat([100, 105, 110])}
    tuned = make_spec(tmp_path, variants, CLAIM, extra_toml='[tuning]\nseeds = [2, 3]\nwhat = "the learning rate"\n', name="tuned")
    held = make_spec(tmp_path, variants, CLAIM, extra_toml="[tuning]\nseeds = []\nwhat = \"nothing\"\n", name="held")
    unsaid = make_spec(tmp_path, variants, CLAIM, name="unsaid")
    assert (tuned.tuning_seeds, tuned.tuning_what) == ([2, 3], "the learning rate")
    assert (held.tuning_seeds, unsaid.tuning_seeds) == ([], None)
    figs = {s.slug: tmp_path / "f.png" for s in (tuned, held, unsaid)}
    rows = {}
    for s in (tuned, held, unsaid):
        report = claims.write_report([s], figs, tmp_path / "README.md", "full", root=tmp_path)
        rows[s.name] = next(line for line in report.splitlines() if line.startswith("| [9]"))
    assert "| 0-2 (tuned on 2) |" in rows["tuned"] and rows["tuned"].endswith("| *holds, on tuning seeds (not held out)* |"), rows["tuned"]
    for name in ("held", "unsaid"):
        assert rows[name].endswith("| **holds** |") and "| 0-2 |" in rows[name], rows[name]
        assert "not held out" not in rows[name]
    with pytest.raises(ValueError, match="list of integers"):
        (tmp_path / "bad.toml").write_text('name = "bad"\n[run]\nseeds = [0]\n[tuning]\nseeds = "0-4"\n')
        runs.load_spec(tmp_path / "bad.toml", "full")


def test_the_report_lists_the_builds_and_flags_a_figure_from_several(tmp_path):
    one = make_spec(tmp_path, {"v": flat([1, 2, 3], revision="3549b98" + "1" * 33)}, name="one")
    two = make_spec(tmp_path, {
        "v": {0: {"steps": STEPS, "returns": [0, 1, 1, 1], "revision": "3549b98" + "1" * 33}, 1: {"steps": STEPS, "returns": [0, 1, 1, 1], "revision": "f4cd167" + "2" * 33 + "-dirty"}},
    }, seeds=[0, 1], name="two")
    report = claims.write_report([one, two], {one.slug: tmp_path / "a.png"} | {two.slug: tmp_path / "b.png"}, tmp_path / "README.md", "full", root=tmp_path)
    assert "Builds: 3549b98 (3 runs)." in report
    assert "Builds: **from 2 builds**: 3549b98 (1 run), f4cd167-dirty (1 run)." in report


def test_the_report_gives_each_figures_wall_time_and_counts_a_shared_run_once(tmp_path):
    made = ("2026-01-01T00:00:00Z", "2026-01-01T01:00:00Z")
    one = make_spec(tmp_path, {"v": {
        0: {"steps": STEPS, "returns": [0, 1, 1, 1], "walls": [1, 5, 9, 10], "made": made},
        1: {"steps": STEPS, "returns": [0, 1, 1, 1], "walls": [1, 5, 9, 20], "made": ("2026-01-01T00:30:00Z", "2026-01-01T02:15:00Z")},
        2: {"steps": STEPS, "returns": [0, 1, 1, 1], "walls": [1, 2, 3, 7200], "made": made},
    }}, name="one")
    # The second spec draws the first one's runs beside its own (a folder two specs share); one
    # of its own runs has no wall clock.
    rev = "f4cd167" + "2" * 33
    two = make_spec(tmp_path, {"w": {
        0: {"steps": STEPS, "returns": [0, 1, 1, 1], "walls": [0, 1, 2, 40], "revision": rev, "made": made},
        1: {"steps": STEPS, "returns": [0, 1, 1, 1], "walls": [""] * 4, "revision": rev, "made": made},
    }}, seeds=[0, 1], name="two", extra_toml='[plot]\n[[plot.runs]]\nlabel = "first"\ndir = "one/v"\n')
    # The spec that draws the shared runs comes first: they are still counted under their own.
    report = claims.write_report([two, one], {one.slug: tmp_path / "a.png"} | {two.slug: tmp_path / "b.png"}, tmp_path / "README.md", "full", root=tmp_path)
    assert "Wall time: 3 runs, 2.0 h of run time (10-7,200 s a run;" in report, "the sum of each run's last wall_s"
    assert "made from 2026-01-01 00:00 to 2026-01-01 02:15 UTC" in report, "first start to last end"
    assert "Wall time: 2 runs, 40 s (1 run without a wall clock) of run time (40 s a run;" in report, "a figure's line counts its own runs only"
    table = report[report.index("## Wall time"):]
    assert "| one | abc1234 | 3 | 2.0 h | 10-7,200 s | 2026-01-01 00:00 | 2026-01-01 02:15 |" in table
    assert "| two | f4cd167 | 2 | 40 s (1 run without a wall clock) | 40 s |" in table
    assert "| two | abc1234 |" not in table, "the shared runs are counted under their own spec only"
    assert "| **all specs** | abc1234 | 3 | 2.0 h |" in table and "| **all specs** | f4cd167 | 2 | 40 s (1 run without a wall clock) |" in table


def test_the_verification_file_is_read_and_shown(tmp_path):
    ver = {"revision": "abc1234", "k": 2, "runs": [
        *({"dir": f"results/x/v/seed_{i}", "status": "reproduced", "step": None, "why": ""} for i in range(4)),
        {"dir": "results/x/v/seed_4", "status": "differs", "step": 250, "why": "reward at step 250"},
        {"dir": "results/x/v/seed_5", "status": "cannot be checked", "step": None, "why": "LightZero's runs are not told's"},
    ]}
    path = tmp_path / "results" / "verify" / "demo.json"
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(ver))
    v = runs.read_verification(path)
    assert (v.revision, v.k, v.count("reproduced"), v.count("differs"), v.count("cannot be checked")) == ("abc1234", 2, 4, 1, 1)
    assert v.runs[4]["step"] == 250
    assert claims.verification_line(v) == "verified at abc1234, first 2 evaluations of each run: 4 reproduced, 1 differs from step 250, 1 cannot be checked (LightZero's runs are not told's)"
    assert "(the current revision is def5678: not verified at it)" in claims.verification_line(v, current="def5678" + "0" * 33)
    assert "not verified at it" not in claims.verification_line(v, current="abc1234" + "0" * 33)
    assert runs.read_verification(tmp_path / "none.json") is None and claims.verification_line(None) == "not verified"
    spec = make_spec(tmp_path, {"v": flat([1, 2, 3])})
    report = lambda: claims.write_report([spec], {spec.slug: tmp_path / "f.png"}, tmp_path / "README.md", "full", root=tmp_path)  # noqa: E731
    # The file above checked other folders than the figure's runs: it says nothing of them.
    assert "Verification (`told sweep --verify`): not verified (the last verification, at abc1234, checked other runs)." in report()
    # Only the verdicts on the figure's own runs count, and the ones left unchecked are said; a
    # verdict on the run a folder held before (another build) is not this run's.
    ver["runs"][0]["dir"], ver["runs"][4]["dir"] = "demo/v/seed_0", str(tmp_path / "demo" / "v" / "seed_1")
    ver["runs"][4]["build"] = "abc1234" + "0" * 33
    ver["runs"][1] |= {"dir": "demo/v/seed_2", "build": "f4cd167" + "0" * 33}
    path.write_text(json.dumps(ver))
    assert "verified at abc1234, first 2 evaluations of each run: 1 reproduced, 1 differs from step 250; 1 of the 3 runs shown not verified." in report()
    path.unlink()
    assert "Verification (`told sweep --verify`): not verified." in claims.write_report([spec], {spec.slug: tmp_path / "f.png"}, tmp_path / "README.md", "full", root=tmp_path)
    path.write_text(json.dumps({"revision": "abc1234", "runs": [{"dir": "x", "status": "same"}]}))
    with pytest.raises(ValueError, match=r"runs\[0\]: status must be one of"):
        runs.read_verification(path)


# --------------------------------------------------------------------------------------------
# episodes_to and faster


def test_episodes_to_counts_the_training_episodes_before_each_seeds_first_evaluation_at_the_threshold(tmp_path):
    steps = [0, 250, 500, 750, 1000]

    def run(first_good: int, n_episodes: int, **kw):
        returns = [10 if s < first_good else 200 for s in steps]
        # n_episodes finish by first_good (the last exactly at it), then more after it.
        eps = [(int(first_good * (i + 1) / n_episodes), 20.0) for i in range(n_episodes)] + [(first_good + 10 * (i + 1), 200.0) for i in range(5)]
        return {"steps": steps, "returns": returns, "episodes": eps, **kw}

    spec = make_spec(tmp_path, {
        "quick": {0: run(500, 20), 1: run(750, 25), 2: run(250, 3)},
        "slow": {0: run(500, 20), 1: run(1000, 26), 2: run(250, 3)},
    })
    c = {"test": "episodes_to", "threshold": 195, "episodes": 25, "not_tested": "the comparison with other algorithms"}
    q = claim(spec, variants=["quick"], **c)
    assert q.holds == "holds", q.text
    # with the wall time to that evaluation (write_run's wall_s is the row's index)
    assert ("seed 0: 20 (first >= 195 at 500, 2 s of wall time), seed 1: 25 (first >= 195 at 750, 3 s of wall time), "
            "seed 2: 3 (first >= 195 at 250, 1 s of wall time)") in q.text
    assert "3 of 3 seeds within 25" in q.text and "not tested: the comparison with other algorithms" in q.text
    s = claim(spec, variants=["slow"], **c)
    assert s.holds == "does not hold" and "seed 1: 26 (first >= 195 at 1,000, 4 s of wall time)" in s.text and "2 of 3 seeds within 25" in s.text
    assert claims.episodes_before(spec.out / "quick" / "seed_1", 195) == (25, 750.0)
    assert claims.episodes_before(spec.out / "quick" / "seed_1", 1000) == (None, None), "never reached"
    (spec.out / "quick" / "seed_2" / "train.jsonl").unlink()
    assert claim(spec, variants=["quick"], **c).holds == "inconclusive"


def test_faster_compares_our_runs_with_other_runs_at_equal_env_steps(tmp_path):
    long_steps = [0, 1000, 2000, 3000, 4000]
    plot = '[plot]\n[[plot.runs]]\nlabel = "theirs"\ndir = "other"\n'
    spec = make_spec(tmp_path, {
        "ours": {s: {"steps": long_steps, "returns": [-1400, -600, -180 + s, -150, -150], "seed_steps": 1000} for s in range(3)},
        "quicker": {s: {"steps": long_steps, "returns": [-1400, -190 - s, -150, -150, -150], "seed_steps": 1000} for s in range(3)},
    }, extra_toml=plot)
    for s in range(4):
        # Theirs end at 2,000, still at -1,400; later (not compared) they would pass -200.
        write_run(tmp_path / "other" / f"seed_{s}", s, [0, 1000, 2000], [-1300 - s, -1400, -1400 - s])
    write_run(tmp_path / "other" / "seed_9", 9, [0, 1000], [-100, -100], status="running")
    v = claim(spec, test="faster", variants=["ours", "runs:theirs"], threshold=-200)
    assert v.holds == "holds", v.text
    assert "to 2,000 env steps (cut to the shorter runs)" in v.text and "theirs (4 seeds) never by 2,000" in v.text
    assert "ours (3 seeds) mean first >= -200 at 2,000" in v.text and "after 2,000 env steps not compared" in v.text
    assert [(label, s, ours) for label, s, ours in v.seeds] == [("ours", [0, 1, 2], True), ("theirs", [0, 1, 2, 3], False)], "the running seed 9 is left out"
    back = claim(spec, test="faster", variants=["runs:theirs", "ours"], threshold=-200)
    assert back.holds == "does not hold", back.text
    first = claim(spec, test="faster", variants=["ours", "quicker"], threshold=-200)
    assert first.holds == "does not hold" and "quicker (3 seeds) at 1,000" in first.text, first.text
    # The figure's table compares them at 2,000, the step all of them have.
    report = claims.write_report([spec], {spec.slug: tmp_path / "f.png"}, tmp_path / "README.md", "full", root=tmp_path)
    assert "Final window: the mean of the evaluation at 2,000 env steps" in report and "cut to 2,000 env steps" in report
    assert "| theirs (other runs) | 0-3 | 1 incomplete |" in report


def test_context_runs_of_other_steps_are_drawn_but_leave_our_final_window_alone(tmp_path):
    steps = [0, 250, 500, 750, 1000]
    plot = '[plot]\n[[plot.runs]]\nlabel = "tuning seeds"\ndir = "old"\ncompare = false\n'
    spec = make_spec(tmp_path, {"ours": {s: {"steps": steps, "returns": [10, 100, 150, 190, 200]} for s in range(3)}}, extra_toml=plot)
    for s in range(2):  # evaluations every 200: no step in common with ours but 0
        write_run(tmp_path / "old" / f"seed_{s}", s, [0, 200, 400, 600, 800], [10, 50, 80, 90, 100])
    report = claims.write_report([spec], {spec.slug: tmp_path / "f.png"}, tmp_path / "README.md", "full", root=tmp_path)
    # ours keep their own window (the last 3 evaluations) and IQM; the context runs are listed, not compared
    assert "Final window: the mean of the evaluations at 500, 750 and 1,000 env steps" in report, report
    assert "| ours | 0-2 | — | 1,000 | 180.0 [180.0, 180.0] |" in report, report
    assert "| tuning seeds (other runs) | 0, 1 | — | 800 | — (context, not compared) |" in report, report
    # the same entry without compare = false shares a window with ours: none is left but step 0
    compared = make_spec(tmp_path, {"ours": {s: {"steps": steps, "returns": [10, 100, 150, 190, 200]} for s in range(3)}},
                         extra_toml=plot.replace("compare = false\n", ""))
    report = claims.write_report([compared], {compared.slug: tmp_path / "f.png"}, tmp_path / "README2.md", "full", root=tmp_path)
    assert "| ours | 0-2 | — | 1,000 | — |" in report, report


# --------------------------------------------------------------------------------------------
# The specs' own claims


KNOWN = {"reaches", "holds", "similar", "better", "lowest", "not_worse", "below", "improves", "faster", "episodes_to", "faster_than_reference", "untested"}


def test_every_claim_of_every_spec_names_a_test_that_matches_its_words():
    specs = sorted((ROOT / "benchmarks").glob("*.toml"))
    n = 0
    for path in specs:
        raw = tomllib.loads(path.read_text())
        for c in raw.get("claims", []):
            n += 1
            where = f"{path.name}: {c['claim']!r}"
            assert c["test"] in KNOWN, where
            if c["test"] == "similar":
                assert c.get("margin", 0) > 0 and f"±{c['margin']:g}" in c["claim"], f"{where}: a similar claim names its margin, in its text too"
            words = c["claim"].lower()
            if "does better" in words or "beyond" in words and "beyond the paper" not in c.get("source", ""):
                assert c["test"] == "better", f"{where}: a 'does better' claim needs CIs apart"
            if c["test"] == "faster_than_reference":
                pytest.fail(f"{where}: judged against a reference curve, not our runs")
    assert n >= 15


def test_below_does_not_hold_only_when_the_whole_ci_is_at_or_above_the_threshold(tmp_path):
    steps = [0, 250, 500, 750]
    spec = make_spec(tmp_path, {
        # One seed of five never learns: the point estimate is high, the CI reaches below 100.
        "mixed": {s: {"steps": steps, "returns": [10, 150, 190, 195] if s else [10, 10, 10, 10]} for s in range(5)},
        "learns": {s: {"steps": steps, "returns": [10, 150, 190, 195 + s]} for s in range(5)},
    }, seeds=range(5))
    v = claim(spec, test="below", variants=["mixed"], threshold=100)
    assert v.holds == "inconclusive", v.text
    v = claim(spec, test="below", variants=["learns"], threshold=100)
    assert v.holds == "does not hold", v.text
