"""TD-MPC2 with MPPI on LightZero's BipedalWalker-v3 (the paper's Figure 4b; ``overrides=["mpc=false"]`` for the other curve).

    python -m lightzero_adapter.train --config benchmarks/lightzero/bipedalwalker_tdmpc2_config.py --seed 0

LightZero's ``bipedalwalker`` env clips the training reward at -10 (``rew_clip``); its evaluator returns are unclipped.
"""
from easydict import EasyDict

main_config = EasyDict(dict(
    exp_name="bipedalwalker_tdmpc2",
    env=dict(env_id="BipedalWalker-v3", env_type="normal", act_scale=True, rew_clip=True, collector_env_num=1,
             evaluator_env_num=10, n_evaluator_episode=10, manager=dict(shared_memory=False)),
    policy=dict(
        algo="tdmpc2", preset="cpu", overrides=["mpc=true"], episode_length=1600,
        model=dict(observation_shape=24, action_space_size=4, continuous_action_space=True),
    ),
    told=dict(max_env_step=100_000, eval_every=5000, eval_episodes=10),
))
create_config = EasyDict(dict(
    env=dict(type="bipedalwalker", import_names=["zoo.box2d.bipedalwalker.envs.bipedalwalker_env"]),
    env_manager=dict(type="base"),
    policy=dict(type="told", import_names=["lightzero_adapter.policy"]),
))
