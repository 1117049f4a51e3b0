"""TD-MPC2 without MPPI (the policy prior acts) on LightZero's Pendulum: the paper's Figure 5, our side.

    python -m lightzero_adapter.train --config benchmarks/lightzero/pendulum_tdmpc2_no_mppi_config.py --seed 0

The same agent and settings as
``told train --algo tdmpc2 --env Pendulum-v1 --preset cpu --set mpc=false --eval-every 1000 --eval-episodes 10``,
driven by DI-engine's collector and evaluator on LightZero's ``pendulum_lightzero`` (continuous, act_scale).
"""
from easydict import EasyDict

main_config = EasyDict(dict(
    exp_name="pendulum_tdmpc2_no_mppi",
    env=dict(env_id="Pendulum-v1", continuous=True, act_scale=True, collector_env_num=1, evaluator_env_num=10,
             n_evaluator_episode=10, manager=dict(shared_memory=False)),
    policy=dict(
        algo="tdmpc2", preset="cpu", overrides=["mpc=false"], episode_length=200,
        model=dict(observation_shape=3, action_space_size=1, continuous_action_space=True),
    ),
    told=dict(max_env_step=10_000, eval_every=1000, eval_episodes=10),
))
create_config = EasyDict(dict(
    env=dict(type="pendulum_lightzero", import_names=["zoo.classic_control.pendulum.envs.pendulum_lightzero_env"]),
    env_manager=dict(type="base"),
    policy=dict(type="told", import_names=["lightzero_adapter.policy"]),
))
