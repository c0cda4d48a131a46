"""Gymnasium environments, registered on ``import crunner_gym``: the per-tick envs
(:data:`ENV_IDS`: :mod:`crunner_gym.envs.walk`, :mod:`crunner_gym.envs.walk_v1`, the agent
acting at ``control_rate_hz``) and the envs deciding once per gait step (:data:`STEP_ENV_IDS`:
:mod:`crunner_gym.envs.walk_step`, and :mod:`crunner_gym.envs.walk_step_v2` deciding the
balancer's CoM damping too).

No ``max_episode_steps``: the env truncates itself after ``episode_s`` seconds (default 20 s) at
every control rate; ``gym.make(..., max_episode_steps=N)`` still adds a ``TimeLimit`` of N steps.
"""

from gymnasium.envs.registration import register, registry

from crunner_gym.pushes import RandomPushes

ENV_IDS = ("CRunner-v0", "CRunnerPush-v0", "CRunnerSeesaw-v0", "CRunner-v1", "CRunnerPush-v1", "CRunnerSeesaw-v1")
STEP_ENV_IDS = ("CRunnerStep-v1", "CRunnerStepPush-v1", "CRunnerStepSeesaw-v1",
                "CRunnerStep-v2", "CRunnerStepPush-v2", "CRunnerStepSeesaw-v2")
ENV_KWARGS = {"CRunner-v0": {}, "CRunnerPush-v0": {"pushes": RandomPushes()},
              "CRunnerSeesaw-v0": {"terrain": "seesaw"}}
ENV_KWARGS |= {env_id.replace("-v0", "-v1"): kwargs for env_id, kwargs in ENV_KWARGS.items()}
# pushes up to 30 N s, beyond what the planners recover alone (crunner_gym.envs.walk_step)
ENV_KWARGS |= {"CRunnerStep-v1": {}, "CRunnerStepPush-v1": {"pushes": RandomPushes(impulse_max_Ns=30.0)},
               "CRunnerStepSeesaw-v1": {"terrain": "seesaw"}}
ENV_KWARGS |= {env_id.replace("-v1", "-v2"): kwargs for env_id, kwargs in list(ENV_KWARGS.items())
               if env_id.startswith("CRunnerStep")}
ENTRY_POINTS = {env_id: "crunner_gym.envs.walk:CRunnerEnv" for env_id in ENV_IDS if env_id.endswith("-v0")}
ENTRY_POINTS |= {env_id: "crunner_gym.envs.walk_v1:CRunnerTimingEnv" for env_id in ENV_IDS if env_id.endswith("-v1")}
ENTRY_POINTS |= {env_id: "crunner_gym.envs.walk_step:CRunnerStepEnv" for env_id in STEP_ENV_IDS
                 if env_id.endswith("-v1")}
ENTRY_POINTS |= {env_id: "crunner_gym.envs.walk_step_v2:CRunnerDampingStepEnv" for env_id in STEP_ENV_IDS
                 if env_id.endswith("-v2")}


def register_envs() -> None:
    for env_id in ENV_IDS + STEP_ENV_IDS:
        if env_id not in registry:
            register(id=env_id, entry_point=ENTRY_POINTS[env_id], kwargs=ENV_KWARGS[env_id])
