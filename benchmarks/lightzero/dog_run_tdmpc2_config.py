"""TD-MPC2 with MPPI on dm_control dog-run, state observations, action repeat 2 (the paper's Figure 4c).

    python -m lightzero_adapter.train --config benchmarks/lightzero/dog_run_tdmpc2_config.py --seed 0

LightZero's ``dmc2gym_lightzero`` env imports the ``dmc2gym`` package, which PyPI does not carry, so this
config runs ours, ``told_dmc`` (told's dm_control backend: the flattened observation, frame_skip 2 as
LightZero's state configs). With dmc2gym installed, ``create_config.env`` can name
``dmc2gym_lightzero`` (import_names ``zoo.dmc2gym.envs.dmc2gym_lightzero_env``) with the same env keys.
"""
from easydict import EasyDict

main_config = EasyDict(dict(
    exp_name="dog_run_tdmpc2",
    env=dict(domain_name="dog", task_name="run", frame_skip=2, collector_env_num=1, evaluator_env_num=10,
             n_evaluator_episode=10, manager=dict(shared_memory=False)),
    policy=dict(
        algo="tdmpc2", preset="cpu", overrides=["mpc=true"], episode_length=500,
        model=dict(observation_shape=223, action_space_size=38, continuous_action_space=True),
    ),
    told=dict(max_env_step=500_000, eval_every=10_000, eval_episodes=10),
))
create_config = EasyDict(dict(
    env=dict(type="told_dmc", import_names=["lightzero_adapter.ding_envs"]),
    env_manager=dict(type="base"),
    policy=dict(type="told", import_names=["lightzero_adapter.policy"]),
))
