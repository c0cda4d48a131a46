"""The N-step capturability bound (Koolen et al. 2012) and push-eval's report of it."""

import json
import math

import pytest

from crunner_gym.cli import main
from crunner_gym.planning.capturability import (capture_bound, capture_offset_m, region_capture_bound,
                                                region_capture_offset_m)
from crunner_gym.robot.params import GRAVITY_M_S2


def test_capture_offsets_grow_to_the_fixed_point():
    omega, l_max, dt, r = 3.4, 0.4, 0.6, 0.1
    d = [capture_offset_m(n, omega, l_max, dt, r) for n in range(6)]
    assert d[0] == r                                                        # 0-step: the foot itself
    assert d[1] == pytest.approx(r + l_max * math.exp(-omega * dt))         # one step of l_max after dt
    assert all(b > a for a, b in zip(d, d[1:]))
    assert capture_offset_m(math.inf, omega, l_max, dt, r) == pytest.approx(r + l_max / math.expm1(omega * dt))
    assert d[-1] < capture_offset_m(math.inf, omega, l_max, dt, r)
    with pytest.raises(ValueError, match="capturability"):
        capture_offset_m(1, omega, l_max, 0.0, r)


def test_capture_bound_as_impulse():
    m, z = 67.0, 0.85
    omega = math.sqrt(GRAVITY_M_S2 / z)
    b = capture_bound(math.inf, m, z, 0.4, 0.3, 0.6, (-0.06, 0.18), speed_mps=0.0)
    assert b.impulse_forward_Ns == pytest.approx(m * omega * capture_offset_m(math.inf, omega, 0.4, 0.6, 0.18))
    assert b.impulse_backward_Ns == pytest.approx(m * omega * capture_offset_m(math.inf, omega, 0.3, 0.6, 0.06))
    walking = capture_bound(math.inf, m, z, 0.4, 0.3, 0.6, (-0.06, 0.18), speed_mps=0.2)
    # walking forward leaves less room forward and more backward, by m v each
    assert walking.impulse_forward_Ns == pytest.approx(b.impulse_forward_Ns - m * 0.2)
    assert walking.impulse_backward_Ns == pytest.approx(b.impulse_backward_Ns + m * 0.2)
    faster = capture_bound(math.inf, m, z, 0.4, 0.3, 0.4, (-0.06, 0.18))
    assert faster.impulse_forward_Ns > b.impulse_forward_Ns                # shorter steps: more capturable
    with pytest.raises(ValueError, match="cop_range_m"):
        capture_bound(1, m, z, 0.4, 0.3, 0.6, (0.06, 0.18))


def test_the_region_bound_couples_step_length_and_time():
    """Over a region each step picks its duration: one pair is the plain bound, several give at
    least each one's bound (N steps: the best sequence, which may mix them; the limit: the best
    single duration's fixed point), and a region of short-short / long-slow steps stays below
    the plain bound of its longest step at its shortest time."""
    omega, r = 3.5, 0.18
    pairs = [(0.15, 0.6), (0.35, 0.8), (0.40, 0.93)]
    for n in (0, 1, 2, 5, math.inf):
        assert region_capture_offset_m(n, omega, pairs[:1], r) == pytest.approx(capture_offset_m(n, omega, 0.15, 0.6, r))
        each = [capture_offset_m(n, omega, l, T, r) for l, T in pairs]
        assert region_capture_offset_m(n, omega, pairs, r) >= max(each) - 1e-15
        assert region_capture_offset_m(n, omega, pairs, r) < capture_offset_m(n, omega, 0.40, 0.6, r) or n == 0
    inf = region_capture_offset_m(math.inf, omega, pairs, r)
    assert inf == pytest.approx(max(capture_offset_m(math.inf, omega, l, T, r) for l, T in pairs))
    d = [region_capture_offset_m(n, omega, pairs, r) for n in range(8)]
    assert all(b > a for a, b in zip(d, d[1:])) and d[-1] < inf
    m, z = 67.0, 0.81
    one = region_capture_bound(2, m, z, [(0.3, 0.7)], [(0.2, 0.7)], (-0.06, 0.18), speed_mps=0.175)
    assert one == capture_bound(2, m, z, 0.3, 0.2, 0.7, (-0.06, 0.18), speed_mps=0.175)
    with pytest.raises(ValueError, match="at least one"):
        region_capture_offset_m(1, omega, [], r)
    with pytest.raises(ValueError, match="capturability"):
        region_capture_offset_m(1, omega, [(0.1, -0.5)], r)


@pytest.mark.slow
def test_push_eval_reports_the_bound_and_the_timing_controller(capsys, tmp_path):
    main(["push-eval", "--json", "--controllers", "mpc", "mpc-timing", "--impulse-max", "5", "--impulse-step", "5",
          "--phases", "0.5", "--trials", "1", "--workers", "1", "--out", str(tmp_path), "--no-progress"])
    res = json.loads(capsys.readouterr().out)
    assert res["protocol"]["phases"] == [0.5]
    for c in ("mpc", "mpc-timing"):
        row = res["controllers"][c]
        assert row["success_rate"]["+0.0"] == 1.0 and set(row["achieved_over_bound"]) == {"forward", "backward"}
    bound = next(iter(res["capturability"].values()))
    assert bound["step_time_min_s"] > 0 and set(bound["impulse_Ns"]) == {"1", "2", "3", "inf"}
    assert bound["impulse_Ns"]["inf"]["forward"] >= bound["impulse_Ns"]["1"]["forward"] > 0
    for d in ("forward", "backward"):
        assert 0 < bound["region_impulse_Ns"]["inf"][d] <= bound["impulse_Ns"]["inf"][d]
    assert set(res["controllers"]["mpc-timing"]["achieved_over_region_bound"]) == {"forward", "backward"}


def test_push_eval_changes_the_inner_loop_and_the_walking_config_for_every_controller(capsys, tmp_path, monkeypatch):
    """``--controller-set`` and ``--walking-set`` reach every trial's env as its controller and
    walking mappings (the same for all controllers); a key or value the YAML file does not have,
    or a walking key push-eval sets itself, is named before any trial."""
    import gymnasium

    made = []
    real_make = gymnasium.make

    def recording_make(env_id, **kwargs):
        made.append((kwargs.get("controller"), kwargs.get("walking")))
        return real_make(env_id, **kwargs)

    monkeypatch.setattr(gymnasium, "make", recording_make)
    args = ["push-eval", "--json", "--no-progress", "--controllers", "none", "heuristic", "--impulse-max", "0",
            "--phases", "0.5", "--trials", "1", "--workers", "1", "--out", str(tmp_path)]
    assert main(args + ["--controller-set", "balancer.com_damping_ratio=0.7",
                        "--walking-set", "adjustment.b0=0", "--walking-set", "adjustment.b1=0"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["protocol"]["controller_set"] == ["balancer.com_damping_ratio=0.7"]
    assert res["protocol"]["walking_set"] == ["adjustment.b0=0", "adjustment.b1=0"]
    assert len(made) == 2 and all(c["balancer"]["com_damping_ratio"] == 0.7 for c, _ in made)
    assert made[0][0]["balancer"]["com_stiffness_diag"] == [770.0, 8000.0, 800.0]      # the rest of the block kept
    assert all(w == {"adjustment": {"b0": 0, "b1": 0, "max_m": 0.1}} for _, w in made)   # eq. (17) off, its bound kept
    for flag, bad, message in (("--controller-set", "balancer.com_damping_ratioo=0.7", "unknown key"),
                               ("--controller-set", "balancer.com_damping_ratio=x", "number"),
                               ("--controller-set", "nonsense", "KEY=VALUE"),
                               ("--walking-set", "adjustment.b00=0", "unknown key"),
                               ("--walking-set", "step_planner=none", "push-eval sets it by --controllers")):
        assert main(args + [flag, bad, "--out", str(tmp_path / "bad")]) == 2
        assert message in capsys.readouterr().err and not (tmp_path / "bad").exists()
