"""Named configurations (configs/profiles.yaml): loading, errors, and the previous env versions
as their successors on a profile."""

import json

import gymnasium as gym
import numpy as np
import pytest

import crunner_gym  # noqa: F401  (registers the env ids)
from crunner_gym.cli import main
from crunner_gym.config import ConfigError
from crunner_gym.envs import ALL_ENV_IDS, PREVIOUS_ENV_IDS
from crunner_gym.profiles import DEFAULT, PAPER, V3, V4, load_profile, profile_names
from crunner_gym.system import WalkingSystem


def test_the_paper_profile_is_the_papers_inner_loop_and_default_is_the_files():
    assert profile_names() == (DEFAULT, PAPER, V3, V4)
    paper, default = WalkingSystem(profile=PAPER), WalkingSystem()
    assert paper.controller.balancer.com_damping_ratio == 0.3
    assert paper.controller.sea.speed_command_fraction == 1.0
    assert paper.walking.anchor_blend_fraction == 1.0 and paper.walking.adjustment.max_m == 0.10
    assert paper.walking.liftoff_blend_fraction == 0.0
    assert load_profile(None) == load_profile(DEFAULT) and load_profile(None).overrides("controller") is None
    assert WalkingSystem(profile=DEFAULT).controller == default.controller
    # changes given beside a profile apply on top of it
    both = WalkingSystem(profile=PAPER, controller={"balancer": {"com_damping_ratio": 0.5}})
    assert both.controller.balancer.com_damping_ratio == 0.5 and both.controller.sea.speed_command_fraction == 1.0


def test_bad_profiles_are_named(tmp_path):
    with pytest.raises(ConfigError, match="unknown profile 'papr'; choose from default, paper, v3"):
        load_profile("papr")
    with pytest.raises(ConfigError, match="profile name"):
        load_profile(3)
    bad = tmp_path / "profiles.yaml"
    bad.write_text("mine:\n  controler: {}\n")
    with pytest.raises(ConfigError, match="profiles.mine: unknown key.*controler"):
        load_profile("mine", bad)
    bad.write_text("mine:\n  controller: {balancer: {com_damping_ratio: -1}}\n")
    with pytest.raises(ConfigError, match="profiles.mine.controller.balancer.com_damping_ratio"):
        load_profile("mine", bad)
    bad.write_text("default:\n  controller: {}\n")
    with pytest.raises(ConfigError, match="reserved"):
        load_profile("default", bad)
    with pytest.raises(ConfigError, match="unknown profile"):
        gym.make("CRunner-v5", profile="nope")
    with pytest.raises(TypeError, match="profile must be"):
        gym.make("CRunner-v5", profile=1)


@pytest.mark.parametrize("old", list(PREVIOUS_ENV_IDS))
def test_each_previous_version_is_its_successor_on_its_profile(old):
    new, profile = PREVIOUS_ENV_IDS[old]
    assert new in ALL_ENV_IDS and gym.spec(old).entry_point == gym.spec(new).entry_point
    with pytest.warns(DeprecationWarning, match="out of date"):
        env_old = gym.make(old)
    env_new = gym.make(new, profile=profile)
    assert env_old.unwrapped.task.system.profile.name == profile
    rng = np.random.default_rng(0)
    obs_old, _ = env_old.reset(seed=1)
    obs_new, _ = env_new.reset(seed=1)
    assert np.array_equal(obs_old, obs_new)
    for _ in range(3):
        a = rng.uniform(-0.5, 0.5, env_old.action_space.shape).astype(np.float32)
        out_old, out_new = env_old.step(a), env_new.step(a)
        assert np.array_equal(out_old[0], out_new[0]) and out_old[1] == out_new[1]
    env_old.close()
    env_new.close()


@pytest.mark.slow
@pytest.mark.parametrize("profile, speed_mps, fallback_ticks", [(V4, 0.1747179388081394, 158), (V3, 0.17444200613079855, 157),
                                                                (PAPER, 0.173484, 162)])
def test_the_profiles_walk_as_their_envs_did(profile, speed_mps, fallback_ticks, capsys):
    """The 18 m walk at 0.175 m/s on each profile, as measured on the default it stands for when
    that was the default (``crunner walk --json``: v4 and v3 on 2026-12-24, paper on 2026-12-22)."""
    assert main(["walk", "--json", "--no-plots", "--profile", profile]) == 0
    out = json.loads(capsys.readouterr().out)
    assert not out["fell"] and out["qp_infeasible_ticks"] == fallback_ticks
    assert out["mean_speed_mps"] == pytest.approx(speed_mps, rel=1e-6 if profile == PAPER else 1e-12)
