"""The PPO residual of :mod:`learning.residual`: a short SB3 run trains, saves and loads; the
same seed gives the same policy; the shipped policy loads and acts; ``crunner evaluate``."""

import importlib.util
import json

import gymnasium as gym
import numpy as np
import pytest
import torch

import crunner_gym  # noqa: F401  (registers the ids)
from crunner_gym.cli import main
from learning.residual import PPO_KWARGS, SHIPPED_POLICY, act, load_policy, train

ENV = "CRunnerPush-v0"
SHORT = {"max_episode_steps": 16}                        # 1.6 s episodes: a short run completes some
TINY = {"n_steps": 64, "batch_size": 64, "n_epochs": 2}  # 128 env steps per rollout with 2 envs


def _observations(n=8, seed=5):
    """Env observations along a zero-action rollout."""
    env = gym.make(ENV)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(n - 1):
        obs, *_ = env.step(np.zeros(1, dtype=np.float32))
        out.append(obs)
    env.close()
    return np.array(out)


def _parameters(model):
    return torch.cat([p.detach().flatten() for p in model.policy.parameters()]).numpy()


@pytest.mark.slow
def test_short_training_saves_loads_and_predicts_the_same(tmp_path):
    model, fig = train(ENV, 384, seed=0, n_envs=2, out=tmp_path, env_kwargs=SHORT, ppo_kwargs=TINY,
                       checkpoint_steps=128)
    assert fig["steps"] == 384 and fig["final_episodes_averaged"] > 0 and np.isfinite(fig["final_mean_episode_reward"])
    log_std = model.policy.log_std.detach().numpy()
    assert np.abs(log_std - PPO_KWARGS["policy_kwargs"]["log_std_init"]).max() > 1e-6   # gradient steps were taken
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == [
        f"residual_{n}_steps.zip" for n in (128, 256, 384)]
    loaded = load_policy(tmp_path / "policy.zip")
    np.testing.assert_array_equal(_parameters(loaded), _parameters(model))
    obs = _observations()
    trained = np.array([act(model, o) for o in obs])
    np.testing.assert_array_equal(np.array([act(loaded, o) for o in obs]), trained)
    assert trained.shape == (len(obs), 1) and np.all(np.abs(trained) <= 1.0)


@pytest.mark.slow
def test_same_seed_same_policy(tmp_path):
    a, _ = train(ENV, 128, seed=3, n_envs=2, out=tmp_path / "a", env_kwargs=SHORT, ppo_kwargs=TINY)
    b, _ = train(ENV, 128, seed=3, n_envs=2, out=tmp_path / "b", env_kwargs=SHORT, ppo_kwargs=TINY)
    np.testing.assert_array_equal(_parameters(a), _parameters(b))


@pytest.mark.slow
def test_shipped_policy_loads_and_acts():
    model = load_policy()
    meta = json.loads((SHIPPED_POLICY.parent / "train.json").read_text())
    assert meta["env"] == ENV and meta["command"].startswith("crunner train") and meta["wall_s"] > 0
    env = gym.make(ENV)
    assert model.observation_space.shape == env.observation_space.shape
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        action = act(model, obs)
        assert action.shape == (1,) and np.all(np.isfinite(action)) and env.action_space.contains(action)
        obs, *_ = env.step(action)
    env.close()


@pytest.mark.slow
def test_evaluate_command_compares_with_the_zero_action(capsys, tmp_path):
    assert main(["evaluate", "--episodes", "1", "--seed", "7", "--out", str(tmp_path), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["failed"] == [] and sorted(json.loads((tmp_path / "episodes.json").read_text())["results"]) == [
        "controller=policy,seed=7", "controller=zero,seed=7"]
    for who in ("policy", "zero"):
        assert np.isfinite(res[f"{who}_mean_return"]) and res[f"{who}_falls"] in (0, 1)
        assert np.isfinite(res[f"{who}_mean_distance_m"])


def test_bad_input_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "nope.zip")):
        load_policy(tmp_path / "nope.zip")
    with pytest.raises(ValueError, match="total_steps"):
        train(ENV, 0, seed=0, n_envs=1, out=tmp_path)
    with pytest.raises(SystemExit, match="nope.zip"):
        main(["evaluate", "--policy", str(tmp_path / "nope.zip")])


@pytest.mark.skipif(importlib.util.find_spec("tensorboard") is not None, reason="tensorboard is installed")
def test_tensorboard_without_the_package_says_so(tmp_path):
    with pytest.raises(SystemExit, match="tensorboard package"):
        main(["train", "--steps", "1", "--out", str(tmp_path), "--tensorboard", str(tmp_path / "tb")])
