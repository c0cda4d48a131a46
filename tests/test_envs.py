"""One suite over every registered env id, after Gymnasium's own env tests (tests/envs/test_envs.py:
check_env with the passive checker, seeded determinism, pickling), plus this env's contract: an
episode of ``episode_s`` seconds at any control rate, render_fps = 1 / dt, pushes, randomization,
user forces in ``xfrc_applied``, named errors, documented info keys, vector envs and SB3's checker.
"""

import copy
import pickle
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env, data_equivalence

import crunner_gym  # noqa: F401  (registers the ids)
from crunner_gym.config import ConfigError
from crunner_gym.envs import ENV_IDS
from crunner_gym.envs import walk
from crunner_gym.envs.randomize import Randomization
from crunner_gym.pushes import Push, RandomPushes
from step_results import run, same

ZERO = np.zeros(1, dtype=np.float32)
# pushes from 0.5 s on, about one a second, and a randomized robot: both inside a 5 s rollout
PERTURBED = dict(pushes=RandomPushes(interval_s=1.0, impulse_min_Ns=2.0, impulse_max_Ns=6.0, start_after_s=0.5),
                 randomization=Randomization(mass_spread=0.03, stiffness_spread=0.05, motor_inertia_spread=0.05,
                                             friction_range=(0.7, 0.9)))


def _dim(env_id):
    """The action size of an id: v0 the landing residual, v1 also the step-duration residual."""
    return 2 if env_id.endswith("-v1") else 1


def _actions(n, seed=0, dim=1):
    """A fixed, small, varying action sequence (the walker falls under large landing noise)."""
    return [np.array([0.2 * np.sin(0.7 * i + seed), 0.3 * np.cos(0.5 * i + seed)][:dim], dtype=np.float32)
            for i in range(n)]


# ---- Gymnasium's generic checks ------------------------------------------------------------
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_env_checker(env_id):
    env = gym.make(env_id, render_mode="rgb_array", width=96, height=64)   # the passive checker wraps it
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)      # spaces, seeded resets, step determinism, data not reused, render
    # only the unbounded observation space is remarked on (as for Walker2d-v5): no other warning
    assert not [str(w.message) for w in caught if "infinity" not in str(w.message)]
    obs, info = env.reset(seed=1)
    for _ in range(2):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and obs.dtype == np.float64
    assert isinstance(reward, float) and terminated is False and truncated is False
    env.close()


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_rollout_with_pushes_and_randomization(env_id):
    """5 s of simulated time, bit for bit; another seed gives another episode."""
    actions = _actions(50, dim=_dim(env_id))
    runs = []
    for seed in (3, 3):
        env = gym.make(env_id, **PERTURBED)
        runs.append((env.reset(seed=seed), run(env, actions)))
        pushes = env.unwrapped.pushes.pushes
        env.close()
    (reset_a, a), (reset_b, b) = runs
    assert len(a) == 50 and not a[-1][2], "the perturbed walk must last the 5 s"
    assert a[-1][4]["time_s"] == pytest.approx(5.0)
    assert len(pushes) >= 2 and pushes[0].start_s < 4.0                   # pushes inside the 5 s
    assert data_equivalence(reset_a, reset_b, exact=True) and same(a, b)
    assert all(np.isfinite(step[0]).all() for step in a)
    env = gym.make(env_id, **PERTURBED)
    obs_c, _ = env.reset(seed=4)
    c = run(env, actions[:5])
    assert env.unwrapped.pushes.pushes != pushes
    assert not np.array_equal(obs_c, reset_a[0]) and not np.array_equal(c[-1][0], a[4][0])
    env.close()


def test_seeds_matter_without_perturbations_and_a_reset_forgets_the_last_episode():
    env = gym.make("CRunner-v0")
    first = [env.reset(seed=s)[0] for s in (0, 1)]
    assert not np.array_equal(*first)                   # the reset noise is seeded
    env.reset(seed=0)
    a = run(env, _actions(5))
    run(env, _actions(5, seed=1))
    env.reset(seed=0)                                    # same seed after another episode: the same one
    assert same(a, run(env, _actions(5)))
    env.close()
    exact = gym.make("CRunner-v0", reset_noise_scale=0.0)
    assert np.array_equal(exact.reset(seed=0)[0], exact.reset(seed=1)[0])
    exact.close()


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickle_and_deepcopy_round_trips(env_id):
    """Before reset, after reset, and mid-episode (with pushes), the copies go on exactly as the original."""
    env = gym.make(env_id, **PERTURBED)
    d = _dim(env_id)
    before = (pickle.loads(pickle.dumps(env)), copy.deepcopy(env))
    reset = env.reset(seed=5)
    original = run(env, _actions(2, dim=d))
    for dup in before:
        assert data_equivalence(dup.reset(seed=5), reset, exact=True) and same(run(dup, _actions(2, dim=d)), original)
        dup.close()
    env.reset(seed=7)
    after = (pickle.loads(pickle.dumps(env)), copy.deepcopy(env))
    original = run(env, _actions(2, dim=d))
    for dup in after:
        assert same(run(dup, _actions(2, dim=d)), original)
        dup.close()
    env.reset(seed=7)
    run(env, _actions(12, dim=d))                                        # mid-episode, past pushes
    assert any(p.start_s < env.unwrapped.sim.time for p in env.unwrapped.pushes.pushes)
    pickled, copied = pickle.loads(pickle.dumps(env)), copy.deepcopy(env)
    actions = _actions(20, seed=2, dim=d)
    original = run(env, actions)
    assert len(original) == 20
    assert same(run(pickled, actions), original) and same(run(copied, actions), original)
    for e in (env, pickled, copied):
        e.close()


# ---- the episode ---------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("rate", [10.0, 100.0])
def test_render_fps_is_one_over_dt(env_id, rate):
    env = gym.make(env_id, control_rate_hz=rate)
    u = env.unwrapped
    assert u.dt == pytest.approx(1.0 / rate) and u.metadata["render_fps"] == 1.0 / u.dt
    assert type(u).metadata["render_fps"] == 10                           # the class keeps its own
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("rate", [10.0, 100.0])
def test_episode_truncates_at_episode_s(env_id, rate):
    env = gym.make(env_id, control_rate_hz=rate, episode_s=0.5)
    assert env.spec.max_episode_steps is None                             # no TimeLimit: the env's own
    env.reset(seed=0)
    steps = run(env, [np.zeros(_dim(env_id), dtype=np.float32)] * 1000)
    assert len(steps) == round(0.5 * rate) and steps[-1][3] is True and steps[-1][2] is False
    assert not any(s[3] for s in steps[:-1])
    assert steps[-1][4]["time_s"] == pytest.approx(0.5)
    env.close()


@pytest.mark.slow
def test_random_pushes_act_inside_an_episode_at_100_hz():
    env = gym.make("CRunnerPush-v0", control_rate_hz=100.0, reset_noise_scale=0.0)
    u = env.unwrapped
    seed = next(s for s in range(50) if env.reset(seed=s) and u.pushes.pushes and u.pushes.pushes[0].start_s < 3.0)
    push = u.pushes.pushes[0]
    assert abs(push.impulse_Ns) >= 5.0 and push.duration_s == pytest.approx(0.1)
    steps = run(env, [ZERO] * int(round((push.start_s + push.duration_s + 0.05) * 100)))
    assert not steps[-1][2], f"seed {seed}: fell"
    forces = [s[4]["push_force_N"] for s in steps]
    assert sum(f != 0.0 for f in forces) in (9, 10, 11)                   # 0.1 s of 10 ms steps
    assert max(forces, key=abs) == pytest.approx(push.force_N)
    assert u.data.xfrc_applied[u.sim.trunk_body, 0] == 0.0                # taken back after the push
    # the same seed without pushes walks differently after the push
    calm = gym.make("CRunner-v0", control_rate_hz=100.0, reset_noise_scale=0.0)
    calm.reset(seed=seed)
    assert not np.array_equal(run(calm, [ZERO] * len(steps))[-1][0], steps[-1][0])
    env.close()
    calm.close()


def test_a_users_force_on_the_trunk_acts_and_stays():
    """A force written into data.xfrc_applied acts; pushes add and take back only their own."""
    def walk(force_N):
        env = gym.make("CRunner-v0")
        env.reset(seed=0, options={"pushes": [Push(150.0, 0.1, start_s=0.1)]})
        u = env.unwrapped
        u.data.xfrc_applied[u.sim.trunk_body, 0] = force_N
        steps = run(env, [ZERO] * 4)
        assert u.data.xfrc_applied[u.sim.trunk_body, 0] == force_N       # still there after the push
        env.close()
        return steps[-1][4]["com_x_m"]
    assert walk(40.0) > walk(0.0) + 1e-3


def test_scheduled_push_moves_the_robot_and_renders_headless(tmp_path):
    env = gym.make("CRunner-v0", render_mode="rgb_array", width=320, height=200)
    with pytest.raises(ResetNeeded):
        env.unwrapped.schedule_push(Push(10.0, 0.1, 0.0))
    env.reset(seed=0, options={"pushes": [Push.from_impulse(15.0, 0.1, start_s=0.2)]})
    env.unwrapped.schedule_push(Push(-30.0, 0.05, start_s=0.3))
    env.step(ZERO)
    u = env.unwrapped
    assert u.data.xfrc_applied[u.sim.trunk_body, 0] == pytest.approx(0.0)
    assert u.pushes.force_at(0.25) == pytest.approx(150.0) and u.pushes.force_at(0.32) == pytest.approx(-30.0)
    run(env, [ZERO] * 9)
    frame = env.render()
    assert frame.shape == (200, 320, 3) and frame.dtype == np.uint8 and frame.std() > 0
    sky = frame[:20].reshape(-1, 3).mean(0)
    assert sky[2] > sky[0] + 20                                           # a blue sky, not black
    px = frame.reshape(-1, 3).astype(int)
    orange = np.sum((px[:, 0] > 180) & (px[:, 1] > 60) & (px[:, 1] < 160) & (px[:, 2] < 90))
    blue = np.sum((px[:, 2] > 150) & (px[:, 0] < 90) & (px[:, 1] > 70) & (px[:, 1] < 170))
    assert orange > 50 and blue > 50                                      # right leg orange, left blue
    rows = np.nonzero(((px[:, 0] > 180) & (px[:, 2] < 90)).reshape(200, 320).any(1))[0]
    assert rows.min() > 5 and rows.max() < 195                            # the legs are in the frame
    import imageio.v2 as imageio
    imageio.imwrite(tmp_path / "frame.png", frame)
    copied = copy.deepcopy(env)                                            # a renderer does not stop a copy
    np.testing.assert_array_equal(copied.render(), frame)
    copied.close()
    env.close()
    env.close()                                                            # closing twice is fine


def test_randomized_resets_build_other_robots():
    env = gym.make("CRunner-v0", randomization=Randomization(mass_spread=0.1))
    masses = []
    for seed in (0, 1, 0):
        env.reset(seed=seed)
        masses.append(env.unwrapped.model.body_mass.copy())
    assert not np.array_equal(masses[0], masses[1]) and np.array_equal(masses[0], masses[2])
    env.close()


@pytest.mark.slow
def test_default_reset_noise_still_walks():
    """10 s of the zero action at the default noise, seeds 0 - 4: no fall."""
    env = gym.make("CRunner-v0", episode_s=10.0)
    for seed in range(5):
        env.reset(seed=seed)
        steps = run(env, [ZERO] * 200)
        assert len(steps) == 100 and steps[-1][3] and not steps[-1][2], f"seed {seed} fell"
        assert steps[-1][4]["com_x_m"] > 1.0
    env.close()


# ---- the interface -------------------------------------------------------------------------
def test_info_keys_are_the_documented_ones_and_rewards_sum():
    env = gym.make("CRunner-v0")
    _, info = env.reset(seed=0)
    assert tuple(info) == walk.INFO_KEYS
    obs, reward, _, _, info = env.step(np.array([0.3], dtype=np.float32))
    assert tuple(info) == walk.INFO_KEYS
    assert reward == sum(info[k] for k in walk.REWARD_TERMS) and info["reward_alive"] > 0.0
    section = re.search(r"\nInfo\n(.*?)\n\S", walk.__doc__, re.S).group(1)
    documented = set(re.findall(r"``(\w+)``", section))
    assert set(walk.INFO_KEYS) <= documented
    for heading in ("Description", "Action Space", "Observation Space", "Rewards", "Starting State",
                    "Episode End", "Arguments", "Version History"):
        assert f"\n{heading}\n" in walk.__doc__
    env.close()


def test_bad_actions_and_clipping():
    env = gym.make("CRunner-v0")
    with pytest.raises(ResetNeeded):
        env.step(ZERO)
    with pytest.raises(ResetNeeded, match="reset"):
        env.unwrapped.step(ZERO)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2))
    env.step(np.array([5.0]))                     # clipped to +1: the full residual
    assert env.unwrapped.walker.residual_m == pytest.approx(env.unwrapped.max_residual_m)
    env.close()


@pytest.mark.parametrize("kwargs, error, match", [
    ({"step_planner": "magic"}, ValueError, r"step_planner must be one of \('mpc', 'heuristic', 'none', 'mpc-timing'\)"),
    ({"step_planner": 3}, TypeError, "step_planner"),
    ({"target_speed_mps": "fast"}, TypeError, "target_speed_mps must be a number"),
    ({"target_speed_mps": 0.9}, ValueError, r"target_speed_mps must lie in \[0, 0.46875\] m/s"),
    ({"target_speed_mps": -0.1}, ValueError, "target_speed_mps must lie in"),
    ({"target_speed_mps": float("nan")}, ValueError, "target_speed_mps must be finite"),
    ({"control_rate_hz": 0.0}, ValueError, r"control_rate_hz must be > 0"),
    ({"control_rate_hz": 30.0}, ValueError, "control_rate_hz must be in .* whole ticks"),
    ({"control_rate_hz": 2000.0}, ValueError, "control_rate_hz must be in"),
    ({"control_rate_hz": True}, TypeError, "control_rate_hz must be a number"),
    ({"max_residual_m": -0.1}, ValueError, "max_residual_m must be > 0"),
    ({"episode_s": 0.0}, ValueError, "episode_s must be > 0"),
    ({"episode_s": "20"}, TypeError, "episode_s must be a number"),
    ({"pushes": Push(10.0, 0.1, 1.0)}, TypeError, "pushes must be a crunner_gym.pushes.RandomPushes"),
    ({"pushes": {"interval_s": 1.0}}, TypeError, "pushes must be"),
    ({"randomization": 0.1}, TypeError, "randomization must be"),
    ({"reset_noise_scale": -1e-3}, ValueError, r"reset_noise_scale must be >= 0"),
    ({"terrain": "hills"}, ValueError, "terrain must be one of"),
    ({"terrain": 1}, TypeError, "terrain must be"),
    ({"generator": 3}, TypeError, "generator must be"),
    ({"walking": "fast"}, TypeError, "walking must be"),
    ({"walking": {"fall": {"base_height_min": 0.6}}}, ConfigError, r"walking\.fall\.base_height_min"),
    ({"walking": {"fall": {"base_height_min_m": -1.0}}}, ConfigError, r"walking\.fall\.base_height_min_m"),
    ({"controller": 1}, TypeError, "controller must be"),
    ({"planner": {"horizon": 2.0}}, ConfigError, r"planner\.horizon"),
    ({"w_fall": -1.0}, ValueError, "w_fall must be >= 0"),
    ({"w_effort": "1e-6"}, TypeError, "w_effort must be a number"),
    ({"render_mode": "human"}, ValueError, "render_mode"),
    ({"width": 10.5}, TypeError, "width must be an integer"),
    ({"height": 5000}, ValueError, r"height must be in \[1, 1080\]"),
])
def test_bad_arguments_are_named_at_construction(kwargs, error, match):
    with pytest.raises(error, match=match):
        walk.CRunnerEnv(**kwargs)


def test_bad_reset_options_are_named():
    env = gym.make("CRunner-v0")
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['push'\]; allowed: \['pushes'\]"):
        env.reset(seed=0, options={"push": []})
    with pytest.raises(TypeError, match="list of crunner_gym.pushes.Push"):
        env.reset(seed=0, options={"pushes": [1.0]})
    with pytest.raises(TypeError, match="list of crunner_gym.pushes.Push"):
        env.reset(seed=0, options={"pushes": Push(1.0, 0.1, 0.0)})
    env.reset(seed=0, options={})
    env.close()


def test_configuration_arguments_reach_the_walking_system():
    env = walk.CRunnerEnv(step_planner="heuristic", target_speed_mps=0.2, walking={"fall": {"base_height_min_m": 0.6}},
                          planner={"weights": {"a0": 2.0}})
    s = env.system
    assert (s.walking.step_planner, s.walking.target_speed_mps, s.walking.fall.base_height_min_m) == ("heuristic", 0.2, 0.6)
    assert s.planner_config.weights.a0 == 2.0 and env.step_planner == "heuristic"
    env.reset(seed=0)
    assert env.step(ZERO)[0][40] == 0.2
    env.close()


# ---- vector envs and Stable-Baselines3 ---------------------------------------------------------
@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("vector", [gym.vector.SyncVectorEnv, gym.vector.AsyncVectorEnv])
def test_vector_envs_step(env_id, vector):
    kwargs = {"context": "spawn"} if vector is gym.vector.AsyncVectorEnv else {}   # no fork of this process
    envs = vector([lambda: gym.make(f"crunner_gym:{env_id}")] * 2, **kwargs)
    obs, _ = envs.reset(seed=1)
    assert not np.array_equal(obs[0], obs[1])                             # seeds 1 and 2
    for _ in range(2):
        obs, reward, term, trunc, info = envs.step(np.zeros((2, _dim(env_id)), dtype=np.float32))
    assert obs.shape == (2, walk.OBS_SIZE + 2 * (_dim(env_id) - 1)) and np.all(np.isfinite(obs)) and reward.shape == (2,)
    assert not term.any() and not trunc.any() and info["time_s"] == pytest.approx([0.2, 0.2])
    envs.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_stable_baselines3_env_checker(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id)
    sb3_check_env(env.unwrapped, warn=True)
    env.close()
