"""Train a told agent with DI-engine's collector and evaluator: ``python -m lightzero_adapter.train``.

    python -m lightzero_adapter.train --config benchmarks/lightzero/pendulum_tdmpc2_no_mppi_config.py --seed 0 \\
        [--max-env-step 10000] [--eval-every 1000] [--eval-episodes 10] [--set KEY=VALUE ...] \\
        [--out DIR] [--overwrite]

``--max-env-step``, ``--eval-every`` and ``--eval-episodes`` override ``main_config.told``;
``--set`` adds agent config overrides (as ``told train --set``) after ``policy.overrides``.

The config file is LightZero-style: a Python file defining ``main_config`` and
``create_config`` (EasyDicts or dicts), with ``create_config.policy.type = 'told'`` and an env
of DI-engine's ``ENV_REGISTRY`` (LightZero's own ``cartpole_lightzero``,
``pendulum_lightzero``, ``bipedalwalker``, ``dmc2gym_lightzero``, or ours, ``told_*``).
``main_config.told`` holds told's protocol (SPEC §4): ``max_env_step``, ``eval_every`` (env
steps) and ``eval_episodes``.

The loop is DI-engine's serial pipeline (``compile_config``, ``create_env_manager``,
``BaseLearner``, a ``SampleSerialCollector`` and an ``InteractionSerialEvaluator``, seeded
as DI-engine seeds: collector envs ``seed + i`` with dynamic seeds, evaluator envs
``seed + i`` without) with told's order of work: collect one env step, hand it to the learner
(the agent stores it and makes the updates it owes), evaluate every ``eval_every`` env steps
(and at step 0). The evaluator's returns go to ``OUT/eval.csv`` in told's result format, the
resolved config to ``OUT/run.json``.
"""

from __future__ import annotations

import argparse
import copy
import importlib.util
import json
import logging
import os
import sys
import time
from functools import partial
from pathlib import Path
from typing import Any

from easydict import EasyDict

from .driver import add_run_options, drop_checkpoints, evaluation, open_run, run_command

__all__ = ["load_config", "train", "main"]

#: Keys of ``main_config.told`` and their defaults.
PROTOCOL = {"max_env_step": 10_000, "eval_every": 1000, "eval_episodes": 10}


def load_config(path: str | os.PathLike[str]) -> tuple[EasyDict, EasyDict]:
    """``(main_config, create_config)`` of a LightZero-style config file.

    Raises:
        FileNotFoundError: no such file.
        ValueError: the file does not define both names.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no config file {p} (the paper tasks' configs are in benchmarks/lightzero/)")
    spec = importlib.util.spec_from_file_location(f"_told_config_{p.stem}", p)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    missing = [n for n in ("main_config", "create_config") if not hasattr(mod, n)]
    if missing:
        raise ValueError(f"{p} defines no {' and no '.join(missing)} (a LightZero-style config defines both)")
    return EasyDict(copy.deepcopy(mod.main_config)), EasyDict(copy.deepcopy(mod.create_config))


def _protocol(main: EasyDict) -> dict[str, int]:
    told = dict(main.pop("told", {}) or {})
    unknown = sorted(set(told) - set(PROTOCOL))
    if unknown:
        raise ValueError(f"main_config.told: unknown key(s) {unknown}; the keys are {sorted(PROTOCOL)}")
    out = {**PROTOCOL, **told}
    for k, v in out.items():
        if int(v) < (0 if k == "max_env_step" else 1):
            raise ValueError(f"main_config.told.{k} must be a positive integer, got {v!r}")
    return {k: int(v) for k, v in out.items()}


def train(main: EasyDict, create: EasyDict, seed: int, out: str | os.PathLike[str],
          max_env_step: int | None = None, overwrite: bool = False, quiet: bool = False) -> list[dict[str, float]]:
    """Runs one training run (see the module docs); returns the eval rows written.

    Args:
        main, create: the two halves of a LightZero-style config (not modified).
        seed: the run seed (DI-engine's env seeds and the agent's seed).
        out: the run folder (``run.json``, ``eval.csv``, DI-engine's own files under ``ding/``).
        max_env_step: overrides ``main_config.told.max_env_step``.
    """
    import torch  # noqa: F401  (libtorch before the native module)
    from ding.config import compile_config
    from ding.envs import create_env_manager, get_vec_env_setting
    from ding.policy import create_policy
    from ding.utils import set_pkg_seed
    from ding.worker import BaseLearner, InteractionSerialEvaluator, SampleSerialCollector

    from . import ding_envs  # noqa: F401  (registers the told_* envs)
    from . import policy as _policy  # noqa: F401  (registers the told policy)

    main, create = EasyDict(copy.deepcopy(main)), EasyDict(copy.deepcopy(create))
    proto = _protocol(main)
    if max_env_step is not None:
        proto["max_env_step"] = int(max_env_step)
    if create.policy.get("type") != "told":
        raise ValueError(
            f"create_config.policy.type is {create.policy.get('type')!r}: this entry point runs the 'told' policy "
            f"(python -m lightzero_adapter.sez runs LightZero's own algorithms)"
        )
    create.policy.import_names = ["lightzero_adapter.policy"]
    create.setdefault("env_manager", EasyDict(type="base"))
    create.setdefault("collector", EasyDict(type="sample"))
    out = Path(out)
    # DI-engine writes its logs and checkpoints under "./" + exp_name: relative to the working
    # directory, so that they land in the run folder wherever it is
    main.exp_name = os.path.relpath(out / "ding")
    main.policy.seed = int(seed)
    if main.policy.get("total_steps") is None:
        main.policy.total_steps = proto["max_env_step"]
    if not main.policy.get("env_id"):
        main.policy.env_id = str(main.env.get("env_id", create.env.get("type", "")))
    main.env.collector_env_num = 1  # told's order of work: one env, one step per collect
    main.env.evaluator_env_num = proto["eval_episodes"]
    main.env.n_evaluator_episode = proto["eval_episodes"]
    main.env.stop_value = float("inf")  # run to max_env_step, as told train does
    main.policy.collect = EasyDict(main.policy.get("collect", {}))
    main.policy.collect.n_sample = 1
    main.policy.traj_len_inf = False  # each step to get_train_sample (the agent's buffer) as it happens

    if quiet:
        logging.getLogger().setLevel(logging.WARNING)
    cfg = compile_config(main, seed=seed, env=None, auto=True, create_cfg=create, save_cfg=True)
    env_fn, collector_env_cfg, evaluator_env_cfg = get_vec_env_setting(cfg.env)
    collector_env = create_env_manager(cfg.env.manager, [partial(env_fn, cfg=c) for c in collector_env_cfg])
    evaluator_env = create_env_manager(cfg.env.manager, [partial(env_fn, cfg=c) for c in evaluator_env_cfg])
    collector_env.seed(cfg.seed)
    evaluator_env.seed(cfg.seed, dynamic_seed=False)
    set_pkg_seed(cfg.seed, use_cuda=False)

    policy = create_policy(cfg.policy, enable_field=["learn", "collect", "eval"])
    agent = policy.agent if hasattr(policy, "agent") else policy._agent  # noqa: SLF001
    learner = BaseLearner(cfg.policy.learn.learner, policy.learn_mode, None, exp_name=cfg.exp_name)
    collector = SampleSerialCollector(cfg.policy.collect.collector, collector_env, policy.collect_mode, None,
                                      exp_name=cfg.exp_name)
    evaluator = InteractionSerialEvaluator(cfg.policy.eval.evaluator, evaluator_env, policy.eval_mode, None,
                                           exp_name=cfg.exp_name)
    described = json.loads(agent.describe())
    header = {
        "algo": agent.name, "entry": "lightzero_adapter.train", "env": cfg.env.get("env_id", create.env.type),
        "env_type": create.env.type, "protocol": proto, "utd": agent.utd, "seed_steps": agent.seed_steps,
        "update_to_data": f"{agent.utd} updates per env step after {agent.seed_steps} random steps "
                          f"(and {agent.seed_steps} updates at their end)",
        "agent": described, "main_config": main, "create_config": create,
    }
    run = open_run(out, header, seed, overwrite=overwrite)

    def evaluate(step: int) -> None:
        _, info = evaluator.eval(None, learner.train_iter, step)
        evaluation(run, step, info, agent.updates, "DI-engine", quiet)

    learner.call_hook("before_run")
    t_train = 0.0
    try:
        evaluate(0)
        step = 0
        while step < proto["max_env_step"]:
            t = time.monotonic()
            new_data = collector.collect(n_sample=1, train_iter=learner.train_iter)
            learner.train(new_data, collector.envstep)
            t_train += time.monotonic() - t
            step = collector.envstep
            if step % proto["eval_every"] == 0 or step >= proto["max_env_step"]:
                evaluate(step)
    except BaseException as e:
        run.finish(f"failed: {e!r}")
        raise
    finally:
        learner.call_hook("after_run")
        collector_env.close()
        evaluator_env.close()
        drop_checkpoints(cfg.exp_name)
    run.set("train_wall_s", round(t_train, 3))
    run.set("env_steps_per_s_train", round(step / t_train, 2) if t_train > 0 else None)
    run.set("updates", agent.updates)
    run.finish("complete")
    return run.rows


def _apply_cli(main_cfg: EasyDict, a: argparse.Namespace) -> EasyDict:
    """``main_cfg`` with the command line's protocol and agent overrides applied."""
    told = EasyDict(main_cfg.get("told", {}) or {})
    for key in ("max_env_step", "eval_every", "eval_episodes"):
        if getattr(a, key) is not None:
            told[key] = getattr(a, key)
    main_cfg.told = told
    if a.set:
        main_cfg.policy.overrides = [str(o) for o in main_cfg.policy.get("overrides", [])] + list(a.set)
    return main_cfg


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module docs)."""
    ap = argparse.ArgumentParser(prog="python -m lightzero_adapter.train", description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", required=True, help="a LightZero-style config file (main_config + create_config)")
    ap.add_argument("--seed", type=int, default=0, help="run seed (default 0)")
    ap.add_argument("--max-env-step", type=int, default=None, help="env steps to train (default: main_config.told.max_env_step)")
    ap.add_argument("--eval-every", type=int, default=None, help="evaluate every this many env steps (default: main_config.told)")
    ap.add_argument("--eval-episodes", type=int, default=None, help="episodes per evaluation (default: main_config.told)")
    ap.add_argument("--set", nargs="+", action="extend", default=[], metavar="KEY=VALUE",
                    help="agent config overrides, as told train --set (after policy.overrides)")
    add_run_options(ap, "results/tmp/lightzero/<config>/seed_<S>")
    a = ap.parse_args(argv)
    out = a.out or os.path.join("results", "tmp", "lightzero", Path(a.config).stem, f"seed_{a.seed}")
    return run_command("lightzero_adapter.train", out, lambda: _run_cli(a, out))


def _run_cli(a: argparse.Namespace, out: str) -> list[dict[str, float]]:
    main_cfg, create_cfg = load_config(a.config)
    return train(_apply_cli(main_cfg, a), create_cfg, a.seed, out, overwrite=a.overwrite, quiet=a.quiet)


if __name__ == "__main__":
    sys.exit(main())
