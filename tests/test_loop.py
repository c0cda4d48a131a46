"""The compiled loop (crunner_gym.fast.loop, Rollout.advance) against the Python tick it stands
for: the same states bit for bit, over the branches a walk meets (the hold, a QP fallback, a
foot reaching for the floor, the time warp of steps of different durations, a landing residual,
a changed damping, pushes), with Python running only at the events."""

import numpy as np
import pytest

from crunner_gym.envs.task import default_timing_library
from crunner_gym.fast import loop
from crunner_gym.pushes import Push
from crunner_gym.rollout import Rollout
from crunner_gym.system import WalkingSystem
from crunner_gym.terrain import Seesaw

SCENARIOS = {
    # name: WalkingSystem keywords, pushes (impulse [N s], start [s]), simulated time [s]
    "pushed back": ({}, [(-25.0, 2.35)], 5.0),
    "pushed forward, v4": ({"profile": "v4"}, [(20.0, 2.0)], 4.5),
    "mpc-timing": ({"walking": {"step_planner": "mpc-timing"}, "library": "timing", "timing": 0.06}, [(-15.0, 2.6)],
                   5.0),
    "seesaw": ({"terrain": "seesaw", "walking": {"target_speed_mps": 0.31}}, [], 6.0),
    "heuristic, residuals": ({"walking": {"step_planner": "heuristic"}, "residual": (0.03, 0.5)}, [(10.0, 2.2)], 4.0),
}


def _start(kwargs: dict, pushes: list, library) -> tuple[WalkingSystem, Rollout]:
    """The scenario's system and its rollout reset, with its residuals (landing [m], damping
    ratio; timing [s])."""
    kwargs = dict(kwargs)
    residual = kwargs.pop("residual", None)
    timing = kwargs.pop("timing", None)
    if kwargs.get("library") == "timing":
        kwargs["library"] = default_timing_library()
    else:
        kwargs["library"] = library
    if kwargs.get("terrain") == "seesaw":
        kwargs["terrain"] = Seesaw()
    system = WalkingSystem(**kwargs)
    rollout = Rollout.of(system)
    rollout.reset([Push.from_impulse(j, 0.1, t) for j, t in pushes])
    if residual is not None:
        system.walker.set_residual(residual[0])
        system.walker.set_damping_ratio(residual[1])
    if timing is not None:
        system.walker.set_timing_residual(timing)
    return system, rollout


def _state(system: WalkingSystem, rollout: Rollout) -> dict:
    sim, walker = system.sim, system.walker
    qp = walker.inner.balancer.qp
    return {"qpos": sim.data.qpos.copy(), "qvel": sim.data.qvel.copy(), "ctrl": sim.data.ctrl.copy(),
            "xfrc": sim.data.xfrc_applied.copy(), "time": sim.data.time, "held": walker.held_s,
            "effort": rollout.effort_Nm2s, "fallbacks": rollout.qp_infeasible_ticks, "fell": rollout.fell,
            "limits": sim.limit_counts.as_dict(), "per_joint": {k: v.copy() for k, v in sim.limit_counts.per_joint.items()},
            "integral": walker.inner.sea.integral.copy(), "steps": walker.pattern.step_index,
            "shift": walker.gains is not None and walker.inner.balancer.landing_shift(),
            "log": {n: [row.copy() for row in ws.log] for n, ws in qp._exact.items()},
            "fresh": {n: ws.fresh for n, ws in qp._exact.items()}, "planner": system.planner.failures}


def _same(a: dict, b: dict) -> None:
    for key in a:
        if key == "log":
            assert a[key].keys() == b[key].keys()
            for n in a[key]:
                assert len(a[key][n]) == len(b[key][n]), f"log of {n} feet"
                for x, y in zip(a[key][n], b[key][n]):
                    np.testing.assert_array_equal(x, y)
        elif key == "per_joint":
            for k in a[key]:
                np.testing.assert_array_equal(a[key][k], b[key][k], err_msg=k)
        elif isinstance(a[key], np.ndarray):
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
        else:
            assert a[key] == b[key], key


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_the_compiled_ticks_are_the_python_ticks_bit_for_bit(name, library):
    kwargs, pushes, duration_s = SCENARIOS[name]
    runs = []
    for compiled in (False, True):
        system, rollout = _start(kwargs, pushes, library)
        python_ticks = 0
        tick = system.walker.tick

        def counted():
            nonlocal python_ticks
            python_ticks += 1
            return tick()

        system.walker.tick = counted
        infos, ticks = {}, 0        # tick count -> the info of that tick (every one; the compiled calls' last)
        while system.sim.time < duration_s and not rollout.fell:
            if compiled:
                n, info = rollout.advance(10 ** 6, duration_s)
            else:
                n, info = 1, rollout.tick()
            ticks += n
            infos[ticks] = info
        runs.append((_state(system, rollout), ticks, python_ticks, infos))
    (slow, ticks, _, every), (fast, fast_ticks, python_ticks, last) = runs
    _same(slow, fast)
    assert fast_ticks == ticks
    for k, info in last.items():       # the info of each call's last tick: the Python tick's
        ref = every[k]
        assert (info.gait, info.reference.balancing, info.qp_feasible, info.touchdown, info.swing_offset_m) == \
            (ref.gait, ref.reference.balancing, ref.qp_feasible, ref.touchdown, ref.swing_offset_m), k
        for name in ("tau_m", "tau_d", "W_bal"):
            np.testing.assert_array_equal(getattr(info, name), getattr(ref, name), err_msg=name)
        for name in ("y", "dy", "ddy", "wrenches", "dtau", "ddtau"):
            np.testing.assert_array_equal(getattr(info.reference, name), getattr(ref.reference, name), err_msg=name)
    assert not fast["fell"]
    # Python runs the events' ticks and the runs of QP fallbacks (each with the feasible tick that ends it)
    assert python_ticks < 0.05 * ticks + 2 * fast["fallbacks"], f"{python_ticks} of {ticks} ticks ran in Python"
    assert len(loop.run.signatures) == 1       # one compiled specialization serves every scenario


@pytest.mark.slow
def test_every_branch_of_the_compiled_tick_is_met(library):
    """The scenarios above meet the hold, the QP's fallback, a reaching foot and the time warp
    inside the compiled ticks (and the log of non-fresh solves): counted from the kernel's
    arguments and results."""
    seen = {"held": 0, "fallback": 0, "reaching": 0, "warp": 0, "log": 0}
    run = loop.run

    def spy(*args):
        names = loop._NAMES
        a = dict(zip(names, args))
        held0 = a["state"][loop.S_HELD]
        n, why = run(*args)
        seen["held"] += a["state"][loop.S_HELD] > held0
        seen["fallback"] += why == loop.FALLBACK
        seen["reaching"] += n > 0 and not a["felt"]
        seen["warp"] += n > 0 and not np.isnan(a["rho"])
        seen["log"] += a["state"][loop.S_LOG_N] > 0
        return n, why

    loop.run = spy
    try:
        for name in ("pushed back", "mpc-timing", "seesaw"):
            kwargs, pushes, duration_s = SCENARIOS[name]
            rollout = _start(kwargs, pushes, library)[1]
            rollout.run(until_s=duration_s)
    finally:
        loop.run = run
    assert all(seen.values()), seen


def test_mjdata_header_views_follow_the_simulation(library):
    """``time`` and ``ncon`` read through the views are the bindings' values tick after tick."""
    system = WalkingSystem(library=library)
    rollout = Rollout.of(system)
    rollout.reset()
    sim = system.sim
    for _ in range(300):
        rollout.tick()
        views = sim.loop_views()
        if views is not None:
            names = dict(zip(loop.PLANT_ARGS, views))
            assert names["time_v"][0] == sim.data.time and names["ncon_v"][0] == sim.data.ncon
    assert views is not None


def test_noisy_sensing_runs_in_python(library):
    """A sim whose step or sensing is not the compiled one has no loop views: every tick in Python."""
    system = WalkingSystem(library=library, realism="realistic")
    rollout = Rollout.of(system)
    rollout.reset()
    assert system.sim.loop_views() is None
    n, info = rollout.advance(50)
    assert n == 1 and info.tau_m.shape == (6,)
    assert rollout.run(max_ticks=100) == 100


@pytest.mark.slow
def test_an_observer_with_a_start_sees_the_same_episode():
    """A failure watch promises to ignore the ticks before its ``starts_s``: the env runs those
    compiled, and the watch and the states are what a tick-by-tick episode gives them."""
    import gymnasium as gym

    from crunner_gym.failures import FailureWatch

    runs = []
    for promise in (True, False):
        env = gym.make("CRunner-v5")
        env.reset(seed=3, options={"pushes": [Push.from_impulse(-30.0, 0.1, 2.6)]})
        task = env.unwrapped.task
        watch = FailureWatch(task, 2.6)
        if promise:
            task.observers.append(watch)
        else:
            task.observers.append(lambda info: watch(info))      # no starts_s: every tick in Python
        rewards = []
        for _ in range(45):
            obs, reward, fell, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
            rewards.append(reward)
            if fell:
                break
        runs.append((obs, rewards, fell, watch.causes, env.unwrapped.data.qpos.copy()))
    (obs, rewards, fell, causes, qpos), (obs2, rewards2, fell2, causes2, qpos2) = runs
    np.testing.assert_array_equal(obs, obs2)
    np.testing.assert_array_equal(qpos, qpos2)
    assert rewards == rewards2 and fell == fell2 and causes == causes2
