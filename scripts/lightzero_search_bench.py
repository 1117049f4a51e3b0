"""LightZero's compiled (ctree) MuZero search, timed on one CPU thread.

Called by `told bench told-zero --lightzero` (not by hand; the binary carries this file) with
the LightZero environment's Python (scripts/bootstrap.sh --lightzero): reads one JSON request
on stdin, {"roots", "simulations", "actions", "searches", "discount"}, and prints one JSON answer
on stdout.

Times `MuZeroMCTSCtree.search` as LightZero's MuZero policy calls it in evaluation (roots
prepared without noise, `prepare_no_noise`), over `searches` searches after one warm-up:

- with LightZero's own `MuZeroModelMLP` as its CartPole MuZero config builds it (latent 128,
  one-hot actions, BatchNorm, 601-bin supports), in eval mode under no_grad;
- with a constant model (its outputs precomputed tensors of the same shapes), which leaves the
  tree operations and LightZero's Python glue around them (the gathers of leaf latents, the
  support decoding, the copies to lists for the C++ side).

Answer: {"versions": {...}, "model_params": int, "with_mlp_model_sims_per_s": float,
         "constant_model_sims_per_s": float} (root-simulations per second: roots x simulations
per search). Exits with status 3 when LightZero cannot be imported.
"""

import json
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

try:
    import numpy as np
    import torch
    from easydict import EasyDict
    import lzero
    from lzero.mcts.tree_search.mcts_ctree import MuZeroMCTSCtree
    from lzero.model.common import MZNetworkOutput
    from lzero.model.muzero_model_mlp import MuZeroModelMLP
except ImportError as e:  # pragma: no cover - reported by told bench
    print(f"lightzero_search_bench: cannot import {e.name}: {e} (use the LightZero environment: scripts/bootstrap.sh --lightzero)", file=sys.stderr)
    sys.exit(3)

torch.set_num_threads(1)


class ConstantModel(torch.nn.Module):
    """Returns precomputed outputs of the right shapes: the search's cost without a network."""

    def __init__(self, out):
        super().__init__()
        self.out = out

    def recurrent_inference(self, latent_state, action):
        n = latent_state.shape[0]
        o = self.out
        return MZNetworkOutput(o.value[:n], o.reward[:n], o.policy_logits[:n], o.latent_state[:n])


def main():
    req = json.load(sys.stdin)
    roots, sims, actions, searches = req["roots"], req["simulations"], req["actions"], req["searches"]
    model = MuZeroModelMLP(
        observation_shape=4, action_space_size=actions, latent_state_dim=128, self_supervised_learning_loss=True,
        discrete_action_encoding_type="one_hot", norm_type="BN",
    )
    model.eval()
    cfg = EasyDict(dict(num_simulations=sims, discount_factor=req["discount"], device="cpu", model=dict(support_scale=300, categorical_distribution=True)))
    mcts = MuZeroMCTSCtree(cfg)
    obs = torch.randn(roots, 4)
    with torch.no_grad():
        out = model.initial_inference(obs)
    latent = out.latent_state.detach().numpy()
    logits = out.policy_logits.detach().numpy().tolist()
    reward_roots = [0.0] * roots
    legal = [list(range(actions)) for _ in range(roots)]
    to_play = [-1] * roots

    def time_with(m):
        def one():
            r = MuZeroMCTSCtree.roots(roots, legal)
            r.prepare_no_noise(reward_roots, logits, to_play)
            mcts.search(r, m, latent, to_play)
        one()
        t0 = time.perf_counter()
        for _ in range(searches):
            one()
        return roots * sims * searches / (time.perf_counter() - t0)

    with torch.no_grad():
        # Enough rows for any leaf batch (one leaf per root per simulation).
        const = model.recurrent_inference(out.latent_state, torch.zeros(roots, dtype=torch.long))
    answer = {
        "versions": {"lightzero": getattr(lzero, "__version__", "unknown"), "torch": torch.__version__},
        "model": "LightZero MuZeroModelMLP as zoo/classic_control/cartpole/config/cartpole_muzero_config.py builds it (latent 128, one-hot actions, BN)",
        "model_params": sum(p.numel() for p in model.parameters()),
        "with_mlp_model_sims_per_s": time_with(model),
        "constant_model_sims_per_s": time_with(ConstantModel(const)),
    }
    print(json.dumps(answer))


if __name__ == "__main__":
    main()
