"""TD-MPC2 (with MPPI) on told's Pendulum-v1 in DI-engine's own off-policy pipeline.

    python benchmarks/lightzero/pendulum_tdmpc2_ding_config.py      # ding.entry.serial_pipeline

A complete DI-engine config for the ``told`` policy: every section ``serial_pipeline`` reads is
here (``learn``, ``collect``, ``eval``, ``other.replay_buffer``, the priority flags; the command
policy ``told_command`` is registered by ``lightzero_adapter.policy``). The agent's own replay
buffer owns the data (see lightzero_adapter/policy.py): DI-engine's buffer is a small
pass-through, and ``update_per_collect=1`` makes, after each collect, every update told's
schedule owes for the env steps collected. Swap ``env.type`` for LightZero's
``pendulum_lightzero`` (and its ``import_names``) to run on LightZero's env instead.
"""
from easydict import EasyDict

main_config = EasyDict(dict(
    exp_name="data_told/pendulum_tdmpc2_ding_seed0",
    env=dict(env_id="Pendulum-v1", continuous=True, act_scale=True, collector_env_num=4, evaluator_env_num=5,
             n_evaluator_episode=5, stop_value=-150, manager=dict(shared_memory=False)),
    policy=dict(
        cuda=False,
        algo="tdmpc2", preset="cpu", overrides=[], episode_length=200,
        model=dict(observation_shape=3, action_space_size=1, continuous_action_space=True),
        priority=False,
        priority_IS_weight=False,
        traj_len_inf=True,  # whole episodes to the agent's buffer, from several collector envs
        learn=dict(update_per_collect=1, batch_size=1),
        collect=dict(n_sample=4, unroll_len=1),
        eval=dict(evaluator=dict(eval_freq=5)),  # in learner iterations: one per collect of 4 episodes (800 env steps)
        other=dict(replay_buffer=dict(replay_buffer_size=64)),
    ),
))
create_config = EasyDict(dict(
    env=dict(type="told_pendulum", import_names=["lightzero_adapter.ding_envs"]),
    env_manager=dict(type="base"),
    policy=dict(type="told", import_names=["lightzero_adapter.policy"]),
))

if __name__ == "__main__":
    from ding.entry import serial_pipeline

    serial_pipeline((main_config, create_config), seed=0, max_env_step=20_000)
