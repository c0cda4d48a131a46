"""The envs that decide once per gait step (:mod:`crunner_gym.envs.walk_step`): the checkers,
seeded determinism, pickling and vector envs, the decision points (one per step walked, one more
after a push in single support, none for a push that ends in double support), the zero action
being the planner-only system of ``CRunner-v1`` tick for tick, named errors, and a tiny
``crunner train`` run whose policy ``crunner push-eval`` and ``crunner evaluate`` load."""

import copy
import json
import pickle
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
import yaml
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env, data_equivalence

import crunner_gym  # noqa: F401  (registers the ids)
from crunner_gym.cli import main
from crunner_gym.config import CONFIG_DIR
from crunner_gym.envs import STEP_ENV_IDS, walk_step, walk_step_v2
from crunner_gym.envs.randomize import Randomization
from crunner_gym.envs.walk_v1 import OBS_SIZE as OBS_SIZE_V1
from crunner_gym.pushes import Push, RandomPushes
from step_results import run, same

ZERO = np.zeros(2, dtype=np.float32)
PERTURBED = dict(pushes=RandomPushes(interval_s=1.0, impulse_min_Ns=2.0, impulse_max_Ns=6.0, start_after_s=0.5),
                 randomization=Randomization(mass_spread=0.03, stiffness_spread=0.05, motor_inertia_spread=0.05,
                                             friction_range=(0.7, 0.9)))


def _actions(n, seed=0):
    """A fixed, small, varying action sequence."""
    return [np.array([0.3 * np.sin(0.7 * i + seed), 0.5 * np.cos(0.5 * i + seed)], dtype=np.float32)
            for i in range(n)]


def _episode(episode_s, pushes=(), seed=0, **kwargs):
    """A zero-action episode of CRunnerStep-v1 (exact start): (env, reset result, steps)."""
    env = gym.make("CRunnerStep-v1", episode_s=episode_s, reset_noise_scale=0.0, **kwargs)
    reset = env.reset(seed=seed, options={"pushes": list(pushes)})
    return env, reset, run(env, [ZERO] * 1000)


# ---- the checkers ---------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", STEP_ENV_IDS)
def test_gymnasium_and_sb3_env_checkers(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id, render_mode="rgb_array", width=96, height=64)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert not [str(w.message) for w in caught if "infinity" not in str(w.message)]
    sb3_check_env(env.unwrapped, warn=True)
    obs, info = env.reset(seed=1)
    module = walk_step if env_id.endswith("-v1") else walk_step_v2
    assert obs.shape == (module.OBS_SIZE,) and env.action_space.shape == ((2,) if module is walk_step else (3,))
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and isinstance(reward, float) and not (terminated or truncated)
    assert info["decision"] == "lift-off" and 0.55 < info["duration_s"] < 1.1
    env.close()


def test_documented_info_keys_sections_and_rewards():
    env = gym.make("CRunnerStep-v1")
    _, info = env.reset(seed=0)
    assert tuple(info) == walk_step.INFO_KEYS and info["duration_s"] == 0.0 and info["decision"] == "lift-off"
    _, reward, _, _, info = env.step(np.array([0.2, -0.3], dtype=np.float32))
    assert tuple(info) == walk_step.INFO_KEYS
    assert reward == pytest.approx(sum(info[k] for k in ("reward_progress", "reward_alive", "reward_effort",
                                                         "reward_fall")), abs=1e-12)
    assert info["reward_alive"] == pytest.approx(info["duration_s"])            # w_alive 1 per s
    assert info["time_s"] == pytest.approx(info["duration_s"])
    section = re.search(r"\nInfo\n(.*?)\n\S", walk_step.__doc__, re.S).group(1)
    assert {"duration_s", "decision"} <= set(re.findall(r"``(\w+)``", section))
    for heading in ("Description", "Action Space", "Observation Space", "Rewards", "Episode End", "Arguments",
                    "Version History"):
        assert f"\n{heading}\n" in walk_step.__doc__
    env.close()


def test_wrong_inputs_are_named():
    env = gym.make("CRunnerStep-v1")
    with pytest.raises(ResetNeeded):
        env.unwrapped.step(ZERO)
    env.reset(seed=0)
    for bad in (np.zeros(1), np.zeros(3), np.zeros((1, 2))):
        with pytest.raises(ValueError, match=r"action must have shape \(2,\)"):
            env.unwrapped.step(bad)
    for bad in (np.array([np.nan, 0.0]), np.array([0.0, np.inf])):
        with pytest.raises(ValueError, match="action must be finite"):
            env.unwrapped.step(bad)
    env.unwrapped.step(np.array([5.0, -5.0]))                # clipped to the full residuals
    w = env.unwrapped.walker
    assert w.residual_m == pytest.approx(0.1) and w.timing_residual_s == pytest.approx(-0.1)
    with pytest.raises(ValueError, match=r"unknown reset option"):
        env.reset(seed=0, options={"push": []})
    env.close()
    with pytest.raises(TypeError, match="control_rate_hz is not an argument"):
        gym.make("CRunnerStep-v1", control_rate_hz=10.0)
    with pytest.raises(ValueError, match="max_timing_residual_s must be > 0"):
        walk_step.CRunnerStepEnv(max_timing_residual_s=0.0)


# ---- the decision points --------------------------------------------------------------------
def test_one_decision_per_step_walked_and_the_episode_ends_at_episode_s():
    env, (obs0, _), steps = _episode(8.0)
    walked = env.unwrapped.walker.pattern.step_index            # steps begun after the first
    kinds = [s[4]["decision"] for s in steps]
    assert kinds[:-1] == ["lift-off"] * walked and kinds[-1] == "time-limit"
    assert len(steps) == walked + 1 and walked >= 8
    assert steps[-1][3] is True and steps[-1][2] is False and not any(s[3] for s in steps[:-1])
    assert steps[-1][4]["time_s"] == pytest.approx(8.0)
    durations = np.array([s[4]["duration_s"] for s in steps])
    assert durations.sum() == pytest.approx(8.0) and np.all(durations[:-1] > 0.55) and np.all(durations < 1.1)
    for obs in [obs0] + [s[0] for s in steps[:-1]]:              # a lift-off: phase about 0, all swing ahead
        assert obs[34] > 0.999 and obs[46] > 0.4
    env.close()


def test_a_push_in_single_support_adds_a_decision_one_in_double_support_does_not():
    _, _, calm = _episode(5.0)
    t = np.cumsum([s[4]["duration_s"] for s in calm])
    liftoff = t[2]                                              # a lift-off mid-episode
    ssp = calm[2][0][46]                                        # its single support [s]
    mid = Push.from_impulse(8.0, 0.1, liftoff + 0.3 * ssp)      # ends in single support
    env, _, pushed = _episode(5.0, [mid])
    kinds = [s[4]["decision"] for s in pushed]
    assert kinds.count("push") == 1 and len(pushed) == len(calm) + 1
    i = kinds.index("push")
    assert pushed[i][4]["time_s"] == pytest.approx(mid.start_s + mid.duration_s, abs=1.5e-3)
    assert pushed[i][0][43] > calm[i][0][43] + 0.05           # the velocity error the push left, forward
    assert 0.0 < pushed[i][0][46] < ssp                         # touchdown still ahead
    env.close()
    late = Push.from_impulse(8.0, 0.1, liftoff + ssp + 0.02)    # ends in double support
    env, _, pushed = _episode(5.0, [late])
    assert [s[4]["decision"] for s in pushed].count("push") == 0 and len(pushed) == len(calm)
    env.close()


def test_the_zero_action_is_the_planner_only_v1_system_tick_for_tick():
    """CRunner-v1 at 1 kHz with the zero action (the planner alone) passes through the same states:
    at every decision time the observation's v1 part and the CoM are equal, bit for bit, and the
    step env's rewards are the per-tick rewards summed."""
    kwargs = dict(episode_s=4.0, pushes=RandomPushes(interval_s=1.0, impulse_min_Ns=2.0, impulse_max_Ns=6.0,
                                                     start_after_s=0.5))
    step_env = gym.make("CRunnerStep-v1", **kwargs)
    tick_env = gym.make("CRunner-v1", control_rate_hz=1000.0, **kwargs)
    obs_s, _ = step_env.reset(seed=2)
    obs_t, _ = tick_env.reset(seed=2)
    assert np.array_equal(obs_s[:OBS_SIZE_V1], obs_t)
    kinds = set()
    for obs, reward, terminated, truncated, info in run(step_env, [ZERO] * 100):
        total = 0.0
        for _ in range(round(info["duration_s"] / 1e-3)):
            obs_t, r, *_, info_t = tick_env.step(ZERO)
            total += r
        assert info_t["time_s"] == info["time_s"] and info_t["com_x_m"] == info["com_x_m"]
        assert np.array_equal(obs[:OBS_SIZE_V1], obs_t)
        assert reward == pytest.approx(total, rel=1e-9, abs=1e-9)
        kinds.add(info["decision"])
    assert kinds == {"lift-off", "push", "time-limit"} <= set(walk_step.DECISIONS) and not terminated and truncated
    step_env.close()
    tick_env.close()


# ---- determinism, copies, vector envs ----------------------------------------------------------
def test_same_seed_same_rollout_and_a_copy_mid_episode_goes_on_alike():
    actions = _actions(10)
    runs = []
    for seed in (3, 3, 4):
        env = gym.make("CRunnerStepPush-v1", episode_s=5.0, **PERTURBED)
        runs.append((env.reset(seed=seed), run(env, actions)))
        env.close()
    (ra, a), (rb, b), (rc, c) = runs
    assert data_equivalence(ra, rb, exact=True) and same(a, b) and a[-1][3] and not a[-1][2]
    assert not np.array_equal(ra[0], rc[0])
    env = gym.make("CRunnerStepPush-v1", episode_s=5.0, **PERTURBED)
    env.reset(seed=3)
    run(env, actions[:3])
    pickled, copied = pickle.loads(pickle.dumps(env)), copy.deepcopy(env)
    rest = run(env, actions[3:])
    assert same(rest, a[3:]) and same(run(pickled, actions[3:]), rest) and same(run(copied, actions[3:]), rest)
    for e in (env, pickled, copied):
        e.close()


def test_async_vector_env_and_sb3_subprocess_env():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    envs = gym.vector.AsyncVectorEnv([lambda: gym.make("crunner_gym:CRunnerStep-v1")] * 2, context="spawn")
    obs, _ = envs.reset(seed=1)
    assert obs.shape == (2, walk_step.OBS_SIZE) and not np.array_equal(obs[0], obs[1])
    obs, reward, term, trunc, info = envs.step(np.zeros((2, 2), dtype=np.float32))
    assert np.all(np.isfinite(obs)) and reward.shape == (2,) and not term.any() and not trunc.any()
    assert list(info["decision"]) == ["lift-off"] * 2 and np.all(info["duration_s"] > 0.55)
    envs.close()
    venv = make_vec_env("crunner_gym:CRunnerStepPush-v1", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv,
                        vec_env_kwargs={"start_method": "spawn"})
    venv.reset()
    obs, reward, done, infos = venv.step(np.zeros((2, 2), dtype=np.float32))
    assert obs.shape == (2, walk_step.OBS_SIZE) and not done.any() and infos[0]["decision"] == "lift-off"
    venv.close()


# ---- training and the commands ----------------------------------------------------------------
@pytest.mark.slow
def test_tiny_train_run_gives_a_policy_push_eval_and_evaluate_load(capsys, tmp_path, monkeypatch):
    hp = tmp_path / "ppo.yml"
    block = yaml.safe_load((CONFIG_DIR / "rl" / "ppo.yml").read_text())["CRunnerStepPush-v1"]
    block["env_kwargs"]["max_residual_m"] = 0.05         # an action scale: push-eval must act with it too
    hp.write_text(yaml.safe_dump({"CRunnerStepPush-v1": {**block, "n_steps": 32, "batch_size": 32}}))
    out = tmp_path / "run"
    assert main(["train", "--json", "--env", "CRunnerStepPush-v1", "--steps", "64", "--n-envs", "1", "--hyperparams",
                 str(hp), "--eval-freq", "64", "--eval-episodes", "1", "--no-tensorboard", "--no-progress",
                 "--out", str(out)]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["steps"] == 64 and (out / "policy.zip").is_file() and (out / "train.json").is_file()
    made, make = [], gym.make
    monkeypatch.setattr(gym, "make", lambda env_id, **kw: made.append((env_id, kw)) or make(env_id, **kw))
    assert main(["push-eval", "--json", "--no-progress", "--controllers", "mpc-timing+rl", "heuristic+rl",
                 "--policy", str(out / "policy.zip"), "--impulse-max", "0", "--phases", "0.5", "--trials", "1",
                 "--workers", "1", "--out", str(tmp_path / "pe")]) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res["controllers"]) == {"mpc-timing+rl", "heuristic+rl"} and not res["skipped"]
    assert res["policy_env"] == "CRunnerStepPush-v1"
    # the training keywords less the protocol's own (its push, the env's 20 s)
    assert res["policy_env_kwargs"] == {"max_residual_m": 0.05}
    trials = [kw for env_id, kw in made if env_id == "CRunnerStepPush-v1" and "step_planner" in kw]
    assert len(trials) == 2 and all(kw["max_residual_m"] == 0.05 and kw["pushes"] is None and "episode_s" not in kw
                                    for kw in trials)
    monkeypatch.undo()
    assert all(row["success_rate"]["+0.0"] is not None for row in res["controllers"].values())
    assert main(["evaluate", "--json", "--no-progress", "--policy", str(out / "best" / "policy.zip"),
                 "--episodes", "1", "--workers", "1", "--out", str(tmp_path / "ev")]) == 0
    ev = json.loads(capsys.readouterr().out)
    assert ev["env"] == "CRunnerStepPush-v1" and ev["policy_falls"] is not None and ev["zero_falls"] is not None
    # on the block's env_kwargs, as trained (8 s episodes, one push), not the id's 20 s defaults
    assert ev["env_kwargs"]["episode_s"] == 8.0 and ev["env_kwargs"]["pushes"]["max_pushes"] == 1
    # --env-set: undisturbed on the trained action scale (1e-6: a number, though YAML 1.1 reads a string)
    assert main(["evaluate", "--json", "--no-progress", "--policy", str(out / "policy.zip"), "--episodes", "1",
                 "--workers", "1", "--env-set", "pushes=null", "--env-set", "episode_s=1e0",
                 "--out", str(tmp_path / "ev2")]) == 0
    ev = json.loads(capsys.readouterr().out)
    assert ev["env_kwargs"] == {"episode_s": 1.0, "pushes": None, "max_residual_m": 0.05}
    assert ev["policy_mean_distance_m"] < 0.5          # 1 s of walking, not 8
    for bad, named in (("nope=1", "unexpected keyword argument 'nope'"), ("episode_s", "expects KEY=VALUE"),
                       ("pushes.impulse_min_Ns=x", "must be a number")):
        assert main(["evaluate", "--policy", str(out / "policy.zip"), "--env-set", bad, "--out", str(tmp_path)]) == 2
        assert named in capsys.readouterr().err
    # a policy trained on a changed inner loop: push-eval tries it on that loop or says why not
    run = json.loads((out / "train.json").read_text())
    run["hyperparams"]["env_kwargs"]["controller"] = {"balancer": {"com_damping_ratio": 0.7}}
    (out / "train.json").write_text(json.dumps(run))
    args = ["push-eval", "--json", "--no-progress", "--controllers", "mpc-timing+rl",
            "--policy", str(out / "policy.zip"), "--impulse-max", "0", "--phases", "0.5", "--trials", "1",
            "--workers", "1", "--out", str(tmp_path / "pe2")]
    assert main(args) == 2 and "trained on another controller configuration" in capsys.readouterr().err
    assert main(args + ["--controller-set", "balancer.com_damping_ratio=0.7"]) == 0
    assert json.loads(capsys.readouterr().out)["controllers"]["mpc-timing+rl"]["success_rate"]["+0.0"] == 1.0


def test_the_shipped_policy_for_push_eval_and_a_policy_on_a_foreign_env():
    from crunner_gym.benchmark import PushProtocol, trial_env
    from crunner_gym.errors import InputError
    from crunner_gym.experiments.push_eval import policy_spec
    from learning.residual import SHIPPED_POLICY, check_policy_env, load_policy, policy_env

    spec = policy_spec(SHIPPED_POLICY)
    assert spec.env_id == "CRunnerStepPush-v2" and spec.digest and spec.name == str(SHIPPED_POLICY)
    env_id, kw = trial_env("mpc-timing+rl", PushProtocol(timing_library="2d"), spec)
    assert (env_id, kw["step_planner"], kw["library"]) == ("CRunnerStepPush-v2", "mpc-timing", "2d")
    assert policy_env(SHIPPED_POLICY) == "CRunnerStepPush-v2"
    with pytest.raises(InputError, match=r"observation shape \(48,\) is not CRunnerStep-v1's \(47,\)"):
        check_policy_env(load_policy(SHIPPED_POLICY), "CRunnerStep-v1")


def test_a_touchdown_with_the_com_below_the_landed_sole_keeps_the_nominal_step():
    """A tumbling robot (seen once in training: the landed sole 0.65 m above the CoM, before the
    fall criterion) is no state for the MPC (its com_z_m > 0 check): the walker keeps the nominal
    step and counts a planner failure instead of raising."""
    env = gym.make("CRunnerStep-v1")
    env.reset(seed=0)
    walker, t = env.unwrapped.walker, env.unwrapped.sim.time
    walker._landed = np.array([0.0, env.unwrapped.sim.com()[1] + 0.65])
    walker._plan(walker.pattern.sample(t), walker.pattern.gait(t), 0.2)
    assert walker.planner.failures == 1 and walker.pattern.next_k == walker._nominal_next(walker.pattern.current_k)
    assert walker.pattern.next_ssp_s is None
    env.close()


# ---- the v2 envs: the CoM damping in the decision -------------------------------------------
def test_v2_zero_action_is_the_v1_system_and_its_damping_action_reaches_the_gains():
    """The zero damping part gives CRunnerStep-v1's states bit for bit; a decision's damping
    ratio (piecewise linear over damping_range) is in the observation, in the walker and in the
    balancer's D_CoM, K_CoM unchanged, and a later zero gives back the configured gains."""
    kwargs = dict(episode_s=3.0, pushes=RandomPushes(interval_s=1.0, impulse_min_Ns=2.0, impulse_max_Ns=6.0,
                                                     start_after_s=0.5))
    env1, env2 = gym.make("CRunnerStepPush-v1", **kwargs), gym.make("CRunnerStepPush-v2", **kwargs)
    r1, r2 = env1.reset(seed=5), env2.reset(seed=5)
    assert np.array_equal(r1[0], r2[0][:walk_step.OBS_SIZE]) and r2[0][walk_step.OBS_SIZE] == 0.3
    a1 = _actions(20)
    s1, s2 = run(env1, a1), run(env2, [np.append(a, 0.0).astype(np.float32) for a in a1])
    assert len(s1) == len(s2) and s1[-1][3]
    for x, y in zip(s1, s2):
        assert np.array_equal(x[0], y[0][:walk_step.OBS_SIZE]) and x[1] == y[1] and x[4]["time_s"] == y[4]["time_s"]
    u = env2.unwrapped
    assert [u.damping_ratio(a) for a in (-1.0, -0.5, 0.0, 0.5, 1.0)] == pytest.approx([0.1, 0.2, 0.3, 0.65, 1.0])
    env2.reset(seed=5)
    walker = u.walker
    obs, *_ = env2.step(np.array([0.0, 0.0, 1.0], dtype=np.float32))
    assert obs[walk_step.OBS_SIZE] == 1.0 and walker.damping_ratio == 1.0
    obs, *_ = env2.step(np.array([0.0, 0.0, 0.0], dtype=np.float32))
    gains_03 = walker._gains
    walker.set_damping_ratio(0.9)
    assert np.array_equal(walker._gains.K_com, gains_03.K_com)          # the same posture's stiffness
    assert np.allclose(walker._gains.D_com, 3.0 * gains_03.D_com)       # D linear in xi (eq. (29))
    walker.set_damping_ratio(0.3)                                       # back: the contact state's own gains
    assert np.array_equal(walker._gains.D_com, gains_03.D_com) and np.array_equal(walker._gains.K_com, gains_03.K_com)
    for env in (env1, env2):
        env.close()


def test_v2_wrong_damping_inputs_are_named():
    with pytest.raises(ValueError, match=r"damping_range must satisfy 0 < xi_lo <= 0.3"):
        gym.make("CRunnerStep-v2", damping_range=(0.4, 1.0))
    with pytest.raises(ValueError, match="damping_range must satisfy"):
        gym.make("CRunnerStep-v2", damping_range=(0.0, 1.0))
    with pytest.raises(TypeError, match="damping_range must be two numbers"):
        gym.make("CRunnerStep-v2", damping_range=0.5)
    env = gym.make("CRunnerStep-v2")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(3,\)"):
        env.step(ZERO)
    env.unwrapped.step(np.array([0.0, 0.0, 7.0]))                       # clipped: xi_hi
    assert env.unwrapped.walker.damping_ratio == 1.0
    for bad in (0.0, -0.1, np.nan):
        with pytest.raises(ValueError, match="damping ratio must be finite and > 0"):
            env.unwrapped.walker.set_damping_ratio(bad)
    env.close()
