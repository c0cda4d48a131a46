"""Residual-policy training (:mod:`learning.hyperparams`, :mod:`learning.policy`,
:mod:`learning.rollouts`, :mod:`learning.training`, :mod:`learning.curves`): hyperparameters from
the Zoo-layout YAML files for every registered id, short PPO and SAC runs that train, evaluate on
held-out seeds, save the policy with its VecNormalize statistics, checkpoint and resume; the same
seed gives the same policy; the shipped policies load and act on their ids, and ``crunner
train``'s defaults are the shipped policy's recipe; learning curves; ``crunner train`` and
``crunner evaluate``."""

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml

import crunner_gym  # noqa: F401  (registers the ids)
from crunner_gym.cli import build_parser, main
from crunner_gym.envs import REGISTERED_ENV_IDS
from crunner_gym.errors import InputError
from crunner_gym.experiments.train import DEFAULT_SEED
from crunner_gym.paths import PRIMITIVE_LIBRARY
from crunner_gym.pushes import RandomPushes
from learning.curves import learning_curves
from learning.hyperparams import jsonable_env_kwargs, load_hyperparams
from learning.policy import (SHIPPED_POLICY, PolicyFromBytes, act, check_policy_env, load_policy, policy_env,
                             policy_env_kwargs, policy_files)
from learning.rollouts import EVAL_SEED0, SUMMARY_KEYS, evaluate, summarize
from learning.training import train

ENV = "CRunnerPush-v5"
IDS = REGISTERED_ENV_IDS
TICK_POLICY = SHIPPED_POLICY.parent.parent / "residual_tick_v0" / "policy.zip"
SHORT = {"max_episode_steps": 16}                        # 1.6 s episodes: a short run completes some
TINY = {"n_steps": 64, "batch_size": 64, "n_epochs": 2}  # 64 env steps per rollout and env
QUICK = dict(env_kwargs=SHORT, checkpoint_steps=128, eval_freq=128, eval_episodes=1, tensorboard=False)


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


def _parameters(policy):
    return torch.cat([p.detach().flatten() for p in policy.model.policy.parameters()]).numpy()


def test_hyperparameter_files_in_the_zoo_layout(tmp_path):
    assert set(IDS) <= set(gym.registry)
    for algo in ("ppo", "sac"):
        for env_id in IDS:
            hp = load_hyperparams(algo, env_id)
            assert hp["n_envs"] >= 1 and hp["n_timesteps"] > 0 and hp["policy"] == "MlpPolicy"
            assert hp["normalize"] == {"norm_obs": True, "norm_reward": False}
            assert not set(hp["kwargs"]) & {"n_envs", "n_timesteps", "policy", "normalize"}
    with pytest.raises(InputError, match="no hyperparameters for 'CRunnerPus-v2'"):
        load_hyperparams("ppo", "CRunnerPus-v2")
    with pytest.raises(InputError, match="algo must be one of"):
        load_hyperparams("a2c", ENV)
    with pytest.raises(InputError, match="no hyperparameter file"):
        load_hyperparams("ppo", ENV, tmp_path / "nope.yml")
    bad = tmp_path / "bad.yml"
    bad.write_text(yaml.safe_dump({ENV: {"n_envs": 0, "n_timesteps": 10}}))
    with pytest.raises(InputError, match="n_envs must be a positive integer"):
        load_hyperparams("ppo", ENV, bad)
    bad.write_text(yaml.safe_dump({ENV: {"n_envs": 1, "n_timesteps": 10, "normalize": "yes"}}))
    with pytest.raises(InputError, match="normalize must be"):
        load_hyperparams("ppo", ENV, bad)
    for cost in (-0.1, "much", True):
        bad.write_text(yaml.safe_dump({ENV: {"n_envs": 1, "n_timesteps": 10, "action_cost": cost}}))
        with pytest.raises(InputError, match="action_cost must be a finite number >= 0"):
            load_hyperparams("ppo", ENV, bad)


def test_an_action_cost_is_taken_from_the_training_reward_only(tmp_path):
    """``action_cost`` in a block: the training envs' reward less w |a|^2 per env step (the env's
    own terms in the info, the cost beside them); not a keyword of the algorithm."""
    from learning.training import ActionCost

    block = tmp_path / "cost.yml"
    block.write_text(yaml.safe_dump({ENV: {"n_envs": 1, "n_timesteps": 10, "action_cost": 0.5}}))
    hp = load_hyperparams("ppo", ENV, block)
    assert hp["action_cost"] == 0.5 and "action_cost" not in hp["kwargs"]
    assert load_hyperparams("ppo", ENV)["action_cost"] == 0.0
    plain, costly = gym.make("CRunner-v5"), ActionCost(gym.make("CRunner-v5"), 0.5)
    for env in (plain, costly):
        env.reset(seed=1)
    for a, cost in ((0.4, 0.08), (1.7, 0.5)):         # the action clipped, as the env clips it
        _, r0, *_ = plain.step(np.array([min(a, 1.0)], dtype=np.float32))
        _, r1, *_, info = costly.step(np.array([a], dtype=np.float32))
        assert r1 == pytest.approx(r0 - cost) and info["reward_action"] == pytest.approx(-cost)
        assert sum(v for k, v in info.items() if k.startswith("reward_") and k != "reward_action") == pytest.approx(r0)


def test_env_kwargs_of_a_block_with_pushes_as_a_mapping(tmp_path):
    hp = load_hyperparams("ppo", "CRunnerFootstepPush-v0")      # the push-eval-like training task
    pushes = hp["env_kwargs"]["pushes"]
    assert isinstance(pushes, RandomPushes) and pushes.max_pushes == 1
    assert (pushes.impulse_min_Ns, pushes.impulse_max_Ns, pushes.duration_s) == (10.0, 35.0, 0.1)
    assert hp["env_kwargs"]["episode_s"] == 8.0 and "env_kwargs" not in hp["kwargs"]
    assert load_hyperparams("ppo", "CRunnerFootstep-v0")["env_kwargs"] == {}     # the shared block without them
    assert load_hyperparams("ppo", "CRunnerFootstep-v0")["kwargs"] == hp["kwargs"]
    recorded = json.loads(json.dumps(jsonable_env_kwargs(hp["env_kwargs"])))     # as train.json and a sweep keep it
    assert RandomPushes(**recorded["pushes"]) == pushes
    damping = load_hyperparams("sac", "CRunnerFootstepPush-v0")["env_kwargs"]      # residuals: a YAML list
    assert damping["residuals"] == ("damping",) and json.loads(json.dumps(jsonable_env_kwargs(damping)))[
        "residuals"] == ["damping"]
    f = tmp_path / "hp.yml"
    block = {"n_envs": 1, "n_timesteps": 10}
    # a relative library path is the project's, whatever the working folder; an absolute one is kept
    f.write_text(yaml.safe_dump({ENV: {**block, "env_kwargs": {"library": "optimization/data/primitives.npz",
                                                               "generator": str(tmp_path)}}}))
    kw = load_hyperparams("ppo", ENV, f)["env_kwargs"]
    assert kw["library"] == str(PRIMITIVE_LIBRARY) and Path(kw["library"]).is_file() and kw["generator"] == str(tmp_path)
    recorded = jsonable_env_kwargs(kw)      # train.json: the project's paths relative, so a copied run still loads
    assert recorded["library"] == "optimization/data/primitives.npz" and recorded["generator"] == str(tmp_path)
    for env_kwargs, message in (({"pushes": {"impulse_max": 3.0}}, r"env_kwargs\.pushes\.impulse_max: not a RandomPushes"),
                                ({"pushes": {"interval_s": "often"}}, r"env_kwargs\.pushes\.interval_s must be a number"),
                                ({"pushes": {"impulse_min_Ns": 9.0, "impulse_max_Ns": 3.0}},
                                 r"env_kwargs\.pushes: random pushes need 0 <= impulse_min_Ns"),
                                ({"pushes": {"max_pushes": 0}}, r"env_kwargs\.pushes: .*max_pushes"),
                                ({"pushes": [10.0, 35.0]}, r"env_kwargs\.pushes must be a mapping"),
                                ([1, 2], r"env_kwargs must be a mapping")):
        f.write_text(yaml.safe_dump({ENV: {**block, "env_kwargs": env_kwargs}}))
        with pytest.raises(InputError, match=f"{f}: {ENV}\\.{message}"):
            load_hyperparams("ppo", ENV, f)


@pytest.mark.slow
def test_short_ppo_run_saves_evaluates_and_loads(tmp_path):
    policy, fig = train("ppo", ENV, 0, tmp_path, total_steps=384, n_envs=1, hyperparams=TINY, **QUICK)
    assert fig["steps"] == 384 and fig["algo"] == "ppo" and fig["final_episodes_averaged"] > 0
    log_std = policy.model.policy.log_std.detach().numpy()
    assert np.abs(log_std - (-3.0)).max() > 1e-6                     # gradient steps were taken
    assert sorted(p.name for p in (tmp_path / "checkpoints").glob("*.zip")) == [
        f"residual_{n}_steps.zip" for n in (128, 256, 384)]
    assert (tmp_path / "checkpoints" / "residual_vecnormalize_384_steps.pkl").is_file()
    rows = json.loads((tmp_path / "evaluations.json").read_text())
    assert [r["steps"] for r in rows] == [128, 256, 384] and fig["final_eval"] == rows[-1]
    assert all(0.0 <= r["success_rate"] <= 1.0 and np.isfinite(r["mean_return"]) for r in rows)
    assert (tmp_path / "best" / "policy.zip").is_file() and (tmp_path / "vecnormalize.pkl").is_file()
    loaded = load_policy(tmp_path / "policy.zip")
    assert loaded.normalization is not None and not loaded.normalization.training
    # the last row is the saved policy's (evaluated after the final update, not before it)
    assert evaluate(ENV, lambda o: act(loaded, o), 1, EVAL_SEED0, SHORT) == {
        k: v for k, v in rows[-1].items() if k not in ("steps", "wall_s")}
    np.testing.assert_array_equal(_parameters(loaded), _parameters(policy))
    obs = _observations()
    trained = np.array([act(policy, o) for o in obs])
    np.testing.assert_array_equal(np.array([act(loaded, o) for o in obs]), trained)
    # the statistics are applied: the raw model on raw observations acts differently
    raw = np.array([loaded.model.predict(o, deterministic=True)[0] for o in obs])
    assert not np.array_equal(raw, trained)
    assert trained.shape == (len(obs), 1) and np.all(np.abs(trained) <= 1.0)
    shipped = PolicyFromBytes(policy_files(tmp_path / "policy.zip")).get()     # how sweep workers get it
    np.testing.assert_array_equal(np.array([act(shipped, o) for o in obs]), trained)
    meta = json.loads((tmp_path / "train.json").read_text())
    assert meta["command"].startswith("crunner train --algo ppo") and meta["hyperparams"]["kwargs"]["n_steps"] == 64


@pytest.mark.slow
def test_same_seed_same_policy_and_resume_goes_on(tmp_path):
    a, _ = train("ppo", ENV, 3, tmp_path / "a", total_steps=128, n_envs=1, hyperparams=TINY, **QUICK)
    b, _ = train("ppo", ENV, 3, tmp_path / "b", total_steps=128, n_envs=1, hyperparams=TINY, **QUICK)
    np.testing.assert_array_equal(_parameters(a), _parameters(b))
    # an interrupted run (only 128 of 256 steps) continues from its checkpoint
    c, fig = train("ppo", ENV, 3, tmp_path / "a", total_steps=256, n_envs=1, hyperparams=TINY, resume=True, **QUICK)
    assert fig["resumed_from_steps"] == 128 and fig["steps"] == 256
    assert [r["steps"] for r in json.loads((tmp_path / "a" / "evaluations.json").read_text())] == [128, 256]
    assert not np.array_equal(_parameters(c), _parameters(a))


@pytest.mark.slow
def test_short_sac_run_in_two_processes(tmp_path):
    policy, fig = train("sac", ENV, 0, tmp_path, total_steps=128, n_envs=2,
                        hyperparams={"learning_starts": 32, "buffer_size": 1000, "batch_size": 32}, **QUICK)
    assert fig["steps"] == 128 and fig["n_envs"] == 2
    loaded = load_policy(tmp_path / "policy.zip")
    assert type(loaded.model).__name__ == "SAC"
    obs = _observations(3)
    np.testing.assert_array_equal(np.array([act(loaded, o) for o in obs]), np.array([act(policy, o) for o in obs]))


@pytest.mark.slow
@pytest.mark.parametrize("path, env_id, action_size", [(SHIPPED_POLICY, "CRunnerFootstepPush-v0", 1),
                                                       (TICK_POLICY, "CRunnerPush-v2", 1)])
def test_shipped_policies_load_and_act_on_their_ids(path, env_id, action_size):
    """The shipped policies act on the env and keywords of their train.json (registered ids, the
    action sizes of their residuals); the run's last held-out evaluation is of the saved policy's
    step count; a conversion from a removed id says which."""
    policy = load_policy(path)
    meta = json.loads((path.parent / "train.json").read_text())
    assert meta["command"].startswith("crunner train") and policy_env(path) == env_id
    assert meta["converted"]["from_env"] not in gym.registry
    kwargs = policy_env_kwargs(path)
    check_policy_env(policy, env_id, jsonable_env_kwargs(kwargs))
    env = gym.make(env_id, **kwargs)
    assert policy.action_space.shape == env.action_space.shape == (action_size,)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        action = act(policy, obs)
        assert env.action_space.contains(action) and np.all(np.isfinite(action))
        obs, *_ = env.step(action)
    env.close()


@pytest.mark.parametrize("path, env_id", [(SHIPPED_POLICY, "CRunnerFootstepPush-v0"), (TICK_POLICY, "CRunnerPush-v2")])
def test_push_eval_takes_the_shipped_policies_on_their_keywords(path, env_id):
    """push-eval's policy of a shipped folder acts on its env with its training residuals."""
    from crunner_gym.experiments.push_eval import policy_spec

    spec = policy_spec(path)
    assert spec.env_id == env_id
    trained = policy_env_kwargs(path).get("residuals")            # None: the id's own residuals
    assert (spec.acting_kwargs.get("residuals") is None) == (trained is None)
    assert trained is None or tuple(spec.acting_kwargs["residuals"]) == tuple(trained)


def test_train_defaults_are_the_shipped_policys_recipe():
    """``crunner train`` with no arguments: the algorithm, env id, keywords, steps and seed of the
    shipped policy's train.json."""
    meta = json.loads((SHIPPED_POLICY.parent / "train.json").read_text())
    args = build_parser("train").parse_args(["train"])
    hp = load_hyperparams(args.algo, args.env, args.hyperparams)
    assert (args.algo, args.env) == (meta["algo"], meta["env"]) == ("sac", "CRunnerFootstepPush-v0")
    assert args.steps is None and hp["n_timesteps"] == meta["steps"] == 15000
    assert args.n_envs is None and hp["n_envs"] == meta["n_envs"] == 1
    assert hp["env_kwargs"] == policy_env_kwargs(SHIPPED_POLICY) and hp["env_kwargs"]["residuals"] == ("damping",)
    assert hp["kwargs"] == meta["hyperparams"]["kwargs"]
    assert (args.eval_freq, args.eval_episodes) == (2500, 30)
    assert args.seed is None and DEFAULT_SEED == meta["seed"] == 2


def test_learning_curves_over_seeds(tmp_path):
    for seed, offset in ((0, 0.0), (1, 5.0)):
        rows = [{"steps": s, "mean_return": s / 100 + offset, "success_rate": min(1.0, s / 400)}
                for s in (100, 200, 300 + 100 * seed)]
        (tmp_path / f"seed_{seed}").mkdir()
        (tmp_path / f"seed_{seed}" / "evaluations.json").write_text(json.dumps(rows))
    png = learning_curves({f"seed {s}": tmp_path / f"seed_{s}" for s in (0, 1)}, tmp_path / "curves.png")
    assert (tmp_path / "curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.endswith("curves.png")
    learning_curves({f"seed {s}": tmp_path / f"seed_{s}" for s in (0, 1)}, tmp_path / "with_zero.png",
                    baseline={"mean_return": 1.5, "success_rate": 0.3})
    assert (tmp_path / "with_zero.png").read_bytes() != (tmp_path / "curves.png").read_bytes()
    with pytest.raises(FileNotFoundError, match="evaluations.json"):
        learning_curves({"x": tmp_path / "nope"}, tmp_path / "c.png")


@pytest.mark.slow
def test_train_command_writes_the_run_and_its_curves(capsys, tmp_path):
    hp = tmp_path / "ppo.yml"
    hp.write_text(yaml.safe_dump({ENV: {**load_hyperparams("ppo", ENV)["kwargs"], **TINY, "n_envs": 1,
                                        "n_timesteps": 64, "policy": "MlpPolicy", "normalize": True,
                                        "env_kwargs": SHORT}}))
    assert main(["train", "--algo", "ppo", "--env", ENV, "--hyperparams", str(hp), "--eval-freq", "64",
                 "--eval-episodes", "1", "--steps", "40", "--out", str(tmp_path / "run"), "--no-tensorboard",
                 "--json"]) == 0
    out = capsys.readouterr()
    res = json.loads(out.out)
    # PPO's whole rollout of 64 steps for the 40 asked; the block as run, one n_envs
    assert res["steps"] == 64 and res["steps_requested"] == 40 and res["final_eval"]["steps"] == 64
    assert res["n_envs"] == res["hyperparams"]["n_envs"] == 1 and res["hyperparams"]["n_timesteps"] == 40
    assert "held-out evaluation" in out.err and "zero action" in out.err      # their progress bars
    assert (tmp_path / "run" / "curves.png").is_file() and res["curves"].endswith("curves.png")
    assert tuple(res["zero_eval"]) == SUMMARY_KEYS          # the zero action's level in the curves
    # --eval-episodes 0: no held-out evaluation, no curves
    assert main(["train", "--algo", "ppo", "--env", ENV, "--hyperparams", str(hp), "--eval-episodes", "0",
                 "--out", str(tmp_path / "bare"), "--no-tensorboard", "--no-progress", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["final_eval"] is None and "zero_eval" not in res and "curves" not in res
    assert (tmp_path / "bare" / "policy.zip").is_file() and not (tmp_path / "bare" / "evaluations.json").exists()
    assert not (tmp_path / "bare" / "best").exists()


@pytest.mark.slow
def test_evaluate_command_compares_with_the_zero_action(capsys, tmp_path):
    assert main(["evaluate", "--episodes", "1", "--seed", "7", "--out", str(tmp_path), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["env"] == "CRunnerFootstepPush-v0" and res["env_kwargs"]["residuals"] == ["damping"]
    assert res["episodes_complete"] is True and "success" not in res      # the sweep ran every episode
    assert res["failed"] == [] and sorted(json.loads((tmp_path / "episodes.json").read_text())["results"]) == [
        "controller=policy,seed=7", "controller=zero,seed=7"]
    for who in ("policy", "zero"):
        assert np.isfinite(res[f"{who}_mean_return"]) and res[f"{who}_falls"] in (0, 1)
        assert np.isfinite(res[f"{who}_mean_distance_m"]) and res[f"{who}_limit_ticks"] >= 0
        assert 0.0 < res[f"{who}_mean_speed_mps"] < 0.5      # walked, not fallen at once
        assert 0.0 <= res[f"{who}_success_rate"] <= 1.0
        assert {f"{who}_{k}" for k in SUMMARY_KEYS} <= set(res)


def test_bad_input_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "nope.zip")):
        load_policy(tmp_path / "nope.zip")
    (tmp_path / "junk.zip").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a stable-baselines3 policy"):
        load_policy(tmp_path / "junk.zip")
    with pytest.raises(ValueError, match="total_steps"):
        train("ppo", ENV, 0, tmp_path, total_steps=0, n_envs=1)
    assert main(["evaluate", "--policy", str(tmp_path / "nope.zip")]) == 2
    assert main(["evaluate", "--episodes", "0"]) == 2
    assert main(["train", "--steps", "0", "--out", str(tmp_path)]) == 2
    assert main(["train", "--eval-episodes", "-1", "--out", str(tmp_path)]) == 2
    assert main(["train", "--env", "CRunnerPus-v2", "--out", str(tmp_path)]) == 2
    assert EVAL_SEED0 >= 10**6          # held-out seeds far from the training and push-eval seeds


def test_summarize_gives_its_keys_and_none_for_results_without_the_new_figures():
    new = {"return": 1.0, "fell": False, "distance_m": 2.0, "speed_mps": 0.1, "limit_ticks": 3}
    old = {"return": 1.0, "fell": True, "distance_m": 1.0}                # an episodes.json of an older run
    assert tuple(summarize([new, new])) == SUMMARY_KEYS
    assert summarize([new, new])["limit_ticks"] == 6 and summarize([new, new])["mean_speed_mps"] == 0.1
    both = summarize([new, old])
    assert both["falls"] == 1 and both["mean_speed_mps"] is None and both["limit_ticks"] is None
