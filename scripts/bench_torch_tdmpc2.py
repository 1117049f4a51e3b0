#!/usr/bin/env python3
"""PyTorch (CPU) timing baseline for TD-MPC2: one update step and one MPPI action.

This file is NOT the official TD-MPC2 code. It is a re-creation, written for this project
(its math and layers are the parity oracle's, tests/torch_oracle.py), that performs the
same tensor operations as nicklashansen/tdmpc2 does for a single-task agent on state
observations with torch.compile off (the model in
tdmpc2/common/{layers,world_model,math,scale,init}.py and the agent's `_update`, `update_pi`
and `_plan` in tdmpc2/tdmpc2.py), built the way that code builds them: modules
of nn.Linear / nn.LayerNorm / nn.Mish, the Q ensemble as stacked member parameters run by
torch.func.functional_call under torch.vmap, eager autograd and torch.optim.Adam. Its only
purpose is to time PyTorch against the Rust build (`told bench tdmpc2`) on the same machine,
with the same protocol, on Pendulum-sized inputs (observation 3, action 1).

What it leaves out, because it is not part of what is timed: the replay buffer (the batch is
random tensors of the right shapes), environments, logging, multi-task embeddings and
action masks, pixel encoders, CUDA graphs and torch.compile.

Two deliberate departures from the official code, neither of which changes the work done:
  * The Q members get the same initialisation as the other heads (truncated normal, std
    0.02, zero biases) before they are stacked. In the official code `self.apply(weight_init)`
    no longer reaches the stacked ensemble parameters (nicklashansen/tdmpc2 issue #72), so
    its Q hidden layers keep nn.Linear's default initialisation; the Rust port uses the
    intended one, and this file follows the Rust port.
  * The discount is a constant 0.99 instead of the episode-length heuristic.

Usage:
  python scripts/bench_torch_tdmpc2.py [--preset 1 5 cpu] [--updates N] [--actions M]
                                       [--out results/bench/tdmpc2_torch.json]
"""

import argparse
import json
import os
import sys
import tempfile
import time
from copy import deepcopy
from dataclasses import dataclass, replace
from pathlib import Path

import torch
import torch.nn as nn
import torch.nn.functional as F
from torch.func import functional_call, stack_module_state

OBS_DIM, ACTION_DIM = 3, 1


# ---------------------------------------------------------------------------------------
# Configuration: the official defaults for the fields the timed code reads.

@dataclass
class Cfg:
    obs_dim: int = OBS_DIM
    action_dim: int = ACTION_DIM
    # architecture (model size 5 unless a preset changes it)
    num_enc_layers: int = 2
    enc_dim: int = 256
    mlp_dim: int = 512
    latent_dim: int = 512
    num_q: int = 5
    dropout: float = 0.01
    simnorm_dim: int = 8
    # two-hot value/reward discretisation
    num_bins: int = 101
    vmin: float = -10.0
    vmax: float = 10.0
    # actor
    log_std_min: float = -10.0
    log_std_max: float = 2.0
    entropy_coef: float = 1e-4
    # training
    batch_size: int = 256
    horizon: int = 3
    rho: float = 0.5
    lr: float = 3e-4
    enc_lr_scale: float = 0.3
    grad_clip_norm: float = 20.0
    tau: float = 0.01
    consistency_coef: float = 20.0
    reward_coef: float = 0.1
    value_coef: float = 0.1
    discount: float = 0.99
    # planning
    iterations: int = 6
    num_samples: int = 512
    num_elites: int = 64
    num_pi_trajs: int = 24
    min_std: float = 0.05
    max_std: float = 2.0
    temperature: float = 0.5

    @property
    def bin_size(self) -> float:
        return (self.vmax - self.vmin) / (self.num_bins - 1)


PRESETS: dict[str, dict] = {
    "1": dict(enc_dim=256, mlp_dim=384, latent_dim=128, num_enc_layers=2, num_q=2),
    "5": dict(enc_dim=256, mlp_dim=512, latent_dim=512, num_enc_layers=2, num_q=5),
    "cpu": dict(enc_dim=128, mlp_dim=256, latent_dim=64, num_enc_layers=2, num_q=2, batch_size=64,
                num_samples=128, num_elites=16, num_pi_trajs=8, iterations=4),
}


def preset_cfg(name: str, **overrides) -> Cfg:
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; the presets are {', '.join(PRESETS)}")
    return replace(Cfg(), **{**PRESETS[name], **overrides})


# ---------------------------------------------------------------------------------------
# Math and layers: the official code's math.py and layers.py operations, shared with the
# parity oracle of the Rust tests (tests/torch_oracle.py), so both time and check the same
# PyTorch code.

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from torch_oracle import (  # noqa: E402
    SimNorm, gaussian_logprob, log_std as bounded_log_std, mlp, soft_ce, squash,
    symexp, symlog, two_hot, two_hot_inv,
)


def gumbel_softmax_sample(p, temperature=1.0, dim=0):
    """An index drawn with probabilities p by the Gumbel-max trick."""
    g = -torch.empty_like(p).exponential_().log()
    return ((p.log() + g) / temperature).softmax(dim).argmax(dim=dim)


# ---------------------------------------------------------------------------------------
# Initialisation and the Q ensemble (the structure of tdmpc2/common/layers.py).

def weight_init(m):
    if isinstance(m, nn.Linear):
        nn.init.trunc_normal_(m.weight, std=0.02)
        if m.bias is not None:
            nn.init.constant_(m.bias, 0)


class Ensemble(nn.Module):
    """Identical networks with their parameters stacked along a leading member axis
    (torch.func.stack_module_state), evaluated in one call by vmapping
    torch.func.functional_call over that axis, with independent dropout per member.

    The online ensemble owns the stacked tensors as nn.Parameters. `with_tensors` gives a
    second ensemble of the same structure that runs on other tensors: the detached view
    (the online storage without autograd to the Q parameters) and the target copy."""

    def __init__(self, members: list[nn.Module] | None = None):
        super().__init__()
        if members is None:
            return
        stacked, _ = stack_module_state(members)
        self._names = list(stacked)
        self.params = nn.ParameterList([nn.Parameter(stacked[k].detach()) for k in self._names])
        self._tensors = None
        # The skeleton the parameters are swapped into. It lives on the meta device and is
        # kept out of the module tree, so it is neither counted, optimised nor moved.
        self.__dict__["_skeleton"] = deepcopy(members[0]).to("meta")
        self._n = len(members)

    def with_tensors(self, tensors: list[torch.Tensor]) -> "Ensemble":
        other = Ensemble()
        other._names = self._names
        other._tensors = tensors
        other.__dict__["_skeleton"] = deepcopy(self._skeleton)
        other._n = self._n
        other.train(self.training)
        return other

    def __len__(self):
        return self._n

    def train(self, mode: bool = True):
        super().train(mode)
        self._skeleton.train(mode)
        return self

    def tensors(self) -> list[torch.Tensor]:
        return list(self.params) if self._tensors is None else self._tensors

    def _member(self, params, x):
        return functional_call(self._skeleton, params, (x,))

    def forward(self, x):
        params = dict(zip(self._names, self.tensors()))
        return torch.vmap(self._member, in_dims=(0, None), randomness="different")(params, x)


# ---------------------------------------------------------------------------------------
# World model (tdmpc2/common/world_model.py, single task).

class WorldModel(nn.Module):
    def __init__(self, cfg: Cfg):
        super().__init__()
        self.cfg = cfg
        L, A, H, bins = cfg.latent_dim, cfg.action_dim, cfg.mlp_dim, cfg.num_bins
        self._encoder = mlp(cfg.obs_dim, max(cfg.num_enc_layers - 1, 1) * [cfg.enc_dim], L, act=SimNorm(cfg.simnorm_dim))
        self._dynamics = mlp(L + A, 2 * [H], L, act=SimNorm(cfg.simnorm_dim))
        self._reward = mlp(L + A, 2 * [H], bins)
        self._pi = mlp(L, 2 * [H], 2 * A)
        members = [mlp(L + A, 2 * [H], bins, dropout=cfg.dropout) for _ in range(cfg.num_q)]
        for m in members:
            m.apply(weight_init)  # see the module docstring: intended init, also for the Qs
        self._Qs = Ensemble(members)
        self.apply(weight_init)
        with torch.no_grad():
            self._reward[-1].weight.zero_()
            self._Qs.params[self._Qs._names.index(f"{len(members[0]) - 1}.weight")].zero_()
        self.register_buffer("log_std_min", torch.tensor(cfg.log_std_min))
        self.register_buffer("log_std_dif", torch.tensor(cfg.log_std_max) - self.log_std_min)
        # Detached Qs share the online storage (so they follow every optimiser step) but give
        # no gradient to the Q parameters; the target Qs are a separate copy.
        self._detach_Qs = self._Qs.with_tensors([p.detach() for p in self._Qs.params])
        self._target_Qs = self._Qs.with_tensors([p.detach().clone() for p in self._Qs.params])
        self._target_Qs.train(False)

    @property
    def total_params(self) -> int:
        """The online model's parameters: encoder, dynamics, reward, policy and Q ensemble."""
        return sum(p.numel() for p in self.parameters() if p.requires_grad)

    def train(self, mode: bool = True):
        super().train(mode)
        self._target_Qs.train(False)  # the target Qs never use dropout
        return self

    @torch.no_grad()
    def soft_update_target_Q(self):
        for t, d in zip(self._target_Qs.tensors(), self._detach_Qs.tensors()):
            t.lerp_(d, self.cfg.tau)

    def encode(self, obs):
        return self._encoder(obs)

    def next(self, z, a):
        return self._dynamics(torch.cat([z, a], dim=-1))

    def reward(self, z, a):
        return self._reward(torch.cat([z, a], dim=-1))

    def pi(self, z):
        """A tanh-squashed Gaussian action with its entropy terms, as the official computes them."""
        mean, log_std = self._pi(z).chunk(2, dim=-1)
        log_std = bounded_log_std(log_std, self.log_std_min, self.log_std_dif)
        eps = torch.randn_like(mean)
        log_prob = gaussian_logprob(eps, log_std)
        scaled_log_prob = log_prob * eps.shape[-1]
        action = mean + eps * log_std.exp()
        mean, action, log_prob = squash(mean, action, log_prob)
        entropy_scale = scaled_log_prob / (log_prob + 1e-8)
        info = {
            "mean": mean,
            "log_std": log_std,
            "entropy": -log_prob,
            "scaled_entropy": -log_prob * entropy_scale,
        }
        return action, info

    def Q(self, z, a, return_type="min", target=False, detach=False):
        """'all': every member's logits [num_q, ..., bins]; 'min'/'avg': the min/mean of the
        values of two members drawn at random."""
        x = torch.cat([z, a], dim=-1)
        qnet = self._target_Qs if target else self._detach_Qs if detach else self._Qs
        out = qnet(x)
        if return_type == "all":
            return out
        qidx = torch.randperm(self.cfg.num_q, device=out.device)[:2]
        q = two_hot_inv(out[qidx], self.cfg)
        return q.min(0).values if return_type == "min" else q.sum(0) / 2


class RunningScale(nn.Module):
    """Running estimate of the 5%-95% percentile range of Q (at least 1), Polyak-averaged."""

    def __init__(self, cfg: Cfg):
        super().__init__()
        self.cfg = cfg
        self.register_buffer("_value", torch.ones(1))
        self.register_buffer("_percentiles", torch.tensor([5.0, 95.0]))

    @property
    def value(self):
        return self._value

    def _percentile(self, x):
        shape = x.shape
        x = x.flatten(1, x.ndim - 1)
        ordered = torch.sort(x, dim=0).values
        n = x.shape[0]
        pos = self._percentiles * (n - 1) / 100
        lo = torch.floor(pos)
        hi = torch.where(lo + 1 > n - 1, torch.full_like(lo, n - 1), lo + 1)
        w_hi = pos - lo
        w_lo = 1.0 - w_hi
        out = ordered[lo.long()] * w_lo.unsqueeze(1) + ordered[hi.long()] * w_hi.unsqueeze(1)
        return out.reshape(-1, *shape[1:]).to(x.dtype)

    def update(self, x):
        p = self._percentile(x.detach())
        self._value.lerp_(torch.clamp(p[1] - p[0], min=1.0), self.cfg.tau)

    def forward(self, x, update=False):
        if update:
            self.update(x)
        return x / self.value


# ---------------------------------------------------------------------------------------
# Agent (tdmpc2/tdmpc2.py: _update, update_pi, _td_target, _plan, _estimate_value, act).

class TDMPC2:
    def __init__(self, cfg: Cfg):
        self.cfg = cfg
        self.model = WorldModel(cfg)
        m = self.model
        # As the official: the main optimiser with torch's default eps, the policy's with 1e-5.
        # (capturable=True is CUDA-only and is left at its default on the CPU.)
        self.optim = torch.optim.Adam([
            {"params": m._encoder.parameters(), "lr": cfg.lr * cfg.enc_lr_scale},
            {"params": m._dynamics.parameters()},
            {"params": m._reward.parameters()},
            {"params": m._Qs.parameters()},
        ], lr=cfg.lr)
        self.pi_optim = torch.optim.Adam(m._pi.parameters(), lr=cfg.lr, eps=1e-5)
        self.model.eval()
        self.scale = RunningScale(cfg)
        self.discount = cfg.discount
        self._prev_mean = torch.zeros(cfg.horizon, cfg.action_dim)

    # -- acting ----------------------------------------------------------------------

    @torch.no_grad()
    def act(self, obs, t0=False, eval_mode=False, mpc=True):
        obs = obs.unsqueeze(0)
        if mpc:
            return self.plan(obs, t0=t0, eval_mode=eval_mode)
        z = self.model.encode(obs)
        action, info = self.model.pi(z)
        if eval_mode:
            action = info["mean"]
        return action[0]

    @torch.no_grad()
    def _estimate_value(self, z, actions):
        G, discount = 0, 1
        for t in range(self.cfg.horizon):
            reward = two_hot_inv(self.model.reward(z, actions[t]), self.cfg)
            z = self.model.next(z, actions[t])
            G = G + discount * reward
            discount = discount * self.discount
        action, _ = self.model.pi(z)
        return G + discount * self.model.Q(z, action, return_type="avg")

    @torch.no_grad()
    def plan(self, obs, t0=False, eval_mode=False):
        cfg = self.cfg
        H, N, P, A = cfg.horizon, cfg.num_samples, cfg.num_pi_trajs, cfg.action_dim
        z = self.model.encode(obs)
        if P > 0:
            pi_actions = torch.empty(H, P, A)
            _z = z.repeat(P, 1)
            for t in range(H - 1):
                pi_actions[t], _ = self.model.pi(_z)
                _z = self.model.next(_z, pi_actions[t])
            pi_actions[-1], _ = self.model.pi(_z)

        z = z.repeat(N, 1)
        mean = torch.zeros(H, A)
        std = torch.full((H, A), cfg.max_std, dtype=torch.float)
        if not t0:
            mean[:-1] = self._prev_mean[1:]
        actions = torch.empty(H, N, A)
        if P > 0:
            actions[:, :P] = pi_actions

        for _ in range(cfg.iterations):
            r = torch.randn(H, N - P, A)
            actions[:, P:] = (mean.unsqueeze(1) + std.unsqueeze(1) * r).clamp(-1, 1)
            value = self._estimate_value(z, actions).nan_to_num(0)
            elite_idxs = torch.topk(value.squeeze(1), cfg.num_elites, dim=0).indices
            elite_value, elite_actions = value[elite_idxs], actions[:, elite_idxs]
            max_value = elite_value.max(0).values
            score = torch.exp(cfg.temperature * (elite_value - max_value))
            score = score / score.sum(0)
            mean = (score.unsqueeze(0) * elite_actions).sum(dim=1) / (score.sum(0) + 1e-9)
            std = ((score.unsqueeze(0) * (elite_actions - mean.unsqueeze(1)) ** 2).sum(dim=1)
                   / (score.sum(0) + 1e-9)).sqrt()
            std = std.clamp(cfg.min_std, cfg.max_std)

        rand_idx = gumbel_softmax_sample(score.squeeze(1))
        chosen = torch.index_select(elite_actions, 1, rand_idx).squeeze(1)
        a, std = chosen[0], std[0]
        if not eval_mode:
            a = a + std * torch.randn(A)
        self._prev_mean.copy_(mean)
        return a.clamp(-1, 1)

    # -- learning --------------------------------------------------------------------

    @torch.no_grad()
    def _td_target(self, next_z, reward):
        action, _ = self.model.pi(next_z)
        return reward + self.discount * self.model.Q(next_z, action, return_type="min", target=True)

    def update_pi(self, zs):
        cfg = self.cfg
        action, info = self.model.pi(zs)
        qs = self.model.Q(zs, action, return_type="avg", detach=True)
        self.scale.update(qs[0])
        qs = self.scale(qs)
        rho = torch.pow(cfg.rho, torch.arange(len(qs)))
        pi_loss = (-(cfg.entropy_coef * info["scaled_entropy"] + qs).mean(dim=(1, 2)) * rho).mean()
        pi_loss.backward()
        pi_grad_norm = torch.nn.utils.clip_grad_norm_(self.model._pi.parameters(), cfg.grad_clip_norm)
        self.pi_optim.step()
        self.pi_optim.zero_grad(set_to_none=True)
        return {
            "pi_loss": pi_loss, "pi_grad_norm": pi_grad_norm, "pi_entropy": info["entropy"],
            "pi_scaled_entropy": info["scaled_entropy"], "pi_scale": self.scale.value,
        }

    def update(self, obs, action, reward):
        """One update on a batch: obs [H+1, B, obs_dim], action [H, B, A], reward [H, B, 1].
        Returns the training statistics as detached scalar tensors."""
        cfg = self.cfg
        B = obs.shape[1]
        with torch.no_grad():
            next_z = self.model.encode(obs[1:])
            td_targets = self._td_target(next_z, reward)

        self.model.train()

        zs = torch.empty(cfg.horizon + 1, B, cfg.latent_dim)
        z = self.model.encode(obs[0])
        zs[0] = z
        consistency_loss = 0
        for t, (a_t, next_z_t) in enumerate(zip(action.unbind(0), next_z.unbind(0))):
            z = self.model.next(z, a_t)
            consistency_loss = consistency_loss + F.mse_loss(z, next_z_t) * cfg.rho ** t
            zs[t + 1] = z

        _zs = zs[:-1]
        qs = self.model.Q(_zs, action, return_type="all")
        reward_preds = self.model.reward(_zs, action)

        reward_loss, value_loss = 0, 0
        for t, (rp_t, r_t, td_t, qs_t) in enumerate(
                zip(reward_preds.unbind(0), reward.unbind(0), td_targets.unbind(0), qs.unbind(1))):
            reward_loss = reward_loss + soft_ce(rp_t, r_t, cfg).mean() * cfg.rho ** t
            for q_member in qs_t.unbind(0):
                value_loss = value_loss + soft_ce(q_member, td_t, cfg).mean() * cfg.rho ** t

        consistency_loss = consistency_loss / cfg.horizon
        reward_loss = reward_loss / cfg.horizon
        value_loss = value_loss / (cfg.horizon * cfg.num_q)
        total_loss = (cfg.consistency_coef * consistency_loss + cfg.reward_coef * reward_loss
                      + cfg.value_coef * value_loss)

        total_loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.grad_clip_norm)
        self.optim.step()
        self.optim.zero_grad(set_to_none=True)

        pi_info = self.update_pi(zs.detach())
        self.model.soft_update_target_Q()
        self.model.eval()

        info = {"consistency_loss": consistency_loss, "reward_loss": reward_loss, "value_loss": value_loss,
                "total_loss": total_loss, "grad_norm": grad_norm, **pi_info}
        return {k: v.detach().mean() for k, v in info.items()}


def random_batch(cfg: Cfg, batch_size: int | None = None, generator: torch.Generator | None = None):
    """Replay-shaped random data: obs [H+1, B, obs], action [H, B, A] in [-1, 1], reward [H, B, 1]."""
    B = cfg.batch_size if batch_size is None else batch_size
    H = cfg.horizon
    obs = torch.randn(H + 1, B, cfg.obs_dim, generator=generator)
    action = torch.rand(H, B, cfg.action_dim, generator=generator) * 2 - 1
    reward = torch.randn(H, B, 1, generator=generator)
    return obs, action, reward


# ---------------------------------------------------------------------------------------
# Timing.

def matmul_gflops(n: int = 50) -> float:
    a, b = torch.randn(512, 512), torch.randn(512, 512)
    _ = a @ b
    t0 = time.perf_counter()
    for _ in range(n):
        _ = a @ b
    return 2 * 512 ** 3 * n / (time.perf_counter() - t0) / 1e9


def time_per_call(fn, n: int) -> float:
    """Seconds per call of fn over n calls, after one untimed warm-up call."""
    fn()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / max(n, 1)


def bench_preset(name: str, updates: int, actions: int, gflops: float) -> dict:
    torch.manual_seed(0)
    cfg = preset_cfg(name)
    agent = TDMPC2(cfg)
    # Sampling is not part of the figure: one batch is drawn up front and reused.
    batch = random_batch(cfg)
    upd = time_per_call(lambda: agent.update(*batch), updates)
    obs = torch.rand(cfg.obs_dim)
    mppi = time_per_call(lambda: agent.act(obs, t0=False, eval_mode=False, mpc=True), actions)
    pol = time_per_call(lambda: agent.act(obs, t0=False, eval_mode=False, mpc=False), actions * 10)
    unit_ms = 2 * 512 ** 3 / (gflops * 1e9) * 1e3
    row = {
        "preset": name, "num_params": agent.model.total_params,
        "update_ms": upd * 1e3, "mppi_action_ms": mppi * 1e3, "policy_action_ms": pol * 1e3,
        "update_in_matmul_units": upd * 1e3 / unit_ms, "mppi_action_in_matmul_units": mppi * 1e3 / unit_ms,
        "batch_size": cfg.batch_size, "num_samples": cfg.num_samples, "iterations": cfg.iterations,
        "horizon": cfg.horizon,
    }
    print(f"preset {name:<6} params {row['num_params']:>9}  update {row['update_ms']:>8.1f} ms "
          f"({1 / upd:.1f}/s)  MPPI action {row['mppi_action_ms']:>7.1f} ms  "
          f"policy action {row['policy_action_ms']:>6.2f} ms", flush=True)
    return row


def write_json_atomic(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(obj, f, indent=2)
            f.write("\n")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        description="Time a PyTorch (CPU, 1 thread) re-creation of the official TD-MPC2 update step, "
                    "MPPI action and policy action on Pendulum-sized inputs (obs 3, action 1), with the "
                    "protocol of `told bench tdmpc2`: a 512x512 fp32 matmul rate first, then per preset one "
                    "warm-up and N timed updates, one warm-up and M timed MPPI actions, and 10*M policy "
                    "actions. Not the official code; see the module docstring for what it mirrors.")
    p.add_argument("--preset", nargs="+", default=list(PRESETS), choices=list(PRESETS),
                   help="presets to time (default: %(default)s): 1 and 5 are TD-MPC2's model sizes, cpu is "
                        "the small CPU preset")
    p.add_argument("--updates", type=int, default=20, metavar="N", help="timed updates per preset (default 20)")
    p.add_argument("--actions", type=int, default=20, metavar="M",
                   help="timed MPPI actions per preset; the policy action is timed 10*M times (default 20)")
    p.add_argument("--out", type=Path, default=Path("results/bench/tdmpc2_torch.json"),
                   help="JSON report, written atomically (default: %(default)s)")
    args = p.parse_args(argv)
    if args.updates < 1 or args.actions < 1:
        p.error("--updates and --actions must be at least 1")

    torch.set_num_threads(1)
    gflops = matmul_gflops()
    print(f"512x512 fp32 matmul, 1 thread: {gflops:.1f} GFLOP/s", flush=True)
    rows = [bench_preset(name, args.updates, args.actions, gflops) for name in args.preset]
    report = {
        "benchmark": "TD-MPC2 on Pendulum-sized inputs (obs 3, action 1), CPU",
        "implementation": "PyTorch eager (CPU) re-creation of the official nicklashansen/tdmpc2 update step, "
                          "MPPI action and policy action (same operations, modules, vmapped Q ensemble and "
                          "Adam), written for timing; not the official code.",
        "torch_version": torch.__version__,
        "threads": torch.get_num_threads(),
        "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY"),
        "matmul_512_gflops": gflops,
        "updates_timed": args.updates,
        "actions_timed": args.actions,
        "results": rows,
    }
    write_json_atomic(args.out, report)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
