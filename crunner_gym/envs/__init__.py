"""Gymnasium environments, registered on ``import crunner_gym``: the per-tick env
:class:`CRunnerEnv` (:data:`ENV_IDS`, the agent acting at ``control_rate_hz``) and the footstep
env :class:`CRunnerFootstepEnv` (:data:`FOOTSTEP_ENV_IDS`, deciding at every lift-off and after a
push), both a :class:`~crunner_gym.envs.task.WalkingTask` stepped differently far. Each has three
tasks: a flat floor, random pushes on the trunk, the see-saw.

No ``max_episode_steps``: the envs truncate themselves after ``episode_s`` seconds (default
20 s); ``gym.make(..., max_episode_steps=N)`` still adds a ``TimeLimit`` of N steps.
"""

from gymnasium.envs.registration import register, registry

from crunner_gym.envs.footstep import CRunnerFootstepEnv
from crunner_gym.envs.per_tick import CRunnerEnv
from crunner_gym.pushes import RandomPushes

__all__ = ["CRunnerEnv", "CRunnerFootstepEnv", "ENV_IDS", "FOOTSTEP_ENV_IDS", "ALL_ENV_IDS", "ENV_KWARGS",
           "ENTRY_POINTS", "register_envs"]

ENV_IDS = ("CRunner-v2", "CRunnerPush-v2", "CRunnerSeesaw-v2")
FOOTSTEP_ENV_IDS = ("CRunnerFootstep-v0", "CRunnerFootstepPush-v0", "CRunnerFootstepSeesaw-v0")
ALL_ENV_IDS = ENV_IDS + FOOTSTEP_ENV_IDS
ENV_KWARGS = {"CRunner-v2": {}, "CRunnerPush-v2": {"pushes": RandomPushes()},
              "CRunnerSeesaw-v2": {"terrain": "seesaw"},
              # pushes up to 30 N s, beyond what the planners recover alone
              "CRunnerFootstep-v0": {}, "CRunnerFootstepPush-v0": {"pushes": RandomPushes(impulse_max_Ns=30.0)},
              "CRunnerFootstepSeesaw-v0": {"terrain": "seesaw"}}
ENTRY_POINTS = {**{env_id: "crunner_gym.envs.per_tick:CRunnerEnv" for env_id in ENV_IDS},
                **{env_id: "crunner_gym.envs.footstep:CRunnerFootstepEnv" for env_id in FOOTSTEP_ENV_IDS}}


def register_envs() -> None:
    for env_id in ALL_ENV_IDS:
        if env_id not in registry:
            register(id=env_id, entry_point=ENTRY_POINTS[env_id], kwargs=ENV_KWARGS[env_id])
