"""A DI-engine policy that runs told's Rust agents (tdmpc2, told, told-zero).

:class:`ToldPolicy` is registered in DI-engine's ``POLICY_REGISTRY`` as ``told``. One
:class:`lightzero_adapter._native.NativeAgent` serves the three modes:

- collect (``_forward_collect``): the agent's exploring action; during its seed phase the
  agent itself draws the random actions, as in ``told train``;
- learn (``_forward_learn``): every collected transition goes into the agent's own replay
  buffer (``observe``), followed by the updates the agent owes at that env step
  (``update(env_step)``: none in the seed phase, ``seed_steps`` updates at its end, then
  ``utd`` per env step). With one collector env and ``n_sample=1`` (what
  :mod:`lightzero_adapter.train` runs) the order of acting, storing and updating is exactly
  ``told train``'s;
- eval (``_forward_eval``): the deterministic action (policy mean / argmax, or MPPI).

Observations are LightZero's dicts (``observation``, ``action_mask``, ``to_play``,
``timestep``); ``timestep == 0`` marks an episode's first step (MPPI's warm start is reset).
Continuous actions are returned in [-1, 1]: the env maps them to its bounds (LightZero's
``act_scale``). The time limit is told apart from termination by ``info['terminated']`` where
the env gives it (every ``told_*`` env) and otherwise by the step count reaching
``episode_length`` (LightZero's own envs only say ``done``).

Config (``policy=dict(...)`` of a LightZero-style ``main_config``; ``default_config()`` lists
every key): ``algo``, ``preset``, ``overrides`` (``told train --set`` strings), ``seed``,
``episode_length``, ``device``, ``threads``, and ``model=dict(observation_shape,
action_space_size, continuous_action_space)`` as LightZero's configs name them.
"""

from __future__ import annotations

import json
import os
import tempfile
from typing import Any

import numpy as np
import torch
from ding.policy import Policy
from ding.utils import POLICY_REGISTRY

from . import _native

__all__ = ["ToldPolicy", "ALGOS"]

#: The agents this policy runs, and whether their actions are discrete.
ALGOS = {"tdmpc2": False, "told": True, "told-zero": True}


def _numpy(x: Any) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    return np.asarray(x)


class _NoModel(torch.nn.Module):
    """DI-engine wants a ``torch.nn.Module``; the agent's networks live in Rust (libtorch)."""

    def forward(self, *args: Any, **kwargs: Any) -> None:  # pragma: no cover (never called)
        raise RuntimeError("the told policy's networks live in its NativeAgent")


@POLICY_REGISTRY.register("told")
class ToldPolicy(Policy):
    """told's agents as a DI-engine policy (see the module docs)."""

    config = dict(
        type="told",
        cuda=False,
        on_policy=False,
        # (str) tdmpc2 (continuous actions) | told | told-zero (discrete actions)
        algo="tdmpc2",
        # (str) told's config preset (`told presets`), and `key=value` overrides on top
        preset="cpu",
        overrides=[],
        # (int) the agent's seed (its network init, random seed-phase actions, sampling)
        seed=0,
        # (int) the task's time limit T (discount, seed steps, and truncation for envs that only say `done`)
        episode_length=200,
        # (str) libtorch device of the agent: cpu | cuda | cuda:N
        device="cpu",
        # (int | None) the run's length in env steps, for the keys resolved from it
        # (visit_temperature_steps=0: told-zero's visit temperature anneals over the whole run)
        total_steps=None,
        # (str) the env's id, named in errors about its data (a NaN observation or reward)
        env_id="",
        # (int) libtorch threads (told runs one per run)
        threads=1,
        model=dict(observation_shape=3, action_space_size=1, continuous_action_space=True),
        # batch_size: DI-engine's learner asks for one; the agent samples its own (config key batch_size)
        learn=dict(batch_size=1, learner=dict(hook=dict(save_ckpt_after_iter=10**9, log_show_after_iter=10**9))),
        collect=dict(n_sample=1, unroll_len=1),
        eval=dict(),
    )

    # -- model ------------------------------------------------------------------------------

    def default_model(self) -> tuple[str, list[str]]:
        """Not used: :meth:`_create_model` builds the agent."""
        return "told_native", ["lightzero_adapter.policy"]

    def _create_model(self, cfg: Any, model: torch.nn.Module | None = None) -> torch.nn.Module:
        algo = str(cfg.algo)
        if algo not in ALGOS:
            raise ValueError(f"policy.algo {algo!r} is not one of {sorted(ALGOS)}")
        m = cfg.model
        continuous = bool(m.get("continuous_action_space", not ALGOS[algo]))
        if continuous == ALGOS[algo]:
            need = "a discrete" if ALGOS[algo] else "a continuous"
            raise ValueError(
                f"policy.algo {algo!r} needs {need} action space, but model.continuous_action_space is {continuous}: "
                f"use {'tdmpc2' if continuous else 'told or told-zero'}"
            )
        obs_dim = int(np.prod(m.observation_shape))
        torch.set_num_threads(int(cfg.get("threads", 1)))
        self._agent = _native.NativeAgent(
            algo, obs_dim, int(m.action_space_size), int(cfg.episode_length), int(cfg.seed),
            preset=str(cfg.preset), overrides=[str(o) for o in cfg.get("overrides", [])], device=str(cfg.device),
            total_steps=None if cfg.get("total_steps") is None else int(cfg.total_steps), env_id=str(cfg.get("env_id", "")),
        )
        self._obs_dim = obs_dim
        self._discrete = ALGOS[algo]
        self._episode_length = int(cfg.episode_length)
        return model if model is not None else _NoModel()

    @property
    def agent(self) -> _native.NativeAgent:
        """The Rust agent behind every mode."""
        return self._agent

    # -- learn ------------------------------------------------------------------------------

    def _init_learn(self) -> None:
        self._env_step = 0
        self._last_metrics: dict[str, float] = {}

    def _forward_learn(self, data: list[dict[str, Any]]) -> dict[str, Any]:
        """Stores each transition of ``data`` and makes the updates owed at its env step."""
        for t in data:
            obs = _numpy(t["obs"]).astype(np.float32).reshape(1, self._obs_dim)
            nxt = _numpy(t["next_obs"]).astype(np.float32).reshape(1, self._obs_dim)
            action = _numpy(t["action"])
            if self._discrete:
                action = action.astype(np.int64)
            self._agent.observe(obs, action, float(_numpy(t["reward"]).reshape(-1)[0]), nxt,
                                bool(t["terminated"]), bool(t["truncated"]))
            self._env_step += 1
            metrics = self._agent.update(self._env_step)
            if metrics is not None:
                self._last_metrics = {k: float(v) for k, v in json.loads(metrics).items() if isinstance(v, (int, float))}
        out = {k: self._last_metrics.get(k, 0.0) for k in self._monitor_vars_learn()}
        out["updates"] = float(self._agent.updates)
        out["env_step"] = float(self._env_step)
        return out

    def _monitor_vars_learn(self) -> list[str]:
        """The values each ``_forward_learn`` returns (DI-engine logs them)."""
        return ["updates", "env_step", "consistency_loss", "reward_loss", "value_loss", "total_loss",
                "grad_norm", "pi_loss", "pi_entropy", "pi_scale"]

    def _state_dict_learn(self) -> dict[str, Any]:
        """The agent's whole state (model, optimisers, replay buffer, counters) as files' bytes."""
        with tempfile.TemporaryDirectory() as d:
            self._agent.save(d)
            files = {}
            for root, _, names in os.walk(d):
                for n in names:
                    p = os.path.join(root, n)
                    with open(p, "rb") as f:
                        files[os.path.relpath(p, d)] = f.read()
        return {"told_agent_files": files, "env_step": self._env_step}

    def _load_state_dict_learn(self, state_dict: dict[str, Any]) -> None:
        """Restores a state made by :meth:`_state_dict_learn`."""
        if "told_agent_files" not in state_dict:
            raise ValueError(f"not a told policy state (keys {sorted(state_dict)}); it comes from _state_dict_learn")
        with tempfile.TemporaryDirectory() as d:
            for rel, data in state_dict["told_agent_files"].items():
                p = os.path.join(d, rel)
                os.makedirs(os.path.dirname(p), exist_ok=True)
                with open(p, "wb") as f:
                    f.write(data)
            self._agent.load(d)
        self._env_step = int(state_dict.get("env_step", 0))

    # -- collect ----------------------------------------------------------------------------

    def _init_collect(self) -> None:
        self._unroll_len = 1
        self._collect_rows: dict[int, np.ndarray] = {}

    def _act(self, data: dict[int, Any], rows: dict[int, np.ndarray], eval: bool) -> dict[int, Any]:
        """Acts for every env slot seen so far (a batched planner keeps one slot per env)."""
        t0 = {}
        for env_id, obs in data.items():
            o = _numpy(obs["observation"] if isinstance(obs, dict) else obs).astype(np.float32).reshape(-1)
            if o.size != self._obs_dim:
                raise ValueError(f"env {env_id}: observation of {o.size} values, the policy's model.observation_shape is {self._obs_dim}")
            rows[env_id] = o
            t0[env_id] = int(_numpy(obs["timestep"]).reshape(-1)[0]) == 0 if isinstance(obs, dict) else False
        ids = sorted(rows)
        batch = np.stack([rows[i] for i in ids]).astype(np.float32)
        actions = self._agent.act(batch, [t0.get(i, False) for i in ids], eval)
        out = {}
        for k, env_id in enumerate(ids):
            if env_id in data:
                a = np.array([actions[k]], dtype=np.int64) if self._discrete else np.asarray(actions[k], dtype=np.float32)
                out[env_id] = {"action": a}
        return out

    def _forward_collect(self, data: dict[int, Any], **kwargs: Any) -> dict[int, Any]:
        """The exploring action for each env in ``data``: ``{env_id: {'action': ...}}``."""
        return self._act(data, self._collect_rows, eval=False)

    def _process_transition(self, obs: Any, policy_output: dict[str, Any], timestep: Any) -> dict[str, Any]:
        """``<obs, action, reward, next_obs, terminated, truncated>`` of one env step."""
        info = timestep.info or {}
        done = bool(_numpy(timestep.done).reshape(-1)[0])
        if "terminated" in info:
            terminated = bool(_numpy(info["terminated"]).reshape(-1)[0])
        else:
            steps = int(_numpy(timestep.obs["timestep"]).reshape(-1)[0]) if isinstance(timestep.obs, dict) else 0
            terminated = done and steps < self._episode_length
        return {
            "obs": obs["observation"] if isinstance(obs, dict) else obs,
            "next_obs": timestep.obs["observation"] if isinstance(timestep.obs, dict) else timestep.obs,
            "action": policy_output["action"],
            "reward": timestep.reward,
            "done": done,
            "terminated": terminated,
            "truncated": done and not terminated,
        }

    def _get_train_sample(self, transitions: list[dict[str, Any]]) -> list[dict[str, Any]]:
        """The transitions themselves (the agent slices its own buffer)."""
        return list(transitions)

    def _reset_collect(self, data_id: list[int] | None = None) -> None:
        """Forgets the last observation of the given env slots (all when None)."""
        for i in list(self._collect_rows) if data_id is None else data_id:
            self._collect_rows.pop(i, None)

    # -- eval -------------------------------------------------------------------------------

    def _init_eval(self) -> None:
        self._eval_rows: dict[int, np.ndarray] = {}

    def _forward_eval(self, data: dict[int, Any]) -> dict[int, Any]:
        """The deterministic action for each env in ``data``: ``{env_id: {'action': ...}}``."""
        return self._act(data, self._eval_rows, eval=True)

    def _reset_eval(self, data_id: list[int] | None = None) -> None:
        """Forgets the last observation of the given env slots (all when None)."""
        for i in list(self._eval_rows) if data_id is None else data_id:
            self._eval_rows.pop(i, None)

    def __repr__(self) -> str:
        return f"ToldPolicy({self._agent!r})"
