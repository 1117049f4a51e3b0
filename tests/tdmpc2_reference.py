"""Reference for rust/told-core/tests/tdmpc2_reference.rs: one whole TD-MPC2 update and one
whole MPPI plan, transcribed from the official code (nicklashansen/tdmpc2, commit e9f5932).

Reads one JSON request on stdin and writes one JSON answer on stdout. Tensors are
{"shape": [int, ...], "dtype": "float32" | "float64" | "int64", "data": [number, ...]}.

What each part follows (file:lines at e9f5932):

- `NormedLinear`, `mlp`, `enc`: common/layers.py (`NormedLinear` with its dropout made a given
  mask, `mlp()`, `enc()`); `SimNorm` from tests/torch_oracle.py, the same transcription.
- `WorldModel`: common/world_model.py; `encode` 103-112, `next` 114-121, `reward` 123-130,
  `termination` 132-141, `pi` 144-184 (the scaled entropy at 166-182), `Q` 186-216,
  `soft_update_target_Q` 82-86. The Q ensemble (`layers.Ensemble`, a `torch.vmap` over the
  members' stacked parameters with `randomness="different"`) is run member by member here,
  which is what the vmap computes; each member's dropout mask is its own.
- `math`: common/math.py, operation for operation: `gumbel_softmax_sample` here, the rest
  (`soft_ce`, `two_hot`, `two_hot_inv`, `log_std`, `gaussian_logprob`, `squash`) from
  tests/torch_oracle.py, the oracle of the math and layer parity tests.
- `RunningScale`: common/scale.py (`_positions`, `_percentile`, `update`, `forward`).
- `Agent._td_target`, `_update`, `update_pi`: tdmpc2.py 241-257, 259-332, 208-239; the two
  Adam optimisers and their parameter groups: tdmpc2.py 22-31 (`capturable` dropped: it is
  the CUDA-graph form of the same arithmetic).
- `Agent._estimate_value`, `_plan`: tdmpc2.py 122-136, 138-206, for one observation. One
  addition the official code lacks: `terminal_q = False` drops the `discount * Q` term of
  `_estimate_value` (the paper's ablation switch, SPEC §2).

Every random draw is passed in, never drawn here: `draws` maps a tag to the list of tensors
the Rust side drew under it, in order (see rust/told-core/src/draws.rs): `pi` (the policy's
eps, `torch.randn_like(mean)` at world_model.py 156), `q_heads` (`torch.randperm(num_q)[:2]`
at 212), `dropout` (the masks of `nn.Dropout`, 0 or 1/(1-p); a call that runs only the two
chosen heads on the Rust side sends their two masks), `mppi.noise` (tdmpc2.py 176),
`mppi.gumbel` (the `exponential_()` draws of `gumbel_softmax_sample`), `mppi.action_noise`
(tdmpc2.py 204). Each is consumed in the order the official code makes the call; every
draw sent must be consumed (else the two sides made different calls).

Request:
  {"op": "update" | "plan",
   "cfg": {obs_dim, action_dim, latent_dim, enc_dim, mlp_dim, num_enc_layers, simnorm_dim,
           num_q, num_bins, vmin, vmax, log_std_min, log_std_max, dropout, lr, enc_lr_scale,
           grad_clip_norm, tau, rho, consistency_coef, reward_coef, value_coef,
           termination_coef, entropy_coef, horizon, batch_size, discount, episodic,
           (plan) iterations, num_samples, num_elites, num_pi_trajs, min_std, max_std,
           temperature, terminal_q},
   "params": {rust name: tensor} (the Rust layout: weight [in, out], an ensemble's tensors
             stacked on a leading member dim, its vectors [E, 1, out]; `q_target.i` the i-th
             tensor of the Q ensemble in `q_order`),
   "q_order": [rust name, ...],
   "scale": float (the running scale's value),
   update: "updates": [{"batch": {"obs", "action", "reward", "terminated"}, "draws": {...}}, ...]
   plan:   "plans": [{"obs": [obs_dim], "t0": bool, "eval": bool, "draws": {...}}, ...]}

Answer:
  update: {"updates": [{"losses": {...}, "td_target", "scale", "grad_norm", "pi_grad_norm",
                        "params": {rust name: tensor}, "exp_avg": {...}, "exp_avg_sq": {...}}]}
  plan:   {"plans": [{"pi_actions", "value": [...], "elite_idx": [...], "score": [...],
                      "mean": [...], "std": [...], "action"}]}  (one entry per iteration)

Exits with status 3 (and a message on stderr) when torch cannot be imported.
"""

import json
import os
import sys
from types import SimpleNamespace

try:
    import torch
    import torch.nn as nn
    import torch.nn.functional as F
except ImportError as e:  # pragma: no cover - reported by the Rust test
    print(f"tdmpc2_reference: cannot import {e.name}: {e}", file=sys.stderr)
    sys.exit(3)

DTYPES = {"float32": torch.float32, "float64": torch.float64, "int64": torch.int64}


def tensor_in(t):
    """A tensor of the request; a float one in the default dtype (float64 for a request with
    "float64": the same numbers, computed without float32's rounding)."""
    x = torch.tensor(t["data"], dtype=DTYPES[t["dtype"]]).reshape(t["shape"])
    return x.to(torch.get_default_dtype()) if x.is_floating_point() else x


def tensor_out(x):
    x = x.detach()
    dtype = {torch.float64: "float64", torch.int64: "int64"}.get(x.dtype, "float32")
    return {"shape": list(x.shape), "dtype": dtype, "data": x.reshape(-1).tolist()}


class Draws:
    """The draws the Rust side made, handed out by tag in call order."""

    def __init__(self, d):
        self.left = {k: [tensor_in(t) for t in v] for k, v in d.items()}

    def take(self, tag):
        if not self.left.get(tag):
            raise RuntimeError(f"the reference needs a '{tag}' draw the Rust side did not make")
        return self.left[tag].pop(0)

    def check_done(self):
        rest = {k: len(v) for k, v in self.left.items() if v}
        if rest:
            raise RuntimeError(f"draws the reference did not use (the Rust side made other calls): {rest}")


# ---------------------------------------------------------------------------------------
# common/math.py: the functions transcribed (and checked against the Rust port) in
# tests/torch_oracle.py, and gumbel_softmax_sample.

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from torch_oracle import SimNorm, gaussian_logprob, log_std, soft_ce, squash, two_hot_inv  # noqa: E402


def gumbel_softmax_sample(p, exponential, temperature=1.0, dim=0):
    """`exponential` replaces `torch.empty_like(logits).exponential_()`."""
    logits = p.log()
    gumbels = -exponential.log()
    gumbels = (logits + gumbels) / temperature
    y_soft = gumbels.softmax(dim)
    return y_soft.argmax(-1)


# ---------------------------------------------------------------------------------------
# common/layers.py

class NormedLinear(nn.Linear):
    """Linear -> dropout -> LayerNorm -> act. `nn.Dropout` becomes a multiply by `self.mask`
    (the mask the Rust side drew), set before a training-mode call."""

    def __init__(self, *args, dropout=0.0, act=None, **kwargs):
        super().__init__(*args, **kwargs)
        self.ln = nn.LayerNorm(self.out_features)
        self.act = nn.Mish(inplace=False) if act is None else act
        self.p = dropout
        self.mask = None

    def forward(self, x):
        x = super().forward(x)
        if self.p and self.training:
            x = x * self.mask
        return self.act(self.ln(x))


def mlp(in_dim, mlp_dims, out_dim, act=None, dropout=0.0):
    dims = [in_dim] + list(mlp_dims) + [out_dim]
    layers = [NormedLinear(dims[i], dims[i + 1], dropout=dropout * (i == 0)) for i in range(len(dims) - 2)]
    layers.append(NormedLinear(dims[-2], dims[-1], act=act) if act else nn.Linear(dims[-2], dims[-1]))
    return nn.Sequential(*layers)


# ---------------------------------------------------------------------------------------
# common/world_model.py, single task, state observations

class WorldModel(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        self.cfg = cfg
        za = cfg.latent_dim + cfg.action_dim
        self._encoder = mlp(cfg.obs_dim, max(cfg.num_enc_layers - 1, 1) * [cfg.enc_dim], cfg.latent_dim, act=SimNorm(cfg.simnorm_dim))
        self._dynamics = mlp(za, 2 * [cfg.mlp_dim], cfg.latent_dim, act=SimNorm(cfg.simnorm_dim))
        self._reward = mlp(za, 2 * [cfg.mlp_dim], cfg.num_bins)
        self._termination = mlp(cfg.latent_dim, 2 * [cfg.mlp_dim], 1) if cfg.episodic else None
        self._pi = mlp(cfg.latent_dim, 2 * [cfg.mlp_dim], 2 * cfg.action_dim)
        self._Qs = nn.ModuleList([mlp(za, 2 * [cfg.mlp_dim], cfg.num_bins, dropout=cfg.dropout) for _ in range(cfg.num_q)])
        self._target_Qs = nn.ModuleList([mlp(za, 2 * [cfg.mlp_dim], cfg.num_bins, dropout=cfg.dropout) for _ in range(cfg.num_q)])
        for p in self._target_Qs.parameters():
            p.requires_grad_(False)
        self.log_std_min = torch.tensor(cfg.log_std_min)
        self.log_std_dif = torch.tensor(cfg.log_std_max) - self.log_std_min
        self.draws = None

    def train(self, mode=True):
        super().train(mode)
        self._target_Qs.train(False)
        return self

    def soft_update_target_Q(self):
        with torch.no_grad():
            for t, s in zip(self._target_Qs.parameters(), self._Qs.parameters()):
                t.lerp_(s, self.cfg.tau)

    def encode(self, obs):
        return self._encoder(obs)

    def next(self, z, a):
        return self._dynamics(torch.cat([z, a], dim=-1))

    def reward(self, z, a):
        return self._reward(torch.cat([z, a], dim=-1))

    def termination(self, z, unnormalized=False):
        if unnormalized:
            return self._termination(z)
        return torch.sigmoid(self._termination(z))

    def pi(self, z):
        mean, log_std_ = self._pi(z).chunk(2, dim=-1)
        log_std_ = log_std(log_std_, self.log_std_min, self.log_std_dif)
        eps = self.draws.take("pi")
        log_prob = gaussian_logprob(eps, log_std_)
        size = eps.shape[-1]
        scaled_log_prob = log_prob * size
        action = mean + eps * log_std_.exp()
        mean, action, log_prob = squash(mean, action, log_prob)
        entropy_scale = scaled_log_prob / (log_prob + 1e-8)
        info = {"mean": mean, "log_std": log_std_, "entropy": -log_prob, "scaled_entropy": -log_prob * entropy_scale}
        return action, info

    def Q(self, z, a, return_type="min", target=False, detach=False):
        z = torch.cat([z, a], dim=-1)
        nets = self._target_Qs if target else self._Qs
        dropping = nets.training and self.cfg.dropout > 0
        qidx = None if return_type == "all" else self.draws.take("q_heads")
        if dropping:
            # One mask per member. A Rust call that ran only the chosen two heads sent their
            # masks; the other members' outputs are not used, so they run unmasked.
            masks = self.draws.take("dropout")
            full = torch.ones(self.cfg.num_q, *z.shape[:-1], self.cfg.mlp_dim, dtype=z.dtype)
            if return_type == "all":
                full = masks.reshape(full.shape)
            else:
                for j in range(2):
                    full[qidx[j]] = masks[j].reshape(full.shape[1:])
        outs = []
        for q, net in enumerate(nets):
            if dropping:
                net[0].mask = full[q]
            if detach:
                params = {k: v.detach() for k, v in net.named_parameters()}
                outs.append(torch.func.functional_call(net, params, (z,)))
            else:
                outs.append(net(z))
        out = torch.stack(outs, 0)
        if return_type == "all":
            return out
        Q = two_hot_inv(out[qidx], self.cfg)
        if return_type == "min":
            return Q.min(0).values
        return Q.sum(0) / 2


# ---------------------------------------------------------------------------------------
# common/scale.py

class RunningScale:
    def __init__(self, cfg, value):
        self.cfg = cfg
        self.value = torch.tensor([value], dtype=torch.get_default_dtype())
        self._percentiles = torch.tensor([5, 95], dtype=torch.get_default_dtype())

    def _positions(self, x_shape):
        positions = self._percentiles * (x_shape - 1) / 100
        floored = torch.floor(positions)
        ceiled = floored + 1
        ceiled = torch.where(ceiled > x_shape - 1, x_shape - 1, ceiled)
        weight_ceiled = positions - floored
        weight_floored = 1.0 - weight_ceiled
        return floored.long(), ceiled.long(), weight_floored.unsqueeze(1), weight_ceiled.unsqueeze(1)

    def _percentile(self, x):
        x_dtype, x_shape = x.dtype, x.shape
        x = x.flatten(1, x.ndim - 1)
        in_sorted = torch.sort(x, dim=0).values
        floored, ceiled, weight_floored, weight_ceiled = self._positions(x.shape[0])
        d0 = in_sorted[floored] * weight_floored
        d1 = in_sorted[ceiled] * weight_ceiled
        return (d0 + d1).reshape(-1, *x_shape[1:]).to(x_dtype)

    def update(self, x):
        percentiles = self._percentile(x.detach())
        value = torch.clamp(percentiles[1] - percentiles[0], min=1.0)
        self.value.data.lerp_(value, self.cfg.tau)

    def __call__(self, x):
        return x / self.value


# ---------------------------------------------------------------------------------------
# tdmpc2.py

class Agent:
    def __init__(self, cfg, scale):
        self.cfg = cfg
        self.model = WorldModel(cfg)
        m = self.model
        self.optim = torch.optim.Adam([
            {"params": m._encoder.parameters(), "lr": cfg.lr * cfg.enc_lr_scale},
            {"params": m._dynamics.parameters()},
            {"params": m._reward.parameters()},
            {"params": m._termination.parameters() if cfg.episodic else []},
            {"params": m._Qs.parameters()},
        ], lr=cfg.lr)
        self.pi_optim = torch.optim.Adam(m._pi.parameters(), lr=cfg.lr, eps=1e-5)
        self.model.eval()
        self.scale = RunningScale(cfg, scale)
        self.discount = cfg.discount
        self._prev_mean = torch.zeros(cfg.horizon, cfg.action_dim)

    # -- the update ---------------------------------------------------------------------

    @torch.no_grad()
    def _td_target(self, next_z, reward, terminated):
        action, _ = self.model.pi(next_z)
        return reward + self.discount * (1 - terminated) * self.model.Q(next_z, action, return_type="min", target=True)

    def update_pi(self, zs):
        action, info = self.model.pi(zs)
        qs = self.model.Q(zs, action, return_type="avg", detach=True)
        self.scale.update(qs[0])
        qs = self.scale(qs)
        rho = torch.pow(self.cfg.rho, torch.arange(len(qs)))
        pi_loss = (-(self.cfg.entropy_coef * info["scaled_entropy"] + qs).mean(dim=(1, 2)) * rho).mean()
        pi_loss.backward()
        pi_grad_norm = torch.nn.utils.clip_grad_norm_(self.model._pi.parameters(), self.cfg.grad_clip_norm)
        self.pi_optim.step()
        self.pi_optim.zero_grad(set_to_none=True)
        return {"pi_loss": pi_loss, "pi_grad_norm": pi_grad_norm, "pi_entropy": info["entropy"].mean(), "pi_scale": self.scale.value}

    def _update(self, obs, action, reward, terminated):
        cfg = self.cfg
        with torch.no_grad():
            next_z = self.model.encode(obs[1:])
            td_targets = self._td_target(next_z, reward, terminated)
        self.model.train()
        zs = torch.empty(cfg.horizon + 1, cfg.batch_size, cfg.latent_dim)
        z = self.model.encode(obs[0])
        zs[0] = z
        consistency_loss = 0
        for t, (_action, _next_z) in enumerate(zip(action.unbind(0), next_z.unbind(0))):
            z = self.model.next(z, _action)
            consistency_loss = consistency_loss + F.mse_loss(z, _next_z) * cfg.rho ** t
            zs[t + 1] = z
        _zs = zs[:-1]
        qs = self.model.Q(_zs, action, return_type="all")
        reward_preds = self.model.reward(_zs, action)
        if cfg.episodic:
            termination_pred = self.model.termination(zs[1:], unnormalized=True)
        reward_loss, value_loss = 0, 0
        for t, (rew_pred_unbind, rew_unbind, td_targets_unbind, qs_unbind) in enumerate(
                zip(reward_preds.unbind(0), reward.unbind(0), td_targets.unbind(0), qs.unbind(1))):
            reward_loss = reward_loss + soft_ce(rew_pred_unbind, rew_unbind, cfg).mean() * cfg.rho ** t
            for qs_unbind_unbind in qs_unbind.unbind(0):
                value_loss = value_loss + soft_ce(qs_unbind_unbind, td_targets_unbind, cfg).mean() * cfg.rho ** t
        consistency_loss = consistency_loss / cfg.horizon
        reward_loss = reward_loss / cfg.horizon
        termination_loss = F.binary_cross_entropy_with_logits(termination_pred, terminated) if cfg.episodic else torch.tensor(0.0)
        value_loss = value_loss / (cfg.horizon * cfg.num_q)
        total_loss = (cfg.consistency_coef * consistency_loss + cfg.reward_coef * reward_loss
                      + cfg.termination_coef * termination_loss + cfg.value_coef * value_loss)
        total_loss.backward()
        params = [p for p in self.model.parameters() if p.requires_grad]
        grad_norm = torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip_norm)
        self.optim.step()
        self.optim.zero_grad(set_to_none=True)
        pi_info = self.update_pi(zs.detach())
        self.model.soft_update_target_Q()
        self.model.eval()
        losses = {"consistency_loss": consistency_loss, "reward_loss": reward_loss, "value_loss": value_loss,
                  "termination_loss": termination_loss, "total_loss": total_loss, "pi_loss": pi_info["pi_loss"],
                  "pi_entropy": pi_info["pi_entropy"]}
        return {"losses": {k: float(v) for k, v in losses.items()}, "td_target": tensor_out(td_targets),
                "scale": float(self.scale.value[0]), "grad_norm": float(grad_norm), "pi_grad_norm": float(pi_info["pi_grad_norm"])}

    # -- the plan -----------------------------------------------------------------------

    @torch.no_grad()
    def _estimate_value(self, z, actions):
        cfg = self.cfg
        G, discount = 0, 1
        termination = torch.zeros(cfg.num_samples, 1)
        for t in range(cfg.horizon):
            reward = two_hot_inv(self.model.reward(z, actions[t]), cfg)
            z = self.model.next(z, actions[t])
            G = G + discount * (1 - termination) * reward
            discount = discount * self.discount
            if cfg.episodic:
                termination = torch.clip(termination + (self.model.termination(z) > 0.5).to(termination.dtype), max=1.0)
        if not cfg.terminal_q:
            return G
        action, _ = self.model.pi(z)
        return G + discount * (1 - termination) * self.model.Q(z, action, return_type="avg")

    @torch.no_grad()
    def _plan(self, obs, t0, eval_mode, probe):
        cfg, draws = self.cfg, self.model.draws
        z = self.model.encode(obs)
        if cfg.num_pi_trajs > 0:
            pi_actions = torch.empty(cfg.horizon, cfg.num_pi_trajs, cfg.action_dim)
            _z = z.repeat(cfg.num_pi_trajs, 1)
            for t in range(cfg.horizon - 1):
                pi_actions[t], _ = self.model.pi(_z)
                _z = self.model.next(_z, pi_actions[t])
            pi_actions[-1], _ = self.model.pi(_z)
            probe["pi_actions"] = tensor_out(pi_actions)
        z = z.repeat(cfg.num_samples, 1)
        mean = torch.zeros(cfg.horizon, cfg.action_dim)
        std = torch.full((cfg.horizon, cfg.action_dim), cfg.max_std)
        if not t0:
            mean[:-1] = self._prev_mean[1:]
        actions = torch.empty(cfg.horizon, cfg.num_samples, cfg.action_dim)
        if cfg.num_pi_trajs > 0:
            actions[:, :cfg.num_pi_trajs] = pi_actions
        for _ in range(cfg.iterations):
            r = draws.take("mppi.noise").reshape(cfg.horizon, cfg.num_samples - cfg.num_pi_trajs, cfg.action_dim)
            actions_sample = mean.unsqueeze(1) + std.unsqueeze(1) * r
            actions_sample = actions_sample.clamp(-1, 1)
            actions[:, cfg.num_pi_trajs:] = actions_sample
            value = self._estimate_value(z, actions).nan_to_num(0)
            elite_idxs = torch.topk(value.squeeze(1), cfg.num_elites, dim=0).indices
            elite_value, elite_actions = value[elite_idxs], actions[:, elite_idxs]
            max_value = elite_value.max(0).values
            score = torch.exp(cfg.temperature * (elite_value - max_value))
            score = score / score.sum(0)
            mean = (score.unsqueeze(0) * elite_actions).sum(dim=1) / (score.sum(0) + 1e-9)
            std = ((score.unsqueeze(0) * (elite_actions - mean.unsqueeze(1)) ** 2).sum(dim=1) / (score.sum(0) + 1e-9)).sqrt()
            std = std.clamp(cfg.min_std, cfg.max_std)
            for k, v in (("value", value.squeeze(1)), ("elite_idx", elite_idxs), ("score", score.squeeze(1)), ("mean", mean), ("std", std)):
                probe.setdefault(k, []).append(tensor_out(v))
        rand_idx = gumbel_softmax_sample(score.squeeze(1), draws.take("mppi.gumbel").reshape(-1))
        actions = torch.index_select(elite_actions, 1, rand_idx).squeeze(1)
        a, std = actions[0], std[0]
        if not eval_mode:
            a = a + std * draws.take("mppi.action_noise").reshape(cfg.action_dim)
        self._prev_mean.copy_(mean)
        probe["action"] = tensor_out(a.clamp(-1, 1))
        return a.clamp(-1, 1)


# ---------------------------------------------------------------------------------------
# Parameters: the Rust layout <-> these modules.

def layer_names(prefix, seq):
    """(rust name, module, attribute path, transpose) for every tensor of an mlp."""
    out = []
    for i, layer in enumerate(seq):
        out.append((f"{prefix}.{i}.weight", layer, "weight", True))
        out.append((f"{prefix}.{i}.bias", layer, "bias", False))
        if isinstance(layer, NormedLinear):
            out.append((f"{prefix}.{i}.ln_weight", layer.ln, "weight", False))
            out.append((f"{prefix}.{i}.ln_bias", layer.ln, "bias", False))
    return out


def rust_map(model):
    """rust name -> [(member or None, parameter, transpose)]."""
    m = {}
    for prefix, seq in (("encoder", model._encoder), ("dynamics", model._dynamics), ("reward", model._reward),
                        ("pi", model._pi)) + ((("termination", model._termination),) if model.cfg.episodic else ()):
        for name, mod, attr, tr in layer_names(prefix, seq):
            m[name] = [(None, getattr(mod, attr), tr)]
    for q, net in enumerate(model._Qs):
        for name, mod, attr, tr in layer_names("qs", net):
            m.setdefault(name, []).append((q, getattr(mod, attr), tr))
    return m


def load(model, params, q_order):
    with torch.no_grad():
        for name, slots in rust_map(model).items():
            src = tensor_in(params[name])
            for member, p, tr in slots:
                x = src if member is None else src[member]
                x = x.reshape(-1) if p.dim() == 1 else x
                p.copy_(x.t() if tr else x)
        targets = dict(zip(q_order, range(len(q_order))))
        for q, net in enumerate(model._target_Qs):
            for name, mod, attr, tr in layer_names("qs", net):
                src = tensor_in(params[f"q_target.{targets[name]}"])[q]
                p = getattr(mod, attr)
                src = src.reshape(-1) if p.dim() == 1 else src
                p.copy_(src.t() if tr else src)


def to_rust(model, get):
    """{rust name: tensor} of `get(parameter)` (the parameter, or an Adam moment)."""
    out = {}
    for name, slots in rust_map(model).items():
        xs = [get(p) for _, p, _ in slots]
        xs = [x.t() if tr else x for x, (_, _, tr) in zip(xs, slots)]
        if slots[0][0] is None:
            out[name] = tensor_out(xs[0])
        else:
            stacked = torch.stack(xs, 0)
            out[name] = tensor_out(stacked.unsqueeze(1) if stacked.dim() == 2 else stacked)
    return out


def targets_to_rust(model, q_order):
    """{`q_target.i`: tensor}: the target ensemble's i-th tensor of `q_order`, stacked."""
    by_name = {}
    for net in model._target_Qs:
        for name, mod, attr, tr in layer_names("qs", net):
            x = getattr(mod, attr)
            by_name.setdefault(name, []).append(x.t() if tr else x)
    out = {}
    for i, name in enumerate(q_order):
        stacked = torch.stack(by_name[name], 0)
        out[f"q_target.{i}"] = tensor_out(stacked.unsqueeze(1) if stacked.dim() == 2 else stacked)
    return out


def make_cfg(c):
    cfg = SimpleNamespace(**c)
    cfg.bin_size = (cfg.vmax - cfg.vmin) / (cfg.num_bins - 1)
    return cfg


def agent_for(req):
    agent = Agent(make_cfg(req["cfg"]), req["scale"])
    load(agent.model, req["params"], req["q_order"])
    return agent


def run_update(req):
    agent = agent_for(req)
    answers = []
    for u in req["updates"]:
        agent.model.draws = Draws(u["draws"])
        b = {k: tensor_in(v) for k, v in u["batch"].items()}
        ans = agent._update(b["obs"], b["action"], b["reward"], b["terminated"])
        agent.model.draws.check_done()
        state = {**agent.optim.state, **agent.pi_optim.state}
        ans["params"] = to_rust(agent.model, lambda p: p)
        ans["params"].update(targets_to_rust(agent.model, req["q_order"]))
        ans["exp_avg"] = to_rust(agent.model, lambda p: state[p]["exp_avg"])
        ans["exp_avg_sq"] = to_rust(agent.model, lambda p: state[p]["exp_avg_sq"])
        answers.append(ans)
    return {"updates": answers}


def run_plan(req):
    agent = agent_for(req)
    answers = []
    for p in req["plans"]:
        agent.model.draws = Draws(p["draws"])
        probe = {}
        agent._plan(tensor_in(p["obs"]).reshape(1, -1), p["t0"], p["eval"], probe)
        agent.model.draws.check_done()
        answers.append(probe)
    return {"plans": answers}


def main():
    torch.set_num_threads(1)
    req = json.load(sys.stdin)
    if req.get("float64"):
        torch.set_default_dtype(torch.float64)
    out = run_update(req) if req["op"] == "update" else run_plan(req)
    out["versions"] = {"torch": torch.__version__}
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
