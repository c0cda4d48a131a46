"""Energy and cost of transport three ways (paper sec. VIII-A).

Per control tick, with tau the link torque, tau_m the motor torque:

- link side: P_link,j = q_dot_j tau_j;
- mechanical (motor side): P_mech,j = theta_dot_j tau_m,j;
- electric: P_el,j = P_mech,j + tau_m,j^2 / k_m^2 (copper loss), the drives
  on one DC bus, the supply delivering P_in = sum_j P_el,j + P_electronics,
  clipped at 0 unless the robot's ``electrical.regeneration`` is set.

Link and mechanical energies count positive work only, joint by joint
(negative work of one joint is dissipated, not stored): E = int sum_j
max(P_j, 0) dt. The net work int sum_j P_j dt, the paper's formula read
literally, is kept too (``*_net``): in steady walking without motor friction
the net mechanical work equals the net link work (the springs and rotors
return their energy over a cycle). Cost of transport CoT = E / (m g d).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crunner_gym.robot.params import GRAVITY_M_S2, Electrical



@dataclass
class EnergyMeter:
    electrical: Electrical
    link_J: float = 0.0
    mech_J: float = 0.0
    electric_J: float = 0.0
    link_net_J: float = 0.0
    mech_net_J: float = 0.0

    def powers(self, dq: np.ndarray, tau: np.ndarray, dtheta: np.ndarray,
               tau_m: np.ndarray) -> tuple[float, float, float]:
        """(link, mechanical, electric supply) power [W] at one instant."""
        p_link = dq * tau
        p_mech = dtheta * tau_m
        e = self.electrical
        p_in = float(np.sum(p_mech + tau_m ** 2 / e.motor_constant_Nm_per_sqrtW ** 2)) + e.electronics_power_W
        if not e.regeneration:
            p_in = max(p_in, 0.0)
        return float(np.sum(np.maximum(p_link, 0.0))), float(np.sum(np.maximum(p_mech, 0.0))), p_in

    def add(self, dt_s: float, dq: np.ndarray, tau: np.ndarray, dtheta: np.ndarray,
            tau_m: np.ndarray) -> tuple[float, float, float]:
        """Accumulate one tick of length ``dt_s``; returns the three powers [W]."""
        p = self.powers(dq, tau, dtheta, tau_m)
        self.link_J += p[0] * dt_s
        self.mech_J += p[1] * dt_s
        self.electric_J += p[2] * dt_s
        self.link_net_J += float(dq @ tau) * dt_s
        self.mech_net_J += float(dtheta @ tau_m) * dt_s
        return p

    def cost_of_transport(self, mass_kg: float, distance_m: float) -> dict[str, float]:
        """CoT = E / (m g d) for the link, mechanical and electric energies."""
        if not distance_m > 0.0:
            raise ValueError(f"cost of transport needs a positive distance, got {distance_m} m")
        w = mass_kg * GRAVITY_M_S2 * distance_m
        return {"cot_link": self.link_J / w, "cot_mech": self.mech_J / w, "cot_electric": self.electric_J / w,
                "cot_link_net": self.link_net_J / w, "cot_mech_net": self.mech_net_J / w}
