"""Configuration errors name the offending key."""

import copy

import pytest

from crunner_gym.config import ConfigError, dotted_overrides, from_mapping, load_yaml, with_overrides
from crunner_gym.errors import InputError
from crunner_gym.robot.params import DEFAULT_ROBOT_YAML, RobotParams, load_robot


@pytest.fixture()
def raw():
    return load_yaml(DEFAULT_ROBOT_YAML)


def _load(mapping):
    return from_mapping(RobotParams, mapping, "robot")


def test_default_loads():
    p = load_robot()
    assert p.actuators.stiffness_Nm_per_rad.as_tuple() == (451.0, 560.0, 423.0)
    assert p.actuators.motor_inertia_kgm2 == 1.62
    assert p.actuators.motor_torque_max_Nm == 400.0
    assert p.actuators.motor_speed_max_rad_s == 5.2
    assert p.actuators.link_torque_max_Nm == 200.0


@pytest.mark.parametrize("path,value,message", [
    (("trunk", "mass_kg"), -1.0, "robot.trunk.mass_kg: must be > 0"),
    (("actuators", "stiffness_Nm_per_rad", "knee"), -560.0, "robot.actuators.stiffness_Nm_per_rad.knee: must be >= 0"),
    (("actuators", "stiffness_Nm_per_rad", "knee"), 0.0, "robot.actuators: stiffness_Nm_per_rad.knee must be > 0"),
    (("thigh", "inertia_kgm2"), 0.0, "robot.thigh.inertia_kgm2: must be > 0"),
    (("actuators", "damper_Nms_per_rad", "hip"), -1.0, "robot.actuators.damper_Nms_per_rad.hip: must be >= 0"),
    (("shank", "length_m"), "long", "robot.shank.length_m: expected a number"),
    (("foot", "friction"), float("nan"), "robot.foot.friction: must be finite"),
    (("simulation", "integrator"), "Verlet", "robot.simulation: integrator must be"),
    (("joint_limits_rad", "knee"), {"lower": 1.0, "upper": 0.0}, "robot.joint_limits_rad.knee: lower (1.0) must be < upper"),
])
def test_impossible_values(raw, path, value, message):
    bad = copy.deepcopy(raw)
    node = bad
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        _load(bad)


def test_missing_key(raw):
    del raw["shank"]["mass_kg"]
    with pytest.raises(ConfigError, match=r"robot\.shank\.mass_kg: missing key"):
        _load(raw)


def test_unknown_key(raw):
    raw["actuators"]["gear_ratio"] = 100
    with pytest.raises(ConfigError, match=r"unknown key\(s\) robot\.actuators\.gear_ratio"):
        _load(raw)


def test_bad_yaml(tmp_path):
    f = tmp_path / "robot.yaml"
    f.write_text("trunk: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_robot(f)


def test_dotted_settings_merge_into_their_block_and_read_numbers_as_numbers():
    base = {"balancer": {"com_damping_ratio": 0.3, "kp": 1.0}, "speed": 0.1}
    out = dotted_overrides(["balancer.com_damping_ratio=0.7", "scale=1e-6", "tag=nan", "name=x1e3"], base, "--set")
    assert out == {"balancer": {"com_damping_ratio": 0.7, "kp": 1.0}, "scale": 1e-6, "tag": "nan", "name": "x1e3"}
    assert base["balancer"]["com_damping_ratio"] == 0.3                 # the base is not changed
    for bad, named in (("speed", "expects KEY=VALUE"), ("speed.x=1", "speed is not a block"),
                       ("a=[1", "value is not YAML")):
        with pytest.raises(InputError, match=named):
            dotted_overrides([bad], base, "--set")


def test_overrides_are_validated_like_a_file():
    from crunner_gym.gait.walker import load_walking

    cfg = load_walking()
    changed = with_overrides(cfg, {"adjustment": {"max_m": 0.2}, "target_speed_mps": 0.31}, "walking")
    assert changed.adjustment.max_m == 0.2 and changed.target_speed_mps == 0.31
    assert changed.adjustment.b0 == cfg.adjustment.b0 and changed.reach == cfg.reach
    assert with_overrides(cfg, None, "walking") is cfg and with_overrides(cfg, changed, "walking") is changed
    with pytest.raises(ConfigError, match="walking.adjustment: unknown key"):
        with_overrides(cfg, {"adjustment": {"max": 0.2}}, "walking")
    with pytest.raises(ConfigError, match="walking.target_speed_mps: expected a number"):
        with_overrides(cfg, {"target_speed_mps": "fast"}, "walking")
    with pytest.raises(ConfigError, match="walking.step_planner: must be one of"):
        with_overrides(cfg, {"step_planner": "mcp"}, "walking")
    with pytest.raises(ConfigError, match="walking: expected a mapping"):
        with_overrides(cfg, ["target_speed_mps"], "walking")


def test_a_robot_other_than_the_librarys_is_named(library):
    import dataclasses

    from crunner_gym.primitives.library import RobotMismatchError
    from crunner_gym.system import WalkingSystem

    p = library.robot_params
    heavy = dataclasses.replace(p, trunk=dataclasses.replace(p.trunk, mass_kg=10 * p.trunk.mass_kg))
    with pytest.raises(RobotMismatchError, match=r"robot\.trunk\.mass_kg") as err:
        WalkingSystem(robot=heavy)
    assert "foot" not in str(err.value)
    library.check_robot(p)        # its own robot passes
