"""The official TD-MPC2 code's update and MPPI action, timed on one CPU thread.

Called by `told bench tdmpc2 --official-src DIR` (not by hand; the binary carries this file):
reads one JSON request on stdin and prints one JSON answer on stdout.

DIR is a checkout of nicklashansen/tdmpc2 that the user provides. Its `tdmpc2/tdmpc2.py` and
`tdmpc2/common/*.py` are copied to a temporary folder and patched for the CPU there (the
checkout is not touched): the device `cuda:0` becomes `cpu`, Adam's `capturable=True` (a
CUDA-graph setting) `capturable=False`, and the world model is not moved with `.to(device)`
after it is built (it is built on the CPU already; with torch 2.13 the move fails on the Q
ensemble's meta-tensor template module). Nothing else changes: its modules, the Q ensemble under
tensordict's `from_modules` and `torch.vmap`, eager autograd (`compile: false`), torch.optim.Adam
and `_plan` run as written. The config is the official `config.yaml`'s defaults with the keys
told's config shares overridden by the request (model sizes, batch, horizon, MPPI settings,
...), and what `parse_cfg` derives for a single state-observation task filled in by hand (hydra
is not needed). The batch comes from a stand-in for the replay buffer that returns random
tensors of the right shapes, as told's bench fills its buffer with a random episode.

Request: {"src": DIR, "obs_dim", "action_dim", "episode_length", "updates", "actions",
          "presets": [{"name", "config": {told's config keys and values}}]}
Answer:  {"versions": {...}, "commit": str or null, "results": [{"preset", "num_params",
          "update_ms", "mppi_action_ms"}]}
Exits with status 3 when torch or tensordict cannot be imported, 4 when DIR is not a checkout.
"""

import contextlib
import dataclasses
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

try:
    import torch
    import tensordict
except ImportError as e:  # pragma: no cover - reported by told bench
    print(f"official_tdmpc2_bench: cannot import {e.name}: {e} (scripts/bootstrap.sh installs tensordict with the test-only packages)", file=sys.stderr)
    sys.exit(3)

torch.set_num_threads(1)

# The official config.yaml's values for the keys the agent reads (single task, state observations).
DEFAULTS = dict(
    task="pendulum-swingup", obs="state", episodic=False, batch_size=256, reward_coef=0.1, value_coef=0.1,
    termination_coef=1, consistency_coef=20, rho=0.5, lr=3e-4, enc_lr_scale=0.3, grad_clip_norm=20, tau=0.01,
    discount_denom=5, discount_min=0.95, discount_max=0.995, mpc=True, iterations=6, num_samples=512, num_elites=64,
    num_pi_trajs=24, horizon=3, min_std=0.05, max_std=2, temperature=0.5, log_std_min=-10, log_std_max=2,
    entropy_coef=1e-4, num_bins=101, vmin=-10, vmax=10, num_enc_layers=2, enc_dim=256, num_channels=32, mlp_dim=512,
    latent_dim=512, task_dim=0, num_q=5, dropout=0.01, simnorm_dim=8, compile=False, seed=1, multitask=False,
)


def patched_copy(src: Path) -> Path:
    pkg = src / "tdmpc2"
    if not (pkg / "tdmpc2.py").is_file() or not (pkg / "common" / "world_model.py").is_file():
        print(f"official_tdmpc2_bench: {src} is not a checkout of nicklashansen/tdmpc2 (no tdmpc2/tdmpc2.py and tdmpc2/common/world_model.py)", file=sys.stderr)
        sys.exit(4)
    dst = Path(tempfile.mkdtemp(prefix="told-official-"))
    shutil.copytree(pkg / "common", dst / "common", ignore=shutil.ignore_patterns("buffer.py", "parser.py", "logger.py", "__pycache__"))
    shutil.copy(pkg / "tdmpc2.py", dst / "tdmpc2.py")
    for f in [dst / "tdmpc2.py", *sorted((dst / "common").glob("*.py"))]:
        text = f.read_text()
        text = text.replace("'cuda:0'", "'cpu'").replace('"cuda:0"', '"cpu"').replace("capturable=True", "capturable=False")
        f.write_text(text.replace("WorldModel(cfg).to(self.device)", "WorldModel(cfg)"))
    return dst


def make_cfg(values: dict) -> Any:
    fields = [(k, Any, dataclasses.field(default_factory=lambda v=v: v)) for k, v in values.items()]
    cls = dataclasses.make_dataclass("Config", fields)
    cls.get = lambda self, key, default=None: getattr(self, key, default)
    return cls()


class RandomBuffer:
    """What `TDMPC2.update` reads of the replay buffer: one batch of H + 1 observations."""

    def __init__(self, cfg):
        self.cfg = cfg

    def sample(self):
        c, h, b = self.cfg, self.cfg.horizon, self.cfg.batch_size
        obs = torch.rand(h + 1, b, c.obs_shape["state"][0])
        action = torch.rand(h, b, c.action_dim) * 2 - 1
        reward = -torch.ones(h, b, 1)
        terminated = torch.zeros(h, b, 1)
        return obs, action, reward, terminated, None


def timed(f, n):
    f()  # warm-up
    t0 = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - t0) / n


def main():
    # The official code prints as it builds an agent; stdout carries only the answer.
    out = sys.stdout
    with contextlib.redirect_stdout(sys.stderr):
        answer = run(json.load(sys.stdin))
    print(json.dumps(answer), file=out)


def run(req):
    src = Path(req["src"])
    sys.path.insert(0, str(patched_copy(src)))
    from tdmpc2 import TDMPC2  # noqa: E402 (the patched copy)

    commit = subprocess.run(["git", "-C", str(src), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip() or None
    results = []
    for p in req["presets"]:
        values = dict(DEFAULTS)
        values.update({k: v for k, v in p["config"].items() if k in DEFAULTS and k not in ("task", "obs", "seed", "compile", "multitask", "task_dim")})
        values.update(
            obs_shape={"state": (req["obs_dim"],)}, action_dim=req["action_dim"], episode_length=req["episode_length"],
            seed_steps=max(1000, 5 * req["episode_length"]), bin_size=(values["vmax"] - values["vmin"]) / (values["num_bins"] - 1),
            tasks=[values["task"]], task_title="Pendulum Swingup", mpc=True, compile=False,
        )
        cfg = make_cfg(values)
        torch.manual_seed(0)
        agent = TDMPC2(cfg)
        buffer = RandomBuffer(cfg)
        obs = torch.rand(req["obs_dim"])
        update = timed(lambda: agent.update(buffer), req["updates"])
        act = timed(lambda: agent.act(obs, t0=False), req["actions"])
        params = agent.model.total_params  # the official count of learnable parameters
        results.append({"preset": p["name"], "num_params": params, "update_ms": update * 1e3, "mppi_action_ms": act * 1e3})
        print(f"official {p['name']}: update {update * 1e3:.1f} ms, MPPI action {act * 1e3:.1f} ms", file=sys.stderr)
    versions = {"torch": torch.__version__, "tensordict": tensordict.__version__}
    return {"versions": versions, "commit": commit, "results": results}


if __name__ == "__main__":
    main()
