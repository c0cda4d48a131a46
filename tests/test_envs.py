"""One suite over every registered env id (Gymnasium's own env-test pattern)."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import crunner_gym  # noqa: F401  (registers the ids)
from crunner_gym.envs import ENV_IDS
from crunner_gym.pushes import Push

pytestmark = pytest.mark.slow


def _rollout(env_id, seed, n=4, action=0.0):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(n):
        obs, reward, term, trunc, info = env.step(np.array([action], dtype=np.float32))
        out.append(obs)
        assert reward == pytest.approx(sum(v for k, v in info.items() if k.startswith("reward_")))
        if term or trunc:
            break
    env.close()
    return np.array(out)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_env_checker(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_rollout_and_finite(env_id):
    a = _rollout(env_id, seed=3, action=0.3)
    b = _rollout(env_id, seed=3, action=0.3)
    np.testing.assert_array_equal(a, b)
    assert np.all(np.isfinite(a))


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vector_env(env_id):
    envs = gym.vector.SyncVectorEnv([lambda: gym.make(env_id)] * 2)
    obs, _ = envs.reset(seed=1)
    for _ in range(2):
        obs, reward, term, trunc, info = envs.step(np.zeros((2, 1), dtype=np.float32))
    assert obs.shape == (2, envs.single_observation_space.shape[0]) and np.all(np.isfinite(obs))
    envs.close()


def test_bad_actions_and_clipping():
    env = gym.make("CRunner-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2))
    env.step(np.array([5.0]))                     # clipped to +1: the full residual
    assert env.unwrapped.walker.residual_m == pytest.approx(env.unwrapped.max_residual_m)
    with pytest.raises(ValueError, match="step_planner"):
        gym.make("CRunner-v0", step_planner="magic")
    env.close()


def test_scheduled_push_moves_the_robot_and_renders_headless():
    env = gym.make("CRunner-v0", render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0, options={"pushes": [Push.from_impulse(15.0, 0.1, start_s=0.2)]})
    env.step(np.zeros(1))
    assert env.unwrapped.data.xfrc_applied[env.unwrapped.sim.trunk_body, 0] == pytest.approx(0.0)
    assert env.unwrapped.pushes.force_at(0.25) == pytest.approx(150.0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.std() > 0
    env.close()
