"""Gymnasium environments, registered on ``import crunner_gym`` (see :mod:`crunner_gym.envs.walk`)."""

from gymnasium.envs.registration import register, registry

from crunner_gym.pushes import RandomPushes

ENV_IDS = ("CRunner-v0", "CRunnerPush-v0", "CRunnerSeesaw-v0")
MAX_EPISODE_STEPS = 200      # 20 s at the default 10 Hz control rate


def register_envs() -> None:
    kwargs = {"CRunner-v0": {}, "CRunnerPush-v0": {"pushes": RandomPushes()},
              "CRunnerSeesaw-v0": {"terrain": "seesaw"}}
    for env_id in ENV_IDS:
        if env_id not in registry:
            register(id=env_id, entry_point="crunner_gym.envs.walk:CRunnerEnv",
                     max_episode_steps=MAX_EPISODE_STEPS, kwargs=kwargs[env_id])
