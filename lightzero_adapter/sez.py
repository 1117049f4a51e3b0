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
``env_steps``, ``update_to_data``). ``eval.csv`` has told's columns (``updates``: the
learner's iterations at each evaluation), ``train.jsonl`` a line a training episode (its number,
the env step of the collect that finished it, the learner's iterations then); the seeds are LightZero's (collector envs
``seed + i`` with dynamic seeds, evaluator envs ``seed + i`` without, ``set_pkg_seed(seed)``).

After every evaluation the run saves what it needs to go on (``lightzero/resume.pt``, replaced
atomically): the learner's model, target model, optimiser and learning-rate schedule, the
target network's update count, the learner's iteration, the replay buffer, the collector's
counters and its envs as they stand, and the Python, NumPy and torch random states.
``--resume`` goes on from it (the rows after it are computed again); it refuses a state saved
by a run of another task, algorithm, seed, protocol or config change. The state is removed when
the run completes.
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


#: Where a run keeps the state it resumes from, inside its ``lightzero`` folder.
RESUME_STATE = "resume.pt"


def run(env: str, seed: int, max_env_step: int, out: str | os.PathLike[str], algo: str = "sampled_efficientzero",
        eval_every: int = 1000, eval_episodes: int = 10, overwrite: bool = False,
        quiet: bool = False, changes: dict[str, Any] | None = None, resume: bool = False) -> list[dict[str, float]]:
    """One LightZero run on told's protocol (see the module docs); returns the eval rows written.

    ``changes``: further changes to the zoo config, ``{"policy.num_simulations": 8, ...}``
    (``create.``-prefixed paths change ``create_config``), applied after the protocol's and
    listed with them in ``run.json``. ``resume``: go on from the state the run in ``out`` saved
    at its last evaluation.

    Raises:
        FileNotFoundError: ``resume`` and ``out`` holds no saved state.
        ValueError: ``resume`` and the saved state is another run's.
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
    state_path = out / "lightzero" / RESUME_STATE
    identity = {"algo": algo, "env": env, "seed": seed, "max_env_step": max_env_step, "eval_every": eval_every,
                "eval_episodes": eval_episodes, "changes": {k: v["here"] for k, v in changes.items()}}
    saved = _load_state(state_path, identity) if resume else None

    if quiet:
        logging.getLogger().setLevel(logging.WARNING)
    main_cfg.policy.device = "cpu"
    # A resumed run keeps writing DI-engine's logs where they are (a fresh one into a folder that
    # has them gets a new, dated one, as DI-engine does).
    cfg = compile_config(main_cfg, seed=seed, env=None, auto=True, create_cfg=create_cfg, save_cfg=True,
                         renew_dir=saved is None)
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
    if saved is not None:
        rundir = open_run(out, header, seed, resume_at=saved["step"])
        replay_buffer = saved["replay_buffer"]
        _restore(saved, policy, learner, collector, collector_env)
        next_eval, wall_before = saved["next_eval"], saved["wall_s"]
    else:
        rundir = open_run(out, header, seed, overwrite=overwrite)
        next_eval, wall_before = eval_every, 0.0
    t0 = time.monotonic()

    def wall() -> float:
        # the run's training wall time: what the saved state had, and this process's since
        return wall_before + time.monotonic() - t0

    def save() -> None:
        _save_state(state_path, identity, collector.envstep, next_eval, wall(), policy, learner, collector,
                    collector_env, replay_buffer)

    def evaluate() -> None:
        _, info = evaluator.eval(None, learner.train_iter, collector.envstep)
        wall_s = round(wall(), 3)
        evaluation(rundir, collector.envstep, info, learner.train_iter, "LightZero", quiet, wall_s=wall_s)
        rundir.set("updates", learner.train_iter)

    logged = [collector._total_episode_count]

    def log_episodes() -> None:
        # train.jsonl: an `episode` line per episode a collect finished, at its last env step
        # (what told train logs at each episode end; `claims.episodes_before` counts them)
        for episode in range(logged[0], collector._total_episode_count):
            rundir.train({"episode": episode, "step": collector.envstep, "updates": learner.train_iter})
        logged[0] = collector._total_episode_count

    learner.call_hook("before_run")
    try:
        if saved is None:
            if pc.random_collect_episode_num > 0:
                random_collect(pc, policy, LightZeroRandomPolicy, collector, collector_env, replay_buffer)
                log_episodes()
            evaluate()
            save()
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
            log_episodes()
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
                if collector.envstep < max_env_step:
                    save()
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
    rundir.set("train_wall_s", round(wall(), 3))
    rundir.finish("complete")
    state_path.unlink(missing_ok=True)
    return rundir.rows


#: What of the collector's env manager a resume builds afresh (its env factories, reference env
#: and config) rather than saves: the rest (the envs as they stand, their states, seeds, episode
#: counts and ready observations) is saved and put back.
_ENV_MANAGER_REBUILT = ("_env_fn", "_env_ref", "_cfg")

#: The collector's counters a resume restores (the rest of its state is made afresh by each collect).
_COLLECTOR_FIELDS = ("_total_envstep_count", "_total_episode_count", "_total_duration", "_last_train_iter",
                     "_env_info", "_episode_info")


def _save_state(path: Path, identity: dict[str, Any], step: int, next_eval: int, wall_s: float, policy: Any,
                learner: Any, collector: Any, collector_env: Any, replay_buffer: Any) -> None:
    """Writes what a resume needs (see the module docs) to ``path``, atomically."""
    import random

    import numpy as np
    import torch

    state = {
        "identity": identity, "step": step, "next_eval": next_eval, "wall_s": wall_s,
        "learn": policy._state_dict_learn(),
        "target_update_count": getattr(policy._target_model, "_update_count", None),
        "lr_scheduler": policy.lr_scheduler.state_dict() if hasattr(policy, "lr_scheduler") else None,
        "train_iter": learner.train_iter,
        "collector": {k: copy.deepcopy(getattr(collector, k)) for k in _COLLECTOR_FIELDS},
        "collector_env": {k: v for k, v in vars(collector_env).items() if k not in _ENV_MANAGER_REBUILT},
        "replay_buffer": replay_buffer,
        "rng": {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".tmp.{os.getpid()}")
    torch.save(state, tmp)
    os.replace(tmp, path)


def _load_state(path: Path, identity: dict[str, Any]) -> dict[str, Any]:
    """The state saved at ``path``, checked to be the run ``identity`` describes.

    Raises:
        FileNotFoundError: there is none.
        ValueError: it is another run's (the first difference named).
    """
    import torch

    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist: the run saved no state to resume from; "
                                "start it over with --overwrite")
    saved = torch.load(path, weights_only=False)
    have = saved.get("identity", {})
    for key in sorted(set(identity) | set(have)):
        if have.get(key) != identity.get(key):
            raise ValueError(f"{path} is the state of another run ({key}: {have.get(key)!r} there, {identity.get(key)!r} "
                             "here); start over with --overwrite, or choose another --out")
    return saved


def _restore(saved: dict[str, Any], policy: Any, learner: Any, collector: Any, collector_env: Any) -> None:
    """Puts a saved state back into a freshly built run (its envs and buffer are the saved ones)."""
    import random

    import numpy as np
    import torch

    policy._load_state_dict_learn(saved["learn"])
    if saved["target_update_count"] is not None:
        policy._target_model._update_count = saved["target_update_count"]
    if saved["lr_scheduler"] is not None:
        policy.lr_scheduler.load_state_dict(saved["lr_scheduler"])
    learner._last_iter.update(saved["train_iter"])
    for env in getattr(collector_env, "_envs", []):  # the envs the fresh manager launched
        env.close()
    for k, v in saved["collector_env"].items():
        setattr(collector_env, k, v)
    for k, v in saved["collector"].items():
        setattr(collector, k, v)
    random.setstate(saved["rng"]["python"])
    np.random.set_state(saved["rng"]["numpy"])
    torch.set_rng_state(saved["rng"]["torch"])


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
    ap.add_argument("--resume", action="store_true",
                    help="go on from the state the run in --out saved at its last evaluation (lightzero/resume.pt)")
    a = ap.parse_args(argv)
    if a.resume and a.overwrite:
        print("lightzero_adapter.sez: --resume goes on with the run in --out and --overwrite replaces it; give one",
              file=sys.stderr)
        return 2
    try:
        changes = parse_changes(a.set)
    except ValueError as e:
        print(f"lightzero_adapter.sez: {e}", file=sys.stderr)
        return 2
    algo = _ALIASES.get(a.algo, a.algo)
    out = a.out or os.path.join("results", "tmp", "sez", f"{a.env}_{algo}", f"seed_{a.seed}")
    return run_command("lightzero_adapter.sez", out, lambda: run(a.env, a.seed, a.max_env_step, out, algo, a.eval_every,
                                                                  a.eval_episodes, a.overwrite, a.quiet, changes,
                                                                  a.resume))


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
