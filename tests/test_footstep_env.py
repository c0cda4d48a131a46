"""The footstep env (:mod:`crunner_gym.envs.footstep`), beyond the suite over every id in
test_envs.py: the decision points (one per step walked, one more after a push in single support,
none for a push that ends in double support), the damping residual reaching the balancer's gains,
named errors, frames at a fixed simulated rate (``rgb_array_list``) and ``RecordVideo``."""


import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded

import crunner_gym  # noqa: F401  (registers the ids)
from crunner_gym.envs import CRunnerFootstepEnv, footstep
from crunner_gym.pushes import Push, RandomPushes
from step_results import run, same

ZERO = np.zeros(2, dtype=np.float32)
def _actions(n, seed=0):
    """A fixed, small, varying action sequence."""
    return [np.array([0.3 * np.sin(0.7 * i + seed), 0.5 * np.cos(0.5 * i + seed)], dtype=np.float32)
            for i in range(n)]


def _episode(episode_s, pushes=(), seed=0, **kwargs):
    """A zero-action episode of CRunnerFootstep-v3 (exact start): (env, reset result, steps)."""
    env = gym.make("CRunnerFootstep-v3", episode_s=episode_s, reset_noise_scale=0.0, **kwargs)
    reset = env.reset(seed=seed, options={"pushes": list(pushes)})
    return env, reset, run(env, [ZERO] * 1000)


def test_info_keys_and_rewards_per_decision():
    env = gym.make("CRunnerFootstep-v3")
    _, info = env.reset(seed=0)
    assert tuple(info) == footstep.INFO_KEYS and info["duration_s"] == 0.0 and info["decision"] == "lift-off"
    _, reward, _, _, info = env.step(np.array([0.2, -0.3], dtype=np.float32))
    assert tuple(info) == footstep.INFO_KEYS
    assert reward == pytest.approx(sum(info[k] for k in ("reward_progress", "reward_alive", "reward_effort",
                                                         "reward_fall")), abs=1e-12)
    assert info["reward_alive"] == pytest.approx(info["duration_s"])            # w_alive 1 per s
    assert info["time_s"] == pytest.approx(info["duration_s"])
    env.close()


def test_wrong_inputs_are_named():
    env = gym.make("CRunnerFootstep-v3")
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
        gym.make("CRunnerFootstep-v3", control_rate_hz=10.0)
    with pytest.raises(ValueError, match="render_fps must be in .* whole ticks"):
        CRunnerFootstepEnv(render_fps=30.0)
    with pytest.raises(ValueError, match="render_mode must be one of"):
        CRunnerFootstepEnv(render_mode="human")
    with pytest.raises(ValueError, match="max_timing_residual_s must be > 0"):
        CRunnerFootstepEnv(max_timing_residual_s=0.0)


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


def test_sb3_subprocess_env():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = make_vec_env("crunner_gym:CRunnerFootstepPush-v3", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv,
                        vec_env_kwargs={"start_method": "spawn"})
    venv.reset()
    obs, reward, done, infos = venv.step(np.zeros((2, 2), dtype=np.float32))
    assert obs.shape == (2, footstep.OBS_SIZE) and not done.any() and infos[0]["decision"] == "lift-off"
    venv.close()


# ---- the walker at a decision ------------------------------------------------------------
def test_a_touchdown_with_the_com_below_the_landed_sole_keeps_the_nominal_step():
    """A tumbling robot (seen once in training: the landed sole 0.65 m above the CoM, before the
    fall criterion) is no state for the MPC (its com_z_m > 0 check): the walker keeps the nominal
    step and counts a planner failure instead of raising."""
    env = gym.make("CRunnerFootstep-v3")
    env.reset(seed=0)
    walker, t = env.unwrapped.walker, env.unwrapped.sim.time
    landed = np.array([0.0, env.unwrapped.sim.com()[1] + 0.65])
    walker.plan(walker.pattern.sample(t), walker.pattern.gait(t), 0.2, landed)
    assert walker.planner.failures == 1 and walker.pattern.next_k == walker.nominal_next(walker.pattern.current_k)
    assert walker.pattern.next_ssp_s is None
    env.close()


# ---- the damping residual ----------------------------------------------------------------------
DAMPED = ("landing", "timing", "damping")


def test_a_zero_damping_is_the_undamped_system_and_the_damping_reaches_the_gains():
    """The zero damping part gives the states of residuals ("landing", "timing") bit for bit; a
    decision's damping ratio (piecewise linear over damping_range) is in the observation, in the
    walker and in the balancer's D_CoM, K_CoM unchanged, and a later zero gives back the
    configured gains."""
    kwargs = dict(episode_s=3.0, pushes=RandomPushes(interval_s=1.0, impulse_min_Ns=2.0, impulse_max_Ns=6.0,
                                                     start_after_s=0.5))
    env1, env2 = gym.make("CRunnerFootstepPush-v3", **kwargs), gym.make("CRunnerFootstepPush-v3", residuals=DAMPED,
                                                                          **kwargs)
    r1, r2 = env1.reset(seed=5), env2.reset(seed=5)
    at = CRunnerFootstepEnv.observation_structure["damping_ratio"]
    xi_0 = env1.unwrapped.task.system.controller.balancer.com_damping_ratio     # configured
    assert np.array_equal(r1[0], r2[0]) and r2[0][at] == xi_0
    a1 = _actions(20)
    s1, s2 = run(env1, a1), run(env2, [np.append(a, 0.0).astype(np.float32) for a in a1])
    assert s1[-1][3] and same(s1, s2)
    u = env2.unwrapped
    env2.reset(seed=5)
    walker = u.walker
    obs, *_ = env2.step(np.array([0.0, 0.0, 1.0], dtype=np.float32))
    assert obs[at] == 1.0 and walker.damping_ratio == 1.0
    obs, *_ = env2.step(np.array([0.0, 0.0, 0.0], dtype=np.float32))
    assert obs[at] == xi_0
    configured = walker.gains
    walker.set_damping_ratio(3 * xi_0)
    assert np.array_equal(walker.gains.K_com, configured.K_com)          # the same posture's stiffness
    assert np.allclose(walker.gains.D_com, 3.0 * configured.D_com)       # D linear in xi (eq. (29))
    walker.set_damping_ratio(xi_0)                                        # back: the contact state's own gains
    assert np.array_equal(walker.gains.D_com, configured.D_com) and np.array_equal(walker.gains.K_com, configured.K_com)
    for env in (env1, env2):
        env.close()


def test_wrong_damping_inputs_are_named():
    with pytest.raises(ValueError, match=r"damping_range must satisfy 0 < xi_lo <= 0.7"):
        gym.make("CRunnerFootstep-v3", residuals=DAMPED, damping_range=(0.8, 1.0))
    env = gym.make("CRunnerFootstep-v3", residuals=DAMPED)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(3,\)"):
        env.step(ZERO)
    env.unwrapped.step(np.array([0.0, 0.0, 7.0]))                       # clipped: xi_hi
    assert env.unwrapped.walker.damping_ratio == 1.0
    env.close()


# ---- frames at a fixed simulated rate ---------------------------------------------------------
def test_rgb_array_list_frames_are_true_to_simulated_time(tmp_path):
    env = gym.make("CRunnerFootstep-v3", render_mode="rgb_array_list", render_fps=50, width=64, height=48,
                   episode_s=1.5)
    assert env.metadata["render_fps"] == 50 and type(env.unwrapped).metadata["render_fps"] == 25
    env.reset(seed=0)
    assert len(env.render()) == 1                                      # the reset's frame
    *_, info = env.step(np.zeros(2, dtype=np.float32))
    frames = env.render()
    assert len(frames) == int(round(info["time_s"] * 1000)) // 20 and env.render() == []
    assert frames[0].shape == (48, 64, 3) and frames[0].dtype == np.uint8
    assert not np.array_equal(frames[0], frames[-1])
    *_, truncated, info = env.step(np.zeros(2, dtype=np.float32))
    assert truncated and len(env.render()) == 75 - len(frames)          # 1.5 s at 50 Hz in all
    env.close()
    single = gym.make("CRunnerFootstep-v3", render_mode="rgb_array", width=64, height=48)
    single.reset(seed=0)
    assert single.render().shape == (48, 64, 3)
    single.close()


def test_record_video_writes_an_mp4(tmp_path):
    pytest.importorskip("moviepy")
    env = gym.make("CRunnerFootstep-v3", render_mode="rgb_array_list", width=64, height=48, episode_s=1.0)
    env = gym.wrappers.RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda e: True)
    env.reset(seed=0)
    truncated = False
    while not truncated:
        *_, truncated, _ = env.step(np.zeros(2, dtype=np.float32))
    env.close()
    assert [p.suffix for p in (tmp_path / "videos").iterdir()] == [".mp4"]


def test_crunner_video_of_a_footstep_env_is_true_to_simulated_time(capsys, tmp_path):
    import json

    from crunner_gym.cli import main

    out = tmp_path / "step.mp4"
    assert main(["video", "--json", "--env", "CRunnerFootstep-v3", "--residuals", "damping", "--seconds", "1.2",
                 "--width", "96", "--height", "64", "--out", str(out)]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["frames"] == 30 and res["fps"] == 25 and res["steps"] == 2 and not res["fell"]
    assert out.stat().st_size > 1000
    assert main(["video", "--env", "CRunnerStep-v1", "--out", str(out)]) == 2
    assert "--env must be one of" in capsys.readouterr().err


def test_the_residual_gate_leaves_walking_to_the_model_based_system_until_a_push_opens_it():
    """With ``residual_gate_mps`` the action is scaled by clip(|v_err| / v_gate - 1, 0, 1) at each
    decision: full actions while the robot walks near its speed give the zero action's steps bit
    for bit; a push opens the gate in proportion to the velocity error, and the walk departs."""
    residuals, gate_mps = ("landing", "timing", "damping"), 0.25
    push = [Push.from_impulse(30.0, 0.1, 3.4)]
    kwargs = dict(residuals=residuals, episode_s=6.0, reset_noise_scale=0.0)
    zero, gated = (gym.make("CRunnerFootstep-v3", **kwargs, **extra) for extra in ({}, {"residual_gate_mps": gate_mps}))
    assert gated.unwrapped.residual_gate_mps == gate_mps and zero.unwrapped.task.residual_gate() == 1.0
    zero.reset(seed=0, options={"pushes": push})
    _, info = gated.reset(seed=0, options={"pushes": push})
    full = np.ones(3, dtype=np.float32)
    gates, departed = [], False
    while True:
        v_err = info["com_velocity_mps"] - gated.unwrapped.target_speed_mps
        a = zero.step(np.zeros(3, dtype=np.float32))
        b = gated.step(full)
        info = b[4]
        gates.append(gated.unwrapped.task.gate)
        assert gates[-1] == min(max(abs(v_err) / gate_mps - 1.0, 0.0), 1.0)
        if gates[-1] == 0.0 and not departed:
            assert same([a], [b])
        departed = departed or gates[-1] > 0.0
        if b[2] or b[3]:
            break
    opened = [i for i, g in enumerate(gates) if g > 0.0]
    assert opened and b[4]["time_s"] > 3.5 and max(gates) > 0.5     # the push's decision and after it
    assert gates[:opened[0]] == [0.0] * opened[0] and opened[0] >= 4     # closed over the walk before it
    for env in (zero, gated):
        env.close()
