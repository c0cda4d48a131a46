"""Gymnasium environments, registered on ``import crunner_gym``: the per-tick env
:class:`CRunnerEnv` (:data:`ENV_IDS`, the agent acting at ``control_rate_hz``) and the footstep
env :class:`CRunnerFootstepEnv` (:data:`FOOTSTEP_ENV_IDS`, deciding at every lift-off and after a
push), both a :class:`~crunner_gym.envs.task.WalkingTask` stepped differently far. Each has three
tasks: a flat floor, random pushes on the trunk, the see-saw. The previous versions
(:data:`PREVIOUS_ENV_IDS`) stay registered: each is its successor on a profile of
``configs/profiles.yaml`` (``paper``, ``v3``, ``v4``) that gives its dynamics bit for bit.

No ``max_episode_steps``: the envs truncate themselves after ``episode_s`` seconds (default
20 s); ``gym.make(..., max_episode_steps=N)`` still adds a ``TimeLimit`` of N steps.
"""

from gymnasium.envs.registration import register, registry

from crunner_gym.envs.footstep import CRunnerFootstepEnv
from crunner_gym.envs.per_tick import CRunnerEnv
from crunner_gym.profiles import PAPER, V3, V4
from crunner_gym.pushes import RandomPushes

__all__ = ["CRunnerEnv", "CRunnerFootstepEnv", "ENV_IDS", "FOOTSTEP_ENV_IDS", "ALL_ENV_IDS", "PREVIOUS_ENV_IDS",
           "REGISTERED_ENV_IDS", "ENV_KWARGS", "ENTRY_POINTS", "register_envs"]

ENV_IDS = ("CRunner-v5", "CRunnerPush-v5", "CRunnerSeesaw-v5")
FOOTSTEP_ENV_IDS = ("CRunnerFootstep-v3", "CRunnerFootstepPush-v3", "CRunnerFootstepSeesaw-v3")
ALL_ENV_IDS = ENV_IDS + FOOTSTEP_ENV_IDS
# the previous versions, kept for their results and the policies trained on them: {old id: (its
# successor, the profile on which the successor is the old id bit for bit)}
_PREVIOUS = {ENV_IDS: ((2, PAPER), (3, V3), (4, V4)), FOOTSTEP_ENV_IDS: ((0, PAPER), (1, V3), (2, V4))}
PREVIOUS_ENV_IDS = {f"{new.rsplit('-v', 1)[0]}-v{old}": (new, profile)
                    for ids, previous in _PREVIOUS.items() for new in ids for old, profile in previous}
REGISTERED_ENV_IDS = ALL_ENV_IDS + tuple(PREVIOUS_ENV_IDS)
_TASKS = {"CRunner-v5": {}, "CRunnerPush-v5": {"pushes": RandomPushes()},
          "CRunnerSeesaw-v5": {"terrain": "seesaw"},
          # pushes up to 30 N s, beyond what the planners recover alone
          "CRunnerFootstep-v3": {}, "CRunnerFootstepPush-v3": {"pushes": RandomPushes(impulse_max_Ns=30.0)},
          "CRunnerFootstepSeesaw-v3": {"terrain": "seesaw"}}
ENV_KWARGS = {**_TASKS, **{old: {**_TASKS[new], "profile": profile} for old, (new, profile) in PREVIOUS_ENV_IDS.items()}}
_CLASSES = {**{env_id: "crunner_gym.envs.per_tick:CRunnerEnv" for env_id in ENV_IDS},
            **{env_id: "crunner_gym.envs.footstep:CRunnerFootstepEnv" for env_id in FOOTSTEP_ENV_IDS}}
ENTRY_POINTS = {**_CLASSES, **{old: _CLASSES[new] for old, (new, _) in PREVIOUS_ENV_IDS.items()}}


def register_envs() -> None:
    for env_id in REGISTERED_ENV_IDS:
        if env_id not in registry:
            register(id=env_id, entry_point=ENTRY_POINTS[env_id], kwargs=ENV_KWARGS[env_id])
