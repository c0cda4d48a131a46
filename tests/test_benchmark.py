"""Push recovery as a library call (:mod:`crunner_gym.benchmark`): the protocol's checks, which
env and library each controller walks, a policy's configurations, and small grids of trials."""

import json

import gymnasium
import numpy as np
import pytest

from crunner_gym.benchmark import (CONTROLLERS, RECOVERY_S, PolicySpec, PushProtocol, capturability_bounds,
                                   push_recovery, push_trial, trial_env)
from crunner_gym.failures import CAUSES
from crunner_gym.errors import InputError
from crunner_gym.paths import PRIMITIVE_LIBRARY
from crunner_gym.sweep import SweepOptions

INLINE = SweepOptions(workers=1, progress=False)


def _zero_action(obs: np.ndarray) -> np.ndarray:
    return np.zeros(1, dtype=np.float32)


def zero_policy():
    """A stand-in policy factory (top level: picklable): the zero landing residual."""
    return _zero_action


def test_protocol_grid_and_defaults():
    p = PushProtocol(impulse_max_Ns=10, impulse_step_Ns=5, phases=[0.5], trials=1)
    assert p.impulses_Ns == [-10.0, -5.0, 0.0, 5.0, 10.0] and p.phases == (0.5,)
    assert list(p.magnitudes_Ns) == [0.0, 5.0, 10.0]
    assert p.walked_library(False) == str(PRIMITIVE_LIBRARY)
    assert PushProtocol(library="x.npz", timing_library="grid").walked_library(True) == "grid"
    assert PushProtocol(library="x.npz").walked_library(False) == "x.npz"
    assert PushProtocol().impulses_Ns[0] == -60.0 and PushProtocol().trials == 2


@pytest.mark.parametrize("kwargs, message", [
    ({"impulse_max_Ns": -1.0}, "impulse_max_Ns must be finite and >= 0"),
    ({"impulse_step_Ns": 0.0}, "impulse_step_Ns must be finite and > 0"),
    ({"duration_s": 0.0}, "duration_s must be finite and > 0"),
    ({"speed_mps": float("nan")}, "speed_mps must be finite and > 0"),
    ({"trials": 0}, "trials must be an integer >= 1"),
    ({"trials": 1.5}, "trials must be an integer >= 1"),
    ({"phases": [1.0]}, r"phases must lie in \[0, 1\)"),
    ({"phases": []}, "phases must be a non-empty sequence"),
    ({"phases": ["a"]}, "phases must be a number"),
    ({"library": 3}, "library must be a path"),
    ({"realism": None}, "realism must be a path"),
    ({"controller": {"balancer": {"com_damping_ratioo": 0.7}}}, "unknown key"),
    ({"controller": [1]}, "controller must be a mapping"),
    ({"walking": {"adjustment": {"b00": 0}}}, "unknown key"),
    ({"walking": {"step_planner": "none"}}, "walking.step_planner: the protocol sets it by its controllers"),
    ({"walking": {"target_speed_mps": 0.2}}, "the protocol sets it by its speed_mps"),
])
def test_protocol_refuses_bad_fields_by_name(kwargs, message):
    with pytest.raises(InputError, match=message):
        PushProtocol(**kwargs)


def test_which_env_and_library_each_controller_walks():
    p = PushProtocol(library="1d.npz", timing_library="2d", controller={"balancer": {"com_damping_ratio": 0.7}})
    env_id, kw = trial_env("mpc", p)
    assert env_id == "CRunner-v5" and kw["library"] == "1d.npz" and kw["step_planner"] == "mpc"
    assert kw["pushes"] is None and kw["reset_noise_scale"] == 0.0 and kw["terrain"] == "flat"
    assert kw["controller"] == {"balancer": {"com_damping_ratio": 0.7}} and kw["walking"] is None
    env_id, kw = trial_env("mpc-timing", p)
    assert env_id == "CRunner-v5" and kw["library"] == "2d" and kw["step_planner"] == "mpc-timing"
    # a policy's env: the library kind its env walks, its acting keywords, the protocol's own replaced
    tick = PolicySpec("CRunnerPush-v5", zero_policy, {"max_residual_m": 0.05, "episode_s": 8.0, "pushes": {}})
    env_id, kw = trial_env("heuristic+rl", PushProtocol(), tick)
    assert env_id == "CRunnerPush-v5" and kw["library"] == str(PRIMITIVE_LIBRARY) and kw["step_planner"] == "heuristic"
    assert kw["max_residual_m"] == 0.05 and "episode_s" not in kw and kw["pushes"] is None
    step = PolicySpec("CRunnerFootstepPush-v3", zero_policy)
    env_id, kw = trial_env("mpc+rl", PushProtocol(timing_library="2d"), step)
    assert env_id == "CRunnerFootstepPush-v3" and kw["library"] == "2d" and kw["step_planner"] == "mpc"
    # the kind of library a policy was trained on (its file need not be here): the protocol's of that kind
    for trained, walked in (("elsewhere/primitives.npz", "1d.npz"), ("elsewhere/timing", "2d")):
        spec = PolicySpec("CRunnerFootstepPush-v3", zero_policy, {"library": trained})
        env_id, kw = trial_env("mpc+rl", PushProtocol(library="1d.npz", timing_library="2d"), spec)
        assert env_id == "CRunnerFootstepPush-v3" and kw["library"] == walked
    with pytest.raises(InputError, match=r"unknown controller 'mpc\+ml'"):
        trial_env("mpc+ml", p)
    with pytest.raises(InputError, match="needs a policy"):
        trial_env("mpc+rl", p)
    assert {"heuristic+rl", "mpc+rl", "mpc-timing+rl", "none+rl"} <= set(CONTROLLERS)


def test_policy_spec_is_checked_and_a_policy_on_another_config_refused():
    with pytest.raises(InputError, match="registered env id"):
        PolicySpec("CRunnerNope-v9", zero_policy)
    with pytest.raises(InputError, match="factory must be callable"):
        PolicySpec("CRunnerPush-v5", None)
    spec = PolicySpec("CRunnerPush-v5", zero_policy, {"controller": {"balancer": {"com_damping_ratio": 0.5}}})
    with pytest.raises(InputError, match="trained on another controller configuration"):
        spec.check_configs(PushProtocol())
    spec.check_configs(PushProtocol(controller={"balancer": {"com_damping_ratio": 0.5}}))     # repeated: accepted
    # a policy of a previous env version was trained on the paper profile: the protocol must run it
    legacy = PolicySpec("CRunnerPush-v2", zero_policy)
    assert legacy.profile == "paper" and spec.profile == "default"
    with pytest.raises(InputError, match="trained on the profile 'paper'"):
        legacy.check_configs(PushProtocol())
    legacy.check_configs(PushProtocol(profile="paper"))
    assert trial_env("mpc", PushProtocol(profile="paper"))[1]["profile"] == "paper"
    with pytest.raises(InputError, match="unknown profile"):
        PushProtocol(profile="nope")
    with pytest.raises(InputError, match="trained on another walking configuration"):
        PolicySpec("CRunnerPush-v5", zero_policy, {"walking": {"adjustment": {"b0": 0}}}).check_configs(PushProtocol())
    with pytest.raises(InputError, match="need a policy"):
        push_recovery(["mpc+rl"], PushProtocol(impulse_max_Ns=0, phases=[0.5], trials=1), sweep=INLINE)
    with pytest.raises(InputError, match="unknown controllers"):
        push_recovery(["mpc", "walk"], sweep=INLINE)
    with pytest.raises(InputError, match="non-empty list"):
        push_recovery("mpc", sweep=INLINE)


def test_capturability_bounds_name_the_library_and_grow_with_n():
    b = capturability_bounds(None, 0.175)
    assert set(b["impulse_Ns"]) == {"1", "2", "3", "inf"} and b["step_time_min_s"] > 0
    assert b["impulse_Ns"]["inf"]["forward"] >= b["impulse_Ns"]["1"]["forward"] > 0
    assert b == capturability_bounds(str(PRIMITIVE_LIBRARY), 0.175)


@pytest.mark.slow
def test_push_recovery_reports_rates_bounds_and_the_library_walked(tmp_path):
    protocol = PushProtocol(impulse_max_Ns=5, impulse_step_Ns=5, phases=[0.5], trials=1)
    res = push_recovery(["mpc", "mpc-timing"], protocol, sweep=INLINE, results=tmp_path / "trials.json")
    assert res.all_trials_ran and (tmp_path / "trials.json").is_file()
    for c in ("mpc", "mpc-timing"):
        row = res.controllers[c]
        assert row.success_rate[0.0] == 1.0 and set(row.success_rate) == {-5.0, 0.0, 5.0}
        assert row.library in res.capturability and set(row.achieved_over_bound) == {"forward", "backward"}
        for d in ("forward", "backward"):
            bound = res.capturability[row.library]
            assert 0 < bound["region_impulse_Ns"]["inf"][d] <= bound["impulse_Ns"]["inf"][d]
            assert row.achieved_over_bound[d] == row.largest_90pct_Ns[d] / bound["impulse_Ns"]["inf"][d]
    assert res.controllers["mpc"].library == str(PRIMITIVE_LIBRARY)
    assert res.controllers["mpc-timing"].library != res.controllers["mpc"].library
    doc = res.to_json()
    assert doc["success"] is True and doc["failed"] == [] and doc["jobs_run"] == 6 and doc["jobs_reused"] == 0
    assert set(doc["controllers"]["mpc"]["success_rate"]) == {"-5.0", "+0.0", "+5.0"}
    assert doc["controllers"]["mpc"]["capturability_library"] == str(PRIMITIVE_LIBRARY)
    assert None not in doc["capturability"] and "None" not in doc["capturability"]
    assert doc["protocol"]["impulses_Ns"] == [-5.0, 0.0, 5.0] and doc["protocol"]["phases"] == [0.5]
    # the falls' first causes: every cause a key, at every impulse; none here (every trial recovered)
    assert set(doc["failure_causes"]) == {"mpc", "mpc-timing"}
    for counts in doc["failure_causes"]["mpc"].values():
        assert tuple(counts) == CAUSES and sum(counts.values()) == 0
    assert set(doc["failure_causes"]["mpc"]) == {"-5.0", "+0.0", "+5.0"}
    # every cause a key of causes_seen, counted over falls and recoveries (no fall here)
    seen = doc["causes_seen"]["mpc"]
    assert tuple(seen) == CAUSES and all(set(v) == {"fell", "recovered"} and v["fell"] == 0 for v in seen.values())
    fit = doc["controllers"]["mpc"]["fit"]
    assert set(fit) == {"forward", "backward"} and fit["forward"]["status"] == "all_recovered"
    assert fit["forward"]["trials"] == 2 and fit["forward"]["impulse_90_Ns"] is None
    # resumed: nothing runs again, the same figures
    again = push_recovery(["mpc", "mpc-timing"], protocol, sweep=SweepOptions(workers=1, progress=False, resume=True),
                          results=tmp_path / "trials.json")
    assert again.outcome.ran == 0 and again.outcome.reused == 6
    assert again.to_json()["controllers"] == doc["controllers"]
    assert again.to_json()["failure_causes"] == doc["failure_causes"]
    # a results file of the format before the causes: refused by name on resume
    saved = json.loads((tmp_path / "trials.json").read_text())
    del saved["context"]["trial_format"]
    (tmp_path / "trials.json").write_text(json.dumps(saved))
    with pytest.raises(InputError, match="trial_format"):
        push_recovery(["mpc", "mpc-timing"], protocol, sweep=SweepOptions(workers=1, progress=False, resume=True),
                      results=tmp_path / "trials.json")


@pytest.mark.slow
def test_success_by_phase_splits_the_rate_and_a_resume_keeps_the_profile(tmp_path):
    protocol = PushProtocol(impulse_max_Ns=20, impulse_step_Ns=20, phases=[0.0, 0.5], trials=1)
    res = push_recovery(["mpc"], protocol, sweep=INLINE, results=tmp_path / "trials.json")
    row = res.controllers["mpc"]
    assert set(row.success_by_phase) == set(row.success_rate) == {-20.0, 0.0, 20.0}
    for imp, by_phase in row.success_by_phase.items():
        assert set(by_phase) == {0.0, 0.5} and all(r in (0.0, 1.0) for r in by_phase.values())
        assert np.mean(list(by_phase.values())) == row.success_rate[imp]       # one trial per phase
    assert row.success_by_phase[0.0] == {0.0: 1.0, 0.5: 1.0}
    doc = res.to_json()["controllers"]["mpc"]["success_by_phase"]
    assert set(doc) == {"-20.0", "+0.0", "+20.0"} and set(doc["+20.0"]) == {"0", "0.5"}
    # the trials were run on the default profile: a resume on another one is refused by name
    with pytest.raises(InputError, match="profile"):
        push_recovery(["mpc"], PushProtocol(impulse_max_Ns=20, impulse_step_Ns=20, phases=[0.0, 0.5], trials=1,
                                            profile="paper"),
                      sweep=SweepOptions(workers=1, progress=False, resume=True), results=tmp_path / "trials.json")


@pytest.mark.slow
def test_a_fallen_trial_names_its_first_cause():
    env_id, kwargs = trial_env("none", PushProtocol())
    r = push_trial(env_id, kwargs, 30.0, 0.25, 0, 0.1)
    assert r["recovered"] is False and r["cause"] in CAUSES and r["cause"] != "fall"
    assert r["causes"][r["cause"]] == min(r["causes"].values()) and "fall" in r["causes"]
    assert r["end_s"] < r["push_s"] + RECOVERY_S


@pytest.mark.slow
def test_overrides_reach_every_trial_and_a_zero_policy_is_its_planner(monkeypatch):
    """The protocol's controller and walking mappings reach every trial's env alike; a policy
    acting with the zero residual recovers as its planner alone, on the same trials."""
    made = []
    real_make = gymnasium.make

    def recording_make(env_id, **kwargs):
        made.append((env_id, kwargs.get("controller"), kwargs.get("walking")))
        return real_make(env_id, **kwargs)

    monkeypatch.setattr(gymnasium, "make", recording_make)
    protocol = PushProtocol(impulse_max_Ns=25, impulse_step_Ns=25, phases=[0.25], trials=1,
                            controller={"balancer": {"com_damping_ratio": 0.7}},
                            walking={"adjustment": {"b0": 0, "b1": 0}})
    res = push_recovery(["mpc", "mpc+rl"], protocol, PolicySpec("CRunnerPush-v5", zero_policy), sweep=INLINE)
    trials = [m for m in made if m[1] is not None]
    assert len(trials) == 6 and {m[0] for m in trials} == {"CRunner-v5", "CRunnerPush-v5"}
    assert all(c == {"balancer": {"com_damping_ratio": 0.7}} and w == {"adjustment": {"b0": 0, "b1": 0}}
               for _, c, w in trials)
    assert res.controllers["mpc+rl"].success_rate == res.controllers["mpc"].success_rate
    assert res.policy_env == "CRunnerPush-v5" and res.policy_env_kwargs == {}


def test_push_eval_command_names_a_bad_option_before_any_trial(capsys, tmp_path):
    """The one thin command test beside tests/test_experiments.py's contract: a bad option is an
    error (exit 2) naming it, before any trial or file."""
    from crunner_gym.cli import main

    base = ["push-eval", "--json", "--no-progress", "--controllers", "none", "--impulse-max", "0", "--phases", "0.5",
            "--trials", "1", "--workers", "1", "--out", str(tmp_path / "bad")]
    for extra, message in ((["--controller-set", "balancer.com_damping_ratioo=0.7"], "unknown key"),
                           (["--controller-set", "nonsense"], "KEY=VALUE"),
                           (["--walking-set", "step_planner=none"], "the protocol sets it by its controllers"),
                           (["--phases", "1.5"], r"phases must lie in [0, 1)"),
                           (["--controllers", "walk"], "unknown controllers ['walk']"),
                           (["--realism", "nope"], "unknown profile 'nope'")):
        assert main(base + extra) == 2
        assert message in capsys.readouterr().err and not (tmp_path / "bad").exists()


def test_standing_pushes_refuse_a_non_positive_duration():
    from crunner_gym.benchmark import StandingPushes

    with pytest.raises(ValueError, match="duration_s must be > 0"):
        StandingPushes(None, None, np.zeros(6), duration_s=0.0)
