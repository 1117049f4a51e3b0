"""LightZero's own algorithms on told's tasks, seeds and evaluation protocol: ``python -m lightzero_adapter.sez``.

    python -m lightzero_adapter.sez --env pendulum --seed 0 --max-env-step 10000 \\
        [--algo sampled_efficientzero|muzero|efficientzero|gumbel_muzero] [--eval-every 1000] [--eval-episodes 10] \\
        [--set PATH=VALUE ...] [--out DIR]

Runs LightZero's training loop (``lzero.entry.train_muzero``: its collector, evaluator,
game buffer, ``replay_ratio``-driven updates) with the zoo config of that task and algorithm
(``ZOO_CONFIGS``), changed only where told's protocol needs it, each change listed in
``run.json`` under ``changes``:

- the evaluator runs every ``eval_every`` env steps (and at step 0) with ``eval_episodes``
  episodes, one evaluator env per episode, instead of every ``eval_freq`` train iterations;
- where the task's episodes have a fixed length that divides ``eval_every`` (Pendulum: 200),
  a collect gathers exactly ``eval_every`` env steps (``n_episode`` = ``collector_env_num`` =
  ``eval_every / 200``), so evaluations land on the same env steps as ``told train``'s;
  otherwise the evaluation follows the first collect that reaches each multiple, at the env
  step it reached (the ``step`` column says which);
- CPU (``cuda=False``), envs in-process (``env_manager`` ``base``), no early stop
  (``stop_value`` inf).

The update-to-data ratio is LightZero's: ``replay_ratio`` updates per collected transition
(``update_per_collect`` None), measured and written to ``run.json`` (``updates``,
``env_steps``, ``update_to_data``). ``eval.csv`` has told's columns; the seeds are
LightZero's (collector envs ``seed + i`` with dynamic seeds, evaluator envs ``seed + i``
without, ``set_pkg_seed(seed)``).
"""

from __future__ import annotations

import argparse
import copy
import importlib
import logging
import math
import os
import sys
import time
from functools import partial
from pathlib import Path
from typing import Any

from .driver import add_run_options, drop_checkpoints, evaluation, open_run, run_command

__all__ = ["ZOO_CONFIGS", "EPISODE_LENGTH", "TASK_CHANGES", "zoo_config", "run", "parse_changes", "main"]

#: (task, algorithm) -> LightZero 0.2.0's zoo config module.
ZOO_CONFIGS: dict[tuple[str, str], str] = {
    ("pendulum", "sampled_efficientzero"): "zoo.classic_control.pendulum.config.pendulum_cont_sampled_efficientzero_config",
    ("pendulum", "muzero"): "zoo.classic_control.pendulum.config.pendulum_cont_disc_muzero_config",
    ("pendulum", "efficientzero"): "zoo.classic_control.pendulum.config.pendulum_cont_disc_efficientzero_config",
    ("bipedalwalker", "sampled_efficientzero"): "zoo.box2d.bipedalwalker.config.bipedalwalker_cont_sampled_efficientzero_config",
    ("bipedalwalker", "efficientzero"): "zoo.box2d.bipedalwalker.config.bipedalwalker_cont_disc_efficientzero_config",
    ("cartpole", "sampled_efficientzero"): "zoo.classic_control.cartpole.config.cartpole_sampled_efficientzero_config",
    ("cartpole", "muzero"): "zoo.classic_control.cartpole.config.cartpole_muzero_config",
    ("cartpole", "efficientzero"): "zoo.classic_control.cartpole.config.cartpole_efficientzero_config",
    ("cartpole-v1", "muzero"): "zoo.classic_control.cartpole.config.cartpole_muzero_config",
    ("cartpole-v1", "efficientzero"): "zoo.classic_control.cartpole.config.cartpole_efficientzero_config",
    ("cartpole-v1", "gumbel_muzero"): "zoo.classic_control.cartpole.config.cartpole_gumbel_muzero_config",
    ("cartpole", "gumbel_muzero"): "zoo.classic_control.cartpole.config.cartpole_gumbel_muzero_config",
}
#: Tasks the zoo has no config of its own for: the zoo config of a sibling task, run on told's
#: env of the task (``told_cartpole`` with ``env_id`` CartPole-v1: the zoo's CartPole env is
#: v0, 200 steps; v1 runs to 500). Applied first and listed in ``run.json``'s ``changes``.
TASK_CHANGES: dict[str, dict[str, Any]] = {
    "cartpole-v1": {
        "env.env_id": "CartPole-v1",
        "create.env.type": "told_cartpole",
        "create.env.import_names": ["lightzero_adapter.ding_envs"],
    },
}
#: Fixed episode lengths (tasks that never terminate early).
EPISODE_LENGTH = {"pendulum": 200}
_ALIASES = {"sez": "sampled_efficientzero", "mz": "muzero", "ez": "efficientzero", "gmz": "gumbel_muzero"}
_GAME_BUFFERS = {
    "muzero": "MuZeroGameBuffer",
    "efficientzero": "EfficientZeroGameBuffer",
    "sampled_efficientzero": "SampledEfficientZeroGameBuffer",
    "gumbel_muzero": "GumbelMuZeroGameBuffer",
}


def zoo_config(env: str, algo: str) -> tuple[Any, Any, str]:
    """``(main_config, create_config, module)`` of LightZero's zoo config for a task and algorithm (deep copies).

    Raises:
        ValueError: no zoo config for that pair (the valid pairs are named).
    """
    algo = _ALIASES.get(algo, algo)
    key = (env, algo)
    if key not in ZOO_CONFIGS:
        pairs = ", ".join(f"--env {e} --algo {a}" for e, a in sorted(ZOO_CONFIGS))
        raise ValueError(f"no LightZero zoo config for --env {env} --algo {algo}; the pairs are: {pairs}")
    mod = importlib.import_module(ZOO_CONFIGS[key])
    return copy.deepcopy(mod.main_config), copy.deepcopy(mod.create_config), ZOO_CONFIGS[key]


def run(env: str, seed: int, max_env_step: int, out: str | os.PathLike[str], algo: str = "sampled_efficientzero",
        eval_every: int = 1000, eval_episodes: int = 10, overwrite: bool = False,
        quiet: bool = False, changes: dict[str, Any] | None = None) -> list[dict[str, float]]:
    """One LightZero run on told's protocol (see the module docs); returns the eval rows written.

    ``changes``: further changes to the zoo config, ``{"policy.num_simulations": 8, ...}``
    (``create.``-prefixed paths change ``create_config``), applied after the protocol's and
    listed with them in ``run.json``.
    """
    extra_changes = dict(changes or {})
    import torch
    from ding.config import compile_config
    from ding.envs import create_env_manager, get_vec_env_setting
    from ding.policy import create_policy
    from ding.rl_utils import get_epsilon_greedy_fn
    from ding.utils import set_pkg_seed
    from ding.worker import BaseLearner
    from lzero import mcts
    from lzero.entry.utils import calculate_update_per_collect, random_collect
    from lzero.policy import visit_count_temperature
    from lzero.policy.random_policy import LightZeroRandomPolicy
    from lzero.worker import MuZeroCollector, MuZeroEvaluator


    if eval_every < 1 or eval_episodes < 1 or max_env_step < 0:
        raise ValueError("--eval-every and --eval-episodes must be positive and --max-env-step non-negative")
    algo = _ALIASES.get(algo, algo)
    main_cfg, create_cfg, module = zoo_config(env, algo)
    out = Path(out)
    changes: dict[str, Any] = {}

    def change(path: str, value: Any) -> None:
        node = main_cfg if not path.startswith("create.") else create_cfg
        keys = path.removeprefix("create.").split(".")
        for k in keys[:-1]:
            node = node.setdefault(k, {})
        changes[path] = {"zoo": node.get(keys[-1], None), "here": value}
        node[keys[-1]] = value

    for path, value in TASK_CHANGES.get(env, {}).items():
        change(path, value)
    change("policy.cuda", False)
    change("env.evaluator_env_num", eval_episodes)
    change("env.n_evaluator_episode", eval_episodes)
    change("policy.evaluator_env_num", eval_episodes)
    change("env.stop_value", math.inf)
    change("create.env_manager.type", "base")
    change("env.manager", {"shared_memory": False})
    ep_len = EPISODE_LENGTH.get(env)
    if ep_len is not None and eval_every % ep_len == 0:
        k = eval_every // ep_len
        change("env.collector_env_num", k)
        change("policy.collector_env_num", k)
        change("policy.n_episode", k)
    for path, value in extra_changes.items():
        change(path, value)
    # DI-engine writes its logs and checkpoints under "./" + exp_name: relative to the working
    # directory, so that they land in the run folder wherever it is
    main_cfg.exp_name = os.path.relpath(out / "lightzero")

    if quiet:
        logging.getLogger().setLevel(logging.WARNING)
    main_cfg.policy.device = "cpu"
    cfg = compile_config(main_cfg, seed=seed, env=None, auto=True, create_cfg=create_cfg, save_cfg=True)
    GameBuffer = getattr(mcts, _GAME_BUFFERS[algo])  # noqa: N806 (a class)
    env_fn, collector_env_cfg, evaluator_env_cfg = get_vec_env_setting(cfg.env)
    collector_env = create_env_manager(cfg.env.manager, [partial(env_fn, cfg=c) for c in collector_env_cfg])
    evaluator_env = create_env_manager(cfg.env.manager, [partial(env_fn, cfg=c) for c in evaluator_env_cfg])
    collector_env.seed(cfg.seed)
    evaluator_env.seed(cfg.seed, dynamic_seed=False)
    set_pkg_seed(cfg.seed, use_cuda=False)
    torch.set_num_threads(1)

    policy = create_policy(cfg.policy, enable_field=["learn", "collect", "eval"])
    learner = BaseLearner(cfg.policy.learn.learner, policy.learn_mode, None, exp_name=cfg.exp_name)
    pc = cfg.policy
    replay_buffer = GameBuffer(pc)
    collector = MuZeroCollector(env=collector_env, policy=policy.collect_mode, tb_logger=None,
                                exp_name=cfg.exp_name, policy_config=pc)
    evaluator = MuZeroEvaluator(eval_freq=pc.eval_freq, n_evaluator_episode=cfg.env.n_evaluator_episode,
                                stop_value=cfg.env.stop_value, env=evaluator_env, policy=policy.eval_mode,
                                tb_logger=None, exp_name=cfg.exp_name, policy_config=pc)
    header = {
        "algo": f"lightzero:{algo}", "entry": "lightzero_adapter.sez", "env": cfg.env.get("env_id", env),
        "task": env, "zoo_config": module, "changes": changes,
        "protocol": {"max_env_step": max_env_step, "eval_every": eval_every, "eval_episodes": eval_episodes},
        "replay_ratio": pc.get("replay_ratio"), "update_per_collect": pc.get("update_per_collect"),
        "num_simulations": pc.get("num_simulations"), "batch_size": pc.batch_size,
        "lightzero_version": _version("lightzero"), "ding_version": _version("DI-engine"),
        "main_config": main_cfg, "create_config": create_cfg,
    }
    rundir = open_run(out, header, seed, overwrite=overwrite)

    def evaluate() -> None:
        _, info = evaluator.eval(None, learner.train_iter, collector.envstep)
        evaluation(rundir, collector.envstep, info, learner.train_iter, "LightZero", quiet)
        rundir.set("updates", learner.train_iter)

    learner.call_hook("before_run")
    t0 = time.monotonic()
    try:
        if pc.random_collect_episode_num > 0:
            random_collect(pc, policy, LightZeroRandomPolicy, collector, collector_env, replay_buffer)
        evaluate()
        next_eval = eval_every
        while collector.envstep < max_env_step:
            kwargs: dict[str, Any] = {
                "temperature": visit_count_temperature(pc.manual_temperature_decay, pc.fixed_temperature_value,
                                                       pc.threshold_training_steps_for_final_temperature,
                                                       trained_steps=learner.train_iter),
            }
            if pc.eps.eps_greedy_exploration_in_collect:
                kwargs["epsilon"] = get_epsilon_greedy_fn(start=pc.eps.start, end=pc.eps.end, decay=pc.eps.decay,
                                                          type_=pc.eps.type)(collector.envstep)
            else:
                kwargs["epsilon"] = 0.0
            new_data = collector.collect(train_iter=learner.train_iter, policy_kwargs=kwargs)
            update_per_collect = calculate_update_per_collect(cfg, new_data)
            replay_buffer.push_game_segments(new_data)
            replay_buffer.remove_oldest_data_to_fit()
            for _ in range(update_per_collect):
                if replay_buffer.get_num_of_transitions() <= pc.batch_size:
                    break  # as train_muzero: too few transitions for a batch yet
                train_data = replay_buffer.sample(pc.batch_size, policy)
                log_vars = learner.train(train_data, collector.envstep)
                if pc.use_priority:
                    replay_buffer.update_priority(train_data, log_vars[0]["value_priority_orig"])
            if collector.envstep >= next_eval or collector.envstep >= max_env_step:
                evaluate()
                while next_eval <= collector.envstep:
                    next_eval += eval_every
    except BaseException as e:
        rundir.finish(f"failed: {e!r}")
        raise
    finally:
        learner.call_hook("after_run")
        collector_env.close()
        evaluator_env.close()
        drop_checkpoints(cfg.exp_name)
    steps = collector.envstep
    rundir.set("updates", learner.train_iter)
    rundir.set("env_steps", steps)
    rundir.set("update_to_data", round(learner.train_iter / steps, 4) if steps else None)
    rundir.set("train_wall_s", round(time.monotonic() - t0, 3))
    rundir.finish("complete")
    return rundir.rows


def _version(dist: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(dist)
    except PackageNotFoundError:
        return None


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module docs)."""
    ap = argparse.ArgumentParser(prog="python -m lightzero_adapter.sez", description=__doc__.split("\n\n")[0])
    ap.add_argument("--env", required=True, choices=sorted({e for e, _ in ZOO_CONFIGS}), help="the task")
    ap.add_argument("--algo", default="sampled_efficientzero",
                    help="sampled_efficientzero (sez, default), muzero (mz), efficientzero (ez) or gumbel_muzero (gmz)")
    ap.add_argument("--seed", type=int, default=0, help="run seed (default 0)")
    ap.add_argument("--max-env-step", type=int, required=True, help="env steps to collect")
    ap.add_argument("--eval-every", type=int, default=1000, help="evaluate every this many env steps (default 1000)")
    ap.add_argument("--eval-episodes", type=int, default=10, help="episodes per evaluation (default 10)")
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                    help="a further change to the zoo config, e.g. policy.replay_ratio=1.0 (the value read as JSON, "
                         "else as a string; create.-prefixed paths change create_config); listed in run.json's changes")
    add_run_options(ap, "results/tmp/sez/<env>_<algo>/seed_<S>")
    a = ap.parse_args(argv)
    try:
        changes = parse_changes(a.set)
    except ValueError as e:
        print(f"lightzero_adapter.sez: {e}", file=sys.stderr)
        return 2
    algo = _ALIASES.get(a.algo, a.algo)
    out = a.out or os.path.join("results", "tmp", "sez", f"{a.env}_{algo}", f"seed_{a.seed}")
    return run_command("lightzero_adapter.sez", out, lambda: run(a.env, a.seed, a.max_env_step, out, algo, a.eval_every,
                                                                  a.eval_episodes, a.overwrite, a.quiet, changes))


def parse_changes(items: list[str]) -> dict[str, Any]:
    """``["policy.replay_ratio=1.0", ...]`` as ``{"policy.replay_ratio": 1.0}``: each value read as JSON, else kept as a string.

    Raises:
        ValueError: an item without ``=`` or with an empty path.
    """
    import json

    out: dict[str, Any] = {}
    for item in items:
        path, sep, raw = item.partition("=")
        if not sep or not path.strip():
            raise ValueError(f"--set expects PATH=VALUE (e.g. policy.replay_ratio=1.0), got {item!r}")
        try:
            out[path.strip()] = json.loads(raw)
        except json.JSONDecodeError:
            out[path.strip()] = raw
    return out


if __name__ == "__main__":
    sys.exit(main())
