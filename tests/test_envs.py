"""One suite over every registered env id (per-tick and footstep), after Gymnasium's own env
tests (tests/envs/test_envs.py: check_env with the passive checker, seeded determinism,
pickling), SB3's checker, vector envs and wrappers; then the per-tick env's contract: an episode
of ``episode_s`` seconds at any control rate, render_fps = 1 / dt, pushes, randomization, user
forces in ``xfrc_applied``, the ``residuals`` keyword, named errors, documented info keys.
"""

import copy
import pickle
import re
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env, data_equivalence

import crunner_gym  # noqa: F401  (registers the ids)
from crunner_gym.config import ConfigError
from crunner_gym.envs import (ALL_ENV_IDS, ENV_IDS, FOOTSTEP_ENV_IDS, CRunnerEnv, CRunnerFootstepEnv, footstep,
                              per_tick, task)
from crunner_gym.envs.randomize import Randomization
from crunner_gym.pushes import Push, RandomPushes
from crunner_gym.system import WalkingSystem
from step_results import run, same

ZERO = np.zeros(1, dtype=np.float32)
# pushes from 0.5 s on, about one a second, and a randomized robot: both inside a 5 s rollout
PERTURBED = dict(pushes=RandomPushes(interval_s=1.0, impulse_min_Ns=2.0, impulse_max_Ns=6.0, start_after_s=0.5),
                 randomization=Randomization(mass_spread=0.03, stiffness_spread=0.05, motor_inertia_spread=0.05,
                                             friction_range=(0.7, 0.9)))


def _actions(n, seed=0, dim=1):
    """A fixed, small, varying action sequence (the walker falls under large landing noise)."""
    return [np.array([0.2 * np.sin(0.7 * i + seed), 0.3 * np.cos(0.5 * i + seed), 0.5 * np.sin(0.3 * i)][:dim],
                     dtype=np.float32) for i in range(n)]


def _dim(env_id):
    return 2 if env_id in FOOTSTEP_ENV_IDS else 1


# ---- every registered id: Gymnasium's and SB3's checks, determinism, copies, vectors, wrappers ----
def test_the_registered_ids():
    assert ENV_IDS == ("CRunner-v5", "CRunnerPush-v5", "CRunnerSeesaw-v5")
    assert FOOTSTEP_ENV_IDS == ("CRunnerFootstep-v3", "CRunnerFootstepPush-v3", "CRunnerFootstepSeesaw-v3")
    assert ALL_ENV_IDS == ENV_IDS + FOOTSTEP_ENV_IDS
    for old in ("CRunner-v0", "CRunner-v1", "CRunnerStep-v1", "CRunnerStepPush-v2"):
        assert old not in gym.registry
    assert gym.spec("CRunnerFootstepPush-v3").kwargs["pushes"].impulse_max_Ns == 30.0
    assert gym.spec("CRunnerPush-v5").kwargs["pushes"] == RandomPushes()


@pytest.mark.parametrize("env_id", ALL_ENV_IDS)
def test_gymnasium_and_sb3_env_checkers(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(env_id, render_mode="rgb_array", width=96, height=64)   # the passive checker wraps it
        check_env(env.unwrapped)      # spaces, seeded resets, step determinism, data not reused, render
    # only the unbounded observation space is remarked on (as for Walker2d-v5): no other warning,
    # none that the id is out of date
    assert not [str(w.message) for w in caught if "infinity" not in str(w.message)]
    sb3_check_env(env.unwrapped, warn=True)
    obs, info = env.reset(seed=1)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and obs.dtype == np.float64 and env.action_space.shape == (_dim(env_id),)
    assert obs.shape == ((48,) if env_id in FOOTSTEP_ENV_IDS else (43,))
    assert isinstance(reward, float) and terminated is False and truncated is False
    env.close()


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ALL_ENV_IDS)
def test_same_seed_same_rollout_and_copies_go_on_alike(env_id):
    """3 s of simulated time with pushes and a randomized robot, bit for bit; another seed gives
    another episode; pickled and deep-copied envs, before a reset and mid-episode, go on exactly
    as the original."""
    actions = _actions(100, dim=_dim(env_id))            # the episode ends first
    runs = []
    for seed in (3, 3):
        env = gym.make(env_id, episode_s=3.0, **PERTURBED)
        runs.append((env.reset(seed=seed), run(env, actions)))
        pushes = env.unwrapped.pushes.pushes
        env.close()
    (reset_a, a), (reset_b, b) = runs
    assert a[-1][3] and not a[-1][2], "the perturbed walk must last the 3 s"
    assert a[-1][4]["time_s"] == pytest.approx(3.0) and len(pushes) >= 1
    assert data_equivalence(reset_a, reset_b, exact=True) and same(a, b)
    env = gym.make(env_id, episode_s=3.0, **PERTURBED)
    before = (pickle.loads(pickle.dumps(env)), copy.deepcopy(env))
    assert not np.array_equal(env.reset(seed=4)[0], reset_a[0])
    for dup in before:
        assert data_equivalence(dup.reset(seed=3), reset_a, exact=True) and same(run(dup, actions[:2]), a[:2])
    env.reset(seed=3)
    k = len(a) // 2
    run(env, actions[:k])
    mid = (pickle.loads(pickle.dumps(env)), copy.deepcopy(env))
    rest = run(env, actions[k:])
    assert same(rest, a[k:])
    for dup in mid:
        assert same(run(dup, actions[k:]), rest)
    for e in (env, *before, *mid):
        e.close()


def test_seeds_matter_without_perturbations_and_a_reset_forgets_the_last_episode():
    env = gym.make("CRunner-v5")
    first = [env.reset(seed=s)[0] for s in (0, 1)]
    assert not np.array_equal(*first)                   # the reset noise is seeded
    env.reset(seed=0)
    a = run(env, _actions(5))
    run(env, _actions(5, seed=1))
    env.reset(seed=0)                                    # same seed after another episode: the same one
    assert same(a, run(env, _actions(5)))
    env.close()
    exact = gym.make("CRunner-v5", reset_noise_scale=0.0)
    assert np.array_equal(exact.reset(seed=0)[0], exact.reset(seed=1)[0])
    exact.close()


@pytest.mark.parametrize("env_id", ALL_ENV_IDS)
def test_sync_vector_env_and_wrappers(env_id):
    envs = gym.vector.SyncVectorEnv([lambda: gym.make(env_id)] * 2)
    obs, _ = envs.reset(seed=1)
    assert not np.array_equal(obs[0], obs[1])                             # seeds 1 and 2
    obs, reward, term, trunc, info = envs.step(np.zeros((2, _dim(env_id)), dtype=np.float32))
    assert obs.shape == (2, envs.single_observation_space.shape[0]) and np.all(np.isfinite(obs))
    assert reward.shape == (2,) and not term.any() and not trunc.any() and np.all(info["time_s"] > 0.0)
    envs.close()
    env = gym.make(env_id, max_episode_steps=2)
    env = gym.wrappers.RecordEpisodeStatistics(gym.wrappers.NormalizeObservation(gym.wrappers.RescaleAction(
        gym.wrappers.FlattenObservation(env), np.float32(-2.0), np.float32(2.0))))
    env.reset(seed=0)
    *_, truncated, _ = env.step(np.zeros(_dim(env_id), dtype=np.float32))
    assert not truncated
    *_, truncated, info = env.step(np.full(_dim(env_id), 2.0, dtype=np.float32))
    assert truncated and info["episode"]["l"] == 2
    env.close()


def test_async_vector_env():
    envs = gym.vector.AsyncVectorEnv([lambda: gym.make("crunner_gym:CRunnerFootstep-v3")] * 2, context="spawn")
    obs, _ = envs.reset(seed=1)
    assert obs.shape == (2, 48) and not np.array_equal(obs[0], obs[1])
    obs, reward, term, trunc, info = envs.step(np.zeros((2, 2), dtype=np.float32))
    assert np.all(np.isfinite(obs)) and reward.shape == (2,) and not term.any() and not trunc.any()
    assert list(info["decision"]) == ["lift-off"] * 2 and np.all(info["duration_s"] > 0.55)
    envs.close()


# ---- the residuals and the observation structure ------------------------------------------------
@pytest.mark.parametrize("make", [CRunnerEnv, CRunnerFootstepEnv])
def test_observation_structure_names_every_entry_once(make):
    structure = make.observation_structure
    size = 48 if make is CRunnerFootstepEnv else 43
    index = np.zeros(size, dtype=int)
    for name, where in structure.items():
        index[where] += 1
    assert np.all(index == 1)
    for name in structure:                 # each in its env's docstring table
        doc = per_tick.__doc__ if name in task.OBSERVATION_STRUCTURE else footstep.__doc__
        assert re.search(rf"\n\s*[0-9-]+\s+{name}\s", doc), name


def test_a_damping_only_action_is_the_full_action_with_zero_landing_and_timing():
    """residuals=("damping",) with a == ("landing", "timing", "damping") with (0, 0, a), tick for tick;
    ("landing",) on the per-tick env == ("landing", "timing", "damping") with (a, 0, 0)."""
    kwargs = dict(episode_s=2.0, reset_noise_scale=1e-3, pushes={"interval_s": 0.5, "start_after_s": 0.2,
                                                                 "impulse_max_Ns": 8.0})
    one, three = (CRunnerFootstepEnv(residuals=r, **kwargs) for r in (("damping",), ("landing", "timing", "damping")))
    assert one.action_space.shape == (1,) and three.action_space.shape == (3,)
    a = [np.array([v], dtype=np.float32) for v in (0.8, -0.6, 0.4)]
    r1, r3 = one.reset(seed=2), three.reset(seed=2)
    s1, s3 = run(one, a), run(three, [np.array([0.0, 0.0, x[0]], dtype=np.float32) for x in a])
    assert data_equivalence(r1, r3, exact=True) and same(s1, s3)
    xi_0 = one.task.system.controller.balancer.com_damping_ratio           # a = 0.8 of the way from it to 1.0
    assert s1[0][0][CRunnerFootstepEnv.observation_structure["damping_ratio"]] == pytest.approx(xi_0 + 0.8 * (1 - xi_0))
    tick1, tick3 = (CRunnerEnv(residuals=r, **kwargs) for r in (("landing",), ("damping", "timing", "landing")))
    r1, r3 = tick1.reset(seed=2), tick3.reset(seed=2)
    b = _actions(6)
    assert data_equivalence(r1, r3, exact=True)
    assert same(run(tick1, b), run(tick3, [np.array([0.0, 0.0, x[0]], dtype=np.float32) for x in b]))


def test_the_per_tick_env_at_1_khz_passes_through_the_footstep_envs_states():
    """With the same keywords the footstep env's zero action is the per-tick env's at 1 kHz:
    at every decision the per-tick part of the observation is equal, bit for bit, and the
    footstep rewards are the per-tick rewards summed."""
    kwargs = dict(episode_s=2.5, pushes=RandomPushes(interval_s=1.0, impulse_min_Ns=2.0, impulse_max_Ns=6.0,
                                                     start_after_s=0.5))
    step_env = gym.make("CRunnerFootstep-v3", **kwargs)
    tick_env = CRunnerEnv(residuals=("landing", "timing"), step_planner="mpc-timing",
                          library=task.default_timing_library(), control_rate_hz=1000.0, **kwargs)
    obs_s, _ = step_env.reset(seed=2)
    obs_t, _ = tick_env.reset(seed=2)
    assert np.array_equal(obs_s[:43], obs_t)
    zero = np.zeros(2, dtype=np.float32)
    for obs, reward, terminated, truncated, info in run(step_env, [zero] * 100):
        total = 0.0
        for _ in range(round(info["duration_s"] / 1e-3)):
            obs_t, r, *_, info_t = tick_env.step(zero)
            total += r
        assert info_t["time_s"] == info["time_s"] and np.array_equal(obs[:43], obs_t)
        assert reward == pytest.approx(total, rel=1e-9, abs=1e-9)
    assert truncated and not terminated


@pytest.mark.parametrize("residuals, error, match", [
    ("landing", TypeError, "residuals must be a tuple of names"),
    (3, TypeError, "residuals must be a tuple of names"),
    ((), ValueError, "residuals must name at least one of"),
    (("landing", "landing"), ValueError, "residuals must name each residual once"),
    (("landing", "speed"), ValueError,
     r"residuals: unknown residual 'speed'; allowed: \('landing', 'timing', 'damping'\)"),
    (("landing", 1), TypeError, "residuals must be names"),
])
def test_bad_residuals_are_named(residuals, error, match):
    with pytest.raises(error, match=match):
        CRunnerEnv(residuals=residuals)


def test_the_action_is_the_residuals_in_the_order_given():
    env = CRunnerEnv(residuals=("damping", "landing"), max_residual_m=0.05)
    assert env.action_space.shape == (2,) and env.residuals == ("damping", "landing")
    env.reset(seed=0)
    env.step(np.array([-1.0, 0.5], dtype=np.float32))
    assert env.walker.damping_ratio == pytest.approx(0.1) and env.walker.residual_m == pytest.approx(0.025)
    assert env.walker.timing_residual_s == 0.0
    assert [env.damping_ratio(a) for a in (-1.0, -0.5, 0.0, 0.5, 1.0)] == pytest.approx([0.1, 0.4, 0.7, 0.85, 1.0])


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
    env = gym.make("CRunnerPush-v5", control_rate_hz=100.0, reset_noise_scale=0.0)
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
    calm = gym.make("CRunner-v5", control_rate_hz=100.0, reset_noise_scale=0.0)
    calm.reset(seed=seed)
    assert not np.array_equal(run(calm, [ZERO] * len(steps))[-1][0], steps[-1][0])
    env.close()
    calm.close()


def test_a_users_force_on_the_trunk_acts_and_stays():
    """A force written into data.xfrc_applied acts; pushes add and take back only their own."""
    def walk(force_N):
        env = gym.make("CRunner-v5")
        env.reset(seed=0, options={"pushes": [Push(150.0, 0.1, start_s=0.1)]})
        u = env.unwrapped
        u.data.xfrc_applied[u.sim.trunk_body, 0] = force_N
        steps = run(env, [ZERO] * 4)
        assert u.data.xfrc_applied[u.sim.trunk_body, 0] == force_N       # still there after the push
        env.close()
        return steps[-1][4]["com_x_m"]
    assert walk(40.0) > walk(0.0) + 1e-3


def test_scheduled_push_moves_the_robot_and_renders_headless(tmp_path):
    env = gym.make("CRunner-v5", render_mode="rgb_array", width=320, height=200)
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


def test_rgb_array_list_through_gymnasiums_render_collection():
    env = gym.make("CRunner-v5", render_mode="rgb_array_list", control_rate_hz=25.0, width=32, height=24)
    env.reset(seed=0)
    for _ in range(2):
        env.step(ZERO)
    frames = env.render()
    assert len(frames) == 3 and frames[0].shape == (24, 32, 3) and env.metadata["render_fps"] == 25
    env.close()


def test_randomized_resets_build_other_robots():
    env = gym.make("CRunner-v5", randomization=Randomization(mass_spread=0.1))
    masses = []
    for seed in (0, 1, 0):
        env.reset(seed=seed)
        masses.append(env.unwrapped.model.body_mass.copy())
    assert not np.array_equal(masses[0], masses[1]) and np.array_equal(masses[0], masses[2])
    env.close()


@pytest.mark.slow
def test_default_reset_noise_still_walks():
    """10 s of the zero action at the default noise, seeds 0 - 4: no fall."""
    env = gym.make("CRunner-v5", episode_s=10.0)
    for seed in range(5):
        env.reset(seed=seed)
        steps = run(env, [ZERO] * 200)
        assert len(steps) == 100 and steps[-1][3] and not steps[-1][2], f"seed {seed} fell"
        assert steps[-1][4]["com_x_m"] > 1.0
    env.close()


# ---- the interface -------------------------------------------------------------------------
def test_info_keys_are_the_documented_ones_and_rewards_sum():
    env = gym.make("CRunner-v5")
    _, info = env.reset(seed=0)
    assert tuple(info) == task.INFO_KEYS
    obs, reward, _, _, info = env.step(np.array([0.3], dtype=np.float32))
    assert tuple(info) == task.INFO_KEYS
    assert reward == sum(info[k] for k in task.REWARD_TERMS) and info["reward_alive"] > 0.0
    env.close()


@pytest.mark.parametrize("module", [per_tick, footstep])
def test_docstring_has_gymnasiums_sections_and_documents_every_info_key(module):
    for heading in ("Description", "Action Space", "Observation Space", "Rewards", "Starting State",
                    "Episode End", "Info", "Arguments", "Version History"):
        assert f"\n{heading}\n" in module.__doc__
    section = re.search(r"\nInfo\n(.*?)\n\S", module.__doc__, re.S).group(1)
    keys = task.INFO_KEYS if module is per_tick else set(footstep.INFO_KEYS) - set(task.INFO_KEYS)
    assert set(keys) <= set(re.findall(r"``(\w+)``", section))


def test_bad_actions_and_clipping():
    env = gym.make("CRunner-v5")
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
    ({"step_planner": "magic"}, ConfigError, "walking.step_planner"),
    ({"step_planner": 3}, ConfigError, "walking.step_planner"),
    ({"target_speed_mps": "fast"}, ConfigError, "walking.target_speed_mps: expected a number"),
    ({"target_speed_mps": 0.9}, ValueError, r"target_speed_mps must lie in \[0, 0.46875\] m/s"),
    ({"target_speed_mps": -0.1}, ValueError, "target_speed_mps must lie in"),
    ({"target_speed_mps": float("nan")}, ConfigError, "walking.target_speed_mps: must be finite"),
    ({"control_rate_hz": 0.0}, ValueError, r"control_rate_hz must be > 0"),
    ({"control_rate_hz": 30.0}, ValueError, "control_rate_hz must be in .* whole ticks"),
    ({"control_rate_hz": 2000.0}, ValueError, "control_rate_hz must be in"),
    ({"control_rate_hz": True}, TypeError, "control_rate_hz must be a number"),
    ({"max_residual_m": -0.1}, ValueError, "max_residual_m must be > 0"),
    ({"episode_s": 0.0}, ValueError, "episode_s must be > 0"),
    ({"episode_s": "20"}, TypeError, "episode_s must be a number"),
    ({"pushes": Push(10.0, 0.1, 1.0)}, TypeError, "pushes must be a crunner_gym.pushes.RandomPushes"),
    ({"pushes": {"interval": 1.0}}, ValueError, r"pushes: unknown field\(s\) \['interval'\]"),
    ({"pushes": {"interval_s": "1"}}, TypeError, "pushes.interval_s must be a number"),
    ({"pushes": {"impulse_min_Ns": 30.0}}, ValueError, "pushes: random pushes need 0 <= impulse_min_Ns"),
    ({"max_timing_residual_s": 0.0}, ValueError, "max_timing_residual_s must be > 0"),
    ({"residuals": ("damping",), "damping_range": (0.8, 1.0)}, ValueError,
     r"damping_range must satisfy 0 < xi_lo <= 0.7"),
    ({"residuals": ("damping",), "damping_range": (0.0, 1.0)}, ValueError, "damping_range must satisfy"),
    ({"damping_range": 0.5}, TypeError, "damping_range must be two numbers"),
    ({"residual_gate_mps": 0.0}, ValueError, r"residual_gate_mps must be > 0 m/s"),
    ({"residual_gate_mps": "0.2"}, TypeError, "residual_gate_mps must be a number"),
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
        CRunnerEnv(**kwargs)


def test_bad_reset_options_are_named():
    env = gym.make("CRunner-v5")
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['push'\]; allowed: \['pushes'\]"):
        env.reset(seed=0, options={"push": []})
    with pytest.raises(TypeError, match="list of crunner_gym.pushes.Push"):
        env.reset(seed=0, options={"pushes": [1.0]})
    with pytest.raises(TypeError, match="list of crunner_gym.pushes.Push"):
        env.reset(seed=0, options={"pushes": Push(1.0, 0.1, 0.0)})
    env.reset(seed=0, options={})
    env.close()


def test_configuration_arguments_reach_the_walking_system():
    env = CRunnerEnv(step_planner="heuristic", target_speed_mps=0.2, walking={"fall": {"base_height_min_m": 0.6}},
                          planner={"weights": {"a0": 2.0}})
    s = env.system
    assert (s.walking.step_planner, s.walking.target_speed_mps, s.walking.fall.base_height_min_m) == ("heuristic", 0.2, 0.6)
    assert s.planner_config.weights.a0 == 2.0 and env.step_planner == "heuristic"
    env.reset(seed=0)
    assert env.step(ZERO)[0][40] == 0.2
    env.close()


def test_pushes_as_a_mapping_and_the_speed_range_in_the_walking_system():
    env = gym.make("CRunnerPush-v5", pushes={"impulse_max_Ns": 12.0, "max_pushes": 1})
    assert env.unwrapped.task.random_pushes == RandomPushes(impulse_max_Ns=12.0, max_pushes=1)
    env.close()
    for v in (3.0, -0.2):
        with pytest.raises(ValueError, match=r"target_speed_mps must lie in \[0, 0.46875\] m/s"):
            WalkingSystem(walking={"target_speed_mps": v})
    system = WalkingSystem()
    assert system.speed_range_mps == pytest.approx((0.0, 0.46875))
    old = system.walker
    assert system.new_walker() is system.walker and system.walker is not old


# ---- the first release's rollouts ------------------------------------------------------------------
FIRST_RELEASE = {   # name: (env, keywords); stored from CRunner-v0, CRunner-v1, CRunnerStep-v2 (git 440a45b)
    "landing": (CRunnerEnv, {"residuals": ("landing",)}),
    "landing_timing": (CRunnerEnv, {"residuals": ("landing", "timing"), "step_planner": "mpc-timing",
                                    "library": task.default_timing_library()}),
    "footstep_all": (CRunnerFootstepEnv, {"residuals": ("landing", "timing", "damping")}),
    "footstep_damping": (CRunnerFootstepEnv, {"residuals": ("damping",)}),
}
for _make, _kwargs in FIRST_RELEASE.values():
    _kwargs["profile"] = "paper"        # the first releases' inner loop


@pytest.mark.parametrize("name", FIRST_RELEASE)
def test_the_first_releases_rollouts_bit_for_bit(name):
    """tests/data/first_release_rollouts.npz: 2 s with three random pushes (seed 2) and uniform
    random actions in [-0.5, 0.5] (stored) of CRunner-v0 (here residuals ("landing",), its 41
    entries), CRunner-v1 (("landing", "timing") with mpc-timing on the 2-D library), CRunnerStep-v2
    (all three residuals) and CRunnerStep-v2 acting (0, 0, a) (here ("damping",) acting a)."""
    stored = np.load(Path(__file__).parent / "data" / "first_release_rollouts.npz")
    make, kwargs = FIRST_RELEASE[name]
    env = make(episode_s=2.0, pushes={"interval_s": 0.6, "impulse_min_Ns": 5.0, "impulse_max_Ns": 12.0,
                                      "start_after_s": 0.3}, **kwargs)
    obs, _ = env.reset(seed=2)
    assert len(env.pushes.pushes) == 3
    steps = run(env, stored[f"{name}_actions"])
    observations = np.array([obs] + [s[0] for s in steps])
    expected = stored[f"{name}_obs"]
    assert steps[-1][3] and np.array_equal(observations[:, :expected.shape[1]], expected)
    assert np.array_equal([s[1] for s in steps], stored[f"{name}_rewards"])
