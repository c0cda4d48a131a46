"""Steps of several durations: the source of a library over durations, the time-warped
eq. (14) blend, the timing-adapting planner, the v1 env.

The 2-D library here is a stand-in: the shipped entries re-timed (each library file the shipped
one with its OCP timing replaced by ``with_ssp(cfg, ssp)``: the same parameters on a time-scaled
step, a consistent but not an optimal primitive), so the tests run before the OCP sweep exists."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import crunner_gym  # noqa: F401  (registers the ids)
from crunner_gym.config import from_mapping
from crunner_gym.gait.pattern import RIGHT, PatternGenerator, time_warp
from crunner_gym.planning.mpc import FootstepMpc, StepTiming, load_planner_config
from crunner_gym.planning.planners import Touchdown, make_planner
from crunner_gym.primitives.grid import LibraryGrid, LibraryGridError, feasible_region
from crunner_gym.paths import PRIMITIVE_LIBRARY
from crunner_gym.primitives.library import PrimitiveLibrary, read_library, write_library
from crunner_gym.primitives.ocp_config import OcpConfig, with_ssp
from crunner_gym.primitives.source import PrimitiveSource
from crunner_gym.robot.params import load_robot


def retimed_library(folder, ssps):
    """The shipped library re-timed to each single support in ``ssps`` (``folder/ssp_*.npz``)."""
    meta, data = read_library(PRIMITIVE_LIBRARY)
    cfg = from_mapping(OcpConfig, meta["ocp"], "ocp")
    for ssp in ssps:
        c = dataclasses.asdict(with_ssp(cfg, ssp))
        write_library(folder / f"ssp_{ssp:.2f}.npz",
                      {**meta, "ocp": {**meta["ocp"], **{k: c[k] for k in ("timing", "spline", "grid")}}}, data)
    return folder


@pytest.fixture(scope="module")
def grid_folder(tmp_path_factory):
    return retimed_library(tmp_path_factory.mktemp("timing"), (0.45, 0.6))


def test_grid_region_and_source(grid_folder):
    grid = LibraryGrid.from_folder(grid_folder)
    region = grid.region()
    assert region.ssp_s == (0.45, 0.6) and region.nominal_ssp_s == 0.6
    assert region.dsp_ratio == pytest.approx(1 / 3) and region.duration_s(0.45) == pytest.approx(0.6)
    src = PrimitiveSource(grid)
    one_d = PrimitiveSource(PrimitiveLibrary(PRIMITIVE_LIBRARY))
    # at the nominal duration exactly the 1-D source's primitive
    assert np.array_equal(src(0.137).controls, one_d(0.137).controls)
    assert np.array_equal(src(0.137, 0.6).controls, one_d(0.137).controls)
    # in between: quantized timing (whole 1 ms ticks), parameters linear in ssp
    p = src(0.137, 0.5)                                                    # 0.501 s: T = 0.668 s
    assert p.t_ssp_s == pytest.approx(0.501) and round(p.duration_s / 1e-3) == pytest.approx(p.duration_s / 1e-3)
    x = src.interpolator.predict(0.137, 0.501)
    w = (0.501 - 0.45) / 0.15
    x_lo, x_hi = (g.predict(0.137) for g in src.interpolator.generators)
    assert np.allclose(x, (1 - w) * x_lo + w * x_hi)
    assert src(0.137, 0.5) is p                                            # cached
    assert feasible_region(one_d).ssp_s == (0.6,)
    assert feasible_region(one_d) == LibraryGrid.load(PRIMITIVE_LIBRARY).region()   # a library is a grid of one


def test_grid_rejects_libraries_that_do_not_fit(tmp_path):
    with pytest.raises(Exception, match="no ssp_"):
        LibraryGrid.from_folder(tmp_path)
    lib = PrimitiveLibrary(PRIMITIVE_LIBRARY)
    with pytest.raises(LibraryGridError, match="same single support"):
        LibraryGrid([lib, lib])


def test_time_warp_ends():
    """tau(0) = 0, tau'(0) = 1, tau''(0) = 0 (C2 with the last step), tau(t_ssp,n) = t_ssp,a."""
    for rho in (0.6, 0.75, 4 / 3, 1.8):
        assert time_warp(0.0, 0.45, rho) == pytest.approx((0.0, 1.0, 0.0))
        tau, rate, rate_dot = time_warp(0.45, 0.45, rho)
        assert tau == pytest.approx(0.45 * rho) and rate == pytest.approx(1.0) and rate_dot == pytest.approx(0.0)
        t = np.linspace(0.0, 0.45, 451)
        taus = np.array([time_warp(ti, 0.45, rho) for ti in t])
        assert np.all(taus[:, 1] > 0) and np.allclose(np.gradient(taus[:, 0], t), taus[:, 1], atol=2e-3)


def test_blend_across_durations_is_c2(grid_folder):
    """A walk 0.6 -> 0.45 -> 0.6 s single support: the reference's derivatives agree with its
    numerical ones, across the switches as well as inside the steps."""
    src = PrimitiveSource(grid_folder)
    pg = PatternGenerator(src)
    pg.start(0.0, 0.1, RIGHT, 0.0)
    pg.request(0.15, 0.45)
    plan = {1: (0.12, 0.6)}
    dt = 1e-3
    ts = np.arange(0.0, 2.2, dt)
    Y, DY, DDY = [], [], []
    for t in ts:
        if pg.advance(t):
            pg.request(*plan.get(pg.step_index, (0.1, None)))
        r = pg.sample(t)
        Y.append(r.y.copy()), DY.append(r.dy.copy()), DDY.append(r.ddy.copy())
    Y, DY, DDY = map(np.array, (Y, DY, DDY))
    assert pg.step_index == 2
    num, num2 = np.gradient(Y, dt, axis=0), np.gradient(DY, dt, axis=0)
    assert np.abs(num - DY)[1:-1].max() < 0.02 and np.abs(num2 - DDY)[1:-1].max() < 1.0
    switch = int(round(0.8 / dt))             # the first switch: no jump in y, dy, ddy beyond a tick's change
    inside = np.abs(np.diff(DDY[switch - 50:switch - 5], axis=0)).max()
    assert np.abs(DDY[switch] - DDY[switch - 1]).max() < 2 * inside + 1e-9


def test_timing_planner_keeps_the_nominal_timing_undisturbed_and_shortens_pushed_steps(grid_folder):
    robot = load_robot()
    src = PrimitiveSource(grid_folder)
    planner = make_planner("mpc-timing", load_planner_config(), robot.total_mass_kg, robot.foot, feasible_region(src))
    assert planner.candidates_ssp_s == (0.45, 0.501, 0.6)
    ref = dict(ref_com_x_m=-0.04, ref_com_vx_mps=0.15, ref_com_height_m=0.85, ref_stance_x_m=-0.14,
               ref_landed_x_m=0.0, target_speed_mps=0.175, nominal_step_m=0.14, dsp_s=0.2)
    calm = Touchdown(-0.04, 0.15, 0.85, -0.14, 0.0, **ref)
    task = planner.next_task(calm)
    assert task.ssp_s == 0.6 and task.k_m == pytest.approx(0.14, abs=1e-9)
    pushed = planner.next_task(Touchdown(0.0, 0.55, 0.85, -0.14, 0.0, **ref))
    assert pushed.k_m > 0.2 and pushed.ssp_s < 0.6
    lo, hi = planner.landing_bounds_m(0.14, 0.6, 0.1)
    k_hi = feasible_region(src).k_range(0.6)[1]                     # the library's longest step
    assert lo == pytest.approx(-0.14) and hi == pytest.approx(min(0.25, k_hi - 0.14))   # backward down to k_lo = 0
    times = []
    for v in np.linspace(0.0, 0.6, 40):
        planner.next_task(Touchdown(-0.02, v, 0.85, -0.14, 0.0, **ref))
        times.append(planner.times_s[-1])
    assert np.median(times) < 5e-3


def test_step_timing_reduces_to_the_fixed_timing():
    robot = load_robot()
    cfg = load_planner_config()
    fixed, timed = (FootstepMpc(cfg, robot.total_mass_kg, robot.foot, t) for t in (None, StepTiming(0.2, 0.6, 0.2)))
    t = np.linspace(0.0, 2.0, 201)
    assert np.array_equal(fixed.load_weights(t), timed.load_weights(t))
    other = FootstepMpc(cfg, robot.total_mass_kg, robot.foot, StepTiming(0.2, 0.45, 0.15))
    a = other.load_weights(t)
    assert np.allclose(a.sum(axis=1), 1.0) and other.n_contacts == 5
    assert a[np.searchsorted(t, 0.66), 2] > 0.0 and a[np.searchsorted(t, 0.64), 2] == 0.0   # p_2 lands at 0.65 s


def test_later_steps_at_their_own_timing_and_bounds():
    """StepTiming's later steps: the same timing given twice is the uniform plan bit for bit; a
    short next step before nominal ones moves every later touchdown; the bounds on the later
    steps hold in the plan."""
    robot = load_robot()
    cfg = load_planner_config()
    make = lambda tm: FootstepMpc(cfg, robot.total_mass_kg, robot.foot, tm, True)  # noqa: E731
    state = (-0.02, 0.5, 0.85, -0.14, 0.0, 0.175)
    same, uniform = make(StepTiming(0.2, 0.45, 0.15, 0.45, 0.15)), make(StepTiming(0.2, 0.45, 0.15))
    t = np.linspace(0.0, 2.0, 201)
    assert np.array_equal(same.load_weights(t), uniform.load_weights(t))
    assert np.array_equal(same.plan(*state).decision, uniform.plan(*state).decision)
    mixed = make(StepTiming(0.2, 0.45, 0.15, 0.6, 0.2))
    np.testing.assert_allclose(StepTiming(0.2, 0.45, 0.15, 0.6, 0.2).touchdowns_s(2.0), [0.65, 1.4, 2.2])
    a = mixed.load_weights(t)
    assert mixed.n_contacts == 4 and np.allclose(a.sum(axis=1), 1.0)
    assert a[np.searchsorted(t, 1.41), 3] > 0.0 and a[np.searchsorted(t, 1.39), 3] == 0.0   # p_3 lands at 1.4 s
    assert a[81, 1] == 0.0 < a[79, 1]                          # p_1 unloads over the next step's 0.15 s DSP
    free = mixed.plan(*state)
    bounded = mixed.plan(*state, later_step_bounds_m=(-0.1, 0.1))
    assert free.success and bounded.success and np.diff(free.footholds_m)[2:].max() > 0.1
    assert np.all(np.abs(np.diff(bounded.footholds_m)[2:]) <= 0.1 + 1e-9)
    with pytest.raises(ValueError, match="go together"):
        StepTiming(0.2, 0.45, 0.15, 0.6)


def test_timing_planner_replans_at_lift_off_and_recovers_without_a_feasible_qp(grid_folder):
    """mpc-timing asks again at lift-off; a state no QP admits (the capture point far beyond the
    toe) gives the capture-point step: the longest the candidates allow, counted as a failure;
    one only the whole foot admits is solved by the recovery QP."""
    robot = load_robot()
    region = feasible_region(PrimitiveSource(grid_folder))
    planner = make_planner("mpc-timing", load_planner_config(), robot.total_mass_kg, robot.foot, region)
    assert planner.replans_at_liftoff and not make_planner("mpc", load_planner_config(), robot.total_mass_kg,
                                                           robot.foot).replans_at_liftoff
    ref = dict(ref_com_x_m=-0.04, ref_com_vx_mps=0.15, ref_com_height_m=0.85, ref_stance_x_m=-0.14,
               ref_landed_x_m=0.0, target_speed_mps=0.175, nominal_step_m=0.14, dsp_s=0.2)
    lost = planner.next_task(Touchdown(0.05, 1.5, 0.85, -0.14, 0.0, **ref))
    assert planner.failures == 1
    assert lost == planner.capture_step(Touchdown(0.05, 1.5, 0.85, -0.14, 0.0, **ref))
    assert lost.k_m == pytest.approx(max(region.k_range(s)[1] for s in planner.candidates_ssp_s))
    back = planner.capture_step(Touchdown(-0.05, -1.5, 0.85, -0.14, 0.0, **ref))
    assert back.k_m == pytest.approx(min(region.k_range(s)[0] for s in planner.candidates_ssp_s))
    still = planner.capture_step(Touchdown(0.0, 0.0, 0.85, -0.14, 0.0, **ref))
    assert still.k_m == pytest.approx(0.0) and still.ssp_s == region.nominal_ssp_s       # xi on the foot: stay
    margin, whole = planner.mpc(0.2, 0.6), planner.mpc(0.2, 0.6, recovery=True)
    vs = np.linspace(0.3, 1.5, 25)
    ok = [(margin.plan(0.0, v, 0.85, -0.14, 0.0, 0.175).success, whole.plan(0.0, v, 0.85, -0.14, 0.0, 0.175).success)
          for v in vs]
    assert any(w and not m for m, w in ok) and all(w for m, w in ok if m)
    v = vs[[w and not m for m, w in ok].index(True)]
    before = planner.failures
    task = planner.next_task(Touchdown(0.0, v, 0.85, -0.14, 0.0, **ref))
    assert planner.failures == before and task != planner.capture_step(Touchdown(0.0, v, 0.85, -0.14, 0.0, **ref))


@pytest.mark.slow
def test_per_tick_env_walks_with_the_timing_residual(grid_folder):
    env = gym.make("CRunner-v5", residuals=("landing", "timing"), step_planner="mpc-timing", library=str(grid_folder),
                   reset_noise_scale=0.0)
    obs, _ = env.reset(seed=0)
    assert env.action_space.shape == (2,) and obs.shape == (43,) and obs[41] == pytest.approx(0.8)
    durations = set()
    for i in range(40):
        obs, _, fell, _, _ = env.step(np.array([0.0, -1.0 if i >= 20 else 0.0], dtype=np.float32))
        durations.add(round(float(obs[41]), 3))
        assert not fell
    assert durations == {0.8, 0.668}                                      # ssp 0.6 - 0.1 s: 0.501 s (whole ticks)
    env.close()
