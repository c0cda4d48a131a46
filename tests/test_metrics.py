import numpy as np
import pytest

from crunner_gym.metrics import EnergyMeter
from crunner_gym.robot.params import Electrical


def test_energy_meter_counts_positive_work_and_copper_loss():
    e = Electrical(motor_constant_Nm_per_sqrtW=10.0, electronics_power_W=5.0, regeneration=False)
    meter = EnergyMeter(e)
    one = np.array([1.0, 0, 0, 0, 0, 0])
    # joint 0 does +20 W on the link side, joint 1 -20 W (dissipated, not credited)
    p_link, p_mech, p_in = meter.add(0.5, dq=np.array([2.0, -2.0, 0, 0, 0, 0]),
                                     tau=np.array([10.0, 10.0, 0, 0, 0, 0]),
                                     dtheta=3.0 * one, tau_m=10.0 * one)
    assert p_link == 20.0 and p_mech == 30.0
    assert p_in == pytest.approx(30.0 + 100.0 / 100.0 + 5.0)
    assert meter.link_J == 10.0 and meter.mech_J == 15.0
    assert meter.link_net_J == 0.0 and meter.mech_net_J == 15.0     # +20 W and -20 W cancel
    # braking without regeneration: the supply delivers nothing, never negative
    assert meter.powers(np.zeros(6), np.zeros(6), -3.0 * one, 100.0 * one)[2] == 0.0
    regen = EnergyMeter(Electrical(10.0, 0.0, True))
    assert regen.powers(np.zeros(6), np.zeros(6), -3.0 * one, 100.0 * one)[2] == pytest.approx(-300.0 + 100.0)
    cot = meter.cost_of_transport(mass_kg=10.0, distance_m=2.0)
    assert cot["cot_link"] == pytest.approx(10.0 / (10.0 * 9.81 * 2.0))
    with pytest.raises(ValueError, match="positive distance"):
        meter.cost_of_transport(10.0, 0.0)
