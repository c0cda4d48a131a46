"""Energy and cost of transport three ways (paper sec. VIII-A).

Per control tick, with tau the link torque, tau_m the motor torque:

- link side: P_link,j = q_dot_j tau_j;
- mechanical (motor side): P_mech,j = theta_dot_j tau_m,j;
- electric: P_el,j = P_mech,j + tau_m,j^2 / k_m^2 (copper loss), the drives
  on one DC bus, the supply delivering P_in = sum_j P_el,j + P_electronics,
  clipped at 0 unless the robot's ``electrical.regeneration`` is set; with a
  power-electronics loss model (``power_electronics`` of :mod:`crunner_gym.robot.realism`)
  P_in adds sum_j (1 / eta - 1) |P_el,j| + standby per drive before the clip.

With motor friction on the rotors (:mod:`crunner_gym.robot.realism`) tau_m includes the torque
that overcomes it, so the mechanical and electric energies include the friction losses, as the
paper's mechanical CoT does; the friction's own dissipation int sum_j -theta_dot_j tau_f,j dt is
reported beside them (``cot_friction``).

Link and mechanical energies count positive work only, joint by joint
(negative work of one joint is dissipated, not stored): E = int sum_j
max(P_j, 0) dt. The net work int sum_j P_j dt, the paper's formula read
literally, is kept too (``*_net``): in steady walking without motor friction
the net mechanical work equals the net link work (the springs and rotors
return their energy over a cycle). Cost of transport CoT = E / (m g d).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from crunner_gym.robot.params import GRAVITY_M_S2, Electrical
from crunner_gym.robot.realism import PowerElectronics


@dataclass
class EnergyMeter:
    electrical: Electrical
    power_electronics: PowerElectronics = field(default_factory=PowerElectronics)
    link_J: float = 0.0
    mech_J: float = 0.0
    electric_J: float = 0.0
    link_net_J: float = 0.0
    mech_net_J: float = 0.0
    friction_J: float = 0.0

    def powers(self, dq: np.ndarray, tau: np.ndarray, dtheta: np.ndarray,
               tau_m: np.ndarray) -> tuple[float, float, float]:
        """(link, mechanical, electric supply) power [W] at one instant."""
        p_link = dq * tau
        p_mech = dtheta * tau_m
        e, pe = self.electrical, self.power_electronics
        p_el = p_mech + tau_m ** 2 / e.motor_constant_Nm_per_sqrtW ** 2
        p_in = float(np.sum(p_el)) + e.electronics_power_W
        if pe.enabled:
            loss_fraction = 1.0 / pe.drive_efficiency - 1.0
            p_in += float(np.sum(np.abs(p_el))) * loss_fraction + len(p_el) * pe.standby_W_per_drive
        if not e.regeneration:
            p_in = max(p_in, 0.0)
        return float(np.sum(np.maximum(p_link, 0.0))), float(np.sum(np.maximum(p_mech, 0.0))), p_in

    def add(self, dt_s: float, dq: np.ndarray, tau: np.ndarray, dtheta: np.ndarray,
            tau_m: np.ndarray, tau_f: np.ndarray | None = None) -> tuple[float, float, float]:
        """Accumulate one tick of length ``dt_s`` (``tau_f``: the rotors' friction torque [N m],
        None: none); returns the three powers [W]."""
        p = self.powers(dq, tau, dtheta, tau_m)
        if tau_f is not None:
            self.friction_J -= float(dtheta @ tau_f) * dt_s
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
                "cot_link_net": self.link_net_J / w, "cot_mech_net": self.mech_net_J / w,
                "cot_friction": self.friction_J / w}
