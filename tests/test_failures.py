"""The failure detectors: each fires on its synthetic case, none on the undisturbed walk; a
pushed fall gets a first cause; the logistic success curve on outcomes with known answers."""

import math

import gymnasium as gym
import numpy as np
import pytest

import crunner_gym.envs  # noqa: F401
from crunner_gym import failures as F
from crunner_gym.benchmark import PLANNER_CONTROLLERS, PushProtocol, trial_env
from crunner_gym.failures import CAUSES, FailureDetector, FailureWatch, TickSignals
from crunner_gym.pushes import Push
from crunner_gym.success_curve import fit_success

DT = 1e-3


def calm(t_s: float, **change) -> TickSignals:
    """An undisturbed tick of a 0.8 s step (0.6 s single support), right foot standing."""
    t_in = t_s % 0.8
    s = TickSignals(time_s=t_s, step_index=int(t_s // 0.8), stance=0, t_in_step_s=t_in, t_ssp_s=0.6,
                    contact=(True, t_in < 0.01 or t_in >= 0.6), sole_pitch_rad=0.0, sole_pitch_rate_rad_s=0.0,
                    sole_speed_mps=0.0, cop_edge_m=None, base_pitch_rad=0.1, limit_ticks=0, qp_feasible=True,
                    landing_shift_m=0.0, landing_bounds_m=(-0.1, 0.1), planner_failures=0, fell=False)
    return s._replace(**change)


def detect(change, start_s=0.0, t0=0.0, t1=1.6):
    """A detector fed 0 - 1.6 s of calm ticks, ``change(t) -> dict`` applied where it gives one."""
    d = FailureDetector(start_s)
    for n in range(int(round(t1 / DT))):
        t = n * DT
        d.update(calm(t, **(change(t) if t0 <= t else {})))
    return d


CASES = {   # cause -> the change of the calm ticks that provokes it
    "stance_tip": lambda t: {"cop_edge_m": 0.001} if 0.3 <= t < 0.31 else {},
    "stance_lift": lambda t: {"contact": (False, False)} if 0.3 <= t < 0.4 else {},
    "stance_slip": lambda t: {"sole_speed_mps": 0.2} if 0.3 <= t < 0.34 else {},
    "trunk_pitch": lambda t: {"base_pitch_rad": 0.5} if t >= 0.3 else {},
    "scuff": lambda t: {"contact": (True, True)} if 0.2 <= t < 0.21 else {},
    "early_touchdown": lambda t: {"contact": (True, True)} if 0.4 <= t < 0.6 else {},
    "late_touchdown": lambda t: {"contact": (True, False)} if 0.6 <= t < 0.8 else {},
    "drive_limit": lambda t: {"limit_ticks": 1} if t >= 0.3 else {},
    "qp_infeasible": lambda t: {"qp_feasible": False} if 0.3 <= t < 0.45 else {},
    "landing_out_of_reach": lambda t: {"landing_shift_m": 0.1} if 0.3 <= t < 0.31 else {},
    "planner_failure": lambda t: {"planner_failures": 1} if t >= 0.3 else {},
    "fall": lambda t: {"fell": True} if t >= 0.3 else {},
}


def test_every_cause_has_a_case_and_the_calm_walk_none():
    assert set(CASES) == set(CAUSES)
    d = detect(lambda t: {})
    assert d.causes == {} and d.first_cause is None


@pytest.mark.parametrize("cause", CAUSES)
def test_each_detector_fires_once_at_its_onset(cause):
    d = detect(CASES[cause])
    assert list(d.causes) == [cause]
    onset = {"late_touchdown": 0.6 + F.LATE_S, "early_touchdown": 0.4, "scuff": 0.2}.get(cause, 0.3)
    assert d.causes[cause] == pytest.approx(onset, abs=2e-3)


def test_short_excursions_stay_silent():
    """Below the thresholds' durations (what the undisturbed walk shows): no cause."""
    for change in (lambda t: {"contact": (False, False)} if 0.3 <= t < 0.3 + F.LIFT_S - 0.01 else {},
                   lambda t: {"sole_speed_mps": 0.2} if 0.3 <= t < 0.3 + F.SLIP_S - 0.01 else {},
                   lambda t: {"qp_feasible": False} if 0.3 <= t < 0.3 + (F.QP_INFEASIBLE_TICKS - 10) * DT else {},
                   lambda t: {"contact": (True, True)} if 0.55 <= t < 0.6 else {},        # 50 ms early
                   lambda t: {"contact": (True, False)} if 0.6 <= t < 0.66 else {},        # 60 ms late
                   lambda t: {"landing_shift_m": 0.0, "landing_bounds_m": (0.0, 0.1)}):    # pinned at a zero bound
        assert detect(change).causes == {}


def test_the_first_cause_is_the_earliest_and_times_count_from_the_start():
    d = FailureDetector(start_s=0.2)
    for n in range(1000):
        t = n * DT
        d.update(calm(t, base_pitch_rad=0.5 if t >= 0.5 else 0.1, limit_ticks=int(t >= 0.4), fell=t >= 0.7))
    assert d.causes == {"drive_limit": pytest.approx(0.2), "trunk_pitch": pytest.approx(0.3),
                        "fall": pytest.approx(0.5)}
    assert d.first_cause == "drive_limit" and d.fell
    before = FailureDetector(start_s=0.5)      # a cause before the start is not one
    for n in range(450):
        before.update(calm(n * DT, limit_ticks=int(n >= 300)))
    assert before.causes == {}


def walk(planner: str, impulse_Ns: float = 0.0, seconds: float = 6.0):
    """A per-tick env walk as push-eval's trials (the trial's env), watched; (watch, final qpos)."""
    env_id, kwargs = trial_env(planner, PushProtocol())
    env = gym.make(env_id, **kwargs)
    t_push = 4.2
    env.reset(seed=0, options={"pushes": [Push.from_impulse(impulse_Ns, 0.1, t_push)] if impulse_Ns else []})
    task = env.unwrapped.task
    watch = FailureWatch(task, t_push if impulse_Ns else 0.0)
    task.observers.append(watch)
    while task.sim.time < seconds and not task.rollout.fell:
        task.tick()
    return watch, task.sim.data.qpos.copy()


@pytest.mark.parametrize("planner", PLANNER_CONTROLLERS)
def test_the_undisturbed_walk_shows_no_cause(planner):
    watch, _ = walk(planner, 0.0, 5.0)
    assert watch.causes == {} and watch.first_cause is None


@pytest.mark.slow
def test_a_pushed_fall_has_a_first_cause_and_the_watch_changes_nothing():
    watch, qpos = walk("none", 30.0, 7.0)
    assert watch.fell and watch.first_cause in CAUSES and watch.first_cause != "fall"
    assert all(0.0 <= t <= watch.causes["fall"] for t in watch.causes.values())
    env_id, kwargs = trial_env("none", PushProtocol())
    env = gym.make(env_id, **kwargs)

    env.reset(seed=0, options={"pushes": [Push.from_impulse(30.0, 0.1, 4.2)]})
    task = env.unwrapped.task
    while task.sim.time < 7.0 and not task.rollout.fell:
        task.tick()
    np.testing.assert_array_equal(task.sim.data.qpos, qpos)      # the same fall without the watch


def grouped(a: float, b: float, magnitudes, n: int):
    """n trials per magnitude, round(n p) of them recovered: the MLE is (a, b) up to rounding."""
    m, y = [], []
    for x in magnitudes:
        k = round(n / (1.0 + math.exp(-(a + b * x))))
        m += [x] * n
        y += [True] * k + [False] * (n - k)
    return m, y


def test_the_logistic_fit_finds_known_impulses():
    m, y = grouped(4.0, -0.2, np.arange(0.0, 41.0, 5.0), 2000)
    fit = fit_success(m, y, resamples=30)
    assert fit["status"] == "fit" and fit["trials"] == len(m)
    assert fit["impulse_50_Ns"] == pytest.approx(20.0, abs=0.1)
    assert fit["impulse_90_Ns"] == pytest.approx((math.log(9.0) - 4.0) / -0.2, abs=0.1)
    lo, hi = fit["ci_90_Ns"]
    assert lo < fit["impulse_90_Ns"] < hi and hi - lo < 1.0
    assert fit_success(m, y, resamples=30) == fit                       # seeded
    few = fit_success(*grouped(4.0, -0.2, np.arange(0.0, 41.0, 5.0), 4), resamples=50)
    assert few["status"] == "fit" and few["ci_90_Ns"][1] - few["ci_90_Ns"][0] > hi - lo   # fewer trials: wider


def test_degenerate_outcomes_say_so():
    assert fit_success([0, 10], [True, True])["status"] == "all_recovered"
    assert fit_success([0, 10], [False, False])["status"] == "none_recovered"
    assert fit_success([], [])["status"] == "no_trials"
    step = fit_success([0, 10, 20, 30], [True, True, False, False])
    assert step["status"] == "separated" and step["impulse_50_Ns"] == step["impulse_90_Ns"] == 15.0
    assert step["ci_90_Ns"][0] <= 15.0 <= step["ci_90_Ns"][1]
    for fit in (fit_success([0, 10], [True, True]), step):
        assert all(v is None or not (isinstance(v, float) and math.isnan(v)) for v in fit.values())
    with pytest.raises(ValueError, match="magnitudes_Ns"):
        fit_success([-1.0], [True])
