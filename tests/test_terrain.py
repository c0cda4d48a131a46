import mujoco
import numpy as np
import pytest

from crunner_gym.robot.sim import CRunnerSim
from crunner_gym.terrain import Seesaw


def _settle(load_N: float) -> float:
    seesaw = Seesaw()
    sim = CRunnerSim(terrain_xml=seesaw.xml())
    m, d = sim.model, sim.data
    sim.set_state(np.array([0.0, 3.0, 0.0]), np.zeros(6))   # robot far from the see-saw
    hinge = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "seesaw_hinge")
    plank = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "seesaw_plank")
    for _ in range(1500):
        d.qfrc_applied[:] = 0.0
        point = d.xpos[plank] + d.xmat[plank].reshape(3, 3) @ np.array([0.3, 0.0, 0.0])  # 0.3 m ahead of the axis
        mujoco.mj_applyFT(m, d, np.array([0.0, 0.0, -load_N]), np.zeros(3), point, plank, d.qfrc_applied)
        mujoco.mj_step(m, d)
    assert not sim.non_foot_contact()
    return float(d.qpos[m.jnt_qposadr[hinge]]), m.jnt_range[hinge], seesaw.tipped_angle_rad


def test_seesaw_rests_back_and_tips_when_loaded_ahead_of_its_axis():
    angle, (lo, hi), tipped = _settle(0.0)
    assert angle == pytest.approx(lo, abs=0.01) and angle < 0       # rests on the block
    angle, (lo, hi), tipped = _settle(400.0)
    assert angle == pytest.approx(tipped, abs=0.01) and angle > 0.1  # front end on the floor


def test_seesaw_rejects_bad_geometry():
    with pytest.raises(ValueError, match="height_m must be > 0"):
        Seesaw(height_m=-0.1)
    with pytest.raises(ValueError, match="hinge_from_rear_m"):
        Seesaw(hinge_from_rear_m=0.2)
