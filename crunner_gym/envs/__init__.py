"""Gymnasium environments, registered on ``import crunner_gym`` (see :mod:`crunner_gym.envs.walk`).

No ``max_episode_steps``: the env truncates itself after ``episode_s`` seconds (default 20 s) at
every control rate; ``gym.make(..., max_episode_steps=N)`` still adds a ``TimeLimit`` of N steps.
"""

from gymnasium.envs.registration import register, registry

from crunner_gym.pushes import RandomPushes

ENV_IDS = ("CRunner-v0", "CRunnerPush-v0", "CRunnerSeesaw-v0", "CRunner-v1", "CRunnerPush-v1", "CRunnerSeesaw-v1")
ENV_KWARGS = {"CRunner-v0": {}, "CRunnerPush-v0": {"pushes": RandomPushes()},
              "CRunnerSeesaw-v0": {"terrain": "seesaw"}}
ENV_KWARGS |= {env_id.replace("-v0", "-v1"): kwargs for env_id, kwargs in ENV_KWARGS.items()}
ENTRY_POINTS = {"v0": "crunner_gym.envs.walk:CRunnerEnv", "v1": "crunner_gym.envs.walk_v1:CRunnerTimingEnv"}


def register_envs() -> None:
    for env_id in ENV_IDS:
        if env_id not in registry:
            register(id=env_id, entry_point=ENTRY_POINTS[env_id[-2:]], kwargs=ENV_KWARGS[env_id])
