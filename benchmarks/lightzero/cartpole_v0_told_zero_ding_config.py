"""TOLD-ZERO on told's CartPole-v0 in DI-engine's own off-policy pipeline.

    python benchmarks/lightzero/cartpole_v0_told_zero_ding_config.py      # ding.entry.serial_pipeline

A complete DI-engine config for the ``told`` policy (see pendulum_tdmpc2_ding_config.py for what
each section does). ``env.type="cartpole_lightzero"`` with LightZero's ``import_names`` runs it
on LightZero's env instead.
"""
from easydict import EasyDict

main_config = EasyDict(dict(
    exp_name="data_told/cartpole_v0_told_zero_ding_seed0",
    env=dict(env_id="CartPole-v0", collector_env_num=4, evaluator_env_num=5, n_evaluator_episode=5, stop_value=195,
             manager=dict(shared_memory=False)),
    policy=dict(
        cuda=False,
        algo="told-zero", preset="zero", overrides=[], episode_length=200,
        model=dict(observation_shape=4, action_space_size=2, continuous_action_space=False),
        priority=False,
        priority_IS_weight=False,
        traj_len_inf=True,
        learn=dict(update_per_collect=1, batch_size=1),
        collect=dict(n_sample=4, unroll_len=1),
        eval=dict(evaluator=dict(eval_freq=20)),  # in learner iterations: one per collect (an episode or more per env)
        other=dict(replay_buffer=dict(replay_buffer_size=64)),
    ),
))
create_config = EasyDict(dict(
    env=dict(type="told_cartpole", import_names=["lightzero_adapter.ding_envs"]),
    env_manager=dict(type="base"),
    policy=dict(type="told", import_names=["lightzero_adapter.policy"]),
))

if __name__ == "__main__":
    from ding.entry import serial_pipeline

    serial_pipeline((main_config, create_config), seed=0, max_env_step=10_000)
