"""TOLD-ZERO (tree search over the TOLD model) on LightZero's CartPole (CartPole-v0): the paper's Figure 7.

    python -m lightzero_adapter.train --config benchmarks/lightzero/cartpole_v0_told_zero_config.py --seed 0
"""
from easydict import EasyDict

main_config = EasyDict(dict(
    exp_name="cartpole_v0_told_zero",
    env=dict(env_id="CartPole-v0", collector_env_num=1, evaluator_env_num=10, n_evaluator_episode=10,
             manager=dict(shared_memory=False)),
    policy=dict(
        algo="told-zero", preset="zero", overrides=[], episode_length=200,
        model=dict(observation_shape=4, action_space_size=2, continuous_action_space=False),
    ),
    told=dict(max_env_step=2000, eval_every=250, eval_episodes=10),
))
create_config = EasyDict(dict(
    env=dict(type="cartpole_lightzero", import_names=["zoo.classic_control.cartpole.envs.cartpole_lightzero_env"]),
    env_manager=dict(type="base"),
    policy=dict(type="told", import_names=["lightzero_adapter.policy"]),
))
