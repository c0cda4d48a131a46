"""One control tick of the inner loop (paper sec. VI-VII): balancer, then SEA cascade.

Reads only what the robot's sensors give (link q, dq; motor theta, dtheta;
base pose and velocity) through :class:`~crunner_gym.robot.sim.CRunnerSim`'s
named queries (:meth:`~crunner_gym.robot.sim.CRunnerSim.sensed`: the measured state,
with the sensing non-idealities of :mod:`crunner_gym.robot.realism` when they are on),
and returns the motor torque command for ``sim.step``.
"""

from __future__ import annotations

import numpy as np

from crunner_gym.control.balancer import Balancer, BalancerOutput, ComplianceGains
from crunner_gym.control.params import ControllerConfig
from crunner_gym.control.sea import SeaCascade
from crunner_gym.primitives.reference import Reference
from crunner_gym.robot.pinocchio_model import build_link_model
from crunner_gym.robot.sim import CRunnerSim


class InnerLoop:
    """Balancer eq. (18)-(22) + SEA motor cascade eq. (30)-(31) for one simulated robot."""

    def __init__(self, config: ControllerConfig, sim: CRunnerSim):
        p = sim.params
        a = p.actuators
        self.sim = sim
        self.model = build_link_model(p)
        self.balancer = Balancer(config, p, self.model)
        self.sea = SeaCascade(config.sea, sim.stiffness, sim.motor_inertia, a.motor_torque_max_Nm,
                              config.sea.speed_command_fraction * a.motor_speed_max_rad_s, p.simulation.timestep_s)
        self.y_adr = np.concatenate([sim.base_qpos, sim.joint_qpos])     # y of eq. (1) in qpos

    def capture_lag(self, sensed: tuple[np.ndarray, np.ndarray], ref: Reference, floor_z_m: float,
                    h_min_m: float) -> tuple[float, float]:
        """:meth:`Balancer.capture_lag` at the sensed state ``sensed`` (``sim.sensed()``'s)."""
        qpos, qvel = sensed
        return self.balancer.capture_lag(qpos, qvel, self.y_adr, self.sim.link_dof, ref, floor_z_m, h_min_m)

    def compute(self, ref: Reference, gains: ComplianceGains, landing: np.ndarray | None = None,
                sensed: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, BalancerOutput]:
        """Motor torques tau_m (6,) [N m] for this tick, and the balancer's output.

        ``ref.dtau``, ``ref.ddtau``: the planned link torque's derivatives (a primitive's), fed
        forward to the SEA cascade with the reference acceleration (eq. (30): theta_d-dot,
        theta_d-ddot); None at rest. The reference is not validated per tick (build it with
        :meth:`Reference.validate` or :meth:`Reference.hold` where it comes from outside).
        ``landing``: the eq. (17) landing shift, see :meth:`Balancer.compute_at`. ``sensed``: this
        tick's ``sim.sensed()`` where the caller read it already (None: read here; the sensors'
        noise is fresh each read, so one read a tick)."""
        s = self.sim
        qpos, qvel = sensed = s.sensed() if sensed is None else sensed
        out = self.balancer.compute_at(qpos, qvel, self.y_adr, s.link_dof, ref, gains, landing)
        return self.motor_torque(out.tau, ref, sensed), out

    def motor_torque(self, tau_d: np.ndarray, ref: Reference, sensed: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """The SEA cascade's motor torques tau_m (6,) [N m] for the balancer's link torques
        ``tau_d`` at the sensed state, with the reference's feedforward (:meth:`compute`)."""
        s = self.sim
        qpos, qvel = sensed
        ddtau_d = ref.ddtau
        return self.sea.compute_at(tau_d, qpos, qvel, qpos, qvel, s.joint_qpos, s.joint_dof, s.rotor_qpos,
                                   s.rotor_dof, ref.dtau, ddtau_d, None if ddtau_d is None else ref.ddy[3:])

    def precompensate(self, ref: Reference, gains: ComplianceGains) -> None:
        """Put the robot at the reference posture at rest with the springs pre-loaded to the
        balancer's torques, theta = q + K^-1 tau (so it starts in equilibrium), and clear the
        SEA integrators."""
        s = self.sim
        y = np.asarray(ref.y, dtype=float)
        s.set_state(y[:3], y[3:])
        out = self.balancer.compute(y, np.zeros(9), ref, gains)
        s.set_state(y[:3], y[3:], theta=y[3:] + out.tau / s.stiffness)
        self.sea.reset()
