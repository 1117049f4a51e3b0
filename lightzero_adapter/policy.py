"""A DI-engine policy that runs told's Rust agents (tdmpc2, told, told-zero).

:class:`ToldPolicy` is registered in DI-engine's ``POLICY_REGISTRY`` as ``told`` (and
``told_command``, the command-mode class DI-engine's ``serial_pipeline`` asks for). One
:class:`lightzero_adapter._native.NativeAgent` serves the three modes:

- collect (``_forward_collect``): the agent's exploring action; during its seed phase the
  agent itself draws the random actions, as in ``told train``;
- storing (``_get_train_sample``, called by DI-engine's collector once for every stretch of
  transitions it has collected): **the agent's own replay buffer owns the data**. Each env step
  reaches ``get_train_sample`` exactly once, so that is where it is stored (``observe``); the
  agent samples its own batches from that buffer (TD-MPC2's horizon-long sequences, TOLD-ZERO's
  n-step targets), which DI-engine's replay buffer cannot give. What ``get_train_sample``
  returns goes on to DI-engine's buffer, which the agent never reads (the default config keeps
  it small);
- learn (``_forward_learn``): the updates the agent owes at the env steps stored so far
  (``update(env_step)``: none in the seed phase, ``seed_steps`` updates at its end, then ``utd``
  per env step). The batch DI-engine samples from its buffer and passes in is not read, so a
  replayed sample is never stored twice, and the number of updates follows told's schedule
  whatever DI-engine's ``update_per_collect`` is (a second call at the same env step makes
  none). With one collector env and ``n_sample=1`` (what :mod:`lightzero_adapter.train` runs)
  the order of acting, storing and updating is exactly ``told train``'s; under
  ``serial_pipeline`` with several collector envs, whole episodes are stored as they end
  (``traj_len_inf=True``, the default here) and the updates they owe follow each collect, the
  usual off-policy order of DI-engine;
- eval (``_forward_eval``): the deterministic action (policy mean / argmax, or MPPI).

The agent's buffer stores episodes contiguously: a stretch that does not continue the open
episode (another env's, when ``traj_len_inf`` is off with several collector envs) is a
RuntimeError naming the fix.

Observations are LightZero's dicts (``observation``, ``action_mask``, ``to_play``,
``timestep``); ``timestep == 0`` marks an episode's first step (MPPI's warm start is reset).
Continuous actions are returned in [-1, 1]: the env maps them to its bounds (LightZero's
``act_scale``). The time limit is told apart from termination by ``info['terminated']`` where
the env gives it (every ``told_*`` env) and otherwise by the step count reaching
``episode_length`` (LightZero's own envs only say ``done``).

Config (``policy=dict(...)`` of a LightZero-style or DI-engine ``main_config``;
``default_config()`` lists every key): ``algo``, ``preset``, ``overrides`` (``told train --set``
strings), ``seed``, ``episode_length``, ``device``, ``threads``, ``model=dict(observation_shape,
action_space_size, continuous_action_space)`` as LightZero's configs name them, and the sections
DI-engine's ``serial_pipeline`` reads (``learn``, ``collect``, ``eval``, ``other.replay_buffer``,
``priority``), complete in the defaults.
"""

from __future__ import annotations

import json
import os
import tempfile
from typing import Any

import numpy as np
import torch
from ding.policy import Policy
from ding.policy.command_mode_policy_instance import DummyCommandModePolicy
from ding.utils import POLICY_REGISTRY

from . import _native

__all__ = ["ToldPolicy", "ToldCommandModePolicy", "ALGOS"]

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
        # (bool) no prioritised replay in DI-engine's buffer (the agent samples its own)
        priority=False,
        priority_IS_weight=False,
        # (bool) DI-engine's collector hands whole episodes to get_train_sample, so that several
        # collector envs store contiguous episodes (lightzero_adapter.train, one env and one step
        # per collect, turns it off)
        traj_len_inf=True,
        # batch_size: DI-engine's learner asks for one; the agent samples its own (config key
        # batch_size). update_per_collect: the learner's calls per collect; the first one makes
        # every update owed, the others none.
        learn=dict(
            update_per_collect=1,
            batch_size=1,
            learner=dict(hook=dict(save_ckpt_after_iter=10**9, log_show_after_iter=10**9)),
        ),
        collect=dict(n_sample=1, unroll_len=1),
        eval=dict(evaluator=dict(eval_freq=1000)),
        # DI-engine's replay buffer: a pass-through the agent never reads
        other=dict(replay_buffer=dict(replay_buffer_size=64)),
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
        self._env_step = 0  # transitions stored in the agent's buffer
        self._updated_to = 0  # the env step whose updates were made last
        self._open_next_obs: np.ndarray | None = None  # the open episode's last next_obs
        return model if model is not None else _NoModel()

    @property
    def agent(self) -> _native.NativeAgent:
        """The Rust agent behind every mode."""
        return self._agent

    # -- learn ------------------------------------------------------------------------------

    def _init_learn(self) -> None:
        self._last_metrics: dict[str, float] = {}
        # DI-engine's learner and serial_pipeline read these attributes
        self._priority = bool(self._cfg.get("priority", False))
        self._priority_IS_weight = bool(self._cfg.get("priority_IS_weight", False))
        if self._priority:
            raise ValueError("policy.priority=True: the told policy samples its own buffer; DI-engine's prioritised replay does not apply")

    @property
    def env_steps_stored(self) -> int:
        """Transitions stored in the agent's replay buffer through ``get_train_sample``."""
        return self._env_step

    def _forward_learn(self, data: Any) -> dict[str, Any]:
        """The updates the agent owes at the env steps stored so far; ``data`` (DI-engine's
        sample) is not read: the agent samples its own buffer (see the module docs)."""
        # the agent's schedule is per env step (the seed-phase burst at its last step, then utd
        # per step): every step stored since the last call, in order
        while self._updated_to < self._env_step:
            self._updated_to += 1
            metrics = self._agent.update(self._updated_to)
            if metrics is not None:
                self._last_metrics = {k: float(v) for k, v in json.loads(metrics).items() if isinstance(v, (int, float))}
        out = {k: self._last_metrics.get(k, 0.0) for k in self._monitor_vars_learn()}
        out["updates"] = float(self._agent.updates)
        out["env_step"] = float(self._env_step)
        return out

    def _store(self, t: dict[str, Any]) -> None:
        """One transition into the agent's buffer, refusing one that breaks the open episode."""
        obs = _numpy(t["obs"]).astype(np.float32).reshape(1, self._obs_dim)
        nxt = _numpy(t["next_obs"]).astype(np.float32).reshape(1, self._obs_dim)
        if self._open_next_obs is not None and not np.array_equal(obs, self._open_next_obs):
            raise RuntimeError(
                f"told policy: a transition at env step {self._env_step} does not continue the open episode "
                "(its obs is not the last next_obs): stretches of several envs' episodes interleave. The agent's "
                "buffer stores whole episodes: set policy.traj_len_inf=True (DI-engine's collector then hands "
                "whole episodes to get_train_sample) or collect with one env"
            )
        action = _numpy(t["action"])
        if self._discrete:
            action = action.astype(np.int64)
        terminated, truncated = bool(t["terminated"]), bool(t["truncated"])
        self._agent.observe(obs, action, float(_numpy(t["reward"]).reshape(-1)[0]), nxt, terminated, truncated)
        self._env_step += 1
        self._open_next_obs = None if terminated or truncated else nxt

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
        return {"told_agent_files": files, "env_step": self._env_step, "updated_to": self._updated_to}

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
        self._updated_to = int(state_dict.get("updated_to", self._env_step))
        self._open_next_obs = None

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
        """Stores each transition in the agent's buffer (the one place every env step passes
        once) and returns them, for DI-engine's buffer, which the agent does not read.

        Raises:
            RuntimeError: the transitions do not continue the open episode (see the module docs).
        """
        for t in transitions:
            self._store(t)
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


@POLICY_REGISTRY.register("told_command")
class ToldCommandModePolicy(ToldPolicy, DummyCommandModePolicy):
    """The ``told`` policy with DI-engine's command mode (no settings to pass between workers),
    which ``ding.entry.serial_pipeline`` creates as ``<policy type>_command``."""
