"""scripts/bench_torch_tdmpc2.py: the PyTorch timing baseline builds TD-MPC2's architecture
(checked by the parameter counts of `told bench tdmpc2`), its update step learns, its
vmapped Q ensemble computes what the member networks compute, and its MPPI action is a
valid action. Small configurations, so the whole file runs in seconds."""

import copy
import importlib.util
import json
import math
import sys
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("bench_torch_tdmpc2", ROOT / "scripts" / "bench_torch_tdmpc2.py")
bench = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = bench
_spec.loader.exec_module(bench)


def tiny_cfg(**kw):
    """The cpu preset with a small batch and a small planner."""
    base = dict(batch_size=8, num_samples=32, num_elites=4, num_pi_trajs=4, iterations=2)
    return bench.preset_cfg("cpu", **{**base, **kw})


@pytest.mark.parametrize("preset,expected", [("1", 1_197_745), ("5", 4_932_192), ("cpu", 522_417)])
def test_parameter_counts_match_the_rust_build(preset, expected):
    model = bench.WorldModel(bench.preset_cfg(preset))
    assert model.total_params == expected
    # The count is the online model only: the detached and target Q copies add nothing.
    parts = [model._encoder, model._dynamics, model._reward, model._pi, model._Qs]
    assert sum(p.numel() for m in parts for p in m.parameters()) == expected
    assert list(model._detach_Qs.parameters()) == [] and list(model._target_Qs.parameters()) == []


def test_initialisation_zeroes_the_last_reward_and_q_weights():
    torch.manual_seed(0)
    model = bench.WorldModel(tiny_cfg())
    assert torch.count_nonzero(model._reward[-1].weight) == 0
    names = model._Qs._names
    assert torch.count_nonzero(model._Qs.params[names.index("2.weight")]) == 0
    w = model._Qs.params[names.index("0.weight")]
    assert torch.count_nonzero(w) == w.numel() and 0.015 < float(w.detach().std()) < 0.025
    assert torch.count_nonzero(model._Qs.params[names.index("0.bias")]) == 0
    # Target starts equal to the online Qs; the detached view shares their storage.
    for p, d, t in zip(model._Qs.params, model._detach_Qs.tensors(), model._target_Qs.tensors()):
        assert torch.equal(p, t) and d.data_ptr() == p.data_ptr() and t.data_ptr() != p.data_ptr()


def test_one_update_changes_the_parameters_and_returns_finite_losses():
    torch.manual_seed(0)
    agent = bench.TDMPC2(tiny_cfg())
    names = [n for n, _ in agent.model.named_parameters()]
    before = [p.detach().clone() for p in agent.model.parameters()]
    target_before = [t.clone() for t in agent.model._target_Qs.tensors()]
    gen = torch.Generator().manual_seed(1)
    info = agent.update(*bench.random_batch(agent.cfg, generator=gen))
    for key in ("consistency_loss", "reward_loss", "value_loss", "total_loss", "grad_norm", "pi_loss"):
        assert math.isfinite(float(info[key])), key
    assert float(info["total_loss"]) > 0
    still = {n for n, b, p in zip(names, before, agent.model.parameters()) if torch.equal(b, p)}
    # The zero-initialised output weights of the reward and Q heads pass no gradient back on the
    # first step, so exactly their hidden layers (4 tensors a layer, 2 layers each) stay put.
    assert still == {n for n in names if n.startswith(("_reward.0.", "_reward.1.", "_Qs.params."))
                     and not n.startswith(("_Qs.params.8", "_Qs.params.9"))}, sorted(still)
    assert len(still) == 16
    # Polyak step of the target toward the (updated) online Qs, by tau.
    tau = agent.cfg.tau
    for t0, t1, p in zip(target_before, agent.model._target_Qs.tensors(), agent.model._Qs.params):
        torch.testing.assert_close(t1, t0 + tau * (p.detach() - t0))
    assert not agent.model.training and not agent.model._target_Qs.training
    # A second update moves everything.
    agent.update(*bench.random_batch(agent.cfg, generator=gen))
    moved = [not torch.equal(b, p) for b, p in zip(before, agent.model.parameters())]
    assert all(moved), [n for n, m in zip(names, moved) if not m]


def test_q_ensemble_under_vmap_equals_looping_over_the_members():
    torch.manual_seed(0)
    members = [bench.mlp(10, [16, 16], 7, dropout=0.01) for _ in range(3)]
    for m in members:
        for p in m.parameters():  # away from the usual init, so every layer matters
            torch.nn.init.normal_(p, std=0.5)
    originals = copy.deepcopy(members)
    ens = bench.Ensemble(members).eval()
    for m in originals:
        m.eval()
    x = torch.randn(2, 5, 10)
    out = ens(x)
    assert out.shape == (3, 2, 5, 7)
    for i, m in enumerate(originals):
        torch.testing.assert_close(out[i], m(x))
    # Gradients of the vmapped ensemble land on the stacked member parameters, as looping would.
    out.square().sum().backward()
    loop = sum(m(x).square().sum() for m in originals)
    loop.backward()
    for name, p in zip(ens._names, ens.params):
        for i, m in enumerate(originals):
            torch.testing.assert_close(p.grad[i], dict(m.named_parameters())[name].grad)


def test_mppi_action_with_a_fixed_seed_is_a_valid_action():
    cfg = tiny_cfg()
    torch.manual_seed(3)
    agent = bench.TDMPC2(cfg)
    agent.update(*bench.random_batch(cfg))
    obs = torch.rand(cfg.obs_dim)
    first = []
    for _ in range(2):
        torch.manual_seed(7)
        agent._prev_mean.zero_()
        a = agent.act(obs, t0=False, eval_mode=False, mpc=True)
        assert a.shape == (cfg.action_dim,)
        assert bool(((a >= -1) & (a <= 1)).all()) and bool(torch.isfinite(a).all())
        first.append(a)
    torch.testing.assert_close(first[0], first[1])  # the seed fixes the plan
    # The warm start keeps the plan's mean for the next call.
    assert agent._prev_mean.shape == (cfg.horizon, cfg.action_dim)
    assert bool((agent._prev_mean.abs() <= 1).all())
    p = agent.act(obs, mpc=False)
    assert p.shape == (cfg.action_dim,) and bool((p.abs() <= 1).all())


def test_math_matches_its_definitions():
    cfg = bench.Cfg()
    x = torch.tensor([[-3.0], [0.0], [0.7], [50.0]])
    torch.testing.assert_close(bench.symexp(bench.symlog(x)), x)
    th = bench.two_hot(x, cfg)
    assert th.shape == (4, cfg.num_bins)
    torch.testing.assert_close(th.sum(-1), torch.ones(4))
    # Decoding a two-hot (as log-probabilities) returns the clamped value.
    decoded = bench.two_hot_inv(torch.log(th + 1e-12), cfg)
    torch.testing.assert_close(decoded, x, rtol=1e-4, atol=1e-4)
    ls = bench.bounded_log_std(torch.tensor([-1e3, 0.0, 1e3]), torch.tensor(-10.0), torch.tensor(12.0))
    torch.testing.assert_close(ls, torch.tensor([-10.0, -4.0, 2.0]))


def test_cli_writes_the_report(tmp_path, monkeypatch):
    # Only the cheapest preset, shrunk further: this checks the report, not the timing.
    monkeypatch.setitem(bench.PRESETS, "cpu", {**bench.PRESETS["cpu"], "batch_size": 8, "num_samples": 32,
                                               "num_elites": 4, "num_pi_trajs": 4, "iterations": 1})
    out = tmp_path / "sub" / "r.json"
    threads = torch.get_num_threads()
    try:
        assert bench.main(["--preset", "cpu", "--updates", "1", "--actions", "1", "--out", str(out)]) == 0
    finally:
        torch.set_num_threads(threads)  # main() pins one thread; leave the process as it was
    rep = json.loads(out.read_text())
    assert rep["threads"] == 1 and rep["matmul_512_gflops"] > 0 and "not the official code" in rep["implementation"]
    (row,) = rep["results"]
    assert row["preset"] == "cpu" and row["num_params"] == 522_417
    for k in ("update_ms", "mppi_action_ms", "policy_action_ms", "update_in_matmul_units",
              "mppi_action_in_matmul_units"):
        assert row[k] > 0, k
    assert [p.name for p in out.parent.iterdir()] == ["r.json"]  # no temporary file left behind
