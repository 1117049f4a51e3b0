"""Oracle for rust/told-core/tests/torch_parity.rs: TD-MPC2's math and layers in PyTorch.

Reads one JSON request on stdin and writes one JSON answer on stdout. The functions
below follow the official TD-MPC2 code (nicklashansen/tdmpc2, tdmpc2/common/math.py
and tdmpc2/common/layers.py) operation for operation, so the Rust port is checked
against what that code computes, not against a re-derivation.

A tensor is {"shape": [int, ...], "dtype": "float32" | "float64", "data": [float, ...]}
(row-major). JSON floats round-trip float32 and float64 values exactly.

Request:
  {"cases": [{"op": str, "inputs": {name: tensor}, "params": [tensor, ...] (mlp only),
              "attrs": {...}, "grad": [name, ...], "cotangents": [tensor, ...]}, ...]}

  op: symlog | symexp | two_hot | two_hot_inv | soft_ce | log_std | gaussian_logprob
      | squash | simnorm | mlp | lerp
  attrs: bins {"num_bins", "vmin", "vmax"} (two_hot, two_hot_inv, soft_ce);
         "low", "dif" (log_std); "simnorm_dim" (simnorm, mlp); "tau" (lerp);
         mlp: "dims" [in, hidden..., out], "act" null | "mish" | "simnorm", "dropout".
  grad: names of inputs to differentiate; "params" differentiates the mlp's parameters.
  cotangents: one per output; the gradient is that of sum_k (output_k * cotangent_k).sum().

  mlp params come in the Rust layout: per layer weight [in, out], bias [out], then for
  NormedLinear layers ln.weight [out], ln.bias [out]. They are loaded (weights transposed)
  into the official module structure, run in eval mode; parameter gradients go back in
  the Rust layout.

Answer:
  {"versions": {"torch": str}, "cases": [{"outputs": [tensor, ...],
                                          "grads": {name: tensor | [tensor, ...]}}, ...]}

Exits with status 3 (and a message on stderr) when torch cannot be imported.
"""

import json
import sys
from types import SimpleNamespace

try:
    import torch
    import torch.nn as nn
    import torch.nn.functional as F
except ImportError as e:  # pragma: no cover - reported by the Rust test
    print(f"torch_oracle: cannot import {e.name}: {e}", file=sys.stderr)
    sys.exit(3)

DTYPES = {"float32": torch.float32, "float64": torch.float64}


# ---------------------------------------------------------------------------
# common/math.py, as in the official code.

def symlog(x):
    return torch.sign(x) * torch.log(1 + torch.abs(x))


def symexp(x):
    return torch.sign(x) * (torch.exp(torch.abs(x)) - 1)


def two_hot(x, cfg):
    """[B, 1] -> [B, num_bins]; the top bin's upper neighbour wraps to bin 0 (weight 0)."""
    if cfg.num_bins == 0:
        return x
    elif cfg.num_bins == 1:
        return symlog(x)
    x = torch.clamp(symlog(x), cfg.vmin, cfg.vmax).squeeze(1)
    bin_idx = torch.floor((x - cfg.vmin) / cfg.bin_size)
    bin_offset = ((x - cfg.vmin) / cfg.bin_size - bin_idx).unsqueeze(-1)
    out = torch.zeros(x.shape[0], cfg.num_bins, device=x.device, dtype=x.dtype)
    bin_idx = bin_idx.long()
    out = out.scatter(1, bin_idx.unsqueeze(1), 1 - bin_offset)
    out = out.scatter(1, (bin_idx.unsqueeze(1) + 1) % cfg.num_bins, bin_offset)
    return out


def two_hot_inv(x, cfg):
    if cfg.num_bins == 0:
        return x
    elif cfg.num_bins == 1:
        return symexp(x)
    bins = torch.linspace(cfg.vmin, cfg.vmax, cfg.num_bins, device=x.device, dtype=x.dtype)
    x = F.softmax(x, dim=-1)
    x = torch.sum(x * bins, dim=-1, keepdim=True)
    return symexp(x)


def soft_ce(pred, target, cfg):
    pred = F.log_softmax(pred, dim=-1)
    target = two_hot(target, cfg)
    return -(target * pred).sum(-1, keepdim=True)


def log_std(x, low, dif):
    return low + 0.5 * dif * (torch.tanh(x) + 1)


def gaussian_logprob(eps, log_std):
    residual = -0.5 * eps.pow(2) - log_std
    log_prob = residual - 0.9189385175704956
    return log_prob.sum(-1, keepdim=True)


def squash(mu, pi, log_pi):
    mu = torch.tanh(mu)
    pi = torch.tanh(pi)
    squashed_pi = torch.log(F.relu(1 - pi.pow(2)) + 1e-6)
    log_pi = log_pi - squashed_pi.sum(-1, keepdim=True)
    return mu, pi, log_pi


# ---------------------------------------------------------------------------
# common/layers.py, as in the official code.

class SimNorm(nn.Module):
    def __init__(self, dim):
        super().__init__()
        self.dim = dim

    def forward(self, x):
        shp = x.shape
        x = x.view(*shp[:-1], -1, self.dim)
        x = F.softmax(x, dim=-1)
        return x.view(*shp)


class NormedLinear(nn.Linear):
    """Linear -> (dropout) -> LayerNorm -> act (Mish unless given)."""

    def __init__(self, *args, dropout=0.0, act=None, **kwargs):
        super().__init__(*args, **kwargs)
        self.ln = nn.LayerNorm(self.out_features)
        self.act = nn.Mish(inplace=False) if act is None else act
        self.dropout = nn.Dropout(dropout, inplace=False) if dropout else None

    def forward(self, x):
        x = super().forward(x)
        if self.dropout:
            x = self.dropout(x)
        return self.act(self.ln(x))


def mlp(in_dim, mlp_dims, out_dim, act=None, dropout=0.0):
    dims = [in_dim] + list(mlp_dims) + [out_dim]
    layers = nn.ModuleList()
    for i in range(len(dims) - 2):
        layers.append(NormedLinear(dims[i], dims[i + 1], dropout=dropout * (i == 0)))
    layers.append(NormedLinear(dims[-2], dims[-1], act=act) if act else nn.Linear(dims[-2], dims[-1]))
    return nn.Sequential(*layers)


# ---------------------------------------------------------------------------
# The request.

def tensor_in(t):
    dtype = DTYPES[t.get("dtype", "float32")]
    return torch.tensor(t["data"], dtype=dtype).reshape(t["shape"])


def tensor_out(x):
    x = x.detach()
    return {"shape": list(x.shape), "dtype": str(x.dtype).removeprefix("torch."),
            "data": x.reshape(-1).tolist()}


def bins_cfg(attrs):
    b = attrs["bins"]
    num_bins, vmin, vmax = int(b["num_bins"]), float(b["vmin"]), float(b["vmax"])
    bin_size = (vmax - vmin) / (num_bins - 1) if num_bins > 1 else 0.0
    return SimpleNamespace(num_bins=num_bins, vmin=vmin, vmax=vmax, bin_size=bin_size)


def flat_rows(fn, x, *rest):
    """The official two_hot takes [B, 1]: any [..., 1] input runs as [-1, 1] rows."""
    lead = x.shape[:-1]
    out = fn(x.reshape(-1, 1), *rest)
    return out.reshape(*lead, out.shape[-1])


def build_mlp(attrs, params):
    dims = attrs["dims"]
    act = {None: None, "mish": nn.Mish(inplace=False),
           "simnorm": SimNorm(attrs.get("simnorm_dim", 8))}[attrs.get("act")]
    net = mlp(dims[0], dims[1:-1], dims[-1], act=act, dropout=attrs.get("dropout", 0.0))
    net = net.to(params[0].dtype)
    named = list(net.named_parameters())
    if len(named) != len(params):
        raise ValueError(f"mlp: {len(params)} params sent, the module has {len(named)}")
    with torch.no_grad():
        for (name, p), src in zip(named, params):
            src = src.t() if name.endswith(".weight") and src.dim() == 2 else src
            if tuple(src.shape) != tuple(p.shape):
                raise ValueError(f"mlp: {name} has shape {tuple(p.shape)}, got {tuple(src.shape)}")
            p.copy_(src)
    net.eval()
    return net, named


def run_case(case):
    op, attrs = case["op"], case.get("attrs", {})
    inputs = {k: tensor_in(v) for k, v in case.get("inputs", {}).items()}
    grad_names = case.get("grad", [])
    for k in grad_names:
        if k != "params":
            inputs[k].requires_grad_(True)
    leaves = []  # (name, tensor or [tensors], transpose flags)

    if op == "symlog":
        outs = [symlog(inputs["x"])]
    elif op == "symexp":
        outs = [symexp(inputs["x"])]
    elif op == "two_hot":
        outs = [flat_rows(two_hot, inputs["x"], bins_cfg(attrs))]
    elif op == "two_hot_inv":
        outs = [two_hot_inv(inputs["logits"], bins_cfg(attrs))]
    elif op == "soft_ce":
        cfg = bins_cfg(attrs)
        logits, target = inputs["logits"], inputs["target"]
        lead = logits.shape[:-1]
        out = soft_ce(logits.reshape(-1, logits.shape[-1]), target.reshape(-1, 1), cfg)
        outs = [out.reshape(*lead, 1)]
    elif op == "log_std":
        outs = [log_std(inputs["x"], float(attrs["low"]), float(attrs["dif"]))]
    elif op == "gaussian_logprob":
        outs = [gaussian_logprob(inputs["eps"], inputs["log_std"])]
    elif op == "squash":
        outs = list(squash(inputs["mu"], inputs["pi"], inputs["log_pi"]))
    elif op == "simnorm":
        outs = [SimNorm(int(attrs["simnorm_dim"]))(inputs["x"])]
    elif op == "lerp":
        target = inputs["target"].clone()
        with torch.no_grad():
            target.lerp_(inputs["source"], float(attrs["tau"]))
        outs = [target]
    elif op == "mlp":
        params = [tensor_in(p) for p in case["params"]]
        net, named = build_mlp(attrs, params)
        outs = [net(inputs["x"])]
        if "params" in grad_names:
            leaves.append(("params", [p for _, p in named], [n.endswith(".weight") and p.dim() == 2 for n, p in named]))
    else:
        raise ValueError(f"unknown op {op!r}")

    for k in grad_names:
        if k != "params":
            leaves.append((k, inputs[k], None))

    answer = {"outputs": [tensor_out(o) for o in outs], "grads": {}}
    if leaves:
        cots = [tensor_in(c) for c in case["cotangents"]]
        if len(cots) != len(outs):
            raise ValueError(f"{op}: {len(cots)} cotangents for {len(outs)} outputs")
        loss = sum((o * c).sum() for o, c in zip(outs, cots))
        flat = []
        for _, t, _ in leaves:
            flat.extend(t if isinstance(t, list) else [t])
        grads = list(torch.autograd.grad(loss, flat, allow_unused=True))
        grads = [torch.zeros_like(t) if g is None else g for g, t in zip(grads, flat)]
        for name, t, transposed in leaves:
            if isinstance(t, list):
                gs, grads = grads[: len(t)], grads[len(t):]
                answer["grads"][name] = [tensor_out(g.t() if tr else g) for g, tr in zip(gs, transposed)]
            else:
                answer["grads"][name] = tensor_out(grads.pop(0))
    return answer


def main():
    torch.manual_seed(0)
    req = json.load(sys.stdin)
    answer = {"versions": {"torch": torch.__version__}, "cases": [run_case(c) for c in req["cases"]]}
    json.dump(answer, sys.stdout, allow_nan=False)


if __name__ == "__main__":
    main()
