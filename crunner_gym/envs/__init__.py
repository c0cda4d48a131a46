"""Gymnasium environments, registered on ``import crunner_gym``: the per-tick env
:class:`CRunnerEnv` (:data:`ENV_IDS`, the agent acting at ``control_rate_hz``) and the footstep
env :class:`CRunnerFootstepEnv` (:data:`FOOTSTEP_ENV_IDS`, deciding at every lift-off and after a
push), both a :class:`~crunner_gym.envs.task.WalkingTask` stepped differently far. Each has three
tasks: a flat floor, random pushes on the trunk, the see-saw. The previous versions
(:data:`PAPER_ENV_IDS`) stay registered: each is its successor on the ``paper`` profile.

No ``max_episode_steps``: the envs truncate themselves after ``episode_s`` seconds (default
20 s); ``gym.make(..., max_episode_steps=N)`` still adds a ``TimeLimit`` of N steps.
"""

from gymnasium.envs.registration import register, registry

from crunner_gym.envs.footstep import CRunnerFootstepEnv
from crunner_gym.envs.per_tick import CRunnerEnv
from crunner_gym.profiles import PAPER
from crunner_gym.pushes import RandomPushes

__all__ = ["CRunnerEnv", "CRunnerFootstepEnv", "ENV_IDS", "FOOTSTEP_ENV_IDS", "ALL_ENV_IDS", "PAPER_ENV_IDS",
           "REGISTERED_ENV_IDS", "ENV_KWARGS", "ENTRY_POINTS", "register_envs"]

ENV_IDS = ("CRunner-v3", "CRunnerPush-v3", "CRunnerSeesaw-v3")
FOOTSTEP_ENV_IDS = ("CRunnerFootstep-v1", "CRunnerFootstepPush-v1", "CRunnerFootstepSeesaw-v1")
ALL_ENV_IDS = ENV_IDS + FOOTSTEP_ENV_IDS
# the previous versions, kept for their results and the policies trained on them: each the task of
# its successor on the "paper" profile (configs/profiles.yaml), bit for bit what it was
PAPER_ENV_IDS = {"CRunner-v2": "CRunner-v3", "CRunnerPush-v2": "CRunnerPush-v3",
                 "CRunnerSeesaw-v2": "CRunnerSeesaw-v3", "CRunnerFootstep-v0": "CRunnerFootstep-v1",
                 "CRunnerFootstepPush-v0": "CRunnerFootstepPush-v1",
                 "CRunnerFootstepSeesaw-v0": "CRunnerFootstepSeesaw-v1"}
REGISTERED_ENV_IDS = ALL_ENV_IDS + tuple(PAPER_ENV_IDS)
_TASKS = {"CRunner-v3": {}, "CRunnerPush-v3": {"pushes": RandomPushes()},
          "CRunnerSeesaw-v3": {"terrain": "seesaw"},
          # pushes up to 30 N s, beyond what the planners recover alone
          "CRunnerFootstep-v1": {}, "CRunnerFootstepPush-v1": {"pushes": RandomPushes(impulse_max_Ns=30.0)},
          "CRunnerFootstepSeesaw-v1": {"terrain": "seesaw"}}
ENV_KWARGS = {**_TASKS, **{old: {**_TASKS[new], "profile": PAPER} for old, new in PAPER_ENV_IDS.items()}}
_CLASSES = {**{env_id: "crunner_gym.envs.per_tick:CRunnerEnv" for env_id in ENV_IDS},
            **{env_id: "crunner_gym.envs.footstep:CRunnerFootstepEnv" for env_id in FOOTSTEP_ENV_IDS}}
ENTRY_POINTS = {**_CLASSES, **{old: _CLASSES[new] for old, new in PAPER_ENV_IDS.items()}}


def register_envs() -> None:
    for env_id in REGISTERED_ENV_IDS:
        if env_id not in registry:
            register(id=env_id, entry_point=ENTRY_POINTS[env_id], kwargs=ENV_KWARGS[env_id])
